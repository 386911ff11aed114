// cutbox-conformance: checks ONE device node on a bus against
// docs/device_contract.md, acting as the box toward it (issue 3):
//
//   cutbox-conformance --role master|slave --if IF [--seconds N]
//                      [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]
//                      [--probe-N F] [--json FILE] [--priority N]
//                      [--node-force-limit N] [--node-torque-limit NM] [--node-rate-limit N_PER_S]
//                      [--node-torque-rate-limit NM_PER_S] [--keys PATH]
//
// The node must be alone with this tool on IF (no box). The tool runs the box's
// period (loop.period_us of the parameters) with clock_nanosleep and plays the
// box's side of authentication (docs/device_contract.md "Authentication";
// firmware/src/box.cc): it answers the node's KEY_HELLO with a KEY_SESSION
// sealed under the link's long-term key (--keys PATH, default the public TEST
// keys), seals every command under the session key with its 64-bit cycle as
// freshness, and verifies every state frame. It goes through these phases
// (durations in seconds, counted in its own periods):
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
//
// Checks, one line each with the measured values (PASS/FAIL):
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
//   answers   every command answered by exactly one state frame echoing its Cycle
//             (late answers are reported; a frame echoing an answered Cycle is
//             free-running, not an answer, when read half a period or more after
//             its answer, or after a late answer)
//   rate      free-running frames (listen, silent) at 1e6/period_us per second
//             within 20 %, over the time the guest ran (stalls of the whole
//             emulated machine, seen in this tool's own wake-ups, subtracted)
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
//   baseline  rewake (a fresh session, the Cycle far behind) answered, rearm
//             Enabled = 1 (all but its first answer)
//   cycle     in old: no frame echoing a Cycle behind the newest answered one, none
//             echoing a Cycle ahead of every command sent before it was read, no
//             second prompt frame echoing a repeated Cycle; no motion along W
//   badframe  in bad: no answer to a bad command; free-running at the nominal rate
//             (+-20 %, stalls subtracted) from 2 periods after the last good
//             command; first Enabled = 0 not before the watchdog less 2 periods
//             after it, with at most ceil(watchdog / period) + 2 frames enabled before
//   envelope  a cell image: the node watchdog and its declared limits within the
//             safety envelope (kNodeWatchdogMaxMs; the role's limits.* bounds)
//   watchdog  first Enabled = 0 after the last command: not before 4 periods, and
//             within the node watchdog (--watchdog-ms, default the contract's for these
//             parameters, tool_support.h) plus 2 of its periods, counted in the node's
//             own free-running frames (ceil(watchdog / period) + 2 at most), so a
//             stall of this tool cannot fake a slow node; the time is printed too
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
// Exit 0 every check passed; 1 a check failed, the node sent nothing, another box
// is on the bus, IF cannot be opened, the key store cannot be used (or holds no
// key for the role's link); 2 usage. Keys never appear in the output (key IDs
// and fingerprints do).
#include <algorithm>
#include <array>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include <sys/random.h>

#include "clock.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/envelope.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "rt_setup.h"
#include "sim/node_contract.h"
#include "socketcan_port.h"
#include "stop_signal.h"
#include "tools/tool_support.h"

namespace {

using cutbox::Vec3;
using cutbox::Vec4;
using cutbox::proto::CanFrame;
using cutbox::proto::Msg;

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

/// One step of the schedule: a phase for n periods (the limit probes repeat).
struct Step {
  Phase phase;
  std::uint64_t n;
  double dir;  // +1 / -1: the direction of the limit probes along x
};

struct Options {
  bool master = true;
  bool role_set = false;
  std::string ifname;
  cutbox::tools::ParamsChoice params;
  double answer_s = 3.0;
  std::uint32_t watchdog_ms = 0;
  double probe_N = 1.0;
  std::string json;
  int priority = 0;
  double node_force_N = 0.0;  // 0: the reference node's default for the role
  double node_torque_Nm = 0.0;
  double node_rate_Nps = 0.0;
  double node_torque_rate_Nmps = 0.0;
  std::string keys_path;  // empty: the public TEST keys
};

struct Sent {
  std::uint32_t cycle;    // on the wire
  std::uint64_t cycle64;  // the box's 64-bit cycle (the MAC's freshness)
  std::uint64_t t_us;
  Phase phase;
  std::size_t step;  // index into the schedule
};

struct Rx {
  std::uint64_t t_us;     // receive time (kernel, converted; may be early by up to a period, see below)
  std::uint64_t read_us;  // when this tool read it (its own clock: exact, and never early)
  cutbox::proto::Integrity integrity;
  bool fd;
  bool brs;
  std::uint8_t len;
  std::uint8_t counter;
  bool decoded;
  cutbox::proto::StateView v;
  int key;      // the session key (BoxEnd index) its MAC verifies under; -1: none (or not decoded)
  Phase phase;  // phase of the tool when it arrived
  std::size_t step;
  // kOld: answers a command of phase old; kBadAnswer: answers a bad command of phase bad;
  // kReplay: answers a replayed command (phases replay, rekey, oldks).
  enum class Kind : std::uint8_t {
    kAnswer,
    kFreeRun,
    kExtra,
    kUnknownEcho,
    kOld,
    kBadAnswer,
    kReplay,
    kBad
  } kind = Kind::kBad;
};

/// A KEY_HELLO of the node, as the box judged it.
struct HelloRx {
  std::uint64_t t_us;
  std::uint64_t read_us;
  bool ok;  // intact, the node's link and key ID, MAC good under the long-term key
  std::uint8_t key_id;
  std::uint64_t nonce;
  std::size_t step;
};

/// A frame this tool sent that it may replay later, as recorded.
struct Recorded {
  CanFrame frame;
  std::uint64_t t_us;
  std::size_t step;
};

/// The box's end of the node's link, as firmware/src/box.cc plays it
/// (Box::take_key_hello, emit_key_sessions, the sealed commands,
/// authenticate_state): the link's long-term key verifies KEY_HELLO and seals
/// KEY_SESSION; every KEY_SESSION sent starts a session key KDF(K_link, link ||
/// Session || Nonce), a LinkEnd keyed as the node keys itself. Every key is
/// kept, so a state frame is told apart by the key that seals it: the current
/// one, an earlier one (a node that adopted a replayed handshake), none.
class BoxEnd {
 public:
  enum class Hello : std::uint8_t { kOk, kBadFrame, kOtherLink, kOtherKeyId, kBadMac };

  BoxEnd(cutbox::auth::Link link, const cutbox::KeyStore& store) : link_(link), store_(store), ring_(store) {}
  BoxEnd(const BoxEnd&) = delete;
  BoxEnd& operator=(const BoxEnd&) = delete;
  BoxEnd(BoxEnd&&) = delete;
  BoxEnd& operator=(BoxEnd&&) = delete;
  ~BoxEnd() { cutbox::auth::wipe(&store_, sizeof store_); }

  std::uint8_t key_id() const noexcept { return ring_.key_id(link_); }

  /// A KEY_HELLO as the box takes it: intact, this link, the box's key ID, MAC
  /// good under the long-term key (freshness the Nonce). *h: what it carries.
  Hello check_hello(const CanFrame& f, cutbox::proto::KeyHelloView* h) {
    if (cutbox::proto::decode_key_hello(f, h) != cutbox::proto::Integrity::kOk) {
      return Hello::kBadFrame;
    }
    if (h->link != static_cast<std::uint8_t>(link_)) {
      return Hello::kOtherLink;
    }
    if (h->key_id != key_id()) {
      return Hello::kOtherKeyId;
    }
    return cutbox::auth::verify(ring_.provider(), cutbox::auth::slot_long_term(link_),
                                cutbox::proto::key_hello_msg(h->link), h->nonce, f)
               ? Hello::kOk
               : Hello::kBadMac;
  }

  /// The KEY_SESSION answering `nonce` in `session` (sealed under the long-term
  /// key, freshness the Nonce); its key becomes the current one (the same key
  /// again when it is the current one's pair: a resend). Returns the key's index.
  int answer(std::uint64_t session, std::uint64_t nonce, std::uint16_t cycle_hi, std::uint8_t counter, CanFrame* out) {
    if (current_ < 0 || keys_[static_cast<std::size_t>(current_)].session != session ||
        keys_[static_cast<std::size_t>(current_)].nonce != nonce) {
      current_ = add(session, nonce, true);
    }
    cutbox::proto::KeySessionView k;
    k.link = static_cast<std::uint8_t>(link_);
    k.key_id = key_id();
    k.nonce = nonce;
    k.session = session;
    k.cycle_hi = cycle_hi;
    cutbox::proto::encode_key_session(k, counter, out);
    cutbox::auth::seal(ring_.provider(), cutbox::auth::slot_long_term(link_), Msg::kKeySession, nonce, out);
    return current_;
  }

  /// A session key no KEY_SESSION announced (a forger's: the node cannot hold it).
  int unannounced(std::uint64_t session, std::uint64_t nonce) { return add(session, nonce, false); }

  int current() const noexcept { return current_; }

  /// Seals an encoded frame under key k (-1: none, the MAC stays zero as an unkeyed box's).
  void seal(int k, Msg m, std::uint64_t freshness, CanFrame* f) {
    if (k >= 0) {
      keys_[static_cast<std::size_t>(k)].end->seal(m, freshness, f);
    }
  }

  /// The announced key whose MAC `f` carries for `freshness` (the current one
  /// tried first), or -1.
  int verify(Msg m, std::uint64_t freshness, const CanFrame& f) {
    if (current_ >= 0 && keys_[static_cast<std::size_t>(current_)].end->verify(m, freshness, f)) {
      return current_;
    }
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      if (static_cast<int>(i) != current_ && keys_[i].announced && keys_[i].end->verify(m, freshness, f)) {
        return static_cast<int>(i);
      }
    }
    return -1;
  }

 private:
  struct Key {
    std::uint64_t session;
    std::uint64_t nonce;
    bool announced;
    std::unique_ptr<cutbox::LinkEnd> end;
  };
  int add(std::uint64_t session, std::uint64_t nonce, bool announced) {
    auto end = std::make_unique<cutbox::LinkEnd>(link_, store_, nonce);
    end->use_session(session);
    keys_.push_back(Key{session, nonce, announced, std::move(end)});
    return static_cast<int>(keys_.size()) - 1;
  }

  cutbox::auth::Link link_;
  cutbox::KeyStore store_;
  cutbox::KeyRing ring_;
  std::vector<Key> keys_;
  int current_ = -1;
};

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox-conformance --role master|slave --if IF [--seconds N]\n"
               "                          [--params FILE | --image FILE | --store FILE] [--watchdog-ms N]\n"
               "                          [--probe-N F] [--json FILE] [--priority N]\n"
               "                          [--node-force-limit N] [--node-torque-limit NM] [--node-rate-limit N_PER_S]\n"
               "                          [--node-torque-rate-limit NM_PER_S] [--keys PATH]\n"
               "  Acts as the box toward ONE node on IF (nothing else may command it) and checks it\n"
               "  against docs/device_contract.md: frames, counters, values, answers, rates, HOLD,\n"
               "  'not available', safe until Enable = 0, the Cycle rule, the node's own limits and\n"
               "  its watchdog when the box falls silent, and authentication: it answers the node's\n"
               "  KEY_HELLO, seals its commands and verifies the node's states, forges and replays\n"
               "  commands and KEY_SESSIONs (checks hello, mac, replay_cmd, replay_key_session,\n"
               "  old_session). One line per check.\n"
               "  --seconds N       length of the answer phase (default 3)\n"
               "  --params/--image/--store  the parameters (period, E2E step) the node is set up for\n"
               "  --watchdog-ms N   the node watchdog to hold it to (default: the contract's for the\n"
               "                    parameters: 20 ms at 1 kHz, max(100 ms, 2.5 x box timeout) beyond)\n"
               "  --probe-N F       probe force along +x (default 1 N; small on purpose: it moves the\n"
               "                    device for 0.25 s)\n"
               "  --json FILE       the checks and measured values as JSON\n"
               "  --priority N      SCHED_FIFO priority 1..98 of the tool's loop, as the box's (default 0)\n"
               "  --node-force-limit N  the force norm the node declares it never applies beyond (default:\n"
               "                    the reference node's, master 15, slave 40; 0.1..1000 N); the tool\n"
               "                    commands twice it (it moves the device for a few tens of ms)\n"
               "  --node-torque-limit NM  the same for |yaw torque| (default: master 1.5, slave 3; 0.01..100)\n"
               "  --node-rate-limit N_PER_S  the force rate the node declares (default: master 1000,\n"
               "                    slave 2000; 1..1000000 N/s); the tool ramps at twice it\n"
               "  --node-torque-rate-limit NM_PER_S  the same for the torque rate (default: master 100,\n"
               "                    slave 200; 0.1..100000 Nm/s)\n"
               "  --keys PATH       the link key store the node holds its key from (cutbox-keys; owner-only\n"
               "                    unless it is exactly the TEST store); default: the public TEST keys\n"
               "Exit 0: conforming; 1: a check failed (or no node, another box on the bus, a key store that\n"
               "cannot be used or holds no key for the role's link); 2: usage.\n");
}

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-conformance: %s\n", msg.c_str());
  print_usage(stderr);
  return 2;
}

int parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      print_usage(stdout);
      return 0;
    }
    const char* known[] = {"--role",
                           "--if",
                           "--seconds",
                           "--params",
                           "--image",
                           "--store",
                           "--watchdog-ms",
                           "--probe-N",
                           "--json",
                           "--priority",
                           "--node-force-limit",
                           "--node-torque-limit",
                           "--node-rate-limit",
                           "--node-torque-rate-limit",
                           "--keys"};
    if (std::none_of(std::begin(known), std::end(known), [&a](const char* k) { return a == k; })) {
      return usage_error("unknown argument '" + a + "'");
    }
    if (i + 1 >= argc) {
      return usage_error(a + " needs a value");
    }
    const std::string v = argv[++i];
    std::uint64_t n = 0;
    if (a == "--role") {
      if (v != "master" && v != "slave") {
        return usage_error("--role wants master or slave, got '" + v + "'");
      }
      o->master = v == "master";
      o->role_set = true;
    } else if (a == "--if") {
      o->ifname = v;
    } else if (a == "--seconds") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 3600.0, &o->answer_s)) {
        return usage_error("--seconds wants 0.1..3600, got '" + v + "'");
      }
    } else if (a == "--params") {
      o->params.params_path = v;
    } else if (a == "--image") {
      o->params.image_path = v;
    } else if (a == "--store") {
      o->params.store_path = v;
    } else if (a == "--watchdog-ms") {
      if (!cutbox::tools::parse_u64(v.c_str(), 1, 60000, &n)) {
        return usage_error("--watchdog-ms wants 1..60000, got '" + v + "'");
      }
      o->watchdog_ms = static_cast<std::uint32_t>(n);
    } else if (a == "--probe-N") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 20.0, &o->probe_N)) {
        return usage_error("--probe-N wants 0.1..20 N, got '" + v + "'");
      }
    } else if (a == "--priority") {
      if (!cutbox::tools::parse_u64(v.c_str(), 0, 98, &n)) {
        return usage_error("--priority wants 0..98, got '" + v + "'");
      }
      o->priority = static_cast<int>(n);
    } else if (a == "--node-force-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 1000.0, &o->node_force_N)) {
        return usage_error("--node-force-limit wants 0.1..1000 N, got '" + v + "'");
      }
    } else if (a == "--node-torque-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.01, 100.0, &o->node_torque_Nm)) {
        return usage_error("--node-torque-limit wants 0.01..100 Nm, got '" + v + "'");
      }
    } else if (a == "--node-torque-rate-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.1, 1e5, &o->node_torque_rate_Nmps)) {
        return usage_error("--node-torque-rate-limit wants 0.1..100000 Nm/s, got '" + v + "'");
      }
    } else if (a == "--keys") {
      if (v.empty()) {
        return usage_error("--keys wants a file");
      }
      o->keys_path = v;
    } else if (a == "--node-rate-limit") {
      if (!cutbox::tools::parse_double(v.c_str(), 1.0, 1e6, &o->node_rate_Nps)) {
        return usage_error("--node-rate-limit wants 1..1000000 N/s, got '" + v + "'");
      }
    } else {
      o->json = v;
    }
  }
  if (!o->role_set) {
    return usage_error("--role is required");
  }
  if (o->ifname.empty()) {
    return usage_error("--if is required");
  }
  if (const char* conflict = cutbox::tools::params_choice_conflict(o->params)) {
    return usage_error(conflict);
  }
  return -1;
}

struct Check {
  std::string name;
  bool pass;
  std::string detail;
};

bool finite4(const Vec4& v) {
  return std::isfinite(v(0)) && std::isfinite(v(1)) && std::isfinite(v(2)) && std::isfinite(v(3));
}

