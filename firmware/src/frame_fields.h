// Signal values <-> bytes, one rule for the generic codec (protocol.cc: any
// signal, from the message table at run time) and the typed codecs
// (node_codec.cc: one named signal, its position and scale resolved at compile
// time from frame_tables.h, so a field costs a few instructions and its layout
// is still written once). Internal to the firmware library.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>

#include "cutbox/protocol.h"

#if defined(__GNUC__)
#define CUTBOX_ALWAYS_INLINE __attribute__((always_inline)) inline
#else
#define CUTBOX_ALWAYS_INLINE inline
#endif

namespace cutbox::proto::fields {

/// Frames are little-endian (Intel): on such a host a whole-byte field is one
/// load or store of the integer's low bytes.
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
inline constexpr bool kLittleEndianHost = true;
#else
inline constexpr bool kLittleEndianHost = false;
#endif

constexpr std::uint64_t low_mask(unsigned length) noexcept {
  return length >= 64U ? ~std::uint64_t{0} : ((std::uint64_t{1} << length) - 1U);
}

/// The most negative value of a `length`-bit two's complement signal
/// (-2^(length-1); no signed overflow at 64 bits).
constexpr std::int64_t lowest_of(unsigned length) noexcept {
  return static_cast<std::int64_t>(~std::uint64_t{0} << (length - 1U));
}

/// std::round(y) for |y| < 2^63 without a library call: y's integer part is
/// exact in int64 and y minus it is exact in double.
CUTBOX_ALWAYS_INLINE std::int64_t round_half_away(double y) noexcept {
  const auto i = static_cast<std::int64_t>(y);  // toward zero
  const double frac = y - static_cast<double>(i);
  return frac >= 0.5 ? i + 1 : (frac <= -0.5 ? i - 1 : i);
}

/// Physical -> raw (protocol.h to_raw): rounded, saturated to the raw range
/// (the NA raw value excluded); NaN -> NA when the signal has one, else 0.
/// `s.length` is 1..64.
CUTBOX_ALWAYS_INLINE std::uint64_t raw_of(const SignalDef& s, double physical) noexcept {
  if (s.is_signed) {
    const std::int64_t lo = lowest_of(s.length);
    const std::int64_t hi = static_cast<std::int64_t>((std::uint64_t{1} << (s.length - 1U)) - 1U);
    const std::int64_t lo_valid = s.has_na ? lo + 1 : lo;
    std::int64_t r = 0;
    if (std::isnan(physical)) {
      r = s.has_na ? lo : 0;
    } else {
      const double y = (physical - s.offset) / s.scale;
      // round(y) <= lo_valid exactly when y <= lo_valid, and likewise at hi:
      // saturate first, then round what is in range (half away from zero).
      r = y <= static_cast<double>(lo_valid) ? lo_valid : (y >= static_cast<double>(hi) ? hi : round_half_away(y));
    }
    return static_cast<std::uint64_t>(r) & low_mask(s.length);
  }
  const std::uint64_t hi = low_mask(s.length);
  if (std::isnan(physical)) {
    return 0;
  }
  const double y = (physical - s.offset) / s.scale;
  if (y < 0.5) {
    return 0;  // round(y) <= 0
  }
  if (y >= static_cast<double>(hi)) {
    return hi;
  }
  // From 2^52 on every double is an integer (and may not fit an int64).
  return y >= 4503599627370496.0 ? static_cast<std::uint64_t>(y) : static_cast<std::uint64_t>(round_half_away(y));
}

/// Raw -> physical (protocol.h to_physical); the NA raw value -> NaN.
CUTBOX_ALWAYS_INLINE double physical_of(const SignalDef& s, std::uint64_t raw) noexcept {
  if (s.is_signed) {
    const std::uint64_t sign = std::uint64_t{1} << (s.length - 1U);
    const std::int64_t v =
        (raw & sign) != 0 ? static_cast<std::int64_t>(raw | ~low_mask(s.length)) : static_cast<std::int64_t>(raw);
    if (s.has_na && v == lowest_of(s.length)) {
      return std::numeric_limits<double>::quiet_NaN();
    }
    return static_cast<double>(v) * s.scale + s.offset;
  }
  return static_cast<double>(raw) * s.scale + s.offset;
}

// ------------------------------------------------------------------ typed fields
// T is a signal table of frame_tables.h, I the signal's index in it (sig::).
// Whole-byte fields are written a byte at a time; the others lie within one
// byte (checked at compile time).

template <const auto& T, std::size_t I>
CUTBOX_ALWAYS_INLINE void put(std::uint8_t* d, std::uint64_t raw) noexcept {
  constexpr SignalDef s = T[I];
  constexpr unsigned first = s.start_bit / 8U;
  constexpr unsigned off = s.start_bit % 8U;
  static_assert(s.length >= 1U && s.length <= 64U, "a signal of the table");
  if constexpr (off == 0U && s.length % 8U == 0U) {
    if constexpr (kLittleEndianHost) {
      std::memcpy(d + first, &raw, s.length / 8U);  // one store
    } else {
      for (unsigned k = 0; k < s.length / 8U; ++k) {
        d[first + k] = static_cast<std::uint8_t>(raw >> (8U * k));
      }
    }
  } else {
    static_assert(off + s.length <= 8U, "a field of less than whole bytes lies within one byte");
    constexpr auto mask = static_cast<unsigned>(low_mask(s.length) << off);
    d[first] = static_cast<std::uint8_t>((d[first] & ~mask) | ((static_cast<unsigned>(raw) << off) & mask));
  }
}

template <const auto& T, std::size_t I>
CUTBOX_ALWAYS_INLINE std::uint64_t get(const std::uint8_t* d) noexcept {
  constexpr SignalDef s = T[I];
  constexpr unsigned first = s.start_bit / 8U;
  constexpr unsigned off = s.start_bit % 8U;
  static_assert(s.length >= 1U && s.length <= 64U, "a signal of the table");
  if constexpr (off == 0U && s.length % 8U == 0U) {
    std::uint64_t raw = 0;
    if constexpr (kLittleEndianHost) {
      std::memcpy(&raw, d + first, s.length / 8U);  // one load
    } else {
      for (unsigned k = 0; k < s.length / 8U; ++k) {
        raw |= static_cast<std::uint64_t>(d[first + k]) << (8U * k);
      }
    }
    return raw;
  } else {
    static_assert(off + s.length <= 8U, "a field of less than whole bytes lies within one byte");
    return (static_cast<unsigned>(d[first]) >> off) & low_mask(s.length);
  }
}

/// An unsigned integer field, saturated to its largest raw value (as to_raw does).
template <const auto& T, std::size_t I>
CUTBOX_ALWAYS_INLINE void put_uint(std::uint8_t* d, std::uint64_t v) noexcept {
  constexpr SignalDef s = T[I];
  static_assert(!s.is_signed && s.scale == 1.0 && s.offset == 0.0, "an integer field");
  constexpr std::uint64_t hi = low_mask(s.length);
  put<T, I>(d, v > hi ? hi : v);
}

template <const auto& T, std::size_t I>
CUTBOX_ALWAYS_INLINE void put_bool(std::uint8_t* d, bool v) noexcept {
  static_assert(T[I].length == 1U, "a one-bit field");
  put<T, I>(d, v ? 1U : 0U);
}

/// A physical value (scaled, rounded, saturated; NaN as NA).
template <const auto& T, std::size_t I>
CUTBOX_ALWAYS_INLINE void put_value(std::uint8_t* d, double x) noexcept {
  constexpr SignalDef s = T[I];
  put<T, I>(d, raw_of(s, x));
}

template <const auto& T, std::size_t I>
CUTBOX_ALWAYS_INLINE double get_value(const std::uint8_t* d) noexcept {
  constexpr SignalDef s = T[I];
  return physical_of(s, get<T, I>(d));
}

/// An enumeration field: values above `max_value` decode to the enumeration's 0.
template <const auto& T, std::size_t I, typename E>
CUTBOX_ALWAYS_INLINE E get_enum(const std::uint8_t* d, E max_value) noexcept {
  const std::uint64_t raw = get<T, I>(d);
  return raw > static_cast<std::uint64_t>(max_value) ? static_cast<E>(0) : static_cast<E>(raw);
}

}  // namespace cutbox::proto::fields
