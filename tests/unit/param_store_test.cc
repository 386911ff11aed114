// Tests of the A/B parameter store (drivers/param_store.cc): slot choice,
// sequence numbers, refusals, the store file, and the power-cut proof: a flash
// interrupted anywhere leaves a store that boots the old image or the new one,
// never a mix, and never nothing when an image was valid before.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "cutbox/params_generated.h"
#include "param_store.h"
#include "sim/mem_block_device.h"

namespace cutbox {
namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes blank_store() { return Bytes(kStoreSize, kStoreErasedByte); }

// A valid image whose gains.K_x encodes `tag`, so images of different flashes differ.
Bytes image_with(double tag, std::uint32_t seq = 0) {
  Params p = default_params();
  p.gains.K_x = 1.0 + 0.01 * tag;  // stays inside [0, 5000] for every tag used here
  Bytes b(kParamImageMaxSize);
  b.resize(encode_param_image(p, seq, b.data(), b.size()));
  return b;
}

FlashResult flash(Bytes* store, const Bytes& image) {
  MemBlockDevice dev(*store);
  FlashResult r = flash_store(dev, image.data(), image.size());
  *store = dev.current();
  return r;
}

StoreView view_of(const Bytes& store) {
  MemBlockDevice dev(store);
  return read_store(dev);
}

Bytes slot_bytes(const Bytes& store, int slot) {
  const auto off = static_cast<std::ptrdiff_t>(store_slot_offset(slot));
  return Bytes(store.begin() + off, store.begin() + off + static_cast<std::ptrdiff_t>(kStoreSlotSize));
}

TEST(ParamStore, FreshStoreBootsNothing) {
  const StoreView v = view_of(blank_store());
  EXPECT_EQ(v.active, -1);
  EXPECT_EQ(v.verdict, sub::kParamImageMissing);
  EXPECT_TRUE(v.slots[0].erased);
  EXPECT_TRUE(v.slots[1].erased);
  EXPECT_NE(v.message.find("erased"), std::string::npos) << v.message;
}

TEST(ParamStore, FlashesAlternateSlotsWithRisingSequence) {
  Bytes store = blank_store();
  for (std::uint32_t n = 1; n <= 5; ++n) {
    const Bytes img = image_with(n);
    const FlashResult r = flash(&store, img);
    ASSERT_TRUE(r.ok) << r.message;
    const int expect_slot = (n % 2 == 1) ? 0 : 1;  // A, B, A, B, A
    EXPECT_EQ(r.slot, expect_slot);
    EXPECT_EQ(r.sequence, n);
    EXPECT_EQ(r.previous_slot, n == 1 ? -1 : 1 - expect_slot);
    const StoreView v = view_of(store);
    ASSERT_EQ(v.verdict, 0) << v.message;
    EXPECT_EQ(v.active, expect_slot);
    EXPECT_EQ(v.sequence, n);
    Bytes want = img;
    ASSERT_TRUE(restamp_param_image(want.data(), want.size(), n));
    EXPECT_EQ(v.image, want) << "boots exactly the flashed image, re-stamped";
    if (n > 1) {
      EXPECT_EQ(v.slots[static_cast<std::size_t>(1 - expect_slot)].verdict, 0) << "the previous image stays valid";
      EXPECT_EQ(v.slots[static_cast<std::size_t>(1 - expect_slot)].sequence, n - 1);
    }
  }
}

TEST(ParamStore, FlashNeverTouchesTheActiveSlot) {
  Bytes store = blank_store();
  ASSERT_TRUE(flash(&store, image_with(1)).ok);
  ASSERT_TRUE(flash(&store, image_with(2)).ok);  // active: B
  const Bytes active_before = slot_bytes(store, 1);
  MemBlockDevice dev(store);
  ASSERT_TRUE(flash_store(dev, image_with(3).data(), image_with(3).size()).ok);
  EXPECT_EQ(slot_bytes(dev.current(), 1), active_before);
  EXPECT_EQ(dev.syncs(), 3) << "phases 0, 1 and 2 each end with a sync";
}

TEST(ParamStore, ACutNeverResurrectsARottenNewerImageOfTheTargetSlot) {
  // Slot B held the newest image (sequence 2) until one bit of its second
  // sector rotted; slot A's sequence 1 boots. The next flash targets B and
  // writes, over the rotten byte, the byte the new image has there, which is
  // the old one's (only the header and K_x differ). A cut that keeps exactly
  // that sector must not make sequence 2 valid again: phase 0 invalidated B's
  // magic before any of its body changed.
  Bytes store = blank_store();
  ASSERT_TRUE(flash(&store, image_with(1)).ok);
  ASSERT_TRUE(flash(&store, image_with(2)).ok);
  const std::size_t rotten = kStoreSlotSize + kStoreSectorSize + 10;  // slot B, sector 1, a field after K_x
  ASSERT_LT(rotten - kStoreSlotSize, image_with(3).size());
  store[rotten] = static_cast<std::uint8_t>(store[rotten] ^ 0x10U);
  ASSERT_EQ(view_of(store).active, 0);
  ASSERT_EQ(view_of(store).sequence, 1u);
  const std::size_t sector = rotten / kStoreSectorSize;
  bool tried = false;
  for (int at_sync = 0; at_sync < 3; ++at_sync) {
    MemBlockDevice dev(store);
    dev.cut_at_sync(at_sync);
    (void)flash_store(dev, image_with(3).data(), image_with(3).size());
    const std::vector<std::size_t> pending = dev.pending_sectors();
    std::vector<bool> keep(pending.size(), false);
    bool has = false;
    for (std::size_t k = 0; k < pending.size(); ++k) {
      if (pending[k] == sector) {
        keep[k] = true;
        has = true;
      }
    }
    if (!has) {
      continue;
    }
    tried = true;
    const StoreView v = view_of(dev.after_cut(keep));
    EXPECT_EQ(v.active, 0) << "cut at sync " << at_sync << ": " << v.message;
    EXPECT_EQ(v.sequence, 1u) << "cut at sync " << at_sync << ": the rotten image came back";
  }
  EXPECT_TRUE(tried) << "no sync had the rotten sector pending";
}

TEST(ParamStore, FallsBackWhenTheNewestSlotIsCorrupt) {
  Bytes store = blank_store();
  ASSERT_TRUE(flash(&store, image_with(1)).ok);
  ASSERT_TRUE(flash(&store, image_with(2)).ok);  // B, sequence 2
  store[store_slot_offset(1) + 200] ^= 0x10;
  const StoreView v = view_of(store);
  ASSERT_EQ(v.verdict, 0);
  EXPECT_EQ(v.active, 0);
  EXPECT_EQ(v.sequence, 1u);
  EXPECT_EQ(v.slots[1].verdict, sub::kParamImageCrc);
  EXPECT_NE(v.message.find("CRC"), std::string::npos) << v.message;
  // The next flash replaces the corrupt slot, not the good one.
  const FlashResult r = flash(&store, image_with(3));
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.slot, 1);
  EXPECT_EQ(r.sequence, 2u);
}

