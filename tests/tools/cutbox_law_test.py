"""Tests of the offline law tool cutbox-law (host_tools/tools/cutbox_law.cc).

Run with /usr/bin/python3 -m unittest -v cutbox_law_test (from tests/tools).
The binary is $CUTBOX_BIN_DIR/cutbox-law; CUTBOX_BIN_DIR defaults to build/bin
of the repository holding this file.

The expected law outputs below are derived by hand from CONTROL_SPEC.md section 3
with the default parameters of config/params.toml:
  K = diag(500, 350, 150, 15)   D = diag(44, 50, 24, 2)   B = diag(4, 4, 4, 0.05)
  K_lm 500, B_lm 16, K_ls 1000, B_ls 63, K_zm 1.2, B_zm 0.12,
  curv_k 0.025, curv_n 2, R_min 0.02  (so 1/R_min = 50)
Row 0 of every input is the engage instant: o = p_s - p_m is captured there and the
law's state reset, so row 0 always gives a zero slave wrench; the tests create
errors by moving the master (or the slave) in later rows.
"""

import math
import os
import pathlib
import random
import subprocess
import tempfile
import unittest

REPO = pathlib.Path(__file__).resolve().parents[2]
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
LAW = str(BIN_DIR / "cutbox-law")

IN_COLS = ("t,pm_x,pm_y,pm_z,pm_a,vm_x,vm_y,vm_z,vm_a,ps_x,ps_y,ps_z,ps_a,"
           "vs_x,vs_y,vs_z,vs_a,fe_x,fe_y,fe_z,me_a").split(",")
OUT_HEADER = "t,fm_x,fm_y,fm_z,mm_a,fs_x,fs_y,fs_z,ms_a"
TOL = 1e-9


def row(t, pm=(0, 0, 0, 0), vm=(0, 0, 0, 0), ps=(0, 0, 0, 0), vs=(0, 0, 0, 0), fe=(0, 0, 0, 0)):
    """One input row as a dict column -> float."""
    values = [t, *pm, *vm, *ps, *vs, *fe]
    assert len(values) == len(IN_COLS)
    return dict(zip(IN_COLS, (float(v) for v in values)))


def to_csv(rows, cols=IN_COLS, eol="\n"):
    lines = [",".join(cols)]
    for r in rows:
        lines.append(",".join(repr(r[c]) for c in cols))
    return eol.join(lines) + eol


def run_law(args, stdin_text):
    p = subprocess.run([LAW, *args], input=stdin_text, capture_output=True, text=True, timeout=120)
    return p.returncode, p.stdout, p.stderr


def parse_output(test, text):
    """Checks the header and the %.17g form of every number; returns rows of floats."""
    lines = text.split("\n")
    test.assertEqual(lines[-1], "", "output must end with a newline")
    lines = lines[:-1]
    test.assertEqual(lines[0], OUT_HEADER)
    rows = []
    for line in lines[1:]:
        fields = line.split(",")
        test.assertEqual(len(fields), 9, line)
        values = [float(f) for f in fields]
        for f, v in zip(fields, values):
            if math.isfinite(v):
                # 17 significant digits, exactly as printf("%.17g") prints it.
                test.assertEqual("%.17g" % v, f)
        rows.append(values)
    return rows


class LawCase(unittest.TestCase):
    def run_ok(self, mode, rows, extra_args=(), cols=IN_COLS):
        rc, out, err = run_law(["--mode", mode, *extra_args], to_csv(rows, cols))
        self.assertEqual(rc, 0, err)
        self.assertEqual(err, "")
        result = parse_output(self, out)
        self.assertEqual(len(result), len(rows), "one output row per input row")
        for r, o in zip(rows, result):
            self.assertEqual(o[0], r["t"], "t is copied exactly")
        return result

    def assert_row(self, got, fm, fs, what):
        """got: [t, fm_x, fm_y, fm_z, mm_a, fs_x, fs_y, fs_z, ms_a]."""
        for i, (g, e) in enumerate(zip(got[1:], list(fm) + list(fs))):
            self.assertAlmostEqual(g, e, delta=TOL, msg=f"{what}: output {OUT_HEADER.split(',')[i + 1]}")


