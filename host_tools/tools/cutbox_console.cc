// cutbox-console: the operator's console on the bus (requests v2,
// CONTROL_SPEC 7 "Requests"). Sends one OPERATOR_CMD request and reports
// BOX_STATUS:
//
//   cutbox-console --if IF [--console N] engage --mode T|U|C | disengage | reset | tare
//                  | profile NAME|INDEX [--image FILE] | status [--follow]
//                  [--wait-state STATE --timeout S] [--json] [--state-file FILE]
//                  [--session HEX] [--seq N] [--keys FILE]
//
// The Session and Seq of a request, the state file they continue from and the
// three frames of each request: tools/console_requests.h.
//
// After a request it waits for the second BOX_STATUS page 0 after the last
// frame sent (the first may have left the box before the request was read) and
// the next page 1 after it, and prints state, mode, phase, fault, sub-code,
// event, what blocks engage, the nodes' Enabled / Limited bits and the slave's
// enabling chain, the echo ages, the bus counters and the page 1 fields
// (Session, this console's consumed Seq, and whether it now equals the Seq
// sent: "consumed"); names from the DBC value tables (tools/console_status.h).
// `status` sends nothing and prints the next page 0 merged with the next
// page 1; `status --follow` prints it as a baseline, then one line per change
// (state, mode, phase, fault, event, blocked-by, absent nodes, the nodes' bits;
// --json: JSON Lines with "changed") until SIGINT/SIGTERM (exit 0) or --timeout
// S without a verified BOX_STATUS (exit 1) (follow_status, tools/console_status.h).
// --wait-state STATE keeps reading until the box reports STATE (exit 0)
// or --timeout S passes (exit 1). `tare` (CONTROL_SPEC 8) then waits for the
// tare's end: exit 0 on TARE_DONE (the bias printed from the next page 1), 1 on
// a refusal or an abort, with its event. `profile` (CONTROL_SPEC 8) selects a
// constraint profile in IDLE by index, or by name as the image given with
// --image names it (the box reports the index only): exit 0 when the box
// reports PROFILE_SELECTED and that index, 1 on a refusal.
//
// Authentication (DESIGN.md "Security profile"): --keys FILE is the link key
// store (cutbox-keys), by default the public TEST keys (said once on stderr);
// requests are sealed and BOX_STATUS verified under its console key
// (tools/console_requests.h, tools/console_status.h).
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "clock.h"
#include "command_line.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/param_image.h"
#include "cutbox/profiles.h"
#include "key_store.h"
#include "param_store.h"
#include "socketcan_port.h"
#include "stop_signal.h"
#include "tools/console_requests.h"
#include "tools/console_status.h"
#include "tools/tool_support.h"

