// The daemon's loop, in simulated time: histogram math, overrun
// accounting on a fake clock, LoopStats windows, the LoopbackPort, the
// sd_notify datagrams, and the stop path that sends the safe final commands;
// v2 (CONTROL_SPEC 7): each port drained with its own budget, the console's own
// port, the boot's Session from the OS random source onto BOX_STATUS page 1.
// Authentication: the box holds the public TEST keys (box_keys_rig.h); peers that
// play a node key through KEY_HELLO / KEY_SESSION and verify the commands,
// requests are sealed with the console key.
// No test here reads the wall clock or asserts a real duration.
#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "box_cycle.h"
#include "box_keys_rig.h"
#include "box_loop.h"
#include "clock.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "latency_histogram.h"
#include "loopback_port.h"
#include "periodic_loop.h"
#include "sd_notify.h"
#include "session.h"
#include "stop_signal.h"

namespace cutbox {
namespace {

// A clock that only moves when told to: sleep_until jumps to the target plus
// an injected wake-up latency; work() advances it by a compute time. An
// optional hook runs at the start of every sleep (to raise a signal, say).
class FakeClock final : public Clock {
 public:
  explicit FakeClock(std::uint64_t start_us) : now_(start_us) {}
  std::uint64_t now_us() noexcept override { return now_; }
  void sleep_until_us(std::uint64_t t_us) noexcept override {
    ++sleeps_;
    if (hook_ != nullptr) {
      hook_(hook_ctx_, sleeps_);
    }
    if (interrupt_next_) {
      interrupt_next_ = false;  // a signal cut the sleep short: time did not reach t
      return;
    }
    if (t_us > now_) {
      now_ = t_us;
    }
    now_ += wake_delay_us_;
  }
  void work(std::uint64_t us) { now_ += us; }
  void set_wake_delay(std::uint64_t us) { wake_delay_us_ = us; }
  void interrupt_next_sleep() { interrupt_next_ = true; }
  void set_hook(void (*hook)(void*, int), void* ctx) {
    hook_ = hook;
    hook_ctx_ = ctx;
  }
  int sleeps() const { return sleeps_; }

 private:
  std::uint64_t now_;
  std::uint64_t wake_delay_us_ = 0;
  bool interrupt_next_ = false;
  int sleeps_ = 0;
  void (*hook_)(void*, int) = nullptr;
  void* hook_ctx_ = nullptr;
};

// ------------------------------------------------------------------ histogram

TEST(LatencyHistogram, PercentileAverageMinMaxOnKnownSamples) {
  LatencyHistogram h(1000);
  for (std::uint64_t v = 1; v <= 100; ++v) {
    h.record(v);
  }
  EXPECT_EQ(h.count(), 100U);
  EXPECT_EQ(h.min_us(), 1U);
  EXPECT_EQ(h.max_us(), 100U);
  EXPECT_DOUBLE_EQ(h.avg_us(), 50.5);
  // Nearest rank: 99 % of 100 samples are <= 99.
  EXPECT_EQ(h.percentile_us(99, 100), 99U);
  EXPECT_EQ(h.percentile_us(50, 100), 50U);
  EXPECT_EQ(h.percentile_us(100, 100), 100U);
  EXPECT_EQ(h.percentile_us(1, 100), 1U);
}

TEST(LatencyHistogram, SkewedSamplesP99IsTheTailNotTheMean) {
  LatencyHistogram h(1000);
  for (int i = 0; i < 990; ++i) {
    h.record(5);
  }
  for (int i = 0; i < 10; ++i) {
    h.record(700);
  }
  EXPECT_EQ(h.percentile_us(99, 100), 5U);      // rank 990 is still a 5
  EXPECT_EQ(h.percentile_us(991, 1000), 700U);  // rank 991 is the first 700
  EXPECT_DOUBLE_EQ(h.avg_us(), (990.0 * 5 + 10.0 * 700) / 1000.0);
}

TEST(LatencyHistogram, OverflowKeepsTheExactMaximum) {
  LatencyHistogram h(10);
  h.record(3);
  h.record(25);
  h.record(40);
  EXPECT_EQ(h.overflow(), 2U);
  EXPECT_EQ(h.bin(3), 1U);
  EXPECT_EQ(h.max_us(), 40U);
  EXPECT_EQ(h.percentile_us(99, 100), 40U);  // in the overflow bin: the true maximum
  EXPECT_DOUBLE_EQ(h.avg_us(), (3.0 + 25.0 + 40.0) / 3.0);
}

TEST(LatencyHistogram, EmptyAndReset) {
  LatencyHistogram h(10);
  EXPECT_EQ(h.percentile_us(99, 100), 0U);
  EXPECT_EQ(h.min_us(), 0U);
  EXPECT_DOUBLE_EQ(h.avg_us(), 0.0);
  h.record(4);
  h.reset();
  EXPECT_EQ(h.count(), 0U);
  EXPECT_EQ(h.bin(4), 0U);
  EXPECT_EQ(h.max_us(), 0U);
}

// ------------------------------------------------------------------ periodic loop

LoopConfig config(std::uint32_t period, std::uint32_t window = 10) {
  LoopConfig c;
  c.period_us = period;
  c.stats_window_cycles = window;
  c.histogram_max_us = 10000;
  return c;
}

TEST(PeriodicLoop, FirstDeadlineIsOnePeriodAfterStart) {
  FakeClock clock(5000);
  PeriodicLoop loop(clock, config(1000));
  loop.start();
  EXPECT_EQ(loop.deadline_us(), 6000U);
  ASSERT_TRUE(loop.wait(nullptr));
  EXPECT_EQ(loop.wake_us(), 6000U);
  EXPECT_EQ(loop.wake_latency().max_us(), 0U);
}

TEST(PeriodicLoop, ComputeOfTwoAndAHalfPeriodsMissesTwoDeadlinesAndStaysOnTheGrid) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000));
  loop.start();  // deadline 1000
  ASSERT_TRUE(loop.wait(nullptr));
  clock.work(2500);  // ends at 3500: deadlines 2000 and 3000 are gone
  loop.end_cycle();
  EXPECT_EQ(loop.missed_total(), 2U);
  EXPECT_EQ(loop.overrun_cycles(), 1U);
  EXPECT_EQ(loop.deadline_us(), 4000U);  // the next deadline still in the future, on the grid
  EXPECT_EQ(loop.box_stats().overruns_total, 2U);
  EXPECT_EQ(loop.compute().max_us(), 2500U);

  ASSERT_TRUE(loop.wait(nullptr));
  EXPECT_EQ(loop.wake_us(), 4000U);
  clock.work(100);
  loop.end_cycle();
  EXPECT_EQ(loop.missed_total(), 2U);  // a normal cycle adds nothing
  EXPECT_EQ(loop.deadline_us(), 5000U);
}

