#include "cutbox/limits.h"

#include <algorithm>
#include <cmath>

#include "cutbox/core_io.h"

namespace cutbox {

bool exceeds(const Vec4& raw, const NormLimits& lim, double factor, int* which) noexcept {
  if (raw.head<3>().norm() > factor * lim.force_N) {
    *which = 1;
    return true;
  }
  if (std::abs(raw(3)) > factor * lim.torque_Nm) {
    *which = 2;
    return true;
  }
  return false;
}

namespace {

/// Largest beta in [0, 1] with |c + beta n| <= limit, given |c| <= limit.
double keep_fraction(const Vec3& c, const Vec3& n, double limit) noexcept {
  if ((c + n).norm() <= limit) {
    return 1.0;
  }
  const double qa = n.squaredNorm();
  const double qb = 2.0 * c.dot(n);
  const double qc = c.squaredNorm() - limit * limit;  // <= 0
  if (qa <= 0.0) {
    return 1.0;
  }
  const double disc = std::max(0.0, qb * qb - 4.0 * qa * qc);
  return std::clamp((-qb + std::sqrt(disc)) / (2.0 * qa), 0.0, 1.0);
}

}  // namespace

Vec4 saturate_master(const Vec4& tau_c, const Vec4& tau_nc, const NormLimits& lim, std::uint16_t* flags) noexcept {
  Vec4 out;
  const Vec3 f_c = tau_c.head<3>();
  const Vec3 f_nc = tau_nc.head<3>();
  const double f_c_norm = f_c.norm();
  if (f_c_norm > lim.force_N) {
    out.head<3>() = f_c * (lim.force_N / f_c_norm);
    *flags |= kLimitMasterForceSat | kLimitMasterWallReduced;
  } else {
    const double beta = keep_fraction(f_c, f_nc, lim.force_N);
    if (beta < 1.0) {
      *flags |= kLimitMasterForceSat;
    }
    out.head<3>() = f_c + beta * f_nc;
  }
  const double m_c = tau_c(3);
  const double m_nc = tau_nc(3);
  if (std::abs(m_c) > lim.torque_Nm) {
    out(3) = std::copysign(lim.torque_Nm, m_c);
    *flags |= kLimitMasterTorqueSat | kLimitMasterWallReduced;
  } else {
    const double m = m_c + m_nc;
    out(3) = std::clamp(m, -lim.torque_Nm, lim.torque_Nm);
    if (out(3) != m) {
      *flags |= kLimitMasterTorqueSat;
    }
  }
  return out;
}

Vec4 saturate_slave(const Vec4& tau, const NormLimits& lim, std::uint16_t* flags) noexcept {
  Vec4 out = tau;
  const double f = tau.head<3>().norm();
  if (f > lim.force_N) {
    out.head<3>() *= lim.force_N / f;
    *flags |= kLimitSlaveForceSat;
  }
  if (std::abs(tau(3)) > lim.torque_Nm) {
    out(3) = std::copysign(lim.torque_Nm, tau(3));
    *flags |= kLimitSlaveTorqueSat;
  }
  return out;
}

Vec4 rate_limit(const Vec4& prev, const Vec4& target, const RateLimits& rate, double dt_s, bool* limited) noexcept {
  const Vec4 delta = target - prev;
  const Vec4 max_step(rate.force_Nps * dt_s, rate.force_Nps * dt_s, rate.force_Nps * dt_s, rate.torque_Nmps * dt_s);
  double scale = 1.0;
  for (int i = 0; i < 4; ++i) {
    const double mag = std::abs(delta(i));
    if (mag > max_step(i)) {
      scale = std::min(scale, max_step(i) / mag);
    }
  }
  *limited = scale < 1.0;
  return prev + scale * delta;
}

}  // namespace cutbox
