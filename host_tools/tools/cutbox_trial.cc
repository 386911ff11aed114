// cutbox-trial: one trial of the simulated experiment (issue 5, point 4).
//
//   cutbox-trial --mode T|U|C --shape L|B|S|FILE.csv --subject K --out DIR
//                [--seed S] [--models FILE] [--set KEY=VALUE]... [--params FILE]
//                [--timeout-s X] [--no-metrics] [--discard-log] [--quiet] [--keys FILE]
//   cutbox-trial --list-models [--models FILE] [--set KEY=VALUE]...
//
// Runs the trial in-process in simulated time (host_tools/study/trial_runner.h)
// and writes into DIR:
//   trial.log     every frame of both buses, candump -L, stamped in simulated time
//                 (vcan0 the master bus, vcan1 the slave bus; about 0.5 MB per
//                 simulated second: --discard-log deletes it once metrics.json is written);
//   trial.csv     one row per box cycle (t, slave pose, clay wrench, lateral force,
//                 contact, master pose, box state/mode, operator phase, projection);
//   shape.csv     the target polyline (x_m,y_m);
//   analysis.txt  what the analysis printed;
//   metrics.json  unless --no-metrics: the analysis's metrics
//                 (host_tools/analysis/cutbox-analyze trial.log --shape shape.csv)
//                 plus "outcome", "fault", and a "trial" object with the metadata
//                 (mode, shape, subject, seed, outcome, fault code and sub-code,
//                 completion time, simulated time, wall and CPU time of the
//                 simulation and x real time, the subject's parameters, overrides).
// Subject K of seed S (default 1) draws its parameters from the models file's
// population: the same K and S give the same subject every time, and the same
// arguments give a byte-identical trial.log.
// --keys FILE: the link keys of the box, both nodes and the operator's console
// (cutbox-keys; owner-only mode unless it holds exactly the public TEST
// store); default the public TEST keys. trial.log holds the handshake
// (KEY_HELLO, KEY_SESSION) and the MACs, never a key: cutbox-replay with the
// same --keys reproduces it bit for bit. metrics.json names the key IDs.
// The analysis runs as $CUTBOX_PYTHON (default /usr/bin/python3) on
// $CUTBOX_SOURCE_DIR/host_tools/analysis/cutbox-analyze (default: the source
// tree this binary was configured from).
//
// Exit: 0 completed; 3 timeout; 4 fault (the box faulted, or left ACTIVE);
// 1 bad input (models, parameters, key store, shape, output directory) or the
// analysis failed; 2 usage (an unknown --set key included).
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "plant/study_operator.h"
#include "plant/study_shapes.h"
#include "study/candump.h"
#include "study/model_config.h"
#include "study/trial_runner.h"
#include "tools/tool_support.h"

#ifndef CUTBOX_SOURCE_DIR
#define CUTBOX_SOURCE_DIR "."
#endif

