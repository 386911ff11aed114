#include "box_cycle.h"

#include <algorithm>

namespace cutbox {

BoxCycle::BoxCycle(Box& box, const BoxPorts& ports) noexcept : box_(box), ports_(ports) {}

Port* BoxCycle::port_for(std::uint8_t iface) const noexcept {
  switch (iface) {
    case kBusMaster:
      return ports_.master;
    case kBusSlave:
      return ports_.slave;
    case kBusTrace:
      return ports_.trace;
    case kBusConsole:
      return ports_.console;
    default:
      return nullptr;
  }
}

std::size_t BoxCycle::drain(Port* p, std::uint8_t bus, std::size_t at, std::size_t budget) noexcept {
  if (p == nullptr || at >= rx_.size()) {
    return 0;
  }
  budget = std::min(budget, rx_.size() - at);
  const std::size_t n = p->recv_all(rx_.data() + at, budget);
  if (n >= budget) {
    ++counters_.rx_budget_hits[bus];
  }
  return n;
}

std::uint32_t BoxCycle::send(const Box::TxBatch& tx) noexcept {
  std::uint32_t refused = 0;
  for (std::size_t i = 0; i < tx.count; ++i) {
    const proto::CanFrame& f = tx.frames[i];
    Port* p = port_for(f.iface);
    if (p == nullptr) {
      ++counters_.no_port;
    } else if (p->send(f)) {
      ++counters_.tx_frames;
    } else {
      ++refused;
    }
  }
  counters_.tx_failed += refused;
  return refused;
}

const Box::TxBatch& BoxCycle::run(std::uint64_t now_us, const LoopStats& stats) noexcept {
  // Each port its own budget and its own part of rx_ (3 x kRxBudgetPerBus =
  // kMaxRxPerCycle): a flood on one bus leaves the others' frames to be read
  // in this cycle; the flood's surplus waits in its kernel queue.
  static_assert(Box::kMaxRxPerCycle >= 3 * Box::kRxBudgetPerBus, "one budget per read bus");
  std::size_t n = drain(ports_.master, kBusMaster, 0, master_drain_);
  if (ports_.slave != ports_.master) {
    n += drain(ports_.slave, kBusSlave, n, Box::kRxBudgetPerBus);
  }
  if (ports_.console != ports_.master && ports_.console != ports_.slave) {
    n += drain(ports_.console, kBusConsole, n, Box::kRxBudgetPerBus);
  }
  counters_.rx_frames += n;
  last_rx_count_ = n;

  CycleInput in;
  in.bus[kBusMaster] = (ports_.master != nullptr) ? ports_.master->health() : BusHealth{};
  in.bus[kBusSlave] = (ports_.slave == ports_.master)
                          ? in.bus[kBusMaster]
                          : ((ports_.slave != nullptr) ? ports_.slave->health() : BusHealth{});
  in.now_us = now_us;
  in.rx = rx_.data();
  in.rx_count = n;
  in.loop = stats;
  in.tx_failed = refused_last_;
  const Box::TxBatch& tx = box_.step(in);
  refused_last_ = send(tx);
  ++counters_.cycles;
  return tx;
}

void BoxCycle::send_final() noexcept {
  // The box builds them (next Cycle, next alive counters, sealed like every command).
  const Box::TxBatch& tx = box_.final_frames();
  const std::uint64_t no_port_before = counters_.no_port;
  const std::uint32_t refused = send(tx);
  // A frame without a port is not sent either.
  const auto unsent = static_cast<std::uint32_t>(refused + (counters_.no_port - no_port_before));
  counters_.final_sent = true;
  counters_.final_failed += unsent;
}

}  // namespace cutbox
