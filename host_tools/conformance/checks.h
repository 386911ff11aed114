// cutbox-conformance: the checks against docs/device_contract.md, one line
// each with the measured values (PASS/FAIL), grouped by contract area (one .cc
// per group). Each adds its verdicts to the Evaluation, in the order below.
//
// checks_frames.cc (the frames themselves)
//   node      (only when) no state frame at all arrived
//   alone     (only when) commands or KEY_SESSIONs of another box were seen
//   frames    every state frame: CAN FD with BRS, exact length, CRC-16 (E2E), its
//             MAC good under a session key this tool issued (which one is judged
//             by the authentication checks below)
//   counter   the alive counter advances by exactly 1 per frame
//   values    finite, positions within 3 m, yaw in (-pi, pi], speeds within 10 m/s
//             and 100 rad/s, (slave) wrench within 500 N / 50 Nm; no "not available";
//             every velocity component inside its signal's range, not saturated at
//             its end (frames v2: the slave's velocities are int24, +-8.388 m/s and
//             yaw rate +-16.777 rad/s; the master's int32); the frames reporting
//             Limited = 1 and (slave) ChainClosed = 0 are counted
//   chain     (slave) no frame reports Enabled = 1 with its enabling chain open
//             (ChainClosed = 0): an open chain stops the robot (CONTROL_SPEC 7)
//   boot      safe (Enabled = 0) before any command
//   buttons   (slave) Buttons = 0 in every frame (only the master has buttons:
//             bit 0 its clutch, CONTROL_SPEC 8); the master's frames with the
//             clutch held are counted in `values`
//   rest      (slave) the mean wrench of its frames before any command (the node
//             at rest, Enabled = 0) below tare.max_N / tare.max_Nm: a bias the box
//             can tare (CONTROL_SPEC 8; above it every TARE is REFUSED_TARE_FORCE);
//             the bias a tare would take is printed
// checks_answers.cc (answering and free-running)
//   answers   every command answered by exactly one state frame echoing its Cycle
//             (late answers are reported; a frame echoing an answered Cycle is
//             free-running, not an answer, when read half a period or more after
//             its answer, or after a late answer)
//   rate      free-running frames (listen, silent) at 1e6/period_us per second
//             within 20 %, over the time the guest ran (stalls of the whole
//             emulated machine, seen in this tool's own wake-ups, subtracted)
// checks_probes.cc (what the node applies)
//   move      probe: moved > 1 mm along W with Enable = 1, reporting Enabled = 1
//             (the slave's enabling chain must be closed for it)
//   hold      probe: moved < max(0.2 mm, 10 % of move) with Enable = 0, reporting Enabled = 0;
//             the motion is judged apart from the bit, so a node that keeps applying
//             the wrench and claims Enabled = 0 (cutbox-sim --bad lie_enabled,ignore_hold)
//             fails it too
//   na        Enabled = 0 answering a command with a "not available" wrench, no motion
//   latch     cold, latched and rewake: every answer Enabled = 0 and no motion (HOLD's
//             bound): a node that went safe stays safe until Enable = 0
//   limited   the ramps' answers to commands rising by more than the declared rate
//             (force; torque) allows in one period, and every answer of the limit
//             probes and of the torque-only probe, report Limited = 1; the answers
//             of armed (zero wrench) report 0
//   bound     the motion along x of each limit probe over that of its 0.9 x probe:
//             median of the three at most 1.4 (a node applying what it is told:
//             about 2.2); the yaw ratio is printed, not judged
// checks_watchdog.cc (the node watchdog)
//   watchdog  first Enabled = 0 after the last command: not before 4 periods, and
//             within the node watchdog (--watchdog-ms, default the contract's for these
//             parameters, tool_support.h) plus 2 of its periods, counted in the node's
//             own free-running frames (ceil(watchdog / period) + 2 at most), so a
//             stall of this tool cannot fake a slow node; the time is printed too
//   envelope  a cell image: the node watchdog and its declared limits within the
//             safety envelope (kNodeWatchdogMaxMs; the role's limits.* bounds)
// checks_cycle.cc (the Cycle rule)
//   baseline  rewake (a fresh session, the Cycle far behind) answered, rearm
//             Enabled = 1 (all but its first answer)
//   cycle     in old: no frame echoing a Cycle behind the newest answered one, none
//             echoing a Cycle ahead of every command sent before it was read, no
//             second prompt frame echoing a repeated Cycle; no motion along W
// checks_watchdog.cc (bad frames do not feed the watchdog)
//   badframe  in bad: no answer to a bad command; free-running at the nominal rate
//             (+-20 %, stalls subtracted) from 2 periods after the last good
//             command; first Enabled = 0 not before the watchdog less 2 periods
//             after it, with at most ceil(watchdog / period) + 2 frames enabled before
// checks_auth.cc (authentication, docs/device_contract.md "Authentication")
//   hello     in hello: at least 2 KEY_HELLO, none a state frame; every KEY_HELLO
//             of the run intact, of the node's link and key ID, its MAC good under
//             the long-term key; at most 120 per second (10 ms, +20 %) in hello and
//             while re-keying in silent (stalls subtracted)
//   mac       in forged: no answer Enabled = 1 (or no more often than in disable,
//             the same commands without forged frames), no motion along W
//             (hold's bound), every command of the box answered (a forged frame
//             changed nothing)
//   replay_cmd  in replay: no frame echoing a replayed Cycle, none Enabled = 1, no
//             motion; the node had re-keyed (states under B's key)
//   replay_key_session  in ksreplay: every command answered, every state frame
//             under C's key (the replayed KEY_SESSIONs did not re-key the node)
//   old_session  every re-key (after silent, bad, the second quiet) with a Nonce
//             never seen before; in oldks no state frame under another key than
//             C's (the old KEY_SESSION was not adopted)
#pragma once

#include <cstdint>

#include "conformance/analysis.h"
#include "conformance/plan.h"
#include "conformance/record.h"
#include "conformance/report.h"

namespace cutbox::conformance {

void check_frames(Evaluation* e);          // node, alone, frames, counter, values, chain, boot, buttons, rest
void check_answers(Evaluation* e);         // answers, rate
void check_probes(Evaluation* e);          // move, hold, na, latch, limited, bound
void check_watchdog(Evaluation* e);        // watchdog, envelope
void check_cycle(Evaluation* e);           // baseline, cycle
void check_bad_frames(Evaluation* e);      // badframe
void check_authentication(Evaluation* e);  // hello, mac, replay_cmd, replay_key_session, old_session

/// Every check on a run's record, in the order above (rec's frames are
/// classified in place).
Report evaluate(const Options& opt, const Role& role, const Plan& plan, Record& rec, bool cell, std::uint8_t key_id);

}  // namespace cutbox::conformance
