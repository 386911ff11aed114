// cutbox-conformance: the box's end of the node's link, as firmware/src/box.cc
// plays it (Box::take_key_hello, emit_key_sessions, the sealed commands,
// authenticate_state).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/node_codec.h"
#include "key_store.h"

namespace cutbox::conformance {

/// The link's long-term key verifies KEY_HELLO and seals KEY_SESSION; every
/// KEY_SESSION sent starts a session key KDF(K_link, link || Session || Nonce),
/// a LinkEnd keyed as the node keys itself. Every key is kept, so a state frame
/// is told apart by the key that seals it: the current one, an earlier one (a
/// node that adopted a replayed handshake), none.
class BoxEnd {
 public:
  enum class Hello : std::uint8_t { kOk, kBadFrame, kOtherLink, kOtherKeyId, kBadMac };

  BoxEnd(auth::Link link, const KeyStore& store) : link_(link), store_(store), ring_(store) {}
  BoxEnd(const BoxEnd&) = delete;
  BoxEnd& operator=(const BoxEnd&) = delete;
  BoxEnd(BoxEnd&&) = delete;
  BoxEnd& operator=(BoxEnd&&) = delete;
  ~BoxEnd() { auth::wipe(&store_, sizeof store_); }

  std::uint8_t key_id() const noexcept { return ring_.key_id(link_); }

  /// A KEY_HELLO as the box takes it: intact, this link, the box's key ID, MAC
  /// good under the long-term key (freshness the Nonce). *h: what it carries.
  Hello check_hello(const proto::CanFrame& f, proto::KeyHelloView* h);

  /// The KEY_SESSION answering `nonce` in `session` (sealed under the long-term
  /// key, freshness the Nonce); its key becomes the current one (the same key
  /// again when it is the current one's pair: a resend). Returns the key's index.
  int answer(std::uint64_t session, std::uint64_t nonce, std::uint16_t cycle_hi, std::uint8_t counter,
             proto::CanFrame* out);

  /// A session key no KEY_SESSION announced (a forger's: the node cannot hold it).
  int unannounced(std::uint64_t session, std::uint64_t nonce) { return add(session, nonce, false); }

  int current() const noexcept { return current_; }

  /// Seals an encoded frame under key k (-1: none, the MAC stays zero as an unkeyed box's).
  void seal(int k, proto::Msg m, std::uint64_t freshness, proto::CanFrame* f);

  /// The announced key whose MAC `f` carries for `freshness` (the current one
  /// tried first), or -1.
  int verify(proto::Msg m, std::uint64_t freshness, const proto::CanFrame& f);

 private:
  struct Key {
    std::uint64_t session;
    std::uint64_t nonce;
    bool announced;
    std::unique_ptr<LinkEnd> end;
  };
  int add(std::uint64_t session, std::uint64_t nonce, bool announced);

  auth::Link link_;
  KeyStore store_;
  KeyRing ring_;
  std::vector<Key> keys_;
  int current_ = -1;
};

}  // namespace cutbox::conformance
