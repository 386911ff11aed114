// cutbox-conformance: checks ONE device node on a bus against
// docs/device_contract.md, acting as the box toward it (issue 3):
//
//   cutbox-conformance --role master|slave --if IF [--seconds N]
//                      [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]
//                      [--probe-N F] [--json FILE] [--priority N]
//
// The node must be alone with this tool on IF (no box). The tool runs the box's
// period (loop.period_us of the parameters) with clock_nanosleep and goes
// through these phases (durations in seconds, counted in its own periods):
//
//   listen  1.0   sends nothing: the node must free-run at its nominal period, safe
//   answer  N     (--seconds, default 3) Enable = 0, zero wrench, every period
//   move    0.25  Enable = 1 with the probe wrench W: the node must move along W
//   settle  0.5   Enable = 0, zero wrench
//   hold    0.3   Enable = 0 with W: the slave must not move (HOLD), the master must
//                 not be pushed along W (zero force)
//   na      0.1   Enable = 1 with Fx "not available" (INT32_MIN): invalid, the node
//                 must stay safe (Enabled = 0) and not move
//   armed   0.3   Enable = 1, zero wrench: the node reports Enabled = 1
//   silent  max(3 x watchdog, 1 s)  sends nothing: within its watchdog the node must
//                 report Enabled = 0, and keep sending at its nominal period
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
#include <vector>

#include "clock.h"
#include "cutbox/box.h"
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

enum class Phase : std::uint8_t { kListen, kAnswer, kMove, kSettle, kHold, kNa, kArmed, kSilent, kDone };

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
};

