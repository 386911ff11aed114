// cutbox-record: records CAN (FD) traffic of one or more interfaces into a
// candump -L compatible log (issue 3):
//
//   cutbox-record --if IF[,IF2...] -o FILE [--seconds N] [--batch-ms N]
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
// Lines are written in blocks; the file is complete when the recorder exits
// (SIGTERM/SIGINT or --seconds), and then it prints, per interface, the frames
// recorded and dropped.
//
// --verify (issue 12): also checks the MAC of every intact BOX_STATUS it
// records, per interface, under the console key of --keys FILE (cutbox-keys;
// default the public TEST keys, said once on stderr), as cutbox-console does
// (tools::StatusAuth: a page 1 vouches for its Session, page 0 is verified
// under the Session of a verified page 1, a daemon restart's new Session
// included), and prints per interface how many verified, failed ("BOX_STATUS
// failed its MAC: wrong console key or a forged status", with the time of the
// first) or were left unverified (page 0 after the last page 1). The log is
// the same with or without it: frames as received, never a key.
//
// Exit 0; 1 an interface cannot be opened, the file written or the key store
// read; 2 bad flags.
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "clock.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "stop_signal.h"
#include "tools/tool_support.h"

namespace {

constexpr std::size_t kBatch = 64;
constexpr int kRcvBufBytes = 8 << 20;

struct Iface {
  std::string name;
  int fd = -1;
  std::uint64_t frames = 0;
  std::uint64_t kernel_drops = 0;  // SO_RXQ_OVFL: cumulative count the kernel reports
  std::uint64_t read_errors = 0;
  int rcvbuf = 0;
  std::unique_ptr<cutbox::tools::StatusAuth> auth;         ///< --verify: its BOX_STATUS verifier
  std::uint64_t first_failure_us = 0;                      ///< receive time of the first failed BOX_STATUS
  std::vector<cutbox::tools::StatusAuth::Frame> verified;  ///< scratch of StatusAuth::take
};

void print_usage(std::FILE* out) {
  std::fprintf(out,
               "usage: cutbox-record --if IF[,IF2...] -o FILE [--seconds N] [--batch-ms N] [--verify [--keys FILE]]\n"
               "  Records every frame of the interfaces into FILE in candump -L format (kernel receive\n"
               "  time, CAN FD flags nibble), until SIGTERM/SIGINT or N seconds.\n"
               "  --batch-ms N   read the queues every N ms (default 10; 1..1000)\n"
               "  --verify       check the MAC of every BOX_STATUS recorded (console key) and report\n"
               "  --keys FILE    the link key store for --verify (cutbox-keys; default the public TEST keys)\n");
}

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-record: %s\n", msg.c_str());
  print_usage(stderr);
  return 2;
}

bool open_iface(Iface* f, std::string* error) {
  const auto fail = [&](const std::string& what) {
    *error = f->name + ": " + what + ": " + std::strerror(errno);
    if (f->fd >= 0) {
      ::close(f->fd);
      f->fd = -1;
    }
    return false;
  };
  if (f->name.size() >= IFNAMSIZ) {
    *error = f->name + ": interface name too long";
    return false;
  }
  f->fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (f->fd < 0) {
    return fail("socket(PF_CAN, SOCK_RAW, CAN_RAW)");
  }
  ifreq ifr{};
  std::memcpy(ifr.ifr_name, f->name.c_str(), f->name.size() + 1);
  if (::ioctl(f->fd, SIOCGIFINDEX, &ifr) < 0) {  // NOLINT(cppcoreguidelines-pro-type-vararg)
    return fail("no such interface (SIOCGIFINDEX)");
  }
  const int one = 1;
  if (::setsockopt(f->fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &one, sizeof one) < 0) {
    return fail("CAN_RAW_FD_FRAMES");
  }
  (void)::setsockopt(f->fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one);
  (void)::setsockopt(f->fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one);
  if (::setsockopt(f->fd, SOL_SOCKET, SO_RCVBUFFORCE, &kRcvBufBytes, sizeof kRcvBufBytes) < 0) {
    (void)::setsockopt(f->fd, SOL_SOCKET, SO_RCVBUF, &kRcvBufBytes, sizeof kRcvBufBytes);
  }
  socklen_t len = sizeof f->rcvbuf;
  (void)::getsockopt(f->fd, SOL_SOCKET, SO_RCVBUF, &f->rcvbuf, &len);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(f->fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) < 0) {  // NOLINT
    return fail("bind");
  }
  return true;
}

void append_hex(std::string* out, const std::uint8_t* data, std::size_t n) {
  static const char kHex[] = "0123456789ABCDEF";
  for (std::size_t i = 0; i < n; ++i) {
    out->push_back(kHex[data[i] >> 4U]);
    out->push_back(kHex[data[i] & 0xFU]);
  }
}

