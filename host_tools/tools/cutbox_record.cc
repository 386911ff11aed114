// cutbox-record: records CAN (FD) traffic of one or more interfaces into a
// candump -L compatible log:
//
//   cutbox-record --if IF[,IF2...] -o FILE [--seconds N] [--batch-ms N] [--follow]
//                 [--verify [--keys FILE]]
//
// One line per frame, in the format of can-utils' `candump -L`, which
// canplayer, python-can and host_tools/analysis/cutbox_analysis/canlog.py read:
//   (1700000000.123456) vcan1 111##1<hex data>     CAN FD: flags nibble (BRS = 1)
//   (1700000000.123456) vcan0 123#DEADBEEF         classic CAN
// The time is the kernel's receive time (SO_TIMESTAMPNS, CLOCK_REALTIME), as
// candump prints it; the flags nibble is the kernel's canfd_frame.flags & 0xF
// (kernels since 6.0 add CANFD_FDF = 4 to received frames: 5 = FDF | BRS).
//
// Why not candump: under user-mode-linux every system call costs 80-200 us
// (docs/vcan.md) and candump makes a select() and a recvmsg() per frame. This
// recorder wakes every --batch-ms (default 10 ms) with clock_nanosleep and
// takes everything queued with recvmmsg() (up to 64 frames a call), so it costs
// a few system calls per batch, not per frame; the kernel receive times keep
// the timing exact. The receive buffer is enlarged (SO_RCVBUFFORCE when
// permitted, else SO_RCVBUF) to ride out guest stalls of a few hundred ms;
// frames the kernel still dropped are counted (SO_RXQ_OVFL) and reported.
//
// Lines are written in blocks of 512 KiB; the file is complete when the
// recorder exits (SIGTERM/SIGINT or --seconds), and then it prints, per
// interface, the frames recorded and dropped. With --follow each batch is
// written and flushed as it is read (one write(2) per batch), so a reader that
// follows the file (cutbox-monitor --follow, tail -f) sees a frame within about
// --batch-ms of its arrival; every line is whole when written.
//
// --verify: also checks the MAC of every intact BOX_STATUS it
// records, per interface, under the console key of --keys FILE (cutbox-keys;
// default the public TEST keys, said once on stderr), as cutbox-console does
// (tools::StatusAuth: a page 1 vouches for its Session, page 0 is verified
// under the Session of a verified page 1, a daemon restart's new Session
// included), and prints per interface how many verified, failed ("BOX_STATUS
// failed its MAC: wrong console key or a forged status", with the time of the
// first) or were left unverified (page 0 after the last page 1). The log is
// the same with or without it: frames as received, never a key.
//
// Exit status: kFooter below (--help). The sockets, the candump -L lines and
// the MAC check: tools/record_iface.h.
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "clock.h"
#include "command_line.h"
#include "cutbox/auth.h"
#include "stop_signal.h"
#include "tools/record_iface.h"
#include "tools/tool_support.h"

