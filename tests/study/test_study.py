"""cutbox-study and cutbox_analysis/study.py, on a stand-in trial binary
(fake_trial.py: known metrics per mode, failure injection) and hand-made data."""

import csv
import io
import json
import math
import os
import shutil
import stat
import tempfile
import unittest
from collections import Counter

import numpy as np
import pandas as pd

import _study_support as S
from cutbox_analysis import RESULT_COLUMNS, study as st
from cutbox_analysis.stats import analyze_metric

CELLS = [(m, s) for m in "TUC" for s in "LBS"]


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class Order(unittest.TestCase):
    def test_every_subject_runs_every_cell_once(self):
        o = st.trial_order(7, seed=3)
        self.assertEqual(sorted(o), list(range(1, 8)))
        for s, cells in o.items():
            self.assertEqual(len(cells), 9)
            self.assertEqual(sorted(cells), sorted(CELLS), s)

    def test_reproducible_per_seed_and_seed_changes_it(self):
        self.assertEqual(st.trial_order(12, seed=5), st.trial_order(12, seed=5))
        a, b = st.trial_order(12, seed=5), st.trial_order(12, seed=6)
        self.assertNotEqual(a, b)
        self.assertGreater(sum(a[s] != b[s] for s in a), 8)
        # orders are randomized: not all subjects share one order
        self.assertGreater(len({tuple(v) for v in a.values()}), 8)

    def test_position_balanced_in_full_blocks(self):
        for n, seed in ((9, 1), (18, 42)):
            o = st.trial_order(n, seed=seed)
            for pos in range(9):
                c = Counter(o[s][pos] for s in o)
                self.assertEqual(sorted(c), sorted(CELLS), (n, pos))
                self.assertEqual(set(c.values()), {n // 9}, (n, pos))

    def test_prefix_stable(self):
        small, big = st.trial_order(5, seed=9), st.trial_order(12, seed=9)
        self.assertEqual(small, {s: big[s] for s in small})

    def test_other_designs(self):
        o = st.trial_order(6, modes=("T", "C"), shapes=("L", "B", "S"), seed=2)
        for pos in range(6):
            self.assertEqual(len({o[s][pos] for s in o}), 6)
        with self.assertRaises(ValueError):
            st.trial_order(0)

    def test_plan_follows_the_order(self):
        specs, rec = st.plan_trials("main", "/x", 2, ("T", "U", "C"), ("L", "B", "/a/my_shape.csv"), 4)
        self.assertEqual(len(specs), 18)
        self.assertEqual([sp.subject for sp in specs[:9]], ["s01"] * 9)
        self.assertEqual([f"{sp.mode}/{sp.shape}" for sp in specs[:9]], rec["s01"])
        self.assertEqual([sp.position for sp in specs[9:]], list(range(1, 10)))
        mine = [sp for sp in specs if sp.shape == "my_shape"]
        self.assertEqual({sp.shape_arg for sp in mine}, {"/a/my_shape.csv"})
        self.assertEqual(specs[0].out_dir, os.path.join("/x", "trials", specs[0].name))


class Models(unittest.TestCase):
    def test_parse_listing(self):
        c = st.parse_models_listing("# comment\nclay.k 120 N/m 1\n\nop.delay_s 0.15 s 0\n")
        self.assertEqual([(x.key, x.value, x.unit, x.sensitivity) for x in c],
                         [("clay.k", 120.0, "N/m", True), ("op.delay_s", 0.15, "s", False)])
        for bad in ("a 1 m", "a x m 1", "a 1 m 2", ""):
            with self.assertRaises(st.StudyError, msg=bad):
                st.parse_models_listing(bad)

    def test_variants(self):
        c = st.parse_models_listing("a 120 N 1\nb 2 s 0\nc -0.4 m 1\n")
        v = st.sensitivity_variants(c)
        self.assertEqual([(x["key"], x["direction"]) for x in v], [("a", "-50%"), ("a", "+50%"), ("c", "-50%"),
                                                                   ("c", "+50%")])
        self.assertEqual([x["value"] for x in v], [60.0, 180.0, -0.2, -0.6000000000000001])
        self.assertEqual(v[0]["set"], "a=60")
        self.assertEqual(len({x["label"] for x in v}), 4)
        v2 = st.sensitivity_variants(c, 0.25, keys=["b"])
        self.assertEqual([x["value"] for x in v2], [1.5, 2.5])
        with self.assertRaises(st.StudyError):
            st.sensitivity_variants(c, keys=["nope"])

    def test_params_info_from_cutbox_param(self):
        tmp = tempfile.mkdtemp(prefix="cutbox-params-")
        try:
            os.makedirs(os.path.join(tmp, "bin"))
            os.makedirs(os.path.join(tmp, "config"))
            tool = os.path.join(tmp, "bin", "cutbox-param")
            with open(tool, "w") as f:  # prints what cutbox-param show prints, for the image it is given
                f.write("#!/bin/sh\n[ \"$1\" = show ] || exit 1\necho \"image     $2\"\n"
                        "echo 'schema    hash 0x64234884, version 1 (this build'\\''s)'\n"
                        "echo 'crc32     0xFE3C4CCD CRC-32/ISO-HDLC, ok'\necho 'values    68, 0 differ from the defaults'\n")
            os.chmod(tool, 0o755)
            trial = os.path.join(tmp, "bin", "cutbox-trial")
            none = st.params_info(trial, None)
            self.assertIn("no ", none["note"])  # no default.cbp yet
            open(os.path.join(tmp, "config", "default.cbp"), "wb").close()
            p = st.params_info(trial, None)
            self.assertEqual((p["used"], p["schema_hash"], p["image_crc32"]), ("schema defaults", "0x64234884",
                                                                               "0xFE3C4CCD"))
            os.remove(tool)
            self.assertIn("no cutbox-param next to", st.params_info(trial, None)["note"])
        finally:
            shutil.rmtree(tmp)

    def test_list_models_of_the_fake(self):
        c = st.list_models(S.FAKE_TRIAL, sets=("clay.k_lat=150",))
        self.assertEqual({x.key: x.value for x in c}["clay.k_lat"], 150.0)
        self.assertEqual([x.key for x in c if x.sensitivity], ["clay.k_lat", "op.gain"])


def ranked_df(order, seed=0, n=8, noise=0.05, metric_orders=None):
    """Hand-made results: every metric ranks the modes as `order` (lowest
    first), unless metric_orders gives another order for a metric."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n):
        for m in "TUC":
            for sh in "LBS":
                r = {"subject": f"s{s:02d}", "mode": m, "shape": sh}
                for k in RESULT_COLUMNS[3:]:
                    o = (metric_orders or {}).get(k, order)
                    r[k] = 1.0 + o.index(m) + rng.normal(0, noise)
                rows.append(r)
    return pd.DataFrame(rows, columns=RESULT_COLUMNS)


def analyses(df):
    return {k: analyze_metric(df, k) for k in RESULT_COLUMNS[3:]}


class Ranking(unittest.TestCase):
    def test_mode_ranking(self):
        order, means = st.mode_ranking(ranked_df("CUT"), "error_mm")
        self.assertEqual(order, ["C", "U", "T"])
        self.assertAlmostEqual(means["T"], 3.0, delta=0.05)

    def test_same_ranking_holds(self):
        b, v = ranked_df("CUT", 0), ranked_df("CUT", 1)
        c = st.compare_rankings(b, v, analyses(b), analyses(v))
        for k in RESULT_COLUMNS[3:]:
            self.assertTrue(c[k]["holds"], k)
            self.assertTrue(c[k]["best_holds"], k)
            self.assertEqual(c[k]["reversed_sig_pairs"], [])
            self.assertEqual(c[k]["lost_sig_pairs"], [])
            self.assertEqual(c[k]["baseline"], "C<U<T")
            self.assertLess(c[k]["variant_mode_p"], 0.001)

    def test_changed_ranking_and_reversed_pairs(self):
        b = ranked_df("CUT", 1)  # seeds 1 and 2: no significant interaction, main-effect pairs
        v = ranked_df("CUT", 2, metric_orders={"error_mm": "UCT", "max_lat_N": "TUC"})
        c = st.compare_rankings(b, v, analyses(b), analyses(v))
        e = c["error_mm"]
        self.assertFalse(e["holds"])
        self.assertFalse(e["best_holds"])
        self.assertEqual(e["variant"], "U<C<T")
        self.assertEqual(e["reversed_sig_pairs"], ["C<U"])
        m = c["max_lat_N"]
        self.assertEqual(m["variant"], "T<U<C")
        self.assertEqual(sorted(m["reversed_sig_pairs"]), ["C<T", "C<U", "U<T"])
        self.assertTrue(c["mean_lat_N"]["holds"])

    def test_lost_significance(self):
        b = ranked_df("CUT", 1)
        v = ranked_df("CUT", 2)  # same order of the true means, drowned in noise
        rng = np.random.default_rng(3)
        noise = pd.Series(rng.normal(0, 2.0, len(v)), index=v.index)
        noise -= noise.groupby(v["mode"]).transform("mean")  # mode means exactly 1, 1.01, 1.02: order kept
        v["error_mm"] = 1.0 + v["mode"].map({"C": 0.0, "U": 0.01, "T": 0.02}) + noise
        c = st.compare_rankings(b, v, analyses(b), analyses(v))
        self.assertTrue(c["error_mm"]["holds"])
        self.assertEqual(c["error_mm"]["reversed_sig_pairs"], [])
        self.assertTrue(c["error_mm"]["lost_sig_pairs"])

    def test_missing_mode_does_not_hold(self):
        b = ranked_df("CUT", 0)
        v = ranked_df("CUT", 1)
        v.loc[v["mode"] == "U", "error_mm"] = math.nan
        c = st.compare_rankings(b, v)
        self.assertFalse(c["error_mm"]["holds"])
        self.assertEqual(c["error_mm"]["variant"], "C<T")


class Table1(unittest.TestCase):
    def test_pairs_vs_paper_main_effects(self):
        df = ranked_df("CUT", 1)  # no significant interaction: main-effect pairs as in the paper's Table I
        t = {r["metric"]: r for r in st.table1_comparison(analyses(df))}
        self.assertEqual([f["found"] for f in t["error_mm"]["paper_found"]], ["main effect"] * 3)
        self.assertEqual([f["direction"] for f in t["error_mm"]["paper_found"]], ["U<T", "C<U", "C<T"])
        self.assertEqual(t["error_mm"]["ours_only"], [])
        self.assertEqual(len(t["time_s"]["ours_only"]), 3)  # the paper has none for time
        # the paper's simple pairs of the max lateral force are found in a main effect
        self.assertEqual([f["found"] for f in t["max_lat_N"]["paper_found"]], ["main effect"] * 3)
        md = st.table1_markdown(list(t.values()))
        self.assertIn("| error_mm | T vs U, U vs C, T vs C | T vs U: yes (main effect; U<T);", md)

    def test_pairs_vs_paper_simple_effects(self):
        # C < U < T in B and S only, nothing in L: the interaction is significant
        df = ranked_df("CUT", 1)
        for k in RESULT_COLUMNS[3:]:
            df.loc[df["shape"] == "L", k] = 1.0 + np.random.default_rng(5).normal(0, 0.05, (df["shape"] == "L").sum())
        t = {r["metric"]: r for r in st.table1_comparison(analyses(df))}
        self.assertEqual(t["error_mm"]["kind"], "simple main effects")
        self.assertEqual([f["found"] for f in t["error_mm"]["paper_found"]], ["within B,S"] * 3)
        m = {f["pair"]: f["found"] for f in t["max_lat_N"]["paper_found"]}
        self.assertEqual(m, {("T", "C", "B"): "within B", ("T", "C", "S"): "within S", ("T", "U", "S"): "within S"})
        # T-U within B is significant here, not in the paper's Table I
        self.assertEqual([o[:3] for o in t["max_lat_N"]["ours_only"]], [("T", "U", "B"), ("U", "C", "B"),
                                                                         ("U", "C", "S")])


class Progress(unittest.TestCase):
    def test_plain_lines_when_not_a_tty(self):
        buf = io.StringIO()
        p = st.Progress(3, buf, tty=False)
        for i in range(3):
            p.update(f"s01 T/L{i}", "completed")
        lines = buf.getvalue().splitlines()
        self.assertEqual(len(lines), 3)
        self.assertTrue(lines[0].startswith("[1/3] s01 T/L0 completed | elapsed"))
        self.assertIn("ETA 0:00", lines[2])
        self.assertNotIn("\r", buf.getvalue())

    def test_one_updating_line_on_a_tty(self):
        buf = io.StringIO()
        p = st.Progress(2, buf, tty=True)
        p.update("a", "completed")
        p.update("b", "timeout")
        v = buf.getvalue()
        self.assertEqual(v.count("\r"), 2)
        self.assertTrue(v.endswith("\n"))
        self.assertEqual(v.count("\n"), 1)


class FramesFromTheTrialsBinaryFile(unittest.TestCase):
    """Each trial's metrics come from its slave_state.bin (the log's SLAVE_STATE
    frames, binary), not from re-parsing trial.log; the same results as the log
    gives; a .bin cut short falls back to the log; the simulated time is the
    trial's own (trial.json), not the span of the samples."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="cutbox-study-bin-")
        mod = S.load_script(S.STUDY, "cutbox_study_bin")

        def study(name, *sets):
            out = os.path.join(cls.tmp, name)
            args = ["--subjects", "1", "--out", out, "--trial-bin", S.FAKE_TRIAL, "--seed", "5", "--quiet"]
            for x in sets:
                args += ["--set", x]
            code, _, err = S.run_main(mod, args)
            assert code == 0, err
            return out

        cls.both = study("both")  # slave_state.bin and trial.log, as cutbox-trial writes them
        cls.log_only = study("log", "fake.nobin=1")
        cls.bin_only = study("bin", "fake.nolog=1")
        cls.cut = study("cut", "fake.cutbin=1/T/L")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def results(self, out):
        with open(os.path.join(out, "results.csv")) as f:
            return f.read()

    def test_the_binary_file_alone_gives_the_logs_results_bit_for_bit(self):
        ref = self.results(self.log_only)
        self.assertEqual(len(ref.splitlines()), 10)
        self.assertEqual(self.results(self.bin_only), ref)
        self.assertEqual(self.results(self.both), ref)

    def test_a_binary_file_cut_short_falls_back_to_the_log(self):
        self.assertEqual(self.results(self.cut), self.results(self.both))
        rows = {(r["mode"], r["shape"]): r for r in read_csv(os.path.join(self.cut, "trials.csv"))}
        self.assertEqual(rows[("T", "L")]["analysis"], "ok")
        self.assertEqual({r["analysis"] for r in rows.values()}, {"ok"})

    def test_simulated_time_is_the_trials_own(self):
        rows = read_csv(os.path.join(self.both, "trials.csv"))
        self.assertEqual(len(rows), 9)
        for r in rows:
            with open(os.path.join(r["dir"], "truth.json")) as f:
                truth = json.load(f)
            self.assertFalse(os.path.exists(os.path.join(r["dir"], "metrics.json")))  # --no-metrics
            # trials.csv rounds to 0.1 us; the span of the samples would be one sample (~0.1 s) less
            self.assertAlmostEqual(float(r["sim_s"]), truth["sim_time_s"], delta=1e-6, msg=r["dir"])


class StudyRuns(unittest.TestCase):
    """End to end through the CLI on the stand-in binary."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="cutbox-study-")
        cls.mod = S.load_script(S.STUDY, "cutbox_study")
        cls.out = os.path.join(cls.tmp, "ok")
        cls.code, cls.stdout, cls.stderr = S.run_main(cls.mod, [
            "--subjects", "3", "--out", cls.out, "--trial-bin", S.FAKE_TRIAL, "--seed", "7", "--trial-plots", "first",
            "--set", "fake.fail=2/U/B", "--set", "fake.timeout=3/T/S", "--set", "fake.crash=3/C/L", "--quiet"])

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def test_exit_and_printout(self):
        self.assertEqual(self.code, 0, self.stderr)
        self.assertIn("24/27 trials completed", self.stdout)
        self.assertIn("| C | S | 3 |", self.stdout)
        self.assertIn(os.path.join(self.out, "fig4.png"), self.stdout)
        self.assertIn("not completed: s02 U/B: fault", self.stdout)

    def test_results_csv(self):
        with open(os.path.join(self.out, "results.csv")) as f:
            lines = f.read().splitlines()
        self.assertEqual(lines[0], S.HEADER)
        self.assertEqual(len(lines), 28)
        rows = read_csv(os.path.join(self.out, "results.csv"))
        self.assertEqual([(r["subject"], r["mode"], r["shape"]) for r in rows[:9]], [("s01", m, s) for m, s in CELLS])
        by = {(r["subject"], r["mode"], r["shape"]): r for r in rows}
        for key in (("s02", "U", "B"), ("s03", "T", "S"), ("s03", "C", "L")):
            self.assertEqual([by[key][k] for k in RESULT_COLUMNS[3:]], [""] * 5, key)
        # metrics from the trial's log match what the stand-in put into it
        for (s, m, sh), r in by.items():
            if r["error_mm"] == "":
                continue
            with open(os.path.join(self.out, "trials", f"{s}_{m}_{sh}", "truth.json")) as f:
                truth = json.load(f)
            self.assertAlmostEqual(float(r["mean_lat_N"]), truth["mean_lat_N"], delta=1e-3)
            self.assertAlmostEqual(float(r["time_s"]), truth["time_s"], delta=1e-3)
            if sh == "L":  # straight: the offset is exactly the error
                self.assertAlmostEqual(float(r["error_mm"]), truth["error_mm"], delta=1e-3)

    def test_trials_csv_records_every_outcome(self):
        rows = read_csv(os.path.join(self.out, "trials.csv"))
        self.assertEqual(len(rows), 27)
        by = {(r["subject"], r["mode"], r["shape"]): r for r in rows}
        f = by[("s02", "U", "B")]
        self.assertEqual((f["outcome"], f["exit_code"], f["in_results"]), ("fault", "4", "0"))
        self.assertIn("fault injected", f["message"])
        self.assertNotEqual(f["error_mm"], "")  # computed, kept here, not in results.csv
        t = by[("s03", "T", "S")]
        self.assertEqual((t["outcome"], t["exit_code"]), ("timeout", "3"))
        c = by[("s03", "C", "L")]
        self.assertEqual((c["outcome"], c["exit_code"], c["analysis"]), ("failed", "5", "no log"))
        self.assertEqual(Counter(r["outcome"] for r in rows)["completed"], 24)
        # run order: per subject, positions 1..9 in the recorded order
        with open(os.path.join(self.out, "manifest.json")) as f:
            man = json.load(f)
        self.assertEqual([f"{r['mode']}/{r['shape']}" for r in rows if r["subject"] == "s02"], man["order"]["s02"])

    def test_anova_is_listwise(self):
        with open(os.path.join(self.out, "anova.json")) as f:
            a = json.load(f)
        e = a["metrics"]["error_mm"]
        self.assertEqual(e["n_subjects"], 1)  # s02 and s03 have an empty cell
        self.assertTrue(any("s02" in n and "s03" in n for n in e["notes"]), e["notes"])
        with open(os.path.join(self.out, "report.md")) as f:
            rep = f.read()
        self.assertIn("- s02 U/B: fault", rep)
        self.assertIn("- s03 T/S: timeout", rep)

    def test_manifest(self):
        with open(os.path.join(self.out, "manifest.json")) as f:
            m = json.load(f)
        self.assertEqual(m["seed"], 7)
        self.assertEqual(m["order"], {st.subject_label(k): [f"{a}/{b}" for a, b in v]
                                      for k, v in st.trial_order(3, seed=7).items()})
        self.assertEqual(m["trial_bin"]["path"], S.FAKE_TRIAL)
        # the study ran a snapshot copy of the binary and of the models file
        self.assertEqual(m["trial_bin"]["run_as"], os.path.join(os.path.abspath(self.out), "inputs", "fake_trial.py"))
        with open(S.FAKE_TRIAL, "rb") as f:
            import hashlib
            self.assertEqual(m["trial_bin"]["sha256"], hashlib.sha256(f.read()).hexdigest())
        self.assertEqual(m["models"]["run_as"], os.path.join(os.path.abspath(self.out), "inputs", "models.toml"))
        self.assertFalse(m["models"]["given"])
        self.assertEqual(len(m["trial_bin"]["sha256"]), 64)
        self.assertEqual([c["key"] for c in m["models"]["constants"]], ["clay.k_lat", "op.gain", "master.mass"])
        self.assertEqual(m["trial_metadata_common"], {})  # --no-metrics: the binary writes no metrics.json
        self.assertEqual(m["params"]["used"], "schema defaults")
        self.assertEqual(m["models"]["file"], os.path.join(S.REPO, "config", "models.toml"))
        self.assertEqual(m["outcomes"], {"completed": 24, "fault": 1, "timeout": 1, "failed": 1})
        self.assertIn("commit", m["git"])
        self.assertIn("statsmodels", m["versions"])
        self.assertGreater(m["wall_time_s"], 0)

    def test_report_files_and_plots(self):
        for name in ("summary.md", "anova.md", "claims.md", "table1.md", "report.md"):
            self.assertGreater(os.path.getsize(os.path.join(self.out, name)), 0, name)
        with open(os.path.join(self.out, "fig4.png"), "rb") as f:
            self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
        plotted = [d for d in os.listdir(os.path.join(self.out, "trials"))
                   if os.path.exists(os.path.join(self.out, "trials", d, "trial_path.png"))]
        self.assertEqual(sorted(plotted), sorted(f"s01_{m}_{s}" for m, s in CELLS))
        self.assertTrue(os.path.exists(os.path.join(self.out, "trials", "s01_C_S", "lateral_force.png")))

    def test_trial_metrics_cross_check(self):
        out = os.path.join(self.tmp, "tm")
        code, _, err = S.run_main(self.mod, ["--subjects", "1", "--out", out, "--trial-bin", S.FAKE_TRIAL, "--quiet",
                                             "--trial-plots", "none", "--shapes", "L", "--trial-metrics"])
        self.assertEqual(code, 0, err)
        rows = read_csv(os.path.join(out, "trials.csv"))
        self.assertEqual(len(rows), 3)
        for r in rows:  # the stand-in's metrics.json holds what it meant; the log gives nearly that
            self.assertLess(float(r["trial_metrics_diff"]), 0.01, r)
        with open(os.path.join(out, "manifest.json")) as f:
            m = json.load(f)
        self.assertEqual(m["trial_metadata_common"], {"params_hash": "0x0BADF00D", "schema_hash": "0x64234884"})

    def test_rerun_into_the_same_dir_replaces_it(self):
        out = os.path.join(self.tmp, "again")
        args = ["--subjects", "2", "--out", out, "--trial-bin", S.FAKE_TRIAL, "--trial-plots", "none", "--quiet",
                "--modes", "T,C", "--shapes", "L"]
        self.assertEqual(S.run_main(self.mod, args)[0], 0)
        self.assertEqual(S.run_main(self.mod, args[:1] + ["1"] + args[2:])[0], 0)
        self.assertEqual(len(read_csv(os.path.join(out, "results.csv"))), 2)
        self.assertEqual(sorted(os.listdir(os.path.join(out, "trials"))), ["s01_C_L", "s01_T_L"])
        foreign = os.path.join(self.tmp, "foreign")
        os.makedirs(os.path.join(foreign, "trials"))
        code, _, err = S.run_main(self.mod, ["--subjects", "1", "--out", foreign, "--trial-bin", S.FAKE_TRIAL])
        self.assertEqual(code, 1)
        self.assertIn("not removing", err)
        self.assertTrue(os.path.isdir(os.path.join(foreign, "trials")))

    def test_strict_and_all_failing(self):
        out = os.path.join(self.tmp, "strict")
        base = ["--subjects", "1", "--out", out, "--trial-bin", S.FAKE_TRIAL, "--trial-plots", "none", "--quiet",
                "--shapes", "L"]
        code, _, err = S.run_main(self.mod, base + ["--strict", "--set", "fake.fail=1/U/L"])
        self.assertEqual(code, 1)
        self.assertIn("--strict: 1 trials did not complete", err)
        code, _, err = S.run_main(self.mod, base + ["--modes", "U", "--set", "fake.crash=1/U/L"])
        self.assertEqual(code, 1)
        self.assertIn("no trial completed", err)
        self.assertEqual(read_csv(os.path.join(out, "trials.csv"))[0]["outcome"], "failed")

    def test_missing_or_bad_binary(self):
        missing = os.path.join(self.tmp, "nope", "cutbox-trial")
        code, _, err = S.run_main(self.mod, ["--subjects", "1", "--out", os.path.join(self.tmp, "m"), "--trial-bin",
                                             missing])
        self.assertEqual(code, 1)
        self.assertIn(f"trial binary not found: {missing}", err)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "m", "results.csv")))
        noexec = os.path.join(self.tmp, "noexec")
        with open(noexec, "w") as f:
            f.write("#!/bin/sh\n")
        os.chmod(noexec, stat.S_IRUSR | stat.S_IWUSR)
        code, _, err = S.run_main(self.mod, ["--subjects", "1", "--out", os.path.join(self.tmp, "m"), "--trial-bin",
                                             noexec])
        self.assertEqual(code, 1)
        self.assertIn("not an executable", err)
        bad_list = os.path.join(self.tmp, "badlist")
        with open(bad_list, "w") as f:
            f.write("#!/bin/sh\necho 'garbage'\n")
        os.chmod(bad_list, 0o755)
        code, _, err = S.run_main(self.mod, ["--subjects", "1", "--out", os.path.join(self.tmp, "m"), "--trial-bin",
                                             bad_list])
        self.assertEqual(code, 1)
        self.assertIn("--list-models line 1", err)

    def test_binary_replaced_while_running_does_not_matter(self):
        """The study runs its snapshot copy: deleting the binary after the
        start changes nothing; a binary that cannot run stops the study."""
        tmpbin = os.path.join(self.tmp, "bin")
        os.makedirs(tmpbin, exist_ok=True)
        b = os.path.join(tmpbin, "cutbox-trial")
        shutil.copy2(S.FAKE_TRIAL, b)
        cfg = st.StudyConfig(out_dir=os.path.join(self.tmp, "snap"), subjects=1, trial_bin=b, shapes=("L",),
                             trial_plots="none")
        st.prepare_out_dir(cfg.out_dir)
        st.snapshot_inputs(cfg, os.path.join(cfg.out_dir, "inputs"))
        os.remove(b)
        res = st.run_study(cfg, quiet=True, prepare=False)
        self.assertEqual(res["outcomes"], {"completed": 3})
        os.remove(cfg.trial_bin)
        with self.assertRaises(st.StudyError) as e:
            st.run_trials(st.plan_trials("main", cfg.out_dir, 2, ("T", "U", "C"), ("L", "B"), 1)[0], cfg.trial_bin, 1)
        self.assertIn("stopped after 3 of 12 trials", str(e.exception))

    def test_default_binary_path(self):
        old = os.environ.get("CUTBOX_BIN_DIR")
        try:
            os.environ["CUTBOX_BIN_DIR"] = "/some/bin"
            self.assertEqual(st.default_trial_bin(), "/some/bin/cutbox-trial")
            del os.environ["CUTBOX_BIN_DIR"]
            self.assertEqual(st.default_trial_bin(), os.path.join(S.REPO, "build", "release", "bin", "cutbox-trial"))
        finally:
            if old is not None:
                os.environ["CUTBOX_BIN_DIR"] = old

    def test_usage_errors(self):
        o = ["--out", os.path.join(self.tmp, "u")]
        for argv in ([], ["--subjects", "0"] + o, ["--subjects", "2"] + o + ["--modes", "T,X"],
                     ["--subjects", "2"] + o + ["--modes", "T,T"], ["--subjects", "2"] + o + ["--set", "novalue"],
                     ["--subjects", "2"] + o + ["--jobs", "0"], ["--subjects", "2"] + o + ["--sensitivity-only"],
                     ["--subjects", "2"] + o + ["--sensitivity", "--sensitivity-fraction", "1.5"]):
            self.assertEqual(S.run_main(self.mod, argv)[0], 2, argv)
        code, _, err = S.run_main(self.mod, ["--subjects", "2"] + o + ["--shapes", "L,/no/such.csv",
                                                                        "--trial-bin", S.FAKE_TRIAL])
        self.assertEqual(code, 1)
        self.assertIn("/no/such.csv", err)


class Sensitivity(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="cutbox-sens-")
        cls.mod = S.load_script(S.STUDY, "cutbox_study_s")
        cls.code, cls.stdout, cls.stderr = S.run_main(cls.mod, [
            "--subjects", "3", "--out", cls.tmp, "--trial-bin", S.FAKE_TRIAL, "--shapes", "L", "--trial-plots",
            "none", "--quiet", "--sensitivity", "--sensitivity-only", "--sensitivity-keys", "clay.k_lat",
            "--sensitivity-subjects", "3", "--jobs", "2"])

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def test_ranking_per_constant_and_direction(self):
        self.assertEqual(self.code, 0, self.stderr)
        with open(os.path.join(self.tmp, "sensitivity.json")) as f:
            r = json.load(f)
        self.assertEqual(r["subjects"], 3)
        self.assertEqual(r["trials"], 3 * 3 * 3)
        self.assertFalse(r["baseline"]["reused_main_study"])
        self.assertEqual(r["baseline"]["ranking"]["error_mm"], "C<U<T")
        v = {x["direction"]: x for x in r["variants"]}
        self.assertEqual(sorted(v), ["+50%", "-50%"])
        self.assertEqual(v["-50%"]["set"], "clay.k_lat=100")
        self.assertEqual(v["+50%"]["value"], 300.0)
        # the stand-in's C error scales with (200 / k)^1.5: -50 % puts C last
        self.assertFalse(v["-50%"]["comparison"]["error_mm"]["holds"])
        self.assertEqual(v["-50%"]["comparison"]["error_mm"]["variant"], "U<T<C")
        self.assertTrue(v["+50%"]["comparison"]["error_mm"]["holds"])
        for d in v.values():
            self.assertTrue(d["comparison"]["mean_lat_N"]["holds"])
        self.assertEqual([c["verdict"] for c in v["-50%"]["claims"] if c["metric"] == "error_mm"], ["differs"])
        with open(os.path.join(self.tmp, "sensitivity.md")) as f:
            md = f.read()
        self.assertIn("| clay.k_lat | -50% | 100 N/m |", md)
        self.assertIn("U<T<C", md)
        self.assertIn("error_mm: full order holds in 1/2", md)
        # each variant is a study directory (logs pruned, numbers kept)
        d = os.path.join(self.tmp, "sensitivity", "clay.k_lat_m50")
        self.assertEqual(len(read_csv(os.path.join(d, "results.csv"))), 9)
        with open(os.path.join(d, "manifest.json")) as f:
            self.assertIn("clay.k_lat=100", json.load(f)["models"]["overrides"])
        self.assertFalse(os.path.exists(os.path.join(d, "trials", "s01_C_L", "trial.log")))

    def test_baseline_reused_and_clash(self):
        out = os.path.join(self.tmp, "reuse")
        code, stdout, err = S.run_main(self.mod, [
            "--subjects", "2", "--out", out, "--trial-bin", S.FAKE_TRIAL, "--shapes", "L", "--modes", "T,C",
            "--trial-plots", "none", "--quiet", "--sensitivity", "--sensitivity-keys", "op.gain"])
        self.assertEqual(code, 0, err)
        with open(os.path.join(out, "sensitivity.json")) as f:
            r = json.load(f)
        self.assertTrue(r["baseline"]["reused_main_study"])
        self.assertEqual(r["trials"], 2 * 2 * 2)
        self.assertFalse(os.path.exists(os.path.join(out, "sensitivity", "baseline")))
        code, _, err = S.run_main(self.mod, [
            "--subjects", "1", "--out", out, "--trial-bin", S.FAKE_TRIAL, "--shapes", "L", "--quiet",
            "--sensitivity", "--sensitivity-only", "--sensitivity-keys", "op.gain", "--set", "op.gain=2"])
        self.assertEqual(code, 1)
        self.assertIn("--set fixes constants the sensitivity varies: op.gain", err)


class Defaults(unittest.TestCase):
    def test_per_trial_plots_only_when_asked(self):
        """fig4.png always; trial_path.png and lateral_force.png (about 3 s of CPU
        per trial) only with --trial-plots all|first."""
        mod = S.load_script(S.STUDY, "cutbox_study_defaults")
        a = mod.parse_args(["--subjects", "1", "--out", "x"])
        self.assertEqual(a.trial_plots, "none")
        from cutbox_analysis.study import StudyConfig

        self.assertEqual(StudyConfig(out_dir="x", subjects=1).trial_plots, "none")
        self.assertEqual((a.modes, a.shapes), (["T", "U", "C"], ["L", "B", "S"]))  # today's design: 9 cells


if __name__ == "__main__":
    unittest.main()