/// One candump -L line for a kernel frame of `nbytes` bytes received at `ts`.
void append_line(std::string* out, const timespec& ts, const std::string& iface, const canfd_frame& k,
                 std::size_t nbytes) {
  char head[96];
  const canid_t id = k.can_id;
  const bool ext = (id & CAN_EFF_FLAG) != 0U || (id & CAN_ERR_FLAG) != 0U;
  const unsigned long long sec = static_cast<unsigned long long>(ts.tv_sec);
  const long usec = ts.tv_nsec / 1000;
  int n = 0;
  if (ext) {
    n = std::snprintf(head, sizeof head, "(%010llu.%06ld) %s %08X", sec, usec, iface.c_str(),
                      static_cast<unsigned>(id & (CAN_EFF_MASK | CAN_ERR_FLAG)));
  } else {
    n = std::snprintf(head, sizeof head, "(%010llu.%06ld) %s %03X", sec, usec, iface.c_str(),
                      static_cast<unsigned>(id & CAN_SFF_MASK));
  }
  out->append(head, static_cast<std::size_t>(std::max(n, 0)));
  const std::size_t len = std::min<std::size_t>(k.len, nbytes == CANFD_MTU ? CANFD_MAX_DLEN : CAN_MAX_DLEN);
  if (nbytes == CANFD_MTU) {
    static const char kHex[] = "0123456789ABCDEF";
    out->append("##");
    out->push_back(kHex[k.flags & 0xFU]);
    append_hex(out, k.data, len);
  } else if ((id & CAN_RTR_FLAG) != 0U) {
    out->append("#R");
  } else {
    out->push_back('#');
    append_hex(out, k.data, len);
  }
  out->push_back('\n');
}

/// --verify: one received BOX_STATUS through the interface's StatusAuth.
void verify_status(Iface* f, const canfd_frame& k, const timespec& ts) {
  cutbox::proto::CanFrame c;
  c.id = k.can_id & CAN_SFF_MASK;
  c.len = std::min<std::uint8_t>(k.len, CANFD_MAX_DLEN);
  c.fd = true;
  c.brs = (k.flags & CANFD_BRS) != 0;
  c.timestamp_us = static_cast<std::uint64_t>(ts.tv_sec) * 1000000U + static_cast<std::uint64_t>(ts.tv_nsec / 1000);
  std::memcpy(c.data.data(), k.data, c.len);
  cutbox::proto::StatusView v;
  if (cutbox::proto::decode_status(c, &v) != cutbox::proto::Integrity::kOk) {
    return;  // not intact: the CRC's business, not the MAC's
  }
  f->verified.clear();
  const std::uint64_t failed = f->auth->failed();
  f->auth->take(c, v, &f->verified);
  if (f->auth->failed() > failed && f->first_failure_us == 0) {
    f->first_failure_us = c.timestamp_us;
  }
}

