// Host-side helpers shared by the daemon and the tools: one bounded file read
// and the hex text of codes. Start-up and tool paths only (they allocate).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace cutbox {

/// Reads path once, at most max_bytes + 1 bytes: a caller that accepts at most
/// max_bytes sees "too long" without reading on (the path may be a device such
/// as /dev/zero). False with "cannot open: <errno text>" or "cannot read:
/// <errno text>" in *error (a directory, an I/O error); the caller adds the path.
bool read_file_bytes(const std::string& path, std::size_t max_bytes, std::vector<std::uint8_t>* out,
                     std::string* error);

/// "0x%04X" and "0x%08X" of v (sub-codes, CRCs, hashes in messages).
std::string hex4(std::uint32_t v);
std::string hex8(std::uint32_t v);

}  // namespace cutbox
