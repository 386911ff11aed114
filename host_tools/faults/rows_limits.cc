// The fault matrix's limit and force rows: values in the frames (not available,
// saturated), motion and force faults, the workspace, saturation through the whole
// path, and NaN / Inf at Core::step()'s inputs (core-level rows).
#include "faults/rows.h"

#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {
namespace {

/// NaN / Inf straight into Core::step(): one valid frame per node per cycle,
/// constant poses, deadman pressed.
void core_row(Result& r, Mode mode, const std::function<void(Inputs&)>& poison, std::uint16_t sub) {
  const Params p = default_params();
  Core core(p);
  Inputs in;
  for (NodeInput* n : {&in.master, &in.slave}) {
    n->frame_count = 1;
    n->verdicts[0] = E2eVerdict::kValid;
    n->has_new_state = true;
  }
  in.master.state.pose = kMasterStart;
  in.master.state.deadman = true;
  in.slave.state.pose = kSlaveStart;
  std::uint64_t t = 1'000'000;
  std::vector<CycleRecord> recs;
  Outputs prev;
  auto step = [&]() {
    in.master.arrival_us = t;
    in.slave.arrival_us = t;
    in.master.echo_cycle = core.next_cycle() - 1U;  // conforming nodes: age 1, Enabled as commanded
    in.slave.echo_cycle = core.next_cycle() - 1U;
    in.master.enabled = prev.master.enable;
    in.slave.enabled = prev.slave.enable;
    Outputs o = core.step(t, in);
    prev = o;
    t += p.loop.period_us;
    CycleRecord c;
    c.t_us = t;
    c.dt_s = static_cast<double>(p.loop.period_us) * 1e-6;
    c.have_master = c.have_slave = true;
    c.master.enable = o.master.enable;
    c.master.wrench = o.master.wrench;
    c.master.cycle = o.status.cycle;
    c.slave.enable = o.slave.enable;
    c.slave.wrench = o.slave.wrench;
    c.slave.cycle = o.status.cycle;
    c.status = o.status;
    // No nodes here: the commands are what a node would apply.
    c.master_applying = o.master.enable;
    c.master_rendered = o.master.enable ? o.master.wrench : Vec4::Zero();
    c.slave_applying = o.slave.enable;
    c.slave_holding = !o.slave.enable;
    c.master_applied = c.master_rendered;
    c.slave_applied = o.slave.enable ? o.slave.wrench : Vec4::Zero();
    recs.push_back(c);
    in.op_count = 0;
    return o;
  };
  step();
  in.ops[0].present = true;
  in.ops[0].seq = 1;
  in.ops[0].kind = RequestKind::kEngage;
  in.ops[0].mode = mode;
  in.op_count = 1;
  Outputs o = step();
  for (int i = 0; i < 2000 && o.status.state == State::kEngage; ++i) {
    o = step();
  }
  r.where = std::string(state_name(o.status.state)) + " " + mode_name(mode) + " (core)";
  if (o.status.state != State::kActive) {
    r.failure = "engage failed";
    return;
  }
  for (int i = 0; i < 50; ++i) {
    step();
  }
  const std::uint32_t inj = recs.back().status.cycle + 1U;
  poison(in);
  for (int i = 0; i < 100; ++i) {
    step();
  }
  Outcome ex = fault(FaultCode::kNonFinite, sub, 0);
  Judge j{p, r, 0};
  j.limits(recs);
  j.rises(recs);
  r.expected = describe(ex);
  r.max_latency = 0;
  for (const CycleRecord& c : recs) {
    if (since(c.status.cycle, inj) >= 0 && c.status.state == State::kFault) {
      r.raised = std::string(fault_name(c.status.fault)) + " " + hex(c.status.fault_sub);
      r.latency = since(c.status.fault_cycle, inj);
      r.outcome_ok = c.status.fault == ex.code && c.status.fault_sub == sub && r.latency == 0;
      j.safe_from(recs, c.status.fault_cycle);
      break;
    }
  }
  if (r.raised.empty()) {
    r.raised = "none";
  }
  if (!r.outcome_ok) {
    j.fail("unexpected outcome");
  }
}

}  // namespace

