// Box: the core on the wire. Box::step(now_us, rx frames) -> tx frames wraps
// Core::step() with frame decoding, the E2E check and encoding (protocol.h).
// Pure like the core: the daemon, the in-process trial runner and replay all
// drive it; none of them decodes or encodes frames themselves.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "cutbox/auth.h"
#include "cutbox/core.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"

namespace cutbox {

/// Cycle statistics measured by the loop (rtos_shim), reported on BOX_STATUS.
struct LoopStats {
  std::uint32_t wake_latency_max_us = 0;  ///< over the last status period
  std::uint32_t wake_latency_avg_us = 0;
  std::uint32_t compute_max_us = 0;
  std::uint32_t overruns_total = 0;  ///< missed deadlines since start (monotonic)
};

/// Everything one Box::step needs: the loop (the daemon's, or a
/// simulated-time rig's) fills one per cycle; nothing reaches the box another way.
struct CycleInput {
  std::uint64_t now_us = 0;
  /// The frames received since the previous step, in arrival order; CanFrame::iface
  /// names the bus each came from.
  const proto::CanFrame* rx = nullptr;
  std::size_t rx_count = 0;
  /// The controllers' health of the master and slave buses (index kBusMaster,
  /// kBusSlave; on a shared interface both are the one controller's).
  std::array<BusHealth, kBusCount> bus{};
  /// The loop's statistics (the last complete window; zero in rigs that keep none).
  LoopStats loop{};
  /// Sends of the previous step's frames that the ports refused (BOX_STATUS
  /// counts them).
  std::uint32_t tx_failed = 0;
};

struct BoxConfig {
  /// Master and slave on one interface (bus 0): BOX_STATUS is sent once there,
  /// and MASTER_* and SLAVE_* are both accepted on it.
  bool shared_bus = false;
  /// BOX_TRACE goes to bus index 2 (its own interface) instead of bus 0.
  bool trace_own_iface = false;
  /// This boot's Session (CONTROL_SPEC 7): the daemon draws it from the OS
  /// random source; simulated-time rigs pass any fixed value.
  std::uint64_t session = 0;
  /// Tests only: the cycle number before the first (crossing the 32-bit wrap).
  std::uint32_t cycle_origin = 0;
  /// The daemon runs with --emulator (virtual CAN links only; CoreBoot::emulator).
  bool emulator = false;
  /// AES-128-CMAC with the long-term link keys installed in their slots
  /// (auth::slot_long_term) by the owner (the daemon: from the key store; rigs:
  /// the TEST keys). The box derives and installs the session keys. Without a
  /// valid provider nothing verifies: the box never engages.
  auth::MacProvider mac{};
  /// Key ID of each link's long-term key (0: the link has no key).
  std::array<std::uint8_t, auth::kLinkCount> key_id{};
};

/// Bus indices of CanFrame::iface.
inline constexpr std::uint8_t kBusMaster = 0;
inline constexpr std::uint8_t kBusSlave = 1;
inline constexpr std::uint8_t kBusTrace = 2;
/// The console's own interface (bus.console_bus = 2).
inline constexpr std::uint8_t kBusConsole = 3;
inline constexpr std::size_t kBusIndexCount = 4;

/// Counters kept by the box for diagnostics (since boot, saturating at 2^32-1).
struct BoxCounters {
  std::array<std::uint32_t, proto::kMessageCount> rx{};        ///< frames received per message
  std::array<std::uint32_t, proto::kMessageCount> rx_bad{};    ///< bad (length, CRC, counter, echo, bus, twin)
  std::array<std::uint32_t, proto::kMessageCount> rx_stale{};  ///< repeated counter, or an old echo while running
  std::array<std::uint32_t, proto::kMessageCount> tx{};        ///< frames produced per message
  std::uint32_t rx_unknown = 0;                                ///< unknown IDs
  std::uint32_t rx_dropped = 0;                                ///< beyond a bus's budget, or a stall's capacity
  std::array<std::uint32_t, kBusIndexCount> rx_dropped_bus{};  ///< of which beyond each bus's drain budget
  std::uint32_t rx_foreign = 0;    ///< frames with an ID only the box sends (another sender)
  std::uint32_t rx_wrong_bus = 0;  ///< frames on an interface that is not their own
  // Authentication (CONTROL_SPEC 7), per link (auth::Link: master, slave, console).
  std::array<std::uint32_t, auth::kLinkCount> auth_bad{};   ///< CRC good, MAC wrong (outside keying)
  std::array<std::uint32_t, auth::kLinkCount> not_keyed{};  ///< MAC wrong inside the keying window / no key yet
  std::array<std::uint32_t, auth::kLinkCount> hello_rx{};   ///< intact KEY_HELLOs with a good MAC
  std::array<std::uint32_t, auth::kLinkCount>
      hello_refused{};                                    ///< good KEY_HELLOs not answered (state, key ID, live link)
  std::array<std::uint32_t, auth::kLinkCount> keyings{};  ///< KEY_SESSIONs that installed a session key
};

class Box {
 public:
  /// Frames looked at per cycle and bus (CONTROL_SPEC 7: a flood on one bus
  /// cannot starve another). 64 holds a 50 ms stall's backlog of one node at
  /// 1 kHz; more are counted in rx_dropped_bus (the daemon reads at most this
  /// many per port and cycle, the rest stays queued in the kernel).
  static constexpr std::size_t kRxBudgetPerBus = 64;
  /// Master, slave and console buses (the trace interface is never read).
  static constexpr std::size_t kMaxRxPerCycle = 3 * kRxBudgetPerBus;
  /// At most one KEY_SESSION per link per this many us (a node sends KEY_HELLO
  /// every 10 ms): a replayed KEY_HELLO stream is not amplified onto the bus.
  static constexpr std::uint64_t kKeySessionGapUs = 10000;
  /// 2 commands + 3 status + 1 trace + 3 KEY_SESSION.
  static constexpr std::size_t kMaxTxPerCycle = 10;

