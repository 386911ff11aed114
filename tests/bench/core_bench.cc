// Cost of one control cycle: Core::step() per mode (T, U, C in ACTIVE) and per
// state (IDLE, ENGAGE align, FAULT), Box::step() likewise (the core plus frame
// decoding, the E2E check and encoding of the commands and BOX_STATUS; with
// authentication: the states verified, the commands and BOX_STATUS sealed),
// Law::step() alone per mode, and one closed-loop cycle (core + plants at 10
// sub-steps). Also the MAC of one frame (DESIGN.md "Security profile";
// BM_MacSeal, BM_MacVerify) and Box::step() with both drain budgets full
// (BM_BoxStepFlood: wrong-MAC states, or valid KEY_HELLOs).
//
// One source, two programs:
// - core_bench (Google Benchmark): the BM_* benchmarks below.
// - core_step_count (built with CUTBOX_CORE_STEP_COUNT): runs N cycles of
//   Core::step() (or Box::step(), third argument "box") in ACTIVE in one mode
//   after engaging, for callgrind; it has its own main() and no benchmark
//   library in the counted process.
//
// Box runs: each cycle the bench encodes one MASTER_STATE and one SLAVE_STATE
// from the same moving inputs (proto::encode_state, as a node does; counters
// advancing, EchoCycle = the box's cycle, Enabled as commanded), seals them
// with the node's session key (the box holds the TEST keys; the handshake is
// the driver's first cycle) and hands them to Box::step(). The ns figures
// include that node-side encoding and sealing; the callgrind figure "Box::step
// inclusive" does not.
//
// Inputs. The master moves slowly along a closed lap (a rounded square: radius
// 8 cm with a 4-lobe ripple, 5 cm/s +-30 %, heave +-3 mm, heading along the
// motion, one lap per 10 s) read from a table computed once, so generating a
// frame is a few copies and never a trig call. The slave tracks the law's own
// desired pose p_sd (Outputs.trace.p_sd) with a first-order lag: holonomic in
// T, a unicycle in U and C (it translates only along its own cutting direction,
// which is what the U/C laws command). The contact wrench is non-zero and
// varies along the lap. Everything changes every cycle.
//
// Boundedness (why millions of cycles never fault): the lap is closed and
// 4-fold rotation symmetric and the laws are rotation equivariant, so the
// slave's excursion per lap cancels over the four quarters; in U and C the
// slave never slips sideways, so its lateral plane error stays zero; tracking
// error is about one cycle of travel. Yaw is reported wrapped to (-pi, pi] as
// a device does; the core unwraps it (the master yaw turns 2 pi per lap).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "box_keys_rig.h"
#include "cutbox/auth.h"
#include "cutbox/box.h"
#include "cutbox/core.h"
#include "cutbox/law.h"
#include "cutbox/node_codec.h"

#ifndef CUTBOX_CORE_STEP_COUNT
#include <benchmark/benchmark.h>

#include "sim/closed_loop.h"
#endif

namespace cutbox::bench {
namespace {

constexpr double kTwoPi = 2.0 * kPi;

// ------------------------------------------------------------------ the lap
constexpr int kLapCycles = 10000;        // cycles per lap (10 s at the default 1 kHz)
constexpr double kLapRadius_m = 0.08;    // mean radius
constexpr double kLapRipple = 0.03;      // radius ripple, 4 lobes: curvature about 7..18 1/m
constexpr double kLapSpeedRipple = 0.3;  // speed +-30 % along the lap, 4-fold
constexpr double kLapHeave_m = 0.003;    // z ripple, 4-fold

// Master centre of the lap and slave-to-master offset at engage (registration).
inline Vec4 master_centre() noexcept { return Vec4(0.0, 0.0, 0.05, 0.0); }
inline Vec4 slave_offset() noexcept { return Vec4(0.0, 0.0, -0.04, 0.0); }

// Slave tracking: fraction of the remaining error closed per cycle.
constexpr double kFollowGain = 0.5;

// IDLE / ENGAGE / FAULT inputs: the master translates along the lap with a yaw
// kHoldYaw + kHoldYawPerMetre x (x - x_centre), always >= 0.18 rad from the
// slave's (> align_tol_rad = 0.05: ENGAGE stays in align); the slave is on HOLD
// and only trembles (kHoldTremor x the master's excursion, a few um).
constexpr double kHoldYaw = 0.3;
constexpr double kHoldYawPerMetre = 1.5;
constexpr double kHoldTremor = 1e-4;

/// One cycle of the master on the lap.
struct LapSample {
  Vec4 pose = Vec4::Zero();    ///< master pose, yaw wrapped to (-pi, pi] as reported
  Vec4 vel = Vec4::Zero();     ///< finite difference of the pose (yaw unwrapped)
  Vec4 wrench = Vec4::Zero();  ///< contact wrench on the blade, F_b
  double yaw = 0.0;            ///< continuous yaw (lap 0); add Lap::yaw_per_lap per lap
};

struct Lap {
  std::vector<LapSample> samples;
  double yaw_per_lap = 0.0;  ///< continuous yaw gained over one lap (2 pi up to rounding)
};

Vec3 lap_point(double theta) noexcept {
  const double phi = theta + 0.25 * kLapSpeedRipple * std::sin(4.0 * theta);
  const double r = kLapRadius_m * (1.0 + kLapRipple * std::cos(4.0 * phi));
  const Vec4 c = master_centre();
  return Vec3(c(0) + r * std::cos(phi), c(1) + r * std::sin(phi), c(2) + kLapHeave_m * std::sin(4.0 * phi));
}

/// The lap for cycle period dt_s. Heading = direction of the last displacement,
/// so each step is exactly along the master's cutting direction.
Lap make_lap(double dt_s) {
  Lap lap;
  lap.samples.resize(kLapCycles);
  const auto theta = [](int k) { return kTwoPi * static_cast<double>(k) / static_cast<double>(kLapCycles); };
  const auto heading = [&](int k) {
    const Vec3 d = lap_point(theta(k)) - lap_point(theta(k - 1));
    return wrap(std::atan2(d(1), d(0)));
  };
  double yaw = heading(0);
  double prev_heading = yaw;
  for (int k = 0; k < kLapCycles; ++k) {
    const double th = theta(k);
    const Vec3 p = lap_point(th);
    const Vec3 d = p - lap_point(theta(k - 1));
    const double h = heading(k);
    const double dyaw = wrap(h - prev_heading);
    yaw += dyaw;
    prev_heading = h;
    LapSample& s = lap.samples[static_cast<std::size_t>(k)];
    s.pose = make_vec4(p, h);
    s.vel = make_vec4(d / dt_s, dyaw / dt_s);
    s.yaw = yaw;
    const double f_fwd = -(2.0 + 0.5 * std::sin(8.0 * th));  // cutting resistance
    const double f_lat = 0.4 * std::sin(6.0 * th);
    const double f_up = 1.5 + 0.3 * std::cos(4.0 * th);
    s.wrench = make_vec4(f_fwd * u_dir(h) + f_lat * l_dir(h) + f_up * z_b(), 0.02 * std::sin(4.0 * th));
  }
  lap.yaw_per_lap = yaw + wrap(heading(kLapCycles) - prev_heading) - lap.samples[0].yaw;
  return lap;
}

/// The lap of the default parameters (built once).
const Lap& default_lap() {
  static const Lap lap = make_lap(static_cast<double>(default_params().loop.period_us) * 1e-6);
  return lap;
}

// ------------------------------------------------------------------ the slave
/// A slave that closes kFollowGain of its error to p_sd per cycle. Holonomic
/// (T) or a unicycle (U, C: it yaws toward p_sd's yaw, then translates only
/// along its new cutting direction). Its yaw is continuous, in the same frame
/// as p_sd (the core's unwrapped one); reported() carries it wrapped.
class SlaveModel {
 public:
  SlaveModel(const Vec4& pose, bool unicycle, double dt_s) noexcept
      : pose_(pose), reported_(pose), unicycle_(unicycle), inv_dt_(1.0 / dt_s) {
    reported_(3) = wrap(pose(3));
    cos_ = std::cos(pose(3));
    sin_ = std::sin(pose(3));
  }

