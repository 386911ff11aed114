// Zero allocations in the daemon's loop: BoxLoop cycles (drain of the master,
// slave and console ports each with its budget, bus health, loop statistics,
// Box::step, send, watchdog ping) over LoopbackPorts on a fake clock, with a
// peer answering every command, floods beyond a port's budget, requests on the
// console port and faults injected, allocate nothing; a deliberate allocation
// is counted (positive control). Built only
// without sanitizers (they replace the allocator too).
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

#include "box_loop.h"
#include "clock.h"
#include "cutbox/node_codec.h"
#include "loopback_port.h"
#include "periodic_loop.h"
#include "sd_notify.h"
#include "support/alloc_counter.h"

namespace cutbox {
namespace {

class StepClock final : public Clock {
 public:
  std::uint64_t now_us() noexcept override { return now_; }
  void sleep_until_us(std::uint64_t t) noexcept override { now_ = (t > now_ ? t : now_) + 3; }
  std::uint64_t now_ = 1000000;
};

class Counting {
 public:
  Counting() {
    alloc_counter::reset();
    Eigen::internal::set_is_malloc_allowed(false);
    alloc_counter::set_counting(true);
  }
  ~Counting() {
    alloc_counter::set_counting(false);
    Eigen::internal::set_is_malloc_allowed(true);
  }
  Counting(const Counting&) = delete;
  Counting& operator=(const Counting&) = delete;
};

TEST(LoopAlloc, CounterCatchesADeliberateAllocation) {
  long seen = 0;
  {
    Counting c;
    int* volatile p = new int(3);
    seen = alloc_counter::count();
    delete p;
  }
  EXPECT_EQ(seen, 1);
}

TEST(LoopAlloc, TwentyThousandDaemonCyclesAllocateNothing) {
  // Everything is built before counting starts: init may allocate, the loop may not.
  StepClock clock;
  LoopConfig cfg;
  PeriodicLoop loop(clock, cfg);
  LoopbackPort master("m", kBusMaster);
  LoopbackPort slave("s", kBusSlave);
  LoopbackPort console("c", kBusConsole);
  Params params = default_params();
  params.bus.console_bus = 2;
  BoxConfig box_cfg;
  box_cfg.session = 0x5EED5EED5EED5EEDULL;
  Box box(params, 0, box_cfg);
  // A notifier with a watchdog, pinging a socket of this test.
  const std::string addr = "@cutbox-loop-alloc-" + std::to_string(::getpid());
  const int sink = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  sockaddr_un sa{};
  sa.sun_family = AF_UNIX;
  std::memcpy(sa.sun_path + 1, addr.data() + 1, addr.size() - 1);
  ASSERT_EQ(::bind(sink, reinterpret_cast<const sockaddr*>(&sa),  // NOLINT
                   static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + addr.size())),
            0);
  SdNotifier notifier;
  std::string err;
  ASSERT_TRUE(notifier.open(addr, 20000, &err)) << err;
  BoxLoop bl(box, loop, BoxPorts{&master, &slave, nullptr, &console}, &notifier);

  long allocs = 0;
  std::uint8_t counter = 0;
  {
    Counting c;
    loop.start();
    for (int k = 0; k < 20000; ++k) {
      ASSERT_TRUE(loop.wait(nullptr));
      bl.cycle();
      loop.end_cycle();
      // The peer: drain what the box sent, answer with one state per node.
      proto::CanFrame f;
      while (master.peer_recv(&f)) {
      }
      while (slave.peer_recv(&f)) {
      }
      while (console.peer_recv(&f)) {
      }
      proto::StateView sv;
      sv.echo_cycle = box.outputs().status.cycle;
      sv.state.pose(0) = 0.001 * static_cast<double>(k % 10);
      proto::encode_state(proto::Msg::kMasterState, sv, counter, &f);
      master.peer_send(f);
      proto::encode_state(proto::Msg::kSlaveState, sv, counter, &f);
      slave.peer_send(f);
      counter = static_cast<std::uint8_t>(counter + 1U);
      if (k % 500 == 0) {
        slave.inject_controller_problem();
        master.refuse_sends(1);
        // A flood beyond the master port's budget, and a request on the console port.
        f.id = 0x7F0;
        f.len = 8;
        for (int i = 0; i < 200; ++i) {
          master.peer_send(f);
        }
        proto::OperatorView ov;
        ov.request = RequestKind::kDisengage;
        ov.seq = static_cast<std::uint16_t>(k / 500 + 1);
        ov.session = box_cfg.session;
        proto::encode_operator(ov, static_cast<std::uint8_t>(k / 500), &f);
        console.peer_send(f);
      }
      master.set_error_passive(k % 2000 < 10);
    }
    bl.send_safe_commands();
    allocs = alloc_counter::count();
  }
  ::close(sink);
  EXPECT_EQ(allocs, 0);
  EXPECT_EQ(bl.counters().cycles, 20000U);
  // The sink is never read: once its queue is full the pings fail without
  // blocking, and are counted.
  EXPECT_GT(notifier.watchdog_pings() + notifier.send_failures(), 1000U);
  EXPECT_GT(notifier.send_failures(), 0U);
  EXPECT_GT(box.counters().rx[static_cast<std::size_t>(proto::Msg::kSlaveState)], 19000U);
  EXPECT_EQ(box.counters().rx_unknown, 40U * 200U);
  EXPECT_GT(bl.counters().rx_budget_hits[kBusMaster], 0U);
  EXPECT_EQ(console.stats().rx_frames, 40U);
}

}  // namespace
}  // namespace cutbox
