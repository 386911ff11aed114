// Fuzz target: the parameter image parser (firmware/param_image) and the A/B
// store reader that cuts images out of slots (drivers/param_store).
//
// Input: byte 0 flags, then the bytes.
//   bit 0  the harness writes this build's header fields (magic, format
//          version, header size, schema hash and version, payload length =
//          what follows the header), so the fuzzer reaches the payload checks
//   bit 1  the harness writes the correct CRC-32 (after bit 0)
//   bit 2  store mode: byte 1 splits the rest into the images of slot A and
//          slot B (each fixed up as above, per flags bits 0-1, the sequence
//          numbers from the input), the slots' other bytes erased (0xFF)
// Invariants (abort on violation):
//   - decode_param_image() returns 0 or one of the documented loader
//     sub-codes; with or without output pointers the same verdict; on error
//     the outputs are untouched;
//   - an image that decodes is canonical: it has param_image_size() bytes and
//     encode_param_image() of what it decoded gives back the same bytes;
//     re-stamping it changes only the sequence; the CRC it carries is
//     compute_param_image_crc()'s;
//   - a core booted with a decoded image that validate()s sits in IDLE with
//     zero commands; booted with a loader error it sits in FAULT(PARAM_INVALID)
//     with the error as sub-code, zero commands;
//   - the store boots the valid slot with the highest sequence (A on a tie),
//     exactly that slot's image bytes; no valid slot -> a non-zero verdict.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "cutbox/core.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "fuzz_support.h"
#include "param_store.h"
#include "sim/mem_block_device.h"

namespace cutbox {
namespace {

void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xFFU);
  p[1] = static_cast<std::uint8_t>(v >> 8U);
}
void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>((v >> (8U * static_cast<unsigned>(i))) & 0xFFU);
}

void fix_up(std::vector<std::uint8_t>& img, std::uint8_t flags) {
  if (img.size() < kParamImageHeaderSize) return;
  if ((flags & 1U) != 0) {
    put_u32(&img[kParamImageOffMagic], kParamImageMagicWord);
    put_u16(&img[kParamImageOffVersion], kParamImageFormatVersion);
    put_u16(&img[kParamImageOffHeaderSize], static_cast<std::uint16_t>(kParamImageHeaderSize));
    put_u32(&img[kParamImageOffSchemaHash], kParamSchemaHash);
    put_u32(&img[kParamImageOffSchemaVersion], kParamSchemaVersion);
    put_u32(&img[kParamImageOffPayloadLength], static_cast<std::uint32_t>(img.size() - kParamImageHeaderSize));
  }
  if ((flags & 2U) != 0) {
    std::uint32_t crc = 0;
    if (compute_param_image_crc(img.data(), img.size(), &crc)) put_u32(&img[kParamImageOffCrc], crc);
  }
}

bool known_code(std::uint16_t c) {
  switch (c) {
    case 0:
    case sub::kParamImageMissing:
    case sub::kParamImageCrc:
    case sub::kParamImageVersion:
    case sub::kParamImageSchema:
    case sub::kParamImageLength:
    case sub::kParamImageMagic:
    case sub::kParamImageBadBool:
      return true;
    default:
      return false;
  }
}

bool same_params(const Params& a, const Params& b) {
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const double x = param_get(a, i);
    const double y = param_get(b, i);
    std::uint64_t bx = 0;
    std::uint64_t by = 0;
    std::memcpy(&bx, &x, sizeof bx);
    std::memcpy(&by, &y, sizeof by);
    if (bx != by) return false;
  }
  return true;
}

void check_boot(const Params& p, std::uint16_t load_error) {
  Core core(p, load_error);
  const bool valid = load_error == 0 && validate(p).count == 0;
  std::uint64_t now = 1000000;
  for (int k = 0; k < 3; ++k) {
    const Outputs out = core.step(now, Inputs{});
    now += p.loop.period_us;  // on time: a late cycle is a missed deadline
    FUZZ_CHECK(!out.master.enable && !out.slave.enable && out.master.wrench == Vec4::Zero() &&
                   out.slave.wrench == Vec4::Zero(),
               "commands at boot not zero / HOLD");
    if (valid) {
      FUZZ_CHECK(out.status.state == State::kIdle, "valid parameters: state %u fault %u sub 0x%x",
                 static_cast<unsigned>(out.status.state), static_cast<unsigned>(out.status.fault),
                 out.status.fault_sub);
    } else {
      FUZZ_CHECK(out.status.state == State::kFault && out.status.fault == FaultCode::kParamInvalid,
                 "invalid parameters or load error 0x%x: state %u fault %u", load_error,
                 static_cast<unsigned>(out.status.state), static_cast<unsigned>(out.status.fault));
      if (load_error != 0) {
        FUZZ_CHECK(out.status.fault_sub == load_error, "sub-code 0x%x, load error 0x%x", out.status.fault_sub,
                   load_error);
      }
    }
  }
}

