#include "cutbox/auth.h"

#include <cstring>

#include "cutbox/core_io.h"

namespace cutbox::auth {
namespace {

constexpr std::size_t kMaxPayload = 64;
constexpr std::size_t kHeaderBytes = 2 + 8;  // data ID, freshness

void put_le64(std::uint8_t* out, std::uint64_t v) noexcept {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  std::memcpy(out, &v, 8);  // one store
#else
  for (std::size_t i = 0; i < 8; ++i) {
    out[i] = static_cast<std::uint8_t>((v >> (8U * i)) & 0xFFU);
  }
#endif
}

constexpr char kKdfLabel[] = "cutbox session";
constexpr std::size_t kKdfLabelBytes = 14;  // no terminator on the wire
static_assert(sizeof(kKdfLabel) == kKdfLabelBytes + 1, "the label's length");
// [i]_8 || Label || 0x00 || link_8 || Session_64 || Nonce_64 (node links) || [L]_16
constexpr std::size_t kKdfInputMax = 1 + kKdfLabelBytes + 1 + 1 + 8 + 8 + 2;
constexpr char kFingerprintLabel[] = "cutbox key fingerprint v1";
constexpr std::size_t kFingerprintLabelLen = sizeof(kFingerprintLabel) - 1;

}  // namespace

bool authenticated(proto::Msg m) noexcept { return m != proto::Msg::kBoxTrace; }

std::size_t mac_offset(proto::Msg m) noexcept { return static_cast<std::size_t>(proto::message(m).len) - kMacBytes; }

std::array<std::uint8_t, kMacBytes> frame_mac(const MacProvider& p, std::uint8_t slot, proto::Msg m,
                                              std::uint64_t freshness, const std::uint8_t* data) noexcept {
  const proto::MessageDef& def = proto::message(m);
  const std::size_t payload =
      static_cast<std::size_t>(def.len) - kMacBytes - 2U;  // bytes 2 .. len-9: the counter and the signals
  std::array<std::uint8_t, kHeaderBytes + kMaxPayload> msg{};
  msg[0] = static_cast<std::uint8_t>(def.data_id & 0xFFU);
  msg[1] = static_cast<std::uint8_t>(def.data_id >> 8U);
  put_le64(msg.data() + 2, freshness);
  std::memcpy(msg.data() + kHeaderBytes, data + 2, payload);
  std::array<std::uint8_t, kTagBytes> tag{};
  p.cmac(p.ctx, slot, msg.data(), kHeaderBytes + payload, tag.data());
  std::array<std::uint8_t, kMacBytes> out{};
  std::memcpy(out.data(), tag.data(), kMacBytes);
  return out;
}

void seal(const MacProvider& p, std::uint8_t slot, proto::Msg m, std::uint64_t freshness, proto::CanFrame* f) noexcept {
  const auto mac = frame_mac(p, slot, m, freshness, f->data.data());
  std::memcpy(f->data.data() + mac_offset(m), mac.data(), kMacBytes);
  proto::write_e2e_crc(proto::message(m), f);
}

bool verify(const MacProvider& p, std::uint8_t slot, proto::Msg m, std::uint64_t freshness,
            const proto::CanFrame& f) noexcept {
  const auto mac = frame_mac(p, slot, m, freshness, f.data.data());
  const std::uint8_t* got = f.data.data() + mac_offset(m);
  unsigned diff = 0;
  for (std::size_t i = 0; i < kMacBytes; ++i) {
    diff |= static_cast<unsigned>(mac[i] ^ got[i]);
  }
  return diff == 0;
}

void install_session_key(const MacProvider& p, std::uint8_t long_slot, std::uint8_t session_slot, Link link,
                         std::uint64_t session, std::uint64_t nonce, bool with_nonce) noexcept {
  // [i]_8 || Label || 0x00 || Context || [L]_16, L = 128 bits.
  std::array<std::uint8_t, kKdfInputMax> in{};
  std::size_t n = 0;
  in[n++] = 0x01;
  std::memcpy(in.data() + n, kKdfLabel, kKdfLabelBytes);
  n += kKdfLabelBytes;
  in[n++] = 0x00;
  in[n++] = static_cast<std::uint8_t>(link);
  put_le64(in.data() + n, session);
  n += 8;
  if (with_nonce) {
    put_le64(in.data() + n, nonce);
    n += 8;
  }
  in[n++] = 0x00;
  in[n++] = 0x80;
  std::array<std::uint8_t, kTagBytes> key{};
  p.cmac(p.ctx, long_slot, in.data(), n, key.data());
  p.set_key(p.ctx, session_slot, key.data());
  wipe(key.data(), key.size());
}

std::uint64_t rebuild_freshness(std::uint64_t reference, std::uint32_t wire) noexcept {
  const auto ref_lo = static_cast<std::uint32_t>(reference & 0xFFFFFFFFU);
  const std::int32_t d = cutbox::serial_diff(wire, ref_lo);
  if (d < 0 && reference < static_cast<std::uint64_t>(-static_cast<std::int64_t>(d))) {
    return wire;  // would go below 0: the first epoch
  }
  return reference + static_cast<std::uint64_t>(static_cast<std::int64_t>(d));
}

std::uint64_t baseline_cycle(std::uint16_t cycle_hi, std::uint32_t wire) noexcept {
  return rebuild_freshness(static_cast<std::uint64_t>(cycle_hi) << 32U, wire);
}

std::array<std::uint8_t, 8> fingerprint(const MacProvider& p, std::uint8_t slot) noexcept {
  std::array<std::uint8_t, kTagBytes> tag{};
  std::array<std::uint8_t, kFingerprintLabelLen> label{};
  std::memcpy(label.data(), kFingerprintLabel, label.size());
  p.cmac(p.ctx, slot, label.data(), label.size(), tag.data());
  std::array<std::uint8_t, 8> out{};
  std::memcpy(out.data(), tag.data(), out.size());
  return out;
}

void wipe(void* data, std::size_t n) noexcept {
  volatile auto* b = static_cast<volatile std::uint8_t*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    b[i] = 0;
  }
}

}  // namespace cutbox::auth
