// The typed codecs (each field at its table position, resolved at compile
// time) against the generic, table-driven codec they replaced: the
// same bytes from the same views, the same views from the same bytes, for
// random values including NaN, infinities, saturation and rounding ties.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"

namespace cutbox::proto {
namespace ref {

// The mapping of views to signal values as node_codec.cc wrote it before the
// typed codecs (git history: node_codec.cc at dbc38de), over proto::encode()
// and proto::decode(), the generic codec.
Integrity check(const CanFrame& f, Msg which) noexcept {
  const MessageDef& def = message(which);
  if (f.id != def.id) {
    return Integrity::kBadLength;  // not this message at all
  }
  return check_integrity(def, f);
}

template <typename E>
E to_enum(double v, E max_value) noexcept {
  const int i = static_cast<int>(v);
  return (i < 0 || i > static_cast<int>(max_value)) ? static_cast<E>(0) : static_cast<E>(i);
}

std::uint32_t lo32(std::uint64_t v) noexcept { return static_cast<std::uint32_t>(v & 0xFFFFFFFFU); }
std::uint32_t hi32(std::uint64_t v) noexcept { return static_cast<std::uint32_t>(v >> 32U); }
std::uint64_t join64(double lo, double hi) noexcept {
  return (static_cast<std::uint64_t>(hi) << 32U) | static_cast<std::uint64_t>(lo);
}
double b(bool v) noexcept { return v ? 1.0 : 0.0; }

void encode_command(Msg which, const CommandView& c, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::cmd;
  std::array<double, k::kCount> v{};
  v[k::kEnable] = b(c.enable);
  v[k::kBoxState] = static_cast<double>(c.box_state);
  v[k::kCycle] = static_cast<double>(c.cycle);
  v[k::kFx] = c.wrench(0);
  v[k::kFy] = c.wrench(1);
  v[k::kFz] = c.wrench(2);
  v[k::kMz] = c.wrench(3);
  encode(which, v.data(), counter, out);
}

void encode_state(Msg which, const StateView& s, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::state;
  std::array<double, k::kSlaveCount> v{};
  const DeviceState& d = s.state;
  v[k::kDeadman] = b(d.deadman);
  v[k::kNodeFault] = b(d.node_fault);
  v[k::kEnabled] = b(s.enabled);
  v[k::kLimited] = b(s.limited);
  v[k::kButtons] = static_cast<double>(d.buttons);
  v[k::kNodeFaultCode] = static_cast<double>(d.node_fault_code);
  v[k::kEchoCycle] = static_cast<double>(s.echo_cycle);
  for (int i = 0; i < 4; ++i) {
    v[k::kPx + static_cast<std::size_t>(i)] = d.pose(i);
    v[k::kVx + static_cast<std::size_t>(i)] = d.vel(i);
    if (which == Msg::kSlaveState) {
      v[k::kFx + static_cast<std::size_t>(i)] = d.wrench(i);
    }
  }
  if (which == Msg::kSlaveState) {
    v[k::kChainClosed] = b(d.chain_closed);
  }
  encode(which, v.data(), counter, out);
}

void encode_operator(const OperatorView& o, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::op;
  std::array<double, k::kCount> v{};
  v[k::kRequest] = static_cast<double>(o.request);
  v[k::kMode] = static_cast<double>(o.mode);
  v[k::kConsole] = static_cast<double>(o.console);
  v[k::kArg] = static_cast<double>(o.arg);
  v[k::kSeq] = static_cast<double>(o.seq);
  v[k::kSessionLo] = static_cast<double>(lo32(o.session));
  v[k::kSessionHi] = static_cast<double>(hi32(o.session));
  encode(Msg::kOperatorCmd, v.data(), counter, out);
}

void encode_status(const StatusView& s, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::status;
  std::array<double, k::kCount> v{};
  v[k::kState] = static_cast<double>(s.state);
  v[k::kMode] = static_cast<double>(s.mode);
  v[k::kPhase] = static_cast<double>(s.phase);
  v[k::kPage] = static_cast<double>(s.page);
  v[k::kFaultCode] = static_cast<double>(s.fault);
  v[k::kCycle] = static_cast<double>(s.cycle);
  if (s.page == 0) {
    v[k::kEvent] = static_cast<double>(s.event);
    v[k::kFaultSub] = static_cast<double>(s.fault_sub);
    v[k::kAbsent] = static_cast<double>(s.absent_mask);
    v[k::kLimitFlags] = static_cast<double>(s.limit_flags);
    v[k::kFaultCycle] = static_cast<double>(s.fault_cycle);
    v[k::kMissed] = static_cast<double>(s.missed_deadlines);
    v[k::kMasterAge] = s.master_age_s;
    v[k::kSlaveAge] = s.slave_age_s;
    v[k::kE2eBad] = static_cast<double>(s.e2e_bad_total);
    v[k::kWakeMax] = s.wake_latency_max_s;
    v[k::kWakeAvg] = s.wake_latency_avg_s;
    v[k::kComputeMax] = s.compute_max_s;
    v[k::kModeIgnored] = static_cast<double>(s.mode_change_ignored);
    v[k::kRxUnknown] = static_cast<double>(s.rx_unknown);
    v[k::kTxFailed] = static_cast<double>(s.tx_failed);
    v[k::kMasterAgeCycles] = static_cast<double>(s.master_age_cycles);
    v[k::kSlaveAgeCycles] = static_cast<double>(s.slave_age_cycles);
    v[k::kMasterEnabled] = b(s.master_enabled);
    v[k::kSlaveEnabled] = b(s.slave_enabled);
    v[k::kChainClosed] = b(s.chain_closed);
    v[k::kMasterLimited] = b(s.master_limited);
    v[k::kSlaveLimited] = b(s.slave_limited);
    v[k::kForeign] = b(s.foreign_sender);
    v[k::kMasterFresh] = b(s.master_echo_fresh);
    v[k::kSlaveFresh] = b(s.slave_echo_fresh);
    v[k::kRxDropped] = static_cast<double>(s.rx_dropped);
    v[k::kForeignId] = static_cast<double>(s.foreign_id);
    v[k::kRxWrongBus] = static_cast<double>(s.rx_wrong_bus);
    v[k::kBlockedBy] = static_cast<double>(s.blocked_by);
  } else {
    v[k::kSeq0] = static_cast<double>(s.console_seq[0]);
    v[k::kSeq1] = static_cast<double>(s.console_seq[1]);
    v[k::kSeq2] = static_cast<double>(s.console_seq[2]);
    v[k::kSeq3] = static_cast<double>(s.console_seq[3]);
    v[k::kSeqValid] = static_cast<double>(s.console_seq_valid);
    v[k::kProfile] = static_cast<double>(s.profile);
    v[k::kSessionLo] = static_cast<double>(lo32(s.session));
    v[k::kSessionHi] = static_cast<double>(hi32(s.session));
    v[k::kMasterKeyId] = static_cast<double>(s.master_key_id);
    v[k::kSlaveKeyId] = static_cast<double>(s.slave_key_id);
    v[k::kConsoleKeyId] = static_cast<double>(s.console_key_id);
    v[k::kAuthBadMaster] = static_cast<double>(s.auth_bad_master);
    v[k::kAuthBadSlave] = static_cast<double>(s.auth_bad_slave);
    v[k::kAuthBadConsole] = static_cast<double>(s.auth_bad_console);
    v[k::kNotKeyed] = static_cast<double>(s.not_keyed);
    v[k::kTareFx] = s.tare_bias(0);
    v[k::kTareFy] = s.tare_bias(1);
    v[k::kTareFz] = s.tare_bias(2);
    v[k::kTareMz] = s.tare_bias(3);
  }
  encode(Msg::kBoxStatus, v.data(), counter, out);
}

void encode_trace(const TraceView& t, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::trace;
  std::array<double, k::kCount> v{};
  const LawTrace& lt = t.trace;
  v[k::kCycle] = static_cast<double>(t.cycle);
  v[k::kPx] = lt.p_sd(0);
  v[k::kPy] = lt.p_sd(1);
  v[k::kPz] = lt.p_sd(2);
  v[k::kPa] = lt.p_sd(3);
  v[k::kTcx] = lt.tau_c(0);
  v[k::kTcy] = lt.tau_c(1);
  v[k::kTca] = lt.tau_c(3);
  v[k::kDtot] = lt.d_tot;
  v[k::kPivot] = lt.pivot;
  v[k::kRamp] = t.ramp;
  v[k::kFmx] = t.master_cmd(0);
  v[k::kFmy] = t.master_cmd(1);
  v[k::kFmz] = t.master_cmd(2);
  v[k::kMmz] = t.master_cmd(3);
  const std::uint8_t sel = static_cast<std::uint8_t>(t.tare_sel & 3U);
  v[k::kTareSel] = static_cast<double>(sel);
  v[k::kTareFx + sel] = t.tare_bias(sel);
  encode(Msg::kBoxTrace, v.data(), counter, out);
}

Integrity decode_command(const CanFrame& f, Msg which, CommandView* out) noexcept {
  const Integrity i = check(f, which);
  if (i != Integrity::kOk) {
    return i;
  }
  namespace k = sig::cmd;
  std::array<double, k::kCount> v{};
  decode(which, f, v.data());
  out->enable = v[k::kEnable] != 0.0;
  out->box_state = to_enum(v[k::kBoxState], State::kFault);
  out->cycle = static_cast<std::uint32_t>(v[k::kCycle]);
  out->wrench = Vec4(v[k::kFx], v[k::kFy], v[k::kFz], v[k::kMz]);
  return Integrity::kOk;
}

Integrity decode_state(const CanFrame& f, Msg which, StateView* out) noexcept {
  const Integrity i = check(f, which);
  if (i != Integrity::kOk) {
    return i;
  }
  decode_state_intact(f, which, out);
  return Integrity::kOk;
}

void decode_state_intact(const CanFrame& f, Msg which, StateView* out) noexcept {
  namespace k = sig::state;
  std::array<double, k::kSlaveCount> v{};
  decode(which, f, v.data());
  DeviceState& d = out->state;
  d.deadman = v[k::kDeadman] != 0.0;
  d.node_fault = v[k::kNodeFault] != 0.0;
  d.buttons = static_cast<std::uint8_t>(v[k::kButtons]);
  d.node_fault_code = static_cast<std::uint8_t>(v[k::kNodeFaultCode]);
  d.pose = Vec4(v[k::kPx], v[k::kPy], v[k::kPz], v[k::kPa]);
  d.vel = Vec4(v[k::kVx], v[k::kVy], v[k::kVz], v[k::kVa]);
  const bool slave = (which == Msg::kSlaveState);
  d.wrench = slave ? Vec4(v[k::kFx], v[k::kFy], v[k::kFz], v[k::kMz]) : Vec4::Zero();
  d.chain_closed = slave ? v[k::kChainClosed] != 0.0 : true;
  out->enabled = v[k::kEnabled] != 0.0;
  out->limited = v[k::kLimited] != 0.0;
  out->echo_cycle = static_cast<std::uint32_t>(v[k::kEchoCycle]);
}

Integrity decode_operator(const CanFrame& f, OperatorView* out) noexcept {
  const Integrity i = check(f, Msg::kOperatorCmd);
  if (i != Integrity::kOk) {
    return i;
  }
  namespace k = sig::op;
  std::array<double, k::kCount> v{};
  decode(Msg::kOperatorCmd, f, v.data());
  out->request = to_enum(v[k::kRequest], RequestKind::kProfile);
  out->mode = to_enum(v[k::kMode], Mode::kC);
  out->console = static_cast<std::uint8_t>(v[k::kConsole]);
  out->arg = static_cast<std::uint8_t>(v[k::kArg]);
  out->seq = static_cast<std::uint16_t>(v[k::kSeq]);
  out->session = join64(v[k::kSessionLo], v[k::kSessionHi]);
  return Integrity::kOk;
}

Integrity decode_status(const CanFrame& f, StatusView* out) noexcept {
  const Integrity i = check(f, Msg::kBoxStatus);
  if (i != Integrity::kOk) {
    return i;
  }
  namespace k = sig::status;
  std::array<double, k::kCount> v{};
  decode(Msg::kBoxStatus, f, v.data());
  out->page = static_cast<std::uint8_t>(v[k::kPage]);
  out->state = to_enum(v[k::kState], State::kFault);
  out->mode = to_enum(v[k::kMode], Mode::kC);
  out->phase = to_enum(v[k::kPhase], EngagePhase::kClutchWait);
  out->fault = to_enum(v[k::kFaultCode], FaultCode::kSlaveAuth);
  out->cycle = static_cast<std::uint32_t>(v[k::kCycle]);
  if (out->page == 0) {
    out->event = to_enum(v[k::kEvent], kEventLast);
    out->fault_sub = static_cast<std::uint16_t>(v[k::kFaultSub]);
    out->absent_mask = static_cast<std::uint8_t>(v[k::kAbsent]);
    out->limit_flags = static_cast<std::uint16_t>(v[k::kLimitFlags]);
    out->fault_cycle = static_cast<std::uint32_t>(v[k::kFaultCycle]);
    out->missed_deadlines = static_cast<std::uint32_t>(v[k::kMissed]);
    out->master_age_s = v[k::kMasterAge];
    out->slave_age_s = v[k::kSlaveAge];
    out->e2e_bad_total = static_cast<std::uint32_t>(v[k::kE2eBad]);
    out->wake_latency_max_s = v[k::kWakeMax];
    out->wake_latency_avg_s = v[k::kWakeAvg];
    out->compute_max_s = v[k::kComputeMax];
    out->mode_change_ignored = static_cast<std::uint16_t>(v[k::kModeIgnored]);
    out->rx_unknown = static_cast<std::uint16_t>(v[k::kRxUnknown]);
    out->tx_failed = static_cast<std::uint16_t>(v[k::kTxFailed]);
    out->master_age_cycles = static_cast<std::uint8_t>(v[k::kMasterAgeCycles]);
    out->slave_age_cycles = static_cast<std::uint8_t>(v[k::kSlaveAgeCycles]);
    out->master_enabled = v[k::kMasterEnabled] != 0.0;
    out->slave_enabled = v[k::kSlaveEnabled] != 0.0;
    out->chain_closed = v[k::kChainClosed] != 0.0;
    out->master_limited = v[k::kMasterLimited] != 0.0;
    out->slave_limited = v[k::kSlaveLimited] != 0.0;
    out->foreign_sender = v[k::kForeign] != 0.0;
    out->master_echo_fresh = v[k::kMasterFresh] != 0.0;
    out->slave_echo_fresh = v[k::kSlaveFresh] != 0.0;
    out->rx_dropped = static_cast<std::uint16_t>(v[k::kRxDropped]);
    out->foreign_id = static_cast<std::uint16_t>(v[k::kForeignId]);
    out->rx_wrong_bus = static_cast<std::uint16_t>(v[k::kRxWrongBus]);
    out->blocked_by = to_enum(v[k::kBlockedBy], kEventLast);
  } else if (out->page == 1) {
    out->console_seq[0] = static_cast<std::uint16_t>(v[k::kSeq0]);
    out->console_seq[1] = static_cast<std::uint16_t>(v[k::kSeq1]);
    out->console_seq[2] = static_cast<std::uint16_t>(v[k::kSeq2]);
    out->console_seq[3] = static_cast<std::uint16_t>(v[k::kSeq3]);
    out->console_seq_valid = static_cast<std::uint8_t>(v[k::kSeqValid]);
    out->profile = static_cast<std::uint8_t>(v[k::kProfile]);
    out->session = join64(v[k::kSessionLo], v[k::kSessionHi]);
    out->master_key_id = static_cast<std::uint8_t>(v[k::kMasterKeyId]);
    out->slave_key_id = static_cast<std::uint8_t>(v[k::kSlaveKeyId]);
    out->console_key_id = static_cast<std::uint8_t>(v[k::kConsoleKeyId]);
    out->auth_bad_master = static_cast<std::uint16_t>(v[k::kAuthBadMaster]);
    out->auth_bad_slave = static_cast<std::uint16_t>(v[k::kAuthBadSlave]);
    out->auth_bad_console = static_cast<std::uint16_t>(v[k::kAuthBadConsole]);
    out->not_keyed = static_cast<std::uint16_t>(v[k::kNotKeyed]);
    out->tare_bias = Vec4(v[k::kTareFx], v[k::kTareFy], v[k::kTareFz], v[k::kTareMz]);
  }
  return Integrity::kOk;
}

Integrity decode_trace(const CanFrame& f, TraceView* out) noexcept {
  const Integrity i = check(f, Msg::kBoxTrace);
  if (i != Integrity::kOk) {
    return i;
  }
  namespace k = sig::trace;
  std::array<double, k::kCount> v{};
  decode(Msg::kBoxTrace, f, v.data());
  out->cycle = static_cast<std::uint32_t>(v[k::kCycle]);
  out->trace.p_sd = Vec4(v[k::kPx], v[k::kPy], v[k::kPz], v[k::kPa]);
  out->trace.tau_c = Vec4(v[k::kTcx], v[k::kTcy], 0.0, v[k::kTca]);
  out->trace.d_tot = v[k::kDtot];
  out->trace.pivot = v[k::kPivot];
  out->ramp = v[k::kRamp];
  out->master_cmd = Vec4(v[k::kFmx], v[k::kFmy], v[k::kFmz], v[k::kMmz]);
  out->tare_sel = static_cast<std::uint8_t>(v[k::kTareSel]);
  out->tare_bias(out->tare_sel & 3U) = v[k::kTareFx + (out->tare_sel & 3U)];
  return Integrity::kOk;
}

}  // namespace ref

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

/// A value for a signal of scale `scale`: in range, out of range, special,
/// or an exact rounding tie (k + 1/2 steps).
double value(std::mt19937_64& rng, double scale, double range) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  switch (rng() % 10U) {
    case 0:
      return kNan;
    case 1:
      return (rng() & 1U) != 0 ? kInf : -kInf;
    case 2:
      return u(rng) * range * 4.0;  // often saturating
    case 3:
      return (static_cast<double>(static_cast<std::int64_t>(rng() % 2001U) - 1000) + 0.5) * scale;
    case 4:
      return 0.0;
    case 5:
      return -0.0;
    default:
      return u(rng) * range;
  }
}

