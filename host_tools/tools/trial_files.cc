#include "tools/trial_files.h"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <system_error>

#include "data_dir.h"
#include "study/candump.h"
#include "tools/tool_support.h"

namespace cutbox::tools {
namespace {

constexpr std::size_t kBlock = 1U << 20U;

void put_u32(std::string* b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b->push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
}

void put_u64(std::string* b, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) b->push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
}

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return (v != nullptr && v[0] != '\0') ? std::string(v) : fallback;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TrialFiles::~TrialFiles() {
  for (Out* o : {&log_, &csv_, &bin_}) {
    if (o->f != nullptr) std::fclose(o->f);
  }
}

bool TrialFiles::open(const std::string& dir, bool with_csv, std::string* error) {
  log_path_ = dir + "/trial.log";
  const std::string csv_path = dir + "/trial.csv";
  log_.f = std::fopen(log_path_.c_str(), "w");
  if (with_csv) {
    csv_.f = std::fopen(csv_path.c_str(), "w");
  } else {
    std::remove(csv_path.c_str());  // not one of an earlier run
  }
  bin_.f = std::fopen((dir + "/slave_state.bin").c_str(), "wb");
  if (log_.f == nullptr || (with_csv && csv_.f == nullptr) || bin_.f == nullptr) {
    *error = dir + ": cannot write trial.log / trial.csv / slave_state.bin";
    return false;
  }
  for (Out* o : {&log_, &csv_, &bin_}) o->buf.reserve(kBlock);
  csv_.buf =
      "t,ps_x,ps_y,ps_z,ps_a,fe_x,fe_y,fe_z,fe_lat,in_contact,pm_x,pm_y,pm_z,pm_a,state,mode,op_phase,s_m,dist_m,"
      "taum_x,taum_y,taum_z,taum_a,taus_x,taus_y,taus_z,taus_a\n";
  bin_.buf = "CUTBOXSS";
  put_u32(&bin_.buf, kSlaveStateBinVersion);
  put_u32(&bin_.buf, kSlaveStateBinRecord);
  return true;
}

void TrialFiles::flush(Out* o) {
  if (!o->buf.empty() && std::fwrite(o->buf.data(), 1, o->buf.size(), o->f) != o->buf.size()) {
    ok_ = false;
  }
  o->buf.clear();
}

void TrialFiles::frame(const proto::CanFrame& f) {
  study::append_candump_line(&log_.buf, f);
  if (log_.buf.size() > kBlock - 256U) flush(&log_);
  if (f.id != proto::kIdSlaveState) return;
  std::string& b = bin_.buf;
  put_u64(&b, f.timestamp_us);
  b.push_back(static_cast<char>(f.iface));
  b.push_back(static_cast<char>(f.len));
  b.push_back(static_cast<char>(f.fd ? 1 : 0));
  b.push_back(static_cast<char>(f.brs ? 1 : 0));
  b.append(4, '\0');
  const std::size_t n = std::min<std::size_t>(f.len, f.data.size());
  b.append(reinterpret_cast<const char*>(f.data.data()), n);
  b.append(f.data.size() - n, '\0');
  if (b.size() > kBlock - kSlaveStateBinRecord) flush(&bin_);
}

// One row per cycle, the text printf("%.6f,%.9g,...") gave, through
// study::to_chars_printf (what std::to_chars, and so printf, writes at that precision; faster).
void TrialFiles::num(double v, bool fixed, int precision) {
  std::string& rows = csv_.buf;
  char b[64];
  const std::chars_format fmt = fixed ? std::chars_format::fixed : std::chars_format::general;
  const std::to_chars_result t = study::to_chars_printf(b, b + sizeof b, v, fmt, precision);
  if (t.ec == std::errc{}) {
    rows.append(b, t.ptr);
  } else {  // not for any value a trial produces; printf then
    const int n = std::snprintf(b, sizeof b, fixed ? "%.*f" : "%.*g", precision, v);
    rows.append(b, n > 0 ? std::min<std::size_t>(static_cast<std::size_t>(n), sizeof b - 1) : 0U);
  }
  rows.push_back(',');
}

void TrialFiles::row(const study::CycleRow& r) {
  if (csv_.f == nullptr) return;
  std::string& rows = csv_.buf;
  num(r.t_s, true, 6);
  for (int i = 0; i < 4; ++i) num(r.ps(i), false, 9);
  for (int i = 0; i < 3; ++i) num(r.fe(i), false, 6);
  num(r.fe_lat, false, 6);
  rows += r.in_contact ? "1," : "0,";
  for (int i = 0; i < 4; ++i) num(r.pm(i), false, 9);
  rows += value_name("State", static_cast<int>(r.state));
  rows.push_back(',');
  rows += value_name("Mode", static_cast<int>(r.mode));
  rows.push_back(',');
  rows += std::to_string(static_cast<int>(r.op_phase));
  rows.push_back(',');
  num(r.s_track_m, false, 9);
  num(r.dist_m, false, 6);
  for (int i = 0; i < 4; ++i) num(r.tau_m(i), false, 6);
  for (int i = 0; i < 4; ++i) num(r.tau_s(i), false, 6);
  rows.back() = '\n';
  if (rows.size() > kBlock - 1024U) flush(&csv_);
}

bool TrialFiles::close() {
  for (Out* o : {&log_, &csv_, &bin_}) {
    if (o->f == nullptr) continue;
    flush(o);
    if (std::fclose(o->f) != 0) ok_ = false;
    o->f = nullptr;
  }
  return ok_;
}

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

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 0xCBF29CE484222325ULL;
  for (const char ch : s) {
    h ^= static_cast<unsigned char>(ch);
    h *= 0x100000001B3ULL;
  }
  return h;
}

nlohmann::ordered_json json_number(double v) {
  return std::isfinite(v) ? nlohmann::ordered_json(v) : nlohmann::ordered_json(nullptr);
}

bool read_json_object(const std::string& path, nlohmann::ordered_json* out) {
  std::ifstream in(path);
  if (!in) return false;
  nlohmann::ordered_json j = nlohmann::ordered_json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return false;
  *out = std::move(j);
  return true;
}

/// Runs cutbox-analyze on the trial's log: its metrics (null ones when it
/// failed, with *note saying why).
nlohmann::ordered_json run_analysis(const std::string& out_dir, const std::string& log_path,
                                    const std::string& shape_path, std::string* note) {
  const std::string analyze = paths::data_file("host_tools/analysis/cutbox-analyze");
  const std::string py = env_or("CUTBOX_PYTHON", "/usr/bin/python3");
  const std::string tmp_json = out_dir + "/.analysis.json";
  const std::string cmd = shell_quote(py) + " " + shell_quote(analyze) + " " + shell_quote(log_path) + " --shape " +
                          shell_quote(shape_path) + " --json " + shell_quote(tmp_json) + " > " +
                          shell_quote(out_dir + "/analysis.txt") + " 2>&1";
  const int sys = std::system(cmd.c_str());
  nlohmann::ordered_json j;
  if (sys == 0 && read_json_object(tmp_json, &j)) {
    std::remove(tmp_json.c_str());
    return j;
  }
  std::string out = read_text(out_dir + "/analysis.txt");
  while (!out.empty() && out.back() == '\n') out.pop_back();
  *note = "analysis failed (exit " + std::to_string(sys) + "): " + out;
  for (const char* k : {"time_s", "error_mm", "max_lat_N", "mean_lat_N", "roughness_mm"}) j[k] = nullptr;
  return j;
}

}  // namespace cutbox::tools
