"""Metrics of one trial (host_tools/analysis/cutbox_analysis/metrics.py)."""

import math
import os
import unittest

import numpy as np
from scipy import signal

import _support  # noqa: F401  (sys.path)
from cutbox_analysis import metrics
from cutbox_analysis.metrics import (
    PolylineIndex,
    RoughnessFilter,
    closest_on_polyline_bruteforce,
    lateral_force,
    trial_metrics,
)


def brute_distance(points, polyline):
    """Independent O(N M) point-to-segment distance, written out here."""
    p = np.asarray(polyline, float)
    out = np.empty(len(points))
    for i, q in enumerate(np.asarray(points, float)):
        best = math.inf
        for a, b in zip(p[:-1], p[1:]):
            ab = b - a
            den = ab @ ab
            t = 0.0 if den == 0 else min(1.0, max(0.0, (q - a) @ ab / den))
            best = min(best, float(np.hypot(*(a + t * ab - q))))
        out[i] = best
    return out


def brute_distance_np(points, polyline):
    """The same, vectorised over segments (numpy broadcasting), for larger cases."""
    p = np.asarray(polyline, float)
    a, ab = p[:-1], p[1:] - p[:-1]
    den = np.einsum("ij,ij->i", ab, ab)
    safe = np.where(den > 0, den, 1.0)
    out = np.empty(len(points))
    for i, q in enumerate(np.asarray(points, float)):
        t = np.where(den > 0, np.clip(((q - a) * ab).sum(axis=1) / safe, 0.0, 1.0), 0.0)
        out[i] = np.hypot(*(a + t[:, None] * ab - q).T).min()
    return out


def run(x, y, target, contact=None, yaw=None, fex=None, fey=None, t=None, **kw):
    n = len(x)
    return trial_metrics(
        np.arange(n) * 1e-3 if t is None else t,
        x,
        y,
        np.zeros(n) if yaw is None else yaw,
        np.zeros(n) if fex is None else fex,
        np.zeros(n) if fey is None else fey,
        np.ones(n, bool) if contact is None else contact,
        target,
        **kw,
    )


class ErrorMetric(unittest.TestCase):
    def test_straight_cut_1mm_beside_straight_target_has_error_1mm(self):
        x = np.linspace(0.0, 0.1, 1001)
        m = run(x, np.full_like(x, 0.001), [[0.0, 0.0], [0.1, 0.0]])
        self.assertAlmostEqual(m["error_mm"], 1.0, places=9)

    def test_cut_equal_to_target_has_error_0(self):
        target = np.array([[0.0, 0.0], [0.03, 0.01], [0.06, -0.02], [0.1, 0.0]])
        # the vertices and points inside every segment
        s = np.linspace(0.0, 1.0, 50)[:, None]
        pts = np.vstack([target] + [a + s * (b - a) for a, b in zip(target[:-1], target[1:])])
        m = run(pts[:, 0], pts[:, 1], target)
        self.assertLess(m["error_mm"], 1e-12)

    def test_closest_point_in_segment_interior_not_vertex(self):
        target = np.array([[0.0, 0.0], [0.010, 0.0]])
        d, c, seg, t = PolylineIndex(target).query([[0.005, 0.003]])
        self.assertAlmostEqual(d[0], 0.003, places=15)
        np.testing.assert_allclose(c[0], [0.005, 0.0], atol=1e-15)
        self.assertEqual(seg[0], 0)
        self.assertAlmostEqual(t[0], 0.5, places=12)
        # the nearest vertex is sqrt(5^2 + 3^2) mm away: a vertex-only search would say 5.83 mm
        m = run(np.array([0.005]), np.array([0.003]), target)
        self.assertAlmostEqual(m["error_mm"], 3.0, places=9)

    def test_interior_of_long_segment_next_to_dense_ones(self):
        dense = np.column_stack([np.linspace(-0.02, 0.0, 2001), np.zeros(2001)])
        target = np.vstack([dense, [[0.2, 0.05]]])  # one 206 mm segment after 2000 of 0.01 mm
        q = np.array([[0.1, 0.025 + 0.004], [0.15, 0.0375 - 0.002]])
        d, _, seg, t = PolylineIndex(target).query(q)
        np.testing.assert_allclose(d, brute_distance(q, target), rtol=0, atol=1e-15)
        self.assertTrue(np.all(seg == 2000))
        self.assertTrue(np.all((t > 0.1) & (t < 0.9)))