namespace cutbox {
namespace {

constexpr const char* kUsage =
    "usage: cutbox-trial --mode T|U|C --shape L|B|S|FILE.csv --subject K --out DIR\n"
    "                    [--seed S] [--models FILE] [--set KEY=VALUE]... [--params FILE]\n"
    "                    [--timeout-s X] [--no-metrics] [--discard-log] [--quiet] [--keys FILE]\n"
    "       cutbox-trial --list-models [--models FILE] [--set KEY=VALUE]...\n"
    "  --mode M         control mode of the box: T (teleoperation), U (unicycle), C (car-like)\n"
    "  --shape S        target shape: L (line), B (bent), S (sinusoid), or a CSV (x_m,y_m or x_mm,y_mm)\n"
    "  --subject K      subject number (>= 1): its parameters are drawn from the population\n"
    "  --out DIR        output directory (created): trial.log, trial.csv, shape.csv, metrics.json\n"
    "  --seed S         study seed (default 1)\n"
    "  --models FILE    model constants (default $CUTBOX_MODELS or config/models.toml)\n"
    "  --set KEY=VALUE  override one model constant (keys as --list-models prints them)\n"
    "  --params FILE    the box's parameter source (default: the schema defaults)\n"
    "  --timeout-s X    simulated time limit from the engage request (default 120)\n"
    "  --no-metrics     do not run the analysis (no metrics.json)\n"
    "  --discard-log    delete trial.log after the analysis (keeps trial.csv, metrics.json)\n"
    "  --quiet          no summary line\n"
    "  --keys FILE      link keys of the box, the nodes and the console (default: the public TEST keys)\n"
    "  --list-models    print every model constant: key value unit sensitivity(0/1)\n"
    "exit: 0 completed, 3 timeout, 4 fault, 1 bad input or analysis failure, 2 usage\n";

int usage_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-trial: %s\n%s", msg.c_str(), kUsage);
  return 2;
}

int input_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-trial: %s\n", msg.c_str());
  return 1;
}

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return (v != nullptr && v[0] != '\0') ? std::string(v) : fallback;
}

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 0xCBF29CE484222325ULL;
  for (const char ch : s) {
    h ^= static_cast<unsigned char>(ch);
    h *= 0x100000001B3ULL;
  }
  return h;
}

/// mkdir -p.
bool make_dir(const std::string& path) {
  for (std::size_t i = 1; i < path.size(); ++i) {
    if (path[i] == '/') {
      const std::string parent = path.substr(0, i);
      if (::mkdir(parent.c_str(), 0775) != 0 && errno != EEXIST) {
        return false;
      }
    }
  }
  if (::mkdir(path.c_str(), 0775) == 0 || errno == EEXIST) {
    struct stat sb {};
    return ::stat(path.c_str(), &sb) == 0 && S_ISDIR(sb.st_mode);
  }
  return false;
}

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (const char ch : s) {
    if (ch == '\'') {
      out += "'\\''";
    } else {
      out.push_back(ch);
    }
  }
  out.push_back('\'');
  return out;
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    if (ch == '"' || ch == '\\') {
      out.push_back('\\');
      out.push_back(ch);
    } else if (static_cast<unsigned char>(ch) < 0x20) {
      char b[8];
      std::snprintf(b, sizeof b, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(ch)));
      out += b;
    } else {
      out.push_back(ch);
    }
  }
  out.push_back('"');
  return out;
}

std::string json_number(double v) {
  if (!std::isfinite(v)) {
    return "null";
  }
  char b[40];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}

bool read_file(const std::string& path, std::string* out) {
  std::ifstream in(path);
  if (!in) {
    return false;
  }
  std::ostringstream ss;
  ss << in.rdbuf();
  *out = ss.str();
  return true;
}

struct Args {
  std::string mode;
  std::string shape;
  std::string out_dir;
  std::string models_path;
  std::string params_path;
  std::string keys_path;
  std::vector<std::string> sets;
  std::uint64_t subject = 0;
  std::uint64_t seed = 1;
  double timeout_s = 120.0;
  bool have_subject = false;
  bool no_metrics = false;
  bool discard_log = false;
  bool quiet = false;
  bool list_models = false;
};

