// The A/B parameter store: where flashed parameter images live and where the box
// reads its parameters once, at boot (docs/param_image.md). Host/OS
// side: allocates, uses files; never called from the control loop.
//
// Store layout (one file or partition of kStoreSize bytes, erased = 0xFF):
//   slot A  bytes [0, 4096)      one image at the slot's start, 0xFF after it
//   slot B  bytes [4096, 8192)
// Each slot is 8 sectors of 512 bytes; an image (param_image_size(), 918 bytes
// for the 88 fields and three profile slots of this writing) must fit a slot:
// 4096 leaves room for the schema to grow fourfold.
//
// Flash (flash_store): the image must decode and validate(). Read both slots;
// the active slot is the valid one with the highest sequence number; the target
// is the other one (slot A when none is valid). The image is re-stamped with
// sequence = highest valid + 1 (1 when none; refused when the highest is
// 0xFFFFFFFF: no wrap, see docs) and written in three phases:
//   0. the target slot's 4 magic bytes erased (0xFF); sync (no older image of
//      that slot can become valid again, whatever of phase 1 persists);
//   1. the whole target slot: the image with its 4 magic bytes left erased,
//      then 0xFF padding; sync;
//   2. the 4 magic bytes; sync.
// Only after phase 2 can the image be valid (the magic is checked first, the CRC
// covers the magic too), so the new image becomes eligible only once all its
// bytes are durable; until then the active slot, never written, still boots.
// Then the store is read back and must yield the new image.
//
// Boot (read_store): the valid slot with the highest sequence; ties (never made
// by flash_store) go to slot A. When no slot is valid, the verdict is the reason
// of the slot that got furthest through decode_param_image()'s checks.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "cutbox/param_image.h"  // describe_param_subcode()
#include "cutbox/params_generated.h"

namespace cutbox {

inline constexpr std::size_t kStoreSectorSize = 512;
inline constexpr std::size_t kStoreSlotSize = 4096;
inline constexpr std::size_t kStoreSlotCount = 2;
inline constexpr std::size_t kStoreSize = kStoreSlotSize * kStoreSlotCount;
inline constexpr std::uint8_t kStoreErasedByte = 0xFF;

/// Byte offset of slot 0 (A) or 1 (B).
constexpr std::uint64_t store_slot_offset(int slot) noexcept {
  return static_cast<std::uint64_t>(slot) * kStoreSlotSize;
}

/// "A" or "B" (or "-" for no slot).
const char* store_slot_name(int slot) noexcept;

/// An image file (cutbox-param compile), read once: false with "<path>: <why>"
/// when it cannot be opened or read, or is longer than a store slot (then it is
/// not an image, and nothing past the slot is read). A short or corrupt image
/// is returned as it is: decode_param_image() says what is wrong with it.
bool read_image_file(const std::string& path, std::vector<std::uint8_t>* out, std::string* error);

/// The storage a store sits on. Every call returns false on failure and then
/// error() says why. Reads past the end of the device give erased bytes.
class BlockDevice {
 public:
  BlockDevice() = default;
  BlockDevice(const BlockDevice&) = delete;
  BlockDevice& operator=(const BlockDevice&) = delete;
  virtual ~BlockDevice() = default;

  virtual bool read(std::uint64_t offset, std::uint8_t* out, std::size_t len) = 0;
  /// Written bytes may stay volatile (lost, or kept in any subset of sectors, on
  /// a power cut) until sync() returns true.
  virtual bool write(std::uint64_t offset, const std::uint8_t* data, std::size_t len) = 0;
  virtual bool sync() = 0;
  virtual std::string error() const = 0;
};

/// A store file. open() refuses a file whose size is not kStoreSize (it is not a
/// store: flashing it would destroy someone's file).
class FileBlockDevice final : public BlockDevice {
 public:
  ~FileBlockDevice() override;

  /// Opens an existing store. On failure returns null and sets *error (and
  /// *missing when the file does not exist).
  static std::unique_ptr<FileBlockDevice> open(const std::string& path, bool writable, std::string* error,
                                               bool* missing = nullptr);

  /// Creates a blank store (kStoreSize erased bytes) atomically: a temporary file
  /// in the same directory, written and fsync'ed, renamed over `path`, then the
  /// directory fsync'ed. Fails when `path` exists.
  static bool create(const std::string& path, std::string* error);

  bool read(std::uint64_t offset, std::uint8_t* out, std::size_t len) override;
  bool write(std::uint64_t offset, const std::uint8_t* data, std::size_t len) override;
  bool sync() override;
  std::string error() const override { return error_; }

 private:
  FileBlockDevice(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  bool fail(const char* what, int err);

  int fd_ = -1;
  std::string path_;
  std::string error_;
};

/// One slot as read.
struct SlotView {
  std::uint16_t verdict = 0;   ///< 0 valid, else a PARAM_INVALID loader sub-code
  bool erased = false;         ///< every byte of the slot is 0xFF
  std::uint32_t sequence = 0;  ///< when valid
  std::string reason;          ///< "valid", "erased", or what is wrong
};

/// The store as the box would see it at boot.
struct StoreView {
  std::array<SlotView, kStoreSlotCount> slots{};
  int active = -1;                  ///< slot that boots (0 A, 1 B), -1 none
  std::uint32_t sequence = 0;       ///< of the active slot
  std::uint16_t verdict = 0;        ///< 0 when a slot boots, else why none does
  std::vector<std::uint8_t> image;  ///< the active slot's image, exactly its bytes
  std::string message;              ///< one line, e.g. "slot B, sequence 7 (slot A: sequence 6, valid)"
};

/// Reads both slots of a store on `dev`.
StoreView read_store(BlockDevice& dev);

struct FlashResult {
  bool ok = false;
  int slot = -1;               ///< slot written
  std::uint32_t sequence = 0;  ///< sequence stamped into it
  int previous_slot = -1;      ///< the slot that booted before (-1 none)
  std::uint32_t previous_sequence = 0;
  std::string message;  ///< what was done, or why not
};

/// Flashes `image` (exactly one image) into the store on `dev` as described at the
/// top of this file. Refuses an image that does not decode or validate().
FlashResult flash_store(BlockDevice& dev, const std::uint8_t* image, std::size_t len);

/// flash_store() on the store file at `path`, created blank first when missing.
FlashResult flash_store_file(const std::string& path, const std::vector<std::uint8_t>& image);

/// read_store() of the store file at `path`. A missing file gives verdict
/// kParamImageMissing, an unopenable or wrong-sized one kParamStoreUnreadable.
StoreView read_store_file(const std::string& path);

/// What the daemon constructs its Core from: Core core(bp.params, bp.load_error).
struct BootParams {
  Params params = default_params();  ///< the booted image's values (defaults when none)
  std::uint16_t load_error = 0;      ///< 0 loaded, else a PARAM_INVALID loader sub-code
  int slot = -1;                     ///< slot booted, -1 none
  std::uint32_t sequence = 0;
  std::string message;  ///< one line for the log
};

/// Reads the store at `store_path` once (no retries, no writes) and decodes the
/// image that boots. Ranges and rules are not checked here: Core does at BOOT.
BootParams load_boot_params(const std::string& store_path);

}  // namespace cutbox
