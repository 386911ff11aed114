// cutbox-replay: feeds a recorded candump -L log into Box::step() and writes
// the box's frames:
//
//   cutbox-replay IN.log [--params FILE | --image FILE | --store FILE] [--keys FILE] [--compare] > OUT.log
//
// Cycles. The box's own frames in the log (MASTER_CMD, SLAVE_CMD, BOX_STATUS,
// BOX_TRACE, KEY_SESSION) mark the cycle boundaries: a run of consecutive box
// frames with one timestamp, none repeating its (ID, interface; for
// KEY_SESSION its Link too), is one cycle, stepped at that timestamp with
// every other frame read since the previous cycle (device states, the nodes'
// and consoles' KEY_HELLO, OPERATOR_CMD, anything else) in log order, each
// with its interface (vcanN / canN -> bus N) and timestamp. The recorded box frames themselves are
// not fed back (the box never receives its own frames). The box runs on the
// same parameters as the recording (--params / --image / --store; default the schema
// defaults); BOX_TRACE on interface 2 selects the trace's own interface. The
// box's Session (CONTROL_SPEC 7: requests are accepted only for it) is the
// recording's: read from the log's first BOX_STATUS page 1 (SessionLo/Hi)
// before replaying, else from its first intact OPERATOR_CMD (a log shorter
// than one page 1 period), else 0 (said on stderr).
// Keys (DESIGN.md "Security profile", docs/authentication.md). The box runs
// on the link keys of --keys FILE (cutbox-keys; owner-only mode unless it holds
// exactly the public TEST store), default the public TEST keys (named in the
// summary); no key is ever printed. The recorded handshake is replayed like
// any other input: the nodes' KEY_HELLO frames reach the box again, so with the
// recording's Session and the same store it derives the same session keys
// (KDF(K_link, link || Session || Nonce)) and the console key, and its
// KEY_SESSION, commands and BOX_STATUS carry the recorded MACs. Another store
// gives other MACs from the first KEY_SESSION on (and states that fail theirs).
// Output: the replayed box's frames in candump -L, stamped with the cycle's
// timestamp, on the interfaces it sends them to. Replaying a cutbox-trial log
// with the same build, parameters and key store reproduces its box frames bit
// for bit.
// --compare: also compares the replayed frames with the recorded ones, cycle by
// cycle, and reports the count of cycles that differ (exit 1 when any does).
//
// Malformed lines are counted (by reason, first examples with their line
// numbers) and skipped; the summary goes to stderr. Exit 0; 1 the log cannot
// be read, the parameters are invalid, the key store cannot be read, or
// --compare found a difference; 2 usage.
#include <cinttypes>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "command_line.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "study/candump.h"
#include "tools/tool_support.h"

