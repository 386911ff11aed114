"""config/cutbox.dbc against the firmware codec, read by an independent DBC reader.

cutbox-frames encodes seeded random physical values of every message with the
firmware codec (candump -L lines on stdout, the values asked for in a JSON
sidecar). Debian's python3-canmatrix (0.9.5) loads the committed DBC and
decodes every frame; each signal must come back within one quantization step
(its factor), "not available" (JSON null) must be the raw value the DBC names
"NA", and the E2E CRC is recomputed here from the DBC's E2EDataId attribute
with binascii.crc_hqx (CRC-16/CCITT-FALSE when started at 0xFFFF).

Multiplexed messages (BOX_STATUS by Page, BOX_TRACE by TareSel): canmatrix
reads "SG_ Page M :" as signal.multiplex == 'Multiplexor' (is_multiplexer)
and "SG_ Name m1 :" as signal.multiplex == 1 (mux_val 1); Frame.decode returns
the signals of every frame plus those of the frame's page only. The generic
frames of cutbox-frames cycle through every page (and BOX_STATUS page 2, which
has no page signals) and list only the signals of the frame's page: the sets
must be equal. The typed frames (node_codec.h: what Box, the nodes and the
console send) carry named view fields, mapped here to DBC signals by this
test, not by the code under test (e.g. session = SessionLo + SessionHi << 32).

canmatrix 0.9.5 API used: canmatrix.formats.loadp_flat(path) -> CanMatrix;
db.frame_by_id(canmatrix.ArbitrationId(id)); frame.decode(bytes) -> {name:
DecodedSignal(raw_value, signal)}; signal.raw2phys(raw) -> Decimal; factor,
min, max are Decimal. It sets frame.is_fd from VFrameFormat "..._FD"
(frame.cycle_time from GenMsgCycleTime). It does NOT parse the global
`BA_ "BusType" "CAN FD";` (its regex refuses the space), so that one is checked
on the text.

Environment: CUTBOX_BIN_DIR (cutbox-frames), CUTBOX_SOURCE_DIR (config/cutbox.dbc).
Run with Debian's /usr/bin/python3 (python3-canmatrix).
"""

import binascii
import json
import logging
import math
import os
import re
import subprocess
import tempfile
import unittest

logging.disable(logging.WARNING)  # canmatrix logs "ldf is not supported" at import

import canmatrix  # noqa: E402
import canmatrix.formats  # noqa: E402

