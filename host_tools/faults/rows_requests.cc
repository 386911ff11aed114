// The fault matrix's supervisor and request rows: the deadman released (ACTIVE,
// ENGAGE), a request on the wrong bus, replayed, with an old or reused Seq or for
// another Session.
#include "faults/rows.h"

#include <cstdint>
#include <string>
#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {

std::vector<Row> request_rows() {
  RowList v;
  const Bounds bound;
  // ---- operator
  v.section(Section::kOperator);
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kDeadmanReleased;
    ex.max_latency = 1;
    v.push_back(active_row("deadman released", "the operator lets go of the enabling button", Mode::kC, ex,
                           [](Bench& b) { b.master.scripted_operator().set_deadman_release(b.master.time_s()); }));
  }
  // ---- the deadman in ENGAGE
  v.section(Section::kEngageDeadman);
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kDeadmanReleased;
    ex.max_latency = 1;
    Row row{"deadman released in ENGAGE", "the operator lets go 20 cycles after the engage request (align or ramp)", ex,
            nullptr, ""};
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(20);
      r.where = std::string(state_name(b.status().state)) + " U " + phase_name(b.status().phase);
      const std::uint32_t inj = next_cycle(b);
      b.master.scripted_operator().set_deadman_release(b.master.time_s());
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  // ---- a request on the slave bus
  v.section(Section::kRequests);
  {
    Row row{"OPERATOR_CMD on the slave bus",
            "an engage T request, Session and Seq right, on the slave bus (the console bus is the master bus)",
            no_fault(State::kIdle), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      const proto::OperatorView o = b.next_request(RequestKind::kEngage, Mode::kT);
      b.send_request(o, kBusSlave);
      b.run(100);
      judge_bus(r, ex, b, inj);
      const Status st = b.status();
      const std::uint32_t wrong = b.box.counters().rx_wrong_bus;
      if (st.event != Event::kNone || st.console_seq_valid != 0 || wrong == 0) {
        post_fail(r, "the request was not ignored");
      }
      // The same request on the console bus is taken: the bus alone refused it.
      b.send_request(o, b.box.console_iface());
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (!engaged) post_fail(r, "the same request on the console bus did not engage");
      r.note = "ignored (counted: RxWrongBus " + std::to_string(wrong) +
               ", Seq not consumed); the same request on the console bus then engages: " + (engaged ? "yes" : "NO");
    };
    v.push_back(row);
  }
  // ---- requests: Session and Seq
  {
    Row row{"request replayed after a box restart",
            "an engage T request recorded before a box restart (another Session) replayed as sent, in IDLE",
            idle_event(Event::kRefusedSession, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      CanFrame recorded;
      {
        Bench before;
        before.run(30);
        recorded = before.request(RequestKind::kEngage, Mode::kT);
        if (!before.run_until([&before] { return before.status().state == State::kActive; }, 1000)) {
          r.failure = "the recorded request did not engage its own boot";
          return;
        }
      }
      Setup s;
      s.box.session = kSession ^ 0x00F0F0F0F0F0F0F0ULL;  // the restarted box's Session
      Bench b(s);
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.send_frame(recorded, kBusMaster);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().console_seq_valid != 0) post_fail(r, "the refused request was consumed");
      b.request(RequestKind::kEngage, Mode::kT);  // made for this boot's Session
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (!engaged) post_fail(r, "a request for the new Session did not engage");
      r.note = std::string("not consumed; a request for the new Session (BOX_STATUS page 1) then engages: ") +
               (engaged ? "yes" : "NO") + ". v1 engaged on the replay (the boot baseline lasted one cycle)";
    };
    v.push_back(row);
  }
  {
    Row row{"request replayed within the session",
            "engage T refused (enabling chain open, the request consumed); the chain closes; the same frame "
            "replayed",
            no_fault(State::kIdle), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.slave.set_chain_closed(false);
      b.run(5);
      const CanFrame recorded = b.request(RequestKind::kEngage, Mode::kT);
      b.run(5);
      const Event refused = b.status().event;
      b.slave.set_chain_closed(true);
      b.run(50);
      r.where = std::string("IDLE, ") + event_name(refused);
      const std::uint32_t inj = next_cycle(b);
      b.send_frame(recorded, kBusMaster);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (refused != Event::kRefusedChainOpen || b.status().event != refused) {
        post_fail(r, "the replay was not ignored silently");
      }
      b.request(RequestKind::kEngage, Mode::kT);  // the operator asks again: Seq + 1
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (!engaged) post_fail(r, "a new request did not engage");
      r.note = std::string("the same Seq is a repeat: ignored, the event stays ") + event_name(refused) +
               "; a new request (Seq + 1) then engages: " + (engaged ? "yes" : "NO");
    };
    v.push_back(row);
  }
  {
    Row row{"request with an old Seq", "engage T, then DISENGAGE (Seq + 1): the engage frame replayed (Seq behind)",
            idle_event(Event::kRefusedSeq, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      const CanFrame recorded = b.request(RequestKind::kEngage, Mode::kT);
      if (!b.run_until([&b] { return b.status().state == State::kActive; }, 1000)) {
        r.failure = "engage failed";
        return;
      }
      b.run(50);
      b.request(RequestKind::kDisengage);
      b.run(20);
      r.where = std::string(state_name(b.status().state)) + ", " + event_name(b.status().event);
      const std::uint32_t inj = next_cycle(b);
      b.send_frame(recorded, kBusMaster);
      b.run(100);
      judge_bus(r, ex, b, inj);
      r.note = "Seq " + std::to_string(b.status().console_seq[0]) + " kept (not consumed)";
    };
    v.push_back(row);
  }
  for (int kind = 0; kind < 2; ++kind) {
    Row row{kind == 0 ? "DISENGAGE with a reused Seq" : "DISENGAGE for another Session",
            kind == 0 ? "DISENGAGE carrying the Seq of the engage request already consumed"
                      : "DISENGAGE with Seq + 1 made for another Session",
            idle_event(Event::kDisengaged, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, kind](Result& r) {
      Bench b;
      if (!to_active(b, Mode::kT, r)) {
        return;
      }
      const std::uint16_t seq = b.status().console_seq[0];
      const std::uint32_t inj = next_cycle(b);
      proto::OperatorView o = b.next_request(RequestKind::kDisengage);
      if (kind == 0) {
        o.seq = seq;
      } else {
        o.session ^= 1U;
      }
      b.send_request(o, b.box.console_iface());
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().console_seq[0] != seq) post_fail(r, "the DISENGAGE moved the consumed Seq");
      r.note = std::string("honoured (it can only make the box safer); consumed Seq ") + std::to_string(seq) + " -> " +
               std::to_string(b.status().console_seq[0]) + " (unchanged)" +
               (kind == 0 ? ". v1 dropped it silently" : "");
    };
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
