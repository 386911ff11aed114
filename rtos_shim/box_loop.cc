#include "box_loop.h"

namespace cutbox {

BoxLoop::BoxLoop(Box& box, PeriodicLoop& loop, const BoxPorts& ports, SdNotifier* notifier) noexcept
    : loop_(loop), notifier_(notifier), cycle_(box, ports) {}

void BoxLoop::cycle() noexcept {
  const std::uint64_t now = loop_.clock().now_us();
  cycle_.run(now, loop_.box_stats());
  if (notifier_ != nullptr) {
    notifier_->watchdog_tick(now);
  }
}

void BoxLoop::send_safe_commands() noexcept { cycle_.send_final(); }

BoxLoop::End BoxLoop::run(const volatile std::sig_atomic_t* stop, std::uint64_t max_cycles) noexcept {
  if (notifier_ != nullptr) {
    notifier_->notify("READY=1");
  }
  End end = End::kCycleLimit;
  loop_.start();
  while (max_cycles == 0 || cycle_.counters().cycles < max_cycles) {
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
