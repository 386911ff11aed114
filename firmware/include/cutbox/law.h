// The three control laws of CONTROL_SPEC.md section 3 (Rahal et al. 2019,
// eqs. (3)-(12)): T (bilateral teleoperation), U (unicycle), C (car-like).
//
// A Law evaluates one mode alone: no supervisor, no ramp, no limits. The
// supervisor (Core) and the offline law tool (cutbox-law) both drive it.
#pragma once

#include "cutbox/core_io.h"
#include "cutbox/params_generated.h"
#include "cutbox/types.h"

namespace cutbox {

/// Measured quantities one law cycle uses. Master and slave in F_b; yaw
/// continuous (unwrapped by the core).
struct LawInput {
  Vec4 p_m = Vec4::Zero();
  Vec4 v_m = Vec4::Zero();
  Vec4 p_s = Vec4::Zero();
  Vec4 v_s = Vec4::Zero();
  Vec4 tau_e = Vec4::Zero();  ///< environment wrench on the blade
};

/// Motion and force scales (CONTROL_SPEC 8). sigma: slave travel per master
/// travel, translation only (yaw stays 1:1); phi: master feedback per
/// environment force. Fixed from engage to disengage: they change only in IDLE,
/// with the profile. The defaults are the 1:1 mapping of sections 2 and 3,
/// bit for bit. The envelope (cutbox/envelope.h) bounds them.
struct Scales {
  double sigma = 1.0;
  double phi = 1.0;
};

struct LawOutput {
  Vec4 tau_m = Vec4::Zero();   ///< master command, tau_c + tau_nc (4)
  Vec4 tau_c = Vec4::Zero();   ///< constraint part (master state only)
  Vec4 tau_nc = Vec4::Zero();  ///< non-constrained feedback part, phi map(tau_e) fed back
  /// tau_c + tau_nc with the environment wrench fed back unscaled (phi = 1): the
  /// raw output OUTPUT_LIMIT judges on the master (CONTROL_SPEC 8), so that a
  /// force scale is a feel, never a fault. Equal to tau_m at phi = 1.
  Vec4 tau_m_unscaled = Vec4::Zero();
  Vec4 tau_s = Vec4::Zero();    ///< slave command
  Vec4 p_sd = Vec4::Zero();     ///< desired slave pose
  Vec4 pdot_sd = Vec4::Zero();  ///< desired slave velocity
  double d_tot = 0.0;           ///< travel debt (U, C)
  double pivot = 0.0;           ///< a_md (C)
};

/// Registration offset o = p_s - p_m, yaw with wrap (CONTROL_SPEC 2).
Vec4 registration_offset(const Vec4& p_m, const Vec4& p_s) noexcept;

class Law {
 public:
  /// Resets the law's internal state for `mode` at the engage instant from the
  /// current poses, with registration offset `offset` (CONTROL_SPEC 2) and the
  /// scales of the active profile (CONTROL_SPEC 8: the master's translation at
  /// this instant is t_m0, from which sigma scales its travel).
  void reset(Mode mode, const LawInput& in, const Vec4& offset, const Scales& scales = Scales{}) noexcept;

  /// One cycle. Uses the displacement since the previous call (zero on the first
  /// call after reset). Returns zeros in Mode::kNone.
  LawOutput step(const LawInput& in, const Params& p) noexcept;

  /// Clutch pressed (CONTROL_SPEC 8, "Clutch"): from now on the law is stepped
  /// with the master held at its pose in `in` and its velocity zero, whatever
  /// step() is given for the master; the desired translation in the plane is
  /// set to the slave's own (T: t~_m := t_s in x, y; U, C: d_tot := 0) and the
  /// desired height is kept (CONTROL_SPEC 8 sets it to t_sz: docs/core.md says
  /// why not), so the slave holds where it is, keeps its depth, its lateral
  /// hold and its yaw, and does not advance the cut. A press while clutched
  /// changes nothing.
  void clutch_press(const LawInput& in) noexcept;
  /// Clutch released: re-registration, so that the master input continues from
  /// its held value: t_m0 = t_m, o_t = t~_m(held) - t_m, o_a = a~_m(held) - a_m;
  /// U's master plane point restarts at t_m, C's pivot shifts by the master's yaw
  /// change since the press (da continues); d_tot, t_ls and a_sd continue. The
  /// displacement of the next step() is measured from this `in`. Whether the
  /// release is allowed (CLUTCH_WAIT) is the supervisor's judgement, not the
  /// law's. A release while not clutched changes nothing.
  void clutch_release(const LawInput& in) noexcept;
  bool clutched() const noexcept { return clutched_; }
  /// The master pose held since the press (meaningful while clutched()).
  const Vec4& held_master_pose() const noexcept { return held_p_m_; }
  /// The yaw offset o_a the law maps the master with now (engage: wrap(a_s -
  /// a_m); after each release a~_m(held) - a_m).
  double yaw_offset() const noexcept { return offset_(3); }

  Mode mode() const noexcept { return mode_; }
  double d_tot() const noexcept { return d_tot_; }
  double pivot() const noexcept { return a_md_; }
  double a_sd() const noexcept { return a_sd_; }
  const Scales& scales() const noexcept { return scales_; }

 private:
  LawOutput step_mode(const LawInput& in, const Params& p) noexcept;
  LawOutput step_t(const LawInput& in, const Params& p) const noexcept;
  LawOutput step_uc(const LawInput& in, const Params& p, bool car_like) noexcept;
  /// t~_m = t_m + o_t + (sigma - 1)(t_m - t_m0) (CONTROL_SPEC 8).
  Vec3 scaled_master_translation(const Vec3& t_m) const noexcept;

  Mode mode_ = Mode::kNone;
  Scales scales_;
  Vec4 offset_ = Vec4::Zero();
  Vec3 t_m0_ = Vec3::Zero();  // the master's translation at engage (sigma's origin)
  Vec3 t_lm_ = Vec3::Zero();  // master plane point
  Vec3 t_ls_ = Vec3::Zero();  // slave plane point
  Vec3 prev_t_m_ = Vec3::Zero();
  Vec3 prev_t_s_ = Vec3::Zero();
  double d_tot_ = 0.0;  // (7) travel debt
  double a_md_ = 0.0;   // (12) master pivot
  double a_sd_ = 0.0;   // integrated slave yaw (C)
  bool clutched_ = false;
  Vec4 held_p_m_ = Vec4::Zero();  // the master pose at the clutch press
};

}  // namespace cutbox