  /// One cycle toward p_sd.
  void track(const Vec4& p_sd) noexcept {
    const double da = kFollowGain * (p_sd(3) - pose_(3));
    pose_(3) += da;
    double a = reported_(3) + da;
    a = (a > kPi) ? a - kTwoPi : ((a <= -kPi) ? a + kTwoPi : a);
    Vec3 move;
    if (unicycle_) {
      rotate(da);
      const double fwd = kFollowGain * ((p_sd(0) - pose_(0)) * cos_ + (p_sd(1) - pose_(1)) * sin_);
      move = Vec3(fwd * cos_, fwd * sin_, kFollowGain * (p_sd(2) - pose_(2)));
    } else {
      move = kFollowGain * (p_sd.head<3>() - pose_.head<3>());
    }
    pose_.head<3>() += move;
    reported_.head<3>() = pose_.head<3>();
    reported_(3) = a;
    vel_ = make_vec4(move * inv_dt_, da * inv_dt_);
  }

  const Vec4& reported() const noexcept { return reported_; }  ///< yaw wrapped
  const Vec4& pose() const noexcept { return pose_; }          ///< yaw continuous
  const Vec4& vel() const noexcept { return vel_; }

 private:
  /// (cos, sin) of the yaw advanced by da: Taylor for the small per-cycle
  /// steps (error < 1e-14 for |da| <= 0.05), exact otherwise.
  void rotate(double da) noexcept {
    double c = 0.0;
    double s = 0.0;
    if (std::abs(da) <= 0.05) {
      const double d2 = da * da;
      c = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 / 720.0));
      s = da * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)));
      const double nc = cos_ * c - sin_ * s;
      sin_ = sin_ * c + cos_ * s;
      cos_ = nc;
    } else {
      cos_ = std::cos(pose_(3));
      sin_ = std::sin(pose_(3));
    }
  }

  Vec4 pose_;
  Vec4 reported_;
  Vec4 vel_ = Vec4::Zero();
  double cos_ = 1.0;
  double sin_ = 0.0;
  bool unicycle_ = false;
  double inv_dt_ = 1000.0;
};

// ------------------------------------------------------------------ frames
/// The inputs of one run: the master on the lap, the slave tracking (ACTIVE
/// runs) or on HOLD. fill_*() writes this cycle's frames; advance*() moves on.
class Scenario {
 public:
  explicit Scenario(Mode mode, double dt_s = static_cast<double>(default_params().loop.period_us) * 1e-6)
      : lap_(default_lap()),
        slave_(lap_.samples[0].pose + slave_offset(), mode == Mode::kU || mode == Mode::kC, dt_s),
        slave_hold_(lap_.samples[0].pose + slave_offset()) {
    slave_hold_(3) = 0.0;
  }

  /// ACTIVE frames: master on the lap, slave from the tracking model.
  void fill_active(Inputs& in) const noexcept {
    const LapSample& m = lap_.samples[index_];
    in.master.state.pose = m.pose;
    in.master.state.vel = m.vel;
    in.slave.state.pose = slave_.reported();
    in.slave.state.vel = slave_.vel();
    in.slave.state.wrench = m.wrench;
  }

  /// Law inputs of the ACTIVE frames (continuous yaw: a law does not unwrap).
  void fill_law(LawInput& li) const noexcept {
    const LapSample& m = lap_.samples[index_];
    li.p_m = m.pose;
    li.p_m(3) = m.yaw + lap_yaw_;
    li.v_m = m.vel;
    li.p_s = slave_.pose();
    li.v_s = slave_.vel();
    li.tau_e = m.wrench;
  }

  /// IDLE / ENGAGE / FAULT frames: master translating with a yaw kept away
  /// from the slave's, slave on HOLD trembling by a few micrometres.
  void fill_hold(Inputs& in) const noexcept {
    const LapSample& m = lap_.samples[index_];
    const double dx = m.pose(0) - master_centre()(0);
    in.master.state.pose = m.pose;
    in.master.state.pose(3) = kHoldYaw + kHoldYawPerMetre * dx;
    in.master.state.vel = m.vel;
    in.master.state.vel(3) = kHoldYawPerMetre * m.vel(0);
    in.slave.state.pose = slave_hold_ + kHoldTremor * (m.pose - master_centre());
    in.slave.state.pose(3) = slave_hold_(3) + kHoldTremor * dx;
    in.slave.state.vel = kHoldTremor * m.vel;
    in.slave.state.vel(3) = kHoldTremor * m.vel(0);
    in.slave.state.wrench = m.wrench;
  }

  /// Next cycle of an ACTIVE run: the slave tracks this cycle's p_sd.
  void advance_active(const Vec4& p_sd) noexcept {
    slave_.track(p_sd);
    advance();
  }

  /// Next cycle on the lap.
  void advance() noexcept {
    if (++index_ == lap_.samples.size()) {
      index_ = 0;
      lap_yaw_ += lap_.yaw_per_lap;
    }
  }

