// The node kit: a device node as pure logic, the master or slave end of the
// bus as docs/device_contract.md specifies it, around any device. A gateway
// for a real device (docs/bringup.md) derives from it through Gateway
// (cutbox/node/gateway.h); the simulators derive MasterNode and SlaveNode
// from it around the plant models (host_tools/sim/device_node.h). Exported
// with the package: find_package(cutbox), target cutbox::node.
//
// Like the box, a node takes time and frames as arguments and returns frames:
//   node.advance_to(now_us);           // physics, node watchdog, free-running states
//   node.on_frame(frame, now_us);      // every frame seen on the node's bus
//   n = node.take_tx(out, cap);        // state frames to send, in order
// It never reads a clock, sleeps, prints or allocates after construction;
// `now_us` is any monotonic microsecond clock (simulated or CLOCK_MONOTONIC),
// the same one for every call, never going back. The first call sets the
// node's time origin (t = 0 of the plant and the operator's path).
//
// The contract it implements (docs/device_contract.md, CONTROL_SPEC 7 "Device
// contract"):
// - A command (MASTER_CMD for the master, SLAVE_CMD for the slave) is intact
//   when it has its exact length, is CAN FD and its CRC is good; its alive
//   counter must advance by 1..max_counter_step (proto::CounterCheck: a
//   repeated counter is stale, a jump is bad and the check resynchronises on
//   it). A frame failing any of these is discarded and counted (rx_bad,
//   rx_stale): it does not make the node safe and it is not "the box talking"
//   (the node keeps free-running its states while only such frames arrive).
// - Cycle: an intact, verified command is accepted only when its Cycle
//   advances over the last accepted one by 1..max_counter_step (on the 64-bit
//   cycle rebuilt from the wire's 32 bits, so it crosses the wrap); any other
//   Cycle (repeated, old, a jump) is discarded and counted (rx_old_cycle), like
//   a bad frame. The first command after adopting a session sets the baseline
//   whatever its Cycle; after the node watchdog expired any advance is
//   accepted (the box's cycle went on meanwhile), never a Cycle at or behind
//   the last accepted one (see Authentication).
// - An accepted command carrying "not available" (NaN) in its wrench has
//   invalid content: the node goes safe and answers Enabled = 0.
// - Latched safe: the node starts safe and goes safe on its watchdog, on a
//   command with invalid content, on a fault of its own and when the slave's
//   enabling chain opens; it then stays safe, whatever the box commands, until
//   it has accepted a command with Enable = 0 (while it has no fault of its own
//   and its chain is closed). Only after that may Enable = 1 start it again: a
//   node re-enables only after the box deliberately commanded Enable = 0.
// - On an accepted command: Enable = 1 applies its wrench (held until the next
//   command); Enable = 0 is safe: zero wrench (master; the handle is free) or
//   HOLD (slave: the robot holds its pose). The node answers every accepted
//   command with exactly one state frame sampled at the command's arrival,
//   echoing its Cycle, timestamped with the arrival time.
// - Node limits (NodeLimits, the device's own, above the box's limits): the
//   command's force is bounded by its Euclidean norm (direction kept) and its
//   yaw torque by magnitude; the applied wrench slews toward that at most at
//   the rates, at every physics step (force change by its norm, torque change
//   by magnitude), whatever the command timing. Every state frame sent while
//   the command is bounded (force or torque clipped, or the applied wrench
//   behind it by more than the rate allows in one period_us) reports
//   Limited = 1; a box whose own output moves at or below the rates never
//   makes the node report it.
// - Node watchdog: no accepted finite command for more than watchdog_ms ->
//   safe and Enabled = 0 (latched, see above), and a re-key (see
//   Authentication).
// - While the box is silent (no accepted command for 2 periods) the node sends
//   its state every period_us, echoing the last Cycle it answered (0 before
//   any), so the box sees it alive in IDLE. The free-running frames keep to a
//   period grid (each due one period after the previous one was due), so a
//   caller waking a little late now and then still gets the nominal rate. Set period_us to the box period
//   (loop.period_us of the image the box runs), or a free-running frame may
//   come between two slow commands.
// - Physics at a fixed internal step (plant_step_us, default 100 us) whatever
//   the frame timing: a frame between two steps sees the state of the last
//   step (at most one step old). The watchdog is judged at every step; a
//   free-running frame at the end of an advance_to() that reached a new step,
//   so at most one per call: a node that stalled (or a caller that advances in
//   big jumps) sends its newest state once, never a burst of old ones. Call
//   advance_to() at least every period_us for the nominal rate. The applied
//   wrench is held constant between commands.
// - Yaw reported wrapped to (-pi, pi] (the box unwraps); the slave reports
//   the clay's wrench ON the blade (CONTROL_SPEC 1: pressing in gives fz > 0).
//
//
// Authentication (docs/device_contract.md "Authentication", CONTROL_SPEC 7,
// DESIGN.md "Security profile"); link = master 0 / slave 1 (auth::Link):
// - Unkeyed (at start) the node sends no state frame (it could authenticate
//   none) and accepts no command (counted rx_unkeyed); it sends KEY_HELLO_<role>
//   {Link, KeyId, Nonce} every hello_period_us (the first at start), sealed
//   under its long-term key, freshness = the Nonce. Its Nonces are a
//   deterministic function of (nonce_seed, role, re-key count) (splitmix64):
//   one per boot and one per re-key; the caller gives a random seed per boot.
// - It adopts a KEY_SESSION only when all of: intact (length, FD, CRC), Link
//   == its link, KeyId == its key ID, Nonce == its current Nonce and that Nonce
//   not yet answered (one adoption per Nonce: a second copy of the same
//   KEY_SESSION is a replay), MAC good under its long-term key (freshness = the
//   Nonce), and the node safe (not applying). Then: it installs the session key
//   KDF(K_link, link || Session || Nonce) (auth::install_session_key), keeps
//   Session and CycleHi, forgets its Cycle baseline and its alive-counter
//   state, latches safe (until a command with Enable = 0) and stops sending
//   KEY_HELLO. Every other KEY_SESSION is ignored and counted (rx_key_ignored).
// - Keyed: an intact command is verified (auth::verify, the session key) BEFORE
//   the alive counter and the Cycle rules, with freshness CycleHi << 32 | Cycle
//   for the first command after adopting (the baseline), afterwards
//   auth::rebuild_freshness around the last accepted 64-bit cycle. A MAC
//   failure is discarded and counted (rx_bad_mac) like a bad frame: no state
//   changes (counter, Cycle, watchdog, free-running), it is not the box talking.
//   The Cycle rule works on the 64-bit cycle: it advances by
//   1..max_counter_step, or (after the node watchdog expired) by any amount
//   but never goes back under one key: a command recorded under the current
//   key is refused after the watchdog too; only adopting a session resets it.
// - Every state frame is sealed under the session key, freshness = the 64-bit
//   cycle of the command answered (free-running: the last answered, 0 before
//   any).
// - Re-key: when its watchdog expires, a keyed node draws a fresh Nonce once
//   and sends KEY_HELLO every hello_period_us while it stays expired, and keeps
//   free-running its states under its current key; an accepted command under
//   the current key ends the hellos (the same box session); an adopted
//   KEY_SESSION replaces the key.
// - BOX_STATUS is MAC'd under the console link's key, which a node does not
//   hold: last_status() is CRC-checked only and the node never acts on it.
//
// NodeMisbehaviour breaks one rule each, for the conformance tool's negative
// tests and for the box's fault tests.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "cutbox/auth.h"
#include "cutbox/core_io.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "key_store.h"
#include "mac_nettle.h"

