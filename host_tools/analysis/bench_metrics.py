#!/usr/bin/python3
"""Benchmark of the trial metrics on a one-hour log (docs/analysis.md).

    host_tools/analysis/bench_metrics.py [--samples 3600000] [--vertices 10000]
                                         [--check 2000] [--log-seconds 0]

Builds a sinusoidal target of --vertices points over 200 mm and a synthetic
cut path of --samples samples (1 kHz: 3.6 M samples is one hour) that runs
back and forth along it with a slow lateral wander (up to ~2 mm) and a fine
jitter, then times

  1. the closest-point search alone (error_mm): PolylineIndex build + query,
  2. trial_metrics (error, both lateral forces, roughness: resampling,
     filtfilt and a second closest-point search against the filtered path),

and compares --check random samples with the O(N M) brute force (the maximum
difference must be rounding only). --log-seconds S also writes an S-second
SLAVE_STATE candump log (1 kHz) with the test DBC and times reading and
decoding it. Prints the command, the sizes and the times; exit 1 if the check
fails.
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.realpath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "support"))

from cutbox_analysis.metrics import NATIVE_LIBRARY, PolylineIndex, closest_on_polyline_bruteforce, trial_metrics  # noqa: E402


def make_case(n, m, seed=1):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, m)
    target = np.column_stack([0.2 * s - 0.1, 0.03 * np.sin(2 * np.pi * 2.5 * s)])
    # back and forth along the shape, 12 passes in the hour
    u = np.abs(((np.arange(n) / n * 12.0) % 2.0) - 1.0)
    base = np.column_stack([0.2 * u - 0.1, 0.03 * np.sin(2 * np.pi * 2.5 * u)])
    wander = 1e-3 * np.column_stack([np.sin(np.arange(n) / 7000.0), np.cos(np.arange(n) / 9100.0)])
    jitter = 2e-6 * rng.standard_normal((n, 2))  # 2 um position noise per sample
    cut = base + wander + jitter
    yaw = rng.uniform(-np.pi, np.pi, n)
    fe = rng.normal(0.0, 1.5, (n, 2))
    return target, cut, yaw, fe


def bench_log(seconds, dbc):
    sys.path.insert(0, os.path.join(HERE, "..", "..", "tests", "analysis"))
    import _support as S
    from cutbox_analysis.canlog import Database, read_candump, slave_state_samples

    fr = S.load_canmatrix_frame(dbc, "SLAVE_STATE")
    n = int(seconds * 1000)
    # Encode a few hundred distinct frames and repeat them with advancing
    # counters re-encoded only where needed: the parse/decode cost does not
    # depend on the values.
    lines = []
    for i in range(n):
        d = S.encode_frame(fr, {"Px": 0.01 * np.sin(i * 1e-3), "Py": 0.002, "Pz": -0.001, "Yaw": 0.3, "Fex": 1.0}, i, 0xCB03)
        lines.append(S.candump_line(1_700_000_000_000_000 + 1000 * i, "vcan1", 0x111, d))
    with tempfile.NamedTemporaryFile("w", suffix=".log", delete=False) as f:
        f.write("\n".join(lines) + "\n")
        path = f.name
    try:
        t0 = time.perf_counter()
        log = read_candump(path, ids=[0x111])
        t1 = time.perf_counter()
        s = slave_state_samples(log, Database(dbc))
        t2 = time.perf_counter()
    finally:
        os.unlink(path)
    size = len("\n".join(lines)) / 1e6
    print(f"candump log: {n} SLAVE_STATE lines ({size:.1f} MB): read {t1 - t0:.2f} s "
          f"({(t1 - t0) / n * 1e6:.2f} us/line), decode+E2E {t2 - t1:.2f} s; {len(s['t_s'])} samples")


def main():
    import cutbox_version

    p = argparse.ArgumentParser(allow_abbrev=False, prog="bench_metrics.py", description=__doc__.split("\n\n")[0])
    cutbox_version.add_version_argument(p)
    p.add_argument("--samples", type=int, default=3_600_000)
    p.add_argument("--vertices", type=int, default=10_000)
    p.add_argument("--check", type=int, default=2000)
    p.add_argument("--log-seconds", type=float, default=0.0)
    p.add_argument("--dbc", default=os.path.join(HERE, "..", "..", "tests", "analysis", "data", "cutbox_test.dbc"))
    a = p.parse_args()
    print("command: " + " ".join([os.path.relpath(sys.argv[0])] + sys.argv[1:]))
    target, cut, yaw, fe = make_case(a.samples, a.vertices)
    n = a.samples
    print(f"samples N = {n} (1 kHz: {n / 3.6e6:.2f} h), target vertices M = {a.vertices}, CPUs {os.cpu_count()}")
    print(f"closest-point search: {NATIVE_LIBRARY or 'numpy k-d tree (the compiled one is not loaded; CUTBOX_NATIVE=0 or not built)'}")

    t0 = time.perf_counter()
    c0 = time.process_time()
    idx = PolylineIndex(target)
    d, _, _, _ = idx.query(cut)
    t1 = time.perf_counter()
    c1 = time.process_time()
    print(f"closest-point search (error_mm): {t1 - t0:.2f} s wall, {c1 - c0:.2f} s CPU; "
          f"{idx.n_pieces} pieces, max k used {idx.last_query_max_k if NATIVE_LIBRARY is None else 'n/a (compiled)'}; "
          f"mean distance {d.mean() * 1e3:.4f} mm")

    t = np.arange(n) * 1e-3
    contact = np.ones(n, dtype=bool)
    t2 = time.perf_counter()
    c2 = time.process_time()
    m = trial_metrics(t, cut[:, 0], cut[:, 1], yaw, fe[:, 0], fe[:, 1], contact, target)
    t3 = time.perf_counter()
    c3 = time.process_time()
    print(f"trial_metrics (all five metrics): {t3 - t2:.2f} s wall, {c3 - c2:.2f} s CPU; "
          + ", ".join(f"{k} {m[k]:.4g}" for k in ("time_s", "error_mm", "max_lat_N", "mean_lat_N", "roughness_mm"))
          + f"; path {m['path_length_mm'] / 1e3:.1f} m, filtered profile ~{m['path_length_mm'] / 0.1:.0f} vertices")

    status = 0
    if a.check:
        rng = np.random.default_rng(7)
        sel = rng.choice(n, size=min(a.check, n), replace=False)
        db, _ = closest_on_polyline_bruteforce(cut[sel], target)
        err = float(np.max(np.abs(db - d[sel])))
        ok = err <= 1e-15
        print(f"brute-force check on {len(sel)} samples: max |difference| {err:.3g} m ({'ok' if ok else 'FAIL'})")
        status = 0 if ok else 1
    if a.log_seconds > 0:
        bench_log(a.log_seconds, a.dbc)
    return status


if __name__ == "__main__":
    sys.exit(main())
