#include "tools/sim_node_loop.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <memory>

#include <sys/random.h>
#include <string>

#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "stop_signal.h"

namespace cutbox::tools::simnode {
namespace {

// SIGUSR1: one more request to toggle the slave's enabling chain (the loop
// counts them; a handler may only store to a volatile sig_atomic_t).
volatile std::sig_atomic_t g_chain_toggles = 0;

extern "C" void on_sigusr1(int /*sig*/) { g_chain_toggles = g_chain_toggles + 1; }

}  // namespace

bool load_node_key(const Options& opt, sim::NodeConfig* cfg, std::string* fingerprint) {
  LoadedKeys keys;
  std::string err;
  if (!load_keys(opt.keys_path, &keys, &err)) {
    std::fprintf(stderr, "%s\ncutbox-sim: cannot use the key store; not starting\n", err.c_str());
    return false;
  }
  const bool master = opt.role == NodeRole::kMaster;
  const auth::Link link = master ? auth::Link::kMaster : auth::Link::kSlave;
  if (!keys.store.link(link).present) {
    std::fprintf(stderr, "cutbox-sim: %s holds no %s link key; not starting\n", opt.keys_path.c_str(), link_name(link));
    return false;
  }
  const std::string keys_warning = test_keys_warning("cutbox-sim", keys);
  if (!keys_warning.empty()) {
    std::fprintf(stderr, "%s\n", keys_warning.c_str());
  }
  {
    KeyRing ring(keys.store);
    *fingerprint = ring.fingerprint_hex(link);
  }
  cfg->key = keys.store.link(link);
  auth::wipe(&keys.store, sizeof keys.store);
  if (getrandom(&cfg->nonce_seed, sizeof cfg->nonce_seed, 0) != static_cast<ssize_t>(sizeof cfg->nonce_seed)) {
    std::fprintf(stderr, "cutbox-sim: getrandom: %s; not starting\n", std::strerror(errno));
    return false;
  }
  return true;
}

std::unique_ptr<sim::DeviceNode> make_node(const Options& opt, const sim::NodeConfig& cfg, const Scene& scene,
                                           plant::ShapeOperator* shape, sim::MasterNode** master_node) {
  *master_node = nullptr;
  std::unique_ptr<sim::DeviceNode> node;
  if (opt.role == NodeRole::kMaster) {
    auto m = std::make_unique<sim::MasterNode>(cfg, scene.master, plant::OperatorParams{}, plant::TimedPath(),
                                               scene.master_start);
    m->set_operator(shape);
    *master_node = m.get();
    node = std::move(m);
  } else {
    auto s = std::make_unique<sim::SlaveNode>(cfg, scene.slave, scene.clay, opt.clay, scene.slave_start);
    s->set_force_sensor(opt.sensor);
    node = std::move(s);
  }
  return node;
}

bool install_sigusr1(std::string* error) {
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_sigusr1;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: the loop's sleep returns early and the toggle is seen at once
  if (sigaction(SIGUSR1, &sa, nullptr) != 0) {
    *error = std::string("sigaction(SIGUSR1): ") + std::strerror(errno);
    return false;
  }
  return true;
}

LoopStats run_node(const Options& opt, sim::DeviceNode& node, sim::MasterNode* master_node, plant::ShapeOperator& shape,
                   SocketCanPort& port, MonotonicClock& clock) {
  LoopStats stats;
  LoopStats* out = &stats;
  const bool master = master_node != nullptr;
  const std::uint64_t period_us = node.config().period_us;
  const std::uint64_t lag_us = std::max<std::uint64_t>(100U, period_us / 4U);
  const std::uint64_t t_start = clock.now_us();
  const std::uint64_t t_stop = opt.seconds > 0.0 ? t_start + static_cast<std::uint64_t>(opt.seconds * 1e6) : UINT64_MAX;
  std::array<proto::CanFrame, 64> rx{};
  std::array<proto::CanFrame, sim::DeviceNode::kTxCapacity> tx{};
  std::uint64_t& tx_failed = out->tx_failed;
  // The node's first state frame (it comes once the node adopted its first
  // KEY_SESSION) starts its free-running grid at its stamp. While the box is
  // silent the loop then wakes `lag` after that grid, as it does after the
  // box's commands, instead of on its own start-up grid: a wake-up grid a
  // little ahead of the node's lost one frame every few periods to jitter.
  const std::uint32_t state_id = master ? proto::kIdMasterState : proto::kIdSlaveState;
  bool first_state_sent = false;
  bool regrid = false;
  std::uint64_t first_state_us = 0;
  const auto send_pending = [&]() {
    const std::size_t n = node.take_tx(tx.data(), tx.size());
    for (std::size_t i = 0; i < n; ++i) {
      if (!first_state_sent && tx[i].id == state_id) {
        first_state_sent = true;
        regrid = node.counters().tx_answers == 0;  // free-running: the grid starts at its stamp
        first_state_us = tx[i].timestamp_us;
      }
      if (!port.send(tx[i])) {
        ++tx_failed;
      }
    }
  };
  // The node boots now: what reached the socket before (while this process
  // printed and started) was sent before the node existed, and is dropped, as
  // a controller that is not yet listening would. Answering that backlog
  // would send a burst of states into one box cycle (the box judges more than
  // 8 in a cycle as babbling).
  std::uint64_t& dropped_at_boot = out->dropped_at_boot;
  for (std::size_t n = port.recv_all(rx.data(), rx.size()); n > 0; n = port.recv_all(rx.data(), rx.size())) {
    dropped_at_boot += n;
  }
  node.advance_to(t_start);
  send_pending();
  std::uint64_t next = t_start + period_us;
  std::uint64_t last_cmd_us = 0;
  bool have_cmd = false;
  bool was_active = false;
  std::uint64_t prev_wake_us = t_start;
  std::uint64_t& max_gap_us = out->max_gap_us;        // longest time between two wake-ups (a stall of this process)
  std::uint64_t& max_gap_at_us = out->max_gap_at_us;  // when it ended, since the start
  std::uint64_t& wakes = out->wakes;
  std::uint64_t& max_read_delay_us = out->max_read_delay_us;  // longest time a command waited in the socket
  std::uint64_t& max_batch = out->max_batch;                  // most commands read in one wake-up
  // The slave's enabling chain: SIGUSR1 toggles, --chain-open-after-ms opens it once.
  std::sig_atomic_t toggles_seen = g_chain_toggles;
  std::uint64_t& chain_changes = out->chain_changes;
  bool chain_timer_done = !opt.chain_open_after;
  bool box_active = false;
  std::uint64_t active_since_us = 0;
  const auto set_chain = [&](bool closed, const char* why) {
    node.set_chain_closed(closed);
    ++chain_changes;
    const proto::StatusView* st = node.last_status();
    std::printf("cutbox-sim: slave: enabling chain %s (%s) at box cycle %u\n", closed ? "CLOSED" : "OPEN", why,
                st != nullptr ? st->cycle : 0U);
    std::fflush(stdout);
  };
  // Each adopted KEY_SESSION and each re-key, once (Session and key ID: never a key).
  std::uint32_t adopted_seen = 0;
  std::uint32_t rekeys_seen = 0;
  const auto report_keying = [&]() {
    const sim::NodeCounters& kc = node.counters();
    if (kc.rekeys != rekeys_seen) {
      rekeys_seen = kc.rekeys;
      std::printf("cutbox-sim: %s: node watchdog: re-keying (KEY_HELLO with a fresh Nonce, re-key %u)\n",
                  master ? "master" : "slave", rekeys_seen);
      std::fflush(stdout);
    }
    if (kc.sessions_adopted != adopted_seen) {
      adopted_seen = kc.sessions_adopted;
      std::printf("cutbox-sim: %s: KEY_SESSION adopted (Session %016" PRIx64 ", key ID %u, CycleHi %u; session %u)\n",
                  master ? "master" : "slave", node.session(), node.key_id(), node.cycle_hi(), adopted_seen);
      std::fflush(stdout);
    }
  };
  const volatile std::sig_atomic_t* stop = stop_flag();
  while (*stop == 0) {
    clock.sleep_until_us(std::min(next, t_stop));
    if (*stop != 0) {
      break;
    }
    const std::uint64_t now = clock.now_us();
    if (now >= t_stop) {
      break;
    }
    ++wakes;
    if (now - prev_wake_us > max_gap_us) {
      max_gap_us = now - prev_wake_us;
      max_gap_at_us = now - t_start;
    }
    prev_wake_us = now;
    bool got_cmd = false;
    std::uint64_t batch = 0;
    std::size_t n = 0;
    do {
      n = port.recv_all(rx.data(), rx.size());
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint64_t t = rx[i].timestamp_us != 0 ? std::min(rx[i].timestamp_us, now) : now;
        const std::uint32_t heard_before = node.counters().rx_valid + node.counters().rx_invalid_value;
        node.on_frame(rx[i], t);
        if (node.counters().rx_valid + node.counters().rx_invalid_value != heard_before) {
          last_cmd_us = std::max(last_cmd_us, t);
          have_cmd = true;
          got_cmd = true;
          ++batch;
          max_read_delay_us = std::max(max_read_delay_us, now - t);
        }
      }
    } while (n == rx.size());
    max_batch = std::max(max_batch, batch);
    node.advance_to(now);
    report_keying();
    if (!master) {
      const std::sig_atomic_t toggles = g_chain_toggles;
      for (; toggles_seen != toggles; ++toggles_seen) {
        set_chain(!node.chain_closed(), "SIGUSR1");
      }
      const proto::StatusView* st = node.last_status();
      const bool active = st != nullptr && st->state == State::kActive;
      if (active && !box_active) {
        active_since_us = now;
      }
      box_active = active;
      if (!chain_timer_done && active && now - active_since_us >= std::uint64_t{opt.chain_open_after_ms} * 1000U) {
        chain_timer_done = true;
        if (node.chain_closed()) {
          const std::string why = "after " + std::to_string(opt.chain_open_after_ms) + " ms of ACTIVE";
          set_chain(false, why.c_str());
        }
      }
    }
    send_pending();

    if (master_node != nullptr) {
      const proto::StatusView* st = master_node->last_status();
      const bool active = st != nullptr && st->state == State::kActive;
      // The operator lets go of the deadman while the box is in FAULT (a reset is
      // refused while it is pressed) and takes it again once the box is out of it.
      shape.set_deadman(st == nullptr || st->state != State::kFault);
      if (active && !was_active) {
        shape.set_shape(opt.shapes[std::min(shape.starts(), opt.shapes.size() - 1)]);
        shape.start(master_node->time_s(), master_node->device().pose());
        std::printf("cutbox-sim: master: box ACTIVE (mode %s) at box cycle %u: shape %s #%zu started (%.1f s)\n",
                    tools::value_name("Mode", static_cast<int>(st->mode)), st->cycle, plant::shape_name(shape.shape()),
                    shape.starts(), shape.duration_s());
        std::fflush(stdout);
      }
      was_active = active;
    }

    // Next wake-up: locked on to the box's commands while it talks, else the period grid.
    if (have_cmd && now - last_cmd_us < 2U * period_us) {
      next = got_cmd ? last_cmd_us + period_us + lag_us : now + lag_us;
      next = std::clamp(next, now + lag_us / 2U, now + period_us);
    } else {
      if (regrid) {
        regrid = false;
        next = first_state_us + period_us + lag_us;  // lag after the node's free-running grid
      }
      while (next <= now) {  // free-running: the period grid (the node keeps its frames on it)
        next += period_us;
      }
    }
  }

