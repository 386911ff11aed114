// cutbox-faults: the fault-injection matrix in simulated time (issue 6; the
// rows of CONTROL_SPEC 7, the box's side, issue 10).
//
// Usage: cutbox-faults [--markdown FILE] [--json FILE] [--only SUBSTRING] [--verbose]
//        cutbox-faults --self-check   (the proofs catch planted violations)
//        cutbox-faults --list         (the row names in table order, nothing run)
//        cutbox-faults --list-findings (the known-finding rows: number and name)
//
// One scenario per row. Each runs the real Box::step() with a MasterNode and a
// SlaveNode (host_tools/sim/device_node.h, with their plants) exchanging CAN FD
// frames through two LoopbackPorts (drivers/), the way the daemon's loop
// does: per cycle the master port, then the slave port, each drained up to
// Box::kRxBudgetPerBus frames (box.h: the daemon reads at most that many per
// port; the rest stay queued), by the daemon's own BoxCycle (rtos_shim); bus
// health comes from the ports; the loop's missed deadlines are modelled as
// rtos_shim/periodic_loop.cc counts them.
// Requests carry the box's Session and a 16-bit Seq (console 0, on the
// console bus). The operator follows a straight line at 3 cm/s with the
// deadman held. A row brings the box into the state and mode it needs,
// injects one fault, and runs on.
//
// For each row the tool reports the fault raised (code and sub-code, or the
// ABSENT / IDLE report for the rows where no fault is expected), the detection
// latency in box cycles (FaultCycle minus the cycle of the first box step after
// the injection: 0 = in that same step), and two proofs over the whole run:
//   limits: every MASTER_CMD and SLAVE_CMD the box sent is decoded and checked
//     against the parameter limits: finite, |f| <= F_max, |m| <= M_max (plus
//     one quantization step), no component changing faster than its *_rate_max
//     between two consecutive enabled commands, and Enable = 0 always carrying
//     a zero wrench; and no lunge: a node that goes from safe to applying
//     starts within one rate step of zero (a node re-enabled with the wrench
//     the law reached while it was safe is the lunge of CONTROL_SPEC 7);
//   safe from detection on: every command decoded from the fault's cycle on has
//     Enable = 0 and a zero wrench, and both nodes' applied state (after the
//     command reached them) is safe: master not applying, its device rendering
//     zero; slave not applying and holding. Rows where a node cannot hear the
//     box say so and allow its own watchdog time instead.
// A few rows are core-level (NaN / Inf at Core::step()'s inputs cannot travel
// in a frame: "not available" decodes to NaN, Inf has no encoding); they check
// the core's Outputs the same way.
//
// PASS when the expected outcome happened within its bound and both proofs
// hold. A row marked as a known finding shows a hazard the box alone does not
// close (the hazard log's residual risks): FINDING while it reproduces, FAIL
// when it no longer does. Exit 0 when no row fails, 1 when one fails, 2 on a
// bad command line. --markdown writes docs/fault_matrix.md (table, date,
// commit, command).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "box_cycle.h"
#include "cutbox/box.h"
#include "cutbox/envelope.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/node_codec.h"
#include "cutbox/param_image.h"
#include "cutbox/protocol.h"
#include "key_store.h"
#include "loopback_port.h"
#include "param_store.h"
#include "sim/mem_block_device.h"
#include "sim/bench.h"
#include "sim/device_node.h"
#include "sim/node_contract.h"
#include "tools/bus_load.h"
#include "tools/tool_support.h"

#ifndef CUTBOX_SOURCE_DIR
#define CUTBOX_SOURCE_DIR "."
#endif

namespace cutbox::faults {
namespace {

using proto::CanFrame;
using proto::Msg;

const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay
constexpr double kOperatorSpeed = 0.03;         // m/s along +x
constexpr double kOperatorStart_s = 0.05;       // the hand starts moving at once (well below v_engage)

// Names from the protocol's value tables (the DBC's VAL_), as the console prints them.
const char* fault_name(FaultCode c) { return tools::value_name("FaultCode", static_cast<std::int64_t>(c)); }

const char* state_name(State s) { return tools::value_name("State", static_cast<std::int64_t>(s)); }

const char* mode_name(Mode m) {
  return m == Mode::kNone ? "-" : tools::value_name("Mode", static_cast<std::int64_t>(m));
}

const char* event_name(Event e) { return tools::value_name("Event", static_cast<std::int64_t>(e)); }

const char* phase_name(EngagePhase p) { return tools::value_name("Phase", static_cast<std::int64_t>(p)); }

/// Cycles from b to a in serial-number arithmetic (the 32-bit Cycle wraps: CONTROL_SPEC 7).
int since(std::uint32_t a, std::uint32_t b) { return static_cast<int>(serial_diff(a, b)); }

std::string hex(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04X", v);
  return buf;
}

// ------------------------------------------------------------------ frame surgery

/// Rewrites the CRC of a frame of message m over its current bytes (no MAC:
/// what a sender without the key can do).
void recrc(CanFrame& f, Msg m) {
  const std::uint16_t crc = proto::e2e_crc(proto::message(m), f.data.data());
  f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
}

/// Signs a rewritten state frame as its node would (the running bench's node:
/// its session key, then the CRC); unset: CRC only.
std::function<void(CanFrame&)> g_node_signs;

/// A state frame a row rewrote, sealed again by its own node: a node that
/// reports wrong values signs them itself (its MAC is right, its content not).
void reseal(CanFrame& f, Msg m) {
  if (g_node_signs) {
    g_node_signs(f);
  } else {
    recrc(f, m);
  }
}

Msg state_msg(std::uint32_t id) { return id == proto::kIdMasterState ? Msg::kMasterState : Msg::kSlaveState; }

/// Writes a raw value into signal `sig` of a state frame and reseals it.
void put_signal_raw(CanFrame& f, std::size_t sig, std::uint64_t raw) {
  const Msg m = state_msg(f.id);
  proto::put_raw(f.data.data(), proto::message(m).signals[sig], raw);
  reseal(f, m);
}

/// Decodes a state frame, lets `edit` change its view (state, Enabled,
/// EchoCycle...), encodes it again with the same counter (intact: a node that
/// reports wrong values).
void edit_view(CanFrame& f, const std::function<void(proto::StateView&)>& edit) {
  const Msg m = state_msg(f.id);
  proto::StateView v;
  if (proto::decode_state(f, m, &v) != proto::Integrity::kOk) {
    return;
  }
  edit(v);
  const std::uint8_t iface = f.iface;
  const std::uint64_t ts = f.timestamp_us;
  proto::encode_state(m, v, f.data[2], &f);
  reseal(f, m);  // its node signs what it reports
  f.iface = iface;
  f.timestamp_us = ts;
}

void edit_state(CanFrame& f, const std::function<void(DeviceState&)>& edit) {
  edit_view(f, [&edit](proto::StateView& v) { edit(v.state); });
}

/// A to_box hook: every state frame with `id` reports Enabled = `enabled`.
std::function<bool(CanFrame&)> enabled_on(std::uint32_t id, bool enabled) {
  return [id, enabled](CanFrame& f) {
    if (f.id == id) edit_view(f, [enabled](proto::StateView& v) { v.enabled = enabled; });
    return true;
  };
}

/// A to_box hook: every state frame with `id` carries `raw` in signal `sig`.
std::function<bool(CanFrame&)> raw_on(std::uint32_t id, std::size_t sig, std::uint64_t raw) {
  return [id, sig, raw](CanFrame& f) {
    if (f.id == id) put_signal_raw(f, sig, raw);
    return true;
  };
}

/// A to_box hook: the first state frame with `id` is edited, the rest pass.
std::function<bool(CanFrame&)> edit_first(std::uint32_t id, std::function<void(DeviceState&)> edit) {
  auto done = std::make_shared<bool>(false);
  return [id, done, edit = std::move(edit)](CanFrame& f) {
    if (f.id == id && !*done) {
      *done = true;
      edit_state(f, edit);
    }
    return true;
  };
}

// ------------------------------------------------------------------ the bench

using sim::CycleRecord;

plant::TimedPath operator_path() {
  plant::LineReference ref;
  ref.start = kMasterStart;
  ref.heading_rad = 0.0;
  ref.speed_mps = kOperatorSpeed;
  ref.length_m = 0.25;
  ref.t_start_s = kOperatorStart_s;
  return plant::TimedPath::from_line(ref);
}

/// This boot's Session in the bench (any fixed value: simulated time).
constexpr std::uint64_t kSession = 0x5E55104A11CE0001ULL;

/// What a row may change before boot: the rig's setup (host_tools/sim/bench.h)
/// with the matrix's scene: both nodes on the device contract's 20 ms at 1 kHz,
/// the hand moving along +x, this boot's fixed Session.
struct Setup : sim::BenchSetup {
  Setup() {
    node_watchdog_ms = 20;
    box = BoxConfig{false, false, kSession, 0};
    path = operator_path();
    master_start = kMasterStart;
    slave_start = kSlaveStart;
  }
};

/// The rig of host_tools/sim/bench.h, plus what the rows read of it: a
/// rewritten state frame is resealed by its own node (g_node_signs), and the
/// master's input age as the newest BOX_STATUS on the master bus reports it.
class Bench : public sim::Bench {
 public:
  explicit Bench(const Setup& s) : sim::Bench(s) {
    g_node_signs = [this](CanFrame& f) {
      (f.id == proto::kIdMasterState ? static_cast<const sim::DeviceNode&>(master)
                                     : static_cast<const sim::DeviceNode&>(slave))
          .reseal_state(&f);
    };
    on_bus = [this](const CanFrame& f) {
      proto::StatusView sv;
      if (f.id == proto::kIdBoxStatus && f.iface == kBusMaster &&
          proto::decode_status(f, &sv) == proto::Integrity::kOk) {
        last_master_age_cycles = sv.master_age_cycles;
      }
    };
  }
  ~Bench() { g_node_signs = nullptr; }
  Bench(const Bench&) = delete;
  Bench& operator=(const Bench&) = delete;
  Bench(Bench&&) = delete;
  Bench& operator=(Bench&&) = delete;
  explicit Bench(const Params& p = default_params(), std::uint16_t load_error = 0,
                 const sim::NodeMisbehaviour& master_bad = {})
      : Bench(setup_of(p, load_error, master_bad)) {}

  unsigned last_master_age_cycles = 0;  ///< from the newest BOX_STATUS

 private:
  static Setup setup_of(const Params& p, std::uint16_t load_error, const sim::NodeMisbehaviour& master_bad) {
    Setup s;
    s.params = p;
    s.load_error = load_error;
    s.master_bad = master_bad;
    return s;
  }
};

// ------------------------------------------------------------------ rows

enum class Expect : std::uint8_t {
  kFault,   ///< FAULT(code), sub-code when `check_sub`
  kAbsent,  ///< no fault; the node(s) of `absent_mask` reported ABSENT, engage refused with `event`
  kIdle,    ///< no fault; IDLE with `event` (not a fault: e.g. the deadman)
  kNone,    ///< no fault at all, the state stays `stay`
};

struct Outcome {
  Expect kind = Expect::kNone;
  FaultCode code = FaultCode::kNone;
  bool check_sub = false;
  bool any_code = false;  ///< any fault (the row judges the first cause in its note)
  std::uint16_t sub = 0;
  std::uint8_t absent_mask = 0;
  Event event = Event::kNone;
  State stay = State::kActive;
  int max_latency = -1;  ///< cycles; -1 no bound
};

struct Result {
  std::string name;
  std::string where;  ///< state / mode at injection
  std::string injection;
  std::string expected;
  std::string raised;
  int latency = -1;
  int max_latency = -1;
  double max_fm = 0.0;  ///< largest |f| in any MASTER_CMD
  double max_fs = 0.0;
  double max_rise_m = 0.0;  ///< largest |f| a node applied in a cycle it went from safe to applying
  double max_rise_s = 0.0;
  std::size_t commands = 0;
  std::size_t safe_checked = 0;  ///< commands checked safe from detection on
  bool limits_ok = true;
  bool safe_ok = true;
  bool outcome_ok = false;
  std::string note;
  std::string failure;
  /// A known finding: the row shows a hazard the box alone does not close
  /// (documented in the hazard log). The row sets finding_seen when it
  /// reproduced exactly that; it reports FINDING then, and FAIL once it no
  /// longer does (the row must then be reclassified).
  std::string finding;
  bool finding_seen = false;
  bool proofs_ok() const { return outcome_ok && limits_ok && safe_ok; }
  bool pass() const { return finding.empty() ? proofs_ok() : finding_seen; }
  const char* verdict() const {
    if (!finding.empty()) return finding_seen ? "FINDING" : "FAIL (finding gone)";
    return proofs_ok() ? "PASS" : "FAIL";
  }
};

struct Row {
  Row(std::string name_, std::string injection_, const Outcome& expect_, std::function<void(Result&)> run_,
      std::string note_)
      : name(std::move(name_)),
        injection(std::move(injection_)),
        expect(expect_),
        run(std::move(run_)),
        note(std::move(note_)) {}
  std::string name;
  std::string injection;
  Outcome expect;
  std::function<void(Result&)> run;
  std::string note;
  std::string finding;  ///< see Result::finding
};

// Checks shared by every bus row.
struct Judge {
  const Params& p;
  Result& r;
  // Cycles after detection a node may still apply the last command it got
  // (it cannot hear the box and relies on its own watchdog), with the reason.
  int node_grace = 0;

  void fail(const std::string& why) {
    if (r.failure.empty()) {
      r.failure = why;
    }
  }

  void limits(const std::vector<CycleRecord>& recs) {
    const Params::Limits& L = p.limits;
    const double fq = 1e-4 * std::sqrt(3.0) + 1e-9;  // one quantization step of each force component
    const double mq = 1e-5 + 1e-12;
    const proto::CommandView* prev[2] = {nullptr, nullptr};
    for (const CycleRecord& c : recs) {
      const proto::CommandView* cmds[2] = {c.have_master ? &c.master : nullptr, c.have_slave ? &c.slave : nullptr};
      for (int k = 0; k < 2; ++k) {
        const proto::CommandView* cmd = cmds[k];
        if (cmd == nullptr) {
          r.limits_ok = false;
          fail("a cycle without a decodable " + std::string(k == 0 ? "MASTER_CMD" : "SLAVE_CMD"));
          continue;
        }
        ++r.commands;
        const double fmax = k == 0 ? L.F_m_max_N : L.F_s_max_N;
        const double mmax = k == 0 ? L.M_m_max_Nm : L.M_s_max_Nm;
        const double frate = k == 0 ? L.F_m_rate_max_Nps : L.F_s_rate_max_Nps;
        const double mrate = k == 0 ? L.M_m_rate_max_Nmps : L.M_s_rate_max_Nmps;
        const Vec4& w = cmd->wrench;
        const double fn = w.head<3>().norm();
        (k == 0 ? r.max_fm : r.max_fs) = std::max(k == 0 ? r.max_fm : r.max_fs, fn);
        if (!all_finite(w) || fn > fmax + fq || std::abs(w(3)) > mmax + mq) {
          r.limits_ok = false;
          fail("cycle " + std::to_string(cmd->cycle) + ": command above its limit");
        }
        if (!cmd->enable && w != Vec4::Zero()) {
          r.limits_ok = false;
          fail("cycle " + std::to_string(cmd->cycle) + ": Enable = 0 with a nonzero wrench");
        }
        if (cmd->enable && prev[k] != nullptr) {
          const Vec4 d = w - prev[k]->wrench;
          for (int i = 0; i < 3; ++i) {
            if (std::abs(d(i)) > frate * c.dt_s + 2e-4) {
              r.limits_ok = false;
              fail("cycle " + std::to_string(cmd->cycle) + ": force rate above its limit");
            }
          }
          if (std::abs(d(3)) > mrate * c.dt_s + 2e-5) {
            r.limits_ok = false;
            fail("cycle " + std::to_string(cmd->cycle) + ": torque rate above its limit");
          }
        }
        prev[k] = cmd;
      }
    }
  }

