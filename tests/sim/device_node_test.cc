// The device contract of CONTROL_SPEC 7 ("Device contract") on sim::DeviceNode,
// in simulated time: latched safe until Enable = 0 (at start, after the node
// watchdog, after invalid content, after a fault of its own or the chain
// opening), bad frames discarded without making the node safe or silencing its
// free-running states, the Cycle check with its baseline after the watchdog,
// the node's own wrench and rate bounds with the Limited bit, authentication
// (KEY_HELLO while unkeyed, the conditions for adopting a KEY_SESSION, MAC
// before the counter and Cycle rules, sealed states, the 64-bit freshness
// across the wrap, re-keying after the watchdog, forged and replayed commands
// and KEY_SESSIONs), and each NodeMisbehaviour of those rules breaking its rule.
//
// A Driver plays the box: it keys the node (answering its KEY_HELLO with a
// KEY_SESSION, under the fixed public TEST keys unless told otherwise),
// encodes and seals commands by hand (Cycle, alive counter, CRC and MAC under
// its control), hands them to one node at a simulated time and decodes and
// verifies what the node answers. Assertions are on frames, bits and counters.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "sim/device_node.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Msg;
using sim::DeviceNode;
using sim::NodeConfig;
using sim::NodeRole;

constexpr std::uint32_t kPeriodUs = 1000;
constexpr std::uint32_t kWatchdogMs = 20;

const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay slab

plant::TimedPath hold_still(const Vec4& at) {
  plant::LineReference ref;
  ref.start = at;
  ref.heading_rad = at(3);
  return plant::TimedPath::from_line(ref);
}

NodeConfig config(const sim::NodeMisbehaviour& bad = {}) {
  NodeConfig c;
  c.period_us = kPeriodUs;
  c.watchdog_ms = kWatchdogMs;
  c.max_counter_step = 3;
  c.bad = bad;
  return c;
}

std::unique_ptr<DeviceNode> make_node(NodeRole role, const NodeConfig& cfg) {
  if (role == NodeRole::kMaster) {
    return std::make_unique<sim::MasterNode>(cfg, plant::MasterParams{}, plant::OperatorParams{},
                                             hold_still(kMasterStart), kMasterStart);
  }
  return std::make_unique<sim::SlaveNode>(cfg, plant::SlaveParams{}, plant::ClayParams{}, false, kSlaveStart);
}

/// The box's side toward one node (a tiny box, not a second rig): it answers
/// the node's KEY_HELLO with a KEY_SESSION, encodes and seals commands by hand
/// (Cycle, alive counter, CRC and MAC under its control), hands them to the
/// node at a simulated time, and decodes and verifies what the node sends.
/// Every state frame the node sends must verify under the box's session key
/// (checked when the Driver goes, unless lenient()).
class Driver {
 public:
  enum class Start : std::uint8_t { kKeyed, kUnkeyed };

  explicit Driver(NodeRole role, const NodeConfig& cfg = config(), Start start = Start::kKeyed,
                  const KeyStore& box_keys = test_key_store())
      : role_(role),
        node_(make_node(role, cfg)),
        cmd_msg_(role == NodeRole::kMaster ? Msg::kMasterCmd : Msg::kSlaveCmd),
        state_msg_(role == NodeRole::kMaster ? Msg::kMasterState : Msg::kSlaveState),
        link_(role == NodeRole::kMaster ? auth::Link::kMaster : auth::Link::kSlave),
        ring_(box_keys) {
    node_->advance_to(now_us_);
    (void)drain();
    if (start == Start::kKeyed) {
      EXPECT_TRUE(key()) << "the node did not adopt the box's KEY_SESSION";
    }
  }
  Driver(const Driver&) = delete;
  Driver& operator=(const Driver&) = delete;
  Driver(Driver&&) = delete;
  Driver& operator=(Driver&&) = delete;
  ~Driver() {
    if (!lenient_) {
      EXPECT_EQ(bad_states_, 0U) << "state frames that do not verify under the session key";
      EXPECT_EQ(bad_hellos_, 0U) << "KEY_HELLO frames that do not verify under the long-term key";
    }
  }

  DeviceNode& node() { return *node_; }
  /// The node's state frames may fail verification from now on (a misbehaving
  /// node that switched to a replayed key): they are returned too, and counted.
  void lenient() { lenient_ = true; }
  std::uint32_t bad_states() const { return bad_states_; }

  // ---------------------------------------------------------- the handshake

  /// The KEY_SESSION the box sends for the newest KEY_HELLO (its Nonce, the
  /// box's Session and the high word of its cycle).
  proto::KeySessionView key_session() const {
    EXPECT_FALSE(hellos_.empty()) << "no KEY_HELLO to answer";
    proto::KeySessionView k;
    k.link = static_cast<std::uint8_t>(link_);
    k.key_id = ring_.key_id(link_);
    k.nonce = hellos_.empty() ? 0 : hellos_.back().nonce;
    k.session = session_;
    k.cycle_hi = auth::key_session_cycle_hi(cycle_);
    return k;
  }
  /// A KEY_SESSION frame sealed under the box's long-term key of the link
  /// (freshness: the Nonce), or under `slot`.
  CanFrame key_session_frame(const proto::KeySessionView& k, int slot = -1) {
    CanFrame f;
    proto::encode_key_session(k, ks_counter_++, &f);
    auth::seal(ring_.provider(), slot < 0 ? auth::slot_long_term(link_) : static_cast<std::uint8_t>(slot),
               Msg::kKeySession, k.nonce, &f);
    f.iface = bus();
    return f;
  }
  /// Hands one frame to the node now (no time passes); returns what it sent.
  std::vector<proto::StateView> deliver(const CanFrame& f) {
    CanFrame g = f;
    g.timestamp_us = now_us_;
    node_->on_frame(g, now_us_);
    return drain();
  }
  /// The box answers the newest KEY_HELLO: sends `k` and, when it is its own
  /// (as a box does), switches its commands to the key of that handshake.
  bool key(const proto::KeySessionView& k) {
    (void)deliver(key_session_frame(k));
    install_box_key(k.session, k.nonce);
    return node_->keyed() && node_->session() == k.session;
  }
  bool key() { return key(key_session()); }
  /// The box derives the session key of (session, nonce) for its commands.
  void install_box_key(std::uint64_t session, std::uint64_t nonce) {
    auth::install_session_key(ring_.provider(), auth::slot_long_term(link_), auth::slot_session(link_), link_, session,
                              nonce, true);
  }
  /// A box that restarted: another Session, its cycle from `cycle`, its alive
  /// counters from 0; it holds no key for the node until the next handshake.
  void reboot_box(std::uint64_t session, std::uint64_t cycle) {
    session_ = session;
    cycle_ = cycle;
    counter_ = 0;
    install_box_key(0xDEADU, 0xDEADU);  // no key the node could hold
  }
  /// KEY_HELLO frames received (verified under the long-term key), oldest first.
  const std::vector<proto::KeyHelloView>& hellos() const { return hellos_; }
  const std::vector<std::uint64_t>& hello_stamps() const { return hello_stamps_; }

  // ---------------------------------------------------------- commands

  /// An encoded, sealed command (the next alive counter): the box's session
  /// key and the 64-bit cycle as freshness, or `slot` and `freshness`.
  CanFrame command(bool enable, const Vec4& wrench, std::uint64_t cycle, int slot = -1, int counter = -1) {
    proto::CommandView c;
    c.enable = enable;
    c.box_state = enable ? State::kActive : State::kIdle;
    c.cycle = static_cast<std::uint32_t>(cycle & 0xFFFFFFFFU);
    c.wrench = wrench;
    CanFrame f;
    const auto ctr = counter < 0 ? counter_ : static_cast<std::uint8_t>(counter);
    proto::encode_command(cmd_msg_, c, ctr, &f);
    counter_ = static_cast<std::uint8_t>(ctr + 1U);
    auth::seal(ring_.provider(), slot < 0 ? auth::slot_session(link_) : static_cast<std::uint8_t>(slot), cmd_msg_,
               cycle, &f);
    f.iface = bus();
    return f;
  }

