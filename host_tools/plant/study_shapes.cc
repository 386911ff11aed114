#include "plant/study_shapes.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <tuple>
#include <vector>

namespace cutbox::plant {

void StudyShape::clear() noexcept { n_ = 0; }

bool StudyShape::add(double x_m, double y_m) noexcept {
  const Vec2 p(x_m, y_m);
  if (n_ > 0 && (p - pts_[n_ - 1]).norm() < 1e-9) {
    return true;  // duplicate vertex: no segment
  }
  if (n_ >= kMaxPoints) {
    return false;
  }
  s_[n_] = n_ == 0 ? 0.0 : s_[n_ - 1] + (p - pts_[n_ - 1]).norm();
  pts_[n_++] = p;
  return true;
}

std::size_t StudyShape::segment_of(double s_m) const noexcept {
  if (n_ < 2) {
    return 0;
  }
  // First vertex with s_ > s_m, minus one: segment [i, i+1] holds s_m.
  const auto* begin = s_.data();
  const auto* end = s_.data() + n_;
  const auto* it = std::upper_bound(begin, end, s_m);
  std::size_t i = static_cast<std::size_t>(it - begin);
  i = i == 0 ? 0 : i - 1;
  return std::min(i, n_ - 2);
}

Vec2 StudyShape::point_at(double s_m) const noexcept {
  if (n_ == 0) {
    return Vec2::Zero();
  }
  if (n_ == 1) {
    return pts_[0];
  }
  const double s = std::clamp(s_m, 0.0, length_m());
  const std::size_t i = segment_of(s);
  const double seg = s_[i + 1] - s_[i];
  const double f = seg > 0.0 ? (s - s_[i]) / seg : 0.0;
  return pts_[i] + f * (pts_[i + 1] - pts_[i]);
}

Vec2 StudyShape::point_ext(double s_m) const noexcept {
  if (s_m > length_m()) {
    return point_at(length_m()) + (s_m - length_m()) * tangent_at(length_m());
  }
  if (s_m < 0.0) {
    return point_at(0.0) + s_m * tangent_at(0.0);
  }
  return point_at(s_m);
}

Vec2 StudyShape::tangent_at(double s_m) const noexcept {
  if (n_ < 2) {
    return Vec2(1.0, 0.0);
  }
  const std::size_t i = segment_of(std::clamp(s_m, 0.0, length_m()));
  const Vec2 d = pts_[i + 1] - pts_[i];
  const double len = d.norm();
  return len > 0.0 ? Vec2(d / len) : Vec2(1.0, 0.0);
}

double StudyShape::heading_at(double s_m) const noexcept {
  const Vec2 t = tangent_at(s_m);
  return std::atan2(t(1), t(0));
}

double StudyShape::project(const Vec2& p, double* dist_m) const noexcept {
  return project_local(p, 0.0, 0.0, length_m() + 1.0, dist_m);
}

double StudyShape::project_local(const Vec2& p, double s_from_m, double back_m, double ahead_m,
                                 double* dist_m) const noexcept {
  if (n_ < 2) {
    if (dist_m != nullptr) {
      *dist_m = n_ == 1 ? (p - pts_[0]).norm() : 0.0;
    }
    return 0.0;
  }
  const std::size_t i0 = segment_of(std::max(0.0, s_from_m - back_m));
  const std::size_t i1 = segment_of(std::min(length_m(), s_from_m + ahead_m));
  double best = std::numeric_limits<double>::infinity();
  double best_sq = best;  // the squared distance best is the root of
  double best_s = s_from_m;
  for (std::size_t i = i0; i <= i1; ++i) {
    // The closest point of segment [a, b] to p (parameter f in [0, 1]) and
    // its distance, the root taken only where it can win: the root is
    // monotonic, so a squared distance at or above best_sq has a distance at
    // or above best (a NaN compares false either way).
    const Vec2& a = pts_[i];
    const Vec2 d = pts_[i + 1] - a;
    const double len2 = d.squaredNorm();
    double f = len2 > 0.0 ? (p - a).dot(d) / len2 : 0.0;
    f = std::clamp(f, 0.0, 1.0);
    const double dist_sq = (a + f * d - p).squaredNorm();
    if (dist_sq < best_sq) {
      const double dist = std::sqrt(dist_sq);
      if (dist < best) {
        best = dist;
        best_sq = dist_sq;
        best_s = s_[i] + f * (s_[i + 1] - s_[i]);
      }
    }
  }
  if (dist_m != nullptr) {
    *dist_m = best;
  }
  return best_s;
}

bool make_study_shape(char name, StudyShape* out) noexcept {
  out->clear();
  switch (name) {
    case 'L': {
      for (int i = 0; i <= 160; ++i) {
        out->add(-0.08 + 0.001 * i, 0.0);
      }
      return true;
    }
    case 'B': {
      // 8 cm straight, 45 degree left arc of radius 4 cm, 4 cm straight:
      // 8 + 3.14 + 4 = 15.1 cm; starts at (-0.085, -0.03).
      const double x0 = -0.085;
      const double y0 = -0.03;
      const double r = 0.04;
      for (int i = 0; i <= 80; ++i) {
        out->add(x0 + 0.001 * i, y0);
      }
      const double cx = x0 + 0.08;
      const double cy = y0 + r;  // centre on the left (+y) side
      for (int deg = 1; deg <= 45; ++deg) {
        const double a = static_cast<double>(deg) * kPi / 180.0;
        out->add(cx + r * std::sin(a), cy - r * std::cos(a));
      }
      const double a = kPi / 4.0;
      const double ex = cx + r * std::sin(a);
      const double ey = cy - r * std::cos(a);
      for (int i = 1; i <= 40; ++i) {
        out->add(ex + 0.001 * i * std::cos(a), ey + 0.001 * i * std::sin(a));
      }
      return true;
    }
    case 'S': {
      for (int i = 0; i <= 160; ++i) {
        const double x = -0.08 + 0.001 * i;
        out->add(x, 0.02 * std::sin(2.0 * kPi * (x + 0.08) / 0.16));
      }
      return true;
    }
    default:
      return false;
  }
}

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) {
    return "";
  }
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (const char c : line) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(c);
    }
  }
  out.push_back(cur);
  return out;
}

