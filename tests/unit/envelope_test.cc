// The safety envelope of a cell image (envelope.h, docs/envelope.md): the
// defaults pass it with margin, each unsafe-but-valid image below is
// refused with its sub-code, every bound is live (inside the schema range), and a
// store holding an image outside it boots a Box into FAULT(PARAM_INVALID,
// 0x3000 | field) that never commands Enable = 1 (decoded from the MASTER_CMD and
// SLAVE_CMD frames it sends, with both nodes present and an ENGAGE request).
// Emulator images: PARAM_INVALID(TARGET) without the daemon's --emulator, IDLE
// with it; a cell image keeps its envelope with --emulator.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "box_keys_rig.h"
#include "cutbox/box.h"
#include "cutbox/core.h"
#include "cutbox/envelope.h"
#include "cutbox/fault_subcodes.h"
#include "cutbox/node_codec.h"
#include "cutbox/param_image.h"
#include "cutbox/params_generated.h"
#include "param_store.h"
#include "params/param_source.h"

namespace cutbox {
namespace {

std::uint16_t env_sub(const char* key) {
  const std::size_t i = param_index(key);
  EXPECT_LT(i, kParamCount) << key;
  return static_cast<std::uint16_t>(0x3000u | i);
}

// The first envelope violation's sub-code, 0 when inside; the image must pass
// validate() (else it is a schema case, not an envelope case).
std::uint16_t first_violation(const Params& p, EnvelopeViolation* out = nullptr) {
  EXPECT_EQ(validate(p).count, 0u) << "the image must be valid: the envelope judges only valid images";
  EnvelopeViolation v{};
  if (check_envelope(p, &v)) {
    return 0;
  }
  if (out != nullptr) {
    *out = v;
  }
  return envelope_subcode(v);
}

// ---------------------------------------------------------------- the table itself

TEST(Envelope, DefaultsAreInsideWithMargin) {
  const Params d = default_params();
  EnvelopeViolation v{};
  ASSERT_TRUE(check_envelope(d, &v)) << kParamInfo[v.field].key << " = " << v.value << " bound " << v.bound;
  EXPECT_EQ(envelope_violations(d, nullptr, 0), 0u);
  // Margin: every row's bound is at least 1.25x (or 1/1.25) away from the default
  // (0.01 m for the workspace, whose bounds are positions), so a default moved
  // a little does not leave the envelope.
  for (std::size_t i = 0; i < kEnvelopeCount; ++i) {
    const EnvelopeRow& row = kEnvelope[i];
    const std::size_t f = param_index(row.key);
    ASSERT_LT(f, kParamCount) << row.key;
    const double x = param_get(d, f);
    const bool position = std::strncmp(row.key, "workspace.", 10) == 0;
    if (std::isfinite(row.max)) {
      EXPECT_TRUE(position ? x <= row.max - 0.01 + 1e-12 : x * 1.25 <= row.max) << row.key << " default " << x;
    }
    if (std::isfinite(row.min)) {
      EXPECT_TRUE(position ? x >= row.min + 0.01 - 1e-12 : x >= row.min * 1.25) << row.key << " default " << x;
    }
  }
  // Cross rules at the defaults: twice the required damping, half the travel.
  Params half = d;
  for (const char* k : {"gains.D_x", "gains.D_y", "gains.D_z", "gains.D_a", "unicycle.B_ls", "unicycle.B_lm",
                        "carlike.B_zm", "engage.B_align"}) {
    ASSERT_TRUE(param_set(half, param_index(k), param_get(d, param_index(k)) / 1.9)) << k;
  }
  EXPECT_TRUE(check_envelope(half, &v)) << "the default damping pairs have less than 1.9x margin: "
                                        << kParamInfo[v.field].key;
}

TEST(Envelope, TheProfilesShippedForACellAreInside) {
  const SourceResult expert = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/examples/soft_walls.toml");
  ASSERT_TRUE(expert.ok());
  EXPECT_EQ(expert.params.image.target, kImageTargetCell);
  EXPECT_TRUE(check_envelope(expert.params, nullptr));
  const SourceResult emu = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/profiles/emulator.toml");
  ASSERT_TRUE(emu.ok()) << (emu.errors.empty() ? "" : emu.errors[0].message);
  EXPECT_EQ(emu.params.image.target, kImageTargetEmulator) << "target = \"emulator\" in the profile";
  EXPECT_FALSE(check_envelope(emu.params, nullptr)) << "the emulator's 8 ms / 400 ms are outside a cell's envelope";
}

TEST(Envelope, EveryRowIsLiveAndDerived) {
  for (std::size_t i = 0; i < kEnvelopeCount; ++i) {
    const EnvelopeRow& row = kEnvelope[i];
    SCOPED_TRACE(row.key);
    const std::size_t f = param_index(row.key);
    ASSERT_LT(f, kParamCount) << "names no parameter";
    const ParamInfo& info = kParamInfo[f];
    ASSERT_TRUE(std::isfinite(row.min) || std::isfinite(row.max)) << "bounds nothing";
    // A bound at or outside the schema range refuses nothing: a dead row.
    if (std::isfinite(row.max)) {
      EXPECT_LT(row.max, info.max) << "max at or above the schema's";
      EXPECT_GE(row.max, info.min);
    }
    if (std::isfinite(row.min)) {
      EXPECT_GT(row.min, info.min) << "min at or below the schema's";
      EXPECT_LE(row.min, info.max);
    }
    EXPECT_GT(std::strlen(row.derivation), 8u) << "no derivation";
    // Each row refuses just beyond its bound (and that is the first violation
    // when the rest is default: rows are judged before rules).
    Params p = default_params();
    if (std::isfinite(row.max) && info.type != ParamType::kBool) {
      const double beyond = info.type == ParamType::kU32 ? std::floor(row.max) + 1.0 : row.max * 1.001 + 1e-9;
      if (beyond <= info.max && param_set(p, f, beyond) && validate(p).count == 0) {
        EnvelopeViolation v{};
        EXPECT_FALSE(check_envelope(p, &v));
        EXPECT_EQ(v.field, f);
        EXPECT_TRUE(v.above);
        EXPECT_STREQ(v.rule, "");
      }
    }
  }
  // A few more: every parameter that bounds a hazard has a row.
  for (const char* k :
       {"loop.period_us", "watchdog.master_timeout_ms", "watchdog.slave_timeout_ms", "e2e.bad_max",
        "e2e.max_counter_step", "e2e.echo_max_age", "engage.enable_ack_ms", "limits.F_s_max_N", "limits.F_m_max_N",
        "limits.F_s_rate_max_Nps", "limits.fault_factor", "faults.track_max_m", "faults.F_ext_fault_N",
        "faults.ext_fault_ms", "faults.v_s_max_mps", "workspace.z_min_m", "unicycle.K_lm", "gains.K_x"}) {
    bool found = false;
    for (std::size_t i = 0; i < kEnvelopeCount; ++i) {
      found = found || std::strcmp(kEnvelope[i].key, k) == 0;
    }
    EXPECT_TRUE(found) << k << " has no envelope row";
  }
}

TEST(Envelope, TheDocsTableListsEveryRowAndRuleWithItsDerivation) {
  std::FILE* f = std::fopen(CUTBOX_SOURCE_DIR "/docs/envelope.md", "rb");
  ASSERT_NE(f, nullptr) << "docs/envelope.md";
  std::string doc;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) {
    doc.append(buf, n);
  }
  std::fclose(f);
  for (std::size_t i = 0; i < kEnvelopeCount; ++i) {
    EXPECT_NE(doc.find(std::string("| `") + kEnvelope[i].key + "` |"), std::string::npos) << kEnvelope[i].key;
    EXPECT_NE(doc.find(kEnvelope[i].derivation), std::string::npos) << kEnvelope[i].key << ": derivation drifted";
  }
  for (std::size_t i = 0; i < kEnvelopeRuleCount; ++i) {
    EXPECT_NE(doc.find(std::string("| `") + kEnvelopeRules[i].id + "` |"), std::string::npos) << kEnvelopeRules[i].id;
    EXPECT_NE(doc.find(kEnvelopeRules[i].derivation), std::string::npos) << kEnvelopeRules[i].id;
  }
}

TEST(Envelope, EveryRuleNamesFieldsAndJudgesOneOfThem) {
  for (std::size_t i = 0; i < kEnvelopeRuleCount; ++i) {
    const EnvelopeRule& r = kEnvelopeRules[i];
    SCOPED_TRACE(r.id);
    EXPECT_LT(param_index(r.a), kParamCount);
    EXPECT_LT(param_index(r.b), kParamCount);
    const bool judged_a = std::strcmp(r.judged, r.a) == 0;
    const bool judged_b = std::strcmp(r.judged, r.b) == 0;
    EXPECT_TRUE(judged_a || judged_b);
    EXPECT_EQ(judged_a, r.kind == EnvelopeRuleKind::kFraction) << "fractions judge the count, the others b";
    EXPECT_GT(std::strlen(r.derivation), 8u);
  }
}

TEST(Envelope, NodeWatchdogBoundFollowsTheTravelDerivation) {
  // d = F t^2 / (2 m) at the node watchdog bound stays within each travel bound.
  const double t = kNodeWatchdogMaxMs * 1e-3;
  EXPECT_LE(kEnvSlaveForceMaxN * t * t / (2.0 * kEnvSlaveMassKg), kEnvSlaveTravelMaxM + 1e-12);
  EXPECT_LE(kEnvMasterForceMaxN * t * t / (2.0 * kEnvMasterMassKg), kEnvMasterTravelMaxM + 1e-12);
  EXPECT_EQ(kNodeWatchdogMaxMs, std::min(kEnvSlaveSilenceMaxMs, kEnvMasterSilenceMaxMs));
  // And the box's own timeouts are bounded by the same silence.
  EXPECT_EQ(kEnvelope[0].key, std::string("loop.period_us"));
  for (std::size_t i = 0; i < kEnvelopeCount; ++i) {
    if (std::strcmp(kEnvelope[i].key, "watchdog.slave_timeout_ms") == 0) {
      EXPECT_EQ(kEnvelope[i].max, kEnvSlaveSilenceMaxMs);
    }
    if (std::strcmp(kEnvelope[i].key, "watchdog.master_timeout_ms") == 0) {
      EXPECT_EQ(kEnvelope[i].max, kEnvMasterSilenceMaxMs);
    }
  }
  // The node watchdog must leave room above the default box timeout and 4 periods.
  EXPECT_GT(kNodeWatchdogMaxMs, default_params().watchdog.slave_timeout_ms);
  EXPECT_GE(kNodeWatchdogMaxMs * 1000U, kNodeWatchdogMinPeriods * default_params().loop.period_us);
}

TEST(Envelope, ScalesOfSection8HaveBoundsBeforeTheirParametersAndAuthIsInside) {
  EXPECT_EQ(kEnvSigmaMin, 0.1);
  EXPECT_EQ(kEnvSigmaMax, 2.0);
  EXPECT_EQ(kEnvPhiMin, 0.1);
  EXPECT_EQ(kEnvPhiMax, 5.0);
  EXPECT_EQ(kEnvSigmaPhiMax, 2.0);
  EXPECT_LE(kEnvSigmaMin * kEnvPhiMin, kEnvSigmaPhiMax) << "the corner of the least scales is inside";
  // Today's behaviour (scales 1) is inside.
  EXPECT_LE(1.0 * 1.0, kEnvSigmaPhiMax);
  EXPECT_LT(kEnvAuthBadMax, default_params().e2e.window);
  EXPECT_GT(kEnvKeyingMaxMs, 0u);
  // No dummy parameter is added for section 8; the authentication parameters
  // are inside the bounds fixed for them ahead of time, with their rows.
  EXPECT_EQ(param_index("scale.sigma"), kParamCount);
  EXPECT_LE(default_params().e2e.auth_bad_max, kEnvAuthBadMax);
  EXPECT_LE(default_params().e2e.keying_ms, kEnvKeyingMaxMs);
}

// ---------------------------------------------------------------- unsafe images

struct Unsafe {
  const char* what;
  void (*edit)(Params&);
  const char* judged;  // the parameter the sub-code names
};

const Unsafe kUnsafe[] = {
    {"20 ms period (timeouts, ack and ramp stretched so the schema rules hold)",
     [](Params& p) {
       p.loop.period_us = 20000;
       p.watchdog.master_timeout_ms = 40;
       p.watchdog.slave_timeout_ms = 40;
       p.engage.enable_ack_ms = 80;
     },
     "loop.period_us"},
    {"2 s slave timeout", [](Params& p) { p.watchdog.slave_timeout_ms = 2000; }, "watchdog.slave_timeout_ms"},
    {"2 s master timeout", [](Params& p) { p.watchdog.master_timeout_ms = 2000; }, "watchdog.master_timeout_ms"},
    {"2 s timeouts (both: the master's row comes first)",
     [](Params& p) {
       p.watchdog.master_timeout_ms = 2000;
       p.watchdog.slave_timeout_ms = 2000;
     },
     "watchdog.master_timeout_ms"},
    {"999 of 1000 bad frames tolerated",
     [](Params& p) {
       p.e2e.window = 1000;
       p.e2e.bad_max = 999;
     },
     "e2e.bad_max"},
    {"zero damping at the envelope's maximum stiffness (the damping rule names the damping)",
     [](Params& p) {
       p.gains.K_x = 4000.0;
       p.gains.D_x = 0.0;
     },
     "gains.D_x"},
    {"zero damping at the schema's maximum stiffness (the stiffness row comes first)",
     [](Params& p) {
       p.gains.K_x = 5000.0;
       p.gains.D_x = 0.0;
     },
     "gains.K_x"},
    {"zero wall damping at the master wall's envelope stiffness",
     [](Params& p) {
       p.unicycle.K_lm = 1000.0;
       p.unicycle.B_lm = 0.0;
     },
     "unicycle.B_lm"},
    {"slave rate limit at the schema's maximum (100 N per ms; 20 kN per cycle does not fit the schema)",
     [](Params& p) { p.limits.F_s_rate_max_Nps = 100000.0; }, "limits.F_s_rate_max_Nps"},
    {"master rate limit at the schema's maximum", [](Params& p) { p.limits.F_m_rate_max_Nps = 100000.0; },
     "limits.F_m_rate_max_Nps"},
    {"0.5 m tracking bound", [](Params& p) { p.faults.track_max_m = 0.5; }, "faults.track_max_m"},
    {"slave timeout inside its row but too long for the image's force limit (rule slave_travel)",
     [](Params& p) {
       p.limits.F_s_max_N = 50.0;
       p.watchdog.slave_timeout_ms = 20;
     },
     "watchdog.slave_timeout_ms"},
};

TEST(Envelope, EachUnsafeImageOfTheIssueIsRefusedWithItsSubcode) {
  for (const Unsafe& u : kUnsafe) {
    SCOPED_TRACE(u.what);
    Params p = default_params();
    u.edit(p);
    EnvelopeViolation v{};
    EXPECT_EQ(first_violation(p, &v), env_sub(u.judged));
    EXPECT_NE(v.derivation, nullptr);
    // The emulator target skips the envelope (its schema ranges still hold):
    // under --emulator the same values boot into IDLE.
    p.image.target = kImageTargetEmulator;
    EXPECT_EQ(validate(p).count, 0u);
    CoreBoot boot;
    boot.emulator = true;
    const Core core(p, 0, boot);
    EXPECT_EQ(core.param_error(), 0u);
  }
}

TEST(Envelope, NotFiniteIsNeverInside) {
  Params p = default_params();
  p.gains.D_x = std::nan("");
  EXPECT_FALSE(check_envelope(p, nullptr));
  p = default_params();
  p.faults.track_max_m = std::nan("");
  EnvelopeViolation v{};
  EXPECT_FALSE(check_envelope(p, &v));
  EXPECT_EQ(v.field, param_index("faults.track_max_m"));
  // A NaN force limit must not turn the travel rule's timeout bound infinite:
  // every violation listed, the travel rules among them.
  p = default_params();
  p.limits.F_s_max_N = std::nan("");
  std::array<EnvelopeViolation, 16> all{};
  const std::size_t n = envelope_violations(p, all.data(), all.size());
  ASSERT_GE(n, 2u) << "the force row and the slave travel rule";
  bool travel = false;
  for (std::size_t i = 0; i < std::min(n, all.size()); ++i) {
    travel = travel || std::string(all[i].rule).find("travel") != std::string::npos;
  }
  EXPECT_TRUE(travel);
}

TEST(Envelope, ViolationsAreListedInTableOrder) {
  Params p = default_params();
  p.watchdog.slave_timeout_ms = 2000;
  p.gains.D_x = 0.0;
  p.faults.track_max_m = 0.5;
  EnvelopeViolation v[8]{};
  const std::size_t n = envelope_violations(p, v, 8);
  ASSERT_GE(n, 4u);  // slave timeout row, track row, damping_x, slave_travel
  EXPECT_EQ(v[0].field, param_index("watchdog.slave_timeout_ms"));
  EXPECT_EQ(v[1].field, param_index("faults.track_max_m"));
  EXPECT_STREQ(v[2].rule, "damping_x");
  EXPECT_STREQ(v[3].rule, "slave_travel");
  EXPECT_EQ(envelope_violations(p, nullptr, 0), n);
}

// ---------------------------------------------------------------- Core at BOOT

TEST(EnvelopeBoot, CoreRefusesACellImageOutsideWithOrWithoutEmulator) {
  for (const Unsafe& u : kUnsafe) {
    SCOPED_TRACE(u.what);
    Params p = default_params();
    u.edit(p);
    for (const bool emulator : {false, true}) {
      CoreBoot boot;
      boot.emulator = emulator;
      Core core(p, 0, boot);
      const Outputs out = core.step(1000, Inputs{});
      EXPECT_EQ(out.status.state, State::kFault) << "emulator=" << emulator;
      EXPECT_EQ(out.status.fault, FaultCode::kParamInvalid);
      EXPECT_EQ(out.status.fault_sub, env_sub(u.judged)) << "a cell image keeps its envelope";
    }
  }
}

TEST(EnvelopeBoot, EmulatorImageNeedsTheDaemonsEmulatorFlag) {
  const SourceResult emu = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/profiles/emulator.toml");
  ASSERT_TRUE(emu.ok());
  {
    Core core(emu.params, 0, CoreBoot{});
    const Outputs out = core.step(1000, Inputs{});
    EXPECT_EQ(out.status.state, State::kFault);
    EXPECT_EQ(out.status.fault, FaultCode::kParamInvalid);
    EXPECT_EQ(out.status.fault_sub, sub::kParamTarget);
  }
  {
    CoreBoot boot;
    boot.emulator = true;
    Core core(emu.params, 0, boot);
    const Outputs out = core.step(1000, Inputs{});
    EXPECT_EQ(out.status.state, State::kIdle) << "sub 0x" << std::hex << out.status.fault_sub;
    EXPECT_EQ(core.params().loop.period_us, 8000u) << "it runs with its own values";
  }
  // An emulator image still obeys the schema's ranges and rules.
  Params bad = emu.params;
  bad.unicycle.K_lm = 6000.0;
  CoreBoot boot;
  boot.emulator = true;
  Core core(bad, 0, boot);
  EXPECT_EQ(core.step(1000, Inputs{}).status.fault_sub, 0x1000u | param_index("unicycle.K_lm"));
}

TEST(EnvelopeBoot, LoadErrorComesFirst) {
  Params p = default_params();
  p.faults.track_max_m = 0.5;
  Core core(p, sub::kParamImageCrc, CoreBoot{});
  EXPECT_EQ(core.step(1000, Inputs{}).status.fault_sub, sub::kParamImageCrc);
}

// ---------------------------------------------------------------- a Box booted from a store

// Two conforming nodes in memory: each cycle each sends one state answering the
// last command it received (echo of its Cycle, Enabled as commanded, deadman
// pressed, enabling chain closed, at rest). Every command the box sends is
// decoded and kept. Authentication: the box holds the TEST keys; the nodes send their
// KEY_HELLO in the first cycle (no state before they are keyed), seal their
// states and act on commands that verify; requests are sealed with the
// console key.
class Cell {
 public:
  Cell(const Params& p, std::uint16_t load_error, bool emulator)
      : period_us_(p.loop.period_us), box_(p, load_error, keys_.attach(config(emulator))) {
    console_.use_session(kSession);
  }

