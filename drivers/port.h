// Port: one CAN (FD) interface as the daemon's loop sees it.
//
// Two implementations: SocketCanPort (socketcan_port.h, a raw CAN FD socket on a
// Linux interface) and LoopbackPort (loopback_port.h, in-process queues, for
// measuring the loop on a kernel without CAN and for tests).
//
// Contract for every implementation:
//   - open() is called once, at init; it may allocate and returns a one-line
//     reason naming the interface on failure.
//   - recv_all(), send(), health() are called from the control loop: they never
//     block, never allocate, never print, and never throw.
//   - Frames passed up carry `iface` = the port's bus index (kBusMaster,
//     kBusSlave, kBusTrace of box.h) and `timestamp_us` on CLOCK_MONOTONIC in
//     microseconds (the daemon's clock), or 0 when unknown (the box then uses
//     its `now`).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "cutbox/core_io.h"
#include "cutbox/protocol.h"

namespace cutbox {

/// Counters a port keeps since open (diagnostics, printed at exit; saturating
/// is not needed at 64 bits).
struct PortStats {
  std::uint64_t rx_frames = 0;        ///< data frames passed up
  std::uint64_t rx_classic = 0;       ///< of which classic CAN (fd = false): the box judges them bad length
  std::uint64_t rx_error_frames = 0;  ///< error frames seen (not passed up)
  std::uint64_t rx_malformed = 0;     ///< reads of an unexpected size, ignored
  std::uint64_t rx_kernel_drops = 0;  ///< frames the kernel dropped on a full socket queue (SO_RXQ_OVFL)
  std::uint64_t rx_cap_hits = 0;      ///< drains that stopped at the caller's capacity
  std::uint64_t rx_errors = 0;        ///< reads failing with anything but EAGAIN
  std::uint64_t tx_frames = 0;        ///< frames handed to the interface
  std::uint64_t tx_full = 0;          ///< sends refused with ENOBUFS/EAGAIN (queue full)
  std::uint64_t tx_errors = 0;        ///< sends failing otherwise (ENETDOWN, ...)
  int last_rx_errno = 0;
  int last_tx_errno = 0;
  // Error frames by class (SocketCAN), see CanErrorTracker.
  std::uint64_t bus_off_events = 0;
  std::uint64_t restarts = 0;
  std::uint64_t passive_events = 0;
  std::uint64_t warning_events = 0;
  std::uint64_t controller_problems = 0;
  std::uint64_t protocol_errors = 0;
  std::uint64_t ack_errors = 0;
  bool have_error_counters = false;   ///< an error frame carried CAN_ERR_CNT
  std::uint8_t tx_error_counter = 0;  ///< last reported TEC
  std::uint8_t rx_error_counter = 0;  ///< last reported REC
};

class Port {
 public:
  Port() = default;
  Port(const Port&) = delete;
  Port& operator=(const Port&) = delete;
  Port(Port&&) = delete;
  Port& operator=(Port&&) = delete;
  virtual ~Port() = default;

  /// Opens the port (init only). Returns false and sets *error to one line
  /// naming the interface and the reason (errno text included) on failure.
  virtual bool open(std::string* error) = 0;

  /// Reads every frame pending now, up to `cap`, into out[0..n) in arrival
  /// order and returns n. Never blocks: an empty queue returns 0. Frames beyond
  /// `cap` stay queued for the next call (counted in PortStats::rx_cap_hits).
  virtual std::size_t recv_all(proto::CanFrame* out, std::size_t cap) noexcept = 0;

  /// Queues one frame for transmission without blocking. Returns false when the
  /// interface refused it (full queue: ENOBUFS/EAGAIN, or another error); the
  /// frame is then lost: the loop never retries.
  virtual bool send(const proto::CanFrame& f) noexcept = 0;

  /// Bus state now: bus_off and error_passive are levels (bus_off clears only
  /// when the controller reports a restart); controller_problem is true when a
  /// controller problem was reported since the previous call; tx_failed is the
  /// number of failed send() calls since the previous call (saturating).
  virtual BusHealth health() noexcept = 0;

  virtual const PortStats& stats() const noexcept = 0;
  /// The interface name (for messages).
  virtual const std::string& name() const noexcept = 0;
};

}  // namespace cutbox
