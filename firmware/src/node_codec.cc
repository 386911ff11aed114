#include "cutbox/node_codec.h"

#include <array>

#include "frame_fields.h"
#include "frame_tables.h"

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

std::uint8_t* begin(Msg m, CanFrame* out) noexcept { return start_frame(message(m), out); }

/// The alive counter, then (Crc::kWrite) the E2E CRC over it and the fields.
void finish(Msg m, std::uint8_t counter, CanFrame* out, Crc crc = Crc::kWrite) noexcept {
  out->data[2] = counter;
  if (crc == Crc::kWrite) {
    write_e2e_crc(message(m), out);
  }
}

}  // namespace

// Typed codecs: each field written or read at its table position (frame_fields.h).
using fields::get;
using fields::get_enum;
using fields::get_value;
using fields::put_bool;
using fields::put_uint;
using fields::put_value;
using tables::kCmdSignals;
using tables::kMasterStateSignals;
using tables::kOperatorSignals;
using tables::kSlaveStateSignals;
using tables::kStatusSignals;
using tables::kTraceSignals;

void encode_command(Msg which, const CommandView& c, std::uint8_t counter, CanFrame* out, Crc crc) noexcept {
  namespace k = sig::cmd;
  constexpr const auto& T = kCmdSignals;
  std::uint8_t* d = begin(which, out);
  put_bool<T, k::kEnable>(d, c.enable);
  put_uint<T, k::kBoxState>(d, static_cast<std::uint64_t>(c.box_state));
  put_uint<T, k::kCycle>(d, c.cycle);
  put_value<T, k::kFx>(d, c.wrench(0));
  put_value<T, k::kFy>(d, c.wrench(1));
  put_value<T, k::kFz>(d, c.wrench(2));
  put_value<T, k::kMz>(d, c.wrench(3));
  finish(which, counter, out, crc);
}

namespace {

/// The fields both state frames share, then the role's own (T: its table).
template <const auto& T>
void put_state(std::uint8_t* d, const StateView& s) noexcept {
  namespace k = sig::state;
  const DeviceState& ds = s.state;
  put_bool<T, k::kDeadman>(d, ds.deadman);
  put_bool<T, k::kNodeFault>(d, ds.node_fault);
  put_bool<T, k::kEnabled>(d, s.enabled);
  put_bool<T, k::kLimited>(d, s.limited);
  put_uint<T, k::kButtons>(d, ds.buttons);
  put_uint<T, k::kNodeFaultCode>(d, ds.node_fault_code);
  put_uint<T, k::kEchoCycle>(d, s.echo_cycle);
  put_value<T, k::kPx>(d, ds.pose(0));
  put_value<T, k::kPy>(d, ds.pose(1));
  put_value<T, k::kPz>(d, ds.pose(2));
  put_value<T, k::kPa>(d, ds.pose(3));
  put_value<T, k::kVx>(d, ds.vel(0));
  put_value<T, k::kVy>(d, ds.vel(1));
  put_value<T, k::kVz>(d, ds.vel(2));
  put_value<T, k::kVa>(d, ds.vel(3));
}

template <const auto& T>
void get_state(const std::uint8_t* d, StateView* out) noexcept {
  namespace k = sig::state;
  DeviceState& ds = out->state;
  ds.deadman = get<T, k::kDeadman>(d) != 0U;
  ds.node_fault = get<T, k::kNodeFault>(d) != 0U;
  ds.buttons = static_cast<std::uint8_t>(get<T, k::kButtons>(d));
  ds.node_fault_code = static_cast<std::uint8_t>(get<T, k::kNodeFaultCode>(d));
  ds.pose = Vec4(get_value<T, k::kPx>(d), get_value<T, k::kPy>(d), get_value<T, k::kPz>(d), get_value<T, k::kPa>(d));
  ds.vel = Vec4(get_value<T, k::kVx>(d), get_value<T, k::kVy>(d), get_value<T, k::kVz>(d), get_value<T, k::kVa>(d));
  out->enabled = get<T, k::kEnabled>(d) != 0U;
  out->limited = get<T, k::kLimited>(d) != 0U;
  out->echo_cycle = static_cast<std::uint32_t>(get<T, k::kEchoCycle>(d));
}

}  // namespace

void encode_state(Msg which, const StateView& s, std::uint8_t counter, CanFrame* out, Crc crc) noexcept {
  namespace k = sig::state;
  std::uint8_t* d = begin(which, out);
  if (which == Msg::kSlaveState) {
    constexpr const auto& T = kSlaveStateSignals;
    put_state<T>(d, s);
    put_value<T, k::kFx>(d, s.state.wrench(0));
    put_value<T, k::kFy>(d, s.state.wrench(1));
    put_value<T, k::kFz>(d, s.state.wrench(2));
    put_value<T, k::kMz>(d, s.state.wrench(3));
    put_bool<T, k::kChainClosed>(d, s.state.chain_closed);
  } else {
    put_state<kMasterStateSignals>(d, s);
  }
  finish(which, counter, out, crc);
}

