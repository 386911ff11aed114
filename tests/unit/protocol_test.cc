// The CAN FD protocol: the table (proto::messages()), the fixed-point codec,
// the E2E header, the typed node codec, and Box fed bad frames (counted,
// judged, faulted beyond e2e.bad_max, never crashing) plus a fuzz-ish loop of
// random frames with the output invariants. The Box runs keyed
// (tests/unit/box_keys_rig.h): its nodes key on the first step and seal every
// state, the console seals its requests; the attacks on authentication are
// tests/unit/box_auth_test.cc.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <iterator>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "box_keys_rig.h"
#include "cutbox/box.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::MessageDef;
using proto::Msg;
using proto::SignalDef;

constexpr std::array<std::uint8_t, 16> kFdLengths = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};

double unit(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11U) * 0x1.0p-53; }

/// Independent bitwise CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no
/// reflection, xorout 0), written here from the definition.
std::uint16_t ref_crc(const std::vector<std::uint8_t>& bytes) {
  std::uint32_t crc = 0xFFFF;
  for (const std::uint8_t byte : bytes) {
    for (int b = 7; b >= 0; --b) {
      const std::uint32_t in = (static_cast<std::uint32_t>(byte) >> static_cast<unsigned>(b)) & 1U;
      const std::uint32_t top = (crc >> 15U) & 1U;
      crc = (crc << 1U) & 0xFFFFU;
      if ((in ^ top) != 0U) {
        crc ^= 0x1021U;
      }
    }
  }
  return static_cast<std::uint16_t>(crc);
}

// ----------------------------------------------------------------- CRC

TEST(Crc16CcittFalse, CheckValueOver123456789) {
  const char* s = "123456789";
  EXPECT_EQ(proto::crc16_ccitt_false(reinterpret_cast<const std::uint8_t*>(s), 9), 0x29B1);
  // Continuation: the same CRC in two pieces.
  const std::uint16_t head = proto::crc16_ccitt_false(reinterpret_cast<const std::uint8_t*>(s), 4);
  EXPECT_EQ(proto::crc16_ccitt_false(reinterpret_cast<const std::uint8_t*>(s) + 4, 5, head), 0x29B1);
  EXPECT_EQ(ref_crc({'1', '2', '3', '4', '5', '6', '7', '8', '9'}), 0x29B1);
  EXPECT_EQ(proto::crc16_ccitt_false(nullptr, 0), 0xFFFF);  // init, nothing read
}

TEST(Crc16CcittFalse, TheTableCrcIsTheBitwiseOneOnRandomBytesOfEveryLength) {
  std::mt19937_64 rng(16);
  for (int trial = 0; trial < 200; ++trial) {
    for (const std::uint8_t len : kFdLengths) {
      std::vector<std::uint8_t> bytes(len);
      for (auto& b : bytes) {
        b = static_cast<std::uint8_t>(rng());
      }
      ASSERT_EQ(proto::crc16_ccitt_false(bytes.data(), bytes.size()), ref_crc(bytes)) << "length " << int{len};
    }
  }
}

// ----------------------------------------------------------------- packing

/// Bit by bit, from the DBC's definition of a little-endian signal: bit i of
/// the raw value is frame bit start + i (byte (start + i) / 8, bit (start + i) % 8).
void ref_put(std::uint8_t* data, std::uint32_t start, std::uint32_t length, std::uint64_t raw) {
  for (std::uint32_t i = 0; i < length; ++i) {
    const std::uint32_t bit = start + i;
    const auto mask = static_cast<std::uint8_t>(1U << (bit % 8U));
    data[bit / 8U] = ((raw >> i) & 1U) != 0 ? static_cast<std::uint8_t>(data[bit / 8U] | mask)
                                            : static_cast<std::uint8_t>(data[bit / 8U] & ~mask);
  }
}

TEST(Packing, ByteWisePutAndGetMatchTheBitwiseDefinitionAndTouchNothingElse) {
  std::mt19937_64 rng(17);
  for (int trial = 0; trial < 20000; ++trial) {
    SignalDef s{};
    s.length = static_cast<std::uint8_t>(1U + rng() % 64U);
    s.start_bit = static_cast<std::uint16_t>(rng() % (512U - s.length + 1U));
    const std::uint64_t raw = rng();
    std::array<std::uint8_t, 64> got{};
    for (auto& b : got) {
      b = static_cast<std::uint8_t>(rng());
    }
    std::array<std::uint8_t, 64> want = got;
    proto::put_raw(got.data(), s, raw);
    ref_put(want.data(), s.start_bit, s.length, raw);
    ASSERT_EQ(got, want) << "start " << s.start_bit << " length " << s.length;
    const std::uint64_t mask = s.length == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << s.length) - 1U;
    ASSERT_EQ(proto::get_raw(got.data(), s), raw & mask) << "start " << s.start_bit << " length " << s.length;
  }
}

// ----------------------------------------------------------------- the table

TEST(ProtocolTable, MessagesAreUniqueValidFdAndCarryTheE2eHeader) {
  std::set<std::uint32_t> ids;
  std::set<std::uint16_t> data_ids;
  for (std::size_t k = 0; k < proto::kMessageCount; ++k) {
    const MessageDef& m = proto::messages()[k];
    SCOPED_TRACE(m.name);
    EXPECT_EQ(&proto::message(static_cast<Msg>(k)), &m);
    EXPECT_EQ(proto::message_index(m.id), k);
    EXPECT_LE(m.id, 0x7FFU) << "11-bit IDs";
    EXPECT_TRUE(ids.insert(m.id).second) << "duplicate ID";
    EXPECT_TRUE(data_ids.insert(m.data_id).second) << "duplicate E2E data ID";
    EXPECT_NE(std::find(kFdLengths.begin(), kFdLengths.end(), m.len), kFdLengths.end()) << "not an FD length";
    ASSERT_GE(m.signal_count, 2);
    EXPECT_STREQ(m.signals[proto::sig::kCrc].name, "E2E_CRC");
    EXPECT_EQ(m.signals[proto::sig::kCrc].start_bit, 0);
    EXPECT_EQ(m.signals[proto::sig::kCrc].length, 16);
    EXPECT_STREQ(m.signals[proto::sig::kCounter].name, "E2E_Counter");
    EXPECT_EQ(m.signals[proto::sig::kCounter].start_bit, 16);
    EXPECT_EQ(m.signals[proto::sig::kCounter].length, 8);
  }
  EXPECT_EQ(proto::message_index(0x7FF), proto::kMessageCount);
  // Signal counts as the sig:: indices promise.
  EXPECT_EQ(proto::message(Msg::kMasterCmd).signal_count, proto::sig::cmd::kCount);
  EXPECT_EQ(proto::message(Msg::kSlaveCmd).signal_count, proto::sig::cmd::kCount);
  EXPECT_EQ(proto::message(Msg::kMasterState).signal_count, proto::sig::state::kMasterCount);
  EXPECT_EQ(proto::message(Msg::kSlaveState).signal_count, proto::sig::state::kSlaveCount);
  EXPECT_EQ(proto::message(Msg::kOperatorCmd).signal_count, proto::sig::op::kCount);
  EXPECT_EQ(proto::message(Msg::kBoxStatus).signal_count, proto::sig::status::kCount);
  EXPECT_EQ(proto::message(Msg::kBoxTrace).signal_count, proto::sig::trace::kCount);
}

/// The pages of a message: {0} when it is not multiplexed, else every page a signal names.
std::set<int> pages_of(const MessageDef& m) {
  std::set<int> pages;
  for (std::size_t i = 0; i < m.signal_count; ++i) {
    if (m.signals[i].mux >= 0) {
      pages.insert(m.signals[i].mux);
    }
  }
  if (pages.empty()) {
    pages.insert(0);
  }
  return pages;
}

