"""cutbox-analyze end to end on a synthetic candump log."""

import csv
import importlib.machinery
import importlib.util
import io
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout

import numpy as np

import _support as S
from cutbox_analysis.metrics import trial_metrics

SCRIPT = os.path.join(S.ANALYSIS_DIR, "cutbox-analyze")


def load_script(path, name):
    loader = importlib.machinery.SourceFileLoader(name, path)
    spec = importlib.util.spec_from_loader(name, loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


def run_main(mod, argv):
    """(exit code, stdout, stderr) of an in-process run of a CLI's main()."""
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = mod.main(argv)
        except SystemExit as e:
            code = e.code
    return code, out.getvalue(), err.getvalue()


def synthetic_trial():
    """A cut along the outer offset curve (0.5 mm) of a bent target, in metres.

    Target: (0, 0) -> (60, 0) -> (100, 40) mm (a left turn). The path runs at
    y = -0.5 mm, around the corner on a 0.5 mm arc about the vertex, then
    0.5 mm right of the second segment: every cut sample is exactly 0.5 mm
    from the target. The blade yaw follows the path; the force is a drag
    along the blade plus a known lateral part L(i) along l(a).
    """
    off = 0.5e-3
    step = 0.02e-3  # 20 mm/s at 1 kHz
    n1 = int(round(0.06 / step))
    p1 = np.column_stack([np.arange(n1) * step, np.full(n1, -off)])
    a1 = np.zeros(n1)
    ang = np.linspace(-np.pi / 2, -np.pi / 4, 40, endpoint=False)
    p2 = np.column_stack([0.06 + off * np.cos(ang), off * np.sin(ang)])
    a2 = ang + np.pi / 2
    d = np.array([1.0, 1.0]) / math.sqrt(2)
    n3 = int(round(math.hypot(0.04, 0.04) / step))
    start = np.array([0.06, 0.0]) + off * np.array([d[1], -d[0]])
    p3 = start + np.arange(n3)[:, None] * step * d
    a3 = np.full(n3, np.pi / 4)
    cut = np.vstack([p1, p2, p3])
    yaw = np.concatenate([a1, a2, a3])
    nc = len(cut)
    lat = 1.0 + 0.5 * np.sin(np.arange(nc) / 50.0)
    drag = 3.0
    u = np.column_stack([np.cos(yaw), np.sin(yaw)])
    l = np.column_stack([-np.sin(yaw), np.cos(yaw)])
    fe = drag * u + lat[:, None] * l
    # approach from above (not in contact), cut at z = -2 mm, lift off
    n_app, n_lift = 200, 100
    x = np.concatenate([np.full(n_app, cut[0, 0]), cut[:, 0], np.full(n_lift, cut[-1, 0])])
    y = np.concatenate([np.full(n_app, cut[0, 1]), cut[:, 1], np.full(n_lift, cut[-1, 1])])
    z = np.concatenate([np.linspace(0.01, 0.0005, n_app), np.full(nc, -0.002), np.full(n_lift, 0.005)])
    a = np.concatenate([np.zeros(n_app), yaw, np.full(n_lift, yaw[-1])])
    fx = np.concatenate([np.zeros(n_app), fe[:, 0], np.zeros(n_lift)])
    fy = np.concatenate([np.zeros(n_app), fe[:, 1], np.zeros(n_lift)])
    fz = np.concatenate([np.zeros(n_app), np.full(nc, 4.0), np.zeros(n_lift)])
    contact = np.concatenate([np.zeros(n_app, bool), np.ones(nc, bool), np.zeros(n_lift, bool)])
    target = np.array([[0.0, 0.0], [0.06, 0.0], [0.1, 0.04]])
    return dict(x=x, y=y, z=z, yaw=a, fe_x=fx, fe_y=fy, fe_z=fz, contact=contact, lat=lat, target=target)


def write_log(path, tr, corrupt_index=50):
    slave = S.load_canmatrix_frame(S.TEST_DBC, "SLAVE_STATE")
    master = S.load_canmatrix_frame(S.TEST_DBC, "MASTER_STATE")
    lines = ["# synthetic cutbox trial"]
    t0 = 1_700_000_000_000_000
    for i in range(len(tr["x"])):
        v = {"Px": tr["x"][i], "Py": tr["y"][i], "Pz": tr["z"][i], "Yaw": tr["yaw"][i], "Fex": tr["fe_x"][i],
             "Fey": tr["fe_y"][i], "Fez": tr["fe_z"][i], "EchoCycle": i, "Enabled": 1}
        d = bytearray(S.encode_frame(slave, v, i, 0xCB03))
        if i == corrupt_index:
            d[30] ^= 0x40
        lines.append(S.candump_line(t0 + 1000 * i + 300, "vcan1", 0x111, bytes(d)))
        m = S.encode_frame(master, {"Px": 0.3, "Py": 0.1, "Pz": 0.0, "Yaw": 0.0, "EchoCycle": i, "Deadman": 1}, i, 0xCB02)
        lines.append(S.candump_line(t0 + 1000 * i + 200, "vcan0", 0x110, m))
        if i == 100:
            lines.append("(1700000000.1000xx) vcan1 111##1DEAD")
            lines.append("random text")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


class AnalyzeEndToEnd(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="cutbox-analyze-")
        cls.tr = synthetic_trial()
        cls.log = os.path.join(cls.tmp, "trial.log")
        write_log(cls.log, cls.tr)
        cls.shape = os.path.join(cls.tmp, "bent.csv")
        with open(cls.shape, "w") as f:
            f.write("# bent line B\nx_mm,y_mm\n0,0\n60,0\n100,40\n")
        cls.mod = load_script(SCRIPT, "cutbox_analyze")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def expected(self):
        tr = self.tr
        c = tr["contact"]
        n = len(c)
        t = np.arange(n) * 1e-3
        first = np.flatnonzero(c)[0]
        lat = tr["lat"]
        return {"time_s": t[-1] - t[first], "error_mm": 0.5, "max_lat_N": np.abs(lat).max(), "mean_lat_N": np.abs(lat).mean()}

    def test_metrics_from_the_log(self):
        out_json = os.path.join(self.tmp, "m.json")
        plots = os.path.join(self.tmp, "plots")
        results = os.path.join(self.tmp, "results.csv")
        cmd = [S.PYTHON, SCRIPT, self.log, "--shape", self.shape, "--dbc", S.TEST_DBC, "--json", out_json,
               "--plots", plots, "--results", results, "--subject", "s01", "--mode", "C", "--shape-label", "B"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(out_json) as f:
            got = json.load(f)
        exp = self.expected()
        self.assertAlmostEqual(got["time_s"], exp["time_s"], places=9)
        self.assertAlmostEqual(got["error_mm"], 0.5, delta=2e-4)  # positions quantised at 0.1 um
        self.assertAlmostEqual(got["max_lat_N"], exp["max_lat_N"], delta=2e-4)  # forces at 0.1 mN
        self.assertAlmostEqual(got["mean_lat_N"], exp["mean_lat_N"], delta=2e-4)
        # roughness: the same samples (quantised as on the bus) through trial_metrics
        tr = self.tr
        q = lambda v, s: np.round(v / s) * s
        ok = np.ones(len(tr["x"]), bool)
        ok[50] = False  # the corrupted frame (approach phase) is dropped
        ref = trial_metrics(np.arange(len(ok))[ok] * 1e-3, q(tr["x"], 1e-7)[ok], q(tr["y"], 1e-7)[ok], q(tr["yaw"], 1e-7)[ok],
                            q(tr["fe_x"], 1e-4)[ok], q(tr["fe_y"], 1e-4)[ok], tr["contact"][ok], tr["target"])
        self.assertAlmostEqual(got["roughness_mm"], ref["roughness_mm"], delta=1e-9)
        self.assertLess(got["roughness_mm"], 0.05)
        self.assertEqual(got["roughness_filter"], ref["roughness_filter"])
        info = got["info"]
        self.assertEqual(info["decode"]["bad_crc"], 1)
        self.assertEqual(info["log_stats"]["malformed"], 2)
        self.assertEqual(info["iface"], "vcan1")
        self.assertEqual(info["n_contact"], int(tr["contact"].sum()))
        self.assertEqual((got["subject"], got["mode"], got["shape"]), ("s01", "C", "B"))
        for name in ("trial_path.png", "lateral_force.png"):
            with open(os.path.join(plots, name), "rb") as f:
                self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
        with open(results) as f:
            rows = list(csv.reader(f))
        self.assertEqual(rows[0], ["subject", "mode", "shape", "time_s", "error_mm", "max_lat_N", "mean_lat_N", "roughness_mm"])
        self.assertEqual(rows[1][:3], ["s01", "C", "B"])
        self.assertAlmostEqual(float(rows[1][4]), got["error_mm"], places=6)
        self.assertIn("error_mm", p.stdout)

    def test_contact_by_force(self):
        code, out, err = run_main(self.mod, [self.log, "--shape", self.shape, "--dbc", S.TEST_DBC, "--contact-force", "0.5",
                                             "--json", os.path.join(self.tmp, "f.json")])
        self.assertEqual(code, 0, err)
        with open(os.path.join(self.tmp, "f.json")) as f:
            got = json.load(f)
        self.assertIn("|f_e| > 0.5 N", got["info"]["contact_rule"])
        self.assertAlmostEqual(got["error_mm"], 0.5, delta=2e-4)
        self.assertAlmostEqual(got["time_s"], self.expected()["time_s"], places=9)

    def test_contact_z_threshold_moves_the_start(self):
        # with Z = 1 mm the last approach samples (z < 1 mm) count as contact
        code, out, err = run_main(self.mod, [self.log, "--shape", self.shape, "--dbc", S.TEST_DBC, "--contact-z", "0.001",
                                             "--json", os.path.join(self.tmp, "z.json")])
        self.assertEqual(code, 0, err)
        with open(os.path.join(self.tmp, "z.json")) as f:
            got = json.load(f)
        self.assertGreater(got["time_s"], self.expected()["time_s"])

    def test_usage_errors_exit_2(self):
        p = subprocess.run([S.PYTHON, SCRIPT], capture_output=True, text=True, timeout=60)
        self.assertEqual(p.returncode, 2)
        self.assertIn("usage", p.stderr)
        for argv in (
            [self.log],  # no --shape
            [self.log, "--shape", self.shape, "--contact-z", "0", "--contact-force", "1"],
            [self.log, "--shape", self.shape, "--contact-force", "abc"],
            [self.log, "--shape", self.shape, "--contact-force", "-1"],
            [self.log, "--shape", self.shape, "--results", "r.csv"],
            [self.log, "--shape", self.shape, "--bogus"],
        ):
            code, _, err = run_main(self.mod, argv)
            self.assertEqual(code, 2, argv)
            self.assertIn("usage", err)

    def test_bad_inputs_exit_1_with_a_message(self):
        bad_shape = os.path.join(self.tmp, "bad_shape.csv")
        with open(bad_shape, "w") as f:
            f.write("a,b\n1,2\n")
        master_only = os.path.join(self.tmp, "master_only.log")
        with open(self.log) as f, open(master_only, "w") as g:
            g.writelines(line for line in f if " 110##" in line)
        cases = [
            ([os.path.join(self.tmp, "missing.log"), "--shape", self.shape, "--dbc", S.TEST_DBC], "cannot read log"),
            ([self.tmp, "--shape", self.shape, "--dbc", S.TEST_DBC], "cannot read log"),  # a directory
            ([self.log, "--shape", self.shape, "--dbc", "/nonexistent/cutbox.dbc"], "/nonexistent/cutbox.dbc"),
            ([self.log, "--shape", bad_shape, "--dbc", S.TEST_DBC], "x_m,y_m"),
            ([self.log, "--shape", os.path.join(self.tmp, "nope.csv"), "--dbc", S.TEST_DBC], "nope.csv"),
            ([master_only, "--shape", self.shape, "--dbc", S.TEST_DBC], "no valid SLAVE_STATE"),
            ([self.log, "--shape", self.shape, "--dbc", S.TEST_DBC, "--contact-z", "-1"], "no in-contact sample"),
        ]
        for argv, text in cases:
            code, _, err = run_main(self.mod, argv)
            self.assertEqual(code, 1, (argv, err))
            self.assertIn(text, err, argv)


class CommandLineConventions(unittest.TestCase):
    """Every Python tool of host_tools/analysis: --help on stdout exit 0,
    --version as the C++ tools print it (host_tools/support/cutbox_version.py),
    a usage error on stderr with the usage, exit 2."""

    TOOLS = ("cutbox-analyze", "cutbox-report", "cutbox-study", "bench_metrics.py")

    def test_help_version_usage_error(self):
        for tool in self.TOOLS:
            path = os.path.join(S.ANALYSIS_DIR, tool)
            with self.subTest(tool=tool):
                r = subprocess.run(["/usr/bin/python3", path, "--help"], capture_output=True, text=True, timeout=120)
                self.assertEqual((r.returncode, r.stderr), (0, ""))
                self.assertTrue(r.stdout.startswith(f"usage: {tool}"), r.stdout[:200])
                r = subprocess.run(["/usr/bin/python3", path, "--version"], capture_output=True, text=True, timeout=120,
                                   env=dict(os.environ, CUTBOX_GIT_COMMIT="abc123"))
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertRegex(r.stdout, rf"^{re.escape(tool)} abc123 \(parameter schema (0x[0-9A-F]{{8}} v\d+|unknown)\)\n$")
                r = subprocess.run(["/usr/bin/python3", path, "--no-such-flag"], capture_output=True, text=True,
                                   timeout=120)
                self.assertEqual(r.returncode, 2)
                self.assertEqual(r.stdout, "")
                self.assertIn(f"usage: {tool}", r.stderr)


if __name__ == "__main__":
    unittest.main()
