// Fuzz target: the whole rig (host_tools/sim/bench.h): the box in the daemon's
// cycle (rtos_shim/box_cycle.h) on two loopback ports, both device nodes with
// their plants, a scripted hand moving the master; the input decides what
// goes wrong on the buses and in time. Where fuzz_box.cc drives Box::step()
// with arbitrary frames from models of its own, this one keeps the nodes real
// (the device contract of host_tools/sim/device_node.h) and attacks the
// cycle: frames lost or corrupted in either direction, nodes and the box
// switched off, cycles that end late, bus faults and refused sends. Checked
// after every box cycle:
//   - a MASTER_CMD and a SLAVE_CMD went out, decodable, finite, within the
//     force and torque limits (one quantization step), zero with Enable = 0;
//   - between two enabled commands of a device, no force or torque step above
//     its rate limit x the core's dt;
//   - outside ENGAGE and ACTIVE every command is Enable = 0 and zero;
//   - a node that starts applying starts within one rate step of zero (no lunge);
//   - the status cycle counts box cycles (one per cycle);
//   - the supervisor never attempted an illegal transition.
//
// The input: one configuration byte, then chunks of two bytes (ctl, arg).
//   config  bit 0  both nodes on a 20 ms watchdog (else the device contract's)
//           bit 1  BOX_TRACE on (trace.enable; no trace port: counted, dropped)
//   ctl     bits 0-2 what, bits 3-7 ticks - 1 (1..32 periods it lasts):
//     0  nothing: the ticks run clean
//     1  a request: arg bits 0-2 its kind (6, 7: not in the table), bits 3-4 mode
//     2  the nodes' frames lost on the way to the box: arg bit 0 master, bit 1 slave
//     3  one frame of a node corrupted: arg bit 0 slave, else master; the
//        next byte is the byte to change, the one after the XOR (0: 0x01)
//     4  the box's frames lost on the way to the nodes: arg bit 0 master, bit 1 slave
//     5  the cycle that runs next ends late by arg x 50 us
//     6  a bus fault on the master (arg bit 0 clear) or slave port: bit 1
//        bus-off, bit 2 error-passive, bit 3 a controller problem, bits 4-7
//        sends refused (the count)
//     7  off: arg bit 0 the master node, bit 1 the slave node, bit 2 the box
//        (its loop stops; what reached its ports is dropped)
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "fuzz_support.h"
#include "plant/scripted_operator.h"
#include "sim/bench.h"

namespace cutbox {
namespace {

using proto::CanFrame;

constexpr std::size_t kMaxTicks = 4000;  ///< per input: 4 s simulated
const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);

plant::TimedPath hand_path() {
  plant::LineReference ref;
  ref.start = kMasterStart;
  ref.heading_rad = 0.0;
  ref.speed_mps = 0.03;
  ref.length_m = 0.25;
  ref.t_start_s = 0.05;
  return plant::TimedPath::from_line(ref);
}

sim::BenchSetup setup_of(std::uint8_t config) {
  sim::BenchSetup s;
  s.params.trace.enable = (config & 2U) != 0;
  if ((config & 1U) != 0) {
    s.node_watchdog_ms = 20;
  }
  s.box.session = 0xF022BE4C40000001ULL;
  s.path = hand_path();
  s.master_start = kMasterStart;
  return s;
}

class Harness {
 public:
  explicit Harness(std::uint8_t config) : b_(setup_of(config)) {
    b_.to_box = [this](CanFrame& f) { return to_box(f); };
    b_.to_node = [this](CanFrame& f) { return (lose_to_ & (f.iface == kBusSlave ? 2U : 1U)) == 0; };
  }

