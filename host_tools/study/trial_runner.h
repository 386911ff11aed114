// One trial of the study in simulated time (docs/trial.md): Box::step()
// with a MasterNode (handle + StudyOperator) and a SlaveNode (blade + clay),
// every frame encoded and decoded as on the bus, the operator's engage sent as
// an OPERATOR_CMD frame. The in-memory bus of tests/sim/box_bus_test.cc:
// cycle k at t_k = t_0 + k x period:
//   1. both nodes advance to t_k (free-running frames, if any, are queued);
//   2. the eye: the operator observes the slave's tip at t_k;
//   3. the OPERATOR_CMD of this cycle (engage), if any, is queued;
//   4. Box::step(t_k, queued frames) -> the box's frames, delivered at t_k;
//   5. the nodes answer at t_k; the answers reach the box in cycle k + 1.
// The frame sink sees every frame in that order (nodes' and operator's when
// queued, the box's when sent, stamped t_k), so a log replays cycle by cycle.
//
// Trial: engage the mode (after an idle lead-in of 50 cycles), start the
// subject when the box reports ACTIVE; the trial starts at the first cycle
// the blade is in the clay (Clay::in_contact: below the surface, inside the
// slab) and completes at the first cycle the tip's projection on the shape
// (tracked along the arc length) is within complete_margin_m of its end.
// The run stops at the end of that cycle (its answers included), so the log
// ends at the completion: the analysis's time_s (last sample - first
// in-contact sample) is the completion time. Otherwise it stops at the first
// FAULT, or after timeout_s of simulated time from the engage request.
// Deterministic: no clock, no randomness beyond the seeded subject.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "cutbox/core_io.h"
#include "cutbox/params_generated.h"
#include "cutbox/protocol.h"
#include "key_store.h"
#include "plant/study_operator.h"
#include "plant/study_shapes.h"
#include "study/model_config.h"

namespace cutbox::study {

enum class Outcome : std::uint8_t { kCompleted = 0, kTimeout = 1, kFault = 2 };
const char* outcome_name(Outcome o) noexcept;

struct TrialSpec {
  plant::StudyMode mode = plant::StudyMode::kT;
  plant::StudyShape shape;
  plant::SubjectParams subject;
  std::uint64_t phase_seed = 0;  ///< tremor/drift phases of this trial
  Params params = default_params();
  /// The constraint profile (CONTROL_SPEC 8) the console selects in the idle
  /// lead-in (0: none is sent, the box runs profile 0). Must be one params holds.
  std::uint8_t profile = 0;
  ModelConfig models;
  double timeout_s = 120.0;
  double complete_margin_m = 0.0005;
  double slave_height_m = 0.005;  ///< blade tip above the first point at the start
  /// The link keys of the box and both nodes (cutbox-trial --keys; default the TEST keys).
  KeyStore keys = test_key_store();
};

/// One row per box cycle.
struct CycleRow {
  double t_s = 0.0;  ///< the cycle's time (log timestamp, s)
  Vec4 ps = Vec4::Zero();
  Vec4 pm = Vec4::Zero();
  Vec4 fe = Vec4::Zero();  ///< clay wrench ON the blade
  double fe_lat = 0.0;     ///< fe . l(a_s)
  bool in_contact = false;
  State state = State::kBoot;
  Mode mode = Mode::kNone;
  plant::StudyOperator::Phase op_phase = plant::StudyOperator::Phase::kWait;
  double s_track_m = 0.0;     ///< tip's tracked projection (arc length)
  double dist_m = 0.0;        ///< tip's distance to the shape at that projection
  Vec4 tau_m = Vec4::Zero();  ///< master command of this cycle
  Vec4 tau_s = Vec4::Zero();  ///< slave command of this cycle
};

struct TrialResult {
  Outcome outcome = Outcome::kTimeout;
  FaultCode fault = FaultCode::kNone;
  std::uint16_t fault_sub = 0;
  std::string note;  ///< why it failed, one line (empty when completed)
  bool contact = false;
  double t_first_contact_s = 0.0;  ///< log time
  double t_end_s = 0.0;            ///< log time of the last cycle
  double completion_time_s = 0.0;  ///< t_end - t_first_contact (completed only)
  double sim_time_s = 0.0;         ///< simulated time of the whole run
  std::uint64_t cycles = 0;
  std::uint64_t frames = 0;
  double max_abs_fe_lat_N = 0.0;
  std::uint8_t profile = 0;  ///< the profile BOX_STATUS reported at the engage request
};

using FrameSink = std::function<void(const proto::CanFrame&)>;
using RowSink = std::function<void(const CycleRow&)>;

/// Runs one trial; the sinks may be empty.
TrialResult run_trial(const TrialSpec& spec, const FrameSink& frames, const RowSink& rows);

}  // namespace cutbox::study
