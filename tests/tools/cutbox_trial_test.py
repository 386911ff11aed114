"""Tests of cutbox-trial and cutbox-replay (docs/trial.md;
host_tools/tools/cutbox_trial.cc, cutbox_replay.cc): exit codes, files,
determinism of trial.log, the metrics file, and replay reproducing the box's
frames bit for bit; with link keys (docs/authentication.md, --keys): the
handshake in the log and the same key store are what bit-exact replay needs,
and no key is ever written.

Run with /usr/bin/python3 -m unittest -v cutbox_trial_test (from tests/tools).
The binaries are in $CUTBOX_BIN_DIR (default build/bin of this repository).
"""

import binascii
import json
import os
import pathlib
import subprocess
import tempfile
import unittest

REPO = pathlib.Path(__file__).resolve().parents[2]
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
TRIAL = str(BIN_DIR / "cutbox-trial")
REPLAY = str(BIN_DIR / "cutbox-replay")
BOX_IDS = ("100", "101", "130", "140", "158")  # ... and KEY_SESSION
OTHER_KEYS = {"master": (3, "00112233445566778899aabbccddeeff"), "slave": (4, "0f0e0d0c0b0a09080706050403020100"),
              "console": (5, "a0a1a2a3a4a5a6a7a8a9aaabacadaeaf")}
TEST_KEY_TEXT = (b"TEST-KEY-master!", b"TEST-KEY-slave!!", b"TEST-KEY-console")


def write_store(path, keys=OTHER_KEYS, mode=0o600):
    pathlib.Path(path).write_text("cutbox-keys v1\n" + "".join(f"{n} {i} {k}\n" for n, (i, k) in keys.items()))
    os.chmod(path, mode)
    return str(path)


def run(*args, **kw):
    return subprocess.run(list(args), capture_output=True, text=True, timeout=300, **kw)


def crc16_ccitt_false(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def frames(text, can_id):
    """(line index, interface, payload bytes) of every CAN FD frame with this ID in a candump -L log."""
    out = []
    for i, line in enumerate(text.splitlines()):
        parts = line.split()
        if len(parts) == 3 and parts[2].startswith(f"{can_id}##"):
            out.append((i, parts[1], bytes.fromhex(parts[2].split("##")[1][1:])))
    return out


def status_page1_sessions(text):
    """The Session of every BOX_STATUS page 1 frame (Page: bits 36-39; SessionLo/Hi: bits 160-223)."""
    return [int.from_bytes(d[20:28], "little") for _, _, d in frames(text, "130") if d[4] >> 4 == 1]


def box_lines(text):
    """The box's frames of a candump -L log (MASTER_CMD, SLAVE_CMD, BOX_STATUS, BOX_TRACE)."""
    out = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2].split("#")[0] in BOX_IDS:
            out.append(line)
    return out


