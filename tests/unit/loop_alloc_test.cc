// Zero allocations in the daemon's loop: BoxLoop cycles (drain of the master,
// slave and console ports each with its budget, bus health, loop statistics,
// Box::step, send, watchdog ping) over LoopbackPorts on a fake clock, with a
// peer answering every command, floods beyond a port's budget, requests on the
// console port and faults injected, allocate nothing; a deliberate allocation
// is counted (positive control). Authentication: the box holds the TEST keys, the
// peer keys through KEY_HELLO, seals its states and requests, verifies the
// commands, and its master re-keys mid-run (a node reboot: the box derives and
// installs a session key inside the counted loop). Built only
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

#include "box_keys_rig.h"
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
  test::BoxKeys keys;
  Box box(params, 0, keys.attach(box_cfg));
  // The peer: a master and a slave node, and a console (keyed for the Session).
  test::NodeLink master_node(auth::Link::kMaster, test::kMasterNonce);
  test::NodeLink slave_node(auth::Link::kSlave, test::kSlaveNonce);
  test::ConsoleLink console_key;
  console_key.use_session(box_cfg.session);
  constexpr int kRebootAt = 10000;  // the master node reboots: 20 cycles silent, then re-keys
  constexpr int kSilent = 20;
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
      // The peer: take what the box sent (KEY_SESSION, commands verified),
      // answer with one sealed state per keyed node, KEY_HELLO every 10 ms
      // from an unkeyed one.
      proto::CanFrame f;
      while (master.peer_recv(&f)) {
        master_node.take(f);
      }
      while (slave.peer_recv(&f)) {
        slave_node.take(f);
      }
      while (console.peer_recv(&f)) {
      }
      if (k == kRebootAt) {
        master_node.reboot(test::kMasterNonce + 1U);
      }
      const bool master_silent = k >= kRebootAt && k < kRebootAt + kSilent;
      if (!master_node.keyed() && !master_silent && k % 10 == 0) {
        master.peer_send(master_node.hello(kBusMaster));
      }
      if (!slave_node.keyed() && k % 10 == 0) {
        slave.peer_send(slave_node.hello(kBusSlave));
      }
      proto::StateView sv;
      sv.echo_cycle = box.outputs().status.cycle;
      sv.state.pose(0) = 0.001 * static_cast<double>(k % 10);
      if (master_node.keyed()) {
        proto::encode_state(proto::Msg::kMasterState, sv, counter, &f);
        master_node.seal_state(&f);
        master.peer_send(f);
      }
      if (slave_node.keyed()) {
        proto::encode_state(proto::Msg::kSlaveState, sv, counter, &f);
        slave_node.seal_state(&f);
        slave.peer_send(f);
      }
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
        console.peer_send(sealed_request(console_key.end(), ov, static_cast<std::uint8_t>(k / 500)));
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
  // The MAC path ran in the counted loop: states verified, commands verified
  // at the nodes, the master keyed twice (at start and after its reboot).
  EXPECT_EQ(box.counters().keyings[0], 2U);
  EXPECT_EQ(box.counters().keyings[1], 1U);
  EXPECT_GT(master_node.cmd_verified, 19000U);
  EXPECT_GT(slave_node.cmd_verified, 19000U);
  EXPECT_EQ(master_node.cmd_failed + slave_node.cmd_failed, 0U);
  for (std::size_t l = 0; l < auth::kLinkCount; ++l) {
    EXPECT_EQ(box.counters().auth_bad[l], 0U) << "link " << l;
  }
  EXPECT_EQ(box.counters().rx_unknown, 40U * 200U);
  EXPECT_GT(bl.counters().rx_budget_hits[kBusMaster], 0U);
  EXPECT_EQ(console.stats().rx_frames, 40U);
}

}  // namespace
}  // namespace cutbox
