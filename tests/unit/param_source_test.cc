// Tests of the TOML parameter sources (host_tools/params/param_source.h).
//
// The real schema file is found through the environment variable CUTBOX_SOURCE_DIR,
// else the CUTBOX_SOURCE_DIR compile definition (the repository root).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "cutbox/params_generated.h"
#include "params/param_source.h"

namespace cutbox {
namespace {

bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

std::string all_messages(const SourceResult& r) {
  std::string s;
  for (const SourceError& e : r.errors) {
    s += e.message + "\n";
  }
  return s;
}

// Field values of p, for exact whole-set comparisons.
std::vector<double> snapshot(const Params& p) {
  std::vector<double> v;
  for (std::size_t i = 0; i < kParamCount; ++i) {
    v.push_back(param_get(p, i));
  }
  return v;
}

std::size_t index_of(const char* key) {
  const std::size_t i = param_index(key);
  EXPECT_LT(i, kParamCount) << key;
  return i;
}

std::string source_dir() {
  if (const char* env = std::getenv("CUTBOX_SOURCE_DIR"); env != nullptr && env[0] != '\0') {
    return env;
  }
#ifdef CUTBOX_SOURCE_DIR
  return CUTBOX_SOURCE_DIR;
#else
  return "";
#endif
}

SourceResult parse(const std::string& text) { return parse_param_source(text, "test.toml"); }

// ----------------------------------------------------------------- good sources

TEST(ParamSource, EmptyTextGivesDefaults) {
  const SourceResult r = parse("");
  EXPECT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(snapshot(r.params), snapshot(default_params()));
}

TEST(ParamSource, SparseFileOverridesExactlyTheNamedFields) {
  const SourceResult r = parse(
      "# a sparse override\n"
      "[gains]\n"
      "K_x = 800.0\n"
      "D_a = 3          # an integer for an f64 is fine\n"
      "\n"
      "[loop]\n"
      "period_us = 500\n"
      "\n"
      "[trace]\n"
      "enable = true\n"
      "decimation = 10.0  # an integral float for a u32 is fine\n");
  ASSERT_TRUE(r.ok()) << all_messages(r);

  std::vector<double> expected = snapshot(default_params());
  expected[index_of("gains.K_x")] = 800.0;
  expected[index_of("gains.D_a")] = 3.0;
  expected[index_of("loop.period_us")] = 500.0;
  expected[index_of("trace.enable")] = 1.0;
  expected[index_of("trace.decimation")] = 10.0;
  EXPECT_EQ(snapshot(r.params), expected);
  EXPECT_EQ(r.params.gains.K_x, 800.0);
  EXPECT_EQ(r.params.loop.period_us, 500u);
  EXPECT_TRUE(r.params.trace.enable);
}

TEST(ParamSource, DottedKeysAndInlineTablesAreTheSameAsSections) {
  const SourceResult r = parse("gains.K_y = 111.0\nunicycle = { K_lm = 222.0 }\n");
  ASSERT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(r.params.gains.K_y, 111.0);
  EXPECT_EQ(r.params.unicycle.K_lm, 222.0);
}

TEST(ParamSource, CrLfLineEndsAreAccepted) {
  const SourceResult r = parse("[gains]\r\nK_z = 42.5\r\n");
  ASSERT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(r.params.gains.K_z, 42.5);
}

TEST(ParamSource, RealSchemaFileYieldsTheDefaultsExactly) {
  const std::string dir = source_dir();
  ASSERT_FALSE(dir.empty()) << "set CUTBOX_SOURCE_DIR to the repository root";
  const SourceResult r = load_param_source(dir + "/config/params.toml");
  ASSERT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(snapshot(r.params), snapshot(default_params()));
}

TEST(ParamSource, SchemaEntryTakesItsDefault) {
  const SourceResult r = parse(
      "schema_version = 1\n"
      "[gains.K_x]\n"
      "type = \"f64\"\n"
      "unit = \"N/m\"\n"
      "min = 0.0\n"
      "max = 5000.0\n"
      "default = 123.0\n"
      "source = \"test\"\n"
      "doc = \"test\"\n"
      "[[rule]]\n"
      "id = \"x\"\n");
  ASSERT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(r.params.gains.K_x, 123.0);
}

TEST(ParamSource, SchemaEntryThatDisagreesWithTheBuildIsReported) {
  const SourceResult r = parse("[gains.K_x]\ntype = \"u32\"\nmax = 1.0\ndefault = 1.0\n");
  ASSERT_EQ(r.errors.size(), 2u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "test.toml:2: gains.K_x.type")) << r.errors[0].message;
  EXPECT_TRUE(contains(r.errors[1].message, "test.toml:3: gains.K_x.max")) << r.errors[1].message;
}

TEST(ParamSource, SchemaEntryWithoutDefaultIsReported) {
  const SourceResult r = parse("[gains.K_x]\ntype = \"f64\"\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_EQ(r.errors[0].key, "gains.K_x");
  EXPECT_TRUE(contains(r.errors[0].message, "without a 'default'")) << r.errors[0].message;
}

TEST(ParamSource, WrongSchemaVersionIsReported) {
  const SourceResult r = parse("schema_version = 99\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "test.toml:1: schema_version = 99")) << r.errors[0].message;
}

// ----------------------------------------------------------------- single errors

TEST(ParamSource, UnknownKeyIsReportedWithItsLine) {
  const SourceResult r = parse("[gains]\nK_x = 1.0\nK_q = 2.0\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.key, "gains.K_q");
  EXPECT_EQ(e.line, 3);
  EXPECT_GT(e.column, 0);
  EXPECT_TRUE(contains(e.message, "test.toml:3: unknown key 'gains.K_q'")) << e.message;
  EXPECT_EQ(r.params.gains.K_x, 1.0);  // the good entry is still taken
}

TEST(ParamSource, UnknownKeySuggestsTheClosestOne) {
  const SourceResult r = parse("[gains]\nk_x = 1.0\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "did you mean 'K_x'")) << r.errors[0].message;
}

TEST(ParamSource, UnknownSectionIsReported) {
  const SourceResult r = parse("\n[gainz]\nK_x = 1.0\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_EQ(r.errors[0].key, "gainz");
  EXPECT_EQ(r.errors[0].line, 2);
  EXPECT_TRUE(contains(r.errors[0].message, "test.toml:2: unknown section 'gainz'")) << r.errors[0].message;
  EXPECT_TRUE(contains(r.errors[0].message, "did you mean 'gains'")) << r.errors[0].message;
}

TEST(ParamSource, SectionThatIsNotATableIsReported) {
  const SourceResult r = parse("gains = 3\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "section 'gains' must be a table")) << r.errors[0].message;
}

TEST(ParamSource, StringForANumberIsAWrongType) {
  const SourceResult r = parse("[gains]\nK_x = \"500\"\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.key, "gains.K_x");
  EXPECT_EQ(e.line, 2);
  EXPECT_TRUE(contains(e.message, "test.toml:2: gains.K_x = \"500\" is a string, expected a number")) << e.message;
  EXPECT_EQ(r.params.gains.K_x, default_params().gains.K_x);
}

TEST(ParamSource, NonBoolForABoolIsAWrongType) {
  const SourceResult r = parse("[trace]\nenable = 1\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "test.toml:2: trace.enable = 1 is an integer, expected true or false"))
      << r.errors[0].message;
}

TEST(ParamSource, BoolForANumberIsAWrongType) {
  const SourceResult r = parse("[loop]\nperiod_us = true\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "loop.period_us = true is a bool")) << r.errors[0].message;
}

TEST(ParamSource, NonIntegralFloatForAU32IsReported) {
  const SourceResult r = parse("[loop]\nperiod_us = 1000.5\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.key, "loop.period_us");
  EXPECT_EQ(e.line, 2);
  EXPECT_TRUE(contains(e.message, "test.toml:2: loop.period_us = 1000.5 is not a whole number")) << e.message;
  EXPECT_EQ(r.params.loop.period_us, default_params().loop.period_us);
}

TEST(ParamSource, OutOfRangeNamesKeyLineValueAndRangeWithUnit) {
  const SourceResult r = parse("# comment\n\n[gains]\nK_x = -3\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.key, "gains.K_x");
  EXPECT_EQ(e.line, 4);
  EXPECT_EQ(e.message, "test.toml:4: gains.K_x = -3 is out of range [0, 5000] N/m");
}

TEST(ParamSource, NegativeU32IsOutOfRangeNotAStorageError) {
  const SourceResult r = parse("[loop]\nperiod_us = -1\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_EQ(r.errors[0].message, "test.toml:2: loop.period_us = -1 is out of range [250, 20000] us");
}

TEST(ParamSource, NonFiniteIsReported) {
  const SourceResult r = parse("[gains]\nK_y = nan\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "test.toml:2: gains.K_y = nan is not a finite number"))
      << r.errors[0].message;
}

TEST(ParamSource, CrossFieldRuleViolationIsReported) {
  // overrun_max < overrun_window is a rule; both values are in range on their own.
  const SourceResult r = parse("[loop]\noverrun_window = 100\noverrun_max = 100\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.key, "loop.overrun_max");
  EXPECT_EQ(e.line, 3);
  EXPECT_TRUE(contains(e.message, "test.toml:3: rule overrun_window violated")) << e.message;
  EXPECT_TRUE(contains(e.message, "loop.overrun_max (100) < loop.overrun_window (100)")) << e.message;
}

TEST(ParamSource, RuleIsPlacedOnTheFieldTheSourceSet) {
  // Only the rhs of the rule is set here: the line is the rhs's.
  const SourceResult r = parse("[loop]\n\noverrun_window = 5\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_EQ(r.errors[0].line, 3);
  EXPECT_TRUE(contains(r.errors[0].message, "rule overrun_window violated")) << r.errors[0].message;
}

TEST(ParamSource, RuleOnAFieldWithItsOwnErrorIsNotRepeated) {
  const SourceResult r = parse("[loop]\noverrun_max = \"many\"\noverrun_window = 5\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_EQ(r.errors[0].key, "loop.overrun_max");
}

TEST(ParamSource, SyntaxErrorHasLineAndColumn) {
  const SourceResult r = parse("[gains]\nK_x = 1.0\nK_y = = 2\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.line, 3);
  EXPECT_GT(e.column, 0);
  EXPECT_TRUE(contains(e.message, "test.toml:3: TOML syntax error")) << e.message;
}

TEST(ParamSource, DuplicateKeyIsASyntaxError) {
  const SourceResult r = parse("[gains]\nK_x = 1.0\nK_x = 2.0\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  const SourceError& e = r.errors[0];
  EXPECT_EQ(e.line, 3);
  EXPECT_TRUE(contains(e.message, "test.toml:3: TOML syntax error")) << e.message;
  EXPECT_TRUE(contains(e.message, "duplicate")) << e.message;
}

TEST(ParamSource, DuplicateSectionIsASyntaxError) {
  const SourceResult r = parse("[gains]\nK_x = 1.0\n[gains]\nK_y = 2.0\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_EQ(r.errors[0].line, 3);
  EXPECT_TRUE(contains(r.errors[0].message, "TOML syntax error")) << r.errors[0].message;
}

TEST(ParamSource, ValueAndSchemaFormOfOneKeyIsADuplicate) {
  const SourceResult r = parse("[gains]\nK_x = 1.0\n[gains.K_x]\ndefault = 2.0\n");
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, "test.toml:3: TOML syntax error")) << r.errors[0].message;
}

// ----------------------------------------------------------------- many errors

TEST(ParamSource, AllErrorsAreReportedInLineOrderThenRules) {
  const SourceResult r = parse(
      "[workspace]\n"         // 1
      "x_min_m = 0.5\n"       // 2  rule workspace_x (x_min < x_max = 0.30) violated
      "[gains]\n"             // 3
      "K_z = \"stiff\"\n"     // 4  wrong type
      "K_x = 9000.0\n"        // 5  out of range
      "K_w = 1.0\n"           // 6  unknown key
      "[loop]\n"              // 7
      "period_us = 100.25\n"  // 8  not integral
      "[bogus]\n"             // 9  unknown section
      "a = 1\n");             // 10
  ASSERT_EQ(r.errors.size(), 6u) << all_messages(r);
  EXPECT_EQ(r.errors[0].line, 4);
  EXPECT_EQ(r.errors[0].key, "gains.K_z");
  EXPECT_EQ(r.errors[1].line, 5);
  EXPECT_EQ(r.errors[1].message, "test.toml:5: gains.K_x = 9000 is out of range [0, 5000] N/m");
  EXPECT_EQ(r.errors[2].line, 6);
  EXPECT_EQ(r.errors[2].key, "gains.K_w");
  EXPECT_EQ(r.errors[3].line, 8);
  EXPECT_EQ(r.errors[3].key, "loop.period_us");
  EXPECT_EQ(r.errors[4].line, 9);
  EXPECT_EQ(r.errors[4].key, "bogus");
  EXPECT_EQ(r.errors[5].line, 2);  // rules come last
  EXPECT_TRUE(contains(r.errors[5].message, "rule workspace_x violated")) << r.errors[5].message;
}

// ----------------------------------------------------------------- files

TEST(ParamSource, MissingFileIsOneErrorNamingThePath) {
  const SourceResult r = load_param_source("/nonexistent/dir/params.toml");
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].line, 0);
  EXPECT_TRUE(contains(r.errors[0].message, "/nonexistent/dir/params.toml: cannot open")) << r.errors[0].message;
}

TEST(ParamSource, FileMessagesUseThePath) {
  char name[] = "/tmp/param_source_test_XXXXXX";
  const int fd = mkstemp(name);
  ASSERT_GE(fd, 0);
  std::FILE* f = fdopen(fd, "w");
  ASSERT_NE(f, nullptr);
  std::fputs("[gains]\nK_a = 1.5\n\nK_b = 2\n", f);
  std::fclose(f);
  const SourceResult r = load_param_source(name);
  std::remove(name);
  ASSERT_EQ(r.errors.size(), 1u) << all_messages(r);
  EXPECT_TRUE(contains(r.errors[0].message, std::string(name) + ":4: unknown key 'gains.K_b'")) << r.errors[0].message;
  EXPECT_EQ(r.params.gains.K_a, 1.5);
}

// ----------------------------------------------------------------- constraint profiles (CONTROL_SPEC 8)

// A temporary directory with a main source naming `profiles`, and the profile files.
class ProfileFiles {
 public:
  ProfileFiles() {
    char tmpl[] = "/tmp/param_profiles_XXXXXX";
    const char* d = mkdtemp(tmpl);
    dir_ = d != nullptr ? d : "";
  }
  ~ProfileFiles() {
    for (const std::string& f : files_) {
      std::remove(f.c_str());
    }
    std::remove(dir_.c_str());
  }
  ProfileFiles(const ProfileFiles&) = delete;
  ProfileFiles& operator=(const ProfileFiles&) = delete;
  std::string write(const std::string& name, const std::string& text) {
    std::string path = dir_ + "/" + name;
    std::FILE* f = std::fopen(path.c_str(), "w");
    if (f != nullptr) {
      std::fputs(text.c_str(), f);
      std::fclose(f);
    }
    files_.push_back(path);
    return path;
  }

 private:
  std::string dir_;
  std::vector<std::string> files_;
};

TEST(ParamSource, ProfileSourcesLoadIntoTheSlotsInOrderFromTheImagesOwnValues) {
  ProfileFiles t;
  t.write("a.toml", "name = \"stiff\"\n[unicycle]\nK_lm = 800.0\nB_lm = 20.2\n");
  t.write("b.toml", "name = \"fine\"\n[scaling]\nsigma = 0.5\n");
  const std::string main = t.write("main.toml", "profiles = [\"a.toml\", \"b.toml\"]\n[unicycle]\nK_ls = 1200.0\n");
  const SourceResult r = load_param_source(main);
  ASSERT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(std::string(r.params.profile[0].name.data()), "stiff");
  EXPECT_EQ(std::string(r.params.profile[1].name.data()), "fine");
  EXPECT_EQ(r.params.profile[2].name[0], '\0');
  // Slot 1: its two values, the rest from this image (K_ls 1200, not the schema's 1000).
  EXPECT_EQ(r.params.profile[0].value[0], 800.0);
  EXPECT_EQ(r.params.profile[0].value[2], 1200.0);
  EXPECT_EQ(r.params.profile[1].value[9], 0.5);  // scaling.sigma
  EXPECT_EQ(r.params.unicycle.K_lm, 500.0) << "profile 0 keeps the image's own values";
}

TEST(ParamSource, ProfileSourceIsRefusedNamingItsFileFieldAndRange) {
  ProfileFiles t;
  t.write("bad.toml",
          "name = \"Bad Name\"\n[unicycle]\nK_lm = 6000.0\n[gains]\nK_x = 1.0\n[carlike]\nK_zm = { default = 1.0 }\n");
  const std::string main = t.write("main.toml", "profiles = [\"bad.toml\"]\n");
  const SourceResult r = load_param_source(main);
  const std::string m = all_messages(r);
  EXPECT_TRUE(contains(m, "bad.toml:1: name = \"Bad Name\" is not a profile name")) << m;
  EXPECT_TRUE(contains(m, "bad.toml:3: unicycle.K_lm = 6000 is out of range [0, 5000] N/m")) << m;
  EXPECT_TRUE(contains(m, "bad.toml:5: gains.K_x is not a profile field (a profile sets unicycle.K_lm,")) << m;
  EXPECT_TRUE(contains(m, "bad.toml:7: carlike.K_zm: a profile source sets values")) << m;
  EXPECT_EQ(r.params.profile[0].name[0], '\0') << "nothing of a refused profile is kept";
}

TEST(ParamSource, ProfileNamesMustBeUniqueAndNotDefaultAndScalesInsideSpMax) {
  ProfileFiles t;
  t.write("a.toml", "name = \"same\"\n");
  t.write("b.toml", "name = \"same\"\n");
  t.write("c.toml", "name = \"default\"\n");
  t.write("d.toml", "name = \"gainy\"\n[scaling]\nsigma = 2.0\nphi = 1.5\n");
  const SourceResult r = load_param_source(t.write("main.toml", "profiles = [\"a.toml\", \"b.toml\", \"c.toml\"]\n"));
  const std::string m = all_messages(r);
  EXPECT_TRUE(contains(m, "b.toml: name = \"same\" is the name of an earlier profile")) << m;
  EXPECT_TRUE(contains(m, "c.toml:1: name = \"default\" is profile 0's")) << m;
  const SourceResult s = load_param_source(t.write("main2.toml", "profiles = [\"d.toml\"]\n"));
  EXPECT_TRUE(contains(all_messages(s), "d.toml: scaling.sigma x scaling.phi = 2 x 1.5 = 3 is above sp_max 2"))
      << all_messages(s);
}

TEST(ParamSource, ProfileSourceMissingOrTooManyAreReported) {
  ProfileFiles t;
  const SourceResult r = load_param_source(t.write("main.toml", "profiles = [\"nope.toml\"]\n"));
  EXPECT_TRUE(contains(all_messages(r), "main.toml:1: cannot open profile source")) << all_messages(r);
  EXPECT_TRUE(contains(all_messages(r), "nope.toml (No such file or directory)")) << all_messages(r);
  const SourceResult s = parse("profiles = [\"a\", \"b\", \"c\", \"d\"]\n");
  EXPECT_TRUE(contains(all_messages(s), "profiles: 4 sources, the image holds at most 3")) << all_messages(s);
  const SourceResult u = parse("profiles = 3\n");
  EXPECT_TRUE(contains(all_messages(u), "must be an array of file names")) << all_messages(u);
}

TEST(ParamSource, ProfileSourcesShippedLoad) {
  const std::string dir = source_dir();
  ASSERT_FALSE(dir.empty());
  const SourceResult r = load_param_source(dir + "/config/params.toml");
  ASSERT_TRUE(r.ok()) << all_messages(r);
  EXPECT_EQ(std::string(r.params.profile[0].name.data()), "novice");
  EXPECT_EQ(std::string(r.params.profile[1].name.data()), "expert");
  const SourceResult e = load_param_source(dir + "/config/profiles/emulator.toml");
  ASSERT_TRUE(e.ok()) << all_messages(e);
  EXPECT_EQ(std::string(e.params.profile[1].name.data()), "expert");
}

}  // namespace
}  // namespace cutbox
