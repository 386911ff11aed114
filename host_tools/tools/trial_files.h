// The files cutbox-trial writes while the trial runs (trial.log, trial.csv,
// slave_state.bin) and its metrics.json; helpers of cutbox_trial.cc.
//
// slave_state.bin: the SLAVE_STATE frames of the log (every one, as the frame
// sink saw it, in log order), so that the study computes a trial's metrics
// without parsing the text of trial.log; the same bytes as the log's lines,
// decoded by the same code (host_tools/analysis/cutbox_analysis/canlog.py,
// read_slave_state_bin). Little-endian, a 16-byte header then fixed records:
//   header  "CUTBOXSS" (8 bytes), uint32 version (1), uint32 record size (80)
//   record  uint64 timestamp_us, uint8 bus (the log's vcan<bus>), uint8 length,
//           uint8 fd, uint8 brs, 4 bytes zero, 64 bytes data (zero padded)
// Host side: allocates, prints.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>

#include <nlohmann/json.hpp>

#include "cutbox/protocol.h"
#include "study/trial_runner.h"

namespace cutbox::tools {

inline constexpr std::uint32_t kSlaveStateBinVersion = 1;
inline constexpr std::uint32_t kSlaveStateBinRecord = 80;

/// trial.log (candump -L), trial.csv (one row per cycle) and slave_state.bin,
/// each written through a buffer in blocks.
class TrialFiles {
 public:
  TrialFiles() = default;
  TrialFiles(const TrialFiles&) = delete;
  TrialFiles& operator=(const TrialFiles&) = delete;
  ~TrialFiles();

  /// Opens the files in dir (which exists): trial.csv only with_csv (without,
  /// a trial.csv of an earlier run is removed); false with *error.
  bool open(const std::string& dir, bool with_csv, std::string* error);
  void frame(const proto::CanFrame& f);
  void row(const study::CycleRow& r);
  /// Flushes and closes; false when any write failed.
  bool close();

  const std::string& log_path() const noexcept { return log_path_; }

 private:
  struct Out {
    std::FILE* f = nullptr;
    std::string buf;
  };
  void flush(Out* o);
  void num(double v, bool fixed, int precision);

  Out log_;
  Out csv_;
  Out bin_;
  std::string log_path_;
  bool ok_ = true;
};

/// mkdir -p; false when dir is not a directory afterwards.
bool make_dir(const std::string& path);
std::string shell_quote(const std::string& s);
std::uint64_t fnv1a(const std::string& s);
/// A number, or null when not finite (as the analysis writes NaN).
nlohmann::ordered_json json_number(double v);
/// The analysis's JSON object in path; false when missing or not an object.
bool read_json_object(const std::string& path, nlohmann::ordered_json* out);

/// Runs $CUTBOX_PYTHON <data dir>/host_tools/analysis/cutbox-analyze (data_dir.h) on
/// the trial's log (output in out_dir/analysis.txt): its metrics object, or
/// null metrics with *note saying why it failed.
nlohmann::ordered_json run_analysis(const std::string& out_dir, const std::string& log_path,
                                    const std::string& shape_path, std::string* note);

}  // namespace cutbox::tools
