// cutbox-faults: the fault-injection matrix in simulated time (the rows of
// CONTROL_SPEC 7, the box's side). What a row runs and how it is judged:
// matrix.h; the rows, by fault family: rows.h; the reports: report.h.
//
// Exit 0 when no row fails, 1 when one fails (or a report cannot be written),
// 2 on a bad command line. --markdown writes docs/fault_matrix.md (table,
// date, commit, command).
#include <algorithm>
#include <cstdio>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "command_line.h"
#include "faults/matrix.h"
#include "faults/report.h"
#include "faults/rows.h"

namespace cutbox::faults {
namespace {

constexpr const char* kProg = "cutbox-faults";
constexpr const char* kSynopsis =
    "cutbox-faults [--markdown FILE] [--json FILE] [--only SUBSTRING] [--verbose]\n"
    "cutbox-faults --list [--only SUBSTRING]\n"
    "cutbox-faults --list-findings\n"
    "cutbox-faults --self-check";
constexpr const char* kDescription =
    "Runs the fault-injection matrix in simulated time: each row runs the real Box::step()\n"
    "with both device nodes on loopback CAN FD ports, injects one fault, and checks the\n"
    "fault raised and its latency, every command's limits, and that the box and the\n"
    "nodes are safe from the detection on. Prints the table; exit 1 if a row fails.";
constexpr const char* kFooter =
    "A row marked as a known finding (a hazard the box alone does not close) reports\n"
    "FINDING while it reproduces and fails once it no longer does.\n"
    "\n"
    "Exit status: 0 no row fails; 1 a row fails, a report cannot be written, or\n"
    "(--self-check) a planted violation is not caught; 2 usage error.\n"
    "Regenerate docs/fault_matrix.md: cutbox-faults --markdown docs/fault_matrix.md";

struct Options {
  std::string markdown;
  std::string json;
  std::string only;
  bool verbose = false;
  bool self_check = false;
  bool list = false;
  bool list_findings = false;
  std::string cmdline = kProg;  ///< as the markdown names it: the report options in the order given
};

// Parses argv into opt. Returns -1 to proceed, else the exit code.
int parse_args(int argc, char** argv, Options& opt) {
  auto app = cli::make_app(kProg, kSynopsis, kDescription, kFooter);
  CLI::Option* md = app->add_option("--markdown", opt.markdown, "Write the table as markdown (docs/fault_matrix.md)")
                        ->type_name("FILE");
  CLI::Option* json = app->add_option("--json", opt.json, "Write every row as JSON")->type_name("FILE");
  CLI::Option* only =
      app->add_option("--only", opt.only, "Only the rows whose name contains SUBSTRING")->type_name("SUBSTRING");
  app->add_flag("--verbose", opt.verbose, "Print each row's injection and note, and every failure");
  app->add_flag("--self-check", opt.self_check,
                "Show that the proofs catch a node ignoring HOLD, a command\n"
                "above its limit and a lunge (no row is run)");
  app->add_flag("--list", opt.list, "Print the row names, in table order, without running them");
  app->add_flag("--list-findings", opt.list_findings,
                "Print number and name of the known-finding rows, without\n"
                "running them");
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }
  const int modes = (opt.self_check ? 1 : 0) + (opt.list ? 1 : 0) + (opt.list_findings ? 1 : 0);
  if (modes > 1) {
    return cli::usage_error(*app, "--self-check, --list and --list-findings exclude each other");
  }
  if (modes == 1 && (md->count() > 0 || json->count() > 0)) {
    return cli::usage_error(*app, "--markdown and --json are for a run of the rows");
  }
  if ((opt.self_check || opt.list_findings) && only->count() > 0) {
    return cli::usage_error(*app, "--only is for a run of the rows or --list");
  }
  for (const CLI::Option* o : app->parse_order()) {
    if (o == md || o == json || o == only) {
      opt.cmdline += " " + o->get_name() + " " + o->as<std::string>();
    }
  }
  return -1;
}

/// The whole table: every family's rows in section order (the order
/// docs/hazard_log.md cites them by), each family's own order within a section.
std::vector<Row> table() {
  std::vector<Row> all;
  using Family = std::vector<Row> (*)();
  const Family families[] = {timing_rows, frame_rows, node_rows,    auth_rows,
                             param_rows,  limit_rows, request_rows, teleop_rows};
  for (const Family family : families) {
    std::vector<Row> rows = family();
    std::move(rows.begin(), rows.end(), std::back_inserter(all));
  }
  std::stable_sort(all.begin(), all.end(), [](const Row& a, const Row& b) { return a.section < b.section; });
  return all;
}

int run(const Options& opt) {
  if (opt.self_check) {
    return self_check();
  }
  const std::vector<Row> rows = table();
  if (opt.list_findings) {
    int n = 0;
    for (const Row& row : rows) {
      ++n;
      if (!row.finding.empty()) std::printf("%d\t%s\n", n, row.name.c_str());
    }
    return 0;
  }
  std::vector<Result> res;
  for (const Row& row : rows) {
    if (!opt.only.empty() && row.name.find(opt.only) == std::string::npos) {
      continue;
    }
    if (opt.list) {
      std::printf("%s\n", row.name.c_str());
      continue;
    }
    res.push_back(run_row(row));
  }
  if (opt.list) {
    return 0;
  }
  const std::size_t failed = print_table(res, opt.verbose);
  if (!opt.markdown.empty() && !write_markdown(opt.markdown, res, opt.cmdline)) {
    std::fprintf(stderr, "cutbox-faults: cannot write %s\n", opt.markdown.c_str());
    return 1;
  }
  if (!opt.json.empty() && !write_json(opt.json, res)) {
    std::fprintf(stderr, "cutbox-faults: cannot write %s\n", opt.json.c_str());
    return 1;
  }
  return failed == 0 ? 0 : 1;
}

}  // namespace
}  // namespace cutbox::faults

int main(int argc, char** argv) {
  cutbox::faults::Options opt;
  const int code = cutbox::faults::parse_args(argc, argv, opt);
  return code >= 0 ? code : cutbox::faults::run(opt);
}
