// cutbox-conformance: the verdict (one Check per contract rule, the measured
// values) and its writers: one line per check on stdout (report_text.cc), the
// same as JSON with --json FILE (report_json.cc).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace cutbox::conformance {

struct Check {
  std::string name;
  bool pass;
  std::string detail;
};

/// The measured values the JSON report carries beside the checks.
struct Metrics {
  double move_mm = 0.0;
  double hold_mm = 0.0;
  double watchdog_safe_ms = -1.0;
  double bound_ratio_force = 0.0;
  double bound_ratio_torque = 0.0;
  double node_force_limit_N = 0.0;
  double node_torque_limit_Nm = 0.0;
  double node_rate_limit_Nps = 0.0;
  double node_torque_rate_limit_Nmps = 0.0;
  double badframe_safe_ms = -1.0;
  double rate_bad_fps = 0.0;
  double rate_listen_fps = 0.0;
  double rate_silent_fps = 0.0;
  double rate_listen_raw_fps = 0.0;
  double rate_silent_raw_fps = 0.0;
  double hello_fps = 0.0;
  double hello_rekey_fps = 0.0;
  std::uint64_t state_mac_failures = 0;
  double forged_moved_mm = 0.0;
  std::uint64_t replay_answers = 0;
};

struct Report {
  std::string role;    // "master" or "slave"
  std::string ifname;  // the interface the node was checked on
  std::uint64_t period_us = 0;
  std::uint32_t watchdog_ms = 0;
  std::vector<Check> checks;
  Metrics metrics;

  std::size_t failed() const noexcept;
  bool pass() const noexcept { return failed() == 0; }
};

/// "PASS|FAIL name detail", one line per check, then the verdict line.
void print_text(const Report& r, std::FILE* out);

/// The report as JSON: role, pass, period_us, watchdog_ms, checks (name ->
/// {pass, detail}, in the order checked), then the measured values.
nlohmann::ordered_json to_json(const Report& r);

/// Writes to_json(r) to `path`; false with *error when it cannot.
bool write_json(const Report& r, const std::string& path, std::string* error);

}  // namespace cutbox::conformance
