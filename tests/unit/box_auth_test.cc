// The box's side of frame authentication (CONTROL_SPEC 7 "Authentication"),
// one test per attack: each would pass its frames on a box that checks only the
// CRC, echo and counter, and fails here by construction.
// The rig (box_keys_rig.h): the box and its nodes hold the fixed public TEST
// keys; the nodes key through KEY_HELLO / KEY_SESSION on the first step and
// seal every state; the console seals its requests with the console key of
// the box's Session. The attacker (test::Forger) writes on the bus without the
// keys: valid CRC, plausible counter and echo, a MAC it cannot make.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "box_keys_rig.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Msg;
using test::BoxRig;
using test::Forger;
using test::NodeLink;

constexpr auth::Link kMasterLink = auth::Link::kMaster;
constexpr auth::Link kConsoleLink = auth::Link::kConsole;
constexpr std::size_t kM = 0;  // auth::Link indices into BoxCounters' arrays
constexpr std::size_t kS = 1;
constexpr std::size_t kC = 2;

/// Keys, boots and engages mode T with conforming nodes; returns in ACTIVE.
void go_active(BoxRig& r) {
  r.step_good();  // the handshake
  r.step_good();
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  for (int i = 0; i < 3000 && r.status().state != State::kActive; ++i) {
    r.step_good();
  }
  ASSERT_EQ(r.status().state, State::kActive);
}

/// The front-running forged-state attack: just before the node's real state, a frame with the
/// counter the real one is about to carry, the same echo, a valid CRC, the pose
/// `offset` away and Limited set, sealed without the link's key.
CanFrame forged_before(BoxRig& r, Forger& fg, bool slave, const Vec4& offset) {
  proto::StateView v = slave ? r.nodes.slave : r.nodes.master;
  r.nodes.answer(v, !slave);
  v.state.pose += offset;
  v.limited = true;
  CanFrame f;
  proto::encode_state(slave ? Msg::kSlaveState : Msg::kMasterState, v,
                      slave ? r.nodes.slave_counter : r.nodes.master_counter, &f);
  f.iface = slave ? r.nodes.slave_iface : kBusMaster;
  fg.seal(&f);
  return f;
}

std::size_t count_id(const Box::TxBatch& tx, std::uint32_t id) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < tx.count; ++i) {
    n += tx.frames[i].id == id ? 1U : 0U;
  }
  return n;
}

const Vec4 kFarAway(0.02, -0.01, 0.0, 0.0);

// ------------------------------------------------------------------ forged states

