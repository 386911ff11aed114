// The fault-injection matrix's machinery (cutbox-faults): the rig a row runs on,
// the row and its result, how a row is run and judged. The rows themselves are
// in the family files (rows.h); the writers in report.h.
//
// One scenario per row. Each runs the real Box::step() with a MasterNode and a
// SlaveNode (host_tools/sim/device_node.h, with their plants) exchanging CAN FD
// frames through two LoopbackPorts (drivers/), the way the daemon's loop
// does: per cycle the master port, then the slave port, each drained up to
// Box::kRxBudgetPerBus frames (box.h: the daemon reads at most that many per
// port; the rest stay queued), by the daemon's own BoxCycle (rtos_shim); bus
// health comes from the ports; the loop's missed deadlines are modelled as
// rtos_shim/periodic_loop.cc counts them.
// Requests carry the box's Session and a 16-bit Seq (console 0, on the
// console bus). The operator follows a straight line at 3 cm/s with the
// deadman held. A row brings the box into the state and mode it needs,
// injects one fault, and runs on.
//
// For each row the tool reports the fault raised (code and sub-code, or the
// ABSENT / IDLE report for the rows where no fault is expected), the detection
// latency in box cycles (FaultCycle minus the cycle of the first box step after
// the injection: 0 = in that same step), and two proofs over the whole run:
//   limits: every MASTER_CMD and SLAVE_CMD the box sent is decoded and checked
//     against the parameter limits: finite, |f| <= F_max, |m| <= M_max (plus
//     one quantization step), no component changing faster than its *_rate_max
//     between two consecutive enabled commands, and Enable = 0 always carrying
//     a zero wrench; and no lunge: a node that goes from safe to applying
//     starts within one rate step of zero (a node re-enabled with the wrench
//     the law reached while it was safe is the lunge of CONTROL_SPEC 7);
//   safe from detection on: every command decoded from the fault's cycle on has
//     Enable = 0 and a zero wrench, and both nodes' applied state (after the
//     command reached them) is safe: master not applying, its device rendering
//     zero; slave not applying and holding. Rows where a node cannot hear the
//     box say so and allow its own watchdog time instead.
// A few rows are core-level (NaN / Inf at Core::step()'s inputs cannot travel
// in a frame: "not available" decodes to NaN, Inf has no encoding); they check
// the core's Outputs the same way.
//
// PASS when the expected outcome happened within its bound and both proofs
// hold. A row marked as a known finding shows a hazard the box alone does not
// close (the hazard log's residual risks): FINDING while it reproduces, FAIL
// when it no longer does.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "cutbox/box.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/node_codec.h"
#include "cutbox/protocol.h"
#include "sim/bench.h"
#include "sim/device_node.h"

