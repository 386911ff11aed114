// The supervisor of CONTROL_SPEC 5 and 6: the state machine as a table of rows
// {from, event, guards, expected}, every fault code raised with its sub-code and
// latency, zero wrench / HOLD in the same cycle as the entry to IDLE or FAULT.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "core_rig.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/protocol.h"
#include "cutbox/supervisor_table.h"

namespace cutbox {
namespace {

using test::is_safe;
using test::Rig;

// ------------------------------------------------------------------ helpers

/// Brings a fresh rig into `from` (BOOT: untouched; ENGAGE: in alignment,
/// master yaw 0.5 rad off the slave so it stays there; FAULT: SLAVE_TIMEOUT
/// with the slave back and the deadman released, i.e. resettable).
void reach(Rig& r, State from) {
  switch (from) {
    case State::kBoot:
      return;
    case State::kIdle:
      r.step();
      return;
    case State::kEngage:
      r.step();
      r.master.pose(3) = 0.5;
      r.request(RequestKind::kEngage, Mode::kT);
      r.step();
      return;
    case State::kActive:
      ASSERT_TRUE(r.go_active(Mode::kT));
      return;
    case State::kFault:
      ASSERT_TRUE(r.go_active(Mode::kT));
      r.send_slave = false;
      ASSERT_TRUE(r.run_until_state(State::kFault, 100));
      r.send_slave = true;
      r.master.deadman = false;
      r.step();
      return;
  }
}

struct Row {
  const char* name;
  State from;
  std::function<void(Rig&)> guards;  // conditions set before the event
  std::function<void(Rig&)> event;   // the event; must step the rig at least once
  State expected;
  Event expected_event;  // Event::kNone: not checked
};

void once(Rig& r) { r.step(); }
void engage_t(Rig& r) {
  r.request(RequestKind::kEngage, Mode::kT);
  r.step();
}
void nothing(Rig&) {}

const std::vector<Row>& rows() {
  // One row per line: the table reads as CONTROL_SPEC's transition table.
  // clang-format off
  static const std::vector<Row> kRows = {
      {"boot with valid params", State::kBoot, nothing, once, State::kIdle, Event::kNone},
      {"idle engage, all guards", State::kIdle, nothing, engage_t, State::kEngage, Event::kEngageAccepted},
      {"idle engage, deadman released", State::kIdle, [](Rig& r) { r.master.deadman = false; r.step(); }, engage_t,
       State::kIdle, Event::kRefusedDeadman},
      {"idle engage, slave absent", State::kIdle, [](Rig& r) { r.send_slave = false; r.run(20); }, engage_t,
       State::kIdle, Event::kRefusedSlaveAbsent},
      {"idle engage, master absent", State::kIdle, [](Rig& r) { r.send_master = false; r.run(20); }, engage_t,
       State::kIdle, Event::kRefusedMasterAbsent},
      {"idle engage, no mode", State::kIdle, nothing,
       [](Rig& r) { r.request(RequestKind::kEngage, Mode::kNone); r.step(); }, State::kIdle, Event::kRefusedNoMode},
      {"idle engage, slave outside workspace", State::kIdle, [](Rig& r) { r.slave.pose(2) = 0.3; r.step(); },
       engage_t, State::kIdle, Event::kRefusedWorkspace},
      {"idle engage, external force", State::kIdle, [](Rig& r) { r.slave.wrench(2) = 45.0; r.step(); }, engage_t,
       State::kIdle, Event::kRefusedExtForce},
      {"idle engage, master moving", State::kIdle, [](Rig& r) { r.master.vel(0) = 0.2; r.step(); }, engage_t,
       State::kIdle, Event::kRefusedMasterMoving},
      {"idle engage, slave turning", State::kIdle, [](Rig& r) { r.slave.vel(3) = 1.0; r.step(); }, engage_t,
       State::kIdle, Event::kRefusedSlaveMoving},
      {"idle engage, slave node fault", State::kIdle, [](Rig& r) { r.slave.node_fault = true; r.step(); },
       engage_t, State::kIdle, Event::kRefusedSlaveNodeFault},
      {"idle engage, master node fault", State::kIdle, [](Rig& r) { r.master.node_fault = true; r.step(); },
       engage_t, State::kIdle, Event::kRefusedMasterNodeFault},
      {"idle engage, bus error passive", State::kIdle, [](Rig& r) { r.bus[0].error_passive = true; r.step(); },
       engage_t, State::kIdle, Event::kRefusedBusError},
      {"idle disengage is a no-op", State::kIdle, nothing,
       [](Rig& r) { r.request(RequestKind::kDisengage); r.step(); }, State::kIdle, Event::kNone},
      {"engage, alignment times out", State::kEngage, nothing, [](Rig& r) { r.run(5100); }, State::kIdle,
       Event::kAlignTimeout},
      {"engage, deadman released", State::kEngage, nothing, [](Rig& r) { r.master.deadman = false; r.step(); },
       State::kIdle, Event::kDeadmanReleased},
      {"engage, disengage", State::kEngage, nothing, [](Rig& r) { r.request(RequestKind::kDisengage); r.step(); },
       State::kIdle, Event::kDisengaged},
      {"engage, aligned and ramped", State::kEngage, nothing,
       [](Rig& r) {
         for (int i = 0; i < 50; ++i) {  // turn the handle back at 10 rad/s: no step fault
           r.master.pose(3) -= 0.01;
           r.step();
         }
         r.master.pose(3) = 0.0;
         r.run(700);
       },
       State::kActive, Event::kNone},
      {"engage, slave silent", State::kEngage, nothing, [](Rig& r) { r.send_slave = false; r.run(12); },
       State::kFault, Event::kNone},
      {"active, deadman released", State::kActive, nothing, [](Rig& r) { r.master.deadman = false; r.step(); },
       State::kIdle, Event::kDeadmanReleased},
      {"active, disengage", State::kActive, nothing, [](Rig& r) { r.request(RequestKind::kDisengage); r.step(); },
       State::kIdle, Event::kDisengaged},
      {"active, mode change ignored", State::kActive, nothing,
       [](Rig& r) { r.request(RequestKind::kEngage, Mode::kU); r.step(); }, State::kActive, Event::kRefusedNotIdle},
      {"active, reset ignored", State::kActive, nothing, [](Rig& r) { r.request(RequestKind::kReset); r.step(); },
       State::kActive, Event::kNone},
      {"active, slave silent", State::kActive, nothing, [](Rig& r) { r.send_slave = false; r.run(12); },
       State::kFault, Event::kNone},
      {"fault, reset with cause gone and deadman released", State::kFault, nothing,
       [](Rig& r) { r.request(RequestKind::kReset); r.step(); }, State::kIdle, Event::kResetAccepted},
      {"fault, reset with deadman pressed", State::kFault, [](Rig& r) { r.master.deadman = true; r.step(); },
       [](Rig& r) { r.request(RequestKind::kReset); r.step(); }, State::kFault, Event::kResetRefusedDeadman},
      {"fault, reset with cause present", State::kFault, [](Rig& r) { r.send_slave = false; r.run(12); },
       [](Rig& r) { r.request(RequestKind::kReset); r.step(); }, State::kFault, Event::kResetRefusedCause},
      {"fault, engage refused", State::kFault, nothing, engage_t, State::kFault, Event::kRefusedFault},
      {"fault, disengage keeps fault", State::kFault, nothing,
       [](Rig& r) { r.request(RequestKind::kDisengage); r.step(); }, State::kFault, Event::kNone},
  };
  // clang-format on
  return kRows;
}

TEST(SupervisorTable, EveryRow) {
  for (const Row& row : rows()) {
    SCOPED_TRACE(row.name);
    Rig r;
    reach(r, row.from);
    ASSERT_EQ(r.core().state(), row.from) << "could not reach the from-state";
    row.guards(r);
    ASSERT_EQ(r.core().state(), row.from) << "guards changed the state";
    row.event(r);
    EXPECT_EQ(r.last.status.state, row.expected);
    if (row.expected_event != Event::kNone) {
      EXPECT_EQ(r.last.status.event, row.expected_event);
    }
    if (row.expected == State::kIdle || row.expected == State::kFault) {
      EXPECT_TRUE(is_safe(r.last)) << "IDLE/FAULT must give zero wrench and HOLD in the same cycle";
    }
  }
}

TEST(SupervisorTable, CoreOnlyTakesLegalTransitions) {
  // Every row's observed transition is in the constexpr table, and the table
  // forbids what the spec forbids.
  for (const Row& row : rows()) {
    if (row.from != row.expected) {
      EXPECT_TRUE(is_legal(row.from, row.expected)) << row.name;
    }
  }
  EXPECT_FALSE(is_legal(State::kIdle, State::kActive));
  EXPECT_FALSE(is_legal(State::kFault, State::kActive));
  EXPECT_FALSE(is_legal(State::kFault, State::kEngage));
  EXPECT_FALSE(is_legal(State::kBoot, State::kEngage));
  EXPECT_FALSE(is_legal(State::kActive, State::kEngage));
}

// ------------------------------------------------------------------ faults

struct FaultCase {
  const char* name;
  FaultCode code;
  std::uint16_t sub;
  Mode mode;
  std::function<void(Rig&)> before;   // before engaging
  std::function<void(Rig&)> perturb;  // applied once ACTIVE, then the rig runs
  int max_cycles;                     // detection bound, in cycles after perturb
};

const std::vector<FaultCase>& fault_cases() {
  static const std::vector<FaultCase> kCases = {
      {"master silent", FaultCode::kMasterTimeout, sub::kTimeoutSilent, Mode::kT, nothing,
       [](Rig& r) { r.send_master = false; }, 10 + 1},
      {"slave silent", FaultCode::kSlaveTimeout, sub::kTimeoutSilent, Mode::kT, nothing,
       [](Rig& r) { r.send_slave = false; }, 10 + 1},
      {"master bad CRCs", FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), Mode::kT, nothing,
       [](Rig& r) { r.master_verdict = E2eVerdict::kBadCrc; }, 6},
      {"slave counter jumps", FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCounter), Mode::kU,
       nothing, [](Rig& r) { r.slave_verdict = E2eVerdict::kBadCounter; }, 6},
      {"master node fault", FaultCode::kMasterNodeFault, 0x42, Mode::kT, nothing,
       [](Rig& r) {
         r.master.node_fault = true;
         r.master.node_fault_code = 0x42;
       },
       1},
      {"slave node fault", FaultCode::kSlaveNodeFault, 0x17, Mode::kC, nothing,
       [](Rig& r) {
         r.slave.node_fault = true;
         r.slave.node_fault_code = 0x17;
       },
       1},
      {"slave bus off", FaultCode::kBusError, (1U << 8) | sub::kBusOff, Mode::kT, nothing,
       [](Rig& r) { r.bus[1].bus_off = true; }, 1},
      {"master bus tx queue full", FaultCode::kBusError, sub::kBusTxOverflow, Mode::kT, nothing,
       [](Rig& r) { r.bus[0].tx_failed = 3; }, 21 + 1},
      {"lateral force above the fault bound", FaultCode::kExtForce, 450, Mode::kU, nothing,
       [](Rig& r) { r.slave.wrench = Vec4(0, 45.0, 0, 0); }, 21 + 1},
      {"slave overspeed", FaultCode::kOverspeed, sub::kSpeedSlaveLinear, Mode::kT, nothing,
       [](Rig& r) { r.slave.vel(0) = 0.6; }, 1},
      {"master yaw overspeed", FaultCode::kOverspeed, sub::kSpeedMasterYaw, Mode::kU, nothing,
       [](Rig& r) { r.master.vel(3) = 11.0; }, 1},
      {"slave pose jump", FaultCode::kOverspeed, sub::kStepSlaveLinear, Mode::kT, nothing,
       [](Rig& r) { r.slave.pose(1) += 0.01; }, 1},
      {"slave leaves the workspace", FaultCode::kWorkspace, sub::kWsXMax, Mode::kT,
       [](Rig& r) {
         r.slave.pose(0) = 0.2995;
         r.master.pose(0) = 0.2995;
       },
       [](Rig& r) { r.slave.pose(0) = 0.3005; }, 1},
      {"slave blocked while the master moves", FaultCode::kTracking, sub::kTrackPosition, Mode::kT, nothing,
       [](Rig& r) {
         r.master.vel(0) = 0.0;
         r.extra.loop_overruns = 0;
         r.master.pose(0) += 0.001;
       },
       0},
      {"travel debt grows", FaultCode::kTracking, sub::kTrackDebt, Mode::kU, nothing, nothing, 0},
      {"feedback above twice its limit", FaultCode::kOutputLimit, sub::kOutMasterForce, Mode::kT, nothing,
       [](Rig& r) { r.slave.wrench = Vec4(25.0, 0, 0, 0); }, 1},
      {"NaN in the slave pose", FaultCode::kNonFinite, sub::kNanSlaveInput, Mode::kC, nothing,
       [](Rig& r) { r.slave.pose(0) = std::numeric_limits<double>::quiet_NaN(); }, 1},
      {"loop overruns", FaultCode::kLoopOverrun, 11, Mode::kT, nothing, [](Rig& r) { r.loop_overruns += 11; }, 1},
      // v2 (CONTROL_SPEC 7)
      {"master drops Enabled while active", FaultCode::kMasterDisabled, sub::kDisabledDropped, Mode::kT, nothing,
       [](Rig& r) { r.master_enabled = 0; }, 1},
      {"slave drops Enabled while active", FaultCode::kSlaveDisabled, sub::kDisabledDropped, Mode::kU, nothing,
       [](Rig& r) { r.slave_enabled = 0; }, 1},
      {"a frame with MASTER_CMD's ID from the bus", FaultCode::kForeignSender, 0x100, Mode::kC, nothing,
       [](Rig& r) {
         r.extra.foreign_frames = 1;
         r.extra.foreign_id = 0x100;
       },
       1},
      {"slave answers only old commands", FaultCode::kSlaveTimeout, sub::kTimeoutStaleEcho, Mode::kT, nothing,
       [](Rig& r) { r.slave_verdict = E2eVerdict::kStaleEcho; }, 10 + 1},
  };
  return kCases;
}

