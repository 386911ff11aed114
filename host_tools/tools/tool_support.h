// What the bus tools (cutbox-sim, cutbox-console, cutbox-record,
// cutbox-conformance) share: the parameter source they run on (the same
// source, image or store as the box), names from the protocol's value tables,
// flag parsing, the simulators' scene, and the node watchdog rule.
// Host side: allocates, prints; never used inside the box.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cutbox/core_io.h"
#include "cutbox/node_codec.h"
#include "cutbox/params_generated.h"
#include "key_store.h"
#include "plant/clay.h"
#include "plant/master_device.h"
#include "plant/slave_robot.h"
#include "sim/device_node.h"
#include "tools/params_choice.h"

namespace CLI {
class App;
}  // namespace CLI

namespace cutbox::tools {

// ----------------------------------------------------------------- parameters

/// A node's declared limits against the safety envelope of a cell image
/// (firmware/src/envelope.cc, docs/envelope.md): while its watchdog runs a node
/// applies the last command bounded by its own limits, and the envelope's travel
/// derivations assume those are at most the box's output bounds for its role
/// (limits.F_m_max_N, M_m_max_Nm, F_m_rate_max_Nps, M_m_rate_max_Nmps for the
/// master; F_s_..., M_s_... for the slave). One line per limit above its bound,
/// naming the value, the bound and the row ("force limit 60 N above the
/// envelope's 50 N (limits.F_s_max_N)"); empty when every one is inside. A row
/// missing from the envelope is a violation (fail closed).
std::vector<std::string> node_limits_outside_envelope(sim::NodeRole role, const sim::NodeLimits& limits);

// ----------------------------------------------------------------- names

/// The name of `value` in the protocol's value table `table` ("State",
/// "Mode", "Phase", "Request", "FaultCode", "Event"), or "?" when unknown.
const char* value_name(const char* table, std::int64_t value) noexcept;
/// The value of `name` (case-insensitive) in `table`; false when unknown.
bool value_of_name(const char* table, const std::string& name, std::int64_t* value) noexcept;
/// The names of `table` joined with '|' (for usage texts).
std::string value_names(const char* table);

// ----------------------------------------------------------------- flags

/// Whole decimal number in [lo, hi]; false when not one.
bool parse_u64(const char* s, std::uint64_t lo, std::uint64_t hi, std::uint64_t* out) noexcept;
/// Finite decimal number in [lo, hi]; false when not one.
bool parse_double(const char* s, double lo, double hi, double* out) noexcept;

/// Parses a comma-separated list of NodeMisbehaviour names ("ignore_hold",
/// "lie_enabled", "ignore_watchdog", "bad_crc", "frozen_counter", "wrong_echo", "no_free_run",
/// "classic_frames", "short_frames", "flip_wrench_sign", "unwrapped_yaw", and
/// the contract's: "resume_without_disable", "old_cycle", "no_wrench_bound",
/// "no_limited_bit", "no_torque_bound", "safe_on_bad_frame", "bad_frame_talks";
/// authentication, named as the conformance cases that catch them: "wrong_key"
/// (NodeMisbehaviour::no_mac_check), "replayed_command" (keeps_old_key),
/// "replayed_key_session" (any_key_session), "old_session" (reuses_nonce)).
/// False with *error naming the unknown one.
bool parse_misbehaviour(const std::string& list, sim::NodeMisbehaviour* out, std::string* error);
/// Every misbehaviour name, joined with ", " (help text and errors wrap there).
std::string misbehaviour_names();

// ----------------------------------------------------------------- scene

/// The simulators' scene (the one of cutbox-demo): the blade 5 mm above the
/// left part of the clay slab, the master handle above it.
struct Scene {
  Vec4 master_start{-0.08, 0.0, 0.03, 0.0};
  Vec4 slave_start{-0.08, 0.0, 0.005, 0.0};
  plant::MasterParams master;
  plant::SlaveParams slave;
  plant::ClayParams clay;
};

// ----------------------------------------------------------------- link keys

/// The link keys a tool runs on (--keys PATH of the console, recorder, replay
/// and trial; drivers/key_store.h).
struct LoadedKeys {
  KeyStore store = test_key_store();
  bool test = true;  ///< any link holds its public TEST key (holds_test_key)
  std::string note;  ///< one line naming the source and the key IDs, never a key
};

/// --keys PATH: load_key_store_test_exempt() (owner-only mode, unless the file
/// holds exactly the TEST store, whose keys are public); an empty path: the
/// public TEST keys (test_key_store()). False with *error naming the file and
/// what is wrong (the loader's message: never a key byte).
bool load_keys(const std::string& path, LoadedKeys* out, std::string* error);

/// The line a tool that talks to a bus prints once on stderr when it runs on
/// the TEST keys ("TOOL: warning: ..."); empty otherwise.
std::string test_keys_warning(const char* tool, const LoadedKeys& keys);

/// BOX_STATUS as a console verifies it (DESIGN.md "Security profile"): the box
/// seals every BOX_STATUS under KDF(K_console, link || Session) with its 64-bit
/// cycle as freshness (the wire's Cycle is the low 32 bits).
/// - Page 1 names the Session: the key of that Session is derived and the frame
///   verified under it. Whatever Session a forged page 1 claims, it cannot
///   verify without K_console, so a Session is trusted only once a page 1
///   carrying it verified. The cycle's high word comes from the last verified
///   frame of that Session; for the first one it is searched in
///   0..kCycleHiSearch-1 (at most 256 x 2^32 cycles: 34 years at 1 kHz; a
///   forger's odds go from 2^-64 to 2^-56 per frame, once per Session).
/// - Page 0 carries no Session: it is verified under the trusted Session's key.
///   A page 0 that does not verify (no trusted Session yet, or the box restarted
///   with another one) is held, at most kHeld frames, until the next page 1
///   that verifies, and judged again under that page 1's Session.
/// Frames that verify are released in receive order; those that cannot (a
/// page 1 that fails, a held page 0 that fails under a verified page 1, or one
/// pushed out of the held queue) are counted as failures: a wrong console key
/// or a forged status. Without a console key in the store nothing verifies.
class StatusAuth {
 public:
  static constexpr std::size_t kHeld = 32;
  static constexpr std::uint32_t kCycleHiSearch = 256;

