// The commands of cutbox-param (compile, show, diff, verify, flash, read); see
// cutbox_param.cc for the contract.
#include "param_tool.h"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "cutbox/core.h"
#include "cutbox/envelope.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/param_image.h"
#include "cutbox/params_generated.h"
#include "cutbox/profiles.h"
#include "param_store.h"
#include "params/param_source.h"
#include "params/param_text.h"

namespace cutbox::param_tool {

using cutbox::kParamCount;
using cutbox::kParamInfo;
using cutbox::Params;

namespace {

std::string profile_label(const Params& p, std::size_t i) {
  return "profile " + std::to_string(i) + " '" + cutbox::profile_name(p, i).c_str() + "'";
}

// The image's constraint profiles (CONTROL_SPEC 8): profile 0 is the values
// above; each other one lists its values, marking those that differ from 0.
void print_profiles(const Params& p) {
  const std::size_t n = cutbox::profile_count(p);
  std::printf("profiles  %zu (selected in IDLE: cutbox-console profile NAME|INDEX)\n", n);
  std::printf("  0 %-16s the values above\n", cutbox::kProfile0Name);
  const cutbox::ParamProfile base = cutbox::profile_values(p, 0);
  for (std::size_t i = 1; i < n; ++i) {
    const cutbox::ParamProfile s = cutbox::profile_values(p, i);
    std::printf("  %zu %s\n", i, cutbox::profile_name(p, i).c_str());
    for (std::size_t j = 0; j < cutbox::kProfileFieldCount; ++j) {
      const cutbox::ParamInfo& info = kParamInfo[cutbox::kProfileFields[j]];
      const std::string line = std::string(info.key) + " = " + cutbox::format_number(s.value[j]) + unit_of(info);
      if (s.value[j] != base.value[j]) {
        std::printf("    * %-40s (profile 0: %s)\n", line.c_str(), cutbox::format_number(base.value[j]).c_str());
      } else {
        std::printf("      %s\n", line.c_str());
      }
    }
  }
}

}  // namespace

int cmd_compile(const std::string& src, const std::string& out_path) {
  const Loaded l = load_source(src);
  if (!l.ok) {
    print_lines(l.problems);
    std::fprintf(stderr, "cutbox-param: %s: %zu error%s, no image written\n", src.c_str(), l.problems.size(),
                 l.problems.size() == 1 ? "" : "s");
    return 1;
  }
  const std::vector<std::string> outside = envelope_problems(src, l.params);
  if (!outside.empty()) {
    print_lines(outside);
    std::fprintf(stderr,
                 "cutbox-param: %s: a cell image outside the safety envelope (%zu violation%s; the box would stay in "
                 "FAULT(PARAM_INVALID), sub-code %s), no image written\n",
                 src.c_str(), outside.size(), outside.size() == 1 ? "" : "s", hex4(envelope_code(l.params)).c_str());
    return 1;
  }
  std::vector<std::uint8_t> image(cutbox::kParamImageMaxSize);
  image.resize(cutbox::encode_param_image(l.params, 0, image.data(), image.size()));
  std::string error;
  if (image.empty() || !write_file(out_path, image, &error)) {
    std::fprintf(stderr, "cutbox-param: %s\n", error.empty() ? "cannot encode the image" : error.c_str());
    return 1;
  }
  cutbox::ParamImageHeader h;
  cutbox::read_param_image_header(image.data(), image.size(), &h);
  std::printf("%s -> %s: %zu bytes, schema hash %s, CRC-32/ISO-HDLC %s\n", src.c_str(), out_path.c_str(), image.size(),
              hex8(h.schema_hash).c_str(), hex8(h.crc32).c_str());
  if (is_emulator_image(l.params)) {
    std::printf("%s: %s\n", out_path.c_str(), kEmulatorNote);
  }
  return 0;
}

int cmd_show(const std::string& path) {
  const Loaded l = load_image(path);
  if (l.bytes.empty() && !l.problems.empty() && l.decode_code == 0) {
    print_lines(l.problems);  // unreadable file
    return 1;
  }
  cutbox::ParamImageHeader h;
  if (!cutbox::read_param_image_header(l.bytes.data(), l.bytes.size(), &h) || l.decode_code != 0) {
    print_lines(l.problems);
    std::fprintf(stderr, "%s: cannot show: PARAM_INVALID sub-code %s (%s)\n", path.c_str(), hex4(l.decode_code).c_str(),
                 cutbox::describe_param_subcode(l.decode_code).c_str());
    return 1;
  }
  const Params defaults = cutbox::default_params();
  const std::vector<std::uint8_t> mine = encoded(l.params);
  const std::vector<std::uint8_t> theirs = encoded(defaults);
  std::printf("image     %s\n", path.c_str());
  std::printf("format    version %u, header %u bytes, payload %u bytes, total %zu bytes\n",
              static_cast<unsigned>(h.format_version), static_cast<unsigned>(h.header_size),
              static_cast<unsigned>(h.payload_length), l.bytes.size());
  std::printf("schema    hash %s, version %u (this build's)\n", hex8(h.schema_hash).c_str(),
              static_cast<unsigned>(h.schema_version));
  std::printf("sequence  %u%s\n", static_cast<unsigned>(h.sequence), h.sequence == 0 ? " (not flashed)" : "");
  std::printf("crc32     %s CRC-32/ISO-HDLC, ok\n", hex8(h.crc32).c_str());
  std::size_t changed = 0;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    if (field_differs(mine, theirs, i)) {
      ++changed;
    }
  }
  std::printf("values    %zu, %zu differ from the defaults (marked *)\n", kParamCount, changed);
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const std::string v = value_text(l.params, i);
    const std::string d = value_text(defaults, i);
    const std::string line = std::string(kParamInfo[i].key) + " = " + v + unit_of(kParamInfo[i]);
    if (field_differs(mine, theirs, i)) {
      std::printf("* %-44s (default %s)\n", line.c_str(), d.c_str());
    } else {
      std::printf("  %s\n", line.c_str());
    }
  }
  print_profiles(l.params);
  const std::vector<std::string> invalid = validation_problems(path, l.params);
  if (!invalid.empty()) {
    print_lines(invalid);
    std::fprintf(stderr, "%s: invalid: the box would stay in FAULT(PARAM_INVALID), sub-code %s\n", path.c_str(),
                 hex4(validation_code(l.params)).c_str());
    return 1;
  }
  if (is_emulator_image(l.params)) {
    std::printf("target    emulator (%s)\n", kEmulatorNote);
    return 0;
  }
  const std::vector<std::string> outside = envelope_problems(path, l.params);
  if (!outside.empty()) {
    print_lines(outside);
    std::fprintf(stderr, "%s: outside the safety envelope: the box would stay in FAULT(PARAM_INVALID), sub-code %s\n",
                 path.c_str(), hex4(envelope_code(l.params)).c_str());
    return 1;
  }
  std::printf("target    cell, inside the safety envelope\n");
  return 0;
}