TEST(SupervisorFaults, EachFaultLatchesWithSubCodeAndSafeOutputsInTheSameCycle) {
  std::set<FaultCode> raised;
  for (const FaultCase& fc : fault_cases()) {
    SCOPED_TRACE(fc.name);
    Rig r;
    fc.before(r);
    ASSERT_TRUE(r.go_active(fc.mode));
    const std::uint32_t start_cycle = r.last.status.cycle;
    fc.perturb(r);
    bool latched = false;
    for (int i = 0; i < 200; ++i) {
      const Outputs prev = r.last;
      // Moving perturbations: the master keeps going (tracking) each cycle.
      if (fc.code == FaultCode::kTracking) {
        r.master.pose(0) += 0.001;  // 1 m/s, under the master's 1.5 m/s bound
      }
      const Outputs o = r.step();
      if (o.status.state == State::kFault) {
        EXPECT_EQ(prev.status.state, State::kActive);
        EXPECT_TRUE(is_safe(o)) << "FAULT must give zero wrench and HOLD in the cycle it latches";
        EXPECT_EQ(o.status.fault, fc.code);
        EXPECT_EQ(o.status.fault_sub, fc.sub);
        EXPECT_EQ(o.status.fault_cycle, o.status.cycle);
        if (fc.max_cycles > 0) {
          EXPECT_LE(o.status.cycle - start_cycle, static_cast<std::uint32_t>(fc.max_cycles));
        }
        latched = true;
        break;
      }
    }
    ASSERT_TRUE(latched);
    raised.insert(r.last.status.fault);
    // Latched: stays FAULT with the first cause, safe, whatever else happens.
    r.send_slave = false;
    const Outputs later = r.run(50);
    EXPECT_EQ(later.status.state, State::kFault);
    EXPECT_EQ(later.status.fault, fc.code);
    EXPECT_EQ(later.status.fault_sub, fc.sub);
    EXPECT_TRUE(is_safe(later));
  }
  // Every code of CONTROL_SPEC 6 but PARAM_INVALID (its own test below) and
  // MASTER_AUTH / SLAVE_AUTH (no frame can fail a MAC before authentication exists).
  for (std::size_t c = 2; c < kFaultCodeCount; ++c) {
    if (c == static_cast<std::size_t>(FaultCode::kMasterAuth) || c == static_cast<std::size_t>(FaultCode::kSlaveAuth)) {
      continue;
    }
    EXPECT_EQ(raised.count(static_cast<FaultCode>(c)), 1U) << "fault code " << c << " raised by no test";
  }
}

