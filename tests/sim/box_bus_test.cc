// Box + MasterNode + SlaveNode exchanging CAN FD frames in memory, in
// simulated time: the box-triggered exchange of protocol.h end to end.
//
// Timing of the in-memory bus: each box cycle k at t_k = k x period, the nodes
// first advance to t_k and hand over what they sent since (answers to cycle
// k-1's commands, free-running states), the box steps on those, and its frames
// reach the nodes at once (at t_k), which answer at t_k; so the box reads in
// cycle k the states sampled at cycle k-1's command (age 1 cycle).
// Assertions are in box cycles, from BOX_STATUS Cycle / FaultCycle.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "cutbox/box.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "sim/bench.h"
#include "sim/device_node.h"
#include "sim/node_contract.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Msg;
using sim::MasterNode;
using sim::node_contract;
using sim::NodeConfig;
using sim::SlaveNode;

const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay slab

/// The box's end of one node's link, for tests that drive a node by hand (the
/// handshake of CONTROL_SPEC 7 "Authentication", as Box does it).
struct BoxEnd {
  KeyRing ring{test_key_store()};
  std::uint64_t session = 0x5E55E55E;
  auth::Link link = auth::Link::kMaster;
  std::uint8_t counter = 0;

  explicit BoxEnd(const sim::DeviceNode& n)
      : link(n.role() == sim::NodeRole::kMaster ? auth::Link::kMaster : auth::Link::kSlave) {}
  Msg cmd() const { return link == auth::Link::kMaster ? Msg::kMasterCmd : Msg::kSlaveCmd; }

  /// Answers the node's queued KEY_HELLO with a sealed KEY_SESSION at t_us and
  /// keys itself; the node's other queued frames are dropped. False when the
  /// node sent no KEY_HELLO or did not adopt.
  bool key(sim::DeviceNode& n, std::uint64_t t_us) {
    std::array<CanFrame, sim::DeviceNode::kTxCapacity> out{};
    const std::size_t k = n.take_tx(out.data(), out.size());
    for (std::size_t i = 0; i < k; ++i) {
      proto::KeyHelloView h;
      if (proto::decode_key_hello(out[i], &h) != proto::Integrity::kOk) continue;
      proto::KeySessionView ks;
      ks.link = h.link;
      ks.key_id = h.key_id;
      ks.nonce = h.nonce;
      ks.session = session;
      CanFrame f;
      proto::encode_key_session(ks, 0, &f);
      auth::seal(ring.provider(), auth::slot_long_term(link), Msg::kKeySession, h.nonce, &f);
      n.on_frame(f, t_us);
      auth::install_session_key(ring.provider(), auth::slot_long_term(link), auth::slot_session(link), link, session,
                                h.nonce, true);
      return n.keyed();
    }
    return false;
  }
  /// A command sealed under the link's session key (freshness = its Cycle).
  CanFrame command(const proto::CommandView& c) {
    CanFrame f;
    proto::encode_command(cmd(), c, counter++, &f);
    auth::seal(ring.provider(), auth::slot_session(link), cmd(), c.cycle, &f);
    return f;
  }
};

plant::TimedPath hold_still(const Vec4& at) {
  plant::LineReference ref;
  ref.start = at;
  ref.heading_rad = at(3);
  return plant::TimedPath::from_line(ref);  // zero length: a stationary hand
}

// The in-memory bus is a simulator: like the vcan harness, it runs the box as
// the daemon's --emulator does whenever the image is an emulator image (a test
// that needs values outside the cell envelope says so with image.target).
BoxConfig box_config(const Params& p) {
  BoxConfig c;
  c.emulator = p.image.target == kImageTargetEmulator;
  return c;
}

/// The rig (host_tools/sim/bench.h) with what these tests read of it: every
/// command and status the box sent, what reached each node, what the nodes
/// sent while the box was frozen.
class BusSim {
 public:
  explicit BusSim(const Params& p = default_params(), const NodeConfig* master_cfg = nullptr,
                  const NodeConfig* slave_cfg = nullptr)
      : bench_(setup(p, master_cfg, slave_cfg)),
        box(bench_.box),
        master(bench_.master),
        slave(bench_.slave),
        now_us(bench_.now_us) {
    bench_.from_node = [this](sim::NodeRole role, const CanFrame& f) { sent(role, f); };
    bench_.extra = [this](std::vector<CanFrame>& out) {
      out.insert(out.end(), inject.begin(), inject.end());
      inject.clear();
    };
    bench_.from_box = [this](const CanFrame& f) { from_box(f); };
    bench_.to_node = [this](CanFrame& f) { return to_node(f); };
  }

  /// One box cycle (or, with the box frozen, one period of the nodes alone).
  void cycle() {
    bench_.master_on = master_on;
    bench_.slave_on = slave_on;
    bench_.box_on = box_on;
    bench_.tick();
  }

  void run(int cycles) {
    for (int i = 0; i < cycles; ++i) {
      cycle();
    }
  }

  template <typename Pred>
  bool run_until(Pred pred, int max_cycles) {
    for (int i = 0; i < max_cycles; ++i) {
      cycle();
      if (pred()) {
        return true;
      }
    }
    return false;
  }

  bool run_until_state(State s, int max_cycles) {
    return run_until([&] { return status.state == s; }, max_cycles);
  }

  /// An OPERATOR_CMD from the console (on the master bus), a new Seq.
  void request(RequestKind kind, Mode mode = Mode::kNone) {
    bench_.send_request(bench_.next_request(kind, mode), kBusMaster);
  }

