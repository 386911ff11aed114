// Scripted human operator: a hand impedance that drags the master handle along
// a timed reference path, plus a deadman switch.
//
// Layers, kept apart so that later operators can replace one at a time:
// - geometry + timing: TimedPath (a polyline with a smooth speed profile;
//   LineReference and PolylineReference both build one). Later intent models
//   (pure pursuit on the perceived slave pose, perception delay) can query its
//   geometry by arc length (pose_at, tangent_at).
// - the hand/arm: a spring-damper on the handle toward the reference
//   (ScriptedOperator). Later arm models replace it.
// - OperatorModel: the interface the closed-loop harness drives. It is a
//   non-const step because later models carry state (delay lines, arm
//   dynamics); ScriptedOperator is stateless and forwards to hand_wrench().
//
// Determinism: everything is a pure function of t_s and the handle state.
// The only randomness is the tremor phase, drawn from an explicitly passed,
// seeded std::mt19937_64 (seed_tremor); without it the phases are fixed.
// No heap: TimedPath stores up to kMaxPathPoints points in std::array.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <random>

#include "cutbox/types.h"

namespace cutbox::plant {

inline constexpr std::size_t kMaxPathPoints = 256;

/// Default length of the smooth start and stop of a reference (s). 50 ms is a
/// brisk but human hand acceleration (about 1.5 m/s^2 peak at 5 cm/s).
inline constexpr double kDefaultRamp_s = 0.05;

struct OperatorParams {
  // Hand impedance (N/m, N/m, N/m, Nm/rad). A relaxed grip on a pen-like
  // handle: the hand's endpoint stiffness of a relaxed arm is a few hundred
  // N/m (hand stiffness ellipses, Mussa-Ivaldi, Hogan and Bizzi 1985) and
  // about 1 Nm/rad for the fingers' twist about the handle axis.
  Vec4 K_hand{300.0, 300.0, 300.0, 1.0};
  // Hand damping (Ns/m, Nms/rad): zeta ~ 0.7 on the 0.35 kg handle
  // (2 * 0.7 * sqrt(300 * 0.35) = 14.3 Ns/m) and ~0.5 in yaw
  // (2 * 0.5 * sqrt(1 * 0.0025) = 0.05 Nms/rad).
  Vec4 D_hand{15.0, 15.0, 15.0, 0.05};
  // Constant extra hand wrench in F_b (N, Nm), e.g. 3 N forward of feed-forward
  // push to overcome the clay's cutting force.
  Vec4 push{0.0, 0.0, 0.0, 0.0};
  // Physiological tremor: 8-12 Hz, a few tenths of a newton at the hand.
  // tremor_amp_N is the per-axis amplitude on x, y and z (no yaw tremor).
  double tremor_amp_N = 0.0;
  double tremor_hz = 9.0;
};

/// A straight line: pose(t) = [start.xyz + s(t) u(heading) + zeta(t) z_b, heading],
/// s ramping 0..length at speed with a smooth start and stop (kDefaultRamp_s).
/// dz_mps is a vertical rate applied while the reference travels (z moves in
/// proportion to s, so it ends at start.z + dz_mps * length / speed).
/// start's yaw is not used: the yaw is heading_rad.
struct LineReference {
  Vec4 start = Vec4::Zero();
  double heading_rad = 0.0;
  double speed_mps = 0.0;
  double length_m = 0.0;
  double t_start_s = 0.0;
  double dz_mps = 0.0;
};

/// A polyline through points (x, y, z in F_b) travelled at speed_mps of planar
/// arc length (z interpolated along each segment), smooth start and stop over
/// ramp_s. yaw = the heading of the current segment, unwrapped (continuous),
/// the first one on the branch nearest yaw_hint_rad; at each vertex the yaw
/// blends smoothly over +-yaw_blend_m of arc length (at most half of each
/// adjacent segment). Points closer than 1 um in the plane to the previous one
/// are skipped; count beyond kMaxPathPoints is clipped.
struct PolylineReference {
  std::array<Vec3, kMaxPathPoints> points{};
  std::size_t count = 0;
  double speed_mps = 0.05;
  double t_start_s = 0.0;
  double ramp_s = kDefaultRamp_s;
  double yaw_blend_m = 0.005;
  double yaw_hint_rad = 0.0;

  /// Appends a point; false (and unchanged) when full.
  bool push_back(const Vec3& p) noexcept {
    if (count >= kMaxPathPoints) {
      return false;
    }
    points[count++] = p;
    return true;
  }
};

/// A timed path: geometry by planar arc length s plus a speed profile s(t).
class TimedPath {
 public:
  /// A stationary path at the origin with yaw 0.
  TimedPath() noexcept;
  static TimedPath from_line(const LineReference& ref) noexcept;
  static TimedPath from_polyline(const PolylineReference& ref) noexcept;