bool on_page(const SignalDef& s, int page) { return s.mux < 0 || s.mux == page; }

TEST(ProtocolTable, SignalsDoNotOverlapAndFitTheMessage) {
  for (const MessageDef& m : proto::messages()) {
    std::set<std::string> names;
    int selectors = 0;
    for (std::size_t i = 0; i < m.signal_count; ++i) {
      EXPECT_TRUE(names.insert(m.signals[i].name).second) << m.name << "." << m.signals[i].name << " twice";
      selectors += m.signals[i].mux == proto::kMuxSelector ? 1 : 0;
    }
    EXPECT_LE(selectors, 1) << m.name;
    EXPECT_EQ(selectors == 1, pages_of(m).size() > 1) << m.name << ": a selector exactly when there are pages";
    for (const int page : pages_of(m)) {
      std::array<int, 512> owner{};
      owner.fill(-1);
      for (std::size_t i = 0; i < m.signal_count; ++i) {
        const SignalDef& s = m.signals[i];
        if (!on_page(s, page)) {
          continue;
        }
        SCOPED_TRACE(std::string(m.name) + "." + s.name + " page " + std::to_string(page));
        ASSERT_GE(s.length, 1);
        ASSERT_LE(s.length, 32);
        ASSERT_LE(s.start_bit + s.length, 8U * m.len) << "does not fit " << static_cast<int>(m.len) << " bytes";
        for (unsigned b = s.start_bit; b < s.start_bit + s.length; ++b) {
          EXPECT_EQ(owner[b], -1) << "bit " << b << " also belongs to " << m.signals[owner[b]].name;
          owner[b] = static_cast<int>(i);
        }
      }
    }
    for (std::size_t i = 0; i < m.signal_count; ++i) {
      const SignalDef& s = m.signals[i];
      SCOPED_TRACE(std::string(m.name) + "." + s.name);
      EXPECT_GT(s.scale, 0.0);
      // The documented range lies inside the raw range.
      const double lo = s.is_signed ? -std::ldexp(1.0, s.length - 1) + (s.has_na ? 1.0 : 0.0) : 0.0;
      const double hi = s.is_signed ? std::ldexp(1.0, s.length - 1) - 1.0 : std::ldexp(1.0, s.length) - 1.0;
      EXPECT_GE(s.min, lo * s.scale + s.offset - 1e-9 * std::abs(lo * s.scale));
      EXPECT_LE(s.max, hi * s.scale + s.offset + 1e-9 * std::abs(hi * s.scale));
      EXPECT_LT(s.min, s.max);
      EXPECT_FALSE(s.has_na && !s.is_signed) << "NA is the most negative raw of a signed signal";
      if (s.value_table != nullptr) {
        std::size_t n = 0;
        const proto::ValueTable* t = proto::value_tables(&n);
        bool found = false;
        for (std::size_t k = 0; k < n; ++k) {
          found = found || std::string(t[k].name) == s.value_table;
        }
        EXPECT_TRUE(found) << "value table " << s.value_table;
      }
    }
  }
}

TEST(ProtocolTable, ResolutionsMeetTheDesign) {
  // DESIGN.md: positions 32-bit at 1 um or finer, yaw 1 urad or finer, forces 1 mN or finer.
  const MessageDef& st = proto::message(Msg::kSlaveState);
  namespace k = proto::sig::state;
  for (const std::size_t i : {k::kPx, k::kPy, k::kPz}) {
    EXPECT_EQ(st.signals[i].length, 32);
    EXPECT_LE(st.signals[i].scale, 1e-6);
  }
  EXPECT_LE(st.signals[k::kPa].scale, 1e-6);
  for (const std::size_t i : {k::kFx, k::kFy, k::kFz}) {
    EXPECT_LE(st.signals[i].scale, 1e-3);
  }
  const MessageDef& cmd = proto::message(Msg::kMasterCmd);
  EXPECT_LE(cmd.signals[proto::sig::cmd::kFx].scale, 1e-3);
}

// ----------------------------------------------------------------- codec

/// A physical value drawn inside the signal's documented range.
double draw(const SignalDef& s, std::mt19937_64& rng) {
  switch (rng() % 4U) {
    case 0:
      return s.min + (s.max - s.min) * unit(rng);
    case 1: {
      const double v = (2.0 * unit(rng) - 1.0) * std::pow(10.0, -6.0 * unit(rng));
      return std::min(s.max, std::max(s.min, v));
    }
    case 2:
      return s.min;
    default:
      return s.max;
  }
}

TEST(Codec, EverySignalRoundTripsWithinOneStep) {
  std::mt19937_64 rng(7);
  for (std::size_t k = 0; k < proto::kMessageCount; ++k) {
    const auto m = static_cast<Msg>(k);
    const MessageDef& def = proto::message(m);
    const std::set<int> pages = pages_of(def);
    const std::size_t sel = proto::mux_selector(def);
    for (int trial = 0; trial < 400; ++trial) {
      const int page = *std::next(pages.begin(), trial % static_cast<int>(pages.size()));
      std::array<double, 64> in{};
      for (std::size_t i = 2; i < def.signal_count; ++i) {
        in[i] = draw(def.signals[i], rng);
      }
      if (sel < def.signal_count) {
        in[sel] = page;
      }
      CanFrame f;
      proto::encode(m, in.data(), static_cast<std::uint8_t>(trial), &f);
      ASSERT_EQ(proto::check_integrity(def, f), proto::Integrity::kOk);
      std::array<double, 64> out{};
      proto::decode(m, f, out.data());
      for (std::size_t i = 2; i < def.signal_count; ++i) {
        const SignalDef& s = def.signals[i];
        if (!on_page(s, page)) {
          EXPECT_TRUE(std::isnan(out[i])) << def.name << "." << s.name << " is not on page " << page;
          continue;
        }
        ASSERT_TRUE(std::isfinite(out[i])) << def.name << "." << s.name;
        EXPECT_LE(std::abs(out[i] - in[i]), 0.5 * s.scale * (1.0 + 1e-9) + 1e-15 * std::abs(in[i]))
            << def.name << "." << s.name << " in " << in[i] << " out " << out[i];
      }
      EXPECT_EQ(out[proto::sig::kCounter], static_cast<double>(static_cast<std::uint8_t>(trial)));
    }
  }
}

