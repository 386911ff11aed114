// The daemon's --emulator rule (CONTROL_SPEC 7 "Image and start-up"): runs only
// on virtual CAN links.
// The decision from the kinds and the parser of the kernel's RTM_GETLINK
// answer are pure: a CAN controller ("can") is simulated here; the one system
// call is checked against links every Linux has (lo) or never has.
#include "link_kind.h"

#include <gtest/gtest.h>
#include <linux/if_link.h>
#include <linux/netlink.h>
#include <linux/rtnetlink.h>

#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

namespace cutbox {
namespace {

TEST(LinkKind, OnlyVcanAndVxcanAreVirtualCan) {
  EXPECT_TRUE(virtual_can_kind("vcan"));
  EXPECT_TRUE(virtual_can_kind("vxcan"));
  for (const char* k : {"can", "", "veth", "dummy", "ifb", "VCAN", "vcan ", "vxcan0"}) {
    EXPECT_FALSE(virtual_can_kind(k)) << k;
  }
}

TEST(LinkKind, RefusalNamesTheFirstLinkThatIsNotVirtual) {
  EXPECT_EQ(emulator_link_refusal({}), "");  // --null-port: no link at all
  EXPECT_EQ(emulator_link_refusal({{"vcan0", "vcan"}, {"vxcan1", "vxcan"}}), "");
  EXPECT_EQ(emulator_link_refusal({{"vcan0", "vcan"}, {"can0", "can"}, {"eth0", ""}}),
            "--emulator runs only on virtual CAN links (vcan, vxcan): can0 is 'can'");
  EXPECT_EQ(emulator_link_refusal({{"lo", ""}}),
            "--emulator runs only on virtual CAN links (vcan, vxcan): lo reports no link kind");
}

// Builds netlink messages the way the kernel lays them out.
class Msg {
 public:
  explicit Msg(std::uint16_t type) : start_(buf_.size()) {
    nlmsghdr h{};
    h.nlmsg_type = type;
    put(&h, sizeof h);
  }
  void put(const void* p, std::size_t n) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    buf_.insert(buf_.end(), b, b + n);
    while (buf_.size() % 4U != 0U) {
      buf_.push_back(0);
    }
  }
  // Opens an attribute; close_attr() sets its length (nesting allowed).
  std::size_t open_attr(std::uint16_t type) {
    const std::size_t at = buf_.size();
    rtattr a{};
    a.rta_type = type;
    put(&a, sizeof a);
    return at;
  }
  void close_attr(std::size_t at, std::size_t unpadded_end) {
    const auto len = static_cast<std::uint16_t>(unpadded_end - at);
    std::memcpy(buf_.data() + at, &len, sizeof len);
  }
  void string_attr(std::uint16_t type, const std::string& s) {
    const std::size_t at = open_attr(type);
    const std::size_t end = buf_.size() + s.size() + 1U;
    put(s.c_str(), s.size() + 1U);
    close_attr(at, end);
  }
  std::vector<std::uint8_t> done() {
    const auto len = static_cast<std::uint32_t>(buf_.size() - start_);
    std::memcpy(buf_.data() + start_, &len, sizeof len);
    return buf_;
  }
  std::vector<std::uint8_t>& bytes() { return buf_; }

 private:
  std::vector<std::uint8_t> buf_;
  std::size_t start_;
};

std::vector<std::uint8_t> newlink(const std::string& name, const char* kind) {
  Msg m(RTM_NEWLINK);
  ifinfomsg i{};
  m.put(&i, sizeof i);
  m.string_attr(IFLA_IFNAME, name);
  const std::uint32_t mtu = 72;
  const std::size_t a = m.open_attr(IFLA_MTU);
  m.put(&mtu, sizeof mtu);
  m.close_attr(a, m.bytes().size());
  if (kind != nullptr) {
    const std::size_t li = m.open_attr(IFLA_LINKINFO | NLA_F_NESTED);
    m.string_attr(IFLA_INFO_KIND, kind);
    const std::size_t data = m.open_attr(IFLA_INFO_DATA);
    m.close_attr(data, m.bytes().size());
    m.close_attr(li, m.bytes().size());
  }
  return m.done();
}

TEST(LinkKind, ParsesTheKindOfAnAnswer) {
  for (const char* k : {"vcan", "vxcan", "can"}) {
    const std::vector<std::uint8_t> b = newlink("x0", k);
    std::string kind = "?";
    int err = 0;
    ASSERT_TRUE(parse_link_reply(b.data(), b.size(), &kind, &err)) << k;
    EXPECT_EQ(kind, k);
  }
  const std::vector<std::uint8_t> none = newlink("lo", nullptr);
  std::string kind = "?";
  int err = 0;
  ASSERT_TRUE(parse_link_reply(none.data(), none.size(), &kind, &err));
  EXPECT_EQ(kind, "");  // no IFLA_LINKINFO: no kind, not virtual
}

TEST(LinkKind, AnErrorAnswerGivesItsErrno) {
  Msg m(NLMSG_ERROR);
  nlmsgerr e{};
  e.error = -ENODEV;
  m.put(&e, sizeof e);
  const std::vector<std::uint8_t> b = m.done();
  std::string kind;
  int err = 0;
  EXPECT_FALSE(parse_link_reply(b.data(), b.size(), &kind, &err));
  EXPECT_EQ(err, ENODEV);
}

TEST(LinkKind, MalformedAnswersAreRefusedNotRead) {
  std::string kind = "untouched";
  int err = 0;
  EXPECT_FALSE(parse_link_reply(nullptr, 0, &kind, &err));
  EXPECT_EQ(err, EBADMSG);
  std::vector<std::uint8_t> b = newlink("vcan0", "vcan");
  // An attribute whose length runs past the message: no kind is made up.
  std::vector<std::uint8_t> bad = b;
  const std::size_t attrs = sizeof(nlmsghdr) + sizeof(ifinfomsg);
  const std::uint16_t huge = 0xFFF0;
  std::memcpy(bad.data() + attrs, &huge, sizeof huge);
  err = 0;
  EXPECT_FALSE(parse_link_reply(bad.data(), bad.size(), &kind, &err));
  EXPECT_EQ(err, EBADMSG);
  // A message cut short (its header claims more than was received).
  err = 0;
  EXPECT_FALSE(parse_link_reply(b.data(), b.size() - 4U, &kind, &err));
  EXPECT_EQ(err, EBADMSG);
  EXPECT_EQ(kind, "untouched");
}

// The real kernel: lo exists on every Linux (also in a network namespace) and
// reports no link kind; a name that does not exist is ENODEV.
TEST(LinkKind, KernelLoopbackHasNoKind) {
  std::string kind = "?";
  std::string err;
  ASSERT_TRUE(read_link_kind("lo", &kind, &err)) << err;
  EXPECT_EQ(kind, "");
  EXPECT_FALSE(read_link_kind("cbxnone9", &kind, &err));
  EXPECT_EQ(err, "cbxnone9: no such interface: No such device (ENODEV)");
  EXPECT_FALSE(read_link_kind("a-name-too-long-for-ifnamsiz", &kind, &err));
  EXPECT_NE(err.find("not an interface name"), std::string::npos) << err;
}

}  // namespace
}  // namespace cutbox