  /// The pose the master holds during engage (lap start, at rest).
  void fill_at_rest(Inputs& in) const noexcept {
    in.master.state.pose = lap_.samples[0].pose;
    in.master.state.vel = Vec4::Zero();
    in.slave.state.pose = slave_.reported();
    in.slave.state.vel = Vec4::Zero();
    in.slave.state.wrench = lap_.samples[0].wrench;
  }

  const SlaveModel& slave() const noexcept { return slave_; }

 private:
  const Lap& lap_;
  SlaveModel slave_;
  Vec4 slave_hold_;
  std::size_t index_ = 1;  // sample 0 is the engage pose
  double lap_yaw_ = 0.0;
};

// ------------------------------------------------------------------ the core
/// One Core fed in place: one valid frame per node per cycle, deadman pressed,
/// buses healthy. Cheaper per cycle than tests/unit/core_rig.h's Rig (which
/// copies Inputs and Outputs several times per cycle), so the timings are the
/// core's.
class CoreDriver {
 public:
  explicit CoreDriver(const Params& p = default_params()) noexcept : core_(p), period_us_(p.loop.period_us) {
    for (NodeInput* n : {&in_.master, &in_.slave}) {
      n->frame_count = 1;
      n->verdicts[0] = E2eVerdict::kValid;
      n->has_new_state = true;
    }
    in_.master.state.deadman = true;
  }

  /// One cycle at the current time; time then advances one period.
  Outputs step() noexcept {
    in_.master.arrival_us = now_us_;
    in_.slave.arrival_us = now_us_;
    // Conforming nodes: answering the previous command with its Enable.
    in_.master.echo_cycle = core_.next_cycle() - 1U;
    in_.slave.echo_cycle = core_.next_cycle() - 1U;
    in_.master.enabled = prev_.master.enable;
    in_.slave.enabled = prev_.slave.enable;
    Outputs out = core_.step(now_us_, in_);
    prev_ = out;
    now_us_ += period_us_;
    return out;
  }

  /// One cycle carrying a new operator request (an edge), then no request.
  Outputs step_with_request(RequestKind kind, Mode mode) noexcept {
    in_.ops[0].present = true;
    in_.ops[0].seq = ++seq_;
    in_.ops[0].kind = kind;
    in_.ops[0].mode = mode;
    in_.op_count = 1;
    Outputs out = step();
    in_.op_count = 0;
    return out;
  }

  Inputs& in() noexcept { return in_; }
  State state() const noexcept { return core_.state(); }
  std::uint32_t period_us() const noexcept { return period_us_; }

 private:
  Outputs prev_;
  Core core_;
  Inputs in_;
  std::uint64_t now_us_ = 1'000'000;
  std::uint32_t period_us_ = 1000;
  std::uint8_t seq_ = 0;
};

/// The same as CoreDriver, through Box::step(): the node states of in() are
/// encoded into one MASTER_STATE and one SLAVE_STATE frame per cycle (and an
/// OPERATOR_CMD for a request), Box::step() decodes, authenticates and judges
/// them, steps the core and encodes and seals MASTER_CMD, SLAVE_CMD and (every
/// 10th cycle) BOX_STATUS. Authentication: the box holds the public TEST keys; the
/// constructor runs the handshake cycle (the two KEY_HELLOs, the nodes adopt
/// their KEY_SESSIONs); from then on the node side seals every state (one
/// CMAC each, in the ns figures; not in "Box::step inclusive") and the
/// console its requests.
///
/// Floods (both drain budgets full, Box::kRxBudgetPerBus frames on the master
/// and on the slave bus each cycle):
///   kWrongMac  the node's real state first, then kRxBudgetPerBus - 1 copies
///              with a wrong MAC (valid CRC): every one is verified and fails
///              (the box faults at once: the node babbles; MASTER_E2E);
///   kHellos    the nodes silent, kRxBudgetPerBus valid KEY_HELLOs per bus
///              (each with its own Nonce, as recorded ones replayed): every one
///              is verified under the long-term key; the link not being live,
///              one per link per Box::kKeySessionGapUs installs a session key
///              (the KDF and Nettle's key schedule) and is answered, the rest
///              are refused.
enum class Flood { kNone, kWrongMac, kHellos };

class BoxDriver {
 public:
  explicit BoxDriver(const Params& p = default_params(), Flood flood = Flood::kNone) noexcept
      : box_(p, 0, keys_.attach(BoxConfig{})), period_us_(p.loop.period_us), flood_(flood) {
    in_.master.state.deadman = true;
    console_.use_session(box_.session());
    // The handshake cycle.
    frames_[0] = master_.hello(kBusMaster);
    frames_[1] = slave_.hello(kBusSlave);
    const Box::TxBatch& tx = box_.step(CycleInput{now_us_, frames_.data(), 2});
    master_.take(tx);
    slave_.take(tx);
    now_us_ += period_us_;
    cycle_ = box_.outputs().status.cycle;
    if (flood_ == Flood::kHellos) {
      // Hellos of earlier boots of each node (valid MACs, distinct Nonces), made once.
      for (std::size_t i = 0; i < hellos_[0].size(); ++i) {
        test::NodeLink m(auth::Link::kMaster, 0x1000 + i);
        test::NodeLink s(auth::Link::kSlave, 0x2000 + i);
        hellos_[0][i] = m.hello(kBusMaster);
        hellos_[1][i] = s.hello(kBusSlave);
      }
    }
  }

  const Outputs& step() noexcept {
    std::size_t n = 0;
    if (flood_ == Flood::kHellos) {
      // The nodes are silent (their links not live): every hello installs a key.
      for (std::size_t b = 0; b < 2; ++b) {
        for (std::size_t i = 0; i < Box::kRxBudgetPerBus; ++i) {
          frames_[n++] = hellos_[b][(next_hello_ + i) % hellos_[b].size()];
        }
      }
      next_hello_ = (next_hello_ + Box::kRxBudgetPerBus) % hellos_[0].size();
    } else {
      for (std::size_t k = 0; k < 2; ++k) {
        proto::StateView v;
        v.state = k == 0 ? in_.master.state : in_.slave.state;
        // A conforming node: Enabled as the command it answers asked (as
        // CoreDriver; a constant 1 is SLAVE_DISABLED in ENGAGE's align phase).
        v.enabled = k == 0 ? box_.outputs().master.enable : box_.outputs().slave.enable;
        v.echo_cycle = cycle_;
        proto::CanFrame& f = frames_[n++];
        const proto::Msg m = k == 0 ? proto::Msg::kMasterState : proto::Msg::kSlaveState;
        proto::encode_state(m, v, counter_[k]++, &f);
        f.iface = k == 0 ? kBusMaster : kBusSlave;
        f.timestamp_us = now_us_;
        test::NodeLink& node = k == 0 ? master_ : slave_;
        node.end().seal(m, node.freshness(cycle_), &f);
        if (flood_ == Flood::kWrongMac) {
          for (std::size_t i = 1; i < Box::kRxBudgetPerBus; ++i) {
            proto::CanFrame& g = frames_[n++];
            g = f;
            test::spoil_mac(&g);
          }
        }
      }
    }
    if (op_pending_) {
      frames_[n++] = sealed_request(console_.end(), op_, op_counter_++);
      op_pending_ = false;
    }
    box_.step(CycleInput{now_us_, frames_.data(), n});
    now_us_ += period_us_;
    cycle_ = box_.outputs().status.cycle;
    return box_.outputs();
  }

