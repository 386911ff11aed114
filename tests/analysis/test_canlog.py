"""candump parsing and DBC decoding (host_tools/analysis/cutbox_analysis/canlog.py)."""

import math
import os
import random
import re
import tempfile
import unittest

import numpy as np

import _support as S
from cutbox_analysis import canlog

PROTOCOL_H = os.path.join(S.REPO, "firmware", "include", "cutbox", "protocol.h")
PROTOCOL_CC = os.path.join(S.REPO, "firmware", "src", "protocol.cc")
FRAME_TABLES_H = os.path.join(S.REPO, "firmware", "src", "frame_tables.h")  # the signal tables
PROJECT_DBC = os.path.join(S.REPO, "config", "cutbox.dbc")

SLAVE = 0x111


def write(lines, text=True):
    f = tempfile.NamedTemporaryFile("wb", suffix=".log", delete=False)
    f.write(("\n".join(lines) + "\n").encode("utf-8") if text else lines)
    f.close()
    return f.name


class Crc(unittest.TestCase):
    def test_check_value(self):
        self.assertEqual(canlog.crc16_ccitt_false(b"123456789"), 0x29B1)
        self.assertEqual(S.crc16_bitwise(b"123456789"), 0x29B1)

    def test_rows_and_chaining_agree_with_the_bitwise_reference(self):
        rng = np.random.default_rng(3)
        for width in (0, 1, 7, 62, 64):
            rows = rng.integers(0, 256, (50, width), dtype=np.uint8)
            got = canlog._crc16_rows(rows)
            self.assertEqual(got.dtype, np.uint16)
            self.assertEqual([int(c) for c in got], [S.crc16_bitwise(bytes(r)) for r in rows], width)
        data = bytes(range(40))
        self.assertEqual(canlog.crc16_ccitt_false(data[10:], canlog.crc16_ccitt_false(data[:10])),
                         S.crc16_bitwise(data))


def write_frames_bin(path, frames):
    """slave_state.bin as cutbox-trial writes it (host_tools/tools/trial_files.h):
    frames = [(t_us, bus, data bytes)], CAN FD with BRS."""
    with open(path, "wb") as f:
        f.write(b"CUTBOXSS" + (1).to_bytes(4, "little") + (80).to_bytes(4, "little"))
        for t_us, bus, data in frames:
            f.write(t_us.to_bytes(8, "little") + bytes([bus, len(data), 1, 1]) + bytes(4) + data + bytes(64 - len(data)))


