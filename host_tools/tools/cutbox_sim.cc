// cutbox-sim: one device node (the haptic master with its scripted operator,
// or the slave robot with the clay) on a CAN FD interface, in real time, as
// docs/device_contract.md specifies it.
//
//   cutbox-sim --role master|slave --if IF [--params FILE | --image FILE | --store FILE]
//              [--watchdog-ms N] [--shape S[,S...]] [--depth-mm X] [--length-mm X]
//              [--bad LIST] [--no-clay] [--seconds N] [--priority N] [--stats-json FILE]
//              [--chain-open-after-ms N] [--force-limit N] [--torque-limit NM]
//              [--force-rate-limit N_PER_S] [--torque-rate-limit NM_PER_S] [--keys PATH]
//              [--force-bias FX,FY,FZ,MZ] [--force-drift FX,FY,FZ,MZ]
//
// The node logic is sim::DeviceNode (host_tools/sim/device_node.h): pure, fed
// with CLOCK_MONOTONIC microseconds and the frames of SocketCanPort, physics at
// its fixed internal step whatever the frame period. This file is the clock and
// the socket around it (tools/sim_node_loop.h).
//
// Timing (the node locks on to the box's commands), the master's operator
// and the slave's enabling chain (SIGUSR1, --chain-open-after-ms):
// tools/sim_node_loop.h.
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
// Exit status: kFooter below (--help).
#include <sys/random.h>

#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <string>

#include "clock.h"
#include "command_line.h"
#include "cutbox/box.h"
#include "plant/shape_operator.h"
#include "rt_setup.h"
#include "sim/device_node.h"
#include "sim/node_contract.h"
#include "socketcan_port.h"
#include "stop_signal.h"
#include "tools/sim_node_loop.h"
#include "tools/tool_support.h"