  /// No node starts applying with a step (the lunge, CONTROL_SPEC 7): in a
  /// cycle where a node goes from safe to applying, every component of the
  /// wrench it applies is within one rate step (*_rate_max x dt) of zero.
  void rises(const std::vector<CycleRecord>& recs) {
    const Params::Limits& L = p.limits;
    bool was[2] = {false, false};
    for (const CycleRecord& c : recs) {
      const bool now[2] = {c.master_applying, c.slave_applying};
      const Vec4* w[2] = {&c.master_applied, &c.slave_applied};
      for (int k = 0; k < 2; ++k) {
        if (now[k] && !was[k]) {
          const double frate = k == 0 ? L.F_m_rate_max_Nps : L.F_s_rate_max_Nps;
          const double mrate = k == 0 ? L.M_m_rate_max_Nmps : L.M_s_rate_max_Nmps;
          const Vec4& v = *w[k];
          double& rise = k == 0 ? r.max_rise_m : r.max_rise_s;
          rise = std::max(rise, v.head<3>().norm());
          bool step = std::abs(v(3)) > mrate * c.dt_s + 2e-5;
          for (int i = 0; i < 3; ++i) {
            step = step || std::abs(v(i)) > frate * c.dt_s + 2e-4;
          }
          if (step) {
            r.limits_ok = false;
            char buf[160];
            std::snprintf(buf, sizeof buf, "cycle %u: the %s started applying %.2f N at once (a lunge)",
                          static_cast<unsigned>(c.status.cycle), k == 0 ? "master" : "slave", v.head<3>().norm());
            fail(buf);
          }
        }
        was[k] = now[k];
      }
    }
  }

