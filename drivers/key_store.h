// The link key store (DESIGN.md "Security profile"): one 128-bit long-term key
// per link (master, slave, console), each with a key ID, apart from the
// parameter image (the image is not secret; keys are). Host/OS side: files,
// strings, allocation; read once at start, never from the control loop.
//
// File format (text, written by cutbox-keys):
//   # comment lines and blank lines are ignored
//   cutbox-keys v1
//   <link> <key id> <32 hex digits>      link: master | slave | console, key id 1..255
// At most one line per link; a link without a line has no key (its frames
// cannot be verified: the box never engages without the master and slave keys).
// The file must be readable by its owner only (no group or other permission
// bits): load_key_store() refuses it otherwise, naming the mode.
//
// The TEST keys (test_key_store()) are fixed, public and named as such: the
// simulators, the vcan harness and the tests use them; the daemon accepts them
// only with --emulator.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "mac_nettle.h"

namespace cutbox {

struct LinkKey {
  bool present = false;
  std::uint8_t key_id = 0;  ///< 1..255 (0: none)
  std::array<std::uint8_t, auth::kKeyBytes> key{};
};

struct KeyStore {
  std::array<LinkKey, auth::kLinkCount> links{};
  const LinkKey& link(auth::Link l) const noexcept { return links[static_cast<std::size_t>(l)]; }
  LinkKey& link(auth::Link l) noexcept { return links[static_cast<std::size_t>(l)]; }
};

/// "master", "slave", "console".
const char* link_name(auth::Link l) noexcept;
/// The link named `name`; false when there is none.
bool parse_link(const std::string& name, auth::Link* out) noexcept;

/// The fixed, public TEST keys (key ID 1 on every link). Never secret.
KeyStore test_key_store();
/// True when any link holds its TEST key.
bool holds_test_key(const KeyStore& s) noexcept;

/// Parses the text form; on error returns false and names the line and what is wrong.
bool parse_key_store(const std::string& text, KeyStore* out, std::string* error);
std::string format_key_store(const KeyStore& s);

/// Reads a key store file. With check_mode, a file with any group or other
/// permission bit is refused (the message names the mode and the fix).
bool load_key_store(const std::string& path, KeyStore* out, std::string* error, bool check_mode = true);

/// True when the store is exactly the TEST store (test_key_store(): every link,
/// its TEST key, key ID 1), as config/test.keys and `cutbox-keys test-store` hold it.
bool is_test_store(const KeyStore& s) noexcept;

/// What --keys of the daemon and of the tools reads: load_key_store() with the
/// mode check, except that a file holding exactly the TEST store is accepted
/// whatever its mode. Its keys are public, so there is nothing to protect, and
/// git checks the committed config/test.keys out 0644 (no copy to a 0600 temp
/// file needed). A store with any other key must still be owner-only. Whether
/// TEST keys may be used at all is the caller's decision (holds_test_key()).
bool load_key_store_test_exempt(const std::string& path, KeyStore* out, std::string* error);

/// The long-term keys of a store installed in a NettleMac (their slots,
/// auth::slot_long_term), for the box, a node or a console.
class KeyRing {
 public:
  explicit KeyRing(const KeyStore& store);
  auth::MacProvider provider() noexcept { return mac_.provider(); }
  bool has(auth::Link l) const noexcept { return present_[static_cast<std::size_t>(l)]; }
  std::uint8_t key_id(auth::Link l) const noexcept { return key_id_[static_cast<std::size_t>(l)]; }
  /// 16 hex digits (auth::fingerprint of the link's long-term key); "-" when absent.
  std::string fingerprint_hex(auth::Link l);
  NettleMac& mac() noexcept { return mac_; }

 private:
  NettleMac mac_;
  std::array<bool, auth::kLinkCount> present_{};
  std::array<std::uint8_t, auth::kLinkCount> key_id_{};
};

/// The far end of one link (a node or a console) for code that builds its
/// frames itself: test rigs, the console, the recorder's checks. It holds that
/// link's long-term key and, once keyed, its session key; a DeviceNode has its
/// own (host_tools/sim). Node links key through KEY_HELLO / KEY_SESSION; the
/// console link can also key from a Session it knows (use_session()).
class LinkEnd {
 public:
  LinkEnd(auth::Link link, const KeyStore& store, std::uint64_t nonce);
  auth::Link link() const noexcept { return link_; }
  std::uint64_t nonce() const noexcept { return nonce_; }
  /// A fresh Nonce for the next handshake (forgets the session key).
  void set_nonce(std::uint64_t nonce) noexcept;
  /// A KEY_HELLO of this link, sealed under the long-term key.
  proto::CanFrame hello(std::uint8_t counter);
  /// Adopts a KEY_SESSION when it is intact, for this link, key ID and Nonce,
  /// and its MAC verifies; returns whether it did.
  bool adopt(const proto::CanFrame& f);
  /// Keys the link from a Session directly (console: KDF(K_console, Session);
  /// node links: KDF(K_link, Session, Nonce), what adopt() would install).
  void use_session(std::uint64_t session, std::uint16_t cycle_hi = 0);
  bool keyed() const noexcept { return keyed_; }
  std::uint64_t session() const noexcept { return session_; }
  std::uint16_t cycle_hi() const noexcept { return cycle_hi_; }
  /// Seals a frame of this link under the session key (no-op when not keyed).
  void seal(proto::Msg m, std::uint64_t freshness, proto::CanFrame* f);
  bool verify(proto::Msg m, std::uint64_t freshness, const proto::CanFrame& f);

 private:
  auth::Link link_;
  KeyRing ring_;
  std::uint8_t key_id_ = 0;
  std::uint64_t nonce_ = 0;
  bool keyed_ = false;
  std::uint64_t session_ = 0;
  std::uint16_t cycle_hi_ = 0;
};

/// An OPERATOR_CMD encoded and sealed by `console` (a console LinkEnd keyed
/// for the box's Session; unkeyed: MAC zero), freshness = console ID and Seq.
proto::CanFrame sealed_request(LinkEnd& console, const proto::OperatorView& o, std::uint8_t counter);

/// Hands a ring's keys to a Box: cfg->mac = ring.provider(), cfg->key_id from
/// the ring. The ring must outlive the Box.
void attach_keys(KeyRing& ring, BoxConfig* cfg) noexcept;
/// `cfg` with the ring's keys attached (for member initialisers).
BoxConfig with_keys(BoxConfig cfg, KeyRing& ring) noexcept;

}  // namespace cutbox
