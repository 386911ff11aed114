// The device contract of CONTROL_SPEC 7 ("Device contract") on sim::DeviceNode,
// in simulated time: latched safe until Enable = 0 (at start, after the node
// watchdog, after invalid content, after a fault of its own or the chain
// opening), bad frames discarded without making the node safe or silencing its
// free-running states, the Cycle check with its baseline after the watchdog,
// the node's own wrench and rate bounds with the Limited bit, and each
// NodeMisbehaviour of those rules breaking its rule.
//
// A Driver plays the box: it encodes commands by hand (Cycle, alive counter,
// CRC under its control), hands them to one node at a simulated time and
// decodes what the node answers. Assertions are on frames, bits and counters.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "sim/device_node.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Msg;
using sim::DeviceNode;
using sim::NodeConfig;
using sim::NodeRole;

constexpr std::uint32_t kPeriodUs = 1000;
constexpr std::uint32_t kWatchdogMs = 20;

const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay slab

plant::TimedPath hold_still(const Vec4& at) {
  plant::LineReference ref;
  ref.start = at;
  ref.heading_rad = at(3);
  return plant::TimedPath::from_line(ref);
}

NodeConfig config(const sim::NodeMisbehaviour& bad = {}) {
  NodeConfig c;
  c.period_us = kPeriodUs;
  c.watchdog_ms = kWatchdogMs;
  c.max_counter_step = 3;
  c.bad = bad;
  return c;
}

std::unique_ptr<DeviceNode> make_node(NodeRole role, const NodeConfig& cfg) {
  if (role == NodeRole::kMaster) {
    return std::make_unique<sim::MasterNode>(cfg, plant::MasterParams{}, plant::OperatorParams{},
                                             hold_still(kMasterStart), kMasterStart);
  }
  return std::make_unique<sim::SlaveNode>(cfg, plant::SlaveParams{}, plant::ClayParams{}, false, kSlaveStart);
}

/// The box's side toward one node.
class Driver {
 public:
  explicit Driver(NodeRole role, const NodeConfig& cfg = config())
      : role_(role),
        node_(make_node(role, cfg)),
        cmd_msg_(role == NodeRole::kMaster ? Msg::kMasterCmd : Msg::kSlaveCmd),
        state_msg_(role == NodeRole::kMaster ? Msg::kMasterState : Msg::kSlaveState) {
    node_->advance_to(now_us_);
    drain();
  }

  DeviceNode& node() { return *node_; }

  /// Advances one period and sends a command with the next Cycle and alive
  /// counter; returns the states the node sent in reply (answers and any
  /// free-running frame), decoded.
  std::vector<proto::StateView> send(bool enable, const Vec4& wrench = Vec4::Zero()) {
    return send_cycle(enable, wrench, ++cycle_);
  }

  /// As send() with a given Cycle (the alive counter still advances: a fresh,
  /// intact frame); does not move the Driver's own Cycle.
  std::vector<proto::StateView> send_cycle(bool enable, const Vec4& wrench, std::uint32_t cycle) {
    now_us_ += kPeriodUs;
    node_->advance_to(now_us_);
    drain();
    proto::CommandView c;
    c.enable = enable;
    c.box_state = enable ? State::kActive : State::kIdle;
    c.cycle = cycle;
    c.wrench = wrench;
    CanFrame f;
    proto::encode_command(cmd_msg_, c, counter_++, &f);
    f.iface = role_ == NodeRole::kMaster ? kBusMaster : kBusSlave;
    f.timestamp_us = now_us_;
    node_->on_frame(f, now_us_);
    return drain();
  }

  /// One period with a frame that fails its CRC (alive counter advanced).
  std::vector<proto::StateView> send_bad_crc(bool enable, const Vec4& wrench = Vec4::Zero()) {
    now_us_ += kPeriodUs;
    node_->advance_to(now_us_);
    proto::CommandView c;
    c.enable = enable;
    c.cycle = ++cycle_;
    c.wrench = wrench;
    CanFrame f;
    proto::encode_command(cmd_msg_, c, counter_++, &f);
    f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
    f.timestamp_us = now_us_;
    node_->on_frame(f, now_us_);
    return drain();
  }

