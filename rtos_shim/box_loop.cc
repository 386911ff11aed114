#include "box_loop.h"

#include <algorithm>

#include "cutbox/node_codec.h"

namespace cutbox {

BoxLoop::BoxLoop(Box& box, PeriodicLoop& loop, const BoxPorts& ports, SdNotifier* notifier) noexcept
    : box_(box), loop_(loop), ports_(ports), notifier_(notifier) {}

Port* BoxLoop::port_for(std::uint8_t iface) const noexcept {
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

std::size_t BoxLoop::drain(Port* p, std::uint8_t bus, std::size_t at) noexcept {
  if (p == nullptr || at >= rx_.size()) {
    return 0;
  }
  const std::size_t budget = std::min(Box::kRxBudgetPerBus, rx_.size() - at);
  const std::size_t n = p->recv_all(rx_.data() + at, budget);
  if (n >= budget) {
    ++counters_.rx_budget_hits[bus];
  }
  return n;
}

void BoxLoop::cycle() noexcept {
  // Each port its own budget and its own part of rx_ (3 x kRxBudgetPerBus =
  // kMaxRxPerCycle): a flood on one bus leaves the others' frames to be read
  // in this cycle; the flood's surplus waits in its kernel queue.
  static_assert(Box::kMaxRxPerCycle >= 3 * Box::kRxBudgetPerBus, "one budget per read bus");
  std::size_t n = drain(ports_.master, kBusMaster, 0);
  if (ports_.slave != ports_.master) {
    n += drain(ports_.slave, kBusSlave, n);
  }
  if (ports_.console != ports_.master && ports_.console != ports_.slave) {
    n += drain(ports_.console, kBusConsole, n);
  }
  counters_.rx_frames += n;

  const BusHealth hm = (ports_.master != nullptr) ? ports_.master->health() : BusHealth{};
  const BusHealth hs =
      (ports_.slave == ports_.master) ? hm : ((ports_.slave != nullptr) ? ports_.slave->health() : BusHealth{});
  box_.set_bus_health(kBusMaster, hm);
  box_.set_bus_health(kBusSlave, hs);
  box_.set_loop_stats(loop_.box_stats());

  const std::uint64_t now = loop_.clock().now_us();
  const Box::TxBatch& tx = box_.step(now, rx_.data(), n);

  std::uint32_t failed = 0;
  for (std::size_t i = 0; i < tx.count; ++i) {
    const proto::CanFrame& f = tx.frames[i];
    Port* p = port_for(f.iface);
    if (p == nullptr) {
      ++counters_.no_port;
      continue;
    }
    if (p->send(f)) {
      ++counters_.tx_frames;
    } else {
      ++failed;
    }
  }
  if (failed > 0) {
    box_.note_tx_failed(failed);
    counters_.tx_failed += failed;
  }
  if (notifier_ != nullptr) {
    notifier_->watchdog_tick(now);
  }
  ++counters_.cycles;
}

void BoxLoop::send_safe_commands() noexcept {
  // The box builds them (next Cycle, next alive counters, sealed like every command).
  const Box::TxBatch& tx = box_.final_frames();
  std::uint32_t failed = 0;
  for (std::size_t k = 0; k < tx.count; ++k) {
    const proto::CanFrame& f = tx.frames[k];
    Port* p = port_for(f.iface);
    if (p == nullptr || !p->send(f)) {
      ++failed;
    } else {
      ++counters_.tx_frames;
    }
  }
  if (failed > 0) {
    box_.note_tx_failed(failed);
    counters_.tx_failed += failed;
  }
  counters_.final_sent = true;
  counters_.final_failed += failed;
}

BoxLoop::End BoxLoop::run(const volatile std::sig_atomic_t* stop, std::uint64_t max_cycles) noexcept {
  if (notifier_ != nullptr) {
    notifier_->notify("READY=1");
  }
  End end = End::kCycleLimit;
  loop_.start();
  while (max_cycles == 0 || counters_.cycles < max_cycles) {
    if (!loop_.wait(stop)) {
      end = End::kStopRequested;
      break;
    }
    cycle();
    loop_.end_cycle();
  }
  send_safe_commands();
  if (notifier_ != nullptr) {
    notifier_->notify("STOPPING=1");
  }
  return end;
}

}  // namespace cutbox
