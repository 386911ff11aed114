// cutbox-console's view of BOX_STATUS: the frames it reads (only those whose
// MAC verified, tools::StatusAuth), page 0 and page 1 merged, and the two ways
// it prints them (one text line, one JSON object). Helpers of cutbox_console.cc.
//
// Authentication (DESIGN.md "Security profile"). --keys FILE is the link key
// store (cutbox-keys; owner-only mode unless it holds exactly the public TEST
// store); without it the public TEST keys, said once on stderr. Only the
// console key is used, never printed. Every OPERATOR_CMD is sealed under
// KDF(K_console, link || Session) of the Session it carries (the box's, learned
// from a verified page 1, or the state file's / --session's), freshness
// operator_freshness(console, Seq). Every BOX_STATUS is verified under the same
// key before the console believes it (tools::StatusAuth: a page 1 vouches for
// its own Session, page 0 is verified under the Session of a verified page 1,
// the cycle's high word is found once per Session); frames that fail are
// counted and reported on stderr ("BOX_STATUS failed its MAC: wrong console key
// or a forged status") and never used. A DISENGAGE is sent even without a
// Session or a console key (then unsealed): the box honours it whatever its
// MAC. The status printed gains page 1's authentication fields: key IDs, MAC
// failures per link, not-yet-keyed count.
//
// status --follow (follow_status): the first verified page 0 is printed as the
// baseline, then one line per verified frame whose followed fields (state,
// mode, phase, fault, sub-code, event, blocked-by, absent nodes, the nodes'
// Enabled and Limited bits, the slave's chain; never the cycle, the fault's
// cycle, ages, latencies, the box's limit flags or counters, which move every
// cycle) differ from the last line's, until a stop signal (exit 0) or
// --timeout S without a verified BOX_STATUS (exit 1: the box stopped). Frames
// that fail their MAC are never printed; their count is said at the end.
// Host side: allocates, prints.
#pragma once

#include <algorithm>
#include <array>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "clock.h"
#include "cutbox/node_codec.h"
#include "port.h"
#include "socketcan_port.h"
#include "tools/tool_support.h"

namespace cutbox::tools::console {

/// BOX_STATUS as read so far: page 0 and page 1 fields merged, and which were seen.
struct Seen {
  proto::StatusView v;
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

/// The status line after "cutbox-console: BOX_STATUS ": state, mode, phase,
/// fault, what blocks engage, the nodes' bits, echo ages, bus counters, then
/// page 1's fields (Session, this console's consumed Seq, key IDs, MAC
/// failures) and, after a request, the Seq sent and whether it was consumed.
std::string status_text(const Seen& seen, unsigned console, bool sent, std::uint16_t sent_seq);

/// The same as one JSON object (page 1's fields null without a page 1).
nlohmann::ordered_json status_json(const Seen& seen, unsigned console, bool sent, std::uint16_t sent_seq);

/// Reads BOX_STATUS frames until `enough(frame page, receive time us)` holds
/// or the deadline passes; true when it held. Only frames whose MAC verified
/// (StatusAuth, in receive order) are merged into *seen and shown to `enough`.
template <typename Pred>
bool read_status(Port& port, Clock& clock, std::uint64_t deadline_us, StatusAuth& auth, Seen* seen, Pred enough) {
  std::array<proto::CanFrame, 64> rx{};
  std::vector<StatusAuth::Frame> good;
  while (true) {
    const std::size_t n = port.recv_all(rx.data(), rx.size());
    for (std::size_t i = 0; i < n; ++i) {
      proto::StatusView s;
      if (rx[i].id != proto::kIdBoxStatus || proto::decode_status(rx[i], &s) != proto::Integrity::kOk) {
        continue;
      }
      good.clear();
      auth.take(rx[i], s, &good);
      seen->verified = auth.verified();
      seen->mac_failed = auth.failed();
      for (const StatusAuth::Frame& g : good) {
        proto::StatusView m = seen->v;  // the other page's fields stay
        (void)proto::decode_status(g.frame, &m);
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

/// Said once, when the run ends: frames that failed their MAC were never believed.
void report_mac_failures(const StatusAuth& auth, const std::string& ifname);

/// Engage and reset: reads until a verified page 1 (the box's Session and this
/// console's consumed Seq) or the deadline; false after saying why on stderr.
bool wait_for_page1(SocketCanPort& port, Clock& clock, std::uint64_t deadline_us, StatusAuth& auth, Seen* seen,
                    const std::string& ifname, double timeout_s);

// ----------------------------------------------------------------- --follow

/// The status_json keys of the followed fields (see the header) that differ
/// between `before` and `now`, in status_json's order: state, mode, phase,
/// fault, fault_sub, event, blocked_by, absent_mask, master_enabled,
/// slave_enabled, master_limited, slave_limited, chain_closed. Empty when
/// only the cycle, ages, latencies, counters or page 1 fields differ.
std::vector<std::string> status_changes(const proto::StatusView& before, const proto::StatusView& now);

/// One --follow line, without its newline, for the merged status `seen`
/// against `before` (the status of the last line printed; nullptr: the
/// baseline, every followed field given); "" when no followed field changed.
/// Text, in status_text's words and values: "cycle N: state IDLE -> FAULT,
/// absent - -> MS" and "cycle N: baseline: state IDLE, mode NONE, ...".
/// JSON: status_json() (nothing sent) plus "changed" (status_changes'
/// keys; the baseline: every followed key) and "baseline".
std::string follow_line(const proto::StatusView* before, const Seen& seen, unsigned console, bool json);

/// What status --follow prints and how long it waits.
struct FollowSetup {
  std::string ifname;      ///< for messages
  unsigned console = 0;    ///< the console ID whose Seq the JSON names
  bool json = false;       ///< JSON Lines instead of text
  double timeout_s = 5.0;  ///< without a verified BOX_STATUS this long: exit 1
};

/// status --follow: reads BOX_STATUS from `port` (verified by `auth`) and
/// prints the baseline and each change (follow_line) on `out`, flushed line by
/// line, until *stop is nonzero (returns 0) or setup.timeout_s pass without a
/// verified BOX_STATUS (returns 1, said on `err` naming the interface). Ends
/// with one line on `err`: the lines printed, the frames verified and those
/// that failed their MAC (never printed).
int follow_status(Port& port, Clock& clock, StatusAuth& auth, const FollowSetup& setup,
                  const volatile std::sig_atomic_t* stop, std::FILE* out, std::FILE* err);

}  // namespace cutbox::tools::console