class AgreesWithProtocolSource(unittest.TestCase):
    """The built-in data IDs and the test DBC mirror firmware/src/protocol.cc."""

    def ids_from_header(self):
        with open(PROTOCOL_H) as f:
            text = f.read()
        return {m.group(1): int(m.group(2), 16) for m in re.finditer(r"(kId\w+)\s*=\s*(0x[0-9A-Fa-f]+)", text)}

    def test_known_data_ids(self):
        ids = self.ids_from_header()
        with open(PROTOCOL_CC) as f:
            text = f.read()
        rows = re.findall(r'\{"(\w+)",\s*(kId\w+),\s*(\d+),\s*(0x[0-9A-Fa-f]+)', text)
        self.assertEqual(len(rows), 11)  # frames v2: the 7 of v1, KEY_HELLO_* and KEY_SESSION
        self.assertEqual(set(canlog.KNOWN_DATA_IDS), {ids[kid] for _, kid, _, _ in rows})
        for _, kid, _, data_id in rows:
            self.assertEqual(canlog.KNOWN_DATA_IDS[ids[kid]], int(data_id, 16), kid)

    def test_test_dbc_slave_state_matches_protocol_table(self):
        # The SLAVE_STATE rows of the signal tables (firmware/src/frame_tables.h:
        # the common head macro, then the slave's own list): int32 pose and
        # wrench, int24 velocities (v2).
        with open(FRAME_TABLES_H) as f:
            text = f.read()
        scales = {k: float(v) for k, v in re.findall(r"constexpr double (k\w+) = ([0-9.e-]+);", text)}
        head = text[text.index("#define CUTBOX_STATE_HEAD"):text.index("constexpr SignalDef kMasterStateSignals")]
        start = text.index("constexpr SignalDef kSlaveStateSignals")
        own = text[start:text.index("};", start)]
        rows = re.findall(r'CUTBOX_I(32|24)\("(\w+)",\s*(\d+),\s*(k\w+)', head + own)
        table = {n: (int(sb), int(bits), scales[sc]) for bits, n, sb, sc in rows}
        self.assertEqual(set(table), {"Px", "Py", "Pz", "Yaw", "Vx", "Vy", "Vz", "YawRate", "Fex", "Fey", "Fez", "Mez"})
        self.assertEqual({n for n, v in table.items() if v[1] == 24}, {"Vx", "Vy", "Vz", "YawRate"})
        db = canlog.Database(S.TEST_DBC)
        m = db.message("SLAVE_STATE")
        self.assertEqual((m.can_id, m.length, m.data_id), (SLAVE, 64, 0xCB03))
        for name, (start_bit, bits, scale) in table.items():
            s = m.signal(name)
            self.assertEqual((s.start_bit, s.length, s.signed, s.little_endian), (start_bit, bits, True, True), name)
            self.assertAlmostEqual(s.factor, scale, places=15)

    @unittest.skipUnless(os.path.isfile(PROJECT_DBC), "config/cutbox.dbc not present")
    def test_project_dbc_and_test_dbc_agree(self):
        # The states whole; BOX_STATUS and BOX_TRACE: every signal of the test
        # subset as in the project DBC, page (multiplex) included.
        mine_db = canlog.Database(S.TEST_DBC)
        theirs_db = canlog.Database(PROJECT_DBC)
        key = lambda s: (s.name, s.start_bit, s.length, s.signed, s.little_endian, round(s.factor, 15), s.offset,
                         s.mux)
        for name in ("MASTER_STATE", "SLAVE_STATE", "BOX_STATUS", "BOX_TRACE"):
            with self.subTest(name):
                mine, theirs = mine_db.message(name), theirs_db.message(name)
                self.assertEqual((theirs.can_id, theirs.length, theirs.data_id), (mine.can_id, mine.length, mine.data_id))
                if name.endswith("_STATE"):
                    self.assertEqual(sorted(map(key, theirs.signals)), sorted(map(key, mine.signals)))
                else:
                    self.assertLessEqual(set(map(key, mine.signals)), set(map(key, theirs.signals)))
        self.assertEqual(theirs_db.message("BOX_STATUS").pages(), (0, 1))
        self.assertEqual(theirs_db.message("BOX_TRACE").pages(), (0, 1, 2, 3))
        self.assertNotIn("TauCz", {s.name for s in theirs_db.message("BOX_TRACE").signals})
        for can_id, data_id in canlog.KNOWN_DATA_IDS.items():
            self.assertEqual(theirs_db.messages[can_id].data_id, data_id, hex(can_id))


