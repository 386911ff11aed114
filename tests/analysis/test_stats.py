"""Repeated-measures ANOVA, Mauchly, Greenhouse-Geisser, post-hoc (cutbox_analysis/stats.py).

Published worked examples (data embedded below):

1. Reaction times, Maxwell & Delaney (1990, p. 497), 10 subjects x 3 tilts
   (0, 4, 8 deg) x 2 noise conditions (absent, present); the `reacttime`
   matrix of R's `example(SSD)` and heplots::ReactTime (the values below are
   those of heplots' docs/reference/ReactTime.md, whose printed column means
   462 510 528 492 660 762 they reproduce). Published results:
   - R stats::mauchly.test, as expected by papaja's test suite
     (crsh/papaja tests/testthat/test_apa_print_htest.R):
       tilt:noise (X = ~deg + noise):        W = 0.89, p = .638
       tilt       (M = ~deg + noise, X = ~noise): W = 0.96, p = .850
   - car::Anova in heplots' ReactTime example: noise F(1, 9) = 33.77
     (for a 1-df effect the multivariate approximate F is the univariate F).
2. pingouin's documented sphericity/epsilon example
   (raphaelvallat/pingouin, pingouin/distribution.py, docstrings of
   sphericity() and epsilon(), values cross-checked there against JASP/R):
   A = 2.2 3.1 4.3 4.1 7.2, B = 1.1 2.5 4.1 5.2 6.4, C = 8.2 4.5 3.4 6.2 7.2
       W = 0.21, chi2 = 4.677, dof = 2, p = 0.096; eps LB 0.50, GG 0.56, HF 0.62.
"""

import itertools
import math
import unittest

import numpy as np
import pandas as pd
from scipy import stats as sps

import _support  # noqa: F401
from cutbox_analysis import stats as st

REACTTIME = np.array(
    [
        [420, 420, 480, 480, 600, 780],
        [420, 480, 480, 360, 480, 600],
        [480, 480, 540, 660, 780, 780],
        [420, 540, 540, 480, 780, 900],
        [540, 660, 540, 480, 660, 720],
        [360, 420, 360, 360, 480, 540],
        [480, 480, 600, 540, 720, 840],
        [480, 600, 660, 540, 720, 900],
        [540, 600, 540, 480, 720, 780],
        [480, 420, 540, 540, 660, 780],
    ],
    dtype=float,
)  # columns deg0NA deg4NA deg8NA deg0NP deg4NP deg8NP: noise slow, tilt fast

PINGOUIN = np.array([[2.2, 1.1, 8.2], [3.1, 2.5, 4.5], [4.3, 4.1, 3.4], [4.1, 5.2, 6.2], [7.2, 6.4, 7.2]])


def reacttime_long():
    rows = []
    for s in range(10):
        for j, (noise, tilt) in enumerate(itertools.product(("absent", "present"), ("0", "4", "8"))):
            rows.append({"subject": f"s{s}", "noise": noise, "tilt": tilt, "rt": REACTTIME[s, j]})
    return pd.DataFrame(rows)


LEVELS = {"noise": ["absent", "present"], "tilt": ["0", "4", "8"]}


class PublishedExamples(unittest.TestCase):
    def test_reacttime_mauchly_and_f(self):
        self.assertEqual(list(REACTTIME.mean(axis=0)), [462, 510, 528, 492, 660, 762])
        res = st.rm_anova2(reacttime_long(), "rt", "subject", ("noise", "tilt"), levels=LEVELS)
        eff = {e["effect"]: e for e in res["effects"]}
        self.assertEqual(round(eff["noise:tilt"]["mauchly_W"], 2), 0.89)
        self.assertEqual(round(eff["noise:tilt"]["mauchly_p"], 3), 0.638)
        self.assertEqual(round(eff["tilt"]["mauchly_W"], 2), 0.96)
        self.assertEqual(round(eff["tilt"]["mauchly_p"], 3), 0.850)
        self.assertEqual(eff["tilt"]["mauchly_df"], 2)
        self.assertEqual(round(eff["noise"]["F"], 2), 33.77)
        self.assertEqual((eff["noise"]["df1"], eff["noise"]["df2"]), (1, 9))
        self.assertEqual((eff["noise"]["mauchly_W"], eff["noise"]["mauchly_df"], eff["noise"]["eps_gg"]), (1.0, 0, 1.0))
        # for p = 2 contrasts R's second-order term vanishes: same p
        self.assertAlmostEqual(st.mauchly_p_second_order(eff["tilt"]["mauchly_W"], 10, 2), eff["tilt"]["mauchly_p"], places=12)

    def test_pingouin_one_way_example(self):
        r = st.sphericity(PINGOUIN, st.helmert(3))
        self.assertEqual(round(r["W"], 2), 0.21)
        self.assertEqual(round(r["chi2"], 3), 4.677)
        self.assertEqual(r["df"], 2)
        self.assertEqual(round(r["p"], 3), 0.096)
        self.assertEqual((round(r["eps_lb"], 2), round(r["eps_gg"], 2), round(r["eps_hf"], 2)), (0.50, 0.56, 0.62))

    def test_paper_chi2_degrees_of_freedom(self):
        # the paper prints chi2(2) for a 3-level factor and chi2(9) for the 3 x 3 interaction
        y = np.random.default_rng(0).normal(size=(12, 9))
        c = st.effect_contrasts(3, 3)
        self.assertEqual(st.sphericity(y, c["A"])["df"], 2)
        self.assertEqual(st.sphericity(y, c["B"])["df"], 2)
        self.assertEqual(st.sphericity(y, c["A:B"])["df"], 9)


