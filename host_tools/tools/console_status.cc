#include "tools/console_status.h"

#include <cinttypes>
#include <cstdio>
#include <cstring>

#include "stop_signal.h"

namespace cutbox::tools::console {
namespace {

const char* yes_no(bool b) { return b ? "1" : "0"; }

/// The absent nodes as status_text gives them: "M", "S", "MS", "-" for none.
std::string absent_text(std::uint8_t mask) {
  std::string a;
  if ((mask & 1U) != 0) {
    a += 'M';
  }
  if ((mask & 2U) != 0) {
    a += 'S';
  }
  return mask == 0 ? "-" : a;
}

std::string named(const char* table, int value) { return value_name(table, value); }

/// One field --follow follows: its status_json key, its words in status_text,
/// its raw value (what is compared) and its value as status_text prints it.
struct Followed {
  const char* key;
  const char* words;
  std::int64_t (*raw)(const proto::StatusView&);
  std::string (*text)(const proto::StatusView&);
};

using V = proto::StatusView;
constexpr std::array<Followed, 13> kFollowed{{
    {"state", "state", [](const V& s) -> std::int64_t { return static_cast<int>(s.state); },
     [](const V& s) { return named("State", static_cast<int>(s.state)); }},
    {"mode", "mode", [](const V& s) -> std::int64_t { return static_cast<int>(s.mode); },
     [](const V& s) { return named("Mode", static_cast<int>(s.mode)); }},
    {"phase", "phase", [](const V& s) -> std::int64_t { return static_cast<int>(s.phase); },
     [](const V& s) { return named("Phase", static_cast<int>(s.phase)); }},
    {"fault", "fault", [](const V& s) -> std::int64_t { return static_cast<int>(s.fault); },
     [](const V& s) { return named("FaultCode", static_cast<int>(s.fault)); }},
    {"fault_sub", "sub-code", [](const V& s) -> std::int64_t { return s.fault_sub; },
     [](const V& s) {
       char b[16];
       std::snprintf(b, sizeof b, "0x%04X", static_cast<unsigned>(s.fault_sub));
       return std::string(b);
     }},
    {"event", "event", [](const V& s) -> std::int64_t { return static_cast<int>(s.event); },
     [](const V& s) { return named("Event", static_cast<int>(s.event)); }},
    {"blocked_by", "blocked-by", [](const V& s) -> std::int64_t { return static_cast<int>(s.blocked_by); },
     [](const V& s) { return named("Event", static_cast<int>(s.blocked_by)); }},
    {"absent_mask", "absent", [](const V& s) -> std::int64_t { return s.absent_mask; },
     [](const V& s) { return absent_text(s.absent_mask); }},
    {"master_enabled", "enabled master", [](const V& s) -> std::int64_t { return s.master_enabled ? 1 : 0; },
     [](const V& s) { return std::string(yes_no(s.master_enabled)); }},
    {"slave_enabled", "enabled slave", [](const V& s) -> std::int64_t { return s.slave_enabled ? 1 : 0; },
     [](const V& s) { return std::string(yes_no(s.slave_enabled)); }},
    {"master_limited", "limited master", [](const V& s) -> std::int64_t { return s.master_limited ? 1 : 0; },
     [](const V& s) { return std::string(yes_no(s.master_limited)); }},
    {"slave_limited", "limited slave", [](const V& s) -> std::int64_t { return s.slave_limited ? 1 : 0; },
     [](const V& s) { return std::string(yes_no(s.slave_limited)); }},
    {"chain_closed", "chain", [](const V& s) -> std::int64_t { return s.chain_closed ? 1 : 0; },
     [](const V& s) { return std::string(s.chain_closed ? "closed" : "open"); }},
}};

/// How long one read_status() call of --follow lasts at most: a stop request
/// is seen at the next frame (100 Hz) or after this.
constexpr std::uint64_t kFollowPollUs = 100000;

}  // namespace

std::string status_text(const Seen& seen, unsigned console, bool sent, std::uint16_t sent_seq) {
  const proto::StatusView& s = seen.v;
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
                  "console %u not-keyed %u tare-bias %.3f %.3f %.3f N %.4f Nm profile %u",
                  s.session, console, seq, static_cast<unsigned>(s.master_key_id),
                  static_cast<unsigned>(s.slave_key_id), static_cast<unsigned>(s.console_key_id),
                  static_cast<unsigned>(s.auth_bad_master), static_cast<unsigned>(s.auth_bad_slave),
                  static_cast<unsigned>(s.auth_bad_console), static_cast<unsigned>(s.not_keyed), s.tare_bias(0),
                  s.tare_bias(1), s.tare_bias(2), s.tare_bias(3), static_cast<unsigned>(s.profile));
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
      "cycle %u: state %s mode %s phase %s fault %s sub-code 0x%04X fault-cycle %u event %s blocked-by %s absent %s "
      "ages master %.1f ms (%u cycles%s) slave %.1f ms (%u cycles%s) enabled master %s slave %s limited master %s "
      "slave %s chain %s foreign-sender %s e2e-bad %u rx-unknown %u rx-wrong-bus %u rx-dropped %u missed %u; %s%s",
      s.cycle, value_name("State", static_cast<int>(s.state)), value_name("Mode", static_cast<int>(s.mode)),
      value_name("Phase", static_cast<int>(s.phase)), value_name("FaultCode", static_cast<int>(s.fault)),
      static_cast<unsigned>(s.fault_sub), s.fault_cycle, value_name("Event", static_cast<int>(s.event)),
      value_name("Event", static_cast<int>(s.blocked_by)), absent_text(s.absent_mask).c_str(), s.master_age_s * 1e3,
      static_cast<unsigned>(s.master_age_cycles), s.master_echo_fresh ? ", fresh" : ", not fresh", s.slave_age_s * 1e3,
      static_cast<unsigned>(s.slave_age_cycles), s.slave_echo_fresh ? ", fresh" : ", not fresh",
      yes_no(s.master_enabled), yes_no(s.slave_enabled), yes_no(s.master_limited), yes_no(s.slave_limited),
      s.chain_closed ? "closed" : "open", foreign, s.e2e_bad_total, static_cast<unsigned>(s.rx_unknown),
      static_cast<unsigned>(s.rx_wrong_bus), static_cast<unsigned>(s.rx_dropped), s.missed_deadlines, page1, sent_txt);
  return buf;
}