namespace cutbox::node {

enum class NodeRole : std::uint8_t { kMaster = 0, kSlave = 1 };

/// Deliberate contract violations (all off: a conforming node).
struct NodeMisbehaviour {
  /// Enable = 0 is not safe: the node keeps applying the wrench of the latest
  /// command (master: renders it; slave: no HOLD). It reports Enabled = 1 (what
  /// it does) unless lie_enabled is set too.
  bool ignore_hold = false;
  /// Enabled reports what the box asked for, not what the node applies (with
  /// ignore_hold: detectable only through the motion).
  bool lie_enabled = false;
  /// The node watchdog never trips: the last command stays applied forever.
  bool ignore_watchdog = false;
  /// Every state frame is sent with a corrupted CRC.
  bool bad_crc = false;
  /// The alive counter never advances: after the first, every frame is stale.
  bool frozen_counter = false;
  /// EchoCycle is the command's Cycle minus one (a node answering from a stale sample).
  bool wrong_echo = false;
  /// No state frames while the box is silent.
  bool no_free_run = false;
  /// State frames are classic CAN (fd = false), cut to 8 bytes.
  bool classic_frames = false;
  /// State frames one FD length step short (48 -> 32, 64 -> 48); CRC over what is sent.
  bool short_frames = false;
  /// Slave: reports the wrench of the blade ON the environment (sign error).
  bool flip_wrench_sign = false;
  /// Reports the continuous yaw instead of wrapping it to (-pi, pi].
  bool unwrapped_yaw = false;
  /// Never latches safe: Enable = 1 applies at once after start, after its
  /// watchdog, after invalid content, without an Enable = 0 in between.
  bool resume_without_disable = false;
  /// No Cycle check: a command whose Cycle does not advance (repeated, old) is
  /// applied and answered like a fresh one.
  bool old_cycle = false;
  /// No node limits: applies whatever wrench the box commands, at any rate
  /// (and so never reports Limited).
  bool no_wrench_bound = false;
  /// Bounds the wrench and its rate but never reports Limited = 1.
  bool no_limited_bit = false;
  /// Bounds the force and its rate but not the yaw torque: the torque is
  /// applied as commanded, at once (Limited only when the force is bounded).
  bool no_torque_bound = false;
  /// A command failing CRC or the alive counter makes the node safe (latched,
  /// as its watchdog): a bad frame is taken for the box's failure.
  bool safe_on_bad_frame = false;
  /// A command failing CRC or the alive counter counts as "the box talking":
  /// it feeds the node watchdog and stops the free-running states.
  bool bad_frame_talks = false;
  // Both bad-frame misbehaviours above treat a command failing its MAC the same way.

