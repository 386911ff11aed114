// cutbox-demo: the main job until the bus exists. Runs the real firmware core in
// closed loop with the plant models in simulated time, one scripted cut per mode
// (T, U, C) into the clay slab, and prints what happened: real computation, the
// same core the daemon will run.
//
// Usage: cutbox-demo [--quick] [--params FILE | --store FILE]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "command_line.h"
#include "param_store.h"
#include "params/param_source.h"
#include "sim/closed_loop.h"

namespace {

using cutbox::Mode;
using cutbox::Params;
using cutbox::RequestKind;
using cutbox::State;
using cutbox::Vec3;
using cutbox::Vec4;

constexpr const char* kSynopsis = "cutbox-demo [--quick] [--params FILE | --store FILE]";
constexpr const char* kDescription = "Closed-loop cut in simulated time for each mode T, U, C (no bus).";
constexpr const char* kFooter =
    "Exit 0 every mode completed its cut in ACTIVE, 1 not (or a bad parameter source), 2 usage.";

/// Planar distance from q to the polyline (segments, not only vertices).
double distance_to_path(const std::vector<Vec3>& path, const Vec3& q) {
  double best = 1e300;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const Eigen::Vector2d a = path[i].head<2>();
    const Eigen::Vector2d b = path[i + 1].head<2>();
    const Eigen::Vector2d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0.0 ? std::clamp((q.head<2>() - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (q.head<2>() - (a + t * ab)).norm());
  }
  return best;
}

struct Row {
  Mode mode;
  std::uint32_t cycles = 0;
  State end_state = State::kBoot;
  cutbox::FaultCode fault = cutbox::FaultCode::kNone;
  double cut_mm = 0.0;
  double err_mm = 0.0;
  double depth_mm = 0.0;
  double max_lat_N = 0.0;
  double mean_lat_N = 0.0;
  double max_fm_N = 0.0;
  double sat_pct = 0.0;
  double x_realtime = 0.0;
};

Row run_mode(Mode mode, const Params& params, std::uint16_t load_error, bool quick) {
  using cutbox::sim::ClosedLoop;
  using cutbox::sim::SimConfig;
  SimConfig cfg;
  cfg.params = params;
  cfg.load_error = load_error;
  // Slave 5 mm above the clay at the left of the slab; the master handle above it.
  cfg.slave_start = Vec4(-0.08, 0.0, 0.005, 0.0);
  cfg.master_start = Vec4(-0.08, 0.0, 0.03, 0.0);
  // A bent line (the paper's shape B): plunge to 8 mm depth, 5 cm straight,
  // then 20 degrees to the left for 5 cm; at 5 cm/s, yaw along the path.
  const double t_start = 1.0;
  const double depth = 0.008;
  const double straight = quick ? 0.03 : 0.05;
  const double bend = 20.0 * cutbox::kPi / 180.0;
  const Vec3 m0 = cfg.master_start.head<3>();
  // Depth needs the handle lower than the blade: the clay's normal stiffness
  // (k_normal d) must be met by K_z on the slave (2 d more with the defaults)
  // and the operator presses down against the same force fed back to the hand.
  const double k_n = cfg.clay.k_normal_N_per_m;
  const double extra = depth * k_n / params.gains.K_z;
  const Vec3 dz(0.0, 0.0, -(cfg.slave_start(2) + depth + extra));
  cfg.op.push = Vec4(0.0, 0.0, -k_n * depth, 0.0);
  std::vector<Vec3> master_path = {
      m0, m0 + Vec3(0.01, 0.0, 0.0) + dz, m0 + Vec3(0.01 + straight, 0.0, 0.0) + dz,
      m0 + Vec3(0.01 + straight, 0.0, 0.0) + dz + straight * Vec3(std::cos(bend), std::sin(bend), 0.0)};
  cfg.use_polyline = true;
  for (const Vec3& p : master_path) {
    cfg.polyline.push_back(p);
  }
  cfg.polyline.speed_mps = 0.05;
  cfg.polyline.t_start_s = t_start;
  // The target drawn on the clay: the same path in slave space (registration
  // offset = slave start - master start, both at rest at engage).
  const Vec3 offset = cfg.slave_start.head<3>() - m0;
  std::vector<Vec3> target;
  for (std::size_t i = 1; i < master_path.size(); ++i) {
    target.push_back(master_path[i] + offset);
  }

  ClosedLoop loop(cfg);
  loop.step();
  loop.request(RequestKind::kEngage, mode);
  Row row;
  row.mode = mode;
  double total_len = 0.0;
  for (std::size_t i = 0; i + 1 < master_path.size(); ++i) {
    total_len += (master_path[i + 1] - master_path[i]).norm();
  }
  const double t_end = t_start + total_len / 0.05 + 0.5;
  double err_sum = 0.0;
  double depth_sum = 0.0;
  double lat_sum = 0.0;
  int contact = 0;
  int saturated = 0;
  bool have_prev = false;
  Vec3 prev_cut = Vec3::Zero();
  const auto wall0 = std::chrono::steady_clock::now();
  while (loop.time_s() < t_end) {
    const cutbox::sim::Sample& s = loop.step();
    ++row.cycles;
    const Vec4& p_s = s.p_s;
    if (loop.clay().in_contact(p_s)) {
      ++contact;
      err_sum += distance_to_path(target, p_s.head<3>());
      depth_sum += loop.clay().depth(p_s);
      const double lat = std::abs(s.tau_e.head<3>().dot(cutbox::l_dir(p_s(3))));
      lat_sum += lat;
      row.max_lat_N = std::max(row.max_lat_N, lat);
      if (have_prev) {
        row.cut_mm += (p_s.head<2>() - prev_cut.head<2>()).norm() * 1e3;
      }
      prev_cut = p_s.head<3>();
      have_prev = true;
    }
    row.max_fm_N = std::max(row.max_fm_N, s.out.master.wrench.head<3>().norm());
    if (s.out.status.limit_flags & (cutbox::kLimitMasterForceSat | cutbox::kLimitSlaveForceSat)) {
      ++saturated;
    }
    if (s.out.status.state == State::kFault) {
      break;
    }
  }
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  row.end_state = loop.last().out.status.state;
  row.fault = loop.last().out.status.fault;
  row.err_mm = contact > 0 ? err_sum / contact * 1e3 : 0.0;
  row.depth_mm = contact > 0 ? depth_sum / contact * 1e3 : 0.0;
  row.mean_lat_N = contact > 0 ? lat_sum / contact : 0.0;
  row.sat_pct = 100.0 * saturated / std::max<std::uint32_t>(row.cycles, 1);
  row.x_realtime = wall_s > 0.0 ? (row.cycles * cfg.params.loop.period_us * 1e-6) / wall_s : 0.0;
  return row;
}

const char* state_name(State s) {
  switch (s) {
    case State::kBoot:
      return "BOOT";
    case State::kIdle:
      return "IDLE";
    case State::kEngage:
      return "ENGAGE";
    case State::kActive:
      return "ACTIVE";
    case State::kFault:
      return "FAULT";
  }
  return "?";
}

const char* mode_name(Mode m) {
  switch (m) {
    case Mode::kNone:
      return "-";
    case Mode::kT:
      return "T";
    case Mode::kU:
      return "U";
    case Mode::kC:
      return "C";
  }
  return "?";
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string params_path;
  std::string store_path;
  auto app = cutbox::cli::make_app("cutbox-demo", kSynopsis, kDescription, kFooter);
  app->add_flag("--quick", quick, "a shorter cut (used by the test suite)");
  app->add_option("--params", params_path, "a parameter source (TOML values) over the defaults")->type_name("FILE");
  app->add_option("--store", store_path, "boot from a parameter store, as the box does (cutbox-param flash)")
      ->type_name("FILE");
  const int code = cutbox::cli::parse(*app, argc, argv);
  if (code >= 0) return code;
  if (!params_path.empty() && !store_path.empty()) {
    return cutbox::cli::usage_error(*app, "--params and --store exclude each other");
  }
  Params params = cutbox::default_params();
  std::uint16_t load_error = 0;
  if (!store_path.empty()) {
    // The box's boot: read the store once; Core validates again at BOOT.
    const cutbox::BootParams bp = cutbox::load_boot_params(store_path);
    std::printf("%s\n", bp.message.c_str());
    cutbox::Core boot(bp.params, bp.load_error);
    const cutbox::Outputs first = boot.step(0, cutbox::Inputs{});
    if (first.status.state == State::kFault) {
      std::fprintf(stderr, "cutbox-demo: the box stays in FAULT(PARAM_INVALID), sub-code 0x%04X (%s): not engaging\n",
                   static_cast<unsigned>(first.status.fault_sub),
                   cutbox::describe_param_subcode(first.status.fault_sub).c_str());
      return 1;
    }
    params = bp.params;
    load_error = bp.load_error;
  } else if (!params_path.empty()) {
    const cutbox::SourceResult r = cutbox::load_param_source(params_path);
    if (!r.ok()) {
      for (const auto& e : r.errors) {
        std::fprintf(stderr, "cutbox-demo: %s\n", e.message.c_str());
      }
      return 1;
    }
    params = r.params;
  }

  std::printf("cutbox demo: firmware core in closed loop, simulated time, no bus yet\n");
  std::printf("cut: bent line (%s), target depth 8 mm, in a 25 x 17 x 1.5 cm clay slab, 5 cm/s, scripted operator\n",
              quick ? "3 + 3 cm" : "5 + 5 cm");
  std::printf("%-4s %7s %-7s %-6s %7s %8s %7s %9s %10s %8s %6s %9s\n", "mode", "cycles", "state", "fault", "cut_mm",
              "depth_mm", "err_mm", "max_lat_N", "mean_lat_N", "max_fm_N", "sat_%", "x_realtime");
  int failures = 0;
  for (const Mode m : {Mode::kT, Mode::kU, Mode::kC}) {
    const Row r = run_mode(m, params, load_error, quick);
    std::printf("%-4s %7u %-7s %-6u %7.1f %8.1f %7.2f %9.2f %10.2f %8.2f %6.1f %9.0f\n", mode_name(r.mode), r.cycles,
                state_name(r.end_state), static_cast<unsigned>(r.fault), r.cut_mm, r.depth_mm, r.err_mm, r.max_lat_N,
                r.mean_lat_N, r.max_fm_N, r.sat_pct, r.x_realtime);
    if (r.end_state != State::kActive || r.cut_mm < 10.0) {
      ++failures;
    }
  }
  std::printf("err: mean planar distance of in-contact blade samples to the target path; lat: |f_e . l(a_s)|\n");
  if (failures > 0) {
    std::fprintf(stderr, "cutbox-demo: %d mode(s) did not complete the cut in ACTIVE\n", failures);
    return 1;
  }
  return 0;
}
