// BoxLoop: one control cycle of the daemon, and the run around it (issue 3).
//
// Per cycle (DESIGN.md "Per-cycle data flow"), after PeriodicLoop::wait():
//   drain the master port, the slave port (one port when they share an
//   interface) and the console port (bus.console_bus = 2), each with its own
//   budget of Box::kRxBudgetPerBus frames, into its own segment of one fixed
//   array (CONTROL_SPEC 7 "Bus": a flood on one bus cannot starve another;
//   what is beyond a port's budget stays queued in the kernel for the next
//   cycle) -> Box::set_bus_health() for both buses ->
//   Box::set_loop_stats() -> Box::step(now, rx, n) -> send each frame on the port
//   of its CanFrame::iface (failures -> Box::note_tx_failed) -> the systemd
//   watchdog ping when due -> PeriodicLoop::end_cycle() (statistics).
// Nothing in it prints, allocates or blocks.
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

#include "cutbox/box.h"
#include "periodic_loop.h"
#include "port.h"
#include "sd_notify.h"

namespace cutbox {

struct BoxPorts {
  Port* master = nullptr;  ///< bus kBusMaster
  Port* slave = nullptr;   ///< bus kBusSlave; == master on a shared interface
  Port* trace = nullptr;   ///< bus kBusTrace; null: BOX_TRACE frames for it are dropped (counted)
  /// bus kBusConsole (bus.console_bus = 2: the console on an interface of its
  /// own); read like the others, BOX_STATUS for kBusConsole goes out on it.
  /// Null: no such bus (the console is on the master or the slave bus).
  Port* console = nullptr;
};

struct BoxLoopCounters {
  std::uint64_t cycles = 0;
  std::uint64_t rx_frames = 0;
  /// Cycles in which a port's drain stopped at its budget (frames left queued), per bus index.
  std::array<std::uint64_t, kBusIndexCount> rx_budget_hits{};
  std::uint64_t tx_frames = 0;
  std::uint64_t tx_failed = 0;
  std::uint64_t no_port = 0;       ///< frames for a bus without a port
  bool final_sent = false;         ///< the safe final commands were sent
  std::uint32_t final_failed = 0;  ///< of those, sends refused
};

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

  const BoxLoopCounters& counters() const noexcept { return counters_; }

 private:
  Port* port_for(std::uint8_t iface) const noexcept;
  /// Reads up to Box::kRxBudgetPerBus frames of `p` into rx_[at...]; returns how many.
  std::size_t drain(Port* p, std::uint8_t bus, std::size_t at) noexcept;

  Box& box_;
  PeriodicLoop& loop_;
  BoxPorts ports_;
  SdNotifier* notifier_;
  std::array<proto::CanFrame, Box::kMaxRxPerCycle> rx_{};
  // Alive counter of the last MASTER_CMD / SLAVE_CMD sent, and the box cycle.
  BoxLoopCounters counters_;
};

}  // namespace cutbox