  const Outputs& step_with_request(RequestKind kind, Mode mode) noexcept {
    op_.request = kind;
    op_.mode = mode;
    op_.seq = ++seq_;
    op_pending_ = true;
    return step();
  }

  Inputs& in() noexcept { return in_; }
  State state() const noexcept { return box_.core().state(); }
  const Box& box() const noexcept { return box_; }

 private:
  test::BoxKeys keys_;  // before the Box: its provider points into the ring
  Box box_;
  test::NodeLink master_{auth::Link::kMaster, test::kMasterNonce};
  test::NodeLink slave_{auth::Link::kSlave, test::kSlaveNonce};
  test::ConsoleLink console_;
  Inputs in_;  // only the node states are used
  std::array<proto::CanFrame, Box::kMaxRxPerCycle + 1> frames_{};
  std::array<std::array<proto::CanFrame, Box::kRxBudgetPerBus + 1>, 2> hellos_{};
  std::size_t next_hello_ = 0;
  std::array<std::uint8_t, 2> counter_{};
  proto::OperatorView op_;
  bool op_pending_ = false;
  std::uint8_t op_counter_ = 0;
  std::uint8_t seq_ = 0;
  std::uint32_t cycle_ = 0;
  std::uint64_t now_us_ = 1'000'000;
  std::uint32_t period_us_ = 1000;
  Flood flood_ = Flood::kNone;
};

/// The box's MAC work of one nominal cycle at 1 kHz, alone: verify
/// the MASTER_STATE and the SLAVE_STATE, seal MASTER_CMD and SLAVE_CMD, and
/// every 10th cycle seal BOX_STATUS on the master and the slave bus (the
/// periodic status at 100 Hz); auth::seal includes redoing the frame's CRC.
/// The states are not sealed anew each cycle, so their verifies fail: a verify
/// costs the same either way (the whole tag computed, compared in constant time).
class MacCycleDriver {
 public:
  MacCycleDriver() noexcept : ring_(test_key_store()) {
    for (const auth::Link l : {auth::Link::kMaster, auth::Link::kSlave, auth::Link::kConsole}) {
      auth::install_session_key(ring_.provider(), auth::slot_long_term(l), auth::slot_session(l), l, 0x5E55ULL,
                                test::kMasterNonce, l != auth::Link::kConsole);
    }
    proto::StateView v;
    v.state.pose = Vec4(0.01, -0.02, 0.05, 0.3);
    proto::encode_state(proto::Msg::kMasterState, v, 1, &master_state_);
    proto::encode_state(proto::Msg::kSlaveState, v, 1, &slave_state_);
    proto::CommandView c;
    c.box_state = State::kActive;
    c.enable = true;
    c.wrench = Vec4(1.0, -0.5, 0.25, 0.01);
    proto::encode_command(proto::Msg::kMasterCmd, c, 1, &master_cmd_);
    proto::encode_command(proto::Msg::kSlaveCmd, c, 1, &slave_cmd_);
    proto::StatusView st;
    proto::encode_status(st, 1, &status_);
  }
  /// One cycle's MACs; the number of MACs computed.
  int cycle(std::uint64_t c) noexcept {
    const auto p = ring_.provider();
    ok_ += auth::verify(p, auth::slot_session(auth::Link::kMaster), proto::Msg::kMasterState, c - 1U, master_state_)
               ? 1
               : 0;
    ok_ +=
        auth::verify(p, auth::slot_session(auth::Link::kSlave), proto::Msg::kSlaveState, c - 1U, slave_state_) ? 1 : 0;
    auth::seal(p, auth::slot_session(auth::Link::kMaster), proto::Msg::kMasterCmd, c, &master_cmd_);
    auth::seal(p, auth::slot_session(auth::Link::kSlave), proto::Msg::kSlaveCmd, c, &slave_cmd_);
    if (c % 10U != 0) {
      return 4;
    }
    auth::seal(p, auth::slot_session(auth::Link::kConsole), proto::Msg::kBoxStatus, c, &status_);
    auth::seal(p, auth::slot_session(auth::Link::kConsole), proto::Msg::kBoxStatus, c, &status_);
    return 6;
  }
  const proto::CanFrame& frame() const noexcept { return master_cmd_; }
  long verified() const noexcept { return ok_; }

 private:
  KeyRing ring_;
  proto::CanFrame master_state_;
  proto::CanFrame slave_state_;
  proto::CanFrame master_cmd_;
  proto::CanFrame slave_cmd_;
  proto::CanFrame status_;
  long ok_ = 0;
};

/// The MAC of one frame: auth::seal or auth::verify of a
/// MASTER_STATE under a session key of Nettle's pre-keyed CMAC (what the box
/// does per state received, per command and status sent).
class MacDriver {
 public:
  MacDriver() noexcept : ring_(test_key_store()) {
    const auth::Link l = auth::Link::kMaster;
    auth::install_session_key(ring_.provider(), auth::slot_long_term(l), auth::slot_session(l), l, 0x5E55ULL,
                              test::kMasterNonce, true);
    proto::StateView v;
    v.state.pose = Vec4(0.01, -0.02, 0.05, 0.3);
    v.echo_cycle = 12345;
    proto::encode_state(proto::Msg::kMasterState, v, 7, &frame_);
    auth::seal(ring_.provider(), slot(), proto::Msg::kMasterState, v.echo_cycle, &frame_);
  }
  void seal(std::uint64_t freshness) noexcept {
    auth::seal(ring_.provider(), slot(), proto::Msg::kMasterState, freshness, &frame_);
  }
  bool verify(std::uint64_t freshness) noexcept {
    return auth::verify(ring_.provider(), slot(), proto::Msg::kMasterState, freshness, frame_);
  }
  const proto::CanFrame& frame() const noexcept { return frame_; }

