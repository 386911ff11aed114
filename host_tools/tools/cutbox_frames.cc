// cutbox-frames: firmware-encoded frames of every message for seeded random
// values, for checking the DBC against the codec with an independent reader
// (tests/tools/dbc_canmatrix_test.py, python3-canmatrix).
//
// stdout: candump -L lines, "(sec.usec) IFACE ID##<flags><data>" (flags 1 = BRS).
// --json FILE: what was asked of the encoder, one record per line of stdout:
//   {"seed": S, "frames": [
//     {"index": i, "id": 256, "name": "MASTER_CMD", "len": 32, "page": null,
//      "values": {"E2E_CRC": c, "E2E_Counter": k, "Enable": 1, ..., "Fx": null}},
//     ...,
//     {"index": j, "id": 304, "name": "BOX_STATUS", "len": 64, "page": 1,
//      "typed": {"page": 1, "state": 3, ..., "session": 1234567890123, "console_seq": [..]}},
//     ...]}
//
// Two kinds of records:
// - "values": the generic codec (proto::encode) with one physical value per
//   signal. null is NaN (the "not available" raw). E2E_CRC and E2E_Counter are
//   the values the encoder wrote. In a multiplexed message (BOX_STATUS by Page,
//   BOX_TRACE by TareSel) the selector is the frame's page and only the signals
//   of that page (and those of every frame) are listed: the others are not in
//   the frame. The pages cycle through every page of the table plus one page
//   that has no signals, when the selector can carry it (BOX_STATUS page 2:
//   only the common signals). Frames 0, 1, 2 of each message (of each page)
//   carry every signal at its minimum, its maximum, and NaN (or 0 where a
//   signal has no NA); the others a mix of extremes, full-range and small values.
// - "typed": the typed encoders of node_codec.h (what Box, the nodes and the
//   console send) with the view's fields, named as in the view: BOX_STATUS
//   page 0 and page 1, BOX_TRACE for each tare selector, OPERATOR_CMD,
//   MASTER_STATE and SLAVE_STATE; --typed N of each (default 10).
//
// Exit 0; 2 on a usage error; 1 when the sidecar cannot be written. The writer
// and the typed frames are in frames_tool.h and frames_typed.cc.
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "command_line.h"
#include "cutbox/protocol.h"
#include "frames_tool.h"

