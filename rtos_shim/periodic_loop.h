// PeriodicLoop: the timing of the control loop.
//
// A fixed grid of deadlines t0 + k * period on the Clock (CLOCK_MONOTONIC in the
// daemon); absolute sleeps, so a late wake-up never shifts the grid. Per cycle:
//
//   wait(stop)   sleep until the deadline; wake-up latency = now - deadline
//   ... the cycle's work ...
//   end_cycle()  compute time = now - wake; the next deadline is deadline +
//                period; if the cycle ended after it (a late wake-up or a long
//                compute), every deadline passed is a missed deadline: they are
//                all counted and the loop skips to the first deadline still in
//                the future (still on the grid). Example: a compute of 2.5
//                periods misses 2 deadlines and the next wake-up is at deadline
//                + 3 periods.
//
// A cycle ending exactly on the next deadline has missed nothing.
//
// Statistics: whole-run histograms of wake-up latency and compute time (1 us
// bins, cyclictest-comparable), and windowed figures for BOX_STATUS
// (LoopStats: max and mean wake-up latency and max compute time of the last
// complete window of `stats_window_cycles` cycles, and the total of missed
// deadlines). Nothing here allocates after construction, prints or blocks
// (other than the sleep).
#pragma once

#include <csignal>
#include <cstdint>

#include "clock.h"
#include "cutbox/box.h"
#include "latency_histogram.h"

namespace cutbox {

struct LoopConfig {
  std::uint32_t period_us = 1000;
  /// Cycles per LoopStats window (the daemon uses the BOX_STATUS period).
  std::uint32_t stats_window_cycles = 10;
  /// Histogram range; longer values go to the overflow bin (max stays exact).
  std::uint32_t histogram_max_us = 10000;
};

class PeriodicLoop {
 public:
  PeriodicLoop(Clock& clock, const LoopConfig& cfg);

  /// Sets the grid: the first deadline is now + period (as cyclictest does).
  void start() noexcept;

  /// Sleeps until the current deadline. Returns false, without recording a
  /// wake-up, when *stop is nonzero before the sleep or after a signal cut it
  /// short; a null stop never stops.
  bool wait(const volatile std::sig_atomic_t* stop) noexcept;

  /// Closes the cycle started by the last successful wait() (see the file comment).
  void end_cycle() noexcept;

  Clock& clock() noexcept { return clock_; }
  std::uint64_t deadline_us() const noexcept { return deadline_us_; }
  std::uint64_t wake_us() const noexcept { return wake_us_; }
  std::uint32_t period_us() const noexcept { return cfg_.period_us; }
  std::uint64_t cycles() const noexcept { return cycles_; }
  /// Deadlines missed since start.
  std::uint64_t missed_total() const noexcept { return missed_total_; }
  /// Cycles that missed at least one deadline.
  std::uint64_t overrun_cycles() const noexcept { return overrun_cycles_; }

  /// For Box::set_loop_stats(): the last complete window, overruns_total
  /// saturating at 2^32-1.
  LoopStats box_stats() const noexcept { return published_; }

  const LatencyHistogram& wake_latency() const noexcept { return wake_hist_; }
  const LatencyHistogram& compute() const noexcept { return compute_hist_; }

 private:
  Clock& clock_;
  LoopConfig cfg_;
  LatencyHistogram wake_hist_;
  LatencyHistogram compute_hist_;
  std::uint64_t deadline_us_ = 0;
  std::uint64_t wake_us_ = 0;
  std::uint64_t latency_us_ = 0;
  std::uint64_t cycles_ = 0;
  std::uint64_t missed_total_ = 0;
  std::uint64_t overrun_cycles_ = 0;
  // the current window
  std::uint32_t win_n_ = 0;
  std::uint64_t win_lat_max_ = 0;
  std::uint64_t win_lat_sum_ = 0;
  std::uint64_t win_compute_max_ = 0;
  LoopStats published_;
};

}  // namespace cutbox
