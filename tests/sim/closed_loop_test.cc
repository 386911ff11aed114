// Closed loop in simulated time: the real Core drives the plant models with a
// scripted operator (host_tools/sim). Tracking over a 10 cm move at 5 cm/s, and
// no jump at engage while the master moves and the operator pushes.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "sim/closed_loop.h"

namespace cutbox {
namespace {

using sim::ClosedLoop;
using sim::Sample;
using sim::SimConfig;

/// Master above the slave, both at yaw 0, in free air (the 2 mm bound is about
/// tracking, not about cutting resistance; the clay runs are in the demo).
SimConfig free_air_move(double t_start_s) {
  SimConfig cfg;
  cfg.clay_enabled = false;
  cfg.master_start = Vec4(-0.05, 0.01, 0.08, 0.0);
  cfg.slave_start = Vec4(-0.06, 0.0, 0.04, 0.0);
  cfg.ref.start = cfg.master_start;
  cfg.ref.heading_rad = 0.0;
  cfg.ref.speed_mps = 0.05;
  cfg.ref.length_m = 0.10;
  cfg.ref.t_start_s = t_start_s;
  return cfg;
}

struct MoveStats {
  double rms_pos_m = 0.0;
  double rms_fwd_m = 0.0;
  double max_lat_m = 0.0;
  double travelled_m = 0.0;
  int samples = 0;
  bool stayed_active = true;
};

/// The 10 cm move of the master at motion scale sigma (CONTROL_SPEC 8): the slave
/// is judged in slave space, against sigma x the master's travel since the move
/// began (t~_m is affine in t_m with slope sigma).
MoveStats run_move(Mode mode, double sigma = 1.0) {
  const double t_start = 1.0;
  SimConfig cfg = free_air_move(t_start);
  cfg.scales.sigma = sigma;
  ClosedLoop loop(cfg);
  EXPECT_EQ(loop.core().scales().sigma, sigma);
  loop.step();
  loop.request(RequestKind::kEngage, mode);
  EXPECT_TRUE(loop.run_until([](const Sample& s) { return s.out.status.state == State::kActive; }, 2000));
  EXPECT_LT(loop.time_s(), t_start) << "engage must finish before the move starts";
  while (loop.time_s() < t_start) {
    loop.step();
  }
  // Registration offset from the law's own p_sd at rest (T: p_sd = p_m + o).
  const Sample& s0 = loop.last();
  const Vec3 sd0 = s0.out.trace.p_sd.head<3>();
  const Vec3 m0 = s0.p_m.head<3>();
  const Vec3 start_s = s0.p_s.head<3>();
  MoveStats st;
  double sum_pos = 0.0;
  double sum_fwd = 0.0;
  while (loop.time_s() < t_start + 0.10 / 0.05 + 0.2) {
    const Sample& s = loop.step();
    st.stayed_active = st.stayed_active && s.out.status.state == State::kActive;
    const Vec3 e = sd0 + sigma * (s.p_m.head<3>() - m0) - s.p_s.head<3>();
    const Vec3 u_s = u_dir(s.p_s(3));
    sum_pos += e.squaredNorm();
    sum_fwd += e.dot(u_s) * e.dot(u_s);
    st.max_lat_m = std::max(st.max_lat_m, std::abs((s.p_s.head<3>() - start_s).dot(l_dir(0.0))));
    ++st.samples;
  }
  st.rms_pos_m = std::sqrt(sum_pos / st.samples);
  st.rms_fwd_m = std::sqrt(sum_fwd / st.samples);
  st.travelled_m = loop.last().p_s(0) - start_s(0);
  return st;
}

TEST(ClosedLoop, TTracksTheRegisteredMasterWithinTwoMillimetres) {
  const MoveStats st = run_move(Mode::kT);
  EXPECT_TRUE(st.stayed_active);
  EXPECT_NEAR(st.travelled_m, 0.10, 0.005) << "the slave must really make the 10 cm move";
  EXPECT_LT(st.rms_pos_m, 0.002);
  RecordProperty("rms_pos_mm", std::to_string(st.rms_pos_m * 1e3));
}

TEST(ClosedLoop, UTracksForwardWithinTwoMillimetres) {
  const MoveStats st = run_move(Mode::kU);
  EXPECT_TRUE(st.stayed_active);
  EXPECT_NEAR(st.travelled_m, 0.10, 0.005);
  EXPECT_LT(st.rms_fwd_m, 0.002);
}

TEST(ClosedLoop, CTracksForwardWithinTwoMillimetres) {
  const MoveStats st = run_move(Mode::kC);
  EXPECT_TRUE(st.stayed_active);
  EXPECT_NEAR(st.travelled_m, 0.10, 0.005);
  EXPECT_LT(st.rms_fwd_m, 0.002);
}

TEST(ClosedLoop, QuarterMotionScaleMovesTheSlaveAQuarterOfTheMaster) {
  // sigma 0.25: the master's 10 cm become 2.5 cm at the blade, tracked in slave
  // space as closely as the 1:1 move (the slave's speed is a quarter).
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE(static_cast<int>(mode));
    const MoveStats st = run_move(mode, 0.25);
    EXPECT_TRUE(st.stayed_active);
    EXPECT_NEAR(st.travelled_m, 0.025, 0.002) << "a quarter of the master's 10 cm";
    EXPECT_LT(mode == Mode::kT ? st.rms_pos_m : st.rms_fwd_m, 0.001);
    RecordProperty(std::string("rms_mm_sigma_0_25_mode_") + std::to_string(static_cast<int>(mode)),
                   std::to_string((mode == Mode::kT ? st.rms_pos_m : st.rms_fwd_m) * 1e3));
  }
}

/// RMS over the force axes of what is left of `f` once each axis's straight-line
/// trend is removed: the blade's slow creep in the plastic clay is a trend; an
/// oscillation, at whatever frequency the window holds, is not.
double detrended_force_rms(const std::vector<Vec4>& f) {
  const double n = static_cast<double>(f.size());
  double acc = 0.0;
  for (int ax = 0; ax < 3; ++ax) {
    double sx = 0.0, sy = 0.0, sxx = 0.0, sxy = 0.0;
    for (std::size_t i = 0; i < f.size(); ++i) {
      const double x = static_cast<double>(i);
      sx += x;
      sy += f[i](ax);
      sxx += x * x;
      sxy += x * f[i](ax);
    }
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    const double icpt = (sy - slope * sx) / n;
    for (std::size_t i = 0; i < f.size(); ++i) {
      const double r = f[i](ax) - icpt - slope * static_cast<double>(i);
      acc += r * r;
    }
  }
  return std::sqrt(acc / n);
}

TEST(ClosedLoop, TheEnvelopesCornerInTheClayShowsNoSustainedOscillation) {
  // CONTROL_SPEC 8: sigma phi <= sp_max (2). At the corners (sigma 0.4, phi 5),
  // (1, 2), (2, 1) and at 1:1, in every mode: a cut that plunges to about 10 mm
  // in slave space (the stiffest contact this plant has: the clay's 300 N/m
  // normal and its viscous lateral ploughing) and bends by 30 degrees, then a
  // hold. In the last second of the hold the master's feedback may only creep
  // (the blade still flows forward in the plastic clay at a mm/s): what is left
  // once its trend is removed stays below 10 mN, where a limit cycle would show
  // tenths of a newton (the 10 N saturation is what would bound it). Measured:
  // 1.5-4.2 mN at every corner and at 1:1; a 0.2 N hand tremor at 9 Hz shows as
  // 160-190 mN (checked once by hand: the metric sees an oscillation).
  const double corners[][2] = {{1.0, 1.0}, {0.4, 5.0}, {1.0, 2.0}, {2.0, 1.0}};
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    for (const auto& c : corners) {
      const double sigma = c[0];
      const double phi = c[1];
      SCOPED_TRACE(std::to_string(static_cast<int>(mode)) + " sigma " + std::to_string(sigma) + " phi " +
                   std::to_string(phi));
      SimConfig cfg;
      cfg.scales = Scales{sigma, phi};
      cfg.slave_start = Vec4(-0.06, 0.0, -0.004, 0.0);
      cfg.master_start = Vec4(-0.05, 0.01, 0.08, 0.0);
      cfg.use_polyline = true;
      const Vec3 m0 = cfg.master_start.head<3>();
      const Vec3 bend = Vec3(0.03, 0.0, -0.03);  // slave space: 3 cm forward, 3 cm of commanded plunge
      cfg.polyline.push_back(m0);
      cfg.polyline.push_back(m0 + bend / sigma);
      cfg.polyline.push_back(m0 + (bend + 0.03 * Vec3(std::cos(0.52), std::sin(0.52), 0.0)) / sigma);
      cfg.polyline.speed_mps = 0.02 / sigma;  // 2 cm/s at the blade
      cfg.polyline.t_start_s = 1.0;
      ClosedLoop loop(cfg);
      ASSERT_EQ(loop.core().scales().phi, phi);
      loop.step();
      loop.request(RequestKind::kEngage, mode);
      ASSERT_TRUE(loop.run_until([](const Sample& s) { return s.out.status.state == State::kActive; }, 3000));
      const double t_hold = 4.5;  // the 6 cm path at 2 cm/s from t = 1 s, and its ramp
      std::vector<Vec4> last_second;
      double depth_max = 0.0;
      double f_max = 0.0;
      while (loop.time_s() < t_hold + 2.5) {
        const Sample& s = loop.step();
        ASSERT_EQ(s.out.status.state, State::kActive) << "fault " << static_cast<int>(s.out.status.fault);
        depth_max = std::max(depth_max, -s.p_s(2));
        f_max = std::max(f_max, s.out.master.wrench.head<3>().norm());
        if (loop.time_s() > t_hold + 1.5) {
          last_second.push_back(s.out.master.wrench);
        }
      }
      EXPECT_GT(depth_max, 0.006) << "the blade must really be deep in the clay";
      EXPECT_GT(f_max, 2.0) << "and the master must really feel it";
      const double residual = detrended_force_rms(last_second);
      EXPECT_LT(residual, 0.01);
      RecordProperty("hold_residual_mN_mode_" + std::to_string(static_cast<int>(mode)) + "_sigma_" +
                         std::to_string(sigma) + "_phi_" + std::to_string(phi),
                     std::to_string(residual * 1e3));
    }
  }
}