TEST(SupervisorFaults, TimeoutDetectedWithinTimeoutPlusOneCycle) {
  // Last valid slave frame at cycle k0; default timeout 10 ms = 10 cycles.
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kU));
  const std::uint32_t k0 = r.last.status.cycle;
  r.send_slave = false;
  ASSERT_TRUE(r.run_until_state(State::kFault, 100));
  EXPECT_EQ(r.last.status.fault, FaultCode::kSlaveTimeout);
  EXPECT_GT(r.last.status.fault_cycle - k0, 10U);  // not before the timeout
  EXPECT_LE(r.last.status.fault_cycle - k0, 11U);  // within timeout + one cycle
}

TEST(SupervisorFaults, InvalidParametersStayInFaultAndNeverEngage) {
  Params p = default_params();
  p.gains.K_x = -1.0;
  Rig r(p);
  const Outputs o = r.step();
  EXPECT_EQ(o.status.state, State::kFault);
  EXPECT_EQ(o.status.fault, FaultCode::kParamInvalid);
  EXPECT_EQ(o.status.fault_sub, 0x1000 | param_index("gains.K_x"));
  EXPECT_TRUE(is_safe(o));
  r.master.deadman = false;
  r.request(RequestKind::kReset);
  r.step();
  r.master.deadman = true;
  r.request(RequestKind::kEngage, Mode::kT);
  const Outputs after = r.run(50);
  EXPECT_EQ(after.status.state, State::kFault);
  EXPECT_EQ(after.status.fault, FaultCode::kParamInvalid);
}