class ParseLines(unittest.TestCase):
    def test_good_lines(self):
        p = canlog.parse_candump_line
        f, r = p("(1700000000.000001) vcan1 111##1" + "AB" * 64)
        self.assertIsNone(r)
        self.assertEqual((f.t_us, f.iface, f.can_id, f.fd, f.flags, len(f.data)), (1700000000000001, "vcan1", 0x111, True, 1, 64))
        f, _ = p("(0000000001.500000) can0 123#DEADBEEF")
        self.assertEqual((f.t_us, f.can_id, f.fd, f.data), (1500000, 0x123, False, bytes.fromhex("DEADBEEF")))
        f, _ = p("(1.000000) can0 1ABCDEF0#0102")
        self.assertEqual((f.can_id, f.extended), (0x1ABCDEF0, True))
        f, _ = p("(1.000000) can0 123#R")
        self.assertTrue(f.rtr)
        f, _ = p("(1.000000) can0 123#R4")
        self.assertTrue(f.rtr)
        f, _ = p("(1.000000) can0 20000080#0000000000000000")
        self.assertTrue(f.error)
        f, _ = p("(1.000000) can0 123#1122334455667788_E")
        self.assertEqual(len(f.data), 8)
        f, _ = p("(1.000000) can0 123##0")
        self.assertEqual((f.fd, f.data), (True, b""))
        self.assertEqual(p(""), (None, None))
        self.assertEqual(p("   \n"), (None, None))
        self.assertEqual(p("# a comment"), (None, None))

    BAD = [
        "garbage",
        "(1.000000) can0",
        "(1.000000) can0 123#DEADBEEF extra",
        "1.000000 can0 123#00",
        "(1.00000) can0 123#00",
        "(1x000000) can0 123#00",
        "(\u00b2.000000) can0 123#00",  # a unicode digit
        "(1.000000) can0 123DEADBEEF",
        "(1.000000) can0 12#00",
        "(1.000000) can0 800#00",  # 11-bit id out of range
        "(1.000000) can0 12G#00",
        "(1.000000) can0 123#0",  # odd hex
        "(1.000000) can0 123#GG",
        "(1.000000) can0 123#001122334455667788",  # classic > 8 bytes
        "(1.000000) can0 123##1" + "00" * 9,  # not an FD length
        "(1.000000) can0 123##" ,  # no flags
        "(1.000000) can0 123##G00",
        "(1.000000) can0 123#R9",
        "(1.000000) can0 123#11_E",  # len8_dlc needs 8 bytes
        "(1.000000) can0 123#_1",  # CAN XL
        "(1234567890123.000000) can0 123#00",  # timestamp too long
        "(1.000000) can0 123##1" + "00" * 300,  # too long a line
        "(1.000000) can0 123#0\u0661",  # non-ASCII hex digit
    ]

    def test_malformed_lines_have_a_reason_and_never_raise(self):
        for line in self.BAD:
            f, r = canlog.parse_candump_line(line)
            self.assertIsNone(f, line)
            self.assertIsInstance(r, str, line)

    def test_log_counts_and_skips_malformed_lines(self):
        good = S.candump_line(1_000_000, "vcan1", 0x111, bytes(range(64)))
        path = write([good] + self.BAD + ["", "# comment", good])
        try:
            log = canlog.read_candump(path)
        finally:
            os.unlink(path)
        st = log.stats
        self.assertEqual(st.malformed, len(self.BAD))
        self.assertEqual(st.ignored_lines, 2)
        self.assertEqual(len(log.series[0x111]), 2)
        self.assertEqual(sum(st.malformed_by_reason.values()), len(self.BAD))
        self.assertEqual(len(st.malformed_examples), 5)
        self.assertEqual(st.malformed_examples[0][0], 2)  # line numbers are 1-based

    def test_binary_garbage_does_not_crash(self):
        rng = random.Random(5)
        blob = bytes(rng.randrange(256) for _ in range(20000))
        good = S.candump_line(1_000_000, "vcan1", 0x111, bytes(64)).encode() + b"\n"
        path = write(good + blob + b"\n" + good + b"(1.0", text=False)
        try:
            log = canlog.read_candump(path)
        finally:
            os.unlink(path)
        self.assertGreaterEqual(len(log.series[0x111]), 2)
        self.assertGreater(log.stats.malformed, 0)

    def test_fast_and_scalar_paths_agree(self):
        rng = random.Random(11)
        lines = []
        for i in range(3000):
            kind = rng.randrange(9)
            t = 1_700_000_000_000_000 + i * 137
            iface = rng.choice(["vcan0", "vcan1", "can10"])
            if kind < 4:
                n = rng.choice(sorted(canlog.CAN_FD_LENGTHS))
                lines.append(S.candump_line(t, iface, rng.choice([0x100, 0x111, 0x7FF, 0x1ABCDEF]), bytes(rng.randrange(256) for _ in range(n)), flags=rng.randrange(16)))
            elif kind < 6:
                lines.append(S.candump_line(t, iface, rng.choice([0x123, 0x18FF00FF]), bytes(rng.randrange(256) for _ in range(rng.randrange(9))), fd=False))
            elif kind == 6:
                lines.append(rng.choice(self.BAD))
            elif kind == 7:
                base = S.candump_line(t, iface, 0x111, bytes(64))
                j = rng.randrange(len(base))
                lines.append(base[:j] + rng.choice(" #.xZ(") + base[j + 1 :])  # one corrupted character
            else:
                lines.append(rng.choice(["", "# c", "(1.000000) can0 123#R", "(1.000000) can0 20000004#00", base_lower(t)]))
        path = write(lines)
        try:
            a = canlog.read_candump(path, fast=True, chunk_bytes=4096)
            b = canlog.read_candump(path, fast=False)
        finally:
            os.unlink(path)
        self.assertEqual(a.stats.as_dict(), b.stats.as_dict())
        self.assertGreater(a.stats.fast_parsed, 1500)
        self.assertEqual(b.stats.fast_parsed, 0)
        self.assertEqual(sorted(a.series), sorted(b.series))
        for k in a.series:
            for field in ("t_us", "length", "fd", "data"):
                np.testing.assert_array_equal(getattr(a.series[k], field), getattr(b.series[k], field), err_msg=f"{k:x} {field}")
            self.assertEqual(list(a.series[k].iface), list(b.series[k].iface))

    def test_agrees_with_python_can_reader(self):
        # python-can's CanutilsLogReader (python3-can) as an independent reader of the valid lines
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # entry_points() in python-can 4.1
            import can

        rng = random.Random(13)
        lines = []
        for i in range(500):
            t = 1_700_000_000_000_000 + i * 1001
            if rng.random() < 0.6:
                n = rng.choice(sorted(canlog.CAN_FD_LENGTHS))
                lines.append(S.candump_line(t, "vcan1", rng.choice([0x111, 0x7FF, 0x1ABCDEF]), bytes(rng.randrange(256) for _ in range(n)), flags=rng.choice([0, 1])))
            else:
                lines.append(S.candump_line(t, "vcan0", rng.choice([0x123, 0x18FF00FF]), bytes(rng.randrange(256) for _ in range(rng.randrange(9))), fd=False))
        path = write(lines)
        try:
            log = canlog.read_candump(path)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                theirs = list(can.CanutilsLogReader(path))
        finally:
            os.unlink(path)
        mine = []
        for s in log.series.values():
            for k in range(len(s)):
                mine.append((int(s.t_us[k]), s.can_id, bool(s.fd[k]), bytes(s.data[k, : s.length[k]]), s.iface[k]))
        mine.sort()
        ref = sorted((int(round(m.timestamp * 1e6)), m.arbitration_id, m.is_fd, bytes(m.data), m.channel) for m in theirs)
        self.assertEqual(len(ref), 500)
        self.assertEqual(mine, ref)

    def test_unreadable_log_raises_oserror(self):
        with self.assertRaises(OSError):
            canlog.read_candump("/nonexistent/trial.log")


