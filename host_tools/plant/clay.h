// Modelling-clay slab model: the wrench the clay applies ON the blade.
//
// Geometry (paper III-A): a 25 x 17 x 1.5 cm slab; F_b's origin is the centre
// of its top surface, z_b up, so the clay occupies |x| <= size_x/2,
// |y| <= size_y/2, -thickness <= z <= 0. The blade is a point at its tip with
// the cutting direction u(a) and the lateral direction l(a) of CONTROL_SPEC 1.
//
// Model (stateless, evaluated per step, noexcept, no allocation), with the
// embedded depth d = min(-z_tip, thickness) inside the footprint, 0 otherwise:
//   normal   f_n = max(0, k_normal d - c_normal vz)            along +z_b
//   forward  f_u = -d (c_fwd tanh(vu / v_eps) + b_fwd vu)       along u(a)
//   lateral  f_l = -d (c_lat_yield tanh(vl / v_eps) + c_lat vl) along l(a)
//   yaw      m   = -d (m_yaw_yield tanh(w / w_eps) + c_yaw w)
// with vu = v.u(a), vl = v.l(a), vz, w = yaw rate. Every term grows with
// depth and vanishes at the surface, so the wrench is continuous on entry
// (except the small damping term of the normal, which is unilateral).
// The normal is unilateral (the clay pushes, never pulls).
//
// What it leaves out, deliberately, in this first version: plastic memory of
// the slit (a stateless model cannot know where the blade has cut; cutting
// back along an existing slit is resisted as fresh clay), an elastic lateral
// spring (it needs that memory: where was the blade when it stopped), the
// lateral force produced by yawing about the tip, and edge effects at the
// slab's sides (the wrench drops to zero when the tip leaves the footprint).
//
// Numerics: the tanh-smoothed Coulomb terms act as a damping of
// d c / v_eps around zero speed. That, not the stiffness, bounds the explicit
// step: with a mass m on the blade, dt < 2 m / max_damping_Ns_per_m(). For the
// defaults at full depth that is 9.3e3 Ns/m, so dt < 4.3e-4 s on the 2 kg
// slave: integrate the plant at 1e-4 s (10 sub-steps per 1 ms box cycle).
#pragma once

#include <array>

#include "cutbox/types.h"

namespace cutbox::plant {

// Exposed blade length behind the tip used to derive the yaw defaults (m).
// A #11/#15 scalpel blade cutting 5-15 mm deep has about 20 mm of edge in clay.
inline constexpr double kBladeLengthInClay_m = 0.02;

struct ClayParams {
  // Slab of the paper's experiment (III-A): 25 x 17 x 1.5 cm.
  double size_x_m = 0.25;
  double size_y_m = 0.17;
  double thickness_m = 0.015;

  // Normal: indentation of the blade's lower edge lumped as a spring.
  // 300 N/m -> 3 N at 10 mm, below the forward cutting force: clay is plastic,
  // so what pushes back at constant depth is only the elastic rim around the
  // lower edge and the wedge of an inclined blade. With the law's
  // K_z = 150 N/m, 10 mm of depth needs the handle 20 mm lower than the blade:
  // depth is controllable by hand pressure, as in the experiment.
  double k_normal_N_per_m = 300.0;
  // Normal damping while embedded (Ns/m): 20 Ns/m adds 0.2 N at 1 cm/s plunge;
  // with the law's D_z = 24 and the robot's 5 Ns/m, 49 Ns/m against the
  // critical 2 sqrt((K_z + k_normal) m) = 60 Ns/m: zeta 0.8, no bouncing.
  double c_normal_Ns_per_m = 20.0;

  // Forward cutting resistance per metre of depth (N/m), Coulomb-like: a
  // cutting force ~ specific cutting resistance x depth. 500 N/m gives 2.5 N
  // at 5 mm and 5 N at 10 mm (the 2-8 N of a scalpel in modelling clay at
  // 5-10 mm), nearly independent of speed as plastic cutting is.
  double c_fwd_N_per_m = 500.0;
  // Rate dependence of the forward force (Ns/m^2): clay is viscoplastic.
  // 2000 Ns/m^2 adds 1 N at 10 mm and 5 cm/s (20 % of the cutting force).
  double b_fwd_Ns_per_m2 = 2000.0;