TEST(SupervisorFaults, LoaderErrorIsTheSubCode) {
  Rig r(default_params(), sub::kParamImageCrc);
  const Outputs o = r.step();
  EXPECT_EQ(o.status.fault, FaultCode::kParamInvalid);
  EXPECT_EQ(o.status.fault_sub, sub::kParamImageCrc);
}

TEST(SupervisorFaults, CrossFieldRuleViolationIsParamInvalid) {
  Params p = default_params();
  p.e2e.bad_max = p.e2e.window;  // rule e2e_window: bad_max < window
  Rig r(p);
  const Outputs o = r.step();
  EXPECT_EQ(o.status.fault, FaultCode::kParamInvalid);
  EXPECT_EQ(o.status.fault_sub & 0xF000, 0x2000);
}

TEST(SupervisorFaults, FirstCauseIsKept) {
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.slave.node_fault = true;
  r.slave.node_fault_code = 9;
  r.step();
  r.loop_overruns += 100;
  r.send_master = false;
  const Outputs o = r.run(30);
  EXPECT_EQ(o.status.fault, FaultCode::kSlaveNodeFault);
  EXPECT_EQ(o.status.fault_sub, 9);
}

// ------------------------------------------------------------------ other rules

TEST(Supervisor, AbsentNodeInIdleIsReportedNotLatched) {
  Rig r;
  r.step();
  r.send_slave = false;
  const Outputs o = r.run(50);
  EXPECT_EQ(o.status.state, State::kIdle);
  EXPECT_EQ(o.status.absent_mask, node_bit(Node::kSlave));
  EXPECT_EQ(o.status.fault, FaultCode::kNone);
  r.send_slave = true;
  const Outputs back = r.step();
  EXPECT_EQ(back.status.absent_mask, 0);
  EXPECT_EQ(back.status.state, State::kIdle);
}

TEST(Supervisor, NodeNeverSeenIsAbsentFromBoot) {
  Rig r;
  r.send_master = false;
  const Outputs o = r.run(3);
  EXPECT_EQ(o.status.absent_mask, node_bit(Node::kMaster));
  EXPECT_EQ(o.status.master_age_us, std::numeric_limits<std::uint32_t>::max());
}

TEST(Supervisor, RequestsAreEdgesConsumedOnce) {
  // The same OPERATOR_CMD repeated (same seq) after a disengage must not
  // engage again.
  Rig r;
  r.step();
  r.repeat_op_ = true;
  r.request(RequestKind::kEngage, Mode::kT);
  r.step();
  EXPECT_EQ(r.last.status.state, State::kEngage);
  r.master.deadman = false;
  r.step();
  EXPECT_EQ(r.last.status.state, State::kIdle);
  r.master.deadman = true;
  const Outputs o = r.run(20);
  EXPECT_EQ(o.status.state, State::kIdle) << "a repeated request re-engaged";
}

TEST(Supervisor, RequestFromBeforeTheBootIsRefused) {
  // Restart into control: an engage frame still on the bus when the box boots
  // was made for the previous boot's Session: refused however long it repeats
  // (v2; the v1 baseline lasted one cycle).
  CoreBoot boot;
  boot.session = 0x1111222233334444ULL;
  Rig r(default_params(), 0, boot);
  r.session = 0x9999888877776666ULL;  // the previous boot's
  r.repeat_op_ = true;
  r.request(RequestKind::kEngage, Mode::kT);
  const Outputs o = r.run(20);
  EXPECT_EQ(o.status.state, State::kIdle);
  EXPECT_EQ(o.status.event, Event::kRefusedSession);
  EXPECT_EQ(o.status.console_seq_valid, 0) << "a refused request is not consumed";
}

TEST(Supervisor, StaleFramesDoNotFeedTheWatchdog) {
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.slave_verdict = E2eVerdict::kStale;  // repeated counter: not new, not bad
  ASSERT_TRUE(r.run_until_state(State::kFault, 50));
  EXPECT_EQ(r.last.status.fault, FaultCode::kSlaveTimeout);
}

TEST(Supervisor, BadFramesBelowTheBoundAreTolerated) {
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  for (int i = 0; i < 5; ++i) {  // 5 bad of the last 100 is the bound, not above it
    r.master_verdict = E2eVerdict::kBadLength;
    r.step();
    r.master_verdict = E2eVerdict::kValid;
    r.run(3);
  }
  EXPECT_EQ(r.last.status.state, State::kActive);
  EXPECT_EQ(r.last.status.e2e_bad_total, 5U);
}

