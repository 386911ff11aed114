// Answering and free-running: answers, rate.
#include <algorithm>
#include <string>

#include "conformance/checks.h"

namespace cutbox::conformance {

void check_answers(Evaluation* e) {
  const std::vector<Sent>& sent = e->rec.sent;
  const Answers& a = e->ans;
  // Unanswered commands of ksreplay are replay_key_session's (a node that
  // adopted a replayed KEY_SESSION cannot verify them).
  std::uint64_t missing = 0;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    missing += (a.answered[i] == 0 && sent[i].phase != Phase::kKsReplay) ? 1U : 0U;
  }
  e->add("answers", !sent.empty() && missing == 0 && a.extra == 0 && a.unknown_echo == 0,
         std::to_string(sent.size()) + " commands: " + std::to_string(missing) + " unanswered (ksreplay's apart), " +
             std::to_string(a.extra) + " extra answers, " + std::to_string(a.unknown_echo) +
             " echoing a Cycle never sent, " + std::to_string(a.free_running) + " free-running; " +
             fmt("%.1f", sent.empty() ? 0.0
                                      : 100.0 * static_cast<double>(a.answers - a.late) /
                                            static_cast<double>(std::max<std::uint64_t>(a.answers, 1))) +
             " % arrived before the next command" +
             (e->rec.send_fail > 0 ? "; " + std::to_string(e->rec.send_fail) + " sends failed" : "") + a.first_extra);

  // Rate while silent (listen, and silent after its first 2 periods), judged
  // over the time the guest ran (Evaluation::stalled_us); the raw rate is
  // printed too.
  const Rate r_listen = e->rate_of(Phase::kListen, 0);
  const Rate r_silent = e->rate_of(Phase::kSilent, e->silence_from + 2U * e->plan.period_us);
  const double nominal = e->nominal;
  const auto within = [nominal](const Rate& r) { return r.running >= 0.8 * nominal && r.running <= 1.2 * nominal; };
  e->metrics.rate_listen_fps = r_listen.running;
  e->metrics.rate_silent_fps = r_silent.running;
  e->metrics.rate_listen_raw_fps = r_listen.raw;
  e->metrics.rate_silent_raw_fps = r_silent.raw;
  e->add("rate", within(r_listen) && within(r_silent),
         "free-running " + fmt("%.1f", r_listen.running) + " frames/s before any command (raw " +
             fmt("%.1f", r_listen.raw) + ", " + fmt("%.2f", r_listen.stalled_s) + " s stalled), " +
             fmt("%.1f", r_silent.running) + " frames/s after the box fell silent (raw " + fmt("%.1f", r_silent.raw) +
             ", " + fmt("%.2f", r_silent.stalled_s) + " s stalled); nominal " + fmt("%.1f", nominal) + " (+-20 %)");
}

}  // namespace cutbox::conformance
