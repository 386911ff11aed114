"""Two-way repeated-measures ANOVA as in Rahal et al. 2019, Sec. III-D.

Within-subject factors: control mode (T, U, C) and target shape (L, B, S);
one value per subject and cell. For each effect (mode, shape, mode:shape):

- F, df and p from statsmodels' AnovaRM (sphericity assumed);
- Mauchly's test of sphericity and the Greenhouse-Geisser and Huynh-Feldt
  epsilons, which AnovaRM lacks. They are computed from the orthonormal
  contrasts of the effect: with Z = Y C (Y the n x k wide data, C the k x p
  orthonormal contrast matrix of the effect, p = its degrees of freedom) and
  S = cov(Z),
      W       = det(S) / (tr(S) / p)^p                         (Mauchly 1940)
      chi2    = -(n - 1 - (2 p^2 + p + 2) / (6 p)) ln W,  df = p (p + 1) / 2 - 1
      eps_GG  = tr(S)^2 / (p tr(S^2))                  (Greenhouse-Geisser 1959)
      eps_HF  = min(1, (n p eps_GG - 2) / (p (n - 1 - p eps_GG)))  (Huynh-Feldt 1976)
  and the corrected p uses F with df (p eps, (n-1) p eps). This chi2 is the
  first-order (Bartlett) approximation SPSS prints, which the paper reports
  (chi2(2) for a 3-level factor, chi2(9) for the 3 x 3 interaction: p = 4
  contrasts, df = 4 * 5 / 2 - 1 = 9). R's mauchly.test adds a second-order
  term (Anderson 1958) that vanishes for p = 2; mauchly_p_second_order gives
  it for comparison. A factor with two levels has p = 1: W = 1, df = 0, no test.
- The paper's rule: "A Greenhouse-Geisser correction was used when the
  assumption of sphericity was violated": p_used is p_GG when Mauchly's
  p < alpha, else the uncorrected p.
- Post-hoc: Bonferroni-adjusted paired t-tests. Main effect of a factor:
  per-subject means over the other factor, all pairs of levels, p x (number of
  pairs). Simple main effects (when the interaction is significant, as for the
  max lateral force in Table I): within each level of the other factor, all
  pairs, Bonferroni over the pairs within that level (SPSS's EMMEANS
  COMPARE ADJ(BONFERRONI)).

Independent check: sphericity_projector() computes W from the eigenvalues and
eps_GG by Box's (1954) trace formula of the projected full covariance P S_full P,
with P built from centering matrices (no contrast basis); the tests require
both routes to agree to 1e-10 and check published values (docs/analysis.md).
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pandas as pd
from scipy import stats as sps

__all__ = [
    "helmert",
    "effect_contrasts",
    "effect_projectors",
    "sphericity",
    "sphericity_projector",
    "gg_epsilon_box_elements",
    "mauchly_p_second_order",
    "wide_table",
    "rm_anova2",
    "posthoc_main",
    "posthoc_simple",
    "analyze_metric",
    "order_levels",
]

MODE_ORDER = ("T", "U", "C")
SHAPE_ORDER = ("L", "B", "S")


def order_levels(values, preferred=()):
    """Levels in the preferred order first, then the others sorted."""
    present = list(dict.fromkeys(str(v) for v in values))
    first = [p for p in preferred if p in present]
    return first + sorted(p for p in present if p not in first)


def helmert(k: int) -> np.ndarray:
    """k x (k-1) orthonormal contrasts (columns orthonormal and orthogonal to 1)."""
    if k < 2:
        return np.zeros((k, 0))
    c = np.zeros((k, k - 1))
    for j in range(1, k):
        c[:j, j - 1] = 1.0
        c[j, j - 1] = -float(j)
        c[:, j - 1] /= math.sqrt(j * (j + 1))
    return c


def effect_contrasts(a: int, b: int) -> dict:
    """Orthonormal contrast matrices of the effects of an a x b within design.

    Wide columns are ordered with the first factor slow: (A0,B0), (A0,B1), ...
    Keys: "A", "B", "A:B".
    """
    ua = np.ones((a, 1)) / math.sqrt(a)
    ub = np.ones((b, 1)) / math.sqrt(b)
    return {"A": np.kron(helmert(a), ub), "B": np.kron(ua, helmert(b)), "A:B": np.kron(helmert(a), helmert(b))}


def effect_projectors(a: int, b: int) -> dict:
    """Orthogonal projectors onto the same effect spaces, from centering
    matrices only: (I - J/a) x J/b, J/a x (I - J/b), (I - J/a) x (I - J/b)."""
    ca = np.eye(a) - np.ones((a, a)) / a
    cb = np.eye(b) - np.ones((b, b)) / b
    ja = np.ones((a, a)) / a
    jb = np.ones((b, b)) / b
    return {"A": np.kron(ca, jb), "B": np.kron(ja, cb), "A:B": np.kron(ca, cb)}


def sphericity(y: np.ndarray, c: np.ndarray) -> dict:
    """Mauchly's test and epsilons of the effect with contrasts c (module doc).

    y: n x k (subjects x cells); c: k x p orthonormal contrasts.
    """
    y = np.asarray(y, dtype=float)
    n = y.shape[0]
    p = c.shape[1]
    if p <= 1:
        return {"W": 1.0, "chi2": 0.0, "df": 0, "p": math.nan, "eps_gg": 1.0, "eps_hf": 1.0, "eps_lb": 1.0, "p_contrasts": p}
    z = y @ c
    s = np.cov(z, rowvar=False, ddof=1)
    tr = float(np.trace(s))
    sign, logdet = np.linalg.slogdet(s)
    if sign <= 0 or tr <= 0:
        log_w = -math.inf
        w = 0.0
    else:
        log_w = logdet - p * math.log(tr / p)
        w = math.exp(log_w)
    d = n - 1
    df = p * (p + 1) // 2 - 1
    factor = d - (2 * p * p + p + 2) / (6.0 * p)
    chi2 = -factor * log_w if math.isfinite(log_w) else math.inf
    pval = float(sps.chi2.sf(chi2, df)) if d > 0 else math.nan
    eps_gg = tr * tr / (p * float(np.trace(s @ s))) if tr > 0 else math.nan
    eps_hf = (n * p * eps_gg - 2.0) / (p * (d - p * eps_gg)) if d - p * eps_gg != 0 else math.inf
    return {
        "W": w,
        "chi2": chi2,
        "df": df,
        "p": pval,
        "eps_gg": eps_gg,
        "eps_hf": min(1.0, eps_hf),
        "eps_lb": 1.0 / p,
        "p_contrasts": p,
    }


def mauchly_p_second_order(w: float, n: int, p: int, k_full: int | None = None) -> float:
    """Mauchly p-value with Anderson's (1958) second-order term, as R's
    stats::mauchly.test computes it (R uses the full dimension k_full in one
    term, `3 * p + 2` with p = ncol(SSD); pass k_full to reproduce R exactly).
    Equal to the first-order p when p = 2."""
    d = n - 1
    rho = 1.0 - (2 * p * p + p + 2) / (6.0 * p * d)
    kk = p if k_full is None else k_full
    w2 = (p + 2) * (p - 1) * (p - 2) * (2 * p**3 + 6 * p * p + 3 * kk + 2) / (288.0 * (d * p * rho) ** 2)
    z = -d * rho * math.log(w)
    f = p * (p + 1) / 2 - 1
    pr1 = sps.chi2.sf(z, f)
    pr2 = sps.chi2.sf(z, f + 4)
    return float(pr1 + w2 * (pr2 - pr1))


def sphericity_projector(y: np.ndarray, proj: np.ndarray) -> dict:
    """Second, independent route: eigenvalues of P S_full P (P the projector of
    the effect), W = prod(l) / mean(l)^p and Box's (1954) epsilon
    tr(PSP)^2 / (p tr((PSP)^2)). For cross-checks."""
    y = np.asarray(y, dtype=float)
    s_full = np.cov(y, rowvar=False, ddof=1)
    p = int(round(np.trace(proj)))
    sp = proj @ s_full @ proj
    lam = np.sort(np.linalg.eigvalsh((sp + sp.T) / 2.0))[::-1][:p]
    w = float(np.prod(lam) / np.mean(lam) ** p)
    eps = float(np.trace(sp) ** 2 / (p * np.trace(sp @ sp)))
    return {"W": w, "eps_gg": eps, "p_contrasts": p}


def gg_epsilon_box_elements(y: np.ndarray) -> float:
    """One-way Greenhouse-Geisser epsilon from the elements of the (not
    centered) covariance S (Box 1954; Greenhouse & Geisser 1959):
    k^2 (mean diag - mean)^2 / ((k-1)(sum s_ij^2 - 2k sum rowmean_i^2 + k^2 mean^2))."""
    s = np.cov(np.asarray(y, dtype=float), rowvar=False, ddof=1)
    k = s.shape[0]
    mean_all = s.mean()
    num = (k * (np.diag(s).mean() - mean_all)) ** 2
    den = (k - 1) * ((s**2).sum() - 2 * k * (s.mean(axis=1) ** 2).sum() + k * k * mean_all**2)
    return float(num / den)


def wide_table(df: pd.DataFrame, dv: str, subject: str, within: tuple, levels: dict | None = None):
    """Subjects x cells table (first factor slow), with level orders.

    Duplicate cells are averaged; subjects missing a cell are dropped. Returns
    (wide DataFrame, levels dict, notes list).
    """
    a_name, b_name = within
    notes = []
    d = df[[subject, a_name, b_name, dv]].copy()
    d[subject] = d[subject].astype(str)
    d[a_name] = d[a_name].astype(str)
    d[b_name] = d[b_name].astype(str)
    bad = ~np.isfinite(d[dv].astype(float))
    if bad.any():
        notes.append(f"{int(bad.sum())} non-finite {dv} values left out")
        d = d[~bad]
    lv = dict(levels or {})
    lv.setdefault(a_name, order_levels(d[a_name], MODE_ORDER))
    lv.setdefault(b_name, order_levels(d[b_name], SHAPE_ORDER))
    counts = d.groupby([subject, a_name, b_name]).size()
    if (counts > 1).any():
        notes.append(f"{int((counts > 1).sum())} cells with repeated trials averaged")
    wide = d.groupby([subject, a_name, b_name])[dv].mean().unstack([a_name, b_name])
    cols = pd.MultiIndex.from_product([lv[a_name], lv[b_name]], names=[a_name, b_name])
    wide = wide.reindex(columns=cols)
    incomplete = wide.index[wide.isna().any(axis=1)]
    if len(incomplete):
        notes.append("subjects with missing cells dropped: " + ", ".join(map(str, incomplete)))
        wide = wide.drop(index=incomplete)
    return wide, lv, notes


def _anovarm(wide: pd.DataFrame, names: dict) -> dict:
    """F, df, p of the effects by statsmodels AnovaRM (sphericity assumed).

    Columns are renamed to fixed names first: AnovaRM skips any factor whose
    name contains the subject column's name as a substring (statsmodels
    0.13: `if self.subject not in key`), e.g. subject "s" and factor "shape".
    """
    from statsmodels.stats.anova import AnovaRM

    rows = []
    for subj, r in wide.iterrows():
        for (la, lb), v in r.items():
            rows.append({"subj_": subj, "facA": la, "facB": lb, "y_": float(v)})
    res = AnovaRM(pd.DataFrame(rows), "y_", "subj_", within=["facA", "facB"]).fit()
    tab = res.anova_table
    out = {}
    for key, name in (("facA", "A"), ("facB", "B"), ("facA:facB", "A:B")):
        row = tab.loc[key]
        out[name] = (float(row["F Value"]), float(row["Num DF"]), float(row["Den DF"]), float(row["Pr > F"]))
    return out


def _f_from_contrasts(y: np.ndarray, c: np.ndarray):
    """Univariate F of an effect from its orthonormal contrasts (cross-check of AnovaRM)."""
    n = y.shape[0]
    p = c.shape[1]
    z = y @ c
    ss_eff = n * float((z.mean(axis=0) ** 2).sum())
    ss_err = (n - 1) * float(np.trace(np.atleast_2d(np.cov(z, rowvar=False, ddof=1))))
    if ss_err == 0.0:  # no residual variance (e.g. identical trials): F is undefined, not infinite
        return math.nan, p, (n - 1) * p
    return (ss_eff / p) / (ss_err / ((n - 1) * p)), p, (n - 1) * p


def rm_anova2(df: pd.DataFrame, dv: str, subject: str = "subject", within=("mode", "shape"), alpha: float = 0.05,
              levels: dict | None = None) -> dict:
    """Two-way repeated-measures ANOVA of dv (module doc). Returns a dict with
    "effects" (list of dicts per effect), "n_subjects", "levels", "notes"."""
    wide, lv, notes = wide_table(df, dv, subject, tuple(within), levels)
    a_name, b_name = within
    a, b = len(lv[a_name]), len(lv[b_name])
    n = len(wide)
    result = {"dv": dv, "n_subjects": n, "levels": lv, "notes": notes, "effects": []}
    if n < 2 or a < 2 or b < 2:
        notes.append("not enough subjects or levels for the ANOVA")
        return result
    y = wide.to_numpy(dtype=float)
    cons = effect_contrasts(a, b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        fstats = _anovarm(wide, {})
    for key, label in (("A", a_name), ("B", b_name), ("A:B", f"{a_name}:{b_name}")):
        f, df1, df2, p = fstats[key]
        f_chk, _, _ = _f_from_contrasts(y, cons[key])
        sph = sphericity(y, cons[key])
        eps = sph["eps_gg"]
        p_gg = float(sps.f.sf(f, df1 * eps, df2 * eps)) if math.isfinite(f) else math.nan
        p_hf = float(sps.f.sf(f, df1 * sph["eps_hf"], df2 * sph["eps_hf"])) if math.isfinite(f) else math.nan
        violated = sph["df"] > 0 and math.isfinite(sph["p"]) and sph["p"] < alpha
        result["effects"].append(
            {
                "effect": label,
                "F": f,
                "df1": df1,
                "df2": df2,
                "p": p,
                "F_contrasts": f_chk,
                "mauchly_W": sph["W"],
                "mauchly_chi2": sph["chi2"],
                "mauchly_df": sph["df"],
                "mauchly_p": sph["p"],
                "eps_gg": eps,
                "eps_hf": sph["eps_hf"],
                "eps_lb": sph["eps_lb"],
                "df1_gg": df1 * eps,
                "df2_gg": df2 * eps,
                "p_gg": p_gg,
                "p_hf": p_hf,
                "sphericity_violated": bool(violated),
                "correction": "Greenhouse-Geisser" if violated else "none",
                "df1_used": df1 * eps if violated else df1,
                "df2_used": df2 * eps if violated else df2,
                "p_used": p_gg if violated else p,
                "significant": bool((p_gg if violated else p) < alpha),
            }
        )
    return result


def _paired(x: np.ndarray, y: np.ndarray):
    diff = x - y
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = sps.ttest_rel(x, y)
    return float(diff.mean()), float(res.statistic), len(diff) - 1, float(res.pvalue)


def posthoc_main(wide: pd.DataFrame, factor_level: int, levels: list, alpha: float = 0.05) -> list:
    """Bonferroni paired t-tests between the levels of one factor (level 0:
    first factor of the wide table, 1: second), on per-subject means over the
    other factor."""
    means = wide.T.groupby(level=factor_level).mean().T
    pairs = list(itertools.combinations(levels, 2))
    out = []
    for la, lb in pairs:
        md, t, df, p = _paired(means[la].to_numpy(), means[lb].to_numpy())
        pb = min(1.0, p * len(pairs)) if math.isfinite(p) else math.nan
        out.append({"a": la, "b": lb, "within": None, "mean_diff": md, "t": t, "df": df, "p": p, "p_bonf": pb,
                    "m": len(pairs), "significant": bool(pb < alpha)})
    return out


def posthoc_simple(wide: pd.DataFrame, factor_level: int, levels: list, other_levels: list, alpha: float = 0.05) -> list:
    """Simple main effects: pairs of levels of one factor within each level of
    the other; Bonferroni over the pairs within that level."""
    pairs = list(itertools.combinations(levels, 2))
    out = []
    for ol in other_levels:
        for la, lb in pairs:
            ca = (la, ol) if factor_level == 0 else (ol, la)
            cb = (lb, ol) if factor_level == 0 else (ol, lb)
            md, t, df, p = _paired(wide[ca].to_numpy(), wide[cb].to_numpy())
            pb = min(1.0, p * len(pairs)) if math.isfinite(p) else math.nan
            out.append({"a": la, "b": lb, "within": ol, "mean_diff": md, "t": t, "df": df, "p": p, "p_bonf": pb,
                        "m": len(pairs), "significant": bool(pb < alpha)})
    return out


def analyze_metric(df: pd.DataFrame, dv: str, subject: str = "subject", within=("mode", "shape"), alpha: float = 0.05,
                   levels: dict | None = None) -> dict:
    """ANOVA plus the post-hoc tests the paper reports in Table I: simple main
    effects of both factors when the interaction is significant, else main
    effects of each factor (all pairs are listed; `significant` marks p_bonf < alpha)."""
    res = rm_anova2(df, dv, subject, within, alpha, levels)
    res["posthoc"] = []
    res["posthoc_kind"] = None
    if not res["effects"]:
        return res
    wide, lv, _ = wide_table(df, dv, subject, tuple(within), res["levels"])
    a_name, b_name = within
    inter = res["effects"][2]
    if inter["significant"]:
        res["posthoc_kind"] = "simple main effects"
        for fl, fac, other in ((0, a_name, b_name), (1, b_name, a_name)):
            for r in posthoc_simple(wide, fl, lv[fac], lv[other], alpha):
                r.update(kind="simple", factor=fac)
                res["posthoc"].append(r)
    else:
        res["posthoc_kind"] = "main effects"
        for fl, fac in ((0, a_name), (1, b_name)):
            for r in posthoc_main(wide, fl, lv[fac], alpha):
                r.update(kind="main", factor=fac)
                res["posthoc"].append(r)
    return res
