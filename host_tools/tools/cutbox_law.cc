// cutbox-law: evaluates one control law of CONTROL_SPEC section 3 offline, on CSV
// (stdin -> stdout), so users can compare the laws with their own models.
//
// No supervisor, no engage ramp, no limits: the raw cutbox::Law output. Row 0 is the
// engage instant (registration and law reset), then evaluated as the first cycle;
// each later row is one cycle. See kFooter for the full contract; the CSV reading
// and writing (no allocation per row) is in law_csv.h.
#include <algorithm>
#include <array>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "command_line.h"
#include "cutbox/core_io.h"
#include "cutbox/envelope.h"
#include "cutbox/law.h"
#include "cutbox/params_generated.h"
#include "law_csv.h"
#include "tools/params_choice.h"

namespace cutbox {
namespace {

using law_csv::kInputColumns;
using law_csv::kInputCount;
using law_csv::kProg;

constexpr const char* kSynopsis =
    "cutbox-law --mode T|U|C [--sigma S] [--phi F] [--params FILE | --image FILE | --store FILE] < input.csv > "
    "output.csv";

constexpr const char* kDescription =
    "Evaluates one control law of the cutting box (CONTROL_SPEC section 3) alone:\n"
    "no supervisor, no engage ramp, no saturation or rate limits, no fault checks.\n"
    "\n"
    "Parameters: --params FILE, a TOML source (a sparse values file such as\n"
    "\"[gains] K_x = 800\", or the schema config/params.toml itself), --image FILE or\n"
    "--store FILE; default the schema's. Every error of the file is printed; exit 1.\n"
    "\n"
    "Scales (CONTROL_SPEC 8): --sigma, slave travel per master travel (translation\n"
    "only, yaw 1:1), and --phi, master feedback per environment force; default 1\n"
    "(the 1:1 mapping, bit for bit). Inside the envelope: sigma in [0.1, 2], phi in\n"
    "[0.1, 5], sigma x phi <= 2; outside it is a usage error (exit 2).";

constexpr const char* kFooter =
    "Input (stdin): CSV with a header line naming exactly these 21 columns, in any order:\n"
    "  t                    time [s] (copied to the output; the laws do not use dt)\n"
    "  pm_x,pm_y,pm_z,pm_a  master pose [m, m, m, rad]\n"
    "  vm_x,vm_y,vm_z,vm_a  master velocity [m/s, m/s, m/s, rad/s]\n"
    "  ps_x,ps_y,ps_z,ps_a  slave pose\n"
    "  vs_x,vs_y,vs_z,vs_a  slave velocity\n"
    "  fe_x,fe_y,fe_z,me_a  wrench of the environment ON the blade [N, N, N, Nm]\n"
    "All in the base frame F_b, SI units; yaw is the angle about +z_b. A missing,\n"
    "duplicated or unknown column is an error. Fields may be surrounded by spaces;\n"
    "CRLF line ends and trailing blank lines are accepted. At least one data row.\n"
    "Numbers: decimal or exponent notation; nan and inf are accepted as numbers and\n"
    "the law is evaluated on them (the output then shows nan/inf: the box itself\n"
    "would fault on a non-finite value, this tool does not check).\n"
    "\n"
    "Yaw: the box unwraps the device yaw (devices report (-pi, pi]) before the law\n"
    "sees it. This tool does NOT unwrap: it takes pm_a and ps_a as given, so give\n"
    "them continuous (a jump of 2 pi is a real 2 pi turn to the C law's pivot).\n"
    "\n"
    "Row 0 is the engage instant: the registration offset o = p_s - p_m (yaw wrapped)\n"
    "is captured and the law's state reset from row 0's poses; row 0 is then\n"
    "evaluated as the first cycle (zero displacement). Each later row is one cycle;\n"
    "per-cycle displacements are the differences between consecutive rows.\n"
    "\n"
    "Output (stdout): CSV, header t,fm_x,fm_y,fm_z,mm_a,fs_x,fs_y,fs_z,ms_a\n"
    "  fm_* / mm_a  master wrench tau_m = tau_c + tau_nc [N, N, N, Nm]\n"
    "  fs_* / ms_a  slave wrench tau_s\n"
    "one row per input row, every number with 17 significant digits (%.17g), so\n"
    "it reads back as the exact double.\n"
    "\n"
    "Exit status: 0 success; 1 bad input (the message names the line and column)\n"
    "or bad parameter file; 2 usage error. Output is streamed: on a bad input row\n"
    "the rows before it have already been written.";

struct Options {
  Mode mode = Mode::kNone;
  Scales scales;
  tools::ParamsChoice params;
};

// The usage error for scales outside the envelope, naming the bound; "" inside.
std::string scales_problem(const Scales& s) {
  char buf[160];
  switch (check_scales(s.sigma, s.phi)) {
    case ScaleViolation::kNone:
      return {};
    case ScaleViolation::kSigma:
      std::snprintf(buf, sizeof buf, "--sigma %g is outside the envelope [%g, %g]", s.sigma, kEnvSigmaMin,
                    kEnvSigmaMax);
      break;
    case ScaleViolation::kPhi:
      std::snprintf(buf, sizeof buf, "--phi %g is outside the envelope [%g, %g]", s.phi, kEnvPhiMin, kEnvPhiMax);
      break;
    case ScaleViolation::kProduct:
      std::snprintf(buf, sizeof buf, "--sigma %g x --phi %g = %g is above the envelope's sigma x phi <= %g", s.sigma,
                    s.phi, s.sigma * s.phi, kEnvSigmaPhiMax);
      break;
  }
  return buf;
}

// Parses argv into opt. Returns -1 to proceed, else the exit code.
int parse_args(int argc, char** argv, Options& opt) {
  auto app = cli::make_app(kProg, kSynopsis, kDescription, kFooter);
  std::string mode;
  app->add_option("--mode", mode, "T (teleoperation), U (unicycle) or C (car-like). Required.")
      ->type_name("M")
      ->check(CLI::Validator(
          [](const std::string& v) {
            return v == "T" || v == "U" || v == "C" ? std::string() : "invalid --mode '" + v + "' (expected T, U or C)";
          },
          ""));
  app->add_option("--sigma", opt.scales.sigma, "motion scale: slave travel per master travel (default 1)")
      ->type_name("S");
  app->add_option("--phi", opt.scales.phi, "force scale: master feedback per environment force (default 1)")
      ->type_name("F");
  tools::add_params_options(*app, &opt.params, "the box's");
  const int code = cli::parse(*app, argc, argv);
  if (code >= 0) {
    return code;
  }
  if (mode.empty()) {
    return cli::usage_error(*app, "missing --mode");
  }
  const std::string problem = scales_problem(opt.scales);
  if (!problem.empty()) {
    return cli::usage_error(*app, problem);
  }
  opt.mode = mode == "T" ? Mode::kT : mode == "U" ? Mode::kU : Mode::kC;
  return -1;
}

using law_csv::NumberStatus;
using law_csv::parse_number;
using law_csv::shown;
using law_csv::trim;

LawInput make_input(const std::array<double, kInputCount>& v) {
  LawInput in;
  in.p_m = Vec4(v[1], v[2], v[3], v[4]);
  in.v_m = Vec4(v[5], v[6], v[7], v[8]);
  in.p_s = Vec4(v[9], v[10], v[11], v[12]);
  in.v_s = Vec4(v[13], v[14], v[15], v[16]);
  in.tau_e = Vec4(v[17], v[18], v[19], v[20]);
  return in;
}

int run(const Options& opt) {
  tools::LoadedParams loaded;
  std::string error;
  if (!tools::load_params(opt.params, &loaded, &error)) {
    std::size_t lines = 0;
    std::size_t from = 0;
    while (from <= error.size()) {
      const std::size_t to = std::min(error.find('\n', from), error.size());
      std::fprintf(stderr, "%s: %s\n", kProg, error.substr(from, to - from).c_str());
      ++lines;
      from = to + 1;
    }
    std::fprintf(stderr, "%s: %zu error(s) in the parameters (%s)\n", kProg, lines,
                 !opt.params.params_path.empty()  ? opt.params.params_path.c_str()
                 : !opt.params.image_path.empty() ? opt.params.image_path.c_str()
                                                  : opt.params.store_path.c_str());
    return 1;
  }
  const Params& params = loaded.params;

  law_csv::LineReader reader(stdin);
  law_csv::OutputBuffer out(stdout);
  std::string_view line;
  std::size_t line_no = 0;

  if (!reader.next(line)) {
    std::fprintf(stderr, "%s: %s\n", kProg,
                 reader.read_error() ? "error reading standard input" : "line 1: no header line (empty input)");
    return 1;
  }
  line_no = 1;
  std::vector<std::size_t> slot_of_field;
  if (!law_csv::parse_header(line, slot_of_field)) {
    return 1;
  }
  const std::size_t field_count = slot_of_field.size();

  Law law;
  std::array<double, kInputCount> values{};
  std::size_t rows = 0;
  std::size_t blank_line = 0;  // first blank line not yet followed by data, 0 if none

  while (reader.next(line)) {
    ++line_no;
    if (trim(line).empty()) {
      if (blank_line == 0) {
        blank_line = line_no;
      }
      continue;
    }
    if (blank_line != 0) {
      std::fprintf(stderr, "%s: line %zu: empty line (only trailing blank lines are allowed)\n", kProg, blank_line);
      out.finish();
      return 1;
    }
    const std::size_t fields = static_cast<std::size_t>(std::count(line.begin(), line.end(), ',')) + 1;
    if (fields != field_count) {
      std::fprintf(stderr, "%s: line %zu: %zu fields, expected %zu as in the header\n", kProg, line_no, fields,
                   field_count);
      out.finish();
      return 1;
    }
    std::string_view rest = line;
    for (std::size_t f = 0; f < field_count; ++f) {
      const std::size_t comma = rest.find(',');
      const std::string_view text = trim(rest.substr(0, comma));
      rest.remove_prefix(comma == std::string_view::npos ? rest.size() : comma + 1);
      const std::size_t slot = slot_of_field[f];
      const NumberStatus status = parse_number(text, values[slot]);
      if (status != NumberStatus::kOk) {
        std::fprintf(stderr, "%s: line %zu, column %.*s: '%s' %s\n", kProg, line_no,
                     static_cast<int>(kInputColumns[slot].size()), kInputColumns[slot].data(), shown(text).c_str(),
                     status == NumberStatus::kOutOfRange ? "is out of the range of a double" : "is not a number");
        out.finish();
        return 1;
      }
    }
    const LawInput in = make_input(values);
    if (rows == 0) {
      out.text(law_csv::kOutputHeader);                                          // only once the first row is good
      law.reset(opt.mode, in, registration_offset(in.p_m, in.p_s), opt.scales);  // engage instant
    }
    const LawOutput o = law.step(in, params);
    ++rows;
    out.number(values[0], ',');
    for (std::size_t i = 0; i < 4; ++i) {
      out.number(o.tau_m(static_cast<Eigen::Index>(i)), ',');
    }
    for (std::size_t i = 0; i < 4; ++i) {
      out.number(o.tau_s(static_cast<Eigen::Index>(i)), i == 3 ? '\n' : ',');
    }
  }
  if (reader.read_error()) {
    std::fprintf(stderr, "%s: error reading standard input\n", kProg);
    out.finish();
    return 1;
  }
  if (rows == 0) {
    std::fprintf(stderr, "%s: line %zu: no data rows after the header\n", kProg, line_no + 1);
    out.finish();
    return 1;
  }
  if (!out.finish()) {
    std::fprintf(stderr, "%s: error writing standard output\n", kProg);
    return 1;
  }
  return 0;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) {
  cutbox::Options opt;
  const int code = cutbox::parse_args(argc, argv, opt);
  if (code >= 0) {
    return code;
  }
  return cutbox::run(opt);
}
