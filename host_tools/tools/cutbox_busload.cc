// cutbox-busload: worst-case CAN FD bus load of the box's frame set at its
// rates, against the budget (30 % per bus with master and slave on separate
// buses, 60 % on one shared bus). Bit counting: tools/bus_load.h
// (ISO 11898-1:2015, worst-case stuffing).
//
// Exit: 0 within budget, 1 over budget (or a bad parameter file), 2 usage.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "cutbox/box.h"
#include "cutbox/params_generated.h"
#include "params/param_source.h"
#include "tools/bus_load.h"

namespace cutbox {
namespace {

constexpr const char* kUsage =
    "usage: cutbox-busload [--params FILE] [--arb-bps N] [--data-bps N] [--period-us N]\n"
    "                      [--shared] [--trace] [--operator-hz X]\n";

constexpr const char* kHelp =
    "\n"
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
    "Options:\n"
    "  --params FILE   parameter source (TOML, as cutbox-law): bus.arb_bitrate_bps,\n"
    "                  bus.data_bitrate_bps, loop.period_us, trace.decimation. Flags override it.\n"
    "  --arb-bps N     arbitration bit rate (default 1000000)\n"
    "  --data-bps N    data phase bit rate (default 5000000)\n"
    "  --period-us N   box cycle (default 1000)\n"
    "  --shared        master and slave on one bus (budget 60 %; separate: 30 % each)\n"
    "  --trace         add BOX_TRACE every trace.decimation cycles on its own interface\n"
    "  --operator-hz X worst-case OPERATOR_CMD rate (default 10)\n"
    "Exit 0 within budget, 1 over budget or a bad parameter file, 2 usage error.\n";

bool parse_u32(const char* s, std::uint32_t* out) {
  char* end = nullptr;
  const unsigned long long v = std::strtoull(s, &end, 10);
  if (end == s || *end != '\0' || v == 0 || v > 0xFFFFFFFFULL || s[0] == '-') {
    return false;
  }
  *out = static_cast<std::uint32_t>(v);
  return true;
}

bool parse_double(const char* s, double* out) {
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (end == s || *end != '\0' || !(v >= 0.0) || v > 1e6) {
    return false;
  }
  *out = v;
  return true;
}

int usage_error(const std::string& what) {
  std::fprintf(stderr, "cutbox-busload: %s\n%s", what.c_str(), kUsage);
  return 2;
}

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
  const char* params_path = nullptr;
  bool have_arb = false;
  bool have_data = false;
  bool have_period = false;
  std::uint32_t arb = 0;
  std::uint32_t data = 0;
  std::uint32_t period = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* { return (i + 1 < argc) ? argv[++i] : nullptr; };
    if (a == "--help" || a == "-h") {
      std::printf("%s%s", kUsage, kHelp);
      return 0;
    }
    if (a == "--shared") {
      cfg.shared = true;
    } else if (a == "--trace") {
      cfg.trace = true;
    } else if (a == "--params") {
      params_path = value();
      if (params_path == nullptr) return usage_error("--params needs a file");
    } else if (a == "--arb-bps" || a == "--data-bps" || a == "--period-us") {
      const char* v = value();
      std::uint32_t x = 0;
      if (v == nullptr || !parse_u32(v, &x)) return usage_error(a + " needs a positive integer");
      if (a == "--arb-bps") {
        arb = x;
        have_arb = true;
      } else if (a == "--data-bps") {
        data = x;
        have_data = true;
      } else {
        period = x;
        have_period = true;
      }
    } else if (a == "--operator-hz") {
      const char* v = value();
      if (v == nullptr || !parse_double(v, &cfg.operator_hz)) return usage_error("--operator-hz needs a rate >= 0");
    } else {
      return usage_error("unknown argument '" + a + "'");
    }
  }

  Params p = default_params();
  if (params_path != nullptr) {
    const SourceResult src = load_param_source(params_path);
    if (!src.ok()) {
      for (const SourceError& e : src.errors) {
        std::fprintf(stderr, "%s\n", e.message.c_str());
      }
      return 1;
    }
    p = src.params;
  }
  cfg.arb_bps = have_arb ? arb : p.bus.arb_bitrate_bps;
  cfg.data_bps = have_data ? data : p.bus.data_bitrate_bps;
  cfg.period_us = have_period ? period : p.loop.period_us;
  cfg.trace_decimation = p.trace.decimation;
  if (cfg.data_bps < cfg.arb_bps) {
    return usage_error("the data bit rate must not be below the arbitration bit rate");
  }

  const busload::LoadReport r = busload::compute_load(cfg);
  print_report(cfg, r);
  return r.ok() ? 0 : 1;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