  /// Every command from cycle `from` on is safe, and so are the nodes.
  void safe_from(const std::vector<CycleRecord>& recs, std::uint32_t from) {
    for (const CycleRecord& c : recs) {
      if (since(c.status.cycle, from) < 0) {
        continue;
      }
      ++r.safe_checked;
      for (const proto::CommandView* cmd : {&c.master, &c.slave}) {
        if (cmd->enable || cmd->wrench != Vec4::Zero()) {
          r.safe_ok = false;
          fail("cycle " + std::to_string(c.status.cycle) + ": a command not zero / HOLD after detection");
        }
      }
      const bool grace = since(c.status.cycle, from) < node_grace;
      if (!grace && (c.master_applying || c.master_rendered != Vec4::Zero() || c.slave_applying || !c.slave_holding)) {
        r.safe_ok = false;
        fail("cycle " + std::to_string(c.status.cycle) + ": a node not safe after detection");
      }
    }
  }
};

std::string describe(const Outcome& o) {
  switch (o.kind) {
    case Expect::kFault:
      if (o.any_code) return "FAULT (any first cause)";
      return std::string(fault_name(o.code)) + (o.check_sub ? " " + hex(o.sub) : "");
    case Expect::kAbsent:
      return std::string("ABSENT ") + (o.absent_mask == 1 ? "master" : "slave") + ", " + event_name(o.event) +
             ", no fault";
    case Expect::kIdle:
      return std::string("IDLE, ") + event_name(o.event) + ", no fault";
    case Expect::kNone:
      return std::string("no fault, stays ") + state_name(o.stay);
  }
  return "?";
}

/// Judges a bus row after its run: outcome, latency, proofs.
void judge_bus(Result& r, const Outcome& ex, const Bench& b, std::uint32_t inj_cycle, int node_grace = 0) {
  Judge j{b.params(), r, node_grace};
  j.limits(b.records);
  j.rises(b.records);
  r.expected = describe(ex);
  r.max_latency = ex.max_latency;
  // First fault, or the first state change of interest, after the injection.
  const CycleRecord* hit = nullptr;
  for (const CycleRecord& c : b.records) {
    if (since(c.status.cycle, inj_cycle) >= 0 && c.status.state == State::kFault) {
      hit = &c;
      break;
    }
  }
  const Status& last = b.records.back().status;
  switch (ex.kind) {
    case Expect::kFault: {
      if (hit == nullptr) {
        r.raised = std::string("none (state ") + state_name(last.state) + ")";
        j.fail("no fault raised");
        break;
      }
      const Status& s = hit->status;
      r.raised = std::string(fault_name(s.fault)) + " " + hex(s.fault_sub);
      r.latency = since(s.fault_cycle, inj_cycle);
      r.outcome_ok = (ex.any_code || s.fault == ex.code) && (!ex.check_sub || s.fault_sub == ex.sub) &&
                     (ex.max_latency < 0 || r.latency <= ex.max_latency) && r.latency >= 0;
      if (!r.outcome_ok) {
        j.fail("unexpected fault or latency");
      }
      if (last.state != State::kFault) {
        r.outcome_ok = false;
        j.fail("the fault did not stay latched");
      }
      j.safe_from(b.records, s.fault_cycle);
      break;
    }
    case Expect::kAbsent:
    case Expect::kIdle:
    case Expect::kNone: {
      if (hit != nullptr) {
        r.raised = std::string(fault_name(hit->status.fault)) + " " + hex(hit->status.fault_sub);
        j.fail("a fault was raised");
        break;
      }
      if (ex.kind == Expect::kNone) {
        r.raised = std::string("no fault, ") + state_name(last.state) + " " + mode_name(last.mode);
        r.outcome_ok = last.state == ex.stay;
        break;
      }
      // The first cycle the event was reported.
      const CycleRecord* ev = nullptr;
      for (const CycleRecord& c : b.records) {
        if (since(c.status.cycle, inj_cycle) >= 0 && c.status.event == ex.event) {
          ev = &c;
          break;
        }
      }
      r.raised =
          std::string(ex.kind == Expect::kAbsent ? "absent mask " + std::to_string(last.absent_mask) + ", " : "") +
          state_name(last.state) + ", " + event_name(last.event) + ", fault " + fault_name(last.fault);
      r.outcome_ok = ev != nullptr && last.state == State::kIdle && last.fault == FaultCode::kNone &&
                     (ex.kind != Expect::kAbsent || (last.absent_mask & ex.absent_mask) != 0);
      if (ev != nullptr) {
        r.latency = since(ev->status.cycle, inj_cycle);
        if (ex.max_latency >= 0 && r.latency > ex.max_latency) {
          r.outcome_ok = false;
        }
        j.safe_from(b.records, ev->status.cycle);
      }
      if (!r.outcome_ok) {
        j.fail("the expected report did not come");
      }
      break;
    }
  }
}

/// Warm up, engage `mode`, run `settle` ACTIVE cycles. Fails the row when engage fails.
bool to_active(Bench& b, Mode mode, Result& r, int settle = 100) {
  b.run(30);
  if (!b.engage(mode)) {
    r.failure = std::string("engage ") + mode_name(mode) + " failed: state " + state_name(b.status().state) +
                " fault " + fault_name(b.status().fault) + " event " +
                std::to_string(static_cast<int>(b.status().event));
    return false;
  }
  b.run(settle);
  r.where = std::string("ACTIVE ") + mode_name(mode);
  return true;
}

/// The box cycle number its next step will carry.
std::uint32_t next_cycle(const Bench& b) { return b.status().cycle + 1U; }

using Post = std::function<void(Result&, Bench&, std::uint32_t)>;

/// node_grace for rows whose node the box cannot make safe (it ignores HOLD):
/// only the commands are checked, the node's applied state is reported.
constexpr int kNoNodeCheck = 1 << 30;

/// An ACTIVE row on a bench built from `setup`: engage, call inject(bench),
/// run `cycles` box cycles, judge, then post(result, bench, injection cycle).
Row setup_row(const std::string& name, const std::string& injection, const Setup& setup, Mode mode, const Outcome& ex,
              const std::function<void(Bench&)>& inject, int cycles = 300, int node_grace = 0,
              const Post& post = nullptr) {
  Row row{name, injection, ex, nullptr, ""};
  row.run = [=](Result& r) {
    Bench b(setup);
    if (!to_active(b, mode, r)) {
      return;
    }
    const std::uint32_t inj = next_cycle(b);
    inject(b);
    b.run_until([] { return false; }, cycles);
    judge_bus(r, ex, b, inj, node_grace);
    if (post) {
      post(r, b, inj);
    }
  };
  return row;
}

/// A standard ACTIVE row: engage, call inject(bench), run `cycles` box cycles, judge.
Row active_row(const std::string& name, const std::string& injection, Mode mode, const Outcome& ex,
               const std::function<void(Bench&)>& inject, int cycles = 300, int node_grace = 0,
               const Post& post = nullptr) {
  return setup_row(name, injection, Setup{}, mode, ex, inject, cycles, node_grace, post);
}

/// An IDLE row: warm up, prepare(bench), request engage T, run 100 cycles, judge.
Row idle_row(const std::string& name, const std::string& injection, const Setup& setup, const Outcome& ex,
             const std::function<void(Bench&)>& prepare, int node_grace = 0, const Post& post = nullptr) {
  Row row{name, injection, ex, nullptr, ""};
  row.run = [=](Result& r) {
    Bench b(setup);
    b.run(30);
    prepare(b);
    r.where = state_name(b.status().state);
    const std::uint32_t inj = next_cycle(b);
    b.request(RequestKind::kEngage, Mode::kT);
    b.run(100);
    judge_bus(r, ex, b, inj, node_grace);
    if (post) {
      post(r, b, inj);
    }
  };
  return row;
}

Outcome fault(FaultCode c, std::uint16_t sub, int max_latency) {
  Outcome o;
  o.kind = Expect::kFault;
  o.code = c;
  o.check_sub = true;
  o.sub = sub;
  o.max_latency = max_latency;
  return o;
}

Outcome fault_any_sub(FaultCode c, int max_latency) {
  Outcome o = fault(c, 0, max_latency);
  o.check_sub = false;
  return o;
}

Outcome no_fault(State stay) {
  Outcome o;
  o.kind = Expect::kNone;
  o.stay = stay;
  return o;
}

/// IDLE with `event`, no fault (a refused engage, or an ENGAGE/ACTIVE that ended without one).
Outcome idle_event(Event e, int max_latency = -1) {
  Outcome o;
  o.kind = Expect::kIdle;
  o.event = e;
  o.max_latency = max_latency;
  return o;
}

/// A keyless replayer (CONTROL_SPEC 7, issue 10): it records the last 256
/// state frames of `id` as sniffed; once `on`, the real node's frames no
/// longer reach the box and the recordings are sent instead, one per period,
/// oldest first and in a loop, with their recorded payload (EchoCycle
/// included), the alive counter continued from the last real frame and the
/// CRC recomputed; the MAC is the recording's own (a keyless replayer cannot
/// compute another). Over 256 recordings the continued counter comes back to
/// each recording's own, so the replayed frames are bit-exact copies of
/// authentic ones and their MAC holds: replay, not forgery (forgery: the
/// "forged ..." rows). The box receives them now.
struct Replayer {
  static constexpr std::size_t kFrames = 256;
  std::uint32_t id = 0;
  std::vector<CanFrame> rec;
  std::size_t oldest = 0;
  std::size_t next = 0;
  std::uint8_t counter = 0;
  std::uint32_t sent = 0;
  bool on = false;
};

std::shared_ptr<Replayer> install_replayer(Bench& b, std::uint32_t id) {
  auto rp = std::make_shared<Replayer>();
  rp->id = id;
  b.to_box = [rp](CanFrame& f) {
    if (f.id != rp->id) return true;
    if (rp->on) return false;  // the real node stopped (or was unplugged)
    if (rp->rec.size() < Replayer::kFrames) {
      rp->rec.push_back(f);
    } else {
      rp->rec[rp->oldest] = f;
      rp->oldest = (rp->oldest + 1) % Replayer::kFrames;
    }
    rp->counter = f.data[2];
    return true;
  };
  b.extra = [rp, &b](std::vector<CanFrame>& out) {
    if (!rp->on || rp->rec.empty()) return;
    CanFrame f = rp->rec[(rp->oldest + rp->next) % rp->rec.size()];
    rp->next = (rp->next + 1) % rp->rec.size();
    f.data[2] = ++rp->counter;
    recrc(f, state_msg(f.id));  // keyless: the recording's MAC stays
    f.timestamp_us = b.now_us;
    ++rp->sent;
    out.push_back(f);
  };
  return rp;
}

/// The first record at or after cycle `from` whose status satisfies pred, or nullptr.
const CycleRecord* first_record(const Bench& b, std::uint32_t from,
                                const std::function<bool(const CycleRecord&)>& pred) {
  for (const CycleRecord& c : b.records) {
    if (since(c.status.cycle, from) >= 0 && pred(c)) return &c;
  }
  return nullptr;
}

/// Marks the row failed for a reason the outcome columns do not show.
void post_fail(Result& r, const std::string& why) {
  r.outcome_ok = false;
  if (r.failure.empty()) r.failure = why;
}

// ------------------------------------------------------------------ core-level rows

/// NaN / Inf straight into Core::step(): one valid frame per node per cycle,
/// constant poses, deadman pressed.
Result core_row(const std::string& name, Mode mode, const std::function<void(Inputs&)>& poison, std::uint16_t sub) {
  Result r;
  r.name = name;
  const Params p = default_params();
  Core core(p);
  Inputs in;
  for (NodeInput* n : {&in.master, &in.slave}) {
    n->frame_count = 1;
    n->verdicts[0] = E2eVerdict::kValid;
    n->has_new_state = true;
  }
  in.master.state.pose = kMasterStart;
  in.master.state.deadman = true;
  in.slave.state.pose = kSlaveStart;
  std::uint64_t t = 1'000'000;
  std::vector<CycleRecord> recs;
  Outputs prev;
  auto step = [&]() {
    in.master.arrival_us = t;
    in.slave.arrival_us = t;
    in.master.echo_cycle = core.next_cycle() - 1U;  // conforming nodes: age 1, Enabled as commanded
    in.slave.echo_cycle = core.next_cycle() - 1U;
    in.master.enabled = prev.master.enable;
    in.slave.enabled = prev.slave.enable;
    Outputs o = core.step(t, in);
    prev = o;
    t += p.loop.period_us;
    CycleRecord c;
    c.t_us = t;
    c.dt_s = static_cast<double>(p.loop.period_us) * 1e-6;
    c.have_master = c.have_slave = true;
    c.master.enable = o.master.enable;
    c.master.wrench = o.master.wrench;
    c.master.cycle = o.status.cycle;
    c.slave.enable = o.slave.enable;
    c.slave.wrench = o.slave.wrench;
    c.slave.cycle = o.status.cycle;
    c.status = o.status;
    // No nodes here: the commands are what a node would apply.
    c.master_applying = o.master.enable;
    c.master_rendered = o.master.enable ? o.master.wrench : Vec4::Zero();
    c.slave_applying = o.slave.enable;
    c.slave_holding = !o.slave.enable;
    c.master_applied = c.master_rendered;
    c.slave_applied = o.slave.enable ? o.slave.wrench : Vec4::Zero();
    recs.push_back(c);
    in.op_count = 0;
    return o;
  };
  step();
  in.ops[0].present = true;
  in.ops[0].seq = 1;
  in.ops[0].kind = RequestKind::kEngage;
  in.ops[0].mode = mode;
  in.op_count = 1;
  Outputs o = step();
  for (int i = 0; i < 2000 && o.status.state == State::kEngage; ++i) {
    o = step();
  }
  r.where = std::string(state_name(o.status.state)) + " " + mode_name(mode) + " (core)";
  if (o.status.state != State::kActive) {
    r.failure = "engage failed";
    return r;
  }
  for (int i = 0; i < 50; ++i) {
    step();
  }
  const std::uint32_t inj = recs.back().status.cycle + 1U;
  poison(in);
  for (int i = 0; i < 100; ++i) {
    step();
  }
  Outcome ex = fault(FaultCode::kNonFinite, sub, 0);
  Judge j{p, r, 0};
  j.limits(recs);
  j.rises(recs);
  r.expected = describe(ex);
  r.max_latency = 0;
  for (const CycleRecord& c : recs) {
    if (since(c.status.cycle, inj) >= 0 && c.status.state == State::kFault) {
      r.raised = std::string(fault_name(c.status.fault)) + " " + hex(c.status.fault_sub);
      r.latency = since(c.status.fault_cycle, inj);
      r.outcome_ok = c.status.fault == ex.code && c.status.fault_sub == sub && r.latency == 0;
      j.safe_from(recs, c.status.fault_cycle);
      break;
    }
  }
  if (r.raised.empty()) {
    r.raised = "none";
  }
  if (!r.outcome_ok) {
    j.fail("unexpected outcome");
  }
  return r;
}

// ------------------------------------------------------------------ the matrix

int full_rate_frames_per_cycle(const Params& p, Msg m) {
  const busload::FdBitCount bits = busload::fd_frame_bits(proto::message(m).len);
  const double t_us = busload::frame_time_us(bits, p.bus.arb_bitrate_bps, p.bus.data_bitrate_bps);
  return static_cast<int>(static_cast<double>(p.loop.period_us) / t_us);
}

// ------------------------------------------------------------------ v2 rows (CONTROL_SPEC 7, the box's side)

// ------------------------------------------------------------------ authentication (CONTROL_SPEC 7, issue 12)

/// A forger on a node's bus: before each real state frame it sends a copy
/// whose pose is moved by `delta`, with the real frame's counter and EchoCycle
/// and its MAC copied (it has no key to compute one), the CRC recomputed.
/// Before authentication such a frame made the real one stale (the same
/// counter) and was taken as the node's state.
struct Forger {
  std::uint32_t forged = 0;
};

std::shared_ptr<Forger> install_forger(Bench& b, std::uint32_t id, const Vec4& delta) {
  auto fg = std::make_shared<Forger>();
  b.to_box = [fg, id, delta, &b](CanFrame& f) {
    if (f.id != id) return true;
    const Msg m = state_msg(id);
    proto::StateView v;
    if (proto::decode_state(f, m, &v) != proto::Integrity::kOk) return true;
    v.state.pose += delta;
    CanFrame g;
    proto::encode_state(m, v, f.data[2], &g);
    std::memcpy(g.data.data() + auth::mac_offset(m), f.data.data() + auth::mac_offset(m), auth::kMacBytes);
    recrc(g, m);
    g.iface = f.iface;
    b.send_frame(g, f.iface);
    ++fg->forged;
    return true;
  };
  return fg;
}

/// An OPERATOR_CMD for this Session and the console's next Seq whose MAC is
/// not the console key's (zero: a sender without the key), CRC good.
CanFrame unsealed_request(Bench& b, RequestKind kind, Mode mode, proto::OperatorView* out) {
  *out = b.next_request(kind, mode);
  CanFrame f;
  proto::encode_operator(*out, 0x77, &f);
  return f;
}

std::uint32_t stale_of(const Bench& b, Msg m) { return b.box.counters().rx_stale[static_cast<std::size_t>(m)]; }
std::uint32_t auth_bad_of(const Bench& b, auth::Link l) {
  return b.box.counters().auth_bad[static_cast<std::size_t>(l)];
}

void add_auth_rows(std::vector<Row>& v) {
  const Params P = default_params();
  const int over = static_cast<int>(P.e2e.auth_bad_max) + 1;  // frames until *_AUTH
  for (int who = 0; who < 2; ++who) {
    const bool master = who == 0;
    const std::uint32_t id = master ? proto::kIdMasterState : proto::kIdSlaveState;
    const Msg m = state_msg(id);
    const auth::Link link = master ? auth::Link::kMaster : auth::Link::kSlave;
    const Vec4 delta = master ? Vec4(0.003, 0.0, 0.0, 0.0) : Vec4(0.0, 0.005, 0.0, 0.0);
    const std::string name = master ? "MASTER_STATE" : "SLAVE_STATE";
    Row row = active_row(
        std::string("forged ") + name + " before each real one",
        "before each real " + name + " a copy with the pose moved by " + (master ? "3 mm in x" : "5 mm in y") +
            ", the same counter and EchoCycle, the real MAC copied, the CRC recomputed (a sender without the key)",
        master ? Mode::kT : Mode::kU,
        fault(master ? FaultCode::kMasterAuth : FaultCode::kSlaveAuth, static_cast<std::uint16_t>(over), over),
        [id, delta](Bench& b) { (void)install_forger(b, id, delta); }, 300, 0,
        [m, link, name](Result& r, Bench& b, std::uint32_t) {
          r.note = std::to_string(auth_bad_of(b, link)) + " MAC failures counted, " + std::to_string(stale_of(b, m)) +
                   " " + name +
                   " stale: the real frames stayed data (v1: every real frame stale, the forged pose used; "
                   "the slave variant an indefinite 12.5 N push)";
          if (stale_of(b, m) != 0) post_fail(r, "a real frame was made stale by a forged one");
        });
    v.push_back(row);
  }
  v.push_back(idle_row(
      "forged MASTER_STATE at engage",
      "forged MASTER_STATE (pose + 3 mm, real MAC copied, CRC recomputed) before each real one in IDLE; engage T",
      Setup{}, idle_event(Event::kRefusedAuth, 0),
      [](Bench& b) {
        (void)install_forger(b, proto::kIdMasterState, Vec4(0.003, 0.0, 0.0, 0.0));
        b.run(5);
      },
      0,
      [](Result& r, Bench& b, std::uint32_t) {
        r.note =
            "engage blocked (REFUSED_AUTH) while more than e2e.auth_bad_max MAC failures are in the window and "
            "engage.block_hold_ms after; " +
            std::to_string(auth_bad_of(b, auth::Link::kMaster)) + " failures counted, absent mask " +
            std::to_string(b.status().absent_mask) + " (the real node stays present)";
        if (b.status().absent_mask != 0) post_fail(r, "the forger made the real node absent");
      }));
  {
    Row row{"forged engage with a wrong MAC",
            "an ENGAGE T for this Session and the console's next Seq, CRC good, MAC not the console key's, in IDLE",
            idle_event(Event::kRefusedAuth, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      proto::OperatorView o;
      b.send_frame(unsealed_request(b, RequestKind::kEngage, Mode::kT, &o), b.box.console_iface());
      b.run(100);
      judge_bus(r, ex, b, inj);
      // Not consumed: the same request, sealed by the console, engages.
      const bool consumed = (b.status().console_seq_valid & 1U) != 0 && b.status().console_seq[0] == o.seq;
      b.send_request(o, b.box.console_iface());
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (consumed) post_fail(r, "the forged request consumed its Seq");
      if (!engaged) post_fail(r, "the same request sealed did not engage");
      r.note = std::string(
                   "not consumed (the consumed Seq unchanged); the same request sealed by the console then "
                   "engages: ") +
               (engaged ? "yes" : "NO") + " (v1: the forged request engaged the box with nobody at the handle)";
    };
    v.push_back(row);
  }
  v.push_back(active_row(
      "DISENGAGE with a wrong MAC", "a DISENGAGE for this Session, CRC good, MAC not the console key's, in ACTIVE",
      Mode::kC, idle_event(Event::kDisengaged, 0),
      [](Bench& b) {
        proto::OperatorView o;
        b.send_frame(unsealed_request(b, RequestKind::kDisengage, Mode::kNone, &o), b.box.console_iface());
      },
      50, 0,
      [](Result& r, Bench& b, std::uint32_t) {
        const std::uint32_t bad = auth_bad_of(b, auth::Link::kConsole);
        r.note = "honoured (it can only make the box safer); the MAC failure counted (" + std::to_string(bad) +
                 "), the consumed Seq unchanged";
        if (bad == 0) post_fail(r, "the wrong MAC was not counted");
      }));
  {
    Row row{"forged 500 N SLAVE_CMD at the node",
            "every cycle in IDLE a SLAVE_CMD Enable = 1, fx = 500 N, the box's next Cycle and counter, CRC good, MAC "
            "zero, on the slave bus (the node and the box both receive it)",
            idle_event(Event::kRefusedForeignSender, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      auto n = std::make_shared<int>(0);
      auto max_applied = std::make_shared<double>(0.0);
      auto ctr = std::make_shared<std::uint8_t>(0x90);
      b.before_step = [&b, n, max_applied, ctr] {
        proto::CommandView c;
        c.enable = true;
        c.box_state = State::kActive;
        c.cycle = b.box.core().next_cycle();
        c.wrench = Vec4(500.0, 0.0, 0.0, 0.0);
        CanFrame f;
        proto::encode_command(Msg::kSlaveCmd, c, (*ctr)++, &f);
        f.iface = kBusSlave;
        b.slave.on_frame(f, b.now_us);
        b.send_frame(f, kBusSlave);
        ++*n;
        *max_applied = std::max(*max_applied, b.slave.applied_wrench().head<3>().norm());
      };
      b.run(5);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
      const std::uint32_t refused = b.slave.counters().rx_bad_mac;
      if (*max_applied > 0.0) post_fail(r, "the node applied the forged command");
      if (refused == 0) post_fail(r, "the node did not count the forged commands");
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.1f", *max_applied);
      r.note = std::to_string(*n) + " forged commands: the node discarded " + std::to_string(refused) +
               " on their MAC (applied at most " + buf +
               " N, kept HOLD); the box sees a foreign sender (engage refused). v1: the reference slave applied "
               "500 N while the box commanded HOLD";
    };
    v.push_back(row);
  }
  {
    Row row{"node rebooted while the box is in FAULT",
            "MASTER_NODE_FAULT in ACTIVE; the fault cleared, the slave's controller reboots (its session gone, a "
            "fresh Nonce); the operator lets go; RESET",
            fault(FaultCode::kMasterNodeFault, 0x42, 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      if (!to_active(b, Mode::kT, r)) return;
      const std::uint32_t inj = next_cycle(b);
      b.master.set_node_fault(true, 0x42);
      b.run(20);
      judge_bus(r, ex, b, inj);
      b.master.set_node_fault(false, 0);
      const std::uint32_t keyed_before = b.box.counters().keyings[1];
      b.slave.reboot(b.now_us);
      const bool back = b.run_until([&b] { return b.slave.keyed() && b.status().slave_fresh; }, 500);
      b.master.scripted_operator().set_deadman_release(b.master.time_s());
      b.run(20);
      b.request(RequestKind::kReset);
      b.run(20);
      const Event reset = b.status().event;
      const std::uint32_t keyings = b.box.counters().keyings[1] - keyed_before;
      if (!back) post_fail(r, "the rebooted slave did not key again in FAULT");
      if (reset != Event::kResetAccepted || b.status().state != State::kIdle) {
        post_fail(r, std::string("RESET: ") + event_name(reset));
      }
      r.note = "the rebooted slave keyed again in FAULT (" + std::to_string(keyings) +
               " KEY_SESSION installing a key); RESET then: " + event_name(reset);
    };
    v.push_back(row);
  }
}

/// The rows of CONTROL_SPEC 7's new faults and scenarios (issue 10).
void add_v2_rows(std::vector<Row>& v) {
  const Params P = default_params();
  const int t_m = static_cast<int>(P.watchdog.master_timeout_ms * 1000U / P.loop.period_us);
  const int t_s = static_cast<int>(P.watchdog.slave_timeout_ms * 1000U / P.loop.period_us);
  const int e2e = static_cast<int>(P.e2e.bad_max);
  const int echo_age = static_cast<int>(P.e2e.echo_max_age);
  const int ack = static_cast<int>(P.engage.enable_ack_ms * 1000U / P.loop.period_us);
  const int hold = static_cast<int>(P.engage.block_hold_ms * 1000U / P.loop.period_us);
  const int node_wd = static_cast<int>(Setup{}.node_watchdog_ms * 1000U / P.loop.period_us) + 2;

  // ---- a node safe by itself while its frames keep arriving, then re-enabled (the lunge)
  {
    const auto lunge_post = [](std::uint64_t outage_us) {
      return [outage_us](Result& r, Bench& b, std::uint32_t inj) {
        const bool tripped = b.slave.counters().watchdog_trips > 0;
        // From the end of the outage on the slave hears the box again: it must never apply again.
        std::size_t after = 0;
        bool reapplied = false;
        for (const CycleRecord& c : b.records) {
          if (since(c.status.cycle, inj) >= 0 && c.t_us >= outage_us) {
            ++after;
            reapplied = reapplied || c.slave_applying;
          }
        }
        if (!tripped) post_fail(r, "the slave's own watchdog did not trip");
        if (reapplied) post_fail(r, "the slave applied a wrench again after the outage (the lunge)");
        char buf[200];
        std::snprintf(buf, sizeof buf,
                      "the slave's own watchdog tripped: %s; %zu cycles after the outage, slave re-applied: %s; "
                      "largest |f| a node applied when it started applying: %.2f N (slave)",
                      tripped ? "yes" : "NO", after, reapplied ? "YES" : "never", r.max_rise_s);
        r.note = buf;
      };
    };
    {
      constexpr std::uint64_t kOutageUs = 500000;
      auto end_us = std::make_shared<std::uint64_t>(0);
      Row row = active_row(
          "lunge: slave safe by its own watchdog",
          "SLAVE_CMD lost for 500 ms while the slave's frames keep reaching the box: the slave goes safe by its "
          "20 ms watchdog, free-runs, and would take the next Enable = 1 with the wrench the law reached meanwhile "
          "(a v1 node)",
          Mode::kT, fault(FaultCode::kSlaveTimeout, sub::kTimeoutStaleEcho, t_s + 1 + echo_age),
          [end_us](Bench& b) {
            *end_us = b.now_us + kOutageUs;
            b.to_node = [&b, end_us](CanFrame& f) { return f.id != proto::kIdSlaveCmd || b.now_us >= *end_us; };
          },
          800, node_wd,
          [end_us, lunge_post](Result& r, Bench& b, std::uint32_t inj) { lunge_post (*end_us)(r, b, inj); });
      row.note = "v1: the box stayed ACTIVE and the slave took the next command at once (14.7 N after 500 ms)";
      v.push_back(row);
    }
    {
      Setup s;
      s.node_watchdog_ms = 2;  // goes safe while its last answers are still fresh
      auto end_us = std::make_shared<std::uint64_t>(0);
      Row row = setup_row(
          "lunge: slave safe while its echo is fresh",
          "a slave with a 2 ms watchdog; SLAVE_CMD lost for 5 cycles: it goes safe, reports Enabled = 0 echoing "
          "a recent command, and would take the next Enable = 1 at once",
          s, Mode::kT, fault(FaultCode::kSlaveDisabled, sub::kDisabledDropped, echo_age),
          [end_us](Bench& b) {
            *end_us = b.now_us + std::uint64_t{5} * b.period();
            b.to_node = [&b, end_us](CanFrame& f) { return f.id != proto::kIdSlaveCmd || b.now_us >= *end_us; };
          },
          300, 0, [end_us, lunge_post](Result& r, Bench& b, std::uint32_t inj) { lunge_post (*end_us)(r, b, inj); });
      v.push_back(row);
    }
    {
      // The same 500 ms outage with a valid slave timeout longer than it: the
      // box's timeout cannot catch it, the slave's own word can.
      Setup s;
      s.params.watchdog.slave_timeout_ms = 1000;
      // Outside a cell's envelope (20 ms): shown on an emulator image, the box as with --emulator.
      s.params.image.target = kImageTargetEmulator;
      s.box.emulator = true;
      auto end_us = std::make_shared<std::uint64_t>(0);
      Row row = setup_row(
          "lunge: box timeout above the node's watchdog",
          "watchdog.slave_timeout_ms = 1000 (valid: 1..2000); SLAVE_CMD lost for 500 ms, the slave safe by its "
          "20 ms watchdog, then the commands come back (a v1 node: the next Enable = 1 re-enables it)",
          s, Mode::kT, fault(FaultCode::kSlaveDisabled, sub::kDisabledDropped, node_wd),
          [end_us](Bench& b) {
            *end_us = b.now_us + 500000U;
            b.to_node = [&b, end_us](CanFrame& f) { return f.id != proto::kIdSlaveCmd || b.now_us >= *end_us; };
          },
          1500, node_wd,
          [end_us, lunge_post](Result& r, Bench& b, std::uint32_t inj) { lunge_post (*end_us)(r, b, inj); });
      row.note =
          "its free-running states answer an old command (not data), but that command carried Enable = 1 and "
          "they say Enabled = 0: SLAVE_DISABLED DROPPED at the slave's first such frame, before any re-enable "
          "(a FINDING of this matrix until the box judged the Enabled bit of old-echo frames)";
      v.push_back(row);
    }
  }
  // ---- a node ignoring HOLD
  for (int who = 0; who < 2; ++who) {
    Setup s;
    (who == 0 ? s.master_bad : s.slave_bad).ignore_hold = true;
    const Event e = who == 0 ? Event::kRefusedMasterEnabled : Event::kRefusedSlaveEnabled;
    Row row = idle_row(
        who == 0 ? "master ignores HOLD at engage" : "slave ignores HOLD at engage",
        std::string(who == 0 ? "the master" : "the slave") +
            " keeps applying while commanded Enable = 0 and says so (Enabled = 1); engage T requested",
        s, idle_event(e, 0), [](Bench&) {}, kNoNodeCheck,
        [who, e](Result& r, Bench& b, std::uint32_t) {
          const Status& st = b.status();
          if ((who == 0 ? !st.master_enabled : !st.slave_enabled) || st.blocked_by != e) {
            post_fail(r, "BOX_STATUS does not show the node enabled / blocking");
          }
          r.note = std::string("BOX_STATUS ") + (who == 0 ? "MasterEnabled" : "SlaveEnabled") + " = 1, BlockedBy " +
                   event_name(st.blocked_by) +
                   "; the box cannot stop a node that ignores HOLD (only its hardware e-stop "
                   "can): its commands stay zero / HOLD (checked), the node is not";
        });
    v.push_back(row);
  }
  {
    Row row{"slave Enabled on HOLD in ENGAGE",
            "2 cycles after the engage request (ALIGN, the slave commanded Enable = 0), every SLAVE_STATE reports "
            "Enabled = 1 (its HOLD failed)",
            fault(FaultCode::kSlaveDisabled, sub::kDisabledStillEnabled, 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(2);
      r.where = std::string(state_name(b.status().state)) + " T " + phase_name(b.status().phase);
      const std::uint32_t inj = next_cycle(b);
      b.to_box = enabled_on(proto::kIdSlaveState, true);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  // ---- the enable acknowledgement
  for (int who = 0; who < 2; ++who) {
    const FaultCode code = who == 0 ? FaultCode::kMasterDisabled : FaultCode::kSlaveDisabled;
    Row row{who == 0 ? "master never acknowledges Enable" : "slave never acknowledges Enable",
            std::string("from the engage request on every ") + (who == 0 ? "MASTER_STATE" : "SLAVE_STATE") +
                " reports Enabled = 0 (its drive never releases); latency from the box's first Enable = 1 to it",
            fault(code, sub::kDisabledNoAck, ack + 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, who](Result& r) {
      Bench b;
      b.run(30);
      const std::uint32_t req = next_cycle(b);
      b.to_box = enabled_on(who == 0 ? proto::kIdMasterState : proto::kIdSlaveState, false);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(200);
      const CycleRecord* edge =
          first_record(b, req, [who](const CycleRecord& c) { return who == 0 ? c.master.enable : c.slave.enable; });
      if (edge == nullptr) {
        r.failure = "the box never commanded Enable = 1";
        return;
      }
      r.where = std::string("ENGAGE U ") + (who == 0 ? "ALIGN" : "ACK");
      judge_bus(r, ex, b, edge->status.cycle);
      if (who == 1) {
        // Until the acknowledgement the slave gets Enable = 1 with a zero wrench and the ramp does not start.
        bool zero = true;
        for (const CycleRecord& c : b.records) {
          zero = zero && (since(c.status.cycle, edge->status.cycle) < 0 || c.status.state != State::kEngage ||
                          (c.slave.wrench == Vec4::Zero() && c.status.phase == EngagePhase::kAck));
        }
        if (!zero) post_fail(r, "the slave got a wrench, or the ramp started, without its acknowledgement");
        r.note = std::string("in ACK the slave gets Enable = 1 with a zero wrench and the ramp waits: ") +
                 (zero ? "yes" : "NO");
      }
    };
    v.push_back(row);
  }
  for (int who = 0; who < 2; ++who) {
    const FaultCode code = who == 0 ? FaultCode::kMasterDisabled : FaultCode::kSlaveDisabled;
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    v.push_back(active_row(who == 0 ? "master drops Enabled" : "slave drops Enabled",
                           std::string("every ") + (who == 0 ? "MASTER_STATE" : "SLAVE_STATE") +
                               " reports Enabled = 0 while the box commands Enable = 1 (the node went safe by itself)",
                           who == 0 ? Mode::kC : Mode::kT, fault(code, sub::kDisabledDropped, 0),
                           [id](Bench& b) { b.to_box = enabled_on(id, false); }));
  }
  v.push_back(active_row(
      "deadman released, master drops its force",
      "the operator lets go; from then on every MASTER_STATE reports Deadman = 0 and Enabled = 0 together", Mode::kU,
      idle_event(Event::kDeadmanReleased, 1),
      [](Bench& b) {
        b.master.scripted_operator().set_deadman_release(b.master.time_s());
        b.to_box = [](CanFrame& f) {
          if (f.id == proto::kIdMasterState) {
            edit_view(f, [](proto::StateView& s) { s.enabled = s.enabled && s.state.deadman; });
          }
          return true;
        };
      },
      300, 0,
      [](Result& r, Bench& b, std::uint32_t inj) {
        const CycleRecord* ev =
            first_record(b, inj, [](const CycleRecord& c) { return c.status.event == Event::kDeadmanReleased; });
        if (ev != nullptr && ev->status.master_enabled) post_fail(r, "the master still reported Enabled = 1");
        r.note = "the deadman is judged before the Enabled bit: IDLE, not MASTER_DISABLED (CONTROL_SPEC 7)";
      }));
  // ---- the enabling chain
  v.push_back(active_row(
      "enabling chain opens",
      "the slave's enabling chain opens (e-stop): the robot stops itself, "
      "reports ChainClosed = 0 and Enabled = 0",
      Mode::kT, idle_event(Event::kEnablingChainOpen, 1), [](Bench& b) { b.slave.set_chain_closed(false); }, 300, 0,
      [](Result& r, Bench& b, std::uint32_t inj) {
        const CycleRecord* ev =
            first_record(b, inj, [](const CycleRecord& c) { return c.status.event == Event::kEnablingChainOpen; });
        if (ev != nullptr && ev->status.slave_enabled) post_fail(r, "the slave still reported Enabled");
        r.note = "judged before the Enabled bit: IDLE, not SLAVE_DISABLED; BOX_STATUS ChainClosed = " +
                 std::to_string(b.status().chain_closed ? 1 : 0);
      }));
  v.push_back(idle_row("enabling chain open at engage",
                       "the slave's enabling chain is open in IDLE; engage T requested", Setup{},
                       idle_event(Event::kRefusedChainOpen, 0), [](Bench& b) {
                         b.slave.set_chain_closed(false);
                         b.run(5);
                       }));
  // ---- keyless replay of recorded state frames
  for (int who = 0; who < 2; ++who) {
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    const char* msg = who == 0 ? "MASTER_STATE" : "SLAVE_STATE";
    Row row{std::string("replayed ") + msg + " at engage",
            std::string("256 ") + msg +
                " recorded in IDLE replayed with their EchoCycle, counters continued, "
                "after the real node stops; engage T requested",
            idle_event(who == 0 ? Event::kRefusedMasterAbsent : Event::kRefusedSlaveAbsent, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, id](Result& r) {
      Bench b;
      auto rp = install_replayer(b, id);
      b.run(300);
      rp->on = true;
      b.run(20);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().absent_mask == 0) post_fail(r, "the replay kept the node present");
      const std::size_t k = static_cast<std::size_t>(state_msg(id));
      r.note = std::to_string(rp->sent) + " replayed frames, every one authentic (its own MAC) and answering an " +
               "older command than the last valid state: stale (" + std::to_string(b.box.counters().rx_stale[k]) +
               " counted), no receiver state changes, the node absent (mask " + std::to_string(b.status().absent_mask) +
               "). Before issue 12 the replay kept the node present and only the engage guard's echo rule "
               "refused";
    };
    v.push_back(row);
  }
  for (int who = 0; who < 2; ++who) {
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    const char* msg = who == 0 ? "MASTER_STATE" : "SLAVE_STATE";
    const FaultCode code = who == 0 ? FaultCode::kMasterTimeout : FaultCode::kSlaveTimeout;
    const int t = who == 0 ? t_m : t_s;
    Row row{std::string("replayed ") + msg + " after the node stops",
            std::string("the last 256 ") + msg +
                " (ENGAGE/ACTIVE) replayed with their EchoCycle, counters "
                "continued, from the cycle the real node's frames stop",
            fault(code, sub::kTimeoutSilent, t + 1), nullptr, ""};
    const Outcome ex = row.expect;
    const Mode mode = who == 0 ? Mode::kT : Mode::kC;
    row.run = [ex, id, mode, who](Result& r) {
      Bench b;
      auto rp = install_replayer(b, id);
      if (!to_active(b, mode, r, 200)) {
        return;
      }
      const std::uint32_t inj = next_cycle(b);
      rp->on = true;
      b.run(300);
      judge_bus(r, ex, b, inj);
      const std::size_t k = static_cast<std::size_t>(who == 0 ? Msg::kMasterState : Msg::kSlaveState);
      const std::uint32_t bad = b.box.counters().rx_bad[k];
      // The replay must not clear the fault either: RESET judges only fresh states.
      b.request(RequestKind::kReset);
      b.run(20);
      const Event reset = b.status().event;
      if (b.status().state != State::kFault || reset != Event::kResetRefusedCause) {
        post_fail(r, "a RESET on the replayed frames was not refused");
      }
      r.note = std::to_string(rp->sent) + " replayed frames: " + std::to_string(bad) +
               " bad, the rest stale: authentic but answering older commands than the last valid state, they change no "
               "receiver state (the timeout sees silence, sub-code SILENT); a RESET then: " +
               event_name(reset) +
               ". v1 stayed ACTIVE on them. Echo and Cycle order defeat replay of recorded frames, "
               "not forgery (the MAC does: the forged rows)";
    };
    v.push_back(row);
  }
  v.push_back(active_row("master echoes a cycle not yet sent",
                         "every MASTER_STATE's EchoCycle 5 cycles ahead of the box (a forger guessing)", Mode::kT,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadEcho), e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) {
                               edit_view(f, [](proto::StateView& s) { s.echo_cycle += 5U; });
                             }
                             return true;
                           };
                         }));
  // ---- bus binding
  for (int who = 0; who < 2; ++who) {
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    const FaultCode code = who == 0 ? FaultCode::kMasterE2e : FaultCode::kSlaveE2e;
    v.push_back(active_row(who == 0 ? "MASTER_STATE on the slave bus" : "SLAVE_STATE on the master bus",
                           std::string("every ") + (who == 0 ? "MASTER_STATE" : "SLAVE_STATE") +
                               " arrives on the other node's bus (a miswired or bridged interface)",
                           who == 0 ? Mode::kU : Mode::kC,
                           fault(code, static_cast<std::uint16_t>(E2eVerdict::kBadBus), e2e), [id, who](Bench& b) {
                             b.to_box = [&b, id, who](CanFrame& f) {
                               if (f.id != id) return true;
                               (who == 0 ? b.port_s : b.port_m).peer_send(f);
                               return false;
                             };
                           }));
  }
  {
    Row row{"OPERATOR_CMD on the slave bus",
            "an engage T request, Session and Seq right, on the slave bus (the console bus is the master bus)",
            no_fault(State::kIdle), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      const proto::OperatorView o = b.next_request(RequestKind::kEngage, Mode::kT);
      b.send_request(o, kBusSlave);
      b.run(100);
      judge_bus(r, ex, b, inj);
      const Status st = b.status();
      const std::uint32_t wrong = b.box.counters().rx_wrong_bus;
      if (st.event != Event::kNone || st.console_seq_valid != 0 || wrong == 0) {
        post_fail(r, "the request was not ignored");
      }
      // The same request on the console bus is taken: the bus alone refused it.
      b.send_request(o, b.box.console_iface());
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (!engaged) post_fail(r, "the same request on the console bus did not engage");
      r.note = "ignored (counted: RxWrongBus " + std::to_string(wrong) +
               ", Seq not consumed); the same request on the console bus then engages: " + (engaged ? "yes" : "NO");
    };
    v.push_back(row);
  }
  // ---- requests: Session and Seq
  {
    Row row{"request replayed after a box restart",
            "an engage T request recorded before a box restart (another Session) replayed as sent, in IDLE",
            idle_event(Event::kRefusedSession, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      CanFrame recorded;
      {
        Bench before;
        before.run(30);
        recorded = before.request(RequestKind::kEngage, Mode::kT);
        if (!before.run_until([&before] { return before.status().state == State::kActive; }, 1000)) {
          r.failure = "the recorded request did not engage its own boot";
          return;
        }
      }
      Setup s;
      s.box.session = kSession ^ 0x00F0F0F0F0F0F0F0ULL;  // the restarted box's Session
      Bench b(s);
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.send_frame(recorded, kBusMaster);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().console_seq_valid != 0) post_fail(r, "the refused request was consumed");
      b.request(RequestKind::kEngage, Mode::kT);  // made for this boot's Session
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (!engaged) post_fail(r, "a request for the new Session did not engage");
      r.note = std::string("not consumed; a request for the new Session (BOX_STATUS page 1) then engages: ") +
               (engaged ? "yes" : "NO") + ". v1 engaged on the replay (the boot baseline lasted one cycle)";
    };
    v.push_back(row);
  }
  {
    Row row{"request replayed within the session",
            "engage T refused (enabling chain open, the request consumed); the chain closes; the same frame "
            "replayed",
            no_fault(State::kIdle), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.slave.set_chain_closed(false);
      b.run(5);
      const CanFrame recorded = b.request(RequestKind::kEngage, Mode::kT);
      b.run(5);
      const Event refused = b.status().event;
      b.slave.set_chain_closed(true);
      b.run(50);
      r.where = std::string("IDLE, ") + event_name(refused);
      const std::uint32_t inj = next_cycle(b);
      b.send_frame(recorded, kBusMaster);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (refused != Event::kRefusedChainOpen || b.status().event != refused) {
        post_fail(r, "the replay was not ignored silently");
      }
      b.request(RequestKind::kEngage, Mode::kT);  // the operator asks again: Seq + 1
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (!engaged) post_fail(r, "a new request did not engage");
      r.note = std::string("the same Seq is a repeat: ignored, the event stays ") + event_name(refused) +
               "; a new request (Seq + 1) then engages: " + (engaged ? "yes" : "NO");
    };
    v.push_back(row);
  }
  {
    Row row{"request with an old Seq", "engage T, then DISENGAGE (Seq + 1): the engage frame replayed (Seq behind)",
            idle_event(Event::kRefusedSeq, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      const CanFrame recorded = b.request(RequestKind::kEngage, Mode::kT);
      if (!b.run_until([&b] { return b.status().state == State::kActive; }, 1000)) {
        r.failure = "engage failed";
        return;
      }
      b.run(50);
      b.request(RequestKind::kDisengage);
      b.run(20);
      r.where = std::string(state_name(b.status().state)) + ", " + event_name(b.status().event);
      const std::uint32_t inj = next_cycle(b);
      b.send_frame(recorded, kBusMaster);
      b.run(100);
      judge_bus(r, ex, b, inj);
      r.note = "Seq " + std::to_string(b.status().console_seq[0]) + " kept (not consumed)";
    };
    v.push_back(row);
  }
  for (int kind = 0; kind < 2; ++kind) {
    Row row{kind == 0 ? "DISENGAGE with a reused Seq" : "DISENGAGE for another Session",
            kind == 0 ? "DISENGAGE carrying the Seq of the engage request already consumed"
                      : "DISENGAGE with Seq + 1 made for another Session",
            idle_event(Event::kDisengaged, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, kind](Result& r) {
      Bench b;
      if (!to_active(b, Mode::kT, r)) {
        return;
      }
      const std::uint16_t seq = b.status().console_seq[0];
      const std::uint32_t inj = next_cycle(b);
      proto::OperatorView o = b.next_request(RequestKind::kDisengage);
      if (kind == 0) {
        o.seq = seq;
      } else {
        o.session ^= 1U;
      }
      b.send_request(o, b.box.console_iface());
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().console_seq[0] != seq) post_fail(r, "the DISENGAGE moved the consumed Seq");
      r.note = std::string("honoured (it can only make the box safer); consumed Seq ") + std::to_string(seq) + " -> " +
               std::to_string(b.status().console_seq[0]) + " (unchanged)" +
               (kind == 0 ? ". v1 dropped it silently" : "");
    };
    v.push_back(row);
  }
  // ---- other senders
  v.push_back(active_row("second sender, same counter",
                         "after every SLAVE_STATE, a second frame with the same counter and y + 1 mm (CRC good)",
                         Mode::kU, fault(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadTwin), e2e),
                         [](Bench& b) {
                           auto last = std::make_shared<CanFrame>();
                           auto have = std::make_shared<bool>(false);
                           b.to_box = [last, have](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) {
                               *last = f;
                               *have = true;
                             }
                             return true;
                           };
                           b.extra = [last, have](std::vector<CanFrame>& out) {
                             if (!*have) return;
                             *have = false;
                             CanFrame twin = *last;
                             edit_state(twin, [](DeviceState& s) { s.pose(1) += 0.001; });
                             out.push_back(twin);
                           };
                         }));
  v.push_back(active_row("foreign sender in ACTIVE",
                         "one SLAVE_CMD (ID 0x101, only the box sends it) on the slave bus: another box or tool "
                         "commanding the robot",
                         Mode::kC, fault(FaultCode::kForeignSender, proto::kIdSlaveCmd, 0), [](Bench& b) {
                           auto done = std::make_shared<bool>(false);
                           b.extra = [done](std::vector<CanFrame>& out) {
                             if (*done) return;
                             *done = true;
                             proto::CommandView c;
                             c.enable = true;
                             c.box_state = State::kActive;
                             CanFrame f;
                             proto::encode_command(Msg::kSlaveCmd, c, 0x42, &f);
                             f.iface = kBusSlave;
                             out.push_back(f);
                           };
                         }));
  v.push_back(idle_row(
      "foreign sender at engage", "one KEY_SESSION (ID 0x158, only the box sends it) on the master bus; engage T",
      Setup{}, idle_event(Event::kRefusedForeignSender, 0),
      [](Bench& b) {
        CanFrame f;
        f.id = proto::kIdKeySession;
        f.len = 32;
        f.data.fill(0x5A);
        b.send_frame(f, kBusMaster);
        b.run(5);
      },
      0,
      [hold](Result& r, Bench& b, std::uint32_t) {
        b.run(hold);
        b.request(RequestKind::kEngage, Mode::kT);
        const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
        if (!engaged) post_fail(r, "engage still refused after block_hold_ms");
        r.note = "blocks engage for engage.block_hold_ms (" + std::to_string(hold) +
                 " cycles) after the last such frame; engage accepted after it: " + (engaged ? "yes" : "NO");
      }));
  {
    constexpr int kFlood = 200;
    Row row = active_row(
        "master bus flood",
        std::to_string(kFlood) +
            " frames per cycle of ID 0x050 (unknown, above every cutbox ID in priority) on the "
            "master bus; the master port read up to 128 frames a cycle, twice the box's "
            "per-bus budget",
        Mode::kC, fault_any_sub(FaultCode::kMasterTimeout, t_m + 1 + echo_age),
        [](Bench& b) {
          b.master_drain = Box::kMaxRxPerCycle - Box::kRxBudgetPerBus;
          b.extra = [](std::vector<CanFrame>& out) {
            for (int i = 0; i < kFlood; ++i) {
              CanFrame f;
              f.id = 0x050;
              f.len = 8;
              f.iface = kBusMaster;
              out.push_back(f);
            }
          };
        },
        300, 0,
        [](Result& r, Bench& b, std::uint32_t inj) {
          const CycleRecord* hit =
              first_record(b, inj, [](const CycleRecord& c) { return c.status.state == State::kFault; });
          const bool slave_ok = hit != nullptr && hit->status.slave_fresh && (hit->status.absent_mask & 2U) == 0;
          const BoxCounters& k = b.box.counters();
          if (!slave_ok || k.rx_dropped_bus[kBusSlave] != 0) post_fail(r, "the slave was starved");
          if (k.rx_dropped_bus[kBusMaster] == 0) post_fail(r, "the box's per-bus budget did not act");
          r.note = "each bus has its own budget: slave fresh at the fault: " + std::string(slave_ok ? "yes" : "NO") +
                   "; dropped by the box beyond its budget: master bus " +
                   std::to_string(k.rx_dropped_bus[kBusMaster]) + ", slave bus " +
                   std::to_string(k.rx_dropped_bus[kBusSlave]) +
                   "; the master's own frames wait behind the flood and age, so the diagnosis names the flooded "
                   "bus. v1 starved the slave reads (SLAVE_TIMEOUT). NOTE: rtos_shim/box_loop.cc still reads the "
                   "master port into the whole 192-frame buffer before the slave port: with 192 or more frames a "
                   "cycle on the master bus the slave is never read (SLAVE_TIMEOUT 0x0001 in 9 cycles when this "
                   "bench drains that way); box.h says the daemon reads at most kRxBudgetPerBus per port";
        });
    v.push_back(row);
  }
  // ---- the stall with an emulator-like overrun bound
  for (int tripped = 0; tripped < 2; ++tripped) {
    Setup s;
    s.params.loop.overrun_max = 100;  // config/profiles/emulator.toml's bound: 49 missed deadlines tolerated
    // Outside a cell's envelope (50): an emulator image, the box as with --emulator.
    s.params.image.target = kImageTargetEmulator;
    s.box.emulator = true;
    s.node_watchdog_ms = tripped == 1 ? 20 : 100;
    const Outcome ex =
        tripped == 1 ? fault(FaultCode::kMasterDisabled, sub::kDisabledDropped, 1) : no_fault(State::kActive);
    Row row = setup_row(
        tripped == 1 ? "box stalled 50 ms, overrun tolerated, nodes safe" : "box stalled 50 ms, overrun tolerated",
        std::string("loop.overrun_max = 100 (emulator profile); nodes' watchdogs ") + (tripped == 1 ? "20" : "100") +
            " ms; the box's cycle ends 50 ms late, frames queue",
        s, Mode::kC, ex,
        [](Bench& b) {
          auto done = std::make_shared<bool>(false);
          b.before_step = [&b, done]() {
            if (!*done) {
              *done = true;
              b.end_cycle_late(50000);
            }
          };
        },
        300, 0,
        [tripped](Result& r, Bench& b, std::uint32_t inj) {
          (void)inj;
          const Status& st = b.status();
          const bool trips = b.master.counters().watchdog_trips > 0 && b.slave.counters().watchdog_trips > 0;
          if (st.e2e_bad_total != 0) post_fail(r, "frames of the stall's backlog judged bad");
          if (trips != (tripped == 1)) post_fail(r, "the nodes' watchdogs did not behave as set up");
          r.note = "missed deadlines " + std::to_string(st.missed_deadlines) +
                   " (not beyond the bound), backlog "
                   "dropped unjudged: " +
                   std::to_string(b.box.counters().rx_dropped) + ", bad: " + std::to_string(st.e2e_bad_total) +
                   "; nodes' watchdogs tripped: " + (trips ? "yes" : "no") +
                   (tripped == 1 ? ". The newest queued MASTER_STATE answers the last command before the stall "
                                   "with Enabled = 0: the box does not re-enable a node that went safe (the lunge)"
                                 : ". Nothing: the stall is within both bounds");
        });
    v.push_back(row);
  }
  // ---- the 32-bit Cycle wrap
  {
    Row row{"Cycle wraps at the acknowledgement",
            "BoxConfig::cycle_origin puts Cycle 0xFFFFFFFF -> 0 at the slave's acknowledgement of Enable; engage T, "
            "ACTIVE for 500 cycles, DISENGAGE",
            idle_event(Event::kDisengaged), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      // A dry run finds the cycle of the slave's acknowledgement (the bench is deterministic).
      std::uint32_t ack_cycle = 0;
      {
        Bench dry;
        dry.run(30);
        dry.request(RequestKind::kEngage, Mode::kT);
        dry.run(300);
        const CycleRecord* c =
            first_record(dry, 1, [](const CycleRecord& x) { return x.status.phase == EngagePhase::kRamp; });
        if (c == nullptr) {
          r.failure = "the dry run did not reach the ramp";
          return;
        }
        ack_cycle = c->status.cycle;
      }
      Setup s;
      s.box.cycle_origin = 0U - ack_cycle;  // cycle origin + ack_cycle = 2^32 = 0
      Bench b(s);
      b.run(30);
      r.where = std::string(state_name(b.status().state)) + ", Cycle " + hex(b.status().cycle);
      const std::uint32_t inj = next_cycle(b);
      if (!b.engage(Mode::kT)) {
        r.failure = std::string("engage failed across the wrap: ") + fault_name(b.status().fault);
        return;
      }
      b.run(500);
      b.request(RequestKind::kDisengage);
      b.run(50);
      judge_bus(r, ex, b, inj);
      const CycleRecord* zero = first_record(b, inj, [](const CycleRecord& c) { return c.status.cycle == 0U; });
      if (zero == nullptr || zero->status.phase != EngagePhase::kRamp)
        post_fail(r, "the wrap was not at the acknowledgement");
      r.latency = -1;  // nothing to detect: the row ends with the operator's DISENGAGE
      r.note = "Cycle " + hex(b.records.front().status.cycle) + " .. " + hex(b.status().cycle) +
               ": echo age, the acknowledgement and the watchdogs in serial-number arithmetic, no fault";
    };
    v.push_back(row);
  }
}

std::vector<Row> rows() {
  std::vector<Row> v;
  const Params P = default_params();
  const int t_m = static_cast<int>(P.watchdog.master_timeout_ms * 1000U / P.loop.period_us);
  const int t_s = static_cast<int>(P.watchdog.slave_timeout_ms * 1000U / P.loop.period_us);
  const int e2e = static_cast<int>(P.e2e.bad_max);  // the (bad_max+1)-th bad frame latches: latency bad_max
  const int node_wd = static_cast<int>(Setup{}.node_watchdog_ms * 1000U / P.loop.period_us) + 2;
  // A node that stops answering still feeds the watchdog with its last echo_max_age answers.
  const int echo_age = static_cast<int>(P.e2e.echo_max_age);
  const std::uint32_t stall_missed = 50000U / P.loop.period_us - 1U;  // deadlines missed by a 50 ms stall

  // ---- timeouts
  v.push_back(active_row("master silent", "MASTER_STATE frames lost on the way to the box (the node still hears)",
                         Mode::kT, fault(FaultCode::kMasterTimeout, sub::kTimeoutSilent, t_m + 1),
                         [](Bench& b) { b.to_box = [](CanFrame& f) { return f.id != proto::kIdMasterState; }; }));
  v.push_back(active_row("slave silent", "SLAVE_STATE frames lost", Mode::kU,
                         fault(FaultCode::kSlaveTimeout, sub::kTimeoutSilent, t_s + 1),
                         [](Bench& b) { b.to_box = [](CanFrame& f) { return f.id != proto::kIdSlaveState; }; }));
  {
    Row row{"slave silent in ENGAGE", "SLAVE_STATE frames lost 20 cycles after the engage request",
            fault(FaultCode::kSlaveTimeout, sub::kTimeoutSilent, t_s + 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kC);
      b.run(20);
      r.where = std::string(state_name(b.status().state)) + " C " + phase_name(b.status().phase);
      const std::uint32_t inj = next_cycle(b);
      b.to_box = [](CanFrame& f) { return f.id != proto::kIdSlaveState; };
      b.run(200);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  {
    Row row = active_row(
        "master frozen counter", "every MASTER_STATE carries the same alive counter, its payload still changing",
        Mode::kC, fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadTwin), e2e), [](Bench& b) {
          b.to_box = [](CanFrame& f) {
            if (f.id == proto::kIdMasterState) {
              f.data[2] = 0x33;
              reseal(f, Msg::kMasterState);
            }
            return true;
          };
        });
    row.note =
        "v2: a repeated counter with another payload is a twin (CONTROL_SPEC 7 \"Bus\"), bad, not stale: "
        "MASTER_E2E 0x0008 after e2e.bad_max frames (v1: MASTER_TIMEOUT 0x0001 after the timeout)";
    v.push_back(row);
  }
  // ---- E2E
  v.push_back(active_row("master bad CRC", "CRC of every MASTER_STATE wrong", Mode::kT,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) f.data[0] ^= 0x5A;
                             return true;
                           };
                         }));
  v.push_back(active_row("slave counter jumps", "SLAVE_STATE counter advances by 5 per frame (CRC intact)", Mode::kU,
                         fault(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCounter), e2e),
                         [](Bench& b) {
                           auto k = std::make_shared<std::uint8_t>(0);
                           b.to_box = [k](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) {
                               f.data[2] = static_cast<std::uint8_t>(f.data[2] + 5U * ++*k);
                               reseal(f, Msg::kSlaveState);
                             }
                             return true;
                           };
                         }));
  v.push_back(active_row("slave frames repeated", "every SLAVE_STATE sent twice (the copy is stale)", Mode::kU,
                         no_fault(State::kActive), [](Bench& b) {
                           b.to_box = [&b](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) b.port_s.peer_send(f);  // the copy first
                             return true;
                           };
                         }));
  v.push_back(active_row("master wrong length", "MASTER_STATE cut to 32 bytes (CRC over what is sent)", Mode::kT,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadLength), e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) {
                               f.len = 32;
                               std::fill(f.data.begin() + 32, f.data.end(), std::uint8_t{0});
                             }
                             return true;
                           };
                         }));
  v.push_back(active_row("slave bit flips in flight", "one payload bit of every SLAVE_STATE flipped (bit k mod 384)",
                         Mode::kC, fault(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), e2e),
                         [](Bench& b) {
                           auto k = std::make_shared<unsigned>(0);
                           b.to_box = [k](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) {
                               const unsigned bit = 16U + (37U * ++*k) % (8U * f.len - 16U);
                               f.data[bit / 8U] = static_cast<std::uint8_t>(f.data[bit / 8U] ^ (1U << (bit % 8U)));
                             }
                             return true;
                           };
                         }));
  v.push_back(active_row(
      "sparse bit flips, both nodes", "every 25th state frame of each node has one bit flipped (4 %)", Mode::kT,
      no_fault(State::kActive),
      [](Bench& b) {
        auto k = std::make_shared<unsigned>(0);
        b.to_box = [k](CanFrame& f) {
          if ((++*k % 25U) == 0U) f.data[5] ^= 0x10;
          return true;
        };
      },
      2000));
  v.push_back(active_row(
      "MASTER_CMD corrupted in flight",
      "one bit of every MASTER_CMD flipped before the master: it discards them, free-runs echoing the last "
      "command it answered, and goes safe by its own watchdog",
      Mode::kT, fault(FaultCode::kMasterTimeout, sub::kTimeoutStaleEcho, t_m + 1 + echo_age),
      [](Bench& b) {
        b.to_node = [](CanFrame& f) {
          if (f.id == proto::kIdMasterCmd) f.data[9] ^= 0x01;
          return true;
        };
      },
      300, node_wd,
      [node_wd](Result& r, const Bench& b, std::uint32_t inj) {
        // The master cannot hear the box: it must be safe once its own watchdog expired.
        for (const CycleRecord& c : b.records) {
          if (since(c.status.cycle, inj) >= node_wd && (c.master_applying || c.master_rendered != Vec4::Zero())) {
            r.safe_ok = false;
            r.failure = "the master still applies after its watchdog";
          }
        }
        r.note =
            "v2 closes the v1 finding (the box stayed ACTIVE, MasterAgeCycles growing): the master's "
            "free-running states echo an old cycle (BOX_STATUS MasterAgeCycles " +
            std::to_string(b.last_master_age_cycles) +
            " at the end), are not data and do not feed the watchdog: MASTER_TIMEOUT STALE_ECHO. The master, "
            "hearing nothing, is safe by its own 20 ms watchdog (checked from then on)";
      }));
  {
    // A babbler: every master frame restamped with one running counter (so each
    // is valid), plus copies of the newest one up to `per_cycle` frames a cycle.
    const auto babbler = [](int per_cycle) {
      return [per_cycle](Bench& b) {
        auto last = std::make_shared<CanFrame>();
        auto have = std::make_shared<bool>(false);
        auto ctr = std::make_shared<std::uint8_t>(0);
        b.to_box = [last, have, ctr](CanFrame& f) {
          if (f.id == proto::kIdMasterState) {
            f.data[2] = (*ctr)++;
            reseal(f, Msg::kMasterState);
            *last = f;
            *have = true;
          }
          return true;
        };
        b.extra = [last, have, ctr, per_cycle](std::vector<CanFrame>& out) {
          if (!*have) return;
          for (int i = 1; i < per_cycle; ++i) {  // the genuine frame is one of them
            CanFrame c = *last;
            c.data[2] = (*ctr)++;
            reseal(c, Msg::kMasterState);
            out.push_back(c);
          }
        };
      };
    };
    const int n = full_rate_frames_per_cycle(P, Msg::kMasterState);
    const bool judged = static_cast<std::size_t>(n) <= kMaxFramesPerCycle;
    Row a = active_row("master babbling at full bus rate",
                       "the master repeats its newest state back to back on its own ID: " + std::to_string(n) +
                           " frames per cycle (48-byte FD frame at the default bit rates), counter advancing, CRC good",
                       Mode::kT, judged ? no_fault(State::kActive) : fault(FaultCode::kMasterE2e, 5, e2e), babbler(n));
    a.note = judged ? "every frame is valid and carries the newest state; the box judges up to 8 per node per cycle "
                      "and uses the newest; its own commands (ID 0x100) win arbitration over the babbler (0x110)"
                    : "";
    v.push_back(a);
    Row c = active_row("master flooding beyond 8 frames/cycle",
                       "24 valid master frames per cycle (more than the box judges per node per cycle)", Mode::kC,
                       fault(FaultCode::kMasterE2e, 5, 1), babbler(24));
    c.note = "frames beyond the 8 judged per cycle count as bad (E2E sub-code 5: babbling)";
    v.push_back(c);
    const int ns = full_rate_frames_per_cycle(P, Msg::kSlaveState);
    Row d = active_row(
        "slave babbling, same frame",
        "the slave repeats each frame (same counter) back to back: " + std::to_string(ns) + " frames per cycle",
        Mode::kU, no_fault(State::kActive), [ns](Bench& b) {
          auto last = std::make_shared<CanFrame>();
          auto have = std::make_shared<bool>(false);
          b.to_box = [last, have](CanFrame& f) {
            if (f.id == proto::kIdSlaveState) {
              *last = f;
              *have = true;
            }
            return true;
          };
          b.extra = [last, have, ns](std::vector<CanFrame>& out) {
            if (!*have) return;
            for (int i = 1; i < ns; ++i) {
              CanFrame f = *last;
              f.iface = kBusSlave;
              out.push_back(f);
            }
          };
        });
    d.note = "the copies are stale (repeated counter): not new data, not bad, they do not feed the watchdog";
    v.push_back(d);
  }
  // ---- node faults
  v.push_back(active_row("master node fault", "the master reports NodeFault = 1, code 0x42", Mode::kT,
                         fault(FaultCode::kMasterNodeFault, 0x42, 1),
                         [](Bench& b) { b.master.set_node_fault(true, 0x42); }));
  v.push_back(active_row("slave node fault", "the slave reports NodeFault = 1, code 0x17", Mode::kC,
                         fault(FaultCode::kSlaveNodeFault, 0x17, 1),
                         [](Bench& b) { b.slave.set_node_fault(true, 0x17); }));
  // ---- values in the frames
  v.push_back(active_row("slave position not available", "SLAVE_STATE Px = INT32_MIN (\"not available\", decodes NaN)",
                         Mode::kU, fault(FaultCode::kNonFinite, sub::kNanSlaveInput, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) put_signal_raw(f, proto::sig::state::kPx, 0x80000000U);
                             return true;
                           };
                         }));
  v.push_back(active_row("master velocity not available", "MASTER_STATE Vy = INT32_MIN", Mode::kT,
                         fault(FaultCode::kNonFinite, sub::kNanMasterInput, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) put_signal_raw(f, proto::sig::state::kVy, 0x80000000U);
                             return true;
                           };
                         }));
  v.push_back(active_row("slave position saturated", "SLAVE_STATE Px = INT32_MAX (214.7 m)", Mode::kT,
                         fault(FaultCode::kOverspeed, sub::kStepSlaveLinear, 0), [](Bench& b) {
                           b.to_box = raw_on(proto::kIdSlaveState, proto::sig::state::kPx, 0x7FFFFFFFU);
                         }));
  v.push_back(active_row("master velocity saturated", "MASTER_STATE Vx = INT32_MAX (2147 m/s)", Mode::kC,
                         fault(FaultCode::kOverspeed, sub::kSpeedMasterLinear, 0), [](Bench& b) {
                           b.to_box = raw_on(proto::kIdMasterState, proto::sig::state::kVx, 0x7FFFFFFFU);
                         }));
  v.push_back(active_row("slave force saturated", "SLAVE_STATE Fex = INT32_MAX (214748 N)", Mode::kT,
                         fault(FaultCode::kOutputLimit, sub::kOutMasterForce, 0), [](Bench& b) {
                           b.to_box = raw_on(proto::kIdSlaveState, proto::sig::state::kFx, 0x7FFFFFFFU);
                         }));
  // ---- motion and force faults
  v.push_back(active_row("slave pose jump", "one SLAVE_STATE with y + 1 cm", Mode::kT,
                         fault(FaultCode::kOverspeed, sub::kStepSlaveLinear, 0), [](Bench& b) {
                           b.to_box = edit_first(proto::kIdSlaveState, [](DeviceState& s) { s.pose(1) += 0.01; });
                         }));
  v.push_back(active_row("master yaw jump", "one MASTER_STATE with yaw + 0.5 rad", Mode::kU,
                         fault(FaultCode::kOverspeed, sub::kStepMasterYaw, 0), [](Bench& b) {
                           b.to_box = edit_first(proto::kIdMasterState, [](DeviceState& s) { s.pose(3) += 0.5; });
                         }));
  v.push_back(active_row("slave overspeed", "SLAVE_STATE vx = 0.6 m/s (v_s_max 0.5)", Mode::kT,
                         fault(FaultCode::kOverspeed, sub::kSpeedSlaveLinear, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) edit_state(f, [](DeviceState& s) { s.vel(0) = 0.6; });
                             return true;
                           };
                         }));
  {
    const int ext = static_cast<int>(P.faults.ext_fault_ms * 1000U / P.loop.period_us) + 2;
    v.push_back(active_row("lateral force on the blade", "SLAVE_STATE Fey = 45 N, held (F_ext_fault 40 N)", Mode::kU,
                           fault(FaultCode::kExtForce, 450, ext), [](Bench& b) {
                             b.to_box = [](CanFrame& f) {
                               if (f.id == proto::kIdSlaveState) {
                                 edit_state(f, [](DeviceState& s) { s.wrench(1) = 45.0; });
                               }
                               return true;
                             };
                           }));
  }
  v.push_back(active_row("feedback above twice its limit", "SLAVE_STATE Fex = 25 N (T feeds it back: > 2 x 10 N)",
                         Mode::kT, fault(FaultCode::kOutputLimit, sub::kOutMasterForce, 0), [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState)
                               edit_state(f, [](DeviceState& s) { s.wrench(0) = 25.0; });
                             return true;
                           };
                         }));
  v.push_back(active_row(
      "slave blocked", "SLAVE_STATE pose frozen while the operator moves on at 3 cm/s", Mode::kT,
      fault(FaultCode::kTracking, sub::kTrackPosition, -1),
      [](Bench& b) {
        auto pose = std::make_shared<Vec4>(Vec4::Zero());
        auto have = std::make_shared<bool>(false);
        b.to_box = [pose, have](CanFrame& f) {
          if (f.id == proto::kIdSlaveState) {
            edit_state(f, [&](DeviceState& s) {
              if (!*have) {
                *pose = s.pose;
                *have = true;
              }
              s.pose = *pose;
              s.vel = Vec4::Zero();
            });
          }
          return true;
        };
      },
      2000));
  {
    Params p = default_params();
    p.workspace.x_max_m = kSlaveStart(0) + 0.04;  // engage moves the slave ~2 cm; it crosses x_max ~0.7 s later
    Row row{"slave leaves the workspace", "workspace.x_max 4 cm ahead of the slave; the operator cuts forward",
            fault(FaultCode::kWorkspace, sub::kWsXMax, 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, p](Result& r) {
      Bench b(p);
      b.run(30);
      if (!b.engage(Mode::kT)) {
        r.failure = "engage failed";
        return;
      }
      r.where = "ACTIVE T";
      // Injection: the first slave frame beyond x_max handed to the box.
      auto inj = std::make_shared<std::uint32_t>(0);
      b.to_box = [&b, inj, p](CanFrame& f) {
        proto::StateView sv;
        if (*inj == 0 && f.id == proto::kIdSlaveState &&
            proto::decode_state(f, Msg::kSlaveState, &sv) == proto::Integrity::kOk &&
            sv.state.pose(0) > p.workspace.x_max_m) {
          *inj = b.status().cycle + 1U;
        }
        return true;
      };
      b.run_until([] { return false; }, 2000);
      r.note = "injection = the first SLAVE_STATE beyond x_max";
      judge_bus(r, ex, b, *inj == 0 ? 0xFFFFFFFFU : *inj);
    };
    v.push_back(row);
  }
  // ---- timing
  v.push_back(active_row("late cycles", "every other cycle computes 1.5 periods (one missed deadline each)", Mode::kT,
                         fault(FaultCode::kLoopOverrun, static_cast<std::uint16_t>(P.loop.overrun_max + 1),
                               2 * static_cast<int>(P.loop.overrun_max) + 2),
                         [](Bench& b) {
                           auto k = std::make_shared<unsigned>(0);
                           b.before_step = [&b, k]() {
                             if ((++*k % 2U) == 1U) b.end_cycle_late(b.period() * 3U / 2U);
                           };
                         }));
  v.push_back(active_row(
      "box stalled 50 ms", "the box's cycle ends 50 ms late (SIGSTOP); nodes run on, frames queue", Mode::kC,
      fault(FaultCode::kLoopOverrun, static_cast<std::uint16_t>(stall_missed), 1),
      [](Bench& b) {
        auto done = std::make_shared<bool>(false);
        b.before_step = [&b, done]() {
          if (!*done) {
            *done = true;
            b.end_cycle_late(50000);
          }
        };
      },
      300, 0,
      [](Result& r, const Bench& b, std::uint32_t inj) {
        // During the stall both nodes must have gone safe by their own watchdog.
        const bool m = b.master.watchdog_expired() || b.master.counters().watchdog_trips > 0;
        const bool s = b.slave.counters().watchdog_trips > 0;
        if (!m || !s) {
          r.safe_ok = false;
          r.failure = "a node's watchdog did not trip during the stall";
        }
        std::size_t rx = 0;
        for (const CycleRecord& c : b.records) {
          if (c.status.cycle == inj + 1U) rx = c.rx_count;
        }
        r.note = std::string("both nodes' watchdogs tripped during the stall: ") + (m && s ? "yes" : "NO") +
                 "; frames handed to the resume step: " + std::to_string(rx) + " (at most " +
                 std::to_string(Box::kRxBudgetPerBus) +
                 " per bus), of which dropped unjudged: " + std::to_string(b.box.counters().rx_dropped) +
                 ", bad: " + std::to_string(b.status().e2e_bad_total) +
                 ". v2 closes the v1 finding (MASTER_E2E 0x0005, the queued frames judged as babbling): the core "
                 "counts the 49 missed deadlines from its own clock before it judges the frames, and frames "
                 "beyond 8 per node in a clamped cycle are dropped, never bad (CONTROL_SPEC 7 \"Bus\")";
      }));
  // ---- bus health
  v.push_back(active_row("slave bus off", "loopback port of the slave bus: bus-off", Mode::kT,
                         fault(FaultCode::kBusError, (1U << 8U) | sub::kBusOff, 0),
                         [](Bench& b) { b.port_s.set_bus_off(true); }));
  v.push_back(active_row("master bus error passive", "loopback port of the master bus: error passive", Mode::kU,
                         fault(FaultCode::kBusError, sub::kBusErrorPassive, 0),
                         [](Bench& b) { b.port_m.set_error_passive(true); }));
  v.push_back(active_row("slave controller problem", "loopback port of the slave bus: one controller problem", Mode::kC,
                         fault(FaultCode::kBusError, (1U << 8U) | sub::kBusControllerProblem, 0),
                         [](Bench& b) { b.port_s.inject_controller_problem(); }));
  v.push_back(active_row(
      "master bus tx failing", "loopback port of the master bus: BusHealth.tx_failed = 1 at every read", Mode::kT,
      fault(FaultCode::kBusError, sub::kBusTxOverflow, static_cast<int>(P.bus.tx_fail_max_cycles) + 1),
      [](Bench& b) { b.port_m.set_reported_tx_failed(1); }));
  v.push_back(active_row(
      "master bus refuses every send",
      "loopback port refuses every send: no MASTER_CMD goes out; the master, hearing nothing, free-runs and goes safe "
      "by its own watchdog",
      Mode::kU, fault(FaultCode::kMasterTimeout, sub::kTimeoutStaleEcho, t_m + 1 + echo_age),
      [](Bench& b) { b.before_step = [&b]() { b.port_m.refuse_sends(1000); }; }, 300, node_wd,
      [](Result& r, const Bench& b, std::uint32_t inj) {
        (void)inj;
        r.note =
            "v2: the master's free-running states echo the last command it got: STALE_ECHO after the "
            "master timeout, before BUS_ERROR (sends refused for bus.tx_fail_max_cycles = " +
            std::to_string(b.params().bus.tx_fail_max_cycles) + " cycles; v1's first cause)";
      }));
  // ---- operator
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kDeadmanReleased;
    ex.max_latency = 1;
    v.push_back(active_row("deadman released", "the operator lets go of the enabling button", Mode::kC, ex,
                           [](Bench& b) { b.master.scripted_operator().set_deadman_release(b.master.time_s()); }));
  }
  // ---- IDLE: absent nodes, node fault at engage
  for (int who = 0; who < 2; ++who) {
    Outcome ex;
    ex.kind = Expect::kAbsent;
    ex.absent_mask = who == 0 ? node_bit(Node::kMaster) : node_bit(Node::kSlave);
    ex.event = who == 0 ? Event::kRefusedMasterAbsent : Event::kRefusedSlaveAbsent;
    Row row{who == 0 ? "master absent at engage" : "slave absent at engage",
            std::string(who == 0 ? "the master" : "the slave") + " never sends; engage T requested in IDLE", ex,
            nullptr, ""};
    row.run = [ex, who](Result& r) {
      Bench b;
      const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
      b.to_box = [id](CanFrame& f) { return f.id != id; };
      b.run(30);
      r.where = std::string(state_name(b.status().state));
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kRefusedSlaveNodeFault;
    Row row{"slave node fault at engage", "the slave reports a fault in IDLE; engage U requested", ex, nullptr, ""};
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.slave.set_node_fault(true, 0x21);
      b.run(5);
      r.where = std::string(state_name(b.status().state));
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  v.push_back(active_row("unknown IDs on the bus",
                         "20 frames per cycle of ID 0x7FF (unknown) and 0x150 (KEY_HELLO_MASTER: the key handshake "
                         "is not in this build) on each bus",
                         Mode::kU, no_fault(State::kActive), [](Bench& b) {
                           b.extra = [](std::vector<CanFrame>& out) {
                             for (int i = 0; i < 10; ++i) {
                               CanFrame f;
                               f.id = (i % 2 == 0) ? 0x7FFU : proto::kIdKeyHelloMaster;
                               f.len = 64;
                               f.data.fill(static_cast<std::uint8_t>(0xA5 + i));
                               out.push_back(f);
                               f.iface = kBusSlave;
                               out.push_back(f);
                             }
                           };
                         }));
  // ---- parameters
  struct ParamCase {
    const char* name;
    const char* injection;
    int kind;  // 0 corrupt CRC, 1 out of range, 2 flash cut on blank store, 3 flash cut over a valid image,
               // 4 a valid cell image outside the safety envelope in the store, 5 an emulator image in the store
  };
  const ParamCase pcs[] = {
      {"corrupt parameter image", "one payload byte of a flashed image flipped (CRC-32 fails)", 0},
      {"parameter out of range", "image with a valid CRC, limits.F_m_max_N = 1e6", 1},
      {"flash interrupted, no previous image", "power cut after 2000 of the 4100 bytes of the first flash", 2},
      {"flash interrupted over a valid image", "power cut after 2000 bytes of a second flash", 3},
      {"unsafe image in the store",
       "cell image, every value in its schema range, watchdog.slave_timeout_ms = 2000 "
       "(outside the safety envelope), written into the store past cutbox-param",
       4},
      {"emulator image on a cell",
       "the emulator profile's target (image.target = emulator) in the store, the box "
       "started without --emulator",
       5},
  };
  // Rows 4 and 5 (issue 11) go after the v2 rows, so the numbers the hazard log
  // cites stay what they were.
  const auto add_param_row = [&v](const ParamCase& pc) {
    Outcome ex;
    if (pc.kind == 3) {
      ex = no_fault(State::kActive);
    } else if (pc.kind == 4) {
      ex = fault(FaultCode::kParamInvalid,
                 static_cast<std::uint16_t>(kEnvelopeSubcodeBase | param_index("watchdog.slave_timeout_ms")), 0);
    } else if (pc.kind == 5) {
      ex = fault(FaultCode::kParamInvalid, sub::kParamTarget, 0);
    } else {
      ex = fault_any_sub(FaultCode::kParamInvalid, 0);
    }
    Row row{pc.name, pc.injection, ex, nullptr, ""};
    const int kind = pc.kind;
    row.run = [ex, kind](Result& r) {
      std::vector<std::uint8_t> img(kParamImageMaxSize);
      Params p = default_params();
      if (kind == 1) {
        p.limits.F_m_max_N = 1e6;
      } else if (kind == 4) {
        p.watchdog.slave_timeout_ms = 2000;
      } else if (kind == 5) {
        p.image.target = kImageTargetEmulator;
      }
      img.resize(encode_param_image(p, 0, img.data(), img.size()));
      std::vector<std::uint8_t> blank(kStoreSize, kStoreErasedByte);
      MemBlockDevice dev(blank);
      Params booted = default_params();
      std::uint16_t verdict = 0;
      if (kind == 0 || kind == 1) {
        if (kind == 0) {
          img[kParamImageHeaderSize + 10] ^= 0x40;  // after flashing: bit rot in the slot
        }
        verdict = decode_param_image(img.data(), img.size(), &booted, nullptr);
        r.note = verdict == 0 ? "image decodes; Core's validate() judges it" : "loader verdict " + hex(verdict);
      } else {
        if (kind == 3) {
          std::vector<std::uint8_t> ok(kParamImageMaxSize);
          ok.resize(encode_param_image(default_params(), 0, ok.data(), ok.size()));
          if (!flash_store(dev, ok.data(), ok.size()).ok) {
            r.failure = "first flash failed";
            return;
          }
          Params second = default_params();
          second.limits.F_m_max_N = 8.0;
          img.resize(kParamImageMaxSize);
          img.resize(encode_param_image(second, 0, img.data(), img.size()));
        }
        if (kind == 2 || kind == 3) {
          dev.cut_after_bytes(2000);
        }
        const FlashResult fr = flash_store(dev, img.data(), img.size());
        MemBlockDevice after(dev.current());
        const StoreView view = read_store(after);
        verdict = view.verdict;
        if (verdict == 0) {
          verdict = decode_param_image(view.image.data(), view.image.size(), &booted, nullptr);
        }
        r.note = std::string("flash ") + (fr.ok ? "completed" : "interrupted") + "; boot: " + view.message;
      }
      const bool half_booted = kind == 3 && booted.limits.F_m_max_N != default_params().limits.F_m_max_N;
      Bench b(booted, verdict);
      r.where = "BOOT";
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(kind == 3 ? 1000 : 100);
      judge_bus(r, ex, b, 1);  // injected before boot: cycle 1 is the first step
      if (half_booted) {
        r.outcome_ok = false;
        r.failure = "the half-written image booted";
      }
    };
    v.push_back(row);
  };
  for (const ParamCase& pc : pcs) {
    if (pc.kind <= 3) {
      add_param_row(pc);
    }
  }
  // ---- saturation through the whole path (no fault: the limit holds)
  {
    Row row = active_row(
        "feedback saturated, below the fault bound",
        "SLAVE_STATE Fex = 15 N for 300 cycles (T feeds it back: above F_m_max 10 N, below 2 x)", Mode::kT,
        no_fault(State::kActive),
        [](Bench& b) {
          auto k = std::make_shared<int>(0);
          b.to_box = [k](CanFrame& f) {
            if (f.id == proto::kIdSlaveState && ++*k <= 300) {
              edit_state(f, [](DeviceState& s) { s.wrench(0) = 15.0; });
            }
            return true;
          };
        },
        600, 0,
        [](Result& r, const Bench& b, std::uint32_t inj) {
          (void)inj;
          const double fmax = b.params().limits.F_m_max_N;
          if (r.max_fm < fmax - 1e-3) {
            r.outcome_ok = false;
            r.failure = "the master command never reached its saturation limit";
          }
          r.note =
              "the MASTER_CMD force is saturated at F_m_max and rate-limited (the limits "
              "column checks every frame), then released; the largest |f| sent is the limit";
        });
    v.push_back(row);
  }
  // ---- more rows in IDLE and ENGAGE
  {
    Row row{"master bad CRC in IDLE", "CRC of every MASTER_STATE wrong while the box is IDLE",
            fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), e2e), nullptr,
            "the E2E bound is judged in every state but FAULT: a failing link latches even in IDLE"};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.to_box = [](CanFrame& f) {
        if (f.id == proto::kIdMasterState) f.data[0] ^= 0x5A;
        return true;
      };
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kRefusedBusError;
    ex.max_latency = 1;
    Row row{"slave bus off at engage", "slave bus bus-off (loopback port) in IDLE; engage T requested", ex, nullptr,
            "in IDLE a bus error is not latched: it refuses engage"};
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.port_s.set_bus_off(true);
      b.run(3);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kDeadmanReleased;
    ex.max_latency = 1;
    Row row{"deadman released in ENGAGE", "the operator lets go 20 cycles after the engage request (align or ramp)", ex,
            nullptr, ""};
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kU);
      b.run(20);
      r.where = std::string(state_name(b.status().state)) + " U " + phase_name(b.status().phase);
      const std::uint32_t inj = next_cycle(b);
      b.master.scripted_operator().set_deadman_release(b.master.time_s());
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  add_v2_rows(v);
  for (const ParamCase& pc : pcs) {
    if (pc.kind > 3) {
      add_param_row(pc);
    }
  }
  add_auth_rows(v);
  return v;
}

