#include "plant/study_operator.h"

#include <algorithm>
#include <cmath>

namespace cutbox::plant {
namespace {

std::uint64_t splitmix64(std::uint64_t x) noexcept {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30U)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27U)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31U);
}

/// Uniform in [0, 1) from the raw 64-bit output (portable across standard
/// libraries, unlike std::uniform_real_distribution).
double unit(std::mt19937_64& rng) noexcept { return static_cast<double>(rng() >> 11U) * 0x1.0p-53; }

/// Standard normal truncated to [-2, 2] (Box-Muller, rejection).
double normal2(std::mt19937_64& rng) noexcept {
  for (int i = 0; i < 64; ++i) {
    const double u1 = 1.0 - unit(rng);  // (0, 1]
    const double u2 = unit(rng);
    const double z = std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
    if (std::abs(z) <= 2.0) {
      return z;
    }
  }
  return 0.0;
}

double draw(std::mt19937_64& rng, double mean, double sd, double lo, double hi) noexcept {
  return std::clamp(mean + sd * normal2(rng), lo, hi);
}

double sgn(double x) noexcept { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }

}  // namespace

SubjectParams draw_subject(const PopulationParams& pop, std::uint64_t seed, std::uint64_t subject) noexcept {
  std::mt19937_64 rng(splitmix64(splitmix64(seed) ^ (subject * 0xD1B54A32D192ED03ULL)));
  SubjectParams s;
  // Fixed order: adding a parameter at the end keeps the earlier draws.
  s.delay_s = draw(rng, pop.delay_mean_s, pop.delay_sd_s, 0.1, 0.2);
  s.lookahead_m = draw(rng, pop.lookahead_mean_m, pop.lookahead_sd_m, 0.005, 0.06);
  s.speed_mps = draw(rng, pop.speed_mean_mps, pop.speed_sd_mps, 0.002, 0.05);
  s.depth_m = draw(rng, pop.depth_mean_m, pop.depth_sd_m, 0.002, 0.013);
  s.K_hand_N_per_m = draw(rng, pop.K_hand_mean_N_per_m, pop.K_hand_sd_N_per_m, 50.0, 2000.0);
  s.hand_zeta = draw(rng, pop.hand_zeta_mean, pop.hand_zeta_sd, 0.2, 2.0);
  s.K_yaw_Nm_per_rad = draw(rng, pop.K_yaw_mean_Nm_per_rad, pop.K_yaw_sd_Nm_per_rad, 0.1, 10.0);
  s.heading_gain_per_s = draw(rng, pop.heading_gain_mean_per_s, pop.heading_gain_sd_per_s, 0.5, 20.0);
  s.tremor_N = draw(rng, pop.tremor_mean_N, pop.tremor_sd_N, 0.0, 3.0);
  s.tremor_hz = draw(rng, pop.tremor_hz_mean, pop.tremor_hz_sd, 8.0, 12.0);
  s.drift_N = draw(rng, pop.drift_mean_N, pop.drift_sd_N, 0.0, 3.0);
  s.spring_comp = draw(rng, pop.spring_comp_mean, pop.spring_comp_sd, 0.0, 1.0);
  return s;
}

StudyOperator::StudyOperator(const SubjectParams& subject, const PopulationParams& pop, StudyMode mode,
                             const CLawKnowledge& c, const StudyShape* shape, const Vec4& handle_mass,
                             std::uint64_t phase_seed) noexcept
    : sub_(subject), pop_(pop), mode_(mode), c_(c), shape_(shape) {
  K_ = Vec4(sub_.K_hand_N_per_m, sub_.K_hand_N_per_m, sub_.K_hand_N_per_m, sub_.K_yaw_Nm_per_rad);
  for (int i = 0; i < 4; ++i) {
    D_(i) = 2.0 * sub_.hand_zeta * std::sqrt(K_(i) * handle_mass(i));
  }
  std::mt19937_64 rng(splitmix64(phase_seed ^ 0x5DEECE66DULL));
  for (double& ph : tremor_phase_) {
    ph = 2.0 * kPi * unit(rng);
  }
  for (std::size_t i = 0; i < drift_phase_.size(); ++i) {
    drift_phase_[i] = 2.0 * kPi * unit(rng);
    drift_hz_[i] = pop_.drift_hz_min + (pop_.drift_hz_max - pop_.drift_hz_min) * unit(rng);
  }
  tremor_w_ = 2.0 * kPi * sub_.tremor_hz;
  for (std::size_t i = 0; i < drift_w_.size(); ++i) {
    drift_w_[i] = 2.0 * kPi * drift_hz_[i];
  }
  half_drift_N_ = 0.5 * sub_.drift_N;
}

