// The daemon's --emulator rule (CONTROL_SPEC 7 "Image and start-up"): runs only
// on virtual CAN links.
// The decision from the kinds and the parser of the kernel's RTM_GETLINK
// answer are pure: a CAN controller ("can") is simulated here; the one system
// call is checked against links every Linux has (lo) or never has.
#include "link_kind.h"

#include <gtest/gtest.h>
#include <linux/can/netlink.h>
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

// A CAN controller's answer: kind "can" and, in IFLA_INFO_DATA, its bit
// timings (each present only when given: 0 leaves it out) and control mode.
std::vector<std::uint8_t> can_newlink(std::uint32_t bitrate, std::uint32_t data_bitrate, bool fd) {
  Msg m(RTM_NEWLINK);
  ifinfomsg i{};
  m.put(&i, sizeof i);
  m.string_attr(IFLA_IFNAME, "can0");
  const std::size_t li = m.open_attr(IFLA_LINKINFO | NLA_F_NESTED);
  m.string_attr(IFLA_INFO_KIND, "can");
  const std::size_t data = m.open_attr(IFLA_INFO_DATA | NLA_F_NESTED);
  const auto timing = [&](std::uint16_t type, std::uint32_t rate, std::uint32_t sp) {
    can_bittiming bt{};
    bt.bitrate = rate;
    bt.sample_point = sp;
    const std::size_t a = m.open_attr(type);
    m.put(&bt, sizeof bt);
    m.close_attr(a, m.bytes().size());
  };
  if (bitrate != 0) {
    timing(IFLA_CAN_BITTIMING, bitrate, 800);
  }
  if (data_bitrate != 0) {
    timing(IFLA_CAN_DATA_BITTIMING, data_bitrate, 750);
  }
  can_ctrlmode cm{};
  cm.mask = CAN_CTRLMODE_FD;
  cm.flags = fd ? CAN_CTRLMODE_FD : 0U;
  const std::size_t c = m.open_attr(IFLA_CAN_CTRLMODE);
  m.put(&cm, sizeof cm);
  m.close_attr(c, m.bytes().size());
  m.close_attr(data, m.bytes().size());
  m.close_attr(li, m.bytes().size());
  return m.done();
}

LinkInfo parsed(const std::vector<std::uint8_t>& b) {
  LinkInfo info;
  int err = 0;
  EXPECT_TRUE(parse_link_info(b.data(), b.size(), &info, &err)) << err;
  return info;
}

TEST(LinkBitTiming, ParsesAControllersBitTimingAndFdMode) {
  const LinkInfo info = parsed(can_newlink(1000000, 5000000, true));
  EXPECT_EQ(info.kind, "can");
  EXPECT_TRUE(info.bittiming);
  EXPECT_EQ(info.bitrate, 1000000U);
  EXPECT_EQ(info.sample_point, 800U);
  EXPECT_TRUE(info.data_bittiming);
  EXPECT_EQ(info.data_bitrate, 5000000U);
  EXPECT_EQ(info.data_sample_point, 750U);
  EXPECT_TRUE(info.fd);
  const LinkInfo classic = parsed(can_newlink(500000, 0, false));
  EXPECT_EQ(classic.bitrate, 500000U);
  EXPECT_FALSE(classic.data_bittiming);
  EXPECT_FALSE(classic.fd);
  const LinkInfo vcan = parsed(newlink("vcan0", "vcan"));
  EXPECT_FALSE(vcan.bittiming);
  EXPECT_FALSE(vcan.fd);
}

TEST(LinkBitTiming, TheImagesRatesOnAnFdControllerPass) {
  EXPECT_EQ(bit_timing_refusal("can0", parsed(can_newlink(1000000, 5000000, true)), 1000000, 5000000), "");
  // Not a controller: nothing to compare (the emulator's links, a dummy).
  EXPECT_EQ(bit_timing_refusal("vcan0", parsed(newlink("vcan0", "vcan")), 1000000, 5000000), "");
}

TEST(LinkBitTiming, EachMismatchIsRefusedNamingBothValues) {
  const std::string arb = bit_timing_refusal("can0", parsed(can_newlink(500000, 5000000, true)), 1000000, 5000000);
  EXPECT_NE(arb.find("can0: arbitration bit rate 500000 bit/s, the image's bus.arb_bitrate_bps 1000000 bit/s"),
            std::string::npos)
      << arb;
  const std::string data = bit_timing_refusal("can1", parsed(can_newlink(1000000, 2000000, true)), 1000000, 5000000);
  EXPECT_NE(data.find("can1: data bit rate 2000000 bit/s, the image's bus.data_bitrate_bps 5000000 bit/s"),
            std::string::npos)
      << data;
  const std::string classic = bit_timing_refusal("can0", parsed(can_newlink(1000000, 0, false)), 1000000, 5000000);
  EXPECT_NE(classic.find("can0: CAN FD is off"), std::string::npos) << classic;
  const std::string none = bit_timing_refusal("can0", parsed(can_newlink(0, 0, true)), 1000000, 5000000);
  EXPECT_NE(none.find("can0: the controller reports no bit timing; the image's bus.arb_bitrate_bps is 1000000"),
            std::string::npos)
      << none;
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
