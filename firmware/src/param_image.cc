// The parameter image codec (layout: param_image.h, docs/param_image.md).
#include "cutbox/param_image.h"

#include <array>
#include <cstring>

#include "cutbox/fault_subcodes.h"
#include "cutbox/profiles.h"

namespace cutbox {
namespace {

// CRC-32/ISO-HDLC, reflected polynomial 0x04C11DB7 -> 0xEDB88320, table built at
// compile time (1 KiB of .rodata, one lookup per byte).
constexpr std::array<std::uint32_t, 256> make_crc_table() noexcept {
  std::array<std::uint32_t, 256> table{};
  for (std::uint32_t n = 0; n < 256u; ++n) {
    std::uint32_t c = n;
    for (int k = 0; k < 8; ++k) {
      c = ((c & 1u) != 0u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
    }
    table[n] = c;
  }
  return table;
}

constexpr std::array<std::uint32_t, 256> kCrcTable = make_crc_table();

void put_u16(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}

void put_u32(std::uint8_t* p, std::uint32_t v) noexcept {
  for (int i = 0; i < 4; ++i) {
    p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFFu);
  }
}

void put_u64(std::uint8_t* p, std::uint64_t v) noexcept {
  for (int i = 0; i < 8; ++i) {
    p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFFu);
  }
}

std::uint16_t get_u16(const std::uint8_t* p) noexcept { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }

std::uint32_t get_u32(const std::uint8_t* p) noexcept {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) {
    v = (v << 8) | p[i];
  }
  return v;
}

std::uint64_t get_u64(const std::uint8_t* p) noexcept {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) {
    v = (v << 8) | p[i];
  }
  return v;
}

// The bits of an IEEE-754 binary64 (memcpy of one scalar: the defined way to pun).
std::uint64_t double_bits(double d) noexcept {
  static_assert(sizeof(double) == 8, "f64 fields need IEEE-754 binary64 doubles");
  std::uint64_t u = 0;
  std::memcpy(&u, &d, sizeof u);
  return u;
}

double bits_double(std::uint64_t u) noexcept {
  double d = 0.0;
  std::memcpy(&d, &u, sizeof d);
  return d;
}

// CRC of the header up to the crc field, then the payload; the caller has
// checked that header_size + payload_length bytes are there.
std::uint32_t image_crc(const std::uint8_t* data, std::size_t header_size, std::size_t payload_length) noexcept {
  const std::uint32_t head = crc32_iso_hdlc_update(0, data, kParamImageOffCrc);
  return crc32_iso_hdlc_update(head, data + header_size, payload_length);
}

}  // namespace

std::uint32_t crc32_iso_hdlc_update(std::uint32_t crc, const std::uint8_t* data, std::size_t len) noexcept {
  if (data == nullptr) {
    return crc;
  }
  std::uint32_t c = crc ^ 0xFFFFFFFFu;
  for (std::size_t i = 0; i < len; ++i) {
    c = kCrcTable[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
  }
  return c ^ 0xFFFFFFFFu;
}

std::uint32_t crc32_iso_hdlc(const std::uint8_t* data, std::size_t len) noexcept {
  return crc32_iso_hdlc_update(0, data, len);
}

std::size_t param_image_payload_size() noexcept {
  std::size_t n = 0;
  for (const ParamInfo& info : kParamInfo) {
    n += param_wire_size(info.type);
  }
  return n + kParamImageProfileBytes;
}

std::size_t param_image_size() noexcept { return kParamImageHeaderSize + param_image_payload_size(); }

bool read_param_image_header(const std::uint8_t* data, std::size_t len, ParamImageHeader* out) noexcept {
  if (data == nullptr || out == nullptr || len < kParamImageHeaderSize) {
    return false;
  }
  ParamImageHeader h;
  h.magic = get_u32(data + kParamImageOffMagic);
  h.format_version = get_u16(data + kParamImageOffVersion);
  h.header_size = get_u16(data + kParamImageOffHeaderSize);
  h.schema_hash = get_u32(data + kParamImageOffSchemaHash);
  h.schema_version = get_u32(data + kParamImageOffSchemaVersion);
  h.payload_length = get_u32(data + kParamImageOffPayloadLength);
  h.sequence = get_u32(data + kParamImageOffSequence);
  h.crc32 = get_u32(data + kParamImageOffCrc);
  *out = h;
  return true;
}

bool compute_param_image_crc(const std::uint8_t* data, std::size_t len, std::uint32_t* crc) noexcept {
  ParamImageHeader h;
  if (crc == nullptr || !read_param_image_header(data, len, &h)) {
    return false;
  }
  if (h.header_size < kParamImageHeaderSize || h.header_size > len || h.payload_length > len - h.header_size) {
    return false;
  }
  *crc = image_crc(data, h.header_size, h.payload_length);
  return true;
}

std::size_t param_image_claimed_size(const std::uint8_t* data, std::size_t len) noexcept {
  ParamImageHeader h;
  if (!read_param_image_header(data, len, &h) || h.magic != kParamImageMagicWord ||
      h.format_version != kParamImageFormatVersion) {
    return 0;
  }
  const std::uint64_t total = static_cast<std::uint64_t>(h.header_size) + h.payload_length;
  if (h.header_size < kParamImageHeaderSize || total > static_cast<std::uint64_t>(SIZE_MAX)) {
    return 0;
  }
  return static_cast<std::size_t>(total);
}

std::size_t encode_param_image(const Params& p, std::uint32_t sequence, std::uint8_t* out, std::size_t cap) noexcept {
  const std::size_t payload = param_image_payload_size();
  const std::size_t total = kParamImageHeaderSize + payload;
  if (out == nullptr || cap < total) {
    return 0;
  }
  put_u32(out + kParamImageOffMagic, kParamImageMagicWord);
  put_u16(out + kParamImageOffVersion, kParamImageFormatVersion);
  put_u16(out + kParamImageOffHeaderSize, static_cast<std::uint16_t>(kParamImageHeaderSize));
  put_u32(out + kParamImageOffSchemaHash, kParamSchemaHash);
  put_u32(out + kParamImageOffSchemaVersion, kParamSchemaVersion);
  put_u32(out + kParamImageOffPayloadLength, static_cast<std::uint32_t>(payload));
  put_u32(out + kParamImageOffSequence, sequence);
  put_u32(out + kParamImageOffCrc, 0);
  std::uint8_t* w = out + kParamImageHeaderSize;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const double v = param_get(p, i);
    switch (kParamInfo[i].type) {
      case ParamType::kF64:
        put_u64(w, double_bits(v));
        break;
      case ParamType::kU32:
        // param_get of a u32 field is an exact integer in [0, 2^32-1].
        put_u32(w, static_cast<std::uint32_t>(v));
        break;
      case ParamType::kBool:
        *w = (v == 1.0) ? 1u : 0u;
        break;
    }
    w += param_wire_size(kParamInfo[i].type);
  }
  for (const ParamProfile& s : p.profile) {
    for (const char c : s.name) {
      *w++ = static_cast<std::uint8_t>(c);
    }
    for (const double v : s.value) {
      put_u64(w, double_bits(v));
      w += 8;
    }
  }
  put_u32(out + kParamImageOffCrc, image_crc(out, kParamImageHeaderSize, payload));
  return total;
}

