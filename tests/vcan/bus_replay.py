#!/usr/bin/python3
"""Replay, flood and the enabling chain on the bus, v2 (CONTROL_SPEC 7).
Runs INSIDE the vcan harness, called by tests/vcan/bus_replay_test.sh phase by
phase while the box and the simulators run (the route's profile); the script
restarts the simulators between phases:

    bus_replay.py idle   BIN RUN --period-us N --timeout-ms N --master-pid P
    bus_replay.py active BIN RUN --period-us N --timeout-ms N --master-pid P
    bus_replay.py flood  BIN RUN --period-us N --timeout-ms N
    bus_replay.py chain  BIN RUN --period-us N --slave-pid P

b. Keyless replay: the master's MASTER_STATE frames are recorded with candump
   for a few seconds; the real master simulator is killed (SIGKILL) and the
   recorded frames are sent again at the box's period, their alive counter
   continued from the master's last one and the CRC recomputed, their recorded
   EchoCycle kept: what an attacker without the key can do. Without
   authentication that would keep the master present, caught by echo age
   only; the counter is under the MAC, so every replayed frame fails it
   (sealed by the master under another counter) and none is taken:
   idle:   the replay does not keep the master present: ABSENT while it goes
           on, the box's newest valid master state then a timeout old (its
           echo age in box cycles, missed deadlines accounted: judged on the
           box's view, not on a tap that may read late), never fresh; AuthBadMaster (page 1) counts the replayed frames; an
           engage is refused (REFUSED_MASTER_ABSENT); still ABSENT once the
           replay stops.
   active: frames recorded while ACTIVE; the master killed and the replay
           started: FAULT(MASTER_AUTH) (more than e2e.auth_bad_max of the
           window failed their MAC) before the timeout could fire, i.e.
           within the timeout of the cycle that read the master's last real
           state (missed deadlines accounted).
f. flood: cangen floods the master bus (vcan0) with KEY_HELLO_MASTER frames
   of random content (an ID the box receives on its own bus: they go through
   the socket filter into the box's queue, fail their CRC and are counted)
   and unknown-ID frames (0x7F0: filtered by the kernel), bounded in count,
   while IDLE and while ACTIVE: the slave is
   never reported ABSENT, never times out, its echo age stays low; whatever the
   box reports names the master (MASTER_* fault or event) or nothing.
   In IDLE also a burst of 200 such hellos in one sendmmsg(2): all queued
   between two cycles whatever the host's speed (cangen's one frame per system
   call may be slower than the box drains on a loaded host), so the master port's
   64-frame drain budget is reached (bus_replay_test.sh reads rx_budget_hits)
   with the same judgement of the slave.
g. chain: the slave simulator opens its enabling chain --chain-open-after-ms
   after ACTIVE: IDLE with event ENABLING_CHAIN_OPEN in the cycle that read the
   slave's first state with ChainClosed = 0, no fault; an engage with the chain
   open is refused (REFUSED_CHAIN_OPEN); SIGUSR1 closes it and the box engages.
Every reaction is read from BOX_STATUS (python-can) and the frames on the bus,
counted in box cycles. Exit 1 when a check failed.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import v2frames as v2

# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))),
                                "host_tools", "support"))
import cutbox_version  # noqa: E402

R = v2.Report("bus_replay")
CODEC = v2.Codec()
ID = {n: CODEC.can_id(n) for n in ("MASTER_CMD", "SLAVE_CMD", "MASTER_STATE", "SLAVE_STATE", "OPERATOR_CMD",
                                   "BOX_STATUS")}
ID_KEY_HELLO_MASTER = 0x150
EV = lambda name: CODEC.value_of("BOX_STATUS", "Event", name)  # noqa: E731
FAULT = lambda name: CODEC.value_of("BOX_STATUS", "FaultCode", name)  # noqa: E731
ST = {n: v for v, n in v2.STATES.items()}

ev_name = CODEC.event_name
fault_name = CODEC.fault_name
cyc = v2.serial_diff  # a - b in box cycles, across the wrap
page0s = v2.page0s
page1s = v2.page1s


class Tap(threading.Thread):
    """Every frame of some IDs on one interface, in bus order, read by a thread
    so that no socket queue overflows while the test waits elsewhere."""

    def __init__(self, iface: str, ids):
        super().__init__(daemon=True)
        self.bus = v2.open_bus(iface, ids)
        self.frames = []  # (time.time(), can_id, bytes)
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.start()

    def run(self):
        while not self.stop.is_set():
            m = self.bus.recv(timeout=0.2)
            if m is not None:
                with self.lock:
                    self.frames.append((time.time(), m.arbitration_id, bytes(m.data)))

    def snapshot(self):
        with self.lock:
            return list(self.frames)

    def close(self):
        """Stops the thread, then takes what the socket still queues (a loaded
        host's thread reads late; the kernel kept the frames): every frame
        sent before the call."""
        self.stop.set()
        self.join(timeout=2)
        while True:
            m = self.bus.recv(timeout=0)
            if m is None:
                break
            with self.lock:
                self.frames.append((time.time(), m.arbitration_id, bytes(m.data)))
        self.bus.shutdown()
        return self.snapshot()


class Box:
    def __init__(self, a):
        self.a = a
        self.state_file = os.path.join(a.run_dir, "console.state")
        self.watch = v2.StatusWatch(v2.open_bus("vcan0", [ID["BOX_STATUS"]]), CODEC)

    def console(self, *args, timeout=60.0):
        return v2.console(self.a.bin_dir, self.state_file, *args, timeout=timeout)

    def now(self):
        self.watch.drain()
        return self.watch.read(timeout=10.0)

    def collect(self, cycles: int, until=None):
        out, first = [], None
        while True:
            v = self.watch.read(timeout=10.0)
            if v is None:
                return out
            out.append(v)
            first = int(v["Cycle"]) if first is None else first
            if (until is not None and until(v)) or cyc(v["Cycle"], first) >= cycles:
                return out

    def page0(self, cycles=50):
        self.watch.drain()
        return self.watch.wait_page0(cycles)

    def page1(self, after: int = 1):
        """The `after`-th page 1 from now (2: surely computed after what was sent just before)."""
        self.watch.drain()
        v = None
        for _ in range(after):
            v = self.watch.wait_page1(300)
        return v


def reset_until_idle(box: Box) -> bool:
    for _ in range(15):
        rc, doc, _err = box.console("reset", "--wait-state", "IDLE", "--timeout", "5")
        if rc == 0 and doc and doc["state"] == "IDLE":
            return True
        time.sleep(0.3)
    return False


# ----------------------------------------------------------------- b

def candump_record(seconds: float, path: str) -> list:
    """MASTER_STATE frames of vcan0 recorded with can-utils' candump -L for `seconds`: [bytes]."""
    with open(path, "w", encoding="ascii") as out:
        p = subprocess.Popen(["candump", "-L", f"vcan0,{ID['MASTER_STATE']:03X}:7FF"], stdout=out)
        time.sleep(seconds)
        p.send_signal(signal.SIGINT)
        p.wait(timeout=10)
    frames = []
    with open(path, encoding="ascii") as f:
        for line in f:
            parts = line.split()
            if len(parts) == 3 and "##" in parts[2]:
                frames.append(bytes.fromhex(parts[2].split("##", 1)[1][1:]))
    return frames


class Replayer(threading.Thread):
    """Sends the recorded frames again, one per period, counters continued from
    `last_counter` and the CRC recomputed; the recorded EchoCycle stays.

    A continued counter that equals the recorded frame's own (the 8-bit counter
    came round: 138 frames between the recording's end and the kill, 1.1 s on
    a loaded machine) would send the authentic frame again: its MAC verifies
    and the box judges it stale by its echo, so no MAC failure is counted. The
    counter skips that value: every replayed frame differs from its recording."""

    def __init__(self, frames: list, last_counter: int, period_s: float):
        super().__init__(daemon=True)
        self.frames, self.counter, self.period = frames, last_counter, period_s
        self.bus = v2.open_bus("vcan0", [0x7FE])
        self.stop = threading.Event()
        self.sent = 0

    def run(self):
        t = time.monotonic()
        i = 0
        while not self.stop.is_set():
            frame = self.frames[i % len(self.frames)]
            self.counter = (self.counter + 1) & 0xFF
            if self.counter == frame[2]:  # the recorded frame itself (see above)
                self.counter = (self.counter + 1) & 0xFF
            # Counted before it is sent: read from another thread, `sent` may then
            # be one ahead of the bus, never behind what the box has counted.
            self.sent += 1
            v2.send(self.bus, ID["MASTER_STATE"], CODEC.recrc("MASTER_STATE", frame, self.counter))
            i += 1
            t += self.period
            time.sleep(max(0.0, t - time.monotonic()))

    def close(self):
        self.stop.set()
        self.join(timeout=2)
        self.bus.shutdown()


def kill_and_replay(a, frames: list):
    """Kills the master simulator (SIGKILL) and starts the replay with the
    counters continued. Returns (replayer, the cycle that read the master's
    last real state, its EchoCycle)."""
    tap = Tap("vcan0", [ID["MASTER_STATE"], ID["MASTER_CMD"]])
    time.sleep(0.3)
    os.kill(a.master_pid, signal.SIGKILL)
    # The master's last frame is on the bus before the kill returns (vcan
    # delivers on send), but the tap may read late on a loaded host: its last
    # MASTER_STATE is the master's last only once the tap holds the box's
    # commands of a few cycles after it (bus order).
    # At most 0.2 s: the replay must start well inside the master's timeout
    # (a CI rehearsal waited 5 s here and the box was long ABSENT before it).
    seen = tap.snapshot()
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        seen = tap.snapshot()
        last_state = max((i for i, (_t, cid, _d) in enumerate(seen) if cid == ID["MASTER_STATE"]), default=None)
        if last_state is not None and sum(1 for (_t, cid, _d) in seen[last_state + 1:]
                                          if cid == ID["MASTER_CMD"]) >= 3:
            break
        time.sleep(0.005)
    states = [(i, d) for i, (_t, cid, d) in enumerate(seen) if cid == ID["MASTER_STATE"]]
    if not states:
        tap.close()
        return None, None, None
    i_last, last = states[-1]
    rep = Replayer(frames, last[2], a.period_us * 1e-6)
    rep.start()
    time.sleep(0.1)
    seen = tap.snapshot()
    tap.close()
    after = [CODEC.decode("MASTER_CMD", d) for (_t, cid, d) in seen[i_last + 1:] if cid == ID["MASTER_CMD"]]
    c_read = int(after[0]["Cycle"]) if after else None
    return rep, c_read, int(CODEC.decode("MASTER_STATE", last)["EchoCycle"])


def replay_idle(box: Box):
    a = box.a
    frames = candump_record(3.0, os.path.join(a.run_dir, "master_idle.candump"))
    if not R.check(len(frames) > 100, f"b: {len(frames)} MASTER_STATE frames recorded with candump in IDLE (3 s)"):
        return
    echoes = [int(CODEC.decode("MASTER_STATE", f)["EchoCycle"]) for f in frames]
    T = math.ceil(a.timeout_ms * 1000 / a.period_us)
    p1 = box.page1()
    bad0 = int(p1["AuthBadMaster"]) if p1 is not None else None
    rep, c_read, _e = kill_and_replay(a, frames)
    if not R.check(rep is not None and c_read is not None,
                   "b: the master's last real state and the box's next MASTER_CMD seen before the replay"):
        if rep:
            rep.close()
        return
    try:
        box.watch.drain()  # what queued while candump recorded
        seen = page0s(box.collect(2 * T + 20, until=lambda f: f["Page"] == 0 and int(f["AbsentNodes"]) & 1))
        first_absent = next((f for f in seen if int(f["AbsentNodes"]) & 1), None)
        n = cyc(first_absent["Cycle"], c_read) if first_absent is not None and c_read is not None else None
        # Judged on the box's own view, not on the tap's (which, on a loaded
        # host, may not have read the master's last frames when the replay
        # starts): at the first ABSENT the box's newest valid master state is
        # still the real one, a timeout old in box cycles (its echo age; a
        # stall's missed periods are cycles the box did not run).
        age = int(first_absent["MasterAgeCycles"]) if first_absent is not None else None
        missed = int(first_absent["MissedDeadlines"]) - int(seen[0]["MissedDeadlines"]) if first_absent else 0
        R.check(age is not None and age + max(0, missed) + 2 >= T,
                f"b: the replayed frames (counters continued: their MAC fails) do not keep the master present in "
                f"IDLE: ABSENT while they go on, the newest valid master state {age} cycles old then (+{missed} "
                f"missed deadlines; timeout {T}); {n} cycles after the tap's last real state ({c_read})")
        more = page0s(box.collect(20))
        late = [f for f in seen + more if cyc(f["Cycle"], c_read) > 10]  # echo_max_age after the last real state
        fresh = [f for f in late if int(f["MasterEchoFresh"])]
        R.check(late and not fresh, f"b: ... and never fresh again (MasterEchoFresh 0 in {len(late)} status frames; "
                f"recorded EchoCycle {echoes[0]}..{echoes[-1]})")
        rc, doc, err = box.console("engage", "--mode", "T", "--timeout", "20")
        R.check(doc is not None and doc["event"] == "REFUSED_MASTER_ABSENT" and doc["state"] == "IDLE",
                f"b: engage during the replay in IDLE: {doc['event'] if doc else err} (want REFUSED_MASTER_ABSENT), "
                f"state {doc['state'] if doc else '?'}")
        p1 = box.page1(after=2)
        d_auth = int(p1["AuthBadMaster"]) - bad0 if p1 is not None and bad0 is not None else -1
        R.check(0.5 * rep.sent <= d_auth <= rep.sent,
                f"b: AuthBadMaster on page 1 +{d_auth} for {rep.sent} replayed frames (each one the box read failed "
                "its MAC: none taken)")
        R.measure(f"b: IDLE: {rep.sent} recorded frames replayed (counters continued), AuthBadMaster +{d_auth}, "
                  f"master ABSENT after {n} cycles")
    finally:
        rep.close()
    # Without the replay the master stays gone.
    seen = page0s(box.collect(T))
    R.check(bool(seen) and all(int(f["AbsentNodes"]) & 1 for f in seen),
            f"b: replay stopped: the master still ABSENT ({len(seen)} status frames)")


def replay_active(box: Box):
    a = box.a
    T = math.ceil(a.timeout_ms * 1000 / a.period_us)
    rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
    if not R.check(rc == 0, f"b: engage T: ACTIVE ({doc['state'] if doc else err})"):
        return
    frames = candump_record(2.5, os.path.join(a.run_dir, "master_active.candump"))
    enabled = sum(int(CODEC.decode("MASTER_STATE", f)["Enabled"]) for f in frames)
    if not R.check(len(frames) > 100 and enabled > 100,
                   f"b: {len(frames)} MASTER_STATE frames recorded with candump while ACTIVE ({enabled} Enabled)"):
        return
    st0 = box.now()
    if not R.check(st0 is not None and int(st0["State"]) == ST["ACTIVE"], "b: still ACTIVE before the kill"):
        return
    box.watch.drain()
    rep, c_read, echo_last = kill_and_replay(a, frames)
    if not R.check(rep is not None and c_read is not None,
                   "b: the master's last real state and the box's next MASTER_CMD seen before the replay"):
        if rep:
            rep.close()
        return
    try:
        seen = box.collect(T + 60, until=lambda f: f["Page"] == 0 and int(f["State"]) != ST["ACTIVE"])
        last = seen[-1] if seen and seen[-1]["Page"] == 0 else None
        ok = last is not None and int(last["State"]) == ST["FAULT"]
        R.check(ok and int(last["FaultCode"]) == FAULT("MASTER_AUTH") and int(last["FaultSub"]) >= 2,
                f"b: ACTIVE, the master killed and its recorded frames replayed: "
                f"{v2.STATES.get(int(last['State']), '?') if last else 'no status'} "
                f"{fault_name(last['FaultCode']) if last else ''} sub-code {int(last['FaultSub']) if last else '?'} "
                "(want FAULT MASTER_AUTH, sub-code = the MAC failures in the window)")
        if ok:
            first = page0s(seen)[0] if page0s(seen) else last
            missed = int(last["MissedDeadlines"]) - int(first["MissedDeadlines"])
            n = cyc(last["FaultCycle"], c_read)
            R.check(0 < n and n + missed < T,
                    f"b: FaultCycle {int(last['FaultCycle'])} - {c_read} (the cycle that read the master's last real "
                    f"state, EchoCycle {echo_last}) = {n} cycles (+{missed} missed deadlines): before the timeout "
                    f"({a.timeout_ms} ms = {T} cycles) could fire: the MAC caught the replay, not the silence")
            R.measure(f"b: ACTIVE: FAULT(MASTER_AUTH, {int(last['FaultSub'])}) {n} cycles after the last real master "
                      f"state (timeout {T} cycles, {missed} missed deadlines), {rep.sent} replayed frames")
    finally:
        rep.close()


# ----------------------------------------------------------------- f

def flood(box: Box, what: str, n_hello: int, n_unknown: int):
    """Floods vcan0 while collecting status; returns (status frames, seconds, frames)."""
    box.watch.drain()
    t0 = time.monotonic()
    procs = [subprocess.Popen(["cangen", "vcan0", "-f", "-b", "-I", f"{ID_KEY_HELLO_MASTER:03X}", "-L", "24", "-g",
                               "0", "-i", "-n", str(n_hello)]),
             subprocess.Popen(["cangen", "vcan0", "-I", "7F0", "-L", "8", "-g", "0", "-i", "-n", str(n_unknown)])]
    seen = []
    while any(p.poll() is None for p in procs) and time.monotonic() - t0 < 60:
        seen += box.collect(10)
    dt = time.monotonic() - t0
    for p in procs:
        if p.poll() is None:
            p.kill()
    seen += box.collect(20)  # the queue drained
    return seen, dt, n_hello + n_unknown


class _IoVec(ctypes.Structure):
    _fields_ = [("base", ctypes.c_void_p), ("len", ctypes.c_size_t)]


class _MsgHdr(ctypes.Structure):
    _fields_ = [("name", ctypes.c_void_p), ("namelen", ctypes.c_uint32), ("iov", ctypes.POINTER(_IoVec)),
                ("iovlen", ctypes.c_size_t), ("control", ctypes.c_void_p), ("controllen", ctypes.c_size_t),
                ("flags", ctypes.c_int)]


class _MMsgHdr(ctypes.Structure):
    _fields_ = [("hdr", _MsgHdr), ("len", ctypes.c_uint)]


def burst(iface: str, can_id: int, n: int, length: int = 24) -> int:
    """Sends n CAN FD frames of random content in ONE sendmmsg(2) call, so that
    they reach the box's socket queue between two of its cycles however slow the
    host is (cangen writes one frame per system call: on a loaded host that is
    slower than the box drains, and the drain budget then is never reached).
    Returns the number the kernel took."""
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    try:
        s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FD_FRAMES, 1)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        s.bind((iface,))
        # struct canfd_frame: can_id, len, flags (CANFD_BRS), 2 reserved, data[64]
        bufs = [ctypes.create_string_buffer(struct.pack("<IBBBB", can_id, length, 0x01, 0, 0) +
                                            os.urandom(length) + bytes(64 - length), 72) for _ in range(n)]
        iovs = (_IoVec * n)(*[_IoVec(ctypes.cast(b, ctypes.c_void_p), 72) for b in bufs])
        msgs = (_MMsgHdr * n)()
        for i in range(n):
            msgs[i].hdr.iov = ctypes.pointer(iovs[i])
            msgs[i].hdr.iovlen = 1
        libc = ctypes.CDLL(None, use_errno=True)
        sent = libc.sendmmsg(s.fileno(), msgs, n, 0)
        if sent < 0:
            raise OSError(ctypes.get_errno(), f"sendmmsg on {iface}: {os.strerror(ctypes.get_errno())}")
        return sent
    finally:
        s.close()


