// The daemon's statistics at exit: a text summary and a JSON document
// (--stats-json, written with nlohmann-json), from the loop, the box, the ports
// and the RT report. Exit path only (allocates): never inside the loop.
//
// JSON: {"period_us", "cycles", "missed_deadlines", "overrun_cycles",
//   "wake_latency_us" and "compute_us": {"count","min","avg","p99","max",
//     "overflow","range_us","histogram":[[us,count],...] (non-empty bins)},
//   "rt": {...RtReport}, "box": {"state","fault","fault_sub","cycle",...},
//   "ports": [{"name", PortStats...}], "loop": {BoxLoopCounters}, "end": "..."}
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "box_loop.h"
#include "cutbox/box.h"
#include "periodic_loop.h"
#include "port.h"
#include "rt_setup.h"

namespace cutbox {

struct RunReport {
  const PeriodicLoop* loop = nullptr;
  const Box* box = nullptr;
  const BoxLoop* box_loop = nullptr;
  const RtReport* rt = nullptr;
  std::vector<const Port*> ports;  ///< each port once
  std::string end;                 ///< "signal SIGTERM", "cycle limit"
};

std::string run_report_json(const RunReport& r);
void print_run_report(std::FILE* out, const RunReport& r);

const char* state_text(State s) noexcept;

}  // namespace cutbox
