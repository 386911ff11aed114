#include "conformance/analysis.h"

#include <algorithm>
#include <cstdio>
#include <utility>

#include "conformance/checks.h"
#include "cutbox/core.h"

namespace cutbox::conformance {

std::string fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

Evaluation::Evaluation(const Options& o, const Role& r, const Plan& p, Record& record, bool cell_image,
                       std::uint8_t box_key_id)
    : opt(o),
      role(r),
      plan(p),
      rec(record),
      cell(cell_image),
      key_id(box_key_id),
      probe(o.probe_N, 0.0, 0.0, 0.0),
      w_dir(probe.head<3>().normalized()),
      nominal(1e6 / static_cast<double>(p.period_us)) {}

Motion Evaluation::motion_if(const std::function<bool(const Sent&)>& pick, const Vec3& dir, double yaw_dir) const {
  Motion m;
  Vec3 p0 = Vec3::Zero();
  double a0 = 0.0;
  for (const Rx& r : rec.rx) {
    if (r.kind != Rx::Kind::kAnswer) {
      continue;
    }
    const auto found = ans.index_of.find(r.v.echo_cycle);
    if (found == ans.index_of.end() || !pick(rec.sent[found->second])) {
      continue;
    }
    const Vec3 p = r.v.state.pose.head<3>();
    if (m.n == 0) {
      p0 = p;
      a0 = r.v.state.pose(3);
    }
    ++m.n;
    m.enabled += r.v.enabled ? 1U : 0U;
    m.limited += r.v.limited ? 1U : 0U;
    m.chain_open += r.v.state.chain_closed ? 0U : 1U;
    m.along_max = std::max(m.along_max, (p - p0).dot(dir));
    m.norm_max = std::max(m.norm_max, (p - p0).norm());
    m.yaw_along_max = std::max(m.yaw_along_max, wrap(r.v.state.pose(3) - a0) * yaw_dir);
  }
  return m;
}

Motion Evaluation::motion(Phase ph) const {
  return motion_if([ph](const Sent& st) { return st.phase == ph; }, w_dir, 1.0);
}

Motion Evaluation::frames_motion(Phase ph) const {
  Motion m;
  Vec3 p0 = Vec3::Zero();
  for (const Rx& r : rec.rx) {
    if (!r.decoded || r.phase != ph) {
      continue;
    }
    const Vec3 p = r.v.state.pose.head<3>();
    p0 = m.n == 0 ? p : p0;
    ++m.n;
    m.enabled += r.v.enabled ? 1U : 0U;
    m.along_max = std::max(m.along_max, (p - p0).dot(w_dir));
    m.norm_max = std::max(m.norm_max, (p - p0).norm());
  }
  return m;
}

double Evaluation::still_mm(const Motion& m) const { return (role.master ? m.along_max : m.norm_max) * 1e3; }

// Under an emulator the whole guest stalls now and then (100-220 ms under
// user-mode-linux, docs/vcan.md): nobody runs, the node sends nothing. This
// tool's own wake-ups show those stalls (a gap of more than 1.5 periods: the
// time beyond one period is stalled).
std::uint64_t Evaluation::stalled_us(std::uint64_t t0, std::uint64_t t1) const {
  const std::vector<std::uint64_t>& wakes = rec.wakes;
  const std::uint64_t period_us = plan.period_us;
  std::uint64_t lost = 0;
  for (std::size_t i = 1; i < wakes.size(); ++i) {
    const std::uint64_t a = std::max(wakes[i - 1], t0);
    const std::uint64_t b = std::min(wakes[i], t1);
    if (b > a && wakes[i] - wakes[i - 1] > period_us * 3U / 2U) {
      lost += (b - a) > period_us ? (b - a) - period_us : 0U;
    }
  }
  return lost;
}

Rate Evaluation::rate_of(Phase ph, std::uint64_t from_us) const {
  Rate out;
  std::uint64_t n = 0;
  std::uint64_t t0 = 0;
  std::uint64_t t1 = 0;
  for (const Rx& r : rec.rx) {
    if (r.phase == ph && r.t_us >= from_us) {
      if (n == 0) {
        t0 = r.t_us;
      }
      t1 = r.t_us;
      ++n;
    }
  }
  if (n > 2) {
    const std::uint64_t lost = std::min(stalled_us(t0, t1), (t1 - t0) / 2U);
    out.raw = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0) * 1e-6);
    out.running = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0 - lost) * 1e-6);
    out.stalled_s = static_cast<double>(lost) * 1e-6;
  }
  return out;
}

