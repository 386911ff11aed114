// Box test rigs with authentication (CONTROL_SPEC 7 "Authentication"): the box
// gets a MacProvider with the fixed public TEST keys; the nodes key through
// KEY_HELLO / KEY_SESSION and seal their states; the console seals its
// requests with the console key of the box's Session. Frames made by hand in a
// test are sealed the same way (Nodes::seal_state, Nodes::seal_op), or spoiled
// on purpose (spoil_mac, Forger).
//
// Freshness, as the nodes and the console rebuild it (auth.h):
//   MASTER_STATE / SLAVE_STATE: the 64-bit cycle of the command answered
//     (EchoCycle on the wire), rebuilt around the last verified command's
//     64-bit cycle (before any: CycleHi << 32 | EchoCycle, CycleHi from the
//     KEY_SESSION adopted);
//   MASTER_CMD / SLAVE_CMD / BOX_STATUS: the box's 64-bit cycle, the same way;
//   OPERATOR_CMD: auth::operator_freshness(console, Seq).
#pragma once

#include <cstdint>
#include <vector>

#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "key_store.h"

namespace cutbox::test {

/// Nonces of the rig's nodes at their first boot (any fixed values: simulated time).
inline constexpr std::uint64_t kMasterNonce = 0x4D41535445520001ULL;
inline constexpr std::uint64_t kSlaveNonce = 0x534C415645000001ULL;

/// Recomputes the E2E CRC of an encoded frame of a known message.
inline void fix_crc(proto::CanFrame* f) {
  const std::size_t mi = proto::message_index(f->id);
  if (mi < proto::kMessageCount && f->len == proto::messages()[mi].len) {
    const std::uint16_t crc = proto::e2e_crc(proto::messages()[mi], f->data.data());
    f->data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
    f->data[1] = static_cast<std::uint8_t>(crc >> 8U);
  }
}

/// A wrong MAC with a valid CRC: one MAC byte changed, the CRC recomputed.
inline void spoil_mac(proto::CanFrame* f) {
  const std::size_t mi = proto::message_index(f->id);
  const std::size_t at = auth::mac_offset(static_cast<proto::Msg>(mi)) + 3U;
  f->data[at] = static_cast<std::uint8_t>(f->data[at] ^ 0x5AU);
  fix_crc(f);
}

/// The TEST store with other key bytes on every link (same key IDs): what an
/// attacker without the keys, or a node with the wrong key, holds.
inline KeyStore wrong_key_store() {
  KeyStore s = test_key_store();
  for (LinkKey& k : s.links) {
    for (std::uint8_t& b : k.key) {
      b = static_cast<std::uint8_t>(b ^ 0xA5U);
    }
  }
  return s;
}

/// The TEST keys with other key IDs per link (master, slave, console).
inline KeyStore test_store_with_ids(std::uint8_t master, std::uint8_t slave, std::uint8_t console) {
  KeyStore s = test_key_store();
  s.link(auth::Link::kMaster).key_id = master;
  s.link(auth::Link::kSlave).key_id = slave;
  s.link(auth::Link::kConsole).key_id = console;
  return s;
}

/// The box's long-term keys. The ring must outlive the Box: declare it first.
struct BoxKeys {
  explicit BoxKeys(const KeyStore& s = test_key_store()) : ring(s) {}
  KeyRing ring;
  BoxConfig attach(BoxConfig c) {
    attach_keys(ring, &c);
    return c;
  }
};

/// The node end of a master or slave link: keys through KEY_HELLO /
/// KEY_SESSION, verifies the box's commands, seals its states.
class NodeLink {
 public:
  NodeLink(auth::Link l, std::uint64_t nonce, const KeyStore& s = test_key_store()) : end_(l, s, nonce) {}

  auth::Link link() const { return end_.link(); }
  bool keyed() const { return end_.keyed(); }
  LinkEnd& end() { return end_; }
  proto::Msg command_msg() const {
    return link() == auth::Link::kMaster ? proto::Msg::kMasterCmd : proto::Msg::kSlaveCmd;
  }
  proto::Msg state_msg() const {
    return link() == auth::Link::kMaster ? proto::Msg::kMasterState : proto::Msg::kSlaveState;
  }

