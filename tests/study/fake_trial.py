#!/usr/bin/python3
"""A stand-in for cutbox-trial with the same CLI contract, for the study tests.

It does not simulate anything: the metrics are a known function of the mode,
the shape, the subject, the seed and two model constants, so the tests know
the ranking the study must find. It writes what cutbox-trial writes:
trial.log (candump -L, SLAVE_STATE frames packed here with struct and a
table CRC from the DBC layout, not with the code under test), trial.csv,
shape.csv (x_m,y_m), slave_state.bin (the log's frames, binary; not with
--set fake.nobin=1; cut inside its last record with fake.cutbin=K/M/S;
trial.log not with fake.nolog=1),
trial.json (always) and metrics.json (unless --no-metrics); truth.json
(always) holds the metrics it meant, for the tests.

Error (mm) = offset of the cut beside the target:
    T 2.0, U 1.5, C 1.0 * (200 / clay.k_lat)^1.5, times op.gain, times the
    subject factor (1 + 0.1 * subject noise) (+ small per-trial noise).
So clay.k_lat at -50 % puts C last (U < T < C), at +50 % keeps C < U < T.
Lateral force (N): T 3, U 2, C 1 (+ noise). Time: by shape only.
Failure injection: --set fake.fail=K/M/S (subject index/mode/shape) exits 4
with outcome "fault"; --set fake.timeout=K/M/S exits 3 with "timeout"
(metrics.json written unless --no-metrics, as cutbox-trial does); fake.crash=K/M/S exits 5
without writing anything.
"""

import argparse
import json
import math
import os
import struct
import sys

import numpy as np

# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py);
# a copy outside the repository (cutbox-study runs a snapshot of the trial
# binary) cannot find it and says "unknown", as cutbox_version does without git.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))),
                                "host_tools", "support"))
try:
    import cutbox_version  # noqa: E402
except ImportError:
    cutbox_version = None

DEFAULT_MODELS = [("clay.k_lat", 200.0, "N/m", 1), ("op.gain", 1.0, "1", 1), ("master.mass", 1.2, "kg", 0)]
SHAPES = {
    "L": [(0.0, 0.0), (0.15, 0.0)],
    "B": [(0.0, 0.0), (0.08, 0.0), (0.14, 0.05)],
    "S": [(0.0, 0.01 * math.sin(2 * math.pi * i / 40.0 * 2)) for i in range(1)]
    + [(0.15 * i / 40.0, 0.01 * math.sin(2 * math.pi * i / 20.0)) for i in range(1, 41)],
}
MODE_ERR = {"T": 2.0, "U": 1.5, "C": 1.0}
MODE_LAT = {"T": 3.0, "U": 2.0, "C": 1.0}
SHAPE_TIME = {"L": 10.0, "B": 12.0, "S": 14.0}


def crc_table():
    t = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
        t.append(c)
    return t


TABLE = crc_table()


def crc16(data):
    c = 0xFFFF
    for b in data:
        c = ((c << 8) & 0xFFFF) ^ TABLE[((c >> 8) ^ b) & 0xFF]
    return c


def slave_frame(i, x, y, z, yaw, fx, fy, fz):
    d = bytearray(64)
    d[2] = i & 0xFF
    d[3] = 0x14  # Enabled, ChainClosed
    struct.pack_into("<I", d, 8, i & 0xFFFFFFFF)
    # v2 SLAVE_STATE: pose int32 at bytes 12..27, velocities int24 at 28..39, wrench int32 at 40..55.
    for off, v, q in ((12, x, 1e-7), (16, y, 1e-7), (20, z, 1e-7), (24, yaw, 1e-7), (40, fx, 1e-4), (44, fy, 1e-4),
                      (48, fz, 1e-4)):
        struct.pack_into("<i", d, off, int(round(v / q)))
    c = crc16(bytes(d[2:]) + bytes([0x03, 0xCB]))
    d[0], d[1] = c & 0xFF, c >> 8
    return bytes(d)


