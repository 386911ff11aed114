#include "study/model_config.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <set>
#include <sstream>
#include <string_view>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wsign-conversion"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wold-style-cast"
#pragma GCC diagnostic ignored "-Wdouble-promotion"
#pragma GCC diagnostic ignored "-Wnull-dereference"
#pragma GCC diagnostic ignored "-Wswitch-enum"
#pragma GCC diagnostic ignored "-Wcast-align"
#include <toml++/toml.h>
#pragma GCC diagnostic pop

#include "data_dir.h"

namespace cutbox::study {

std::vector<ModelEntry> model_entries(ModelConfig* cfg) {
  std::vector<ModelEntry> e;
  const Rule P = Rule::kPositive;
  const Rule N = Rule::kNonNegative;
  const Rule F = Rule::kFinite;
  const Rule U = Rule::kUnitInterval;
  plant::MasterParams& m = cfg->master;
  plant::SlaveParams& s = cfg->slave;
  plant::ClayParams& c = cfg->clay;
  plant::PopulationParams& o = cfg->population;
  auto add = [&e](const char* key, const char* unit, Rule r, double* f) { e.push_back(ModelEntry{key, unit, r, f}); };
  add("master.mass_x_kg", "kg", P, &m.mass(0));
  add("master.mass_y_kg", "kg", P, &m.mass(1));
  add("master.mass_z_kg", "kg", P, &m.mass(2));
  add("master.inertia_yaw_kgm2", "kg*m^2", P, &m.mass(3));
  add("master.damping_x_Ns_per_m", "Ns/m", N, &m.damping(0));
  add("master.damping_y_Ns_per_m", "Ns/m", N, &m.damping(1));
  add("master.damping_z_Ns_per_m", "Ns/m", N, &m.damping(2));
  add("master.damping_yaw_Nms_per_rad", "Nms/rad", N, &m.damping(3));
  add("master.force_max_N", "N", P, &m.force_max_N);
  add("master.torque_max_Nm", "Nm", P, &m.torque_max_Nm);
  add("slave.mass_x_kg", "kg", P, &s.mass(0));
  add("slave.mass_y_kg", "kg", P, &s.mass(1));
  add("slave.mass_z_kg", "kg", P, &s.mass(2));
  add("slave.inertia_yaw_kgm2", "kg*m^2", P, &s.mass(3));
  add("slave.damping_x_Ns_per_m", "Ns/m", N, &s.damping(0));
  add("slave.damping_y_Ns_per_m", "Ns/m", N, &s.damping(1));
  add("slave.damping_z_Ns_per_m", "Ns/m", N, &s.damping(2));
  add("slave.damping_yaw_Nms_per_rad", "Nms/rad", N, &s.damping(3));
  add("slave.hold_K_x_N_per_m", "N/m", P, &s.hold_K(0));
  add("slave.hold_K_y_N_per_m", "N/m", P, &s.hold_K(1));
  add("slave.hold_K_z_N_per_m", "N/m", P, &s.hold_K(2));
  add("slave.hold_K_yaw_Nm_per_rad", "Nm/rad", P, &s.hold_K(3));
  add("slave.hold_D_x_Ns_per_m", "Ns/m", N, &s.hold_D(0));
  add("slave.hold_D_y_Ns_per_m", "Ns/m", N, &s.hold_D(1));
  add("slave.hold_D_z_Ns_per_m", "Ns/m", N, &s.hold_D(2));
  add("slave.hold_D_yaw_Nms_per_rad", "Nms/rad", N, &s.hold_D(3));
  add("slave.z_floor_m", "m", F, &s.z_floor_m);
  add("clay.size_x_m", "m", P, &c.size_x_m);
  add("clay.size_y_m", "m", P, &c.size_y_m);
  add("clay.thickness_m", "m", P, &c.thickness_m);
  add("clay.k_normal_N_per_m", "N/m", P, &c.k_normal_N_per_m);
  add("clay.c_normal_Ns_per_m", "Ns/m", N, &c.c_normal_Ns_per_m);
  add("clay.c_fwd_N_per_m", "N/m", N, &c.c_fwd_N_per_m);
  add("clay.b_fwd_Ns_per_m2", "Ns/m^2", N, &c.b_fwd_Ns_per_m2);
  add("clay.c_lat_Ns_per_m2", "Ns/m^2", N, &c.c_lat_Ns_per_m2);
  add("clay.c_lat_yield_N_per_m", "N/m", N, &c.c_lat_yield_N_per_m);
  add("clay.v_eps_mps", "m/s", P, &c.v_eps_mps);
  add("clay.blade_length_m", "m", P, &c.blade_length_m);
  add("clay.yaw_sweep", "1", U, &c.yaw_sweep);
  add("operator.delay_mean_s", "s", P, &o.delay_mean_s);
  add("operator.delay_sd_s", "s", N, &o.delay_sd_s);
  add("operator.lookahead_mean_m", "m", P, &o.lookahead_mean_m);
  add("operator.lookahead_sd_m", "m", N, &o.lookahead_sd_m);
  add("operator.speed_mean_mps", "m/s", P, &o.speed_mean_mps);
  add("operator.speed_sd_mps", "m/s", N, &o.speed_sd_mps);
  add("operator.depth_mean_m", "m", P, &o.depth_mean_m);
  add("operator.depth_sd_m", "m", N, &o.depth_sd_m);
  add("operator.K_hand_mean_N_per_m", "N/m", P, &o.K_hand_mean_N_per_m);
  add("operator.K_hand_sd_N_per_m", "N/m", N, &o.K_hand_sd_N_per_m);
  add("operator.hand_zeta_mean", "1", P, &o.hand_zeta_mean);
  add("operator.hand_zeta_sd", "1", N, &o.hand_zeta_sd);
  add("operator.K_yaw_mean_Nm_per_rad", "Nm/rad", P, &o.K_yaw_mean_Nm_per_rad);
  add("operator.K_yaw_sd_Nm_per_rad", "Nm/rad", N, &o.K_yaw_sd_Nm_per_rad);
  add("operator.heading_gain_mean_per_s", "1/s", P, &o.heading_gain_mean_per_s);
  add("operator.heading_gain_sd_per_s", "1/s", N, &o.heading_gain_sd_per_s);
  add("operator.tremor_mean_N", "N", N, &o.tremor_mean_N);
  add("operator.tremor_sd_N", "N", N, &o.tremor_sd_N);
  add("operator.tremor_hz_mean", "Hz", P, &o.tremor_hz_mean);
  add("operator.tremor_hz_sd", "Hz", N, &o.tremor_hz_sd);
  add("operator.drift_mean_N", "N", N, &o.drift_mean_N);
  add("operator.drift_sd_N", "N", N, &o.drift_sd_N);
  add("operator.spring_comp_mean", "1", U, &o.spring_comp_mean);
  add("operator.spring_comp_sd", "1", N, &o.spring_comp_sd);
  add("operator.K_depth_per_s", "1/s", P, &o.K_depth_per_s);
  add("operator.v_z_max_mps", "m/s", P, &o.v_z_max_mps);
  add("operator.w_max_radps", "rad/s", P, &o.w_max_radps);
  add("operator.wrist_tau_s", "s", P, &o.wrist_tau_s);
  add("operator.drift_hz_min", "Hz", P, &o.drift_hz_min);
  add("operator.drift_hz_max", "Hz", P, &o.drift_hz_max);
  add("operator.plunge_fraction", "1", U, &o.plunge_fraction);
  return e;
}

void derive(ModelConfig* cfg) {
  plant::ClayParams& c = cfg->clay;
  const double L = c.blade_length_m;
  // clay.h: yawing about the tip sweeps the blade sideways at r w, r in [0, L].
  c.c_yaw_Nms_per_rad_m = c.c_lat_Ns_per_m2 * L * L / 3.0;
  c.m_yaw_yield_Nm_per_m = c.c_lat_yield_N_per_m * L / 2.0;
  c.w_eps_radps = c.v_eps_mps / (L / 2.0);
}

namespace {

/// Concatenation without temporaries.
std::string cat(std::initializer_list<std::string_view> parts) {
  std::string out;
  for (const std::string_view p : parts) {
    out.append(p);
  }
  return out;
}

bool rule_ok(Rule r, double v) {
  if (!std::isfinite(v)) {
    return false;
  }
  switch (r) {
    case Rule::kPositive:
      return v > 0.0;
    case Rule::kNonNegative:
      return v >= 0.0;
    case Rule::kFinite:
      return true;
    case Rule::kUnitInterval:
      return v >= 0.0 && v <= 1.0;
  }
  return false;
}

const char* rule_text(Rule r) {
  switch (r) {
    case Rule::kPositive:
      return "must be > 0";
    case Rule::kNonNegative:
      return "must be >= 0";
    case Rule::kFinite:
      return "must be finite";
    case Rule::kUnitInterval:
      return "must be in [0, 1]";
  }
  return "?";
}

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

ModelConfig nan_config() {
  ModelConfig cfg;
  for (const ModelEntry& e : model_entries(&cfg)) {
    *e.field = std::numeric_limits<double>::quiet_NaN();
  }
  return cfg;
}

}  // namespace

ModelLoad parse_models(const std::string& text, const std::string& name) {
  ModelLoad out;
  out.config = nan_config();
  toml::table root;
#if TOML_EXCEPTIONS
  try {
    root = toml::parse(std::string_view(text), std::string_view(name));
  } catch (const toml::parse_error& err) {
    out.errors.push_back(name + ":" + std::to_string(err.source().begin.line) +
                         ": TOML syntax error: " + std::string(err.description()));
    return out;
  }
#else
  toml::parse_result res = toml::parse(std::string_view(text), std::string_view(name));
  if (!res) {
    out.errors.push_back(name + ":" + std::to_string(res.error().source().begin.line) +
                         ": TOML syntax error: " + std::string(res.error().description()));
    return out;
  }
  root = std::move(res).table();
#endif
  std::vector<ModelEntry> entries = model_entries(&out.config);
  std::set<std::string> known;
  for (const ModelEntry& e : entries) {
    known.insert(e.key);
  }
  // Unknown tables and keys.
  for (const auto& [tkey, tnode] : root) {
    const std::string table(tkey.str());
    const toml::table* t = tnode.as_table();
    if (t == nullptr) {
      out.errors.push_back(cat({name, ":", std::to_string(tnode.source().begin.line), ": ", table,
                                ": unknown top-level key (expected the tables master, slave, clay, operator)"}));
      continue;
    }
    for (const auto& [k, node] : *t) {
      const std::string key = cat({table, ".", k.str()});
      if (known.count(key) == 0) {
        out.errors.push_back(cat({name, ":", std::to_string(node.source().begin.line), ": ", key, ": unknown key"}));
      }
    }
  }
  for (const ModelEntry& e : entries) {
    const std::string key = e.key;
    const auto dot = key.find('.');
    const std::string table = key.substr(0, dot);
    const std::string leaf = key.substr(dot + 1);
    const toml::node* node = root[table][leaf].node();
    if (node == nullptr) {
      out.errors.push_back(cat({name, ": ", key, ": missing"}));
      continue;
    }
    const std::string where = cat({name, ":", std::to_string(node->source().begin.line), ": ", key, ": "});
    const toml::table* t = node->as_table();
    if (t == nullptr) {
      out.errors.push_back(where + "must be an inline table { value, unit, source, sensitivity }");
      continue;
    }
    bool ok = true;
    for (const auto& [f, fnode] : *t) {
      const std::string_view fk = f.str();
      if (fk != "value" && fk != "unit" && fk != "source" && fk != "sensitivity") {
        out.errors.push_back(cat({where, "unknown field '", fk, "'"}));
        ok = false;
      }
    }
    LoadedEntry le;
    le.key = key;
    const toml::node* v = t->get("value");
    if (v == nullptr) {
      out.errors.push_back(where + "value missing");
      ok = false;
    } else if (const auto* fv = v->as_floating_point()) {
      le.value = fv->get();
    } else if (const auto* iv = v->as_integer()) {
      le.value = static_cast<double>(iv->get());
    } else {
      out.errors.push_back(where + "value must be a number");
      ok = false;
    }
    const toml::node* u = t->get("unit");
    if (u == nullptr || !u->is_string()) {
      out.errors.push_back(where + "unit must be a string");
      ok = false;
    } else {
      le.unit = u->as_string()->get();
      if (le.unit != e.unit) {
        out.errors.push_back(cat({where, "unit is \"", le.unit, "\", expected \"", e.unit, "\""}));
        ok = false;
      }
    }
    const toml::node* src = t->get("source");
    if (src == nullptr || !src->is_string() || src->as_string()->get().empty()) {
      out.errors.push_back(where + "source must be a non-empty string");
      ok = false;
    } else {
      le.source = src->as_string()->get();
    }
    const toml::node* sens = t->get("sensitivity");
    if (sens == nullptr || !sens->is_boolean()) {
      out.errors.push_back(where + "sensitivity must be true or false");
      ok = false;
    } else {
      le.sensitivity = sens->as_boolean()->get();
    }
    if (ok && !rule_ok(e.rule, le.value)) {
      out.errors.push_back(cat({where, "value ", fmt(le.value), " ", rule_text(e.rule)}));
      ok = false;
    }
    if (ok) {
      *e.field = le.value;
    }
    out.entries.push_back(le);
  }
  if (out.ok()) {
    derive(&out.config);
  }
  return out;
}

ModelLoad load_models(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    ModelLoad out;
    out.errors.push_back(path + ": cannot read: " + std::strerror(errno));
    return out;
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_models(ss.str(), path);
}

bool apply_override(ModelLoad* load, const std::string& assignment, std::string* error) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    *error = "--set " + assignment + ": expected KEY=VALUE";
    return false;
  }
  const std::string key = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  std::vector<ModelEntry> entries = model_entries(&load->config);
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const ModelEntry& e = entries[i];
    if (key != e.key) {
      continue;
    }
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(text.c_str(), &end);
    if (text.empty() || end == nullptr || *end != '\0' || errno == ERANGE) {
      *error = cat({"--set ", key, ": '", text, "' is not a number"});
      return false;
    }
    if (!rule_ok(e.rule, v)) {
      *error = cat({"--set ", key, ": value ", text, " ", rule_text(e.rule)});
      return false;
    }
    *e.field = v;
    if (i < load->entries.size()) {
      load->entries[i].value = v;
    }
    derive(&load->config);
    return true;
  }
  *error = "--set " + key + ": unknown key";
  return false;
}

std::string default_models_path() {
  const char* env = std::getenv("CUTBOX_MODELS");
  if (env != nullptr && env[0] != '\0') {
    return env;
  }
  return paths::data_file("config/models.toml");
}

}  // namespace cutbox::study
