// The daemon's command line (rtos_shim/command_line.h conventions): the options
// of `cutbox`, its help, and the usage errors found after parsing.
#pragma once

#include <cstdint>
#include <string>

namespace cutbox::daemon {

struct Options {
  std::string master_if;
  std::string slave_if;
  std::string trace_if;
  std::string console_if;
  std::string image_path;
  std::string store_path;
  std::string stats_json;
  std::string keys_path;
  int priority = 80;
  int cpu = -1;
  std::uint64_t cycles = 0;
  bool null_port = false;
  bool emulator = false;
};

/// Parses argv into *o. Returns -1 when the options are good, else the exit
/// code (0 after --help or --version, 2 after a usage error, printed).
int parse_args(int argc, char** argv, Options* o);

/// A usage error found after parsing (e.g. --priority 0 against the image):
/// "cutbox: <what>" and the usage on stderr; returns 2.
int usage_error(const std::string& what);

}  // namespace cutbox::daemon