def exact_cov_sample(n, sigma, seed=0):
    """n rows whose sample covariance is exactly sigma (to rounding)."""
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, sigma.shape[0]))
    z -= z.mean(axis=0)
    q, _ = np.linalg.qr(z)
    return q * math.sqrt(n - 1) @ np.linalg.cholesky(sigma).T + 10.0


class CrossChecks(unittest.TestCase):
    """Two routes: orthonormal contrasts (det/trace) vs eigenvalues of the
    projected full covariance (centering-matrix projectors, Box's trace
    formula), plus the element formula for one-way designs."""

    def test_contrast_and_projector_routes_agree(self):
        rng = np.random.default_rng(1)
        for a, b in ((3, 3), (2, 3), (3, 4), (4, 2)):
            for trial in range(5):
                n = 12
                mix = rng.normal(size=(a * b, a * b))
                y = rng.normal(size=(n, a * b)) @ mix + rng.normal(size=a * b)
                cons = st.effect_contrasts(a, b)
                projs = st.effect_projectors(a, b)
                for key in ("A", "B", "A:B"):
                    r1 = st.sphericity(y, cons[key])
                    r2 = st.sphericity_projector(y, projs[key])
                    p = cons[key].shape[1]
                    self.assertEqual(r2["p_contrasts"], p)
                    if p > 1:
                        self.assertLess(abs(r1["W"] - r2["W"]), 1e-10, (a, b, key))
                    self.assertLess(abs(r1["eps_gg"] - r2["eps_gg"]), 1e-10, (a, b, key))
                    self.assertGreaterEqual(r1["eps_gg"], 1.0 / p - 1e-12)
                    self.assertLessEqual(r1["eps_gg"], 1.0 + 1e-12)
                    self.assertGreater(r1["W"], 0.0)
                    self.assertLessEqual(r1["W"], 1.0 + 1e-12)

    def test_one_way_element_formula(self):
        rng = np.random.default_rng(2)
        for k in (3, 4, 6):
            y = rng.normal(size=(15, k)) @ rng.normal(size=(k, k))
            self.assertLess(abs(st.sphericity(y, st.helmert(k))["eps_gg"] - st.gg_epsilon_box_elements(y)), 1e-10)
            proj = np.eye(k) - np.ones((k, k)) / k  # double centering
            self.assertLess(abs(st.sphericity(y, st.helmert(k))["W"] - st.sphericity_projector(y, proj)["W"]), 1e-10)
        self.assertAlmostEqual(st.gg_epsilon_box_elements(PINGOUIN), 0.5587754577585018, places=10)

    def test_compound_symmetry_gives_w_1_and_epsilon_1(self):
        for k, rho in ((3, 0.3), (9, 0.6), (4, -0.2)):
            sigma = 4.0 * ((1 - rho) * np.eye(k) + rho * np.ones((k, k)))
            y = exact_cov_sample(20, sigma)
            np.testing.assert_allclose(np.cov(y, rowvar=False), sigma, atol=1e-10)
            r = st.sphericity(y, st.helmert(k))
            self.assertAlmostEqual(r["W"], 1.0, places=10)
            self.assertAlmostEqual(r["eps_gg"], 1.0, places=10)
            self.assertAlmostEqual(r["chi2"], 0.0, places=8)
        # and for every effect of a 3 x 3 design
        y = exact_cov_sample(12, 2.0 * (0.5 * np.eye(9) + 0.5 * np.ones((9, 9))))
        for key, c in st.effect_contrasts(3, 3).items():
            self.assertAlmostEqual(st.sphericity(y, c)["W"], 1.0, places=10, msg=key)
            self.assertAlmostEqual(st.sphericity(y, c)["eps_gg"], 1.0, places=10, msg=key)

    def test_maximal_violation_reaches_the_lower_bound(self):
        # all the variance of the contrasts on one direction: eps -> 1/p
        rng = np.random.default_rng(3)
        u = rng.normal(size=20)
        y = np.column_stack([u, -u, np.zeros(20)]) + 1e-9 * rng.normal(size=(20, 3))
        self.assertAlmostEqual(st.sphericity(y, st.helmert(3))["eps_gg"], 0.5, places=6)

    def test_anovarm_f_equals_contrast_f_and_corrected_p(self):
        res = st.rm_anova2(reacttime_long(), "rt", "subject", ("noise", "tilt"), levels=LEVELS)
        for e in res["effects"]:
            self.assertAlmostEqual(e["F"], e["F_contrasts"], places=8)
            self.assertAlmostEqual(e["p_gg"], sps.f.sf(e["F"], e["df1"] * e["eps_gg"], e["df2"] * e["eps_gg"]), places=14)

    def test_factor_named_like_the_subject_column_is_not_dropped(self):
        # statsmodels' AnovaRM skips factors whose name contains the subject column name
        df = reacttime_long().rename(columns={"subject": "s", "noise": "shape", "tilt": "mode"})
        res = st.rm_anova2(df, "rt", "s", ("shape", "mode"), levels={"shape": LEVELS["noise"], "mode": LEVELS["tilt"]})
        self.assertEqual([e["effect"] for e in res["effects"]], ["shape", "mode", "shape:mode"])
        self.assertEqual(round(res["effects"][0]["F"], 2), 33.77)

    def test_no_residual_variance_gives_nan_not_an_exception(self):
        # Deterministic simulated subjects can produce identical cells (every
        # subject 0 N lateral in U and C): the contrast F is 0/0 there.
        rows = [(s, m, sh, 1.0) for s in range(4) for m in ("T", "U", "C") for sh in ("L", "B")]
        df = pd.DataFrame(rows, columns=["subject", "mode", "shape", "y"])
        res = st.rm_anova2(df, "y", "subject", ("mode", "shape"))
        self.assertEqual(len(res["effects"]), 3)
        for e in res["effects"]:
            self.assertTrue(math.isnan(e["F_contrasts"]), e)


