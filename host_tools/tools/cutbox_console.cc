// cutbox-console: the operator's console on the bus (issue 3; requests v2,
// CONTROL_SPEC 7 "Requests"). Sends one OPERATOR_CMD request and reports
// BOX_STATUS:
//
//   cutbox-console --if IF [--console N] engage --mode T|U|C | disengage | reset | status
//                  [--wait-state STATE --timeout S] [--json] [--state-file FILE]
//                  [--session HEX] [--seq N] [--keys FILE]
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
//
// Then it waits for the second BOX_STATUS page 0 after the last frame sent
// (the first may have left the box before the request was read) and the next
// page 1 after it, and prints state, mode, phase, fault, sub-code, event, what
// blocks engage, the nodes' Enabled / Limited bits and the slave's enabling
// chain, the echo ages, the bus counters and the page 1 fields (Session, this
// console's consumed Seq, and whether it now equals the Seq sent: "consumed");
// names from the DBC value tables. `status` sends nothing and prints the next
// page 0 merged with the next page 1. --wait-state STATE keeps reading until
// the box reports STATE (exit 0) or --timeout S passes (exit 1).
//
// Authentication (issue 12, DESIGN.md "Security profile"). --keys FILE is the
// link key store (cutbox-keys; owner-only mode unless it holds exactly the
// public TEST store); without it the public TEST keys, said once on stderr.
// Only the console key is used, never printed. Every OPERATOR_CMD is sealed
// under KDF(K_console, link || Session) of the Session it carries (the box's,
// learned from a verified page 1, or the state file's / --session's),
// freshness operator_freshness(console, Seq). Every BOX_STATUS is verified
// under the same key before the console believes it (tools::StatusAuth: a
// page 1 vouches for its own Session, page 0 is verified under the Session
// of a verified page 1, the cycle's high word is found once per Session);
// frames that fail are counted and reported on stderr ("BOX_STATUS failed its
// MAC: wrong console key or a forged status") and never used. A DISENGAGE is
// sent even without a Session or a console key (then unsealed): the box
// honours it whatever its MAC. The status printed gains page 1's
// authentication fields: key IDs, MAC failures per link, not-yet-keyed count.
//
// Exit: 0 done; 1 no BOX_STATUS (or no page 1 before a request) within
// --timeout (box not running?), none verified (wrong console key?), the state
// not reached, the interface cannot be opened, the key store cannot be read or
// has no console key, every send failed; 2 usage.
#include <algorithm>
#include <array>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "clock.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "socketcan_port.h"
#include "tools/tool_support.h"

namespace {

using cutbox::tools::value_name;

enum class Command { kNone, kEngage, kDisengage, kReset, kStatus };

/// The largest lead of the state file's Seq over the box's consumed Seq that
/// is still this console's own recent history (requests of the last page 1
/// period, 100 ms); more is requests the box never consumed.
constexpr std::uint16_t kMaxFileLead = 8;

struct Options {
  std::string ifname;
  Command cmd = Command::kNone;
  cutbox::Mode mode = cutbox::Mode::kNone;
  std::uint8_t console = 0;
  bool wait = false;
  cutbox::State wait_state = cutbox::State::kBoot;
  double timeout_s = 5.0;
  bool json = false;
  std::string state_file;
  bool force_session = false;
  std::uint64_t session = 0;
  bool force_seq = false;
  std::uint16_t seq = 0;
  std::string keys_path;
};

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox-console --if IF [--console N] engage --mode T|U|C | disengage | reset | status\n"
               "                      [--wait-state STATE --timeout S] [--json] [--state-file FILE]\n"
               "                      [--session HEX] [--seq N] [--keys FILE]\n"
               "  engage/reset: wait for BOX_STATUS page 1 (the box's Session and this console's last\n"
               "                consumed Seq), send OPERATOR_CMD (a new Seq, 3 times), print BOX_STATUS\n"
               "  disengage:    send OPERATOR_CMD at once (honoured whatever its Session), print BOX_STATUS\n"
               "  status:       print the next BOX_STATUS (page 0 and page 1)\n"
               "  --console N         console ID 0..3 (default 0): each ID has its own Seq at the box\n"
               "  --wait-state STATE  wait until the box reports STATE (%s): exit 0, or 1 on timeout\n"
               "  --timeout S         seconds to wait for BOX_STATUS, its page 1, the state (default 5)\n"
               "  --json              print the status as one JSON object\n"
               "  --state-file FILE   where Seq, alive counter and the last Session continue from, per\n"
               "                      interface and console (default ${TMPDIR:-/tmp}/cutbox-console.IF.state)\n"
               "  --session HEX       send this Session (up to 16 hex digits) instead of the box's (tests)\n"
               "  --seq N             send this Seq (0..65535) instead of the next one (tests)\n"
               "  --keys FILE         the link key store (cutbox-keys): requests are sealed and BOX_STATUS\n"
               "                      verified under its console key (default: the public TEST keys)\n",
               cutbox::tools::value_names("State").c_str());
}

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-console: %s\n", msg.c_str());
  print_usage(stderr);
  return 2;
}

