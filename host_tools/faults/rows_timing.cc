// The fault matrix's timing and watchdog rows: a node silent, late and stalled
// box cycles, a node safe by its own watchdog (the lunge), the 32-bit Cycle wrap.
#include "faults/rows.h"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {

std::vector<Row> timing_rows() {
  RowList v;
  const Bounds bound;
  const std::uint32_t stall_missed = 50000U / bound.p.loop.period_us - 1U;  // deadlines missed by a 50 ms stall

  // ---- timeouts
  v.section(Section::kTimeouts);
  v.push_back(active_row("master silent", "MASTER_STATE frames lost on the way to the box (the node still hears)",
                         Mode::kT, fault(FaultCode::kMasterTimeout, sub::kTimeoutSilent, bound.t_m + 1),
                         [](Bench& b) { b.to_box = [](CanFrame& f) { return f.id != proto::kIdMasterState; }; }));
  v.push_back(active_row("slave silent", "SLAVE_STATE frames lost", Mode::kU,
                         fault(FaultCode::kSlaveTimeout, sub::kTimeoutSilent, bound.t_s + 1),
                         [](Bench& b) { b.to_box = [](CanFrame& f) { return f.id != proto::kIdSlaveState; }; }));
  {
    Row row{"slave silent in ENGAGE", "SLAVE_STATE frames lost 20 cycles after the engage request",
            fault(FaultCode::kSlaveTimeout, sub::kTimeoutSilent, bound.t_s + 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.request(RequestKind::kEngage, Mode::kC);
      b.run(20);
      r.where = std::string(state_name(b.status().state)) + " C " + phase_name(b.status().phase);
      const std::uint32_t inj = next_cycle(b);
      b.to_box = [](CanFrame& f) { return f.id != proto::kIdSlaveState; };
      b.run(200);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  // ---- timing
  v.section(Section::kTiming);
  v.push_back(active_row("late cycles", "every other cycle computes 1.5 periods (one missed deadline each)", Mode::kT,
                         fault(FaultCode::kLoopOverrun, static_cast<std::uint16_t>(bound.p.loop.overrun_max + 1),
                               2 * static_cast<int>(bound.p.loop.overrun_max) + 2),
                         [](Bench& b) {
                           auto k = std::make_shared<unsigned>(0);
                           b.before_step = [&b, k]() {
                             if ((++*k % 2U) == 1U) b.end_cycle_late(b.period() * 3U / 2U);
                           };
                         }));
  v.push_back(active_row(
      "box stalled 50 ms", "the box's cycle ends 50 ms late (SIGSTOP); nodes run on, frames queue", Mode::kC,
      fault(FaultCode::kLoopOverrun, static_cast<std::uint16_t>(stall_missed), 1),
      [](Bench& b) {
        auto done = std::make_shared<bool>(false);
        b.before_step = [&b, done]() {
          if (!*done) {
            *done = true;
            b.end_cycle_late(50000);
          }
        };
      },
      300, 0,
      [](Result& r, const Bench& b, std::uint32_t inj) {
        // During the stall both nodes must have gone safe by their own watchdog.
        const bool m = b.master.watchdog_expired() || b.master.counters().watchdog_trips > 0;
        const bool s = b.slave.counters().watchdog_trips > 0;
        if (!m || !s) {
          r.safe_ok = false;
          r.failure = "a node's watchdog did not trip during the stall";
        }
        std::size_t rx = 0;
        for (const CycleRecord& c : b.records) {
          if (c.status.cycle == inj + 1U) rx = c.rx_count;
        }
        r.note = std::string("both nodes' watchdogs tripped during the stall: ") + (m && s ? "yes" : "NO") +
                 "; frames handed to the resume step: " + std::to_string(rx) + " (at most " +
                 std::to_string(Box::kRxBudgetPerBus) +
                 " per bus), of which dropped unjudged: " + std::to_string(b.box.counters().rx_dropped) +
                 ", bad: " + std::to_string(b.status().e2e_bad_total) +
                 ". v2 closes the v1 finding (MASTER_E2E 0x0005, the queued frames judged as babbling): the core "
                 "counts the 49 missed deadlines from its own clock before it judges the frames, and frames "
                 "beyond 8 per node in a clamped cycle are dropped, never bad (CONTROL_SPEC 7 \"Bus\")";
      }));
  // ---- a node safe by itself while its frames keep arriving, then re-enabled (the lunge)
  v.section(Section::kLunge);
  {
    const auto lunge_post = [](std::uint64_t outage_us) {
      return [outage_us](Result& r, Bench& b, std::uint32_t inj) {
        const bool tripped = b.slave.counters().watchdog_trips > 0;
        // From the end of the outage on the slave hears the box again: it must never apply again.
        std::size_t after = 0;
        bool reapplied = false;
        for (const CycleRecord& c : b.records) {
          if (since(c.status.cycle, inj) >= 0 && c.t_us >= outage_us) {
            ++after;
            reapplied = reapplied || c.slave_applying;
          }
        }
        if (!tripped) post_fail(r, "the slave's own watchdog did not trip");
        if (reapplied) post_fail(r, "the slave applied a wrench again after the outage (the lunge)");
        char buf[200];
        std::snprintf(buf, sizeof buf,
                      "the slave's own watchdog tripped: %s; %zu cycles after the outage, slave re-applied: %s; "
                      "largest |f| a node applied when it started applying: %.2f N (slave)",
                      tripped ? "yes" : "NO", after, reapplied ? "YES" : "never", r.max_rise_s);
        r.note = buf;
      };
    };
    {
      constexpr std::uint64_t kOutageUs = 500000;
      auto end_us = std::make_shared<std::uint64_t>(0);
      Row row = active_row(
          "lunge: slave safe by its own watchdog",
          "SLAVE_CMD lost for 500 ms while the slave's frames keep reaching the box: the slave goes safe by its "
          "20 ms watchdog, free-runs, and would take the next Enable = 1 with the wrench the law reached meanwhile "
          "(a v1 node)",
          Mode::kT, fault(FaultCode::kSlaveTimeout, sub::kTimeoutStaleEcho, bound.t_s + 1 + bound.echo_age),
          [end_us](Bench& b) {
            *end_us = b.now_us + kOutageUs;
            b.to_node = [&b, end_us](CanFrame& f) { return f.id != proto::kIdSlaveCmd || b.now_us >= *end_us; };
          },
          800, bound.node_wd,
          [end_us, lunge_post](Result& r, Bench& b, std::uint32_t inj) { lunge_post (*end_us)(r, b, inj); });
      row.note = "v1: the box stayed ACTIVE and the slave took the next command at once (14.7 N after 500 ms)";
      v.push_back(row);
    }
    {
      Setup s;
      s.node_watchdog_ms = 2;  // goes safe while its last answers are still fresh
      auto end_us = std::make_shared<std::uint64_t>(0);
      Row row = setup_row(
          "lunge: slave safe while its echo is fresh",
          "a slave with a 2 ms watchdog; SLAVE_CMD lost for 5 cycles: it goes safe, reports Enabled = 0 echoing "
          "a recent command, and would take the next Enable = 1 at once",
          s, Mode::kT, fault(FaultCode::kSlaveDisabled, sub::kDisabledDropped, bound.echo_age),
          [end_us](Bench& b) {
            *end_us = b.now_us + std::uint64_t{5} * b.period();
            b.to_node = [&b, end_us](CanFrame& f) { return f.id != proto::kIdSlaveCmd || b.now_us >= *end_us; };
          },
          300, 0, [end_us, lunge_post](Result& r, Bench& b, std::uint32_t inj) { lunge_post (*end_us)(r, b, inj); });
      v.push_back(row);
    }
    {
      // The same 500 ms outage with a valid slave timeout longer than it: the
      // box's timeout cannot catch it, the slave's own word can.
      Setup s;
      s.params.watchdog.slave_timeout_ms = 1000;
      // Outside a cell's envelope (20 ms): shown on an emulator image, the box as with --emulator.
      s.params.image.target = kImageTargetEmulator;
      s.box.emulator = true;
      auto end_us = std::make_shared<std::uint64_t>(0);
      Row row = setup_row(
          "lunge: box timeout above the node's watchdog",
          "watchdog.slave_timeout_ms = 1000 (valid: 1..2000); SLAVE_CMD lost for 500 ms, the slave safe by its "
          "20 ms watchdog, then the commands come back (a v1 node: the next Enable = 1 re-enables it)",
          s, Mode::kT, fault(FaultCode::kSlaveDisabled, sub::kDisabledDropped, bound.node_wd),
          [end_us](Bench& b) {
            *end_us = b.now_us + 500000U;
            b.to_node = [&b, end_us](CanFrame& f) { return f.id != proto::kIdSlaveCmd || b.now_us >= *end_us; };
          },
          1500, bound.node_wd,
          [end_us, lunge_post](Result& r, Bench& b, std::uint32_t inj) { lunge_post (*end_us)(r, b, inj); });
      row.note =
          "its free-running states answer an old command (not data), but that command carried Enable = 1 and "
          "they say Enabled = 0: SLAVE_DISABLED DROPPED at the slave's first such frame, before any re-enable "
          "(a FINDING of this matrix until the box judged the Enabled bit of old-echo frames)";
      v.push_back(row);
    }
  }
  // ---- the stall with an emulator-like overrun bound
  v.section(Section::kStallAndWrap);
  for (int tripped = 0; tripped < 2; ++tripped) {
    Setup s;
    s.params.loop.overrun_max = 100;  // config/profiles/emulator.toml's bound: 49 missed deadlines tolerated
    // Outside a cell's envelope (50): an emulator image, the box as with --emulator.
    s.params.image.target = kImageTargetEmulator;
    s.box.emulator = true;
    s.node_watchdog_ms = tripped == 1 ? 20 : 100;
    const Outcome ex =
        tripped == 1 ? fault(FaultCode::kMasterDisabled, sub::kDisabledDropped, 1) : no_fault(State::kActive);
    Row row = setup_row(
        tripped == 1 ? "box stalled 50 ms, overrun tolerated, nodes safe" : "box stalled 50 ms, overrun tolerated",
        std::string("loop.overrun_max = 100 (emulator profile); nodes' watchdogs ") + (tripped == 1 ? "20" : "100") +
            " ms; the box's cycle ends 50 ms late, frames queue",
        s, Mode::kC, ex,
        [](Bench& b) {
          auto done = std::make_shared<bool>(false);
          b.before_step = [&b, done]() {
            if (!*done) {
              *done = true;
              b.end_cycle_late(50000);
            }
          };
        },
        300, 0,
        [tripped](Result& r, Bench& b, std::uint32_t inj) {
          (void)inj;
          const Status& st = b.status();
          const bool trips = b.master.counters().watchdog_trips > 0 && b.slave.counters().watchdog_trips > 0;
          if (st.e2e_bad_total != 0) post_fail(r, "frames of the stall's backlog judged bad");
          if (trips != (tripped == 1)) post_fail(r, "the nodes' watchdogs did not behave as set up");
          r.note = "missed deadlines " + std::to_string(st.missed_deadlines) +
                   " (not beyond the bound), backlog "
                   "dropped unjudged: " +
                   std::to_string(b.box.counters().rx_dropped) + ", bad: " + std::to_string(st.e2e_bad_total) +
                   "; nodes' watchdogs tripped: " + (trips ? "yes" : "no") +
                   (tripped == 1 ? ". The newest queued MASTER_STATE answers the last command before the stall "
                                   "with Enabled = 0: the box does not re-enable a node that went safe (the lunge)"
                                 : ". Nothing: the stall is within both bounds");
        });
    v.push_back(row);
  }
  // ---- the 32-bit Cycle wrap
  {
    Row row{"Cycle wraps at the acknowledgement",
            "BoxConfig::cycle_origin puts Cycle 0xFFFFFFFF -> 0 at the slave's acknowledgement of Enable; engage T, "
            "ACTIVE for 500 cycles, DISENGAGE",
            idle_event(Event::kDisengaged), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      // A dry run finds the cycle of the slave's acknowledgement (the bench is deterministic).
      std::uint32_t ack_cycle = 0;
      {
        Bench dry;
        dry.run(30);
        dry.request(RequestKind::kEngage, Mode::kT);
        dry.run(300);
        const CycleRecord* c =
            first_record(dry, 1, [](const CycleRecord& x) { return x.status.phase == EngagePhase::kRamp; });
        if (c == nullptr) {
          r.failure = "the dry run did not reach the ramp";
          return;
        }
        ack_cycle = c->status.cycle;
      }
      Setup s;
      s.box.cycle_origin = 0U - ack_cycle;  // cycle origin + ack_cycle = 2^32 = 0
      Bench b(s);
      b.run(30);
      r.where = std::string(state_name(b.status().state)) + ", Cycle " + hex(b.status().cycle);
      const std::uint32_t inj = next_cycle(b);
      if (!b.engage(Mode::kT)) {
        r.failure = std::string("engage failed across the wrap: ") + fault_name(b.status().fault);
        return;
      }
      b.run(500);
      b.request(RequestKind::kDisengage);
      b.run(50);
      judge_bus(r, ex, b, inj);
      const CycleRecord* zero = first_record(b, inj, [](const CycleRecord& c) { return c.status.cycle == 0U; });
      if (zero == nullptr || zero->status.phase != EngagePhase::kRamp)
        post_fail(r, "the wrap was not at the acknowledgement");
      r.latency = -1;  // nothing to detect: the row ends with the operator's DISENGAGE
      r.note = "Cycle " + hex(b.records.front().status.cycle) + " .. " + hex(b.status().cycle) +
               ": echo age, the acknowledgement and the watchdogs in serial-number arithmetic, no fault";
    };
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