struct Sent {
  std::uint32_t cycle;
  std::uint64_t t_us;
  Phase phase;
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
  enum class Kind : std::uint8_t { kAnswer, kFreeRun, kExtra, kUnknownEcho, kBad } kind = Kind::kBad;
};

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox-conformance --role master|slave --if IF [--seconds N]\n"
               "                          [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]\n"
               "                          [--probe-N F] [--json FILE] [--priority N]\n"
               "  Acts as the box toward ONE node on IF (nothing else may command it) and checks it\n"
               "  against docs/device_contract.md: frames, counters, values, answers, rates, HOLD,\n"
               "  'not available', and its watchdog when the box falls silent. One line per check.\n"
               "  --seconds N       length of the answer phase (default 3)\n"
               "  --params/--image/--store  the parameters (period, E2E step) the node is set up for\n"
               "  --watchdog-ms N   the node watchdog to hold it to (default: the contract's for the\n"
               "                    parameters: 20 ms at 1 kHz, max(100 ms, 2.5 x box timeout) beyond)\n"
               "  --probe-N F       probe force along +x (default 1 N; small on purpose: it moves the\n"
               "                    device for 0.25 s)\n"
               "  --json FILE       the checks and measured values as JSON\n"
               "  --priority N      SCHED_FIFO priority 1..98 of the tool's loop, as the box's (default 0)\n"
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
    const char* known[] = {"--role",  "--if",          "--seconds", "--params", "--image",
                           "--store", "--watchdog-ms", "--probe-N", "--json",   "--priority"};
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
  const std::array<std::uint64_t, 8> len = {periods(1.0), periods(opt.answer_s), periods(0.25), periods(0.5),
                                            periods(0.3), periods(0.1),          periods(0.3),  periods(silent_s)};
  std::printf("cutbox-conformance: %s node on %s: period %" PRIu64
              " us, node watchdog %u ms (%s), probe %.1f N "
              "along +x; parameters: %s\n",
              opt.master ? "master" : "slave", opt.ifname.c_str(), period_us, wd_ms,
              opt.watchdog_ms > 0 ? "given" : "contract default", opt.probe_N, lp.note.c_str());
  std::fflush(stdout);

  cutbox::MonotonicClock clock;
  std::vector<Sent> sent;
  std::vector<Rx> rx;
  sent.reserve(static_cast<std::size_t>(periods(opt.answer_s) + 2000U));
  rx.reserve(sent.capacity() * 2U);
  std::vector<std::uint64_t> wakes;  // this tool's own wake-ups: its stalls are the guest's
  wakes.reserve(rx.capacity());
  std::uint64_t foreign_cmds = 0;
  std::uint32_t cycle = 1000;  // any start: nodes must not assume 0
  std::uint8_t counter = 0;
  std::array<CanFrame, 64> buf{};
  const Vec4 probe(opt.probe_N, 0.0, 0.0, 0.0);
  std::uint64_t t = clock.now_us();
  std::uint64_t next = t + period_us;
  std::uint64_t send_fail = 0;
  const volatile std::sig_atomic_t* stop = cutbox::stop_flag();
  for (std::size_t ph = 0; ph < len.size() && *stop == 0; ++ph) {
    const auto phase = static_cast<Phase>(ph);
    for (std::uint64_t k = 0; k < len[ph] && *stop == 0; ++k) {
      clock.sleep_until_us(next);
      const std::uint64_t now = clock.now_us();
      wakes.push_back(now);
      next += period_us;
      if (next <= now) {
        next = now + period_us;  // late: no burst of commands
      }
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
          rx.push_back(r);
        }
        if (n < buf.size()) {
          break;
        }
      }
      if (phase == Phase::kListen || phase == Phase::kSilent) {
        continue;
      }
      cutbox::proto::CommandView c;
      c.box_state = phase == Phase::kAnswer || phase == Phase::kSettle ? cutbox::State::kIdle : cutbox::State::kActive;
      c.cycle = ++cycle;
      c.enable = phase == Phase::kMove || phase == Phase::kNa || phase == Phase::kArmed;
      c.wrench = (phase == Phase::kMove || phase == Phase::kHold) ? probe : Vec4::Zero();
      if (phase == Phase::kNa) {
        c.wrench = probe;
        c.wrench(0) = std::nan("");  // encodes as INT32_MIN: "not available"
      }
      CanFrame f;
      cutbox::proto::encode_command(cmd_msg, c, counter++, &f);
      const std::uint64_t t_send = clock.now_us();  // before: the node cannot have it earlier
      if (!port.send(f)) {
        ++send_fail;
      }
      sent.push_back(Sent{c.cycle, t_send, phase});
    }
  }
  // Late answers of the last commands.
  clock.sleep_until_us(clock.now_us() + 2U * period_us);
  for (std::size_t n = port.recv_all(buf.data(), buf.size()); n > 0; n = port.recv_all(buf.data(), buf.size())) {
    (void)n;
  }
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
  const std::uint32_t first_cycle = sent.empty() ? 0 : sent.front().cycle;
  bool any_answer = false;
  for (Rx& r : rx) {
    if (!r.decoded) {
      r.kind = Rx::Kind::kBad;
      continue;
    }
    const std::uint32_t e = r.v.echo_cycle;
    const bool known = !sent.empty() && e >= first_cycle && e - first_cycle < sent.size();
    if (!known) {
      r.kind = any_answer ? Rx::Kind::kUnknownEcho : Rx::Kind::kFreeRun;
      unknown_echo += any_answer ? 1U : 0U;
      free_running += any_answer ? 0U : 1U;
      continue;
    }
    const std::size_t idx = e - first_cycle;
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
  const std::uint64_t silence_from = sent.empty() ? 0 : sent.back().t_us;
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
    double along_max = 0.0;  // max (p - p0).w
    double norm_max = 0.0;   // max |p - p0|
    std::uint64_t enabled = 0;
    std::uint64_t chain_open = 0;
  };
  const auto motion = [&](Phase ph) {
    Motion m;
    Vec3 p0 = Vec3::Zero();
    for (const Rx& r : rx) {
      if (r.kind != Rx::Kind::kAnswer) {
        continue;
      }
      const std::uint32_t e = r.v.echo_cycle;
      if (sent[e - first_cycle].phase != ph) {
        continue;
      }
      const Vec3 p = r.v.state.pose.head<3>();
      if (m.n == 0) {
        p0 = p;
      }
      ++m.n;
      m.enabled += r.v.enabled ? 1U : 0U;
      m.chain_open += r.v.state.chain_closed ? 0U : 1U;
      m.along_max = std::max(m.along_max, (p - p0).dot(w_dir));
      m.norm_max = std::max(m.norm_max, (p - p0).norm());
    }
    return m;
  };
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
        << ", \"rate_listen_fps\": " << r_listen.running << ", \"rate_silent_fps\": " << r_silent.running
        << ", \"rate_listen_raw_fps\": " << r_listen.raw << ", \"rate_silent_raw_fps\": " << r_silent.raw << "}\n";
    if (!out) {
      std::fprintf(stderr, "cutbox-conformance: cannot write %s\n", opt.json.c_str());
      return 1;
    }
  }
  return failed == 0 ? 0 : 1;
}
