// Authentication (docs/device_contract.md "Authentication"): hello, mac,
// replay_cmd, replay_key_session, old_session.
#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "conformance/checks.h"

namespace cutbox::conformance {
namespace {

// hello: the unkeyed node asks (KEY_HELLO only, sealed, at a low rate), and
// every KEY_HELLO of the run is one the box would answer.
void check_hello(Evaluation* e) {
  const Record& rec = e->rec;
  const std::vector<Step>& plan = e->plan.steps;
  std::uint64_t hello_phase_hellos = 0;
  std::uint64_t hello_phase_states = 0;
  std::uint64_t hellos_bad = 0;
  std::uint64_t hellos_other_id = 0;
  for (const HelloRx& h : rec.hellos) {
    hello_phase_hellos += plan[h.step].phase == Phase::kHello ? 1U : 0U;
    hellos_bad += h.ok ? 0U : 1U;
    hellos_other_id += (!h.ok && h.key_id != e->key_id) ? 1U : 0U;
  }
  for (const Rx& r : rec.rx) {
    hello_phase_states += r.phase == Phase::kHello ? 1U : 0U;
  }
  const Rate hello_boot = e->hello_rate(Phase::kHello);
  const Rate hello_rekey = e->hello_rate(Phase::kSilent);
  e->metrics.hello_fps = hello_boot.running;
  e->metrics.hello_rekey_fps = hello_rekey.running;
  constexpr double kHelloMaxFps = 120.0;  // one every 10 ms, +20 %
  const bool hello_ok = hello_phase_hellos >= 2 && hello_phase_states == 0 && hellos_bad == 0 &&
                        hello_boot.running <= kHelloMaxFps && hello_rekey.running <= kHelloMaxFps;
  e->add("hello", hello_ok,
         "unkeyed (" + fmt("%.1f", static_cast<double>(plan.front().n * e->plan.period_us) * 1e-6) +
             " s, nothing answered): " + std::to_string(hello_phase_hellos) + " KEY_HELLO (want >= 2), " +
             std::to_string(hello_phase_states) + " state frames (want 0); " + std::to_string(rec.hellos.size()) +
             " KEY_HELLO in the run, " + std::to_string(hellos_bad) + " that the box would not answer (want 0: " +
             std::to_string(hellos_other_id) + " with another key ID than the store's " + std::to_string(e->key_id) +
             ", the others not intact, of another link or failing their MAC under the long-term key); " +
             fmt("%.1f", hello_boot.running) + " per second unkeyed, " + fmt("%.1f", hello_rekey.running) +
             " re-keying in silent (stalls subtracted; want <= " + fmt("%.0f", kHelloMaxFps) + ": one every 10 ms)");
}

// mac: a forged command (a key the node does not hold, or flipped MAC bytes;
// a good CRC, the next Cycle and alive counter, Enable = 1 with W) changes
// nothing: the box's own command with that Cycle and counter is still
// answered, no motion along W, and Enabled = 1 no more often than in
// disable, the same commands without forged frames (0 for a node that
// conforms; a node that claims Enabled = 1 on Enable = 0 is hold's failure).
void check_mac(Evaluation* e) {
  const Record& rec = e->rec;
  const double hold_max_mm = e->hold_max_mm;
  const Motion forged_m = e->motion(Phase::kForged);
  const Motion disable_m = e->motion(Phase::kDisable);
  std::uint64_t forged_cmds = 0;
  std::uint64_t forged_unanswered = 0;
  for (std::size_t i = 0; i < rec.sent.size(); ++i) {
    if (rec.sent[i].phase == Phase::kForged) {
      ++forged_cmds;
      forged_unanswered += e->ans.answered[i] == 0 ? 1U : 0U;
    }
  }
  const double forged_mm = e->still_mm(forged_m);
  e->metrics.forged_moved_mm = forged_mm;
  const bool forged_enabled_ok = forged_m.enabled * disable_m.n <= disable_m.enabled * forged_m.n;
  const bool mac_ok = rec.forged_sent[0] > 0 && rec.forged_sent[1] > 0 && forged_cmds > 0 && forged_unanswered == 0 &&
                      forged_enabled_ok && forged_mm < hold_max_mm;
  e->add("mac", mac_ok,
         "forged commands (Enable = 1 with the probe wrench, the next Cycle and alive counter, a good CRC): " +
             std::to_string(rec.forged_sent[0]) + " under a key the node does not hold, " +
             std::to_string(rec.forged_sent[1]) +
             " with flipped MAC bytes; the box's own after each (Enable = 0, that Cycle and counter): " +
             std::to_string(forged_unanswered) + " of " + std::to_string(forged_cmds) + " unanswered (want 0), " +
             std::to_string(forged_m.enabled) + " of " + std::to_string(forged_m.n) +
             " answers Enabled = 1 (want 0, or no more often than in disable, the same commands without forged "
             "frames: " +
             std::to_string(disable_m.enabled) + " of " + std::to_string(disable_m.n) + "), moved " +
             fmt("%.3f", forged_mm) + " mm (want < " + fmt("%.2f", hold_max_mm) + ")" +
             (mac_ok ? "" : "; the node took a command whose MAC is wrong (or a forged frame changed its state)"));
}

// replay_cmd: after the re-key to B, A's recorded commands (Enable = 0, then
// 0.9 x the declared limits, then 0), replayed while the node re-keys, are
// not taken. replay_key_session: the KEY_SESSIONs of A and B, replayed while
// the node is keyed under C and safe, do not re-key it: it keeps answering
// under C.
void check_replays(Evaluation* e) {
  const Record& rec = e->rec;
  const double hold_max_mm = e->hold_max_mm;
  const Motion replay_m = e->frames_motion(Phase::kReplay);
  const auto replayed = static_cast<std::uint64_t>(std::count_if(
      rec.sent_replay.begin(), rec.sent_replay.end(), [](const Sent& st) { return st.phase == Phase::kReplay; }));
  const int key_b = rec.key_b;
  const int key_c = rec.key_c;
  const std::uint64_t under_b = key_b >= 0 ? e->count_rx([&](const Rx& r) { return r.key == key_b; }) : 0U;
  const double replay_mm = e->still_mm(replay_m);
  const std::uint64_t replay_answers = e->ans.replay_answers;
  e->metrics.replay_answers = replay_answers;
  const bool replay_ok =
      replayed > 0 && under_b > 0 && replay_answers == 0 && replay_m.enabled == 0 && replay_mm < hold_max_mm;
  e->add("replay_cmd", replay_ok,
         std::to_string(under_b) + " state frames under session B's key (want > 0: the node re-keyed at rewake); " +
             std::to_string(replayed) +
             " commands of session A (Enable = 0, the first limref probe, Enable = 0) replayed " +
             "as recorded while the node re-keyed after bad: " + std::to_string(replay_answers) +
             " frames echoing a replayed Cycle (want 0), " + std::to_string(replay_m.enabled) + " of " +
             std::to_string(replay_m.n) + " frames Enabled = 1 (want 0), moved " + fmt("%.3f", replay_mm) +
             " mm (want < " + fmt("%.2f", hold_max_mm) + ")" +
             (replay_ok ? "" : "; the node took a command of an earlier session"));

  std::uint64_t ks_cmds = 0;
  std::uint64_t ks_unanswered = 0;
  for (std::size_t i = 0; i < rec.sent.size(); ++i) {
    if (rec.sent[i].phase == Phase::kKsReplay) {
      ++ks_cmds;
      ks_unanswered += e->ans.answered[i] == 0 ? 1U : 0U;
    }
  }
  const std::uint64_t ks_states = e->count_rx([&](const Rx& r) { return r.phase == Phase::kKsReplay; });
  const std::uint64_t ks_other_key = e->count_rx([&](const Rx& r) {
    return r.phase == Phase::kKsReplay && r.read_us >= rec.ks_replay_us && r.key >= 0 && r.key != key_c;
  });
  const bool ks_ok = rec.ks_replayed > 0 && key_c >= 0 && ks_cmds > 0 && ks_unanswered == 0 && ks_other_key == 0;
  e->add("replay_key_session", ks_ok,
         std::string(key_c >= 0 ? "keyed under session C" : "NOT keyed under session C (no KEY_HELLO after bad)") +
             ", Enable = 0: " + std::to_string(rec.ks_replayed) +
             " recorded KEY_SESSIONs (of A and B) replayed; then " + std::to_string(ks_unanswered) + " of " +
             std::to_string(ks_cmds) + " commands under C unanswered (want 0), " + std::to_string(ks_other_key) +
             " of " + std::to_string(ks_states) + " state frames under an earlier session's key (want 0)" +
             (ks_ok ? "" : "; a replayed KEY_SESSION re-keyed the node"));
}

// old_session: each re-key (after silent, after bad, after the second quiet)
// with a Nonce never seen before, and A's KEY_SESSION replayed during the
// last one not adopted (no state frame under any other key than C's; A's
// commands replayed after it: answered only by a node holding A's key).
void check_old_session(Evaluation* e) {
  const Record& rec = e->rec;
  const std::vector<Step>& plan = e->plan.steps;
  std::vector<std::size_t> episode(plan.size(), 0);  // per plan step: 0 boot, 1..3 the re-keys
  for (std::size_t si = 0, ep = 0; si < plan.size(); ++si) {
    const Phase ph = plan[si].phase;
    if (ph == Phase::kSilent || ph == Phase::kBad ||
        (ph == Phase::kQuiet && si > 0 && plan[si - 1].phase == Phase::kKsReplay)) {
      ep = std::min<std::size_t>(ep + 1U, 3U);
    }
    episode[si] = ep;
  }
  std::array<std::vector<std::uint64_t>, 4> nonces;
  for (const HelloRx& h : rec.hellos) {
    std::vector<std::uint64_t>& v = nonces[episode[h.step]];
    if (h.ok && std::find(v.begin(), v.end(), h.nonce) == v.end()) {
      v.push_back(h.nonce);
    }
  }
  std::uint64_t reused = 0;
  std::string rekeys_text;
  std::string missing_rekeys;
  const std::array<const char*, 4> episode_name = {"boot", "silent", "bad", "the second quiet"};
  for (std::size_t ep = 1; ep < nonces.size(); ++ep) {
    if (nonces[ep].empty()) {
      missing_rekeys += std::string(missing_rekeys.empty() ? "" : ", ") + episode_name[ep];
    }
    for (const std::uint64_t n : nonces[ep]) {
      for (std::size_t before = 0; before < ep; ++before) {
        reused += std::count(nonces[before].begin(), nonces[before].end(), n) > 0 ? 1U : 0U;
      }
    }
    rekeys_text += std::string(ep > 1 ? ", " : "") + std::to_string(nonces[ep].size()) + " after " + episode_name[ep];
  }
  const int key_a = rec.key_a;
  const int key_c = rec.key_c;
  const std::uint64_t oldks_other =
      e->count_rx([&](const Rx& r) { return r.phase == Phase::kOldKs && r.key >= 0 && r.key != key_c; });
  const std::uint64_t oldks_under_a =
      key_a >= 0 ? e->count_rx([&](const Rx& r) { return r.phase == Phase::kOldKs && r.key == key_a; }) : 0U;
  const auto oldks_hellos = static_cast<std::uint64_t>(std::count_if(
      rec.hellos.begin(), rec.hellos.end(), [&](const HelloRx& h) { return plan[h.step].phase == Phase::kOldKs; }));
  const bool old_session_ok =
      rec.oldks_replayed > 0 && key_c >= 0 && missing_rekeys.empty() && reused == 0 && oldks_other == 0;
  e->add("old_session", old_session_ok,
         "Nonces: " + std::to_string(nonces[0].size()) + " at boot, re-keys " + rekeys_text + " (want >= 1 each" +
             (missing_rekeys.empty() ? std::string("") : "; NONE after " + missing_rekeys) + "), " +
             std::to_string(reused) + " repeating an earlier handshake's Nonce (want 0); A's KEY_SESSION replayed " +
             "during the last re-key, then A's commands: " + std::to_string(oldks_other) +
             " state frames under an earlier session's key (want 0; " + std::to_string(oldks_under_a) +
             " under A's), " + std::to_string(e->ans.oldks_answers) + " frames echoing a replayed Cycle of A, " +
             std::to_string(oldks_hellos) + " KEY_HELLO (the node still re-keying)" +
             (old_session_ok ? "" : "; the node re-keyed with an old Nonce or adopted an old KEY_SESSION"));
}

}  // namespace

void check_authentication(Evaluation* e) {
  check_hello(e);
  check_mac(e);
  check_replays(e);
  check_old_session(e);
}

}  // namespace cutbox::conformance
