// The fault matrix's rig, rows and judging (matrix.h).
#include "faults/matrix.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "tools/tool_support.h"

namespace cutbox::faults {
namespace {

constexpr double kOperatorSpeed = 0.03;    // m/s along +x
constexpr double kOperatorStart_s = 0.05;  // the hand starts moving at once (well below v_engage)

/// Signs a rewritten state frame as its node would (the running bench's node:
/// its session key, then the CRC); unset: CRC only.
std::function<void(CanFrame&)> g_node_signs;

}  // namespace
// Names from the protocol's value tables (the DBC's VAL_), as the console prints them.
const char* fault_name(FaultCode c) { return tools::value_name("FaultCode", static_cast<std::int64_t>(c)); }

const char* state_name(State s) { return tools::value_name("State", static_cast<std::int64_t>(s)); }

const char* mode_name(Mode m) {
  return m == Mode::kNone ? "-" : tools::value_name("Mode", static_cast<std::int64_t>(m));
}

const char* event_name(Event e) { return tools::value_name("Event", static_cast<std::int64_t>(e)); }

const char* phase_name(EngagePhase p) { return tools::value_name("Phase", static_cast<std::int64_t>(p)); }

int since(std::uint32_t a, std::uint32_t b) { return static_cast<int>(serial_diff(a, b)); }

std::string hex(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04X", v);
  return buf;
}

// ------------------------------------------------------------------ frame surgery

void recrc(CanFrame& f, Msg m) {
  const std::uint16_t crc = proto::e2e_crc(proto::message(m), f.data.data());
  f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
}

void reseal(CanFrame& f, Msg m) {
  if (g_node_signs) {
    g_node_signs(f);
  } else {
    recrc(f, m);
  }
}

Msg state_msg(std::uint32_t id) { return id == proto::kIdMasterState ? Msg::kMasterState : Msg::kSlaveState; }

void put_signal_raw(CanFrame& f, std::size_t sig, std::uint64_t raw) {
  const Msg m = state_msg(f.id);
  proto::put_raw(f.data.data(), proto::message(m).signals[sig], raw);
  reseal(f, m);
}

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

std::function<bool(CanFrame&)> enabled_on(std::uint32_t id, bool enabled) {
  return [id, enabled](CanFrame& f) {
    if (f.id == id) edit_view(f, [enabled](proto::StateView& v) { v.enabled = enabled; });
    return true;
  };
}

std::function<bool(CanFrame&)> raw_on(std::uint32_t id, std::size_t sig, std::uint64_t raw) {
  return [id, sig, raw](CanFrame& f) {
    if (f.id == id) put_signal_raw(f, sig, raw);
    return true;
  };
}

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

plant::TimedPath operator_path() {
  plant::LineReference ref;
  ref.start = kMasterStart;
  ref.heading_rad = 0.0;
  ref.speed_mps = kOperatorSpeed;
  ref.length_m = 0.25;
  ref.t_start_s = kOperatorStart_s;
  return plant::TimedPath::from_line(ref);
}

Bench::Bench(const Setup& s) : sim::Bench(s) {
  g_node_signs = [this](CanFrame& f) {
    (f.id == proto::kIdMasterState ? static_cast<const sim::DeviceNode&>(master)
                                   : static_cast<const sim::DeviceNode&>(slave))
        .reseal_state(&f);
  };
  on_bus = [this](const CanFrame& f) {
    proto::StatusView sv;
    if (f.id == proto::kIdBoxStatus && f.iface == kBusMaster && proto::decode_status(f, &sv) == proto::Integrity::kOk) {
      last_master_age_cycles = sv.master_age_cycles;
    }
  };
}

Bench::~Bench() { g_node_signs = nullptr; }

Setup Bench::setup_of(const Params& p, std::uint16_t load_error, const sim::NodeMisbehaviour& master_bad) {
  Setup s;
  s.params = p;
  s.load_error = load_error;
  s.master_bad = master_bad;
  return s;
}

// ------------------------------------------------------------------ judging

void Judge::fail(const std::string& why) {
  if (r.failure.empty()) {
    r.failure = why;
  }
}

void Judge::limits(const std::vector<CycleRecord>& recs) {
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

void Judge::rises(const std::vector<CycleRecord>& recs) {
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

void Judge::safe_from(const std::vector<CycleRecord>& recs, std::uint32_t from) {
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

void judge_bus(Result& r, const Outcome& ex, const Bench& b, std::uint32_t inj_cycle, int node_grace) {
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

bool to_active(Bench& b, Mode mode, Result& r, int settle) {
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

std::uint32_t next_cycle(const Bench& b) { return b.status().cycle + 1U; }

Row setup_row(const std::string& name, const std::string& injection, const Setup& setup, Mode mode, const Outcome& ex,
              const std::function<void(Bench&)>& inject, int cycles, int node_grace, const Post& post) {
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

Row active_row(const std::string& name, const std::string& injection, Mode mode, const Outcome& ex,
               const std::function<void(Bench&)>& inject, int cycles, int node_grace, const Post& post) {
  return setup_row(name, injection, Setup{}, mode, ex, inject, cycles, node_grace, post);
}

Row idle_row(const std::string& name, const std::string& injection, const Setup& setup, const Outcome& ex,
             const std::function<void(Bench&)>& prepare, int node_grace, const Post& post) {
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

Outcome idle_event(Event e, int max_latency) {
  Outcome o;
  o.kind = Expect::kIdle;
  o.event = e;
  o.max_latency = max_latency;
  return o;
}

const CycleRecord* first_record(const Bench& b, std::uint32_t from,
                                const std::function<bool(const CycleRecord&)>& pred) {
  for (const CycleRecord& c : b.records) {
    if (since(c.status.cycle, from) >= 0 && pred(c)) return &c;
  }
  return nullptr;
}

void post_fail(Result& r, const std::string& why) {
  r.outcome_ok = false;
  if (r.failure.empty()) r.failure = why;
}

Result run_row(const Row& row) {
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
  return r;
}

// ------------------------------------------------------------------ the proofs' self-check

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

}  // namespace cutbox::faults
