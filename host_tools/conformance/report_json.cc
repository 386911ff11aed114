#include <fstream>
#include <utility>

#include "conformance/report.h"

namespace cutbox::conformance {

nlohmann::ordered_json to_json(const Report& r) {
  nlohmann::ordered_json j;
  j["role"] = r.role;
  j["pass"] = r.pass();
  j["period_us"] = r.period_us;
  j["watchdog_ms"] = r.watchdog_ms;
  nlohmann::ordered_json checks = nlohmann::ordered_json::object();
  for (const Check& c : r.checks) {
    checks[c.name] = {{"pass", c.pass}, {"detail", c.detail}};
  }
  j["checks"] = std::move(checks);
  const Metrics& m = r.metrics;
  j["move_mm"] = m.move_mm;
  j["hold_mm"] = m.hold_mm;
  j["watchdog_safe_ms"] = m.watchdog_safe_ms;
  j["bound_ratio_force"] = m.bound_ratio_force;
  j["bound_ratio_torque"] = m.bound_ratio_torque;
  j["node_force_limit_N"] = m.node_force_limit_N;
  j["node_torque_limit_Nm"] = m.node_torque_limit_Nm;
  j["node_rate_limit_Nps"] = m.node_rate_limit_Nps;
  j["node_torque_rate_limit_Nmps"] = m.node_torque_rate_limit_Nmps;
  j["badframe_safe_ms"] = m.badframe_safe_ms;
  j["rate_bad_fps"] = m.rate_bad_fps;
  j["rate_listen_fps"] = m.rate_listen_fps;
  j["rate_silent_fps"] = m.rate_silent_fps;
  j["rate_listen_raw_fps"] = m.rate_listen_raw_fps;
  j["rate_silent_raw_fps"] = m.rate_silent_raw_fps;
  j["hello_fps"] = m.hello_fps;
  j["hello_rekey_fps"] = m.hello_rekey_fps;
  j["state_mac_failures"] = m.state_mac_failures;
  j["forged_moved_mm"] = m.forged_moved_mm;
  j["replay_answers"] = m.replay_answers;
  return j;
}

bool write_json(const Report& r, const std::string& path, std::string* error) {
  std::ofstream out(path);
  // Details are ASCII; replace guards against a byte that is not UTF-8 (never throws).
  out << to_json(r).dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace) << "\n";
  if (!out) {
    *error = "cannot write " + path;
    return false;
  }
  return true;
}

}  // namespace cutbox::conformance