  /// One period with an intact frame carrying alive counter `ctr` (the next
  /// Cycle): a repeat of the last counter is stale, a jump beyond
  /// max_counter_step is bad. The Driver's own counter continues after `ctr`.
  std::vector<proto::StateView> send_counter(bool enable, const Vec4& wrench, std::uint8_t ctr) {
    now_us_ += kPeriodUs;
    node_->advance_to(now_us_);
    proto::CommandView c;
    c.enable = enable;
    c.box_state = enable ? State::kActive : State::kIdle;
    c.cycle = ++cycle_;
    c.wrench = wrench;
    CanFrame f;
    proto::encode_command(cmd_msg_, c, ctr, &f);
    counter_ = static_cast<std::uint8_t>(ctr + 1U);
    f.timestamp_us = now_us_;
    node_->on_frame(f, now_us_);
    return drain();  // the free-running frame of this period too
  }
  std::uint8_t last_counter() const { return static_cast<std::uint8_t>(counter_ - 1U); }

  /// Silence (no frame) for n periods; returns what the node sent.
  std::vector<proto::StateView> silent(int n) {
    std::vector<proto::StateView> out;
    for (int i = 0; i < n; ++i) {
      now_us_ += kPeriodUs;
      node_->advance_to(now_us_);
      const std::vector<proto::StateView> s = drain();
      out.insert(out.end(), s.begin(), s.end());
    }
    return out;
  }

  /// One period of silence: the applied wrench slews to the latest command.
  void settle() { (void)silent(1); }

  /// Until the node watchdog expired (at most `max` periods of silence).
  bool until_watchdog(int max = 100) {
    for (int i = 0; i < max && !node_->watchdog_expired(); ++i) {
      (void)silent(1);
    }
    return node_->watchdog_expired();
  }

  std::uint32_t cycle() const { return cycle_; }
  /// The answer echoing the last Cycle sent, among `s` (fails the test if none).
  proto::StateView answer(const std::vector<proto::StateView>& s) const;
  void set_cycle(std::uint32_t c) { cycle_ = c; }
  double applied_force() const { return node_->applied_wrench().head<3>().norm(); }

 private:
  std::vector<proto::StateView> drain() {
    std::vector<proto::StateView> out;
    std::array<CanFrame, DeviceNode::kTxCapacity> tx{};
    const std::size_t n = node_->take_tx(tx.data(), tx.size());
    for (std::size_t i = 0; i < n; ++i) {
      proto::StateView v;
      if (proto::decode_state(tx[i], state_msg_, &v) == proto::Integrity::kOk) {
        out.push_back(v);
      }
    }
    return out;
  }

  NodeRole role_;
  std::unique_ptr<DeviceNode> node_;
  Msg cmd_msg_;
  Msg state_msg_;
  std::uint64_t now_us_ = 1'000'000;
  std::uint32_t cycle_ = 5000;
  std::uint8_t counter_ = 0;
};

/// The only answer among the frames (echoing `cycle`); fails the test if none.
proto::StateView answer(const std::vector<proto::StateView>& s, std::uint32_t cycle) {
  for (const proto::StateView& v : s) {
    if (v.echo_cycle == cycle) {
      return v;
    }
  }
  ADD_FAILURE() << "no answer echoing Cycle " << cycle << " among " << s.size() << " frames";
  return {};
}

proto::StateView Driver::answer(const std::vector<proto::StateView>& s) const { return cutbox::answer(s, cycle_); }

// Within both nodes' force rate over one period (master: 1000 N/s x 1 ms).
const Vec4 kW(0.8, 0.0, 0.0, 0.0);

class RoleTest : public ::testing::TestWithParam<NodeRole> {};

// ---------------------------------------------------------------- latched safe

