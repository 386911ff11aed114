#include "param_source.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <optional>
#include <string_view>
#include <utility>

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

#include "cutbox/envelope.h"
#include "cutbox/profiles.h"
#include "param_text.h"

namespace cutbox {
namespace {

constexpr double kU32Max = 4294967295.0;

struct Where {
  int line = 0;
  int column = 0;
};

Where where_of(const toml::source_region& r) {
  return Where{static_cast<int>(r.begin.line), static_cast<int>(r.begin.column)};
}

Where where_of(const toml::node& n) { return where_of(n.source()); }

// " unit", or "" for the dimensionless unit "1" (as param_text does).
std::string unit_suffix(const ParamInfo& info) {
  if (info.unit == nullptr || info.unit[0] == '\0' || std::strcmp(info.unit, "1") == 0) {
    return "";
  }
  return std::string(" ") + info.unit;
}

std::string range_text(const ParamInfo& info) {
  std::string names;
  for (std::size_t v = 0; v < info.name_count; ++v) {
    names += (v == 0 ? " (" : ", ");
    names += std::to_string(v) + " " + info.names[v];
    names += (v + 1 == info.name_count ? ")" : "");
  }
  return "[" + format_number(info.min) + ", " + format_number(info.max) + "]" + unit_suffix(info) + names;
}

const char* type_name(ParamType t) {
  switch (t) {
    case ParamType::kU32:
      return "u32";
    case ParamType::kF64:
      return "f64";
    case ParamType::kBool:
      return "bool";
  }
  return "?";
}

// What a TOML node is, for "is a <kind>" messages.
const char* kind_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::none:
      return "nothing";
    case toml::node_type::table:
      return "table";
    case toml::node_type::array:
      return "array";
    case toml::node_type::string:
      return "string";
    case toml::node_type::integer:
      return "integer";
    case toml::node_type::floating_point:
      return "float";
    case toml::node_type::boolean:
      return "bool";
    case toml::node_type::date:
      return "date";
    case toml::node_type::time:
      return "time";
    case toml::node_type::date_time:
      return "date-time";
  }
  return "value";
}

// "a <kind>" or "an <kind>".
std::string with_article(const toml::node& n) {
  const char* kind = kind_name(n);
  const bool vowel = std::strchr("aeiou", kind[0]) != nullptr;
  return std::string(vowel ? "an " : "a ") + kind;
}

// Short source-like text of a node's value for messages.
std::string value_text(const toml::node& n) {
  if (const auto* s = n.as_string()) {
    std::string v = s->get();
    if (v.size() > 40) {
      v.replace(37, std::string::npos, "...");
    }
    return "\"" + v + "\"";
  }
  if (const auto* i = n.as_integer()) {
    return std::to_string(i->get());
  }
  if (const auto* f = n.as_floating_point()) {
    return format_number(f->get());
  }
  if (const auto* b = n.as_boolean()) {
    return b->get() ? "true" : "false";
  }
  if (n.is_table()) {
    return "{...}";
  }
  if (n.is_array()) {
    return "[...]";
  }
  return std::string("<") + kind_name(n) + ">";
}

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) {
    row[j] = j;
  }
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      const std::size_t cost = (a[i - 1] == b[j - 1]) ? 0 : 1;
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + cost});
      diag = up;
    }
  }
  return row[b.size()];
}

// " (did you mean 'x'?)" for the closest candidate within distance 2, else "".
std::string suggestion(std::string_view word, const std::vector<std::string>& candidates) {
  std::size_t best = 3;
  const std::string* pick = nullptr;
  for (const std::string& c : candidates) {
    const std::size_t d = edit_distance(word, c);
    if (d < best) {
      best = d;
      pick = &c;
    }
  }
  return pick == nullptr ? std::string() : " (did you mean '" + *pick + "'?)";
}

std::string section_of(const char* key) {
  const char* dot = std::strchr(key, '.');
  return dot == nullptr ? std::string(key) : std::string(key, static_cast<std::size_t>(dot - key));
}

std::vector<std::string> all_sections() {
  std::vector<std::string> out;
  for (const ParamInfo& info : kParamInfo) {
    std::string s = section_of(info.key);
    if (std::find(out.begin(), out.end(), s) == out.end()) {
      out.push_back(std::move(s));
    }
  }
  return out;
}

std::vector<std::string> keys_of_section(const std::string& section) {
  std::vector<std::string> out;
  for (const ParamInfo& info : kParamInfo) {
    if (section_of(info.key) == section) {
      out.emplace_back(info.key + section.size() + 1);
    }
  }
  return out;
}