namespace cutbox::tools::record {
namespace {

constexpr const char* kSynopsis =
    "cutbox-record --if IF[,IF2...] -o FILE [--seconds N] [--batch-ms N] [--follow] [--verify [--keys FILE]]";
constexpr const char* kDescription =
    "Records every frame of the interfaces into FILE in candump -L format (kernel receive\n"
    "time, CAN FD flags nibble), until SIGTERM/SIGINT or N seconds.";
constexpr const char* kFooter =
    "Exit status: 0 recorded; 1 an interface cannot be opened, the file written or the key store read;\n"
    "2 usage.";

struct Args {
  std::vector<Iface> ifaces;
  std::string path;
  double seconds = 0.0;
  std::uint64_t batch_ms = 10;
  bool follow = false;
  bool verify = false;
  std::string keys_path;
};

/// -1: go on; else the exit code (help, version, usage error).
int parse_args(CLI::App& app, int argc, char** argv, Args* a) {
  std::vector<std::string> ifs;
  std::string seconds;
  std::string batch;
  app.add_option("--if", ifs, "the interfaces, comma-separated (or --if given again)")
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->allow_extra_args(false)
      ->type_name("IF[,IF2...]");
  app.add_option("-o", a->path, "the log written (candump -L)")->type_name("FILE");
  app.add_option("--seconds", seconds, "stop after N seconds (default: until SIGTERM/SIGINT)")->type_name("N");
  app.add_option("--batch-ms", batch, "read the queues every N ms (default 10; 1..1000)")->type_name("N");
  app.add_flag("--follow", a->follow,
               "write and flush every batch (for a reader following the file: cutbox-monitor --follow)");
  app.add_flag("--verify", a->verify, "check the MAC of every BOX_STATUS recorded (console key) and report");
  CLI::Option* keys = app.add_option("--keys", a->keys_path,
                                     "the link key store for --verify (cutbox-keys; default the public TEST keys)")
                          ->type_name("FILE");
  const int rc = cli::parse(app, argc, argv);
  if (rc >= 0) {
    return rc;
  }
  for (const std::string& v : ifs) {
    std::size_t pos = 0;
    while (pos <= v.size()) {
      const std::size_t comma = std::min(v.find(',', pos), v.size());
      Iface f;
      f.name = v.substr(pos, comma - pos);
      if (f.name.empty()) {
        return cli::usage_error(app, "--if: empty interface name in '" + v + "'");
      }
      a->ifaces.push_back(std::move(f));
      pos = comma + 1;
    }
  }
  if (keys->count() > 0 && a->keys_path.empty()) {
    return cli::usage_error(app, "--keys wants a key store file");
  }
  if (app.count("--seconds") > 0 && !parse_double(seconds.c_str(), 0.001, 1e7, &a->seconds)) {
    return cli::usage_error(app, "--seconds wants a positive number, got '" + seconds + "'");
  }
  if (app.count("--batch-ms") > 0 && !parse_u64(batch.c_str(), 1, 1000, &a->batch_ms)) {
    return cli::usage_error(app, "--batch-ms wants 1..1000, got '" + batch + "'");
  }
  if (a->ifaces.empty()) {
    return cli::usage_error(app, "--if is required");
  }
  if (a->path.empty()) {
    return cli::usage_error(app, "-o FILE is required");
  }
  if (!a->keys_path.empty() && !a->verify) {
    return cli::usage_error(app, "--keys is for --verify (the recorder uses the keys only to check BOX_STATUS)");
  }
  return -1;
}

int run(int argc, char** argv) {
  auto app = cli::make_app("cutbox-record", kSynopsis, kDescription, kFooter);
  Args args;
  const int rc = parse_args(*app, argc, argv, &args);
  if (rc >= 0) {
    return rc;
  }
  std::vector<Iface>& ifaces = args.ifaces;
  const std::string& path = args.path;
  const bool verify = args.verify;
  const std::string& keys_path = args.keys_path;
  const std::uint64_t batch_ms = args.batch_ms;
  const double seconds = args.seconds;
  std::string err;
  LoadedKeys keys;
  if (verify) {
    if (!load_keys(keys_path, &keys, &err)) {
      std::fprintf(stderr, "cutbox-record: %s\n", err.c_str());
      return 1;
    }
    if (!keys.store.link(auth::Link::kConsole).present) {
      std::fprintf(stderr, "cutbox-record: %s has no console key: --verify has nothing to check BOX_STATUS with\n",
                   keys_path.c_str());
      return 1;
    }
    for (Iface& f : ifaces) {
      f.auth = std::make_unique<StatusAuth>(keys.store);
    }
    auth::wipe(&keys.store, sizeof keys.store);
  }
  for (Iface& f : ifaces) {
    if (!open_iface(&f, &err)) {
      std::fprintf(stderr, "cutbox-record: %s\n", err.c_str());
      return 1;
    }
  }
  std::FILE* out = std::fopen(path.c_str(), "w");
  if (out == nullptr) {
    std::fprintf(stderr, "cutbox-record: cannot write %s: %s\n", path.c_str(), std::strerror(errno));
    return 1;
  }
  if (!install_stop_handlers(&err)) {
    std::fprintf(stderr, "cutbox-record: %s\n", err.c_str());
    std::fclose(out);
    return 1;
  }
  std::string names;
  for (const Iface& f : ifaces) {
    names += (names.empty() ? "" : ",") + f.name + " (rcvbuf " + std::to_string(f.rcvbuf / 1024) + " KiB)";
  }
  std::printf("cutbox-record: recording %s into %s every %" PRIu64 " ms%s\n", names.c_str(), path.c_str(), batch_ms,
              verify ? "; verifying BOX_STATUS MACs" : "");
  std::fflush(stdout);
  const std::string warning = verify ? test_keys_warning("cutbox-record", keys) : std::string();
  if (!warning.empty()) {
    std::fprintf(stderr, "%s\n", warning.c_str());
  }

  MonotonicClock clock;
  const std::uint64_t t0 = clock.now_us();
  const std::uint64_t t_end = seconds > 0.0 ? t0 + static_cast<std::uint64_t>(seconds * 1e6) : UINT64_MAX;
  std::uint64_t next = t0;
  std::string buf;
  buf.reserve(std::size_t{1} << 20);
  bool write_failed = false;
  const volatile std::sig_atomic_t* stop = stop_flag();
  while (true) {
    const bool last = *stop != 0 || clock.now_us() >= t_end;
    for (Iface& f : ifaces) {
      drain(&f, &buf);
    }
    if (buf.size() >= (std::size_t{1} << 19) || last || (args.follow && !buf.empty())) {
      if (!buf.empty() && std::fwrite(buf.data(), 1, buf.size(), out) != buf.size()) {
        write_failed = true;
      }
      if (args.follow && std::fflush(out) != 0) {
        write_failed = true;
      }
      buf.clear();
    }
    if (last || write_failed) {
      break;
    }
    next += batch_ms * 1000U;
    const std::uint64_t now = clock.now_us();
    if (next <= now) {
      next = now + batch_ms * 1000U;  // late: no burst of catch-up wakes
    }
    clock.sleep_until_us(std::min(next, t_end));
  }
  if (std::fclose(out) != 0) {
    write_failed = true;
  }
  for (const Iface& f : ifaces) {
    std::printf("cutbox-record: %s: %" PRIu64 " frames, %" PRIu64 " dropped by the kernel (receive queue full)%s\n",
                f.name.c_str(), f.frames, f.kernel_drops,
                f.read_errors > 0 ? (", " + std::to_string(f.read_errors) + " read errors").c_str() : "");
    if (f.auth) {
      std::printf("cutbox-record: %s: BOX_STATUS MAC: %" PRIu64 " verified, %" PRIu64
                  " failed, %zu unverified (page 0 "
                  "after the last verified page 1)\n",
                  f.name.c_str(), f.auth->verified(), f.auth->failed(), f.auth->held());
      if (f.auth->failed() > 0) {
        std::fprintf(stderr, "cutbox-record: %s: %" PRIu64 " %s (the first at %.6f)\n", f.name.c_str(),
                     f.auth->failed(), kStatusMacFailure, static_cast<double>(f.first_failure_us) * 1e-6);
      }
    }
    ::close(f.fd);
  }
  if (write_failed) {
    std::fprintf(stderr, "cutbox-record: writing %s failed: %s\n", path.c_str(), std::strerror(errno));
    return 1;
  }
  return 0;
}

}  // namespace
}  // namespace cutbox::tools::record

int main(int argc, char** argv) { return cutbox::tools::record::run(argc, argv); }