Vec4 vec(std::mt19937_64& rng, double scale, double range) {
  return Vec4(value(rng, scale, range), value(rng, scale, range), value(rng, scale, range), value(rng, scale, range));
}

/// The same value, NaN equal to NaN and -0 not equal to +0.
bool same(double a, double b) {
  return (std::isnan(a) && std::isnan(b)) || (a == b && std::signbit(a) == std::signbit(b));
}
bool same(const Vec4& a, const Vec4& b) {
  for (int i = 0; i < 4; ++i) {
    if (!same(a(i), b(i))) {
      return false;
    }
  }
  return true;
}

void expect_same_frame(const CanFrame& a, const CanFrame& b, const char* what, int trial) {
  EXPECT_EQ(a.id, b.id) << what;
  EXPECT_EQ(a.len, b.len) << what;
  EXPECT_EQ(a.fd, b.fd) << what;
  EXPECT_EQ(a.brs, b.brs) << what;
  for (std::size_t i = 0; i < a.data.size(); ++i) {
    ASSERT_EQ(a.data[i], b.data[i]) << what << ", trial " << trial << ", byte " << i;
  }
}

StateView random_state(std::mt19937_64& rng) {
  StateView s;
  s.state.deadman = (rng() & 1U) != 0;
  s.state.node_fault = (rng() & 1U) != 0;
  s.state.chain_closed = (rng() & 1U) != 0;
  s.state.buttons = static_cast<std::uint8_t>(rng());
  s.state.node_fault_code = static_cast<std::uint8_t>(rng());
  s.state.pose = vec(rng, 1e-7, 0.5);
  s.state.vel = vec(rng, 2e-6, 30.0);  // the slave's int24 saturate at 8.4 m/s
  s.state.wrench = vec(rng, 1e-4, 300.0);
  s.enabled = (rng() & 1U) != 0;
  s.limited = (rng() & 1U) != 0;
  s.echo_cycle = static_cast<std::uint32_t>(rng());
  return s;
}