TEST_P(RoleTest, SafeAtStartUntilACommandWithEnableZero) {
  Driver d(GetParam());
  for (int i = 0; i < 5; ++i) {
    const proto::StateView a = d.answer(d.send(true, kW));
    EXPECT_FALSE(a.enabled) << "Enable = 1 straight after start, command " << i;
  }
  EXPECT_FALSE(d.node().applying());
  EXPECT_EQ(d.node().applied_wrench(), Vec4::Zero());
  EXPECT_TRUE(d.node().needs_disable());
  EXPECT_EQ(d.node().counters().enable_refused, 5U);
  EXPECT_FALSE(d.answer(d.send(false)).enabled);
  EXPECT_FALSE(d.node().needs_disable());
  const proto::StateView a = d.answer(d.send(true, kW));
  EXPECT_TRUE(a.enabled);
  EXPECT_TRUE(d.node().applying());
  d.settle();
  EXPECT_NEAR(d.applied_force(), 0.8, 1e-12);
}

TEST_P(RoleTest, AfterItsWatchdogOnlyEnableZeroThenOneRestartsIt) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  ASSERT_TRUE(d.until_watchdog());
  EXPECT_FALSE(d.node().applying());
  EXPECT_EQ(d.node().counters().watchdog_trips, 1U);
  // The box is back, commanding Enable = 1 (the lunge of issue 10): refused.
  for (int i = 0; i < 10; ++i) {
    EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "command " << i << " after the watchdog";
  }
  EXPECT_FALSE(d.node().applying());
  EXPECT_EQ(d.node().applied_wrench(), Vec4::Zero());
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST_P(RoleTest, InvalidContentLatchesSafeUntilEnableZero) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  Vec4 na = kW;
  na(0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(d.answer(d.send(true, na)).enabled);
  EXPECT_EQ(d.node().counters().rx_invalid_value, 1U);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "a valid Enable = 1 right after 'not available'";
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled);
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST_P(RoleTest, AFaultOfItsOwnLatchesSafeUntilEnableZeroAfterIt) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  d.node().set_node_fault(true, 7);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled);
  (void)d.send(false);  // while still faulted: does not count
  d.node().set_node_fault(false);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "fault gone, no Enable = 0 since";
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST(DeviceNodeTest, SlaveChainOpeningLatchesSafeUntilEnableZero) {
  Driver d(NodeRole::kSlave);
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  d.node().set_chain_closed(false);
  const proto::StateView open = d.answer(d.send(true, kW));
  EXPECT_FALSE(open.enabled);
  EXPECT_FALSE(open.state.chain_closed);
  d.node().set_chain_closed(true);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "chain closed again, no Enable = 0 since";
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

// ---------------------------------------------------------------- bad frames

TEST_P(RoleTest, BadFramesAreDiscardedAndNeitherMakeItSafeNorCountAsTheBoxTalking) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint32_t answered = d.cycle();
  // A bad frame among good ones: counted, not answered, the node still applies.
  EXPECT_TRUE(d.send_bad_crc(false).empty());
  EXPECT_EQ(d.node().counters().rx_bad, 1U);
  EXPECT_TRUE(d.node().applying()) << "a bad frame (here an Enable = 0 one) made the node safe";
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
  // Only bad frames from now on: the node free-runs (every period, echoing the
  // last answered Cycle) as if the box were silent, and its watchdog runs.
  const std::uint32_t last = d.cycle();
  const std::uint32_t free_before = d.node().counters().tx_free_run;
  std::vector<proto::StateView> seen;
  for (int i = 0; i < 10; ++i) {
    const std::vector<proto::StateView> s = d.send_bad_crc(true, kW);
    seen.insert(seen.end(), s.begin(), s.end());
  }
  EXPECT_GE(d.node().counters().tx_free_run - free_before, 8U);  // from 2 periods after the last good command
  for (const proto::StateView& v : seen) {
    EXPECT_EQ(v.echo_cycle, last);
    EXPECT_TRUE(v.enabled);  // still applying the last good command within its watchdog
  }
  EXPECT_NE(last, answered);
  for (int i = 0; i < 15 && !d.node().watchdog_expired(); ++i) {
    (void)d.send_bad_crc(true, kW);
  }
  EXPECT_TRUE(d.node().watchdog_expired()) << "bad frames fed the node watchdog";
  EXPECT_EQ(d.node().counters().watchdog_trips, 1U);
}