Rate Evaluation::hello_rate(Phase ph) const {
  Rate out;
  std::uint64_t n = 0;
  std::uint64_t t0 = 0;
  std::uint64_t t1 = 0;
  for (const HelloRx& h : rec.hellos) {
    if (plan.steps[h.step].phase == ph) {
      t0 = n == 0 ? h.t_us : t0;
      t1 = h.t_us;
      ++n;
    }
  }
  if (n > 2 && t1 > t0) {
    const std::uint64_t lost = std::min(stalled_us(t0, t1), (t1 - t0) / 2U);
    out.raw = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0) * 1e-6);
    out.running = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0 - lost) * 1e-6);
    out.stalled_s = static_cast<double>(lost) * 1e-6;
  }
  return out;
}

std::uint64_t Evaluation::count_rx(const std::function<bool(const Rx&)>& pick) const {
  std::uint64_t n = 0;
  for (const Rx& r : rec.rx) {
    n += (r.decoded && pick(r)) ? 1U : 0U;
  }
  return n;
}

namespace {

// Phase old: a frame echoing a Cycle behind the newest answered one answers a
// repeat of an old Cycle (a conforming node never echoes backwards: it answers
// only advancing Cycles and free-runs with the last one it answered). A frame
// echoing a Cycle ahead of every command sent before it was read answers the
// far-ahead Cycle; a second frame echoing the newest answered Cycle, read
// within half a period of the first while that answer was prompt (the
// criterion of an extra answer, below), answers its repeat.
void classify_old(Evaluation* e) {
  const std::vector<Sent>& sent = e->rec.sent;
  const std::uint64_t period_us = e->plan.period_us;
  std::uint32_t newest_echo = 0;
  bool have_newest = false;
  for (const Sent& st : sent) {
    if (st.phase == Phase::kRearm) {
      newest_echo = st.cycle;  // the last rearm command: answered before phase old
      have_newest = true;
    }
  }
  std::size_t gi = 0;
  std::uint32_t newest_sent = 0;
  std::uint64_t newest_read_us = 0;
  std::uint64_t newest_sent_us = 0;
  for (Rx& r : e->rec.rx) {
    while (gi < sent.size() && sent[gi].t_us <= r.read_us) {
      newest_sent = sent[gi++].cycle;
    }
    // badarm too: the answers to the last commands of old are read there.
    if (!r.decoded || (r.phase != Phase::kOld && r.phase != Phase::kBadArm) || !have_newest) {
      continue;
    }
    const std::uint32_t echo = r.v.echo_cycle;
    const std::vector<std::uint32_t>& rc = e->rec.repeat_cycles;
    const bool repeated = std::find(rc.begin(), rc.end(), echo) != rc.end();
    if (serial_diff(echo, newest_echo) < 0) {
      r.kind = Rx::Kind::kOld;
      ++e->ans.old_answers;
    } else if (serial_diff(echo, newest_sent) > 0) {
      r.kind = Rx::Kind::kOld;
      ++e->ans.ahead_answers;
    } else if (echo == newest_echo && repeated && r.read_us < newest_read_us + period_us / 2U &&
               newest_read_us < newest_sent_us + period_us) {
      r.kind = Rx::Kind::kOld;
      ++e->ans.repeat_answers;
    } else if (echo != newest_echo) {
      newest_echo = echo;
      newest_read_us = r.read_us;
      const auto found = e->ans.index_of.find(echo);
      newest_sent_us = found != e->ans.index_of.end() ? sent[found->second].t_us : 0U;
    }
  }
}

// Phases replay (and rekey, where its last answers are read) and oldks: a
// frame echoing a replayed Cycle answers a replayed command (a conforming
// node free-runs there echoing the last Cycle it answered, never one of A's).
// Phase bad: a frame echoing the Cycle of a bad command answers it.
void classify_replayed_and_bad(Evaluation* e) {
  for (Rx& r : e->rec.rx) {
    const bool in_replay = r.phase == Phase::kReplay || r.phase == Phase::kRekey;
    if (r.decoded && (in_replay || r.phase == Phase::kOldKs) && e->rec.replay_cycles.count(r.v.echo_cycle) > 0) {
      r.kind = Rx::Kind::kReplay;
      ++(in_replay ? e->ans.replay_answers : e->ans.oldks_answers);
    }
  }
  std::unordered_map<std::uint32_t, std::size_t> bad_index;
  for (std::size_t i = 0; i < e->rec.sent_bad.size(); ++i) {
    bad_index[e->rec.sent_bad[i].cycle] = i;
  }
  for (Rx& r : e->rec.rx) {
    if (r.decoded && r.phase == Phase::kBad && bad_index.count(r.v.echo_cycle) > 0) {
      r.kind = Rx::Kind::kBadAnswer;
      ++e->ans.bad_answers;
    }
  }
}

}  // namespace

