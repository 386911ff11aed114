// cutbox-conformance: the bus session with the node under test. Plays the box
// toward it on its own period (clock_nanosleep): the handshake's box side,
// the sealed commands of each phase of the Plan, the forged, bad, old and
// replayed frames, and records everything sent and received.
#pragma once

#include <array>
#include <csignal>
#include <cstddef>
#include <cstdint>

#include "clock.h"
#include "conformance/box_end.h"
#include "conformance/plan.h"
#include "conformance/record.h"
#include "cutbox/node_codec.h"
#include "socketcan_port.h"

namespace cutbox::conformance {

/// The Sessions of the boxes this tool plays (A at start, B restarted at
/// rewake, C restarted at rekey) and a forger's (never announced).
struct Sessions {
  std::uint64_t a = 0;
  std::uint64_t b = 0;
  std::uint64_t c = 0;
  std::uint64_t forger = 0;
};

class BusSession {
 public:
  BusSession(const Plan& plan, const Role& role, double probe_N, BoxEnd& box, SocketCanPort& port,
             const Sessions& sessions);
  BusSession(const BusSession&) = delete;
  BusSession& operator=(const BusSession&) = delete;
  BusSession(BusSession&&) = delete;
  BusSession& operator=(BusSession&&) = delete;
  ~BusSession() = default;

  /// Runs the schedule until its end or until *stop is set; then reads the late
  /// answers of the last commands. False when stopped.
  bool run(const volatile std::sig_atomic_t* stop);

  Record& record() noexcept { return rec_; }

 private:
  std::uint64_t send_frame(const proto::CanFrame& f);
  void send(const proto::CommandView& c, std::uint64_t c64, Phase phase, std::size_t step, bool old);
  int serve_hellos(std::uint64_t since_us, std::uint64_t session, std::size_t step);
  void receive(std::uint64_t now, Phase phase, std::size_t si);
  void prepare();
  void begin_step(std::size_t si);
  /// One period of step si (its k-th); false: the step ends here.
  bool period(std::size_t si, std::uint64_t k);
  void send_replayed(std::size_t si, std::uint64_t k);
  void replay_key_sessions();
  void send_bad(std::size_t si, std::uint64_t k);
  void send_forged(std::uint64_t k);
  void send_command(std::size_t si, std::uint64_t k);

  const Plan& plan_;
  const Role& role_;
  BoxEnd& box_;
  SocketCanPort& port_;
  Sessions sessions_;
  MonotonicClock clock_;
  Record rec_;
  std::uint64_t cycle64_;
  std::uint8_t counter_ = 0;
  std::uint8_t ks_counter_ = 0;
  std::array<proto::CanFrame, 64> buf_{};
  Vec4 small_;
  Vec4 probe_;
  std::uint64_t next_ = 0;            // the end of the current period
  std::uint64_t answered_nonce_ = 0;  // the last KEY_SESSION sent: its Nonce, Session and time
  std::uint64_t answered_session_ = 0;
  std::uint64_t answered_us_ = 0;
  bool answered_any_ = false;
  std::uint64_t silent_from_us_ = 0;  // the start of silent: the node's first re-key
  std::uint64_t bad_from_us_ = 0;     // the start of bad: its second
  std::uint64_t quiet_hello_k_ = 0;   // kQuiet: the period of its first KEY_HELLO + 1 (0: none yet)
};

}  // namespace cutbox::conformance
