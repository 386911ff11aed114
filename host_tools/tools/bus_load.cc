#include "tools/bus_load.h"

#include <algorithm>
#include <array>

namespace cutbox::busload {
namespace {

constexpr std::array<std::uint32_t, 16> kFdLengths = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};

// ISO 11898-1:2015 field widths (see bus_load.h).
constexpr std::uint32_t kArbHeader = 1 + 11 + 1 + 1 + 1 + 1 + 1;  // SOF ID RRS IDE FDF res BRS
constexpr std::uint32_t kArbTail = 1 + 1 + 1 + 7 + 3;             // CRC delim, ACK, ACK delim, EOF, IFS
constexpr std::uint32_t kEsiDlc = 1 + 4;
constexpr std::uint32_t kStuffCount = 4;

/// Worst-case dynamic stuff bits over a run of n bits: floor((n - 1) / 4).
constexpr std::uint32_t worst_stuff(std::uint32_t n) { return n == 0 ? 0 : (n - 1) / 4; }

/// Fixed stuff bits of a CRC field of `bits` bits (stuff count + CRC): one
/// before the first bit and one after every 4 bits.
constexpr std::uint32_t fixed_stuff(std::uint32_t bits) { return 1 + (bits - 1) / 4; }

static_assert(fixed_stuff(kStuffCount + 17) == 6, "ISO 11898-1: CRC-17 field has 6 fixed stuff bits");
static_assert(fixed_stuff(kStuffCount + 21) == 7, "ISO 11898-1: CRC-21 field has 7 fixed stuff bits");

}  // namespace

bool is_fd_length(std::uint32_t payload_bytes) noexcept {
  return std::find(kFdLengths.begin(), kFdLengths.end(), payload_bytes) != kFdLengths.end();
}

FdBitCount fd_frame_bits(std::uint32_t payload_bytes) noexcept {
  std::uint32_t n = 64;
  for (const std::uint32_t l : kFdLengths) {
    if (l >= payload_bytes) {
      n = l;
      break;
    }
  }
  FdBitCount b;
  b.payload_bytes = n;
  b.arb_header = kArbHeader;
  b.arb_stuff = worst_stuff(kArbHeader);
  b.arb_tail = kArbTail;
  b.data_fields = kEsiDlc + 8 * n;
  b.data_stuff = worst_stuff(kArbHeader + b.data_fields) - b.arb_stuff;
  b.stuff_count = kStuffCount;
  b.crc = n <= 16 ? 17 : 21;
  b.crc_fixed_stuff = fixed_stuff(b.stuff_count + b.crc);
  return b;
}

double frame_time_us(const FdBitCount& b, std::uint32_t arb_bps, std::uint32_t data_bps) noexcept {
  return static_cast<double>(b.arb_bits()) * 1e6 / static_cast<double>(arb_bps) +
         static_cast<double>(b.data_bits()) * 1e6 / static_cast<double>(data_bps);
}

double message_rate_hz(proto::Msg m, const LoadConfig& cfg) noexcept {
  const double cycle_hz = 1e6 / static_cast<double>(cfg.period_us);
  switch (m) {
    case proto::Msg::kMasterCmd:
    case proto::Msg::kSlaveCmd:
    case proto::Msg::kMasterState:
    case proto::Msg::kSlaveState:
      return cycle_hz;
    case proto::Msg::kOperatorCmd:
      return cfg.operator_hz;
    case proto::Msg::kBoxStatus: {
      // As Box: every max(1, round(10000 us / period)) cycles.
      const std::uint32_t every = std::max<std::uint32_t>(1U, (10000U + cfg.period_us / 2U) / cfg.period_us);
      return cycle_hz / static_cast<double>(every);
    }
    case proto::Msg::kBoxTrace:
      return cycle_hz / static_cast<double>(std::max<std::uint32_t>(1U, cfg.trace_decimation));
    case proto::Msg::kKeyHelloMaster:
    case proto::Msg::kKeyHelloSlave:
    case proto::Msg::kKeyHelloConsole:
    case proto::Msg::kKeySession:
      // The key handshake runs outside ENGAGE/ACTIVE only (DESIGN.md "Security
      // profile"): no load in the control phase this budget is about.
      return 0.0;
  }
  return 0.0;
}

namespace {

BusLoad make_bus(const char* name, std::initializer_list<proto::Msg> msgs, double budget, const LoadConfig& cfg) {
  BusLoad bus;
  bus.name = name;
  bus.budget = budget;
  for (const proto::Msg m : msgs) {
    FrameLoad f;
    f.msg = m;
    f.bits = fd_frame_bits(proto::message(m).len);
    f.time_us = frame_time_us(f.bits, cfg.arb_bps, cfg.data_bps);
    f.rate_hz = message_rate_hz(m, cfg);
    f.load = f.time_us * 1e-6 * f.rate_hz;
    bus.load += f.load;
    bus.frames.push_back(f);
  }
  return bus;
}

}  // namespace

bool LoadReport::ok() const noexcept {
  return std::all_of(buses.begin(), buses.end(), [](const BusLoad& b) { return b.ok(); });
}

LoadReport compute_load(const LoadConfig& cfg) {
  using proto::Msg;
  LoadReport r;
  if (cfg.shared) {
    // Box with BoxConfig::shared_bus: BOX_STATUS once, on the one bus.
    r.buses.push_back(make_bus(
        "shared",
        {Msg::kMasterCmd, Msg::kSlaveCmd, Msg::kMasterState, Msg::kSlaveState, Msg::kBoxStatus, Msg::kOperatorCmd},
        kBudgetShared, cfg));
  } else {
    r.buses.push_back(make_bus("master", {Msg::kMasterCmd, Msg::kMasterState, Msg::kBoxStatus, Msg::kOperatorCmd},
                               kBudgetSeparate, cfg));
    r.buses.push_back(make_bus("slave", {Msg::kSlaveCmd, Msg::kSlaveState, Msg::kBoxStatus, Msg::kOperatorCmd},
                               kBudgetSeparate, cfg));
  }
  if (cfg.trace) {
    r.buses.push_back(make_bus("trace", {Msg::kBoxTrace}, 0.0, cfg));
  }
  return r;
}

}  // namespace cutbox::busload