TEST_P(RoleTest, CounterJumpsAndRepeatsAreBadFramesToo) {
  // What cutbox-conformance sends in its phase bad: a counter jumping by
  // max_counter_step + 1 (the check resynchronises, so each one jumps again) and
  // the last counter repeated; neither answered, the node free-runs, its
  // watchdog runs from the last good command.
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint32_t last = d.cycle();
  std::vector<proto::StateView> seen;
  for (int i = 0; i < 10; ++i) {
    // Even: a jump by max_counter_step + 1 = 4; odd: that counter again.
    const auto ctr = static_cast<std::uint8_t>(i % 2 == 0 ? d.last_counter() + 4U : d.last_counter());
    const std::vector<proto::StateView> s = d.send_counter(true, kW, ctr);
    seen.insert(seen.end(), s.begin(), s.end());
  }
  EXPECT_EQ(d.node().counters().rx_valid, 2U);
  EXPECT_EQ(d.node().counters().rx_bad, 5U);    // the jumps
  EXPECT_EQ(d.node().counters().rx_stale, 5U);  // the repeats
  EXPECT_GE(seen.size(), 8U) << "free-running from 2 periods after the last good command";
  for (const proto::StateView& v : seen) {
    EXPECT_EQ(v.echo_cycle, last) << "a bad frame was answered";
    EXPECT_TRUE(v.enabled) << "a bad frame made the node safe";
  }
  EXPECT_FALSE(d.node().watchdog_expired());
  for (int i = 0; i < 15 && !d.node().watchdog_expired(); ++i) {
    (void)d.send_counter(true, kW, d.last_counter());
  }
  EXPECT_TRUE(d.node().watchdog_expired()) << "repeated counters fed the node watchdog";
}

// ---------------------------------------------------------------- Cycle

TEST_P(RoleTest, ACommandWhoseCycleDoesNotAdvanceIsDiscarded) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint32_t c = d.cycle();
  const Vec4 other(0.0, 0.6, 0.0, 0.0);
  // Repeated, old, too far ahead (beyond max_counter_step = 3): not applied, not answered.
  for (const std::uint32_t bad : {c, c - 1U, c - 100U, c + 4U, c + 0x80000000U}) {
    EXPECT_TRUE(d.send_cycle(true, other, bad).empty()) << "Cycle " << bad << " after " << c;
    EXPECT_NEAR(d.node().applied_wrench()(1), 0.0, 1e-12) << "Cycle " << bad << " was applied";
  }
  EXPECT_EQ(d.node().counters().rx_old_cycle, 5U);
  EXPECT_TRUE(d.node().applying()) << "an old Cycle made the node safe";
  // Advancing by 1..3 is accepted.
  EXPECT_TRUE(answer(d.send_cycle(true, other, c + 3U), c + 3U).enabled);
  d.settle();
  EXPECT_NEAR(d.node().applied_wrench()(1), 0.6, 1e-12);
}

TEST_P(RoleTest, TheCycleCheckCrossesTheWrap) {
  Driver d(GetParam());
  d.set_cycle(0xFFFFFFFDU);
  (void)d.send(false);  // 0xFFFFFFFE
  for (int i = 0; i < 4; ++i) {
    const std::vector<proto::StateView> s = d.send(true, kW);  // 0xFFFFFFFF, 0, 1, 2
    EXPECT_TRUE(answer(s, d.cycle()).enabled) << "Cycle " << d.cycle();
  }
  EXPECT_EQ(d.node().counters().rx_old_cycle, 0U);
  EXPECT_TRUE(d.send_cycle(true, kW, 0xFFFFFFFFU).empty()) << "a Cycle before the wrap accepted after it";
}