class Usage(unittest.TestCase):
    def test_bad_flags_exit_2_with_usage(self):
        with tempfile.TemporaryDirectory() as d:
            cases = [
                [],
                ["--mode", "X", "--shape", "L", "--subject", "1", "--out", d],
                ["--mode", "T", "--shape", "L", "--subject", "0", "--out", d],
                ["--mode", "T", "--shape", "L", "--subject", "1"],
                ["--mode", "T", "--shape", "Q", "--subject", "1", "--out", d],
                ["--mode", "T", "--shape", "L", "--subject", "1", "--out", d, "--bogus"],
                ["--mode", "T", "--shape", "L", "--subject", "1", "--out", d, "--timeout-s", "abc"],
                ["--mode", "T", "--shape", "L", "--subject", "1", "--out", d, "--seed"],
            ]
            for args in cases:
                with self.subTest(args=args):
                    r = run(TRIAL, *args)
                    self.assertEqual(r.returncode, 2, r.stderr)
                    self.assertIn("usage:", r.stderr)

    def test_profile_must_be_one_the_parameters_hold(self):
        with tempfile.TemporaryDirectory() as d:
            base = ["--mode", "U", "--shape", "L", "--subject", "1", "--out", d, "--no-metrics", "--timeout-s", "0.3"]
            r = run(TRIAL, *base, "--profile", "novice")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("--profile novice: the parameters (schema defaults) hold no such profile (they hold 0 default)",
                          r.stderr)
            r = run(TRIAL, *base, "--params", str(REPO / "config" / "params.toml"), "--profile", "3")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("hold no such profile (they hold 0 default, 1 novice, 2 expert)", r.stderr)
            # Selected before the engage: the box reports it, the record names it.
            r = run(TRIAL, *base, "--params", str(REPO / "config" / "params.toml"), "--profile", "expert", "--quiet")
            self.assertEqual(r.returncode, 3, r.stderr)  # the 0.3 s timeout, not a refusal
            with open(os.path.join(d, "trial.json")) as f:
                t = json.load(f)["trial"]
            self.assertEqual((t["profile"], t["profile_name"]), (2, "expert"))
            self.assertNotIn("did not select", t["note"])

    def test_unknown_set_key_exits_2_naming_it(self):
        r = run(TRIAL, "--list-models", "--set", "clay.no_such_key=1")
        self.assertEqual(r.returncode, 2)
        self.assertIn("clay.no_such_key", r.stderr)
        r = run(TRIAL, "--list-models", "--set", "clay.c_lat_Ns_per_m2=-5")
        self.assertEqual(r.returncode, 2)
        self.assertIn("clay.c_lat_Ns_per_m2", r.stderr)

    def test_keys_flag_usage_and_bad_stores(self):
        with tempfile.TemporaryDirectory() as d:
            base = ["--mode", "T", "--shape", "L", "--subject", "1", "--out", os.path.join(d, "o"), "--no-metrics"]
            r = run(TRIAL, *base, "--keys")
            self.assertEqual(r.returncode, 2, r.stderr)
            self.assertIn("usage:", r.stderr)
            r = run(TRIAL, *base, "--keys", os.path.join(d, "missing.keys"))
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("missing.keys", r.stderr)
            loose = write_store(os.path.join(d, "loose.keys"), mode=0o644)
            for tool, args in ((TRIAL, base), (REPLAY, [os.path.join(d, "none.log")])):
                with self.subTest(tool=tool):
                    r = run(tool, *args, "--keys", loose)
                    self.assertEqual(r.returncode, 1, r.stderr)
                    self.assertIn("mode 0644", r.stderr)  # others could read the keys: refused
                    for _, (_, k) in OTHER_KEYS.items():
                        self.assertNotIn(k, r.stderr.lower())
            bad = os.path.join(d, "bad.keys")
            pathlib.Path(bad).write_text("cutbox-keys v1\nmaster 1 00zz\n")
            os.chmod(bad, 0o600)
            r = run(REPLAY, os.path.join(d, "none.log"), "--keys", bad)
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("line 2", r.stderr)
            r = run(REPLAY, os.path.join(d, "none.log"), "--keys")
            self.assertEqual(r.returncode, 2, r.stderr)

    def test_help_version_and_usage_conventions(self):
        for tool in (TRIAL, REPLAY):
            name = os.path.basename(tool)
            with self.subTest(tool=name):
                r = run(tool, "--help")
                self.assertEqual((r.returncode, r.stderr), (0, ""))
                self.assertTrue(r.stdout.startswith(f"usage: {name} "), r.stdout)
                r = run(tool, "--version")
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertRegex(r.stdout, rf"^{name} \S+ \(parameter schema 0x[0-9A-F]{{8}} v\d+\)\n$")
                r = run(tool, "--bogus")
                self.assertEqual(r.returncode, 2)
                self.assertEqual(r.stdout, "")
                self.assertTrue(r.stderr.startswith(f"{name}: "), r.stderr)
                self.assertIn(f"usage: {name} ", r.stderr)
        with tempfile.TemporaryDirectory() as d:  # --opt=value; --no-csv
            pathlib.Path(d, "trial.csv").write_text("an earlier run's\n")
            r = run(TRIAL, "--mode=T", "--shape=L", "--subject=1", f"--out={d}", "--timeout-s=0.5", "--no-metrics",
                    "--quiet", "--no-csv")
            self.assertEqual(r.returncode, 3, r.stderr)
            self.assertFalse(os.path.exists(os.path.join(d, "trial.csv")))
            for f in ("trial.log", "slave_state.bin", "shape.csv"):
                self.assertGreater(os.path.getsize(os.path.join(d, f)), 0, f)
        r = run(REPLAY, "a.log", "--params", "p.toml", "--image", "i.cbp")  # exclusive
        self.assertEqual(r.returncode, 2, r.stderr)

    def test_replay_usage(self):
        self.assertEqual(run(REPLAY).returncode, 2)
        self.assertEqual(run(REPLAY, "a.log", "--bogus").returncode, 2)
        self.assertEqual(run(REPLAY, "/nonexistent/trial.log").returncode, 1)


