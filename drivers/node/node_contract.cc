#include "cutbox/node/contract.h"

#include <algorithm>
#include <cmath>

#include "cutbox/envelope.h"

namespace cutbox::node {

std::uint32_t contract_watchdog_ms(const Params& p) noexcept {
  const std::uint32_t box_ms = std::max(p.watchdog.master_timeout_ms, p.watchdog.slave_timeout_ms);
  const std::uint32_t four_periods_ms = (4U * p.loop.period_us + 999U) / 1000U;
  std::uint32_t wd_ms = 0;
  if (p.loop.period_us <= 1000U) {
    wd_ms = std::max({20U, 2U * box_ms, four_periods_ms});
  } else {
    const auto two_and_a_half = static_cast<std::uint32_t>(std::ceil(2.5 * static_cast<double>(box_ms)));
    wd_ms = std::max({100U, two_and_a_half, four_periods_ms});
  }
  // A node of a cell stops by its own watchdog within the safety envelope's bound
  // (docs/envelope.md); every box timeout inside the envelope is at most that.
  if (p.image.target == kImageTargetCell) {
    wd_ms = std::min(wd_ms, kNodeWatchdogMaxMs);
  }
  return wd_ms;
}

NodeConfig node_contract(const Params& p, std::uint32_t watchdog_ms, const NodeMisbehaviour& bad) noexcept {
  NodeConfig c;
  c.bad = bad;
  c.period_us = p.loop.period_us;
  c.watchdog_ms = watchdog_ms != 0 ? watchdog_ms : contract_watchdog_ms(p);
  c.max_counter_step = static_cast<std::uint8_t>(std::min<std::uint32_t>(255U, p.e2e.max_counter_step));
  return c;
}

}  // namespace cutbox::node
