// cutbox-busload: worst-case CAN FD bus load of the box's frame set at its
// rates, against the budget (30 % per bus with master and slave on separate
// buses, 60 % on one shared bus). Bit counting: tools/bus_load.h
// (ISO 11898-1:2015, worst-case stuffing).
//
// Exit: 0 within budget, 1 over budget (or a bad parameter file), 2 usage.
#include <cstdint>
#include <cstdio>
#include <string>

#include "command_line.h"
#include "cutbox/box.h"
#include "cutbox/params_generated.h"
#include "tools/bus_load.h"
#include "tools/params_choice.h"

namespace cutbox {
namespace {

constexpr const char* kSynopsis =
    "cutbox-busload [--params FILE | --image FILE | --store FILE] [--arb-bps N] [--data-bps N]\n"
    "               [--period-us N] [--shared] [--trace] [--operator-hz X]";

constexpr const char* kDescription =
    "Worst-case load of each CAN FD control bus from the box's frame set:\n"
    "  master bus  MASTER_CMD + MASTER_STATE every cycle, BOX_STATUS at 100 Hz, OPERATOR_CMD\n"
    "  slave bus   SLAVE_CMD + SLAVE_STATE every cycle, BOX_STATUS at 100 Hz, OPERATOR_CMD\n"
    "  --shared    all of them on one bus (BOX_STATUS once)\n"
    "OPERATOR_CMD is sent on demand; it is counted at a worst-case 10 Hz (--operator-hz) on\n"
    "every control bus. BOX_TRACE (--trace) is outside the control budget: it is shown on\n"
    "its own interface and never changes the verdict. KEY_HELLO_* and KEY_SESSION (the key\n"
    "handshake) run outside ENGAGE/ACTIVE only: listed with rate 0, not in the control budget.\n"
    "\n"
    "Frames: CAN FD base format with bit-rate switch; the arbitration phase (SOF..BRS, CRC\n"
    "delimiter..IFS) at the arbitration rate, the data phase (ESI, DLC, data, stuff count,\n"
    "CRC-17/21 with its fixed stuff bits) at the data rate, worst-case dynamic stuffing.\n"
    "\n"
    "Parameters (--params, --image or --store; default the schema's): bus.arb_bitrate_bps,\n"
    "bus.data_bitrate_bps, loop.period_us and trace.decimation; --arb-bps, --data-bps and\n"
    "--period-us override them.";

constexpr const char* kFooter = "Exit 0 within budget, 1 over budget or a bad parameter file, 2 usage error.";

void print_report(const busload::LoadConfig& cfg, const busload::LoadReport& r) {
  std::printf("CAN FD, ISO 11898-1:2015 base format, BRS, worst-case stuffing\n");
  std::printf("arbitration %u bit/s, data %u bit/s, box period %u us, %s\n\n", cfg.arb_bps, cfg.data_bps, cfg.period_us,
              cfg.shared ? "one shared bus" : "separate master and slave buses");
  std::printf("%-17s %4s %8s %9s %10s %10s\n", "message", "len", "arb bits", "data bits", "frame us", "rate Hz");
  for (std::size_t i = 0; i < proto::kMessageCount; ++i) {
    const auto m = static_cast<proto::Msg>(i);
    if (m == proto::Msg::kBoxTrace && !cfg.trace) {
      continue;
    }
    const busload::FdBitCount b = busload::fd_frame_bits(proto::message(m).len);
    std::printf("%-17s %4u %8u %9u %10.2f %10.1f\n", proto::message(m).name, b.payload_bytes, b.arb_bits(),
                b.data_bits(), busload::frame_time_us(b, cfg.arb_bps, cfg.data_bps), busload::message_rate_hz(m, cfg));
  }
  std::printf("\n");
  for (const busload::BusLoad& bus : r.buses) {
    std::printf("bus %-7s", bus.name.c_str());
    for (const busload::FrameLoad& f : bus.frames) {
      std::printf(" %s %.2f %%", proto::message(f.msg).name, f.load * 100.0);
    }
    if (bus.budget > 0.0) {
      std::printf("\n  load %.2f %% of budget %.0f %%: %s\n", bus.load * 100.0, bus.budget * 100.0,
                  bus.ok() ? "ok" : "OVER BUDGET");
    } else {
      std::printf(
          "\n  load %.2f %%: outside the control budget (own interface, or decimate: "
          "on the master bus it would add %.2f %%)\n",
          bus.load * 100.0, bus.load * 100.0);
    }
  }
  // The key handshake, outside ENGAGE/ACTIVE only: a node re-keying (its watchdog
  // expired) sends KEY_HELLO every 10 ms on top of its free-running states, and
  // the box answers a link at most once per Box::kKeySessionGapUs.
  const auto pct = [&cfg](proto::Msg m, double hz) {
    return busload::frame_time_us(busload::fd_frame_bits(proto::message(m).len), cfg.arb_bps, cfg.data_bps) * hz * 1e-4;
  };
  const double session_hz = 1e6 / static_cast<double>(Box::kKeySessionGapUs);
  const int nodes_per_bus = cfg.shared ? 2 : 1;
  const double keying =
      nodes_per_bus * (pct(proto::Msg::kKeyHelloMaster, 100.0) + pct(proto::Msg::kKeySession, session_hz));
  for (const busload::BusLoad& bus : r.buses) {
    if (bus.budget > 0.0) {
      std::printf(
          "bus %-7s outside ENGAGE/ACTIVE, %s re-keying: + KEY_HELLO 100 Hz + KEY_SESSION %.0f Hz = %.2f %% "
          "(%.2f %%; the control budget is for ENGAGE/ACTIVE, where no handshake frame is sent)\n",
          bus.name.c_str(), cfg.shared ? "both nodes" : "its node", session_hz, keying, bus.load * 100.0 + keying);
    }
  }
  std::printf("verdict: %s\n", r.ok() ? "within budget" : "OVER BUDGET");
}

int run(int argc, char** argv) {
  busload::LoadConfig cfg;
  tools::ParamsChoice params;
  std::uint32_t arb = 0;
  std::uint32_t data = 0;
  std::uint32_t period = 0;
  auto app = cli::make_app("cutbox-busload", kSynopsis, kDescription, kFooter);
  tools::add_params_options(*app, &params, "the box's");
  const auto positive = CLI::Range(std::uint32_t{1}, std::uint32_t{0xFFFFFFFFU});
  CLI::Option* arb_opt =
      app->add_option("--arb-bps", arb, "arbitration bit rate (default: the parameters' bus.arb_bitrate_bps)")
          ->type_name("N")
          ->check(positive);
  CLI::Option* data_opt = app->add_option("--data-bps", data, "data phase bit rate (default: bus.data_bitrate_bps)")
                              ->type_name("N")
                              ->check(positive);
  CLI::Option* period_opt =
      app->add_option("--period-us", period, "box cycle (default: loop.period_us)")->type_name("N")->check(positive);
  app->add_flag("--shared", cfg.shared, "master and slave on one bus (budget 60 %; separate: 30 % each)");
  app->add_flag("--trace", cfg.trace, "add BOX_TRACE every trace.decimation cycles on its own interface");
  app->add_option("--operator-hz", cfg.operator_hz, "worst-case OPERATOR_CMD rate (default 10)")
      ->type_name("X")
      ->check(CLI::Validator(
          [](const std::string& v) {
            double x = -1.0;
            return CLI::detail::lexical_cast(v, x) && x >= 0.0 && x <= 1e6 ? std::string()
                                                                           : std::string("needs a rate >= 0");
          },
          ""));
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }
  const bool have_arb = arb_opt->count() > 0;
  const bool have_data = data_opt->count() > 0;
  const bool have_period = period_opt->count() > 0;
  tools::LoadedParams loaded;
  std::string error;
  if (!tools::load_params(params, &loaded, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 1;
  }
  const Params& p = loaded.params;
  cfg.arb_bps = have_arb ? arb : p.bus.arb_bitrate_bps;
  cfg.data_bps = have_data ? data : p.bus.data_bitrate_bps;
  cfg.period_us = have_period ? period : p.loop.period_us;
  cfg.trace_decimation = p.trace.decimation;
  if (cfg.data_bps < cfg.arb_bps) {
    return cli::usage_error(*app, "the data bit rate must not be below the arbitration bit rate");
  }

  const busload::LoadReport r = busload::compute_load(cfg);
  print_report(cfg, r);
  return r.ok() ? 0 : 1;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
