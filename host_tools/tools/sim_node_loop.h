// cutbox-sim's node loop: the clock and the socket around a sim::DeviceNode
// (the timing of cutbox_sim.cc's header), the slave's enabling chain (SIGUSR1,
// --chain-open-after-ms), the master's operator, and the counters printed and
// written at exit. Helpers of cutbox_sim.cc. Host side: allocates, prints.
//
// Timing. The node's nominal period is the box's (loop.period_us of the same
// parameters); the node watchdog is --watchdog-ms or sim::contract_watchdog_ms() (host_tools/sim/node_contract.h)
// (tool_support.h: 20 ms at 1 kHz, 100 ms on the emulator profile). The loop
// sleeps with clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) and reads the
// socket without blocking. It locks on to the box's commands: it wakes `lag`
// (a quarter period) after the next command is due (one period after the last
// one arrived), answers everything queued and sleeps again, so an answer leaves
// within about a quarter period and the box reads it in its next cycle. A late
// command is looked for again every `lag` until two periods have passed; a
// silent box leaves the node on its own period grid (free-running states).
// Each frame is handed to the node at its kernel receive time (SocketCanPort
// converts it to CLOCK_MONOTONIC), so the physics and the node watchdog follow
// the frames' real arrival even when this process was late to read them.
//
// Master: the operator is a ShapeOperator (plant/shape_operator.h) holding the
// deadman; it starts its shape from the handle's current pose each time the box
// reports ACTIVE (the node's last_status()), so T, U and C can be engaged one
// after the other on the same devices. While the box reports FAULT the operator
// lets go of the deadman (the box refuses a reset while it is pressed) and
// presses it again when the box has left FAULT.
//
// Slave: the enabling chain (the robot's hard-wired e-stop and enabling device,
// CONTROL_SPEC 7) is closed at start. SIGUSR1 toggles it (open: the node is
// safe at once and reports ChainClosed = 0 in every state frame, closed again:
// it applies the box's wrench again only after a command with Enable = 0);
// --chain-open-after-ms N opens it once, N ms after the box (its BOX_STATUS on
// the slave bus) entered ACTIVE (the timer restarts when the box leaves
// ACTIVE before), and it stays open until SIGUSR1 closes it. Each change is
// printed ("cutbox-sim: slave: enabling chain OPEN|CLOSED (why) at box cycle C").
// The master ignores SIGUSR1.
//
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clock.h"
#include "plant/shape_operator.h"
#include "sim/device_node.h"
#include "socketcan_port.h"
#include "tools/tool_support.h"

namespace cutbox::tools::simnode {

using sim::NodeRole;

/// The command line.
struct Options {
  NodeRole role = NodeRole::kMaster;
  bool role_set = false;
  std::string ifname;
  tools::ParamsChoice params;
  std::uint32_t watchdog_ms = 0;  // 0: sim::contract_watchdog_ms()
  /// The shape of each engagement in turn (the last one repeats); one at least.
  std::vector<plant::Shape> shapes{plant::Shape::kLine};
  double depth_mm = 8.0;
  double length_mm = 50.0;
  /// slave: the force sensing's bias and drift (tool frame; CONTROL_SPEC 8's tare removes them).
  plant::ForceSensorParams sensor;
  sim::NodeMisbehaviour bad;
  std::string bad_text;
  bool clay = true;
  double seconds = 0.0;
  int priority = 0;
  std::string stats_json;
  std::uint32_t chain_open_after_ms = 0;  // 0: never on its own
  bool chain_open_after = false;
  sim::NodeLimits limits;  // zero fields: the role's defaults
  std::string keys_path;   // empty: the public TEST keys
};

/// The node's link key from --keys (the role's link; the TEST keys warned of
/// on stderr) and its Nonce seed from getrandom into *cfg, the key's
/// fingerprint into *fingerprint; false after saying why on stderr.
bool load_node_key(const Options& opt, sim::NodeConfig* cfg, std::string* fingerprint);

/// The node of --role in the simulators' scene: the master driven by the
/// operator *shape (which outlives it; *master_node is the node), or the slave
/// (*master_node nullptr).
std::unique_ptr<sim::DeviceNode> make_node(const Options& opt, const sim::NodeConfig& cfg, const Scene& scene,
                                           plant::ShapeOperator* shape, sim::MasterNode** master_node);

/// Installs the SIGUSR1 handler (each signal: one toggle of the slave's
/// enabling chain); false with *error.
bool install_sigusr1(std::string* error);

/// What the loop measured (printed at exit, some in --stats-json).
struct LoopStats {
  double run_s = 0.0;
  bool signalled = false;  ///< stopped by SIGTERM/SIGINT (else the time limit)
  std::uint64_t tx_failed = 0;
  std::uint64_t max_gap_us = 0;     ///< longest time between two wake-ups (a stall of this process)
  std::uint64_t max_gap_at_us = 0;  ///< when it ended, since the start
  std::uint64_t wakes = 0;
  std::uint64_t max_read_delay_us = 0;  ///< longest time a command waited in the socket
  std::uint64_t max_batch = 0;          ///< most commands read in one wake-up
  std::uint64_t dropped_at_boot = 0;    ///< frames queued before the node booted
  std::uint64_t chain_changes = 0;
};

/// Runs `node` on `port` until SIGTERM/SIGINT or --seconds, then prints the
/// counters on stdout. `master_node` is `node` for the master (its operator
/// `shape` started each time the box reports ACTIVE), nullptr for the slave.
LoopStats run_node(const Options& opt, sim::DeviceNode& node, sim::MasterNode* master_node, plant::ShapeOperator& shape,
                   SocketCanPort& port, MonotonicClock& clock);

/// The counters as --stats-json writes them.
nlohmann::ordered_json counters_json(const sim::DeviceNode& node, const PortStats& ps, const LoopStats& ls,
                                     std::size_t shapes);

}  // namespace cutbox::tools::simnode
