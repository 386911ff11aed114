// cutbox-sim: one device node (the haptic master with its scripted operator,
// or the slave robot with the clay) on a CAN FD interface, in real time, as
// docs/device_contract.md specifies it (issue 3).
//
//   cutbox-sim --role master|slave --if IF [--params FILE | --image FILE | --store FILE]
//              [--watchdog-ms N] [--shape hold|line|bend|slant] [--depth-mm X] [--length-mm X]
//              [--bad LIST] [--no-clay] [--seconds N] [--priority N] [--stats-json FILE]
//              [--chain-open-after-ms N] [--force-limit N] [--torque-limit NM]
//              [--force-rate-limit N_PER_S] [--torque-rate-limit NM_PER_S] [--keys PATH]
//
// The node logic is sim::DeviceNode (host_tools/sim/device_node.h): pure, fed
// with CLOCK_MONOTONIC microseconds and the frames of SocketCanPort, physics at
// its fixed internal step whatever the frame period. This file is the clock and
// the socket around it.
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
// Node limits (CONTROL_SPEC 7): the node bounds the wrench it applies by its
// own limits whatever the box commands and reports Limited; the defaults are
// sim::default_limits() of the role (master 15 N, 1.5 Nm, 1000 N/s, 100 Nm/s;
// slave 40 N, 3 Nm, 2000 N/s, 200 Nm/s, above the box's default limits),
// --force-limit, --torque-limit, --force-rate-limit, --torque-rate-limit set
// them (docs/device_contract.md).
//
// Authentication (docs/device_contract.md "Authentication"): the node's
// long-term key is its link's (master or slave) in the key store --keys PATH
// (drivers/key_store.h; owner-only, unless it is exactly the TEST store), by
// default the fixed, public TEST keys (said once on stderr). It boots unkeyed,
// sends KEY_HELLO until it adopts the box's KEY_SESSION, and draws its Nonces
// from a seed read from getrandom at each start (a restarted simulator never
// repeats a Nonce). Each adopted session and each re-key is printed (Session
// and key ID, never a key).
//
// Exit: SIGTERM/SIGINT or --seconds: prints the counters (and writes
// --stats-json), exit 0. Exit 1: the interface cannot be opened, the
// parameters or the key store cannot be used (or it holds no key for the
// role's link), getrandom fails. Exit 2: bad flags (usage on stderr).
#include <algorithm>
#include <array>
#include <cerrno>
#include <cinttypes>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>

#include <sys/random.h>

#include "clock.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "plant/shape_operator.h"
#include "rt_setup.h"
#include "sim/device_node.h"
#include "sim/node_contract.h"
#include "socketcan_port.h"
#include "stop_signal.h"
#include "tools/tool_support.h"