int cmd_diff(const std::string& a_path, const std::string& b_path) {
  const Loaded a = load_any(a_path);
  const Loaded b = load_any(b_path);
  // Values that only fail validate() can still be compared; broken inputs cannot.
  const bool a_usable = a.is_image ? a.decode_code == 0 && a.problems.empty() : a.ok;
  const bool b_usable = b.is_image ? b.decode_code == 0 && b.problems.empty() : b.ok;
  if (!a_usable || !b_usable) {
    print_lines(a.problems);
    print_lines(b.problems);
    std::fprintf(stderr, "cutbox-param: diff: cannot compare\n");
    return 2;
  }
  const std::vector<std::uint8_t> ia = encoded(a.params);
  const std::vector<std::uint8_t> ib = encoded(b.params);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    if (field_differs(ia, ib, i)) {
      std::printf("%s: %s -> %s%s\n", kParamInfo[i].key, value_text(a.params, i).c_str(),
                  value_text(b.params, i).c_str(), unit_of(kParamInfo[i]).c_str());
      ++differ;
    }
  }
  // The profile slots (1..): a name, then each value (bit for bit, as the fields).
  for (std::size_t i = 1; i < cutbox::kProfileSlots; ++i) {
    const cutbox::ParamProfile& pa = a.params.profile[i - 1];
    const cutbox::ParamProfile& pb = b.params.profile[i - 1];
    if (pa.name != pb.name) {
      std::printf("profile %zu: name '%s' -> '%s'\n", i, cutbox::profile_name(a.params, i).c_str(),
                  cutbox::profile_name(b.params, i).c_str());
      ++differ;
    }
    for (std::size_t j = 0; j < cutbox::kProfileFieldCount; ++j) {
      // Bit for bit, as the fields (a NaN equals itself, -0 differs from 0).
      std::uint64_t ua = 0;
      std::uint64_t ub = 0;
      std::memcpy(&ua, &pa.value[j], sizeof ua);
      std::memcpy(&ub, &pb.value[j], sizeof ub);
      if (ua != ub) {
        const cutbox::ParamInfo& info = kParamInfo[cutbox::kProfileFields[j]];
        std::printf("%s: %s: %s -> %s%s\n", profile_label(b.params, i).c_str(), info.key,
                    cutbox::format_number(pa.value[j]).c_str(), cutbox::format_number(pb.value[j]).c_str(),
                    unit_of(info).c_str());
        ++differ;
      }
    }
  }
  return differ == 0 ? 0 : 1;
}