  // Authentication (cutbox-conformance --bad cases):
  /// "wrong key": a keyed node accepts commands whatever their MAC (a command
  /// sealed under another key, or a forged one with a valid CRC, is applied).
  bool no_mac_check = false;
  /// "replayed command": after adopting a further session the node still
  /// accepts commands under the previous session key, so a command recorded
  /// before the re-key is taken again.
  bool keeps_old_key = false;
  /// "replayed KEY_SESSION": adopts any authentic KEY_SESSION for its link and
  /// key ID while safe, without checking the echoed Nonce (nor that it is
  /// still unanswered): a replayed KEY_SESSION re-keys it, to the key of the
  /// recorded handshake.
  bool any_key_session = false;
  /// "old Session": re-keys with the Nonce of its previous handshake instead
  /// of a fresh one, so the KEY_SESSION of an earlier session (old Session,
  /// that Nonce) is accepted again.
  bool reuses_nonce = false;
};

/// The device's own bounds on the wrench it applies (CONTROL_SPEC 7). A value
/// that is not finite and > 0 takes the role's default (default_limits()).
struct NodeLimits {
  double force_N = 0.0;               ///< Euclidean norm of [fx, fy, fz]
  double torque_Nm = 0.0;             ///< |mz|
  double force_rate_N_per_s = 0.0;    ///< norm of the force change per second
  double torque_rate_Nm_per_s = 0.0;  ///< |mz change| per second
};

/// The reference nodes' limits, each above the box's default limit (config/
/// params.toml section limits) so a box working normally never makes a node
/// limit. Master (a Virtuose 6D class haptic device, 31 N / 3.1 Nm peak, 10 N /
/// 1 Nm continuous): 15 N, 1.5 Nm, 1000 N/s, 100 Nm/s (box: 10 N, 1 Nm, 500
/// N/s, 50 Nm/s). Slave (a Panda class arm holding a scalpel): 40 N, 3 Nm,
/// 2000 N/s, 200 Nm/s (box: 30 N, 2 Nm, 1000 N/s, 100 Nm/s).
NodeLimits default_limits(NodeRole role) noexcept;

struct NodeConfig {
  std::uint32_t period_us = 1000;     ///< nominal state period while the box is silent (>= plant step)
  std::uint32_t watchdog_ms = 20;     ///< node watchdog (contract: 20 ms at 1 kHz; emulator profile 100 ms)
  std::uint8_t max_counter_step = 3;  ///< as the box's e2e.max_counter_step
  std::uint32_t plant_step_us = 100;  ///< fixed physics step (the plants are stable at <= 1e-4 s with clay)
  /// CanFrame::iface stamped on sent frames; -1: the role's bus (kBusMaster 0, kBusSlave 1).
  int iface = -1;
  NodeLimits limits;  ///< zero fields: the role's default_limits()
  NodeMisbehaviour bad;
  /// The role's long-term link key (master link 0, slave link 1) with its key
  /// ID. Not present: the role's fixed, public TEST key from test_key_store()
  /// (key ID 1), never secret. Installed at construction; the node's config()
  /// keeps the key ID, the key bytes are wiped there.
  LinkKey key;
  /// Seed of the node's Nonces (splitmix64 of seed, role and re-key count):
  /// deterministic in simulated time; cutbox-sim passes a random one per boot.
  std::uint64_t nonce_seed = 0;
  std::uint32_t hello_period_us = 10000;  ///< KEY_HELLO period while unkeyed or re-keying (>= plant step)
};

/// Counters since construction (saturating is not needed at 32 bits in tests;
/// they wrap after 49 days at 1 kHz).
struct NodeCounters {
  std::uint32_t rx_valid = 0;          ///< valid new commands (applied and answered)
  std::uint32_t rx_stale = 0;          ///< repeated counter
  std::uint32_t rx_bad = 0;            ///< wrong length, classic frame, CRC, counter jump
  std::uint32_t rx_old_cycle = 0;      ///< intact commands whose Cycle did not advance by 1..max_counter_step
  std::uint32_t rx_invalid_value = 0;  ///< intact commands carrying NaN ("not available")
  std::uint32_t rx_status = 0;         ///< intact BOX_STATUS frames (kept, see last_status())
  std::uint32_t rx_other = 0;          ///< frames of other IDs on the bus (ignored)
  std::uint32_t tx_answers = 0;        ///< state frames answering a command
  std::uint32_t tx_free_run = 0;       ///< state frames while the box is silent
  std::uint32_t tx_dropped = 0;        ///< oldest frames overwritten: take_tx() not called often enough
  std::uint32_t watchdog_trips = 0;    ///< times the node watchdog made the node safe
  std::uint32_t rx_limited = 0;        ///< accepted commands the node bounded (force, torque or rate)
  std::uint32_t tx_limited = 0;        ///< state frames sent with Limited = 1
  std::uint32_t enable_refused = 0;    ///< accepted Enable = 1 commands not applied: latched safe
  std::uint32_t rx_bad_mac = 0;        ///< intact commands whose MAC failed (discarded, no state change)
  std::uint32_t rx_unkeyed = 0;        ///< intact commands before any session (nothing to verify them with)
  std::uint32_t rx_key_ignored = 0;    ///< KEY_SESSION frames not adopted (any condition failed)
  std::uint32_t tx_hellos = 0;         ///< KEY_HELLO frames sent
  std::uint32_t sessions_adopted = 0;  ///< KEY_SESSION frames adopted (session keys installed)
  std::uint32_t rekeys = 0;            ///< re-keys started by the node watchdog (Nonces drawn after the first)
};

class DeviceNode {
 public:
  static constexpr std::size_t kTxCapacity = 64;

