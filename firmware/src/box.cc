#include "cutbox/box.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "cutbox/node_codec.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Msg;

constexpr std::size_t idx(Msg m) noexcept { return static_cast<std::size_t>(m); }
constexpr std::size_t kIdxMasterState = idx(Msg::kMasterState);
constexpr std::size_t kIdxSlaveState = idx(Msg::kSlaveState);
constexpr std::size_t kIdxOperator = idx(Msg::kOperatorCmd);

/// Every 10th periodic BOX_STATUS is page 1 (DESIGN.md "Frames v2").
constexpr std::uint32_t kPage1Every = 10;

std::uint32_t sat_add(std::uint32_t a, std::uint32_t b) noexcept { return (a > 0xFFFFFFFFU - b) ? 0xFFFFFFFFU : a + b; }

std::uint16_t sat16(std::uint32_t v) noexcept {
  return static_cast<std::uint16_t>(std::min<std::uint32_t>(v, 0xFFFFU));
}

double us_to_s(std::uint32_t us) noexcept { return static_cast<double>(us) * 1e-6; }

/// IDs only the box sends: received from a bus, they mean another sender.
bool box_only(std::size_t msg) noexcept {
  return msg == idx(Msg::kMasterCmd) || msg == idx(Msg::kSlaveCmd) || msg == idx(Msg::kBoxStatus) ||
         msg == idx(Msg::kBoxTrace) || msg == idx(Msg::kKeySession);
}

bool key_hello(std::size_t msg) noexcept {
  return msg == idx(Msg::kKeyHelloMaster) || msg == idx(Msg::kKeyHelloSlave) || msg == idx(Msg::kKeyHelloConsole);
}

}  // namespace

Box::Box(const Params& params, std::uint16_t load_error, const BoxConfig& config) noexcept
    : core_(params, load_error, CoreBoot{config.session, config.cycle_origin, config.emulator}), config_(config) {
  // BOX_STATUS at 100 Hz whatever the period (at least every cycle).
  const std::uint32_t period = core_.params().loop.period_us;
  status_every_ = std::max<std::uint32_t>(1U, (10000U + period / 2U) / period);
  auth_ok_ = config_.mac.valid();
  cycle64_ = config_.cycle_origin;
  // The console key depends on the Session only (KDF(K_console, Session)): every
  // console and BOX_STATUS on every bus use it from the first cycle on.
  const auto console = static_cast<std::size_t>(auth::Link::kConsole);
  if (auth_ok_ && config_.key_id[console] != 0) {
    auth::install_session_key(config_.mac, auth::slot_long_term(auth::Link::kConsole),
                              auth::slot_session(auth::Link::kConsole), auth::Link::kConsole, config_.session, 0,
                              false);
    link_[console].keyed = true;
  }
}

void Box::seal(Msg m, auth::Link l, std::uint64_t freshness, CanFrame* f) const noexcept {
  // The frame was encoded without its CRC (proto::Crc::kLeave): the seal
  // writes the MAC, then the CRC over it. A link without a key sends its MAC
  // as zeros: no receiver can verify it.
  if (auth_ok_ && link_[static_cast<std::size_t>(l)].keyed) {
    auth::seal(config_.mac, auth::slot_session(l), m, freshness, f);
  } else {
    proto::write_e2e_crc(proto::message(m), f);
  }
}

bool Box::link_live(auth::Link l, std::uint64_t now_us) const noexcept {
  const LinkAuth& a = link_[static_cast<std::size_t>(l)];
  const Params::Watchdog& w = core_.params().watchdog;
  const std::uint32_t timeout_ms = (l == auth::Link::kMaster) ? w.master_timeout_ms : w.slave_timeout_ms;
  return a.verified_any && now_us - a.verified_us <= static_cast<std::uint64_t>(timeout_ms) * 1000U;
}