/// 1..16 hex digits, optionally after 0x.
bool parse_hex64(const std::string& s, std::uint64_t* out) {
  std::size_t i = (s.size() > 2 && s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) ? 2 : 0;
  if (s.size() <= i || s.size() - i > 16) {
    return false;
  }
  std::uint64_t v = 0;
  for (; i < s.size(); ++i) {
    const char c = s[i];
    std::uint64_t d = 0;
    if (c >= '0' && c <= '9') {
      d = static_cast<std::uint64_t>(c - '0');
    } else if (c >= 'a' && c <= 'f') {
      d = static_cast<std::uint64_t>(c - 'a') + 10U;
    } else if (c >= 'A' && c <= 'F') {
      d = static_cast<std::uint64_t>(c - 'A') + 10U;
    } else {
      return false;
    }
    v = (v << 4U) | d;
  }
  *out = v;
  return true;
}

int parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      print_usage(stdout);
      return 0;
    }
    if (a == "engage" || a == "disengage" || a == "reset" || a == "status") {
      if (o->cmd != Command::kNone) {
        return usage_error("one command only, got a second one: '" + a + "'");
      }
      o->cmd = a == "engage"
                   ? Command::kEngage
                   : (a == "disengage" ? Command::kDisengage : (a == "reset" ? Command::kReset : Command::kStatus));
      continue;
    }
    if (a == "--json") {
      o->json = true;
      continue;
    }
    const char* known[] = {"--if",      "--mode",    "--wait-state", "--timeout", "--state-file",
                           "--console", "--session", "--seq",        "--keys"};
    if (std::none_of(std::begin(known), std::end(known), [&a](const char* k) { return a == k; })) {
      return usage_error("unknown argument '" + a + "'");
    }
    if (i + 1 >= argc) {
      return usage_error(a + " needs a value");
    }
    const std::string v = argv[++i];
    std::int64_t n = 0;
    std::uint64_t u = 0;
    if (a == "--if") {
      o->ifname = v;
    } else if (a == "--mode") {
      if (!cutbox::tools::value_of_name("Mode", v, &n) || n == 0) {
        return usage_error("--mode wants T, U or C, got '" + v + "'");
      }
      o->mode = static_cast<cutbox::Mode>(n);
    } else if (a == "--wait-state") {
      if (!cutbox::tools::value_of_name("State", v, &n)) {
        return usage_error("--wait-state wants one of " + cutbox::tools::value_names("State") + ", got '" + v + "'");
      }
      o->wait = true;
      o->wait_state = static_cast<cutbox::State>(n);
    } else if (a == "--timeout") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.01, 86400.0, &o->timeout_s)) {
        return usage_error("--timeout wants a positive number of seconds, got '" + v + "'");
      }
    } else if (a == "--console") {
      if (!cutbox::tools::parse_u64(v.c_str(), 0, cutbox::kConsoleCount - 1U, &u)) {
        return usage_error("--console wants a console ID 0.." + std::to_string(cutbox::kConsoleCount - 1U) + ", got '" +
                           v + "'");
      }
      o->console = static_cast<std::uint8_t>(u);
    } else if (a == "--session") {
      if (!parse_hex64(v, &o->session)) {
        return usage_error("--session wants 1..16 hex digits (optionally 0x...), got '" + v + "'");
      }
      o->force_session = true;
    } else if (a == "--seq") {
      if (!cutbox::tools::parse_u64(v.c_str(), 0, 65535, &u)) {
        return usage_error("--seq wants 0..65535, got '" + v + "'");
      }
      o->seq = static_cast<std::uint16_t>(u);
      o->force_seq = true;
    } else if (a == "--keys") {
      if (v.empty()) {
        return usage_error("--keys wants a key store file");
      }
      o->keys_path = v;
    } else {
      o->state_file = v;
    }
  }
  if (o->ifname.empty()) {
    return usage_error("--if is required");
  }
  if (o->ifname.find_first_of(" \t\n") != std::string::npos) {
    return usage_error("--if: an interface name has no white space, got '" + o->ifname + "'");
  }
  if (o->cmd == Command::kNone) {
    return usage_error("a command is required: engage, disengage, reset or status");
  }
  if (o->cmd == Command::kEngage && o->mode == cutbox::Mode::kNone) {
    return usage_error("engage needs --mode T|U|C");
  }
  if (o->cmd != Command::kEngage && o->mode != cutbox::Mode::kNone) {
    return usage_error("--mode is for engage only");
  }
  if (o->cmd == Command::kStatus && (o->force_session || o->force_seq)) {
    return usage_error("--session and --seq are for a request (status sends nothing)");
  }
  if (o->state_file.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    o->state_file =
        std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/cutbox-console." + o->ifname + ".state";
  }
  return -1;
}

