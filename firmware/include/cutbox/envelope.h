// The safety envelope of a cell image (CONTROL_SPEC 7 "Image and start-up";
// docs/envelope.md). Written by hand, apart from config/params.toml, and reviewed
// on its own: params.toml's ranges say what the firmware can represent, the
// envelope says what a real cell may run with. A parameter that bounds a hazard
// gets a hard bound here with its derivation; a pair of parameters that bound one
// hazard together (a stiffness and its damping, a timeout and the force it lets
// act) gets a cross rule.
//
// Core checks a cell image (image.target = cell) against it at BOOT, whatever the
// daemon's --emulator: the first violation is FAULT(PARAM_INVALID,
// 0x3000 | field index) and the box never commands Enable = 1. An emulator image
// is not checked (its schema ranges and rules still are). cutbox-param compile and
// flash refuse a cell image outside it.
//
// Pure: no heap, no OS, everything noexcept.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>

#include "cutbox/params_generated.h"

namespace cutbox {

// ---------------------------------------------------------------- stated models
// The masses and inertias the derivations use: config/models.toml ([master],
// [slave]), where each one's source is given. A different robot or haptic device
// is a different envelope: change these, re-derive, review.
inline constexpr double kEnvSlaveMassKg = 2.0;              ///< models.toml slave.mass_*_kg
inline constexpr double kEnvSlaveYawInertiaKgm2 = 0.02;     ///< models.toml slave.inertia_yaw_kgm2
inline constexpr double kEnvMasterMassKg = 0.35;            ///< models.toml master.mass_*_kg (handle alone)
inline constexpr double kEnvMasterYawInertiaKgm2 = 0.0025;  ///< models.toml master.inertia_yaw_kgm2

/// Largest travel of the slave (blade) the box lets happen unchecked: a node or
/// the box gone silent while the last force keeps acting. 5 mm: a third of the
/// clay slab's 15 mm thickness: a lunge that starts at the slab's top stays in
/// the clay, off the table.
inline constexpr double kEnvSlaveTravelMaxM = 0.005;
/// The same for the master handle (the operator's hand): 10 mm, a slip within a
/// relaxed grip (a hand of 300 N/m endpoint stiffness holds it with 3 N).
inline constexpr double kEnvMasterTravelMaxM = 0.010;

/// Force bounds the travel derivation uses (the rows of limits.F_*_max_N).
/// Slave 50 N: below ISO/TS 15066's lowest quasi-static body-region limit (face,
/// 65 N) with margin. Master 15 N: 1.5 x the Virtuose 6D's 10 N continuous, half
/// its 31 N peak.
inline constexpr double kEnvSlaveForceMaxN = 50.0;
inline constexpr double kEnvMasterForceMaxN = 15.0;

/// Longest silence (ms) before the slave node or the box stops the slave:
/// t = sqrt(2 m d / F) = sqrt(2 x 2 kg x 5 mm / 50 N) = 20 ms.
inline constexpr std::uint32_t kEnvSlaveSilenceMaxMs = 20;
/// Master: sqrt(2 x 0.35 kg x 10 mm / 15 N) = 21.6 ms, rounded down to 20 ms.
inline constexpr std::uint32_t kEnvMasterSilenceMaxMs = 20;

/// The node-side watchdog (device contract, docs/device_contract.md): a node that
/// hears no valid command for its watchdog time goes safe on its own. During that
/// time it applies the last command, bounded by its own compiled limits (at most
/// the force bounds above), so the same travel derivation bounds it: at most
/// 20 ms for either node (the smaller of the two silences). At least 4 box periods
/// (a node must not trip on one late cycle and the echo age of 3). For
/// cutbox-conformance and the device simulators; a cell node whose watchdog is
/// longer is outside the envelope.
inline constexpr std::uint32_t kNodeWatchdogMaxMs = 20;
inline constexpr std::uint32_t kNodeWatchdogMinPeriods = 4;

/// Smallest damping ratio of a stiffness/damping pair, judged after the sampled
/// spring's energy leak (see EnvelopeRuleKind::kDamping). The paper's pairs sit at
/// 0.6 - 1.8.
inline constexpr double kEnvDampingRatioMin = 0.3;

// ---------------------------------------------------------------- bounds of parameters to come
// CONTROL_SPEC 8 (scaling) and the authentication profile (DESIGN.md "Security profile")
// name parameters that do not exist yet. Their bounds are fixed here so that the
// parameters arrive inside an envelope already reviewed; docs/envelope.md lists
// them. No dummy parameter is added.

/// Motion scale sigma (slave travel per master travel): [0.1, 2]. Above 2 a hand
/// tremor of 0.5 mm becomes 1 mm at the blade, and the slave's speed (2 x the
/// hand's) approaches the overspeed bound; below 0.1 the master travel to cross
/// the slab (25 cm) exceeds the Virtuose's workspace.
inline constexpr double kEnvSigmaMin = 0.1;
inline constexpr double kEnvSigmaMax = 2.0;
/// Force scale phi (master feedback per environment force): [0.1, 5]. Above 5 a
/// 3 N clay contact is 15 N at the handle, the master force bound; below 0.1 a
/// contact at the EXT_FORCE threshold is felt as less than 4 N.
inline constexpr double kEnvPhiMin = 0.1;
inline constexpr double kEnvPhiMax = 5.0;
/// sigma x phi <= sp_max: the loop gain of the teleoperated contact (the master
/// feels phi x K_env per sigma of its own motion). Provisionally 2 (CONTROL_SPEC 8:
/// from the stiffness the master can render at the loop's delay; a closed-loop
/// test at the corner against the stiffest contact must confirm it). sp_max, when
/// it becomes a parameter, is bounded by this value.
inline constexpr double kEnvSigmaPhiMax = 2.0;

/// The bound a motion/force scale pair breaks (CONTROL_SPEC 8), first in this
/// order: sigma's range, phi's range, their product. A NaN breaks its range.
enum class ScaleViolation : std::uint8_t { kNone = 0, kSigma = 1, kPhi = 2, kProduct = 3 };
ScaleViolation check_scales(double sigma, double phi) noexcept;

/// auth_bad_max (MAC failures tolerated per e2e window before *_AUTH): at most 2.
/// A frame whose CRC passed and whose MAC failed is not line noise (a bit error
/// that passes the CRC is a residual-error event, far below one per window); more
/// than a couple in a window is a sender without the key.
inline constexpr std::uint32_t kEnvAuthBadMax = 2;
/// keying_ms (the window in which MAC failures count as "not yet keyed"): at most
/// 500 ms, the time a node needs to adopt a session (a few key-exchange frames at
/// 100 Hz plus a retry); longer hands an attacker an unjudged window.
inline constexpr std::uint32_t kEnvKeyingMaxMs = 500;

// ---------------------------------------------------------------- the table

/// A bound of one parameter. An absent bound is -inf (min) or +inf (max).
struct EnvelopeRow {
  const char* key;  ///< "section.key" of config/params.toml
  double min;
  double max;
  const char* derivation;
};

enum class EnvelopeRuleKind : std::uint8_t {
  /// a = stiffness K, b = its damping D (judged), c1 = mass or inertia m:
  ///   (D - K T / 2) / (2 sqrt(K m)) >= kEnvDampingRatioMin    (T = loop.period_us)
  kDamping = 1,
  /// a = force limit F, b = timeout t (judged, ms), c1 = mass m, c2 = travel d:
  ///   F (t + 2 T)^2 / (2 m) <= d
  kTravel = 2,
  /// a = count (judged), b = its window, c1 = fraction r:  a <= r b
  kFraction = 3,
};

/// A cross-parameter rule; a violation names `judged` (its sub-code is
/// 0x3000 | index of judged).
struct EnvelopeRule {
  const char* id;
  EnvelopeRuleKind kind;
  const char* a;
  const char* b;
  const char* judged;  ///< a or b
  double c1;
  double c2;
  const char* derivation;
};

inline constexpr double kEnvNone = std::numeric_limits<double>::infinity();

extern const EnvelopeRow kEnvelope[];
extern const std::size_t kEnvelopeCount;
extern const EnvelopeRule kEnvelopeRules[];
extern const std::size_t kEnvelopeRuleCount;

struct EnvelopeViolation {
  std::uint16_t field;     ///< index into kParamInfo of the parameter judged
  double value;            ///< its value in the image
  double bound;            ///< the bound it crossed (for a rule: computed from the other field)
  bool above;              ///< true: value > bound; false: value < bound
  const char* rule;        ///< "" for a row, else the rule's id
  const char* derivation;  ///< the row's or rule's derivation
};

/// Base of the PARAM_INVALID sub-code: 0x3000 | field index.
inline constexpr std::uint16_t kEnvelopeSubcodeBase = 0x3000;

/// True when p is inside the envelope. Otherwise false, and *first (when not null)
/// is the first violation: rows in table order, then rules in table order. NaN is
/// never inside. A row or rule naming a key this schema does not have is itself a
/// violation (fail closed) with field = kParamCount.
bool check_envelope(const Params& p, EnvelopeViolation* first) noexcept;

/// Every violation, in the order of check_envelope: writes the first `capacity`
/// of them to out (may be null when capacity is 0) and returns how many there are.
std::size_t envelope_violations(const Params& p, EnvelopeViolation* out, std::size_t capacity) noexcept;

/// 0x3000 | v.field.
std::uint16_t envelope_subcode(const EnvelopeViolation& v) noexcept;

}  // namespace cutbox
