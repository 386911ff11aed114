// cutbox-console status --follow (host_tools/tools/console_status.h): which
// BOX_STATUS differences make a line (status_changes, follow_line: never the
// cycle, ages, latencies or counters; every followed field by its name, text
// and JSON), and the follow loop (follow_status) on a keyed Box's frames
// (tests/unit/box_keys_rig.h) through a fake port in simulated time, no CAN:
// a baseline, then one line per change, a forged frame never printed but
// counted, a stop request ends it with 0, a silent box with 1 naming the
// interface.
#include <gtest/gtest.h>

#include <algorithm>
#include <csignal>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "../unit/box_keys_rig.h"
#include "clock.h"
#include "cutbox/node_codec.h"
#include "key_store.h"
#include "port.h"
#include "tools/console_status.h"
#include "tools/tool_support.h"

namespace cutbox {
namespace {

using tools::StatusAuth;
using tools::console::follow_line;
using tools::console::follow_status;
using tools::console::FollowSetup;
using tools::console::Seen;
using tools::console::status_changes;

// ----------------------------------------------------------------- change detection

/// A page 0 status of an engaged box.
proto::StatusView active_status() {
  proto::StatusView s;
  s.page = 0;
  s.state = State::kActive;
  s.mode = Mode::kU;
  s.phase = EngagePhase::kNone;
  s.event = Event::kNone;
  s.cycle = 12000;
  s.master_enabled = true;
  s.slave_enabled = true;
  s.chain_closed = true;
  s.master_age_s = 0.001;
  s.slave_age_s = 0.002;
  return s;
}

Seen seen_of(const proto::StatusView& v) {
  Seen s;
  s.v = v;
  s.page0 = true;
  return s;
}

TEST(FollowChanges, TheCycleAgesLatenciesAndCountersMakeNoLine) {
  const proto::StatusView a = active_status();
  proto::StatusView b = a;
  b.cycle += 10;
  b.fault_cycle += 3;
  b.master_age_s = 0.004;
  b.slave_age_s = 0.0;
  b.master_age_cycles = 4;
  b.slave_age_cycles = 7;
  b.master_echo_fresh = !a.master_echo_fresh;
  b.wake_latency_max_s = 0.5;
  b.wake_latency_avg_s = 0.1;
  b.compute_max_s = 0.2;
  b.missed_deadlines += 5;
  b.e2e_bad_total += 2;
  b.rx_unknown += 1;
  b.rx_wrong_bus += 1;
  b.rx_dropped += 1;
  b.tx_failed += 1;
  b.mode_change_ignored += 1;
  b.limit_flags = 0x1FF;
  b.session = 0x1234;
  b.auth_bad_console += 1;
  EXPECT_TRUE(status_changes(a, b).empty());
  EXPECT_EQ(follow_line(&a, seen_of(b), 0, false), "");
  EXPECT_EQ(follow_line(&a, seen_of(b), 0, true), "");
}

TEST(FollowChanges, AStateChangeIsOneLineNamingTheStateOldAndNew) {
  const proto::StatusView a = active_status();
  proto::StatusView b = a;
  b.cycle = 12345;
  b.master_age_s = 0.009;
  b.state = State::kFault;
  EXPECT_EQ(status_changes(a, b), std::vector<std::string>{"state"});
  EXPECT_EQ(follow_line(&a, seen_of(b), 0, false), "cycle 12345: state ACTIVE -> FAULT");
  const nlohmann::json j = nlohmann::json::parse(follow_line(&a, seen_of(b), 0, true));
  EXPECT_EQ(j["changed"], nlohmann::json::array({"state"}));
  EXPECT_EQ(j["baseline"], false);
  EXPECT_EQ(j["cycle"], 12345);
  EXPECT_EQ(j["state"], "FAULT");
  EXPECT_EQ(j["mode"], "U");
  // The one-shot --json's fields are all there.
  const nlohmann::ordered_json one_shot = tools::console::status_json(seen_of(b), 0, false, 0);
  for (const auto& kv : one_shot.items()) {
    EXPECT_TRUE(j.contains(kv.key())) << kv.key();
  }
}

TEST(FollowChanges, EveryFollowedFieldIsNamedInTheWordsOfTheOneShotStatus) {
  struct Case {
    const char* key;
    const char* text;
    std::function<void(proto::StatusView*)> change;
  };
  const std::vector<Case> cases = {
      {"state", "state ACTIVE -> IDLE", [](proto::StatusView* s) { s->state = State::kIdle; }},
      {"mode", "mode U -> C", [](proto::StatusView* s) { s->mode = Mode::kC; }},
      {"phase", "phase NONE -> ", [](proto::StatusView* s) { s->phase = EngagePhase::kClutchWait; }},
      {"fault", "fault NONE -> ", [](proto::StatusView* s) { s->fault = FaultCode::kSlaveAuth; }},
      {"fault_sub", "sub-code 0x0000 -> 0x0102", [](proto::StatusView* s) { s->fault_sub = 0x0102; }},
      {"event", "event NONE -> ", [](proto::StatusView* s) { s->event = Event::kTareDone; }},
      {"blocked_by", "blocked-by NONE -> ", [](proto::StatusView* s) { s->blocked_by = Event::kTareDone; }},
      {"absent_mask", "absent - -> MS", [](proto::StatusView* s) { s->absent_mask = 3; }},
      {"master_enabled", "enabled master 1 -> 0", [](proto::StatusView* s) { s->master_enabled = false; }},
      {"slave_enabled", "enabled slave 1 -> 0", [](proto::StatusView* s) { s->slave_enabled = false; }},
      {"master_limited", "limited master 0 -> 1", [](proto::StatusView* s) { s->master_limited = true; }},
      {"slave_limited", "limited slave 0 -> 1", [](proto::StatusView* s) { s->slave_limited = true; }},
      {"chain_closed", "chain closed -> open", [](proto::StatusView* s) { s->chain_closed = false; }},
  };
  const proto::StatusView a = active_status();
  for (const Case& c : cases) {
    proto::StatusView b = a;
    c.change(&b);
    EXPECT_EQ(status_changes(a, b), std::vector<std::string>{c.key}) << c.key;
    const std::string line = follow_line(&a, seen_of(b), 0, false);
    EXPECT_EQ(line.rfind("cycle 12000: ", 0), 0U) << line;
    EXPECT_NE(line.find(c.text), std::string::npos) << c.key << ": " << line;
    EXPECT_EQ(line.find(", "), std::string::npos) << "one change, one item: " << line;
    const nlohmann::json j = nlohmann::json::parse(follow_line(&a, seen_of(b), 0, true));
    EXPECT_EQ(j["changed"], nlohmann::json::array({c.key})) << c.key;
  }
  // Two at once: both, in the one-shot's order.
  proto::StatusView b = a;
  b.absent_mask = 2;
  b.state = State::kFault;
  EXPECT_EQ(status_changes(a, b), (std::vector<std::string>{"state", "absent_mask"}));
  EXPECT_EQ(follow_line(&a, seen_of(b), 0, false), "cycle 12000: state ACTIVE -> FAULT, absent - -> S");
}

TEST(FollowChanges, TheBaselineGivesEveryFollowedField) {
  const proto::StatusView a = active_status();
  const std::string line = follow_line(nullptr, seen_of(a), 0, false);
  EXPECT_EQ(line,
            "cycle 12000: baseline: state ACTIVE, mode U, phase NONE, fault NONE, sub-code 0x0000, event NONE, "
            "blocked-by NONE, absent -, enabled master 1, enabled slave 1, limited master 0, limited slave 0, "
            "chain closed");
  const nlohmann::json j = nlohmann::json::parse(follow_line(nullptr, seen_of(a), 0, true));
  EXPECT_EQ(j["baseline"], true);
  EXPECT_EQ(j["changed"].size(), 13U);
  EXPECT_EQ(j["page1"], false);
  EXPECT_TRUE(j["session"].is_null());
}

// ----------------------------------------------------------------- the follow loop

/// Frames due at simulated times; a Clock whose sleeps jump there.
struct Bus {
  std::vector<std::pair<std::uint64_t, proto::CanFrame>> frames;  ///< (due us, frame), due order
  std::size_t next = 0;
  std::uint64_t now_us = 0;
  std::uint64_t stop_at_us = UINT64_MAX;  ///< the "signal": *stop set from then on
  volatile std::sig_atomic_t stop = 0;
};

class FakeClock final : public Clock {
 public:
  explicit FakeClock(Bus* bus) : bus_(bus) {}
  std::uint64_t now_us() noexcept override { return bus_->now_us; }
  void sleep_until_us(std::uint64_t t_us) noexcept override {
    bus_->now_us = std::max(bus_->now_us, t_us);
    if (bus_->now_us >= bus_->stop_at_us) {
      bus_->stop = 1;
    }
  }