  /// Reference pose / velocity at time t_s (before t_start: the first point at
  /// rest; after the end: the last point at rest).
  Vec4 pose(double t_s) const noexcept;
  Vec4 vel(double t_s) const noexcept;

  /// Geometry by arc length (clamped to [0, length]): the pose, and its
  /// derivative d pose / ds (planar part a unit vector, z slope, yaw rate
  /// per metre).
  Vec4 pose_at(double s_m) const noexcept;
  Vec4 tangent_at(double s_m) const noexcept;
  /// Arc length travelled at t_s, and d s / d t.
  double arc_length_at(double t_s, double* speed_mps) const noexcept;

  double length_m() const noexcept { return length_m_; }
  /// First time at which the reference is back at rest at its end.
  double end_time_s() const noexcept;
  std::size_t point_count() const noexcept { return n_; }

 private:
  void finish_geometry(double yaw_hint_rad) noexcept;
  void yaw_at(double s_m, std::size_t seg, double* yaw, double* dyaw_ds) const noexcept;
  std::size_t segment_of(double s_m) const noexcept;
  double blend_half_width(std::size_t vertex) const noexcept;

  std::array<Vec3, kMaxPathPoints> pts_{};
  std::array<double, kMaxPathPoints> s_cum_{};    // arc length at each point
  std::array<double, kMaxPathPoints> heading_{};  // heading of segment i (unwrapped)
  std::size_t n_ = 1;
  double length_m_ = 0.0;
  double speed_mps_ = 0.0;
  double t_start_s_ = 0.0;
  double ramp_s_ = 0.0;
  double yaw_blend_m_ = 0.0;
};

/// The interface the closed-loop harness drives (extension point for operators
/// with perception delay, pure-pursuit intent or arm dynamics). Call
/// step_hand_wrench once per plant step, with nondecreasing t_s.
class OperatorModel {
 public:
  virtual ~OperatorModel() = default;
  /// Wrench of the hand on the handle at t_s, given the handle pose and velocity.
  virtual Vec4 step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept = 0;
  virtual bool deadman(double t_s) const noexcept = 0;
  /// The master's other buttons at t_s (kButtonClutch: CONTROL_SPEC 8); none by default.
  virtual std::uint8_t buttons(double t_s) const noexcept {
    (void)t_s;
    return 0;
  }

 protected:
  OperatorModel() = default;
  OperatorModel(const OperatorModel&) = default;
  OperatorModel& operator=(const OperatorModel&) = default;
};

class ScriptedOperator final : public OperatorModel {
 public:
  ScriptedOperator(const OperatorParams& params, const LineReference& ref);
  ScriptedOperator(const OperatorParams& params, const PolylineReference& ref);
  ScriptedOperator(const OperatorParams& params, const TimedPath& path);

  Vec4 reference_pose(double t_s) const noexcept { return path_.pose(t_s); }
  Vec4 reference_vel(double t_s) const noexcept { return path_.vel(t_s); }

  /// K(p_ref - pm) + D(v_ref - vm) + push + tremor. The yaw error is not
  /// wrapped: the reference and the handle yaw are both continuous.
  Vec4 hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) const noexcept;
  /// The tremor term alone (N; yaw 0).
  Vec4 tremor(double t_s) const noexcept;

  /// Pressed from t = 0 (set_deadman_press moves that) until the release time.
  bool deadman(double t_s) const noexcept override;
  void set_deadman_release(double t_s) noexcept { release_t_s_ = t_s; }
  void set_deadman_press(double t_s) noexcept { press_t_s_ = t_s; }

  /// Draws the tremor phases of x, y, z from rng (portable: uses the raw
  /// 64-bit output, not a std distribution, whose algorithm is unspecified).
  void seed_tremor(std::mt19937_64& rng) noexcept;

  Vec4 step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept override {
    return hand_wrench(t_s, pm, vm);
  }

  const TimedPath& path() const noexcept { return path_; }
  const OperatorParams& params() const noexcept { return params_; }

 private:
  OperatorParams params_;
  TimedPath path_;
  Vec3 tremor_phase_rad_{0.0, 0.5 * kPi, 0.25 * kPi};
  double press_t_s_ = 0.0;
  double release_t_s_ = std::numeric_limits<double>::infinity();
};

}  // namespace cutbox::plant