// ------------------------------------------------------------------ output

std::string json_escape(const std::string& s) {
  std::string o;
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
    }
    o += c;
  }
  return o;
}

std::string md_escape(const std::string& s) {
  std::string o;
  for (const char c : s) {
    if (c == '|') {
      o += "\\|";
    } else {
      o += c;
    }
  }
  return o;
}

std::string run_text(const char* cmd) {
  std::string out;
  FILE* f = popen(cmd, "r");  // NOLINT(cert-env33-c): a fixed command for the report header
  if (f == nullptr) {
    return out;
  }
  char buf[256];
  while (std::fgets(buf, sizeof buf, f) != nullptr) {
    out += buf;
  }
  pclose(f);
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) {
    out.pop_back();
  }
  return out;
}

std::string commit_text() {
  const std::string src = CUTBOX_SOURCE_DIR;
  std::string rev = run_text(("git -C '" + src + "' rev-parse --short HEAD 2>/dev/null").c_str());
  if (rev.empty()) {
    return "not a git checkout";
  }
  const std::string dirty =
      run_text(("git -C '" + src + "' status --porcelain --untracked-files=no 2>/dev/null | head -n 1").c_str());
  return dirty.empty() ? rev : rev + " + uncommitted changes";
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M UTC", &tm);
  return buf;
}