class SearchAgreesWithBruteForce(unittest.TestCase):
    def cases(self):
        rng = np.random.default_rng(42)
        walk = np.cumsum(rng.normal(size=(300, 2)), axis=0) * 1e-3
        walk[40] = walk[39]  # zero-length segment
        walk[120:122] += 0.05  # two long jumps
        circle = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 400)), np.sin(np.linspace(0, 2 * np.pi, 400))]) * 0.04
        zigzag = np.column_stack([np.linspace(0, 0.1, 61), 0.01 * (np.arange(61) % 2)])
        two = np.array([[0.0, 0.0], [0.1, 0.02]])
        hairpin = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 1e-5], [0.1, 2e-5]])
        return {"walk": walk, "circle": circle, "zigzag": zigzag, "two": two, "hairpin": hairpin}

    def test_random_points_match_bruteforce(self):
        rng = np.random.default_rng(7)
        for name, poly in self.cases().items():
            lo, hi = poly.min(axis=0) - 0.03, poly.max(axis=0) + 0.03
            q = np.vstack([
                rng.uniform(lo, hi, size=(3000, 2)),  # around
                poly[rng.integers(0, len(poly), 500)] + rng.normal(scale=1e-4, size=(500, 2)),  # very near
                rng.uniform(lo - 1.0, hi + 1.0, size=(200, 2)),  # far away
                np.zeros((1, 2)),  # centre of the circle: every point equidistant
            ])
            ref_d, _ = closest_on_polyline_bruteforce(q, poly)
            ref_d2 = brute_distance(q[:40], poly)
            np.testing.assert_allclose(ref_d[:40], ref_d2, rtol=0, atol=1e-15, err_msg=name)
            searches = [(k0, False) for k0 in (1, 4, 8)] + ([(4, True)] if metrics.NATIVE_LIBRARY else [])
            for k0, native in searches:
                d, c, seg, t = PolylineIndex(poly).query(q, k0=k0, native=native)
                np.testing.assert_allclose(d, ref_d, rtol=1e-12, atol=1e-16, err_msg=f"{name} k0={k0} native={native}")
                # the returned closest point is on the returned segment and at the returned distance
                a, b = poly[seg], poly[seg + 1]
                np.testing.assert_allclose(c, a + t[:, None] * (b - a), atol=1e-14, err_msg=name)
                np.testing.assert_allclose(np.hypot(*(c - q).T), d, rtol=1e-12, atol=1e-15, err_msg=name)

    def test_non_finite_query_rows_are_nan(self):
        d, c, seg, _ = PolylineIndex([[0, 0], [1, 0]]).query([[0.5, 1.0], [math.nan, 0.0]])
        self.assertAlmostEqual(d[0], 1.0)
        self.assertTrue(math.isnan(d[1]))
        self.assertEqual(seg[1], -1)


@unittest.skipUnless(metrics.NATIVE_LIBRARY or os.environ.get("CUTBOX_NATIVE") == "1",
                     "the compiled search is not built here (the release preset runs this with CUTBOX_NATIVE=1)")