// ----------------------------------------------------------------- state file

struct ConsoleState {
  bool have = false;
  std::uint16_t seq = 0;
  std::uint8_t counter = 0;
  std::uint64_t session = 0;  ///< the last Session learned from the box (0: none yet)
};

/// Reads this interface's and console's line; *others gets every other line, kept on writing.
ConsoleState read_state(const std::string& path, const std::string& ifname, unsigned console,
                        std::vector<std::string>* others) {
  ConsoleState st;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string name;
    unsigned c = 0;
    unsigned seq = 0;
    unsigned counter = 0;
    std::string session;
    std::uint64_t s = 0;
    if (!(ls >> name >> c >> seq >> counter >> session) || seq > 65535U || counter > 255U ||
        !parse_hex64(session, &s)) {
      continue;  // not a line of this format (the one-line v1 "seq counter" file): dropped
    }
    if (name == ifname && c == console) {
      st.have = true;
      st.seq = static_cast<std::uint16_t>(seq);
      st.counter = static_cast<std::uint8_t>(counter);
      st.session = s;
    } else {
      others->push_back(line);
    }
  }
  return st;
}

bool write_state(const std::string& path, const std::string& ifname, unsigned console, const ConsoleState& st,
                 const std::vector<std::string>& others) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    for (const std::string& l : others) {
      out << l << '\n';
    }
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s %u %u %u %016" PRIx64 "\n", ifname.c_str(), console,
                  static_cast<unsigned>(st.seq), static_cast<unsigned>(st.counter), st.session);
    out << buf;
    out.flush();
    if (!out) {
      return false;
    }
  }
  return std::rename(tmp.c_str(), path.c_str()) == 0;
}

/// a - b in 16-bit serial arithmetic.
std::int32_t serial16(std::uint16_t a, std::uint16_t b) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>(a - b));
}

// ----------------------------------------------------------------- status

/// BOX_STATUS as read so far: page 0 and page 1 fields merged, and which were seen.
struct Seen {
  cutbox::proto::StatusView v;
  bool page0 = false;
  bool page1 = false;
  std::uint64_t verified = 0;        ///< BOX_STATUS frames whose MAC verified (the only ones merged)
  std::uint64_t mac_failed = 0;      ///< BOX_STATUS frames that failed their MAC (never merged)
  bool page1_after_request = false;  ///< a page 1 computed after the box read this run's request
  bool any() const { return page0 || page1; }
  /// 1: the box consumed `seq` from `console` (page 1 after the request), 0: not, -1: unknown.
  int consumed(unsigned console, std::uint16_t seq) const {
    if (!page1_after_request) {
      return -1;
    }
    return ((v.console_seq_valid & (1U << console)) != 0 && v.console_seq[console] == seq) ? 1 : 0;
  }
};

const char* yes_no(bool b) { return b ? "1" : "0"; }

std::string json_bool(bool b) { return b ? "true" : "false"; }

