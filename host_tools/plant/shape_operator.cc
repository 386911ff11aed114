#include "plant/shape_operator.h"

#include "cutbox/core_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace cutbox::plant {
namespace {

// Minimum-jerk profile on tau in [0, 1]: position and its derivative d/dtau.
double min_jerk(double tau) noexcept {
  const double t3 = tau * tau * tau;
  return t3 * (10.0 - 15.0 * tau + 6.0 * tau * tau);
}
double min_jerk_rate(double tau) noexcept {
  const double t2 = tau * tau;
  return 30.0 * t2 * (1.0 - 2.0 * tau + t2);
}

}  // namespace

const char* shape_name(Shape s) noexcept {
  switch (s) {
    case Shape::kHold:
      return "hold";
    case Shape::kLine:
      return "line";
    case Shape::kBend:
      return "bend";
    case Shape::kSlant:
      return "slant";
    case Shape::kIndex:
      return "index";
  }
  return nullptr;
}

bool parse_shape(const char* name, Shape* out) noexcept {
  for (const Shape s : {Shape::kHold, Shape::kLine, Shape::kBend, Shape::kSlant, Shape::kIndex}) {
    if (name != nullptr && std::strcmp(name, shape_name(s)) == 0) {
      *out = s;
      return true;
    }
  }
  return false;
}

ShapeOperator::ShapeOperator(const OperatorParams& op, const ShapeParams& shape, const Vec4& rest_pose) noexcept
    : op_(op), shape_(shape), origin_(rest_pose) {
  build();
}

void ShapeOperator::add(const Vec4& offset, double push_z_N, double duration_s, bool clutch) noexcept {
  if (count_ < kMaxWaypoints) {
    wp_[count_++] = Waypoint{offset, push_z_N, std::max(duration_s, 1e-3), clutch};
  }
}

void ShapeOperator::add_clutch(const Vec4& at, const Vec4& carry, double push_z_N) noexcept {
  // Press and let the push go (the box feeds nothing back while clutched, so a
  // hand still pressing would drive the handle down); carry the handle; hold
  // it still with the button down, so the box sees it at rest; release, and
  // wait with the push restored while the box re-registers and its feedback
  // returns (clutch.ramp_ms, 200 ms by default).
  const double carry_s = carry.head<3>().norm() / std::max(1e-3, shape_.carry_speed_mps);
  add(at, 0.0, 0.2, true);
  add(at + carry, 0.0, carry_s, true);
  add(at + carry, 0.0, 0.1, true);
  add(at + carry, push_z_N, 0.3, false);
}

void ShapeOperator::build() noexcept {
  count_ = 0;
  const ShapeParams& s = shape_;
  const double a0 = origin_(3);
  const double d = std::max(0.0, s.depth_m);
  // (see the header) handle travel down to reach depth d, and the hand's push
  const double dz = -(s.slave_height_m + d + (s.K_z_N_per_m > 0.0 ? d * s.k_normal_N_per_m / s.K_z_N_per_m : 0.0));
  const double push = -s.k_normal_N_per_m * d;
  const double t_z = std::abs(dz) / std::max(1e-3, s.plunge_speed_mps);
  const double t_leg = s.length_m / std::max(1e-3, s.speed_mps);
  auto at = [](double x, double y, double z, double yaw) { return Vec4(x, y, z, yaw); };
  add(Vec4::Zero(), 0.0, s.lead_in_s);  // rest at the start
  switch (s.shape) {
    case Shape::kHold:
      break;
    case Shape::kLine:
    case Shape::kSlant: {
      const double dir = a0 + (s.shape == Shape::kSlant ? s.slant_rad : 0.0);
      const double ux = s.length_m * std::cos(dir);
      const double uy = s.length_m * std::sin(dir);
      add(at(0.0, 0.0, dz, 0.0), push, t_z);  // plunge
      add(at(ux, uy, dz, 0.0), push, t_leg);  // cut
      add(at(ux, uy, 0.0, 0.0), 0.0, t_z);    // lift
      add(Vec4::Zero(), 0.0, t_leg);          // back above the start
      break;
    }
    case Shape::kBend: {
      const double a1 = a0 + s.turn_rad;
      const double x1 = s.length_m * std::cos(a0);
      const double y1 = s.length_m * std::sin(a0);
      const double x2 = x1 + s.length_m * std::cos(a1);
      const double y2 = y1 + s.length_m * std::sin(a1);
      add(at(0.0, 0.0, dz, 0.0), push, t_z);            // plunge
      add(at(x1, y1, dz, 0.0), push, t_leg);            // first leg
      add(at(x1, y1, dz, s.turn_rad), push, s.turn_s);  // turn at the vertex
      add(at(x2, y2, dz, s.turn_rad), push, t_leg);     // second leg
      add(at(x2, y2, 0.0, s.turn_rad), 0.0, t_z);       // lift
      add(at(x1, y1, 0.0, s.turn_rad), 0.0, t_leg);     // back along the second leg
      add(at(x1, y1, 0.0, 0.0), 0.0, s.turn_s);         // turn back
      add(Vec4::Zero(), 0.0, t_leg);                    // back along the first leg
      break;
    }
    case Shape::kIndex: {
      // Offsets are the handle's; the slave's travel is in the comments.
      const Vec4 leg(s.length_m * std::cos(a0), s.length_m * std::sin(a0), 0.0, 0.0);
      const Vec4 down = at(0.0, 0.0, dz, 0.0);
      add(down, push, t_z);                // plunge
      add(down + leg, push, t_leg);        // cut, slave at 1 leg
      add_clutch(down + leg, -leg, push);  // index
      add(down + leg, push, t_leg);        // cut, 2 legs
      add_clutch(down + leg, -leg, push);  // index
      add(down + leg, push, t_leg);        // cut, 3 legs
      add(leg, 0.0, t_z);                  // lift
      add(Vec4::Zero(), 0.0, t_leg);       // back, slave at 2 legs
      add_clutch(Vec4::Zero(), leg, 0.0);  // index forward
      add(Vec4::Zero(), 0.0, t_leg);       // back, 1 leg
      add_clutch(Vec4::Zero(), leg, 0.0);  // index forward
      add(Vec4::Zero(), 0.0, t_leg);       // back above the start
      break;
    }
  }
  add(Vec4::Zero(), 0.0, 0.3);  // rest at the end
}

