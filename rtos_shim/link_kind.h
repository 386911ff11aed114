// The kind of a network link, as the kernel names it, and the rule of the
// daemon's --emulator flag (CONTROL_SPEC 7 "Image and start-up"):
// --emulator runs only on virtual CAN links, vcan and vxcan.
//
// Why the link kind: /sys/class/net/IF/type is 280 (ARPHRD_CAN) for every CAN
// device, virtual or not, and the MTU is 72 on both; what tells vcan from a
// CAN controller is the driver's rtnl_link_ops, whose `kind` the kernel
// reports in RTM_GETLINK as IFLA_LINKINFO / IFLA_INFO_KIND (what `ip -d link`
// prints): "vcan", "vxcan", and "can" for every controller registered through
// register_candev() (PCI, USB, SPI, slcan). A driver without rtnl_link_ops (lo,
// most Ethernet NICs) reports no kind: "" here, and not virtual CAN.
//
// The decision is a pure function of the kinds (virtual_can_kind(),
// emulator_link_refusal()) and the reply's parser is pure too
// (parse_link_reply()): both are unit-tested on any kernel
// (tests/unit/link_kind_test.cc); read_link_kind() is the one system call.
// There is no override (no variable, no flag): a test simulates a
// non-virtual link through the pure functions, or uses a real one (lo, ifb).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace cutbox {

struct LinkKind {
  std::string ifname;
  std::string kind;  ///< IFLA_INFO_KIND; "" when the link reports none
};

/// True for the kinds --emulator runs on: "vcan" and "vxcan".
bool virtual_can_kind(const std::string& kind);

/// "" when every link is virtual CAN (none at all, as with --null-port, is
/// fine too); else the refusal naming the first that is not, e.g.
/// "--emulator runs only on virtual CAN links (vcan, vxcan): can0 is 'can'".
std::string emulator_link_refusal(const std::vector<LinkKind>& links);

/// Parses the kernel's answer to RTM_GETLINK (one or more netlink messages in
/// buf[0, n)). True with *kind set ("" when the link has no IFLA_INFO_KIND)
/// when it holds an RTM_NEWLINK; false with *err set to the errno of an
/// NLMSG_ERROR (e.g. ENODEV), or EBADMSG for a malformed or empty answer.
bool parse_link_reply(const std::uint8_t* buf, std::size_t n, std::string* kind, int* err);

/// Asks the kernel (rtnetlink, NETLINK_ROUTE) for ifname's link kind. False,
/// with *err naming the interface and the errno ("vcan9: no such interface
/// (ENODEV)"), when it cannot. Init only (allocates).
bool read_link_kind(const std::string& ifname, std::string* kind, std::string* err);

}  // namespace cutbox