class PostHoc(unittest.TestCase):
    def data(self, interaction):
        rng = np.random.default_rng(4)
        rows = []
        for s in range(12):
            subj = rng.normal(0, 1)
            for mi, mode in enumerate(("T", "U", "C")):
                for si, shape in enumerate(("L", "B", "S")):
                    v = 10 + subj + 2.0 * (2 - mi) + 1.0 * si + (3.0 * mi * si if interaction else 0.0) + rng.normal(0, 0.5)
                    rows.append({"subject": str(s), "mode": mode, "shape": shape, "y": v})
        return pd.DataFrame(rows)

    def test_main_effects_bonferroni(self):
        df = self.data(False)
        res = st.analyze_metric(df, "y")
        self.assertEqual(res["posthoc_kind"], "main effects")
        means = df.groupby(["subject", "mode"])["y"].mean().unstack()
        for r in (r for r in res["posthoc"] if r["factor"] == "mode"):
            t = sps.ttest_rel(means[r["a"]], means[r["b"]])
            self.assertAlmostEqual(r["p"], t.pvalue, places=12)
            self.assertAlmostEqual(r["p_bonf"], min(1.0, 3 * t.pvalue), places=12)
            self.assertEqual(r["m"], 3)
        self.assertEqual(len(res["posthoc"]), 6)

    def test_simple_main_effects_when_interaction(self):
        df = self.data(True)
        res = st.analyze_metric(df, "y")
        self.assertTrue(res["effects"][2]["significant"])
        self.assertEqual(res["posthoc_kind"], "simple main effects")
        self.assertEqual(len(res["posthoc"]), 18)  # 3 pairs x 3 levels, both ways
        r = next(r for r in res["posthoc"] if r["factor"] == "mode" and r["within"] == "S" and r["a"] == "T" and r["b"] == "C")
        cell = df.set_index(["subject", "mode", "shape"])["y"]
        t = sps.ttest_rel(cell.xs(("T", "S"), level=("mode", "shape")), cell.xs(("C", "S"), level=("mode", "shape")))
        self.assertAlmostEqual(r["p_bonf"], min(1.0, 3 * t.pvalue), places=12)

    def test_incomplete_subject_is_dropped_with_a_note(self):
        df = self.data(False)
        df = df[~((df["subject"] == "3") & (df["mode"] == "U") & (df["shape"] == "B"))]
        res = st.rm_anova2(df, "y")
        self.assertEqual(res["n_subjects"], 11)
        self.assertTrue(any("3" in n for n in res["notes"]))


if __name__ == "__main__":
    unittest.main()
