// Fuzz target: Box::step() driven by arbitrary frame sequences, with the
// output invariants asserted every cycle.
//
// The input is a sequence of chunks; each chunk is one or more box cycles:
//   ctl  bit 0  the harness sends a MASTER_STATE from its master model (valid
//               CRC, counter +1) each cycle of the chunk
//        bit 1  the same for the slave
//        bit 2  the master's deadman is pressed
//        bits 3-4  time step: 0, 1 nominal period; 2 next byte x period/16;
//               3 back in time by next byte x 10 us
//        bits 5-7  extra frames in the chunk's first cycle (0..7), each:
//               kind & 3 == 0  OPERATOR_CMD (valid E2E): next byte b: request
//                              b & 3, mode (b >> 2) & 3, b & 0x10 new seq,
//                              b & 0x20 repeat the counter (stale)
//                        == 1  raw frame: id from a list by (kind >> 2) & 7,
//                              kind & 0x20 the message's length else next
//                              byte % 65, kind & 0x40 classic CAN, then the
//                              data; kind & 0x80 the harness fixes the CRC
//                           with id index 7 and kind & 0x80: no frame but
//                              bus health from the next byte b (bus b & 1,
//                              bus-off b & 2, error-passive b & 4, controller
//                              problem b & 8, failed sends b >> 4) and b >> 4
//                              more loop overruns, kept from then on
//                        == 2  the node model's frame with its counter moved
//                              by the next byte (0: a repeat, stale)
//                        == 3  the node model's frame with one signal
//                              (next byte) set to a raw value (next 4 bytes)
//   rep  bits 0-5  the chunk lasts 1 + (rep & 63) cycles
//        bit 6  perturb the node model first: next byte selects node, group
//               (pose, velocity, wrench, fault flag) and axis, next 4 bytes
//               the raw int32 value (persistent)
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
//     OPERATOR_CMD requesting RESET;
//   - IDLE -> ENGAGE only in a cycle that carried an intact engage request;
//     never BOOT/FAULT -> ENGAGE/ACTIVE directly;
//   - the box sends 2..8 intact frames, MASTER_CMD on bus 0 and SLAVE_CMD on
//     bus 1 first, carrying the outputs (within a quantisation step), the
//     state and the cycle number; the cycle number advances by one per step.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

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
constexpr std::size_t kRxCap = 80;  // beyond Box::kMaxRxPerCycle: the drop path

