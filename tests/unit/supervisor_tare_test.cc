// The tare of the environment wrench (CONTROL_SPEC 8, "Tare"): the request and
// its refusals, the abort during tare.ms, the bias in the tool frame, the laws
// on tau_e - b_e, EXT_FORCE on the larger of raw and tared, expiry (in IDLE
// only), TARE_STALE and tare.required. The phantom force a biased sensor makes
// the master feel, and its absence after a tare, is tests/sim/closed_loop_test.
#include <gtest/gtest.h>

#include <cmath>

#include "core_rig.h"
#include "cutbox/core.h"

namespace cutbox {
namespace {

using test::Rig;

int tare_cycles(const Params& p = default_params()) { return static_cast<int>(p.tare.ms * 1000U / p.loop.period_us); }

/// A rig in IDLE with the slave in free air (z 1 cm, above tare.z_min_m), still,
/// its sensor reading `wrench`.
Rig& idle_in_free_air(Rig& r, const Vec4& wrench, double yaw = 0.5) {
  r.slave.pose = Vec4(0.0, 0.0, 0.01, yaw);
  r.slave.wrench = wrench;
  r.run(5);
  EXPECT_EQ(r.last.status.state, State::kIdle);
  return r;
}

/// Requests a tare and steps until it ends (DONE or a refusal); the event.
Event tare(Rig& r, int max = 10000) {
  r.request(RequestKind::kTare);
  r.step();
  for (int i = 0; i < max && r.last.status.tare_running; ++i) {
    r.step();
  }
  return r.last.status.event;
}

void expect_vec(const Vec4& got, const Vec4& want, double tol, const char* what) {
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(got(i), want(i), tol) << what << ", component " << i;
  }
}

TEST(SupervisorTare, ATareInFreeAirStoresTheBiasAfterTareMs) {
  Rig r;
  r.step();
  const Vec4 bias(1.0, 0.5, -0.3, 0.05);
  idle_in_free_air(r, bias);
  r.request(RequestKind::kTare);
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kTareStarted);
  EXPECT_TRUE(r.last.status.tare_running);
  int cycles = 1;
  while (r.last.status.tare_running && cycles < 10 * tare_cycles()) {
    r.step();
    ++cycles;
  }
  EXPECT_EQ(cycles, tare_cycles()) << "averages over tare.ms";
  EXPECT_EQ(r.last.status.event, Event::kTareDone);
  EXPECT_TRUE(r.last.status.tare_valid);
  // Reported in the tool frame: the F_b reading turned by -0.5 rad (the blade's yaw).
  const double c = std::cos(0.5);
  const double s = std::sin(0.5);
  const Vec4 tool(c * bias(0) + s * bias(1), -s * bias(0) + c * bias(1), bias(2), bias(3));
  expect_vec(r.last.status.tare_bias, tool, 1e-12, "the bias");
  expect_vec(r.core().tare_bias(), bias, 1e-12, "the bias in F_b");
}

TEST(SupervisorTare, TheBiasIsHeldInTheToolFrameAndTurnsWithTheBlade) {
  Rig r;
  r.step();
  const Vec4 bias(1.0, 0.5, -0.3, 0.05);
  idle_in_free_air(r, bias);  // blade yaw 0.5
  ASSERT_EQ(tare(r), Event::kTareDone);
  const Vec4 held = r.last.status.tare_bias;
  // The tool turns by 0.7 rad and the sensor's bias with it (it is the sensor's).
  const double c = std::cos(0.7);
  const double s = std::sin(0.7);
  const Vec4 turned(c * bias(0) - s * bias(1), s * bias(0) + c * bias(1), bias(2), bias(3));
  r.slave.pose(3) = 1.2;
  r.slave.wrench = turned;
  r.step();
  expect_vec(r.core().tare_bias(), turned, 1e-12, "the bias in F_b at yaw 1.2");
  expect_vec(r.last.status.tare_bias, held, 0.0, "the reported (tool-frame) bias");
  // T with the master at rest feels nothing of it (a bias kept in F_b would be
  // felt as turned - bias).
  r.master.pose(3) = 1.2;
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.run(200);
  expect_vec(r.last.master.wrench, Vec4::Zero(), 1e-9, "the master at yaw 1.2");
}

TEST(SupervisorTare, EachConditionRefusesTheRequest) {
  const Params p = default_params();
  struct Case {
    const char* what;
    Vec4 pose;
    Vec4 vel;
    Vec4 wrench;
    Event want;
  };
  const Case cases[] = {
      {"in contact", Vec4(0.0, 0.0, p.tare.z_min_m - 1e-4, 0.0), Vec4::Zero(), Vec4(0.0, 0.0, 2.0, 0.0),
       Event::kRefusedTareContact},
      {"moving", Vec4(0.0, 0.0, 0.01, 0.0), Vec4(0.0, 1.5 * p.tare.v_max_mps, 0.0, 0.0), Vec4::Zero(),
       Event::kRefusedTareMoving},
      {"force", Vec4(0.0, 0.0, 0.01, 0.0), Vec4::Zero(), Vec4(0.0, 0.0, 1.1 * p.tare.max_N, 0.0),
       Event::kRefusedTareForce},
      {"torque", Vec4(0.0, 0.0, 0.01, 0.0), Vec4::Zero(), Vec4(0.0, 0.0, 0.0, 1.1 * p.tare.max_Nm),
       Event::kRefusedTareForce},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    Rig r;
    r.step();
    r.slave.pose = c.pose;
    r.slave.vel = c.vel;
    r.slave.wrench = c.wrench;
    r.run(5);
    r.request(RequestKind::kTare);
    r.step();
    EXPECT_EQ(r.last.status.event, c.want);
    EXPECT_FALSE(r.last.status.tare_running);
    EXPECT_FALSE(r.last.status.tare_valid);
  }
}