  /// Advances one period and sends a command with the next Cycle and alive
  /// counter; returns the states the node sent in reply (answers and any
  /// free-running frame), decoded and verified.
  std::vector<proto::StateView> send(bool enable, const Vec4& wrench = Vec4::Zero()) {
    return send_cycle(enable, wrench, ++cycle_);
  }

  /// As send() with a given 64-bit Cycle (the alive counter still advances: a
  /// fresh, intact, authentic frame); does not move the Driver's own Cycle.
  std::vector<proto::StateView> send_cycle(bool enable, const Vec4& wrench, std::uint64_t cycle) {
    return send_frame(command(enable, wrench, cycle));
  }

  /// One period, then frame `f` (any frame: a recorded one, a forged one);
  /// returns what the node sent in reply (with free_run: and what it sent
  /// during the period before it).
  std::vector<proto::StateView> send_frame(const CanFrame& f, bool free_run = false) {
    now_us_ += kPeriodUs;
    node_->advance_to(now_us_);
    std::vector<proto::StateView> out = drain();
    if (!free_run) {
      out.clear();
    }
    last_sent_ = f;
    const std::vector<proto::StateView> s = deliver(f);
    out.insert(out.end(), s.begin(), s.end());
    return out;
  }
  /// The last command frame sent (to replay it later).
  const CanFrame& last_sent() const { return last_sent_; }

  /// A key the node does not hold (another Session's), in a slot of the box's
  /// ring it does not otherwise use: a forger's "wrong key".
  static constexpr std::uint8_t kForeignSlot = auth::slot_session(auth::Link::kConsole);
  void install_foreign_key(std::uint64_t session, std::uint64_t nonce) {
    auth::install_session_key(ring_.provider(), auth::slot_long_term(link_), kForeignSlot, link_, session, nonce, true);
  }
  /// As send(), sealed under the foreign key (the next Cycle and counter).
  std::vector<proto::StateView> send_foreign(bool enable, const Vec4& wrench = Vec4::Zero()) {
    return send_frame(command(enable, wrench, ++cycle_, kForeignSlot));
  }

  /// One period with a frame that fails its CRC (alive counter advanced).
  std::vector<proto::StateView> send_bad_crc(bool enable, const Vec4& wrench = Vec4::Zero()) {
    CanFrame f = command(enable, wrench, ++cycle_);
    f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
    return send_frame(f, true);
  }

  /// One period with an intact frame carrying alive counter `ctr` (the next
  /// Cycle): a repeat of the last counter is stale, a jump beyond
  /// max_counter_step is bad. The Driver's own counter continues after `ctr`.
  std::vector<proto::StateView> send_counter(bool enable, const Vec4& wrench, std::uint8_t ctr) {
    return send_frame(command(enable, wrench, ++cycle_, -1, ctr), true);  // the free-running frame of this period too
  }
  std::uint8_t last_counter() const { return static_cast<std::uint8_t>(counter_ - 1U); }
  std::uint8_t next_counter() const { return counter_; }
  void set_counter(std::uint8_t c) { counter_ = c; }

  /// Silence (no frame) for n periods; returns what the node sent.
  std::vector<proto::StateView> silent(int n) {
    std::vector<proto::StateView> out;
    for (int i = 0; i < n; ++i) {
      now_us_ += kPeriodUs;
      node_->advance_to(now_us_);
      const std::vector<proto::StateView> s = drain();
      out.insert(out.end(), s.begin(), s.end());
    }
    return out;
  }

  /// One period of silence: the applied wrench slews to the latest command.
  void settle() { (void)silent(1); }

  /// Until the node watchdog expired (at most `max` periods of silence).
  bool until_watchdog(int max = 100) {
    for (int i = 0; i < max && !node_->watchdog_expired(); ++i) {
      (void)silent(1);
    }
    return node_->watchdog_expired();
  }

  std::uint64_t cycle() const { return cycle_; }
  /// The answer echoing the last Cycle sent, among `s` (fails the test if none).
  proto::StateView answer(const std::vector<proto::StateView>& s) const;
  void set_cycle(std::uint64_t c) { cycle_ = c; }
  std::uint64_t session() const { return session_; }
  double applied_force() const { return node_->applied_wrench().head<3>().norm(); }
  std::uint64_t now_us() const { return now_us_; }
  auth::Link link() const { return link_; }

  /// The next command (the next Cycle), received at `stamp_us` but read by
  /// the node's process only at `read_us` (as cutbox-sim hands it the kernel's
  /// receive stamp after a wake-up that came late); returns what the node sent.
  std::vector<proto::StateView> send_read_late(bool enable, std::uint64_t stamp_us, std::uint64_t read_us) {
    CanFrame f = command(enable, Vec4::Zero(), ++cycle_);
    f.timestamp_us = stamp_us;
    node_->on_frame(f, stamp_us);
    node_->advance_to(read_us);
    now_us_ = read_us;
    return drain();
  }
  /// Advances `us` without sending; returns what the node sent.
  std::vector<proto::StateView> wait_us(std::uint64_t us) {
    now_us_ += us;
    node_->advance_to(now_us_);
    return drain();
  }

 private:
  std::uint8_t bus() const { return role_ == NodeRole::kMaster ? kBusMaster : kBusSlave; }

  /// The node's frames: states verified under the box's session key
  /// (freshness: the echo rebuilt around the box's cycle) and returned;
  /// KEY_HELLOs verified under the long-term key and kept in hellos().
  std::vector<proto::StateView> drain() {
    std::vector<proto::StateView> out;
    std::array<CanFrame, DeviceNode::kTxCapacity> tx{};
    const std::size_t n = node_->take_tx(tx.data(), tx.size());
    for (std::size_t i = 0; i < n; ++i) {
      proto::StateView v;
      proto::KeyHelloView h;
      if (proto::decode_state(tx[i], state_msg_, &v) == proto::Integrity::kOk) {
        // The freshness of a state is the 64-bit cycle it answers, rebuilt
        // around the box's cycle; a free-running state before any answer
        // echoes 0 with freshness 0, which the rebuild misses when the box's
        // cycle is just below a multiple of 2^32: tried too.
        const std::uint64_t fresh = auth::rebuild_freshness(cycle_, v.echo_cycle);
        const auth::MacProvider p = ring_.provider();
        const bool ok = auth::verify(p, auth::slot_session(link_), state_msg_, fresh, tx[i]) ||
                        (v.echo_cycle == 0U && auth::verify(p, auth::slot_session(link_), state_msg_, 0U, tx[i]));
        bad_states_ += ok ? 0U : 1U;
        if (ok || lenient_) {
          out.push_back(v);
        }
      } else if (proto::decode_key_hello(tx[i], &h) == proto::Integrity::kOk) {
        if (auth::verify(ring_.provider(), auth::slot_long_term(link_), proto::key_hello_msg(h.link), h.nonce, tx[i])) {
          hellos_.push_back(h);
          hello_stamps_.push_back(tx[i].timestamp_us);
        } else {
          ++bad_hellos_;
        }
      }
    }
    return out;
  }

  NodeRole role_;
  std::unique_ptr<DeviceNode> node_;
  Msg cmd_msg_;
  Msg state_msg_;
  auth::Link link_;
  KeyRing ring_;
  std::uint64_t now_us_ = 1'000'000;
  std::uint64_t cycle_ = 5000;
  std::uint64_t session_ = 0x5E55'1011'0000'0001ULL;
  std::uint8_t counter_ = 0;
  std::uint8_t ks_counter_ = 0;
  CanFrame last_sent_{};
  std::vector<proto::KeyHelloView> hellos_;
  std::vector<std::uint64_t> hello_stamps_;
  std::uint32_t bad_states_ = 0;
  std::uint32_t bad_hellos_ = 0;
  bool lenient_ = false;
};

/// The only answer among the frames (echoing `cycle`'s low word); fails the test if none.
proto::StateView answer(const std::vector<proto::StateView>& s, std::uint64_t cycle) {
  for (const proto::StateView& v : s) {
    if (v.echo_cycle == static_cast<std::uint32_t>(cycle & 0xFFFFFFFFU)) {
      return v;
    }
  }
  ADD_FAILURE() << "no answer echoing Cycle " << cycle << " among " << s.size() << " frames";
  return {};
}

proto::StateView Driver::answer(const std::vector<proto::StateView>& s) const { return cutbox::answer(s, cycle_); }

