// Zero allocations: operator new and malloc counted over 100,000 cycles of
// Core::step() across all modes and states is 0; the same counter catches a
// deliberate allocation (positive control). Built with EIGEN_RUNTIME_NO_MALLOC:
// Eigen's own allocator is switched off around the loop, so a dynamic Eigen
// temporary would assert.
#include <gtest/gtest.h>

#include <cstdlib>
#include <new>

#include "core_rig.h"
#include "support/alloc_counter.h"

namespace cutbox {
namespace {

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

TEST(Alloc, CounterCatchesADeliberateAllocation) {
  long seen = 0;
  {
    Counting c;
    int* volatile p = new int(3);
    void* volatile q = std::malloc(16);
    seen = alloc_counter::count();
    delete p;
    std::free(q);
  }
  EXPECT_EQ(seen, 2);
}

TEST(Alloc, HundredThousandCyclesAcrossModesAndStatesAllocateNothing) {
  // The rig and core are built before counting starts (init may allocate, the
  // loop may not). The script walks IDLE -> ENGAGE -> ACTIVE(T, U, C) with
  // motion and contact, disengage, a fault and a reset, over and over.
  test::Rig r;
  r.step();
  long cycles = 0;
  long allocs = 0;
  int states_seen = 0;
  {
    Counting c;
    for (int round = 0; cycles < 100000; ++round) {
      const Mode mode = (round % 3 == 0) ? Mode::kT : ((round % 3 == 1) ? Mode::kU : Mode::kC);
      r.request(RequestKind::kEngage, mode);
      for (int k = 0; k < 2500; ++k, ++cycles) {
        const double t = static_cast<double>(k) * 1e-3;
        r.master.pose(0) = 0.02 * std::sin(t);
        r.master.pose(3) = 0.1 * std::sin(2.0 * t);
        r.master.vel(0) = 0.02 * std::cos(t);
        r.slave.pose(0) = 0.02 * std::sin(t - 0.01);
        r.slave.wrench = Vec4(1.0, 0.5 * std::sin(t), 2.0, 0.01);
        const Outputs o = r.step();
        states_seen |= 1 << static_cast<int>(o.status.state);
      }
      // a fault and a reset
      r.send_slave = false;
      states_seen |= 1 << static_cast<int>(r.run(20).status.state);
      r.send_slave = true;
      r.master.deadman = false;
      r.step();
      r.request(RequestKind::kReset);
      states_seen |= 1 << static_cast<int>(r.step().status.state);
      r.master.deadman = true;
      cycles += 22;
    }
    allocs = alloc_counter::count();
  }
  EXPECT_EQ(allocs, 0);
  // It really went through IDLE, ENGAGE, ACTIVE and FAULT.
  EXPECT_EQ(states_seen & 0b11110, 0b11110);
}

}  // namespace
}  // namespace cutbox