std::vector<Row> limit_rows() {
  RowList v;
  const Bounds bound;
  // ---- values in the frames
  v.section(Section::kValuesAndMotion);
  v.push_back(active_row("slave position not available", "SLAVE_STATE Px = INT32_MIN (\"not available\", decodes NaN)",
                         Mode::kU, fault(FaultCode::kNonFinite, sub::kNanSlaveInput, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) put_signal_raw(f, proto::sig::state::kPx, 0x80000000U);
                             return true;
                           };
                         }));
  v.push_back(active_row("master velocity not available", "MASTER_STATE Vy = INT32_MIN", Mode::kT,
                         fault(FaultCode::kNonFinite, sub::kNanMasterInput, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) put_signal_raw(f, proto::sig::state::kVy, 0x80000000U);
                             return true;
                           };
                         }));
  v.push_back(active_row("slave position saturated", "SLAVE_STATE Px = INT32_MAX (214.7 m)", Mode::kT,
                         fault(FaultCode::kOverspeed, sub::kStepSlaveLinear, 0), [](Bench& b) {
                           b.to_box = raw_on(proto::kIdSlaveState, proto::sig::state::kPx, 0x7FFFFFFFU);
                         }));
  v.push_back(active_row("master velocity saturated", "MASTER_STATE Vx = INT32_MAX (2147 m/s)", Mode::kC,
                         fault(FaultCode::kOverspeed, sub::kSpeedMasterLinear, 0), [](Bench& b) {
                           b.to_box = raw_on(proto::kIdMasterState, proto::sig::state::kVx, 0x7FFFFFFFU);
                         }));
  v.push_back(active_row("slave force saturated", "SLAVE_STATE Fex = INT32_MAX (214748 N)", Mode::kT,
                         fault(FaultCode::kOutputLimit, sub::kOutMasterForce, 0), [](Bench& b) {
                           b.to_box = raw_on(proto::kIdSlaveState, proto::sig::state::kFx, 0x7FFFFFFFU);
                         }));
  // ---- motion and force faults
  v.push_back(active_row("slave pose jump", "one SLAVE_STATE with y + 1 cm", Mode::kT,
                         fault(FaultCode::kOverspeed, sub::kStepSlaveLinear, 0), [](Bench& b) {
                           b.to_box = edit_first(proto::kIdSlaveState, [](DeviceState& s) { s.pose(1) += 0.01; });
                         }));
  v.push_back(active_row("master yaw jump", "one MASTER_STATE with yaw + 0.5 rad", Mode::kU,
                         fault(FaultCode::kOverspeed, sub::kStepMasterYaw, 0), [](Bench& b) {
                           b.to_box = edit_first(proto::kIdMasterState, [](DeviceState& s) { s.pose(3) += 0.5; });
                         }));
  v.push_back(active_row("slave overspeed", "SLAVE_STATE vx = 0.6 m/s (v_s_max 0.5)", Mode::kT,
                         fault(FaultCode::kOverspeed, sub::kSpeedSlaveLinear, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) edit_state(f, [](DeviceState& s) { s.vel(0) = 0.6; });
                             return true;
                           };
                         }));
  {
    const int ext = static_cast<int>(bound.p.faults.ext_fault_ms * 1000U / bound.p.loop.period_us) + 2;
    v.push_back(active_row("lateral force on the blade", "SLAVE_STATE Fey = 45 N, held (F_ext_fault 40 N)", Mode::kU,
                           fault(FaultCode::kExtForce, 450, ext), [](Bench& b) {
                             b.to_box = [](CanFrame& f) {
                               if (f.id == proto::kIdSlaveState) {
                                 edit_state(f, [](DeviceState& s) { s.wrench(1) = 45.0; });
                               }
                               return true;
                             };
                           }));
  }
  v.push_back(active_row("feedback above twice its limit", "SLAVE_STATE Fex = 25 N (T feeds it back: > 2 x 10 N)",
                         Mode::kT, fault(FaultCode::kOutputLimit, sub::kOutMasterForce, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState)
                               edit_state(f, [](DeviceState& s) { s.wrench(0) = 25.0; });
                             return true;
                           };
                         }));
  v.push_back(active_row(
      "slave blocked", "SLAVE_STATE pose frozen while the operator moves on at 3 cm/s", Mode::kT,
      fault(FaultCode::kTracking, sub::kTrackPosition, -1),
      [](Bench& b) {
        auto pose = std::make_shared<Vec4>(Vec4::Zero());
        auto have = std::make_shared<bool>(false);
        b.to_box = [pose, have](CanFrame& f) {
          if (f.id == proto::kIdSlaveState) {
            edit_state(f, [&](DeviceState& s) {
              if (!*have) {
                *pose = s.pose;
                *have = true;
              }
              s.pose = *pose;
              s.vel = Vec4::Zero();
            });
          }
          return true;
        };
      },
      2000));
  {
    Params p = default_params();
    p.workspace.x_max_m = kSlaveStart(0) + 0.04;  // engage moves the slave ~2 cm; it crosses x_max ~0.7 s later
    Row row{"slave leaves the workspace", "workspace.x_max 4 cm ahead of the slave; the operator cuts forward",
            fault(FaultCode::kWorkspace, sub::kWsXMax, 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, p](Result& r) {
      Bench b(p);
      b.run(30);
      if (!b.engage(Mode::kT)) {
        r.failure = "engage failed";
        return;
      }
      r.where = "ACTIVE T";
      // Injection: the first slave frame beyond x_max handed to the box.
      auto inj = std::make_shared<std::uint32_t>(0);
      b.to_box = [&b, inj, p](CanFrame& f) {
        proto::StateView sv;
        if (*inj == 0 && f.id == proto::kIdSlaveState &&
            proto::decode_state(f, Msg::kSlaveState, &sv) == proto::Integrity::kOk &&
            sv.state.pose(0) > p.workspace.x_max_m) {
          *inj = b.status().cycle + 1U;
        }
        return true;
      };
      b.run_until([] { return false; }, 2000);
      r.note = "injection = the first SLAVE_STATE beyond x_max";
      judge_bus(r, ex, b, *inj == 0 ? 0xFFFFFFFFU : *inj);
    };
    v.push_back(row);
  }
  // ---- saturation through the whole path (no fault: the limit holds)
  v.section(Section::kSaturation);
  {
    Row row = active_row(
        "feedback saturated, below the fault bound",
        "SLAVE_STATE Fex = 15 N for 300 cycles (T feeds it back: above F_m_max 10 N, below 2 x)", Mode::kT,
        no_fault(State::kActive),
        [](Bench& b) {
          auto k = std::make_shared<int>(0);
          b.to_box = [k](CanFrame& f) {
            if (f.id == proto::kIdSlaveState && ++*k <= 300) {
              edit_state(f, [](DeviceState& s) { s.wrench(0) = 15.0; });
            }
            return true;
          };
        },
        600, 0,
        [](Result& r, const Bench& b, std::uint32_t inj) {
          (void)inj;
          const double fmax = b.params().limits.F_m_max_N;
          if (r.max_fm < fmax - 1e-3) {
            r.outcome_ok = false;
            r.failure = "the master command never reached its saturation limit";
          }
          r.note =
              "the MASTER_CMD force is saturated at F_m_max and rate-limited (the limits "
              "column checks every frame), then released; the largest |f| sent is the limit";
        });
    v.push_back(row);
  }
  // ---- core-level rows
  v.section(Section::kCore);
  const struct {
    const char* name;
    Mode mode;
    std::uint16_t sub;
    std::function<void(Inputs&)> poison;
  } core_rows[] = {
      {"NaN in the slave pose", Mode::kC, sub::kNanSlaveInput,
       [](Inputs& in) { in.slave.state.pose(0) = std::nan(""); }},
      {"+Inf in the master velocity", Mode::kT, sub::kNanMasterInput,
       [](Inputs& in) { in.master.state.vel(1) = HUGE_VAL; }},
      {"-Inf in the slave wrench", Mode::kU, sub::kNanSlaveInput,
       [](Inputs& in) { in.slave.state.wrench(3) = -HUGE_VAL; }},
  };
  for (const auto& c : core_rows) {
    Row row{c.name, std::string(c.name) + " at Core::step()'s input, held", fault(FaultCode::kNonFinite, c.sub, 0),
            nullptr, ""};
    row.run = [mode = c.mode, sub = c.sub, poison = c.poison](Result& r) { core_row(r, mode, poison, sub); };
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