namespace cutbox {
namespace {

using frames_tool::below;
using frames_tool::unit;
using frames_tool::Writer;

constexpr const char* kSynopsis =
    "cutbox-frames [--seed N] [--per-message N] [--typed N] [--iface NAME] [--json FILE] > frames.log";
constexpr const char* kFooter = "Exit 0; 2 on a usage error; 1 when the sidecar cannot be written.";

enum class Pattern : std::uint8_t { kMin, kMax, kNa, kMix };

double pick(const proto::SignalDef& s, Pattern p, std::mt19937_64& rng) {
  switch (p) {
    case Pattern::kMin:
      return s.min;
    case Pattern::kMax:
      return s.max;
    case Pattern::kNa:
      return s.has_na ? std::nan("") : 0.0;
    case Pattern::kMix:
      break;
  }
  const double span = s.max - s.min;
  switch (rng() % 8U) {
    case 0:
      return s.min;
    case 1:
      return s.max;
    case 2:
      return s.has_na ? std::nan("") : s.min + span * unit(rng);
    case 3:
    case 4:
      return s.min + span * unit(rng);
    default: {
      // Small values around zero (clamped to the range): what devices really send.
      const double mag = std::pow(10.0, -6.0 * unit(rng));
      const double v = (2.0 * unit(rng) - 1.0) * mag;
      return v < s.min ? s.min : (v > s.max ? s.max : v);
    }
  }
}

/// SignalDef::mux as a page number, -1 for a signal of every frame or the selector.
int page_of(std::int8_t mux) { return mux < 0 ? -1 : static_cast<int>(static_cast<unsigned char>(mux)); }

/// The pages a multiplexed message's frames cycle through: every page of the
/// table, then one without signals when the selector can carry it. Empty for
/// a message without a selector.
std::vector<int> pages_of(const proto::MessageDef& def) {
  std::vector<int> pages;
  const std::size_t sel = proto::mux_selector(def);
  if (sel >= def.signal_count) {
    return pages;
  }
  int top = -1;
  for (std::size_t i = 0; i < def.signal_count; ++i) {
    const int p = page_of(def.signals[i].mux);
    if (p >= 0) {
      bool known = false;
      for (const int q : pages) {
        known = known || q == p;
      }
      if (!known) {
        pages.push_back(p);
      }
      top = p > top ? p : top;
    }
  }
  if (static_cast<double>(top + 1) <= def.signals[sel].max) {
    pages.push_back(top + 1);
  }
  return pages;
}

void generic_frames(Writer& w, std::size_t per_message, std::mt19937_64& rng) {
  for (std::size_t mi = 0; mi < proto::kMessageCount; ++mi) {
    const auto m = static_cast<proto::Msg>(mi);
    const proto::MessageDef& def = proto::message(m);
    const std::size_t sel = proto::mux_selector(def);
    const std::vector<int> pages = pages_of(def);
    const std::size_t fixed = 3 * (pages.empty() ? 1 : pages.size());
    const std::size_t count = per_message > fixed ? per_message : fixed;
    for (std::size_t k = 0; k < count; ++k) {
      const Pattern pat = k < fixed ? static_cast<Pattern>(k % 3) : Pattern::kMix;
      int page = -1;
      if (!pages.empty()) {
        page = pages[k < fixed ? k / 3 : below(rng, pages.size())];
      }
      double values[64] = {};
      for (std::size_t s = 2; s < def.signal_count; ++s) {
        values[s] = pick(def.signals[s], pat, rng);
      }
      if (page >= 0) {
        values[sel] = page;
      }
      const auto counter = static_cast<std::uint8_t>(rng() & 0xFFU);
      proto::CanFrame f;
      proto::encode(m, values, counter, &f);
      values[proto::sig::kCrc] = static_cast<double>(f.data[0] | (f.data[1] << 8U));
      values[proto::sig::kCounter] = static_cast<double>(counter);
      w.begin(f, def, page, "values");
      for (std::size_t s = 0; s < def.signal_count; ++s) {
        const int mux = page_of(def.signals[s].mux);
        if (mux >= 0 && mux != page) {
          continue;  // another page's signal: not in this frame
        }
        w.json().field(def.signals[s].name, values[s]);
      }
      w.end();
    }
  }
}

int run(int argc, char** argv) {
  unsigned long long seed = 1;
  unsigned long per_message = 50;
  unsigned long typed = 10;
  std::string iface = "vcan0";
  std::string json_path;
  auto app = cli::make_app("cutbox-frames", kSynopsis,
                           "Firmware-encoded frames of every message for seeded random values (candump -L).", kFooter);
  app->add_option("--seed", seed, "Seed of the values (default 1)")->type_name("N");
  app->add_option("--per-message", per_message, "Generic frames of each message (default 50)")
      ->type_name("N")
      ->check(CLI::Range(3UL, 100000UL));
  app->add_option("--typed", typed, "Frames of each typed encoder (default 10)")
      ->type_name("N")
      ->check(CLI::Range(0UL, 100000UL));
  app->add_option("--iface", iface, "Interface name of the candump lines (default vcan0)")->type_name("NAME");
  app->add_option("--json", json_path, "The sidecar: what was asked of the encoder")->type_name("FILE");
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }

  std::FILE* json = nullptr;
  if (!json_path.empty()) {
    json = std::fopen(json_path.c_str(), "w");
    if (json == nullptr) {
      std::fprintf(stderr, "cutbox-frames: cannot write %s\n", json_path.c_str());
      return 1;
    }
    std::fprintf(json, "{\"seed\": %s, \"frames\": [\n", nlohmann::ordered_json(seed).dump().c_str());
  }

  std::mt19937_64 rng(seed);
  Writer w(iface, json);
  generic_frames(w, per_message, rng);
  typed_frames(w, typed, rng);
  if (json != nullptr) {
    std::fprintf(json, "\n]}\n");
    if (std::fclose(json) != 0) {
      std::fprintf(stderr, "cutbox-frames: cannot write %s\n", json_path.c_str());
      return 1;
    }
  }
  return std::fflush(stdout) == 0 ? 0 : 1;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