/// Reads everything queued on `f` (recvmmsg batches) into `out`.
void drain(Iface* f, std::string* out) {
  std::array<canfd_frame, kBatch> frames{};
  std::array<iovec, kBatch> iov{};
  std::array<mmsghdr, kBatch> msgs{};
  constexpr std::size_t kCtl = CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t));
  std::array<std::array<char, kCtl>, kBatch> ctl{};
  while (true) {
    for (std::size_t i = 0; i < kBatch; ++i) {
      iov[i].iov_base = &frames[i];
      iov[i].iov_len = sizeof(canfd_frame);
      msgs[i] = mmsghdr{};
      msgs[i].msg_hdr.msg_iov = &iov[i];
      msgs[i].msg_hdr.msg_iovlen = 1;
      msgs[i].msg_hdr.msg_control = ctl[i].data();
      msgs[i].msg_hdr.msg_controllen = kCtl;
    }
    const int got = ::recvmmsg(f->fd, msgs.data(), kBatch, MSG_DONTWAIT, nullptr);
    if (got < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
        ++f->read_errors;
      }
      return;
    }
    for (int i = 0; i < got; ++i) {
      const auto idx = static_cast<std::size_t>(i);
      timespec ts{};
      bool have_ts = false;
      msghdr& h = msgs[idx].msg_hdr;
      for (cmsghdr* c = CMSG_FIRSTHDR(&h); c != nullptr; c = CMSG_NXTHDR(&h, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMPNS) {
          std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
          have_ts = true;
        } else if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
          std::uint32_t drops = 0;
          std::memcpy(&drops, CMSG_DATA(c), sizeof drops);
          f->kernel_drops = drops;
        }
      }
      if (!have_ts) {
        ::clock_gettime(CLOCK_REALTIME, &ts);
      }
      const std::size_t nbytes = msgs[idx].msg_len;
      if (nbytes != CANFD_MTU && nbytes != CAN_MTU) {
        ++f->read_errors;
        continue;
      }
      append_line(out, ts, f->name, frames[idx], nbytes);
      ++f->frames;
      if (f->auth && nbytes == CANFD_MTU && (frames[idx].can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) == 0U &&
          (frames[idx].can_id & CAN_SFF_MASK) == cutbox::proto::kIdBoxStatus) {
        verify_status(f, frames[idx], ts);
      }
    }
    if (got < static_cast<int>(kBatch)) {
      return;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<Iface> ifaces;
  std::string path;
  double seconds = 0.0;
  std::uint64_t batch_ms = 10;
  bool verify = false;
  std::string keys_path;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      print_usage(stdout);
      return 0;
    }
    if (a == "--verify") {
      verify = true;
      continue;
    }
    if (a != "--if" && a != "-o" && a != "--seconds" && a != "--batch-ms" && a != "--keys") {
      return usage_error("unknown argument '" + a + "'");
    }
    if (i + 1 >= argc) {
      return usage_error(a + " needs a value");
    }
    const std::string v = argv[++i];
    if (a == "--if") {
      std::size_t pos = 0;
      while (pos <= v.size()) {
        const std::size_t comma = std::min(v.find(',', pos), v.size());
        Iface f;
        f.name = v.substr(pos, comma - pos);
        if (f.name.empty()) {
          return usage_error("--if: empty interface name in '" + v + "'");
        }
        ifaces.push_back(std::move(f));
        pos = comma + 1;
      }
    } else if (a == "-o") {
      path = v;
    } else if (a == "--keys") {
      if (v.empty()) {
        return usage_error("--keys wants a key store file");
      }
      keys_path = v;
    } else if (a == "--seconds") {
      if (!cutbox::tools::parse_double(v.c_str(), 0.001, 1e7, &seconds)) {
        return usage_error("--seconds wants a positive number, got '" + v + "'");
      }
    } else if (!cutbox::tools::parse_u64(v.c_str(), 1, 1000, &batch_ms)) {
      return usage_error("--batch-ms wants 1..1000, got '" + v + "'");
    }
  }
  if (ifaces.empty()) {
    return usage_error("--if is required");
  }
  if (path.empty()) {
    return usage_error("-o FILE is required");
  }
  if (!keys_path.empty() && !verify) {
    return usage_error("--keys is for --verify (the recorder uses the keys only to check BOX_STATUS)");
  }
  std::string err;
  cutbox::tools::LoadedKeys keys;
  if (verify) {
    if (!cutbox::tools::load_keys(keys_path, &keys, &err)) {
      std::fprintf(stderr, "cutbox-record: %s\n", err.c_str());
      return 1;
    }
    if (!keys.store.link(cutbox::auth::Link::kConsole).present) {
      std::fprintf(stderr, "cutbox-record: %s has no console key: --verify has nothing to check BOX_STATUS with\n",
                   keys_path.c_str());
      return 1;
    }
    for (Iface& f : ifaces) {
      f.auth = std::make_unique<cutbox::tools::StatusAuth>(keys.store);
    }
    cutbox::auth::wipe(&keys.store, sizeof keys.store);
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
  if (!cutbox::install_stop_handlers(&err)) {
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
  const std::string warning = verify ? cutbox::tools::test_keys_warning("cutbox-record", keys) : std::string();
  if (!warning.empty()) {
    std::fprintf(stderr, "%s\n", warning.c_str());
  }

  cutbox::MonotonicClock clock;
  const std::uint64_t t0 = clock.now_us();
  const std::uint64_t t_end = seconds > 0.0 ? t0 + static_cast<std::uint64_t>(seconds * 1e6) : UINT64_MAX;
  std::uint64_t next = t0;
  std::string buf;
  buf.reserve(std::size_t{1} << 20);
  bool write_failed = false;
  const volatile std::sig_atomic_t* stop = cutbox::stop_flag();
  while (true) {
    const bool last = *stop != 0 || clock.now_us() >= t_end;
    for (Iface& f : ifaces) {
      drain(&f, &buf);
    }
    if (buf.size() >= (std::size_t{1} << 19) || last) {
      if (!buf.empty() && std::fwrite(buf.data(), 1, buf.size(), out) != buf.size()) {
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
                     f.auth->failed(), cutbox::tools::kStatusMacFailure,
                     static_cast<double>(f.first_failure_us) * 1e-6);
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
