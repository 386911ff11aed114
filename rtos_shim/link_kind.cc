#include "link_kind.h"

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

bool parse_link_reply(const std::uint8_t* buf, std::size_t n, std::string* kind, int* err) {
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
      std::string found;
      bool nested_ok = true;
      const bool ok = for_each_attr(buf, attrs, end, [&](const Attr& a) {
        if (a.type == IFLA_LINKINFO) {
          nested_ok = for_each_attr(buf, a.payload, a.payload + a.length,
                                    [&](const Attr& i) {
                                      if (i.type == IFLA_INFO_KIND) {
                                        found = attr_string(buf, i);
                                      }
                                    }) &&
                      nested_ok;
        }
      });
      if (!ok || !nested_ok) {
        break;
      }
      *kind = found;
      return true;
    }
    at += align4(h.nlmsg_len);
  }
  *err = EBADMSG;
  return false;
}

bool read_link_kind(const std::string& ifname, std::string* kind, std::string* err) {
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
    return fail("socket(AF_NETLINK, NETLINK_ROUTE) for its link kind", errno);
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
  if (!parse_link_reply(buf.data(), static_cast<std::size_t>(got), kind, &e)) {
    return fail(e == ENODEV ? std::string("no such interface") : std::string("RTM_GETLINK"), e);
  }
  return true;
}

}  // namespace cutbox