int parse_args(int argc, char** argv, Args* a) {
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    const bool has_value = i + 1 < argc;
    auto value = [&]() -> const char* { return argv[++i]; };
    if (k == "--help" || k == "-h") {
      std::printf("%s", kUsage);
      return 0;
    }
    if (k == "--no-metrics") {
      a->no_metrics = true;
    } else if (k == "--discard-log") {
      a->discard_log = true;
    } else if (k == "--quiet") {
      a->quiet = true;
    } else if (k == "--list-models") {
      a->list_models = true;
    } else if (k == "--mode" || k == "--shape" || k == "--subject" || k == "--out" || k == "--seed" ||
               k == "--models" || k == "--set" || k == "--params" || k == "--timeout-s" || k == "--keys") {
      if (!has_value) {
        return usage_error(k + " needs a value");
      }
      const char* v = value();
      if (k == "--mode") {
        a->mode = v;
      } else if (k == "--shape") {
        a->shape = v;
      } else if (k == "--subject") {
        if (!tools::parse_u64(v, 1, 1000000, &a->subject)) {
          return usage_error(std::string("--subject ") + v + ": expected a whole number in [1, 1000000]");
        }
        a->have_subject = true;
      } else if (k == "--out") {
        a->out_dir = v;
      } else if (k == "--seed") {
        if (!tools::parse_u64(v, 0, UINT64_MAX, &a->seed)) {
          return usage_error(std::string("--seed ") + v + ": expected a whole number");
        }
      } else if (k == "--models") {
        a->models_path = v;
      } else if (k == "--set") {
        a->sets.emplace_back(v);
      } else if (k == "--params") {
        a->params_path = v;
      } else if (k == "--keys") {
        if (v[0] == '\0') {
          return usage_error("--keys needs a key store file");
        }
        a->keys_path = v;
      } else {
        if (!tools::parse_double(v, 0.1, 1e6, &a->timeout_s)) {
          return usage_error(std::string("--timeout-s ") + v + ": expected a number of seconds in [0.1, 1e6]");
        }
      }
    } else {
      return usage_error("unknown argument " + k);
    }
  }
  if (a->list_models) {
    return -1;
  }
  if (a->mode != "T" && a->mode != "U" && a->mode != "C") {
    return usage_error(a->mode.empty() ? "--mode is required" : "--mode " + a->mode + ": expected T, U or C");
  }
  if (a->shape.empty()) {
    return usage_error("--shape is required");
  }
  if (!a->have_subject) {
    return usage_error("--subject is required");
  }
  if (a->out_dir.empty()) {
    return usage_error("--out is required");
  }
  return -1;
}

