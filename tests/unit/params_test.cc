// Tests of the generated parameter code (params_generated.h/.cc from
// config/params.toml) and of its host-side text (param_text.h).
//
// Everything is driven by the generated tables, so the tests cover every field
// and every rule of whatever the schema holds; only the DescribeGolden test
// names concrete fields and values (update it when those change in the schema).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <set>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "cutbox/params_generated.h"
#include "params/param_source.h"
#include "params/param_text.h"

namespace cutbox {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kU32Max = 4294967295.0;

bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

// All fields of p as doubles, for "p unchanged" comparisons.
std::vector<double> snapshot(const Params& p) {
  std::vector<double> v;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    v.push_back(param_get(p, i));
  }
  return v;
}

std::string errors_text(const ParamErrors& e, const Params& p) {
  std::string s;
  for (std::size_t i = 0; i < e.count; ++i) {
    s += "  " + describe(e.items[i], p) + "\n";
  }
  return s;
}

// Sets field i of a copy of the defaults to v; fails the test when param_set refuses.
Params defaults_with(std::size_t i, double v) {
  Params p = default_params();
  EXPECT_TRUE(param_set(p, i, v)) << kParamInfo[i].key << " = " << v;
  return p;
}

// Expects validate(p) to report exactly one error, of this kind for this field, and
// describe() to name the key, the value and the range.
void expect_single_field_error(const Params& p, std::size_t i, ParamError::Kind kind, double value) {
  const ParamInfo& info = kParamInfo[i];
  const ParamErrors e = validate(p);
  ASSERT_EQ(e.count, 1u) << info.key << " = " << value << "\n" << errors_text(e, p);
  EXPECT_EQ(e.items[0].kind, kind) << info.key;
  EXPECT_EQ(e.items[0].index, i) << info.key;
  EXPECT_EQ(param_error_subcode(e), 0x1000u | i) << info.key;
  const std::string text = describe(e.items[0], p);
  EXPECT_TRUE(contains(text, info.key)) << text;
  EXPECT_TRUE(contains(text, " = " + format_number(value) + " ")) << text;
  EXPECT_TRUE(contains(text, "[" + format_number(info.min) + ", " + format_number(info.max) + "]")) << text;
  EXPECT_EQ(describe_all(p), text + "\n");
}

// ---------------------------------------------------------------- tables and layout

TEST(Params, GeneratedLayout) {
  // A few fields by name: the struct members are the schema keys, typed by the schema.
  static_assert(std::is_same_v<decltype(Params::Loop::period_us), std::uint32_t>);
  static_assert(std::is_same_v<decltype(Params::Gains::K_x), double>);
  static_assert(std::is_same_v<decltype(Params::Trace::enable), bool>);
  static_assert(std::is_same_v<decltype(Params::limits), Params::Limits>);
  static_assert(std::is_trivially_copyable_v<Params>);
  static_assert(kParamCount > 0);
  static_assert(kParamSchemaVersion >= 1u);
  EXPECT_NE(kParamSchemaHash, 0u);

  Params p = default_params();
  ASSERT_TRUE(param_set(p, param_index("gains.K_x"), 123.5));
  EXPECT_EQ(p.gains.K_x, 123.5);
  ASSERT_TRUE(param_set(p, param_index("loop.period_us"), 2000.0));
  EXPECT_EQ(p.loop.period_us, 2000u);
  ASSERT_TRUE(param_set(p, param_index("trace.enable"), 1.0));
  EXPECT_TRUE(p.trace.enable);
}

