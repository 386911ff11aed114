// cutbox-trial: one trial of the simulated experiment.
//
//   cutbox-trial --mode T|U|C --shape L|B|S|FILE.csv --subject K --out DIR
//                [--seed S] [--models FILE] [--set KEY=VALUE]... [--params FILE | --image FILE | --store FILE]
//                [--timeout-s X] [--no-metrics] [--no-csv] [--discard-log] [--quiet] [--keys FILE]
//   cutbox-trial --list-models [--models FILE] [--set KEY=VALUE]...
//
// Runs the trial in-process in simulated time (host_tools/study/trial_runner.h)
// and writes into DIR:
//   trial.log     every frame of both buses, candump -L, stamped in simulated time
//                 (vcan0 the master bus, vcan1 the slave bus; about 0.5 MB per
//                 simulated second: --discard-log deletes it once metrics.json is written);
//   trial.csv     one row per box cycle (t, slave pose, clay wrench, lateral force,
//                 contact, master pose, box state/mode, operator phase, projection;
//                 not with --no-csv, which saves a quarter of the trial's instructions);
//   slave_state.bin  the log's SLAVE_STATE frames, binary (tools/trial_files.h): what
//                 cutbox-study computes the metrics from without parsing trial.log;
//   shape.csv     the target polyline (x_m,y_m);
//   analysis.txt  what the analysis printed;
//   trial.json    always: {"outcome", "fault", "trial": the object below}, the run's
//                 record without the analysis (what cutbox-study reads under --no-metrics);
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
// <data dir>/host_tools/analysis/cutbox-analyze: <prefix>/share/cutbox of the
// install or build tree this binary runs from, or $CUTBOX_DATA_DIR
// (rtos_shim/data_dir.h).
//
// Exit: 0 completed; 3 timeout; 4 fault (the box faulted, or left ACTIVE);
// 1 bad input (models, parameters, key store, shape, output directory) or the
// analysis failed; 2 usage (an unknown --set key included).
#include <cerrno>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "command_line.h"
#include "cutbox/profiles.h"
#include "plant/study_operator.h"
#include "plant/study_shapes.h"
#include "study/model_config.h"
#include "study/trial_runner.h"
#include "tools/tool_support.h"
#include "tools/trial_files.h"