bool parse_number(const std::string& text, double* out) {
  const std::string t = trim(text);
  if (t.empty()) {
    return false;
  }
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(t.c_str(), &end);
  if (end == nullptr || *end != '\0' || errno == ERANGE) {
    return false;
  }
  *out = v;
  return true;
}

}  // namespace

bool load_study_shape_csv(const std::string& path, StudyShape* out, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = path + ": cannot read: " + std::strerror(errno);
    return false;
  }
  out->clear();
  std::string line;
  int lineno = 0;
  bool have_header = false;
  std::size_t ix = 0;
  std::size_t iy = 0;
  double scale = 1.0;
  std::size_t rows = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') {
      continue;
    }
    const std::vector<std::string> cells = split_csv(t);
    if (!have_header) {
      std::vector<std::string> h;
      h.reserve(cells.size());
      for (const std::string& c : cells) {
        h.push_back(trim(c));
      }
      bool found = false;
      for (const auto& [xs, ys, sc] : {std::make_tuple("x_m", "y_m", 1.0), std::make_tuple("x_mm", "y_mm", 1e-3)}) {
        const auto fx = std::find(h.begin(), h.end(), xs);
        const auto fy = std::find(h.begin(), h.end(), ys);
        if (fx != h.end() && fy != h.end()) {
          ix = static_cast<std::size_t>(fx - h.begin());
          iy = static_cast<std::size_t>(fy - h.begin());
          scale = sc;
          found = true;
          break;
        }
      }
      if (!found) {
        *error = path;
        *error += ": header must name x_m,y_m or x_mm,y_mm (got ";
        *error += t;
        *error += ")";
        return false;
      }
      have_header = true;
      continue;
    }
    double x = 0.0;
    double y = 0.0;
    if (ix >= cells.size() || iy >= cells.size() || !parse_number(cells[ix], &x) || !parse_number(cells[iy], &y)) {
      *error = path;
      *error += ": line " + std::to_string(lineno) + ": not a number pair: ";
      *error += t;
      return false;
    }
    if (!std::isfinite(x) || !std::isfinite(y)) {
      *error = path + ": line " + std::to_string(lineno) + ": non-finite coordinates";
      return false;
    }
    if (!out->add(x * scale, y * scale)) {
      *error = path + ": more than " + std::to_string(StudyShape::kMaxPoints) + " vertices";
      return false;
    }
    ++rows;
  }
  if (!have_header) {
    *error = path + ": empty shape file";
    return false;
  }
  if (rows < 2 || !out->valid()) {
    *error = path + ": a shape needs at least 2 distinct vertices";
    return false;
  }
  return true;
}

bool write_study_shape_csv(const std::string& path, const StudyShape& shape) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    return false;
  }
  std::fputs("x_m,y_m\n", f);
  for (std::size_t i = 0; i < shape.size(); ++i) {
    std::fprintf(f, "%.9g,%.9g\n", shape.vertex(i)(0), shape.vertex(i)(1));
  }
  return std::fclose(f) == 0;
}

}  // namespace cutbox::plant