double ShapeOperator::duration_s() const noexcept {
  double t = 0.0;
  for (std::size_t i = 0; i < count_; ++i) {
    t += wp_[i].duration_s;
  }
  return t;
}

void ShapeOperator::start(double t_s, const Vec4& pose) noexcept {
  origin_ = pose;
  t0_s_ = t_s;
  build();
  t_end_s_ = t0_s_ + duration_s();
  started_ = true;
  ++starts_;
}

std::size_t ShapeOperator::segment_at(double t_s, double* phase, double* seg_s) const noexcept {
  if (!started_) {
    *phase = 1.0;
    *seg_s = 1.0;
    return count_;
  }
  double t = t_s - t0_s_;
  if (t < 0.0) {
    *phase = 0.0;
    *seg_s = wp_[0].duration_s;
    return 0;
  }
  for (std::size_t i = 0; i < count_; ++i) {
    if (t < wp_[i].duration_s) {
      *phase = t / wp_[i].duration_s;
      *seg_s = wp_[i].duration_s;
      return i;
    }
    t -= wp_[i].duration_s;
  }
  *phase = 1.0;
  *seg_s = 1.0;
  return count_;
}

Vec4 ShapeOperator::reference_pose(double t_s) const noexcept {
  double phase = 0.0;
  double seg_s = 1.0;
  const std::size_t i = segment_at(t_s, &phase, &seg_s);
  if (i >= count_) {
    return origin_ + (started_ && count_ > 0 ? wp_[count_ - 1].offset : Vec4::Zero());
  }
  const Vec4 from = i == 0 ? Vec4::Zero() : wp_[i - 1].offset;
  return origin_ + from + min_jerk(phase) * (wp_[i].offset - from);
}

Vec4 ShapeOperator::reference_vel(double t_s) const noexcept {
  double phase = 0.0;
  double seg_s = 1.0;
  const std::size_t i = segment_at(t_s, &phase, &seg_s);
  if (i >= count_) {
    return Vec4::Zero();
  }
  const Vec4 from = i == 0 ? Vec4::Zero() : wp_[i - 1].offset;
  return (min_jerk_rate(phase) / seg_s) * (wp_[i].offset - from);
}

Vec4 ShapeOperator::push(double t_s) const noexcept {
  double phase = 0.0;
  double seg_s = 1.0;
  const std::size_t i = segment_at(t_s, &phase, &seg_s);
  double pz = 0.0;
  if (i >= count_) {
    pz = (started_ && count_ > 0) ? wp_[count_ - 1].push_z_N : 0.0;
  } else {
    const double from = i == 0 ? 0.0 : wp_[i - 1].push_z_N;
    pz = from + min_jerk(phase) * (wp_[i].push_z_N - from);
  }
  return Vec4(0.0, 0.0, pz, 0.0) + op_.push;
}

Vec4 ShapeOperator::step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept {
  return op_.K_hand.cwiseProduct(reference_pose(t_s) - pm) + op_.D_hand.cwiseProduct(reference_vel(t_s) - vm) +
         push(t_s);
}

std::uint8_t ShapeOperator::buttons(double t_s) const noexcept {
  double phase = 0.0;
  double seg_s = 1.0;
  const std::size_t i = segment_at(t_s, &phase, &seg_s);
  return (i < count_ && wp_[i].clutch) ? kButtonClutch : std::uint8_t{0};
}

std::size_t ShapeOperator::clutches_per_shape() const noexcept {
  std::size_t n = 0;
  for (std::size_t i = 0; i < count_; ++i) {
    n += (wp_[i].clutch && (i == 0 || !wp_[i - 1].clutch)) ? 1U : 0U;
  }
  return n;
}

bool ShapeOperator::deadman(double t_s) const noexcept {
  (void)t_s;
  return deadman_;
}

}  // namespace cutbox::plant
