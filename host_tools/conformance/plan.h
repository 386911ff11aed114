// cutbox-conformance: what the tool is asked (Options), the role it plays the
// box toward (Role) and the schedule of its phases (Plan).
//
// The tool runs the box's period (loop.period_us of the parameters) with
// clock_nanosleep and plays the box's side of authentication
// (docs/device_contract.md "Authentication"; firmware/src/box.cc): it answers
// the node's KEY_HELLO with a KEY_SESSION sealed under the link's long-term key
// (--keys PATH, default the public TEST keys), seals every command under the
// session key with its 64-bit cycle as freshness, and verifies every state
// frame. It goes through these phases (durations in seconds, counted in its own
// periods):
//
//   hello   0.3   sends nothing, answers nothing: the unkeyed node must send only
//                 KEY_HELLO, sealed, at most every 10 ms (+20 %), no state frame
//   listen  1.0   answers the node's KEY_HELLO (Session A), sends no command: the
//                 node must free-run at its nominal period, safe
//   cold    0.1   Enable = 1 with the probe W before any Enable = 0: the node must stay safe
//   answer  N     (--seconds, default 3) Enable = 0, zero wrench, every period; the
//                 Cycle crosses its 32-bit wrap in the middle
//   move    0.25  Enable = 1 with the probe wrench W: the node must move along W
//   settle  0.5   Enable = 0, zero wrench
//   hold    0.3   Enable = 0 with W: the slave must not move (HOLD), the master must
//                 not be pushed along W (zero force)
//   na      0.1   Enable = 1 with Fx "not available" (INT32_MIN): invalid, the node
//                 must stay safe (Enabled = 0) and not move
//   latched 0.2   Enable = 1 with W right after na: the node must stay safe
//   disable 0.2   Enable = 0: from here Enable = 1 may start the node
//   forged  0.2   each period a forged command (Enable = 1, W, the next Cycle and
//                 alive counter, a good CRC, its MAC in turn under a key the node
//                 does not hold and with flipped bytes), then the box's own with
//                 that Cycle and counter (Enable = 0): only the box's is answered
//   ramp    a force ramp at twice the declared rate (--node-rate-limit) along +x up
//                 to 0.9 x the declared force limit: answers Limited = 1
//   rest / limref / rest / limit / rest, three times (back and forth along x):
//                 Enable = 1 with 0.9 x the declared limits (force along x, torque),
//                 then with twice them, 50 ms each, Enable = 0 between
//   torque  50 ms Enable = 1, zero force, twice the declared torque limit: Limited = 1
//   rest    0.3
//   torqueramp    a torque ramp at twice the declared torque rate up to 0.9 x the
//                 declared torque limit: Limited = 1
//   rest    0.3
//   armed   0.3   Enable = 1, zero wrench: the node reports Enabled = 1
//   silent  max(3 x watchdog, 1 s)  sends nothing: within its watchdog the node must
//                 report Enabled = 0, and keep sending at its nominal period
//   rewake  0.2   a restarted box: a fresh KEY_SESSION (Session B) for the node's
//                 re-key KEY_HELLO, then Enable = 1 with W, the Cycle restarted
//                 100000 behind: the node must take it as its baseline, answer, stay safe
//   redisable 0.2 Enable = 0
//   rearm   0.3   Enable = 1, zero wrench: Enabled = 1
//   old     0.25  Enable = 1, zero wrench, each command followed, in turn, by one with
//                 the Cycle of 8 periods before, the Cycle just sent, or that Cycle +
//                 max_counter_step + 1 (a fresh alive counter, a good CRC, W): never
//                 answered, never applied
//   badarm  0.1   Enable = 1, W / 4: Enabled = 1
//   bad     watchdog + 0.3  only bad commands (Enable = 1, W / 4), in turn a wrong
//                 CRC, an alive counter jump of max_counter_step + 1, the last intact
//                 counter repeated: never answered, the node free-runs, stays enabled
//                 until its watchdog from the last good command, then goes safe
//   quiet   sends nothing until the node sends KEY_HELLO (its watchdog: re-keying)
//   replay  the commands of session A around its first limref probe (5 of rest,
//                 the probe: Enable = 1, 0.9 x the declared limits, 5 of rest),
//                 replayed as recorded while the node re-keys: none taken (they
//                 are under the key the node had before B)
//   rekey   0.2   a fresh KEY_SESSION (Session C) for the node's KEY_HELLO, then
//                 Enable = 0 under the new key
//   ksreplay 0.25 Enable = 0; in its 4th period the KEY_SESSIONs of A and B are
//                 replayed as recorded: the node keeps answering under C's key
//   quiet   sends nothing until the node re-keys again (its watchdog)
//   oldks   the KEY_SESSION of A replayed during that re-key, then A's commands
//                 as in replay: the node must not adopt it (no state under A's key)
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cutbox/auth.h"
#include "cutbox/node_codec.h"
#include "cutbox/params_generated.h"
#include "sim/device_node.h"
#include "tools/tool_support.h"

