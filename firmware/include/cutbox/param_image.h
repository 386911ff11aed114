// The parameter image: the flashable, self-checking binary form of a Params set
// (byte layout in docs/param_image.md). Pure: no heap, no exceptions,
// no OS; every function is noexcept and works on caller-provided buffers.
//
// Layout, all integers little-endian, no padding, written byte by byte (never a
// memcpy of a struct), so it is independent of the host's endianness and ABI:
//
//   offset size field
//        0    4 magic           "CBXP" (0x43 0x42 0x58 0x50), u32 LE 0x50584243
//        4    2 format_version  kParamImageFormatVersion (1)
//        6    2 header_size     kParamImageHeaderSize (28)
//        8    4 schema_hash     kParamSchemaHash of the schema the payload follows
//       12    4 schema_version  kParamSchemaVersion
//       16    4 payload_length  bytes of payload after the header
//       20    4 sequence        flash sequence number (0 from the compiler; the
//                               store re-stamps it)
//       24    4 crc32           CRC-32/ISO-HDLC over bytes [0, 24) then the payload
//                               (the crc32 field itself is not covered)
//       28    n payload         every field of kParamInfo in schema order:
//                               f64 IEEE-754 binary64 (8 bytes), u32 (4 bytes),
//                               bool one byte 0 or 1 (any other byte is invalid);
//                               then profile slots 1..3 (kParamImageProfileBytes):
//                               16 name bytes, kProfileFieldCount f64 each
//
// CRC-32/ISO-HDLC: width 32, poly 0x04C11DB7 (reflected 0xEDB88320), init
// 0xFFFFFFFF, refin/refout true, xorout 0xFFFFFFFF; check value 0xCBF43926 for
// "123456789". It is zlib's and Python's binascii/zlib crc32.
//
// decode_param_image() checks integrity and representability only. Ranges and
// cross-field rules are validate()'s job, which Core runs again at BOOT.
#pragma once

#include <cstddef>
#include <cstdint>

#include "cutbox/params_generated.h"

