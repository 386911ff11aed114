// Tests of the pure parameter image codec (firmware/src/param_image.cc): layout,
// CRC, round trip of every field, and each integrity failure's sub-code.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "cutbox/params_generated.h"

namespace cutbox {
namespace {

std::vector<std::uint8_t> encode(const Params& p, std::uint32_t seq = 0) {
  std::vector<std::uint8_t> b(kParamImageMaxSize);
  const std::size_t n = encode_param_image(p, seq, b.data(), b.size());
  EXPECT_EQ(n, param_image_size());
  b.resize(n);
  return b;
}

std::uint32_t le32(const std::vector<std::uint8_t>& b, std::size_t off) {
  return static_cast<std::uint32_t>(b[off]) | static_cast<std::uint32_t>(b[off + 1]) << 8 |
         static_cast<std::uint32_t>(b[off + 2]) << 16 | static_cast<std::uint32_t>(b[off + 3]) << 24;
}

std::uint64_t le64(const std::vector<std::uint8_t>& b, std::size_t off) {
  return static_cast<std::uint64_t>(le32(b, off)) | static_cast<std::uint64_t>(le32(b, off + 4)) << 32;
}

void set_le32(std::vector<std::uint8_t>& b, std::size_t off, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) {
    b[off + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
  }
}

// The CRC the layout prescribes, computed from the definition: bytes [0, 24) and
// the payload, over one contiguous copy (not through the codec's own helper).
std::uint32_t prescribed_crc(const std::vector<std::uint8_t>& b) {
  std::vector<std::uint8_t> covered(b.begin(), b.begin() + 24);
  covered.insert(covered.end(), b.begin() + 28, b.end());
  return crc32_iso_hdlc(covered.data(), covered.size());
}

// Makes b's CRC right again after an edit, so that the check under test is the
// one that trips, not the CRC.
void fix_crc(std::vector<std::uint8_t>& b) { set_le32(b, kParamImageOffCrc, prescribed_crc(b)); }

std::uint64_t bits(double d) {
  std::uint64_t u = 0;
  std::memcpy(&u, &d, sizeof u);
  return u;
}

// Field i set to a value different from its default, distinct per field, still
// representable (u32: integer; bool: the other value); inside the range when the
// range leaves room, so the set is a plausible image too.
double distinct_value(std::size_t i) {
  const ParamInfo& info = kParamInfo[i];
  switch (info.type) {
    case ParamType::kBool:
      return info.default_value == 1.0 ? 0.0 : 1.0;
    case ParamType::kU32: {
      double v = info.default_value + 1.0 + static_cast<double>(i % 3);
      if (v > info.max) {
        // A narrow range (image.target: 0..1): the neighbour that fits.
        v = info.default_value + 1.0 <= info.max ? info.default_value + 1.0 : info.default_value - 1.0;
      }
      return v;
    }
    case ParamType::kF64:
      break;
  }
  // A value with a long mantissa, so a byte-order or truncation bug shows.
  const double frac = 0.05 + 0.9 * static_cast<double>(i + 1) / static_cast<double>(kParamCount + 1) + 3.14159e-7;
  const double v = info.min + (info.max - info.min) * frac;
  return v == info.default_value ? std::nextafter(v, info.max) : v;
}

Params all_distinct() {
  Params p = default_params();
  for (std::size_t i = 0; i < kParamCount; ++i) {
    EXPECT_TRUE(param_set(p, i, distinct_value(i))) << kParamInfo[i].key;
  }
  // Every profile byte distinct too (any bytes round-trip: profile_error() judges them).
  for (std::size_t s = 0; s < p.profile.size(); ++s) {
    for (std::size_t k = 0; k < kProfileNameSize; ++k) {
      p.profile[s].name[k] = static_cast<char>(0x41 + s * kProfileNameSize + k);
    }
    for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
      p.profile[s].value[j] = 1000.0 + static_cast<double>(s * kProfileFieldCount + j) + 0.125;
    }
  }
  return p;
}

TEST(Crc32IsoHdlc, CheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(crc32_iso_hdlc(reinterpret_cast<const std::uint8_t*>(s), 9), 0xCBF43926u);
  EXPECT_EQ(crc32_iso_hdlc(nullptr, 0), 0u);
  // Incremental equals one pass.
  const std::uint32_t head = crc32_iso_hdlc(reinterpret_cast<const std::uint8_t*>(s), 4);
  EXPECT_EQ(crc32_iso_hdlc_update(head, reinterpret_cast<const std::uint8_t*>(s) + 4, 5), 0xCBF43926u);
}

TEST(ParamImage, SizeIsHeaderPlusEveryFieldWidth) {
  std::size_t payload = 0;
  for (const ParamInfo& info : kParamInfo) {
    payload += info.type == ParamType::kF64 ? 8 : (info.type == ParamType::kU32 ? 4 : 1);
  }
  payload += (kProfileSlots - 1) * (kProfileNameSize + 8 * kProfileFieldCount);  // the profile slots
  EXPECT_EQ(param_image_payload_size(), payload);
  EXPECT_EQ(param_image_size(), 28 + payload);
  EXPECT_LE(param_image_size(), kParamImageMaxSize);
  std::printf("parameter image: %zu bytes (header 28, payload %zu, %zu fields)\n", param_image_size(), payload,
              kParamCount);
}

TEST(ParamImage, HeaderLayoutIsLittleEndianAsDocumented) {
  const std::vector<std::uint8_t> b = encode(default_params(), 0x01020304u);
  ASSERT_EQ(b.size(), param_image_size());
  EXPECT_EQ(b[0], 'C');
  EXPECT_EQ(b[1], 'B');
  EXPECT_EQ(b[2], 'X');
  EXPECT_EQ(b[3], 'P');
  EXPECT_EQ(b[4], 1);  // format version 1, u16 LE
  EXPECT_EQ(b[5], 0);
  EXPECT_EQ(b[6], 28);  // header size, u16 LE
  EXPECT_EQ(b[7], 0);
  EXPECT_EQ(le32(b, 8), kParamSchemaHash);
  EXPECT_EQ(le32(b, 12), kParamSchemaVersion);
  EXPECT_EQ(le32(b, 16), param_image_payload_size());
  EXPECT_EQ(b[20], 0x04);  // sequence, LE
  EXPECT_EQ(b[23], 0x01);
  EXPECT_EQ(le32(b, 24), prescribed_crc(b));
}

TEST(ParamImage, EveryFieldSitsAtItsOffsetInSchemaOrder) {
  const Params p = all_distinct();
  const std::vector<std::uint8_t> b = encode(p);
  std::size_t off = kParamImageHeaderSize;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const double v = param_get(p, i);
    switch (kParamInfo[i].type) {
      case ParamType::kF64:
        EXPECT_EQ(le64(b, off), bits(v)) << kParamInfo[i].key;
        off += 8;
        break;
      case ParamType::kU32:
        EXPECT_EQ(le32(b, off), static_cast<std::uint32_t>(v)) << kParamInfo[i].key;
        off += 4;
        break;
      case ParamType::kBool:
        EXPECT_EQ(b[off], v == 1.0 ? 1 : 0) << kParamInfo[i].key;
        off += 1;
        break;
    }
  }
  // Then slots 1..3: 16 name bytes, the values as f64 LE.
  for (const ParamProfile& s : p.profile) {
    for (std::size_t k = 0; k < kProfileNameSize; ++k) {
      EXPECT_EQ(b[off + k], static_cast<std::uint8_t>(s.name[k]));
    }
    off += kProfileNameSize;
    for (const double v : s.value) {
      EXPECT_EQ(le64(b, off), bits(v));
      off += 8;
    }
  }
  EXPECT_EQ(off, b.size());
}

