#include "link_kind.h"

#include <linux/can/netlink.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>
#include <net/if.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>

#include "os_error.h"

namespace cutbox {
namespace {

constexpr std::size_t align4(std::size_t n) { return (n + 3U) & ~std::size_t{3}; }

// One netlink attribute (struct rtattr) at buf[at, end): its type and payload.
struct Attr {
  std::uint16_t type = 0;
  std::size_t payload = 0;  // offset of the payload in the buffer
  std::size_t length = 0;   // payload bytes
};

// Walks the attributes in buf[at, end); calls f(attr) for each well-formed one.
// False when one is malformed (a length that runs past the end).
template <typename F>
bool for_each_attr(const std::uint8_t* buf, std::size_t at, std::size_t end, F f) {
  while (at + sizeof(rtattr) <= end) {
    rtattr a{};
    std::memcpy(&a, buf + at, sizeof a);
    if (a.rta_len < sizeof(rtattr) || at + a.rta_len > end) {
      return false;
    }
    Attr x;
    x.type = static_cast<std::uint16_t>(a.rta_type & NLA_TYPE_MASK);
    x.payload = at + sizeof(rtattr);
    x.length = a.rta_len - sizeof(rtattr);
    f(x);
    at += align4(a.rta_len);
  }
  return true;
}

// The C string in an attribute's payload (up to its first NUL).
std::string attr_string(const std::uint8_t* buf, const Attr& a) {
  std::string s(reinterpret_cast<const char*>(buf + a.payload), a.length);  // NOLINT: bytes as chars
  const std::size_t nul = s.find('\0');
  if (nul != std::string::npos) {
    s.resize(nul);
  }
  return s;
}

}  // namespace

bool virtual_can_kind(const std::string& kind) { return kind == "vcan" || kind == "vxcan"; }

std::string emulator_link_refusal(const std::vector<LinkKind>& links) {
  for (const LinkKind& l : links) {
    if (!virtual_can_kind(l.kind)) {
      return "--emulator runs only on virtual CAN links (vcan, vxcan): " + l.ifname +
             (l.kind.empty() ? std::string(" reports no link kind") : " is '" + l.kind + "'");
    }
  }
  return "";
}

bool parse_link_info(const std::uint8_t* buf, std::size_t n, LinkInfo* info, int* err) {
  std::size_t at = 0;
  while (at + sizeof(nlmsghdr) <= n) {
    nlmsghdr h{};
    std::memcpy(&h, buf + at, sizeof h);
    if (h.nlmsg_len < sizeof(nlmsghdr) || at + h.nlmsg_len > n) {
      break;
    }
    const std::size_t body = at + sizeof(nlmsghdr);
    const std::size_t end = at + h.nlmsg_len;
    if (h.nlmsg_type == NLMSG_ERROR) {
      nlmsgerr e{};
      if (body + sizeof e > end) {
        break;
      }
      std::memcpy(&e, buf + body, sizeof e);
      *err = e.error < 0 ? -e.error : EBADMSG;  // an ACK (0) is no answer either
      return false;
    }
    if (h.nlmsg_type == RTM_NEWLINK) {
      const std::size_t attrs = body + align4(sizeof(ifinfomsg));
      if (attrs > end) {
        break;
      }
      LinkInfo found;
      bool nested_ok = true;
      const auto can_attr = [&](const Attr& c) {
        if ((c.type == IFLA_CAN_BITTIMING || c.type == IFLA_CAN_DATA_BITTIMING) && c.length >= sizeof(can_bittiming)) {
          can_bittiming bt{};
          std::memcpy(&bt, buf + c.payload, sizeof bt);
          if (c.type == IFLA_CAN_BITTIMING) {
            found.bittiming = true;
            found.bitrate = bt.bitrate;
            found.sample_point = bt.sample_point;
          } else {
            found.data_bittiming = true;
            found.data_bitrate = bt.bitrate;
            found.data_sample_point = bt.sample_point;
          }
        } else if (c.type == IFLA_CAN_CTRLMODE && c.length >= sizeof(can_ctrlmode)) {
          can_ctrlmode cm{};
          std::memcpy(&cm, buf + c.payload, sizeof cm);
          found.fd = (cm.flags & CAN_CTRLMODE_FD) != 0U;
        }
      };
      const bool ok = for_each_attr(buf, attrs, end, [&](const Attr& a) {
        if (a.type == IFLA_LINKINFO) {
          nested_ok = for_each_attr(buf, a.payload, a.payload + a.length,
                                    [&](const Attr& i) {
                                      if (i.type == IFLA_INFO_KIND) {
                                        found.kind = attr_string(buf, i);
                                      } else if (i.type == IFLA_INFO_DATA) {
                                        nested_ok =
                                            for_each_attr(buf, i.payload, i.payload + i.length, can_attr) && nested_ok;
                                      }
                                    }) &&
                      nested_ok;
        }
      });
      if (!ok || !nested_ok) {
        break;
      }
      *info = found;
      return true;
    }
    at += align4(h.nlmsg_len);
  }
  *err = EBADMSG;
  return false;
}

bool parse_link_reply(const std::uint8_t* buf, std::size_t n, std::string* kind, int* err) {
  LinkInfo info;
  if (!parse_link_info(buf, n, &info, err)) {
    return false;
  }
  *kind = info.kind;
  return true;
}

std::string bit_timing_refusal(const std::string& ifname, const LinkInfo& info, std::uint32_t arb_bps,
                               std::uint32_t data_bps) {
  if (info.kind != "can") {
    return "";
  }
  const std::string fix = " (the installed .network files set both: docs/bringup.md)";
  if (!info.bittiming) {
    return ifname + ": the controller reports no bit timing; the image's bus.arb_bitrate_bps is " +
           std::to_string(arb_bps) + " bit/s" + fix;
  }
  if (info.bitrate != arb_bps) {
    return ifname + ": arbitration bit rate " + std::to_string(info.bitrate) +
           " bit/s, the image's bus.arb_bitrate_bps " + std::to_string(arb_bps) + " bit/s" + fix;
  }
  if (!info.fd) {
    return ifname + ": CAN FD is off (the box's frames are CAN FD); the image's bus.data_bitrate_bps is " +
           std::to_string(data_bps) + " bit/s" + fix;
  }
  if (!info.data_bittiming || info.data_bitrate != data_bps) {
    return ifname + ": data bit rate " +
           (info.data_bittiming ? std::to_string(info.data_bitrate) : std::string("none")) +
           " bit/s, the image's bus.data_bitrate_bps " + std::to_string(data_bps) + " bit/s" + fix;
  }
  return "";
}

bool read_link_kind(const std::string& ifname, std::string* kind, std::string* err) {
  LinkInfo info;
  if (!read_link_info(ifname, &info, err)) {
    return false;
  }
  *kind = info.kind;
  return true;
}

bool read_link_info(const std::string& ifname, LinkInfo* info, std::string* err) {
  auto fail = [&](const std::string& what, int e) {
    *err = ifname + ": " + what + ": " + errno_text(e);
    return false;
  };
  if (ifname.empty() || ifname.size() >= IFNAMSIZ) {
    return fail("not an interface name (1.." + std::to_string(IFNAMSIZ - 1) + " characters)", EINVAL);
  }
  // The request: RTM_GETLINK for the link named by IFLA_IFNAME, without
  // statistics (RTEXT_FILTER_SKIP_STATS keeps the answer small).
  struct Request {
    nlmsghdr h;
    ifinfomsg i;
    std::array<std::uint8_t, 64> attrs;
  };
  Request req{};
  std::size_t attr_len = 0;
  const auto put_attr = [&](std::uint16_t type, const void* data, std::size_t len) {
    rtattr a{};
    a.rta_type = type;
    a.rta_len = static_cast<std::uint16_t>(sizeof(rtattr) + len);
    std::memcpy(req.attrs.data() + attr_len, &a, sizeof a);
    std::memcpy(req.attrs.data() + attr_len + sizeof a, data, len);
    attr_len += align4(a.rta_len);
  };
  put_attr(IFLA_IFNAME, ifname.c_str(), ifname.size() + 1);  // < IFNAMSIZ + 4 bytes: fits
  const std::uint32_t mask = RTEXT_FILTER_SKIP_STATS;
  put_attr(IFLA_EXT_MASK, &mask, sizeof mask);
  req.h.nlmsg_len = static_cast<std::uint32_t>(sizeof(nlmsghdr) + align4(sizeof(ifinfomsg)) + attr_len);
  req.h.nlmsg_type = RTM_GETLINK;
  req.h.nlmsg_flags = NLM_F_REQUEST;
  req.h.nlmsg_seq = 1;
  req.i.ifi_family = AF_UNSPEC;

  const int fd = ::socket(AF_NETLINK, SOCK_RAW | SOCK_CLOEXEC, NETLINK_ROUTE);
  if (fd < 0) {
    return fail("socket(AF_NETLINK, NETLINK_ROUTE) for its link kind and bit timing", errno);
  }
  sockaddr_nl kernel{};
  kernel.nl_family = AF_NETLINK;
  if (::sendto(fd, &req, req.h.nlmsg_len, 0, reinterpret_cast<const sockaddr*>(&kernel),  // NOLINT
               sizeof kernel) < 0) {
    const int e = errno;
    ::close(fd);
    return fail("RTM_GETLINK", e);
  }
  std::vector<std::uint8_t> buf(std::size_t{64} * 1024U);
  ssize_t got = 0;
  do {
    got = ::recv(fd, buf.data(), buf.size(), 0);
  } while (got < 0 && errno == EINTR);
  const int recv_err = errno;
  ::close(fd);
  if (got < 0) {
    return fail("RTM_GETLINK answer", recv_err);
  }
  int e = 0;
  if (!parse_link_info(buf.data(), static_cast<std::size_t>(got), info, &e)) {
    return fail(e == ENODEV ? std::string("no such interface") : std::string("RTM_GETLINK"), e);
  }
  return true;
}

}  // namespace cutbox