TEST(Params, TablesAreConsistent) {
  std::set<std::string> keys;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const ParamInfo& info = kParamInfo[i];
    ASSERT_NE(info.key, nullptr);
    const std::string key = info.key;
    EXPECT_TRUE(keys.insert(key).second) << "duplicate key " << key;
    const std::size_t dot = key.find('.');
    EXPECT_TRUE(dot != std::string::npos && dot > 0 && dot + 1 < key.size() &&
                key.find('.', dot + 1) == std::string::npos)
        << key;
    ASSERT_NE(info.unit, nullptr);
    EXPECT_NE(std::string(info.unit), "") << key;
    ASSERT_NE(info.source, nullptr);
    ASSERT_NE(info.doc, nullptr);
    EXPECT_NE(std::string(info.doc), "") << key;
    EXPECT_TRUE(std::isfinite(info.min) && std::isfinite(info.max)) << key;
    EXPECT_LE(info.min, info.default_value) << key;
    EXPECT_LE(info.default_value, info.max) << key;
    switch (info.type) {
      case ParamType::kU32:
        for (const double v : {info.min, info.max, info.default_value}) {
          EXPECT_TRUE(v >= 0.0 && v <= kU32Max && std::trunc(v) == v) << key << " " << v;
        }
        break;
      case ParamType::kBool:
        EXPECT_EQ(info.min, 0.0) << key;
        EXPECT_EQ(info.max, 1.0) << key;
        EXPECT_TRUE(info.default_value == 0.0 || info.default_value == 1.0) << key;
        break;
      case ParamType::kF64:
        break;
    }
  }
  std::set<std::string> ids;
  for (const ParamRule& rule : kParamRules) {
    ASSERT_NE(rule.id, nullptr);
    EXPECT_TRUE(ids.insert(rule.id).second) << "duplicate rule " << rule.id;
    EXPECT_LT(rule.lhs, kParamCount) << rule.id;
    EXPECT_LT(rule.rhs, kParamCount) << rule.id;
    EXPECT_TRUE(std::isfinite(rule.lhs_scale) && std::isfinite(rule.rhs_scale)) << rule.id;
    ASSERT_NE(rule.doc, nullptr);
  }
}

// ---------------------------------------------------------------- defaults, get, set, index

TEST(Params, DefaultsValidateClean) {
  const Params p = default_params();
  const ParamErrors e = validate(p);
  EXPECT_EQ(e.count, 0u) << errors_text(e, p);
  EXPECT_EQ(param_error_subcode(e), 0u);
  EXPECT_EQ(describe_all(p), "");
}

TEST(Params, GetOfDefaultsEqualsTableDefaults) {
  const Params p = default_params();
  for (std::size_t i = 0; i < kParamCount; ++i) {
    EXPECT_EQ(param_get(p, i), kParamInfo[i].default_value) << kParamInfo[i].key;
  }
  EXPECT_TRUE(std::isnan(param_get(p, kParamCount)));
  EXPECT_TRUE(std::isnan(param_get(p, kParamCount + 1000)));
}

TEST(Params, SetWritesExactlyThatField) {
  // A value distinct from the default, representable in the field's type.
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const ParamInfo& info = kParamInfo[i];
    const double v = (info.type == ParamType::kBool) ? 1.0 - info.default_value : info.default_value + 1.0;
    Params p = default_params();
    std::vector<double> want = snapshot(p);
    ASSERT_TRUE(param_set(p, i, v)) << info.key;
    want[i] = v;
    EXPECT_EQ(snapshot(p), want) << info.key;
  }
}

TEST(Params, SetRefusesUnrepresentableValues) {
  const Params defaults = default_params();
  const std::vector<double> before = snapshot(defaults);
  std::size_t n_u32 = 0;
  std::size_t n_bool = 0;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const ParamInfo& info = kParamInfo[i];
    Params p = defaults;
    // Assigned from temporaries: GCC 12 at -O3 warns (-Wnonnull, a false positive
    // inside std::vector's copy-assignment) on `refused = {...}` into an empty vector.
    std::vector<double> refused;
    std::vector<double> accepted;
    switch (info.type) {
      case ParamType::kU32:
        ++n_u32;
        refused = std::vector<double>{1.5, -1.0, -0.5, 4294967296.0, 1e300, kNaN, kInf, -kInf};
        accepted = std::vector<double>{0.0, 1.0, kU32Max};
        break;
      case ParamType::kBool:
        ++n_bool;
        refused = std::vector<double>{2.0, 0.5, -1.0, kNaN, kInf};
        accepted = std::vector<double>{0.0, 1.0};
        break;
      case ParamType::kF64:
        accepted = std::vector<double>{kNaN, kInf, -kInf, -1e300, 1e-300};
        break;
    }
    for (const double v : refused) {
      EXPECT_FALSE(param_set(p, i, v)) << info.key << " = " << v;
      EXPECT_EQ(snapshot(p), before) << info.key << " = " << v;
    }
    for (const double v : accepted) {
      Params q = defaults;
      EXPECT_TRUE(param_set(q, i, v)) << info.key << " = " << v;
      const double got = param_get(q, i);
      EXPECT_TRUE(got == v || (std::isnan(v) && std::isnan(got))) << info.key << " = " << v;
    }
  }
  // The schema has at least one of each, so the two refusals the brief names are exercised.
  EXPECT_GT(n_u32, 0u);
  EXPECT_GT(n_bool, 0u);

  Params p = defaults;
  EXPECT_FALSE(param_set(p, kParamCount, 0.0));
  EXPECT_FALSE(param_set(p, kParamCount + 1, 0.0));
  EXPECT_EQ(snapshot(p), before);
}

