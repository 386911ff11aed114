#include "study/candump.h"

#include <array>
#include <cctype>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>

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

}  // namespace

void append_candump_line(std::string* out, const proto::CanFrame& f) {
  // "(%010llu.%06llu) vcan%u %03X##<brs><hex>\n", written digit by digit
  // into one buffer and appended once: this runs for every frame of a trial,
  // and snprintf and a push_back per character were most of its cost.
  constexpr std::size_t kHead = 40;  // the timestamp, the interface and the ID, right-aligned
  std::array<char, kHead + 3 + std::size_t{2} * 64 + 1> line{};
  char* p = line.data() + kHead;  // the head is filled backwards from here
  const auto put_dec = [&p](std::uint64_t v, int min_digits) {
    int n = 0;
    do {
      *--p = static_cast<char>('0' + v % 10U);
      v /= 10U;
      ++n;
    } while (v != 0 || n < min_digits);
  };
  const unsigned id = f.id & 0x7FFU;
  for (unsigned k = 0; k < 3; ++k) {
    *--p = kHex[(id >> (4U * k)) & 0xFU];
  }
  *--p = ' ';
  put_dec(f.iface, 1);
  for (const char c : {'n', 'a', 'c', 'v', ' ', ')'}) {
    *--p = c;
  }
  put_dec(f.timestamp_us % 1000000ULL, 6);
  *--p = '.';
  put_dec(f.timestamp_us / 1000000ULL, 10);
  *--p = '(';
  char* q = line.data() + kHead;  // the rest forwards
  if (f.fd) {
    *q++ = '#';
    *q++ = '#';
    *q++ = kHex[f.brs ? 1 : 0];
  } else {
    *q++ = '#';
  }
  const std::size_t len = f.len <= 64 ? f.len : 64;
  for (std::size_t i = 0; i < len; ++i) {
    *q++ = kHex[f.data[i] >> 4U];
    *q++ = kHex[f.data[i] & 0xFU];
  }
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

}  // namespace cutbox::study
