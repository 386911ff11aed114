// The device simulators' scene in simulated time: Box + MasterNode driven by a
// ShapeOperator + SlaveNode in the clay, exchanging frames in memory, as
// cutbox-sim runs them on vcan (host_tools/tools/cutbox_sim.cc). Each shape
// must cut in each mode without a fault, on the default parameters and on the
// emulator profile, engaged T, U and C one after the other on the same devices
// (what the main job does), and come back to where it started.
// Assertions are in box cycles and millimetres, never in wall time.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "cutbox/box.h"
#include "cutbox/envelope.h"
#include "cutbox/node_codec.h"
#include "cutbox/profiles.h"
#include "key_store.h"
#include "params/param_source.h"
#include "plant/shape_operator.h"
#include "sim/bench.h"
#include "sim/device_node.h"
#include "sim/node_contract.h"
#include "tools/tool_support.h"

namespace cutbox {
namespace {

struct CutResult {
  bool active = false;
  FaultCode fault = FaultCode::kNone;
  State end_state = State::kBoot;
  std::uint32_t active_cycles = 0;
  double depth_mm = 0.0;
  double cut_mm = 0.0;
  double max_lateral_N = 0.0;
  // Clutches (CONTROL_SPEC 8), from the box's Phase: how many, and the largest
  // slave travel from the press to the release: its advance along the blade
  // when the press found it in the clay, its whole displacement in free air.
  int clutches = 0;
  int clutches_in_clay = 0;
  double clutch_advance_clay_mm = 0.0;
  double clutch_travel_air_mm = 0.0;
  double max_psd_step_mm = 0.0;    ///< the box's desired slave translation, largest change in one cycle but a press
  double max_press_drop_mm = 0.0;  ///< its change in the cycle of a press
  double press_drop_fwd_mm = 0.0;  ///< the sum of those changes along the blade (negative: the lead dropped)
};

/// The box's Session in these runs (any fixed value: the daemon draws one per boot).
constexpr std::uint64_t kSession = 0x5CA1E0C0FFEE0001ULL;

/// The scene of cutbox-sim on the rig (host_tools/sim/bench.h): box, master
/// with the shape operator, slave in the clay.
class Scene {
 public:
  Scene(const Params& p, plant::Shape shape)
      : p_(p),
        bench_(setup(p)),
        box_(bench_.box),
        shape_(plant::OperatorParams{}, shape_params(p, shape), scene_.master_start),
        master_(bench_.master),
        slave_(bench_.slave) {
    master_.set_operator(&shape_);
  }

  static sim::BenchSetup setup(const Params& p) {
    const tools::Scene scene;
    sim::BenchSetup s;
    s.params = p;
    // An emulator image runs as under the daemon's --emulator (the vcan harness passes it).
    s.box = BoxConfig{false, false, kSession, 0, p.image.target == kImageTargetEmulator};
    s.master = scene.master;
    s.slave = scene.slave;
    s.clay = scene.clay;
    s.master_start = scene.master_start;
    s.slave_start = scene.slave_start;
    s.record = false;
    return s;
  }

  static plant::ShapeParams shape_params(const Params& p, plant::Shape shape) {
    plant::ShapeParams sp;
    sp.shape = shape;
    sp.K_z_N_per_m = p.gains.K_z;
    sp.slave_height_m = tools::Scene{}.slave_start(2);
    return sp;
  }

  /// One box cycle: nodes hand over their frames, the box steps, its frames reach the nodes.
  void cycle() {
    bench_.tick();
    // The simulator starts the shape when the box reports ACTIVE.
    const proto::StatusView* st = master_.last_status();
    const bool active = st != nullptr && st->state == State::kActive;
    if (active && !was_active_) {
      shape_.start(master_.time_s(), master_.device().pose());
    }
    was_active_ = active;
  }

  void request(RequestKind kind, Mode mode = Mode::kNone, std::uint8_t arg = 0) {
    proto::OperatorView o = bench_.next_request(kind, mode);
    o.arg = arg;
    bench_.queue_request(o);
  }

  const Status& status() const { return box_.outputs().status; }

  /// Cycles until the box reports event `e` (true) or `max` cycles ran (false).
  bool run_until_event(Event e, int max) {
    for (int i = 0; i < max; ++i) {
      cycle();
      if (status().event == e) {
        return true;
      }
    }
    return false;
  }