TEST(Supervisor, ClampedDtCountsTheMissedPeriodsFromTheCoreClock) {
  Rig r;
  r.step();
  r.now_us += 5000;  // a 6 ms cycle, clamped to 2 ms: the periods of 2..6 ms were missed
  Outputs o = r.step();
  EXPECT_EQ(o.status.missed_deadlines, 5U);
  EXPECT_TRUE(o.status.limit_flags & kLimitDtClamped);
  r.now_us -= 800;  // a 0.2 ms cycle, clamped to 0.5 ms: one missed deadline
  o = r.step();
  EXPECT_EQ(o.status.missed_deadlines, 6U);
  // The loop reports the same ticks: the larger of the two counts, never the sum.
  r.now_us += 3000;  // 4 ms: 3 missed by the core's clock
  r.loop_overruns += 3;
  o = r.step();
  EXPECT_EQ(o.status.missed_deadlines, 9U);
}

TEST(Supervisor, RampReachesOneThenActive) {
  Rig r;
  r.step();
  r.request(RequestKind::kEngage, Mode::kU);
  double prev_s = -1.0;
  bool ramped = false;
  for (int i = 0; i < 1000 && r.last.status.state != State::kActive; ++i) {
    const Outputs o = r.step();
    if (o.status.phase == EngagePhase::kRamp) {
      EXPECT_GE(o.status.ramp_s, prev_s);
      EXPECT_TRUE(o.slave.enable);
      prev_s = o.status.ramp_s;
      ramped = true;
    } else if (o.status.phase == EngagePhase::kAlign) {
      EXPECT_FALSE(o.slave.enable) << "slave on HOLD during alignment";
      EXPECT_TRUE(o.master.enable);
    }
  }
  EXPECT_TRUE(ramped);
  EXPECT_EQ(r.last.status.state, State::kActive);
  EXPECT_EQ(r.last.status.mode, Mode::kU);
  EXPECT_DOUBLE_EQ(r.last.status.ramp_s, 1.0);
}

TEST(Supervisor, AlignmentSpringPullsTheHandleTowardTheSlaveYaw) {
  Rig r;
  r.step();
  r.master.pose(3) = 0.4;  // handle 0.4 rad CCW of the blade
  r.request(RequestKind::kEngage, Mode::kT);
  const Outputs o = r.run(200);  // rate limit reached, spring saturated or not
  ASSERT_EQ(o.status.phase, EngagePhase::kAlign);
  EXPECT_LT(o.master.wrench(3), 0.0);                 // torque turns it back (clockwise)
  EXPECT_NEAR(o.master.wrench(3), -0.5 * 0.4, 1e-9);  // K_align * err
  EXPECT_EQ(o.master.wrench.head<3>().norm(), 0.0);
  EXPECT_FALSE(o.slave.enable);
}

TEST(Supervisor, YawIsUnwrappedAcrossPi) {
  // The master handle turns through +pi: reported yaw jumps from ~pi to ~-pi but
  // the core's continuous yaw does not, so no step fault and a smooth law.
  Rig r;
  r.master.pose(3) = 3.1;
  r.slave.pose(3) = 3.1;
  ASSERT_TRUE(r.go_active(Mode::kT));
  for (int i = 0; i < 100; ++i) {
    double a = 3.1 + 0.002 * i;  // 2 rad/s
    r.master.pose(3) = wrap(a);
    r.master.vel(3) = 2.0;
    r.slave.pose(3) = wrap(a);
    r.step();
  }
  EXPECT_EQ(r.last.status.state, State::kActive) << static_cast<int>(r.last.status.fault);
  EXPECT_NEAR(r.last.trace.p_sd(3), 3.1 + 0.002 * 99, 1e-9);
}

// ------------------------------------------------------------------ v2: CONTROL_SPEC 7, the box's side
// Each test below fails on the v1 core (which dropped Enabled, took any echo,
// any Session and any changed Seq, and judged a stall's frames first).

/// Steps until the phase is `ph` (true) or `max` cycles ran.
bool run_until_phase(Rig& r, EngagePhase ph, int max = 2000) {
  for (int i = 0; i < max; ++i) {
    if (r.step().status.phase == ph) {
      return true;
    }
  }
  return false;
}

TEST(SupervisorV2, EngageGuardUsesOnlyStatesThatAnswerARecentCommand) {
  const std::int32_t max_age = static_cast<std::int32_t>(default_params().e2e.echo_max_age);
  for (const bool master : {true, false}) {
    for (const std::int32_t age : {0, 1, max_age, max_age + 1, 200}) {
      SCOPED_TRACE(std::string(master ? "master" : "slave") + " echo age " + std::to_string(age));
      Rig r;
      (master ? r.master_echo_age : r.slave_echo_age) = age;
      r.run(3);
      EXPECT_EQ(r.last.status.absent_mask, 0) << "any age keeps a node present in IDLE";
      r.request(RequestKind::kEngage, Mode::kT);
      const Outputs o = r.step();
      const bool fresh = age >= 1 && age <= max_age;
      EXPECT_EQ(o.status.state, fresh ? State::kEngage : State::kIdle);
      if (!fresh) {
        EXPECT_EQ(o.status.event, master ? Event::kRefusedMasterNoEcho : Event::kRefusedSlaveNoEcho);
      }
      EXPECT_EQ(master ? o.status.master_fresh : o.status.slave_fresh, fresh);
    }
  }
}

TEST(SupervisorV2, ResetJudgesTheDeadmanOnAFreshState) {
  Rig r;
  reach(r, State::kFault);
  r.master_echo_age = 9;  // a replay of an old "deadman released" state
  r.step();
  r.request(RequestKind::kReset);
  EXPECT_EQ(r.step().status.event, Event::kResetRefusedDeadman);
  EXPECT_EQ(r.last.status.state, State::kFault);
  r.master_echo_age = 1;
  r.step();
  r.request(RequestKind::kReset);
  EXPECT_EQ(r.step().status.event, Event::kResetAccepted);
}

