// cutbox-soak: long operation in simulated time (issue 6). Box::step() with the
// two device nodes and their plants (host_tools/sim/device_node.h) on an
// in-memory bus, exactly as tests/sim/box_bus_test.cc wires them, cycling for
// hours through: idle, engage (modes T, U, C in turn), ACTIVE with the hand
// moving the master along a slow periodic pattern (x, y and yaw), disengage;
// every tenth round (the third, 13th, ...) the slave falls silent instead (the injected fault:
// SLAVE_TIMEOUT expected), comes back, the deadman is released and a reset
// clears the fault.
//
// Asserted (each violation printed, exit 1):
//   - no fault but the injected one; every engage reaches ACTIVE, every
//     disengage and reset is accepted; the injected fault latches within the
//     slave timeout + 2 cycles;
//   - zero allocations after start-up (operator new and malloc counted, as in
//     tests/unit/alloc_test.cc; not counted in sanitizer builds);
//   - outputs finite and within the limits: |f| <= F_*_max, |mz| <= M_*_max,
//     rate of change <= *_rate_max x dt in ENGAGE/ACTIVE, zero wrench and
//     Enable = 0 outside ENGAGE/ACTIVE;
//   - bounded internal state, against bounds that do not depend on the
//     duration: |d_tot| <= faults.track_max_m; the desired (unwrapped) yaw and
//     the slave's yaw within the hand's yaw range + 0.05 rad; |pivot| <= pi;
//     the excursions within the hand's pattern + 1 cm (the slave's from the
//     round's rest pose); back at rest before each engage the slave within
//     2 mm / 0.01 rad of its previous rest pose (each engage registers anew,
//     so the rest pose may walk slowly: its offset from the start is printed,
//     not bounded); no E2E error, missed deadline, bad or dropped
//     frame; the cycle counter equal to the cycles run. The maxima of the
//     first and last tenth of the run are printed beside the whole run's.
//
// usage: cutbox-soak [--hours H | --minutes M] [--seed S] [--quiet]
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <random>
#include <string>

#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "sim/bench.h"
#include "sim/device_node.h"

// ----------------------------------------------------------------- allocation counting
#ifdef CUTBOX_SOAK_COUNT_ALLOCS
#include "support/alloc_counter.h"
namespace {
constexpr bool kCounting = true;
void counting(bool on) {
  cutbox::alloc_counter::set_counting(on);
#ifdef EIGEN_RUNTIME_NO_MALLOC
  Eigen::internal::set_is_malloc_allowed(!on);
#endif
}
long allocs() { return cutbox::alloc_counter::count(); }
}  // namespace
#else
namespace {
constexpr bool kCounting = false;
void counting(bool) {}
long allocs() { return 0; }
}  // namespace
#endif

namespace cutbox {
namespace {

const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay slab: free air
// Largest excursion of the hand's pattern (amplitudes drawn per round up to these).
constexpr double kAmpX = 0.02;
constexpr double kAmpY = 0.004;
constexpr double kAmpYaw = 0.2;

/// The operator's hand: a spring-damper toward a target the soak script moves,
/// and the deadman. The script sets the pattern's start; target(t) is the
/// master's start pose plus a periodic excursion that starts and ends at rest.
class SoakOperator final : public plant::OperatorModel {
 public:
  Vec4 step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept override {
    Vec4 target = kMasterStart;
    Vec4 vtarget = Vec4::Zero();
    if (moving_ && t_s >= t0_s_) {
      const double tau = t_s - t0_s_;
      const double w = 2.0 * M_PI / period_s_;
      const double c = 0.5 * (1.0 - std::cos(w * tau));  // 0 at whole periods, smooth
      const double dc = 0.5 * w * std::sin(w * tau);
      const double s2 = std::sin(0.5 * w * tau);
      const double ds2 = 0.5 * w * std::cos(0.5 * w * tau);
      target(0) += amp_(0) * c;
      vtarget(0) = amp_(0) * dc;
      target(1) += amp_(1) * s2 * c;
      vtarget(1) = amp_(1) * (ds2 * c + s2 * dc);
      target(3) += amp_(3) * s2;
      vtarget(3) = amp_(3) * ds2;
      if (tau >= period_s_ * static_cast<double>(periods_)) {
        moving_ = false;  // whole periods: back at the start, at rest
      }
    }
    return K_.cwiseProduct(target - pm) + D_.cwiseProduct(vtarget - vm);
  }
  bool deadman(double) const noexcept override { return deadman_; }