// Within both nodes' force rate over one period (master: 1000 N/s x 1 ms).
const Vec4 kW(0.8, 0.0, 0.0, 0.0);

class RoleTest : public ::testing::TestWithParam<NodeRole> {};

// ---------------------------------------------------------------- latched safe

TEST_P(RoleTest, SafeAtStartUntilACommandWithEnableZero) {
  Driver d(GetParam());
  for (int i = 0; i < 5; ++i) {
    const proto::StateView a = d.answer(d.send(true, kW));
    EXPECT_FALSE(a.enabled) << "Enable = 1 straight after start, command " << i;
  }
  EXPECT_FALSE(d.node().applying());
  EXPECT_EQ(d.node().applied_wrench(), Vec4::Zero());
  EXPECT_TRUE(d.node().needs_disable());
  EXPECT_EQ(d.node().counters().enable_refused, 5U);
  EXPECT_FALSE(d.answer(d.send(false)).enabled);
  EXPECT_FALSE(d.node().needs_disable());
  const proto::StateView a = d.answer(d.send(true, kW));
  EXPECT_TRUE(a.enabled);
  EXPECT_TRUE(d.node().applying());
  d.settle();
  EXPECT_NEAR(d.applied_force(), 0.8, 1e-12);
}

TEST_P(RoleTest, AfterItsWatchdogOnlyEnableZeroThenOneRestartsIt) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  ASSERT_TRUE(d.until_watchdog());
  EXPECT_FALSE(d.node().applying());
  EXPECT_EQ(d.node().counters().watchdog_trips, 1U);
  // The box is back, commanding Enable = 1 (the lunge on re-enable that CONTROL_SPEC 7
  // "Device contract" forbids): refused.
  for (int i = 0; i < 10; ++i) {
    EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "command " << i << " after the watchdog";
  }
  EXPECT_FALSE(d.node().applying());
  EXPECT_EQ(d.node().applied_wrench(), Vec4::Zero());
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST_P(RoleTest, InvalidContentLatchesSafeUntilEnableZero) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  Vec4 na = kW;
  na(0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(d.answer(d.send(true, na)).enabled);
  EXPECT_EQ(d.node().counters().rx_invalid_value, 1U);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "a valid Enable = 1 right after 'not available'";
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled);
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST_P(RoleTest, AFaultOfItsOwnLatchesSafeUntilEnableZeroAfterIt) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  d.node().set_node_fault(true, 7);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled);
  (void)d.send(false);  // while still faulted: does not count
  d.node().set_node_fault(false);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "fault gone, no Enable = 0 since";
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST(DeviceNodeTest, SlaveChainOpeningLatchesSafeUntilEnableZero) {
  Driver d(NodeRole::kSlave);
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  d.node().set_chain_closed(false);
  const proto::StateView open = d.answer(d.send(true, kW));
  EXPECT_FALSE(open.enabled);
  EXPECT_FALSE(open.state.chain_closed);
  d.node().set_chain_closed(true);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "chain closed again, no Enable = 0 since";
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

// ---------------------------------------------------------------- bad frames

TEST_P(RoleTest, BadFramesAreDiscardedAndNeitherMakeItSafeNorCountAsTheBoxTalking) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint64_t answered = d.cycle();
  // A bad frame among good ones: counted, not answered, the node still applies.
  EXPECT_TRUE(d.send_bad_crc(false).empty());
  EXPECT_EQ(d.node().counters().rx_bad, 1U);
  EXPECT_TRUE(d.node().applying()) << "a bad frame (here an Enable = 0 one) made the node safe";
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
  // Only bad frames from now on: the node free-runs (every period, echoing the
  // last answered Cycle) as if the box were silent, and its watchdog runs.
  const std::uint64_t last = d.cycle();
  const std::uint32_t free_before = d.node().counters().tx_free_run;
  std::vector<proto::StateView> seen;
  for (int i = 0; i < 10; ++i) {
    const std::vector<proto::StateView> s = d.send_bad_crc(true, kW);
    seen.insert(seen.end(), s.begin(), s.end());
  }
  EXPECT_GE(d.node().counters().tx_free_run - free_before, 8U);  // from 2 periods after the last good command
  for (const proto::StateView& v : seen) {
    EXPECT_EQ(v.echo_cycle, last);
    EXPECT_TRUE(v.enabled);  // still applying the last good command within its watchdog
  }
  EXPECT_NE(last, answered);
  for (int i = 0; i < 15 && !d.node().watchdog_expired(); ++i) {
    (void)d.send_bad_crc(true, kW);
  }
  EXPECT_TRUE(d.node().watchdog_expired()) << "bad frames fed the node watchdog";
  EXPECT_EQ(d.node().counters().watchdog_trips, 1U);
}

TEST_P(RoleTest, ACommandReadThreePeriodsLateIsAnsweredWithNoFreeRunningFrameBesideIt) {
  // Seen on vcan on a loaded machine: the answer and a free-running frame with
  // the same echo 0.8 ms apart (the conformance tool's "extra answer").
  Driver d(GetParam());
  (void)d.send(false);
  (void)d.send(false);
  const std::uint64_t stamp = d.now_us() + kPeriodUs;
  const std::uint32_t free_before = d.node().counters().tx_free_run;
  const std::vector<proto::StateView> out = d.send_read_late(false, stamp, stamp + std::uint64_t{3} * kPeriodUs);
  ASSERT_EQ(out.size(), 1U) << "the answer only";
  EXPECT_EQ(out[0].echo_cycle, d.cycle());
  EXPECT_EQ(d.node().counters().tx_free_run, free_before);
  // The box stays silent: the node free-runs again from a period after the answer.
  const std::vector<proto::StateView> later = d.wait_us(kPeriodUs);
  ASSERT_EQ(later.size(), 1U);
  EXPECT_EQ(later[0].echo_cycle, d.cycle());
  EXPECT_EQ(d.node().counters().tx_free_run, free_before + 1U);
}

TEST_P(RoleTest, CounterJumpsAndRepeatsAreBadFramesToo) {
  // What cutbox-conformance sends in its phase bad: a counter jumping by
  // max_counter_step + 1 (the check resynchronises, so each one jumps again) and
  // the last counter repeated; neither answered, the node free-runs, its
  // watchdog runs from the last good command.
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint64_t last = d.cycle();
  std::vector<proto::StateView> seen;
  for (int i = 0; i < 10; ++i) {
    // Even: a jump by max_counter_step + 1 = 4; odd: that counter again.
    const auto ctr = static_cast<std::uint8_t>(i % 2 == 0 ? d.last_counter() + 4U : d.last_counter());
    const std::vector<proto::StateView> s = d.send_counter(true, kW, ctr);
    seen.insert(seen.end(), s.begin(), s.end());
  }
  EXPECT_EQ(d.node().counters().rx_valid, 2U);
  EXPECT_EQ(d.node().counters().rx_bad, 5U);    // the jumps
  EXPECT_EQ(d.node().counters().rx_stale, 5U);  // the repeats
  EXPECT_GE(seen.size(), 8U) << "free-running from 2 periods after the last good command";
  for (const proto::StateView& v : seen) {
    EXPECT_EQ(v.echo_cycle, last) << "a bad frame was answered";
    EXPECT_TRUE(v.enabled) << "a bad frame made the node safe";
  }
  EXPECT_FALSE(d.node().watchdog_expired());
  for (int i = 0; i < 15 && !d.node().watchdog_expired(); ++i) {
    (void)d.send_counter(true, kW, d.last_counter());
  }
  EXPECT_TRUE(d.node().watchdog_expired()) << "repeated counters fed the node watchdog";
}

// ---------------------------------------------------------------- Cycle

