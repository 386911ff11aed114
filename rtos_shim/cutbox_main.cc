// cutbox: the box's daemon, and its composition root (issue 3). Every object of
// the daemon is built here, once, before the loop; nothing else is global
// except the stop flag a signal handler must reach (stop_signal.h).
//
// Usage:
//   cutbox --master-if IF --slave-if IF [--params FILE | --store FILE]
//          [--trace-if IF] [--console-if IF] [--priority N] [--cpu N]
//          [--cycles N] [--stats-json FILE] [--null-port] [--emulator] [--keys FILE]
//
// Start: parameters (a TOML source through load_param_source(), or the A/B
// store through load_boot_params(), read once) and the core's verdict on them
// -> the link keys (below) -> the boot's Session (64 bits from getrandom(2), see below) -> the Box ->
// with --emulator, the link kind of every interface -> ports (SocketCAN, or
// LoopbackPort with --null-port) -> signal handlers -> sd_notify -> RT setup
// and its report -> the loop (BoxLoop) -> at the end, safe commands, the
// statistics, exit 0. The period is the parameters' loop.period_us.
//
// Image targets and real time (issue 11; CONTROL_SPEC 7 "Image and start-up"):
// an image names its target, image.target cell (0) or emulator (1). Without
// --emulator an emulator image boots into FAULT(PARAM_INVALID, TARGET 0x0109)
// (the core decides; the daemon says so at start), and a cell image that
// boots needs real time: SCHED_FIFO and mlockall must succeed (else exit 3,
// before the loop: no frame sent), and --priority 0 is a bad flag (exit 2).
// --emulator runs only on virtual CAN links (vcan, vxcan: the kernel's link
// kind, link_kind.h; --null-port has no link at all), accepts either target,
// and keeps today's warnings when real time fails. A box that boots into
// FAULT(PARAM_INVALID) never engages in its life: it runs without real time
// too (with warnings), so that the console and the nodes see the FAULT.
//
// The Session (CONTROL_SPEC 7 "Requests"): every request but DISENGAGE must
// carry it, so a request recorded in an earlier boot is refused
// (REFUSED_SESSION). It comes from getrandom(2) without GRND_NONBLOCK: at boot
// the call waits until the kernel's pool is initialised (on any modern system
// it already is), never a predictable value; if the call fails the daemon
// refuses to start. 0 is drawn again (it is what a console that knows no
// Session sends). The Session is printed at start: it is no secret (BOX_STATUS
// page 1 carries it); keys are.
//
// Link keys (issue 12; DESIGN.md "Security profile", drivers/key_store.h): read
// once at start, from --keys FILE, else from $CREDENTIALS_DIRECTORY/cutbox.keys
// when that variable is set (systemd's LoadCredential=cutbox.keys:..., what
// config/cutbox.service does), else, with --emulator only, the fixed public TEST
// keys (a warning on stderr names them public). Without any of these the daemon
// refuses to start (exit 4), and so it does for a store holding a TEST key
// without --emulator (anyone can forge frames with them). A store that does
// not load (missing, mode with group or other bits, a bad line) is exit 1 with
// the loader's message (the line and field, never a key). The TEST store alone
// is accepted whatever its file mode (its keys are public: config/test.keys is
// 0644 in a checkout; load_key_store_test_exempt()). The keys go into a KeyRing
// built before the Box and destroyed after it (BoxConfig::mac = its provider,
// BoxConfig::key_id from the store); the store's copy is wiped. At start the
// daemon prints each link's key ID and fingerprint, never a key.
//
// Buses: MASTER_* on --master-if, SLAVE_* on --slave-if (the same name: one
// shared bus), OPERATOR_CMD on the bus named by bus.console_bus (0 master, 1
// slave, 2 --console-if, an interface of its own: required then, refused
// otherwise). Every read interface receives every ID of the protocol table, so
// a frame on the wrong interface or with an ID only the box sends (another
// sender) is judged, not filtered away; unknown IDs are filtered by the kernel.
//
// After any start the box is in IDLE (or in FAULT, e.g. PARAM_INVALID from a bad
// store): the core guarantees it (requests in BOOT are not consumed, and one
// made for an earlier boot carries another Session), and the daemon never
// sends a request itself.
//
// Exit status: 0 after a stop request or --cycles; 2 bad flags (usage on
// stderr), including --console-if missing or given against the image's
// bus.console_bus and --priority 0 with a cell image without --emulator; 1 bad
// parameter source (every error printed), no Session from the OS random
// source, an interface that is missing, down or not CAN FD, --emulator on a
// link that is not virtual CAN, a key store that does not load, or another
// start-up failure; 3 real time refused: a cell image without --emulator and
// SCHED_FIFO or mlockall failed (each failure named with its errno; no frame
// sent); 4 no usable link keys: neither --keys nor $CREDENTIALS_DIRECTORY
// without --emulator, or the public TEST keys without --emulator (before the
// Session is drawn and any socket opened: no frame sent).
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "box_loop.h"
#include "clock.h"
#include "cutbox/box.h"
#include "cutbox/core.h"
#include "cutbox/envelope.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/params_generated.h"
#include "key_store.h"
#include "link_kind.h"
#include "loop_report.h"
#include "loopback_port.h"
#include "os_error.h"
#include "param_store.h"
#include "params/param_source.h"
#include "periodic_loop.h"
#include "rt_setup.h"
#include "sd_notify.h"
#include "session.h"
#include "socketcan_port.h"
#include "stop_signal.h"

