// Boot from the parameter store: load_boot_params() + Core, as the daemon does.
// A store that holds no usable image leaves the box in FAULT(PARAM_INVALID) with
// the reason in the sub-code and refuses to engage; a valid one boots to IDLE
// with exactly the compiled values; flashing while the box runs changes nothing
// until the next boot.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core_rig.h"
#include "cutbox/core.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "cutbox/params_generated.h"
#include "param_store.h"
#include "params/param_source.h"

namespace cutbox {
namespace {

using Bytes = std::vector<std::uint8_t>;

class BootTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/cutbox_boot_test.XXXXXX";
    const char* d = ::mkdtemp(tmpl);
    ASSERT_NE(d, nullptr);
    dir_ = d;
    store_ = dir_ + "/params.store";
  }
  void TearDown() override {
    std::remove(store_.c_str());
    ::rmdir(dir_.c_str());
  }

  // Writes a store file holding `image` in slot A (bypassing flash's checks, as
  // a corrupted or foreign store would), slot B erased.
  void write_store_with(const Bytes& image) const {
    Bytes store(kStoreSize, kStoreErasedByte);
    std::copy(image.begin(), image.end(), store.begin());
    std::FILE* f = std::fopen(store_.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(std::fwrite(store.data(), 1, store.size(), f), store.size());
    std::fclose(f);
  }

  std::string dir_;
  std::string store_;
};

Bytes encode(const Params& p, std::uint32_t seq = 1) {
  Bytes b(kParamImageMaxSize);
  b.resize(encode_param_image(p, seq, b.data(), b.size()));
  return b;
}

void fix_crc(Bytes& b) {
  std::uint32_t crc = 0;
  ASSERT_TRUE(compute_param_image_crc(b.data(), b.size(), &crc));
  for (int i = 0; i < 4; ++i) {
    b[kParamImageOffCrc + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(crc >> (8 * i));
  }
}

std::uint64_t bits(double d) {
  std::uint64_t u = 0;
  std::memcpy(&u, &d, sizeof u);
  return u;
}

void expect_same_params(const Params& a, const Params& b, const char* what) {
  for (std::size_t i = 0; i < kParamCount; ++i) {
    EXPECT_EQ(bits(param_get(a, i)), bits(param_get(b, i))) << what << ": " << kParamInfo[i].key;
  }
}

// Boots a Core from the store, as the daemon does, and checks that it stays in
// FAULT(PARAM_INVALID) with `sub` and never engages, whatever is asked of it.
void expect_refuses(const std::string& store, std::uint16_t sub_code, const char* what) {
  const BootParams bp = load_boot_params(store);
  test::Rig rig(bp.params, bp.load_error);
  Outputs out = rig.step();  // BOOT
  EXPECT_EQ(out.status.state, State::kFault) << what << ": " << bp.message;
  EXPECT_EQ(out.status.fault, FaultCode::kParamInvalid) << what;
  EXPECT_EQ(out.status.fault_sub, sub_code) << what << ": " << bp.message;
  // An operator asks to engage, then to reset, then to engage again: nothing moves.
  rig.request(RequestKind::kEngage, Mode::kU);
  out = rig.run(50);
  EXPECT_EQ(out.status.state, State::kFault) << what;
  EXPECT_TRUE(test::is_safe(out)) << what;
  rig.request(RequestKind::kReset);
  out = rig.run(50);
  EXPECT_EQ(out.status.state, State::kFault) << what << ": a reset cannot clear PARAM_INVALID";
  rig.request(RequestKind::kEngage, Mode::kT);
  for (int i = 0; i < 500; ++i) {
    out = rig.step();
    ASSERT_NE(out.status.state, State::kEngage) << what;
    ASSERT_NE(out.status.state, State::kActive) << what;
    ASSERT_TRUE(test::is_safe(out)) << what;
  }
  EXPECT_EQ(out.status.fault_sub, sub_code) << what << ": the first cause stays";
}

TEST_F(BootTest, MissingStore) {
  const BootParams bp = load_boot_params(store_);
  EXPECT_EQ(bp.load_error, sub::kParamImageMissing);
  EXPECT_EQ(bp.slot, -1);
  EXPECT_NE(bp.message.find("nothing flashed"), std::string::npos) << bp.message;
  expect_refuses(store_, sub::kParamImageMissing, "missing store");
}

TEST_F(BootTest, ErasedStore) {
  write_store_with(Bytes{});
  expect_refuses(store_, sub::kParamImageMissing, "erased store");
}

TEST_F(BootTest, CorruptImage) {
  Bytes b = encode(default_params());
  b[200] ^= 0x04;
  write_store_with(b);
  expect_refuses(store_, sub::kParamImageCrc, "corrupt image");
}

TEST_F(BootTest, OldFormatVersion) {
  Bytes b = encode(default_params());
  b[kParamImageOffVersion] = 0;  // an image of a format before this one, CRC intact
  fix_crc(b);
  write_store_with(b);
  expect_refuses(store_, sub::kParamImageVersion, "old format version");
}

TEST_F(BootTest, WrongSchema) {
  Bytes b = encode(default_params());
  b[kParamImageOffSchemaHash] ^= 0x5A;  // compiled against another params.toml
  fix_crc(b);
  write_store_with(b);
  expect_refuses(store_, sub::kParamImageSchema, "wrong schema");
}

TEST_F(BootTest, BadBoolByte) {
  Bytes b = encode(default_params());
  std::size_t off = kParamImageHeaderSize;
  for (std::size_t i = 0; i < kParamCount && kParamInfo[i].type != ParamType::kBool; ++i) {
    off += param_wire_size(kParamInfo[i].type);
  }
  ASSERT_LT(off, b.size());
  b[off] = 2;
  fix_crc(b);
  write_store_with(b);
  expect_refuses(store_, sub::kParamImageBadBool, "bool byte 2");
}

TEST_F(BootTest, NotAStore) {
  std::FILE* f = std::fopen(store_.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fputs("not a store", f);
  std::fclose(f);
  expect_refuses(store_, sub::kParamStoreUnreadable, "file of the wrong size");
}

TEST_F(BootTest, OutOfRangeImage) {
  // Integrity is fine, so the loader passes it; Core's validate() at BOOT refuses.
  Params p = default_params();
  p.unicycle.K_lm = 6000.0;  // max 5000
  write_store_with(encode(p));
  const BootParams bp = load_boot_params(store_);
  EXPECT_EQ(bp.load_error, 0) << bp.message;
  expect_refuses(store_, static_cast<std::uint16_t>(0x1000u | param_index("unicycle.K_lm")), "out of range");
}

TEST_F(BootTest, CrossFieldRuleViolated) {
  Params p = default_params();
  p.workspace.x_min_m = 0.5;  // above x_max_m 0.3: each in range, the box empty
  write_store_with(encode(p));
  std::size_t rule = kParamRuleCount;
  for (std::size_t r = 0; r < kParamRuleCount; ++r) {
    if (std::strcmp(kParamRules[r].id, "workspace_x") == 0) {
      rule = r;
    }
  }
  ASSERT_LT(rule, kParamRuleCount);
  expect_refuses(store_, static_cast<std::uint16_t>(0x2000u | rule), "rule workspace_x");
}

TEST_F(BootTest, ValidImageBootsToIdleWithExactlyTheCompiledValues) {
  const SourceResult src = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/examples/soft_walls.toml");
  ASSERT_TRUE(src.ok()) << (src.errors.empty() ? "" : src.errors[0].message);
  const FlashResult r = flash_store_file(store_, encode(src.params, 0));
  ASSERT_TRUE(r.ok) << r.message;
  const BootParams bp = load_boot_params(store_);
  ASSERT_EQ(bp.load_error, 0) << bp.message;
  EXPECT_EQ(bp.slot, 0);
  EXPECT_EQ(bp.sequence, 1u);
  test::Rig rig(bp.params, bp.load_error);
  const Outputs out = rig.step();
  EXPECT_EQ(out.status.state, State::kIdle);
  EXPECT_EQ(out.status.fault, FaultCode::kNone);
  expect_same_params(rig.core().params(), src.params, "running values");
  EXPECT_NE(rig.core().params().unicycle.K_lm, default_params().unicycle.K_lm) << "the expert source changes K_lm";
  // And it engages: the refusals above are the image's doing, not the rig's.
  EXPECT_TRUE(rig.go_active(Mode::kU));
}

TEST_F(BootTest, FlashingWhileRunningChangesNothingUntilTheNextBoot) {
  Params first = default_params();
  first.unicycle.K_lm = 300.0;
  ASSERT_TRUE(flash_store_file(store_, encode(first, 0)).ok);
  const BootParams bp = load_boot_params(store_);
  ASSERT_EQ(bp.load_error, 0);
  test::Rig rig(bp.params, bp.load_error);
  ASSERT_TRUE(rig.go_active(Mode::kU));

  // Re-flash twice while ACTIVE: the store changes under the running box.
  Params second = default_params();
  second.unicycle.K_lm = 100.0;
  second.loop.period_us = 2000;
  ASSERT_TRUE(flash_store_file(store_, encode(second, 0)).ok);
  ASSERT_TRUE(flash_store_file(store_, encode(second, 0)).ok);
  const Outputs out = rig.run(200);
  EXPECT_EQ(out.status.state, State::kActive) << "the running box is not disturbed";
  expect_same_params(rig.core().params(), first, "running values after the re-flash");

  // The next boot picks the new image up.
  const BootParams again = load_boot_params(store_);
  ASSERT_EQ(again.load_error, 0) << again.message;
  EXPECT_EQ(again.sequence, 3u);
  EXPECT_EQ(again.slot, 0);
  Core next(again.params, again.load_error);
  EXPECT_EQ(next.step(0, Inputs{}).status.state, State::kIdle);
  expect_same_params(next.params(), second, "values after the next boot");
}

TEST_F(BootTest, TornNewestSlotBootsThePrevious) {
  Params a = default_params();
  a.carlike.K_zm = 0.8;
  ASSERT_TRUE(flash_store_file(store_, encode(a, 0)).ok);
  Params b = default_params();
  b.carlike.K_zm = 1.6;
  ASSERT_TRUE(flash_store_file(store_, encode(b, 0)).ok);
  // Tear slot B's payload as an interrupted write would.
  std::FILE* f = std::fopen(store_.c_str(), "r+b");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fseek(f, static_cast<long>(kStoreSlotSize + 300), SEEK_SET), 0);
  const Bytes junk(100, 0xFF);
  ASSERT_EQ(std::fwrite(junk.data(), 1, junk.size(), f), junk.size());
  std::fclose(f);
  const BootParams bp = load_boot_params(store_);
  ASSERT_EQ(bp.load_error, 0) << bp.message;
  EXPECT_EQ(bp.slot, 0);
  EXPECT_NE(bp.message.find("slot B: CRC"), std::string::npos) << bp.message;
  Core core(bp.params, bp.load_error);
  EXPECT_EQ(core.step(0, Inputs{}).status.state, State::kIdle);
  EXPECT_EQ(core.params().carlike.K_zm, 0.8);
}

}  // namespace
}  // namespace cutbox