namespace {

using cutbox::State;
using cutbox::Vec4;
using cutbox::sim::NodeRole;

struct Options {
  NodeRole role = NodeRole::kMaster;
  bool role_set = false;
  std::string ifname;
  cutbox::tools::ParamsChoice params;
  std::uint32_t watchdog_ms = 0;  // 0: sim::contract_watchdog_ms()
  cutbox::plant::Shape shape = cutbox::plant::Shape::kLine;
  double depth_mm = 8.0;
  double length_mm = 50.0;
  cutbox::sim::NodeMisbehaviour bad;
  std::string bad_text;
  bool clay = true;
  double seconds = 0.0;
  int priority = 0;
  std::string stats_json;
  std::uint32_t chain_open_after_ms = 0;  // 0: never on its own
  bool chain_open_after = false;
  cutbox::sim::NodeLimits limits;  // zero fields: the role's defaults
  std::string keys_path;           // empty: the public TEST keys
};

// SIGUSR1: one more request to toggle the slave's enabling chain (the loop
// counts them; a handler may only store to a volatile sig_atomic_t).
volatile std::sig_atomic_t g_chain_toggles = 0;

extern "C" void on_sigusr1(int /*sig*/) { g_chain_toggles = g_chain_toggles + 1; }

bool install_sigusr1(std::string* error) {
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_sigusr1;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: the loop's sleep returns early and the toggle is seen at once
  if (sigaction(SIGUSR1, &sa, nullptr) != 0) {
    *error = std::string("sigaction(SIGUSR1): ") + std::strerror(errno);
    return false;
  }
  return true;
}

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox-sim --role master|slave --if IF [--params FILE | --image FILE | --store FILE]\n"
               "                  [--watchdog-ms N] [--shape hold|line|bend|slant] [--depth-mm X] [--length-mm X]\n"
               "                  [--bad LIST] [--no-clay] [--seconds N] [--priority N] [--stats-json FILE]\n"
               "                  [--chain-open-after-ms N] [--force-limit N] [--torque-limit NM]\n"
               "                  [--force-rate-limit N_PER_S] [--torque-rate-limit NM_PER_S] [--keys PATH]\n"
               "  A device node on a CAN FD interface, as docs/device_contract.md specifies it.\n"
               "  --role master      the haptic master with a scripted operator holding the deadman; the\n"
               "                     operator cuts --shape each time the box reports ACTIVE\n"
               "  --role slave       the slave robot holding the blade 5 mm above the clay slab\n"
               "  --if IF            CAN FD interface (master: the box's --master-if, slave: --slave-if)\n"
               "  --params/--image/--store  the parameters the box runs on (period, E2E counter step,\n"
               "                     timeouts); default: the schema defaults\n"
               "  --watchdog-ms N    node watchdog (default: 20 ms at a 1 ms period; for a longer period, an\n"
               "                     emulator profile: max(100 ms, 2.5 x the box timeout))\n"
               "  --shape S          master: hold, line (plunge, cut, lift, back; default) or bend\n"
               "  --depth-mm X       master: cut depth (default 8)\n"
               "  --length-mm X      master: cut length, each leg for bend (default 50)\n"
               "  --bad LIST         break the contract on purpose, comma-separated:\n"
               "                     %s\n"
               "                     authentication (the conformance cases that catch them): wrong_key\n"
               "                     (commands accepted whatever their MAC), replayed_command (the previous\n"
               "                     session key still accepted after a re-key), replayed_key_session (any\n"
               "                     authentic KEY_SESSION adopted, whatever its Nonce), old_session (re-keys\n"
               "                     with the Nonce of its previous handshake)\n"
               "  --no-clay          slave: free air (no clay slab)\n"
               "  --seconds N        stop after N seconds (default: until SIGTERM/SIGINT)\n"
               "  --priority N       SCHED_FIFO priority 1..98 (default 0: SCHED_OTHER)\n"
               "  --stats-json FILE  write the counters to FILE at exit\n"
               "  --chain-open-after-ms N  slave: open the enabling chain once, N ms after the box entered\n"
               "                     ACTIVE (it stays open until SIGUSR1)\n"
               "  --force-limit N    the node's own bound on the applied force norm (default: master 15,\n"
               "                     slave 40; 0.1..1000 N); it reports Limited when it bounds\n"
               "  --torque-limit NM  the node's bound on |yaw torque| (default: master 1.5, slave 3; 0.01..100 Nm)\n"
               "  --force-rate-limit N_PER_S  bound on the force change per second (default: master 1000,\n"
               "                     slave 2000; 1..1000000 N/s)\n"
               "  --torque-rate-limit NM_PER_S  bound on the torque change per second (default: master 100,\n"
               "                     slave 200; 0.1..100000 Nm/s)\n"
               "  --keys PATH        the link key store (cutbox-keys; owner-only unless it is exactly the TEST\n"
               "                     store): the node uses its role's link key (default: the public TEST keys,\n"
               "                     for virtual CAN and tests only)\n"
               "  SIGUSR1            slave: toggle the enabling chain (open: safe, ChainClosed = 0)\n",
               cutbox::tools::misbehaviour_names().c_str());
}

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-sim: %s\n", msg.c_str());
  print_usage(stderr);
  return 2;
}