// The envelope violations of a cell image as "<path>: <key> = <value> is above the
// safety envelope's <bound> (cell images): <derivation>" lines; none for an
// emulator image.
std::vector<std::string> envelope_problems(const std::string& path, const Params& p) {
  std::vector<std::string> out;
  if (is_emulator_image(p)) {
    return out;
  }
  append_envelope_problems(path + ": ", p, &out);
  // Every profile is held to the envelope as the image is (CONTROL_SPEC 8).
  for (std::size_t i = 1; i < cutbox::profile_count(p); ++i) {
    append_envelope_problems(
        path + ": profile " + std::to_string(i) + " '" + cutbox::profile_name(p, i).c_str() + "': ",
        cutbox::apply_profile(p, i), &out);
  }
  return out;
}

void append_envelope_problems(const std::string& prefix, const Params& p, std::vector<std::string>* lines) {
  std::vector<std::string>& out = *lines;
  std::vector<cutbox::EnvelopeViolation> v(cutbox::kEnvelopeCount + cutbox::kEnvelopeRuleCount);
  v.resize(std::min(v.size(), cutbox::envelope_violations(p, v.data(), v.size())));
  for (const cutbox::EnvelopeViolation& e : v) {
    if (e.field >= kParamCount) {
      out.push_back(prefix + "the safety envelope names a parameter this schema does not have (rule '" +
                    std::string(e.rule) + "'): " + e.derivation);
      continue;
    }
    const cutbox::ParamInfo& info = kParamInfo[e.field];
    // A row's bound is a written constant (exact); a rule's is computed (4 digits).
    std::string bound = cutbox::format_number(e.bound);
    if (e.rule[0] != '\0') {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.4g", e.bound);
      bound = buf;
    }
    std::string line = prefix;
    line += info.key;
    line += " = " + cutbox::format_number(e.value);
    line += unit_of(info);
    line += e.above ? " is above" : " is below";
    if (e.above && e.bound < 0.0) {
      // A rule whose bound is negative (a travel rule at a long period): no
      // value of this parameter is short enough with the other fields as they are.
      line += " the safety envelope's " + bound + unit_of(info) + ", i.e. no value is inside with the other fields";
    } else {
      line += " the safety envelope's " + bound;
      line += unit_of(info);
    }
    if (e.rule[0] != '\0') {
      line += " (rule ";
      line += e.rule;
      line += ", cell images): ";
    } else {
      line += " (cell images): ";
    }
    line += e.derivation;
    out.push_back(std::move(line));
  }
}

