// The safety envelope of a cell image: the table and its check (envelope.h,
// docs/envelope.md). Every bound carries its derivation; a reviewer checks the
// arithmetic here against the stated models of envelope.h, not against
// config/params.toml.
#include "cutbox/envelope.h"

#include <cmath>

namespace cutbox {
namespace {

constexpr double kNo = kEnvNone;  // absent bound: -kNo (min) or kNo (max)

}  // namespace

// clang-format off
const EnvelopeRow kEnvelope[] = {
    // ------------------------------------------------------------ loop timing
    {"loop.period_us", -kNo, 2000.0,
     "at most 2 ms (500 Hz): the timeouts' bound (20 ms) must span 10 periods, so a silent node is judged "
     "within 10 % of its allowance; the sampled spring's energy leak K T / 2 grows with T (damping rule)"},
    {"loop.dt_min_factor", 0.25, kNo,
     "at least 0.25: a cycle woken early integrates a dt of at least T/4, so a ramp or rate-limit step per cycle "
     "is never more than 4x off its nominal size in the short direction"},
    {"loop.dt_max_factor", -kNo, 3.0,
     "at most 3: the first cycle after a stall may step each output by 3 x rate x T; at the rate bounds and 2 ms "
     "that is 30 N (slave), the slave's force bound's order, not a free jump to it"},
    {"loop.overrun_max", -kNo, 50.0,
     "at most 50 missed deadlines per window: at the window bound (2000) that is 2.5 %, each miss delaying the "
     "command by up to (dt_max_factor - 1) T; see rule overrun_fraction"},
    {"loop.overrun_window", -kNo, 2000.0,
     "at most 2000 cycles (2 s at 1 kHz): a kernel that degrades is judged within 2 s, before an operator "
     "would notice by feel"},
    // ------------------------------------------------------------ watchdogs
    {"watchdog.master_timeout_ms", -kNo, 20.0,
     "at most 20 ms: while the master is silent the box keeps its last command; the handle (0.35 kg) pushed at the "
     "master force bound (15 N) travels d = F t^2 / (2 m) = 10 mm in 21.6 ms; rounded down"},
    {"watchdog.slave_timeout_ms", -kNo, 20.0,
     "at most 20 ms: while the slave is silent the box keeps its last command; the slave (2 kg) pushed at the slave "
     "force bound (50 N) travels d = F t^2 / (2 m) = 5 mm in t = sqrt(2 m d / F) = 20 ms"},
    // ------------------------------------------------------------ end-to-end protection
    {"e2e.bad_max", -kNo, 20.0,
     "at most 20 bad frames per window: a link failing more often is failing, not suffering isolated bit errors; "
     "each bad frame is one more corrupted frame given to the CRC, whose undetected errors grow with their number; "
     "see rule e2e_bad_fraction"},
    {"e2e.max_counter_step", -kNo, 10.0,
     "at most 10: an accepted counter jump of k hides k - 1 lost frames, k periods without fresh data; "
     "k T <= the timeout bound (20 ms) at the period bound (2 ms)"},
    {"e2e.echo_max_age", -kNo, 5.0,
     "at most 5 cycles: a state used as data is at most 5 T = 10 ms old at the period bound, half the timeout "
     "bound; the delay it adds to the loop stays below the one the stiffness bounds were set for"},
    {"e2e.auth_bad_max", -kNo, static_cast<double>(kEnvAuthBadMax),
     "at most 2 MAC failures per window: a frame whose CRC passed and whose MAC failed is not line noise (a "
     "CRC-passing bit error is a residual-error event, far below one per window); more than a couple is a sender "
     "without the key"},
    {"e2e.keying_ms", -kNo, static_cast<double>(kEnvKeyingMaxMs),
     "at most 500 ms: the time a node needs to adopt a session (a few key-exchange frames at 100 Hz plus a "
     "retry); longer hands an attacker an unjudged window"},
    // ------------------------------------------------------------ bilateral gains (slave 2 kg, 0.02 kg m^2)
    {"gains.K_x", -kNo, 4000.0,
     "at most 4000 N/m: Colgate's K < 2 b / T with the slave's own damping b = 5 Ns/m at 1 kHz is 10000 N/m; "
     "2.5x margin for the robot's own controller and the echo delay; the damping rule judges D_x with it"},
    {"gains.K_y", -kNo, 4000.0, "as gains.K_x"},
    {"gains.K_z", -kNo, 4000.0, "as gains.K_x"},
    {"gains.K_a", -kNo, 40.0,
     "at most 40 Nm/rad: Colgate's K < 2 b / T with the slave's yaw damping 0.05 Nms/rad at 1 kHz is 100 Nm/rad; "
     "2.5x margin as gains.K_x"},
    {"gains.D_a", -kNo, 5.0,
     "at most 5 Nms/rad: a damper on the previous cycle's velocity is stable for D T / I < 2; kept at 0.5 with "
     "I = 0.02 kg m^2 at the period bound: D <= 0.5 x 0.02 / 0.002 = 5"},
    {"gains.B_x", 1.0, 80.0,
     "in [1, 80] Ns/m: at least 1: with the hand off the handle (until the deadman registers) the handle "
     "(0.35 kg, own 0.5 Ns/m) coasts with m / (b + B) <= 0.23 s instead of 0.7 s; at most "
     "0.5 m / T = 0.5 x 0.35 / 0.002 = 87.5 (sampled-damper stability, 4x margin), rounded down"},
    {"gains.B_y", 1.0, 80.0, "as gains.B_x"},
    {"gains.B_z", 1.0, 80.0, "as gains.B_x"},
    {"gains.B_a", 0.01, 0.6,
     "in [0.01, 0.6] Nms/rad: at least 0.01: the handle's yaw (0.0025 kg m^2, own 0.002 Nms/rad) coasts with "
     "I / (b + B) <= 0.21 s; at most 0.5 I / T = 0.5 x 0.0025 / 0.002 = 0.625, rounded down"},
    // ------------------------------------------------------------ unicycle constraint
    {"unicycle.K_lm", -kNo, 1000.0,
     "at most 1000 N/m: Colgate's K < 2 b / T for the master wall with the handle's own damping 0.5 Ns/m at "
     "1 kHz (the stiffest wall the bare handle renders passively); the damping rule judges B_lm with it"},
    {"unicycle.B_lm", -kNo, 80.0, "at most 80 Ns/m: sampled-damper stability on the handle, as gains.B_x"},
    {"unicycle.K_ls", -kNo, 4000.0, "at most 4000 N/m: as gains.K_x (the slave's lateral wall)"},
    {"unicycle.B_ls", -kNo, 500.0,
     "at most 500 Ns/m: sampled-damper stability on the slave: 0.5 m / T = 0.5 x 2 / 0.002 = 500"},
    // ------------------------------------------------------------ car-like constraint
    {"carlike.K_zm", -kNo, 4.0,
     "at most 4 Nm/rad: Colgate's K < 2 b / T with the handle's yaw damping 0.002 Nms/rad at 1 kHz"},
    {"carlike.B_zm", -kNo, 0.6, "at most 0.6 Nms/rad: as gains.B_a"},
    // ------------------------------------------------------------ engage
    {"engage.K_align", -kNo, 4.0, "at most 4 Nm/rad: as carlike.K_zm (a yaw spring on the handle)"},
    {"engage.B_align", -kNo, 0.6, "at most 0.6 Nms/rad: as gains.B_a"},
    {"engage.ramp_ms", 50.0, kNo,
     "at least 50 ms: the ramp turns the registered outputs on; a shorter one is a step of the coupling "
     "force at engage; over 50 ms the slave force bound rises at 1000 N/s at most, inside the rate bound"},
    {"engage.v_engage_mps", -kNo, 0.2,
     "at most 0.2 m/s: engage hands a moving tool to the coupling; at 0.2 m/s the slave travels 4 mm in the "
     "timeout bound (20 ms), inside the 5 mm travel bound"},
    {"engage.w_engage_radps", -kNo, 1.0,
     "at most 1 rad/s: the yaw-rate counterpart of v_engage (20 mrad in 20 ms, below the 50 mrad alignment "
     "tolerance)"},
    {"engage.enable_ack_ms", -kNo, 50.0,
     "at most 50 ms: a node that does not follow an Enable edge is caught within 50 ms; while it is judged the "
     "box commands zero wrench (before the slave's acknowledgement) or Enable = 0, so no force of the box acts; "
     "50 ms covers a drive's brake release"},
    {"engage.block_hold_ms", 100.0, kNo,
     "at least 100 ms: a blocking cause (a foreign sender, a node still enabled) must stay gone longer than a "
     "console's request burst before an engage is accepted again"},
    {"engage.seq_window", -kNo, 64.0,
     "at most 64: a request is taken when its Seq advances by up to this; a larger window lets an older "
     "recorded request pass as fresh"},
    // ------------------------------------------------------------ output limits
    {"limits.F_m_max_N", -kNo, 15.0,
     "at most 15 N: 1.5x the Virtuose 6D's 10 N continuous, half its 31 N peak; the master travel derivation "
     "uses it"},
    {"limits.M_m_max_Nm", -kNo, 1.5, "at most 1.5 Nm: as F_m_max_N for the Virtuose's 1 Nm continuous"},
    {"limits.F_s_max_N", -kNo, 50.0,
     "at most 50 N: below ISO/TS 15066's lowest quasi-static body-region limit (face, 65 N); the slave travel "
     "derivation uses it"},
    {"limits.M_s_max_Nm", -kNo, 5.0,
     "at most 5 Nm: the slave force bound at the 0.1 m lever from the flange to the blade's tip"},
    {"limits.fault_factor", -kNo, 3.0,
     "at most 3: a raw law output beyond 3x its saturation is a fault; a larger factor hides a law that demands "
     "a lunge behind the saturation"},
    {"limits.F_m_rate_max_Nps", -kNo, 2000.0,
     "at most 2000 N/s: the master force bound (15 N) is reached in no less than 7.5 ms, a step the hand feels "
     "as a push, not a blow"},
    {"limits.M_m_rate_max_Nmps", -kNo, 200.0, "at most 200 Nm/s: as F_m_rate (1.5 Nm in 7.5 ms)"},
    {"limits.F_s_rate_max_Nps", -kNo, 5000.0,
     "at most 5000 N/s: the slave force bound (50 N) is reached in no less than 10 ms, half the timeout bound, "
     "so a commanded step cannot reach full force before a silence is judged"},
    {"limits.M_s_rate_max_Nmps", -kNo, 500.0, "at most 500 Nm/s: as F_s_rate (5 Nm in 10 ms)"},
    // ------------------------------------------------------------ fault thresholds
    {"faults.F_ext_fault_N", -kNo, 60.0,
     "at most 60 N: below ISO/TS 15066's 65 N (face, quasi-static), the lowest body-region limit"},
    {"faults.ext_fault_ms", -kNo, 50.0,
     "at most 50 ms: ISO/TS 15066 treats a contact up to 0.5 s as transient (twice the quasi-static force); "
     "50 ms is an order below"},
    {"faults.v_s_max_mps", -kNo, 1.0,
     "at most 1 m/s: at the overspeed bound the slave covers 20 mm in the timeout bound (20 ms), below the "
     "tracking bound (50 mm): a runaway is judged as overspeed before it becomes a lunge"},
    {"faults.w_s_max_radps", -kNo, 5.0,
     "at most 5 rad/s: 2x the Panda's 2.5 rad/s end-effector rotation; 0.1 rad in 20 ms"},
    {"faults.v_m_max_mps", -kNo, 3.0,
     "at most 3 m/s: 2x the fastest deliberate hand motion; above, a thrown handle is not judged"},
    {"faults.w_m_max_radps", -kNo, 20.0, "at most 20 rad/s: 2x the default, as v_m_max"},
    {"faults.step_factor", -kNo, 10.0,
     "at most 10: a pose step beyond 10x the speed bound's step is a jump; larger lets a corrupt pose pass"},
    {"faults.track_max_m", -kNo, 0.05,
     "at most 50 mm: a blocked slave released lunges by up to the tracking error; 50 mm is under a third of the "
     "165 mm between the slab's edge and the default workspace box"},
    {"faults.track_yaw_max_rad", -kNo, 1.0,
     "at most 1 rad: the yaw counterpart of track_max (a blade turned 57 degrees off its command)"},
    // ------------------------------------------------------------ workspace (F_b: the slab's top centre)
    {"workspace.x_min_m", -0.5, kNo,
     "at least -0.5 m: the cell's table is 1 m x 1 m centred on the slab (stated cell geometry)"},
    {"workspace.x_max_m", -kNo, 0.5, "at most 0.5 m: as x_min"},
    {"workspace.y_min_m", -0.5, kNo, "at least -0.5 m: as x_min"},
    {"workspace.y_max_m", -kNo, 0.5, "at most 0.5 m: as x_min"},
    {"workspace.z_min_m", -0.03, kNo,
     "at least -30 mm: the slab is 15 mm thick on the table; the blade may enter the table's cutting mat by at "
     "most 15 mm"},
    {"workspace.z_max_m", -kNo, 0.5, "at most 0.5 m above the slab: the cell's guarded height"},
    // ------------------------------------------------------------ bus health
    {"bus.tx_fail_max_cycles", -kNo, 100.0,
     "at most 100 cycles: the nodes stop by their own watchdog (<= 20 ms) when commands stop; the box must "
     "report its failing bus within 100 ms"},
};
// clang-format on

const std::size_t kEnvelopeCount = sizeof kEnvelope / sizeof kEnvelope[0];

// clang-format off
const EnvelopeRule kEnvelopeRules[] = {
    {"damping_x", EnvelopeRuleKind::kDamping, "gains.K_x", "gains.D_x", "gains.D_x", kEnvSlaveMassKg, 0.0,
     "slave x on 2 kg: (D - K T / 2) / (2 sqrt(K m)) >= 0.3; the zero-order hold of a spring K at period T "
     "acts as a negative damping of about K T / 2 (Colgate and Schenkel, the origin of b > K T / 2); the damping "
     "left after it must give a damping ratio of 0.3 (the paper's pairs: 0.6 - 1.8). Zero damping at any "
     "stiffness fails"},
    {"damping_y", EnvelopeRuleKind::kDamping, "gains.K_y", "gains.D_y", "gains.D_y", kEnvSlaveMassKg, 0.0,
     "as damping_x, slave y on 2 kg"},
    {"damping_z", EnvelopeRuleKind::kDamping, "gains.K_z", "gains.D_z", "gains.D_z", kEnvSlaveMassKg, 0.0,
     "as damping_x, slave z on 2 kg"},
    {"damping_a", EnvelopeRuleKind::kDamping, "gains.K_a", "gains.D_a", "gains.D_a", kEnvSlaveYawInertiaKgm2, 0.0,
     "as damping_x, slave yaw on 0.02 kg m^2"},
    {"damping_ls", EnvelopeRuleKind::kDamping, "unicycle.K_ls", "unicycle.B_ls", "unicycle.B_ls", kEnvSlaveMassKg,
     0.0, "as damping_x, the slave's lateral wall on 2 kg"},
    {"damping_lm", EnvelopeRuleKind::kDamping, "unicycle.K_lm", "unicycle.B_lm", "unicycle.B_lm", kEnvMasterMassKg,
     0.0, "as damping_x, the master's lateral wall on the handle's 0.35 kg (without the hand: the worst case)"},
    {"damping_zm", EnvelopeRuleKind::kDamping, "carlike.K_zm", "carlike.B_zm", "carlike.B_zm",
     kEnvMasterYawInertiaKgm2, 0.0, "as damping_x, the master's pivot spring on the handle's 0.0025 kg m^2"},
    {"damping_align", EnvelopeRuleKind::kDamping, "engage.K_align", "engage.B_align", "engage.B_align",
     kEnvMasterYawInertiaKgm2, 0.0, "as damping_x, the alignment spring on the handle's 0.0025 kg m^2"},
    {"slave_travel", EnvelopeRuleKind::kTravel, "limits.F_s_max_N", "watchdog.slave_timeout_ms",
     "watchdog.slave_timeout_ms", kEnvSlaveMassKg, kEnvSlaveTravelMaxM,
     "F_s_max (t + 2 T)^2 / (2 m) <= 5 mm with m = 2 kg: the slave pushed at this image's own force limit for "
     "the timeout plus the two periods until the box's Enable = 0 reaches the node travels at most 5 mm"},
    {"master_travel", EnvelopeRuleKind::kTravel, "limits.F_m_max_N", "watchdog.master_timeout_ms",
     "watchdog.master_timeout_ms", kEnvMasterMassKg, kEnvMasterTravelMaxM,
     "F_m_max (t + 2 T)^2 / (2 m) <= 10 mm with m = 0.35 kg: as slave_travel for the handle"},
    {"e2e_bad_fraction", EnvelopeRuleKind::kFraction, "e2e.bad_max", "e2e.window", "e2e.bad_max", 0.1, 0.0,
     "bad_max <= 0.1 window: more than one bad frame in ten is a failing link (the default allows one in 20)"},
    {"overrun_fraction", EnvelopeRuleKind::kFraction, "loop.overrun_max", "loop.overrun_window", "loop.overrun_max",
     0.05, 0.0,
     "overrun_max <= 0.05 window: at most one cycle in 20 late, each by up to (dt_max_factor - 1) T: the mean "
     "added delay stays below 0.1 T"},
};
// clang-format on

const std::size_t kEnvelopeRuleCount = sizeof kEnvelopeRules / sizeof kEnvelopeRules[0];

namespace {

EnvelopeViolation violation(std::size_t field, double value, double bound, bool above, const char* rule,
                            const char* derivation) noexcept {
  return EnvelopeViolation{static_cast<std::uint16_t>(field), value, bound, above, rule, derivation};
}

// Judges one rule; true when it holds. *v is set when it does not.
bool rule_holds(const EnvelopeRule& r, const Params& p, EnvelopeViolation* v) noexcept {
  const std::size_t ia = param_index(r.a);
  const std::size_t ib = param_index(r.b);
  const std::size_t ij = param_index(r.judged);
  if (ia >= kParamCount || ib >= kParamCount || ij >= kParamCount) {
    *v = violation(kParamCount, std::nan(""), std::nan(""), true, r.id, r.derivation);
    return false;
  }
  const double a = param_get(p, ia);
  const double b = param_get(p, ib);
  const double period_s = static_cast<double>(p.loop.period_us) * 1e-6;
  switch (r.kind) {
    case EnvelopeRuleKind::kDamping: {
      // Smallest damping: K T / 2 + 2 zeta sqrt(K m). K = 0 needs none.
      const double k = a;
      const double need = k * period_s / 2.0 + 2.0 * kEnvDampingRatioMin * std::sqrt(std::fmax(k, 0.0) * r.c1);
      if (b >= need) {
        return true;
      }
      *v = violation(ib, b, need, false, r.id, r.derivation);
      return false;
    }
    case EnvelopeRuleKind::kTravel: {
      // Longest timeout: sqrt(2 m d / F) - 2 T, in ms.
      const double f = a;
      if (!(f > 0.0)) {  // NaN or no force limit: fail closed, never an infinite bound
        *v = violation(ia, f, 0.0, false, r.id, r.derivation);
        return false;
      }
      const double t_total = std::sqrt(2.0 * r.c1 * r.c2 / f);
      const double bound_ms = (t_total - 2.0 * period_s) * 1000.0;
      if (b <= bound_ms) {
        return true;
      }
      *v = violation(ib, b, bound_ms, true, r.id, r.derivation);
      return false;
    }
    case EnvelopeRuleKind::kFraction: {
      const double bound = r.c1 * b;
      if (a <= bound) {
        return true;
      }
      *v = violation(ia, a, bound, true, r.id, r.derivation);
      return false;
    }
  }
  *v = violation(ij, std::nan(""), std::nan(""), true, r.id, r.derivation);  // not a rule kind
  return false;
}

}  // namespace

std::size_t envelope_violations(const Params& p, EnvelopeViolation* out, std::size_t capacity) noexcept {
  std::size_t count = 0;
  const auto report = [&](const EnvelopeViolation& v) noexcept {
    if (out != nullptr && count < capacity) {
      out[count] = v;
    }
    ++count;
  };
  for (std::size_t i = 0; i < kEnvelopeCount; ++i) {
    const EnvelopeRow& row = kEnvelope[i];
    const std::size_t field = param_index(row.key);
    if (field >= kParamCount) {
      report(violation(kParamCount, std::nan(""), std::nan(""), true, "", row.derivation));
      continue;
    }
    const double value = param_get(p, field);
    if (std::isnan(value) || value > row.max) {
      report(violation(field, value, row.max, true, "", row.derivation));
    } else if (value < row.min) {
      report(violation(field, value, row.min, false, "", row.derivation));
    }
  }
  for (std::size_t i = 0; i < kEnvelopeRuleCount; ++i) {
    EnvelopeViolation v{};
    if (!rule_holds(kEnvelopeRules[i], p, &v)) {
      report(v);
    }
  }
  return count;
}

bool check_envelope(const Params& p, EnvelopeViolation* first) noexcept {
  return envelope_violations(p, first, first != nullptr ? 1U : 0U) == 0;
}

std::uint16_t envelope_subcode(const EnvelopeViolation& v) noexcept {
  return static_cast<std::uint16_t>(kEnvelopeSubcodeBase | (v.field & 0x0FFFu));
}

ScaleViolation check_scales(double sigma, double phi) noexcept {
  if (!(sigma >= kEnvSigmaMin && sigma <= kEnvSigmaMax)) {
    return ScaleViolation::kSigma;
  }
  if (!(phi >= kEnvPhiMin && phi <= kEnvPhiMax)) {
    return ScaleViolation::kPhi;
  }
  if (!(sigma * phi <= kEnvSigmaPhiMax)) {
    return ScaleViolation::kProduct;
  }
  return ScaleViolation::kNone;
}

}  // namespace cutbox