# ------------------------------------------------------------------------- T
#
# T (eqs 3, 4): p_sd = p_m + o, pdot_sd = pdot_m,
#   tau_s = K e(p_sd, p_s) + D (pdot_m - pdot_s)   (yaw of e wrapped)
#   tau_m = tau_e - B pdot_m
#
# Row 0: p_m = (0.1, 0, 0.05, 0.2), p_s = (0.3, -0.1, 0.02, 0.5), all else 0.
#   o = (0.2, -0.1, -0.03, 0.3); p_sd = p_s, so tau_s = 0; tau_m = 0.
# Row 1: master 1 cm forward in x: p_m = (0.11, 0, 0.05, 0.2), pdot_m = (0.1, 0, 0, 0);
#   slave still; tau_e = (1, -2, 3, 0.1).
#   e = (0.01, 0, 0, 0); tau_s = (500*0.01 + 44*0.1, 0, 0, 0) = (9.4, 0, 0, 0)
#   tau_m = (1 - 4*0.1, -2, 3, 0.1) = (0.6, -2, 3, 0.1)
# Row 2: p_m = (0.11, 0.02, 0.045, 0.3), pdot_m = (0, 0.2, -0.05, 1.0);
#   p_s = (0.305, -0.1, 0.02, 0.5), pdot_s = (0.05, 0, 0, 0.5); tau_e = 0.
#   p_sd = (0.31, -0.08, 0.015, 0.6); e = (0.005, 0.02, -0.005, 0.1)
#   K e = (2.5, 7, -0.75, 1.5); D (pdot_m - pdot_s) = D (-0.05, 0.2, -0.05, 0.5)
#       = (-2.2, 10, -1.2, 1.0)
#   tau_s = (0.3, 17, -1.95, 2.5); tau_m = -B pdot_m = (0, -0.8, 0.2, -0.05)
# Row 3: master yaw 3.7 (a large turn), still: p_sd yaw = 4.0, e yaw = wrap(3.5) = 3.5 - 2 pi;
#   tau_s = (2.5, 7, -0.75, 15 (3.5 - 2 pi)) = (..., -41.7477796076938); tau_m = 0.
T_ROWS = [
    row(0.000, pm=(0.1, 0, 0.05, 0.2), ps=(0.3, -0.1, 0.02, 0.5)),
    row(0.001, pm=(0.11, 0, 0.05, 0.2), vm=(0.1, 0, 0, 0), ps=(0.3, -0.1, 0.02, 0.5), fe=(1, -2, 3, 0.1)),
    row(0.002, pm=(0.11, 0.02, 0.045, 0.3), vm=(0, 0.2, -0.05, 1.0), ps=(0.305, -0.1, 0.02, 0.5),
        vs=(0.05, 0, 0, 0.5)),
    row(0.003, pm=(0.11, 0.02, 0.045, 3.7), ps=(0.305, -0.1, 0.02, 0.5)),
]
T_EXPECTED = [
    ((0, 0, 0, 0), (0, 0, 0, 0)),
    ((0.6, -2, 3, 0.1), (9.4, 0, 0, 0)),
    ((0, -0.8, 0.2, -0.05), (0.3, 17, -1.95, 2.5)),
    ((0, 0, 0, 0), (2.5, 7, -0.75, 15 * (3.5 - 2 * math.pi))),
]

