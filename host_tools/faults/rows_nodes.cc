// The fault matrix's device-node rows: a node reporting a fault, absent at engage,
// ignoring HOLD, never acknowledging or dropping Enable, its enabling chain open.
#include "faults/rows.h"

#include <cstdint>
#include <string>
#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {

std::vector<Row> node_rows() {
  RowList v;
  const Bounds bound;
  // ---- node faults
  v.section(Section::kNodeFaults);
  v.push_back(active_row("master node fault", "the master reports NodeFault = 1, code 0x42", Mode::kT,
                         fault(FaultCode::kMasterNodeFault, 0x42, 1),
                         [](Bench& b) { b.master.set_node_fault(true, 0x42); }));
  v.push_back(active_row("slave node fault", "the slave reports NodeFault = 1, code 0x17", Mode::kC,
                         fault(FaultCode::kSlaveNodeFault, 0x17, 1),
                         [](Bench& b) { b.slave.set_node_fault(true, 0x17); }));
  // ---- IDLE: absent nodes, node fault at engage
  v.section(Section::kAbsentAtEngage);
  for (int who = 0; who < 2; ++who) {
    Outcome ex;
    ex.kind = Expect::kAbsent;
    ex.absent_mask = who == 0 ? node_bit(Node::kMaster) : node_bit(Node::kSlave);
    ex.event = who == 0 ? Event::kRefusedMasterAbsent : Event::kRefusedSlaveAbsent;
    Row row{who == 0 ? "master absent at engage" : "slave absent at engage",
            std::string(who == 0 ? "the master" : "the slave") + " never sends; engage T requested in IDLE", ex,
            nullptr, ""};
    row.run = [ex, who](Result& r) {
      Bench b;
      const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
      b.to_box = [id](CanFrame& f) { return f.id != id; };
      b.run(30);
      r.where = std::string(state_name(b.status().state));
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kRefusedSlaveNodeFault;
    Row row{"slave node fault at engage", "the slave reports a fault in IDLE; engage U requested", ex, nullptr, ""};
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.slave.set_node_fault(true, 0x21);
      b.run(5);
      r.where = std::string(state_name(b.status().state));
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  // ---- a node ignoring HOLD
  v.section(Section::kEnable);
  for (int who = 0; who < 2; ++who) {
    Setup s;
    (who == 0 ? s.master_bad : s.slave_bad).ignore_hold = true;
    const Event e = who == 0 ? Event::kRefusedMasterEnabled : Event::kRefusedSlaveEnabled;
    Row row = idle_row(
        who == 0 ? "master ignores HOLD at engage" : "slave ignores HOLD at engage",
        std::string(who == 0 ? "the master" : "the slave") +
            " keeps applying while commanded Enable = 0 and says so (Enabled = 1); engage T requested",
        s, idle_event(e, 0), [](Bench&) {}, kNoNodeCheck,
        [who, e](Result& r, Bench& b, std::uint32_t) {
          const Status& st = b.status();
          if ((who == 0 ? !st.master_enabled : !st.slave_enabled) || st.blocked_by != e) {
            post_fail(r, "BOX_STATUS does not show the node enabled / blocking");
          }
          r.note = std::string("BOX_STATUS ") + (who == 0 ? "MasterEnabled" : "SlaveEnabled") + " = 1, BlockedBy " +
                   event_name(st.blocked_by) +
                   "; the box cannot stop a node that ignores HOLD (only its hardware e-stop "
                   "can): its commands stay zero / HOLD (checked), the node is not";
        });
    v.push_back(row);
  }
  {
    Row row{"slave Enabled on HOLD in ENGAGE",
            "2 cycles after the engage request (ALIGN, the slave commanded Enable = 0), every SLAVE_STATE reports "
            "Enabled = 1 (its HOLD failed)",
            fault(FaultCode::kSlaveDisabled, sub::kDisabledStillEnabled, 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(2);
      r.where = std::string(state_name(b.status().state)) + " T " + phase_name(b.status().phase);
      const std::uint32_t inj = next_cycle(b);
      b.to_box = enabled_on(proto::kIdSlaveState, true);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  // ---- the enable acknowledgement
  for (int who = 0; who < 2; ++who) {
    const FaultCode code = who == 0 ? FaultCode::kMasterDisabled : FaultCode::kSlaveDisabled;
    Row row{who == 0 ? "master never acknowledges Enable" : "slave never acknowledges Enable",
            std::string("from the engage request on every ") + (who == 0 ? "MASTER_STATE" : "SLAVE_STATE") +
                " reports Enabled = 0 (its drive never releases); latency from the box's first Enable = 1 to it",
            fault(code, sub::kDisabledNoAck, bound.ack + 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, who](Result& r) {
      Bench b;
      b.run(30);
      const std::uint32_t req = next_cycle(b);
      b.to_box = enabled_on(who == 0 ? proto::kIdMasterState : proto::kIdSlaveState, false);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(200);
      const CycleRecord* edge =
          first_record(b, req, [who](const CycleRecord& c) { return who == 0 ? c.master.enable : c.slave.enable; });
      if (edge == nullptr) {
        r.failure = "the box never commanded Enable = 1";
        return;
      }
      r.where = std::string("ENGAGE U ") + (who == 0 ? "ALIGN" : "ACK");
      judge_bus(r, ex, b, edge->status.cycle);
      if (who == 1) {
        // Until the acknowledgement the slave gets Enable = 1 with a zero wrench and the ramp does not start.
        bool zero = true;
        for (const CycleRecord& c : b.records) {
          zero = zero && (since(c.status.cycle, edge->status.cycle) < 0 || c.status.state != State::kEngage ||
                          (c.slave.wrench == Vec4::Zero() && c.status.phase == EngagePhase::kAck));
        }
        if (!zero) post_fail(r, "the slave got a wrench, or the ramp started, without its acknowledgement");
        r.note = std::string("in ACK the slave gets Enable = 1 with a zero wrench and the ramp waits: ") +
                 (zero ? "yes" : "NO");
      }
    };
    v.push_back(row);
  }
  for (int who = 0; who < 2; ++who) {
    const FaultCode code = who == 0 ? FaultCode::kMasterDisabled : FaultCode::kSlaveDisabled;
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    v.push_back(active_row(who == 0 ? "master drops Enabled" : "slave drops Enabled",
                           std::string("every ") + (who == 0 ? "MASTER_STATE" : "SLAVE_STATE") +
                               " reports Enabled = 0 while the box commands Enable = 1 (the node went safe by itself)",
                           who == 0 ? Mode::kC : Mode::kT, fault(code, sub::kDisabledDropped, 0),
                           [id](Bench& b) { b.to_box = enabled_on(id, false); }));
  }
  v.push_back(active_row(
      "deadman released, master drops its force",
      "the operator lets go; from then on every MASTER_STATE reports Deadman = 0 and Enabled = 0 together", Mode::kU,
      idle_event(Event::kDeadmanReleased, 1),
      [](Bench& b) {
        b.master.scripted_operator().set_deadman_release(b.master.time_s());
        b.to_box = [](CanFrame& f) {
          if (f.id == proto::kIdMasterState) {
            edit_view(f, [](proto::StateView& s) { s.enabled = s.enabled && s.state.deadman; });
          }
          return true;
        };
      },
      300, 0,
      [](Result& r, Bench& b, std::uint32_t inj) {
        const CycleRecord* ev =
            first_record(b, inj, [](const CycleRecord& c) { return c.status.event == Event::kDeadmanReleased; });
        if (ev != nullptr && ev->status.master_enabled) post_fail(r, "the master still reported Enabled = 1");
        r.note = "the deadman is judged before the Enabled bit: IDLE, not MASTER_DISABLED (CONTROL_SPEC 7)";
      }));
  // ---- the enabling chain
  v.push_back(active_row(
      "enabling chain opens",
      "the slave's enabling chain opens (e-stop): the robot stops itself, "
      "reports ChainClosed = 0 and Enabled = 0",
      Mode::kT, idle_event(Event::kEnablingChainOpen, 1), [](Bench& b) { b.slave.set_chain_closed(false); }, 300, 0,
      [](Result& r, Bench& b, std::uint32_t inj) {
        const CycleRecord* ev =
            first_record(b, inj, [](const CycleRecord& c) { return c.status.event == Event::kEnablingChainOpen; });
        if (ev != nullptr && ev->status.slave_enabled) post_fail(r, "the slave still reported Enabled");
        r.note = "judged before the Enabled bit: IDLE, not SLAVE_DISABLED; BOX_STATUS ChainClosed = " +
                 std::to_string(b.status().chain_closed ? 1 : 0);
      }));
  v.push_back(idle_row("enabling chain open at engage",
                       "the slave's enabling chain is open in IDLE; engage T requested", Setup{},
                       idle_event(Event::kRefusedChainOpen, 0), [](Bench& b) {
                         b.slave.set_chain_closed(false);
                         b.run(5);
                       }));
  return v.take();
}

}  // namespace cutbox::faults