std::string status_text(const Seen& seen, unsigned console, bool sent, std::uint16_t sent_seq) {
  const cutbox::proto::StatusView& s = seen.v;
  char buf[1600];
  const unsigned bit = 1U << console;
  char page1[400];
  if (seen.page1) {
    char seq[32];
    if ((s.console_seq_valid & bit) != 0) {
      std::snprintf(seq, sizeof seq, "%u", static_cast<unsigned>(s.console_seq[console]));
    } else {
      std::snprintf(seq, sizeof seq, "none");
    }
    std::snprintf(page1, sizeof page1,
                  "session 0x%016" PRIx64
                  " console %u Seq %s key-ids master %u slave %u console %u auth-failures master %u slave %u "
                  "console %u not-keyed %u",
                  s.session, console, seq, static_cast<unsigned>(s.master_key_id),
                  static_cast<unsigned>(s.slave_key_id), static_cast<unsigned>(s.console_key_id),
                  static_cast<unsigned>(s.auth_bad_master), static_cast<unsigned>(s.auth_bad_slave),
                  static_cast<unsigned>(s.auth_bad_console), static_cast<unsigned>(s.not_keyed));
  } else {
    std::snprintf(page1, sizeof page1, "session unknown (no page 1) console %u Seq unknown", console);
  }
  char sent_txt[48] = "";
  if (sent) {
    const int c = seen.consumed(console, sent_seq);
    std::snprintf(sent_txt, sizeof sent_txt, " (sent %u%s)", static_cast<unsigned>(sent_seq),
                  c < 0 ? "" : (c > 0 ? ", consumed" : ", not consumed"));
  }
  char foreign[32] = "no";
  if (s.foreign_sender) {
    std::snprintf(foreign, sizeof foreign, "yes (ID 0x%03X)", static_cast<unsigned>(s.foreign_id));
  }
  std::snprintf(
      buf, sizeof buf,
      "cycle %u: state %s mode %s phase %s fault %s sub-code 0x%04X fault-cycle %u event %s blocked-by %s absent %s%s "
      "ages master %.1f ms (%u cycles%s) slave %.1f ms (%u cycles%s) enabled master %s slave %s limited master %s "
      "slave %s chain %s foreign-sender %s e2e-bad %u rx-unknown %u rx-wrong-bus %u rx-dropped %u missed %u; %s%s",
      s.cycle, value_name("State", static_cast<int>(s.state)), value_name("Mode", static_cast<int>(s.mode)),
      value_name("Phase", static_cast<int>(s.phase)), value_name("FaultCode", static_cast<int>(s.fault)),
      static_cast<unsigned>(s.fault_sub), s.fault_cycle, value_name("Event", static_cast<int>(s.event)),
      value_name("Event", static_cast<int>(s.blocked_by)), (s.absent_mask & 1U) != 0 ? "M" : "",
      (s.absent_mask & 2U) != 0 ? "S" : (s.absent_mask == 0 ? "-" : ""), s.master_age_s * 1e3,
      static_cast<unsigned>(s.master_age_cycles), s.master_echo_fresh ? ", fresh" : ", not fresh", s.slave_age_s * 1e3,
      static_cast<unsigned>(s.slave_age_cycles), s.slave_echo_fresh ? ", fresh" : ", not fresh",
      yes_no(s.master_enabled), yes_no(s.slave_enabled), yes_no(s.master_limited), yes_no(s.slave_limited),
      s.chain_closed ? "closed" : "open", foreign, s.e2e_bad_total, static_cast<unsigned>(s.rx_unknown),
      static_cast<unsigned>(s.rx_wrong_bus), static_cast<unsigned>(s.rx_dropped), s.missed_deadlines, page1, sent_txt);
  return buf;
}

