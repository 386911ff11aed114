// Target shapes of the study (docs/trial.md, paper Sec. III): polylines in
// F_b (m) on the 25 x 17 cm clay slab (origin at its top centre).
//   L  a straight line, 16 cm along +x_b through the centre;
//   B  a bent line: 8 cm straight, a 45 degree left arc of radius 4 cm, 4 cm straight;
//   S  one period of a sinusoid, y = 2 cm sin(2 pi x / 16 cm), x in [-8, 8] cm
//      (smallest radius of curvature 3.2 cm, above the C law's R_min of 2 cm).
// The paper gives no dimensions; these fit the slab with 4.5 cm margin in x
// and are drawn at 1 mm vertex spacing (arcs at 1 degree).
// A user shape is a CSV as host_tools/analysis reads it (trial.py
// load_shape_csv): header naming x_m,y_m or x_mm,y_mm (other columns
// ignored), '#' comment lines and blank lines skipped, at least 2 vertices,
// finite values. Consecutive duplicate vertices are dropped (zero-length
// segments have no heading).
// Queries by arc length s (clamped to [0, length]); no allocation after build.
#pragma once

#include <array>
#include <cstddef>
#include <string>

#include "cutbox/types.h"

namespace cutbox::plant {

using Vec2 = Eigen::Matrix<double, 2, 1>;

class StudyShape {
 public:
  static constexpr std::size_t kMaxPoints = 4096;

  StudyShape() = default;

  /// Clears and appends vertices; false when full (the vertex is dropped).
  void clear() noexcept;
  bool add(double x_m, double y_m) noexcept;
  /// True when the shape has at least 2 distinct vertices.
  bool valid() const noexcept { return n_ >= 2; }

  std::size_t size() const noexcept { return n_; }
  const Vec2& vertex(std::size_t i) const noexcept { return pts_[i]; }
  double length_m() const noexcept { return n_ > 0 ? s_[n_ - 1] : 0.0; }

  /// Point and unit tangent at arc length s (clamped to [0, length]). Beyond
  /// the end (s > length) point_ext continues along the last tangent; before
  /// the start along the first.
  Vec2 point_at(double s_m) const noexcept;
  Vec2 point_ext(double s_m) const noexcept;
  Vec2 tangent_at(double s_m) const noexcept;
  double heading_at(double s_m) const noexcept;

  /// Arc length of the closest point of the shape to p over all segments.
  double project(const Vec2& p, double* dist_m = nullptr) const noexcept;
  /// Arc length of the closest point among the segments overlapping
  /// [s_from - back_m, s_from + ahead_m]: a local search for a tracker that
  /// moves along the shape (neighbouring lobes never capture it).
  double project_local(const Vec2& p, double s_from_m, double back_m, double ahead_m,
                       double* dist_m = nullptr) const noexcept;

 private:
  std::size_t segment_of(double s_m) const noexcept;
  std::array<Vec2, kMaxPoints> pts_{};
  std::array<double, kMaxPoints> s_{};
  std::size_t n_ = 0;
};

/// The built-in shape 'L', 'B' or 'S'; false for another letter.
bool make_study_shape(char name, StudyShape* out) noexcept;

/// Loads a user shape CSV (see above). False with *error ("PATH: ...").
bool load_study_shape_csv(const std::string& path, StudyShape* out, std::string* error);

/// Writes the shape as CSV, header x_m,y_m, %.9g. False when not writable.
bool write_study_shape_csv(const std::string& path, const StudyShape& shape);

}  // namespace cutbox::plant
