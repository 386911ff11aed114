#include "sim/mem_block_device.h"

#include <algorithm>
#include <cstring>
#include <utility>

namespace cutbox {

MemBlockDevice::MemBlockDevice(std::vector<std::uint8_t> content) : durable_(std::move(content)), current_(durable_) {}

void MemBlockDevice::cut_after_bytes(std::size_t bytes) noexcept { budget_ = bytes; }

void MemBlockDevice::cut_at_sync(int n) noexcept { sync_cut_ = syncs_ + n; }

bool MemBlockDevice::read(std::uint64_t offset, std::uint8_t* out, std::size_t len) {
  if (dead_) {
    error_ = "power lost";
    return false;
  }
  std::fill(out, out + len, kStoreErasedByte);
  if (offset < current_.size()) {
    const auto off = static_cast<std::size_t>(offset);
    const std::size_t n = std::min(len, current_.size() - off);
    std::memcpy(out, current_.data() + off, n);
  }
  return true;
}

bool MemBlockDevice::write(std::uint64_t offset, const std::uint8_t* data, std::size_t len) {
  if (dead_) {
    error_ = "power lost";
    return false;
  }
  if (offset > current_.size() || len > current_.size() - offset) {
    error_ = "write past the end of the device";
    return false;
  }
  const std::size_t n = std::min(len, budget_);
  const auto off = static_cast<std::size_t>(offset);
  if (n > 0) {
    std::memcpy(current_.data() + off, data, n);
    for (std::size_t sector = off / kStoreSectorSize; sector <= (off + n - 1) / kStoreSectorSize; ++sector) {
      if (std::find(pending_.begin(), pending_.end(), sector) == pending_.end()) {
        pending_.push_back(sector);
      }
    }
  }
  budget_ -= n;
  bytes_written_ += n;
  if (n < len) {
    dead_ = true;
    error_ = "power lost during a write";
    return false;
  }
  return true;
}

bool MemBlockDevice::sync() {
  if (dead_ || syncs_ == sync_cut_) {
    dead_ = true;
    error_ = "power lost before the sync completed";
    return false;
  }
  durable_ = current_;
  pending_.clear();
  ++syncs_;
  return true;
}

std::vector<std::uint8_t> MemBlockDevice::after_cut(const std::vector<bool>& keep, std::size_t torn_index,
                                                    std::size_t torn_bytes) const {
  std::vector<std::uint8_t> out = durable_;
  for (std::size_t k = 0; k < pending_.size() && k < keep.size(); ++k) {
    if (!keep[k]) {
      continue;
    }
    const std::size_t begin = pending_[k] * kStoreSectorSize;
    std::size_t end = std::min(begin + kStoreSectorSize, out.size());
    if (k == torn_index && torn_bytes < kStoreSectorSize) {
      end = std::min(end, begin + torn_bytes);
    }
    std::copy(current_.begin() + static_cast<std::ptrdiff_t>(begin),
              current_.begin() + static_cast<std::ptrdiff_t>(end), out.begin() + static_cast<std::ptrdiff_t>(begin));
  }
  return out;
}

}  // namespace cutbox