std::string status_json(const Seen& seen, unsigned console, bool sent, std::uint16_t sent_seq) {
  const cutbox::proto::StatusView& s = seen.v;
  char buf[1200];
  std::snprintf(
      buf, sizeof buf,
      "{\"cycle\": %u, \"state\": \"%s\", \"mode\": \"%s\", \"phase\": \"%s\", \"fault\": \"%s\", "
      "\"fault_sub\": %u, \"fault_cycle\": %u, \"event\": \"%s\", \"blocked_by\": \"%s\", "
      "\"absent_mask\": %u, \"limit_flags\": %u, \"master_age_s\": %.6f, \"slave_age_s\": %.6f, "
      "\"master_age_cycles\": %u, \"slave_age_cycles\": %u, \"master_echo_fresh\": %s, "
      "\"slave_echo_fresh\": %s, \"master_enabled\": %s, \"slave_enabled\": %s, \"master_limited\": %s, "
      "\"slave_limited\": %s, \"chain_closed\": %s, \"foreign_sender\": %s, \"foreign_id\": %u, "
      "\"e2e_bad_total\": %u, \"rx_unknown\": %u, \"rx_wrong_bus\": %u, \"rx_dropped\": %u, "
      "\"tx_failed\": %u, \"missed_deadlines\": %u, \"mode_change_ignored\": %u, "
      "\"wake_latency_max_s\": %.6f, \"wake_latency_avg_s\": %.6f, \"compute_max_s\": %.6f, "
      "\"console\": %u",
      s.cycle, value_name("State", static_cast<int>(s.state)), value_name("Mode", static_cast<int>(s.mode)),
      value_name("Phase", static_cast<int>(s.phase)), value_name("FaultCode", static_cast<int>(s.fault)),
      static_cast<unsigned>(s.fault_sub), s.fault_cycle, value_name("Event", static_cast<int>(s.event)),
      value_name("Event", static_cast<int>(s.blocked_by)), static_cast<unsigned>(s.absent_mask),
      static_cast<unsigned>(s.limit_flags), s.master_age_s, s.slave_age_s, static_cast<unsigned>(s.master_age_cycles),
      static_cast<unsigned>(s.slave_age_cycles), json_bool(s.master_echo_fresh).c_str(),
      json_bool(s.slave_echo_fresh).c_str(), json_bool(s.master_enabled).c_str(), json_bool(s.slave_enabled).c_str(),
      json_bool(s.master_limited).c_str(), json_bool(s.slave_limited).c_str(), json_bool(s.chain_closed).c_str(),
      json_bool(s.foreign_sender).c_str(), static_cast<unsigned>(s.foreign_id), s.e2e_bad_total,
      static_cast<unsigned>(s.rx_unknown), static_cast<unsigned>(s.rx_wrong_bus), static_cast<unsigned>(s.rx_dropped),
      static_cast<unsigned>(s.tx_failed), s.missed_deadlines, static_cast<unsigned>(s.mode_change_ignored),
      s.wake_latency_max_s, s.wake_latency_avg_s, s.compute_max_s, console);
  std::string out = buf;
  char seq[24] = "null";
  const char* consumed = "null";
  if (sent) {
    std::snprintf(seq, sizeof seq, "%u", static_cast<unsigned>(sent_seq));
    const int c = seen.consumed(console, sent_seq);
    consumed = c < 0 ? "null" : (c > 0 ? "true" : "false");
  }
  out += std::string(", \"seq_sent\": ") + seq + ", \"consumed\": " + consumed;
  if (seen.page1) {
    const unsigned bit = 1U << console;
    char b1[700];
    std::snprintf(b1, sizeof b1,
                  ", \"page1\": true, \"session\": \"0x%016" PRIx64
                  "\", \"console_seq\": %s, \"console_seq_valid\": %u, \"console_seqs\": [%u, %u, %u, %u], "
                  "\"master_key_id\": %u, \"slave_key_id\": %u, \"console_key_id\": %u, \"auth_bad_master\": %u, "
                  "\"auth_bad_slave\": %u, \"auth_bad_console\": %u, \"not_keyed\": %u",
                  s.session, (s.console_seq_valid & bit) != 0 ? std::to_string(s.console_seq[console]).c_str() : "null",
                  static_cast<unsigned>(s.console_seq_valid), static_cast<unsigned>(s.console_seq[0]),
                  static_cast<unsigned>(s.console_seq[1]), static_cast<unsigned>(s.console_seq[2]),
                  static_cast<unsigned>(s.console_seq[3]), static_cast<unsigned>(s.master_key_id),
                  static_cast<unsigned>(s.slave_key_id), static_cast<unsigned>(s.console_key_id),
                  static_cast<unsigned>(s.auth_bad_master), static_cast<unsigned>(s.auth_bad_slave),
                  static_cast<unsigned>(s.auth_bad_console), static_cast<unsigned>(s.not_keyed));
    out += b1;
  } else {
    out +=
        ", \"page1\": false, \"session\": null, \"console_seq\": null, \"console_seq_valid\": null, "
        "\"master_key_id\": null, \"slave_key_id\": null, \"console_key_id\": null, \"auth_bad_master\": null, "
        "\"auth_bad_slave\": null, \"auth_bad_console\": null, \"not_keyed\": null";
  }
  char b2[160];
  std::snprintf(b2, sizeof b2, ", \"status_verified\": %" PRIu64 ", \"status_mac_failed\": %" PRIu64, seen.verified,
                seen.mac_failed);
  out += b2;
  return out + "}";
}

/// Reads BOX_STATUS frames until `enough(frame page, receive time us)` holds
/// or the deadline passes; true when it held. Only frames whose MAC verified
/// (StatusAuth, in receive order) are merged into *seen and shown to `enough`.
template <typename Pred>
bool read_status(cutbox::SocketCanPort& port, cutbox::Clock& clock, std::uint64_t deadline_us,
                 cutbox::tools::StatusAuth& auth, Seen* seen, Pred enough) {
  std::array<cutbox::proto::CanFrame, 64> rx{};
  std::vector<cutbox::tools::StatusAuth::Frame> good;
  while (true) {
    const std::size_t n = port.recv_all(rx.data(), rx.size());
    for (std::size_t i = 0; i < n; ++i) {
      cutbox::proto::StatusView s;
      if (rx[i].id != cutbox::proto::kIdBoxStatus ||
          cutbox::proto::decode_status(rx[i], &s) != cutbox::proto::Integrity::kOk) {
        continue;
      }
      good.clear();
      auth.take(rx[i], s, &good);
      seen->verified = auth.verified();
      seen->mac_failed = auth.failed();
      for (const cutbox::tools::StatusAuth::Frame& g : good) {
        cutbox::proto::StatusView m = seen->v;  // the other page's fields stay
        (void)cutbox::proto::decode_status(g.frame, &m);
        seen->v = m;
        (m.page == 1 ? seen->page1 : seen->page0) = true;
        if (enough(m.page, g.frame.timestamp_us)) {
          return true;
        }
      }
    }
    const std::uint64_t now = clock.now_us();
    if (now >= deadline_us) {
      return false;
    }
    clock.sleep_until_us(std::min(deadline_us, now + 5000U));  // BOX_STATUS comes at 100 Hz
  }
}