TEST(SupervisorTare, AConditionFailingDuringTareMsAbortsItAndKeepsTheOldBias) {
  Rig r;
  r.step();
  const Vec4 first(0.8, 0.0, 0.0, 0.0);
  idle_in_free_air(r, first);
  ASSERT_EQ(tare(r), Event::kTareDone);
  r.slave.wrench = Vec4(0.0, 0.6, 0.0, 0.0);
  r.request(RequestKind::kTare);
  r.run(tare_cycles() / 2);
  ASSERT_TRUE(r.last.status.tare_running);
  r.slave.vel(0) = 0.05;  // someone moves the arm half-way through
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kRefusedTareMoving);
  EXPECT_FALSE(r.last.status.tare_running);
  EXPECT_TRUE(r.last.status.tare_valid);
  r.slave.vel(0) = 0.0;
  r.step();
  expect_vec(r.core().tare_bias(), first, 1e-12, "the first bias");
}

TEST(SupervisorTare, AnEngageAbortsARunningTare) {
  Rig r;
  r.step();
  idle_in_free_air(r, Vec4(0.5, 0.0, 0.0, 0.0));
  r.request(RequestKind::kTare);
  r.run(10);
  ASSERT_TRUE(r.last.status.tare_running);
  r.request(RequestKind::kEngage, Mode::kT);
  r.step();
  EXPECT_EQ(r.last.status.state, State::kEngage);
  EXPECT_FALSE(r.last.status.tare_running);
  EXPECT_FALSE(r.last.status.tare_valid);
}

TEST(SupervisorTare, TareOutsideIdleIsRefused) {
  Rig r;
  idle_in_free_air(r, Vec4::Zero(), 0.0);
  ASSERT_TRUE(r.go_active(Mode::kU));
  r.request(RequestKind::kTare);
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kRefusedNotIdle);
  EXPECT_FALSE(r.last.status.tare_running);
}

TEST(SupervisorTare, TheLawsSeeTheTaredWrench) {
  // T: the master feels phi (tau_e - b_e). Without a tare the sensor's bias is
  // a phantom force at the handle; after it, none; a real contact on top of it
  // is felt in full.
  const Vec4 bias(1.2, -0.4, 0.3, 0.0);
  {
    Rig r;
    r.step();
    idle_in_free_air(r, bias, 0.0);
    ASSERT_TRUE(r.go_active(Mode::kT));
    r.run(200);
    expect_vec(r.last.master.wrench, bias, 1e-9, "no tare: the phantom");
  }
  {
    Rig r;
    r.step();
    idle_in_free_air(r, bias, 0.0);
    ASSERT_EQ(tare(r), Event::kTareDone);
    ASSERT_TRUE(r.go_active(Mode::kT));
    r.run(200);
    expect_vec(r.last.master.wrench, Vec4::Zero(), 1e-9, "tared: nothing");
    r.slave.wrench = bias + Vec4(0.0, 0.0, 2.0, 0.0);  // a contact of 2 N up
    r.run(200);
    expect_vec(r.last.master.wrench, Vec4(0.0, 0.0, 2.0, 0.0), 1e-9, "tared: the contact");
  }
}

TEST(SupervisorTare, ExtForceIsJudgedOnTheLargerOfRawAndTared) {
  const Params p = default_params();
  const int fault_cycles = static_cast<int>(p.faults.ext_fault_ms * 1000U / p.loop.period_us) + 5;
  const double F = p.faults.F_ext_fault_N;
  // Sideways to the blade (yaw 0: along y), which U's S_x keeps off the master,
  // so that no OUTPUT_LIMIT comes first.
  const Vec4 bias(0.0, 0.9 * p.tare.max_N, 0.0, 0.0);
  for (const double raw_y : {F + 0.5 * bias(1), -(F - 0.5 * bias(1))}) {
    // +: raw above the bound, tared below it; -: raw below, tared above.
    SCOPED_TRACE(raw_y);
    Rig r;
    r.step();
    idle_in_free_air(r, bias, 0.0);
    ASSERT_EQ(tare(r), Event::kTareDone);
    ASSERT_TRUE(r.go_active(Mode::kU));
    r.slave.wrench = Vec4(0.0, raw_y, 0.0, 0.0);
    ASSERT_TRUE(r.run_until_state(State::kFault, fault_cycles));
    EXPECT_EQ(r.last.status.fault, FaultCode::kExtForce);
  }
}

