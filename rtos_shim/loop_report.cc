#include "loop_report.h"

#include <cinttypes>

#include "os_error.h"

namespace cutbox {
namespace {

std::string json_string(const std::string& s) {
  std::string o = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
      o += buf;
    } else {
      o += c;
    }
  }
  return o + "\"";
}

std::string num(std::uint64_t v) { return std::to_string(v); }

std::string hex64(std::uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016" PRIx64, v);
  return buf;
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", v);
  return buf;
}

std::string hist_json(const LatencyHistogram& h) {
  std::string s = "{\"count\": " + num(h.count()) + ", \"min\": " + num(h.min_us()) + ", \"avg\": " + num(h.avg_us()) +
                  ", \"p99\": " + num(h.percentile_us(99, 100)) + ", \"max\": " + num(h.max_us()) +
                  ", \"overflow\": " + num(h.overflow()) + ", \"range_us\": " + num(std::uint64_t{h.range_us()}) +
                  ", \"histogram\": [";
  bool first = true;
  for (std::size_t i = 0; i < h.range_us(); ++i) {
    if (h.bin(i) == 0) {
      continue;
    }
    s += first ? "" : ", ";
    s += "[" + num(std::uint64_t{i}) + ", " + num(h.bin(i)) + "]";
    first = false;
  }
  return s + "]}";
}

std::string port_json(const Port& p) {
  const PortStats& s = p.stats();
  std::string o = "{\"name\": " + json_string(p.name());
  const auto field = [&o](const char* k, std::uint64_t v) { o += std::string(", \"") + k + "\": " + num(v); };
  field("rx_frames", s.rx_frames);
  field("rx_classic", s.rx_classic);
  field("rx_error_frames", s.rx_error_frames);
  field("rx_malformed", s.rx_malformed);
  field("rx_kernel_drops", s.rx_kernel_drops);
  field("rx_cap_hits", s.rx_cap_hits);
  field("rx_errors", s.rx_errors);
  field("tx_frames", s.tx_frames);
  field("tx_full", s.tx_full);
  field("tx_errors", s.tx_errors);
  field("bus_off_events", s.bus_off_events);
  field("restarts", s.restarts);
  field("passive_events", s.passive_events);
  field("warning_events", s.warning_events);
  field("controller_problems", s.controller_problems);
  field("protocol_errors", s.protocol_errors);
  field("ack_errors", s.ack_errors);
  return o + "}";
}

void print_hist(std::FILE* out, const char* what, const LatencyHistogram& h) {
  std::fprintf(out,
               "cutbox: %-17s min %" PRIu64 " us, avg %.1f us, p99 %" PRIu64 " us, max %" PRIu64 " us (%" PRIu64
               " samples, %" PRIu64 " >= %u us)\n",
               what, h.min_us(), h.avg_us(), h.percentile_us(99, 100), h.max_us(), h.count(), h.overflow(),
               h.range_us());
}

}  // namespace

const char* state_text(State s) noexcept {
  switch (s) {
    case State::kBoot:
      return "BOOT";
    case State::kIdle:
      return "IDLE";
    case State::kEngage:
      return "ENGAGE";
    case State::kActive:
      return "ACTIVE";
    case State::kFault:
      return "FAULT";
  }
  return "?";
}

