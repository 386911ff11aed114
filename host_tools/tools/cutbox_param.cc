// cutbox-param: the parameter image tool (issue 4; docs/param_image.md).
//
//   cutbox-param compile SRC -o IMAGE       TOML source -> image (sequence 0)
//   cutbox-param show IMAGE                 header and every value with its unit
//   cutbox-param diff A B                   changed values; A, B images or sources
//   cutbox-param verify IMAGE               integrity and validate(); every reason
//   cutbox-param flash IMAGE --store FILE   into the A/B store (created when missing)
//   cutbox-param read --store FILE -o IMAGE the image the box would boot with
//
// A cell image (image.target = cell) must also lie inside the safety envelope
// (firmware/include/cutbox/envelope.h, docs/envelope.md): compile, verify, show
// and flash refuse one outside it, naming the parameter, its value, the bound and
// the derivation. An emulator image is not held to the envelope (the box boots it
// only with the daemon's --emulator); the tool says so.
//
// Exit codes: 0 success (diff: no difference), 1 failure or invalid input (diff:
// different), 2 usage error (diff: trouble reading an input, as diff(1)).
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
#include "param_store.h"
#include "params/param_source.h"
#include "params/param_text.h"

namespace {

using cutbox::kParamCount;
using cutbox::kParamInfo;
using cutbox::Params;
using cutbox::ParamType;

constexpr const char* kUsage =
    "usage: cutbox-param compile SRC -o IMAGE\n"
    "       cutbox-param show IMAGE\n"
    "       cutbox-param diff A B\n"
    "       cutbox-param verify IMAGE\n"
    "       cutbox-param flash IMAGE --store FILE\n"
    "       cutbox-param read --store FILE -o IMAGE\n"
    "  SRC is a TOML parameter source (values over the defaults, or config/params.toml);\n"
    "  diff takes images or sources. Exit 0 ok, 1 invalid/failed (diff: differ), 2 usage.\n";

int usage(const std::string& msg) {
  std::fprintf(stderr, "cutbox-param: %s\n%s", msg.c_str(), kUsage);
  return 2;
}

std::string hex8(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%08X", v);
  return buf;
}

std::string hex4(std::uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%04X", v);
  return buf;
}

bool read_file(const std::string& path, std::vector<std::uint8_t>* out, std::string* error) {
  errno = 0;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    *error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  out->clear();
  std::uint8_t buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) {
    out->insert(out->end(), buf, buf + n);
  }
  const bool bad = std::ferror(f) != 0;
  const int err = errno;
  std::fclose(f);
  if (bad) {
    *error = path + ": cannot read: " + std::strerror(err);
    return false;
  }
  return true;
}

// Writes via a temporary file and rename, so IMAGE is either the old or the new file.
bool write_file(const std::string& path, const std::vector<std::uint8_t>& data, std::string* error) {
  const std::string tmp = path + ".tmp";
  errno = 0;
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) {
    *error = tmp + ": cannot create: " + std::strerror(errno);
    return false;
  }
  const bool wrote = std::fwrite(data.data(), 1, data.size(), f) == data.size();
  const int err = errno;
  if (std::fclose(f) != 0 || !wrote) {
    *error = tmp + ": cannot write: " + std::strerror(wrote ? errno : err);
    std::remove(tmp.c_str());
    return false;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    *error = path + ": cannot write: " + std::strerror(errno);
    std::remove(tmp.c_str());
    return false;
  }
  return true;
}

bool has_magic(const std::vector<std::uint8_t>& b) {
  return b.size() >= 4 && b[0] == 'C' && b[1] == 'B' && b[2] == 'X' && b[3] == 'P';
}

std::string unit_of(const cutbox::ParamInfo& info) {
  return std::strcmp(info.unit, "1") == 0 ? std::string() : std::string(" ") + info.unit;
}

std::string value_text(const Params& p, std::size_t i) {
  const double v = cutbox::param_get(p, i);
  if (kParamInfo[i].type == ParamType::kBool) {
    return v == 1.0 ? "true" : "false";
  }
  if (const char* name = cutbox::param_value_name(i, v)) {
    return name;  // a field with value names (image.target): the name, as a source writes it
  }
  return cutbox::format_number(v);
}

bool is_emulator_image(const Params& p) { return p.image.target == cutbox::kImageTargetEmulator; }