TEST(Codec, SaturatesAtTheRawRangeAndKeepsNaForNaN) {
  for (const MessageDef& def : proto::messages()) {
    for (std::size_t i = 2; i < def.signal_count; ++i) {
      const SignalDef& s = def.signals[i];
      SCOPED_TRACE(std::string(def.name) + "." + s.name);
      const double hi_raw = s.is_signed ? std::ldexp(1.0, s.length - 1) - 1.0 : std::ldexp(1.0, s.length) - 1.0;
      const double lo_raw = s.is_signed ? -std::ldexp(1.0, s.length - 1) + (s.has_na ? 1.0 : 0.0) : 0.0;
      const double big = std::abs(s.max) * 1e3 + 1e3;
      EXPECT_DOUBLE_EQ(proto::to_physical(s, proto::to_raw(s, big)), hi_raw * s.scale + s.offset);
      EXPECT_DOUBLE_EQ(proto::to_physical(s, proto::to_raw(s, std::numeric_limits<double>::infinity())),
                       hi_raw * s.scale + s.offset);
      // Saturating low never produces the NA raw value.
      const double low = proto::to_physical(s, proto::to_raw(s, -big));
      EXPECT_FALSE(std::isnan(low));
      EXPECT_DOUBLE_EQ(low, lo_raw * s.scale + s.offset);
      EXPECT_FALSE(std::isnan(proto::to_physical(s, proto::to_raw(s, -std::numeric_limits<double>::infinity()))));
      const double nan_back = proto::to_physical(s, proto::to_raw(s, std::nan("")));
      if (s.has_na) {
        EXPECT_TRUE(std::isnan(nan_back));
        EXPECT_EQ(proto::to_raw(s, std::nan("")), std::uint64_t{1} << (s.length - 1U)) << "the most negative raw";
      } else {
        EXPECT_EQ(nan_back, s.offset) << "no NA: NaN encodes as raw 0";
      }
    }
  }
  // The NA raw decodes to NaN wherever it sits in a frame.
  CanFrame f;
  std::array<double, 64> v{};
  v[proto::sig::state::kPy] = std::nan("");
  v[proto::sig::state::kFz] = std::nan("");
  proto::encode(Msg::kSlaveState, v.data(), 0, &f);
  std::array<double, 64> out{};
  proto::decode(Msg::kSlaveState, f, out.data());
  EXPECT_TRUE(std::isnan(out[proto::sig::state::kPy]));
  EXPECT_TRUE(std::isnan(out[proto::sig::state::kFz]));
  EXPECT_EQ(out[proto::sig::state::kPx], 0.0);
}

TEST(Codec, CounterAndCrcPlacement) {
  std::mt19937_64 rng(11);
  for (std::size_t k = 0; k < proto::kMessageCount; ++k) {
    const auto m = static_cast<Msg>(k);
    const MessageDef& def = proto::message(m);
    SCOPED_TRACE(def.name);
    std::array<double, 64> in{};
    for (std::size_t i = 2; i < def.signal_count; ++i) {
      in[i] = draw(def.signals[i], rng);
    }
    in[proto::sig::kCrc] = 1234.0;  // ignored by encode
    in[proto::sig::kCounter] = 77.0;
    CanFrame f;
    proto::encode(m, in.data(), 0xA5, &f);
    EXPECT_EQ(f.id, def.id);
    EXPECT_EQ(f.len, def.len);
    EXPECT_TRUE(f.fd);
    EXPECT_TRUE(f.brs);
    EXPECT_EQ(f.data[2], 0xA5) << "counter in byte 2";
    // CRC in bytes 0-1, little-endian, over bytes 2..len-1 then the data ID low byte first.
    std::vector<std::uint8_t> covered(f.data.begin() + 2, f.data.begin() + def.len);
    covered.push_back(static_cast<std::uint8_t>(def.data_id & 0xFFU));
    covered.push_back(static_cast<std::uint8_t>(def.data_id >> 8U));
    const std::uint16_t crc = ref_crc(covered);
    EXPECT_EQ(f.data[0], crc & 0xFFU);
    EXPECT_EQ(f.data[1], crc >> 8U);
    EXPECT_EQ(proto::e2e_crc(def, f.data.data()), crc);
    for (std::size_t b = def.len; b < f.data.size(); ++b) {
      EXPECT_EQ(f.data[b], 0) << "padding beyond len";
    }
    // Every single-bit error is caught (CRC-16 detects all of them).
    for (std::size_t bit = 0; bit < std::size_t{8} * def.len; ++bit) {
      CanFrame g = f;
      g.data[bit / 8U] = static_cast<std::uint8_t>(g.data[bit / 8U] ^ (1U << (bit % 8U)));
      ASSERT_EQ(proto::check_integrity(def, g), proto::Integrity::kBadCrc) << "bit " << bit;
    }
    // The same payload under another message's data ID is not valid (masquerade).
    const MessageDef& other = proto::messages()[(k + 1) % proto::kMessageCount];
    if (other.len == def.len) {
      EXPECT_EQ(proto::check_integrity(other, f), proto::Integrity::kBadCrc);
    }
    CanFrame shorter = f;
    shorter.len = static_cast<std::uint8_t>(def.len - 1);
    EXPECT_EQ(proto::check_integrity(def, shorter), proto::Integrity::kBadLength);
    CanFrame classic = f;
    classic.fd = false;
    EXPECT_EQ(proto::check_integrity(def, classic), proto::Integrity::kBadLength);
  }
}

// ----------------------------------------------------------------- node codec

TEST(NodeCodec, CommandRoundTrip) {
  for (const Msg which : {Msg::kMasterCmd, Msg::kSlaveCmd}) {
    proto::CommandView c;
    c.enable = true;
    c.box_state = State::kActive;
    c.cycle = 0xDEADBEEFU;
    c.wrench = Vec4(1.2345, -9.8765, 0.0001, -0.12345);
    CanFrame f;
    proto::encode_command(which, c, 42, &f);
    EXPECT_EQ(f.data[2], 42);
    proto::CommandView d;
    ASSERT_EQ(proto::decode_command(f, which, &d), proto::Integrity::kOk);
    EXPECT_TRUE(d.enable);
    EXPECT_EQ(d.box_state, State::kActive);
    EXPECT_EQ(d.cycle, 0xDEADBEEFU);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(d.wrench(i), c.wrench(i), 0.5e-4 + 1e-12);
    }
    EXPECT_NEAR(d.wrench(3), c.wrench(3), 0.5e-5 + 1e-12);
    // The other command's decoder refuses it.
    const Msg other = which == Msg::kMasterCmd ? Msg::kSlaveCmd : Msg::kMasterCmd;
    EXPECT_NE(proto::decode_command(f, other, &d), proto::Integrity::kOk);
  }
}

TEST(NodeCodec, StateRoundTripBothRoles) {
  for (const Msg which : {Msg::kMasterState, Msg::kSlaveState}) {
    proto::StateView s;
    s.state.pose = Vec4(0.1234567, -0.0500001, 0.0123456, 3.1415926);
    s.state.vel = Vec4(0.05, -0.000001, 0.25, -1.5);
    s.state.wrench = Vec4(1.5, -2.25, 7.125, 0.03125);
    s.state.deadman = true;
    s.state.buttons = 0x5A;
    s.state.node_fault = true;
    s.state.node_fault_code = 0x33;
    s.enabled = true;
    s.echo_cycle = 123456789U;
    CanFrame f;
    proto::encode_state(which, s, 9, &f);
    proto::StateView d;
    ASSERT_EQ(proto::decode_state(f, which, &d), proto::Integrity::kOk);
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(d.state.pose(i), s.state.pose(i), 0.5e-7 + 1e-12);
      EXPECT_NEAR(d.state.vel(i), s.state.vel(i), 0.5e-6 + 1e-12);
    }
    if (which == Msg::kSlaveState) {
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(d.state.wrench(i), s.state.wrench(i), 0.5e-4 + 1e-12);
      }
      EXPECT_NEAR(d.state.wrench(3), s.state.wrench(3), 0.5e-5 + 1e-12);
    } else {
      EXPECT_EQ(d.state.wrench, Vec4::Zero()) << "the master carries no wrench";
    }
    EXPECT_TRUE(d.state.deadman);
    EXPECT_EQ(d.state.buttons, 0x5A);
    EXPECT_TRUE(d.state.node_fault);
    EXPECT_EQ(d.state.node_fault_code, 0x33);
    EXPECT_TRUE(d.enabled);
    EXPECT_EQ(d.echo_cycle, 123456789U);
  }
}

