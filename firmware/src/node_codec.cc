#include "cutbox/node_codec.h"

#include <array>

namespace cutbox::proto {
namespace {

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

}  // namespace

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
    out->event = to_enum(v[k::kEvent], Event::kRefusedAuth);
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
    out->blocked_by = to_enum(v[k::kBlockedBy], Event::kRefusedAuth);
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

Msg key_hello_msg(std::uint8_t link) noexcept {
  return link == 0 ? Msg::kKeyHelloMaster : (link == 1 ? Msg::kKeyHelloSlave : Msg::kKeyHelloConsole);
}

void encode_key_hello(const KeyHelloView& h, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::key;
  std::array<double, k::kHelloCount> v{};
  v[k::kLink] = static_cast<double>(h.link);
  v[k::kKeyId] = static_cast<double>(h.key_id);
  v[k::kNonceLo] = static_cast<double>(lo32(h.nonce));
  v[k::kNonceHi] = static_cast<double>(hi32(h.nonce));
  encode(key_hello_msg(h.link), v.data(), counter, out);
}

void encode_key_session(const KeySessionView& ks, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::key;
  std::array<double, k::kSessionCount> v{};
  v[k::kLink] = static_cast<double>(ks.link);
  v[k::kKeyId] = static_cast<double>(ks.key_id);
  v[k::kNonceLo] = static_cast<double>(lo32(ks.nonce));
  v[k::kNonceHi] = static_cast<double>(hi32(ks.nonce));
  v[k::kSessionLo] = static_cast<double>(lo32(ks.session));
  v[k::kSessionHi] = static_cast<double>(hi32(ks.session));
  v[k::kCycleHi] = static_cast<double>(ks.cycle_hi);
  encode(Msg::kKeySession, v.data(), counter, out);
}

Integrity decode_key_hello(const CanFrame& f, KeyHelloView* out) noexcept {
  const std::size_t i = message_index(f.id);
  if (i != static_cast<std::size_t>(Msg::kKeyHelloMaster) && i != static_cast<std::size_t>(Msg::kKeyHelloSlave) &&
      i != static_cast<std::size_t>(Msg::kKeyHelloConsole)) {
    return Integrity::kBadLength;
  }
  const auto which = static_cast<Msg>(i);
  const Integrity r = check(f, which);
  if (r != Integrity::kOk) {
    return r;
  }
  namespace k = sig::key;
  std::array<double, k::kHelloCount> v{};
  decode(which, f, v.data());
  out->link = static_cast<std::uint8_t>(v[k::kLink]);
  out->key_id = static_cast<std::uint8_t>(v[k::kKeyId]);
  out->nonce = join64(v[k::kNonceLo], v[k::kNonceHi]);
  return Integrity::kOk;
}

Integrity decode_key_session(const CanFrame& f, KeySessionView* out) noexcept {
  const Integrity r = check(f, Msg::kKeySession);
  if (r != Integrity::kOk) {
    return r;
  }
  namespace k = sig::key;
  std::array<double, k::kSessionCount> v{};
  decode(Msg::kKeySession, f, v.data());
  out->link = static_cast<std::uint8_t>(v[k::kLink]);
  out->key_id = static_cast<std::uint8_t>(v[k::kKeyId]);
  out->nonce = join64(v[k::kNonceLo], v[k::kNonceHi]);
  out->session = join64(v[k::kSessionLo], v[k::kSessionHi]);
  out->cycle_hi = static_cast<std::uint16_t>(v[k::kCycleHi]);
  return Integrity::kOk;
}

}  // namespace cutbox::proto