// The first frame echoing a Cycle sent is its answer. A later frame echoing
// the same Cycle is free-running (legal: the node saw no command for 2 of its
// periods, judged on its own clock from the commands' arrival) when this tool
// read it half a period or more after the answer, or when the answer itself
// was read a period or more after the command was sent (the node was late: by
// its clock the box had been silent when it caught up, and it may free-run
// right after answering), or when the two frames' receive stamps are half a
// period or more apart (this tool, not the node, was late: it read both in one
// burst; seen in a CI rehearsal, 0.3 ms apart by read time). Otherwise it is an
// extra answer: a node answering twice sends both frames together, promptly.
// Read times first: SocketCanPort converts the kernel's CLOCK_REALTIME stamp
// with two clock reads, and a stall of the (emulated) machine between them
// makes a stamp early by up to a period (clamped to the previous drain), on
// both sides of the bus; a double answer passes the stamp rule only if the
// answer's own stamp was made early by such a stall. A frame echoing a Cycle
// never sent is legal only as a free-running frame before the first answer (it
// echoes what the node answered before, 0 after boot).
void classify_answers(Evaluation* e) {
  const std::vector<Sent>& sent = e->rec.sent;
  const std::uint64_t period_us = e->plan.period_us;
  Answers& a = e->ans;
  a.answered.assign(sent.size(), 0);
  a.answer_read_us.assign(sent.size(), 0);
  a.answer_t_us.assign(sent.size(), 0);
  // The Cycles sent (they jump once, at the rewake phase): Cycle -> index into sent.
  for (std::size_t i = 0; i < sent.size(); ++i) {
    a.index_of[sent[i].cycle] = i;
  }
  classify_old(e);
  classify_replayed_and_bad(e);
  bool any_answer = false;
  for (Rx& r : e->rec.rx) {
    if (!r.decoded) {
      r.kind = Rx::Kind::kBad;
      continue;
    }
    if (r.kind == Rx::Kind::kOld || r.kind == Rx::Kind::kBadAnswer || r.kind == Rx::Kind::kReplay) {
      continue;
    }
    const std::uint32_t echo = r.v.echo_cycle;
    const auto found = a.index_of.find(echo);
    // Read before that Cycle was sent: not its answer (e.g. echo 0 of a node
    // that has answered nothing yet, while the Cycle later crosses 0).
    const bool known = found != a.index_of.end() && r.read_us >= sent[found->second].t_us;
    if (!known) {
      r.kind = any_answer ? Rx::Kind::kUnknownEcho : Rx::Kind::kFreeRun;
      a.unknown_echo += any_answer ? 1U : 0U;
      a.free_running += any_answer ? 0U : 1U;
      continue;
    }
    const std::size_t idx = found->second;
    if (a.answered[idx] == 0) {
      r.kind = Rx::Kind::kAnswer;
      a.answer_read_us[idx] = r.read_us;
      a.answer_t_us[idx] = r.t_us;
      any_answer = true;
      ++a.answered[idx];
      ++a.answers;
      if (idx + 1 < sent.size() && r.t_us > sent[idx + 1].t_us) {
        ++a.late;
      }
    } else if (r.read_us >= a.answer_read_us[idx] + period_us / 2U ||
               a.answer_read_us[idx] >= sent[idx].t_us + period_us || r.t_us >= a.answer_t_us[idx] + period_us / 2U) {
      r.kind = Rx::Kind::kFreeRun;
      ++a.free_running;
    } else {
      r.kind = Rx::Kind::kExtra;
      if (a.extra++ == 0) {
        a.first_extra = "; first extra: echo " + std::to_string(echo) + ", read " +
                        fmt("%.1f", static_cast<double>(r.read_us - a.answer_read_us[idx]) * 1e-3) +
                        " ms after its answer";
      }
      ++a.answered[idx];
    }
  }
  // What several checks share.
  for (const Sent& st : sent) {
    if (st.phase == Phase::kArmed) {
      e->silence_from = st.t_us;  // the last command before the box fell silent
    }
  }
  e->frames_allowed = (static_cast<std::uint64_t>(e->plan.wd_ms) * 1000U + period_us - 1U) / period_us + 2U;
  const double move_mm = e->motion(Phase::kMove).along_max * 1e3;
  e->hold_max_mm = std::max(0.2, 0.1 * move_mm);
}

Report evaluate(const Options& opt, const Role& role, const Plan& plan, Record& rec, bool cell, std::uint8_t key_id) {
  Evaluation e(opt, role, plan, rec, cell, key_id);
  classify_answers(&e);
  check_frames(&e);
  check_answers(&e);
  check_probes(&e);
  check_watchdog(&e);
  check_cycle(&e);
  check_bad_frames(&e);
  check_authentication(&e);
  Report r;
  r.role = role.name();
  r.ifname = opt.ifname;
  r.period_us = plan.period_us;
  r.watchdog_ms = plan.wd_ms;
  r.checks = std::move(e.checks);
  r.metrics = e.metrics;
  r.metrics.node_force_limit_N = plan.lim_f;
  r.metrics.node_torque_limit_Nm = plan.lim_m;
  r.metrics.node_rate_limit_Nps = plan.lim_r;
  r.metrics.node_torque_rate_limit_Nmps = plan.lim_tr;
  return r;
}

}  // namespace cutbox::conformance
