// candump -L lines for the in-process trial and replay (docs/trial.md):
//   (0000000001.000000) vcan0 110##1<hex data>     CAN FD (flags nibble: 1 = BRS, 0 = no BRS)
//   (0000000001.000000) vcan0 123#DEADBEEF         classic CAN
// as cutbox-record writes them and host_tools/analysis reads them. Interface
// names: bus index i <-> "vcan<i>" (0 master bus, 1 slave bus, 2 trace),
// the names the vcan harness uses. Timestamps are the frame's timestamp_us.
// Host side (allocates).
#pragma once

#include <charconv>
#include <cstdint>
#include <string>

#include "cutbox/protocol.h"

namespace cutbox::study {

/// Appends one line (with '\n') for frame f stamped at f.timestamp_us.
void append_candump_line(std::string* out, const proto::CanFrame& f);

/// Parses one line; false (and *why set) for a malformed one. Blank lines and
/// '#' comments are not frames: false with *why empty. The interface name must
/// be vcan<N> or can<N> (N the bus index, 0..255); timestamp_us is taken from
/// the line (seconds x 1e6 + microseconds).
bool parse_candump_line(const std::string& line, proto::CanFrame* f, std::string* why);

/// std::to_chars(first, last, v, fmt, precision) for fmt fixed or general (the
/// text printf("%.*f") / printf("%.*g") gives, as trial.csv is written), the
/// same characters and the same result, several times cheaper: the decimal
/// digits come from the exact binary value in 128-bit integer arithmetic
/// (rounded half to even on the exact remainder) for |v| from about 1e-14 to
/// 10^precision, with precision up to 17; anything else (zero excepted: NaN,
/// infinities, subnormals, values outside that range, other formats, a buffer
/// that may be too short) goes to std::to_chars itself.
std::to_chars_result to_chars_printf(char* first, char* last, double v, std::chars_format fmt, int precision) noexcept;

}  // namespace cutbox::study