TEST(PeriodicLoop, EndingExactlyOnTheNextDeadlineMissesNothing) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000));
  loop.start();
  ASSERT_TRUE(loop.wait(nullptr));
  clock.work(1000);
  loop.end_cycle();
  EXPECT_EQ(loop.missed_total(), 0U);
  EXPECT_EQ(loop.deadline_us(), 2000U);
  clock.work(1);  // one microsecond more is a miss
  ASSERT_TRUE(loop.wait(nullptr));
  clock.work(1001);
  loop.end_cycle();
  EXPECT_EQ(loop.missed_total(), 1U);
  EXPECT_EQ(loop.deadline_us(), 4000U);
}

TEST(PeriodicLoop, LateWakeUpPastTheNextDeadlineIsAMissAndIsMeasured) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000));
  loop.start();
  clock.set_wake_delay(1500);
  ASSERT_TRUE(loop.wait(nullptr));
  EXPECT_EQ(loop.wake_us(), 2500U);
  EXPECT_EQ(loop.wake_latency().max_us(), 1500U);
  clock.set_wake_delay(0);
  loop.end_cycle();
  EXPECT_EQ(loop.missed_total(), 1U);    // deadline 2000 passed while asleep
  EXPECT_EQ(loop.deadline_us(), 3000U);  // not 2500 + 1000: the grid holds
}

TEST(PeriodicLoop, LoopStatsArePublishedPerCompleteWindow) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000, 3));
  loop.start();
  const std::uint64_t lat[] = {10, 20, 30, 4};
  const std::uint64_t work[] = {50, 70, 60, 5};
  for (int i = 0; i < 3; ++i) {
    clock.set_wake_delay(lat[i]);
    ASSERT_TRUE(loop.wait(nullptr));
    clock.work(work[i]);
    loop.end_cycle();
    if (i < 2) {
      EXPECT_EQ(loop.box_stats().wake_latency_max_us, 0U) << "window not complete yet";
    }
  }
  EXPECT_EQ(loop.box_stats().wake_latency_max_us, 30U);
  EXPECT_EQ(loop.box_stats().wake_latency_avg_us, 20U);
  EXPECT_EQ(loop.box_stats().compute_max_us, 70U);
  clock.set_wake_delay(lat[3]);
  ASSERT_TRUE(loop.wait(nullptr));
  clock.work(work[3]);
  loop.end_cycle();
  EXPECT_EQ(loop.box_stats().wake_latency_max_us, 30U) << "held until the next window completes";
  EXPECT_EQ(loop.wake_latency().count(), 4U);
  EXPECT_EQ(loop.wake_latency().max_us(), 30U);
}

TEST(PeriodicLoop, StopFlagEndsTheWaitWithoutASample) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000));
  std::sig_atomic_t stop = 0;
  loop.start();
  ASSERT_TRUE(loop.wait(&stop));
  loop.end_cycle();
  // A signal cuts the sleep short and sets the flag: wait() gives up at once.
  clock.interrupt_next_sleep();
  clock.set_hook([](void* s, int) { *static_cast<std::sig_atomic_t*>(s) = 1; }, &stop);
  EXPECT_FALSE(loop.wait(&stop));
  EXPECT_EQ(loop.wake_latency().count(), 1U);
}

