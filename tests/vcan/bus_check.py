#!/usr/bin/python3
"""Checks of a box run on vcan, from its candump -L log. Called by the
tests/vcan/bus_*_test.sh scripts after the run, inside or outside the harness:

    bus_check.py engage    LOG --period-us N [--route uml|native]
    bus_check.py watchdog  LOG --period-us N --timeout-ms N --node-watchdog-ms N --events FILE
    bus_check.py badframes LOG --period-us N --events FILE
    bus_check.py handshake LOG --period-us N --replayed OUT --replayed-other OUT2

Decoding: host_tools/vcan/busrun.py (canlog.py, numpy) for the bulk, and
python3-canmatrix frame by frame (Database.decode_frame) where the check is
"the capture decodes with canmatrix and config/cutbox.dbc". Every assertion is
in box cycles or frames; wall time appears only in the printed measurements
(rates, ages).

Authentication (CONTROL_SPEC 7 "Authentication"): every run's box frames (MASTER_CMD, SLAVE_CMD,
BOX_STATUS) and the simulators' states must verify under the public TEST keys
the harness runs on, recomputed in Python (tests/vcan/v2frames.py,
python3-cryptography) from what the log itself holds: the node keys from the
recorded KEY_SESSION frames (Session and Nonce of each handshake), the console
key from BOX_STATUS page 1's Session. The handshake and the store are all it
takes: no key is in the log. Prints one line per check ("ok:" / "FAIL:") and "measure:" lines;
exit 1 when a check failed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "host_tools", "vcan"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import busrun  # noqa: E402
import v2frames as v2  # noqa: E402

# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))),
                                "host_tools", "support"))
import cutbox_version  # noqa: E402

failures = []
NAME = "bus_check"


def check(cond, what):
    print(f"{NAME}: {'ok' if cond else 'FAIL'}: {what}", flush=True)
    if not cond:
        failures.append(what)
    return bool(cond)


def measure(what):
    print(f"{NAME}: measure: {what}", flush=True)


def flags_of(log_path: str) -> dict:
    """{can_id: set of FD flag nibbles} straight from the text (canlog keeps only the FD bit)."""
    out = {}
    with open(log_path, encoding="ascii", errors="replace") as f:
        for line in f:
            parts = line.split()
            if len(parts) != 3 or "##" not in parts[2]:
                continue
            ident, rest = parts[2].split("##", 1)
            out.setdefault(int(ident, 16), set()).add(int(rest[0], 16))
    return out


def common(run: busrun.Run, log_path: str, period_us: int, ids=("MASTER_CMD", "SLAVE_CMD", "MASTER_STATE",
                                                                    "SLAVE_STATE", "BOX_STATUS")):
    """Checks every run must pass: the log parses, every frame is intact, FD with BRS."""
    st = run.log.stats
    check(st.malformed == 0, f"every line of the log parses as candump -L ({st.lines} lines, {st.malformed} malformed)")
    for name in ids:
        d = run.dec.get(name)
        if not check(d is not None and len(d) > 0, f"{name} frames in the log"):
            continue
        s = d.stats
        check(s["bad_length"] == 0 and s["bad_crc"] == 0,
              f"{name}: {s['n_in']} frames, {s['bad_length']} of a wrong length, {s['bad_crc']} with a bad CRC ({s['e2e']})")
    fl = flags_of(log_path)
    for name in ids:
        cid = busrun.IDS[name]
        check(cid in fl and all(f & 1 for f in fl[cid]),
              f"{name}: CAN FD with the BRS bit in every frame (flag nibbles {sorted(fl.get(cid, []))})")
    check_macs(run)


def raw_frames(run: busrun.Run, name: str, codec: v2.Codec):
    """(t_us, iface, bytes) of every frame of `name` with its length and a good CRC, in log order."""
    ser = run.log.series.get(busrun.IDS[name]) if name in busrun.IDS else run.log.series.get(codec.can_id(name))
    if ser is None:
        return []
    n = codec.length(name)
    out = []
    for t, i, ln, row in zip(ser.t_us, ser.iface, ser.length, ser.data):
        d = bytes(row[:n])
        if int(ln) == n and codec.crc_ok(name, d):
            out.append((int(t), i, d))
    return out


def macs(run: busrun.Run, names) -> dict:
    """Verifies every intact frame of `names` under the TEST keys, the keys
    derived from what the log holds; {name: (verified, failed, unkeyed, keys)}.
    A box command with MAC 0 before the first one that verifies is "unkeyed"
    (the box seals a link's commands only once it has answered a KEY_HELLO of
    it: until the simulator started, none)."""
    codec = v2.Codec()
    raw = lambda name, sig, d: codec._raw(d, codec.layout(name).signal(sig))  # noqa: E731
    node = {"master": [], "slave": []}
    for _t, _i, d in raw_frames(run, "KEY_SESSION", codec):
        link = {0: "master", 1: "slave"}.get(raw("KEY_SESSION", "Link", d))
        if link is None or not codec.mac_ok("KEY_SESSION", d, v2.TEST_KEYS[link],
                                            (raw("KEY_SESSION", "NonceHi", d) << 32) | raw("KEY_SESSION", "NonceLo", d)):
            continue
        pair = ((raw("KEY_SESSION", "SessionHi", d) << 32) | raw("KEY_SESSION", "SessionLo", d),
                (raw("KEY_SESSION", "NonceHi", d) << 32) | raw("KEY_SESSION", "NonceLo", d))
        if pair not in [p for p, _k in node[link]]:
            node[link].append((pair, v2.node_key(link, *pair)))
    sessions = []
    for _t, _i, d in raw_frames(run, "BOX_STATUS", codec):
        if raw("BOX_STATUS", "Page", d) == 1:
            s = (raw("BOX_STATUS", "SessionHi", d) << 32) | raw("BOX_STATUS", "SessionLo", d)
            if s not in [x for x, _k in sessions]:
                sessions.append((s, v2.console_key(s)))
    keys = {"MASTER_CMD": node["master"], "SLAVE_CMD": node["slave"], "MASTER_STATE": node["master"],
            "SLAVE_STATE": node["slave"], "BOX_STATUS": sessions}
    fresh_sig = {"MASTER_CMD": "Cycle", "SLAVE_CMD": "Cycle", "BOX_STATUS": "Cycle", "MASTER_STATE": "EchoCycle",
                 "SLAVE_STATE": "EchoCycle"}
    out = {}
    for name in names:
        cands = [k for _p, k in keys[name]]
        good = bad = unkeyed = 0
        last = None
        zero = bytes(v2.MAC_BYTES)
        for _t, _i, d in raw_frames(run, name, codec):
            fr = raw(name, fresh_sig[name], d)  # the harness's daemon starts at cycle 0: high word 0
            order = ([last] if last is not None else []) + [k for k in cands if k is not last]
            hit = next((k for k in order if codec.mac_ok(name, d, k, fr)), None)
            if hit is not None:
                good += 1
                last = hit
            elif good == 0 and name.endswith("_CMD") and d[-v2.MAC_BYTES:] == zero:
                unkeyed += 1
            else:
                bad += 1
        out[name] = (good, bad, unkeyed, len(cands))
    return out


def check_macs(run: busrun.Run, names=("MASTER_CMD", "SLAVE_CMD", "BOX_STATUS", "MASTER_STATE", "SLAVE_STATE")):
    for name, (good, bad, unkeyed, nkeys) in macs(run, names).items():
        check(good > 0 and bad == 0,
              f"{name}: {good} frames verify under the TEST keys, {bad} do not (python3-cryptography; "
              f"{nkeys} {'Session' if name == 'BOX_STATUS' else 'handshake'} key(s) derived from the log"
              + (f"; {unkeyed} with MAC 0 before the link was first keyed" if unkeyed else "") + ")")


def rates_in(run: busrun.Run, segs, period_us: int, route: str) -> dict:
    """Frames per second of each control message over the ACTIVE cycles of `segs`."""
    nominal = 1e6 / period_us
    tol = 0.2
    out = {}
    for name, sig in (("MASTER_CMD", "Cycle"), ("SLAVE_CMD", "Cycle"), ("MASTER_STATE", "EchoCycle"),
                      ("SLAVE_STATE", "EchoCycle")):
        n, wall = 0, 0.0
        c, t = run.values(name, sig), run.times(name)
        for s in segs:
            sel = (c >= s["c_active"]) & (c < s["c_end"])
            if sel.sum() > 1:
                n += int(sel.sum()) - 1
                wall += (t[sel].max() - t[sel].min()) * 1e-6
        fps = n / wall if wall > 0 else 0.0
        out[name] = fps
        check(abs(fps / nominal - 1.0) <= tol,
              f"{name} at the profile's rate in ACTIVE: {fps:.1f} frames/s against 1e6/period = {nominal:.1f} "
              f"(within {100 * tol:.0f} %, route {route})")
    measure("frame rates in ACTIVE (frames/s): " + ", ".join(f"{k} {v:.1f}" for k, v in out.items())
            + f"; nominal {nominal:.1f}")
    return out


def ages(segs, assert_exchange=True, note=""):
    ma = [s["master_age_ms"] for s in segs if s["cycles"] > 0]
    sa = [s["slave_age_ms"] for s in segs if s["cycles"] > 0]
    mc = [s["master_age_cycles"] for s in segs if s["cycles"] > 0]
    sc = [s["slave_age_cycles"] for s in segs if s["cycles"] > 0]
    if not ma:
        return
    wmean = lambda xs: sum(x["mean"] * x["n"] for x in xs) / max(1, sum(x["n"] for x in xs))
    measure(f"input age in ACTIVE{note}: master mean {wmean(ma):.2f} ms max {max(x['max'] for x in ma):.2f} ms "
            f"(cycles mean {wmean(mc):.2f} max {max(x['max'] for x in mc):.0f}); slave mean {wmean(sa):.2f} ms "
            f"max {max(x['max'] for x in sa):.2f} ms (cycles mean {wmean(sc):.2f} max {max(x['max'] for x in sc):.0f})")
    if not assert_exchange:
        return
    check(wmean(mc) < 1.5 and wmean(sc) < 1.5,
          f"box-triggered exchange: the states used answer the previous cycle's command "
          f"(mean age {wmean(mc):.2f} / {wmean(sc):.2f} cycles, want < 1.5)")


# ----------------------------------------------------------------- engage

def cmd_engage(a) -> None:
    run = busrun.Run(a.log, a.dbc)
    common(run, a.log, a.period_us, ids=("MASTER_CMD", "SLAVE_CMD", "MASTER_STATE", "SLAVE_STATE", "BOX_STATUS",
                                          "BOX_TRACE", "OPERATOR_CMD"))
    st = run.status()
    segs = [busrun.segment_report(run, st, s) for s in busrun.engagements(st)]
    modes = [s["mode"] for s in segs]
    check(modes == ["T", "U", "C"], f"engaged T, U and C in turn through OPERATOR_CMD (engagements: {modes})")
    for s in segs:
        ev = run.name(busrun.IDS["BOX_STATUS"], "Event", s["end_event"])
        check(s["c_active"] is not None and s["cycles"] > 100,
              f"mode {s['mode']}: ACTIVE {s['cycles']} cycles (ENGAGE at {s['c_engage']}, ACTIVE at {s['c_active']})")
        check(s["end_state"] == "IDLE" and ev == "DISENGAGED" and s["end_fault"] == 0,
              f"mode {s['mode']}: disengaged through OPERATOR_CMD to IDLE at cycle {s['c_end']} "
              f"(end {s['end_state']}, event {ev}, fault {s['end_fault']})")
        if s["cycles"] == 0:
            continue
        fr = s["frames"]
        check(fr["MASTER_CMD"]["frames"] == s["cycles"] and fr["SLAVE_CMD"]["frames"] == s["cycles"],
              f"mode {s['mode']}: one MASTER_CMD and one SLAVE_CMD per box cycle ({fr['MASTER_CMD']['frames']}, "
              f"{fr['SLAVE_CMD']['frames']} for {s['cycles']} cycles)")
        for n in ("MASTER_STATE", "SLAVE_STATE"):
            # Every cycle answered (distinct EchoCycle values); the surplus are the
            # node's free-running frames while the box stalled (the contract: after
            # 2 silent periods a node sends its state every period, echoing the last
            # Cycle it answered), bounded by the box's missed deadlines.
            extra = fr[n]["frames"] - fr[n]["distinct"]
            check(fr[n]["distinct"] >= 0.99 * s["cycles"] and extra <= max(5, 2 * s["missed_deadlines"]),
                  f"mode {s['mode']}: {n} answers every cycle ({fr[n]['distinct']} cycles answered of {s['cycles']}; "
                  f"{extra} free-running frames while the box stalled, {s['missed_deadlines']} missed deadlines)")
        check(fr["BOX_TRACE"]["frames"] == s["cycles"],
              f"mode {s['mode']}: BOX_TRACE every cycle (trace.enable, decimation 1): {fr['BOX_TRACE']['frames']}")
        check(s["e2e_bad"] == 0 and s["rx_unknown"] == 0, f"mode {s['mode']}: no bad frame counted by the box "
              f"(E2eBadTotal +{s['e2e_bad']}, RxUnknown +{s['rx_unknown']})")
        measure(f"mode {s['mode']}: {s['cycles']} cycles in {s['wall_s']:.1f} s, missed deadlines "
                f"+{s['missed_deadlines']}, max lateral force {s['max_lateral_N']:.2f} N, depth {s['depth_mm']:.1f} mm, "
                f"cut {s['cut_mm']:.0f} mm")
    rates_in(run, [s for s in segs if s["cycles"] > 0], a.period_us, a.route)
    ages(segs)
    # Operator requests: 3 frames each, same Seq, counter advancing; a new Seq per request.
    op = run.dec.get("OPERATOR_CMD")
    if check(op is not None and len(op) >= 18, f"OPERATOR_CMD frames ({0 if op is None else len(op)}, want 18: 6 "
             "requests x 3)"):
        seq = op.values["Seq"].astype(int)
        ctr = op.values["E2E_Counter"].astype(int)
        groups = [seq[i:i + 3] for i in range(0, len(seq) - len(seq) % 3, 3)]
        check(all(len(set(g)) == 1 for g in groups) and len(set(int(g[0]) for g in groups)) == len(groups),
              f"each request repeated 3 times with one Seq, a new Seq per request (Seq {[int(g[0]) for g in groups]})")
        check(all((ctr[i + 1] - ctr[i]) % 256 == 1 for i in range(len(ctr) - 1)),
              "the console's alive counter advances by 1 across frames and runs")
        # v2: one Session for the whole boot (BOX_STATUS page 1), and every
        # request the console made for it (ENGAGE = 1; DISENGAGE may carry any).
        p1 = run.status(page=1)
        sessions = sorted(set(p1["Session"].tolist())) if p1 is not None else []
        check(len(sessions) == 1 and sessions[0] != 0,
              f"BOX_STATUS page 1 carries one non-zero Session for the boot ({[hex(x) for x in sessions]}, "
              f"{0 if p1 is None else len(p1['Cycle'])} page-1 frames)")
        req = op.values["Request"].astype(int)
        sess = [(int(h) << 32) | int(lw) for lw, h in zip(op.values["SessionLo"], op.values["SessionHi"])]
        eng = [x for r_, x in zip(req, sess) if r_ == 1]
        check(len(eng) == 9 and len(sessions) == 1 and all(x == sessions[0] for x in eng),
              f"every ENGAGE frame carries the box's Session ({len(eng)} frames)")
    # The capture decoded by canmatrix itself: MASTER_CMD's wrench equals BOX_TRACE's FmX.. for the same Cycle.
    db = run.db
    cmd_by_cycle = {}
    d_cmd = run.dec["MASTER_CMD"]
    ser = run.log.series[busrun.IDS["MASTER_CMD"]]
    act = [(s["c_active"], s["c_end"]) for s in segs if s["cycles"] > 0]
    inside = lambda c: any(c0 <= c < c1 for c0, c1 in act)
    len_cmd = db.message("MASTER_CMD").length
    len_trace = db.message("BOX_TRACE").length
    for row in ser.data:
        v = db.decode_frame(busrun.IDS["MASTER_CMD"], bytes(row[:len_cmd]))
        if inside(v["Cycle"]):
            cmd_by_cycle[int(v["Cycle"])] = v
    pairs, max_df, max_dm, max_f = 0, 0.0, 0.0, 0.0
    tser = run.log.series.get(busrun.IDS["BOX_TRACE"])
    for row in (tser.data if tser is not None else []):
        v = db.decode_frame(busrun.IDS["BOX_TRACE"], bytes(row[:len_trace]))
        c = cmd_by_cycle.get(int(v["Cycle"]))
        if c is None:
            continue
        pairs += 1
        max_df = max(max_df, abs(c["Fx"] - v["FmX"]), abs(c["Fy"] - v["FmY"]), abs(c["Fz"] - v["FmZ"]))
        max_dm = max(max_dm, abs(c["Mz"] - v["MmZ"]))
        max_f = max(max_f, math.sqrt(c["Fx"] ** 2 + c["Fy"] ** 2 + c["Fz"] ** 2))
    n_act = sum(c1 - c0 for c0, c1 in act)
    check(pairs >= 0.99 * n_act, f"canmatrix decoded MASTER_CMD and BOX_TRACE of the same Cycle for {pairs} of "
          f"{n_act} ACTIVE cycles (DBC {os.path.relpath(a.dbc, REPO)})")
    check(max_df <= 1.0e-4 + 1e-9 and max_dm <= 1.0e-5 + 1e-9,
          f"MASTER_CMD wrench = BOX_TRACE FmX/FmY/FmZ/MmZ within quantization (max difference {max_df:.1e} N, "
          f"{max_dm:.1e} Nm; 1 LSB = 1e-4 N, 1e-5 Nm)")
    check(max_f > 0.1, f"the compared wrench is not trivially zero (max |f_m| {max_f:.2f} N)")
    # canlog's numpy bulk decode (used by every other check) against canmatrix, frame by frame
    worst = 0.0
    by_cycle = {int(c): i for i, c in enumerate(d_cmd.values["Cycle"])}
    for c, v in cmd_by_cycle.items():
        i = by_cycle.get(c)
        if i is not None:
            worst = max(worst, *(abs(v[k] - d_cmd.values[k][i]) for k in ("Fx", "Fy", "Fz", "Mz", "Enable")))
    check(len(cmd_by_cycle) > 0 and worst < 1e-9,
          f"canlog's bulk decode equals canmatrix's on {len(cmd_by_cycle)} MASTER_CMD frames (max difference {worst:.1e})")


# ----------------------------------------------------------------- watchdog

def load_events(path):
    ev = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            k, _, v = line.strip().partition(" ")
            if k:
                ev[k] = v
    return ev


def last_alive_cycle(run, node: str, before_us: int):
    """Cycle of the first command the box sent after the last state of `node`
    that appeared on the bus before `before_us`: the cycle whose input that state was."""
    st_name = "SLAVE_STATE" if node == "slave" else "MASTER_STATE"
    cmd_name = "SLAVE_CMD" if node == "slave" else "MASTER_CMD"
    t = run.times(st_name)
    t = t[t < before_us]
    if len(t) == 0:
        return None, None
    t_last = int(t.max())
    ct, cc = run.times(cmd_name), run.values(cmd_name, "Cycle")
    after = ct > t_last
    if not after.any():
        return None, t_last
    return int(cc[after][np.argmin(ct[after])]), t_last


def cmd_watchdog(a) -> None:
    run = busrun.Run(a.log, a.dbc)
    common(run, a.log, a.period_us)
    ev = load_events(a.events)
    st = run.status()
    T = math.ceil(a.timeout_ms * 1000 / a.period_us)
    cyc, t_st = st["Cycle"].astype(np.int64), st["t_us"]
    # --- absent in IDLE: engage refused, no fault
    for node, want in (("slave", "REFUSED_SLAVE_ABSENT"), ("master", "REFUSED_MASTER_ABSENT")):
        k = f"absent_{node}"
        if not check(k in ev, f"{node} absent in IDLE: the test recorded the console's answer"):
            continue
        r = json.loads(ev[k])
        check(r["state"] == "IDLE" and r["event"] == want and r["fault"] == "NONE",
              f"{node} absent in IDLE: engage refused with {r['event']} (want {want}), state {r['state']}, "
              f"fault {r['fault']}: nothing latched")
    # --- a node killed while ACTIVE
    results = {}
    for node, fault, cmd_name in (("slave", 3, "MASTER_CMD"), ("master", 2, "SLAVE_CMD")):
        k = f"kill_{node}_us"
        if not check(k in ev, f"{node} killed while ACTIVE (SIGKILL)"):
            continue
        t_kill = int(float(ev[k]) * 1e6)
        after = np.flatnonzero((t_st > t_kill) & (st["FaultCode"] > 0))
        if not check(len(after) > 0, f"{node} killed: the box reports a fault afterwards"):
            continue
        i = after[0]
        fc = int(st["FaultCycle"][i])
        name = run.name(busrun.IDS["BOX_STATUS"], "FaultCode", st["FaultCode"][i])
        check(int(st["FaultCode"][i]) == fault, f"{node} killed: FAULT {name} (sub-code {int(st['FaultSub'][i])})")
        c_alive, t_last = last_alive_cycle(run, node, int(t_st[i]))
        # Missed deadlines between: box periods that passed without a cycle (the loop skips them).
        j0 = np.flatnonzero(cyc <= c_alive)
        missed = int(st["MissedDeadlines"][i] - st["MissedDeadlines"][j0[-1]]) if len(j0) else 0
        cycles = fc - c_alive
        results[node] = cycles
        check(cycles <= T + 2 and cycles + missed >= T - 1,
              f"{node} killed: FaultCycle {fc} - {c_alive} (the cycle that read its last state) = {cycles} cycles "
              f"(+{missed} missed deadlines), timeout {a.timeout_ms} ms = {T} cycles: within [timeout, timeout + 2]")
        measure(f"{node} loss detected after {cycles} box cycles ({missed} missed deadlines in between; "
                f"timeout {T} cycles)")
        # every MASTER_CMD (and SLAVE_CMD) from the fault cycle on: safe
        end = int(float(ev.get(f"reset_{node}_us", "inf")) * 1e6) if ev.get(f"reset_{node}_us") else None
        for cname in ("MASTER_CMD", "SLAVE_CMD"):
            c = run.values(cname, "Cycle")
            t = run.times(cname)
            sel = (c >= fc) & ((t < end) if end else True)
            f = np.abs(np.stack([run.values(cname, s)[sel] for s in ("Fx", "Fy", "Fz", "Mz")]))
            en = run.values(cname, "Enable")[sel]
            check(sel.sum() > 10 and f.max() == 0.0 and en.max() == 0,
                  f"{node} killed: every {cname} from the fault cycle on has Enable = 0 and a zero wrench "
                  f"({int(sel.sum())} frames)")
    # --- reset through OPERATOR_CMD after each kill
    for node in ("slave", "master"):
        k = f"reset_{node}"
        if check(k in ev, f"reset after the {node} loss recorded"):
            r = json.loads(ev[k])
            check(r["state"] == "IDLE" and r["event"] == "RESET_ACCEPTED" and r["fault"] == "NONE",
                  f"reset through OPERATOR_CMD after the {node} came back: state {r['state']}, event {r['event']}")
    # --- the box stopped (SIGSTOP) while ACTIVE: both nodes go safe within their watchdog
    if check("stop_box_us" in ev and "cont_box_us" in ev, "box stopped with SIGSTOP while ACTIVE"):
        t0, t1 = int(float(ev["stop_box_us"]) * 1e6), int(float(ev["cont_box_us"]) * 1e6)
        P = a.period_us
        allowed = math.ceil(a.node_watchdog_ms * 1000 / P) + 2
        for node, cmd_name, st_name in (("master", "MASTER_CMD", "MASTER_STATE"), ("slave", "SLAVE_CMD", "SLAVE_STATE")):
            ct = run.times(cmd_name)
            last_cmd = ct[(ct >= t0 - 1_000_000) & (ct <= t1)]
            if not check(len(last_cmd) > 0, f"box stopped: {cmd_name} before the stop"):
                continue
            t_last = int(last_cmd.max())
            t = run.times(st_name)
            en = run.values(st_name, "Enabled")
            sel = (t > t_last) & (t < t1)
            ts, es = t[sel], en[sel]
            first_safe = np.flatnonzero(es == 0)
            still = int(first_safe[0]) if len(first_safe) else len(es)
            ok = len(first_safe) > 0 and still <= allowed
            check(ok, f"box stopped: the {node} reports Enabled = 0 after {still} of its own frames "
                  f"(at most ceil(watchdog / period) + 2 = {allowed} for its {a.node_watchdog_ms} ms watchdog)")
            if len(first_safe):
                measure(f"box stopped: {node} safe {(ts[first_safe[0]] - t_last) * 1e-3:.1f} ms after the last "
                        f"command (node watchdog {a.node_watchdog_ms} ms)")
            free = ts[ts > t_last + 2 * P]
            if len(free) > 2:
                fps = (len(free) - 1) / ((free[-1] - free[0]) * 1e-6)
                check(abs(fps * P / 1e6 - 1.0) <= 0.2, f"box stopped: the {node} keeps sending at its nominal "
                      f"period ({fps:.1f} frames/s, nominal {1e6 / P:.1f}, within 20 %)")
        # CONTROL_SPEC 7: after the stall the first cause is the stall itself (v1
        # judged the frames queued meanwhile first and said MASTER_E2E).
        after = np.flatnonzero((t_st > t1) & (st["FaultCode"] > 0))
        if check(len(after) > 0, "box resumed after SIGSTOP: it reports a fault (the stall is beyond overrun_max)"):
            i = after[0]
            name = run.name(busrun.IDS["BOX_STATUS"], "FaultCode", st["FaultCode"][i])
            check(name == "LOOP_OVERRUN", f"box resumed after SIGSTOP: first cause {name} sub-code "
                  f"{int(st['FaultSub'][i])} (want LOOP_OVERRUN: the missed deadlines, not the queued frames)")
    rr = busrun.rates(run, a.period_us)
    measure("rates over the whole log: " + ", ".join(f"{k} {v['fps']:.1f}/s" for k, v in rr.items()))
    segs = [busrun.segment_report(run, st, s) for s in busrun.engagements(st)]
    ages(segs, assert_exchange=False, note=" (with the cycles after each kill, where it grows to the timeout)")


# ----------------------------------------------------------------- bad frames

def cmd_badframes(a) -> None:
    run = busrun.Run(a.log, a.dbc)
    ev = load_events(a.events)
    steps = json.loads(ev["steps"])
    check(ev.get("keyed") == "yes", "the injector keyed the master link itself (KEY_HELLO_MASTER, KEY_SESSION "
          "adopted) once the real master was stopped")
    for s in steps:
        check(s["ok"], f"{s['what']}: E2eBadTotal {s['bad_before']} -> {s['bad_after']} (want +{s['want_bad']}), "
              f"RxUnknown {s['unknown_before']} -> {s['unknown_after']}, AuthBadMaster {s['auth_before']} -> "
              f"{s['auth_after']} (want +{s['want_auth']}), state {s['state']}, fault {s['fault']}")
    r = json.loads(ev["burst"])
    check(r["state"] == "FAULT" and r["fault"] == "SLAVE_E2E" and r["fault_sub"] == 2,
          f"a burst of {ev['burst_n']} bad-CRC SLAVE_STATE frames: FAULT {r['fault']} sub-code {r['fault_sub']} "
          f"(want SLAVE_E2E, 2 = CRC: more than e2e.bad_max of the last e2e.window frames)")
    check(ev.get("alive_after_garbage") == "yes", f"the box answers after {ev.get('garbage_n')} random frames on its "
          "IDs (never a crash)")
    check(ev.get("box_exit") == "0", f"the box exits 0 on SIGTERM after all that (exit {ev.get('box_exit')})")
    # The box's own frames verify (the injector's forgeries and garbage aside: states are not checked here).
    check_macs(run, ("MASTER_CMD", "SLAVE_CMD", "BOX_STATUS"))
    st = run.status()
    segs = []
    measure("rates over the whole log: " + ", ".join(f"{k} {v['fps']:.1f}/s" for k, v in busrun.rates(run, a.period_us).items()))
    if st is not None:
        measure(f"input age in IDLE (BOX_STATUS): master mean {np.nanmean(st['MasterAge']) * 1e3:.2f} ms (stopped for "
                f"the injections: saturates at 65.5 ms), slave mean {np.nanmean(st['SlaveAge']) * 1e3:.2f} ms, "
                f"max {np.nanmax(st['SlaveAge']) * 1e3:.2f} ms")
    del segs


# ----------------------------------------------------------------- handshake

def key_sessions(path: str) -> set:
    """{(link, key ID, Nonce, Session)} of the intact KEY_SESSION frames of a candump -L log whose MAC verifies
    under the link's TEST long-term key."""
    codec = v2.Codec()
    names = {0: "master", 1: "slave", 2: "console"}
    out = set()
    for _t, _i, d in raw_frames(busrun.Run(path, os.path.join(REPO, "config", "cutbox.dbc")), "KEY_SESSION", codec):
        v = codec.decode("KEY_SESSION", d)
        nonce = (int(v["NonceHi"]) << 32) | int(v["NonceLo"])
        link = names.get(int(v["Link"]))
        if link and codec.mac_ok("KEY_SESSION", d, v2.TEST_KEYS[link], nonce):
            out.add((link, int(v["KeyId"]), nonce, (int(v["SessionHi"]) << 32) | int(v["SessionLo"])))
    return out