namespace cutbox {

inline constexpr std::uint32_t kParamImageMagicWord = 0x50584243u;  ///< "CBXP" read as u32 LE
inline constexpr std::uint16_t kParamImageFormatVersion = 1;
inline constexpr std::size_t kParamImageHeaderSize = 28;

/// Byte offsets of the header fields.
inline constexpr std::size_t kParamImageOffMagic = 0;
inline constexpr std::size_t kParamImageOffVersion = 4;
inline constexpr std::size_t kParamImageOffHeaderSize = 6;
inline constexpr std::size_t kParamImageOffSchemaHash = 8;
inline constexpr std::size_t kParamImageOffSchemaVersion = 12;
inline constexpr std::size_t kParamImageOffPayloadLength = 16;
inline constexpr std::size_t kParamImageOffSequence = 20;
inline constexpr std::size_t kParamImageOffCrc = 24;

/// Encoded width of one field of type t: f64 8, u32 4, bool 1.
constexpr std::size_t param_wire_size(ParamType t) noexcept {
  return t == ParamType::kF64 ? 8u : (t == ParamType::kU32 ? 4u : 1u);
}

/// Payload bytes of this build's schema: the sum of param_wire_size() over kParamInfo.
std::size_t param_image_payload_size() noexcept;

/// The profile slots after the fields (CONTROL_SPEC 8): per slot 1..3 its
/// 16 name bytes, then its values as f64 in kProfileFields order.
inline constexpr std::size_t kParamImageProfileBytes =
    (kProfileSlots - 1u) * (kProfileNameSize + 8u * kProfileFieldCount);

/// An upper bound of param_image_size() known at compile time (every field as
/// wide as an f64), for sizing buffers.
inline constexpr std::size_t kParamImageMaxSize = kParamImageHeaderSize + 8u * kParamCount + kParamImageProfileBytes;

/// Total image size of this build: header + payload.
std::size_t param_image_size() noexcept;

/// CRC-32/ISO-HDLC of len bytes (see above). crc32_iso_hdlc(nullptr, 0) == 0.
std::uint32_t crc32_iso_hdlc(const std::uint8_t* data, std::size_t len) noexcept;

/// Continues a CRC-32/ISO-HDLC: crc32_iso_hdlc_update(crc32_iso_hdlc(a), b) is
/// the CRC of a followed by b. Start from 0 for an empty prefix.
std::uint32_t crc32_iso_hdlc_update(std::uint32_t crc, const std::uint8_t* data, std::size_t len) noexcept;

/// The header fields as read, without any check.
struct ParamImageHeader {
  std::uint32_t magic = 0;
  std::uint16_t format_version = 0;
  std::uint16_t header_size = 0;
  std::uint32_t schema_hash = 0;
  std::uint32_t schema_version = 0;
  std::uint32_t payload_length = 0;
  std::uint32_t sequence = 0;
  std::uint32_t crc32 = 0;
};

/// Reads the header fields of data[0, len). Returns false (and leaves *out
/// untouched) when len < kParamImageHeaderSize or a pointer is null.
bool read_param_image_header(const std::uint8_t* data, std::size_t len, ParamImageHeader* out) noexcept;

/// The CRC the header of data[0, len) should carry: over [0, 24) and the payload
/// its payload_length names. Returns false when the header or the payload does
/// not fit in len.
bool compute_param_image_crc(const std::uint8_t* data, std::size_t len, std::uint32_t* crc) noexcept;

/// Bytes the image starting at data claims to span (header_size + payload_length
/// from its header, when its magic and format version are this build's); 0 when
/// len is too short for a header, the magic or version differ, or the sum
/// overflows. Used by the store to cut an image out of a larger slot.
std::size_t param_image_claimed_size(const std::uint8_t* data, std::size_t len) noexcept;

/// Encodes p with the given sequence number into out[0, cap). Returns the image
/// size (param_image_size()), or 0 when out is null or cap is too small.
std::size_t encode_param_image(const Params& p, std::uint32_t sequence, std::uint8_t* out, std::size_t cap) noexcept;

/// Decodes the image data[0, len), which must be exactly one image (no trailing
/// bytes). Returns 0 and fills *out (and *sequence when not null), or a
/// PARAM_INVALID loader sub-code of fault_subcodes.h, checked in this order:
///   kParamImageMissing  data is null or len is 0
///   kParamImageMagic    the first 4 bytes are not "CBXP"
///   kParamImageLength   len shorter than a header
///   kParamImageVersion  format_version is not this build's
///   kParamImageLength   header_size wrong, or len != header_size + payload_length
///   kParamImageCrc      crc32 does not match
///   kParamImageSchema   schema_hash or schema_version is not this build's
///   kParamImageLength   payload_length differs from this schema's payload size
///   kParamImageBadBool  a bool byte other than 0 or 1
/// On error *out and *sequence are left untouched; either may be null (a pure check).
std::uint16_t decode_param_image(const std::uint8_t* data, std::size_t len, Params* out,
                                 std::uint32_t* sequence) noexcept;

/// Rewrites the sequence number of the image data[0, len) and recomputes its CRC.
/// Returns false (data untouched) when the header or its payload does not fit len.
bool restamp_param_image(std::uint8_t* data, std::size_t len, std::uint32_t sequence) noexcept;

/// The text of a PARAM_INVALID sub-code, in a fixed buffer (no allocation).
struct ParamSubcodeText {
  char text[112];
  const char* c_str() const noexcept { return text; }
};

/// Text of a PARAM_INVALID sub-code (fault_subcodes.h): the loader reasons,
/// "<key> out of range" for 0x1000|field, "rule <id> violated" for 0x2000|rule,
/// "<key> outside the safety envelope (cell image)" for 0x3000|field, else
/// "unknown PARAM_INVALID sub-code 0x....".
ParamSubcodeText describe_param_subcode(std::uint16_t code) noexcept;

}  // namespace cutbox