TEST(ClosedLoop, EngagingWhileMovingCausesNoJump) {
  // The operator drags the master at 5 cm/s from t = 0 and pushes 3 N forward;
  // engage is requested at t = 0.4 s (the hand has settled at 5 cm/s). Every output component, every cycle from
  // IDLE through ENGAGE into ACTIVE, changes by at most its rate limit x dt, and
  // the slave command starts from zero when HOLD is released.
  for (const Mode mode : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE(static_cast<int>(mode));
    SimConfig cfg = free_air_move(0.0);
    cfg.ref.length_m = 0.2;
    cfg.op.push = Vec4(3.0, 0.0, 0.0, 0.0);
    ClosedLoop loop(cfg);
    const Params& p = cfg.params;
    const double dt = static_cast<double>(p.loop.period_us) * 1e-6;
    const double f_m = p.limits.F_m_rate_max_Nps * dt + 1e-12;
    const double m_m = p.limits.M_m_rate_max_Nmps * dt + 1e-12;
    const double f_s = p.limits.F_s_rate_max_Nps * dt + 1e-12;
    const double m_s = p.limits.M_s_rate_max_Nmps * dt + 1e-12;
    Outputs prev = loop.step().out;
    bool requested = false;
    bool saw_engage = false;
    bool slave_released = false;
    int active_cycles = 0;
    while (loop.time_s() < 2.0) {
      if (!requested && loop.time_s() >= 0.4) {
        EXPECT_GT(loop.last().v_m(0), 0.04) << "the master must be moving at engage";
        loop.request(RequestKind::kEngage, mode);
        requested = true;
      }
      const Outputs o = loop.step().out;
      ASSERT_NE(o.status.state, State::kFault) << static_cast<int>(o.status.fault);
      ASSERT_NE(o.status.state == State::kIdle && requested, true)
          << "engage was refused or dropped, event " << static_cast<int>(o.status.event);
      for (int i = 0; i < 3; ++i) {
        ASSERT_LE(std::abs(o.master.wrench(i) - prev.master.wrench(i)), f_m) << "t " << loop.time_s();
        ASSERT_LE(std::abs(o.slave.wrench(i) - prev.slave.wrench(i)), f_s) << "t " << loop.time_s();
      }
      ASSERT_LE(std::abs(o.master.wrench(3) - prev.master.wrench(3)), m_m);
      ASSERT_LE(std::abs(o.slave.wrench(3) - prev.slave.wrench(3)), m_s);
      if (o.slave.enable && !prev.slave.enable) {
        slave_released = true;
        EXPECT_LE(o.slave.wrench.head<3>().norm(), f_s * 2.0) << "the slave command must start from zero";
      }
      saw_engage = saw_engage || o.status.state == State::kEngage;
      active_cycles += o.status.state == State::kActive ? 1 : 0;
      prev = o;
    }
    EXPECT_TRUE(saw_engage);
    EXPECT_TRUE(slave_released);
    EXPECT_GT(active_cycles, 300);
  }
}