class Models(unittest.TestCase):
    def test_list_models_one_line_per_constant(self):
        r = run(TRIAL, "--list-models")
        self.assertEqual(r.returncode, 0, r.stderr)
        rows = [line.split() for line in r.stdout.splitlines()]
        self.assertGreater(len(rows), 50)
        keys = {row[0]: row for row in rows}
        for row in rows:
            self.assertEqual(len(row), 4, row)
            float(row[1])
            self.assertIn(row[3], ("0", "1"))
        self.assertIn("clay.c_lat_Ns_per_m2", keys)
        self.assertIn("operator.delay_mean_s", keys)
        self.assertTrue(6 <= sum(row[3] == "1" for row in rows) <= 8)
        r = run(TRIAL, "--list-models", "--set", "clay.c_lat_Ns_per_m2=12500")
        self.assertIn("clay.c_lat_Ns_per_m2 12500 Ns/m^2 1", r.stdout.splitlines())

    def test_broken_models_file_exits_1_naming_the_key(self):
        text = (REPO / "config" / "models.toml").read_text()
        broken = text.replace("c_fwd_N_per_m = { value = 500.0", "c_fwd_N_per_m = { value = -500.0")
        self.assertNotEqual(text, broken)
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "m.toml")
            pathlib.Path(p).write_text(broken)
            r = run(TRIAL, "--mode", "T", "--shape", "L", "--subject", "1", "--out", d, "--models", p)
            self.assertEqual(r.returncode, 1)
            self.assertIn("clay.c_fwd_N_per_m", r.stderr)