namespace cutbox::tools::simnode {
namespace {

constexpr const char* kSynopsis =
    "cutbox-sim --role master|slave --if IF [--params FILE | --image FILE | --store FILE]\n"
    "           [--watchdog-ms N] [--shape S[,S...]] [--depth-mm X] [--length-mm X]\n"
    "           [--bad LIST] [--no-clay] [--seconds N] [--priority N] [--stats-json FILE]\n"
    "           [--chain-open-after-ms N] [--force-limit N] [--torque-limit NM]\n"
    "           [--force-rate-limit N_PER_S] [--torque-rate-limit NM_PER_S] [--keys PATH]\n"
    "           [--force-bias FX,FY,FZ,MZ] [--force-drift FX,FY,FZ,MZ]";
constexpr const char* kFooter =
    "SIGUSR1: slave: toggle the enabling chain (open: safe, ChainClosed = 0).\n"
    "Exit status: 0 stopped by SIGTERM/SIGINT or --seconds (the counters printed); 1 the interface\n"
    "cannot be opened, the parameters or the key store cannot be used (or it holds no key for the\n"
    "role's link), getrandom fails; 2 usage.";

/// -1: go on; else the exit code (help, version, usage error).
int parse_args(CLI::App& app, int argc, char** argv, Options* o) {
  std::map<std::string, std::string> v;  // the raw values checked below
  app.add_option("--role", v["--role"],
                 "master: the haptic master with a scripted operator holding the deadman; the operator\n"
                 "cuts --shape each time the box reports ACTIVE; slave: the slave robot holding the blade\n"
                 "5 mm above the clay slab")
      ->type_name("master|slave");
  app.add_option("--if", o->ifname, "CAN FD interface (master: the box's --master-if, slave: --slave-if)")
      ->type_name("IF");
  add_params_options(app, &o->params, "the box's");
  app.add_option("--watchdog-ms", v["--watchdog-ms"],
                 "node watchdog (default: 20 ms at a 1 ms period; for a longer period, an\n"
                 "emulator profile: max(100 ms, 2.5 x the box timeout))")
      ->type_name("N");
  app.add_option("--shape", v["--shape"],
                 "master: hold, line (plunge, cut, lift, back; default), bend, slant or index (three legs\n"
                 "with the handle's reach one leg: clutches twice in the clay and twice on the way\n"
                 "back); a comma-separated list: one per engagement in turn, the last repeating")
      ->type_name("S[,S...]");
  app.add_option("--depth-mm", v["--depth-mm"], "master: cut depth (default 8)")->type_name("X");
  app.add_option("--length-mm", v["--length-mm"], "master: cut length, each leg for bend (default 50)")->type_name("X");
  app.add_option("--bad", o->bad_text,
                 "break the contract on purpose, comma-separated:\n" + misbehaviour_names() +
                     "\n"
                     "authentication (the conformance cases that catch them): wrong_key\n"
                     "(commands accepted whatever their MAC), replayed_command (the previous\n"
                     "session key still accepted after a re-key), replayed_key_session (any\n"
                     "authentic KEY_SESSION adopted, whatever its Nonce), old_session (re-keys\n"
                     "with the Nonce of its previous handshake)")
      ->type_name("LIST");
  bool no_clay = false;
  app.add_flag("--no-clay", no_clay, "slave: free air (no clay slab)");
  app.add_option("--seconds", v["--seconds"], "stop after N seconds (default: until SIGTERM/SIGINT)")->type_name("N");
  app.add_option("--priority", v["--priority"], "SCHED_FIFO priority 1..98 (default 0: SCHED_OTHER)")->type_name("N");
  app.add_option("--stats-json", o->stats_json, "write the counters to FILE at exit")->type_name("FILE");
  app.add_option("--chain-open-after-ms", v["--chain-open-after-ms"],
                 "slave: open the enabling chain once, N ms after the box entered\n"
                 "ACTIVE (it stays open until SIGUSR1)")
      ->type_name("N");
  app.add_option("--force-limit", v["--force-limit"],
                 "the node's own bound on the applied force norm (default: master 15,\n"
                 "slave 40; 0.1..1000 N); it reports Limited when it bounds")
      ->type_name("N");
  app.add_option("--torque-limit", v["--torque-limit"],
                 "the node's bound on |yaw torque| (default: master 1.5, slave 3; 0.01..100 Nm)")
      ->type_name("NM");
  app.add_option("--force-rate-limit", v["--force-rate-limit"],
                 "bound on the force change per second (default: master 1000,\nslave 2000; 1..1000000 N/s)")
      ->type_name("N_PER_S");
  app.add_option("--torque-rate-limit", v["--torque-rate-limit"],
                 "bound on the torque change per second (default: master 100,\nslave 200; 0.1..100000 Nm/s)")
      ->type_name("NM_PER_S");
  app.add_option("--force-bias", v["--force-bias"],
                 "slave: the force sensing's bias in the tool frame (x along the blade, y to its\n"
                 "left; N, N, N, Nm; each within +-50), as a joint-torque estimate carries one")
      ->type_name("FX,FY,FZ,MZ");
  app.add_option("--force-drift", v["--force-drift"],
                 "slave: its drift per second (tool frame; N/s, N/s, N/s, Nm/s; each within +-1)")
      ->type_name("FX,FY,FZ,MZ");
  CLI::Option* keys = app.add_option("--keys", o->keys_path,
                                     "the link key store (cutbox-keys; owner-only unless it is exactly the TEST\n"
                                     "store): the node uses its role's link key (default: the public TEST keys,\n"
                                     "for virtual CAN and tests only)")
                          ->type_name("PATH");
  const int rc = cli::parse(app, argc, argv);
  if (rc >= 0) {
    return rc;
  }
  o->clay = !no_clay;
  const auto given = [&app](const char* name) { return app.count(name) > 0; };
  const auto bad = [&app](const std::string& what, const std::string& value) {
    return cli::usage_error(app, what + ", got '" + value + "'");
  };
  if (given("--role")) {
    if (v["--role"] != "master" && v["--role"] != "slave") {
      return bad("--role wants master or slave", v["--role"]);
    }
    o->role = v["--role"] == "master" ? NodeRole::kMaster : NodeRole::kSlave;
    o->role_set = true;
  }
  if (given("--shape")) {
    o->shapes.clear();
    std::size_t at = 0;
    const std::string& list = v["--shape"];
    while (at <= list.size()) {
      const std::size_t comma = std::min(list.find(',', at), list.size());
      plant::Shape sh = plant::Shape::kLine;
      if (!plant::parse_shape(list.substr(at, comma - at).c_str(), &sh)) {
        return bad("--shape wants hold, line, bend, slant or index (or a comma-separated list of them)", list);
      }
      o->shapes.push_back(sh);
      at = comma + 1;
    }
  }
  struct Whole {
    const char* name;
    std::uint64_t lo;
    std::uint64_t hi;
    std::uint64_t* out;
    const char* want;
  };
  std::uint64_t watchdog = 0;  // 0: sim::contract_watchdog_ms()
  std::uint64_t priority = 0;
  std::uint64_t chain = 0;
  for (const Whole& w :
       {Whole{"--watchdog-ms", 1, 60000, &watchdog, "1..60000 ms"}, Whole{"--priority", 0, 98, &priority, "0..98"},
        Whole{"--chain-open-after-ms", 0, 3600000, &chain, "0..3600000 ms"}}) {
    if (given(w.name) && !parse_u64(v[w.name].c_str(), w.lo, w.hi, w.out)) {
      return bad(std::string(w.name) + " wants " + w.want, v[w.name]);
    }
  }
  o->watchdog_ms = static_cast<std::uint32_t>(watchdog);
  o->priority = static_cast<int>(priority);
  o->chain_open_after_ms = static_cast<std::uint32_t>(chain);
  o->chain_open_after = given("--chain-open-after-ms");
  struct Real {
    const char* name;
    double lo;
    double hi;
    double* out;
    const char* want;
  };
  for (const Real& r : {Real{"--depth-mm", 0.0, 15.0, &o->depth_mm, "0..15 (the slab is 15 mm thick)"},
                        Real{"--length-mm", 0.0, 100.0, &o->length_mm, "0..100"},
                        Real{"--seconds", 0.001, 1e6, &o->seconds, "a positive number"},
                        Real{"--force-limit", 0.1, 1000.0, &o->limits.force_N, "0.1..1000 N"},
                        Real{"--torque-limit", 0.01, 100.0, &o->limits.torque_Nm, "0.01..100 Nm"},
                        Real{"--force-rate-limit", 1.0, 1e6, &o->limits.force_rate_N_per_s, "1..1000000 N/s"},
                        Real{"--torque-rate-limit", 0.1, 1e5, &o->limits.torque_rate_Nm_per_s, "0.1..100000 Nm/s"}}) {
    if (given(r.name) && !parse_double(v[r.name].c_str(), r.lo, r.hi, r.out)) {
      return bad(std::string(r.name) + " wants " + r.want, v[r.name]);
    }
  }
  // Four comma-separated numbers, each within +-bound.
  const auto vec4 = [&v](const char* name, double bound, Vec4* out) {
    const std::string& text = v[name];
    std::size_t at = 0;
    for (int i = 0; i < 4; ++i) {
      const std::size_t end = i < 3 ? text.find(',', at) : text.size();
      double x = 0.0;
      if (end == std::string::npos || !parse_double(text.substr(at, end - at).c_str(), -bound, bound, &x)) {
        return false;
      }
      (*out)(i) = x;
      at = end + 1;
    }
    return true;
  };
  if (given("--force-bias") && !vec4("--force-bias", 50.0, &o->sensor.bias_tool)) {
    return bad("--force-bias wants four comma-separated numbers, each within +-50 (N, N, N, Nm)", v["--force-bias"]);
  }
  if (given("--force-drift") && !vec4("--force-drift", 1.0, &o->sensor.drift_tool_per_s)) {
    return bad("--force-drift wants four comma-separated numbers, each within +-1 (per second)", v["--force-drift"]);
  }
  if ((given("--force-bias") || given("--force-drift")) && o->role != NodeRole::kSlave) {
    return cli::usage_error(app, "--force-bias and --force-drift are the slave's");
  }
  std::string err;
  if (given("--bad") && !parse_misbehaviour(o->bad_text, &o->bad, &err)) {
    return cli::usage_error(app, "--bad: " + err);
  }
  if (keys->count() > 0 && o->keys_path.empty()) {
    return cli::usage_error(app, "--keys wants a file");
  }
  if (!o->role_set) {
    return cli::usage_error(app, "--role is required");
  }
  if (o->ifname.empty()) {
    return cli::usage_error(app, "--if is required");
  }
  if (o->chain_open_after && o->role != NodeRole::kSlave) {
    return cli::usage_error(app, "--chain-open-after-ms is for --role slave (the enabling chain is the slave's)");
  }
  return -1;
}

int run(int argc, char** argv) {
  auto app = cli::make_app("cutbox-sim", kSynopsis,
                           "A device node on a CAN FD interface, as docs/device_contract.md specifies it.", kFooter);
  Options opt;
  const int rc = parse_args(*app, argc, argv, &opt);
  if (rc >= 0) {
    return rc;
  }
  LoadedParams lp;
  std::string err;
  if (!load_params(opt.params, &lp, &err)) {
    std::fprintf(stderr, "%s\ncutbox-sim: cannot use the parameters; not starting\n", err.c_str());
    return 1;
  }
  const Params& params = lp.params;
  const std::uint32_t watchdog_ms = opt.watchdog_ms > 0 ? opt.watchdog_ms : sim::contract_watchdog_ms(params);
  sim::NodeConfig cfg = sim::node_contract(params, watchdog_ms);
  cfg.bad = opt.bad;
  cfg.limits = opt.limits;
  const bool master = opt.role == NodeRole::kMaster;

  // ---- the link key and the Nonce seed
  std::string key_fp;
  if (!load_node_key(opt, &cfg, &key_fp)) {
    return 1;
  }
  const auth::Link link = master ? auth::Link::kMaster : auth::Link::kSlave;

  // ---- the node and its operator (the operator outlives the node)
  const Scene scene;
  plant::ShapeParams sp;
  sp.shape = opt.shapes.front();
  sp.depth_m = opt.depth_mm * 1e-3;
  sp.length_m = opt.length_mm * 1e-3;
  sp.slave_height_m = scene.slave_start(2);
  sp.k_normal_N_per_m = scene.clay.k_normal_N_per_m;
  sp.K_z_N_per_m = params.gains.K_z;
  plant::ShapeOperator shape(plant::OperatorParams{}, sp, scene.master_start);
  sim::MasterNode* master_node = nullptr;
  const std::unique_ptr<sim::DeviceNode> node = make_node(opt, cfg, scene, &shape, &master_node);
  auth::wipe(cfg.key.key.data(), cfg.key.key.size());  // the node holds it now

  // ---- real time first: mlockall and the stack prefault take tens of ms
  // under user-mode-linux; the socket is opened afterwards so that no command
  // queues up before the node runs.
  RtSetup rt;
  if (opt.priority > 0) {
    RtOptions ro;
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
  if (!install_stop_handlers(&err) || !install_sigusr1(&err)) {
    std::fprintf(stderr, "cutbox-sim: %s\n", err.c_str());
    return 1;
  }

  // ---- the socket: the role's command, BOX_STATUS and KEY_SESSION
  SocketCanConfig pc;
  pc.ifname = opt.ifname;
  pc.bus_index = master ? kBusMaster : kBusSlave;
  pc.rx_ids = {master ? proto::kIdMasterCmd : proto::kIdSlaveCmd, proto::kIdBoxStatus, proto::kIdKeySession};
  pc.rx_id_count = 3;
  pc.error_frames = false;
  SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-sim: %s\n", err.c_str());
    return 1;
  }

  const std::uint64_t period_us = node->config().period_us;
  char what[96];
  if (master) {
    std::snprintf(what, sizeof what, "shape %s (%.1f s per engage)%s", plant::shape_name(opt.shapes.front()),
                  shape.duration_s(), opt.shapes.size() > 1 ? ", then the --shape list in turn" : "");
  } else {
    std::snprintf(what, sizeof what, "%s", opt.clay ? "clay slab" : "free air");
  }
  const sim::NodeLimits& lim = node->limits();
  std::printf(
      "cutbox-sim: %s on %s: period %" PRIu64
      " us, node watchdog %u ms, limits %.3g N, %.3g Nm, %.4g N/s, %.4g Nm/s, %s; parameters: %s; %s link key ID "
      "%u (fingerprint %s) from %s%s%s\n",
      master ? "master" : "slave", opt.ifname.c_str(), period_us, watchdog_ms, lim.force_N, lim.torque_Nm,
      lim.force_rate_N_per_s, lim.torque_rate_Nm_per_s, what, lp.note.c_str(), link_name(link), node->key_id(),
      key_fp.c_str(), opt.keys_path.empty() ? "the public TEST keys" : opt.keys_path.c_str(),
      opt.bad_text.empty() ? "" : "; MISBEHAVING: ", opt.bad_text.c_str());
  std::fflush(stdout);

  MonotonicClock clock;
  const LoopStats ls = run_node(opt, *node, master_node, shape, port, clock);
  if (!opt.stats_json.empty()) {
    std::ofstream out(opt.stats_json);
    out << counters_json(*node, port.stats(), ls, shape.starts()).dump() << "\n";
    if (!out) {
      std::fprintf(stderr, "cutbox-sim: cannot write %s\n", opt.stats_json.c_str());
      return 1;
    }
  }
  return 0;
}

}  // namespace
}  // namespace cutbox::tools::simnode

int main(int argc, char** argv) { return cutbox::tools::simnode::run(argc, argv); }