/// Checks one image; returns its verdict and sequence.
std::uint16_t check_image(const std::uint8_t* data, std::size_t len, bool boot, std::uint32_t* seq_out) {
  Params p = default_params();
  Params untouched = default_params();
  std::uint32_t seq = 0xDEADBEEFU;
  const std::uint16_t rc = decode_param_image(data, len, &p, &seq);
  FUZZ_CHECK(known_code(rc), "unknown verdict 0x%x", rc);
  FUZZ_CHECK(decode_param_image(data, len, nullptr, nullptr) == rc, "verdict depends on the outputs");
  std::uint32_t seq_only = 0;
  FUZZ_CHECK(decode_param_image(data, len, nullptr, &seq_only) == rc, "verdict depends on the outputs");
  ParamImageHeader h;
  const bool have_header = read_param_image_header(data, len, &h);
  FUZZ_CHECK(have_header == (data != nullptr && len >= kParamImageHeaderSize), "header read");
  const std::size_t claimed = param_image_claimed_size(data, len);
  if (claimed != 0) {
    FUZZ_CHECK(have_header && claimed == std::size_t{h.header_size} + h.payload_length, "claimed size %zu", claimed);
  }
  if (rc != 0) {
    FUZZ_CHECK(seq == 0xDEADBEEFU && same_params(p, untouched), "outputs written on error 0x%x", rc);
    if (boot) check_boot(default_params(), rc);
    return rc;
  }
  FUZZ_CHECK(seq_only == seq, "sequence differs");
  FUZZ_CHECK(len == param_image_size() && claimed == len, "decoded image of %zu bytes, size %zu, claimed %zu", len,
             param_image_size(), claimed);
  FUZZ_CHECK(have_header && h.sequence == seq, "header sequence");
  std::uint32_t crc = 0;
  FUZZ_CHECK(compute_param_image_crc(data, len, &crc) && crc == h.crc32, "crc");
  std::array<std::uint8_t, kParamImageMaxSize> buf{};
  const std::size_t n = encode_param_image(p, seq, buf.data(), buf.size());
  FUZZ_CHECK(n == len && std::memcmp(buf.data(), data, len) == 0, "not canonical: re-encoding differs");
  FUZZ_CHECK(restamp_param_image(buf.data(), n, seq + 1U), "restamp");
  Params q = default_params();
  std::uint32_t seq2 = 0;
  FUZZ_CHECK(decode_param_image(buf.data(), n, &q, &seq2) == 0 && seq2 == seq + 1U && same_params(p, q),
             "restamped image");
  if (boot) check_boot(p, 0);
  *seq_out = seq;
  return 0;
}

void check_store(fuzz::Reader& r, std::uint8_t flags) {
  const std::size_t split = r.u8();
  std::vector<std::uint8_t> rest(r.remaining());
  r.bytes(rest.data(), rest.size());
  const std::size_t cut = std::min(rest.size(), split * 4U);
  std::array<std::vector<std::uint8_t>, 2> img{
      std::vector<std::uint8_t>(rest.begin(), rest.begin() + static_cast<std::ptrdiff_t>(cut)),
      std::vector<std::uint8_t>(rest.begin() + static_cast<std::ptrdiff_t>(cut), rest.end())};
  std::vector<std::uint8_t> content(kStoreSize, kStoreErasedByte);
  std::array<std::uint16_t, 2> verdict{};
  std::array<std::uint32_t, 2> seq{};
  for (std::size_t s = 0; s < 2; ++s) {
    if (img[s].size() > kStoreSlotSize) img[s].resize(kStoreSlotSize);
    fix_up(img[s], flags);
    std::copy(img[s].begin(), img[s].end(), content.begin() + static_cast<std::ptrdiff_t>(s * kStoreSlotSize));
    // What the slot holds, cut as the store cuts it.
    const std::uint8_t* slot = content.data() + s * kStoreSlotSize;
    std::size_t len = param_image_claimed_size(slot, kStoreSlotSize);
    if (len == 0 || len > kStoreSlotSize) len = kStoreSlotSize;
    const bool erased = std::all_of(slot, slot + kStoreSlotSize, [](std::uint8_t b) { return b == kStoreErasedByte; });
    verdict[s] = erased ? sub::kParamImageMissing : check_image(slot, len, false, &seq[s]);
  }
  MemBlockDevice dev(content);
  const StoreView v = read_store(dev);
  int want = -1;
  for (int s = 0; s < 2; ++s) {
    if (verdict[static_cast<std::size_t>(s)] == 0 &&
        (want < 0 || seq[static_cast<std::size_t>(s)] > seq[static_cast<std::size_t>(want)])) {
      want = s;
    }
  }
  FUZZ_CHECK(v.active == want, "store boots slot %d, expected %d", v.active, want);
  if (want >= 0) {
    const auto w = static_cast<std::size_t>(want);
    FUZZ_CHECK(v.verdict == 0 && v.sequence == seq[w], "store verdict / sequence");
    FUZZ_CHECK(v.image.size() == param_image_size() &&
                   std::memcmp(v.image.data(), content.data() + w * kStoreSlotSize, v.image.size()) == 0,
               "store image is not the slot's bytes");
    std::uint32_t s2 = 0;
    FUZZ_CHECK(check_image(v.image.data(), v.image.size(), true, &s2) == 0, "store image does not decode");
  } else {
    FUZZ_CHECK(v.verdict != 0 && v.image.empty(), "no valid slot but verdict 0");
  }
}

}  // namespace
}  // namespace cutbox

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace cutbox;  // NOLINT(google-build-using-namespace)
  fuzz::Reader r(data, size);
  const std::uint8_t flags = r.u8();
  if ((flags & 4U) != 0) {
    check_store(r, flags);
    return 0;
  }
  std::vector<std::uint8_t> img(std::min<std::size_t>(r.remaining(), 2 * kParamImageMaxSize));
  r.bytes(img.data(), img.size());
  fix_up(img, flags);
  std::uint32_t seq = 0;
  (void)check_image(img.empty() ? nullptr : img.data(), img.size(), true, &seq);
  return 0;
}