TEST(SupervisorV2, CaptureAndRampWaitForTheSlavesAcknowledgement) {
  Rig r;
  r.step();
  r.request(RequestKind::kEngage, Mode::kT);
  ASSERT_TRUE(run_until_phase(r, EngagePhase::kAck));
  // ACK: the slave is commanded Enable = 1 with zero wrench, the master keeps
  // the alignment spring (no law output yet).
  EXPECT_TRUE(r.last.slave.enable);
  EXPECT_EQ(r.last.slave.wrench, Vec4::Zero());
  EXPECT_TRUE(r.last.master.enable);
  EXPECT_EQ(r.last.master.wrench.head<3>().norm(), 0.0);
  // The conforming slave answers that command with Enabled = 1; the box judges
  // it in the next cycle, captures and starts the ramp there.
  const Outputs o = r.step();
  EXPECT_EQ(o.status.phase, EngagePhase::kRamp);
  EXPECT_DOUBLE_EQ(o.status.ramp_s, 0.0);
}

TEST(SupervisorV2, NoAcknowledgementWithinTheWindowIsDisabledFault) {
  const Params p = default_params();
  const auto window_cycles = static_cast<std::uint32_t>(p.engage.enable_ack_ms * 1000U / p.loop.period_us);
  for (const bool master : {true, false}) {
    SCOPED_TRACE(master ? "master" : "slave");
    Rig r;
    r.step();
    (master ? r.master_enabled : r.slave_enabled) = 0;  // never acknowledges
    r.request(RequestKind::kEngage, Mode::kU);
    std::uint32_t edge = 0;
    bool slave_pushed = false;
    for (int i = 0; i < 3000 && r.last.status.state != State::kFault; ++i) {
      const Outputs o = r.step();
      const bool commanded = master ? o.master.enable : o.slave.enable;
      if (commanded && edge == 0) {
        edge = o.status.cycle;
      }
      slave_pushed = slave_pushed || o.slave.wrench != Vec4::Zero();
    }
    ASSERT_EQ(r.last.status.state, State::kFault);
    EXPECT_EQ(r.last.status.fault, master ? FaultCode::kMasterDisabled : FaultCode::kSlaveDisabled);
    EXPECT_EQ(r.last.status.fault_sub, sub::kDisabledNoAck);
    ASSERT_NE(edge, 0U);
    EXPECT_EQ(r.last.status.fault_cycle - edge, window_cycles + 1U) << "the first cycle past the window";
    EXPECT_FALSE(slave_pushed) << "without the acknowledgement nothing is ramped";
    EXPECT_TRUE(is_safe(r.last));
  }
}

TEST(SupervisorV2, ANodeStillEnabledWhileCommandedZeroBlocksEngageThenFaults) {
  const Params p = default_params();
  const auto hold_cycles = static_cast<int>(p.engage.block_hold_ms * 1000U / p.loop.period_us);
  Rig r;
  r.run(30);            // past enable_ack_ms since boot's Enable = 0
  r.slave_enabled = 1;  // ignores HOLD and says so
  r.step();
  r.request(RequestKind::kEngage, Mode::kT);
  EXPECT_EQ(r.step().status.event, Event::kRefusedSlaveEnabled);
  EXPECT_EQ(r.last.status.blocked_by, Event::kRefusedSlaveEnabled);
  r.slave_enabled = -1;  // behaves again: still blocked for block_hold_ms after the last such state
  r.run(hold_cycles - 5);
  r.request(RequestKind::kEngage, Mode::kT);
  EXPECT_EQ(r.step().status.event, Event::kRefusedSlaveEnabled);
  r.run(10);
  EXPECT_EQ(r.last.status.blocked_by, Event::kNone);
  r.request(RequestKind::kEngage, Mode::kT);
  EXPECT_EQ(r.step().status.state, State::kEngage);
  // In ENGAGE the slave is commanded 0 during alignment: Enabled = 1 now is a fault.
  r.slave_enabled = 1;
  const Outputs o = r.step();
  EXPECT_EQ(o.status.state, State::kFault);
  EXPECT_EQ(o.status.fault, FaultCode::kSlaveDisabled);
  EXPECT_EQ(o.status.fault_sub, sub::kDisabledStillEnabled);
  // Cause gone only when it reports Enabled = 0 again, for block_hold_ms.
  r.master.deadman = false;
  r.request(RequestKind::kReset);
  EXPECT_EQ(r.step().status.event, Event::kResetRefusedCause);
  r.slave_enabled = -1;
  r.run(hold_cycles + 2);
  r.request(RequestKind::kReset);
  EXPECT_EQ(r.step().status.event, Event::kResetAccepted);
}

TEST(SupervisorV2, DeadmanAndEnablingChainAreJudgedBeforeTheEnabledBit) {
  {
    Rig r;  // the operator lets go: the master drops its force in the same frame
    ASSERT_TRUE(r.go_active(Mode::kU));
    r.master.deadman = false;
    r.master_enabled = 0;
    const Outputs o = r.step();
    EXPECT_EQ(o.status.state, State::kIdle);
    EXPECT_EQ(o.status.event, Event::kDeadmanReleased);
    EXPECT_TRUE(is_safe(o));
  }
  {
    Rig r;  // the robot's e-stop: its safety controller stops it and reports the chain open
    ASSERT_TRUE(r.go_active(Mode::kC));
    r.slave.chain_closed = false;
    r.slave_enabled = 0;
    const Outputs o = r.step();
    EXPECT_EQ(o.status.state, State::kIdle);
    EXPECT_EQ(o.status.event, Event::kEnablingChainOpen);
    EXPECT_EQ(o.status.fault, FaultCode::kNone);
    EXPECT_TRUE(is_safe(o));
    EXPECT_FALSE(o.status.chain_closed);
    r.request(RequestKind::kEngage, Mode::kC);
    EXPECT_EQ(r.step().status.event, Event::kRefusedChainOpen) << "engage needs the chain closed";
    r.slave.chain_closed = true;
    r.slave_enabled = -1;
    r.step();
    r.request(RequestKind::kEngage, Mode::kC);
    EXPECT_EQ(r.step().status.state, State::kEngage);
  }
}