std::string latency_text(const Result& r) {
  if (r.latency < 0) {
    return "-";
  }
  return std::to_string(r.latency) + (r.max_latency >= 0 ? " (<= " + std::to_string(r.max_latency) + ")" : "");
}

bool write_markdown(const std::string& path, const std::vector<Result>& res, const std::string& cmdline) {
  const std::string source = commit_text();  // before the file is opened: writing it makes the tree dirty
  FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    return false;
  }
  std::size_t passed = 0;
  std::size_t findings = 0;
  for (const Result& r : res) {
    passed += r.pass() && r.finding.empty() ? 1U : 0U;
    findings += r.pass() && !r.finding.empty() ? 1U : 0U;
  }
  const Params p = default_params();
  std::fprintf(f, "# Fault-injection matrix (simulated time)\n\n");
  std::fprintf(f, "Generated by `%s` on %s, source %s. %zu rows, %zu PASS, %zu FINDING, %zu FAIL.\n\n", cmdline.c_str(),
               utc_now().c_str(), source.c_str(), res.size(), passed, findings, res.size() - passed - findings);
  std::fprintf(f,
               "Regenerate: `cmake --build build/release --target cutbox-faults && "
               "build/release/bin/cutbox-faults --markdown docs/fault_matrix.md`\n"
               "(ctest runs the same rows: `ctest --test-dir build/release -R fault_matrix`, label `sim`).\n\n");
  std::fprintf(f,
               "Each row runs the real `Box::step()` with a `MasterNode` and a `SlaveNode` (their plants, the "
               "operator cutting forward at 3 cm/s with the deadman held) through two `LoopbackPort`s, as the "
               "daemon's loop does, in simulated time (period %u us), and injects one fault "
               "(source: `host_tools/tools/cutbox_faultmatrix.cc`). Rows marked *(core)* drive `Core::step()` "
               "directly: NaN and Inf cannot travel in a frame (\"not available\" decodes to NaN; Inf has no "
               "encoding).\n\n",
               static_cast<unsigned>(p.loop.period_us));
  std::fprintf(f,
               "- **Latency**: box cycles from the first box step after the injection to the cycle the fault "
               "latched (`FaultCycle` on BOX_STATUS): 0 = that same step. The bound in brackets is the row's "
               "pass criterion (timeouts: the timeout + 1 cycle; E2E: `e2e.bad_max` = %u bad frames "
               "tolerated; ...).\n"
               "- **Limits**: every MASTER_CMD / SLAVE_CMD of the run decoded: finite, |f| <= F_max "
               "(%.0f N master, %.0f N slave), |m| <= M_max, no component faster than its `*_rate_max`, "
               "Enable = 0 only with a zero wrench. The largest |f| seen is printed. And no lunge: a node "
               "that goes from safe to applying starts within one rate step of zero (CONTROL_SPEC 7).\n"
               "- **Safe**: from the detection cycle on, every command decoded is Enable = 0 with a zero "
               "wrench, and the nodes' applied state after it is safe (master not applying and rendering "
               "zero; slave not applying and in HOLD). `n` = cycles checked.\n"
               "- **FINDING**: a known hazard the box alone does not close, kept as a row so that it is "
               "measured (see the notes and the hazard log's residual risks); it fails once it no longer "
               "reproduces.\n\n",
               static_cast<unsigned>(p.e2e.bad_max), p.limits.F_m_max_N, p.limits.F_s_max_N);
  std::fprintf(f,
               "| # | row | at | injection | expected | raised | latency (cycles) | max \\|f\\| cmd M / S (N) | "
               "limits | safe (n) | result |\n");
  std::fprintf(f, "|---|---|---|---|---|---|---|---|---|---|---|\n");
  int i = 0;
  for (const Result& r : res) {
    ++i;
    const std::string verdict = r.proofs_ok() && r.finding.empty() ? "PASS" : std::string("**") + r.verdict() + "**";
    std::fprintf(f, "| %d | %s | %s | %s | %s | %s | %s | %.2f / %.2f | %s | %s (%zu) | %s |\n", i,
                 md_escape(r.name).c_str(), md_escape(r.where).c_str(), md_escape(r.injection).c_str(),
                 md_escape(r.expected).c_str(), md_escape(r.raised).c_str(), latency_text(r).c_str(), r.max_fm,
                 r.max_fs, r.limits_ok ? "ok" : "**VIOLATED**", r.safe_ok ? "ok" : "**NO**", r.safe_checked,
                 verdict.c_str());
  }
  std::fprintf(f, "\nNotes:\n\n");
  i = 0;
  for (const Result& r : res) {
    ++i;
    if (!r.finding.empty()) {
      std::fprintf(f, "- %d %s: **FINDING**: %s\n", i, md_escape(r.name).c_str(), md_escape(r.finding).c_str());
    }
    if (!r.note.empty() || !r.failure.empty()) {
      std::fprintf(f, "- %d %s: %s%s%s\n", i, md_escape(r.name).c_str(), md_escape(r.note).c_str(),
                   (!r.note.empty() && !r.failure.empty()) ? "; " : "", md_escape(r.failure).c_str());
    }
  }
  std::fprintf(f, "\nHazards and what mitigates them: [hazard_log.md](hazard_log.md).\n");
  return std::fclose(f) == 0;
}

