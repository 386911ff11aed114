"""The paper's objective metrics of one cutting trial (Rahal et al. 2019, Sec. III-D).

Inputs are per-sample arrays of the slave state in the base frame F_b
(CONTROL_SPEC.md section 1): time t (s), position x, y (m), yaw a (rad, the
counter-clockwise angle about +z_b from x_b to the cutting direction), the force
of the environment ON the blade f_e = (fe_x, fe_y) (N), and a boolean in_contact.
The target shape is a polyline of M vertices (M x 2, metres, F_b).

Metrics (names are the results.csv columns):

- time_s:       t[last sample] - t[first in-contact sample]. The trial runner
                decides where the trial ends; the samples given are the trial.
- error_mm:     mean over the in-contact samples of the planar distance to the
                closest point of the target polyline, on its segments (not only
                its vertices).
- max_lat_N:    max over the in-contact samples of |f_e . l(a)|, with
                l(a) = [-sin a, cos a, 0] the lateral axis of the blade (x_s of
                the paper).
- mean_lat_N:   mean of the same |f_e . l(a)|.
- roughness_mm: mean over the in-contact samples of the distance to the closest
                point of the same cut profile low-pass filtered (Butterworth,
                zero phase: scipy.signal.butter + filtfilt) as a function of arc
                length; RoughnessFilter states the settings.

Closest points use PolylineIndex: exact point-to-segment distances on the
candidates a k-d tree of polyline vertices returns, with a stopping rule that
proves no other segment can be closer (see PolylineIndex). Where the build
has made it, the same search runs compiled (libcutbox_closest.so, from
host_tools/analysis/native/closest_pieces.cc, loaded with ctypes): same
pieces, same expressions, same bits, two to three times faster on a one-hour
log, and it leaves the second core to a parallel study (NATIVE_LIBRARY names
the file loaded, None when the numpy search is used).
"""

from __future__ import annotations

import ctypes
import math
import os
from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.spatial import cKDTree

__all__ = [
    "PolylineIndex",
    "RoughnessFilter",
    "closest_on_polyline",
    "closest_on_polyline_bruteforce",
    "lateral_force",
    "filtered_profile",
    "trial_metrics",
]


_NATIVE_ABI = 1


_HERE = os.path.dirname(os.path.realpath(__file__))
_NATIVE_SOURCE = os.path.join(_HERE, "..", "native", "closest_pieces.cc")


def _native_dir():
    """Where libcutbox_closest.so is looked for: $CUTBOX_LIB_DIR, else the lib/
    beside $CUTBOX_BIN_DIR (the build whose tools run), else, with neither set,
    this checkout's build/release/lib. Never another build's in place of the
    one named."""
    if os.environ.get("CUTBOX_LIB_DIR"):
        return os.environ["CUTBOX_LIB_DIR"]
    if os.environ.get("CUTBOX_BIN_DIR"):
        return os.path.join(os.environ["CUTBOX_BIN_DIR"], "..", "lib")
    return os.path.join(_HERE, "..", "..", "..", "build", "release", "lib")


