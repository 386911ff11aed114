"""What the monitor knows: the box's latest status, the story of the session
(events), decimated plot series and the counters /metrics exports.

Fed one decoded frame at a time (Monitor.feed) by one source thread; read by
the web server's threads (snapshot, take_updates, metrics): one lock.

Events. The monitor compares each new BOX_STATUS page 0 (taken once per box
cycle: the box sends it on more than one bus) with the previous one and emits
an event for: a state change (a FAULT -> IDLE one is a reset), a box that started again (its
cycle went far back), a new fault
(code or sub-code), a change of the box's last supervisor event (refusals,
ENGAGE_ACCEPTED, DISENGAGED, ...), and a node going absent or present again.
The box latches its last event: the same refusal twice in a row is one change.

Decimation (what the page receives). The series are cut into buckets of
`bucket_s` (10 ms); per bucket and series the sample of largest magnitude is
kept (a force spike survives, as in min/max decimation, at half the points), so
a 1 kHz trace reaches the page as <= 100 points/s per series whatever the box's
rate; the page keeps the last 20 s.
"""

from __future__ import annotations

import collections
import math
import threading

from . import subcodes

STATES = {0: "BOOT", 1: "IDLE", 2: "ENGAGE", 3: "ACTIVE", 4: "FAULT"}
NODE_BITS = {"master": 1, "slave": 2}
#: Input-age histogram buckets (seconds): 1, 2, 5 ms ... up to the slowest timeout.
AGE_BUCKETS = (0.001, 0.002, 0.005, 0.010, 0.020, 0.050, 0.100, 0.200, 0.500)
SERIES = ("fm_x", "fm_y", "fm_z", "f_lat", "d_tot_mm", "yaw_err_deg")
#: A status whose cycle is this far behind the last one is a box that started
#: again (its cycle counts from 1), not a late copy from the other bus.
RESTART_BACK_CYCLES = 1000


def _serial_newer(a: int, b: int) -> bool:
    """a is after b in 32-bit serial arithmetic (the box's Cycle wraps)."""
    d = (a - b) & 0xFFFFFFFF
    return 0 < d < 0x80000000