namespace cutbox::faults {

using proto::CanFrame;
using proto::Msg;
using sim::CycleRecord;

inline const Vec4 kMasterStart(-0.05, 0.0, 0.08, 0.0);
inline const Vec4 kSlaveStart(-0.05, 0.0, 0.02, 0.0);  // 2 cm above the clay

// Names from the protocol's value tables (the DBC's VAL_), as the console prints them.
const char* fault_name(FaultCode c);
const char* state_name(State s);
const char* mode_name(Mode m);  ///< "-" for Mode::kNone
const char* event_name(Event e);
const char* phase_name(EngagePhase p);

/// Cycles from b to a in serial-number arithmetic (the 32-bit Cycle wraps: CONTROL_SPEC 7).
int since(std::uint32_t a, std::uint32_t b);

/// "0x%04X".
std::string hex(std::uint32_t v);

// ------------------------------------------------------------------ frame surgery

/// Rewrites the CRC of a frame of message m over its current bytes (no MAC:
/// what a sender without the key can do).
void recrc(CanFrame& f, Msg m);

/// A state frame a row rewrote, sealed again by its own node (the running
/// bench's node: its session key, then the CRC; without a bench: CRC only): a
/// node that reports wrong values signs them itself (its MAC is right, its
/// content not).
void reseal(CanFrame& f, Msg m);

/// MASTER_STATE or SLAVE_STATE, by the frame's ID.
Msg state_msg(std::uint32_t id);

/// Writes a raw value into signal `sig` of a state frame and reseals it.
void put_signal_raw(CanFrame& f, std::size_t sig, std::uint64_t raw);

/// Decodes a state frame, lets `edit` change its view (state, Enabled,
/// EchoCycle...), encodes it again with the same counter (intact: a node that
/// reports wrong values).
void edit_view(CanFrame& f, const std::function<void(proto::StateView&)>& edit);
void edit_state(CanFrame& f, const std::function<void(DeviceState&)>& edit);

/// A to_box hook: every state frame with `id` reports Enabled = `enabled`.
std::function<bool(CanFrame&)> enabled_on(std::uint32_t id, bool enabled);
/// A to_box hook: every state frame with `id` carries `raw` in signal `sig`.
std::function<bool(CanFrame&)> raw_on(std::uint32_t id, std::size_t sig, std::uint64_t raw);
/// A to_box hook: the first state frame with `id` is edited, the rest pass.
std::function<bool(CanFrame&)> edit_first(std::uint32_t id, std::function<void(DeviceState&)> edit);

// ------------------------------------------------------------------ the bench

/// The scripted operator's path: a straight line at 3 cm/s along +x from kMasterStart.
plant::TimedPath operator_path();

/// This boot's Session in the bench (any fixed value: simulated time).
constexpr std::uint64_t kSession = 0x5E55104A11CE0001ULL;

/// What a row may change before boot: the rig's setup (host_tools/sim/bench.h)
/// with the matrix's scene: both nodes on the device contract's 20 ms at 1 kHz,
/// the hand moving along +x, this boot's fixed Session.
struct Setup : sim::BenchSetup {
  Setup() {
    node_watchdog_ms = 20;
    box = BoxConfig{false, false, kSession, 0};
    path = operator_path();
    master_start = kMasterStart;
    slave_start = kSlaveStart;
  }
};

/// The rig of host_tools/sim/bench.h, plus what the rows read of it: a
/// rewritten state frame is resealed by its own node (reseal()), and the
/// master's input age as the newest BOX_STATUS on the master bus reports it.
/// One at a time (reseal() signs with the bench alive last).
class Bench : public sim::Bench {
 public:
  explicit Bench(const Setup& s);
  ~Bench();
  Bench(const Bench&) = delete;
  Bench& operator=(const Bench&) = delete;
  Bench(Bench&&) = delete;
  Bench& operator=(Bench&&) = delete;
  explicit Bench(const Params& p = default_params(), std::uint16_t load_error = 0,
                 const sim::NodeMisbehaviour& master_bad = {})
      : Bench(setup_of(p, load_error, master_bad)) {}

  unsigned last_master_age_cycles = 0;  ///< from the newest BOX_STATUS

