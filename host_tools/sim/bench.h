// The one simulated-time rig: the box, both device nodes, two loopback ports
// and the daemon's own cycle (rtos_shim/box_cycle.h) on a simulated clock,
// with injection hooks and per-cycle records. The fault matrix, the soak, the
// trial runner, the in-process bus tests and the shape-cut test all run on it,
// so what they judge is the cycle the daemon runs: the same drain budgets, the
// same CycleInput (bus health, loop statistics, refused sends), the same sends.
//
// Timing of one tick (one loop period), as the daemon and the nodes see it:
//   1. both nodes advance to now (physics, their watchdogs) and their frames go
//      on their buses (master's first, then slave's; each through `to_box`);
//      frames of `extra` go on the bus too;
//   2. when the loop is due: `before_step`, then the cycle (drain, Box::step,
//      send); the box's frames reach the nodes at once (the bus is fast against
//      the period; each through `to_node`); with `answer_now` the nodes' answers
//      go on the bus in the same tick (else with the next tick's frames: the box
//      reads them at its next cycle either way);
//   3. now += period.
// A cycle that ends late (end_cycle_late) misses the deadlines it passed, as
// PeriodicLoop::end_cycle counts them, and the box sees them in its LoopStats.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "box_cycle.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "loopback_port.h"
#include "sim/device_node.h"

namespace cutbox::sim {

/// What a bench is built from (everything a user may change before boot).
struct BenchSetup {
  Params params = default_params();
  std::uint16_t load_error = 0;  ///< the parameter load's error code (Box's constructor)
  /// The box's configuration; the bench attaches the keys of `keys` to it.
  BoxConfig box;
  /// Every link's long-term key: the box's, the console's, and each node's
  /// unless its configuration holds one.
  KeyStore keys = test_key_store();
  /// The nodes' configurations; unset: node_contract(params, node_watchdog_ms, *_bad).
  std::optional<NodeConfig> master_node;
  std::optional<NodeConfig> slave_node;
  std::uint32_t node_watchdog_ms = 0;  ///< 0: contract_watchdog_ms(params)
  NodeMisbehaviour master_bad;
  NodeMisbehaviour slave_bad;
  // The plants.
  plant::MasterParams master;
  plant::OperatorParams op;
  plant::TimedPath path;  ///< the scripted operator's path (empty: the hand holds still at master_start)
  plant::SlaveParams slave;
  plant::ClayParams clay;
  bool clay_enabled = true;
  Vec4 master_start = Vec4(-0.05, 0.0, 0.08, 0.0);
  Vec4 slave_start = Vec4(-0.05, 0.0, 0.02, 0.0);  ///< 2 cm above the clay slab
  std::uint64_t start_us = 1'000'000;              ///< a clock that does not start at 0
  /// The nodes' answers to the box's commands go on the bus in the tick they
  /// were sent in (a log then reads: node states, the box's frames, the
  /// answers); false: with the nodes' next frames.
  bool answer_now = false;
  bool record = true;  ///< keep a CycleRecord per box cycle (false: no allocation per cycle)
};

/// One box cycle as the bench saw it.
struct CycleRecord {
  std::uint64_t t_us = 0;
  std::size_t rx_count = 0;  ///< frames handed to this step
  double dt_s = 0.0;         ///< the dt the core used (clamped as the core clamps it)
  bool have_master = false;  ///< a MASTER_CMD went out (intact), in `master`
  bool have_slave = false;
  proto::CommandView master;
  proto::CommandView slave;
  Status status;
  bool master_applying = false;
  bool slave_applying = false;
  /// The wrench each node applies once the command reached it (zero while safe).
  Vec4 master_applied = Vec4::Zero();
  Vec4 slave_applied = Vec4::Zero();
  // The plants after their next physics step (filled at the next tick).
  bool plant_seen = false;
  bool slave_holding = true;
  Vec4 master_rendered = Vec4::Zero();
};

class Bench {
  Params params_;    // first: the members below are built from it
  KeyRing keys_;     // the box's link keys; before `box`
  LinkEnd console_;  // the console, keyed for the box's Session

 public:
  explicit Bench(const BenchSetup& s);
  Bench(const Bench&) = delete;
  Bench& operator=(const Bench&) = delete;
  Bench(Bench&&) = delete;
  Bench& operator=(Bench&&) = delete;
  ~Bench();