TEST(PeriodicLoop, EarlyWakeWithoutStopSleepsAgain) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000));
  const std::sig_atomic_t stop = 0;
  loop.start();
  clock.interrupt_next_sleep();  // a signal that is not a stop request
  ASSERT_TRUE(loop.wait(&stop));
  EXPECT_EQ(clock.sleeps(), 2);
  EXPECT_EQ(loop.wake_us(), 1000U);
  EXPECT_EQ(loop.wake_latency().max_us(), 0U);
}

// ------------------------------------------------------------------ loopback port

proto::CanFrame master_state_frame(std::uint8_t counter, std::uint32_t echo) {
  proto::StateView s;
  s.echo_cycle = echo;
  proto::CanFrame f;
  proto::encode_state(proto::Msg::kMasterState, s, counter, &f);
  return f;
}

TEST(LoopbackPort, RoundTripBothWays) {
  LoopbackPort p("lb0", kBusSlave);
  std::string err;
  ASSERT_TRUE(p.open(&err));
  proto::CanFrame in = master_state_frame(7, 3);
  in.timestamp_us = 1234;
  ASSERT_TRUE(p.peer_send(in));
  std::array<proto::CanFrame, 4> rx{};
  ASSERT_EQ(p.recv_all(rx.data(), rx.size()), 1U);
  EXPECT_EQ(rx[0].id, in.id);
  EXPECT_EQ(rx[0].iface, kBusSlave);
  EXPECT_EQ(rx[0].timestamp_us, 1234U);
  EXPECT_EQ(rx[0].data, in.data);
  EXPECT_EQ(p.recv_all(rx.data(), rx.size()), 0U);

  ASSERT_TRUE(p.send(in));
  proto::CanFrame out;
  ASSERT_TRUE(p.peer_recv(&out));
  EXPECT_EQ(out.data, in.data);
  EXPECT_FALSE(p.peer_recv(&out));
  EXPECT_EQ(p.stats().rx_frames, 1U);
  EXPECT_EQ(p.stats().tx_frames, 1U);
}

TEST(LoopbackPort, DrainStopsAtCapacityAndKeepsTheRest) {
  LoopbackPort p;
  for (std::uint8_t i = 0; i < 5; ++i) {
    ASSERT_TRUE(p.peer_send(master_state_frame(i, i)));
  }
  std::array<proto::CanFrame, 3> rx{};
  EXPECT_EQ(p.recv_all(rx.data(), rx.size()), 3U);
  EXPECT_EQ(rx[2].data[2], 2U);  // arrival order
  EXPECT_EQ(p.stats().rx_cap_hits, 1U);
  EXPECT_EQ(p.recv_all(rx.data(), rx.size()), 2U);
  EXPECT_EQ(rx[0].data[2], 3U);
}

TEST(LoopbackPort, UnreadPeerQueueDropsTheOldest) {
  LoopbackPort p;
  for (std::size_t i = 0; i < FrameRing::kCapacity + 2; ++i) {
    proto::CanFrame f;
    f.id = static_cast<std::uint32_t>(i);
    ASSERT_TRUE(p.send(f));
  }
  EXPECT_EQ(p.dropped_for_peer(), 2U);
  proto::CanFrame f;
  ASSERT_TRUE(p.peer_recv(&f));
  EXPECT_EQ(f.id, 2U);
}

TEST(LoopbackPort, InjectedFaultsReachHealth) {
  LoopbackPort p;
  EXPECT_FALSE(p.health().bus_off);
  p.set_bus_off(true);
  p.set_error_passive(true);
  p.inject_controller_problem();
  p.refuse_sends(2);
  proto::CanFrame f;
  EXPECT_FALSE(p.send(f));
  EXPECT_FALSE(p.send(f));
  EXPECT_TRUE(p.send(f));
  BusHealth h = p.health();
  EXPECT_TRUE(h.bus_off);
  EXPECT_TRUE(h.error_passive);
  EXPECT_TRUE(h.controller_problem);
  EXPECT_EQ(h.tx_failed, 2U);
  h = p.health();  // events and counts are per call, levels stay
  EXPECT_TRUE(h.bus_off);
  EXPECT_FALSE(h.controller_problem);
  EXPECT_EQ(h.tx_failed, 0U);
  EXPECT_EQ(p.stats().tx_full, 2U);
}

TEST(LoopbackPort, AReportedTxFailedCountStaysUntilCleared) {
  LoopbackPort p;
  p.set_reported_tx_failed(1);
  EXPECT_EQ(p.health().tx_failed, 1U);
  EXPECT_EQ(p.health().tx_failed, 1U) << "at every read, unlike refused sends";
  p.refuse_sends(3);
  proto::CanFrame f;
  for (int i = 0; i < 3; ++i) {
    EXPECT_FALSE(p.send(f));
  }
  EXPECT_EQ(p.health().tx_failed, 3U) << "the larger of the two";
  p.set_reported_tx_failed(0);
  EXPECT_EQ(p.health().tx_failed, 0U);
}

