#include "study/trial_runner.h"

#include <algorithm>
#include <cmath>

#include "cutbox/box.h"
#include "sim/bench.h"

namespace cutbox::study {

const char* outcome_name(Outcome o) noexcept {
  switch (o) {
    case Outcome::kCompleted:
      return "completed";
    case Outcome::kTimeout:
      return "timeout";
    case Outcome::kFault:
      return "fault";
  }
  return "?";
}

namespace {

using plant::Vec2;

Mode box_mode(plant::StudyMode m) {
  switch (m) {
    case plant::StudyMode::kT:
      return Mode::kT;
    case plant::StudyMode::kU:
      return Mode::kU;
    case plant::StudyMode::kC:
      return Mode::kC;
  }
  return Mode::kNone;
}

constexpr int kIdleLeadInCycles = 50;
constexpr int kProfileAtCycle = 10;  // the PROFILE request, well inside the lead-in

/// The box's Session of a trial (CONTROL_SPEC 7: the daemon draws it from the
/// OS random source): fixed by the trial's seed, so a trial's log is the same
/// on every run (splitmix64 of the seed; cutbox-replay reads it back from the
/// log's BOX_STATUS page 1).
std::uint64_t trial_session(std::uint64_t seed) noexcept {
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31U);
}

}  // namespace

TrialResult run_trial(const TrialSpec& spec, const FrameSink& frames, const RowSink& rows) {
  TrialResult r;
  const Params& p = spec.params;
  const ModelConfig& m = spec.models;
  const plant::StudyShape& shape = spec.shape;
  const Vec2 first = shape.point_at(0.0);
  const double yaw0 = shape.heading_at(0.0);
  const Vec4 slave_start(first(0), first(1), spec.slave_height_m, yaw0);
  // The handle sits above the table in the master's own space, pointing the
  // same way as the blade (the subject holds it so before engaging).
  const Vec4 master_start(0.0, 0.0, 0.03, yaw0);

  // The rig (host_tools/sim/bench.h) with the trial's plants, keys and
  // Session; the nodes answer a command in the tick it came in (the trial's
  // log reads: node states, the box's frames, the answers).
  sim::BenchSetup setup;
  setup.params = p;
  setup.box.session = trial_session(spec.phase_seed);
  setup.keys = spec.keys;
  setup.master = m.master;
  setup.slave = m.slave;
  setup.clay = m.clay;
  setup.master_start = master_start;
  setup.slave_start = slave_start;
  setup.answer_now = true;
  setup.record = false;
  sim::Bench bench(setup);
  Box& box = bench.box;
  sim::MasterNode& master = bench.master;
  sim::SlaveNode& slave = bench.slave;
  plant::CLawKnowledge c;
  c.k = p.carlike.curv_k;
  c.n = p.carlike.curv_n;
  c.R_min_m = p.carlike.R_min_m;
  c.K_zm_Nm_per_rad = p.carlike.K_zm;
  plant::StudyOperator op(spec.subject, m.population, spec.mode, c, &shape, m.master.mass, spec.phase_seed);
  master.set_operator(&op);

  const std::uint64_t period = p.loop.period_us;
  const std::uint64_t t_begin = bench.now_us;  // the log starts at 1 s: every stamp is non-zero
  const auto timeout_us = static_cast<std::uint64_t>(std::max(0.0, spec.timeout_s) * 1e6);
  bool engage_sent = false;
  bool started = false;
  double s_true = 0.0;
  std::uint64_t engage_at = 0;
  std::uint64_t cycle = 0;
  Vec4 ps = Vec4::Zero();

  bench.on_bus = [&](const proto::CanFrame& f) {
    ++r.frames;
    if (frames) {
      frames(f);
    }
  };
  // Between the nodes' frames and the box's step: the eye, then the operator's request.
  bench.before_step = [&] {
    ps = slave.robot().pose();
    op.observe(master.time_s(), ps);
    if (spec.profile != 0 && cycle == static_cast<std::uint64_t>(kProfileAtCycle)) {
      proto::OperatorView o = bench.next_request(RequestKind::kProfile);
      o.arg = spec.profile;
      bench.send_request(o, box.console_iface());
    }
    if (!engage_sent && cycle >= static_cast<std::uint64_t>(kIdleLeadInCycles)) {
      r.profile = box.outputs().status.profile;
      bench.send_request(bench.next_request(RequestKind::kEngage, box_mode(spec.mode)), box.console_iface());
      engage_sent = true;
      engage_at = bench.now_us;
    }
  };

  for (;; ++cycle) {
    const std::uint64_t now = bench.now_us;
    bench.tick();  // nodes to t_k, the eye and the request, the box's cycle, the answers
    const Status& st = box.outputs().status;
    if (engage_sent && !started && st.state == State::kActive) {
      const Vec4 pm = master.device().pose();
      op.start(master.time_s(), pm, wrap(ps(3) - pm(3)));
      started = true;
    }
    const bool contact = slave.clay().in_contact(ps);
    const double t_s = static_cast<double>(now) * 1e-6;
    if (contact && !r.contact) {
      r.contact = true;
      r.t_first_contact_s = t_s;
    }
    double dist = 0.0;
    s_true = shape.project_local(Vec2(ps(0), ps(1)), s_true, 0.01, 0.03, &dist);
    const Vec4 fe = slave.environment_wrench();
    const double fe_lat = fe.head<3>().dot(l_dir(ps(3)));
    if (r.contact) {
      r.max_abs_fe_lat_N = std::max(r.max_abs_fe_lat_N, std::abs(fe_lat));
    }
    if (rows) {
      CycleRow row;
      row.t_s = t_s;
      row.ps = ps;
      row.pm = master.device().pose();
      row.fe = fe;
      row.fe_lat = fe_lat;
      row.in_contact = contact;
      row.state = st.state;
      row.mode = st.mode;
      row.op_phase = op.phase();
      row.s_track_m = s_true;
      row.dist_m = dist;
      row.tau_m = box.outputs().master.wrench;
      row.tau_s = box.outputs().slave.wrench;
      rows(row);
    }
    ++r.cycles;
    r.t_end_s = t_s;
    r.sim_time_s = static_cast<double>(now - t_begin) * 1e-6;

    if (st.state == State::kFault) {
      r.outcome = Outcome::kFault;
      r.fault = st.fault;
      r.fault_sub = st.fault_sub;
      r.note = "box fault";
      break;
    }
    if (engage_sent && r.profile != spec.profile) {
      r.outcome = Outcome::kFault;
      r.note = "the box did not select profile " + std::to_string(spec.profile) + " (it reports " +
               std::to_string(r.profile) + ")";
      break;
    }
    if (started && st.state != State::kActive) {
      r.outcome = Outcome::kFault;
      r.note = "the box left ACTIVE without a fault (event " + std::to_string(static_cast<int>(st.event)) + ")";
      break;
    }
    if (engage_sent && !started && st.state == State::kIdle && now > engage_at + 10 * period) {
      r.outcome = Outcome::kFault;
      r.note = "engage refused or timed out (event " + std::to_string(static_cast<int>(st.event)) + ")";
      break;
    }
    if (r.contact && started && s_true >= shape.length_m() - spec.complete_margin_m) {
      r.outcome = Outcome::kCompleted;
      r.completion_time_s = t_s - r.t_first_contact_s;
      break;
    }
    if (now - t_begin >= timeout_us) {
      r.outcome = Outcome::kTimeout;
      r.note = "timeout after " + std::to_string(spec.timeout_s) + " s";
      break;
    }
  }
  return r;
}

}  // namespace cutbox::study
