// candump -L lines for the in-process trial and replay (issue 5):
//   (0000000001.000000) vcan0 110##1<hex data>     CAN FD (flags nibble: 1 = BRS, 0 = no BRS)
//   (0000000001.000000) vcan0 123#DEADBEEF         classic CAN
// as cutbox-record writes them and host_tools/analysis reads them. Interface
// names: bus index i <-> "vcan<i>" (0 master bus, 1 slave bus, 2 trace),
// the names the vcan harness uses. Timestamps are the frame's timestamp_us.
// Host side (allocates).
#pragma once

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

}  // namespace cutbox::study