// ------------------------------------------------------------------ one cycle, no clock

TEST(BoxCycle, ItsOneInputCarriesTheLoopStatisticsAndLastCyclesRefusedSendsToBoxStatus) {
  LoopbackPort master{"m", kBusMaster};
  LoopbackPort slave{"s", kBusSlave};
  test::BoxKeys keys;
  Box box{default_params(), 0, keys.attach(BoxConfig{})};
  BoxCycle cycle{box, BoxPorts{&master, &slave}};
  LoopStats stats;
  stats.wake_latency_max_us = 250;
  stats.wake_latency_avg_us = 40;
  stats.compute_max_us = 7;
  slave.refuse_sends(2);  // this cycle's SLAVE_CMD and next cycle's
  std::uint64_t now = 1000000;
  proto::StatusView last;
  int statuses = 0;
  for (int k = 0; k < 30; ++k, now += 1000) {
    const Box::TxBatch& tx = cycle.run(now, stats);
    EXPECT_EQ(box.outputs().status.cycle, static_cast<std::uint32_t>(k + 1));
    EXPECT_GE(tx.count, 2U) << "both commands, every cycle";
    proto::CanFrame f;
    while (master.peer_recv(&f)) {
      proto::StatusView v;
      if (f.id == proto::kIdBoxStatus && proto::decode_status(f, &v) == proto::Integrity::kOk && v.page == 0) {
        last = v;
        ++statuses;
      }
    }
  }
  ASSERT_GE(statuses, 2);
  EXPECT_NEAR(last.wake_latency_max_s, 250e-6, 2e-6);
  EXPECT_NEAR(last.wake_latency_avg_s, 40e-6, 2e-6);
  EXPECT_NEAR(last.compute_max_s, 7e-6, 2e-6);
  EXPECT_EQ(last.tx_failed, 2U) << "the refused sends, reported by the next cycles' input";
  EXPECT_EQ(box.tx_failed_total(), 2U);
  EXPECT_EQ(cycle.counters().tx_failed, 2U);
  EXPECT_EQ(cycle.counters().cycles, 30U);
  // The core's dt is reported: a step 10 periods late is clamped to dt_max_factor periods.
  EXPECT_DOUBLE_EQ(box.outputs().status.dt_s, 1e-3);
  cycle.run(now + 9000, stats);
  EXPECT_DOUBLE_EQ(box.outputs().status.dt_s, default_params().loop.dt_max_factor * 1e-3);
}

// ------------------------------------------------------------------ the box loop

struct Rig {
  FakeClock clock{1000000};
  PeriodicLoop loop{clock, config(1000)};
  LoopbackPort master{"m", kBusMaster};
  LoopbackPort slave{"s", kBusSlave};
  test::BoxKeys keys;  // before the Box: its provider points into the ring
  Box box{default_params(), 0, keys.attach(BoxConfig{})};
  SdNotifier notifier;  // inactive
  BoxLoop box_loop{box, loop, BoxPorts{&master, &slave, nullptr}, &notifier};

  // Every frame the box sent on `port` since the last call.
  static std::vector<proto::CanFrame> drain(LoopbackPort& port) {
    std::vector<proto::CanFrame> v;
    proto::CanFrame f;
    while (port.peer_recv(&f)) {
      v.push_back(f);
    }
    return v;
  }
  static std::vector<proto::CanFrame> commands(const std::vector<proto::CanFrame>& frames, std::uint32_t id) {
    std::vector<proto::CanFrame> v;
    for (const auto& f : frames) {
      if (f.id == id) {
        v.push_back(f);
      }
    }
    return v;
  }
};

TEST(BoxLoop, CommandsGoToTheirBusAndStatesComeBack) {
  Rig r;
  test::NodeLink node(auth::Link::kMaster, test::kMasterNonce);  // the peer on the master port
  ASSERT_TRUE(r.master.peer_send(node.hello(kBusMaster)));
  ASSERT_EQ(r.box_loop.run(nullptr, 5), BoxLoop::End::kCycleLimit);
  const auto m = Rig::drain(r.master);
  const auto s = Rig::drain(r.slave);
  for (const auto& f : m) {
    node.take(f);  // the KEY_SESSION of its hello, then the commands under that key
  }
  ASSERT_TRUE(node.keyed());
  EXPECT_EQ(node.cmd_verified, 5U) << "cycles 2..5 and the final safe command";
  EXPECT_EQ(node.cmd_failed, 0U);
  // 5 cycles + the final safe command on each bus.
  EXPECT_EQ(Rig::commands(m, proto::kIdMasterCmd).size(), 6U);
  EXPECT_EQ(Rig::commands(m, proto::kIdSlaveCmd).size(), 0U);
  EXPECT_EQ(Rig::commands(s, proto::kIdSlaveCmd).size(), 6U);
  EXPECT_EQ(Rig::commands(s, proto::kIdMasterCmd).size(), 0U);
  EXPECT_EQ(r.box.outputs().status.state, State::kIdle);

  // A state the peer sends (sealed with its key) is judged by the box in the next cycle.
  proto::CanFrame st = master_state_frame(0, 5);
  node.seal_state(&st);
  ASSERT_TRUE(r.master.peer_send(st));
  r.box_loop.cycle();
  EXPECT_EQ(r.box.counters().rx[static_cast<std::size_t>(proto::Msg::kMasterState)], 1U);
  EXPECT_EQ(r.box.counters().rx_bad[static_cast<std::size_t>(proto::Msg::kMasterState)], 0U);
  EXPECT_EQ(r.box.counters().auth_bad[0] + r.box.counters().not_keyed[0], 0U) << "its MAC verified";
  EXPECT_EQ(r.box.outputs().status.absent_mask & node_bit(Node::kMaster), 0) << "the master is present";
}

