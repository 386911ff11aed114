// The device contract's node configuration: the node kit's
// (drivers/node/include/cutbox/node/contract.h), under the simulators' names.
#pragma once

#include "cutbox/node/contract.h"
#include "sim/device_node.h"

namespace cutbox::sim {

using node::contract_watchdog_ms;
using node::node_contract;

}  // namespace cutbox::sim
