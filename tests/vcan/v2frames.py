"""Frames v2 for the vcan tests, from the project's DBC (issue 10).

The layout comes from config/cutbox.dbc (printed from the protocol table,
firmware/src/protocol.cc) through host_tools/analysis/cutbox_analysis/canlog.py,
so the tests know no bit position of their own:

    codec = Codec()
    data = codec.encode("OPERATOR_CMD", {"Request": 1, "Mode": 1, "Seq": 7,
                                         "SessionLo": lo, "SessionHi": hi}, counter=3)
    v = codec.decode("BOX_STATUS", data)     # only the signals of the frame's page
    codec.recrc("MASTER_STATE", data, counter=k)  # a recorded frame with a new counter

E2E (protocol.h): bytes 0-1 CRC-16/CCITT-FALSE (binascii.crc_hqx with init
0xFFFF) over bytes 2..len-1 followed by the 16-bit data ID, low byte first
(0xCB00 + the message's index); byte 2 the alive counter.

StatusWatch reads BOX_STATUS from a python-can bus and keeps the last page 0
and page 1 (Session, the consoles' Seq); every helper counts in box cycles.
"""

from __future__ import annotations

import binascii
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "host_tools", "analysis"))

from cutbox_analysis import canlog  # noqa: E402

DBC = os.path.join(REPO, "config", "cutbox.dbc")

STATES = {0: "BOOT", 1: "IDLE", 2: "ENGAGE", 3: "ACTIVE", 4: "FAULT"}
MODES = {"T": 1, "U": 2, "C": 3}
REQUESTS = {"ENGAGE": 1, "DISENGAGE": 2, "RESET": 3}


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


class Codec:
    def __init__(self, dbc: str = DBC):
        self.db = canlog.Database(dbc)
        self.values = {}  # (message, signal) -> {value: name}
        with open(dbc, encoding="utf-8") as f:
            ids = {}
            for line in f:
                if line.startswith("BO_ "):
                    parts = line.split()
                    ids[int(parts[1])] = parts[2].rstrip(":")
                elif line.startswith("VAL_ "):
                    head, *rest = line.split('"')
                    h = head.split()
                    msg = ids.get(int(h[1]))
                    nums = [h[3]] + [p.strip() for p in rest[1::2]]
                    self.values[(msg, h[2])] = {int(n): name for n, name in zip(nums, rest[0::2]) if
                                               n.strip().lstrip("-").isdigit()}

    def layout(self, name: str):
        return self.db.message(name)

    def can_id(self, name: str) -> int:
        return self.layout(name).can_id

    def length(self, name: str) -> int:
        return self.layout(name).length

    def name_of(self, message: str, signal: str, value) -> str:
        return self.values.get((message, signal), {}).get(int(value), str(int(value)))

    def event_name(self, v) -> str:
        return self.name_of("BOX_STATUS", "Event", v)

    def fault_name(self, v) -> str:
        return self.name_of("BOX_STATUS", "FaultCode", v)

    def value_of(self, message: str, signal: str, name: str) -> int:
        for v, n in self.values.get((message, signal), {}).items():
            if n == name:
                return v
        raise KeyError(f"{message}.{signal} has no value {name}")

    @staticmethod
    def _raw(data: bytes, sig) -> int:
        word = int.from_bytes(data, "little")
        raw = (word >> sig.start_bit) & ((1 << sig.length) - 1)
        if sig.signed and raw >> (sig.length - 1):
            raw -= 1 << sig.length
        return raw

    def decode(self, name: str, data: bytes) -> dict:
        """Physical values of the signals in this frame (a multiplexed message: its page's and the common ones)."""
        m = self.layout(name)
        sel = m.selector
        page = self._raw(data, sel) if sel is not None else None
        out = {}
        for s in m.signals:
            if isinstance(s.mux, int) and s.mux != page:
                continue
            raw = self._raw(data, s)
            out[s.name] = raw * s.factor + s.offset if (s.factor != 1.0 or s.offset != 0.0) else raw
        return out

    def crc_ok(self, name: str, data: bytes) -> bool:
        m = self.layout(name)
        return len(data) == m.length and int.from_bytes(data[0:2], "little") == self._crc(m, data)

    @staticmethod
    def _crc(m, data: bytes) -> int:
        return crc16(bytes(data[2:m.length]) + bytes([m.data_id & 0xFF, m.data_id >> 8]))

    def recrc(self, name: str, data: bytes, counter: int | None = None) -> bytes:
        """The frame with its alive counter set (when given) and the CRC recomputed."""
        m = self.layout(name)
        d = bytearray(data[:m.length])
        if counter is not None:
            d[2] = counter & 0xFF
        c = self._crc(m, d)
        d[0], d[1] = c & 0xFF, c >> 8
        return bytes(d)

    def encode(self, name: str, values: dict, counter: int = 0) -> bytes:
        """A frame of `name` with the given physical values (the others 0), counter and CRC."""
        m = self.layout(name)
        word = 0
        for k, v in values.items():
            s = m.signal(k)
            raw = int(round((v - s.offset) / s.factor))
            word |= (raw & ((1 << s.length) - 1)) << s.start_bit
        d = bytearray(word.to_bytes(m.length, "little"))
        return self.recrc(name, bytes(d), counter)

    def operator(self, request: str, mode: str = "", console: int = 0, seq: int = 0, session: int = 0,
                 counter: int = 0) -> bytes:
        return self.encode("OPERATOR_CMD", {"Request": REQUESTS[request], "Mode": MODES.get(mode, 0),
                                            "ConsoleId": console, "Seq": seq & 0xFFFF,
                                            "SessionLo": session & 0xFFFFFFFF,
                                            "SessionHi": (session >> 32) & 0xFFFFFFFF}, counter)


