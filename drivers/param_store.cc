#include "param_store.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <utility>

#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "file_bytes.h"

namespace cutbox {
namespace {

std::string dir_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  if (slash == std::string::npos) {
    return ".";
  }
  return slash == 0 ? "/" : path.substr(0, slash);
}

// How far an image got through decode_param_image()'s checks, for choosing which
// slot's reason to report when none boots: further means more informative.
int progress(const SlotView& s) {
  if (s.verdict == 0) {
    return 100;
  }
  if (s.erased) {
    return 0;
  }
  switch (s.verdict) {
    case sub::kParamImageMagic:
      return 1;
    case sub::kParamImageVersion:
      return 2;
    case sub::kParamImageLength:
      return 3;
    case sub::kParamImageCrc:
      return 4;
    case sub::kParamImageSchema:
      return 5;
    case sub::kParamImageBadBool:
      return 6;
    default:
      return 1;
  }
}

SlotView inspect_slot(const std::vector<std::uint8_t>& slot, std::vector<std::uint8_t>* image) {
  SlotView v;
  static const std::vector<std::uint8_t> kErased(kStoreSlotSize, kStoreErasedByte);
  v.erased = slot.size() == kErased.size() && std::memcmp(slot.data(), kErased.data(), slot.size()) == 0;
  if (v.erased) {
    v.verdict = sub::kParamImageMissing;
    v.reason = "erased";
    return v;
  }
  std::size_t len = param_image_claimed_size(slot.data(), slot.size());
  if (len == 0 || len > slot.size()) {
    len = slot.size();  // decode then names the magic, version or length problem
  }
  v.verdict = decode_param_image(slot.data(), len, nullptr, &v.sequence);
  if (v.verdict == 0) {
    v.reason = "sequence " + std::to_string(v.sequence) + ", valid";
    image->assign(slot.begin(), slot.begin() + static_cast<std::ptrdiff_t>(len));
  } else {
    v.sequence = 0;
    v.reason = describe_param_subcode(v.verdict).c_str();
  }
  return v;
}

}  // namespace

bool read_image_file(const std::string& path, std::vector<std::uint8_t>* out, std::string* error) {
  if (!read_file_bytes(path, kStoreSlotSize, out, error)) {
    *error = path + ": " + *error;
    return false;
  }
  if (out->size() > kStoreSlotSize) {
    out->clear();
    *error = path + ": longer than a store slot (" + std::to_string(kStoreSlotSize) + " bytes): not a parameter image";
    return false;
  }
  return true;
}

const char* store_slot_name(int slot) noexcept {
  switch (slot) {
    case 0:
      return "A";
    case 1:
      return "B";
    default:
      return "-";
  }
}

// ---------------------------------------------------------------- FileBlockDevice

FileBlockDevice::~FileBlockDevice() {
  if (fd_ >= 0) {
    ::close(fd_);
  }
}

bool FileBlockDevice::fail(const char* what, int err) {
  error_ = path_ + ": " + what + ": " + std::strerror(err);
  return false;
}

std::unique_ptr<FileBlockDevice> FileBlockDevice::open(const std::string& path, bool writable, std::string* error,
                                                       bool* missing) {
  if (missing != nullptr) {
    *missing = false;
  }
  const int fd = ::open(path.c_str(), (writable ? O_RDWR : O_RDONLY) | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (missing != nullptr) {
      *missing = (err == ENOENT);
    }
    *error = path + ": cannot open parameter store: " + std::strerror(err);
    return nullptr;
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    *error = path + ": cannot stat parameter store: " + std::strerror(err);
    return nullptr;
  }
  if (!S_ISREG(st.st_mode) && !S_ISBLK(st.st_mode)) {
    ::close(fd);
    *error = path + ": not a parameter store (not a regular file or block device)";
    return nullptr;
  }
  if (S_ISREG(st.st_mode) && static_cast<std::uint64_t>(st.st_size) != kStoreSize) {
    ::close(fd);
    *error = path + ": not a parameter store: " + std::to_string(st.st_size) + " bytes, expected " +
             std::to_string(kStoreSize);
    return nullptr;
  }
  return std::unique_ptr<FileBlockDevice>(new FileBlockDevice(fd, path));
}

bool FileBlockDevice::create(const std::string& path, std::string* error) {
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0) {
    *error = path + ": exists already";
    return false;
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const auto fail_with = [&](const char* what, int err) {
    *error = tmp + ": " + what + ": " + std::strerror(err);
    return false;
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    return fail_with("cannot create parameter store", errno);
  }
  const std::vector<std::uint8_t> blank(kStoreSize, kStoreErasedByte);
  std::size_t done = 0;
  while (done < blank.size()) {
    const ssize_t n = ::write(fd, blank.data() + done, blank.size() - done);
    if (n < 0 && errno == EINTR) {
      continue;
    }
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      ::unlink(tmp.c_str());
      return fail_with("cannot write parameter store", err);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    return fail_with("cannot sync parameter store", err);
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    *error = path + ": cannot create parameter store: " + std::strerror(err);
    return false;
  }
  // The new directory entry must be durable too, or a power cut could lose the file.
  const std::string dir = dir_of(path);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0 || ::fsync(dfd) != 0) {
    const int err = errno;
    if (dfd >= 0) {
      ::close(dfd);
    }
    *error = dir + ": cannot sync directory: " + std::strerror(err);
    return false;
  }
  ::close(dfd);
  return true;
}

