// The stop request: SIGTERM and SIGINT set one flag that the loop polls.
//
// The flag is the one process-wide variable of the daemon outside the
// composition root: a signal handler can reach nothing else (it cannot be handed
// an object). The handler only stores to a volatile sig_atomic_t, the one thing
// a handler may portably do. Handlers are installed without SA_RESTART, so a
// signal also cuts the loop's clock_nanosleep short and the stop is seen at once.
#pragma once

#include <csignal>
#include <string>

namespace cutbox {

/// Installs the SIGTERM and SIGINT handlers. Returns false with *error on failure.
bool install_stop_handlers(std::string* error);

/// The flag, for PeriodicLoop::wait(); nonzero once a stop was requested.
const volatile std::sig_atomic_t* stop_flag() noexcept;

/// The signal that requested the stop (0: none yet).
int stop_signal() noexcept;

/// Clears the request (tests run several loops in one process).
void clear_stop_request() noexcept;

}  // namespace cutbox