TEST(NodeCodec, OperatorStatusAndTraceRoundTrip) {
  proto::OperatorView o;
  o.request = RequestKind::kEngage;
  o.mode = Mode::kC;
  o.seq = 200;
  CanFrame f;
  proto::encode_operator(o, 3, &f);
  proto::OperatorView od;
  ASSERT_EQ(proto::decode_operator(f, &od), proto::Integrity::kOk);
  EXPECT_EQ(od.request, RequestKind::kEngage);
  EXPECT_EQ(od.mode, Mode::kC);
  EXPECT_EQ(od.seq, 200);

  namespace s = proto::sig::status;
  std::array<double, s::kCount> v{};
  v[s::kState] = 4;
  v[s::kMode] = 2;
  v[s::kPhase] = 1;
  v[s::kFaultCode] = 5;
  v[s::kEvent] = 21;
  v[s::kFaultSub] = 0x1234;
  v[s::kAbsent] = 3;
  v[s::kLimitFlags] = 0x1FF;
  v[s::kCycle] = 4000000000.0;
  v[s::kFaultCycle] = 3999999999.0;
  v[s::kMissed] = 17;
  v[s::kMasterAge] = 0.001;
  v[s::kSlaveAge] = 0.07;  // saturates at 65.535 ms
  v[s::kE2eBad] = 99;
  v[s::kWakeMax] = 0.000123;
  v[s::kWakeAvg] = 0.000012;
  v[s::kComputeMax] = 0.000045;
  v[s::kModeIgnored] = 7;
  v[s::kRxUnknown] = 8;
  v[s::kTxFailed] = 9;
  v[s::kMasterAgeCycles] = 1;
  v[s::kSlaveAgeCycles] = 255;
  proto::encode(Msg::kBoxStatus, v.data(), 0, &f);
  proto::StatusView st;
  ASSERT_EQ(proto::decode_status(f, &st), proto::Integrity::kOk);
  EXPECT_EQ(st.state, State::kFault);
  EXPECT_EQ(st.mode, Mode::kU);
  EXPECT_EQ(st.phase, EngagePhase::kAlign);
  EXPECT_EQ(st.fault, FaultCode::kSlaveE2e);
  EXPECT_EQ(st.event, Event::kRefusedBusError);
  EXPECT_EQ(st.fault_sub, 0x1234);
  EXPECT_EQ(st.absent_mask, 3);
  EXPECT_EQ(st.limit_flags, 0x1FF);
  EXPECT_EQ(st.cycle, 4000000000U);
  EXPECT_EQ(st.fault_cycle, 3999999999U);
  EXPECT_EQ(st.missed_deadlines, 17U);
  EXPECT_NEAR(st.master_age_s, 0.001, 1e-9);
  EXPECT_NEAR(st.slave_age_s, 0.065535, 1e-9);
  EXPECT_EQ(st.e2e_bad_total, 99U);
  EXPECT_NEAR(st.wake_latency_max_s, 0.000123, 1e-9);
  EXPECT_NEAR(st.wake_latency_avg_s, 0.000012, 1e-9);
  EXPECT_NEAR(st.compute_max_s, 0.000045, 1e-9);
  EXPECT_EQ(st.mode_change_ignored, 7);
  EXPECT_EQ(st.rx_unknown, 8);
  EXPECT_EQ(st.tx_failed, 9);
  EXPECT_EQ(st.master_age_cycles, 1);
  EXPECT_EQ(st.slave_age_cycles, 255);

  namespace t = proto::sig::trace;
  std::array<double, t::kCount> tv{};
  tv[t::kCycle] = 77;
  tv[t::kPx] = 0.1;
  tv[t::kPy] = -0.2;
  tv[t::kPz] = 0.03;
  tv[t::kPa] = 7.5;  // continuous yaw, beyond pi
  tv[t::kTcx] = 1.0;
  tv[t::kTcy] = -2.0;
  tv[t::kTca] = 0.25;
  tv[t::kDtot] = 0.004;
  tv[t::kPivot] = -0.3;
  tv[t::kRamp] = 0.5;
  tv[t::kFmx] = 3.0;
  tv[t::kFmy] = -4.0;
  tv[t::kFmz] = 5.0;
  tv[t::kMmz] = -0.6;
  proto::encode(Msg::kBoxTrace, tv.data(), 0, &f);
  proto::TraceView tr;
  ASSERT_EQ(proto::decode_trace(f, &tr), proto::Integrity::kOk);
  EXPECT_EQ(tr.cycle, 77U);
  EXPECT_NEAR(tr.trace.p_sd(3), 7.5, 1e-7);
  EXPECT_NEAR(tr.trace.tau_c(1), -2.0, 1e-4);
  EXPECT_NEAR(tr.trace.d_tot, 0.004, 1e-7);
  EXPECT_NEAR(tr.trace.pivot, -0.3, 1e-7);
  EXPECT_NEAR(tr.ramp, 0.5, 0.002);
  EXPECT_NEAR(tr.master_cmd(2), 5.0, 1e-4);
  EXPECT_NEAR(tr.master_cmd(3), -0.6, 1e-5);
  // A status frame is not a trace frame.
  proto::encode(Msg::kBoxStatus, v.data(), 0, &f);
  EXPECT_NE(proto::decode_trace(f, &tr), proto::Integrity::kOk);
}

TEST(NodeCodec, CounterCheckVerdicts) {
  proto::CounterCheck c;
  EXPECT_EQ(c.check(250, 3), E2eVerdict::kValid);  // the first frame syncs
  EXPECT_EQ(c.check(250, 3), E2eVerdict::kStale);
  EXPECT_EQ(c.check(251, 3), E2eVerdict::kValid);
  EXPECT_EQ(c.check(254, 3), E2eVerdict::kValid);     // +3: two lost, still valid
  EXPECT_EQ(c.check(1, 3), E2eVerdict::kValid);       // +3 across the wrap (modulo 256)
  EXPECT_EQ(c.check(5, 3), E2eVerdict::kBadCounter);  // +4: a jump
  EXPECT_EQ(c.check(6, 3), E2eVerdict::kValid);       // resynchronised on the jump
  c.reset();
  EXPECT_EQ(c.check(6, 3), E2eVerdict::kValid);  // after reset the first frame syncs again
}

// ----------------------------------------------------------------- Box fed bad frames

// The rig (tests/unit/box_keys_rig.h, test::BoxRig with its test::Nodes): a keyed Box, nodes that key through
// KEY_HELLO / KEY_SESSION on the first step and seal every later state, and a
// console that seals its requests with the console key of the box's Session.
using test::BoxRig;

