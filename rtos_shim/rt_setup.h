// Real-time setup of the daemon's process, and the report of what it got
// (DESIGN.md "Real time").
//
//   mlockall(MCL_CURRENT | MCL_FUTURE)   no page faults on the loop's memory
//   stack prefault                       the stack pages the loop may touch are
//                                        faulted in (and locked) before it runs
//   CPU affinity (optional)              sched_setaffinity to one CPU
//   SCHED_FIFO, priority 1..98           never 99: that belongs to the kernel's
//                                        own threads (watchdog, migration)
//   /dev/cpu_dma_latency = 0             held open for the process's life: no
//                                        deep C-states, as cyclictest does
//   timer slack 1 ns                     matters only in the SCHED_OTHER fallback
//   (AddressSanitizer builds skip mlockall: its shadow memory cannot be locked)
// Without the rights for one of them (no CAP_SYS_NICE / LimitRTPRIO, a small
// LimitMEMLOCK, ...) it warns with one line naming what failed and the errno,
// and runs on: the loop still works, only its latency is not bounded.
// Required real time (RtOptions::required: a cell image without --emulator,
// CONTROL_SPEC 7 "Image and start-up"): a failure of mlockall or of SCHED_FIFO
// (or priority 0) is an error line instead and is listed in RtReport::failures;
// the caller refuses to run.
// The other items (affinity, DMA latency, timer slack) stay warnings, and so
// does the AddressSanitizer build's skipped mlockall (never a control build).
//
// At start it reports: the kernel, PREEMPT_RT (/sys/kernel/realtime), isolated
// and nohz_full CPUs, the scheduling policy/priority and affinity actually in
// effect, whether memory is locked and the DMA latency held.
#pragma once

#include <cstddef>
#include <cstdio>
#include <string>
#include <vector>

namespace cutbox {

struct RtOptions {
  int priority = 80;  ///< SCHED_FIFO priority, 1..98; 0: stay SCHED_OTHER
  int cpu = -1;       ///< pin to this CPU; -1: leave the affinity as inherited
  bool lock_memory = true;
  std::size_t stack_prefault_bytes = std::size_t{256} * 1024U;
  bool hold_dma_latency = true;
  /// SCHED_FIFO and mlockall must succeed: their failures are errors, listed in
  /// RtReport::failures (the daemon then refuses to run).
  bool required = false;
};

/// What the process ended up with (after apply()).
struct RtReport {
  std::string kernel;         ///< uname -r
  bool preempt_rt = false;    ///< /sys/kernel/realtime reads 1
  std::string realtime_note;  ///< how that was determined
  std::string isolated_cpus;  ///< /sys/devices/system/cpu/isolated ("" none)
  std::string nohz_full;      ///< /sys/devices/system/cpu/nohz_full
  std::string policy;         ///< "SCHED_FIFO", "SCHED_OTHER", ...
  int priority = 0;           ///< sched_priority in effect
  std::string affinity;       ///< CPUs allowed, e.g. "0-1" or "1"
  bool memory_locked = false;
  bool dma_latency_held = false;
  int warnings = 0;
  /// With RtOptions::required: what failed of SCHED_FIFO and mlockall, one
  /// entry each, e.g. "sched_setscheduler(SCHED_FIFO, 80) failed: Operation not
  /// permitted (EPERM)". Empty: the real time the loop needs is in place.
  std::vector<std::string> failures;
};

class RtSetup {
 public:
  RtSetup() = default;
  RtSetup(const RtSetup&) = delete;
  RtSetup& operator=(const RtSetup&) = delete;
  RtSetup(RtSetup&&) = delete;
  RtSetup& operator=(RtSetup&&) = delete;
  /// Releases /dev/cpu_dma_latency.
  ~RtSetup();

  /// Applies `opt` to the calling thread/process. Warnings go to `warn` (one
  /// line each, "cutbox: warning: ..."), and so do errors when opt.required
  /// ("cutbox: error: ...", also in RtReport::failures); it never stops early:
  /// every item is tried, so one run names everything that is missing.
  RtReport apply(const RtOptions& opt, std::FILE* warn);

  /// One-line summary of a report, for the start-up log.
  static std::string describe(const RtReport& r);

 private:
  int dma_fd_ = -1;
};

}  // namespace cutbox
