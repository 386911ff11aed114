// BoxLoop: the daemon's run = PeriodicLoop (the clock, the 1 kHz grid, the
// statistics) + BoxCycle (one cycle's work, box_cycle.h) + the systemd
// notifications.
//
// Per cycle (DESIGN.md "Per-cycle data flow"): PeriodicLoop::wait() ->
// BoxCycle::run(now, the loop's statistics) -> the systemd watchdog ping when
// due -> PeriodicLoop::end_cycle(). Nothing in it prints, allocates or blocks.
//
// On a stop request (SIGTERM/SIGINT) or after the requested number of cycles,
// run() sends one last pair of safe commands (MASTER_CMD enable=0 with a zero
// wrench: the master applies no force; SLAVE_CMD enable=0: the slave HOLDs),
// continuing each command's alive counter and cycle number so the nodes accept
// them, then STOPPING=1, and returns. The box_state those frames carry is IDLE
// (the daemon disengages before it goes), FAULT when the box is latched in
// FAULT, BOOT when it never ran a cycle.
#pragma once

#include <array>
#include <csignal>
#include <cstdint>

#include "box_cycle.h"
#include "cutbox/box.h"
#include "periodic_loop.h"
#include "sd_notify.h"

namespace cutbox {

using BoxLoopCounters = BoxCycleCounters;

class BoxLoop {
 public:
  enum class End : std::uint8_t { kStopRequested = 0, kCycleLimit = 1 };

  /// `notifier` may be null. Every reference must outlive the BoxLoop.
  BoxLoop(Box& box, PeriodicLoop& loop, const BoxPorts& ports, SdNotifier* notifier) noexcept;

  /// Sends READY=1, starts the grid and runs cycles until *stop is set or
  /// `max_cycles` cycles ran (0: no limit); then the safe final commands and
  /// STOPPING=1.
  End run(const volatile std::sig_atomic_t* stop, std::uint64_t max_cycles) noexcept;

  /// One cycle's work (between PeriodicLoop::wait() and end_cycle()).
  void cycle() noexcept;

  /// The safe final commands (see the file comment). Idempotent per call: each
  /// call sends one pair.
  void send_safe_commands() noexcept;

  const BoxLoopCounters& counters() const noexcept { return cycle_.counters(); }

 private:
  PeriodicLoop& loop_;
  SdNotifier* notifier_;
  BoxCycle cycle_;
};

}  // namespace cutbox