namespace {

using cutbox::Box;
using cutbox::BoxConfig;
using cutbox::Params;

struct Options {
  std::string master_if;
  std::string slave_if;
  std::string trace_if;
  std::string console_if;
  std::string params_path;
  std::string store_path;
  std::string stats_json;
  std::string keys_path;
  int priority = 80;
  int cpu = -1;
  std::uint64_t cycles = 0;
  bool null_port = false;
  bool emulator = false;
};

// Exit status of a real-time refusal (documented in docs/daemon.md).
constexpr int kExitRealTime = 3;
// Exit status when there are no link keys a cell may use (none given, or the TEST keys).
constexpr int kExitNoKeys = 4;
// The credential's name in $CREDENTIALS_DIRECTORY (config/cutbox.service, LoadCredential=).
constexpr const char* kCredentialName = "cutbox.keys";

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox --master-if IF --slave-if IF [--params FILE | --store FILE] [--trace-if IF]\n"
               "              [--console-if IF] [--priority N] [--cpu N] [--cycles N] [--stats-json FILE]\n"
               "              [--null-port] [--emulator] [--keys FILE]\n"
               "  --master-if IF     CAN FD interface of the haptic master (e.g. can0, vcan0)\n"
               "  --slave-if IF      CAN FD interface of the slave robot; the same as --master-if: one shared bus\n"
               "  --params FILE      parameter source (TOML values over config/params.toml defaults)\n"
               "  --store FILE       boot from the A/B parameter store (read once at start)\n"
               "                     (neither: the schema defaults)\n"
               "  --trace-if IF      send BOX_TRACE on its own interface (default: on the master bus)\n"
               "  --console-if IF    the console's own interface: required when the image's bus.console_bus\n"
               "                     is 2, refused otherwise (0: the console on the master bus, 1: the slave bus)\n"
               "  --priority N       SCHED_FIFO priority 1..98 (default 80; 99 is the kernel's);\n"
               "                     0: stay SCHED_OTHER (only with --emulator or an image that does not boot)\n"
               "  --cpu N            pin the loop to CPU N\n"
               "  --cycles N         stop after N cycles (tests, benchmarks); default: until SIGTERM/SIGINT\n"
               "  --stats-json FILE  write the loop statistics (latency histograms) to FILE at exit\n"
               "  --null-port        in-process ports instead of SocketCAN (no bus): measures the loop on a\n"
               "                     kernel without CAN; the interface flags are then optional names\n"
               "  --emulator         the emulator (tests, user-mode-linux): boots an image of target emulator,\n"
               "                     runs without real time (warnings); only on virtual CAN links (vcan, vxcan)\n"
               "                     or --null-port. Never on a cell\n"
               "  --keys FILE        the link key store (cutbox-keys; owner-only mode). Default:\n"
               "                     $CREDENTIALS_DIRECTORY/cutbox.keys (systemd LoadCredential=); neither: only\n"
               "                     --emulator runs, on the public TEST keys, else exit 4\n"
               "The period is the parameters' loop.period_us. The box starts in IDLE (or FAULT) and never\n"
               "engages by itself. Its Session (64 bits from getrandom(2)) is printed at start. A cell image\n"
               "without --emulator needs SCHED_FIFO and mlockall: else exit 3, before any frame is sent.\n"
               "Key IDs and fingerprints of the link keys are printed at start, never the keys.\n");
}

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox: %s\n", msg.c_str());
  print_usage(stderr);
  return 2;
}

