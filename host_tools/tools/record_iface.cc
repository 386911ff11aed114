#include "tools/record_iface.h"

#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>

#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"

namespace cutbox::tools::record {
namespace {

constexpr std::size_t kBatch = 64;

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
  proto::CanFrame c;
  c.id = k.can_id & CAN_SFF_MASK;
  c.len = std::min<std::uint8_t>(k.len, CANFD_MAX_DLEN);
  c.fd = true;
  c.brs = (k.flags & CANFD_BRS) != 0;
  c.timestamp_us = static_cast<std::uint64_t>(ts.tv_sec) * 1000000U + static_cast<std::uint64_t>(ts.tv_nsec / 1000);
  std::memcpy(c.data.data(), k.data, c.len);
  proto::StatusView v;
  if (proto::decode_status(c, &v) != proto::Integrity::kOk) {
    return;  // not intact: the CRC's business, not the MAC's
  }
  f->verified.clear();
  const std::uint64_t failed = f->auth->failed();
  f->auth->take(c, v, &f->verified);
  if (f->auth->failed() > failed && f->first_failure_us == 0) {
    f->first_failure_us = c.timestamp_us;
  }
}

}  // namespace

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
          (frames[idx].can_id & CAN_SFF_MASK) == proto::kIdBoxStatus) {
        verify_status(f, frames[idx], ts);
      }
    }
    if (got < static_cast<int>(kBatch)) {
      return;
    }
  }
}

}  // namespace cutbox::tools::record
