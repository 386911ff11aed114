// The MacProvider of the daemon and of every host tool: AES-128-CMAC from
// Debian's Nettle (libnettle8, cmac_aes128_*), one pre-keyed context per slot.
// Nettle's CMAC context is a plain struct: setting a key computes the AES key
// schedule and the two CMAC subkeys once; a MAC then runs update + digest on
// that context with no allocation and no system call, so it is safe in the
// real-time loop. The object must outlive every MacProvider taken from it and
// must not move while one is in use (it is non-copyable and non-movable).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include "cutbox/auth.h"

namespace cutbox {

class NettleMac {
 public:
  NettleMac();
  ~NettleMac();
  NettleMac(const NettleMac&) = delete;
  NettleMac& operator=(const NettleMac&) = delete;
  NettleMac(NettleMac&&) = delete;
  NettleMac& operator=(NettleMac&&) = delete;

  /// The injected interface for the firmware (pointers into this object).
  auth::MacProvider provider() noexcept;
  /// Installs a key in a slot (slots >= auth::kSlotCount are ignored).
  void set_key(std::uint8_t slot, const std::uint8_t* key16) noexcept;
  /// The full 16-byte CMAC of msg under the slot's key.
  void cmac(std::uint8_t slot, const std::uint8_t* msg, std::size_t len, std::uint8_t* tag16) noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;  // allocated once, at construction
};

}  // namespace cutbox
