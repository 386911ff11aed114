// The fault matrix's teleoperation rows (CONTROL_SPEC 8): a node that goes
// silent while the operator is clutched, a tare with the blade in the clay, an
// engage that ends a running tare, a profile outside the envelope, a profile
// (its scales) requested while ACTIVE. The clutch is the master's Buttons bit 0,
// set in its state frames (resealed by the master: a node reporting a button).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cutbox/param_image.h"
#include "cutbox/profiles.h"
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

/// The index of `key` among a profile's values.
std::size_t profile_value_index(const char* key) {
  for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
    if (std::string(kParamInfo[kProfileFields[j]].key) == key) {
      return j;
    }
  }
  return 0;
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
  {
    // CONTROL_SPEC 8: every profile of a cell image is held to the envelope.
    const std::size_t k_lm = profile_value_index("unicycle.K_lm");
    Row row{"a profile outside the envelope",
            "a cell image whose profile 1 sets unicycle.K_lm 1200 N/m (the envelope's bound 1000; profile 0 inside)",
            fault(FaultCode::kParamInvalid,
                  profile_subcode(1, static_cast<std::uint8_t>(kProfileReasonEnvelope + k_lm)), 0),
            nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, k_lm](Result& r) {
      Params p = default_params();
      set_profile(p, 1, "stiff", p);
      p.profile[0].value[k_lm] = 1200.0;
      p.profile[0].value[k_lm + 1] = 40.0;  // B_lm: the damping rule holds, the bound does not
      std::vector<std::uint8_t> img(kParamImageMaxSize);
      img.resize(encode_param_image(p, 0, img.data(), img.size()));
      Params booted = default_params();
      const std::uint16_t verdict = decode_param_image(img.data(), img.size(), &booted, nullptr);
      Bench b(booted, verdict);
      r.where = "BOOT";
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(100);
      judge_bus(r, ex, b, 1);  // injected before boot
      r.note = "the image decodes (loader verdict " + hex(verdict) + "); the boot judges each profile as the image";
    };
    v.push_back(row);
  }
  {
    Row row{"a profile (scales) change while ACTIVE",
            "PROFILE 1 (novice: sigma 0.75, phi 1.5) requested while ACTIVE in T", no_fault(State::kActive), nullptr,
            ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Params p = default_params();
      Params novice = p;
      novice.unicycle.K_lm = 800.0;
      novice.unicycle.B_lm = 20.2;
      novice.scaling.sigma = 0.75;
      novice.scaling.phi = 1.5;
      set_profile(p, 1, "novice", novice);
      Bench b(p);
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(1500);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      proto::OperatorView o = b.next_request(RequestKind::kProfile);
      o.arg = 1;
      b.send_request(o, b.box.console_iface());
      b.run(100);
      judge_bus(r, ex, b, inj);
      const CycleRecord* c =
          first_record(b, inj, [](const CycleRecord& rec) { return rec.status.event == Event::kRefusedNotIdle; });
      if (c == nullptr) {
        post_fail(r, "no REFUSED_NOT_IDLE for the PROFILE");
      } else if (b.status().profile != 0 || b.box.core().scales().sigma != 1.0) {
        post_fail(r, "the profile or the scales changed while ACTIVE");
      }
      r.note = "refused (REFUSED_NOT_IDLE), profile 0 and sigma 1 kept: scales change only in IDLE (CONTROL_SPEC 8)";
    };
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
