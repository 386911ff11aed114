// The frozen interface of the firmware core: what Core::step() takes and returns.
//
// Every enum here has fixed values: they go on the bus (BOX_STATUS) and into
// logs, so they are API. Never renumber; append only.
#pragma once

#include <array>
#include <cstdint>

#include "cutbox/types.h"

namespace cutbox {

/// Supervisor state (CONTROL_SPEC 5). Values are the BOX_STATUS `state` signal.
enum class State : std::uint8_t { kBoot = 0, kIdle = 1, kEngage = 2, kActive = 3, kFault = 4 };

/// Control mode (CONTROL_SPEC 3). kNone only outside ENGAGE/ACTIVE.
enum class Mode : std::uint8_t { kNone = 0, kT = 1, kU = 2, kC = 3 };

/// Sub-phase of ENGAGE (CONTROL_SPEC 5).
/// v2: kAck, the slave commanded Enable = 1 with zero wrench until it
/// acknowledges (CONTROL_SPEC 7); kClutch/kClutchWait belong to ACTIVE (section 8).
enum class EngagePhase : std::uint8_t { kNone = 0, kAlign = 1, kRamp = 2, kAck = 3, kClutch = 4, kClutchWait = 5 };

/// Fault codes (CONTROL_SPEC 6). Stable API.
enum class FaultCode : std::uint8_t {
  kNone = 0,
  kParamInvalid = 1,
  kMasterTimeout = 2,
  kSlaveTimeout = 3,
  kMasterE2e = 4,
  kSlaveE2e = 5,
  kMasterNodeFault = 6,
  kSlaveNodeFault = 7,
  kBusError = 8,
  kExtForce = 9,
  kOverspeed = 10,
  kWorkspace = 11,
  kTracking = 12,
  kOutputLimit = 13,
  kNonFinite = 14,
  kLoopOverrun = 15,
  // v2 (CONTROL_SPEC 7)
  kMasterDisabled = 16,
  kSlaveDisabled = 17,
  kForeignSender = 18,
  kMasterAuth = 19,
  kSlaveAuth = 20,
};
inline constexpr std::size_t kFaultCodeCount = 21;

/// Why the last engage request was refused or an engage ended without a fault.
/// Reported on BOX_STATUS as `event`; not a fault, never latched.
enum class Event : std::uint8_t {
  kNone = 0,
  kEngageAccepted = 1,
  kRefusedMasterAbsent = 2,
  kRefusedSlaveAbsent = 3,
  kRefusedMasterNodeFault = 4,
  kRefusedSlaveNodeFault = 5,
  kRefusedDeadman = 6,
  kRefusedNoMode = 7,
  kRefusedParams = 8,
  kRefusedWorkspace = 9,
  kRefusedExtForce = 10,
  kRefusedMasterMoving = 11,
  kRefusedSlaveMoving = 12,
  kRefusedNotIdle = 13,       // engage or mode change outside IDLE: ignored and reported
  kAlignTimeout = 14,         // ENGAGE -> IDLE, not a fault
  kDeadmanReleased = 15,      // ENGAGE/ACTIVE -> IDLE
  kDisengaged = 16,           // operator disengage -> IDLE
  kResetAccepted = 17,        // FAULT -> IDLE
  kResetRefusedCause = 18,    // reset while the fault cause is still present
  kResetRefusedDeadman = 19,  // reset while the deadman is pressed
  kRefusedFault = 20,         // engage while in FAULT
  kRefusedBusError = 21,      // engage while a bus reports an error
  // v2 (CONTROL_SPEC 7)
  kRefusedSession = 22,       // a request made for another Session (not consumed)
  kRefusedSeq = 23,           // a Seq beyond seq_window of the console's last consumed one
  kRefusedMasterNoEcho = 24,  // engage: the master's state answers no recent command
  kRefusedSlaveNoEcho = 25,
  kRefusedMasterEnabled = 26,  // engage: the master still reports Enabled while commanded 0
  kRefusedSlaveEnabled = 27,
  kRefusedChainOpen = 28,      // engage: the slave's enabling chain is open
  kEnablingChainOpen = 29,     // ENGAGE/ACTIVE -> IDLE: the chain opened (the robot stopped itself)
  kRefusedForeignSender = 30,  // engage within block_hold_ms of a foreign sender's frame
  kRefusedUnsupported = 31,    // a request kind this firmware does not implement yet
  kRefusedAuth = 32,           // a request with a wrong MAC
  // CONTROL_SPEC 8
  kRefusedClutchHeld = 33,   // engage while the master's clutch button is held
  kTareStarted = 34,         // TARE accepted: averaging over tare.ms
  kTareDone = 35,            // the bias is stored
  kRefusedTareMoving = 36,   // TARE refused or aborted: the slave moves
  kRefusedTareForce = 37,    // ... |f_e| or |m_e| above the tare bounds
  kRefusedTareContact = 38,  // ... the tool is not in free air (below tare.z_min_m)
  kTareAborted = 39,         // a running tare ended by an ENGAGE, the slave's state or leaving IDLE
  kTareStale = 40,           // in free air, still: |f_e - b_e| above tare.drift_max_N
  kTareExpired = 41,         // the bias is older than tare.max_age_s (judged in IDLE)
  kRefusedNoTare = 42,       // engage: tare.required and no valid, fresh tare
  kProfileSelected = 43,     // PROFILE accepted in IDLE: the laws run on it from now
  kRefusedNoProfile = 44,    // PROFILE with an index the image does not hold
};
/// The highest Event value this firmware sends (decoders clamp to it).
inline constexpr Event kEventLast = Event::kRefusedNoProfile;

/// Node indices for arrays and bit masks.
enum class Node : std::uint8_t { kMaster = 0, kSlave = 1 };
inline constexpr std::size_t kNodeCount = 2;
inline constexpr std::uint8_t node_bit(Node n) noexcept {
  return static_cast<std::uint8_t>(1U << static_cast<unsigned>(n));
}

/// Verdict of the frame decoder's end-to-end check on one received frame
/// (CONTROL_SPEC 6). kValid: good CRC and the counter advanced by 1..max_step.
/// kStale: repeated counter (not new data, not bad). The bad kinds carry the cause.
enum class E2eVerdict : std::uint8_t {
  kValid = 0,
  kStale = 1,
  kBadCrc = 2,
  kBadLength = 3,
  kBadCounter = 4,  // counter jumped by more than max_counter_step
  // v2 (CONTROL_SPEC 7). Sub-code 5 of *_E2E is "babbling" (core.cc).
  kBadEcho = 6,    // in ENGAGE/ACTIVE: echo age 0 or ahead (answers a command not yet sent)
  kBadBus = 7,     // the node's ID received on an interface that is not its own
  kBadTwin = 8,    // the counter of the last intact frame repeated with another payload
  kStaleEcho = 9,  // in ENGAGE/ACTIVE: echo age above echo_max_age: not data, not bad
  kDropped = 10,   // beyond the fixed capacity in a cycle whose dt was clamped: not judged
  // Authentication (CONTROL_SPEC 7): neither is data, neither is an E2E error.
  kBadMac = 11,    // CRC good, MAC wrong, outside the keying window: an intrusion signal (*_AUTH)
  kNotKeyed = 12,  // MAC wrong inside the link's keying window, or no session key yet
};
inline constexpr bool is_bad(E2eVerdict v) noexcept {
  return v == E2eVerdict::kBadCrc || v == E2eVerdict::kBadLength || v == E2eVerdict::kBadCounter ||
         v == E2eVerdict::kBadEcho || v == E2eVerdict::kBadBus || v == E2eVerdict::kBadTwin;
}

/// Serial-number arithmetic (RFC 1982) on 32-bit cycles: a - b as a signed
/// distance, correct across the wrap (|a - b| < 2^31).
constexpr std::int32_t serial_diff(std::uint32_t a, std::uint32_t b) noexcept {
  const std::uint32_t d = a - b;
  return d <= 0x7FFFFFFFU ? static_cast<std::int32_t>(d) : -static_cast<std::int32_t>(~d) - 1;
}

/// Bits of the master's Buttons field (docs/device_contract.md). Bit 0 is the
/// clutch (CONTROL_SPEC 8): held, the master moves without moving the slave.
/// The other bits are reported only.
inline constexpr std::uint8_t kButtonClutch = 1U << 0;

/// Decoded state of one device node (MASTER_STATE / SLAVE_STATE). SI units, F_b.
/// Yaw as the device reports it, in (-pi, pi]: the core unwraps it.
struct DeviceState {
  Vec4 pose = Vec4::Zero();          ///< [m, m, m, rad]
  Vec4 vel = Vec4::Zero();           ///< [m/s, m/s, m/s, rad/s], from the device, never differentiated
  Vec4 wrench = Vec4::Zero();        ///< slave: tau_e, wrench of the environment ON the blade [N, N, N, Nm]
  bool deadman = false;              ///< master: enabling button pressed
  std::uint8_t buttons = 0;          ///< master: other buttons, bit field (kButtonClutch)
  bool node_fault = false;           ///< the node reports a fault of its own
  std::uint8_t node_fault_code = 0;  ///< the node's own code (carried as the fault sub-code)
  bool chain_closed = true;          ///< slave: the enabling chain (e-stop, enabling device) is closed
};

/// Up to this many frames of one node are judged per cycle; more are counted
/// in `frames_overflow` and judged bad (a babbling node).
inline constexpr std::size_t kMaxFramesPerCycle = 8;

/// What the decoder saw from one node this cycle.
struct NodeInput {
  /// Verdicts of the frames of this node received this cycle, in arrival order.
  std::array<E2eVerdict, kMaxFramesPerCycle> verdicts{};
  std::uint8_t frame_count = 0;       ///< entries used in `verdicts`
  std::uint16_t frames_overflow = 0;  ///< frames beyond kMaxFramesPerCycle this cycle
  /// True when at least one kValid frame arrived this cycle; then `state` is the
  /// newest valid one and `arrival_us` its receive time (same clock as now_us).
  bool has_new_state = false;
  std::uint64_t arrival_us = 0;
  DeviceState state;
  /// Of that state: the Cycle it echoes, and the node's Enabled / Limited bits.
  std::uint32_t echo_cycle = 0;
  bool enabled = false;
  bool limited = false;
  /// Frames of this node dropped unjudged this cycle (kDropped: a stall's backlog).
  std::uint16_t dropped = 0;
  /// The newest intact frame this cycle that answers an old command (kStaleEcho):
  /// not data, but its Enabled = 0 still says the node went safe by itself
  /// (CONTROL_SPEC 7: a state answering Enable = 1 with Enabled = 0).
  bool has_stale = false;
  std::uint32_t stale_echo_cycle = 0;
  bool stale_enabled = false;
  bool stale_deadman = false;
  bool stale_chain_closed = true;
};

/// Operator request (OPERATOR_CMD). A request is an edge: it is consumed once,
/// when its 16-bit `seq` advances over the last one consumed from its console by
/// 1..seq_window, and only when made for this boot's Session (CONTROL_SPEC 7).
/// TARE and PROFILE belong to CONTROL_SPEC 8.
enum class RequestKind : std::uint8_t {
  kNone = 0,
  kEngage = 1,
  kDisengage = 2,
  kReset = 3,
  kTare = 4,
  kProfile = 5,
};
inline constexpr std::size_t kConsoleCount = 4;
struct OperatorInput {
  bool present = false;      ///< an intact OPERATOR_CMD (good length and CRC) on the console bus
  std::uint8_t console = 0;  ///< console ID, 0..kConsoleCount-1
  std::uint16_t seq = 0;
  std::uint64_t session = 0;  ///< the Session the request was made for
  RequestKind kind = RequestKind::kNone;
  Mode mode = Mode::kNone;  ///< for kEngage
  std::uint8_t arg = 0;     ///< for kProfile
  /// Made for this Session, but its MAC failed (the frame layer verifies it):
  /// refused (REFUSED_AUTH), except a DISENGAGE, which is honoured.
  bool mac_failed = false;
};
/// Requests looked at per cycle (one per console is the nominal most).
inline constexpr std::size_t kMaxRequestsPerCycle = 4;

/// Health of one CAN interface, as the driver sees it.
struct BusHealth {
  bool bus_off = false;
  bool error_passive = false;
  bool controller_problem = false;
  std::uint16_t tx_failed = 0;  ///< sends refused (ENOBUFS/EAGAIN) during the previous cycle
};
inline constexpr std::size_t kBusCount = 2;  ///< master bus, slave bus (may be the same interface)

struct Inputs {
  NodeInput master;
  NodeInput slave;
  std::array<OperatorInput, kMaxRequestsPerCycle> ops{};
  std::uint8_t op_count = 0;
  /// Frames received this cycle with an ID only the box sends (another sender
  /// on the bus), and the ID of the last one.
  std::uint16_t foreign_frames = 0;
  std::uint16_t foreign_id = 0;
  std::array<BusHealth, kBusCount> bus{};
  /// Total missed deadlines seen by the loop since start (monotonic); the core
  /// takes the difference to the previous cycle.
  std::uint32_t loop_overruns = 0;
};

/// Which limiter acted this cycle (bit field, reported, not a fault).
enum LimitFlag : std::uint16_t {
  kLimitMasterForceSat = 1U << 0,
  kLimitMasterTorqueSat = 1U << 1,
  kLimitMasterWallReduced = 1U << 2,  ///< tau_c alone exceeded the limit and was reduced
  kLimitSlaveForceSat = 1U << 3,
  kLimitSlaveTorqueSat = 1U << 4,
  kLimitMasterRate = 1U << 5,
  kLimitSlaveRate = 1U << 6,
  kLimitRamp = 1U << 7,  ///< engage ramp s < 1
  kLimitDtClamped = 1U << 8,
};

/// Command to one device (MASTER_CMD / SLAVE_CMD).
struct DeviceCommand {
  Vec4 wrench = Vec4::Zero();  ///< [N, N, N, Nm] in F_b
  bool enable = false;         ///< false: master zero wrench; slave HOLD
};

struct Status {
  State state = State::kBoot;
  Mode mode = Mode::kNone;
  EngagePhase phase = EngagePhase::kNone;
  FaultCode fault = FaultCode::kNone;
  std::uint16_t fault_sub = 0;         ///< first cause of the latched fault
  std::uint32_t fault_cycle = 0;       ///< cycle counter when the fault latched
  Event event = Event::kNone;          ///< last supervisor event
  std::uint8_t absent_mask = 0;        ///< node_bit() of ABSENT nodes
  std::uint16_t limit_flags = 0;       ///< LimitFlag bits of this cycle
  std::uint32_t cycle = 0;             ///< cycles since boot (this cycle's number)
  double dt_s = 0.0;                   ///< the dt this cycle's laws used (measured, clamped; s)
  std::uint32_t missed_deadlines = 0;  ///< total since boot (loop overruns + clamped dt)
  std::uint32_t master_age_us = 0;     ///< age of the master state used this cycle (saturating)
  std::uint32_t slave_age_us = 0;
  std::uint32_t e2e_bad_total = 0;        ///< bad frames since boot, both nodes
  std::uint16_t mode_change_ignored = 0;  ///< requests ignored outside IDLE, since boot
  double ramp_s = 0.0;                    ///< engage ramp factor s in [0, 1]
  // v2 (CONTROL_SPEC 7)
  std::uint64_t session = 0;                               ///< this boot's Session
  std::array<std::uint16_t, kConsoleCount> console_seq{};  ///< last Seq consumed per console
  std::uint8_t console_seq_valid = 0;                      ///< bit n: console n has a consumed Seq
  bool master_enabled = false;                             ///< newest state's Enabled / Limited bits
  bool slave_enabled = false;
  bool master_limited = false;
  bool slave_limited = false;
  bool chain_closed = false;  ///< the slave reports its enabling chain closed
  bool master_fresh = false;  ///< the newest state answers a recent command
  bool slave_fresh = false;
  std::uint8_t master_echo_age = 0;  ///< echo age of the newest state (saturating at 255)
  std::uint8_t slave_echo_age = 0;
  bool foreign = false;             ///< a foreign sender within block_hold_ms
  std::uint16_t foreign_id = 0;     ///< its last ID
  Event blocked_by = Event::kNone;  ///< in IDLE: what would refuse an engage now
  // CONTROL_SPEC 8: the tare of the environment wrench
  bool tare_running = false;      ///< averaging (tare.ms)
  bool tare_valid = false;        ///< a bias is held (not expired)
  bool tare_stale = false;        ///< ... and it read more than tare.drift_max_N off in free air
  Vec4 tare_bias = Vec4::Zero();  ///< b_e as held: x along the blade, y to its left (tool frame); z, m_z
  std::uint8_t profile = 0;       ///< the active constraint profile (CONTROL_SPEC 8)
};

/// Law internals for BOX_TRACE and tests (zero outside ENGAGE/ACTIVE).
struct LawTrace {
  Vec4 p_sd = Vec4::Zero();   ///< desired slave pose
  Vec4 tau_c = Vec4::Zero();  ///< constraint wrench on the master
  double d_tot = 0.0;         ///< travel debt (7)
  double pivot = 0.0;         ///< a_md (C)
};

struct Outputs {
  DeviceCommand master;
  DeviceCommand slave;
  Status status;
  LawTrace trace;
};

}  // namespace cutbox
