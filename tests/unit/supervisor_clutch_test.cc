// The supervisor's side of the clutch (CONTROL_SPEC 8, "Clutch"): the debounced
// button, Phase CLUTCH / CLUTCH_WAIT in ACTIVE, the master's wrench while
// clutched, the release judged against the engage-time yaw offset, the
// feedback's return over clutch.ramp_ms, and engage refused with the clutch held.
// The law's side (held master, continuity of the desired pose) is
// law_clutch_test; the plant's (slave travel in free air and in the clay) is
// tests/sim/closed_loop_test.
#include <gtest/gtest.h>

#include <cmath>

#include "core_rig.h"
#include "cutbox/core.h"

namespace cutbox {
namespace {

using test::Rig;

int debounce_cycles(const Params& p = default_params()) {
  return static_cast<int>(p.clutch.debounce_ms * 1000U / p.loop.period_us);
}

/// Holds the clutch bit until the core reports Phase `ph` (true) or max cycles.
bool run_until_phase(Rig& r, EngagePhase ph, int max = 2000) {
  for (int i = 0; i < max; ++i) {
    if (r.step().status.phase == ph) {
      return true;
    }
  }
  return false;
}

/// Moves the master's pose linearly to `to` over `cycles` cycles (a step in one
/// cycle would be a pose jump: OVERSPEED). The reported velocity is left alone.
void glide(Rig& r, const Vec4& to, int cycles) {
  const Vec4 from = r.master.pose;
  for (int i = 1; i <= cycles; ++i) {
    r.master.pose = from + (to - from) * (static_cast<double>(i) / cycles);
    r.step();
  }
}

void press(Rig& r) {
  r.master.buttons = kButtonClutch;
  ASSERT_TRUE(run_until_phase(r, EngagePhase::kClutch, debounce_cycles() + 2));
}

TEST(SupervisorClutch, EngageIsRefusedWithTheClutchHeld) {
  Rig r;
  r.step();
  r.master.buttons = kButtonClutch;
  r.step();  // not yet debounced: the raw bit already blocks
  EXPECT_EQ(r.last.status.blocked_by, Event::kRefusedClutchHeld);
  r.request(RequestKind::kEngage, Mode::kU);
  r.step();
  EXPECT_EQ(r.last.status.state, State::kIdle);
  EXPECT_EQ(r.last.status.event, Event::kRefusedClutchHeld);
  // Other buttons do not block.
  r.master.buttons = static_cast<std::uint8_t>(~kButtonClutch);
  r.run(debounce_cycles() + 1);
  EXPECT_EQ(r.last.status.blocked_by, Event::kNone);
  r.request(RequestKind::kEngage, Mode::kU);
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kEngageAccepted);
}

TEST(SupervisorClutch, ThePressIsDebounced) {
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  const int n = debounce_cycles();
  ASSERT_GE(n, 2);
  // A bounce shorter than the debounce time is ignored.
  r.master.buttons = kButtonClutch;
  r.run(n - 1);
  r.master.buttons = 0;
  r.run(2 * n);
  EXPECT_EQ(r.last.status.phase, EngagePhase::kNone);
  EXPECT_FALSE(r.core().clutch_pressed());
  // Held for clutch.debounce_ms: CLUTCH, in the cycle that completes it.
  r.master.buttons = kButtonClutch;
  int cycles = 0;
  while (r.step().status.phase != EngagePhase::kClutch && cycles < 10 * n) {
    ++cycles;
  }
  EXPECT_EQ(cycles, n) << "the press is taken once the bit held for debounce_ms";
  EXPECT_EQ(r.last.status.state, State::kActive);
}

TEST(SupervisorClutch, WhileClutchedTheMasterGetsOnlyItsDampingAndTheAlignmentSpring) {
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE(static_cast<int>(mode));
    const Params p = default_params();
    Rig r;
    // A contact force and, once engaged, a lateral offset of the handle (U's
    // wall) and a steering angle (C's pivot), so that the law's tau_c and
    // tau_nc are not zero.
    r.slave.wrench = Vec4(1.5, -1.0, 0.5, 0.02);
    ASSERT_TRUE(r.go_active(mode));
    glide(r, Vec4(0.0, 0.004, 0.05, 0.03), 40);
    r.run(50);
    const Vec4 law_wrench = r.last.master.wrench;
    ASSERT_GT(law_wrench.head<3>().norm(), 0.5);
    press(r);
    const double a_press = r.master.pose(3);
    // The operator carries the handle back and twists it while clutched.
    r.master.vel = Vec4(-0.04, 0.01, 0.005, 0.2);
    glide(r, Vec4(-0.01, 0.006, 0.052, a_press + 0.04), 100);
    r.run(200);  // past the rate limit
    ASSERT_EQ(r.last.status.phase, EngagePhase::kClutch);
    const Vec4& v = r.master.vel;
    const Vec4 want(-p.gains.B_x * v(0), -p.gains.B_y * v(1), -p.gains.B_z * v(2),
                    -p.gains.B_a * v(3) - p.engage.K_align * 0.04 - p.engage.B_align * v(3));
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(r.last.master.wrench(i), want(i), 1e-9) << "axis " << i;
    }
    EXPECT_TRUE(r.last.master.enable);
    EXPECT_TRUE(r.last.slave.enable) << "the slave holds under the law, not HOLD";
  }
}

