// The law's side of the clutch (CONTROL_SPEC 8, "Clutch"): held master,
// desired translation set to the slave's own at the press, re-registration at
// the release. The supervisor's side (the button, CLUTCH_WAIT, the master's
// output during the clutch and its ramp after it) is not here.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "cutbox/law.h"
#include "law_test_util.h"

namespace cutbox {
namespace {

using test::make_in;

/// A kinematic slave that reaches the law's desired pose one cycle late, and a
/// master whose handle the test moves: enough to see every jump the law makes.
struct Loop {
  Law law;
  Vec4 p_m = Vec4(0.02, -0.01, 0.08, 0.3);
  Vec4 p_s = Vec4(-0.05, 0.02, 0.01, 0.2);
  Vec4 v_m = Vec4::Zero();
  Vec4 v_s = Vec4::Zero();
  LawOutput last;
  double dt = 0.001;

  Loop(Mode mode, const Scales& sc) {
    const LawInput in = make_in(p_m, v_m, p_s, v_s);
    law.reset(mode, in, registration_offset(p_m, p_s), sc);
    last = law.step(in, default_params());
  }
  LawInput input() const { return make_in(p_m, v_m, p_s, v_s); }
  /// The master moves by dp this cycle; the slave goes where the law wanted it.
  const LawOutput& cycle(const Vec4& dp) {
    v_s = (last.p_sd - p_s) / dt;
    p_s = last.p_sd;
    v_m = dp / dt;
    p_m += dp;
    last = law.step(input(), default_params());
    return last;
  }
};

double step_of(const Vec4& a, const Vec4& b) { return (a.head<3>() - b.head<3>()).norm(); }

class LawClutch : public ::testing::TestWithParam<std::tuple<Mode, double>> {};

TEST_P(LawClutch, DesiredPoseIsContinuousWhileTheMasterMovesTenCentimetresInBetween) {
  const Mode mode = std::get<0>(GetParam());
  const double sigma = std::get<1>(GetParam());
  Loop lp(mode, Scales{sigma, 1.0});
  const Vec4 fwd = 0.05 * 0.001 * make_vec4(u_dir(0.3), 0.0);  // 5 cm/s along the handle's axis
  const Vec4 turn(0, 0, 0, 0.2 * 0.001);                       // and 0.2 rad/s of yaw (C steers)
  double max_step = 0.0;  // the largest per-cycle change of p_sd outside the clutch
  double max_yaw = 0.0;
  for (int k = 0; k < 300; ++k) {
    const Vec4 before = lp.last.p_sd;
    lp.cycle(fwd + (k < 100 ? turn : Vec4::Zero()));
    max_step = std::max(max_step, step_of(lp.last.p_sd, before));
    max_yaw = std::max(max_yaw, std::abs(lp.last.p_sd(3) - before(3)));
  }
  ASSERT_GT(max_step, 0.0) << "the slave is meant to be moving before the press";
  const double pivot_before = lp.last.pivot;
  const double da_before = lp.p_m(3) - lp.law.pivot();

  // Press, then the hand travels 10 cm back (and twists 0.3 rad) in 1 s.
  const Vec4 at_press = lp.last.p_sd;
  const Vec4 slave_at_press = lp.p_s;
  lp.law.clutch_press(lp.input());
  EXPECT_TRUE(lp.law.clutched());
  double drift = 0.0;
  for (int k = 0; k < 1000; ++k) {
    const LawOutput& o = lp.cycle(Vec4(-0.0001, 0.0, 0.0, 0.0003));
    drift = std::max(drift, step_of(o.p_sd, slave_at_press));
    EXPECT_EQ(o.pdot_sd.head<3>(), Vec3::Zero()) << "no desired motion while clutched, cycle " << k;
    EXPECT_EQ(o.pdot_sd(3), 0.0);
  }
  EXPECT_LT(drift, 1e-9) << "the desired translation is the slave's own at the press, and stays there";
  EXPECT_LT(step_of(lp.p_s, slave_at_press), 1e-9) << "so the slave has not moved";
  EXPECT_LT(std::abs(lp.last.p_sd(3) - at_press(3)), 1e-12) << "and keeps its yaw";
  if (mode == Mode::kC) {
    EXPECT_EQ(lp.law.pivot(), pivot_before) << "no travel, no rotation: the pivot waits";
  }

  // Release with the hand 10 cm away and twisted: the desired pose continues
  // from the held one, and the next cycles move it as before the clutch.
  const Vec4 held = lp.last.p_sd;
  lp.law.clutch_release(lp.input());
  EXPECT_FALSE(lp.law.clutched());
  if (mode == Mode::kC) {
    EXPECT_NEAR(lp.p_m(3) - lp.law.pivot(), da_before, 1e-12) << "C: da continues across the clutch";
  }
  double max_after = 0.0;
  Vec4 prev = held;
  for (int k = 0; k < 300; ++k) {
    lp.cycle(fwd);
    max_after = std::max(max_after, step_of(lp.last.p_sd, prev));
    if (k == 0) {
      EXPECT_LE(step_of(lp.last.p_sd, held), 1.01 * sigma * fwd.head<3>().norm() + 1e-12)
          << "the first cycle after the release moves p_sd by sigma x the hand's step, no more";
      EXPECT_LE(std::abs(lp.last.p_sd(3) - held(3)), max_yaw + 1e-12) << "no yaw jump at the release";
    }
    prev = lp.last.p_sd;
  }
  EXPECT_LE(max_after, 1.01 * std::max(max_step, sigma * fwd.head<3>().norm()) + 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Modes, LawClutch,
                         ::testing::Combine(::testing::Values(Mode::kT, Mode::kU, Mode::kC),
                                            ::testing::Values(1.0, 0.5)),
                         [](const ::testing::TestParamInfo<std::tuple<Mode, double>>& p) {
                           const Mode m = std::get<0>(p.param);
                           return std::string(m == Mode::kT   ? "T"
                                              : m == Mode::kU ? "U"
                                                              : "C") +
                                  (std::get<1>(p.param) == 1.0 ? "_sigma1" : "_sigma0_5");
                         });

TEST(LawClutchU, TheMasterPlaneRestartsUnderTheHand) {
  // U: the hand moved 2 cm sideways during the clutch. At the release the
  // master plane point is the hand's: no lateral wall force from the clutch's
  // travel (tau_c = 0 with the hand still), while before the clutch the same
  // sideways offset would have met the wall.
  Loop lp(Mode::kU, Scales{});
  lp.cycle(Vec4::Zero());
  lp.law.clutch_press(lp.input());
  for (int k = 0; k < 100; ++k) {
    lp.cycle(Vec4(0.0, 0.0002, 0.0, 0.0));  // 2 cm along the handle's side
  }
  lp.law.clutch_release(lp.input());
  lp.v_m = Vec4::Zero();
  const LawOutput o = lp.law.step(lp.input(), default_params());
  EXPECT_LT(o.tau_c.head<3>().norm(), 1e-9);
  EXPECT_LT(std::abs(o.d_tot), 1e-12) << "and no travel debt from it";
}

TEST(LawClutchT, YawOffsetAfterReleaseIsTheHeldTildeMinusTheHand) {
  // o_a after the release is a~_m(held) - a_m: the hand's twist during the
  // clutch is absorbed, so the slave's yaw target does not jump.
  Loop lp(Mode::kT, Scales{});
  const double o_a0 = lp.law.yaw_offset();
  EXPECT_NEAR(o_a0, wrap(lp.p_s(3) - lp.p_m(3)), 1e-15);
  lp.law.clutch_press(lp.input());
  const double held_tilde = lp.p_m(3) + o_a0;
  lp.p_m(3) += 0.25;
  lp.law.clutch_release(lp.input());
  EXPECT_NEAR(lp.law.yaw_offset(), held_tilde - lp.p_m(3), 1e-15);
  EXPECT_NEAR(lp.law.yaw_offset() - o_a0, -0.25, 1e-12) << "the supervisor's CLUTCH_WAIT judges this against o_a0";
}

TEST(LawClutch, PressAndReleaseAreIdempotentAndResetClearsTheClutch) {
  Loop lp(Mode::kC, Scales{});
  lp.cycle(Vec4(0.0001, 0, 0, 0.001));
  lp.law.clutch_release(lp.input());  // not clutched: nothing
  EXPECT_FALSE(lp.law.clutched());
  lp.law.clutch_press(lp.input());
  const Vec4 held = lp.law.held_master_pose();
  lp.p_m += Vec4(0.01, 0, 0, 0.1);
  lp.law.clutch_press(lp.input());  // a second press: the first one's hold stays
  EXPECT_EQ(lp.law.held_master_pose(), held);
  lp.law.reset(Mode::kC, lp.input(), registration_offset(lp.p_m, lp.p_s));
  EXPECT_FALSE(lp.law.clutched());
  Law none;
  none.clutch_press(lp.input());
  EXPECT_FALSE(none.clutched()) << "no mode, no clutch";
}

}  // namespace
}  // namespace cutbox
