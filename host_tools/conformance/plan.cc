#include "conformance/plan.h"

#include <algorithm>
#include <cmath>

namespace cutbox::conformance {

Role::Role(bool is_master)
    : master(is_master),
      node_role(is_master ? sim::NodeRole::kMaster : sim::NodeRole::kSlave),
      cmd_msg(is_master ? proto::Msg::kMasterCmd : proto::Msg::kSlaveCmd),
      state_msg(is_master ? proto::Msg::kMasterState : proto::Msg::kSlaveState),
      link(is_master ? auth::Link::kMaster : auth::Link::kSlave),
      hello_msg(proto::key_hello_msg(static_cast<std::uint8_t>(link))),
      state_def(&proto::message(state_msg)) {}

std::uint64_t Plan::periods(double s) const {
  return static_cast<std::uint64_t>(std::ceil(s * 1e6 / static_cast<double>(period_us)));
}

Plan make_plan(const Options& opt, const Role& role, const Params& params, std::uint32_t wd_ms) {
  Plan p;
  p.period_us = params.loop.period_us;
  p.period_s = static_cast<double>(p.period_us) * 1e-6;
  p.wd_ms = wd_ms;
  p.tare_max_N = params.tare.max_N;
  p.tare_max_Nm = params.tare.max_Nm;
  const auto periods = [&p](double s) { return p.periods(s); };
  const double silent_s = std::max(3.0 * wd_ms * 1e-3, 1.0);
  // The node's declared limits (the reference node's by default).
  const sim::NodeLimits ref_lim = sim::default_limits(role.node_role);
  p.lim_f = opt.node_force_N > 0.0 ? opt.node_force_N : ref_lim.force_N;
  p.lim_m = opt.node_torque_Nm > 0.0 ? opt.node_torque_Nm : ref_lim.torque_Nm;
  p.lim_r = opt.node_rate_Nps > 0.0 ? opt.node_rate_Nps : ref_lim.force_rate_N_per_s;
  p.lim_tr = opt.node_torque_rate_Nmps > 0.0 ? opt.node_torque_rate_Nmps : ref_lim.torque_rate_Nm_per_s;
  p.max_step = std::max<std::uint32_t>(1U, params.e2e.max_counter_step);
  // The ramp at twice the rate, up to 0.9 x the force limit: at least 2 periods.
  p.ramp_step_N = 2.0 * p.lim_r * p.period_s;
  const std::uint64_t ramp_n =
      std::max<std::uint64_t>(2U, static_cast<std::uint64_t>(std::ceil(0.9 * p.lim_f / p.ramp_step_N)));
  // The same for the torque: twice the torque rate, up to 0.9 x the torque limit.
  p.tramp_step_Nm = 2.0 * p.lim_tr * p.period_s;
  const std::uint64_t tramp_n =
      std::max<std::uint64_t>(2U, static_cast<std::uint64_t>(std::ceil(0.9 * p.lim_m / p.tramp_step_Nm)));
  // Each limit probe: 50 ms, 6 periods at least: long against the node's slew
  // to its limit (40 N at 2000 N/s: 20 ms), so a node that is not bounded moves
  // about twice as far.
  p.lim_n = std::max<std::uint64_t>(6U, periods(0.05));
  const std::uint64_t lim_n = p.lim_n;
  constexpr int kLimitPairs = 3;
  p.steps = {{Phase::kHello, periods(0.3), 1.0},   {Phase::kListen, periods(1.0), 1.0},
             {Phase::kCold, periods(0.1), 1.0},    {Phase::kAnswer, periods(opt.answer_s), 1.0},
             {Phase::kMove, periods(0.25), 1.0},   {Phase::kSettle, periods(0.5), 1.0},
             {Phase::kHold, periods(0.3), 1.0},    {Phase::kNa, periods(0.1), 1.0},
             {Phase::kLatched, periods(0.2), 1.0}, {Phase::kDisable, periods(0.2), 1.0},
             {Phase::kForged, periods(0.2), 1.0},  {Phase::kRamp, ramp_n, 1.0},
             {Phase::kRest, periods(0.3), 1.0}};
  for (int k = 0; k < kLimitPairs; ++k) {
    const double dir = (k % 2 == 0) ? 1.0 : -1.0;  // back and forth: the device stays where it was
    p.steps.push_back({Phase::kLimRef, lim_n, dir});
    p.steps.push_back({Phase::kRest, periods(0.3), dir});
    p.steps.push_back({Phase::kLimit, lim_n, dir});
    p.steps.push_back({Phase::kRest, periods(0.3), dir});
  }
  // Only bad commands: the node watchdog and 0.3 s more (the frames it may still
  // send enabled, 2 of its periods, and the rate after it went safe).
  const double bad_s = wd_ms * 1e-3 + 0.3;
  const std::vector<Step> tail = {{Phase::kTorque, lim_n, 1.0},        {Phase::kRest, periods(0.3), 1.0},
                                  {Phase::kTorqueRamp, tramp_n, 1.0},  {Phase::kRest, periods(0.3), 1.0},
                                  {Phase::kArmed, periods(0.3), 1.0},  {Phase::kSilent, periods(silent_s), 1.0},
                                  {Phase::kRewake, periods(0.2), 1.0}, {Phase::kRedisable, periods(0.2), 1.0},
                                  {Phase::kRearm, periods(0.3), 1.0},  {Phase::kOld, periods(0.25), 1.0},
                                  {Phase::kBadArm, periods(0.1), 1.0}, {Phase::kBad, periods(bad_s), 1.0}};
  p.steps.insert(p.steps.end(), tail.begin(), tail.end());
  // Authentication, after the node's watchdog expired in bad (it re-keys): the
  // quiet phases end 3 periods after the first KEY_HELLO they read (at most 1.5
  // x the watchdog + 0.5 s: a node that never re-keys). The replayed commands:
  // the first limref probe (Enable = 1, 0.9 x the declared limits) with the 5
  // rest commands (Enable = 0) either side (session A, consecutive: they end
  // safe).
  const std::uint64_t quiet_n = periods(1.5 * wd_ms * 1e-3 + 0.5);
  p.replay_n = 10U + lim_n;
  const std::vector<Step> auth_tail = {{Phase::kQuiet, quiet_n, 1.0},      {Phase::kReplay, p.replay_n + 3U, 1.0},
                                       {Phase::kRekey, periods(0.2), 1.0}, {Phase::kKsReplay, periods(0.25), 1.0},
                                       {Phase::kQuiet, quiet_n, 1.0},      {Phase::kOldKs, p.replay_n + 6U, 1.0}};
  p.steps.insert(p.steps.end(), auth_tail.begin(), auth_tail.end());
  for (const Step& st : p.steps) {
    p.total_periods += st.n;
  }
  // The box's 64-bit cycle: any start, nodes must not assume 0; a high word
  // of 2 (KEY_SESSION's CycleHi gives it to the node: at A's KEY_SESSION the
  // low word is just below the wrap, so CycleHi is 3 and the node must take
  // the cycle nearest 3 << 32), and the wire's 32 bits cross their wrap in
  // the answer phase.
  p.start_cycle64 =
      (std::uint64_t{2} << 32U) | (0U - static_cast<std::uint32_t>(periods(0.1) + periods(opt.answer_s) / 2U));
  return p;
}

bool phase_box_idle(Phase phase) noexcept {
  return phase == Phase::kAnswer || phase == Phase::kSettle || phase == Phase::kDisable || phase == Phase::kRest ||
         phase == Phase::kRedisable || phase == Phase::kForged || phase == Phase::kRekey || phase == Phase::kKsReplay;
}

bool phase_enables(Phase phase) noexcept {
  return phase == Phase::kCold || phase == Phase::kMove || phase == Phase::kNa || phase == Phase::kLatched ||
         phase == Phase::kRamp || phase == Phase::kLimRef || phase == Phase::kLimit || phase == Phase::kArmed ||
         phase == Phase::kRewake || phase == Phase::kRearm || phase == Phase::kOld || phase == Phase::kTorque ||
         phase == Phase::kTorqueRamp || phase == Phase::kBadArm;
}

}  // namespace cutbox::conformance