const Vec4 kMasterRest(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveRest(-0.05, 0.0, 0.02, 0.0);

struct Model {
  proto::StateView master;
  proto::StateView slave;
  std::uint8_t master_counter = 0;
  std::uint8_t slave_counter = 0;
  std::uint8_t op_counter = 0;
  std::uint8_t op_seq = 0;
  CanFrame last_master;
  CanFrame last_slave;

  void rest() {
    master = proto::StateView{};
    slave = proto::StateView{};
    master.state.pose = kMasterRest;
    slave.state.pose = kSlaveRest;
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
  DeviceState& d = (sel & 1U) != 0 ? m.slave.state : m.master.state;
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
    default:
      d.node_fault = (raw & 1) != 0;
      d.node_fault_code = static_cast<std::uint8_t>((static_cast<std::uint32_t>(raw) >> 8U) & 0xFFU);
      break;
  }
}

class Harness {
 public:
  Harness() { model_.rest(); }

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
      model_.master.state.deadman = (ctl & 4U) != 0;
      for (std::size_t c = 0; c < count && cycles_ < kMaxCycles; ++c) {
        rx_count_ = 0;
        op_reset_ = false;
        op_engage_ = false;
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
      }
    }
    if (std::getenv("CUTBOX_FUZZ_VERBOSE") != nullptr) {
      std::fprintf(stderr, "box: %zu cycles: BOOT %zu IDLE %zu ENGAGE %zu ACTIVE %zu FAULT %zu\n", cycles_,
                   state_cycles_[0], state_cycles_[1], state_cycles_[2], state_cycles_[3], state_cycles_[4]);
    }
  }

 private:
  void push(const CanFrame& f) {
    if (rx_count_ < rx_.size()) rx_[rx_count_++] = f;
    // What the box may act on: an intact operator request (its counter is
    // the box's E2E state; intact is the necessary condition checked below).
    proto::OperatorView o;
    if (proto::decode_operator(f, &o) == Integrity::kOk) {
      op_reset_ = op_reset_ || o.request == RequestKind::kReset;
      op_engage_ = op_engage_ || o.request == RequestKind::kEngage;
    }
  }

  CanFrame node_frame(bool slave, bool advance) {
    proto::StateView& s = slave ? model_.slave : model_.master;
    std::uint8_t& ctr = slave ? model_.slave_counter : model_.master_counter;
    s.echo_cycle = last_cmd_cycle_;
    CanFrame f;
    proto::encode_state(slave ? Msg::kSlaveState : Msg::kMasterState, s, ctr, &f);
    f.iface = slave ? kBusSlave : kBusMaster;
    if (advance) ctr = static_cast<std::uint8_t>(ctr + 1U);
    (slave ? model_.last_slave : model_.last_master) = f;
    return f;
  }

  void extra_frame(fuzz::Reader& r) {
    static constexpr std::array<std::uint32_t, 8> kIds = {
        proto::kIdMasterCmd,   proto::kIdSlaveCmd,  proto::kIdMasterState, proto::kIdSlaveState,
        proto::kIdOperatorCmd, proto::kIdBoxStatus, proto::kIdBoxTrace,    0x555};
    const std::uint8_t kind = r.u8();
    switch (kind & 3U) {
      case 0: {
        const std::uint8_t b = r.u8();
        proto::OperatorView o;
        o.request = static_cast<RequestKind>(b & 3U);
        o.mode = static_cast<Mode>((b >> 2U) & 3U);
        if ((b & 0x10U) != 0) ++model_.op_seq;
        o.seq = model_.op_seq;
        CanFrame f;
        proto::encode_operator(o, model_.op_counter, &f);
        if ((b & 0x20U) == 0) ++model_.op_counter;
        f.iface = kBusMaster;
        push(f);
        break;
      }
      case 1: {
        if (((kind >> 2U) & 7U) == 7U && (kind & 0x80U) != 0) {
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
        CanFrame f;
        f.id = kIds[(kind >> 2U) & 7U];
        const std::size_t mi = proto::message_index(f.id);
        f.len = ((kind & 0x20U) != 0 && mi < proto::kMessageCount) ? proto::messages()[mi].len
                                                                   : static_cast<std::uint8_t>(r.u8() % 65U);
        f.fd = (kind & 0x40U) == 0;
        f.brs = f.fd;
        f.iface = static_cast<std::uint8_t>((kind >> 4U) & 1U);
        r.bytes(f.data.data(), f.len);
        if ((kind & 0x80U) != 0) fix_crc(f);
        push(f);
        break;
      }
      case 2: {
        const bool slave = ((kind >> 2U) & 1U) != 0;
        CanFrame f = slave ? model_.last_slave : model_.last_master;
        if (f.len == 0) f = node_frame(slave, false);
        f.data[2] = static_cast<std::uint8_t>(f.data[2] + r.u8());
        fix_crc(f);
        push(f);
        break;
      }
      default: {
        const bool slave = ((kind >> 2U) & 1U) != 0;
        CanFrame f = node_frame(slave, true);
        const proto::MessageDef& def = proto::message(slave ? Msg::kSlaveState : Msg::kMasterState);
        const std::size_t si = 2U + r.u8() % (def.signal_count - 2U);
        proto::put_raw(f.data.data(), def.signals[si], r.u32());
        fix_crc(f);
        push(f);
        break;
      }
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
          FUZZ_CHECK(st.state == State::kIdle && op_reset_, "FAULT left to state %u without a reset request",
                     static_cast<unsigned>(st.state));
        }
      }
      const bool was_running = prev_status_.state == State::kEngage || prev_status_.state == State::kActive;
      if (running && !was_running) {
        FUZZ_CHECK(prev_status_.state == State::kIdle && st.state == State::kEngage && op_engage_,
                   "entered %u from %u without an engage request", static_cast<unsigned>(st.state),
                   static_cast<unsigned>(prev_status_.state));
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

    have_prev_ = true;
    prev_now_ = now;
    prev_status_ = st;
    prev_master_ = out.master.wrench;
    prev_slave_ = out.slave.wrench;
  }

  Box box_;
  LoopStats loop_;
  Model model_;
  std::array<CanFrame, kRxCap> rx_{};
  std::size_t rx_count_ = 0;
  bool op_reset_ = false;
  bool op_engage_ = false;
  std::uint32_t last_cmd_cycle_ = 0;
  std::size_t cycles_ = 0;
  std::array<std::size_t, 5> state_cycles_{};
  bool have_prev_ = false;
  std::uint64_t prev_now_ = 0;
  Status prev_status_;
  Vec4 prev_master_ = Vec4::Zero();
  Vec4 prev_slave_ = Vec4::Zero();
};

}  // namespace
}  // namespace cutbox

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  cutbox::fuzz::Reader r(data, size);
  cutbox::Harness h;
  h.run(r);
  return 0;
}