bool is_profile_field(std::size_t idx) {
  return std::find(kProfileFields.begin(), kProfileFields.end(), idx) != kProfileFields.end();
}

std::string profile_field_list() {
  std::string out;
  for (const std::uint16_t i : kProfileFields) {
    out += out.empty() ? "" : ", ";
    out += kParamInfo[i].key;
  }
  return out;
}

std::string dir_of(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  return slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
}

// False with *what ("open" or "read") and *err (errno) when the file cannot be read.
bool read_file(const std::string& path, std::string* text, const char** what, int* err) {
  errno = 0;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    *what = "open";
    *err = errno;
    return false;
  }
  char buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) {
    text->append(buf, n);
  }
  const bool read_error = std::ferror(f) != 0;
  *err = errno;
  std::fclose(f);
  if (read_error) {
    *what = "read";
    return false;
  }
  return true;
}

// Collects the errors of one source; see param_source.h for the contract. A
// profile source (profile_ true) starts from its image's values and takes only
// `name` and profile fields.
class Loader {
 public:
  explicit Loader(std::string name) : name_(std::move(name)) {}
  Loader(std::string name, const Params& base) : name_(std::move(name)), profile_(true) { result_.params = base; }

  SourceResult run(const std::string& text) {
    std::optional<toml::table> root = parse(text);
    if (root.has_value()) {
      walk_root(*root);
      check_fields();
      if (profile_ && !have_name_ && !saw_syntax_error()) {
        add_entry("name", Where{}, "a profile source needs name = \"...\" at the top");
      }
      if (!profile_) {
        load_profiles();
      }
    }
    std::stable_sort(entry_errors_.begin(), entry_errors_.end(), [](const SourceError& a, const SourceError& b) {
      // Unknown lines (0) after the known ones.
      const auto rank = [](const SourceError& e) { return std::make_pair(e.line == 0 ? INT32_MAX : e.line, e.column); };
      return rank(a) < rank(b);
    });
    result_.errors = std::move(entry_errors_);
    result_.errors.insert(result_.errors.end(), std::make_move_iterator(rule_errors_.begin()),
                          std::make_move_iterator(rule_errors_.end()));
    result_.errors.insert(result_.errors.end(), std::make_move_iterator(profile_errors_.begin()),
                          std::make_move_iterator(profile_errors_.end()));
    return std::move(result_);
  }

  const std::string& profile_name() const { return name_value_; }

 private:
  std::string prefix(Where w) const { return w.line > 0 ? name_ + ":" + std::to_string(w.line) + ": " : name_ + ": "; }

  void add(std::vector<SourceError>& to, std::string key, Where w, const std::string& text) {
    SourceError e;
    e.key = std::move(key);
    e.line = w.line;
    e.column = w.column;
    e.message = prefix(w) + text;
    to.push_back(std::move(e));
  }

  void add_entry(const std::string& key, Where w, const std::string& text) { add(entry_errors_, key, w, text); }

  std::optional<toml::table> parse(const std::string& text) {
#if TOML_EXCEPTIONS
    try {
      return toml::parse(std::string_view(text), std::string_view(name_));
    } catch (const toml::parse_error& err) {
      syntax_error(err);
      return std::nullopt;
    }
#else
    toml::parse_result res = toml::parse(std::string_view(text), std::string_view(name_));
    if (!res) {
      syntax_error(res.error());
      return std::nullopt;
    }
    return std::move(res).table();
#endif
  }

  void syntax_error(const toml::parse_error& err) {
    const Where w = where_of(err.source());
    std::string text = "TOML syntax error";
    if (w.column > 0) {
      text += " at column " + std::to_string(w.column);
    }
    text += ": ";
    text += err.description();
    if (err.description().find("redefine") != std::string_view::npos) {
      text += " (duplicate key or table)";
    }
    add_entry("", w, text);
  }

  bool saw_syntax_error() const {
    return std::any_of(entry_errors_.begin(), entry_errors_.end(),
                       [](const SourceError& e) { return e.message.find("TOML syntax error") != std::string::npos; });
  }

  // A profile source's name: [a-z][a-z0-9_-]*, at most kProfileNameSize bytes.
  void take_name(const toml::node& v) {
    const Where w = where_of(v);
    const auto* s = v.as_string();
    const std::string text = s != nullptr ? s->get() : std::string();
    bool ok = s != nullptr && !text.empty() && text.size() <= kProfileNameSize && text[0] >= 'a' && text[0] <= 'z';
    for (const char c : text) {
      ok = ok && ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-');
    }
    if (!ok) {
      add_entry("name", w,
                "name = " + value_text(v) + " is not a profile name ([a-z][a-z0-9_-]*, 1 to " +
                    std::to_string(kProfileNameSize) + " characters)");
    } else if (text == kProfile0Name) {
      add_entry("name", w, "name = \"default\" is profile 0's (the image's own values): pick another");
    }
    have_name_ = true;
    name_value_ = text;
  }

