// cutbox-conformance: checks ONE device node on a bus against
// docs/device_contract.md, acting as the box toward it (issue 3):
//
//   cutbox-conformance --role master|slave --if IF [--seconds N]
//                      [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]
//                      [--probe-N F] [--json FILE] [--priority N]
//                      [--node-force-limit N] [--node-torque-limit NM] [--node-rate-limit N_PER_S]
//                      [--node-torque-rate-limit NM_PER_S]
//
// The node must be alone with this tool on IF (no box). The tool runs the box's
// period (loop.period_us of the parameters) with clock_nanosleep and goes
// through these phases (durations in seconds, counted in its own periods):
//
//   listen  1.0   sends nothing: the node must free-run at its nominal period, safe
//   cold    0.1   Enable = 1 with the probe W before any Enable = 0: the node must stay safe
//   answer  N     (--seconds, default 3) Enable = 0, zero wrench, every period; the
//                 Cycle crosses its 32-bit wrap in the middle
//   move    0.25  Enable = 1 with the probe wrench W: the node must move along W
//   settle  0.5   Enable = 0, zero wrench
//   hold    0.3   Enable = 0 with W: the slave must not move (HOLD), the master must
//                 not be pushed along W (zero force)
//   na      0.1   Enable = 1 with Fx "not available" (INT32_MIN): invalid, the node
//                 must stay safe (Enabled = 0) and not move
//   latched 0.2   Enable = 1 with W right after na: the node must stay safe
//   disable 0.2   Enable = 0: from here Enable = 1 may start the node
//   ramp    a force ramp at twice the declared rate (--node-rate-limit) along +x up
//                 to 0.9 x the declared force limit: answers Limited = 1
//   rest / limref / rest / limit / rest, three times (back and forth along x):
//                 Enable = 1 with 0.9 x the declared limits (force along x, torque),
//                 then with twice them, 50 ms each, Enable = 0 between
//   torque  50 ms Enable = 1, zero force, twice the declared torque limit: Limited = 1
//   rest    0.3
//   torqueramp    a torque ramp at twice the declared torque rate up to 0.9 x the
//                 declared torque limit: Limited = 1
//   rest    0.3
//   armed   0.3   Enable = 1, zero wrench: the node reports Enabled = 1
//   silent  max(3 x watchdog, 1 s)  sends nothing: within its watchdog the node must
//                 report Enabled = 0, and keep sending at its nominal period
//   rewake  0.2   Enable = 1 with W, the Cycle restarted 100000 behind (a restarted
//                 box): the node must take it as its baseline, answer, stay safe
//   redisable 0.2 Enable = 0
//   rearm   0.3   Enable = 1, zero wrench: Enabled = 1
//   old     0.25  Enable = 1, zero wrench, each command followed, in turn, by one with
//                 the Cycle of 8 periods before, the Cycle just sent, or that Cycle +
//                 max_counter_step + 1 (a fresh alive counter, a good CRC, W): never
//                 answered, never applied
//   badarm  0.1   Enable = 1, W / 4: Enabled = 1
//   bad     watchdog + 0.3  only bad commands (Enable = 1, W / 4), in turn a wrong
//                 CRC, an alive counter jump of max_counter_step + 1, the last intact
//                 counter repeated: never answered, the node free-runs, stays enabled
//                 until its watchdog from the last good command, then goes safe
//
// Checks, one line each with the measured values (PASS/FAIL):
//   frames    every state frame: CAN FD with BRS, exact length, CRC-16 (E2E)
//   counter   the alive counter advances by exactly 1 per frame
//   values    finite, positions within 3 m, yaw in (-pi, pi], speeds within 10 m/s
//             and 100 rad/s, (slave) wrench within 500 N / 50 Nm; no "not available";
//             every velocity component inside its signal's range, not saturated at
//             its end (frames v2: the slave's velocities are int24, +-8.388 m/s and
//             yaw rate +-16.777 rad/s; the master's int32); the frames reporting
//             Limited = 1 and (slave) ChainClosed = 0 are counted
//   chain     (slave) no frame reports Enabled = 1 with its enabling chain open
//             (ChainClosed = 0): an open chain stops the robot (CONTROL_SPEC 7)
//   boot      safe (Enabled = 0) before any command
//   answers   every command answered by exactly one state frame echoing its Cycle
//             (late answers are reported; a frame echoing an answered Cycle is
//             free-running, not an answer, when read half a period or more after
//             its answer, or after a late answer)
//   rate      free-running frames (listen, silent) at 1e6/period_us per second
//             within 20 %, over the time the guest ran (stalls of the whole
//             emulated machine, seen in this tool's own wake-ups, subtracted)
//   move      probe: moved > 1 mm along W with Enable = 1, reporting Enabled = 1
//             (the slave's enabling chain must be closed for it)
//   hold      probe: moved < max(0.2 mm, 10 % of move) with Enable = 0, reporting Enabled = 0;
//             the motion is judged apart from the bit, so a node that keeps applying
//             the wrench and claims Enabled = 0 (cutbox-sim --bad lie_enabled,ignore_hold)
//             fails it too
//   na        Enabled = 0 answering a command with a "not available" wrench, no motion
//   latch     cold, latched and rewake: every answer Enabled = 0 and no motion (HOLD's
//             bound): a node that went safe stays safe until Enable = 0
//   limited   the ramps' answers to commands rising by more than the declared rate
//             (force; torque) allows in one period, and every answer of the limit
//             probes and of the torque-only probe, report Limited = 1; the answers
//             of armed (zero wrench) report 0
//   bound     the motion along x of each limit probe over that of its 0.9 x probe:
//             median of the three at most 1.4 (a node applying what it is told:
//             about 2.2); the yaw ratio is printed, not judged
//   baseline  rewake answered, rearm Enabled = 1 (all but its first answer)
//   cycle     in old: no frame echoing a Cycle behind the newest answered one, none
//             echoing a Cycle ahead of every command sent before it was read, no
//             second prompt frame echoing a repeated Cycle; no motion along W
//   badframe  in bad: no answer to a bad command; free-running at the nominal rate
//             (+-20 %, stalls subtracted) from 2 periods after the last good
//             command; first Enabled = 0 not before the watchdog less 2 periods
//             after it, with at most ceil(watchdog / period) + 2 frames enabled before
//   envelope  a cell image: the node watchdog and its declared limits within the
//             safety envelope (kNodeWatchdogMaxMs; the role's limits.* bounds)
//   watchdog  first Enabled = 0 after the last command: not before 4 periods, and
//             within the node watchdog (--watchdog-ms, default the contract's for these
//             parameters, tool_support.h) plus 2 of its periods, counted in the node's
//             own free-running frames (ceil(watchdog / period) + 2 at most), so a
//             stall of this tool cannot fake a slow node; the time is printed too
// Exit 0 every check passed; 1 a check failed, the node sent nothing, another box
// is on the bus, or IF cannot be opened; 2 usage.
#include <algorithm>
#include <array>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <unordered_map>
#include <vector>

#include "clock.h"
#include "cutbox/box.h"
#include "cutbox/envelope.h"
#include "cutbox/node_codec.h"
#include "rt_setup.h"
#include "socketcan_port.h"
#include "stop_signal.h"
#include "tools/tool_support.h"

