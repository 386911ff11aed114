// The parts of cutbox-param (cutbox_param.cc): reading and checking images and
// sources (param_files.cc) and the commands (param_commands.cc). Host side.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "cutbox/params_generated.h"
#include "file_bytes.h"

namespace cutbox::param_tool {

inline constexpr const char* kEmulatorNote =
    "emulator image: the safety envelope does not apply; the box boots it only when the daemon runs with "
    "--emulator (virtual CAN only)";

using cutbox::hex4;  // drivers/file_bytes.h
using cutbox::hex8;

/// Writes via a temporary file and rename, so IMAGE is either the old or the new file.
bool write_file(const std::string& path, const std::vector<std::uint8_t>& data, std::string* error);

bool has_magic(const std::vector<std::uint8_t>& b);
/// " <unit>", or "" for a dimensionless parameter.
std::string unit_of(const ParamInfo& info);
/// Field i of p as a source writes it.
std::string value_text(const Params& p, std::size_t i);
bool is_emulator_image(const Params& p);

/// The envelope violations of a cell image as "<path>: <key> = <value> is above the
/// safety envelope's <bound> (cell images): <derivation>" lines; none for an
/// emulator image.
std::vector<std::string> envelope_problems(const std::string& path, const Params& p);
/// The envelope violations of p, each line starting with prefix.
void append_envelope_problems(const std::string& prefix, const Params& p, std::vector<std::string>* lines);
std::uint16_t envelope_code(const Params& p);

/// The encoded image of p (sequence 0), to compare fields by their wire bytes:
/// f64 bit patterns, so -0 differs from 0 and a NaN equals the same NaN.
std::vector<std::uint8_t> encoded(const Params& p);
bool field_differs(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b, std::size_t i);

/// Every integrity problem of an image file, one line each, in the order decode
/// checks them; empty when decode_param_image() accepts it. Stops early only when
/// what follows cannot be located (too short, not an image).
std::vector<std::string> integrity_problems(const std::vector<std::uint8_t>& b);

struct Loaded {
  bool ok = false;
  bool is_image = false;
  Params params = default_params();
  std::vector<std::uint8_t> bytes;
  std::uint32_t sequence = 0;
  std::uint16_t decode_code = 0;
  std::vector<std::string> problems;  // integrity problems, or source errors (whole lines)
};

Loaded load_image(const std::string& path);
Loaded load_source(const std::string& path);
/// An image when the file starts with the image magic, else a TOML source.
Loaded load_any(const std::string& path);

void print_lines(const std::vector<std::string>& lines);
/// The validate() errors of p as "<path>: <describe()>" lines.
std::vector<std::string> validation_problems(const std::string& path, const Params& p);
/// The PARAM_INVALID sub-code of validate() and then of the profiles (the envelope apart); 0: valid.
std::uint16_t validation_code(const Params& p);

// The commands; each returns the exit code.
int cmd_compile(const std::string& src, const std::string& out_path);
int cmd_show(const std::string& path);
int cmd_diff(const std::string& a_path, const std::string& b_path);
int cmd_verify(const std::string& path);
int cmd_flash(const std::string& path, const std::string& store);
int cmd_read(const std::string& store, const std::string& out_path);

}  // namespace cutbox::param_tool
