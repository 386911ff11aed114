// The Cycle rule: baseline (a restarted box), cycle (Cycles that do not advance).
#include <array>
#include <string>

#include "conformance/checks.h"

namespace cutbox::conformance {

void check_cycle(Evaluation* e) {
  const Record& rec = e->rec;
  const Answers& a = e->ans;
  const double hold_max_mm = e->hold_max_mm;
  // baseline: after its watchdog the node adopts the KEY_SESSION of a
  // restarted box (another Session) and takes the next Cycle (here 100000
  // behind) as its baseline: it answers it (safe), and after Enable = 0 it is
  // enabled again by Enable = 1.
  const Motion rew = e->motion(Phase::kRewake);
  const Motion rearm = e->motion(Phase::kRearm);
  const bool baseline_ok = rew.n > 0 && rearm.n > 2 && rearm.enabled + 1U >= rearm.n;
  e->add("baseline", baseline_ok,
         "after the watchdog a restarted box (" +
             std::string(rec.key_b >= 0 ? "a fresh KEY_SESSION" : "NO KEY_HELLO to answer") + "), the Cycle " +
             std::to_string(100000) + " behind " + std::to_string(rec.silent_last_cycle) + ": " +
             std::to_string(rew.n) + " answers to it (Enable = 1, want > 0), " +
             "then after Enable = 0: " + std::to_string(rearm.enabled) + " of " + std::to_string(rearm.n) +
             " answers Enabled = 1" + (baseline_ok ? "" : "; the node did not take the Cycle as its new baseline"));

  // cycle: phase old repeats the Cycle of 8 periods before, the Cycle just
  // sent and one too far ahead, with the probe wrench: never answered, never
  // applied.
  const Motion oldm = e->motion(Phase::kOld);
  const double old_mm = oldm.along_max * 1e3;
  const std::array<std::uint64_t, 3>& kinds = rec.old_kinds_sent;
  const std::uint32_t max_step = e->plan.max_step;
  const bool cycle_ok = kinds[0] > 0 && kinds[1] > 0 && kinds[2] > 0 &&
                        a.old_answers + a.repeat_answers + a.ahead_answers == 0 && old_mm < hold_max_mm && oldm.n > 2;
  e->add("cycle", cycle_ok,
         "commands whose Cycle does not advance by 1.." + std::to_string(max_step) +
             " (fresh alive counter, good CRC, the probe wrench): " + std::to_string(kinds[0]) + " 8 behind, " +
             std::to_string(a.old_answers) + " answered; " + std::to_string(kinds[1]) +
             " repeating the Cycle just sent, " + std::to_string(a.repeat_answers) + " answered; " +
             std::to_string(kinds[2]) + " " + std::to_string(max_step + 1U) + " ahead, " +
             std::to_string(a.ahead_answers) + " answered (want 0 each); moved " + fmt("%.3f", old_mm) +
             " mm along the probe (want < " + fmt("%.2f", hold_max_mm) + ")" +
             (cycle_ok ? "" : "; the node accepted a command whose Cycle does not advance"));
}

}  // namespace cutbox::conformance
