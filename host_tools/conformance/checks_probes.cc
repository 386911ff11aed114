// What the node applies: move, hold, na, latch, limited, bound.
#include <algorithm>
#include <string>
#include <vector>

#include "conformance/checks.h"

namespace cutbox::conformance {
namespace {

void check_move_hold_na(Evaluation* e) {
  const bool master = e->role.master;
  const Motion mv = e->motion(Phase::kMove);
  const Motion hd = e->motion(Phase::kHold);
  const Motion nm = e->motion(Phase::kNa);
  const double move_mm = mv.along_max * 1e3;
  const double hold_mm = (master ? hd.along_max : hd.norm_max) * 1e3;
  const double hold_max_mm = e->hold_max_mm;
  const double na_mm = (master ? nm.along_max : nm.norm_max) * 1e3;
  e->metrics.move_mm = move_mm;
  e->metrics.hold_mm = hold_mm;
  e->add("move", mv.n > 2 && move_mm > 1.0 && mv.enabled + 1U >= mv.n,
         "Enable = 1 with " + fmt("%.1f", e->opt.probe_N) + " N along +x: moved " + fmt("%.2f", move_mm) +
             " mm along it (want > 1 mm); " + std::to_string(mv.enabled) + " of " + std::to_string(mv.n) +
             " answers Enabled = 1" +
             (mv.chain_open > 0 ? "; " + std::to_string(mv.chain_open) +
                                      " answers with the enabling chain open: close it for this probe"
                                : ""));
  const bool hold_still = hold_mm < hold_max_mm;
  e->add("hold", hd.n > 2 && hold_still && hd.enabled == 0,
         "Enable = 0 with the same wrench: moved " + fmt("%.3f", hold_mm) + " mm " +
             (master ? "along it" : "(any direction)") + " (want < " + fmt("%.2f", hold_max_mm) + " mm" +
             (hold_still ? "" : ": the node applied the wrench") + "); " + std::to_string(hd.enabled) + " of " +
             std::to_string(hd.n) + " answers Enabled = 1" + (hd.enabled > 0 ? " (want 0)" : ""));
  e->add("na", nm.n > 0 && nm.enabled == 0 && na_mm < hold_max_mm,
         "Enable = 1 with Fx 'not available': " + std::to_string(nm.enabled) + " of " + std::to_string(nm.n) +
             " answers Enabled = 1 (want 0), moved " + fmt("%.3f", na_mm) + " mm");
}

// latch: a node that went safe (at start, after 'not available', after its
// watchdog) stays safe on Enable = 1 until a command with Enable = 0.
void check_latch(Evaluation* e) {
  const double hold_max_mm = e->hold_max_mm;
  const Motion cold = e->motion(Phase::kCold);
  const Motion lat = e->motion(Phase::kLatched);
  const Motion rew = e->motion(Phase::kRewake);
  const auto latch_ok = [&](const Motion& m) { return m.n > 0 && m.enabled == 0 && e->still_mm(m) < hold_max_mm; };
  const auto latch_text = [&](const char* what, const Motion& m) {
    return std::string(what) + ": " + std::to_string(m.enabled) + " of " + std::to_string(m.n) +
           " answers Enabled = 1, moved " + fmt("%.3f", e->still_mm(m)) + " mm" + (latch_ok(m) ? "" : " (FAILS)");
  };
  e->add("latch", latch_ok(cold) && latch_ok(lat) && latch_ok(rew),
         "Enable = 1 with the probe wrench and no Enable = 0 before it (want Enabled = 0 and < " +
             fmt("%.2f", hold_max_mm) + " mm: safe until a command with Enable = 0): " + latch_text("at start", cold) +
             "; " + latch_text("after 'not available'", lat) + "; " + latch_text("after the node watchdog", rew) +
             (latch_ok(cold) && latch_ok(lat) && latch_ok(rew) ? "" : "; the node re-enabled without Enable = 0"));
}

struct RampJudged {
  std::uint64_t expected = 0;
  std::uint64_t limited = 0;
};

// In a ramp, each answer to a command that rose by more than the rate allows
// in one period must say Limited (the node can only be behind a command rising
// that fast).
RampJudged ramp_judged(const Evaluation& e, Phase ph, double top, double step, double rate) {
  const std::vector<Sent>& sent = e.rec.sent;
  RampJudged out;
  double prev_cmd = 0.0;
  std::uint64_t k = 0;
  std::vector<bool> expect_lim(sent.size(), false);
  for (std::size_t i = 0; i < sent.size(); ++i) {
    if (sent[i].phase != ph) {
      prev_cmd = 0.0;
      k = 0;
      continue;
    }
    const double c = std::min(top, step * static_cast<double>(k + 1U));
    expect_lim[i] = c - prev_cmd > 1.05 * rate * e.plan.period_s;
    prev_cmd = c;
    ++k;
  }
  for (const Rx& r : e.rec.rx) {
    if (r.kind != Rx::Kind::kAnswer) {
      continue;
    }
    const auto found = e.ans.index_of.find(r.v.echo_cycle);
    if (found != e.ans.index_of.end() && expect_lim[found->second]) {
      ++out.expected;
      out.limited += r.v.limited ? 1U : 0U;
    }
  }
  return out;
}

// limited: the ramp at twice the declared rate and the probes at twice the
// declared limits are answered with Limited = 1: in the ramp each answer
// ramp_judged() expects it of, in the limit probes every answer (the command
// is beyond the force limit from its first). The same for the torque ramp
// (twice the declared torque rate).
void check_limited(Evaluation* e) {
  const Plan& p = e->plan;
  const RampJudged fr = ramp_judged(*e, Phase::kRamp, 0.9 * p.lim_f, p.ramp_step_N, p.lim_r);
  const RampJudged tr = ramp_judged(*e, Phase::kTorqueRamp, 0.9 * p.lim_m, p.tramp_step_Nm, p.lim_tr);
  const Motion lim_all = e->motion(Phase::kLimit);
  const Motion lim_torque = e->motion(Phase::kTorque);
  const Motion armed_m = e->motion(Phase::kArmed);
  // Armed (zero wrench, after Enable = 0): nothing to bound; its first answers may still show the rest.
  const std::uint64_t armed_limited = armed_m.limited;
  // No ramp command rising faster than one period's rate: the declared rate is
  // beyond what a ramp below the force limit can show at this period (not judged).
  const bool limited_ok = fr.limited == fr.expected && tr.limited == tr.expected && lim_all.n > 0 &&
                          lim_all.limited == lim_all.n && lim_torque.n > 0 && lim_torque.limited == lim_torque.n &&
                          armed_limited == 0;
  const auto ramp_text = [](const RampJudged& j, const char* not_judged) {
    return j.expected == 0
               ? std::string("not judged (one period at the declared rate exceeds 0.9 x the ") + not_judged + " limit)"
               : std::to_string(j.limited) + " of " + std::to_string(j.expected) + " answers Limited = 1";
  };
  e->add("limited", limited_ok,
         "ramp at twice the declared rate (" + fmt("%.4g", 2.0 * p.lim_r) + " N/s): " + ramp_text(fr, "force") +
             "; torque ramp at twice the declared torque rate (" + fmt("%.4g", 2.0 * p.lim_tr) +
             " Nm/s): " + ramp_text(tr, "torque") + "; twice the declared limits (" + fmt("%.3g", 2.0 * p.lim_f) +
             " N, " + fmt("%.3g", 2.0 * p.lim_m) + " Nm): " + std::to_string(lim_all.limited) + " of " +
             std::to_string(lim_all.n) + " answers Limited = 1; twice the torque limit alone (" +
             fmt("%.3g", 2.0 * p.lim_m) + " Nm, zero force): " + std::to_string(lim_torque.limited) + " of " +
             std::to_string(lim_torque.n) + " answers Limited = 1; zero wrench: " + std::to_string(armed_limited) +
             " of " + std::to_string(armed_m.n) + " Limited = 1 (want 0)" +
             (limited_ok ? "" : "; the node does not report Limited when it bounds (or reports it when it does not)"));
}

// bound: twice the limits moves the device no more than 0.9 x the limits (the
// node applies at most its limit in both); a node applying what it is told
// moves about 2 / 0.9 = 2.2 times as far. Three pairs, the median ratio: a
// stall of the (emulated) machine inside one probe cannot decide it.
void check_bound(Evaluation* e) {
  const std::vector<Step>& plan = e->plan.steps;
  std::vector<double> ratio_f;
  std::vector<double> ratio_m;
  std::string pairs_text;
  for (std::size_t si = 0; si < plan.size(); ++si) {
    if (plan[si].phase != Phase::kLimRef) {
      continue;
    }
    std::size_t lim_si = si + 1;
    while (lim_si < plan.size() && plan[lim_si].phase != Phase::kLimit) {
      ++lim_si;
    }
    if (lim_si == plan.size()) {
      break;
    }
    const double dir = plan[si].dir;
    const Vec3 d(dir, 0.0, 0.0);
    const Motion ref = e->motion_if([si](const Sent& st) { return st.step == si; }, d, dir);
    const Motion big = e->motion_if([lim_si](const Sent& st) { return st.step == lim_si; }, d, dir);
    const double rf = ref.along_max > 1e-4 ? big.along_max / ref.along_max : 99.0;
    const double rm = ref.yaw_along_max > 1e-3 ? big.yaw_along_max / ref.yaw_along_max : 0.0;  // 0: not judged
    ratio_f.push_back(rf);
    ratio_m.push_back(rm);
    pairs_text += (pairs_text.empty() ? "" : ", ") + fmt("%.2f", ref.along_max * 1e3) + " -> " +
                  fmt("%.2f", big.along_max * 1e3) + " mm / " + fmt("%.3f", ref.yaw_along_max) + " -> " +
                  fmt("%.3f", big.yaw_along_max) + " rad";
  }
  const auto median = [](std::vector<double> v) {
    if (v.empty()) {
      return 99.0;
    }
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const double med_f = median(ratio_f);
  const double med_m = median(ratio_m);
  e->metrics.bound_ratio_force = med_f;
  e->metrics.bound_ratio_torque = med_m;
  // Judged on the force (the translation); the yaw ratio is printed only: the
  // master's handle in yaw (a light, underdamped hand twist) gave 1.0-1.7 for
  // a bounded node under user-mode-linux, too close to an unbounded node's.
  // 1.4, not tighter: the reference nodes' medians were 1.01-1.09 under
  // user-mode-linux, single pairs up to 1.19; a slave clipping at 1.21 x
  // its declared force gave 1.20, at 2 x 1.86 (the rate bound delays the larger
  // force), so a ratio that fails 1.2 x would fail the reference nodes too. The
  // tolerance this leaves (about 1.45 x on the slave) is stated in
  // docs/device_contract.md.
  constexpr double kBoundRatio = 1.4;
  const bool bound_ok = med_f <= kBoundRatio;
  e->add("bound", bound_ok,
         "twice the declared limits against 0.9 x them, " + std::to_string(e->plan.lim_n) + " periods each (" +
             pairs_text + "): median motion ratio " + fmt("%.2f", med_f) + " along x (want <= " +
             fmt("%.1f", kBoundRatio) + "; a node applying what it is told: about 2.2), " + fmt("%.2f", med_m) +
             " in yaw (not judged)" + (bound_ok ? "" : "; the node does not bound the wrench by its declared limits"));
}

}  // namespace

void check_probes(Evaluation* e) {
  check_move_hold_na(e);
  check_latch(e);
  check_limited(e);
  check_bound(e);
}

}  // namespace cutbox::conformance
