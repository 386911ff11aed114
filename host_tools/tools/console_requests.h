// cutbox-console's requests: the Seq and Session an OPERATOR_CMD carries, the
// state file they continue from, and the sending. Helpers of cutbox_console.cc.
//
// Session and Seq. The box accepts a request (other than DISENGAGE) only when
// it carries the box's Session of this boot, and acts on it only when its
// 16-bit Seq advances by 1..engage.seq_window over the last Seq it consumed
// from this console ID (0..3, --console). Both come on BOX_STATUS page 1
// (every 10th periodic status frame, 10 Hz): before engage or reset the
// console waits for one (up to --timeout; none: exit 1). It sends
//   Seq = max(state file's Seq, the box's consumed Seq of this console if its
//         SeqValid bit is set) + 1        (serial arithmetic, RFC 1982)
// so a restarted console continues above what the box consumed, and a page 1
// older than this console's previous request cannot make it repeat that Seq.
// A state file more than kMaxFileLead ahead of the box's consumed Seq holds
// requests the box never consumed (refused, or made for another boot): the
// box's value is taken then, so a console cannot lock itself out with
// REFUSED_SEQ. Without either, the first Seq is derived from the clock (the
// first request of a console after the box's boot is always new).
//
// DISENGAGE is sent at once, without waiting for page 1 (the box honours it
// whatever its Session and Seq; it moves the consumed Seq only when both are
// right): with the Session of --session, else the one the state file learned
// last time from this box, else 0.
//
// A request is sent three times, 2 ms apart, with the same Seq and the alive
// counter advancing, so one lost or corrupted frame does not lose it; the box
// acts once per Seq. Seq, counter and the last Session learned are kept per
// interface and console ID in a state file (default
// ${TMPDIR:-/tmp}/cutbox-console.IF.state; one line per interface and console:
// "IF CONSOLE SEQ COUNTER SESSION-HEX"; other lines are kept), so the counter
// continues the box's E2E stream across runs.
//
// --session HEX and --seq N force the Session and the Seq sent (tests of
// REFUSED_SESSION, REFUSED_SEQ and of a repeated Seq); a forced Session is not
// written to the state file, a forced Seq is.
// Host side: allocates, prints.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "clock.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "socketcan_port.h"
#include "tools/console_status.h"

namespace cutbox::tools::console {

enum class Command { kNone, kEngage, kDisengage, kReset, kStatus, kTare, kProfile };

/// The largest lead of the state file's Seq over the box's consumed Seq that
/// is still this console's own recent history (requests of the last page 1
/// period, 100 ms); more is requests the box never consumed.
constexpr std::uint16_t kMaxFileLead = 8;

/// The command line.
struct Options {
  std::string ifname;
  Command cmd = Command::kNone;
  Mode mode = Mode::kNone;
  std::uint8_t console = 0;
  bool wait = false;
  State wait_state = State::kBoot;
  double timeout_s = 5.0;
  bool json = false;
  bool follow = false;  ///< status --follow: one line per change (console_status.h, follow_status)
  std::string state_file;
  bool force_session = false;
  std::uint64_t session = 0;
  bool force_seq = false;
  std::uint16_t seq = 0;
  std::string keys_path;
  /// profile: the index sent (given, or found by name in --image).
  std::uint8_t profile = 0;
  std::string profile_name;  ///< as given ("" for an index)
  std::string image_path;    ///< --image: the box's parameter image (profile names)
};

/// 1..16 hex digits, optionally after 0x.
bool parse_hex64(const std::string& s, std::uint64_t* out);

/// One line of the state file.
struct ConsoleState {
  bool have = false;
  std::uint16_t seq = 0;
  std::uint8_t counter = 0;
  std::uint64_t session = 0;  ///< the last Session learned from the box (0: none yet)
};

/// Reads this interface's and console's line; *others gets every other line, kept on writing.
ConsoleState read_state(const std::string& path, const std::string& ifname, unsigned console,
                        std::vector<std::string>* others);
/// Writes *others and this interface's and console's line (through a .tmp file renamed).
bool write_state(const std::string& path, const std::string& ifname, unsigned console, const ConsoleState& st,
                 const std::vector<std::string>& others);

/// Keeps `session` (learned from a verified page 1) in the state file line of
/// this interface and console, when it has one, for the next DISENGAGE.
void remember_session(const Options& opt, std::uint64_t session);

/// The Seq of a new request and why it is that one (printed).
struct Choice {
  std::uint16_t seq = 0;
  std::string why;
};

/// The Seq of a new request (see the header): forced, or max(file, box) + 1.
Choice next_seq(const Options& opt, const ConsoleState& file, const Seen& seen, std::uint64_t clock_us);

/// What send_request() sent.
struct Sent {
  std::uint16_t seq = 0;
  std::uint64_t at_us = 0;  ///< when the last frame left
};

/// Sends the request of `opt` (three frames, sealed by `sealer` when
/// `console_key`), the state file written first; prints what was sent unless
/// --json. False (said on stderr) when every send failed.
bool send_request(const Options& opt, const Seen& seen, bool console_key, LinkEnd& sealer, SocketCanPort& port,
                  Clock& clock, Sent* out);

}  // namespace cutbox::tools::console
