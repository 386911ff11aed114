// tools::StatusAuth (host_tools/tools/tool_support.h): BOX_STATUS as
// cutbox-console and cutbox-record verify it, on the frames of a keyed Box
// (tests/unit/box_keys_rig.h) in simulated time: every frame of the box
// verifies under the right console key, none under a wrong one, a forged page
// 1 claiming another Session does not take over, a restarted box's new Session
// is learnt from its first page 1 (the page 0 frames before it held, then
// verified), and the cycle's high word is found past 2^32.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "../unit/box_keys_rig.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "tools/tool_support.h"

namespace cutbox {
namespace {

using tools::StatusAuth;

/// The BOX_STATUS frames of the master bus over `cycles` cycles of a keyed rig.
std::vector<proto::CanFrame> statuses(test::BoxRig& rig, int cycles) {
  std::vector<proto::CanFrame> out;
  for (int k = 0; k < cycles; ++k) {
    const Box::TxBatch& tx = rig.step_good();
    for (std::size_t i = 0; i < tx.count; ++i) {
      if (tx.frames[i].id == proto::kIdBoxStatus && tx.frames[i].iface == kBusMaster) {
        out.push_back(tx.frames[i]);
      }
    }
  }
  return out;
}

struct Fed {
  std::vector<StatusAuth::Frame> released;
  int page0 = 0;
  int page1 = 0;
};

Fed feed(StatusAuth& a, const std::vector<proto::CanFrame>& frames) {
  Fed r;
  for (const proto::CanFrame& f : frames) {
    proto::StatusView v;
    EXPECT_EQ(proto::decode_status(f, &v), proto::Integrity::kOk);
    (v.page == 1 ? r.page1 : r.page0) += 1;
    a.take(f, v, &r.released);
  }
  return r;
}

TEST(StatusAuth, EveryFrameOfTheBoxVerifiesInReceiveOrder) {
  test::BoxRig rig;
  const std::vector<proto::CanFrame> frames = statuses(rig, 400);  // 1 kHz: 40 status frames, 4 page 1
  StatusAuth a(test_key_store());
  ASSERT_TRUE(a.has_key());
  const Fed r = feed(a, frames);
  ASSERT_GE(r.page1, 3);
  EXPECT_EQ(a.failed(), 0U);
  EXPECT_TRUE(a.trusted());
  EXPECT_EQ(a.session(), rig.box.session());
  // The page 0 frames before the first page 1 are held, then released before
  // it; those after the last page 1 verify at once (the Session is known).
  EXPECT_EQ(a.held(), 0U);
  EXPECT_EQ(a.verified(), frames.size());
  ASSERT_EQ(r.released.size(), frames.size());
  for (std::size_t i = 0; i < r.released.size(); ++i) {
    EXPECT_EQ(r.released[i].frame.data, frames[i].data) << "frame " << i << " out of order";
  }
}

TEST(StatusAuth, NothingVerifiesUnderAWrongConsoleKey) {
  test::BoxRig rig;
  const std::vector<proto::CanFrame> frames = statuses(rig, 400);
  StatusAuth a(test::wrong_key_store());
  const Fed r = feed(a, frames);
  EXPECT_TRUE(r.released.empty());
  EXPECT_FALSE(a.trusted());
  EXPECT_EQ(a.verified(), 0U);
  // Every page 1 failed at once; the page 0 frames are held (the oldest pushed out as failed).
  EXPECT_EQ(a.failed() + a.held(), frames.size());
  EXPECT_GE(a.failed(), static_cast<std::uint64_t>(r.page1));
}

TEST(StatusAuth, WithoutAConsoleKeyNothingVerifies) {
  KeyStore s = test_key_store();
  s.link(auth::Link::kConsole).present = false;
  StatusAuth a(s);
  EXPECT_FALSE(a.has_key());
  test::BoxRig rig;
  const Fed r = feed(a, statuses(rig, 100));
  EXPECT_TRUE(r.released.empty());
  EXPECT_EQ(a.verified(), 0U);
}

TEST(StatusAuth, AForgedPage1ClaimingAnotherSessionFailsAndTheTrustedOneStays) {
  test::BoxRig rig;
  std::vector<proto::CanFrame> frames = statuses(rig, 400);
  StatusAuth a(test_key_store());
  (void)feed(a, frames);
  ASSERT_TRUE(a.trusted());
  const std::uint64_t failed = a.failed();
  // A page 1 of the box rewritten for another Session, its CRC made good: the MAC cannot follow.
  proto::CanFrame forged;
  for (const proto::CanFrame& f : frames) {
    proto::StatusView v;
    (void)proto::decode_status(f, &v);
    if (v.page == 1) {
      forged = f;
    }
  }
  proto::StatusView v;
  ASSERT_EQ(proto::decode_status(forged, &v), proto::Integrity::kOk);
  v.session ^= 0x1U;
  proto::encode_status(v, forged.data[2], &forged);  // MAC bytes 0 now
  std::vector<StatusAuth::Frame> out;
  a.take(forged, v, &out);
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(a.failed(), failed + 1U);
  EXPECT_EQ(a.session(), rig.box.session());
  // The real frames that follow still verify.
  const Fed more = feed(a, statuses(rig, 200));
  EXPECT_EQ(a.failed(), failed + 1U);
  EXPECT_FALSE(more.released.empty());
}

TEST(StatusAuth, ARestartedBoxsNewSessionIsLearntFromItsFirstPage1) {
  test::BoxRig first;
  std::vector<proto::CanFrame> frames = statuses(first, 300);
  BoxConfig cfg = test::rig_config();
  cfg.session = 0x0123456789ABCDEFULL;
  test::BoxRig second(default_params(), cfg);
  const std::vector<proto::CanFrame> after = statuses(second, 300);
  frames.insert(frames.end(), after.begin(), after.end());
  StatusAuth a(test_key_store());
  const Fed r = feed(a, frames);
  EXPECT_EQ(a.failed(), 0U);
  EXPECT_EQ(a.session(), cfg.session);
  EXPECT_EQ(a.verified() + a.held(), frames.size());
  EXPECT_EQ(r.released.size(), a.verified());
}

TEST(StatusAuth, TheCycleHighWordIsFoundPast2To32) {
  BoxConfig cfg = test::rig_config();
  cfg.cycle_origin = 0xFFFFFF00U;  // the 32-bit cycle wraps after 256 cycles
  test::BoxRig rig(default_params(), cfg);
  (void)statuses(rig, 400);  // past the wrap: the box's cycle is 2^32 + 144
  const std::vector<proto::CanFrame> frames = statuses(rig, 400);
  StatusAuth a(test_key_store());
  const Fed r = feed(a, frames);
  EXPECT_EQ(a.failed(), 0U);
  EXPECT_GE(r.released.size(), 30U);
  // And a console that met the box before the wrap follows it across.
  test::BoxRig early(default_params(), cfg);
  StatusAuth b(test_key_store());
  (void)feed(b, statuses(early, 200));
  const Fed across = feed(b, statuses(early, 200));
  EXPECT_EQ(b.failed(), 0U);
  EXPECT_GE(across.released.size(), 15U);
}

}  // namespace
}  // namespace cutbox