void StudyOperator::observe(double t_s, const Vec4& slave_pose) noexcept {
  const bool back =
      obs_count_ > 0 ? !(t_s >= obs_t_[(obs_head_ + kDelayCapacity - 1) % kDelayCapacity]) : std::isnan(t_s);
  if (back) {
    obs_ordered_ = false;  // a time going back (or NaN): perceived() scans the line
  }
  ++obs_total_;
  obs_t_[obs_head_] = t_s;
  obs_p_[obs_head_] = slave_pose;
  obs_head_ = (obs_head_ + 1) % kDelayCapacity;
  obs_count_ = std::min(obs_count_ + 1, kDelayCapacity);
}

bool StudyOperator::perceived(double t_s, Vec4* out) const noexcept {
  const double t_seen = t_s - sub_.delay_s;
  if (obs_ordered_ && obs_count_ > 0) {
    // The samples at or before the threshold are the oldest ones: the newest
    // of them is where the one returned last moves to, forward or back.
    const double limit = t_seen + 1e-9;
    const std::uint64_t newest = obs_total_ - 1;
    const std::uint64_t oldest = obs_total_ - obs_count_;
    const auto time_of = [this](std::uint64_t n) { return obs_t_[n % kDelayCapacity]; };
    std::uint64_t n = std::clamp(seen_, oldest, newest);
    if (time_of(n) <= limit) {
      while (n < newest && time_of(n + 1) <= limit) {
        ++n;
      }
    } else {
      while (n > oldest && !(time_of(n) <= limit)) {
        --n;
      }
      if (!(time_of(n) <= limit)) {
        return false;  // nothing old enough yet
      }
    }
    seen_ = n;
    *out = obs_p_[n % kDelayCapacity];
    return true;
  }
  for (std::size_t k = 0; k < obs_count_; ++k) {
    const std::size_t i = (obs_head_ + kDelayCapacity - 1 - k) % kDelayCapacity;
    if (obs_t_[i] <= t_seen + 1e-9) {
      *out = obs_p_[i];
      return true;
    }
  }
  return false;  // nothing old enough yet (or the buffer is shorter than the delay)
}

void StudyOperator::start(double t_s, const Vec4& pm, double yaw_offset_rad) noexcept {
  started_ = true;
  phase_ = Phase::kPlunge;
  ref_ = pm;
  ref_vel_.setZero();
  hand_push_.setZero();
  yaw_offset_ = yaw_offset_rad;
  s_track_ = 0.0;
  t_prev_ = t_s;
  have_prev_ = true;
}