def _source_sha256():
    import hashlib

    try:
        with open(_NATIVE_SOURCE, "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()
    except OSError:
        return None


def _load_native():
    """The compiled search, or None. CUTBOX_NATIVE=0 forces the numpy search;
    CUTBOX_NATIVE=1 makes a missing or unloadable library an error."""
    mode = os.environ.get("CUTBOX_NATIVE", "")
    if mode == "0":
        return None, None
    path = os.path.normpath(os.path.join(_native_dir(), "libcutbox_closest.so"))
    why = None
    lib = None
    if not os.path.isfile(path):
        why = "not found"
    else:
        try:
            lib = ctypes.CDLL(path)
            lib.cutbox_closest_source_sha256.restype = ctypes.c_char_p
            abi, built_from = lib.cutbox_closest_abi(), lib.cutbox_closest_source_sha256().decode()
        except (OSError, AttributeError) as e:
            why = str(e)
        else:
            want = _source_sha256()
            if abi != _NATIVE_ABI:
                why = f"interface {abi}, expected {_NATIVE_ABI}"
            elif want is not None and built_from != want:  # stale
                why = "built from another closest_pieces.cc (rebuild: cmake --build BUILD --target cutbox_closest)"
    if why is None:
        dp = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        ip = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
        i64 = ctypes.c_int64
        lib.cutbox_closest_query.argtypes = [i64, dp, dp, dp, dp, dp, i64, dp, dp, dp, ip, dp]
        lib.cutbox_closest_query.restype = ctypes.c_int
        return lib, path
    if mode == "1":
        raise RuntimeError(f"CUTBOX_NATIVE=1 but the compiled closest-point search is not loadable: {path}: {why} "
                           "(build it: cmake --build build/release --target cutbox_closest, or set CUTBOX_LIB_DIR)")
    return None, None


_NATIVE, NATIVE_LIBRARY = _load_native()


def _as_points(a, name: str) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must be an (N, 2) array, got shape {p.shape}")
    return p


def _segment_closest(q: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Closest points of segments [a, b] to q (broadcasting over leading axes).

    Returns (distance, closest point, parameter t in [0, 1] along a -> b). A
    zero-length segment is the point a (t = 0).
    """
    ab = b - a
    den = np.einsum("...i,...i->...", ab, ab)
    num = np.einsum("...i,...i->...", q - a, ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(den > 0.0, num / np.where(den > 0.0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    c = a + t[..., None] * ab
    d = np.hypot(q[..., 0] - c[..., 0], q[..., 1] - c[..., 1])
    return d, c, t


class PolylineIndex:
    """Exact closest point on a polyline, O(log M) per query point.

    Build: the segments are cut into pieces no longer than `piece_m` (exact
    sub-segments, nothing is approximated); the pieces form one chain with
    vertices V_0 .. V_P (piece j is [V_j, V_j+1]); a k-d tree holds V. Let l be
    the longest piece.

    Bound. For a query q and a piece j at distance delta with closest point c:
    if c is interior, q - c is perpendicular to the piece, and the nearer
    endpoint V is within l/2 of c along the piece, so |q - V|^2 = delta^2 +
    |c - V|^2 <= delta^2 + l^2/4; if c is an endpoint, |q - V| = delta. Either
    way

        delta^2 >= min(|q - V_j|, |q - V_j+1|)^2 - l^2/4.

    Query. Ask the tree for the k nearest vertices (distances r_1 <= ... <=
    r_k), take every piece touching one of them as a candidate and compute the
    exact point-to-segment distances; let d be the smallest. A piece with
    neither endpoint among the k has both endpoints at >= r_k, so its distance
    is >= sqrt(r_k^2 - l^2/4). If r_k^2 - l^2/4 >= d^2, no piece outside the
    candidates can be closer and d is exact. Otherwise k is doubled for that
    query point only, until the condition holds or k covers every vertex
    (exhaustive). N queries cost O(N log M) for the k-d tree and O(N k) exact
    distances, with k = 8 for nearly every point.

    Why not the midpoint bound. With segment midpoints in the tree and h the
    largest half-length, dist(q, segment) >= |q - midpoint| - h also proves a
    candidate set complete (query all midpoints within d_upper + h). That
    slack is linear in h; the one above is quadratic (Pythagoras), so the
    candidate set is the few vertices within sqrt(d^2 + l^2/4) of q instead of
    every midpoint within d + h, about 2 sqrt(2 d h) / (2 h) of them: for a
    cut 1 mm off a target sampled every 0.02 mm that is ~1-2 vertices instead
    of ~20 midpoints (and hundreds near centres of curvature). Measured on
    3.6 M samples 1 mm around a 10 k-vertex sinusoid: 90 s with midpoints,
    about 5 s with vertices (docs/analysis.md).

    Subdividing keeps l small when segment lengths vary (one long straight
    segment next to many short ones). Default piece length: the median segment
    length, raised if needed so that there are at most 5 M pieces.
    """

    def __init__(self, vertices, piece_m: float | None = None):
        p = _as_points(vertices, "polyline")
        if len(p) == 0:
            raise ValueError("polyline has no vertices")
        if not np.all(np.isfinite(p)):
            raise ValueError("polyline has non-finite vertices")
        if len(p) == 1:
            p = np.vstack([p, p])
        a, b = p[:-1], p[1:]
        length = np.hypot(*(b - a).T)
        total = float(length.sum())
        positive = length[length > 0.0]
        if piece_m is None:
            piece_m = float(np.median(positive)) if positive.size else 1.0
            piece_m = max(piece_m, total / (4.0 * len(length)) if total > 0 else piece_m)
        if not piece_m > 0.0:
            raise ValueError("piece_m must be > 0")
        n_pieces = np.maximum(1, np.ceil(length / piece_m)).astype(np.int64)
        seg = np.repeat(np.arange(len(length)), n_pieces)
        first = np.repeat(np.cumsum(n_pieces) - n_pieces, n_pieces)
        k_in_seg = np.arange(len(seg)) - first
        t0 = k_in_seg / n_pieces[seg]
        t1 = (k_in_seg + 1) / n_pieces[seg]
        ab = b - a
        pa = a[seg] + t0[:, None] * ab[seg]
        pb = a[seg] + t1[:, None] * ab[seg]
        # The pieces are consecutive: piece j runs from vertex j to vertex j+1.
        # Using pa[j+1] (not pb[j]) as the shared vertex would differ by
        # rounding only; pb is kept per piece so each piece is exact.
        self._seg = seg
        self._t0 = t0
        self._t1 = t1
        self._pa = pa
        self._pb = pb
        verts = np.vstack([pa, pb[-1:]])
        self.max_piece_m = float(np.max(np.hypot(*(pb - pa).T)))
        self.n_segments = len(length)
        self.n_pieces = len(seg)
        self._tree = cKDTree(verts)
        self._ax, self._ay = pa[:, 0].copy(), pa[:, 1].copy()
        self._ux, self._uy = pb[:, 0] - pa[:, 0], pb[:, 1] - pa[:, 1]
        len2 = self._ux**2 + self._uy**2
        # Zero-length pieces: t = 0 (the point itself).
        self._inv_len2 = np.where(len2 > 0.0, 1.0 / np.where(len2 > 0.0, len2, 1.0), 0.0)
        self.last_query_max_k = 0

    def _query_native(self, q, rows, dist, closest, seg_out, t_out):
        qx = np.ascontiguousarray(q[rows, 0])
        qy = np.ascontiguousarray(q[rows, 1])
        n = len(rows)
        d2 = np.empty(n)
        piece = np.empty(n, dtype=np.int64)
        tb = np.empty(n)
        rc = _NATIVE.cutbox_closest_query(self.n_pieces, self._ax, self._ay, self._ux, self._uy, self._inv_len2,
                                          n, qx, qy, d2, piece, tb)
        if rc != 0:
            raise MemoryError(f"compiled closest-point search failed ({self.n_pieces} pieces, {n} points)")
        self._store(rows, piece, tb, d2, dist, closest, seg_out, t_out)

    def _store(self, rows, piece, tb, d2, dist, closest, seg_out, t_out):
        """Writes the answers of query rows `rows`: piece, parameter tb along it, squared distance."""
        dist[rows] = np.sqrt(d2)
        closest[rows, 0] = self._ax[piece] + tb * self._ux[piece]
        closest[rows, 1] = self._ay[piece] + tb * self._uy[piece]
        seg_out[rows] = self._seg[piece]
        t_out[rows] = self._t0[piece] + tb * (self._t1[piece] - self._t0[piece])

    def query(self, points, k0: int = 4, chunk: int = 262144, native: bool | None = None):
        """Closest points of the polyline to `points` (N x 2).

        Returns (dist (N,), closest (N, 2), segment index (N,), t (N,)) where t
        in [0, 1] is the position of the closest point along its original
        segment. Rows of `points` that are not finite get NaN and index -1.
        k0 is the first number of nearest vertices asked for (doubled per
        point until the bound holds); it changes the speed, never the result.
        native: use the compiled search (None: when it is loaded; True:
        required; False: the numpy search). Either gives the same distances
        bit for bit; on an exact tie between two pieces the closest point may
        be the other one.
        """
        q_all = _as_points(points, "points")
        n = len(q_all)
        dist = np.full(n, np.nan)
        closest = np.full((n, 2), np.nan)
        seg_out = np.full(n, -1, dtype=np.int64)
        t_out = np.full(n, np.nan)
        finite = np.flatnonzero(np.all(np.isfinite(q_all), axis=1))
        if native is None:
            native = _NATIVE is not None
        if native:
            if _NATIVE is None:
                raise RuntimeError("the compiled closest-point search is not loaded (metrics.NATIVE_LIBRARY is None)")
            self.last_query_max_k = 0
            if finite.size:
                self._query_native(q_all, finite, dist, closest, seg_out, t_out)
            return dist, closest, seg_out, t_out
        n_vert = self.n_pieces + 1
        quarter_l2 = 0.25 * self.max_piece_m**2
        ax, ay, ux, uy, inv2 = self._ax, self._ay, self._ux, self._uy, self._inv_len2
        max_k_used = 0
        for lo in range(0, len(finite), chunk):
            rows = finite[lo : lo + chunk]
            q_chunk = q_all[rows]
            pending = np.arange(len(rows))
            k = min(k0, n_vert)
            while pending.size:
                q = q_chunk[pending]
                rk, iv = self._tree.query(q, k=k, workers=-1)
                if k == 1:
                    rk, iv = rk[:, None], iv[:, None]
                # Pieces touching each vertex i: i - 1 and i (clipped).
                cand = np.concatenate([np.maximum(iv - 1, 0), np.minimum(iv, self.n_pieces - 1)], axis=1)
                qx = q[:, 0:1]
                qy = q[:, 1:2]
                cax, cay, cux, cuy = ax[cand], ay[cand], ux[cand], uy[cand]
                t = ((qx - cax) * cux + (qy - cay) * cuy) * inv2[cand]
                np.clip(t, 0.0, 1.0, out=t)
                ex = cax + t * cux - qx
                ey = cay + t * cuy - qy
                d2 = ex * ex + ey * ey
                best = np.argmin(d2, axis=1)
                r = np.arange(len(q))
                d2_best = d2[r, best]
                # Stopping rule (class doc); the margin absorbs rounding.
                scale2 = np.maximum(qx[:, 0] ** 2 + qy[:, 0] ** 2, 1.0)
                done = (k >= n_vert) | (rk[:, -1] ** 2 - quarter_l2 >= d2_best * (1.0 + 1e-9) + 1e-24 * scale2)
                piece = cand[r, best][done]
                tb = t[r, best][done]
                out = rows[pending[done]]
                self._store(out, piece, tb, d2_best[done], dist, closest, seg_out, t_out)
                max_k_used = max(max_k_used, k)
                pending = pending[~done]
                k = min(2 * k, n_vert)
        self.last_query_max_k = max_k_used
        return dist, closest, seg_out, t_out


def closest_on_polyline(points, polyline):
    """Distances (N,) and closest points (N, 2) of `points` to `polyline`."""
    dist, closest, _, _ = PolylineIndex(polyline).query(points)
    return dist, closest


def closest_on_polyline_bruteforce(points, polyline):
    """Reference O(N M) closest points (for tests and the benchmark)."""
    q = _as_points(points, "points")
    p = _as_points(polyline, "polyline")
    if len(p) == 1:
        p = np.vstack([p, p])
    a, b = p[:-1], p[1:]
    dist = np.empty(len(q))
    closest = np.empty((len(q), 2))
    for lo in range(0, len(q), 2048):
        qq = q[lo : lo + 2048, None, :]
        d, c, _ = _segment_closest(qq, a[None], b[None])
        j = np.argmin(d, axis=1)
        r = np.arange(len(j))
        dist[lo : lo + 2048] = d[r, j]
        closest[lo : lo + 2048] = c[r, j]
    return dist, closest


def lateral_force(fe_x, fe_y, yaw):
    """f_e . l(a) with l(a) = [-sin a, cos a, 0] (CONTROL_SPEC.md 1), N."""
    yaw = np.asarray(yaw, dtype=float)
    return -np.asarray(fe_x, dtype=float) * np.sin(yaw) + np.asarray(fe_y, dtype=float) * np.cos(yaw)


@dataclass(frozen=True)
class RoughnessFilter:
    """Settings of the smoothing behind the roughness metric.

    The cut profile is parametrised by arc length, not by sample index: the
    profile is a curve in the clay, and a filter in sample index would be a
    filter in time whose spatial cutoff changes with the operator's speed (a
    pause would put thousands of samples on one spot, a fast stroke a few). So
    the in-contact path is resampled uniformly in arc length (linear
    interpolation, step close to `step_mm`, exactly L / round(L / step_mm)),
    x(s) and y(s) are filtered with a Butterworth low-pass of `order` applied
    forwards and backwards (scipy.signal.filtfilt: zero phase, effective order
    2 x order, gain 1/2 (-6 dB) at the cutoff), and the cutoff is a spatial
    wavelength: normalised Wn = 2 step / cutoff_wavelength.

    Defaults: order 2, cutoff wavelength 10 mm, step 0.1 mm. A 10 mm cutoff
    keeps the intended shape (the paper's straight, bent and sinusoidal cuts
    on a 25 x 17 cm piece bend over several centimetres; a 60 mm wavelength
    keeps 99.9 % of its amplitude) and removes the tremor and stick-slip
    wiggles the metric is meant to measure. Padding: odd extension
    (padtype='odd', continues the end point and slope, so the ends are not
    pulled) of one cutoff wavelength (padlen = round(cutoff / step) samples,
    at most n - 1), longer than scipy's default of 3 (max(len(a), len(b)))
    samples, which is a fraction of the filter's impulse response.
    """

    order: int = 2
    cutoff_wavelength_mm: float = 10.0
    step_mm: float = 0.1
    padtype: str = "odd"
    padlen: int | None = None  # None: round(cutoff_wavelength_mm / step_mm), capped at n - 1

    def validate(self) -> None:
        if self.order < 1:
            raise ValueError("filter order must be >= 1")
        if not (self.step_mm > 0 and self.cutoff_wavelength_mm > 2.0 * self.step_mm):
            raise ValueError("need step_mm > 0 and cutoff_wavelength_mm > 2 * step_mm (below Nyquist)")
        if self.padtype not in ("odd", "even", "constant", "none"):
            raise ValueError("padtype must be odd, even, constant or none")

    def padlen_for(self, n: int) -> int:
        if self.padtype == "none":
            return 0
        want = self.padlen if self.padlen is not None else int(round(self.cutoff_wavelength_mm / self.step_mm))
        return max(0, min(want, n - 1))

    def describe(self, step_used_mm: float | None = None, padlen_used: int | None = None) -> str:
        step = self.step_mm if step_used_mm is None else step_used_mm
        wn = 2.0 * step / self.cutoff_wavelength_mm
        pad = (
            f"padlen={padlen_used}"
            if padlen_used is not None
            else ("padlen=round(cutoff/step) capped at n-1" if self.padlen is None else f"padlen={self.padlen}")
        )
        return (
            f"Butterworth low-pass order {self.order}, zero-phase scipy.signal.filtfilt on x(s), y(s) "
            f"resampled uniformly in arc length s (step {step:.6g} mm), cutoff wavelength "
            f"{self.cutoff_wavelength_mm:g} mm (Wn={wn:.6g}), padtype={self.padtype}, {pad}"
        )


def filtered_profile(x_m, y_m, filt: RoughnessFilter = RoughnessFilter()):
    """The smoothed profile of the path (x, y) in metres (RoughnessFilter).

    Returns (xf, yf, info) with xf, yf the filtered resampled path in metres
    and info a dict (step_mm, padlen, n, description). Returns (None, None,
    info) when the path is too short to filter (fewer than 4 resampled points).
    """
    filt.validate()
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    step = np.hypot(np.diff(x), np.diff(y))
    keep = np.concatenate([[True], step > 0.0])
    x, y = x[keep], y[keep]
    s = np.concatenate([[0.0], np.cumsum(step[step > 0.0])])
    length_mm = s[-1] * 1e3 if len(s) else 0.0
    n_steps = int(round(length_mm / filt.step_mm))
    info = {"length_mm": length_mm, "n": n_steps + 1, "step_mm": math.nan, "padlen": 0}
    if n_steps < 3:
        info["description"] = filt.describe() + f"; path too short to filter ({length_mm:.3g} mm)"
        return None, None, info
    step_used_mm = length_mm / n_steps
    grid = np.linspace(0.0, s[-1], n_steps + 1)
    xs = np.interp(grid, s, x)
    ys = np.interp(grid, s, y)
    wn = 2.0 * step_used_mm / filt.cutoff_wavelength_mm
    b, a = signal.butter(filt.order, wn, btype="low", output="ba")
    padlen = filt.padlen_for(len(grid))
    padtype = None if filt.padtype == "none" else filt.padtype
    xf = signal.filtfilt(b, a, xs, padtype=padtype, padlen=padlen)
    yf = signal.filtfilt(b, a, ys, padtype=padtype, padlen=padlen)
    info.update(step_mm=step_used_mm, padlen=padlen, description=filt.describe(step_used_mm, padlen))
    return xf, yf, info


def trial_metrics(t, x, y, yaw, fe_x, fe_y, in_contact, target, roughness_filter: RoughnessFilter = RoughnessFilter()):
    """The five metrics of one trial (module doc), plus diagnostics.

    Arrays are per sample and of equal length; positions in metres, forces in
    newtons, time in seconds, sorted by time. `target` is the M x 2 polyline in
    metres. Samples whose position (or force, or yaw) is not finite (NaN is how
    the decoder reports "not available") are left out of the metrics that need
    it, and counted.

    Returns a dict: time_s, error_mm, max_lat_N, mean_lat_N, roughness_mm
    (NaN when undefined, e.g. no in-contact sample), roughness_filter (text),
    and n_samples, n_contact, n_contact_pos_nan, n_contact_force_nan,
    path_length_mm.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    yaw = np.asarray(yaw, dtype=float)
    fe_x = np.asarray(fe_x, dtype=float)
    fe_y = np.asarray(fe_y, dtype=float)
    contact = np.asarray(in_contact, dtype=bool)
    n = len(t)
    for name, arr in (("x", x), ("y", y), ("yaw", yaw), ("fe_x", fe_x), ("fe_y", fe_y), ("in_contact", contact)):
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    target = _as_points(target, "target")
    roughness_filter.validate()

    out = {
        "time_s": math.nan,
        "error_mm": math.nan,
        "max_lat_N": math.nan,
        "mean_lat_N": math.nan,
        "roughness_mm": math.nan,
        "roughness_filter": roughness_filter.describe(),
        "n_samples": int(n),
        "n_contact": int(contact.sum()),
        "n_contact_pos_nan": 0,
        "n_contact_force_nan": 0,
        "path_length_mm": 0.0,
    }
    idx = np.flatnonzero(contact)
    if idx.size == 0:
        return out
    out["time_s"] = float(t[-1] - t[idx[0]])

    pos_ok = np.isfinite(x[idx]) & np.isfinite(y[idx])
    out["n_contact_pos_nan"] = int((~pos_ok).sum())
    cx, cy = x[idx][pos_ok], y[idx][pos_ok]
    if cx.size:
        pts = np.column_stack([cx, cy])
        d, _, _, _ = PolylineIndex(target).query(pts)
        out["error_mm"] = float(d.mean() * 1e3)
        out["path_length_mm"] = float(np.hypot(np.diff(cx), np.diff(cy)).sum() * 1e3)
        xf, yf, info = filtered_profile(cx, cy, roughness_filter)
        out["roughness_filter"] = info["description"]
        if xf is not None:
            dr, _, _, _ = PolylineIndex(np.column_stack([xf, yf])).query(pts)
            out["roughness_mm"] = float(dr.mean() * 1e3)

    f_lat = lateral_force(fe_x[idx], fe_y[idx], yaw[idx])
    f_ok = np.isfinite(f_lat)
    out["n_contact_force_nan"] = int((~f_ok).sum())
    if f_ok.any():
        mag = np.abs(f_lat[f_ok])
        out["max_lat_N"] = float(mag.max())
        out["mean_lat_N"] = float(mag.mean())
    return out
