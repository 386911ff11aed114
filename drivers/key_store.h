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

}  // namespace cutbox