bool parse_int(const char* s, long long lo, long long hi, long long* out) {
  if (s == nullptr || *s == '\0') {
    return false;
  }
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(s, &end, 10);
  if (errno != 0 || end == nullptr || *end != '\0' || v < lo || v > hi) {
    return false;
  }
  *out = v;
  return true;
}

// Returns -1 when the options are good, else the exit code (usage printed).
int parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      print_usage(stdout);
      return 0;
    }
    if (a == "--null-port") {
      o->null_port = true;
      continue;
    }
    if (a == "--emulator") {
      o->emulator = true;
      continue;
    }
    const char* flags_with_value[] = {"--master-if", "--slave-if", "--trace-if", "--console-if", "--params", "--store",
                                      "--priority",  "--cpu",      "--cycles",   "--stats-json", "--keys"};
    bool known = false;
    for (const char* f : flags_with_value) {
      known = known || a == f;
    }
    if (!known) {
      return usage_error("unknown argument '" + a + "'");
    }
    if (i + 1 >= argc) {
      return usage_error(a + " needs a value");
    }
    const char* v = argv[++i];
    long long n = 0;
    if (a == "--master-if") {
      o->master_if = v;
    } else if (a == "--slave-if") {
      o->slave_if = v;
    } else if (a == "--trace-if") {
      o->trace_if = v;
    } else if (a == "--console-if") {
      o->console_if = v;
      if (o->console_if.empty()) {
        return usage_error("--console-if needs an interface name");
      }
    } else if (a == "--params") {
      o->params_path = v;
    } else if (a == "--store") {
      o->store_path = v;
    } else if (a == "--stats-json") {
      o->stats_json = v;
    } else if (a == "--keys") {
      o->keys_path = v;
      if (o->keys_path.empty()) {
        return usage_error("--keys needs a key store file");
      }
    } else if (a == "--priority") {
      if (parse_int(v, 99, 99, &n)) {
        return usage_error("--priority 99 is reserved for the kernel's own threads (watchdog, migration): use 1..98");
      }
      if (!parse_int(v, 0, 98, &n)) {
        return usage_error(std::string("--priority wants 0..98, got '") + v + "'");
      }
      o->priority = static_cast<int>(n);
    } else if (a == "--cpu") {
      if (!parse_int(v, 0, 1023, &n)) {
        return usage_error(std::string("--cpu wants a CPU number 0..1023, got '") + v + "'");
      }
      o->cpu = static_cast<int>(n);
    } else {  // --cycles
      if (!parse_int(v, 1, 1000000000000LL, &n)) {
        return usage_error(std::string("--cycles wants a positive number of cycles, got '") + v + "'");
      }
      o->cycles = static_cast<std::uint64_t>(n);
    }
  }
  if (!o->params_path.empty() && !o->store_path.empty()) {
    return usage_error("--params and --store exclude each other");
  }
  if (!o->null_port && (o->master_if.empty() || o->slave_if.empty())) {
    return usage_error("--master-if and --slave-if are required (or --null-port)");
  }
  if (!o->console_if.empty() &&
      (o->console_if == o->master_if || o->console_if == o->slave_if || o->console_if == o->trace_if)) {
    return usage_error("--console-if " + o->console_if +
                       " must be an interface of its own, not the master's, the slave's or the trace's (a console "
                       "on the master or the slave bus is bus.console_bus = 0 or 1, without --console-if)");
  }
  if (o->null_port) {
    if (o->master_if.empty()) {
      o->master_if = "null-master";
    }
    if (o->slave_if.empty()) {
      o->slave_if = "null-slave";
    }
  }
  return -1;
}