TEST(SupervisorV2, RequestsAreSessionBoundAndTheirSeqMustAdvanceWithinTheWindow) {
  CoreBoot boot;
  boot.session = 0xC0FFEE0012345678ULL;
  Rig r(default_params(), 0, boot);
  r.step();
  OperatorInput& op = r.pending_request();
  const auto send = [&](RequestKind k, std::uint16_t seq, std::uint64_t session, std::uint8_t console) {
    r.request(k, Mode::kT);
    op.seq = seq;
    op.session = session;
    op.console = console;
    return r.step();
  };
  // Another Session: refused, not consumed.
  Outputs o = send(RequestKind::kEngage, 7, 0x1ULL, 0);
  EXPECT_EQ(o.status.event, Event::kRefusedSession);
  EXPECT_EQ(o.status.console_seq_valid, 0);
  // The first request of a console in this session: new whatever its Seq.
  o = send(RequestKind::kEngage, 7, boot.session, 0);
  EXPECT_EQ(o.status.state, State::kEngage);
  EXPECT_EQ(o.status.console_seq[0], 7);
  EXPECT_EQ(o.status.console_seq_valid, 1);
  // DISENGAGE reusing Seq 7: honoured, the consumed Seq unchanged.
  o = send(RequestKind::kDisengage, 7, boot.session, 0);
  EXPECT_EQ(o.status.state, State::kIdle);
  EXPECT_EQ(o.status.event, Event::kDisengaged);
  EXPECT_EQ(o.status.console_seq[0], 7);
  // The engage of Seq 7 again: the same request, ignored (no re-engage).
  o = send(RequestKind::kEngage, 7, boot.session, 0);
  EXPECT_EQ(o.status.state, State::kIdle);
  // A Seq that does not advance (6) or jumps beyond seq_window: refused, not consumed.
  o = send(RequestKind::kEngage, 6, boot.session, 0);
  EXPECT_EQ(o.status.event, Event::kRefusedSeq);
  const auto window = static_cast<std::uint16_t>(default_params().engage.seq_window);
  o = send(RequestKind::kEngage, static_cast<std::uint16_t>(7 + window + 1), boot.session, 0);
  EXPECT_EQ(o.status.event, Event::kRefusedSeq);
  EXPECT_EQ(o.status.console_seq[0], 7);
  // Another console has its own Seq: its 7 is new.
  o = send(RequestKind::kEngage, 7, boot.session, 2);
  EXPECT_EQ(o.status.state, State::kEngage);
  EXPECT_EQ(o.status.console_seq[2], 7);
  EXPECT_EQ(o.status.console_seq_valid, 0x5);
  // DISENGAGE for another session and an old Seq: still honoured, Seq unchanged.
  o = send(RequestKind::kDisengage, 3, 0x2ULL, 2);
  EXPECT_EQ(o.status.state, State::kIdle);
  EXPECT_EQ(o.status.console_seq[2], 7);
  // A valid DISENGAGE moves the Seq.
  o = send(RequestKind::kDisengage, 8, boot.session, 2);
  EXPECT_EQ(o.status.console_seq[2], 8);
  // The 16-bit Seq wraps in serial arithmetic.
  o = send(RequestKind::kNone, 0xFFFF, boot.session, 3);
  EXPECT_EQ(o.status.console_seq[3], 0xFFFF);
  o = send(RequestKind::kEngage, 0x0000, boot.session, 3);
  EXPECT_EQ(o.status.state, State::kEngage) << "0xFFFF -> 0x0000 advances by one";
  // A PROFILE is session-bound and consumed like any other request.
  o = send(RequestKind::kDisengage, 9, boot.session, 2);
  o = send(RequestKind::kProfile, 10, 0x2ULL, 2);
  EXPECT_EQ(o.status.event, Event::kRefusedSession);
  EXPECT_EQ(o.status.console_seq[2], 9);
  o = send(RequestKind::kProfile, 10, boot.session, 2);
  EXPECT_EQ(o.status.event, Event::kProfileSelected);
  EXPECT_EQ(o.status.console_seq[2], 10);
}

TEST(SupervisorV2, AForeignSenderBlocksEngageForTheHoldAndFaultsWhileRunning) {
  const Params p = default_params();
  const auto hold_cycles = static_cast<int>(p.engage.block_hold_ms * 1000U / p.loop.period_us);
  Rig r;
  r.step();
  r.extra.foreign_frames = 1;
  r.extra.foreign_id = proto::kIdSlaveCmd;
  r.step();
  r.extra.foreign_frames = 0;
  EXPECT_TRUE(r.last.status.foreign);
  r.run(hold_cycles - 3);
  r.request(RequestKind::kEngage, Mode::kT);
  EXPECT_EQ(r.step().status.event, Event::kRefusedForeignSender);
  r.run(5);
  EXPECT_FALSE(r.last.status.foreign);
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.extra.foreign_frames = 1;
  r.extra.foreign_id = proto::kIdBoxStatus;
  const Outputs o = r.step();
  EXPECT_EQ(o.status.fault, FaultCode::kForeignSender);
  EXPECT_EQ(o.status.fault_sub, proto::kIdBoxStatus);
  EXPECT_TRUE(is_safe(o));
  r.extra.foreign_frames = 0;
  r.master.deadman = false;
  r.run(hold_cycles - 3);
  r.request(RequestKind::kReset);
  EXPECT_EQ(r.step().status.event, Event::kResetRefusedCause) << "cause gone: block_hold_ms without one";
  r.run(5);
  r.request(RequestKind::kReset);
  EXPECT_EQ(r.step().status.event, Event::kResetAccepted);
}

