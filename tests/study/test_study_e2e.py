"""A 5-subject study with the real cutbox-trial, end to end (docs/study.md: a
5-subject study runs in CI).

The binary comes from $CUTBOX_BIN_DIR (ctest sets it to the build's bin
directory). Without the variable the test is skipped with that reason; with
it, a missing binary is a failure.
"""

import csv
import json
import os
import shutil
import subprocess
import tempfile
import unittest

import _study_support as S
from cutbox_analysis import METRIC_NAMES

SUBJECTS = 5


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class RealStudy(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        bin_dir = os.environ.get("CUTBOX_BIN_DIR")
        if not bin_dir:
            raise unittest.SkipTest("CUTBOX_BIN_DIR is not set (ctest sets it to the build's bin directory)")
        cls.trial = os.path.join(bin_dir, "cutbox-trial")
        cls.tmp = tempfile.mkdtemp(prefix="cutbox-study-e2e-")
        cls.out = os.path.join(cls.tmp, "study")
        cls.p = None
        if os.access(cls.trial, os.X_OK):
            cls.p = subprocess.run([S.PYTHON, S.STUDY, "--subjects", str(SUBJECTS), "--out", cls.out, "--jobs", "2",
                                    "--seed", "1", "--trial-plots", "first", "--trial-bin", cls.trial],
                                   capture_output=True, text=True, timeout=1200)

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def setUp(self):
        self.assertTrue(os.access(self.trial, os.X_OK), f"{self.trial} is missing (build the cutbox-trial target)")

    def test_study_runs_and_every_trial_completes(self):
        self.assertEqual(self.p.returncode, 0, self.p.stderr[-3000:])
        trials = read_csv(os.path.join(self.out, "trials.csv"))
        self.assertEqual(len(trials), SUBJECTS * 9)
        bad = [(t["subject"], t["mode"], t["shape"], t["outcome"], t["message"]) for t in trials
               if t["outcome"] != "completed"]
        self.assertEqual(bad, [])
        self.assertIn(f"{SUBJECTS * 9}/{SUBJECTS * 9} trials completed", self.p.stdout)
        self.assertIn("| C | S |", self.p.stdout)
        for t in trials:  # simulated time passed, the log had contact samples
            self.assertGreater(float(t["sim_s"]), float(t["time_s"]))
            self.assertFalse(os.path.exists(os.path.join(t["dir"], "trial.csv")))  # --no-csv by default
            self.assertTrue(os.path.exists(os.path.join(t["dir"], "trial.log")))  # the record
            self.assertGreater(int(t["n_contact"]), 1000)

    def test_results_csv(self):
        with open(os.path.join(self.out, "results.csv")) as f:
            lines = f.read().splitlines()
        self.assertEqual(lines[0], S.HEADER)
        rows = read_csv(os.path.join(self.out, "results.csv"))
        self.assertEqual(len(rows), SUBJECTS * 9)
        self.assertEqual({(r["subject"], r["mode"], r["shape"]) for r in rows},
                         {(f"s{s:02d}", m, sh) for s in range(1, SUBJECTS + 1) for m in "TUC" for sh in "LBS"})
        for r in rows:
            vals = [float(r[k]) for k in METRIC_NAMES]
            self.assertTrue(all(v >= 0 for v in vals), r)
            self.assertGreater(float(r["time_s"]), 1.0)

    def test_report_anova_figures_manifest(self):
        with open(os.path.join(self.out, "anova.json")) as f:
            a = json.load(f)
        for m in METRIC_NAMES:
            res = a["metrics"][m]
            self.assertEqual(res["n_subjects"], SUBJECTS, m)
            self.assertEqual([e["effect"] for e in res["effects"]], ["mode", "shape", "mode:shape"], m)
        with open(os.path.join(self.out, "fig4.png"), "rb") as f:
            self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
        for cell in ("s01_T_L", "s01_C_S"):
            for png in ("trial_path.png", "lateral_force.png"):
                self.assertGreater(os.path.getsize(os.path.join(self.out, "trials", cell, png)), 1000)
        with open(os.path.join(self.out, "report.md")) as f:
            rep = f.read()
        for part in ("## Mean ± SEM", "## Paper's claims", "## ANOVA", "Table I"):
            self.assertIn(part, rep)
        with open(os.path.join(self.out, "manifest.json")) as f:
            man = json.load(f)
        self.assertEqual(man["subjects"], SUBJECTS)
        self.assertEqual(sorted(man["order"]), [f"s{s:02d}" for s in range(1, SUBJECTS + 1)])
        listing = subprocess.run([self.trial, "--list-models"], capture_output=True, text=True, timeout=60).stdout
        self.assertEqual([c["key"] for c in man["models"]["constants"]], [ln.split()[0] for ln in listing.splitlines()])
        self.assertEqual(man["trial_bin"]["path"], os.path.abspath(self.trial))
        self.assertEqual(man["outcomes"], {"completed": SUBJECTS * 9})
        self.assertGreater(man["speed_x_real_time"], 1.0)

    def test_metrics_from_the_trials_frames_are_the_candump_logs_to_the_bit(self):
        """The study computes each trial's metrics from the slave_state.bin the
        trial writes (its SLAVE_STATE frames, no text to parse); the candump log
        trial.log stays the record. On subject 1's nine trials (every mode and
        shape): the same frames, and the five metrics, the sample counts and the
        decoder's counters decoded from trial.log are those from slave_state.bin
        exactly (tolerance 0: the same bytes through the same decoder)."""
        from cutbox_analysis.canlog import read_candump, read_frames_bin
        from cutbox_analysis.trial import analyze_frames_bin, analyze_log

        rows = [t for t in read_csv(os.path.join(self.out, "trials.csv")) if t["subject"] == "s01"]
        self.assertEqual(len(rows), 9)
        for t in rows:
            with self.subTest(trial=t["dir"]):
                log, bin_, shape = (os.path.join(t["dir"], n) for n in ("trial.log", "slave_state.bin", "shape.csv"))
                a = read_candump(log, ids=[0x111]).series[0x111]
                b = read_frames_bin(bin_).series[0x111]
                for k in ("t_us", "iface", "length", "fd", "data"):
                    self.assertTrue((getattr(a, k) == getattr(b, k)).all(), k)
                from_log, from_bin = analyze_log(log, shape), analyze_frames_bin(bin_, shape)
                for k in METRIC_NAMES:
                    self.assertEqual(from_log[k], from_bin[k], k)
                    self.assertEqual(f"{from_bin[k]:.9g}", t[k], k)  # what trials.csv holds
                for k in ("n_samples", "n_contact", "decode", "iface", "t0_us"):
                    self.assertEqual(from_log["info"][k], from_bin["info"][k], k)

    def test_rerun_is_identical_and_matches_the_trials_own_analysis(self):
        """Subject 1's S trials again, one process at a time, in a 1-subject
        study with the binary's own metrics.json: the same numbers (the
        order, --jobs and N do not change a trial), and the binary's analysis
        agrees with the study's in-process one."""
        out = os.path.join(self.tmp, "again")
        p = subprocess.run([S.PYTHON, S.STUDY, "--subjects", "1", "--out", out, "--jobs", "1", "--seed", "1",
                            "--shapes", "S", "--trial-plots", "none", "--trial-metrics", "--quiet",
                            "--trial-bin", self.trial], capture_output=True, text=True, timeout=600)
        self.assertEqual(p.returncode, 0, p.stderr[-3000:])
        first = {(r["mode"], r["shape"]): r for r in read_csv(os.path.join(self.out, "results.csv"))
                 if r["subject"] == "s01"}
        again = read_csv(os.path.join(out, "results.csv"))
        self.assertEqual(len(again), 3)
        for r in again:
            self.assertEqual(r, first[(r["mode"], r["shape"])])
        for t in read_csv(os.path.join(out, "trials.csv")):
            # the binary's analysis decodes trial.log, the study's slave_state.bin: the same frames
            self.assertEqual(float(t["trial_metrics_diff"]), 0.0, t)


if __name__ == "__main__":
    unittest.main()