  void run(fuzz::Reader& r) {
    while (!r.empty() && ticks_ < kMaxTicks) {
      const std::uint8_t ctl = r.u8();
      const std::uint8_t arg = r.u8();
      const std::size_t n = 1U + (ctl >> 3U);
      switch (ctl & 7U) {
        case 1: {
          const auto kind = static_cast<RequestKind>(arg & 7U);
          const auto mode = static_cast<Mode>((arg >> 3U) & 3U);
          b_.request(kind, mode);
          break;
        }
        case 2:
          lose_from_ = arg & 3U;
          break;
        case 3:
          corrupt_ = (arg & 1U) != 0 ? 2 : 1;
          corrupt_at_ = r.u8();
          corrupt_xor_ = r.u8();
          if (corrupt_xor_ == 0) corrupt_xor_ = 1;
          break;
        case 4:
          lose_to_ = arg & 3U;
          break;
        case 5:
          b_.end_cycle_late(static_cast<std::uint64_t>(arg) * 50U);
          break;
        case 6: {
          LoopbackPort& p = (arg & 1U) != 0 ? b_.port_s : b_.port_m;
          p.set_bus_off((arg & 2U) != 0);
          p.set_error_passive((arg & 4U) != 0);
          if ((arg & 8U) != 0) p.inject_controller_problem();
          p.refuse_sends(arg >> 4U);
          break;
        }
        case 7:
          b_.master_on = (arg & 1U) == 0;
          b_.slave_on = (arg & 2U) == 0;
          b_.box_on = (arg & 4U) == 0;
          break;
        default:
          break;
      }
      for (std::size_t i = 0; i < n && ticks_ < kMaxTicks; ++i) {
        tick();
      }
      // Each condition lasts for its chunk only.
      lose_from_ = 0;
      lose_to_ = 0;
      corrupt_ = 0;
      b_.master_on = b_.slave_on = b_.box_on = true;
      for (LoopbackPort* p : {&b_.port_m, &b_.port_s}) {
        p->set_bus_off(false);
        p->set_error_passive(false);
      }
    }
    if (std::getenv("CUTBOX_FUZZ_VERBOSE") != nullptr) {
      const BoxCounters& k = b_.box.counters();
      std::fprintf(stderr,
                   "bench: %zu ticks, %llu box cycles: BOOT %zu IDLE %zu ENGAGE %zu ACTIVE %zu FAULT %zu; "
                   "rx_bad %u %u, faults seen %zu\n",
                   ticks_, static_cast<unsigned long long>(b_.box_cycles), state_cycles_[0], state_cycles_[1],
                   state_cycles_[2], state_cycles_[3], state_cycles_[4], k.rx_bad[2], k.rx_bad[3], faults_);
    }
  }

 private:
  bool to_box(CanFrame& f) {
    const bool slave = f.iface == kBusSlave;
    if ((lose_from_ & (slave ? 2U : 1U)) != 0) {
      return false;
    }
    if (corrupt_ == (slave ? 2 : 1) && f.len > 0) {
      f.data[corrupt_at_ % f.len] ^= corrupt_xor_;
      corrupt_ = 0;
    }
    return true;
  }

  void tick() {
    b_.tick();
    ++ticks_;
    for (const sim::CycleRecord& c : b_.records) {
      check(c);
    }
    b_.records.clear();
    const Core& core = b_.box.core();
    FUZZ_CHECK(core.illegal_transitions() == 0, "illegal transition %u -> %u",
               static_cast<unsigned>(core.first_illegal_transition().from),
               static_cast<unsigned>(core.first_illegal_transition().to));
  }