int run(int argc, char** argv) {
  Args a;
  const int pr = parse_args(argc, argv, &a);
  if (pr >= 0) {
    return pr;
  }
  const std::string models_path = a.models_path.empty() ? study::default_models_path() : a.models_path;
  study::ModelLoad models = study::load_models(models_path);
  if (!models.ok()) {
    std::string msg = "invalid models file:";
    for (const std::string& e : models.errors) {
      msg += "\n  " + e;
    }
    return input_error(msg);
  }
  for (const std::string& s : a.sets) {
    std::string err;
    if (!study::apply_override(&models, s, &err)) {
      return usage_error(err);
    }
  }
  if (a.list_models) {
    for (const study::LoadedEntry& e : models.entries) {
      std::printf("%s %.15g %s %d\n", e.key.c_str(), e.value, e.unit.c_str(), e.sensitivity ? 1 : 0);
    }
    return 0;
  }

  tools::ParamsChoice choice;
  choice.params_path = a.params_path;
  tools::LoadedParams lp;
  std::string perr;
  if (!tools::load_params(choice, &lp, &perr)) {
    return input_error(perr);
  }

  tools::LoadedKeys keys;
  if (!tools::load_keys(a.keys_path, &keys, &perr)) {
    return input_error(perr);
  }

  study::TrialSpec spec;
  spec.keys = keys.store;
  auth::wipe(&keys.store, sizeof keys.store);
  spec.params = lp.params;
  spec.models = models.config;
  spec.timeout_s = a.timeout_s;
  spec.mode = a.mode == "T" ? plant::StudyMode::kT : (a.mode == "U" ? plant::StudyMode::kU : plant::StudyMode::kC);
  std::string shape_label = a.shape;
  if (a.shape.size() == 1 && plant::make_study_shape(a.shape[0], &spec.shape)) {
    // built in
  } else {
    std::string err;
    if (!plant::load_study_shape_csv(a.shape, &spec.shape, &err)) {
      if (a.shape.size() == 1) {
        return usage_error("--shape " + a.shape + ": expected L, B, S or a CSV file");
      }
      return input_error(err);
    }
    const auto slash = a.shape.find_last_of('/');
    shape_label = slash == std::string::npos ? a.shape : a.shape.substr(slash + 1);
  }
  spec.subject = plant::draw_subject(models.config.population, a.seed, a.subject);
  spec.phase_seed = fnv1a(std::to_string(a.seed) + "/" + std::to_string(a.subject) + "/" + a.mode + "/" + a.shape);

  if (!make_dir(a.out_dir)) {
    return input_error(a.out_dir + ": cannot create the output directory: " + std::strerror(errno));
  }
  const std::string log_path = a.out_dir + "/trial.log";
  const std::string csv_path = a.out_dir + "/trial.csv";
  const std::string shape_path = a.out_dir + "/shape.csv";
  const std::string metrics_path = a.out_dir + "/metrics.json";
  if (!plant::write_study_shape_csv(shape_path, spec.shape)) {
    return input_error(shape_path + ": cannot write");
  }
  std::FILE* log = std::fopen(log_path.c_str(), "w");
  std::FILE* csv = std::fopen(csv_path.c_str(), "w");
  if (log == nullptr || csv == nullptr) {
    if (log != nullptr) std::fclose(log);
    if (csv != nullptr) std::fclose(csv);
    return input_error(a.out_dir + ": cannot write trial.log / trial.csv");
  }
  std::fputs(
      "t,ps_x,ps_y,ps_z,ps_a,fe_x,fe_y,fe_z,fe_lat,in_contact,pm_x,pm_y,pm_z,pm_a,state,mode,op_phase,s_m,dist_m,"
      "taum_x,taum_y,taum_z,taum_a,taus_x,taus_y,taus_z,taus_a\n",
      csv);
  std::string buf;
  buf.reserve(1U << 20U);
  bool write_ok = true;
  auto flush = [&]() {
    if (!buf.empty() && std::fwrite(buf.data(), 1, buf.size(), log) != buf.size()) {
      write_ok = false;
    }
    buf.clear();
  };
  const auto frame_sink = [&](const proto::CanFrame& f) {
    study::append_candump_line(&buf, f);
    if (buf.size() > (1U << 20U) - 256U) {
      flush();
    }
  };
  // One row per cycle, the text printf("%.6f,%.9g,...") gave, through
  // std::to_chars (specified to write what printf writes with that precision,
  // and several times cheaper) into a buffer written out in blocks.
  std::string rows;
  rows.reserve(1U << 20U);
  const auto flush_rows = [&]() {
    if (!rows.empty() && std::fwrite(rows.data(), 1, rows.size(), csv) != rows.size()) {
      write_ok = false;
    }
    rows.clear();
  };
  const auto num = [&rows](double v, std::chars_format fmt, int precision) {
    char b[64];
    const std::to_chars_result t = std::to_chars(b, b + sizeof b, v, fmt, precision);
    if (t.ec == std::errc{}) {
      rows.append(b, t.ptr);
    } else {  // not for any value a trial produces; printf then
      const int n = std::snprintf(b, sizeof b, fmt == std::chars_format::fixed ? "%.*f" : "%.*g", precision, v);
      rows.append(b, n > 0 ? std::min<std::size_t>(static_cast<std::size_t>(n), sizeof b - 1) : 0U);
    }
    rows.push_back(',');
  };
  const auto g9 = [&num](double v) { num(v, std::chars_format::general, 9); };
  const auto g6 = [&num](double v) { num(v, std::chars_format::general, 6); };
  const auto row_sink = [&](const study::CycleRow& r) {
    num(r.t_s, std::chars_format::fixed, 6);
    for (int i = 0; i < 4; ++i) g9(r.ps(i));
    for (int i = 0; i < 3; ++i) g6(r.fe(i));
    g6(r.fe_lat);
    rows += r.in_contact ? "1," : "0,";
    for (int i = 0; i < 4; ++i) g9(r.pm(i));
    rows += tools::value_name("State", static_cast<int>(r.state));
    rows.push_back(',');
    rows += tools::value_name("Mode", static_cast<int>(r.mode));
    rows.push_back(',');
    rows += std::to_string(static_cast<int>(r.op_phase));
    rows.push_back(',');
    g9(r.s_track_m);
    g6(r.dist_m);
    for (int i = 0; i < 4; ++i) g6(r.tau_m(i));
    for (int i = 0; i < 4; ++i) g6(r.tau_s(i));
    rows.back() = '\n';
    if (rows.size() > (1U << 20U) - 1024U) {
      flush_rows();
    }
  };
  const auto wall0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  const study::TrialResult res = study::run_trial(spec, frame_sink, row_sink);
  auth::wipe(&spec.keys, sizeof spec.keys);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const double cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  flush();
  flush_rows();
  if (std::fclose(log) != 0) write_ok = false;
  if (std::fclose(csv) != 0) write_ok = false;
  if (!write_ok) {
    return input_error(a.out_dir + ": writing trial.log / trial.csv failed");
  }
  const double x_rt = wall_s > 0.0 ? res.sim_time_s / wall_s : 0.0;
  const char* fault_name = tools::value_name("FaultCode", static_cast<int>(res.fault));

  int rc = res.outcome == study::Outcome::kCompleted ? 0 : (res.outcome == study::Outcome::kTimeout ? 3 : 4);
  std::string analysis_note;
  double time_s_metric = std::nan("");
  if (!a.no_metrics) {
    const std::string src = env_or("CUTBOX_SOURCE_DIR", CUTBOX_SOURCE_DIR);
    const std::string py = env_or("CUTBOX_PYTHON", "/usr/bin/python3");
    const std::string tmp_json = a.out_dir + "/.analysis.json";
    const std::string cmd = shell_quote(py) + " " + shell_quote(src + "/host_tools/analysis/cutbox-analyze") + " " +
                            shell_quote(log_path) + " --shape " + shell_quote(shape_path) + " --json " +
                            shell_quote(tmp_json) + " > " + shell_quote(a.out_dir + "/analysis.txt") + " 2>&1";
    const int sys = std::system(cmd.c_str());
    std::string analysis;
    std::string body = "{";
    if (sys == 0 && read_file(tmp_json, &analysis)) {
      const auto close = analysis.find_last_of('}');
      if (close != std::string::npos) {
        body = analysis.substr(0, close);
        while (!body.empty() && (body.back() == '\n' || body.back() == ' ')) body.pop_back();
        body += ",";
      }
      std::remove(tmp_json.c_str());
      // time_s, for the consistency check below
      const auto k = analysis.find("\"time_s\":");
      if (k != std::string::npos) {
        time_s_metric = std::strtod(analysis.c_str() + k + 9, nullptr);
      }
    } else {
      std::string out;
      read_file(a.out_dir + "/analysis.txt", &out);
      while (!out.empty() && out.back() == '\n') out.pop_back();
      analysis_note = "analysis failed (exit " + std::to_string(sys) + "): " + out;
      body +=
          "\n \"time_s\": null, \"error_mm\": null, \"max_lat_N\": null, \"mean_lat_N\": null, "
          "\"roughness_mm\": null,";
    }
    std::string j = body;
    j += "\n \"outcome\": " + json_string(study::outcome_name(res.outcome));
    j += ",\n \"fault\": " + json_string(res.outcome == study::Outcome::kFault ? fault_name : "NONE");
    j += ",\n \"trial\": {\n  \"mode\": " + json_string(a.mode) + ",\n  \"shape\": " + json_string(shape_label) +
         ",\n  \"subject\": " + std::to_string(a.subject) + ",\n  \"seed\": " + std::to_string(a.seed) +
         ",\n  \"outcome\": " + json_string(study::outcome_name(res.outcome)) +
         ",\n  \"fault\": " + json_string(fault_name) +
         ",\n  \"fault_code\": " + std::to_string(static_cast<int>(res.fault)) +
         ",\n  \"fault_sub\": " + std::to_string(res.fault_sub) + ",\n  \"note\": " + json_string(res.note) +
         ",\n  \"completion_time_s\": " +
         json_number(res.outcome == study::Outcome::kCompleted ? res.completion_time_s : std::nan("")) +
         ",\n  \"t_first_contact_s\": " + json_number(res.contact ? res.t_first_contact_s : std::nan("")) +
         ",\n  \"t_end_s\": " + json_number(res.t_end_s) + ",\n  \"sim_time_s\": " + json_number(res.sim_time_s) +
         ",\n  \"wall_time_s\": " + json_number(wall_s) + ",\n  \"x_real_time\": " + json_number(x_rt) +
         ",\n  \"cpu_time_s\": " + json_number(cpu_s) +
         ",\n  \"x_real_time_cpu\": " + json_number(cpu_s > 0.0 ? res.sim_time_s / cpu_s : 0.0) +
         ",\n  \"cycles\": " + std::to_string(res.cycles) + ",\n  \"frames\": " + std::to_string(res.frames) +
         ",\n  \"analysis\": " + json_string(analysis_note.empty() ? "ok" : analysis_note) +
         ",\n  \"models\": " + json_string(models_path) + ",\n  \"params\": " + json_string(lp.note) +
         ",\n  \"keys\": " + json_string(keys.note) +
         ",\n  \"subject_params\": {\"delay_s\": " + json_number(spec.subject.delay_s) +
         ", \"lookahead_m\": " + json_number(spec.subject.lookahead_m) +
         ", \"speed_mps\": " + json_number(spec.subject.speed_mps) +
         ", \"depth_m\": " + json_number(spec.subject.depth_m) +
         ", \"K_hand_N_per_m\": " + json_number(spec.subject.K_hand_N_per_m) +
         ", \"hand_zeta\": " + json_number(spec.subject.hand_zeta) +
         ", \"K_yaw_Nm_per_rad\": " + json_number(spec.subject.K_yaw_Nm_per_rad) +
         ", \"heading_gain_per_s\": " + json_number(spec.subject.heading_gain_per_s) +
         ", \"tremor_N\": " + json_number(spec.subject.tremor_N) +
         ", \"tremor_hz\": " + json_number(spec.subject.tremor_hz) +
         ", \"drift_N\": " + json_number(spec.subject.drift_N) +
         ", \"spring_comp\": " + json_number(spec.subject.spring_comp) + "}";
    j += ",\n  \"overrides\": [";
    for (std::size_t i = 0; i < a.sets.size(); ++i) {
      j += (i == 0 ? "" : ", ") + json_string(a.sets[i]);
    }
    j += "]\n }\n}\n";
    std::FILE* mf = std::fopen(metrics_path.c_str(), "w");
    if (mf == nullptr || std::fputs(j.c_str(), mf) < 0 || std::fclose(mf) != 0) {
      return input_error(metrics_path + ": cannot write");
    }
    if (a.discard_log) {
      std::remove(log_path.c_str());
    }
    if (!analysis_note.empty()) {
      std::fprintf(stderr, "cutbox-trial: %s\n", analysis_note.c_str());
      if (res.outcome == study::Outcome::kCompleted) {
        rc = 1;
      }
    }
  }
  if (!a.quiet) {
    std::printf(
        "cutbox-trial: mode %s shape %s subject %" PRIu64 " seed %" PRIu64 ": %s%s%s", a.mode.c_str(),
        shape_label.c_str(), a.subject, a.seed, study::outcome_name(res.outcome),
        res.outcome == study::Outcome::kFault ? " " : "",
        res.outcome == study::Outcome::kFault ? (res.fault != FaultCode::kNone ? fault_name : res.note.c_str()) : "");
    if (res.outcome == study::Outcome::kCompleted) {
      std::printf(", time %.2f s", res.completion_time_s);
    }
    if (std::isfinite(time_s_metric)) {
      std::printf(" (analysis %.2f s)", time_s_metric);
    }
    std::printf(", max |f_lat| %.2f N, sim %.1f s in %.2f s wall (x%.0f real time)\n", res.max_abs_fe_lat_N,
                res.sim_time_s, wall_s, x_rt);
  }
  return rc;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