  static BoxConfig config(bool emulator) {
    BoxConfig c;
    c.session = kSession;
    c.emulator = emulator;
    return c;
  }

  void request_engage(Mode mode) { request(RequestKind::kEngage, mode); }

  void request(RequestKind kind, Mode mode) {
    proto::OperatorView o;
    o.request = kind;
    o.mode = mode;
    o.seq = ++seq_;
    o.session = kSession;
    proto::CanFrame f = sealed_request(console_.end(), o, op_counter_++);
    f.iface = kBusMaster;
    f.timestamp_us = now_us_;
    rx_.push_back(f);
  }

  void cycle() {
    if (!hellos_sent_) {
      rx_.push_back(master_link_.hello(kBusMaster));
      rx_.push_back(slave_link_.hello(kBusSlave));
      hellos_sent_ = true;
    }
    if (master_link_.keyed()) {
      send_state(proto::Msg::kMasterState, kBusMaster, master_, master_counter_++);
    }
    if (slave_link_.keyed()) {
      send_state(proto::Msg::kSlaveState, kBusSlave, slave_, slave_counter_++);
    }
    const Box::TxBatch& tx = box_.step(CycleInput{now_us_, rx_.data(), rx_.size()});
    rx_.clear();
    for (std::size_t i = 0; i < tx.count; ++i) {
      const proto::CanFrame& f = tx.frames[i];
      // A node acts on a command only when it verifies under its key.
      take(master_link_, f, &master_);
      take(slave_link_, f, &slave_);
      proto::CommandView c;
      if (proto::decode_command(f, proto::Msg::kMasterCmd, &c) == proto::Integrity::kOk) {
        master_cmds.push_back(c);
      } else if (proto::decode_command(f, proto::Msg::kSlaveCmd, &c) == proto::Integrity::kOk) {
        slave_cmds.push_back(c);
      }
      proto::StatusView s = status;
      if (f.iface == kBusMaster && proto::decode_status(f, &s) == proto::Integrity::kOk && s.page == 0) {
        status = s;
        ++statuses;
      }
    }
    now_us_ += period_us_;
  }