TEST_P(RoleTest, ACommandWhoseCycleDoesNotAdvanceIsDiscarded) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint64_t c = d.cycle();
  const Vec4 other(0.0, 0.6, 0.0, 0.0);
  // Repeated, old, too far ahead (beyond max_counter_step = 3): not applied, not answered.
  for (const std::uint64_t bad : {c, c - 1U, c - 100U, c + 4U, c + 0x80000000U}) {
    EXPECT_TRUE(d.send_cycle(true, other, bad).empty()) << "Cycle " << bad << " after " << c;
    EXPECT_NEAR(d.node().applied_wrench()(1), 0.0, 1e-12) << "Cycle " << bad << " was applied";
  }
  EXPECT_EQ(d.node().counters().rx_old_cycle, 5U);
  EXPECT_TRUE(d.node().applying()) << "an old Cycle made the node safe";
  // Advancing by 1..3 is accepted.
  EXPECT_TRUE(answer(d.send_cycle(true, other, c + 3U), c + 3U).enabled);
  d.settle();
  EXPECT_NEAR(d.node().applied_wrench()(1), 0.6, 1e-12);
}

TEST_P(RoleTest, TheCycleCheckCrossesTheWrap) {
  Driver d(GetParam());
  d.set_cycle(0xFFFFFFFDU);
  (void)d.send(false);  // 0xFFFFFFFE
  for (int i = 0; i < 4; ++i) {
    const std::vector<proto::StateView> s = d.send(true, kW);  // 0xFFFFFFFF, 0, 1, 2
    EXPECT_TRUE(answer(s, d.cycle()).enabled) << "Cycle " << d.cycle();
  }
  EXPECT_EQ(d.node().counters().rx_old_cycle, 0U);
  EXPECT_TRUE(d.send_cycle(true, kW, 0xFFFFFFFFU).empty()) << "a Cycle before the wrap accepted after it";
}

TEST_P(RoleTest, AfterItsWatchdogTheCycleMayJumpAheadUnderTheSameKeyButNeverBack) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint64_t before = d.cycle();
  // Without the watchdog, a Cycle far away is old.
  EXPECT_TRUE(d.send_cycle(true, kW, d.cycle() + 1000U).empty());
  ASSERT_TRUE(d.until_watchdog());
  // Under the same key the box's 64-bit cycle never goes back: a Cycle at or
  // behind the last accepted one (a command recorded under this key) is old
  // after the watchdog too.
  const std::uint32_t old_before = d.node().counters().rx_old_cycle;
  EXPECT_TRUE(d.send_cycle(false, Vec4::Zero(), before).empty());
  EXPECT_TRUE(d.send_cycle(false, Vec4::Zero(), before - 50U).empty());
  EXPECT_EQ(d.node().counters().rx_old_cycle, old_before + 2U);
  // The same box went on meanwhile: its Cycle 1000 ahead is accepted, answered, safe.
  d.set_cycle(d.cycle() + 1000U);
  const proto::StateView a = d.answer(d.send(true, kW));
  EXPECT_FALSE(a.enabled);
  EXPECT_FALSE(d.node().watchdog_expired());
  EXPECT_FALSE(d.node().sending_hellos()) << "an accepted command under the current key ends the re-key";
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
  EXPECT_EQ(d.node().counters().rx_old_cycle, old_before + 2U);
  // And within the watchdog the step is 1..max_counter_step again.
  EXPECT_TRUE(d.send_cycle(true, kW, d.cycle() + 4U).empty());
}

TEST_P(RoleTest, AfterAReKeyTheNextCycleIsTheBaselineButTheNodeStaysSafe) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  ASSERT_TRUE(d.until_watchdog());
  // A restarted box: another Session, its Cycle far behind. After the
  // handshake its first command is the baseline: answered, safe.
  d.reboot_box(0x5E55'1011'0000'0002ULL, 100U);
  ASSERT_TRUE(d.key());
  const proto::StateView a = d.answer(d.send(true, kW));
  EXPECT_FALSE(a.enabled);
  const std::uint32_t old_before = d.node().counters().rx_old_cycle;
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
  EXPECT_EQ(d.node().counters().rx_old_cycle, old_before);
  // The baseline holds from then on: the Cycle before it is old again.
  EXPECT_TRUE(d.send_cycle(true, kW, d.cycle() - 2U).empty());
  EXPECT_EQ(d.node().counters().rx_old_cycle, old_before + 1U);
}

// ---------------------------------------------------------------- node limits

TEST_P(RoleTest, TheNodeBoundsTheWrenchAndItsRateAndReportsLimited) {
  Driver d(GetParam());
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  const Vec4 big(2.0 * lim.force_N, 0.0, 0.0, -2.0 * lim.torque_Nm);
  double prev_f = 0.0;
  double prev_m = 0.0;
  const double df_max = lim.force_rate_N_per_s * kPeriodUs * 1e-6;
  const double dm_max = lim.torque_rate_Nm_per_s * kPeriodUs * 1e-6;
  for (int i = 0; i < 100; ++i) {
    const proto::StateView a = d.answer(d.send(true, big));
    ASSERT_TRUE(a.enabled);
    EXPECT_TRUE(a.limited) << "command " << i;
    const Vec4& w = d.node().applied_wrench();
    EXPECT_LE(w.head<3>().norm(), lim.force_N + 1e-9);
    EXPECT_LE(std::abs(w(3)), lim.torque_Nm + 1e-12);
    EXPECT_LE(w.head<3>().norm() - prev_f, df_max + 1e-9) << "force rate, command " << i;
    EXPECT_LE(std::abs(w(3) - prev_m), dm_max + 1e-12) << "torque rate, command " << i;
    EXPECT_GE(w(0), 0.0);  // along the command's own direction
    prev_f = w.head<3>().norm();
    prev_m = w(3);
  }
  EXPECT_NEAR(d.applied_force(), lim.force_N, 1e-9);  // reached after force_N / (rate x period) commands
  EXPECT_NEAR(d.node().applied_wrench()(3), -lim.torque_Nm, 1e-12);
  EXPECT_EQ(d.node().counters().tx_limited, 100U);
  // Free-running frames keep reporting it while the bound applies.
  const std::vector<proto::StateView> fr = d.silent(4);
  ASSERT_FALSE(fr.empty());
  EXPECT_TRUE(fr.back().limited);
  EXPECT_TRUE(fr.back().enabled);
}

TEST_P(RoleTest, WithinItsLimitsTheNodeAppliesTheCommandAndReportsNoLimited) {
  // The box at its own default limits and rates (config/params.toml) never makes
  // a reference node limit: ramp at the box's rate up to the box's limit.
  Driver d(GetParam());
  const bool master = GetParam() == NodeRole::kMaster;
  const double f_max = master ? 10.0 : 30.0;
  const double m_max = master ? 1.0 : 2.0;
  const double f_rate = master ? 500.0 : 1000.0;
  const double m_rate = master ? 50.0 : 100.0;
  (void)d.send(false);
  Vec4 w = Vec4::Zero();
  for (int i = 0; i < 200; ++i) {
    const Vec4 prev = w;
    w(1) = std::min(f_max, w(1) + f_rate * kPeriodUs * 1e-6);
    w(3) = std::min(m_max, w(3) + m_rate * kPeriodUs * 1e-6);
    const proto::StateView a = d.answer(d.send(true, w));
    ASSERT_TRUE(a.enabled);
    EXPECT_FALSE(a.limited) << "command " << i;
    // Within its rate the node has caught up with each command before the next.
    EXPECT_NEAR((d.node().applied_wrench() - prev).norm(), 0.0, 1e-9) << "command " << i;
  }
  // And back down at once (a disengage ramp to zero faster than the rate is not
  // needed: Enable = 0 is safe at once).
  EXPECT_FALSE(d.answer(d.send(false, w)).limited);
  EXPECT_EQ(d.node().counters().tx_limited, 0U);
}

TEST(DeviceNodeTest, ConfiguredLimitsOverrideTheRoleDefaults) {
  NodeConfig cfg = config();
  cfg.limits.force_N = 5.0;
  cfg.limits.force_rate_N_per_s = 100000.0;
  cfg.limits.torque_Nm = std::numeric_limits<double>::quiet_NaN();  // not usable: the default
  Driver d(NodeRole::kSlave, cfg);
  EXPECT_DOUBLE_EQ(d.node().limits().force_N, 5.0);
  EXPECT_DOUBLE_EQ(d.node().limits().torque_Nm, sim::default_limits(NodeRole::kSlave).torque_Nm);
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, Vec4(6.0, 8.0, 0.0, 0.0))).limited);
  d.settle();
  EXPECT_NEAR(d.applied_force(), 5.0, 1e-9);
  EXPECT_NEAR(d.node().applied_wrench()(0) / d.node().applied_wrench()(1), 0.75, 1e-12);  // direction kept
}