TEST(BoxLoop, RefusedSendsAreReportedToTheBox) {
  Rig r;
  r.slave.refuse_sends(3);
  r.box_loop.run(nullptr, 4);
  EXPECT_EQ(r.box.tx_failed_total(), 3U);
  EXPECT_EQ(r.box_loop.counters().tx_failed, 3U);
}

TEST(BoxLoop, SharedInterfaceDrainsOnceAndSendsBothCommandsOnIt) {
  FakeClock clock(0);
  PeriodicLoop loop(clock, config(1000));
  LoopbackPort bus("shared", kBusMaster);
  BoxConfig cfg;
  cfg.shared_bus = true;
  Box box(default_params(), 0, cfg);
  BoxLoop bl(box, loop, BoxPorts{&bus, &bus, nullptr}, nullptr);
  bl.run(nullptr, 3);
  const auto frames = Rig::drain(bus);
  EXPECT_EQ(Rig::commands(frames, proto::kIdMasterCmd).size(), 4U);
  EXPECT_EQ(Rig::commands(frames, proto::kIdSlaveCmd).size(), 4U);
}

// ------------------------------------------------------------------ v2: budgets, console port, Session

proto::CanFrame unknown_id_frame(std::size_t i) {
  proto::CanFrame f;
  f.id = 0x7F0;  // no message of the table
  f.len = 8;
  f.data[0] = static_cast<std::uint8_t>(i);
  return f;
}

proto::CanFrame slave_state_frame(std::uint8_t counter, std::uint32_t echo) {
  proto::StateView s;
  s.echo_cycle = echo;
  proto::CanFrame f;
  proto::encode_state(proto::Msg::kSlaveState, s, counter, &f);
  return f;
}

constexpr std::size_t kIdxSlaveState = static_cast<std::size_t>(proto::Msg::kSlaveState);

// CONTROL_SPEC 7 "Bus": each bus is drained with its own budget. 1000 frames
// queued on the master port (a babbling node, a flood) and one slave state: the
// slave's frame is read in that same cycle; the master port gives up its budget
// per cycle and the rest waits in its queue (the kernel's, on SocketCAN).
TEST(BoxLoop, AFloodOnTheMasterPortDoesNotKeepTheSlavesFrameFromBeingRead) {
  Rig r;
  ASSERT_EQ(r.box_loop.run(nullptr, 3), BoxLoop::End::kCycleLimit);
  for (std::size_t i = 0; i < 1000; ++i) {
    ASSERT_TRUE(r.master.peer_send(unknown_id_frame(i)));
  }
  ASSERT_TRUE(r.slave.peer_send(slave_state_frame(0, r.box.outputs().status.cycle)));
  const std::uint32_t slave_before = r.box.counters().rx[kIdxSlaveState];
  r.clock.work(1000);
  r.box_loop.cycle();
  EXPECT_EQ(r.box.counters().rx[kIdxSlaveState] - slave_before, 1U)
      << "the slave's state is read in the cycle of the flood";
  EXPECT_EQ(r.box.counters().rx_unknown, Box::kRxBudgetPerBus) << "the master port: one budget per cycle";
  EXPECT_EQ(r.box.counters().rx_dropped, 0U) << "the box is never handed more than a bus's budget";
  EXPECT_EQ(r.box_loop.counters().rx_budget_hits[kBusMaster], 1U);
  EXPECT_EQ(r.box_loop.counters().rx_budget_hits[kBusSlave], 0U);

  // The flood drains at one budget per cycle, and the slave is read in every one of them.
  std::size_t cycles = 1;
  std::uint8_t counter = 1;
  while (r.box.counters().rx_unknown < 1000U && cycles < 100) {
    ASSERT_TRUE(r.slave.peer_send(slave_state_frame(counter++, r.box.outputs().status.cycle)));
    r.clock.work(1000);
    r.box_loop.cycle();
    ++cycles;
    EXPECT_EQ(r.box.counters().rx[kIdxSlaveState] - slave_before, cycles);
  }
  EXPECT_EQ(r.box.counters().rx_unknown, 1000U);
  EXPECT_EQ(cycles, (1000 + Box::kRxBudgetPerBus - 1) / Box::kRxBudgetPerBus);
  EXPECT_EQ(r.master.stats().rx_frames, 1000U);
}