SOURCE_DIR = os.environ.get("CUTBOX_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
BIN_DIR = os.environ.get("CUTBOX_BIN_DIR", os.path.join(SOURCE_DIR, "build", "bin"))
DBC = os.path.join(SOURCE_DIR, "config", "cutbox.dbc")
FRAMES = os.path.join(BIN_DIR, "cutbox-frames")

CANDUMP_FD = re.compile(r"^\((\d+)\.(\d{6})\) (\w+) ([0-9A-F]{3})##([0-9A-F])([0-9A-F]*)$")

# Expected from the protocol (DESIGN.md "Frames v2", docs/device_contract.md), not
# from the DBC: ID -> (name, length, GenMsgCycleTime ms).
EXPECTED = {
    0x100: ("MASTER_CMD", 32, 1),
    0x101: ("SLAVE_CMD", 32, 1),
    0x110: ("MASTER_STATE", 64, 1),
    0x111: ("SLAVE_STATE", 64, 1),
    0x120: ("OPERATOR_CMD", 24, 0),
    0x130: ("BOX_STATUS", 64, 10),
    0x140: ("BOX_TRACE", 64, 0),
    0x150: ("KEY_HELLO_MASTER", 24, 0),
    0x151: ("KEY_HELLO_SLAVE", 24, 0),
    0x152: ("KEY_HELLO_CONSOLE", 24, 0),
    0x158: ("KEY_SESSION", 32, 0),
}

# Multiplexed messages: name -> (selector, {page: signals of that page only}).
MULTIPLEXED = {
    "BOX_STATUS": ("Page", {
        0: {"Event", "FaultSub", "AbsentNodes", "LimitFlags", "FaultCycle", "MissedDeadlines", "MasterAge",
            "SlaveAge", "E2eBadTotal", "WakeLatencyMax", "WakeLatencyAvg", "ComputeMax", "ModeChangeIgnored",
            "RxUnknown", "TxFailed", "MasterAgeCycles", "SlaveAgeCycles", "MasterEnabled", "SlaveEnabled",
            "ChainClosed", "MasterLimited", "SlaveLimited", "ForeignSender", "MasterEchoFresh", "SlaveEchoFresh",
            "RxDropped", "ForeignId", "RxWrongBus", "BlockedBy"},
        1: {"Seq0", "Seq1", "Seq2", "Seq3", "SeqValid", "Profile", "SessionLo", "SessionHi", "MasterKeyId",
            "SlaveKeyId", "ConsoleKeyId", "AuthBadMaster", "AuthBadSlave", "AuthBadConsole", "NotKeyed", "TareFx",
            "TareFy", "TareFz", "TareMz"},
    }),
    "BOX_TRACE": ("TareSel", {0: {"TareBiasFx"}, 1: {"TareBiasFy"}, 2: {"TareBiasFz"}, 3: {"TareBiasMz"}}),
}

# Typed frames: view field -> DBC signal(s), per message (and page). A list
# field maps element-wise; None skips an element (tau_c z: not carried).
VEC = {"pose": ("Px", "Py", "Pz", "Yaw"), "vel": ("Vx", "Vy", "Vz", "YawRate")}
TYPED = {
    "BOX_STATUS": {
        "page": "Page", "state": "State", "mode": "Mode", "phase": "Phase", "fault": "FaultCode", "cycle": "Cycle",
        "event": "Event", "fault_sub": "FaultSub", "absent_mask": "AbsentNodes", "limit_flags": "LimitFlags",
        "fault_cycle": "FaultCycle", "missed_deadlines": "MissedDeadlines", "master_age_s": "MasterAge",
        "slave_age_s": "SlaveAge", "e2e_bad_total": "E2eBadTotal", "mode_change_ignored": "ModeChangeIgnored",
        "rx_unknown": "RxUnknown", "tx_failed": "TxFailed", "master_age_cycles": "MasterAgeCycles",
        "slave_age_cycles": "SlaveAgeCycles", "master_enabled": "MasterEnabled", "slave_enabled": "SlaveEnabled",
        "chain_closed": "ChainClosed", "master_limited": "MasterLimited", "slave_limited": "SlaveLimited",
        "foreign_sender": "ForeignSender", "master_echo_fresh": "MasterEchoFresh",
        "slave_echo_fresh": "SlaveEchoFresh", "rx_dropped": "RxDropped", "foreign_id": "ForeignId",
        "rx_wrong_bus": "RxWrongBus", "blocked_by": "BlockedBy",
        "console_seq": ("Seq0", "Seq1", "Seq2", "Seq3"), "console_seq_valid": "SeqValid", "profile": "Profile",
        "master_key_id": "MasterKeyId", "slave_key_id": "SlaveKeyId", "console_key_id": "ConsoleKeyId",
        "auth_bad_master": "AuthBadMaster", "auth_bad_slave": "AuthBadSlave",
        "auth_bad_console": "AuthBadConsole", "not_keyed": "NotKeyed",
        "tare_bias": ("TareFx", "TareFy", "TareFz", "TareMz"),
    },
    "BOX_TRACE": {
        "cycle": "Cycle", "p_sd": ("PsdX", "PsdY", "PsdZ", "PsdYaw"), "tau_c": ("TauCx", "TauCy", None, "TauCMz"),
        "d_tot": "Dtot", "pivot": "Pivot", "ramp": "Ramp", "master_cmd": ("FmX", "FmY", "FmZ", "MmZ"),
        "tare_sel": "TareSel",
    },
    "OPERATOR_CMD": {"request": "Request", "mode": "Mode", "console": "ConsoleId", "arg": "Arg", "seq": "Seq"},
    "MASTER_STATE": dict(VEC, deadman="Deadman", node_fault="NodeFault", enabled="Enabled", limited="Limited",
                         buttons="Buttons", node_fault_code="NodeFaultCode", echo_cycle="EchoCycle"),
    "SLAVE_STATE": dict(VEC, deadman="Deadman", node_fault="NodeFault", enabled="Enabled", limited="Limited",
                        buttons="Buttons", node_fault_code="NodeFaultCode", echo_cycle="EchoCycle",
                        wrench=("Fex", "Fey", "Fez", "Mez"), chain_closed="ChainClosed"),
}
TARE_BIAS = ("TareBiasFx", "TareBiasFy", "TareBiasFz", "TareBiasMz")


def e2e_crc(data, data_id):
    """CRC-16/CCITT-FALSE over bytes 2.. then the data ID, low byte first."""
    return binascii.crc_hqx(bytes(data[2:]) + bytes([data_id & 0xFF, data_id >> 8]), 0xFFFF)


def run_frames(seed, per_message, typed=20):
    with tempfile.TemporaryDirectory() as tmp:
        side = os.path.join(tmp, "frames.json")
        out = subprocess.run([FRAMES, "--seed", str(seed), "--per-message", str(per_message), "--typed", str(typed),
                              "--json", side], check=True, capture_output=True, text=True).stdout
        with open(side, encoding="ascii") as f:
            sidecar = json.load(f)
    return out.splitlines(), sidecar["frames"]


def parse_candump(line):
    m = CANDUMP_FD.match(line)
    if m is None:
        raise AssertionError(f"not a candump -L CAN FD line: {line!r}")
    data = bytes.fromhex(m.group(6))
    return int(m.group(4), 16), int(m.group(5), 16), data


def frame_problem(db, line, rec):
    """(canmatrix frame, bytes, decoded) of one line, or (None, problem text)."""
    can_id, flags, data = parse_candump(line)
    frame = db.frame_by_id(canmatrix.ArbitrationId(can_id))
    if frame is None:
        return None, f"{line}: ID 0x{can_id:03X} not in the DBC"
    if not frame.is_fd or frame.size != len(data) or rec["len"] != len(data) or flags & 1 != 1:
        return None, f"{rec['name']}: fd={frame.is_fd} dbc len {frame.size}, frame len {len(data)}, flags {flags}"
    decoded = frame.decode(data)
    data_id = int(frame.attributes.get("E2EDataId", -1))
    if e2e_crc(data, data_id) != decoded["E2E_CRC"].raw_value:
        return None, f"{rec['name']}[{rec['index']}]: E2E CRC does not match data ID {data_id:#x}"
    return (frame, data, decoded), None


def mismatches(db, lines, frames):
    """Every disagreement between the DBC decode and the generic frames' values, as text."""
    problems = []
    for line, rec in zip(lines, frames):
        if "values" not in rec:
            continue
        got, problem = frame_problem(db, line, rec)
        if problem:
            problems.append(problem)
            continue
        _, _, decoded = got
        if set(decoded) != set(rec["values"]):
            problems.append(f"{rec['name']}[{rec['index']}] page {rec['page']}: DBC signals {sorted(decoded)} != "
                            f"codec signals {sorted(rec['values'])}")
            continue
        for name, want in rec["values"].items():
            d = decoded[name]
            sig = d.signal
            if want is None:
                na = [raw for raw, text in sig.values.items() if text == "NA"]
                if na != [d.raw_value]:
                    problems.append(f"{rec['name']}.{name}: NaN encoded, raw {d.raw_value}, DBC NA {na}")
                continue
            got = float(d.phys_value)
            step = float(sig.factor)
            if not math.isfinite(got) or abs(got - want) > step * (1 + 1e-9):
                problems.append(f"{rec['name']}[{rec['index']}].{name}: encoded {want!r}, DBC decodes {got!r} "
                                f"(raw {d.raw_value}, step {step})")
    return problems


def typed_expectations(rec):
    """{DBC signal: value} that the typed frame's view fields must decode to."""
    mapping = TYPED[rec["name"]]
    want = {}
    for field, value in rec["typed"].items():
        if field == "session":
            want["SessionLo"] = value & 0xFFFFFFFF
            want["SessionHi"] = value >> 32
        elif field == "tare_bias" and rec["name"] == "BOX_TRACE":
            sel = rec["typed"]["tare_sel"]
            want[TARE_BIAS[sel]] = value[sel]  # one component per frame
        elif isinstance(value, list):
            for sig, v in zip(mapping[field], value):
                if sig is not None:
                    want[sig] = v
        else:
            want[mapping[field]] = value
    return want


def typed_mismatches(db, lines, frames):
    """Every disagreement between the DBC decode and the typed frames' view fields."""
    problems = []
    for line, rec in zip(lines, frames):
        if "typed" not in rec:
            continue
        got, problem = frame_problem(db, line, rec)
        if problem:
            problems.append(problem)
            continue
        _, _, decoded = got
        where = f"{rec['name']}[{rec['index']}] page {rec['page']}"
        for name, want in typed_expectations(rec).items():
            if name not in decoded:
                problems.append(f"{where}: {name} not decoded (DBC signals {sorted(decoded)})")
                continue
            d = decoded[name]
            got_v = float(d.phys_value)
            tol = float(d.signal.factor) / 2 * (1 + 1e-9)
            if abs(got_v - want) > tol:
                problems.append(f"{where}.{name}: view {want!r}, DBC decodes {got_v!r} (raw {d.raw_value})")
        for mac in ("MacLo", "MacHi"):
            if mac in decoded and decoded[mac].raw_value != 0:
                problems.append(f"{where}.{mac}: {decoded[mac].raw_value}, expected 0 (not authenticated)")
    return problems


class DbcAgainstCodec(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.db = canmatrix.formats.loadp_flat(DBC)
        cls.lines, cls.frames = run_frames(seed=20240603, per_message=300)

    def test_crc_reference_is_ccitt_false(self):
        self.assertEqual(binascii.crc_hqx(b"123456789", 0xFFFF), 0x29B1)

    def test_every_message_is_fd_with_its_length_and_cycle_time(self):
        self.assertEqual({f.arbitration_id.id for f in self.db.frames}, set(EXPECTED))
        for f in self.db.frames:
            name, length, cycle = EXPECTED[f.arbitration_id.id]
            with self.subTest(name):
                self.assertEqual(f.name, name)
                self.assertFalse(f.arbitration_id.extended)
                self.assertTrue(f.is_fd)
                self.assertEqual(f.attributes.get("VFrameFormat"), "StandardCAN_FD")
                self.assertEqual(f.size, length)
                self.assertEqual(f.cycle_time, cycle)
                self.assertIn("E2EDataId", f.attributes)

    def test_bus_type_is_can_fd(self):
        with open(DBC, encoding="iso-8859-1") as fh:
            text = fh.read()
        self.assertIn('BA_DEF_ "BusType" STRING;', text)
        self.assertIn('BA_ "BusType" "CAN FD";', text)

    def test_signals_are_little_endian_disjoint_and_inside_the_frame(self):
        # Disjoint within one frame: the signals of every frame and those of
        # one page (pages may reuse each other's bits).
        for f in self.db.frames:
            pages = {s.mux_val for s in f.signals if s.mux_val is not None} or {None}
            for page in pages:
                used = set()
                for s in f.signals:
                    if s.mux_val is not None and s.mux_val != page:
                        continue
                    with self.subTest(f"{f.name}.{s.name} page {page}"):
                        self.assertTrue(s.is_little_endian)
                        bits = set(range(s.start_bit, s.start_bit + s.size))
                        self.assertLessEqual(max(bits), 8 * f.size - 1)
                        self.assertFalse(bits & used, "overlaps another signal")
                        used |= bits

    def test_multiplexing_as_the_protocol_defines_it(self):
        for f in self.db.frames:
            with self.subTest(f.name):
                if f.name not in MULTIPLEXED:
                    self.assertFalse(f.is_multiplexed)
                    self.assertTrue(all(s.mux_val is None for s in f.signals))
                    continue
                selector, pages = MULTIPLEXED[f.name]
                self.assertTrue(f.is_multiplexed)
                self.assertFalse(f.is_complex_multiplexed)
                self.assertEqual(f.get_multiplexer.name, selector)
                self.assertEqual(f.get_multiplexer.multiplex, "Multiplexor")
                self.assertEqual(sorted(f.get_multiplexer_values), sorted(pages))
                for page, names in pages.items():
                    self.assertEqual({s.name for s in f.signals if s.mux_val == page}, names, f"page {page}")
                always = {s.name for s in f.signals if s.mux_val is None and not s.is_multiplexer}
                self.assertIn("Cycle", always)
                self.assertFalse(always & set().union(*pages.values()))
        status = self.db.frame_by_name("BOX_STATUS")
        # Page 0 and page 1 share bits (Event and Seq0 both start at bit 48).
        self.assertEqual(status.signal_by_name("Event").start_bit, status.signal_by_name("Seq0").start_bit)
        trace = self.db.frame_by_name("BOX_TRACE")
        self.assertEqual({trace.signal_by_name(n).start_bit for n in TARE_BIAS}, {264})
        self.assertIsNone(trace.signal_by_name("TauCz"))  # v2: its slot holds TareSel and the tare bias

    def test_candump_lines_cover_every_message_and_page(self):
        self.assertEqual(len(self.lines), len(self.frames))
        ids = {parse_candump(line)[0] for line in self.lines}
        self.assertEqual(ids, set(EXPECTED))
        self.assertTrue(any(v is None for r in self.frames if "values" in r for v in r["values"].values()),
                        "no NA case")
        pages = {(r["name"], r["page"], "values" in r) for r in self.frames if r["page"] is not None}
        want = {("BOX_STATUS", p, k) for p in (0, 1) for k in (True, False)} | {("BOX_STATUS", 2, True)}
        want |= {("BOX_TRACE", p, k) for p in range(4) for k in (True, False)}
        self.assertEqual(pages, want)
        typed = {r["name"] for r in self.frames if "typed" in r}
        self.assertEqual(typed, set(TYPED))

    def test_every_signal_decodes_within_one_step(self):
        problems = mismatches(self.db, self.lines, self.frames)
        self.assertEqual(problems, [], "\n".join(problems[:20]))

    def test_a_page_carries_no_other_page_signal(self):
        # Decoding only a page's signals is canmatrix's rule; here the bytes:
        # an empty page (BOX_STATUS page 2) decodes the common signals alone,
        # and a page-1 frame's bits under page-0 signals are page 1's data.
        seen = set()
        for line, rec in zip(self.lines, self.frames):
            if rec["name"] != "BOX_STATUS":
                continue
            _, _, data = parse_candump(line)
            decoded = self.db.frame_by_name("BOX_STATUS").decode(data)
            names = set(decoded)
            seen.add(rec["page"])
            page0, page1 = MULTIPLEXED["BOX_STATUS"][1][0], MULTIPLEXED["BOX_STATUS"][1][1]
            self.assertEqual(decoded["Page"].raw_value, rec["page"])
            if rec["page"] == 0:
                self.assertTrue(page0 <= names and not page1 & names)
            elif rec["page"] == 1:
                self.assertTrue(page1 <= names and not page0 & names)
            else:
                self.assertFalse((page0 | page1) & names)
        self.assertEqual(seen, {0, 1, 2})

    def test_typed_frames_decode_to_their_view_fields(self):
        # Box's, the nodes' and the console's encoders (node_codec.h) against
        # the DBC, field by field: both status pages (Session from page 1 as
        # SessionLo/SessionHi), each trace tare selector, OPERATOR_CMD's
        # console/Seq/Session, the slave's int24 velocities and ChainClosed.
        problems = typed_mismatches(self.db, self.lines, self.frames)
        self.assertEqual(problems, [], "\n".join(problems[:20]))
        sessions = [r["typed"]["session"] for r in self.frames if "typed" in r and "session" in r["typed"]]
        self.assertTrue(any(s >= 1 << 32 for s in sessions), "no Session with a high word")
        vel = [abs(v) for r in self.frames if r["name"] == "SLAVE_STATE" and "typed" in r for v in r["typed"]["vel"]]
        self.assertGreater(max(vel), 2.0)  # beyond what an int16 at 1e-4 would hold

    def test_the_comparison_catches_a_wrong_dbc(self):
        # The same frames against a DBC whose Px factor is 10x off, whose
        # MASTER_CMD Fx starts one byte later, whose BOX_STATUS Seq0 is on the
        # wrong page and whose trace TareBiasFy is on another selector must
        # fail (a test that cannot fail is a defect).
        with open(DBC, encoding="iso-8859-1") as fh:
            text = fh.read()
        bad = text.replace(" SG_ Px : 96|32@1- (0.0000001,0)", " SG_ Px : 96|32@1- (0.000001,0)", 1)
        bad = bad.replace(" SG_ Fx : 64|32@1-", " SG_ Fx : 72|32@1-", 1)
        bad = bad.replace(" SG_ Seq0 m1 : ", " SG_ Seq0 m0 : ", 1)
        bad = bad.replace(" SG_ TareBiasFy m1 : ", " SG_ TareBiasFy m2 : ", 1)
        self.assertEqual(len([1 for a, b in zip(text.splitlines(), bad.splitlines()) if a != b]), 4)
        db = canmatrix.formats.loads_flat(bad, "dbc")
        problems = mismatches(db, self.lines, self.frames)
        self.assertTrue(any("MASTER_STATE" in p and ".Px" in p for p in problems), problems[:5])
        self.assertTrue(any("MASTER_CMD" in p and ".Fx" in p for p in problems), problems[:5])
        self.assertTrue(any("BOX_STATUS" in p and "page 0" in p and "Seq0" in p for p in problems), problems[:5])
        self.assertTrue(any("BOX_TRACE" in p and "page 2" in p and "TareBiasFy" in p for p in problems), problems[:5])
        typed = typed_mismatches(db, self.lines, self.frames)
        self.assertTrue(any("BOX_TRACE" in p and "TareBiasFy" in p for p in typed), typed[:5])


class CommandLine(unittest.TestCase):
    """cutbox-frames and cutbox-dbc follow rtos_shim/command_line.h."""

    DBC_TOOL = os.path.join(BIN_DIR, "cutbox-dbc")

    def run_tool(self, *args):
        p = subprocess.run(list(args), capture_output=True, text=True, timeout=120)
        return p.returncode, p.stdout, p.stderr

    def test_help_and_version(self):
        for tool, synopsis in ((FRAMES, "usage: cutbox-frames [--seed N]"), (self.DBC_TOOL, "usage: cutbox-dbc ")):
            name = os.path.basename(tool)
            rc, out, err = self.run_tool(tool, "--help")
            self.assertEqual((rc, err), (0, ""))
            self.assertTrue(out.startswith(synopsis), out)
            rc, out, err = self.run_tool(tool, "--version")
            self.assertEqual((rc, err), (0, ""))
            self.assertRegex(out, r"^" + name + r" \S+ \(parameter schema 0x[0-9A-F]{8} v\d+\)\n$")

    def test_usage_errors_exit_2(self):
        for args in ([FRAMES, "--per-message", "2"], [FRAMES, "--typed=100001"], [FRAMES, "--seed", "x"],
                     [FRAMES, "--bogus"], [self.DBC_TOOL, "--check"], [self.DBC_TOOL, "stray"]):
            with self.subTest(args=args[1:]):
                rc, out, err = self.run_tool(*args)
                self.assertEqual((rc, out), (2, ""), err)
                self.assertIn("usage: " + os.path.basename(args[0]), err)

    def test_values_with_an_equals_sign(self):
        with tempfile.TemporaryDirectory() as tmp:
            a, b = os.path.join(tmp, "a.json"), os.path.join(tmp, "b.json")
            ra = self.run_tool(FRAMES, "--seed", "5", "--per-message", "3", "--typed", "1", "--json", a)
            rb = self.run_tool(FRAMES, "--seed=5", "--per-message=3", "--typed=1", f"--json={b}")
            self.assertEqual(ra, rb)
            with open(a, encoding="ascii") as fa, open(b, encoding="ascii") as fb:
                self.assertEqual(json.load(fa), json.load(fb))
        rc, out, err = self.run_tool(self.DBC_TOOL, f"--check={DBC}")
        self.assertEqual(rc, 0, err)
        self.assertIn("is up to date", out)


if __name__ == "__main__":
    unittest.main()