TEST(ParamImage, RoundTripOfEveryField) {
  const Params p = all_distinct();
  const std::vector<std::uint8_t> b = encode(p, 42);
  Params q = default_params();
  std::uint32_t seq = 0;
  ASSERT_EQ(decode_param_image(b.data(), b.size(), &q, &seq), 0);
  EXPECT_EQ(seq, 42u);
  for (std::size_t i = 0; i < kParamCount; ++i) {
    EXPECT_NE(param_get(p, i), kParamInfo[i].default_value) << kParamInfo[i].key << " must differ from its default";
    EXPECT_EQ(bits(param_get(q, i)), bits(param_get(p, i))) << kParamInfo[i].key;
  }
  for (std::size_t s = 0; s < p.profile.size(); ++s) {
    EXPECT_EQ(q.profile[s].name, p.profile[s].name) << "slot " << s + 1;
    for (std::size_t j = 0; j < kProfileFieldCount; ++j) {
      EXPECT_EQ(bits(q.profile[s].value[j]), bits(p.profile[s].value[j])) << "slot " << s + 1 << " value " << j;
    }
  }
}

TEST(ParamImage, EachFieldAloneRoundTrips) {
  // One field changed at a time: a swapped pair of fields of one type would
  // survive the all-fields test only if both were swapped back; not this one.
  for (std::size_t i = 0; i < kParamCount; ++i) {
    Params p = default_params();
    ASSERT_TRUE(param_set(p, i, distinct_value(i)));
    const std::vector<std::uint8_t> b = encode(p);
    Params q = default_params();
    ASSERT_EQ(decode_param_image(b.data(), b.size(), &q, nullptr), 0);
    for (std::size_t k = 0; k < kParamCount; ++k) {
      EXPECT_EQ(bits(param_get(q, k)), bits(param_get(p, k)))
          << "set " << kParamInfo[i].key << ", read " << kParamInfo[k].key;
    }
  }
}