// ------------------------------------------------------------ tare (CONTROL_SPEC 8)

/// Runs until the box reports `ev` (true) or max_cycles ran.
bool run_until_event(ClosedLoop& loop, Event ev, std::uint32_t max_cycles) {
  return loop.run_until([ev](const Sample& s) { return s.out.status.event == ev; }, max_cycles);
}

/// T in free air with the master at rest and a sensor biased by `bias` (tool
/// frame, yaw 0): the mean master command over the last 0.5 s of 1.5 s ACTIVE,
/// with or without a tare before the engage.
Vec4 felt_at_rest(const Vec4& bias, bool tare_first) {
  SimConfig cfg = free_air_move(1000.0);  // the operator holds the handle still
  cfg.sensor.bias_tool = bias;
  ClosedLoop loop(cfg);
  loop.run_until([](const Sample& s) { return s.out.status.state == State::kIdle; }, 10);
  loop.run_until([](const Sample&) { return false; }, 50);
  if (tare_first) {
    loop.request(RequestKind::kTare);
    EXPECT_TRUE(run_until_event(loop, Event::kTareDone, 1000)) << static_cast<int>(loop.last().out.status.event);
  }
  loop.request(RequestKind::kEngage, Mode::kT);
  EXPECT_TRUE(loop.run_until([](const Sample& s) { return s.out.status.state == State::kActive; }, 3000));
  Vec4 sum = Vec4::Zero();
  int n = 0;
  for (int i = 0; i < 1500; ++i) {
    const Sample& s = loop.step();
    EXPECT_EQ(s.out.status.state, State::kActive);
    if (i >= 1000) {
      sum += s.out.master.wrench;
      ++n;
    }
  }
  return sum / n;
}

