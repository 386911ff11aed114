// The firmware core: supervisor (CONTROL_SPEC 5, 6), the laws (3) and the
// limits (4), one cycle per call. Pure: no OS calls, no clock reads, no heap,
// no exceptions. Time and inputs come in as arguments; commands come out.
//
// Per cycle: dt and deadlines -> ingest frames (E2E windows, watchdogs, yaw
// unwrapping) -> global faults -> operator request edge -> state logic ->
// law -> OUTPUT_LIMIT check -> saturation -> ramp -> rate limit -> finiteness.
#pragma once

#include <cstdint>

#include "cutbox/core_io.h"
#include "cutbox/law.h"
#include "cutbox/params_generated.h"
#include "cutbox/sliding_count.h"
#include "cutbox/supervisor_table.h"

namespace cutbox {

/// Values of image.target (config/params.toml).
inline constexpr std::uint32_t kImageTargetCell = 0;
inline constexpr std::uint32_t kImageTargetEmulator = 1;

/// The boot's verdict on an image, as Core's constructor judges it: 0 when it
/// boots, else the PARAM_INVALID sub-code latched for good, first found of: the
/// loader's error, a range or rule of validate(), TARGET (an emulator image
/// without `emulator`), the safety envelope of a cell image (0x3000 | field).
/// The daemon asks it before its loop (real time is required only of a box that
/// can engage).
std::uint16_t boot_param_error(const Params& params, std::uint16_t load_error, bool emulator) noexcept;

/// What a boot hands the core besides the parameters (CONTROL_SPEC 7).
struct CoreBoot {
  /// This boot's Session: 64 bits from the OS random source (the daemon), or
  /// any fixed value in simulated time. Requests must carry it.
  std::uint64_t session = 0;
  /// Number of the cycle before the first one (0: the first cycle is 1). Only
  /// tests set it, to cross the 32-bit wrap of `Cycle` without 49.7 days.
  std::uint32_t cycle_origin = 0;
  /// The daemon runs with --emulator (only ever on virtual CAN links). Without
  /// it an image whose image.target is emulator is PARAM_INVALID(TARGET); a
  /// cell image is held to the safety envelope either way.
  bool emulator = false;
};

class Core {
 public:
  /// Capacity of the E2E and overrun windows (the parameters' maxima).
  static constexpr std::size_t kE2eWindowCapacity = 1000;
  static constexpr std::size_t kOverrunWindowCapacity = 10000;

  /// Starts in BOOT. `load_error` is the loader's verdict on the parameter image
  /// (0 = loaded; else a PARAM_INVALID sub-code, see fault_subcodes.h). The
  /// parameters are validated again on the first step(); invalid ones (or a load
  /// error) leave the core in FAULT(PARAM_INVALID) for good.
  explicit Core(const Params& params = default_params(), std::uint16_t load_error = 0,
                const CoreBoot& boot = CoreBoot{}) noexcept;

  /// One control cycle at time now_us (monotonic, microseconds).
  Outputs step(std::uint64_t now_us, const Inputs& in) noexcept;

  /// The parameters the laws run with: the image with the active profile applied.
  const Params& params() const noexcept { return params_; }
  /// The image as booted (profile 0 in its own fields; default_params() when invalid).
  const Params& image() const noexcept { return image_; }
  /// The active constraint profile (CONTROL_SPEC 8; 0 until a PROFILE request).
  std::uint8_t profile() const noexcept { return profile_; }
  /// Sets the motion and force scales the next engage captures (CONTROL_SPEC 8).
  /// Refused (false, nothing changed) outside BOOT and IDLE, or outside the
  /// envelope (check_scales). The boot and a PROFILE request set them from the
  /// profile's scaling.sigma and scaling.phi; tests may set others.
  bool set_scales(const Scales& scales) noexcept;
  const Scales& scales() const noexcept { return scales_; }
  State state() const noexcept { return state_; }
  /// The master's clutch button as the box has debounced it (CONTROL_SPEC 8).
  bool clutch_pressed() const noexcept { return clutch_pressed_; }
  /// The yaw offset o_a the law maps the master with now, and the one captured
  /// at engage (o_a0), against which every clutch release is judged.
  double yaw_offset() const noexcept { return law_.yaw_offset(); }
  double engage_yaw_offset() const noexcept { return yaw_offset0_; }
  /// The tare bias b_e in F_b now (zero without a valid tare), CONTROL_SPEC 8.
  Vec4 tare_bias() const noexcept;
  /// The number the next step() will give its cycle (what its commands carry).
  std::uint32_t next_cycle() const noexcept { return cycle_ + 1U; }
  std::uint64_t session() const noexcept { return session_; }
  /// 0 when the image booted; else the PARAM_INVALID sub-code the first step
  /// latches for good (the daemon asks before its loop: real time is required
  /// only of a box that can engage).
  std::uint16_t param_error() const noexcept { return params_valid_ ? 0 : load_error_; }
  /// True in ENGAGE and ACTIVE (the laws run; states must answer recent commands).
  bool running() const noexcept { return state_ == State::kEngage || state_ == State::kActive; }
  /// True when a step at now_us would clamp its dt from above: the loop stalled
  /// (frames beyond capacity are then dropped, not judged; CONTROL_SPEC 7 "Bus").
  bool stalled_at(std::uint64_t now_us) const noexcept;
  /// Number of illegal transitions attempted since boot (0 by construction; a
  /// test asserts it stays 0 over every path), and the first one (its `from`
  /// and `to`; meaningful when the count is not 0). A debug build stops at it.
  std::uint32_t illegal_transitions() const noexcept { return illegal_transitions_; }
  Transition first_illegal_transition() const noexcept { return first_illegal_; }

