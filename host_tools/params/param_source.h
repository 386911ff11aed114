// Parameter sources: TOML text that sets the box's parameters (host side only:
// allocates, uses toml++ internally; toml++ is not part of this interface).
//
// Two forms are accepted, and may be mixed in one file:
//   values   [gains]            a sparse set: every key given sets that field,
//            K_x = 800.0        every field not given keeps its schema default;
//   schema   [gains.K_x]        an entry of config/params.toml itself: the field
//            default = 500.0    takes `default`. `type`, `unit`, `min`, `max`, `names`, when
//            ...                present, must agree with the compiled schema (a stale
//                               build or an edited schema is reported); `source` and
//                               `doc` are ignored.
// At top level, `schema_version` (must equal kParamSchemaVersion) and the schema's
// `[[rule]]` array (the rules are compiled in; it is ignored) are also accepted.
//
// Value types: f64 takes a TOML integer or float (nan/inf are taken and then
// reported by the range check); u32 takes an integer, or a float with an integral
// value, and a field with value names (`names` in the schema, e.g. image.target)
// also takes a name ("emulator"); bool takes only true/false.
//
// Errors are all collected; nothing stops at the first, except a TOML syntax error
// (toml++ cannot resume after one), which is then the only error reported.
// Duplicate keys and redefined tables are TOML syntax errors. Order of the report:
// errors of single entries (syntax, unknown section or key, wrong type, out of
// range) sorted by source line, then violated cross-field rules in schema order.
// A rule that involves a field which already has an error is not reported.
//
// Every message is one line: "<name>:<line>: <text>", or "<name>: <text>" when the
// line is unknown, e.g.
//   params.toml:12: gains.K_x = -3 is out of range [0, 5000] N/m
// The text of range and rule errors is describe() of param_text.h.
#pragma once

#include <string>
#include <vector>

#include "cutbox/params_generated.h"

namespace cutbox {

struct SourceError {
  std::string key;      ///< "section.key" concerned; a rule's lhs key; "" for syntax/file errors
  int line = 0;         ///< 1-based source line, 0 when unknown
  int column = 0;       ///< 1-based source column, 0 when unknown
  std::string message;  ///< full one-line message, "<name>:<line>: ..." (see above)
};

struct SourceResult {
  /// The defaults with every field the source set successfully. Meaningful as a
  /// whole only when ok().
  Params params = default_params();
  std::vector<SourceError> errors;
  bool ok() const { return errors.empty(); }
};

/// Reads the file at `path` and parses it as parse_param_source(text, path) does.
/// An unreadable file gives one error (line 0) naming the path and the reason.
SourceResult load_param_source(const std::string& path);

/// Parses TOML `text`; `name` (usually the file path) prefixes every message.
SourceResult parse_param_source(const std::string& text, const std::string& name);

}  // namespace cutbox
