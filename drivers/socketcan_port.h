// SocketCanPort: a CAN FD interface through a Linux raw CAN socket.
//
//   socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW)
//   CAN_RAW_FD_FRAMES = 1       CAN FD frames (and classic ones) are received
//   SIOCGIFMTU == CANFD_MTU     checked at open: an interface that cannot carry
//                               CAN FD (MTU 16) is refused, naming it
//   CAN_RAW_FILTER              one exact-ID filter per ID the box receives
//                               (11-bit data frames only: the mask covers the
//                               SFF ID bits, CAN_EFF_FLAG and CAN_RTR_FLAG, so
//                               an extended frame or a remote request with the
//                               same 11 bits does not pass)
//   CAN_RAW_ERR_FILTER          error frames of the classes in socketcan_error_mask()
//   SO_TIMESTAMPNS, SO_RXQ_OVFL kernel receive time, kernel queue drops
//   bind to the interface index
// The kernel's default CAN_RAW_LOOPBACK=1 stays (frames other sockets on this
// host send on the interface are received: the device simulators on vcan), and
// CAN_RAW_RECV_OWN_MSGS stays 0 (the box never sees its own frames).
//
// Receive timestamps. SO_TIMESTAMPNS stamps each frame with CLOCK_REALTIME when
// the kernel received it. The box's clock is CLOCK_MONOTONIC (us), so each drain
// reads both clocks once and shifts the kernel time by (monotonic - realtime).
// A wall-clock step (NTP, an operator) between a frame's arrival and the drain
// would shift that frame's time by the step: the converted time is therefore
// clamped into [time of the previous drain that emptied the queue, time of this
// read], which bounds the error to one cycle whatever the step. (A frame read
// now was not in the queue when it was last emptied.) Without a kernel time the
// read time is used.
//
// Reads and writes never block (SOCK_NONBLOCK and MSG_DONTWAIT). A full transmit
// queue (ENOBUFS from the qdisc/driver, EAGAIN from the socket buffer) is
// counted and the frame dropped, never retried. Error frames are not passed up:
// CanErrorTracker maps them to BusHealth.
#pragma once

#include <linux/can.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "port.h"

namespace cutbox {

/// Maps SocketCAN error frames (linux/can/error.h) to BusHealth. Pure logic, so
/// the mapping is testable on a kernel without CAN.
///   CAN_ERR_BUSOFF                     bus_off = true (a level)
///   CAN_ERR_RESTARTED                  bus_off = false, error_passive = false: the
///                                      controller restarted error-active; the only
///                                      way out of bus-off
///   CAN_ERR_CRTL, data[1]:
///     *_PASSIVE                        error_passive = true
///     *_WARNING or CAN_ERR_CRTL_ACTIVE and no *_PASSIVE bit: error_passive = false
///                                      (the kernel's can_change_state() reports
///                                      the new state: warning or active is below
///                                      passive); warning itself is only counted
///     RX_OVERFLOW / TX_OVERFLOW        controller_problem (an event)
///   CAN_ERR_TX_TIMEOUT, CAN_ERR_TRX    controller_problem (an event)
///   CAN_ERR_PROT, CAN_ERR_ACK          counted only: single bus errors happen on a
///                                      healthy bus; their consequence arrives as
///                                      a CRTL (passive) or BUSOFF frame
///   CAN_ERR_CNT                        data[6] TEC, data[7] REC recorded
/// If one frame carries both BUSOFF and RESTARTED, bus-off wins (the safe side).
class CanErrorTracker {
 public:
  void on_error_frame(std::uint32_t can_id, const std::uint8_t* data, std::size_t len, PortStats* stats) noexcept;
  /// Levels now, and controller_problem since the previous take(); clears the event.
  /// tx_failed is left 0 (the port fills it).
  BusHealth take() noexcept;
  bool bus_off() const noexcept { return bus_off_; }
  bool error_passive() const noexcept { return error_passive_; }

 private:
  bool bus_off_ = false;
  bool error_passive_ = false;
  bool controller_problem_ = false;
};

/// The error classes subscribed with CAN_RAW_ERR_FILTER (lost arbitration is
/// left out: it is normal on a shared bus and would flood the queue).
std::uint32_t socketcan_error_mask() noexcept;

/// Box frame -> kernel frame. Returns the number of bytes to write: CANFD_MTU
/// for f.fd (flags CANFD_FDF, plus CANFD_BRS when f.brs), CAN_MTU for a classic
/// frame (len clamped to 8). IDs above 0x7FF are sent as extended frames.
std::size_t to_kernel_frame(const proto::CanFrame& f, canfd_frame* out) noexcept;

/// Kernel frame of `nbytes` bytes (CANFD_MTU or CAN_MTU) -> box frame: fd is
/// true only for a CAN FD frame; brs from CANFD_BRS; len clamped to the buffer.
/// Returns false for any other size (nothing written).
bool from_kernel_frame(const canfd_frame& k, std::size_t nbytes, proto::CanFrame* out) noexcept;

/// Converts a kernel CLOCK_REALTIME receive time to CLOCK_MONOTONIC us (see the
/// file comment): kernel_rt_ns + (mono_now_ns - rt_now_ns), clamped into
/// [lower_us, read_mono_us].
std::uint64_t realtime_to_monotonic_us(std::int64_t kernel_rt_ns, std::int64_t rt_now_ns, std::int64_t mono_now_ns,
                                       std::uint64_t lower_us, std::uint64_t read_mono_us) noexcept;

struct SocketCanConfig {
  std::string ifname;          ///< e.g. "can0", "vcan0"
  std::uint8_t bus_index = 0;  ///< stamped into received frames (CanFrame::iface)
  /// 11-bit IDs to receive; empty: receive no data frames (a transmit-only
  /// port, e.g. the trace interface). Room for every ID of the protocol table.
  std::array<std::uint32_t, 16> rx_ids{};
  std::size_t rx_id_count = 0;
  bool error_frames = true;  ///< subscribe error frames (socketcan_error_mask())
};

class SocketCanPort final : public Port {
 public:
  /// At most this many error frames and malformed reads are consumed per
  /// recv_all() call besides `cap` data frames: a flood of bus-error frames
  /// cannot hold the loop.
  static constexpr std::size_t kMaxErrorFramesPerDrain = 64;

  explicit SocketCanPort(SocketCanConfig cfg);
  ~SocketCanPort() override;

  bool open(std::string* error) override;
  std::size_t recv_all(proto::CanFrame* out, std::size_t cap) noexcept override;
  bool send(const proto::CanFrame& f) noexcept override;
  BusHealth health() noexcept override;
  const PortStats& stats() const noexcept override { return stats_; }
  const std::string& name() const noexcept override { return cfg_.ifname; }

 private:
  bool fail(std::string* error, const std::string& what, int err);

  SocketCanConfig cfg_;
  int fd_ = -1;
  CanErrorTracker errors_;
  PortStats stats_;
  std::uint32_t tx_failed_since_health_ = 0;
  std::uint32_t last_rxq_ovfl_ = 0;
  /// Monotonic time of the last drain that ended with an empty queue (us).
  std::uint64_t last_empty_drain_us_ = 0;
};

}  // namespace cutbox
