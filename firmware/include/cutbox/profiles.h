// Constraint profiles (CONTROL_SPEC 8, docs/profiles.md): the image holds up to
// kProfileSlots sets of the constraint gains and the scales. Profile 0 is the
// image's own fields (named "default"); slots 1..3 each carry a 16-byte ASCII
// name and a value for every field of kProfileFields. The box selects one in
// IDLE (OPERATOR_CMD PROFILE); the laws then run on apply_profile().
//
// Pure: no heap, no OS, everything noexcept.
#pragma once

#include <cstddef>
#include <cstdint>

#include "cutbox/params_generated.h"

namespace cutbox {

/// The name of profile 0 (the image's own fields).
inline constexpr const char* kProfile0Name = "default";

/// Profiles the image holds: 1 + the slots with a name. Slots are used from 1
/// up; profile_error() refuses a gap.
std::size_t profile_count(const Params& p) noexcept;

/// A profile's name as a C string (fixed buffer, no allocation).
struct ProfileName {
  char text[kProfileNameSize + 1];
  const char* c_str() const noexcept { return text; }
};
/// "default" for 0, the slot's name for 1..3 ("" for an empty or unknown slot);
/// a byte that is not printable ASCII reads as '?' (profile_error() refuses it).
ProfileName profile_name(const Params& p, std::size_t index) noexcept;

/// The index of the profile called `name` (exact match), or kProfileSlots.
std::size_t find_profile(const Params& p, const char* name) noexcept;

/// The values of profile `index` in kProfileFields order (profile 0 read from
/// p's own fields, the name "default"). Zeros for an index >= kProfileSlots.
ParamProfile profile_values(const Params& p, std::size_t index) noexcept;

/// p with profile `index`'s values written into its own fields (the slots are
/// kept): the parameters the laws run with. p itself for index 0 or an index
/// that names no profile.
Params apply_profile(const Params& p, std::size_t index) noexcept;

/// Sets a slot (1..kProfileSlots-1) from a name and a Params whose profile
/// fields hold the values. False (p unchanged) for slot 0 or beyond, or a name
/// longer than kProfileNameSize.
bool set_profile(Params& p, std::size_t slot, const char* name, const Params& values) noexcept;

/// PARAM_INVALID sub-codes of a profile: kParamProfile | slot << 8 | reason.
inline constexpr std::uint16_t kParamProfile = 0x4000;
/// Reasons (the low byte):
///   0x00 + j  value j (kProfileFields order) not finite or outside its schema range
///   0x40 + r  schema rule r violated with the profile applied
///   0x80      the name: not [a-z][a-z0-9_-]* NUL-padded, or the name of an
///             earlier profile ("default" included)
///   0x81      the layout: an empty slot with values, or a profile after an empty slot
///   0x90 + v  its scales outside the envelope (ScaleViolation v: 1 sigma, 2 phi, 3 sigma x phi)
///   0xC0 + j  a cell image: the profile applied breaks the safety envelope at
///             value j (0xFF: at a field that is not a profile field)
inline constexpr std::uint8_t kProfileReasonRule = 0x40;
inline constexpr std::uint8_t kProfileReasonName = 0x80;
inline constexpr std::uint8_t kProfileReasonLayout = 0x81;
inline constexpr std::uint8_t kProfileReasonScales = 0x90;
inline constexpr std::uint8_t kProfileReasonEnvelope = 0xC0;
constexpr std::uint16_t profile_subcode(std::size_t slot, std::uint8_t reason) noexcept {
  return static_cast<std::uint16_t>(kParamProfile | ((slot & 3U) << 8U) | reason);
}

/// The first problem of the image's profiles, in slot order (0 first: its
/// scales), as a sub-code above; 0 when every profile may run. `cell`: the
/// image is held to the safety envelope (image.target = cell), so every
/// profile is too. Assumes validate(p) passed.
std::uint16_t profile_error(const Params& p, bool cell) noexcept;

}  // namespace cutbox