class ShortTrial(unittest.TestCase):
    """A trial stopped by its timeout after 4 s (engage and the first seconds of the cut)."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dirs = []
        cls.results = []
        for name, seed in (("a", "5"), ("b", "5"), ("c", "6")):
            d = os.path.join(cls.tmp.name, name)
            if name == "a":  # a reused DIR: a metrics.json of an earlier run must not survive --no-metrics
                os.makedirs(d)
                with open(os.path.join(d, "metrics.json"), "w") as f:
                    f.write('{"outcome": "completed", "error_mm": 9}\n')
            r = run(TRIAL, "--mode", "U", "--shape", "S", "--subject", "2", "--seed", seed, "--out", d,
                    "--timeout-s", "4" if name != "c" else "0.2", "--no-metrics", "--quiet")
            cls.dirs.append(d)
            cls.results.append(r)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_timeout_exit_code_and_files(self):
        r = self.results[0]
        self.assertEqual(r.returncode, 3, r.stderr)
        self.assertEqual(r.stdout, "")  # --quiet
        d = self.dirs[0]
        for f in ("trial.log", "trial.csv", "shape.csv"):
            self.assertTrue(os.path.getsize(os.path.join(d, f)) > 0, f)
        self.assertFalse(os.path.exists(os.path.join(d, "metrics.json")))  # --no-metrics, the old one removed
        with open(os.path.join(d, "trial.json")) as f:  # the run's record, always
            record = json.load(f)
        self.assertEqual((record["outcome"], record["trial"]["outcome"]), ("timeout", "timeout"))
        self.assertAlmostEqual(record["trial"]["sim_time_s"], float(record["trial"]["cycles"]) * 1e-3, delta=2e-3)
        with open(os.path.join(d, "slave_state.bin"), "rb") as f:  # the log's SLAVE_STATE frames, binary
            head = f.read(16)
            n = (os.path.getsize(f.name) - 16) // 80
        self.assertEqual(head, b"CUTBOXSS" + (1).to_bytes(4, "little") + (80).to_bytes(4, "little"))
        with open(os.path.join(d, "trial.log")) as f:
            self.assertEqual(n, len(frames(f.read(), "111")))
        header = pathlib.Path(d, "trial.csv").read_text().splitlines()[0].split(",")
        for col in ("t", "ps_x", "ps_y", "ps_z", "ps_a", "fe_lat", "in_contact"):
            self.assertIn(col, header)
        self.assertEqual(pathlib.Path(d, "shape.csv").read_text().splitlines()[0], "x_m,y_m")

    def test_same_arguments_same_log(self):
        a = pathlib.Path(self.dirs[0], "trial.log").read_bytes()
        b = pathlib.Path(self.dirs[1], "trial.log").read_bytes()
        self.assertGreater(len(a), 100000)
        self.assertEqual(a, b)

    def test_replay_reproduces_the_box_frames_bit_for_bit(self):
        log = os.path.join(self.dirs[0], "trial.log")
        r = run(REPLAY, log, "--compare")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("0 malformed", r.stderr)
        recorded = box_lines(pathlib.Path(log).read_text())
        replayed = r.stdout.splitlines()
        self.assertGreater(len(recorded), 4000)
        self.assertEqual(recorded, replayed)

    def test_the_log_carries_one_session_and_the_request_is_made_for_it(self):
        text = pathlib.Path(self.dirs[0], "trial.log").read_text()
        sessions = status_page1_sessions(text)
        self.assertGreater(len(sessions), 10)  # every 10th periodic BOX_STATUS, on each bus
        self.assertEqual(len(set(sessions)), 1, set(sessions))
        session = sessions[0]
        self.assertNotEqual(session, 0)
        ops = frames(text, "120")
        self.assertEqual(len(ops), 1)
        d = ops[0][2]
        self.assertEqual(len(d), 24)
        self.assertEqual(int.from_bytes(d[8:16], "little"), session)  # SessionLo/Hi at bits 64-127
        self.assertEqual(int.from_bytes(d[6:8], "little"), 1)  # Seq (bits 48-63): the first request
        # Another seed draws another Session.
        other = status_page1_sessions(pathlib.Path(self.dirs[2], "trial.log").read_text())
        self.assertNotIn(session, other)
        # The replay takes it from the log.
        r = run(REPLAY, os.path.join(self.dirs[0], "trial.log"))
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn(f"Session 0x{session:016x}", r.stderr)

    def test_replay_refuses_a_request_made_for_another_session(self):
        # The engage request rewritten for another Session (its CRC made good
        # again): the replayed box takes its Session from BOX_STATUS page 1, so
        # it refuses the request (REFUSED_SESSION), never engages, and its
        # frames differ from the recording's from that cycle on.
        lines = pathlib.Path(self.dirs[0], "trial.log").read_text().splitlines()
        (i, iface, d), = frames("\n".join(lines), "120")
        d = bytearray(d)
        d[8] ^= 0x01
        crc = crc16_ccitt_false(bytes(d[2:]) + bytes([0x04, 0xCB]))  # OPERATOR_CMD data ID 0xCB04
        d[0], d[1] = crc & 0xFF, crc >> 8
        ts = lines[i].split()[0]
        lines[i] = f"{ts} {iface} 120##1{d.hex().upper()}"
        with tempfile.TemporaryDirectory() as tmp:
            p = os.path.join(tmp, "other_session.log")
            pathlib.Path(p).write_text("\n".join(lines) + "\n")
            r = run(REPLAY, p, "--compare")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("0 malformed", r.stderr)
        self.assertNotIn(" 0 of", r.stderr)
        engaged = [dd for _, _, dd in frames(r.stdout, "130") if dd[3] & 0x0F in (2, 3)]  # State (bits 24-27): ENGAGE, ACTIVE
        self.assertEqual(engaged, [])
        refused = [dd for _, _, dd in frames(r.stdout, "130") if dd[4] >> 4 == 0 and dd[6] == 22]  # Event
        self.assertGreater(len(refused), 0, "no BOX_STATUS with event REFUSED_SESSION")

    def test_replay_counts_malformed_lines_and_a_changed_input_shows(self):
        text = pathlib.Path(self.dirs[0], "trial.log").read_text().splitlines()
        # Garbage lines are counted, never fatal.
        mangled = text[:100] + ["garbage", "(1.000000) vcan0 11", "(x) vcan0 111##100"] + text[100:]
        # One slave state changed in its last data byte (its CRC now fails): the
        # box sees a bad frame and its later frames differ.
        for i in range(2000, len(mangled)):
            parts = mangled[i].split()
            if parts[1] == "vcan1" and parts[2].startswith("111##"):
                last = parts[2][-1]
                parts[2] = parts[2][:-1] + ("0" if last != "0" else "1")
                mangled[i] = " ".join(parts)
                break
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "m.log")
            pathlib.Path(p).write_text("\n".join(mangled) + "\n")
            r = run(REPLAY, p, "--compare")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("3 malformed", r.stderr)
            self.assertNotIn("0 of", r.stderr)

    def test_discard_log_keeps_the_metrics(self):
        with tempfile.TemporaryDirectory() as d:
            r = run(TRIAL, "--mode", "T", "--shape", "B", "--subject", "1", "--out", d, "--timeout-s", "6",
                    "--discard-log", "--quiet")
            self.assertEqual(r.returncode, 3, r.stderr)  # timeout: stopped before the end of B
            self.assertFalse(os.path.exists(os.path.join(d, "trial.log")))
            m = json.loads(pathlib.Path(d, "metrics.json").read_text())
            self.assertEqual(m["outcome"], "timeout")
            self.assertIsInstance(m["error_mm"], float)

    def test_user_shape_csv(self):
        with tempfile.TemporaryDirectory() as d:
            shape = os.path.join(d, "mine.csv")
            pathlib.Path(shape).write_text("# a user shape\nx_mm,y_mm\n-60,0\n0,10\n60,0\n")
            out = os.path.join(d, "out")
            r = run(TRIAL, "--mode", "C", "--shape", shape, "--subject", "1", "--out", out, "--timeout-s", "2",
                    "--no-metrics")
            self.assertEqual(r.returncode, 3, r.stderr)
            self.assertIn("shape mine.csv", r.stdout)
            rows = pathlib.Path(out, "shape.csv").read_text().splitlines()
            self.assertEqual(rows, ["x_m,y_m", "-0.06,0", "0,0.01", "0.06,0"])
            bad = os.path.join(d, "bad.csv")
            pathlib.Path(bad).write_text("x,y\n0,0\n1,1\n")
            r = run(TRIAL, "--mode", "C", "--shape", bad, "--subject", "1", "--out", out)
            self.assertEqual(r.returncode, 1)
            self.assertIn("header", r.stderr)


class KeyedTrial(unittest.TestCase):
    """Trials on a store of other keys (--keys) and on the TEST store file."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.store = write_store(os.path.join(cls.tmp.name, "other.keys"))
        cls.dir_other = os.path.join(cls.tmp.name, "other")
        cls.dir_test = os.path.join(cls.tmp.name, "test")
        cls.dir_default = os.path.join(cls.tmp.name, "default")
        common = ["--mode", "U", "--shape", "S", "--subject", "2", "--seed", "5", "--timeout-s", "3"]
        cls.r_other = run(TRIAL, *common, "--out", cls.dir_other, "--keys", cls.store)
        cls.r_test = run(TRIAL, *common, "--out", cls.dir_test, "--no-metrics", "--quiet", "--keys",
                         str(REPO / "config" / "test.keys"))
        cls.r_default = run(TRIAL, *common, "--out", cls.dir_default, "--no-metrics", "--quiet")
        cls.log_other = os.path.join(cls.dir_other, "trial.log")

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_a_trial_runs_on_other_keys(self):
        self.assertEqual(self.r_other.returncode, 3, self.r_other.stderr)  # the timeout: it engaged and cut
        text = pathlib.Path(self.log_other).read_text()
        hellos = frames(text, "150") + frames(text, "151")
        sessions = frames(text, "158")
        self.assertEqual(len(hellos), 2)  # one per node: the first KEY_SESSION answers it
        self.assertEqual(len(sessions), 2)
        self.assertEqual(sorted(d[4] for _, _, d in hellos), [3, 4])  # KeyId (bits 32-39): the store's
        states = frames(text, "111")
        self.assertGreater(len(states), 2000)
        m = json.loads(pathlib.Path(self.dir_other, "metrics.json").read_text())
        self.assertIn("master 3, slave 4, console 5", m["trial"]["keys"])

    def test_no_key_is_ever_written(self):
        blobs = [pathlib.Path(self.dir_other, f).read_bytes() for f in os.listdir(self.dir_other)]
        blobs += [self.r_other.stdout.encode(), self.r_other.stderr.encode()]
        blobs += [pathlib.Path(self.dir_test, "trial.log").read_bytes()]
        for b in blobs:
            for _, (_, k) in OTHER_KEYS.items():
                self.assertNotIn(k.encode(), b.lower())
                self.assertNotIn(bytes.fromhex(k).hex().upper().encode(), b)
            for t in TEST_KEY_TEXT:
                self.assertNotIn(t, b)
                self.assertNotIn(t.hex().upper().encode(), b)

    def test_the_test_store_file_is_the_default(self):
        self.assertEqual(self.r_test.returncode, 3, self.r_test.stderr)
        self.assertEqual(pathlib.Path(self.dir_test, "trial.log").read_bytes(),
                         pathlib.Path(self.dir_default, "trial.log").read_bytes())
        other = pathlib.Path(self.log_other).read_bytes()
        self.assertNotEqual(other, pathlib.Path(self.dir_default, "trial.log").read_bytes())

    def test_replay_needs_the_same_store(self):
        r = run(REPLAY, self.log_other, "--compare", "--keys", self.store)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn(" 0 of", r.stderr)
        self.assertIn("keys " + self.store, r.stderr)
        self.assertEqual(box_lines(pathlib.Path(self.log_other).read_text()), r.stdout.splitlines())
        # The TEST keys: the first KEY_SESSION's MAC already differs, and the
        # nodes' KEY_HELLO fails under them, so the box never keys the links.
        r = run(REPLAY, self.log_other, "--compare")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("(first: cycle 1)", r.stderr)
        self.assertFalse(any(d[3] & 0x0F in (2, 3) for _, _, d in frames(r.stdout, "130")))  # never engaged

    def test_replay_needs_the_recorded_handshake(self):
        # KEY_HELLO lines removed: the replayed box never answers, derives no
        # node key, so every state fails (not yet keyed), commands go out with
        # MAC 0 and the engage is refused.
        lines = pathlib.Path(self.log_other).read_text().splitlines()
        kept = [ln for ln in lines if ln.split()[2].split("#")[0] not in ("150", "151")]
        self.assertEqual(len(lines) - len(kept), 2)
        with tempfile.TemporaryDirectory() as d:
            p = os.path.join(d, "no_hello.log")
            pathlib.Path(p).write_text("\n".join(kept) + "\n")
            r = run(REPLAY, p, "--compare", "--keys", self.store)
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertEqual(frames(r.stdout, "158"), [])  # no KEY_SESSION: nothing asked for one
        self.assertFalse(any(d[3] & 0x0F in (2, 3) for _, _, d in frames(r.stdout, "130")))


