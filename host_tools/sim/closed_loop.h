// Closed loop in simulated time: the real firmware Core driving the plant
// models (master, slave, clay) pushed by a scripted operator. No bus here: the
// core gets decoded states directly (the CAN issue adds Box::step() in between).
//
// Timing: at cycle k (time t_k = k x period) the core reads the device states
// sampled at t_k and computes commands; the plants then integrate from t_k to
// t_k+1 under those commands (zero-order hold) at a fixed internal step, so the
// physics does not depend on the box period.
#pragma once

#include <cstdint>

#include "cutbox/core.h"
#include "plant/clay.h"
#include "plant/master_device.h"
#include "plant/scripted_operator.h"
#include "plant/slave_robot.h"

namespace cutbox::sim {

struct SimConfig {
  Params params = default_params();
  std::uint16_t load_error = 0;  ///< the loader's verdict, as Core(params, load_error) takes it (docs/param_image.md)
  Scales scales;                 ///< motion and force scales (CONTROL_SPEC 8), set on the core before its first cycle
  plant::MasterParams master;
  plant::SlaveParams slave;
  plant::ClayParams clay;
  bool clay_enabled = true;
  plant::OperatorParams op;
  plant::LineReference ref;  ///< the operator's path, unless use_polyline
  bool use_polyline = false;
  plant::PolylineReference polyline;  ///< used when use_polyline
  Vec4 master_start = Vec4::Zero();
  Vec4 slave_start = Vec4::Zero();
  double plant_dt_s = 1e-4;         ///< internal integration step (stable for the default plants)
  plant::ForceSensorParams sensor;  ///< the slave's force sensing: bias and drift (ideal by default)
};

/// One sample of the loop, for metrics and tests.
struct Sample {
  double t_s = 0.0;
  Vec4 p_m = Vec4::Zero();
  Vec4 v_m = Vec4::Zero();
  Vec4 p_s = Vec4::Zero();
  Vec4 v_s = Vec4::Zero();
  Vec4 tau_e = Vec4::Zero();
  Outputs out;
};

class ClosedLoop {
 public:
  explicit ClosedLoop(const SimConfig& cfg);

  /// Queues an operator request (a new OPERATOR_CMD seq) for the next cycle.
  void request(RequestKind kind, Mode mode = Mode::kNone) noexcept;

  /// One box cycle: core step on the current states, then the plants advance
  /// one period under the commands. Returns the sample of this cycle.
  const Sample& step() noexcept;

  /// Steps until `pred(sample)` holds or max_cycles ran; true when it held.
  template <typename Pred>
  bool run_until(Pred pred, std::uint32_t max_cycles) {
    for (std::uint32_t i = 0; i < max_cycles; ++i) {
      if (pred(step())) {
        return true;
      }
    }
    return false;
  }

  double time_s() const noexcept { return static_cast<double>(now_us_) * 1e-6; }
  const Core& core() const noexcept { return core_; }
  plant::MasterDevice& master() noexcept { return master_; }
  plant::SlaveRobot& slave() noexcept { return slave_; }
  plant::ScriptedOperator& op() noexcept { return op_; }
  const plant::Clay& clay() const noexcept { return clay_; }
  const Sample& last() const noexcept { return sample_; }

  /// Time offset subtracted from the operator's clock (so that a reference can
  /// start when engage completes).
  void set_operator_time_origin(double t_s) noexcept { op_t0_s_ = t_s; }

 private:
  SimConfig cfg_;
  Core core_;
  plant::MasterDevice master_;
  plant::SlaveRobot slave_;
  plant::Clay clay_;
  plant::ScriptedOperator op_;
  std::uint64_t now_us_ = 0;
  std::uint16_t op_seq_ = 0;
  Outputs prev_out_;  // the commands of the previous cycle, which the simulated nodes answer
  bool op_pending_ = false;
  OperatorInput op_in_;
  Sample sample_;
  double op_t0_s_ = 0.0;
};

}  // namespace cutbox::sim