// Status frames of the box on one port, decoded; page 1 ones into *page1 (the last).
std::size_t statuses(const std::vector<proto::CanFrame>& frames, proto::StatusView* page1, std::size_t* pages1) {
  std::size_t n = 0;
  *pages1 = 0;
  for (const proto::CanFrame& f : frames) {
    if (f.id != proto::kIdBoxStatus) {
      continue;
    }
    proto::StatusView v;
    EXPECT_EQ(proto::decode_status(f, &v), proto::Integrity::kOk);
    ++n;
    if (v.page == 1) {
      *page1 = v;
      ++*pages1;
    }
  }
  return n;
}

// bus.console_bus = 2: the console port is drained like the others (bus index
// kBusConsole), requests are taken only from it, and BOX_STATUS for the console
// goes out on it, page 1 carrying the Session given to the Box.
TEST(BoxLoop, TheConsolePortIsReadAndCarriesTheConsolesStatus) {
  FakeClock clock(1000000);
  PeriodicLoop loop(clock, config(1000));
  LoopbackPort master("m", kBusMaster);
  LoopbackPort slave("s", kBusSlave);
  LoopbackPort console("c", kBusConsole);
  Params params = default_params();
  params.bus.console_bus = 2;
  BoxConfig cfg;
  cfg.session = 0x0123456789ABCDEFULL;
  test::BoxKeys keys;
  Box box(params, 0, keys.attach(cfg));
  ASSERT_EQ(box.console_iface(), kBusConsole);
  BoxLoop bl(box, loop, BoxPorts{&master, &slave, nullptr, &console}, nullptr);
  ASSERT_EQ(bl.run(nullptr, 120), BoxLoop::End::kCycleLimit);  // 12 status frames: page 1 at the 10th
  ASSERT_EQ(box.outputs().status.state, State::kIdle);

  const auto on_console = Rig::drain(console);
  proto::StatusView p1;
  std::size_t pages1 = 0;
  EXPECT_GE(statuses(on_console, &p1, &pages1), 10U);
  ASSERT_GE(pages1, 1U);
  EXPECT_EQ(p1.session, cfg.session);
  EXPECT_EQ(Rig::commands(on_console, proto::kIdMasterCmd).size(), 0U);
  EXPECT_EQ(Rig::commands(on_console, proto::kIdSlaveCmd).size(), 0U);
  EXPECT_EQ(bl.counters().no_port, 0U);

  // An engage request with the right Session and a first Seq, sealed with the
  // console key: on the master port it is on the wrong bus (counted, not
  // taken); on the console port it is taken and judged (no nodes: refused, the
  // master absent) and its Seq consumed.
  test::ConsoleLink console_key;
  console_key.use_session(cfg.session);
  proto::OperatorView ov;
  ov.request = RequestKind::kEngage;
  ov.mode = Mode::kT;
  ov.console = 1;
  ov.seq = 7;
  ov.session = cfg.session;
  ASSERT_TRUE(master.peer_send(sealed_request(console_key.end(), ov, 0)));
  clock.work(1000);
  bl.cycle();
  EXPECT_EQ(box.counters().rx_wrong_bus, 1U);
  EXPECT_EQ(box.outputs().status.console_seq_valid, 0U) << "a request off the console bus consumes nothing";
  ASSERT_TRUE(console.peer_send(sealed_request(console_key.end(), ov, 1)));
  clock.work(1000);
  bl.cycle();
  EXPECT_EQ(box.counters().rx_wrong_bus, 1U);
  EXPECT_EQ(box.outputs().status.event, Event::kRefusedMasterAbsent);
  EXPECT_EQ(box.outputs().status.console_seq_valid, 1U << 1U);
  EXPECT_EQ(box.outputs().status.console_seq[1], 7U);
  EXPECT_EQ(box.counters().auth_bad[2], 0U);
  EXPECT_EQ(console.stats().rx_frames, 1U);

  // Without a console port the console's status frames have nowhere to go: counted.
  BoxLoop no_console(box, loop, BoxPorts{&master, &slave, nullptr, nullptr}, nullptr);
  clock.work(1000);
  for (int k = 0; k < 10; ++k) {
    clock.work(1000);
    no_console.cycle();
  }
  EXPECT_GE(no_console.counters().no_port, 1U);
}

