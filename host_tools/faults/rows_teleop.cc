// The fault matrix's teleoperation rows (CONTROL_SPEC 8): a node that goes
// silent while the operator is clutched, a tare with the blade in the clay, an
// engage that ends a running tare. The clutch is the master's Buttons bit 0,
// set in its state frames (resealed by the master: a node reporting a button).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "faults/matrix.h"
#include "faults/rows.h"

namespace cutbox::faults {
namespace {

/// Cycles the clutch is held before the row's node goes silent: past the
/// debounce, so the box is in CLUTCH when it does.
constexpr int kClutchedCycles = 60;

/// The master reports the clutch held; after kClutchedCycles of it, the frames
/// of `silent_id` are lost.
std::function<bool(CanFrame&)> clutch_then_silent(std::uint32_t silent_id) {
  auto n = std::make_shared<int>(0);
  return [n, silent_id](CanFrame& f) {
    if (f.id == proto::kIdMasterState) {
      ++*n;
      edit_state(f, [](DeviceState& s) { s.buttons = kButtonClutch; });
    }
    return !(*n > kClutchedCycles && f.id == silent_id);
  };
}

/// A post check: the box reported Phase CLUTCH before the fault.
void was_clutched(Result& r, const Bench& b, std::uint32_t inj) {
  const CycleRecord* c =
      first_record(b, inj, [](const CycleRecord& rec) { return rec.status.phase == EngagePhase::kClutch; });
  if (c == nullptr) {
    post_fail(r, "the box never reported Phase CLUTCH");
    return;
  }
  r.note = "Phase CLUTCH from cycle " + std::to_string(since(c->status.cycle, inj)) +
           " after the injection (debounce); the node goes silent " + std::to_string(kClutchedCycles) +
           " master frames after it; the watchdog runs as in ACTIVE (CONTROL_SPEC 8)";
}

}  // namespace

std::vector<Row> teleop_rows() {
  RowList v;
  const Bounds bound;
  v.section(Section::kTeleop);
  v.push_back(active_row(
      "clutch, then the master silent",
      "the master reports the clutch held (Buttons bit 0), then its MASTER_STATE frames are lost", Mode::kU,
      fault(FaultCode::kMasterTimeout, sub::kTimeoutSilent, kClutchedCycles + bound.t_m + 2),
      [](Bench& b) { b.to_box = clutch_then_silent(proto::kIdMasterState); }, 300, 0, was_clutched));
  v.push_back(active_row(
      "clutch, then the slave silent", "the master reports the clutch held, then the SLAVE_STATE frames are lost",
      Mode::kC, fault(FaultCode::kSlaveTimeout, sub::kTimeoutSilent, kClutchedCycles + bound.t_s + 2),
      [](Bench& b) { b.to_box = clutch_then_silent(proto::kIdSlaveState); }, 300, 0, was_clutched));
  {
    Row row{"tare with the blade in the clay",
            "TARE requested in IDLE with the slave 4 mm deep (its state reports z -4 mm and the clay's 1.2 N)",
            idle_event(Event::kRefusedTareContact, 2), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.to_box = [](CanFrame& f) {
        if (f.id == proto::kIdSlaveState) {
          edit_state(f, [](DeviceState& s) {
            s.pose(2) = -0.004;
            s.wrench(2) = 1.2;
          });
        }
        return true;
      };
      b.run(10);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kTare);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().tare_valid || b.status().tare_running) {
        post_fail(r, "a bias was taken, or the tare still runs");
      }
      r.note = "refused at the request: no bias, nothing averaged (CONTROL_SPEC 8: free air only)";
    };
    v.push_back(row);
  }
  {
    Row row{"engage during a tare", "TARE requested in IDLE (free air), ENGAGE T 20 cycles into its tare.ms",
            no_fault(State::kActive), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kTare);
      b.run(20);
      const bool running = b.status().tare_running;
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(1500);
      judge_bus(r, ex, b, inj);
      if (!running) {
        post_fail(r, "the tare was not running when the ENGAGE came");
      } else if (b.status().tare_valid ||
                 first_record(b, inj, [](const CycleRecord& c) { return c.status.event == Event::kTareDone; })) {
        post_fail(r, "the tare completed: an ENGAGE must abort it");
      }
      r.note = "the ENGAGE aborts the tare (no bias taken) and is judged as usual: ACTIVE";
    };
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
