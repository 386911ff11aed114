// Model constants of the study (docs/trial.md): every constant of the
// master, slave, clay and operator population in one TOML file,
// config/models.toml, each entry
//   key = { value = 1.0, unit = "N/m", source = "...", sensitivity = false }
// under the tables [master], [slave], [clay], [operator]. Keys are dotted
// "table.key" everywhere else (--set, --list-models, error messages).
//
// The file is the only source of these values for the study: the loader
// starts from a ModelConfig whose fields are all NaN and requires every key of
// the table (model_entries) in the file, so a field missing from the file, a
// key the table does not know, a wrong type (value not a number, unit or source
// not a string, sensitivity not a boolean), a unit other than the table's, or a
// value outside its rule (positive, non-negative, or any finite) is refused
// with the key's name. The plant structs' header defaults are not used by the
// study (a test checks that the loaded file fills every field).
//
// Derived fields (not keys): the clay's yaw terms are computed from the
// lateral terms and clay.blade_length_m as clay.h explains (c_yaw = c_lat L^2
// / 3, m_yaw_yield = c_lat_yield L / 2, w_eps = v_eps / (L / 2)), so a
// sensitivity run on c_lat moves them consistently.
// Host side: allocates, uses toml++ internally.
#pragma once

#include <string>
#include <vector>

#include "plant/clay.h"
#include "plant/master_device.h"
#include "plant/slave_robot.h"
#include "plant/study_operator.h"

namespace cutbox::study {

struct ModelConfig {
  plant::MasterParams master;
  plant::SlaveParams slave;
  plant::ClayParams clay;
  plant::PopulationParams population;
};

enum class Rule : unsigned char { kPositive, kNonNegative, kFinite, kUnitInterval };

struct ModelEntry {
  const char* key;   ///< "table.key"
  const char* unit;  ///< the unit the file must state
  Rule rule;
  double* field;  ///< into the ModelConfig the table was made for
};

/// The table of every key, pointing into *cfg.
std::vector<ModelEntry> model_entries(ModelConfig* cfg);

/// One entry as loaded (for --list-models and the manifest).
struct LoadedEntry {
  std::string key;
  double value = 0.0;
  std::string unit;
  std::string source;
  bool sensitivity = false;
};

struct ModelLoad {
  ModelConfig config;
  std::vector<LoadedEntry> entries;  ///< in table order
  std::vector<std::string> errors;   ///< each "FILE: key: what is wrong"
  bool ok() const { return errors.empty(); }
};

/// Loads and validates the file (see above), then derives the dependent fields.
ModelLoad load_models(const std::string& path);
ModelLoad parse_models(const std::string& text, const std::string& name);

/// Applies "key=value" overrides (after loading): false with *error naming
/// an unknown key, a malformed value or one outside the key's rule.
/// Re-derives the dependent fields.
bool apply_override(ModelLoad* load, const std::string& assignment, std::string* error);

/// Recomputes the derived clay fields from the loaded ones.
void derive(ModelConfig* cfg);

/// The default models file: $CUTBOX_MODELS, else <data dir>/config/models.toml
/// (rtos_shim/data_dir.h: the install's or the build tree's share/cutbox).
std::string default_models_path();

}  // namespace cutbox::study