 private:
  static std::uint8_t slot() noexcept { return auth::slot_session(auth::Link::kMaster); }
  KeyRing ring_;
  proto::CanFrame frame_;
};

/// Boots, engages `mode` with both devices at rest at the lap start and runs
/// through align and ramp. True when ACTIVE within 5000 cycles.
template <typename Driver>
bool engage_active(Driver& d, Scenario& sc, Mode mode) noexcept {
  sc.fill_at_rest(d.in());
  d.step();  // BOOT -> IDLE
  d.step_with_request(RequestKind::kEngage, mode);
  for (int i = 0; i < 5000 && d.state() == State::kEngage; ++i) {
    d.step();
  }
  return d.state() == State::kActive;
}

[[maybe_unused]] const char* mode_name(Mode m) noexcept {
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

#ifndef CUTBOX_CORE_STEP_COUNT
// ================================================================== benchmarks

std::string left_state(const char* what, const Outputs& out) {
  return std::string(what) + ": left the state (now state " + std::to_string(static_cast<int>(out.status.state)) +
         ", fault " + std::to_string(static_cast<int>(out.status.fault)) + " sub " +
         std::to_string(out.status.fault_sub) + ", event " + std::to_string(static_cast<int>(out.status.event)) +
         ", cycle " + std::to_string(out.status.cycle) + ")";
}

/// Core::step() in ACTIVE, `mode`, with moving inputs. Skips with an error if
/// the core ever leaves ACTIVE.
template <typename Driver>
void core_step_active(benchmark::State& state, Mode mode) {
  auto driver = std::make_unique<Driver>();
  Scenario sc(mode);
  if (!engage_active(*driver, sc, mode)) {
    state.SkipWithError("engage did not reach ACTIVE");
    return;
  }
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    sc.fill_active(driver->in());
    Outputs out = driver->step();
    benchmark::DoNotOptimize(out);
    if (out.status.state != State::kActive) {
      state.SkipWithError(left_state("ACTIVE", out).c_str());
      break;
    }
    sc.advance_active(out.trace.p_sd);
  }
  state.SetItemsProcessed(state.iterations());
}

/// Core::step() in IDLE (booted, never engaged), moving inputs, deadman pressed.
template <typename Driver>
void core_step_idle(benchmark::State& state) {
  auto driver = std::make_unique<Driver>();
  Scenario sc(Mode::kNone);
  sc.fill_hold(driver->in());
  driver->step();  // BOOT -> IDLE
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    sc.fill_hold(driver->in());
    Outputs out = driver->step();
    benchmark::DoNotOptimize(out);
    if (out.status.state != State::kIdle) {
      state.SkipWithError(left_state("IDLE", out).c_str());
      break;
    }
    sc.advance();
  }
  state.SetItemsProcessed(state.iterations());
}

/// Core::step() in ENGAGE, align phase: the master's yaw is kept >= 0.18 rad
/// from the slave's (tolerance 0.05), so align never completes. align_timeout_ms
/// is at its maximum (60 s = 60000 cycles); before it expires the run
/// disengages and engages again, two cycles outside the timing.
template <typename Driver>
void core_step_engage(benchmark::State& state) {
  Params p = default_params();
  p.engage.align_timeout_ms = 60000;
  const auto reengage_every = static_cast<std::uint32_t>(p.engage.align_timeout_ms * 1000U / p.loop.period_us) - 1000U;
  auto driver = std::make_unique<Driver>(p);
  Scenario sc(Mode::kNone);
  sc.fill_hold(driver->in());
  driver->step();  // BOOT -> IDLE
  driver->step_with_request(RequestKind::kEngage, Mode::kU);
  if (driver->state() != State::kEngage) {
    state.SkipWithError("engage refused");
    return;
  }
  std::uint32_t in_align = 0;
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    sc.fill_hold(driver->in());
    Outputs out = driver->step();
    benchmark::DoNotOptimize(out);
    if (out.status.state != State::kEngage || out.status.phase != EngagePhase::kAlign) {
      state.SkipWithError(left_state("ENGAGE align", out).c_str());
      break;
    }
    sc.advance();
    if (++in_align == reengage_every) {
      state.PauseTiming();
      sc.fill_hold(driver->in());
      driver->step_with_request(RequestKind::kDisengage, Mode::kNone);
      sc.advance();
      sc.fill_hold(driver->in());
      driver->step_with_request(RequestKind::kEngage, Mode::kU);
      sc.advance();
      in_align = 0;
      state.ResumeTiming();
    }
  }
  state.SetItemsProcessed(state.iterations());
}

/// Core::step() in FAULT (SLAVE_NODE_FAULT latched from ENGAGE, never reset),
/// moving inputs.
template <typename Driver>
void core_step_fault(benchmark::State& state) {
  auto driver = std::make_unique<Driver>();
  Scenario sc(Mode::kNone);
  sc.fill_hold(driver->in());
  driver->step();  // BOOT -> IDLE
  driver->step_with_request(RequestKind::kEngage, Mode::kT);
  driver->in().slave.state.node_fault = true;
  driver->in().slave.state.node_fault_code = 7;
  driver->step();
  driver->in().slave.state.node_fault = false;
  driver->in().slave.state.node_fault_code = 0;
  if (driver->state() != State::kFault) {
    state.SkipWithError("could not latch a fault");
    return;
  }
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    sc.fill_hold(driver->in());
    Outputs out = driver->step();
    benchmark::DoNotOptimize(out);
    if (out.status.state != State::kFault) {
      state.SkipWithError(left_state("FAULT", out).c_str());
      break;
    }
    sc.advance();
  }
  state.SetItemsProcessed(state.iterations());
}

enum class Case { kT, kU, kC, kIdle, kEngage, kFault };

template <typename Driver>
void run_case(benchmark::State& state, Case c) {
  switch (c) {
    case Case::kT:
      return core_step_active<Driver>(state, Mode::kT);
    case Case::kU:
      return core_step_active<Driver>(state, Mode::kU);
    case Case::kC:
      return core_step_active<Driver>(state, Mode::kC);
    case Case::kIdle:
      return core_step_idle<Driver>(state);
    case Case::kEngage:
      return core_step_engage<Driver>(state);
    case Case::kFault:
      return core_step_fault<Driver>(state);
  }
}

void BM_CoreStep(benchmark::State& state, Case c) { run_case<CoreDriver>(state, c); }

/// Box::step(): the same cases with frames (node-side encoding of the two
/// state frames included in the time).
void BM_BoxStep(benchmark::State& state, Case c) { run_case<BoxDriver>(state, c); }