TEST(TypedCodec, CommandsAndStatesEncodeToTheGenericCodecsBytes) {
  std::mt19937_64 rng(1301);
  for (int trial = 0; trial < 4000; ++trial) {
    const auto counter = static_cast<std::uint8_t>(rng());
    CommandView c;
    c.enable = (rng() & 1U) != 0;
    c.box_state = static_cast<State>(rng() % 5U);
    c.cycle = static_cast<std::uint32_t>(rng());
    c.wrench = vec(rng, 1e-4, 300.0);
    for (const Msg m : {Msg::kMasterCmd, Msg::kSlaveCmd}) {
      CanFrame a;
      CanFrame b;
      encode_command(m, c, counter, &a);
      ref::encode_command(m, c, counter, &b);
      expect_same_frame(a, b, "command", trial);
      encode_command(m, c, counter, &a, Crc::kLeave);
      EXPECT_EQ(a.data[0] | a.data[1], 0) << "Crc::kLeave writes no CRC";
      write_e2e_crc(message(m), &a);
      expect_same_frame(a, b, "command, CRC written after", trial);
    }
    const StateView s = random_state(rng);
    for (const Msg m : {Msg::kMasterState, Msg::kSlaveState}) {
      CanFrame a;
      CanFrame b;
      encode_state(m, s, counter, &a);
      ref::encode_state(m, s, counter, &b);
      expect_same_frame(a, b, m == Msg::kMasterState ? "master state" : "slave state", trial);
    }
  }
}