E2eVerdict Box::authenticate_state(std::size_t msg, const CanFrame& f, std::uint32_t echo_cycle,
                                   std::uint64_t now_us) noexcept {
  // CONTROL_SPEC 7 "Authentication": before the counter, so a frame whose MAC
  // fails changes no receiver state (counter, twin check, watchdog).
  const auth::Link l = (msg == kIdxMasterState) ? auth::Link::kMaster : auth::Link::kSlave;
  const auto li = static_cast<std::size_t>(l);
  LinkAuth& a = link_[li];
  const std::uint64_t freshness = auth::rebuild_freshness(cycle64_, echo_cycle);
  if (a.keyed && auth::verify(config_.mac, auth::slot_session(l), static_cast<Msg>(msg), freshness, f)) {
    a.window = false;
    a.verified_any = true;
    a.verified_us = now_us;
    return E2eVerdict::kValid;
  }
  const std::uint64_t keying_us = static_cast<std::uint64_t>(core_.params().e2e.keying_ms) * 1000U;
  if (a.window && now_us - a.window_us > keying_us) {
    a.window = false;  // the node did not come within keying_ms: failures count again
  }
  if (!a.keyed || a.window) {
    counters_.not_keyed[li] = sat_add(counters_.not_keyed[li], 1);
    return E2eVerdict::kNotKeyed;
  }
  counters_.auth_bad[li] = sat_add(counters_.auth_bad[li], 1);
  return E2eVerdict::kBadMac;
}

void Box::take_key_hello(std::size_t msg, const CanFrame& f, std::uint64_t now_us) noexcept {
  if (f.iface != own_iface(msg)) {
    counters_.rx_wrong_bus = sat_add(counters_.rx_wrong_bus, 1);
    return;
  }
  proto::KeyHelloView h;
  const auto li = msg - idx(Msg::kKeyHelloMaster);  // the message names the link
  if (proto::decode_key_hello(f, &h) != proto::Integrity::kOk || h.link != li) {
    counters_.rx_bad[msg] = sat_add(counters_.rx_bad[msg], 1);
    return;
  }
  const auto l = static_cast<auth::Link>(li);
  if (!auth_ok_ || config_.key_id[li] == 0 || h.key_id != config_.key_id[li]) {
    counters_.hello_refused[li] = sat_add(counters_.hello_refused[li], 1);  // not our key: nothing to answer with
    return;
  }
  if (!auth::verify(config_.mac, auth::slot_long_term(l), static_cast<Msg>(msg), h.nonce, f)) {
    counters_.auth_bad[li] = sat_add(counters_.auth_bad[li], 1);
    return;
  }
  counters_.hello_rx[li] = sat_add(counters_.hello_rx[li], 1);
  const State st = core_.state();
  if (st != State::kBoot && st != State::kIdle && st != State::kFault) {
    counters_.hello_refused[li] = sat_add(counters_.hello_refused[li], 1);  // never while the laws run
    return;
  }
  LinkAuth& a = link_[li];
  if (a.answered_any && now_us - a.answered_us < kKeySessionGapUs) {
    counters_.hello_refused[li] = sat_add(counters_.hello_refused[li], 1);  // answered within the gap already
    return;
  }
  if (l != auth::Link::kConsole && !(a.keyed && h.nonce == a.nonce)) {
    if (a.keyed && link_live(l, now_us)) {
      // A keyed node that keeps talking does not ask again: an old KEY_HELLO
      // replayed cannot take a live link away from its node.
      counters_.hello_refused[li] = sat_add(counters_.hello_refused[li], 1);
      return;
    }
    auth::install_session_key(config_.mac, auth::slot_long_term(l), auth::slot_session(l), l, config_.session, h.nonce,
                              true);
    a.keyed = true;
    a.nonce = h.nonce;
    rx_e2e_[l == auth::Link::kMaster ? kIdxMasterState : kIdxSlaveState]
        .counter.reset();  // a fresh key: fresh counters
    a.window = true;
    a.window_us = now_us;
    counters_.keyings[li] = sat_add(counters_.keyings[li], 1);
  }
  if (l == auth::Link::kConsole) {
    a.nonce = h.nonce;  // the console's key is per Session; its answer just echoes its Nonce
  }
  a.answer = true;
  a.answered_any = true;
  a.answered_us = now_us;
}

void Box::emit_key_sessions() noexcept {
  for (std::size_t li = 0; li < auth::kLinkCount; ++li) {
    LinkAuth& a = link_[li];
    if (!a.answer) {
      continue;
    }
    a.answer = false;
    CanFrame* f = next_tx();
    if (f == nullptr) {
      return;
    }
    const auto l = static_cast<auth::Link>(li);
    proto::KeySessionView k;
    k.link = static_cast<std::uint8_t>(li);
    k.key_id = config_.key_id[li];
    k.nonce = a.nonce;
    k.session = config_.session;
    k.cycle_hi = auth::key_session_cycle_hi(cycle64_);
    const Msg m = Msg::kKeySession;
    proto::encode_key_session(k, tx_counter_[idx(m)], f);
    auth::seal(config_.mac, auth::slot_long_term(l), m, a.nonce, f);
    const std::uint8_t slave_bus = config_.shared_bus ? kBusMaster : kBusSlave;
    sent(m, l == auth::Link::kMaster ? kBusMaster : (l == auth::Link::kSlave ? slave_bus : console_iface()), f);
  }
}

