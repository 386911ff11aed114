// Each law against hand-derived values (CONTROL_SPEC 3, default gains:
// K = diag(500, 350, 150, 15), D = diag(44, 50, 24, 2), B = diag(4, 4, 4, 0.05),
// K_lm 500, B_lm 16, K_ls 1000, B_ls 63, K_zm 1.2, B_zm 0.12, k = 1/40, n = 2,
// R_min = 0.02). The derivation of every expected number is in the comment
// above it.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "cutbox/law.h"
#include "law_test_util.h"

namespace cutbox {
namespace {

constexpr double kTol = test::kLawTol;
using test::expect_vec;
using test::make_in;

Law engaged(Mode mode, const LawInput& in0) {
  Law law;
  law.reset(mode, in0, registration_offset(in0.p_m, in0.p_s));
  return law;
}

TEST(LawT, RegistrationGivesZeroSlaveWrenchAtEngage) {
  // o = p_s - p_m = (-0.1, -0.2, 0.05, 0.2); p_sd = p_m + o = p_s, so e = 0 and,
  // with both velocities zero, tau_s = 0. tau_m = tau_e - B*0 = tau_e.
  const Vec4 tau_e(1.0, -2.0, 3.0, 0.1);
  const LawInput in = make_in(Vec4(0.1, 0.2, 0.05, 0.3), Vec4::Zero(), Vec4(0.0, 0.0, 0.1, 0.5), Vec4::Zero(), tau_e);
  Law law = engaged(Mode::kT, in);
  const LawOutput out = law.step(in, default_params());
  expect_vec(out.tau_s, Vec4::Zero());
  expect_vec(out.tau_m, tau_e);
  expect_vec(out.p_sd, in.p_s);
  expect_vec(out.tau_c, Vec4::Zero());
}

TEST(LawT, MasterStepForwardPullsSlave) {
  // Engage with both at rest; then the master moves +1 cm in x at 5 cm/s.
  // e = (0.01, 0, 0, 0); tau_s_x = K_x e_x + D_x (0.05 - 0) = 5 + 2.2 = 7.2 N.
  // tau_m = tau_e - B v_m = (1 - 4*0.05, -2, 3, 0.1) = (0.8, -2, 3, 0.1).
  const Vec4 p_m0(0.1, 0.2, 0.05, 0.3);
  const Vec4 p_s0(0.0, 0.0, 0.1, 0.5);
  Law law = engaged(Mode::kT, make_in(p_m0, Vec4::Zero(), p_s0, Vec4::Zero()));
  const Vec4 tau_e(1.0, -2.0, 3.0, 0.1);
  const LawOutput out =
      law.step(make_in(p_m0 + Vec4(0.01, 0, 0, 0), Vec4(0.05, 0, 0, 0), p_s0, Vec4::Zero(), tau_e), default_params());
  expect_vec(out.tau_s, Vec4(7.2, 0, 0, 0));
  expect_vec(out.tau_m, Vec4(0.8, -2.0, 3.0, 0.1));
}

TEST(LawT, YawErrorIsWrappedAcrossPi) {
  // Reset with a_m = 3.1, a_s = -3.1: o_a = wrap(-6.2) = -6.2 + 2 pi.
  // Master to 3.2 (continuous): p_sd_a = 3.2 + o_a = 6.4 - 6.2 + ... ;
  // e_a = wrap(p_sd_a - a_s) = wrap(3.2 - 6.2 + 2 pi + 3.1) = wrap(0.1 + 2 pi) = 0.1.
  // tau_s_a = K_a * 0.1 = 1.5 Nm.
  const Vec4 p_m0(0, 0, 0, 3.1);
  const Vec4 p_s0(0, 0, 0, -3.1);
  Law law = engaged(Mode::kT, make_in(p_m0, Vec4::Zero(), p_s0, Vec4::Zero()));
  const LawOutput out = law.step(make_in(Vec4(0, 0, 0, 3.2), Vec4::Zero(), p_s0, Vec4::Zero()), default_params());
  EXPECT_NEAR(out.tau_s(3), 1.5, 1e-9);
}

TEST(LawU, ForwardTravelMapsToSlaveCuttingDirection) {
  // Master yaw 0 (x_m = x, n_lm = y), slave yaw pi/2 (u_s = y, l(a_s) = -x).
  // p_m0 = (0, 0, 0.05, 0), p_s0 = (0.1, 0, 0, pi/2): o = (0.1, 0, -0.05, pi/2).
  // Cycle 1: master to (0.002, 0.001, 0.05), v_m = (0.05, 0.02, 0, 0); slave still.
  //  t_lm += (Dt_m.x_m) x_m = (0.002, 0, 0.05); d_lm = (t_m - t_lm).n_lm = 0.001
  //  tau_lm = -500*0.001 y - 16*0.02 y = (0, -0.82, 0)                      (5)
  //  d_tot = 0.002 - 0 = 0.002                                              (7)
  //  t_sd = (0.1, 0, 0) + 0.002 u_s + (0, 0, 0.05 - 0.05) = (0.1, 0.002, 0)  (6)
  //  pdot_sd = (v_m.x_m) u_s = (0, 0.05, 0), yaw rate 0
  //  e = (0, 0.002, 0, 0): along u_s, so K' uses K_x: (0, 500*0.002, 0) = (0, 1, 0)
  //  D'(pdot_sd - 0) = (0, 44*0.05, 0) = (0, 2.2, 0); tau_ls = 0 (no slave motion)
  //  tau_s = (0, 3.2, 0, 0)                                                  (8)
  // tau_e = (1, 2, 3, 0.04): f.u_s = 2, f.l(a_s) = -1;
  //  map = 2 x_m + (-1) n_lm + 3 z = (2, -1, 3), m 0.04
  //  map - B v_m = (1.8, -1.08, 3, 0.04); S_x drops n_lm = y: (1.8, 0, 3, 0.04)
  //  tau_m = tau_c + tau_nc = (1.8, -0.82, 3, 0.04)                          (4)
  const double half_pi = kPi / 2.0;
  const Vec4 p_m0(0, 0, 0.05, 0);
  const Vec4 p_s0(0.1, 0, 0, half_pi);
  Law law = engaged(Mode::kU, make_in(p_m0, Vec4::Zero(), p_s0, Vec4::Zero()));
  const LawOutput out = law.step(
      make_in(Vec4(0.002, 0.001, 0.05, 0), Vec4(0.05, 0.02, 0, 0), p_s0, Vec4::Zero(), Vec4(1.0, 2.0, 3.0, 0.04)),
      default_params());
  expect_vec(out.tau_c, Vec4(0, -0.82, 0, 0));
  EXPECT_NEAR(out.d_tot, 0.002, kTol);
  expect_vec(out.p_sd, Vec4(0.1, 0.002, 0, half_pi));
  expect_vec(out.pdot_sd, Vec4(0, 0.05, 0, 0));
  expect_vec(out.tau_s, Vec4(0, 3.2, 0, 0));
  expect_vec(out.tau_m, Vec4(1.8, -0.82, 3.0, 0.04));
}

TEST(LawU, SlaveLateralDriftMeetsPlaneSpring) {
  // Everything at the origin, yaw 0 (u_s = x, n_ls = y); o = 0.
  // Cycle 1: slave drifts to (0.001, 0.002, 0) at v_s = (0, 0.01, 0, 0); master still.
  //  t_ls += (Dt_s.u_s) u_s = (0.001, 0, 0); d_ls = 0.002
  //  tau_ls = -1000*0.002 y - 63*0.01 y = (0, -2.63, 0)                     (9)
  //  d_tot = 0 - 0.001 = -0.001
  //  t_sd = (0.001, 0.002, 0) - 0.001 x + (0, 0, 0) = (0, 0.002, 0): no lateral pull
  //  e = (-0.001, 0, 0): K' e = (-0.5, 0, 0)
  //  D'(0 - v_s) = (0, -50*0.01, 0) = (0, -0.5, 0) (y gain along l(a_s))
  //  tau_s = (-0.5, -0.5 - 2.63, 0, 0) = (-0.5, -3.13, 0, 0)
  Law law = engaged(Mode::kU, make_in(Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()));
  const LawOutput out =
      law.step(make_in(Vec4::Zero(), Vec4::Zero(), Vec4(0.001, 0.002, 0, 0), Vec4(0, 0.01, 0, 0)), default_params());
  EXPECT_NEAR(out.d_tot, -0.001, kTol);
  expect_vec(out.p_sd, Vec4(0, 0.002, 0, 0));
  expect_vec(out.tau_s, Vec4(-0.5, -3.13, 0, 0));
}

TEST(LawC, NoRotationInPlaceThenCurvatureFromTravel) {
  // p_m0 = (0, 0, 0.05, 0), p_s0 = 0: o = (0, 0, -0.05, 0); a_md = 0, a_sd = 0.
  // Cycle 1: the handle turns in place to a_m = 0.2 at 0.5 rad/s.
  //  da = 0.2; kappa = min(0.2^2 / 0.025, 50) = 1.6; v_f = 0, Dt_m = 0 -> Da = 0
  //  a_md = 0, a_sd = 0: the slave is not asked to rotate.
  //  tau_c_a = 1.2 (0 - 0.2) - 0.12*0.5 = -0.30; tau_nc yaw removed.
  // Cycle 2: the master travels 5 mm along x_m = u(0.2) at 5 cm/s, a_m = 0.2.
  //  kappa = 1.6, adot_sd = 0.05*1.6 = 0.08 (11); Da = 0.005*1.6 = 0.008 (12)
  //  a_md = a_sd = 0.008; tau_c_a = 1.2 (0.008 - 0.2) = -0.2304
  //  t_lm follows exactly (pure forward travel): tau_lm = 0
  //  d_tot = 0.005; t_sd = 0.005 x (u_s = x, a_s = 0), z = 0.05 - 0.05 = 0
  //  tau_s_x = 500*0.005 + 44*(0.05 - 0) = 4.7; tau_s_a = 15*0.008 + 2*0.08 = 0.28
  //  tau_nc = S_x(-B v_m) = -0.2 (cos 0.2, sin 0.2, 0) (along x_m, kept), yaw 0
  const Vec4 p_m0(0, 0, 0.05, 0);
  Law law = engaged(Mode::kC, make_in(p_m0, Vec4::Zero(), Vec4::Zero(), Vec4::Zero()));
  const Params p = default_params();
  const LawOutput out1 = law.step(make_in(Vec4(0, 0, 0.05, 0.2), Vec4(0, 0, 0, 0.5), Vec4::Zero(), Vec4::Zero()), p);
  EXPECT_NEAR(out1.pivot, 0.0, kTol);
  EXPECT_NEAR(out1.p_sd(3), 0.0, kTol);
  EXPECT_NEAR(out1.tau_c(3), -0.30, kTol);
  EXPECT_NEAR(out1.tau_m(3), -0.30, kTol);
  EXPECT_NEAR(out1.tau_s(3), 0.0, kTol);

  const double c = std::cos(0.2);
  const double s = std::sin(0.2);
  const LawOutput out2 = law.step(
      make_in(Vec4(0.005 * c, 0.005 * s, 0.05, 0.2), Vec4(0.05 * c, 0.05 * s, 0, 0), Vec4::Zero(), Vec4::Zero()), p);
  EXPECT_NEAR(out2.pivot, 0.008, kTol);
  EXPECT_NEAR(out2.p_sd(3), 0.008, kTol);
  EXPECT_NEAR(out2.pdot_sd(3), 0.08, kTol);
  EXPECT_NEAR(out2.d_tot, 0.005, kTol);
  expect_vec(out2.tau_c, Vec4(0, 0, 0, -0.2304));
  expect_vec(out2.tau_s, Vec4(4.7, 0, 0, 0.28));
  expect_vec(out2.tau_m, Vec4(-0.2 * c, -0.2 * s, 0, -0.2304));
}

TEST(LawC, CurvatureSaturatesAtMinimumRadius) {
  // da = 2 rad: |da|^2 / k = 4 / 0.025 = 160 > 1/R_min = 50, so kappa = 50 and a
  // 1 mm forward step turns the slave by 0.001 * 50 = 0.05 rad.
  // da = 1 rad: kappa = 40 (below the cap): 1 mm gives 0.04 rad.
  const Params p = default_params();
  for (const auto& [da, want] : {std::pair{2.0, 0.05}, std::pair{1.0, 0.04}, std::pair{-1.0, -0.04}}) {
    Law law = engaged(Mode::kC, make_in(Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()));
    (void)law.step(make_in(Vec4(0, 0, 0, da), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), p);
    const Vec3 x_m = u_dir(da);
    const LawOutput out = law.step(make_in(make_vec4(0.001 * x_m, da), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), p);
    EXPECT_NEAR(out.p_sd(3), want, 1e-12) << "da " << da;
  }
}

TEST(LawC, BackwardTravelTurnsTheSameWay) {
  // (11) uses |Dt_m . x_m|: reversing still rotates toward the handle, like a car
  // whose steering is held (the sign comes from da only).
  const Params p = default_params();
  Law law = engaged(Mode::kC, make_in(Vec4::Zero(), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()));
  (void)law.step(make_in(Vec4(0, 0, 0, 0.5), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), p);
  const LawOutput out =
      law.step(make_in(make_vec4(-0.001 * u_dir(0.5), 0.5), Vec4::Zero(), Vec4::Zero(), Vec4::Zero()), p);
  EXPECT_NEAR(out.p_sd(3), 0.001 * 0.25 / 0.025, 1e-12);  // kappa = 0.5^2/0.025 = 10
}

TEST(Law, NoneModeIsInert) {
  Law law;
  const LawOutput out = law.step(make_in(Vec4::Ones(), Vec4::Ones(), Vec4::Zero(), Vec4::Zero()), default_params());
  expect_vec(out.tau_m, Vec4::Zero());
  expect_vec(out.tau_s, Vec4::Zero());
}

TEST(Wrap, MapsToHalfOpenInterval) {
  EXPECT_NEAR(wrap(kPi), kPi, 1e-15);
  EXPECT_NEAR(wrap(-kPi), kPi, 1e-15);
  EXPECT_NEAR(wrap(3.0 * kPi + 0.1), -kPi + 0.1, 1e-12);
  EXPECT_NEAR(wrap(-0.3), -0.3, 1e-15);
  EXPECT_NEAR(wrap(2.0 * kPi), 0.0, 1e-15);
}

TEST(Wrap, AnAngleAlreadyInRangeIsReturnedAsRemainderWouldReturnIt) {
  // wrap() skips remainder() for (-pi, pi]; the results must not change by a bit.
  const auto by_remainder = [](double a) {
    double r = std::remainder(a, 2.0 * kPi);
    if (r <= -kPi) r += 2.0 * kPi;
    return r;
  };
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(-4.0 * kPi, 4.0 * kPi);
  for (int i = 0; i < 100000; ++i) {
    const double a = u(rng);
    ASSERT_EQ(wrap(a), by_remainder(a)) << "a = " << a;
  }
  for (const double a : {kPi, -kPi, std::nextafter(kPi, 0.0), std::nextafter(-kPi, 0.0), std::nextafter(kPi, 4.0),
                         std::nextafter(-kPi, -4.0), 0.0, -0.0, 1e-300, -1e-300}) {
    EXPECT_EQ(wrap(a), by_remainder(a)) << "a = " << a;
    EXPECT_EQ(std::signbit(wrap(a)), std::signbit(by_remainder(a))) << "a = " << a;
  }
}

}  // namespace
}  // namespace cutbox
