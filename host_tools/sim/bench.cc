#include "sim/bench.h"

#include "cutbox/auth.h"
#include "cutbox/protocol.h"
#include "sim/node_contract.h"

namespace cutbox::sim {

namespace {

/// A node's configuration: the setup's own, else the device contract's; its
/// long-term key from the setup's store unless the configuration holds one.
NodeConfig node_config(const BenchSetup& s, NodeRole role) {
  const bool is_master = role == NodeRole::kMaster;
  const std::optional<NodeConfig>& given = is_master ? s.master_node : s.slave_node;
  NodeConfig c = given ? *given : node_contract(s.params, s.node_watchdog_ms, is_master ? s.master_bad : s.slave_bad);
  if (!c.key.present) {
    c.key = s.keys.link(is_master ? auth::Link::kMaster : auth::Link::kSlave);
  }
  return c;
}

/// A node's configuration for its constructor, its copy of the key wiped
/// once the node holds it (at the end of the full-expression).
struct WipedConfig {
  NodeConfig c;
  WipedConfig(const WipedConfig&) = delete;
  WipedConfig& operator=(const WipedConfig&) = delete;
  WipedConfig(WipedConfig&&) = delete;
  WipedConfig& operator=(WipedConfig&&) = delete;
  explicit WipedConfig(const NodeConfig& cfg) : c(cfg) {}
  ~WipedConfig() { auth::wipe(&c.key, sizeof c.key); }
};

}  // namespace

Bench::Bench(const BenchSetup& s)
    : params_(s.params),
      keys_(s.keys),
      console_(auth::Link::kConsole, s.keys, 0),
      box(s.params, s.load_error, with_keys(s.box, keys_)),
      master(WipedConfig(node_config(s, NodeRole::kMaster)).c, s.master, s.op, s.path, s.master_start),
      slave(WipedConfig(node_config(s, NodeRole::kSlave)).c, s.slave, s.clay, s.clay_enabled, s.slave_start),
      port_m("master", kBusMaster),
      port_s("slave", kBusSlave),
      cycle(box, BoxPorts{&port_m, &port_s}),
      now_us(s.start_us),
      answer_now_(s.answer_now),
      record_(s.record) {
  std::string err;
  port_m.open(&err);
  port_s.open(&err);
  next_box_us_ = now_us;
  console_.use_session(box.session());
  extra_.reserve(64);
}

Bench::~Bench() = default;

void Bench::tick() {
  nodes_send();
  if (now_us >= next_box_us_) {
    box_cycle();
  }
  now_us += period();
}

void Bench::run(int ticks) {
  for (int i = 0; i < ticks; ++i) {
    tick();
  }
}

bool Bench::run_until(const std::function<bool()>& pred, int max_cycles) {
  // Counts box cycles; with the box off, ticks (else it would never end).
  for (int n = 0; n < max_cycles;) {
    const std::uint64_t before = box_cycles;
    tick();
    if (box_cycles != before || !box_on) {
      ++n;
    }
    if (box_cycles != 0 && pred()) {
      return true;
    }
  }
  return false;
}

bool Bench::run_until_state(State s, int max_cycles) {
  return run_until([this, s] { return status().state == s; }, max_cycles);
}

proto::OperatorView Bench::next_request(RequestKind kind, Mode mode) {
  proto::OperatorView o;
  o.request = kind;
  o.mode = mode;
  o.console = 0;
  o.seq = ++op_seq_;  // 16 bits: wraps in long runs (serial arithmetic at the box)
  o.session = box.session();
  return o;
}

proto::CanFrame Bench::send_request(const proto::OperatorView& o, std::uint8_t iface) {
  proto::CanFrame f = sealed_request(console_, o, op_counter_++);
  f.iface = iface;
  send_frame(f, iface);
  return f;
}

proto::CanFrame Bench::request(RequestKind kind, Mode mode) {
  return send_request(next_request(kind, mode), box.console_iface());
}

void Bench::send_frame(proto::CanFrame f, std::uint8_t iface) {
  f.timestamp_us = now_us;
  put(f, iface == kBusSlave ? port_s : port_m);
}

bool Bench::engage(Mode mode) {
  request(RequestKind::kEngage, mode);
  return run_until([this] { return status().state == State::kActive || status().state == State::kFault; }, 3000) &&
         status().state == State::kActive;
}

void Bench::put(proto::CanFrame f, LoopbackPort& port) {
  if (on_bus) {
    on_bus(f);
  }
  port.peer_send(f);
}

void Bench::take(DeviceNode& node, LoopbackPort& port) {
  const std::size_t n = node.take_tx(node_tx_.data(), node_tx_.size());
  for (std::size_t i = 0; i < n; ++i) {
    proto::CanFrame f = node_tx_[i];
    if (from_node) {
      from_node(node.role(), f);
    }
    if (to_box && !to_box(f)) {
      continue;
    }
    put(f, port);
  }
}

void Bench::nodes_send() {
  if (master_on) {
    master.advance_to(now_us);
  }
  if (slave_on) {
    slave.advance_to(now_us);
  }
  if (record_ && !records.empty() && !records.back().plant_seen) {
    // The plants act on a command at their next physics step: judge them after it.
    records.back().plant_seen = true;
    records.back().slave_holding = slave.robot().holding();
    records.back().master_rendered = master.device().applied_cmd();
  }
  if (master_on) {
    take(master, port_m);
  }
  if (slave_on) {
    take(slave, port_s);
  }
  if (extra) {
    extra_.clear();
    extra(extra_);
    for (const proto::CanFrame& f : extra_) {
      put(f, f.iface == kBusSlave ? port_s : port_m);
    }
  }
  if (!box_on) {
    // A frozen box: what reached its ports is never read.
    std::array<proto::CanFrame, 64> sink{};
    while (port_m.recv_all(sink.data(), sink.size()) != 0) {
    }
    while (port_s.recv_all(sink.data(), sink.size()) != 0) {
    }
  }
}

void Bench::note_sent(const proto::CanFrame& f, CycleRecord* rec) {
  if (f.id == proto::kIdMasterCmd) {
    rec->have_master = proto::decode_command(f, proto::Msg::kMasterCmd, &rec->master) == proto::Integrity::kOk;
  } else if (f.id == proto::kIdSlaveCmd) {
    rec->have_slave = proto::decode_command(f, proto::Msg::kSlaveCmd, &rec->slave) == proto::Integrity::kOk;
  }
}

void Bench::box_cycle() {
  if (!box_on) {
    return;
  }
  if (before_step) {
    before_step();
  }
  if (have_queued_) {
    have_queued_ = false;
    send_request(queued_, box.console_iface());
  }
  // The daemon's cycle (rtos_shim/box_cycle.h) on the loopback ports: the
  // same drain budgets, CycleInput and sends.
  cycle.set_master_drain(master_drain);
  LoopStats ls;
  ls.overruns_total = overruns_total;
  const Box::TxBatch& tx = cycle.run(now_us, ls);
  ++box_cycles;
  CycleRecord rec;
  CycleRecord* r = record_ ? &rec : nullptr;
  if (r != nullptr) {
    rec.t_us = now_us;
    rec.rx_count = cycle.last_rx_count();
    rec.dt_s = box.outputs().status.dt_s;  // the core's own (measured, clamped)
    rec.status = box.outputs().status;
  }
  for (std::size_t i = 0; i < tx.count; ++i) {
    proto::CanFrame f = tx.frames[i];
    f.timestamp_us = now_us;
    if (on_bus) {
      on_bus(f);
    }
    if (from_box) {
      from_box(f);
    }
    if (r != nullptr) {
      note_sent(f, r);
    }
  }
  // The frames reach the nodes at once (the bus is fast against the period).
  proto::CanFrame f;
  while (port_m.peer_recv(&f)) {
    if (master_on && (!to_node || to_node(f))) {
      master.on_frame(f, now_us);
    }
  }
  while (port_s.peer_recv(&f)) {
    if (slave_on && (!to_node || to_node(f))) {
      slave.on_frame(f, now_us);
    }
  }
  if (answer_now_) {
    if (master_on) {
      take(master, port_m);
    }
    if (slave_on) {
      take(slave, port_s);
    }
  }
  if (r != nullptr) {
    rec.master_applying = master.applying();
    rec.slave_applying = slave.applying();
    rec.master_applied = master.applying() ? master.last_command().wrench : Vec4::Zero();
    rec.slave_applied = slave.applying() ? slave.last_command().wrench : Vec4::Zero();
    records.push_back(rec);
  }

  // The loop: a cycle ending after the next deadline misses every deadline
  // passed (PeriodicLoop::end_cycle), seen by the box at its next step.
  const std::uint64_t deadline = now_us;
  std::uint64_t next = deadline + period();
  const std::uint64_t end = deadline + late_after_step_us_;
  late_after_step_us_ = 0;
  if (end > next) {
    const std::uint64_t missed = (end - next - 1) / period() + 1;
    next += missed * period();
    overruns_total += static_cast<std::uint32_t>(missed);
  }
  next_box_us_ = next;
}

}  // namespace cutbox::sim