 private:
  Bus* bus_;
};

class FakePort final : public Port {
 public:
  explicit FakePort(Bus* bus) : bus_(bus) {}
  bool open(std::string*) override { return true; }
  std::size_t recv_all(proto::CanFrame* out, std::size_t cap) noexcept override {
    std::size_t n = 0;
    while (n < cap && bus_->next < bus_->frames.size() && bus_->frames[bus_->next].first <= bus_->now_us) {
      out[n] = bus_->frames[bus_->next].second;
      out[n].timestamp_us = bus_->frames[bus_->next].first;
      ++n;
      ++bus_->next;
    }
    return n;
  }
  bool send(const proto::CanFrame&) noexcept override { return false; }
  BusHealth health() noexcept override { return {}; }
  const PortStats& stats() const noexcept override { return stats_; }
  const std::string& name() const noexcept override { return name_; }

 private:
  Bus* bus_;
  PortStats stats_;
  std::string name_ = "vfake0";
};

/// The master bus's BOX_STATUS of `cycles` cycles of `rig` (nodes talking or
/// silent), due at the box's cycle times.
void run_box(test::BoxRig& rig, int cycles, bool nodes, Bus* bus) {
  for (int k = 0; k < cycles; ++k) {
    const std::uint64_t t = rig.now_us;
    const Box::TxBatch& tx = nodes ? rig.step_good() : rig.step({});
    for (std::size_t i = 0; i < tx.count; ++i) {
      if (tx.frames[i].id == proto::kIdBoxStatus && tx.frames[i].iface == kBusMaster) {
        bus->frames.emplace_back(t, tx.frames[i]);
      }
    }
  }
}

struct Followed {
  int rc = -1;
  std::vector<std::string> lines;
  std::string err;
  std::uint64_t ended_us = 0;
};

/// The contents of a tmpfile, line by line.
std::vector<std::string> lines_of(std::FILE* f) {
  std::vector<std::string> out;
  std::rewind(f);
  std::string cur;
  for (int c = std::fgetc(f); c != EOF; c = std::fgetc(f)) {
    if (c == '\n') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += static_cast<char>(c);
    }
  }
  return out;
}

Followed follow(Bus* bus, const KeyStore& keys, bool json, double timeout_s) {
  FakeClock clock(bus);
  FakePort port(bus);
  StatusAuth auth(keys);
  FollowSetup setup;
  setup.ifname = "vfake0";
  setup.json = json;
  setup.timeout_s = timeout_s;
  std::FILE* out = std::tmpfile();
  std::FILE* err = std::tmpfile();
  Followed r;
  if (out == nullptr || err == nullptr) {
    ADD_FAILURE() << "tmpfile";
    return r;
  }
  r.rc = follow_status(port, clock, auth, setup, &bus->stop, out, err);
  r.ended_us = bus->now_us;
  r.lines = lines_of(out);
  for (const std::string& l : lines_of(err)) {
    r.err += l + "\n";
  }
  std::fclose(out);
  std::fclose(err);
  return r;
}

/// A box with its nodes for 1 s, then the nodes silent for 1 s, then back for
/// 1 s: the status frames of 3 s (100 Hz), one forged among them.
Bus a_box_whose_nodes_go_silent() {
  Bus bus;
  test::BoxRig rig;
  bus.now_us = rig.now_us;
  run_box(rig, 1000, true, &bus);
  run_box(rig, 1000, false, &bus);
  run_box(rig, 1000, true, &bus);
  // A forged page 0 (another mode; the MAC bytes left 0, CRC good) in the middle.
  for (std::size_t i = 0; i < bus.frames.size(); ++i) {
    const auto [t, f] = bus.frames[i];
    proto::StatusView v;
    if (t > rig.now_us - 1500000 && proto::decode_status(f, &v) == proto::Integrity::kOk && v.page == 0) {
      v.mode = Mode::kC;
      proto::CanFrame forged = f;
      proto::encode_status(v, f.data[2], &forged);
      bus.frames.insert(bus.frames.begin() + static_cast<std::ptrdiff_t>(i), {t, forged});
      break;
    }
  }
  bus.stop_at_us = rig.now_us + 20000;
  return bus;
}

TEST(FollowStatus, ABaselineThenOneLinePerChangeUntilTheStop) {
  Bus bus = a_box_whose_nodes_go_silent();
  const std::size_t frames = bus.frames.size();
  const Followed r = follow(&bus, test_key_store(), false, 1.0);
  EXPECT_EQ(r.rc, 0) << r.err;
  ASSERT_GE(r.lines.size(), 3U);
  EXPECT_LT(r.lines.size(), frames / 10) << "one line per change, not per frame";
  EXPECT_EQ(r.lines[0].rfind("cycle ", 0), 0U);
  EXPECT_NE(r.lines[0].find(": baseline: state "), std::string::npos) << r.lines[0];
  bool absent = false;
  for (std::size_t i = 1; i < r.lines.size(); ++i) {
    EXPECT_EQ(r.lines[i].rfind("cycle ", 0), 0U) << r.lines[i];
    EXPECT_EQ(r.lines[i].find("baseline"), std::string::npos) << r.lines[i];
    EXPECT_NE(r.lines[i].find(" -> "), std::string::npos) << r.lines[i];
    EXPECT_EQ(r.lines[i].find("-> C"), std::string::npos) << "the forged frame printed: " << r.lines[i];
    absent = absent || r.lines[i].find("absent - -> MS") != std::string::npos;
  }
  EXPECT_TRUE(absent) << "the silent nodes are not named";
  EXPECT_NE(r.err.find("follow on vfake0 ended"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(", 1 failed their MAC"), std::string::npos) << r.err;
}

TEST(FollowStatus, JsonIsOneObjectALineWithWhatChanged) {
  Bus bus = a_box_whose_nodes_go_silent();
  const Followed r = follow(&bus, test_key_store(), true, 1.0);
  EXPECT_EQ(r.rc, 0) << r.err;
  ASSERT_GE(r.lines.size(), 3U);
  std::uint64_t cycle = 0;
  for (std::size_t i = 0; i < r.lines.size(); ++i) {
    const nlohmann::json j = nlohmann::json::parse(r.lines[i]);
    ASSERT_TRUE(j.is_object()) << r.lines[i];
    EXPECT_EQ(j["baseline"], i == 0) << r.lines[i];
    ASSERT_TRUE(j["changed"].is_array()) << r.lines[i];
    EXPECT_EQ(j["changed"].size() == 13U, i == 0) << r.lines[i];
    EXPECT_FALSE(j["changed"].empty());
    EXPECT_NE(j["mode"], "C") << "the forged frame printed";
    EXPECT_TRUE(i == 0 || j["cycle"].get<std::uint64_t>() > cycle) << r.lines[i];
    cycle = j["cycle"].get<std::uint64_t>();
  }
  // The nodes come (their first frames), go silent and come back: the absent
  // mask and the chain change each time, in that order.
  const nlohmann::json first = nlohmann::json::parse(r.lines[1]);
  EXPECT_EQ(first["changed"], nlohmann::json::array({"absent_mask", "chain_closed"}));
  EXPECT_EQ(first["absent_mask"], 0);
}

TEST(FollowStatus, ABoxThatStopsEndsItWith1AfterTheTimeoutNamingTheInterface) {
  Bus bus;
  test::BoxRig rig;
  bus.now_us = rig.now_us;
  run_box(rig, 500, true, &bus);
  const std::uint64_t last_us = bus.frames.back().first;
  const Followed r = follow(&bus, test_key_store(), false, 0.5);
  EXPECT_EQ(r.rc, 1);
  EXPECT_GE(r.lines.size(), 2U);
  EXPECT_NE(r.err.find("BOX_STATUS stopped on vfake0: none for 0.5 s after cycle "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("ended (timeout)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(", 0 failed their MAC"), std::string::npos) << r.err;
  // Noticed in the box's silence, not before it (simulated time).
  EXPECT_GE(r.ended_us, last_us + 500000U);
  EXPECT_LE(r.ended_us, last_us + 500000U + 20000U);
}

TEST(FollowStatus, NoBoxAtAllIsExit1AfterTheTimeout) {
  Bus bus;
  bus.now_us = 1000000;
  const Followed r = follow(&bus, test_key_store(), false, 0.2);
  EXPECT_EQ(r.rc, 1);
  EXPECT_TRUE(r.lines.empty());
  EXPECT_NE(r.err.find("no BOX_STATUS on vfake0 within 0.2 s"), std::string::npos) << r.err;
  EXPECT_EQ(r.ended_us, 1200000U);
}

TEST(FollowStatus, UnderAWrongConsoleKeyNothingIsPrintedAndTheFailuresAreCounted) {
  Bus bus;
  test::BoxRig rig;
  bus.now_us = rig.now_us;
  run_box(rig, 2000, true, &bus);
  const Followed r = follow(&bus, test::wrong_key_store(), false, 0.5);
  EXPECT_EQ(r.rc, 1);
  EXPECT_TRUE(r.lines.empty());
  EXPECT_NE(r.err.find("no verified BOX_STATUS on vfake0"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(" 0 BOX_STATUS verified"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(tools::kStatusMacFailure), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find(", 0 failed their MAC"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace cutbox
