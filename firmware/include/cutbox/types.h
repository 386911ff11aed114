// Fixed-size value types and the frame conventions of CONTROL_SPEC.md section 1.
//
// Every pose, velocity and wrench is a 4-vector [x, y, z, a] in the base frame
// F_b (metres / radians; newtons / newton-metres). No dynamic Eigen type is
// ever used in firmware: all of these live on the stack or in static storage.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>

namespace cutbox {

using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec3 = Eigen::Matrix<double, 3, 1>;
using Mat3 = Eigen::Matrix<double, 3, 3>;

inline constexpr double kPi = 3.14159265358979323846;

/// Cutting direction of a tool with yaw a: u(a) = [cos a, sin a, 0].
inline Vec3 u_dir(double a) noexcept { return Vec3(std::cos(a), std::sin(a), 0.0); }

/// Lateral direction l(a) = z_b x u(a) = [-sin a, cos a, 0].
inline Vec3 l_dir(double a) noexcept { return Vec3(-std::sin(a), std::cos(a), 0.0); }

/// The plane normal z_b.
inline Vec3 z_b() noexcept { return Vec3(0.0, 0.0, 1.0); }

/// Maps an angle to (-pi, pi]. Used only where an absolute yaw error between two
/// different devices enters a law (CONTROL_SPEC 1).
inline double wrap(double a) noexcept {
  if (a > -kPi && a <= kPi) {
    return a;  // what remainder() returns for it, exactly (|a / 2 pi| <= 1/2 rounds to 0), without the call
  }
  double r = std::remainder(a, 2.0 * kPi);  // in [-pi, pi]
  if (r <= -kPi) {
    r += 2.0 * kPi;
  }
  return r;
}

inline Vec3 trans(const Vec4& p) noexcept { return p.head<3>(); }

inline Vec4 make_vec4(const Vec3& t, double a) noexcept {
  // Element by element: Eigen's comma initializer goes through blocks of
  // run-time size (a loop per call), this is four moves.
  return Vec4(t(0), t(1), t(2), a);
}

/// e(p_d, p) = p_d - p with the yaw part wrapped (CONTROL_SPEC 3).
inline Vec4 pose_error(const Vec4& p_d, const Vec4& p) noexcept {
  Vec4 e = p_d - p;
  e(3) = wrap(e(3));
  return e;
}

inline bool all_finite(const Vec4& v) noexcept {
  return std::isfinite(v(0)) && std::isfinite(v(1)) && std::isfinite(v(2)) && std::isfinite(v(3));
}

/// Sign with sgn(0) = 0 (never divides).
inline double sgn(double x) noexcept { return (x > 0.0) ? 1.0 : ((x < 0.0) ? -1.0 : 0.0); }

}  // namespace cutbox