  /// Runs until a BOX_STATUS sent after this call arrives (it goes out at
  /// 100 Hz and on state changes, so `status` may be up to 10 cycles old).
  /// A page-0 frame: page 1 (every 10th) does not carry the supervisor's fields.
  void fresh_status() {
    const std::size_t before = statuses.size();
    for (int i = 0; i < 40 && (statuses.size() == before || statuses.back().page != 0); ++i) {
      cycle();
    }
  }

  bool engage(Mode mode) {
    request(RequestKind::kEngage, mode);
    return run_until_state(State::kActive, 3000);
  }

 private:
  sim::Bench bench_;  // first: the references below are into it

 public:
  Box& box;
  MasterNode& master;
  SlaveNode& slave;
  bool master_on = true;
  bool slave_on = true;
  bool box_on = true;
  bool slave_cmd_lost = false;  ///< SLAVE_CMD lost in flight: the slave's frames keep coming
  /// Every frame the box received from the master, as sent (for replay tests).
  std::vector<CanFrame> master_sent;
  std::uint64_t& now_us;  // the rig's clock (starts at 1 s, not 0)
  /// Frames injected on the bus this cycle (an attacker, a replay).
  std::vector<CanFrame> inject;

  proto::StatusView status;  ///< the newest BOX_STATUS (master bus)
  std::vector<proto::StatusView> statuses;
  std::vector<proto::CommandView> master_cmds;  ///< every MASTER_CMD the box sent
  std::vector<proto::CommandView> slave_cmds;
  std::uint32_t master_last_cycle = 0;  ///< Cycle of the last command the master received
  std::uint32_t slave_last_cycle = 0;
  std::vector<proto::StateView> master_free_run;  ///< master states sent while the box was frozen
  std::vector<proto::StateView> slave_free_run;

 private:
  // In-memory bus as a simulator: like the vcan harness, it runs the box as
  // the daemon's --emulator does whenever the image is an emulator image.
  static sim::BenchSetup setup(const Params& p, const NodeConfig* master_cfg, const NodeConfig* slave_cfg) {
    sim::BenchSetup s;
    s.params = p;
    s.box = box_config(p);
    if (master_cfg != nullptr) {
      s.master_node = *master_cfg;
    }
    if (slave_cfg != nullptr) {
      s.slave_node = *slave_cfg;
    }
    s.path = hold_still(kMasterStart);
    s.master_start = kMasterStart;
    s.slave_start = kSlaveStart;
    s.record = false;
    return s;
  }

  /// A frame a node sent (it goes on the bus).
  void sent(sim::NodeRole role, const CanFrame& f) {
    const bool from_master = role == sim::NodeRole::kMaster;
    if (!box_on) {
      proto::StateView v;
      const Msg m = from_master ? Msg::kMasterState : Msg::kSlaveState;
      if (proto::decode_state(f, m, &v) == proto::Integrity::kOk) {
        (from_master ? master_free_run : slave_free_run).push_back(v);
      }
    }
    if (from_master) {
      master_sent.push_back(f);
    }
  }

  void from_box(const CanFrame& f) {
    proto::CommandView c;
    if (proto::decode_command(f, Msg::kMasterCmd, &c) == proto::Integrity::kOk) {
      master_cmds.push_back(c);
    } else if (proto::decode_command(f, Msg::kSlaveCmd, &c) == proto::Integrity::kOk) {
      slave_cmds.push_back(c);
    }
    proto::StatusView s = status;  // a page-1 frame leaves the page-0 fields as they were
    if (f.iface == kBusMaster && proto::decode_status(f, &s) == proto::Integrity::kOk) {
      status = s;
      statuses.push_back(s);
    }
  }

  /// A frame of the box reaching a node that is on; false: lost in flight.
  bool to_node(const CanFrame& f) {
    if (f.iface == kBusSlave && slave_cmd_lost && f.id == proto::kIdSlaveCmd) {
      return false;
    }
    proto::CommandView c;
    if (f.id == proto::kIdMasterCmd && proto::decode_command(f, Msg::kMasterCmd, &c) == proto::Integrity::kOk) {
      master_last_cycle = c.cycle;
    } else if (f.id == proto::kIdSlaveCmd && proto::decode_command(f, Msg::kSlaveCmd, &c) == proto::Integrity::kOk) {
      slave_last_cycle = c.cycle;
    }
    return true;
  }
};

std::uint32_t timeout_cycles(std::uint32_t timeout_ms, const Params& p) {
  return timeout_ms * 1000U / p.loop.period_us;
}

// ----------------------------------------------------------------- engage, disengage, reset

class EachMode : public ::testing::TestWithParam<Mode> {};

