// The command-line conventions of rtos_shim/command_line.h: what --help,
// --version and a usage error print, where, and the exit code main() returns.
#include "command_line.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "cutbox/params_generated.h"

namespace {

struct Result {
  int code;
  std::string out;
  std::string err;
};

struct Tool {
  std::unique_ptr<CLI::App> app =
      cutbox::cli::make_app("cutbox-x", "cutbox-x --mode T|U|C [--rate HZ]\ncutbox-x run FILE", "A tool for the test.",
                            "Exit status: 0 ok, 2 usage.");
  std::string mode;
  int rate = 1000;
  std::string file;
  std::string level = "info";
  std::vector<std::string> sets;
  CLI::App* run = nullptr;
  Tool() {
    app->add_option("--mode", mode, "Control mode")->check(CLI::IsMember({"T", "U", "C"}));
    app->add_option("--rate", rate, "Rate in Hz")->check(CLI::Range(1, 2000));
    run = cutbox::cli::add_subcommand(*app, "run", "cutbox-x run FILE", "Run a file.");
    run->add_option("FILE", file, "The file")->required();
    run->add_option("--level", level, "Log level");
    run->add_option("--set", sets, "KEY=VALUE, repeatable")->allow_extra_args(false);
  }
  Result parse(std::vector<const char*> args) {
    args.insert(args.begin(), "cutbox-x");
    testing::internal::CaptureStdout();
    testing::internal::CaptureStderr();
    const int code = cutbox::cli::parse(*app, static_cast<int>(args.size()), args.data());
    std::string out = testing::internal::GetCapturedStdout();
    std::string err = testing::internal::GetCapturedStderr();
    return {code, out, err};
  }
};

TEST(CommandLine, HelpGoesToStdoutWithTheSynopsisTheOptionsAndTheFooterAndExitsZero) {
  for (const char* flag : {"--help", "-h"}) {
    Tool t;
    const Result r = t.parse({flag});
    EXPECT_EQ(r.code, 0) << flag;
    EXPECT_EQ(r.err, "") << flag;
    EXPECT_EQ(r.out.rfind("usage: cutbox-x --mode T|U|C [--rate HZ]\n       cutbox-x run FILE\n", 0), 0U) << r.out;
    EXPECT_NE(r.out.find("--rate"), std::string::npos);
    EXPECT_NE(r.out.find("Exit status: 0 ok, 2 usage."), std::string::npos);
  }
}

TEST(CommandLine, ASubcommandsHelpShowsItsOwnSynopsis) {
  Tool t;
  const Result r = t.parse({"run", "--help"});
  EXPECT_EQ(r.code, 0);
  EXPECT_EQ(r.out.rfind("usage: cutbox-x run FILE\n", 0), 0U) << r.out;
}

TEST(CommandLine, VersionNamesTheToolTheCommitAndTheParameterSchema) {
  Tool t;
  const Result r = t.parse({"--version"});
  EXPECT_EQ(r.code, 0);
  char schema[32];
  std::snprintf(schema, sizeof schema, "0x%08X", static_cast<unsigned>(cutbox::kParamSchemaHash));
  EXPECT_EQ(r.out, cutbox::cli::version_text("cutbox-x") + "\n");
  EXPECT_EQ(r.out.rfind(std::string("cutbox-x ") + cutbox::cli::git_commit() + " ", 0), 0U) << r.out;
  EXPECT_NE(r.out.find(schema), std::string::npos) << r.out;
  EXPECT_STRNE(cutbox::cli::git_commit(), "");
}

TEST(CommandLine, OptionValuesAreTakenWithOrWithoutAnEqualsSign) {
  Tool a;
  EXPECT_EQ(a.parse({"--mode=U", "--rate", "500"}).code, -1);
  EXPECT_EQ(a.mode, "U");
  EXPECT_EQ(a.rate, 500);
  Tool b;
  EXPECT_EQ(b.parse({"--mode", "C", "--rate=250"}).code, -1);
  EXPECT_EQ(b.mode, "C");
  EXPECT_EQ(b.rate, 250);
}

TEST(CommandLine, AnOptionGivenTwiceTakesTheLastValueInTheToolAndItsSubcommands) {
  Tool a;
  EXPECT_EQ(a.parse({"--mode", "T", "--rate=10", "--mode=C", "--rate", "20"}).code, -1);
  EXPECT_EQ(a.mode, "C");
  EXPECT_EQ(a.rate, 20);
  Tool b;
  EXPECT_EQ(b.parse({"run", "--level", "debug", "f", "--level=warn"}).code, -1);
  EXPECT_EQ(b.level, "warn");
  EXPECT_EQ(b.file, "f");
  Tool c;  // every value given is checked, the first as the last
  EXPECT_EQ(c.parse({"--rate", "10", "--rate", "0"}).code, 2);
  Tool d;
  EXPECT_EQ(d.parse({"--mode", "X", "--mode", "T"}).code, 2);
}

TEST(CommandLine, ARepeatableOptionKeepsEveryValueAndAStrayPositionalIsStillAnError) {
  Tool a;
  EXPECT_EQ(a.parse({"run", "f", "--set", "a=1", "--set=b=2", "--set", "c=3"}).code, -1);
  EXPECT_EQ(a.sets, (std::vector<std::string>{"a=1", "b=2", "c=3"}));
  Tool b;
  EXPECT_EQ(b.parse({"run", "f", "g"}).code, 2);
}

TEST(CommandLine, UsageErrorsGoToStderrNamingTheProblemWithTheUsageAndExitTwo) {
  const std::vector<std::vector<const char*>> bad = {{"--bogus"},        {"--mode", "X"}, {"--rate", "0"},
                                                     {"--rate", "fast"}, {"--mode"},      {"stray"}};
  for (const auto& args : bad) {
    Tool t;
    const Result r = t.parse(args);
    EXPECT_EQ(r.code, 2) << args[0];
    EXPECT_EQ(r.out, "") << args[0];
    EXPECT_EQ(r.err.rfind("cutbox-x: ", 0), 0U) << r.err;
    EXPECT_NE(r.err.find("usage: cutbox-x --mode T|U|C [--rate HZ]\n"), std::string::npos) << r.err;
  }
  Tool t;
  const Result r = t.parse({"--rate", "0"});
  EXPECT_NE(r.err.find("--rate"), std::string::npos) << r.err;  // names the option
}

TEST(CommandLine, AUsageErrorInsideASubcommandShowsThatSubcommandsUsage) {
  Tool t;
  const Result r = t.parse({"run"});
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("FILE"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("usage: cutbox-x run FILE\n"), std::string::npos) << r.err;
}

TEST(CommandLine, ASecondCommandWordIsAUsageError) {
  Tool t;
  cutbox::cli::add_subcommand(*t.app, "show", "cutbox-x show", "Show.");
  const Result r = t.parse({"run", "f", "show"});
  EXPECT_EQ(r.code, 2) << r.err;
}

TEST(CommandLine, AUsageErrorFoundAfterParsingPrintsLikeOneCLI11Found) {
  Tool t;
  ASSERT_EQ(t.parse({"run", "f"}).code, -1);
  testing::internal::CaptureStderr();
  EXPECT_EQ(cutbox::cli::usage_error(*t.run, "--a and --b conflict"), 2);
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_EQ(err.rfind("cutbox-x: --a and --b conflict\nusage: cutbox-x run FILE\n", 0), 0U) << err;
}

}  // namespace