std::uint16_t envelope_code(const Params& p) {
  cutbox::EnvelopeViolation v{};
  if (is_emulator_image(p)) {
    return 0;
  }
  return cutbox::check_envelope(p, &v) ? cutbox::profile_error(p, true) : cutbox::envelope_subcode(v);
}

namespace {

// Prints every reason the image at path is invalid; true when it is valid.
bool verify_image(const std::string& path, Loaded* out) {
  *out = load_image(path);
  if (!out->problems.empty() || out->decode_code != 0) {
    print_lines(out->problems);
    const std::uint16_t code = out->decode_code != 0 ? out->decode_code : cutbox::sub::kParamImageMissing;
    std::fprintf(stderr, "%s: invalid: the box would stay in FAULT(PARAM_INVALID), sub-code %s (%s)\n", path.c_str(),
                 hex4(code).c_str(), cutbox::describe_param_subcode(code).c_str());
    return false;
  }
  const std::vector<std::string> invalid = validation_problems(path, out->params);
  if (!invalid.empty()) {
    print_lines(invalid);
    const std::uint16_t code = validation_code(out->params);
    std::fprintf(stderr, "%s: invalid: the box would stay in FAULT(PARAM_INVALID), sub-code %s (%s)\n", path.c_str(),
                 hex4(code).c_str(), cutbox::describe_param_subcode(code).c_str());
    return false;
  }
  const std::vector<std::string> outside = envelope_problems(path, out->params);
  if (!outside.empty()) {
    print_lines(outside);
    const std::uint16_t code = envelope_code(out->params);
    std::fprintf(stderr,
                 "%s: a cell image outside the safety envelope: the box would stay in FAULT(PARAM_INVALID), "
                 "sub-code %s (%s)\n",
                 path.c_str(), hex4(code).c_str(), cutbox::describe_param_subcode(code).c_str());
    return false;
  }
  return true;
}

}  // namespace

int cmd_verify(const std::string& path) {
  Loaded l;
  if (!verify_image(path, &l)) {
    return 1;
  }
  cutbox::ParamImageHeader h;
  cutbox::read_param_image_header(l.bytes.data(), l.bytes.size(), &h);
  std::printf("%s: valid (sequence %u, %zu bytes, schema hash %s, CRC-32/ISO-HDLC %s)\n", path.c_str(),
              static_cast<unsigned>(h.sequence), l.bytes.size(), hex8(h.schema_hash).c_str(), hex8(h.crc32).c_str());
  std::printf("%s: %s\n", path.c_str(),
              is_emulator_image(l.params) ? kEmulatorNote : "cell image, inside the safety envelope");
  return 0;
}

int cmd_flash(const std::string& path, const std::string& store) {
  Loaded l;
  if (!verify_image(path, &l)) {
    std::fprintf(stderr, "cutbox-param: %s: refused, %s unchanged\n", path.c_str(), store.c_str());
    return 1;
  }
  const cutbox::FlashResult r = cutbox::flash_store_file(store, l.bytes);
  if (!r.ok) {
    std::fprintf(stderr, "cutbox-param: %s: %s\n", store.c_str(), r.message.c_str());
    return 1;
  }
  std::printf("%s -> %s: %s\n", path.c_str(), store.c_str(), r.message.c_str());
  if (is_emulator_image(l.params)) {
    std::printf("%s: %s\n", path.c_str(), kEmulatorNote);
  }
  return 0;
}

int cmd_read(const std::string& store, const std::string& out_path) {
  const cutbox::StoreView v = cutbox::read_store_file(store);
  if (v.verdict != 0) {
    std::fprintf(stderr, "cutbox-param: %s: %s: the box would stay in FAULT(PARAM_INVALID), sub-code %s\n",
                 store.c_str(), v.message.c_str(), hex4(v.verdict).c_str());
    return 1;
  }
  std::string error;
  if (!write_file(out_path, v.image, &error)) {
    std::fprintf(stderr, "cutbox-param: %s\n", error.c_str());
    return 1;
  }
  std::printf("%s: %s -> %s (%zu bytes)\n", store.c_str(), v.message.c_str(), out_path.c_str(), v.image.size());
  return 0;
}

}  // namespace cutbox::param_tool
