// Fuzz target: Box::step() driven by arbitrary frame sequences, with the
// output invariants asserted every cycle.
//
// Authentication: the box holds the public TEST keys (box_keys_rig.h);
// the node models key through KEY_HELLO / KEY_SESSION (a KEY_HELLO every 10
// cycles while unkeyed, no state before they are keyed) and seal their states;
// requests are sealed with the console key. The input chooses, per frame, a
// MAC made with the right key, with a wrong key, none (zeros), or a tampered
// one, and sends KEY_HELLOs of its own.
//
// The input starts with one configuration byte, then a sequence of chunks.
//   config  bit 0  shared bus (BoxConfig::shared_bus: both nodes on bus 0)
//           bit 1  BOX_TRACE on (trace.enable), bit 2 on its own interface
//           bits 3-4  bus.console_bus (0 master bus, 1 slave bus, 2 own interface; 3: 0)
//           bit 5  the box has no MacProvider (nothing verifies: it never engages)
//           bit 6  the box holds no console key (no request verifies)
//           bit 7  the first cycle is 500 before the 32-bit Cycle wrap (BoxConfig::cycle_origin)
// Each chunk is one or more box cycles:
//   ctl  bit 0  the harness sends a MASTER_STATE from its master model (valid
//               CRC, counter +1, echoing the last command's cycle, Enabled as
//               the last command asked, sealed as the model's MAC mode says)
//               each cycle of the chunk; while the model is not keyed, a
//               KEY_HELLO every 10 cycles instead
//        bit 1  the same for the slave
//        bit 2  the master's deadman is pressed
//        bits 3-4  time step: 0, 1 nominal period; 2 next byte x period/16;
//               3 back in time by next byte x 10 us
//        bits 5-7  extra frames in the chunk's first cycle (0..7), each a
//               kind byte, kind & 7:
//          0  OPERATOR_CMD (valid E2E): kind bits 3-4 console ID, bits 5-6:
//             0 the box's Session (box.session()), sealed with its console
//             key; 1 the same with the alive counter repeated; 2 the box's
//             Session, its MAC chosen by the next byte & 3 (below, "MAC");
//             3 a wrong Session (one bit of it flipped), sealed with that
//             Session's console key (another box's console); bit 7 on the
//             interface of the next byte & 3 (else the
//             box's console interface); then a byte b: request
//             b & 7 (6, 7: not in the table), mode (b >> 3) & 3, Seq of that
//             console b >> 5: 0 the same again, 1..4 +1..4, 5 +seq_window,
//             6 +seq_window+1, 7 the next 2 bytes; PROFILE: the next byte is Arg
//          1  raw frame: next byte s: ID s & 15 from kIds (15: the next 2
//             bytes & 0x7FF), interface (s >> 4) & 3, s & 0x40 the message's
//             length else next byte % 65, s & 0x80 classic CAN; kind & 0x08
//             the harness fixes the CRC, and then seals it as MAC (kind >> 4) & 3
//             says: 0 with its sender's key (a state: its node's session key;
//             a request: the console key; a KEY_HELLO: Link and KeyId set
//             right, the Nonce from the data, the long-term key), 1 a wrong
//             key, 2 zeros, 3 the data as it is; then the data. Covers the
//             new IDs (KEY_HELLO_*, KEY_SESSION) and the IDs only the box
//             sends (a foreign sender)
//          2  the node model's frame with its counter moved by the next byte
//             (0: a repeat, stale); kind & 0x08 slave, else master
//          3  the node model's frame with one signal (next byte) set to a raw
//             value (next 4 bytes); kind & 0x08 slave
//          (2, 3, 5, 6: after the change, MAC (kind >> 4) & 3: 0 as the node
//          model seals, 1 a wrong key, 2 zeros, 3 the MAC of the frame before
//          the change: tampered)
//          4  not a frame: bus health from the next byte b (bus b & 1,
//             bus-off b & 2, error-passive b & 4, controller problem b & 8,
//             failed sends b >> 4) and b >> 4 more loop overruns, kept
//          5  the node model's frame on the interface of the next byte & 3
//             (its own: the next one); kind & 0x08 slave
//          6  a twin: the node's last frame, same counter, payload byte
//             (next byte, from 3 on) changed by the next byte | 1, CRC fixed
//          7  a burst: the previous extra frame (or the master's frame)
//             again next byte times (beyond a bus's drain budget)
//   rep  bits 0-5  the chunk lasts 1 + (rep & 63) cycles
//        bit 6  perturb the node model first: next byte selects node (bit 0),
//               group (bits 1-2: pose, velocity, wrench, flags) and axis
//               (bits 3-4), next 4 bytes the raw int32 value (persistent).
//               Flags: bit 0 node fault, bits 1-2 Enabled (0 as asked, 1
//               always 0, 2 always 1, 3 the opposite), bit 3 enabling chain
//               open, bit 4 Limited, bits 5-6 the model's MAC mode (0 and 3
//               its session key, 1 a wrong key, 2 none), bit 7 the node
//               reboots (a fresh Nonce: it keys again), bits 8-15 node fault
//               code, bits 16-23 a signed offset added to the echoed cycle
//               (0 honest)
//        bit 7  reset the node models to their nominal rest state first
// At most kMaxCycles cycles per input. So the fuzzer gets past E2E easily and
// reaches ENGAGE/ACTIVE with a few dozen bytes (the seed corpus does).
//
// Invariants, every cycle (abort on violation; docs/core.md, limits.h):
//   - both wrenches finite; |f| <= F_*_max_N, |mz| <= M_*_max_Nm per device;
//   - outside ENGAGE/ACTIVE: zero wrench and Enable = 0 (master zero force,
//     slave HOLD) on both; a disabled device always gets a zero wrench;
//   - in ENGAGE/ACTIVE each component changed by at most *_rate_max x dt since
//     the previous cycle (dt as the core clamps it), mode is T, U or C;
//   - FAULT <=> a fault code; the fault code and cycle do not change while in
//     FAULT; FAULT is left only to IDLE, in a cycle that carried an intact
//     OPERATOR_CMD requesting RESET on the console interface with the box's
//     Session and a MAC that verifies under its console key;
//   - IDLE -> ENGAGE only in a cycle that carried such an engage request;
//     never BOOT/FAULT -> ENGAGE/ACTIVE directly; without a MacProvider never;
//   - in ENGAGE/ACTIVE, a cycle whose requests (the first
//     kMaxRequestsPerCycle intact ones on the console interface) hold a
//     DISENGAGE, whatever its Session and MAC, and no engage request after it,
//     leaves the box out of ENGAGE/ACTIVE;
//   - a frame with an ID only the box sends, received (within its bus's
//     budget) in ENGAGE/ACTIVE, ends in FAULT in that cycle;
//   - the box sends 2..kMaxTxPerCycle intact frames, MASTER_CMD on bus 0 and
//     SLAVE_CMD on bus 1 first, carrying the outputs (within a quantisation
//     step), the state and the cycle number; the cycle number advances by one
//     per step; it sends no other ID than MASTER_CMD, SLAVE_CMD, BOX_STATUS,
//     BOX_TRACE, KEY_SESSION;
//   - a KEY_SESSION goes out only when the box was in BOOT, IDLE or FAULT, at
//     most one per link and cycle, on that link's bus, with the box's key ID
//     and Session, echoing the Nonce of a KEY_HELLO of that link received in
//     that cycle (intact, on its bus, the box's key ID, its MAC good under
//     the long-term key), and its MAC verifies under the long-term key;
//   - a command is sealed under the session key of the Nonce of its link's
//     last KEY_SESSION (freshness: the box's 64-bit cycle, across the wrap);
//     before any, its MAC is zeros; BOX_STATUS verifies under the console key
//     (zeros without one); page 1 carries the key IDs and the counts of
//     BoxCounters; the final safe commands (Box::final_frames, after the last
//     cycle) are sealed the same way;
//   - BOX_STATUS is page 0 or 1, on the master bus, the slave bus (not when
//     shared) and the console's own interface (when it has one), carrying the
//     state, mode, phase, fault and cycle; page 0 the event and fault
//     sub-code, page 1 the box's Session and the consoles' Seq; it is sent in
//     every cycle the state or the fault changed;
//   - BOX_TRACE (when on) carries the cycle and tare selector cycle % 4.
// CUTBOX_FUZZ_VERBOSE=1 prints the cycles spent per state, =2 also every
// change of state, fault or event (what a seed does).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include "box_keys_rig.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "fuzz_support.h"

