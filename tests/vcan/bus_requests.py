#!/usr/bin/python3
"""Requests and a second sender on the bus, v2 (CONTROL_SPEC 7). Runs
INSIDE the vcan harness, called by tests/vcan/bus_requests_test.sh while the box
and both simulators run (the route's profile):

    bus_requests.py session BIN_DIR RUN_DIR --period-us N --block-hold-ms N
    bus_requests.py auth    BIN_DIR RUN_DIR --period-us N --block-hold-ms N --auth-window N
    bus_requests.py restart BIN_DIR RUN_DIR --period-us N    (after the box was restarted)

Requests a test makes as a console are sealed under the console key of this
boot's Session (the public TEST keys: v2frames.request); the ones it forges on
purpose are not (MAC 0) or are sealed under a wrong key.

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
auth (the attacks on the daemon; the same boot):
  h1. a forged ENGAGE (this boot's Session, a new Seq, MAC 0; then sealed under
      a wrong console key): REFUSED_AUTH, IDLE, the Seq not consumed,
      AuthBadConsole (page 1) +6; the same Seq sealed properly then engages;
  h2. a DISENGAGE with a wrong MAC while ACTIVE: honoured (IDLE, DISENGAGED),
      AuthBadConsole +3, the Seq unchanged;
  h3. a forged MASTER_STATE sent on every MASTER_CMD the box sends (python-can,
      racing the real master: the box's Cycle as EchoCycle, the real master's
      last counter + 1, a valid CRC, sealed under a wrong key): in IDLE the real
      frames stay fresh (MasterEchoFresh, no ABSENT, E2eBadTotal +0) while
      AuthBadMaster counts the forgeries, and an engage is REFUSED_AUTH; once
      it stops the block ends and the box engages; started again while ACTIVE:
      FAULT(MASTER_AUTH) a few cycles after the command answered by the
      forgery that crossed auth_bad_max (its FaultSub-th), when the forger sent
      it within half a period (else the latency is reported as not measured);
      then RESET to IDLE.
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
import threading
import time

import v2frames as v2

# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))),
                                "host_tools", "support"))
import cutbox_version  # noqa: E402

R = v2.Report("bus_requests")
CODEC = v2.Codec()
ID_OP = CODEC.can_id("OPERATOR_CMD")
ID_MASTER_CMD = CODEC.can_id("MASTER_CMD")
ID_MASTER_STATE = CODEC.can_id("MASTER_STATE")
# Keys an attacker might hold: anything but the link's (here: the TEST keys with every byte changed).
WRONG = {n: bytes(b ^ 0xA5 for b in k) for n, k in v2.TEST_KEYS.items()}
EV = lambda name: CODEC.value_of("BOX_STATUS", "Event", name)  # noqa: E731
REQ = lambda name: CODEC.value_of("OPERATOR_CMD", "Request", name)  # noqa: E731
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
    frames = [CODEC.request("ENGAGE", session, "T", console=0, seq=seq, counter=0xC0 + k) for k in range(3)]
    for f in frames:
        box.send("vcan1", ID_OP, f)
    seen = box.collect(60)
    p0s, p1s = page0s(seen), page1s(seen)
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in p0s})
    R.check(len(p0s) > 40 and states == ["IDLE"],
            f"a: OPERATOR_CMD ENGAGE (Session of this boot, Seq {seq}) on the slave bus: the box stays IDLE over "
            f"{cyc(seen[-1]['Cycle'], seen[0]['Cycle']) if seen else 0} cycles (states {states})")
    # The count is read on page 0 once the box has read the frames: on a loaded
    # machine that may be after the 60 cycles above (seen in a CI run: +0 over
    # them), so up to 250 cycles more are read until it moves.
    more = [] if p0s and int(p0s[-1]["RxWrongBus"]) - wrong0 >= 3 else box.collect(
        250, until=lambda f: f["Page"] == 0 and int(f["RxWrongBus"]) - wrong0 >= 3)
    p0s += page0s(more)
    d_wrong = int(p0s[-1]["RxWrongBus"]) - wrong0 if p0s else -1
    R.check(d_wrong == 3, f"a: RxWrongBus on page 0 +{d_wrong} (want +3: the three frames, counted on the wrong bus; "
            f"page 0 from cycle {int(p0['Cycle'])} to {int(p0s[-1]['Cycle']) if p0s else '?'}, "
            f"{len(p0s)} read after the frames)")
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
    # Only the engage's frames: on a loaded machine the guest's network stack can
    # hand this socket, bound after the last step returned, a late copy of that
    # step's DISENGAGE (seen in a CI run: 4 frames).
    # The same frame delivered twice to this socket (seen in a CI rehearsal: 5
    # ENGAGE frames for the console's 3) is one frame: the copies differ in
    # their E2E counter, so the distinct ones are the console's.
    engage = REQ("ENGAGE")
    decoded = [(f, CODEC.decode("OPERATOR_CMD", f)) for f in dict.fromkeys(captured)]
    n_copies = len(captured)
    captured = [f for f, d in decoded if int(d["Request"]) == engage]
    seqs = [int(d["Seq"]) for _, d in decoded if int(d["Request"]) == engage]
    others = [(int(d["Request"]), int(d["Seq"])) for _, d in decoded if int(d["Request"]) != engage]
    R.check(len(captured) == 3 and all(s == seq for s in seqs),
            f"d: the console's engage captured on vcan0: {len(captured)} distinct OPERATOR_CMD ENGAGE frames with Seq "
            f"{seq} ({n_copies} frames read; other requests (Request, Seq): {others})")
    # DISENGAGE reusing the engage's Seq (already consumed): honoured, the Seq does not move.
    c0 = int(box.now()["Cycle"])
    for k in range(3):
        box.send("vcan0", ID_OP, CODEC.request("DISENGAGE", session, console=0, seq=seq, counter=0xD0 + k))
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

MARK = 0xF0F0F0F0  # MacLo of the injected MASTER_CMD (the box's own carry a real MAC: 2^-32 to collide)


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
    # Up to 30 cycles after the one that read the frame (k), however many older
    # status frames are still queued for this socket (a loaded host reads late).
    seen = box.collect(1 << 30, until=lambda f: cyc(f["Cycle"], k) >= 30 or (
        f["Page"] == 0 and int(f["BlockedBy"]) == EV("REFUSED_FOREIGN_SENDER")))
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
    # The engage comes from this process, sealed under the console key with the
    # console's next Seq, the moment the block is seen: a cutbox-console started
    # now took longer than the 1 s hold to reach the bus in a loaded guest (a CI
    # rehearsal: ENGAGE_ACCEPTED after the block had ended).
    p1 = box.watch.page1
    if not R.check(p1 is not None, "e: a BOX_STATUS page 1 seen (the Session and the console's Seq)"):
        return
    session = v2.session_of(p1)
    seq = (int(p1["Seq0"]) + 1) & 0xFFFF if int(p1["SeqValid"]) & 1 else 1000
    for j in range(3):
        box.send("vcan0", ID_OP, CODEC.request("ENGAGE", session, "T", console=0, seq=seq, counter=0xB0 + j))
    rest = box.collect(hold + 100, until=lambda f: f["Page"] == 0 and int(f["BlockedBy"]) != EV("REFUSED_FOREIGN_SENDER"))
    answers = (EV("REFUSED_FOREIGN_SENDER"), EV("ENGAGE_ACCEPTED"))
    reply = next((f for f in page0s(rest) if int(f["Event"]) in answers), None)
    R.check(reply is not None and int(reply["Event"]) == EV("REFUSED_FOREIGN_SENDER") and int(reply["State"]) == ST["IDLE"],
            f"e: engage within block_hold_ms of the foreign frame: {ev_name(reply['Event']) if reply else 'no answer'} "
            f"(want REFUSED_FOREIGN_SENDER), state {v2.STATES.get(int(reply['State']), '?') if reply else '?'}"
            + (f", {cyc(reply['Cycle'], c_block)} cycles into the block" if reply else ""))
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


# ----------------------------------------------------------------- h (authentication)

def forged_engage(box: Box) -> bool:
    """h1: a forged ENGAGE (MAC 0, then a wrong console key) and the positive control. True when ACTIVE after it."""
    p1 = box.page(1)
    if not R.check(p1 is not None, "h1: BOX_STATUS page 1"):
        return False
    session = v2.session_of(p1)
    valid0 = int(p1["SeqValid"]) & 1
    seq = (int(p1["Seq0"]) + 1) & 0xFFFF if valid0 else 2000
    bad0 = int(p1["AuthBadConsole"])
    c0 = int(box.now()["Cycle"])
    unsealed = [CODEC.operator("ENGAGE", "T", console=0, seq=seq, session=session, counter=0xE0 + k) for k in range(3)]
    wrong_key = [CODEC.operator("ENGAGE", "T", console=0, seq=seq, session=session, counter=0xE3 + k,
                                key=v2.console_key(session, WRONG["console"])) for k in range(3)]
    # Two groups of three, a few cycles apart (the box takes at most kMaxRequestsPerCycle requests a cycle).
    for f in unsealed:
        box.send("vcan0", ID_OP, f)
    box.collect(3)
    for f in wrong_key:
        box.send("vcan0", ID_OP, f)
    seen = box.collect(60, until=lambda f: f["Page"] == 0 and int(f["Event"]) == EV("REFUSED_AUTH"))
    last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
    ok = last is not None and int(last["Event"]) == EV("REFUSED_AUTH")
    R.check(ok and int(last["State"]) == ST["IDLE"],
            f"h1: a forged ENGAGE (this boot's Session, Seq {seq}, MAC 0 x3, a wrong console key x3): event "
            f"{ev_name(last['Event']) if last else '?'} (want REFUSED_AUTH), state "
            f"{v2.STATES.get(int(last['State']), '?') if last else '?'}")
    if ok:
        R.measure(f"h1: forged ENGAGE: REFUSED_AUTH {cyc(last['Cycle'], c0)} cycles after the frames were sent")
    seen = box.collect(40)
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in page0s(seen)})
    R.check(states == ["IDLE"], f"h1: ... and the box stays IDLE (states {states} over 40 cycles)")
    p1 = box.page(1, after=2)
    d_bad = int(p1["AuthBadConsole"]) - bad0 if p1 else -1
    R.check(p1 is not None and (int(p1["SeqValid"]) & 1) == valid0 and (not valid0 or int(p1["Seq0"]) == (seq - 1) & 0xFFFF),
            f"h1: the forged Seq {seq} was not consumed (page 1 Seq0 {int(p1['Seq0']) if p1 else '?'}, valid "
            f"{int(p1['SeqValid']) & 1 if p1 else '?'})")
    R.check(d_bad == 6, f"h1: AuthBadConsole on page 1 +{d_bad} (want +6: every forged frame counted)")
    # The positive control: the same Seq, sealed under the console key: engages.
    c0 = int(box.now()["Cycle"])
    for k in range(3):
        box.send("vcan0", ID_OP, CODEC.request("ENGAGE", session, "T", console=0, seq=seq, counter=0xE6 + k))
    seen = box.collect(400, until=lambda f: f["Page"] == 0 and int(f["State"]) == ST["ACTIVE"])
    ok = bool(seen) and seen[-1]["Page"] == 0 and int(seen[-1]["State"]) == ST["ACTIVE"]
    R.check(ok, f"h1: the same Seq {seq} sealed under the console key engages: "
            f"{v2.STATES.get(int(seen[-1]['State']), '?') if seen else 'no status'}")
    if ok:
        R.measure(f"h1: positive control: ACTIVE {cyc(seen[-1]['Cycle'], c0)} cycles after the sealed ENGAGE")
    return ok


def forged_disengage(box: Box):
    """h2: while ACTIVE, a DISENGAGE with a wrong MAC (MAC 0) and a new Seq: honoured, not consumed."""
    p1 = box.page(1, after=2)
    if not R.check(p1 is not None and int(box.now()["State"]) == ST["ACTIVE"], "h2: ACTIVE, page 1 read"):
        return
    session, seq0, bad0 = v2.session_of(p1), int(p1["Seq0"]), int(p1["AuthBadConsole"])
    c0 = int(box.now()["Cycle"])
    for k in range(3):
        box.send("vcan0", ID_OP, CODEC.operator("DISENGAGE", console=0, seq=seq0 + 1, session=session,
                                                counter=0xEA + k))
    seen = box.collect(60, until=lambda f: f["Page"] == 0 and int(f["State"]) == ST["IDLE"])
    last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
    ok = last is not None and int(last["State"]) == ST["IDLE"]
    R.check(ok and int(last["Event"]) == EV("DISENGAGED") and int(last["FaultCode"]) == 0,
            f"h2: a DISENGAGE with a wrong MAC (MAC 0) while ACTIVE: honoured, state "
            f"{v2.STATES.get(int(last['State']), '?') if last else '?'}, event {ev_name(last['Event']) if ok else '?'}")
    if ok:
        R.measure(f"h2: wrong-MAC DISENGAGE: IDLE {cyc(last['Cycle'], c0)} cycles after it was sent")
    p1 = box.page(1, after=2)
    d_bad = int(p1["AuthBadConsole"]) - bad0 if p1 else -1
    R.check(p1 is not None and int(p1["Seq0"]) == seq0,
            f"h2: its Seq {seq0 + 1} not consumed (Seq0 {int(p1['Seq0']) if p1 else '?'}, was {seq0})")
    R.check(d_bad == 3, f"h2: AuthBadConsole +{d_bad} (want +3: a wrong MAC is counted even when honoured)")


class MasterForger(threading.Thread):
    """On every MASTER_CMD the box sends, a forged MASTER_STATE answering it (the
    real master's last state, its counter + 1, EchoCycle = the command's Cycle,
    valid CRC, sealed under a wrong key), racing the real master's answer.
    answered lists, since arm(), the Cycle each forgery answered and whether it
    was sent less than half a period after the kernel received that command (a
    forger that fell behind on a loaded host sends late; its delay is no latency
    of the box's)."""

    def __init__(self, period_s: float):
        super().__init__(daemon=True)
        self.period_s = period_s
        self.bus = v2.open_bus("vcan0", [ID_MASTER_CMD, ID_MASTER_STATE])
        self.key = v2.node_key("master", 0, 0, WRONG["master"])
        self.active = threading.Event()
        self.stop = threading.Event()
        self.last = None
        self.sent = 0
        self.first_cycle = None  # the Cycle answered by the first forged frame since arm()
        self.answered = []  # (Cycle answered, sent within half a period of its command) since arm()
        self.start()

    def arm(self):
        self.first_cycle = None
        self.answered = []
        self.active.set()

    def run(self):
        while not self.stop.is_set():
            m = self.bus.recv(timeout=0.2)
            if m is None:
                continue
            d = bytes(m.data)
            if m.arbitration_id == ID_MASTER_STATE:
                self.last = d
                continue
            if not self.active.is_set() or self.last is None:
                continue
            c = int(CODEC.decode("MASTER_CMD", d)["Cycle"])
            f = CODEC.set_signals("MASTER_STATE", self.last, {"E2E_Counter": (self.last[2] + 1) & 0xFF,
                                                              "EchoCycle": c})
            # Counted before it is sent: read from another thread, `sent` may then
            # be one ahead of the bus, never behind what the box has counted.
            self.sent += 1
            v2.send(self.bus, ID_MASTER_STATE, CODEC.seal("MASTER_STATE", f, self.key, c))
            kept_up = time.time() - m.timestamp < 0.5 * self.period_s  # SO_TIMESTAMP: the kernel's receive time
            self.answered.append((c, kept_up))
            if self.first_cycle is None:
                self.first_cycle = c

    def close(self):
        self.stop.set()
        self.join(timeout=2)
        self.bus.shutdown()


def forged_states(box: Box):
    """h3: forged MASTER_STATE before (racing) each real one, in IDLE then while ACTIVE."""
    a = box.a
    hold = round(a.block_hold_ms * 1000 / a.period_us)
    base = page0s(box.collect(60))
    fresh_base = sum(int(f["MasterEchoFresh"]) for f in base) / max(1, len(base))
    p1 = box.page(1)
    p0 = box.watch.page0
    if not R.check(p1 is not None and p0 is not None and int(p0["State"]) == ST["IDLE"], "h3: IDLE, pages 0, 1"):
        return
    bad0, e2e0 = int(p1["AuthBadMaster"]), int(p0["E2eBadTotal"])
    forger = MasterForger(a.period_us * 1e-6)
    try:
        forger.arm()
        time.sleep(0.2)
        # 150 cycles, longer while the forger (a Python thread in a loaded guest)
        # has not yet raced 120 of the box's commands; at most 600.
        seen, first = [], None
        while True:
            v = box.watch.read(timeout=10.0)
            if v is None:
                break
            first = int(v["Cycle"]) if first is None else first
            if v["Page"] == 0:
                seen.append(v)
            n = cyc(v["Cycle"], first)
            if n >= 600 or (n >= 150 and forger.sent >= 120):
                break
        n_sent = forger.sent
        absent = [f for f in seen if int(f["AbsentNodes"]) & 1]
        fresh = sum(int(f["MasterEchoFresh"]) for f in seen) / max(1, len(seen))
        age = max((int(f["MasterAgeCycles"]) for f in seen), default=-1)
        d_e2e = int(seen[-1]["E2eBadTotal"]) - e2e0 if seen else -1
        R.check(len(seen) > 100 and n_sent > 100, f"h3: {n_sent} forged MASTER_STATE sent over {len(seen)} status "
                "frames in IDLE")
        R.check(not absent and fresh >= min(0.8, fresh_base - 0.05) and age <= 6 and d_e2e == 0,
                f"h3: the forgeries do not make the real frames stale: the master never ABSENT, MasterEchoFresh in "
                f"{100 * fresh:.0f} % of the status frames (before: {100 * fresh_base:.0f} %), echo age max {age} "
                f"cycles, E2eBadTotal +{d_e2e}")
        blocked = seen[-1] if seen else None
        R.check(blocked is not None and int(blocked["BlockedBy"]) == EV("REFUSED_AUTH"),
                f"h3: engage blocked by the MAC failures: BlockedBy {ev_name(blocked['BlockedBy']) if blocked else '?'}"
                " (want REFUSED_AUTH)")
        rc, doc, err = box.console("engage", "--mode", "T", "--timeout", "20")
        R.check(doc is not None and doc["event"] == "REFUSED_AUTH" and doc["state"] == "IDLE",
                f"h3: an engage (sealed, by cutbox-console) while the forgeries go on: "
                f"{doc['event'] if doc else err} (want REFUSED_AUTH), state {doc['state'] if doc else '?'}")
        p1 = box.page(1, after=2)
        d_auth = int(p1["AuthBadMaster"]) - bad0 if p1 else -1
        n_sent = forger.sent
        R.check(d_auth >= 0.5 * n_sent and d_auth <= n_sent,
                f"h3: AuthBadMaster on page 1 +{d_auth} for {n_sent} forged frames sent (each one the box read "
                "counted; none taken)")
        R.measure(f"h3: IDLE: {n_sent} forged MASTER_STATE, AuthBadMaster +{d_auth}, MasterEchoFresh "
                  f"{100 * fresh:.0f} %, E2eBadTotal +{d_e2e}")
        forger.active.clear()
        c_stop = int(box.now()["Cycle"])
        seen = box.collect(a.auth_window + hold + 200,
                           until=lambda f: f["Page"] == 0 and int(f["BlockedBy"]) != EV("REFUSED_AUTH"))
        end = seen[-1] if seen and seen[-1]["Page"] == 0 else None
        if R.check(end is not None and int(end["BlockedBy"]) != EV("REFUSED_AUTH"),
                   "h3: the forgeries stopped: the block ends"):
            R.measure(f"h3: block ended {cyc(end['Cycle'], c_stop)} cycles after the forgeries stopped "
                      f"(e2e.window {a.auth_window} frames, block_hold_ms = {hold} cycles)")
        rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
        if not R.check(rc == 0, f"h3: then the box engages: {doc['state'] if doc else err}"):
            return
        time.sleep(0.3)
        if not R.check(int(box.now()["State"]) == ST["ACTIVE"], "h3: still ACTIVE before the forgeries start"):
            return
        forger.arm()
        seen = box.collect(100, until=lambda f: f["Page"] == 0 and int(f["State"]) != ST["ACTIVE"])
        last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
        ok = last is not None and int(last["State"]) == ST["FAULT"]
        R.check(ok and int(last["FaultCode"]) == FAULT("MASTER_AUTH") and int(last["FaultSub"]) >= 2,
                f"h3: forged MASTER_STATE while ACTIVE: {v2.STATES.get(int(last['State']), '?') if last else '?'} "
                f"{fault_name(last['FaultCode']) if last else ''} sub-code {int(last['FaultSub']) if last else '?'} "
                "(want FAULT MASTER_AUTH, sub-code = the failures in the window, > auth_bad_max)")
        # The box latches MASTER_AUTH in the cycle that reads the k-th failure
        # (k = FaultSub, the failures in the window): the latency is counted from
        # the command the k-th forgery answered, when the forger sent it in time.
        k = int(last["FaultSub"]) if ok else 0
        kth = forger.answered[k - 1] if ok and 1 <= k <= len(forger.answered) else None
        if ok and (kth is None or not kth[1]):
            R.measure(f"h3: latency not measured: forgery {k} of {len(forger.answered)} "
                      f"{'was not seen' if kth is None else 'was sent more than half a period after its command'} "
                      "(the forger fell behind on this host)")
        elif ok:
            lat = cyc(last["FaultCycle"], kth[0])
            # From the first page-0 frame collected: every 10th status frame is page 1,
            # which has no MissedDeadlines (the first one collected may be it).
            missed = int(last["MissedDeadlines"]) - int(page0s(seen)[0]["MissedDeadlines"])
            R.check(1 <= lat <= 10 + missed,
                    f"h3: FaultCycle {int(last['FaultCycle'])}, forgery {k} (the failure that crossed "
                    f"auth_bad_max) answered cycle {kth[0]}: {lat} cycles (+{missed} missed deadlines; the first "
                    f"answered {forger.first_cycle}; the real master kept talking: not a timeout)")
            R.measure(f"h3: ACTIVE: FAULT(MASTER_AUTH, {k}) {lat} cycles after forgery {k}'s command, "
                      f"{cyc(last['FaultCycle'], forger.first_cycle)} after the first's")
    finally:
        forger.close()
    R.check(reset_until_idle(box), "h3: RESET to IDLE once the forgeries stopped")


def auth_attacks(box: Box):
    if forged_engage(box):
        forged_disengage(box)
    else:
        box.console("disengage", "--wait-state", "IDLE", "--timeout", "30")
    forged_states(box)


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
    st = box.now()
    if st is not None and int(st["State"]) == ST["FAULT"]:
        # Only a host stall may stand between the restart and this phase: the box
        # judged it as CONTROL_SPEC 7 "Bus" says (LOOP_OVERRUN); it is reset and
        # the phase goes on. Any other fault is a finding.
        what = f"{fault_name(st['FaultCode'])} sub-code {int(st['FaultSub'])} in cycle {int(st['FaultCycle'])}"
        if not R.check(int(st["FaultCode"]) == FAULT("LOOP_OVERRUN"),
                       f"c: the restarted box is IDLE before the replay (FAULT {what})"):
            return
        R.measure(f"c: the restarted box was FAULT {what} (a host stall): reset before the replay")
        if not R.check(reset_until_idle(box), "c: reset to IDLE after the host stall"):
            return
        p1 = box.page(1, after=2)  # the reset consumed a Seq of this boot
        if not R.check(p1 is not None, "c: BOX_STATUS page 1 after the reset"):
            return
    seq_before = (int(p1["SeqValid"]) & 1, int(p1["Seq0"]))
    c0 = int(box.now()["Cycle"])
    for f in saved["frames"]:
        box.send("vcan0", ID_OP, bytes.fromhex(f))
    seen = box.collect(60, until=lambda f: f["Page"] == 0 and int(f["Event"]) == EV("REFUSED_SESSION"))
    last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
    ok = last is not None and int(last["Event"]) == EV("REFUSED_SESSION")
    R.check(ok and int(last["State"]) == ST["IDLE"],
            f"c: the engage recorded before the restart, replayed: event {ev_name(last['Event']) if last else '?'} "
            f"(want REFUSED_SESSION), state {v2.STATES.get(int(last['State']), '?') if last else '?'}"
            + (f" {fault_name(last['FaultCode'])} sub-code {int(last['FaultSub'])}"
               if last is not None and int(last["State"]) == ST["FAULT"] else ""))
    if ok:
        R.measure(f"c: REFUSED_SESSION {cyc(last['Cycle'], c0)} cycles after the replay was sent")
    seen = box.collect(60)
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in page0s(seen)})
    faults = sorted({f"{fault_name(f['FaultCode'])}/{int(f['FaultSub'])}" for f in page0s(seen)
                     if int(f["State"]) == ST["FAULT"]})
    R.check(states == ["IDLE"], f"c: the box stays IDLE after the replay (states {states} over 60 cycles"
            + (f"; faults {faults})" if faults else ")"))
    p1 = box.page(1, after=2)
    seq_after = (int(p1["SeqValid"]) & 1, int(p1["Seq0"])) if p1 is not None else None
    R.check(seq_after == seq_before, "c: the replayed request was not consumed "
            f"(console 0's SeqValid, Seq0 {seq_after} after, {seq_before} before)")


def main() -> int:
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("phase", choices=("session", "auth", "restart"))
    ap.add_argument("bin_dir")
    ap.add_argument("run_dir")
    ap.add_argument("--period-us", type=int, required=True)
    ap.add_argument("--block-hold-ms", type=int, default=1000)
    ap.add_argument("--auth-window", type=int, default=100)  # e2e.window (frames)
    cutbox_version.add_version_argument(ap)
    a = ap.parse_args()
    box = Box(a)
    t0 = time.monotonic()
    if a.phase == "session":
        wrong_bus(box)
        saved = reused_seq(box)
        with open(os.path.join(a.run_dir, "engage_frames.json"), "w", encoding="utf-8") as f:
            json.dump(saved, f)
        foreign_sender(box)
    elif a.phase == "auth":
        auth_attacks(box)
    else:
        after_restart(box)
    R.check(box.watch.mac_failed == 0, f"phase {a.phase}: every BOX_STATUS read verified: {box.watch.mac_summary()}")
    R.log(f"phase {a.phase}: {time.monotonic() - t0:.1f} s")
    return R.done()


if __name__ == "__main__":
    sys.exit(main())