std::uint16_t decode_param_image(const std::uint8_t* data, std::size_t len, Params* out,
                                 std::uint32_t* sequence) noexcept {
  if (data == nullptr || len == 0) {
    return sub::kParamImageMissing;
  }
  if (len >= 4 && get_u32(data + kParamImageOffMagic) != kParamImageMagicWord) {
    return sub::kParamImageMagic;
  }
  ParamImageHeader h;
  if (!read_param_image_header(data, len, &h)) {
    return sub::kParamImageLength;
  }
  if (h.format_version != kParamImageFormatVersion) {
    return sub::kParamImageVersion;
  }
  if (h.header_size != kParamImageHeaderSize || len - kParamImageHeaderSize != h.payload_length) {
    return sub::kParamImageLength;
  }
  if (image_crc(data, h.header_size, h.payload_length) != h.crc32) {
    return sub::kParamImageCrc;
  }
  if (h.schema_hash != kParamSchemaHash || h.schema_version != kParamSchemaVersion) {
    return sub::kParamImageSchema;
  }
  if (h.payload_length != param_image_payload_size()) {
    return sub::kParamImageLength;
  }
  Params p = default_params();
  const std::uint8_t* r = data + kParamImageHeaderSize;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    double v = 0.0;
    switch (kParamInfo[i].type) {
      case ParamType::kF64:
        v = bits_double(get_u64(r));
        break;
      case ParamType::kU32:
        v = static_cast<double>(get_u32(r));
        break;
      case ParamType::kBool:
        if (*r > 1u) {
          return sub::kParamImageBadBool;
        }
        v = static_cast<double>(*r);
        break;
    }
    if (!param_set(p, i, v)) {
      return sub::kParamImageBadBool;  // unreachable: every decoded value is representable
    }
    r += param_wire_size(kParamInfo[i].type);
  }
  // The profile slots: any bytes (profile_error() judges names and values).
  for (ParamProfile& s : p.profile) {
    for (char& c : s.name) {
      c = static_cast<char>(*r++);
    }
    for (double& v : s.value) {
      v = bits_double(get_u64(r));
      r += 8;
    }
  }
  if (out != nullptr) {
    *out = p;
  }
  if (sequence != nullptr) {
    *sequence = h.sequence;
  }
  return 0;
}

bool restamp_param_image(std::uint8_t* data, std::size_t len, std::uint32_t sequence) noexcept {
  ParamImageHeader h;
  if (!read_param_image_header(data, len, &h) || h.header_size < kParamImageHeaderSize || h.header_size > len ||
      h.payload_length > len - h.header_size) {
    return false;
  }
  put_u32(data + kParamImageOffSequence, sequence);
  put_u32(data + kParamImageOffCrc, image_crc(data, h.header_size, h.payload_length));
  return true;
}