namespace cutbox {
namespace {

using proto::CanFrame;
using proto::Integrity;
using proto::Msg;

constexpr std::size_t kMaxCycles = 2000;
/// Beyond one bus's drain budget (Box::kRxBudgetPerBus): the drop path.
constexpr std::size_t kRxCap = 2 * Box::kRxBudgetPerBus + 16;
/// This boot's Session (the daemon draws it from the OS random source).
constexpr std::uint64_t kSession = 0x5EEDC0DE12345678ULL;

const Vec4 kMasterRest(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveRest(-0.05, 0.0, 0.02, 0.0);

constexpr std::array<std::uint32_t, 15> kIds = {proto::kIdMasterCmd,
                                                proto::kIdSlaveCmd,
                                                proto::kIdMasterState,
                                                proto::kIdSlaveState,
                                                proto::kIdOperatorCmd,
                                                proto::kIdBoxStatus,
                                                proto::kIdBoxTrace,
                                                proto::kIdKeyHelloMaster,
                                                proto::kIdKeyHelloSlave,
                                                proto::kIdKeyHelloConsole,
                                                proto::kIdKeySession,
                                                0x555,
                                                0x000,
                                                0x7FF,
                                                proto::kIdBoxStatus + 1};

/// IDs only the box sends (a receiver of one: another sender on the bus).
bool box_only(std::uint32_t id) {
  return id == proto::kIdMasterCmd || id == proto::kIdSlaveCmd || id == proto::kIdBoxStatus ||
         id == proto::kIdBoxTrace || id == proto::kIdKeySession;
}

/// How a node model reports Enabled.
enum class EnabledMode : std::uint8_t { kAsAsked = 0, kAlwaysOff = 1, kAlwaysOn = 2, kOpposite = 3 };

/// How a node model seals its states (perturb flags bits 5-6).
enum class MacMode : std::uint8_t { kOwnKey = 0, kWrongKey = 1, kNone = 2 };

struct Node {
  proto::StateView view;
  std::uint8_t counter = 0;
  EnabledMode enabled = EnabledMode::kAsAsked;
  std::int8_t echo_offset = 0;
  MacMode mac = MacMode::kOwnKey;
  bool reboot = false;             ///< re-key before its next frame (a reboot: a fresh Nonce)
  std::uint32_t boots = 0;         ///< Nonces drawn
  std::uint32_t hello_clock = 0;   ///< cycles powered while unkeyed (a KEY_HELLO every 10)
  std::uint32_t seen_adopted = 0;  ///< NodeLink::adopted and cmd_verified last looked at ...
  std::uint32_t seen_verified = 0;
  std::size_t last_ok_cycle = 0;  ///< ... and the cycle either last grew (the node's watchdog)
  CanFrame last;

  void rest(const Vec4& pose) {
    view = proto::StateView{};
    view.state.pose = pose;
    enabled = EnabledMode::kAsAsked;
    echo_offset = 0;
    mac = MacMode::kOwnKey;
  }
};

struct Model {
  Node master;
  Node slave;
  std::uint8_t op_counter = 0;
  std::array<std::uint16_t, kConsoleCount> op_seq{};

  void rest() {
    master.rest(kMasterRest);
    slave.rest(kSlaveRest);
  }
};

void fix_crc(CanFrame& f) {
  const std::size_t mi = proto::message_index(f.id);
  if (mi < proto::kMessageCount && f.len == proto::messages()[mi].len) {
    const std::uint16_t crc = proto::e2e_crc(proto::messages()[mi], f.data.data());
    f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
    f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
  }
}

void perturb(Model& m, fuzz::Reader& r) {
  const std::uint8_t sel = r.u8();
  const auto raw = static_cast<std::int32_t>(r.u32());
  Node& n = (sel & 1U) != 0 ? m.slave : m.master;
  DeviceState& d = n.view.state;
  const auto axis = static_cast<int>((sel >> 3U) & 3U);
  switch ((sel >> 1U) & 3U) {
    case 0:
      d.pose(axis) = static_cast<double>(raw) * 1e-7;
      break;
    case 1:
      d.vel(axis) = static_cast<double>(raw) * 1e-6;
      break;
    case 2:
      d.wrench(axis) = static_cast<double>(raw) * (axis == 3 ? 1e-5 : 1e-4);
      break;
    default: {
      const auto u = static_cast<std::uint32_t>(raw);
      d.node_fault = (u & 1U) != 0;
      n.enabled = static_cast<EnabledMode>((u >> 1U) & 3U);
      d.chain_closed = (u & 8U) == 0;
      n.view.limited = (u & 16U) != 0;
      const unsigned mac = (u >> 5U) & 3U;
      n.mac = mac == 1 ? MacMode::kWrongKey : (mac == 2 ? MacMode::kNone : MacMode::kOwnKey);
      n.reboot = n.reboot || (u & 0x80U) != 0;
      d.node_fault_code = static_cast<std::uint8_t>((u >> 8U) & 0xFFU);
      n.echo_offset = static_cast<std::int8_t>(static_cast<std::uint8_t>((u >> 16U) & 0xFFU));
      break;
    }
  }
}

/// The box's keys: the TEST store; without the console's key for config bit 6.
KeyStore box_store(std::uint8_t c) {
  KeyStore s = test_key_store();
  if ((c & 0x40U) != 0) s.link(auth::Link::kConsole) = LinkKey{};
  return s;
}

BoxConfig config_of(std::uint8_t c, test::BoxKeys& keys) {
  BoxConfig cfg;
  cfg.shared_bus = (c & 1U) != 0;
  cfg.trace_own_iface = (c & 4U) != 0;
  cfg.session = kSession;
  if ((c & 0x80U) != 0) cfg.cycle_origin = 0xFFFFFFFFU - 500U;
  if ((c & 0x20U) == 0) cfg = keys.attach(cfg);
  return cfg;
}

/// A Nonce per node and boot (deterministic: the input decides when).
std::uint64_t nonce_of(bool slave, std::uint32_t boot) {
  std::uint64_t z = (slave ? test::kSlaveNonce : test::kMasterNonce) + 0x9E3779B97F4A7C15ULL * boot;
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  return z ^ (z >> 27U);
}

/// Cycles without a verified command after which a keyed node model re-keys
/// (its watchdog: the box went on with another key).
constexpr std::size_t kRekeyAfter = 50;

Params params_of(std::uint8_t c) {
  Params p = default_params();
  p.trace.enable = (c & 2U) != 0;
  const unsigned console = (c >> 3U) & 3U;
  p.bus.console_bus = console == 3 ? 0 : console;
  return p;
}

/// One request the box takes (the first kMaxRequestsPerCycle intact ones on its console interface).
struct TakenOp {
  RequestKind kind = RequestKind::kNone;
  bool usable = false;  ///< for this Session and its MAC verifies under the console key
};

class Harness {
 public:
  explicit Harness(std::uint8_t config)
      : keys_(box_store(config)),
        cfg_(config_of(config, keys_)),
        box_(params_of(config), 0, cfg_),
        provider_((config & 0x20U) == 0),
        console_key_(provider_ && (config & 0x40U) == 0),
        forger_(kSession) {
    model_.rest();
    // The harness's own view of the keys: long-term keys in lt_, the console
    // key of this Session, and (once the box sends a KEY_SESSION) each node
    // link's session key, to check what the box seals.
    const auth::Link c = auth::Link::kConsole;
    auth::install_session_key(lt_.provider(), auth::slot_long_term(c), auth::slot_session(c), c, kSession, 0, false);
    cycle64_ = cfg_.cycle_origin;
  }

  void run(fuzz::Reader& r) {
    std::uint64_t now = 1000000;
    const Params& p = box_.core().params();
    const std::uint64_t period = p.loop.period_us;
    while (!r.empty() && cycles_ < kMaxCycles) {
      const std::uint8_t ctl = r.u8();
      const std::uint8_t rep = r.u8();
      if ((rep & 0x80U) != 0) model_.rest();
      if ((rep & 0x40U) != 0) perturb(model_, r);
      const std::size_t count = 1U + (rep & 63U);
      const unsigned tmode = (ctl >> 3U) & 3U;
      const std::uint8_t targ = (tmode >= 2) ? r.u8() : 0;
      const unsigned extra = (ctl >> 5U) & 7U;
      model_.master.view.state.deadman = (ctl & 4U) != 0;
      for (std::size_t c = 0; c < count && cycles_ < kMaxCycles; ++c) {
        rx_count_ = 0;
        per_bus_.fill(0);
        op_reset_ = false;
        op_engage_ = false;
        foreign_ = false;
        have_burst_ = false;
        ops_n_ = 0;
        hellos_n_.fill(0);
        if ((ctl & 1U) != 0) node_out(false);
        if ((ctl & 2U) != 0) node_out(true);
        if (c == 0) {
          for (unsigned k = 0; k < extra; ++k) extra_frame(r);
        }
        const Box::TxBatch& tx = box_.step(CycleInput{now, rx_.data(), rx_count_, health_, loop_});
        check(now, tx);
        for (std::size_t i = 0; i < tx.count; ++i) {
          if (tx.frames[i].id == proto::kIdMasterCmd) last_cmd_cycle_ = box_.outputs().status.cycle;
        }
        node_take(false, tx);
        node_take(true, tx);
        master_asked_ = box_.outputs().master.enable;
        slave_asked_ = box_.outputs().slave.enable;
        switch (tmode) {
          case 2:
            now += static_cast<std::uint64_t>(targ) * period / 16U;
            break;
          case 3:
            now -= static_cast<std::uint64_t>(targ) * 10U;
            break;
          default:
            now += period;
            break;
        }
        ++cycles_;
        ++state_cycles_[static_cast<std::size_t>(box_.outputs().status.state)];
        trace_transition();
      }
    }
    check_final_frames();
    if (std::getenv("CUTBOX_FUZZ_VERBOSE") != nullptr) {
      const BoxCounters& k = box_.counters();
      std::fprintf(stderr, "box: %zu cycles: BOOT %zu IDLE %zu ENGAGE %zu ACTIVE %zu FAULT %zu\n", cycles_,
                   state_cycles_[0], state_cycles_[1], state_cycles_[2], state_cycles_[3], state_cycles_[4]);
      std::fprintf(stderr,
                   "box: keyings %u %u %u, hellos refused %u %u %u, MAC failures %u %u %u, not yet keyed %u %u %u\n",
                   k.keyings[0], k.keyings[1], k.keyings[2], k.hello_refused[0], k.hello_refused[1], k.hello_refused[2],
                   k.auth_bad[0], k.auth_bad[1], k.auth_bad[2], k.not_keyed[0], k.not_keyed[1], k.not_keyed[2]);
    }
  }

 private:
  std::uint8_t slave_bus() const { return cfg_.shared_bus ? kBusMaster : kBusSlave; }
  test::NodeLink& link_of(bool slave) { return slave ? slave_link_ : master_link_; }
  /// The bus of a link's KEY_HELLO and KEY_SESSION.
  std::uint8_t link_bus(std::size_t l) const {
    return l == 0 ? kBusMaster : (l == 1 ? slave_bus() : box_.console_iface());
  }
  /// The box's key ID of a link (0: none).
  std::uint8_t box_key_id(std::size_t l) const { return provider_ && (l != 2 || console_key_) ? 1 : 0; }

  /// One cycle of a powered node model: its state, or while unkeyed a
  /// KEY_HELLO every 10 cycles (a node has nothing to authenticate before).
  void node_out(bool slave) {
    Node& n = slave ? model_.slave : model_.master;
    test::NodeLink& l = link_of(slave);
    if (n.reboot) {
      l.reboot(nonce_of(slave, ++n.boots));
      n.reboot = false;
      n.hello_clock = 0;
    }
    if (!l.keyed()) {
      if (n.hello_clock++ % 10 == 0) push(l.hello(slave ? slave_bus() : kBusMaster));
      return;
    }
    push(node_frame(slave, true));
  }

  /// A node model takes the box's frames: adopts its KEY_SESSION, verifies
  /// its commands; without a verified one for kRekeyAfter cycles it re-keys.
  void node_take(bool slave, const Box::TxBatch& tx) {
    Node& n = slave ? model_.slave : model_.master;
    test::NodeLink& l = link_of(slave);
    l.take(tx);
    if (l.adopted != n.seen_adopted || l.cmd_verified != n.seen_verified) {
      n.last_ok_cycle = cycles_;
    } else if (l.keyed() && cycles_ - n.last_ok_cycle > kRekeyAfter) {
      n.reboot = true;
    }
    n.seen_adopted = l.adopted;
    n.seen_verified = l.cmd_verified;
  }

  /// Seals a state of a node model as its MAC mode says.
  void seal_model(bool slave, CanFrame* f) {
    switch ((slave ? model_.slave : model_.master).mac) {
      case MacMode::kWrongKey:
        forger_.seal(f);
        break;
      case MacMode::kNone:
        break;
      case MacMode::kOwnKey:
        link_of(slave).seal_state(f);
        break;
    }
  }

  /// MAC selector of an extra frame after the harness changed it: 0 as the
  /// node model seals, 1 a wrong key, 2 zeros, 3 left as it is (tampered).
  void apply_mac(unsigned mode, bool slave, CanFrame* f) {
    const std::size_t mi = proto::message_index(f->id);
    if (mi >= proto::kMessageCount || f->len != proto::messages()[mi].len) return;
    switch (mode) {
      case 0:
        seal_model(slave, f);
        break;
      case 1:
        forger_.seal(f);
        break;
      case 2: {
        const std::size_t at = auth::mac_offset(static_cast<Msg>(mi));
        std::fill(f->data.begin() + static_cast<std::ptrdiff_t>(at),
                  f->data.begin() + static_cast<std::ptrdiff_t>(at + auth::kMacBytes), 0);
        fix_crc(*f);
        break;
      }
      default:
        fix_crc(*f);
        break;
    }
  }

  /// CUTBOX_FUZZ_VERBOSE=2: every change of state, fault or event on stderr.
  void trace_transition() {
    static const bool verbose = [] {
      const char* v = std::getenv("CUTBOX_FUZZ_VERBOSE");
      return v != nullptr && v[0] == '2';
    }();
    const Status& st = box_.outputs().status;
    if (verbose && (st.state != shown_.state || st.fault != shown_.fault || st.event != shown_.event)) {
      std::fprintf(stderr, "  cycle %u: state %u fault %u sub 0x%x event %u\n", st.cycle,
                   static_cast<unsigned>(st.state), static_cast<unsigned>(st.fault), st.fault_sub,
                   static_cast<unsigned>(st.event));
    }
    shown_ = st;
  }

  void push(const CanFrame& f) {
    if (rx_count_ >= rx_.size()) return;
    rx_[rx_count_++] = f;
    // Within its bus's drain budget the box looks at it (as Box::step counts).
    const std::size_t bus = std::min<std::size_t>(f.iface, kBusIndexCount - 1U);
    if (++per_bus_[bus] > Box::kRxBudgetPerBus) return;
    if (box_only(f.id)) foreign_ = true;
    // A KEY_HELLO the box may answer: intact, on its bus, the box's key ID,
    // its MAC good under the long-term key.
    const std::size_t mi = proto::message_index(f.id);
    const std::size_t hello0 = static_cast<std::size_t>(Msg::kKeyHelloMaster);
    if (mi >= hello0 && mi < hello0 + auth::kLinkCount) {
      const std::size_t l = mi - hello0;
      proto::KeyHelloView h;
      if (f.iface == link_bus(l) && proto::decode_key_hello(f, &h) == Integrity::kOk && h.link == l &&
          box_key_id(l) != 0 && h.key_id == box_key_id(l) &&
          auth::verify(lt_.provider(), auth::slot_long_term(static_cast<auth::Link>(l)), static_cast<Msg>(mi), h.nonce,
                       f) &&
          hellos_n_[l] < hellos_[l].size()) {
        hellos_[l][hellos_n_[l]++] = h.nonce;
      }
    }
    // What the box may act on: an intact request on the console interface for
    // this Session whose MAC verifies under the console key (the Seq rules are
    // the core's; this is the necessary condition).
    proto::OperatorView o;
    if (f.iface == box_.console_iface() && proto::decode_operator(f, &o) == Integrity::kOk) {
      const auth::Link c = auth::Link::kConsole;
      const bool usable = o.session == box_.session() && console_key_ &&
                          auth::verify(lt_.provider(), auth::slot_session(c), Msg::kOperatorCmd,
                                       auth::operator_freshness(o.console, o.seq), f);
      op_reset_ = op_reset_ || (usable && o.request == RequestKind::kReset);
      op_engage_ = op_engage_ || (usable && o.request == RequestKind::kEngage);
      if (ops_n_ < ops_.size()) ops_[ops_n_++] = TakenOp{o.request, usable};
    }
  }

  CanFrame node_frame(bool slave, bool advance) {
    Node& n = slave ? model_.slave : model_.master;
    const bool asked = slave ? slave_asked_ : master_asked_;
    switch (n.enabled) {
      case EnabledMode::kAsAsked:
        n.view.enabled = asked;
        break;
      case EnabledMode::kAlwaysOff:
        n.view.enabled = false;
        break;
      case EnabledMode::kAlwaysOn:
        n.view.enabled = true;
        break;
      case EnabledMode::kOpposite:
        n.view.enabled = !asked;
        break;
    }
    n.view.echo_cycle = static_cast<std::uint32_t>(static_cast<std::int64_t>(last_cmd_cycle_) + n.echo_offset);
    CanFrame f;
    proto::encode_state(slave ? Msg::kSlaveState : Msg::kMasterState, n.view, n.counter, &f);
    f.iface = slave ? slave_bus() : kBusMaster;
    seal_model(slave, &f);
    if (advance) n.counter = static_cast<std::uint8_t>(n.counter + 1U);
    n.last = f;
    return f;
  }

  CanFrame last_of(bool slave) {
    const Node& n = slave ? model_.slave : model_.master;
    return n.last.len == 0 ? node_frame(slave, false) : n.last;
  }

  void push_extra(const CanFrame& f) {
    burst_ = f;
    have_burst_ = true;
    push(f);
  }

  void operator_frame(std::uint8_t kind, fuzz::Reader& r) {
    const std::uint8_t console = (kind >> 3U) & 3U;
    const std::uint8_t iface = (kind & 0x80U) != 0 ? static_cast<std::uint8_t>(r.u8() & 3U) : box_.console_iface();
    const std::uint8_t b = r.u8();
    proto::OperatorView o;
    o.request = static_cast<RequestKind>(b & 7U);
    o.mode = static_cast<Mode>((b >> 3U) & 3U);
    o.console = console;
    const unsigned variant = (kind >> 5U) & 3U;
    o.session = variant == 3 ? box_.session() ^ (1ULL << (b & 63U)) : box_.session();
    std::uint16_t& seq = model_.op_seq[console];
    const std::uint32_t window = box_.core().params().engage.seq_window;
    switch (b >> 5U) {
      case 0:
        break;
      case 5:
        seq = static_cast<std::uint16_t>(seq + window);
        break;
      case 6:
        seq = static_cast<std::uint16_t>(seq + window + 1U);
        break;
      case 7:
        seq = r.u16();
        break;
      default:
        seq = static_cast<std::uint16_t>(seq + (b >> 5U));
        break;
    }
    o.seq = seq;
    if (o.request == RequestKind::kProfile) o.arg = r.u8();
    const unsigned mac = variant == 2 ? (r.u8() & 3U) : (variant == 3 ? 3U : 0U);
    CanFrame f;
    proto::encode_operator(o, model_.op_counter, &f);
    if (variant != 1) ++model_.op_counter;
    f.iface = iface;
    const auth::Link c = auth::Link::kConsole;
    const std::uint64_t fr = auth::operator_freshness(o.console, o.seq);
    switch (mac) {
      case 0:  // the console key of the box's Session
        auth::seal(lt_.provider(), auth::slot_session(c), Msg::kOperatorCmd, fr, &f);
        break;
      case 1:  // a wrong key
        forger_.seal(&f);
        break;
      case 2:  // none
        break;
      default: {
        // The console key of another Session: variant 3's own (another box's
        // console), or variant 2's Session ^ 1 (this Session in the payload).
        const std::uint64_t other = variant == 3 ? o.session : box_.session() ^ 1U;
        auth::install_session_key(other_.provider(), auth::slot_long_term(c), auth::slot_session(c), c, other, 0,
                                  false);
        auth::seal(other_.provider(), auth::slot_session(c), Msg::kOperatorCmd, fr, &f);
        break;
      }
    }
    push_extra(f);
  }

  void raw_frame(std::uint8_t kind, fuzz::Reader& r) {
    const std::uint8_t s = r.u8();
    CanFrame f;
    f.id = (s & 15U) < kIds.size() ? kIds[s & 15U] : (r.u16() & 0x7FFU);
    const std::size_t mi = proto::message_index(f.id);
    f.len = ((s & 0x40U) != 0 && mi < proto::kMessageCount) ? proto::messages()[mi].len
                                                            : static_cast<std::uint8_t>(r.u8() % 65U);
    f.fd = (s & 0x80U) == 0;
    f.brs = f.fd;
    f.iface = static_cast<std::uint8_t>((s >> 4U) & 3U);
    r.bytes(f.data.data(), f.len);
    if ((kind & 0x08U) != 0) {
      fix_crc(f);
      raw_mac((kind >> 4U) & 3U, &f);
    }
    push_extra(f);
  }

  /// The MAC of a raw frame with its CRC fixed: 0 its sender's key, 1 a wrong
  /// key, 2 zeros, 3 the data as it is.
  void raw_mac(unsigned mode, CanFrame* f) {
    const std::size_t mi = proto::message_index(f->id);
    if (mi >= proto::kMessageCount || f->len != proto::messages()[mi].len || mode == 3) return;
    const auto m = static_cast<Msg>(mi);
    const std::size_t hello0 = static_cast<std::size_t>(Msg::kKeyHelloMaster);
    const bool hello = mi >= hello0 && mi < hello0 + auth::kLinkCount;
    if (mode == 1 && !hello) {
      auth::seal(wrong_.provider(), 0, m, 0, f);
      return;
    }
    if (mode == 2) {
      apply_mac(2, false, f);
      return;
    }
    if (m == Msg::kMasterState || m == Msg::kSlaveState) {
      link_of(m == Msg::kSlaveState).seal_state(f);  // garbage values past the MAC
    } else if (m == Msg::kOperatorCmd) {
      proto::OperatorView o;
      (void)proto::decode_operator(*f, &o);
      auth::seal(lt_.provider(), auth::slot_session(auth::Link::kConsole), m,
                 auth::operator_freshness(o.console, o.seq), f);
    } else if (hello) {
      // A proper KEY_HELLO of that link with the Nonce of the data: under the
      // long-term key (a node that holds it, or a replay of one), or (mode 1)
      // under a wrong one.
      proto::KeyHelloView h;
      h.link = static_cast<std::uint8_t>(mi - hello0);
      h.key_id = 1;
      for (std::size_t i = 0; i < 8; ++i) h.nonce |= static_cast<std::uint64_t>(f->data[4 + i]) << (8U * i);
      CanFrame g;
      proto::encode_key_hello(h, f->data[2], &g);
      auth::seal(mode == 1 ? wrong_.provider() : lt_.provider(), auth::slot_long_term(static_cast<auth::Link>(h.link)),
                 m, h.nonce, &g);
      g.iface = f->iface;
      g.fd = f->fd;
      g.brs = f->brs;
      *f = g;
    }
  }

  void extra_frame(fuzz::Reader& r) {
    const std::uint8_t kind = r.u8();
    const bool slave = (kind & 0x08U) != 0;
    const unsigned mac = (kind >> 4U) & 3U;  // kinds 2, 3, 5, 6 (apply_mac)
    switch (kind & 7U) {
      case 0:
        operator_frame(kind, r);
        break;
      case 1:
        raw_frame(kind, r);
        break;
      case 2: {
        CanFrame f = last_of(slave);
        f.data[2] = static_cast<std::uint8_t>(f.data[2] + r.u8());
        fix_crc(f);
        apply_mac(mac, slave, &f);
        push_extra(f);
        break;
      }
      case 3: {
        CanFrame f = node_frame(slave, true);
        const proto::MessageDef& def = proto::message(slave ? Msg::kSlaveState : Msg::kMasterState);
        const std::size_t si = 2U + r.u8() % (def.signal_count - 2U);
        proto::put_raw(f.data.data(), def.signals[si], r.u32());
        fix_crc(f);
        apply_mac(mac, slave, &f);
        push_extra(f);
        break;
      }
      case 4: {
        // Not a frame: bus health and loop overruns from here on.
        const std::uint8_t b = r.u8();
        BusHealth h;
        h.bus_off = (b & 2U) != 0;
        h.error_passive = (b & 4U) != 0;
        h.controller_problem = (b & 8U) != 0;
        h.tx_failed = static_cast<std::uint16_t>(b >> 4U);
        health_[b & 1U] = h;
        loop_.overruns_total += b >> 4U;
        break;
      }
      case 5: {
        CanFrame f = node_frame(slave, true);
        const std::uint8_t own = f.iface;
        f.iface = static_cast<std::uint8_t>(r.u8() & 3U);
        if (f.iface == own) f.iface = static_cast<std::uint8_t>((own + 1U) & 3U);
        apply_mac(mac, slave, &f);
        push_extra(f);
        break;
      }
      case 6: {
        CanFrame f = last_of(slave);
        const std::size_t at = 3U + r.u8() % (f.len - 3U);
        f.data[at] = static_cast<std::uint8_t>(f.data[at] ^ (r.u8() | 1U));
        fix_crc(f);
        apply_mac(mac, slave, &f);
        push_extra(f);
        break;
      }
      default: {
        const CanFrame f = have_burst_ ? burst_ : last_of(false);
        const std::size_t n = r.u8();
        for (std::size_t k = 0; k < n; ++k) push(f);
        break;
      }
    }
  }

  void check_status_frames(const Box::TxBatch& tx, const Status& st) {
    std::array<bool, kBusIndexCount> on{};
    std::size_t n = 0;
    for (std::size_t i = 0; i < tx.count; ++i) {
      const CanFrame& f = tx.frames[i];
      FUZZ_CHECK(f.id == proto::kIdMasterCmd || f.id == proto::kIdSlaveCmd || f.id == proto::kIdBoxStatus ||
                     f.id == proto::kIdBoxTrace || f.id == proto::kIdKeySession,
                 "the box sent id 0x%x", f.id);
      if (f.id == proto::kIdBoxTrace) {
        proto::TraceView t;
        FUZZ_CHECK(proto::decode_trace(f, &t) == Integrity::kOk && t.cycle == st.cycle &&
                       t.tare_sel == (st.cycle & 3U) && f.iface == (cfg_.trace_own_iface ? kBusTrace : kBusMaster),
                   "trace frame: cycle %u sel %u iface %u", t.cycle, t.tare_sel, f.iface);
        continue;
      }
      if (f.id != proto::kIdBoxStatus) continue;
      ++n;
      proto::StatusView v;
      FUZZ_CHECK(proto::decode_status(f, &v) == Integrity::kOk && f.iface < on.size(), "status frame");
      on[f.iface] = true;
      FUZZ_CHECK(v.page <= 1U && v.state == st.state && v.mode == st.mode && v.phase == st.phase &&
                     v.fault == st.fault && v.cycle == st.cycle,
                 "status page %u: state %u/%u fault %u/%u cycle %u/%u", v.page, static_cast<unsigned>(v.state),
                 static_cast<unsigned>(st.state), static_cast<unsigned>(v.fault), static_cast<unsigned>(st.fault),
                 v.cycle, st.cycle);
      if (console_key_) {
        FUZZ_CHECK(auth::verify(lt_.provider(), auth::slot_session(auth::Link::kConsole), Msg::kBoxStatus, cycle64_, f),
                   "BOX_STATUS on bus %u does not verify under the console key (cycle %u)", f.iface, st.cycle);
      } else {
        FUZZ_CHECK(mac_zero(f), "BOX_STATUS sealed without a console key");
      }
      if (v.page == 0) {
        FUZZ_CHECK(v.event == st.event && v.fault_sub == st.fault_sub, "status page 0 event / sub-code");
      } else {
        FUZZ_CHECK(v.session == box_.session() && v.console_seq == st.console_seq &&
                       v.console_seq_valid == st.console_seq_valid,
                   "status page 1: Session / Seq");
        const BoxCounters& k = box_.counters();
        const auto sat16 = [](std::uint32_t x) {
          return static_cast<std::uint16_t>(std::min<std::uint32_t>(x, 0xFFFFU));
        };
        FUZZ_CHECK(
            v.master_key_id == box_key_id(0) && v.slave_key_id == box_key_id(1) && v.console_key_id == box_key_id(2),
            "status page 1: key IDs %u %u %u", v.master_key_id, v.slave_key_id, v.console_key_id);
        FUZZ_CHECK(v.auth_bad_master == sat16(k.auth_bad[0]) && v.auth_bad_slave == sat16(k.auth_bad[1]) &&
                       v.auth_bad_console == sat16(k.auth_bad[2]) &&
                       v.not_keyed == sat16(k.not_keyed[0] + k.not_keyed[1] + k.not_keyed[2]),
                   "status page 1: authentication counts");
      }
    }
    if (n > 0) {
      const bool console_own = box_.console_iface() == kBusConsole;
      FUZZ_CHECK(on[kBusMaster] && on[kBusSlave] == !cfg_.shared_bus && on[kBusConsole] == console_own &&
                     !on[kBusTrace] && n == 1U + (cfg_.shared_bus ? 0U : 1U) + (console_own ? 1U : 0U),
                 "status on the wrong buses (%zu frames)", n);
    }
    if (have_prev_ && (st.state != prev_status_.state || st.fault != prev_status_.fault)) {
      FUZZ_CHECK(n > 0, "state %u -> %u not reported at once", static_cast<unsigned>(prev_status_.state),
                 static_cast<unsigned>(st.state));
    }
  }

  /// True when the MAC bytes of an intact frame of a known message are zeros (not sealed).
  static bool mac_zero(const CanFrame& f) {
    const std::size_t at = auth::mac_offset(static_cast<Msg>(proto::message_index(f.id)));
    return std::all_of(f.data.begin() + static_cast<std::ptrdiff_t>(at),
                       f.data.begin() + static_cast<std::ptrdiff_t>(at + auth::kMacBytes),
                       [](std::uint8_t b) { return b == 0; });
  }

  /// A command's MAC: under the session key of its link's last KEY_SESSION
  /// (freshness: the box's 64-bit cycle), zeros before any.
  void check_command_mac(std::size_t dev, const CanFrame& f, std::uint64_t freshness) {
    const Msg m = dev == 0 ? Msg::kMasterCmd : Msg::kSlaveCmd;
    if (box_keyed_[dev]) {
      FUZZ_CHECK(auth::verify(lt_.provider(), auth::slot_session(static_cast<auth::Link>(dev)), m, freshness, f),
                 "command %zu does not verify under its link's session key (freshness 0x%llx)", dev,
                 static_cast<unsigned long long>(freshness));
    } else {
      FUZZ_CHECK(mac_zero(f), "command %zu sealed before any KEY_SESSION of its link", dev);
    }
  }

  /// KEY_SESSION: when, where, what it echoes, its MAC; then the harness
  /// installs the session key it gives the link (to check the commands).
  void check_key_sessions(const Box::TxBatch& tx) {
    const State before = have_prev_ ? prev_status_.state : State::kBoot;
    std::array<int, auth::kLinkCount> per_link{};
    for (std::size_t i = 0; i < tx.count; ++i) {
      const CanFrame& f = tx.frames[i];
      if (f.id != proto::kIdKeySession) continue;
      FUZZ_CHECK(before == State::kBoot || before == State::kIdle || before == State::kFault,
                 "KEY_SESSION sent with the box in state %u", static_cast<unsigned>(before));
      proto::KeySessionView k;
      FUZZ_CHECK(proto::decode_key_session(f, &k) == Integrity::kOk && k.link < auth::kLinkCount,
                 "KEY_SESSION does not decode");
      const std::size_t l = k.link;
      FUZZ_CHECK(++per_link[l] == 1, "two KEY_SESSIONs for link %zu in one cycle", l);
      FUZZ_CHECK(f.iface == link_bus(l), "KEY_SESSION of link %zu on bus %u", l, f.iface);
      FUZZ_CHECK(
          k.key_id == box_key_id(l) && k.session == kSession && k.cycle_hi == auth::key_session_cycle_hi(cycle64_),
          "KEY_SESSION fields: key ID %u Session %llx CycleHi %u", k.key_id, static_cast<unsigned long long>(k.session),
          k.cycle_hi);
      bool asked = false;
      for (std::size_t j = 0; j < hellos_n_[l]; ++j) asked = asked || hellos_[l][j] == k.nonce;
      FUZZ_CHECK(asked, "KEY_SESSION of link %zu echoes a Nonce no good KEY_HELLO of this cycle carried", l);
      const auto link = static_cast<auth::Link>(l);
      FUZZ_CHECK(auth::verify(lt_.provider(), auth::slot_long_term(link), Msg::kKeySession, k.nonce, f),
                 "KEY_SESSION of link %zu does not verify under the long-term key", l);
      if (link != auth::Link::kConsole) {
        auth::install_session_key(lt_.provider(), auth::slot_long_term(link), auth::slot_session(link), link, kSession,
                                  k.nonce, true);
        box_keyed_[l] = true;
      }
    }
  }

  /// After the last cycle: the final safe commands, sealed like every command.
  void check_final_frames() {
    const Box::TxBatch& fin = box_.final_frames();
    FUZZ_CHECK(fin.count == 2, "final frames: %zu", fin.count);
    const State st = have_prev_ ? prev_status_.state : State::kBoot;
    const State want = !have_prev_ ? State::kBoot : (st == State::kFault ? State::kFault : State::kIdle);
    const std::uint32_t cycle = (have_prev_ ? prev_status_.cycle : cfg_.cycle_origin) + 1U;
    for (std::size_t dev = 0; dev < 2; ++dev) {
      const CanFrame& f = fin.frames[dev];
      proto::CommandView v;
      FUZZ_CHECK(proto::decode_command(f, dev == 0 ? Msg::kMasterCmd : Msg::kSlaveCmd, &v) == Integrity::kOk &&
                     f.iface == (dev == 0 ? kBusMaster : kBusSlave) && !v.enable && v.wrench == Vec4::Zero() &&
                     v.box_state == want && v.cycle == cycle,
                 "final command %zu: enable %d state %u cycle %u", dev, v.enable ? 1 : 0,
                 static_cast<unsigned>(v.box_state), v.cycle);
      check_command_mac(dev, f, auth::rebuild_freshness(cycle64_, v.cycle));
    }
  }

  void check(std::uint64_t now, const Box::TxBatch& tx) {
    const Params& p = box_.core().params();
    const Params::Limits& lim = p.limits;
    const Outputs& out = box_.outputs();
    const Status& st = out.status;
    const bool running = st.state == State::kEngage || st.state == State::kActive;
    cycle64_ = auth::rebuild_freshness(cycle64_, st.cycle);
    check_key_sessions(tx);
    FUZZ_CHECK(provider_ || !running, "running without a MacProvider");

    // dt as the core computes it.
    const double nominal = static_cast<double>(p.loop.period_us) * 1e-6;
    double dt = nominal;
    if (have_prev_) {
      const double raw = now > prev_now_ ? static_cast<double>(now - prev_now_) * 1e-6 : 0.0;
      dt = std::clamp(raw, p.loop.dt_min_factor * nominal, p.loop.dt_max_factor * nominal);
    }

    for (int dev = 0; dev < 2; ++dev) {
      const DeviceCommand& c = dev == 0 ? out.master : out.slave;
      const char* name = dev == 0 ? "master" : "slave";
      const double f_max = dev == 0 ? lim.F_m_max_N : lim.F_s_max_N;
      const double m_max = dev == 0 ? lim.M_m_max_Nm : lim.M_s_max_Nm;
      const double f_rate = dev == 0 ? lim.F_m_rate_max_Nps : lim.F_s_rate_max_Nps;
      const double m_rate = dev == 0 ? lim.M_m_rate_max_Nmps : lim.M_s_rate_max_Nmps;
      FUZZ_CHECK(std::isfinite(c.wrench(0)) && std::isfinite(c.wrench(1)) && std::isfinite(c.wrench(2)) &&
                     std::isfinite(c.wrench(3)),
                 "%s wrench not finite, cycle %u", name, st.cycle);
      const double fn = c.wrench.head<3>().norm();
      FUZZ_CHECK(fn <= f_max * (1.0 + 1e-9) + 1e-12, "%s force %.9g > %.9g, state %u", name, fn, f_max,
                 static_cast<unsigned>(st.state));
      FUZZ_CHECK(std::abs(c.wrench(3)) <= m_max * (1.0 + 1e-9) + 1e-12, "%s torque %.9g > %.9g", name, c.wrench(3),
                 m_max);
      if (!c.enable) {
        FUZZ_CHECK(c.wrench == Vec4::Zero(), "%s disabled with a wrench, state %u", name,
                   static_cast<unsigned>(st.state));
      }
      if (!running) {
        FUZZ_CHECK(!c.enable && c.wrench == Vec4::Zero(), "%s not zero / HOLD in state %u", name,
                   static_cast<unsigned>(st.state));
      } else {
        const Vec4& prev = dev == 0 ? prev_master_ : prev_slave_;
        for (int i = 0; i < 4; ++i) {
          const double bound = (i == 3 ? m_rate : f_rate) * dt;
          const double d = std::abs(c.wrench(i) - prev(i));
          FUZZ_CHECK(d <= bound * (1.0 + 1e-9) + 1e-12, "%s component %d changed by %.9g > %.9g (dt %g), state %u",
                     name, i, d, bound, dt, static_cast<unsigned>(st.state));
        }
      }
    }
    if (running) {
      FUZZ_CHECK(st.mode == Mode::kT || st.mode == Mode::kU || st.mode == Mode::kC, "running in mode %u",
                 static_cast<unsigned>(st.mode));
    }
    FUZZ_CHECK((st.state == State::kFault) == (st.fault != FaultCode::kNone), "state %u with fault code %u",
               static_cast<unsigned>(st.state), static_cast<unsigned>(st.fault));
    if (have_prev_) {
      FUZZ_CHECK(st.cycle == prev_status_.cycle + 1U, "cycle %u after %u", st.cycle, prev_status_.cycle);
      if (prev_status_.state == State::kFault) {
        if (st.state == State::kFault) {
          FUZZ_CHECK(st.fault == prev_status_.fault && st.fault_cycle == prev_status_.fault_cycle &&
                         st.fault_sub == prev_status_.fault_sub,
                     "latched fault changed: %u/0x%x -> %u/0x%x", static_cast<unsigned>(prev_status_.fault),
                     prev_status_.fault_sub, static_cast<unsigned>(st.fault), st.fault_sub);
        } else {
          FUZZ_CHECK(st.state == State::kIdle && op_reset_,
                     "FAULT left to state %u without a reset request for this Session on the console bus",
                     static_cast<unsigned>(st.state));
        }
      }
      const bool was_running = prev_status_.state == State::kEngage || prev_status_.state == State::kActive;
      if (running && !was_running) {
        FUZZ_CHECK(prev_status_.state == State::kIdle && st.state == State::kEngage && op_engage_,
                   "entered %u from %u without an engage request for this Session on the console bus",
                   static_cast<unsigned>(st.state), static_cast<unsigned>(prev_status_.state));
      }
      if (was_running && foreign_) {
        FUZZ_CHECK(st.state == State::kFault, "a foreign sender's frame in state %u left the box in state %u",
                   static_cast<unsigned>(prev_status_.state), static_cast<unsigned>(st.state));
      }
      // DISENGAGE is honoured whatever its Session and MAC (unless a usable
      // engage request after it engaged the box again in the same cycle).
      if (was_running) {
        const std::size_t taken = std::min<std::size_t>(ops_n_, kMaxRequestsPerCycle);
        bool disengaged = false;
        for (std::size_t i = 0; i < taken; ++i) {
          if (ops_[i].kind == RequestKind::kDisengage) disengaged = true;
          if (ops_[i].kind == RequestKind::kEngage && ops_[i].usable) disengaged = false;
        }
        FUZZ_CHECK(!(disengaged && running), "a DISENGAGE in state %u left the box in state %u",
                   static_cast<unsigned>(prev_status_.state), static_cast<unsigned>(st.state));
      }
    }

    // The frames on the wire.
    FUZZ_CHECK(tx.count >= 2 && tx.count <= Box::kMaxTxPerCycle, "tx count %zu", tx.count);
    for (std::size_t i = 0; i < tx.count; ++i) {
      const CanFrame& f = tx.frames[i];
      const std::size_t mi = proto::message_index(f.id);
      FUZZ_CHECK(mi < proto::kMessageCount && proto::check_integrity(proto::messages()[mi], f) == Integrity::kOk,
                 "the box sent a bad frame, id 0x%x", f.id);
    }
    for (int dev = 0; dev < 2; ++dev) {
      const CanFrame& f = tx.frames[static_cast<std::size_t>(dev)];
      const DeviceCommand& c = dev == 0 ? out.master : out.slave;
      proto::CommandView v;
      FUZZ_CHECK(proto::decode_command(f, dev == 0 ? Msg::kMasterCmd : Msg::kSlaveCmd, &v) == Integrity::kOk &&
                     f.iface == (dev == 0 ? kBusMaster : kBusSlave),
                 "command frame %d", dev);
      FUZZ_CHECK(v.enable == c.enable && v.box_state == st.state && v.cycle == st.cycle, "command frame %d fields",
                 dev);
      check_command_mac(static_cast<std::size_t>(dev), f, cycle64_);
      for (int i = 0; i < 4; ++i) {
        const double q = i == 3 ? 0.5e-5 : 0.5e-4;
        FUZZ_CHECK(std::abs(v.wrench(i) - c.wrench(i)) <= q * 1.000001, "command frame %d wrench %d: %.9g vs %.9g", dev,
                   i, v.wrench(i), c.wrench(i));
      }
    }
    check_status_frames(tx, st);

    have_prev_ = true;
    prev_now_ = now;
    prev_status_ = st;
    prev_master_ = out.master.wrench;
    prev_slave_ = out.slave.wrench;
  }

  test::BoxKeys keys_;  // before the Box: its provider points into the ring
  BoxConfig cfg_;
  Box box_;
  bool provider_;                    ///< config bit 5 clear: the box has a MacProvider
  bool console_key_;                 ///< ... and the console key (config bit 6 clear)
  KeyRing lt_{test_key_store()};     ///< the harness's view: long-term and session keys
  KeyRing other_{test_key_store()};  ///< another Session's console key
  KeyRing wrong_{test::wrong_key_store()};
  test::Forger forger_;
  test::NodeLink master_link_{auth::Link::kMaster, test::kMasterNonce};
  test::NodeLink slave_link_{auth::Link::kSlave, test::kSlaveNonce};
  std::uint64_t cycle64_ = 0;        ///< the box's 64-bit cycle, rebuilt from the status (as its frames' freshness)
  std::array<bool, 2> box_keyed_{};  ///< the box sent a KEY_SESSION for the node link
  std::array<std::array<std::uint64_t, kRxCap>, auth::kLinkCount> hellos_{};  ///< good KEY_HELLO Nonces this cycle
  std::array<std::size_t, auth::kLinkCount> hellos_n_{};
  std::array<TakenOp, kRxCap> ops_{};
  std::size_t ops_n_ = 0;
  LoopStats loop_;                             ///< given to every step from here on
  std::array<BusHealth, kBusCount> health_{};  ///< likewise
  Model model_;
  std::array<CanFrame, kRxCap> rx_{};
  std::size_t rx_count_ = 0;
  std::array<std::size_t, kBusIndexCount> per_bus_{};
  CanFrame burst_;
  bool have_burst_ = false;
  bool op_reset_ = false;
  bool op_engage_ = false;
  bool foreign_ = false;
  bool master_asked_ = false;
  bool slave_asked_ = false;
  std::uint32_t last_cmd_cycle_ = 0;
  std::size_t cycles_ = 0;
  std::array<std::size_t, 5> state_cycles_{};
  bool have_prev_ = false;
  std::uint64_t prev_now_ = 0;
  Status prev_status_;
  Status shown_;
  Vec4 prev_master_ = Vec4::Zero();
  Vec4 prev_slave_ = Vec4::Zero();
};

}  // namespace
}  // namespace cutbox

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  cutbox::fuzz::Reader r(data, size);
  const std::uint8_t config = r.u8();
  // On the heap: the harness holds a Box and two receive batches (a few tens of kB).
  auto h = std::make_unique<cutbox::Harness>(config);
  h->run(r);
  return 0;
}