  void start_pattern(double t0_s, int periods, const Vec4& amp) noexcept {
    t0_s_ = t0_s;
    periods_ = periods;
    amp_ = amp;
    moving_ = true;
  }
  bool moving() const noexcept { return moving_; }
  void set_deadman(bool on) noexcept { deadman_ = on; }
  double period_s() const noexcept { return period_s_; }
  double yaw_amplitude() const noexcept { return std::abs(amp_(3)); }

 private:
  Vec4 K_{300.0, 300.0, 300.0, 1.0};
  Vec4 D_{15.0, 15.0, 15.0, 0.05};
  Vec4 amp_ = Vec4::Zero();
  double t0_s_ = 0.0;
  double period_s_ = 8.0;
  int periods_ = 0;
  bool moving_ = false;
  bool deadman_ = true;
};

plant::TimedPath hold_still(const Vec4& at) {
  plant::LineReference ref;
  ref.start = at;
  ref.heading_rad = at(3);
  return plant::TimedPath::from_line(ref);
}

/// Maxima of the watched quantities over a stretch of the run.
struct Maxima {
  double d_tot = 0.0;
  double yaw_sd = 0.0;
  double pivot = 0.0;
  double master_f = 0.0;
  double master_m = 0.0;
  double slave_f = 0.0;
  double slave_m = 0.0;
  double master_pos = 0.0;  ///< |master position - start|
  double slave_pos = 0.0;
  double slave_yaw = 0.0;
  std::uint32_t master_age_us = 0;
  std::uint32_t slave_age_us = 0;
};

struct Totals {
  std::uint64_t cycles = 0;
  std::array<std::uint64_t, 5> state_cycles{};
  std::array<std::uint64_t, 4> active_cycles_mode{};
  std::uint64_t engages = 0;
  std::uint64_t disengages = 0;
  std::uint64_t faults_injected = 0;
  std::uint64_t resets = 0;
  std::uint32_t max_detect_cycles = 0;
  std::uint64_t violations = 0;
};

/// The box's Session for a seed (the daemon draws it from the OS random
/// source; here fixed by the seed, so a run is reproducible).
BoxConfig box_config(std::uint64_t seed) {
  BoxConfig c;
  c.session = 0x50AC000000000000ULL ^ (seed * 0x9E3779B97F4A7C15ULL);
  return c;
}

class Soak {
 public:
  Soak(const Params& p, std::uint64_t seed, bool quiet)
      : params_(p), bench_(bench_setup(p, seed)), rng_(seed), quiet_(quiet) {
    master_.set_operator(&op_);
  }

