#include "mac_nettle.h"

#include <nettle/cmac.h>

#include <array>

namespace cutbox {

struct NettleMac::Impl {
  std::array<cmac_aes128_ctx, auth::kSlotCount> slots{};
};

NettleMac::NettleMac() : impl_(std::make_unique<Impl>()) {
  const std::array<std::uint8_t, auth::kKeyBytes> zero{};
  for (std::uint8_t s = 0; s < auth::kSlotCount; ++s) {
    cmac_aes128_set_key(&impl_->slots[s], zero.data());
  }
}

NettleMac::~NettleMac() { auth::wipe(impl_->slots.data(), sizeof(impl_->slots)); }

void NettleMac::set_key(std::uint8_t slot, const std::uint8_t* key16) noexcept {
  if (slot < auth::kSlotCount) {
    cmac_aes128_set_key(&impl_->slots[slot], key16);
  }
}

void NettleMac::cmac(std::uint8_t slot, const std::uint8_t* msg, std::size_t len, std::uint8_t* tag16) noexcept {
  if (slot >= auth::kSlotCount) {
    for (std::size_t i = 0; i < auth::kTagBytes; ++i) {
      tag16[i] = 0;
    }
    return;
  }
  cmac_aes128_ctx& c = impl_->slots[slot];
  cmac_aes128_update(&c, len, msg);
  cmac_aes128_digest(&c, auth::kTagBytes, tag16);  // also resets the message state, keeps the key
}

auth::MacProvider NettleMac::provider() noexcept {
  auth::MacProvider p;
  p.ctx = this;
  p.cmac = [](void* ctx, std::uint8_t slot, const std::uint8_t* msg, std::size_t len, std::uint8_t* tag) noexcept {
    static_cast<NettleMac*>(ctx)->cmac(slot, msg, len, tag);
  };
  p.set_key = [](void* ctx, std::uint8_t slot, const std::uint8_t* key) noexcept {
    static_cast<NettleMac*>(ctx)->set_key(slot, key);
  };
  return p;
}

}  // namespace cutbox