TEST(SupervisorClutch, ReleaseWaitsUntilTheMasterIsStillAndAligned) {
  const Params p = default_params();
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kU));
  const double o_a0 = r.core().engage_yaw_offset();
  press(r);
  // Released while moving: CLUTCH_WAIT, whatever the yaw.
  r.master.vel = Vec4(1.5 * p.engage.v_engage_mps, 0.0, 0.0, 0.0);
  r.master.buttons = 0;
  r.run(debounce_cycles() + 20);
  EXPECT_EQ(r.last.status.phase, EngagePhase::kClutchWait);
  // Still, but the handle's yaw two tolerances off the held one (twisted there
  // while still moving): still waiting.
  Vec4 twisted = r.master.pose;
  twisted(3) = 2.0 * p.engage.align_tol_rad;
  glide(r, twisted, 20);
  r.master.vel = Vec4::Zero();
  r.run(20);
  EXPECT_EQ(r.last.status.phase, EngagePhase::kClutchWait);
  // A yaw rate above w_engage also holds it.
  r.master.vel(3) = 1.5 * p.engage.w_engage_radps;
  twisted(3) = 0.0;
  glide(r, twisted, 20);
  r.run(20);
  EXPECT_EQ(r.last.status.phase, EngagePhase::kClutchWait);
  // Still and aligned: the release, and the offset stays the engage-time one.
  r.master.vel(3) = 0.0;
  r.step();
  EXPECT_EQ(r.last.status.phase, EngagePhase::kNone);
  EXPECT_EQ(r.last.status.state, State::kActive);
  EXPECT_NEAR(r.core().yaw_offset(), o_a0, 1e-12);
}

TEST(SupervisorClutch, APressDuringClutchWaitReturnsToClutch) {
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  press(r);
  r.master.vel = Vec4(0.5, 0.0, 0.0, 0.0);  // moving: the release waits
  r.master.buttons = 0;
  ASSERT_TRUE(run_until_phase(r, EngagePhase::kClutchWait, debounce_cycles() + 2));
  r.master.buttons = kButtonClutch;
  EXPECT_TRUE(run_until_phase(r, EngagePhase::kClutch, debounce_cycles() + 2));
}

TEST(SupervisorClutch, AReleaseNeverJudgedStillTimesOutToIdle) {
  const Params p = default_params();
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kC));
  press(r);
  Vec4 twisted = r.master.pose;
  twisted(3) = 3.0 * p.engage.align_tol_rad;  // held misaligned
  glide(r, twisted, 20);
  r.master.buttons = 0;
  ASSERT_TRUE(run_until_phase(r, EngagePhase::kClutchWait, debounce_cycles() + 2));
  const int timeout = static_cast<int>(p.engage.align_timeout_ms * 1000U / p.loop.period_us);
  r.run(timeout - 2);
  EXPECT_EQ(r.last.status.state, State::kActive);
  EXPECT_EQ(r.last.status.phase, EngagePhase::kClutchWait);
  ASSERT_TRUE(r.run_until_state(State::kIdle, 10));
  EXPECT_EQ(r.last.status.event, Event::kAlignTimeout);
  EXPECT_TRUE(test::is_safe(r.last));
}

TEST(SupervisorClutch, TheFeedbackReturnsOverTheClutchRamp) {
  const Params p = default_params();
  Rig r;
  r.slave.wrench = Vec4(1.0, 0.0, 0.0, 0.0);  // T: the master feels phi tau_e = 1 N
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.run(100);
  ASSERT_NEAR(r.last.master.wrench(0), 1.0, 1e-12);
  press(r);
  r.run(100);
  EXPECT_NEAR(r.last.master.wrench(0), 0.0, 1e-12) << "no tau_nc while clutched";
  r.master.buttons = 0;
  ASSERT_TRUE(run_until_phase(r, EngagePhase::kNone, debounce_cycles() + 5));
  // The release cycle sends the clutch wrench (zero here); then the law's
  // share grows by one cycle's fraction of clutch.ramp_ms per cycle.
  EXPECT_NEAR(r.last.master.wrench(0), 0.0, 1e-12);
  const int ramp = static_cast<int>(p.clutch.ramp_ms * 1000U / p.loop.period_us);
  for (int k = 1; k <= ramp + 2; ++k) {
    r.step();
    const double want = std::min(1.0, static_cast<double>(k) / ramp);
    ASSERT_NEAR(r.last.master.wrench(0), want, 1e-9) << "cycle " << k << " after the release";
    EXPECT_EQ((r.last.status.limit_flags & kLimitRamp) != 0, k < ramp) << k;
  }
}