  int run(std::uint64_t total_cycles) {
    total_ = total_cycles;
    const auto wall0 = std::chrono::steady_clock::now();
    // Start-up: the nodes come up, the box boots to IDLE (allocation-free too,
    // but the counting starts only here, after every object exists).
    std::printf("cutbox-soak: %llu cycles (%.3f h simulated), seed %llu\n",
                static_cast<unsigned long long>(total_cycles),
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

 private:
  std::uint64_t seed_value() const { return seed_; }

  void violation(const char* what, double a = 0.0, double b = 0.0) {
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

  static sim::BenchSetup bench_setup(const Params& p, std::uint64_t seed) {
    sim::BenchSetup s;
    s.params = p;
    s.box = box_config(seed);
    s.path = hold_still(kMasterStart);
    s.master_start = kMasterStart;
    s.slave_start = kSlaveStart;
    s.record = false;  // nothing allocated per cycle
    return s;
  }

  // One box cycle on the rig (host_tools/sim/bench.h): the nodes' frames, the
  // request, the daemon's cycle, the box's frames to the nodes.
  void cycle() {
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

  void request(RequestKind kind, Mode mode = Mode::kNone) {
    // Seq 16 bits: wraps in long runs (serial arithmetic at the box).
    bench_.queue_request(bench_.next_request(kind, mode));
  }

  void run_cycles(std::uint64_t n) {
    for (std::uint64_t i = 0; i < n && t_.cycles < total_; ++i) cycle();
  }

  bool run_until(State s, std::uint64_t max_cycles) {
    for (std::uint64_t i = 0; i < max_cycles && t_.cycles < total_; ++i) {
      cycle();
      if (status_.state == s) return true;
    }
    return status_.state == s;
  }

  void run_round(int round) {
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

  // After a violation: get back to IDLE so the soak goes on (the violation is counted).
  void recover() {
    slave_on_ = true;
    op_.set_deadman(false);
    run_cycles(50);
    if (status_.state != State::kIdle) {
      request(status_.state == State::kFault ? RequestKind::kReset : RequestKind::kDisengage);
      run_cycles(20);
    }
    op_.set_deadman(true);
  }

  void check(const Outputs& out) {
    const Params::Limits& lim = params_.limits;
    const Status& st = out.status;
    const bool running = st.state == State::kEngage || st.state == State::kActive;
    const double nominal = static_cast<double>(params_.loop.period_us) * 1e-6;
    double dt = nominal;
    if (have_prev_) {
      const double raw = now_us_ > prev_now_ ? static_cast<double>(now_us_ - prev_now_) * 1e-6 : 0.0;
      dt = std::clamp(raw, params_.loop.dt_min_factor * nominal, params_.loop.dt_max_factor * nominal);
    }
    for (int dev = 0; dev < 2; ++dev) {
      const DeviceCommand& c = dev == 0 ? out.master : out.slave;
      const double f_max = dev == 0 ? lim.F_m_max_N : lim.F_s_max_N;
      const double m_max = dev == 0 ? lim.M_m_max_Nm : lim.M_s_max_Nm;
      const double f_rate = dev == 0 ? lim.F_m_rate_max_Nps : lim.F_s_rate_max_Nps;
      const double m_rate = dev == 0 ? lim.M_m_rate_max_Nmps : lim.M_s_rate_max_Nmps;
      if (!c.wrench.allFinite()) violation("output not finite");
      const double fn = c.wrench.head<3>().norm();
      const double mz = std::abs(c.wrench(3));
      if (fn > f_max * (1.0 + 1e-9)) violation("force over its limit", fn, f_max);
      if (mz > m_max * (1.0 + 1e-9)) violation("torque over its limit", mz, m_max);
      double& fmax = dev == 0 ? all_.master_f : all_.slave_f;
      double& mmax = dev == 0 ? all_.master_m : all_.slave_m;
      fmax = std::max(fmax, fn);
      mmax = std::max(mmax, mz);
      if (!running && (c.enable || c.wrench != Vec4::Zero())) violation("not zero / HOLD outside ENGAGE/ACTIVE");
      if (running) {
        const Vec4& prev = dev == 0 ? prev_master_ : prev_slave_;
        for (int i = 0; i < 4; ++i) {
          const double bound = (i == 3 ? m_rate : f_rate) * dt;
          if (std::abs(c.wrench(i) - prev(i)) > bound * (1.0 + 1e-9) + 1e-12) {
            violation("rate limit exceeded", std::abs(c.wrench(i) - prev(i)), bound);
          }
        }
      }
    }
    if (st.fault != FaultCode::kNone && !(slave_on_ == false && st.fault == FaultCode::kSlaveTimeout)) {
      if (st.fault != last_fault_) violation("unexpected fault", static_cast<double>(st.fault), st.fault_sub);
    }
    last_fault_ = st.fault;
    if (st.e2e_bad_total != 0 && !e2e_reported_) {
      e2e_reported_ = true;
      violation("E2E errors on a clean bus", st.e2e_bad_total);
    }
    if (st.missed_deadlines != 0 && !missed_reported_) {
      missed_reported_ = true;
      violation("missed deadlines in simulated time", st.missed_deadlines);
    }
    if (st.cycle != static_cast<std::uint32_t>(t_.cycles + 1U)) {
      violation("cycle counter", st.cycle, static_cast<double>(t_.cycles + 1U));
    }
    // Internal state.
    const LawTrace& tr = out.trace;
    Maxima m;
    m.d_tot = std::abs(tr.d_tot);
    m.yaw_sd = std::abs(tr.p_sd(3));
    m.pivot = std::abs(tr.pivot);
    m.master_pos = (master_.sample().pose.head<3>() - kMasterStart.head<3>()).norm();
    m.slave_pos = (slave_.sample().pose.head<3>() - (have_rest_ ? rest_ : kSlaveStart).head<3>()).norm();
    m.slave_yaw = std::abs(slave_.sample().pose(3));
    m.master_age_us = st.master_age_us;
    m.slave_age_us = slave_on_ ? st.slave_age_us : 0;
    merge(all_, m);
    if (t_.cycles < total_ / 10) merge(first_, m);
    if (t_.cycles >= total_ - total_ / 10) merge(last_, m);
    if (m.d_tot > params_.faults.track_max_m) violation("d_tot beyond track_max_m", m.d_tot);
    if (!std::isfinite(m.yaw_sd) || !std::isfinite(m.pivot)) violation("desired yaw or pivot not finite");
    have_prev_ = true;
    prev_master_ = out.master.wrench;
    prev_slave_ = out.slave.wrench;
  }

  static void merge(Maxima& a, const Maxima& b) {
    a.d_tot = std::max(a.d_tot, b.d_tot);
    a.yaw_sd = std::max(a.yaw_sd, b.yaw_sd);
    a.pivot = std::max(a.pivot, b.pivot);
    a.master_f = std::max(a.master_f, b.master_f);
    a.master_m = std::max(a.master_m, b.master_m);
    a.slave_f = std::max(a.slave_f, b.slave_f);
    a.slave_m = std::max(a.slave_m, b.slave_m);
    a.master_pos = std::max(a.master_pos, b.master_pos);
    a.slave_pos = std::max(a.slave_pos, b.slave_pos);
    a.slave_yaw = std::max(a.slave_yaw, b.slave_yaw);
    a.master_age_us = std::max(a.master_age_us, b.master_age_us);
    a.slave_age_us = std::max(a.slave_age_us, b.slave_age_us);
  }

  void row(const char* name, double all, double first, double last, double bound) {
    std::printf("  %-22s %12.6g %12.6g %12.6g %12.6g\n", name, all, first, last, bound);
    if (!(all <= bound)) violation(name, all, bound);
  }

  void report(int rounds, long n_alloc, double wall_s) {
    const BoxCounters& bc = box_.counters();
    const double sim_s = static_cast<double>(t_.cycles) * static_cast<double>(params_.loop.period_us) * 1e-6;
    std::printf("cutbox-soak: simulated %.3f h = %llu cycles in %.1f s wall: %.1f x real time, %.2f us/cycle\n",
                sim_s / 3600.0, static_cast<unsigned long long>(t_.cycles), wall_s, sim_s / wall_s,
                wall_s * 1e6 / static_cast<double>(t_.cycles));
    std::printf(
        "  rounds %d: engages %llu (ACTIVE cycles T %llu, U %llu, C %llu), disengages %llu, "
        "faults injected %llu (SLAVE_TIMEOUT, detected within %u cycles), resets %llu\n",
        rounds, static_cast<unsigned long long>(t_.engages), static_cast<unsigned long long>(t_.active_cycles_mode[1]),
        static_cast<unsigned long long>(t_.active_cycles_mode[2]),
        static_cast<unsigned long long>(t_.active_cycles_mode[3]), static_cast<unsigned long long>(t_.disengages),
        static_cast<unsigned long long>(t_.faults_injected), t_.max_detect_cycles,
        static_cast<unsigned long long>(t_.resets));
    std::printf(
        "  cycles per state: BOOT %llu IDLE %llu ENGAGE %llu ACTIVE %llu FAULT %llu\n",
        static_cast<unsigned long long>(t_.state_cycles[0]), static_cast<unsigned long long>(t_.state_cycles[1]),
        static_cast<unsigned long long>(t_.state_cycles[2]), static_cast<unsigned long long>(t_.state_cycles[3]),
        static_cast<unsigned long long>(t_.state_cycles[4]));
    if (kCounting) {
      std::printf("  allocations after start-up: %ld\n", n_alloc);
    } else {
      std::printf("  allocations after start-up: not counted (sanitizer build)\n");
    }
    std::printf(
        "  output maxima: master |f| %.4g N (limit %.4g), |mz| %.4g Nm (limit %.4g); slave |f| %.4g N "
        "(limit %.4g), |mz| %.4g Nm (limit %.4g)\n",
        all_.master_f, params_.limits.F_m_max_N, all_.master_m, params_.limits.M_m_max_Nm, all_.slave_f,
        params_.limits.F_s_max_N, all_.slave_m, params_.limits.M_s_max_Nm);
    // Bounds that do not depend on the duration: what a bounded state must
    // stay within however long the run (the hand's excursion is at most
    // kAmpX in x, kAmpY in y and kAmpYaw in yaw; margins for the dynamics).
    std::printf("  internal state maxima        whole run  first tenth   last tenth        bound\n");
    row("|d_tot| [m]", all_.d_tot, first_.d_tot, last_.d_tot, params_.faults.track_max_m);
    row("|desired yaw| [rad]", all_.yaw_sd, first_.yaw_sd, last_.yaw_sd, kAmpYaw + 0.05);
    row("|pivot| [rad]", all_.pivot, first_.pivot, last_.pivot, M_PI);
    row("master excursion [m]", all_.master_pos, first_.master_pos, last_.master_pos, kAmpX + kAmpY + 0.01);
    row("slave excursion* [m]", all_.slave_pos, first_.slave_pos, last_.slave_pos, kAmpX + kAmpY + 0.01);
    row("|slave yaw| [rad]", all_.slave_yaw, first_.slave_yaw, last_.slave_yaw, kAmpYaw + 0.05);
    row("rest step slave [m]", rest_step_, rest_step_, rest_step_, 0.002);
    row("rest step yaw [rad]", rest_step_yaw_, rest_step_yaw_, rest_step_yaw_, 0.01);
    std::printf(
        "  (* from the round's rest pose) rest offset from the start, not bounded by design: %.3g m, %.3g rad\n",
        rest_offset_, rest_offset_yaw_);
    std::printf("  input age max: master %u us, slave %u us (slave silence excluded)\n", all_.master_age_us,
                all_.slave_age_us);
    std::printf("  status: cycle %u, e2e_bad_total %u, missed_deadlines %u, mode_change_ignored %u\n", status_.cycle,
                status_.e2e_bad_total, status_.missed_deadlines, status_.mode_change_ignored);
    std::printf(
        "  box counters: rx MASTER_STATE %u SLAVE_STATE %u OPERATOR_CMD %u, rx_bad %u/%u, rx_stale %u/%u, "
        "rx_unknown %u, rx_dropped %u, tx MASTER_CMD %u\n",
        bc.rx[2], bc.rx[3], bc.rx[4], bc.rx_bad[2], bc.rx_bad[3], bc.rx_stale[2], bc.rx_stale[3], bc.rx_unknown,
        bc.rx_dropped, bc.tx[0]);
    const sim::NodeCounters& mc = master_.counters();
    const sim::NodeCounters& sc = slave_.counters();
    std::printf(
        "  node counters: master rx_valid %u rx_bad %u tx_dropped %u watchdog_trips %u; slave rx_valid %u "
        "rx_bad %u tx_dropped %u watchdog_trips %u\n",
        mc.rx_valid, mc.rx_bad, mc.tx_dropped, mc.watchdog_trips, sc.rx_valid, sc.rx_bad, sc.tx_dropped,
        sc.watchdog_trips);
    // The slave node sees one counter jump in the commands after each silence
    // (it missed them; the contract resynchronises on it): that is expected.
    if (bc.rx_bad[2] + bc.rx_bad[3] + bc.rx_dropped + mc.rx_bad + mc.tx_dropped + sc.tx_dropped != 0 ||
        sc.rx_bad > t_.faults_injected) {
      violation("bad or dropped frames on a clean bus");
    }
    if (n_alloc != 0) {
      std::printf("cutbox-soak: FAIL: %ld allocations after start-up\n", n_alloc);
    }
    std::printf("cutbox-soak: %s: %llu violation(s)\n", t_.violations == 0 && n_alloc == 0 ? "PASS" : "FAIL",
                static_cast<unsigned long long>(t_.violations));
  }

 public:
  std::uint64_t seed_ = 0;

 private:
  Params params_;
  sim::Bench bench_;  // the box and both nodes on the TEST keys
  Box& box_ = bench_.box;
  sim::MasterNode& master_ = bench_.master;
  sim::SlaveNode& slave_ = bench_.slave;
  SoakOperator op_;
  std::mt19937_64 rng_;
  bool quiet_;
  std::uint64_t total_ = 0;
  std::uint64_t now_us_ = 1000000;
  std::uint64_t prev_now_ = 0;
  bool have_prev_ = false;
  bool slave_on_ = true;
  Status status_;
  FaultCode last_fault_ = FaultCode::kNone;
  bool e2e_reported_ = false;
  bool missed_reported_ = false;
  Vec4 prev_master_ = Vec4::Zero();
  Vec4 prev_slave_ = Vec4::Zero();
  bool have_rest_ = false;
  Vec4 rest_ = Vec4::Zero();
  double rest_step_ = 0.0;
  double rest_step_yaw_ = 0.0;
  double rest_offset_ = 0.0;
  double rest_offset_yaw_ = 0.0;
  Maxima all_;
  Maxima first_;
  Maxima last_;
  Totals t_;
};

int usage(const char* msg) {
  if (msg != nullptr) std::fprintf(stderr, "cutbox-soak: %s\n", msg);
  std::fprintf(stderr,
               "usage: cutbox-soak [--hours H | --minutes M] [--seed S] [--quiet]\n"
               "  Simulated operation through Box::step() with both device nodes and their plants:\n"
               "  engage, each mode T/U/C, disengage, an injected slave silence and a reset, in rounds.\n"
               "  --hours H    simulated hours (default 24: 86.4 million 1 ms cycles)\n"
               "  --minutes M  simulated minutes instead\n"
               "  --seed S     seed of the per-round motion amplitudes (default 1)\n"
               "  --quiet      no hourly progress on stderr\n"
               "Exit: 0 no violation; 1 a violation; 2 usage.\n");
  return 2;
}

bool parse_double(const char* s, double* out) {
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (end == s || *end != '\0' || !std::isfinite(v) || v <= 0.0) return false;
  *out = v;
  return true;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) {
  double hours = 24.0;
  std::uint64_t seed = 1;
  bool quiet = false;
  bool have_time = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--hours" || a == "--minutes") {
      if (!has_value) return cutbox::usage("option needs a value");
      if (have_time) return cutbox::usage("--hours and --minutes given twice");
      double v = 0.0;
      if (!cutbox::parse_double(argv[++i], &v)) return cutbox::usage("the duration must be a positive number");
      hours = a == "--hours" ? v : v / 60.0;
      have_time = true;
    } else if (a == "--seed") {
      if (!has_value) return cutbox::usage("option needs a value");
      char* end = nullptr;
      const char* s = argv[++i];
      seed = std::strtoull(s, &end, 10);
      if (end == s || *end != '\0') return cutbox::usage("--seed needs a whole number");
    } else if (a == "--quiet") {
      quiet = true;
    } else if (a == "-h" || a == "--help") {
      return cutbox::usage(nullptr);
    } else {
      return cutbox::usage(("unknown argument '" + a + "'").c_str());
    }
  }
  const cutbox::Params p = cutbox::default_params();
  const double cycles = hours * 3.6e9 / static_cast<double>(p.loop.period_us);
  if (cycles > 4.0e9) return cutbox::usage("at most 4e9 cycles (the box's 32-bit cycle counter)");
  auto* soak = new cutbox::Soak(p, seed, quiet);  // large: not on the stack
  soak->seed_ = seed;
  const int rc = soak->run(static_cast<std::uint64_t>(std::llround(cycles)));
  delete soak;
  return rc;
}
