#include "sim/device_node.h"

#include <cstdint>
#include <cstring>

namespace cutbox::sim {
namespace {

/// a and b hold the same bits (not ==: NaN, and the sign of a zero).
bool same_bits(const Vec4& a, const Vec4& b) noexcept {
  for (Eigen::Index i = 0; i < 4; ++i) {
    std::uint64_t x = 0;
    std::uint64_t y = 0;
    std::memcpy(&x, &a(i), sizeof x);
    std::memcpy(&y, &b(i), sizeof y);
    if (x != y) {
      return false;
    }
  }
  return true;
}

}  // namespace

MasterNode::MasterNode(const NodeConfig& cfg, const plant::MasterParams& params, const plant::OperatorParams& op,
                       const plant::TimedPath& path, const Vec4& start_pose)
    : DeviceNode(NodeRole::kMaster, cfg), device_(params), scripted_(op, path), op_(&scripted_) {
  device_.reset(start_pose);
}

void MasterNode::integrate(double t_s, double h_s, const Vec4& wrench, bool apply) noexcept {
  const Vec4 hand = op_->step_hand_wrench(t_s - op_t0_s_, device_.pose(), device_.vel());
  device_.step(h_s, apply ? wrench : Vec4::Zero(), hand);
}

DeviceState MasterNode::sample_state(double t_s) const noexcept {
  DeviceState s;
  s.pose = device_.pose();
  s.vel = device_.vel();
  s.deadman = op_->deadman(t_s - op_t0_s_);
  s.buttons = op_->buttons(t_s - op_t0_s_);
  return s;
}

// ----------------------------------------------------------------- slave

SlaveNode::SlaveNode(const NodeConfig& cfg, const plant::SlaveParams& params, const plant::ClayParams& clay,
                     bool clay_enabled, const Vec4& start_pose)
    : DeviceNode(NodeRole::kSlave, cfg), robot_(params), clay_(clay), clay_enabled_(clay_enabled) {
  robot_.reset(start_pose);
}

Vec4 SlaveNode::environment_wrench() const noexcept {
  if (!clay_enabled_) {
    return Vec4::Zero();
  }
  const Vec4& pose = robot_.pose();
  const Vec4& vel = robot_.vel();
  // Bitwise (a NaN never compares equal, and -0.0 == 0.0 would give the sign
  // of the other's zero wrench terms): the same bits give the same wrench.
  if (!env_valid_ || !same_bits(pose, env_pose_) || !same_bits(vel, env_vel_)) {
    env_pose_ = pose;
    env_vel_ = vel;
    env_wrench_ = clay_.wrench(pose, vel);
    env_valid_ = true;
  }
  return env_wrench_;
}

void SlaveNode::integrate(double t_s, double h_s, const Vec4& wrench, bool apply) noexcept {
  (void)t_s;
  robot_.step(h_s, apply ? wrench : Vec4::Zero(), apply, environment_wrench());
}

DeviceState SlaveNode::sample_state(double t_s) const noexcept {
  DeviceState s;
  s.pose = robot_.pose();
  s.vel = robot_.vel();
  s.wrench = plant::sensed_wrench(sensor_, environment_wrench(), s.pose(3), t_s);  // ON the blade (CONTROL_SPEC 1)
  return s;
}

}  // namespace cutbox::sim