# ------------------------------------------------------------------------- U
#
# U (eqs 5-9). Slave yaw pi/2: u_s = (0, 1, 0), l(a_s) = (-1, 0, 0), so K', D' put the
# x gains along world y and the y gains along world x.
#
# Row 0: p_m = (0, 0, 0.1, 0), p_s = (0.2, 0.1, 0, pi/2); o = (0.2, 0.1, -0.1, pi/2).
#   t_lm = (0, 0, 0.1), t_ls = (0.2, 0.1, 0), d_tot = 0; everything 0.
# Row 1: master to (0.01, 0.002, 0.096, 0), pdot_m = (0.1, 0.02, -0.04, 0); slave still;
#   tau_e = (1, 2, 3, 0.04).  x_m = (1, 0, 0), n_lm = (0, 1, 0).
#   Dt_m.x_m = 0.01 -> t_lm = (0.01, 0, 0.1); d_lm = 0.002
#   tau_lm = -500*0.002 n_lm - 16*0.02 n_lm = (0, -1.32, 0)
#   d_tot = 0.01; t_sd = (0.2, 0.1, 0) + 0.01 u_s + (0, 0, 0.096 - 0.1) = (0.2, 0.11, -0.004)
#   a_sd = 0 + pi/2; pdot_sd = (0.1 u_s - 0.04 z_b, 0) = (0, 0.1, -0.04, 0)
#   e = (0, 0.01, -0.004, 0): along (u_s, l_s, z) = (0.01, 0, -0.004) -> K' e = (0, 5, -0.6, 0)
#   pdot_sd - pdot_s along (u_s, l_s, z) = (0.1, 0, -0.04) -> D' = (0, 4.4, -0.96, 0)
#   tau_ls = 0 (slave on its plane, still)
#   tau_s = (0, 9.4, -1.56, 0)
#   map(tau_e) = (f.u_s) x_m + (f.l_s) n_lm + f_z z_b = 2 x_m - 1 n_lm + 3 z_b = (2, -1, 3), m 0.04
#   - B pdot_m = -(0.4, 0.08, -0.16, 0) -> (1.6, -1.08, 3.16, 0.04); S_x drops the y (n_lm) part
#   tau_m = tau_c + tau_nc = (0, -1.32, 0, 0) + (1.6, 0, 3.16, 0.04) = (1.6, -1.32, 3.16, 0.04)
# Row 2: master still at row 1's pose, pdot_m = (0, 0, 0, 0.5); slave moved
#   Dt_s = (-0.001, 0.004, -0.002) to p_s = (0.199, 0.104, -0.002, pi/2),
#   pdot_s = (-0.01, 0.04, -0.02, 0.1); tau_e = 0.
#   tau_lm = -500*0.002 n_lm = (0, -1, 0)
#   d_tot = 0.01 - Dt_s.u_s = 0.01 - 0.004 = 0.006
#   t_sd = (0.199, 0.104, 0) + 0.006 u_s + (0, 0, -0.004) = (0.199, 0.11, -0.004); a_sd = pi/2
#   pdot_sd = (0, 0, 0, 0.5)
#   t_ls += 0.004 u_s -> (0.2, 0.104, 0); d_ls = (t_s - t_ls).l_s = (-0.001, 0, -0.002).(-1, 0, 0) = 0.001
#   tau_ls = -1000*0.001 l_s - 63 (pdot_s.l_s = 0.01) l_s = -1.63 (-1, 0, 0) = (1.63, 0, 0)
#   e = (0, 0.006, -0.002, 0) -> (u_s, l_s, z) = (0.006, 0, -0.002) -> K' e = (0, 3, -0.3, 0)
#   pdot_sd - pdot_s = (0.01, -0.04, 0.02, 0.4) -> (u_s, l_s, z) = (-0.04, -0.01, 0.02)
#     -> D' = -1.76 u_s - 0.5 l_s + 0.48 z_b, yaw 2*0.4 = (0.5, -1.76, 0.48, 0.8)
#   tau_s = (2.13, 1.24, 0.18, 0.8)
#   tau_m = (0, -1, 0, 0) + (0, 0, 0, -0.05*0.5) = (0, -1, 0, -0.025)
# Row 3: master to (0.02, 0.002, 0.096, 0.1), pdot_m = (0.1, 0, 0, 0); slave still, pdot_s = 0.
#   x_m = (c, s, 0), n_lm = (-s, c, 0) with c = cos 0.1, s = sin 0.1.
#   Dt_m = (0.01, 0, 0): Dt_m.x_m = 0.01 c; t_lm moves along x_m, which is normal to n_lm, so
#   d_lm = (t_m - t_lm_before).n_lm = (0.01, 0.002, -0.004).n_lm = -0.01 s + 0.002 c
#   tau_lm = (-500 d_lm - 16 (pdot_m.n_lm = -0.1 s)) n_lm = (-500 d_lm + 1.6 s) n_lm
#   d_tot = 0.006 + 0.01 c; t_sd = (0.199, 0.104 + d_tot, -0.004); a_sd = 0.1 + pi/2
#   pdot_sd = (0.1 c u_s, 0) = (0, 0.1 c, 0, 0)
#   tau_ls = -1000*0.001 l_s = (1, 0, 0)
#   e = (0, d_tot, -0.002, 0.1) -> K' e = (0, 500 d_tot, -0.3, 1.5); D' = (0, 4.4 c, 0, 0)
#   tau_s = (1, 500 d_tot + 4.4 c, -0.3, 1.5) = (1, 3 + 9.4 c, -0.3, 1.5)
#   tau_nc = S_x(-B pdot_m) = (-0.4, 0, 0) without its n_lm part = -0.4 c x_m = (-0.4 c^2, -0.4 s c, 0), yaw 0
#   tau_m = tau_lm + tau_nc
HALF_PI = math.pi / 2
U_ROWS = [
    row(0.000, pm=(0, 0, 0.1, 0), ps=(0.2, 0.1, 0, HALF_PI)),
    row(0.001, pm=(0.01, 0.002, 0.096, 0), vm=(0.1, 0.02, -0.04, 0), ps=(0.2, 0.1, 0, HALF_PI),
        fe=(1, 2, 3, 0.04)),
    row(0.002, pm=(0.01, 0.002, 0.096, 0), vm=(0, 0, 0, 0.5), ps=(0.199, 0.104, -0.002, HALF_PI),
        vs=(-0.01, 0.04, -0.02, 0.1)),
    row(0.003, pm=(0.02, 0.002, 0.096, 0.1), vm=(0.1, 0, 0, 0), ps=(0.199, 0.104, -0.002, HALF_PI)),
]


