// What the bus tools (cutbox-sim, cutbox-console, cutbox-record,
// cutbox-conformance) share: the parameter source they run on (the same
// source, image or store as the box), names from the protocol's value tables,
// flag parsing, the simulators' scene, and the node watchdog rule.
// Host side: allocates, prints; never used inside the box.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cutbox/core_io.h"
#include "cutbox/params_generated.h"
#include "plant/clay.h"
#include "plant/master_device.h"
#include "plant/slave_robot.h"
#include "sim/device_node.h"

namespace cutbox::tools {

// ----------------------------------------------------------------- parameters

/// Where a tool takes its parameters from: at most one of the three is set
/// (none: the schema defaults).
struct ParamsChoice {
  std::string params_path;  ///< --params FILE: a TOML source
  std::string image_path;   ///< --image FILE: a compiled image (cutbox-param compile)
  std::string store_path;   ///< --store FILE: the A/B store the box boots from
};

/// nullptr when at most one of --params, --image, --store is given, else the
/// message naming the conflict (a usage error: tools exit 2 on it).
const char* params_choice_conflict(const ParamsChoice& choice) noexcept;

struct LoadedParams {
  Params params = default_params();
  std::string note;  ///< one line: "schema defaults", "source FILE", "image FILE (sequence N)", ...
};

/// Loads and validates the parameters. False with *error (one or more lines,
/// each naming the file and what is wrong) when they cannot be used: a tool
/// never runs on defaults in place of a broken file.
bool load_params(const ParamsChoice& choice, LoadedParams* out, std::string* error);

/// The node-side watchdog when none is given (docs/device_contract.md):
///   period <= 1 ms (a real-time profile): max(20 ms, 2 x box timeout, 4 periods):
///     20 ms on the defaults (box timeouts 10 ms), as the contract recommends;
///   period > 1 ms (a declared emulator profile, docs/vcan.md): max(100 ms,
///     2.5 x box timeout, 4 periods): 100 ms on the emulator profile (40 ms).
/// Why longer than the box's timeout: the box must see a lost node first and
/// latch the fault itself (with its cause) before the node goes safe on its
/// own; under user-mode-linux the guest also stalls for 100-220 ms as a whole,
/// and a node that trips on every stall would drop out of ACTIVE at random.
/// The box timeout is the larger of watchdog.master_timeout_ms and slave_timeout_ms.
std::uint32_t default_node_watchdog_ms(const Params& p) noexcept;

/// A node's declared limits against the safety envelope of a cell image
/// (firmware/src/envelope.cc, docs/envelope.md): while its watchdog runs a node
/// applies the last command bounded by its own limits, and the envelope's travel
/// derivations assume those are at most the box's output bounds for its role
/// (limits.F_m_max_N, M_m_max_Nm, F_m_rate_max_Nps, M_m_rate_max_Nmps for the
/// master; F_s_..., M_s_... for the slave). One line per limit above its bound,
/// naming the value, the bound and the row ("force limit 60 N above the
/// envelope's 50 N (limits.F_s_max_N)"); empty when every one is inside. A row
/// missing from the envelope is a violation (fail closed).
std::vector<std::string> node_limits_outside_envelope(sim::NodeRole role, const sim::NodeLimits& limits);

// ----------------------------------------------------------------- names

/// The name of `value` in the protocol's value table `table` ("State",
/// "Mode", "Phase", "Request", "FaultCode", "Event"), or "?" when unknown.
const char* value_name(const char* table, std::int64_t value) noexcept;
/// The value of `name` (case-insensitive) in `table`; false when unknown.
bool value_of_name(const char* table, const std::string& name, std::int64_t* value) noexcept;
/// The names of `table` joined with '|' (for usage texts).
std::string value_names(const char* table);

// ----------------------------------------------------------------- flags

/// Whole decimal number in [lo, hi]; false when not one.
bool parse_u64(const char* s, std::uint64_t lo, std::uint64_t hi, std::uint64_t* out) noexcept;
/// Finite decimal number in [lo, hi]; false when not one.
bool parse_double(const char* s, double lo, double hi, double* out) noexcept;

/// Parses a comma-separated list of NodeMisbehaviour names ("ignore_hold",
/// "lie_enabled", "ignore_watchdog", "bad_crc", "frozen_counter", "wrong_echo", "no_free_run",
/// "classic_frames", "short_frames", "flip_wrench_sign", "unwrapped_yaw", and
/// the contract's: "resume_without_disable", "old_cycle", "no_wrench_bound",
/// "no_limited_bit", "no_torque_bound", "safe_on_bad_frame", "bad_frame_talks").
/// False with *error naming the unknown one.
bool parse_misbehaviour(const std::string& list, sim::NodeMisbehaviour* out, std::string* error);
/// Every misbehaviour name joined with '|'.
std::string misbehaviour_names();

// ----------------------------------------------------------------- scene

/// The simulators' scene (the one of cutbox-demo): the blade 5 mm above the
/// left part of the clay slab, the master handle above it.
struct Scene {
  Vec4 master_start{-0.08, 0.0, 0.03, 0.0};
  Vec4 slave_start{-0.08, 0.0, 0.005, 0.0};
  plant::MasterParams master;
  plant::SlaveParams slave;
  plant::ClayParams clay;
};

/// A node configuration for the parameters the box runs on: nominal period =
/// loop.period_us, max counter step = e2e.max_counter_step, the given watchdog.
sim::NodeConfig node_config(const Params& p, std::uint32_t watchdog_ms) noexcept;

}  // namespace cutbox::tools
