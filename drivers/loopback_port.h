// LoopbackPort: an in-process Port. What the box sends is queued for a
// peer (a test, an in-process device model); what the peer sends is queued for
// the box. Fixed-capacity rings: no allocation after construction. Faults can
// be injected (bus-off, error-passive, controller problem, refused sends), so
// the daemon's handling of BusHealth is testable without a CAN controller, and
// `cutbox --null-port` measures the loop on a kernel without CAN.
//
// Single-threaded: the peer calls happen on the loop's thread (between cycles).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "port.h"

namespace cutbox {

/// A fixed-capacity FIFO of frames.
class FrameRing {
 public:
  /// Room for a flood test's 1000 frames queued for the box in one cycle.
  static constexpr std::size_t kCapacity = 1024;
  bool push(const proto::CanFrame& f) noexcept {
    if (count_ == kCapacity) {
      return false;
    }
    buf_[(head_ + count_) % kCapacity] = f;
    ++count_;
    return true;
  }
  bool pop(proto::CanFrame* out) noexcept {
    if (count_ == 0) {
      return false;
    }
    *out = buf_[head_];
    head_ = (head_ + 1) % kCapacity;
    --count_;
    return true;
  }
  std::size_t size() const noexcept { return count_; }
  void clear() noexcept { head_ = count_ = 0; }

 private:
  std::array<proto::CanFrame, kCapacity> buf_{};
  std::size_t head_ = 0;
  std::size_t count_ = 0;
};

class LoopbackPort final : public Port {
 public:
  explicit LoopbackPort(std::string name = "loopback", std::uint8_t bus_index = 0);

  // Port (the box's side).
  bool open(std::string* error) override;
  /// Pops the frames the peer sent, oldest first; stamps iface = bus_index and
  /// keeps the peer's timestamp_us (0: the box uses its now).
  std::size_t recv_all(proto::CanFrame* out, std::size_t cap) noexcept override;
  /// Queues the frame for the peer. When the peer does not read, the oldest
  /// queued frame is dropped (counted in dropped_for_peer()): a bus with no
  /// listener. Fails (counted as tx_full) while refusals are injected.
  bool send(const proto::CanFrame& f) noexcept override;
  BusHealth health() noexcept override;
  const PortStats& stats() const noexcept override { return stats_; }
  const std::string& name() const noexcept override { return name_; }

  // The peer's side.
  /// Queues a frame for the box; false (frame lost) when the queue is full.
  bool peer_send(const proto::CanFrame& f) noexcept;
  /// Pops the oldest frame the box sent; false when none.
  bool peer_recv(proto::CanFrame* out) noexcept;
  std::size_t peer_pending() const noexcept { return to_peer_.size(); }
  std::uint64_t dropped_for_peer() const noexcept { return dropped_for_peer_; }

  // Fault injection.
  void set_bus_off(bool on) noexcept { bus_off_ = on; }
  void set_error_passive(bool on) noexcept { error_passive_ = on; }
  /// Reported once, by the next health().
  void inject_controller_problem() noexcept {
    controller_problem_ = true;
    ++stats_.controller_problems;
  }
  /// The next n send() calls fail as with a full queue.
  void refuse_sends(std::uint32_t n) noexcept { refuse_ = n; }
  /// From now on every health() reports at least n failed sends (a controller
  /// whose transmit queue overflows every cycle); 0 ends it.
  void set_reported_tx_failed(std::uint16_t n) noexcept { reported_tx_failed_ = n; }

 private:
  std::string name_;
  std::uint8_t bus_index_;
  FrameRing to_box_;
  FrameRing to_peer_;
  PortStats stats_;
  std::uint64_t dropped_for_peer_ = 0;
  std::uint32_t tx_failed_since_health_ = 0;
  std::uint32_t refuse_ = 0;
  std::uint16_t reported_tx_failed_ = 0;
  bool bus_off_ = false;
  bool error_passive_ = false;
  bool controller_problem_ = false;
};

}  // namespace cutbox