std::uint8_t Box::console_iface() const noexcept {
  switch (core_.params().bus.console_bus) {
    case 1:
      return config_.shared_bus ? kBusMaster : kBusSlave;
    case 2:
      return kBusConsole;
    default:
      return kBusMaster;
  }
}

std::uint8_t Box::own_iface(std::size_t msg) const noexcept {
  const std::uint8_t slave_bus = config_.shared_bus ? kBusMaster : kBusSlave;
  if (msg == kIdxSlaveState || msg == idx(Msg::kKeyHelloSlave)) {
    return slave_bus;
  }
  if (msg == kIdxOperator || msg == idx(Msg::kKeyHelloConsole)) {
    return console_iface();
  }
  return kBusMaster;
}

E2eVerdict Box::judge(std::size_t msg, const CanFrame& f, bool stalled) noexcept {
  // The alive counter of an intact, authenticated frame.
  RxE2e& st = rx_e2e_[msg];
  const std::size_t len = proto::messages()[msg].len;
  const auto max_step = static_cast<std::uint8_t>(std::min<std::uint32_t>(core_.params().e2e.max_counter_step, 255U));
  E2eVerdict v = st.counter.check(f.data[2], max_step);
  if (v == E2eVerdict::kStale) {
    // The same counter again: a stale repeat, unless the payload differs (a
    // second sender on the same ID: CONTROL_SPEC 7 "Bus"). State unchanged.
    return std::memcmp(st.last.data(), f.data.data(), len) == 0 ? E2eVerdict::kStale : E2eVerdict::kBadTwin;
  }
  // Taken (a jump resynchronises: one jump is one bad frame).
  std::memcpy(st.last.data(), f.data.data(), len);
  if (v == E2eVerdict::kBadCounter && stalled) {
    // After a stall the kernel may have dropped queued frames: the box's own
    // fault, never the node's (LOOP_OVERRUN judges it).
    v = E2eVerdict::kValid;
  }
  return v;
}

void Box::take_operator(const CanFrame& f, Inputs& in) noexcept {
  // Requests: intact and on the console bus; Session, console and Seq are the
  // core's to judge (a repeated alive counter is harmless: the Seq is the edge).
  proto::OperatorView ov;
  if (proto::decode_operator(f, &ov) != proto::Integrity::kOk) {
    counters_.rx_bad[kIdxOperator] = sat_add(counters_.rx_bad[kIdxOperator], 1);
    return;
  }
  if (in.op_count >= kMaxRequestsPerCycle) {
    counters_.rx_dropped = sat_add(counters_.rx_dropped, 1);
    return;
  }
  OperatorInput& op = in.ops[in.op_count++];
  // A request for another Session is the core's REFUSED_SESSION; for this one
  // the MAC must verify under the console key (REFUSED_AUTH; DISENGAGE aside).
  if (ov.session == config_.session) {
    const auth::Link c = auth::Link::kConsole;
    const bool ok = auth_ok_ && link_[static_cast<std::size_t>(c)].keyed &&
                    auth::verify(config_.mac, auth::slot_session(c), Msg::kOperatorCmd,
                                 auth::operator_freshness(ov.console, ov.seq), f);
    op.mac_failed = !ok;
    if (!ok) {
      const auto ci = static_cast<std::size_t>(c);
      counters_.auth_bad[ci] = sat_add(counters_.auth_bad[ci], 1);
    }
  }
  op.present = true;
  op.console = ov.console;
  op.seq = ov.seq;
  op.session = ov.session;
  op.kind = ov.request;
  op.mode = ov.mode;
  op.arg = ov.arg;
}

