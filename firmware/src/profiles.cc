// Constraint profiles (CONTROL_SPEC 8): see cutbox/profiles.h.
#include "cutbox/profiles.h"

#include <cmath>

#include "cutbox/envelope.h"

namespace cutbox {

// A value's index j is a sub-code's reason (0x00 + j, 0xC0 + j; 0xFF: not a
// profile field), so a profile has at most 63 values (gen_params.py checks it).
static_assert(kProfileFieldCount < 0x3FU, "profile values must fit the PARAM_INVALID reason byte");

namespace {

bool slot_named(const ParamProfile& s) noexcept { return s.name[0] != '\0'; }

bool slot_zero(const ParamProfile& s) noexcept {
  for (const char c : s.name) {
    if (c != '\0') {
      return false;
    }
  }
  for (const double v : s.value) {
    if (v != 0.0 || std::signbit(v)) {
      return false;
    }
  }
  return true;
}

/// [a-z][a-z0-9_-]*, then only NULs to the end of the field.
bool name_ok(const ParamProfile& s) noexcept {
  std::size_t n = 0;
  while (n < kProfileNameSize && s.name[n] != '\0') {
    const char c = s.name[n];
    const bool lower = c >= 'a' && c <= 'z';
    const bool other = (c >= '0' && c <= '9') || c == '_' || c == '-';
    if (!(lower || (n > 0 && other))) {
      return false;
    }
    ++n;
  }
  if (n == 0) {
    return false;
  }
  for (std::size_t i = n; i < kProfileNameSize; ++i) {
    if (s.name[i] != '\0') {
      return false;
    }
  }
  return true;
}

bool same_name(const ProfileName& a, const ProfileName& b) noexcept {
  for (std::size_t i = 0; i <= kProfileNameSize; ++i) {
    if (a.text[i] != b.text[i]) {
      return false;
    }
    if (a.text[i] == '\0') {
      return true;
    }
  }
  return true;
}

}  // namespace

std::size_t profile_count(const Params& p) noexcept {
  std::size_t n = 1;
  while (n < kProfileSlots && slot_named(p.profile[n - 1])) {
    ++n;
  }
  return n;
}

ProfileName profile_name(const Params& p, std::size_t index) noexcept {
  ProfileName out{};
  const char* src = nullptr;
  std::size_t len = 0;
  if (index == 0) {
    src = kProfile0Name;
    while (src[len] != '\0') {
      ++len;
    }
  } else if (index < kProfileSlots) {
    src = p.profile[index - 1].name.data();
    while (len < kProfileNameSize && src[len] != '\0') {
      ++len;
    }
  }
  for (std::size_t i = 0; i < len && i < kProfileNameSize; ++i) {
    // A rotten or crafted slot is shown, never its control bytes (a terminal
    // would act on them): anything but printable ASCII reads as '?'.
    const char c = src[i];
    out.text[i] = (c >= 0x20 && c <= 0x7E) ? c : '?';
  }
  return out;
}

std::size_t find_profile(const Params& p, const char* name) noexcept {
  if (name == nullptr || name[0] == '\0') {
    return kProfileSlots;
  }
  const std::size_t n = profile_count(p);
  for (std::size_t i = 0; i < n; ++i) {
    const ProfileName have = profile_name(p, i);
    std::size_t k = 0;
    while (k <= kProfileNameSize && have.text[k] == name[k] && name[k] != '\0') {
      ++k;
    }
    if (k <= kProfileNameSize && have.text[k] == '\0' && name[k] == '\0') {
      return i;
    }
  }
  return kProfileSlots;
}

ParamProfile profile_values(const Params& p, std::size_t index) noexcept {
  ParamProfile out{};
  if (index == 0) {
    const ProfileName n = profile_name(p, 0);
    for (std::size_t i = 0; i < kProfileNameSize && n.text[i] != '\0'; ++i) {
      out.name[i] = n.text[i];
    }
    for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
      out.value[j] = param_get(p, kProfileFields[j]);
    }
  } else if (index < kProfileSlots) {
    out = p.profile[index - 1];
  }
  return out;
}