TEST(Params, IndexRoundTripsEveryKey) {
  for (std::size_t i = 0; i < kParamCount; ++i) {
    EXPECT_EQ(param_index(kParamInfo[i].key), i) << kParamInfo[i].key;
    const std::string key = kParamInfo[i].key;
    EXPECT_EQ(param_index((key + "x").c_str()), kParamCount) << key;
    // Shortened by one it is not this key (it may be another: tare.max_Nm, tare.max_N).
    EXPECT_NE(param_index(key.substr(0, key.size() - 1).c_str()), i) << key;
  }
  EXPECT_EQ(param_index(""), kParamCount);
  EXPECT_EQ(param_index("no.such_key"), kParamCount);
  EXPECT_EQ(param_index(nullptr), kParamCount);
}

// ---------------------------------------------------------------- range errors

TEST(Params, EveryFieldBelowMin) {
  std::size_t tested = 0;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const ParamInfo& info = kParamInfo[i];
    if (info.type == ParamType::kBool || (info.type == ParamType::kU32 && info.min < 1.0)) {
      continue;  // nothing representable below the minimum
    }
    SCOPED_TRACE(info.key);
    const double v = info.min - 1.0;
    expect_single_field_error(defaults_with(i, v), i, ParamError::Kind::kBelowMin, v);
    ++tested;
  }
  EXPECT_GT(tested, 0u);
}

TEST(Params, EveryFieldAboveMax) {
  std::size_t tested = 0;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const ParamInfo& info = kParamInfo[i];
    if (info.type == ParamType::kBool || (info.type == ParamType::kU32 && info.max >= kU32Max)) {
      continue;  // nothing representable above the maximum
    }
    SCOPED_TRACE(info.key);
    const double v = info.max + 1.0;
    expect_single_field_error(defaults_with(i, v), i, ParamError::Kind::kAboveMax, v);
    ++tested;
  }
  EXPECT_GT(tested, 0u);
}

TEST(Params, EveryF64FieldNotFinite) {
  std::size_t tested = 0;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    const ParamInfo& info = kParamInfo[i];
    if (info.type != ParamType::kF64) {
      continue;
    }
    SCOPED_TRACE(info.key);
    for (const double v : {kNaN, kInf, -kInf}) {
      const Params p = defaults_with(i, v);
      expect_single_field_error(p, i, ParamError::Kind::kNotFinite, v);
      const ParamErrors e = validate(p);
      EXPECT_TRUE(contains(describe(e.items[0], p), "is not a finite number")) << describe(e.items[0], p);
    }
    ++tested;
  }
  EXPECT_GT(tested, 0u);
}

