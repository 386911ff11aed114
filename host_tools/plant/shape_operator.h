// Shape operator: a scripted hand that cuts one shape each time it is started,
// relative to wherever the handle is then, and comes back to where it began.
// It is the operator of the device simulator (cutbox-sim --role master): the
// box engages T, U and C one after the other on the same devices, so each cut
// must start from the pose the previous one left and end where it started.
//
// A shape is a list of waypoints (offsets from the start pose, plus the hand's
// extra downward push) reached one after the other, each over its own duration,
// with a minimum-jerk profile (zero velocity and acceleration at every
// waypoint): plunge, cut, lift, back along the same path (yaw kept: the blade
// backs out of its slit), rest. The hand is the spring-damper of
// ScriptedOperator (OperatorParams::K_hand, D_hand) toward the reference pose.
//
// Depth. The box's laws map the master's motion 1:1 to the slave, and the clay
// pushes back k_normal x depth, which the slave's K_z must meet and the hand
// must press against (the same force is fed back): the handle goes down
//   slave_height + depth + depth x k_normal / K_z
// and the hand adds a push of k_normal x depth downwards while in the clay, as
// cutbox-demo does. slave_height is the blade tip's height above the clay at
// the start of the shape (the simulators' scene: 5 mm).
//
// Before the first start() and after the shape ends, the hand holds the last
// reference pose at rest. The deadman is pressed unless released.
// Time is the caller's (the master node's clock, seconds); no allocation.
#pragma once

#include <array>
#include <cstddef>

#include "cutbox/types.h"
#include "plant/scripted_operator.h"

namespace cutbox::plant {

enum class Shape : unsigned char {
  kHold = 0,   ///< stay at the start pose (a hand resting on the handle)
  kLine = 1,   ///< plunge, straight cut along the start yaw, lift, back
  kBend = 2,   ///< plunge, straight, turn 20 degrees left, straight, lift, back the same way
  kSlant = 3,  ///< as kLine, but the hand moves slant_rad off the blade's direction (yaw kept):
               ///< a sideways push the U and C constraints must hold against
  kIndex = 4,  ///< a cut of 3 x length_m with the handle's reach one length_m: plunge, cut a leg,
               ///< clutch (CONTROL_SPEC 8) and carry the handle back, twice, cut the third leg, lift,
               ///< and come back the same way (3 legs back, 2 clutches), so it ends where it began
};

/// "hold", "line", "bend", "slant"; nullptr for anything else.
const char* shape_name(Shape s) noexcept;
/// Parses a shape name; false when unknown.
bool parse_shape(const char* name, Shape* out) noexcept;

struct ShapeParams {
  Shape shape = Shape::kLine;
  double depth_m = 0.008;                 ///< target blade depth in the clay
  double length_m = 0.05;                 ///< cut length (bend: each of the two legs)
  double speed_mps = 0.025;               ///< mean speed along the cut
  double plunge_speed_mps = 0.02;         ///< mean vertical speed of plunge and lift
  double lead_in_s = 0.3;                 ///< rest at the start pose before moving
  double turn_rad = 20.0 * kPi / 180.0;   ///< bend: heading change at the vertex (left, +z_b)
  double turn_s = 0.6;                    ///< bend: duration of the turn at the vertex
  double slant_rad = 10.0 * kPi / 180.0;  ///< slant: hand direction minus the blade's yaw (left, +z_b)
  double slave_height_m = 0.005;          ///< blade tip above the clay when the shape starts
  double k_normal_N_per_m = 300.0;        ///< the clay's normal stiffness (ClayParams)
  double K_z_N_per_m = 150.0;             ///< the law's slave z stiffness (gains.K_z)
  double carry_speed_mps = 0.05;          ///< index: mean speed of the handle carried back while clutched
};

class ShapeOperator final : public OperatorModel {
 public:
  static constexpr std::size_t kMaxWaypoints = 32;

  ShapeOperator(const OperatorParams& op, const ShapeParams& shape, const Vec4& rest_pose) noexcept;

  /// Begins the shape at t_s from `pose` (the handle's pose now): the
  /// reference starts there, at rest, so the hand does not jerk.
  void start(double t_s, const Vec4& pose) noexcept;
  /// True from start() until the reference is back at rest at its end.
  bool running(double t_s) const noexcept { return started_ && t_s < t_end_s_; }
  bool started() const noexcept { return started_; }
  /// Duration of one shape from start() to its end (s).
  double duration_s() const noexcept;
  std::size_t starts() const noexcept { return starts_; }

  void set_deadman(bool pressed) noexcept { deadman_ = pressed; }
  /// The shape the next start() cuts (the geometry of the others is kept).
  void set_shape(Shape shape) noexcept {
    shape_.shape = shape;
    build();
  }
  Shape shape() const noexcept { return shape_.shape; }

  /// Reference pose / velocity and the push at t_s.
  Vec4 reference_pose(double t_s) const noexcept;
  Vec4 reference_vel(double t_s) const noexcept;
  Vec4 push(double t_s) const noexcept;
  /// The clutch button (kButtonClutch) is held during the index shape's carries.
  std::uint8_t buttons(double t_s) const noexcept override;
  /// Clutch presses in one shape (index: 4, else 0).
  std::size_t clutches_per_shape() const noexcept;

  Vec4 step_hand_wrench(double t_s, const Vec4& pm, const Vec4& vm) noexcept override;
  bool deadman(double t_s) const noexcept override;

 private:
  struct Waypoint {
    Vec4 offset = Vec4::Zero();  ///< from the start pose (x, y, z, yaw)
    double push_z_N = 0.0;       ///< extra hand force along z_b (negative: pressing down)
    double duration_s = 0.0;     ///< time to reach it from the previous waypoint
    bool clutch = false;         ///< the clutch button is held during this segment
  };
  void build() noexcept;
  void add(const Vec4& offset, double push_z_N, double duration_s, bool clutch = false) noexcept;
  /// index: a clutch at `at` (held from push `push_z_N` to none, carried by
  /// `carry`, released and the push restored).
  void add_clutch(const Vec4& at, const Vec4& carry, double push_z_N) noexcept;
  /// Segment index and phase in [0, 1] at t_s; index == count_ after the end.
  std::size_t segment_at(double t_s, double* phase, double* seg_s) const noexcept;

  OperatorParams op_;
  ShapeParams shape_;
  std::array<Waypoint, kMaxWaypoints> wp_{};
  std::size_t count_ = 0;
  Vec4 origin_ = Vec4::Zero();
  double t0_s_ = 0.0;
  double t_end_s_ = 0.0;
  bool started_ = false;
  bool deadman_ = true;
  std::size_t starts_ = 0;
};

}  // namespace cutbox::plant