  // ---- exit
  stats.run_s = static_cast<double>(clock.now_us() - t_start) * 1e-6;
  const sim::NodeCounters& c = node.counters();
  const PortStats& ps = port.stats();
  std::printf(
      "cutbox-sim: %s on %s stopped (%s) after %.1f s: commands valid %u, stale %u, bad %u, old Cycle %u, "
      "not-available %u, Enable = 1 refused (latched safe) %u, bounded %u; answers %u, free-running %u; "
      "BOX_STATUS %u; watchdog trips %u; MAC failures %u, unkeyed %u, KEY_SESSION adopted %u, ignored %u, "
      "KEY_HELLO %u, re-keys %u; "
      "send failures %" PRIu64 ", kernel rx drops %" PRIu64 "; %" PRIu64
      " wake-ups, longest gap %.1f ms "
      "(at %.1f s), longest command wait %.1f ms, most commands in one wake-up %" PRIu64
      "; "
      "%" PRIu64 " frames dropped at boot%s\n",
      master ? "master" : "slave", opt.ifname.c_str(), *stop != 0 ? "signal" : "time limit", stats.run_s, c.rx_valid,
      c.rx_stale, c.rx_bad, c.rx_old_cycle, c.rx_invalid_value, c.enable_refused, c.rx_limited, c.tx_answers,
      c.tx_free_run, c.rx_status, c.watchdog_trips, c.rx_bad_mac, c.rx_unkeyed, c.sessions_adopted, c.rx_key_ignored,
      c.tx_hellos, c.rekeys, tx_failed, ps.rx_kernel_drops, wakes, static_cast<double>(max_gap_us) * 1e-3,
      static_cast<double>(max_gap_at_us) * 1e-6, static_cast<double>(max_read_delay_us) * 1e-3, max_batch,
      dropped_at_boot,
      master ? ("; shapes started " + std::to_string(shape.starts())).c_str()
             : (std::string("; enabling chain ") + (node.chain_closed() ? "closed" : "open") + " (" +
                std::to_string(chain_changes) + " changes)")
                   .c_str());
  stats.signalled = *stop != 0;
  return stats;
}