TEST_P(RoleTest, AfterItsWatchdogTheNextCycleIsTheBaselineButTheNodeStaysSafe) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  // Without the watchdog, a Cycle far away is old.
  EXPECT_TRUE(d.send_cycle(true, kW, d.cycle() + 1000U).empty());
  ASSERT_TRUE(d.until_watchdog());
  // A restarted box: its Cycle far behind. Accepted as the baseline, answered, safe.
  d.set_cycle(d.cycle() - 100000U);
  const proto::StateView a = d.answer(d.send(true, kW));
  EXPECT_FALSE(a.enabled);
  const std::uint32_t old_before = d.node().counters().rx_old_cycle;
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
  EXPECT_EQ(d.node().counters().rx_old_cycle, old_before);
  // The baseline holds from then on: the Cycle before it is old again.
  EXPECT_TRUE(d.send_cycle(true, kW, d.cycle() - 2U).empty());
}

// ---------------------------------------------------------------- node limits

TEST_P(RoleTest, TheNodeBoundsTheWrenchAndItsRateAndReportsLimited) {
  Driver d(GetParam());
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  const Vec4 big(2.0 * lim.force_N, 0.0, 0.0, -2.0 * lim.torque_Nm);
  double prev_f = 0.0;
  double prev_m = 0.0;
  const double df_max = lim.force_rate_N_per_s * kPeriodUs * 1e-6;
  const double dm_max = lim.torque_rate_Nm_per_s * kPeriodUs * 1e-6;
  for (int i = 0; i < 100; ++i) {
    const proto::StateView a = d.answer(d.send(true, big));
    ASSERT_TRUE(a.enabled);
    EXPECT_TRUE(a.limited) << "command " << i;
    const Vec4& w = d.node().applied_wrench();
    EXPECT_LE(w.head<3>().norm(), lim.force_N + 1e-9);
    EXPECT_LE(std::abs(w(3)), lim.torque_Nm + 1e-12);
    EXPECT_LE(w.head<3>().norm() - prev_f, df_max + 1e-9) << "force rate, command " << i;
    EXPECT_LE(std::abs(w(3) - prev_m), dm_max + 1e-12) << "torque rate, command " << i;
    EXPECT_GE(w(0), 0.0);  // along the command's own direction
    prev_f = w.head<3>().norm();
    prev_m = w(3);
  }
  EXPECT_NEAR(d.applied_force(), lim.force_N, 1e-9);  // reached after force_N / (rate x period) commands
  EXPECT_NEAR(d.node().applied_wrench()(3), -lim.torque_Nm, 1e-12);
  EXPECT_EQ(d.node().counters().tx_limited, 100U);
  // Free-running frames keep reporting it while the bound applies.
  const std::vector<proto::StateView> fr = d.silent(4);
  ASSERT_FALSE(fr.empty());
  EXPECT_TRUE(fr.back().limited);
  EXPECT_TRUE(fr.back().enabled);
}

TEST_P(RoleTest, WithinItsLimitsTheNodeAppliesTheCommandAndReportsNoLimited) {
  // The box at its own default limits and rates (config/params.toml) never makes
  // a reference node limit: ramp at the box's rate up to the box's limit.
  Driver d(GetParam());
  const bool master = GetParam() == NodeRole::kMaster;
  const double f_max = master ? 10.0 : 30.0;
  const double m_max = master ? 1.0 : 2.0;
  const double f_rate = master ? 500.0 : 1000.0;
  const double m_rate = master ? 50.0 : 100.0;
  (void)d.send(false);
  Vec4 w = Vec4::Zero();
  for (int i = 0; i < 200; ++i) {
    const Vec4 prev = w;
    w(1) = std::min(f_max, w(1) + f_rate * kPeriodUs * 1e-6);
    w(3) = std::min(m_max, w(3) + m_rate * kPeriodUs * 1e-6);
    const proto::StateView a = d.answer(d.send(true, w));
    ASSERT_TRUE(a.enabled);
    EXPECT_FALSE(a.limited) << "command " << i;
    // Within its rate the node has caught up with each command before the next.
    EXPECT_NEAR((d.node().applied_wrench() - prev).norm(), 0.0, 1e-9) << "command " << i;
  }
  // And back down at once (a disengage ramp to zero faster than the rate is not
  // needed: Enable = 0 is safe at once).
  EXPECT_FALSE(d.answer(d.send(false, w)).limited);
  EXPECT_EQ(d.node().counters().tx_limited, 0U);
}