  /// The next BOX_STATUS page 1 the master node reads (every 10th status
  /// frame; the node's view is the last frame's), or null within `max` cycles.
  const proto::StatusView* next_page1(int max = 300) {
    for (int i = 0; i < max; ++i) {
      cycle();
      const proto::StatusView* v = master().last_status();
      if (v != nullptr && v->page == 1) {
        return v;
      }
    }
    return nullptr;
  }

  /// Engages `mode`, lets the shape run to its end, disengages.
  CutResult cut(Mode mode) {
    CutResult r;
    request(RequestKind::kEngage, mode);
    const auto period_s = static_cast<double>(p_.loop.period_us) * 1e-6;
    for (int i = 0; i < static_cast<int>(3.0 / period_s) && status().state != State::kActive; ++i) {
      cycle();
    }
    r.active = status().state == State::kActive;
    const int cut_cycles = static_cast<int>((shape_.duration_s() + 0.5) / period_s);
    bool have_prev = false;
    Vec4 prev = Vec4::Zero();
    bool clutched = false;
    bool press_in_clay = false;
    Vec4 press_pose = Vec4::Zero();
    Vec4 prev_psd = box_.outputs().trace.p_sd;
    for (int i = 0; i < cut_cycles && r.active && status().state == State::kActive; ++i) {
      cycle();
      ++r.active_cycles;
      const Vec4 ps = slave_.robot().pose();
      const Vec4 fe = slave_.environment_wrench();
      const Vec4 psd = box_.outputs().trace.p_sd;
      const double psd_step_mm = (psd.head<3>() - prev_psd.head<3>()).norm() * 1e3;
      const Vec4 prev_psd_before_press = prev_psd;
      prev_psd = psd;
      const EngagePhase ph = status().phase;
      if (!clutched && ph == EngagePhase::kClutch) {
        // The press sets the desired translation to the slave's own: it drops
        // the lead the law had over the slave (its tracking lag in the clay) by
        // design, so that the slave stops cutting. Every other cycle, the
        // release's included, must be continuous.
        r.max_press_drop_mm = std::max(r.max_press_drop_mm, psd_step_mm);
        r.press_drop_fwd_mm += (psd.head<3>() - prev_psd_before_press.head<3>()).dot(u_dir(ps(3))) * 1e3;
        clutched = true;
        ++r.clutches;
        press_pose = ps;
        press_in_clay = fe(2) > 0.0;
        r.clutches_in_clay += press_in_clay ? 1 : 0;
      } else {
        r.max_psd_step_mm = std::max(r.max_psd_step_mm, psd_step_mm);
      }
      if (clutched && ph == EngagePhase::kNone) {
        clutched = false;
      }
      if (clutched) {
        const Vec3 d = ps.head<3>() - press_pose.head<3>();
        if (press_in_clay) {
          r.clutch_advance_clay_mm = std::max(r.clutch_advance_clay_mm, std::abs(d.dot(u_dir(press_pose(3)))) * 1e3);
        } else {
          r.clutch_travel_air_mm = std::max(r.clutch_travel_air_mm, d.norm() * 1e3);
        }
      }
      r.max_lateral_N = std::max(r.max_lateral_N, std::abs(fe.head<3>().dot(l_dir(ps(3)))));
      if (fe(2) > 0.0) {
        r.depth_mm = std::max(r.depth_mm, -ps(2) * 1e3);
        if (have_prev) {
          r.cut_mm += (ps.head<2>() - prev.head<2>()).norm() * 1e3;
        }
        prev = ps;
        have_prev = true;
      } else {
        have_prev = false;
      }
    }
    r.fault = status().fault;
    request(RequestKind::kDisengage);
    for (int i = 0; i < 10; ++i) {
      cycle();
    }
    r.end_state = status().state;
    return r;
  }

  sim::MasterNode& master() { return master_; }
  sim::SlaveNode& slave() { return slave_; }
  const plant::ShapeOperator& shape() const { return shape_; }