def burst_in_idle(box: Box, n: int):
    """f: a burst of n frames larger than the box's per-port drain budget (64),
    queued at once: the box reads it over several cycles (the JSON report's
    rx_budget_hits, checked by bus_replay_test.sh), the slave is not starved."""
    box.watch.drain()
    sent = burst("vcan0", ID_KEY_HELLO_MASTER, n)
    seen = box.collect(40)
    R.check(sent == n, f"f: burst: the kernel took {sent} of {n} KEY_HELLO_MASTER frames in one sendmmsg")
    judge_flood(seen, "IDLE, burst", 0.0, sent, "IDLE")


def rate(n: int, dt: float) -> str:
    return f"in {dt:.1f} s, {n / dt:.0f} frames/s" if dt > 0 else "at once"


def judge_flood(seen, what: str, dt: float, n: int, want_state: str):
    p0 = page0s(seen)
    if not R.check(len(p0) > 20, f"f: {what}: {len(p0)} status frames during the flood"):
        return
    slave_absent = [f for f in p0 if int(f["AbsentNodes"]) & 2]
    slave_faults = [fault_name(f["FaultCode"]) for f in p0 if fault_name(f["FaultCode"]).startswith("SLAVE_")]
    slave_events = [ev_name(f["Event"]) for f in p0 if "SLAVE" in ev_name(f["Event"])]
    other = sorted({fault_name(f["FaultCode"]) for f in p0 if int(f["FaultCode"]) != 0} |
                   {ev_name(f["Event"]) for f in p0 if int(f["State"]) != ST[want_state] and int(f["Event"]) != 0})
    age = max(int(f["SlaveAgeCycles"]) for f in p0)
    R.check(not slave_absent and not slave_faults and not slave_events,
            f"f: {what}: the slave never ABSENT, no SLAVE_* fault or event over {cyc(p0[-1]['Cycle'], p0[0]['Cycle'])} "
            f"cycles of a {n}-frame flood on the master bus ({rate(n, dt)})")
    R.check(age <= 6, f"f: {what}: the slave's echo age stays low (max {age} cycles)")
    states = sorted({v2.STATES.get(int(f["State"]), "?") for f in p0})
    missed = int(p0[-1]["MissedDeadlines"]) - int(p0[0]["MissedDeadlines"])
    # LOOP_OVERRUN is the box's own safe reaction when the guest cannot keep its
    # deadline (a CI machine building beside the guest: 131 missed deadlines
    # in the flood): it blames no node, so it is accepted, with the deadlines
    # it missed; what the flood must never do is blame the slave (above).
    names_master = all(x.startswith("MASTER_") or x == "NONE" for x in other)
    overran = missed > 0 and "LOOP_OVERRUN" in other and all(
        x.startswith("MASTER_") or x in ("NONE", "LOOP_OVERRUN", "ENGAGE_ACCEPTED") for x in other)
    R.check(states == [want_state] or names_master or overran,
            f"f: {what}: the box stays {want_state}, names the master, or faults LOOP_OVERRUN after missed "
            f"deadlines: states {states}, faults/events {other}, {missed} missed deadlines")
    R.measure(f"f: {what}: {n} frames ({rate(n, dt)}) on vcan0; states {states}; slave echo age max "
              f"{age} cycles; master echo age max {max(int(f['MasterAgeCycles']) for f in p0)} cycles; "
              f"{missed} missed deadlines")


