// cutbox-soak: long operation in simulated time. Box::step() with the
// two device nodes and their plants (host_tools/sim/device_node.h) on an
// in-memory bus, exactly as tests/sim/box_bus_test.cc wires them, cycling for
// hours through: idle, engage (modes T, U, C in turn), ACTIVE with the hand
// moving the master along a slow periodic pattern (x, y and yaw), disengage;
// every tenth round (the third, 13th, ...) the slave falls silent instead (the injected fault:
// SLAVE_TIMEOUT expected), comes back, the deadman is released and a reset
// clears the fault.
//
// Asserted (each violation printed, exit 1):
//   - no fault but the injected one; every engage reaches ACTIVE, every
//     disengage and reset is accepted; the injected fault latches within the
//     slave timeout + 2 cycles;
//   - zero allocations after start-up (operator new and malloc counted, as in
//     tests/unit/alloc_test.cc; not counted in sanitizer builds);
//   - outputs finite and within the limits: |f| <= F_*_max, |mz| <= M_*_max,
//     rate of change <= *_rate_max x dt in ENGAGE/ACTIVE, zero wrench and
//     Enable = 0 outside ENGAGE/ACTIVE;
//   - bounded internal state, against bounds that do not depend on the
//     duration: |d_tot| <= faults.track_max_m; the desired (unwrapped) yaw and
//     the slave's yaw within the hand's yaw range + 0.05 rad; |pivot| <= pi;
//     the excursions within the hand's pattern + 1 cm (the slave's from the
//     round's rest pose); back at rest before each engage the slave within
//     2 mm / 0.01 rad of its previous rest pose (each engage registers anew,
//     so the rest pose may walk slowly: its offset from the start is printed,
//     not bounded); no E2E error, missed deadline, bad or dropped
//     frame; the cycle counter equal to the cycles run. The maxima of the
//     first and last tenth of the run are printed beside the whole run's.
//
// usage: cutbox-soak [--hours H | --minutes M] [--seed S] [--quiet]
//
// The rig, the rounds and the checks: tools/soak_rig.h. The command line is
// parsed (and its objects freed) before the soak exists: allocations are
// counted from its first round on.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "command_line.h"
#include "cutbox/box.h"
#include "tools/soak_rig.h"

namespace cutbox::soak {
namespace {

constexpr const char* kSynopsis = "cutbox-soak [--hours H | --minutes M] [--seed S] [--quiet]";
constexpr const char* kDescription =
    "Simulated operation through Box::step() with both device nodes and their plants:\n"
    "engage, each mode T/U/C, disengage, an injected slave silence and a reset, in rounds.";
constexpr const char* kFooter = "Exit: 0 no violation; 1 a violation; 2 usage.";

struct Args {
  std::uint64_t cycles = 0;
  std::uint64_t seed = 1;
  bool quiet = false;
};

bool parse_positive(const std::string& s, double* out) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0' || !std::isfinite(v) || v <= 0.0) return false;
  *out = v;
  return true;
}

/// -1: go on; else the exit code (help, version, usage error). Every object
/// of the command line is freed when it returns (before the counting starts).
int parse_args(int argc, char** argv, const Params& p, Args* a) {
  auto app = cli::make_app("cutbox-soak", kSynopsis, kDescription, kFooter);
  std::string hours;
  std::string minutes;
  std::string seed;
  app->add_option("--hours", hours, "simulated hours (default 24: 86.4 million 1 ms cycles)")->type_name("H");
  app->add_option("--minutes", minutes, "simulated minutes instead")->type_name("M");
  app->add_option("--seed", seed, "seed of the per-round motion amplitudes (default 1)")->type_name("S");
  app->add_flag("--quiet", a->quiet, "no hourly progress on stderr");
  const int rc = cli::parse(*app, argc, argv);
  if (rc >= 0) return rc;
  const std::size_t given = app->count("--hours") + app->count("--minutes");
  if (given > 1) return cli::usage_error(*app, "--hours and --minutes given twice");
  double h = 24.0;
  if (given == 1) {
    const bool in_hours = app->count("--hours") > 0;
    double v = 0.0;
    if (!parse_positive(in_hours ? hours : minutes, &v)) {
      return cli::usage_error(*app, "the duration must be a positive number");
    }
    h = in_hours ? v : v / 60.0;
  }
  if (app->count("--seed") > 0) {
    char* end = nullptr;
    a->seed = std::strtoull(seed.c_str(), &end, 10);
    if (end == seed.c_str() || *end != '\0') return cli::usage_error(*app, "--seed needs a whole number");
  }
  const double cycles = h * 3.6e9 / static_cast<double>(p.loop.period_us);
  if (cycles > 4.0e9) return cli::usage_error(*app, "at most 4e9 cycles (the box's 32-bit cycle counter)");
  a->cycles = static_cast<std::uint64_t>(std::llround(cycles));
  return -1;
}

}  // namespace
}  // namespace cutbox::soak

int main(int argc, char** argv) {
  const cutbox::Params p = cutbox::default_params();
  cutbox::soak::Args a;
  const int rc = cutbox::soak::parse_args(argc, argv, p, &a);
  if (rc >= 0) return rc;
  auto* soak = new cutbox::soak::Soak(p, a.seed, a.quiet);  // large: not on the stack
  soak->seed_ = a.seed;
  const int result = soak->run(a.cycles);
  delete soak;
  return result;
}
