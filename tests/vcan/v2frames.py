"""Frames v2 for the vcan tests, from the project's DBC (DESIGN.md "Frames v2").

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

StatusWatch reads BOX_STATUS from a python-can bus, verifies its MAC and keeps
the last page 0 and page 1 (Session, the consoles' Seq); every helper counts in
box cycles.

Authentication (DESIGN.md "Security profile"), mirroring firmware/include/cutbox/auth.h and
firmware/src/auth.cc byte for byte, with python3-cryptography's AES-CMAC:
    MAC = AES-128-CMAC(K, data ID (2 bytes LE) || freshness (8 bytes LE) ||
          bytes 2 .. len-9 of the frame)[:8], written at bytes len-8 .. len-1;
          the CRC is computed afterwards, over the whole frame;
    session keys (NIST SP 800-108 counter mode, PRF AES-CMAC, one block):
          CMAC(K_link, 0x01 || "cutbox session" || 0x00 || link || Session (8 LE)
          [|| Nonce (8 LE), node links] || 0x00 0x80);
    freshness: OPERATOR_CMD console << 16 | Seq; BOX_STATUS and commands the
          box's 64-bit cycle; states their EchoCycle's; KEY_HELLO / KEY_SESSION
          the Nonce.
TEST_KEYS are the public TEST keys of drivers/key_store.cc (key ID 1), the ones
the harness's daemon (--emulator), simulators and console run on:

    key = console_key(session)                       # KDF(K_console, Session)
    data = codec.operator("ENGAGE", "T", seq=7, session=session, key=key)   # sealed
    data = codec.operator("ENGAGE", "T", seq=7, session=session)            # MAC 0: a forgery
    codec.mac_ok("BOX_STATUS", data, key, cycle)
    node = NodeEnd(codec, "master", nonce)   # a test playing a node: KEY_HELLO, KEY_SESSION, sealed states
tests/tools/v2frames_mac_test.py checks every one of these against the C++
implementation (tests/tools/seal_vectors.cc), without CAN.
"""

from __future__ import annotations

import binascii
import os
import struct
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


# ----------------------------------------------------------------- authentication

LINKS = {"master": 0, "slave": 1, "console": 2}
# drivers/key_store.cc kTestKeys: fixed, public, named as such (never a secret).
TEST_KEYS = {"master": b"TEST-KEY-master!", "slave": b"TEST-KEY-slave!!", "console": b"TEST-KEY-console"}
TEST_KEY_ID = 1
KDF_LABEL = b"cutbox session"
MAC_BYTES = 8


def cmac(key: bytes, msg: bytes) -> bytes:
    """The full 16-byte AES-128-CMAC (NIST SP 800-38B, RFC 4493) of msg."""
    from cryptography.hazmat.primitives import cmac as _cmac  # python3-cryptography
    from cryptography.hazmat.primitives.ciphers import algorithms

    c = _cmac.CMAC(algorithms.AES(bytes(key)))
    c.update(bytes(msg))
    return c.finalize()


def session_key(long_key: bytes, link: str, session: int, nonce: int | None = None) -> bytes:
    """auth::install_session_key: a node link with its Nonce, the console link without."""
    ctx = bytes([LINKS[link]]) + struct.pack("<Q", session & (2**64 - 1))
    if nonce is not None:
        ctx += struct.pack("<Q", nonce & (2**64 - 1))
    return cmac(long_key, b"\x01" + KDF_LABEL + b"\x00" + ctx + b"\x00\x80")


def console_key(session: int, long_key: bytes = TEST_KEYS["console"]) -> bytes:
    """KDF(K_console, link || Session): OPERATOR_CMD of every console and BOX_STATUS on every bus."""
    return session_key(long_key, "console", session)


def node_key(role: str, session: int, nonce: int, long_key: bytes | None = None) -> bytes:
    """KDF(K_link, link || Session || Nonce): a node link's commands and states."""
    return session_key(TEST_KEYS[role] if long_key is None else long_key, role, session, nonce)