namespace {

// Appends text to out (bounded, always terminated); returns the new length.
std::size_t append(ParamSubcodeText* out, std::size_t len, const char* text) noexcept {
  const std::size_t cap = sizeof out->text - 1;
  while (len < cap && *text != '\0') {
    out->text[len++] = *text++;
  }
  out->text[len] = '\0';
  return len;
}

// "profile N: ..." for a kParamProfile sub-code (cutbox/profiles.h); false for
// a reason this build does not define.
bool describe_profile_subcode(std::uint16_t code, ParamSubcodeText* t) noexcept {
  const unsigned slot = (code >> 8U) & 3U;
  const unsigned reason = code & 0xFFU;
  const char digit[2] = {static_cast<char>('0' + slot), '\0'};
  std::size_t n = append(t, append(t, 0, "profile "), digit);
  if (reason < kProfileFieldCount) {  // kProfileFieldCount < kProfileReasonRule (gen_params.py)
    append(t, append(t, append(t, n, ": "), kParamInfo[kProfileFields[reason]].key), " out of range");
  } else if (reason >= kProfileReasonRule && reason < kProfileReasonName &&
             reason - kProfileReasonRule < kParamRuleCount) {
    n = append(t, append(t, n, ": rule "), kParamRules[reason - kProfileReasonRule].id);
    append(t, n, " violated with the profile applied");
  } else if (reason == kProfileReasonName) {
    append(t, n, ": name not [a-z][a-z0-9_-]* or taken by an earlier profile");
  } else if (reason == kProfileReasonLayout) {
    append(t, n, ": an empty slot with values, or a profile after an empty slot");
  } else if (reason > kProfileReasonScales && reason <= kProfileReasonScales + 3U) {
    static constexpr const char* kWhich[] = {"sigma", "phi", "sigma x phi"};
    n = append(t, append(t, n, ": "), kWhich[reason - kProfileReasonScales - 1U]);
    append(t, n, " outside the envelope (CONTROL_SPEC 8)");
  } else if (reason >= kProfileReasonEnvelope) {
    const unsigned j = reason - kProfileReasonEnvelope;
    n = append(t, n, ": outside the safety envelope (cell image)");
    if (j < kProfileFieldCount) {
      append(t, append(t, n, " at "), kParamInfo[kProfileFields[j]].key);
    }
  } else {
    return false;
  }
  return true;
}

}  // namespace

ParamSubcodeText describe_param_subcode(std::uint16_t code) noexcept {
  ParamSubcodeText t{};
  const char* fixed = nullptr;
  switch (code) {
    case 0:
      fixed = "no error";
      break;
    case sub::kParamImageMissing:
      fixed = "no parameter image";
      break;
    case sub::kParamImageCrc:
      fixed = "CRC-32/ISO-HDLC mismatch (corrupt image)";
      break;
    case sub::kParamImageVersion:
      fixed = "image format version not supported by this build";
      break;
    case sub::kParamImageSchema:
      fixed = "image built for another parameter schema (schema hash or version differs)";
      break;
    case sub::kParamImageLength:
      fixed = "image length inconsistent (truncated, padded or wrong payload size)";
      break;
    case sub::kParamImageMagic:
      fixed = "not a cutbox parameter image (bad magic)";
      break;
    case sub::kParamImageBadBool:
      fixed = "a bool field holds a byte other than 0 or 1";
      break;
    case sub::kParamStoreUnreadable:
      fixed = "parameter store unreadable";
      break;
    case sub::kParamTarget:
      fixed = "an emulator image, and the daemon does not run with --emulator";
      break;
    default:
      break;
  }
  if (fixed != nullptr) {
    append(&t, 0, fixed);
    return t;
  }
  const unsigned index = code & 0x0FFFu;
  const unsigned family = code & 0xF000u;
  if (family == 0x1000u && index < kParamCount) {
    append(&t, append(&t, 0, kParamInfo[index].key), " out of range");
  } else if (family == 0x2000u && index < kParamRuleCount) {
    append(&t, append(&t, append(&t, 0, "rule "), kParamRules[index].id), " violated");
  } else if (family == sub::kParamEnvelope && index < kParamCount) {
    append(&t, append(&t, 0, kParamInfo[index].key), " outside the safety envelope (cell image)");
  } else if (family == kParamProfile && describe_profile_subcode(code, &t)) {
    // written
  } else {
    static constexpr char kHex[] = "0123456789ABCDEF";
    char hex[7] = {
        '0', 'x', kHex[(code >> 12U) & 0xFU], kHex[(code >> 8U) & 0xFU], kHex[(code >> 4U) & 0xFU], kHex[code & 0xFU],
        '\0'};
    append(&t, append(&t, 0, "unknown PARAM_INVALID sub-code "), hex);
  }
  return t;
}

}  // namespace cutbox