TEST(BoxBadFrames, EachKindIsCountedAndNeverValid) {
  BoxRig r;
  r.step_good();  // BOOT -> IDLE
  r.step_good();
  ASSERT_EQ(r.status().state, State::kIdle);
  ASSERT_EQ(r.status().absent_mask, 0);

  // Wrong CRC.
  CanFrame f = r.nodes.master_frame();
  f.data[10] = static_cast<std::uint8_t>(f.data[10] ^ 0x01U);
  r.step({f, r.nodes.slave_frame()});
  EXPECT_EQ(r.bad(Msg::kMasterState), 1U);
  EXPECT_EQ(r.status().e2e_bad_total, 1U);

  // Repeated counter: stale, not bad.
  const CanFrame good = r.nodes.master_frame();
  r.step({good, r.nodes.slave_frame()});
  r.step({good, r.nodes.slave_frame()});
  EXPECT_EQ(r.stale(Msg::kMasterState), 1U);
  EXPECT_EQ(r.bad(Msg::kMasterState), 1U);
  EXPECT_EQ(r.status().e2e_bad_total, 1U);

  // Jumping counter: bad (then resynchronised: the next +1 is valid again).
  r.nodes.master_counter = static_cast<std::uint8_t>(r.nodes.master_counter + 10U);
  r.step_good();
  EXPECT_EQ(r.bad(Msg::kMasterState), 2U);
  r.step_good();
  EXPECT_EQ(r.bad(Msg::kMasterState), 2U);

  // Wrong length (one FD step short, CRC recomputed over what is sent).
  f = r.nodes.slave_frame();
  f.len = 48;
  r.step({r.nodes.master_frame(), f});
  EXPECT_EQ(r.bad(Msg::kSlaveState), 1U);

  // Classic (non-FD) frame of the right ID.
  f = r.nodes.slave_frame();
  f.fd = false;
  f.brs = false;
  f.len = 8;
  r.step({r.nodes.master_frame(), f});
  EXPECT_EQ(r.bad(Msg::kSlaveState), 2U);
  EXPECT_EQ(r.status().e2e_bad_total, 4U);

  // Unknown IDs: counted, ignored. An ID only the box sends (its own MASTER_CMD
  // received from the bus): another sender, counted apart, never a node's bad frame.
  CanFrame unknown;
  unknown.id = 0x7FF;
  unknown.len = 8;
  const Box::TxBatch& tx = r.step_good({unknown});
  const CanFrame echo = tx.frames[0];  // MASTER_CMD
  r.step_good({echo});
  EXPECT_EQ(r.box.counters().rx_unknown, 1U);
  EXPECT_EQ(r.box.counters().rx_foreign, 1U);
  EXPECT_TRUE(r.status().foreign);
  EXPECT_EQ(r.status().foreign_id, proto::kIdMasterCmd);
  EXPECT_EQ(r.status().e2e_bad_total, 4U);
  EXPECT_EQ(r.status().state, State::kIdle) << "4 bad frames are within e2e.bad_max";
  EXPECT_EQ(r.status().absent_mask, 0);
}

TEST(BoxBadFrames, MoreThanSixtyFourFramesInOneCycle) {
  BoxRig r;
  r.step_good();
  r.step_good();
  std::vector<CanFrame> burst;
  for (int i = 0; i < 70; ++i) {
    CanFrame u;
    u.id = 0x700;
    u.len = 8;
    burst.push_back(u);
  }
  r.step(burst);
  EXPECT_EQ(r.box.counters().rx_dropped, 6U);
  EXPECT_EQ(r.box.counters().rx_unknown, 64U);
  EXPECT_EQ(r.status().state, State::kIdle);

  // A babbling master: 20 valid frames in one cycle; 8 are judged, the rest
  // are bad (more than bad_max): MASTER_E2E with the babbling sub-code 5.
  std::vector<CanFrame> babble;
  babble.reserve(21);
  for (int i = 0; i < 20; ++i) {
    babble.push_back(r.nodes.master_frame());
  }
  babble.push_back(r.nodes.slave_frame());
  r.step(babble);
  EXPECT_EQ(r.status().state, State::kFault);
  EXPECT_EQ(r.status().fault, FaultCode::kMasterE2e);
  EXPECT_EQ(r.status().fault_sub, 5);
}

struct E2eCase {
  const char* name;
  bool slave;
  E2eVerdict kind;
};

class BoxE2eFault : public ::testing::TestWithParam<E2eCase> {};

TEST_P(BoxE2eFault, BeyondBadMaxInTheWindowLatchesWithTheSubCode) {
  const E2eCase c = GetParam();
  BoxRig r;
  const std::uint32_t bad_max = r.box.core().params().e2e.bad_max;
  r.step_good();
  r.step_good();
  auto bad_frame = [&]() {
    CanFrame f = c.slave ? r.nodes.slave_frame() : r.nodes.master_frame();
    switch (c.kind) {
      case E2eVerdict::kBadCrc:
        f.data[3] = static_cast<std::uint8_t>(f.data[3] ^ 0x80U);
        break;
      case E2eVerdict::kBadLength:
        f.len = 32;
        break;
      case E2eVerdict::kBadCounter:
        if (c.slave) {
          r.nodes.slave_counter = static_cast<std::uint8_t>(r.nodes.slave_counter + 50U);
        } else {
          r.nodes.master_counter = static_cast<std::uint8_t>(r.nodes.master_counter + 50U);
        }
        f = c.slave ? r.nodes.slave_frame() : r.nodes.master_frame();
        break;
      case E2eVerdict::kBadBus:
        f.iface = c.slave ? kBusMaster : kBusSlave;  // the node's ID on the other bus
        break;
      case E2eVerdict::kBadTwin:
      case E2eVerdict::kBadEcho:
      case E2eVerdict::kValid:
      case E2eVerdict::kStale:
      case E2eVerdict::kStaleEcho:
      case E2eVerdict::kDropped:
      case E2eVerdict::kBadMac:
      case E2eVerdict::kNotKeyed:
        break;  // not parameters of this test (tests of their own below; the MAC ones: box_auth_test)
    }
    return f;
  };
  for (std::uint32_t i = 0; i < bad_max; ++i) {
    const CanFrame b = bad_frame();
    r.step({b, c.slave ? r.nodes.master_frame() : r.nodes.slave_frame()});
    ASSERT_EQ(r.status().state, State::kIdle) << "bad frame " << i + 1 << " of bad_max " << bad_max;
  }
  const CanFrame b = bad_frame();
  const Box::TxBatch& tx = r.step({b, c.slave ? r.nodes.master_frame() : r.nodes.slave_frame()});
  EXPECT_EQ(r.status().state, State::kFault);
  EXPECT_EQ(r.status().fault, c.slave ? FaultCode::kSlaveE2e : FaultCode::kMasterE2e);
  EXPECT_EQ(r.status().fault_sub, static_cast<std::uint16_t>(c.kind));
  EXPECT_EQ(r.status().e2e_bad_total, bad_max + 1);
  // The fault goes out on BOX_STATUS in the same cycle, with its cycle number.
  bool status_seen = false;
  for (std::size_t i = 0; i < tx.count; ++i) {
    proto::StatusView sv;
    if (proto::decode_status(tx.frames[i], &sv) == proto::Integrity::kOk) {
      status_seen = true;
      EXPECT_EQ(sv.fault, r.status().fault);
      EXPECT_EQ(sv.fault_sub, r.status().fault_sub);
      EXPECT_EQ(sv.fault_cycle, r.status().cycle);
      EXPECT_EQ(sv.e2e_bad_total, bad_max + 1);
    }
  }
  EXPECT_TRUE(status_seen);
}

INSTANTIATE_TEST_SUITE_P(Kinds, BoxE2eFault,
                         ::testing::Values(E2eCase{"MasterCrc", false, E2eVerdict::kBadCrc},
                                           E2eCase{"MasterLength", false, E2eVerdict::kBadLength},
                                           E2eCase{"MasterCounter", false, E2eVerdict::kBadCounter},
                                           E2eCase{"SlaveCrc", true, E2eVerdict::kBadCrc},
                                           E2eCase{"SlaveLength", true, E2eVerdict::kBadLength},
                                           E2eCase{"SlaveCounter", true, E2eVerdict::kBadCounter}),
                         [](const ::testing::TestParamInfo<E2eCase>& p) { return std::string(p.param.name); });

// ----------------------------------------------------------------- fuzz

