// Fuzz target: Box::step() driven by arbitrary frame sequences, with the
// output invariants asserted every cycle.
//
// The input starts with one configuration byte, then a sequence of chunks.
//   config  bit 0  shared bus (BoxConfig::shared_bus: both nodes on bus 0)
//           bit 1  BOX_TRACE on (trace.enable), bit 2 on its own interface
//           bits 3-4  bus.console_bus (0 master bus, 1 slave bus, 2 own interface; 3: 0)
// Each chunk is one or more box cycles:
//   ctl  bit 0  the harness sends a MASTER_STATE from its master model (valid
//               CRC, counter +1, echoing the last command's cycle, Enabled as
//               the last command asked) each cycle of the chunk
//        bit 1  the same for the slave
//        bit 2  the master's deadman is pressed
//        bits 3-4  time step: 0, 1 nominal period; 2 next byte x period/16;
//               3 back in time by next byte x 10 us
//        bits 5-7  extra frames in the chunk's first cycle (0..7), each a
//               kind byte, kind & 7:
//          0  OPERATOR_CMD (valid E2E): kind bits 3-4 console ID, bits 5-6:
//             0 and 2 the box's Session (box.session()), 1 the same with the
//             alive counter repeated, 3 a wrong Session (one bit of it
//             flipped); bit 7 on the interface of the next byte & 3 (else the
//             box's console interface); then a byte b: request
//             b & 7 (6, 7: not in the table), mode (b >> 3) & 3, Seq of that
//             console b >> 5: 0 the same again, 1..4 +1..4, 5 +seq_window,
//             6 +seq_window+1, 7 the next 2 bytes; PROFILE: the next byte is Arg
//          1  raw frame: next byte s: ID s & 15 from kIds (15: the next 2
//             bytes & 0x7FF), interface (s >> 4) & 3, s & 0x40 the message's
//             length else next byte % 65, s & 0x80 classic CAN; kind & 0x08
//             the harness fixes the CRC; then the data. Covers the new IDs
//             (KEY_HELLO_*, KEY_SESSION) and the IDs only the box sends
//             (a foreign sender)
//          2  the node model's frame with its counter moved by the next byte
//             (0: a repeat, stale); kind & 0x08 slave, else master
//          3  the node model's frame with one signal (next byte) set to a raw
//             value (next 4 bytes); kind & 0x08 slave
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
//               open, bit 4 Limited, bits 8-15 node fault code, bits 16-23 a
//               signed offset added to the echoed cycle (0 honest)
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
//     Session;
//   - IDLE -> ENGAGE only in a cycle that carried such an engage request;
//     never BOOT/FAULT -> ENGAGE/ACTIVE directly;
//   - a frame with an ID only the box sends, received (within its bus's
//     budget) in ENGAGE/ACTIVE, ends in FAULT in that cycle;
//   - the box sends 2..8 intact frames, MASTER_CMD on bus 0 and SLAVE_CMD on
//     bus 1 first, carrying the outputs (within a quantisation step), the
//     state and the cycle number; the cycle number advances by one per step;
//     it sends no other ID than MASTER_CMD, SLAVE_CMD, BOX_STATUS, BOX_TRACE;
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

struct Node {
  proto::StateView view;
  std::uint8_t counter = 0;
  EnabledMode enabled = EnabledMode::kAsAsked;
  std::int8_t echo_offset = 0;
  CanFrame last;

  void rest(const Vec4& pose) {
    view = proto::StateView{};
    view.state.pose = pose;
    enabled = EnabledMode::kAsAsked;
    echo_offset = 0;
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
      d.node_fault_code = static_cast<std::uint8_t>((u >> 8U) & 0xFFU);
      n.echo_offset = static_cast<std::int8_t>(static_cast<std::uint8_t>((u >> 16U) & 0xFFU));
      break;
    }
  }
}

BoxConfig config_of(std::uint8_t c) {
  BoxConfig cfg;
  cfg.shared_bus = (c & 1U) != 0;
  cfg.trace_own_iface = (c & 4U) != 0;
  cfg.session = kSession;
  return cfg;
}

Params params_of(std::uint8_t c) {
  Params p = default_params();
  p.trace.enable = (c & 2U) != 0;
  const unsigned console = (c >> 3U) & 3U;
  p.bus.console_bus = console == 3 ? 0 : console;
  return p;
}