  std::vector<proto::CommandView> master_cmds;
  std::vector<proto::CommandView> slave_cmds;
  proto::StatusView status;
  int statuses = 0;

 private:
  static constexpr std::uint64_t kSession = 0x5AFE0E1E0B0E5EEDULL;
  struct Node {
    bool heard = false;
    bool enabled = false;
    std::uint32_t echo = 0;
  };

  static void take(test::NodeLink& link, const proto::CanFrame& f, Node* n) {
    const std::uint32_t verified = link.cmd_verified;
    link.take(f);
    if (link.cmd_verified != verified) {
      *n = Node{true, link.last_cmd.enable, link.last_cmd.cycle};
    }
  }

  void send_state(proto::Msg which, std::uint8_t bus, const Node& n, std::uint8_t counter) {
    proto::StateView v;
    v.state.pose = which == proto::Msg::kMasterState ? Vec4(0.0, 0.0, 0.05, 0.0) : Vec4(0.0, 0.0, 0.01, 0.0);
    v.state.deadman = true;
    v.state.chain_closed = true;
    v.enabled = n.enabled;
    v.echo_cycle = n.echo;
    proto::CanFrame f;
    proto::encode_state(which, v, counter, &f);
    f.iface = bus;
    f.timestamp_us = now_us_;
    (which == proto::Msg::kMasterState ? master_link_ : slave_link_).seal_state(&f);
    rx_.push_back(f);
  }