TEST(ClosedLoopTare, ABiasedSensorIsAPhantomForceAtTheHandleUntilATare) {
  const Vec4 bias(1.5, -0.8, 0.6, 0.0);  // N: a joint-torque estimate's bias
  const Vec4 untared = felt_at_rest(bias, false);
  const Vec4 tared = felt_at_rest(bias, true);
  // T feeds tau_e back as is: without a tare the operator feels the bias (the
  // master's own damping on a handle at rest adds next to nothing).
  EXPECT_NEAR((untared.head<3>() - bias.head<3>()).norm(), 0.0, 0.02) << untared.transpose();
  EXPECT_LT(tared.head<3>().norm(), 0.02) << tared.transpose();
  std::printf("[ tare ] sensor bias %.2f N: the master at rest feels %.3f N without a tare, %.4f N after one\n",
              bias.head<3>().norm(), untared.head<3>().norm(), tared.head<3>().norm());
}

TEST(ClosedLoopTare, ADriftingSensorIsReportedStaleInFreeAir) {
  SimConfig cfg = free_air_move(1000.0);
  const Params& p = cfg.params;
  cfg.sensor.bias_tool = Vec4(1.0, 0.0, 0.0, 0.0);
  cfg.sensor.drift_tool_per_s = Vec4(0.0, 0.05, 0.0, 0.0);  // 0.05 N/s sideways
  ClosedLoop loop(cfg);
  loop.run_until([](const Sample&) { return false; }, 50);
  loop.request(RequestKind::kTare);
  ASSERT_TRUE(run_until_event(loop, Event::kTareDone, 1000));
  const double t_done = loop.time_s();
  ASSERT_TRUE(run_until_event(loop, Event::kTareStale, 60000));
  const double t_stale = loop.time_s() - t_done;
  // Stale once the drift exceeds drift_max_N: 0.5 N / 0.05 N/s = 10 s after the
  // tare (less the half tare window the average already carried).
  const double want = p.tare.drift_max_N / 0.05 - 0.5 * static_cast<double>(p.tare.ms) * 1e-3;
  EXPECT_NEAR(t_stale, want, 0.05);
  EXPECT_TRUE(loop.last().out.status.tare_stale);
}

TEST(ClosedLoopTare, ATareWithTheBladeInTheClayIsRefused) {
  SimConfig cfg = free_air_move(1000.0);
  cfg.clay_enabled = true;
  cfg.slave_start = Vec4(-0.06, 0.0, -0.004, 0.0);  // 4 mm deep in the slab
  ClosedLoop loop(cfg);
  loop.run_until([](const Sample&) { return false; }, 50);
  ASSERT_GT(loop.last().tau_e(2), 0.5) << "the clay pushes on the blade";
  loop.request(RequestKind::kTare);
  loop.step();
  const Status& st = loop.step().out.status;
  EXPECT_EQ(st.event, Event::kRefusedTareContact);
  EXPECT_FALSE(st.tare_valid);
  EXPECT_FALSE(st.tare_running);
}

}  // namespace
}  // namespace cutbox