void Box::take_node_frame(std::size_t msg, const CanFrame& f, Inputs& in, std::uint64_t now_us, bool running,
                          bool stalled) noexcept {
  NodeInput& node = (msg == kIdxMasterState) ? in.master : in.slave;
  E2eVerdict v = E2eVerdict::kBadBus;
  proto::StateView view;
  if (f.iface == own_iface(msg)) {
    switch (proto::check_integrity(proto::messages()[msg], f)) {
      case proto::Integrity::kOk: {
        // The MAC first, on the EchoCycle alone: a forged frame costs no decode.
        const std::uint32_t echo = proto::state_echo_cycle(f);
        v = authenticate_state(msg, f, echo, now_us);
        RxE2e& st = rx_e2e_[msg];
        if (v == E2eVerdict::kValid && st.counter.seen() && serial_diff(echo, st.echo) < 0) {
          // An authentic frame answering an older command than the last valid
          // one: a replay (a node's answers never go back under one key). Stale,
          // and it changes no receiver state: the counter is not resynchronised on it.
          v = E2eVerdict::kStale;
        } else if (v == E2eVerdict::kValid) {
          v = judge(msg, f, stalled);
        }
        if (v == E2eVerdict::kValid) {
          st.echo = echo;
          proto::decode_state_intact(f, static_cast<Msg>(msg), &view);  // checked above: the CRC once
        }
        break;
      }
      case proto::Integrity::kBadLength:
        v = E2eVerdict::kBadLength;
        break;
      case proto::Integrity::kBadCrc:
        v = E2eVerdict::kBadCrc;
        break;
    }
  } else {
    counters_.rx_wrong_bus = sat_add(counters_.rx_wrong_bus, 1);  // no receiver state changes
  }
  if (v == E2eVerdict::kValid) {
    // Echo age (CONTROL_SPEC 7): in ENGAGE/ACTIVE a state must answer one of
    // the last echo_max_age commands; in BOOT/IDLE/FAULT any age keeps the
    // node present and the core judges freshness.
    const std::int32_t age = serial_diff(core_.next_cycle(), view.echo_cycle);
    if (running && age <= 0) {
      v = E2eVerdict::kBadEcho;
    } else if (running && age > static_cast<std::int32_t>(core_.params().e2e.echo_max_age)) {
      v = E2eVerdict::kStaleEcho;
    }
  }
  if (is_bad(v)) {
    counters_.rx_bad[msg] = sat_add(counters_.rx_bad[msg], 1);
  } else if (v == E2eVerdict::kStale || v == E2eVerdict::kStaleEcho) {
    counters_.rx_stale[msg] = sat_add(counters_.rx_stale[msg], 1);
  }
  if (node.frame_count < kMaxFramesPerCycle) {
    node.verdicts[node.frame_count++] = v;
  } else if (stalled) {
    // A stall's backlog: dropped unjudged, never bad; the newest valid state is still used.
    node.dropped = static_cast<std::uint16_t>(std::min(0xFFFF, node.dropped + 1));
    counters_.rx_dropped = sat_add(counters_.rx_dropped, 1);
  } else {
    node.frames_overflow = static_cast<std::uint16_t>(std::min(0xFFFF, node.frames_overflow + 1));
  }
  if (v == E2eVerdict::kStaleEcho) {
    node.has_stale = true;
    node.stale_echo_cycle = view.echo_cycle;
    node.stale_enabled = view.enabled;
    node.stale_deadman = view.state.deadman;
    node.stale_chain_closed = view.state.chain_closed;
  }
  if (v == E2eVerdict::kValid) {
    node.state = view.state;
    node.has_new_state = true;
    node.arrival_us = (f.timestamp_us != 0) ? f.timestamp_us : now_us;
    node.echo_cycle = view.echo_cycle;
    node.enabled = view.enabled;
    node.limited = view.limited;
  }
}

void Box::sent(Msg m, std::uint8_t iface, CanFrame* f) noexcept {
  // Every frame the box produces: its bus, no receive time, its message's
  // alive counter advanced and counted.
  f->iface = iface;
  f->timestamp_us = 0;
  tx_counter_[idx(m)] = static_cast<std::uint8_t>(tx_counter_[idx(m)] + 1U);
  counters_.tx[idx(m)] = sat_add(counters_.tx[idx(m)], 1);
}

proto::CanFrame* Box::next_tx() noexcept {
  if (tx_.count >= kMaxTxPerCycle) {
    return nullptr;  // cannot happen: at most 2 commands + 3 status + 1 trace per cycle
  }
  return &tx_.frames[tx_.count++];
}