def _u_row3():
    c, s = math.cos(0.1), math.sin(0.1)
    d_lm = -0.01 * s + 0.002 * c
    k = -500 * d_lm + 1.6 * s
    tau_lm = (k * -s, k * c, 0.0)
    tau_m = (tau_lm[0] - 0.4 * c * c, tau_lm[1] - 0.4 * s * c, 0.0, 0.0)
    tau_s = (1.0, 3 + 9.4 * c, -0.3, 1.5)
    return tau_m, tau_s


U_EXPECTED = [
    ((0, 0, 0, 0), (0, 0, 0, 0)),
    ((1.6, -1.32, 3.16, 0.04), (0, 9.4, -1.56, 0)),
    ((0, -1, 0, -0.025), (2.13, 1.24, 0.18, 0.8)),
    _u_row3(),
]

# ------------------------------------------------------------------------- C
#
# C (eqs 10-12): U plus the pivot a_md and integrated slave yaw a_sd (both reset to
# the row-0 yaws), kappa = min(|da|^2 / 0.025, 50), Da = sgn(da) |Dt_m.x_m| kappa.
#
# Row 0: p_m = (0, 0, 0.05, 0), p_s = (0.1, 0, 0, 0); o = (0.1, 0, -0.05, 0). All 0.
# Row 1: master turns the handle to yaw 0.1 without travel, pdot_m = (0, 0, 0, 1).
#   da = 0.1, kappa = 0.01/0.025 = 0.4, but Dt_m = 0 -> Da = 0: a_md = a_sd = 0; v_f = 0 -> adot_sd = 0
#   tau_s = 0 (slave at p_sd, no desired velocity)
#   tau_c yaw = 1.2 (0 - 0.1) - 0.12*1 = -0.24; tau_nc yaw dropped by S_x (C), force part 0
#   tau_m = (0, 0, 0, -0.24)
# Row 2: master travels 1 cm along x_m = u(0.1): t_m = (0.01 cos .1, 0.01 sin .1, 0.05),
#   pdot_m = 0.1 x_m; tau_e = (0.5, 0, 0, 0).
#   Dt_m.x_m = 0.01, Da = 0.4*0.01 = 0.004 -> a_md = a_sd = 0.004; adot_sd = 0.1*0.4 = 0.04
#   t_lm follows to t_m: d_lm = 0, pdot_m.n_lm = 0 -> tau_lm = 0
#   d_tot = 0.01; u_s = (1, 0, 0): t_sd = (0.11, 0, 0); pdot_sd = (0.1, 0, 0, 0.04)
#   tau_s = (500*0.01 + 44*0.1, 0, 0, 15*0.004 + 2*0.04) = (9.4, 0, 0, 0.14)
#   tau_c yaw = 1.2 (0.004 - 0.1) = -0.1152
#   map(tau_e) = 0.5 x_m; - B pdot_m = -0.4 x_m -> tau_nc = 0.1 x_m (along x_m: S_x keeps it)
#   tau_m = (0.1 cos .1, 0.1 sin .1, 0, -0.1152)
# Row 3: handle turned to yaw 2.0, master backs up 1 mm along x_m = u(2):
#   t_m = t_m(row 2) - 0.001 u(2), pdot_m = -0.01 u(2); tau_e = 0.
#   da = 2 - 0.004 = 1.996, |da|^2/k = 159.4 > 50 -> kappa = 50 (R_min clamp)
#   Da = +0.001*50 = 0.05 -> a_md = a_sd = 0.054; adot_sd = |v_f| kappa = 0.01*50 = 0.5
#   d_tot = 0.01 - 0.001 = 0.009; t_sd = (0.109, 0, 0); pdot_sd = (-0.01, 0, 0, 0.5)
#   tau_s = (500*0.009 - 44*0.01, 0, 0, 15*0.054 + 2*0.5) = (4.06, 0, 0, 1.81)
#   tau_c yaw = 1.2 (0.054 - 2) = -2.3352; tau_lm = 0 (t_lm follows, pdot_m along x_m)
#   tau_nc = -B pdot_m = 0.04 u(2)
#   tau_m = (0.04 cos 2, 0.04 sin 2, 0, -2.3352)
# Row 4: handle turned back to yaw -0.5, master travels 2 mm along u(-0.5), pdot_m = 0.
#   da = -0.5 - 0.054 = -0.554, kappa = 0.554^2/0.025 = 12.27664
#   Da = -0.002*12.27664 = -0.02455328 -> a_md = a_sd = 0.02944672; adot_sd = 0
#   d_tot = 0.011; t_sd = (0.111, 0, 0); pdot_sd = 0
#   tau_s = (500*0.011, 0, 0, 15*0.02944672) = (5.5, 0, 0, 0.4417008)
#   tau_c yaw = 1.2 (0.02944672 + 0.5) = 0.635336064; tau_nc = 0
C_T2 = (0.01 * math.cos(0.1), 0.01 * math.sin(0.1), 0.05)
C_T3 = (C_T2[0] - 0.001 * math.cos(2.0), C_T2[1] - 0.001 * math.sin(2.0), 0.05)
C_T4 = (C_T3[0] + 0.002 * math.cos(-0.5), C_T3[1] + 0.002 * math.sin(-0.5), 0.05)
C_ROWS = [
    row(0.000, pm=(0, 0, 0.05, 0), ps=(0.1, 0, 0, 0)),
    row(0.001, pm=(0, 0, 0.05, 0.1), vm=(0, 0, 0, 1), ps=(0.1, 0, 0, 0)),
    row(0.002, pm=(*C_T2, 0.1), vm=(0.1 * math.cos(0.1), 0.1 * math.sin(0.1), 0, 0), ps=(0.1, 0, 0, 0),
        fe=(0.5, 0, 0, 0)),
    row(0.003, pm=(*C_T3, 2.0), vm=(-0.01 * math.cos(2.0), -0.01 * math.sin(2.0), 0, 0), ps=(0.1, 0, 0, 0)),
    row(0.004, pm=(*C_T4, -0.5), ps=(0.1, 0, 0, 0)),
]
C_EXPECTED = [
    ((0, 0, 0, 0), (0, 0, 0, 0)),
    ((0, 0, 0, -0.24), (0, 0, 0, 0)),
    ((0.1 * math.cos(0.1), 0.1 * math.sin(0.1), 0, -0.1152), (9.4, 0, 0, 0.14)),
    ((0.04 * math.cos(2.0), 0.04 * math.sin(2.0), 0, -2.3352), (4.06, 0, 0, 1.81)),
    ((0, 0, 0, 0.635336064), (5.5, 0, 0, 0.4417008)),
]

