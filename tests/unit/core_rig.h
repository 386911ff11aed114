// A test rig that drives the real Core with synthetic device frames, one call
// per cycle, in simulated time.
#pragma once

#include <cstdint>

#include "cutbox/core.h"

namespace cutbox::test {

class Rig {
 public:
  explicit Rig(const Params& p = default_params(), std::uint16_t load_error = 0, const CoreBoot& boot = CoreBoot{})
      : session(boot.session), params_(p), core_(p, load_error, boot) {
    master.pose = Vec4(0.0, 0.0, 0.05, 0.0);
    master.deadman = true;
    slave.pose = Vec4(0.0, 0.0, 0.01, 0.0);
  }

  /// One cycle at the current time, then time advances by one period.
  Outputs step() {
    Inputs in = extra;
    // A conforming node answers the previous cycle's command (echo age 1) and
    // reports Enabled as that command asked, unless a test overrides either.
    fill(in.master, master, send_master, master_verdict, last.master.enable, master_enabled, master_echo_age);
    fill(in.slave, slave, send_slave, slave_verdict, last.slave.enable, slave_enabled, slave_echo_age);
    in.bus = bus;
    in.loop_overruns = loop_overruns;
    if (pending_) {
      in.ops[0] = op_;
      in.op_count = 1;
      pending_ = false;
    } else if (repeat_op_) {
      in.ops[0] = op_;  // the same seq again: must not count as a new edge
      in.op_count = 1;
    }
    last = core_.step(now_us, in);
    now_us += period_us();
    return last;
  }

  Outputs run(int cycles) {
    for (int i = 0; i < cycles; ++i) {
      step();
    }
    return last;
  }

  /// Steps until the core reaches `s` (true) or `max` cycles ran (false).
  bool run_until_state(State s, int max = 5000) {
    for (int i = 0; i < max; ++i) {
      if (step().status.state == s) {
        return true;
      }
    }
    return false;
  }

  void request(RequestKind kind, Mode mode = Mode::kNone) {
    op_.present = true;
    op_.seq = ++seq_;
    op_.kind = kind;
    op_.mode = mode;
    op_.session = session;
    op_.console = console;
    pending_ = true;
  }
  /// The request to send next (tests edit it before step()).
  OperatorInput& pending_request() { return op_; }

  /// Boots, engages `mode` and runs through align and ramp into ACTIVE.
  bool go_active(Mode mode) {
    if (core_.state() == State::kBoot) {
      step();
    }
    request(RequestKind::kEngage, mode);
    return run_until_state(State::kActive);
  }

  /// Core::set_scales (CONTROL_SPEC 8): the scales the next engage captures.
  bool set_scales(const Scales& scales) { return core_.set_scales(scales); }

  std::uint32_t period_us() const { return params_.loop.period_us; }
  const Core& core() const { return core_; }

  DeviceState master;
  DeviceState slave;
  bool send_master = true;
  bool send_slave = true;
  E2eVerdict master_verdict = E2eVerdict::kValid;
  E2eVerdict slave_verdict = E2eVerdict::kValid;
  std::array<BusHealth, kBusCount> bus{};
  std::uint32_t loop_overruns = 0;
  bool repeat_op_ = false;
  /// -1: the node reports Enabled as commanded (a conforming node); 0 / 1: forced.
  int master_enabled = -1;
  int slave_enabled = -1;
  /// Echo age of the states sent (1: a conforming node).
  std::int32_t master_echo_age = 1;
  std::int32_t slave_echo_age = 1;
  std::uint64_t session = 0;
  std::uint8_t console = 0;
  Inputs extra;
  std::uint64_t now_us = 1'000'000;
  Outputs last;

 private:
  void fill(NodeInput& n, const DeviceState& s, bool send, E2eVerdict v, bool commanded, int forced,
            std::int32_t age) const {
    if (!send) {
      return;
    }
    n.frame_count = 1;
    n.verdicts[0] = v;
    n.has_new_state = (v == E2eVerdict::kValid);
    n.arrival_us = now_us;
    n.state = s;
    n.echo_cycle = core_.next_cycle() - static_cast<std::uint32_t>(age);
    n.enabled = forced < 0 ? commanded : forced != 0;
  }

  Params params_;
  Core core_;
  OperatorInput op_;
  std::uint16_t seq_ = 0;
  bool pending_ = false;
};

inline bool is_safe(const Outputs& o) {
  return o.master.wrench == Vec4::Zero() && !o.master.enable && o.slave.wrench == Vec4::Zero() && !o.slave.enable;
}

}  // namespace cutbox::test