 private:
  static Setup setup_of(const Params& p, std::uint16_t load_error, const sim::NodeMisbehaviour& master_bad);
};

// ------------------------------------------------------------------ rows

enum class Expect : std::uint8_t {
  kFault,   ///< FAULT(code), sub-code when `check_sub`
  kAbsent,  ///< no fault; the node(s) of `absent_mask` reported ABSENT, engage refused with `event`
  kIdle,    ///< no fault; IDLE with `event` (not a fault: e.g. the deadman)
  kNone,    ///< no fault at all, the state stays `stay`
};

struct Outcome {
  Expect kind = Expect::kNone;
  FaultCode code = FaultCode::kNone;
  bool check_sub = false;
  bool any_code = false;  ///< any fault (the row judges the first cause in its note)
  std::uint16_t sub = 0;
  std::uint8_t absent_mask = 0;
  Event event = Event::kNone;
  State stay = State::kActive;
  int max_latency = -1;  ///< cycles; -1 no bound
};

struct Result {
  std::string name;
  std::string where;  ///< state / mode at injection
  std::string injection;
  std::string expected;
  std::string raised;
  int latency = -1;
  int max_latency = -1;
  double max_fm = 0.0;  ///< largest |f| in any MASTER_CMD
  double max_fs = 0.0;
  double max_rise_m = 0.0;  ///< largest |f| a node applied in a cycle it went from safe to applying
  double max_rise_s = 0.0;
  std::size_t commands = 0;
  std::size_t safe_checked = 0;  ///< commands checked safe from detection on
  bool limits_ok = true;
  bool safe_ok = true;
  bool outcome_ok = false;
  std::string note;
  std::string failure;
  /// A known finding: the row shows a hazard the box alone does not close
  /// (documented in the hazard log). The row sets finding_seen when it
  /// reproduced exactly that; it reports FINDING then, and FAIL once it no
  /// longer does (the row must then be reclassified).
  std::string finding;
  bool finding_seen = false;
  bool proofs_ok() const { return outcome_ok && limits_ok && safe_ok; }
  bool pass() const { return finding.empty() ? proofs_ok() : finding_seen; }
  const char* verdict() const {
    if (!finding.empty()) return finding_seen ? "FINDING" : "FAIL (finding gone)";
    return proofs_ok() ? "PASS" : "FAIL";
  }
};

/// The sections of the table, in the table's order. docs/hazard_log.md cites
/// the rows by number, so the order never changes: a family's rows go into
/// the sections below, new rows at the end. The comment after each names the
/// family file its rows come from.
enum class Section : std::uint8_t {
  kTimeouts,         ///< timing: a node silent
  kE2e,              ///< frames: counters, CRC, length, bit flips, babbling
  kNodeFaults,       ///< nodes: NodeFault reported
  kValuesAndMotion,  ///< limits: values in the frames, motion and force faults
  kTiming,           ///< timing: late cycles, a stall
  kBusHealth,        ///< frames: the ports' bus health
  kOperator,         ///< requests: the deadman
  kAbsentAtEngage,   ///< nodes: absent or faulty at engage
  kUnknownIds,       ///< frames: unknown IDs
  kParams,           ///< params: image and flash
  kSaturation,       ///< limits: saturation through the whole path
  kIdleBus,          ///< frames: E2E and bus errors in IDLE
  kEngageDeadman,    ///< requests: the deadman in ENGAGE
  kLunge,            ///< timing: a node safe by its own watchdog (the lunge)
  kEnable,           ///< nodes: HOLD ignored, the enable acknowledgement, the enabling chain
  kReplay,           ///< auth: keyless replay of recorded state frames
  kEchoAndBinding,   ///< frames: echo ahead, a frame on the other node's bus
  kRequests,         ///< requests: bus, Session and Seq
  kOtherSenders,     ///< frames: twins, foreign senders, a flood
  kStallAndWrap,     ///< timing: a tolerated stall, the 32-bit Cycle wrap
  kStoreEnvelope,    ///< params: an unsafe or emulator image in the store
  kAuth,             ///< auth: forged frames and requests, a rebooted node
  kCore,             ///< limits: NaN / Inf at Core::step()
  kTeleop,           ///< teleop: the clutch with a node silent, the tare (CONTROL_SPEC 8)
};

struct Row {
  Row(std::string name_, std::string injection_, const Outcome& expect_, std::function<void(Result&)> run_,
      std::string note_)
      : name(std::move(name_)),
        injection(std::move(injection_)),
        expect(expect_),
        run(std::move(run_)),
        note(std::move(note_)) {}
  std::string name;
  std::string injection;
  Outcome expect;
  std::function<void(Result&)> run;
  std::string note;
  std::string finding;  ///< see Result::finding
  Section section = Section::kTimeouts;
};

/// The rows of one family, each pushed into the section set last.
class RowList {
 public:
  void section(Section s) { section_ = s; }
  void push_back(Row row) {
    row.section = section_;
    rows_.push_back(std::move(row));
  }
  std::vector<Row> take() { return std::move(rows_); }