TEST(ParamStore, NoValidSlotReportsTheMostInformativeReason) {
  Bytes store = blank_store();
  ASSERT_TRUE(flash(&store, image_with(1)).ok);
  ASSERT_TRUE(flash(&store, image_with(2)).ok);
  store[store_slot_offset(0) + 1] = 'x';   // A: bad magic
  store[store_slot_offset(1) + 300] ^= 1;  // B: CRC
  StoreView v = view_of(store);
  EXPECT_EQ(v.active, -1);
  EXPECT_EQ(v.verdict, sub::kParamImageCrc);
  store = blank_store();
  Bytes old = image_with(1, 1);
  old[4] = 0;  // format version 0, CRC left as it was: the version is checked first
  std::copy(old.begin(), old.end(), store.begin());
  v = view_of(store);
  EXPECT_EQ(v.verdict, sub::kParamImageVersion);
  EXPECT_NE(v.message.find("slot B: erased"), std::string::npos) << v.message;
}

TEST(ParamStore, EqualSequencesBootSlotA) {
  Bytes store = blank_store();
  const Bytes a = image_with(1, 9);
  const Bytes b = image_with(2, 9);
  std::copy(a.begin(), a.end(), store.begin());
  std::copy(b.begin(), b.end(), store.begin() + static_cast<std::ptrdiff_t>(kStoreSlotSize));
  EXPECT_EQ(view_of(store).active, 0);
}

