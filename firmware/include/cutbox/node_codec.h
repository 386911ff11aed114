// Typed encode/decode of every message for both ends of the bus: the box's
// Box::step(), the device simulators, the console, the conformance tool and the
// trial runner all share this, so no one re-implements a frame layout.
#pragma once

#include <cstdint>

#include "cutbox/core_io.h"
#include "cutbox/protocol.h"

namespace cutbox::proto {

/// A command frame as a device node reads it.
struct CommandView {
  bool enable = false;
  State box_state = State::kBoot;
  std::uint32_t cycle = 0;
  Vec4 wrench = Vec4::Zero();
};

/// A state frame as a node sends it.
struct StateView {
  DeviceState state;             ///< state.chain_closed travels in SLAVE_STATE only (master: true)
  bool enabled = false;          ///< the node applies the box's wrench
  bool limited = false;          ///< the node bounded the wrench (or its rate) by its own limits
  std::uint32_t echo_cycle = 0;  ///< Cycle of the command this state answers
};

struct OperatorView {
  RequestKind request = RequestKind::kNone;
  Mode mode = Mode::kNone;
  std::uint8_t console = 0;   ///< 0..kConsoleCount-1
  std::uint8_t arg = 0;       ///< PROFILE: the profile index
  std::uint16_t seq = 0;      ///< this console's request sequence
  std::uint64_t session = 0;  ///< the box Session the request is made for
};

/// BOX_STATUS as a console or node reads it. `page` says which fields the
/// frame carried: page 0 the supervisor and diagnostics, page 1 (every 10th
/// status frame) the Session, the consoles' Seq, keys and the tare bias; the
/// fields of the other page keep the values given (decode_status leaves them).
struct StatusView {
  std::uint8_t page = 0;
  State state = State::kBoot;
  Mode mode = Mode::kNone;
  EngagePhase phase = EngagePhase::kNone;
  FaultCode fault = FaultCode::kNone;
  Event event = Event::kNone;
  std::uint16_t fault_sub = 0;
  std::uint8_t absent_mask = 0;
  std::uint16_t limit_flags = 0;
  std::uint32_t cycle = 0;
  std::uint32_t fault_cycle = 0;
  std::uint32_t missed_deadlines = 0;
  double master_age_s = 0.0;
  double slave_age_s = 0.0;
  std::uint32_t e2e_bad_total = 0;
  double wake_latency_max_s = 0.0;
  double wake_latency_avg_s = 0.0;
  double compute_max_s = 0.0;
  std::uint16_t mode_change_ignored = 0;
  std::uint16_t rx_unknown = 0;
  std::uint16_t tx_failed = 0;
  std::uint8_t master_age_cycles = 0;
  std::uint8_t slave_age_cycles = 0;
  bool master_enabled = false;
  bool slave_enabled = false;
  bool chain_closed = false;
  bool master_limited = false;
  bool slave_limited = false;
  bool foreign_sender = false;
  bool master_echo_fresh = false;
  bool slave_echo_fresh = false;
  std::uint16_t rx_dropped = 0;
  std::uint16_t foreign_id = 0;
  std::uint16_t rx_wrong_bus = 0;
  Event blocked_by = Event::kNone;
  // page 1
  std::array<std::uint16_t, kConsoleCount> console_seq{};
  std::uint8_t console_seq_valid = 0;
  std::uint8_t profile = 0;
  std::uint64_t session = 0;
  std::uint8_t master_key_id = 0;
  std::uint8_t slave_key_id = 0;
  std::uint8_t console_key_id = 0;
  std::uint16_t auth_bad_master = 0;
  std::uint16_t auth_bad_slave = 0;
  std::uint16_t auth_bad_console = 0;
  std::uint16_t not_keyed = 0;
  Vec4 tare_bias = Vec4::Zero();
};

/// BOX_TRACE.
struct TraceView {
  std::uint32_t cycle = 0;
  LawTrace trace;  ///< tau_c(2) is not carried (zero in every mode)
  double ramp = 0.0;
  Vec4 master_cmd = Vec4::Zero();
  /// The tare bias component this frame carries (tare_sel = cycle mod 4 when
  /// the box sends it); the decoder fills only tare_bias(tare_sel).
  std::uint8_t tare_sel = 0;
  Vec4 tare_bias = Vec4::Zero();
};

/// KEY_HELLO_{MASTER,SLAVE,CONSOLE} (the message follows `link`: 0, 1, 2).
struct KeyHelloView {
  std::uint8_t link = 0;  ///< 0 master, 1 slave, 2 console
  std::uint8_t key_id = 0;
  std::uint64_t nonce = 0;
};

/// KEY_SESSION, the box's answer to a KEY_HELLO.
struct KeySessionView {
  std::uint8_t link = 0;
  std::uint8_t key_id = 0;
  std::uint64_t nonce = 0;     ///< the Nonce of the KEY_HELLO answered
  std::uint64_t session = 0;   ///< the box's Session
  std::uint16_t cycle_hi = 0;  ///< high word of the box's 64-bit cycle
};

/// The KEY_HELLO message of a link (kKeyHelloMaster + link; link > 2: console).
Msg key_hello_msg(std::uint8_t link) noexcept;

/// Whether an encoder writes the E2E CRC. kLeave: bytes 0..1 stay zero for
/// auth::seal(), which writes the MAC and then the CRC over it (or, for a link
/// without a key, proto::write_e2e_crc()): one CRC per frame sent.
enum class Crc : std::uint8_t { kWrite = 0, kLeave = 1 };

// Encoders set id, len, FD/BRS, the counter and (Crc::kWrite) the CRC; the
// MAC bytes are zero: auth::seal() fills them.
void encode_command(Msg which, const CommandView& c, std::uint8_t counter, CanFrame* out,
                    Crc crc = Crc::kWrite) noexcept;
void encode_state(Msg which, const StateView& s, std::uint8_t counter, CanFrame* out, Crc crc = Crc::kWrite) noexcept;
void encode_operator(const OperatorView& o, std::uint8_t counter, CanFrame* out, Crc crc = Crc::kWrite) noexcept;
/// BOX_STATUS page s.page (0 or 1) and BOX_TRACE (its tare component t.tare_sel).
void encode_status(const StatusView& s, std::uint8_t counter, CanFrame* out, Crc crc = Crc::kWrite) noexcept;
void encode_trace(const TraceView& t, std::uint8_t counter, CanFrame* out) noexcept;
void encode_key_hello(const KeyHelloView& h, std::uint8_t counter, CanFrame* out) noexcept;
void encode_key_session(const KeySessionView& k, std::uint8_t counter, CanFrame* out) noexcept;

// Decoders check length and CRC first (not the counter: that is the receiver's
// E2E state) and return kOk only when the frame is intact and of that message.
Integrity decode_command(const CanFrame& f, Msg which, CommandView* out) noexcept;
Integrity decode_state(const CanFrame& f, Msg which, StateView* out) noexcept;
/// decode_state() of a frame the caller has already found intact (length, CRC, ID).
void decode_state_intact(const CanFrame& f, Msg which, StateView* out) noexcept;
/// The EchoCycle of a state frame of either node (the same bits in both), read
/// alone: the box verifies a state's MAC before it decodes anything else.
std::uint32_t state_echo_cycle(const CanFrame& f) noexcept;
Integrity decode_operator(const CanFrame& f, OperatorView* out) noexcept;
/// Fills the fields of the frame's page (out->page says which); the others keep their values.
Integrity decode_status(const CanFrame& f, StatusView* out) noexcept;
Integrity decode_trace(const CanFrame& f, TraceView* out) noexcept;
/// Any of the three KEY_HELLO messages (out->link from the frame's Link signal).
Integrity decode_key_hello(const CanFrame& f, KeyHelloView* out) noexcept;
Integrity decode_key_session(const CanFrame& f, KeySessionView* out) noexcept;

/// Receiver-side alive-counter check for one stream: the box's per message
/// (Box::judge adds the twin and stall rules around it) and the nodes'.
class CounterCheck {
 public:
  /// kValid / kStale / kBadCounter for an intact frame's counter.
  E2eVerdict check(std::uint8_t counter, std::uint8_t max_step) noexcept {
    if (!seen_) {
      seen_ = true;
      last_ = counter;
      return E2eVerdict::kValid;
    }
    const auto delta = static_cast<std::uint8_t>(counter - last_);
    if (delta == 0) {
      return E2eVerdict::kStale;
    }
    last_ = counter;
    return delta <= max_step ? E2eVerdict::kValid : E2eVerdict::kBadCounter;
  }
  void reset() noexcept { seen_ = false; }
  /// A counter was taken since construction or the last reset().
  bool seen() const noexcept { return seen_; }

 private:
  bool seen_ = false;
  std::uint8_t last_ = 0;
};

}  // namespace cutbox::proto
