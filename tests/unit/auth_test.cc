// Frame authentication: the CMAC against RFC 4493, the frame MAC and its
// freshness, the session-key derivation (CONTROL_SPEC 7 "Authentication").
#include "cutbox/auth.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "cutbox/node_codec.h"
#include "mac_nettle.h"

namespace cutbox {
namespace {

std::vector<std::uint8_t> hex(const std::string& s) {
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i + 1 < s.size(); i += 2) {
    out.push_back(static_cast<std::uint8_t>(std::stoul(s.substr(i, 2), nullptr, 16)));
  }
  return out;
}

std::string to_hex(const std::uint8_t* p, std::size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (std::size_t i = 0; i < n; ++i) {
    s += d[p[i] >> 4U];
    s += d[p[i] & 15U];
  }
  return s;
}

// RFC 4493 section 4: K = 2b7e1516 28aed2a6 abf71588 09cf4f3c.
TEST(Cmac, Rfc4493Vectors) {
  NettleMac mac;
  const auto key = hex("2b7e151628aed2a6abf7158809cf4f3c");
  mac.set_key(2, key.data());
  const auto msg = hex(
      "6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e5130c81c46a35ce411e5fbc1191a0a52eff69f2445df4f9b1"
      "7ad2b417be66c3710");
  struct Case {
    std::size_t len;
    const char* tag;
  };
  const Case cases[] = {{0, "bb1d6929e95937287fa37d129b756746"},
                        {16, "070a16b46b4d4144f79bdd9dd04a287c"},
                        {40, "dfa66747de9ae63030ca32611497c827"},
                        {64, "51f0bebf7e3b9d92fc49741779363cfe"}};
  for (const Case& c : cases) {
    std::array<std::uint8_t, 16> tag{};
    const auto p = mac.provider();
    p.cmac(p.ctx, 2, msg.data(), c.len, tag.data());
    EXPECT_EQ(to_hex(tag.data(), 16), c.tag) << "Mlen " << c.len;
  }
}

class FrameMac : public ::testing::Test {
 protected:
  void SetUp() override {
    std::array<std::uint8_t, 16> k{};
    for (std::size_t i = 0; i < k.size(); ++i) k[i] = static_cast<std::uint8_t>(0x40 + i);
    mac_.set_key(auth::slot_session(auth::Link::kMaster), k.data());
    k[0] ^= 1U;
    mac_.set_key(auth::slot_session(auth::Link::kSlave), k.data());
    p_ = mac_.provider();
  }
  proto::CanFrame command(std::uint32_t cycle, double fx) const {
    proto::CommandView c;
    c.enable = true;
    c.cycle = cycle;
    c.wrench = Vec4(fx, 0.0, 0.0, 0.0);
    proto::CanFrame f;
    proto::encode_command(proto::Msg::kMasterCmd, c, 7, &f);
    return f;
  }
  NettleMac mac_;
  auth::MacProvider p_;
  const std::uint8_t slot_ = auth::slot_session(auth::Link::kMaster);
};

TEST_F(FrameMac, ASealedFrameVerifiesAndKeepsItsCrc) {
  proto::CanFrame f = command(1234, 2.5);
  auth::seal(p_, slot_, proto::Msg::kMasterCmd, 1234, &f);
  EXPECT_EQ(proto::check_integrity(proto::message(proto::Msg::kMasterCmd), f), proto::Integrity::kOk);
  EXPECT_TRUE(auth::verify(p_, slot_, proto::Msg::kMasterCmd, 1234, f));
  // The MAC bytes are the last 8 and are not all zero.
  unsigned any = 0;
  for (std::size_t i = 24; i < 32; ++i) any |= f.data[i];
  EXPECT_NE(any, 0U);
  proto::CommandView back;
  ASSERT_EQ(proto::decode_command(f, proto::Msg::kMasterCmd, &back), proto::Integrity::kOk);
  EXPECT_DOUBLE_EQ(back.wrench(0), 2.5);
}

TEST_F(FrameMac, AnyChangeFailsTheMac) {
  proto::CanFrame f = command(1234, 2.5);
  auth::seal(p_, slot_, proto::Msg::kMasterCmd, 1234, &f);
  // Another freshness (a replay at another cycle), another key, another message's data ID.
  EXPECT_FALSE(auth::verify(p_, slot_, proto::Msg::kMasterCmd, 1234 + (1ULL << 32U), f));
  EXPECT_FALSE(auth::verify(p_, slot_, proto::Msg::kMasterCmd, 1235, f));
  EXPECT_FALSE(auth::verify(p_, auth::slot_session(auth::Link::kSlave), proto::Msg::kMasterCmd, 1234, f));
  EXPECT_FALSE(auth::verify(p_, slot_, proto::Msg::kSlaveCmd, 1234, f));
  // A forged payload with a recomputed CRC (what an attacker without the key can do).
  for (std::size_t byte = 2; byte < 32; ++byte) {
    proto::CanFrame g = f;
    g.data[byte] ^= 0x10U;
    const std::uint16_t crc = proto::e2e_crc(proto::message(proto::Msg::kMasterCmd), g.data.data());
    g.data[0] = static_cast<std::uint8_t>(crc & 0xFFU);
    g.data[1] = static_cast<std::uint8_t>(crc >> 8U);
    EXPECT_FALSE(auth::verify(p_, slot_, proto::Msg::kMasterCmd, 1234, g)) << "byte " << byte;
  }
}

TEST_F(FrameMac, EveryAuthenticatedMessageEndsInItsMac) {
  for (std::size_t i = 0; i < proto::kMessageCount; ++i) {
    const auto m = static_cast<proto::Msg>(i);
    const proto::MessageDef& def = proto::message(m);
    if (!auth::authenticated(m)) {
      EXPECT_EQ(m, proto::Msg::kBoxTrace);
      continue;
    }
    // The table's MacLo/MacHi signals sit exactly at mac_offset (page 0 and 1 alike).
    std::size_t found = 0;
    for (std::size_t s = 0; s < def.signal_count; ++s) {
      const std::string name = def.signals[s].name;
      if (name == "MacLo") {
        EXPECT_EQ(def.signals[s].start_bit, auth::mac_offset(m) * 8U) << def.name;
        ++found;
      } else if (name == "MacHi") {
        EXPECT_EQ(def.signals[s].start_bit, auth::mac_offset(m) * 8U + 32U) << def.name;
        ++found;
      }
    }
    EXPECT_GE(found, 2U) << def.name;
  }
}

TEST(Freshness, RebuildsTheHighWordAcrossTheWrap) {
  EXPECT_EQ(auth::rebuild_freshness(10, 9), 9U);
  EXPECT_EQ(auth::rebuild_freshness(10, 13), 13U);
  EXPECT_EQ(auth::rebuild_freshness(0xFFFFFFFFULL, 2), 0x100000002ULL);            // just after the wrap
  EXPECT_EQ(auth::rebuild_freshness(0x100000001ULL, 0xFFFFFFFEU), 0xFFFFFFFEULL);  // just before it
  EXPECT_EQ(auth::rebuild_freshness(5, 0xFFFFFFF0U), 0xFFFFFFF0ULL);               // never below 0
  EXPECT_EQ(auth::rebuild_freshness(0x300000010ULL, 0x10), 0x300000010ULL);
}

TEST(SessionKey, DependsOnSessionNonceLinkAndLongTermKey) {
  NettleMac mac;
  std::array<std::uint8_t, 16> k{};
  k.fill(0x11);
  mac.set_key(auth::slot_long_term(auth::Link::kMaster), k.data());
  mac.set_key(auth::slot_long_term(auth::Link::kSlave), k.data());
  k[3] = 0x12;
  mac.set_key(auth::slot_long_term(auth::Link::kConsole), k.data());
  const auto p = mac.provider();
  const auto fp = [&](auth::Link long_link, auth::Link link, std::uint64_t session, std::uint64_t nonce, bool wn) {
    auth::install_session_key(p, auth::slot_long_term(long_link), auth::slot_session(auth::Link::kMaster), link,
                              session, nonce, wn);
    return auth::fingerprint(p, auth::slot_session(auth::Link::kMaster));
  };
  const auto base = fp(auth::Link::kMaster, auth::Link::kMaster, 1, 2, true);
  EXPECT_EQ(base, fp(auth::Link::kMaster, auth::Link::kMaster, 1, 2, true));   // deterministic: both ends agree
  EXPECT_NE(base, fp(auth::Link::kMaster, auth::Link::kMaster, 3, 2, true));   // another boot of the box
  EXPECT_NE(base, fp(auth::Link::kMaster, auth::Link::kMaster, 1, 4, true));   // another boot of the node
  EXPECT_NE(base, fp(auth::Link::kSlave, auth::Link::kSlave, 1, 2, true));     // same long-term bytes, other link
  EXPECT_NE(base, fp(auth::Link::kConsole, auth::Link::kMaster, 1, 2, true));  // another long-term key
  // The console key ignores the Nonce.
  EXPECT_EQ(fp(auth::Link::kConsole, auth::Link::kConsole, 9, 1, false),
            fp(auth::Link::kConsole, auth::Link::kConsole, 9, 2, false));
}

TEST(Fingerprint, DiffersPerKeyAndIsNotTheKey) {
  NettleMac mac;
  std::array<std::uint8_t, 16> a{};
  std::array<std::uint8_t, 16> b{};
  b[15] = 1;
  mac.set_key(0, a.data());
  mac.set_key(1, b.data());
  const auto p = mac.provider();
  const auto fa = auth::fingerprint(p, 0);
  EXPECT_NE(fa, auth::fingerprint(p, 1));
  EXPECT_NE(to_hex(fa.data(), 8), to_hex(a.data(), 8));
}

}  // namespace
}  // namespace cutbox