class CompiledSearchGivesTheSameBits(unittest.TestCase):
    """libcutbox_closest.so against the numpy search: equal distances, bit for bit."""

    def test_loaded_from_the_build_named(self):
        self.assertTrue(metrics.NATIVE_LIBRARY.endswith("libcutbox_closest.so"), metrics.NATIVE_LIBRARY)
        if os.environ.get("CUTBOX_LIB_DIR"):  # that build's, never another one's
            self.assertEqual(os.path.dirname(metrics.NATIVE_LIBRARY), os.path.normpath(os.environ["CUTBOX_LIB_DIR"]))

    def test_points_a_rounding_error_off_the_polyline(self):
        rng = np.random.default_rng(5)
        for name, poly in SearchAgreesWithBruteForce().cases().items():
            index = PolylineIndex(poly)
            for scale in (1e-17, 1e-15, 1e-12):
                q = poly + rng.normal(scale=scale, size=poly.shape)
                d_np, _, _, _ = index.query(q, native=False)
                d_c, _, _, _ = index.query(q, native=True)
                np.testing.assert_array_equal(d_c, d_np, err_msg=f"{name} {scale}")

    def test_distances_equal_numpy_bit_for_bit_in_any_query_order(self):
        rng = np.random.default_rng(11)
        for name, poly in SearchAgreesWithBruteForce().cases().items():
            lo, hi = poly.min(axis=0) - 0.02, poly.max(axis=0) + 0.02
            # a path (the warm start follows it), scattered points, far points, the circle's centre, vertices
            path = np.cumsum(rng.normal(scale=2e-4, size=(2000, 2)), axis=0) + poly[0]
            q = np.vstack([path, rng.uniform(lo, hi, size=(2000, 2)), rng.uniform(lo - 1, hi + 1, size=(100, 2)),
                           np.zeros((1, 2)), poly])
            index = PolylineIndex(poly)
            d_np, c_np, _, _ = index.query(q, native=False)
            d_c, c_c, seg_c, t_c = index.query(q, native=True)
            np.testing.assert_array_equal(d_c, d_np, err_msg=name)
            perm = rng.permutation(len(q))
            d_p, _, _, _ = index.query(q[perm], native=True)
            np.testing.assert_array_equal(d_p, d_c[perm], err_msg=f"{name} permuted")
            # the closest point is on the returned segment, at the returned distance
            a, b = index_vertices(poly, seg_c)
            np.testing.assert_allclose(c_c, a + t_c[:, None] * (b - a), atol=1e-14, err_msg=name)
            np.testing.assert_allclose(np.hypot(*(c_c - q).T), d_c, rtol=1e-12, atol=1e-15, err_msg=name)

    def test_non_finite_rows_and_single_vertex(self):
        d, _, seg, _ = PolylineIndex([[0, 0], [1, 0]]).query([[0.5, 1.0], [math.nan, 0.0], [2.0, 0.0]], native=True)
        np.testing.assert_array_equal(d[[0, 2]], [1.0, 1.0])
        self.assertTrue(math.isnan(d[1]))
        self.assertEqual(seg[1], -1)
        d, _, _, _ = PolylineIndex([[0.5, 0.5]]).query([[0.5, 1.5], [0.5, 0.5]], native=True)
        np.testing.assert_array_equal(d, [1.0, 0.0])

    def test_trial_metrics_equal(self):
        rng = np.random.default_rng(3)
        n = 5000
        s = np.linspace(0, 1, n)
        x = 0.1 * s + 1e-5 * rng.standard_normal(n)
        y = 0.01 * np.sin(6 * s) + 2e-4 * np.sin(300 * s)
        target = np.column_stack([np.linspace(0, 0.1, 400), 0.01 * np.sin(6 * np.linspace(0, 1, 400))])
        args = (s * 10, x, y, rng.uniform(-3, 3, n), rng.normal(size=n), rng.normal(size=n), s > 0.1, target)
        with_c = trial_metrics(*args)
        saved = metrics._NATIVE
        metrics._NATIVE = None
        try:
            with_np = trial_metrics(*args)
        finally:
            metrics._NATIVE = saved
        self.assertEqual(with_c, with_np)


def index_vertices(poly, seg):
    p = np.asarray(poly, float)
    if len(p) == 1:
        p = np.vstack([p, p])
    return p[seg], p[seg + 1]


class LateralForce(unittest.TestCase):
    def test_yaw_pi_over_2(self):
        # l(pi/2) = [-1, 0, 0]: the lateral axis is -x_b
        self.assertAlmostEqual(float(lateral_force(2.0, 5.0, math.pi / 2)), -2.0, places=12)
        self.assertAlmostEqual(float(lateral_force(2.0, 5.0, 0.0)), 5.0, places=12)
        self.assertAlmostEqual(float(lateral_force(1.0, 0.0, math.pi)), 0.0, places=12)

    def test_max_and_mean_of_magnitude_over_contact(self):
        n = 4
        m = run(
            np.linspace(0, 0.01, n), np.zeros(n), [[0, 0], [0.01, 0]],
            yaw=np.full(n, math.pi / 2), fex=np.array([2.0, -4.0, 1.0, 100.0]), fey=np.array([9.0, 9.0, 9.0, 9.0]),
            contact=np.array([True, True, True, False]),
        )
        self.assertAlmostEqual(m["max_lat_N"], 4.0, places=12)
        self.assertAlmostEqual(m["mean_lat_N"], (2 + 4 + 1) / 3, places=12)