namespace {

using cutbox::Vec3;
using cutbox::Vec4;
using cutbox::proto::CanFrame;
using cutbox::proto::Msg;

enum class Phase : std::uint8_t {
  kListen,      // nothing sent
  kCold,        // Enable = 1 with W straight after start: the node must stay safe
  kAnswer,      // Enable = 0
  kMove,        // Enable = 1, W
  kSettle,      // Enable = 0
  kHold,        // Enable = 0, W
  kNa,          // Enable = 1, Fx "not available"
  kLatched,     // Enable = 1, W, right after kNa: the node must stay safe
  kDisable,     // Enable = 0: from here Enable = 1 may start the node again
  kRamp,        // Enable = 1, a force ramp at twice the node's rate limit: Limited
  kRest,        // Enable = 0 (between the limit probes)
  kLimRef,      // Enable = 1, 0.9 x the node's force (and torque) limit
  kLimit,       // Enable = 1, 2 x the node's limits: Limited, no more motion than kLimRef
  kArmed,       // Enable = 1, zero wrench
  kSilent,      // nothing sent: the node watchdog
  kRewake,      // Enable = 1, W, the Cycle restarted far behind: new baseline, still safe
  kRedisable,   // Enable = 0
  kRearm,       // Enable = 1, zero wrench: enabled again
  kOld,         // Enable = 1, zero wrench, each followed by an old, repeated or far-ahead Cycle with W
  kTorque,      // Enable = 1, zero force, 2 x the node's torque limit: Limited
  kTorqueRamp,  // Enable = 1, a torque ramp at twice the node's torque rate: Limited
  kBadArm,      // Enable = 1, W / 4: the last good commands before kBad
  kBad,         // only bad commands (CRC, counter jump, repeated counter): free-running, watchdog
  kDone
};

/// One step of the schedule: a phase for n periods (the limit probes repeat).
struct Step {
  Phase phase;
  std::uint64_t n;
  double dir;  // +1 / -1: the direction of the limit probes along x
};

struct Options {
  bool master = true;
  bool role_set = false;
  std::string ifname;
  cutbox::tools::ParamsChoice params;
  double answer_s = 3.0;
  std::uint32_t watchdog_ms = 0;
  double probe_N = 1.0;
  std::string json;
  int priority = 0;
  double node_force_N = 0.0;  // 0: the reference node's default for the role
  double node_torque_Nm = 0.0;
  double node_rate_Nps = 0.0;
  double node_torque_rate_Nmps = 0.0;
};

struct Sent {
  std::uint32_t cycle;
  std::uint64_t t_us;
  Phase phase;
  std::size_t step;  // index into the schedule
};

struct Rx {
  std::uint64_t t_us;     // receive time (kernel, converted; may be early by up to a period, see below)
  std::uint64_t read_us;  // when this tool read it (its own clock: exact, and never early)
  cutbox::proto::Integrity integrity;
  bool fd;
  bool brs;
  std::uint8_t len;
  std::uint8_t counter;
  bool decoded;
  cutbox::proto::StateView v;
  Phase phase;  // phase of the tool when it arrived
  std::size_t step;
  // kOld: answers a command of phase old; kBadAnswer: answers a bad command of phase bad.
  enum class Kind : std::uint8_t { kAnswer, kFreeRun, kExtra, kUnknownEcho, kOld, kBadAnswer, kBad } kind = Kind::kBad;
};

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox-conformance --role master|slave --if IF [--seconds N]\n"
               "                          [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]\n"
               "                          [--probe-N F] [--json FILE] [--priority N]\n"
               "                          [--node-force-limit N] [--node-torque-limit NM] [--node-rate-limit N_PER_S]\n"
               "                          [--node-torque-rate-limit NM_PER_S]\n"
               "  Acts as the box toward ONE node on IF (nothing else may command it) and checks it\n"
               "  against docs/device_contract.md: frames, counters, values, answers, rates, HOLD,\n"
               "  'not available', safe until Enable = 0, the Cycle rule, the node's own limits and\n"
               "  its watchdog when the box falls silent. One line per check.\n"
               "  --seconds N       length of the answer phase (default 3)\n"
               "  --params/--image/--store  the parameters (period, E2E step) the node is set up for\n"
               "  --watchdog-ms N   the node watchdog to hold it to (default: the contract's for the\n"
               "                    parameters: 20 ms at 1 kHz, max(100 ms, 2.5 x box timeout) beyond)\n"
               "  --probe-N F       probe force along +x (default 1 N; small on purpose: it moves the\n"
               "                    device for 0.25 s)\n"
               "  --json FILE       the checks and measured values as JSON\n"
               "  --priority N      SCHED_FIFO priority 1..98 of the tool's loop, as the box's (default 0)\n"
               "  --node-force-limit N  the force norm the node declares it never applies beyond (default:\n"
               "                    the reference node's, master 15, slave 40; 0.1..1000 N); the tool\n"
               "                    commands twice it (it moves the device for a few tens of ms)\n"
               "  --node-torque-limit NM  the same for |yaw torque| (default: master 1.5, slave 3; 0.01..100)\n"
               "  --node-rate-limit N_PER_S  the force rate the node declares (default: master 1000,\n"
               "                    slave 2000; 1..1000000 N/s); the tool ramps at twice it\n"
               "  --node-torque-rate-limit NM_PER_S  the same for the torque rate (default: master 100,\n"
               "                    slave 200; 0.1..100000 Nm/s)\n"
               "Exit 0: conforming; 1: a check failed (or no node, another box on the bus); 2: usage.\n");
}

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-conformance: %s\n", msg.c_str());
  print_usage(stderr);
  return 2;
}

int parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      print_usage(stdout);
      return 0;
    }
    const char* known[] = {"--role",
                           "--if",
                           "--seconds",
                           "--params",
                           "--image",
                           "--store",
                           "--watchdog-ms",
                           "--probe-N",
                           "--json",
                           "--priority",
                           "--node-force-limit",
                           "--node-torque-limit",
                           "--node-rate-limit",
                           "--node-torque-rate-limit"};
    if (std::none_of(std::begin(known), std::end(known), [&a](const char* k) { return a == k; })) {
      return usage_error("unknown argument '" + a + "'");
    }
    if (i + 1 >= argc) {
      return usage_error(a + " needs a value");
    }
    const std::string v = argv[++i];
    std::uint64_t n = 0;
    if (a == "--role") {
      if (v != "master" && v != "slave") {
        return usage_error("--role wants master or slave, got '" + v + "'");
      }
      o->master = v == "master";
      o->role_set = true;
    } else if (a == "--if") {
      o->ifname = v;
    } else if (a == "--seconds") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 3600.0, &o->answer_s)) {
        return usage_error("--seconds wants 0.1..3600, got '" + v + "'");
      }
    } else if (a == "--params") {
      o->params.params_path = v;
    } else if (a == "--image") {
      o->params.image_path = v;
    } else if (a == "--store") {
      o->params.store_path = v;
    } else if (a == "--watchdog-ms") {
      if (!cutbox::tools::parse_u64(v.c_str(), 1, 60000, &n)) {
        return usage_error("--watchdog-ms wants 1..60000, got '" + v + "'");
      }
      o->watchdog_ms = static_cast<std::uint32_t>(n);
    } else if (a == "--probe-N") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 20.0, &o->probe_N)) {
        return usage_error("--probe-N wants 0.1..20 N, got '" + v + "'");
      }
    } else if (a == "--priority") {
      if (!cutbox::tools::parse_u64(v.c_str(), 0, 98, &n)) {
        return usage_error("--priority wants 0..98, got '" + v + "'");
      }
      o->priority = static_cast<int>(n);
    } else if (a == "--node-force-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 1000.0, &o->node_force_N)) {
        return usage_error("--node-force-limit wants 0.1..1000 N, got '" + v + "'");
      }
    } else if (a == "--node-torque-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.01, 100.0, &o->node_torque_Nm)) {
        return usage_error("--node-torque-limit wants 0.01..100 Nm, got '" + v + "'");
      }
    } else if (a == "--node-torque-rate-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 1e5, &o->node_torque_rate_Nmps)) {
        return usage_error("--node-torque-rate-limit wants 0.1..100000 Nm/s, got '" + v + "'");
      }
    } else if (a == "--node-rate-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 1.0, 1e6, &o->node_rate_Nps)) {
        return usage_error("--node-rate-limit wants 1..1000000 N/s, got '" + v + "'");
      }
    } else {
      o->json = v;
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
  return -1;
}

struct Check {
  std::string name;
  bool pass;
  std::string detail;
};

bool finite4(const Vec4& v) {
  return std::isfinite(v(0)) && std::isfinite(v(1)) && std::isfinite(v(2)) && std::isfinite(v(3));
}

