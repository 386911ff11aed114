#include "loop_report.h"

#include <cinttypes>
#include <cmath>
#include <utility>

#include <nlohmann/json.hpp>

#include "os_error.h"

namespace cutbox {
namespace {

using Json = nlohmann::ordered_json;

std::string hex64(std::uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016" PRIx64, v);
  return buf;
}

// A double as the report has always written it: 3 decimals.
double milli(double v) { return std::round(v * 1000.0) / 1000.0; }

Json hist_json(const LatencyHistogram& h) {
  Json bins = Json::array();
  for (std::size_t i = 0; i < h.range_us(); ++i) {
    if (h.bin(i) != 0) {
      bins.push_back(Json::array({std::uint64_t{i}, h.bin(i)}));
    }
  }
  return Json{{"count", h.count()},
              {"min", h.min_us()},
              {"avg", milli(h.avg_us())},
              {"p99", h.percentile_us(99, 100)},
              {"max", h.max_us()},
              {"overflow", h.overflow()},
              {"range_us", std::uint64_t{h.range_us()}},
              {"histogram", std::move(bins)}};
}

Json port_json(const Port& p) {
  const PortStats& s = p.stats();
  return Json{{"name", p.name()},
              {"rx_frames", s.rx_frames},
              {"rx_classic", s.rx_classic},
              {"rx_error_frames", s.rx_error_frames},
              {"rx_malformed", s.rx_malformed},
              {"rx_kernel_drops", s.rx_kernel_drops},
              {"rx_cap_hits", s.rx_cap_hits},
              {"rx_errors", s.rx_errors},
              {"tx_frames", s.tx_frames},
              {"tx_full", s.tx_full},
              {"tx_errors", s.tx_errors},
              {"bus_off_events", s.bus_off_events},
              {"restarts", s.restarts},
              {"passive_events", s.passive_events},
              {"warning_events", s.warning_events},
              {"controller_problems", s.controller_problems},
              {"protocol_errors", s.protocol_errors},
              {"ack_errors", s.ack_errors}};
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
  Json j;
  j["period_us"] = std::uint64_t{l.period_us()};
  j["cycles"] = l.cycles();
  j["missed_deadlines"] = l.missed_total();
  j["overrun_cycles"] = l.overrun_cycles();
  j["end"] = r.end;
  j["wake_latency_us"] = hist_json(l.wake_latency());
  j["compute_us"] = hist_json(l.compute());
  if (r.rt != nullptr) {
    const RtReport& rt = *r.rt;
    j["rt"] = Json{{"kernel", rt.kernel},
                   {"preempt_rt", rt.preempt_rt},
                   {"policy", rt.policy},
                   {"priority", rt.priority},
                   {"affinity", rt.affinity},
                   {"isolated_cpus", rt.isolated_cpus},
                   {"memory_locked", rt.memory_locked},
                   {"dma_latency_held", rt.dma_latency_held},
                   {"warnings", rt.warnings}};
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
    j["box"] = Json{{"state", state_text(st.state)},
                    {"fault", static_cast<unsigned>(st.fault)},
                    {"fault_sub", st.fault_sub},
                    {"cycle", st.cycle},
                    {"missed_deadlines", st.missed_deadlines},
                    {"rx", rx},
                    {"rx_bad", bad},
                    {"rx_stale", stale},
                    {"rx_unknown", c.rx_unknown},
                    {"rx_dropped", c.rx_dropped},
                    {"rx_foreign", c.rx_foreign},
                    {"rx_wrong_bus", c.rx_wrong_bus},
                    {"session", hex64(r.box->session())},
                    {"tx_failed_total", r.box->tx_failed_total()}};
  }
  if (r.box_loop != nullptr) {
    const BoxLoopCounters& c = r.box_loop->counters();
    j["loop"] = Json{{"cycles", c.cycles},
                     {"rx_frames", c.rx_frames},
                     {"tx_frames", c.tx_frames},
                     {"tx_failed", c.tx_failed},
                     {"no_port", c.no_port},
                     {"final_sent", c.final_sent},
                     {"final_failed", c.final_failed},
                     {"rx_budget_hits", Json::array({c.rx_budget_hits[kBusMaster], c.rx_budget_hits[kBusSlave],
                                                     c.rx_budget_hits[kBusTrace], c.rx_budget_hits[kBusConsole]})}};
  }
  Json ports = Json::array();
  for (const Port* p : r.ports) {
    ports.push_back(port_json(*p));
  }
  j["ports"] = std::move(ports);
  return j.dump(2, ' ', false, nlohmann::ordered_json::error_handler_t::replace) + "\n";  // argv text may not be UTF-8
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