void encode_operator(const OperatorView& o, std::uint8_t counter, CanFrame* out, Crc crc) noexcept {
  namespace k = sig::op;
  constexpr const auto& T = kOperatorSignals;
  std::uint8_t* d = begin(Msg::kOperatorCmd, out);
  put_uint<T, k::kRequest>(d, static_cast<std::uint64_t>(o.request));
  put_uint<T, k::kMode>(d, static_cast<std::uint64_t>(o.mode));
  put_uint<T, k::kConsole>(d, o.console);
  put_uint<T, k::kArg>(d, o.arg);
  put_uint<T, k::kSeq>(d, o.seq);
  put_uint<T, k::kSessionLo>(d, lo32(o.session));
  put_uint<T, k::kSessionHi>(d, hi32(o.session));
  finish(Msg::kOperatorCmd, counter, out, crc);
}

void encode_status(const StatusView& s, std::uint8_t counter, CanFrame* out, Crc crc) noexcept {
  namespace k = sig::status;
  constexpr const auto& T = kStatusSignals;
  std::uint8_t* d = begin(Msg::kBoxStatus, out);
  put_uint<T, k::kState>(d, static_cast<std::uint64_t>(s.state));
  put_uint<T, k::kMode>(d, static_cast<std::uint64_t>(s.mode));
  put_uint<T, k::kPhase>(d, static_cast<std::uint64_t>(s.phase));
  put_uint<T, k::kPage>(d, s.page);
  put_uint<T, k::kFaultCode>(d, static_cast<std::uint64_t>(s.fault));
  put_uint<T, k::kCycle>(d, s.cycle);
  if (s.page == 0) {
    put_uint<T, k::kEvent>(d, static_cast<std::uint64_t>(s.event));
    put_uint<T, k::kFaultSub>(d, s.fault_sub);
    put_uint<T, k::kAbsent>(d, s.absent_mask);
    put_uint<T, k::kLimitFlags>(d, s.limit_flags);
    put_uint<T, k::kFaultCycle>(d, s.fault_cycle);
    put_uint<T, k::kMissed>(d, s.missed_deadlines);
    put_value<T, k::kMasterAge>(d, s.master_age_s);
    put_value<T, k::kSlaveAge>(d, s.slave_age_s);
    put_uint<T, k::kE2eBad>(d, s.e2e_bad_total);
    put_value<T, k::kWakeMax>(d, s.wake_latency_max_s);
    put_value<T, k::kWakeAvg>(d, s.wake_latency_avg_s);
    put_value<T, k::kComputeMax>(d, s.compute_max_s);
    put_uint<T, k::kModeIgnored>(d, s.mode_change_ignored);
    put_uint<T, k::kRxUnknown>(d, s.rx_unknown);
    put_uint<T, k::kTxFailed>(d, s.tx_failed);
    put_uint<T, k::kMasterAgeCycles>(d, s.master_age_cycles);
    put_uint<T, k::kSlaveAgeCycles>(d, s.slave_age_cycles);
    put_bool<T, k::kMasterEnabled>(d, s.master_enabled);
    put_bool<T, k::kSlaveEnabled>(d, s.slave_enabled);
    put_bool<T, k::kChainClosed>(d, s.chain_closed);
    put_bool<T, k::kMasterLimited>(d, s.master_limited);
    put_bool<T, k::kSlaveLimited>(d, s.slave_limited);
    put_bool<T, k::kForeign>(d, s.foreign_sender);
    put_bool<T, k::kMasterFresh>(d, s.master_echo_fresh);
    put_bool<T, k::kSlaveFresh>(d, s.slave_echo_fresh);
    put_uint<T, k::kRxDropped>(d, s.rx_dropped);
    put_uint<T, k::kForeignId>(d, s.foreign_id);
    put_uint<T, k::kRxWrongBus>(d, s.rx_wrong_bus);
    put_uint<T, k::kBlockedBy>(d, static_cast<std::uint64_t>(s.blocked_by));
  } else if (s.page == 1) {
    put_uint<T, k::kSeq0>(d, s.console_seq[0]);
    put_uint<T, k::kSeq1>(d, s.console_seq[1]);
    put_uint<T, k::kSeq2>(d, s.console_seq[2]);
    put_uint<T, k::kSeq3>(d, s.console_seq[3]);
    put_uint<T, k::kSeqValid>(d, s.console_seq_valid);
    put_uint<T, k::kProfile>(d, s.profile);
    put_uint<T, k::kSessionLo>(d, lo32(s.session));
    put_uint<T, k::kSessionHi>(d, hi32(s.session));
    put_uint<T, k::kMasterKeyId>(d, s.master_key_id);
    put_uint<T, k::kSlaveKeyId>(d, s.slave_key_id);
    put_uint<T, k::kConsoleKeyId>(d, s.console_key_id);
    put_uint<T, k::kAuthBadMaster>(d, s.auth_bad_master);
    put_uint<T, k::kAuthBadSlave>(d, s.auth_bad_slave);
    put_uint<T, k::kAuthBadConsole>(d, s.auth_bad_console);
    put_uint<T, k::kNotKeyed>(d, s.not_keyed);
    put_value<T, k::kTareFx>(d, s.tare_bias(0));
    put_value<T, k::kTareFy>(d, s.tare_bias(1));
    put_value<T, k::kTareFz>(d, s.tare_bias(2));
    put_value<T, k::kTareMz>(d, s.tare_bias(3));
  }
  finish(Msg::kBoxStatus, counter, out, crc);
}