std::string run_report_json(const RunReport& r) {
  const PeriodicLoop& l = *r.loop;
  std::string s = "{\n";
  s += "  \"period_us\": " + num(std::uint64_t{l.period_us()}) + ",\n";
  s += "  \"cycles\": " + num(l.cycles()) + ",\n";
  s += "  \"missed_deadlines\": " + num(l.missed_total()) + ",\n";
  s += "  \"overrun_cycles\": " + num(l.overrun_cycles()) + ",\n";
  s += "  \"end\": " + json_string(r.end) + ",\n";
  s += "  \"wake_latency_us\": " + hist_json(l.wake_latency()) + ",\n";
  s += "  \"compute_us\": " + hist_json(l.compute()) + ",\n";
  if (r.rt != nullptr) {
    const RtReport& rt = *r.rt;
    s += "  \"rt\": {\"kernel\": " + json_string(rt.kernel) +
         ", \"preempt_rt\": " + (rt.preempt_rt ? "true" : "false") + ", \"policy\": " + json_string(rt.policy) +
         ", \"priority\": " + std::to_string(rt.priority) + ", \"affinity\": " + json_string(rt.affinity) +
         ", \"isolated_cpus\": " + json_string(rt.isolated_cpus) +
         ", \"memory_locked\": " + (rt.memory_locked ? "true" : "false") +
         ", \"dma_latency_held\": " + (rt.dma_latency_held ? "true" : "false") +
         ", \"warnings\": " + std::to_string(rt.warnings) + "},\n";
  }
  if (r.box != nullptr) {
    const Status& st = r.box->outputs().status;
    const BoxCounters& c = r.box->counters();
    std::uint64_t rx = 0;
    std::uint64_t bad = 0;
    std::uint64_t stale = 0;
    for (std::size_t i = 0; i < proto::kMessageCount; ++i) {
      rx += c.rx[i];
      bad += c.rx_bad[i];
      stale += c.rx_stale[i];
    }
    s += "  \"box\": {\"state\": " + json_string(state_text(st.state)) +
         ", \"fault\": " + std::to_string(static_cast<unsigned>(st.fault)) +
         ", \"fault_sub\": " + std::to_string(st.fault_sub) + ", \"cycle\": " + std::to_string(st.cycle) +
         ", \"missed_deadlines\": " + std::to_string(st.missed_deadlines) + ", \"rx\": " + num(rx) +
         ", \"rx_bad\": " + num(bad) + ", \"rx_stale\": " + num(stale) +
         ", \"rx_unknown\": " + std::to_string(c.rx_unknown) + ", \"rx_dropped\": " + std::to_string(c.rx_dropped) +
         ", \"rx_foreign\": " + std::to_string(c.rx_foreign) + ", \"rx_wrong_bus\": " + std::to_string(c.rx_wrong_bus) +
         ", \"session\": \"" + hex64(r.box->session()) + "\"" +
         ", \"tx_failed_total\": " + std::to_string(r.box->tx_failed_total()) + "},\n";
  }
  if (r.box_loop != nullptr) {
    const BoxLoopCounters& c = r.box_loop->counters();
    s += "  \"loop\": {\"cycles\": " + num(c.cycles) + ", \"rx_frames\": " + num(c.rx_frames) +
         ", \"tx_frames\": " + num(c.tx_frames) + ", \"tx_failed\": " + num(c.tx_failed) +
         ", \"no_port\": " + num(c.no_port) + ", \"final_sent\": " + (c.final_sent ? "true" : "false") +
         ", \"final_failed\": " + std::to_string(c.final_failed) + ", \"rx_budget_hits\": [" +
         num(c.rx_budget_hits[kBusMaster]) + ", " + num(c.rx_budget_hits[kBusSlave]) + ", " +
         num(c.rx_budget_hits[kBusTrace]) + ", " + num(c.rx_budget_hits[kBusConsole]) + "]},\n";
  }
  s += "  \"ports\": [";
  for (std::size_t i = 0; i < r.ports.size(); ++i) {
    s += (i > 0 ? ", " : "") + port_json(*r.ports[i]);
  }
  s += "]\n}\n";
  return s;
}

void print_run_report(std::FILE* out, const RunReport& r) {
  const PeriodicLoop& l = *r.loop;
  std::fprintf(out,
               "cutbox: stopped (%s) after %" PRIu64 " cycles of %u us; missed deadlines %" PRIu64 " (in %" PRIu64
               " cycles)\n",
               r.end.c_str(), l.cycles(), l.period_us(), l.missed_total(), l.overrun_cycles());
  print_hist(out, "wake-up latency:", l.wake_latency());
  print_hist(out, "compute time:", l.compute());
  if (r.box != nullptr) {
    const Status& st = r.box->outputs().status;
    const BoxCounters& c = r.box->counters();
    std::uint64_t rx = 0;
    std::uint64_t bad = 0;
    for (std::size_t i = 0; i < proto::kMessageCount; ++i) {
      rx += c.rx[i];
      bad += c.rx_bad[i];
    }
    std::fprintf(out,
                 "cutbox: box %s (fault %u, sub-code 0x%04X) at cycle %u; frames judged %" PRIu64 ", bad %" PRIu64
                 ", unknown %u, dropped %u, foreign sender %u, wrong bus %u; sends failed %u\n",
                 state_text(st.state), static_cast<unsigned>(st.fault), static_cast<unsigned>(st.fault_sub), st.cycle,
                 rx, bad, c.rx_unknown, c.rx_dropped, c.rx_foreign, c.rx_wrong_bus, r.box->tx_failed_total());
  }
  if (r.box_loop != nullptr) {
    const BoxLoopCounters& c = r.box_loop->counters();
    std::fprintf(out, "cutbox: final safe commands (master zero wrench, slave HOLD) %s\n",
                 !c.final_sent ? "NOT sent" : (c.final_failed == 0 ? "sent" : "sent, some REFUSED by the interface"));
  }
  for (const Port* p : r.ports) {
    const PortStats& s = p->stats();
    std::fprintf(out,
                 "cutbox: port %s: rx %" PRIu64 " (classic %" PRIu64 ", error frames %" PRIu64 ", kernel drops %" PRIu64
                 "), tx %" PRIu64 ", tx refused %" PRIu64 " (queue full) + %" PRIu64 " (other%s%s)",
                 p->name().c_str(), s.rx_frames, s.rx_classic, s.rx_error_frames, s.rx_kernel_drops, s.tx_frames,
                 s.tx_full, s.tx_errors, s.last_tx_errno != 0 ? ", last: " : "",
                 s.last_tx_errno != 0 ? errno_text(s.last_tx_errno).c_str() : "");
    if (s.bus_off_events + s.passive_events + s.controller_problems + s.protocol_errors > 0) {
      std::fprintf(out,
                   "; bus-off %" PRIu64 ", restarts %" PRIu64 ", error-passive %" PRIu64
                   ", controller problems %" PRIu64 ", protocol errors %" PRIu64,
                   s.bus_off_events, s.restarts, s.passive_events, s.controller_problems, s.protocol_errors);
    }
    std::fprintf(out, "\n");
  }
}

}  // namespace cutbox