void report_mac_failures(const StatusAuth& auth, const std::string& ifname) {
  if (auth.failed() > 0) {
    std::fprintf(stderr, "cutbox-console: %" PRIu64 " %s on %s (%" PRIu64 " verified)\n", auth.failed(),
                 kStatusMacFailure, ifname.c_str(), auth.verified());
  }
}

bool wait_for_page1(SocketCanPort& port, Clock& clock, std::uint64_t deadline_us, StatusAuth& auth, Seen* seen,
                    const std::string& ifname, double timeout_s) {
  if (!read_status(port, clock, deadline_us, auth, seen, [](std::uint8_t page, std::uint64_t) { return page == 1; })) {
    report_mac_failures(auth, ifname);
    if (!seen->any() && seen->mac_failed > 0) {
      std::fprintf(stderr,
                   "cutbox-console: BOX_STATUS on %s but none verified within %.1f s: not believed, nothing sent\n",
                   ifname.c_str(), timeout_s);
    } else if (seen->any()) {
      std::fprintf(stderr,
                   "cutbox-console: BOX_STATUS on %s but no page 1 (the box's Session and Seq) within %.1f s: "
                   "cannot make a request for this boot (a box before frames v2?)\n",
                   ifname.c_str(), timeout_s);
    } else {
      std::fprintf(stderr, "cutbox-console: no BOX_STATUS on %s within %.1f s: is the box running on this bus?\n",
                   ifname.c_str(), timeout_s);
    }
    return false;
  }
  return true;
}

