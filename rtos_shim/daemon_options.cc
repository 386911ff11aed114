#include "daemon_options.h"

#include <cerrno>
#include <cstdlib>
#include <memory>

#include "command_line.h"

namespace cutbox::daemon {
namespace {

constexpr const char* kSynopsis =
    "cutbox --master-if IF --slave-if IF [--image FILE | --store FILE] [--trace-if IF]\n"
    "       [--console-if IF] [--priority N] [--cpu N] [--cycles N] [--stats-json FILE]\n"
    "       [--null-port] [--emulator] [--keys FILE]";

constexpr const char* kFooter =
    "The period is the parameters' loop.period_us. The box starts in IDLE (or FAULT) and never\n"
    "engages by itself. Its Session (64 bits from getrandom(2)) is printed at start. A cell image\n"
    "without --emulator needs SCHED_FIFO and mlockall: else exit 3, before any frame is sent.\n"
    "Key IDs and fingerprints of the link keys are printed at start, never the keys.";

// What the options are parsed into before they are checked (numbers as text, so
// that a bad one is named as the daemon always named it).
struct Raw {
  std::string priority;
  std::string cpu;
  std::string cycles;
  std::string params;
};

std::unique_ptr<CLI::App> make_daemon_app(Options* o, Raw* raw) {
  auto app = cli::make_app("cutbox", kSynopsis, "", kFooter);
  app->add_option("--master-if", o->master_if, "CAN FD interface of the haptic master (e.g. can0, vcan0)")
      ->type_name("IF");
  app->add_option("--slave-if", o->slave_if,
                  "CAN FD interface of the slave robot; the same as --master-if: one shared bus")
      ->type_name("IF");
  app->add_option("--image", o->image_path,
                  "boot from a parameter image (cutbox-param compile SRC -o FILE; the build\n"
                  "makes <build>/config/default.cbp, emulator.cbp, soft_walls.cbp)")
      ->type_name("FILE");
  app->add_option("--store", o->store_path,
                  "boot from the A/B parameter store (read once at start)\n"
                  "(neither: the schema defaults)")
      ->type_name("FILE");
  app->add_option("--trace-if", o->trace_if, "send BOX_TRACE on its own interface (default: on the master bus)")
      ->type_name("IF");
  app->add_option("--console-if", o->console_if,
                  "the console's own interface: required when the image's bus.console_bus\n"
                  "is 2, refused otherwise (0: the console on the master bus, 1: the slave bus)")
      ->type_name("IF");
  app->add_option("--priority", raw->priority,
                  "SCHED_FIFO priority 1..98 (default 80; 99 is the kernel's);\n"
                  "0: stay SCHED_OTHER (only with --emulator or an image that does not boot)")
      ->type_name("N");
  app->add_option("--cpu", raw->cpu, "pin the loop to CPU N")->type_name("N");
  app->add_option("--cycles", raw->cycles, "stop after N cycles (tests, benchmarks); default: until SIGTERM/SIGINT")
      ->type_name("N");
  app->add_option("--stats-json", o->stats_json, "write the loop statistics (latency histograms) to FILE at exit")
      ->type_name("FILE");
  app->add_flag("--null-port", o->null_port,
                "in-process ports instead of SocketCAN (no bus): measures the loop on a\n"
                "kernel without CAN; the interface flags are then optional names");
  app->add_flag("--emulator", o->emulator,
                "the emulator (tests, user-mode-linux): boots an image of target emulator,\n"
                "runs without real time (warnings); only on virtual CAN links (vcan, vxcan)\n"
                "or --null-port. Never on a cell");
  app->add_option("--keys", o->keys_path,
                  "the link key store (cutbox-keys; owner-only mode). Default:\n"
                  "$CREDENTIALS_DIRECTORY/cutbox.keys (systemd LoadCredential=); neither: only\n"
                  "--emulator runs, on the public TEST keys, else exit 4")
      ->type_name("FILE");
  // Gone from the daemon (it boots from an image or a store only): accepted by
  // the parser so that the error says what to use instead.
  app->add_option("--params", raw->params, "")->group("");
  return app;
}

bool parse_int(const std::string& text, long long lo, long long hi, long long* out) {
  if (text.empty()) {
    return false;
  }
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (errno != 0 || end == nullptr || *end != '\0' || v < lo || v > hi) {
    return false;
  }
  *out = v;
  return true;
}

}  // namespace

int usage_error(const std::string& what) {
  Options o;
  Raw raw;
  return cli::usage_error(*make_daemon_app(&o, &raw), what);
}

int parse_args(int argc, char** argv, Options* o) {
  Raw raw;
  auto app = make_daemon_app(o, &raw);
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }
  const auto given = [&app](const char* name) { return app->get_option(name)->count() > 0; };
  if (given("--params")) {
    return usage_error(
        "--params is not a daemon option: the daemon boots from a parameter image (--image FILE, compiled from a TOML "
        "source by 'cutbox-param compile SRC -o FILE'; the build makes <build>/config/default.cbp) or from a store "
        "(--store FILE)");
  }
  long long n = 0;
  if (given("--priority")) {
    if (parse_int(raw.priority, 99, 99, &n)) {
      return usage_error("--priority 99 is reserved for the kernel's own threads (watchdog, migration): use 1..98");
    }
    if (!parse_int(raw.priority, 0, 98, &n)) {
      return usage_error("--priority wants 0..98, got '" + raw.priority + "'");
    }
    o->priority = static_cast<int>(n);
  }
  if (given("--cpu")) {
    if (!parse_int(raw.cpu, 0, 1023, &n)) {
      return usage_error("--cpu wants a CPU number 0..1023, got '" + raw.cpu + "'");
    }
    o->cpu = static_cast<int>(n);
  }
  if (given("--cycles")) {
    if (!parse_int(raw.cycles, 1, 1000000000000LL, &n)) {
      return usage_error("--cycles wants a positive number of cycles, got '" + raw.cycles + "'");
    }
    o->cycles = static_cast<std::uint64_t>(n);
  }
  if (given("--console-if") && o->console_if.empty()) {
    return usage_error("--console-if needs an interface name");
  }
  if (given("--keys") && o->keys_path.empty()) {
    return usage_error("--keys needs a key store file");
  }
  // An empty name (an unset variable in a unit) must not boot the defaults.
  if (given("--image") && o->image_path.empty()) {
    return usage_error("--image needs a parameter image file");
  }
  if (given("--store") && o->store_path.empty()) {
    return usage_error("--store needs a parameter store file");
  }
  if (!o->image_path.empty() && !o->store_path.empty()) {
    return usage_error("--image and --store exclude each other");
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

}  // namespace cutbox::daemon