TEST(ParamImage, SpecialDoublesKeepTheirBits) {
  // The codec carries bits; validate() (in Core) is what rejects NaN and -0 is
  // not its business. Representable is all decode checks.
  const std::size_t i = param_index("gains.K_x");
  ASSERT_LT(i, kParamCount);
  for (const double v : {-0.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                         std::numeric_limits<double>::denorm_min(), -1e300}) {
    Params p = default_params();
    ASSERT_TRUE(param_set(p, i, v));
    const std::vector<std::uint8_t> b = encode(p);
    Params q = default_params();
    ASSERT_EQ(decode_param_image(b.data(), b.size(), &q, nullptr), 0);
    EXPECT_EQ(bits(q.gains.K_x), bits(v)) << v;
  }
}

TEST(ParamImage, EncodeRefusesASmallBuffer) {
  std::vector<std::uint8_t> b(param_image_size() - 1, 0xAA);
  EXPECT_EQ(encode_param_image(default_params(), 0, b.data(), b.size()), 0u);
  EXPECT_EQ(b[0], 0xAA) << "nothing written";
  EXPECT_EQ(encode_param_image(default_params(), 0, nullptr, 4096), 0u);
}

struct Corruption {
  const char* name;
  std::uint16_t expected;
  void (*apply)(std::vector<std::uint8_t>& b);
};