namespace cutbox {
namespace {

using Json = nlohmann::ordered_json;

constexpr const char* kSynopsis =
    "cutbox-trial --mode T|U|C --shape L|B|S|FILE.csv --subject K --out DIR\n"
    "             [--seed S] [--models FILE] [--set KEY=VALUE]... [--params FILE | --image FILE | --store FILE]\n"
    "             [--timeout-s X] [--no-metrics] [--no-csv] [--discard-log] [--quiet] [--keys FILE]\n"
    "cutbox-trial --list-models [--models FILE] [--set KEY=VALUE]...";
constexpr const char* kFooter = "exit: 0 completed, 3 timeout, 4 fault, 1 bad input or analysis failure, 2 usage";

int input_error(const std::string& msg) {
  std::fprintf(stderr, "cutbox-trial: %s\n", msg.c_str());
  return 1;
}

struct Args {
  std::string mode;
  std::string shape;
  std::string out_dir;
  std::string models_path;
  tools::ParamsChoice params;
  std::string keys_path;
  std::string profile;  ///< --profile NAME|INDEX, "" for none
  std::vector<std::string> sets;
  std::uint64_t subject = 0;
  std::uint64_t seed = 1;
  double timeout_s = 120.0;
  bool keys_given = false;
  bool no_metrics = false;
  bool no_csv = false;
  bool discard_log = false;
  bool quiet = false;
  bool list_models = false;
};

/// -1: go on; else the exit code (help, version, usage error).
int parse_args(CLI::App& app, int argc, char** argv, Args* a) {
  std::string subject;
  std::string seed;
  std::string timeout;
  app.add_option("--mode", a->mode, "control mode of the box: T (teleoperation), U (unicycle), C (car-like)");
  app.add_option("--shape", a->shape,
                 "target shape: L (line), B (bent), S (sinusoid), or a CSV (x_m,y_m or x_mm,y_mm)");
  app.add_option("--subject", subject, "subject number (>= 1): its parameters are drawn from the population");
  app.add_option("--out", a->out_dir,
                 "output directory (created): trial.log, trial.csv, slave_state.bin, shape.csv, "
                 "metrics.json");
  app.add_option("--seed", seed, "study seed (default 1)");
  app.add_option("--models", a->models_path, "model constants (default $CUTBOX_MODELS or config/models.toml)");
  app.add_option("--set", a->sets, "override one model constant (keys as --list-models prints them)")
      ->allow_extra_args(false)
      ->type_name("KEY=VALUE");
  tools::add_params_options(app, &a->params, "the box's");  // default: the schema defaults
  app.add_option("--profile", a->profile,
                 "constraint profile the console selects before the engage, by name or index (CONTROL_SPEC 8;\n"
                 "one the parameters hold: cutbox-param show lists them; the schema defaults hold only 0)")
      ->type_name("NAME|INDEX");
  app.add_option("--timeout-s", timeout, "simulated time limit from the engage request (default 120)");
  app.add_flag("--no-metrics", a->no_metrics, "do not run the analysis (no metrics.json)");
  app.add_flag("--no-csv", a->no_csv, "do not write trial.csv (a quarter of the trial's CPU; cutbox-study's default)");
  app.add_flag("--discard-log", a->discard_log, "delete trial.log after the analysis (keeps trial.csv, metrics.json)");
  app.add_flag("--quiet", a->quiet, "no summary line");
  CLI::Option* keys =
      app.add_option("--keys", a->keys_path, "link keys of the box, the nodes and the console (default: TEST keys)");
  app.add_flag("--list-models", a->list_models, "print every model constant: key value unit sensitivity(0/1)");
  const int rc = cli::parse(app, argc, argv);
  if (rc >= 0) return rc;
  a->keys_given = keys->count() > 0;
  if (a->keys_given && a->keys_path.empty()) return cli::usage_error(app, "--keys needs a key store file");
  if (!subject.empty() && !tools::parse_u64(subject.c_str(), 1, 1000000, &a->subject)) {
    return cli::usage_error(app, "--subject " + subject + ": expected a whole number in [1, 1000000]");
  }
  if (!seed.empty() && !tools::parse_u64(seed.c_str(), 0, UINT64_MAX, &a->seed)) {
    return cli::usage_error(app, "--seed " + seed + ": expected a whole number");
  }
  if (!timeout.empty() && !tools::parse_double(timeout.c_str(), 0.1, 1e6, &a->timeout_s)) {
    return cli::usage_error(app, "--timeout-s " + timeout + ": expected a number of seconds in [0.1, 1e6]");
  }
  if (a->list_models) return -1;
  if (a->mode != "T" && a->mode != "U" && a->mode != "C") {
    return cli::usage_error(app, a->mode.empty() ? "--mode is required" : "--mode " + a->mode + ": expected T, U or C");
  }
  if (a->shape.empty()) return cli::usage_error(app, "--shape is required");
  if (subject.empty()) return cli::usage_error(app, "--subject is required");
  if (a->out_dir.empty()) return cli::usage_error(app, "--out is required");
  return -1;
}

/// metrics.json's "trial" object: what ran and how long it took.
Json trial_object(const Args& a, const std::string& shape_label, const study::TrialSpec& spec,
                  const study::TrialResult& res, double wall_s, double cpu_s, const std::string& analysis_note,
                  const std::string& models_path, const std::string& params_note, const std::string& keys_note) {
  const bool completed = res.outcome == study::Outcome::kCompleted;
  const plant::SubjectParams& s = spec.subject;
  Json t;
  t["mode"] = a.mode;
  t["profile"] = spec.profile;
  t["profile_name"] = cutbox::profile_name(spec.params, spec.profile).c_str();
  t["shape"] = shape_label;
  t["subject"] = a.subject;
  t["seed"] = a.seed;
  t["outcome"] = study::outcome_name(res.outcome);
  t["fault"] = tools::value_name("FaultCode", static_cast<int>(res.fault));
  t["fault_code"] = static_cast<int>(res.fault);
  t["fault_sub"] = res.fault_sub;
  t["note"] = res.note;
  t["completion_time_s"] = tools::json_number(completed ? res.completion_time_s : std::nan(""));
  t["t_first_contact_s"] = tools::json_number(res.contact ? res.t_first_contact_s : std::nan(""));
  t["t_end_s"] = tools::json_number(res.t_end_s);
  t["sim_time_s"] = tools::json_number(res.sim_time_s);
  t["wall_time_s"] = tools::json_number(wall_s);
  t["x_real_time"] = tools::json_number(wall_s > 0.0 ? res.sim_time_s / wall_s : 0.0);
  t["cpu_time_s"] = tools::json_number(cpu_s);
  t["x_real_time_cpu"] = tools::json_number(cpu_s > 0.0 ? res.sim_time_s / cpu_s : 0.0);
  t["cycles"] = res.cycles;
  t["frames"] = res.frames;
  t["analysis"] = analysis_note.empty() ? "ok" : analysis_note;
  t["models"] = models_path;
  t["params"] = params_note;
  t["keys"] = keys_note;
  t["subject_params"] = Json{{"delay_s", tools::json_number(s.delay_s)},
                             {"lookahead_m", tools::json_number(s.lookahead_m)},
                             {"speed_mps", tools::json_number(s.speed_mps)},
                             {"depth_m", tools::json_number(s.depth_m)},
                             {"K_hand_N_per_m", tools::json_number(s.K_hand_N_per_m)},
                             {"hand_zeta", tools::json_number(s.hand_zeta)},
                             {"K_yaw_Nm_per_rad", tools::json_number(s.K_yaw_Nm_per_rad)},
                             {"heading_gain_per_s", tools::json_number(s.heading_gain_per_s)},
                             {"tremor_N", tools::json_number(s.tremor_N)},
                             {"tremor_hz", tools::json_number(s.tremor_hz)},
                             {"drift_N", tools::json_number(s.drift_N)},
                             {"spring_comp", tools::json_number(s.spring_comp)}};
  t["overrides"] = a.sets;
  return t;
}

int run(int argc, char** argv) {
  auto app =
      cli::make_app("cutbox-trial", kSynopsis, "One trial of the simulated experiment, in simulated time.", kFooter);
  Args a;
  const int pr = parse_args(*app, argc, argv, &a);
  if (pr >= 0) return pr;
  const std::string models_path = a.models_path.empty() ? study::default_models_path() : a.models_path;
  study::ModelLoad models = study::load_models(models_path);
  if (!models.ok()) {
    std::string msg = "invalid models file:";
    for (const std::string& e : models.errors) msg += "\n  " + e;
    return input_error(msg);
  }
  for (const std::string& s : a.sets) {
    std::string err;
    if (!study::apply_override(&models, s, &err)) return cli::usage_error(*app, err);
  }
  if (a.list_models) {
    for (const study::LoadedEntry& e : models.entries) {
      std::printf("%s %.15g %s %d\n", e.key.c_str(), e.value, e.unit.c_str(), e.sensitivity ? 1 : 0);
    }
    return 0;
  }

  tools::LoadedParams lp;
  std::string perr;
  if (!tools::load_params(a.params, &lp, &perr)) return input_error(perr);
  tools::LoadedKeys keys;
  if (!tools::load_keys(a.keys_path, &keys, &perr)) return input_error(perr);

  study::TrialSpec spec;
  spec.keys = keys.store;
  auth::wipe(&keys.store, sizeof keys.store);
  spec.params = lp.params;
  if (!a.profile.empty()) {
    std::size_t idx = cutbox::kProfileSlots;
    std::uint64_t n = 0;
    if (a.profile.find_first_not_of("0123456789") == std::string::npos) {
      if (tools::parse_u64(a.profile.c_str(), 0, cutbox::kProfileSlots - 1U, &n) &&
          n < cutbox::profile_count(spec.params)) {
        idx = static_cast<std::size_t>(n);
      }
    } else {
      idx = cutbox::find_profile(spec.params, a.profile.c_str());
    }
    if (idx >= cutbox::kProfileSlots) {
      std::string names;
      for (std::size_t k = 0; k < cutbox::profile_count(spec.params); ++k) {
        names += (k != 0 ? ", " : "") + std::to_string(k) + " " + cutbox::profile_name(spec.params, k).c_str();
      }
      return input_error("--profile " + a.profile + ": the parameters (" + lp.note +
                         ") hold no such profile (they hold " + names + ")");
    }
    spec.profile = static_cast<std::uint8_t>(idx);
  }
  spec.models = models.config;
  spec.timeout_s = a.timeout_s;
  spec.mode = a.mode == "T" ? plant::StudyMode::kT : (a.mode == "U" ? plant::StudyMode::kU : plant::StudyMode::kC);
  std::string shape_label = a.shape;
  if (a.shape.size() != 1 || !plant::make_study_shape(a.shape[0], &spec.shape)) {
    std::string err;
    if (!plant::load_study_shape_csv(a.shape, &spec.shape, &err)) {
      if (a.shape.size() == 1) return cli::usage_error(*app, "--shape " + a.shape + ": expected L, B, S or a CSV file");
      return input_error(err);
    }
    const auto slash = a.shape.find_last_of('/');
    shape_label = slash == std::string::npos ? a.shape : a.shape.substr(slash + 1);
  }
  spec.subject = plant::draw_subject(models.config.population, a.seed, a.subject);
  spec.phase_seed =
      tools::fnv1a(std::to_string(a.seed) + "/" + std::to_string(a.subject) + "/" + a.mode + "/" + a.shape);

  if (!tools::make_dir(a.out_dir)) {
    return input_error(a.out_dir + ": cannot create the output directory: " + std::strerror(errno));
  }
  const std::string shape_path = a.out_dir + "/shape.csv";
  const std::string metrics_path = a.out_dir + "/metrics.json";
  if (!plant::write_study_shape_csv(shape_path, spec.shape)) return input_error(shape_path + ": cannot write");
  tools::TrialFiles files;
  std::string ferr;
  if (!files.open(a.out_dir, !a.no_csv, &ferr)) return input_error(ferr);
  const auto wall0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  const study::TrialResult res = study::run_trial(
      spec, [&files](const proto::CanFrame& f) { files.frame(f); },
      [&files](const study::CycleRow& r) { files.row(r); });
  auth::wipe(&spec.keys, sizeof spec.keys);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const double cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  if (!files.close()) return input_error(a.out_dir + ": writing trial.log / trial.csv / slave_state.bin failed");
  const double x_rt = wall_s > 0.0 ? res.sim_time_s / wall_s : 0.0;
  const char* fault_name = tools::value_name("FaultCode", static_cast<int>(res.fault));

  int rc = res.outcome == study::Outcome::kCompleted ? 0 : (res.outcome == study::Outcome::kTimeout ? 3 : 4);
  // The run's record: in trial.json always, and with the metrics in metrics.json.
  const auto record_of = [&](const std::string& analysis) {
    Json r;
    r["outcome"] = study::outcome_name(res.outcome);
    r["fault"] = res.outcome == study::Outcome::kFault ? fault_name : "NONE";
    r["trial"] = trial_object(a, shape_label, spec, res, wall_s, cpu_s, analysis, models_path, lp.note, keys.note);
    return r;
  };
  const auto write_json = [](const std::string& path, const Json& j) {
    std::ofstream f(path);
    f << j.dump(1) << "\n";
    f.close();
    return static_cast<bool>(f);
  };
  const std::string record_path = a.out_dir + "/trial.json";
  if (!write_json(record_path, record_of(a.no_metrics ? "not run (--no-metrics)" : "in metrics.json"))) {
    return input_error(record_path + ": cannot write");
  }
  std::string analysis_note;
  double time_s_metric = std::nan("");
  if (a.no_metrics) {
    std::remove(metrics_path.c_str());  // an older metrics.json in a reused DIR would be read as this run's
  } else {
    Json j = tools::run_analysis(a.out_dir, files.log_path(), shape_path, &analysis_note);
    if (j.contains("time_s") && j["time_s"].is_number()) time_s_metric = j["time_s"].get<double>();
    const Json record = record_of(analysis_note);
    for (const auto& [key, value] : record.items()) j[key] = value;
    if (!write_json(metrics_path, j)) return input_error(metrics_path + ": cannot write");
    if (a.discard_log) std::remove(files.log_path().c_str());
    if (!analysis_note.empty()) {
      std::fprintf(stderr, "cutbox-trial: %s\n", analysis_note.c_str());
      if (res.outcome == study::Outcome::kCompleted) rc = 1;
    }
  }
  if (!a.quiet) {
    const bool fault = res.outcome == study::Outcome::kFault;
    std::printf("cutbox-trial: mode %s shape %s subject %" PRIu64 " seed %" PRIu64 ": %s%s%s", a.mode.c_str(),
                shape_label.c_str(), a.subject, a.seed, study::outcome_name(res.outcome), fault ? " " : "",
                fault ? (res.fault != FaultCode::kNone ? fault_name : res.note.c_str()) : "");
    if (res.outcome == study::Outcome::kCompleted) std::printf(", time %.2f s", res.completion_time_s);
    if (std::isfinite(time_s_metric)) std::printf(" (analysis %.2f s)", time_s_metric);
    std::printf(", max |f_lat| %.2f N, sim %.1f s in %.2f s wall (x%.0f real time)\n", res.max_abs_fe_lat_N,
                res.sim_time_s, wall_s, x_rt);
  }
  return rc;
}

}  // namespace
}  // namespace cutbox

int main(int argc, char** argv) { return cutbox::run(argc, argv); }