  struct Frame {
    proto::CanFrame frame;
    proto::StatusView view;
  };

  explicit StatusAuth(const KeyStore& store);
  /// The store holds a console key (else nothing can verify).
  bool has_key() const noexcept { return has_key_; }
  /// Takes one intact BOX_STATUS (`f`, decoded into `v`) and appends to *out
  /// the frames that are verified now, in receive order (none, `f`, or frames
  /// held before it and then `f`).
  void take(const proto::CanFrame& f, const proto::StatusView& v, std::vector<Frame>* out);
  /// A Session is trusted (a page 1 carrying it verified).
  bool trusted() const noexcept { return trusted_; }
  std::uint64_t session() const noexcept { return session_; }
  std::uint64_t verified() const noexcept { return verified_; }
  std::uint64_t failed() const noexcept { return failed_; }
  /// Page 0 frames still held (unverified so far).
  std::size_t held() const noexcept { return held_.size(); }

 private:
  /// Verifies f under `end` (keyed for its Session): freshness rebuilt around
  /// *ref when *have_ref, else searched over the high word; updates both.
  static bool verify(LinkEnd& end, const proto::CanFrame& f, std::uint32_t wire_cycle, bool* have_ref,
                     std::uint64_t* ref);
  void hold(const proto::CanFrame& f, const proto::StatusView& v);

  bool has_key_ = false;
  std::unique_ptr<LinkEnd> current_;    ///< keyed for the trusted Session
  std::unique_ptr<LinkEnd> candidate_;  ///< keyed for a page 1's Session under test
  bool trusted_ = false;
  std::uint64_t session_ = 0;
  bool have_ref_ = false;
  std::uint64_t ref_ = 0;  ///< the 64-bit cycle of the last frame verified under current_
  std::vector<Frame> held_;
  std::uint64_t verified_ = 0;
  std::uint64_t failed_ = 0;
};

/// The message a tool prints for frames that failed StatusAuth.
inline constexpr const char* kStatusMacFailure = "BOX_STATUS failed its MAC: wrong console key or a forged status";

}  // namespace cutbox::tools
