#include "plant/slave_robot.h"

#include <cmath>

namespace cutbox::plant {

SlaveRobot::SlaveRobot(const SlaveParams& params) : params_(params) {}

void SlaveRobot::reset(const Vec4& pose) {
  pose_ = pose;
  vel_.setZero();
  hold_pose_ = pose;
  applied_.setZero();
  holding_ = true;
  on_floor_ = pose(2) <= params_.z_floor_m;
}

void SlaveRobot::step(double dt_s, const Vec4& tau_cmd, bool enable, const Vec4& tau_ext) noexcept {
  if (enable) {
    holding_ = false;
    applied_ = all_finite(tau_cmd) ? tau_cmd : Vec4::Zero();
  } else {
    if (!holding_) {
      hold_pose_ = pose_;  // latched at the cycle HOLD began
      holding_ = true;
    }
    // Yaw is continuous on both sides, so the error needs no wrap.
    applied_ = params_.hold_K.cwiseProduct(hold_pose_ - pose_) - params_.hold_D.cwiseProduct(vel_);
  }
  if (!(dt_s > 0.0) || !std::isfinite(dt_s)) {
    return;
  }
  // (2) with constant diagonal M (C = 0) plus viscous friction.
  const Vec4 acc = (applied_ + tau_ext - params_.damping.cwiseProduct(vel_)).cwiseQuotient(params_.mass);
  vel_ += acc * dt_s;
  pose_ += vel_ * dt_s;
  // Rigid, inelastic table stop.
  on_floor_ = false;
  if (pose_(2) <= params_.z_floor_m) {
    pose_(2) = params_.z_floor_m;
    if (vel_(2) < 0.0) {
      vel_(2) = 0.0;
    }
    on_floor_ = true;
  }
}

Vec4 sensed_wrench(const ForceSensorParams& sensor, const Vec4& wrench, double yaw, double t_s) noexcept {
  if (sensor.ideal()) {
    return wrench;
  }
  const Vec4 b = sensor.bias_tool + t_s * sensor.drift_tool_per_s;
  const Vec3 xy = b(0) * u_dir(yaw) + b(1) * l_dir(yaw);
  return wrench + Vec4(xy(0), xy(1), b(2), b(3));
}

}  // namespace cutbox::plant
