// The fault matrix's parameter and store rows: a corrupt or out-of-range image,
// a flash interrupted by a power cut (on a blank store, over a valid image), an
// image outside the safety envelope or an emulator image in a cell's store.
#include "faults/rows.h"

#include <cstdint>
#include <string>
#include <vector>

#include "cutbox/envelope.h"
#include "cutbox/param_image.h"
#include "faults/matrix.h"
#include "param_store.h"
#include "sim/mem_block_device.h"

namespace cutbox::faults {
namespace {

struct ParamCase {
  const char* name;
  const char* injection;
  int kind;  // 0 corrupt CRC, 1 out of range, 2 flash cut on blank store, 3 flash cut over a valid image,
             // 4 a valid cell image outside the safety envelope in the store, 5 an emulator image in the store
};

const ParamCase pcs[] = {
    {"corrupt parameter image", "one payload byte of a flashed image flipped (CRC-32 fails)", 0},
    {"parameter out of range", "image with a valid CRC, limits.F_m_max_N = 1e6", 1},
    {"flash interrupted, no previous image", "power cut after 2000 of the 4100 bytes of the first flash", 2},
    {"flash interrupted over a valid image", "power cut after 2000 bytes of a second flash", 3},
    {"unsafe image in the store",
     "cell image, every value in its schema range, watchdog.slave_timeout_ms = 2000 "
     "(outside the safety envelope), written into the store past cutbox-param",
     4},
    {"emulator image on a cell",
     "the emulator profile's target (image.target = emulator) in the store, the box "
     "started without --emulator",
     5},
};

Row param_row(const ParamCase& pc) {
  Outcome ex;
  if (pc.kind == 3) {
    ex = no_fault(State::kActive);
  } else if (pc.kind == 4) {
    ex = fault(FaultCode::kParamInvalid,
               static_cast<std::uint16_t>(kEnvelopeSubcodeBase | param_index("watchdog.slave_timeout_ms")), 0);
  } else if (pc.kind == 5) {
    ex = fault(FaultCode::kParamInvalid, sub::kParamTarget, 0);
  } else {
    ex = fault_any_sub(FaultCode::kParamInvalid, 0);
  }
  Row row{pc.name, pc.injection, ex, nullptr, ""};
  const int kind = pc.kind;
  row.run = [ex, kind](Result& r) {
    std::vector<std::uint8_t> img(kParamImageMaxSize);
    Params p = default_params();
    if (kind == 1) {
      p.limits.F_m_max_N = 1e6;
    } else if (kind == 4) {
      p.watchdog.slave_timeout_ms = 2000;
    } else if (kind == 5) {
      p.image.target = kImageTargetEmulator;
    }
    img.resize(encode_param_image(p, 0, img.data(), img.size()));
    std::vector<std::uint8_t> blank(kStoreSize, kStoreErasedByte);
    MemBlockDevice dev(blank);
    Params booted = default_params();
    std::uint16_t verdict = 0;
    if (kind == 0 || kind == 1) {
      if (kind == 0) {
        img[kParamImageHeaderSize + 10] ^= 0x40;  // after flashing: bit rot in the slot
      }
      verdict = decode_param_image(img.data(), img.size(), &booted, nullptr);
      r.note = verdict == 0 ? "image decodes; Core's validate() judges it" : "loader verdict " + hex(verdict);
    } else {
      if (kind == 3) {
        std::vector<std::uint8_t> ok(kParamImageMaxSize);
        ok.resize(encode_param_image(default_params(), 0, ok.data(), ok.size()));
        if (!flash_store(dev, ok.data(), ok.size()).ok) {
          r.failure = "first flash failed";
          return;
        }
        Params second = default_params();
        second.limits.F_m_max_N = 8.0;
        img.resize(kParamImageMaxSize);
        img.resize(encode_param_image(second, 0, img.data(), img.size()));
      }
      if (kind == 2 || kind == 3) {
        dev.cut_after_bytes(2000);
      }
      const FlashResult fr = flash_store(dev, img.data(), img.size());
      MemBlockDevice after(dev.current());
      const StoreView view = read_store(after);
      verdict = view.verdict;
      if (verdict == 0) {
        verdict = decode_param_image(view.image.data(), view.image.size(), &booted, nullptr);
      }
      r.note = std::string("flash ") + (fr.ok ? "completed" : "interrupted") + "; boot: " + view.message;
    }
    const bool half_booted = kind == 3 && booted.limits.F_m_max_N != default_params().limits.F_m_max_N;
    Bench b(booted, verdict);
    r.where = "BOOT";
    b.run(30);
    b.request(RequestKind::kEngage, Mode::kT);
    b.run(kind == 3 ? 1000 : 100);
    judge_bus(r, ex, b, 1);  // injected before boot: cycle 1 is the first step
    if (half_booted) {
      r.outcome_ok = false;
      r.failure = "the half-written image booted";
    }
  };
  return row;
}

}  // namespace

std::vector<Row> param_rows() {
  RowList v;
  // ---- parameters
  v.section(Section::kParams);
  for (const ParamCase& pc : pcs) {
    if (pc.kind <= 3) {
      v.push_back(param_row(pc));
    }
  }
  // Kinds 4 and 5 came later: a later section of the table, so the numbers the
  // hazard log cites stay what they were.
  v.section(Section::kStoreEnvelope);
  for (const ParamCase& pc : pcs) {
    if (pc.kind > 3) {
      v.push_back(param_row(pc));
    }
  }
  return v.take();
}

}  // namespace cutbox::faults