def base_lower(t):
    """A valid line written with lower-case hex digits."""
    return S.candump_line(t, "vcan1", 0x111, bytes(range(64))).lower()


class Decode(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.db = canlog.Database(S.TEST_DBC)
        cls.fr = S.load_canmatrix_frame(S.TEST_DBC, "SLAVE_STATE")

    def frames(self, n=200, seed=0):
        rng = np.random.default_rng(seed)
        vals = []
        for i in range(n):
            v = {
                "Px": rng.uniform(-0.2, 0.2), "Py": rng.uniform(-0.2, 0.2), "Pz": rng.uniform(-0.05, 0.05),
                "Yaw": rng.uniform(-math.pi, math.pi), "Fex": rng.uniform(-30, 30), "Fey": rng.uniform(-30, 30),
                "Fez": rng.uniform(-30, 30), "Mez": rng.uniform(-2, 2), "Vx": rng.uniform(-1, 1),
                "Vy": rng.uniform(-8.3, 8.3), "YawRate": rng.uniform(-16.7, 16.7),
                "EchoCycle": int(rng.integers(0, 2**32)), "Deadman": int(rng.integers(0, 2)), "Buttons": int(rng.integers(0, 256)),
                "ChainClosed": int(rng.integers(0, 2)), "Limited": int(rng.integers(0, 2)),
            }
            if i % 23 == 5:
                v["Vz"] = math.nan  # int24 "not available": raw -2^23
            if i % 17 == 3:
                v["Px"] = math.nan
            vals.append(v)
        return vals

    def test_bulk_decode_equals_inputs_and_canmatrix(self):
        vals = self.frames()
        lines = [S.candump_line(1_000_000 + 1000 * i, "vcan1", SLAVE, S.encode_frame(self.fr, v, i, 0xCB03)) for i, v in enumerate(vals)]
        path = write(lines)
        try:
            log = canlog.read_candump(path)
        finally:
            os.unlink(path)
        dec = self.db.decode_series(log.series[SLAVE])
        self.assertEqual(dec.stats["n_out"], len(vals))
        self.assertEqual(dec.stats["bad_crc"], 0)
        for i, v in enumerate(vals):
            ref = self.db.decode_frame(SLAVE, bytes(log.series[SLAVE].data[i]))
            for name, x in v.items():
                got = dec.values[name][i]
                if isinstance(x, float) and math.isnan(x):
                    self.assertTrue(math.isnan(got) and math.isnan(ref[name]))
                    continue
                step = {"Fex": 1e-4, "Fey": 1e-4, "Fez": 1e-4, "Mez": 1e-5, "Vx": 1e-6, "Vy": 1e-6, "YawRate": 2e-6,
                        "Yaw": 1e-7}.get(name, 1e-7 if name[0] == "P" else 1.0)
                self.assertLessEqual(abs(got - x), step / 2 + 1e-12, name)
                self.assertEqual(got, ref[name], name)

    def test_bad_crc_wrong_length_and_stale_frames_are_dropped(self):
        vals = self.frames(20)
        lines = []
        for i, v in enumerate(vals):
            d = bytearray(S.encode_frame(self.fr, v, i, 0xCB03))
            if i == 5:
                d[20] ^= 0x01  # corrupted payload
            lines.append(S.candump_line(1_000_000 + 1000 * i, "vcan1", SLAVE, bytes(d)))
            if i == 8:
                lines.append(lines[-1])  # the same frame again: stale
        lines.append(S.candump_line(2_000_000, "vcan1", SLAVE, bytes(48)))  # wrong length
        path = write(lines)
        try:
            log = canlog.read_candump(path)
        finally:
            os.unlink(path)
        dec = self.db.decode_series(log.series[SLAVE])
        self.assertEqual((dec.stats["bad_crc"], dec.stats["stale"], dec.stats["bad_length"]), (1, 1, 1))
        self.assertEqual(dec.stats["n_out"], 19)

    def test_slave_samples_use_the_busiest_interface(self):
        vals = self.frames(30)
        lines = [S.candump_line(1_000_000 + 1000 * i, "vcan1", SLAVE, S.encode_frame(self.fr, v, i, 0xCB03)) for i, v in enumerate(vals)]
        lines += [S.candump_line(1_000_500 + 1000 * i, "mirror", SLAVE, S.encode_frame(self.fr, v, i, 0xCB03)) for i, v in enumerate(vals[:10])]
        path = write(lines)
        try:
            s = canlog.slave_state_samples(canlog.read_candump(path), self.db)
        finally:
            os.unlink(path)
        self.assertEqual(s["iface"], "vcan1")
        self.assertEqual(s["ifaces_seen"], {"vcan1": 30, "mirror": 10})
        self.assertEqual(len(s["t_s"]), 30)
        self.assertAlmostEqual(s["t_s"][-1], 0.029)

    def test_the_trials_frame_file_gives_the_logs_frames_and_samples(self):
        """slave_state.bin (the trial's own copy of its SLAVE_STATE frames) read
        back is read_candump's series of the same frames in a log, and decodes
        to the same samples bit for bit (a bad CRC and a stale frame included)."""
        vals = self.frames(60)
        frames = []
        for i, v in enumerate(vals):
            d = bytearray(S.encode_frame(self.fr, v, i, 0xCB03))
            if i == 7:
                d[30] ^= 0x10
            frames.append((1_000_000 + 1000 * i, 1, bytes(d)))
            if i == 9:
                frames.append(frames[-1])
        frames.append((3_000_000, 0, S.encode_frame(self.fr, vals[0], 0, 0xCB03)))
        with tempfile.TemporaryDirectory() as tmp:
            log_path, bin_path = os.path.join(tmp, "trial.log"), os.path.join(tmp, "slave_state.bin")
            with open(log_path, "w") as f:
                f.write("".join(S.candump_line(t, f"vcan{b}", SLAVE, d) + "\n" for t, b, d in frames))
            write_frames_bin(bin_path, frames)
            a = canlog.read_candump(log_path, ids=[SLAVE])
            b = canlog.read_frames_bin(bin_path)
            with open(bin_path, "r+b") as f:
                f.truncate(16 + 80 * 3 + 5)
            with self.assertRaises(canlog.FrameFileError):
                canlog.read_frames_bin(bin_path)
            with open(bin_path, "r+b") as f:
                f.write(b"NOTAFILE")
            with self.assertRaises(canlog.FrameFileError):
                canlog.read_frames_bin(bin_path)
        sa, sb = a.series[SLAVE], b.series[SLAVE]
        for k in ("t_us", "iface", "length", "fd", "data"):
            self.assertTrue(np.array_equal(getattr(sa, k), getattr(sb, k)), k)
        ssa, ssb = canlog.slave_state_samples(a, self.db), canlog.slave_state_samples(b, self.db)
        self.assertEqual(ssa["decode"], ssb["decode"])
        self.assertEqual((ssa["decode"]["bad_crc"], ssa["decode"]["stale"]), (1, 1))
        self.assertEqual(ssa["ifaces_seen"], {"vcan0": 1, "vcan1": 61})
        for k in ("t_s", "x", "y", "z", "yaw", "fe_x", "fe_y", "fe_z"):
            self.assertTrue(np.array_equal(ssa[k], ssb[k], equal_nan=True), k)

    def test_slave_velocities_are_int24(self):
        # v2: Vx..YawRate are 24 bits at 224, 248, 272, 296; what a 32-bit
        # reading would take for Vx's upper byte is Vy's low byte.
        fr = self.fr
        d = S.encode_frame(fr, {"Vx": -1e-6, "Vy": 0.0, "YawRate": 16.777214}, 1, 0xCB03)
        self.assertEqual(d[28:31], bytes([0xFF, 0xFF, 0xFF]))
        self.assertEqual(d[31], 0)
        path = write([S.candump_line(1_000_000, "vcan1", SLAVE, d)])
        try:
            dec = self.db.decode_series(canlog.read_candump(path).series[SLAVE])
        finally:
            os.unlink(path)
        self.assertEqual(dec.values["Vx"][0], -1e-6)
        self.assertEqual(dec.values["Vy"][0], 0.0)
        self.assertAlmostEqual(dec.values["YawRate"][0], 16.777214, places=9)

    def test_missing_dbc_names_the_path(self):
        with self.assertRaises(canlog.DbcError) as cm:
            canlog.Database("/nonexistent/cutbox.dbc")
        self.assertIn("/nonexistent/cutbox.dbc", str(cm.exception))

    def test_unreadable_dbc_is_a_dbc_error(self):
        path = write(["this is not a DBC"])
        try:
            with self.assertRaises(canlog.DbcError) as cm:
                canlog.Database(path)
            self.assertIn(path, str(cm.exception))
        finally:
            os.unlink(path)


STATUS = 0x130
TRACE = 0x140
PAGE0 = {"Event", "FaultSub", "E2eBadTotal", "BlockedBy"}
PAGE1 = {"Seq0", "Seq1", "SessionLo", "SessionHi", "TareFx"}


class Multiplexed(unittest.TestCase):
    """BOX_STATUS pages and BOX_TRACE tare selectors (frames v2)."""

    @classmethod
    def setUpClass(cls):
        cls.db = canlog.Database(S.TEST_DBC)
        cls.status = S.load_canmatrix_frame(S.TEST_DBC, "BOX_STATUS")
        cls.trace = S.load_canmatrix_frame(S.TEST_DBC, "BOX_TRACE")

    def status_log(self, sessions=(0x0123456789ABCDEF,), n=40, mirror=0):
        """Every 10th frame page 1, as the box sends them; the Session of page 1
        frames from `sessions` in turn (one per boot)."""
        lines, want = [], []
        for i in range(n):
            page = 1 if i % 10 == 9 else 0
            session = sessions[(i // 10) % len(sessions)]
            v = {"Page": page, "State": i % 5, "Mode": 1, "Phase": i % 6, "FaultCode": 0, "Cycle": 10 * i,
                 "Event": 22 + i % 11, "FaultSub": 3 * i, "E2eBadTotal": i, "BlockedBy": 30,
                 "Seq0": 1000 + i, "Seq1": 7, "SessionLo": session & 0xFFFFFFFF, "SessionHi": session >> 32,
                 "TareFx": -1.25}
            want.append(v)
            d = S.encode_frame(self.status, v, i, 0xCB05)
            lines.append(S.candump_line(1_000_000 + 10_000 * i, "vcan0", STATUS, d))
            if i < mirror:
                lines.append(S.candump_line(1_000_100 + 10_000 * i, "vcan1", STATUS, d))
        return lines, want

    def decode(self, lines, can_id):
        path = write(lines)
        try:
            log = canlog.read_candump(path)
        finally:
            os.unlink(path)
        return log, self.db.decode_series(log.series[can_id])

    def test_layout_reports_the_pages(self):
        m = self.db.message("BOX_STATUS")
        self.assertEqual((m.selector.name, m.pages()), ("Page", (0, 1)))
        self.assertEqual({s.name for s in m.signals if s.mux == 0}, PAGE0)
        self.assertEqual({s.name for s in m.signals if s.mux == 1}, PAGE1)
        self.assertIsNone(m.signal("Cycle").mux)
        t = self.db.message("BOX_TRACE")
        self.assertEqual((t.selector.name, t.pages()), ("TareSel", (0, 1, 2, 3)))
        self.assertIsNone(self.db.message("SLAVE_STATE").selector)
        self.assertEqual(self.db.message("SLAVE_STATE").pages(), ())

    def test_status_pages_decode_apart_and_equal_canmatrix(self):
        lines, want = self.status_log()
        log, dec = self.decode(lines, STATUS)
        self.assertEqual(dec.stats["n_out"], 40)
        self.assertEqual(dec.stats["pages"], {0: 36, 1: 4})
        for i, v in enumerate(want):
            ref = self.db.decode_frame(STATUS, bytes(log.series[STATUS].data[i]))
            self.assertEqual(set(ref), set(dec.values))
            mine, other = (PAGE1, PAGE0) if v["Page"] == 1 else (PAGE0, PAGE1)
            for name in other:
                # Page 1 frames carry no page-0 field (their bits are page 1's), and the other way round.
                self.assertTrue(math.isnan(dec.values[name][i]) and math.isnan(ref[name]), (i, name))
            for name in mine | {"Page", "State", "Phase", "Cycle"}:
                self.assertAlmostEqual(dec.values[name][i], v[name], places=9, msg=(i, name))
                self.assertEqual(dec.values[name][i], ref[name], (i, name))

    def test_status_samples_give_the_session_of_page_1(self):
        s1, s2 = 0x0123456789ABCDEF, 0xFEDCBA9876543210  # two boots: the high bit set too
        lines, _ = self.status_log(sessions=(s1, s2), mirror=5)
        path = write(lines)
        try:
            st = canlog.box_status_samples(canlog.read_candump(path), self.db)
        finally:
            os.unlink(path)
        self.assertEqual(st["iface"], "vcan0")
        self.assertEqual(st["ifaces_seen"], {"vcan0": 40, "vcan1": 5})
        self.assertEqual(list(np.flatnonzero(st["page1"])), [9, 19, 29, 39])
        self.assertEqual(int(st["page0"].sum()), 36)
        self.assertEqual(st["session"].dtype, np.uint64)
        self.assertEqual([int(x) for x in st["session"][st["page1"]]], [s1, s2, s1, s2])
        self.assertTrue(np.all(st["session"][st["page0"]] == 0))
        self.assertEqual(st["sessions"], sorted([s1, s2]))
        self.assertTrue(np.all(np.isnan(st["values"]["Event"][st["page1"]])))
        self.assertEqual(list(st["values"]["Seq0"][st["page1"]]), [1009.0, 1019.0, 1029.0, 1039.0])
        self.assertEqual(list(st["values"]["Event"][:3]), [22.0, 23.0, 24.0])

    def test_status_samples_need_the_v2_status(self):
        with self.assertRaises(canlog.DbcError):
            canlog.box_status_samples(canlog.CanLog("x", {}, canlog.LogStats()), _v1_status_db())

    def test_trace_tare_bias_one_component_per_frame(self):
        lines, want = [], []
        for i in range(12):
            v = {"TareSel": i % 4, "Cycle": i, "Ramp": 1.0, "TauCx": 0.5, "TauCy": -0.5, "TauCMz": 0.01,
                 "TareBiasFx": 1.5, "TareBiasFy": -2.25, "TareBiasFz": 3.125, "TareBiasMz": -0.0125}
            want.append(v)
            lines.append(S.candump_line(1_000_000 + 1000 * i, "vcan2", TRACE, S.encode_frame(self.trace, v, i, 0xCB06)))
        log, dec = self.decode(lines, TRACE)
        self.assertEqual(dec.stats["pages"], {0: 3, 1: 3, 2: 3, 3: 3})
        names = ("TareBiasFx", "TareBiasFy", "TareBiasFz", "TareBiasMz")
        for i, v in enumerate(want):
            for k, name in enumerate(names):
                got = dec.values[name][i]
                if k == v["TareSel"]:
                    self.assertAlmostEqual(got, v[name], places=9)
                else:
                    self.assertTrue(math.isnan(got), (i, name))
            self.assertAlmostEqual(dec.values["TauCx"][i], 0.5)
        self.assertNotIn("TauCz", dec.values)


def _v1_status_db():
    """A DBC whose BOX_STATUS is not multiplexed (frames v1)."""
    path = write([
        'VERSION ""', "", "NS_ :", "", "BS_:", "", "BU_: BOX", "",
        "BO_ 304 BOX_STATUS: 48 BOX",
        ' SG_ E2E_CRC : 0|16@1+ (1,0) [0|65535] "" BOX',
        ' SG_ E2E_Counter : 16|8@1+ (1,0) [0|255] "" BOX',
        ' SG_ State : 24|4@1+ (1,0) [0|15] "" BOX',
        ' SG_ Event : 48|8@1+ (1,0) [0|255] "" BOX',
    ])
    try:
        return canlog.Database(path)
    finally:
        os.unlink(path)


if __name__ == "__main__":
    unittest.main()
