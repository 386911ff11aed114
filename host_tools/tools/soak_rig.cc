#include "tools/soak_rig.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "key_store.h"

// ----------------------------------------------------------------- allocation counting
#ifdef CUTBOX_SOAK_COUNT_ALLOCS
#include "support/alloc_counter.h"
namespace cutbox::soak {
void counting(bool on) {
  alloc_counter::set_counting(on);
#ifdef EIGEN_RUNTIME_NO_MALLOC
  Eigen::internal::set_is_malloc_allowed(!on);
#endif
}
long allocs() { return alloc_counter::count(); }
bool counted() { return true; }
}  // namespace cutbox::soak
#else
namespace cutbox::soak {
void counting(bool) {}
long allocs() { return 0; }
bool counted() { return false; }
}  // namespace cutbox::soak
#endif

namespace cutbox::soak {
namespace {

plant::TimedPath hold_still(const Vec4& at) {
  plant::LineReference ref;
  ref.start = at;
  ref.heading_rad = at(3);
  return plant::TimedPath::from_line(ref);
}

/// The box's Session for a seed (the daemon draws it from the OS random
/// source; here fixed by the seed, so a run is reproducible).
BoxConfig box_config(std::uint64_t seed) {
  BoxConfig c;
  c.session = 0x50AC000000000000ULL ^ (seed * 0x9E3779B97F4A7C15ULL);
  return c;
}

}  // namespace

int Soak::run(std::uint64_t total_cycles) {
  total_ = total_cycles;
  const auto wall0 = std::chrono::steady_clock::now();
  // Start-up: the nodes come up, the box boots to IDLE (allocation-free too,
  // but the counting starts only here, after every object exists).
  std::printf("cutbox-soak: %llu cycles (%.3f h simulated), seed %llu\n", static_cast<unsigned long long>(total_cycles),
              static_cast<double>(total_cycles) * static_cast<double>(params_.loop.period_us) / 3.6e9,
              static_cast<unsigned long long>(seed_value()));
  std::fflush(stdout);
  counting(true);
  int round = 0;
  while (t_.cycles < total_) {
    run_round(round++);
  }
  counting(false);
  const long n_alloc = allocs();
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  report(round, n_alloc, wall_s);
  return t_.violations == 0 && n_alloc == 0 ? 0 : 1;
}

void Soak::violation(const char* what, double a, double b) {
  ++t_.violations;
  if (t_.violations <= 20) {
    counting(false);
    std::fflush(stdout);
    std::fprintf(stderr, "cutbox-soak: VIOLATION at cycle %llu (state %u fault %u event %u): %s (%g, %g)\n",
                 static_cast<unsigned long long>(t_.cycles), static_cast<unsigned>(status_.state),
                 static_cast<unsigned>(status_.fault), static_cast<unsigned>(status_.event), what, a, b);
    counting(true);
  }
}

sim::BenchSetup Soak::bench_setup(const Params& p, std::uint64_t seed) {
  sim::BenchSetup s;
  s.params = p;
  s.box = box_config(seed);
  s.path = hold_still(kMasterStart);
  s.master_start = kMasterStart;
  s.slave_start = kSlaveStart;
  s.record = false;  // nothing allocated per cycle
  return s;
}

void Soak::cycle() {
  bench_.slave_on = slave_on_;
  now_us_ = bench_.now_us;
  bench_.tick();
  const Outputs& out = box_.outputs();
  status_ = out.status;
  check(out);
  prev_now_ = now_us_;
  ++t_.cycles;
  ++t_.state_cycles[static_cast<std::size_t>(status_.state)];
  if (status_.state == State::kActive) ++t_.active_cycles_mode[static_cast<std::size_t>(status_.mode)];
  if (!quiet_ && t_.cycles % 3600000U == 0) {
    counting(false);
    std::fprintf(stderr, "cutbox-soak: %.1f h simulated, d_tot max %.3g m, violations %llu\n",
                 static_cast<double>(t_.cycles) / 3.6e6, all_.d_tot, static_cast<unsigned long long>(t_.violations));
    counting(true);
  }
}

void Soak::request(RequestKind kind, Mode mode) {
  // Seq 16 bits: wraps in long runs (serial arithmetic at the box).
  bench_.queue_request(bench_.next_request(kind, mode));
}

void Soak::run_cycles(std::uint64_t n) {
  for (std::uint64_t i = 0; i < n && t_.cycles < total_; ++i) cycle();
}

bool Soak::run_until(State s, std::uint64_t max_cycles) {
  for (std::uint64_t i = 0; i < max_cycles && t_.cycles < total_; ++i) {
    cycle();
    if (status_.state == s) return true;
  }
  return status_.state == s;
}

void Soak::run_round(int round) {
  static constexpr std::array<Mode, 3> kModes = {Mode::kT, Mode::kU, Mode::kC};
  const Mode mode = kModes[static_cast<std::size_t>(round) % 3];
  const bool inject = round % 10 == 2;
  op_.set_deadman(true);
  run_cycles(1500);  // idle, at rest
  if (t_.cycles >= total_) return;
  if (status_.state != State::kIdle) violation("not IDLE before engage");
  // Back at rest. The slave rests where the last round left it (each engage
  // registers the master's pose to the slave's anew, so its rest pose may
  // walk by each round's small end error): asserted is the step from one
  // round's rest pose to the next; the offset from the start is reported.
  const DeviceState rest = slave_.sample();
  if (have_rest_) {
    rest_step_ = std::max(rest_step_, (rest.pose.head<3>() - rest_.head<3>()).norm());
    rest_step_yaw_ = std::max(rest_step_yaw_, std::abs(rest.pose(3) - rest_(3)));
  }
  rest_ = rest.pose;
  have_rest_ = true;
  rest_offset_ = std::max(rest_offset_, (rest.pose.head<3>() - kSlaveStart.head<3>()).norm());
  rest_offset_yaw_ = std::max(rest_offset_yaw_, std::abs(rest.pose(3) - kSlaveStart(3)));
  request(RequestKind::kEngage, mode);
  if (!run_until(State::kActive, 3000)) {
    if (t_.cycles >= total_) return;
    violation("engage did not reach ACTIVE", static_cast<double>(status_.event));
    recover();
    return;
  }
  ++t_.engages;
  // The hand moves the master: a few periods of the pattern, amplitudes drawn
  // per round (seeded), then at rest again.
  std::uniform_real_distribution<double> ux(0.005, 0.02);
  std::uniform_real_distribution<double> uy(-0.004, 0.004);
  std::uniform_real_distribution<double> ua(-0.2, 0.2);
  const Vec4 amp(ux(rng_), uy(rng_), 0.0, ua(rng_));
  static_assert(kAmpX >= 0.02 && kAmpY >= 0.004 && kAmpYaw >= 0.2, "bounds of the drawn amplitudes");
  op_.start_pattern(master_.time_s(), 4, amp);
  const std::uint64_t end = t_.cycles + 34000;
  while (t_.cycles < end && t_.cycles < total_ && status_.state == State::kActive) cycle();
  if (t_.cycles >= total_) return;
  if (status_.state != State::kActive) {
    violation("left ACTIVE while moving");
    recover();
    return;
  }
  run_cycles(1000);  // settle
  if (t_.cycles >= total_) return;
  if (!inject) {
    request(RequestKind::kDisengage);
    if (!run_until(State::kIdle, 5)) {
      if (t_.cycles >= total_) return;
      violation("disengage not accepted", static_cast<double>(status_.state));
      recover();
      return;
    }
    ++t_.disengages;
    return;
  }
  // Injected fault: the slave falls silent.
  ++t_.faults_injected;
  slave_on_ = false;
  const std::uint64_t silent_from = t_.cycles;
  if (!run_until(State::kFault, 200)) {
    if (t_.cycles >= total_) return;
    violation("slave silence not detected");
  } else {
    const auto detect = static_cast<std::uint32_t>(t_.cycles - silent_from);
    t_.max_detect_cycles = std::max(t_.max_detect_cycles, detect);
    const std::uint32_t bound = params_.watchdog.slave_timeout_ms * 1000U / params_.loop.period_us + 2U;
    if (status_.fault != FaultCode::kSlaveTimeout) {
      violation("unexpected fault code for the slave silence", static_cast<double>(status_.fault));
    }
    if (detect > bound) violation("slave timeout detected late", detect, bound);
  }
  run_cycles(50);
  slave_on_ = true;
  op_.set_deadman(false);
  run_cycles(20);
  request(RequestKind::kReset);
  if (!run_until(State::kIdle, 5)) {
    if (t_.cycles >= total_) return;
    violation("reset not accepted", static_cast<double>(status_.event));
    recover();
    return;
  }
  ++t_.resets;
}

void Soak::recover() {
  slave_on_ = true;
  op_.set_deadman(false);
  run_cycles(50);
  if (status_.state != State::kIdle) {
    request(status_.state == State::kFault ? RequestKind::kReset : RequestKind::kDisengage);
    run_cycles(20);
  }
  op_.set_deadman(true);
}

}  // namespace cutbox::soak
