// The text of a trial's logs (host_tools/study/candump.h): the candump line
// writer against the printf format it replaced, and to_chars_printf against
// std::to_chars (what trial.csv has been written with), character for
// character, over random frames and values (fixed seeds) and the edge cases
// of both (ties of the decimal rounding, powers of ten, zeros, NaN, the ends
// of the double range).
#include <gtest/gtest.h>

#include <array>
#include <cfloat>
#include <charconv>
#include <cinttypes>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "study/candump.h"

namespace cutbox::study {
namespace {

std::string printf_line(const proto::CanFrame& f) {
  std::string s;
  std::array<char, 64> head{};
  std::snprintf(head.data(), head.size(), "(%010" PRIu64 ".%06" PRIu64 ") vcan%u %03X", f.timestamp_us / 1000000U,
                f.timestamp_us % 1000000U, static_cast<unsigned>(f.iface), static_cast<unsigned>(f.id & 0x7FFU));
  s += head.data();
  if (f.fd) {
    s += f.brs ? "##1" : "##0";
  } else {
    s += "#";
  }
  for (std::size_t i = 0; i < f.len && i < 64; ++i) {
    std::array<char, 3> b{};
    std::snprintf(b.data(), b.size(), "%02X", static_cast<unsigned>(f.data[i]));
    s += b.data();
  }
  s += "\n";
  return s;
}

TEST(CandumpLine, MatchesPrintfOnRandomFrames) {
  std::mt19937_64 rng(14);
  const std::array<std::uint8_t, 15> lens = {0, 1, 2, 3, 7, 8, 12, 16, 20, 24, 32, 48, 64, 17, 33};
  const std::array<std::uint64_t, 6> stamps = {0U, 1U, 999999U, 1000000U, 9999999999999999ULL, 123456789012345678ULL};
  for (int n = 0; n < 20000; ++n) {
    proto::CanFrame f;
    f.id = static_cast<std::uint32_t>(rng());
    f.fd = (rng() & 1U) != 0;
    f.brs = (rng() & 2U) != 0;
    f.iface = static_cast<std::uint8_t>(n % 7 == 0 ? rng() : rng() % 3U);
    f.len = f.fd ? lens[rng() % lens.size()] : static_cast<std::uint8_t>(rng() % 9U);
    f.timestamp_us = n < static_cast<int>(stamps.size()) ? stamps[static_cast<std::size_t>(n)] : rng() >> (rng() % 64U);
    for (auto& b : f.data) {
      b = static_cast<std::uint8_t>(rng());
    }
    std::string got = "prefix|";
    append_candump_line(&got, f);
    ASSERT_EQ(got, "prefix|" + printf_line(f)) << "frame " << n;
    proto::CanFrame back;
    std::string why;
    if (f.timestamp_us / 1000000U < 1000000000000ULL && (f.fd || f.len <= 8) &&
        (f.len <= 8 || f.len == 12 || f.len == 16 || f.len == 20 || f.len == 24 || f.len % 16 == 0)) {
      ASSERT_TRUE(parse_candump_line(got.substr(7), &back, &why)) << why << ": " << got;
      EXPECT_EQ(back.len, f.len);
      EXPECT_EQ(0, std::memcmp(back.data.data(), f.data.data(), f.len));
    }
  }
}

std::string std_text(double v, std::chars_format fmt, int precision) {
  std::array<char, 400> b{};
  const std::to_chars_result r = std::to_chars(b.data(), b.data() + b.size(), v, fmt, precision);
  EXPECT_EQ(r.ec, std::errc{});
  return std::string(b.data(), r.ptr);
}

std::string our_text(double v, std::chars_format fmt, int precision) {
  std::array<char, 400> b{};
  const std::to_chars_result r = to_chars_printf(b.data(), b.data() + b.size(), v, fmt, precision);
  EXPECT_EQ(r.ec, std::errc{});
  return std::string(b.data(), r.ptr);
}

void expect_same(double v, int* checked) {
  // The trial's formats first (%.6f, %.9g, %.6g), then every other precision.
  static constexpr std::array<int, 3> kMain = {6, 9, 6};
  for (std::size_t i = 0; i < kMain.size(); ++i) {
    const std::chars_format fmt = i == 0 ? std::chars_format::fixed : std::chars_format::general;
    ASSERT_EQ(our_text(v, fmt, kMain[i]), std_text(v, fmt, kMain[i])) << std::hexfloat << v;
  }
  *checked += 1;
}

void expect_same_all_precisions(double v) {
  for (int p = 0; p <= 18; ++p) {
    ASSERT_EQ(our_text(v, std::chars_format::general, p), std_text(v, std::chars_format::general, p))
        << std::hexfloat << v << " %." << p << "g";
    ASSERT_EQ(our_text(v, std::chars_format::fixed, p), std_text(v, std::chars_format::fixed, p))
        << std::hexfloat << v << " %." << p << "f";
  }
}

TEST(ToCharsPrintf, EdgeCases) {
  std::vector<double> v = {0.0,
                           -0.0,
                           1.0,
                           -1.0,
                           0.5,
                           1.5,
                           2.5,
                           0.125,
                           0.375,
                           1e-5,
                           1e-4,
                           9.9999995e-5,
                           0.00099999995,
                           999999.5,
                           99999.95,
                           123456789.0,
                           999999999.5,
                           1e9,
                           1e17,
                           1e22,
                           1e23,
                           DBL_MAX,
                           -DBL_MAX,
                           DBL_MIN,
                           DBL_TRUE_MIN,
                           5e-324,
                           std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity(),
                           std::numeric_limits<double>::quiet_NaN(),
                           0.1,
                           0.2,
                           0.3,
                           1.0 / 3.0,
                           2.0 / 3.0,
                           120.000001,
                           24.0965,
                           0.0005,
                           -0.0005};
  for (int k = -30; k <= 30; ++k) {
    const double p = std::pow(10.0, k);
    v.push_back(p);
    v.push_back(std::nextafter(p, 0.0));
    v.push_back(std::nextafter(p, 1e300));
    v.push_back(-p);
  }
  for (const double x : v) {
    expect_same_all_precisions(x);
  }
}

TEST(ToCharsPrintf, DecimalTies) {
  // Binary fractions m / 2^q are exact ties of the decimal rounding at some
  // precision: half to even on the exact value.
  std::mt19937_64 rng(5);
  for (int n = 0; n < 2000; ++n) {
    const double m = static_cast<double>(rng() % 2000001U) - 1000000.0;
    const double x = std::ldexp(m, -static_cast<int>(rng() % 30U));
    expect_same_all_precisions(x);
  }
  // Decimal halves (n + 1/2) 10^-k and their neighbours.
  for (int n = 0; n < 2000; ++n) {
    const int k = static_cast<int>(rng() % 20U);
    const double x = (static_cast<double>(rng() % 100000000U) + 0.5) / std::pow(10.0, k);
    for (const double y : {x, std::nextafter(x, 0.0), std::nextafter(x, 1e300)}) {
      expect_same_all_precisions(y);
    }
  }
}

TEST(ToCharsPrintf, RandomValues) {
  std::mt19937_64 rng(2026);
  int checked = 0;
  // Log-uniform over the range a trial writes (and beyond), both signs.
  std::uniform_real_distribution<double> exp10(-20.0, 20.0);
  for (int n = 0; n < 150000; ++n) {
    double x = std::pow(10.0, exp10(rng));
    if ((rng() & 1U) != 0) {
      x = -x;
    }
    expect_same(x, &checked);
    if (n % 20 == 0) {
      expect_same_all_precisions(x);
    }
  }
  // Any bit pattern.
  for (int n = 0; n < 50000; ++n) {
    const std::uint64_t bits = rng();
    double x = 0.0;
    std::memcpy(&x, &bits, sizeof x);
    expect_same(x, &checked);
  }
  EXPECT_EQ(checked, 200000);
}

TEST(ToCharsPrintf, ShortBufferFallsBack) {
  std::array<char, 8> b{};
  const std::to_chars_result r =
      to_chars_printf(b.data(), b.data() + b.size(), 0.123456789, std::chars_format::general, 9);
  const std::to_chars_result s =
      std::to_chars(b.data(), b.data() + b.size(), 0.123456789, std::chars_format::general, 9);
  EXPECT_EQ(r.ec, s.ec);
  EXPECT_EQ(r.ec, std::errc::value_too_large);
}

}  // namespace
}  // namespace cutbox::study