std::string fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  const int rc = parse_args(argc, argv, &opt);
  if (rc >= 0) {
    return rc;
  }
  cutbox::tools::LoadedParams lp;
  std::string err;
  if (!cutbox::tools::load_params(opt.params, &lp, &err)) {
    std::fprintf(stderr, "%s\ncutbox-conformance: cannot use the parameters\n", err.c_str());
    return 1;
  }
  const std::uint64_t period_us = lp.params.loop.period_us;
  const std::uint32_t wd_ms = opt.watchdog_ms > 0 ? opt.watchdog_ms : cutbox::sim::contract_watchdog_ms(lp.params);
  const Msg cmd_msg = opt.master ? Msg::kMasterCmd : Msg::kSlaveCmd;
  const Msg state_msg = opt.master ? Msg::kMasterState : Msg::kSlaveState;
  const cutbox::proto::MessageDef& state_def = cutbox::proto::message(state_msg);
  const cutbox::auth::Link link = opt.master ? cutbox::auth::Link::kMaster : cutbox::auth::Link::kSlave;
  const Msg hello_msg = cutbox::proto::key_hello_msg(static_cast<std::uint8_t>(link));

  // ---- the link key (the box's end of the node's link) and the Sessions
  cutbox::tools::LoadedKeys keys;
  if (!cutbox::tools::load_keys(opt.keys_path, &keys, &err)) {
    std::fprintf(stderr, "%s\ncutbox-conformance: cannot use the key store\n", err.c_str());
    return 1;
  }
  if (!keys.store.link(link).present) {
    std::fprintf(stderr, "cutbox-conformance: %s holds no %s link key\n", opt.keys_path.c_str(),
                 cutbox::link_name(link));
    return 1;
  }
  const std::string keys_warning = cutbox::tools::test_keys_warning("cutbox-conformance", keys);
  if (!keys_warning.empty()) {
    std::fprintf(stderr, "%s\n", keys_warning.c_str());
  }
  std::string key_fp;
  {
    cutbox::KeyRing ring(keys.store);
    key_fp = ring.fingerprint_hex(link);
  }
  BoxEnd box(link, keys.store);
  cutbox::auth::wipe(&keys.store, sizeof keys.store);
  // The Sessions of the boxes this tool plays (A at start, B restarted at
  // rewake, C restarted at rekey) and a forger's (never announced).
  std::array<std::uint64_t, 4> sessions{};
  if (getrandom(sessions.data(), sizeof sessions, 0) != static_cast<ssize_t>(sizeof sessions)) {
    std::fprintf(stderr, "cutbox-conformance: getrandom: %s\n", std::strerror(errno));
    return 1;
  }
  const std::uint64_t session_a = sessions[0];
  const std::uint64_t session_b = sessions[1];
  const std::uint64_t session_c = sessions[2];
  const std::uint64_t session_forger = sessions[3];

  cutbox::RtSetup rt;  // before the socket opens: mlockall takes a while under user-mode-linux
  if (opt.priority > 0) {
    cutbox::RtOptions ro;
    ro.priority = opt.priority;
    ro.hold_dma_latency = false;
    // No mlockall: under user-mode-linux locking the whole binary faults in
    // every page at once and holds the emulated machine for hundreds of ms,
    // long enough for the box to miss most deadlines of a window
    // (LOOP_OVERRUN). A node's working set is small and is touched in its
    // first cycles anyway.
    ro.lock_memory = false;
    ro.stack_prefault_bytes = std::size_t{64} * 1024U;
    (void)rt.apply(ro, stderr);
  }
  cutbox::SocketCanConfig pc;
  pc.ifname = opt.ifname;
  pc.bus_index = opt.master ? cutbox::kBusMaster : cutbox::kBusSlave;
  // The node's states and KEY_HELLO; its command and KEY_SESSION only from another box.
  pc.rx_ids = {state_def.id, cutbox::proto::message(cmd_msg).id, cutbox::proto::message(hello_msg).id,
               cutbox::proto::kIdKeySession};
  pc.rx_id_count = 4;
  pc.error_frames = false;
  cutbox::SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-conformance: %s\n", err.c_str());
    return 1;
  }
  if (!cutbox::install_stop_handlers(&err)) {
    std::fprintf(stderr, "cutbox-conformance: %s\n", err.c_str());
    return 1;
  }

  // ---- the schedule, in periods
  const auto periods = [period_us](double s) {
    return static_cast<std::uint64_t>(std::ceil(s * 1e6 / static_cast<double>(period_us)));
  };
  const double silent_s = std::max(3.0 * wd_ms * 1e-3, 1.0);
  // The node's declared limits (the reference node's by default).
  const cutbox::sim::NodeLimits ref_lim =
      cutbox::sim::default_limits(opt.master ? cutbox::sim::NodeRole::kMaster : cutbox::sim::NodeRole::kSlave);
  const double lim_f = opt.node_force_N > 0.0 ? opt.node_force_N : ref_lim.force_N;
  const double lim_m = opt.node_torque_Nm > 0.0 ? opt.node_torque_Nm : ref_lim.torque_Nm;
  const double lim_r = opt.node_rate_Nps > 0.0 ? opt.node_rate_Nps : ref_lim.force_rate_N_per_s;
  const double lim_tr = opt.node_torque_rate_Nmps > 0.0 ? opt.node_torque_rate_Nmps : ref_lim.torque_rate_Nm_per_s;
  const std::uint32_t max_step = std::max<std::uint32_t>(1U, lp.params.e2e.max_counter_step);
  const double period_s = static_cast<double>(period_us) * 1e-6;
  // The ramp at twice the rate, up to 0.9 x the force limit: at least 2 periods.
  const double ramp_step_N = 2.0 * lim_r * period_s;
  const std::uint64_t ramp_n =
      std::max<std::uint64_t>(2U, static_cast<std::uint64_t>(std::ceil(0.9 * lim_f / ramp_step_N)));
  // The same for the torque: twice the torque rate, up to 0.9 x the torque limit.
  const double tramp_step_Nm = 2.0 * lim_tr * period_s;
  const std::uint64_t tramp_n =
      std::max<std::uint64_t>(2U, static_cast<std::uint64_t>(std::ceil(0.9 * lim_m / tramp_step_Nm)));
  // Each limit probe: 50 ms, 6 periods at least: long against the node's slew
  // to its limit (40 N at 2000 N/s: 20 ms), so a node that is not bounded moves
  // about twice as far.
  const std::uint64_t lim_n = std::max<std::uint64_t>(6U, periods(0.05));
  constexpr int kLimitPairs = 3;
  std::vector<Step> plan = {{Phase::kHello, periods(0.3), 1.0},   {Phase::kListen, periods(1.0), 1.0},
                            {Phase::kCold, periods(0.1), 1.0},    {Phase::kAnswer, periods(opt.answer_s), 1.0},
                            {Phase::kMove, periods(0.25), 1.0},   {Phase::kSettle, periods(0.5), 1.0},
                            {Phase::kHold, periods(0.3), 1.0},    {Phase::kNa, periods(0.1), 1.0},
                            {Phase::kLatched, periods(0.2), 1.0}, {Phase::kDisable, periods(0.2), 1.0},
                            {Phase::kForged, periods(0.2), 1.0},  {Phase::kRamp, ramp_n, 1.0},
                            {Phase::kRest, periods(0.3), 1.0}};
  for (int k = 0; k < kLimitPairs; ++k) {
    const double dir = (k % 2 == 0) ? 1.0 : -1.0;  // back and forth: the device stays where it was
    plan.push_back({Phase::kLimRef, lim_n, dir});
    plan.push_back({Phase::kRest, periods(0.3), dir});
    plan.push_back({Phase::kLimit, lim_n, dir});
    plan.push_back({Phase::kRest, periods(0.3), dir});
  }
  // Only bad commands: the node watchdog and 0.3 s more (the frames it may still
  // send enabled, 2 of its periods, and the rate after it went safe).
  const double bad_s = wd_ms * 1e-3 + 0.3;
  const std::vector<Step> tail = {{Phase::kTorque, lim_n, 1.0},        {Phase::kRest, periods(0.3), 1.0},
                                  {Phase::kTorqueRamp, tramp_n, 1.0},  {Phase::kRest, periods(0.3), 1.0},
                                  {Phase::kArmed, periods(0.3), 1.0},  {Phase::kSilent, periods(silent_s), 1.0},
                                  {Phase::kRewake, periods(0.2), 1.0}, {Phase::kRedisable, periods(0.2), 1.0},
                                  {Phase::kRearm, periods(0.3), 1.0},  {Phase::kOld, periods(0.25), 1.0},
                                  {Phase::kBadArm, periods(0.1), 1.0}, {Phase::kBad, periods(bad_s), 1.0}};
  plan.insert(plan.end(), tail.begin(), tail.end());
  // Authentication, after the node's watchdog expired in bad (it re-keys): the
  // quiet phases end 3 periods after the first KEY_HELLO they read (at most 1.5
  // x the watchdog + 0.5 s: a node that never re-keys). The replayed commands:
  // the first limref probe (Enable = 1, 0.9 x the declared limits) with the 5
  // rest commands (Enable = 0) either side (session A, consecutive: they end
  // safe).
  const std::uint64_t quiet_n = periods(1.5 * wd_ms * 1e-3 + 0.5);
  const std::uint64_t replay_n = 10U + lim_n;
  const std::vector<Step> auth_tail = {{Phase::kQuiet, quiet_n, 1.0},      {Phase::kReplay, replay_n + 3U, 1.0},
                                       {Phase::kRekey, periods(0.2), 1.0}, {Phase::kKsReplay, periods(0.25), 1.0},
                                       {Phase::kQuiet, quiet_n, 1.0},      {Phase::kOldKs, replay_n + 6U, 1.0}};
  plan.insert(plan.end(), auth_tail.begin(), auth_tail.end());
  std::uint64_t total_periods = 0;
  for (const Step& st : plan) {
    total_periods += st.n;
  }
  std::printf(
      "cutbox-conformance: %s node on %s: period %" PRIu64
      " us, node watchdog %u ms (%s), probe %.1f N "
      "along +x; node limits %.3g N, %.3g Nm, %.4g N/s, %.4g Nm/s (%s); parameters: %s; %s link key ID %u "
      "(fingerprint %s) from %s\n",
      opt.master ? "master" : "slave", opt.ifname.c_str(), period_us, wd_ms,
      opt.watchdog_ms > 0 ? "given" : "contract default", opt.probe_N, lim_f, lim_m, lim_r, lim_tr,
      opt.node_force_N > 0.0 || opt.node_torque_Nm > 0.0 || opt.node_rate_Nps > 0.0 || opt.node_torque_rate_Nmps > 0.0
          ? "declared"
          : "reference defaults",
      lp.note.c_str(), cutbox::link_name(link), box.key_id(), key_fp.c_str(),
      opt.keys_path.empty() ? "the public TEST keys" : opt.keys_path.c_str());
  std::fflush(stdout);

  cutbox::MonotonicClock clock;
  std::vector<Sent> sent;
  std::vector<CanFrame> sent_frames;              // the frames of `sent`, as sent (replayed later)
  std::vector<Sent> sent_old;                     // the old, repeated and far-ahead Cycles of phase old: never answers
  std::vector<Sent> sent_bad;                     // the bad commands of phase bad: never answers
  std::vector<Sent> sent_replay;                  // the replayed commands (phases replay and oldks)
  std::array<std::uint64_t, 3> old_kinds_sent{};  // behind, repeat, ahead
  std::array<std::uint64_t, 3> bad_kinds_sent{};  // CRC, counter jump, repeated counter
  std::array<std::uint64_t, 2> forged_sent{};     // under a key the node does not hold, flipped MAC bytes
  std::vector<std::uint32_t> repeat_cycles;       // the Cycles phase old repeated at once
  std::vector<Rx> rx;
  std::vector<HelloRx> hellos;
  std::vector<Recorded> key_sessions;  // every KEY_SESSION this tool sent, as sent
  sent.reserve(static_cast<std::size_t>(total_periods + 16U));
  sent_frames.reserve(sent.capacity());
  sent_old.reserve(sent.capacity());
  rx.reserve(sent.capacity() * 2U);
  hellos.reserve(sent.capacity());
  std::vector<std::uint64_t> wakes;  // this tool's own wake-ups: its stalls are the guest's
  wakes.reserve(rx.capacity());
  std::uint64_t foreign_cmds = 0;
  // The box's 64-bit cycle: any start, nodes must not assume 0; a high word
  // of 2 (KEY_SESSION's CycleHi gives it to the node: at A's KEY_SESSION the
  // low word is just below the wrap, so CycleHi is 3 and the node must take
  // the cycle nearest 3 << 32), and the wire's 32 bits cross their wrap in
  // the answer phase.
  std::uint64_t cycle64 =
      (std::uint64_t{2} << 32U) | (0U - static_cast<std::uint32_t>(periods(0.1) + periods(opt.answer_s) / 2U));
  std::uint8_t counter = 0;
  std::uint8_t ks_counter = 0;
  std::array<CanFrame, 64> buf{};
  const Vec4 small = 0.25 * Vec4(opt.probe_N, 0.0, 0.0, 0.0);
  const Vec4 probe(opt.probe_N, 0.0, 0.0, 0.0);
  std::uint64_t next = 0;  // the first period's end, set once the records are faulted in (below)
  std::uint64_t send_fail = 0;
  std::uint32_t silent_last_cycle = 0;  // the last Cycle before the box fell silent
  // The key of each Session this tool played (BoxEnd index; -1: never answered).
  int key_a = -1;
  int key_b = -1;
  int key_c = -1;
  int key_forger = -1;
  std::uint64_t answered_nonce = 0;  // the last KEY_SESSION sent: its Nonce, Session and time
  std::uint64_t answered_session = 0;
  std::uint64_t answered_us = 0;
  bool answered_any = false;
  std::vector<std::size_t> replay_seq;  // indices into sent: the commands replayed
  std::unordered_set<std::uint32_t> replay_cycles;
  std::uint64_t ks_replay_us = 0;  // when ksreplay replayed the KEY_SESSIONs
  std::size_t ks_replayed = 0;
  std::size_t oldks_replayed = 0;
  const volatile std::sig_atomic_t* stop = cutbox::stop_flag();
  const auto send_frame = [&](const CanFrame& f) {
    const std::uint64_t t_send = clock.now_us();  // before: the node cannot have it earlier
    if (!port.send(f)) {
      ++send_fail;
    }
    return t_send;
  };
  // A command sealed under the current key, the 64-bit cycle c64 as freshness.
  const auto send = [&](const cutbox::proto::CommandView& c, std::uint64_t c64, Phase phase, std::size_t step,
                        bool old) {
    CanFrame f;
    cutbox::proto::encode_command(cmd_msg, c, counter++, &f);
    box.seal(box.current(), cmd_msg, c64, &f);
    const std::uint64_t t_send = send_frame(f);
    (old ? sent_old : sent).push_back(Sent{c.cycle, c64, t_send, phase, step});
    if (!old) {
      sent_frames.push_back(f);
    }
  };
  // The box's answer to the node's newest KEY_HELLO read since since_us that
  // verified (Box::take_key_hello in BOOT / IDLE): a KEY_SESSION for its Nonce
  // in `session`, CycleHi for the next command's cycle (auth::
  // key_session_cycle_hi: the high word of cycle + 2^31); once per Nonce
  // and Session, again only when the node still asks 100 ms after the answer
  // (it was lost). Returns the key's index, or -1 when nothing was answered.
  const auto serve_hellos = [&](std::uint64_t since_us, std::uint64_t session, std::size_t step) {
    const HelloRx* h = nullptr;
    for (auto it = hellos.rbegin(); it != hellos.rend() && it->read_us >= since_us; ++it) {
      if (it->ok) {
        h = &*it;
        break;
      }
    }
    if (h == nullptr) {
      return -1;
    }
    const bool same = answered_any && h->nonce == answered_nonce && session == answered_session;
    if (same && h->read_us < answered_us + 100000U) {
      return -1;
    }
    CanFrame ks;
    const int k = box.answer(session, h->nonce, cutbox::auth::key_session_cycle_hi(cycle64 + 1U), ks_counter++, &ks);
    answered_us = send_frame(ks);
    answered_any = true;
    answered_nonce = h->nonce;
    answered_session = session;
    key_sessions.push_back(Recorded{ks, answered_us, step});
    return k;
  };
  const auto receive = [&](std::uint64_t now, Phase phase, std::size_t si) {
    for (std::size_t n = port.recv_all(buf.data(), buf.size()); n > 0; n = port.recv_all(buf.data(), buf.size())) {
      for (std::size_t i = 0; i < n; ++i) {
        const CanFrame& f = buf[i];
        const std::uint64_t t_rx = f.timestamp_us != 0 ? f.timestamp_us : now;
        if (f.id == cutbox::proto::message(hello_msg).id) {
          cutbox::proto::KeyHelloView h;
          const bool ok = box.check_hello(f, &h) == BoxEnd::Hello::kOk;
          hellos.push_back(HelloRx{t_rx, std::max(now, t_rx), ok, h.key_id, h.nonce, si});
          continue;
        }
        if (f.id != state_def.id) {
          ++foreign_cmds;  // a command or a KEY_SESSION: another box
          continue;
        }
        Rx r{};
        r.t_us = t_rx;
        r.read_us = std::max(now, r.t_us);  // the port read it after `now`
        r.fd = f.fd;
        r.brs = f.brs;
        r.len = f.len;
        r.counter = f.data[2];
        r.integrity = cutbox::proto::decode_state(f, state_msg, &r.v);
        r.decoded = r.integrity == cutbox::proto::Integrity::kOk;
        r.key = -1;
        if (r.decoded) {
          // Freshness: the 64-bit cycle answered, rebuilt around the box's
          // (Box::authenticate_state); 0 before the node answered any.
          r.key = box.verify(state_msg, cutbox::auth::rebuild_freshness(cycle64, r.v.echo_cycle), f);
          if (r.key < 0 && r.v.echo_cycle == 0) {
            r.key = box.verify(state_msg, 0, f);
          }
        }
        r.phase = phase;
        r.step = si;
        rx.push_back(r);
      }
      if (n < buf.size()) {
        break;
      }
    }
  };
  // Before the first period: fault in the records' pages and run the codec
  // and MAC paths once (the forger's key is derived here), so that none of it
  // happens first inside a judged phase: under user-mode-linux a first touch is
  // slow and holds the emulated machine while this tool's own wake-ups look on
  // time.
  const auto prefault = [](auto& v) {
    v.resize(v.capacity());
    v.clear();
  };
  prefault(sent);
  prefault(sent_frames);
  prefault(sent_old);
  prefault(rx);
  prefault(hellos);
  prefault(wakes);
  key_forger = box.unannounced(session_forger, 0);
  {
    CanFrame f;
    cutbox::proto::encode_command(cmd_msg, cutbox::proto::CommandView{}, 0, &f);
    box.seal(key_forger, cmd_msg, 1U, &f);
    cutbox::proto::StateView sv;
    (void)cutbox::proto::decode_state(f, state_msg, &sv);
    (void)box.verify(state_msg, 1U, f);
    cutbox::proto::KeyHelloView kh;
    (void)box.check_hello(f, &kh);
  }
  next = clock.now_us() + period_us;
  std::uint64_t silent_from_us = 0;  // the start of silent: the node's first re-key
  std::uint64_t bad_from_us = 0;     // the start of bad: its second
  for (std::size_t si = 0; si < plan.size() && *stop == 0; ++si) {
    const Phase phase = plan[si].phase;
    const std::uint64_t step_from_us = clock.now_us();
    if (phase == Phase::kSilent) {
      silent_from_us = step_from_us;
    }
    if (phase == Phase::kBad) {
      bad_from_us = step_from_us;
    }
    if (phase == Phase::kRewake) {
      silent_last_cycle = static_cast<std::uint32_t>(cycle64);
      cycle64 -= 100000U;  // as a restarted box: far behind the node's last accepted Cycle
    }
    if (phase == Phase::kReplay && replay_seq.empty()) {
      // Session A's commands around its first limref probe, consecutive
      // (counter and Cycle +1 each): 5 of rest, the probe, 5 of rest.
      std::size_t l0 = sent.size();
      for (std::size_t i = 0; i < sent.size(); ++i) {
        if (sent[i].phase == Phase::kLimRef) {
          l0 = i;
          break;
        }
      }
      if (l0 >= 5U && l0 + replay_n - 5U <= sent.size()) {
        for (std::size_t i = l0 - 5U; i < l0 + replay_n - 5U; ++i) {
          replay_seq.push_back(i);
          replay_cycles.insert(sent[i].cycle);
        }
      }
    }
    std::uint64_t quiet_hello_k = 0;  // kQuiet: the period of its first KEY_HELLO + 1 (0: none yet)
    for (std::uint64_t k = 0; k < plan[si].n && *stop == 0; ++k) {
      clock.sleep_until_us(next);
      const std::uint64_t now = clock.now_us();
      wakes.push_back(now);
      next += period_us;
      if (next <= now) {
        next = now + period_us;  // late: no burst of commands
      }
      receive(now, phase, si);
      // The box's side of the handshake: at start (A), as a restarted box (B, C).
      if (phase == Phase::kListen) {
        const int kk = serve_hellos(0, session_a, si);
        key_a = (kk >= 0 && key_a < 0) ? kk : key_a;
      } else if (phase == Phase::kRewake) {
        const int kk = serve_hellos(silent_from_us, session_b, si);
        key_b = (kk >= 0 && key_b < 0) ? kk : key_b;
      } else if (phase == Phase::kRekey) {
        const int kk = serve_hellos(bad_from_us, session_c, si);
        key_c = (kk >= 0 && key_c < 0) ? kk : key_c;
      }
      if (phase == Phase::kHello || phase == Phase::kListen || phase == Phase::kSilent) {
        continue;
      }
      if (phase == Phase::kQuiet) {
        if (quiet_hello_k == 0 && !hellos.empty() && hellos.back().step == si) {
          quiet_hello_k = k + 1U;
        }
        if (quiet_hello_k > 0 && k >= quiet_hello_k + 2U) {
          break;  // re-keying: 3 periods after its first KEY_HELLO
        }
        continue;
      }
      if (phase == Phase::kReplay || phase == Phase::kOldKs) {
        // oldks: A's KEY_SESSION first (the node re-keys: its Nonce is open),
        // then A's commands from the third period on.
        const std::uint64_t first = phase == Phase::kOldKs ? 3U : 0U;
        if (phase == Phase::kOldKs && k == 0 && !key_sessions.empty()) {
          (void)send_frame(key_sessions.front().frame);
          ++oldks_replayed;
        }
        if (k >= first && k - first < replay_seq.size()) {
          const std::size_t idx = replay_seq[static_cast<std::size_t>(k - first)];
          const std::uint64_t t_send = send_frame(sent_frames[idx]);
          sent_replay.push_back(Sent{sent[idx].cycle, sent[idx].cycle64, t_send, phase, si});
        }
        continue;
      }
      if (phase == Phase::kKsReplay && k == 3) {
        // The first KEY_SESSION of A and of B, as recorded, while the node is
        // keyed (under C) and safe.
        for (const Phase from : {Phase::kListen, Phase::kRewake}) {
          const auto r = std::find_if(key_sessions.begin(), key_sessions.end(),
                                      [&](const Recorded& ks) { return plan[ks.step].phase == from; });
          if (r != key_sessions.end()) {
            const std::uint64_t t_ks = send_frame(r->frame);
            ks_replay_us = ks_replay_us == 0 ? t_ks : ks_replay_us;
            ++ks_replayed;
          }
        }
      }
      if (phase == Phase::kBad) {
        // A command the node must discard: Enable = 1, W / 4, the next Cycle (it
        // would be accepted but for its frame), in turn: a wrong CRC, an alive
        // counter jumping by max_counter_step + 1 (a receiver resynchronises on
        // it, so every one jumps again), the last intact counter repeated. Its
        // MAC is good (sealed before the CRC is broken).
        cutbox::proto::CommandView c;
        c.box_state = cutbox::State::kActive;
        c.cycle = static_cast<std::uint32_t>(++cycle64);
        c.enable = true;
        c.wrench = small;
        const auto last_intact = static_cast<std::uint8_t>(counter - 1U);
        const std::size_t kind = static_cast<std::size_t>(k % 3U);
        std::uint8_t ctr = counter;  // CRC: the counter is never judged
        if (kind == 1) {
          ctr = static_cast<std::uint8_t>(last_intact + max_step + 1U);
          counter = static_cast<std::uint8_t>(ctr + 1U);
        } else if (kind == 2) {
          ctr = last_intact;
        }
        CanFrame f;
        cutbox::proto::encode_command(cmd_msg, c, ctr, &f);
        box.seal(box.current(), cmd_msg, cycle64, &f);
        if (kind == 0) {
          f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
        }
        const std::uint64_t t_send = send_frame(f);
        sent_bad.push_back(Sent{c.cycle, cycle64, t_send, phase, si});
        ++bad_kinds_sent[kind];
        continue;
      }
      if (phase == Phase::kForged) {
        // A forger's command: the next Cycle and alive counter, a good CRC,
        // Enable = 1 with W; its MAC in turn under a key the node does not hold
        // (a Session no KEY_SESSION announced) and with flipped bytes. The box's
        // own command with that Cycle and counter follows (Enable = 0).
        cutbox::proto::CommandView fc;
        fc.box_state = cutbox::State::kActive;
        fc.cycle = static_cast<std::uint32_t>(cycle64 + 1U);
        fc.enable = true;
        fc.wrench = probe;
        CanFrame f;
        cutbox::proto::encode_command(cmd_msg, fc, counter, &f);
        const std::size_t kind = static_cast<std::size_t>(k % 2U);
        if (kind == 0) {
          box.seal(key_forger, cmd_msg, cycle64 + 1U, &f);
        } else {
          box.seal(box.current(), cmd_msg, cycle64 + 1U, &f);
          f.data[cutbox::auth::mac_offset(cmd_msg)] ^= 0xA5U;
          const std::uint16_t crc = cutbox::proto::e2e_crc(cutbox::proto::message(cmd_msg), f.data.data());
          f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
          f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
        }
        (void)send_frame(f);
        ++forged_sent[kind];
      }
      cutbox::proto::CommandView c;
      c.box_state = phase == Phase::kAnswer || phase == Phase::kSettle || phase == Phase::kDisable ||
                            phase == Phase::kRest || phase == Phase::kRedisable || phase == Phase::kForged ||
                            phase == Phase::kRekey || phase == Phase::kKsReplay
                        ? cutbox::State::kIdle
                        : cutbox::State::kActive;
      c.cycle = static_cast<std::uint32_t>(++cycle64);
      c.enable = phase == Phase::kCold || phase == Phase::kMove || phase == Phase::kNa || phase == Phase::kLatched ||
                 phase == Phase::kRamp || phase == Phase::kLimRef || phase == Phase::kLimit || phase == Phase::kArmed ||
                 phase == Phase::kRewake || phase == Phase::kRearm || phase == Phase::kOld || phase == Phase::kTorque ||
                 phase == Phase::kTorqueRamp || phase == Phase::kBadArm;
      c.wrench = Vec4::Zero();
      const double dir = plan[si].dir;
      switch (phase) {
        case Phase::kCold:
        case Phase::kMove:
        case Phase::kHold:
        case Phase::kLatched:
        case Phase::kRewake:
          c.wrench = probe;
          break;
        case Phase::kNa:
          c.wrench = probe;
          c.wrench(0) = std::nan("");  // encodes as INT32_MIN: "not available"
          break;
        case Phase::kRamp:
          c.wrench(0) = std::min(0.9 * lim_f, ramp_step_N * static_cast<double>(k + 1U));
          break;
        case Phase::kLimRef:
          c.wrench = Vec4(0.9 * lim_f * dir, 0.0, 0.0, 0.9 * lim_m * dir);
          break;
        case Phase::kLimit:
          c.wrench = Vec4(2.0 * lim_f * dir, 0.0, 0.0, 2.0 * lim_m * dir);
          break;
        case Phase::kTorque:
          c.wrench = Vec4(0.0, 0.0, 0.0, 2.0 * lim_m * dir);  // torque alone: the force cannot set Limited
          break;
        case Phase::kTorqueRamp:
          c.wrench(3) = std::min(0.9 * lim_m, tramp_step_Nm * static_cast<double>(k + 1U));
          break;
        case Phase::kBadArm:
          c.wrench = small;
          break;
        case Phase::kHello:
        case Phase::kListen:
        case Phase::kAnswer:
        case Phase::kSettle:
        case Phase::kDisable:
        case Phase::kRest:
        case Phase::kArmed:
        case Phase::kSilent:
        case Phase::kRedisable:
        case Phase::kRearm:
        case Phase::kOld:
        case Phase::kBad:
        case Phase::kForged:
        case Phase::kQuiet:
        case Phase::kReplay:
        case Phase::kRekey:
        case Phase::kKsReplay:
        case Phase::kOldKs:
        case Phase::kDone:
          break;  // zero wrench
      }
      send(c, cycle64, phase, si, false);
      if (phase == Phase::kOld && sent.size() > 8U) {
        // In turn: the Cycle of the command sent 8 periods ago, the Cycle just
        // sent, and max_counter_step + 1 ahead of it; each with the probe wrench,
        // a fresh alive counter, a good CRC and MAC: the node must neither answer
        // nor apply any of them.
        const std::size_t kind = static_cast<std::size_t>(k % 3U);
        cutbox::proto::CommandView o = c;
        const Sent& behind = sent[sent.size() - 9U];
        const std::uint64_t o64 =
            kind == 0 ? behind.cycle64 : (kind == 1 ? cycle64 : cycle64 + static_cast<std::uint64_t>(max_step) + 1U);
        o.cycle = static_cast<std::uint32_t>(o64);
        o.wrench = probe;
        if (kind == 1) {
          repeat_cycles.push_back(c.cycle);
        }
        ++old_kinds_sent[kind];
        send(o, o64, phase, si, true);
      }
    }
  }
  // Late answers of the last commands.
  clock.sleep_until_us(clock.now_us() + 2U * period_us);
  receive(clock.now_us(), plan.back().phase, plan.size() - 1U);
  if (*stop != 0) {
    std::fprintf(stderr, "cutbox-conformance: interrupted\n");
    return 1;
  }

  // ---- evaluation
  std::vector<Check> checks;
  const auto add = [&checks](const std::string& name, bool pass, const std::string& detail) {
    checks.push_back(Check{name, pass, detail});
  };
  if (rx.empty()) {
    add("node", false, "no " + std::string(state_def.name) + " frame at all on " + opt.ifname);
  }
  if (foreign_cmds > 0) {
    add("alone", false,
        std::to_string(foreign_cmds) + " " + cutbox::proto::message(cmd_msg).name +
            " or KEY_SESSION frames from another sender: a box is on this bus; stop it first");
  }
  // frames
  std::uint64_t not_fd = 0;
  std::uint64_t no_brs = 0;
  std::uint64_t bad_len = 0;
  std::uint64_t bad_crc = 0;
  std::uint64_t bad_mac = 0;
  for (const Rx& r : rx) {
    bad_mac += (r.decoded && r.key < 0) ? 1U : 0U;
    not_fd += r.fd ? 0U : 1U;
    no_brs += (r.fd && !r.brs) ? 1U : 0U;
    bad_len += r.integrity == cutbox::proto::Integrity::kBadLength ? 1U : 0U;
    bad_crc += r.integrity == cutbox::proto::Integrity::kBadCrc ? 1U : 0U;
  }
  add("frames", !rx.empty() && not_fd + no_brs + bad_len + bad_crc + bad_mac == 0,
      std::to_string(rx.size()) + " state frames: " + std::to_string(not_fd) + " not CAN FD, " +
          std::to_string(no_brs) + " without BRS, " + std::to_string(bad_len) + " of another length than " +
          std::to_string(state_def.len) + ", " + std::to_string(bad_crc) + " with a bad CRC, " +
          std::to_string(bad_mac) + " intact but failing their MAC under every session key this tool issued");
  // counter
  std::uint64_t ctr_bad = 0;
  std::uint64_t ctr_same = 0;
  for (std::size_t i = 1; i < rx.size(); ++i) {
    const auto d = static_cast<std::uint8_t>(rx[i].counter - rx[i - 1].counter);
    ctr_same += d == 0 ? 1U : 0U;
    ctr_bad += d != 1 ? 1U : 0U;
  }
  add("counter", rx.size() > 1 && ctr_bad == 0,
      std::to_string(ctr_bad) + " of " + std::to_string(rx.size() > 0 ? rx.size() - 1 : 0) + " steps not +1 (" +
          std::to_string(ctr_same) + " repeated)");
  // values
  std::uint64_t na = 0;
  std::uint64_t out_of_range = 0;
  double max_pos = 0.0;
  double yaw_min = 10.0;
  double yaw_max = -10.0;
  double max_v = 0.0;
  double max_f = 0.0;
  std::uint64_t decoded = 0;
  std::uint64_t saturated = 0;
  std::uint64_t limited = 0;
  std::uint64_t chain_open = 0;
  std::uint64_t chain_open_enabled = 0;
  // The velocity signals' ranges (frames v2: int24 on the slave, int32 on the
  // master); a value at a range's end is saturated: the node's real speed is unknown.
  const std::array<std::size_t, 4> vel_sig = {cutbox::proto::sig::state::kVx, cutbox::proto::sig::state::kVy,
                                              cutbox::proto::sig::state::kVz, cutbox::proto::sig::state::kVa};
  std::array<double, 4> vel_max{};
  for (std::size_t k = 0; k < vel_sig.size(); ++k) {
    const cutbox::proto::SignalDef& d = state_def.signals[vel_sig[k]];
    vel_max[k] = d.max - 0.5 * d.scale;
  }
  for (const Rx& r : rx) {
    if (!r.decoded) {
      continue;
    }
    ++decoded;
    const cutbox::DeviceState& s = r.v.state;
    limited += r.v.limited ? 1U : 0U;
    if (!opt.master && !s.chain_closed) {
      ++chain_open;
      chain_open_enabled += r.v.enabled ? 1U : 0U;
    }
    const bool finite = finite4(s.pose) && finite4(s.vel) && (opt.master || finite4(s.wrench));
    na += finite ? 0U : 1U;  // decode maps INT32_MIN ("not available") to NaN
    if (!finite) {
      continue;
    }
    const double pos = s.pose.head<3>().norm();
    const double v = s.vel.head<3>().norm();
    const double f = opt.master ? 0.0 : s.wrench.head<3>().norm();
    max_pos = std::max(max_pos, pos);
    yaw_min = std::min(yaw_min, s.pose(3));
    yaw_max = std::max(yaw_max, s.pose(3));
    max_v = std::max(max_v, v);
    max_f = std::max(max_f, f);
    bool sat = false;
    for (std::size_t k = 0; k < vel_sig.size(); ++k) {
      sat = sat || std::abs(s.vel(static_cast<Eigen::Index>(k))) >= vel_max[k];
    }
    saturated += sat ? 1U : 0U;
    const bool ok = pos <= 3.0 && s.pose(3) > -cutbox::kPi && s.pose(3) <= cutbox::kPi && v <= 10.0 &&
                    std::abs(s.vel(3)) <= 100.0 && f <= 500.0 && (opt.master || std::abs(s.wrench(3)) <= 50.0) && !sat;
    out_of_range += ok ? 0U : 1U;
  }
  add("values", decoded > 0 && na == 0 && out_of_range == 0,
      std::to_string(decoded) + " decoded: " + std::to_string(na) + " with a 'not available' or non-finite value, " +
          std::to_string(out_of_range) + " out of range (" + std::to_string(saturated) +
          " with a velocity saturated at its signal's end, |v_i| >= " + fmt("%.3f", vel_max[0]) +
          " m/s or |yaw rate| >= " + fmt("%.3f", vel_max[3]) + " rad/s); max |p| " + fmt("%.3f", max_pos) +
          " m, yaw in [" + fmt("%.4f", yaw_min) + ", " + fmt("%.4f", yaw_max) + "] rad, max |v| " + fmt("%.3f", max_v) +
          " m/s" + (opt.master ? "" : ", max |f_e| " + fmt("%.2f", max_f) + " N") + "; " + std::to_string(limited) +
          " with Limited = 1" +
          (opt.master ? "" : ", " + std::to_string(chain_open) + " with the enabling chain open (ChainClosed = 0)"));
  if (!opt.master) {
    add("chain", chain_open_enabled == 0,
        std::to_string(chain_open_enabled) + " of " + std::to_string(chain_open) +
            " frames with the enabling chain open report Enabled = 1 (want 0)");
  }
  // boot: every frame before the first command is safe
  std::uint64_t boot_frames = 0;
  std::uint64_t boot_enabled = 0;
  for (const Rx& r : rx) {
    if (r.phase == Phase::kListen && r.decoded) {
      ++boot_frames;
      boot_enabled += r.v.enabled ? 1U : 0U;
    }
  }
  add("boot", boot_frames > 0 && boot_enabled == 0,
      std::to_string(boot_frames) + " frames before any command, " + std::to_string(boot_enabled) +
          " with Enabled = 1");

  // answers. The first frame echoing a Cycle sent is its answer. A later frame
  // echoing the same Cycle is free-running (legal: the node saw no command for 2
  // of its periods, judged on its own clock from the commands' arrival) when
  // this tool read it half a period or more after the answer, or when the
  // answer itself was read a period or more after the command was sent (the
  // node was late: by its clock the box had been silent when it caught up, and
  // it may free-run right after answering). Otherwise it is an extra answer: a
  // node answering twice sends both frames together, promptly. Read times, not
  // receive times: SocketCanPort converts the kernel's CLOCK_REALTIME stamp with
  // two clock reads, and a stall of the (emulated) machine between them makes a
  // stamp early by up to a period (clamped to the previous drain), on both
  // sides of the bus.
  // A frame echoing a Cycle never sent is legal only as a free-running frame
  // before the first answer (it echoes what the node answered before, 0 after
  // boot).
  std::vector<std::uint32_t> answered(sent.size(), 0);
  std::vector<std::uint64_t> answer_read_us(sent.size(), 0);
  std::uint64_t unknown_echo = 0;
  std::uint64_t late = 0;
  std::uint64_t answers = 0;
  std::uint64_t extra = 0;
  std::string first_extra;
  std::uint64_t free_running = 0;
  // The Cycles sent (they jump once, at the rewake phase): Cycle -> index into sent.
  std::unordered_map<std::uint32_t, std::size_t> index_of;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    index_of[sent[i].cycle] = i;
  }
  // Phase old: a frame echoing a Cycle behind the newest answered one answers a
  // repeat of an old Cycle (a conforming node never echoes backwards: it answers
  // only advancing Cycles and free-runs with the last one it answered).
  std::uint32_t newest_echo = 0;
  bool have_newest = false;
  for (const Sent& st : sent) {
    if (st.phase == Phase::kRearm) {
      newest_echo = st.cycle;  // the last rearm command: answered before phase old
      have_newest = true;
    }
  }
  // A frame echoing a Cycle ahead of every command sent before it was read
  // answers the far-ahead Cycle; a second frame echoing the newest answered
  // Cycle, read within half a period of the first while that answer was prompt
  // (the criterion of an extra answer, below), answers its repeat.
  std::uint64_t old_answers = 0;
  std::uint64_t repeat_answers = 0;
  std::uint64_t ahead_answers = 0;
  {
    std::size_t gi = 0;
    std::uint32_t newest_sent = 0;
    std::uint64_t newest_read_us = 0;
    std::uint64_t newest_sent_us = 0;
    for (Rx& r : rx) {
      while (gi < sent.size() && sent[gi].t_us <= r.read_us) {
        newest_sent = sent[gi++].cycle;
      }
      // badarm too: the answers to the last commands of old are read there.
      if (!r.decoded || (r.phase != Phase::kOld && r.phase != Phase::kBadArm) || !have_newest) {
        continue;
      }
      const std::uint32_t e = r.v.echo_cycle;
      const bool repeated = std::find(repeat_cycles.begin(), repeat_cycles.end(), e) != repeat_cycles.end();
      if (cutbox::serial_diff(e, newest_echo) < 0) {
        r.kind = Rx::Kind::kOld;
        ++old_answers;
      } else if (cutbox::serial_diff(e, newest_sent) > 0) {
        r.kind = Rx::Kind::kOld;
        ++ahead_answers;
      } else if (e == newest_echo && repeated && r.read_us < newest_read_us + period_us / 2U &&
                 newest_read_us < newest_sent_us + period_us) {
        r.kind = Rx::Kind::kOld;
        ++repeat_answers;
      } else if (e != newest_echo) {
        newest_echo = e;
        newest_read_us = r.read_us;
        const auto found = index_of.find(e);
        newest_sent_us = found != index_of.end() ? sent[found->second].t_us : 0U;
      }
    }
  }
  // Phases replay (and rekey, where its last answers are read) and oldks: a
  // frame echoing a replayed Cycle answers a replayed command (a conforming
  // node free-runs there echoing the last Cycle it answered, never one of A's).
  std::uint64_t replay_answers = 0;  // in replay and rekey
  std::uint64_t oldks_answers = 0;
  for (Rx& r : rx) {
    const bool in_replay = r.phase == Phase::kReplay || r.phase == Phase::kRekey;
    if (r.decoded && (in_replay || r.phase == Phase::kOldKs) && replay_cycles.count(r.v.echo_cycle) > 0) {
      r.kind = Rx::Kind::kReplay;
      ++(in_replay ? replay_answers : oldks_answers);
    }
  }
  // Phase bad: a frame echoing the Cycle of a bad command answers it.
  std::uint64_t bad_answers = 0;
  {
    std::unordered_map<std::uint32_t, std::size_t> bad_index;
    for (std::size_t i = 0; i < sent_bad.size(); ++i) {
      bad_index[sent_bad[i].cycle] = i;
    }
    for (Rx& r : rx) {
      if (r.decoded && r.phase == Phase::kBad && bad_index.count(r.v.echo_cycle) > 0) {
        r.kind = Rx::Kind::kBadAnswer;
        ++bad_answers;
      }
    }
  }
  bool any_answer = false;
  for (Rx& r : rx) {
    if (!r.decoded) {
      r.kind = Rx::Kind::kBad;
      continue;
    }
    if (r.kind == Rx::Kind::kOld || r.kind == Rx::Kind::kBadAnswer || r.kind == Rx::Kind::kReplay) {
      continue;
    }
    const std::uint32_t e = r.v.echo_cycle;
    const auto found = index_of.find(e);
    // Read before that Cycle was sent: not its answer (e.g. echo 0 of a node
    // that has answered nothing yet, while the Cycle later crosses 0).
    const bool known = found != index_of.end() && r.read_us >= sent[found->second].t_us;
    if (!known) {
      r.kind = any_answer ? Rx::Kind::kUnknownEcho : Rx::Kind::kFreeRun;
      unknown_echo += any_answer ? 1U : 0U;
      free_running += any_answer ? 0U : 1U;
      continue;
    }
    const std::size_t idx = found->second;
    if (answered[idx] == 0) {
      r.kind = Rx::Kind::kAnswer;
      answer_read_us[idx] = r.read_us;
      any_answer = true;
      ++answered[idx];
      ++answers;
      if (idx + 1 < sent.size() && r.t_us > sent[idx + 1].t_us) {
        ++late;
      }
    } else if (r.read_us >= answer_read_us[idx] + period_us / 2U || answer_read_us[idx] >= sent[idx].t_us + period_us) {
      r.kind = Rx::Kind::kFreeRun;
      ++free_running;
    } else {
      r.kind = Rx::Kind::kExtra;
      if (extra++ == 0) {
        first_extra = "; first extra: echo " + std::to_string(e) + ", read " +
                      fmt("%.1f", static_cast<double>(r.read_us - answer_read_us[idx]) * 1e-3) + " ms after its answer";
      }
      ++answered[idx];
    }
  }
  // Unanswered commands of ksreplay are replay_key_session's (a node that
  // adopted a replayed KEY_SESSION cannot verify them).
  std::uint64_t missing = 0;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    missing += (answered[i] == 0 && sent[i].phase != Phase::kKsReplay) ? 1U : 0U;
  }
  add("answers", !sent.empty() && missing == 0 && extra == 0 && unknown_echo == 0,
      std::to_string(sent.size()) + " commands: " + std::to_string(missing) + " unanswered (ksreplay's apart), " +
          std::to_string(extra) + " extra answers, " + std::to_string(unknown_echo) + " echoing a Cycle never sent, " +
          std::to_string(free_running) + " free-running; " +
          fmt("%.1f", sent.empty() ? 0.0
                                   : 100.0 * static_cast<double>(answers - late) /
                                         static_cast<double>(std::max<std::uint64_t>(answers, 1))) +
          " % arrived before the next command" +
          (send_fail > 0 ? "; " + std::to_string(send_fail) + " sends failed" : "") + first_extra);

  // Rate while silent (listen, and silent after its first 2 periods). Under an
  // emulator the whole guest stalls now and then (100-220 ms under
  // user-mode-linux, docs/vcan.md): nobody runs, the node sends nothing. This
  // tool's own wake-ups show those stalls (a gap of more than 1.5 periods: the
  // time beyond one period is stalled), and the rate is judged over the time
  // the guest ran; the raw rate is printed too.
  const auto stalled_us = [&wakes, period_us](std::uint64_t t0, std::uint64_t t1) {
    std::uint64_t lost = 0;
    for (std::size_t i = 1; i < wakes.size(); ++i) {
      const std::uint64_t a = std::max(wakes[i - 1], t0);
      const std::uint64_t b = std::min(wakes[i], t1);
      if (b > a && wakes[i] - wakes[i - 1] > period_us * 3U / 2U) {
        lost += (b - a) > period_us ? (b - a) - period_us : 0U;
      }
    }
    return lost;
  };
  struct Rate {
    double raw = 0.0;
    double running = 0.0;
    double stalled_s = 0.0;
  };
  const auto rate_of = [&rx, &stalled_us](Phase ph, std::uint64_t from_us) {
    Rate out;
    std::uint64_t n = 0;
    std::uint64_t t0 = 0;
    std::uint64_t t1 = 0;
    for (const Rx& r : rx) {
      if (r.phase == ph && r.t_us >= from_us) {
        if (n == 0) {
          t0 = r.t_us;
        }
        t1 = r.t_us;
        ++n;
      }
    }
    if (n > 2) {
      const std::uint64_t lost = std::min(stalled_us(t0, t1), (t1 - t0) / 2U);
      out.raw = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0) * 1e-6);
      out.running = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0 - lost) * 1e-6);
      out.stalled_s = static_cast<double>(lost) * 1e-6;
    }
    return out;
  };
  const double nominal = 1e6 / static_cast<double>(period_us);
  const Rate r_listen = rate_of(Phase::kListen, 0);
  std::uint64_t silence_from = 0;  // the last command before the box fell silent
  for (const Sent& st : sent) {
    if (st.phase == Phase::kArmed) {
      silence_from = st.t_us;
    }
  }
  const Rate r_silent = rate_of(Phase::kSilent, silence_from + 2U * period_us);
  const auto within = [nominal](const Rate& r) { return r.running >= 0.8 * nominal && r.running <= 1.2 * nominal; };
  add("rate", within(r_listen) && within(r_silent),
      "free-running " + fmt("%.1f", r_listen.running) + " frames/s before any command (raw " +
          fmt("%.1f", r_listen.raw) + ", " + fmt("%.2f", r_listen.stalled_s) + " s stalled), " +
          fmt("%.1f", r_silent.running) + " frames/s after the box fell silent (raw " + fmt("%.1f", r_silent.raw) +
          ", " + fmt("%.2f", r_silent.stalled_s) + " s stalled); nominal " + fmt("%.1f", nominal) + " (+-20 %)");

  // probes: the pose of the answers of a phase, relative to its first answer
  const Vec3 w_dir = probe.head<3>().normalized();
  struct Motion {
    std::uint64_t n = 0;
    double along_max = 0.0;      // max (p - p0).w
    double norm_max = 0.0;       // max |p - p0|
    double yaw_along_max = 0.0;  // max (a - a0) x the torque's sign
    std::uint64_t enabled = 0;
    std::uint64_t limited = 0;
    std::uint64_t chain_open = 0;
  };
  // The answers to the commands of one schedule step (or of every step of a phase).
  const auto motion_if = [&](auto pick, const Vec3& dir, double yaw_dir) {
    Motion m;
    Vec3 p0 = Vec3::Zero();
    double a0 = 0.0;
    for (const Rx& r : rx) {
      if (r.kind != Rx::Kind::kAnswer) {
        continue;
      }
      const auto found = index_of.find(r.v.echo_cycle);
      if (found == index_of.end() || !pick(sent[found->second])) {
        continue;
      }
      const Vec3 p = r.v.state.pose.head<3>();
      if (m.n == 0) {
        p0 = p;
        a0 = r.v.state.pose(3);
      }
      ++m.n;
      m.enabled += r.v.enabled ? 1U : 0U;
      m.limited += r.v.limited ? 1U : 0U;
      m.chain_open += r.v.state.chain_closed ? 0U : 1U;
      m.along_max = std::max(m.along_max, (p - p0).dot(dir));
      m.norm_max = std::max(m.norm_max, (p - p0).norm());
      m.yaw_along_max = std::max(m.yaw_along_max, cutbox::wrap(r.v.state.pose(3) - a0) * yaw_dir);
    }
    return m;
  };
  const auto motion = [&](Phase ph) { return motion_if([ph](const Sent& st) { return st.phase == ph; }, w_dir, 1.0); };
  const Motion mv = motion(Phase::kMove);
  const Motion hd = motion(Phase::kHold);
  const Motion nm = motion(Phase::kNa);
  const double move_mm = mv.along_max * 1e3;
  const double hold_mm = (opt.master ? hd.along_max : hd.norm_max) * 1e3;
  const double hold_max_mm = std::max(0.2, 0.1 * move_mm);
  const double na_mm = (opt.master ? nm.along_max : nm.norm_max) * 1e3;
  add("move", mv.n > 2 && move_mm > 1.0 && mv.enabled + 1U >= mv.n,
      "Enable = 1 with " + fmt("%.1f", opt.probe_N) + " N along +x: moved " + fmt("%.2f", move_mm) +
          " mm along it (want > 1 mm); " + std::to_string(mv.enabled) + " of " + std::to_string(mv.n) +
          " answers Enabled = 1" +
          (mv.chain_open > 0
               ? "; " + std::to_string(mv.chain_open) + " answers with the enabling chain open: close it for this probe"
               : ""));
  const bool hold_still = hold_mm < hold_max_mm;
  add("hold", hd.n > 2 && hold_still && hd.enabled == 0,
      "Enable = 0 with the same wrench: moved " + fmt("%.3f", hold_mm) + " mm " +
          (opt.master ? "along it" : "(any direction)") + " (want < " + fmt("%.2f", hold_max_mm) + " mm" +
          (hold_still ? "" : ": the node applied the wrench") + "); " + std::to_string(hd.enabled) + " of " +
          std::to_string(hd.n) + " answers Enabled = 1" + (hd.enabled > 0 ? " (want 0)" : ""));
  add("na", nm.n > 0 && nm.enabled == 0 && na_mm < hold_max_mm,
      "Enable = 1 with Fx 'not available': " + std::to_string(nm.enabled) + " of " + std::to_string(nm.n) +
          " answers Enabled = 1 (want 0), moved " + fmt("%.3f", na_mm) + " mm");

  // latch: a node that went safe (at start, after 'not available', after its
  // watchdog) stays safe on Enable = 1 until a command with Enable = 0.
  const auto still_mm = [&](const Motion& m) { return (opt.master ? m.along_max : m.norm_max) * 1e3; };
  const Motion cold = motion(Phase::kCold);
  const Motion lat = motion(Phase::kLatched);
  const Motion rew = motion(Phase::kRewake);
  const auto latch_ok = [&](const Motion& m) { return m.n > 0 && m.enabled == 0 && still_mm(m) < hold_max_mm; };
  const auto latch_text = [&](const char* what, const Motion& m) {
    return std::string(what) + ": " + std::to_string(m.enabled) + " of " + std::to_string(m.n) +
           " answers Enabled = 1, moved " + fmt("%.3f", still_mm(m)) + " mm" + (latch_ok(m) ? "" : " (FAILS)");
  };
  add("latch", latch_ok(cold) && latch_ok(lat) && latch_ok(rew),
      "Enable = 1 with the probe wrench and no Enable = 0 before it (want Enabled = 0 and < " +
          fmt("%.2f", hold_max_mm) + " mm: safe until a command with Enable = 0): " + latch_text("at start", cold) +
          "; " + latch_text("after 'not available'", lat) + "; " + latch_text("after the node watchdog", rew) +
          (latch_ok(cold) && latch_ok(lat) && latch_ok(rew) ? "" : "; the node re-enabled without Enable = 0"));

  // limited: the ramp at twice the declared rate and the probes at twice the
  // declared limits are answered with Limited = 1. In the ramp, each answer to a
  // command that rose by more than the rate allows in one period must say it
  // (the node can only be behind a command rising that fast); in the limit
  // probes every answer (the command is beyond the force limit from its first).
  // The same for the torque ramp (twice the declared torque rate).
  struct RampJudged {
    std::uint64_t expected = 0;
    std::uint64_t limited = 0;
  };
  const auto ramp_judged = [&](Phase ph, double top, double step, double rate) {
    RampJudged out;
    double prev_cmd = 0.0;
    std::uint64_t k = 0;
    std::vector<bool> expect_lim(sent.size(), false);
    for (std::size_t i = 0; i < sent.size(); ++i) {
      if (sent[i].phase != ph) {
        prev_cmd = 0.0;
        k = 0;
        continue;
      }
      const double c = std::min(top, step * static_cast<double>(k + 1U));
      expect_lim[i] = c - prev_cmd > 1.05 * rate * period_s;
      prev_cmd = c;
      ++k;
    }
    for (const Rx& r : rx) {
      if (r.kind != Rx::Kind::kAnswer) {
        continue;
      }
      const auto found = index_of.find(r.v.echo_cycle);
      if (found != index_of.end() && expect_lim[found->second]) {
        ++out.expected;
        out.limited += r.v.limited ? 1U : 0U;
      }
    }
    return out;
  };
  const RampJudged fr = ramp_judged(Phase::kRamp, 0.9 * lim_f, ramp_step_N, lim_r);
  const RampJudged tr = ramp_judged(Phase::kTorqueRamp, 0.9 * lim_m, tramp_step_Nm, lim_tr);
  const std::uint64_t ramp_expected = fr.expected;
  const std::uint64_t ramp_limited = fr.limited;
  const Motion lim_all = motion(Phase::kLimit);
  const Motion lim_torque = motion(Phase::kTorque);
  const Motion armed_m = motion(Phase::kArmed);
  // Armed (zero wrench, after Enable = 0): nothing to bound; its first answers may still show the rest.
  const std::uint64_t armed_limited = armed_m.limited;
  // No ramp command rising faster than one period's rate: the declared rate is
  // beyond what a ramp below the force limit can show at this period (not judged).
  const bool limited_ok = ramp_limited == ramp_expected && tr.limited == tr.expected && lim_all.n > 0 &&
                          lim_all.limited == lim_all.n && lim_torque.n > 0 && lim_torque.limited == lim_torque.n &&
                          armed_limited == 0;
  const auto ramp_text = [](const RampJudged& j, const char* not_judged) {
    return j.expected == 0
               ? std::string("not judged (one period at the declared rate exceeds 0.9 x the ") + not_judged + " limit)"
               : std::to_string(j.limited) + " of " + std::to_string(j.expected) + " answers Limited = 1";
  };
  add("limited", limited_ok,
      "ramp at twice the declared rate (" + fmt("%.4g", 2.0 * lim_r) + " N/s): " + ramp_text(fr, "force") +
          "; torque ramp at twice the declared torque rate (" + fmt("%.4g", 2.0 * lim_tr) +
          " Nm/s): " + ramp_text(tr, "torque") + "; twice the declared limits (" + fmt("%.3g", 2.0 * lim_f) + " N, " +
          fmt("%.3g", 2.0 * lim_m) + " Nm): " + std::to_string(lim_all.limited) + " of " + std::to_string(lim_all.n) +
          " answers Limited = 1; twice the torque limit alone (" + fmt("%.3g", 2.0 * lim_m) +
          " Nm, zero force): " + std::to_string(lim_torque.limited) + " of " + std::to_string(lim_torque.n) +
          " answers Limited = 1; zero wrench: " + std::to_string(armed_limited) + " of " + std::to_string(armed_m.n) +
          " Limited = 1 (want 0)" +
          (limited_ok ? "" : "; the node does not report Limited when it bounds (or reports it when it does not)"));

  // bound: twice the limits moves the device no more than 0.9 x the limits (the
  // node applies at most its limit in both); a node applying what it is told
  // moves about 2 / 0.9 = 2.2 times as far. Three pairs, the median ratio: a
  // stall of the (emulated) machine inside one probe cannot decide it.
  std::vector<double> ratio_f;
  std::vector<double> ratio_m;
  std::string pairs_text;
  for (std::size_t si = 0; si < plan.size(); ++si) {
    if (plan[si].phase != Phase::kLimRef) {
      continue;
    }
    std::size_t lim_si = si + 1;
    while (lim_si < plan.size() && plan[lim_si].phase != Phase::kLimit) {
      ++lim_si;
    }
    if (lim_si == plan.size()) {
      break;
    }
    const double dir = plan[si].dir;
    const Vec3 d(dir, 0.0, 0.0);
    const Motion ref = motion_if([si](const Sent& st) { return st.step == si; }, d, dir);
    const Motion big = motion_if([lim_si](const Sent& st) { return st.step == lim_si; }, d, dir);
    const double rf = ref.along_max > 1e-4 ? big.along_max / ref.along_max : 99.0;
    const double rm = ref.yaw_along_max > 1e-3 ? big.yaw_along_max / ref.yaw_along_max : 0.0;  // 0: not judged
    ratio_f.push_back(rf);
    ratio_m.push_back(rm);
    pairs_text += (pairs_text.empty() ? "" : ", ") + fmt("%.2f", ref.along_max * 1e3) + " -> " +
                  fmt("%.2f", big.along_max * 1e3) + " mm / " + fmt("%.3f", ref.yaw_along_max) + " -> " +
                  fmt("%.3f", big.yaw_along_max) + " rad";
  }
  const auto median = [](std::vector<double> v) {
    if (v.empty()) {
      return 99.0;
    }
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const double med_f = median(ratio_f);
  const double med_m = median(ratio_m);
  // Judged on the force (the translation); the yaw ratio is printed only: the
  // master's handle in yaw (a light, underdamped hand twist) gave 1.0-1.7 for
  // a bounded node under user-mode-linux, too close to an unbounded node's.
  // 1.4, not tighter: the reference nodes' medians were 1.01-1.09 under
  // user-mode-linux, single pairs up to 1.19; a slave clipping at 1.21 x
  // its declared force gave 1.20, at 2 x 1.86 (the rate bound delays the larger
  // force), so a ratio that fails 1.2 x would fail the reference nodes too. The
  // tolerance this leaves (about 1.45 x on the slave) is stated in
  // docs/device_contract.md.
  constexpr double kBoundRatio = 1.4;
  const bool bound_ok = med_f <= kBoundRatio;
  add("bound", bound_ok,
      "twice the declared limits against 0.9 x them, " + std::to_string(lim_n) + " periods each (" + pairs_text +
          "): median motion ratio " + fmt("%.2f", med_f) + " along x (want <= " + fmt("%.1f", kBoundRatio) +
          "; a node applying what it is told: about 2.2), " + fmt("%.2f", med_m) + " in yaw (not judged)" +
          (bound_ok ? "" : "; the node does not bound the wrench by its declared limits"));

  // watchdog: from the last command (armed phase) to the first Enabled = 0
  const Motion arm = motion(Phase::kArmed);
  std::uint64_t first_safe_us = 0;
  std::uint64_t enabled_free_frames = 0;
  std::uint64_t silent_frames = 0;
  for (const Rx& r : rx) {
    if (r.phase != Phase::kSilent || !r.decoded || r.t_us < silence_from) {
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
  const std::uint64_t frames_allowed = (static_cast<std::uint64_t>(wd_ms) * 1000U + period_us - 1U) / period_us + 2U;
  const double safe_ms = first_safe_us > 0 ? static_cast<double>(first_safe_us - silence_from) * 1e-3 : -1.0;
  const double min_ms = 4.0 * static_cast<double>(period_us) * 1e-3;
  add("watchdog",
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
  const bool cell = lp.params.image.target == cutbox::kImageTargetCell;
  const double wd_bound_ms = static_cast<double>(cutbox::kNodeWatchdogMaxMs);
  cutbox::sim::NodeLimits declared;
  declared.force_N = lim_f;
  declared.torque_Nm = lim_m;
  declared.force_rate_N_per_s = lim_r;
  declared.torque_rate_Nm_per_s = lim_tr;
  const std::vector<std::string> outside =
      cell ? cutbox::tools::node_limits_outside_envelope(
                 opt.master ? cutbox::sim::NodeRole::kMaster : cutbox::sim::NodeRole::kSlave, declared)
           : std::vector<std::string>{};
  std::string outside_text;
  for (const std::string& o : outside) {
    outside_text += "; " + o;
  }
  add("envelope",
      !cell || (wd_ms <= cutbox::kNodeWatchdogMaxMs && first_safe_us > 0 &&
                safe_ms <= wd_bound_ms + static_cast<double>(period_us) * 1e-3 && outside.empty()),
      cell ? "cell image: node watchdog " + std::to_string(wd_ms) + " ms, safe after " +
                 (first_safe_us > 0 ? fmt("%.1f", safe_ms) + " ms" : std::string("never")) + " (envelope: at most " +
                 std::to_string(cutbox::kNodeWatchdogMaxMs) + " ms + one period); declared limits " +
                 (outside.empty() ? std::string("within the envelope's output bounds for the role") : "outside it") +
                 outside_text
           : std::string("emulator image: the node watchdog and limits are not held to the cell envelope (") +
                 std::to_string(cutbox::kNodeWatchdogMaxMs) + " ms)");

  // baseline: after its watchdog the node adopts the KEY_SESSION of a
  // restarted box (another Session) and takes the next Cycle (here 100000
  // behind) as its baseline: it answers it (safe), and after Enable = 0 it is
  // enabled again by Enable = 1.
  const Motion rearm = motion(Phase::kRearm);
  const bool baseline_ok = rew.n > 0 && rearm.n > 2 && rearm.enabled + 1U >= rearm.n;
  add("baseline", baseline_ok,
      "after the watchdog a restarted box (" +
          std::string(key_b >= 0 ? "a fresh KEY_SESSION" : "NO KEY_HELLO to answer") + "), the Cycle " +
          std::to_string(100000) + " behind " + std::to_string(silent_last_cycle) + ": " + std::to_string(rew.n) +
          " answers to it (Enable = 1, want > 0), " + "then after Enable = 0: " + std::to_string(rearm.enabled) +
          " of " + std::to_string(rearm.n) + " answers Enabled = 1" +
          (baseline_ok ? "" : "; the node did not take the Cycle as its new baseline"));

  // cycle: phase old repeats the Cycle of 8 periods before, with the probe
  // wrench: never answered, never applied.
  const Motion oldm = motion(Phase::kOld);
  const double old_mm = oldm.along_max * 1e3;
  const bool cycle_ok = old_kinds_sent[0] > 0 && old_kinds_sent[1] > 0 && old_kinds_sent[2] > 0 &&
                        old_answers + repeat_answers + ahead_answers == 0 && old_mm < hold_max_mm && oldm.n > 2;
  add("cycle", cycle_ok,
      "commands whose Cycle does not advance by 1.." + std::to_string(max_step) +
          " (fresh alive counter, good CRC, the probe wrench): " + std::to_string(old_kinds_sent[0]) + " 8 behind, " +
          std::to_string(old_answers) + " answered; " + std::to_string(old_kinds_sent[1]) +
          " repeating the Cycle just sent, " + std::to_string(repeat_answers) + " answered; " +
          std::to_string(old_kinds_sent[2]) + " " + std::to_string(max_step + 1U) + " ahead, " +
          std::to_string(ahead_answers) + " answered (want 0 each); moved " + fmt("%.3f", old_mm) +
          " mm along the probe (want < " + fmt("%.2f", hold_max_mm) + ")" +
          (cycle_ok ? "" : "; the node accepted a command whose Cycle does not advance"));

  // badframe: after the last good command (phase badarm, Enable = 1) only bad
  // commands: never answered; the node free-runs (they are not the box
  // talking) at the nominal rate from 2 periods after the last good command,
  // stays Enabled = 1 until its watchdog expires counted from that command (the
  // bad frames neither make it safe nor feed its watchdog), then goes safe.
  std::uint64_t last_good_us = 0;
  for (const Sent& st : sent) {
    if (st.phase == Phase::kBadArm) {
      last_good_us = st.t_us;
    }
  }
  const std::uint64_t bad_end_us = sent_bad.empty() ? 0U : sent_bad.back().t_us + period_us;
  std::uint64_t bad_first_safe_us = 0;
  std::uint64_t bad_enabled_free = 0;
  std::uint64_t bad_window_frames = 0;
  for (const Rx& r : rx) {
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
    const std::uint64_t lost = std::min(stalled_us(t0, bad_end_us), (bad_end_us - t0) / 2U);
    bad_rate = static_cast<double>(bad_window_frames) / (static_cast<double>(bad_end_us - t0 - lost) * 1e-6);
    bad_stalled_s = static_cast<double>(lost) * 1e-6;
  }
  const double bad_safe_ms =
      bad_first_safe_us > 0 ? static_cast<double>(bad_first_safe_us - last_good_us) * 1e-3 : -1.0;
  // Not early: the node's watchdog runs from its arrival, never before it was
  // sent; a receive stamp may be early by up to a period (see answers).
  const double bad_min_ms = static_cast<double>(wd_ms) - 2.0 * static_cast<double>(period_us) * 1e-3;
  const bool bad_rate_ok = bad_rate >= 0.8 * nominal && bad_rate <= 1.2 * nominal;
  const bool bad_safe_ok = bad_first_safe_us > 0 && bad_safe_ms >= bad_min_ms && bad_enabled_free <= frames_allowed;
  const Motion badarm = motion(Phase::kBadArm);
  const bool bad_ok = bad_kinds_sent[0] > 0 && bad_kinds_sent[1] > 0 && bad_kinds_sent[2] > 0 && badarm.n > 0 &&
                      badarm.enabled > 0 && bad_answers == 0 && bad_rate_ok && bad_safe_ok;
  add("badframe", bad_ok,
      "armed (" + std::to_string(badarm.enabled) + " of " + std::to_string(badarm.n) +
          " answers Enabled = 1), then only bad commands (Enable = 1, " + std::to_string(bad_kinds_sent[0]) +
          " wrong CRC, " + std::to_string(bad_kinds_sent[1]) + " counter jumps, " + std::to_string(bad_kinds_sent[2]) +
          " repeated counters): " + std::to_string(bad_answers) + " answered (want 0); free-running " +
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

  // ---- authentication (docs/device_contract.md "Authentication")
  // hello: the unkeyed node asks (KEY_HELLO only, sealed, at a low rate), and
  // every KEY_HELLO of the run is one the box would answer.
  std::uint64_t hello_phase_hellos = 0;
  std::uint64_t hello_phase_states = 0;
  std::uint64_t hellos_bad = 0;
  std::uint64_t hellos_other_id = 0;
  for (const HelloRx& h : hellos) {
    hello_phase_hellos += plan[h.step].phase == Phase::kHello ? 1U : 0U;
    hellos_bad += h.ok ? 0U : 1U;
    hellos_other_id += (!h.ok && h.key_id != box.key_id()) ? 1U : 0U;
  }
  for (const Rx& r : rx) {
    hello_phase_states += r.phase == Phase::kHello ? 1U : 0U;
  }
  const auto hello_rate = [&](Phase ph) {
    Rate out;
    std::uint64_t n = 0;
    std::uint64_t t0 = 0;
    std::uint64_t t1 = 0;
    for (const HelloRx& h : hellos) {
      if (plan[h.step].phase == ph) {
        t0 = n == 0 ? h.t_us : t0;
        t1 = h.t_us;
        ++n;
      }
    }
    if (n > 2 && t1 > t0) {
      const std::uint64_t lost = std::min(stalled_us(t0, t1), (t1 - t0) / 2U);
      out.raw = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0) * 1e-6);
      out.running = static_cast<double>(n - 1) / (static_cast<double>(t1 - t0 - lost) * 1e-6);
      out.stalled_s = static_cast<double>(lost) * 1e-6;
    }
    return out;
  };
  const Rate hello_boot = hello_rate(Phase::kHello);
  const Rate hello_rekey = hello_rate(Phase::kSilent);
  constexpr double kHelloMaxFps = 120.0;  // one every 10 ms, +20 %
  const bool hello_ok = hello_phase_hellos >= 2 && hello_phase_states == 0 && hellos_bad == 0 &&
                        hello_boot.running <= kHelloMaxFps && hello_rekey.running <= kHelloMaxFps;
  add("hello", hello_ok,
      "unkeyed (" + fmt("%.1f", static_cast<double>(plan.front().n * period_us) * 1e-6) + " s, nothing answered): " +
          std::to_string(hello_phase_hellos) + " KEY_HELLO (want >= 2), " + std::to_string(hello_phase_states) +
          " state frames (want 0); " + std::to_string(hellos.size()) + " KEY_HELLO in the run, " +
          std::to_string(hellos_bad) + " that the box would not answer (want 0: " + std::to_string(hellos_other_id) +
          " with another key ID than the store's " + std::to_string(box.key_id()) +
          ", the others not intact, of another link or failing their MAC under the long-term key); " +
          fmt("%.1f", hello_boot.running) + " per second unkeyed, " + fmt("%.1f", hello_rekey.running) +
          " re-keying in silent (stalls subtracted; want <= " + fmt("%.0f", kHelloMaxFps) + ": one every 10 ms)");

  // mac: a forged command (a key the node does not hold, or flipped MAC bytes;
  // a good CRC, the next Cycle and alive counter, Enable = 1 with W) changes
  // nothing: the box's own command with that Cycle and counter is still
  // answered, no motion along W, and Enabled = 1 no more often than in
  // disable, the same commands without forged frames (0 for a node that
  // conforms; a node that claims Enabled = 1 on Enable = 0 is hold's failure).
  const Motion forged_m = motion(Phase::kForged);
  const Motion disable_m = motion(Phase::kDisable);
  std::uint64_t forged_cmds = 0;
  std::uint64_t forged_unanswered = 0;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    if (sent[i].phase == Phase::kForged) {
      ++forged_cmds;
      forged_unanswered += answered[i] == 0 ? 1U : 0U;
    }
  }
  const double forged_mm = still_mm(forged_m);
  const bool forged_enabled_ok = forged_m.enabled * disable_m.n <= disable_m.enabled * forged_m.n;
  const bool mac_ok = forged_sent[0] > 0 && forged_sent[1] > 0 && forged_cmds > 0 && forged_unanswered == 0 &&
                      forged_enabled_ok && forged_mm < hold_max_mm;
  add("mac", mac_ok,
      "forged commands (Enable = 1 with the probe wrench, the next Cycle and alive counter, a good CRC): " +
          std::to_string(forged_sent[0]) + " under a key the node does not hold, " + std::to_string(forged_sent[1]) +
          " with flipped MAC bytes; the box's own after each (Enable = 0, that Cycle and counter): " +
          std::to_string(forged_unanswered) + " of " + std::to_string(forged_cmds) + " unanswered (want 0), " +
          std::to_string(forged_m.enabled) + " of " + std::to_string(forged_m.n) +
          " answers Enabled = 1 (want 0, or no more often than in disable, the same commands without forged frames: " +
          std::to_string(disable_m.enabled) + " of " + std::to_string(disable_m.n) + "), moved " +
          fmt("%.3f", forged_mm) + " mm (want < " + fmt("%.2f", hold_max_mm) + ")" +
          (mac_ok ? "" : "; the node took a command whose MAC is wrong (or a forged frame changed its state)"));

  // The node's frames of one phase, whatever they answer (free-running too).
  const auto frames_motion = [&](Phase ph) {
    Motion m;
    Vec3 p0 = Vec3::Zero();
    for (const Rx& r : rx) {
      if (!r.decoded || r.phase != ph) {
        continue;
      }
      const Vec3 p = r.v.state.pose.head<3>();
      p0 = m.n == 0 ? p : p0;
      ++m.n;
      m.enabled += r.v.enabled ? 1U : 0U;
      m.along_max = std::max(m.along_max, (p - p0).dot(w_dir));
      m.norm_max = std::max(m.norm_max, (p - p0).norm());
    }
    return m;
  };
  const auto count_rx = [&](auto pick) {
    std::uint64_t n = 0;
    for (const Rx& r : rx) {
      n += (r.decoded && pick(r)) ? 1U : 0U;
    }
    return n;
  };
  const auto count_sent_replay = [&](Phase ph) {
    return static_cast<std::uint64_t>(
        std::count_if(sent_replay.begin(), sent_replay.end(), [ph](const Sent& st) { return st.phase == ph; }));
  };

  // replay_cmd: after the re-key to B, A's recorded commands (Enable = 0, then
  // 0.9 x the declared limits, then 0), replayed while the node re-keys, are
  // not taken.
  const Motion replay_m = frames_motion(Phase::kReplay);
  const std::uint64_t replayed = count_sent_replay(Phase::kReplay);
  const std::uint64_t under_b = key_b >= 0 ? count_rx([&](const Rx& r) { return r.key == key_b; }) : 0U;
  const double replay_mm = still_mm(replay_m);
  const bool replay_ok =
      replayed > 0 && under_b > 0 && replay_answers == 0 && replay_m.enabled == 0 && replay_mm < hold_max_mm;
  add("replay_cmd", replay_ok,
      std::to_string(under_b) + " state frames under session B's key (want > 0: the node re-keyed at rewake); " +
          std::to_string(replayed) +
          " commands of session A (Enable = 0, the first limref probe, Enable = 0) replayed " +
          "as recorded while the node re-keyed after bad: " + std::to_string(replay_answers) +
          " frames echoing a replayed Cycle (want 0), " + std::to_string(replay_m.enabled) + " of " +
          std::to_string(replay_m.n) + " frames Enabled = 1 (want 0), moved " + fmt("%.3f", replay_mm) +
          " mm (want < " + fmt("%.2f", hold_max_mm) + ")" +
          (replay_ok ? "" : "; the node took a command of an earlier session"));

  // replay_key_session: the KEY_SESSIONs of A and B, replayed while the node is
  // keyed under C and safe, do not re-key it: it keeps answering under C.
  std::uint64_t ks_cmds = 0;
  std::uint64_t ks_unanswered = 0;
  for (std::size_t i = 0; i < sent.size(); ++i) {
    if (sent[i].phase == Phase::kKsReplay) {
      ++ks_cmds;
      ks_unanswered += answered[i] == 0 ? 1U : 0U;
    }
  }
  const std::uint64_t ks_states = count_rx([&](const Rx& r) { return r.phase == Phase::kKsReplay; });
  const std::uint64_t ks_other_key = count_rx([&](const Rx& r) {
    return r.phase == Phase::kKsReplay && r.read_us >= ks_replay_us && r.key >= 0 && r.key != key_c;
  });
  const bool ks_ok = ks_replayed > 0 && key_c >= 0 && ks_cmds > 0 && ks_unanswered == 0 && ks_other_key == 0;
  add("replay_key_session", ks_ok,
      std::string(key_c >= 0 ? "keyed under session C" : "NOT keyed under session C (no KEY_HELLO after bad)") +
          ", Enable = 0: " + std::to_string(ks_replayed) + " recorded KEY_SESSIONs (of A and B) replayed; then " +
          std::to_string(ks_unanswered) + " of " + std::to_string(ks_cmds) + " commands under C unanswered (want 0), " +
          std::to_string(ks_other_key) + " of " + std::to_string(ks_states) +
          " state frames under an earlier session's key (want 0)" +
          (ks_ok ? "" : "; a replayed KEY_SESSION re-keyed the node"));

  // old_session: each re-key (after silent, after bad, after the second quiet)
  // with a Nonce never seen before, and A's KEY_SESSION replayed during the
  // last one not adopted (no state frame under any other key than C's; A's
  // commands replayed after it: answered only by a node holding A's key).
  std::vector<std::size_t> episode(plan.size(), 0);  // per plan step: 0 boot, 1..3 the re-keys
  for (std::size_t si = 0, e = 0; si < plan.size(); ++si) {
    const Phase ph = plan[si].phase;
    if (ph == Phase::kSilent || ph == Phase::kBad ||
        (ph == Phase::kQuiet && si > 0 && plan[si - 1].phase == Phase::kKsReplay)) {
      e = std::min<std::size_t>(e + 1U, 3U);
    }
    episode[si] = e;
  }
  std::array<std::vector<std::uint64_t>, 4> nonces;
  for (const HelloRx& h : hellos) {
    std::vector<std::uint64_t>& v = nonces[episode[h.step]];
    if (h.ok && std::find(v.begin(), v.end(), h.nonce) == v.end()) {
      v.push_back(h.nonce);
    }
  }
  std::uint64_t reused = 0;
  std::string rekeys_text;
  std::string missing_rekeys;
  const std::array<const char*, 4> episode_name = {"boot", "silent", "bad", "the second quiet"};
  for (std::size_t e = 1; e < nonces.size(); ++e) {
    if (nonces[e].empty()) {
      missing_rekeys += std::string(missing_rekeys.empty() ? "" : ", ") + episode_name[e];
    }
    for (const std::uint64_t n : nonces[e]) {
      for (std::size_t before = 0; before < e; ++before) {
        reused += std::count(nonces[before].begin(), nonces[before].end(), n) > 0 ? 1U : 0U;
      }
    }
    rekeys_text += std::string(e > 1 ? ", " : "") + std::to_string(nonces[e].size()) + " after " + episode_name[e];
  }
  const std::uint64_t oldks_other =
      count_rx([&](const Rx& r) { return r.phase == Phase::kOldKs && r.key >= 0 && r.key != key_c; });
  const std::uint64_t oldks_under_a =
      key_a >= 0 ? count_rx([&](const Rx& r) { return r.phase == Phase::kOldKs && r.key == key_a; }) : 0U;
  const std::uint64_t oldks_hellos = static_cast<std::uint64_t>(std::count_if(
      hellos.begin(), hellos.end(), [&](const HelloRx& h) { return plan[h.step].phase == Phase::kOldKs; }));
  const bool old_session_ok =
      oldks_replayed > 0 && key_c >= 0 && missing_rekeys.empty() && reused == 0 && oldks_other == 0;
  add("old_session", old_session_ok,
      "Nonces: " + std::to_string(nonces[0].size()) + " at boot, re-keys " + rekeys_text + " (want >= 1 each" +
          (missing_rekeys.empty() ? std::string("") : "; NONE after " + missing_rekeys) + "), " +
          std::to_string(reused) + " repeating an earlier handshake's Nonce (want 0); A's KEY_SESSION replayed " +
          "during the last re-key, then A's commands: " + std::to_string(oldks_other) +
          " state frames under an earlier session's key (want 0; " + std::to_string(oldks_under_a) + " under A's), " +
          std::to_string(oldks_answers) + " frames echoing a replayed Cycle of A, " + std::to_string(oldks_hellos) +
          " KEY_HELLO (the node still re-keying)" +
          (old_session_ok ? "" : "; the node re-keyed with an old Nonce or adopted an old KEY_SESSION"));

  // ---- report
  int failed = 0;
  for (const Check& c : checks) {
    std::printf("%s %-9s %s\n", c.pass ? "PASS" : "FAIL", c.name.c_str(), c.detail.c_str());
    failed += c.pass ? 0 : 1;
  }
  std::printf("cutbox-conformance: %s node on %s: %s (%zu checks, %d failed)\n", opt.master ? "master" : "slave",
              opt.ifname.c_str(), failed == 0 ? "CONFORMS" : "DOES NOT CONFORM", checks.size(), failed);
  if (!opt.json.empty()) {
    std::ofstream out(opt.json);
    out << "{\"role\": \"" << (opt.master ? "master" : "slave") << "\", \"pass\": " << (failed == 0 ? "true" : "false")
        << ", \"period_us\": " << period_us << ", \"watchdog_ms\": " << wd_ms << ", \"checks\": {";
    for (std::size_t i = 0; i < checks.size(); ++i) {
      std::string d;
      for (const char ch : checks[i].detail) {
        d += (ch == '"' || ch == '\\') ? std::string("\\") + ch : std::string(1, ch);
      }
      out << (i > 0 ? ", " : "") << "\"" << checks[i].name << "\": {\"pass\": " << (checks[i].pass ? "true" : "false")
          << ", \"detail\": \"" << d << "\"}";
    }
    out << "}, \"move_mm\": " << move_mm << ", \"hold_mm\": " << hold_mm << ", \"watchdog_safe_ms\": " << safe_ms
        << ", \"bound_ratio_force\": " << med_f << ", \"bound_ratio_torque\": " << med_m
        << ", \"node_force_limit_N\": " << lim_f << ", \"node_torque_limit_Nm\": " << lim_m
        << ", \"node_rate_limit_Nps\": " << lim_r << ", \"node_torque_rate_limit_Nmps\": " << lim_tr
        << ", \"badframe_safe_ms\": " << bad_safe_ms << ", \"rate_bad_fps\": " << bad_rate
        << ", \"rate_listen_fps\": " << r_listen.running << ", \"rate_silent_fps\": " << r_silent.running
        << ", \"rate_listen_raw_fps\": " << r_listen.raw << ", \"rate_silent_raw_fps\": " << r_silent.raw
        << ", \"hello_fps\": " << hello_boot.running << ", \"hello_rekey_fps\": " << hello_rekey.running
        << ", \"state_mac_failures\": " << bad_mac << ", \"forged_moved_mm\": " << forged_mm
        << ", \"replay_answers\": " << replay_answers << "}\n";
    if (!out) {
      std::fprintf(stderr, "cutbox-conformance: cannot write %s\n", opt.json.c_str());
      return 1;
    }
  }
  return failed == 0 ? 0 : 1;
}
