// SdNotifier: the systemd notification protocol, without libsystemd.
//
// A datagram of text ("READY=1", "WATCHDOG=1", "STOPPING=1", "STATUS=...") sent
// to the AF_UNIX SOCK_DGRAM socket named by $NOTIFY_SOCKET: a path ("/run/...")
// or an abstract name ("@name": the leading '@' becomes a NUL byte and the
// address length covers exactly the name, no trailing NUL). The socket is
// non-blocking and every send uses MSG_DONTWAIT: a stalled manager never stalls
// the loop (the message is then lost, counted).
//
// Watchdog: when $WATCHDOG_USEC is set (and $WATCHDOG_PID, if set, is this
// process), watchdog_tick(now_us) sends WATCHDOG=1 at most once every
// WATCHDOG_USEC / 2, the interval sd_watchdog_enabled(3) recommends.
// Called every cycle by the loop: one comparison, a send only when due.
#pragma once

#include <sys/un.h>

#include <cstdint>
#include <string>

namespace cutbox {

class SdNotifier {
 public:
  SdNotifier() = default;
  SdNotifier(const SdNotifier&) = delete;
  SdNotifier& operator=(const SdNotifier&) = delete;
  SdNotifier(SdNotifier&&) = delete;
  SdNotifier& operator=(SdNotifier&&) = delete;
  ~SdNotifier();

  /// Reads $NOTIFY_SOCKET, $WATCHDOG_USEC, $WATCHDOG_PID. Without NOTIFY_SOCKET
  /// the notifier stays inactive and this returns true. Returns false with
  /// *error set when the variables are set but unusable.
  bool open_from_environment(std::string* error);

  /// Opens for `address` (NOTIFY_SOCKET syntax); watchdog_usec 0: no watchdog.
  bool open(const std::string& address, std::uint64_t watchdog_usec, std::string* error);

  bool active() const noexcept { return fd_ >= 0; }
  /// Sends one message; false when inactive or the send failed (counted).
  bool notify(const char* message) noexcept;
  /// Sends WATCHDOG=1 when at least the interval passed since the last one
  /// (the first call sends). Returns true when it sent.
  bool watchdog_tick(std::uint64_t now_us) noexcept;

  std::uint64_t watchdog_interval_us() const noexcept { return watchdog_interval_us_; }
  std::uint64_t send_failures() const noexcept { return send_failures_; }
  std::uint64_t watchdog_pings() const noexcept { return pings_; }

 private:
  int fd_ = -1;
  sockaddr_un addr_{};
  std::uint32_t addr_len_ = 0;
  std::uint64_t watchdog_interval_us_ = 0;
  std::uint64_t last_ping_us_ = 0;
  bool pinged_ = false;
  std::uint64_t send_failures_ = 0;
  std::uint64_t pings_ = 0;
};

}  // namespace cutbox