def cmd_handshake(a) -> None:
    """cutbox-replay of the harness's recording (the daemon's own frames are not
    reproduced bit for bit: the daemon stepped at its monotonic clock, the
    replay at the kernel's receive times, and BOX_STATUS carries the loop's
    measured latencies): the recorded handshake frames and the same store are
    what makes the replayed box derive the daemon's keys."""
    rec = key_sessions(a.log)
    rep = key_sessions(a.replayed)
    check(len(rec) >= 2 and {x[0] for x in rec} >= {"master", "slave"},
          f"the recording holds the handshakes of both links ({len(rec)} KEY_SESSION answers: "
          f"{sorted({x[0] for x in rec})})")
    check(rec <= rep, f"cutbox-replay with the TEST keys answers every recorded KEY_HELLO as the daemon did: "
          f"{len(rec & rep)} of {len(rec)} recorded KEY_SESSION (link, key ID, Nonce, Session) reproduced "
          f"({len(rep - rec)} more)")
    run = busrun.Run(a.replayed, a.dbc)
    m = macs(run, ("MASTER_CMD", "SLAVE_CMD", "BOX_STATUS"))
    for name, (good, bad, unkeyed, nkeys) in m.items():
        check(good > 0 and bad == 0, f"replayed {name}: {good} verify under the keys derived from the handshakes "
              f"in the replay, {bad} do not ({unkeyed} with MAC 0 before the link was keyed)")
    st = run.status()
    present = int(np.sum(st["AbsentNodes"] == 0)) if st is not None else 0
    check(present > 0, f"the replayed box verified the recorded states: both nodes present in {present} of its "
          f"page-0 status frames")
    other = key_sessions(a.replayed_other)
    ro = busrun.Run(a.replayed_other, a.dbc)
    so = ro.status()
    present_o = int(np.sum(so["AbsentNodes"] == 0)) if so is not None else -1
    p1 = ro.status(page=1)
    auth = int(p1["AuthBadMaster"].max() + p1["AuthBadSlave"].max()) if p1 is not None and len(p1["Cycle"]) else -1
    check(not other and present_o == 0 and auth > 0,
          f"cutbox-replay with another store: no KEY_SESSION under the TEST keys ({len(other)}), no node ever present "
          f"({present_o} status frames), the recorded KEY_HELLO frames fail their MAC (AuthBad master + slave {auth})")


def main() -> int:
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("engage", "watchdog", "badframes", "handshake"))
    ap.add_argument("log")
    ap.add_argument("--dbc", default=os.path.join(REPO, "config", "cutbox.dbc"))
    ap.add_argument("--period-us", type=int, required=True)
    ap.add_argument("--route", default=os.environ.get("CUTBOX_VCAN_ROUTE", "?"))
    ap.add_argument("--timeout-ms", type=int, default=0)
    ap.add_argument("--node-watchdog-ms", type=int, default=0)
    ap.add_argument("--events", default=None)
    ap.add_argument("--replayed", default=None)
    ap.add_argument("--replayed-other", default=None)
    cutbox_version.add_version_argument(ap)
    a = ap.parse_args()
    global NAME
    NAME = f"bus_check {a.what}"
    {"engage": cmd_engage, "watchdog": cmd_watchdog, "badframes": cmd_badframes, "handshake": cmd_handshake}[a.what](a)
    if failures:
        print(f"{NAME}: {len(failures)} check(s) failed; first: {failures[0]}", file=sys.stderr)
        return 1
    print(f"{NAME}: all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