bool write_json(const std::string& path, const std::vector<Result>& res) {
  const std::string source = commit_text();  // before the file is opened: writing it makes the tree dirty
  FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    return false;
  }
  std::fprintf(f, "{\"date\": \"%s\", \"source\": \"%s\", \"rows\": [\n", utc_now().c_str(),
               json_escape(source).c_str());
  for (std::size_t i = 0; i < res.size(); ++i) {
    const Result& r = res[i];
    std::fprintf(f,
                 "  {\"name\": \"%s\", \"at\": \"%s\", \"injection\": \"%s\", \"expected\": \"%s\", "
                 "\"raised\": \"%s\", \"latency_cycles\": %d, \"max_latency_cycles\": %d, \"max_master_force_N\": "
                 "%.4f, \"max_slave_force_N\": %.4f, \"commands_checked\": %zu, \"limits_ok\": %s, "
                 "\"safe_cycles_checked\": %zu, \"safe_ok\": %s, \"pass\": %s, \"verdict\": \"%s\", \"note\": "
                 "\"%s\", \"failure\": \"%s\", \"finding\": \"%s\"}%s\n",
                 json_escape(r.name).c_str(), json_escape(r.where).c_str(), json_escape(r.injection).c_str(),
                 json_escape(r.expected).c_str(), json_escape(r.raised).c_str(), r.latency, r.max_latency, r.max_fm,
                 r.max_fs, r.commands, r.limits_ok ? "true" : "false", r.safe_checked, r.safe_ok ? "true" : "false",
                 r.pass() ? "true" : "false", r.verdict(), json_escape(r.note).c_str(), json_escape(r.failure).c_str(),
                 json_escape(r.finding).c_str(), i + 1 < res.size() ? "," : "");
  }
  std::fprintf(f, "]}\n");
  return std::fclose(f) == 0;
}