class Monitor:
    def __init__(self, names: dict, bucket_s: float = 0.010, keep_events: int = 200, journal=None):
        """names: value tables of the DBC: {"FaultCode": {...}, "Event": {...}, "Mode": ..., "Phase": ...}."""
        self.names = names
        self.bucket_s = bucket_s
        self.journal = journal
        self.lock = threading.Lock()
        self.changed = threading.Condition(self.lock)
        self.page0 = None
        self.page1 = None
        self.status_t = None  # frame time of page0
        self.last_cycle = None
        self.events = collections.deque(maxlen=keep_events)
        self.event_serial = 0
        self.version = 0  # bumped on every status or event change
        self.frames = collections.Counter()  # (node, verdict) -> n
        self.faults = collections.Counter()
        self.age_hist = {n: [0] * (len(AGE_BUCKETS) + 1) for n in NODE_BITS}
        self.age_sum = {n: 0.0 for n in NODE_BITS}
        self.age_n = {n: 0 for n in NODE_BITS}
        self.bus_bits = collections.Counter()  # iface -> bit-time seconds of frames seen
        self.bus_first_t = {}
        self.bus_last_t = {}
        self.trace_t = None  # frame time of the last BOX_TRACE
        self.trace_frames = 0
        self.slave = None  # last SLAVE_STATE values used by the plots
        self.newest_t = None  # newest frame time of any kind (the latency reference)
        self._bucket = None  # (index, {series: (abs, value)})
        self._points = collections.deque(maxlen=20000)  # (t, {series: value})
        self._point_serial = 0
        self.frame_seconds = None  # callable(length, fd) -> seconds on the wire

    # -- feeding
    def feed(self, t: float, iface: str, name: str | None, sender: str | None, verdict: str, values,
             length: int, fd: bool):
        with self.lock:
            node = sender or "unknown"
            self.frames[(node, verdict)] += 1
            if self.frame_seconds is not None:
                self.bus_bits[iface] += self.frame_seconds(length, fd)
                self.bus_first_t.setdefault(iface, t)
                self.bus_last_t[iface] = t
            self.newest_t = t if self.newest_t is None else max(self.newest_t, t)
            if verdict != "good":
                return
            if name == "BOX_STATUS":
                self._status(t, values)
            elif name == "BOX_TRACE":
                self._trace(t, values)
            elif name == "SLAVE_STATE":
                self.slave = values
                yaw, fx, fy = values.get("Yaw"), values.get("Fex"), values.get("Fey")
                if all(x is not None and math.isfinite(x) for x in (yaw, fx, fy)):
                    self._sample(t, {"f_lat": -math.sin(yaw) * fx + math.cos(yaw) * fy})

    def _name(self, table: str, v) -> str:
        try:
            i = int(v)
        except (TypeError, ValueError):
            return "?"
        return self.names.get(table, {}).get(i, str(i))

    def _status(self, t: float, v: dict):
        if "Page" in v and int(v["Page"]) == 1:
            self.page1 = v
            return
        cyc = int(v.get("Cycle", 0))
        restarted = False
        if self.last_cycle is not None and not _serial_newer(cyc, self.last_cycle):
            if (self.last_cycle - cyc) & 0xFFFFFFFF <= RESTART_BACK_CYCLES:
                return  # the same status from another bus, or an older one
            restarted = True  # the cycle went far back: the box started again
        prev = self.page0
        old_cycle = self.last_cycle
        self.page0, self.status_t, self.last_cycle = v, t, cyc
        for node in NODE_BITS:
            age = v.get("MasterAge" if node == "master" else "SlaveAge")
            if age is not None and math.isfinite(age):
                i = next((k for k, b in enumerate(AGE_BUCKETS) if age <= b), len(AGE_BUCKETS))
                self.age_hist[node][i] += 1
                self.age_sum[node] += age
                self.age_n[node] += 1
        self.version += 1
        if restarted:
            self._event(t, v, "restart", f"box restarted: cycle {old_cycle} -> {cyc}", prio=4)
            prev = None  # judged afresh, as at the first status
        self._judge(prev, v, t)
        self.changed.notify_all()

    def _judge(self, prev, v, t):
        state = STATES.get(int(v["State"]), "?")
        fault = self._name("FaultCode", v["FaultCode"])
        sub = int(v.get("FaultSub", 0))
        ev = self._name("Event", v.get("Event", 0))
        mode = self._name("Mode", v["Mode"])
        if prev is None:
            self._event(t, v, "start", f"box seen: {state}" + (f", fault {fault}" if fault != "NONE" else ""))
            if fault != "NONE":
                self.faults[fault] += 1
            return
        p_state = STATES.get(int(prev["State"]), "?")
        p_fault = self._name("FaultCode", prev["FaultCode"])
        if fault != "NONE" and (fault != p_fault or sub != int(prev.get("FaultSub", 0))):
            self.faults[fault] += 1
            self._event(t, v, "fault", f"FAULT {fault}: {subcodes.words(fault, sub)} (sub-code {sub})", prio=3)
        if state != p_state:
            kind = "reset" if p_state == "FAULT" and state == "IDLE" else "state"
            what = f"{p_state} -> {state}" + (f" ({mode})" if state in ("ENGAGE", "ACTIVE") else "")
            self._event(t, v, kind, ("reset: " if kind == "reset" else "state ") + what,
                        prio=3 if state == "FAULT" else 5)
        if ev != self._name("Event", prev.get("Event", 0)) and ev != "NONE":
            kind = "refusal" if ev.startswith("REFUSED") or "REFUSED" in ev else "event"
            self._event(t, v, kind, f"{ev}", prio=4 if kind == "refusal" else 6)
        for node, bit in NODE_BITS.items():
            now, before = int(v.get("AbsentNodes", 0)) & bit, int(prev.get("AbsentNodes", 0)) & bit
            if now != before:
                self._event(t, v, "node", f"{node} {'absent' if now else 'present'}", prio=4 if now else 6)

    def _event(self, t, v, kind, text, prio=6):
        self.event_serial += 1
        e = {"serial": self.event_serial, "t": t, "cycle": int(v.get("Cycle", 0)), "kind": kind, "text": text,
             "state": STATES.get(int(v["State"]), "?"), "mode": self._name("Mode", v["Mode"]),
             "fault": self._name("FaultCode", v["FaultCode"]), "subcode": int(v.get("FaultSub", 0)),
             "priority": prio}
        self.events.append(e)
        self.version += 1
        if self.journal is not None:
            self.journal.event(e)

    def _trace(self, t: float, v: dict):
        self.trace_t = t
        self.trace_frames += 1
        pts = {"fm_x": v.get("FmX"), "fm_y": v.get("FmY"), "fm_z": v.get("FmZ")}
        d = v.get("Dtot")
        if d is not None:
            pts["d_tot_mm"] = d * 1000.0
        if self.slave is not None and v.get("PsdYaw") is not None and self.slave.get("Yaw") is not None:
            e = v["PsdYaw"] - self.slave["Yaw"]
            pts["yaw_err_deg"] = math.degrees(math.atan2(math.sin(e), math.cos(e)))
        self._sample(t, {k: x for k, x in pts.items() if x is not None and math.isfinite(x)})

    def _sample(self, t: float, pts: dict):
        idx = int(t / self.bucket_s)
        if self._bucket is None or self._bucket[0] != idx:
            self._flush_bucket()
            self._bucket = (idx, {})
        b = self._bucket[1]
        for k, x in pts.items():
            if k not in b or abs(x) > b[k][0]:
                b[k] = (abs(x), x)

    def _flush_bucket(self):
        if self._bucket is None or not self._bucket[1]:
            return
        idx, b = self._bucket
        self._points.append(((idx + 0.5) * self.bucket_s, {k: x for k, (_, x) in b.items()}))
        self._point_serial += 1

    # -- reading (web server threads)
    def trace_on(self, now_t: float | None = None, within_s: float = 1.0) -> bool:
        ref = self.newest_t if now_t is None else now_t
        return self.trace_t is not None and ref is not None and ref - self.trace_t <= within_s

    def snapshot(self) -> dict:
        with self.lock:
            return self._snapshot()

    def _snapshot(self) -> dict:
        v, p1 = self.page0, self.page1
        out = {"seen": v is not None, "trace_on": self.trace_on(), "trace_frames": self.trace_frames,
               "newest_t": self.newest_t, "status_t": self.status_t, "version": self.version,
               "frames": {f"{n}/{r}": c for (n, r), c in sorted(self.frames.items())},
               "bus_load": self._bus_load()}
        if v is not None:
            fault = self._name("FaultCode", v["FaultCode"])
            absent = int(v.get("AbsentNodes", 0))
            out.update({
                "cycle": int(v["Cycle"]), "state": STATES.get(int(v["State"]), "?"),
                "mode": self._name("Mode", v["Mode"]), "phase": self._name("Phase", v["Phase"]),
                "fault": fault, "subcode": int(v.get("FaultSub", 0)),
                "fault_words": subcodes.words(fault, int(v.get("FaultSub", 0))),
                "fault_cycle": int(v.get("FaultCycle", 0)), "event": self._name("Event", v.get("Event", 0)),
                "blocked_by": self._name("BlockedBy", v.get("BlockedBy", 0)),
                "absent": [n for n, b in NODE_BITS.items() if absent & b],
                "missed_deadlines": int(v.get("MissedDeadlines", 0)),
                "e2e_bad_total": int(v.get("E2eBadTotal", 0)), "rx_dropped": int(v.get("RxDropped", 0)),
                "rx_unknown": int(v.get("RxUnknown", 0)), "tx_failed": int(v.get("TxFailed", 0)),
                "nodes": {n: {"age_ms": _ms(v.get("MasterAge" if n == "master" else "SlaveAge")),
                              "age_cycles": int(v.get("MasterAgeCycles" if n == "master" else "SlaveAgeCycles", 0)),
                              "enabled": bool(int(v.get("MasterEnabled" if n == "master" else "SlaveEnabled", 0))),
                              "echo_fresh": bool(int(v.get("MasterEchoFresh" if n == "master" else "SlaveEchoFresh",
                                                           0))),
                              "limited": bool(int(v.get("MasterLimited" if n == "master" else "SlaveLimited", 0))),
                              "absent": bool(absent & b)} for n, b in NODE_BITS.items()},
                "chain_closed": bool(int(v.get("ChainClosed", 0))),
                "wake_latency_max_us": _us(v.get("WakeLatencyMax")), "compute_max_us": _us(v.get("ComputeMax")),
            })
        if p1 is not None:
            out["auth_bad"] = {"master": int(p1.get("AuthBadMaster", 0)), "slave": int(p1.get("AuthBadSlave", 0)),
                               "console": int(p1.get("AuthBadConsole", 0))}
            out["profile"] = int(p1.get("Profile", 0))
        return out

    def _bus_load(self) -> dict:
        out = {}
        for iface, busy in self.bus_bits.items():
            span = self.bus_last_t[iface] - self.bus_first_t[iface]
            out[iface] = busy / span if span > 0.5 else None
        return out

    def take_updates(self, since_event: int, since_point: int) -> tuple:
        """(snapshot, events after serial since_event, points after since_point, new point serial)."""
        with self.lock:
            self._flush_if_old()
            evs = [e for e in self.events if e["serial"] > since_event]
            n = min(self._point_serial - since_point, len(self._points))
            pts = [self._points[i] for i in range(len(self._points) - n, len(self._points))]  # the newest n
            return self._snapshot(), evs, pts, self._point_serial

    def _flush_if_old(self):
        """A bucket whose time is over is sent even when no later sample closed it."""
        if self._bucket is not None and self.newest_t is not None and \
                self.newest_t >= (self._bucket[0] + 1) * self.bucket_s:
            self._flush_bucket()
            self._bucket = None

    def wait(self, version: int, timeout: float) -> int:
        with self.lock:
            if self.version == version:
                self.changed.wait(timeout)
            return self.version


def _ms(x):
    return None if x is None or not math.isfinite(x) else round(x * 1000.0, 3)


def _us(x):
    return None if x is None or not math.isfinite(x) else round(x * 1e6, 1)
