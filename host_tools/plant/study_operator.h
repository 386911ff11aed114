// Study operator (docs/trial.md): the simulated subject of the paper's experiment
// (Sec. III), one model in all three modes. Layers:
// - perception: sees the slave's blade tip (x, y, z, yaw) through a delay line
//   of statically sized capacity (observe() once per box cycle; perceived() is
//   the newest sample at least `delay_s` old); the drawn shape is known.
// - intent: the perceived tip's projection on the shape (tracked along the
//   arc length, so a sinusoid's neighbouring lobes never capture it) and a
//   pure-pursuit preview target `lookahead_m` further on (beyond the end: along
//   the last tangent, so the subject cuts through the end).
// - arm: a spring-damper hand on the handle (K_hand, D_hand) toward a hand
//   reference that the intent moves, plus physiological tremor (tremor_hz,
//   a few tenths of a newton) and a slow drift (two slow sines per axis).
// - the mapping from intent to hand action, the only part that differs by mode:
//   T: the reference moves toward the preview point at `speed_mps` and the
//      handle turns to the preview heading (the slave follows 1:1);
//   U: the reference moves forward along the handle's own axis u(a_m) and the
//      handle turns to the preview heading (the slave's yaw follows the handle's);
//   C: the reference moves forward along u(a_m) and the handle is deflected from
//      the pivot by the steering offset da that gives the pure-pursuit
//      curvature 2 sin(alpha) / L_d through the C law (kappa = |da|^n / k,
//      CONTROL_SPEC 3), the subject pushing against the pivot spring K_zm with
//      a learned fraction `spring_comp` of its torque.
//   Depth in every mode: the reference's height is servoed (K_depth) on the
//   perceived depth toward depth_m (handle lower than the blade by the
//   clay-normal / K_z share, found by the servo, not by a formula).
// Phases: kWait (before start(): hold still), kPlunge (lower at the first
// point until 70 % of the target depth is seen), kCut.
// Determinism: parameters from a SubjectParams (draw_subject: seeded
// std::mt19937_64, raw 64-bit output only, no std distributions); tremor and
// drift phases from the same stream. No allocation after construction.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <random>

#include "cutbox/types.h"
#include "plant/scripted_operator.h"
#include "plant/study_shapes.h"

namespace cutbox::plant {

/// One subject's parameters (drawn from PopulationParams).
struct SubjectParams {
  double delay_s = 0.15;            ///< visual perception delay
  double lookahead_m = 0.02;        ///< pure-pursuit preview distance
  double speed_mps = 0.01;          ///< intended cutting speed
  double depth_m = 0.006;           ///< intended blade depth
  double K_hand_N_per_m = 300.0;    ///< hand stiffness x, y, z
  double hand_zeta = 0.7;           ///< hand damping ratio on the handle mass
  double K_yaw_Nm_per_rad = 1.0;    ///< fingers' twist stiffness
  double heading_gain_per_s = 4.0;  ///< T, U: handle yaw rate per rad of perceived heading error
  double tremor_N = 0.3;            ///< tremor amplitude per axis
  double tremor_hz = 10.0;          ///< tremor frequency
  double drift_N = 0.3;             ///< slow drift amplitude per axis
  double spring_comp = 0.7;         ///< C: fraction of the pivot spring torque pushed against
};

/// The population the subjects are drawn from: per parameter a mean and a
/// standard deviation (normal, truncated at +-2 sd, then clamped to the
/// parameter's physical range).
struct PopulationParams {
  double delay_mean_s = 0.15, delay_sd_s = 0.025;
  double lookahead_mean_m = 0.02, lookahead_sd_m = 0.005;
  double speed_mean_mps = 0.01, speed_sd_mps = 0.002;
  double depth_mean_m = 0.006, depth_sd_m = 0.001;
  double K_hand_mean_N_per_m = 300.0, K_hand_sd_N_per_m = 60.0;
  double hand_zeta_mean = 0.7, hand_zeta_sd = 0.1;
  double K_yaw_mean_Nm_per_rad = 1.0, K_yaw_sd_Nm_per_rad = 0.2;
  double heading_gain_mean_per_s = 4.0, heading_gain_sd_per_s = 1.0;
  double tremor_mean_N = 0.3, tremor_sd_N = 0.1;
  double tremor_hz_mean = 10.0, tremor_hz_sd = 1.0;
  double drift_mean_N = 0.3, drift_sd_N = 0.1;
  double spring_comp_mean = 0.7, spring_comp_sd = 0.15;
  // Shared by every subject (not drawn):
  double K_depth_per_s = 2.5;  ///< depth servo rate per metre of depth error
  double v_z_max_mps = 0.02;   ///< fastest vertical hand motion of the servo
  double w_max_radps = 1.5;    ///< fastest deliberate handle rotation
  double wrist_tau_s = 0.1;    ///< C: time constant of setting the handle deflection
  double drift_hz_min = 0.05;  ///< drift sine frequencies, uniform in [min, max]
  double drift_hz_max = 0.3;
  double plunge_fraction = 0.7;  ///< start travelling at this fraction of the target depth
};

/// Subject `subject` of the study seeded `seed`: the same (seed, subject) gives
/// the same parameters (and tremor/drift phases) on every platform.
SubjectParams draw_subject(const PopulationParams& pop, std::uint64_t seed, std::uint64_t subject) noexcept;

enum class StudyMode : std::uint8_t { kT = 0, kU = 1, kC = 2 };

/// What the subject knows of the C law (it learned it in practice): CONTROL_SPEC 3.
struct CLawKnowledge {
  double k = 1.0 / 40.0;  ///< kappa = |da|^n / k
  double n = 2.0;
  double R_min_m = 0.02;
  double K_zm_Nm_per_rad = 1.2;  ///< pivot spring
};

class StudyOperator final : public OperatorModel {
 public:
  static constexpr std::size_t kDelayCapacity = 1024;  ///< samples (>= max delay / observe period)