  DeviceNode(const DeviceNode&) = delete;
  DeviceNode& operator=(const DeviceNode&) = delete;
  DeviceNode(DeviceNode&&) = delete;
  DeviceNode& operator=(DeviceNode&&) = delete;
  virtual ~DeviceNode() = default;

  /// Advances the physics (fixed steps) and the node watchdog up to now_us,
  /// then queues a free-running state frame when one is due (at most one per
  /// call). A time before the last one is ignored.
  void advance_to(std::uint64_t now_us) noexcept;

  /// One frame seen on the node's bus at now_us (advance_to(now_us) first).
  /// Only the role's command is acted on; everything else is counted and ignored.
  void on_frame(const proto::CanFrame& f, std::uint64_t now_us) noexcept;

  /// Moves up to `cap` queued frames, oldest first, into out[0..n); returns n.
  std::size_t take_tx(proto::CanFrame* out, std::size_t cap) noexcept;
  std::size_t tx_pending() const noexcept { return tx_count_; }

  /// Injects (or clears) a fault of the node's own: NodeFault = 1 with `code`;
  /// a faulted node is safe whatever the box commands.
  void set_node_fault(bool fault, std::uint8_t code = 0) noexcept;
  /// Slave: the enabling chain (hard-wired e-stop, enabling device) opens or
  /// closes. Open: the node goes safe at once and applies nothing; it reports
  /// the bit in every state frame (CONTROL_SPEC 7).
  void set_chain_closed(bool closed) noexcept;
  bool chain_closed() const noexcept { return chain_closed_; }