  const Params& params() const noexcept { return params_; }
  std::uint32_t period() const noexcept { return params_.loop.period_us; }

  /// One period (see the file comment).
  void tick();
  void run(int ticks);
  /// Ticks until pred() holds (asked after every tick once the box has
  /// stepped), at most max_cycles box cycles (ticks while the box is off).
  bool run_until(const std::function<bool()>& pred, int max_cycles);
  bool run_until_state(State s, int max_cycles);

  /// The box's status (its outputs, this cycle).
  const Status& status() const noexcept { return box.outputs().status; }

  /// A request of this bench's console for the box's Session, Seq advanced by one.
  proto::OperatorView next_request(RequestKind kind, Mode mode = Mode::kNone);
  /// Seals `o` (the console's alive counter advancing) and puts it on bus `iface` now.
  proto::CanFrame send_request(const proto::OperatorView& o, std::uint8_t iface);
  /// The next request on the console's bus (bus.console_bus).
  proto::CanFrame request(RequestKind kind, Mode mode = Mode::kNone);
  /// A frame as given (a replay, a forgery) on bus `iface` (kBusMaster or kBusSlave), now.
  void send_frame(proto::CanFrame f, std::uint8_t iface);
  /// Puts `o` on the console's bus in the next box cycle, after the nodes'
  /// frames of that tick and before_step (a console sending between cycles).
  void queue_request(const proto::OperatorView& o) noexcept {
    queued_ = o;
    have_queued_ = true;
  }
  /// Requests engage in `mode` and runs until ACTIVE or FAULT (3000 cycles); true when ACTIVE.
  bool engage(Mode mode);

  /// The cycle that just ran ends `late_us` after its deadline.
  void end_cycle_late(std::uint64_t late_us) noexcept { late_after_step_us_ = late_us; }

  Box box;
  MasterNode master;
  SlaveNode slave;
  LoopbackPort port_m;
  LoopbackPort port_s;
  BoxCycle cycle;  ///< the daemon's cycle on port_m, port_s
  std::uint64_t now_us = 0;

  // Switches. A node off: no time passes for it, nothing comes out, nothing
  // reaches it. The box off: its loop does not run (a frozen box); what the
  // nodes send is still read off the bus and dropped.
  bool master_on = true;
  bool slave_on = true;
  bool box_on = true;

  // Hooks. to_box: each frame a node sends (false: lost). to_node: each frame
  // the box sends, in flight (false: lost). extra: frames put on a bus this
  // tick (a babbler, an attacker). before_step: once per box cycle before the
  // step. on_bus: every frame that goes on a bus (the nodes', the requests,
  // `extra`, and the box's, stamped now), for a log. from_box: each frame the
  // box sent, stamped now, before it is in flight (whether a node is on or not).
  // from_node: each frame a node sent, as sent (before to_box).
  std::function<bool(proto::CanFrame&)> to_box;
  std::function<bool(proto::CanFrame&)> to_node;
  std::function<void(std::vector<proto::CanFrame>&)> extra;
  std::function<void()> before_step;
  std::function<void(const proto::CanFrame&)> on_bus;
  std::function<void(const proto::CanFrame&)> from_box;
  std::function<void(NodeRole, const proto::CanFrame&)> from_node;

  /// Frames read from the master port per cycle (a test may read more than
  /// the budget, so that the box's own per-bus budget has to act).
  std::size_t master_drain = Box::kRxBudgetPerBus;

  std::vector<CycleRecord> records;  ///< one per box cycle (BenchSetup::record)
  std::uint64_t box_cycles = 0;
  std::uint32_t overruns_total = 0;  ///< deadlines missed (end_cycle_late)

 private:
  void nodes_send();
  void take(DeviceNode& node, LoopbackPort& port);
  void put(proto::CanFrame f, LoopbackPort& port);
  void box_cycle();
  static void note_sent(const proto::CanFrame& f, CycleRecord* rec);

  bool answer_now_ = false;
  bool record_ = true;
  std::vector<proto::CanFrame> extra_;
  std::uint64_t next_box_us_ = 0;
  std::uint64_t late_after_step_us_ = 0;
  std::uint8_t op_counter_ = 0;
  std::uint16_t op_seq_ = 0;
  proto::OperatorView queued_;
  bool have_queued_ = false;
  std::array<proto::CanFrame, DeviceNode::kTxCapacity> node_tx_;  ///< take()'s buffer (not zeroed per call)
};

}  // namespace cutbox::sim
