// A simulated flash for the parameter store (drivers/param_store.h's BlockDevice)
// that loses power where it is told to. Host side: allocates.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "param_store.h"

namespace cutbox {

/// In-memory device with power-cut injection, for the power-cut tests and the fault
/// matrix's store rows (a simulated flash, like the simulated devices beside it). It keeps
/// the durable content (as of the last successful sync) and the current content
/// (what a reader sees while powered), and the sectors written since the last
/// sync, in first-write order.
class MemBlockDevice final : public BlockDevice {
 public:
  /// `content` is durable from the start; its size is the device size.
  explicit MemBlockDevice(std::vector<std::uint8_t> content);

  /// Truncation model: power is lost once `bytes` more bytes have been written;
  /// the write that crosses the budget keeps its first bytes, every later call
  /// fails. All bytes written before the cut persist, in order.
  void cut_after_bytes(std::size_t bytes) noexcept;
  /// Sector model: power is lost at the sync call number `n` (0 = the next one):
  /// that sync and every later call fail; the written sectors stay pending.
  void cut_at_sync(int n) noexcept;

  bool read(std::uint64_t offset, std::uint8_t* out, std::size_t len) override;
  bool write(std::uint64_t offset, const std::uint8_t* data, std::size_t len) override;
  bool sync() override;
  std::string error() const override { return error_; }

  /// What a reader sees now; after a truncation cut, the content that persisted.
  const std::vector<std::uint8_t>& current() const noexcept { return current_; }
  const std::vector<std::uint8_t>& durable() const noexcept { return durable_; }
  /// Sectors written since the last sync (indices of kStoreSectorSize blocks).
  const std::vector<std::size_t>& pending_sectors() const noexcept { return pending_; }
  /// The content after a power cut in the sector model: the durable content with
  /// pending sector k taken from current() when keep[k]; when torn_index is a
  /// valid index into pending_sectors() and torn_bytes < kStoreSectorSize, that
  /// sector is taken only partly (its first torn_bytes bytes new, the rest old).
  std::vector<std::uint8_t> after_cut(const std::vector<bool>& keep, std::size_t torn_index = SIZE_MAX,
                                      std::size_t torn_bytes = 0) const;
  bool powered() const noexcept { return !dead_; }
  std::size_t bytes_written() const noexcept { return bytes_written_; }
  int syncs() const noexcept { return syncs_; }

 private:
  std::vector<std::uint8_t> durable_;
  std::vector<std::uint8_t> current_;
  std::vector<std::size_t> pending_;
  std::size_t budget_ = SIZE_MAX;
  int sync_cut_ = -1;
  int syncs_ = 0;
  std::size_t bytes_written_ = 0;
  bool dead_ = false;
  std::string error_;
};

}  // namespace cutbox