CASES = {"T": (T_ROWS, T_EXPECTED), "U": (U_ROWS, U_EXPECTED), "C": (C_ROWS, C_EXPECTED)}


class HandDerivedTest(LawCase):
    def check_mode(self, mode):
        rows, expected = CASES[mode]
        got = self.run_ok(mode, rows)
        for i, (g, (fm, fs)) in enumerate(zip(got, expected)):
            self.assert_row(g, fm, fs, f"mode {mode} row {i}")

    def test_t(self):
        self.check_mode("T")

    def test_u(self):
        self.check_mode("U")

    def test_c(self):
        self.check_mode("C")

    def test_column_order_does_not_matter(self):
        cols = list(reversed(IN_COLS))
        random.Random(7).shuffle(cols)
        for mode, (rows, _) in CASES.items():
            with self.subTest(mode=mode):
                _, ref, _ = run_law(["--mode", mode], to_csv(rows))
                rc, out, err = run_law(["--mode", mode], to_csv(rows, cols))
                self.assertEqual(rc, 0, err)
                self.assertEqual(out, ref)

    def test_crlf_spaces_and_trailing_blank_lines(self):
        rows, _ = CASES["U"]
        _, ref, _ = run_law(["--mode", "U"], to_csv(rows))
        text = to_csv(rows, eol="\r\n").replace(",", " , ") + "\r\n\n"
        rc, out, err = run_law(["--mode", "U"], text)
        self.assertEqual(rc, 0, err)
        self.assertEqual(out, ref)

    def test_mode_flag_with_equals(self):
        rows, _ = CASES["C"]
        _, ref, _ = run_law(["--mode", "C"], to_csv(rows))
        rc, out, err = run_law(["--mode=C"], to_csv(rows))
        self.assertEqual(rc, 0, err)
        self.assertEqual(out, ref)

    def test_full_precision_round_trip(self):
        # 0.1 + tiny: only 17 significant digits carry it.
        r = [row(0.0), row(0.1, pm=(1e-3 / 3, 0, 0, 0))]
        got = self.run_ok("T", r)
        self.assertEqual(got[1][0], 0.1)
        # tau_s_x = K_x * (1e-3/3) exactly as the law computes it in double
        self.assertAlmostEqual(got[1][5], 500 * (1e-3 / 3), delta=1e-15)

    def test_nan_is_accepted_and_propagates(self):
        r = [row(0.0), row(0.001, pm=(float("nan"), 0, 0, 0))]
        rc, out, err = run_law(["--mode", "T"], to_csv(r))
        self.assertEqual(rc, 0, err)
        got = parse_output(self, out)
        self.assertTrue(math.isnan(got[1][5]), out)  # fs_x = K_x (nan - ...)
        self.assertEqual(got[1][1], 0.0)             # fm_x = fe_x - B_x vm_x, finite

    def test_inf_is_accepted(self):
        text = ",".join(IN_COLS) + "\n" + ",".join(["0"] * 21) + "\n" + \
            ",".join(["0.001", "inf"] + ["0"] * 19) + "\n"
        rc, out, err = run_law(["--mode", "T"], text)
        self.assertEqual(rc, 0, err)
        got = parse_output(self, out)
        self.assertEqual(got[1][5], math.inf)