const Corruption kCorruptions[] = {
    {"truncated to half a header", sub::kParamImageLength, [](std::vector<std::uint8_t>& b) { b.resize(14); }},
    {"three bytes", sub::kParamImageLength, [](std::vector<std::uint8_t>& b) { b.resize(3); }},
    {"half a header, not an image", sub::kParamImageMagic,
     [](std::vector<std::uint8_t>& b) {
       b.resize(14);
       b[0] = '[';
     }},
    {"truncated by one byte", sub::kParamImageLength, [](std::vector<std::uint8_t>& b) { b.pop_back(); }},
    {"one trailing byte", sub::kParamImageLength, [](std::vector<std::uint8_t>& b) { b.push_back(0); }},
    {"magic", sub::kParamImageMagic, [](std::vector<std::uint8_t>& b) { b[3] = 'Q'; }},
    {"erased flash", sub::kParamImageMagic, [](std::vector<std::uint8_t>& b) { std::fill(b.begin(), b.end(), 0xFF); }},
    {"old format version 0", sub::kParamImageVersion,
     [](std::vector<std::uint8_t>& b) {
       b[4] = 0;
       fix_crc(b);
     }},
    {"future format version 2", sub::kParamImageVersion,
     [](std::vector<std::uint8_t>& b) {
       b[4] = 2;
       fix_crc(b);
     }},
    {"header size", sub::kParamImageLength,
     [](std::vector<std::uint8_t>& b) {
       b[6] = 32;
       fix_crc(b);
     }},
    {"payload length names more than is there", sub::kParamImageLength,
     [](std::vector<std::uint8_t>& b) {
       set_le32(b, 16, le32(b, 16) + 1);
       fix_crc(b);
     }},
    {"payload length of another schema", sub::kParamImageLength,
     [](std::vector<std::uint8_t>& b) {
       b.pop_back();
       set_le32(b, 16, le32(b, 16) - 1);
       fix_crc(b);
     }},
    {"crc field", sub::kParamImageCrc, [](std::vector<std::uint8_t>& b) { b[24] ^= 0x01; }},
    {"payload byte", sub::kParamImageCrc, [](std::vector<std::uint8_t>& b) { b[100] ^= 0x80; }},
    {"sequence changed without a new CRC", sub::kParamImageCrc, [](std::vector<std::uint8_t>& b) { b[20] ^= 1; }},
    {"schema hash", sub::kParamImageSchema,
     [](std::vector<std::uint8_t>& b) {
       set_le32(b, 8, kParamSchemaHash ^ 0x00010000u);
       fix_crc(b);
     }},
    {"schema version", sub::kParamImageSchema,
     [](std::vector<std::uint8_t>& b) {
       set_le32(b, 12, kParamSchemaVersion + 1);
       fix_crc(b);
     }},
};

TEST(ParamImage, EachCorruptionKindGivesItsSubcode) {
  for (const Corruption& c : kCorruptions) {
    std::vector<std::uint8_t> b = encode(default_params(), 7);
    c.apply(b);
    Params q = default_params();
    q.gains.K_x = 123.0;  // must stay untouched on error
    std::uint32_t seq = 99;
    EXPECT_EQ(decode_param_image(b.data(), b.size(), &q, &seq), c.expected) << c.name;
    EXPECT_EQ(q.gains.K_x, 123.0) << c.name;
    EXPECT_EQ(seq, 99u) << c.name;
  }
  EXPECT_EQ(decode_param_image(nullptr, 0, nullptr, nullptr), sub::kParamImageMissing);
  const std::vector<std::uint8_t> b = encode(default_params());
  EXPECT_EQ(decode_param_image(b.data(), 0, nullptr, nullptr), sub::kParamImageMissing);
}

TEST(ParamImage, BoolByteOtherThanZeroOrOneIsInvalid) {
  std::size_t off = kParamImageHeaderSize;
  bool found = false;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    if (kParamInfo[i].type == ParamType::kBool) {
      found = true;
      for (const std::uint8_t byte : {std::uint8_t{2}, std::uint8_t{0x80}, std::uint8_t{0xFF}}) {
        std::vector<std::uint8_t> b = encode(default_params());
        b[off] = byte;
        fix_crc(b);
        EXPECT_EQ(decode_param_image(b.data(), b.size(), nullptr, nullptr), sub::kParamImageBadBool)
            << kParamInfo[i].key << " byte " << int{byte};
      }
      for (const std::uint8_t byte : {std::uint8_t{0}, std::uint8_t{1}}) {
        std::vector<std::uint8_t> b = encode(default_params());
        b[off] = byte;
        fix_crc(b);
        Params q = default_params();
        ASSERT_EQ(decode_param_image(b.data(), b.size(), &q, nullptr), 0);
        EXPECT_EQ(param_get(q, i), static_cast<double>(byte));
      }
    }
    off += param_wire_size(kParamInfo[i].type);
  }
  EXPECT_TRUE(found) << "the schema has no bool field: this test checks nothing";
}