nlohmann::ordered_json status_json(const Seen& seen, unsigned console, bool sent, std::uint16_t sent_seq) {
  const proto::StatusView& s = seen.v;
  const auto name = [](const char* table, int v) { return std::string(value_name(table, v)); };
  nlohmann::ordered_json j;
  j["cycle"] = s.cycle;
  j["state"] = name("State", static_cast<int>(s.state));
  j["mode"] = name("Mode", static_cast<int>(s.mode));
  j["phase"] = name("Phase", static_cast<int>(s.phase));
  j["fault"] = name("FaultCode", static_cast<int>(s.fault));
  j["fault_sub"] = static_cast<unsigned>(s.fault_sub);
  j["fault_cycle"] = s.fault_cycle;
  j["event"] = name("Event", static_cast<int>(s.event));
  j["blocked_by"] = name("Event", static_cast<int>(s.blocked_by));
  j["absent_mask"] = static_cast<unsigned>(s.absent_mask);
  j["limit_flags"] = static_cast<unsigned>(s.limit_flags);
  j["master_age_s"] = s.master_age_s;
  j["slave_age_s"] = s.slave_age_s;
  j["master_age_cycles"] = static_cast<unsigned>(s.master_age_cycles);
  j["slave_age_cycles"] = static_cast<unsigned>(s.slave_age_cycles);
  j["master_echo_fresh"] = s.master_echo_fresh;
  j["slave_echo_fresh"] = s.slave_echo_fresh;
  j["master_enabled"] = s.master_enabled;
  j["slave_enabled"] = s.slave_enabled;
  j["master_limited"] = s.master_limited;
  j["slave_limited"] = s.slave_limited;
  j["chain_closed"] = s.chain_closed;
  j["foreign_sender"] = s.foreign_sender;
  j["foreign_id"] = static_cast<unsigned>(s.foreign_id);
  j["e2e_bad_total"] = s.e2e_bad_total;
  j["rx_unknown"] = static_cast<unsigned>(s.rx_unknown);
  j["rx_wrong_bus"] = static_cast<unsigned>(s.rx_wrong_bus);
  j["rx_dropped"] = static_cast<unsigned>(s.rx_dropped);
  j["tx_failed"] = static_cast<unsigned>(s.tx_failed);
  j["missed_deadlines"] = s.missed_deadlines;
  j["mode_change_ignored"] = static_cast<unsigned>(s.mode_change_ignored);
  j["wake_latency_max_s"] = s.wake_latency_max_s;
  j["wake_latency_avg_s"] = s.wake_latency_avg_s;
  j["compute_max_s"] = s.compute_max_s;
  j["console"] = console;
  j["seq_sent"] = nullptr;
  j["consumed"] = nullptr;
  if (sent) {
    j["seq_sent"] = static_cast<unsigned>(sent_seq);
    const int c = seen.consumed(console, sent_seq);
    if (c >= 0) {
      j["consumed"] = c > 0;
    }
  }
  j["page1"] = seen.page1;
  const char* const page1_keys[] = {"session",          "console_seq",    "console_seq_valid", "master_key_id",
                                    "slave_key_id",     "console_key_id", "auth_bad_master",   "auth_bad_slave",
                                    "auth_bad_console", "not_keyed",      "tare_bias",         "profile"};
  if (!seen.page1) {
    for (const char* k : page1_keys) {
      j[k] = nullptr;
    }
  } else {
    char session[24];
    std::snprintf(session, sizeof session, "0x%016" PRIx64, s.session);
    j["session"] = session;
    j["console_seq"] = nullptr;
    if ((s.console_seq_valid & (1U << console)) != 0) {
      j["console_seq"] = static_cast<unsigned>(s.console_seq[console]);
    }
    j["console_seq_valid"] = static_cast<unsigned>(s.console_seq_valid);
    j["console_seqs"] = nlohmann::ordered_json::array();
    for (const auto q : s.console_seq) {
      j["console_seqs"].push_back(static_cast<unsigned>(q));
    }
    j["master_key_id"] = static_cast<unsigned>(s.master_key_id);
    j["slave_key_id"] = static_cast<unsigned>(s.slave_key_id);
    j["console_key_id"] = static_cast<unsigned>(s.console_key_id);
    j["auth_bad_master"] = static_cast<unsigned>(s.auth_bad_master);
    j["auth_bad_slave"] = static_cast<unsigned>(s.auth_bad_slave);
    j["auth_bad_console"] = static_cast<unsigned>(s.auth_bad_console);
    j["not_keyed"] = static_cast<unsigned>(s.not_keyed);
    j["tare_bias"] = {s.tare_bias(0), s.tare_bias(1), s.tare_bias(2), s.tare_bias(3)};
    j["profile"] = static_cast<unsigned>(s.profile);
  }
  j["status_verified"] = seen.verified;
  j["status_mac_failed"] = seen.mac_failed;
  return j;
}

std::vector<std::string> status_changes(const proto::StatusView& before, const proto::StatusView& now) {
  std::vector<std::string> changed;
  for (const Followed& f : kFollowed) {
    if (f.raw(before) != f.raw(now)) {
      changed.emplace_back(f.key);
    }
  }
  return changed;
}

