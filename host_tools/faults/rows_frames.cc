// The fault matrix's bus and frame rows: E2E (counters, CRC, length, bit flips),
// babbling and floods, bus health, unknown IDs and foreign senders, echo and bus binding.
#include "faults/rows.h"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "faults/matrix.h"
#include "tools/bus_load.h"

namespace cutbox::faults {
namespace {

int full_rate_frames_per_cycle(const Params& p, Msg m) {
  const busload::FdBitCount bits = busload::fd_frame_bits(proto::message(m).len);
  const double t_us = busload::frame_time_us(bits, p.bus.arb_bitrate_bps, p.bus.data_bitrate_bps);
  return static_cast<int>(static_cast<double>(p.loop.period_us) / t_us);
}

}  // namespace

std::vector<Row> frame_rows() {
  RowList v;
  const Bounds bound;
  // ---- E2E
  v.section(Section::kE2e);
  {
    Row row = active_row("master frozen counter",
                         "every MASTER_STATE carries the same alive counter, its payload still changing", Mode::kC,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadTwin), bound.e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) {
                               f.data[2] = 0x33;
                               reseal(f, Msg::kMasterState);
                             }
                             return true;
                           };
                         });
    row.note =
        "v2: a repeated counter with another payload is a twin (CONTROL_SPEC 7 \"Bus\"), bad, not stale: "
        "MASTER_E2E 0x0008 after e2e.bad_max frames (v1: MASTER_TIMEOUT 0x0001 after the timeout)";
    v.push_back(row);
  }
  v.push_back(active_row("master bad CRC", "CRC of every MASTER_STATE wrong", Mode::kT,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), bound.e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) f.data[0] ^= 0x5A;
                             return true;
                           };
                         }));
  v.push_back(active_row("slave counter jumps", "SLAVE_STATE counter advances by 5 per frame (CRC intact)", Mode::kU,
                         fault(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCounter), bound.e2e),
                         [](Bench& b) {
                           auto k = std::make_shared<std::uint8_t>(0);
                           b.to_box = [k](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) {
                               f.data[2] = static_cast<std::uint8_t>(f.data[2] + 5U * ++*k);
                               reseal(f, Msg::kSlaveState);
                             }
                             return true;
                           };
                         }));
  v.push_back(active_row("slave frames repeated", "every SLAVE_STATE sent twice (the copy is stale)", Mode::kU,
                         no_fault(State::kActive), [](Bench& b) {
                           b.to_box = [&b](CanFrame& f) {
                             if (f.id == proto::kIdSlaveState) b.port_s.peer_send(f);  // the copy first
                             return true;
                           };
                         }));
  v.push_back(active_row("master wrong length", "MASTER_STATE cut to 32 bytes (CRC over what is sent)", Mode::kT,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadLength), bound.e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) {
                               f.len = 32;
                               std::fill(f.data.begin() + 32, f.data.end(), std::uint8_t{0});
                             }
                             return true;
                           };
                         }));
  v.push_back(
      active_row("slave bit flips in flight", "one payload bit of every SLAVE_STATE flipped (bit k mod 384)", Mode::kC,
                 fault(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), bound.e2e), [](Bench& b) {
                   auto k = std::make_shared<unsigned>(0);
                   b.to_box = [k](CanFrame& f) {
                     if (f.id == proto::kIdSlaveState) {
                       const unsigned bit = 16U + (37U * ++*k) % (8U * f.len - 16U);
                       f.data[bit / 8U] = static_cast<std::uint8_t>(f.data[bit / 8U] ^ (1U << (bit % 8U)));
                     }
                     return true;
                   };
                 }));
  v.push_back(active_row(
      "sparse bit flips, both nodes", "every 25th state frame of each node has one bit flipped (4 %)", Mode::kT,
      no_fault(State::kActive),
      [](Bench& b) {
        auto k = std::make_shared<unsigned>(0);
        b.to_box = [k](CanFrame& f) {
          if ((++*k % 25U) == 0U) f.data[5] ^= 0x10;
          return true;
        };
      },
      2000));
  v.push_back(active_row(
      "MASTER_CMD corrupted in flight",
      "one bit of every MASTER_CMD flipped before the master: it discards them, free-runs echoing the last "
      "command it answered, and goes safe by its own watchdog",
      Mode::kT, fault(FaultCode::kMasterTimeout, sub::kTimeoutStaleEcho, bound.t_m + 1 + bound.echo_age),
      [](Bench& b) {
        b.to_node = [](CanFrame& f) {
          if (f.id == proto::kIdMasterCmd) f.data[9] ^= 0x01;
          return true;
        };
      },
      300, bound.node_wd,
      [node_wd = bound.node_wd](Result& r, const Bench& b, std::uint32_t inj) {
        // The master cannot hear the box: it must be safe once its own watchdog expired.
        for (const CycleRecord& c : b.records) {
          if (since(c.status.cycle, inj) >= node_wd && (c.master_applying || c.master_rendered != Vec4::Zero())) {
            r.safe_ok = false;
            r.failure = "the master still applies after its watchdog";
          }
        }
        r.note =
            "v2 closes the v1 finding (the box stayed ACTIVE, MasterAgeCycles growing): the master's "
            "free-running states echo an old cycle (BOX_STATUS MasterAgeCycles " +
            std::to_string(b.last_master_age_cycles) +
            " at the end), are not data and do not feed the watchdog: MASTER_TIMEOUT STALE_ECHO. The master, "
            "hearing nothing, is safe by its own 20 ms watchdog (checked from then on)";
      }));
  {
    // A babbler: every master frame restamped with one running counter (so each
    // is valid), plus copies of the newest one up to `per_cycle` frames a cycle.
    const auto babbler = [](int per_cycle) {
      return [per_cycle](Bench& b) {
        auto last = std::make_shared<CanFrame>();
        auto have = std::make_shared<bool>(false);
        auto ctr = std::make_shared<std::uint8_t>(0);
        b.to_box = [last, have, ctr](CanFrame& f) {
          if (f.id == proto::kIdMasterState) {
            f.data[2] = (*ctr)++;
            reseal(f, Msg::kMasterState);
            *last = f;
            *have = true;
          }
          return true;
        };
        b.extra = [last, have, ctr, per_cycle](std::vector<CanFrame>& out) {
          if (!*have) return;
          for (int i = 1; i < per_cycle; ++i) {  // the genuine frame is one of them
            CanFrame c = *last;
            c.data[2] = (*ctr)++;
            reseal(c, Msg::kMasterState);
            out.push_back(c);
          }
        };
      };
    };
    const int n = full_rate_frames_per_cycle(bound.p, Msg::kMasterState);
    const bool judged = static_cast<std::size_t>(n) <= kMaxFramesPerCycle;
    Row a = active_row("master babbling at full bus rate",
                       "the master repeats its newest state back to back on its own ID: " + std::to_string(n) +
                           " frames per cycle (48-byte FD frame at the default bit rates), counter advancing, CRC good",
                       Mode::kT, judged ? no_fault(State::kActive) : fault(FaultCode::kMasterE2e, 5, bound.e2e),
                       babbler(n));
    a.note = judged ? "every frame is valid and carries the newest state; the box judges up to 8 per node per cycle "
                      "and uses the newest; its own commands (ID 0x100) win arbitration over the babbler (0x110)"
                    : "";
    v.push_back(a);
    Row c = active_row("master flooding beyond 8 frames/cycle",
                       "24 valid master frames per cycle (more than the box judges per node per cycle)", Mode::kC,
                       fault(FaultCode::kMasterE2e, 5, 1), babbler(24));
    c.note = "frames beyond the 8 judged per cycle count as bad (E2E sub-code 5: babbling)";
    v.push_back(c);
    const int ns = full_rate_frames_per_cycle(bound.p, Msg::kSlaveState);
    Row d = active_row(
        "slave babbling, same frame",
        "the slave repeats each frame (same counter) back to back: " + std::to_string(ns) + " frames per cycle",
        Mode::kU, no_fault(State::kActive), [ns](Bench& b) {
          auto last = std::make_shared<CanFrame>();
          auto have = std::make_shared<bool>(false);
          b.to_box = [last, have](CanFrame& f) {
            if (f.id == proto::kIdSlaveState) {
              *last = f;
              *have = true;
            }
            return true;
          };
          b.extra = [last, have, ns](std::vector<CanFrame>& out) {
            if (!*have) return;
            for (int i = 1; i < ns; ++i) {
              CanFrame f = *last;
              f.iface = kBusSlave;
              out.push_back(f);
            }
          };
        });
    d.note = "the copies are stale (repeated counter): not new data, not bad, they do not feed the watchdog";
    v.push_back(d);
  }
  // ---- bus health
  v.section(Section::kBusHealth);
  v.push_back(active_row("slave bus off", "loopback port of the slave bus: bus-off", Mode::kT,
                         fault(FaultCode::kBusError, (1U << 8U) | sub::kBusOff, 0),
                         [](Bench& b) { b.port_s.set_bus_off(true); }));
  v.push_back(active_row("master bus error passive", "loopback port of the master bus: error passive", Mode::kU,
                         fault(FaultCode::kBusError, sub::kBusErrorPassive, 0),
                         [](Bench& b) { b.port_m.set_error_passive(true); }));
  v.push_back(active_row("slave controller problem", "loopback port of the slave bus: one controller problem", Mode::kC,
                         fault(FaultCode::kBusError, (1U << 8U) | sub::kBusControllerProblem, 0),
                         [](Bench& b) { b.port_s.inject_controller_problem(); }));
  v.push_back(active_row(
      "master bus tx failing", "loopback port of the master bus: BusHealth.tx_failed = 1 at every read", Mode::kT,
      fault(FaultCode::kBusError, sub::kBusTxOverflow, static_cast<int>(bound.p.bus.tx_fail_max_cycles) + 1),
      [](Bench& b) { b.port_m.set_reported_tx_failed(1); }));
  v.push_back(active_row(
      "master bus refuses every send",
      "loopback port refuses every send: no MASTER_CMD goes out; the master, hearing nothing, free-runs and goes safe "
      "by its own watchdog",
      Mode::kU, fault(FaultCode::kMasterTimeout, sub::kTimeoutStaleEcho, bound.t_m + 1 + bound.echo_age),
      [](Bench& b) { b.before_step = [&b]() { b.port_m.refuse_sends(1000); }; }, 300, bound.node_wd,
      [](Result& r, const Bench& b, std::uint32_t inj) {
        (void)inj;
        r.note =
            "v2: the master's free-running states echo the last command it got: STALE_ECHO after the "
            "master timeout, before BUS_ERROR (sends refused for bus.tx_fail_max_cycles = " +
            std::to_string(b.params().bus.tx_fail_max_cycles) + " cycles; v1's first cause)";
      }));
  // ---- unknown IDs
  v.section(Section::kUnknownIds);
  v.push_back(active_row("unknown IDs on the bus",
                         "20 frames per cycle of ID 0x7FF (unknown) and 0x150 (KEY_HELLO_MASTER: the key handshake "
                         "is not in this build) on each bus",
                         Mode::kU, no_fault(State::kActive), [](Bench& b) {
                           b.extra = [](std::vector<CanFrame>& out) {
                             for (int i = 0; i < 10; ++i) {
                               CanFrame f;
                               f.id = (i % 2 == 0) ? 0x7FFU : proto::kIdKeyHelloMaster;
                               f.len = 64;
                               f.data.fill(static_cast<std::uint8_t>(0xA5 + i));
                               out.push_back(f);
                               f.iface = kBusSlave;
                               out.push_back(f);
                             }
                           };
                         }));
  // ---- E2E and bus errors in IDLE
  v.section(Section::kIdleBus);
  {
    Row row{"master bad CRC in IDLE", "CRC of every MASTER_STATE wrong while the box is IDLE",
            fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadCrc), bound.e2e), nullptr,
            "the E2E bound is judged in every state but FAULT: a failing link latches even in IDLE"};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.to_box = [](CanFrame& f) {
        if (f.id == proto::kIdMasterState) f.data[0] ^= 0x5A;
        return true;
      };
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  {
    Outcome ex;
    ex.kind = Expect::kIdle;
    ex.event = Event::kRefusedBusError;
    ex.max_latency = 1;
    Row row{"slave bus off at engage", "slave bus bus-off (loopback port) in IDLE; engage T requested", ex, nullptr,
            "in IDLE a bus error is not latched: it refuses engage"};
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      b.port_s.set_bus_off(true);
      b.run(3);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
    };
    v.push_back(row);
  }
  // ---- an echo ahead of the box
  v.section(Section::kEchoAndBinding);
  v.push_back(active_row("master echoes a cycle not yet sent",
                         "every MASTER_STATE's EchoCycle 5 cycles ahead of the box (a forger guessing)", Mode::kT,
                         fault(FaultCode::kMasterE2e, static_cast<std::uint16_t>(E2eVerdict::kBadEcho), bound.e2e),
                         [](Bench& b) {
                           b.to_box = [](CanFrame& f) {
                             if (f.id == proto::kIdMasterState) {
                               edit_view(f, [](proto::StateView& s) { s.echo_cycle += 5U; });
                             }
                             return true;
                           };
                         }));
  // ---- bus binding
  for (int who = 0; who < 2; ++who) {
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    const FaultCode code = who == 0 ? FaultCode::kMasterE2e : FaultCode::kSlaveE2e;
    v.push_back(active_row(who == 0 ? "MASTER_STATE on the slave bus" : "SLAVE_STATE on the master bus",
                           std::string("every ") + (who == 0 ? "MASTER_STATE" : "SLAVE_STATE") +
                               " arrives on the other node's bus (a miswired or bridged interface)",
                           who == 0 ? Mode::kU : Mode::kC,
                           fault(code, static_cast<std::uint16_t>(E2eVerdict::kBadBus), bound.e2e),
                           [id, who](Bench& b) {
                             b.to_box = [&b, id, who](CanFrame& f) {
                               if (f.id != id) return true;
                               (who == 0 ? b.port_s : b.port_m).peer_send(f);
                               return false;
                             };
                           }));
  }
  // ---- other senders
  v.section(Section::kOtherSenders);
  v.push_back(active_row(
      "second sender, same counter",
      "after every SLAVE_STATE, a second frame with the same counter and y + 1 mm (CRC good)", Mode::kU,
      fault(FaultCode::kSlaveE2e, static_cast<std::uint16_t>(E2eVerdict::kBadTwin), bound.e2e), [](Bench& b) {
        auto last = std::make_shared<CanFrame>();
        auto have = std::make_shared<bool>(false);
        b.to_box = [last, have](CanFrame& f) {
          if (f.id == proto::kIdSlaveState) {
            *last = f;
            *have = true;
          }
          return true;
        };
        b.extra = [last, have](std::vector<CanFrame>& out) {
          if (!*have) return;
          *have = false;
          CanFrame twin = *last;
          edit_state(twin, [](DeviceState& s) { s.pose(1) += 0.001; });
          out.push_back(twin);
        };
      }));
  v.push_back(active_row("foreign sender in ACTIVE",
                         "one SLAVE_CMD (ID 0x101, only the box sends it) on the slave bus: another box or tool "
                         "commanding the robot",
                         Mode::kC, fault(FaultCode::kForeignSender, proto::kIdSlaveCmd, 0), [](Bench& b) {
                           auto done = std::make_shared<bool>(false);
                           b.extra = [done](std::vector<CanFrame>& out) {
                             if (*done) return;
                             *done = true;
                             proto::CommandView c;
                             c.enable = true;
                             c.box_state = State::kActive;
                             CanFrame f;
                             proto::encode_command(Msg::kSlaveCmd, c, 0x42, &f);
                             f.iface = kBusSlave;
                             out.push_back(f);
                           };
                         }));
  v.push_back(idle_row(
      "foreign sender at engage", "one KEY_SESSION (ID 0x158, only the box sends it) on the master bus; engage T",
      Setup{}, idle_event(Event::kRefusedForeignSender, 0),
      [](Bench& b) {
        CanFrame f;
        f.id = proto::kIdKeySession;
        f.len = 32;
        f.data.fill(0x5A);
        b.send_frame(f, kBusMaster);
        b.run(5);
      },
      0,
      [hold = bound.hold](Result& r, Bench& b, std::uint32_t) {
        b.run(hold);
        b.request(RequestKind::kEngage, Mode::kT);
        const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
        if (!engaged) post_fail(r, "engage still refused after block_hold_ms");
        r.note = "blocks engage for engage.block_hold_ms (" + std::to_string(hold) +
                 " cycles) after the last such frame; engage accepted after it: " + (engaged ? "yes" : "NO");
      }));
  {
    constexpr int kFlood = 200;
    Row row = active_row(
        "master bus flood",
        std::to_string(kFlood) +
            " frames per cycle of ID 0x050 (unknown, above every cutbox ID in priority) on the "
            "master bus; the master port read up to 128 frames a cycle, twice the box's "
            "per-bus budget",
        Mode::kC, fault_any_sub(FaultCode::kMasterTimeout, bound.t_m + 1 + bound.echo_age),
        [](Bench& b) {
          b.master_drain = Box::kMaxRxPerCycle - Box::kRxBudgetPerBus;
          b.extra = [](std::vector<CanFrame>& out) {
            for (int i = 0; i < kFlood; ++i) {
              CanFrame f;
              f.id = 0x050;
              f.len = 8;
              f.iface = kBusMaster;
              out.push_back(f);
            }
          };
        },
        300, 0,
        [](Result& r, Bench& b, std::uint32_t inj) {
          const CycleRecord* hit =
              first_record(b, inj, [](const CycleRecord& c) { return c.status.state == State::kFault; });
          const bool slave_ok = hit != nullptr && hit->status.slave_fresh && (hit->status.absent_mask & 2U) == 0;
          const BoxCounters& k = b.box.counters();
          if (!slave_ok || k.rx_dropped_bus[kBusSlave] != 0) post_fail(r, "the slave was starved");
          if (k.rx_dropped_bus[kBusMaster] == 0) post_fail(r, "the box's per-bus budget did not act");
          r.note = "each bus has its own budget: slave fresh at the fault: " + std::string(slave_ok ? "yes" : "NO") +
                   "; dropped by the box beyond its budget: master bus " +
                   std::to_string(k.rx_dropped_bus[kBusMaster]) + ", slave bus " +
                   std::to_string(k.rx_dropped_bus[kBusSlave]) +
                   "; the master's own frames wait behind the flood and age, so the diagnosis names the flooded "
                   "bus. v1 starved the slave reads (SLAVE_TIMEOUT). NOTE: rtos_shim/box_loop.cc still reads the "
                   "master port into the whole 192-frame buffer before the slave port: with 192 or more frames a "
                   "cycle on the master bus the slave is never read (SLAVE_TIMEOUT 0x0001 in 9 cycles when this "
                   "bench drains that way); box.h says the daemon reads at most kRxBudgetPerBus per port";
        });
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