  // Lateral: the blade's flat has to plough clay aside over an area
  // depth x blade length, a bearing-type flow, not a parting of the material.
  // Viscous part (Ns/m^2): 120000 -> 60 N at 10 mm and 5 cm/s, ten times the
  // forward force at the same speed and depth (6 N): an order of magnitude.
  double c_lat_Ns_per_m2 = 120000.0;
  // Yield part (N/m), smoothed like the forward term: ploughing never costs
  // less than parting, so 2 x c_fwd: the lateral force exceeds the forward one
  // at every speed (2.5x at 1 mm/s, 3x at 5 mm/s, 11x at 5 cm/s, at 10 mm).
  double c_lat_yield_N_per_m = 1000.0;

  // Yaw while embedded: yawing about the tip sweeps the blade sideways at
  // r w over r in [0, L]: torque = int (c_lat d / L) (r w) r dr
  // = c_lat d L^2 / 3 w, so c_yaw = c_lat L^2 / 3 = 16 Nms/(rad m) for
  // L = 20 mm (0.16 Nms/rad at 10 mm).
  double c_yaw_Nms_per_rad_m = 120000.0 * kBladeLengthInClay_m * kBladeLengthInClay_m / 3.0;
  // Yield part: int (c_lat_yield d / L) r dr = c_lat_yield d L / 2
  // -> 10 Nm/m (0.1 Nm at 10 mm).
  double m_yaw_yield_Nm_per_m = 1000.0 * kBladeLengthInClay_m / 2.0;

  // Smoothing speed of the Coulomb-like terms (m/s): below 2 mm/s the force
  // fades linearly to zero, so the model never chatters at rest.
  double v_eps_mps = 0.002;
  // Smoothing yaw rate: the speed v_eps at the blade's mid-length L/2.
  double w_eps_radps = 0.002 / (kBladeLengthInClay_m / 2.0);

  // Swept blade (docs/trial.md). The lumped terms above treat the lateral force and
  // the yaw torque apart, as if the whole blade moved sideways at the tip's
  // speed, and yaw made no net force. They are the two limits of one lateral
  // pressure spread over the blade's length L behind the tip,
  //   q(r) = -(d / L) (c_lat_yield tanh(v_l(r) / v_eps) + c_lat v_l(r)),
  //   v_l(r) = v.l(a) - r w  (the blade's point r behind the tip, yawing at w),
  // whose resultant is f_l = int_0^L q dr and whose torque about the tip is
  // m = -int_0^L r q dr: for pure translation f_l is the lumped lateral term,
  // for pure yaw m is the lumped yaw term, but a yaw in place also pushes the
  // clay sideways with a net force (c_lat d L w / 2 in the viscous part) that
  // the lumped model drops. yaw_sweep in [0, 1] blends from the lumped terms (0,
  // the default: the model as first written) to the integrated ones (1),
  // integrated with a 16-point midpoint rule over blade_length_m.
  double yaw_sweep = 0.0;
  double blade_length_m = kBladeLengthInClay_m;
};

class Clay {
 public:
  explicit Clay(const ClayParams& params = {});

  /// Embedded depth of the tip (m): min(-z, thickness) when the tip is below
  /// the top surface and inside the footprint (edges included), else 0.
  double depth(const Vec4& blade_pose) const noexcept;
  /// depth(blade_pose) > 0.
  bool in_contact(const Vec4& blade_pose) const noexcept;
  /// Wrench ON the blade in F_b (N, Nm): see the model above. Zero outside
  /// the slab or above the surface.
  Vec4 wrench(const Vec4& blade_pose, const Vec4& blade_vel) const noexcept;

  /// Largest slope d|f|/dv of any translational term at full depth (Ns/m):
  /// the step-size bound is dt < 2 m / this (explicit contact).
  double max_damping_Ns_per_m() const noexcept;
  /// Same for the yaw torque (Nms/rad): dt < 2 I / this.
  double max_yaw_damping_Nms_per_rad() const noexcept;

  const ClayParams& params() const noexcept { return params_; }

  /// Points of the swept blade's midpoint rule (ClayParams::yaw_sweep).
  static constexpr int kSweepPoints = 16;

 private:
  ClayParams params_;
  // Of params_, computed once (the same operations wrench() did per call).
  bool sweep_ = false;                          ///< yaw_sweep > 0 and blade_length_m > 0
  double sweep_dr_ = 0.0;                       ///< blade_length_m / kSweepPoints
  std::array<double, kSweepPoints> sweep_r_{};  ///< (i + 0.5) dr
};

}  // namespace cutbox::plant
