// cutbox-record's interfaces: the raw CAN FD sockets it records from, the
// candump -L lines it writes, and the BOX_STATUS MAC check of --verify.
// Helpers of cutbox_record.cc. Host side: allocates, prints.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tools/tool_support.h"

namespace cutbox::tools::record {

/// The receive buffer asked for (SO_RCVBUFFORCE when permitted, else SO_RCVBUF).
constexpr int kRcvBufBytes = 8 << 20;

/// One recorded interface.
struct Iface {
  std::string name;
  int fd = -1;
  std::uint64_t frames = 0;
  std::uint64_t kernel_drops = 0;  // SO_RXQ_OVFL: cumulative count the kernel reports
  std::uint64_t read_errors = 0;
  int rcvbuf = 0;
  std::unique_ptr<StatusAuth> auth;         ///< --verify: its BOX_STATUS verifier
  std::uint64_t first_failure_us = 0;       ///< receive time of the first failed BOX_STATUS
  std::vector<StatusAuth::Frame> verified;  ///< scratch of StatusAuth::take
};

/// Opens and binds f->name (CAN FD frames, kernel receive times, drop counts,
/// a large receive buffer); false with *error naming the interface.
bool open_iface(Iface* f, std::string* error);

/// Reads everything queued on `f` (recvmmsg batches) into `out` as candump -L
/// lines; with f->auth, each intact BOX_STATUS goes through it.
void drain(Iface* f, std::string* out);

}  // namespace cutbox::tools::record
