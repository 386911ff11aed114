// The device contract's node configuration (docs/device_contract.md), written
// once for every node: a gateway for a real device, the simulators
// (cutbox-sim), the conformance tool, the trial runner, the soak, the fault
// matrix and the tests. Part of the node kit (find_package(cutbox): cutbox::node).
#pragma once

#include <cstdint>

#include "cutbox/core.h"
#include "cutbox/node/device_node.h"

namespace cutbox::node {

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
/// For a cell image never above the safety envelope's kNodeWatchdogMaxMs.
std::uint32_t contract_watchdog_ms(const Params& p) noexcept;

/// A node configuration for the parameters the box runs on: nominal period
/// loop.period_us, max counter step e2e.max_counter_step, the watchdog
/// `watchdog_ms` (0: contract_watchdog_ms(p)), misbehaving as `bad` says.
NodeConfig node_contract(const Params& p, std::uint32_t watchdog_ms = 0, const NodeMisbehaviour& bad = {}) noexcept;

}  // namespace cutbox::node
