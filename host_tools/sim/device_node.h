// The simulated device nodes: MasterNode and SlaveNode, the node kit's
// DeviceNode (drivers/node/include/cutbox/node/device_node.h, where the
// contract it implements is written) around the plant models. Shared by the
// in-process bus test, the device simulators on SocketCAN (cutbox-sim), the
// conformance tool's reference and negative nodes, and the trial runner.
#pragma once

#include <limits>

#include "cutbox/node/device_node.h"
#include "plant/clay.h"
#include "plant/master_device.h"
#include "plant/scripted_operator.h"
#include "plant/slave_robot.h"

namespace cutbox::sim {

// The node kit's names, as the simulators and their tests have always used them.
using node::default_limits;
using node::DeviceNode;
using node::NodeConfig;
using node::NodeCounters;
using node::NodeLimits;
using node::NodeMisbehaviour;
using node::NodeRole;

/// Master node: MasterDevice pushed by an operator. By default the operator
/// is a ScriptedOperator following `path` (its time is the node's time minus
/// set_operator_time_origin()); set_operator() plugs any other OperatorModel.
class MasterNode final : public DeviceNode {
 public:
  MasterNode(const NodeConfig& cfg, const plant::MasterParams& params, const plant::OperatorParams& op,
             const plant::TimedPath& path, const Vec4& start_pose);

  /// Replaces the operator (not owned; must outlive the node); nullptr goes
  /// back to the built-in scripted operator.
  void set_operator(plant::OperatorModel* op) noexcept { op_ = (op != nullptr) ? op : &scripted_; }
  void set_operator_time_origin(double t_s) noexcept { op_t0_s_ = t_s; }
  plant::ScriptedOperator& scripted_operator() noexcept { return scripted_; }
  plant::MasterDevice& device() noexcept { return device_; }
  const plant::MasterDevice& device() const noexcept { return device_; }

 private:
  void integrate(double t_s, double h_s, const Vec4& wrench, bool apply) noexcept override;
  DeviceState sample_state(double t_s) const noexcept override;

  plant::MasterDevice device_;
  plant::ScriptedOperator scripted_;
  plant::OperatorModel* op_;
  double op_t0_s_ = 0.0;
};

/// Slave node: SlaveRobot holding the blade in the clay (or in free air).
class SlaveNode final : public DeviceNode {
 public:
  SlaveNode(const NodeConfig& cfg, const plant::SlaveParams& params, const plant::ClayParams& clay, bool clay_enabled,
            const Vec4& start_pose);

  plant::SlaveRobot& robot() noexcept { return robot_; }
  const plant::SlaveRobot& robot() const noexcept { return robot_; }
  const plant::Clay& clay() const noexcept { return clay_; }
  /// The clay's wrench ON the blade now (zero when the clay is disabled).
  Vec4 environment_wrench() const noexcept;
  /// The force sensing whose reading the state frames carry (bias and drift
  /// over the node's time; ideal by default: the clay's wrench itself).
  void set_force_sensor(const plant::ForceSensorParams& sensor) noexcept { sensor_ = sensor; }

 private:
  void integrate(double t_s, double h_s, const Vec4& wrench, bool apply) noexcept override;
  DeviceState sample_state(double t_s) const noexcept override;

  plant::SlaveRobot robot_;
  plant::Clay clay_;
  bool clay_enabled_;
  plant::ForceSensorParams sensor_;
  // The clay's wrench is a function of the pose and the velocity alone: the
  // last one computed, for the same pose and velocity (bit for bit). Asked
  // for at every physics step and again, for the same state, by every state
  // frame and by a rig reading environment_wrench() between steps.
  mutable Vec4 env_pose_ = Vec4::Constant(std::numeric_limits<double>::quiet_NaN());
  mutable Vec4 env_vel_ = Vec4::Constant(std::numeric_limits<double>::quiet_NaN());
  mutable Vec4 env_wrench_ = Vec4::Zero();
  mutable bool env_valid_ = false;
};

}  // namespace cutbox::sim