TEST(ParamStore, RefusesInvalidImagesAndLeavesTheStoreAlone) {
  Bytes store = blank_store();
  ASSERT_TRUE(flash(&store, image_with(1)).ok);
  const Bytes before = store;

  Bytes corrupt = image_with(2);
  corrupt[50] ^= 4;
  FlashResult r = flash(&store, corrupt);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("CRC"), std::string::npos) << r.message;

  Params p = default_params();
  p.loop.period_us = 100;  // below its minimum of 250
  Bytes out_of_range(kParamImageMaxSize);
  out_of_range.resize(encode_param_image(p, 0, out_of_range.data(), out_of_range.size()));
  r = flash(&store, out_of_range);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("loop.period_us"), std::string::npos) << r.message;

  r = flash(&store, Bytes{});
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(store, before);
}

TEST(ParamStore, SequenceNeverWraps) {
  Bytes store = blank_store();
  const Bytes top = image_with(1, 0xFFFFFFFFu);
  std::copy(top.begin(), top.end(), store.begin());
  const Bytes before = store;
  const FlashResult r = flash(&store, image_with(2));
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("exhausted"), std::string::npos) << r.message;
  EXPECT_EQ(store, before);
  // One below the top still flashes, to the top.
  store = blank_store();
  const Bytes near = image_with(1, 0xFFFFFFFEu);
  std::copy(near.begin(), near.end(), store.begin());
  const FlashResult ok = flash(&store, image_with(2));
  ASSERT_TRUE(ok.ok) << ok.message;
  EXPECT_EQ(ok.sequence, 0xFFFFFFFFu);
  EXPECT_EQ(view_of(store).active, 1);
}

// ---------------------------------------------------------------- the store file

std::string temp_dir() {
  char tmpl[] = "/tmp/cutbox_store_test.XXXXXX";
  const char* d = ::mkdtemp(tmpl);
  EXPECT_NE(d, nullptr);
  return d == nullptr ? std::string("/tmp") : std::string(d);
}

Bytes read_all(const std::string& path) {
  Bytes b;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    return b;
  }
  int c = 0;
  while ((c = std::fgetc(f)) != EOF) {
    b.push_back(static_cast<std::uint8_t>(c));
  }
  std::fclose(f);
  return b;
}

TEST(ParamStoreFile, CreatedOnFirstFlashThenAlternates) {
  const std::string dir = temp_dir();
  const std::string path = dir + "/params.store";
  EXPECT_EQ(read_store_file(path).verdict, sub::kParamImageMissing);
  FlashResult r = flash_store_file(path, image_with(1));
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_EQ(read_all(path).size(), kStoreSize);
  r = flash_store_file(path, image_with(2));
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_EQ(r.slot, 1);
  const StoreView v = read_store_file(path);
  EXPECT_EQ(v.active, 1);
  EXPECT_EQ(v.sequence, 2u);
  Bytes want = image_with(2);
  restamp_param_image(want.data(), want.size(), 2);
  EXPECT_EQ(v.image, want);
  // No temporary file is left behind.
  EXPECT_EQ(::access((path + ".tmp." + std::to_string(::getpid())).c_str(), F_OK), -1);
  std::remove(path.c_str());
  ::rmdir(dir.c_str());
}

TEST(ParamStoreFile, RefusesAFileThatIsNotAStore) {
  const std::string dir = temp_dir();
  const std::string path = dir + "/notes.txt";
  std::FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fputs("someone's notes\n", f);
  std::fclose(f);
  const FlashResult r = flash_store_file(path, image_with(1));
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("not a parameter store"), std::string::npos) << r.message;
  EXPECT_EQ(read_all(path).size(), 16u) << "left untouched";
  EXPECT_EQ(read_store_file(path).verdict, sub::kParamStoreUnreadable);
  std::remove(path.c_str());
  ::rmdir(dir.c_str());
}