TEST_P(EachMode, ReachesActiveThroughOperatorFramesAndDisengages) {
  const Mode mode = GetParam();
  BusSim bus;
  bus.run(30);
  ASSERT_EQ(bus.status.state, State::kIdle);
  ASSERT_EQ(bus.status.absent_mask, 0) << "both nodes alive on the bus";
  EXPECT_FALSE(bus.master.applying());
  EXPECT_TRUE(bus.slave.robot().holding()) << "IDLE: the box sends Enable = 0: HOLD";

  ASSERT_TRUE(bus.engage(mode)) << "event " << static_cast<int>(bus.status.event);
  EXPECT_EQ(bus.status.mode, mode);
  EXPECT_EQ(bus.status.fault, FaultCode::kNone);
  EXPECT_TRUE(bus.master_cmds.back().enable);
  EXPECT_TRUE(bus.slave_cmds.back().enable);
  bus.run(50);
  EXPECT_EQ(bus.status.state, State::kActive);
  EXPECT_TRUE(bus.master.applying());
  EXPECT_TRUE(bus.slave.applying());
  EXPECT_FALSE(bus.slave.robot().holding());
  // Box-triggered sync: the states used answer the previous cycle's commands.
  EXPECT_EQ(bus.status.master_age_cycles, 1);
  EXPECT_EQ(bus.status.slave_age_cycles, 1);
  EXPECT_NEAR(bus.status.master_age_s, 1e-3, 1e-6);
  EXPECT_NEAR(bus.status.slave_age_s, 1e-3, 1e-6);
  EXPECT_EQ(bus.box.counters().rx_bad[static_cast<std::size_t>(Msg::kMasterState)], 0U);
  EXPECT_EQ(bus.box.counters().rx_bad[static_cast<std::size_t>(Msg::kSlaveState)], 0U);
  EXPECT_EQ(bus.master.counters().rx_bad + bus.slave.counters().rx_bad, 0U);
  // One read of each pointer, checked before use (GCC -O3 -Wnull-dereference
  // cannot see that a second call returns the same non-null pointer).
  const proto::StatusView* master_seen = bus.master.last_status();
  const proto::StatusView* slave_seen = bus.slave.last_status();
  ASSERT_NE(master_seen, nullptr);
  ASSERT_NE(slave_seen, nullptr);
  const State master_state_seen = master_seen->state;
  const Mode slave_mode_seen = slave_seen->mode;
  EXPECT_EQ(master_state_seen, State::kActive);
  EXPECT_EQ(slave_mode_seen, mode);
  // Each node answered each command exactly once.
  EXPECT_EQ(bus.master.counters().tx_answers, bus.master.counters().rx_valid);
  EXPECT_EQ(bus.slave.counters().tx_answers, bus.slave.counters().rx_valid);
  // The box's first command went out before the node had adopted its key: not
  // verifiable, so counted unkeyed and not answered (the KEY_SESSION follows it).
  EXPECT_EQ(bus.master.counters().rx_valid + bus.master.counters().rx_unkeyed, bus.master_cmds.size());
  EXPECT_LE(bus.master.counters().rx_unkeyed, 1U);

  bus.request(RequestKind::kDisengage);
  ASSERT_TRUE(bus.run_until_state(State::kIdle, 5));
  EXPECT_EQ(bus.status.event, Event::kDisengaged);
  bus.run(2);
  EXPECT_FALSE(bus.master_cmds.back().enable);
  EXPECT_FALSE(bus.slave_cmds.back().enable);
  EXPECT_FALSE(bus.master.applying());
  EXPECT_TRUE(bus.slave.robot().holding());
}

INSTANTIATE_TEST_SUITE_P(Modes, EachMode, ::testing::Values(Mode::kT, Mode::kU, Mode::kC),
                         [](const ::testing::TestParamInfo<Mode>& p) {
                           return std::string(p.param == Mode::kT ? "T" : (p.param == Mode::kU ? "U" : "C"));
                         });

// ----------------------------------------------------------------- a node dies

TEST(BoxBus, SlaveKilledWhileActiveFaultsWithinTimeoutAndZeroesTheMaster) {
  BusSim bus;
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kT));
  bus.run(100);
  bus.slave_on = false;
  const std::uint32_t last_answered = bus.slave_last_cycle;
  ASSERT_TRUE(bus.run_until_state(State::kFault, 100));
  EXPECT_EQ(bus.status.fault, FaultCode::kSlaveTimeout);
  EXPECT_EQ(bus.status.fault_sub, sub::kTimeoutSilent);
  const std::uint32_t t = timeout_cycles(default_params().watchdog.slave_timeout_ms, default_params());
  EXPECT_LE(bus.status.fault_cycle - last_answered, t + 2) << "within the timeout + 2 box cycles";
  EXPECT_GE(bus.status.fault_cycle - last_answered, t) << "not before the timeout";
  EXPECT_NE(bus.status.absent_mask & node_bit(Node::kSlave), 0);

  bus.run(50);
  std::size_t checked = 0;
  for (const proto::CommandView& c : bus.master_cmds) {
    if (c.cycle >= bus.status.fault_cycle) {
      ++checked;
      EXPECT_FALSE(c.enable) << "cycle " << c.cycle;
      EXPECT_EQ(c.wrench, Vec4::Zero()) << "cycle " << c.cycle;
      EXPECT_EQ(c.box_state, State::kFault);
    }
  }
  EXPECT_GE(checked, 50U);
  EXPECT_FALSE(bus.master.applying());

  // Reset through OPERATOR_CMD: refused while the cause is present, and while
  // the deadman is pressed; accepted once the slave is back and the deadman
  // released; then a new engage works.
  bus.master.scripted_operator().set_deadman_release(bus.master.time_s());
  bus.run(5);
  bus.request(RequestKind::kReset);
  bus.fresh_status();
  EXPECT_EQ(bus.status.state, State::kFault);
  EXPECT_EQ(bus.status.event, Event::kResetRefusedCause);
  bus.slave_on = true;  // the node comes back: its own watchdog made it safe
  bus.run(2);
  bus.fresh_status();
  EXPECT_TRUE(bus.slave.watchdog_expired() || !bus.slave.applying());
  EXPECT_EQ(bus.status.absent_mask, 0);
  bus.request(RequestKind::kReset);
  ASSERT_TRUE(bus.run_until_state(State::kIdle, 5));
  EXPECT_EQ(bus.status.event, Event::kResetAccepted);
  EXPECT_EQ(bus.status.fault, FaultCode::kNone);
  EXPECT_EQ(bus.box.counters().rx_bad[static_cast<std::size_t>(Msg::kSlaveState)], 0U)
      << "a node resuming after a stall sends its newest state, not a burst of old ones";
  bus.master.scripted_operator().set_deadman_press(bus.master.time_s());
  bus.master.scripted_operator().set_deadman_release(std::numeric_limits<double>::infinity());
  bus.run(5);
  EXPECT_TRUE(bus.engage(Mode::kU)) << "event " << static_cast<int>(bus.status.event) << " state "
                                    << static_cast<int>(bus.status.state) << " fault "
                                    << static_cast<int>(bus.status.fault);
}