  void check(const sim::CycleRecord& c) {
    const Params::Limits& L = b_.params().limits;
    const double fq = 1e-4 * std::sqrt(3.0) + 1e-9;  // one quantization step of each force component
    const double mq = 1e-5 + 1e-12;
    const State st = c.status.state;
    const bool running = st == State::kEngage || st == State::kActive;
    FUZZ_CHECK(!have_prev_ || c.status.cycle == prev_cycle_ + 1U, "status cycle %u after %u",
               static_cast<unsigned>(c.status.cycle), static_cast<unsigned>(prev_cycle_));
    const bool have[2] = {c.have_master, c.have_slave};
    const proto::CommandView* cmd[2] = {&c.master, &c.slave};
    const bool applying[2] = {c.master_applying, c.slave_applying};
    const Vec4* applied[2] = {&c.master_applied, &c.slave_applied};
    for (int k = 0; k < 2; ++k) {
      FUZZ_CHECK(have[k], "cycle %u: no decodable %s", static_cast<unsigned>(c.status.cycle),
                 k == 0 ? "MASTER_CMD" : "SLAVE_CMD");
      const double fmax = k == 0 ? L.F_m_max_N : L.F_s_max_N;
      const double mmax = k == 0 ? L.M_m_max_Nm : L.M_s_max_Nm;
      const double frate = k == 0 ? L.F_m_rate_max_Nps : L.F_s_rate_max_Nps;
      const double mrate = k == 0 ? L.M_m_rate_max_Nmps : L.M_s_rate_max_Nmps;
      const Vec4& w = cmd[k]->wrench;
      const double fn = w.head<3>().norm();
      const double mz = std::abs(w(3));
      FUZZ_CHECK(w.allFinite() && fn <= fmax + fq && mz <= mmax + mq,
                 "cycle %u device %d: command |f| %g N, |mz| %g Nm above its limit",
                 static_cast<unsigned>(c.status.cycle), k, fn, mz);
      FUZZ_CHECK(cmd[k]->enable || w == Vec4::Zero(), "cycle %u device %d: Enable = 0 with a nonzero wrench",
                 static_cast<unsigned>(c.status.cycle), k);
      FUZZ_CHECK(running || (!cmd[k]->enable && w == Vec4::Zero()), "cycle %u device %d: a command in state %u",
                 static_cast<unsigned>(c.status.cycle), k, static_cast<unsigned>(st));
      if (have_prev_ && cmd[k]->enable && prev_enable_[k]) {
        const Vec4 d = w - prev_wrench_[k];
        for (int i = 0; i < 3; ++i) {
          FUZZ_CHECK(std::abs(d(i)) <= frate * c.dt_s + 2e-4, "cycle %u device %d: force step %g N in %g s",
                     static_cast<unsigned>(c.status.cycle), k, d(i), c.dt_s);
        }
        FUZZ_CHECK(std::abs(d(3)) <= mrate * c.dt_s + 2e-5, "cycle %u device %d: torque step %g Nm in %g s",
                   static_cast<unsigned>(c.status.cycle), k, d(3), c.dt_s);
      }
      if (applying[k] && !was_applying_[k]) {
        const Vec4& v = *applied[k];
        bool step = std::abs(v(3)) > mrate * c.dt_s + 2e-5;
        for (int i = 0; i < 3; ++i) {
          step = step || std::abs(v(i)) > frate * c.dt_s + 2e-4;
        }
        FUZZ_CHECK(!step, "cycle %u: node %d started applying %g N at once (a lunge)",
                   static_cast<unsigned>(c.status.cycle), k, v.head<3>().norm());
      }
      was_applying_[k] = applying[k];
      prev_enable_[k] = cmd[k]->enable;
      prev_wrench_[k] = w;
    }
    have_prev_ = true;
    prev_cycle_ = c.status.cycle;
    ++state_cycles_[std::min<std::size_t>(static_cast<std::size_t>(st), state_cycles_.size() - 1)];
    if (st == State::kFault && prev_state_ != State::kFault) ++faults_;
    prev_state_ = st;
  }

  sim::Bench b_;
  std::size_t ticks_ = 0;
  unsigned lose_from_ = 0;  ///< bit 0 master, bit 1 slave
  unsigned lose_to_ = 0;
  int corrupt_ = 0;  ///< 1 master, 2 slave: its next frame
  std::uint8_t corrupt_at_ = 0;
  std::uint8_t corrupt_xor_ = 1;
  bool have_prev_ = false;
  std::uint32_t prev_cycle_ = 0;
  bool prev_enable_[2] = {false, false};
  Vec4 prev_wrench_[2] = {Vec4::Zero(), Vec4::Zero()};
  bool was_applying_[2] = {false, false};
  std::array<std::size_t, 5> state_cycles_{};
  State prev_state_ = State::kBoot;
  std::size_t faults_ = 0;
};

}  // namespace
}  // namespace cutbox

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  cutbox::fuzz::Reader r(data, size);
  const std::uint8_t config = r.u8();
  // On the heap: the rig holds the box, two nodes and two ports (a few hundred kB).
  auto h = std::make_unique<cutbox::Harness>(config);
  h->run(r);
  return 0;
}