// -1: parsed; else the exit code.
int parse_args(int argc, char** argv, Options* o) {
  using cutbox::tools::parse_double;
  using cutbox::tools::parse_u64;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      print_usage(stdout);
      return 0;
    }
    if (a == "--no-clay") {
      o->clay = false;
      continue;
    }
    const char* known[] = {"--role",
                           "--if",
                           "--params",
                           "--image",
                           "--store",
                           "--watchdog-ms",
                           "--shape",
                           "--depth-mm",
                           "--length-mm",
                           "--bad",
                           "--seconds",
                           "--priority",
                           "--stats-json",
                           "--chain-open-after-ms",
                           "--force-limit",
                           "--torque-limit",
                           "--force-rate-limit",
                           "--torque-rate-limit",
                           "--keys"};
    if (std::none_of(std::begin(known), std::end(known), [&a](const char* k) { return a == k; })) {
      return usage_error("unknown argument '" + a + "'");
    }
    if (i + 1 >= argc) {
      return usage_error(a + " needs a value");
    }
    const char* v = argv[++i];
    std::uint64_t n = 0;
    if (a == "--role") {
      const std::string r = v;
      if (r != "master" && r != "slave") {
        return usage_error("--role wants master or slave, got '" + r + "'");
      }
      o->role = r == "master" ? NodeRole::kMaster : NodeRole::kSlave;
      o->role_set = true;
    } else if (a == "--if") {
      o->ifname = v;
    } else if (a == "--params") {
      o->params.params_path = v;
    } else if (a == "--image") {
      o->params.image_path = v;
    } else if (a == "--store") {
      o->params.store_path = v;
    } else if (a == "--watchdog-ms") {
      if (!parse_u64(v, 1, 60000, &n)) {
        return usage_error(std::string("--watchdog-ms wants 1..60000 ms, got '") + v + "'");
      }
      o->watchdog_ms = static_cast<std::uint32_t>(n);
    } else if (a == "--shape") {
      if (!cutbox::plant::parse_shape(v, &o->shape)) {
        return usage_error(std::string("--shape wants hold, line, bend or slant, got '") + v + "'");
      }
    } else if (a == "--depth-mm") {
      if (!parse_double(v, 0.0, 15.0, &o->depth_mm)) {
        return usage_error(std::string("--depth-mm wants 0..15 (the slab is 15 mm thick), got '") + v + "'");
      }
    } else if (a == "--length-mm") {
      if (!parse_double(v, 0.0, 100.0, &o->length_mm)) {
        return usage_error(std::string("--length-mm wants 0..100, got '") + v + "'");
      }
    } else if (a == "--bad") {
      std::string err;
      if (!cutbox::tools::parse_misbehaviour(v, &o->bad, &err)) {
        return usage_error("--bad: " + err);
      }
      o->bad_text = v;
    } else if (a == "--seconds") {
      if (!parse_double(v, 0.001, 1e6, &o->seconds)) {
        return usage_error(std::string("--seconds wants a positive number, got '") + v + "'");
      }
    } else if (a == "--priority") {
      if (!parse_u64(v, 0, 98, &n)) {
        return usage_error(std::string("--priority wants 0..98, got '") + v + "'");
      }
      o->priority = static_cast<int>(n);
    } else if (a == "--force-limit") {
      if (!parse_double(v, 0.1, 1000.0, &o->limits.force_N)) {
        return usage_error(std::string("--force-limit wants 0.1..1000 N, got '") + v + "'");
      }
    } else if (a == "--torque-limit") {
      if (!parse_double(v, 0.01, 100.0, &o->limits.torque_Nm)) {
        return usage_error(std::string("--torque-limit wants 0.01..100 Nm, got '") + v + "'");
      }
    } else if (a == "--force-rate-limit") {
      if (!parse_double(v, 1.0, 1e6, &o->limits.force_rate_N_per_s)) {
        return usage_error(std::string("--force-rate-limit wants 1..1000000 N/s, got '") + v + "'");
      }
    } else if (a == "--torque-rate-limit") {
      if (!parse_double(v, 0.1, 1e5, &o->limits.torque_rate_Nm_per_s)) {
        return usage_error(std::string("--torque-rate-limit wants 0.1..100000 Nm/s, got '") + v + "'");
      }
    } else if (a == "--keys") {
      o->keys_path = v;
      if (o->keys_path.empty()) {
        return usage_error("--keys wants a file");
      }
    } else if (a == "--chain-open-after-ms") {
      if (!parse_u64(v, 0, 3600000, &n)) {
        return usage_error(std::string("--chain-open-after-ms wants 0..3600000 ms, got '") + v + "'");
      }
      o->chain_open_after_ms = static_cast<std::uint32_t>(n);
      o->chain_open_after = true;
    } else {  // --stats-json
      o->stats_json = v;
    }
  }
  if (!o->role_set) {
    return usage_error("--role is required");
  }
  if (o->ifname.empty()) {
    return usage_error("--if is required");
  }
  if (const char* conflict = cutbox::tools::params_choice_conflict(o->params)) {
    return usage_error(conflict);
  }
  if (o->chain_open_after && o->role != NodeRole::kSlave) {
    return usage_error("--chain-open-after-ms is for --role slave (the enabling chain is the slave's)");
  }
  return -1;
}