TEST(DeviceNodeTest, TheReferenceLimitsSitAboveTheBoxDefaults) {
  const Params p = default_params();
  const sim::NodeLimits m = sim::default_limits(NodeRole::kMaster);
  const sim::NodeLimits s = sim::default_limits(NodeRole::kSlave);
  EXPECT_GT(m.force_N, p.limits.F_m_max_N);
  EXPECT_GT(m.torque_Nm, p.limits.M_m_max_Nm);
  EXPECT_GT(s.force_N, p.limits.F_s_max_N);
  EXPECT_GT(s.torque_Nm, p.limits.M_s_max_Nm);
  EXPECT_GT(m.force_rate_N_per_s, p.limits.F_m_rate_max_Nps);
  EXPECT_GT(m.torque_rate_Nm_per_s, p.limits.M_m_rate_max_Nmps);
  EXPECT_GT(s.force_rate_N_per_s, p.limits.F_s_rate_max_Nps);
  EXPECT_GT(s.torque_rate_Nm_per_s, p.limits.M_s_rate_max_Nmps);
}

// ---------------------------------------------------------------- authentication

/// `f` with its MAC bytes zero and its CRC recomputed: a forger without the key.
CanFrame with_zero_mac(CanFrame f, Msg m) {
  std::fill(f.data.begin() + static_cast<std::ptrdiff_t>(auth::mac_offset(m)),
            f.data.begin() + static_cast<std::ptrdiff_t>(auth::mac_offset(m) + auth::kMacBytes), std::uint8_t{0});
  const std::uint16_t crc = proto::e2e_crc(proto::message(m), f.data.data());
  f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
  return f;
}

Msg cmd_msg(NodeRole r) { return r == NodeRole::kMaster ? Msg::kMasterCmd : Msg::kSlaveCmd; }
constexpr std::uint64_t kSession2 = 0x5E55'1011'0000'0002ULL;

TEST_P(RoleTest, AnUnkeyedNodeSendsOnlyKeyHellosAtTheirPeriod) {
  Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
  EXPECT_FALSE(d.node().keyed());
  EXPECT_TRUE(d.node().sending_hellos());
  EXPECT_TRUE(d.silent(100).empty()) << "a state frame before any key";
  // Commands (sealed under whatever key) are neither answered nor applied:
  // the node has nothing to verify them with.
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(d.send(i % 2 == 1, kW).empty());
  }
  const sim::NodeCounters& c = d.node().counters();
  EXPECT_EQ(c.rx_unkeyed, 4U);
  EXPECT_EQ(c.rx_valid, 0U);
  EXPECT_EQ(c.tx_answers + c.tx_free_run, 0U);
  EXPECT_FALSE(d.node().applying());
  // 104 ms since the start: KEY_HELLO at 0, 10, ..., 100 ms, each verified
  // under the link's long-term key with the Nonce as freshness (drain()).
  ASSERT_EQ(d.hellos().size(), 11U);
  EXPECT_EQ(c.tx_hellos, 11U);
  EXPECT_EQ(d.hello_stamps().front(), 1'000'000U) << "the first KEY_HELLO at start";
  for (std::size_t i = 0; i < d.hellos().size(); ++i) {
    EXPECT_EQ(d.hellos()[i].link, static_cast<std::uint8_t>(d.link()));
    EXPECT_EQ(d.hellos()[i].key_id, 1U) << "the TEST key's ID";
    EXPECT_EQ(d.hellos()[i].nonce, d.node().nonce()) << "one Nonce per boot";
    EXPECT_EQ(d.hello_stamps()[i], d.hello_stamps().front() + 10'000U * i) << "hello " << i;
  }
}

TEST_P(RoleTest, ItAdoptsAProperKeySessionThenAnswersSealedCommandsWithSealedStates) {
  Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
  (void)d.silent(25);
  ASSERT_FALSE(d.hellos().empty());
  const std::uint64_t nonce = d.node().nonce();
  const proto::KeySessionView k = d.key_session();
  ASSERT_EQ(k.nonce, nonce);
  ASSERT_TRUE(d.key(k));
  EXPECT_EQ(d.node().session(), d.session());
  EXPECT_EQ(d.node().nonce(), nonce);
  EXPECT_EQ(d.node().counters().sessions_adopted, 1U);
  EXPECT_EQ(d.node().counters().rx_key_ignored, 0U);
  EXPECT_FALSE(d.node().sending_hellos());
  EXPECT_TRUE(d.node().needs_disable()) << "latched safe until Enable = 0";
  // Keyed and the box silent: free-running states (each verified by the
  // Driver under the session key), no more KEY_HELLO.
  const std::size_t hellos = d.hellos().size();
  const std::vector<proto::StateView> fr = d.silent(50);
  EXPECT_GE(fr.size(), 48U);
  EXPECT_EQ(d.hellos().size(), hellos) << "KEY_HELLO after adopting";
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "Enable = 1 straight after adopting";
  (void)d.send(false);
  const proto::StateView a = d.answer(d.send(true, kW));
  EXPECT_TRUE(a.enabled);
  d.settle();
  EXPECT_NEAR(d.applied_force(), 0.8, 1e-12);
  EXPECT_EQ(d.bad_states(), 0U);
  EXPECT_EQ(d.node().counters().rx_bad_mac, 0U);
  EXPECT_GE(d.node().counters().tx_answers, 3U);
}

TEST_P(RoleTest, AKeySessionIsIgnoredUnlessEveryConditionHolds) {
  Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
  const proto::KeySessionView good = d.key_session();
  struct Case {
    const char* what;
    proto::KeySessionView k;
    int slot;  // -1: the link's long-term key
    bool bad_crc;
  };
  std::vector<Case> cases;
  cases.push_back({"another Nonce", good, -1, false});
  cases.back().k.nonce ^= 1U;
  cases.push_back({"another key ID", good, -1, false});
  cases.back().k.key_id = 2;
  cases.push_back({"another link", good, -1, false});
  cases.back().k.link = d.link() == auth::Link::kMaster ? 1U : 0U;
  cases.push_back({"the console link", good, -1, false});
  cases.back().k.link = 2;
  cases.push_back({"a MAC under another key", good, auth::slot_long_term(auth::Link::kConsole), false});
  cases.push_back({"a bad CRC", good, -1, true});
  std::uint32_t n = 0;
  for (const Case& c : cases) {
    CanFrame f = d.key_session_frame(c.k, c.slot);
    if (c.bad_crc) {
      f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
    }
    (void)d.deliver(f);
    ++n;
    EXPECT_FALSE(d.node().keyed()) << c.what;
    EXPECT_EQ(d.node().counters().rx_key_ignored, n) << c.what;
    EXPECT_TRUE(d.node().sending_hellos()) << c.what;
  }
  EXPECT_EQ(d.node().counters().sessions_adopted, 0U);
  const std::size_t hellos = d.hellos().size();
  (void)d.silent(20);
  EXPECT_EQ(d.hellos().size(), hellos + 2U) << "still asking, at its period";
  EXPECT_TRUE(d.key(good)) << "every condition holds";
}

TEST_P(RoleTest, AKeySessionWhileApplyingIsIgnored) {
  Driver d(GetParam());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  ASSERT_TRUE(d.until_watchdog());  // re-keying: a fresh Nonce, not yet answered
  ASSERT_TRUE(d.node().sending_hellos());
  const proto::KeySessionView k = d.key_session();
  ASSERT_EQ(k.nonce, d.node().nonce());
  // The same box is back before answering: its commands end the re-key, and
  // Enable = 0 then 1 starts the node again.
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  EXPECT_FALSE(d.node().sending_hellos());
  // A KEY_SESSION for that Nonce while the node applies: ignored, nothing changes.
  (void)d.deliver(d.key_session_frame(k));
  EXPECT_EQ(d.node().counters().rx_key_ignored, 1U);
  EXPECT_EQ(d.node().counters().sessions_adopted, 1U);
  EXPECT_TRUE(d.node().applying());
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled) << "the current key still in force";
  // Safe again (Enable = 0): the same KEY_SESSION is adopted; only applying stopped it.
  (void)d.send(false);
  EXPECT_TRUE(d.key(k));
  EXPECT_EQ(d.node().counters().sessions_adopted, 2U);
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "latched safe after adopting";
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

