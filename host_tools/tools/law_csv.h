// The CSV side of cutbox-law: a line reader that splits its input in place, the
// number and header parsing, and a buffered writer of "%.17g" numbers; helpers of
// cutbox_law.cc.
//
// Performance contract: input is read in large chunks and split in place; no
// allocation per row (the line buffer grows only for a line longer than it);
// numbers are parsed with std::from_chars and printed with std::to_chars.
#pragma once

#include <array>
#include <cstddef>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace cutbox::law_csv {

inline constexpr const char* kProg = "cutbox-law";

inline constexpr std::size_t kInputCount = 21;
inline constexpr std::array<std::string_view, kInputCount> kInputColumns = {
    "t",    "pm_x", "pm_y", "pm_z", "pm_a", "vm_x", "vm_y", "vm_z", "vm_a", "ps_x", "ps_y",
    "ps_z", "ps_a", "vs_x", "vs_y", "vs_z", "vs_a", "fe_x", "fe_y", "fe_z", "me_a"};
inline constexpr const char* kOutputHeader = "t,fm_x,fm_y,fm_z,mm_a,fs_x,fs_y,fs_z,ms_a\n";

/// Splits a stream into lines without copying: a line is valid until the next call.
/// The buffer grows only when a single line is longer than it.
class LineReader {
 public:
  explicit LineReader(std::FILE* f) : file_(f), buf_(kChunk) {}

  /// Next line without its '\n' and without one trailing '\r'. False at the end.
  bool next(std::string_view& line);
  bool read_error() const { return error_; }

 private:
  static constexpr std::size_t kChunk = std::size_t{1} << 20;
  void fill();

  std::FILE* file_;
  std::vector<char> buf_;
  std::size_t pos_ = 0;  // start of the unread data
  std::size_t end_ = 0;  // end of the valid data
  bool eof_ = false;
  bool error_ = false;
};

/// A buffered writer of text and numbers.
class OutputBuffer {
 public:
  explicit OutputBuffer(std::FILE* f) : file_(f), buf_(kSize) {}

  void text(const char* s);
  /// v as printf's "%.17g" would print it, followed by `sep`.
  void number(double v, char sep);
  /// Writes everything out. False on a write error.
  bool flush();
  bool finish() { return flush() && std::fflush(file_) == 0 && std::ferror(file_) == 0; }

 private:
  static constexpr std::size_t kSize = std::size_t{1} << 20;
  static constexpr std::size_t kMaxNumber = 40;  // "%.17g" is at most 24 characters
  void reserve(std::size_t n);

  std::FILE* file_;
  std::vector<char> buf_;
  std::size_t used_ = 0;
  bool error_ = false;
};

/// s without leading and trailing spaces and tabs.
std::string_view trim(std::string_view s);

/// Text of a field for a message: at most 40 characters.
std::string shown(std::string_view s);

enum class NumberStatus { kOk, kNotNumber, kOutOfRange };

/// Parses the whole of s (already trimmed) as a double: from_chars syntax plus an
/// optional leading '+'. nan/inf are numbers.
NumberStatus parse_number(std::string_view s, double& out);

/// Maps the header's field positions to input slots (index into kInputColumns).
/// Reports every problem of the header on stderr; false when there is one.
bool parse_header(std::string_view line, std::vector<std::size_t>& slot_of_field);

}  // namespace cutbox::law_csv