TEST(Params, SeveralErrorsEachFieldOnceInOrder) {
  // Two f64 fields, one NaN and one above max, plus a third below min: each reported once,
  // in field order, and the sub-code names the first.
  std::vector<std::size_t> f64;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    if (kParamInfo[i].type == ParamType::kF64) {
      f64.push_back(i);
    }
  }
  ASSERT_GE(f64.size(), 3u);
  Params p = default_params();
  ASSERT_TRUE(param_set(p, f64[2], kParamInfo[f64[2]].min - 1.0));
  ASSERT_TRUE(param_set(p, f64[0], kNaN));
  ASSERT_TRUE(param_set(p, f64[1], kParamInfo[f64[1]].max + 1.0));
  const ParamErrors e = validate(p);
  ASSERT_EQ(e.count, 3u) << errors_text(e, p);
  EXPECT_EQ(e.items[0].index, f64[0]);
  EXPECT_EQ(e.items[0].kind, ParamError::Kind::kNotFinite);
  EXPECT_EQ(e.items[1].index, f64[1]);
  EXPECT_EQ(e.items[1].kind, ParamError::Kind::kAboveMax);
  EXPECT_EQ(e.items[2].index, f64[2]);
  EXPECT_EQ(e.items[2].kind, ParamError::Kind::kBelowMin);
  EXPECT_EQ(param_error_subcode(e), 0x1000u | f64[0]);
  const std::string all = describe_all(p);
  EXPECT_EQ(all, describe(e.items[0], p) + "\n" + describe(e.items[1], p) + "\n" + describe(e.items[2], p) + "\n");
}

// ---------------------------------------------------------------- rules

// Candidate values for the field on one side of a rule: its min, max and default, and the
// values around where the rule turns (the other side's value carried over by the scales).
// NOLINTNEXTLINE(bugprone-easily-swappable-parameters): -Wconversion catches a swap
std::vector<double> rule_candidates(std::size_t field, double other_scaled, double own_scale) {
  const ParamInfo& info = kParamInfo[field];
  std::vector<double> c = {info.min, info.max, info.default_value};
  if (own_scale != 0.0) {
    const double eq = other_scaled / own_scale;
    if (info.type == ParamType::kF64) {
      c.insert(c.end(), {eq, std::nextafter(eq, kInf), std::nextafter(eq, -kInf), eq * (1.0 + 1e-9), eq * (1.0 - 1e-9),
                         eq + 1e-9, eq - 1e-9});
    } else {
      const double f = std::floor(eq);
      c.insert(c.end(), {f - 1.0, f, f + 1.0, f + 2.0});
    }
  }
  return c;
}

// Candidate (lhs, rhs) value pairs for rule r: each side over its candidates, computed
// against the other side's min, max and default.
std::vector<std::pair<double, double>> rule_candidate_pairs(std::size_t r) {
  const ParamRule& rule = kParamRules[r];
  std::vector<std::pair<double, double>> pairs;
  const ParamInfo& li = kParamInfo[rule.lhs];
  const ParamInfo& ri = kParamInfo[rule.rhs];
  for (const double rv : {ri.min, ri.max, ri.default_value}) {
    for (const double lv : rule_candidates(rule.lhs, rv * rule.rhs_scale, rule.lhs_scale)) {
      pairs.emplace_back(lv, rv);
    }
  }
  for (const double lv : {li.min, li.max, li.default_value}) {
    for (const double rv : rule_candidates(rule.rhs, lv * rule.lhs_scale, rule.rhs_scale)) {
      pairs.emplace_back(lv, rv);
    }
  }
  return pairs;
}

// Copy of the defaults with the rule's lhs and rhs set; false when either is refused.
bool set_rule_operands(std::size_t r, double lv, double rv, Params* out) {
  *out = default_params();
  return param_set(*out, kParamRules[r].lhs, lv) && param_set(*out, kParamRules[r].rhs, rv);
}

// Finds a parameter set, from the defaults by moving only the rule's lhs and rhs within
// their ranges, whose one and only error is rule r.
bool find_single_rule_violation(std::size_t r, Params* out) {
  for (const auto& [lv, rv] : rule_candidate_pairs(r)) {
    Params p{};
    if (!set_rule_operands(r, lv, rv, &p)) {
      continue;
    }
    const ParamErrors e = validate(p);
    if (e.count == 1 && e.items[0].kind == ParamError::Kind::kRule && e.items[0].index == r) {
      *out = p;
      return true;
    }
  }
  return false;
}