// The link keys of this run: a KeyRing that outlives the Box (built before it).
struct LinkKeys {
  std::unique_ptr<cutbox::KeyRing> ring;
  std::string source;  ///< where they came from, for the start-up line
};

// The links whose key in s is its public TEST key ("master, slave"), or "".
std::string test_key_links(const cutbox::KeyStore& s) {
  const cutbox::KeyStore t = cutbox::test_key_store();
  std::string names;
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    if (s.links[i].present && s.links[i].key == t.links[i].key) {
      names += std::string(names.empty() ? "" : ", ") + cutbox::link_name(static_cast<cutbox::auth::Link>(i));
    }
  }
  return names;
}

// --keys FILE, else $CREDENTIALS_DIRECTORY/cutbox.keys, else (--emulator only)
// the TEST keys. Returns -1 with *keys filled, else the exit code (the reason
// printed: the loader's message names the file and the line, never a key).
int load_link_keys(const Options& o, LinkKeys* keys) {
  cutbox::KeyStore store;
  std::string path;
  if (!o.keys_path.empty()) {
    path = o.keys_path;
    keys->source = "--keys " + path;
  } else if (const char* dir = std::getenv("CREDENTIALS_DIRECTORY"); dir != nullptr && *dir != '\0') {
    path = std::string(dir) + "/" + kCredentialName;
    keys->source = std::string("$CREDENTIALS_DIRECTORY/") + kCredentialName + " (" + path + ")";
  }
  if (path.empty()) {
    if (!o.emulator) {
      std::fprintf(stderr,
                   "cutbox: no link keys: give --keys FILE, or start from the unit (LoadCredential=%s:"
                   "/etc/cutbox/cutbox.keys sets $CREDENTIALS_DIRECTORY); 'cutbox-keys generate' and 'cutbox-keys "
                   "install' make them; not starting (exit %d; only --emulator runs on the public TEST keys)\n",
                   kCredentialName, kExitNoKeys);
      return kExitNoKeys;
    }
    store = cutbox::test_key_store();
    keys->source = "the public TEST keys (--emulator without --keys)";
    std::fprintf(stderr,
                 "cutbox: warning: --emulator without --keys or $CREDENTIALS_DIRECTORY: running on the public TEST "
                 "keys (test_key_store(), config/test.keys): anyone can forge frames with them; never on a cell\n");
  } else {
    std::string err;
    if (!cutbox::load_key_store_test_exempt(path, &store, &err)) {
      std::fprintf(stderr, "cutbox: link keys: %s; not starting\n", err.c_str());
      return 1;
    }
    const std::string test = test_key_links(store);
    if (!test.empty() && !o.emulator) {
      cutbox::auth::wipe(&store, sizeof store);
      std::fprintf(stderr,
                   "cutbox: link keys %s: the public TEST keys (%s) are refused without --emulator (anyone can forge "
                   "frames with them); install keys made by 'cutbox-keys generate'; not starting (exit %d)\n",
                   path.c_str(), test.c_str(), kExitNoKeys);
      return kExitNoKeys;
    }
    if (!test.empty()) {
      std::fprintf(stderr,
                   "cutbox: warning: link keys %s: the public TEST keys (%s): anyone can forge frames with them "
                   "(--emulator only)\n",
                   path.c_str(), test.c_str());
    }
  }
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    if (!store.links[i].present) {
      std::fprintf(stderr,
                   "cutbox: warning: link keys (%s): no key for the %s link: its frames cannot be verified, the box "
                   "never engages\n",
                   keys->source.c_str(), cutbox::link_name(static_cast<cutbox::auth::Link>(i)));
    }
  }
  keys->ring = std::make_unique<cutbox::KeyRing>(store);
  cutbox::auth::wipe(&store, sizeof store);
  return -1;
}

