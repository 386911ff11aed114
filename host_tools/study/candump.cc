#include "study/candump.h"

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
  char head[64];
  const unsigned long long sec = f.timestamp_us / 1000000ULL;
  const unsigned long long usec = f.timestamp_us % 1000000ULL;
  const int n = std::snprintf(head, sizeof head, "(%010llu.%06llu) vcan%u %03X", sec, usec,
                              static_cast<unsigned>(f.iface), static_cast<unsigned>(f.id & 0x7FFU));
  out->append(head, n > 0 ? static_cast<std::size_t>(n) : 0U);
  const std::size_t len = f.len <= 64 ? f.len : 64;
  if (f.fd) {
    out->append("##");
    out->push_back(kHex[f.brs ? 1 : 0]);
  } else {
    out->push_back('#');
  }
  for (std::size_t i = 0; i < len; ++i) {
    out->push_back(kHex[f.data[i] >> 4U]);
    out->push_back(kHex[f.data[i] & 0xFU]);
  }
  out->push_back('\n');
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
