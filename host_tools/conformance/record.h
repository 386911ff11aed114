// cutbox-conformance: what a run on the bus recorded (BusSession::run), the
// material every check judges.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <unordered_set>
#include <vector>

#include "conformance/plan.h"
#include "cutbox/node_codec.h"

namespace cutbox::conformance {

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
  proto::Integrity integrity;
  bool fd;
  bool brs;
  std::uint8_t len;
  std::uint8_t counter;
  bool decoded;
  proto::StateView v;
  int key;      // the session key (BoxEnd index) its MAC verifies under; -1: none (or not decoded)
  Phase phase;  // phase of the tool when it arrived
  std::size_t step;
  // kOld: answers a command of phase old; kBadAnswer: answers a bad command of phase bad;
  // kReplay: answers a replayed command (phases replay, rekey, oldks). Set by classify_answers().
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
  proto::CanFrame frame;
  std::uint64_t t_us;
  std::size_t step;
};

/// Everything a run sent and received.
struct Record {
  std::vector<Sent> sent;
  std::vector<proto::CanFrame> sent_frames;       // the frames of `sent`, as sent (replayed later)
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
  std::vector<std::uint64_t> wakes;    // this tool's own wake-ups: its stalls are the guest's
  std::uint64_t foreign_cmds = 0;      // commands or KEY_SESSIONs of another box
  std::uint64_t send_fail = 0;
  std::uint32_t silent_last_cycle = 0;  // the last Cycle before the box fell silent
  // The key of each Session this tool played (BoxEnd index; -1: never answered).
  int key_a = -1;
  int key_b = -1;
  int key_c = -1;
  int key_forger = -1;
  std::vector<std::size_t> replay_seq;  // indices into sent: the commands replayed
  std::unordered_set<std::uint32_t> replay_cycles;
  std::uint64_t ks_replay_us = 0;  // when ksreplay replayed the KEY_SESSIONs
  std::size_t ks_replayed = 0;
  std::size_t oldks_replayed = 0;
};

}  // namespace cutbox::conformance