  /// A KEY_HELLO of this link on interface `iface` (the alive counter advances).
  proto::CanFrame hello(std::uint8_t iface) {
    proto::CanFrame f = end_.hello(hello_counter_++);
    f.iface = iface;
    return f;
  }
  /// A node reboot (or a re-key): a fresh Nonce, no key, no Cycle baseline.
  void reboot(std::uint64_t nonce) {
    end_.set_nonce(nonce);
    have_ref_ = false;
  }

  /// One frame the box sent: a KEY_SESSION of this link is adopted when it
  /// answers the current Nonce (the Cycle baseline is then forgotten); this
  /// link's commands are verified (the 64-bit baseline follows them).
  void take(const proto::CanFrame& f) {
    if (f.id == proto::kIdKeySession) {
      proto::KeySessionView k;
      if (proto::decode_key_session(f, &k) != proto::Integrity::kOk || k.link != static_cast<std::uint8_t>(link())) {
        return;
      }
      if (end_.adopt(f)) {
        have_ref_ = false;
        ++adopted;
      } else {
        ++sessions_ignored;
      }
      return;
    }
    if (f.id != proto::message(command_msg()).id) {
      return;
    }
    proto::CommandView c;
    if (proto::decode_command(f, command_msg(), &c) != proto::Integrity::kOk) {
      ++cmd_failed;
      return;
    }
    if (!keyed()) {
      ++cmd_unkeyed;
      return;
    }
    const std::uint64_t fr = freshness(c.cycle);
    if (end_.verify(command_msg(), fr, f)) {
      ref_ = fr;
      have_ref_ = true;
      last_cmd = c;
      ++cmd_verified;
    } else {
      ++cmd_failed;
    }
  }
  void take(const Box::TxBatch& tx) {
    for (std::size_t i = 0; i < tx.count; ++i) {
      take(tx.frames[i]);
    }
  }

  /// The 64-bit freshness of a cycle number on the wire, as this node rebuilds it.
  std::uint64_t freshness(std::uint32_t wire) const {
    return have_ref_ ? auth::rebuild_freshness(ref_, wire) : auth::baseline_cycle(end_.cycle_hi(), wire);
  }
  /// Seals an encoded state of this link (freshness: its EchoCycle). No-op unkeyed.
  void seal_state(proto::CanFrame* f) {
    proto::StateView v;
    if (proto::decode_state(*f, state_msg(), &v) == proto::Integrity::kOk) {
      end_.seal(state_msg(), freshness(v.echo_cycle), f);
    }
  }

  std::uint32_t adopted = 0;
  std::uint32_t sessions_ignored = 0;
  std::uint32_t cmd_verified = 0;
  std::uint32_t cmd_failed = 0;   ///< intact or not, its MAC did not verify
  std::uint32_t cmd_unkeyed = 0;  ///< received before the node had a key
  proto::CommandView last_cmd;

 private:
  LinkEnd end_;
  std::uint8_t hello_counter_ = 0;
  bool have_ref_ = false;
  std::uint64_t ref_ = 0;
};

/// A console: seals requests with the console key of a Session and verifies
/// BOX_STATUS with it.
class ConsoleLink {
 public:
  explicit ConsoleLink(const KeyStore& s = test_key_store()) : end_(auth::Link::kConsole, s, 0) {}
  void use_session(std::uint64_t session) { end_.use_session(session); }
  LinkEnd& end() { return end_; }