/// Checks one cycle's output frames; returns false (with a message) on a violation.
::testing::AssertionResult outputs_ok(const Box& box, const Box::TxBatch& tx) {
  const Params& p = box.core().params();
  const Outputs& out = box.outputs();
  if (!all_finite(out.master.wrench) || !all_finite(out.slave.wrench)) {
    return ::testing::AssertionFailure() << "non-finite output";
  }
  if (tx.count < 2 || tx.count > Box::kMaxTxPerCycle) {
    return ::testing::AssertionFailure() << "tx count " << tx.count;
  }
  const double fq = 1e-4;  // one step of the force signals
  for (std::size_t i = 0; i < tx.count; ++i) {
    const CanFrame& f = tx.frames[i];
    const std::size_t idx = proto::message_index(f.id);
    if (idx >= proto::kMessageCount || proto::check_integrity(proto::messages()[idx], f) != proto::Integrity::kOk) {
      return ::testing::AssertionFailure() << "the box sent a bad frame, id " << f.id;
    }
    proto::CommandView c;
    const bool master = f.id == proto::kIdMasterCmd;
    if (master || f.id == proto::kIdSlaveCmd) {
      if (proto::decode_command(f, master ? Msg::kMasterCmd : Msg::kSlaveCmd, &c) != proto::Integrity::kOk) {
        return ::testing::AssertionFailure() << "command does not decode";
      }
      if (!all_finite(c.wrench)) {
        return ::testing::AssertionFailure() << "NA/NaN in a command";
      }
      const double f_max = master ? p.limits.F_m_max_N : p.limits.F_s_max_N;
      const double m_max = master ? p.limits.M_m_max_Nm : p.limits.M_s_max_Nm;
      if (c.wrench.head<3>().norm() > f_max + 2.0 * fq || std::abs(c.wrench(3)) > m_max + 1e-5) {
        return ::testing::AssertionFailure()
               << (master ? "master" : "slave") << " wrench over its limit: " << c.wrench.transpose();
      }
      if (!c.enable && c.wrench != Vec4::Zero()) {
        return ::testing::AssertionFailure() << "disabled command with a wrench";
      }
      const bool running = c.box_state == State::kEngage || c.box_state == State::kActive;
      if (!running && c.enable) {
        return ::testing::AssertionFailure() << "enabled outside ENGAGE/ACTIVE";
      }
    }
  }
  return ::testing::AssertionSuccess();
}

TEST(BoxFuzz, HundredThousandRandomFramesKeepTheOutputsSafe) {
  std::mt19937_64 rng(20240603);
  BoxRig r;
  r.step_good();  // the handshake: the two KEY_HELLOs, the nodes adopt their KEY_SESSIONs
  const std::array<std::uint32_t, 10> ids = {
      proto::kIdMasterCmd,      proto::kIdSlaveCmd,     proto::kIdMasterState, proto::kIdSlaveState,
      proto::kIdOperatorCmd,    proto::kIdBoxStatus,    proto::kIdBoxTrace,    0x555,
      proto::kIdKeyHelloMaster, proto::kIdKeyHelloSlave};
  // An old KEY_HELLO of each node (another boot's Nonce), replayed now and then.
  test::NodeLink old_master(auth::Link::kMaster, 0x0DDBA11ULL);
  test::NodeLink old_slave(auth::Link::kSlave, 0x0DDBA12ULL);
  std::size_t frames = 0;
  std::size_t cycle = 0;
  std::array<std::size_t, 5> state_cycles{};
  while (frames < 100000) {
    const std::size_t phase = cycle % 2500;
    std::vector<CanFrame> rx;
    // Plausible node frames most cycles, jittered; sometimes absent or wild.
    const bool garbage_phase = phase >= 900;
    // Clean from phase 0: the E2E windows empty; the deadman is released around the
    // reset at 150 (reset needs it released), pressed again for the engage at 180.
    r.nodes.master.state.deadman = !(phase >= 140 && phase < 160);
    for (int i = 0; i < 4; ++i) {
      r.nodes.master.state.pose(i) = (i == 2 ? 0.05 : 0.0) + 1e-5 * (2.0 * unit(rng) - 1.0);
      r.nodes.slave.state.pose(i) = (i == 2 ? 0.01 : 0.0) + 1e-5 * (2.0 * unit(rng) - 1.0);
      r.nodes.master.state.vel(i) = 1e-4 * (2.0 * unit(rng) - 1.0);
      r.nodes.slave.state.vel(i) = 1e-4 * (2.0 * unit(rng) - 1.0);
      r.nodes.slave.state.wrench(i) = 0.5 * (2.0 * unit(rng) - 1.0);
    }
    if (garbage_phase && rng() % 20 == 0) {
      // Wild but intact values: NaN, huge, far away.
      const std::array<double, 5> wild = {std::nan(""), 1e9, -1e9, 100.0, std::numeric_limits<double>::infinity()};
      r.nodes.master.state.pose(static_cast<int>(rng() % 4)) = wild[rng() % wild.size()];
      r.nodes.slave.state.wrench(static_cast<int>(rng() % 4)) = wild[rng() % wild.size()];
      r.nodes.slave.state.vel(static_cast<int>(rng() % 4)) = wild[rng() % wild.size()];
    }
    if (rng() % 50 != 0) rx.push_back(r.nodes.master_frame());
    if (rng() % 50 != 0) rx.push_back(r.nodes.slave_frame());
    if (phase == 150) rx.push_back(r.nodes.op_frame(RequestKind::kReset, Mode::kNone));
    if (phase == 180) rx.push_back(r.nodes.op_frame(RequestKind::kEngage, static_cast<Mode>(1 + rng() % 3)));
    if (garbage_phase) {
      if (rng() % 10 == 0) {
        rx.push_back(r.nodes.op_frame(static_cast<RequestKind>(rng() % 4), static_cast<Mode>(rng() % 4)));
      }
      const std::size_t n = (rng() % 100 == 0) ? 80 : rng() % 8;  // now and then a burst
      // A burst is on one bus, beyond its drain budget (the drop path); the
      // few frames of other cycles are spread over the buses.
      const auto burst_iface = static_cast<std::uint8_t>(rng() % 3);
      for (std::size_t k = 0; k < n; ++k) {
        CanFrame g;
        g.id = ids[rng() % ids.size()];
        g.len = kFdLengths[rng() % kFdLengths.size()];
        if (rng() % 3 == 0) g.len = proto::messages()[proto::message_index(g.id) % proto::kMessageCount].len;
        g.fd = rng() % 8 != 0;
        g.brs = g.fd;
        g.iface = n == 80 ? burst_iface : static_cast<std::uint8_t>(rng() % 3);
        g.timestamp_us = (rng() % 4 == 0) ? rng() : 0;  // sometimes nonsense receive times
        for (std::size_t b = 0; b < g.len; ++b) g.data[b] = static_cast<std::uint8_t>(rng());
        if (rng() % 4 == 0) {
          // Valid CRC over random content: passes integrity, garbage values
          // (then a wrong MAC: not data, counted as an authentication failure).
          test::fix_crc(&g);
          if (rng() % 2 == 0) {
            // ... and half of them with the MAC of the node's or the console's
            // key over that content: garbage values past the MAC, into the box.
            if (g.id == proto::kIdMasterState || g.id == proto::kIdSlaveState) {
              r.nodes.seal_state(&g);
            } else if (g.id == proto::kIdOperatorCmd) {
              r.nodes.seal_op(&g);
            }
          }
        }
        rx.push_back(g);
      }
      if (rng() % 40 == 0) {
        rx.push_back(rng() % 2 == 0 ? old_master.hello(kBusMaster) : old_slave.hello(kBusSlave));
      }
    }
    frames += rx.size();
    const Box::TxBatch& tx = r.box.step(CycleInput{r.now_us, rx.data(), rx.size()});
    ASSERT_TRUE(outputs_ok(r.box, tx)) << "cycle " << cycle;
    r.nodes.take(tx);  // the nodes verify the commands (and adopt nothing: their links are live or refused)
    ++state_cycles[static_cast<std::size_t>(r.status().state)];
    // The nominal period; in phase 900..1099 sometimes late, early or even
    // backwards (missed deadlines: LOOP_OVERRUN, cleared from the window of
    // loop.overrun_window cycles before the next reset at phase 150).
    const std::uint64_t period = r.box.core().params().loop.period_us;
    switch ((phase >= 900 && phase < 1100) ? rng() % 50 : 99) {
      case 0:
        r.now_us += 7 * period;
        break;
      case 1:
        r.now_us += period / 3;
        break;
      case 2:
        r.now_us -= period / 2;
        break;
      default:
        r.now_us += period;
        break;
    }
    ++cycle;
  }
  // Through the garbage, every command the box sent verified at its node, and
  // no replayed KEY_HELLO took a live link away (one keying per link).
  EXPECT_EQ(r.nodes.master_link.cmd_failed, 0U);
  EXPECT_EQ(r.nodes.slave_link.cmd_failed, 0U);
  EXPECT_GT(r.nodes.master_link.cmd_verified, 10000U);
  EXPECT_EQ(r.box.counters().keyings[0], 1U);
  EXPECT_EQ(r.box.counters().keyings[1], 1U);
  EXPECT_GT(r.auth_bad(auth::Link::kMaster) + r.auth_bad(auth::Link::kSlave), 0U);
  // The loop went through the running states, not only IDLE and FAULT.
  EXPECT_GT(state_cycles[static_cast<std::size_t>(State::kEngage)], 100U);
  EXPECT_GT(state_cycles[static_cast<std::size_t>(State::kActive)], 0U);
  EXPECT_GT(state_cycles[static_cast<std::size_t>(State::kFault)], 100U);
  EXPECT_GT(r.box.counters().rx_dropped, 0U);
  RecordProperty("cycles", static_cast<int>(cycle));
  RecordProperty("engage_cycles", static_cast<int>(state_cycles[2]));
  RecordProperty("active_cycles", static_cast<int>(state_cycles[3]));
}

