// The command-line conventions every cutbox program follows (the daemon and the
// host tools), on CLI11:
//   --help, -h      the usage and the options on stdout, exit 0
//   --version       "<tool> <git commit> (parameter schema 0x........ v<N>)" on stdout, exit 0
//   usage errors    "<tool>: <what is wrong>" and the usage on stderr, exit 2
//   --opt=value and --opt value both work; an unknown option is a usage error;
//   an option given twice takes the last value (every value given must still
//   be valid: "--mode X --mode T" is a usage error; an option that collects
//   several values, a std::vector, keeps them all); a command line selects at
//   most one subcommand.
// Host side and start-up only: allocates, prints; never inside the loop.
#pragma once

#include <memory>
#include <string>

#include <CLI/CLI.hpp>

namespace cutbox::cli {

/// The commit this build was made from ("git describe --always --dirty"), or
/// "unknown" outside a git work tree (CUTBOX_GIT_COMMIT overrides it at configure).
const char* git_commit() noexcept;

/// "<tool> <commit> (parameter schema 0x<kParamSchemaHash> v<kParamSchemaVersion>)".
std::string version_text(const std::string& tool);

/// An application with the conventions above. `synopsis` is one or more lines
/// without the leading "usage: " (each line is prefixed with it, the first with
/// "usage: ", the others aligned); `footer` is printed after the options by
/// --help (exit codes, formats, examples).
std::unique_ptr<CLI::App> make_app(const std::string& name, const std::string& synopsis, const std::string& description,
                                   const std::string& footer = "");

/// A subcommand of `parent` with its own synopsis (shown by "<tool> <sub> --help"
/// and after a usage error inside it).
CLI::App* add_subcommand(CLI::App& parent, const std::string& name, const std::string& synopsis,
                         const std::string& description, const std::string& footer = "");

/// Parses argv. Returns -1 when the program should go on; otherwise the exit
/// code main() returns: 0 after --help or --version (printed to stdout), 2
/// after a usage error (printed to stderr with the usage of the innermost
/// subcommand given).
int parse(CLI::App& app, int argc, const char* const* argv);

/// A usage error found after parsing (conflicting options, a value out of its
/// range that CLI11 cannot check): prints "<tool>: <what>" and the usage of
/// `app` to stderr and returns 2.
int usage_error(const CLI::App& app, const std::string& what);

/// The usage lines of `app` ("usage: ..."), as --help prints them.
std::string usage(const CLI::App& app);

}  // namespace cutbox::cli
