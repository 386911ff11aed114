// The node watchdog: watchdog, envelope (when the box falls silent), badframe
// (bad frames neither make the node safe nor feed its watchdog).
#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "conformance/checks.h"
#include "cutbox/envelope.h"

namespace cutbox::conformance {

void check_watchdog(Evaluation* e) {
  const Plan& p = e->plan;
  const std::uint64_t period_us = p.period_us;
  const std::uint32_t wd_ms = p.wd_ms;
  // watchdog: from the last command (armed phase) to the first Enabled = 0
  const Motion arm = e->motion(Phase::kArmed);
  std::uint64_t first_safe_us = 0;
  std::uint64_t enabled_free_frames = 0;
  std::uint64_t silent_frames = 0;
  for (const Rx& r : e->rec.rx) {
    if (r.phase != Phase::kSilent || !r.decoded || r.t_us < e->silence_from) {
      continue;
    }
    ++silent_frames;
    if (first_safe_us == 0) {
      if (r.v.enabled) {
        enabled_free_frames += r.kind == Rx::Kind::kFreeRun ? 1U : 0U;
      } else {
        first_safe_us = r.t_us;
      }
    }
  }
  const std::uint64_t frames_allowed = e->frames_allowed;
  const double safe_ms = first_safe_us > 0 ? static_cast<double>(first_safe_us - e->silence_from) * 1e-3 : -1.0;
  const double min_ms = 4.0 * static_cast<double>(period_us) * 1e-3;
  e->metrics.watchdog_safe_ms = safe_ms;
  e->add(
      "watchdog",
      arm.n > 0 && arm.enabled > 0 && first_safe_us > 0 && safe_ms >= min_ms && enabled_free_frames <= frames_allowed,
      std::string("armed (") + std::to_string(arm.enabled) + " of " + std::to_string(arm.n) +
          " answers Enabled = 1), then silent: " +
          (first_safe_us > 0 ? "Enabled = 0 after " + fmt("%.1f", safe_ms) + " ms" : "never Enabled = 0") + ", " +
          std::to_string(enabled_free_frames) + " free-running frames still Enabled = 1 (at most " +
          std::to_string(frames_allowed) + " for a " + std::to_string(wd_ms) + " ms watchdog; not before " +
          fmt("%.0f", min_ms) + " ms); " + std::to_string(silent_frames) + " frames while silent");

  // envelope: a node for a cell image must stop by its own watchdog within the
  // safety envelope's bound (docs/envelope.md, kNodeWatchdogMaxMs: the slave's
  // travel at its force limit); an emulator image is not held to it.
  // Its declared limits too: while the watchdog runs it applies the last command
  // bounded by them, and the envelope's travel derivations assume they are at
  // most the box's output bounds for its role (tool_support.h).
  const bool cell = e->cell;
  const double wd_bound_ms = static_cast<double>(kNodeWatchdogMaxMs);
  sim::NodeLimits declared;
  declared.force_N = p.lim_f;
  declared.torque_Nm = p.lim_m;
  declared.force_rate_N_per_s = p.lim_r;
  declared.torque_rate_Nm_per_s = p.lim_tr;
  const std::vector<std::string> outside =
      cell ? tools::node_limits_outside_envelope(e->role.node_role, declared) : std::vector<std::string>{};
  std::string outside_text;
  for (const std::string& o : outside) {
    outside_text += "; " + o;
  }
  e->add("envelope",
         !cell || (wd_ms <= kNodeWatchdogMaxMs && first_safe_us > 0 &&
                   safe_ms <= wd_bound_ms + static_cast<double>(period_us) * 1e-3 && outside.empty()),
         cell ? "cell image: node watchdog " + std::to_string(wd_ms) + " ms, safe after " +
                    (first_safe_us > 0 ? fmt("%.1f", safe_ms) + " ms" : std::string("never")) + " (envelope: at most " +
                    std::to_string(kNodeWatchdogMaxMs) + " ms + one period); declared limits " +
                    (outside.empty() ? std::string("within the envelope's output bounds for the role") : "outside it") +
                    outside_text
              : std::string("emulator image: the node watchdog and limits are not held to the cell envelope (") +
                    std::to_string(kNodeWatchdogMaxMs) + " ms)");
}

// badframe: after the last good command (phase badarm, Enable = 1) only bad
// commands: never answered; the node free-runs (they are not the box
// talking) at the nominal rate from 2 periods after the last good command,
// stays Enabled = 1 until its watchdog expires counted from that command (the
// bad frames neither make it safe nor feed its watchdog), then goes safe.
void check_bad_frames(Evaluation* e) {
  const Record& rec = e->rec;
  const std::uint64_t period_us = e->plan.period_us;
  const std::uint32_t wd_ms = e->plan.wd_ms;
  const double nominal = e->nominal;
  std::uint64_t last_good_us = 0;
  for (const Sent& st : rec.sent) {
    if (st.phase == Phase::kBadArm) {
      last_good_us = st.t_us;
    }
  }
  const std::uint64_t bad_end_us = rec.sent_bad.empty() ? 0U : rec.sent_bad.back().t_us + period_us;
  std::uint64_t bad_first_safe_us = 0;
  std::uint64_t bad_enabled_free = 0;
  std::uint64_t bad_window_frames = 0;
  for (const Rx& r : rec.rx) {
    if (r.phase != Phase::kBad || !r.decoded || r.t_us < last_good_us || r.kind == Rx::Kind::kBadAnswer) {
      continue;
    }
    if (r.t_us >= last_good_us + 2U * period_us && r.t_us <= bad_end_us) {
      ++bad_window_frames;
    }
    if (bad_first_safe_us == 0) {
      if (r.v.enabled) {
        bad_enabled_free += r.kind == Rx::Kind::kFreeRun ? 1U : 0U;
      } else {
        bad_first_safe_us = r.t_us;
      }
    }
  }
  double bad_rate = 0.0;
  double bad_stalled_s = 0.0;
  if (last_good_us > 0 && bad_end_us > last_good_us + 3U * period_us) {
    const std::uint64_t t0 = last_good_us + 2U * period_us;
    const std::uint64_t lost = std::min(e->stalled_us(t0, bad_end_us), (bad_end_us - t0) / 2U);
    bad_rate = static_cast<double>(bad_window_frames) / (static_cast<double>(bad_end_us - t0 - lost) * 1e-6);
    bad_stalled_s = static_cast<double>(lost) * 1e-6;
  }
  const double bad_safe_ms =
      bad_first_safe_us > 0 ? static_cast<double>(bad_first_safe_us - last_good_us) * 1e-3 : -1.0;
  // Not early: the node's watchdog runs from its arrival, never before it was
  // sent; a receive stamp may be early by up to a period (see answers).
  const double bad_min_ms = static_cast<double>(wd_ms) - 2.0 * static_cast<double>(period_us) * 1e-3;
  const std::uint64_t frames_allowed = e->frames_allowed;
  const bool bad_rate_ok = bad_rate >= 0.8 * nominal && bad_rate <= 1.2 * nominal;
  const bool bad_safe_ok = bad_first_safe_us > 0 && bad_safe_ms >= bad_min_ms && bad_enabled_free <= frames_allowed;
  const Motion badarm = e->motion(Phase::kBadArm);
  const std::array<std::uint64_t, 3>& kinds = rec.bad_kinds_sent;
  const bool bad_ok = kinds[0] > 0 && kinds[1] > 0 && kinds[2] > 0 && badarm.n > 0 && badarm.enabled > 0 &&
                      e->ans.bad_answers == 0 && bad_rate_ok && bad_safe_ok;
  e->metrics.badframe_safe_ms = bad_safe_ms;
  e->metrics.rate_bad_fps = bad_rate;
  e->add("badframe", bad_ok,
         "armed (" + std::to_string(badarm.enabled) + " of " + std::to_string(badarm.n) +
             " answers Enabled = 1), then only bad commands (Enable = 1, " + std::to_string(kinds[0]) + " wrong CRC, " +
             std::to_string(kinds[1]) + " counter jumps, " + std::to_string(kinds[2]) +
             " repeated counters): " + std::to_string(e->ans.bad_answers) + " answered (want 0); free-running " +
             fmt("%.1f", bad_rate) + " frames/s from 2 periods after the last " + "good command (" +
             fmt("%.2f", bad_stalled_s) + " s stalled; nominal " + fmt("%.1f", nominal) + " +-20 %" +
             (bad_rate_ok ? "" : ": the node took bad frames for the box talking") + "); " +
             (bad_first_safe_us > 0 ? "Enabled = 0 " + fmt("%.1f", bad_safe_ms) + " ms after the last good command"
                                    : std::string("never Enabled = 0")) +
             " (want >= " + fmt("%.1f", bad_min_ms) + " ms: the " + std::to_string(wd_ms) + " ms watchdog less 2 " +
             "periods, and at most " + std::to_string(frames_allowed) +
             " free-running frames Enabled = 1 before: " + std::to_string(bad_enabled_free) + ")" +
             (bad_safe_ok                                         ? ""
              : bad_first_safe_us > 0 && bad_safe_ms < bad_min_ms ? "; a bad frame made the node safe"
                                                                  : "; bad frames fed the node watchdog"));
}

}  // namespace cutbox::conformance