  /// `shape` is not owned (must outlive the operator); `handle_mass` (kg, kg m^2
  /// for yaw) sizes the hand damping from hand_zeta.
  StudyOperator(const SubjectParams& subject, const PopulationParams& pop, StudyMode mode, const CLawKnowledge& c,
                const StudyShape* shape, const Vec4& handle_mass, std::uint64_t phase_seed) noexcept;

  /// The slave tip pose as the eye sees it now (t_s: the master node's time).
  void observe(double t_s, const Vec4& slave_pose) noexcept;
  /// Starts the task at t_s: the hand reference starts at the handle pose `pm`;
  /// `yaw_offset_rad` is the registration offset a_s - a_m the subject knows
  /// (it aligned the handle to the blade at engage).
  void start(double t_s, const Vec4& pm, double yaw_offset_rad) noexcept;

  Vec4 step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept override;
  bool deadman(double t_s) const noexcept override;

  enum class Phase : std::uint8_t { kWait = 0, kPlunge = 1, kCut = 2 };
  Phase phase() const noexcept { return phase_; }
  /// The perceived tip (newest sample at least delay old), false when none yet.
  bool perceived(double t_s, Vec4* out) const noexcept;
  const Vec4& hand_reference() const noexcept { return ref_; }
  double tracked_arc_m() const noexcept { return s_track_; }
  const SubjectParams& subject() const noexcept { return sub_; }

 private:
  void update_intent(double t_s, const Vec4& pm, double dt) noexcept;
  Vec4 disturbance(double t_s) const noexcept;

  SubjectParams sub_;
  PopulationParams pop_;
  StudyMode mode_;
  CLawKnowledge c_;
  const StudyShape* shape_;
  Vec4 K_ = Vec4::Zero();
  Vec4 D_ = Vec4::Zero();
  std::array<double, kDelayCapacity> obs_t_{};
  std::array<Vec4, kDelayCapacity> obs_p_{};
  std::size_t obs_head_ = 0;  ///< next write
  std::size_t obs_count_ = 0;
  // perceived() without a scan of the delay line: while the observation
  // times never go back, the sample it returns is the newest one at or before
  // the threshold, found from the one it returned last (samples numbered
  // from 0 in the order observed).
  std::uint64_t obs_total_ = 0;     ///< samples observed
  bool obs_ordered_ = true;         ///< every observe() time >= the one before (not NaN)
  mutable std::uint64_t seen_ = 0;  ///< the sample perceived() returned last
  Phase phase_ = Phase::kWait;
  Vec4 ref_ = Vec4::Zero();
  Vec4 ref_vel_ = Vec4::Zero();
  Vec4 hand_push_ = Vec4::Zero();
  double yaw_offset_ = 0.0;
  double s_track_ = 0.0;
  double t_prev_ = 0.0;
  double next_intent_s_ = 0.0;
  bool have_prev_ = false;
  bool started_ = false;
  std::array<double, 3> tremor_phase_{};
  std::array<double, 6> drift_phase_{};
  std::array<double, 6> drift_hz_{};
  // disturbance()'s constant factors, as its expressions evaluate them
  // (left to right): 2 pi f_tremor, 2 pi f_drift, drift_N / 2.
  double tremor_w_ = 0.0;
  std::array<double, 6> drift_w_{};
  double half_drift_N_ = 0.0;
};

}  // namespace cutbox::plant
