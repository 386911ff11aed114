// The frames themselves: node, alone, frames, counter, values, chain, boot, buttons, rest.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "conformance/checks.h"

namespace cutbox::conformance {
namespace {

bool finite4(const Vec4& v) {
  return std::isfinite(v(0)) && std::isfinite(v(1)) && std::isfinite(v(2)) && std::isfinite(v(3));
}

void check_integrity(Evaluation* e) {
  const std::vector<Rx>& rx = e->rec.rx;
  std::uint64_t not_fd = 0;
  std::uint64_t no_brs = 0;
  std::uint64_t bad_len = 0;
  std::uint64_t bad_crc = 0;
  std::uint64_t bad_mac = 0;
  for (const Rx& r : rx) {
    bad_mac += (r.decoded && r.key < 0) ? 1U : 0U;
    not_fd += r.fd ? 0U : 1U;
    no_brs += (r.fd && !r.brs) ? 1U : 0U;
    bad_len += r.integrity == proto::Integrity::kBadLength ? 1U : 0U;
    bad_crc += r.integrity == proto::Integrity::kBadCrc ? 1U : 0U;
  }
  e->metrics.state_mac_failures = bad_mac;
  e->add("frames", !rx.empty() && not_fd + no_brs + bad_len + bad_crc + bad_mac == 0,
         std::to_string(rx.size()) + " state frames: " + std::to_string(not_fd) + " not CAN FD, " +
             std::to_string(no_brs) + " without BRS, " + std::to_string(bad_len) + " of another length than " +
             std::to_string(e->role.state_def->len) + ", " + std::to_string(bad_crc) + " with a bad CRC, " +
             std::to_string(bad_mac) + " intact but failing their MAC under every session key this tool issued");
  std::uint64_t ctr_bad = 0;
  std::uint64_t ctr_same = 0;
  for (std::size_t i = 1; i < rx.size(); ++i) {
    const auto d = static_cast<std::uint8_t>(rx[i].counter - rx[i - 1].counter);
    ctr_same += d == 0 ? 1U : 0U;
    ctr_bad += d != 1 ? 1U : 0U;
  }
  e->add("counter", rx.size() > 1 && ctr_bad == 0,
         std::to_string(ctr_bad) + " of " + std::to_string(rx.size() > 0 ? rx.size() - 1 : 0) + " steps not +1 (" +
             std::to_string(ctr_same) + " repeated)");
}

void check_values(Evaluation* e) {
  const bool master = e->role.master;
  std::uint64_t na = 0;
  std::uint64_t out_of_range = 0;
  double max_pos = 0.0;
  double yaw_min = 10.0;
  double yaw_max = -10.0;
  double max_v = 0.0;
  double max_f = 0.0;
  std::uint64_t decoded = 0;
  std::uint64_t saturated = 0;
  std::uint64_t limited = 0;
  std::uint64_t chain_open = 0;
  std::uint64_t chain_open_enabled = 0;
  std::uint64_t clutch_held = 0;
  // The velocity signals' ranges (frames v2: int24 on the slave, int32 on the
  // master); a value at a range's end is saturated: the node's real speed is unknown.
  const std::array<std::size_t, 4> vel_sig = {proto::sig::state::kVx, proto::sig::state::kVy, proto::sig::state::kVz,
                                              proto::sig::state::kVa};
  std::array<double, 4> vel_max{};
  for (std::size_t k = 0; k < vel_sig.size(); ++k) {
    const proto::SignalDef& d = e->role.state_def->signals[vel_sig[k]];
    vel_max[k] = d.max - 0.5 * d.scale;
  }
  for (const Rx& r : e->rec.rx) {
    if (!r.decoded) {
      continue;
    }
    ++decoded;
    const DeviceState& s = r.v.state;
    limited += r.v.limited ? 1U : 0U;
    clutch_held += (master && (s.buttons & kButtonClutch) != 0) ? 1U : 0U;
    if (!master && !s.chain_closed) {
      ++chain_open;
      chain_open_enabled += r.v.enabled ? 1U : 0U;
    }
    const bool finite = finite4(s.pose) && finite4(s.vel) && (master || finite4(s.wrench));
    na += finite ? 0U : 1U;  // decode maps INT32_MIN ("not available") to NaN
    if (!finite) {
      continue;
    }
    const double pos = s.pose.head<3>().norm();
    const double v = s.vel.head<3>().norm();
    const double f = master ? 0.0 : s.wrench.head<3>().norm();
    max_pos = std::max(max_pos, pos);
    yaw_min = std::min(yaw_min, s.pose(3));
    yaw_max = std::max(yaw_max, s.pose(3));
    max_v = std::max(max_v, v);
    max_f = std::max(max_f, f);
    bool sat = false;
    for (std::size_t k = 0; k < vel_sig.size(); ++k) {
      sat = sat || std::abs(s.vel(static_cast<Eigen::Index>(k))) >= vel_max[k];
    }
    saturated += sat ? 1U : 0U;
    const bool ok = pos <= 3.0 && s.pose(3) > -kPi && s.pose(3) <= kPi && v <= 10.0 && std::abs(s.vel(3)) <= 100.0 &&
                    f <= 500.0 && (master || std::abs(s.wrench(3)) <= 50.0) && !sat;
    out_of_range += ok ? 0U : 1U;
  }
  e->add("values", decoded > 0 && na == 0 && out_of_range == 0,
         std::to_string(decoded) + " decoded: " + std::to_string(na) + " with a 'not available' or non-finite value, " +
             std::to_string(out_of_range) + " out of range (" + std::to_string(saturated) +
             " with a velocity saturated at its signal's end, |v_i| >= " + fmt("%.3f", vel_max[0]) +
             " m/s or |yaw rate| >= " + fmt("%.3f", vel_max[3]) + " rad/s); max |p| " + fmt("%.3f", max_pos) +
             " m, yaw in [" + fmt("%.4f", yaw_min) + ", " + fmt("%.4f", yaw_max) + "] rad, max |v| " +
             fmt("%.3f", max_v) + " m/s" + (master ? "" : ", max |f_e| " + fmt("%.2f", max_f) + " N") + "; " +
             std::to_string(limited) + " with Limited = 1" +
             (master ? ", " + std::to_string(clutch_held) + " with the clutch held (Buttons bit 0)"
                     : ", " + std::to_string(chain_open) + " with the enabling chain open (ChainClosed = 0)"));
  if (!master) {
    e->add("chain", chain_open_enabled == 0,
           std::to_string(chain_open_enabled) + " of " + std::to_string(chain_open) +
               " frames with the enabling chain open report Enabled = 1 (want 0)");
  }
}

// The slave's Buttons and its wrench at rest (CONTROL_SPEC 8: the tare).
void check_rest(Evaluation* e) {
  std::uint64_t with_buttons = 0;
  std::uint64_t decoded = 0;
  std::uint64_t at_rest = 0;
  Vec4 sum = Vec4::Zero();
  for (const Rx& r : e->rec.rx) {
    if (!r.decoded) {
      continue;
    }
    ++decoded;
    with_buttons += r.v.state.buttons != 0 ? 1U : 0U;
    if (r.phase == Phase::kListen && finite4(r.v.state.wrench)) {
      sum += r.v.state.wrench;
      ++at_rest;
    }
  }
  e->add("buttons", with_buttons == 0,
         std::to_string(with_buttons) + " of " + std::to_string(decoded) +
             " frames with Buttons != 0 (want 0: "
             "only the master has buttons)");
  const Vec4 mean = at_rest > 0 ? Vec4(sum / static_cast<double>(at_rest)) : Vec4::Zero();
  const double f = mean.head<3>().norm();
  const double m = std::abs(mean(3));
  e->add("rest", at_rest > 0 && f < e->plan.tare_max_N && m < e->plan.tare_max_Nm,
         std::to_string(at_rest) + " frames at rest (before any command): mean wrench " + fmt("%.3f", mean(0)) + ", " +
             fmt("%.3f", mean(1)) + ", " + fmt("%.3f", mean(2)) + " N, " + fmt("%.4f", mean(3)) + " Nm (|f| " +
             fmt("%.3f", f) + " N, want < tare.max_N " + fmt("%.3g", e->plan.tare_max_N) +
             "; |m_z| want < tare.max_Nm " + fmt("%.3g", e->plan.tare_max_Nm) +
             "): the bias a tare in free air would take (CONTROL_SPEC 8)");
}

}  // namespace

void check_frames(Evaluation* e) {
  const Record& rec = e->rec;
  if (rec.rx.empty()) {
    e->add("node", false, "no " + std::string(e->role.state_def->name) + " frame at all on " + e->opt.ifname);
  }
  if (rec.foreign_cmds > 0) {
    e->add("alone", false,
           std::to_string(rec.foreign_cmds) + " " + proto::message(e->role.cmd_msg).name +
               " or KEY_SESSION frames from another sender: a box is on this bus; stop it first");
  }
  check_integrity(e);
  check_values(e);
  // boot: every frame before the first command is safe
  std::uint64_t boot_frames = 0;
  std::uint64_t boot_enabled = 0;
  for (const Rx& r : rec.rx) {
    if (r.phase == Phase::kListen && r.decoded) {
      ++boot_frames;
      boot_enabled += r.v.enabled ? 1U : 0U;
    }
  }
  e->add("boot", boot_frames > 0 && boot_enabled == 0,
         std::to_string(boot_frames) + " frames before any command, " + std::to_string(boot_enabled) +
             " with Enabled = 1");
  if (!e->role.master) {
    check_rest(e);
  }
}

}  // namespace cutbox::conformance
