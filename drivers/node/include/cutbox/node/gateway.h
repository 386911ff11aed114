// The node kit's device side: what a gateway between the bus and a real
// device (a haptic master, a robot arm) implements, and the node that runs the
// device contract around it (docs/bringup.md shows the whole gateway loop).
//
//   struct MyArm final : cutbox::node::Device { ... };      // read, apply, hold
//   MyArm arm;
//   cutbox::node::Gateway node(cutbox::node::NodeRole::kSlave,
//                              cutbox::node::node_contract(params), arm);
//   every wake-up (at least once per box period; a 1 kHz device callback is ideal):
//     node.advance_to(now_us);                 // watchdog, HOLD, free-running states
//     for each frame read from the bus: node.on_frame(frame, now_us);
//     n = node.take_tx(out, cap); send out[0..n)
//   a fault of the device's own:  node.set_node_fault(true, code)
//   the slave's enabling chain:   node.set_chain_closed(closed)
//
// The node (DeviceNode, cutbox/node/device_node.h) decides everything the
// contract decides: whether a command is intact, authentic and fresh, when the
// watchdog makes the device safe, that it stays latched safe until the box
// commands Enable = 0, the wrench bound and its rate (NodeConfig::limits, the
// device's own) and the Limited bit, the answer timing. The device only does
// what it is told, and reports what it measures:
//   - read(): the state sampled now (the answer to a command is sampled at its
//     arrival): pose with a continuous yaw, velocity from the device's own
//     measurement (never a difference of poses the box could do itself), the
//     slave's measured wrench of the environment ON the blade (pressing into
//     the work piece gives fz > 0: CONTROL_SPEC 1), the master's enabling and
//     other buttons;
//   - apply_wrench(w): render (master) or command (slave) this wrench, already
//     bounded by the node; it holds until the next call;
//   - hold(): safe. Master: zero force, the handle free. Slave: HOLD, keep the
//     current pose (a position hold, brakes): never a free-floating arm.
// Both are called from advance_to() at every internal step (plant_step_us,
// by default 100 us: set it to the device's own control period), so a gateway
// calls advance_to() from the device's control loop. None of the calls may
// block, allocate or throw: they run in that loop.
#pragma once

#include "cutbox/core_io.h"
#include "cutbox/node/device_node.h"

namespace cutbox::node {

/// The device behind a gateway.
class Device {
 public:
  Device() = default;
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;
  Device(Device&&) = delete;
  Device& operator=(Device&&) = delete;
  virtual ~Device() = default;

  /// The device's state now (see above).
  virtual DeviceState read() noexcept = 0;
  /// Render / command `wrench` [N, N, N, Nm] (x, y, z, yaw), held until the next call.
  virtual void apply_wrench(const Vec4& wrench) noexcept = 0;
  /// Safe: master zero force, slave HOLD.
  virtual void hold() noexcept = 0;
};

/// A device node around a Device (not owned; it must outlive the node).
class Gateway final : public DeviceNode {
 public:
  Gateway(NodeRole role, const NodeConfig& cfg, Device& device) : DeviceNode(role, cfg), device_(device) {}

  Device& device() noexcept { return device_; }

 private:
  void integrate(double /*t_s*/, double /*h_s*/, const Vec4& wrench, bool apply) noexcept override {
    if (apply) {
      device_.apply_wrench(wrench);
    } else {
      device_.hold();
    }
  }
  DeviceState sample_state(double /*t_s*/) const noexcept override { return device_.read(); }

  Device& device_;
};

}  // namespace cutbox::node