def floods(box: Box):
    a = box.a
    if not reset_until_idle(box):
        R.check(False, "f: IDLE before the flood")
        return
    seen, dt, n = flood(box, "IDLE", 3000, 1000)
    judge_flood(seen, "IDLE", dt, n, "IDLE")
    burst_in_idle(box, 200)
    rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
    if not R.check(rc == 0, f"f: engage T: ACTIVE ({doc['state'] if doc else err})"):
        return
    seen, dt, n = flood(box, "ACTIVE", 3000, 1000)
    judge_flood(seen, "ACTIVE", dt, n, "ACTIVE")
    st = box.page0()
    if st is not None and int(st["State"]) == ST["FAULT"]:
        reset_until_idle(box)
    else:
        box.console("disengage", "--wait-state", "IDLE", "--timeout", "30")
    del a


# ----------------------------------------------------------------- g

class ChainScan:
    """In bus order: the slave's first state with ChainClosed = 0, the Cycle of
    the box's next SLAVE_CMD, and the box's next BOX_STATUS page 0 reporting
    another state than ACTIVE (decoded); each None until the frames hold it.
    feed() takes the tap's growing list and decodes each frame once (the test
    runs inside the guest, beside the box)."""

    def __init__(self):
        self.pos = 0
        self.open_at = None
        self.k = None
        self.left = None

    def feed(self, frames: list):
        for (_t, cid, d) in frames[self.pos:]:
            self.pos += 1
            if self.open_at is None:
                if cid == ID["SLAVE_STATE"] and int(CODEC.decode("SLAVE_STATE", d)["ChainClosed"]) == 0:
                    self.open_at = self.pos - 1
            elif self.k is None and cid == ID["SLAVE_CMD"]:
                self.k = int(CODEC.decode("SLAVE_CMD", d)["Cycle"])
            elif self.left is None and cid == ID["BOX_STATUS"]:
                st = CODEC.decode("BOX_STATUS", d)
                if int(st["Page"]) == 0 and int(st["State"]) != ST["ACTIVE"]:
                    self.left = st
        return self

    def done(self) -> bool:
        return self.k is not None and self.left is not None