namespace cutbox::tools::console {
namespace {

constexpr const char* kSynopsis =
    "cutbox-console --if IF [--console N] engage --mode T|U|C | disengage | reset | tare\n"
    "               | profile NAME|INDEX [--image FILE] | status [--follow]\n"
    "               [--wait-state STATE --timeout S] [--json] [--state-file FILE]\n"
    "               [--session HEX] [--seq N] [--keys FILE]";
constexpr const char* kCommands =
    "  engage/reset: wait for BOX_STATUS page 1 (the box's Session and this console's last\n"
    "                consumed Seq), send OPERATOR_CMD (a new Seq, 3 times), print BOX_STATUS\n"
    "  disengage:    send OPERATOR_CMD at once (honoured whatever its Session), print BOX_STATUS\n"
    "  tare:         as reset, then wait for the tare's end (TARE_DONE: exit 0; a refusal: exit 1);\n"
    "                the box takes it in IDLE, slave still and in free air (CONTROL_SPEC 8)\n"
    "  profile:      as reset with a constraint profile's index (a NAME needs --image, the box's\n"
    "                image: cutbox-param show lists its profiles); exit 0 on PROFILE_SELECTED\n"
    "  status:       print the next BOX_STATUS (page 0 and page 1); --follow: print it, then one\n"
    "                line per change of state, mode, phase, fault, sub-code, event, blocked-by,\n"
    "                absent nodes, enabled/limited bits or chain (never per cycle), until\n"
    "                SIGINT/SIGTERM; frames that fail their MAC are counted, never printed";
constexpr const char* kFooter =
    "Exit status: 0 done; 1 no BOX_STATUS (or no page 1 before a request) within --timeout (box not\n"
    "running?), none verified (wrong console key?), the state not reached, the interface cannot be\n"
    "opened, the key store cannot be read or has no console key, every send failed; 2 usage.\n"
    "status --follow: 0 on SIGINT/SIGTERM; 1 after --timeout S without a verified BOX_STATUS.";

/// -1: go on; else the exit code (help, version, usage error).
int parse_args(CLI::App& app, int argc, char** argv, Options* o) {
  std::vector<std::string> commands;
  std::string mode;
  std::string wait_state;
  std::string timeout;
  std::string console;
  std::string session;
  std::string seq;
  app.add_option("COMMAND", commands, "engage, disengage, reset, tare, profile NAME|INDEX or status")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->type_name("");
  app.add_option("--if", o->ifname, "the CAN FD interface of the box's BOX_STATUS")->type_name("IF");
  app.add_option("--mode", mode, "engage: the control mode, T (teleoperation), U (unicycle), C (car-like)")
      ->type_name("T|U|C");
  app.add_option("--console", console, "console ID 0..3 (default 0): each ID has its own Seq at the box")
      ->type_name("N");
  app.add_option("--wait-state", wait_state,
                 "wait until the box reports STATE (" + value_names("State") + "): exit 0, or 1 on timeout")
      ->type_name("STATE");
  app.add_option("--timeout", timeout,
                 "seconds to wait for BOX_STATUS, its page 1, the state (default 5);\n"
                 "--follow: the longest silence of BOX_STATUS before exit 1")
      ->type_name("S");
  app.add_flag("--json", o->json, "print the status as one JSON object (--follow: one a line, with \"changed\")");
  app.add_flag("--follow", o->follow, "status: keep reading, one line per change (the first: the baseline)");
  app.add_option("--state-file", o->state_file,
                 "where Seq, alive counter and the last Session continue from, per\n"
                 "interface and console (default ${TMPDIR:-/tmp}/cutbox-console.IF.state)")
      ->type_name("FILE");
  app.add_option("--session", session, "send this Session (up to 16 hex digits) instead of the box's (tests)")
      ->type_name("HEX");
  app.add_option("--seq", seq, "send this Seq (0..65535) instead of the next one (tests)")->type_name("N");
  CLI::Option* keys = app.add_option("--keys", o->keys_path,
                                     "the link key store (cutbox-keys): requests are sealed and BOX_STATUS\n"
                                     "verified under its console key (default: the public TEST keys)")
                          ->type_name("FILE");
  app.add_option("--image", o->image_path, "profile NAME: the box's parameter image, where the name is found")
      ->type_name("FILE");
  const int rc = cli::parse(app, argc, argv);
  if (rc >= 0) {
    return rc;
  }
  std::string profile_arg;
  std::string cmd_word;
  bool want_profile_arg = false;
  for (const std::string& a : commands) {
    if (want_profile_arg) {
      profile_arg = a;
      want_profile_arg = false;
      continue;
    }
    const Command c = a == "engage"      ? Command::kEngage
                      : a == "profile"   ? Command::kProfile
                      : a == "disengage" ? Command::kDisengage
                      : a == "reset"     ? Command::kReset
                      : a == "tare"      ? Command::kTare
                      : a == "status"    ? Command::kStatus
                                         : Command::kNone;
    if (c == Command::kNone) {
      return cli::usage_error(app, "unknown argument '" + a + "'");
    }
    if (o->cmd != Command::kNone) {
      return cli::usage_error(app, "one command only, got a second one: '" + a + "'");
    }
    o->cmd = c;
    cmd_word = a;
    want_profile_arg = c == Command::kProfile;
  }
  if (o->cmd == Command::kProfile) {
    if (want_profile_arg || profile_arg.empty()) {
      return cli::usage_error(app, "profile needs a NAME or an INDEX 0.." + std::to_string(kProfileSlots - 1U));
    }
    std::uint64_t idx = 0;
    if (profile_arg.find_first_not_of("0123456789") == std::string::npos) {
      if (!parse_u64(profile_arg.c_str(), 0, kProfileSlots - 1U, &idx)) {
        return cli::usage_error(
            app, "profile: an INDEX is 0.." + std::to_string(kProfileSlots - 1U) + ", got '" + profile_arg + "'");
      }
      o->profile = static_cast<std::uint8_t>(idx);
    } else {
      o->profile_name = profile_arg;
      if (o->image_path.empty()) {
        return cli::usage_error(app, "profile " + profile_arg +
                                         ": a name needs --image FILE (the box's image; the box reports the index "
                                         "only), or give the INDEX");
      }
    }
  } else if (!o->image_path.empty()) {
    return cli::usage_error(app, "--image is for profile NAME only");
  }
  std::int64_t n = 0;
  std::uint64_t u = 0;
  if (!mode.empty() || app.count("--mode") > 0) {
    if (!value_of_name("Mode", mode, &n) || n == 0) {
      return cli::usage_error(app, "--mode wants T, U or C, got '" + mode + "'");
    }
    o->mode = static_cast<Mode>(n);
  }
  if (app.count("--wait-state") > 0) {
    if (!value_of_name("State", wait_state, &n)) {
      return cli::usage_error(app, "--wait-state wants one of " + value_names("State") + ", got '" + wait_state + "'");
    }
    o->wait = true;
    o->wait_state = static_cast<State>(n);
  }
  if (app.count("--timeout") > 0 && !parse_double(timeout.c_str(), 0.01, 86400.0, &o->timeout_s)) {
    return cli::usage_error(app, "--timeout wants a positive number of seconds, got '" + timeout + "'");
  }
  if (app.count("--console") > 0) {
    if (!parse_u64(console.c_str(), 0, kConsoleCount - 1U, &u)) {
      return cli::usage_error(
          app, "--console wants a console ID 0.." + std::to_string(kConsoleCount - 1U) + ", got '" + console + "'");
    }
    o->console = static_cast<std::uint8_t>(u);
  }
  if (app.count("--session") > 0) {
    if (!parse_hex64(session, &o->session)) {
      return cli::usage_error(app, "--session wants 1..16 hex digits (optionally 0x...), got '" + session + "'");
    }
    o->force_session = true;
  }
  if (app.count("--seq") > 0) {
    if (!parse_u64(seq.c_str(), 0, 65535, &u)) {
      return cli::usage_error(app, "--seq wants 0..65535, got '" + seq + "'");
    }
    o->seq = static_cast<std::uint16_t>(u);
    o->force_seq = true;
  }
  if (keys->count() > 0 && o->keys_path.empty()) {
    return cli::usage_error(app, "--keys wants a key store file");
  }
  if (o->ifname.empty()) {
    return cli::usage_error(app, "--if is required");
  }
  if (o->ifname.find_first_of(" \t\n") != std::string::npos) {
    return cli::usage_error(app, "--if: an interface name has no white space, got '" + o->ifname + "'");
  }
  if (o->cmd == Command::kNone) {
    return cli::usage_error(app, "a command is required: engage, disengage, reset, tare, profile or status");
  }
  if (o->follow && o->cmd != Command::kStatus) {
    return cli::usage_error(app, "--follow is for status only, not " + cmd_word);
  }
  if (o->follow && o->wait) {
    return cli::usage_error(app, "--follow and --wait-state: one or the other");
  }
  if (o->cmd == Command::kEngage && o->mode == Mode::kNone) {
    return cli::usage_error(app, "engage needs --mode T|U|C");
  }
  if (o->cmd != Command::kEngage && o->mode != Mode::kNone) {
    return cli::usage_error(app, "--mode is for engage only");
  }
  if (o->cmd == Command::kStatus && (o->force_session || o->force_seq)) {
    return cli::usage_error(app, "--session and --seq are for a request (status sends nothing)");
  }
  if (o->state_file.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    o->state_file =
        std::string(tmp != nullptr && *tmp != '\0' ? tmp : "/tmp") + "/cutbox-console." + o->ifname + ".state";
  }
  return -1;
}

/// profile NAME: its index in the image at --image (exit 1 when the image does
/// not load or holds no such name, naming the profiles it does hold).
bool resolve_profile(Options* o) {
  std::vector<std::uint8_t> bytes;
  std::string err;
  Params p = default_params();
  if (!read_image_file(o->image_path, &bytes, &err)) {
    std::fprintf(stderr, "cutbox-console: --image: %s\n", err.c_str());
    return false;
  }
  const std::uint16_t code = decode_param_image(bytes.data(), bytes.size(), &p, nullptr);
  if (code != 0) {
    std::fprintf(stderr, "cutbox-console: --image %s: %s\n", o->image_path.c_str(),
                 describe_param_subcode(code).c_str());
    return false;
  }
  const std::size_t i = find_profile(p, o->profile_name.c_str());
  if (i >= kProfileSlots) {
    std::string names;
    for (std::size_t k = 0; k < profile_count(p); ++k) {
      names += (k != 0 ? ", " : "") + std::to_string(k) + " " + profile_name(p, k).c_str();
    }
    std::fprintf(stderr, "cutbox-console: %s holds no profile '%s' (it holds %s)\n", o->image_path.c_str(),
                 o->profile_name.c_str(), names.c_str());
    return false;
  }
  o->profile = static_cast<std::uint8_t>(i);
  return true;
}

int run(int argc, char** argv) {
  auto app = cli::make_app("cutbox-console", kSynopsis, kCommands, kFooter);
  Options opt;
  const int rc = parse_args(*app, argc, argv, &opt);
  if (rc >= 0) {
    return rc;
  }
  std::string err;
  if (opt.follow && !install_stop_handlers(&err)) {  // SIGINT/SIGTERM end --follow with exit 0
    std::fprintf(stderr, "cutbox-console: %s\n", err.c_str());
    return 1;
  }
  if (!opt.profile_name.empty() && !resolve_profile(&opt)) {
    return 1;
  }
  LoadedKeys keys;
  if (!load_keys(opt.keys_path, &keys, &err)) {
    std::fprintf(stderr, "cutbox-console: %s\n", err.c_str());
    return 1;
  }
  const bool console_key = keys.store.link(auth::Link::kConsole).present;
  if (!console_key && opt.cmd != Command::kDisengage) {
    std::fprintf(stderr,
                 "cutbox-console: %s has no console key: BOX_STATUS cannot be verified and a request would be "
                 "refused (REFUSED_AUTH); only disengage works without it\n",
                 opt.keys_path.c_str());
    return 1;
  }
  // The console link's end: the key of the Session a request carries (sealing)
  // and the BOX_STATUS verifier; the store's copy of the keys is wiped.
  LinkEnd sealer(auth::Link::kConsole, keys.store, 0);
  StatusAuth auth(keys.store);
  auth::wipe(&keys.store, sizeof keys.store);
  SocketCanConfig pc;
  pc.ifname = opt.ifname;
  pc.rx_ids = {proto::kIdBoxStatus};
  pc.rx_id_count = 1;
  pc.error_frames = false;
  SocketCanPort port(pc);
  if (!port.open(&err)) {
    std::fprintf(stderr, "cutbox-console: %s\n", err.c_str());
    return 1;
  }
  const std::string warning = test_keys_warning("cutbox-console", keys);
  if (!warning.empty()) {
    std::fprintf(stderr, "%s\n", warning.c_str());
  }
  MonotonicClock clock;
  if (opt.follow) {
    return follow_status(port, clock, auth, FollowSetup{opt.ifname, opt.console, opt.json, opt.timeout_s}, stop_flag(),
                         stdout, stderr);
  }
  const auto timeout_us = static_cast<std::uint64_t>(opt.timeout_s * 1e6);
  const std::uint64_t deadline = clock.now_us() + timeout_us;
  Seen seen;
  const bool request = opt.cmd != Command::kStatus;
  const bool disengage = opt.cmd == Command::kDisengage;

  // Engage and reset need this boot's Session and the console's consumed Seq (page 1).
  if (request && !disengage && !wait_for_page1(port, clock, deadline, auth, &seen, opt.ifname, opt.timeout_s)) {
    return 1;
  }

  Sent sent{0, clock.now_us()};
  if (request && !send_request(opt, seen, console_key, sealer, port, clock, &sent)) {
    return 1;
  }
  const std::uint16_t sent_seq = sent.seq;
  const std::uint64_t sent_at = sent.at_us;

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
  report_mac_failures(auth, opt.ifname);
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
    remember_session(opt, seen.v.session);  // for the next DISENGAGE
  }
  bool reached = true;
  bool tare_ok = opt.cmd != Command::kTare;
  if (opt.cmd == Command::kTare && seen.consumed(opt.console, sent_seq) > 0) {
    // TARE_STARTED, then TARE_DONE after tare.ms, or the reason it stopped; and
    // the next page 1 (the bias).
    const auto ended = [](Event e) { return e != Event::kTareStarted; };
    const std::uint64_t tare_deadline = clock.now_us() + timeout_us;
    bool done_page0 = ended(seen.v.event);
    seen.page1_after_request = false;
    tare_ok = read_status(port, clock, tare_deadline, auth, &seen,
                          [&seen, &done_page0, &ended](std::uint8_t page, std::uint64_t) {
                            if (page == 0 && ended(seen.v.event)) {
                              done_page0 = true;
                            } else if (page == 1 && done_page0) {
                              seen.page1_after_request = true;
                            }
                            return done_page0 && seen.page1_after_request;
                          }) &&
              seen.v.event == Event::kTareDone;
  }
  if (opt.wait && seen.v.state != opt.wait_state) {
    const std::uint64_t wait_deadline = clock.now_us() + timeout_us;
    const std::uint64_t failed_before = auth.failed();
    reached = read_status(port, clock, wait_deadline, auth, &seen,
                          [&seen, &opt](std::uint8_t, std::uint64_t) { return seen.v.state == opt.wait_state; });
    if (auth.failed() > failed_before) {
      std::fprintf(stderr, "cutbox-console: %" PRIu64 " more %s on %s while waiting for %s\n",
                   auth.failed() - failed_before, kStatusMacFailure, opt.ifname.c_str(),
                   value_name("State", static_cast<int>(opt.wait_state)));
    }
  }
  if (opt.json) {
    std::printf("%s\n", status_json(seen, opt.console, request, sent_seq).dump().c_str());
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
  if (!tare_ok) {
    std::fprintf(stderr, "cutbox-console: the tare did not complete: event %s\n",
                 value_name("Event", static_cast<int>(seen.v.event)));
    return 1;
  }
  if (opt.cmd == Command::kProfile) {
    const bool selected = seen.consumed(opt.console, sent_seq) > 0 && seen.v.event == Event::kProfileSelected &&
                          seen.page1_after_request && seen.v.profile == opt.profile;
    if (!selected) {
      std::fprintf(stderr, "cutbox-console: profile %u not selected: event %s, the box's profile %u\n",
                   static_cast<unsigned>(opt.profile), value_name("Event", static_cast<int>(seen.v.event)),
                   static_cast<unsigned>(seen.v.profile));
      return 1;
    }
  }
  return 0;
}

}  // namespace
}  // namespace cutbox::tools::console

int main(int argc, char** argv) { return cutbox::tools::console::run(argc, argv); }