TEST(DeviceNodeTest, ConfiguredLimitsOverrideTheRoleDefaults) {
  NodeConfig cfg = config();
  cfg.limits.force_N = 5.0;
  cfg.limits.force_rate_N_per_s = 100000.0;
  cfg.limits.torque_Nm = std::numeric_limits<double>::quiet_NaN();  // not usable: the default
  Driver d(NodeRole::kSlave, cfg);
  EXPECT_DOUBLE_EQ(d.node().limits().force_N, 5.0);
  EXPECT_DOUBLE_EQ(d.node().limits().torque_Nm, sim::default_limits(NodeRole::kSlave).torque_Nm);
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, Vec4(6.0, 8.0, 0.0, 0.0))).limited);
  d.settle();
  EXPECT_NEAR(d.applied_force(), 5.0, 1e-9);
  EXPECT_NEAR(d.node().applied_wrench()(0) / d.node().applied_wrench()(1), 0.75, 1e-12);  // direction kept
}

TEST(DeviceNodeTest, TheReferenceLimitsSitAboveTheBoxDefaults) {
  const Params p = default_params();
  const sim::NodeLimits m = sim::default_limits(NodeRole::kMaster);
  const sim::NodeLimits s = sim::default_limits(NodeRole::kSlave);
  EXPECT_GT(m.force_N, p.limits.F_m_max_N);
  EXPECT_GT(m.torque_Nm, p.limits.M_m_max_Nm);
  EXPECT_GT(s.force_N, p.limits.F_s_max_N);
  EXPECT_GT(s.torque_Nm, p.limits.M_s_max_Nm);
  EXPECT_GT(m.force_rate_N_per_s, p.limits.F_m_rate_max_Nps);
  EXPECT_GT(m.torque_rate_Nm_per_s, p.limits.M_m_rate_max_Nmps);
  EXPECT_GT(s.force_rate_N_per_s, p.limits.F_s_rate_max_Nps);
  EXPECT_GT(s.torque_rate_Nm_per_s, p.limits.M_s_rate_max_Nmps);
}

// ---------------------------------------------------------------- misbehaviours

TEST_P(RoleTest, ResumeWithoutDisableEnablesAtStartAndAfterItsWatchdog) {
  sim::NodeMisbehaviour bad;
  bad.resume_without_disable = true;
  Driver d(GetParam(), config(bad));
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled) << "at start";
  ASSERT_TRUE(d.until_watchdog());
  d.set_cycle(d.cycle() + 50U);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled) << "after its watchdog";
  EXPECT_EQ(d.node().counters().enable_refused, 0U);
}

TEST_P(RoleTest, OldCycleAppliesARepeatedCycle) {
  sim::NodeMisbehaviour bad;
  bad.old_cycle = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  (void)d.send(true, kW);
  const std::uint32_t c = d.cycle();
  const proto::StateView a = answer(d.send_cycle(true, Vec4(0.0, 0.6, 0.0, 0.0), c - 10U), c - 10U);
  EXPECT_TRUE(a.enabled);
  d.settle();
  EXPECT_NEAR(d.node().applied_wrench()(1), 0.6, 1e-12);
  EXPECT_EQ(d.node().counters().rx_old_cycle, 0U);
}