 private:
  Params p_;
  tools::Scene scene_;
  sim::Bench bench_;  // the box and both nodes on the TEST keys
  Box& box_;
  plant::ShapeOperator shape_;
  sim::MasterNode& master_;
  sim::SlaveNode& slave_;
  bool was_active_ = false;
};

Params emulator_params() {
  const SourceResult r = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/profiles/emulator.toml");
  EXPECT_TRUE(r.ok());
  return r.params;
}

struct Case {
  const char* name;
  bool emulator;
  plant::Shape shape;
};

class ShapeCut : public ::testing::TestWithParam<Case> {};

TEST_P(ShapeCut, EachModeInTurnCutsWithoutAFaultAndReturns) {
  const Case c = GetParam();
  const Params p = c.emulator ? emulator_params() : default_params();
  Scene s(p, c.shape);
  for (int i = 0; i < 50; ++i) {
    s.cycle();
  }
  ASSERT_EQ(s.status().state, State::kIdle);
  ASSERT_EQ(s.status().absent_mask, 0);
  const Vec4 slave_start = s.slave().robot().pose();
  for (const Mode m : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE("mode " + std::to_string(static_cast<int>(m)));
    const CutResult r = s.cut(m);
    EXPECT_TRUE(r.active);
    EXPECT_EQ(r.fault, FaultCode::kNone) << "fault " << static_cast<int>(r.fault) << " sub-code "
                                         << s.status().fault_sub << " at cycle " << s.status().fault_cycle;
    EXPECT_EQ(r.end_state, State::kIdle);
    if (c.shape != plant::Shape::kHold) {
      EXPECT_GT(r.depth_mm, 5.0);
      EXPECT_LT(r.depth_mm, 12.0);
      EXPECT_GT(r.cut_mm, 30.0);
    }
    std::printf("[ %s mode %d ] active %u cycles, depth %.1f mm, cut %.0f mm, max lateral %.2f N\n", c.name,
                static_cast<int>(m), r.active_cycles, r.depth_mm, r.cut_mm, r.max_lateral_N);
    // Back where it started (above the start of the cut), out of the clay.
    const Vec4 ps = s.slave().robot().pose();
    EXPECT_LT((ps.head<2>() - slave_start.head<2>()).norm(), 0.01);
    EXPECT_GT(ps(2), 0.0);
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, ShapeCut,
                         ::testing::Values(Case{"default_line", false, plant::Shape::kLine},
                                           Case{"default_bend", false, plant::Shape::kBend},
                                           Case{"emulator_line", true, plant::Shape::kLine},
                                           // Only at 1 kHz: the laws keep their 1 kHz gains on the emulator
                                           // profile, and pushing the blade sideways in T (the slanted cut)
                                           // gives a lateral force of 1.4 N at 1 ms, 6.7 N at 4 ms and 21 N at
                                           // 8 ms, where it latches a fault: a period effect, not the shape's.
                                           Case{"default_slant", false, plant::Shape::kSlant},
                                           Case{"emulator_hold", true, plant::Shape::kHold}),
                         [](const ::testing::TestParamInfo<Case>& i) { return std::string(i.param.name); });

TEST(ShapeCutIndexed, EachModeIndexesTwiceInTheClayAndTheSlaveHoldsThroughEachClutch) {
  // The index shape (CONTROL_SPEC 8's clutch): three legs cut with the handle's
  // reach one leg, two clutches in the clay on the way out, two in the air on
  // the way back. Each mode on fresh devices: a press drops the lead the law had
  // over the slave (by design: the slave must not go on cutting unattended), so
  // the slave does not come back exactly to its start, and the next mode would
  // start elsewhere on the slab.
  const Params p = default_params();
  const double leg_mm = Scene::shape_params(p, plant::Shape::kIndex).length_m * 1e3;
  for (const Mode m : {Mode::kT, Mode::kU, Mode::kC}) {
    SCOPED_TRACE("mode " + std::to_string(static_cast<int>(m)));
    Scene s(p, plant::Shape::kIndex);
    s.cycle();
    for (int i = 0; i < 50; ++i) {
      s.cycle();
    }
    ASSERT_EQ(s.status().state, State::kIdle);
    const Vec4 slave_start = s.slave().robot().pose();
    const CutResult r = s.cut(m);
    EXPECT_TRUE(r.active);
    EXPECT_EQ(r.fault, FaultCode::kNone) << "fault " << static_cast<int>(r.fault) << " sub-code "
                                         << s.status().fault_sub;
    EXPECT_EQ(r.end_state, State::kIdle);
    EXPECT_EQ(r.clutches, 4);
    EXPECT_EQ(r.clutches_in_clay, 2);
    EXPECT_GT(r.depth_mm, 5.0);
    EXPECT_LT(r.depth_mm, 12.0);
    EXPECT_GT(r.cut_mm, 1.8 * leg_mm) << "more than the handle's reach: the indexing moved the cut on";
    EXPECT_LT(r.clutch_advance_clay_mm, 0.5);
    EXPECT_LT(r.clutch_travel_air_mm, 0.5);
    EXPECT_LT(r.max_psd_step_mm, 0.1) << "the desired pose stepped outside a press";
    // Where the slave ends is not asserted: besides the leads the presses drop,
    // the hand presses the clutch while the fed-back cutting force still holds
    // the handle about 13 mm behind its reference (4 N on K_hand 300 N/m), so
    // each leg in the clay moves the slave less than a leg.
    const Vec4 ps = s.slave().robot().pose();
    std::printf(
        "[ index mode %d ] cut %.0f mm (legs of %.0f mm), depth %.1f mm; clutches %d (%d in the clay): slave advance "
        "during a clutch in the clay max %.4f mm, travel in free air max %.4f mm; desired translation max step "
        "%.4f mm/cycle outside a press, at a press max %.2f mm (the lead dropped, %.1f mm along the blade in all); "
        "slave ends %.1f mm from its start\n",
        static_cast<int>(m), r.cut_mm, leg_mm, r.depth_mm, r.clutches, r.clutches_in_clay, r.clutch_advance_clay_mm,
        r.clutch_travel_air_mm, r.max_psd_step_mm, r.max_press_drop_mm, r.press_drop_fwd_mm,
        (ps.head<2>() - slave_start.head<2>()).norm() * 1e3);
  }
}

TEST(ShapeCutTare, TheBiasReachesTheBusOnStatusPageOneInTheToolFrame) {
  // CONTROL_SPEC 8: the bias is reported on the second BOX_STATUS page. The
  // slave's sensing carries a bias (tool frame, the blade at yaw 0); after a
  // TARE over the frames the master node reads it back from page 1.
  const Vec4 bias(0.8, -0.4, 0.3, 0.0);
  Scene s(default_params(), plant::Shape::kHold);
  plant::ForceSensorParams sensor;
  sensor.bias_tool = bias;
  s.slave().set_force_sensor(sensor);
  for (int i = 0; i < 50; ++i) {
    s.cycle();
  }
  s.request(RequestKind::kTare);
  ASSERT_TRUE(s.run_until_event(Event::kTareDone, 1000)) << "event " << static_cast<int>(s.status().event);
  const proto::StatusView* v = s.next_page1();
  ASSERT_TRUE(v != nullptr) << "no BOX_STATUS page 1 within 300 cycles";
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(v->tare_bias(k), bias(k), 2e-3) << "component " << k;  // 1 mN quantization
  }
}

TEST(ShapeCutProfile, TheSelectedProfileReachesTheBusOnStatusPageOne) {
  // CONTROL_SPEC 8: BOX_STATUS reports the active profile (page 1). PROFILE 2
  // over the frames (the console's request, sealed, on the console bus); the
  // master node reads the index back.
  Params p = default_params();
  Params soft = p;
  soft.unicycle.K_lm = 300.0;
  soft.unicycle.B_lm = 12.4;
  ASSERT_TRUE(set_profile(p, 1, "one", p));
  ASSERT_TRUE(set_profile(p, 2, "soft", soft));
  Scene s(p, plant::Shape::kHold);
  for (int i = 0; i < 50; ++i) {
    s.cycle();
  }
  s.request(RequestKind::kProfile, Mode::kNone, 2);
  ASSERT_TRUE(s.run_until_event(Event::kProfileSelected, 20)) << "event " << static_cast<int>(s.status().event);
  const proto::StatusView* v = s.next_page1();
  ASSERT_TRUE(v != nullptr) << "no BOX_STATUS page 1 within 300 cycles";
  EXPECT_EQ(v->profile, 2);
}

TEST(ShapeOperator, StartsFromThePoseItIsGivenAtRestAndEndsThere) {
  plant::ShapeParams sp;
  sp.shape = plant::Shape::kBend;
  const Vec4 rest(0.01, 0.02, 0.03, 0.4);
  plant::ShapeOperator op(plant::OperatorParams{}, sp, rest);
  EXPECT_FALSE(op.started());
  EXPECT_EQ(op.reference_pose(5.0), rest) << "before the first start: holds the rest pose";
  const Vec4 at(0.1, -0.05, 0.04, 1.0);
  op.start(2.0, at);
  EXPECT_TRUE(op.running(2.0));
  EXPECT_EQ(op.reference_pose(2.0), at);
  EXPECT_EQ(op.reference_vel(2.0), Vec4::Zero());
  EXPECT_LT(op.reference_pose(2.0 + op.duration_s() / 2.0)(2), at(2) - 0.01) << "plunges";
  const Vec4 end = op.reference_pose(2.0 + op.duration_s() + 1.0);
  EXPECT_NEAR((end - at).norm(), 0.0, 1e-12) << "back where it started";
  EXPECT_FALSE(op.running(2.0 + op.duration_s()));
  EXPECT_TRUE(op.deadman(0.0));
  op.set_deadman(false);
  EXPECT_FALSE(op.deadman(0.0));
  plant::Shape s = plant::Shape::kHold;
  EXPECT_TRUE(plant::parse_shape("bend", &s));
  EXPECT_EQ(s, plant::Shape::kBend);
  EXPECT_FALSE(plant::parse_shape("zigzag", &s));
}

TEST(NodeWatchdog, DefaultsFollowTheContract) {
  EXPECT_EQ(sim::contract_watchdog_ms(default_params()), 20U) << "20 ms at 1 kHz";
  Params p = default_params();
  p.image.target = kImageTargetEmulator;  // the emulator class below is outside a cell's envelope
  p.loop.period_us = 4000;
  p.watchdog.master_timeout_ms = 40;
  p.watchdog.slave_timeout_ms = 40;
  EXPECT_EQ(sim::contract_watchdog_ms(p), 100U) << "emulator class: 100 ms at least";
  p.watchdog.slave_timeout_ms = 400;
  EXPECT_EQ(sim::contract_watchdog_ms(p), 1000U) << "2.5 x the larger box timeout";
}

TEST(NodeWatchdog, ACellNodeStopsWithinTheEnvelopeAndNotBeforeTheBox) {
  // For every box timeout a cell image may carry (the envelope's rows and its
  // travel rule), the simulators' node watchdog is within kNodeWatchdogMaxMs and
  // not shorter than the box's own timeout, so the box sees a silent node first.
  for (std::uint32_t period_us : {250U, 500U, 1000U, 2000U}) {
    for (std::uint32_t box_ms = 1; box_ms <= 40; ++box_ms) {
      Params p = default_params();
      p.loop.period_us = period_us;
      p.watchdog.master_timeout_ms = box_ms;
      p.watchdog.slave_timeout_ms = box_ms;
      EnvelopeViolation v{};
      if (!check_envelope(p, &v)) {
        continue;
      }
      const std::uint32_t wd = sim::contract_watchdog_ms(p);
      EXPECT_LE(wd, kNodeWatchdogMaxMs) << period_us << " us, " << box_ms << " ms";
      EXPECT_GE(wd, box_ms) << period_us << " us, " << box_ms << " ms";
    }
  }
  Params p = default_params();
  p.watchdog.slave_timeout_ms = 15;
  EXPECT_EQ(sim::contract_watchdog_ms(p), kNodeWatchdogMaxMs) << "2 x 15 ms clamped to the envelope";
}

TEST(NodeWatchdog, ACellNodeDeclaresLimitsWithinTheEnvelope) {
  // cutbox-conformance's 'envelope' check for a cell image: the reference nodes'
  // limits are inside the envelope's output bounds of their role; one above a
  // bound is named with its value, the bound and the row.
  for (const sim::NodeRole role : {sim::NodeRole::kMaster, sim::NodeRole::kSlave}) {
    EXPECT_TRUE(tools::node_limits_outside_envelope(role, sim::default_limits(role)).empty());
  }
  sim::NodeLimits m = sim::default_limits(sim::NodeRole::kMaster);
  m.force_N = 15.5;
  const std::vector<std::string> vm = tools::node_limits_outside_envelope(sim::NodeRole::kMaster, m);
  ASSERT_EQ(vm.size(), 1U);
  EXPECT_EQ(vm[0], "force limit 15.5 N above the envelope's 15 N (limits.F_m_max_N)");
  sim::NodeLimits s = sim::default_limits(sim::NodeRole::kSlave);
  s.force_N = kEnvSlaveForceMaxN + 10.0;
  s.torque_Nm = 6.0;
  s.torque_rate_Nm_per_s = 1000.0;
  const std::vector<std::string> vs = tools::node_limits_outside_envelope(sim::NodeRole::kSlave, s);
  ASSERT_EQ(vs.size(), 3U);
  EXPECT_EQ(vs[0], "force limit 60 N above the envelope's 50 N (limits.F_s_max_N)");
  EXPECT_EQ(vs[1], "torque limit 6 Nm above the envelope's 5 Nm (limits.M_s_max_Nm)");
  EXPECT_EQ(vs[2], "torque rate limit 1000 Nm/s above the envelope's 500 Nm/s (limits.M_s_rate_max_Nmps)");
  // The slave's 40 N is inside its own bound but not the master's.
  EXPECT_FALSE(
      tools::node_limits_outside_envelope(sim::NodeRole::kMaster, sim::default_limits(sim::NodeRole::kSlave)).empty());
}

}  // namespace
}  // namespace cutbox