namespace cutbox {
namespace {

constexpr const char* kSynopsis =
    "cutbox-replay IN.log [--params FILE | --image FILE | --store FILE] [--keys FILE] [--compare] > OUT.log";
constexpr const char* kDescription =
    "Feeds the device and operator frames of a candump -L log into Box::step(), one cycle per\n"
    "group of the box's own frames in the log, and prints the box's frames (candump -L).";
constexpr const char* kFooter =
    "exit: 0 ok, 1 unreadable log, parameters or key store, or --compare found a difference; 2 usage";

int input_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-replay: %s\n", msg.c_str());
  return 1;
}

bool is_box_frame(std::uint32_t id) {
  return id == proto::kIdMasterCmd || id == proto::kIdSlaveCmd || id == proto::kIdBoxStatus ||
         id == proto::kIdBoxTrace || id == proto::kIdKeySession;
}

/// Two box frames the box sends at most once per cycle: the same ID on the same
/// interface (KEY_SESSION: and the same Link, byte 3; a shared bus carries the
/// master's and the slave's in one cycle).
bool same_slot(const proto::CanFrame& a, const proto::CanFrame& b) {
  return a.id == b.id && a.iface == b.iface && (a.id != proto::kIdKeySession || a.data[3] == b.data[3]);
}

bool same_frame(const proto::CanFrame& a, const proto::CanFrame& b) {
  if (a.id != b.id || a.len != b.len || a.fd != b.fd || a.brs != b.brs || a.iface != b.iface) {
    return false;
  }
  for (std::size_t i = 0; i < a.len; ++i) {
    if (a.data[i] != b.data[i]) {
      return false;
    }
  }
  return true;
}

int run(int argc, char** argv) {
  auto app = cli::make_app("cutbox-replay", kSynopsis, kDescription, kFooter);
  std::string in_path;
  tools::ParamsChoice choice;
  std::string keys_path;
  bool compare = false;
  app->add_option("IN.log", in_path, "the recorded candump -L log")->required();
  tools::add_params_options(*app, &choice, "the box's");  // as the recording ran
  CLI::Option* keys_opt = app->add_option(
      "--keys", keys_path, "the link key store the recording ran on (cutbox-keys; default the public TEST keys)");
  app->add_flag("--compare", compare, "compare with the recorded box frames; exit 1 when a cycle differs");
  const int pr = cli::parse(*app, argc, argv);
  if (pr >= 0) return pr;
  if (keys_opt->count() > 0 && keys_path.empty()) return cli::usage_error(*app, "--keys needs a key store file");
  tools::LoadedParams lp;
  std::string err;
  if (!tools::load_params(choice, &lp, &err)) return input_error(err);
  tools::LoadedKeys lk;
  if (!tools::load_keys(keys_path, &lk, &err)) return input_error(err);
  std::ifstream in(in_path);
  if (!in) return input_error(in_path + ": cannot read");

  // Pass 1: the box's config from the recording: the trace's interface
  // (BOX_TRACE on bus 2: its own interface) and the Session (BOX_STATUS page
  // 1, else an OPERATOR_CMD). Pass 2 replays; both stream the file.
  bool trace_own = false;
  bool have_session = false;
  bool have_op_session = false;
  std::uint64_t session = 0;
  std::uint64_t op_session = 0;
  std::string line;
  {
    proto::CanFrame f;
    std::string why;
    while (std::getline(in, line) && !(trace_own && have_session)) {
      if (!study::parse_candump_line(line, &f, &why)) {
        continue;
      }
      if (f.id == proto::kIdBoxTrace && f.iface == kBusTrace) {
        trace_own = true;
      }
      proto::StatusView st;
      if (!have_session && f.id == proto::kIdBoxStatus && proto::decode_status(f, &st) == proto::Integrity::kOk &&
          st.page == 1) {
        have_session = true;
        session = st.session;
      }
      proto::OperatorView ov;
      if (!have_op_session && f.id == proto::kIdOperatorCmd &&
          proto::decode_operator(f, &ov) == proto::Integrity::kOk) {
        have_op_session = true;
        op_session = ov.session;
      }
    }
    in.clear();
    in.seekg(0);
  }
  if (!have_session) {
    if (have_op_session) {
      session = op_session;
      std::fprintf(stderr,
                   "cutbox-replay: %s: no BOX_STATUS page 1: the Session is the first OPERATOR_CMD's, "
                   "0x%016" PRIx64 "\n",
                   in_path.c_str(), session);
    } else {
      std::fprintf(stderr, "cutbox-replay: %s: no BOX_STATUS page 1 and no OPERATOR_CMD: Session 0\n", in_path.c_str());
    }
  }
  std::map<std::string, std::uint64_t> malformed;
  std::vector<std::string> examples;
  std::uint64_t lineno = 0;
  std::uint64_t bad = 0;
  std::uint64_t nframes = 0;

  BoxConfig bc;
  bc.trace_own_iface = trace_own;
  bc.session = session;
  KeyRing keys(lk.store);  // the recording's link keys; the ring outlives the box
  auth::wipe(&lk.store, sizeof lk.store);
  attach_keys(keys, &bc);
  Box box(lp.params, 0, bc);
  std::vector<proto::CanFrame> rx;
  std::vector<proto::CanFrame> recorded;  // the current group's recorded box frames
  std::string out;
  out.reserve(1U << 20U);
  std::uint64_t cycles = 0;
  std::uint64_t box_frames = 0;
  std::uint64_t differing = 0;
  std::uint64_t first_diff_cycle = 0;
  bool in_group = false;
  std::uint64_t group_ts = 0;

  auto close_group = [&]() {
    if (!in_group) {
      return;
    }
    const Box::TxBatch& tx = box.step(CycleInput{group_ts, rx.data(), rx.size()});
    rx.clear();
    ++cycles;
    bool same = tx.count == recorded.size();
    for (std::size_t i = 0; i < tx.count; ++i) {
      proto::CanFrame f = tx.frames[i];
      f.timestamp_us = group_ts;
      study::append_candump_line(&out, f);
      ++box_frames;
      if (same && !same_frame(f, recorded[i])) {
        same = false;
      }
    }
    if (!same) {
      if (differing == 0) {
        first_diff_cycle = cycles;
      }
      ++differing;
    }
    recorded.clear();
    in_group = false;
    if (out.size() > (1U << 20U) - 1024U) {
      std::fwrite(out.data(), 1, out.size(), stdout);
      out.clear();
    }
  };

  while (std::getline(in, line)) {
    ++lineno;
    proto::CanFrame f;
    std::string why;
    if (!study::parse_candump_line(line, &f, &why)) {
      if (!why.empty()) {
        ++bad;
        ++malformed[why];
        if (examples.size() < 3) {
          examples.push_back("line " + std::to_string(lineno) + ": " + why);
        }
      }
      continue;
    }
    ++nframes;
    if (is_box_frame(f.id)) {
      bool repeat = false;
      for (const proto::CanFrame& g : recorded) {
        repeat = repeat || same_slot(g, f);
      }
      if (in_group && (f.timestamp_us != group_ts || repeat)) {
        close_group();
      }
      if (!in_group) {
        in_group = true;
        group_ts = f.timestamp_us;
      }
      recorded.push_back(f);
    } else {
      close_group();
      rx.push_back(f);
    }
  }
  close_group();
  std::fwrite(out.data(), 1, out.size(), stdout);
  std::fflush(stdout);

  std::fprintf(stderr, "cutbox-replay: %s: %" PRIu64 " lines, %" PRIu64 " frames, %" PRIu64 " malformed",
               in_path.c_str(), lineno, nframes, bad);
  for (const auto& [why, n] : malformed) {
    std::fprintf(stderr, " [%s: %" PRIu64 "]", why.c_str(), n);
  }
  std::fprintf(stderr, "; %" PRIu64 " cycles, %" PRIu64 " box frames written (%s; Session 0x%016" PRIx64 "; %s)\n",
               cycles, box_frames, lp.note.c_str(), session, lk.note.c_str());
  for (const std::string& e : examples) {
    std::fprintf(stderr, "cutbox-replay:   malformed %s\n", e.c_str());
  }
  if (!rx.empty()) {
    std::fprintf(stderr, "cutbox-replay: %zu frames after the last box frame were not replayed\n", rx.size());
  }
  if (compare) {
    std::fprintf(stderr, "cutbox-replay: compare: %" PRIu64 " of %" PRIu64 " cycles differ", differing, cycles);
    if (differing > 0) {
      std::fprintf(stderr, " (first: cycle %" PRIu64 ")", first_diff_cycle);
    }
    std::fprintf(stderr, "\n");
    return differing == 0 ? 0 : 1;
  }
  return 0;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