void Box::emit_status(const Status& st) noexcept {
  proto::StatusView v;
  const bool changed = st.state != last_state_ || st.fault != last_fault_;
  last_state_ = st.state;
  last_fault_ = st.fault;
  if (!changed && cycles_ % status_every_ != 0) {
    return;
  }
  if (!changed) {
    ++status_periodic_;
  }
  // A change is reported on page 0 at once; every 10th periodic frame is page 1.
  v.page = (!changed && status_periodic_ % kPage1Every == 0) ? 1U : 0U;
  v.state = st.state;
  v.mode = st.mode;
  v.phase = st.phase;
  v.fault = st.fault;
  v.cycle = st.cycle;
  v.event = st.event;
  v.fault_sub = st.fault_sub;
  v.absent_mask = st.absent_mask;
  v.limit_flags = st.limit_flags;
  v.fault_cycle = st.fault_cycle;
  v.missed_deadlines = st.missed_deadlines;
  v.master_age_s = us_to_s(st.master_age_us);
  v.slave_age_s = us_to_s(st.slave_age_us);
  v.e2e_bad_total = st.e2e_bad_total;
  v.wake_latency_max_s = us_to_s(loop_.wake_latency_max_us);
  v.wake_latency_avg_s = us_to_s(loop_.wake_latency_avg_us);
  v.compute_max_s = us_to_s(loop_.compute_max_us);
  v.mode_change_ignored = st.mode_change_ignored;
  v.rx_unknown = sat16(counters_.rx_unknown);
  v.tx_failed = sat16(tx_failed_total_);
  v.master_age_cycles = st.master_echo_age;
  v.slave_age_cycles = st.slave_echo_age;
  v.master_enabled = st.master_enabled;
  v.slave_enabled = st.slave_enabled;
  v.chain_closed = st.chain_closed;
  v.master_limited = st.master_limited;
  v.slave_limited = st.slave_limited;
  v.foreign_sender = st.foreign;
  v.master_echo_fresh = st.master_fresh;
  v.slave_echo_fresh = st.slave_fresh;
  v.rx_dropped = sat16(counters_.rx_dropped);
  v.foreign_id = st.foreign_id;
  v.rx_wrong_bus = sat16(counters_.rx_wrong_bus);
  v.blocked_by = st.blocked_by;
  v.console_seq = st.console_seq;
  v.console_seq_valid = st.console_seq_valid;
  v.session = st.session;
  v.master_key_id = config_.key_id[0];
  v.slave_key_id = config_.key_id[1];
  v.console_key_id = config_.key_id[2];
  v.auth_bad_master = sat16(counters_.auth_bad[0]);
  v.auth_bad_slave = sat16(counters_.auth_bad[1]);
  v.auth_bad_console = sat16(counters_.auth_bad[2]);
  v.not_keyed = sat16(sat_add(sat_add(counters_.not_keyed[0], counters_.not_keyed[1]), counters_.not_keyed[2]));
  v.tare_bias = st.tare_bias;
  v.profile = st.profile;

  const Msg m = Msg::kBoxStatus;
  const auto send_on = [&](std::uint8_t iface) {
    CanFrame* f = next_tx();
    if (f == nullptr) {
      return;
    }
    proto::encode_status(v, tx_counter_[idx(m)], f, proto::Crc::kLeave);  // the seal writes it
    seal(m, auth::Link::kConsole, cycle64_, f);
    sent(m, iface, f);
  };
  // On the master, slave and console buses (CONTROL_SPEC 7 "Requests").
  send_on(kBusMaster);
  if (!config_.shared_bus) {
    send_on(kBusSlave);
  }
  if (console_iface() == kBusConsole) {
    send_on(kBusConsole);
  }
}

void Box::emit_trace(const Status& st) noexcept {
  const Params::Trace& tr = core_.params().trace;
  if (!tr.enable || cycles_ % tr.decimation != 0) {
    return;
  }
  CanFrame* f = next_tx();
  if (f == nullptr) {
    return;
  }
  proto::TraceView v;
  v.cycle = st.cycle;
  v.trace = out_.trace;
  v.ramp = st.ramp_s;
  v.master_cmd = out_.master.wrench;
  v.tare_sel = static_cast<std::uint8_t>(st.cycle & 3U);
  v.tare_bias = st.tare_bias;
  const Msg m = Msg::kBoxTrace;
  proto::encode_trace(v, tx_counter_[idx(m)], f);
  sent(m, config_.trace_own_iface ? kBusTrace : kBusMaster, f);
}

void Box::emit_command(Msg m, const proto::CommandView& c, std::uint8_t iface) noexcept {
  CanFrame* f = next_tx();  // the two commands come first: always room
  if (f == nullptr) {
    return;
  }
  proto::encode_command(m, c, tx_counter_[idx(m)], f, proto::Crc::kLeave);  // the seal writes it
  seal(m, m == Msg::kMasterCmd ? auth::Link::kMaster : auth::Link::kSlave, cycle64_, f);
  sent(m, iface, f);
}