TEST(SupervisorClutch, TenClutchesLeaveTheYawOffsetWithinToleranceOfTheEngageTimeOne) {
  // The operator twists the handle away while clutched, brings it back to
  // 0.9 align_tol past its own yaw at the press, always on the same side, and
  // from there follows the alignment spring until the box releases. Judged
  // against the offset of the previous clutch (or with the spring toward the
  // press yaw alone) the offset would walk 0.9 tol per clutch; judged against
  // the engage-time offset (CONTROL_SPEC 8) it stays within tol.
  const Params p = default_params();
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE(static_cast<int>(mode));
    Rig r;
    r.master.pose(3) = 0.02;  // registered with a small yaw offset
    r.slave.pose(3) = 0.0;
    ASSERT_TRUE(r.go_active(mode));
    const double o_a0 = r.core().engage_yaw_offset();
    for (int k = 0; k < 10; ++k) {
      press(r);
      const double a_press = r.master.pose(3);
      Vec4 to = r.master.pose;
      to(3) = a_press + 0.5;
      to(0) -= 0.02;
      glide(r, to, 200);
      to(3) = a_press + 0.9 * p.engage.align_tol_rad;
      glide(r, to, 200);
      r.master.buttons = 0;
      r.run(debounce_cycles() + 2);
      for (int i = 0; i < 1000 && r.last.status.phase == EngagePhase::kClutchWait; ++i) {
        r.master.pose(3) += 0.0005 * sgn(r.last.master.wrench(3));  // yield to the spring, 0.5 rad/s
        r.step();
      }
      ASSERT_EQ(r.last.status.phase, EngagePhase::kNone) << "clutch " << k + 1 << " not released";
      ASSERT_EQ(r.last.status.state, State::kActive);
      EXPECT_LT(std::abs(wrap(r.core().yaw_offset() - o_a0)), p.engage.align_tol_rad) << "clutch " << k + 1;
      r.run(20);
    }
    EXPECT_EQ(r.last.status.state, State::kActive);
  }
}

TEST(SupervisorClutch, AClutchPressedDuringEngageTakesEffectInActive) {
  Rig r;
  r.step();
  r.request(RequestKind::kEngage, Mode::kU);
  r.step();
  ASSERT_EQ(r.last.status.state, State::kEngage);
  r.master.buttons = kButtonClutch;
  while (r.last.status.state == State::kEngage) {
    r.step();
    if (r.last.status.state == State::kEngage) {
      EXPECT_NE(r.last.status.phase, EngagePhase::kClutch);
    }
  }
  EXPECT_EQ(r.last.status.state, State::kActive);
  r.step();
  EXPECT_EQ(r.last.status.phase, EngagePhase::kClutch) << "the first full ACTIVE cycle clutches";
}

TEST(SupervisorClutch, DeadmanAndWatchdogsRunWhileClutched) {
  {
    Rig r;
    ASSERT_TRUE(r.go_active(Mode::kU));
    press(r);
    r.master.deadman = false;
    r.step();
    EXPECT_EQ(r.last.status.state, State::kIdle);
    EXPECT_EQ(r.last.status.event, Event::kDeadmanReleased);
    EXPECT_TRUE(test::is_safe(r.last));
  }
  {
    Rig r;
    ASSERT_TRUE(r.go_active(Mode::kC));
    press(r);
    r.send_master = false;
    ASSERT_TRUE(r.run_until_state(State::kFault, 100));
    EXPECT_EQ(r.last.status.fault, FaultCode::kMasterTimeout);
    EXPECT_TRUE(test::is_safe(r.last));
  }
}

TEST(SupervisorClutch, TheDesiredSlavePoseIsContinuousAcrossPressAndRelease) {
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE(static_cast<int>(mode));
    Rig r;
    ASSERT_TRUE(r.go_active(mode));
    r.run(10);
    Vec4 prev = r.last.trace.p_sd;
    double max_step = 0.0;
    const auto track = [&](int n) {
      for (int i = 0; i < n; ++i) {
        r.step();
        max_step = std::max(max_step, (r.last.trace.p_sd - prev).norm());
        prev = r.last.trace.p_sd;
      }
    };
    r.master.buttons = kButtonClutch;
    track(debounce_cycles() + 2);
    // 10 cm of master travel while clutched (0.2 m/s).
    for (int i = 0; i < 500; ++i) {
      r.master.pose(0) -= 0.0002;
      track(1);
    }
    r.master.buttons = 0;
    track(debounce_cycles() + 5);
    ASSERT_EQ(r.last.status.phase, EngagePhase::kNone);
    EXPECT_LT(max_step, 1e-12) << "the slave's desired pose stepped";
  }
}

}  // namespace
}  // namespace cutbox
