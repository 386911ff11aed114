#include "session.h"

#include <sys/random.h>

#include <cerrno>
#include <cstring>

#include "os_error.h"

namespace cutbox {

bool draw_session(std::uint64_t* out, std::string* why) {
  for (;;) {
    unsigned char buf[sizeof(std::uint64_t)] = {};
    std::size_t got = 0;
    while (got < sizeof buf) {
      const ssize_t r = ::getrandom(buf + got, sizeof buf - got, 0U);
      if (r < 0) {
        if (errno == EINTR) {
          continue;
        }
        if (why != nullptr) {
          *why = "getrandom(2): " + errno_text(errno);
        }
        return false;
      }
      got += static_cast<std::size_t>(r);
    }
    std::uint64_t v = 0;
    std::memcpy(&v, buf, sizeof v);
    if (v != 0) {
      *out = v;
      return true;
    }
  }
}

}  // namespace cutbox