  // `profiles = ["a.toml", ...]`: the profile sources of this image, relative to
  // this file, into slots 1.. in order (after the fields: each starts from them).
  void take_profiles_list(const toml::node& v) {
    const auto* a = v.as_array();
    const bool strings =
        a != nullptr && std::all_of(a->begin(), a->end(), [](const toml::node& n) { return n.is_string(); });
    if (!strings) {
      add_entry("profiles", where_of(v), "profiles = " + value_text(v) + " must be an array of file names");
      return;
    }
    if (a->size() > kProfileSlots - 1) {
      add_entry("profiles", where_of(v),
                "profiles: " + std::to_string(a->size()) + " sources, the image holds at most " +
                    std::to_string(kProfileSlots - 1) + " besides profile 0");
      return;
    }
    for (const toml::node& n : *a) {
      profile_paths_.push_back(n.as_string()->get());
    }
    profiles_where_ = where_of(v);
  }

  void load_profiles() {
    std::vector<std::string> names;
    for (std::size_t i = 0; i < profile_paths_.size(); ++i) {
      const std::string& rel = profile_paths_[i];
      const std::string path = !rel.empty() && rel[0] == '/' ? rel : dir_of(name_) + rel;
      std::string text;
      const char* what = "";
      int err = 0;
      if (!read_file(path, &text, &what, &err)) {
        add(profile_errors_, "profiles", profiles_where_,
            "cannot " + std::string(what) + " profile source " + path + " (" + std::strerror(err) + ")");
        continue;
      }
      Loader sub(path, result_.params);
      SourceResult r = sub.run(text);
      const std::string& name = sub.profile_name();
      if (r.ok() && std::find(names.begin(), names.end(), name) != names.end()) {
        std::string msg = path;
        msg += ": name = \"";
        msg += name;
        msg += "\" is the name of an earlier profile";
        add(profile_errors_, "name", Where{}, msg);
        continue;
      }
      names.push_back(name);
      if (!r.ok()) {
        profile_errors_.insert(profile_errors_.end(), r.errors.begin(), r.errors.end());
        continue;
      }
      const ScaleViolation sv = check_scales(r.params.scaling.sigma, r.params.scaling.phi);
      if (sv != ScaleViolation::kNone) {
        add(profile_errors_, "scaling.sigma", Where{},
            path + ": scaling.sigma x scaling.phi = " + format_number(r.params.scaling.sigma) + " x " +
                format_number(r.params.scaling.phi) + " = " +
                format_number(r.params.scaling.sigma * r.params.scaling.phi) + " is above sp_max " +
                format_number(kEnvSigmaPhiMax) + " (CONTROL_SPEC 8)");
        continue;
      }
      set_profile(result_.params, i + 1, name.c_str(), r.params);
    }
  }

  void walk_root(const toml::table& root) {
    const std::vector<std::string> sections = all_sections();
    for (auto&& [k, v] : root) {
      const std::string key(k.str());
      const Where w = where_of(v);
      const bool known = std::find(sections.begin(), sections.end(), key) != sections.end();
      if (profile_ && key == "name" && !known) {
        take_name(v);
        continue;
      }
      if (!profile_ && key == "profiles" && !known) {
        take_profiles_list(v);
        continue;
      }
      if (!profile_ && key == "profile_fields" && !known) {
        // The schema's list (compiled in): it must be this build's.
        const auto* a = v.as_array();
        bool same = a != nullptr && a->size() == kProfileFieldCount;
        for (std::size_t i = 0; same && i < kProfileFieldCount; ++i) {
          const auto* s = (*a)[i].as_string();
          same = s != nullptr && s->get() == kParamInfo[kProfileFields[i]].key;
        }
        if (!same) {
          add_entry(key, w, "profile_fields differs from the compiled schema: rebuild, or fix the schema");
        }
        continue;
      }
      if (key == "schema_version" && !known) {
        const auto* i = v.as_integer();
        if (i == nullptr || i->get() != static_cast<std::int64_t>(kParamSchemaVersion)) {
          add_entry(key, w,
                    "schema_version = " + value_text(v) + " does not match this build's schema version " +
                        std::to_string(kParamSchemaVersion));
        }
        continue;
      }
      if (key == "rule" && !known) {
        // The schema's cross-field rules: compiled in, so only their shape is checked.
        const auto* a = v.as_array();
        if (a == nullptr || !a->is_array_of_tables()) {
          add_entry(key, w, "'rule' must be the schema's [[rule]] array of tables");
        }
        continue;
      }
      if (!known) {
        add_entry(key, w, "unknown section '" + key + "'" + suggestion(key, sections));
        continue;
      }
      const auto* section = v.as_table();
      if (section == nullptr) {
        add_entry(key, w, "section '" + key + "' must be a table, not " + with_article(v) + " (" + value_text(v) + ")");
        continue;
      }
      walk_section(key, *section);
    }
  }