/// The MAC of one frame: auth::seal (fills the 8 MAC bytes and
/// redoes the CRC) and auth::verify of a 64-byte MASTER_STATE, Nettle's
/// AES-128-CMAC under a pre-keyed session key; the freshness changes every call.
void BM_MacSeal(benchmark::State& state) {
  MacDriver d;
  std::uint64_t fr = 1;
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    d.seal(fr++);
    benchmark::DoNotOptimize(d.frame());
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_MacVerify(benchmark::State& state) {
  MacDriver d;
  std::uint64_t fr = 1;
  bool any = false;
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    any = d.verify(fr++) || any;  // fails (the frame was sealed for another freshness): the full compare runs
    benchmark::DoNotOptimize(any);
  }
  state.SetItemsProcessed(state.iterations());
}

/// The box's MAC work of one nominal cycle (MacCycleDriver): the budget of
/// DESIGN.md "Security profile" is 2 us. macs = MACs per cycle (4.2 on average).
void BM_MacNominalCycle(benchmark::State& state) {
  MacCycleDriver d;
  std::uint64_t c = 1;
  long macs = 0;
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    macs += d.cycle(c++);
    benchmark::DoNotOptimize(d.frame());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["macs"] = static_cast<double>(macs) / static_cast<double>(std::max<long>(1, state.iterations()));
}

/// Box::step() with both drain budgets full: 64 frames on the master bus and
/// 64 on the slave bus every cycle (Flood, BoxDriver). kWrongMac: the real
/// states and 126 copies with a wrong MAC (the box is in FAULT after the first
/// flooded cycle, MASTER_E2E: a node babbling); kHellos: 128 valid KEY_HELLOs
/// of earlier boots, all verified, one per link per 10 ms installing a session
/// key (IDLE, the nodes silent).
/// The state is checked every cycle; frames counts the frames per cycle.
void BM_BoxStepFlood(benchmark::State& state, Flood flood) {
  auto driver = std::make_unique<BoxDriver>(default_params(), flood);
  Scenario sc(Mode::kNone);
  sc.fill_hold(driver->in());
  driver->step();
  driver->step();
  const State steady = driver->state();
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    sc.fill_hold(driver->in());
    const Outputs& out = driver->step();
    benchmark::DoNotOptimize(&out);
    if (out.status.state != steady) {
      state.SkipWithError(left_state("the flood's state", out).c_str());
      break;
    }
    sc.advance();
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["frames"] = static_cast<double>(2 * Box::kRxBudgetPerBus);
  state.counters["state"] = static_cast<double>(static_cast<int>(steady));
}

/// Law::step() alone (no supervisor, limits or unwrapping), the same moving
/// inputs as the ACTIVE runs.
void BM_LawStep(benchmark::State& state, Mode mode) {
  const Params p = default_params();
  Scenario sc(mode);
  LawInput li;
  sc.fill_law(li);
  Law law;
  law.reset(mode, li, registration_offset(li.p_m, li.p_s));
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    sc.fill_law(li);
    LawOutput lo = law.step(li, p);
    benchmark::DoNotOptimize(lo);
    sc.advance_active(lo.p_sd);
  }
  state.SetItemsProcessed(state.iterations());
}

/// The cut of cutbox-demo (as of 6382bca): slave 5 mm above the clay, plunge
/// to 8 mm, 5 cm straight, 20 degrees left for 5 cm, at 5 cm/s, mode T.
struct Cut {
  sim::SimConfig cfg;
  double t_end_s = 0.0;
};

Cut demo_cut() {
  Cut cut;
  sim::SimConfig& cfg = cut.cfg;
  cfg.slave_start = Vec4(-0.08, 0.0, 0.005, 0.0);
  cfg.master_start = Vec4(-0.08, 0.0, 0.03, 0.0);
  const double t_start_s = 1.0;
  const double depth_m = 0.008;
  const double straight_m = 0.05;
  const double bend_rad = 20.0 * kPi / 180.0;
  const Vec3 m0 = cfg.master_start.head<3>();
  // As the demo: the handle goes lower than the blade by the clay's normal
  // force over K_z, and the operator presses down against that force.
  const double k_n = cfg.clay.k_normal_N_per_m;
  const double extra_m = depth_m * k_n / cfg.params.gains.K_z;
  const Vec3 dz(0.0, 0.0, -(cfg.slave_start(2) + depth_m + extra_m));
  cfg.op.push = Vec4(0.0, 0.0, -k_n * depth_m, 0.0);
  const Vec3 pts[] = {
      m0, m0 + Vec3(0.01, 0.0, 0.0) + dz, m0 + Vec3(0.01 + straight_m, 0.0, 0.0) + dz,
      m0 + Vec3(0.01 + straight_m, 0.0, 0.0) + dz + straight_m * Vec3(std::cos(bend_rad), std::sin(bend_rad), 0.0)};
  cfg.use_polyline = true;
  double length_m = 0.0;
  for (std::size_t i = 0; i < 4; ++i) {
    cfg.polyline.push_back(pts[i]);
    length_m += (i > 0) ? (pts[i] - pts[i - 1]).norm() : 0.0;
  }
  cfg.polyline.speed_mps = 0.05;
  cfg.polyline.t_start_s = t_start_s;
  cut.t_end_s = t_start_s + length_m / cfg.polyline.speed_mps + 0.5;
  return cut;
}

/// One ClosedLoop::step() (core + master, slave, clay and operator at 10
/// plant sub-steps) of ACTIVE cycles of the demo cut, mode T. When a cut ends
/// the loop is rebuilt and engaged again outside the timing. Counters (Google
/// Benchmark divides rates by CPU time unless UseRealTime(), which would rename
/// the run ".../real_time"; single-threaded and CPU-bound, CPU s ~ wall s, and
/// run-bench also prints the wall figure): items_per_second = cycles per
/// second; x_realtime = simulated seconds per second.
void BM_ClosedLoopCycle(benchmark::State& state) {
  const Cut cut = demo_cut();
  std::unique_ptr<sim::ClosedLoop> loop;
  const auto start_cut = [&]() {
    loop = std::make_unique<sim::ClosedLoop>(cut.cfg);
    loop->step();
    loop->request(RequestKind::kEngage, Mode::kT);
    return loop->run_until([](const sim::Sample& s) { return s.out.status.state == State::kActive; }, 5000);
  };
  if (!start_cut()) {
    state.SkipWithError("closed loop did not reach ACTIVE");
    return;
  }
  // NOLINTNEXTLINE(clang-analyzer-deadcode.DeadStores): `_` is the Google Benchmark loop idiom
  for (auto _ : state) {
    const sim::Sample& s = loop->step();
    benchmark::DoNotOptimize(&s);
    if (s.out.status.state != State::kActive) {
      state.SkipWithError(left_state("ACTIVE (closed loop)", s.out).c_str());
      break;
    }
    if (loop->time_s() >= cut.t_end_s) {
      state.PauseTiming();
      const bool ok = start_cut();
      state.ResumeTiming();
      if (!ok) {
        state.SkipWithError("closed loop did not reach ACTIVE again");
        break;
      }
    }
  }
  const double period_s = static_cast<double>(cut.cfg.params.loop.period_us) * 1e-6;
  state.SetItemsProcessed(state.iterations());
  state.counters["x_realtime"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * period_s, benchmark::Counter::kIsRate);
}