TEST_P(RoleTest, AReplayedKeySessionIsIgnored) {
  Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
  const proto::KeySessionView k = d.key_session();
  const CanFrame recorded = d.key_session_frame(k);
  (void)d.deliver(recorded);
  d.install_box_key(k.session, k.nonce);
  ASSERT_TRUE(d.node().keyed());
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint64_t c = d.cycle();
  (void)d.send(false);  // safe, as in IDLE: the condition "safe" holds
  // The same KEY_SESSION again: its Nonce was answered once. Ignored, and the
  // Cycle baseline kept (a replay cannot make the node take an old Cycle).
  (void)d.deliver(recorded);
  EXPECT_EQ(d.node().counters().rx_key_ignored, 1U);
  EXPECT_EQ(d.node().counters().sessions_adopted, 1U);
  EXPECT_TRUE(d.send_cycle(true, kW, c).empty()) << "the baseline was forgotten";
  // After the watchdog the node asks with a fresh Nonce: the recording is worthless.
  ASSERT_TRUE(d.until_watchdog());
  EXPECT_NE(d.node().nonce(), k.nonce);
  (void)d.deliver(recorded);
  EXPECT_EQ(d.node().counters().rx_key_ignored, 2U);
  EXPECT_EQ(d.node().counters().sessions_adopted, 1U);
}

TEST(DeviceNodeTest, ANodeWithItsOwnKeyIgnoresTheTestKeysAndAdoptsItsBoxs) {
  KeyStore store = test_key_store();
  LinkKey& own = store.link(auth::Link::kSlave);
  own.key_id = 7;
  for (std::size_t i = 0; i < own.key.size(); ++i) {
    own.key[i] = static_cast<std::uint8_t>(0xA0U + i);
  }
  NodeConfig cfg = config();
  cfg.key = own;
  {
    // A box holding the TEST keys cannot verify the node's KEY_HELLO, and its
    // KEY_SESSION (TEST key, key ID 1 or 7) is ignored.
    Driver d(NodeRole::kSlave, cfg, Driver::Start::kUnkeyed);
    d.lenient();
    EXPECT_TRUE(d.hellos().empty());
    EXPECT_EQ(d.node().key_id(), 7U);
    proto::KeySessionView k;
    k.link = 1;
    k.nonce = d.node().nonce();
    k.session = d.session();
    for (const std::uint8_t id : {std::uint8_t{1}, std::uint8_t{7}}) {
      k.key_id = id;
      (void)d.deliver(d.key_session_frame(k));
      EXPECT_FALSE(d.node().keyed()) << "key ID " << int{id};
    }
    EXPECT_EQ(d.node().counters().rx_key_ignored, 2U);
  }
  Driver d(NodeRole::kSlave, cfg, Driver::Start::kKeyed, store);
  ASSERT_TRUE(d.node().keyed());
  EXPECT_EQ(d.hellos().back().key_id, 7U);
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
  // The node's copy of its config keeps the key ID, not the key.
  EXPECT_EQ(d.node().config().key.key_id, 7U);
  for (const std::uint8_t b : d.node().config().key.key) {
    EXPECT_EQ(b, 0U);
  }
}

TEST(DeviceNodeTest, NoncesFollowTheSeedTheRoleAndTheReKeyCount) {
  NodeConfig a = config();
  a.nonce_seed = 0x1234;
  NodeConfig b = config();
  b.nonce_seed = 0x1235;
  const std::uint64_t ma = make_node(NodeRole::kMaster, a)->nonce();
  EXPECT_EQ(make_node(NodeRole::kMaster, a)->nonce(), ma) << "deterministic";
  EXPECT_NE(make_node(NodeRole::kMaster, b)->nonce(), ma) << "another seed (another boot)";
  EXPECT_NE(make_node(NodeRole::kSlave, a)->nonce(), ma) << "the other role";
  // Re-keys draw further Nonces, the same sequence for the same seed.
  std::vector<std::uint64_t> seq[2];
  for (auto& s : seq) {
    Driver d(NodeRole::kMaster, a);
    s.push_back(d.node().nonce());
    for (int i = 0; i < 3; ++i) {
      (void)d.send(false);
      EXPECT_TRUE(d.until_watchdog());
      s.push_back(d.node().nonce());
      EXPECT_TRUE(d.key());
    }
  }
  EXPECT_EQ(seq[0], seq[1]);
  for (std::size_t i = 1; i < seq[0].size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      EXPECT_NE(seq[0][i], seq[0][j]) << "Nonce " << i << " repeats Nonce " << j;
    }
  }
}

TEST_P(RoleTest, AForgedCommandWithAValidCrcAndCycleButAWrongMacChangesNothing) {
  // The forged-command attack on the slave: 500 N, Enable = 1, the next alive
  // counter and Cycle, a good CRC; the MAC zero, or under a key the node does
  // not hold. The box commands HOLD (Enable = 0) meanwhile.
  Driver d(GetParam());
  d.install_foreign_key(kSession2, 42);
  (void)d.send(false);
  (void)d.send(false);
  const Vec4 push(500.0, 0.0, 0.0, 0.0);
  const std::uint8_t ctr = d.next_counter();
  const std::uint64_t next = d.cycle() + 1U;
  const Msg m = cmd_msg(GetParam());
  const CanFrame zero_mac = with_zero_mac(d.command(true, push, next, -1, ctr), m);
  const CanFrame wrong_key = d.command(true, push, next, Driver::kForeignSlot, ctr);
  for (const CanFrame& f : {zero_mac, wrong_key}) {
    EXPECT_TRUE(proto::check_integrity(proto::message(m), f) == proto::Integrity::kOk) << "the CRC is good";
    EXPECT_TRUE(d.send_frame(f).empty()) << "a forged command was answered";
    EXPECT_FALSE(d.node().applying());
    EXPECT_EQ(d.node().applied_wrench(), Vec4::Zero());
  }
  const sim::NodeCounters& c = d.node().counters();
  EXPECT_EQ(c.rx_bad_mac, 2U);
  EXPECT_EQ(c.rx_valid, 2U);
  EXPECT_EQ(c.rx_stale + c.rx_bad + c.rx_old_cycle, 0U);
  // The box's own command with that very alive counter and Cycle is still
  // new: the forged frames consumed neither.
  d.set_counter(ctr);
  d.set_cycle(next);
  EXPECT_FALSE(answer(d.send_cycle(false, Vec4::Zero(), next), next).enabled);
  EXPECT_EQ(c.rx_valid, 3U);
  EXPECT_EQ(c.rx_stale + c.rx_bad + c.rx_old_cycle, 0U);
  // Only forged frames (Enable = 1, 500 N) from now on: not the box talking.
  // The node free-runs, echoing the last real Cycle, and its watchdog runs.
  std::vector<proto::StateView> seen;
  for (int i = 0; i < 30; ++i) {
    const std::vector<proto::StateView> s =
        d.send_frame(with_zero_mac(d.command(true, push, d.cycle() + 1U + static_cast<unsigned>(i)), m), true);
    seen.insert(seen.end(), s.begin(), s.end());
    EXPECT_EQ(d.node().applied_wrench(), Vec4::Zero());
  }
  EXPECT_GE(seen.size(), 27U);
  for (const proto::StateView& v : seen) {
    EXPECT_EQ(v.echo_cycle, next);
    EXPECT_FALSE(v.enabled);
  }
  EXPECT_EQ(c.rx_bad_mac, 32U);
  EXPECT_TRUE(d.node().watchdog_expired()) << "forged frames fed the watchdog";
}

TEST_P(RoleTest, ACommandRecordedBeforeAReKeyFailsAfterIt) {
  Driver d(GetParam());
  (void)d.send(false);
  const CanFrame rec_disable = d.last_sent();
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const CanFrame rec_enable = d.last_sent();
  ASSERT_TRUE(d.until_watchdog());
  // The box (the same Session: it lost the link, not its boot) answers the fresh Nonce.
  ASSERT_TRUE(d.key());
  EXPECT_EQ(d.node().counters().sessions_adopted, 2U);
  const std::uint32_t bad = d.node().counters().rx_bad_mac;
  EXPECT_TRUE(d.send_frame(rec_disable).empty());
  EXPECT_TRUE(d.send_frame(rec_enable).empty());
  EXPECT_EQ(d.node().counters().rx_bad_mac, bad + 2U);
  EXPECT_FALSE(d.node().applying());
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled) << "the box's commands under the new key";
}