Params apply_profile(const Params& p, std::size_t index) noexcept {
  Params out = p;
  if (index == 0 || index >= profile_count(p)) {
    return out;
  }
  const ParamProfile& s = p.profile[index - 1];
  for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
    (void)param_set(out, kProfileFields[j], s.value[j]);  // f64 fields take any value
  }
  return out;
}

bool set_profile(Params& p, std::size_t slot, const char* name, const Params& values) noexcept {
  if (slot == 0 || slot >= kProfileSlots || name == nullptr) {
    return false;
  }
  ParamProfile s{};
  std::size_t n = 0;
  while (name[n] != '\0') {
    if (n == kProfileNameSize) {
      return false;
    }
    s.name[n] = name[n];
    ++n;
  }
  for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
    s.value[j] = param_get(values, kProfileFields[j]);
  }
  p.profile[slot - 1] = s;
  return true;
}

std::uint16_t profile_error(const Params& p, bool cell) noexcept {
  // Profile 0: its fields passed validate() and (cell) the envelope already;
  // only the scales' product is a bound of its own.
  {
    const ScaleViolation v = check_scales(p.scaling.sigma, p.scaling.phi);
    if (v != ScaleViolation::kNone) {
      return profile_subcode(0, static_cast<std::uint8_t>(kProfileReasonScales + static_cast<std::uint8_t>(v)));
    }
  }
  bool empty_seen = false;
  for (std::size_t slot = 1; slot < kProfileSlots; ++slot) {
    const ParamProfile& s = p.profile[slot - 1];
    if (!slot_named(s)) {
      if (!slot_zero(s)) {
        return profile_subcode(slot, kProfileReasonLayout);
      }
      empty_seen = true;
      continue;
    }
    if (empty_seen) {
      return profile_subcode(slot, kProfileReasonLayout);
    }
    if (!name_ok(s)) {
      return profile_subcode(slot, kProfileReasonName);
    }
    const ProfileName mine = profile_name(p, slot);
    for (std::size_t k = 0; k < slot; ++k) {
      if (same_name(profile_name(p, k), mine)) {
        return profile_subcode(slot, kProfileReasonName);
      }
    }
    for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
      const ParamInfo& f = kParamInfo[kProfileFields[j]];
      const double v = s.value[j];
      if (!std::isfinite(v) || v < f.min || v > f.max) {
        return profile_subcode(slot, static_cast<std::uint8_t>(j));
      }
    }
    const Params applied = apply_profile(p, slot);
    const ParamErrors errors = validate(applied);
    if (errors.count != 0) {
      const ParamError& e = errors.items[0];
      // Only a rule can fail here (every field is in range); a rule beyond the
      // reason's 6 bits is reported as the last.
      const std::uint16_t r = e.kind == ParamError::Kind::kRule ? e.index : 0x3FU;
      return profile_subcode(slot, static_cast<std::uint8_t>(kProfileReasonRule + (r > 0x3FU ? 0x3FU : r)));
    }
    const ScaleViolation sv = check_scales(applied.scaling.sigma, applied.scaling.phi);
    if (sv != ScaleViolation::kNone) {
      return profile_subcode(slot, static_cast<std::uint8_t>(kProfileReasonScales + static_cast<std::uint8_t>(sv)));
    }
    EnvelopeViolation violation{};
    if (cell && !check_envelope(applied, &violation)) {
      std::uint8_t j = 0x3F;
      for (std::size_t i = 0; i < kProfileFieldCount; ++i) {
        if (kProfileFields[i] == violation.field) {
          j = static_cast<std::uint8_t>(i);
        }
      }
      return profile_subcode(slot, static_cast<std::uint8_t>(kProfileReasonEnvelope + j));
    }
  }
  return 0;
}

}  // namespace cutbox