def chain(box: Box):
    a = box.a
    # Everything is judged in bus order on the slave bus, where BOX_STATUS goes
    # out too: the tap listens from before the engage. The chain opens
    # --chain-open-after-ms after the slave sees ACTIVE, which a loaded host's
    # console may report later than that (CI, stop 26 and its rehearsal: a tap
    # or a status watch started after the console returned missed it).
    tap = Tap("vcan1", [ID["SLAVE_STATE"], ID["SLAVE_CMD"], ID["BOX_STATUS"]])
    rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
    if not R.check(rc == 0, f"g: engage T: ACTIVE ({doc['state'] if doc else err})"):
        tap.close()
        return
    scan = ChainScan()
    end = time.monotonic() + 30.0
    while time.monotonic() < end and not scan.feed(tap.snapshot()).done():
        time.sleep(0.1)
    frames = tap.close()
    scan.feed(frames)
    k, last = scan.k, scan.left
    ok = last is not None and int(last["State"]) == ST["IDLE"]
    R.check(ok and int(last["Event"]) == EV("ENABLING_CHAIN_OPEN") and int(last["FaultCode"]) == 0,
            f"g: the slave's enabling chain opens while ACTIVE: {v2.STATES.get(int(last['State']), '?') if last else '?'}"
            f", event {ev_name(last['Event']) if last else '?'}, fault {fault_name(last['FaultCode']) if last else '?'} "
            "(want IDLE, ENABLING_CHAIN_OPEN, NONE: not a fault)")
    # The cycle that read the first state with the chain open: the first SLAVE_CMD after it.
    if ok and R.check(k is not None, "g: the slave's first state with ChainClosed = 0 and the box's next command"):
        idle_at = int(last["Cycle"])
        # The status of cycle idle_at is the first page-0 frame reporting IDLE; a page-1 frame may sit between.
        R.check(0 <= cyc(idle_at, k) <= 1, f"g: IDLE reported in cycle {idle_at}; the open chain read in cycle {k}")
        cmds = [CODEC.decode("SLAVE_CMD", d) for (_t, cid, d) in frames if cid == ID["SLAVE_CMD"]]
        at_k = [c for c in cmds if int(c["Cycle"]) == k]
        R.check(bool(at_k) and int(at_k[0]["Enable"]) == 0,
                f"g: the SLAVE_CMD of that cycle has Enable = {int(at_k[0]['Enable']) if at_k else '?'}")
        R.measure(f"g: chain open read in cycle {k}: IDLE (ENABLING_CHAIN_OPEN) reported in cycle {idle_at}, "
                  f"{cyc(idle_at, k)} cycles later, SLAVE_CMD Enable = 0 from cycle {k}")
    rc, doc, err = box.console("engage", "--mode", "T", "--timeout", "20")
    R.check(doc is not None and doc["event"] == "REFUSED_CHAIN_OPEN" and doc["state"] == "IDLE",
            f"g: engage with the chain open: {doc['event'] if doc else err} (want REFUSED_CHAIN_OPEN)")
    os.kill(a.slave_pid, signal.SIGUSR1)
    # 100 cycles from the box's cycle now, whatever older status frames are still
    # queued for this socket (a loaded host reads late).
    now = box.now()
    c0 = int(now["Cycle"]) if now is not None else 0
    seen = box.collect(1 << 30, until=lambda f: cyc(f["Cycle"], c0) >= 100 or (
        f["Page"] == 0 and int(f["ChainClosed"]) == 1)) if now is not None else []
    R.check(bool(seen) and seen[-1]["Page"] == 0 and int(seen[-1]["ChainClosed"]) == 1,
            f"g: SIGUSR1 closes the slave's chain: ChainClosed = 1 on BOX_STATUS (cycles {c0}.."
            f"{int(seen[-1]['Cycle']) if seen else '?'} read)")
    rc, doc, err = box.console("engage", "--mode", "T", "--wait-state", "ACTIVE", "--timeout", "60")
    R.check(rc == 0, f"g: with the chain closed again the box engages ({doc['state'] if doc else err})")
    box.console("disengage", "--wait-state", "IDLE", "--timeout", "30")


def main() -> int:
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("phase", choices=("idle", "active", "flood", "chain"))
    ap.add_argument("bin_dir")
    ap.add_argument("run_dir")
    ap.add_argument("--period-us", type=int, required=True)
    ap.add_argument("--timeout-ms", type=int, default=0)
    ap.add_argument("--master-pid", type=int, default=0)
    ap.add_argument("--slave-pid", type=int, default=0)
    cutbox_version.add_version_argument(ap)
    a = ap.parse_args()
    global R
    R = v2.Report(f"bus_replay {a.phase}")
    box = Box(a)
    t0 = time.monotonic()
    {"idle": replay_idle, "active": replay_active, "flood": floods, "chain": chain}[a.phase](box)
    R.check(box.watch.mac_failed == 0, f"phase {a.phase}: every BOX_STATUS read verified: {box.watch.mac_summary()}")
    R.log(f"{time.monotonic() - t0:.1f} s")
    return R.done()


if __name__ == "__main__":
    sys.exit(main())