 private:
  Section section_ = Section::kTimeouts;
  std::vector<Row> rows_;
};

/// Runs one row: its result, named, with its injection, finding and note.
Result run_row(const Row& row);

/// The bounds the rows' outcomes are written in, from the default parameters (box cycles).
struct Bounds {
  Params p = default_params();
  int t_m = static_cast<int>(p.watchdog.master_timeout_ms * 1000U / p.loop.period_us);  ///< the master timeout
  int t_s = static_cast<int>(p.watchdog.slave_timeout_ms * 1000U / p.loop.period_us);   ///< the slave timeout
  int e2e = static_cast<int>(p.e2e.bad_max);  ///< the (bad_max+1)-th bad frame latches: latency bad_max
  /// A node that stops answering still feeds the watchdog with its last echo_max_age answers.
  int echo_age = static_cast<int>(p.e2e.echo_max_age);
  int ack = static_cast<int>(p.engage.enable_ack_ms * 1000U / p.loop.period_us);            ///< enable acknowledgement
  int hold = static_cast<int>(p.engage.block_hold_ms * 1000U / p.loop.period_us);           ///< engage block hold
  int node_wd = static_cast<int>(Setup{}.node_watchdog_ms * 1000U / p.loop.period_us) + 2;  ///< a node's own
};

// Checks shared by every bus row.
struct Judge {
  const Params& p;
  Result& r;
  // Cycles after detection a node may still apply the last command it got
  // (it cannot hear the box and relies on its own watchdog), with the reason.
  int node_grace = 0;

  void fail(const std::string& why);
  /// Every command within its limits and rates; Enable = 0 only with a zero wrench.
  void limits(const std::vector<CycleRecord>& recs);
  /// No node starts applying with a step (the lunge, CONTROL_SPEC 7): in a
  /// cycle where a node goes from safe to applying, every component of the
  /// wrench it applies is within one rate step (*_rate_max x dt) of zero.
  void rises(const std::vector<CycleRecord>& recs);
  /// Every command from cycle `from` on is safe, and so are the nodes.
  void safe_from(const std::vector<CycleRecord>& recs, std::uint32_t from);
};

/// What the row expects, as the table's "expected" column says it.
std::string describe(const Outcome& o);

/// Judges a bus row after its run: outcome, latency, proofs.
void judge_bus(Result& r, const Outcome& ex, const Bench& b, std::uint32_t inj_cycle, int node_grace = 0);

/// Warm up, engage `mode`, run `settle` ACTIVE cycles. Fails the row when engage fails.
bool to_active(Bench& b, Mode mode, Result& r, int settle = 100);

/// The box cycle number its next step will carry.
std::uint32_t next_cycle(const Bench& b);

using Post = std::function<void(Result&, Bench&, std::uint32_t)>;

/// node_grace for rows whose node the box cannot make safe (it ignores HOLD):
/// only the commands are checked, the node's applied state is reported.
constexpr int kNoNodeCheck = 1 << 30;

/// An ACTIVE row on a bench built from `setup`: engage, call inject(bench),
/// run `cycles` box cycles, judge, then post(result, bench, injection cycle).
Row setup_row(const std::string& name, const std::string& injection, const Setup& setup, Mode mode, const Outcome& ex,
              const std::function<void(Bench&)>& inject, int cycles = 300, int node_grace = 0,
              const Post& post = nullptr);

/// A standard ACTIVE row: engage, call inject(bench), run `cycles` box cycles, judge.
Row active_row(const std::string& name, const std::string& injection, Mode mode, const Outcome& ex,
               const std::function<void(Bench&)>& inject, int cycles = 300, int node_grace = 0,
               const Post& post = nullptr);

/// An IDLE row: warm up, prepare(bench), request engage T, run 100 cycles, judge.
Row idle_row(const std::string& name, const std::string& injection, const Setup& setup, const Outcome& ex,
             const std::function<void(Bench&)>& prepare, int node_grace = 0, const Post& post = nullptr);

Outcome fault(FaultCode c, std::uint16_t sub, int max_latency);
Outcome fault_any_sub(FaultCode c, int max_latency);
Outcome no_fault(State stay);
/// IDLE with `event`, no fault (a refused engage, or an ENGAGE/ACTIVE that ended without one).
Outcome idle_event(Event e, int max_latency = -1);

/// The first record at or after cycle `from` whose status satisfies pred, or nullptr.
const CycleRecord* first_record(const Bench& b, std::uint32_t from,
                                const std::function<bool(const CycleRecord&)>& pred);

/// Marks the row failed for a reason the outcome columns do not show.
void post_fail(Result& r, const std::string& why);

/// The proofs must be able to fail: a master ignoring HOLD after a timeout,
/// a planted command above its limit and a planted lunge must all be caught.
/// Prints what it planted and whether it was caught; 0 when all were.
int self_check();

}  // namespace cutbox::faults