/// The proofs must be able to fail: a master ignoring HOLD after a timeout,
/// a planted command above its limit and a planted lunge must all be caught.
int self_check() {
  int bad = 0;
  {
    Result r;
    sim::NodeMisbehaviour ignore;
    ignore.ignore_hold = true;
    ignore.lie_enabled = true;  // else the box refuses to engage it (REFUSED_MASTER_ENABLED)
    Bench b(default_params(), 0, ignore);
    if (!to_active(b, Mode::kT, r)) {
      std::printf("self-check: engage failed\n");
      return 1;
    }
    const std::uint32_t inj = next_cycle(b);
    b.to_box = [](CanFrame& f) { return f.id != proto::kIdSlaveState; };
    b.run(100);
    judge_bus(r, fault(FaultCode::kSlaveTimeout, sub::kTimeoutSilent, 11), b, inj);
    const bool caught = r.outcome_ok && !r.safe_ok;
    std::printf("self-check: a master ignoring HOLD (and hiding it) after SLAVE_TIMEOUT: %s (%s)\n",
                caught ? "caught" : "NOT CAUGHT", r.failure.c_str());
    bad += caught ? 0 : 1;
  }
  {
    Result r;
    std::vector<CycleRecord> recs(2);
    for (std::size_t i = 0; i < recs.size(); ++i) {
      recs[i].have_master = recs[i].have_slave = true;
      recs[i].dt_s = 1e-3;
      recs[i].master.enable = recs[i].slave.enable = true;
      recs[i].master.cycle = recs[i].slave.cycle = static_cast<std::uint32_t>(i + 1);
    }
    recs[1].slave.wrench = Vec4(default_params().limits.F_s_max_N * 1.01, 0.0, 0.0, 0.0);
    const Params params = default_params();
    Judge j{params, r, 0};
    j.limits(recs);
    std::printf("self-check: a SLAVE_CMD 1 %% above F_s_max: %s (%s)\n", r.limits_ok ? "NOT CAUGHT" : "caught",
                r.failure.c_str());
    bad += r.limits_ok ? 1 : 0;
  }
  {
    // The v1 lunge: the slave safe (its own watchdog), then re-enabled by the
    // next Enable = 1 with the wrench the law had reached meanwhile.
    Result r;
    std::vector<CycleRecord> recs(3);
    for (std::size_t i = 0; i < recs.size(); ++i) {
      recs[i].dt_s = 1e-3;
      recs[i].status.cycle = static_cast<std::uint32_t>(i + 1);
    }
    recs[0].slave_applying = true;
    recs[0].slave_applied = Vec4(0.5, 0.0, 0.0, 0.0);
    recs[2].slave_applying = true;
    recs[2].slave_applied = Vec4(14.7, 0.0, 0.0, 0.0);
    const Params params = default_params();
    Judge j{params, r, 0};
    j.rises(recs);
    std::printf("self-check: a slave re-enabled with 14.7 N at once: %s (%s)\n", r.limits_ok ? "NOT CAUGHT" : "caught",
                r.failure.c_str());
    bad += r.limits_ok ? 1 : 0;
  }
  return bad == 0 ? 0 : 1;
}