BENCHMARK_CAPTURE(BM_CoreStep, T, Case::kT);
BENCHMARK_CAPTURE(BM_CoreStep, U, Case::kU);
BENCHMARK_CAPTURE(BM_CoreStep, C, Case::kC);
BENCHMARK_CAPTURE(BM_CoreStep, IDLE, Case::kIdle);
BENCHMARK_CAPTURE(BM_CoreStep, ENGAGE, Case::kEngage);
BENCHMARK_CAPTURE(BM_CoreStep, FAULT, Case::kFault);
BENCHMARK_CAPTURE(BM_BoxStep, T, Case::kT);
BENCHMARK_CAPTURE(BM_BoxStep, U, Case::kU);
BENCHMARK_CAPTURE(BM_BoxStep, C, Case::kC);
BENCHMARK_CAPTURE(BM_BoxStep, IDLE, Case::kIdle);
BENCHMARK_CAPTURE(BM_BoxStep, ENGAGE, Case::kEngage);
BENCHMARK_CAPTURE(BM_BoxStep, FAULT, Case::kFault);
BENCHMARK(BM_MacSeal);
BENCHMARK(BM_MacVerify);
BENCHMARK(BM_MacNominalCycle);
BENCHMARK_CAPTURE(BM_BoxStepFlood, WRONG_MAC, Flood::kWrongMac);
BENCHMARK_CAPTURE(BM_BoxStepFlood, HELLOS, Flood::kHellos);
BENCHMARK_CAPTURE(BM_LawStep, T, Mode::kT);
BENCHMARK_CAPTURE(BM_LawStep, U, Mode::kU);
BENCHMARK_CAPTURE(BM_LawStep, C, Mode::kC);
BENCHMARK(BM_ClosedLoopCycle);

#endif  // !CUTBOX_CORE_STEP_COUNT

}  // namespace
}  // namespace cutbox::bench

#ifdef CUTBOX_CORE_STEP_COUNT
// ================================================================== core_step_count
// Usage: core_step_count [CYCLES [T|U|C|IDLE|ENGAGE|FAULT [core|box]]]
//        core_step_count CYCLES MAC seal|verify|cycle
//        core_step_count CYCLES FLOOD wrongmac|hellos
//        (defaults 100000, T, core)
// MAC: CYCLES seals (or verifies) of one MASTER_STATE (BM_MacSeal /
// BM_MacVerify), or CYCLES nominal cycles of the box's MAC work
// (BM_MacNominalCycle). FLOOD: CYCLES cycles of Box::step() with both drain
// budgets full (BM_BoxStepFlood).
// Engages, then runs CYCLES cycles of Core::step() (box: Box::step(), frames
// encoded and decoded) in ACTIVE with the moving inputs of the benchmarks; or
// CYCLES cycles in IDLE, ENGAGE (align) or FAULT with their hold inputs. Prints one summary line; exit 1 if the core
// leaves ACTIVE, 2 on bad arguments. Under callgrind, the difference of the totals of two runs divided by the
// difference of CYCLES is the cost of one cycle (the start-up and engage cost cancels); run-bench does that.
template <typename Driver>
int count_cycles(Driver& driver, cutbox::bench::Scenario& sc, cutbox::Mode mode, long cycles, cutbox::Outputs* last,
                 double* checksum_out) {
  using namespace cutbox;
  using namespace cutbox::bench;
  if (!engage_active(driver, sc, mode)) {
    std::fprintf(stderr, "core_step_count: engage did not reach ACTIVE\n");
    return 1;
  }
  double checksum = 0.0;
  Outputs out;
  for (long i = 0; i < cycles; ++i) {
    sc.fill_active(driver.in());
    out = driver.step();
    if (out.status.state != State::kActive) {
      std::fprintf(stderr, "core_step_count: left ACTIVE at cycle %ld: state %d fault %d sub %u\n", i,
                   static_cast<int>(out.status.state), static_cast<int>(out.status.fault),
                   static_cast<unsigned>(out.status.fault_sub));
      return 1;
    }
    checksum += out.slave.wrench(0);
    sc.advance_active(out.trace.p_sd);
  }
  *last = out;
  *checksum_out = checksum;
  return 0;
}

/// CYCLES cycles in IDLE, ENGAGE (align) or FAULT with the hold inputs of the
/// benchmarks (ENGAGE: align_timeout_ms at its maximum, so CYCLES < 59000).
template <typename Driver>
int count_state(Driver& driver, cutbox::bench::Scenario& sc, cutbox::State which, long cycles) {
  using namespace cutbox;
  sc.fill_hold(driver.in());
  driver.step();  // BOOT -> IDLE
  if (which == State::kEngage) {
    driver.step_with_request(RequestKind::kEngage, Mode::kU);
  } else if (which == State::kFault) {
    driver.step_with_request(RequestKind::kEngage, Mode::kT);
    driver.in().slave.state.node_fault = true;
    driver.in().slave.state.node_fault_code = 7;
    driver.step();
    driver.step();
    driver.in().slave.state.node_fault = false;
    driver.in().slave.state.node_fault_code = 0;
  }
  for (long i = 0; i < cycles; ++i) {
    sc.fill_hold(driver.in());
    const Outputs out = driver.step();
    if (out.status.state != which) {
      std::fprintf(stderr, "core_step_count: left the state at cycle %ld: state %d fault %d\n", i,
                   static_cast<int>(out.status.state), static_cast<int>(out.status.fault));
      return 1;
    }
    sc.advance();
  }
  std::printf("core_step_count: %ld cycles in state %d\n", cycles, static_cast<int>(which));
  return 0;
}