struct Choice {
  std::uint16_t seq = 0;
  std::string why;
};

/// The Seq of a new request (see the header): forced, or max(file, box) + 1.
Choice next_seq(const Options& opt, const ConsoleState& file, const Seen& seen, std::uint64_t clock_us) {
  Choice c;
  if (opt.force_seq) {
    c.seq = opt.seq;
    c.why = "forced by --seq";
    return c;
  }
  const bool box_valid = seen.page1 && (seen.v.console_seq_valid & (1U << opt.console)) != 0;
  const std::uint16_t box = box_valid ? seen.v.console_seq[opt.console] : 0;
  std::uint16_t base = 0;
  if (file.have && box_valid) {
    const std::int32_t lead = serial16(file.seq, box);
    if (lead > static_cast<std::int32_t>(kMaxFileLead)) {
      base = box;
      c.why = "the box consumed " + std::to_string(box) + "; the state file's " + std::to_string(file.seq) +
              " is ahead by requests the box never consumed";
    } else if (lead >= 0) {
      base = file.seq;
      c.why = "state file " + std::to_string(file.seq) + ", box consumed " + std::to_string(box);
    } else {
      base = box;
      c.why = "box consumed " + std::to_string(box) + ", state file " + std::to_string(file.seq);
    }
  } else if (box_valid) {
    base = box;
    c.why = "box consumed " + std::to_string(box) + ", no state file entry";
  } else if (file.have) {
    base = file.seq;
    c.why = std::string("state file ") + std::to_string(file.seq) +
            (seen.page1 ? ", nothing consumed from this console since the box's boot" : "");
  } else {
    base = static_cast<std::uint16_t>((clock_us / 1000U) % 65536U);
    c.why = "from the clock (no state file entry, nothing consumed from this console)";
  }
  c.seq = static_cast<std::uint16_t>(base + 1U);
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  const int rc = parse_args(argc, argv, &opt);
  if (rc >= 0) {
    return rc;
  }
  cutbox::tools::LoadedKeys keys;
  std::string err;
  if (!cutbox::tools::load_keys(opt.keys_path, &keys, &err)) {
    std::fprintf(stderr, "cutbox-console: %s\n", err.c_str());
    return 1;
  }
  const bool console_key = keys.store.link(cutbox::auth::Link::kConsole).present;
  if (!console_key && opt.cmd != Command::kDisengage) {
    std::fprintf(stderr,
                 "cutbox-console: %s has no console key: BOX_STATUS cannot be verified and a request would be "
                 "refused (REFUSED_AUTH); only disengage works without it\n",
                 opt.keys_path.c_str());
    return 1;
  }
  // The console link's end: the key of the Session a request carries (sealing)
  // and the BOX_STATUS verifier; the store's copy of the keys is wiped.
  cutbox::LinkEnd sealer(cutbox::auth::Link::kConsole, keys.store, 0);
  cutbox::tools::StatusAuth auth(keys.store);
  cutbox::auth::wipe(&keys.store, sizeof keys.store);
  cutbox::SocketCanConfig pc;
  pc.ifname = opt.ifname;
  pc.rx_ids = {cutbox::proto::kIdBoxStatus};
  pc.rx_id_count = 1;
  pc.error_frames = false;
  cutbox::SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-console: %s\n", err.c_str());
    return 1;
  }
  const std::string warning = cutbox::tools::test_keys_warning("cutbox-console", keys);
  if (!warning.empty()) {
    std::fprintf(stderr, "%s\n", warning.c_str());
  }
  // Said once, when the run ends: frames that failed their MAC were never believed.
  const auto report_failures = [&auth, &opt]() {
    if (auth.failed() > 0) {
      std::fprintf(stderr, "cutbox-console: %" PRIu64 " %s on %s (%" PRIu64 " verified)\n", auth.failed(),
                   cutbox::tools::kStatusMacFailure, opt.ifname.c_str(), auth.verified());
    }
  };
  cutbox::MonotonicClock clock;
  const auto timeout_us = static_cast<std::uint64_t>(opt.timeout_s * 1e6);
  const std::uint64_t deadline = clock.now_us() + timeout_us;
  Seen seen;
  const bool request = opt.cmd != Command::kStatus;
  const bool disengage = opt.cmd == Command::kDisengage;

  // Engage and reset need this boot's Session and the console's consumed Seq (page 1).
  if (request && !disengage) {
    if (!read_status(port, clock, deadline, auth, &seen, [](std::uint8_t page, std::uint64_t) { return page == 1; })) {
      report_failures();
      if (!seen.any() && seen.mac_failed > 0) {
        std::fprintf(stderr,
                     "cutbox-console: BOX_STATUS on %s but none verified within %.1f s: not believed, nothing sent\n",
                     opt.ifname.c_str(), opt.timeout_s);
      } else if (seen.any()) {
        std::fprintf(stderr,
                     "cutbox-console: BOX_STATUS on %s but no page 1 (the box's Session and Seq) within %.1f s: "
                     "cannot make a request for this boot (a box before frames v2?)\n",
                     opt.ifname.c_str(), opt.timeout_s);
      } else {
        std::fprintf(stderr, "cutbox-console: no BOX_STATUS on %s within %.1f s: is the box running on this bus?\n",
                     opt.ifname.c_str(), opt.timeout_s);
      }
      return 1;
    }
  }

  std::uint16_t sent_seq = 0;
  std::uint64_t sent_at = clock.now_us();
  if (request) {
    std::vector<std::string> others;
    ConsoleState file = read_state(opt.state_file, opt.ifname, opt.console, &others);
    const std::uint64_t t = clock.now_us();
    const Choice ch = next_seq(opt, file, seen, t);
    cutbox::proto::OperatorView ov;
    ov.request = opt.cmd == Command::kEngage
                     ? cutbox::RequestKind::kEngage
                     : (disengage ? cutbox::RequestKind::kDisengage : cutbox::RequestKind::kReset);
    ov.mode = opt.mode;
    ov.console = opt.console;
    ov.seq = ch.seq;
    ov.session = opt.force_session ? opt.session : (seen.page1 ? seen.v.session : file.session);
    std::uint8_t c =
        file.have ? static_cast<std::uint8_t>(file.counter + 1U) : static_cast<std::uint8_t>((t / 7U) % 256U);
    // The state first: a request that reached the box is never repeated with this Seq by the next run.
    ConsoleState next = file;
    next.have = true;
    next.seq = ov.seq;
    next.counter = static_cast<std::uint8_t>(c + 2U);
    if (seen.page1) {
      next.session = seen.v.session;
    }
    if (!write_state(opt.state_file, opt.ifname, opt.console, next, others)) {
      std::fprintf(stderr, "cutbox-console: warning: cannot write %s: the next run takes its Seq from the box only\n",
                   opt.state_file.c_str());
    }
    // Sealed under the key of the Session the request carries (a DISENGAGE
    // without a console key goes unsealed: the box honours it anyway).
    if (console_key) {
      sealer.use_session(ov.session);
    }
    int sent = 0;
    for (int k = 0; k < 3; ++k) {
      cutbox::proto::CanFrame f;
      cutbox::proto::encode_operator(ov, c, &f);
      sealer.seal(cutbox::proto::Msg::kOperatorCmd, cutbox::auth::operator_freshness(ov.console, ov.seq), &f);
      if (port.send(f)) {
        ++sent;
      }
      c = static_cast<std::uint8_t>(c + 1U);
      if (k < 2) {
        clock.sleep_until_us(clock.now_us() + 2000U);
      }
    }
    sent_at = clock.now_us();
    sent_seq = ov.seq;
    if (sent == 0) {
      std::fprintf(stderr, "cutbox-console: %s: every send failed (%s)\n", opt.ifname.c_str(),
                   port.stats().last_tx_errno != 0 ? std::strerror(port.stats().last_tx_errno) : "queue full");
      return 1;
    }
    if (!opt.json) {
      const bool known_session = opt.force_session || seen.page1 || file.session != 0;
      char session[40] = "unknown (0)";
      if (known_session) {
        std::snprintf(session, sizeof session, "0x%016" PRIx64, ov.session);
      }
      std::printf("cutbox-console: sent %s%s%s Seq %u (%s) console %u session %s%s (%d frames%s) on %s\n",
                  value_name("Request", static_cast<int>(ov.request)), opt.mode != cutbox::Mode::kNone ? " mode " : "",
                  opt.mode != cutbox::Mode::kNone ? value_name("Mode", static_cast<int>(opt.mode)) : "",
                  static_cast<unsigned>(ov.seq), ch.why.c_str(), static_cast<unsigned>(opt.console), session,
                  opt.force_session ? " (forced)" : "", sent, console_key ? ", sealed" : ", unsealed: no console key",
                  opt.ifname.c_str());
      std::fflush(stdout);
    }
  }

  // The second page 0 received after the last frame was sent (the first may
  // have been computed before the box read the request) and the next page 1
  // after it (whether the box consumed the Seq); `status`: the next page 0
  // and a page 1.
  int statuses = 0;
  const int want = request ? 2 : 1;
  const std::uint64_t status_deadline = sent_at + timeout_us;
  if (!console_key) {
    std::fprintf(stderr,
                 "cutbox-console: the DISENGAGE was sent unsealed (no console key; the box honours it): BOX_STATUS "
                 "cannot be verified without the console key\n");
    return 1;
  }
  const bool got = read_status(port, clock, status_deadline, auth, &seen,
                               [&statuses, want, sent_at, request, &seen](std::uint8_t page, std::uint64_t t_us) {
                                 if (page == 0 && (t_us == 0 || t_us >= sent_at)) {
                                   ++statuses;
                                 } else if (page == 1 && request && statuses >= want) {
                                   seen.page1_after_request = true;
                                 }
                                 return statuses >= want && (request ? seen.page1_after_request : seen.page1);
                               });
  report_failures();
  if (!got && statuses < want) {
    if (!seen.any() && seen.mac_failed > 0) {
      std::fprintf(stderr, "cutbox-console: BOX_STATUS on %s but none verified within %.1f s: not believed%s\n",
                   opt.ifname.c_str(), opt.timeout_s, disengage ? " (the DISENGAGE was sent)" : "");
    } else if (!seen.any()) {
      std::fprintf(stderr, "cutbox-console: no BOX_STATUS on %s within %.1f s: is the box running on this bus?%s\n",
                   opt.ifname.c_str(), opt.timeout_s, disengage ? " (the DISENGAGE was sent)" : "");
    } else {
      std::fprintf(stderr, "cutbox-console: BOX_STATUS stopped on %s (%d of %d after the request within %.1f s)\n",
                   opt.ifname.c_str(), statuses, want, opt.timeout_s);
    }
    return 1;
  }
  if (!got && opt.cmd == Command::kStatus) {
    std::fprintf(stderr, "cutbox-console: BOX_STATUS on %s but no page 1 (Session, Seq) within %.1f s\n",
                 opt.ifname.c_str(), opt.timeout_s);
    return 1;
  }
  if (!got) {
    std::fprintf(stderr,
                 "cutbox-console: warning: no BOX_STATUS page 1 after the request within %.1f s: whether the box "
                 "consumed Seq %u is unknown\n",
                 opt.timeout_s, static_cast<unsigned>(sent_seq));
  }
  if (request && seen.page1) {
    // Remember this boot's Session for the next DISENGAGE.
    std::vector<std::string> others;
    ConsoleState file = read_state(opt.state_file, opt.ifname, opt.console, &others);
    if (file.have && file.session != seen.v.session) {
      file.session = seen.v.session;
      (void)write_state(opt.state_file, opt.ifname, opt.console, file, others);
    }
  }
  bool reached = true;
  if (opt.wait && seen.v.state != opt.wait_state) {
    const std::uint64_t wait_deadline = clock.now_us() + timeout_us;
    const std::uint64_t failed_before = auth.failed();
    reached = read_status(port, clock, wait_deadline, auth, &seen,
                          [&seen, &opt](std::uint8_t, std::uint64_t) { return seen.v.state == opt.wait_state; });
    if (auth.failed() > failed_before) {
      std::fprintf(stderr, "cutbox-console: %" PRIu64 " more %s on %s while waiting for %s\n",
                   auth.failed() - failed_before, cutbox::tools::kStatusMacFailure, opt.ifname.c_str(),
                   value_name("State", static_cast<int>(opt.wait_state)));
    }
  }
  if (opt.json) {
    std::printf("%s\n", status_json(seen, opt.console, request, sent_seq).c_str());
  } else {
    std::printf("cutbox-console: BOX_STATUS %s\n", status_text(seen, opt.console, request, sent_seq).c_str());
  }
  if (!reached) {
    std::fprintf(
        stderr, "cutbox-console: the box did not reach %s within %.1f s (last: state %s, event %s, fault %s)\n",
        value_name("State", static_cast<int>(opt.wait_state)), opt.timeout_s,
        value_name("State", static_cast<int>(seen.v.state)), value_name("Event", static_cast<int>(seen.v.event)),
        value_name("FaultCode", static_cast<int>(seen.v.fault)));
    return 1;
  }
  return 0;
}