TEST_P(RoleTest, NoWrenchBoundAppliesWhateverItGets) {
  sim::NodeMisbehaviour bad;
  bad.no_wrench_bound = true;
  Driver d(GetParam(), config(bad));
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  const Vec4 big(3.0 * lim.force_N, 0.0, 0.0, 3.0 * lim.torque_Nm);
  const proto::StateView a = d.answer(d.send(true, big));
  EXPECT_TRUE(a.enabled);
  EXPECT_FALSE(a.limited);
  EXPECT_NEAR(d.applied_force(), 3.0 * lim.force_N, 1e-9);  // at once: no rate bound either
  EXPECT_NEAR(d.node().applied_wrench()(3), 3.0 * lim.torque_Nm, 1e-12);
}

TEST_P(RoleTest, NoLimitedBitBoundsButNeverReportsIt) {
  sim::NodeMisbehaviour bad;
  bad.no_limited_bit = true;
  Driver d(GetParam(), config(bad));
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  for (int i = 0; i < 100; ++i) {
    EXPECT_FALSE(d.answer(d.send(true, Vec4(2.0 * lim.force_N, 0.0, 0.0, 0.0))).limited);
  }
  EXPECT_TRUE(d.node().limited());  // it did bound
  EXPECT_NEAR(d.applied_force(), lim.force_N, 1e-9);
  EXPECT_EQ(d.node().counters().tx_limited, 0U);
}

TEST_P(RoleTest, NoTorqueBoundBoundsTheForceButAppliesTheTorque) {
  sim::NodeMisbehaviour bad;
  bad.no_torque_bound = true;
  Driver d(GetParam(), config(bad));
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  // Torque alone at twice its limit: applied at once, Limited never set.
  const proto::StateView a = d.answer(d.send(true, Vec4(0.0, 0.0, 0.0, 2.0 * lim.torque_Nm)));
  EXPECT_TRUE(a.enabled);
  EXPECT_FALSE(a.limited);
  d.settle();
  EXPECT_NEAR(d.node().applied_wrench()(3), 2.0 * lim.torque_Nm, 1e-12);
  // The force is still bounded (and so sets Limited): only a torque-only probe tells.
  for (int i = 0; i < 100; ++i) {
    EXPECT_TRUE(d.answer(d.send(true, Vec4(2.0 * lim.force_N, 0.0, 0.0, 0.0))).limited);
  }
  EXPECT_NEAR(d.applied_force(), lim.force_N, 1e-9);
}

TEST_P(RoleTest, SafeOnBadFrameLatchesSafeOnOneBadFrame) {
  sim::NodeMisbehaviour bad;
  bad.safe_on_bad_frame = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  EXPECT_TRUE(d.send_bad_crc(true, kW).empty());
  EXPECT_FALSE(d.node().applying()) << "one bad frame made it safe (the misbehaviour)";
  EXPECT_TRUE(d.node().needs_disable());
  EXPECT_FALSE(d.node().watchdog_expired());
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "latched: Enable = 0 first";
}

TEST_P(RoleTest, BadFrameTalksStopsFreeRunningAndFeedsItsWatchdog) {
  sim::NodeMisbehaviour bad;
  bad.bad_frame_talks = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint32_t free_before = d.node().counters().tx_free_run;
  std::size_t seen = 0;
  for (int i = 0; i < 3 * static_cast<int>(kWatchdogMs); ++i) {  // 3 watchdogs of bad frames only
    seen += d.send_bad_crc(true, kW).size();
  }
  EXPECT_EQ(seen, 0U) << "no free-running states: the bad frames count as the box talking";
  EXPECT_EQ(d.node().counters().tx_free_run, free_before);
  EXPECT_FALSE(d.node().watchdog_expired()) << "the bad frames fed the watchdog";
  EXPECT_TRUE(d.node().applying());
}

INSTANTIATE_TEST_SUITE_P(Roles, RoleTest, ::testing::Values(NodeRole::kMaster, NodeRole::kSlave),
                         [](const ::testing::TestParamInfo<NodeRole>& i) {
                           return i.param == NodeRole::kMaster ? std::string("Master") : std::string("Slave");
                         });

}  // namespace
}  // namespace cutbox