bool FileBlockDevice::read(std::uint64_t offset, std::uint8_t* out, std::size_t len) {
  std::size_t done = 0;
  while (done < len) {
    const ssize_t n = ::pread(fd_, out + done, len - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) {
      continue;
    }
    if (n < 0) {
      return fail("cannot read", errno);
    }
    if (n == 0) {
      std::fill(out + done, out + len, kStoreErasedByte);  // past the end: erased
      return true;
    }
    done += static_cast<std::size_t>(n);
  }
  return true;
}

bool FileBlockDevice::write(std::uint64_t offset, const std::uint8_t* data, std::size_t len) {
  std::size_t done = 0;
  while (done < len) {
    const ssize_t n = ::pwrite(fd_, data + done, len - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) {
      continue;
    }
    if (n <= 0) {
      return fail("cannot write", n < 0 ? errno : EIO);
    }
    done += static_cast<std::size_t>(n);
  }
  return true;
}

bool FileBlockDevice::sync() {
  if (::fsync(fd_) != 0) {
    return fail("cannot sync", errno);
  }
  return true;
}

// ---------------------------------------------------------------- store

StoreView read_store(BlockDevice& dev) {
  StoreView view;
  std::array<std::vector<std::uint8_t>, kStoreSlotCount> images;
  for (std::size_t s = 0; s < kStoreSlotCount; ++s) {
    std::vector<std::uint8_t> slot(kStoreSlotSize);
    if (!dev.read(store_slot_offset(static_cast<int>(s)), slot.data(), slot.size())) {
      view.verdict = sub::kParamStoreUnreadable;
      view.message = dev.error();
      return view;
    }
    view.slots[s] = inspect_slot(slot, &images[s]);
  }
  int best = -1;
  for (std::size_t s = 0; s < kStoreSlotCount; ++s) {
    const SlotView& v = view.slots[s];
    if (v.verdict == 0 && (best < 0 || v.sequence > view.slots[static_cast<std::size_t>(best)].sequence)) {
      best = static_cast<int>(s);
    }
  }
  if (best >= 0) {
    const auto b = static_cast<std::size_t>(best);
    const std::size_t other = 1 - b;
    view.active = best;
    view.sequence = view.slots[b].sequence;
    view.verdict = 0;
    view.image = std::move(images[b]);
    view.message = std::string("slot ") + store_slot_name(best) + ", sequence " + std::to_string(view.sequence) +
                   " (slot " + store_slot_name(static_cast<int>(other)) + ": " + view.slots[other].reason + ")";
    return view;
  }
  // None boots: report the slot that got furthest (slot A on a tie).
  const std::size_t pick = progress(view.slots[1]) > progress(view.slots[0]) ? 1 : 0;
  view.verdict = view.slots[pick].verdict;
  view.message =
      std::string("no valid image (slot A: ") + view.slots[0].reason + "; slot B: " + view.slots[1].reason + ")";
  return view;
}

namespace {

// Why an image may not be flashed at all (it does not decode, fails validation
// or does not fit a slot); empty when it may. The same text for a store file
// that does not exist yet and one that does.
std::string flash_refusal(const std::uint8_t* image, std::size_t len) {
  Params p = default_params();
  const std::uint16_t code = decode_param_image(image, len, &p, nullptr);
  if (code != 0) {
    return std::string("refused: ") + describe_param_subcode(code).c_str();
  }
  const ParamErrors errors = validate(p);
  if (errors.count != 0) {
    return std::string("refused: image fails validation (") +
           describe_param_subcode(param_error_subcode(errors)).c_str() +
           (errors.count > 1 ? ", and " + std::to_string(errors.count - 1) + " more" : std::string()) + ")";
  }
  if (len > kStoreSlotSize) {
    return "refused: image of " + std::to_string(len) + " bytes does not fit a slot of " +
           std::to_string(kStoreSlotSize);
  }
  return {};
}

}  // namespace