// The envelope violations of a cell image as "<path>: <key> = <value> is above the
// safety envelope's <bound> (cell images): <derivation>" lines; none for an
// emulator image.
std::vector<std::string> envelope_problems(const std::string& path, const Params& p) {
  std::vector<std::string> out;
  if (is_emulator_image(p)) {
    return out;
  }
  std::vector<cutbox::EnvelopeViolation> v(cutbox::kEnvelopeCount + cutbox::kEnvelopeRuleCount);
  v.resize(std::min(v.size(), cutbox::envelope_violations(p, v.data(), v.size())));
  for (const cutbox::EnvelopeViolation& e : v) {
    if (e.field >= kParamCount) {
      out.push_back(path + ": the safety envelope names a parameter this schema does not have (rule '" +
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
    std::string line = path;
    line += ": ";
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
  return out;
}

std::uint16_t envelope_code(const Params& p) {
  cutbox::EnvelopeViolation v{};
  if (is_emulator_image(p) || cutbox::check_envelope(p, &v)) {
    return 0;
  }
  return cutbox::envelope_subcode(v);
}

constexpr const char* kEmulatorNote =
    "emulator image: the safety envelope does not apply; the box boots it only when the daemon runs with "
    "--emulator (virtual CAN only)";

// Byte offset of field i in the payload.
std::size_t field_offset(std::size_t i) {
  std::size_t off = 0;
  for (std::size_t k = 0; k < i; ++k) {
    off += cutbox::param_wire_size(kParamInfo[k].type);
  }
  return off;
}

// The encoded image of p (sequence 0), to compare fields by their wire bytes:
// f64 bit patterns, so -0 differs from 0 and a NaN equals the same NaN.
std::vector<std::uint8_t> encoded(const Params& p) {
  std::vector<std::uint8_t> image(cutbox::kParamImageMaxSize);
  image.resize(cutbox::encode_param_image(p, 0, image.data(), image.size()));
  return image;
}

bool field_differs(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b, std::size_t i) {
  const std::size_t off = cutbox::kParamImageHeaderSize + field_offset(i);
  const std::size_t w = cutbox::param_wire_size(kParamInfo[i].type);
  return std::memcmp(a.data() + off, b.data() + off, w) != 0;
}

// Every integrity problem of an image file, one line each, in the order decode
// checks them; empty when decode_param_image() accepts it. Stops early only when
// what follows cannot be located (too short, not an image).
std::vector<std::string> integrity_problems(const std::vector<std::uint8_t>& b) {
  std::vector<std::string> out;
  cutbox::ParamImageHeader h;
  if (b.size() >= 4 && !has_magic(b)) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%02X %02X %02X %02X", b[0], b[1], b[2], b[3]);
    out.push_back(std::string("magic is ") + buf + ", expected 43 42 58 50 (\"CBXP\"): not a cutbox parameter image");
    return out;
  }
  if (!cutbox::read_param_image_header(b.data(), b.size(), &h)) {
    out.push_back("file is " + std::to_string(b.size()) + " bytes, shorter than the " +
                  std::to_string(cutbox::kParamImageHeaderSize) + "-byte image header");
    return out;
  }
  if (h.format_version != cutbox::kParamImageFormatVersion) {
    out.push_back("format version " + std::to_string(h.format_version) + ", this build reads version " +
                  std::to_string(cutbox::kParamImageFormatVersion));
  }
  if (h.header_size != cutbox::kParamImageHeaderSize) {
    out.push_back("header size " + std::to_string(h.header_size) + ", expected " +
                  std::to_string(cutbox::kParamImageHeaderSize));
  }
  const std::uint64_t claimed = static_cast<std::uint64_t>(h.header_size) + h.payload_length;
  if (claimed != b.size()) {
    out.push_back("file is " + std::to_string(b.size()) + " bytes, the header says " + std::to_string(h.header_size) +
                  " + " + std::to_string(h.payload_length) + " = " + std::to_string(claimed));
  }
  std::uint32_t crc = 0;
  if (cutbox::compute_param_image_crc(b.data(), b.size(), &crc) && crc != h.crc32) {
    out.push_back("CRC-32/ISO-HDLC mismatch: stored " + hex8(h.crc32) + ", computed " + hex8(crc) + " (corrupt image)");
  }
  if (h.schema_hash != cutbox::kParamSchemaHash) {
    out.push_back("schema hash " + hex8(h.schema_hash) + ", this build's is " + hex8(cutbox::kParamSchemaHash) +
                  " (compiled for another config/params.toml layout)");
  }
  if (h.schema_version != cutbox::kParamSchemaVersion) {
    out.push_back("schema version " + std::to_string(h.schema_version) + ", this build's is " +
                  std::to_string(cutbox::kParamSchemaVersion));
  }
  const std::size_t payload = cutbox::param_image_payload_size();
  if (h.payload_length != payload) {
    out.push_back("payload length " + std::to_string(h.payload_length) + ", this schema's is " +
                  std::to_string(payload));
  } else if (h.header_size == cutbox::kParamImageHeaderSize && b.size() >= claimed) {
    for (std::size_t i = 0; i < kParamCount; ++i) {
      if (kParamInfo[i].type != ParamType::kBool) {
        continue;
      }
      const std::uint8_t byte = b[cutbox::kParamImageHeaderSize + field_offset(i)];
      if (byte > 1) {
        out.push_back(std::string(kParamInfo[i].key) + " (bool) byte is " + std::to_string(byte) + ", expected 0 or 1");
      }
    }
  }
  const std::uint16_t code = cutbox::decode_param_image(b.data(), b.size(), nullptr, nullptr);
  if (out.empty() && code != 0) {
    out.emplace_back(cutbox::describe_param_subcode(code).c_str());  // a check above missed it
  }
  return out;
}

struct Loaded {
  bool ok = false;
  bool is_image = false;
  Params params = cutbox::default_params();
  std::vector<std::uint8_t> bytes;
  std::uint32_t sequence = 0;
  std::uint16_t decode_code = 0;
  std::vector<std::string> problems;  // integrity problems, or source errors (whole lines)
};

Loaded load_image(const std::string& path) {
  Loaded l;
  l.is_image = true;
  std::string error;
  if (!read_file(path, &l.bytes, &error)) {
    l.problems.push_back(error);
    return l;
  }
  for (const std::string& p : integrity_problems(l.bytes)) {
    std::string line = path;
    line += ": ";
    line += p;
    l.problems.push_back(std::move(line));
  }
  l.decode_code = cutbox::decode_param_image(l.bytes.data(), l.bytes.size(), &l.params, &l.sequence);
  l.ok = l.decode_code == 0 && l.problems.empty();
  return l;
}

Loaded load_source(const std::string& path) {
  Loaded l;
  const cutbox::SourceResult r = cutbox::load_param_source(path);
  for (const cutbox::SourceError& e : r.errors) {
    l.problems.push_back(e.message);
  }
  l.params = r.params;
  l.ok = r.ok();
  return l;
}

// An image when the file starts with the image magic, else a TOML source.
Loaded load_any(const std::string& path) {
  std::vector<std::uint8_t> head;
  std::string error;
  if (!read_file(path, &head, &error)) {
    Loaded l;
    l.problems.push_back(error);
    return l;
  }
  return has_magic(head) ? load_image(path) : load_source(path);
}

void print_lines(const std::vector<std::string>& lines) {
  for (const std::string& s : lines) {
    std::fprintf(stderr, "%s\n", s.c_str());
  }
}

// The validate() errors of p as "<path>: <describe()>" lines.
std::vector<std::string> validation_problems(const std::string& path, const Params& p) {
  std::vector<std::string> out;
  const cutbox::ParamErrors errors = cutbox::validate(p);
  for (std::size_t i = 0; i < errors.count; ++i) {
    out.push_back(path + ": " + cutbox::describe(errors.items[i], p));
  }
  return out;
}

// ---------------------------------------------------------------- commands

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
  const std::vector<std::string> invalid = validation_problems(path, l.params);
  if (!invalid.empty()) {
    print_lines(invalid);
    std::fprintf(stderr, "%s: invalid: the box would stay in FAULT(PARAM_INVALID), sub-code %s\n", path.c_str(),
                 hex4(cutbox::param_error_subcode(cutbox::validate(l.params))).c_str());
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
  return differ == 0 ? 0 : 1;
}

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
    const std::uint16_t code = cutbox::param_error_subcode(cutbox::validate(out->params));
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

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    return usage("missing command");
  }
  const std::string cmd = argv[1];
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    std::printf("%s", kUsage);
    return 0;
  }
  std::vector<std::string> pos;
  std::string out_path;
  std::string store;
  bool have_out = false;
  bool have_store = false;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-o" || a == "--store") {
      if (i + 1 >= argc) {
        return usage(a + " needs a file");
      }
      std::string& target = a == "-o" ? out_path : store;
      bool& have = a == "-o" ? have_out : have_store;
      if (have) {
        return usage(a + " given twice");
      }
      have = true;
      target = argv[++i];
    } else if (a.size() > 1 && a[0] == '-') {
      return usage("unknown option '" + a + "'");
    } else {
      pos.push_back(a);
    }
  }
  const auto expect = [&](std::size_t n_pos, bool want_out, bool want_store) -> std::string {
    if (pos.size() < n_pos) {
      return cmd + ": missing argument";
    }
    if (pos.size() > n_pos) {
      return cmd + ": unexpected argument '" + pos[n_pos] + "'";
    }
    if (want_out != have_out) {
      return want_out ? cmd + ": needs -o IMAGE" : cmd + ": takes no -o";
    }
    if (want_store != have_store) {
      return want_store ? cmd + ": needs --store FILE" : cmd + ": takes no --store";
    }
    return "";
  };
  std::string bad;
  if (cmd == "compile") {
    bad = expect(1, true, false);
    return bad.empty() ? cmd_compile(pos[0], out_path) : usage(bad);
  }
  if (cmd == "show") {
    bad = expect(1, false, false);
    return bad.empty() ? cmd_show(pos[0]) : usage(bad);
  }
  if (cmd == "diff") {
    bad = expect(2, false, false);
    return bad.empty() ? cmd_diff(pos[0], pos[1]) : usage(bad);
  }
  if (cmd == "verify") {
    bad = expect(1, false, false);
    return bad.empty() ? cmd_verify(pos[0]) : usage(bad);
  }
  if (cmd == "flash") {
    bad = expect(1, false, true);
    return bad.empty() ? cmd_flash(pos[0], store) : usage(bad);
  }
  if (cmd == "read") {
    bad = expect(0, true, true);
    return bad.empty() ? cmd_read(store, out_path) : usage(bad);
  }
  return usage("unknown command '" + cmd + "'");
}
