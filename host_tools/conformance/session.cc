#include "conformance/session.h"

#include <algorithm>
#include <cmath>

#include "cutbox/auth.h"

namespace cutbox::conformance {

using proto::CanFrame;

BusSession::BusSession(const Plan& plan, const Role& role, double probe_N, BoxEnd& box, SocketCanPort& port,
                       const Sessions& sessions)
    : plan_(plan),
      role_(role),
      box_(box),
      port_(port),
      sessions_(sessions),
      cycle64_(plan.start_cycle64),
      small_(0.25 * Vec4(probe_N, 0.0, 0.0, 0.0)),
      probe_(probe_N, 0.0, 0.0, 0.0) {
  rec_.sent.reserve(static_cast<std::size_t>(plan.total_periods + 16U));
  rec_.sent_frames.reserve(rec_.sent.capacity());
  rec_.sent_old.reserve(rec_.sent.capacity());
  rec_.rx.reserve(rec_.sent.capacity() * 2U);
  rec_.hellos.reserve(rec_.sent.capacity());
  rec_.wakes.reserve(rec_.rx.capacity());
}

std::uint64_t BusSession::send_frame(const CanFrame& f) {
  const std::uint64_t t_send = clock_.now_us();  // before: the node cannot have it earlier
  if (!port_.send(f)) {
    ++rec_.send_fail;
  }
  return t_send;
}

// A command sealed under the current key, the 64-bit cycle c64 as freshness.
void BusSession::send(const proto::CommandView& c, std::uint64_t c64, Phase phase, std::size_t step, bool old) {
  CanFrame f;
  proto::encode_command(role_.cmd_msg, c, counter_++, &f);
  box_.seal(box_.current(), role_.cmd_msg, c64, &f);
  const std::uint64_t t_send = send_frame(f);
  (old ? rec_.sent_old : rec_.sent).push_back(Sent{c.cycle, c64, t_send, phase, step});
  if (!old) {
    rec_.sent_frames.push_back(f);
  }
}

// The box's answer to the node's newest KEY_HELLO read since since_us that
// verified (Box::take_key_hello in BOOT / IDLE): a KEY_SESSION for its Nonce
// in `session`, CycleHi for the next command's cycle (auth::
// key_session_cycle_hi: the high word of cycle + 2^31); once per Nonce
// and Session, again only when the node still asks 100 ms after the answer
// (it was lost). Returns the key's index, or -1 when nothing was answered.
int BusSession::serve_hellos(std::uint64_t since_us, std::uint64_t session, std::size_t step) {
  const HelloRx* h = nullptr;
  for (auto it = rec_.hellos.rbegin(); it != rec_.hellos.rend() && it->read_us >= since_us; ++it) {
    if (it->ok) {
      h = &*it;
      break;
    }
  }
  if (h == nullptr) {
    return -1;
  }
  const bool same = answered_any_ && h->nonce == answered_nonce_ && session == answered_session_;
  if (same && h->read_us < answered_us_ + 100000U) {
    return -1;
  }
  CanFrame ks;
  const int k = box_.answer(session, h->nonce, auth::key_session_cycle_hi(cycle64_ + 1U), ks_counter_++, &ks);
  answered_us_ = send_frame(ks);
  answered_any_ = true;
  answered_nonce_ = h->nonce;
  answered_session_ = session;
  rec_.key_sessions.push_back(Recorded{ks, answered_us_, step});
  return k;
}

void BusSession::receive(std::uint64_t now, Phase phase, std::size_t si) {
  const std::uint32_t hello_id = proto::message(role_.hello_msg).id;
  for (std::size_t n = port_.recv_all(buf_.data(), buf_.size()); n > 0; n = port_.recv_all(buf_.data(), buf_.size())) {
    for (std::size_t i = 0; i < n; ++i) {
      const CanFrame& f = buf_[i];
      const std::uint64_t t_rx = f.timestamp_us != 0 ? f.timestamp_us : now;
      if (f.id == hello_id) {
        proto::KeyHelloView h;
        const bool ok = box_.check_hello(f, &h) == BoxEnd::Hello::kOk;
        rec_.hellos.push_back(HelloRx{t_rx, std::max(now, t_rx), ok, h.key_id, h.nonce, si});
        continue;
      }
      if (f.id != role_.state_def->id) {
        ++rec_.foreign_cmds;  // a command or a KEY_SESSION: another box
        continue;
      }
      Rx r{};
      r.t_us = t_rx;
      r.read_us = std::max(now, r.t_us);  // the port read it after `now`
      r.fd = f.fd;
      r.brs = f.brs;
      r.len = f.len;
      r.counter = f.data[2];
      r.integrity = proto::decode_state(f, role_.state_msg, &r.v);
      r.decoded = r.integrity == proto::Integrity::kOk;
      r.key = -1;
      if (r.decoded) {
        // Freshness: the 64-bit cycle answered, rebuilt around the box's
        // (Box::authenticate_state); 0 before the node answered any.
        r.key = box_.verify(role_.state_msg, auth::rebuild_freshness(cycle64_, r.v.echo_cycle), f);
        if (r.key < 0 && r.v.echo_cycle == 0) {
          r.key = box_.verify(role_.state_msg, 0, f);
        }
      }
      r.phase = phase;
      r.step = si;
      rec_.rx.push_back(r);
    }
    if (n < buf_.size()) {
      break;
    }
  }
}

// Before the first period: fault in the records' pages and run the codec
// and MAC paths once (the forger's key is derived here), so that none of it
// happens first inside a judged phase: under user-mode-linux a first touch is
// slow and holds the emulated machine while this tool's own wake-ups look on
// time.
void BusSession::prepare() {
  const auto prefault = [](auto& v) {
    v.resize(v.capacity());
    v.clear();
  };
  prefault(rec_.sent);
  prefault(rec_.sent_frames);
  prefault(rec_.sent_old);
  prefault(rec_.rx);
  prefault(rec_.hellos);
  prefault(rec_.wakes);
  rec_.key_forger = box_.unannounced(sessions_.forger, 0);
  {
    CanFrame f;
    proto::encode_command(role_.cmd_msg, proto::CommandView{}, 0, &f);
    box_.seal(rec_.key_forger, role_.cmd_msg, 1U, &f);
    proto::StateView sv;
    (void)proto::decode_state(f, role_.state_msg, &sv);
    (void)box_.verify(role_.state_msg, 1U, f);
    proto::KeyHelloView kh;
    (void)box_.check_hello(f, &kh);
  }
  next_ = clock_.now_us() + plan_.period_us;
}

bool BusSession::run(const volatile std::sig_atomic_t* stop) {
  prepare();
  for (std::size_t si = 0; si < plan_.steps.size() && *stop == 0; ++si) {
    begin_step(si);
    for (std::uint64_t k = 0; k < plan_.steps[si].n && *stop == 0; ++k) {
      if (!period(si, k)) {
        break;
      }
    }
  }
  // Late answers of the last commands.
  clock_.sleep_until_us(clock_.now_us() + 2U * plan_.period_us);
  receive(clock_.now_us(), plan_.steps.back().phase, plan_.steps.size() - 1U);
  return *stop == 0;
}

void BusSession::begin_step(std::size_t si) {
  const Phase phase = plan_.steps[si].phase;
  const std::uint64_t step_from_us = clock_.now_us();
  if (phase == Phase::kSilent) {
    silent_from_us_ = step_from_us;
  }
  if (phase == Phase::kBad) {
    bad_from_us_ = step_from_us;
  }
  if (phase == Phase::kRewake) {
    rec_.silent_last_cycle = static_cast<std::uint32_t>(cycle64_);
    cycle64_ -= 100000U;  // as a restarted box: far behind the node's last accepted Cycle
  }
  if (phase == Phase::kReplay && rec_.replay_seq.empty()) {
    // Session A's commands around its first limref probe, consecutive
    // (counter and Cycle +1 each): 5 of rest, the probe, 5 of rest.
    const std::vector<Sent>& sent = rec_.sent;
    std::size_t l0 = sent.size();
    for (std::size_t i = 0; i < sent.size(); ++i) {
      if (sent[i].phase == Phase::kLimRef) {
        l0 = i;
        break;
      }
    }
    if (l0 >= 5U && l0 + plan_.replay_n - 5U <= sent.size()) {
      for (std::size_t i = l0 - 5U; i < l0 + plan_.replay_n - 5U; ++i) {
        rec_.replay_seq.push_back(i);
        rec_.replay_cycles.insert(sent[i].cycle);
      }
    }
  }
  quiet_hello_k_ = 0;
}

bool BusSession::period(std::size_t si, std::uint64_t k) {
  const Phase phase = plan_.steps[si].phase;
  clock_.sleep_until_us(next_);
  const std::uint64_t now = clock_.now_us();
  rec_.wakes.push_back(now);
  next_ += plan_.period_us;
  if (next_ <= now) {
    next_ = now + plan_.period_us;  // late: no burst of commands
  }
  receive(now, phase, si);
  // The box's side of the handshake: at start (A), as a restarted box (B, C).
  if (phase == Phase::kListen) {
    const int kk = serve_hellos(0, sessions_.a, si);
    rec_.key_a = (kk >= 0 && rec_.key_a < 0) ? kk : rec_.key_a;
  } else if (phase == Phase::kRewake) {
    const int kk = serve_hellos(silent_from_us_, sessions_.b, si);
    rec_.key_b = (kk >= 0 && rec_.key_b < 0) ? kk : rec_.key_b;
  } else if (phase == Phase::kRekey) {
    const int kk = serve_hellos(bad_from_us_, sessions_.c, si);
    rec_.key_c = (kk >= 0 && rec_.key_c < 0) ? kk : rec_.key_c;
  }
  if (phase == Phase::kHello || phase == Phase::kListen || phase == Phase::kSilent) {
    return true;
  }
  if (phase == Phase::kQuiet) {
    if (quiet_hello_k_ == 0 && !rec_.hellos.empty() && rec_.hellos.back().step == si) {
      quiet_hello_k_ = k + 1U;
    }
    // Re-keying: the step ends 3 periods after its first KEY_HELLO.
    return !(quiet_hello_k_ > 0 && k >= quiet_hello_k_ + 2U);
  }
  if (phase == Phase::kReplay || phase == Phase::kOldKs) {
    send_replayed(si, k);
    return true;
  }
  if (phase == Phase::kKsReplay && k == 3) {
    replay_key_sessions();
  }
  if (phase == Phase::kBad) {
    send_bad(si, k);
    return true;
  }
  if (phase == Phase::kForged) {
    send_forged(k);
  }
  send_command(si, k);
  return true;
}

// oldks: A's KEY_SESSION first (the node re-keys: its Nonce is open), then A's
// commands from the third period on; replay: A's commands from the first.
void BusSession::send_replayed(std::size_t si, std::uint64_t k) {
  const Phase phase = plan_.steps[si].phase;
  const std::uint64_t first = phase == Phase::kOldKs ? 3U : 0U;
  if (phase == Phase::kOldKs && k == 0 && !rec_.key_sessions.empty()) {
    (void)send_frame(rec_.key_sessions.front().frame);
    ++rec_.oldks_replayed;
  }
  if (k >= first && k - first < rec_.replay_seq.size()) {
    const std::size_t idx = rec_.replay_seq[static_cast<std::size_t>(k - first)];
    const std::uint64_t t_send = send_frame(rec_.sent_frames[idx]);
    rec_.sent_replay.push_back(Sent{rec_.sent[idx].cycle, rec_.sent[idx].cycle64, t_send, phase, si});
  }
}

// The first KEY_SESSION of A and of B, as recorded, while the node is keyed
// (under C) and safe.
void BusSession::replay_key_sessions() {
  for (const Phase from : {Phase::kListen, Phase::kRewake}) {
    const auto r = std::find_if(rec_.key_sessions.begin(), rec_.key_sessions.end(),
                                [&](const Recorded& ks) { return plan_.steps[ks.step].phase == from; });
    if (r != rec_.key_sessions.end()) {
      const std::uint64_t t_ks = send_frame(r->frame);
      rec_.ks_replay_us = rec_.ks_replay_us == 0 ? t_ks : rec_.ks_replay_us;
      ++rec_.ks_replayed;
    }
  }
}

// A command the node must discard: Enable = 1, W / 4, the next Cycle (it
// would be accepted but for its frame), in turn: a wrong CRC, an alive
// counter jumping by max_counter_step + 1 (a receiver resynchronises on
// it, so every one jumps again), the last intact counter repeated. Its
// MAC is good (sealed before the CRC is broken).
void BusSession::send_bad(std::size_t si, std::uint64_t k) {
  proto::CommandView c;
  c.box_state = State::kActive;
  c.cycle = static_cast<std::uint32_t>(++cycle64_);
  c.enable = true;
  c.wrench = small_;
  const auto last_intact = static_cast<std::uint8_t>(counter_ - 1U);
  const std::size_t kind = static_cast<std::size_t>(k % 3U);
  std::uint8_t ctr = counter_;  // CRC: the counter is never judged
  if (kind == 1) {
    ctr = static_cast<std::uint8_t>(last_intact + plan_.max_step + 1U);
    counter_ = static_cast<std::uint8_t>(ctr + 1U);
  } else if (kind == 2) {
    ctr = last_intact;
  }
  CanFrame f;
  proto::encode_command(role_.cmd_msg, c, ctr, &f);
  box_.seal(box_.current(), role_.cmd_msg, cycle64_, &f);
  if (kind == 0) {
    f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
  }
  const std::uint64_t t_send = send_frame(f);
  rec_.sent_bad.push_back(Sent{c.cycle, cycle64_, t_send, Phase::kBad, si});
  ++rec_.bad_kinds_sent[kind];
}

// A forger's command: the next Cycle and alive counter, a good CRC,
// Enable = 1 with W; its MAC in turn under a key the node does not hold
// (a Session no KEY_SESSION announced) and with flipped bytes. The box's
// own command with that Cycle and counter follows (Enable = 0).
void BusSession::send_forged(std::uint64_t k) {
  proto::CommandView fc;
  fc.box_state = State::kActive;
  fc.cycle = static_cast<std::uint32_t>(cycle64_ + 1U);
  fc.enable = true;
  fc.wrench = probe_;
  CanFrame f;
  proto::encode_command(role_.cmd_msg, fc, counter_, &f);
  const std::size_t kind = static_cast<std::size_t>(k % 2U);
  if (kind == 0) {
    box_.seal(rec_.key_forger, role_.cmd_msg, cycle64_ + 1U, &f);
  } else {
    box_.seal(box_.current(), role_.cmd_msg, cycle64_ + 1U, &f);
    f.data[auth::mac_offset(role_.cmd_msg)] ^= 0xA5U;
    const std::uint16_t crc = proto::e2e_crc(proto::message(role_.cmd_msg), f.data.data());
    f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
    f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
  }
  (void)send_frame(f);
  ++rec_.forged_sent[kind];
}

// The box's own command of the phase; in old, followed by one whose Cycle does
// not advance.
void BusSession::send_command(std::size_t si, std::uint64_t k) {
  const Phase phase = plan_.steps[si].phase;
  proto::CommandView c;
  c.box_state = phase_box_idle(phase) ? State::kIdle : State::kActive;
  c.cycle = static_cast<std::uint32_t>(++cycle64_);
  c.enable = phase_enables(phase);
  c.wrench = Vec4::Zero();
  const double dir = plan_.steps[si].dir;
  const double lim_f = plan_.lim_f;
  const double lim_m = plan_.lim_m;
  switch (phase) {
    case Phase::kCold:
    case Phase::kMove:
    case Phase::kHold:
    case Phase::kLatched:
    case Phase::kRewake:
      c.wrench = probe_;
      break;
    case Phase::kNa:
      c.wrench = probe_;
      c.wrench(0) = std::nan("");  // encodes as INT32_MIN: "not available"
      break;
    case Phase::kRamp:
      c.wrench(0) = std::min(0.9 * lim_f, plan_.ramp_step_N * static_cast<double>(k + 1U));
      break;
    case Phase::kLimRef:
      c.wrench = Vec4(0.9 * lim_f * dir, 0.0, 0.0, 0.9 * lim_m * dir);
      break;
    case Phase::kLimit:
      c.wrench = Vec4(2.0 * lim_f * dir, 0.0, 0.0, 2.0 * lim_m * dir);
      break;
    case Phase::kTorque:
      c.wrench = Vec4(0.0, 0.0, 0.0, 2.0 * lim_m * dir);  // torque alone: the force cannot set Limited
      break;
    case Phase::kTorqueRamp:
      c.wrench(3) = std::min(0.9 * lim_m, plan_.tramp_step_Nm * static_cast<double>(k + 1U));
      break;
    case Phase::kBadArm:
      c.wrench = small_;
      break;
    case Phase::kHello:
    case Phase::kListen:
    case Phase::kAnswer:
    case Phase::kSettle:
    case Phase::kDisable:
    case Phase::kRest:
    case Phase::kArmed:
    case Phase::kSilent:
    case Phase::kRedisable:
    case Phase::kRearm:
    case Phase::kOld:
    case Phase::kBad:
    case Phase::kForged:
    case Phase::kQuiet:
    case Phase::kReplay:
    case Phase::kRekey:
    case Phase::kKsReplay:
    case Phase::kOldKs:
    case Phase::kDone:
      break;  // zero wrench
  }
  send(c, cycle64_, phase, si, false);
  if (phase == Phase::kOld && rec_.sent.size() > 8U) {
    // In turn: the Cycle of the command sent 8 periods ago, the Cycle just
    // sent, and max_counter_step + 1 ahead of it; each with the probe wrench,
    // a fresh alive counter, a good CRC and MAC: the node must neither answer
    // nor apply any of them.
    const std::size_t kind = static_cast<std::size_t>(k % 3U);
    proto::CommandView o = c;
    const Sent& behind = rec_.sent[rec_.sent.size() - 9U];
    const std::uint64_t o64 = kind == 0
                                  ? behind.cycle64
                                  : (kind == 1 ? cycle64_ : cycle64_ + static_cast<std::uint64_t>(plan_.max_step) + 1U);
    o.cycle = static_cast<std::uint32_t>(o64);
    o.wrench = probe_;
    if (kind == 1) {
      rec_.repeat_cycles.push_back(c.cycle);
    }
    ++rec_.old_kinds_sent[kind];
    send(o, o64, phase, si, true);
  }
}

}  // namespace cutbox::conformance