TEST(TypedCodec, OperatorStatusAndTraceEncodeToTheGenericCodecsBytes) {
  std::mt19937_64 rng(1302);
  for (int trial = 0; trial < 3000; ++trial) {
    const auto counter = static_cast<std::uint8_t>(rng());
    OperatorView o;
    o.request = static_cast<RequestKind>(rng() % 8U);
    o.mode = static_cast<Mode>(rng() % 4U);
    o.console = static_cast<std::uint8_t>(rng() % 4U);
    o.arg = static_cast<std::uint8_t>(rng());
    o.seq = static_cast<std::uint16_t>(rng());
    o.session = rng();
    CanFrame a;
    CanFrame b;
    encode_operator(o, counter, &a);
    ref::encode_operator(o, counter, &b);
    expect_same_frame(a, b, "operator", trial);

    StatusView s;
    s.page = static_cast<std::uint8_t>(trial % 2);
    s.state = static_cast<State>(rng() % 5U);
    s.mode = static_cast<Mode>(rng() % 4U);
    s.phase = static_cast<EngagePhase>(rng() % 4U);
    s.fault = static_cast<FaultCode>(rng() % kFaultCodeCount);
    s.event = static_cast<Event>(rng() % 20U);
    s.blocked_by = static_cast<Event>(rng() % 20U);
    s.fault_sub = static_cast<std::uint16_t>(rng());
    s.absent_mask = static_cast<std::uint8_t>(rng() % 4U);
    s.limit_flags = static_cast<std::uint16_t>(rng());
    s.cycle = static_cast<std::uint32_t>(rng());
    s.fault_cycle = static_cast<std::uint32_t>(rng());
    s.missed_deadlines = static_cast<std::uint32_t>(rng());
    s.master_age_s = value(rng, 1e-6, 0.1);
    s.slave_age_s = value(rng, 1e-6, 0.1);
    s.e2e_bad_total = static_cast<std::uint32_t>(rng());
    s.wake_latency_max_s = value(rng, 1e-6, 0.1);
    s.wake_latency_avg_s = value(rng, 1e-6, 0.1);
    s.compute_max_s = value(rng, 1e-6, 0.1);
    s.mode_change_ignored = static_cast<std::uint16_t>(rng());
    s.rx_unknown = static_cast<std::uint16_t>(rng());
    s.tx_failed = static_cast<std::uint16_t>(rng());
    s.master_age_cycles = static_cast<std::uint8_t>(rng());
    s.slave_age_cycles = static_cast<std::uint8_t>(rng());
    s.master_enabled = (rng() & 1U) != 0;
    s.slave_enabled = (rng() & 1U) != 0;
    s.chain_closed = (rng() & 1U) != 0;
    s.master_limited = (rng() & 1U) != 0;
    s.slave_limited = (rng() & 1U) != 0;
    s.foreign_sender = (rng() & 1U) != 0;
    s.master_echo_fresh = (rng() & 1U) != 0;
    s.slave_echo_fresh = (rng() & 1U) != 0;
    s.rx_dropped = static_cast<std::uint16_t>(rng());
    s.foreign_id = static_cast<std::uint16_t>(rng());
    s.rx_wrong_bus = static_cast<std::uint16_t>(rng());
    for (auto& q : s.console_seq) {
      q = static_cast<std::uint16_t>(rng());
    }
    s.console_seq_valid = static_cast<std::uint8_t>(rng() % 16U);
    s.profile = static_cast<std::uint8_t>(rng());
    s.session = rng();
    s.master_key_id = static_cast<std::uint8_t>(rng());
    s.slave_key_id = static_cast<std::uint8_t>(rng());
    s.console_key_id = static_cast<std::uint8_t>(rng());
    s.auth_bad_master = static_cast<std::uint16_t>(rng());
    s.auth_bad_slave = static_cast<std::uint16_t>(rng());
    s.auth_bad_console = static_cast<std::uint16_t>(rng());
    s.not_keyed = static_cast<std::uint16_t>(rng());
    s.tare_bias = vec(rng, 1e-3, 40.0);
    encode_status(s, counter, &a);
    ref::encode_status(s, counter, &b);
    expect_same_frame(a, b, "status", trial);

    TraceView t;
    t.cycle = static_cast<std::uint32_t>(rng());
    t.trace.p_sd = vec(rng, 1e-7, 0.5);
    t.trace.tau_c = vec(rng, 1e-4, 50.0);
    t.trace.d_tot = value(rng, 1e-7, 0.5);
    t.trace.pivot = value(rng, 1e-7, 4.0);
    t.ramp = value(rng, 0.004, 1.0);
    t.master_cmd = vec(rng, 1e-4, 50.0);
    t.tare_sel = static_cast<std::uint8_t>(trial % 4);
    t.tare_bias = vec(rng, 1e-3, 40.0);
    encode_trace(t, counter, &a);
    ref::encode_trace(t, counter, &b);
    expect_same_frame(a, b, "trace", trial);
  }
}