// The daemon's Session: from getrandom(2), never 0, a new one each draw; the
// Box given it reports it on BOX_STATUS page 1 on both buses.
TEST(Session, DrawnFromTheOsRandomSourceAndPassedToBoxStatus) {
  std::uint64_t a = 0;
  std::uint64_t b = 0;
  std::string why;
  ASSERT_TRUE(draw_session(&a, &why)) << why;
  ASSERT_TRUE(draw_session(&b, &why)) << why;
  EXPECT_NE(a, 0U);
  EXPECT_NE(b, 0U);
  EXPECT_NE(a, b) << "two 64-bit draws";

  FakeClock clock(1000000);
  PeriodicLoop loop(clock, config(1000));
  LoopbackPort master("m", kBusMaster);
  LoopbackPort slave("s", kBusSlave);
  BoxConfig cfg;
  cfg.session = a;
  Box box(default_params(), 0, cfg);
  EXPECT_EQ(box.session(), a);
  BoxLoop bl(box, loop, BoxPorts{&master, &slave, nullptr, nullptr}, nullptr);
  bl.run(nullptr, 120);
  for (LoopbackPort* p : {&master, &slave}) {
    proto::StatusView p1;
    std::size_t pages1 = 0;
    statuses(Rig::drain(*p), &p1, &pages1);
    ASSERT_GE(pages1, 1U) << p->name();
    EXPECT_EQ(p1.session, a) << p->name();
  }
}

// The stop path: SIGTERM, raised by the process itself during the 4th sleep,
// through the real handler and flag; the last frames on each bus must be the
// safe commands, continuing the alive counter and the cycle number, sealed so
// that the nodes (keyed in the first cycle) verify them.
TEST(BoxLoop, SigtermRunsTheSafeFinalCycle) {
  std::string err;
  ASSERT_TRUE(install_stop_handlers(&err)) << err;
  clear_stop_request();
  Rig r;
  test::NodeLink master_node(auth::Link::kMaster, test::kMasterNonce);
  test::NodeLink slave_node(auth::Link::kSlave, test::kSlaveNonce);
  ASSERT_TRUE(r.master.peer_send(master_node.hello(kBusMaster)));
  ASSERT_TRUE(r.slave.peer_send(slave_node.hello(kBusSlave)));
  r.clock.set_hook(
      [](void* c, int sleeps) {
        if (sleeps == 4) {
          static_cast<FakeClock*>(c)->interrupt_next_sleep();
          std::raise(SIGTERM);
        }
      },
      &r.clock);
  const BoxLoop::End end = r.box_loop.run(stop_flag(), 0);
  EXPECT_EQ(end, BoxLoop::End::kStopRequested);
  EXPECT_EQ(stop_signal(), SIGTERM);
  EXPECT_EQ(r.box_loop.counters().cycles, 3U);
  EXPECT_TRUE(r.box_loop.counters().final_sent);

  const auto on_master = Rig::drain(r.master);
  const auto on_slave = Rig::drain(r.slave);
  const auto m = Rig::commands(on_master, proto::kIdMasterCmd);
  const auto s = Rig::commands(on_slave, proto::kIdSlaveCmd);
  ASSERT_EQ(m.size(), 4U);
  ASSERT_EQ(s.size(), 4U);
  for (const auto& f : on_master) {
    master_node.take(f);
  }
  for (const auto& f : on_slave) {
    slave_node.take(f);
  }
  for (const test::NodeLink* n : {&master_node, &slave_node}) {
    EXPECT_TRUE(n->keyed());
    EXPECT_EQ(n->cmd_verified, 3U) << "cycles 2, 3 and the final safe command";
    EXPECT_EQ(n->cmd_failed, 0U);
    EXPECT_FALSE(n->last_cmd.enable);
    EXPECT_EQ(n->last_cmd.cycle, r.box.outputs().status.cycle + 1U) << "the last one verified is the final one";
  }
  for (const auto* frames : {&m, &s}) {
    const proto::Msg which = (frames == &m) ? proto::Msg::kMasterCmd : proto::Msg::kSlaveCmd;
    proto::CommandView prev;
    proto::CommandView last;
    ASSERT_EQ(proto::decode_command((*frames)[2], which, &prev), proto::Integrity::kOk);
    ASSERT_EQ(proto::decode_command((*frames)[3], which, &last), proto::Integrity::kOk);
    EXPECT_FALSE(last.enable);
    EXPECT_EQ(last.wrench, Vec4::Zero());
    EXPECT_EQ(last.box_state, State::kIdle);
    EXPECT_EQ(last.cycle, prev.cycle + 1U);
    EXPECT_EQ((*frames)[3].data[2], static_cast<std::uint8_t>((*frames)[2].data[2] + 1U)) << "alive counter continues";
  }
  clear_stop_request();
  std::signal(SIGTERM, SIG_DFL);
  std::signal(SIGINT, SIG_DFL);
}

TEST(BoxLoop, StopBeforeTheFirstCycleStillSendsSafeCommands) {
  Rig r;
  const std::sig_atomic_t stop = 1;
  EXPECT_EQ(r.box_loop.run(&stop, 0), BoxLoop::End::kStopRequested);
  const auto m = Rig::commands(Rig::drain(r.master), proto::kIdMasterCmd);
  ASSERT_EQ(m.size(), 1U);
  proto::CommandView c;
  ASSERT_EQ(proto::decode_command(m[0], proto::Msg::kMasterCmd, &c), proto::Integrity::kOk);
  EXPECT_FALSE(c.enable);
  EXPECT_EQ(c.box_state, State::kBoot);
}

