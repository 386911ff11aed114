#include "cutbox/law.h"

#include <algorithm>
#include <cmath>

namespace cutbox {
namespace {

Vec4 diag4(double x, double y, double z, double a) noexcept { return Vec4(x, y, z, a); }

/// Rotation whose columns are the slave tool axes [u_s, l(a_s), z_b].
Mat3 tool_axes(double a_s) noexcept {
  Mat3 r;
  r.col(0) = u_dir(a_s);
  r.col(1) = l_dir(a_s);
  r.col(2) = z_b();
  return r;
}

/// K' e with the x/y gains applied along u_s / l(a_s) (CONTROL_SPEC 3, U):
/// K' = R diag(k) R^T on the translation block, yaw unchanged.
Vec4 apply_tool_gain(const Vec4& gain, const Mat3& r, const Vec4& v) noexcept {
  const Vec3 local = r.transpose() * v.head<3>();
  const Vec3 scaled = gain.head<3>().cwiseProduct(local);
  return make_vec4(r * scaled, gain(3) * v(3));
}

}  // namespace

Vec4 registration_offset(const Vec4& p_m, const Vec4& p_s) noexcept {
  return pose_error(p_s, p_m);  // p_s - p_m, yaw wrapped
}

void Law::reset(Mode mode, const LawInput& in, const Vec4& offset, const Scales& scales) noexcept {
  mode_ = mode;
  scales_ = scales;
  offset_ = offset;
  t_m0_ = in.p_m.head<3>();
  t_lm_ = in.p_m.head<3>();
  t_ls_ = in.p_s.head<3>();
  prev_t_m_ = in.p_m.head<3>();
  prev_t_s_ = in.p_s.head<3>();
  d_tot_ = 0.0;
  a_md_ = in.p_m(3);
  a_sd_ = in.p_s(3);
  clutched_ = false;
  held_p_m_ = in.p_m;
}

void Law::clutch_press(const LawInput& in) noexcept {
  if (clutched_ || mode_ == Mode::kNone) {
    return;
  }
  clutched_ = true;
  held_p_m_ = in.p_m;
  const Vec3 t_m = in.p_m.head<3>();
  // t~_m(held) := t_s in the plane, t~_mz kept: with sigma's origin at the held
  // translation the scaled term vanishes while clutched, and o_t carries it.
  // The height is kept, not set to t_sz as CONTROL_SPEC 8 writes, because a
  // vertical contact force is elastic: with the desired height at the slave's
  // own, the clay's normal force lifted the blade 5.3 mm out of an 8 mm cut
  // during each clutch (K_z against k_normal) and the cut after it stayed that
  // much shallower. Kept, the slave holds its depth and the desired pose does
  // not step in z; in the plane the cutting force is viscous, so dropping the
  // lead there stops the cut without moving the blade (docs/core.md).
  const double z_held = scaled_master_translation(t_m)(2);
  t_m0_ = t_m;
  offset_.head<3>() = in.p_s.head<3>() - t_m;
  offset_(2) = z_held - t_m(2);
  d_tot_ = 0.0;  // U, C: the slave holds where it is (T does not use it)
  // Whether the core presses before or after this cycle's step(), the travel up
  // to now is taken: the slave plane point follows the slave's last forward
  // step, and neither displacement is counted again into d_tot.
  const Vec3 t_s = in.p_s.head<3>();
  const Vec3 u_s = u_dir(in.p_s(3));
  t_ls_ += (t_s - prev_t_s_).dot(u_s) * u_s;
  prev_t_s_ = t_s;
  prev_t_m_ = t_m;
}

void Law::clutch_release(const LawInput& in) noexcept {
  if (!clutched_) {
    return;
  }
  clutched_ = false;
  const Vec3 t_m = in.p_m.head<3>();
  const Vec3 held_tilde = scaled_master_translation(held_p_m_.head<3>());  // = t_s at the press
  const double held_a_tilde = held_p_m_(3) + offset_(3);
  t_m0_ = t_m;
  offset_.head<3>() = held_tilde - t_m;
  offset_(3) = held_a_tilde - in.p_m(3);  // both continuous: no wrap
  t_lm_ = t_m;                            // U: the master plane restarts under the hand
  a_md_ += in.p_m(3) - held_p_m_(3);      // C: da continues
  prev_t_m_ = t_m;                        // the hand's travel during the clutch is no displacement
}

LawOutput Law::step(const LawInput& in, const Params& p) noexcept {
  if (!clutched_) {
    return step_mode(in, p);
  }
  LawInput held = in;  // the master held at the press, its velocity zero
  held.p_m = held_p_m_;
  held.v_m = Vec4::Zero();
  return step_mode(held, p);
}

LawOutput Law::step_mode(const LawInput& in, const Params& p) noexcept {
  switch (mode_) {
    case Mode::kNone:
      return LawOutput{};
    case Mode::kT:
      return step_t(in, p);
    case Mode::kU:
      return step_uc(in, p, false);
    case Mode::kC:
      return step_uc(in, p, true);
  }
  return LawOutput{};
}

Vec3 Law::scaled_master_translation(const Vec3& t_m) const noexcept {
  // At sigma = 1 the scaled term is zero and this is t_m + o_t of section 2; the
  // term is skipped so that not even the sign of a zero sum differs.
  Vec3 t = t_m + offset_.head<3>();
  if (scales_.sigma != 1.0) {
    t += (scales_.sigma - 1.0) * (t_m - t_m0_);
  }
  return t;
}

// (3), (4) with CONTROL_SPEC 8's scales: p_sd = p~_m (translation scaled by
// sigma about t_m0), pdot_sd = [sigma tdot_m, adot_m], tau_s = K e + D (pdot_sd -
// pdot_s), tau_m = phi tau_e - B pdot_m.
LawOutput Law::step_t(const LawInput& in, const Params& p) const noexcept {
  const Vec4 k = diag4(p.gains.K_x, p.gains.K_y, p.gains.K_z, p.gains.K_a);
  const Vec4 d = diag4(p.gains.D_x, p.gains.D_y, p.gains.D_z, p.gains.D_a);
  const Vec4 b = diag4(p.gains.B_x, p.gains.B_y, p.gains.B_z, p.gains.B_a);
  LawOutput out;
  out.p_sd = make_vec4(scaled_master_translation(in.p_m.head<3>()), in.p_m(3) + offset_(3));
  out.pdot_sd = make_vec4(scales_.sigma * in.v_m.head<3>(), in.v_m(3));
  out.tau_s = k.cwiseProduct(pose_error(out.p_sd, in.p_s)) + d.cwiseProduct(out.pdot_sd - in.v_s);
  out.tau_c = Vec4::Zero();
  const Vec4 damping = b.cwiseProduct(in.v_m);
  out.tau_nc = scales_.phi * in.tau_e - damping;  // S_x = I
  out.tau_m = out.tau_c + out.tau_nc;
  out.tau_m_unscaled = out.tau_c + (in.tau_e - damping);
  return out;
}

// (5)-(9) for U; (10)-(12) added for C.
LawOutput Law::step_uc(const LawInput& in, const Params& p, bool car_like) noexcept {
  const Vec4 k = diag4(p.gains.K_x, p.gains.K_y, p.gains.K_z, p.gains.K_a);
  const Vec4 d = diag4(p.gains.D_x, p.gains.D_y, p.gains.D_z, p.gains.D_a);
  const Vec4 b = diag4(p.gains.B_x, p.gains.B_y, p.gains.B_z, p.gains.B_a);

  const Vec3 t_m = in.p_m.head<3>();
  const Vec3 t_s = in.p_s.head<3>();
  const Vec3 tdot_m = in.v_m.head<3>();
  const Vec3 tdot_s = in.v_s.head<3>();
  const double a_m = in.p_m(3);
  const double a_s = in.p_s(3);
  const Vec3 x_m = u_dir(a_m);
  const Vec3 n_lm = l_dir(a_m);
  const Vec3 u_s = u_dir(a_s);
  const Vec3 n_ls = l_dir(a_s);
  const Vec3 dt_m = t_m - prev_t_m_;  // per-cycle displacements
  const Vec3 dt_s = t_s - prev_t_s_;
  prev_t_m_ = t_m;
  prev_t_s_ = t_s;

  // The master plane point follows forward/backward travel only.
  const double fwd_m = dt_m.dot(x_m);
  t_lm_ += fwd_m * x_m;
  const double d_lm = (t_m - t_lm_).dot(n_lm);
  const Vec3 tau_lm = -p.unicycle.K_lm * d_lm * n_lm - p.unicycle.B_lm * tdot_m.dot(n_lm) * n_lm;  // (5)

  // Every master motion that enters a slave quantity is scaled by sigma
  // (CONTROL_SPEC 8); the master plane above uses the master's own.
  const double sigma = scales_.sigma;
  d_tot_ += sigma * fwd_m - dt_s.dot(u_s);  // (7) travel debt

  Vec3 t_sd = Vec3(t_s(0), t_s(1), 0.0) + d_tot_ * u_s;  // (6)
  t_sd(2) = scaled_master_translation(t_m)(2);

  double a_sd = 0.0;
  double adot_sd = 0.0;
  if (car_like) {
    // (10)-(12): the operator steers the curvature; the pivot follows the
    // rotation that forward travel produced, so no rotation without travel.
    const double da = a_m - a_md_;  // both continuous: no wrap
    const double kappa = std::min(std::pow(std::abs(da), p.carlike.curv_n) / p.carlike.curv_k, 1.0 / p.carlike.R_min_m);
    const double v_f = sigma * tdot_m.dot(x_m);
    adot_sd = sgn(da) * std::abs(v_f) * kappa;  // (11)
    const double step_a = sgn(da) * sigma * std::abs(fwd_m) * kappa;
    a_md_ += step_a;  // (12)
    a_sd_ += step_a;
    a_sd = a_sd_;
  } else {
    a_sd = a_m + offset_(3);
    adot_sd = in.v_m(3);
  }

  LawOutput out;
  out.p_sd = make_vec4(t_sd, a_sd);
  out.pdot_sd = make_vec4(sigma * tdot_m.dot(x_m) * u_s + sigma * tdot_m(2) * z_b(), adot_sd);

  // The slave plane point follows the slave's own forward travel.
  t_ls_ += dt_s.dot(u_s) * u_s;
  const double d_ls = (t_s - t_ls_).dot(n_ls);
  const Vec3 tau_ls = -p.unicycle.K_ls * d_ls * n_ls - p.unicycle.B_ls * tdot_s.dot(n_ls) * n_ls;  // (9)

  const Mat3 r = tool_axes(a_s);
  out.tau_s = apply_tool_gain(k, r, pose_error(out.p_sd, in.p_s)) + apply_tool_gain(d, r, out.pdot_sd - in.v_s) +
              make_vec4(tau_ls, 0.0);  // (8)

  out.tau_c = make_vec4(tau_lm, 0.0);
  if (car_like) {
    out.tau_c(3) = p.carlike.K_zm * (a_md_ - a_m) - p.carlike.B_zm * in.v_m(3);
  }

  // map(tau_e): the slave wrench re-expressed on the master's tool axes, fed
  // back phi times (CONTROL_SPEC 8), before S_x.
  const Vec3 f_e = in.tau_e.head<3>();
  const Vec3 f_map = f_e.dot(u_s) * x_m + f_e.dot(n_ls) * n_lm + f_e(2) * z_b();
  const Vec4 mapped = make_vec4(f_map, in.tau_e(3));
  const Vec4 damping = b.cwiseProduct(in.v_m);
  // S_x: remove the component along n_lm (and, in C, the yaw torque).
  const auto s_x = [&](Vec4 nc) {
    nc.head<3>() -= nc.head<3>().dot(n_lm) * n_lm;
    if (car_like) {
      nc(3) = 0.0;
    }
    return nc;
  };
  out.tau_nc = s_x(scales_.phi * mapped - damping);
  out.tau_m = out.tau_c + out.tau_nc;  // (4)
  out.tau_m_unscaled = scales_.phi == 1.0 ? out.tau_m : out.tau_c + s_x(mapped - damping);
  out.d_tot = d_tot_;
  out.pivot = car_like ? a_md_ : 0.0;
  return out;
}

}  // namespace cutbox