void StudyOperator::update_intent(double t_s, const Vec4& pm, double dt) noexcept {
  (void)dt;
  Vec4 p = Vec4::Zero();
  if (shape_ == nullptr || !shape_->valid() || !perceived(t_s, &p)) {
    ref_vel_.setZero();
    return;
  }
  const Vec2 tip(p(0), p(1));
  s_track_ = shape_->project_local(tip, s_track_, 0.01, 0.03);

  // Depth servo on the perceived depth (every mode).
  const double vz = std::clamp(pop_.K_depth_per_s * (-sub_.depth_m - p(2)), -pop_.v_z_max_mps, pop_.v_z_max_mps);
  if (phase_ == Phase::kPlunge && -p(2) >= pop_.plunge_fraction * sub_.depth_m) {
    phase_ = Phase::kCut;
  }
  Vec4 v(0.0, 0.0, vz, 0.0);
  hand_push_.setZero();
  if (phase_ == Phase::kCut) {
    const double L = sub_.lookahead_m;
    const Vec2 look = shape_->point_ext(s_track_ + L);
    const Vec2 chord = look - tip;
    const double psi = std::atan2(chord(1), chord(0));
    const double alpha = wrap(psi - p(3));
    const double speed = sub_.speed_mps;
    const double w_max = pop_.w_max_radps;
    switch (mode_) {
      case StudyMode::kT: {
        const double cn = chord.norm();
        if (cn > 1e-9) {
          v(0) = speed * chord(0) / cn;
          v(1) = speed * chord(1) / cn;
        }
        v(3) = std::clamp(sub_.heading_gain_per_s * alpha, -w_max, w_max);
        break;
      }
      case StudyMode::kU: {
        v(0) = speed * std::cos(pm(3));
        v(1) = speed * std::sin(pm(3));
        v(3) = std::clamp(sub_.heading_gain_per_s * alpha, -w_max, w_max);
        break;
      }
      case StudyMode::kC: {
        v(0) = speed * std::cos(pm(3));
        v(1) = speed * std::sin(pm(3));
        // Pure-pursuit curvature, and the C law's deflection that gives it.
        const double kappa_max = 1.0 / c_.R_min_m;
        const double kappa = std::clamp(2.0 * std::sin(alpha) / L, -kappa_max, kappa_max);
        const double da = sgn(kappa) * std::pow(std::abs(kappa) * c_.k, 1.0 / c_.n);
        const double pivot = p(3) - yaw_offset_;  // the pivot turns with the blade
        const double target = ref_(3) + wrap(pivot + da - ref_(3));
        v(3) = std::clamp((target - ref_(3)) / pop_.wrist_tau_s, -w_max, w_max);
        hand_push_(3) = sub_.spring_comp * c_.K_zm_Nm_per_rad * da;
        break;
      }
    }
  }
  ref_vel_ = v;
}

Vec4 StudyOperator::disturbance(double t_s) const noexcept {
  // d_i = tremor_N sin(2 pi f_t t + phase_i)
  //       + drift_N / 2 (sin(2 pi f_2i t + phase_2i) + sin(2 pi f_2i+1 t + phase_2i+1))
  Vec4 d = Vec4::Zero();
  const double w_t = tremor_w_ * t_s;
  for (int i = 0; i < 3; ++i) {
    const auto k = static_cast<std::size_t>(i);
    d(i) = sub_.tremor_N * std::sin(w_t + tremor_phase_[k]) +
           half_drift_N_ * (std::sin(drift_w_[2 * k] * t_s + drift_phase_[2 * k]) +
                            std::sin(drift_w_[2 * k + 1] * t_s + drift_phase_[2 * k + 1]));
  }
  return d;
}

Vec4 StudyOperator::step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept {
  if (!started_) {
    if (!have_prev_) {
      ref_ = pm;  // the hand rests where the handle is
      have_prev_ = true;
    }
    t_prev_ = t_s;
    return K_.cwiseProduct(ref_ - pm) - D_.cwiseProduct(vm);
  }
  const double dt = std::max(0.0, t_s - t_prev_);
  t_prev_ = t_s;
  // Intent at 1 kHz (a new decision every millisecond), reference every step.
  if (t_s >= next_intent_s_) {
    update_intent(t_s, pm, dt);
    next_intent_s_ = t_s + 1e-3;
  }
  ref_ += ref_vel_ * dt;
  return K_.cwiseProduct(ref_ - pm) + D_.cwiseProduct(ref_vel_ - vm) + hand_push_ + disturbance(t_s);
}

bool StudyOperator::deadman(double t_s) const noexcept {
  (void)t_s;
  return true;  // the subject holds the enabling button through the trial
}

}  // namespace cutbox::plant
