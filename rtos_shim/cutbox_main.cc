// cutbox: the box's daemon, and its composition root. Every object of
// the daemon is built here, once, before the loop; nothing else is global
// except the stop flag a signal handler must reach (stop_signal.h).
//
// Usage (daemon_options.cc; rtos_shim/command_line.h conventions):
//   cutbox --master-if IF --slave-if IF [--image FILE | --store FILE]
//          [--trace-if IF] [--console-if IF] [--priority N] [--cpu N]
//          [--cycles N] [--stats-json FILE] [--null-port] [--emulator] [--keys FILE]
//
// Start (the steps before the loop are in daemon_start.cc): parameters (an image
// file compiled by cutbox-param, or the A/B store through load_boot_params(),
// read once; the daemon does not read TOML) and the core's verdict on them
// -> the link keys (below) -> the boot's Session (64 bits from getrandom(2), see below) -> the Box ->
// with --emulator, the link kind of every interface -> ports (SocketCAN, or
// LoopbackPort with --null-port) -> signal handlers -> sd_notify -> RT setup
// and its report -> the loop (BoxLoop) -> at the end, safe commands, the
// statistics, exit 0. The period is the parameters' loop.period_us.
//
// Image targets and real time (CONTROL_SPEC 7 "Image and start-up"):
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
// Link keys: see daemon_start.h.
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
// bus.console_bus, --priority 0 with a cell image without --emulator, and
// --params (gone: the daemon boots from --image or --store); 1 no Session from the OS random
// source, an interface that is missing, down or not CAN FD, --emulator on a
// link that is not virtual CAN, a key store that does not load, or another
// start-up failure; 3 real time refused: a cell image without --emulator and
// SCHED_FIFO or mlockall failed (each failure named with its errno; no frame
// sent); 4 no usable link keys: neither --keys nor $CREDENTIALS_DIRECTORY
// without --emulator, or the public TEST keys without --emulator (before the
// Session is drawn and any socket opened: no frame sent).
#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>

#include "box_loop.h"
#include "clock.h"
#include "cutbox/box.h"
#include "cutbox/core.h"
#include "cutbox/envelope.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/params_generated.h"
#include "daemon_options.h"
#include "daemon_start.h"
#include "loop_report.h"
#include "os_error.h"
#include "periodic_loop.h"
#include "rt_setup.h"
#include "sd_notify.h"
#include "session.h"
#include "stop_signal.h"

namespace cd = cutbox::daemon;
using cutbox::Box;
using cutbox::BoxConfig;

int main(int argc, char** argv) {
  cd::Options opt;
  const int arg_rc = cd::parse_args(argc, argv, &opt);
  if (arg_rc >= 0) {
    return arg_rc;
  }

  // ---- parameters (read once)
  const cd::Loaded loaded = cd::load_parameters(opt);
  const cutbox::Params& params = loaded.params;
  const std::uint16_t load_error = loaded.load_error;
  const std::string& params_note = loaded.note;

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
    return cd::usage_error(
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
      return cd::usage_error(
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
      return cd::usage_error("--console-if " + opt.console_if + " is only for bus.console_bus = 2; the image's is " +
                             std::to_string(console_bus) + " (the console on the " +
                             (console_bus == 1U ? "slave" : "master") + " bus)");
    }
  }

  // ---- the link keys (read once; before the Session is drawn and any socket
  // opened). The ring is declared before the Box: it outlives it.
  cd::LinkKeys keys;
  {
    const int rc = cd::load_link_keys(opt, &keys);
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
    const int rc = cd::check_emulator_links(opt, &links_note);
    if (rc >= 0) {
      return rc;
    }
  } else if (!opt.null_port) {
    // A cell: each CAN controller at the image's bit rates (docs/bringup.md).
    const cutbox::Params& p = box->core().params();
    const int rc = cd::check_cell_links(opt, p.bus.arb_bitrate_bps, p.bus.data_bitrate_bps, &links_note);
    if (rc >= 0) {
      return rc;
    }
  }

  cd::OpenPorts open;
  {
    const int rc = cd::open_ports(opt, box_cfg.shared_bus, box_cfg.trace_own_iface, console_own, &open);
    if (rc >= 0) {
      return rc;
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
  auto box_loop = std::make_unique<cutbox::BoxLoop>(*box, *loop, open.ports, &notifier);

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
                 what.c_str(), cd::kExitRealTime);
    return cd::kExitRealTime;
  }
  if (opt.emulator) {
    std::printf("cutbox: --emulator: %s; image target %s; real time not required%s\n",
                opt.null_port ? "in-process null ports" : ("virtual CAN links " + links_note).c_str(),
                params.image.target == cutbox::kImageTargetEmulator ? "emulator" : "cell",
                rt_report.warnings > 0 ? " (see the warnings above)" : "");
  } else {
    std::printf(
        "cutbox: image target %s%s%s\n",
        params.image.target == cutbox::kImageTargetEmulator ? "emulator (refused: no --emulator)" : "cell",
        rt_required ? "; real time in place" : "; the box stays in FAULT(PARAM_INVALID): real time not required",
        links_note.empty() ? "" : ("; links " + links_note).c_str());
  }
  std::printf("cutbox: period %u us; master %s, slave %s%s; trace %s; %s; parameters: %s\n", period_us,
              opt.master_if.c_str(), opt.slave_if.c_str(), box_cfg.shared_bus ? " (one shared bus)" : "",
              opt.trace_if.empty() ? "on the master bus when enabled" : opt.trace_if.c_str(),
              opt.null_port ? "in-process null ports (no bus)" : "SocketCAN FD", params_note.c_str());
  std::printf("cutbox: session 0x%016" PRIx64 " (this boot's, from getrandom); console on %s\n", box->session(),
              console_own ? (opt.console_if + " (its own interface)").c_str()
                          : (console_bus == 1 ? "the slave bus" : "the master bus"));
  std::printf("cutbox: link keys from %s: %s\n", keys.source.c_str(), cd::describe_keys(*keys.ring).c_str());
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
  for (cutbox::Port* p : {open.master.get(), open.slave.get(), open.trace.get(), open.console.get()}) {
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