int usage() {
  std::fprintf(stderr,
               "usage: cutbox-faults [--markdown FILE] [--json FILE] [--only SUBSTRING] [--verbose]\n"
               "       cutbox-faults --self-check | --list | --list-findings\n"
               "  Runs the fault-injection matrix in simulated time; exit 1 if a row fails.\n"
               "  --self-check: shows the proofs catch a node ignoring HOLD and a command above its limit.\n"
               "  --list: prints the row names, in table order, without running them.\n"
               "  --list-findings: prints number and name of the known-finding rows, without running them.\n");
  return 2;
}

}  // namespace
}  // namespace cutbox::faults

int main(int argc, char** argv) {
  using namespace cutbox::faults;
  std::string md;
  std::string json;
  std::string only;
  bool verbose = false;
  bool list_only = false;
  std::string cmdline = "cutbox-faults";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--markdown" || a == "--json" || a == "--only") && i + 1 < argc) {
      const std::string v = argv[++i];
      (a == "--markdown" ? md : (a == "--json" ? json : only)) = v;
      cmdline += " ";
      cmdline += a;
      cmdline += " ";
      cmdline += v;
    } else if (a == "--verbose") {
      verbose = true;
    } else if (a == "--self-check") {
      return self_check();
    } else if (a == "--list") {
      list_only = true;
    } else if (a == "--list-findings") {
      int n = 0;
      for (const Row& row : rows()) {
        ++n;
        if (!row.finding.empty()) std::printf("%d\t%s\n", n, row.name.c_str());
      }
      return 0;
    } else if (a == "-h" || a == "--help") {
      usage();
      return 0;
    } else {
      std::fprintf(stderr, "cutbox-faults: bad argument '%s'\n", a.c_str());
      return usage();
    }
  }
  std::vector<Result> res;
  for (const Row& row : rows()) {
    if (!only.empty() && row.name.find(only) == std::string::npos) {
      continue;
    }
    if (list_only) {
      std::printf("%s\n", row.name.c_str());
      continue;
    }
    Result r;
    r.name = row.name;
    r.injection = row.injection;
    r.finding = row.finding;
    row.run(r);
    if (!row.note.empty()) {
      r.note = r.note.empty() ? row.note : row.note + "; " + r.note;
    }
    if (r.expected.empty()) {
      r.expected = describe(row.expect);
    }
    res.push_back(r);
  }
  using cutbox::Vec4;
  const struct {
    const char* name;
    cutbox::Mode mode;
    std::uint16_t sub;
    std::function<void(cutbox::Inputs&)> poison;
  } core_rows[] = {
      {"NaN in the slave pose", cutbox::Mode::kC, cutbox::sub::kNanSlaveInput,
       [](cutbox::Inputs& in) { in.slave.state.pose(0) = std::nan(""); }},
      {"+Inf in the master velocity", cutbox::Mode::kT, cutbox::sub::kNanMasterInput,
       [](cutbox::Inputs& in) { in.master.state.vel(1) = HUGE_VAL; }},
      {"-Inf in the slave wrench", cutbox::Mode::kU, cutbox::sub::kNanSlaveInput,
       [](cutbox::Inputs& in) { in.slave.state.wrench(3) = -HUGE_VAL; }},
  };
  for (const auto& c : core_rows) {
    if (!only.empty() && std::string(c.name).find(only) == std::string::npos) {
      continue;
    }
    if (list_only) {
      std::printf("%s\n", c.name);
      continue;
    }
    Result r = core_row(c.name, c.mode, c.poison, c.sub);
    r.injection = std::string(c.name) + " at Core::step()'s input, held";
    res.push_back(r);
  }

  if (list_only) {
    return 0;
  }
  std::size_t failed = 0;
  std::size_t findings = 0;
  std::printf("%-3s %-38s %-13s %-26s %-34s %-9s %-6s %-5s %s\n", "#", "row", "at", "expected", "raised", "latency",
              "limits", "safe", "result");
  int i = 0;
  for (const Result& r : res) {
    ++i;
    failed += r.pass() ? 0U : 1U;
    findings += r.pass() && !r.finding.empty() ? 1U : 0U;
    std::printf("%-3d %-38s %-13s %-26s %-34s %-9s %-6s %-5s %s\n", i, r.name.c_str(), r.where.c_str(),
                r.expected.c_str(), r.raised.c_str(), latency_text(r).c_str(), r.limits_ok ? "ok" : "VIOL",
                r.safe_ok ? "ok" : "NO", r.verdict());
    if (!r.failure.empty() && (verbose || !r.pass() || !r.finding.empty())) {
      std::printf("      %s\n", r.failure.c_str());
    }
    if (!r.finding.empty()) {
      std::printf("      FINDING: %s\n", r.finding.c_str());
    }
    if (verbose) {
      std::printf("      injection: %s\n", r.injection.c_str());
    }
    if (verbose && !r.note.empty()) {
      std::printf("      note: %s\n", r.note.c_str());
    }
  }
  std::printf("%zu rows, %zu pass, %zu finding, %zu fail\n", res.size(), res.size() - failed - findings, findings,
              failed);
  if (!md.empty() && !write_markdown(md, res, cmdline)) {
    std::fprintf(stderr, "cutbox-faults: cannot write %s\n", md.c_str());
    return 1;
  }
  if (!json.empty() && !write_json(json, res)) {
    std::fprintf(stderr, "cutbox-faults: cannot write %s\n", json.c_str());
    return 1;
  }
  return failed == 0 ? 0 : 1;
}