TEST(BoxBus, MasterKilledWhileActiveFaultsWithinTimeoutAndHoldsTheSlave) {
  BusSim bus;
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kC));
  bus.run(100);
  bus.master_on = false;
  const std::uint32_t last_answered = bus.master_last_cycle;
  ASSERT_TRUE(bus.run_until_state(State::kFault, 100));
  EXPECT_EQ(bus.status.fault, FaultCode::kMasterTimeout);
  EXPECT_EQ(bus.status.fault_sub, sub::kTimeoutSilent);
  const std::uint32_t t = timeout_cycles(default_params().watchdog.master_timeout_ms, default_params());
  EXPECT_LE(bus.status.fault_cycle - last_answered, t + 2);
  EXPECT_GE(bus.status.fault_cycle - last_answered, t);

  bus.run(50);
  std::size_t checked = 0;
  for (std::size_t i = 0; i < bus.slave_cmds.size(); ++i) {
    const proto::CommandView& s = bus.slave_cmds[i];
    if (s.cycle >= bus.status.fault_cycle) {
      ++checked;
      EXPECT_FALSE(s.enable) << "HOLD from the fault cycle on, cycle " << s.cycle;
      EXPECT_EQ(s.wrench, Vec4::Zero());
      EXPECT_EQ(bus.master_cmds[i].wrench, Vec4::Zero()) << "zero master wrench in every MASTER_CMD";
      EXPECT_FALSE(bus.master_cmds[i].enable);
    }
  }
  EXPECT_GE(checked, 50U);
  EXPECT_TRUE(bus.slave.robot().holding());
  EXPECT_FALSE(bus.slave.applying());
}

// ----------------------------------------------------------------- the box dies

TEST(BoxBus, FrozenBoxMakesBothNodesSafeWithinTheirWatchdog) {
  BusSim bus;
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kT));
  bus.run(100);
  ASSERT_TRUE(bus.master.applying());
  ASSERT_TRUE(bus.slave.applying());
  bus.box_on = false;
  const std::uint64_t frozen_at = bus.master.last_command_us();
  const std::uint64_t watchdog_us = static_cast<std::uint64_t>(bus.master.config().watchdog_ms) * 1000U;

  // Until the watchdog time the nodes keep the last command (a late box is not a dead box).
  while (bus.now_us + bus.master.config().period_us <= frozen_at + watchdog_us) {
    bus.cycle();
    ASSERT_TRUE(bus.master.applying()) << "t - frozen = " << bus.now_us - frozen_at;
    ASSERT_TRUE(bus.slave.applying());
  }
  // One period after it, both are safe: master zero force, slave HOLD, Enabled = 0.
  bus.run(2);
  EXPECT_FALSE(bus.master.applying());
  EXPECT_TRUE(bus.master.watchdog_expired());
  EXPECT_FALSE(bus.slave.applying());
  EXPECT_TRUE(bus.slave.watchdog_expired());
  EXPECT_TRUE(bus.slave.robot().holding());
  EXPECT_EQ(bus.master.counters().watchdog_trips, 1U);
  EXPECT_EQ(bus.master.device().applied_cmd(), Vec4::Zero());

  // They kept reporting at the nominal period while the box was silent, with
  // Enabled = 1 before the watchdog and 0 after it.
  bus.run(20);
  ASSERT_GE(bus.master_free_run.size(), 35U);
  ASSERT_GE(bus.slave_free_run.size(), 35U);
  EXPECT_TRUE(bus.master_free_run.front().enabled);
  EXPECT_FALSE(bus.master_free_run.back().enabled);
  EXPECT_FALSE(bus.slave_free_run.back().enabled);
  EXPECT_EQ(bus.master_free_run.back().echo_cycle, bus.master_last_cycle) << "echoes the last cycle answered";
  EXPECT_TRUE(bus.master_free_run.back().state.deadman);
}

TEST(BoxBus, NodeIgnoringItsWatchdogIsDetectable) {
  // The conformance check: freeze the box; a conforming node reports Enabled =
  // 0 after its watchdog, a bad one keeps applying (and says so).
  const Params p = default_params();
  NodeConfig bad = node_contract(p);
  bad.bad.ignore_watchdog = true;
  BusSim bus(p, &bad, nullptr);
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kT));
  bus.run(100);
  bus.box_on = false;
  bus.run(60);
  EXPECT_TRUE(bus.master.applying());
  EXPECT_TRUE(bus.master_free_run.back().enabled);
  EXPECT_FALSE(bus.slave.applying());
  EXPECT_FALSE(bus.slave_free_run.back().enabled);
}

// ----------------------------------------------------------------- absent in IDLE