FlashResult flash_store(BlockDevice& dev, const std::uint8_t* image, std::size_t len) {
  FlashResult r;
  r.message = flash_refusal(image, len);
  if (!r.message.empty()) {
    return r;
  }
  const StoreView before = read_store(dev);
  if (before.verdict == sub::kParamStoreUnreadable) {
    r.message = before.message;
    return r;
  }
  r.previous_slot = before.active;
  r.previous_sequence = before.sequence;
  if (before.active >= 0 && before.sequence == UINT32_MAX) {
    r.message = "refused: the store's sequence number is exhausted (slot " +
                std::string(store_slot_name(before.active)) +
                " holds sequence 4294967295); erase the store to start again at 1";
    return r;
  }
  const int target = before.active < 0 ? 0 : 1 - before.active;
  const std::uint32_t sequence = before.active < 0 ? 1u : before.sequence + 1u;

  std::vector<std::uint8_t> slot(kStoreSlotSize, kStoreErasedByte);
  std::copy(image, image + len, slot.begin());
  restamp_param_image(slot.data(), len, sequence);
  std::array<std::uint8_t, 4> magic{};
  std::copy(slot.begin(), slot.begin() + 4, magic.begin());
  std::fill(slot.begin(), slot.begin() + 4, kStoreErasedByte);  // not eligible until phase 2

  // Phase 0 takes the target slot out of the running before its body changes:
  // a cut in phase 1 must never leave an older image of that slot readable
  // again (a slot whose newer image had rotted could otherwise be "repaired" by
  // the new image's identical bytes landing over the rotten ones).
  const std::uint64_t off = store_slot_offset(target);
  const std::array<std::uint8_t, 4> erased{kStoreErasedByte, kStoreErasedByte, kStoreErasedByte, kStoreErasedByte};
  if (!dev.write(off, erased.data(), erased.size()) || !dev.sync() || !dev.write(off, slot.data(), slot.size()) ||
      !dev.sync() || !dev.write(off, magic.data(), magic.size()) || !dev.sync()) {
    r.message = "flash of slot " + std::string(store_slot_name(target)) + " failed: " + dev.error();
    return r;
  }
  std::copy(magic.begin(), magic.end(), slot.begin());
  const StoreView after = read_store(dev);
  if (after.active != target || after.sequence != sequence ||
      !std::equal(after.image.begin(), after.image.end(), slot.begin(),
                  slot.begin() + static_cast<std::ptrdiff_t>(len)) ||
      after.image.size() != len) {
    r.message = "flash of slot " + std::string(store_slot_name(target)) + " failed: read-back gives " + after.message;
    return r;
  }
  r.ok = true;
  r.slot = target;
  r.sequence = sequence;
  r.message = std::string("slot ") + store_slot_name(target) + ", sequence " + std::to_string(sequence) +
              (before.active >= 0 ? std::string(" (previous: slot ") + store_slot_name(before.active) + ", sequence " +
                                        std::to_string(before.sequence) + ")"
                                  : std::string(" (the store held no valid image)"));
  return r;
}

FlashResult flash_store_file(const std::string& path, const std::vector<std::uint8_t>& image) {
  FlashResult r;
  std::string error;
  bool missing = false;
  std::unique_ptr<FileBlockDevice> dev = FileBlockDevice::open(path, true, &error, &missing);
  if (dev == nullptr && missing) {
    // Check the image before creating anything.
    r.message = flash_refusal(image.data(), image.size());
    if (!r.message.empty()) {
      return r;
    }
    if (!FileBlockDevice::create(path, &error)) {
      r.message = error;
      return r;
    }
    dev = FileBlockDevice::open(path, true, &error);
  }
  if (dev == nullptr) {
    r.message = error;
    return r;
  }
  return flash_store(*dev, image.data(), image.size());
}

StoreView read_store_file(const std::string& path) {
  std::string error;
  bool missing = false;
  std::unique_ptr<FileBlockDevice> dev = FileBlockDevice::open(path, false, &error, &missing);
  if (dev == nullptr) {
    StoreView v;
    v.verdict = missing ? sub::kParamImageMissing : sub::kParamStoreUnreadable;
    v.message = missing ? path + ": no parameter store (nothing flashed)" : error;
    return v;
  }
  return read_store(*dev);
}

BootParams load_boot_params(const std::string& store_path) {
  BootParams bp;
  const StoreView view = read_store_file(store_path);
  if (view.verdict != 0) {
    bp.load_error = view.verdict;
    bp.message = "parameters: " + store_path + ": " + view.message + " -> PARAM_INVALID " + hex4(view.verdict) + " (" +
                 describe_param_subcode(view.verdict).c_str() + ")";
    return bp;
  }
  Params p = default_params();
  const std::uint16_t code = decode_param_image(view.image.data(), view.image.size(), &p, &bp.sequence);
  if (code != 0) {
    bp.load_error = code;  // unreachable: read_store decoded the same bytes
    bp.message = "parameters: " + store_path + ": " + describe_param_subcode(code).c_str();
    return bp;
  }
  bp.params = p;
  bp.slot = view.active;
  bp.message = "parameters: " + store_path + ": " + view.message;
  return bp;
}

}  // namespace cutbox