// ------------------------------------------------------------------ sd_notify

class NotifySocket {
 public:
  explicit NotifySocket(const std::string& address) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un sa{};
    sa.sun_family = AF_UNIX;
    socklen_t len = 0;
    if (address[0] == '@') {
      std::memcpy(sa.sun_path + 1, address.data() + 1, address.size() - 1);
      len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + address.size());
    } else {
      ::unlink(address.c_str());
      std::memcpy(sa.sun_path, address.c_str(), address.size() + 1);
      len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + address.size() + 1);
      path_ = address;
    }
    bound_ = ::bind(fd_, reinterpret_cast<const sockaddr*>(&sa), len) == 0;  // NOLINT
  }
  ~NotifySocket() {
    ::close(fd_);
    if (!path_.empty()) {
      ::unlink(path_.c_str());
    }
  }
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;
  bool bound() const { return bound_; }
  // The next datagram, or "" when none is pending.
  std::string next() {
    char buf[256];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string();
  }

 private:
  int fd_ = -1;
  bool bound_ = false;
  std::string path_;
};

TEST(SdNotifier, AbstractAddressGetsExactDatagrams) {
  const std::string addr = "@cutbox-loop-test-" + std::to_string(::getpid());
  NotifySocket sock(addr);
  ASSERT_TRUE(sock.bound());
  SdNotifier n;
  std::string err;
  ASSERT_TRUE(n.open(addr, 0, &err)) << err;
  EXPECT_TRUE(n.active());
  EXPECT_TRUE(n.notify("READY=1"));
  EXPECT_EQ(sock.next(), "READY=1");  // no trailing NUL or newline
  EXPECT_TRUE(n.notify("STOPPING=1"));
  EXPECT_EQ(sock.next(), "STOPPING=1");
  EXPECT_FALSE(n.watchdog_tick(0)) << "no WATCHDOG_USEC: no pings";
  EXPECT_EQ(sock.next(), "");
}

TEST(SdNotifier, PathAddressAndWatchdogRateLimit) {
  const std::string path = ::testing::TempDir() + "cutbox-notify-" + std::to_string(::getpid()) + ".sock";
  NotifySocket sock(path);
  ASSERT_TRUE(sock.bound());
  SdNotifier n;
  std::string err;
  ASSERT_TRUE(n.open(path, 2000000, &err)) << err;  // WatchdogSec=2: ping every 1 s
  EXPECT_EQ(n.watchdog_interval_us(), 1000000U);
  EXPECT_TRUE(n.watchdog_tick(5000000));
  EXPECT_EQ(sock.next(), "WATCHDOG=1");
  EXPECT_FALSE(n.watchdog_tick(5999999));
  EXPECT_EQ(sock.next(), "");
  EXPECT_TRUE(n.watchdog_tick(6000000));
  EXPECT_EQ(sock.next(), "WATCHDOG=1");
  EXPECT_EQ(n.watchdog_pings(), 2U);
}

TEST(SdNotifier, EnvironmentAndBadAddresses) {
  const std::string addr = "@cutbox-env-test-" + std::to_string(::getpid());
  NotifySocket sock(addr);
  ASSERT_TRUE(sock.bound());
  ::setenv("NOTIFY_SOCKET", addr.c_str(), 1);
  ::setenv("WATCHDOG_USEC", "400000", 1);
  ::setenv("WATCHDOG_PID", std::to_string(::getpid()).c_str(), 1);
  {
    SdNotifier n;
    std::string err;
    ASSERT_TRUE(n.open_from_environment(&err)) << err;
    EXPECT_EQ(n.watchdog_interval_us(), 200000U);
    EXPECT_TRUE(n.watchdog_tick(1));
    EXPECT_EQ(sock.next(), "WATCHDOG=1");
  }
  ::setenv("WATCHDOG_PID", "1", 1);  // for another process: no watchdog here
  {
    SdNotifier n;
    std::string err;
    ASSERT_TRUE(n.open_from_environment(&err)) << err;
    EXPECT_EQ(n.watchdog_interval_us(), 0U);
  }
  ::setenv("WATCHDOG_USEC", "soon", 1);
  {
    SdNotifier n;
    std::string err;
    EXPECT_FALSE(n.open_from_environment(&err));
    EXPECT_NE(err.find("WATCHDOG_USEC"), std::string::npos) << err;
  }
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");
  ::unsetenv("WATCHDOG_PID");
  {
    SdNotifier n;
    std::string err;
    EXPECT_TRUE(n.open_from_environment(&err));
    EXPECT_FALSE(n.active());
    EXPECT_FALSE(n.notify("READY=1"));
  }
  SdNotifier n;
  std::string err;
  EXPECT_FALSE(n.open("relative/path", 0, &err));
  EXPECT_NE(err.find("relative/path"), std::string::npos) << err;
}

}  // namespace
}  // namespace cutbox