  std::uint32_t period_us_;
  test::BoxKeys keys_;  // before the Box: its provider points into the ring
  Box box_;
  test::NodeLink master_link_{auth::Link::kMaster, test::kMasterNonce};
  test::NodeLink slave_link_{auth::Link::kSlave, test::kSlaveNonce};
  test::ConsoleLink console_;
  bool hellos_sent_ = false;
  std::uint64_t now_us_ = 1000000;
  std::vector<proto::CanFrame> rx_;
  Node master_;
  Node slave_;
  std::uint8_t master_counter_ = 0;
  std::uint8_t slave_counter_ = 0;
  std::uint8_t op_counter_ = 0;
  std::uint16_t seq_ = 0;
};

class EnvelopeStore : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/cutbox_envelope_test.XXXXXX";
    const char* d = ::mkdtemp(tmpl);
    ASSERT_NE(d, nullptr);
    dir_ = d;
    store_ = dir_ + "/params.store";
  }
  void TearDown() override {
    std::remove(store_.c_str());
    ::rmdir(dir_.c_str());
  }

  // Plants `p` in slot A as a store written by some other tool would hold it:
  // flash_store() checks only integrity and validate(), not the envelope.
  void plant(const Params& p) const {
    std::vector<std::uint8_t> image(kParamImageMaxSize);
    image.resize(encode_param_image(p, 0, image.data(), image.size()));
    const FlashResult r = flash_store_file(store_, image);
    ASSERT_TRUE(r.ok) << r.message;
  }

  // Boots a Box from the store, asks to engage, then to reset and to engage
  // again (with both nodes present and answering) and runs `cycles`; returns
  // the number of commands with Enable = 1 it sent.
  static int enables_sent(Cell& cell, int cycles) {
    for (int i = 0; i < cycles; ++i) {
      if (i == 5 || i == cycles / 2 + 5) {
        cell.request_engage(Mode::kU);
      } else if (i == cycles / 2) {
        cell.request(RequestKind::kReset, Mode::kU);
      }
      cell.cycle();
    }
    int enables = 0;
    for (const auto& c : cell.master_cmds) {
      enables += c.enable ? 1 : 0;
    }
    for (const auto& c : cell.slave_cmds) {
      enables += c.enable ? 1 : 0;
    }
    return enables;
  }

  std::string dir_;
  std::string store_;
};

