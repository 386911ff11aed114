// cutbox-conformance: checks ONE device node on a bus against
// docs/device_contract.md, acting as the box toward it (usage: kSynopsis
// below). The node must be alone with this tool on IF (no box). The schedule
// of phases the tool plays is plan.h's, the bus session session.h's, the
// checks checks.h's (one .cc per contract area), the text and JSON reports
// report.h's. Exit 0 every check passed; 1 a check failed, the node sent
// nothing, another box is on the bus, IF cannot be opened, the key store
// cannot be used (or holds no key for the role's link); 2 usage. Keys never
// appear in the output (key IDs and fingerprints do).
#include <array>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <string>

#include <sys/random.h>

#include "command_line.h"
#include "conformance/box_end.h"
#include "conformance/checks.h"
#include "conformance/plan.h"
#include "conformance/report.h"
#include "conformance/session.h"
#include "cutbox/core.h"
#include "key_store.h"
#include "rt_setup.h"
#include "sim/node_contract.h"
#include "socketcan_port.h"
#include "stop_signal.h"
#include "tools/tool_support.h"

namespace {

namespace cli = cutbox::cli;
namespace conf = cutbox::conformance;
namespace tools = cutbox::tools;

constexpr const char* kTool = "cutbox-conformance";

constexpr const char* kSynopsis =
    "cutbox-conformance --role master|slave --if IF [--seconds N]\n"
    "                   [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]\n"
    "                   [--probe-N F] [--json FILE] [--priority N]\n"
    "                   [--node-force-limit N] [--node-torque-limit NM] [--node-rate-limit N_PER_S]\n"
    "                   [--node-torque-rate-limit NM_PER_S] [--keys PATH]";

constexpr const char* kDescription =
    "  Acts as the box toward ONE node on IF (nothing else may command it) and checks it\n"
    "  against docs/device_contract.md: frames, counters, values, answers, rates, HOLD,\n"
    "  'not available', safe until Enable = 0, the Cycle rule, the node's own limits and\n"
    "  its watchdog when the box falls silent, and authentication: it answers the node's\n"
    "  KEY_HELLO, seals its commands and verifies the node's states, forges and replays\n"
    "  commands and KEY_SESSIONs (checks hello, mac, replay_cmd, replay_key_session,\n"
    "  old_session). One line per check.";

constexpr const char* kFooter =
    "Exit 0: conforming; 1: a check failed (or no node, another box on the bus, a key store that\n"
    "cannot be used or holds no key for the role's link); 2: usage.";

/// The options CLI11 takes as text, judged as the tool always judged them
/// (tools::parse_double / parse_u64, the same ranges and messages).
struct Texts {
  std::string role;
  std::string seconds;
  std::string watchdog_ms;
  std::string probe_N;
  std::string priority;
  std::string force;
  std::string torque;
  std::string rate;
  std::string torque_rate;
};

/// The first range violation among the numeric options given, "" when none.
std::string check_numbers(const CLI::App& app, const Texts& t, conf::Options* o) {
  const auto given = [&app](const char* flag) { return app.get_option(flag)->count() > 0; };
  const auto wants = [](const char* flag, const char* range, const std::string& v) {
    return std::string(flag) + " wants " + range + ", got '" + v + "'";
  };
  struct Real {
    const char* flag;
    const std::string& text;
    double lo;
    double hi;
    const char* range;
    double* out;
  };
  const Real reals[] = {
      {"--seconds", t.seconds, 0.1, 3600.0, "0.1..3600", &o->answer_s},
      {"--probe-N", t.probe_N, 0.1, 20.0, "0.1..20 N", &o->probe_N},
      {"--node-force-limit", t.force, 0.1, 1000.0, "0.1..1000 N", &o->node_force_N},
      {"--node-torque-limit", t.torque, 0.01, 100.0, "0.01..100 Nm", &o->node_torque_Nm},
      {"--node-rate-limit", t.rate, 1.0, 1e6, "1..1000000 N/s", &o->node_rate_Nps},
      {"--node-torque-rate-limit", t.torque_rate, 0.1, 1e5, "0.1..100000 Nm/s", &o->node_torque_rate_Nmps},
  };
  for (const Real& r : reals) {
    if (given(r.flag) && !tools::parse_double(r.text.c_str(), r.lo, r.hi, r.out)) {
      return wants(r.flag, r.range, r.text);
    }
  }
  std::uint64_t n = 0;
  if (given("--watchdog-ms")) {
    if (!tools::parse_u64(t.watchdog_ms.c_str(), 1, 60000, &n)) {
      return wants("--watchdog-ms", "1..60000", t.watchdog_ms);
    }
    o->watchdog_ms = static_cast<std::uint32_t>(n);
  }
  if (given("--priority")) {
    if (!tools::parse_u64(t.priority.c_str(), 0, 98, &n)) {
      return wants("--priority", "0..98", t.priority);
    }
    o->priority = static_cast<int>(n);
  }
  return "";
}

/// -1: go on; else the exit code (0 after --help or --version, 2 on a usage error).
int parse_args(int argc, char** argv, conf::Options* o) {
  const auto app = cli::make_app(kTool, kSynopsis, kDescription, kFooter);
  Texts t;
  app->add_option("--role", t.role, "the node's role (required)")->type_name("master|slave");
  app->add_option("--if", o->ifname, "the CAN FD interface the node is on, alone with this tool (required)")
      ->type_name("IF");
  app->add_option("--seconds", t.seconds, "length of the answer phase (default 3; 0.1..3600)")->type_name("N");
  tools::add_params_options(*app, &o->params, "the node's");  // the parameters it is set up for
  app->add_option("--watchdog-ms", t.watchdog_ms,
                  "the node watchdog to hold it to (default: the contract's for the parameters:\n"
                  "20 ms at 1 kHz, max(100 ms, 2.5 x box timeout) beyond; 1..60000)")
      ->type_name("N");
  app->add_option("--probe-N", t.probe_N,
                  "probe force along +x (default 1 N; small on purpose: it moves the device for\n"
                  "0.25 s; 0.1..20)")
      ->type_name("F");
  app->add_option("--json", o->json, "the checks and measured values as JSON")->type_name("FILE");
  app->add_option("--priority", t.priority, "SCHED_FIFO priority 1..98 of the tool's loop, as the box's (default 0)")
      ->type_name("N");
  app->add_option("--node-force-limit", t.force,
                  "the force norm the node declares it never applies beyond (default: the\n"
                  "reference node's, master 15, slave 40; 0.1..1000 N); the tool commands twice it\n"
                  "(it moves the device for a few tens of ms)")
      ->type_name("N");
  app->add_option("--node-torque-limit", t.torque,
                  "the same for |yaw torque| (default: master 1.5, slave 3; 0.01..100)")
      ->type_name("NM");
  app->add_option("--node-rate-limit", t.rate,
                  "the force rate the node declares (default: master 1000, slave 2000;\n"
                  "1..1000000 N/s); the tool ramps at twice it")
      ->type_name("N_PER_S");
  app->add_option("--node-torque-rate-limit", t.torque_rate,
                  "the same for the torque rate (default: master 100, slave 200; 0.1..100000 Nm/s)")
      ->type_name("NM_PER_S");
  app->add_option("--keys", o->keys_path,
                  "the link key store the node holds its key from (cutbox-keys; owner-only unless\n"
                  "it is exactly the TEST store); default: the public TEST keys")
      ->type_name("PATH");
  const int rc = cli::parse(*app, argc, argv);
  if (rc >= 0) {
    return rc;
  }
  const bool role_given = app->get_option("--role")->count() > 0;
  if (role_given && t.role != "master" && t.role != "slave") {
    return cli::usage_error(*app, "--role wants master or slave, got '" + t.role + "'");
  }
  o->master = t.role == "master";
  const std::string bad = check_numbers(*app, t, o);
  if (!bad.empty()) {
    return cli::usage_error(*app, bad);
  }
  if (app->get_option("--keys")->count() > 0 && o->keys_path.empty()) {
    return cli::usage_error(*app, "--keys wants a file");
  }
  if (!role_given) {
    return cli::usage_error(*app, "--role is required");
  }
  if (o->ifname.empty()) {
    return cli::usage_error(*app, "--if is required");
  }
  return -1;
}

/// The line before the run: what the node is held to and on which keys.
void print_header(const conf::Options& opt, const conf::Role& role, const conf::Plan& plan, const std::string& note,
                  std::uint8_t key_id, const std::string& key_fp) {
  std::printf("cutbox-conformance: %s node on %s: period %" PRIu64
              " us, node watchdog %u ms (%s), probe %.1f N "
              "along +x; node limits %.3g N, %.3g Nm, %.4g N/s, %.4g Nm/s (%s); parameters: %s; %s link key ID %u "
              "(fingerprint %s) from %s\n",
              role.name(), opt.ifname.c_str(), plan.period_us, plan.wd_ms,
              opt.watchdog_ms > 0 ? "given" : "contract default", opt.probe_N, plan.lim_f, plan.lim_m, plan.lim_r,
              plan.lim_tr, opt.limits_declared() ? "declared" : "reference defaults", note.c_str(),
              cutbox::link_name(role.link), static_cast<unsigned>(key_id), key_fp.c_str(),
              opt.keys_path.empty() ? "the public TEST keys" : opt.keys_path.c_str());
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  conf::Options opt;
  const int rc = parse_args(argc, argv, &opt);
  if (rc >= 0) {
    return rc;
  }
  tools::LoadedParams lp;
  std::string err;
  if (!tools::load_params(opt.params, &lp, &err)) {
    std::fprintf(stderr, "%s\ncutbox-conformance: cannot use the parameters\n", err.c_str());
    return 1;
  }
  const std::uint32_t wd_ms = opt.watchdog_ms > 0 ? opt.watchdog_ms : cutbox::sim::contract_watchdog_ms(lp.params);
  const conf::Role role(opt.master);

  // ---- the link key (the box's end of the node's link) and the Sessions
  tools::LoadedKeys keys;
  if (!tools::load_keys(opt.keys_path, &keys, &err)) {
    std::fprintf(stderr, "%s\ncutbox-conformance: cannot use the key store\n", err.c_str());
    return 1;
  }
  if (!keys.store.link(role.link).present) {
    std::fprintf(stderr, "cutbox-conformance: %s holds no %s link key\n", opt.keys_path.c_str(),
                 cutbox::link_name(role.link));
    return 1;
  }
  const std::string keys_warning = tools::test_keys_warning(kTool, keys);
  if (!keys_warning.empty()) {
    std::fprintf(stderr, "%s\n", keys_warning.c_str());
  }
  std::string key_fp;
  {
    cutbox::KeyRing ring(keys.store);
    key_fp = ring.fingerprint_hex(role.link);
  }
  conf::BoxEnd box(role.link, keys.store);
  cutbox::auth::wipe(&keys.store, sizeof keys.store);
  std::array<std::uint64_t, 4> random{};
  if (getrandom(random.data(), sizeof random, 0) != static_cast<ssize_t>(sizeof random)) {
    std::fprintf(stderr, "cutbox-conformance: getrandom: %s\n", std::strerror(errno));
    return 1;
  }
  conf::Sessions sessions;
  sessions.a = random[0];
  sessions.b = random[1];
  sessions.c = random[2];
  sessions.forger = random[3];

  cutbox::RtSetup rt;  // before the socket opens: mlockall takes a while under user-mode-linux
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
  cutbox::SocketCanConfig pc;
  pc.ifname = opt.ifname;
  pc.bus_index = opt.master ? cutbox::kBusMaster : cutbox::kBusSlave;
  // The node's states and KEY_HELLO; its command and KEY_SESSION only from another box.
  pc.rx_ids = {role.state_def->id, cutbox::proto::message(role.cmd_msg).id, cutbox::proto::message(role.hello_msg).id,
               cutbox::proto::kIdKeySession};
  pc.rx_id_count = 4;
  pc.error_frames = false;
  cutbox::SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-conformance: %s\n", err.c_str());
    return 1;
  }
  if (!cutbox::install_stop_handlers(&err)) {
    std::fprintf(stderr, "cutbox-conformance: %s\n", err.c_str());
    return 1;
  }

  const conf::Plan plan = conf::make_plan(opt, role, lp.params, wd_ms);
  print_header(opt, role, plan, lp.note, box.key_id(), key_fp);
  conf::BusSession session(plan, role, opt.probe_N, box, port, sessions);
  if (!session.run(cutbox::stop_flag())) {
    std::fprintf(stderr, "cutbox-conformance: interrupted\n");
    return 1;
  }

  const bool cell = lp.params.image.target == cutbox::kImageTargetCell;
  const conf::Report report = conf::evaluate(opt, role, plan, session.record(), cell, box.key_id());
  print_text(report, stdout);
  if (!opt.json.empty() && !conf::write_json(report, opt.json, &err)) {
    std::fprintf(stderr, "cutbox-conformance: %s\n", err.c_str());
    return 1;
  }
  return report.pass() ? 0 : 1;
}