/// CYCLES seals or verifies of one frame.
int count_macs(long cycles, bool verify) {
  using namespace cutbox::bench;
  MacDriver d;
  long ok = 0;
  for (long i = 0; i < cycles; ++i) {
    if (verify) {
      ok += d.verify(static_cast<std::uint64_t>(i)) ? 1 : 0;
    } else {
      d.seal(static_cast<std::uint64_t>(i));
    }
  }
  std::printf("core_step_count: %ld MASTER_STATE %s (%ld verified); MAC byte 0 %u\n", cycles,
              verify ? "verifies" : "seals", ok,
              d.frame().data[cutbox::auth::mac_offset(cutbox::proto::Msg::kMasterState)]);
  return 0;
}

/// CYCLES nominal cycles of the box's MAC work.
int count_mac_cycles(long cycles) {
  using namespace cutbox::bench;
  MacCycleDriver d;
  long macs = 0;
  for (long i = 1; i <= cycles; ++i) {
    macs += d.cycle(static_cast<std::uint64_t>(i));
  }
  std::printf("core_step_count: %ld nominal cycles of MAC work, %ld MACs (%ld verified); MAC byte 0 %u\n", cycles, macs,
              d.verified(), d.frame().data[cutbox::auth::mac_offset(cutbox::proto::Msg::kMasterCmd)]);
  return 0;
}

/// CYCLES cycles of Box::step() under a flood (the state must not change after the first two).
int count_flood(long cycles, cutbox::bench::Flood flood) {
  using namespace cutbox;
  using namespace cutbox::bench;
  auto driver = std::make_unique<BoxDriver>(default_params(), flood);
  Scenario sc(Mode::kNone);
  sc.fill_hold(driver->in());
  driver->step();
  driver->step();
  const State steady = driver->state();
  for (long i = 0; i < cycles; ++i) {
    sc.fill_hold(driver->in());
    const Outputs& out = driver->step();
    if (out.status.state != steady) {
      std::fprintf(stderr, "core_step_count: the flood left state %d at cycle %ld\n", static_cast<int>(steady), i);
      return 1;
    }
    sc.advance();
  }
  const BoxCounters& c = driver->box().counters();
  std::printf(
      "core_step_count: %ld flood cycles in state %d (fault %d); MAC failures %u %u, hellos %u %u (refused %u %u), "
      "keyings %u %u\n",
      cycles, static_cast<int>(steady), static_cast<int>(driver->box().outputs().status.fault), c.auth_bad[0],
      c.auth_bad[1], c.hello_rx[0], c.hello_rx[1], c.hello_refused[0], c.hello_refused[1], c.keyings[0], c.keyings[1]);
  return 0;
}

int main(int argc, char** argv) {
  using namespace cutbox;
  using namespace cutbox::bench;
  const char* usage =
      "usage: core_step_count [CYCLES [T|U|C|IDLE|ENGAGE|FAULT [core|box]]]\n"
      "       core_step_count CYCLES MAC seal|verify|cycle\n"
      "       core_step_count CYCLES FLOOD wrongmac|hellos\n";
  long cycles = 100000;
  if (argc > 1) {
    char* end = nullptr;
    cycles = std::strtol(argv[1], &end, 10);
    if (end == argv[1] || *end != '\0' || cycles < 0) {
      std::fputs(usage, stderr);
      return 2;
    }
  }
  if (argc > 2 && (std::strcmp(argv[2], "MAC") == 0 || std::strcmp(argv[2], "FLOOD") == 0)) {
    const bool mac = std::strcmp(argv[2], "MAC") == 0;
    const char* what = argc > 3 ? argv[3] : "";
    if (argc > 4) {
      std::fputs(usage, stderr);
      return 2;
    }
    if (mac && std::strcmp(what, "cycle") == 0) {
      return count_mac_cycles(cycles);
    }
    if (mac && (std::strcmp(what, "seal") == 0 || std::strcmp(what, "verify") == 0)) {
      return count_macs(cycles, std::strcmp(what, "verify") == 0);
    }
    if (!mac && (std::strcmp(what, "wrongmac") == 0 || std::strcmp(what, "hellos") == 0)) {
      return count_flood(cycles, std::strcmp(what, "hellos") == 0 ? Flood::kHellos : Flood::kWrongMac);
    }
    std::fputs(usage, stderr);
    return 2;
  }
  Mode mode = Mode::kT;
  State hold = State::kActive;
  if (argc > 2) {
    if (std::strcmp(argv[2], "IDLE") == 0) {
      hold = State::kIdle;
    } else if (std::strcmp(argv[2], "ENGAGE") == 0) {
      hold = State::kEngage;
    } else if (std::strcmp(argv[2], "FAULT") == 0) {
      hold = State::kFault;
    } else if (std::strcmp(argv[2], "T") == 0) {
      mode = Mode::kT;
    } else if (std::strcmp(argv[2], "U") == 0) {
      mode = Mode::kU;
    } else if (std::strcmp(argv[2], "C") == 0) {
      mode = Mode::kC;
    } else {
      std::fputs(usage, stderr);
      return 2;
    }
  }
  bool use_box = false;
  if (argc > 3) {
    if (std::strcmp(argv[3], "box") == 0) {
      use_box = true;
    } else if (std::strcmp(argv[3], "core") != 0) {
      std::fputs(usage, stderr);
      return 2;
    }
  }
  if (hold != State::kActive) {
    if (hold == State::kEngage && cycles >= 59000) {
      std::fprintf(stderr, "core_step_count: ENGAGE runs at most 58999 cycles\n");
      return 2;
    }
    Params p = default_params();
    p.engage.align_timeout_ms = 60000;
    Scenario hs(Mode::kNone);
    if (use_box) {
      auto driver = std::make_unique<BoxDriver>(p);
      return count_state(*driver, hs, hold, cycles);
    }
    auto driver = std::make_unique<CoreDriver>(p);
    return count_state(*driver, hs, hold, cycles);
  }
  Scenario sc(mode);
  Outputs out;
  double checksum = 0.0;
  int rc = 0;
  if (use_box) {
    auto driver = std::make_unique<BoxDriver>();
    rc = count_cycles(*driver, sc, mode, cycles, &out, &checksum);
  } else {
    auto driver = std::make_unique<CoreDriver>();
    rc = count_cycles(*driver, sc, mode, cycles, &out, &checksum);
  }
  if (rc != 0) {
    return rc;
  }
  const Vec4& s = sc.slave().pose();
  std::printf(
      "core_step_count: %ld cycles mode %s ACTIVE (%s::step); slave at (%.4f, %.4f, %.4f) m; d_tot %.2e m; checksum "
      "%.6g\n",
      cycles, mode_name(mode), use_box ? "Box" : "Core", s(0), s(1), s(2), out.trace.d_tot, checksum);
  return 0;
}
#endif