  struct TxBatch {
    std::array<proto::CanFrame, kMaxTxPerCycle> frames{};
    std::size_t count = 0;
  };

  explicit Box(const Params& params = default_params(), std::uint16_t load_error = 0,
               const BoxConfig& config = BoxConfig{}) noexcept;

  /// One cycle: judges and decodes the frames received since the previous call
  /// (in arrival order; at most kRxBudgetPerBus per bus are looked at, the rest
  /// counted), steps the core with them and the cycle's bus health and loop
  /// statistics, and returns every frame to send this cycle.
  const TxBatch& step(const CycleInput& in) noexcept;

  /// The final safe commands (Enable = 0, zero wrench, BoxState IDLE or FAULT;
  /// BOOT before any step) its owner sends when it stops: the next cycle's
  /// number and alive counters, sealed like every command.
  const TxBatch& final_frames() noexcept;

  const Outputs& outputs() const noexcept { return out_; }
  std::uint64_t session() const noexcept { return config_.session; }
  /// The interface index OPERATOR_CMD is accepted on (bus.console_bus).
  std::uint8_t console_iface() const noexcept;
  const Core& core() const noexcept { return core_; }
  const BoxCounters& counters() const noexcept { return counters_; }
  /// Sends that failed, as reported by CycleInput::tx_failed (on BOX_STATUS).
  std::uint32_t tx_failed_total() const noexcept { return tx_failed_total_; }

 private:
  struct RxE2e {
    proto::CounterCheck counter;
    std::array<std::uint8_t, 64> last{};  ///< the last intact frame, for the twin check
    std::uint32_t echo = 0;               ///< EchoCycle of the last valid state (states only)
  };
  /// The box's side of one link's keys (CONTROL_SPEC 7 "Authentication").
  struct LinkAuth {
    bool keyed = false;           ///< a session key is in auth::slot_session(link)
    std::uint64_t nonce = 0;      ///< the Nonce it was derived with (node links)
    bool window = false;          ///< the keying window is open ...
    std::uint64_t window_us = 0;  ///< ... since this time
    bool verified_any = false;
    std::uint64_t verified_us = 0;  ///< last frame of the link whose MAC verified
    bool answer = false;            ///< a KEY_SESSION is due this cycle
    bool answered_any = false;
    std::uint64_t answered_us = 0;  ///< the last KEY_SESSION sent (rate bound)
  };
  E2eVerdict judge(std::size_t msg, const proto::CanFrame& f, bool stalled) noexcept;
  E2eVerdict authenticate_state(std::size_t msg, const proto::CanFrame& f, std::uint32_t echo_cycle,
                                std::uint64_t now_us) noexcept;
  void take_key_hello(std::size_t msg, const proto::CanFrame& f, std::uint64_t now_us) noexcept;
  bool link_live(auth::Link l, std::uint64_t now_us) const noexcept;
  void emit_key_sessions() noexcept;
  void seal(proto::Msg m, auth::Link l, std::uint64_t freshness, proto::CanFrame* f) const noexcept;
  std::uint8_t own_iface(std::size_t msg) const noexcept;
  void take_operator(const proto::CanFrame& f, Inputs& in) noexcept;
  void take_node_frame(std::size_t msg, const proto::CanFrame& f, Inputs& in, std::uint64_t now_us, bool running,
                       bool stalled) noexcept;
  proto::CanFrame* next_tx() noexcept;
  void sent(proto::Msg m, std::uint8_t iface, proto::CanFrame* f) noexcept;
  void emit_status(const Status& st) noexcept;
  void emit_trace(const Status& st) noexcept;
  void emit_command(proto::Msg m, const proto::CommandView& c, std::uint8_t iface) noexcept;

  Core core_;
  BoxConfig config_;
  LoopStats loop_;
  std::array<RxE2e, proto::kMessageCount> rx_e2e_{};
  std::array<std::uint8_t, proto::kMessageCount> tx_counter_{};
  BoxCounters counters_;
  Outputs out_;
  TxBatch tx_;
  std::uint32_t status_every_ = 10;
  std::uint32_t cycles_ = 0;
  std::uint32_t status_periodic_ = 0;  ///< periodic status frames sent (every 10th is page 1)
  State last_state_ = State::kBoot;
  FaultCode last_fault_ = FaultCode::kNone;
  std::uint32_t tx_failed_total_ = 0;
  bool auth_ok_ = false;       ///< config_.mac is a provider
  std::uint64_t cycle64_ = 0;  ///< the box's cycle as 64 bits (the last step's; freshness of its frames)
  std::array<LinkAuth, auth::kLinkCount> link_{};
};

}  // namespace cutbox