namespace cutbox::conformance {

enum class Phase : std::uint8_t {
  kHello,       // nothing sent, nothing answered: the unkeyed node's KEY_HELLO
  kListen,      // KEY_HELLO answered (Session A), no command
  kCold,        // Enable = 1 with W straight after start: the node must stay safe
  kAnswer,      // Enable = 0
  kMove,        // Enable = 1, W
  kSettle,      // Enable = 0
  kHold,        // Enable = 0, W
  kNa,          // Enable = 1, Fx "not available"
  kLatched,     // Enable = 1, W, right after kNa: the node must stay safe
  kDisable,     // Enable = 0: from here Enable = 1 may start the node again
  kRamp,        // Enable = 1, a force ramp at twice the node's rate limit: Limited
  kRest,        // Enable = 0 (between the limit probes)
  kLimRef,      // Enable = 1, 0.9 x the node's force (and torque) limit
  kLimit,       // Enable = 1, 2 x the node's limits: Limited, no more motion than kLimRef
  kArmed,       // Enable = 1, zero wrench
  kSilent,      // nothing sent: the node watchdog
  kRewake,      // Enable = 1, W, the Cycle restarted far behind: new baseline, still safe
  kRedisable,   // Enable = 0
  kRearm,       // Enable = 1, zero wrench: enabled again
  kOld,         // Enable = 1, zero wrench, each followed by an old, repeated or far-ahead Cycle with W
  kTorque,      // Enable = 1, zero force, 2 x the node's torque limit: Limited
  kTorqueRamp,  // Enable = 1, a torque ramp at twice the node's torque rate: Limited
  kBadArm,      // Enable = 1, W / 4: the last good commands before kBad
  kBad,         // only bad commands (CRC, counter jump, repeated counter): free-running, watchdog
  kForged,      // a forged command (wrong key / flipped MAC), then the box's own with its Cycle and counter
  kQuiet,       // nothing sent until the node re-keys (KEY_HELLO after its watchdog)
  kReplay,      // session A's commands replayed as recorded while the node re-keys
  kRekey,       // KEY_HELLO answered (Session C), Enable = 0
  kKsReplay,    // Enable = 0; A's and B's KEY_SESSION replayed: the node keeps C's key
  kOldKs,       // A's KEY_SESSION replayed while the node re-keys, then A's commands
  kDone
};

/// The command line (cutbox_conformance.cc).
struct Options {
  bool master = true;
  std::string ifname;
  tools::ParamsChoice params;
  double answer_s = 3.0;
  std::uint32_t watchdog_ms = 0;  // 0: the contract's for the parameters
  double probe_N = 1.0;
  std::string json;
  int priority = 0;
  double node_force_N = 0.0;  // 0: the reference node's default for the role
  double node_torque_Nm = 0.0;
  double node_rate_Nps = 0.0;
  double node_torque_rate_Nmps = 0.0;
  std::string keys_path;  // empty: the public TEST keys

  bool limits_declared() const noexcept {
    return node_force_N > 0.0 || node_torque_Nm > 0.0 || node_rate_Nps > 0.0 || node_torque_rate_Nmps > 0.0;
  }
};

/// The node's role and the frames of its link.
struct Role {
  explicit Role(bool is_master);
  bool master;
  sim::NodeRole node_role;
  proto::Msg cmd_msg;
  proto::Msg state_msg;
  auth::Link link;
  proto::Msg hello_msg;
  const proto::MessageDef* state_def;
  const char* name() const noexcept { return master ? "master" : "slave"; }
};

/// One step of the schedule: a phase for n periods (the limit probes repeat).
struct Step {
  Phase phase;
  std::uint64_t n;
  double dir;  // +1 / -1: the direction of the limit probes along x
};

/// The schedule and what it is derived from.
struct Plan {
  std::vector<Step> steps;
  std::uint64_t period_us = 0;
  double period_s = 0.0;
  std::uint32_t wd_ms = 0;     // the node watchdog the node is held to
  std::uint32_t max_step = 1;  // e2e.max_counter_step (at least 1)
  // The node's declared limits (the reference node's by default).
  double lim_f = 0.0;
  double lim_m = 0.0;
  double lim_r = 0.0;
  double lim_tr = 0.0;
  double ramp_step_N = 0.0;    // the force ramp's step per period (twice the rate)
  double tramp_step_Nm = 0.0;  // the torque ramp's
  std::uint64_t lim_n = 0;     // periods of each limit probe
  std::uint64_t replay_n = 0;  // commands replayed (replay, oldks)
  std::uint64_t total_periods = 0;
  std::uint64_t start_cycle64 = 0;  // the box's 64-bit cycle before the first command
  double tare_max_N = 0.0;          // tare.max_N, tare.max_Nm: the resting wrench the box can tare
  double tare_max_Nm = 0.0;

  std::uint64_t periods(double s) const;
};

/// The schedule for these options, parameters and node watchdog.
Plan make_plan(const Options& opt, const Role& role, const Params& params, std::uint32_t wd_ms);

/// What the box's command says in `phase`: its BoxState is IDLE (else ACTIVE).
bool phase_box_idle(Phase phase) noexcept;
/// Whether the box's command in `phase` has Enable = 1.
bool phase_enables(Phase phase) noexcept;

}  // namespace cutbox::conformance