TEST(ParamImage, EveryBitFlipIsDetected) {
  const std::vector<std::uint8_t> good = encode(all_distinct(), 5);
  std::size_t flips = 0;
  for (std::size_t byte = 0; byte < good.size(); ++byte) {
    for (int bit = 0; bit < 8; ++bit) {
      std::vector<std::uint8_t> b = good;
      b[byte] = static_cast<std::uint8_t>(b[byte] ^ (1u << bit));
      EXPECT_NE(decode_param_image(b.data(), b.size(), nullptr, nullptr), 0) << "byte " << byte << " bit " << bit;
      ++flips;
    }
  }
  EXPECT_EQ(flips, good.size() * 8);
}

TEST(ParamImage, RestampChangesOnlySequenceAndCrc) {
  std::vector<std::uint8_t> b = encode(all_distinct(), 0);
  const std::vector<std::uint8_t> before = b;
  ASSERT_TRUE(restamp_param_image(b.data(), b.size(), 0xFFFFFFFFu));
  std::uint32_t seq = 0;
  ASSERT_EQ(decode_param_image(b.data(), b.size(), nullptr, &seq), 0);
  EXPECT_EQ(seq, 0xFFFFFFFFu);
  for (std::size_t k = 0; k < b.size(); ++k) {
    if (k < 20 || k >= 28) {
      EXPECT_EQ(b[k], before[k]) << "byte " << k;
    }
  }
  EXPECT_FALSE(restamp_param_image(b.data(), 20, 1));
}

TEST(ParamImage, ClaimedSizeCutsAnImageOutOfASlot) {
  std::vector<std::uint8_t> slot(4096, 0xFF);
  const std::vector<std::uint8_t> b = encode(default_params(), 3);
  std::copy(b.begin(), b.end(), slot.begin());
  ASSERT_EQ(param_image_claimed_size(slot.data(), slot.size()), b.size());
  EXPECT_EQ(decode_param_image(slot.data(), b.size(), nullptr, nullptr), 0);
  EXPECT_EQ(decode_param_image(slot.data(), slot.size(), nullptr, nullptr), sub::kParamImageLength);
  slot[0] = 0xFF;
  EXPECT_EQ(param_image_claimed_size(slot.data(), slot.size()), 0u);
}

TEST(ParamSubcodeText, NamesEveryFieldRuleAndEnvelopeRowWhole) {
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const auto code = static_cast<std::uint16_t>(0x1000u | i);
    EXPECT_EQ(std::string(describe_param_subcode(code).c_str()), std::string(kParamInfo[i].key) + " out of range");
    const auto env = static_cast<std::uint16_t>(sub::kParamEnvelope | i);
    EXPECT_EQ(std::string(describe_param_subcode(env).c_str()),
              std::string(kParamInfo[i].key) + " outside the safety envelope (cell image)");
  }
  for (std::size_t i = 0; i < kParamRuleCount; ++i) {
    const auto code = static_cast<std::uint16_t>(0x2000u | i);
    EXPECT_EQ(std::string(describe_param_subcode(code).c_str()),
              std::string("rule ") + kParamRules[i].id + " violated");
  }
}

TEST(ParamSubcodeText, LoaderReasonsAndUnknownCodes) {
  EXPECT_STREQ(describe_param_subcode(0).c_str(), "no error");
  EXPECT_STREQ(describe_param_subcode(sub::kParamImageCrc).c_str(), "CRC-32/ISO-HDLC mismatch (corrupt image)");
  EXPECT_STREQ(describe_param_subcode(sub::kParamTarget).c_str(),
               "an emulator image, and the daemon does not run with --emulator");
  EXPECT_STREQ(describe_param_subcode(0x4ABC).c_str(), "unknown PARAM_INVALID sub-code 0x4ABC");
  // An index past the table is not read: it is an unknown code.
  const auto past = static_cast<std::uint16_t>(0x1000u | kParamCount);
  EXPECT_EQ(std::string(describe_param_subcode(past).c_str()).rfind("unknown PARAM_INVALID sub-code 0x1", 0), 0u);
}

}  // namespace
}  // namespace cutbox