  NodeRole role() const noexcept { return role_; }
  const NodeConfig& config() const noexcept { return cfg_; }
  const NodeCounters& counters() const noexcept { return counters_; }
  /// True while the node applies the box's wrench (not safe).
  bool applying() const noexcept { return applying_; }
  /// True when the node is safe because its watchdog expired.
  bool watchdog_expired() const noexcept { return watchdog_expired_; }
  /// True while the node is latched safe: it needs a command with Enable = 0
  /// before an Enable = 1 can start it (at start, after its watchdog, invalid
  /// content, its own fault, the chain opening).
  bool needs_disable() const noexcept { return need_disable_; }
  /// The wrench the node applies after its limits (zero while safe, HOLD).
  const Vec4& applied_wrench() const noexcept { return wrench_; }
  /// True while the node bounds the latest command: its force or torque beyond
  /// the limit, or the applied wrench behind it by more than the rate allows in
  /// one period (what Limited reports).
  bool limited() const noexcept;
  /// Re-seals a state frame this node sent after a rig changed its signals (a
  /// node that reports wrong values still signs them itself): the MAC under
  /// its session key for the frame's EchoCycle (rebuilt around the last cycle
  /// answered), then the CRC. No-op while unkeyed.
  void reseal_state(proto::CanFrame* f) const noexcept;
  /// A reboot of the node's controller (the plant keeps its motion state):
  /// the session key, the Cycle baseline, the alive counters and the queued
  /// frames are gone; a fresh Nonce (reuses_nonce: the previous one) and the
  /// node starts again unkeyed, latched safe, sending KEY_HELLO at once.
  void reboot(std::uint64_t now_us) noexcept;
  /// The limits in force (the config's, or the role's defaults).
  const NodeLimits& limits() const noexcept { return limits_; }
  /// The latest valid command (default: disabled, cycle 0).
  const proto::CommandView& last_command() const noexcept { return cmd_; }
  bool has_command() const noexcept { return have_cmd_; }
  /// The newest intact BOX_STATUS seen on the node's bus, or nullptr (for
  /// simulators that script the operator on the box state; the node itself
  /// never acts on it).
  const proto::StatusView* last_status() const noexcept { return have_status_ ? &status_ : nullptr; }
  std::uint64_t last_command_us() const noexcept { return last_cmd_us_; }
  /// The node's clock: the time origin and the physics time reached (us).
  bool started() const noexcept { return started_; }
  std::uint64_t origin_us() const noexcept { return origin_us_; }
  std::uint64_t physics_us() const noexcept { return t_us_; }
  /// True once a session key is installed (state frames are sent only then).
  bool keyed() const noexcept { return keyed_; }
  /// The Session of the adopted KEY_SESSION (0 before any).
  std::uint64_t session() const noexcept { return session_; }
  /// The CycleHi of the adopted KEY_SESSION (0 before any).
  std::uint16_t cycle_hi() const noexcept { return cycle_hi_; }
  /// The node's current Nonce (the one its KEY_HELLO carries).
  std::uint64_t nonce() const noexcept { return nonce_; }
  /// True while it sends KEY_HELLO (unkeyed, or re-keying after its watchdog).
  bool sending_hellos() const noexcept { return hello_active_; }
  /// The key ID of the node's link key.
  std::uint8_t key_id() const noexcept { return key_id_; }
  auth::Link link() const noexcept { return link_; }
  /// Seconds since the origin at the physics time.
  double time_s() const noexcept { return static_cast<double>(t_us_ - origin_us_) * 1e-6; }
  /// What the next state frame would report (yaw continuous, not yet wrapped).
  DeviceState sample() const noexcept { return sample_state(time_s()); }

 protected:
  DeviceNode(NodeRole role, const NodeConfig& cfg);  // allocates its MAC contexts, once

  /// Integrates the plant from t_s over h_s with the box's wrench (apply:
  /// master renders `wrench`, slave applies it; !apply: master zero, slave HOLD).
  virtual void integrate(double t_s, double h_s, const Vec4& wrench, bool apply) noexcept = 0;
  /// The device's state at t_s (pose with continuous yaw; slave: tau_e ON the blade).
  virtual DeviceState sample_state(double t_s) const noexcept = 0;

