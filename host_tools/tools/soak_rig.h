// cutbox-soak's rig and run: the operator's hand, the rounds of the soak
// (soak_rig.cc) and what each cycle is checked against, with the report
// (soak_checks.cc). Helpers of cutbox_soak.cc, whose header says what is
// asserted. Allocation-free after start-up (counted unless sanitized).
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <random>

#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "sim/bench.h"
#include "sim/device_node.h"

namespace cutbox::soak {

/// Allocation counting after start-up (support/alloc_counter.h; operator new,
/// malloc and Eigen's): counting(true) from the first round on.
void counting(bool on);
/// Allocations counted so far (0 when not counted).
long allocs();
/// Whether allocations are counted (not in sanitizer builds).
bool counted();

inline const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
inline const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay slab: free air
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

class Soak {
 public:
  Soak(const Params& p, std::uint64_t seed, bool quiet)
      : params_(p), bench_(bench_setup(p, seed)), rng_(seed), quiet_(quiet) {
    master_.set_operator(&op_);
  }

  int run(std::uint64_t total_cycles);

 private:
  std::uint64_t seed_value() const { return seed_; }

  void violation(const char* what, double a = 0.0, double b = 0.0);

  static sim::BenchSetup bench_setup(const Params& p, std::uint64_t seed);
  // One box cycle on the rig (host_tools/sim/bench.h): the nodes' frames, the
  // request, the daemon's cycle, the box's frames to the nodes.
  void cycle();

  void request(RequestKind kind, Mode mode = Mode::kNone);

  void run_cycles(std::uint64_t n);

  bool run_until(State s, std::uint64_t max_cycles);

  void run_round(int round);

  // After a violation: get back to IDLE so the soak goes on (the violation is counted).
  void recover();

  void check(const Outputs& out);

  static void merge(Maxima& a, const Maxima& b);

  void row(const char* name, double all, double first, double last, double bound);

  void report(int rounds, long n_alloc, double wall_s);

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

}  // namespace cutbox::soak