def operator_freshness(console: int, seq: int) -> int:
    return ((console & 0xFF) << 16) | (seq & 0xFFFF)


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

    def mac(self, name: str, data: bytes, key: bytes, freshness: int) -> bytes:
        """The 8 MAC bytes of a frame of `name` under `key` and `freshness` (auth::frame_mac)."""
        m = self.layout(name)
        msg = struct.pack("<HQ", m.data_id, freshness & (2**64 - 1)) + bytes(data[2:m.length - MAC_BYTES])
        return cmac(key, msg)[:MAC_BYTES]

    def seal(self, name: str, data: bytes, key: bytes, freshness: int) -> bytes:
        """The frame with its MAC filled and its CRC recomputed (auth::seal)."""
        m = self.layout(name)
        d = bytearray(data[:m.length])
        d[m.length - MAC_BYTES:m.length] = self.mac(name, d, key, freshness)
        return self.recrc(name, bytes(d))

    def mac_ok(self, name: str, data: bytes, key: bytes, freshness: int) -> bool:
        m = self.layout(name)
        return len(data) >= m.length and bytes(data[m.length - MAC_BYTES:m.length]) == self.mac(name, data, key,
                                                                                                  freshness)

    def set_signals(self, name: str, data: bytes, values: dict) -> bytes:
        """The frame with the given signals (physical values) replaced, the others kept; the CRC recomputed
        (the MAC is not: a frame changed so is a forgery unless sealed again)."""
        m = self.layout(name)
        word = int.from_bytes(bytes(data[:m.length]), "little")
        for k, v in values.items():
            s = m.signal(k)
            raw = int(round((v - s.offset) / s.factor))
            mask = ((1 << s.length) - 1) << s.start_bit
            word = (word & ~mask) | ((raw << s.start_bit) & mask)
        return self.recrc(name, word.to_bytes(m.length, "little"))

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
                 counter: int = 0, key: bytes | None = None) -> bytes:
        """OPERATOR_CMD; sealed under `key` (console_key(session) for a proper request), else its MAC is 0
        (what a sender without the console key can make: a forgery)."""
        data = self.encode("OPERATOR_CMD", {"Request": REQUESTS[request], "Mode": MODES.get(mode, 0),
                                            "ConsoleId": console, "Seq": seq & 0xFFFF,
                                            "SessionLo": session & 0xFFFFFFFF,
                                            "SessionHi": (session >> 32) & 0xFFFFFFFF}, counter)
        if key is None:
            return data
        return self.seal("OPERATOR_CMD", data, key, operator_freshness(console, seq))

    def request(self, request: str, session: int, mode: str = "", console: int = 0, seq: int = 0,
                counter: int = 0, long_key: bytes = TEST_KEYS["console"]) -> bytes:
        """A proper request: OPERATOR_CMD sealed under the console key of `session`."""
        return self.operator(request, mode, console, seq, session, counter, key=console_key(session, long_key))