TEST(Params, EveryRuleViolatedAlone) {
  for (std::size_t r = 0; r < kParamRuleCount; ++r) {
    const ParamRule& rule = kParamRules[r];
    SCOPED_TRACE(rule.id);
    Params p{};
    ASSERT_TRUE(find_single_rule_violation(r, &p))
        << "no values of " << kParamInfo[rule.lhs].key << " and " << kParamInfo[rule.rhs].key
        << " within their ranges violate rule " << rule.id << " alone";
    const ParamErrors e = validate(p);
    EXPECT_EQ(param_error_subcode(e), 0x2000u | r);
    const std::string text = describe(e.items[0], p);
    EXPECT_TRUE(contains(text, std::string("rule ") + rule.id + " violated")) << text;
    EXPECT_TRUE(contains(text, kParamInfo[rule.lhs].key)) << text;
    EXPECT_TRUE(contains(text, kParamInfo[rule.rhs].key)) << text;
    EXPECT_TRUE(contains(text, "(" + format_number(param_get(p, rule.lhs)) + ")")) << text;
    EXPECT_TRUE(contains(text, "(" + format_number(param_get(p, rule.rhs)) + ")")) << text;
    EXPECT_TRUE(contains(text, std::string(": ") + rule.doc)) << text;
    EXPECT_EQ(describe_all(p), text + "\n");
  }
}

TEST(Params, EveryRuleAtItsBoundary) {
  // Where lhs * lhs_scale == rhs * rhs_scale exactly (and nothing else is wrong), a strict
  // rule (<, >) is violated and a non-strict one (<=, >=) holds.
  for (std::size_t r = 0; r < kParamRuleCount; ++r) {
    const ParamRule& rule = kParamRules[r];
    SCOPED_TRACE(rule.id);
    const bool strict = rule.op == ParamOp::kLt || rule.op == ParamOp::kGt;
    bool found = false;
    for (const auto& [lv, rv] : rule_candidate_pairs(r)) {
      Params p{};
      if (!set_rule_operands(r, lv, rv, &p) ||
          param_get(p, rule.lhs) * rule.lhs_scale != param_get(p, rule.rhs) * rule.rhs_scale) {
        continue;
      }
      const ParamErrors e = validate(p);
      bool others = false;
      bool this_rule = false;
      for (std::size_t k = 0; k < e.count; ++k) {
        const bool is_this = e.items[k].kind == ParamError::Kind::kRule && e.items[k].index == r;
        this_rule = this_rule || is_this;
        others = others || !is_this;
      }
      if (others) {
        continue;
      }
      found = true;
      EXPECT_EQ(this_rule, strict) << kParamInfo[rule.lhs].key << " = " << lv << ", " << kParamInfo[rule.rhs].key
                                   << " = " << rv;
    }
    EXPECT_TRUE(found) << "no in-range values put rule " << rule.id << " at equality";
  }
}

TEST(Params, RuleOverAnInvalidFieldIsNotReported) {
  // A field out of range that would also break a rule yields only the field error.
  for (std::size_t r = 0; r < kParamRuleCount; ++r) {
    const ParamRule& rule = kParamRules[r];
    const ParamInfo& li = kParamInfo[rule.lhs];
    Params p = default_params();
    if (!param_set(p, rule.lhs, kNaN)) {
      continue;  // only f64 fields can be NaN
    }
    const ParamErrors e = validate(p);
    ASSERT_GE(e.count, 1u) << rule.id;
    for (std::size_t k = 0; k < e.count; ++k) {
      EXPECT_FALSE(e.items[k].kind == ParamError::Kind::kRule &&
                   (kParamRules[e.items[k].index].lhs == rule.lhs || kParamRules[e.items[k].index].rhs == rule.lhs))
          << li.key << ": " << describe(e.items[k], p);
    }
  }
}

// ---------------------------------------------------------------- sub-code and text