// ----------------------------------------------------------------- v2: the Box's frame rules (CONTROL_SPEC 7)

/// Runs a BoxRig into ACTIVE(T) with conforming nodes and a console request.
void rig_active(BoxRig& r) {
  r.step_good();
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  for (int i = 0; i < 3000 && r.status().state != State::kActive; ++i) {
    r.step_good();
  }
  ASSERT_EQ(r.status().state, State::kActive);
}

TEST(BoxV2, StatesAreTakenOnlyOnTheirOwnBus) {
  BoxRig r;
  r.step_good();
  const std::uint32_t bad_max = r.box.core().params().e2e.bad_max;
  for (std::uint32_t i = 0; i <= bad_max; ++i) {
    CanFrame m = r.nodes.master_frame();
    m.iface = kBusSlave;  // a master state on the slave bus
    r.step({m, r.nodes.slave_frame()});
  }
  EXPECT_EQ(r.box.counters().rx_wrong_bus, bad_max + 1);
  EXPECT_EQ(r.status().state, State::kFault);
  EXPECT_EQ(r.status().fault, FaultCode::kMasterE2e);
  EXPECT_EQ(r.status().fault_sub, static_cast<std::uint16_t>(E2eVerdict::kBadBus));
}

TEST(BoxV2, RequestsAreTakenOnlyOnTheConsoleBus) {
  BoxRig r;
  r.step_good();
  r.step_good();
  CanFrame op = r.nodes.op_frame(RequestKind::kEngage, Mode::kT);
  op.iface = kBusSlave;  // bus.console_bus = 0: the master bus
  r.step_good({op});
  r.step_good();
  EXPECT_EQ(r.status().state, State::kIdle);
  EXPECT_EQ(r.box.counters().rx_wrong_bus, 1U);
  // The same request on the console bus engages.
  op.iface = kBusMaster;
  r.step_good({op});
  EXPECT_EQ(r.status().state, State::kEngage);
  // With bus.console_bus = 2 requests come from the console's own interface only,
  // and BOX_STATUS goes out there too.
  Params p = default_params();
  p.bus.console_bus = 2;
  BoxRig c(p);
  c.step_good();
  CanFrame op2 = c.nodes.op_frame(RequestKind::kEngage, Mode::kT);
  c.step_good({op2});
  EXPECT_EQ(c.status().state, State::kIdle);
  op2.iface = kBusConsole;
  bool status_on_console = false;
  const Box::TxBatch& tx = c.step_good({op2});
  for (std::size_t i = 0; i < tx.count; ++i) {
    status_on_console =
        status_on_console || (tx.frames[i].id == proto::kIdBoxStatus && tx.frames[i].iface == kBusConsole);
  }
  EXPECT_EQ(c.status().state, State::kEngage);
  EXPECT_TRUE(status_on_console) << "the state change is reported on the console bus in the same cycle";
}

TEST(BoxV2, ASecondSenderWithTheSameCounterIsBadNotStale) {
  BoxRig r;
  r.step_good();
  r.step_good();
  CanFrame real = r.nodes.master_frame();
  CanFrame twin = real;  // same ID and counter, another payload (a second sender)
  proto::StateView other = r.nodes.master;
  other.state.pose(0) += 0.01;
  proto::encode_state(Msg::kMasterState, other, real.data[2], &twin);
  twin.iface = kBusMaster;
  // A second sender holding the link's key (a second node on the same link):
  // its MAC verifies, so the twin rule is what catches it. Without the key its
  // frame fails the MAC before the counter (box_auth_test).
  r.nodes.seal_state(&twin);
  r.step({real, r.nodes.slave_frame()});
  r.step({twin, r.nodes.slave_frame()});
  EXPECT_EQ(r.bad(Msg::kMasterState), 1U);
  EXPECT_EQ(r.stale(Msg::kMasterState), 0U);
  // An exact repeat is stale, as before.
  r.step({real, r.nodes.slave_frame()});
  EXPECT_EQ(r.stale(Msg::kMasterState), 1U);
  EXPECT_EQ(r.bad(Msg::kMasterState), 1U);
}

TEST(BoxV2, IdsOnlyTheBoxSendsMeanAForeignSender) {
  const std::array<std::uint32_t, 5> box_ids = {proto::kIdMasterCmd, proto::kIdSlaveCmd, proto::kIdBoxStatus,
                                                proto::kIdBoxTrace, proto::kIdKeySession};
  for (const std::uint32_t id : box_ids) {
    BoxRig r;
    rig_active(r);
    CanFrame f;
    f.id = id;
    f.len = proto::messages()[proto::message_index(id)].len;
    f.iface = kBusSlave;
    r.step_good({f});
    EXPECT_EQ(r.status().state, State::kFault) << std::hex << id;
    EXPECT_EQ(r.status().fault, FaultCode::kForeignSender);
    EXPECT_EQ(r.status().fault_sub, id);
  }
}