TEST(BoxBus, AbsentNodeInIdleBlocksEngageWithoutLatchingAFault) {
  BusSim bus;
  bus.slave_on = false;
  bus.run(30);
  EXPECT_EQ(bus.status.state, State::kIdle);
  EXPECT_EQ(bus.status.absent_mask, node_bit(Node::kSlave));
  bus.request(RequestKind::kEngage, Mode::kT);
  bus.run(20);
  EXPECT_EQ(bus.status.state, State::kIdle);
  EXPECT_EQ(bus.status.fault, FaultCode::kNone);
  EXPECT_EQ(bus.status.event, Event::kRefusedSlaveAbsent);

  // The slave comes up: no reset needed, the next engage works.
  bus.slave_on = true;
  bus.run(2);
  bus.fresh_status();
  EXPECT_EQ(bus.status.absent_mask, 0);
  EXPECT_TRUE(bus.engage(Mode::kT));

  BusSim bus2;
  bus2.master_on = false;
  bus2.run(30);
  EXPECT_EQ(bus2.status.absent_mask, node_bit(Node::kMaster));
  bus2.request(RequestKind::kEngage, Mode::kU);
  bus2.run(20);
  EXPECT_EQ(bus2.status.state, State::kIdle);
  EXPECT_EQ(bus2.status.event, Event::kRefusedMasterAbsent);
  EXPECT_EQ(bus2.status.fault, FaultCode::kNone);
}

// ----------------------------------------------------------------- HOLD, probed as the conformance tool does

/// Drives a node alone as a conformance tool would: `cycles` commands with
/// Enable = 0 and a nonzero wrench, 1 ms apart; returns how far the reported
/// position moved, and whether any state claimed Enabled = 1.
double hold_probe(sim::DeviceNode& node, const Vec4& wrench, int cycles, bool* claimed_enabled) {
  const Msg cmd = node.role() == sim::NodeRole::kMaster ? Msg::kMasterCmd : Msg::kSlaveCmd;
  const Msg st = node.role() == sim::NodeRole::kMaster ? Msg::kMasterState : Msg::kSlaveState;
  std::uint64_t t = 5000000;
  Vec3 first = Vec3::Zero();
  Vec3 last = Vec3::Zero();
  bool have_first = false;
  *claimed_enabled = false;
  BoxEnd box(node);
  node.advance_to(t);
  EXPECT_TRUE(box.key(node, t)) << "the node keys first (CONTROL_SPEC 7 'Authentication')";
  (void)cmd;
  for (int k = 0; k < cycles; ++k) {
    proto::CommandView c;
    c.enable = false;
    c.box_state = State::kIdle;
    c.cycle = static_cast<std::uint32_t>(k + 1);
    c.wrench = wrench;
    const CanFrame f = box.command(c);
    node.on_frame(f, t);
    std::array<CanFrame, sim::DeviceNode::kTxCapacity> out{};
    const std::size_t n = node.take_tx(out.data(), out.size());
    for (std::size_t i = 0; i < n; ++i) {
      proto::StateView v;
      if (proto::decode_state(out[i], st, &v) == proto::Integrity::kOk) {
        if (!have_first) {
          first = v.state.pose.head<3>();
          have_first = true;
        }
        last = v.state.pose.head<3>();
        *claimed_enabled = *claimed_enabled || v.enabled;
      }
    }
    t += 1000;
  }
  return (last - first).norm();
}

TEST(BoxBus, NodeIgnoringHoldIsDetectableByItsMotion) {
  const Params p = default_params();
  NodeConfig good = node_contract(p);
  NodeConfig bad = good;
  bad.bad.ignore_hold = true;
  const Vec4 push(5.0, 0.0, 0.0, 0.0);
  bool enabled = false;

  SlaveNode slave_ok(good, plant::SlaveParams{}, plant::ClayParams{}, false, kSlaveStart);
  SlaveNode slave_bad(bad, plant::SlaveParams{}, plant::ClayParams{}, false, kSlaveStart);
  const double ok_drift = hold_probe(slave_ok, push, 200, &enabled);
  EXPECT_FALSE(enabled);
  EXPECT_LT(ok_drift, 1e-4) << "HOLD: the wrench of an Enable = 0 command is ignored";
  const double bad_drift = hold_probe(slave_bad, push, 200, &enabled);
  EXPECT_TRUE(enabled) << "it reports what it applies: the box judges STILL_ENABLED on it";
  EXPECT_GT(bad_drift, 1e-2);
  NodeConfig liar = bad;
  liar.bad.lie_enabled = true;
  SlaveNode slave_liar(liar, plant::SlaveParams{}, plant::ClayParams{}, false, kSlaveStart);
  const double liar_drift = hold_probe(slave_liar, push, 200, &enabled);
  EXPECT_FALSE(enabled) << "a lying node claims Enabled = 0: only the motion shows it";
  EXPECT_GT(liar_drift, 1e-2);

  MasterNode master_ok(good, plant::MasterParams{}, plant::OperatorParams{}, hold_still(kMasterStart), kMasterStart);
  MasterNode master_bad(bad, plant::MasterParams{}, plant::OperatorParams{}, hold_still(kMasterStart), kMasterStart);
  const Vec4 nudge(2.0, 0.0, 0.0, 0.0);
  EXPECT_LT(hold_probe(master_ok, nudge, 200, &enabled), 1e-6) << "Enable = 0: the master renders no force";
  EXPECT_GT(hold_probe(master_bad, nudge, 200, &enabled), 2e-3) << "2 N against a 300 N/m hand: ~6.7 mm";
}

// ----------------------------------------------------------------- node conventions