class Harness {
 public:
  explicit Harness(std::uint8_t config) : box_(params_of(config), 0, config_of(config)), cfg_(config_of(config)) {
    model_.rest();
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
        if ((ctl & 1U) != 0) push(node_frame(false, true));
        if ((ctl & 2U) != 0) push(node_frame(true, true));
        if (c == 0) {
          for (unsigned k = 0; k < extra; ++k) extra_frame(r);
        }
        const Box::TxBatch& tx = box_.step(now, rx_.data(), rx_count_);
        check(now, tx);
        for (std::size_t i = 0; i < tx.count; ++i) {
          if (tx.frames[i].id == proto::kIdMasterCmd) last_cmd_cycle_ = box_.outputs().status.cycle;
        }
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
    if (std::getenv("CUTBOX_FUZZ_VERBOSE") != nullptr) {
      std::fprintf(stderr, "box: %zu cycles: BOOT %zu IDLE %zu ENGAGE %zu ACTIVE %zu FAULT %zu\n", cycles_,
                   state_cycles_[0], state_cycles_[1], state_cycles_[2], state_cycles_[3], state_cycles_[4]);
    }
  }

 private:
  std::uint8_t slave_bus() const { return cfg_.shared_bus ? kBusMaster : kBusSlave; }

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
    // What the box may act on: an intact request on the console interface for
    // this Session (the Seq rules are the core's; this is the necessary condition).
    proto::OperatorView o;
    if (f.iface == box_.console_iface() && proto::decode_operator(f, &o) == Integrity::kOk &&
        o.session == box_.session()) {
      op_reset_ = op_reset_ || o.request == RequestKind::kReset;
      op_engage_ = op_engage_ || o.request == RequestKind::kEngage;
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
    CanFrame f;
    proto::encode_operator(o, model_.op_counter, &f);
    if (variant != 1) ++model_.op_counter;
    f.iface = iface;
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
    if ((kind & 0x08U) != 0) fix_crc(f);
    push_extra(f);
  }

  void extra_frame(fuzz::Reader& r) {
    const std::uint8_t kind = r.u8();
    const bool slave = (kind & 0x08U) != 0;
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
        push_extra(f);
        break;
      }
      case 3: {
        CanFrame f = node_frame(slave, true);
        const proto::MessageDef& def = proto::message(slave ? Msg::kSlaveState : Msg::kMasterState);
        const std::size_t si = 2U + r.u8() % (def.signal_count - 2U);
        proto::put_raw(f.data.data(), def.signals[si], r.u32());
        fix_crc(f);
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
        box_.set_bus_health(b & 1U, h);
        loop_.overruns_total += b >> 4U;
        box_.set_loop_stats(loop_);
        break;
      }
      case 5: {
        CanFrame f = node_frame(slave, true);
        const std::uint8_t own = f.iface;
        f.iface = static_cast<std::uint8_t>(r.u8() & 3U);
        if (f.iface == own) f.iface = static_cast<std::uint8_t>((own + 1U) & 3U);
        push_extra(f);
        break;
      }
      case 6: {
        CanFrame f = last_of(slave);
        const std::size_t at = 3U + r.u8() % (f.len - 3U);
        f.data[at] = static_cast<std::uint8_t>(f.data[at] ^ (r.u8() | 1U));
        fix_crc(f);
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
                     f.id == proto::kIdBoxTrace,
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
      if (v.page == 0) {
        FUZZ_CHECK(v.event == st.event && v.fault_sub == st.fault_sub, "status page 0 event / sub-code");
      } else {
        FUZZ_CHECK(v.session == box_.session() && v.console_seq == st.console_seq &&
                       v.console_seq_valid == st.console_seq_valid,
                   "status page 1: Session / Seq");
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

  void check(std::uint64_t now, const Box::TxBatch& tx) {
    const Params& p = box_.core().params();
    const Params::Limits& lim = p.limits;
    const Outputs& out = box_.outputs();
    const Status& st = out.status;
    const bool running = st.state == State::kEngage || st.state == State::kActive;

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

  Box box_;
  BoxConfig cfg_;
  LoopStats loop_;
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