def models(path):
    """`key value unit sensitivity` lines of a models file; a file without
    any (the real config/models.toml the study snapshots) gives the defaults."""
    out = []
    if path:
        with open(path) as f:
            for line in f:
                p = line.split()
                if len(p) == 4 and not line.startswith("#") and p[3] in ("0", "1"):
                    try:
                        out.append([p[0], float(p[1]), p[2], int(p[3])])
                    except ValueError:
                        pass
    return out or [list(m) for m in DEFAULT_MODELS]


def resample(poly, step):
    p = np.asarray(poly, float)
    seg = np.diff(p, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate([[0.0], np.cumsum(length)])
    q = np.arange(0.0, s[-1], step)
    x = np.interp(q, s, p[:, 0])
    y = np.interp(q, s, p[:, 1])
    return np.column_stack([x, y])


def main(argv):
    ap = argparse.ArgumentParser(allow_abbrev=False, prog="fake-trial", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode")
    ap.add_argument("--shape")
    ap.add_argument("--subject", type=int)
    ap.add_argument("--out")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--models")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--params")
    ap.add_argument("--timeout-s", type=float)
    ap.add_argument("--no-metrics", action="store_true")
    ap.add_argument("--no-csv", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--list-models", action="store_true")
    if cutbox_version is not None:
        cutbox_version.add_version_argument(ap)
    else:
        ap.add_argument("--version", action="version", version="%(prog)s unknown (parameter schema unknown)",
                        help="print the version (git commit, parameter schema) and exit")
    a = ap.parse_args(argv)
    ms = models(a.models)
    if a.list_models:
        for k, v, u, s in ms:
            print(f"{k} {v:g} {u} {s}")
        return 0
    # Usage errors after parsing, as cutbox-trial reports them (the message and the usage on stderr, exit 2).
    if a.mode not in MODE_ERR:
        ap.error("--mode is required" if a.mode is None else f"--mode {a.mode}: expected T, U or C")
    for flag, v in (("--shape", a.shape), ("--subject", a.subject), ("--out", a.out)):
        if v is None:
            ap.error(f"{flag} is required")
    const = {m[0]: m[1] for m in ms}
    flags = {}
    for s in a.set:
        k, _, v = s.partition("=")
        if k.startswith("fake."):
            flags[k] = v
        elif k in const:
            const[k] = float(v)
        else:
            ap.error(f"--set {s}: unknown model constant {k}")
    me = f"{a.subject}/{a.mode}/{os.path.splitext(os.path.basename(a.shape))[0]}"
    if flags.get("fake.crash") == me:
        print("fake-trial: crash injected", file=sys.stderr)
        return 5
    os.makedirs(a.out, exist_ok=True)
    if a.shape in SHAPES:
        poly = SHAPES[a.shape]
        label = a.shape
    else:
        rows = [ln.strip().split(",") for ln in open(a.shape) if ln.strip() and not ln.startswith("#")]
        poly = [(float(r[0]), float(r[1])) for r in rows[1:]]
        label = os.path.splitext(os.path.basename(a.shape))[0]
    rng_s = np.random.default_rng([a.seed, a.subject])
    subj = 1.0 + 0.1 * rng_s.normal()
    cell = {"T": 0, "U": 1, "C": 2}[a.mode] * 10 + sum(map(ord, label)) % 10
    rng = np.random.default_rng([a.seed, a.subject, cell])
    err = MODE_ERR[a.mode] * const["op.gain"] * subj
    if a.mode == "C":
        err *= (200.0 / const["clay.k_lat"]) ** 1.5
    err *= 1.0 + 0.03 * rng.normal()
    lat = MODE_LAT[a.mode] * (1.0 + 0.05 * rng.normal())
    duration = SHAPE_TIME.get(label, 11.0) * subj * (1.0 + 0.02 * rng.normal())
    pts = resample(poly, 1e-3)
    n = max(len(pts), 50)
    # the cut: offset err mm to the left of the local direction
    d = np.gradient(pts, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    nx, ny = -np.sin(yaw), np.cos(yaw)
    cx = pts[:, 0] + err * 1e-3 * nx
    cy = pts[:, 1] + err * 1e-3 * ny
    n = len(cx)
    dt = duration / n
    t0 = 1_700_000_000_000_000
    lines = []
    rows = []
    k = 0
    fz = 3.0
    for i in range(20):  # approach
        lines.append((k, cx[0], cy[0], 0.01 - i * 0.0005, yaw[0], 0.0, 0.0, 0.0, False))
        k += 1
    for i in range(n):
        f_lat = lat
        fx = 2.0 * math.cos(yaw[i]) + f_lat * nx[i]
        fy = 2.0 * math.sin(yaw[i]) + f_lat * ny[i]
        lines.append((k, cx[i], cy[i], -0.002, yaw[i], fx, fy, fz, True))
        k += 1
    out_log = []
    bin_records = []
    t_first = None
    for (i, x, y, z, a_, fx, fy, fz_, c) in lines:
        t_us = t0 + int(round(i * dt * 1e6))
        fr = slave_frame(i, x, y, z, a_, fx, fy, fz_)
        out_log.append("(%d.%06d) vcan1 111##1%s" % (t_us // 1_000_000, t_us % 1_000_000, fr.hex().upper()))
        # slave_state.bin's record (host_tools/tools/trial_files.h): t_us, bus, length, fd, brs, 4 pad, 64 data
        bin_records.append(struct.pack("<QBBBB4x64s", t_us, 1, len(fr), 1, 1, fr))
        rows.append("%.6f,%.7f,%.7f,%.7f,%.7f,%.4f,%d" % (i * dt, x, y, z, a_, lat if c else 0.0, c))
        if c and t_first is None:
            t_first = i * dt
    timed_out = flags.get("fake.timeout") == me
    if flags.get("fake.nolog") != "1":
        with open(os.path.join(a.out, "trial.log"), "w") as f:
            f.write("\n".join(out_log) + "\n")
    if flags.get("fake.nobin") != "1":  # as cutbox-trial: the log's SLAVE_STATE frames, binary
        blob = b"CUTBOXSS" + struct.pack("<II", 1, 80) + b"".join(bin_records)
        if flags.get("fake.cutbin") == me:  # a trial killed while writing it
            blob = blob[: len(blob) - 37]
        with open(os.path.join(a.out, "slave_state.bin"), "wb") as f:
            f.write(blob)
    if not a.no_csv:  # as cutbox-trial --no-csv
        with open(os.path.join(a.out, "trial.csv"), "w") as f:
            f.write("t,ps_x,ps_y,ps_z,ps_a,fe_lat,in_contact\n" + "\n".join(rows) + "\n")
    with open(os.path.join(a.out, "shape.csv"), "w") as f:
        f.write("x_m,y_m\n" + "".join(f"{x:.9g},{y:.9g}\n" for x, y in poly))
    failed = flags.get("fake.fail") == me
    outcome = "fault" if failed else "timeout" if timed_out else "completed"
    # sim_time_s as cutbox-trial's: one cycle beyond the last sample
    m = {"time_s": (len(lines) - 1) * dt - t_first, "error_mm": err, "max_lat_N": lat, "mean_lat_N": lat,
         "roughness_mm": 0.0, "outcome": outcome, "sim_time_s": len(lines) * dt,
         "params_hash": "0x0BADF00D", "schema_hash": "0x64234884", "subject": a.subject, "mode": a.mode,
         "shape": label}
    with open(os.path.join(a.out, "truth.json"), "w") as f:  # for the tests, always
        json.dump(m, f)
    with open(os.path.join(a.out, "trial.json"), "w") as f:  # as cutbox-trial: the run's record, always
        json.dump({"outcome": outcome, "fault": "NONE", "trial": {"sim_time_s": m["sim_time_s"]}}, f)
    if not a.no_metrics:
        with open(os.path.join(a.out, "metrics.json"), "w") as f:
            json.dump(m, f)
    if failed:
        print("fake-trial: fault injected (supervisor FAULT)", file=sys.stderr)
        return 4
    if timed_out:
        print("fake-trial: timeout", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
