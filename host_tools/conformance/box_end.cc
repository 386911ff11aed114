#include "conformance/box_end.h"

#include <cstddef>
#include <utility>

namespace cutbox::conformance {

BoxEnd::Hello BoxEnd::check_hello(const proto::CanFrame& f, proto::KeyHelloView* h) {
  if (proto::decode_key_hello(f, h) != proto::Integrity::kOk) {
    return Hello::kBadFrame;
  }
  if (h->link != static_cast<std::uint8_t>(link_)) {
    return Hello::kOtherLink;
  }
  if (h->key_id != key_id()) {
    return Hello::kOtherKeyId;
  }
  return auth::verify(ring_.provider(), auth::slot_long_term(link_), proto::key_hello_msg(h->link), h->nonce, f)
             ? Hello::kOk
             : Hello::kBadMac;
}

int BoxEnd::answer(std::uint64_t session, std::uint64_t nonce, std::uint16_t cycle_hi, std::uint8_t counter,
                   proto::CanFrame* out) {
  if (current_ < 0 || keys_[static_cast<std::size_t>(current_)].session != session ||
      keys_[static_cast<std::size_t>(current_)].nonce != nonce) {
    current_ = add(session, nonce, true);
  }
  proto::KeySessionView k;
  k.link = static_cast<std::uint8_t>(link_);
  k.key_id = key_id();
  k.nonce = nonce;
  k.session = session;
  k.cycle_hi = cycle_hi;
  proto::encode_key_session(k, counter, out);
  auth::seal(ring_.provider(), auth::slot_long_term(link_), proto::Msg::kKeySession, nonce, out);
  return current_;
}

void BoxEnd::seal(int k, proto::Msg m, std::uint64_t freshness, proto::CanFrame* f) {
  if (k >= 0) {
    keys_[static_cast<std::size_t>(k)].end->seal(m, freshness, f);
  }
}

int BoxEnd::verify(proto::Msg m, std::uint64_t freshness, const proto::CanFrame& f) {
  if (current_ >= 0 && keys_[static_cast<std::size_t>(current_)].end->verify(m, freshness, f)) {
    return current_;
  }
  for (std::size_t i = 0; i < keys_.size(); ++i) {
    if (static_cast<int>(i) != current_ && keys_[i].announced && keys_[i].end->verify(m, freshness, f)) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

int BoxEnd::add(std::uint64_t session, std::uint64_t nonce, bool announced) {
  auto end = std::make_unique<LinkEnd>(link_, store_, nonce);
  end->use_session(session);
  keys_.push_back(Key{session, nonce, announced, std::move(end)});
  return static_cast<int>(keys_.size()) - 1;
}

}  // namespace cutbox::conformance
