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

struct LawOutput {
  Vec4 tau_m = Vec4::Zero();    ///< master command, tau_c + tau_nc (4)
  Vec4 tau_c = Vec4::Zero();    ///< constraint part (master state only)
  Vec4 tau_nc = Vec4::Zero();   ///< non-constrained feedback part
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
  /// current poses, with registration offset `offset` (CONTROL_SPEC 2).
  void reset(Mode mode, const LawInput& in, const Vec4& offset) noexcept;

  /// One cycle. Uses the displacement since the previous call (zero on the first
  /// call after reset). Returns zeros in Mode::kNone.
  LawOutput step(const LawInput& in, const Params& p) noexcept;

  Mode mode() const noexcept { return mode_; }
  double d_tot() const noexcept { return d_tot_; }
  double pivot() const noexcept { return a_md_; }
  double a_sd() const noexcept { return a_sd_; }

 private:
  LawOutput step_t(const LawInput& in, const Params& p) const noexcept;
  LawOutput step_uc(const LawInput& in, const Params& p, bool car_like) noexcept;

  Mode mode_ = Mode::kNone;
  Vec4 offset_ = Vec4::Zero();
  Vec3 t_lm_ = Vec3::Zero();  // master plane point
  Vec3 t_ls_ = Vec3::Zero();  // slave plane point
  Vec3 prev_t_m_ = Vec3::Zero();
  Vec3 prev_t_s_ = Vec3::Zero();
  double d_tot_ = 0.0;  // (7) travel debt
  double a_md_ = 0.0;   // (12) master pivot
  double a_sd_ = 0.0;   // integrated slave yaw (C)
};

}  // namespace cutbox