TEST(ParamStoreFile, InvalidImageCreatesNoStore) {
  const std::string dir = temp_dir();
  const std::string path = dir + "/params.store";
  Bytes bad = image_with(1);
  bad[40] ^= 1;
  EXPECT_FALSE(flash_store_file(path, bad).ok);
  EXPECT_EQ(::access(path.c_str(), F_OK), -1);
  EXPECT_FALSE(flash_store_file(dir + "/no/such/dir/params.store", image_with(1)).ok);
  ::rmdir(dir.c_str());
}

// ---------------------------------------------------------------- power cuts

// A store before the interrupted flash, and what that flash must produce.
struct Scenario {
  std::string name;
  Bytes store;
  StoreView before;
  Bytes image;                  // the image being flashed (sequence 0)
  Bytes new_image;              // what the store boots once the flash completed
  std::size_t write_bytes = 0;  // bytes the uninterrupted flash writes
};

Scenario make_scenario(std::string name, Bytes store, const Bytes& image) {
  Scenario s;
  s.name = std::move(name);
  s.store = std::move(store);
  s.before = view_of(s.store);
  s.image = image;
  MemBlockDevice dev(s.store);
  const FlashResult r = flash_store(dev, image.data(), image.size());
  EXPECT_TRUE(r.ok) << s.name << ": " << r.message;
  s.new_image = view_of(dev.current()).image;
  s.write_bytes = dev.bytes_written();
  return s;
}

std::vector<Scenario> scenarios() {
  std::vector<Scenario> out;
  out.push_back(make_scenario("empty store", blank_store(), image_with(10)));
  Bytes a1 = blank_store();
  EXPECT_TRUE(flash(&a1, image_with(1)).ok);
  out.push_back(make_scenario("A valid, B erased", a1, image_with(11)));
  Bytes b2 = a1;
  EXPECT_TRUE(flash(&b2, image_with(2)).ok);
  out.push_back(make_scenario("B newest, A older valid", b2, image_with(12)));
  Bytes a3 = b2;
  EXPECT_TRUE(flash(&a3, image_with(3)).ok);
  out.push_back(make_scenario("A newest, B older valid", a3, image_with(13)));
  Bytes garbage = a1;
  std::mt19937 rng(4);
  for (std::size_t i = 0; i < kStoreSlotSize; ++i) {
    garbage[kStoreSlotSize + i] = static_cast<std::uint8_t>(rng());
  }
  out.push_back(make_scenario("A valid, B garbage", garbage, image_with(14)));
  Bytes half = b2;  // B newest holds a valid image, A a half-written one
  std::fill(half.begin() + 100, half.begin() + 300, std::uint8_t{0});
  out.push_back(make_scenario("B valid, A torn", half, image_with(15)));
  return out;
}

enum class Outcome { kOld, kNew, kNone };

// Boots `after` and checks it against the scenario; adds a failure (with `what`)
// when it boots anything but the old or the new image.
Outcome check_boot(const Scenario& s, const Bytes& after, const std::string& what) {
  const StoreView v = view_of(after);
  if (v.active < 0) {
    EXPECT_LT(s.before.active, 0) << s.name << ", " << what
                                  << ": nothing boots though an image was valid: " << v.message;
    return Outcome::kNone;
  }
  // Decode as the box does; equal bytes imply equal values, but check the values too.
  Params got = default_params();
  EXPECT_EQ(decode_param_image(v.image.data(), v.image.size(), &got, nullptr), 0);
  if (v.image == s.new_image) {
    return Outcome::kNew;
  }
  if (s.before.active >= 0 && v.image == s.before.image && v.sequence == s.before.sequence) {
    return Outcome::kOld;
  }
  ADD_FAILURE() << s.name << ", " << what << ": boots neither the old nor the new image: " << v.message << " (K_x "
                << got.gains.K_x << ")";
  return Outcome::kNone;
}

