#include "file_bytes.h"

#include <cerrno>
#include <cstdio>

#include "os_error.h"

namespace cutbox {

bool read_file_bytes(const std::string& path, std::size_t max_bytes, std::vector<std::uint8_t>* out,
                     std::string* error) {
  errno = 0;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    *error = "cannot open: " + errno_text(errno);
    return false;
  }
  out->assign(max_bytes + 1, 0);
  const std::size_t n = std::fread(out->data(), 1, out->size(), f);
  const int err = errno;
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) {
    out->clear();
    *error = "cannot read: " + errno_text(err);
    return false;
  }
  out->resize(n);
  return true;
}

std::string hex4(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04X", static_cast<unsigned>(v));
  return buf;
}

std::string hex8(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%08X", static_cast<unsigned>(v));
  return buf;
}

}  // namespace cutbox