std::string follow_line(const proto::StatusView* before, const Seen& seen, unsigned console, bool json) {
  std::vector<std::string> changed;
  if (before == nullptr) {
    for (const Followed& f : kFollowed) {
      changed.emplace_back(f.key);
    }
  } else {
    changed = status_changes(*before, seen.v);
    if (changed.empty()) {
      return "";
    }
  }
  if (json) {
    nlohmann::ordered_json j = status_json(seen, console, false, 0);
    j["changed"] = changed;
    j["baseline"] = before == nullptr;
    return j.dump();
  }
  std::string line = "cycle " + std::to_string(seen.v.cycle) + (before == nullptr ? ": baseline: " : ": ");
  const char* sep = "";
  for (const Followed& f : kFollowed) {
    if (before == nullptr) {
      line += sep + std::string(f.words) + " " + f.text(seen.v);
    } else if (f.raw(*before) != f.raw(seen.v)) {
      line += sep + std::string(f.words) + " " + f.text(*before) + " -> " + f.text(seen.v);
    } else {
      continue;
    }
    sep = ", ";
  }
  return line;
}

int follow_status(Port& port, Clock& clock, StatusAuth& auth, const FollowSetup& setup,
                  const volatile std::sig_atomic_t* stop, std::FILE* out, std::FILE* err) {
  const auto timeout_us = static_cast<std::uint64_t>(setup.timeout_s * 1e6);
  Seen seen;
  proto::StatusView last;
  bool have_last = false;
  std::uint64_t lines = 0;
  std::uint64_t heard_us = clock.now_us();  // the last verified BOX_STATUS (first: the start)
  std::uint64_t failed_at_heard = auth.failed();
  bool timed_out = false;
  while (*stop == 0) {
    const std::uint64_t now = clock.now_us();
    if (now >= heard_us + timeout_us) {
      timed_out = true;
      break;
    }
    (void)read_status(port, clock, std::min(heard_us + timeout_us, now + kFollowPollUs), auth, &seen,
                      [&](std::uint8_t page, std::uint64_t) {
                        heard_us = clock.now_us();
                        failed_at_heard = auth.failed();
                        if (!have_last && page != 0) {
                          return *stop != 0;  // the baseline is a page 0 (event, absent nodes, bits)
                        }
                        const std::string line =
                            follow_line(have_last ? &last : nullptr, seen, setup.console, setup.json);
                        if (!line.empty()) {
                          std::fprintf(out, "%s\n", line.c_str());
                          std::fflush(out);
                          last = seen.v;
                          have_last = true;
                          ++lines;
                        }
                        return *stop != 0;
                      });
  }
  const char* ifname = setup.ifname.c_str();
  if (timed_out) {
    const std::uint64_t failed = auth.failed() - failed_at_heard;
    if (seen.verified == 0 && auth.failed() == 0) {
      std::fprintf(err, "cutbox-console: no BOX_STATUS on %s within %.1f s: is the box running on this bus?\n", ifname,
                   setup.timeout_s);
    } else if (failed > 0 || auth.held() > 0) {
      std::fprintf(err,
                   "cutbox-console: no verified BOX_STATUS on %s for %.1f s (%" PRIu64
                   " failed their MAC meanwhile, %zu held unverified): not believed\n",
                   ifname, setup.timeout_s, failed, auth.held());
    } else {
      std::fprintf(err, "cutbox-console: BOX_STATUS stopped on %s: none for %.1f s after cycle %u: the box stopped?\n",
                   ifname, setup.timeout_s, seen.v.cycle);
    }
  }
  std::string how = " (timeout)";
  if (!timed_out) {
    const int sig = stop_signal();
    how = sig != 0 ? std::string(" by SIG") + sigabbrev_np(sig) : std::string(" (stop requested)");
  }
  const std::string why = auth.failed() > 0 ? std::string(" (") + kStatusMacFailure + "; never printed)" : "";
  std::fprintf(err,
               "cutbox-console: follow on %s ended%s: %" PRIu64 " lines, %" PRIu64 " BOX_STATUS verified, %" PRIu64
               " failed their MAC%s\n",
               ifname, how.c_str(), lines, auth.verified(), auth.failed(), why.c_str());
  return timed_out ? 1 : 0;
}

}  // namespace cutbox::tools::console