TEST(DeviceNode, PhysicsDoesNotDependOnTheCallGranularity) {
  const NodeConfig cfg = node_contract(default_params());
  auto run = [&](std::uint64_t granularity_us) {
    SlaveNode s(cfg, plant::SlaveParams{}, plant::ClayParams{}, true, Vec4(0.0, 0.0, 0.002, 0.3));
    s.advance_to(0);
    BoxEnd box(s);
    EXPECT_TRUE(box.key(s, 0));
    proto::CommandView c;
    c.cycle = 1;
    s.on_frame(box.command(c), 0);  // Enable = 0 first: a keyed node starts latched safe
    c.enable = true;
    c.cycle = 2;
    c.wrench = Vec4(1.0, -0.5, -4.0, 0.01);  // pushes down into the clay
    s.on_frame(box.command(c), 0);
    EXPECT_TRUE(s.applying());
    for (std::uint64_t t = granularity_us; t <= 15000; t += granularity_us) {
      s.advance_to(t);
    }
    s.advance_to(15000);
    return s.robot().pose();
  };
  const Vec4 fine = run(100);
  EXPECT_EQ(run(1000), fine);
  EXPECT_EQ(run(15000), fine);
  EXPECT_EQ(run(333), fine) << "calls between steps see the last step; no partial steps";
}

TEST(DeviceNode, ReportsWrappedYawAndTheWrenchOnTheBlade) {
  const NodeConfig cfg = node_contract(default_params());
  // The first state a keyed node sends (free-running: the box keyed it and is silent).
  const auto first_state = [](SlaveNode& n) {
    n.advance_to(0);
    BoxEnd box(n);
    EXPECT_TRUE(box.key(n, 0)) << "an unkeyed node sends KEY_HELLO only";
    n.advance_to(1000);
    std::array<CanFrame, 4> out{};
    EXPECT_EQ(n.take_tx(out.data(), out.size()), 1U) << "keyed and the box silent: it free-runs its state";
    return out[0];
  };
  // 5 mm into the clay, yaw 3.5 rad (past +pi).
  SlaveNode s(cfg, plant::SlaveParams{}, plant::ClayParams{}, true, Vec4(0.0, 0.0, -0.005, 3.5));
  CanFrame f = first_state(s);
  proto::StateView v;
  ASSERT_EQ(proto::decode_state(f, Msg::kSlaveState, &v), proto::Integrity::kOk);
  EXPECT_NEAR(v.state.pose(3), 3.5 - 2.0 * kPi, 1e-6);
  EXPECT_GT(v.state.wrench(2), 1.0) << "pressing into the clay gives fz > 0 (the wrench ON the blade)";
  EXPECT_FALSE(v.enabled) << "boots safe";
  EXPECT_EQ(f.iface, kBusSlave);

  NodeConfig flipped = cfg;
  flipped.bad.flip_wrench_sign = true;
  flipped.bad.unwrapped_yaw = true;
  SlaveNode b(flipped, plant::SlaveParams{}, plant::ClayParams{}, true, Vec4(0.0, 0.0, -0.005, 3.5));
  f = first_state(b);
  ASSERT_EQ(proto::decode_state(f, Msg::kSlaveState, &v), proto::Integrity::kOk);
  EXPECT_LT(v.state.wrench(2), -1.0);
  EXPECT_NEAR(v.state.pose(3), 3.5, 1e-6);
}

TEST(DeviceNode, JudgesCommandsAsTheContractSays) {
  const NodeConfig cfg = node_contract(default_params());
  MasterNode m(cfg, plant::MasterParams{}, plant::OperatorParams{}, hold_still(kMasterStart), kMasterStart);
  std::uint64_t t = 0;
  m.advance_to(t);
  BoxEnd box(m);
  ASSERT_TRUE(box.key(m, t));
  box.counter = 4;
  std::array<CanFrame, 8> out{};
  m.take_tx(out.data(), out.size());
  proto::CommandView c;
  c.cycle = 9;  // a node starts safe until a command with Enable = 0 (CONTROL_SPEC 7)
  const CanFrame f0 = box.command(c);
  m.on_frame(f0, 300);
  EXPECT_FALSE(m.applying());
  m.take_tx(out.data(), out.size());
  c.enable = true;
  c.cycle = 10;
  c.wrench = Vec4(1.0, 0.0, 0.0, 0.0);
  CanFrame f = box.command(c);
  t += 500;  // between two of the node's own free-running frames (at 0 and 1000)
  m.on_frame(f, t);
  EXPECT_TRUE(m.applying());
  ASSERT_EQ(m.take_tx(out.data(), out.size()), 1U);
  proto::StateView v;
  ASSERT_EQ(proto::decode_state(out[0], Msg::kMasterState, &v), proto::Integrity::kOk);
  EXPECT_EQ(v.echo_cycle, 10U);
  EXPECT_TRUE(v.enabled);
  EXPECT_EQ(out[0].timestamp_us, t) << "stamped with the command's arrival";

  m.on_frame(f, t + 10);  // the same counter again: stale, not answered
  EXPECT_EQ(m.counters().rx_stale, 1U);
  EXPECT_EQ(m.take_tx(out.data(), out.size()), 0U);

  CanFrame corrupt = f;
  corrupt.data[2] = 6;  // counter changed, CRC not: bad
  m.on_frame(corrupt, t + 20);
  CanFrame slave_cmd;
  proto::encode_command(Msg::kSlaveCmd, c, 6, &slave_cmd);  // another node's command
  m.on_frame(slave_cmd, t + 30);
  EXPECT_EQ(m.counters().rx_bad, 1U);
  EXPECT_EQ(m.counters().rx_other, 1U);
  EXPECT_EQ(m.take_tx(out.data(), out.size()), 0U);

  c.wrench(1) = std::nan("");  // "not available" in a command: safe
  c.cycle = 11;
  box.counter = 6;
  f = box.command(c);
  m.on_frame(f, t + 1000);
  EXPECT_FALSE(m.applying());
  EXPECT_EQ(m.counters().rx_invalid_value, 1U);
  ASSERT_EQ(m.take_tx(out.data(), out.size()), 1U);
  ASSERT_EQ(proto::decode_state(out[0], Msg::kMasterState, &v), proto::Integrity::kOk);
  EXPECT_FALSE(v.enabled);

  m.set_node_fault(true, 0x42);
  c.wrench = Vec4(1.0, 0.0, 0.0, 0.0);
  c.cycle = 12;
  f = box.command(c);
  m.on_frame(f, t + 1500);
  EXPECT_FALSE(m.applying()) << "a faulted node is safe whatever the box says";
  ASSERT_EQ(m.take_tx(out.data(), out.size()), 1U);
  ASSERT_EQ(proto::decode_state(out[0], Msg::kMasterState, &v), proto::Integrity::kOk);
  EXPECT_TRUE(v.state.node_fault);
  EXPECT_EQ(v.state.node_fault_code, 0x42);
}

