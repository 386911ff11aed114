// Where a tool takes its parameters from, one way for every tool: --params
// FILE (a TOML source), --image FILE (a compiled image) or --store FILE (the
// A/B store the box boots from), at most one; none gives the schema defaults.
// Each is loaded and validated as the box would (an image or a store that
// does not boot is refused, naming the file and the reason). Host side.
#pragma once

#include <string>

#include "cutbox/params_generated.h"

namespace CLI {
class App;
}

namespace cutbox::tools {

/// Where a tool takes its parameters from: at most one of the three is set
/// (none: the schema defaults).
struct ParamsChoice {
  std::string params_path;  ///< --params FILE: a TOML source
  std::string image_path;   ///< --image FILE: a compiled image (cutbox-param compile)
  std::string store_path;   ///< --store FILE: the A/B store the box boots from
};

/// Adds --params FILE, --image FILE and --store FILE to `app`, filling
/// *choice, each excluding the other two (CLI11 ->excludes(): giving two is a
/// usage error, "--params excludes --image"). `what` names whose parameters
/// they are in the help ("the box's", "the node's"; empty: none).
void add_params_options(CLI::App& app, ParamsChoice* choice, const std::string& what = "");

struct LoadedParams {
  Params params = default_params();
  std::string note;  ///< one line: "schema defaults", "source FILE", "image FILE (sequence N)", ...
};

/// Loads and validates the parameters. False with *error (one or more lines,
/// each naming the file and what is wrong) when they cannot be used, or when
/// more than one of the three is set (a caller not using add_params_options):
/// a tool never runs on defaults in place of a broken file.
bool load_params(const ParamsChoice& choice, LoadedParams* out, std::string* error);

}  // namespace cutbox::tools