TEST(Params, SubcodeEncoding) {
  ParamErrors e{};
  EXPECT_EQ(param_error_subcode(e), 0u);
  e.count = 2;
  e.items[0] = ParamError{ParamError::Kind::kBelowMin, 7};
  e.items[1] = ParamError{ParamError::Kind::kRule, 1};
  EXPECT_EQ(param_error_subcode(e), 0x1007u);
  e.items[0] = ParamError{ParamError::Kind::kAboveMax, 0};
  EXPECT_EQ(param_error_subcode(e), 0x1000u);
  e.items[0] = ParamError{ParamError::Kind::kNotFinite, 0x0ABC};
  EXPECT_EQ(param_error_subcode(e), 0x1ABCu);
  e.items[0] = ParamError{ParamError::Kind::kRule, 3};
  EXPECT_EQ(param_error_subcode(e), 0x2003u);
  e.items[0] = ParamError{ParamError::Kind::kRule, 0};
  EXPECT_EQ(param_error_subcode(e), 0x2000u);
}

TEST(ParamText, FormatNumber) {
  EXPECT_EQ(format_number(0.0), "0");
  EXPECT_EQ(format_number(1000.0), "1000");
  EXPECT_EQ(format_number(-3.0), "-3");
  EXPECT_EQ(format_number(0.1), "0.1");
  EXPECT_EQ(format_number(-0.9), "-0.9");
  EXPECT_EQ(format_number(0.1 + 0.2), "0.30000000000000004");
  EXPECT_EQ(format_number(1e-6), "1e-06");
  EXPECT_EQ(format_number(100000.0), "100000");
  EXPECT_EQ(format_number(4294967295.0), "4294967295");
  EXPECT_EQ(format_number(kNaN), "nan");
  EXPECT_EQ(format_number(-kNaN), "nan");
  EXPECT_EQ(format_number(kInf), "inf");
  EXPECT_EQ(format_number(-kInf), "-inf");
  for (const double v : {0.1, 1.0 / 3.0, 2.0 / 3.0, 1e-300, 5e-324, 1.7976931348623157e308, 123456789.123456789}) {
    EXPECT_EQ(std::strtod(format_number(v).c_str(), nullptr), v) << format_number(v);
  }
}

TEST(ParamText, DescribeGolden) {
  // Concrete schema values (config/params.toml); update with the schema.
  const std::size_t kx = param_index("gains.K_x");
  const std::size_t period = param_index("loop.period_us");
  const std::size_t omax = param_index("loop.overrun_max");
  const std::size_t dtmin = param_index("loop.dt_min_factor");
  ASSERT_LT(kx, kParamCount);
  ASSERT_LT(period, kParamCount);
  ASSERT_LT(omax, kParamCount);
  ASSERT_LT(dtmin, kParamCount);

  Params p = default_params();
  ASSERT_TRUE(param_set(p, kx, -3.0));
  EXPECT_EQ(describe_all(p), "gains.K_x = -3 is out of range [0, 5000] N/m\n");

  p = default_params();
  ASSERT_TRUE(param_set(p, dtmin, kNaN));
  EXPECT_EQ(describe_all(p), "loop.dt_min_factor = nan is not a finite number (allowed [0.1, 1])\n");

  p = default_params();
  ASSERT_TRUE(param_set(p, period, 100.0));
  EXPECT_EQ(describe_all(p), "loop.period_us = 100 is out of range [250, 20000] us\n");

  p = default_params();
  ASSERT_TRUE(param_set(p, omax, 1000.0));
  EXPECT_EQ(describe_all(p),
            "rule overrun_window violated: loop.overrun_max (1000) < loop.overrun_window (1000) is false: "
            "the missed-deadline bound must be below its window\n");

  p = default_params();
  ASSERT_TRUE(param_set(p, param_index("watchdog.master_timeout_ms"), 1.0));
  EXPECT_EQ(describe_all(p),
            "rule master_timeout_periods violated: watchdog.master_timeout_ms (1) * 1000 >= loop.period_us (1000) * 2 "
            "is false: the master timeout must span at least two periods\n");
}