// "master key ID 1 fingerprint 0123456789abcdef, slave ..., console (no key)".
std::string describe_keys(cutbox::KeyRing& ring) {
  std::string s;
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    const auto l = static_cast<cutbox::auth::Link>(i);
    s += std::string(s.empty() ? "" : ", ") + cutbox::link_name(l);
    s += ring.has(l) ? " key ID " + std::to_string(ring.key_id(l)) + " fingerprint " + ring.fingerprint_hex(l)
                     : std::string(" (no key)");
  }
  return s;
}

std::unique_ptr<cutbox::Port> make_port(const Options& o, const std::string& ifname, std::uint8_t bus, bool receives) {
  if (o.null_port) {
    return std::make_unique<cutbox::LoopbackPort>(ifname, bus);
  }
  cutbox::SocketCanConfig cfg;
  cfg.ifname = ifname;
  cfg.bus_index = bus;
  if (receives) {
    // Every ID of the protocol table: the box judges where each may come from
    // (a state on the wrong bus, a request off the console bus) and notices a
    // second sender of its own IDs (CONTROL_SPEC 7 "Bus"). Unknown IDs stay out.
    static_assert(cutbox::proto::kMessageCount <= std::tuple_size<decltype(cfg.rx_ids)>::value,
                  "a filter for every ID of the protocol table");
    for (const cutbox::proto::MessageDef& m : cutbox::proto::messages()) {
      if (cfg.rx_id_count < cfg.rx_ids.size()) {
        cfg.rx_ids[cfg.rx_id_count++] = m.id;
      }
    }
  }
  cfg.error_frames = receives;
  return std::make_unique<cutbox::SocketCanPort>(cfg);
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  const int arg_rc = parse_args(argc, argv, &opt);
  if (arg_rc >= 0) {
    return arg_rc;
  }

  // ---- parameters (read once)
  Params params = cutbox::default_params();
  std::uint16_t load_error = 0;
  std::string params_note = "schema defaults";
  if (!opt.params_path.empty()) {
    const cutbox::SourceResult r = cutbox::load_param_source(opt.params_path);
    if (!r.ok()) {
      for (const cutbox::SourceError& e : r.errors) {
        std::fprintf(stderr, "%s\n", e.message.c_str());
      }
      std::fprintf(stderr, "cutbox: %zu error(s) in %s; not starting\n", r.errors.size(), opt.params_path.c_str());
      return 1;
    }
    params = r.params;
    params_note = "source " + opt.params_path;
  } else if (!opt.store_path.empty()) {
    const cutbox::BootParams bp = cutbox::load_boot_params(opt.store_path);
    params = bp.params;
    load_error = bp.load_error;
    params_note = "store " + opt.store_path + ": " + bp.message;
    const cutbox::ParamErrors errs = cutbox::validate(bp.params);
    const std::uint16_t why = (load_error != 0) ? load_error : cutbox::param_error_subcode(errs);
    if (why != 0) {
      // The box runs and reports FAULT(PARAM_INVALID) on the bus: that is what a
      // console and the nodes must see; it never controls on defaults.
      std::fprintf(stderr,
                   "cutbox: warning: parameter store %s: %s: the box stays in FAULT(PARAM_INVALID), sub-code 0x%04X\n",
                   opt.store_path.c_str(), cutbox::describe_param_subcode(why).c_str(), static_cast<unsigned>(why));
    }
  }

  // ---- the core's verdict on the image: 0, or the PARAM_INVALID sub-code its
  // first cycle latches for good (a load error, a range or rule, the target, the
  // envelope), judged as the Box's core below judges it (cutbox::boot_param_error).
  const std::uint16_t boot_error = cutbox::boot_param_error(params, load_error, opt.emulator);
  const bool params_ok = boot_error == 0;
  if (boot_error == cutbox::sub::kParamTarget) {
    std::fprintf(stderr,
                 "cutbox: warning: image target is emulator: start with --emulator on a virtual CAN link; the "
                 "box stays in FAULT(PARAM_INVALID), sub-code 0x%04X (TARGET)\n",
                 static_cast<unsigned>(boot_error));
  } else if ((boot_error & 0xF000U) == cutbox::kEnvelopeSubcodeBase) {
    // What the source's or the store's warning above does not cover: the safety envelope.
    std::fprintf(stderr, "cutbox: warning: parameters (%s): the box stays in FAULT(PARAM_INVALID), sub-code 0x%04X\n",
                 params_note.c_str(), static_cast<unsigned>(boot_error));
  }
  // Real time is required of a cell image that boots (it can engage), unless
  // --emulator; a box in FAULT(PARAM_INVALID) never engages.
  const bool rt_required = params_ok && !opt.emulator;
  if (rt_required && opt.priority == 0) {
    return usage_error(
        "--priority 0 (no real time) is refused for a cell image: the box needs SCHED_FIFO 1..98 "
        "(--emulator runs without, on virtual CAN links only)");
  }

  // ---- the console's bus (flags first: a bad one exits 2 before anything is drawn or opened)
  // An image that does not boot runs on the defaults (FAULT(PARAM_INVALID)
  // reported on the master bus): the console is then on the master bus.
  const unsigned console_bus = params_ok ? params.bus.console_bus : 0U;
  const bool console_own = console_bus == 2U;
  if (console_own && opt.console_if.empty()) {
    if (!opt.null_port) {
      return usage_error(
          "the image's bus.console_bus is 2 (the console on an interface of its own): --console-if "
          "IF is required");
    }
    opt.console_if = "null-console";
  }
  if (!console_own && !opt.console_if.empty()) {
    if (params.bus.console_bus == 2U) {
      std::fprintf(stderr,
                   "cutbox: warning: --console-if %s ignored: the image does not validate, the box runs on the "
                   "defaults (console on the master bus) in FAULT(PARAM_INVALID)\n",
                   opt.console_if.c_str());
      opt.console_if.clear();
    } else {
      return usage_error("--console-if " + opt.console_if + " is only for bus.console_bus = 2; the image's is " +
                         std::to_string(console_bus) + " (the console on the " +
                         (console_bus == 1U ? "slave" : "master") + " bus)");
    }
  }

  // ---- the link keys (read once; before the Session is drawn and any socket
  // opened). The ring is declared before the Box: it outlives it.
  LinkKeys keys;
  {
    const int rc = load_link_keys(opt, &keys);
    if (rc >= 0) {
      return rc;
    }
  }

  // ---- the boot's Session, the box and its ports
  BoxConfig box_cfg;
  box_cfg.mac = keys.ring->provider();
  for (std::size_t i = 0; i < cutbox::auth::kLinkCount; ++i) {
    box_cfg.key_id[i] = keys.ring->key_id(static_cast<cutbox::auth::Link>(i));
  }
  {
    std::string why;
    if (!cutbox::draw_session(&box_cfg.session, &why)) {
      std::fprintf(stderr,
                   "cutbox: cannot draw this boot's Session from the OS random source (%s): not starting (a "
                   "predictable Session would let a request recorded in an earlier boot act)\n",
                   why.c_str());
      return 1;
    }
  }
  box_cfg.shared_bus = (opt.master_if == opt.slave_if);
  box_cfg.trace_own_iface = !opt.trace_if.empty() && opt.trace_if != opt.master_if;
  box_cfg.emulator = opt.emulator;
  auto box = std::make_unique<Box>(params, load_error, box_cfg);
  const std::uint32_t period_us = box->core().params().loop.period_us;  // what the core runs on
  if ((box->console_iface() == cutbox::kBusConsole) != console_own) {
    std::fprintf(stderr, "cutbox: internal error: the box's console bus differs from the image's\n");
    return 1;
  }

  // ---- --emulator: every CAN interface opened below must be virtual (the
  // kernel's link kind), checked before any socket is opened.
  std::string links_note;
  if (opt.emulator && !opt.null_port) {
    std::vector<cutbox::LinkKind> links;
    for (const std::string* name : {&opt.master_if, &opt.slave_if, &opt.trace_if, &opt.console_if}) {
      bool seen = name->empty();
      for (const cutbox::LinkKind& l : links) {
        seen = seen || l.ifname == *name;
      }
      if (seen) {
        continue;
      }
      cutbox::LinkKind l;
      l.ifname = *name;
      std::string err;
      if (!cutbox::read_link_kind(l.ifname, &l.kind, &err)) {
        std::fprintf(stderr, "cutbox: %s (--emulator checks the link kind of every interface)\n", err.c_str());
        return 1;
      }
      links_note += (links_note.empty() ? "" : ", ") + l.ifname + " " + (l.kind.empty() ? "(no kind)" : l.kind);
      links.push_back(l);
    }
    const std::string refusal = cutbox::emulator_link_refusal(links);
    if (!refusal.empty()) {
      std::fprintf(stderr, "cutbox: %s; not starting\n", refusal.c_str());
      return 1;
    }
  }

  std::unique_ptr<cutbox::Port> master = make_port(opt, opt.master_if, cutbox::kBusMaster, true);
  std::unique_ptr<cutbox::Port> slave;
  if (!box_cfg.shared_bus) {
    slave = make_port(opt, opt.slave_if, cutbox::kBusSlave, true);
  }
  cutbox::Port* slave_port = box_cfg.shared_bus ? master.get() : slave.get();
  std::unique_ptr<cutbox::Port> trace;
  cutbox::Port* trace_port = nullptr;
  if (box_cfg.trace_own_iface) {
    if (opt.trace_if == opt.slave_if) {
      trace_port = slave_port;
    } else {
      trace = make_port(opt, opt.trace_if, cutbox::kBusTrace, false);
      trace_port = trace.get();
    }
  }
  std::unique_ptr<cutbox::Port> console;
  if (console_own) {
    console = make_port(opt, opt.console_if, cutbox::kBusConsole, true);
  }
  for (cutbox::Port* p : {master.get(), slave.get(), trace.get(), console.get()}) {
    std::string err;
    if (p != nullptr && !p->open(&err)) {
      std::fprintf(stderr, "cutbox: %s\n", err.c_str());
      return 1;
    }
  }

  // ---- loop, clock, notifications, signals
  cutbox::MonotonicClock clock;
  cutbox::LoopConfig loop_cfg;
  loop_cfg.period_us = period_us;
  // LoopStats windows match BOX_STATUS (every ~10 ms, at least every cycle), as Box sends it.
  loop_cfg.stats_window_cycles = std::max<std::uint32_t>(1U, (10000U + period_us / 2U) / period_us);
  auto loop = std::make_unique<cutbox::PeriodicLoop>(clock, loop_cfg);
  cutbox::SdNotifier notifier;
  {
    std::string err;
    if (!notifier.open_from_environment(&err)) {
      std::fprintf(stderr, "cutbox: warning: sd_notify disabled: %s\n", err.c_str());
    }
  }
  {
    std::string err;
    if (!cutbox::install_stop_handlers(&err)) {
      std::fprintf(stderr, "cutbox: %s\n", err.c_str());
      return 1;
    }
  }
  cutbox::BoxPorts ports;
  ports.master = master.get();
  ports.slave = slave_port;
  ports.trace = trace_port;
  ports.console = console.get();
  auto box_loop = std::make_unique<cutbox::BoxLoop>(*box, *loop, ports, &notifier);

  // ---- real time (last: mlockall(MCL_CURRENT) then covers everything built
  // above; before the loop's first cycle, so a refusal sends no frame)
  cutbox::RtOptions rt_opt;
  rt_opt.priority = opt.priority;
  rt_opt.cpu = opt.cpu;
  rt_opt.required = rt_required;
  cutbox::RtSetup rt;
  const cutbox::RtReport rt_report = rt.apply(rt_opt, stderr);

  std::printf("cutbox: %s\n", cutbox::RtSetup::describe(rt_report).c_str());
  if (!rt_report.failures.empty()) {
    std::string what;
    for (const std::string& f : rt_report.failures) {
      what += (what.empty() ? "" : "; ") + f;
    }
    std::fflush(stdout);
    std::fprintf(stderr,
                 "cutbox: refusing to run without real time (a cell image, no --emulator): %s; no frame sent "
                 "(exit %d; --emulator runs without real time, on virtual CAN links only)\n",
                 what.c_str(), kExitRealTime);
    return kExitRealTime;
  }
  if (opt.emulator) {
    std::printf("cutbox: --emulator: %s; image target %s; real time not required%s\n",
                opt.null_port ? "in-process null ports" : ("virtual CAN links " + links_note).c_str(),
                params.image.target == cutbox::kImageTargetEmulator ? "emulator" : "cell",
                rt_report.warnings > 0 ? " (see the warnings above)" : "");
  } else {
    std::printf(
        "cutbox: image target %s%s\n",
        params.image.target == cutbox::kImageTargetEmulator ? "emulator (refused: no --emulator)" : "cell",
        rt_required ? "; real time in place" : "; the box stays in FAULT(PARAM_INVALID): real time not required");
  }
  std::printf("cutbox: period %u us; master %s, slave %s%s; trace %s; %s; parameters: %s\n", period_us,
              opt.master_if.c_str(), opt.slave_if.c_str(), box_cfg.shared_bus ? " (one shared bus)" : "",
              opt.trace_if.empty() ? "on the master bus when enabled" : opt.trace_if.c_str(),
              opt.null_port ? "in-process null ports (no bus)" : "SocketCAN FD", params_note.c_str());
  std::printf("cutbox: session 0x%016" PRIx64 " (this boot's, from getrandom); console on %s\n", box->session(),
              console_own ? (opt.console_if + " (its own interface)").c_str()
                          : (console_bus == 1 ? "the slave bus" : "the master bus"));
  std::printf("cutbox: link keys from %s: %s\n", keys.source.c_str(), describe_keys(*keys.ring).c_str());
  std::printf("cutbox: watchdog %s; running%s\n",
              notifier.watchdog_interval_us() > 0
                  ? ("WATCHDOG=1 every " + std::to_string(notifier.watchdog_interval_us() / 1000U) + " ms").c_str()
                  : "off",
              opt.cycles > 0 ? (" for " + std::to_string(opt.cycles) + " cycles").c_str() : " until SIGTERM/SIGINT");
  std::fflush(stdout);

  // ---- the loop
  const cutbox::BoxLoop::End end = box_loop->run(cutbox::stop_flag(), opt.cycles);

  // ---- exit: statistics
  cutbox::RunReport report;
  report.loop = loop.get();
  report.box = box.get();
  report.box_loop = box_loop.get();
  report.rt = &rt_report;
  for (cutbox::Port* p : {master.get(), slave.get(), trace.get(), console.get()}) {
    if (p != nullptr) {
      report.ports.push_back(p);
    }
  }
  if (end == cutbox::BoxLoop::End::kStopRequested) {
    const char* abbrev = ::sigabbrev_np(cutbox::stop_signal());
    report.end = std::string("signal SIG") + (abbrev != nullptr ? abbrev : "?");
  } else {
    report.end = "cycle limit";
  }
  cutbox::print_run_report(stdout, report);
  if (!opt.stats_json.empty()) {
    std::ofstream out(opt.stats_json);
    out << cutbox::run_report_json(report);
    out.close();
    if (!out) {
      std::fprintf(stderr, "cutbox: cannot write %s: %s\n", opt.stats_json.c_str(), cutbox::errno_text(errno).c_str());
      return 1;
    }
  }
  return 0;
}