class FullTrial(unittest.TestCase):
    def test_completes_with_metrics_matching_the_runner(self):
        with tempfile.TemporaryDirectory() as d:
            r = run(TRIAL, "--mode", "T", "--shape", "L", "--subject", "1", "--out", d)
            self.assertEqual(r.returncode, 0, r.stderr + r.stdout)
            self.assertIn("completed", r.stdout)
            m = json.loads(pathlib.Path(d, "metrics.json").read_text())
            for k in ("time_s", "error_mm", "max_lat_N", "mean_lat_N", "roughness_mm"):
                self.assertIsInstance(m[k], float, k)
            self.assertEqual(m["outcome"], "completed")
            t = m["trial"]
            self.assertEqual((t["mode"], t["shape"], t["subject"], t["seed"]), ("T", "L", 1, 1))
            # The analysis's notion of the trial (first in-contact SLAVE_STATE to
            # the last sample) is the runner's start and completion.
            self.assertAlmostEqual(m["time_s"], t["completion_time_s"], delta=0.0015)
            # Speed is wall time on a shared machine: reported, never asserted
            # (the benchmarks measure it); only that it was measured.
            self.assertGreater(t["x_real_time"], 0.0)
            self.assertLess(m["error_mm"], 5.0)


if __name__ == "__main__":
    unittest.main()