// After any cut, flashing again must work and boot the newest image.
void check_recovers(const Scenario& s, const Bytes& after, const std::string& what) {
  MemBlockDevice dev(after);
  const FlashResult r = flash_store(dev, s.image.data(), s.image.size());
  ASSERT_TRUE(r.ok) << s.name << ", " << what << ": re-flash after the cut failed: " << r.message;
  const StoreView v = view_of(dev.current());
  EXPECT_EQ(v.active, r.slot);
  EXPECT_EQ(v.sequence, r.sequence);
}

TEST(ParamStorePowerCut, TruncationAtEveryByteOffsetOfTheWrite) {
  std::size_t cases = 0;
  for (const Scenario& s : scenarios()) {
    // The 4 erased magic bytes of phase 0, 4096 bytes of phase 1, the 4 magic bytes of phase 2.
    EXPECT_EQ(s.write_bytes, 4 + kStoreSlotSize + 4) << s.name;
    std::size_t n_old = 0;
    std::size_t n_new = 0;
    for (std::size_t k = 0; k <= s.write_bytes; ++k) {
      MemBlockDevice dev(s.store);
      dev.cut_after_bytes(k);
      const FlashResult r = flash_store(dev, s.image.data(), s.image.size());
      EXPECT_EQ(r.ok, k == s.write_bytes) << s.name << ", cut after " << k << " bytes";
      const std::string what = "cut after " + std::to_string(k) + " bytes";
      const Outcome o = check_boot(s, dev.current(), what);
      n_old += o == Outcome::kOld ? 1 : 0;
      n_new += o == Outcome::kNew ? 1 : 0;
      // The new image must not be eligible before its last byte (the magic) is written.
      if (k < s.write_bytes) {
        EXPECT_NE(o, Outcome::kNew) << s.name << ", " << what;
      }
      check_recovers(s, dev.current(), what);
      ++cases;
    }
    EXPECT_EQ(n_new, 1u) << s.name << ": only the complete write gives the new image";
    if (s.before.active >= 0) {
      EXPECT_EQ(n_old, s.write_bytes) << s.name;
    }
  }
  RecordProperty("truncation_cases", static_cast<int>(cases));
  std::printf("power cut, truncation: %zu cases (every byte offset of the %zu-byte write, %zu store states)\n", cases,
              4 + kStoreSlotSize + 4, scenarios().size());
}

TEST(ParamStorePowerCut, EverySubsetOfUnsyncedSectorsPersisting) {
  std::size_t cases = 0;
  for (const Scenario& s : scenarios()) {
    for (int at_sync = 0; at_sync < 3; ++at_sync) {
      MemBlockDevice dev(s.store);
      dev.cut_at_sync(at_sync);
      EXPECT_FALSE(flash_store(dev, s.image.data(), s.image.size()).ok);
      const std::size_t pending = dev.pending_sectors().size();
      EXPECT_EQ(pending, at_sync == 1 ? kStoreSlotSize / kStoreSectorSize : 1u) << s.name;
      for (std::uint32_t mask = 0; mask < (1u << pending); ++mask) {
        std::vector<bool> keep(pending);
        for (std::size_t k = 0; k < pending; ++k) {
          keep[k] = ((mask >> k) & 1u) != 0u;
        }
        const std::string what =
            "cut at sync " + std::to_string(at_sync) + ", sectors kept mask " + std::to_string(mask);
        const Bytes after = dev.after_cut(keep);
        const Outcome o = check_boot(s, after, what);
        // Phases 0 and 1 never make the image eligible; phase 2's sector does.
        EXPECT_EQ(o == Outcome::kNew, at_sync == 2 && mask == 1u) << s.name << ", " << what;
        check_recovers(s, after, what);
        ++cases;
      }
    }
  }
  RecordProperty("sector_subset_cases", static_cast<int>(cases));
  std::printf("power cut, sector subsets: %zu cases (all 2^1 + 2^8 + 2^1 subsets, per store state)\n", cases);
}