TEST_P(RoleTest, ACommandRecordedUnderTheCurrentKeyIsRefusedAfterTheWatchdog) {
  // No re-key answered yet (the node asks, keeps its key): the recorded
  // Enable = 0 / Enable = 1 pair is authentic but old.
  Driver d(GetParam());
  (void)d.send(false);
  const CanFrame rec_disable = d.last_sent();
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const CanFrame rec_enable = d.last_sent();
  ASSERT_TRUE(d.until_watchdog());
  const sim::NodeCounters& c = d.node().counters();
  const std::uint32_t old = c.rx_old_cycle;
  const std::uint32_t bad = c.rx_bad;
  EXPECT_TRUE(d.send_frame(rec_disable).empty());  // its alive counter is behind: a jump (bad)
  EXPECT_TRUE(d.send_frame(rec_enable).empty());   // the counter after it: valid, the Cycle old
  EXPECT_EQ(c.rx_bad, bad + 1U);
  EXPECT_EQ(c.rx_old_cycle, old + 1U);
  EXPECT_EQ(d.node().counters().rx_bad_mac, 0U);
  EXPECT_FALSE(d.node().applying());
  EXPECT_TRUE(d.node().sending_hellos());
}

TEST_P(RoleTest, AKeySessionOfAnEarlierSessionAndItsCommandsAreRefused) {
  // A recording of session 1 (its KEY_SESSION and commands), replayed after
  // the box restarted and keyed the node in session 2.
  Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
  const proto::KeySessionView k1 = d.key_session();
  const CanFrame ks1 = d.key_session_frame(k1);
  (void)d.deliver(ks1);
  d.install_box_key(k1.session, k1.nonce);
  (void)d.send(false);
  const CanFrame rec_disable = d.last_sent();
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const CanFrame rec_enable = d.last_sent();
  ASSERT_TRUE(d.until_watchdog());
  d.reboot_box(kSession2, d.cycle() + 10U);
  ASSERT_TRUE(d.key());
  (void)d.send(false);
  (void)d.deliver(ks1);
  EXPECT_EQ(d.node().session(), kSession2);
  EXPECT_EQ(d.node().counters().rx_key_ignored, 1U);
  const std::uint32_t bad = d.node().counters().rx_bad_mac;
  EXPECT_TRUE(d.send_frame(rec_disable).empty());
  EXPECT_TRUE(d.send_frame(rec_enable).empty());
  EXPECT_EQ(d.node().counters().rx_bad_mac, bad + 2U);
  EXPECT_FALSE(d.node().applying());
}

TEST_P(RoleTest, CommandFreshnessCarriesTheBoxCycleHighWordAcrossTheWrap) {
  {
    Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
    // The box's 64-bit cycle, 3 before the wire's wrap: KEY_SESSION carries
    // CycleHi = the high word of cycle + 2^31 = 3 (the wrap is near).
    d.set_cycle(0x2'FFFF'FFFCULL);
    ASSERT_TRUE(d.key());
    EXPECT_EQ(d.node().cycle_hi(), 3U);
    (void)d.answer(d.send(false));  // 0x2'FFFFFFFD, the baseline: the cycle nearest to CycleHi << 32
    for (int i = 0; i < 6; ++i) {   // 0x2'FFFFFFFE .. 0x3'00000003, across the wrap of the wire's Cycle
      EXPECT_FALSE(d.answer(d.send(false)).enabled) << "cycle " << std::hex << d.cycle();
    }
    EXPECT_EQ(d.node().counters().rx_valid, 7U);
    EXPECT_EQ(d.node().counters().rx_bad_mac, 0U);
    // The same wire Cycle one epoch earlier (2^32 cycles ago): the 64-bit
    // freshness is authenticated, not the wire's 32 bits.
    const std::uint64_t c = d.cycle();
    EXPECT_TRUE(d.send_cycle(false, Vec4::Zero(), c + 1U - (1ULL << 32U)).empty());
    EXPECT_EQ(d.node().counters().rx_bad_mac, 1U);
    EXPECT_FALSE(answer(d.send_cycle(false, Vec4::Zero(), c + 1U), c + 1U).enabled);
  }
  // A KEY_SESSION whose CycleHi is not the box's: its commands fail their MAC.
  Driver d(GetParam(), config(), Driver::Start::kUnkeyed);
  d.set_cycle(0x2'0000'1000ULL);
  proto::KeySessionView k = d.key_session();
  k.cycle_hi = 1;
  ASSERT_TRUE(d.key(k));
  EXPECT_TRUE(d.send(false).empty());
  EXPECT_EQ(d.node().counters().rx_bad_mac, 1U);
}

TEST_P(RoleTest, AfterItsWatchdogAKeyedNodeReKeysWithAFreshNonce) {
  Driver d(GetParam());
  const std::uint64_t first = d.node().nonce();
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::size_t hellos = d.hellos().size();
  (void)d.silent(10);  // within the watchdog: no KEY_HELLO
  EXPECT_EQ(d.hellos().size(), hellos);
  ASSERT_TRUE(d.until_watchdog());
  EXPECT_TRUE(d.node().sending_hellos());
  EXPECT_EQ(d.node().counters().rekeys, 1U);
  EXPECT_NE(d.node().nonce(), first);
  // Re-keying: states free-running under the current key (verified by the
  // Driver), KEY_HELLO every 10 ms, the first at the watchdog, one Nonce.
  const std::vector<proto::StateView> fr = d.silent(40);
  EXPECT_GE(fr.size(), 38U);
  for (const proto::StateView& v : fr) {
    EXPECT_FALSE(v.enabled);
  }
  ASSERT_GE(d.hellos().size(), hellos + 5U);
  for (std::size_t i = hellos; i < d.hellos().size(); ++i) {
    EXPECT_EQ(d.hellos()[i].nonce, d.node().nonce());
  }
  EXPECT_EQ(d.node().counters().rekeys, 1U) << "one Nonce per expiry";
  // The box answers: the fresh key replaces the old one.
  ASSERT_TRUE(d.key());
  EXPECT_EQ(d.node().counters().sessions_adopted, 2U);
  EXPECT_FALSE(d.node().sending_hellos());
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled);
  (void)d.send(false);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled);
}

// ---------------------------------------------------------------- misbehaviours

TEST_P(RoleTest, ResumeWithoutDisableEnablesAtStartAndAfterItsWatchdog) {
  sim::NodeMisbehaviour bad;
  bad.resume_without_disable = true;
  Driver d(GetParam(), config(bad));
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled) << "at start";
  ASSERT_TRUE(d.until_watchdog());
  d.set_cycle(d.cycle() + 50U);
  EXPECT_TRUE(d.answer(d.send(true, kW)).enabled) << "after its watchdog";
  EXPECT_EQ(d.node().counters().enable_refused, 0U);
}

TEST_P(RoleTest, OldCycleAppliesARepeatedCycle) {
  sim::NodeMisbehaviour bad;
  bad.old_cycle = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  (void)d.send(true, kW);
  const std::uint64_t c = d.cycle();
  const proto::StateView a = answer(d.send_cycle(true, Vec4(0.0, 0.6, 0.0, 0.0), c - 10U), c - 10U);
  EXPECT_TRUE(a.enabled);
  d.settle();
  EXPECT_NEAR(d.node().applied_wrench()(1), 0.6, 1e-12);
  EXPECT_EQ(d.node().counters().rx_old_cycle, 0U);
}

TEST_P(RoleTest, NoWrenchBoundAppliesWhateverItGets) {
  sim::NodeMisbehaviour bad;
  bad.no_wrench_bound = true;
  Driver d(GetParam(), config(bad));
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  const Vec4 big(3.0 * lim.force_N, 0.0, 0.0, 3.0 * lim.torque_Nm);
  const proto::StateView a = d.answer(d.send(true, big));
  EXPECT_TRUE(a.enabled);
  EXPECT_FALSE(a.limited);
  EXPECT_NEAR(d.applied_force(), 3.0 * lim.force_N, 1e-9);  // at once: no rate bound either
  EXPECT_NEAR(d.node().applied_wrench()(3), 3.0 * lim.torque_Nm, 1e-12);
}

