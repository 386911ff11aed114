// Bit counting of CAN FD frames (ISO 11898-1:2015, worst-case stuffing) on
// hand-computed frames, and the default frame set against the bus budget.
#include <gtest/gtest.h>

#include "cutbox/params_generated.h"
#include "params/param_source.h"
#include "tools/bus_load.h"

namespace cutbox::busload {
namespace {

TEST(FdBits, EightBytePayloadByHand) {
  // Arbitration phase (nominal rate):
  //   SOF 1 + ID 11 + RRS 1 + IDE 1 + FDF 1 + res 1 + BRS 1          = 17
  //   worst-case stuff bits in those 17: floor((17 - 1) / 4)          =  4
  //   CRC delimiter 1 + ACK 1 + ACK delimiter 1 + EOF 7 + IFS 3       = 13
  //                                                             arb = 34
  // Data phase (data rate):
  //   ESI 1 + DLC 4 + 8 x 8 data                                      = 69
  //   stuffed region SOF..data = 17 + 69 = 86 bits: floor(85 / 4) = 21
  //   stuff bits in all, 4 of them in the arbitration phase           -> 17
  //   stuff count 4 + CRC-17 (8 <= 16 bytes)                          = 21
  //   fixed stuff bits: 1 + (21 - 1) / 4                              =  6
  //                                          data = 69 + 17 + 21 + 6 = 113
  // At 1 Mbit/s and 5 Mbit/s: 34 us + 113 / 5 us = 56.6 us.
  const FdBitCount b = fd_frame_bits(8);
  EXPECT_EQ(b.payload_bytes, 8U);
  EXPECT_EQ(b.arb_header, 17U);
  EXPECT_EQ(b.arb_stuff, 4U);
  EXPECT_EQ(b.arb_tail, 13U);
  EXPECT_EQ(b.arb_bits(), 34U);
  EXPECT_EQ(b.data_fields, 69U);
  EXPECT_EQ(b.data_stuff, 17U);
  EXPECT_EQ(b.stuff_count, 4U);
  EXPECT_EQ(b.crc, 17U);
  EXPECT_EQ(b.crc_fixed_stuff, 6U);
  EXPECT_EQ(b.data_bits(), 113U);
  EXPECT_NEAR(frame_time_us(b, 1000000, 5000000), 56.6, 1e-9);
  // Without the bit-rate switch's gain (data at 1 Mbit/s): 34 + 113 = 147 bits.
  EXPECT_NEAR(frame_time_us(b, 1000000, 1000000), 147.0, 1e-9);
}

TEST(FdBits, SixtyFourBytePayloadByHand) {
  // ESI + DLC + 512 data = 517; stuffed region 17 + 517 = 534: floor(533 / 4) = 133,
  // 4 in the arbitration phase -> 129; stuff count 4 + CRC-21 (> 16 bytes) = 25,
  // fixed stuff 1 + (25 - 1) / 4 = 7. Data = 517 + 129 + 25 + 7 = 678 bits:
  // 34 us + 678 / 5 us = 169.6 us (SLAVE_STATE, BOX_TRACE).
  const FdBitCount b = fd_frame_bits(64);
  EXPECT_EQ(b.data_stuff, 129U);
  EXPECT_EQ(b.crc, 21U);
  EXPECT_EQ(b.crc_fixed_stuff, 7U);
  EXPECT_EQ(b.data_bits(), 678U);
  EXPECT_EQ(b.arb_bits(), 34U);
  EXPECT_NEAR(frame_time_us(b, 1000000, 5000000), 169.6, 1e-9);
}

TEST(FdBits, CrcLengthSwitchesAboveSixteenBytes) {
  // 16 bytes: 133 + floor(149/4) - 4 = 33 stuff + 4 + 17 + 6 = 193.
  EXPECT_EQ(fd_frame_bits(16).crc, 17U);
  EXPECT_EQ(fd_frame_bits(16).data_bits(), 193U);
  // 20 bytes: 165 + floor(181/4) - 4 = 41 stuff + 4 + 21 + 7 = 238.
  EXPECT_EQ(fd_frame_bits(20).crc, 21U);
  EXPECT_EQ(fd_frame_bits(20).data_bits(), 238U);
  // 24 bytes (OPERATOR_CMD, KEY_HELLO_*): 197 + 49 + 4 + 21 + 7 = 278 -> 34 + 55.6 = 89.6 us.
  EXPECT_EQ(fd_frame_bits(24).data_bits(), 278U);
  EXPECT_NEAR(frame_time_us(fd_frame_bits(24), 1000000, 5000000), 89.6, 1e-9);
}

TEST(FdBits, ThirtyTwoBytePayloadByHand) {
  // The v2 commands (MASTER_CMD, SLAVE_CMD) and KEY_SESSION:
  //   ESI 1 + DLC 4 + 32 x 8 data                                     = 261
  //   stuffed region SOF..data = 17 + 261 = 278 bits: floor(277 / 4) = 69,
  //   4 of them in the arbitration phase                              -> 65
  //   stuff count 4 + CRC-21 (> 16 bytes)                             = 25
  //   fixed stuff bits: 1 + (25 - 1) / 4                              =  7
  //                                         data = 261 + 65 + 25 + 7 = 358
  // At 1 Mbit/s and 5 Mbit/s: 34 us + 358 / 5 us = 105.6 us.
  const FdBitCount b = fd_frame_bits(32);
  EXPECT_EQ(b.payload_bytes, 32U);
  EXPECT_EQ(b.data_fields, 261U);
  EXPECT_EQ(b.data_stuff, 65U);
  EXPECT_EQ(b.crc, 21U);
  EXPECT_EQ(b.crc_fixed_stuff, 7U);
  EXPECT_EQ(b.data_bits(), 358U);
  EXPECT_EQ(b.arb_bits(), 34U);
  EXPECT_NEAR(frame_time_us(b, 1000000, 5000000), 105.6, 1e-9);
}

TEST(FdBits, FrameSetLengthsAreTheV2Table) {
  // The bus load below is computed for these lengths (DESIGN.md "Frames v2"):
  // a change of the table must show up here and in the figures.
  EXPECT_EQ(proto::message(proto::Msg::kMasterCmd).len, 32U);
  EXPECT_EQ(proto::message(proto::Msg::kSlaveCmd).len, 32U);
  EXPECT_EQ(proto::message(proto::Msg::kMasterState).len, 64U);
  EXPECT_EQ(proto::message(proto::Msg::kSlaveState).len, 64U);
  EXPECT_EQ(proto::message(proto::Msg::kOperatorCmd).len, 24U);
  EXPECT_EQ(proto::message(proto::Msg::kBoxStatus).len, 64U);
  EXPECT_EQ(proto::message(proto::Msg::kBoxTrace).len, 64U);
  for (std::size_t i = 0; i < proto::kMessageCount; ++i) {
    EXPECT_TRUE(is_fd_length(proto::messages()[i].len)) << proto::messages()[i].name;
  }
}

TEST(FdBits, LengthsBetweenDlcStepsArePadded) {
  EXPECT_TRUE(is_fd_length(48));
  EXPECT_FALSE(is_fd_length(9));
  EXPECT_EQ(fd_frame_bits(9).payload_bytes, 12U);
  EXPECT_EQ(fd_frame_bits(33).payload_bytes, 48U);
  EXPECT_EQ(fd_frame_bits(200).payload_bytes, 64U);
}

TEST(BusLoad, StatusRateFollowsTheBoxPeriod) {
  LoadConfig cfg;
  EXPECT_DOUBLE_EQ(message_rate_hz(proto::Msg::kMasterCmd, cfg), 1000.0);
  EXPECT_DOUBLE_EQ(message_rate_hz(proto::Msg::kBoxStatus, cfg), 100.0);
  cfg.period_us = 4000;  // the emulator profile: every round(10/4) = 3 cycles
  EXPECT_DOUBLE_EQ(message_rate_hz(proto::Msg::kMasterCmd, cfg), 250.0);
  EXPECT_NEAR(message_rate_hz(proto::Msg::kBoxStatus, cfg), 250.0 / 3.0, 1e-9);
  cfg.period_us = 20000;  // slower than 100 Hz: every cycle
  EXPECT_DOUBLE_EQ(message_rate_hz(proto::Msg::kBoxStatus, cfg), 50.0);
}

TEST(BusLoad, KeyHandshakeIsOutsideTheControlPhase) {
  // KEY_HELLO_* and KEY_SESSION run outside ENGAGE/ACTIVE only: no load in
  // the budget, and no frame of theirs on any bus of the report.
  const LoadConfig cfg;
  for (const proto::Msg m : {proto::Msg::kKeyHelloMaster, proto::Msg::kKeyHelloSlave, proto::Msg::kKeyHelloConsole,
                             proto::Msg::kKeySession}) {
    EXPECT_EQ(message_rate_hz(m, cfg), 0.0) << proto::message(m).name;
  }
  for (const bool shared : {false, true}) {
    LoadConfig c;
    c.shared = shared;
    for (const BusLoad& bus : compute_load(c).buses) {
      for (const FrameLoad& f : bus.frames) {
        EXPECT_GT(f.rate_hz, 0.0) << bus.name << " " << proto::message(f.msg).name;
      }
    }
  }
}

TEST(BusLoad, DefaultParametersAreWithinBudget) {
  const SourceResult src = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/params.toml");
  ASSERT_TRUE(src.ok());
  const Params& p = src.params;
  EXPECT_EQ(p.bus.arb_bitrate_bps, 1000000U);
  EXPECT_EQ(p.bus.data_bitrate_bps, 5000000U);
  LoadConfig cfg;
  cfg.arb_bps = p.bus.arb_bitrate_bps;
  cfg.data_bps = p.bus.data_bitrate_bps;
  cfg.period_us = p.loop.period_us;
  cfg.trace_decimation = p.trace.decimation;  // as cutbox-busload --params

  const LoadReport sep = compute_load(cfg);
  ASSERT_EQ(sep.buses.size(), 2U);
  EXPECT_TRUE(sep.ok());
  // Frames v2 at 1 Mbit/s / 5 Mbit/s, 1 kHz (frame times from the tests above):
  //   MASTER_CMD / SLAVE_CMD      32 bytes  105.6 us x 1000 Hz = 0.1056
  //   MASTER_STATE / SLAVE_STATE  64 bytes  169.6 us x 1000 Hz = 0.1696
  //   BOX_STATUS                  64 bytes  169.6 us x  100 Hz = 0.01696
  //   OPERATOR_CMD                24 bytes   89.6 us x   10 Hz = 0.000896
  // master: 0.1056 + 0.1696 + 0.01696 + 0.000896 = 0.293056 = 29.31 % (budget 30 %)
  EXPECT_NEAR(sep.buses[0].load, 0.1056 + 0.1696 + 0.01696 + 0.000896, 1e-9);
  EXPECT_NEAR(sep.buses[0].load, 0.293056, 1e-9);
  // slave: the same frame sizes and rates: 29.31 %
  EXPECT_NEAR(sep.buses[1].load, 0.1056 + 0.1696 + 0.01696 + 0.000896, 1e-9);
  EXPECT_LE(sep.buses[0].load, kBudgetSeparate);
  EXPECT_LE(sep.buses[1].load, kBudgetSeparate);

  cfg.shared = true;
  cfg.trace = true;
  const LoadReport shared = compute_load(cfg);
  ASSERT_EQ(shared.buses.size(), 2U);  // shared + trace
  // shared: both commands and both states, BOX_STATUS once, OPERATOR_CMD:
  //   2 x 0.1056 + 2 x 0.1696 + 0.01696 + 0.000896 = 0.568256 = 56.83 % (budget 60 %)
  EXPECT_NEAR(shared.buses[0].load, 2 * 0.1056 + 2 * 0.1696 + 0.01696 + 0.000896, 1e-9);
  EXPECT_NEAR(shared.buses[0].load, 0.568256, 1e-9);
  EXPECT_TRUE(shared.ok());
  EXPECT_EQ(shared.buses[1].name, "trace");
  EXPECT_EQ(shared.buses[1].budget, 0.0);  // outside the control budget: no verdict
  // trace: BOX_TRACE 64 bytes, 169.6 us every trace.decimation cycles
  EXPECT_NEAR(shared.buses[1].load, 0.1696 / static_cast<double>(p.trace.decimation), 1e-9);
}

TEST(BusLoad, SlowDataPhaseIsOverBudget) {
  LoadConfig cfg;
  cfg.data_bps = 1000000;  // no bit-rate switch gain
  const LoadReport r = compute_load(cfg);
  EXPECT_FALSE(r.ok());
  EXPECT_FALSE(r.buses[1].ok());
}

}  // namespace
}  // namespace cutbox::busload
