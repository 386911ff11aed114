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

/// What RTM_GETLINK says of a link: its kind and, for a CAN controller (kind
/// "can", IFLA_INFO_DATA), its bit timing and whether CAN FD is on.
struct LinkInfo {
  std::string kind;                     ///< IFLA_INFO_KIND; "" when the link reports none
  bool bittiming = false;               ///< IFLA_CAN_BITTIMING present
  std::uint32_t bitrate = 0;            ///< arbitration (nominal) bit rate [bit/s]
  std::uint32_t sample_point = 0;       ///< in tenths of a percent (875 = 87.5 %)
  bool data_bittiming = false;          ///< IFLA_CAN_DATA_BITTIMING present
  std::uint32_t data_bitrate = 0;       ///< data phase bit rate [bit/s]
  std::uint32_t data_sample_point = 0;  ///< in tenths of a percent
  bool fd = false;                      ///< CAN_CTRLMODE_FD set in IFLA_CAN_CTRLMODE
};

/// Parses the kernel's answer to RTM_GETLINK (one or more netlink messages in
/// buf[0, n)). True with *info set when it holds an RTM_NEWLINK; false with
/// *err set to the errno of an NLMSG_ERROR (e.g. ENODEV), or EBADMSG for a
/// malformed or empty answer.
bool parse_link_info(const std::uint8_t* buf, std::size_t n, LinkInfo* info, int* err);

/// parse_link_info() for the kind alone ("" when the link has no IFLA_INFO_KIND).
bool parse_link_reply(const std::uint8_t* buf, std::size_t n, std::string* kind, int* err);

/// The daemon's bit-timing rule for a cell (issue 16; docs/bringup.md): a CAN
/// controller (kind "can") must run CAN FD at the image's bus.arb_bitrate_bps
/// and bus.data_bitrate_bps. "" when it does, or when the link is not a
/// controller (vcan has no bit timing); else the refusal naming both values,
/// e.g. "can0: arbitration bit rate 500000 bit/s, the image's
/// bus.arb_bitrate_bps 1000000 bit/s".
std::string bit_timing_refusal(const std::string& ifname, const LinkInfo& info, std::uint32_t arb_bps,
                               std::uint32_t data_bps);

/// Asks the kernel for ifname's link information (as read_link_kind()).
bool read_link_info(const std::string& ifname, LinkInfo* info, std::string* err);

/// Asks the kernel (rtnetlink, NETLINK_ROUTE) for ifname's link kind. False,
/// with *err naming the interface and the errno ("vcan9: no such interface
/// (ENODEV)"), when it cannot. Init only (allocates).
bool read_link_kind(const std::string& ifname, std::string* kind, std::string* err);

}  // namespace cutbox