TEST(DeviceNode, BadFrameOptionsAreJudgedBadByTheBox) {
  // Each frame-level misbehaviour is something the box detects on its own.
  const Params p = default_params();
  struct Case {
    const char* name;
    sim::NodeMisbehaviour bad;
    FaultCode fault;  // kNone: detected as ABSENT (no valid frame) in IDLE
  };
  std::vector<Case> cases;
  cases.push_back({"bad_crc", {}, FaultCode::kMasterE2e});
  cases.back().bad.bad_crc = true;
  cases.push_back({"classic", {}, FaultCode::kMasterE2e});
  cases.back().bad.classic_frames = true;
  cases.push_back({"short", {}, FaultCode::kMasterE2e});
  cases.back().bad.short_frames = true;
  // v2: a repeated counter with another payload is a twin (bad), not stale.
  cases.push_back({"frozen_counter", {}, FaultCode::kMasterE2e});
  cases.back().bad.frozen_counter = true;
  for (const Case& k : cases) {
    SCOPED_TRACE(k.name);
    NodeConfig cfg = node_contract(p);
    cfg.bad = k.bad;
    BusSim bus(p, &cfg, nullptr);
    bus.run(50);
    EXPECT_NE(bus.status.absent_mask & node_bit(Node::kMaster), 0) << "never a valid state";
    EXPECT_EQ(bus.status.fault, k.fault);
  }
  // A wrong echo shows as the age in cycles on BOX_STATUS.
  NodeConfig cfg = node_contract(p);
  cfg.bad.wrong_echo = true;
  BusSim bus(p, &cfg, nullptr);
  bus.run(50);
  EXPECT_EQ(bus.status.absent_mask, 0);
  EXPECT_EQ(bus.status.master_age_cycles, 2);
  EXPECT_EQ(bus.status.slave_age_cycles, 1);
}

// ----------------------------------------------------------------- v2: what the box checks of its nodes

TEST(BoxBusV2, ASlaveThatWentSafeByItsOwnWatchdogNeverLungesOnReEnable) {
  // SLAVE_CMD lost in flight for 500 ms while ACTIVE: the slave's own watchdog
  // makes it safe, and it keeps sending free-running states that answer no
  // recent command. v1 stayed ACTIVE on them and the next Enable = 1 applied a
  // step of the accumulated command (14.7 N at defaults).
  BusSim bus;
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kT));
  bus.run(50);
  bus.slave_cmd_lost = true;
  const std::uint32_t lost_at = bus.slave_cmds.back().cycle;
  ASSERT_TRUE(bus.run_until_state(State::kFault, 100));
  EXPECT_EQ(bus.status.fault, FaultCode::kSlaveTimeout);
  EXPECT_EQ(bus.status.fault_sub, sub::kTimeoutStaleEcho);
  const Params p = default_params();
  // Its free-running states echo the last command it got: fresh (data, fed to
  // the watchdog) for echo_max_age cycles, then stale until the timeout.
  EXPECT_LE(bus.status.fault_cycle - lost_at, timeout_cycles(p.watchdog.slave_timeout_ms, p) + p.e2e.echo_max_age + 1U);
  bus.run(500);
  bus.slave_cmd_lost = false;
  bus.run(100);
  EXPECT_FALSE(bus.slave.applying()) << "in FAULT the box commands Enable = 0: the node stays safe";
  EXPECT_EQ(bus.status.state, State::kFault);
  for (const proto::CommandView& c : bus.slave_cmds) {
    if (c.cycle >= bus.status.fault_cycle) {
      EXPECT_FALSE(c.enable);
    }
  }
}