 private:
  void start(std::uint64_t now_us) noexcept;
  void service(std::uint64_t t_us) noexcept;  // check_watchdog + free_run
  void check_watchdog(std::uint64_t t_us) noexcept;
  void free_run(std::uint64_t t_us) noexcept;  // a free-running state frame when due
  void send_state(std::uint64_t echo, std::uint64_t stamp_us, bool answer) noexcept;  // echo: 64-bit cycle
  void hello(std::uint64_t t_us) noexcept;                                            // a KEY_HELLO when one is due
  void begin_rekey(std::uint64_t t_us) noexcept;  // the watchdog expired on a keyed node
  void on_key_session(const proto::CanFrame& f) noexcept;
  std::uint64_t draw_nonce() const noexcept;  // f(seed, role, rekey_count_)
  std::uint64_t command_freshness(std::uint32_t cycle) const noexcept;
  bool command_authentic(const proto::CanFrame& f, std::uint64_t freshness) noexcept;
  void push_tx(const proto::CanFrame& f) noexcept;
  void go_safe() noexcept;
  void latch_safe() noexcept;                               // go_safe() and wait for Enable = 0
  bool cycle_accepted(std::uint64_t cycle) const noexcept;  // the 64-bit (rebuilt) cycle
  void on_bad_frame(std::uint64_t now_us) noexcept;         // counted; what the misbehaviours do with it
  void apply_bounded(const Vec4& target) noexcept;          // the limits' target of a command
  void slew(double h_s) noexcept;                           // the applied wrench toward it, at the rates

  NodeRole role_;
  NodeConfig cfg_;
  proto::Msg cmd_msg_;
  proto::Msg state_msg_;
  std::uint8_t iface_;
  proto::CounterCheck rx_check_;
  proto::CommandView cmd_;
  bool have_cmd_ = false;
  std::uint64_t last_cmd_us_ = 0;
  bool heard_ = false;  ///< an intact new command arrived (valid or carrying NA)
  std::uint64_t last_heard_us_ = 0;
  bool applying_ = false;
  bool watchdog_expired_ = false;
  bool need_disable_ = true;      ///< latched safe until an accepted Enable = 0 (the node starts so)
  bool have_cycle_ = false;       ///< a Cycle baseline exists (cleared on adopting a session)
  std::uint64_t last_cycle_ = 0;  ///< the last accepted command's 64-bit cycle
  bool clipped_ = false;          ///< the latest command's force or torque was beyond the limit
  Vec4 target_ = Vec4::Zero();    ///< the latest command after the force and torque limits
  NodeLimits limits_;
  Vec4 wrench_ = Vec4::Zero();  ///< applied wrench after the limits (meaningful while applying_)
  proto::StatusView status_;
  bool have_status_ = false;
  bool node_fault_ = false;
  bool chain_closed_ = true;
  std::uint8_t node_fault_code_ = 0;
  bool started_ = false;
  std::uint64_t origin_us_ = 0;
  std::uint64_t t_us_ = 0;
  /// When the next free-running frame is due: one period after the previous
  /// one was due (not after it was sent), so the mean rate stays nominal when
  /// the caller's wake-ups jitter; after a stall, from the late frame on.
  std::uint64_t next_free_us_ = 0;
  bool answered_since_free_run_ = false;  ///< an answer was sent since free_run() last looked
  bool sent_any_ = false;
  std::uint64_t last_echo_ = 0;  ///< 64-bit cycle of the last command answered
  std::uint8_t tx_counter_ = 0;
  // Authentication. Slots of mac_: the link's long-term and session keys, and
  // (keeps_old_key only) the previous session key in the console session slot,
  // which a node never uses otherwise.
  auth::Link link_;
  std::uint8_t key_id_ = 0;
  NettleMac mac_;
  auth::MacProvider mac_p_;
  bool keyed_ = false;
  bool have_old_key_ = false;  ///< keeps_old_key: the previous session key is installed
  std::uint64_t session_ = 0;
  std::uint16_t cycle_hi_ = 0;
  std::uint64_t key_nonce_ = 0;  ///< the Nonce of the installed session key
  std::uint64_t nonce_ = 0;      ///< current Nonce
  bool nonce_open_ = true;       ///< the current Nonce is not yet answered (adoptable)
  std::uint32_t rekey_count_ = 0;
  bool hello_active_ = true;  ///< sending KEY_HELLO (unkeyed at start)
  std::uint64_t next_hello_us_ = 0;
  std::uint8_t hello_counter_ = 0;
  std::array<proto::CanFrame, kTxCapacity> tx_{};
  std::size_t tx_head_ = 0;  ///< oldest
  std::size_t tx_count_ = 0;
  NodeCounters counters_;
};

}  // namespace cutbox::node