/// A frame of message `m` with random payload bytes (often the NA raw value
/// in a 4-byte or 3-byte field) and a good CRC.
CanFrame random_frame(Msg m, std::mt19937_64& rng) {
  const MessageDef& def = message(m);
  CanFrame f;
  f.id = def.id;
  f.len = def.len;
  f.fd = true;
  f.brs = true;
  for (std::size_t i = 2; i < def.len; ++i) {
    f.data[i] = static_cast<std::uint8_t>(rng());
  }
  if ((rng() & 3U) == 0) {
    const std::size_t at = 8U + (rng() % ((def.len - 12U) / 4U)) * 4U;
    f.data[at] = f.data[at + 1] = f.data[at + 2] = 0;
    f.data[at + 3] = 0x80;  // INT32_MIN: not available
  }
  write_e2e_crc(def, &f);
  return f;
}

TEST(TypedCodec, CommandsStatesAndRequestsDecodeAsTheGenericCodecDoes) {
  std::mt19937_64 rng(1303);
  for (int trial = 0; trial < 4000; ++trial) {
    for (const Msg m : {Msg::kMasterCmd, Msg::kSlaveCmd}) {
      const CanFrame f = random_frame(m, rng);
      CommandView a;
      CommandView b;
      ASSERT_EQ(decode_command(f, m, &a), Integrity::kOk);
      ASSERT_EQ(ref::decode_command(f, m, &b), Integrity::kOk);
      EXPECT_EQ(a.enable, b.enable);
      EXPECT_EQ(a.box_state, b.box_state);
      EXPECT_EQ(a.cycle, b.cycle);
      EXPECT_TRUE(same(a.wrench, b.wrench)) << "trial " << trial;
    }
    for (const Msg m : {Msg::kMasterState, Msg::kSlaveState}) {
      const CanFrame f = random_frame(m, rng);
      StateView a;
      StateView b;
      ASSERT_EQ(decode_state(f, m, &a), Integrity::kOk);
      ASSERT_EQ(ref::decode_state(f, m, &b), Integrity::kOk);
      EXPECT_EQ(a.state.deadman, b.state.deadman);
      EXPECT_EQ(a.state.node_fault, b.state.node_fault);
      EXPECT_EQ(a.state.chain_closed, b.state.chain_closed);
      EXPECT_EQ(a.state.buttons, b.state.buttons);
      EXPECT_EQ(a.state.node_fault_code, b.state.node_fault_code);
      EXPECT_TRUE(same(a.state.pose, b.state.pose)) << "trial " << trial;
      EXPECT_TRUE(same(a.state.vel, b.state.vel)) << "trial " << trial;
      EXPECT_TRUE(same(a.state.wrench, b.state.wrench)) << "trial " << trial;
      EXPECT_EQ(a.enabled, b.enabled);
      EXPECT_EQ(a.limited, b.limited);
      EXPECT_EQ(a.echo_cycle, b.echo_cycle);
      EXPECT_EQ(state_echo_cycle(f), b.echo_cycle);
    }
    const CanFrame f = random_frame(Msg::kOperatorCmd, rng);
    OperatorView a;
    OperatorView b;
    ASSERT_EQ(decode_operator(f, &a), Integrity::kOk);
    ASSERT_EQ(ref::decode_operator(f, &b), Integrity::kOk);
    EXPECT_EQ(a.request, b.request);
    EXPECT_EQ(a.mode, b.mode);
    EXPECT_EQ(a.console, b.console);
    EXPECT_EQ(a.arg, b.arg);
    EXPECT_EQ(a.seq, b.seq);
    EXPECT_EQ(a.session, b.session);
  }
}

