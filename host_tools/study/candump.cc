#include "study/candump.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <tuple>

namespace cutbox::study {
namespace {

constexpr char kHex[] = "0123456789ABCDEF";

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

bool valid_fd_len(std::size_t n) {
  return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64;
}

/// "00" .. "99".
constexpr std::array<char, 200> kDigitPairs = [] {
  std::array<char, 200> t{};
  for (std::size_t i = 0; i < 100; ++i) {
    t[2 * i] = static_cast<char>('0' + i / 10);
    t[2 * i + 1] = static_cast<char>('0' + i % 10);
  }
  return t;
}();

/// Writes v in decimal, at least min_digits (zero-padded), ending just before
/// p; returns the first character written.
char* put_dec_back(char* p, std::uint64_t v, int min_digits) noexcept {
  int n = 0;
  while (v >= 100U) {
    const std::size_t k = 2U * static_cast<std::size_t>(v % 100U);
    v /= 100U;
    p -= 2;
    p[0] = kDigitPairs[k];
    p[1] = kDigitPairs[k + 1];
    n += 2;
  }
  if (v >= 10U) {
    const std::size_t k = 2U * static_cast<std::size_t>(v);
    p -= 2;
    p[0] = kDigitPairs[k];
    p[1] = kDigitPairs[k + 1];
    n += 2;
  } else {
    *--p = static_cast<char>('0' + v);
    ++n;
  }
  for (; n < min_digits; ++n) {
    *--p = '0';
  }
  return p;
}

/// "00" .. "FF".
constexpr std::array<char, 512> kHexPairs = [] {
  std::array<char, 512> t{};
  for (std::size_t i = 0; i < 256; ++i) {
    t[2 * i] = kHex[i >> 4U];
    t[2 * i + 1] = kHex[i & 0xFU];
  }
  return t;
}();

/// Writes data[0..len) as upper-case hex pairs from q; returns the end.
char* put_hex(char* q, const std::uint8_t* data, std::size_t len) noexcept {
  for (std::size_t i = 0; i < len; ++i) {
    std::memcpy(q + 2 * i, &kHexPairs[std::size_t{2} * data[i]], 2);
  }
  return q + 2 * len;
}

}  // namespace

void append_candump_line(std::string* out, const proto::CanFrame& f) {
  // "(%010llu.%06llu) vcan%u %03X##<brs><hex>\n", written into one buffer and
  // appended once: this runs for every frame of a trial (about 4 a cycle,
  // most of them 32 or 64 data bytes), so the digits and the hex go two
  // characters at a time.
  constexpr std::size_t kHead = 40;  // the timestamp, the interface and the ID, right-aligned
  constexpr std::size_t kData = std::tuple_size<decltype(f.data)>::value;
  std::array<char, kHead + 3 + 2 * kData + 1> line;  // written before it is read
  char* p = line.data() + kHead;                     // the head is filled backwards from here
  const unsigned id = f.id & 0x7FFU;
  p -= 3;
  p[0] = kHex[(id >> 8U) & 0xFU];
  p[1] = kHex[(id >> 4U) & 0xFU];
  p[2] = kHex[id & 0xFU];
  *--p = ' ';
  p = put_dec_back(p, f.iface, 1);
  p -= 6;
  std::copy_n(") vcan", 6, p);
  p = put_dec_back(p, f.timestamp_us % 1000000ULL, 6);
  *--p = '.';
  p = put_dec_back(p, f.timestamp_us / 1000000ULL, 10);
  *--p = '(';
  char* q = line.data() + kHead;  // the rest forwards
  if (f.fd) {
    *q++ = '#';
    *q++ = '#';
    *q++ = kHex[f.brs ? 1 : 0];
  } else {
    *q++ = '#';
  }
  const std::size_t len = f.len <= kData ? f.len : kData;
  q = put_hex(q, f.data.data(), len);
  *q++ = '\n';
  out->append(p, static_cast<std::size_t>(q - p));
}

bool parse_candump_line(const std::string& line, proto::CanFrame* f, std::string* why) {
  why->clear();
  std::size_t i = 0;
  while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
  if (i >= line.size() || line[i] == '#' || line[i] == '\r' || line[i] == '\n') {
    return false;  // blank or comment: not a frame, not malformed
  }
  auto fail = [why](const char* w) {
    *why = w;
    return false;
  };
  if (line[i] != '(') return fail("no timestamp");
  ++i;
  std::uint64_t sec = 0;
  std::size_t digits = 0;
  while (i < line.size() && std::isdigit(static_cast<unsigned char>(line[i])) != 0) {
    if (digits >= 12) return fail("timestamp too long");
    sec = sec * 10U + static_cast<std::uint64_t>(line[i] - '0');
    ++i;
    ++digits;
  }
  if (digits == 0 || i >= line.size() || line[i] != '.') return fail("bad timestamp");
  ++i;
  std::uint64_t usec = 0;
  digits = 0;
  while (i < line.size() && std::isdigit(static_cast<unsigned char>(line[i])) != 0) {
    if (digits >= 6) return fail("timestamp fraction longer than 6 digits");
    usec = usec * 10U + static_cast<std::uint64_t>(line[i] - '0');
    ++i;
    ++digits;
  }
  if (digits != 6 || i >= line.size() || line[i] != ')') return fail("bad timestamp");
  ++i;
  if (i >= line.size() || line[i] != ' ') return fail("no interface");
  ++i;
  const std::size_t name_start = i;
  while (i < line.size() && line[i] != ' ') ++i;
  const std::string name = line.substr(name_start, i - name_start);
  std::size_t p = 0;
  if (name.rfind("vcan", 0) == 0) {
    p = 4;
  } else if (name.rfind("can", 0) == 0) {
    p = 3;
  } else {
    return fail("interface is not vcanN or canN");
  }
  if (p >= name.size() || name.size() - p > 3) return fail("interface is not vcanN or canN");
  unsigned bus = 0;
  for (std::size_t k = p; k < name.size(); ++k) {
    if (std::isdigit(static_cast<unsigned char>(name[k])) == 0) return fail("interface is not vcanN or canN");
    bus = bus * 10U + static_cast<unsigned>(name[k] - '0');
  }
  if (bus > 255) return fail("interface number above 255");
  if (i >= line.size() || line[i] != ' ') return fail("no frame");
  ++i;
  const std::size_t id_start = i;
  std::uint32_t id = 0;
  while (i < line.size() && hex_value(line[i]) >= 0) {
    id = (id << 4U) | static_cast<std::uint32_t>(hex_value(line[i]));
    ++i;
  }
  if (i - id_start != 3) return fail("not an 11-bit ID of 3 hex digits");
  if (i >= line.size() || line[i] != '#') return fail("no '#'");
  ++i;
  proto::CanFrame out;
  out.id = id;
  out.iface = static_cast<std::uint8_t>(bus);
  out.timestamp_us = sec * 1000000ULL + usec;
  if (i < line.size() && line[i] == '#') {
    ++i;
    if (i >= line.size() || hex_value(line[i]) < 0) return fail("no FD flags");
    const int flags = hex_value(line[i]);
    ++i;
    out.fd = true;
    out.brs = (flags & 1) != 0;
  } else {
    out.fd = false;
    out.brs = false;
    if (i < line.size() && (line[i] == 'R' || line[i] == 'r')) return fail("remote frame");
  }
  std::size_t n = 0;
  while (i + 1 < line.size() && hex_value(line[i]) >= 0 && hex_value(line[i + 1]) >= 0) {
    if (n >= 64) return fail("more than 64 data bytes");
    out.data[n++] = static_cast<std::uint8_t>((hex_value(line[i]) << 4) | hex_value(line[i + 1]));
    i += 2;
  }
  while (i < line.size() && (line[i] == '\r' || line[i] == '\n' || line[i] == ' ')) ++i;
  if (i != line.size()) return fail("trailing characters");
  if (out.fd ? !valid_fd_len(n) : n > 8) return fail("invalid data length");
  out.len = static_cast<std::uint8_t>(n);
  *f = out;
  return true;
}

namespace {

constexpr std::array<std::uint64_t, 20> kPow10 = [] {
  std::array<std::uint64_t, 20> t{};
  std::uint64_t v = 1;
  for (std::uint64_t& x : t) {
    x = v;
    v *= 10U;
  }
  return t;
}();

__extension__ typedef unsigned __int128 U128;  // NOLINT(modernize-use-using): __extension__ needs the typedef

/// 10^k as 128 bits, k <= 38.
U128 pow10_128(int k) noexcept {
  if (k < 20) {
    return kPow10[static_cast<std::size_t>(k)];
  }
  return static_cast<U128>(kPow10[19]) * kPow10[static_cast<std::size_t>(k - 19)];
}

/// round-half-even(m 2^e 10^k), m < 2^53, k >= 0; false when not representable
/// in this arithmetic (the product beyond 128 bits, the shift beyond 127) or
/// the result beyond 64 bits. *below: the exact value was not an integer.
bool scaled_round(std::uint64_t m, int e, int k, std::uint64_t* out, std::uint64_t* trunc) noexcept {
  if (k < 0 || k > 22) {
    return false;  // 10^22 < 2^75: m 10^k < 2^128
  }
  const U128 num = static_cast<U128>(m) * pow10_128(k);
  if (e >= 0) {
    if (e > 10 || (num >> (64 - e)) != 0) {
      return false;
    }
    *out = static_cast<std::uint64_t>(num << e);
    *trunc = *out;
    return true;
  }
  const int s = -e;
  if (s > 127) {
    return false;
  }
  const U128 q = num >> s;
  if ((q >> 64) != 0) {
    return false;
  }
  const U128 rem = num - (q << s);
  const U128 half = static_cast<U128>(1) << (s - 1);
  auto n = static_cast<std::uint64_t>(q);
  *trunc = n;
  if (rem > half || (rem == half && (n & 1U) != 0)) {
    ++n;
  }
  *out = n;
  return true;
}

/// Writes the n digits of v (zero-padded), v < 10^n, at p; returns p + n.
template <typename U>
char* put_digits_as(char* p, U v, int n) noexcept {
  char* end = p + n;
  char* q = end;
  while (q - p >= 2) {
    const auto k = static_cast<std::size_t>(2U * (v % 100U));
    v = static_cast<U>(v / 100U);
    q -= 2;
    q[0] = kDigitPairs[k];
    q[1] = kDigitPairs[k + 1];
  }
  if (q != p) {
    *--q = static_cast<char>('0' + v % 10U);
  }
  return end;
}

char* put_digits(char* p, std::uint64_t v, int n) noexcept {
  // 32-bit division by a constant is the cheaper multiply: a %.9g's digits fit.
  return v <= 0xFFFFFFFFU ? put_digits_as(p, static_cast<std::uint32_t>(v), n) : put_digits_as(p, v, n);
}

/// The fast path of to_chars_printf into buf (at least 64 characters); the
/// end, or nullptr for std::to_chars to do it.
char* printf_fast(char* buf, double v, bool fixed, int precision) noexcept {
  if (precision < 0 || precision > 17) {
    return nullptr;
  }
  std::uint64_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  const bool neg = (bits >> 63U) != 0;
  const auto biased = static_cast<int>((bits >> 52U) & 0x7FFU);
  const std::uint64_t frac = bits & ((std::uint64_t{1} << 52U) - 1U);
  char* p = buf;
  if (biased == 0x7FF || (biased == 0 && frac != 0)) {
    return nullptr;  // NaN, infinity, subnormal
  }
  if (neg) {
    *p++ = '-';
  }
  if (biased == 0) {  // zero: "0" (%g), "0.000" (%f)
    *p++ = '0';
    if (fixed && precision > 0) {
      *p++ = '.';
      std::memset(p, '0', static_cast<std::size_t>(precision));
      p += precision;
    }
    return p;
  }
  const std::uint64_t m = frac | (std::uint64_t{1} << 52U);
  const int e = biased - 1075;  // |v| = m 2^e
  if (fixed) {
    std::uint64_t n = 0;
    std::uint64_t t = 0;
    if (!scaled_round(m, e, precision, &n, &t)) {
      return nullptr;
    }
    const std::uint64_t unit = kPow10[static_cast<std::size_t>(precision)];
    const std::uint64_t ip = n / unit;
    int digits = 1;
    while (digits < 20 && ip >= kPow10[static_cast<std::size_t>(digits)]) {
      ++digits;
    }
    p = put_digits(p, ip, digits);
    if (precision > 0) {
      *p++ = '.';
      p = put_digits(p, n % unit, precision);
    }
    return p;
  }
  const int P = precision == 0 ? 1 : precision;
  // X = floor(log10 |v|), from the binary exponent (|v| in [2^E, 2^(E+1))),
  // then checked on the exact digits.
  const int E = e + 52;
  int X = (E >= 0 ? E * 78913 : E * 78913 - ((1 << 18) - 1)) / (1 << 18);  // floor(E log10 2)
  std::uint64_t n = 0;
  std::uint64_t t = 0;
  for (int tries = 0;; ++tries) {
    if (tries == 3 || !scaled_round(m, e, P - 1 - X, &n, &t)) {
      return nullptr;
    }
    if (t >= kPow10[static_cast<std::size_t>(P)]) {
      ++X;  // |v| >= 10^(X + 1)
    } else if (t < kPow10[static_cast<std::size_t>(P - 1)]) {
      --X;
    } else {
      break;
    }
  }
  if (n == kPow10[static_cast<std::size_t>(P)]) {  // rounded up to the next power of ten
    n = kPow10[static_cast<std::size_t>(P - 1)];
    ++X;
  }
  char digits[20];
  put_digits(digits, n, P);
  int keep = P;  // significant digits left once trailing zeros go
  while (keep > 1 && digits[keep - 1] == '0') {
    --keep;
  }
  if (X < P && X >= -4) {  // %f with P - 1 - X decimals, trailing zeros removed
    if (X >= 0) {
      std::memcpy(p, digits, static_cast<std::size_t>(X) + 1U);
      p += X + 1;
      if (keep > X + 1) {
        *p++ = '.';
        std::memcpy(p, digits + X + 1, static_cast<std::size_t>(keep) - static_cast<std::size_t>(X) - 1U);
        p += keep - X - 1;
      }
    } else {
      std::memcpy(p, "0.0000", 1U + static_cast<std::size_t>(-X));  // "0." and -X - 1 zeros (X >= -4)
      p += 1 - X;
      std::memcpy(p, digits, static_cast<std::size_t>(keep));
      p += keep;
    }
    return p;
  }
  // %e with P - 1 decimals, trailing zeros removed; exponent at least 2 digits.
  *p++ = digits[0];
  if (keep > 1) {
    *p++ = '.';
    std::memcpy(p, digits + 1, static_cast<std::size_t>(keep) - 1U);
    p += keep - 1;
  }
  *p++ = 'e';
  *p++ = X < 0 ? '-' : '+';
  const unsigned ax = static_cast<unsigned>(X < 0 ? -X : X);
  p = put_digits(p, ax, ax >= 100U ? 3 : 2);
  return p;
}

}  // namespace

std::to_chars_result to_chars_printf(char* first, char* last, double v, std::chars_format fmt, int precision) noexcept {
  if ((fmt == std::chars_format::fixed || fmt == std::chars_format::general) && last - first >= 64) {
    // The longest fast-path text: a sign, 17 digits, a point, 3 zeros (%g) or
    // 20 integer digits and 17 decimals (%f): under 64.
    char* end = printf_fast(first, v, fmt == std::chars_format::fixed, precision);
    if (end != nullptr) {
      return {end, std::errc{}};
    }
  }
  return std::to_chars(first, last, v, fmt, precision);
}

}  // namespace cutbox::study