TEST(ParamText, DescribeInvalidError) {
  const Params p = default_params();
  const ParamError bad_field{ParamError::Kind::kBelowMin, static_cast<std::uint16_t>(kParamCount)};
  EXPECT_TRUE(contains(describe(bad_field, p), "invalid parameter error")) << describe(bad_field, p);
  const ParamError bad_rule{ParamError::Kind::kRule, static_cast<std::uint16_t>(kParamRuleCount)};
  EXPECT_TRUE(contains(describe(bad_rule, p), "invalid parameter error")) << describe(bad_rule, p);
}

}  // namespace
}  // namespace cutbox

// ---------------------------------------------------------------- value names

namespace cutbox {
namespace {

TEST(ParamNames, ImageTargetIsNamed) {
  const std::size_t i = param_index("image.target");
  ASSERT_LT(i, kParamCount);
  ASSERT_EQ(kParamInfo[i].name_count, 2u);
  EXPECT_EQ(kParamInfo[i].max, 1.0) << "value range 0..names - 1";
  EXPECT_STREQ(param_value_name(i, 0.0), "cell");
  EXPECT_STREQ(param_value_name(i, 1.0), "emulator");
  EXPECT_EQ(param_value_name(i, 2.0), nullptr);
  EXPECT_EQ(param_value_name(i, 0.5), nullptr);
  EXPECT_EQ(param_name_value(i, "cell"), 0.0);
  EXPECT_EQ(param_name_value(i, "emulator"), 1.0);
  EXPECT_TRUE(std::isnan(param_name_value(i, "bench")));
  EXPECT_TRUE(std::isnan(param_name_value(i, nullptr)));
  EXPECT_TRUE(std::isnan(param_name_value(kParamCount, "cell")));
  // A field without names has none.
  const std::size_t period = param_index("loop.period_us");
  EXPECT_EQ(kParamInfo[period].names, nullptr);
  EXPECT_EQ(param_value_name(period, 0.0), nullptr);
  EXPECT_TRUE(std::isnan(param_name_value(period, "cell")));
}

TEST(ParamNames, SourceTakesTheNameOrTheNumber) {
  const SourceResult by_name = parse_param_source("[image]\ntarget = \"emulator\"\n", "t.toml");
  ASSERT_TRUE(by_name.ok()) << by_name.errors[0].message;
  EXPECT_EQ(by_name.params.image.target, 1u);
  const SourceResult by_number = parse_param_source("[image]\ntarget = 1\n", "t.toml");
  ASSERT_TRUE(by_number.ok());
  EXPECT_EQ(by_number.params.image.target, 1u);
  const SourceResult cell = parse_param_source("[image]\ntarget = \"cell\"\n", "t.toml");
  ASSERT_TRUE(cell.ok());
  EXPECT_EQ(cell.params.image.target, 0u);

  const SourceResult unknown = parse_param_source("[image]\ntarget = \"bench\"\n", "t.toml");
  ASSERT_EQ(unknown.errors.size(), 1u);
  EXPECT_EQ(unknown.errors[0].message,
            "t.toml:2: image.target = \"bench\" is not a name of its values (allowed [0, 1] (0 cell, 1 emulator))");
  const SourceResult out_of_range = parse_param_source("[image]\ntarget = 2\n", "t.toml");
  ASSERT_EQ(out_of_range.errors.size(), 1u);
  // A field without names takes no name.
  const SourceResult plain = parse_param_source("[loop]\nperiod_us = \"fast\"\n", "t.toml");
  ASSERT_EQ(plain.errors.size(), 1u);
  EXPECT_NE(plain.errors[0].message.find("expected a whole number"), std::string::npos) << plain.errors[0].message;
}

TEST(ParamNames, TheSchemaFileItselfIsASourceWithItsNames) {
  const SourceResult r = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/params.toml");
  ASSERT_TRUE(r.ok()) << r.errors[0].message;
  const SourceResult stale =
      parse_param_source("[image.target]\nnames = [\"cell\", \"bench\"]\ndefault = 0\n", "s.toml");
  ASSERT_EQ(stale.errors.size(), 1u);
  EXPECT_NE(stale.errors[0].message.find("image.target.names differs from the compiled schema"), std::string::npos);
}

}  // namespace
}  // namespace cutbox