/// The reference to_raw: the generic codec's, with std::round.
std::uint64_t ref_to_raw(const SignalDef& s, double physical) {
  const auto mask = s.length >= 64 ? ~std::uint64_t{0} : ((std::uint64_t{1} << s.length) - 1U);
  if (s.is_signed) {
    // As the generic codec does, with the bounds computed without signed overflow at 64 bits.
    const auto lo = static_cast<std::int64_t>(~std::uint64_t{0} << (s.length - 1U));
    const auto hi = static_cast<std::int64_t>((std::uint64_t{1} << (s.length - 1U)) - 1U);
    const std::int64_t lo_valid = s.has_na ? lo + 1 : lo;
    std::int64_t r = 0;
    if (std::isnan(physical)) {
      r = s.has_na ? lo : 0;
    } else {
      const double x = std::round((physical - s.offset) / s.scale);
      r = x <= static_cast<double>(lo_valid) ? lo_valid
                                             : (x >= static_cast<double>(hi) ? hi : static_cast<std::int64_t>(x));
    }
    return static_cast<std::uint64_t>(r) & mask;
  }
  if (std::isnan(physical)) {
    return 0;
  }
  const double x = std::round((physical - s.offset) / s.scale);
  if (x <= 0.0) {
    return 0;
  }
  return x >= static_cast<double>(mask) ? mask : static_cast<std::uint64_t>(x);
}

