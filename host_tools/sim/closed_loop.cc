#include "sim/closed_loop.h"

#include <cmath>

namespace cutbox::sim {

ClosedLoop::ClosedLoop(const SimConfig& cfg)
    : cfg_(cfg),
      core_(cfg.params, cfg.load_error),
      master_(cfg.master),
      slave_(cfg.slave),
      clay_(cfg.clay),
      op_(cfg.op,
          cfg.use_polyline ? plant::TimedPath::from_polyline(cfg.polyline) : plant::TimedPath::from_line(cfg.ref)) {
  master_.reset(cfg.master_start);
  slave_.reset(cfg.slave_start);
  (void)core_.set_scales(cfg.scales);  // refused outside the envelope: the core keeps 1 and 1 (a test checks scales())
}

void ClosedLoop::request(RequestKind kind, Mode mode) noexcept {
  ++op_seq_;
  op_in_.present = true;
  op_in_.seq = op_seq_;
  op_in_.kind = kind;
  op_in_.mode = mode;
  op_pending_ = true;
}

namespace {

/// What a device node reports: yaw wrapped to (-pi, pi], as on the bus.
DeviceState report(const Vec4& pose, const Vec4& vel) noexcept {
  DeviceState s;
  s.pose = pose;
  s.pose(3) = wrap(pose(3));
  s.vel = vel;
  return s;
}

}  // namespace

const Sample& ClosedLoop::step() noexcept {
  const double t_s = time_s();
  const Vec4 tau_e = cfg_.clay_enabled ? clay_.wrench(slave_.pose(), slave_.vel()) : Vec4::Zero();

  Inputs in;
  in.master.frame_count = 1;
  in.master.verdicts[0] = E2eVerdict::kValid;
  in.master.has_new_state = true;
  in.master.arrival_us = now_us_;
  in.master.state = report(master_.pose(), master_.vel());
  in.master.state.deadman = op_.deadman(t_s - op_t0_s_);
  in.slave.frame_count = 1;
  in.slave.verdicts[0] = E2eVerdict::kValid;
  in.slave.has_new_state = true;
  in.slave.arrival_us = now_us_;
  in.slave.state = report(slave_.pose(), slave_.vel());
  in.slave.state.wrench = plant::sensed_wrench(cfg_.sensor, tau_e, slave_.pose()(3), t_s);
  // Conforming nodes: they answer the previous cycle's command, reporting the
  // Enable it carried (CONTROL_SPEC 7).
  in.master.echo_cycle = core_.next_cycle() - 1U;
  in.master.enabled = prev_out_.master.enable;
  in.slave.echo_cycle = core_.next_cycle() - 1U;
  in.slave.enabled = prev_out_.slave.enable;
  if (op_pending_) {
    in.ops[0] = op_in_;
    in.op_count = 1;
  }
  op_pending_ = false;

  const Outputs out = core_.step(now_us_, in);
  prev_out_ = out;

  sample_.t_s = t_s;
  sample_.p_m = master_.pose();
  sample_.v_m = master_.vel();
  sample_.p_s = slave_.pose();
  sample_.v_s = slave_.vel();
  sample_.tau_e = tau_e;
  sample_.out = out;

  // Plants advance one period under the commands (zero-order hold).
  const double period_s = static_cast<double>(cfg_.params.loop.period_us) * 1e-6;
  const int substeps = static_cast<int>(std::lround(period_s / cfg_.plant_dt_s));
  const double h = period_s / static_cast<double>(substeps);
  for (int i = 0; i < substeps; ++i) {
    const double t = t_s + static_cast<double>(i) * h;
    const Vec4 hand = op_.hand_wrench(t - op_t0_s_, master_.pose(), master_.vel());
    const Vec4 env = cfg_.clay_enabled ? clay_.wrench(slave_.pose(), slave_.vel()) : Vec4::Zero();
    master_.step(h, out.master.enable ? out.master.wrench : Vec4::Zero(), hand);
    slave_.step(h, out.slave.wrench, out.slave.enable, env);
  }
  now_us_ += cfg_.params.loop.period_us;
  return sample_;
}

}  // namespace cutbox::sim