def session_of(page1: dict) -> int:
    return (int(page1["SessionHi"]) << 32) | int(page1["SessionLo"])


def page0s(frames):
    """The BOX_STATUS frames of page 0 (the supervisor's fields)."""
    return [f for f in frames if f["Page"] == 0]


def page1s(frames):
    """The BOX_STATUS frames of page 1 (Session, consoles' Seq)."""
    return [f for f in frames if f["Page"] == 1]


def serial_diff(a, b) -> int:
    """a - b in 32-bit serial arithmetic (box cycles, RFC 1982)."""
    d = (int(a) - int(b)) % (1 << 32)
    return d - (1 << 32) if d >= 1 << 31 else d


class StatusWatch:
    """BOX_STATUS on one python-can bus: read() takes what is queued (or waits up
    to `timeout` s for the next frame) and keeps the last of each page."""

    def __init__(self, bus, codec: Codec):
        self.bus = bus
        self.codec = codec
        self.status_id = codec.can_id("BOX_STATUS")
        self.page0 = None
        self.page1 = None
        self.frames = 0

    def read(self, timeout: float = 0.5):
        """One BOX_STATUS (decoded, with "Page"), or None after `timeout`."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            msg = self.bus.recv(timeout=max(0.0, left))
            if msg is None:
                return None
            if msg.arbitration_id != self.status_id or msg.is_extended_id or not msg.is_fd:
                if left <= 0:
                    return None
                continue
            data = bytes(msg.data)
            if not self.codec.crc_ok("BOX_STATUS", data):
                continue
            v = self.codec.decode("BOX_STATUS", data)
            self.frames += 1
            if v["Page"] == 0:
                self.page0 = v
            elif v["Page"] == 1:
                self.page1 = v
            return v

    def wait(self, pred, cycles: int, what: str = ""):
        """Reads status frames until pred(frame) holds (returns the frame) or the
        box's Cycle advanced by `cycles` (returns None). A stopped box ends it too
        (no frame for 10 s)."""
        first = None
        while True:
            v = self.read(timeout=10.0)
            if v is None:
                return None
            if first is None:
                first = int(v["Cycle"])
            if pred(v):
                return v
            if (int(v["Cycle"]) - first) % (1 << 32) >= cycles:
                return None

    def wait_page1(self, cycles: int = 200):
        return self.wait(lambda v: v["Page"] == 1, cycles)

    def wait_page0(self, cycles: int = 50):
        return self.wait(lambda v: v["Page"] == 0, cycles)

    def drain(self):
        """Drops what is queued (frames older than now)."""
        while self.bus.recv(timeout=0.0) is not None:
            pass


# ----------------------------------------------------------------- test helpers

class Report:
    """ok/FAIL lines and measures, the way bus_check.py prints them."""

    def __init__(self, name: str):
        self.name = name
        self.failures = []
        self.measures = []

    def check(self, cond, what: str) -> bool:
        print(f"{self.name}: {'ok' if cond else 'FAIL'}: {what}", flush=True)
        if not cond:
            self.failures.append(what)
        return bool(cond)

    def measure(self, what: str):
        self.measures.append(what)
        print(f"{self.name}: measure: {what}", flush=True)

    def log(self, what: str):
        print(f"{self.name}: {what}", flush=True)

    def done(self) -> int:
        if self.failures:
            print(f"{self.name}: {len(self.failures)} check(s) failed; first: {self.failures[0]}", file=sys.stderr,
                  flush=True)
            return 1
        print(f"{self.name}: all checks passed", flush=True)
        return 0


def open_bus(channel: str, ids=None):
    """A python-can SocketCAN FD bus, optionally filtered to exact 11-bit IDs."""
    import can  # python3-can

    filters = None if ids is None else [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ids]
    return can.Bus(interface="socketcan", channel=channel, fd=True, can_filters=filters)


def send(bus, can_id: int, data: bytes):
    import can

    bus.send(can.Message(arbitration_id=can_id, is_extended_id=False, is_fd=True, bitrate_switch=True, data=data))


def console(bin_dir: str, state_file: str, *args, iface: str = "vcan0", timeout: float = 60.0):
    """cutbox-console ... --json: (exit code, the JSON object or None, stderr)."""
    import json
    import subprocess

    cmd = [f"{bin_dir}/cutbox-console", "--if", iface, "--state-file", state_file, *args, "--json"]
    if "--timeout" not in args:
        cmd += ["--timeout", str(timeout)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    try:
        doc = json.loads(p.stdout.strip().splitlines()[-1]) if p.stdout.strip() else None
    except (ValueError, IndexError):
        doc = None
    return p.returncode, doc, p.stderr.strip()