class ParamsTest(LawCase):
    def write(self, text):
        f = tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False)
        f.write(text)
        f.close()
        self.addCleanup(os.unlink, f.name)
        return f.name

    def test_k_x_doubled(self):
        # T with K_x = 1000 instead of 500 (T_ROWS, derivation above):
        #   row 1 fs_x = 1000*0.01 + 44*0.1 = 14.4; row 2 fs_x = 1000*0.005 - 2.2 = 2.8;
        #   row 3 has no velocity: fs_x = 1000*0.005 = 5.0, twice the default 2.5.
        # Everything else as with the defaults.
        path = self.write("[gains]\nK_x = 1000.0\n")
        got = self.run_ok("T", T_ROWS, ["--params", path])
        expected = [list(fm) + list(fs) for fm, fs in T_EXPECTED]
        expected[1][4] = 14.4
        expected[2][4] = 2.8
        expected[3][4] = 5.0
        for i, (g, e) in enumerate(zip(got, expected)):
            self.assert_row(g, e[:4], e[4:], f"K_x doubled, row {i}")

    def test_k_lm_changes_the_wall(self):
        # U row 1 with K_lm = 250: tau_lm_y = -250*0.002 - 16*0.02 = -0.82 (default -1.32).
        path = self.write("[unicycle]\nK_lm = 250\n")
        got = self.run_ok("U", U_ROWS[:2], ["--params=" + path])
        self.assert_row(got[1], (1.6, -0.82, 3.16, 0.04), (0, 9.4, -1.56, 0), "K_lm halved")

    def test_schema_file_gives_the_defaults(self):
        schema = REPO / "config" / "params.toml"
        rc, ref, _ = run_law(["--mode", "C"], to_csv(C_ROWS))
        rc2, out, err = run_law(["--mode", "C", "--params", str(schema)], to_csv(C_ROWS))
        self.assertEqual(rc2, 0, err)
        self.assertEqual(out, ref)

    def test_an_image_or_a_store_gives_what_its_source_gives(self):
        # tools/params_choice.h: the same three ways as every tool; the built image of a source
        # changes K_lm as the source does (expected values: test_k_lm_changes_the_wall)
        source = self.write("[unicycle]\nK_lm = 250\n")
        tmp = tempfile.TemporaryDirectory(prefix="cutbox_law_test.")
        self.addCleanup(tmp.cleanup)
        image, store = f"{tmp.name}/k_lm.cbp", f"{tmp.name}/k_lm.store"
        param = str(BIN_DIR / "cutbox-param")
        for cmd in ([param, "compile", source, "-o", image], [param, "flash", image, "--store", store]):
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            self.assertEqual(p.returncode, 0, p.stderr)
        _, ref, _ = run_law(["--mode", "U", "--params", source], to_csv(U_ROWS[:2]))
        for args in (["--image", image], ["--store=" + store]):
            rc, out, err = run_law(["--mode", "U", *args], to_csv(U_ROWS[:2]))
            self.assertEqual(rc, 0, err)
            self.assertEqual(out, ref, args)
        rc, out, err = run_law(["--mode", "U", "--image", source], to_csv(U_ROWS[:2]))  # a source is not an image
        self.assertEqual((rc, out), (1, ""))
        self.assertIn(f"{source}: not a usable parameter image", err)
        rc, _, err = run_law(["--mode", "U", "--params", source, "--image", image], "")
        self.assertEqual(rc, 2)
        self.assertIn("--params excludes --image", err)

    def test_bad_params_file_lists_every_error(self):
        path = self.write("[gains]\nK_x = -3\nK_q = 1.0\n[loop]\nperiod_us = 1.5\n")
        rc, out, err = run_law(["--mode", "T", "--params", path], to_csv(T_ROWS))
        self.assertEqual(rc, 1)
        self.assertEqual(out, "")
        self.assertIn(f"{path}:2: gains.K_x = -3 is out of range [0, 5000] N/m", err)
        self.assertIn(f"{path}:3: unknown key 'gains.K_q'", err)
        self.assertIn(f"{path}:5: loop.period_us = 1.5", err)

    def test_unreadable_params_file(self):
        rc, out, err = run_law(["--mode", "T", "--params", "/nonexistent/p.toml"], to_csv(T_ROWS))
        self.assertEqual(rc, 1)
        self.assertIn("/nonexistent/p.toml", err)


