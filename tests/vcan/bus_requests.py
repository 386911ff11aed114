#!/usr/bin/python3
"""Requests and a second sender on the bus, v2 (issue 10, CONTROL_SPEC 7). Runs
INSIDE the vcan harness, called by tests/vcan/bus_requests_test.sh while the box
and both simulators run (the route's profile):

    bus_requests.py session BIN_DIR RUN_DIR --period-us N --block-hold-ms N
    bus_requests.py restart BIN_DIR RUN_DIR --period-us N    (after the box was restarted)

session:
  a. OPERATOR_CMD ENGAGE with this boot's Session and a new Seq, sent on the slave
     bus (vcan1; bus.console_bus is 0, the master bus): not taken, the box stays
     IDLE, RxWrongBus (page 0) +3, the console's Seq (page 1) unchanged; the same
     three frames on the master bus then engage (the frames were good);
  d. cutbox-console engages (its three OPERATOR_CMD frames captured), then a
     DISENGAGE that reuses the engage's Seq while ACTIVE: honoured (IDLE, event
     DISENGAGED) and the console's Seq on page 1 unchanged;
  c1. the captured engage frames replayed in the same session (same Seq): not a
     new request (IDLE, event still DISENGAGED, Seq unchanged);
  e. a MASTER_CMD (ID 0x100) sent with cansend: in IDLE the box reports the
     foreign sender (ForeignId 0x100) and refuses an engage
     (REFUSED_FOREIGN_SENDER) for block_hold_ms, then takes one; while ACTIVE:
     FAULT(FOREIGN_SENDER, sub-code 0x100); reset after the hold.
restart (a new boot, a new Session):
  c2. the captured engage frames replayed: refused (REFUSED_SESSION, not
     consumed), the box stays IDLE.
Every reaction is read from BOX_STATUS on vcan0 (python-can) and counted in box
cycles; the cycle figures are printed as "measure:" lines. Exit 1 when a check
failed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import v2frames as v2

R = v2.Report("bus_requests")
CODEC = v2.Codec()
ID_OP = CODEC.can_id("OPERATOR_CMD")
ID_MASTER_CMD = CODEC.can_id("MASTER_CMD")
EV = lambda name: CODEC.value_of("BOX_STATUS", "Event", name)  # noqa: E731
FAULT = lambda name: CODEC.value_of("BOX_STATUS", "FaultCode", name)  # noqa: E731
ST = {n: v for v, n in v2.STATES.items()}

ev_name = CODEC.event_name
fault_name = CODEC.fault_name
cyc = v2.serial_diff  # a - b in box cycles, across the wrap
page0s = v2.page0s
page1s = v2.page1s


class Box:
    def __init__(self, a):
        self.a = a
        self.state_file = os.path.join(a.run_dir, "console.state")
        self.watch = v2.StatusWatch(v2.open_bus("vcan0", [CODEC.can_id("BOX_STATUS")]), CODEC)
        self.tx = {i: v2.open_bus(i, [0x7FE]) for i in ("vcan0", "vcan1")}

    def console(self, *args, timeout=60.0):
        return v2.console(self.a.bin_dir, self.state_file, *args, timeout=timeout)

    def now(self):
        """The newest status frame (what is queued is dropped first)."""
        self.watch.drain()
        return self.watch.read(timeout=10.0)

    def page(self, n: int, after: int = 1):
        """The `after`-th status frame of page n from now (2: surely computed after what was sent just before)."""
        self.watch.drain()
        v = None
        for _ in range(after):
            v = self.watch.wait(lambda f: f["Page"] == n, 300)
        return v

    def collect(self, cycles: int, until=None):
        """Status frames over `cycles` box cycles (or until until(frame)): the list."""
        out, first = [], None
        while True:
            v = self.watch.read(timeout=10.0)
            if v is None:
                return out
            out.append(v)
            first = int(v["Cycle"]) if first is None else first
            if (until is not None and until(v)) or cyc(v["Cycle"], first) >= cycles:
                return out

    def send(self, iface: str, can_id: int, data: bytes):
        v2.send(self.tx[iface], can_id, data)


def reset_until_idle(box: Box) -> bool:
    for _ in range(12):
        rc, doc, _err = box.console("reset", "--wait-state", "IDLE", "--timeout", "5")
        if rc == 0 and doc and doc["state"] == "IDLE":
            return True
        time.sleep(0.3)
    return False


# ----------------------------------------------------------------- a

def wrong_bus(box: Box):
    p1 = box.page(1)
    p0 = box.watch.page0 or box.page(0)
    if not R.check(p1 is not None and p0 is not None, "a: BOX_STATUS pages 0 and 1 on vcan0"):
        return
    session = v2.session_of(p1)
    valid0 = int(p1["SeqValid"]) & 1
    seq = (int(p1["Seq0"]) + 1) & 0xFFFF if valid0 else 1000
    wrong0 = int(p0["RxWrongBus"])
    frames = [CODEC.operator("ENGAGE", "T", console=0, seq=seq, session=session, counter=0xC0 + k) for k in range(3)]
    for f in frames:
        box.send("vcan1", ID_OP, f)
    seen = box.collect(60)
    p0s, p1s = page0s(seen), page1s(seen)
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in p0s})
    R.check(len(p0s) > 40 and states == ["IDLE"],
            f"a: OPERATOR_CMD ENGAGE (Session of this boot, Seq {seq}) on the slave bus: the box stays IDLE over "
            f"{cyc(seen[-1]['Cycle'], seen[0]['Cycle']) if seen else 0} cycles (states {states})")
    d_wrong = int(p0s[-1]["RxWrongBus"]) - wrong0 if p0s else -1
    R.check(d_wrong == 3, f"a: RxWrongBus on page 0 +{d_wrong} (want +3: the three frames, counted on the wrong bus)")
    R.check(bool(p1s) and (int(p1s[-1]["SeqValid"]) & 1) == valid0 and int(p1s[-1]["Seq0"]) == int(p1["Seq0"]),
            f"a: the console's Seq on page 1 unchanged (Seq0 {int(p1['Seq0'])}, valid {valid0}): nothing consumed")
    # The positive control: the very same frames on the console bus engage.
    c0 = int(box.now()["Cycle"])
    for f in frames:
        box.send("vcan0", ID_OP, f)
    seen = box.collect(150, until=lambda f: f["Page"] == 0 and int(f["State"]) in (ST["ENGAGE"], ST["ACTIVE"]))
    ok = bool(seen) and seen[-1]["Page"] == 0 and int(seen[-1]["State"]) in (ST["ENGAGE"], ST["ACTIVE"])
    R.check(ok, "a: the same three frames on the master bus (the console bus) are taken: "
            f"{v2.STATES.get(int(seen[-1]['State']), '?') if seen else 'no status'} after "
            f"{cyc(seen[-1]['Cycle'], c0) if seen else '?'} cycles")
    if ok:
        R.measure(f"a: positive control: ENGAGE {cyc(seen[-1]['Cycle'], c0)} cycles after the frames on the console bus")
    rc, doc, err = box.console("disengage", "--wait-state", "IDLE", "--timeout", "30")
    R.check(rc == 0, f"a: disengaged again ({doc['state'] if doc else err})")


# ----------------------------------------------------------------- d, c1

def reused_seq(box: Box) -> dict:
    cap = v2.open_bus("vcan0", [ID_OP])
    rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
    captured = []
    while True:
        m = cap.recv(timeout=0.2)
        if m is None:
            break
        captured.append(bytes(m.data))
    cap.shutdown()
    if not R.check(rc == 0 and doc is not None and doc["state"] == "ACTIVE",
                   f"d: cutbox-console engage T: ACTIVE ({doc['state'] if doc else err})"):
        return {}
    seq, session = int(doc["seq_sent"]), int(doc["session"], 16)
    R.check(len(captured) == 3 and all(CODEC.decode("OPERATOR_CMD", f)["Seq"] == seq for f in captured),
            f"d: the console's engage captured on vcan0: {len(captured)} OPERATOR_CMD frames with Seq {seq}")
    # DISENGAGE reusing the engage's Seq (already consumed): honoured, the Seq does not move.
    c0 = int(box.now()["Cycle"])
    for k in range(3):
        box.send("vcan0", ID_OP, CODEC.operator("DISENGAGE", console=0, seq=seq, session=session, counter=0xD0 + k))
    seen = box.collect(60, until=lambda f: f["Page"] == 0 and int(f["State"]) == ST["IDLE"])
    last = seen[-1] if seen else None
    ok = last is not None and last["Page"] == 0 and int(last["State"]) == ST["IDLE"]
    R.check(ok and int(last["Event"]) == EV("DISENGAGED") and int(last["FaultCode"]) == 0,
            f"d: DISENGAGE with the reused Seq {seq} while ACTIVE: honoured, state "
            f"{v2.STATES.get(int(last['State']), '?') if last else '?'}, event {ev_name(last['Event']) if ok else '?'}")
    if ok:
        R.measure(f"d: IDLE {cyc(last['Cycle'], c0)} cycles after the reused-Seq DISENGAGE was sent")
    p1 = box.page(1, after=2)
    R.check(p1 is not None and int(p1["Seq0"]) == seq and int(p1["SeqValid"]) & 1,
            f"d: the console's Seq on page 1 unchanged: {int(p1['Seq0']) if p1 else '?'} (the engage's {seq})")
    # c1: the captured engage replayed in the same session: the same Seq, not a new request.
    c0 = int(box.now()["Cycle"])
    for f in captured:
        box.send("vcan0", ID_OP, f)
    seen = box.collect(60)
    p0s = page0s(seen)
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in p0s})
    events = sorted({ev_name(f["Event"]) for f in p0s})
    R.check(len(p0s) > 40 and states == ["IDLE"] and events == ["DISENGAGED"],
            f"c: the engage replayed within the session (Seq {seq} again): not a new request over "
            f"{cyc(seen[-1]['Cycle'], c0) if seen else 0} cycles (states {states}, events {events})")
    p1 = box.page(1)
    R.check(p1 is not None and int(p1["Seq0"]) == seq, f"c: Seq on page 1 still {int(p1['Seq0']) if p1 else '?'}")
    return {"frames": [f.hex() for f in captured], "seq": seq, "session": session}


# ----------------------------------------------------------------- e

MARK = 0xF0F0F0F0  # MacLo of the injected MASTER_CMD: the box sends MAC 0 (no authentication yet)


def cansend_master_cmd(cycle: int) -> int:
    """Sends one MASTER_CMD with cansend (the box's current Cycle, so the master
    node takes it for a stale command) and returns the box cycle that read it:
    the Cycle of the first MASTER_CMD the box sent after it, in the order one
    socket on vcan0 received them (bus order)."""
    probe = v2.open_bus("vcan0", [ID_MASTER_CMD])
    while probe.recv(timeout=0.0) is not None:
        pass
    data = CODEC.encode("MASTER_CMD", {"Cycle": cycle & 0xFFFFFFFF, "BoxState": ST["IDLE"], "MacLo": MARK},
                        counter=0x5A)
    subprocess.run(["cansend", "vcan0", f"{ID_MASTER_CMD:03X}##1{data.hex().upper()}"], check=True)
    seen_ours, k = False, None
    end = time.monotonic() + 10
    while k is None and time.monotonic() < end:
        m = probe.recv(timeout=1.0)
        if m is None:
            continue
        v = CODEC.decode("MASTER_CMD", bytes(m.data))
        if int(v["MacLo"]) == MARK:
            seen_ours = True
        elif seen_ours:
            k = int(v["Cycle"])
    probe.shutdown()
    return k


def foreign_sender(box: Box):
    a = box.a
    hold = round(a.block_hold_ms * 1000 / a.period_us)
    # In IDLE: blocks engage for block_hold_ms.
    v = box.now()
    k = cansend_master_cmd(int(v["Cycle"]))
    if not R.check(k is not None, "e: the injected MASTER_CMD and the box's next one seen on vcan0"):
        return
    seen = box.collect(30, until=lambda f: f["Page"] == 0 and int(f["BlockedBy"]) == EV("REFUSED_FOREIGN_SENDER"))
    first = seen[-1] if seen and seen[-1]["Page"] == 0 else None
    if not R.check(first is not None and int(first["BlockedBy"]) == EV("REFUSED_FOREIGN_SENDER")
                   and int(first["ForeignSender"]) == 1 and int(first["ForeignId"]) == ID_MASTER_CMD
                   and int(first["State"]) == ST["IDLE"],
                   f"e: a MASTER_CMD from cansend in IDLE: BlockedBy REFUSED_FOREIGN_SENDER, ForeignSender, ForeignId "
                   f"0x{int(first['ForeignId']) if first else 0:03X}, IDLE, from cycle "
                   f"{int(first['Cycle']) if first else '?'} (the frame read in cycle {k})"):
        return
    c_block, missed0 = int(first["Cycle"]), int(first["MissedDeadlines"])
    R.check(0 <= cyc(c_block, k) <= 1, f"e: blocked from cycle {c_block}, the frame read in cycle {k}")
    eng = subprocess.Popen([f"{a.bin_dir}/cutbox-console", "--if", "vcan0", "--state-file", box.state_file, "engage",
                            "--mode", "T", "--json", "--timeout", "20"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    rest = box.collect(hold + 100, until=lambda f: f["Page"] == 0 and int(f["BlockedBy"]) != EV("REFUSED_FOREIGN_SENDER"))
    out, err = eng.communicate(timeout=60)
    try:
        doc = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        doc = None
    R.check(doc is not None and doc["event"] == "REFUSED_FOREIGN_SENDER" and doc["state"] == "IDLE",
            f"e: engage within block_hold_ms of the foreign frame: {doc['event'] if doc else err} (want "
            f"REFUSED_FOREIGN_SENDER), state {doc['state'] if doc else '?'}")
    end = rest[-1] if rest and rest[-1]["Page"] == 0 else None
    if R.check(end is not None and int(end["BlockedBy"]) != EV("REFUSED_FOREIGN_SENDER"),
               "e: the block ends"):
        n, missed = cyc(end["Cycle"], c_block), int(end["MissedDeadlines"]) - missed0
        R.check(n <= hold + 2 and n + missed >= hold - 1,
                f"e: engage blocked for {n} cycles (+{missed} missed deadlines) after the foreign frame: "
                f"block_hold_ms {a.block_hold_ms} = {hold} cycles (within [hold, hold + 2])")
        R.measure(f"e: IDLE: blocked by the foreign sender for {n} cycles (+{missed} missed), block_hold_ms = {hold} "
                  "cycles")
    rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
    if not R.check(rc == 0, f"e: engage accepted after the hold: {doc['state'] if doc else err}"):
        return
    # While ACTIVE: FAULT(FOREIGN_SENDER, sub-code = the ID).
    time.sleep(0.5)
    v = box.now()
    k = cansend_master_cmd(int(v["Cycle"]))
    seen = box.collect(60, until=lambda f: f["Page"] == 0 and int(f["State"]) == ST["FAULT"])
    last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
    ok = last is not None and int(last["State"]) == ST["FAULT"]
    R.check(ok and int(last["FaultCode"]) == FAULT("FOREIGN_SENDER") and int(last["FaultSub"]) == ID_MASTER_CMD,
            f"e: a MASTER_CMD from cansend while ACTIVE: FAULT {fault_name(last['FaultCode']) if ok else '?'} "
            f"sub-code 0x{int(last['FaultSub']) if ok else 0:03X} (want FOREIGN_SENDER, 0x100)")
    if ok and R.check(k is not None, "e: the injected MASTER_CMD and the box's next one seen on vcan0"):
        lat = cyc(last["FaultCycle"], k)
        R.check(0 <= lat <= 1, f"e: FaultCycle {int(last['FaultCycle'])}, the frame read in cycle {k} (the first "
                f"MASTER_CMD the box sent after it): {lat} cycles, judged in the cycle that read it")
        R.measure(f"e: ACTIVE: FAULT(FOREIGN_SENDER, 0x100) in cycle {int(last['FaultCycle'])}, {lat} cycles after "
                  "the cycle that read the frame")
    R.check(reset_until_idle(box), "e: reset to IDLE after the hold")


# ----------------------------------------------------------------- c2

def after_restart(box: Box):
    saved = json.load(open(os.path.join(box.a.run_dir, "engage_frames.json"), encoding="utf-8"))
    p1 = box.page(1)
    if not R.check(p1 is not None, "c: BOX_STATUS page 1 after the restart"):
        return
    session = v2.session_of(p1)
    R.check(session != saved["session"] and session != 0,
            f"c: the restarted box has a new Session ({session:#018x}, was {saved['session']:#018x})")
    R.check(int(p1["SeqValid"]) & 1 == 0, "c: no Seq consumed from console 0 in the new boot")
    c0 = int(box.now()["Cycle"])
    for f in saved["frames"]:
        box.send("vcan0", ID_OP, bytes.fromhex(f))
    seen = box.collect(60, until=lambda f: f["Page"] == 0 and int(f["Event"]) == EV("REFUSED_SESSION"))
    last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
    ok = last is not None and int(last["Event"]) == EV("REFUSED_SESSION")
    R.check(ok and int(last["State"]) == ST["IDLE"],
            f"c: the engage recorded before the restart, replayed: event {ev_name(last['Event']) if last else '?'} "
            f"(want REFUSED_SESSION), state {v2.STATES.get(int(last['State']), '?') if last else '?'}")
    if ok:
        R.measure(f"c: REFUSED_SESSION {cyc(last['Cycle'], c0)} cycles after the replay was sent")
    seen = box.collect(60)
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in page0s(seen)})
    R.check(states == ["IDLE"], f"c: the box stays IDLE after the replay (states {states} over 60 cycles)")
    p1 = box.page(1, after=2)
    R.check(p1 is not None and int(p1["SeqValid"]) & 1 == 0, "c: the replayed request was not consumed "
            f"(SeqValid {int(p1['SeqValid']) if p1 else '?'})")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("phase", choices=("session", "restart"))
    ap.add_argument("bin_dir")
    ap.add_argument("run_dir")
    ap.add_argument("--period-us", type=int, required=True)
    ap.add_argument("--block-hold-ms", type=int, default=1000)
    a = ap.parse_args()
    box = Box(a)
    t0 = time.monotonic()
    if a.phase == "session":
        wrong_bus(box)
        saved = reused_seq(box)
        with open(os.path.join(a.run_dir, "engage_frames.json"), "w", encoding="utf-8") as f:
            json.dump(saved, f)
        foreign_sender(box)
    else:
        after_restart(box)
    R.log(f"phase {a.phase}: {time.monotonic() - t0:.1f} s")
    return R.done()


if __name__ == "__main__":
    sys.exit(main())