TEST(TypedCodec, RoundingWithoutTheLibraryIsStdRoundAtTiesNearTiesAndEveryLength) {
  std::mt19937_64 rng(1304);
  for (unsigned length = 1; length <= 64; ++length) {
    for (const bool is_signed : {false, true}) {
      for (const bool has_na : {false, true}) {
        for (const double scale : {1.0, 1e-4, 0.004, 2e-6}) {
          const SignalDef s{"x",     0, static_cast<std::uint8_t>(length), is_signed, scale, 0.0, 0.0, 0.0, "", has_na,
                            nullptr, ""};
          const double top = std::ldexp(1.0, static_cast<int>(length));
          for (int i = 0; i < 300; ++i) {
            const double k = std::floor((2.0 * (static_cast<double>(rng() >> 11U) * 0x1.0p-53) - 1.0) * top * 1.5);
            double y = k + 0.5;
            switch (i % 5) {
              case 1:
                y = std::nextafter(k + 0.5, kInf);
                break;
              case 2:
                y = std::nextafter(k + 0.5, -kInf);
                break;
              case 3:
                y = k;
                break;
              case 4:
                y = k + 0.25;
                break;
              default:
                break;
            }
            const double phys = (i % 7 == 0) ? y * scale : y;  // ties in raw steps, or the value itself
            ASSERT_EQ(to_raw(s, phys), ref_to_raw(s, phys))
                << "length " << length << (is_signed ? " signed" : " unsigned") << " value " << phys;
          }
          for (const double special : {kNan, kInf, -kInf, 0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5}) {
            ASSERT_EQ(to_raw(s, special), ref_to_raw(s, special)) << "length " << length << " value " << special;
          }
        }
      }
    }
  }
}