class InputErrorTest(unittest.TestCase):
    def expect_error(self, text, *needles, mode="T"):
        rc, _, err = run_law(["--mode", mode], text)
        self.assertEqual(rc, 1, err)
        for n in needles:
            self.assertIn(n, err)
        return err

    def test_missing_column(self):
        cols = [c for c in IN_COLS if c != "vs_y"]
        text = ",".join(cols) + "\n" + ",".join(["0"] * len(cols)) + "\n"
        self.expect_error(text, "line 1", "vs_y", "missing")

    def test_extra_column_is_named(self):
        cols = IN_COLS + ["temperature"]
        text = ",".join(cols) + "\n" + ",".join(["0"] * len(cols)) + "\n"
        self.expect_error(text, "line 1", "temperature")

    def test_duplicate_column(self):
        cols = IN_COLS + ["pm_x"]
        text = ",".join(cols) + "\n" + ",".join(["0"] * len(cols)) + "\n"
        self.expect_error(text, "pm_x", "twice")

    def test_not_a_number_names_line_and_column(self):
        lines = [",".join(IN_COLS)] + [",".join(["0"] * 21)] * 5
        bad = ["0"] * 21
        bad[IN_COLS.index("vm_x")] = "abc"
        lines.append(",".join(bad))  # line 7
        err = self.expect_error("\n".join(lines) + "\n")
        self.assertIn("cutbox-law: line 7, column vm_x: 'abc' is not a number", err)

    def test_empty_field_is_not_a_number(self):
        bad = ["0"] * 21
        bad[IN_COLS.index("fe_z")] = ""
        self.expect_error(",".join(IN_COLS) + "\n" + ",".join(bad) + "\n", "line 2, column fe_z", "not a number")

    def test_wrong_field_count(self):
        text = ",".join(IN_COLS) + "\n" + ",".join(["0"] * 21) + "\n" + ",".join(["0"] * 20) + "\n"
        self.expect_error(text, "line 3", "20 fields", "21")

    def test_no_rows(self):
        self.expect_error(",".join(IN_COLS) + "\n", "no data rows")

    def test_empty_input(self):
        self.expect_error("", "line 1")

    def test_blank_line_in_the_middle(self):
        text = ",".join(IN_COLS) + "\n" + ",".join(["0"] * 21) + "\n\n" + ",".join(["0"] * 21) + "\n"
        self.expect_error(text, "line 3", "empty line")


class UsageTest(unittest.TestCase):
    GOOD = to_csv(T_ROWS)

    def expect_usage(self, args):
        rc, out, err = run_law(args, self.GOOD)
        self.assertEqual(rc, 2, err)
        self.assertIn("usage: cutbox-law", err)
        self.assertEqual(out, "")
        return err

    def test_help(self):
        rc, out, err = run_law(["--help"], "")
        self.assertEqual(rc, 0)
        self.assertIn("usage: cutbox-law --mode T|U|C", out)
        self.assertIn("does NOT unwrap", out)  # the yaw note
        self.assertIn("nan", out)
        self.assertEqual(err, "")

    def test_help_lists_the_options_and_the_exit_status(self):
        rc, out, _ = run_law(["-h"], "")
        self.assertEqual(rc, 0)
        self.assertTrue(out.startswith("usage: cutbox-law --mode T|U|C [--sigma S] [--phi F] [--params FILE | "
                                       "--image FILE | --store FILE]"), out)
        for needle in ("--mode M", "--sigma S", "--phi F", "--params FILE", "--image FILE", "--store FILE", "--version",
                       "Exit status: 0 success"):
            self.assertIn(needle, out)

    def test_version(self):
        rc, out, err = run_law(["--version"], "")
        self.assertEqual(rc, 0, err)
        self.assertEqual(err, "")
        self.assertRegex(out, r"^cutbox-law \S+ \(parameter schema 0x[0-9A-F]{8} v\d+\)\n$")

    def test_bad_mode(self):
        self.assertIn("'X'", self.expect_usage(["--mode", "X"]))
        self.assertIn("'X'", self.expect_usage(["--mode=X"]))

    def test_missing_mode(self):
        self.assertIn("missing --mode", self.expect_usage([]))

    def test_missing_flag_value(self):
        self.expect_usage(["--mode"])
        self.expect_usage(["--mode", "T", "--params"])

    def test_unknown_flag(self):
        self.assertIn("--frobnicate", self.expect_usage(["--mode", "T", "--frobnicate"]))

    def test_positional_argument(self):
        self.expect_usage(["--mode", "T", "input.csv"])


