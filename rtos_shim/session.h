// The boot's Session (CONTROL_SPEC 7 "Requests"): 64 bits from the OS random
// source, drawn once at start and passed into the firmware (BoxConfig::session).
// Every request but DISENGAGE must carry it, so a request recorded in an
// earlier boot is refused (REFUSED_SESSION).
#pragma once

#include <cstdint>
#include <string>

namespace cutbox {

/// Fills *out from getrandom(2) with flags 0: blocks until the kernel's pool is
/// initialised (at boot; on any modern system it already is), never returns a
/// predictable value (GRND_NONBLOCK or GRND_INSECURE are not used). Retries on
/// EINTR and short reads; draws again on 0 (what a console that knows no
/// Session sends). Returns false with *why ("getrandom(2): <errno text>") when
/// the OS cannot provide it: the daemon must not start then.
bool draw_session(std::uint64_t* out, std::string* why);

}  // namespace cutbox