nlohmann::ordered_json counters_json(const sim::DeviceNode& node, const PortStats& ps, const LoopStats& ls,
                                     std::size_t shapes) {
  const sim::NodeCounters& c = node.counters();
  nlohmann::ordered_json j;
  j["role"] = node.role() == NodeRole::kMaster ? "master" : "slave";
  j["run_s"] = std::round(ls.run_s * 1e3) / 1e3;  // ms resolution
  j["period_us"] = node.config().period_us;
  j["watchdog_ms"] = node.config().watchdog_ms;
  j["rx_valid"] = c.rx_valid;
  j["rx_stale"] = c.rx_stale;
  j["rx_bad"] = c.rx_bad;
  j["rx_old_cycle"] = c.rx_old_cycle;
  j["rx_invalid_value"] = c.rx_invalid_value;
  j["rx_status"] = c.rx_status;
  j["rx_other"] = c.rx_other;
  j["tx_answers"] = c.tx_answers;
  j["tx_free_run"] = c.tx_free_run;
  j["tx_dropped"] = c.tx_dropped;
  j["watchdog_trips"] = c.watchdog_trips;
  j["rx_limited"] = c.rx_limited;
  j["tx_limited"] = c.tx_limited;
  j["enable_refused"] = c.enable_refused;
  j["rx_bad_mac"] = c.rx_bad_mac;
  j["rx_unkeyed"] = c.rx_unkeyed;
  j["rx_key_ignored"] = c.rx_key_ignored;
  j["tx_hellos"] = c.tx_hellos;
  j["sessions_adopted"] = c.sessions_adopted;
  j["rekeys"] = c.rekeys;
  j["key_id"] = node.key_id();
  j["tx_failed"] = ls.tx_failed;
  j["port_rx_frames"] = ps.rx_frames;
  j["port_rx_kernel_drops"] = ps.rx_kernel_drops;
  j["port_tx_frames"] = ps.tx_frames;
  j["shapes_started"] = shapes;
  j["chain_closed"] = node.chain_closed() ? 1U : 0U;
  j["chain_changes"] = ls.chain_changes;
  return j;
}

}  // namespace cutbox::tools::simnode
