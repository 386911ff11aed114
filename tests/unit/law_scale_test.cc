// Motion and force scaling (CONTROL_SPEC 8) against hand-derived values, per
// mode, at sigma 0.5 and 2 and phi 2; the envelope of the scales; the core's
// OUTPUT_LIMIT judged before phi. Default gains as in law_test.cc: K = diag(500,
// 350, 150, 15), D = diag(44, 50, 24, 2), B = diag(4, 4, 4, 0.05), K_lm 500,
// B_lm 16, K_zm 1.2, B_zm 0.12, k = 1/40, n = 2, R_min = 0.02.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core_rig.h"
#include "cutbox/envelope.h"
#include "cutbox/law.h"
#include "law_test_util.h"

namespace cutbox {
namespace {

constexpr double kTol = test::kLawTol;
using test::expect_vec;
using test::make_in;

Law engaged(Mode mode, const LawInput& in0, const Scales& sc) {
  Law law;
  law.reset(mode, in0, registration_offset(in0.p_m, in0.p_s), sc);
  return law;
}

// T. Engage at p_m0 = (0.1, 0.2, 0.05, 0.3), p_s0 = (0, 0, 0.1, 0.5), at rest:
// o = (-0.1, -0.2, 0.05, 0.2), t_m0 = (0.1, 0.2, 0.05). Then the master moves by
// (0.02, 0, -0.01, 0.1) at v_m = (0.04, 0, -0.02, 0.5); slave still; tau_e =
// (1, -2, 3, 0.1).
//   t~_m = t_m + o_t + (sigma - 1)(t_m - t_m0) = (0.02, 0, 0.09) + (sigma - 1)(0.02, 0, -0.01)
//   a~_m = 0.4 + 0.2 = 0.6: yaw 1:1, e_a = 0.1
//   tau_m = phi tau_e - B v_m = phi (1, -2, 3, 0.1) - (0.16, 0, -0.08, 0.025)
const Vec4 kTpm0(0.1, 0.2, 0.05, 0.3);
const Vec4 kTps0(0.0, 0.0, 0.1, 0.5);
const Vec4 kTtauE(1.0, -2.0, 3.0, 0.1);

LawOutput t_step(const Scales& sc) {
  Law law = engaged(Mode::kT, make_in(kTpm0, Vec4::Zero(), kTps0, Vec4::Zero()), sc);
  return law.step(make_in(kTpm0 + Vec4(0.02, 0, -0.01, 0.1), Vec4(0.04, 0, -0.02, 0.5), kTps0, Vec4::Zero(), kTtauE),
                  default_params());
}

TEST(LawScaleT, HalfMotionDoubleForce) {
  // sigma 0.5: t~_m = (0.02, 0, 0.09) - 0.5 (0.02, 0, -0.01) = (0.01, 0, 0.095):
  // e = (0.01, 0, -0.005, 0.1); pdot_sd = (0.02, 0, -0.01, 0.5) (yaw rate 1:1).
  // tau_s = K e + D pdot_sd = (5 + 0.88, 0, -0.75 - 0.24, 1.5 + 1) = (5.88, 0, -0.99, 2.5).
  // phi 2: tau_m = (2 - 0.16, -4, 6 + 0.08, 0.2 - 0.025) = (1.84, -4, 6.08, 0.175);
  // unscaled (phi 1) (0.84, -2, 3.08, 0.075).
  const LawOutput out = t_step(Scales{0.5, 2.0});
  expect_vec(out.p_sd, Vec4(0.01, 0.0, 0.095, 0.6));
  expect_vec(out.pdot_sd, Vec4(0.02, 0.0, -0.01, 0.5));
  expect_vec(out.tau_s, Vec4(5.88, 0.0, -0.99, 2.5));
  expect_vec(out.tau_m, Vec4(1.84, -4.0, 6.08, 0.175));
  expect_vec(out.tau_m_unscaled, Vec4(0.84, -2.0, 3.08, 0.075));
}

TEST(LawScaleT, DoubleMotion) {
  // sigma 2, phi 1: t~_m = (0.02, 0, 0.09) + (0.02, 0, -0.01) = (0.04, 0, 0.08):
  // e = (0.04, 0, -0.02, 0.1); pdot_sd = (0.08, 0, -0.04, 0.5);
  // tau_s = (20 + 3.52, 0, -3 - 0.96, 2.5) = (23.52, 0, -3.96, 2.5);
  // tau_m = tau_e - B v_m = (0.84, -2, 3.08, 0.075) = its unscaled value.
  const LawOutput out = t_step(Scales{2.0, 1.0});
  expect_vec(out.p_sd, Vec4(0.04, 0.0, 0.08, 0.6));
  expect_vec(out.pdot_sd, Vec4(0.08, 0.0, -0.04, 0.5));
  expect_vec(out.tau_s, Vec4(23.52, 0.0, -3.96, 2.5));
  expect_vec(out.tau_m, Vec4(0.84, -2.0, 3.08, 0.075));
  expect_vec(out.tau_m_unscaled, out.tau_m, 0.0);
}

// U. Master yaw 0 (x_m = x, n_lm = y), slave yaw pi/2 (u_s = y, l(a_s) = -x).
// p_m0 = (0, 0, 0.05, 0), p_s0 = (0.1, 0, 0, pi/2): o = (0.1, 0, -0.05, pi/2).
// Cycle 1: master to (0.002, 0.001, 0.054, 0), v_m = (0.05, 0.02, 0.02, 0); slave
// still; tau_e = (1, 2, 3, 0.04).
//   master plane, unscaled: t_lm = (0.002, 0, 0.05), d_lm = 0.001,
//   tau_lm = -500 x 0.001 - 16 x 0.02 = -0.82 along y, whatever sigma    (5)
//   d_tot = sigma x 0.002                                                 (7)
//   t~_mz = 0.054 - 0.05 + (sigma - 1) x 0.004
//   pdot_sd = sigma (0.05 u_s + 0.02 z) = sigma (0, 0.05, 0.02, 0)
//   map(tau_e) = (f.u_s) x_m + (f.l(a_s)) n_lm + f_z z = (2, -1, 3), m 0.04
const Vec4 kUpm0(0, 0, 0.05, 0);
const Vec4 kUps0(0.1, 0, 0, kPi / 2.0);

LawOutput u_step(const Scales& sc) {
  Law law = engaged(Mode::kU, make_in(kUpm0, Vec4::Zero(), kUps0, Vec4::Zero()), sc);
  return law.step(
      make_in(Vec4(0.002, 0.001, 0.054, 0), Vec4(0.05, 0.02, 0.02, 0), kUps0, Vec4::Zero(), Vec4(1.0, 2.0, 3.0, 0.04)),
      default_params());
}

TEST(LawScaleU, HalfMotionDoubleForce) {
  // sigma 0.5: d_tot = 0.001; t_sd = (0.1, 0.001, 0.004 - 0.002 = 0.002);
  // pdot_sd = (0, 0.025, 0.01, 0). e = (0, 0.001, 0.002, 0): along u_s K_x, z K_z:
  // K' e = (0, 0.5, 0.3); D' pdot_sd = (0, 44 x 0.025, 24 x 0.01) = (0, 1.1, 0.24);
  // tau_s = (0, 1.6, 0.54, 0).
  // phi 2: 2 map - B v_m = (4 - 0.2, -2 - 0.08, 6 - 0.08, 0.08) = (3.8, -2.08, 5.92, 0.08);
  // S_x drops y: (3.8, 0, 5.92, 0.08); tau_m = + tau_c = (3.8, -0.82, 5.92, 0.08).
  // Unscaled: (1.8, 0, 2.92, 0.04) + tau_c = (1.8, -0.82, 2.92, 0.04).
  const LawOutput out = u_step(Scales{0.5, 2.0});
  expect_vec(out.tau_c, Vec4(0, -0.82, 0, 0));
  EXPECT_NEAR(out.d_tot, 0.001, kTol);
  expect_vec(out.p_sd, Vec4(0.1, 0.001, 0.002, kPi / 2.0));
  expect_vec(out.pdot_sd, Vec4(0, 0.025, 0.01, 0));
  expect_vec(out.tau_s, Vec4(0, 1.6, 0.54, 0));
  expect_vec(out.tau_m, Vec4(3.8, -0.82, 5.92, 0.08));
  expect_vec(out.tau_m_unscaled, Vec4(1.8, -0.82, 2.92, 0.04));
}

TEST(LawScaleU, DoubleMotion) {
  // sigma 2: d_tot = 0.004; t_sd = (0.1, 0.004, 0.004 + 0.004 = 0.008);
  // pdot_sd = (0, 0.1, 0.04, 0); K' e = (0, 2, 1.2); D' pdot_sd = (0, 4.4, 0.96);
  // tau_s = (0, 6.4, 2.16, 0). The master plane is the master's own: tau_c as at 1.
  const LawOutput out = u_step(Scales{2.0, 1.0});
  expect_vec(out.tau_c, Vec4(0, -0.82, 0, 0));
  EXPECT_NEAR(out.d_tot, 0.004, kTol);
  expect_vec(out.p_sd, Vec4(0.1, 0.004, 0.008, kPi / 2.0));
  expect_vec(out.pdot_sd, Vec4(0, 0.1, 0.04, 0));
  expect_vec(out.tau_s, Vec4(0, 6.4, 2.16, 0));
  expect_vec(out.tau_m, Vec4(1.8, -0.82, 2.92, 0.04));
}

// C. Engage with everything at the origin, yaw 0 (pivot a_md = 0, a_sd = 0).
// Cycle 1: the master turns its handle to a_m = 0.1 without travel: da = 0.1 but
// no rotation (no travel). Cycle 2: it travels Dt_m = (0.002, 0, 0) at v_m =
// (0.05, 0, 0, 0), still at a_m = 0.1: x_m = (cos 0.1, sin 0.1, 0),
//   Dt_m . x_m = 0.002 cos 0.1, v_m . x_m = 0.05 cos 0.1,
//   kappa = min(0.1^2 / (1/40), 1 / 0.02) = 0.4
//   Da = sigma x 0.002 cos 0.1 x 0.4 = sigma x 0.0008 cos 0.1 (a_md and a_sd alike)
//   adot_sd = sigma x 0.05 cos 0.1 x 0.4 = sigma x 0.02 cos 0.1
//   d_tot = sigma x 0.002 cos 0.1
//   tau_c yaw = K_zm (a_md - a_m) = 1.2 (Da - 0.1)
void c_check(double sigma) {
  Law law = engaged(Mode::kC, make_in(Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), Scales{sigma, 1.0});
  const Params& p = default_params();
  const LawOutput turned = law.step(make_in(Vec4(0, 0, 0, 0.1), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), p);
  EXPECT_EQ(turned.p_sd(3), 0.0) << "no travel, no rotation, whatever sigma";
  const LawOutput out = law.step(make_in(Vec4(0.002, 0, 0, 0.1), Vec4(0.05, 0, 0, 0), Vec4::Zero(), Vec4::Zero()), p);
  const double c = std::cos(0.1);
  const double da = sigma * 0.0008 * c;
  EXPECT_NEAR(out.pivot, da, kTol);
  EXPECT_NEAR(out.p_sd(3), da, kTol);
  EXPECT_NEAR(out.pdot_sd(3), sigma * 0.02 * c, kTol);
  EXPECT_NEAR(out.d_tot, sigma * 0.002 * c, kTol);
  EXPECT_NEAR(out.tau_c(3), 1.2 * (da - 0.1), kTol);
}

TEST(LawScaleC, HalfMotion) { c_check(0.5); }
TEST(LawScaleC, DoubleMotion) { c_check(2.0); }

TEST(LawScaleC, ForceScaleLeavesTheYawTorqueOut) {
  // phi 2 in C: tau_nc = S_x(2 map(tau_e) - B v_m) with the yaw torque removed.
  // All at yaw 0, at rest: map(tau_e) = tau_e = (1, 2, 3, 0.5); S_x drops y and
  // yaw: tau_nc = (2, 0, 6, 0); unscaled (1, 0, 3, 0).
  Law law = engaged(Mode::kC, make_in(Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), Scales{1.0, 2.0});
  const LawOutput out =
      law.step(make_in(Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4(1, 2, 3, 0.5)), default_params());
  expect_vec(out.tau_nc, Vec4(2, 0, 6, 0));
  expect_vec(out.tau_m_unscaled, Vec4(1, 0, 3, 0));
}

TEST(LawScale, DefaultScalesAreTheOneToOneLawBitForBit) {
  // Scales{} against a law reset without scales, over a sequence that exercises
  // every term, in every mode: the same doubles, not merely close ones.
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    const LawInput in0 = make_in(Vec4(0.01, -0.02, 0.05, 0.3), Vec4::Zero(), Vec4(0.02, 0.01, 0.04, 0.1), Vec4::Zero());
    Law a;
    a.reset(mode, in0, registration_offset(in0.p_m, in0.p_s));
    Law b = engaged(mode, in0, Scales{1.0, 1.0});
    for (int i = 1; i < 200; ++i) {
      const double t = 0.001 * i;
      const LawInput in =
          make_in(Vec4(0.01 + 0.05 * t, -0.02 + 0.01 * std::sin(7 * t), 0.05 - 0.01 * t, 0.3 + t),
                  Vec4(0.05, 0.07 * std::cos(7 * t), -0.01, 1.0), Vec4(0.02 + 0.04 * t, 0.01, 0.04, 0.1 + 0.5 * t),
                  Vec4(0.04, 0, 0, 0.5), Vec4(1.5 * std::sin(3 * t), -2.0, 0.5, 0.05));
      const LawOutput oa = a.step(in, default_params());
      const LawOutput ob = b.step(in, default_params());
      ASSERT_EQ(oa.tau_m, ob.tau_m) << "mode " << static_cast<int>(mode) << " cycle " << i;
      ASSERT_EQ(oa.tau_s, ob.tau_s);
      ASSERT_EQ(oa.p_sd, ob.p_sd);
      ASSERT_EQ(oa.tau_m_unscaled, oa.tau_m);
    }
  }
}

TEST(ScaleEnvelope, NamesTheBoundBroken) {
  EXPECT_EQ(check_scales(1.0, 1.0), ScaleViolation::kNone);
  EXPECT_EQ(check_scales(kEnvSigmaMin, kEnvPhiMin), ScaleViolation::kNone);
  EXPECT_EQ(check_scales(0.4, kEnvPhiMax), ScaleViolation::kNone);  // 2.0: the corner itself
  EXPECT_EQ(check_scales(0.09, 1.0), ScaleViolation::kSigma);
  EXPECT_EQ(check_scales(2.01, 0.5), ScaleViolation::kSigma);
  EXPECT_EQ(check_scales(1.0, 5.5), ScaleViolation::kPhi);
  EXPECT_EQ(check_scales(1.0, 0.05), ScaleViolation::kPhi);
  EXPECT_EQ(check_scales(2.0, 1.5), ScaleViolation::kProduct);  // 3 > sigma phi max 2
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(check_scales(nan, 1.0), ScaleViolation::kSigma);
  EXPECT_EQ(check_scales(1.0, nan), ScaleViolation::kPhi);
}

TEST(CoreScales, SetOnlyInIdleAndInsideTheEnvelope) {
  test::Rig rig;
  rig.step();  // BOOT -> IDLE
  EXPECT_FALSE(rig.set_scales(Scales{2.0, 2.0})) << "sigma phi 4 is outside the envelope";
  EXPECT_EQ(rig.core().scales().sigma, 1.0);
  EXPECT_TRUE(rig.set_scales(Scales{0.5, 2.0}));
  ASSERT_TRUE(rig.go_active(Mode::kT));
  EXPECT_FALSE(rig.set_scales(Scales{1.0, 1.0})) << "scales change only in IDLE";
  EXPECT_EQ(rig.core().scales().sigma, 0.5);
  EXPECT_EQ(rig.core().scales().phi, 2.0);
}

TEST(CoreScales, OutputLimitIsJudgedBeforePhi) {
  // F_m_max 10 N, fault_factor 2: OUTPUT_LIMIT above 20 N raw. A steady 15 N
  // contact at phi 2 is 30 N at the master once scaled: saturated to 10 N, never
  // a fault (the raw 15 N is inside); at phi 1 the same contact is no fault either,
  // and 25 N raw is one, whatever phi.
  for (const double phi : {1.0, 2.0}) {
    test::Rig rig;
    rig.step();
    ASSERT_TRUE(rig.set_scales(Scales{1.0, phi}));
    ASSERT_TRUE(rig.go_active(Mode::kT));
    rig.slave.wrench = Vec4(15.0, 0, 0, 0);
    for (int i = 0; i < 500; ++i) {
      rig.step();
    }
    EXPECT_EQ(rig.core().state(), State::kActive) << "phi " << phi;
    EXPECT_NEAR(rig.last.master.wrench.head<3>().norm(), 10.0, 1e-9)
        << "15 N (phi 1) or 30 N (phi 2) saturated to F_m_max, phi " << phi;
    rig.slave.wrench = Vec4(25.0, 0, 0, 0);
    rig.step();
    EXPECT_EQ(rig.core().state(), State::kFault) << "25 N raw is above twice F_m_max, phi " << phi;
  }
}

}  // namespace
}  // namespace cutbox