TEST(SupervisorTare, TheBiasExpiresInIdleOnly) {
  Params p = default_params();
  p.tare.max_age_s = 1;
  const int age_cycles = static_cast<int>(1'000'000U / p.loop.period_us);
  {
    Rig r(p);
    r.step();
    idle_in_free_air(r, Vec4(0.5, 0.0, 0.0, 0.0), 0.0);
    ASSERT_EQ(tare(r), Event::kTareDone);
    r.run(age_cycles - 5);
    EXPECT_TRUE(r.last.status.tare_valid);
    r.run(10);
    EXPECT_FALSE(r.last.status.tare_valid);
    EXPECT_EQ(r.last.status.event, Event::kTareExpired);
    expect_vec(r.last.status.tare_bias, Vec4::Zero(), 0.0, "no bias");
    expect_vec(r.core().tare_bias(), Vec4::Zero(), 0.0, "no bias in F_b");
  }
  {
    Rig r(p);
    r.step();
    idle_in_free_air(r, Vec4(0.5, 0.0, 0.0, 0.0), 0.0);
    ASSERT_EQ(tare(r), Event::kTareDone);
    ASSERT_TRUE(r.go_active(Mode::kT));
    r.run(2 * age_cycles);
    EXPECT_TRUE(r.last.status.tare_valid) << "never during an engagement";
    r.request(RequestKind::kDisengage);
    r.run(2);
    EXPECT_EQ(r.last.status.state, State::kIdle);
    EXPECT_FALSE(r.last.status.tare_valid);
  }
}

TEST(SupervisorTare, AReadingOffTheBiasInFreeAirIsReportedStale) {
  const Params p = default_params();
  Rig r;
  r.step();
  const Vec4 bias(0.5, 0.0, 0.0, 0.0);
  idle_in_free_air(r, bias);
  ASSERT_EQ(tare(r), Event::kTareDone);
  r.run(50);
  EXPECT_FALSE(r.last.status.tare_stale);
  // The sensor drifted: still, in free air, 1.2 drift_max_N off the bias.
  r.slave.wrench = bias + Vec4(0.0, 1.2 * p.tare.drift_max_N, 0.0, 0.0);
  // Not judged while the slave moves or is in contact.
  r.slave.vel(1) = 2.0 * p.tare.v_max_mps;
  r.run(10);
  EXPECT_FALSE(r.last.status.tare_stale);
  r.slave.vel(1) = 0.0;
  r.slave.pose(2) = p.tare.z_min_m - 1e-4;
  r.run(10);
  EXPECT_FALSE(r.last.status.tare_stale);
  r.slave.pose(2) = 0.01;
  r.step();
  EXPECT_TRUE(r.last.status.tare_stale);
  EXPECT_EQ(r.last.status.event, Event::kTareStale);
  EXPECT_TRUE(r.last.status.tare_valid) << "reported, the bias kept";
  // A new tare clears it.
  EXPECT_EQ(tare(r), Event::kTareDone);
  EXPECT_FALSE(r.last.status.tare_stale);
}

TEST(SupervisorTare, TareRequiredRefusesAnEngageWithoutAValidFreshTare) {
  Params p = default_params();
  p.tare.required = true;
  Rig r(p);
  r.step();
  idle_in_free_air(r, Vec4(0.5, 0.0, 0.0, 0.0), 0.0);
  EXPECT_EQ(r.last.status.blocked_by, Event::kRefusedNoTare);
  r.request(RequestKind::kEngage, Mode::kU);
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kRefusedNoTare);
  EXPECT_EQ(r.last.status.state, State::kIdle);
  ASSERT_EQ(tare(r), Event::kTareDone);
  r.step();
  EXPECT_EQ(r.last.status.blocked_by, Event::kNone);
  // Stale: refused again until the next tare.
  r.slave.wrench(0) += 2.0 * p.tare.drift_max_N;
  r.run(2);
  ASSERT_TRUE(r.last.status.tare_stale);
  r.request(RequestKind::kEngage, Mode::kU);
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kRefusedNoTare);
  ASSERT_EQ(tare(r), Event::kTareDone);
  r.request(RequestKind::kEngage, Mode::kU);
  r.step();
  EXPECT_EQ(r.last.status.event, Event::kEngageAccepted);
}

TEST(SupervisorTare, WithoutATareTheLawInputIsTheRawWrenchBitForBit) {
  // The default path (no tare ever taken) must not change a single bit of the
  // laws' input: CONTROL_SPEC 8's defaults keep today's behaviour exactly.
  Rig r;
  r.step();
  r.slave.wrench = Vec4(0.1 + 1e-17, -0.3, 0.2, 0.01);
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.run(300);
  EXPECT_EQ(r.last.master.wrench(0), r.slave.wrench(0) - default_params().gains.B_x * r.master.vel(0));
  EXPECT_FALSE(r.last.status.tare_valid);
  EXPECT_EQ(r.last.status.tare_bias, Vec4::Zero());
}

}  // namespace
}  // namespace cutbox