TEST_F(EnvelopeStore, TheRigEnablesADefaultImage) {
  // Control: the same cell with the default image does command Enable = 1, so
  // the zero counts below are the envelope's doing.
  plant(default_params());
  const BootParams bp = load_boot_params(store_);
  ASSERT_EQ(bp.load_error, 0) << bp.message;
  Cell cell(bp.params, bp.load_error, false);
  EXPECT_GT(enables_sent(cell, 2000), 0);
  EXPECT_EQ(cell.status.fault, FaultCode::kNone);
}

TEST_F(EnvelopeStore, AnImageOutsideBootsIntoFaultAndNeverEnables) {
  for (const Unsafe& u : kUnsafe) {
    SCOPED_TRACE(u.what);
    Params p = default_params();
    u.edit(p);
    plant(p);
    const BootParams bp = load_boot_params(store_);
    ASSERT_EQ(bp.load_error, 0) << "the store boots it (integrity and ranges are fine): " << bp.message;
    for (const bool emulator : {false, true}) {
      Cell cell(bp.params, bp.load_error, emulator);
      const int cycles = 2000;
      EXPECT_EQ(enables_sent(cell, cycles), 0) << "emulator=" << emulator;
      EXPECT_GT(cell.master_cmds.size(), 0u) << "the box keeps commanding (zero, Enable = 0)";
      EXPECT_GT(cell.slave_cmds.size(), 0u);
      for (const auto& c : cell.slave_cmds) {
        ASSERT_EQ(c.wrench, Vec4::Zero());
      }
      ASSERT_GT(cell.statuses, 0);
      EXPECT_EQ(cell.status.state, State::kFault);
      EXPECT_EQ(cell.status.fault, FaultCode::kParamInvalid);
      EXPECT_EQ(cell.status.fault_sub, env_sub(u.judged));
    }
  }
}

TEST_F(EnvelopeStore, EmulatorImageFromTheStore) {
  const SourceResult emu = load_param_source(std::string(CUTBOX_SOURCE_DIR) + "/config/profiles/emulator.toml");
  ASSERT_TRUE(emu.ok());
  plant(emu.params);
  const BootParams bp = load_boot_params(store_);
  ASSERT_EQ(bp.load_error, 0) << bp.message;
  {
    Cell cell(bp.params, bp.load_error, false);
    EXPECT_EQ(enables_sent(cell, 400), 0);
    EXPECT_EQ(cell.status.fault, FaultCode::kParamInvalid);
    EXPECT_EQ(cell.status.fault_sub, sub::kParamTarget);
  }
  {
    Cell cell(bp.params, bp.load_error, true);
    cell.cycle();
    cell.cycle();
    EXPECT_EQ(cell.status.state, State::kIdle);
    EXPECT_EQ(cell.status.fault, FaultCode::kNone);
  }
}

}  // namespace
}  // namespace cutbox