  /// Seals an encoded OPERATOR_CMD (freshness: console ID and Seq).
  void seal_op(proto::CanFrame* f) {
    proto::OperatorView o;
    if (proto::decode_operator(*f, &o) == proto::Integrity::kOk) {
      end_.seal(proto::Msg::kOperatorCmd, auth::operator_freshness(o.console, o.seq), f);
    }
  }
  /// True when a BOX_STATUS verifies (freshness: its Cycle, rebuilt around the
  /// last verified one).
  bool verify_status(const proto::CanFrame& f) {
    proto::StatusView v;
    if (proto::decode_status(f, &v) != proto::Integrity::kOk) {
      return false;
    }
    const std::uint64_t fr = auth::rebuild_freshness(ref_, v.cycle);
    if (!end_.verify(proto::Msg::kBoxStatus, fr, f)) {
      return false;
    }
    ref_ = fr;
    return true;
  }
  void take(const Box::TxBatch& tx) {
    for (std::size_t i = 0; i < tx.count; ++i) {
      if (tx.frames[i].id == proto::kIdBoxStatus) {
        (verify_status(tx.frames[i]) ? status_verified : status_failed) += 1;
      }
    }
  }
  std::uint32_t status_verified = 0;
  std::uint32_t status_failed = 0;

 private:
  LinkEnd end_;
  std::uint64_t ref_ = 0;
};

/// Someone on the bus without the keys: seals with the wrong long-term keys
/// (valid CRC, plausible counter and echo, wrong MAC).
class Forger {
 public:
  explicit Forger(std::uint64_t session)
      : master_(auth::Link::kMaster, wrong_key_store(), kMasterNonce),
        slave_(auth::Link::kSlave, wrong_key_store(), kSlaveNonce),
        console_(auth::Link::kConsole, wrong_key_store(), 0) {
    master_.use_session(session);
    slave_.use_session(session);
    console_.use_session(session);
  }
  void seal(proto::CanFrame* f) {
    const std::size_t mi = proto::message_index(f->id);
    const auto m = static_cast<proto::Msg>(mi);
    if (m == proto::Msg::kOperatorCmd) {
      proto::OperatorView o;
      (void)proto::decode_operator(*f, &o);
      console_.seal(m, auth::operator_freshness(o.console, o.seq), f);
      return;
    }
    proto::StateView v;
    (void)proto::decode_state(*f, m, &v);
    (m == proto::Msg::kMasterState ? master_ : slave_).seal(m, v.echo_cycle, f);
  }

 private:
  LinkEnd master_;
  LinkEnd slave_;
  LinkEnd console_;
};

/// Frames of a well-behaved master and slave node and a console, for Box tests.
/// The nodes answer the box's previous command (echo age 1) with the Enabled it
/// asked for; requests carry its Session. Once keyed, every state and request
/// is sealed.
struct Nodes {
  explicit Nodes(const KeyStore& s = test_key_store())
      : master_link(auth::Link::kMaster, kMasterNonce, s), slave_link(auth::Link::kSlave, kSlaveNonce, s), console(s) {
    master.state.pose = Vec4(0.0, 0.0, 0.05, 0.0);
    master.state.deadman = true;
    slave.state.pose = Vec4(0.0, 0.0, 0.01, 0.0);
  }
  std::uint8_t master_counter = 0;
  std::uint8_t slave_counter = 0;
  std::uint8_t op_counter = 0;
  std::uint16_t op_seq = 0;
  proto::StateView master;
  proto::StateView slave;
  const Box* box = nullptr;
  NodeLink master_link;
  NodeLink slave_link;
  ConsoleLink console;
  std::uint8_t slave_iface = kBusSlave;
  std::uint8_t console_iface = kBusMaster;

  void answer(proto::StateView& v, bool master_node) const {
    if (box != nullptr) {
      v.echo_cycle = box->core().next_cycle() - 1U;
      v.enabled = master_node ? box->outputs().master.enable : box->outputs().slave.enable;
    }
  }