 private:
  struct NodeTrack {
    bool armed = false;  // a valid frame has been seen
    std::uint64_t last_valid_us = 0;
    DeviceState state;              // last valid state, yaw unwrapped
    double raw_yaw = 0.0;           // last reported yaw, for unwrapping
    Vec4 prev_pose = Vec4::Zero();  // for the pose step check
    std::uint64_t prev_arrival_us = 0;
    bool step_violation = false;  // latest frame jumped more than speeds allow
    std::uint16_t step_sub = 0;
    bool nonfinite = false;  // latest frame carried NaN/Inf
    SlidingCount<kE2eWindowCapacity> e2e;
    SlidingCount<kE2eWindowCapacity> auth;  // 1 per frame whose MAC failed outside the keying window
    bool have_auth_over = false;            // the auth window was above auth_bad_max ...
    std::uint64_t auth_over_us = 0;         // ... last at this time (engage blocked block_hold_ms after)
    E2eVerdict last_bad = E2eVerdict::kValid;
    bool alive = false;  // armed and within its timeout this cycle
    std::uint32_t age_us = 0;
    // v2 (CONTROL_SPEC 7)
    std::uint32_t echo_cycle = 0;  // of the last valid state
    bool fresh = false;            // alive and the last state's echo age is in 1..echo_max_age
    bool enabled = false;          // the last valid state's Enabled / Limited
    bool limited = false;
    bool new_state = false;         // a valid state was ingested this cycle
    bool stale_echo = false;        // frames answering old commands since the last valid one
    std::uint32_t enable_hist = 0;  // bit (cycle & 31): the Enable commanded in that cycle
    bool cmd_enable = false;        // the Enable commanded in the previous cycle
    std::uint64_t edge_us = 0;      // time of the last commanded Enable edge
    bool acked = false;             // Enabled = 1 seen answering Enable = 1 since the last 0 -> 1 edge
    bool have_still_enabled = false;
    std::uint64_t still_enabled_us = 0;  // last time it reported Enabled = 1 while commanded 0 (past the window)
    std::uint16_t disabled_sub = 0;      // this cycle: a *_DISABLED cause (NO_ACK, STILL_ENABLED, DROPPED)
    std::uint32_t rise_cycle = 0;        // cycle of the last commanded 0 -> 1 edge
    bool stale_released = false;         // this cycle: an old-echo frame reports Deadman = 0 / the chain open
  };

