#include "plant/clay.h"

#include <algorithm>
#include <cmath>

namespace cutbox::plant {

Clay::Clay(const ClayParams& params) : params_(params) {
  sweep_ = params_.yaw_sweep > 0.0 && params_.blade_length_m > 0.0;
  sweep_dr_ = params_.blade_length_m / kSweepPoints;
  for (int i = 0; i < kSweepPoints; ++i) {
    sweep_r_[static_cast<std::size_t>(i)] = (i + 0.5) * sweep_dr_;
  }
}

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
  if (sweep_) {
    // The swept blade (see ClayParams::yaw_sweep): midpoint rule over r in [0, L],
    //   q_i = -(d / L) (c_lat_yield tanh(v_i / v_eps) + c_lat v_i),  v_i = vl - r_i w,
    //   fi = sum q_i dr,  mi = -sum r_i q_i dr  (summed in the order of i).
    // The 16 tanh are the cost of the whole model (a trial evaluates it ten
    // times per box cycle): their arguments first, then the calls, then the
    // sums, each value computed by the same operations as a single loop would.
    const double dr = sweep_dr_;
    const double neg_d_over_L = -(d / p.blade_length_m);
    std::array<double, kSweepPoints> v_r{};
    std::array<double, kSweepPoints> th{};
    for (std::size_t i = 0; i < v_r.size(); ++i) {
      v_r[i] = vl - sweep_r_[i] * w;
    }
    for (std::size_t i = 0; i < v_r.size(); ++i) {
      th[i] = v_r[i] / p.v_eps_mps;
    }
    for (double& t : th) {
      t = std::tanh(t);
    }
    double fi = 0.0;
    double mi = 0.0;
    for (std::size_t i = 0; i < v_r.size(); ++i) {
      const double q = neg_d_over_L * (p.c_lat_yield_N_per_m * th[i] + p.c_lat_Ns_per_m2 * v_r[i]);
      fi += q * dr;
      mi -= sweep_r_[i] * q * dr;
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
