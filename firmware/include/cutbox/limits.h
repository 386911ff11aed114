// Output limiters of CONTROL_SPEC.md section 4. Each returns the limited value
// and reports through `flags` (LimitFlag bits) which limit acted; limiting is
// not a fault. Pure functions, no state.
#pragma once

#include <cstdint>

#include "cutbox/types.h"

namespace cutbox {

struct NormLimits {
  double force_N;
  double torque_Nm;
};

/// True when the raw wrench exceeds factor x the limits (OUTPUT_LIMIT check).
/// Sets *which to 1 (force) or 2 (torque) when it does.
bool exceeds(const Vec4& raw, const NormLimits& lim, double factor, int* which) noexcept;

/// Master saturation that keeps the constraint wall: tau_nc is scaled down
/// first so that |f| <= force_N and |m| <= torque_Nm; tau_c is reduced (along
/// its own direction) only if it alone exceeds the limit.
Vec4 saturate_master(const Vec4& tau_c, const Vec4& tau_nc, const NormLimits& lim, std::uint16_t* flags) noexcept;

/// Slave saturation: force scaled along its direction, torque clipped.
Vec4 saturate_slave(const Vec4& tau, const NormLimits& lim, std::uint16_t* flags) noexcept;

struct RateLimits {
  double force_Nps;
  double torque_Nmps;
};

/// Moves from `prev` toward `target` by at most rate x dt per component. The
/// step is a single scale of (target - prev), so the result is a convex
/// combination of prev and target: if both are inside the norm limits, so is
/// the result, and the wrench keeps its direction. Returns true in *limited
/// when the target was not reached.
Vec4 rate_limit(const Vec4& prev, const Vec4& target, const RateLimits& rate, double dt_s, bool* limited) noexcept;

}  // namespace cutbox