const Box::TxBatch& Box::final_frames() noexcept {
  tx_.count = 0;
  proto::CommandView c;
  const State st = out_.status.state;
  c.box_state = cycles_ == 0 ? State::kBoot : (st == State::kFault ? State::kFault : State::kIdle);
  c.cycle = core_.next_cycle();
  c.enable = false;
  c.wrench = Vec4::Zero();
  const std::uint64_t freshness = auth::rebuild_freshness(cycle64_, c.cycle);
  const Msg msgs[2] = {Msg::kMasterCmd, Msg::kSlaveCmd};
  for (const Msg m : msgs) {
    CanFrame* f = next_tx();
    if (f == nullptr) {
      break;
    }
    proto::encode_command(m, c, tx_counter_[idx(m)], f, proto::Crc::kLeave);
    seal(m, m == Msg::kMasterCmd ? auth::Link::kMaster : auth::Link::kSlave, freshness, f);
    sent(m, m == Msg::kMasterCmd ? kBusMaster : kBusSlave, f);
  }
  return tx_;
}

const Box::TxBatch& Box::step(const CycleInput& cycle) noexcept {
  const std::uint64_t now_us = cycle.now_us;
  const CanFrame* rx = cycle.rx;
  const std::size_t rx_count = rx == nullptr ? 0 : cycle.rx_count;
  loop_ = cycle.loop;
  tx_failed_total_ = sat_add(tx_failed_total_, cycle.tx_failed);
  Inputs in;
  in.bus = cycle.bus;
  in.loop_overruns = loop_.overruns_total;
  const bool running = core_.running();
  // What queued before the first cycle (a daemon's start: sockets open, keys,
  // real-time setup) is a backlog like a stall's, not a babbling node.
  const bool stalled = cycles_ == 0 || core_.stalled_at(now_us);
  std::array<std::size_t, kBusIndexCount> per_bus{};
  for (std::size_t i = 0; i < rx_count; ++i) {
    const CanFrame& f = rx[i];
    const std::size_t bus = std::min<std::size_t>(f.iface, kBusIndexCount - 1U);
    if (++per_bus[bus] > kRxBudgetPerBus) {
      // Each bus has its own budget: a flood on one cannot starve another.
      counters_.rx_dropped = sat_add(counters_.rx_dropped, 1);
      counters_.rx_dropped_bus[bus] = sat_add(counters_.rx_dropped_bus[bus], 1);
      continue;
    }
    const std::size_t msg = proto::message_index(f.id);
    if (msg >= proto::kMessageCount) {
      counters_.rx_unknown = sat_add(counters_.rx_unknown, 1);
      continue;
    }
    counters_.rx[msg] = sat_add(counters_.rx[msg], 1);
    if (box_only(msg)) {
      // Only the box sends this ID (the box never receives its own frames):
      // another sender is on the bus (CONTROL_SPEC 7).
      counters_.rx_foreign = sat_add(counters_.rx_foreign, 1);
      in.foreign_frames = static_cast<std::uint16_t>(std::min(0xFFFF, in.foreign_frames + 1));
      in.foreign_id = static_cast<std::uint16_t>(f.id);
      continue;
    }
    if (key_hello(msg)) {
      take_key_hello(msg, f, now_us);
      continue;
    }
    if (msg == kIdxOperator) {
      if (f.iface != own_iface(msg)) {
        counters_.rx_wrong_bus = sat_add(counters_.rx_wrong_bus, 1);
        counters_.rx_bad[msg] = sat_add(counters_.rx_bad[msg], 1);
        continue;  // requests only from the console bus
      }
      take_operator(f, in);
      continue;
    }
    take_node_frame(msg, f, in, now_us, running, stalled);
  }

  out_ = core_.step(now_us, in);
  const Status& st = out_.status;
  cycle64_ = auth::rebuild_freshness(cycle64_, st.cycle);
  tx_.count = 0;
  ++cycles_;

  proto::CommandView cmd;
  cmd.box_state = st.state;
  cmd.cycle = st.cycle;
  cmd.enable = out_.master.enable;
  cmd.wrench = out_.master.wrench;
  emit_command(Msg::kMasterCmd, cmd, kBusMaster);
  cmd.enable = out_.slave.enable;
  cmd.wrench = out_.slave.wrench;
  emit_command(Msg::kSlaveCmd, cmd, kBusSlave);  // the daemon maps it to the one port when shared
  emit_status(st);
  emit_trace(st);
  emit_key_sessions();
  return tx_;
}

}  // namespace cutbox
