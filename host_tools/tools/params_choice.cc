// Where a tool takes its parameters from (params_choice.h).
#include "tools/params_choice.h"

#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cutbox/core.h"
#include "cutbox/param_image.h"
#include "param_store.h"
#include "params/param_source.h"
#include "params/param_text.h"

namespace cutbox::tools {
namespace {

/// The parameter errors of a decoded image or store, one line each.
bool check_valid(const std::string& what, const Params& p, std::string* error) {
  const std::string text = describe_all(p);
  if (text.empty()) {
    return true;
  }
  std::istringstream lines(text);
  std::string line;
  error->clear();
  while (std::getline(lines, line)) {
    error->append(what).append(": ").append(line).append("\n");
  }
  if (!error->empty() && error->back() == '\n') {
    error->pop_back();
  }
  return false;
}

const char* params_choice_conflict(const ParamsChoice& choice) noexcept {
  const int given = static_cast<int>(!choice.params_path.empty()) + static_cast<int>(!choice.image_path.empty()) +
                    static_cast<int>(!choice.store_path.empty());
  return given > 1 ? "--params, --image and --store exclude each other" : nullptr;
}

}  // namespace

void add_params_options(CLI::App& app, ParamsChoice* choice, const std::string& what) {
  const std::string whose = what.empty() ? "the" : what;
  CLI::Option* p =
      app.add_option("--params", choice->params_path, whose + " parameter source (TOML)")->type_name("FILE");
  CLI::Option* i = app.add_option("--image", choice->image_path, whose + " parameter image (cutbox-param compile)")
                       ->type_name("FILE");
  CLI::Option* s =
      app.add_option("--store", choice->store_path, whose + " parameter store (A/B, as the box boots from)")
          ->type_name("FILE");
  // "--params=" is a usage error, never the schema defaults in its place.
  const CLI::Validator named(
      [](const std::string& v) { return v.empty() ? std::string("needs a file name") : std::string(); }, "");
  p->check(named);
  i->check(named);
  s->check(named);
  p->excludes(i)->excludes(s);
  i->excludes(p)->excludes(s);
  s->excludes(p)->excludes(i);
}

bool load_params(const ParamsChoice& choice, LoadedParams* out, std::string* error) {
  if (const char* conflict = params_choice_conflict(choice)) {
    *error = conflict;
    return false;
  }
  out->params = default_params();
  out->note = "schema defaults";
  if (!choice.params_path.empty()) {
    const SourceResult r = load_param_source(choice.params_path);
    if (!r.ok()) {
      error->clear();
      for (const SourceError& e : r.errors) {
        *error += (error->empty() ? "" : "\n") + e.message;
      }
      return false;
    }
    out->params = r.params;
    out->note = "source " + choice.params_path;
    return true;
  }
  if (!choice.image_path.empty()) {
    std::vector<std::uint8_t> bytes;
    if (!read_image_file(choice.image_path, &bytes, error)) {
      return false;
    }
    std::uint32_t sequence = 0;
    const std::uint16_t why = decode_param_image(bytes.data(), bytes.size(), &out->params, &sequence);
    if (why != 0) {
      *error = choice.image_path + ": not a usable parameter image: " + describe_param_subcode(why).c_str();
      return false;
    }
    out->note = "image " + choice.image_path + " (sequence " + std::to_string(sequence) + ")";
    return check_valid(choice.image_path, out->params, error);
  }
  if (!choice.store_path.empty()) {
    const BootParams bp = load_boot_params(choice.store_path);
    if (bp.load_error != 0) {
      *error = choice.store_path + ": the store does not boot: " + describe_param_subcode(bp.load_error).c_str();
      return false;
    }
    out->params = bp.params;
    const std::string prefix = "parameters: ";
    out->note =
        "store " + (bp.message.compare(0, prefix.size(), prefix) == 0 ? bp.message.substr(prefix.size()) : bp.message);
    return check_valid(choice.store_path, out->params, error);
  }
  return true;
}

}  // namespace cutbox::tools
