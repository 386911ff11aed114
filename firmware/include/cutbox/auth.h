// Frame authentication (DESIGN.md "Security profile", CONTROL_SPEC 7
// "Authentication"), the pure part: which frames carry a MAC, what it covers,
// the session-key derivation and the freshness value. The cipher itself is not
// here: the firmware calls AES-128-CMAC through an injected MacProvider
// (function pointers + context, pre-keyed slots), so the core stays pure and
// the daemon's implementation (drivers/mac_nettle.h, Debian's Nettle) never
// allocates in the loop.
//
// MAC of a frame of message m (every message but BOX_TRACE):
//   AES-128-CMAC(K, data ID (2 bytes, low first) || freshness (8 bytes, low
//   first) || bytes 2 .. len-9 of the frame), truncated to its first 8 bytes,
//   which are bytes len-8 .. len-1 of the frame (MacLo, MacHi). The E2E CRC is
//   computed afterwards, over the whole frame, MAC included.
// Freshness (64 bits; the low 32 travel on the wire, receivers rebuild the
// high word as AUTOSAR SecOC does):
//   MASTER_CMD, SLAVE_CMD, BOX_STATUS  the box's cycle (Cycle on the wire)
//   MASTER_STATE, SLAVE_STATE          the Cycle it answers (EchoCycle)
//   OPERATOR_CMD                       console ID << 16 | Seq (the Session is
//                                      in the key: KDF(K_console, Session))
//   KEY_HELLO_*, KEY_SESSION           the Nonce (all 64 bits on the wire)
// Keys (slots of the provider):
//   long-term K_link, one per link (master, slave, console): KEY_HELLO and
//   KEY_SESSION only;
//   session keys: a node link uses KDF(K_link, link || Session || Nonce), the
//   console link (every console, and BOX_STATUS on every bus) KDF(K_console,
//   link || Session). KDF: NIST SP 800-108 counter mode with AES-CMAC as the
//   PRF, one 128-bit block: PRF(K, 0x01 || "cutbox session" || 0x00 ||
//   context || 0x0080).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "cutbox/protocol.h"

namespace cutbox::auth {

inline constexpr std::size_t kKeyBytes = 16;
inline constexpr std::size_t kTagBytes = 16;  ///< a full CMAC
inline constexpr std::size_t kMacBytes = 8;   ///< on the wire (truncated)

/// The three links, as the Link signal of the key handshake numbers them.
enum class Link : std::uint8_t { kMaster = 0, kSlave = 1, kConsole = 2 };
inline constexpr std::size_t kLinkCount = 3;

/// Key slots of a MacProvider. The owner installs the long-term keys before
/// the firmware runs; the firmware derives and installs the session keys.
inline constexpr std::uint8_t slot_long_term(Link l) noexcept { return static_cast<std::uint8_t>(l); }
inline constexpr std::uint8_t slot_session(Link l) noexcept {
  return static_cast<std::uint8_t>(3U + static_cast<unsigned>(l));
}
inline constexpr std::uint8_t kSlotCount = 6;

/// AES-128-CMAC behind two function pointers. `cmac` writes the full 16-byte
/// tag of msg[0..len) under the key in `slot`; `set_key` installs a 16-byte key
/// in `slot` (computing its schedule, so `cmac` needs no allocation). Both must
/// be safe to call from the real-time loop. A slot never set is an all-zero key
/// (the firmware never uses one: it tracks which slots it has set).
struct MacProvider {
  void (*cmac)(void* ctx, std::uint8_t slot, const std::uint8_t* msg, std::size_t len,
               std::uint8_t* tag16) noexcept = nullptr;
  void (*set_key)(void* ctx, std::uint8_t slot, const std::uint8_t* key16) noexcept = nullptr;
  void* ctx = nullptr;
  bool valid() const noexcept { return cmac != nullptr && set_key != nullptr; }
};

/// True for the messages that carry a MAC (all but BOX_TRACE).
bool authenticated(proto::Msg m) noexcept;
/// Byte offset of the MAC in a frame of m (len - 8).
std::size_t mac_offset(proto::Msg m) noexcept;

/// The 8 MAC bytes of frame `data` of message m under `slot` and `freshness`.
std::array<std::uint8_t, kMacBytes> frame_mac(const MacProvider& p, std::uint8_t slot, proto::Msg m,
                                              std::uint64_t freshness, const std::uint8_t* data) noexcept;

/// Fills the MAC of an encoded frame and recomputes its E2E CRC.
void seal(const MacProvider& p, std::uint8_t slot, proto::Msg m, std::uint64_t freshness, proto::CanFrame* f) noexcept;

/// True when the frame's MAC is the one `slot` gives for `freshness` (compared
/// in constant time). The caller has checked length and CRC.
bool verify(const MacProvider& p, std::uint8_t slot, proto::Msg m, std::uint64_t freshness,
            const proto::CanFrame& f) noexcept;

/// Derives a session key (SP 800-108 counter mode, PRF AES-CMAC under the
/// long-term key in `long_slot`) and installs it in `session_slot`. Node links:
/// context link || Session || Nonce; the console link: link || Session (pass
/// with_nonce = false). The derived bytes are wiped from the stack.
void install_session_key(const MacProvider& p, std::uint8_t long_slot, std::uint8_t session_slot, Link link,
                         std::uint64_t session, std::uint64_t nonce, bool with_nonce) noexcept;

/// The 64-bit freshness whose low word is `wire` nearest to `reference`
/// (serial arithmetic: within 2^31 either side; never below 0).
std::uint64_t rebuild_freshness(std::uint64_t reference, std::uint32_t wire) noexcept;

/// KEY_SESSION's CycleHi for the box's 64-bit cycle: the high word of
/// cycle + 2^31, so that the node's first command rebuilds right even when the
/// 32-bit wrap falls between the KEY_SESSION and that command.
constexpr std::uint16_t key_session_cycle_hi(std::uint64_t cycle64) noexcept {
  return static_cast<std::uint16_t>((cycle64 + 0x80000000ULL) >> 32U);
}
/// A node's 64-bit cycle of its first command after adopting a KEY_SESSION
/// (its Cycle baseline): the one nearest to CycleHi << 32.
std::uint64_t baseline_cycle(std::uint16_t cycle_hi, std::uint32_t wire) noexcept;

/// OPERATOR_CMD's freshness value.
constexpr std::uint64_t operator_freshness(std::uint8_t console, std::uint16_t seq) noexcept {
  return (static_cast<std::uint64_t>(console) << 16U) | seq;
}

/// The 8-byte key fingerprint printed by the key tool and the daemon: the first
/// 8 bytes of AES-CMAC(K, "cutbox key fingerprint v1") (it reveals nothing of K).
std::array<std::uint8_t, 8> fingerprint(const MacProvider& p, std::uint8_t slot) noexcept;

/// Overwrites n bytes in a way the compiler does not drop.
void wipe(void* data, std::size_t n) noexcept;

}  // namespace cutbox::auth