std::string counters_json(const cutbox::sim::DeviceNode& node, const cutbox::PortStats& ps, double run_s,
                          std::uint64_t tx_failed, std::size_t shapes, std::uint64_t chain_changes) {
  const cutbox::sim::NodeCounters& c = node.counters();
  std::string s = "{\"role\": \"" + std::string(node.role() == NodeRole::kMaster ? "master" : "slave") + "\"";
  const auto field = [&s](const char* k, std::uint64_t v) {
    s += std::string(", \"") + k + "\": " + std::to_string(v);
  };
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3f", run_s);
  s += std::string(", \"run_s\": ") + buf;
  field("period_us", node.config().period_us);
  field("watchdog_ms", node.config().watchdog_ms);
  field("rx_valid", c.rx_valid);
  field("rx_stale", c.rx_stale);
  field("rx_bad", c.rx_bad);
  field("rx_old_cycle", c.rx_old_cycle);
  field("rx_invalid_value", c.rx_invalid_value);
  field("rx_status", c.rx_status);
  field("rx_other", c.rx_other);
  field("tx_answers", c.tx_answers);
  field("tx_free_run", c.tx_free_run);
  field("tx_dropped", c.tx_dropped);
  field("watchdog_trips", c.watchdog_trips);
  field("rx_limited", c.rx_limited);
  field("tx_limited", c.tx_limited);
  field("enable_refused", c.enable_refused);
  field("rx_bad_mac", c.rx_bad_mac);
  field("rx_unkeyed", c.rx_unkeyed);
  field("rx_key_ignored", c.rx_key_ignored);
  field("tx_hellos", c.tx_hellos);
  field("sessions_adopted", c.sessions_adopted);
  field("rekeys", c.rekeys);
  field("key_id", node.key_id());
  field("tx_failed", tx_failed);
  field("port_rx_frames", ps.rx_frames);
  field("port_rx_kernel_drops", ps.rx_kernel_drops);
  field("port_tx_frames", ps.tx_frames);
  field("shapes_started", shapes);
  field("chain_closed", node.chain_closed() ? 1U : 0U);
  field("chain_changes", chain_changes);
  return s + "}\n";
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  const int rc = parse_args(argc, argv, &opt);
  if (rc >= 0) {
    return rc;
  }
  cutbox::tools::LoadedParams lp;
  std::string err;
  if (!cutbox::tools::load_params(opt.params, &lp, &err)) {
    std::fprintf(stderr, "%s\ncutbox-sim: cannot use the parameters; not starting\n", err.c_str());
    return 1;
  }
  const cutbox::Params& params = lp.params;
  const std::uint32_t watchdog_ms = opt.watchdog_ms > 0 ? opt.watchdog_ms : cutbox::sim::contract_watchdog_ms(params);
  cutbox::sim::NodeConfig cfg = cutbox::sim::node_contract(params, watchdog_ms);
  cfg.bad = opt.bad;
  cfg.limits = opt.limits;
  const bool master = opt.role == NodeRole::kMaster;

  // ---- the link key and the Nonce seed
  cutbox::tools::LoadedKeys keys;
  if (!cutbox::tools::load_keys(opt.keys_path, &keys, &err)) {
    std::fprintf(stderr, "%s\ncutbox-sim: cannot use the key store; not starting\n", err.c_str());
    return 1;
  }
  const cutbox::auth::Link link = master ? cutbox::auth::Link::kMaster : cutbox::auth::Link::kSlave;
  if (!keys.store.link(link).present) {
    std::fprintf(stderr, "cutbox-sim: %s holds no %s link key; not starting\n", opt.keys_path.c_str(),
                 cutbox::link_name(link));
    return 1;
  }
  const std::string keys_warning = cutbox::tools::test_keys_warning("cutbox-sim", keys);
  if (!keys_warning.empty()) {
    std::fprintf(stderr, "%s\n", keys_warning.c_str());
  }
  std::string key_fp;
  {
    cutbox::KeyRing ring(keys.store);
    key_fp = ring.fingerprint_hex(link);
  }
  cfg.key = keys.store.link(link);
  cutbox::auth::wipe(&keys.store, sizeof keys.store);
  if (getrandom(&cfg.nonce_seed, sizeof cfg.nonce_seed, 0) != static_cast<ssize_t>(sizeof cfg.nonce_seed)) {
    std::fprintf(stderr, "cutbox-sim: getrandom: %s; not starting\n", std::strerror(errno));
    return 1;
  }

  // ---- the node and its operator (the operator outlives the node)
  const cutbox::tools::Scene scene;
  cutbox::plant::ShapeParams sp;
  sp.shape = opt.shape;
  sp.depth_m = opt.depth_mm * 1e-3;
  sp.length_m = opt.length_mm * 1e-3;
  sp.slave_height_m = scene.slave_start(2);
  sp.k_normal_N_per_m = scene.clay.k_normal_N_per_m;
  sp.K_z_N_per_m = params.gains.K_z;
  cutbox::plant::ShapeOperator shape(cutbox::plant::OperatorParams{}, sp, scene.master_start);
  std::unique_ptr<cutbox::sim::DeviceNode> node;
  cutbox::sim::MasterNode* master_node = nullptr;
  if (master) {
    auto m = std::make_unique<cutbox::sim::MasterNode>(cfg, scene.master, cutbox::plant::OperatorParams{},
                                                       cutbox::plant::TimedPath(), scene.master_start);
    m->set_operator(&shape);
    master_node = m.get();
    node = std::move(m);
  } else {
    node = std::make_unique<cutbox::sim::SlaveNode>(cfg, scene.slave, scene.clay, opt.clay, scene.slave_start);
  }
  cutbox::auth::wipe(cfg.key.key.data(), cfg.key.key.size());  // the node holds it now

  // ---- real time first: mlockall and the stack prefault take tens of ms
  // under user-mode-linux; the socket is opened afterwards so that no command
  // queues up before the node runs.
  cutbox::RtSetup rt;
  if (opt.priority > 0) {
    cutbox::RtOptions ro;
    ro.priority = opt.priority;
    ro.hold_dma_latency = false;
    // No mlockall: under user-mode-linux locking the whole binary faults in
    // every page at once and holds the emulated machine for hundreds of ms,
    // long enough for the box to miss most deadlines of a window
    // (LOOP_OVERRUN). A node's working set is small and is touched in its
    // first cycles anyway.
    ro.lock_memory = false;
    ro.stack_prefault_bytes = std::size_t{64} * 1024U;
    (void)rt.apply(ro, stderr);
  }
  if (!cutbox::install_stop_handlers(&err) || !install_sigusr1(&err)) {
    std::fprintf(stderr, "cutbox-sim: %s\n", err.c_str());
    return 1;
  }

  // ---- the socket: the role's command, BOX_STATUS and KEY_SESSION
  cutbox::SocketCanConfig pc;
  pc.ifname = opt.ifname;
  pc.bus_index = master ? cutbox::kBusMaster : cutbox::kBusSlave;
  pc.rx_ids = {master ? cutbox::proto::kIdMasterCmd : cutbox::proto::kIdSlaveCmd, cutbox::proto::kIdBoxStatus,
               cutbox::proto::kIdKeySession};
  pc.rx_id_count = 3;
  pc.error_frames = false;
  cutbox::SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-sim: %s\n", err.c_str());
    return 1;
  }

  const std::uint64_t period_us = node->config().period_us;
  const std::uint64_t lag_us = std::max<std::uint64_t>(100U, period_us / 4U);
  char what[96];
  if (master) {
    std::snprintf(what, sizeof what, "shape %s (%.1f s per engage)", cutbox::plant::shape_name(opt.shape),
                  shape.duration_s());
  } else {
    std::snprintf(what, sizeof what, "%s", opt.clay ? "clay slab" : "free air");
  }
  const cutbox::sim::NodeLimits& lim = node->limits();
  std::printf(
      "cutbox-sim: %s on %s: period %" PRIu64
      " us, node watchdog %u ms, limits %.3g N, %.3g Nm, %.4g N/s, %.4g Nm/s, %s; parameters: %s; %s link key ID "
      "%u (fingerprint %s) from %s%s%s\n",
      master ? "master" : "slave", opt.ifname.c_str(), period_us, watchdog_ms, lim.force_N, lim.torque_Nm,
      lim.force_rate_N_per_s, lim.torque_rate_Nm_per_s, what, lp.note.c_str(), cutbox::link_name(link), node->key_id(),
      key_fp.c_str(), opt.keys_path.empty() ? "the public TEST keys" : opt.keys_path.c_str(),
      opt.bad_text.empty() ? "" : "; MISBEHAVING: ", opt.bad_text.c_str());
  std::fflush(stdout);

  // ---- the loop
  cutbox::MonotonicClock clock;
  const std::uint64_t t_start = clock.now_us();
  const std::uint64_t t_stop = opt.seconds > 0.0 ? t_start + static_cast<std::uint64_t>(opt.seconds * 1e6) : UINT64_MAX;
  std::array<cutbox::proto::CanFrame, 64> rx{};
  std::array<cutbox::proto::CanFrame, cutbox::sim::DeviceNode::kTxCapacity> tx{};
  std::uint64_t tx_failed = 0;
  // The node's first state frame (it comes once the node adopted its first
  // KEY_SESSION) starts its free-running grid at its stamp. While the box is
  // silent the loop then wakes `lag` after that grid, as it does after the
  // box's commands, instead of on its own start-up grid: a wake-up grid a
  // little ahead of the node's lost one frame every few periods to jitter.
  const std::uint32_t state_id = master ? cutbox::proto::kIdMasterState : cutbox::proto::kIdSlaveState;
  bool first_state_sent = false;
  bool regrid = false;
  std::uint64_t first_state_us = 0;
  const auto send_pending = [&]() {
    const std::size_t n = node->take_tx(tx.data(), tx.size());
    for (std::size_t i = 0; i < n; ++i) {
      if (!first_state_sent && tx[i].id == state_id) {
        first_state_sent = true;
        regrid = node->counters().tx_answers == 0;  // free-running: the grid starts at its stamp
        first_state_us = tx[i].timestamp_us;
      }
      if (!port.send(tx[i])) {
        ++tx_failed;
      }
    }
  };
  // The node boots now: what reached the socket before (while this process
  // printed and started) was sent before the node existed, and is dropped, as
  // a controller that is not yet listening would. Answering that backlog
  // would send a burst of states into one box cycle (the box judges more than
  // 8 in a cycle as babbling).
  std::uint64_t dropped_at_boot = 0;
  for (std::size_t n = port.recv_all(rx.data(), rx.size()); n > 0; n = port.recv_all(rx.data(), rx.size())) {
    dropped_at_boot += n;
  }
  node->advance_to(t_start);
  send_pending();
  std::uint64_t next = t_start + period_us;
  std::uint64_t last_cmd_us = 0;
  bool have_cmd = false;
  bool was_active = false;
  std::uint64_t prev_wake_us = t_start;
  std::uint64_t max_gap_us = 0;     // longest time between two wake-ups (a stall of this process)
  std::uint64_t max_gap_at_us = 0;  // when it ended, since the start
  std::uint64_t wakes = 0;
  std::uint64_t max_read_delay_us = 0;  // longest time a command waited in the socket
  std::uint64_t max_batch = 0;          // most commands read in one wake-up
  // The slave's enabling chain: SIGUSR1 toggles, --chain-open-after-ms opens it once.
  std::sig_atomic_t toggles_seen = g_chain_toggles;
  std::uint64_t chain_changes = 0;
  bool chain_timer_done = !opt.chain_open_after;
  bool box_active = false;
  std::uint64_t active_since_us = 0;
  const auto set_chain = [&](bool closed, const char* why) {
    node->set_chain_closed(closed);
    ++chain_changes;
    const cutbox::proto::StatusView* st = node->last_status();
    std::printf("cutbox-sim: slave: enabling chain %s (%s) at box cycle %u\n", closed ? "CLOSED" : "OPEN", why,
                st != nullptr ? st->cycle : 0U);
    std::fflush(stdout);
  };
  // Each adopted KEY_SESSION and each re-key, once (Session and key ID: never a key).
  std::uint32_t adopted_seen = 0;
  std::uint32_t rekeys_seen = 0;
  const auto report_keying = [&]() {
    const cutbox::sim::NodeCounters& kc = node->counters();
    if (kc.rekeys != rekeys_seen) {
      rekeys_seen = kc.rekeys;
      std::printf("cutbox-sim: %s: node watchdog: re-keying (KEY_HELLO with a fresh Nonce, re-key %u)\n",
                  master ? "master" : "slave", rekeys_seen);
      std::fflush(stdout);
    }
    if (kc.sessions_adopted != adopted_seen) {
      adopted_seen = kc.sessions_adopted;
      std::printf("cutbox-sim: %s: KEY_SESSION adopted (Session %016" PRIx64 ", key ID %u, CycleHi %u; session %u)\n",
                  master ? "master" : "slave", node->session(), node->key_id(), node->cycle_hi(), adopted_seen);
      std::fflush(stdout);
    }
  };
  const volatile std::sig_atomic_t* stop = cutbox::stop_flag();
  while (*stop == 0) {
    clock.sleep_until_us(std::min(next, t_stop));
    if (*stop != 0) {
      break;
    }
    const std::uint64_t now = clock.now_us();
    if (now >= t_stop) {
      break;
    }
    ++wakes;
    if (now - prev_wake_us > max_gap_us) {
      max_gap_us = now - prev_wake_us;
      max_gap_at_us = now - t_start;
    }
    prev_wake_us = now;
    bool got_cmd = false;
    std::uint64_t batch = 0;
    std::size_t n = 0;
    do {
      n = port.recv_all(rx.data(), rx.size());
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint64_t t = rx[i].timestamp_us != 0 ? std::min(rx[i].timestamp_us, now) : now;
        const std::uint32_t heard_before = node->counters().rx_valid + node->counters().rx_invalid_value;
        node->on_frame(rx[i], t);
        if (node->counters().rx_valid + node->counters().rx_invalid_value != heard_before) {
          last_cmd_us = std::max(last_cmd_us, t);
          have_cmd = true;
          got_cmd = true;
          ++batch;
          max_read_delay_us = std::max(max_read_delay_us, now - t);
        }
      }
    } while (n == rx.size());
    max_batch = std::max(max_batch, batch);
    node->advance_to(now);
    report_keying();
    if (!master) {
      const std::sig_atomic_t toggles = g_chain_toggles;
      for (; toggles_seen != toggles; ++toggles_seen) {
        set_chain(!node->chain_closed(), "SIGUSR1");
      }
      const cutbox::proto::StatusView* st = node->last_status();
      const bool active = st != nullptr && st->state == State::kActive;
      if (active && !box_active) {
        active_since_us = now;
      }
      box_active = active;
      if (!chain_timer_done && active && now - active_since_us >= std::uint64_t{opt.chain_open_after_ms} * 1000U) {
        chain_timer_done = true;
        if (node->chain_closed()) {
          const std::string why = "after " + std::to_string(opt.chain_open_after_ms) + " ms of ACTIVE";
          set_chain(false, why.c_str());
        }
      }
    }
    send_pending();

    if (master_node != nullptr) {
      const cutbox::proto::StatusView* st = master_node->last_status();
      const bool active = st != nullptr && st->state == State::kActive;
      // The operator lets go of the deadman while the box is in FAULT (a reset is
      // refused while it is pressed) and takes it again once the box is out of it.
      shape.set_deadman(st == nullptr || st->state != State::kFault);
      if (active && !was_active) {
        shape.start(master_node->time_s(), master_node->device().pose());
        std::printf("cutbox-sim: master: box ACTIVE (mode %s) at box cycle %u: shape %s #%zu started\n",
                    cutbox::tools::value_name("Mode", static_cast<int>(st->mode)), st->cycle,
                    cutbox::plant::shape_name(opt.shape), shape.starts());
        std::fflush(stdout);
      }
      was_active = active;
    }

    // Next wake-up: locked on to the box's commands while it talks, else the period grid.
    if (have_cmd && now - last_cmd_us < 2U * period_us) {
      next = got_cmd ? last_cmd_us + period_us + lag_us : now + lag_us;
      next = std::clamp(next, now + lag_us / 2U, now + period_us);
    } else {
      if (regrid) {
        regrid = false;
        next = first_state_us + period_us + lag_us;  // lag after the node's free-running grid
      }
      while (next <= now) {  // free-running: the period grid (the node keeps its frames on it)
        next += period_us;
      }
    }
  }

  // ---- exit
  const double run_s = static_cast<double>(clock.now_us() - t_start) * 1e-6;
  const cutbox::sim::NodeCounters& c = node->counters();
  const cutbox::PortStats& ps = port.stats();
  std::printf(
      "cutbox-sim: %s on %s stopped (%s) after %.1f s: commands valid %u, stale %u, bad %u, old Cycle %u, "
      "not-available %u, Enable = 1 refused (latched safe) %u, bounded %u; answers %u, free-running %u; "
      "BOX_STATUS %u; watchdog trips %u; MAC failures %u, unkeyed %u, KEY_SESSION adopted %u, ignored %u, "
      "KEY_HELLO %u, re-keys %u; "
      "send failures %" PRIu64 ", kernel rx drops %" PRIu64 "; %" PRIu64
      " wake-ups, longest gap %.1f ms "
      "(at %.1f s), longest command wait %.1f ms, most commands in one wake-up %" PRIu64
      "; "
      "%" PRIu64 " frames dropped at boot%s\n",
      master ? "master" : "slave", opt.ifname.c_str(), *stop != 0 ? "signal" : "time limit", run_s, c.rx_valid,
      c.rx_stale, c.rx_bad, c.rx_old_cycle, c.rx_invalid_value, c.enable_refused, c.rx_limited, c.tx_answers,
      c.tx_free_run, c.rx_status, c.watchdog_trips, c.rx_bad_mac, c.rx_unkeyed, c.sessions_adopted, c.rx_key_ignored,
      c.tx_hellos, c.rekeys, tx_failed, ps.rx_kernel_drops, wakes, static_cast<double>(max_gap_us) * 1e-3,
      static_cast<double>(max_gap_at_us) * 1e-6, static_cast<double>(max_read_delay_us) * 1e-3, max_batch,
      dropped_at_boot,
      master ? ("; shapes started " + std::to_string(shape.starts())).c_str()
             : (std::string("; enabling chain ") + (node->chain_closed() ? "closed" : "open") + " (" +
                std::to_string(chain_changes) + " changes)")
                   .c_str());
  if (!opt.stats_json.empty()) {
    std::ofstream out(opt.stats_json);
    out << counters_json(*node, ps, run_s, tx_failed, shape.starts(), chain_changes);
    if (!out) {
      std::fprintf(stderr, "cutbox-sim: cannot write %s\n", opt.stats_json.c_str());
      return 1;
    }
  }
  return 0;
}
