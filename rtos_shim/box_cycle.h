// BoxCycle: one control cycle of the box on its ports, without a clock.
//
// The daemon's BoxLoop (periodic wait + this) and the simulated-time rigs
// (loopback ports, a simulated clock) run the same code, so what the rigs prove
// of a cycle holds for the daemon's:
//   drain the master port, the slave port (one port when they share an
//   interface) and the console port, each with its own budget of
//   Box::kRxBudgetPerBus frames, into its own segment of one fixed array
//   (CONTROL_SPEC 7 "Bus": a flood on one bus cannot starve another; what is
//   beyond a port's budget stays queued for the next cycle) -> one CycleInput
//   (the frames, both buses' health, the loop's statistics, the sends refused
//   last cycle) -> Box::step -> each frame sent on the port of its
//   CanFrame::iface.
// Nothing in it prints, allocates or blocks.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "cutbox/box.h"
#include "port.h"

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

struct BoxCycleCounters {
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

class BoxCycle {
 public:
  /// Every port must outlive the BoxCycle; `box` too.
  BoxCycle(Box& box, const BoxPorts& ports) noexcept;

  /// One cycle at `now_us` with the loop's statistics `stats`: drain, step,
  /// send. Returns what the box produced (sent or not).
  const Box::TxBatch& run(std::uint64_t now_us, const LoopStats& stats) noexcept;

  /// The final safe commands (Box::final_frames), sent. Each call sends one pair.
  void send_final() noexcept;

  /// The master port's drain budget (default Box::kRxBudgetPerBus). Tests only:
  /// a larger one lets the frames beyond the box's own per-bus budget reach it.
  void set_master_drain(std::size_t n) noexcept { master_drain_ = n; }

  /// How many frames the last run gave the box.
  std::size_t last_rx_count() const noexcept { return last_rx_count_; }

  const BoxCycleCounters& counters() const noexcept { return counters_; }

 private:
  Port* port_for(std::uint8_t iface) const noexcept;
  /// Reads up to `budget` frames of `p` into rx_[at...]; returns how many.
  std::size_t drain(Port* p, std::uint8_t bus, std::size_t at, std::size_t budget) noexcept;
  /// Sends every frame of `tx` on its port; returns the sends refused.
  std::uint32_t send(const Box::TxBatch& tx) noexcept;

  Box& box_;
  BoxPorts ports_;
  std::size_t master_drain_ = Box::kRxBudgetPerBus;
  std::array<proto::CanFrame, Box::kMaxRxPerCycle> rx_{};
  std::size_t last_rx_count_ = 0;
  std::uint32_t refused_last_ = 0;  ///< sends refused in the previous run (the next CycleInput)
  BoxCycleCounters counters_;
};

}  // namespace cutbox
