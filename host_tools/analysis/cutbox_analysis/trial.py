"""One trial from its candump log (or the trial's slave_state.bin): shape file, contact rule, metrics.

Used by cutbox-analyze; importable for scripts and tests.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np

from . import METRIC_NAMES, RESULT_COLUMNS
from .canlog import Database, read_candump, read_frames_bin, slave_state_samples
from .metrics import RoughnessFilter, filtered_profile, lateral_force, trial_metrics

__all__ = ["ShapeError", "TrialError", "load_shape_csv", "contact_mask", "analyze_log", "analyze_frames_bin",
           "load_database", "append_result_row", "default_dbc_path"]


class ShapeError(ValueError):
    """The shape file is unreadable or malformed."""


class TrialError(RuntimeError):
    """The log holds no usable trial (no slave state, no contact)."""


def default_dbc_path() -> str:
    """$CUTBOX_DBC, else config/cutbox.dbc of this checkout."""
    env = os.environ.get("CUTBOX_DBC")
    if env:
        return env
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.normpath(os.path.join(here, "..", "..", "..", "config", "cutbox.dbc"))


def load_shape_csv(path: str) -> np.ndarray:
    """Target polyline, M x 2 in metres (F_b).

    Format: CSV with a header naming the units, `x_m,y_m` or `x_mm,y_mm`
    (other columns ignored), one vertex per row in cutting order; lines
    starting with '#' are comments. Raises ShapeError or OSError.
    """
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#"))]
    if not rows:
        raise ShapeError(f"{path}: empty shape file")
    header = [h.strip() for h in rows[0]]
    for xs, ys, scale in (("x_m", "y_m", 1.0), ("x_mm", "y_mm", 1e-3)):
        if xs in header and ys in header:
            ix, iy = header.index(xs), header.index(ys)
            break
    else:
        raise ShapeError(f"{path}: header must name x_m,y_m or x_mm,y_mm (got {','.join(header)})")
    pts = []
    for lineno, r in enumerate(rows[1:], 2):
        try:
            pts.append((float(r[ix]) * scale, float(r[iy]) * scale))
        except (ValueError, IndexError) as e:
            raise ShapeError(f"{path}: row {lineno}: {e}") from e
    p = np.array(pts, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        raise ShapeError(f"{path}: a shape needs at least 2 vertices")
    if not np.all(np.isfinite(p)):
        raise ShapeError(f"{path}: non-finite coordinates")
    return p


def contact_mask(samples: dict, contact_z: float | None = None, contact_force: float | None = None):
    """(mask, description). Default: the blade tip is below the clay surface,
    z < contact_z (0 m: the surface is the plane z_b = 0 of F_b). With
    contact_force: |f_e| = |(fe_x, fe_y, fe_z)| > contact_force N. A sample
    whose inputs are not available (NaN) is not in contact."""
    if contact_force is not None:
        f = np.sqrt(samples["fe_x"] ** 2 + samples["fe_y"] ** 2 + samples["fe_z"] ** 2)
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(f, nan=-1.0) > contact_force, f"|f_e| > {contact_force:g} N"
    z0 = 0.0 if contact_z is None else contact_z
    z = samples["z"]
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(z, nan=math.inf) < z0, f"z < {z0:g} m"


_DB_CACHE: dict = {}


def load_database(dbc_path: str) -> Database:
    """Database(dbc_path), read once per process (per path, size and mtime):
    a study analyses hundreds of trials with one DBC."""
    st = os.stat(dbc_path) if os.path.isfile(dbc_path) else None
    key = (os.path.abspath(dbc_path), st.st_size if st else None, st.st_mtime_ns if st else None)
    db = _DB_CACHE.get(key)
    if db is None:
        db = Database(dbc_path)
        _DB_CACHE.clear()
        _DB_CACHE[key] = db
    return db


def analyze_log(log_path: str, shape_path: str, dbc_path: str | None = None, contact_z: float | None = None,
                contact_force: float | None = None, iface: str | None = None,
                roughness_filter: RoughnessFilter = RoughnessFilter(), with_arrays: bool = False) -> dict:
    """Metrics of the trial in a candump log. Raises OSError (log/shape not
    readable), ShapeError, canlog.DbcError, TrialError."""
    target = load_shape_csv(shape_path)
    dbc_path = dbc_path or default_dbc_path()
    db = load_database(dbc_path)
    log = read_candump(log_path, ids=[db.message("SLAVE_STATE").can_id])
    return _analyze(log, db, target, shape_path, dbc_path, contact_z, contact_force, iface, roughness_filter,
                    with_arrays)


def analyze_frames_bin(bin_path: str, shape_path: str, dbc_path: str | None = None, contact_z: float | None = None,
                       contact_force: float | None = None, iface: str | None = None,
                       roughness_filter: RoughnessFilter = RoughnessFilter(), with_arrays: bool = False) -> dict:
    """analyze_log's metrics from the slave_state.bin cutbox-trial wrote next to
    its trial.log (the log's SLAVE_STATE frames, canlog.read_frames_bin):
    the same frames through the same decoder, so the same result, without
    parsing the log's text. Raises what analyze_log raises, and
    canlog.FrameFileError."""
    target = load_shape_csv(shape_path)
    dbc_path = dbc_path or default_dbc_path()
    db = load_database(dbc_path)
    log = read_frames_bin(bin_path, db.message("SLAVE_STATE").can_id)
    return _analyze(log, db, target, shape_path, dbc_path, contact_z, contact_force, iface, roughness_filter,
                    with_arrays)


def _analyze(log, db, target, shape_path, dbc_path, contact_z, contact_force, iface, roughness_filter, with_arrays):
    log_path = log.path
    slave_id = db.message("SLAVE_STATE").can_id
    s = slave_state_samples(log, db, iface=iface)
    if len(s["t_s"]) == 0:
        raise TrialError(
            f"{log_path}: no valid SLAVE_STATE frames (id 0x{slave_id:X}; {log.stats.frames} frames, "
            f"{log.stats.malformed} malformed lines; decoder: {s['decode']})"
        )
    mask, rule = contact_mask(s, contact_z, contact_force)
    if not mask.any():
        raise TrialError(f"{log_path}: no in-contact sample ({rule}) among {len(mask)} SLAVE_STATE samples")
    m = trial_metrics(s["t_s"], s["x"], s["y"], s["yaw"], s["fe_x"], s["fe_y"], mask, target, roughness_filter)
    out = {k: m[k] for k in METRIC_NAMES}
    out["roughness_filter"] = m["roughness_filter"]
    out["info"] = {
        "log": log_path,
        "shape": shape_path,
        "dbc": dbc_path,
        "iface": s["iface"],
        "ifaces_seen": s["ifaces_seen"],
        "contact_rule": rule,
        "n_samples": m["n_samples"],
        "n_contact": m["n_contact"],
        "n_contact_pos_nan": m["n_contact_pos_nan"],
        "n_contact_force_nan": m["n_contact_force_nan"],
        "path_length_mm": m["path_length_mm"],
        "t0_us": s["t0_us"],
        "t_span_s": float(s["t_s"][-1]),
        "log_stats": log.stats.as_dict(),
        "decode": s["decode"],
    }
    if with_arrays:
        out["arrays"] = {"samples": s, "in_contact": mask, "target": target}
    return out


def trial_plots(result: dict, out_dir: str, roughness_filter: RoughnessFilter = RoughnessFilter()) -> dict:
    """Writes trial_path.png and lateral_force.png for an analyze_log(..., with_arrays=True) result."""
    from .report import plot_lateral_force, plot_trial_path

    os.makedirs(out_dir, exist_ok=True)
    a = result["arrays"]
    s, c = a["samples"], a["in_contact"]
    ok = c & np.isfinite(s["x"]) & np.isfinite(s["y"])
    xf, yf, _ = filtered_profile(s["x"][ok], s["y"][ok], roughness_filter)
    filt = None if xf is None else np.column_stack([xf, yf])
    p1 = plot_trial_path(a["target"], s["x"], s["y"], c, os.path.join(out_dir, "trial_path.png"), filt,
                         f"error {result['error_mm']:.3g} mm, roughness {result['roughness_mm']:.3g} mm")
    f_lat = lateral_force(s["fe_x"], s["fe_y"], s["yaw"])
    p2 = plot_lateral_force(s["t_s"], f_lat, c, os.path.join(out_dir, "lateral_force.png"),
                            f"max {result['max_lat_N']:.3g} N, mean {result['mean_lat_N']:.3g} N")
    return {"trial_path_png": p1, "lateral_force_png": p2}


def append_result_row(path: str, subject: str, mode: str, shape: str, result: dict) -> None:
    """Appends one row to results.csv (writes the header when the file is new or empty)."""
    new = not os.path.exists(path) or os.path.getsize(path) == 0
    with open(path, "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(RESULT_COLUMNS)
        w.writerow([subject, mode, shape] + [
            "" if not math.isfinite(result[k]) else f"{result[k]:.9g}" for k in METRIC_NAMES
        ])
