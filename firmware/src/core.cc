#include "cutbox/core.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "cutbox/envelope.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/limits.h"
#include "cutbox/profiles.h"
#include "cutbox/supervisor_table.h"

namespace cutbox {
namespace {

/// The inputs of a cycle with nothing in them: the motion-fault detection asks
/// the fault predicates only for causes that do not read the cycle's inputs.
const Inputs kNoInputs{};

constexpr std::uint16_t kSubBabbling = 5;  // E2E sub-code: more frames per cycle than judged

std::uint32_t saturate_u32(std::uint64_t v) noexcept {
  return v > std::numeric_limits<std::uint32_t>::max() ? std::numeric_limits<std::uint32_t>::max()
                                                       : static_cast<std::uint32_t>(v);
}

bool state_finite(const DeviceState& s) noexcept {
  return all_finite(s.pose) && all_finite(s.vel) && all_finite(s.wrench);
}

/// Workspace face crossed by t, or 0 when inside.
std::uint16_t workspace_violation(const Params::Workspace& w, const Vec4& pose) noexcept {
  if (pose(0) < w.x_min_m) return sub::kWsXMin;
  if (pose(0) > w.x_max_m) return sub::kWsXMax;
  if (pose(1) < w.y_min_m) return sub::kWsYMin;
  if (pose(1) > w.y_max_m) return sub::kWsYMax;
  if (pose(2) < w.z_min_m) return sub::kWsZMin;
  if (pose(2) > w.z_max_m) return sub::kWsZMax;
  return 0;
}

}  // namespace

std::uint16_t boot_param_error(const Params& params, std::uint16_t load_error, bool emulator) noexcept {
  if (load_error != 0) {
    return load_error;
  }
  const ParamErrors errors = validate(params);
  if (errors.count != 0) {
    return param_error_subcode(errors);
  }
  // CONTROL_SPEC 7 "Image and start-up": an emulator image needs the daemon's
  // --emulator (and is not held to the envelope); a cell image keeps its envelope
  // whatever the daemon runs with.
  if (params.image.target == kImageTargetEmulator) {
    return emulator ? profile_error(params, false) : sub::kParamTarget;
  }
  EnvelopeViolation violation{};
  if (!check_envelope(params, &violation)) {
    return envelope_subcode(violation);
  }
  // Every profile the image holds is judged as the image itself (CONTROL_SPEC 8).
  return profile_error(params, true);
}

Core::Core(const Params& params, std::uint16_t load_error, const CoreBoot& boot) noexcept
    : params_(params), load_error_(load_error), cycle_(boot.cycle_origin), session_(boot.session) {
  load_error_ = boot_param_error(params, load_error, boot.emulator);
  params_valid_ = load_error_ == 0;
  if (!params_valid_) {
    // Keep the reason; run the (idle, zero-output) loop on known-good timing.
    params_ = default_params();
  }
  image_ = params_;
  scales_ = Scales{params_.scaling.sigma, params_.scaling.phi};
  overruns_.configure(params_.loop.overrun_window);
  master_.e2e.configure(params_.e2e.window);
  slave_.e2e.configure(params_.e2e.window);
  master_.auth.configure(params_.e2e.window);
  slave_.auth.configure(params_.e2e.window);
}

bool Core::stalled_at(std::uint64_t now_us) const noexcept {
  if (!have_prev_now_ || now_us <= prev_now_us_) {
    return false;
  }
  const double raw_s = static_cast<double>(now_us - prev_now_us_) * 1e-6;
  return raw_s > params_.loop.dt_max_factor * static_cast<double>(params_.loop.period_us) * 1e-6;
}

void Core::enter(State to) noexcept {
  const TransitionOutcome t = take_transition(state_, to);
  if (!t.legal) {
    // Unreachable by construction; tests assert the count stays 0, and a
    // debug build (the sanitizer preset) stops here on any path that tries.
    if (illegal_transitions_++ == 0) {
      first_illegal_ = Transition{state_, to};
    }
    assert(t.legal && "illegal supervisor transition (supervisor_table.h)");
    return;
  }
  state_ = t.next;
  if (to != State::kEngage && to != State::kActive) {
    mode_ = Mode::kNone;
    phase_ = EngagePhase::kNone;
    ramp_s_ = 0.0;
    clutch_ramp_s_ = 1.0;
    clutch_wait_s_ = 0.0;
  }
}

bool Core::set_scales(const Scales& scales) noexcept {
  if ((state_ != State::kBoot && state_ != State::kIdle) ||
      check_scales(scales.sigma, scales.phi) != ScaleViolation::kNone) {
    return false;
  }
  scales_ = scales;
  return true;
}

void Core::latch(FaultCode code, std::uint16_t sub_code) noexcept {
  if (state_ == State::kFault) {
    return;  // the first cause is kept until reset
  }
  fault_ = code;
  fault_sub_ = sub_code;
  fault_cycle_ = cycle_;
  enter(State::kFault);
}

void Core::to_idle(Event why) noexcept {
  enter(State::kIdle);
  event_ = why;
}

void Core::ingest(NodeTrack& n, const NodeInput& in, std::uint64_t now_us, Node which) noexcept {
  (void)which;
  const std::size_t count = std::min<std::size_t>(in.frame_count, kMaxFramesPerCycle);
  for (std::size_t i = 0; i < count; ++i) {
    const E2eVerdict v = in.verdicts[i];
    if (v == E2eVerdict::kDropped) {
      continue;  // a stall's backlog: not judged at all
    }
    if (v == E2eVerdict::kNotKeyed) {
      continue;  // the link is being keyed: neither data nor a failure
    }
    n.auth.push(v == E2eVerdict::kBadMac ? 1U : 0U);
    if (v == E2eVerdict::kBadMac) {
      continue;  // an intrusion signal, judged as *_AUTH; not an E2E error
    }
    const bool bad = is_bad(v);
    n.e2e.push(bad ? 1U : 0U);
    if (bad) {
      ++e2e_bad_total_;
      n.last_bad = v;
    }
    if (v == E2eVerdict::kStaleEcho) {
      n.stale_echo = true;  // the node talks but answers no recent command
    }
  }
  if (n.auth.sum() > params_.e2e.auth_bad_max) {
    n.have_auth_over = true;
    n.auth_over_us = now_us;
  }
  if (in.frames_overflow > 0) {
    // A node sending more frames than a cycle can judge is babbling: each
    // extra frame counts as bad (bounded by the window, which it saturates).
    const std::size_t extra = std::min<std::size_t>(in.frames_overflow, n.e2e.window());
    for (std::size_t i = 0; i < extra; ++i) {
      n.e2e.push(1U);
    }
    e2e_bad_total_ += in.frames_overflow;
    n.last_bad = static_cast<E2eVerdict>(kSubBabbling);
  }

  n.step_violation = false;
  n.new_state = false;
  if (!in.has_new_state) {
    return;  // reuse the last state as is: zero displacement this cycle
  }
  if (!state_finite(in.state)) {
    n.nonfinite = true;  // not valid data: does not feed the watchdog
    return;
  }
  n.nonfinite = false;
  DeviceState st = in.state;
  const double raw_yaw = st.pose(3);
  st.pose(3) = n.armed ? n.state.pose(3) + wrap(raw_yaw - n.raw_yaw) : raw_yaw;  // unwrap
  n.raw_yaw = raw_yaw;

  const std::uint64_t arrival = std::min(in.arrival_us, now_us);
  if (n.armed) {
    const double nominal_s = static_cast<double>(params_.loop.period_us) * 1e-6;
    const double since_s = arrival > n.prev_arrival_us ? static_cast<double>(arrival - n.prev_arrival_us) * 1e-6 : 0.0;
    const double elapsed_s = std::max(since_s, nominal_s) * params_.faults.step_factor;
    const bool is_slave = (which == Node::kSlave);
    const double v_max = is_slave ? params_.faults.v_s_max_mps : params_.faults.v_m_max_mps;
    const double w_max = is_slave ? params_.faults.w_s_max_radps : params_.faults.w_m_max_radps;
    if ((st.pose.head<3>() - n.prev_pose.head<3>()).norm() > v_max * elapsed_s) {
      n.step_violation = true;
      n.step_sub = is_slave ? sub::kStepSlaveLinear : sub::kStepMasterLinear;
    } else if (std::abs(st.pose(3) - n.prev_pose(3)) > w_max * elapsed_s) {
      n.step_violation = true;
      n.step_sub = is_slave ? sub::kStepSlaveYaw : sub::kStepMasterYaw;
    }
  }
  n.prev_pose = st.pose;
  n.prev_arrival_us = arrival;
  n.state = st;
  n.armed = true;
  n.last_valid_us = arrival;
  n.echo_cycle = in.echo_cycle;
  n.enabled = in.enabled;
  n.limited = in.limited;
  n.new_state = true;
  n.stale_echo = false;
}

bool Core::fresh_state(const NodeTrack& n) const noexcept {
  if (!n.alive) {
    return false;
  }
  const std::int32_t age = serial_diff(cycle_, n.echo_cycle);
  return age >= 1 && age <= static_cast<std::int32_t>(params_.e2e.echo_max_age);
}

bool Core::within_hold(bool have, std::uint64_t last_us, std::uint64_t now_us) const noexcept {
  return have && now_us - last_us <= static_cast<std::uint64_t>(params_.engage.block_hold_ms) * 1000U;
}

void Core::record_command(NodeTrack& n, bool enable, std::uint64_t now_us) noexcept {
  const std::uint32_t bit = 1U << (cycle_ & 31U);
  n.enable_hist = enable ? (n.enable_hist | bit) : (n.enable_hist & ~bit);
  if (enable != n.cmd_enable) {
    n.edge_us = now_us;
    if (enable) {
      n.acked = false;
      n.rise_cycle = cycle_;
    }
  }
  n.cmd_enable = enable;
}

void Core::judge_enable(NodeTrack& n, const NodeInput& in, bool is_master, std::uint64_t now_us) noexcept {
  // CONTROL_SPEC 7 "Enable acknowledgement", judged on this cycle's valid
  // state against the Enable of the command it answers.
  n.disabled_sub = 0;
  n.stale_released = false;
  const std::uint64_t window_us = static_cast<std::uint64_t>(params_.engage.enable_ack_ms) * 1000U;
  const bool past_window = now_us - n.edge_us > window_us;
  if (n.new_state && n.fresh) {
    const auto age = static_cast<std::uint32_t>(serial_diff(cycle_, n.echo_cycle));
    const bool answered_enable = age < 32U && (n.enable_hist & (1U << (n.echo_cycle & 31U))) != 0;
    if (answered_enable && n.enabled) {
      n.acked = n.cmd_enable;  // acknowledges the current 0 -> 1 edge (cleared again at the next one)
    } else if (answered_enable && !n.enabled && n.acked && n.cmd_enable) {
      n.disabled_sub = sub::kDisabledDropped;
    } else if (!answered_enable && n.enabled && !n.cmd_enable && past_window) {
      n.disabled_sub = sub::kDisabledStillEnabled;
      n.have_still_enabled = true;
      n.still_enabled_us = now_us;
    }
  }
  // A frame that answers an old command is not data; but when that command was
  // sent after the last 0 -> 1 edge (so it carried Enable = 1) and the node,
  // having acknowledged, reports Enabled = 0 in it, the node went safe by itself
  // (its own watchdog). Its free-running frames say so: it must never be
  // re-enabled by the next command (the lunge). Deadman / chain first, as for
  // fresh states.
  if (n.disabled_sub == 0 && in.has_stale && n.acked && n.cmd_enable && !in.stale_enabled &&
      serial_diff(in.stale_echo_cycle, n.rise_cycle) >= 0) {
    if (is_master ? !in.stale_deadman : !in.stale_chain_closed) {
      n.stale_released = true;
    } else {
      n.disabled_sub = sub::kDisabledDropped;
    }
  }
  if (n.disabled_sub == 0 && n.cmd_enable && !n.acked && past_window) {
    n.disabled_sub = sub::kDisabledNoAck;
  }
}

void Core::update_alive(NodeTrack& n, std::uint64_t now_us, std::uint32_t timeout_ms) noexcept {
  if (!n.armed) {
    n.alive = false;
    n.age_us = std::numeric_limits<std::uint32_t>::max();
    return;
  }
  const std::uint64_t age = now_us - n.last_valid_us;  // last_valid_us <= now_us by ingest()
  n.age_us = saturate_u32(age);
  n.alive = age <= static_cast<std::uint64_t>(timeout_ms) * 1000U;
}

bool Core::bus_ok(const Inputs& in, std::uint16_t* sub_code) const noexcept {
  for (std::size_t i = 0; i < kBusCount; ++i) {
    const BusHealth& b = in.bus[i];
    const auto base = static_cast<std::uint16_t>(i << 8U);
    std::uint16_t kind = 0;
    if (b.bus_off) {
      kind = sub::kBusOff;
    } else if (b.error_passive) {
      kind = sub::kBusErrorPassive;
    } else if (b.controller_problem) {
      kind = sub::kBusControllerProblem;
    } else if (tx_fail_cycles_[i] > params_.bus.tx_fail_max_cycles) {
      kind = sub::kBusTxOverflow;
    }
    if (kind != 0) {
      *sub_code = static_cast<std::uint16_t>(base | kind);
      return false;
    }
  }
  return true;
}

bool Core::check_global_faults(const Inputs& in) noexcept {
  (void)in;
  // Missed deadlines first: after a stall, the frames that queued up during it
  // must not be the diagnosis (CONTROL_SPEC 7 "Bus").
  if (overruns_.sum() > params_.loop.overrun_max) {
    latch(FaultCode::kLoopOverrun, static_cast<std::uint16_t>(std::min<std::uint32_t>(overruns_.sum(), 0xFFFFU)));
    return true;
  }
  if (master_.e2e.sum() > params_.e2e.bad_max) {
    latch(FaultCode::kMasterE2e, static_cast<std::uint16_t>(master_.last_bad));
    return true;
  }
  if (slave_.e2e.sum() > params_.e2e.bad_max) {
    latch(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(slave_.last_bad));
    return true;
  }
  return false;
}

bool Core::cause_present(FaultCode code, const Inputs& in, std::uint16_t* sub_code) const noexcept {
  // One predicate per fault: is its cause present now, and its sub-code. The
  // detection in ENGAGE/ACTIVE, the engage guard and "cause gone" for RESET
  // all ask this one function (CONTROL_SPEC 6, 7).
  const Params::Faults& f = params_.faults;
  std::uint16_t s = 0;
  bool present = false;
  switch (code) {
    case FaultCode::kNone:
      break;
    case FaultCode::kParamInvalid:
      present = !params_valid_;
      s = load_error_;
      break;
    case FaultCode::kMasterTimeout:
    case FaultCode::kSlaveTimeout: {
      const NodeTrack& n = (code == FaultCode::kMasterTimeout) ? master_ : slave_;
      present = !n.alive;
      s = !n.armed ? sub::kTimeoutNeverSeen : (n.stale_echo ? sub::kTimeoutStaleEcho : sub::kTimeoutSilent);
      break;
    }
    case FaultCode::kMasterE2e:
      present = master_.e2e.sum() > params_.e2e.bad_max;
      s = static_cast<std::uint16_t>(master_.last_bad);
      break;
    case FaultCode::kSlaveE2e:
      present = slave_.e2e.sum() > params_.e2e.bad_max;
      s = static_cast<std::uint16_t>(slave_.last_bad);
      break;
    case FaultCode::kMasterNodeFault:
      present = master_.state.node_fault;
      s = master_.state.node_fault_code;
      break;
    case FaultCode::kSlaveNodeFault:
      present = slave_.state.node_fault;
      s = slave_.state.node_fault_code;
      break;
    case FaultCode::kBusError:
      present = !bus_ok(in, &s);
      break;
    case FaultCode::kExtForce: {
      // Instantaneous; the detection adds its duration (ext_fault_ms). The larger
      // of the raw and the tared norm: a tare never delays it (CONTROL_SPEC 8).
      const double f_ext = ext_force_norm();
      present = f_ext >= f.F_ext_fault_N;
      s = static_cast<std::uint16_t>(std::min(f_ext * 10.0, 65535.0));
      break;
    }
    case FaultCode::kOverspeed: {
      const DeviceState& sl = slave_.state;
      const DeviceState& m = master_.state;
      if (sl.vel.head<3>().norm() > f.v_s_max_mps) {
        s = sub::kSpeedSlaveLinear;
      } else if (std::abs(sl.vel(3)) > f.w_s_max_radps) {
        s = sub::kSpeedSlaveYaw;
      } else if (m.vel.head<3>().norm() > f.v_m_max_mps) {
        s = sub::kSpeedMasterLinear;
      } else if (std::abs(m.vel(3)) > f.w_m_max_radps) {
        s = sub::kSpeedMasterYaw;
      } else if (slave_.step_violation) {
        s = slave_.step_sub;
      } else if (master_.step_violation) {
        s = master_.step_sub;
      }
      present = s != 0;
      break;
    }
    case FaultCode::kWorkspace:
      s = workspace_violation(params_.workspace, slave_.state.pose);
      present = s != 0;
      break;
    case FaultCode::kTracking:
    case FaultCode::kOutputLimit:
      break;  // judged inside the law step; not a standing condition (the next engage re-registers)
    case FaultCode::kNonFinite:
      present = master_.nonfinite || slave_.nonfinite;
      s = master_.nonfinite ? sub::kNanMasterInput : sub::kNanSlaveInput;
      break;
    case FaultCode::kLoopOverrun:
      present = overruns_.sum() > params_.loop.overrun_max;
      s = static_cast<std::uint16_t>(std::min<std::uint32_t>(overruns_.sum(), 0xFFFFU));
      break;
    case FaultCode::kMasterDisabled:
    case FaultCode::kSlaveDisabled: {
      const NodeTrack& n = (code == FaultCode::kMasterDisabled) ? master_ : slave_;
      const bool still = within_hold(n.have_still_enabled, n.still_enabled_us, now_us_);
      present = n.disabled_sub != 0 || still;
      s = n.disabled_sub != 0 ? n.disabled_sub : sub::kDisabledStillEnabled;
      break;
    }
    case FaultCode::kForeignSender:
      present = within_hold(have_foreign_, foreign_us_, now_us_);
      s = foreign_id_;
      break;
    case FaultCode::kMasterAuth:
    case FaultCode::kSlaveAuth: {
      // More than auth_bad_max MAC failures in the node's last e2e.window frames,
      // and (for the engage guard and RESET) until block_hold_ms after that.
      const NodeTrack& n = (code == FaultCode::kMasterAuth) ? master_ : slave_;
      present = n.auth.sum() > params_.e2e.auth_bad_max || within_hold(n.have_auth_over, n.auth_over_us, now_us_);
      s = static_cast<std::uint16_t>(std::min<std::uint32_t>(n.auth.sum(), 0xFFFFU));
      break;
    }
  }
  *sub_code = s;
  return present;
}

bool Core::check_motion_faults(double dt_s) noexcept {
  // Detection in ENGAGE/ACTIVE, in this order (the first cause is latched).
  static constexpr FaultCode kOrder[] = {
      FaultCode::kMasterTimeout, FaultCode::kSlaveTimeout,    FaultCode::kMasterAuth,     FaultCode::kSlaveAuth,
      FaultCode::kNonFinite,     FaultCode::kMasterNodeFault, FaultCode::kSlaveNodeFault, FaultCode::kForeignSender,
  };
  const Inputs& none = kNoInputs;  // none of these causes reads the cycle's inputs
  std::uint16_t s = 0;
  for (const FaultCode c : kOrder) {
    if (cause_present(c, none, &s)) {
      latch(c, s);
      return true;
    }
  }
  if (cause_present(FaultCode::kExtForce, none, &s) && ext_force_norm() > params_.faults.F_ext_fault_N) {
    ext_over_s_ += dt_s;
    if (ext_over_s_ * 1000.0 > static_cast<double>(params_.faults.ext_fault_ms)) {
      latch(FaultCode::kExtForce, s);
      return true;
    }
  } else {
    ext_over_s_ = 0.0;
  }
  for (const FaultCode c : {FaultCode::kOverspeed, FaultCode::kWorkspace}) {
    if (cause_present(c, none, &s)) {
      latch(c, s);
      return true;
    }
  }
  return false;
}

bool Core::fault_cause_gone(const Inputs& in) const noexcept {
  std::uint16_t s = 0;
  switch (fault_) {
    case FaultCode::kNone:
      return true;
    case FaultCode::kParamInvalid:
      return false;  // only a reboot with a valid image clears it
    case FaultCode::kTracking:
    case FaultCode::kOutputLimit:
      return true;  // the law is not running in FAULT; the next engage re-registers
    case FaultCode::kMasterTimeout:
    case FaultCode::kMasterNodeFault:
    case FaultCode::kMasterDisabled:
    case FaultCode::kMasterAuth:
      // v2: judged on a state that answers a recent command (CONTROL_SPEC 7).
      return fresh_state(master_) && !cause_present(fault_, in, &s);
    case FaultCode::kSlaveTimeout:
    case FaultCode::kSlaveNodeFault:
    case FaultCode::kSlaveDisabled:
    case FaultCode::kSlaveAuth:
    case FaultCode::kExtForce:
    case FaultCode::kWorkspace:
      return fresh_state(slave_) && !cause_present(fault_, in, &s);
    case FaultCode::kOverspeed:
      return fresh_state(master_) && fresh_state(slave_) && !cause_present(fault_, in, &s);
    case FaultCode::kMasterE2e:
    case FaultCode::kSlaveE2e:
    case FaultCode::kBusError:
    case FaultCode::kNonFinite:
    case FaultCode::kLoopOverrun:
    case FaultCode::kForeignSender:
      return !cause_present(fault_, in, &s);
  }
  return false;
}

Event Core::engage_guards(Mode mode, const Inputs& in) const noexcept {
  const Params::Engage& e = params_.engage;
  std::uint16_t s = 0;
  if (mode != Mode::kT && mode != Mode::kU && mode != Mode::kC) return Event::kRefusedNoMode;
  if (!params_valid_) return Event::kRefusedParams;
  if (cause_present(FaultCode::kMasterTimeout, in, &s)) return Event::kRefusedMasterAbsent;
  if (cause_present(FaultCode::kSlaveTimeout, in, &s)) return Event::kRefusedSlaveAbsent;
  // v2: every guard below is judged on states that answer a recent command.
  if (!fresh_state(master_)) return Event::kRefusedMasterNoEcho;
  if (!fresh_state(slave_)) return Event::kRefusedSlaveNoEcho;
  if (cause_present(FaultCode::kMasterNodeFault, in, &s)) return Event::kRefusedMasterNodeFault;
  if (cause_present(FaultCode::kSlaveNodeFault, in, &s)) return Event::kRefusedSlaveNodeFault;
  if (!master_.state.deadman) return Event::kRefusedDeadman;
  // CONTROL_SPEC 8: the raw bit too, so that a press not yet debounced refuses.
  if (clutch_pressed_ || (master_.state.buttons & kButtonClutch) != 0) return Event::kRefusedClutchHeld;
  if (!slave_.state.chain_closed) return Event::kRefusedChainOpen;
  if (cause_present(FaultCode::kMasterDisabled, in, &s)) return Event::kRefusedMasterEnabled;
  if (cause_present(FaultCode::kSlaveDisabled, in, &s)) return Event::kRefusedSlaveEnabled;
  if (cause_present(FaultCode::kForeignSender, in, &s)) return Event::kRefusedForeignSender;
  if (cause_present(FaultCode::kMasterAuth, in, &s)) return Event::kRefusedAuth;
  if (cause_present(FaultCode::kSlaveAuth, in, &s)) return Event::kRefusedAuth;
  if (cause_present(FaultCode::kBusError, in, &s)) return Event::kRefusedBusError;
  if (cause_present(FaultCode::kWorkspace, in, &s)) return Event::kRefusedWorkspace;
  if (cause_present(FaultCode::kExtForce, in, &s)) return Event::kRefusedExtForce;
  if (params_.tare.required && (!bias_valid_ || tare_stale_)) return Event::kRefusedNoTare;
  if (master_.state.vel.head<3>().norm() > e.v_engage_mps || std::abs(master_.state.vel(3)) > e.w_engage_radps) {
    return Event::kRefusedMasterMoving;
  }
  if (slave_.state.vel.head<3>().norm() > e.v_engage_mps || std::abs(slave_.state.vel(3)) > e.w_engage_radps) {
    return Event::kRefusedSlaveMoving;
  }
  return Event::kEngageAccepted;
}

void Core::handle_one(const OperatorInput& op, const Inputs& in) noexcept {
  const std::uint8_t console = static_cast<std::uint8_t>(op.console % kConsoleCount);
  const auto bit = static_cast<std::uint8_t>(1U << console);
  const bool have_seq = (console_seq_valid_ & bit) != 0;
  const auto advance = static_cast<std::uint16_t>(op.seq - console_seq_[console]);
  const bool repeat = have_seq && advance == 0;
  const bool in_window = !have_seq || (advance >= 1 && advance <= params_.engage.seq_window);
  const bool for_us = op.session == session_;
  if (op.kind == RequestKind::kDisengage) {
    // Honoured whatever its Session and Seq: it can only make the box safer.
    // Only a DISENGAGE that passes every rule moves the consumed Seq.
    if (for_us && in_window && !repeat && !op.mac_failed) {
      console_seq_[console] = op.seq;
      console_seq_valid_ = static_cast<std::uint8_t>(console_seq_valid_ | bit);
    }
    if (running()) {
      to_idle(Event::kDisengaged);
    }
    return;
  }
  if (!for_us) {
    event_ = Event::kRefusedSession;  // not consumed
    return;
  }
  if (op.mac_failed) {
    event_ = Event::kRefusedAuth;  // not consumed: a sender without the console key
    return;
  }
  if (repeat) {
    return;  // the same request repeated: already consumed
  }
  if (!in_window) {
    event_ = Event::kRefusedSeq;  // not consumed
    return;
  }
  console_seq_[console] = op.seq;
  console_seq_valid_ = static_cast<std::uint8_t>(console_seq_valid_ | bit);
  switch (op.kind) {
    case RequestKind::kNone:
    case RequestKind::kDisengage:
      return;
    case RequestKind::kProfile:
      // CONTROL_SPEC 8: only in IDLE; the laws and the scales of the next engage
      // take the profile's values (a running tare is not affected).
      if (state_ != State::kIdle) {
        event_ = state_ == State::kFault ? Event::kRefusedFault : Event::kRefusedNotIdle;
      } else if (op.arg >= profile_count(image_)) {
        event_ = Event::kRefusedNoProfile;
      } else {
        params_ = apply_profile(image_, op.arg);
        scales_ = Scales{params_.scaling.sigma, params_.scaling.phi};
        profile_ = op.arg;
        event_ = Event::kProfileSelected;
      }
      return;
    case RequestKind::kTare:
      if (state_ != State::kIdle) {
        event_ = state_ == State::kFault ? Event::kRefusedFault : Event::kRefusedNotIdle;
      } else if (tare_running_) {
        // already averaging: the request changes nothing
      } else {
        const Event why = tare_condition();
        if (why == Event::kNone) {
          start_tare();
        }
        event_ = why == Event::kNone ? Event::kTareStarted : why;
      }
      return;
    case RequestKind::kEngage:
      if (state_ == State::kIdle) {
        tare_running_ = false;  // an ENGAGE aborts a running tare (CONTROL_SPEC 8); the old bias stays
        const Event ev = engage_guards(op.mode, in);
        event_ = ev;
        if (ev == Event::kEngageAccepted) {
          enter(State::kEngage);
          mode_ = op.mode;
          phase_ = EngagePhase::kAlign;
          align_elapsed_s_ = 0.0;
          align_ok_s_ = 0.0;
          ramp_s_ = 0.0;
          ext_over_s_ = 0.0;
        }
      } else if (state_ == State::kFault) {
        event_ = Event::kRefusedFault;
      } else {
        ++mode_change_ignored_;  // a mode is only selectable from IDLE
        event_ = Event::kRefusedNotIdle;
      }
      return;
    case RequestKind::kReset:
      if (state_ == State::kFault) {
        if (!fault_cause_gone(in)) {
          event_ = Event::kResetRefusedCause;
        } else if (!fresh_state(master_) || master_.state.deadman) {
          event_ = Event::kResetRefusedDeadman;  // the deadman is judged on a fresh state only
        } else {
          enter(State::kIdle);
          fault_ = FaultCode::kNone;
          fault_sub_ = 0;
          event_ = Event::kResetAccepted;
        }
      }
      return;
  }
}

void Core::handle_request(const Inputs& in) noexcept {
  const std::size_t n = std::min<std::size_t>(in.op_count, kMaxRequestsPerCycle);
  for (std::size_t i = 0; i < n; ++i) {
    if (in.ops[i].present) {
      handle_one(in.ops[i], in);
    }
  }
}

LawInput Core::law_input() const noexcept {
  LawInput li;
  li.p_m = master_.state.pose;
  li.v_m = master_.state.vel;
  li.p_s = slave_.state.pose;
  li.v_s = slave_.state.vel;
  li.tau_e = tared_wrench();
  return li;
}

void Core::run_engage_active(double dt_s, Outputs& out) noexcept {
  const Params::Limits& lim = params_.limits;
  const NormLimits m_lim{lim.F_m_max_N, lim.M_m_max_Nm};
  const NormLimits s_lim{lim.F_s_max_N, lim.M_s_max_Nm};
  const RateLimits m_rate{lim.F_m_rate_max_Nps, lim.M_m_rate_max_Nmps};
  const RateLimits s_rate{lim.F_s_rate_max_Nps, lim.M_s_rate_max_Nmps};

  Vec4 master_target = Vec4::Zero();
  Vec4 slave_target = Vec4::Zero();
  bool slave_enable = false;

  if (phase_ == EngagePhase::kAck && slave_.acked) {
    // (2) the slave acknowledged Enable = 1 (CONTROL_SPEC 7): capture the
    // registration offset and reset the law from the current poses; the ramp
    // starts in this cycle.
    const LawInput li = law_input();
    law_.reset(mode_, li, registration_offset(li.p_m, li.p_s), scales_);
    yaw_offset0_ = law_.yaw_offset();
    phase_ = EngagePhase::kRamp;
    ramp_s_ = 0.0;
  } else if (phase_ == EngagePhase::kAlign || phase_ == EngagePhase::kAck) {
    // (1) align: only a yaw spring on the master toward the slave's yaw; slave
    // on HOLD. Once aligned, ACK: the slave is commanded Enable = 1 with zero
    // wrench until its state acknowledges it (NO_ACK after enable_ack_ms), the
    // master keeps the alignment spring.
    const Params::Engage& e = params_.engage;
    align_elapsed_s_ += dt_s;
    const double err = wrap(master_.state.pose(3) - slave_.state.pose(3));
    align_ok_s_ = (std::abs(err) < e.align_tol_rad) ? align_ok_s_ + dt_s : 0.0;
    const bool held =
        std::abs(err) < e.align_tol_rad && align_ok_s_ * 1000.0 + 1e-9 >= static_cast<double>(e.align_hold_ms);
    if (phase_ == EngagePhase::kAlign && held) {
      phase_ = EngagePhase::kAck;
    }
    if (phase_ == EngagePhase::kAlign && align_elapsed_s_ * 1000.0 > static_cast<double>(e.align_timeout_ms)) {
      to_idle(Event::kAlignTimeout);
      return;
    }
    master_target(3) = -e.K_align * err - e.B_align * master_.state.vel(3);
    Vec4 raw = master_target;
    int which = 0;
    if (exceeds(raw, m_lim, lim.fault_factor, &which)) {
      latch(FaultCode::kOutputLimit, which == 1 ? sub::kOutMasterForce : sub::kOutMasterTorque);
      return;
    }
    master_target = saturate_master(raw, Vec4::Zero(), m_lim, &limit_flags_);
    bool limited = false;
    out.master.wrench = rate_limit(prev_master_cmd_, master_target, m_rate, dt_s, &limited);
    if (limited) limit_flags_ |= kLimitMasterRate;
    out.master.enable = true;
    out.slave.wrench = Vec4::Zero();
    out.slave.enable = (phase_ == EngagePhase::kAck);
    return;
  } else if (phase_ == EngagePhase::kRamp) {
    // (3) release HOLD and ramp s from 0 to 1 over ramp_ms.
    ramp_s_ = std::min(1.0, ramp_s_ + dt_s * 1000.0 / static_cast<double>(params_.engage.ramp_ms));
  } else if (state_ == State::kActive && !step_clutch(dt_s)) {
    return;  // (4) the clutch ended the engagement (ALIGN_TIMEOUT)
  }

  const LawOutput lo = law_.step(law_input(), params_);
  trace_.p_sd = lo.p_sd;
  trace_.tau_c = lo.tau_c;
  trace_.d_tot = lo.d_tot;
  trace_.pivot = lo.pivot;

  // Tracking: a blocked slave would otherwise lunge when released.
  const Params::Faults& f = params_.faults;
  if (mode_ != Mode::kT && std::abs(lo.d_tot) > f.track_max_m) {
    latch(FaultCode::kTracking, sub::kTrackDebt);
    return;
  }
  if ((lo.p_sd.head<3>() - slave_.state.pose.head<3>()).norm() > f.track_max_m) {
    latch(FaultCode::kTracking, sub::kTrackPosition);
    return;
  }
  if (std::abs(wrap(lo.p_sd(3) - slave_.state.pose(3))) > f.track_yaw_max_rad) {
    latch(FaultCode::kTracking, sub::kTrackYaw);
    return;
  }

  // Limits, in the order of CONTROL_SPEC 4; the master's raw output is judged
  // before the force scale phi (CONTROL_SPEC 8), its saturation after it.
  // While clutched the master gets the clutch wrench instead of the law's; after
  // the release the law's returns over clutch.ramp_ms (c: its share), each
  // judged raw and saturated on its own, their blend sent.
  const bool clutched = phase_ == EngagePhase::kClutch || phase_ == EngagePhase::kClutchWait;
  const double c = clutched ? 0.0 : clutch_ramp_s_;
  const Vec4 clutch_raw = c < 1.0 ? clutch_master_wrench() : Vec4::Zero();
  int which = 0;
  if ((c > 0.0 && exceeds(lo.tau_m_unscaled, m_lim, lim.fault_factor, &which)) ||
      (c < 1.0 && exceeds(clutch_raw, m_lim, lim.fault_factor, &which))) {
    latch(FaultCode::kOutputLimit, which == 1 ? sub::kOutMasterForce : sub::kOutMasterTorque);
    return;
  }
  if (exceeds(lo.tau_s, s_lim, lim.fault_factor, &which)) {
    latch(FaultCode::kOutputLimit, which == 1 ? sub::kOutSlaveForce : sub::kOutSlaveTorque);
    return;
  }
  Vec4 m_sat = c > 0.0 ? saturate_master(lo.tau_c, lo.tau_nc, m_lim, &limit_flags_) : Vec4::Zero();
  if (c < 1.0) {
    m_sat = c * m_sat + (1.0 - c) * saturate_master(Vec4::Zero(), clutch_raw, m_lim, &limit_flags_);
  }
  const Vec4 s_sat = saturate_slave(lo.tau_s, s_lim, &limit_flags_);
  const double s = (phase_ == EngagePhase::kRamp) ? ramp_s_ : 1.0;
  if (s < 1.0 || (!clutched && c < 1.0)) {
    limit_flags_ |= kLimitRamp;
  }
  // The ramp scales the saturated command, and the rate limit bounds the change
  // of the command actually sent (prev -> s x sat). Rate-limiting before the
  // ramp would let s's own growth add up to (dt/ramp) x limit per cycle on top
  // of the rate bound; this way no component sent ever changes faster than its
  // *_rate_max, which is what the rate limit is for.
  master_target = s * m_sat;
  slave_target = s * s_sat;
  slave_enable = true;
  bool m_limited = false;
  bool s_limited = false;
  out.master.wrench = rate_limit(prev_master_cmd_, master_target, m_rate, dt_s, &m_limited);
  out.slave.wrench = rate_limit(prev_slave_cmd_, slave_target, s_rate, dt_s, &s_limited);
  if (m_limited) limit_flags_ |= kLimitMasterRate;
  if (s_limited) limit_flags_ |= kLimitSlaveRate;
  out.master.enable = true;
  out.slave.enable = slave_enable;

  if (phase_ == EngagePhase::kRamp && ramp_s_ >= 1.0) {
    enter(State::kActive);
    phase_ = EngagePhase::kNone;
    clutch_ramp_s_ = 1.0;
  }
}

Vec4 Core::tare_bias() const noexcept {
  if (!bias_valid_) {
    return Vec4::Zero();
  }
  const double a_s = slave_.state.pose(3);
  const Vec3 xy = bias_tool_(0) * u_dir(a_s) + bias_tool_(1) * l_dir(a_s);
  return Vec4(xy(0), xy(1), bias_tool_(2), bias_tool_(3));
}

Vec4 Core::tared_wrench() const noexcept {
  if (!bias_valid_) {
    return slave_.state.wrench;  // bit for bit the raw wrench without a tare
  }
  return slave_.state.wrench - tare_bias();
}

double Core::ext_force_norm() const noexcept {
  const double raw = slave_.state.wrench.head<3>().norm();
  return bias_valid_ ? std::max(raw, tared_wrench().head<3>().norm()) : raw;
}

Event Core::tare_condition() const noexcept {
  // CONTROL_SPEC 8: in free air, still, and below the force bounds, judged on
  // a state that answers a recent command. Contact first: in the clay the force
  // is above the bound too, and "in contact" is the reason a person can act on.
  const Params::Tare& t = params_.tare;
  if (!fresh_state(slave_)) {
    return slave_.alive ? Event::kRefusedSlaveNoEcho : Event::kRefusedSlaveAbsent;
  }
  const DeviceState& s = slave_.state;
  if (s.pose(2) <= t.z_min_m) {
    return Event::kRefusedTareContact;
  }
  if (s.vel.head<3>().norm() >= t.v_max_mps) {
    return Event::kRefusedTareMoving;
  }
  if (s.wrench.head<3>().norm() >= t.max_N || std::abs(s.wrench(3)) >= t.max_Nm) {
    return Event::kRefusedTareForce;
  }
  return Event::kNone;
}

void Core::start_tare() noexcept {
  tare_running_ = true;
  tare_elapsed_s_ = 0.0;
  tare_sum_ = Vec4::Zero();
  tare_n_ = 0;
}

void Core::step_tare(double dt_s) noexcept {
  const Params::Tare& t = params_.tare;
  if (tare_running_) {
    // Every new sample of tare.ms must meet the conditions; the old bias (if
    // any) stays until the new one is complete.
    const Event why = state_ == State::kIdle ? tare_condition() : Event::kTareAborted;
    if (why != Event::kNone) {
      tare_running_ = false;
      const bool named =
          why == Event::kRefusedTareContact || why == Event::kRefusedTareMoving || why == Event::kRefusedTareForce;
      event_ = named ? why : Event::kTareAborted;
      return;
    }
    if (slave_.new_state) {
      const Vec4& w = slave_.state.wrench;
      const double a_s = slave_.state.pose(3);
      const Vec3 f = w.head<3>();
      tare_sum_ += Vec4(f.dot(u_dir(a_s)), f.dot(l_dir(a_s)), w(2), w(3));  // x-y in the tool frame
      ++tare_n_;
    }
    tare_elapsed_s_ += dt_s;
    if (tare_elapsed_s_ * 1000.0 + 1e-9 >= static_cast<double>(t.ms) && tare_n_ > 0) {
      bias_tool_ = tare_sum_ / static_cast<double>(tare_n_);
      bias_valid_ = true;
      bias_us_ = now_us_;
      tare_stale_ = false;
      tare_running_ = false;
      event_ = Event::kTareDone;
    }
    return;
  }
  if (!bias_valid_ || running()) {
    return;  // expiry and staleness are judged out of an engagement only
  }
  if (now_us_ - bias_us_ > static_cast<std::uint64_t>(t.max_age_s) * 1000000U) {
    bias_valid_ = false;
    tare_stale_ = false;
    event_ = Event::kTareExpired;
    return;
  }
  const DeviceState& s = slave_.state;
  if (state_ == State::kIdle && fresh_state(slave_) && s.pose(2) > t.z_min_m && s.vel.head<3>().norm() < t.v_max_mps &&
      !tare_stale_ && tared_wrench().head<3>().norm() > t.drift_max_N) {
    tare_stale_ = true;  // kept until the next tare
    event_ = Event::kTareStale;
  }
}

void Core::debounce_clutch(std::uint64_t now_us) noexcept {
  // CONTROL_SPEC 8: the bit of the last valid master state must hold its new
  // value for clutch.debounce_ms before the box takes it (0: at once).
  const bool raw = (master_.state.buttons & kButtonClutch) != 0;
  if (raw == clutch_pressed_) {
    clutch_changing_ = false;
    return;
  }
  if (!clutch_changing_) {
    clutch_changing_ = true;
    clutch_since_us_ = now_us;
  }
  if (now_us - clutch_since_us_ >= static_cast<std::uint64_t>(params_.clutch.debounce_ms) * 1000U) {
    clutch_pressed_ = raw;
    clutch_changing_ = false;
  }
}

Vec4 Core::clutch_master_wrench() const noexcept {
  // CONTROL_SPEC 8: -B pdot_m plus the alignment yaw spring toward the yaw a
  // release waits for; no tau_c, no tau_nc.
  const Params::Gains& g = params_.gains;
  const Params::Engage& e = params_.engage;
  const Vec4& v = master_.state.vel;
  Vec4 w(-g.B_x * v(0), -g.B_y * v(1), -g.B_z * v(2), -g.B_a * v(3));
  w(3) += -e.K_align * wrap(master_.state.pose(3) - clutch_yaw_target_) - e.B_align * v(3);
  return w;
}

bool Core::step_clutch(double dt_s) noexcept {
  // CONTROL_SPEC 8 "Clutch", in ACTIVE: press -> CLUTCH (the law holds the
  // master); button released -> CLUTCH_WAIT until the master is still and its
  // yaw, mapped with the engage-time offset, is back on the held one; then the
  // law re-registers and the master's feedback returns over clutch.ramp_ms.
  const Params::Engage& e = params_.engage;
  switch (phase_) {
    case EngagePhase::kClutch:
      if (!clutch_pressed_) {
        phase_ = EngagePhase::kClutchWait;
        clutch_wait_s_ = 0.0;
      }
      return true;
    case EngagePhase::kClutchWait: {
      if (clutch_pressed_) {
        phase_ = EngagePhase::kClutch;
        return true;
      }
      clutch_wait_s_ += dt_s;
      const Vec4& v = master_.state.vel;
      const bool still = v.head<3>().norm() < e.v_engage_mps && std::abs(v(3)) < e.w_engage_radps;
      const bool aligned = std::abs(wrap(master_.state.pose(3) - clutch_yaw_target_)) < e.align_tol_rad;
      if (still && aligned) {
        law_.clutch_release(law_input());
        phase_ = EngagePhase::kNone;
        clutch_ramp_s_ = 0.0;
        return true;
      }
      if (clutch_wait_s_ * 1000.0 > static_cast<double>(e.align_timeout_ms)) {
        to_idle(Event::kAlignTimeout);
        return false;
      }
      return true;
    }
    case EngagePhase::kNone:
    case EngagePhase::kAlign:  // ENGAGE's phases never reach here
    case EngagePhase::kRamp:
    case EngagePhase::kAck:
      break;
  }
  if (clutch_pressed_) {
    const LawInput li = law_input();
    law_.clutch_press(li);
    // a~_m(held) - o_a0: the handle's yaw at the press, less the drift earlier
    // releases left within align_tol (none at the first clutch).
    clutch_yaw_target_ = li.p_m(3) + law_.yaw_offset() - yaw_offset0_;
    phase_ = EngagePhase::kClutch;
    clutch_wait_s_ = 0.0;
    return true;
  }
  if (clutch_ramp_s_ < 1.0) {
    clutch_ramp_s_ = std::min(1.0, clutch_ramp_s_ + dt_s * 1000.0 / static_cast<double>(params_.clutch.ramp_ms));
  }
  return true;
}

void Core::finish_outputs(double dt_s, Outputs& out) noexcept {
  const bool running = (state_ == State::kEngage || state_ == State::kActive);
  if (running) {
    // Finiteness, last, right before encoding.
    if (!all_finite(out.master.wrench)) {
      latch(FaultCode::kNonFinite, sub::kNanMasterOutput);
    } else if (!all_finite(out.slave.wrench)) {
      latch(FaultCode::kNonFinite, sub::kNanSlaveOutput);
    }
  }
  if (state_ == State::kEngage || state_ == State::kActive) {
    prev_master_cmd_ = out.master.wrench;
    prev_slave_cmd_ = out.slave.wrench;
  } else {
    // BOOT, IDLE, FAULT: zero wrench / HOLD, in the same cycle as the entry.
    out.master = DeviceCommand{};
    out.slave = DeviceCommand{};
    prev_master_cmd_ = Vec4::Zero();
    prev_slave_cmd_ = Vec4::Zero();
    trace_ = LawTrace{};
  }
  record_command(master_, out.master.enable, now_us_);
  record_command(slave_, out.slave.enable, now_us_);
  Status& st = out.status;
  st.state = state_;
  st.mode = mode_;
  st.phase = phase_;
  st.fault = fault_;
  st.fault_sub = fault_sub_;
  st.fault_cycle = fault_cycle_;
  st.event = event_;
  st.absent_mask = static_cast<std::uint8_t>((master_.alive ? 0U : node_bit(Node::kMaster)) |
                                             (slave_.alive ? 0U : node_bit(Node::kSlave)));
  st.limit_flags = limit_flags_;
  st.cycle = cycle_;
  st.dt_s = dt_s;
  st.missed_deadlines = missed_total_;
  st.master_age_us = master_.age_us;
  st.slave_age_us = slave_.age_us;
  st.e2e_bad_total = e2e_bad_total_;
  st.mode_change_ignored = mode_change_ignored_;
  st.ramp_s = (state_ == State::kActive) ? 1.0 : ((state_ == State::kEngage) ? ramp_s_ : 0.0);
  st.session = session_;
  st.console_seq = console_seq_;
  st.console_seq_valid = console_seq_valid_;
  st.master_enabled = master_.enabled;
  st.slave_enabled = slave_.enabled;
  st.master_limited = master_.limited;
  st.slave_limited = slave_.limited;
  st.chain_closed = slave_.state.chain_closed && slave_.alive;
  st.master_fresh = fresh_state(master_);
  st.slave_fresh = fresh_state(slave_);
  const auto age8 = [this](const NodeTrack& n) {
    const std::int32_t a = n.armed ? serial_diff(cycle_, n.echo_cycle) : 255;
    return static_cast<std::uint8_t>(a < 0 ? 0 : (a > 255 ? 255 : a));
  };
  st.master_echo_age = age8(master_);
  st.slave_echo_age = age8(slave_);
  st.foreign = within_hold(have_foreign_, foreign_us_, now_us_);
  st.foreign_id = foreign_id_;
  st.blocked_by = blocked_by_;
  st.tare_running = tare_running_;
  st.tare_valid = bias_valid_;
  st.profile = profile_;
  st.tare_stale = tare_stale_;
  st.tare_bias = bias_valid_ ? bias_tool_ : Vec4::Zero();
  out.trace = trace_;
}

Outputs Core::step(std::uint64_t now_us, const Inputs& in) noexcept {
  Outputs out;
  ++cycle_;
  limit_flags_ = 0;

  // dt: measured, clamped to [dt_min, dt_max] x period; a clamped dt is a missed deadline.
  const double nominal_s = static_cast<double>(params_.loop.period_us) * 1e-6;
  double dt_s = nominal_s;
  std::uint32_t missed = 0;
  if (have_prev_now_) {
    const double raw_s = now_us > prev_now_us_ ? static_cast<double>(now_us - prev_now_us_) * 1e-6 : 0.0;
    dt_s = std::clamp(raw_s, params_.loop.dt_min_factor * nominal_s, params_.loop.dt_max_factor * nominal_s);
    if (dt_s != raw_s) {
      // v2: the core counts the periods it missed from its own clock (a 50 ms
      // stall at 1 kHz is 49 missed deadlines), so LOOP_OVERRUN is judged
      // before the frames that queued up during the stall (CONTROL_SPEC 7).
      const double periods = std::floor(raw_s / nominal_s + 0.5);
      missed = raw_s > nominal_s ? static_cast<std::uint32_t>(std::clamp(periods - 1.0, 1.0, 1e6)) : 1U;
      limit_flags_ |= kLimitDtClamped;
    }
    // The loop counts the same missed ticks: take the larger, never the sum.
    missed = std::max(missed, in.loop_overruns - prev_loop_overruns_);  // unsigned: wraps correctly
  }
  have_prev_now_ = true;
  prev_now_us_ = now_us;
  prev_loop_overruns_ = in.loop_overruns;
  missed_total_ += missed;
  overruns_.push(missed);

  now_us_ = now_us;
  if (!have_prev_now_for_edges_) {
    // The box commands Enable = 0 from boot on: that is the first falling edge.
    master_.edge_us = now_us;
    slave_.edge_us = now_us;
    have_prev_now_for_edges_ = true;
  }
  ingest(master_, in.master, now_us, Node::kMaster);
  ingest(slave_, in.slave, now_us, Node::kSlave);
  update_alive(master_, now_us, params_.watchdog.master_timeout_ms);
  update_alive(slave_, now_us, params_.watchdog.slave_timeout_ms);
  master_.fresh = fresh_state(master_);
  slave_.fresh = fresh_state(slave_);
  debounce_clutch(now_us);
  judge_enable(master_, in.master, true, now_us);
  judge_enable(slave_, in.slave, false, now_us);
  if (in.foreign_frames > 0) {
    have_foreign_ = true;
    foreign_us_ = now_us;
    foreign_id_ = in.foreign_id;
  }
  for (std::size_t i = 0; i < kBusCount; ++i) {
    tx_fail_cycles_[i] = in.bus[i].tx_failed > 0 ? tx_fail_cycles_[i] + 1 : 0;
  }

  if (state_ == State::kBoot) {
    if (params_valid_) {
      enter(State::kIdle);
    } else {
      latch(FaultCode::kParamInvalid, load_error_);
    }
    // Requests in BOOT are not consumed; a request made before this boot
    // carries another Session and is refused from IDLE on (CONTROL_SPEC 7).
    finish_outputs(dt_s, out);
    return out;
  }

  if (state_ != State::kFault) {
    (void)check_global_faults(in);
  }
  if (state_ == State::kEngage || state_ == State::kActive) {
    std::uint16_t bus_sub = 0;
    if (!bus_ok(in, &bus_sub)) {
      latch(FaultCode::kBusError, bus_sub);
    } else {
      (void)check_motion_faults(dt_s);
    }
  }
  handle_request(in);
  step_tare(dt_s);
  if (running()) {
    // The deadman and the enabling chain are judged before the Enabled bit: a
    // node that drops its force because the operator let go (or the robot's
    // own safety controller stopped it) is IDLE, not a fault (CONTROL_SPEC 7).
    if (!master_.state.deadman || master_.stale_released) {
      to_idle(Event::kDeadmanReleased);
    } else if (!slave_.state.chain_closed || slave_.stale_released) {
      to_idle(Event::kEnablingChainOpen);
    } else if (master_.disabled_sub != 0) {
      latch(FaultCode::kMasterDisabled, master_.disabled_sub);
    } else if (slave_.disabled_sub != 0) {
      latch(FaultCode::kSlaveDisabled, slave_.disabled_sub);
    }
  }
  if (running()) {
    run_engage_active(dt_s, out);
  }
  if (state_ == State::kIdle) {
    const Event b = engage_guards(Mode::kT, in);
    blocked_by_ = (b == Event::kEngageAccepted) ? Event::kNone : b;
  } else {
    blocked_by_ = Event::kNone;
  }
  finish_outputs(dt_s, out);
  return out;
}

}  // namespace cutbox
