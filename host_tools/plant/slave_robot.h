// Slave robot model: paper eq. (2), M pdd + C pd = tau_s + tau_e, for a
// torque-controlled, gravity-compensated Panda-class arm holding a scalpel,
// restricted to the 4 DoF of CONTROL_SPEC 1 (the robot keeps z_s = -z_b).
//
// Contract:
// - Pose, velocity and wrenches are [x, y, z, a] in F_b (m, rad; N, Nm); the
//   pose is the blade tip. Yaw is continuous (never wrapped).
// - M is diagonal and constant (C = 0), plus viscous friction.
// - enable = true: tau_cmd is applied (a non-finite command is rejected and
//   zero applied). enable = false is HOLD: the robot ignores tau_cmd and holds
//   the pose latched in the first step of HOLD (the step whose enable went
//   false, with the pose it started from) with its own stiff impedance
//   (hold_K, hold_D). After reset() the robot is in HOLD at the reset pose,
//   as a real robot is before the box has engaged.
// - tau_ext (environment, e.g. Clay::wrench) is always applied.
// - The table under the slab is a rigid, inelastic stop at z_floor_m: the tip
//   never goes below it and a downward velocity is zeroed on contact.
// - step() is noexcept, allocation free and deterministic; semi-implicit Euler.
#pragma once

#include "cutbox/types.h"

namespace cutbox::plant {

struct SlaveParams {
  // Apparent Cartesian inertia at the flange of a Panda in a mid-workspace
  // cutting posture (kg, kg, kg, kg m^2); a few kg is the usual figure for
  // the reflected inertia of a 7-DoF arm of this size.
  Vec4 mass{2.0, 2.0, 2.0, 0.02};
  // Viscous friction reflected at the flange (Ns/m, Nms/rad). Assumed: the
  // torque-controlled Panda compensates most joint friction; what remains is
  // of the order of a few Ns/m, well below the law's D (24-50 Ns/m).
  Vec4 damping{5.0, 5.0, 5.0, 0.05};
  // HOLD impedance (the robot's own position hold/brake). The brief proposed
  // 3000 N/m (Franka's default Cartesian impedance), but that deflects 3.3 mm
  // under 10 N; a position hold must stay within 0.5 mm under a 10 N push, so
  // K >= 20000 N/m. 40000 N/m (0.25 mm at 10 N) is the order of a
  // position-controlled 7-DoF arm whose gear elasticity dominates. Yaw:
  // 400 Nm/rad (1.25 mrad under 0.5 Nm).
  Vec4 hold_K{40000.0, 40000.0, 40000.0, 400.0};
  // Critical damping 2 sqrt(K m): 2 sqrt(40000 * 2) = 566 Ns/m,
  // 2 sqrt(400 * 0.02) = 5.66 Nms/rad; slightly below so the latch is
  // reached without creeping.
  Vec4 hold_D{560.0, 560.0, 560.0, 5.6};
  // Table under the slab: rigid stop. The slab's bottom is at -thickness =
  // -15 mm; 1 mm lower so that a blade cutting the full thickness reaches the
  // end of the clay before touching the stop.
  double z_floor_m = -0.016;
};

class SlaveRobot {
 public:
  explicit SlaveRobot(const SlaveParams& params = {});

  /// Places the tip at `pose` at rest, in HOLD latched at `pose`.
  void reset(const Vec4& pose);

  /// Advances by dt_s (> 0; a non-positive or non-finite dt only updates the
  /// HOLD latch). (2) M pdd = tau_s + tau_ext - damping .* pd, with
  /// tau_s = tau_cmd when enabled, the HOLD impedance otherwise.
  void step(double dt_s, const Vec4& tau_cmd, bool enable, const Vec4& tau_ext) noexcept;

  const Vec4& pose() const noexcept { return pose_; }
  const Vec4& vel() const noexcept { return vel_; }
  bool holding() const noexcept { return holding_; }
  /// The pose HOLD pulls toward (meaningful while holding()).
  const Vec4& hold_pose() const noexcept { return hold_pose_; }
  /// The robot's own wrench in the last step (tau_cmd or the HOLD wrench).
  const Vec4& applied_wrench() const noexcept { return applied_; }
  /// True when the last step ended on the table stop.
  bool on_floor() const noexcept { return on_floor_; }
  const SlaveParams& params() const noexcept { return params_; }

 private:
  SlaveParams params_;
  Vec4 pose_ = Vec4::Zero();
  Vec4 vel_ = Vec4::Zero();
  Vec4 hold_pose_ = Vec4::Zero();
  Vec4 applied_ = Vec4::Zero();
  bool holding_ = true;
  bool on_floor_ = false;
};

/// The slave's force sensing (a wrist sensor, or a force estimate from joint
/// torques): it reports the true wrench plus a bias fixed in the tool frame (x
/// along the blade u(a_s), y to its left l(a_s); z and the yaw torque as in
/// F_b) that drifts linearly with time, as strain gauges and current-based
/// estimates do with temperature. The defaults report the true wrench bit for
/// bit. CONTROL_SPEC 8's tare is what removes such a bias.
struct ForceSensorParams {
  Vec4 bias_tool = Vec4::Zero();         ///< [N, N, N, Nm] at t = 0
  Vec4 drift_tool_per_s = Vec4::Zero();  ///< [N/s, N/s, N/s, Nm/s]
  bool ideal() const noexcept { return bias_tool.isZero(0.0) && drift_tool_per_s.isZero(0.0); }
};

/// What the sensor reports at time t_s (s) for the true wrench `wrench` with the
/// tool at yaw `yaw`.
Vec4 sensed_wrench(const ForceSensorParams& sensor, const Vec4& wrench, double yaw, double t_s) noexcept;

}  // namespace cutbox::plant