TEST(BoxAuthForgedState, AForgedMasterStateBeforeEachRealOneIsNotDataAndBlocksEngageInIdle) {
  BoxRig r;
  Forger fg(r.box.session());
  r.step_good();
  r.step_good();
  ASSERT_EQ(r.status().state, State::kIdle);
  const std::uint32_t auth_bad_max = r.box.core().params().e2e.auth_bad_max;
  const int n = 50;
  for (int i = 0; i < n; ++i) {
    r.step({forged_before(r, fg, false, kFarAway), r.nodes.master_frame(), r.nodes.slave_frame()});
    // The real frame stays valid and is the state used: not stale, not a twin,
    // the forged Limited bit never seen.
    ASSERT_EQ(r.status().absent_mask, 0) << "cycle " << i;
    ASSERT_FALSE(r.status().master_limited) << "cycle " << i;
    ASSERT_EQ(r.status().master_echo_age, 1) << "cycle " << i;
  }
  EXPECT_EQ(r.stale(Msg::kMasterState), 0U);
  EXPECT_EQ(r.bad(Msg::kMasterState), 0U);
  EXPECT_EQ(r.status().e2e_bad_total, 0U) << "a wrong MAC is an intrusion signal, not an E2E error";
  EXPECT_EQ(r.box.counters().auth_bad[kM], static_cast<std::uint32_t>(n));
  EXPECT_EQ(r.box.counters().not_keyed[kM], 0U);
  EXPECT_EQ(r.box.counters().auth_bad[kS], 0U);
  EXPECT_EQ(r.status().blocked_by, Event::kRefusedAuth);

  // Over auth_bad_max in the window: a good engage request is refused, not consumed.
  ASSERT_GT(static_cast<std::uint32_t>(n), auth_bad_max);
  r.step({forged_before(r, fg, false, kFarAway), r.nodes.master_frame(), r.nodes.slave_frame(),
          r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  EXPECT_EQ(r.status().state, State::kIdle);
  EXPECT_EQ(r.status().event, Event::kRefusedAuth);

  // The attack stops: once the window (e2e.window frames) holds no more than
  // auth_bad_max failures, and block_hold_ms after that, the same box engages.
  const Params& p = r.box.core().params();
  const int hold_cycles = static_cast<int>(p.engage.block_hold_ms * 1000U / p.loop.period_us);
  int cycles = 0;
  while (r.status().blocked_by == Event::kRefusedAuth && cycles < 10 * hold_cycles) {
    r.step_good();
    ++cycles;
  }
  EXPECT_GT(cycles, hold_cycles) << "blocked for block_hold_ms at least";
  EXPECT_LE(cycles, hold_cycles + static_cast<int>(p.e2e.window) + 2) << "and until the window is clean";
  EXPECT_EQ(r.status().blocked_by, Event::kNone);
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  EXPECT_EQ(r.status().state, State::kEngage);
}

TEST(BoxAuthForgedState, NoMoreThanAuthBadMaxFailuresInTheWindowDoNotBlock) {
  BoxRig r;
  Forger fg(r.box.session());
  r.step_good();
  r.step_good();
  const std::uint32_t auth_bad_max = r.box.core().params().e2e.auth_bad_max;
  for (std::uint32_t i = 0; i < auth_bad_max; ++i) {
    r.step({forged_before(r, fg, false, kFarAway), r.nodes.master_frame(), r.nodes.slave_frame()});
  }
  EXPECT_EQ(r.box.counters().auth_bad[kM], auth_bad_max);
  EXPECT_EQ(r.status().blocked_by, Event::kNone);
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  EXPECT_EQ(r.status().state, State::kEngage);
}

/// ACTIVE, a forged state of one node before each real one: the forged pose
/// changes no output (the attacked box commands what an unattacked twin box
/// commands) until more than auth_bad_max failures are in the window: then
/// FAULT(MASTER_AUTH / SLAVE_AUTH), sub-code the failures counted.
void forged_in_active(bool slave) {
  BoxRig r;
  BoxRig twin;  // the same cell without the attacker
  go_active(r);
  go_active(twin);
  Forger fg(r.box.session());
  const std::uint32_t auth_bad_max = r.box.core().params().e2e.auth_bad_max;
  for (std::uint32_t i = 0; i < auth_bad_max; ++i) {
    const CanFrame forged = forged_before(r, fg, slave, kFarAway);
    r.step({forged, r.nodes.master_frame(), r.nodes.slave_frame()});
    twin.step_good();
    ASSERT_EQ(r.status().state, State::kActive);
    EXPECT_EQ(r.box.outputs().master.wrench, twin.box.outputs().master.wrench);
    EXPECT_EQ(r.box.outputs().slave.wrench, twin.box.outputs().slave.wrench);
    EXPECT_EQ(r.box.outputs().trace.p_sd, twin.box.outputs().trace.p_sd);
  }
  const CanFrame forged = forged_before(r, fg, slave, kFarAway);
  r.step({forged, r.nodes.master_frame(), r.nodes.slave_frame()});
  EXPECT_EQ(r.status().state, State::kFault);
  EXPECT_EQ(r.status().fault, slave ? FaultCode::kSlaveAuth : FaultCode::kMasterAuth);
  EXPECT_EQ(r.status().fault_sub, auth_bad_max + 1U);
  EXPECT_FALSE(r.box.outputs().master.enable);
  EXPECT_FALSE(r.box.outputs().slave.enable);
  EXPECT_EQ(r.box.outputs().slave.wrench, Vec4::Zero());
  EXPECT_EQ(r.stale(slave ? Msg::kSlaveState : Msg::kMasterState), 0U);
  EXPECT_EQ(r.bad(slave ? Msg::kSlaveState : Msg::kMasterState), 0U);
  EXPECT_EQ(r.box.counters().auth_bad[slave ? kS : kM], auth_bad_max + 1U);
  EXPECT_EQ(r.status().e2e_bad_total, 0U);
}

TEST(BoxAuthForgedState, AForgedMasterStateInActiveFaultsMasterAuth) { forged_in_active(false); }

TEST(BoxAuthForgedState, AForgedSlavePoseInActiveFaultsSlaveAuth) { forged_in_active(true); }

// ------------------------------------------------------------------ forged requests

TEST(BoxAuthRequests, AForgedEngageForTheRightSessionIsRefusedAuthAndNotConsumed) {
  BoxRig r;
  Forger fg(r.box.session());
  r.step_good();
  r.step_good({r.nodes.op_frame(RequestKind::kNone, Mode::kNone)});  // consumes Seq 1
  ASSERT_EQ(r.status().console_seq[0], 1);
  ASSERT_EQ(r.status().console_seq_valid, 1);
  const CanFrame real = r.nodes.op_frame(RequestKind::kEngage, Mode::kT);  // Seq 2, sealed
  CanFrame forged = real;
  fg.seal(&forged);  // the same request, this Session, a MAC without the console key
  ASSERT_NE(forged.data, real.data);
  r.step_good({forged});
  EXPECT_EQ(r.status().state, State::kIdle);
  EXPECT_EQ(r.status().event, Event::kRefusedAuth);
  EXPECT_EQ(r.status().console_seq[0], 1) << "not consumed: the Seq on page 1 is unchanged";
  EXPECT_EQ(r.box.counters().auth_bad[kC], 1U);
  // The same Seq sealed with the console key is then accepted.
  r.step_good({real});
  EXPECT_EQ(r.status().state, State::kEngage);
  EXPECT_EQ(r.status().console_seq[0], 2);
  EXPECT_EQ(r.box.counters().auth_bad[kC], 1U);
}

TEST(BoxAuthRequests, ARequestWithoutAnyMacIsRefusedAuth) {
  BoxRig r;
  r.step_good();
  r.step_good();
  proto::OperatorView o;
  o.request = RequestKind::kEngage;
  o.mode = Mode::kT;
  o.seq = 1;
  o.session = r.box.session();
  CanFrame f;
  proto::encode_operator(o, 0, &f);  // MAC bytes zero: what a v2 console without keys sends
  f.iface = kBusMaster;
  r.step_good({f});
  EXPECT_EQ(r.status().state, State::kIdle);
  EXPECT_EQ(r.status().event, Event::kRefusedAuth);
  EXPECT_EQ(r.status().console_seq_valid, 0);
}

TEST(BoxAuthRequests, ADisengageWithAWrongMacIsHonouredAndDoesNotMoveTheSeq) {
  BoxRig r;
  go_active(r);
  const std::uint16_t consumed = r.status().console_seq[0];
  ASSERT_EQ(consumed, r.nodes.op_seq);
  Forger fg(r.box.session());
  CanFrame d = r.nodes.op_frame(RequestKind::kDisengage, Mode::kNone);
  fg.seal(&d);
  r.step_good({d});
  EXPECT_EQ(r.status().state, State::kIdle) << "DISENGAGE can only make the box safer";
  EXPECT_FALSE(r.box.outputs().master.enable);
  EXPECT_FALSE(r.box.outputs().slave.enable);
  EXPECT_EQ(r.status().console_seq[0], consumed) << "a DISENGAGE with a wrong MAC consumes nothing";
  EXPECT_EQ(r.box.counters().auth_bad[kC], 1U) << "but it is counted";
}

// ------------------------------------------------------------------ replay

TEST(BoxAuthReplay, ASealedStateReplayedLaterInTheSessionIsNeverData) {
  BoxRig r;
  go_active(r);
  // Recorded now: 300 states of the master while it reported Limited (a marker
  // only BOX_STATUS shows: were a replayed frame data, it would show there).
  r.nodes.master.limited = true;
  std::vector<CanFrame> recorded;
  for (int i = 0; i < 300; ++i) {
    recorded.push_back(r.nodes.master_frame());
    r.step({recorded.back(), r.nodes.slave_frame()});
  }
  r.nodes.master.limited = false;
  for (int i = 0; i < 50; ++i) {
    r.step_good();
  }
  ASSERT_EQ(r.status().state, State::kActive);
  ASSERT_FALSE(r.status().master_limited);
  const auto with_counter = [&](std::uint8_t c) {
    for (const CanFrame& f : recorded) {
      if (f.data[2] == c) {
        return f;
      }
    }
    return recorded[0];
  };
  // Replayed later, just after the real frame. Its MAC verifies (the same key,
  // the freshness of the cycle it answered), but its echo is old. One whose
  // counter comes next passes the counter rule: the echo rule makes it stale.
  const std::uint32_t stale_before = r.stale(Msg::kMasterState);
  const std::uint32_t bad_before = r.bad(Msg::kMasterState);
  CanFrame real = r.nodes.master_frame();
  r.step({real, with_counter(static_cast<std::uint8_t>(real.data[2] + 1U)), r.nodes.slave_frame()});
  EXPECT_EQ(r.stale(Msg::kMasterState), stale_before + 1U) << "an old echo in ACTIVE: stale";
  EXPECT_EQ(r.bad(Msg::kMasterState), bad_before);
  EXPECT_FALSE(r.status().master_limited) << "not data";
  EXPECT_EQ(r.status().master_echo_age, 1);
  EXPECT_EQ(r.status().state, State::kActive);
  // Any other counter: the same; the echo (behind the last valid state's) is
  // judged before the counter, so the replay does not resynchronise it and the
  // next real frame is not bad either.
  r.step_good();
  r.step_good();
  const std::uint32_t bad_mid = r.bad(Msg::kMasterState);
  const std::uint32_t stale_mid = r.stale(Msg::kMasterState);
  real = r.nodes.master_frame();
  r.step({real, with_counter(static_cast<std::uint8_t>(real.data[2] + 100U)), r.nodes.slave_frame()});
  EXPECT_EQ(r.bad(Msg::kMasterState), bad_mid);
  EXPECT_EQ(r.stale(Msg::kMasterState), stale_mid + 1U);
  r.step_good();
  EXPECT_EQ(r.bad(Msg::kMasterState), bad_mid) << "the counter was not moved by the replay";
  EXPECT_FALSE(r.status().master_limited) << "not data";
  EXPECT_EQ(r.status().master_echo_age, 1);
  // Neither is an authentication failure: the frames are the node's own.
  EXPECT_EQ(r.box.counters().auth_bad[kM], 0U);
  // What echo age alone cannot stop: the recording with its EchoCycle and
  // counter rewritten to current values (the old MAC kept, the CRC fixed).
  // The MAC covers the freshness: it fails, no state changes.
  r.step_good();
  r.step_good();
  real = r.nodes.master_frame();
  CanFrame rewritten = recorded.back();
  proto::StateView v;
  ASSERT_EQ(proto::decode_state(rewritten, Msg::kMasterState, &v), proto::Integrity::kOk);
  v.echo_cycle = r.box.core().next_cycle() - 1U;
  proto::encode_state(Msg::kMasterState, v, static_cast<std::uint8_t>(real.data[2] + 1U), &rewritten);
  const std::size_t mac = auth::mac_offset(Msg::kMasterState);
  std::copy(recorded.back().data.begin() + static_cast<std::ptrdiff_t>(mac),
            recorded.back().data.begin() + static_cast<std::ptrdiff_t>(mac + auth::kMacBytes),
            rewritten.data.begin() + static_cast<std::ptrdiff_t>(mac));
  test::fix_crc(&rewritten);
  rewritten.iface = kBusMaster;
  const std::uint32_t stale_now = r.stale(Msg::kMasterState);
  const std::uint32_t bad_now = r.bad(Msg::kMasterState);
  r.step({real, rewritten, r.nodes.slave_frame()});
  EXPECT_EQ(r.box.counters().auth_bad[kM], 1U);
  EXPECT_FALSE(r.status().master_limited) << "not data";
  EXPECT_EQ(r.stale(Msg::kMasterState), stale_now);
  EXPECT_EQ(r.bad(Msg::kMasterState), bad_now);
  r.step_good();
  EXPECT_EQ(r.bad(Msg::kMasterState), bad_now) << "it changed no receiver state: the next real frame is valid";
  EXPECT_EQ(r.status().state, State::kActive);
}

TEST(BoxAuthReplay, FramesOfOneBootOfTheBoxAreNeverDataForTheNext) {
  // Box A runs, keys, engages; everything its nodes and console sent is recorded.
  std::vector<std::vector<CanFrame>> rec;
  {
    BoxRig a;
    a.record = &rec;
    go_active(a);
    for (int i = 0; i < 300; ++i) {
      a.step_good();
    }
  }
  // Box B (the next boot: another Session, the same keys) is fed the recording.
  for (const bool with_hellos : {true, false}) {
    SCOPED_TRACE(with_hellos ? "the recording from its KEY_HELLOs" : "the recording without its KEY_HELLOs");
    BoxConfig cfg = test::rig_config();
    cfg.session ^= 0x00F0F0F0F0F0F0F0ULL;
    BoxRig b(default_params(), cfg);
    std::uint32_t states[2] = {0, 0};
    for (std::size_t k = with_hellos ? 0 : 1; k < rec.size(); ++k) {
      for (const CanFrame& f : rec[k]) {
        states[0] += f.id == proto::kIdMasterState ? 1U : 0U;
        states[1] += f.id == proto::kIdSlaveState ? 1U : 0U;
      }
      b.box.step(CycleInput{b.now_us, rec[k].data(), rec[k].size()});
      b.now_us += b.box.core().params().loop.period_us;
      ASSERT_NE(b.status().state, State::kEngage) << "cycle " << k;
      ASSERT_NE(b.status().state, State::kActive) << "cycle " << k;
      if (k >= 2) {
        ASSERT_EQ(b.status().absent_mask, node_bit(Node::kMaster) | node_bit(Node::kSlave)) << "cycle " << k;
      }
    }
    ASSERT_GT(states[0], 300U);
    const BoxCounters& c = b.box.counters();
    for (const std::size_t l : {kM, kS}) {
      EXPECT_EQ(c.not_keyed[l] + c.auth_bad[l], states[l]) << "every state counted, link " << l;
      EXPECT_EQ(
          c.rx_bad[l == kM ? static_cast<std::size_t>(Msg::kMasterState) : static_cast<std::size_t>(Msg::kSlaveState)],
          0U);
    }
    if (with_hellos) {
      // The replayed hellos are answered (under B's Session: no use to whoever
      // replays them); the states fail B's key: not yet keyed within keying_ms, then failures.
      EXPECT_EQ(c.keyings[kM], 1U);
      EXPECT_GT(c.not_keyed[kM], 0U);
      EXPECT_GT(c.auth_bad[kM], 0U);
    } else {
      // No key for the link at all: not yet keyed, every one.
      EXPECT_EQ(c.keyings[kM], 0U);
      EXPECT_EQ(c.auth_bad[kM], 0U);
      EXPECT_EQ(c.auth_bad[kS], 0U);
    }
    EXPECT_EQ(c.auth_bad[kC], 0U) << "A's requests carry A's Session: REFUSED_SESSION, no MAC judged";
  }
}

TEST(BoxAuthReplay, FramesUnderANodesOldNonceAreNeverDataAfterItKeyedAgain) {
  BoxRig r;
  for (int i = 0; i < 20; ++i) {
    r.step_good();
  }
  std::vector<CanFrame> old;  // the master's states under its first key
  for (int i = 0; i < 6; ++i) {
    old.push_back(r.nodes.master_frame());
    r.step({old.back(), r.nodes.slave_frame()});
  }
  // The master reboots: silent, a fresh Nonce, a KEY_HELLO every 10 ms.
  r.nodes.master_link.reboot(0x4D41535445520002ULL);
  int k = 0;
  for (; k < 100 && !r.nodes.master_link.keyed(); ++k) {
    std::vector<CanFrame> rx = {r.nodes.slave_frame()};
    if (k % 10 == 0) {
      rx.push_back(r.nodes.master_link.hello(kBusMaster));
    }
    r.step(rx);
  }
  ASSERT_TRUE(r.nodes.master_link.keyed());
  EXPECT_GE(r.box.counters().hello_refused[kM], 1U) << "the first hello came while the link was live";
  EXPECT_EQ(r.box.counters().keyings[kM], 2U);
  ASSERT_NE(r.status().absent_mask & node_bit(Node::kMaster), 0);
  // Inside the keying window (the node has not spoken under its new key yet):
  // not yet keyed, not data.
  r.step({old[0], old[1], r.nodes.slave_frame()});
  EXPECT_EQ(r.box.counters().not_keyed[kM], 2U);
  EXPECT_EQ(r.box.counters().auth_bad[kM], 0U);
  EXPECT_NE(r.status().absent_mask & node_bit(Node::kMaster), 0) << "an old-key frame is not the node";
  // The node speaks: the window closes; old-key frames are now failures, never data.
  r.step_good();
  r.step_good();
  EXPECT_EQ(r.status().absent_mask, 0);
  for (std::size_t i = 2; i < old.size(); ++i) {
    r.step({old[i], r.nodes.master_frame(), r.nodes.slave_frame()});
    EXPECT_EQ(r.status().master_echo_age, 1);
  }
  EXPECT_EQ(r.box.counters().auth_bad[kM], old.size() - 2U);
  EXPECT_EQ(r.box.counters().not_keyed[kM], 2U);
  EXPECT_EQ(r.stale(Msg::kMasterState), 0U);
  EXPECT_EQ(r.bad(Msg::kMasterState), 0U);
  EXPECT_EQ(r.nodes.master_link.cmd_failed, 0U);
}

// ------------------------------------------------------------------ the handshake

TEST(BoxAuthHandshake, AReplayedOldKeyHelloWhileTheLinkIsLiveDoesNotChangeItsKey) {
  BoxRig r;
  NodeLink previous_boot(kMasterLink, 0x0123456789ABCDEFULL);  // the master's KEY_HELLO of an earlier boot
  const CanFrame old_hello = previous_boot.hello(kBusMaster);
  for (int i = 0; i < 5; ++i) {
    r.step_good();
  }
  const std::uint32_t verified = r.nodes.master_link.cmd_verified;
  for (int i = 0; i < 20; ++i) {
    const Box::TxBatch& tx = r.step_good({old_hello});
    EXPECT_EQ(count_id(tx, proto::kIdKeySession), 0U) << "not answered";
  }
  EXPECT_EQ(r.box.counters().hello_rx[kM], 21U) << "its MAC is good (the long-term key): it is a replay";
  EXPECT_EQ(r.box.counters().hello_refused[kM], 20U);
  EXPECT_EQ(r.box.counters().keyings[kM], 1U);
  // The link kept the node's key: its commands verify, its states are data.
  EXPECT_EQ(r.nodes.master_link.cmd_verified, verified + 20U);
  EXPECT_EQ(r.nodes.master_link.cmd_failed, 0U);
  EXPECT_EQ(r.box.counters().auth_bad[kM] + r.box.counters().not_keyed[kM], 0U);
  EXPECT_EQ(r.status().absent_mask, 0);
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  EXPECT_EQ(r.status().state, State::kEngage);
}

TEST(BoxAuthHandshake, AKeyHelloWithAWrongMacOrKeyIdIsNotAnswered) {
  BoxRig r;
  r.hellos_sent = true;  // this test sends the hellos itself
  NodeLink wrong_key(kMasterLink, 7, test::wrong_key_store());
  NodeLink wrong_id(kMasterLink, 8, test::test_store_with_ids(2, 2, 2));
  const Box::TxBatch& tx1 = r.step({wrong_key.hello(kBusMaster)});
  EXPECT_EQ(count_id(tx1, proto::kIdKeySession), 0U);
  EXPECT_EQ(r.box.counters().auth_bad[kM], 1U);
  const Box::TxBatch& tx2 = r.step({wrong_id.hello(kBusMaster)});
  EXPECT_EQ(count_id(tx2, proto::kIdKeySession), 0U);
  EXPECT_EQ(r.box.counters().hello_refused[kM], 1U);
  EXPECT_EQ(r.box.counters().keyings[kM], 0U);
  EXPECT_EQ(r.box.counters().hello_rx[kM], 0U);
  // A KEY_HELLO on the wrong bus is not answered either.
  const Box::TxBatch& tx3 = r.step({r.nodes.master_link.hello(kBusSlave)});
  EXPECT_EQ(count_id(tx3, proto::kIdKeySession), 0U);
  EXPECT_EQ(r.box.counters().rx_wrong_bus, 1U);
  // Control: the node's own KEY_HELLO is answered, on its bus, and adopted.
  const Box::TxBatch& tx4 = r.step({r.nodes.master_link.hello(kBusMaster)});
  ASSERT_EQ(count_id(tx4, proto::kIdKeySession), 1U);
  EXPECT_TRUE(r.nodes.master_link.keyed());
  EXPECT_FALSE(wrong_key.keyed());
  for (std::size_t i = 0; i < tx4.count; ++i) {
    if (tx4.frames[i].id == proto::kIdKeySession) {
      EXPECT_EQ(tx4.frames[i].iface, kBusMaster);
      EXPECT_FALSE(wrong_id.end().adopt(tx4.frames[i])) << "not for its key ID and Nonce";
    }
  }
  EXPECT_EQ(r.box.counters().keyings[kM], 1U);
}

TEST(BoxAuthHandshake, InsideTheKeyingWindowFailuresAreNotKeyedAfterItAuthFailures) {
  BoxRig r;
  r.step_good();  // the KEY_HELLOs at t0: both windows open
  const Params& p = r.box.core().params();
  const auto inside = static_cast<std::uint32_t>(p.e2e.keying_ms * 1000U / p.loop.period_us);
  ASSERT_GT(inside, 2U);
  // The master keeps sending states under a key that is not the session's (a
  // node that adopted nothing): within keying_ms they are "not yet keyed".
  for (std::uint32_t i = 0; i < inside; ++i) {
    CanFrame m = r.nodes.master_frame();
    test::spoil_mac(&m);
    r.step({m, r.nodes.slave_frame()});
  }
  EXPECT_EQ(r.box.counters().not_keyed[kM], inside);
  EXPECT_EQ(r.box.counters().auth_bad[kM], 0U);
  EXPECT_NE(r.status().blocked_by, Event::kRefusedAuth);
  CanFrame m = r.nodes.master_frame();
  test::spoil_mac(&m);
  r.step({m, r.nodes.slave_frame()});
  EXPECT_EQ(r.box.counters().not_keyed[kM], inside) << "keying_ms is over";
  EXPECT_EQ(r.box.counters().auth_bad[kM], 1U);
  // The slave verified from its first frame: its window closed then, a wrong
  // MAC there is a failure at once.
  CanFrame s = r.nodes.slave_frame();
  test::spoil_mac(&s);
  r.step({r.nodes.master_frame(), s});
  EXPECT_EQ(r.box.counters().not_keyed[kS], 0U);
  EXPECT_EQ(r.box.counters().auth_bad[kS], 1U);
}

TEST(BoxAuthHandshake, KeySessionIsNeverSentInEngageOrActive) {
  BoxRig r;
  LinkEnd console_end(kConsoleLink, test_key_store(), 0xC0C0C0C0ULL);
  std::uint8_t counter = 0;
  const auto hellos = [&]() {
    CanFrame c = console_end.hello(counter++);
    c.iface = r.box.console_iface();
    return std::vector<CanFrame>{r.nodes.master_link.hello(kBusMaster), r.nodes.slave_link.hello(kBusSlave), c};
  };
  for (int i = 0; i < 12; ++i) {
    r.step_good();  // past Box::kKeySessionGapUs after the handshake's answers
  }
  // Control: in IDLE the nodes' KEY_HELLOs (their current Nonce: nothing
  // changes) and a console's are answered.
  const Box::TxBatch& idle = r.step_good(hellos());
  EXPECT_EQ(count_id(idle, proto::kIdKeySession), 3U);
  const std::uint32_t refused = r.box.counters().hello_refused[kM];
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  ASSERT_EQ(r.status().state, State::kEngage);
  int engage = 0;
  int active = 0;
  for (int i = 0; i < 3000 && active < 50; ++i) {
    std::vector<CanFrame> rx = hellos();
    const Box::TxBatch& tx = r.step_good(rx);
    ASSERT_EQ(count_id(tx, proto::kIdKeySession), 0U) << "state " << static_cast<int>(r.status().state);
    engage += r.status().state == State::kEngage ? 1 : 0;
    active += r.status().state == State::kActive ? 1 : 0;
    ASSERT_TRUE(r.status().state == State::kEngage || r.status().state == State::kActive);
  }
  EXPECT_GT(engage, 0);
  EXPECT_EQ(active, 50);
  EXPECT_EQ(r.box.counters().hello_refused[kM], refused + static_cast<std::uint32_t>(engage + active));
  EXPECT_EQ(r.box.counters().keyings[kM], 1U);
  EXPECT_EQ(r.nodes.master_link.cmd_failed, 0U);
}

TEST(BoxAuthHandshake, AReplayedKeyHelloStreamIsAnsweredAtMostOncePerLinkPerGap) {
  BoxRig r;
  for (int i = 0; i < 12; ++i) {
    r.step_good();
  }
  // The master's own KEY_HELLO (its current Nonce) replayed every cycle, and
  // a stream of hellos of earlier boots: one KEY_SESSION per link per
  // Box::kKeySessionGapUs at most, never one per hello.
  const CanFrame own = r.nodes.master_link.hello(kBusMaster);
  const Params& p = r.box.core().params();
  const auto gap_cycles = static_cast<int>(Box::kKeySessionGapUs / p.loop.period_us);
  ASSERT_GE(gap_cycles, 2);
  const int cycles = 5 * gap_cycles;
  std::size_t sessions = 0;
  for (int i = 0; i < cycles; ++i) {
    NodeLink earlier(kMasterLink, 0xE000U + static_cast<std::uint64_t>(i));
    sessions += count_id(r.step_good({own, own, earlier.hello(kBusMaster)}), proto::kIdKeySession);
  }
  EXPECT_EQ(sessions, 5U);
  EXPECT_EQ(r.box.counters().keyings[kM], 1U) << "the live link kept its key";
  EXPECT_EQ(r.nodes.master_link.cmd_failed, 0U);
}

TEST(BoxAuthHandshake, ANodeRebootedWhileTheBoxIsInFaultKeysAgainAndResetWorks) {
  BoxRig r;
  go_active(r);
  // The slave reboots: silent, then a KEY_HELLO every 10 ms under a fresh Nonce.
  r.nodes.slave_link.reboot(0x534C415645000002ULL);
  int k = 0;
  for (; k < 200 && !r.nodes.slave_link.keyed(); ++k) {
    std::vector<CanFrame> rx = {r.nodes.master_frame()};
    if (k % 10 == 0) {
      rx.push_back(r.nodes.slave_link.hello(kBusSlave));
    }
    r.step(rx);
  }
  ASSERT_TRUE(r.nodes.slave_link.keyed()) << "answered in FAULT";
  EXPECT_EQ(r.status().state, State::kFault);
  EXPECT_EQ(r.status().fault, FaultCode::kSlaveTimeout);
  EXPECT_EQ(r.box.counters().keyings[kS], 2U);
  EXPECT_GE(r.box.counters().hello_refused[kS], 1U) << "the first hello came in ACTIVE";
  // Keyed again, the slave talks; the operator lets go of the handle and resets.
  r.nodes.master.state.deadman = false;
  for (int i = 0; i < 5; ++i) {
    r.step_good();
  }
  EXPECT_EQ(r.status().absent_mask, 0);
  r.step_good({r.nodes.op_frame(RequestKind::kReset, Mode::kNone)});
  EXPECT_EQ(r.status().state, State::kIdle);
  EXPECT_EQ(r.status().event, Event::kResetAccepted);
  r.nodes.master.state.deadman = true;
  r.step_good();
  r.step_good({r.nodes.op_frame(RequestKind::kEngage, Mode::kT)});
  for (int i = 0; i < 3000 && r.status().state == State::kEngage; ++i) {
    r.step_good();
  }
  EXPECT_EQ(r.status().state, State::kActive);
  EXPECT_EQ(r.nodes.slave_link.cmd_failed, 0U);
  EXPECT_EQ(r.box.counters().auth_bad[kS], 0U);
}

// ------------------------------------------------------------------ what the box sends

TEST(BoxAuthStatus, PageOneCarriesTheKeyIdsAndTheCountsAndVerifiesWithTheConsoleKey) {
  BoxRig r(default_params(), test::rig_config(), test::test_store_with_ids(3, 5, 7));
  Forger fg(r.box.session());
  r.step({r.nodes.master_frame()});  // with the KEY_HELLOs: a state the master could not seal yet
  EXPECT_EQ(r.box.counters().not_keyed[kM], 1U);
  r.step_good();
  CanFrame m = r.nodes.master_frame();
  test::spoil_mac(&m);
  r.step({m, r.nodes.slave_frame()});
  for (int i = 0; i < 2; ++i) {
    CanFrame s = r.nodes.slave_frame();
    test::spoil_mac(&s);
    r.step({r.nodes.master_frame(), s});
  }
  CanFrame op = r.nodes.op_frame(RequestKind::kNone, Mode::kNone);
  fg.seal(&op);
  r.step_good({op});
  test::ConsoleLink wrong(test::wrong_key_store());
  wrong.use_session(r.box.session());
  proto::StatusView p1;
  int pages1 = 0;
  for (int i = 0; i < 200; ++i) {
    const Box::TxBatch& tx = r.step_good();
    for (std::size_t k = 0; k < tx.count; ++k) {
      const CanFrame& f = tx.frames[k];
      proto::StatusView v;
      if (f.id != proto::kIdBoxStatus || proto::decode_status(f, &v) != proto::Integrity::kOk) {
        continue;
      }
      EXPECT_FALSE(wrong.verify_status(f)) << "not under another console key";
      if (v.page == 1 && f.iface == kBusMaster) {
        p1 = v;
        ++pages1;
      }
    }
  }
  ASSERT_GE(pages1, 1);
  EXPECT_EQ(p1.master_key_id, 3);
  EXPECT_EQ(p1.slave_key_id, 5);
  EXPECT_EQ(p1.console_key_id, 7);
  EXPECT_EQ(p1.auth_bad_master, 1);
  EXPECT_EQ(p1.auth_bad_slave, 2);
  EXPECT_EQ(p1.auth_bad_console, 1);
  EXPECT_EQ(p1.not_keyed, 1);
  EXPECT_EQ(p1.session, r.box.session());
  // Every BOX_STATUS the rig's console received, on every bus, verified.
  EXPECT_GT(r.nodes.console.status_verified, 40U);
  EXPECT_EQ(r.nodes.console.status_failed, 0U);
}

TEST(BoxAuthStatus, TheFinalSafeCommandsAreSealedAndVerifyAtTheNodes) {
  BoxRig r;
  for (int i = 0; i < 10; ++i) {
    r.step_good();
  }
  const std::uint32_t next = r.box.core().next_cycle();
  const Box::TxBatch& fin = r.box.final_frames();
  ASSERT_EQ(fin.count, 2U);
  const std::uint32_t mv = r.nodes.master_link.cmd_verified;
  const std::uint32_t sv = r.nodes.slave_link.cmd_verified;
  std::vector<CanFrame> spoiled;
  for (std::size_t i = 0; i < fin.count; ++i) {
    spoiled.push_back(fin.frames[i]);
    test::spoil_mac(&spoiled.back());
  }
  r.nodes.take(fin);
  EXPECT_EQ(r.nodes.master_link.cmd_verified, mv + 1U);
  EXPECT_EQ(r.nodes.slave_link.cmd_verified, sv + 1U);
  EXPECT_EQ(r.nodes.master_link.cmd_failed + r.nodes.slave_link.cmd_failed, 0U);
  for (const NodeLink* l : {&r.nodes.master_link, &r.nodes.slave_link}) {
    EXPECT_EQ(l->last_cmd.cycle, next);
    EXPECT_FALSE(l->last_cmd.enable);
    EXPECT_EQ(l->last_cmd.wrench, Vec4::Zero());
    EXPECT_EQ(l->last_cmd.box_state, State::kIdle);
  }
  // Control: the same frames with a wrong MAC do not verify.
  for (const CanFrame& f : spoiled) {
    r.nodes.master_link.take(f);
    r.nodes.slave_link.take(f);
  }
  EXPECT_EQ(r.nodes.master_link.cmd_failed, 1U);
  EXPECT_EQ(r.nodes.slave_link.cmd_failed, 1U);
}

TEST(BoxAuthStatus, FreshnessAcrossThe32BitCycleWrapStillVerifies) {
  BoxConfig cfg = test::rig_config();
  cfg.cycle_origin = 0xFFFFFFFFU - 400U;
  BoxRig r(default_params(), cfg);
  go_active(r);
  bool wrapped = false;
  for (int i = 0; i < 3000 && !(wrapped && r.status().cycle > 200U); ++i) {
    r.step_good();
    wrapped = wrapped || r.status().cycle < 1000U;
    ASSERT_EQ(r.status().state, State::kActive) << "cycle " << r.status().cycle;
    ASSERT_EQ(r.status().absent_mask, 0) << "cycle " << r.status().cycle;
  }
  ASSERT_TRUE(wrapped);
  // After the wrap the 64-bit freshness has its high word at 1 on both ends.
  EXPECT_EQ(r.nodes.master_link.freshness(r.status().cycle) >> 32U, 1U);
  EXPECT_EQ(r.nodes.master_link.cmd_failed + r.nodes.slave_link.cmd_failed, 0U);
  EXPECT_GT(r.nodes.master_link.cmd_verified, 600U);
  EXPECT_EQ(r.nodes.console.status_failed, 0U);
  const BoxCounters& c = r.box.counters();
  EXPECT_EQ(c.auth_bad[kM] + c.auth_bad[kS] + c.not_keyed[kM] + c.not_keyed[kS], 0U);
  // A request after the wrap, too.
  r.step_good({r.nodes.op_frame(RequestKind::kDisengage, Mode::kNone)});
  EXPECT_EQ(r.status().state, State::kIdle);
  EXPECT_EQ(r.status().console_seq[0], r.nodes.op_seq);
}

}  // namespace
}  // namespace cutbox

namespace cutbox {
namespace {

// Keying in the last cycles before the wire's 32-bit wrap: the KEY_SESSION goes
// out before it, the node's first command after it. With CycleHi the plain high
// word of the box's cycle the node rebuilt that command one epoch early and
// never verified a command (28 MAC failures in 30 cycles, until a re-key).
TEST(BoxAuthHandshake, KeyingJustBeforeTheCycleWrapVerifiesFromTheFirstCommand) {
  for (const std::uint32_t before : {1U, 2U, 3U, 10U}) {
    SCOPED_TRACE(before);
    BoxConfig cfg = test::rig_config();
    cfg.cycle_origin = 0xFFFFFFFFU - before;
    BoxRig r(default_params(), cfg);
    for (int i = 0; i < 30; ++i) r.step_good();
    EXPECT_EQ(r.box.counters().keyings[kM], 1U);
    EXPECT_EQ(r.nodes.master_link.cmd_failed, 0U);
    EXPECT_GE(r.nodes.master_link.cmd_verified, 28U);
    EXPECT_EQ(r.box.counters().auth_bad[kM], 0U);
    EXPECT_EQ(r.status().absent_mask, 0);
  }
}

}  // namespace
}  // namespace cutbox