// A store state drawn at random: a few flashes, maybe garbage in a slot.
Bytes random_store(std::mt19937& rng, int trial) {
  Bytes store = blank_store();
  const int flashes = static_cast<int>(rng() % 5);
  for (int f = 0; f < flashes; ++f) {
    EXPECT_TRUE(flash(&store, image_with(1000.0 + trial * 10 + f)).ok);
  }
  switch (rng() % 4) {
    case 0: {  // garbage somewhere in one slot
      const std::size_t slot = rng() % 2;
      const std::size_t begin = slot * kStoreSlotSize + rng() % kStoreSlotSize;
      const std::size_t len = 1 + rng() % 600;
      for (std::size_t i = begin; i < begin + len && i < (slot + 1) * kStoreSlotSize; ++i) {
        store[i] = static_cast<std::uint8_t>(rng());
      }
      break;
    }
    case 1: {  // one flipped bit
      const std::size_t i = rng() % kStoreSize;
      store[i] = static_cast<std::uint8_t>(store[i] ^ (1u << (rng() % 8)));
      break;
    }
    default:
      break;
  }
  return store;
}

TEST(ParamStorePowerCut, SeededSampleOfCutsSubsetsAndTornSectors) {
  constexpr int kTrials = 20000;
  std::mt19937 rng(0xC0B0u);  // fixed seed: reproducible; the trial number is in every message
  std::size_t cases = 0;
  std::size_t outcomes[3] = {0, 0, 0};
  // A pool of random store states, each with its own image to flash; every trial
  // draws one and cuts its flash at random.
  constexpr int kStates = 500;
  std::vector<Scenario> pool;
  pool.reserve(kStates);
  for (int k = 0; k < kStates; ++k) {
    pool.push_back(make_scenario("state " + std::to_string(k), random_store(rng, k), image_with(50000.0 + k)));
  }
  for (int t = 0; t < kTrials; ++t) {
    const Scenario& s = pool[rng() % pool.size()];
    MemBlockDevice dev(s.store);
    std::string what = "trial " + std::to_string(t) + ", ";
    if (rng() % 2 == 0) {
      const std::size_t k = rng() % (s.write_bytes + 1);
      dev.cut_after_bytes(k);
      what += "cut after " + std::to_string(k) + " bytes";
    } else {
      const int at_sync = static_cast<int>(rng() % 3);  // phase 0, 1 or 2
      dev.cut_at_sync(at_sync);
      what += "cut at sync " + std::to_string(at_sync);
    }
    (void)flash_store(dev, s.image.data(), s.image.size());
    const std::size_t pending = dev.pending_sectors().size();
    std::vector<bool> keep(pending);
    const std::size_t density = rng() % 101;  // percent of sectors kept, varies per trial
    for (std::size_t k = 0; k < pending; ++k) {
      keep[k] = rng() % 100 < density;
    }
    std::size_t torn = SIZE_MAX;
    std::size_t torn_bytes = 0;
    if (pending > 0 && rng() % 2 == 0) {
      torn = rng() % pending;
      torn_bytes = rng() % kStoreSectorSize;
      keep[torn] = true;
      what += ", sector " + std::to_string(dev.pending_sectors()[torn]) + " torn after " + std::to_string(torn_bytes) +
              " bytes";
    }
    const Bytes after = dev.powered() ? dev.current() : dev.after_cut(keep, torn, torn_bytes);
    const Outcome o = check_boot(s, after, what);
    ++outcomes[static_cast<int>(o)];
    if (t % 10 == 0) {
      check_recovers(s, after, what);
    }
    ++cases;
  }
  EXPECT_GT(outcomes[static_cast<int>(Outcome::kOld)], 0u);
  EXPECT_GT(outcomes[static_cast<int>(Outcome::kNew)], 0u);
  RecordProperty("seeded_sample_cases", static_cast<int>(cases));
  std::printf(
      "power cut, seeded sample: %zu cases over %d random store states (old %zu, new %zu, "
      "none-before-and-after %zu)\n",
      cases, kStates, outcomes[0], outcomes[1], outcomes[2]);
}

}  // namespace
}  // namespace cutbox
