// The image and source files of cutbox-param and what it checks in them; helpers
// of cutbox_param.cc (param_tool.h).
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
#include "file_bytes.h"
#include "param_store.h"
#include "params/param_source.h"
#include "params/param_text.h"

namespace cutbox::param_tool {

using cutbox::kParamCount;
using cutbox::kParamInfo;
using cutbox::Params;
using cutbox::ParamType;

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

namespace {

// Byte offset of field i in the payload.
std::size_t field_offset(std::size_t i) {
  std::size_t off = 0;
  for (std::size_t k = 0; k < i; ++k) {
    off += cutbox::param_wire_size(kParamInfo[k].type);
  }
  return off;
}

}  // namespace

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

Loaded load_image(const std::string& path) {
  Loaded l;
  l.is_image = true;
  std::string error;
  if (!cutbox::read_image_file(path, &l.bytes, &error)) {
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
  if (!cutbox::read_file_bytes(path, 4, &head, &error)) {  // the magic is enough to tell
    Loaded l;
    l.problems.push_back(path + ": " + error);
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
  if (errors.count == 0) {
    // The profiles, as the box judges them at boot (the envelope apart).
    const std::uint16_t code = cutbox::profile_error(p, false);
    if (code != 0) {
      const std::size_t slot = (code >> 8U) & 3U;
      out.push_back(path + ": profile " + std::to_string(slot) + " '" + cutbox::profile_name(p, slot).c_str() +
                    "': " + std::string(cutbox::describe_param_subcode(code).c_str()).substr(11));
    }
  }
  return out;
}

std::uint16_t validation_code(const Params& p) {
  const std::uint16_t code = cutbox::param_error_subcode(cutbox::validate(p));
  return code != 0 ? code : cutbox::profile_error(p, false);
}

}  // namespace cutbox::param_tool
