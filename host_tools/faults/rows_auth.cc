// The fault matrix's authentication rows (CONTROL_SPEC 7): keyless replay of
// recorded state frames, forged state frames and requests, a forged SLAVE_CMD at
// the node, a node rebooted while the box is in FAULT.
#include "faults/rows.h"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "faults/matrix.h"

namespace cutbox::faults {
namespace {

/// A keyless replayer (CONTROL_SPEC 7): it records the last 256
/// state frames of `id` as sniffed; once `on`, the real node's frames no
/// longer reach the box and the recordings are sent instead, one per period,
/// oldest first and in a loop, with their recorded payload (EchoCycle
/// included), the alive counter continued from the last real frame and the
/// CRC recomputed; the MAC is the recording's own (a keyless replayer cannot
/// compute another). Over 256 recordings the continued counter comes back to
/// each recording's own, so the replayed frames are bit-exact copies of
/// authentic ones and their MAC holds: replay, not forgery (forgery: the
/// "forged ..." rows). The box receives them now.
struct Replayer {
  static constexpr std::size_t kFrames = 256;
  std::uint32_t id = 0;
  std::vector<CanFrame> rec;
  std::size_t oldest = 0;
  std::size_t next = 0;
  std::uint8_t counter = 0;
  std::uint32_t sent = 0;
  bool on = false;
};

std::shared_ptr<Replayer> install_replayer(Bench& b, std::uint32_t id) {
  auto rp = std::make_shared<Replayer>();
  rp->id = id;
  b.to_box = [rp](CanFrame& f) {
    if (f.id != rp->id) return true;
    if (rp->on) return false;  // the real node stopped (or was unplugged)
    if (rp->rec.size() < Replayer::kFrames) {
      rp->rec.push_back(f);
    } else {
      rp->rec[rp->oldest] = f;
      rp->oldest = (rp->oldest + 1) % Replayer::kFrames;
    }
    rp->counter = f.data[2];
    return true;
  };
  b.extra = [rp, &b](std::vector<CanFrame>& out) {
    if (!rp->on || rp->rec.empty()) return;
    CanFrame f = rp->rec[(rp->oldest + rp->next) % rp->rec.size()];
    rp->next = (rp->next + 1) % rp->rec.size();
    f.data[2] = ++rp->counter;
    recrc(f, state_msg(f.id));  // keyless: the recording's MAC stays
    f.timestamp_us = b.now_us;
    ++rp->sent;
    out.push_back(f);
  };
  return rp;
}

/// A forger on a node's bus: before each real state frame it sends a copy
/// whose pose is moved by `delta`, with the real frame's counter and EchoCycle
/// and its MAC copied (it has no key to compute one), the CRC recomputed.
/// Before authentication such a frame made the real one stale (the same
/// counter) and was taken as the node's state.
struct Forger {
  std::uint32_t forged = 0;
};

std::shared_ptr<Forger> install_forger(Bench& b, std::uint32_t id, const Vec4& delta) {
  auto fg = std::make_shared<Forger>();
  b.to_box = [fg, id, delta, &b](CanFrame& f) {
    if (f.id != id) return true;
    const Msg m = state_msg(id);
    proto::StateView v;
    if (proto::decode_state(f, m, &v) != proto::Integrity::kOk) return true;
    v.state.pose += delta;
    CanFrame g;
    proto::encode_state(m, v, f.data[2], &g);
    std::memcpy(g.data.data() + auth::mac_offset(m), f.data.data() + auth::mac_offset(m), auth::kMacBytes);
    recrc(g, m);
    g.iface = f.iface;
    b.send_frame(g, f.iface);
    ++fg->forged;
    return true;
  };
  return fg;
}

/// An OPERATOR_CMD for this Session and the console's next Seq whose MAC is
/// not the console key's (zero: a sender without the key), CRC good.
CanFrame unsealed_request(Bench& b, RequestKind kind, Mode mode, proto::OperatorView* out) {
  *out = b.next_request(kind, mode);
  CanFrame f;
  proto::encode_operator(*out, 0x77, &f);
  return f;
}

std::uint32_t stale_of(const Bench& b, Msg m) { return b.box.counters().rx_stale[static_cast<std::size_t>(m)]; }
std::uint32_t auth_bad_of(const Bench& b, auth::Link l) {
  return b.box.counters().auth_bad[static_cast<std::size_t>(l)];
}

}  // namespace

std::vector<Row> auth_rows() {
  RowList v;
  const Bounds bound;
  // ---- keyless replay of recorded state frames
  v.section(Section::kReplay);
  for (int who = 0; who < 2; ++who) {
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    const char* msg = who == 0 ? "MASTER_STATE" : "SLAVE_STATE";
    Row row{std::string("replayed ") + msg + " at engage",
            std::string("256 ") + msg +
                " recorded in IDLE replayed with their EchoCycle, counters continued, "
                "after the real node stops; engage T requested",
            idle_event(who == 0 ? Event::kRefusedMasterAbsent : Event::kRefusedSlaveAbsent, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex, id](Result& r) {
      Bench b;
      auto rp = install_replayer(b, id);
      b.run(300);
      rp->on = true;
      b.run(20);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
      if (b.status().absent_mask == 0) post_fail(r, "the replay kept the node present");
      const std::size_t k = static_cast<std::size_t>(state_msg(id));
      r.note = std::to_string(rp->sent) + " replayed frames, every one authentic (its own MAC) and answering an " +
               "older command than the last valid state: stale (" + std::to_string(b.box.counters().rx_stale[k]) +
               " counted), no receiver state changes, the node absent (mask " + std::to_string(b.status().absent_mask) +
               "). Before issue 12 the replay kept the node present and only the engage guard's echo rule "
               "refused";
    };
    v.push_back(row);
  }
  for (int who = 0; who < 2; ++who) {
    const std::uint32_t id = who == 0 ? proto::kIdMasterState : proto::kIdSlaveState;
    const char* msg = who == 0 ? "MASTER_STATE" : "SLAVE_STATE";
    const FaultCode code = who == 0 ? FaultCode::kMasterTimeout : FaultCode::kSlaveTimeout;
    const int t = who == 0 ? bound.t_m : bound.t_s;
    Row row{std::string("replayed ") + msg + " after the node stops",
            std::string("the last 256 ") + msg +
                " (ENGAGE/ACTIVE) replayed with their EchoCycle, counters "
                "continued, from the cycle the real node's frames stop",
            fault(code, sub::kTimeoutSilent, t + 1), nullptr, ""};
    const Outcome ex = row.expect;
    const Mode mode = who == 0 ? Mode::kT : Mode::kC;
    row.run = [ex, id, mode, who](Result& r) {
      Bench b;
      auto rp = install_replayer(b, id);
      if (!to_active(b, mode, r, 200)) {
        return;
      }
      const std::uint32_t inj = next_cycle(b);
      rp->on = true;
      b.run(300);
      judge_bus(r, ex, b, inj);
      const std::size_t k = static_cast<std::size_t>(who == 0 ? Msg::kMasterState : Msg::kSlaveState);
      const std::uint32_t bad = b.box.counters().rx_bad[k];
      // The replay must not clear the fault either: RESET judges only fresh states.
      b.request(RequestKind::kReset);
      b.run(20);
      const Event reset = b.status().event;
      if (b.status().state != State::kFault || reset != Event::kResetRefusedCause) {
        post_fail(r, "a RESET on the replayed frames was not refused");
      }
      r.note = std::to_string(rp->sent) + " replayed frames: " + std::to_string(bad) +
               " bad, the rest stale: authentic but answering older commands than the last valid state, they change no "
               "receiver state (the timeout sees silence, sub-code SILENT); a RESET then: " +
               event_name(reset) +
               ". v1 stayed ACTIVE on them. Echo and Cycle order defeat replay of recorded frames, "
               "not forgery (the MAC does: the forged rows)";
    };
    v.push_back(row);
  }
  // ---- forged frames and requests
  v.section(Section::kAuth);
  const int over = static_cast<int>(bound.p.e2e.auth_bad_max) + 1;  // frames until *_AUTH
  for (int who = 0; who < 2; ++who) {
    const bool master = who == 0;
    const std::uint32_t id = master ? proto::kIdMasterState : proto::kIdSlaveState;
    const Msg m = state_msg(id);
    const auth::Link link = master ? auth::Link::kMaster : auth::Link::kSlave;
    const Vec4 delta = master ? Vec4(0.003, 0.0, 0.0, 0.0) : Vec4(0.0, 0.005, 0.0, 0.0);
    const std::string name = master ? "MASTER_STATE" : "SLAVE_STATE";
    Row row = active_row(
        std::string("forged ") + name + " before each real one",
        "before each real " + name + " a copy with the pose moved by " + (master ? "3 mm in x" : "5 mm in y") +
            ", the same counter and EchoCycle, the real MAC copied, the CRC recomputed (a sender without the key)",
        master ? Mode::kT : Mode::kU,
        fault(master ? FaultCode::kMasterAuth : FaultCode::kSlaveAuth, static_cast<std::uint16_t>(over), over),
        [id, delta](Bench& b) { (void)install_forger(b, id, delta); }, 300, 0,
        [m, link, name](Result& r, Bench& b, std::uint32_t) {
          r.note = std::to_string(auth_bad_of(b, link)) + " MAC failures counted, " + std::to_string(stale_of(b, m)) +
                   " " + name +
                   " stale: the real frames stayed data (v1: every real frame stale, the forged pose used; "
                   "the slave variant an indefinite 12.5 N push)";
          if (stale_of(b, m) != 0) post_fail(r, "a real frame was made stale by a forged one");
        });
    v.push_back(row);
  }
  v.push_back(idle_row(
      "forged MASTER_STATE at engage",
      "forged MASTER_STATE (pose + 3 mm, real MAC copied, CRC recomputed) before each real one in IDLE; engage T",
      Setup{}, idle_event(Event::kRefusedAuth, 0),
      [](Bench& b) {
        (void)install_forger(b, proto::kIdMasterState, Vec4(0.003, 0.0, 0.0, 0.0));
        b.run(5);
      },
      0,
      [](Result& r, Bench& b, std::uint32_t) {
        r.note =
            "engage blocked (REFUSED_AUTH) while more than e2e.auth_bad_max MAC failures are in the window and "
            "engage.block_hold_ms after; " +
            std::to_string(auth_bad_of(b, auth::Link::kMaster)) + " failures counted, absent mask " +
            std::to_string(b.status().absent_mask) + " (the real node stays present)";
        if (b.status().absent_mask != 0) post_fail(r, "the forger made the real node absent");
      }));
  {
    Row row{"forged engage with a wrong MAC",
            "an ENGAGE T for this Session and the console's next Seq, CRC good, MAC not the console key's, in IDLE",
            idle_event(Event::kRefusedAuth, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      const std::uint32_t inj = next_cycle(b);
      proto::OperatorView o;
      b.send_frame(unsealed_request(b, RequestKind::kEngage, Mode::kT, &o), b.box.console_iface());
      b.run(100);
      judge_bus(r, ex, b, inj);
      // Not consumed: the same request, sealed by the console, engages.
      const bool consumed = (b.status().console_seq_valid & 1U) != 0 && b.status().console_seq[0] == o.seq;
      b.send_request(o, b.box.console_iface());
      const bool engaged = b.run_until([&b] { return b.status().state == State::kActive; }, 1000);
      if (consumed) post_fail(r, "the forged request consumed its Seq");
      if (!engaged) post_fail(r, "the same request sealed did not engage");
      r.note = std::string(
                   "not consumed (the consumed Seq unchanged); the same request sealed by the console then "
                   "engages: ") +
               (engaged ? "yes" : "NO") + " (v1: the forged request engaged the box with nobody at the handle)";
    };
    v.push_back(row);
  }
  v.push_back(active_row(
      "DISENGAGE with a wrong MAC", "a DISENGAGE for this Session, CRC good, MAC not the console key's, in ACTIVE",
      Mode::kC, idle_event(Event::kDisengaged, 0),
      [](Bench& b) {
        proto::OperatorView o;
        b.send_frame(unsealed_request(b, RequestKind::kDisengage, Mode::kNone, &o), b.box.console_iface());
      },
      50, 0,
      [](Result& r, Bench& b, std::uint32_t) {
        const std::uint32_t bad = auth_bad_of(b, auth::Link::kConsole);
        r.note = "honoured (it can only make the box safer); the MAC failure counted (" + std::to_string(bad) +
                 "), the consumed Seq unchanged";
        if (bad == 0) post_fail(r, "the wrong MAC was not counted");
      }));
  {
    Row row{"forged 500 N SLAVE_CMD at the node",
            "every cycle in IDLE a SLAVE_CMD Enable = 1, fx = 500 N, the box's next Cycle and counter, CRC good, MAC "
            "zero, on the slave bus (the node and the box both receive it)",
            idle_event(Event::kRefusedForeignSender, 0), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      b.run(30);
      r.where = state_name(b.status().state);
      auto n = std::make_shared<int>(0);
      auto max_applied = std::make_shared<double>(0.0);
      auto ctr = std::make_shared<std::uint8_t>(0x90);
      b.before_step = [&b, n, max_applied, ctr] {
        proto::CommandView c;
        c.enable = true;
        c.box_state = State::kActive;
        c.cycle = b.box.core().next_cycle();
        c.wrench = Vec4(500.0, 0.0, 0.0, 0.0);
        CanFrame f;
        proto::encode_command(Msg::kSlaveCmd, c, (*ctr)++, &f);
        f.iface = kBusSlave;
        b.slave.on_frame(f, b.now_us);
        b.send_frame(f, kBusSlave);
        ++*n;
        *max_applied = std::max(*max_applied, b.slave.applied_wrench().head<3>().norm());
      };
      b.run(5);
      const std::uint32_t inj = next_cycle(b);
      b.request(RequestKind::kEngage, Mode::kT);
      b.run(100);
      judge_bus(r, ex, b, inj);
      const std::uint32_t refused = b.slave.counters().rx_bad_mac;
      if (*max_applied > 0.0) post_fail(r, "the node applied the forged command");
      if (refused == 0) post_fail(r, "the node did not count the forged commands");
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.1f", *max_applied);
      r.note = std::to_string(*n) + " forged commands: the node discarded " + std::to_string(refused) +
               " on their MAC (applied at most " + buf +
               " N, kept HOLD); the box sees a foreign sender (engage refused). v1: the reference slave applied "
               "500 N while the box commanded HOLD";
    };
    v.push_back(row);
  }
  {
    Row row{"node rebooted while the box is in FAULT",
            "MASTER_NODE_FAULT in ACTIVE; the fault cleared, the slave's controller reboots (its session gone, a "
            "fresh Nonce); the operator lets go; RESET",
            fault(FaultCode::kMasterNodeFault, 0x42, 1), nullptr, ""};
    const Outcome ex = row.expect;
    row.run = [ex](Result& r) {
      Bench b;
      if (!to_active(b, Mode::kT, r)) return;
      const std::uint32_t inj = next_cycle(b);
      b.master.set_node_fault(true, 0x42);
      b.run(20);
      judge_bus(r, ex, b, inj);
      b.master.set_node_fault(false, 0);
      const std::uint32_t keyed_before = b.box.counters().keyings[1];
      b.slave.reboot(b.now_us);
      const bool back = b.run_until([&b] { return b.slave.keyed() && b.status().slave_fresh; }, 500);
      b.master.scripted_operator().set_deadman_release(b.master.time_s());
      b.run(20);
      b.request(RequestKind::kReset);
      b.run(20);
      const Event reset = b.status().event;
      const std::uint32_t keyings = b.box.counters().keyings[1] - keyed_before;
      if (!back) post_fail(r, "the rebooted slave did not key again in FAULT");
      if (reset != Event::kResetAccepted || b.status().state != State::kIdle) {
        post_fail(r, std::string("RESET: ") + event_name(reset));
      }
      r.note = "the rebooted slave keyed again in FAULT (" + std::to_string(keyings) +
               " KEY_SESSION installing a key); RESET then: " + event_name(reset);
    };
    v.push_back(row);
  }
  return v.take();
}

}  // namespace cutbox::faults
