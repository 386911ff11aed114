// cutbox-conformance: the evaluation of a run. What every check shares: the
// run's record with each state frame classified (classify_answers()), the
// motion of the node over the answers to a phase's commands, the rates with
// the stalls of the (emulated) machine subtracted, and the list the checks
// add their verdicts to. The checks themselves, one file per contract area,
// are declared in checks.h.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <unordered_map>
#include <vector>

#include "conformance/plan.h"
#include "conformance/record.h"
#include "conformance/report.h"
#include "cutbox/box.h"

namespace cutbox::conformance {

/// The motion of the node over a set of its frames, relative to the first.
struct Motion {
  std::uint64_t n = 0;
  double along_max = 0.0;      // max (p - p0).w
  double norm_max = 0.0;       // max |p - p0|
  double yaw_along_max = 0.0;  // max (a - a0) x the torque's sign
  std::uint64_t enabled = 0;
  std::uint64_t limited = 0;
  std::uint64_t chain_open = 0;
};

/// A frame rate over a span: raw, over the time the guest ran, and the time stalled.
struct Rate {
  double raw = 0.0;
  double running = 0.0;
  double stalled_s = 0.0;
};

/// How the state frames answered the commands (classify_answers()).
struct Answers {
  std::unordered_map<std::uint32_t, std::size_t> index_of;  // Cycle sent -> index into sent
  std::vector<std::uint32_t> answered;                      // per command: frames taken as its answer
  std::vector<std::uint64_t> answer_read_us;                // per command: when its answer was read
  std::vector<std::uint64_t> answer_t_us;                   // per command: its answer's receive stamp
  std::uint64_t unknown_echo = 0;
  std::uint64_t late = 0;
  std::uint64_t answers = 0;
  std::uint64_t extra = 0;
  std::string first_extra;
  std::uint64_t free_running = 0;
  std::uint64_t old_answers = 0;     // old: echoing a Cycle behind the newest answered one
  std::uint64_t repeat_answers = 0;  // old: a second prompt frame echoing a repeated Cycle
  std::uint64_t ahead_answers = 0;   // old: echoing a Cycle ahead of every command sent
  std::uint64_t replay_answers = 0;  // replay and rekey: echoing a replayed Cycle
  std::uint64_t oldks_answers = 0;   // oldks: the same
  std::uint64_t bad_answers = 0;     // bad: echoing the Cycle of a bad command
};

struct Evaluation {
  Evaluation(const Options& o, const Role& r, const Plan& p, Record& record, bool cell_image, std::uint8_t box_key_id);

  const Options& opt;
  const Role& role;
  const Plan& plan;
  Record& rec;
  bool cell;                         // a cell image (the envelope check)
  std::uint8_t key_id;               // the store's key ID for the role's link
  Vec4 probe;                        // the probe wrench W
  Vec3 w_dir;                        // its direction
  double nominal;                    // the node's nominal free-running rate, frames/s
  std::uint64_t silence_from = 0;    // the last command before the box fell silent (armed)
  std::uint64_t frames_allowed = 0;  // free-running frames enabled a watchdog allows
  double hold_max_mm = 0.0;          // the bound of "did not move": max(0.2 mm, 10 % of move)
  Answers ans;

  std::vector<Check> checks;
  Metrics metrics;

  void add(const std::string& name, bool pass, const std::string& detail) {
    checks.push_back(Check{name, pass, detail});
  }

  /// The answers to the commands `pick` selects: their motion along `dir` (and
  /// in yaw times yaw_dir).
  Motion motion_if(const std::function<bool(const Sent&)>& pick, const Vec3& dir, double yaw_dir) const;
  /// The answers to the commands of phase `ph`, along W.
  Motion motion(Phase ph) const;
  /// The node's frames of one phase, whatever they answer (free-running too).
  Motion frames_motion(Phase ph) const;
  /// The motion judged against hold's bound: along W for the master (its
  /// operator moves it), any direction for the slave.
  double still_mm(const Motion& m) const;
  /// The time this tool's own wake-ups show stalled between t0 and t1.
  std::uint64_t stalled_us(std::uint64_t t0, std::uint64_t t1) const;
  /// The rate of the node's state frames in phase ph from from_us.
  Rate rate_of(Phase ph, std::uint64_t from_us) const;
  /// The rate of its KEY_HELLO in phase ph.
  Rate hello_rate(Phase ph) const;
  /// The decoded state frames `pick` selects.
  std::uint64_t count_rx(const std::function<bool(const Rx&)>& pick) const;
};

/// Classifies every state frame of the run (answer, free-running, extra, ...)
/// into e->rec.rx and counts them into e->ans; then derives what the checks
/// share (silence_from, frames_allowed, hold_max_mm).
void classify_answers(Evaluation* e);

/// std::snprintf of one number.
std::string fmt(const char* f, double a);

}  // namespace cutbox::conformance