TEST(TypedCodec, TheE2eCrcIsTheCrcOfBytesTwoOnThenTheDataId) {
  std::mt19937_64 rng(1305);
  for (std::size_t k = 0; k < kMessageCount; ++k) {
    const MessageDef& def = messages()[k];
    for (int trial = 0; trial < 50; ++trial) {
      std::array<std::uint8_t, 66> bytes{};
      for (std::size_t i = 0; i < def.len; ++i) {
        bytes[i] = static_cast<std::uint8_t>(rng());
      }
      // The definition, in one piece: payload from byte 2, then the ID low byte first.
      std::array<std::uint8_t, 66> seq{};
      std::size_t n = 0;
      for (std::size_t i = 2; i < def.len; ++i) {
        seq[n++] = bytes[i];
      }
      seq[n++] = static_cast<std::uint8_t>(def.data_id & 0xFFU);
      seq[n++] = static_cast<std::uint8_t>(def.data_id >> 8U);
      std::uint16_t want = 0xFFFF;
      for (std::size_t i = 0; i < n; ++i) {  // bitwise, from the definition
        want ^= static_cast<std::uint16_t>(static_cast<unsigned>(seq[i]) << 8U);
        for (int b = 0; b < 8; ++b) {
          const unsigned w = want;
          want = static_cast<std::uint16_t>((w & 0x8000U) != 0U ? ((w << 1U) ^ 0x1021U) : (w << 1U));
        }
      }
      ASSERT_EQ(e2e_crc(def, bytes.data()), want) << def.name;
    }
  }
}

}  // namespace
}  // namespace cutbox::proto