void encode_trace(const TraceView& t, std::uint8_t counter, CanFrame* out) noexcept {
  namespace k = sig::trace;
  constexpr const auto& T = kTraceSignals;
  std::uint8_t* d = begin(Msg::kBoxTrace, out);
  const LawTrace& lt = t.trace;
  put_uint<T, k::kCycle>(d, t.cycle);
  put_value<T, k::kPx>(d, lt.p_sd(0));
  put_value<T, k::kPy>(d, lt.p_sd(1));
  put_value<T, k::kPz>(d, lt.p_sd(2));
  put_value<T, k::kPa>(d, lt.p_sd(3));
  put_value<T, k::kTcx>(d, lt.tau_c(0));
  put_value<T, k::kTcy>(d, lt.tau_c(1));
  put_value<T, k::kTca>(d, lt.tau_c(3));
  put_value<T, k::kDtot>(d, lt.d_tot);
  put_value<T, k::kPivot>(d, lt.pivot);
  put_value<T, k::kRamp>(d, t.ramp);
  put_value<T, k::kFmx>(d, t.master_cmd(0));
  put_value<T, k::kFmy>(d, t.master_cmd(1));
  put_value<T, k::kFmz>(d, t.master_cmd(2));
  put_value<T, k::kMmz>(d, t.master_cmd(3));
  const unsigned sel = t.tare_sel & 3U;
  put_uint<T, k::kTareSel>(d, sel);
  switch (sel) {  // the page's own signal (the four share bits 264..287)
    case 0:
      put_value<T, k::kTareFx>(d, t.tare_bias(0));
      break;
    case 1:
      put_value<T, k::kTareFy>(d, t.tare_bias(1));
      break;
    case 2:
      put_value<T, k::kTareFz>(d, t.tare_bias(2));
      break;
    default:
      put_value<T, k::kTareMz>(d, t.tare_bias(3));
      break;
  }
  finish(Msg::kBoxTrace, counter, out);
}

Integrity decode_command(const CanFrame& f, Msg which, CommandView* out) noexcept {
  const Integrity i = check(f, which);
  if (i != Integrity::kOk) {
    return i;
  }
  namespace k = sig::cmd;
  constexpr const auto& T = kCmdSignals;
  const std::uint8_t* d = f.data.data();
  out->enable = get<T, k::kEnable>(d) != 0U;
  out->box_state = get_enum<T, k::kBoxState>(d, State::kFault);
  out->cycle = static_cast<std::uint32_t>(get<T, k::kCycle>(d));
  out->wrench =
      Vec4(get_value<T, k::kFx>(d), get_value<T, k::kFy>(d), get_value<T, k::kFz>(d), get_value<T, k::kMz>(d));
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
  const std::uint8_t* d = f.data.data();
  DeviceState& ds = out->state;
  if (which == Msg::kSlaveState) {
    constexpr const auto& T = kSlaveStateSignals;
    get_state<T>(d, out);
    ds.wrench =
        Vec4(get_value<T, k::kFx>(d), get_value<T, k::kFy>(d), get_value<T, k::kFz>(d), get_value<T, k::kMz>(d));
    ds.chain_closed = get<T, k::kChainClosed>(d) != 0U;
  } else {
    get_state<kMasterStateSignals>(d, out);
    ds.wrench = Vec4::Zero();
    ds.chain_closed = true;
  }
}

std::uint32_t state_echo_cycle(const CanFrame& f) noexcept {
  namespace k = sig::state;
  static_assert(kMasterStateSignals[k::kEchoCycle].start_bit == kSlaveStateSignals[k::kEchoCycle].start_bit &&
                    kMasterStateSignals[k::kEchoCycle].length == kSlaveStateSignals[k::kEchoCycle].length,
                "EchoCycle at the same bits in both state frames");
  return static_cast<std::uint32_t>(get<kMasterStateSignals, k::kEchoCycle>(f.data.data()));
}

Integrity decode_operator(const CanFrame& f, OperatorView* out) noexcept {
  const Integrity i = check(f, Msg::kOperatorCmd);
  if (i != Integrity::kOk) {
    return i;
  }
  namespace k = sig::op;
  constexpr const auto& T = kOperatorSignals;
  const std::uint8_t* d = f.data.data();
  out->request = get_enum<T, k::kRequest>(d, RequestKind::kProfile);
  out->mode = get_enum<T, k::kMode>(d, Mode::kC);
  out->console = static_cast<std::uint8_t>(get<T, k::kConsole>(d));
  out->arg = static_cast<std::uint8_t>(get<T, k::kArg>(d));
  out->seq = static_cast<std::uint16_t>(get<T, k::kSeq>(d));
  out->session = (get<T, k::kSessionHi>(d) << 32U) | get<T, k::kSessionLo>(d);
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