class TimeAndEdgeCases(unittest.TestCase):
    def test_time_from_first_contact_to_end(self):
        n = 10
        contact = np.zeros(n, bool)
        contact[3:7] = True
        m = run(np.linspace(0, 0.01, n), np.zeros(n), [[0, 0], [0.01, 0]], contact=contact, t=np.arange(n) * 0.5)
        self.assertAlmostEqual(m["time_s"], (n - 1) * 0.5 - 1.5)

    def test_no_contact_gives_nan(self):
        m = run(np.zeros(5), np.zeros(5), [[0, 0], [1, 0]], contact=np.zeros(5, bool))
        for k in ("time_s", "error_mm", "max_lat_N", "mean_lat_N", "roughness_mm"):
            self.assertTrue(math.isnan(m[k]), k)

    def test_not_available_samples_are_left_out_and_counted(self):
        x = np.linspace(0.0, 0.1, 1001)
        y = np.full_like(x, 0.002)
        y[10] = math.nan
        fey = np.ones_like(x)
        fey[20] = math.nan
        m = run(x, y, [[0.0, 0.0], [0.1, 0.0]], fey=fey)
        self.assertAlmostEqual(m["error_mm"], 2.0, places=9)
        self.assertEqual(m["n_contact_pos_nan"], 1)
        self.assertEqual(m["n_contact_force_nan"], 1)
        self.assertAlmostEqual(m["mean_lat_N"], 1.0)


class Roughness(unittest.TestCase):
    def test_against_filtfilt_on_the_same_samples(self):
        # A path whose samples are exactly one step apart in arc length, so the
        # uniform arc-length resampling returns the samples themselves and the
        # reference is filtfilt applied directly to them.
        rng = np.random.default_rng(3)
        step_m = 1e-4
        n = 1500
        heading = np.cumsum(rng.normal(scale=0.15, size=n - 1)) * 0.3
        x = np.concatenate([[0.0], np.cumsum(step_m * np.cos(heading))])
        y = np.concatenate([[0.0], np.cumsum(step_m * np.sin(heading))])
        for order, cutoff_mm in ((2, 10.0), (3, 4.0)):
            filt = RoughnessFilter(order=order, cutoff_wavelength_mm=cutoff_mm, step_mm=0.1)
            b, a = signal.butter(order, 2 * 0.1 / cutoff_mm)
            padlen = int(round(cutoff_mm / 0.1))
            xf = signal.filtfilt(b, a, x, padtype="odd", padlen=padlen)
            yf = signal.filtfilt(b, a, y, padtype="odd", padlen=padlen)
            expect_mm = brute_distance_np(np.column_stack([x, y]), np.column_stack([xf, yf])).mean() * 1e3
            m = run(x, y, np.column_stack([x, y]), roughness_filter=filt)
            self.assertGreater(expect_mm, 1e-4)
            self.assertAlmostEqual(m["roughness_mm"], expect_mm, delta=1e-9 * max(1.0, expect_mm))
            for word in (f"order {order}", f"cutoff wavelength {cutoff_mm:g} mm", "padtype=odd", f"padlen={padlen}", "filtfilt"):
                self.assertIn(word, m["roughness_filter"])

    def test_straight_line_is_not_rough(self):
        x = np.linspace(0.0, 0.1, 2001)
        m = run(x, 0.5 * x, [[0.0, 0.0], [0.1, 0.05]])
        self.assertLess(m["roughness_mm"], 1e-4)

    def test_wiggle_shorter_than_cutoff_is_measured(self):
        # 1 mm wavelength, 0.2 mm amplitude on a straight cut: the 10 mm filter
        # removes it, so the roughness approaches the mean |sin| distance.
        x = np.linspace(0.0, 0.1, 20001)
        y = 2e-4 * np.sin(2 * np.pi * x / 1e-3)
        m = run(x, y, [[0.0, 0.0], [0.1, 0.0]])
        self.assertAlmostEqual(m["roughness_mm"], 0.2 * 2 / math.pi, delta=0.01)

    def test_bad_filter_settings_are_refused(self):
        with self.assertRaises(ValueError):
            RoughnessFilter(cutoff_wavelength_mm=0.1, step_mm=0.1).validate()


if __name__ == "__main__":
    unittest.main()
