#include "cutbox/node/device_node.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "cutbox/box.h"

namespace cutbox::node {
namespace {

/// The next shorter valid CAN FD length (for NodeMisbehaviour::short_frames).
std::uint8_t shorter_fd_length(std::uint8_t len) noexcept {
  constexpr std::array<std::uint8_t, 15> kLengths = {1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
  std::uint8_t prev = 0;
  for (const std::uint8_t l : kLengths) {
    if (l >= len) {
      return prev;
    }
    prev = l;
  }
  return prev;
}

constexpr double kInf = std::numeric_limits<double>::infinity();

/// v if it is a usable limit (finite, > 0), else the default.
double limit_or(double v, double dflt) noexcept { return (std::isfinite(v) && v > 0.0) ? v : dflt; }

/// splitmix64's output function (Steele, Lea, Flood 2014).
std::uint64_t splitmix64_mix(std::uint64_t z) noexcept {
  z = (z ^ (z >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27U)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31U);
}
constexpr std::uint64_t kGolden = 0x9E3779B97F4A7C15ULL;
constexpr std::uint64_t kSlaveStream = 0xD1B54A32D192ED03ULL;  // the slave's Nonces: another splitmix64 stream

/// Where keeps_old_key keeps the previous session key: the console link's
/// session slot, which a node never uses otherwise.
constexpr std::uint8_t kOldSessionSlot = auth::slot_session(auth::Link::kConsole);

auth::Link role_link(NodeRole role) noexcept {
  return role == NodeRole::kMaster ? auth::Link::kMaster : auth::Link::kSlave;
}

LinkKey role_key(NodeRole role, const LinkKey& given) {
  return given.present ? given : test_key_store().link(role_link(role));
}

}  // namespace

NodeLimits default_limits(NodeRole role) noexcept {
  NodeLimits l;
  if (role == NodeRole::kMaster) {
    l.force_N = 15.0;
    l.torque_Nm = 1.5;
    l.force_rate_N_per_s = 1000.0;
    l.torque_rate_Nm_per_s = 100.0;
  } else {
    l.force_N = 40.0;
    l.torque_Nm = 3.0;
    l.force_rate_N_per_s = 2000.0;
    l.torque_rate_Nm_per_s = 200.0;
  }
  return l;
}

DeviceNode::DeviceNode(NodeRole role, const NodeConfig& cfg)
    : role_(role),
      cfg_(cfg),
      cmd_msg_(role == NodeRole::kMaster ? proto::Msg::kMasterCmd : proto::Msg::kSlaveCmd),
      state_msg_(role == NodeRole::kMaster ? proto::Msg::kMasterState : proto::Msg::kSlaveState),
      iface_(cfg.iface >= 0 ? static_cast<std::uint8_t>(cfg.iface)
                            : (role == NodeRole::kMaster ? kBusMaster : kBusSlave)),
      link_(role_link(role)),
      mac_p_(mac_.provider()) {
  cfg_.plant_step_us = std::max<std::uint32_t>(1U, cfg_.plant_step_us);
  cfg_.period_us = std::max(cfg_.period_us, cfg_.plant_step_us);
  cfg_.hello_period_us = std::max(cfg_.hello_period_us, cfg_.plant_step_us);
  LinkKey k = role_key(role, cfg.key);
  key_id_ = k.key_id;
  mac_.set_key(auth::slot_long_term(link_), k.key.data());
  auth::wipe(k.key.data(), k.key.size());
  cfg_.key.present = true;
  cfg_.key.key_id = key_id_;
  auth::wipe(cfg_.key.key.data(), cfg_.key.key.size());  // the node's copy of the config holds no key
  nonce_ = draw_nonce();
  cfg_.max_counter_step = std::max<std::uint8_t>(1U, cfg_.max_counter_step);
  const NodeLimits d = default_limits(role);
  limits_.force_N = limit_or(cfg_.limits.force_N, d.force_N);
  limits_.torque_Nm = limit_or(cfg_.limits.torque_Nm, d.torque_Nm);
  limits_.force_rate_N_per_s = limit_or(cfg_.limits.force_rate_N_per_s, d.force_rate_N_per_s);
  limits_.torque_rate_Nm_per_s = limit_or(cfg_.limits.torque_rate_Nm_per_s, d.torque_rate_Nm_per_s);
  cfg_.limits = limits_;
  need_disable_ = !cfg_.bad.resume_without_disable;  // a node starts safe until Enable = 0
}

void DeviceNode::start(std::uint64_t now_us) noexcept {
  started_ = true;
  origin_us_ = now_us;
  t_us_ = now_us;
  next_hello_us_ = now_us;  // the first KEY_HELLO at start
  service(t_us_);           // the node boots safe, unkeyed, and asks for a key at once
}

void DeviceNode::advance_to(std::uint64_t now_us) noexcept {
  if (!started_) {
    start(now_us);
    return;
  }
  const double h_s = static_cast<double>(cfg_.plant_step_us) * 1e-6;
  const std::uint64_t from_us = t_us_;
  while (now_us >= t_us_ + cfg_.plant_step_us) {
    slew(h_s);
    integrate(time_s(), h_s, wrench_, applying_);
    t_us_ += cfg_.plant_step_us;
    check_watchdog(t_us_);
  }
  if (t_us_ != from_us) {
    hello(t_us_);
    free_run(t_us_);
  }
}

void DeviceNode::service(std::uint64_t t_us) noexcept {
  check_watchdog(t_us);
  hello(t_us);
  free_run(t_us);
}

std::uint64_t DeviceNode::draw_nonce() const noexcept {
  const std::uint64_t stream = cfg_.nonce_seed ^ (role_ == NodeRole::kSlave ? kSlaveStream : 0U);
  return splitmix64_mix(stream + kGolden * (static_cast<std::uint64_t>(rekey_count_) + 1U));
}

void DeviceNode::begin_rekey(std::uint64_t t_us) noexcept {
  if (!cfg_.bad.reuses_nonce) {
    ++rekey_count_;  // a fresh Nonce: every KEY_SESSION recorded before is worthless
  }
  nonce_ = draw_nonce();
  nonce_open_ = true;
  hello_active_ = true;
  next_hello_us_ = t_us;  // the first at once
  ++counters_.rekeys;
}

void DeviceNode::hello(std::uint64_t t_us) noexcept {
  if (!hello_active_ || t_us < next_hello_us_) {
    return;
  }
  // On the grid while less than a period late (as the free-running states).
  const bool on_grid = next_hello_us_ + cfg_.hello_period_us > t_us;
  const std::uint64_t next = on_grid ? next_hello_us_ + cfg_.hello_period_us : t_us + cfg_.hello_period_us;
  proto::KeyHelloView h;
  h.link = static_cast<std::uint8_t>(link_);
  h.key_id = key_id_;
  h.nonce = nonce_;
  proto::CanFrame f;
  proto::encode_key_hello(h, hello_counter_, &f);
  hello_counter_ = static_cast<std::uint8_t>(hello_counter_ + 1U);
  auth::seal(mac_p_, auth::slot_long_term(link_), proto::key_hello_msg(h.link), nonce_, &f);
  std::fill(f.data.begin() + f.len, f.data.end(), std::uint8_t{0});
  f.iface = iface_;
  f.timestamp_us = t_us;
  push_tx(f);
  ++counters_.tx_hellos;
  next_hello_us_ = next;
}

void DeviceNode::check_watchdog(std::uint64_t t_us) noexcept {
  if (have_cmd_ && !watchdog_expired_ && !cfg_.bad.ignore_watchdog &&
      t_us - last_cmd_us_ > static_cast<std::uint64_t>(cfg_.watchdog_ms) * 1000U) {
    watchdog_expired_ = true;
    ++counters_.watchdog_trips;
    latch_safe();
    if (keyed_) {
      begin_rekey(t_us);  // the Cycle baseline stays: only a session resets it
    }
  }
}

void DeviceNode::free_run(std::uint64_t t_us) noexcept {
  if (cfg_.bad.no_free_run || !keyed_) {
    return;  // unkeyed: nothing it could authenticate
  }
  const bool box_silent = !heard_ || t_us - last_heard_us_ >= 2U * static_cast<std::uint64_t>(cfg_.period_us);
  const bool due = !sent_any_ || t_us >= next_free_us_;
  const bool answered = answered_since_free_run_;
  answered_since_free_run_ = false;
  if (box_silent && due && answered) {
    // A command read late (the process was not scheduled for two periods) was
    // just answered: the box is talking. No free-running frame repeating that
    // echo now; the grid restarts from here (a conformance run on a loaded
    // machine saw the answer and such a frame 0.8 ms apart: an "extra answer").
    next_free_us_ = t_us + cfg_.period_us;
    return;
  }
  if (box_silent && due) {
    // On the grid while less than a period late; after a longer stall, one
    // frame now and the grid restarts from it (never a burst of old ones).
    const bool on_grid = sent_any_ && next_free_us_ + cfg_.period_us > t_us;
    const std::uint64_t next = on_grid ? next_free_us_ + cfg_.period_us : t_us + cfg_.period_us;
    send_state(last_echo_, t_us, false);
    next_free_us_ = next;
  }
}

void DeviceNode::reseal_state(proto::CanFrame* f) const noexcept {
  if (!keyed_) {
    return;
  }
  const std::uint16_t crc = proto::e2e_crc(proto::message(state_msg_), f->data.data());  // intact first: decodable
  f->data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
  f->data[1] = static_cast<std::uint8_t>(crc >> 8U);
  proto::StateView v;
  if (proto::decode_state(*f, state_msg_, &v) != proto::Integrity::kOk) {
    return;
  }
  auth::seal(mac_p_, auth::slot_session(link_), state_msg_, auth::rebuild_freshness(last_echo_, v.echo_cycle), f);
}

void DeviceNode::reboot(std::uint64_t now_us) noexcept {
  latch_safe();
  keyed_ = false;
  have_old_key_ = false;
  session_ = 0;
  cycle_hi_ = 0;
  have_cmd_ = false;
  heard_ = false;
  watchdog_expired_ = false;
  have_cycle_ = false;
  last_cycle_ = 0;
  rx_check_.reset();
  sent_any_ = false;
  answered_since_free_run_ = false;
  last_echo_ = 0;
  tx_counter_ = 0;
  hello_counter_ = 0;
  tx_head_ = 0;
  tx_count_ = 0;
  if (!cfg_.bad.reuses_nonce) {
    ++rekey_count_;  // a reboot draws a fresh Nonce like a re-key
  }
  nonce_ = draw_nonce();
  nonce_open_ = true;
  hello_active_ = true;
  next_hello_us_ = now_us;
}

void DeviceNode::go_safe() noexcept {
  applying_ = false;
  clipped_ = false;
  target_ = Vec4::Zero();
  wrench_ = Vec4::Zero();
}

void DeviceNode::latch_safe() noexcept {
  go_safe();
  if (!cfg_.bad.resume_without_disable) {
    need_disable_ = true;
  }
}

bool DeviceNode::cycle_accepted(std::uint64_t cycle) const noexcept {
  if (!have_cycle_ || cfg_.bad.old_cycle) {
    return true;  // the first command under a session: the baseline
  }
  if (cycle <= last_cycle_) {
    return false;  // repeated or old: under one key the box's cycle never goes back
  }
  // After the watchdog the box's cycle went on meanwhile: any advance.
  return watchdog_expired_ || cycle - last_cycle_ <= cfg_.max_counter_step;
}

std::uint64_t DeviceNode::command_freshness(std::uint32_t cycle) const noexcept {
  if (!have_cycle_) {
    return auth::baseline_cycle(cycle_hi_, cycle);  // the baseline: nearest to the KEY_SESSION's CycleHi << 32
  }
  return auth::rebuild_freshness(last_cycle_, cycle);
}

bool DeviceNode::command_authentic(const proto::CanFrame& f, std::uint64_t freshness) noexcept {
  if (cfg_.bad.no_mac_check) {
    return true;
  }
  if (auth::verify(mac_p_, auth::slot_session(link_), cmd_msg_, freshness, f)) {
    return true;
  }
  return cfg_.bad.keeps_old_key && have_old_key_ && auth::verify(mac_p_, kOldSessionSlot, cmd_msg_, freshness, f);
}

void DeviceNode::on_key_session(const proto::CanFrame& f) noexcept {
  proto::KeySessionView k;
  const bool mine = proto::decode_key_session(f, &k) == proto::Integrity::kOk &&
                    k.link == static_cast<std::uint8_t>(link_) && k.key_id == key_id_;
  const bool asked = cfg_.bad.any_key_session || (nonce_open_ && k.nonce == nonce_);
  if (!mine || !asked || applying_ ||
      !auth::verify(mac_p_, auth::slot_long_term(link_), proto::Msg::kKeySession, k.nonce, f)) {
    ++counters_.rx_key_ignored;
    return;
  }
  if (cfg_.bad.keeps_old_key && keyed_) {
    auth::install_session_key(mac_p_, auth::slot_long_term(link_), kOldSessionSlot, link_, session_, key_nonce_, true);
    have_old_key_ = true;
  }
  auth::install_session_key(mac_p_, auth::slot_long_term(link_), auth::slot_session(link_), link_, k.session, k.nonce,
                            true);
  keyed_ = true;
  session_ = k.session;
  cycle_hi_ = k.cycle_hi;
  key_nonce_ = k.nonce;
  nonce_open_ = false;  // one adoption per Nonce: a second copy is a replay
  hello_active_ = false;
  have_cycle_ = false;  // the next verified command sets the baseline
  rx_check_.reset();    // and the alive counter's
  latch_safe();
  ++counters_.sessions_adopted;
}

void DeviceNode::apply_bounded(const Vec4& target) noexcept {
  applying_ = true;
  if (cfg_.bad.no_wrench_bound) {
    target_ = target;
    wrench_ = target;  // at once, unbounded
    clipped_ = false;
    return;
  }
  clipped_ = false;
  target_ = target;
  const double f = target_.head<3>().norm();
  if (f > limits_.force_N) {
    target_.head<3>() *= limits_.force_N / f;  // along its own direction
    clipped_ = true;
  }
  if (!cfg_.bad.no_torque_bound && std::abs(target_(3)) > limits_.torque_Nm) {
    target_(3) = std::copysign(limits_.torque_Nm, target_(3));
    clipped_ = true;
  }
  if (cfg_.bad.no_torque_bound) {
    wrench_(3) = target_(3);  // at once, unbounded
  }
  counters_.rx_limited += limited() ? 1U : 0U;
}

void DeviceNode::slew(double h_s) noexcept {
  if (!applying_ || cfg_.bad.no_wrench_bound) {
    return;
  }
  Vec3 df = target_.head<3>() - wrench_.head<3>();
  const double df_max = limits_.force_rate_N_per_s * h_s;
  const double n = df.norm();
  if (n > df_max) {
    df *= df_max / n;
  }
  const double dm_max = cfg_.bad.no_torque_bound ? kInf : limits_.torque_rate_Nm_per_s * h_s;
  const double dm = std::clamp(target_(3) - wrench_(3), -dm_max, dm_max);
  wrench_.head<3>() += df;
  wrench_(3) += dm;
}

bool DeviceNode::limited() const noexcept {
  if (!applying_ || cfg_.bad.no_wrench_bound) {
    return false;
  }
  // Behind the command by more than the rate allows in one period: the
  // command's own rate exceeds the bound (a box moving at or below the rate
  // never makes the node report it).
  const double period_s = static_cast<double>(cfg_.period_us) * 1e-6;
  const Vec4 lag = target_ - wrench_;
  return clipped_ || lag.head<3>().norm() > limits_.force_rate_N_per_s * period_s * (1.0 + 1e-9) ||
         (!cfg_.bad.no_torque_bound && std::abs(lag(3)) > limits_.torque_rate_Nm_per_s * period_s * (1.0 + 1e-9));
}

void DeviceNode::set_chain_closed(bool closed) noexcept {
  chain_closed_ = closed;
  if (!closed) {
    latch_safe();  // the robot's own safety controller stops it; back only after Enable = 0
  }
}

void DeviceNode::set_node_fault(bool fault, std::uint8_t code) noexcept {
  node_fault_ = fault;
  node_fault_code_ = fault ? code : 0;
  if (fault) {
    latch_safe();
  }
}

void DeviceNode::on_frame(const proto::CanFrame& f, std::uint64_t now_us) noexcept {
  advance_to(now_us);
  if (f.id == proto::kIdKeySession) {
    on_key_session(f);
    return;
  }
  if (f.id != proto::message(cmd_msg_).id) {
    proto::StatusView st;
    if (f.id == proto::kIdBoxStatus && proto::decode_status(f, &st) == proto::Integrity::kOk) {
      status_ = st;
      have_status_ = true;
      ++counters_.rx_status;
    } else {
      ++counters_.rx_other;
    }
    return;
  }
  proto::CommandView v;
  if (proto::decode_command(f, cmd_msg_, &v) != proto::Integrity::kOk) {
    ++counters_.rx_bad;
    on_bad_frame(now_us);
    return;
  }
  if (!keyed_) {
    ++counters_.rx_unkeyed;  // no key to verify it with: discarded (not a bad frame, not the box talking)
    return;
  }
  const std::uint64_t cycle = command_freshness(v.cycle);
  if (!command_authentic(f, cycle)) {
    ++counters_.rx_bad_mac;  // before the counter and Cycle rules: a forged frame changes no state
    on_bad_frame(now_us);
    return;
  }
  const E2eVerdict counter = rx_check_.check(f.data[2], cfg_.max_counter_step);
  if (counter != E2eVerdict::kValid) {
    // kStale (a repeat) or kBadCounter (a jump): CounterCheck returns none of the box-side kinds.
    ++(counter == E2eVerdict::kStale ? counters_.rx_stale : counters_.rx_bad);
    on_bad_frame(now_us);
    return;
  }
  if (!cycle_accepted(cycle)) {
    ++counters_.rx_old_cycle;  // discarded like a bad frame: neither safe nor "the box talking"
    return;
  }
  have_cycle_ = true;
  last_cycle_ = cycle;
  const std::uint64_t at = std::max(now_us, t_us_);
  heard_ = true;
  last_heard_us_ = at;  // the box is talking (free-running frames stop), even when the value is unusable
  if (!all_finite(v.wrench)) {
    // "Not available" in a command: not a command to act on (contract), and
    // not a valid one for the watchdog either; safe until Enable = 0.
    ++counters_.rx_invalid_value;
    latch_safe();
    send_state(cycle, at, true);
    return;
  }
  ++counters_.rx_valid;
  cmd_ = v;
  have_cmd_ = true;
  watchdog_expired_ = false;
  hello_active_ = false;  // a command under the current key ends a re-key (the same box session)
  const bool able = !node_fault_ && chain_closed_;
  if (able && !v.enable) {
    need_disable_ = false;  // the box deliberately commanded Enable = 0: Enable = 1 may start the node again
  }
  const bool run = able && !need_disable_ && (v.enable || cfg_.bad.ignore_hold);
  if (run) {
    apply_bounded(v.wrench);
  } else {
    counters_.enable_refused += (v.enable && able) ? 1U : 0U;
    go_safe();  // Enable = 0 (HOLD / zero force), latched safe, or a fault of the node's own
  }
  last_cmd_us_ = at;
  send_state(cycle, at, true);
}

void DeviceNode::on_bad_frame(std::uint64_t now_us) noexcept {
  // A conforming node does nothing more: discarded and counted, it neither
  // makes the node safe nor counts as the box talking (CONTROL_SPEC 7).
  const std::uint64_t at = std::max(now_us, t_us_);
  if (cfg_.bad.safe_on_bad_frame) {
    latch_safe();
  }
  if (cfg_.bad.bad_frame_talks) {
    heard_ = true;
    last_heard_us_ = at;  // no free-running states
    if (have_cmd_) {
      last_cmd_us_ = at;  // feeds the watchdog
    }
  }
}

void DeviceNode::send_state(std::uint64_t echo, std::uint64_t stamp_us, bool answer) noexcept {
  DeviceState s = sample_state(time_s());
  if (!cfg_.bad.unwrapped_yaw) {
    s.pose(3) = wrap(s.pose(3));
  }
  if (cfg_.bad.flip_wrench_sign) {
    s.wrench = -s.wrench;
  }
  s.node_fault = node_fault_;
  s.node_fault_code = node_fault_code_;
  s.chain_closed = chain_closed_;

  proto::StateView view;
  view.state = s;
  // A node reports what it applies; one that lies claims what the box asked for.
  view.enabled = cfg_.bad.lie_enabled ? (applying_ && cmd_.enable) : applying_;
  // wrong_echo: an authentic frame answering from a stale sample (sealed for the Cycle it echoes).
  const std::uint64_t echoed = (cfg_.bad.wrong_echo && echo > 0U) ? echo - 1U : echo;
  view.echo_cycle = static_cast<std::uint32_t>(echoed & 0xFFFFFFFFU);
  view.limited = limited() && !cfg_.bad.no_limited_bit;
  counters_.tx_limited += view.limited ? 1U : 0U;

  proto::CanFrame f;
  proto::encode_state(state_msg_, view, tx_counter_, &f);
  if (!cfg_.bad.frozen_counter) {
    tx_counter_ = static_cast<std::uint8_t>(tx_counter_ + 1U);
  }
  auth::seal(mac_p_, auth::slot_session(link_), state_msg_, echoed, &f);  // the frame misbehaviours below come after
  if (cfg_.bad.short_frames) {
    proto::MessageDef shorter = proto::message(state_msg_);
    shorter.len = shorter_fd_length(shorter.len);
    f.len = shorter.len;
    const std::uint16_t crc = proto::e2e_crc(shorter, f.data.data());
    f.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
    f.data[1] = static_cast<std::uint8_t>(crc >> 8U);
  }
  if (cfg_.bad.classic_frames) {
    f.fd = false;
    f.brs = false;
    f.len = 8;
  }
  if (cfg_.bad.bad_crc) {
    f.data[0] = static_cast<std::uint8_t>(f.data[0] ^ 0x5AU);
  }
  std::fill(f.data.begin() + f.len, f.data.end(), std::uint8_t{0});
  f.iface = iface_;
  f.timestamp_us = stamp_us;
  push_tx(f);

  if (answer) {
    next_free_us_ = stamp_us + cfg_.period_us;  // a free-running frame only a period after the last answer
  }
  sent_any_ = true;
  if (answer) {
    last_echo_ = echo;
    answered_since_free_run_ = true;
    ++counters_.tx_answers;
  } else {
    ++counters_.tx_free_run;
  }
}

void DeviceNode::push_tx(const proto::CanFrame& f) noexcept {
  if (tx_count_ == kTxCapacity) {
    tx_head_ = (tx_head_ + 1U) % kTxCapacity;  // drop the oldest: the newest state matters
    --tx_count_;
    ++counters_.tx_dropped;
  }
  tx_[(tx_head_ + tx_count_) % kTxCapacity] = f;
  ++tx_count_;
}

std::size_t DeviceNode::take_tx(proto::CanFrame* out, std::size_t cap) noexcept {
  const std::size_t n = std::min(cap, tx_count_);
  for (std::size_t i = 0; i < n; ++i) {
    out[i] = tx_[tx_head_];
    tx_head_ = (tx_head_ + 1U) % kTxCapacity;
  }
  tx_count_ -= n;
  return n;
}

// ----------------------------------------------------------------- master

}  // namespace cutbox::node