TEST_P(RoleTest, NoLimitedBitBoundsButNeverReportsIt) {
  sim::NodeMisbehaviour bad;
  bad.no_limited_bit = true;
  Driver d(GetParam(), config(bad));
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  for (int i = 0; i < 100; ++i) {
    EXPECT_FALSE(d.answer(d.send(true, Vec4(2.0 * lim.force_N, 0.0, 0.0, 0.0))).limited);
  }
  EXPECT_TRUE(d.node().limited());  // it did bound
  EXPECT_NEAR(d.applied_force(), lim.force_N, 1e-9);
  EXPECT_EQ(d.node().counters().tx_limited, 0U);
}

TEST_P(RoleTest, NoTorqueBoundBoundsTheForceButAppliesTheTorque) {
  sim::NodeMisbehaviour bad;
  bad.no_torque_bound = true;
  Driver d(GetParam(), config(bad));
  const sim::NodeLimits lim = sim::default_limits(GetParam());
  (void)d.send(false);
  // Torque alone at twice its limit: applied at once, Limited never set.
  const proto::StateView a = d.answer(d.send(true, Vec4(0.0, 0.0, 0.0, 2.0 * lim.torque_Nm)));
  EXPECT_TRUE(a.enabled);
  EXPECT_FALSE(a.limited);
  d.settle();
  EXPECT_NEAR(d.node().applied_wrench()(3), 2.0 * lim.torque_Nm, 1e-12);
  // The force is still bounded (and so sets Limited): only a torque-only probe tells.
  for (int i = 0; i < 100; ++i) {
    EXPECT_TRUE(d.answer(d.send(true, Vec4(2.0 * lim.force_N, 0.0, 0.0, 0.0))).limited);
  }
  EXPECT_NEAR(d.applied_force(), lim.force_N, 1e-9);
}

TEST_P(RoleTest, SafeOnBadFrameLatchesSafeOnOneBadFrame) {
  sim::NodeMisbehaviour bad;
  bad.safe_on_bad_frame = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  EXPECT_TRUE(d.send_bad_crc(true, kW).empty());
  EXPECT_FALSE(d.node().applying()) << "one bad frame made it safe (the misbehaviour)";
  EXPECT_TRUE(d.node().needs_disable());
  EXPECT_FALSE(d.node().watchdog_expired());
  EXPECT_FALSE(d.answer(d.send(true, kW)).enabled) << "latched: Enable = 0 first";
}

TEST_P(RoleTest, BadFrameTalksStopsFreeRunningAndFeedsItsWatchdog) {
  sim::NodeMisbehaviour bad;
  bad.bad_frame_talks = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const std::uint32_t free_before = d.node().counters().tx_free_run;
  std::size_t seen = 0;
  for (int i = 0; i < 3 * static_cast<int>(kWatchdogMs); ++i) {  // 3 watchdogs of bad frames only
    seen += d.send_bad_crc(true, kW).size();
  }
  EXPECT_EQ(seen, 0U) << "no free-running states: the bad frames count as the box talking";
  EXPECT_EQ(d.node().counters().tx_free_run, free_before);
  EXPECT_FALSE(d.node().watchdog_expired()) << "the bad frames fed the watchdog";
  EXPECT_TRUE(d.node().applying());
}

TEST_P(RoleTest, NoMacCheckAppliesACommandUnderAWrongKey) {
  sim::NodeMisbehaviour bad;
  bad.no_mac_check = true;
  Driver d(GetParam(), config(bad));
  d.install_foreign_key(kSession2, 42);
  EXPECT_FALSE(d.answer(d.send_foreign(false)).enabled);
  EXPECT_TRUE(d.answer(d.send_foreign(true, kW)).enabled) << "a command under a wrong key applied";
  d.settle();
  EXPECT_NEAR(d.applied_force(), 0.8, 1e-12);
  EXPECT_EQ(d.node().counters().rx_bad_mac, 0U);
}

TEST_P(RoleTest, KeepsOldKeyTakesACommandRecordedBeforeAReKey) {
  sim::NodeMisbehaviour bad;
  bad.keeps_old_key = true;
  Driver d(GetParam(), config(bad));
  (void)d.send(false);
  const CanFrame rec_disable = d.last_sent();
  const std::uint64_t c0 = d.cycle();
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const CanFrame rec_enable = d.last_sent();
  ASSERT_TRUE(d.until_watchdog());
  ASSERT_TRUE(d.key());  // a further session
  (void)answer(d.send_frame(rec_disable), c0);
  EXPECT_TRUE(answer(d.send_frame(rec_enable), c0 + 1U).enabled) << "the replayed command was applied";
  EXPECT_TRUE(d.node().applying());
  EXPECT_EQ(d.node().counters().rx_bad_mac, 0U);
}

TEST_P(RoleTest, AnyKeySessionAdoptsAReplayedKeySession) {
  sim::NodeMisbehaviour bad;
  bad.any_key_session = true;
  Driver d(GetParam(), config(bad), Driver::Start::kUnkeyed);
  const proto::KeySessionView k1 = d.key_session();
  const CanFrame ks1 = d.key_session_frame(k1);
  (void)d.deliver(ks1);
  d.install_box_key(k1.session, k1.nonce);
  (void)d.send(false);
  const CanFrame rec_disable = d.last_sent();
  const std::uint64_t c0 = d.cycle();
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const CanFrame rec_enable = d.last_sent();
  ASSERT_TRUE(d.until_watchdog());
  d.reboot_box(kSession2, d.cycle() + 10U);
  ASSERT_TRUE(d.key());
  (void)d.send(false);
  d.lenient();  // from here on the node seals under the replayed session's key
  (void)d.deliver(ks1);
  EXPECT_EQ(d.node().session(), k1.session) << "the replayed KEY_SESSION re-keyed it";
  EXPECT_EQ(d.node().counters().sessions_adopted, 3U);
  (void)answer(d.send_frame(rec_disable), c0);
  EXPECT_TRUE(answer(d.send_frame(rec_enable), c0 + 1U).enabled) << "the recorded session's command was applied";
  EXPECT_TRUE(d.node().applying());
}

TEST_P(RoleTest, ReusesNonceAcceptsTheKeySessionOfAnEarlierSession) {
  sim::NodeMisbehaviour bad;
  bad.reuses_nonce = true;
  Driver d(GetParam(), config(bad), Driver::Start::kUnkeyed);
  const proto::KeySessionView k1 = d.key_session();
  const CanFrame ks1 = d.key_session_frame(k1);
  (void)d.deliver(ks1);
  d.install_box_key(k1.session, k1.nonce);
  (void)d.send(false);
  const CanFrame rec_disable = d.last_sent();
  const std::uint64_t c0 = d.cycle();
  ASSERT_TRUE(d.answer(d.send(true, kW)).enabled);
  const CanFrame rec_enable = d.last_sent();
  ASSERT_TRUE(d.until_watchdog());
  EXPECT_EQ(d.node().nonce(), k1.nonce) << "re-keys with the Nonce of its previous handshake";
  // The box restarted (session 2); before it answers, the recording of session 1 is replayed.
  d.reboot_box(kSession2, d.cycle() + 10U);
  d.lenient();
  (void)d.deliver(ks1);
  EXPECT_EQ(d.node().counters().sessions_adopted, 2U) << "the old Session's KEY_SESSION was accepted again";
  EXPECT_EQ(d.node().session(), k1.session);
  (void)answer(d.send_frame(rec_disable), c0);
  EXPECT_TRUE(answer(d.send_frame(rec_enable), c0 + 1U).enabled) << "the old Session's command was applied";
  EXPECT_TRUE(d.node().applying());
}

INSTANTIATE_TEST_SUITE_P(Roles, RoleTest, ::testing::Values(NodeRole::kMaster, NodeRole::kSlave),
                         [](const ::testing::TestParamInfo<NodeRole>& i) {
                           return i.param == NodeRole::kMaster ? std::string("Master") : std::string("Slave");
                         });

}  // namespace
}  // namespace cutbox
