// The parts of cutbox-frames (cutbox_frames.cc): the seeded random source, the
// writer of the candump lines and of the JSON sidecar (nlohmann-json), and the
// frames of the typed encoders (frames_typed.cc). Host side.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>

#include <nlohmann/json.hpp>

#include "cutbox/core_io.h"
#include "cutbox/protocol.h"

namespace cutbox::frames_tool {

/// Uniform double in [0, 1) from the raw 64-bit output (portable across
/// standard libraries, unlike std::uniform_real_distribution).
inline double unit(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11U) * 0x1.0p-53; }

/// Uniform double in [lo, hi).
inline double uniform(std::mt19937_64& rng, double lo, double hi) { return lo + (hi - lo) * unit(rng); }

/// Uniform integer in [0, n).
inline std::uint64_t below(std::mt19937_64& rng, std::uint64_t n) { return n == 0 ? 0 : rng() % n; }

/// A number of the sidecar: null for NaN, an integer when v is one (as "%.17g"
/// printed it), else the double.
nlohmann::ordered_json number(double v);

/// The fields of one record's "values" or "typed" object (nothing when the
/// sidecar is off).
class Json {
 public:
  explicit Json(nlohmann::ordered_json* obj) : obj_(obj) {}
  void field(const char* k, double v) {
    if (obj_ != nullptr) (*obj_)[k] = number(v);
  }
  void field_int(const char* k, std::uint64_t v) {
    if (obj_ != nullptr) (*obj_)[k] = v;
  }
  void field_bool(const char* k, bool v) { field_int(k, v ? 1U : 0U); }
  void field_vec(const char* k, const Vec4& v);
  template <typename T>
  void field_ints(const char* k, const T* v, std::size_t n) {
    if (obj_ == nullptr) return;
    nlohmann::ordered_json a = nlohmann::ordered_json::array();
    for (std::size_t i = 0; i < n; ++i) a.push_back(static_cast<std::uint64_t>(v[i]));
    (*obj_)[k] = std::move(a);
  }

 private:
  nlohmann::ordered_json* obj_;
};

/// Prints each frame's candump line on stdout and writes its record to the
/// sidecar, one record per line: {"seed": S, "frames": [\n<record>,\n...\n]}.
class Writer {
 public:
  Writer(std::string iface, std::FILE* json) : iface_(std::move(iface)), file_(json) {}

  /// Prints the frame's candump line and opens its JSON record (up to the
  /// "values" or "typed" object, which the caller fills through json() and end() ends).
  void begin(const proto::CanFrame& f, const proto::MessageDef& def, int page, const char* kind);
  void end();
  Json json() { return Json(file_ != nullptr ? &record_[kind_] : nullptr); }

 private:
  std::string iface_;
  std::FILE* file_;
  nlohmann::ordered_json record_;
  std::string kind_;
  std::size_t index_ = 0;
};

/// The typed encoders' frames: BOX_STATUS pages 0 and 1, BOX_TRACE for each tare
/// selector, OPERATOR_CMD, MASTER_STATE and SLAVE_STATE, n of each.
void typed_frames(Writer& w, std::size_t n, std::mt19937_64& rng);

}  // namespace cutbox::frames_tool