TEST(BoxV2, InEngageAndActiveAStateMustAnswerARecentCommand) {
  BoxRig r;
  rig_active(r);
  const std::uint32_t c = r.box.core().next_cycle();
  // Ahead: it answers a command not yet sent.
  proto::StateView ahead = r.nodes.master;
  ahead.echo_cycle = c;
  CanFrame f;
  proto::encode_state(Msg::kMasterState, ahead, r.nodes.master_counter++, &f);
  f.iface = kBusMaster;
  r.nodes.seal_state(&f);  // the node's own MAC: the echo rule judges it, not the MAC
  r.step({f, r.nodes.slave_frame()});
  EXPECT_EQ(r.bad(Msg::kMasterState), 1U);
  // Old: it answers the command of 4 cycles ago (echo_max_age 3): not data, not bad.
  const std::uint32_t max_age = r.box.core().params().e2e.echo_max_age;
  const std::uint32_t timeout = r.box.core().params().watchdog.slave_timeout_ms;
  std::uint32_t first = 0;
  for (int i = 0; i < 40 && r.status().state == State::kActive; ++i) {
    proto::StateView old = r.nodes.slave;
    old.echo_cycle = r.box.core().next_cycle() - (max_age + 1U);
    old.enabled = true;
    proto::encode_state(Msg::kSlaveState, old, r.nodes.slave_counter++, &f);
    f.iface = kBusSlave;
    r.nodes.seal_state(&f);
    if (first == 0) first = r.box.core().next_cycle();
    r.step({r.nodes.master_frame(), f});
  }
  EXPECT_EQ(r.status().fault, FaultCode::kSlaveTimeout);
  EXPECT_EQ(r.status().fault_sub, sub::kTimeoutStaleEcho);
  EXPECT_LE(r.status().fault_cycle - first, timeout + 1U) << "within the timeout plus one cycle";
  EXPECT_EQ(r.bad(Msg::kSlaveState), 0U);
  EXPECT_GT(r.stale(Msg::kSlaveState), 5U);
}

TEST(BoxV2, AFloodOnOneBusDoesNotStarveTheOther) {
  BoxRig r;
  r.step_good();
  std::vector<CanFrame> rx;
  for (int i = 0; i < 1000; ++i) {
    CanFrame u;
    u.id = 0x7F0;
    u.len = 8;
    u.iface = kBusMaster;
    rx.push_back(u);
  }
  rx.push_back(r.nodes.master_frame());  // both behind the flood in arrival order
  rx.push_back(r.nodes.slave_frame());
  for (int k = 0; k < 30; ++k) {
    rx[rx.size() - 2] = r.nodes.master_frame();
    rx.back() = r.nodes.slave_frame();
    r.step(rx);
  }
  EXPECT_EQ(r.status().absent_mask & node_bit(Node::kSlave), 0) << "the slave bus has its own budget";
  EXPECT_NE(r.status().absent_mask & node_bit(Node::kMaster), 0) << "the flooded bus names its node";
  EXPECT_EQ(r.box.counters().rx_dropped_bus[kBusMaster], 30U * (1001U - Box::kRxBudgetPerBus));
  EXPECT_EQ(r.box.counters().rx_dropped_bus[kBusSlave], 0U);
}

TEST(BoxV2, StallBacklogIsDroppedNotBad) {
  Params p = default_params();
  p.loop.overrun_max = 50;  // a stall of 49 within the bound (the cell envelope's largest): no fault at all
  BoxRig r(p);
  rig_active(r);
  // 50 ms without a cycle: 50 queued free-running states of each node.
  std::vector<CanFrame> backlog;
  const std::uint32_t echo = r.box.core().next_cycle() - 1U;
  for (int i = 0; i < 50; ++i) {
    r.nodes.master.echo_cycle = echo;
    r.nodes.slave.echo_cycle = echo;
    CanFrame m;
    CanFrame s;
    r.nodes.master.enabled = true;
    r.nodes.slave.enabled = true;
    proto::encode_state(Msg::kMasterState, r.nodes.master, r.nodes.master_counter++, &m);
    proto::encode_state(Msg::kSlaveState, r.nodes.slave, r.nodes.slave_counter++, &s);
    m.iface = kBusMaster;
    s.iface = kBusSlave;
    r.nodes.seal_state(&m);
    r.nodes.seal_state(&s);
    backlog.push_back(m);
    backlog.push_back(s);
  }
  r.now_us += 49'000;
  r.step(backlog);
  EXPECT_EQ(r.status().state, State::kActive);
  EXPECT_EQ(r.status().e2e_bad_total, 0U);
  EXPECT_EQ(r.box.counters().rx_dropped, 2U * (50U - kMaxFramesPerCycle));
  // At the default bound the first cause is LOOP_OVERRUN, never *_E2E.
  BoxRig d;
  rig_active(d);
  for (CanFrame& f : backlog) {
    f = (f.id == proto::kIdMasterState) ? d.nodes.master_frame() : d.nodes.slave_frame();
  }
  d.now_us += 49'000;
  d.step(backlog);
  EXPECT_EQ(d.status().fault, FaultCode::kLoopOverrun);
}

TEST(BoxV2, FramesQueuedBeforeTheFirstCycleAreABacklogNotBabbling) {
  // A daemon that starts slowly (the CI machine's user-mode-linux guest under
  // load: stop 25's rehearsal) finds each node's free-running states of the
  // time between opening its sockets and its first cycle queued. That is a
  // backlog, as after a stall: beyond the per-cycle capacity dropped unjudged,
  // never a babbling node (before the fix: FAULT(MASTER_E2E, 5) in cycle 2).
  BoxRig r;
  std::vector<CanFrame> queued;
  queued.reserve(60);
  for (int i = 0; i < 30; ++i) {
    CanFrame m;
    CanFrame s;
    proto::encode_state(Msg::kMasterState, r.nodes.master, r.nodes.master_counter++, &m);
    proto::encode_state(Msg::kSlaveState, r.nodes.slave, r.nodes.slave_counter++, &s);
    m.iface = kBusMaster;
    s.iface = kBusSlave;
    queued.push_back(m);
    queued.push_back(s);
  }
  r.step(queued);
  for (int i = 0; i < 50; ++i) {
    r.step_good();
  }
  EXPECT_EQ(r.status().state, State::kIdle)
      << "fault " << static_cast<int>(r.status().fault) << " sub-code " << r.status().fault_sub;
  EXPECT_EQ(r.status().e2e_bad_total, 0U);
  EXPECT_EQ(r.box.counters().rx_dropped, 2U * (30U - kMaxFramesPerCycle));
  // From the second cycle on, a node sending more than a cycle can judge is
  // babbling again.
  std::vector<CanFrame> burst;
  burst.reserve(30);
  for (int i = 0; i < 30; ++i) {
    burst.push_back(r.nodes.master_frame());
  }
  r.step_good(burst);
  r.step_good();
  EXPECT_EQ(r.status().fault, FaultCode::kMasterE2e);
}

TEST(BoxV2, StatusPageOneCarriesTheSessionAndTheConsolesSeq) {
  BoxRig r;
  r.step_good();
  r.step_good({r.nodes.op_frame(RequestKind::kNone, Mode::kNone)});  // consumes Seq 1 of console 0
  int page0 = 0;
  int page1 = 0;
  proto::StatusView v;
  for (int i = 0; i < 400; ++i) {
    const Box::TxBatch& tx = r.step_good();
    for (std::size_t k = 0; k < tx.count; ++k) {
      if (tx.frames[k].id == proto::kIdBoxStatus && tx.frames[k].iface == kBusMaster) {
        ASSERT_EQ(proto::decode_status(tx.frames[k], &v), proto::Integrity::kOk);
        (v.page == 0 ? page0 : page1) += 1;
      }
    }
  }
  EXPECT_EQ(page0 + page1, 40);
  EXPECT_EQ(page1, 4) << "every 10th periodic status frame";
  EXPECT_EQ(v.session, r.box.session());
  EXPECT_EQ(v.console_seq[0], 1);
  EXPECT_EQ(v.console_seq_valid, 1);
  EXPECT_EQ(v.state, State::kIdle);
}

}  // namespace
}  // namespace cutbox
