#!/usr/bin/python3
"""Report of a box run on the bus, from its candump -L log.

    /usr/bin/python3 host_tools/vcan/busrun.py LOG [--period-us N] [--json OUT] [--dbc FILE]

Decodes the log with config/cutbox.dbc through
host_tools/analysis/cutbox_analysis/canlog.py (python3-canmatrix reads the DBC;
CRC and length checked per frame) and prints, for every engagement the box
reported on BOX_STATUS (a run of cycles with a mode set, ENGAGE then ACTIVE):

  cycles   box cycles in ACTIVE (from the first ACTIVE status to the status that
           ended it), and how it ended (state, event, fault);
  frames   per message, the frames on the wire for those cycles: the box's
           MASTER_CMD / SLAVE_CMD / BOX_STATUS / BOX_TRACE (by their Cycle) and
           the nodes' MASTER_STATE / SLAVE_STATE (by EchoCycle), with frames per
           box cycle (1.00 = one per cycle);
  e2e      frames whose CRC or length was wrong in the log, and the box's own
           E2eBadTotal / RxUnknown / MissedDeadlines counters over the
           engagement (differences of BOX_STATUS);
  age      MasterAge / SlaveAge of BOX_STATUS in ACTIVE: mean and max (ms), and
           the age in cycles (MasterAgeCycles / SlaveAgeCycles) mean and max;
  lateral  max |f_e . l(a_s)| over the SLAVE_STATE of those cycles, with
           l(a) = [-sin a, cos a, 0] (CONTROL_SPEC 1), and the cut: depth (max
           -Pz in contact) and length (planar path while Fez > 0).

Rates (frames per second of each message over the whole log, against
1e6 / period_us) are printed too. --json writes every number for the tests.
Exit 0; 1 when the log or the DBC cannot be read.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "host_tools", "analysis"))

from cutbox_analysis import canlog  # noqa: E402

# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.realpath(__file__))), "support"))
import cutbox_version  # noqa: E402

IDS = {
    "MASTER_CMD": 0x100,
    "SLAVE_CMD": 0x101,
    "MASTER_STATE": 0x110,
    "SLAVE_STATE": 0x111,
    "OPERATOR_CMD": 0x120,
    "BOX_STATUS": 0x130,
    "BOX_TRACE": 0x140,
}
# E2E data IDs (protocol.h: 0xCB00 + the message's index in the table)
DATA_ID = {name: 0xCB00 + i for i, name in enumerate(("MASTER_CMD", "SLAVE_CMD", "MASTER_STATE", "SLAVE_STATE",
                                                      "OPERATOR_CMD", "BOX_STATUS", "BOX_TRACE"))}
STATE = {0: "BOOT", 1: "IDLE", 2: "ENGAGE", 3: "ACTIVE", 4: "FAULT"}
MODE = {0: "-", 1: "T", 2: "U", 3: "C"}


def value_names(db_path: str) -> dict:
    """VAL_ tables of the DBC: {(can_id, signal): {value: name}} (parsed directly: one line each)."""
    out = {}
    with open(db_path, encoding="utf-8") as f:
        for line in f:
            if not line.startswith("VAL_ "):
                continue
            parts = line.split('"')
            head = parts[0].split()
            if len(head) < 4:
                continue
            key = (int(head[1]), head[2])
            table = {}
            nums = [head[3]] + [p.strip() for p in parts[2::2]]
            for num, name in zip(nums, parts[1::2]):
                if num.strip().lstrip("-").isdigit():
                    table[int(num)] = name
            out[key] = table
    return out


class Run:
    """A decoded log: every message, E2E-checked (bad frames counted, not kept)."""

    def __init__(self, log_path: str, dbc_path: str):
        self.log = canlog.read_candump(log_path)
        self.db = canlog.Database(dbc_path)
        self.dec = {}
        self.raw_counts = {}
        for name, cid in IDS.items():
            series = self.log.series.get(cid)
            if series is None or len(series) == 0:
                self.dec[name] = None
                self.raw_counts[name] = 0
                continue
            self.raw_counts[name] = len(series)
            # stale frames kept: a repeated counter is the sender's business, counted separately
            self.dec[name] = self.db.decode_series(series, check_e2e=True, drop_stale=False)
        self.names = value_names(dbc_path)

    def values(self, name: str, signal: str) -> np.ndarray:
        d = self.dec.get(name)
        return np.zeros(0) if d is None else d.values[signal]

    def times(self, name: str) -> np.ndarray:
        d = self.dec.get(name)
        return np.zeros(0, dtype=np.int64) if d is None else d.t_us

    def ifaces(self, name: str) -> np.ndarray:
        d = self.dec.get(name)
        return np.zeros(0, dtype=object) if d is None else d.iface

    def status_iface(self):
        ifs = self.ifaces("BOX_STATUS")
        if len(ifs) == 0:
            return None
        names, counts = np.unique(ifs, return_counts=True)
        return names[np.argmax(counts)]

    def status(self, page: int = 0):
        """BOX_STATUS of one interface (it goes out on every bus it serves: the one
        with the most frames), the frames of one page (frames v2: page 0 carries
        the supervisor and diagnostics, page 1, every 10th status frame, the
        Session and the consoles' Seq; a signal of the other page is NaN), in
        cycle order. Page 1 adds "Session" (the 64-bit value, as Python ints)."""
        d = self.dec.get("BOX_STATUS")
        if d is None or len(d) == 0:
            return None
        keep = (d.iface == self.status_iface()) & (d.values["Page"] == page)
        order = np.argsort(d.values["Cycle"][keep], kind="stable")
        out = {k: v[keep][order] for k, v in d.values.items()} | {"t_us": d.t_us[keep][order]}
        if page == 1:
            lo, hi = out["SessionLo"], out["SessionHi"]
            out["Session"] = np.array([(int(h) << 32) | int(lw) for lw, h in zip(lo, hi)], dtype=object)
        return out

    def name(self, can_id: int, signal: str, value) -> str:
        return self.names.get((can_id, signal), {}).get(int(value), str(int(value)))


def engagements(st: dict) -> list:
    """Runs of BOX_STATUS with a mode set: [{mode, c_engage, c_active, c_end, end_*}, ...]."""
    out = []
    mode, state, cyc = st["Mode"].astype(int), st["State"].astype(int), st["Cycle"].astype(np.int64)
    i, n = 0, len(cyc)
    while i < n:
        if mode[i] == 0 or state[i] not in (2, 3):
            i += 1
            continue
        j = i
        while j < n and mode[j] == mode[i] and state[j] in (2, 3):
            j += 1
        act = np.flatnonzero(state[i:j] == 3)
        seg = {
            "mode": MODE.get(mode[i], str(mode[i])),
            "c_engage": int(cyc[i]),
            "c_active": int(cyc[i + act[0]]) if len(act) else None,
            "i_active": int(i + act[0]) if len(act) else None,
            "i_end": j,
            "c_end": int(cyc[j]) if j < n else int(cyc[j - 1]) + 1,
            "end_state": STATE.get(int(state[j]), "?") if j < n else "(log ended)",
            "end_event": int(st["Event"][j]) if j < n else 0,
            "end_fault": int(st["FaultCode"][j]) if j < n else 0,
            "end_fault_sub": int(st["FaultSub"][j]) if j < n else 0,
        }
        out.append(seg)
        i = j
    return out


def tared_force(run: Run, ec, yaw, fx, fy, fz):
    """The slave's reported force less the box's tare bias (CONTROL_SPEC 8), as
    the box's laws see it: the bias of the latest BOX_STATUS page 1 at or before
    each state's EchoCycle, held in the tool frame and turned by the state's
    yaw. Without a tare (or a page 1) the reported force as is."""
    p1 = run.status(page=1)
    if p1 is None or "TareFx" not in p1 or len(p1["Cycle"]) == 0:
        return fx, fy, fz
    k = np.searchsorted(p1["Cycle"].astype(np.int64), np.asarray(ec, dtype=np.int64), side="right") - 1
    have = k >= 0
    k = np.clip(k, 0, None)
    bx, by, bz = (np.where(have, np.nan_to_num(p1[s][k]), 0.0) for s in ("TareFx", "TareFy", "TareFz"))
    c, s = np.cos(yaw), np.sin(yaw)
    return fx - (c * bx - s * by), fy - (s * bx + c * by), fz - bz


def stats(a) -> dict:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return {"n": 0, "mean": None, "max": None}
    return {"n": int(len(a)), "mean": float(a.mean()), "max": float(a.max())}


def segment_report(run: Run, st: dict, seg: dict) -> dict:
    c0, c1 = seg["c_active"], seg["c_end"]
    rep = dict(seg)
    if c0 is None:
        rep["cycles"] = 0
        return rep
    rep["cycles"] = c1 - c0
    # The constraint profile the box reported over the engagement (CONTROL_SPEC 8:
    # on page 1; it changes only in IDLE, so one value).
    p1 = run.status(1)
    rep["profile"] = None
    if p1 is not None and "Profile" in p1:
        sel = (p1["Cycle"] >= seg["c_engage"]) & (p1["Cycle"] < c1)
        vals = np.unique(p1["Profile"][sel].astype(int))
        rep["profile"] = int(vals[0]) if len(vals) == 1 else (None if len(vals) == 0 else [int(v) for v in vals])
    frames = {}
    status_iface = run.status_iface()
    for name, sig in (("MASTER_CMD", "Cycle"), ("SLAVE_CMD", "Cycle"), ("MASTER_STATE", "EchoCycle"),
                      ("SLAVE_STATE", "EchoCycle"), ("BOX_STATUS", "Cycle"), ("BOX_TRACE", "Cycle")):
        c = run.values(name, sig)
        sel = (c >= c0) & (c < c1)
        if name == "BOX_STATUS":  # sent on both buses: count one
            sel &= run.ifaces(name) == status_iface
        n = int(sel.sum())
        # distinct: cycles answered (a state frame echoes the Cycle it answers;
        # a free-running frame, sent while the box is silent, repeats the last)
        distinct = int(np.unique(c[sel]).size)
        frames[name] = {"frames": n, "per_cycle": n / max(1, c1 - c0), "distinct": distinct}
    rep["frames"] = frames
    # time window of the engagement: from its first to its last MASTER_CMD
    mc, mt = run.values("MASTER_CMD", "Cycle"), run.times("MASTER_CMD")
    sel = (mc >= c0) & (mc < c1)
    t0, t1 = (int(mt[sel].min()), int(mt[sel].max())) if sel.any() else (0, 0)
    rep["wall_s"] = (t1 - t0) * 1e-6
    bad = {}
    for name, cid in IDS.items():
        d = run.dec.get(name)
        if d is None:
            continue
        ser = run.log.series[cid]
        win = (ser.t_us >= t0) & (ser.t_us <= t1)
        kept = (d.t_us >= t0) & (d.t_us <= t1)
        bad[name] = int(win.sum() - kept.sum())
    rep["log_bad_frames"] = bad
    i0, i1 = seg["i_active"], seg["i_end"]
    last = min(i1, len(st["Cycle"]) - 1)
    for key, sig in (("e2e_bad", "E2eBadTotal"), ("rx_unknown", "RxUnknown"), ("missed_deadlines", "MissedDeadlines")):
        rep[key] = int(st[sig][last] - st[sig][i0])
    act = slice(i0, i1)
    rep["master_age_ms"] = {k: (v * 1e3 if isinstance(v, float) else v) for k, v in stats(st["MasterAge"][act]).items()}
    rep["slave_age_ms"] = {k: (v * 1e3 if isinstance(v, float) else v) for k, v in stats(st["SlaveAge"][act]).items()}
    rep["master_age_cycles"] = stats(st["MasterAgeCycles"][act])
    rep["slave_age_cycles"] = stats(st["SlaveAgeCycles"][act])
    # the slave's wrench and the cut
    ec = run.values("SLAVE_STATE", "EchoCycle")
    m = (ec >= c0) & (ec < c1)
    if m.any():
        yaw, fx, fy, fz = (run.values("SLAVE_STATE", s)[m] for s in ("Yaw", "Fex", "Fey", "Fez"))
        fx, fy, fz = tared_force(run, ec[m], yaw, fx, fy, fz)
        x, y, z = (run.values("SLAVE_STATE", s)[m] for s in ("Px", "Py", "Pz"))
        lat = np.abs(-np.sin(yaw) * fx + np.cos(yaw) * fy)
        rep["max_lateral_N"] = float(np.nanmax(lat))
        contact = fz > 0.0
        rep["depth_mm"] = float(-z[contact].min() * 1e3) if contact.any() else 0.0
        step = np.hypot(np.diff(x), np.diff(y))
        rep["cut_mm"] = float(step[contact[1:] & contact[:-1]].sum() * 1e3)
        rep["max_fz_N"] = float(np.nanmax(fz))
    else:
        rep["max_lateral_N"], rep["depth_mm"], rep["cut_mm"], rep["max_fz_N"] = None, None, None, None
    rep["clutches"] = clutch_report(run, st, seg)
    return rep


PHASE_CLUTCH, PHASE_NONE = 4, 0


def clutch_report(run: Run, st: dict, seg: dict) -> list:
    """The clutches of one engagement (CONTROL_SPEC 8): each from the first
    BOX_STATUS with Phase CLUTCH to the first with Phase NONE after it (the
    release), with the slave's travel over those cycles, from the SLAVE_STATE
    frames answering them: along its blade when the press found it in the clay
    (Fez > 0), its whole displacement in free air."""
    i0, i1 = seg["i_active"], seg["i_end"]
    phase = st["Phase"][i0:i1].astype(int)
    cyc = st["Cycle"][i0:i1].astype(np.int64)
    ec = run.values("SLAVE_STATE", "EchoCycle")
    sx, sy, sz, yaw, fx, fy, fz = (run.values("SLAVE_STATE", s) for s in ("Px", "Py", "Pz", "Yaw", "Fex", "Fey", "Fez"))
    _, _, fz = tared_force(run, ec, yaw, fx, fy, fz)
    out = []
    k = 0
    while k < len(phase):
        if phase[k] != PHASE_CLUTCH:
            k += 1
            continue
        j = k
        while j < len(phase) and phase[j] != PHASE_NONE:
            j += 1
        c_press, c_release = int(cyc[k]), int(cyc[j]) if j < len(cyc) else int(cyc[-1])
        m = (ec >= c_press) & (ec <= c_release)
        entry = {"c_press": c_press, "c_release": c_release, "cycles": c_release - c_press}
        if m.any():
            first = np.flatnonzero(m)[0]
            d = np.stack([sx[m] - sx[first], sy[m] - sy[first], sz[m] - sz[first]])
            in_clay = bool(fz[first] > 0.0)
            u = np.array([np.cos(yaw[first]), np.sin(yaw[first]), 0.0])
            entry["in_clay"] = in_clay
            entry["travel_mm"] = float((np.abs(u @ d) if in_clay else np.linalg.norm(d, axis=0)).max() * 1e3)
        out.append(entry)
        k = j
    return out


def rates(run: Run, period_us: int | None) -> dict:
    out = {}
    for name in ("MASTER_CMD", "SLAVE_CMD", "MASTER_STATE", "SLAVE_STATE", "BOX_STATUS", "BOX_TRACE"):
        t = run.times(name)
        ifs = run.ifaces(name)
        for iface in sorted(set(ifs.tolist())):
            tt = np.sort(t[ifs == iface])
            if len(tt) < 2:
                continue
            fps = (len(tt) - 1) / ((tt[-1] - tt[0]) * 1e-6)
            key = f"{name}@{iface}"
            out[key] = {"frames": int(len(tt)), "fps": fps}
            if period_us and name in ("MASTER_CMD", "SLAVE_CMD", "MASTER_STATE", "SLAVE_STATE", "BOX_TRACE"):
                out[key]["nominal_fps"] = 1e6 / period_us
                out[key]["ratio"] = fps / (1e6 / period_us)
    return out


def fmt(v, spec=".2f"):
    return "-" if v is None else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log")
    ap.add_argument("--dbc", default=os.path.join(REPO, "config", "cutbox.dbc"))
    ap.add_argument("--period-us", type=int, default=None, help="the box period, for the nominal rates")
    ap.add_argument("--json", default=None, help="write every number as JSON")
    ap.add_argument("--quiet", action="store_true", help="no table (with --json)")
    cutbox_version.add_version_argument(ap)
    a = ap.parse_args(argv)
    try:
        run = Run(a.log, a.dbc)
    except (OSError, canlog.DbcError) as e:
        print(f"busrun: {e}", file=sys.stderr)
        return 1
    st = run.status()
    segs = [] if st is None else [segment_report(run, st, s) for s in engagements(st)]
    for s in segs:
        s["end_event_name"] = run.name(IDS["BOX_STATUS"], "Event", s["end_event"])
        s["end_fault_name"] = run.name(IDS["BOX_STATUS"], "FaultCode", s["end_fault"])
    doc = {
        "log": a.log,
        "lines": run.log.stats.lines,
        "malformed_lines": run.log.stats.malformed,
        "frames": run.raw_counts,
        "rates": rates(run, a.period_us),
        "engagements": segs,
        "last_status": None if st is None else {k: float(v[-1]) for k, v in st.items()
                                                if k != "t_us" and np.isfinite(v[-1])},
    }
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
    if a.quiet:
        return 0
    print(f"log {a.log}: {run.log.stats.lines} lines, {run.log.stats.malformed} malformed; frames "
          + ", ".join(f"{k} {v}" for k, v in run.raw_counts.items() if v))
    hdr = (f"{'mode':4} {'cycles':>6} {'end':>22} {'MCMD':>6} {'SCMD':>6} {'MST':>6} {'SST':>6} {'STAT':>5} "
           f"{'bad':>4} {'e2e':>4} {'unk':>4} {'miss':>5} {'mage ms':>11} {'sage ms':>11} {'age cyc':>9} "
           f"{'lat_max N':>9} {'depth':>6} {'cut':>6}")
    print("per engagement (frames: on the wire for the ACTIVE cycles, 'per cycle' in brackets below; "
          "bad: CRC/length in the log; e2e/unk/miss: box counters over the engagement; age: mean/max; BOX_STATUS counted on one bus)")
    print(hdr)
    for s in segs:
        if s["cycles"] == 0:
            print(f"{s['mode']:4} {0:>6} never ACTIVE, ended {s['end_state']} {s['end_event_name']} {s['end_fault_name']}")
            continue
        fr = s["frames"]
        end = f"{s['end_state']}/{s['end_event_name'] if s['end_fault'] == 0 else s['end_fault_name']}"
        ma, sa = s["master_age_ms"], s["slave_age_ms"]
        mc, sc = s["master_age_cycles"], s["slave_age_cycles"]
        print(f"{s['mode']:4} {s['cycles']:>6} {end[:22]:>22} {fr['MASTER_CMD']['frames']:>6} {fr['SLAVE_CMD']['frames']:>6} "
              f"{fr['MASTER_STATE']['frames']:>6} {fr['SLAVE_STATE']['frames']:>6} {fr['BOX_STATUS']['frames']:>5} "
              f"{sum(s['log_bad_frames'].values()):>4} {s['e2e_bad']:>4} {s['rx_unknown']:>4} {s['missed_deadlines']:>5} "
              f"{fmt(ma['mean'], '.1f'):>5}/{fmt(ma['max'], '.1f'):<5} {fmt(sa['mean'], '.1f'):>5}/{fmt(sa['max'], '.1f'):<5} "
              f"{fmt(max(mc['mean'] or 0, sc['mean'] or 0), '.2f')}/{int(max(mc['max'] or 0, sc['max'] or 0))} "
              f"{fmt(s['max_lateral_N']):>9} {fmt(s['depth_mm'], '.1f'):>6} {fmt(s['cut_mm'], '.0f'):>6}")
        print(f"{'':4} {'':>6} {'per cycle':>22} {fr['MASTER_CMD']['per_cycle']:>6.2f} {fr['SLAVE_CMD']['per_cycle']:>6.2f} "
              f"{fr['MASTER_STATE']['per_cycle']:>6.2f} {fr['SLAVE_STATE']['per_cycle']:>6.2f} {fr['BOX_STATUS']['per_cycle']:>5.2f}")
    for s in segs:
        cl = s.get("clutches") or []
        if cl:
            print(f"{s['mode']:4} clutches {len(cl)}: slave travel during each (mm; along the blade in the clay, "
                  "any direction in free air): " + ", ".join(
                      f"{c.get('travel_mm', float('nan')):.3f} {'clay' if c.get('in_clay') else 'air'}" for c in cl)
                  + "; box cycles press to release: " + ", ".join(str(c["cycles"]) for c in cl))
    if segs:
        print("constraint profile per engagement (BOX_STATUS page 1): "
              + ", ".join(f"{s['mode']} {s.get('profile')}" for s in segs))
    if not segs:
        print("(no engagement in the log)")
    rr = doc["rates"]
    print("rates over the whole log (frames/s; nominal 1e6/period_us): " + ", ".join(
        f"{k} {v['fps']:.1f}" + (f" ({100 * v['ratio']:.0f} %)" if "ratio" in v else "") for k, v in rr.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