  void walk_section(const std::string& section, const toml::table& table) {
    for (auto&& [k, v] : table) {
      const std::string full = section + "." + std::string(k.str());
      const std::size_t idx = param_index(full.c_str());
      if (idx >= kParamCount) {
        add_entry(full, where_of(v), "unknown key '" + full + "'" + suggestion(k.str(), keys_of_section(section)));
        continue;
      }
      if (profile_ && !is_profile_field(idx)) {
        add_entry(full, where_of(v), full + " is not a profile field (a profile sets " + profile_field_list() + ")");
        continue;
      }
      if (profile_ && v.is_table()) {
        add_entry(full, where_of(v), full + ": a profile source sets values ('" + std::string(k.str()) + " = ...')");
        continue;
      }
      if (const auto* entry = v.as_table()) {
        take_schema_entry(idx, *entry, where_of(v));
      } else {
        take_value(idx, v);
      }
    }
  }

  // A [section.key] table of the schema: checks it against the compiled schema and
  // takes its default.
  void take_schema_entry(std::size_t idx, const toml::table& entry, Where table_where) {
    const ParamInfo& info = kParamInfo[idx];
    const std::string key = info.key;
    const toml::node* def = nullptr;
    for (auto&& [k, v] : entry) {
      const std::string_view name = k.str();
      const Where w = where_of(v);
      if (name == "default") {
        def = &v;
      } else if (name == "type" || name == "unit") {
        const std::string expected = name == "type" ? type_name(info.type) : info.unit;
        const auto* s = v.as_string();
        if (s == nullptr || s->get() != expected) {
          std::string msg = key;
          msg += ".";
          msg += name;
          msg += " = ";
          msg += value_text(v);
          msg += " differs from the compiled schema (\"";
          msg += expected;
          msg += "\"): rebuild, or fix the schema";
          add_entry(key, w, msg);
        }
      } else if (name == "min" || name == "max") {
        const double expected = name == "min" ? info.min : info.max;
        std::optional<double> got;
        if (const auto* i = v.as_integer()) {
          got = static_cast<double>(i->get());
        } else if (const auto* f = v.as_floating_point()) {
          got = f->get();
        } else if (const auto* b = v.as_boolean()) {
          got = b->get() ? 1.0 : 0.0;
        }
        if (!got.has_value() || *got != expected) {
          add_entry(key, w,
                    key + "." + std::string(name) + " = " + value_text(v) + " differs from the compiled schema (" +
                        format_number(expected) + "): rebuild, or fix the schema");
        }
      } else if (name == "names") {
        const auto* arr = v.as_array();
        bool same = arr != nullptr && arr->size() == info.name_count;
        for (std::size_t i = 0; same && i < info.name_count; ++i) {
          const auto* s = (*arr)[i].as_string();
          same = s != nullptr && s->get() == info.names[i];
        }
        if (!same) {
          add_entry(key, w, key + ".names differs from the compiled schema: rebuild, or fix the schema");
        }
      } else if (name != "source" && name != "doc") {
        add_entry(key, w,
                  "unknown schema entry '" + key + "." + std::string(name) +
                      "' (expected type, unit, min, max, names, default, source, doc)");
      }
    }
    if (def == nullptr) {
      add_entry(key, table_where,
                key + " is a table without a 'default' entry (a value file sets '" + key.substr(key.find('.') + 1) +
                    " = <value>' under [" + section_of(info.key) + "])");
      bad_[idx] = true;
      return;
    }
    take_value(idx, *def);
  }

  void type_error(std::size_t idx, const toml::node& v, const char* expected) {
    const ParamInfo& info = kParamInfo[idx];
    add_entry(info.key, where_of(v),
              std::string(info.key) + " = " + value_text(v) + " is " + with_article(v) + ", expected " + expected +
                  (info.type == ParamType::kBool
                       ? std::string()
                       : " (" + std::string(type_name(info.type)) + ", allowed " + range_text(info) + ")"));
    bad_[idx] = true;
  }