class NodeEnd:
    """The far end of a node link, for a test that plays the node (the real one
    stopped): KEY_HELLO_<ROLE> sealed under the long-term key (freshness the
    Nonce), KEY_SESSION adopted only when intact, for this link, key ID and
    Nonce, and its MAC verifies; then states sealed under the session key
    KDF(K_link, link || Session || Nonce), freshness the 64-bit cycle answered."""

    def __init__(self, codec: Codec, role: str, nonce: int, long_key: bytes | None = None,
                 key_id: int = TEST_KEY_ID):
        self.codec, self.role, self.nonce, self.key_id = codec, role, nonce & (2**64 - 1), key_id
        self.long_key = TEST_KEYS[role] if long_key is None else long_key
        self.hello_name = f"KEY_HELLO_{role.upper()}"
        self.state_name = f"{role.upper()}_STATE"
        self.key = None
        self.session = None
        self.cycle_hi = None

    def hello(self, counter: int = 0) -> bytes:
        data = self.codec.encode(self.hello_name, {"Link": LINKS[self.role], "KeyId": self.key_id,
                                                   "NonceLo": self.nonce & 0xFFFFFFFF,
                                                   "NonceHi": self.nonce >> 32}, counter)
        return self.codec.seal(self.hello_name, data, self.long_key, self.nonce)

    def adopt(self, data: bytes) -> bool:
        if not self.codec.crc_ok("KEY_SESSION", data):
            return False
        v = self.codec.decode("KEY_SESSION", data)
        nonce = (int(v["NonceHi"]) << 32) | int(v["NonceLo"])
        if int(v["Link"]) != LINKS[self.role] or int(v["KeyId"]) != self.key_id or nonce != self.nonce:
            return False
        if not self.codec.mac_ok("KEY_SESSION", data, self.long_key, self.nonce):
            return False
        self.session = (int(v["SessionHi"]) << 32) | int(v["SessionLo"])
        self.cycle_hi = int(v["CycleHi"])
        self.key = session_key(self.long_key, self.role, self.session, self.nonce)
        return True

    def seal_state(self, data: bytes, echo64: int) -> bytes:
        """A state frame of this node sealed under its session key (adopt() first)."""
        if self.key is None:
            raise RuntimeError(f"{self.role}: no session key (no KEY_SESSION adopted)")
        return self.codec.seal(self.state_name, data, self.key, echo64)

    def key_up(self, tx_bus, rx_bus, timeout: float = 15.0) -> bool:
        """Sends KEY_HELLO every 50 ms on tx_bus until a KEY_SESSION on rx_bus (python-can,
        filtered to KEY_SESSION or not) is adopted, or `timeout` s pass."""
        ks = self.codec.can_id("KEY_SESSION")
        end = time.monotonic() + timeout
        counter = 0
        while time.monotonic() < end:
            send(tx_bus, self.codec.can_id(self.hello_name), self.hello(counter))
            counter += 1
            t = time.monotonic() + 0.05
            while time.monotonic() < t:
                m = rx_bus.recv(timeout=max(0.0, t - time.monotonic()))
                if m is not None and m.arbitration_id == ks and self.adopt(bytes(m.data)):
                    return True
        return False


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
    to `timeout` s for the next frame) and keeps the last of each page.

    Every intact frame's MAC is checked under the console key (long-term
    `console_long_key`, default the TEST key) of the Session of the last page 1
    that verified, freshness the box's cycle (the daemon's starts at 0: the
    high word is 0 here). A page 1 vouches for its own Session (its key is
    derived from it and the frame verified under it). Frames that fail are
    counted (mac_failed) and never returned; page 0 frames before any verified
    page 1 are returned with "MacOk" None (unverified, counted in mac_unverified);
    the others carry "MacOk" True."""

    def __init__(self, bus, codec: Codec, console_long_key: bytes = TEST_KEYS["console"]):
        self.bus = bus
        self.codec = codec
        self.status_id = codec.can_id("BOX_STATUS")
        self.page0 = None
        self.page1 = None
        self.frames = 0
        self.long_key = console_long_key
        self.session = None
        self.key = None
        self.mac_verified = 0
        self.mac_failed = 0
        self.mac_unverified = 0

    def _judge(self, data: bytes, v: dict):
        """True (verified), False (failed) or None (no verified Session yet)."""
        cycle = int(v["Cycle"])
        if v["Page"] == 1:
            s = session_of(v)
            key = self.key if s == self.session else console_key(s, self.long_key)
            if self.codec.mac_ok("BOX_STATUS", data, key, cycle):
                self.session, self.key = s, key
                return True
            return False
        if self.key is None:
            return None
        return self.codec.mac_ok("BOX_STATUS", data, self.key, cycle)

    def mac_summary(self) -> str:
        return (f"BOX_STATUS MAC (console key, python3-cryptography): {self.mac_verified} verified, "
                f"{self.mac_failed} failed, {self.mac_unverified} read before a verified page 1")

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
            ok = self._judge(data, v)
            if ok is False:
                self.mac_failed += 1
                if left <= 0:
                    return None
                continue
            if ok:
                self.mac_verified += 1
            else:
                self.mac_unverified += 1
            v["MacOk"] = ok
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