  bool keyed() const { return master_link.keyed() && slave_link.keyed(); }
  proto::CanFrame master_frame() {
    proto::CanFrame f;
    answer(master, true);
    proto::encode_state(proto::Msg::kMasterState, master, master_counter++, &f);
    f.iface = kBusMaster;
    master_link.seal_state(&f);
    return f;
  }
  proto::CanFrame slave_frame() {
    proto::CanFrame f;
    answer(slave, false);
    proto::encode_state(proto::Msg::kSlaveState, slave, slave_counter++, &f);
    f.iface = slave_iface;
    slave_link.seal_state(&f);
    return f;
  }
  /// Seals a state made by hand (its ID says whose).
  void seal_state(proto::CanFrame* f) { (f->id == proto::kIdMasterState ? master_link : slave_link).seal_state(f); }
  proto::CanFrame op_frame(RequestKind kind, Mode mode, std::uint8_t console_id = 0) {
    proto::OperatorView o;
    o.request = kind;
    o.mode = mode;
    o.console = console_id;
    o.seq = ++op_seq;
    o.session = box != nullptr ? box->session() : 0U;
    proto::CanFrame f = sealed_request(console.end(), o, op_counter++);
    f.iface = console_iface;  // the console bus (bus.console_bus = 0: the master bus)
    return f;
  }
  void seal_op(proto::CanFrame* f) { console.seal_op(f); }
  void take(const Box::TxBatch& tx) {
    master_link.take(tx);
    slave_link.take(tx);
    console.take(tx);
  }
};

/// A Box with a known Session, as a boot would give it.
inline BoxConfig rig_config() {
  BoxConfig c;
  c.session = 0x5E5510A1B2C3D4E5ULL;
  return c;
}

/// A keyed Box and its nodes in simulated time. The first step carries the two
/// KEY_HELLOs (and, from step_good(), no states: an unkeyed node has nothing
/// it could authenticate); the nodes adopt the KEY_SESSIONs of that step's
/// frames, and every later state and request is sealed.
struct BoxRig {
  explicit BoxRig(const Params& p = default_params(), const BoxConfig& cfg = rig_config(),
                  const KeyStore& box_store = test_key_store())
      : keys(box_store), box(p, 0, keys.attach(cfg)), nodes(box_store) {
    nodes.box = &box;
    nodes.console.use_session(box.session());
    nodes.slave_iface = cfg.shared_bus ? kBusMaster : kBusSlave;
  }
  BoxKeys keys;  // before the Box: its provider points into the ring
  Box box;
  Nodes nodes;
  std::uint64_t now_us = 1000000;
  bool hellos_sent = false;
  /// When set, every cycle's received frames are appended (a recording of the bus).
  std::vector<std::vector<proto::CanFrame>>* record = nullptr;

  /// One cycle with `rx` (after the two KEY_HELLOs on the very first one);
  /// the nodes and the console then take what the box sent.
  const Box::TxBatch& step(const std::vector<proto::CanFrame>& rx) {
    std::vector<proto::CanFrame> all;
    if (!hellos_sent) {
      all.push_back(nodes.master_link.hello(kBusMaster));
      all.push_back(nodes.slave_link.hello(nodes.slave_iface));
      hellos_sent = true;
    }
    all.insert(all.end(), rx.begin(), rx.end());
    if (record != nullptr) {
      record->push_back(all);
    }
    const Box::TxBatch& tx = box.step(CycleInput{now_us, all.data(), all.size()});
    nodes.take(tx);
    now_us += box.core().params().loop.period_us;
    return tx;
  }
  /// One cycle with one good (sealed) frame of each keyed node plus `extra`.
  const Box::TxBatch& step_good(std::vector<proto::CanFrame> extra = {}) {
    std::vector<proto::CanFrame> rx;
    if (nodes.master_link.keyed()) {
      rx.push_back(nodes.master_frame());
    }
    if (nodes.slave_link.keyed()) {
      rx.push_back(nodes.slave_frame());
    }
    rx.insert(rx.end(), extra.begin(), extra.end());
    return step(rx);
  }
  std::uint32_t bad(proto::Msg m) const { return box.counters().rx_bad[static_cast<std::size_t>(m)]; }
  std::uint32_t stale(proto::Msg m) const { return box.counters().rx_stale[static_cast<std::size_t>(m)]; }
  std::uint32_t auth_bad(auth::Link l) const { return box.counters().auth_bad[static_cast<std::size_t>(l)]; }
  std::uint32_t not_keyed(auth::Link l) const { return box.counters().not_keyed[static_cast<std::size_t>(l)]; }
  const Status& status() const { return box.outputs().status; }
};

}  // namespace cutbox::test