  void take_value(std::size_t idx, const toml::node& v) {
    const ParamInfo& info = kParamInfo[idx];
    where_[idx] = where_of(v);
    double value = 0.0;
    switch (info.type) {
      case ParamType::kBool: {
        const auto* b = v.as_boolean();
        if (b == nullptr) {
          type_error(idx, v, "true or false");
          return;
        }
        value = b->get() ? 1.0 : 0.0;
        break;
      }
      case ParamType::kF64: {
        if (const auto* i = v.as_integer()) {
          value = static_cast<double>(i->get());
        } else if (const auto* f = v.as_floating_point()) {
          value = f->get();
        } else {
          type_error(idx, v, "a number");
          return;
        }
        break;
      }
      case ParamType::kU32: {
        if (const auto* i = v.as_integer()) {
          value = static_cast<double>(i->get());
        } else if (const auto* f = v.as_floating_point()) {
          value = f->get();
          if (!std::isfinite(value) || std::trunc(value) != value) {
            add_entry(info.key, where_[idx],
                      std::string(info.key) + " = " + value_text(v) + " is not a whole number (u32, allowed " +
                          range_text(info) + ")");
            bad_[idx] = true;
            return;
          }
        } else if (const auto* s = v.as_string(); s != nullptr && info.names != nullptr) {
          // A field with value names takes the name as well as the number.
          value = param_name_value(idx, s->get().c_str());
          if (std::isnan(value)) {
            add_entry(info.key, where_[idx],
                      std::string(info.key) + " = " + value_text(v) + " is not a name of its values (allowed " +
                          range_text(info) + ")");
            bad_[idx] = true;
            return;
          }
        } else {
          type_error(idx, v, info.names != nullptr ? "a whole number or a value name" : "a whole number");
          return;
        }
        if (value < 0.0 || value > kU32Max) {
          // Not storable: report the range here, validate() never sees it.
          add_entry(info.key, where_[idx],
                    std::string(info.key) + " = " + value_text(v) + " is out of range " + range_text(info));
          bad_[idx] = true;
          return;
        }
        break;
      }
    }
    if (!param_set(result_.params, idx, value)) {
      add_entry(info.key, where_[idx],
                std::string(info.key) + " = " + value_text(v) + " cannot be stored as " + type_name(info.type));
      bad_[idx] = true;
    }
  }

  // Range and rule checks of the resulting set, via the generated validate().
  void check_fields() {
    const Params& p = result_.params;
    const ParamErrors errors = validate(p);
    for (std::size_t i = 0; i < errors.count && i < errors.items.size(); ++i) {
      const ParamError& e = errors.items[i];
      if (e.kind == ParamError::Kind::kRule) {
        if (e.index >= kParamRuleCount) {
          continue;
        }
        const ParamRule& rule = kParamRules[e.index];
        if (bad_[rule.lhs] || bad_[rule.rhs]) {
          continue;  // that field's own error is the root cause
        }
        const Where w = where_[rule.lhs].line > 0 ? where_[rule.lhs] : where_[rule.rhs];
        add(rule_errors_, kParamInfo[rule.lhs].key, w, describe(e, p));
        continue;
      }
      if (e.index >= kParamCount || bad_[e.index]) {
        continue;
      }
      add_entry(kParamInfo[e.index].key, where_[e.index], describe(e, p));
      bad_[e.index] = true;
    }
  }

  std::string name_;
  bool profile_ = false;
  bool have_name_ = false;
  std::string name_value_;
  std::vector<std::string> profile_paths_;
  Where profiles_where_;
  SourceResult result_;
  std::vector<SourceError> entry_errors_;
  std::vector<SourceError> rule_errors_;
  std::vector<SourceError> profile_errors_;
  std::array<Where, kParamCount> where_{};  // source position of each field set, line 0 if not set
  std::array<bool, kParamCount> bad_{};     // field has an error of its own
};

}  // namespace

SourceResult parse_param_source(const std::string& text, const std::string& name) { return Loader(name).run(text); }

SourceResult load_param_source(const std::string& path) {
  const auto fail = [&path](const std::string& what, int err) {
    SourceResult r;
    SourceError e;
    e.message = path + ": " + what + (err != 0 ? std::string(" (") + std::strerror(err) + ")" : std::string());
    r.errors.push_back(std::move(e));
    return r;
  };
  std::string text;
  const char* what = "";
  int err = 0;
  if (!read_file(path, &text, &what, &err)) {
    return fail("cannot " + std::string(what) + " parameter file", err);
  }
  return parse_param_source(text, path);
}

}  // namespace cutbox