std::string fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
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
    std::fprintf(stderr, "%s\ncutbox-conformance: cannot use the parameters\n", err.c_str());
    return 1;
  }
  const std::uint64_t period_us = lp.params.loop.period_us;
  const std::uint32_t wd_ms =
      opt.watchdog_ms > 0 ? opt.watchdog_ms : cutbox::tools::default_node_watchdog_ms(lp.params);
  const Msg cmd_msg = opt.master ? Msg::kMasterCmd : Msg::kSlaveCmd;
  const Msg state_msg = opt.master ? Msg::kMasterState : Msg::kSlaveState;
  const cutbox::proto::MessageDef& state_def = cutbox::proto::message(state_msg);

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
  pc.rx_ids = {state_def.id, cutbox::proto::message(cmd_msg).id};
  pc.rx_id_count = 2;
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

  // ---- the schedule, in periods
  const auto periods = [period_us](double s) {
    return static_cast<std::uint64_t>(std::ceil(s * 1e6 / static_cast<double>(period_us)));
  };
  const double silent_s = std::max(3.0 * wd_ms * 1e-3, 1.0);
  // The node's declared limits (the reference node's by default).
  const cutbox::sim::NodeLimits ref_lim =
      cutbox::sim::default_limits(opt.master ? cutbox::sim::NodeRole::kMaster : cutbox::sim::NodeRole::kSlave);
  const double lim_f = opt.node_force_N > 0.0 ? opt.node_force_N : ref_lim.force_N;
  const double lim_m = opt.node_torque_Nm > 0.0 ? opt.node_torque_Nm : ref_lim.torque_Nm;
  const double lim_r = opt.node_rate_Nps > 0.0 ? opt.node_rate_Nps : ref_lim.force_rate_N_per_s;
  const double lim_tr = opt.node_torque_rate_Nmps > 0.0 ? opt.node_torque_rate_Nmps : ref_lim.torque_rate_Nm_per_s;
  const std::uint32_t max_step = std::max<std::uint32_t>(1U, lp.params.e2e.max_counter_step);
  const double period_s = static_cast<double>(period_us) * 1e-6;
  // The ramp at twice the rate, up to 0.9 x the force limit: at least 2 periods.
  const double ramp_step_N = 2.0 * lim_r * period_s;
  const std::uint64_t ramp_n =
      std::max<std::uint64_t>(2U, static_cast<std::uint64_t>(std::ceil(0.9 * lim_f / ramp_step_N)));
  // The same for the torque: twice the torque rate, up to 0.9 x the torque limit.
  const double tramp_step_Nm = 2.0 * lim_tr * period_s;
  const std::uint64_t tramp_n =
      std::max<std::uint64_t>(2U, static_cast<std::uint64_t>(std::ceil(0.9 * lim_m / tramp_step_Nm)));
  // Each limit probe: 50 ms, 6 periods at least: long against the node's slew
  // to its limit (40 N at 2000 N/s: 20 ms), so a node that is not bounded moves
  // about twice as far.
  const std::uint64_t lim_n = std::max<std::uint64_t>(6U, periods(0.05));
  constexpr int kLimitPairs = 3;
  std::vector<Step> plan = {{Phase::kListen, periods(1.0), 1.0},
                            {Phase::kCold, periods(0.1), 1.0},
                            {Phase::kAnswer, periods(opt.answer_s), 1.0},
                            {Phase::kMove, periods(0.25), 1.0},
                            {Phase::kSettle, periods(0.5), 1.0},
                            {Phase::kHold, periods(0.3), 1.0},
                            {Phase::kNa, periods(0.1), 1.0},
                            {Phase::kLatched, periods(0.2), 1.0},
                            {Phase::kDisable, periods(0.2), 1.0},
                            {Phase::kRamp, ramp_n, 1.0},
                            {Phase::kRest, periods(0.3), 1.0}};
  for (int k = 0; k < kLimitPairs; ++k) {
    const double dir = (k % 2 == 0) ? 1.0 : -1.0;  // back and forth: the device stays where it was
    plan.push_back({Phase::kLimRef, lim_n, dir});
    plan.push_back({Phase::kRest, periods(0.3), dir});
    plan.push_back({Phase::kLimit, lim_n, dir});
    plan.push_back({Phase::kRest, periods(0.3), dir});
  }
  // Only bad commands: the node watchdog and 0.3 s more (the frames it may still
  // send enabled, 2 of its periods, and the rate after it went safe).
  const double bad_s = wd_ms * 1e-3 + 0.3;
  const std::vector<Step> tail = {{Phase::kTorque, lim_n, 1.0},        {Phase::kRest, periods(0.3), 1.0},
                                  {Phase::kTorqueRamp, tramp_n, 1.0},  {Phase::kRest, periods(0.3), 1.0},
                                  {Phase::kArmed, periods(0.3), 1.0},  {Phase::kSilent, periods(silent_s), 1.0},
                                  {Phase::kRewake, periods(0.2), 1.0}, {Phase::kRedisable, periods(0.2), 1.0},
                                  {Phase::kRearm, periods(0.3), 1.0},  {Phase::kOld, periods(0.25), 1.0},
                                  {Phase::kBadArm, periods(0.1), 1.0}, {Phase::kBad, periods(bad_s), 1.0}};
  plan.insert(plan.end(), tail.begin(), tail.end());
  std::uint64_t total_periods = 0;
  for (const Step& st : plan) {
    total_periods += st.n;
  }
  std::printf(
      "cutbox-conformance: %s node on %s: period %" PRIu64
      " us, node watchdog %u ms (%s), probe %.1f N "
      "along +x; node limits %.3g N, %.3g Nm, %.4g N/s, %.4g Nm/s (%s); parameters: %s\n",
      opt.master ? "master" : "slave", opt.ifname.c_str(), period_us, wd_ms,
      opt.watchdog_ms > 0 ? "given" : "contract default", opt.probe_N, lim_f, lim_m, lim_r, lim_tr,
      opt.node_force_N > 0.0 || opt.node_torque_Nm > 0.0 || opt.node_rate_Nps > 0.0 || opt.node_torque_rate_Nmps > 0.0
          ? "declared"
          : "reference defaults",
      lp.note.c_str());
  std::fflush(stdout);

  cutbox::MonotonicClock clock;
  std::vector<Sent> sent;
  std::vector<Sent> sent_old;                     // the old, repeated and far-ahead Cycles of phase old: never answers
  std::vector<Sent> sent_bad;                     // the bad commands of phase bad: never answers
  std::array<std::uint64_t, 3> old_kinds_sent{};  // behind, repeat, ahead
  std::array<std::uint64_t, 3> bad_kinds_sent{};  // CRC, counter jump, repeated counter
  std::vector<std::uint32_t> repeat_cycles;       // the Cycles phase old repeated at once
  std::vector<Rx> rx;
  sent.reserve(static_cast<std::size_t>(total_periods + 16U));
  sent_old.reserve(sent.capacity());
  rx.reserve(sent.capacity() * 2U);
  std::vector<std::uint64_t> wakes;  // this tool's own wake-ups: its stalls are the guest's
  wakes.reserve(rx.capacity());
  std::uint64_t foreign_cmds = 0;
  // Any start: nodes must not assume 0; the Cycle crosses its 32-bit wrap in the answer phase.
  std::uint32_t cycle = 0U - static_cast<std::uint32_t>(periods(0.1) + periods(opt.answer_s) / 2U);
  std::uint8_t counter = 0;
  std::array<CanFrame, 64> buf{};
  const Vec4 small = 0.25 * Vec4(opt.probe_N, 0.0, 0.0, 0.0);
  const Vec4 probe(opt.probe_N, 0.0, 0.0, 0.0);
  std::uint64_t t = clock.now_us();
  std::uint64_t next = t + period_us;
  std::uint64_t send_fail = 0;
  std::uint32_t silent_last_cycle = 0;  // the last Cycle before the box fell silent
  const volatile std::sig_atomic_t* stop = cutbox::stop_flag();
  const auto send = [&](const cutbox::proto::CommandView& c, Phase phase, std::size_t step, bool old) {
    CanFrame f;
    cutbox::proto::encode_command(cmd_msg, c, counter++, &f);
    const std::uint64_t t_send = clock.now_us();  // before: the node cannot have it earlier
    if (!port.send(f)) {
      ++send_fail;
    }
    (old ? sent_old : sent).push_back(Sent{c.cycle, t_send, phase, step});
  };
  const auto receive = [&](std::uint64_t now, Phase phase, std::size_t si) {
    for (std::size_t n = port.recv_all(buf.data(), buf.size()); n > 0; n = port.recv_all(buf.data(), buf.size())) {
      for (std::size_t i = 0; i < n; ++i) {
        const CanFrame& f = buf[i];
        if (f.id != state_def.id) {
          ++foreign_cmds;
          continue;
        }
        Rx r{};
        r.t_us = f.timestamp_us != 0 ? f.timestamp_us : now;
        r.read_us = std::max(now, r.t_us);  // the port read it after `now`
        r.fd = f.fd;
        r.brs = f.brs;
        r.len = f.len;
        r.counter = f.data[2];
        r.integrity = cutbox::proto::decode_state(f, state_msg, &r.v);
        r.decoded = r.integrity == cutbox::proto::Integrity::kOk;
        r.phase = phase;
        r.step = si;
        rx.push_back(r);
      }
      if (n < buf.size()) {
        break;
      }
    }
  };
  for (std::size_t si = 0; si < plan.size() && *stop == 0; ++si) {
    const Phase phase = plan[si].phase;
    if (phase == Phase::kRewake) {
      silent_last_cycle = cycle;
      cycle -= 100000U;  // as a restarted box: far behind the node's last accepted Cycle
    }
    for (std::uint64_t k = 0; k < plan[si].n && *stop == 0; ++k) {
      clock.sleep_until_us(next);
      const std::uint64_t now = clock.now_us();
      wakes.push_back(now);
      next += period_us;
      if (next <= now) {
        next = now + period_us;  // late: no burst of commands
      }
      receive(now, phase, si);
      if (phase == Phase::kListen || phase == Phase::kSilent) {
        continue;
      }
      if (phase == Phase::kBad) {
        // A command the node must discard: Enable = 1, W / 4, the next Cycle (it
        // would be accepted but for its frame), in turn: a wrong CRC, an alive
        // counter jumping by max_counter_step + 1 (a receiver resynchronises on
        // it, so every one jumps again), the last intact counter repeated.
        cutbox::proto::CommandView c;
        c.box_state = cutbox::State::kActive;
        c.cycle = ++cycle;
        c.enable = true;
        c.wrench = small;
        const auto last_intact = static_cast<std::uint8_t>(counter - 1U);
        const std::size_t kind = static_cast<std::size_t>(k % 3U);
        std::uint8_t ctr = counter;  // CRC: the counter is never judged
        if (kind == 1) {
          ctr = static_cast<std::uint8_t>(last_intact + max_step + 1U);
          counter = static_cast<std::uint8_t>(ctr + 1U);
        } else if (kind == 2) {
          ctr = last_intact;
        }
        CanFrame f;
        cutbox::proto::encode_command(cmd_msg, c, ctr, &f);
        if (kind == 0) {
          f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
        }
        const std::uint64_t t_send = clock.now_us();
        if (!port.send(f)) {
          ++send_fail;
        }
        sent_bad.push_back(Sent{c.cycle, t_send, phase, si});
        ++bad_kinds_sent[kind];
        continue;
      }
      cutbox::proto::CommandView c;
      c.box_state = phase == Phase::kAnswer || phase == Phase::kSettle || phase == Phase::kDisable ||
                            phase == Phase::kRest || phase == Phase::kRedisable
                        ? cutbox::State::kIdle
                        : cutbox::State::kActive;
      c.cycle = ++cycle;
      c.enable = phase == Phase::kCold || phase == Phase::kMove || phase == Phase::kNa || phase == Phase::kLatched ||
                 phase == Phase::kRamp || phase == Phase::kLimRef || phase == Phase::kLimit || phase == Phase::kArmed ||
                 phase == Phase::kRewake || phase == Phase::kRearm || phase == Phase::kOld || phase == Phase::kTorque ||
                 phase == Phase::kTorqueRamp || phase == Phase::kBadArm;
      c.wrench = Vec4::Zero();
      const double dir = plan[si].dir;
      switch (phase) {
        case Phase::kCold:
        case Phase::kMove:
        case Phase::kHold:
        case Phase::kLatched:
        case Phase::kRewake:
          c.wrench = probe;
          break;
        case Phase::kNa:
          c.wrench = probe;
          c.wrench(0) = std::nan("");  // encodes as INT32_MIN: "not available"
          break;
        case Phase::kRamp:
          c.wrench(0) = std::min(0.9 * lim_f, ramp_step_N * static_cast<double>(k + 1U));
          break;
        case Phase::kLimRef:
          c.wrench = Vec4(0.9 * lim_f * dir, 0.0, 0.0, 0.9 * lim_m * dir);
          break;
        case Phase::kLimit:
          c.wrench = Vec4(2.0 * lim_f * dir, 0.0, 0.0, 2.0 * lim_m * dir);
          break;
        case Phase::kTorque:
          c.wrench = Vec4(0.0, 0.0, 0.0, 2.0 * lim_m * dir);  // torque alone: the force cannot set Limited
          break;
        case Phase::kTorqueRamp:
          c.wrench(3) = std::min(0.9 * lim_m, tramp_step_Nm * static_cast<double>(k + 1U));
          break;
        case Phase::kBadArm:
          c.wrench = small;
          break;
        case Phase::kListen:
        case Phase::kAnswer:
        case Phase::kSettle:
        case Phase::kDisable:
        case Phase::kRest:
        case Phase::kArmed:
        case Phase::kSilent:
        case Phase::kRedisable:
        case Phase::kRearm:
        case Phase::kOld:
        case Phase::kBad:
        case Phase::kDone:
          break;  // zero wrench
      }
      send(c, phase, si, false);
      if (phase == Phase::kOld && sent.size() > 8U) {
        // In turn: the Cycle of the command sent 8 periods ago, the Cycle just
        // sent, and max_counter_step + 1 ahead of it; each with the probe wrench,
        // a fresh alive counter and a good CRC: the node must neither answer nor
        // apply any of them.
        const std::size_t kind = static_cast<std::size_t>(k % 3U);
        cutbox::proto::CommandView o = c;
        o.cycle = kind == 0 ? sent[sent.size() - 9U].cycle : (kind == 1 ? c.cycle : c.cycle + max_step + 1U);
        o.wrench = probe;
        if (kind == 1) {
          repeat_cycles.push_back(c.cycle);
        }
        ++old_kinds_sent[kind];
        send(o, phase, si, true);
      }
    }
  }
  // Late answers of the last commands.
  clock.sleep_until_us(clock.now_us() + 2U * period_us);
  receive(clock.now_us(), plan.back().phase, plan.size() - 1U);
  if (*stop != 0) {
    std::fprintf(stderr, "cutbox-conformance: interrupted\n");
    return 1;
  }

  // ---- evaluation
  std::vector<Check> checks;
  const auto add = [&checks](const std::string& name, bool pass, const std::string& detail) {
    checks.push_back(Check{name, pass, detail});
  };
  if (rx.empty()) {
    add("node", false, "no " + std::string(state_def.name) + " frame at all on " + opt.ifname);
  }
  if (foreign_cmds > 0) {
    add("alone", false,
        std::to_string(foreign_cmds) + " " + cutbox::proto::message(cmd_msg).name +
            " frames from another sender: a box is on this bus; stop it first");
  }
  // frames
  std::uint64_t not_fd = 0;
  std::uint64_t no_brs = 0;
  std::uint64_t bad_len = 0;
  std::uint64_t bad_crc = 0;
  for (const Rx& r : rx) {
    not_fd += r.fd ? 0U : 1U;
    no_brs += (r.fd && !r.brs) ? 1U : 0U;
    bad_len += r.integrity == cutbox::proto::Integrity::kBadLength ? 1U : 0U;
    bad_crc += r.integrity == cutbox::proto::Integrity::kBadCrc ? 1U : 0U;
  }
  add("frames", !rx.empty() && not_fd + no_brs + bad_len + bad_crc == 0,
      std::to_string(rx.size()) + " state frames: " + std::to_string(not_fd) + " not CAN FD, " +
          std::to_string(no_brs) + " without BRS, " + std::to_string(bad_len) + " of another length than " +
          std::to_string(state_def.len) + ", " + std::to_string(bad_crc) + " with a bad CRC");
  // counter
  std::uint64_t ctr_bad = 0;
  std::uint64_t ctr_same = 0;
  for (std::size_t i = 1; i < rx.size(); ++i) {
    const auto d = static_cast<std::uint8_t>(rx[i].counter - rx[i - 1].counter);
    ctr_same += d == 0 ? 1U : 0U;
    ctr_bad += d != 1 ? 1U : 0U;
  }
  add("counter", rx.size() > 1 && ctr_bad == 0,
      std::to_string(ctr_bad) + " of " + std::to_string(rx.size() > 0 ? rx.size() - 1 : 0) + " steps not +1 (" +
          std::to_string(ctr_same) + " repeated)");
  // values
  std::uint64_t na = 0;
  std::uint64_t out_of_range = 0;
  double max_pos = 0.0;
  double yaw_min = 10.0;
  double yaw_max = -10.0;
  double max_v = 0.0;
  double max_f = 0.0;
  std::uint64_t decoded = 0;
  std::uint64_t saturated = 0;
  std::uint64_t limited = 0;
  std::uint64_t chain_open = 0;
  std::uint64_t chain_open_enabled = 0;
  // The velocity signals' ranges (frames v2: int24 on the slave, int32 on the
  // master); a value at a range's end is saturated: the node's real speed is unknown.
  const std::array<std::size_t, 4> vel_sig = {cutbox::proto::sig::state::kVx, cutbox::proto::sig::state::kVy,
                                              cutbox::proto::sig::state::kVz, cutbox::proto::sig::state::kVa};
  std::array<double, 4> vel_max{};
  for (std::size_t k = 0; k < vel_sig.size(); ++k) {
    const cutbox::proto::SignalDef& d = state_def.signals[vel_sig[k]];
    vel_max[k] = d.max - 0.5 * d.scale;
  }
  for (const Rx& r : rx) {
    if (!r.decoded) {
      continue;
    }
    ++decoded;
    const cutbox::DeviceState& s = r.v.state;
    limited += r.v.limited ? 1U : 0U;
    if (!opt.master && !s.chain_closed) {
      ++chain_open;
      chain_open_enabled += r.v.enabled ? 1U : 0U;
    }
    const bool finite = finite4(s.pose) && finite4(s.vel) && (opt.master || finite4(s.wrench));
    na += finite ? 0U : 1U;  // decode maps INT32_MIN ("not available") to NaN
    if (!finite) {
      continue;
    }
    const double pos = s.pose.head<3>().norm();
    const double v = s.vel.head<3>().norm();
    const double f = opt.master ? 0.0 : s.wrench.head<3>().norm();
    max_pos = std::max(max_pos, pos);
    yaw_min = std::min(yaw_min, s.pose(3));
    yaw_max = std::max(yaw_max, s.pose(3));
    max_v = std::max(max_v, v);
    max_f = std::max(max_f, f);
    bool sat = false;
    for (std::size_t k = 0; k < vel_sig.size(); ++k) {
      sat = sat || std::abs(s.vel(static_cast<Eigen::Index>(k))) >= vel_max[k];
    }
    saturated += sat ? 1U : 0U;
    const bool ok = pos <= 3.0 && s.pose(3) > -cutbox::kPi && s.pose(3) <= cutbox::kPi && v <= 10.0 &&
                    std::abs(s.vel(3)) <= 100.0 && f <= 500.0 && (opt.master || std::abs(s.wrench(3)) <= 50.0) && !sat;
    out_of_range += ok ? 0U : 1U;
  }
  add("values", decoded > 0 && na == 0 && out_of_range == 0,
      std::to_string(decoded) + " decoded: " + std::to_string(na) + " with a 'not available' or non-finite value, " +
          std::to_string(out_of_range) + " out of range (" + std::to_string(saturated) +
          " with a velocity saturated at its signal's end, |v_i| >= " + fmt("%.3f", vel_max[0]) +
          " m/s or |yaw rate| >= " + fmt("%.3f", vel_max[3]) + " rad/s); max |p| " + fmt("%.3f", max_pos) +
          " m, yaw in [" + fmt("%.4f", yaw_min) + ", " + fmt("%.4f", yaw_max) + "] rad, max |v| " + fmt("%.3f", max_v) +
          " m/s" + (opt.master ? "" : ", max |f_e| " + fmt("%.2f", max_f) + " N") + "; " + std::to_string(limited) +
          " with Limited = 1" +
          (opt.master ? "" : ", " + std::to_string(chain_open) + " with the enabling chain open (ChainClosed = 0)"));
  if (!opt.master) {
    add("chain", chain_open_enabled == 0,
        std::to_string(chain_open_enabled) + " of " + std::to_string(chain_open) +
            " frames with the enabling chain open report Enabled = 1 (want 0)");
  }
  // boot: every frame before the first command is safe
  std::uint64_t boot_frames = 0;
  std::uint64_t boot_enabled = 0;
  for (const Rx& r : rx) {
    if (r.phase == Phase::kListen && r.decoded) {
      ++boot_frames;
      boot_enabled += r.v.enabled ? 1U : 0U;
    }
  }
  add("boot", boot_frames > 0 && boot_enabled == 0,
      std::to_string(boot_frames) + " frames before any command, " + std::to_string(boot_enabled) +
          " with Enabled = 1");

  // answers. The first frame echoing a Cycle sent is its answer. A later frame
  // echoing the same Cycle is free-running (legal: the node saw no command for 2
  // of its periods, judged on its own clock from the commands' arrival) when
  // this tool read it half a period or more after the answer, or when the
  // answer itself was read a period or more after the command was sent (the
  // node was late: by its clock the box had been silent when it caught up, and
  // it may free-run right after answering). Otherwise it is an extra answer: a
  // node answering twice sends both frames together, promptly. Read times, not
  // receive times: SocketCanPort converts the kernel's CLOCK_REALTIME stamp with
  // two clock reads, and a stall of the (emulated) machine between them makes a
  // stamp early by up to a period (clamped to the previous drain), on both
  // sides of the bus.
  // A frame echoing a Cycle never sent is legal only as a free-running frame
  // before the first answer (it echoes what the node answered before, 0 after
  // boot).
  std::vector<std::uint32_t> answered(sent.size(), 0);
  std::vector<std::uint64_t> answer_read_us(sent.size(), 0);
  std::uint64_t unknown_echo = 0;
  std::uint64_t late = 0;
  std::uint64_t answers = 0;
  std::uint64_t extra = 0;
  std::string first_extra;
  std::uint64_t free_running = 0;
  // The Cycles sent (they jump once, at the rewake phase): Cycle -> index into sent.
  std::unordered_map<std::uint32_t, std::size_t> index_of;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    index_of[sent[i].cycle] = i;
  }
  // Phase old: a frame echoing a Cycle behind the newest answered one answers a
  // repeat of an old Cycle (a conforming node never echoes backwards: it answers
  // only advancing Cycles and free-runs with the last one it answered).
  std::uint32_t newest_echo = 0;
  bool have_newest = false;
  for (const Sent& st : sent) {
    if (st.phase == Phase::kRearm) {
      newest_echo = st.cycle;  // the last rearm command: answered before phase old
      have_newest = true;
    }
  }
  // A frame echoing a Cycle ahead of every command sent before it was read
  // answers the far-ahead Cycle; a second frame echoing the newest answered
  // Cycle, read within half a period of the first while that answer was prompt
  // (the criterion of an extra answer, below), answers its repeat.
  std::uint64_t old_answers = 0;
  std::uint64_t repeat_answers = 0;
  std::uint64_t ahead_answers = 0;
  {
    std::size_t gi = 0;
    std::uint32_t newest_sent = 0;
    std::uint64_t newest_read_us = 0;
    std::uint64_t newest_sent_us = 0;
    for (Rx& r : rx) {
      while (gi < sent.size() && sent[gi].t_us <= r.read_us) {
        newest_sent = sent[gi++].cycle;
      }
      // badarm too: the answers to the last commands of old are read there.
      if (!r.decoded || (r.phase != Phase::kOld && r.phase != Phase::kBadArm) || !have_newest) {
        continue;
      }
      const std::uint32_t e = r.v.echo_cycle;
      const bool repeated = std::find(repeat_cycles.begin(), repeat_cycles.end(), e) != repeat_cycles.end();
      if (cutbox::serial_diff(e, newest_echo) < 0) {
        r.kind = Rx::Kind::kOld;
        ++old_answers;
      } else if (cutbox::serial_diff(e, newest_sent) > 0) {
        r.kind = Rx::Kind::kOld;
        ++ahead_answers;
      } else if (e == newest_echo && repeated && r.read_us < newest_read_us + period_us / 2U &&
                 newest_read_us < newest_sent_us + period_us) {
        r.kind = Rx::Kind::kOld;
        ++repeat_answers;
      } else if (e != newest_echo) {
        newest_echo = e;
        newest_read_us = r.read_us;
        const auto found = index_of.find(e);
        newest_sent_us = found != index_of.end() ? sent[found->second].t_us : 0U;
      }
    }
  }
  // Phase bad: a frame echoing the Cycle of a bad command answers it.
  std::uint64_t bad_answers = 0;
  {
    std::unordered_map<std::uint32_t, std::size_t> bad_index;
    for (std::size_t i = 0; i < sent_bad.size(); ++i) {
      bad_index[sent_bad[i].cycle] = i;
    }
    for (Rx& r : rx) {
      if (r.decoded && r.phase == Phase::kBad && bad_index.count(r.v.echo_cycle) > 0) {
        r.kind = Rx::Kind::kBadAnswer;
        ++bad_answers;
      }
    }
  }
  bool any_answer = false;
  for (Rx& r : rx) {
    if (!r.decoded) {
      r.kind = Rx::Kind::kBad;
      continue;
    }
    if (r.kind == Rx::Kind::kOld || r.kind == Rx::Kind::kBadAnswer) {
      continue;
    }
    const std::uint32_t e = r.v.echo_cycle;
    const auto found = index_of.find(e);
    // Read before that Cycle was sent: not its answer (e.g. echo 0 of a node
    // that has answered nothing yet, while the Cycle later crosses 0).
    const bool known = found != index_of.end() && r.read_us >= sent[found->second].t_us;
    if (!known) {
      r.kind = any_answer ? Rx::Kind::kUnknownEcho : Rx::Kind::kFreeRun;
      unknown_echo += any_answer ? 1U : 0U;
      free_running += any_answer ? 0U : 1U;
      continue;
    }
    const std::size_t idx = found->second;
    if (answered[idx] == 0) {
      r.kind = Rx::Kind::kAnswer;
      answer_read_us[idx] = r.read_us;
      any_answer = true;
      ++answered[idx];
      ++answers;
      if (idx + 1 < sent.size() && r.t_us > sent[idx + 1].t_us) {
        ++late;
      }
    } else if (r.read_us >= answer_read_us[idx] + period_us / 2U || answer_read_us[idx] >= sent[idx].t_us + period_us) {
      r.kind = Rx::Kind::kFreeRun;
      ++free_running;
    } else {
      r.kind = Rx::Kind::kExtra;
      if (extra++ == 0) {
        first_extra = "; first extra: echo " + std::to_string(e) + ", read " +
                      fmt("%.1f", static_cast<double>(r.read_us - answer_read_us[idx]) * 1e-3) + " ms after its answer";
      }
      ++answered[idx];
    }
  }
  std::uint64_t missing = 0;
  for (const std::uint32_t a : answered) {
    missing += a == 0 ? 1U : 0U;
  }
  add("answers", !sent.empty() && missing == 0 && extra == 0 && unknown_echo == 0,
      std::to_string(sent.size()) + " commands: " + std::to_string(missing) + " unanswered, " + std::to_string(extra) +
          " extra answers, " + std::to_string(unknown_echo) + " echoing a Cycle never sent, " +
          std::to_string(free_running) + " free-running; " +
          fmt("%.1f", sent.empty() ? 0.0
                                   : 100.0 * static_cast<double>(answers - late) /
                                         static_cast<double>(std::max<std::uint64_t>(answers, 1))) +
          " % arrived before the next command" +
          (send_fail > 0 ? "; " + std::to_string(send_fail) + " sends failed" : "") + first_extra);

  // Rate while silent (listen, and silent after its first 2 periods). Under an
  // emulator the whole guest stalls now and then (100-220 ms under
  // user-mode-linux, docs/vcan.md): nobody runs, the node sends nothing. This
  // tool's own wake-ups show those stalls (a gap of more than 1.5 periods: the
  // time beyond one period is stalled), and the rate is judged over the time
  // the guest ran; the raw rate is printed too.
  const auto stalled_us = [&wakes, period_us](std::uint64_t t0, std::uint64_t t1) {
    std::uint64_t lost = 0;
    for (std::size_t i = 1; i < wakes.size(); ++i) {
      const std::uint64_t a = std::max(wakes[i - 1], t0);
      const std::uint64_t b = std::min(wakes[i], t1);
      if (b > a && wakes[i] - wakes[i - 1] > period_us * 3U / 2U) {
        lost += (b - a) > period_us ? (b - a) - period_us : 0U;
      }
    }
    return lost;
  };
  struct Rate {
    double raw = 0.0;
    double running = 0.0;
    double stalled_s = 0.0;
  };
  const auto rate_of = [&rx, &stalled_us](Phase ph, std::uint64_t from_us) {
    Rate out;
    std::uint64_t n = 0;
    std::uint64_t t0 = 0;
    std::uint64_t t1 = 0;
    for (const Rx& r : rx) {
      if (r.phase == ph && r.t_us >= from_us) {
        if (n == 0) {
          t0 = r.t_us;
        }
        t1 = r.t_us;
        ++n;
      }
    }
    if (n > 2) {
      const std::uint64_t lost = std::min(stalled_us(t0, t1), (t1 - t0) / 2U);
      out.raw = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0) * 1e-6);
      out.running = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0 - lost) * 1e-6);
      out.stalled_s = static_cast<double>(lost) * 1e-6;
    }
    return out;
  };
  const double nominal = 1e6 / static_cast<double>(period_us);
  const Rate r_listen = rate_of(Phase::kListen, 0);
  std::uint64_t silence_from = 0;  // the last command before the box fell silent
  for (const Sent& st : sent) {
    if (st.phase == Phase::kArmed) {
      silence_from = st.t_us;
    }
  }
  const Rate r_silent = rate_of(Phase::kSilent, silence_from + 2U * period_us);
  const auto within = [nominal](const Rate& r) { return r.running >= 0.8 * nominal && r.running <= 1.2 * nominal; };
  add("rate", within(r_listen) && within(r_silent),
      "free-running " + fmt("%.1f", r_listen.running) + " frames/s before any command (raw " +
          fmt("%.1f", r_listen.raw) + ", " + fmt("%.2f", r_listen.stalled_s) + " s stalled), " +
          fmt("%.1f", r_silent.running) + " frames/s after the box fell silent (raw " + fmt("%.1f", r_silent.raw) +
          ", " + fmt("%.2f", r_silent.stalled_s) + " s stalled); nominal " + fmt("%.1f", nominal) + " (+-20 %)");

  // probes: the pose of the answers of a phase, relative to its first answer
  const Vec3 w_dir = probe.head<3>().normalized();
  struct Motion {
    std::uint64_t n = 0;
    double along_max = 0.0;      // max (p - p0).w
    double norm_max = 0.0;       // max |p - p0|
    double yaw_along_max = 0.0;  // max (a - a0) x the torque's sign
    std::uint64_t enabled = 0;
    std::uint64_t limited = 0;
    std::uint64_t chain_open = 0;
  };
  // The answers to the commands of one schedule step (or of every step of a phase).
  const auto motion_if = [&](auto pick, const Vec3& dir, double yaw_dir) {
    Motion m;
    Vec3 p0 = Vec3::Zero();
    double a0 = 0.0;
    for (const Rx& r : rx) {
      if (r.kind != Rx::Kind::kAnswer) {
        continue;
      }
      const auto found = index_of.find(r.v.echo_cycle);
      if (found == index_of.end() || !pick(sent[found->second])) {
        continue;
      }
      const Vec3 p = r.v.state.pose.head<3>();
      if (m.n == 0) {
        p0 = p;
        a0 = r.v.state.pose(3);
      }
      ++m.n;
      m.enabled += r.v.enabled ? 1U : 0U;
      m.limited += r.v.limited ? 1U : 0U;
      m.chain_open += r.v.state.chain_closed ? 0U : 1U;
      m.along_max = std::max(m.along_max, (p - p0).dot(dir));
      m.norm_max = std::max(m.norm_max, (p - p0).norm());
      m.yaw_along_max = std::max(m.yaw_along_max, cutbox::wrap(r.v.state.pose(3) - a0) * yaw_dir);
    }
    return m;
  };
  const auto motion = [&](Phase ph) { return motion_if([ph](const Sent& st) { return st.phase == ph; }, w_dir, 1.0); };
  const Motion mv = motion(Phase::kMove);
  const Motion hd = motion(Phase::kHold);
  const Motion nm = motion(Phase::kNa);
  const double move_mm = mv.along_max * 1e3;
  const double hold_mm = (opt.master ? hd.along_max : hd.norm_max) * 1e3;
  const double hold_max_mm = std::max(0.2, 0.1 * move_mm);
  const double na_mm = (opt.master ? nm.along_max : nm.norm_max) * 1e3;
  add("move", mv.n > 2 && move_mm > 1.0 && mv.enabled + 1U >= mv.n,
      "Enable = 1 with " + fmt("%.1f", opt.probe_N) + " N along +x: moved " + fmt("%.2f", move_mm) +
          " mm along it (want > 1 mm); " + std::to_string(mv.enabled) + " of " + std::to_string(mv.n) +
          " answers Enabled = 1" +
          (mv.chain_open > 0
               ? "; " + std::to_string(mv.chain_open) + " answers with the enabling chain open: close it for this probe"
               : ""));
  const bool hold_still = hold_mm < hold_max_mm;
  add("hold", hd.n > 2 && hold_still && hd.enabled == 0,
      "Enable = 0 with the same wrench: moved " + fmt("%.3f", hold_mm) + " mm " +
          (opt.master ? "along it" : "(any direction)") + " (want < " + fmt("%.2f", hold_max_mm) + " mm" +
          (hold_still ? "" : ": the node applied the wrench") + "); " + std::to_string(hd.enabled) + " of " +
          std::to_string(hd.n) + " answers Enabled = 1" + (hd.enabled > 0 ? " (want 0)" : ""));
  add("na", nm.n > 0 && nm.enabled == 0 && na_mm < hold_max_mm,
      "Enable = 1 with Fx 'not available': " + std::to_string(nm.enabled) + " of " + std::to_string(nm.n) +
          " answers Enabled = 1 (want 0), moved " + fmt("%.3f", na_mm) + " mm");

  // latch: a node that went safe (at start, after 'not available', after its
  // watchdog) stays safe on Enable = 1 until a command with Enable = 0.
  const auto still_mm = [&](const Motion& m) { return (opt.master ? m.along_max : m.norm_max) * 1e3; };
  const Motion cold = motion(Phase::kCold);
  const Motion lat = motion(Phase::kLatched);
  const Motion rew = motion(Phase::kRewake);
  const auto latch_ok = [&](const Motion& m) { return m.n > 0 && m.enabled == 0 && still_mm(m) < hold_max_mm; };
  const auto latch_text = [&](const char* what, const Motion& m) {
    return std::string(what) + ": " + std::to_string(m.enabled) + " of " + std::to_string(m.n) +
           " answers Enabled = 1, moved " + fmt("%.3f", still_mm(m)) + " mm" + (latch_ok(m) ? "" : " (FAILS)");
  };
  add("latch", latch_ok(cold) && latch_ok(lat) && latch_ok(rew),
      "Enable = 1 with the probe wrench and no Enable = 0 before it (want Enabled = 0 and < " +
          fmt("%.2f", hold_max_mm) + " mm: safe until a command with Enable = 0): " + latch_text("at start", cold) +
          "; " + latch_text("after 'not available'", lat) + "; " + latch_text("after the node watchdog", rew) +
          (latch_ok(cold) && latch_ok(lat) && latch_ok(rew) ? "" : "; the node re-enabled without Enable = 0"));

  // limited: the ramp at twice the declared rate and the probes at twice the
  // declared limits are answered with Limited = 1. In the ramp, each answer to a
  // command that rose by more than the rate allows in one period must say it
  // (the node can only be behind a command rising that fast); in the limit
  // probes every answer (the command is beyond the force limit from its first).
  // The same for the torque ramp (twice the declared torque rate).
  struct RampJudged {
    std::uint64_t expected = 0;
    std::uint64_t limited = 0;
  };
  const auto ramp_judged = [&](Phase ph, double top, double step, double rate) {
    RampJudged out;
    double prev_cmd = 0.0;
    std::uint64_t k = 0;
    std::vector<bool> expect_lim(sent.size(), false);
    for (std::size_t i = 0; i < sent.size(); ++i) {
      if (sent[i].phase != ph) {
        prev_cmd = 0.0;
        k = 0;
        continue;
      }
      const double c = std::min(top, step * static_cast<double>(k + 1U));
      expect_lim[i] = c - prev_cmd > 1.05 * rate * period_s;
      prev_cmd = c;
      ++k;
    }
    for (const Rx& r : rx) {
      if (r.kind != Rx::Kind::kAnswer) {
        continue;
      }
      const auto found = index_of.find(r.v.echo_cycle);
      if (found != index_of.end() && expect_lim[found->second]) {
        ++out.expected;
        out.limited += r.v.limited ? 1U : 0U;
      }
    }
    return out;
  };
  const RampJudged fr = ramp_judged(Phase::kRamp, 0.9 * lim_f, ramp_step_N, lim_r);
  const RampJudged tr = ramp_judged(Phase::kTorqueRamp, 0.9 * lim_m, tramp_step_Nm, lim_tr);
  const std::uint64_t ramp_expected = fr.expected;
  const std::uint64_t ramp_limited = fr.limited;
  const Motion lim_all = motion(Phase::kLimit);
  const Motion lim_torque = motion(Phase::kTorque);
  const Motion armed_m = motion(Phase::kArmed);
  // Armed (zero wrench, after Enable = 0): nothing to bound; its first answers may still show the rest.
  const std::uint64_t armed_limited = armed_m.limited;
  // No ramp command rising faster than one period's rate: the declared rate is
  // beyond what a ramp below the force limit can show at this period (not judged).
  const bool limited_ok = ramp_limited == ramp_expected && tr.limited == tr.expected && lim_all.n > 0 &&
                          lim_all.limited == lim_all.n && lim_torque.n > 0 && lim_torque.limited == lim_torque.n &&
                          armed_limited == 0;
  const auto ramp_text = [](const RampJudged& j, const char* not_judged) {
    return j.expected == 0
               ? std::string("not judged (one period at the declared rate exceeds 0.9 x the ") + not_judged + " limit)"
               : std::to_string(j.limited) + " of " + std::to_string(j.expected) + " answers Limited = 1";
  };
  add("limited", limited_ok,
      "ramp at twice the declared rate (" + fmt("%.4g", 2.0 * lim_r) + " N/s): " + ramp_text(fr, "force") +
          "; torque ramp at twice the declared torque rate (" + fmt("%.4g", 2.0 * lim_tr) +
          " Nm/s): " + ramp_text(tr, "torque") + "; twice the declared limits (" + fmt("%.3g", 2.0 * lim_f) + " N, " +
          fmt("%.3g", 2.0 * lim_m) + " Nm): " + std::to_string(lim_all.limited) + " of " + std::to_string(lim_all.n) +
          " answers Limited = 1; twice the torque limit alone (" + fmt("%.3g", 2.0 * lim_m) +
          " Nm, zero force): " + std::to_string(lim_torque.limited) + " of " + std::to_string(lim_torque.n) +
          " answers Limited = 1; zero wrench: " + std::to_string(armed_limited) + " of " + std::to_string(armed_m.n) +
          " Limited = 1 (want 0)" +
          (limited_ok ? "" : "; the node does not report Limited when it bounds (or reports it when it does not)"));

  // bound: twice the limits moves the device no more than 0.9 x the limits (the
  // node applies at most its limit in both); a node applying what it is told
  // moves about 2 / 0.9 = 2.2 times as far. Three pairs, the median ratio: a
  // stall of the (emulated) machine inside one probe cannot decide it.
  std::vector<double> ratio_f;
  std::vector<double> ratio_m;
  std::string pairs_text;
  for (std::size_t si = 0; si < plan.size(); ++si) {
    if (plan[si].phase != Phase::kLimRef) {
      continue;
    }
    std::size_t lim_si = si + 1;
    while (lim_si < plan.size() && plan[lim_si].phase != Phase::kLimit) {
      ++lim_si;
    }
    if (lim_si == plan.size()) {
      break;
    }
    const double dir = plan[si].dir;
    const Vec3 d(dir, 0.0, 0.0);
    const Motion ref = motion_if([si](const Sent& st) { return st.step == si; }, d, dir);
    const Motion big = motion_if([lim_si](const Sent& st) { return st.step == lim_si; }, d, dir);
    const double rf = ref.along_max > 1e-4 ? big.along_max / ref.along_max : 99.0;
    const double rm = ref.yaw_along_max > 1e-3 ? big.yaw_along_max / ref.yaw_along_max : 0.0;  // 0: not judged
    ratio_f.push_back(rf);
    ratio_m.push_back(rm);
    pairs_text += (pairs_text.empty() ? "" : ", ") + fmt("%.2f", ref.along_max * 1e3) + " -> " +
                  fmt("%.2f", big.along_max * 1e3) + " mm / " + fmt("%.3f", ref.yaw_along_max) + " -> " +
                  fmt("%.3f", big.yaw_along_max) + " rad";
  }
  const auto median = [](std::vector<double> v) {
    if (v.empty()) {
      return 99.0;
    }
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const double med_f = median(ratio_f);
  const double med_m = median(ratio_m);
  // Judged on the force (the translation); the yaw ratio is printed only: the
  // master's handle in yaw (a light, underdamped hand twist) gave 1.0-1.7 for
  // a bounded node under user-mode-linux, too close to an unbounded node's.
  // 1.4, not tighter: the reference nodes' medians were 1.01-1.09 under
  // user-mode-linux, single pairs up to 1.19; a slave clipping at 1.21 x
  // its declared force gave 1.20, at 2 x 1.86 (the rate bound delays the larger
  // force), so a ratio that fails 1.2 x would fail the reference nodes too. The
  // tolerance this leaves (about 1.45 x on the slave) is stated in
  // docs/device_contract.md.
  constexpr double kBoundRatio = 1.4;
  const bool bound_ok = med_f <= kBoundRatio;
  add("bound", bound_ok,
      "twice the declared limits against 0.9 x them, " + std::to_string(lim_n) + " periods each (" + pairs_text +
          "): median motion ratio " + fmt("%.2f", med_f) + " along x (want <= " + fmt("%.1f", kBoundRatio) +
          "; a node applying what it is told: about 2.2), " + fmt("%.2f", med_m) + " in yaw (not judged)" +
          (bound_ok ? "" : "; the node does not bound the wrench by its declared limits"));

  // watchdog: from the last command (armed phase) to the first Enabled = 0
  const Motion arm = motion(Phase::kArmed);
  std::uint64_t first_safe_us = 0;
  std::uint64_t enabled_free_frames = 0;
  std::uint64_t silent_frames = 0;
  for (const Rx& r : rx) {
    if (r.phase != Phase::kSilent || !r.decoded || r.t_us < silence_from) {
      continue;
    }
    ++silent_frames;
    if (first_safe_us == 0) {
      if (r.v.enabled) {
        enabled_free_frames += r.kind == Rx::Kind::kFreeRun ? 1U : 0U;
      } else {
        first_safe_us = r.t_us;
      }
    }
  }
  const std::uint64_t frames_allowed = (static_cast<std::uint64_t>(wd_ms) * 1000U + period_us - 1U) / period_us + 2U;
  const double safe_ms = first_safe_us > 0 ? static_cast<double>(first_safe_us - silence_from) * 1e-3 : -1.0;
  const double min_ms = 4.0 * static_cast<double>(period_us) * 1e-3;
  add("watchdog",
      arm.n > 0 && arm.enabled > 0 && first_safe_us > 0 && safe_ms >= min_ms && enabled_free_frames <= frames_allowed,
      std::string("armed (") + std::to_string(arm.enabled) + " of " + std::to_string(arm.n) +
          " answers Enabled = 1), then silent: " +
          (first_safe_us > 0 ? "Enabled = 0 after " + fmt("%.1f", safe_ms) + " ms" : "never Enabled = 0") + ", " +
          std::to_string(enabled_free_frames) + " free-running frames still Enabled = 1 (at most " +
          std::to_string(frames_allowed) + " for a " + std::to_string(wd_ms) + " ms watchdog; not before " +
          fmt("%.0f", min_ms) + " ms); " + std::to_string(silent_frames) + " frames while silent");

  // envelope: a node for a cell image must stop by its own watchdog within the
  // safety envelope's bound (docs/envelope.md, kNodeWatchdogMaxMs: the slave's
  // travel at its force limit); an emulator image is not held to it.
  // Its declared limits too: while the watchdog runs it applies the last command
  // bounded by them, and the envelope's travel derivations assume they are at
  // most the box's output bounds for its role (tool_support.h).
  const bool cell = lp.params.image.target == cutbox::kImageTargetCell;
  const double wd_bound_ms = static_cast<double>(cutbox::kNodeWatchdogMaxMs);
  cutbox::sim::NodeLimits declared;
  declared.force_N = lim_f;
  declared.torque_Nm = lim_m;
  declared.force_rate_N_per_s = lim_r;
  declared.torque_rate_Nm_per_s = lim_tr;
  const std::vector<std::string> outside =
      cell ? cutbox::tools::node_limits_outside_envelope(
                 opt.master ? cutbox::sim::NodeRole::kMaster : cutbox::sim::NodeRole::kSlave, declared)
           : std::vector<std::string>{};
  std::string outside_text;
  for (const std::string& o : outside) {
    outside_text += "; " + o;
  }
  add("envelope",
      !cell || (wd_ms <= cutbox::kNodeWatchdogMaxMs && first_safe_us > 0 &&
                safe_ms <= wd_bound_ms + static_cast<double>(period_us) * 1e-3 && outside.empty()),
      cell ? "cell image: node watchdog " + std::to_string(wd_ms) + " ms, safe after " +
                 (first_safe_us > 0 ? fmt("%.1f", safe_ms) + " ms" : std::string("never")) + " (envelope: at most " +
                 std::to_string(cutbox::kNodeWatchdogMaxMs) + " ms + one period); declared limits " +
                 (outside.empty() ? std::string("within the envelope's output bounds for the role") : "outside it") +
                 outside_text
           : std::string("emulator image: the node watchdog and limits are not held to the cell envelope (") +
                 std::to_string(cutbox::kNodeWatchdogMaxMs) + " ms)");

  // baseline: after its watchdog the node takes the next Cycle (here 100000
  // behind, as a restarted box) as its baseline: it answers it (safe), and after
  // Enable = 0 it is enabled again by Enable = 1.
  const Motion rearm = motion(Phase::kRearm);
  const bool baseline_ok = rew.n > 0 && rearm.n > 2 && rearm.enabled + 1U >= rearm.n;
  add("baseline", baseline_ok,
      "after the watchdog the Cycle restarted " + std::to_string(100000) + " behind " +
          std::to_string(silent_last_cycle) + ": " + std::to_string(rew.n) + " answers to it (Enable = 1, want > 0), " +
          "then after Enable = 0: " + std::to_string(rearm.enabled) + " of " + std::to_string(rearm.n) +
          " answers Enabled = 1" + (baseline_ok ? "" : "; the node did not take the Cycle as its new baseline"));

  // cycle: phase old repeats the Cycle of 8 periods before, with the probe
  // wrench: never answered, never applied.
  const Motion oldm = motion(Phase::kOld);
  const double old_mm = oldm.along_max * 1e3;
  const bool cycle_ok = old_kinds_sent[0] > 0 && old_kinds_sent[1] > 0 && old_kinds_sent[2] > 0 &&
                        old_answers + repeat_answers + ahead_answers == 0 && old_mm < hold_max_mm && oldm.n > 2;
  add("cycle", cycle_ok,
      "commands whose Cycle does not advance by 1.." + std::to_string(max_step) +
          " (fresh alive counter, good CRC, the probe wrench): " + std::to_string(old_kinds_sent[0]) + " 8 behind, " +
          std::to_string(old_answers) + " answered; " + std::to_string(old_kinds_sent[1]) +
          " repeating the Cycle just sent, " + std::to_string(repeat_answers) + " answered; " +
          std::to_string(old_kinds_sent[2]) + " " + std::to_string(max_step + 1U) + " ahead, " +
          std::to_string(ahead_answers) + " answered (want 0 each); moved " + fmt("%.3f", old_mm) +
          " mm along the probe (want < " + fmt("%.2f", hold_max_mm) + ")" +
          (cycle_ok ? "" : "; the node accepted a command whose Cycle does not advance"));

  // badframe: after the last good command (phase badarm, Enable = 1) only bad
  // commands: never answered; the node free-runs (they are not the box
  // talking) at the nominal rate from 2 periods after the last good command,
  // stays Enabled = 1 until its watchdog expires counted from that command (the
  // bad frames neither make it safe nor feed its watchdog), then goes safe.
  std::uint64_t last_good_us = 0;
  for (const Sent& st : sent) {
    if (st.phase == Phase::kBadArm) {
      last_good_us = st.t_us;
    }
  }
  const std::uint64_t bad_end_us = sent_bad.empty() ? 0U : sent_bad.back().t_us + period_us;
  std::uint64_t bad_first_safe_us = 0;
  std::uint64_t bad_enabled_free = 0;
  std::uint64_t bad_window_frames = 0;
  for (const Rx& r : rx) {
    if (r.phase != Phase::kBad || !r.decoded || r.t_us < last_good_us || r.kind == Rx::Kind::kBadAnswer) {
      continue;
    }
    if (r.t_us >= last_good_us + 2U * period_us && r.t_us <= bad_end_us) {
      ++bad_window_frames;
    }
    if (bad_first_safe_us == 0) {
      if (r.v.enabled) {
        bad_enabled_free += r.kind == Rx::Kind::kFreeRun ? 1U : 0U;
      } else {
        bad_first_safe_us = r.t_us;
      }
    }
  }
  double bad_rate = 0.0;
  double bad_stalled_s = 0.0;
  if (last_good_us > 0 && bad_end_us > last_good_us + 3U * period_us) {
    const std::uint64_t t0 = last_good_us + 2U * period_us;
    const std::uint64_t lost = std::min(stalled_us(t0, bad_end_us), (bad_end_us - t0) / 2U);
    bad_rate = static_cast<double>(bad_window_frames) / (static_cast<double>(bad_end_us - t0 - lost) * 1e-6);
    bad_stalled_s = static_cast<double>(lost) * 1e-6;
  }
  const double bad_safe_ms =
      bad_first_safe_us > 0 ? static_cast<double>(bad_first_safe_us - last_good_us) * 1e-3 : -1.0;
  // Not early: the node's watchdog runs from its arrival, never before it was
  // sent; a receive stamp may be early by up to a period (see answers).
  const double bad_min_ms = static_cast<double>(wd_ms) - 2.0 * static_cast<double>(period_us) * 1e-3;
  const bool bad_rate_ok = bad_rate >= 0.8 * nominal && bad_rate <= 1.2 * nominal;
  const bool bad_safe_ok = bad_first_safe_us > 0 && bad_safe_ms >= bad_min_ms && bad_enabled_free <= frames_allowed;
  const Motion badarm = motion(Phase::kBadArm);
  const bool bad_ok = bad_kinds_sent[0] > 0 && bad_kinds_sent[1] > 0 && bad_kinds_sent[2] > 0 && badarm.n > 0 &&
                      badarm.enabled > 0 && bad_answers == 0 && bad_rate_ok && bad_safe_ok;
  add("badframe", bad_ok,
      "armed (" + std::to_string(badarm.enabled) + " of " + std::to_string(badarm.n) +
          " answers Enabled = 1), then only bad commands (Enable = 1, " + std::to_string(bad_kinds_sent[0]) +
          " wrong CRC, " + std::to_string(bad_kinds_sent[1]) + " counter jumps, " + std::to_string(bad_kinds_sent[2]) +
          " repeated counters): " + std::to_string(bad_answers) + " answered (want 0); free-running " +
          fmt("%.1f", bad_rate) + " frames/s from 2 periods after the last " + "good command (" +
          fmt("%.2f", bad_stalled_s) + " s stalled; nominal " + fmt("%.1f", nominal) + " +-20 %" +
          (bad_rate_ok ? "" : ": the node took bad frames for the box talking") + "); " +
          (bad_first_safe_us > 0 ? "Enabled = 0 " + fmt("%.1f", bad_safe_ms) + " ms after the last good command"
                                 : std::string("never Enabled = 0")) +
          " (want >= " + fmt("%.1f", bad_min_ms) + " ms: the " + std::to_string(wd_ms) + " ms watchdog less 2 " +
          "periods, and at most " + std::to_string(frames_allowed) +
          " free-running frames Enabled = 1 before: " + std::to_string(bad_enabled_free) + ")" +
          (bad_safe_ok                                         ? ""
           : bad_first_safe_us > 0 && bad_safe_ms < bad_min_ms ? "; a bad frame made the node safe"
                                                               : "; bad frames fed the node watchdog"));

  // ---- report
  int failed = 0;
  for (const Check& c : checks) {
    std::printf("%s %-9s %s\n", c.pass ? "PASS" : "FAIL", c.name.c_str(), c.detail.c_str());
    failed += c.pass ? 0 : 1;
  }
  std::printf("cutbox-conformance: %s node on %s: %s (%zu checks, %d failed)\n", opt.master ? "master" : "slave",
              opt.ifname.c_str(), failed == 0 ? "CONFORMS" : "DOES NOT CONFORM", checks.size(), failed);
  if (!opt.json.empty()) {
    std::ofstream out(opt.json);
    out << "{\"role\": \"" << (opt.master ? "master" : "slave") << "\", \"pass\": " << (failed == 0 ? "true" : "false")
        << ", \"period_us\": " << period_us << ", \"watchdog_ms\": " << wd_ms << ", \"checks\": {";
    for (std::size_t i = 0; i < checks.size(); ++i) {
      std::string d;
      for (const char ch : checks[i].detail) {
        d += (ch == '"' || ch == '\\') ? std::string("\\") + ch : std::string(1, ch);
      }
      out << (i > 0 ? ", " : "") << "\"" << checks[i].name << "\": {\"pass\": " << (checks[i].pass ? "true" : "false")
          << ", \"detail\": \"" << d << "\"}";
    }
    out << "}, \"move_mm\": " << move_mm << ", \"hold_mm\": " << hold_mm << ", \"watchdog_safe_ms\": " << safe_ms
        << ", \"bound_ratio_force\": " << med_f << ", \"bound_ratio_torque\": " << med_m
        << ", \"node_force_limit_N\": " << lim_f << ", \"node_torque_limit_Nm\": " << lim_m
        << ", \"node_rate_limit_Nps\": " << lim_r << ", \"node_torque_rate_limit_Nmps\": " << lim_tr
        << ", \"badframe_safe_ms\": " << bad_safe_ms << ", \"rate_bad_fps\": " << bad_rate
        << ", \"rate_listen_fps\": " << r_listen.running << ", \"rate_silent_fps\": " << r_silent.running
        << ", \"rate_listen_raw_fps\": " << r_listen.raw << ", \"rate_silent_raw_fps\": " << r_silent.raw << "}\n";
    if (!out) {
      std::fprintf(stderr, "cutbox-conformance: cannot write %s\n", opt.json.c_str());
      return 1;
    }
  }
  return failed == 0 ? 0 : 1;
}