class ScaleTest(LawCase):
    """--sigma and --phi (CONTROL_SPEC 8), on T_ROWS' first two rows.

    Row 1: the master 1 cm forward at 0.1 m/s, the slave still, tau_e = (1, -2, 3, 0.1).
    sigma 0.5: t~_m moves 0.5 cm: e = (0.005, 0, 0, 0), pdot_sd = (0.05, 0, 0, 0),
      tau_s = (500*0.005 + 44*0.05, 0, 0, 0) = (4.7, 0, 0, 0)
    phi 2: tau_m = 2 tau_e - B pdot_m = (2 - 0.4, -4, 6, 0.2) = (1.6, -4, 6, 0.2)"""

    def test_half_motion_double_force(self):
        out = self.run_ok("T", T_ROWS[:2], ["--sigma", "0.5", "--phi=2"])
        self.assert_row(out[0], (0, 0, 0, 0), (0, 0, 0, 0), "row 0 (engage)")
        self.assert_row(out[1], (1.6, -4, 6, 0.2), (4.7, 0, 0, 0), "row 1")

    def test_ones_are_the_unscaled_law_exactly(self):
        for mode, rows in (("T", T_ROWS), ("U", U_ROWS), ("C", C_ROWS)):
            _, ref, _ = run_law(["--mode", mode], to_csv(rows))
            rc, out, err = run_law(["--mode", mode, "--sigma", "1", "--phi", "1"], to_csv(rows))
            self.assertEqual((rc, out), (0, ref), f"{mode}: {err}")

    def test_outside_the_envelope_is_a_usage_error(self):
        for args, needle in ((["--sigma", "3"], "--sigma 3 is outside the envelope [0.1, 2]"),
                             (["--sigma", "0.05"], "--sigma 0.05 is outside the envelope [0.1, 2]"),
                             (["--phi", "6"], "--phi 6 is outside the envelope [0.1, 5]"),
                             (["--sigma", "2", "--phi", "2"], "sigma x phi <= 2"),
                             (["--sigma", "nan"], "--sigma nan is outside the envelope")):
            rc, out, err = run_law(["--mode", "T", *args], to_csv(T_ROWS))
            self.assertEqual(rc, 2, f"{args}: {err}")
            self.assertIn(needle, err)
            self.assertIn("usage: cutbox-law", err)
            self.assertEqual(out, "")

    def test_not_a_number(self):
        rc, _, err = run_law(["--mode", "T", "--phi", "abc"], to_csv(T_ROWS))
        self.assertEqual(rc, 2, err)
        self.assertIn("--phi", err)


class LargeInputTest(unittest.TestCase):
    def test_100k_rows(self):
        n = 100_000
        header = ",".join(IN_COLS)
        lines = [header]
        for i in range(n):
            t = i * 0.001
            s, c = math.sin(t), math.cos(t)
            # master on a slow circle, slave lagging, small contact force
            vals = [t, 0.05 * c, 0.05 * s, 0.01, t * 0.1, -0.05 * s, 0.05 * c, 0, 0.1,
                    0.05 * c - 0.001, 0.05 * s, 0.01, t * 0.1, -0.05 * s, 0.05 * c, 0, 0.1,
                    0.1 * s, 0, 1.0, 0]
            lines.append(",".join("%.9g" % v for v in vals))
        text = "\n".join(lines) + "\n"
        for mode in ("T", "U", "C"):
            with self.subTest(mode=mode):
                rc, out, err = run_law(["--mode", mode], text)
                self.assertEqual(rc, 0, err)
                self.assertEqual(out.count("\n"), n + 1)
                last = out.rstrip("\n").rsplit("\n", 1)[1].split(",")
                self.assertEqual(len(last), 9)
                self.assertTrue(all(math.isfinite(float(v)) for v in last), last)


if __name__ == "__main__":
    unittest.main()
