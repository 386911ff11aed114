#include "law_csv.h"

#include <charconv>
#include <cstring>
#include <system_error>

namespace cutbox::law_csv {
namespace {

std::string_view strip_cr(std::string_view s) {
  if (!s.empty() && s.back() == '\r') {
    s.remove_suffix(1);
  }
  return s;
}

}  // namespace

bool LineReader::next(std::string_view& line) {
  for (;;) {
    const char* begin = buf_.data() + pos_;
    const void* nl = std::memchr(begin, '\n', end_ - pos_);
    if (nl != nullptr) {
      const std::size_t len = static_cast<std::size_t>(static_cast<const char*>(nl) - begin);
      pos_ += len + 1;
      line = strip_cr(std::string_view(begin, len));
      return true;
    }
    if (eof_) {
      if (pos_ == end_) {
        return false;
      }
      line = strip_cr(std::string_view(begin, end_ - pos_));
      pos_ = end_;
      return true;
    }
    fill();
  }
}

void LineReader::fill() {
  // Keep the partial line at the front; grow only when it fills the buffer.
  if (pos_ > 0) {
    std::memmove(buf_.data(), buf_.data() + pos_, end_ - pos_);
    end_ -= pos_;
    pos_ = 0;
  }
  if (end_ == buf_.size()) {
    buf_.resize(buf_.size() * 2);
  }
  const std::size_t n = std::fread(buf_.data() + end_, 1, buf_.size() - end_, file_);
  end_ += n;
  if (n == 0) {
    eof_ = true;
    error_ = std::ferror(file_) != 0;
  }
}

void OutputBuffer::text(const char* s) {
  const std::size_t n = std::strlen(s);
  reserve(n);
  std::memcpy(buf_.data() + used_, s, n);
  used_ += n;
}

void OutputBuffer::number(double v, char sep) {
  reserve(kMaxNumber);
  char* begin = buf_.data() + used_;
  const std::to_chars_result r = std::to_chars(begin, buf_.data() + buf_.size() - 1, v, std::chars_format::general, 17);
  *r.ptr = sep;
  used_ += static_cast<std::size_t>(r.ptr - begin) + 1;
}

bool OutputBuffer::flush() {
  if (used_ > 0 && std::fwrite(buf_.data(), 1, used_, file_) != used_) {
    error_ = true;
  }
  used_ = 0;
  return !error_;
}

void OutputBuffer::reserve(std::size_t n) {
  if (buf_.size() - used_ < n + 1) {
    flush();
    if (buf_.size() < n + 1) {
      buf_.resize(n + 1);
    }
  }
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) {
    s.remove_prefix(1);
  }
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) {
    s.remove_suffix(1);
  }
  return s;
}

std::string shown(std::string_view s) { return s.size() <= 40 ? std::string(s) : std::string(s.substr(0, 37)) + "..."; }

NumberStatus parse_number(std::string_view s, double& out) {
  if (s.size() >= 2 && s[0] == '+' && s[1] != '-' && s[1] != '+') {
    s.remove_prefix(1);
  }
  if (s.empty()) {
    return NumberStatus::kNotNumber;
  }
  const char* end = s.data() + s.size();
  const std::from_chars_result r = std::from_chars(s.data(), end, out);
  if (r.ec == std::errc::result_out_of_range && r.ptr == end) {
    return NumberStatus::kOutOfRange;
  }
  if (r.ec != std::errc() || r.ptr != end) {
    return NumberStatus::kNotNumber;
  }
  return NumberStatus::kOk;
}

bool parse_header(std::string_view line, std::vector<std::size_t>& slot_of_field) {
  if (line.size() >= 3 && line.substr(0, 3) == "\xEF\xBB\xBF") {
    line.remove_prefix(3);  // UTF-8 byte order mark
  }
  bool ok = true;
  std::array<bool, kInputCount> seen{};
  std::size_t field = 0;
  for (;;) {
    const std::size_t comma = line.find(',');
    const std::string_view name = trim(line.substr(0, comma));
    ++field;
    std::size_t slot = kInputCount;
    for (std::size_t i = 0; i < kInputCount; ++i) {
      if (kInputColumns[i] == name) {
        slot = i;
      }
    }
    if (name.empty()) {
      std::fprintf(stderr, "%s: line 1: header field %zu is empty\n", kProg, field);
      ok = false;
    } else if (slot == kInputCount) {
      std::fprintf(stderr, "%s: line 1, column %s: unknown column (extra columns are not allowed)\n", kProg,
                   shown(name).c_str());
      ok = false;
    } else if (seen[slot]) {
      std::fprintf(stderr, "%s: line 1, column %s: column appears twice\n", kProg, shown(name).c_str());
      ok = false;
    } else {
      seen[slot] = true;
    }
    slot_of_field.push_back(slot);
    if (comma == std::string_view::npos) {
      break;
    }
    line.remove_prefix(comma + 1);
  }
  for (std::size_t i = 0; i < kInputCount; ++i) {
    if (!seen[i]) {
      std::fprintf(stderr, "%s: line 1, column %.*s: missing column\n", kProg,
                   static_cast<int>(kInputColumns[i].size()), kInputColumns[i].data());
      ok = false;
    }
  }
  return ok;
}

}  // namespace cutbox::law_csv