TEST(SupervisorV2, AfterAStallLoopOverrunIsJudgedFirst) {
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  // 50 ms without a cycle; the frames queued during it arrive as bad-looking
  // babble (more than a cycle judges): the stall is the cause, not the node.
  r.now_us += 49'000;
  r.extra.master.frames_overflow = 40;
  const Outputs o = r.step();
  r.extra.master.frames_overflow = 0;
  EXPECT_EQ(o.status.fault, FaultCode::kLoopOverrun);
  EXPECT_EQ(o.status.fault_sub, 49) << "missed deadlines counted from the core's own clock";
  // With an overrun bound above 49 the stall is no fault at all (the backlog is
  // the Box's to drop: see BoxV2.StallBacklogIsDroppedNotBad).
  Params lenient = default_params();
  lenient.loop.overrun_max = 50;  // the cell envelope's largest (5 % of the window)
  lenient.loop.overrun_window = 1000;
  Rig q(lenient);
  ASSERT_TRUE(q.go_active(Mode::kT));
  q.now_us += 49'000;
  EXPECT_EQ(q.step().status.state, State::kActive);
  EXPECT_EQ(q.last.status.missed_deadlines, 49U);
}

TEST(SupervisorV2, TheCycleCounterWrapsWithoutAFault) {
  CoreBoot boot;
  boot.cycle_origin = 0xFFFFFFFFU - 1500U;  // the wrap falls in ACTIVE, after the engage (~700 cycles)
  Rig r(default_params(), 0, boot);
  ASSERT_TRUE(r.go_active(Mode::kU));
  ASSERT_LT(r.last.status.cycle, 0xFFFFFFFFU);
  bool crossed = false;
  std::uint32_t prev = r.last.status.cycle;
  for (int i = 0; i < 2000; ++i) {
    const Outputs o = r.step();
    crossed = crossed || o.status.cycle < prev;
    prev = o.status.cycle;
    ASSERT_EQ(o.status.state, State::kActive)
        << "cycle " << o.status.cycle << " fault " << static_cast<int>(o.status.fault);
    ASSERT_TRUE(o.status.master_fresh && o.status.slave_fresh);
    ASSERT_EQ(o.status.master_echo_age, 1);
  }
  EXPECT_TRUE(crossed);
  r.request(RequestKind::kDisengage);
  EXPECT_EQ(r.step().status.state, State::kIdle);
  EXPECT_EQ(serial_diff(0x00000002U, 0xFFFFFFFEU), 4);
  EXPECT_EQ(serial_diff(0xFFFFFFFEU, 0x00000002U), -4);
}

TEST(SupervisorTable, ATransitionOutsideTheTableIsRefusedAndTheStateStays) {
  const State all[] = {State::kBoot, State::kIdle, State::kEngage, State::kActive, State::kFault};
  int legal = 0;
  for (const State from : all) {
    for (const State to : all) {
      bool listed = from == kResetTransition.from && to == kResetTransition.to;
      for (const Transition& t : kLegalTransitions) {
        listed = listed || (t.from == from && t.to == to);
      }
      const TransitionOutcome o = take_transition(from, to);
      EXPECT_EQ(o.legal, listed) << static_cast<int>(from) << " -> " << static_cast<int>(to);
      EXPECT_EQ(o.next, listed ? to : from) << static_cast<int>(from) << " -> " << static_cast<int>(to);
      legal += o.legal ? 1 : 0;
    }
  }
  EXPECT_EQ(legal, 10) << "CONTROL_SPEC 5: 9 in the table and the reset";
  EXPECT_FALSE(take_transition(State::kBoot, State::kActive).legal);
  EXPECT_FALSE(take_transition(State::kFault, State::kEngage).legal) << "out of FAULT only through IDLE";
  EXPECT_FALSE(take_transition(State::kActive, State::kEngage).legal);
}

TEST(SupervisorV2, NoPathTakesAnIllegalTransition) {
  for (const Row& row : rows()) {
    Rig r;
    reach(r, row.from);
    row.guards(r);
    row.event(r);
    EXPECT_EQ(r.core().illegal_transitions(), 0U)
        << row.name << ": the first was " << static_cast<int>(r.core().first_illegal_transition().from) << " -> "
        << static_cast<int>(r.core().first_illegal_transition().to);
  }
}

TEST(SupervisorV2, OldEchoesSayingEnabledZeroAreJudgedOnlyForCommandsAfterTheEdge) {
  for (const bool after_edge : {true, false}) {
    SCOPED_TRACE(after_edge ? "answers a command sent with Enable = 1" : "answers a command from before the edge");
    Rig r;
    ASSERT_TRUE(r.go_active(Mode::kT));
    const std::uint32_t c = r.core().next_cycle();
    r.extra.slave.has_stale = true;
    r.extra.slave.stale_enabled = false;
    r.extra.slave.stale_echo_cycle = after_edge ? c - 10U : c - 5000U;
    const Outputs o = r.step();
    r.extra.slave.has_stale = false;
    EXPECT_EQ(o.status.state, after_edge ? State::kFault : State::kActive);
    if (after_edge) {
      EXPECT_EQ(o.status.fault, FaultCode::kSlaveDisabled);
      EXPECT_EQ(o.status.fault_sub, sub::kDisabledDropped);
    }
  }
  // The master's old frame with the deadman released: IDLE, judged first.
  Rig r;
  ASSERT_TRUE(r.go_active(Mode::kT));
  r.extra.master.has_stale = true;
  r.extra.master.stale_enabled = false;
  r.extra.master.stale_deadman = false;
  r.extra.master.stale_echo_cycle = r.core().next_cycle() - 10U;
  const Outputs o = r.step();
  EXPECT_EQ(o.status.state, State::kIdle);
  EXPECT_EQ(o.status.event, Event::kDeadmanReleased);
}

}  // namespace
}  // namespace cutbox
