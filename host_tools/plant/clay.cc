#include "plant/clay.h"

#include <algorithm>
#include <cmath>

namespace cutbox::plant {

Clay::Clay(const ClayParams& params) : params_(params) {}

double Clay::depth(const Vec4& blade_pose) const noexcept {
  const bool inside =
      std::abs(blade_pose(0)) <= 0.5 * params_.size_x_m && std::abs(blade_pose(1)) <= 0.5 * params_.size_y_m;
  if (!inside || !(blade_pose(2) < 0.0)) {
    return 0.0;  // also 0 for a NaN pose: no contact is the safe answer
  }
  return std::min(-blade_pose(2), params_.thickness_m);
}

bool Clay::in_contact(const Vec4& blade_pose) const noexcept { return depth(blade_pose) > 0.0; }

Vec4 Clay::wrench(const Vec4& blade_pose, const Vec4& blade_vel) const noexcept {
  const double d = depth(blade_pose);
  if (!(d > 0.0)) {
    return Vec4::Zero();
  }
  const ClayParams& p = params_;
  const Vec3 u = u_dir(blade_pose(3));
  const Vec3 l = l_dir(blade_pose(3));
  const Vec3 v = trans(blade_vel);
  const double vu = v.dot(u);
  const double vl = v.dot(l);
  const double vz = blade_vel(2);
  const double w = blade_vel(3);

  const double f_n = std::max(0.0, p.k_normal_N_per_m * d - p.c_normal_Ns_per_m * vz);
  const double f_u = -d * (p.c_fwd_N_per_m * std::tanh(vu / p.v_eps_mps) + p.b_fwd_Ns_per_m2 * vu);
  const double f_l = -d * (p.c_lat_yield_N_per_m * std::tanh(vl / p.v_eps_mps) + p.c_lat_Ns_per_m2 * vl);
  const double m = -d * (p.m_yaw_yield_Nm_per_m * std::tanh(w / p.w_eps_radps) + p.c_yaw_Nms_per_rad_m * w);

  double f_lat = f_l;
  double m_yaw = m;
  if (p.yaw_sweep > 0.0 && p.blade_length_m > 0.0) {
    // The swept blade (see ClayParams::yaw_sweep): midpoint rule over r in [0, L].
    constexpr int kN = 16;
    const double L = p.blade_length_m;
    const double dr = L / kN;
    double fi = 0.0;
    double mi = 0.0;
    for (int i = 0; i < kN; ++i) {
      const double r = (i + 0.5) * dr;
      const double v_r = vl - r * w;
      const double q = -(d / L) * (p.c_lat_yield_N_per_m * std::tanh(v_r / p.v_eps_mps) + p.c_lat_Ns_per_m2 * v_r);
      fi += q * dr;
      mi -= r * q * dr;
    }
    f_lat = f_l + p.yaw_sweep * (fi - f_l);
    m_yaw = m + p.yaw_sweep * (mi - m);
  }
  const Vec3 f = f_u * u + f_lat * l + f_n * z_b();
  return make_vec4(f, m_yaw);
}

double Clay::max_damping_Ns_per_m() const noexcept {
  const ClayParams& p = params_;
  const double fwd = p.c_fwd_N_per_m / p.v_eps_mps + p.b_fwd_Ns_per_m2;
  const double lat = p.c_lat_yield_N_per_m / p.v_eps_mps + p.c_lat_Ns_per_m2;
  return std::max({p.thickness_m * fwd, p.thickness_m * lat, p.c_normal_Ns_per_m});
}

double Clay::max_yaw_damping_Nms_per_rad() const noexcept {
  const ClayParams& p = params_;
  return p.thickness_m * (p.m_yaw_yield_Nm_per_m / p.w_eps_radps + p.c_yaw_Nms_per_rad_m);
}

}  // namespace cutbox::plant