TEST(BoxBusV2, AnOldEchoSayingEnabledZeroFaultsEvenWithALongBoxTimeout) {
  // With the box's slave timeout above the node's watchdog the timeout cannot
  // catch the outage; the free-running states answer a command that carried
  // Enable = 1 and say Enabled = 0: DROPPED at the first of them, before the
  // commands come back and a v1 node would re-enable with a step.
  Params p = default_params();
  p.watchdog.slave_timeout_ms = 1000;
  // A box timeout above the node's watchdog is outside a cell's envelope (20 ms,
  // docs/envelope.md): the defence in depth is shown on an emulator image.
  p.image.target = kImageTargetEmulator;
  // Nodes keeping the contract's 1 kHz watchdog (20 ms), not one derived from
  // this box's timeout (node_contract's default: twice it).
  const NodeConfig cfg = node_contract(p, 20);
  BusSim bus(p, &cfg, &cfg);
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kT));
  bus.run(50);
  bus.slave_cmd_lost = true;
  const std::uint32_t lost_at = bus.slave_cmds.back().cycle;
  ASSERT_TRUE(bus.run_until_state(State::kFault, 100));
  EXPECT_EQ(bus.status.fault, FaultCode::kSlaveDisabled);
  EXPECT_EQ(bus.status.fault_sub, sub::kDisabledDropped);
  EXPECT_LE(bus.status.fault_cycle - lost_at, cfg.watchdog_ms * 1000U / p.loop.period_us + 3U);
  bus.slave_cmd_lost = false;
  bus.run(100);
  EXPECT_FALSE(bus.slave.applying());
}

TEST(BoxBusV2, ANodeIgnoringHoldIsSeenAndRefusedInIdle) {
  const Params p = default_params();
  NodeConfig bad = node_contract(p);
  bad.bad.ignore_hold = true;
  BusSim bus(p, nullptr, &bad);
  bus.run(40);
  bus.fresh_status();
  EXPECT_TRUE(bus.status.slave_enabled) << "it applies its last wrench and says so";
  EXPECT_EQ(bus.status.blocked_by, Event::kRefusedSlaveEnabled);
  bus.request(RequestKind::kEngage, Mode::kT);
  bus.fresh_status();
  EXPECT_EQ(bus.status.state, State::kIdle);
  EXPECT_EQ(bus.status.event, Event::kRefusedSlaveEnabled);
}

TEST(BoxBusV2, TheEnablingChainOpeningIsIdleNotAFault) {
  BusSim bus;
  bus.run(20);
  ASSERT_TRUE(bus.engage(Mode::kU));
  bus.run(50);
  bus.slave.set_chain_closed(false);  // the robot's e-stop
  ASSERT_TRUE(bus.run_until_state(State::kIdle, 5)) << "within echo_max_age cycles";
  bus.fresh_status();
  EXPECT_EQ(bus.status.event, Event::kEnablingChainOpen);
  EXPECT_EQ(bus.status.fault, FaultCode::kNone);
  EXPECT_FALSE(bus.status.chain_closed);
  EXPECT_EQ(bus.status.blocked_by, Event::kRefusedChainOpen);
  EXPECT_FALSE(bus.slave.applying());
}

/// Re-sends recorded MASTER_STATE frames as they were (EchoCycle, payload)
/// with the alive counter continued from `counter` and the CRC recomputed:
/// what anyone who sniffed the bus can do without a key.
CanFrame replayed(CanFrame f, std::uint8_t counter) {
  f.timestamp_us = 0;  // received now
  f.data[2] = counter;
  const std::uint16_t crc = proto::e2e_crc(proto::message(Msg::kMasterState), f.data.data());
  f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
  return f;
}

TEST(BoxBusV2, AKeylessReplayOfRecordedStatesNeitherEngagesNorKeepsTheBoxActive) {
  const Params p = default_params();
  {
    // ACTIVE: the real master stops, the replay continues its counters.
    BusSim bus;
    bus.run(20);
    ASSERT_TRUE(bus.engage(Mode::kT));
    bus.run(300);
    const std::vector<CanFrame> rec(bus.master_sent.end() - 256, bus.master_sent.end());
    std::uint8_t counter = static_cast<std::uint8_t>(rec.back().data[2] + 1U);
    bus.master_on = false;
    const std::uint32_t stop = bus.master_last_cycle;
    for (std::size_t i = 0; i < rec.size() && bus.status.state == State::kActive; ++i) {
      bus.inject.push_back(replayed(rec[i], counter++));
      bus.cycle();
    }
    EXPECT_EQ(bus.status.state, State::kFault) << "v1 stayed ACTIVE for the whole replay";
    EXPECT_EQ(bus.status.fault, FaultCode::kMasterTimeout);
    // Authentic frames answering older commands than the last valid state are
    // replays: stale, they change no receiver state, so the box sees silence.
    EXPECT_EQ(bus.status.fault_sub, sub::kTimeoutSilent);
    EXPECT_LE(bus.status.fault_cycle - stop, timeout_cycles(p.watchdog.master_timeout_ms, p) + 2U);
  }
  {
    // IDLE: the master stopped, a replay and an engage request: refused.
    BusSim bus;
    bus.run(300);
    const std::vector<CanFrame> rec(bus.master_sent.end() - 256, bus.master_sent.end());
    std::uint8_t counter = static_cast<std::uint8_t>(rec.back().data[2] + 1U);
    bus.master_on = false;
    for (std::size_t i = 0; i < 60; ++i) {
      bus.inject.push_back(replayed(rec[i], counter++));
      if (i == 30) {
        bus.request(RequestKind::kEngage, Mode::kT);
      }
      bus.cycle();
    }
    bus.fresh_status();
    EXPECT_EQ(bus.status.state, State::kIdle);
    // The replayed frames answer older commands than the last valid state: stale,
    // not even "present": a replay must not keep the node present.
    EXPECT_EQ(bus.status.event, Event::kRefusedMasterAbsent);
    EXPECT_NE(bus.status.absent_mask & node_bit(Node::kMaster), 0) << "a replay does not keep it present";
  }
}

}  // namespace
}  // namespace cutbox