  void ingest(NodeTrack& n, const NodeInput& in, std::uint64_t now_us, Node which) noexcept;
  void judge_enable(NodeTrack& n, const NodeInput& in, bool is_master, std::uint64_t now_us) noexcept;
  void record_command(NodeTrack& n, bool enable, std::uint64_t now_us) noexcept;
  bool within_hold(bool have, std::uint64_t last_us, std::uint64_t now_us) const noexcept;
  bool cause_present(FaultCode code, const Inputs& in, std::uint16_t* sub) const noexcept;
  void handle_one(const OperatorInput& op, const Inputs& in) noexcept;
  void update_alive(NodeTrack& n, std::uint64_t now_us, std::uint32_t timeout_ms) noexcept;
  void latch(FaultCode code, std::uint16_t sub) noexcept;
  void enter(State to) noexcept;
  void to_idle(Event why) noexcept;
  bool check_global_faults(const Inputs& in) noexcept;
  bool check_motion_faults(double dt_s) noexcept;
  bool fault_cause_gone(const Inputs& in) const noexcept;
  bool fresh_state(const NodeTrack& n) const noexcept;
  bool bus_ok(const Inputs& in, std::uint16_t* sub) const noexcept;
  Event engage_guards(Mode mode, const Inputs& in) const noexcept;
  void handle_request(const Inputs& in) noexcept;
  LawInput law_input() const noexcept;
  void run_engage_active(double dt_s, Outputs& out) noexcept;
  void debounce_clutch(std::uint64_t now_us) noexcept;
  bool step_clutch(double dt_s) noexcept;
  Vec4 clutch_master_wrench() const noexcept;
  // Tare (CONTROL_SPEC 8).
  Event tare_condition() const noexcept;
  void start_tare() noexcept;
  void step_tare(double dt_s) noexcept;
  /// tau_e - b_e, and the force norm EXT_FORCE judges: the larger of raw and tared.
  Vec4 tared_wrench() const noexcept;
  double ext_force_norm() const noexcept;
  void finish_outputs(double dt_s, Outputs& out) noexcept;

  Params params_;  // the image with the active profile applied
  Params image_;   // as booted
  std::uint8_t profile_ = 0;
  std::uint16_t load_error_ = 0;
  bool params_valid_ = false;
  State state_ = State::kBoot;
  Mode mode_ = Mode::kNone;
  EngagePhase phase_ = EngagePhase::kNone;
  FaultCode fault_ = FaultCode::kNone;
  std::uint16_t fault_sub_ = 0;
  std::uint32_t fault_cycle_ = 0;
  Event event_ = Event::kNone;
  std::uint32_t cycle_ = 0;
  std::uint64_t prev_now_us_ = 0;
  bool have_prev_now_ = false;
  std::uint32_t prev_loop_overruns_ = 0;
  std::uint32_t missed_total_ = 0;
  SlidingCount<kOverrunWindowCapacity> overruns_;
  std::uint32_t e2e_bad_total_ = 0;
  std::uint16_t mode_change_ignored_ = 0;
  std::uint64_t session_ = 0;
  std::array<std::uint16_t, kConsoleCount> console_seq_{};
  std::uint8_t console_seq_valid_ = 0;
  bool have_foreign_ = false;
  std::uint64_t foreign_us_ = 0;
  std::uint16_t foreign_id_ = 0;
  std::uint64_t now_us_ = 0;
  std::uint32_t illegal_transitions_ = 0;
  Transition first_illegal_{State::kBoot, State::kBoot};
  bool have_prev_now_for_edges_ = false;
  Event blocked_by_ = Event::kNone;
  std::array<std::uint32_t, kBusCount> tx_fail_cycles_{};
  NodeTrack master_;
  NodeTrack slave_;
  Law law_;
  Scales scales_;  // captured by the law at engage
  double align_elapsed_s_ = 0.0;
  double align_ok_s_ = 0.0;
  double ramp_s_ = 0.0;
  double ext_over_s_ = 0.0;
  // Clutch (CONTROL_SPEC 8).
  bool clutch_pressed_ = false;        // debounced
  bool clutch_changing_ = false;       // the raw bit differs from the debounced one ...
  std::uint64_t clutch_since_us_ = 0;  // ... since this time
  double yaw_offset0_ = 0.0;           // o_a0, captured at engage
  double clutch_yaw_target_ = 0.0;     // the yaw a release waits for: a~_m(held) - o_a0
  double clutch_wait_s_ = 0.0;         // time in CLUTCH_WAIT
  double clutch_ramp_s_ = 1.0;         // the master's feedback after a release, 0 -> 1 over clutch.ramp_ms
  // Tare (CONTROL_SPEC 8).
  bool tare_running_ = false;
  double tare_elapsed_s_ = 0.0;
  Vec4 tare_sum_ = Vec4::Zero();  // sum of the samples, x-y in the tool frame
  std::uint32_t tare_n_ = 0;
  bool bias_valid_ = false;
  Vec4 bias_tool_ = Vec4::Zero();  // b_e with its x-y part in the tool frame
  std::uint64_t bias_us_ = 0;      // when it was taken
  bool tare_stale_ = false;
  Vec4 prev_master_cmd_ = Vec4::Zero();
  Vec4 prev_slave_cmd_ = Vec4::Zero();
  std::uint16_t limit_flags_ = 0;
  LawTrace trace_;
};

}  // namespace cutbox
