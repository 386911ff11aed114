#!/usr/bin/python3
"""vcan_monitor: the monitor and its page in a vcan session, as a person sees them.

Runs on the HOST. The bus lives in the harness (host_tools/with-vcan: natively
or inside user-mode-linux), driven by tests/vcan/monitor_guest.sh: the box with
BOX_TRACE on, both simulators, and cutbox-record --follow writing the bus into
a log the host can read. Here, as the issue's user-mode-linux route has it,
cutbox-monitor follows that log and a headless Chromium (tests/monitor/cdp.py,
Debian's chromium) loads its page. Checked from the DOM, with a screenshot at
each stage (kept in --shots DIR):

  IDLE      the page shows IDLE, both nodes present, the trace on;
  ACTIVE U  after the guest's engage: ACTIVE, mode U; the four plots received
            points (feedback force, lateral force, d_tot, yaw error);
  FAULT     after the guest killed the slave: FAULT, SLAVE_TIMEOUT with its
            sub-code in words; the page's state sequence went IDLE -> ACTIVE/U
            -> FAULT; its event list names the fault.

/metrics is parsed by python3-prometheus-client's parser; the events are read
back from the journal where there is one (journalctl), else from the monitor's
JSON Lines. Measured and printed: page updates per second, frame-to-screen
latency (the newest frame's kernel receive time to the page's draw, p50/p95),
the monitor's CPU use, and the box's missed deadlines in equal windows before
and after the monitor and the browser started. The guest then runs
tests/vcan/monitor_requests.py (the monitor live on SocketCAN with requests).
Exit 1 when a check failed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.realpath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tests", "monitor"))
sys.path.insert(0, os.path.join(ROOT, "host_tools", "monitor"))
sys.path.insert(0, os.path.join(ROOT, "host_tools", "analysis"))

import cdp  # noqa: E402
import procs  # noqa: E402
import v2frames as v2  # noqa: E402
from cutbox_analysis.canlog import Database, parse_candump_line  # noqa: E402
from cutbox_monitor import decode  # noqa: E402
from prometheus_client.parser import text_string_to_metric_families  # noqa: E402

R = v2.Report("monitor_test")
MONITOR = os.path.join(ROOT, "host_tools", "monitor", "cutbox-monitor")


def wait_file(path: str, seconds: float, guest: subprocess.Popen, d: str) -> str:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if os.path.exists(path):
            return open(path).read().strip()
        if os.path.exists(os.path.join(d, "stage.failed")):
            raise RuntimeError("the guest failed: " + open(os.path.join(d, "stage.failed")).read().strip())
        if guest.poll() is not None:
            raise RuntimeError(f"the guest exited {guest.returncode} before {os.path.basename(path)}")
        time.sleep(0.1)
    raise RuntimeError(f"no {os.path.basename(path)} after {seconds:.0f} s")


def go(d: str, name: str):
    open(os.path.join(d, "go." + name), "w").close()


def missed_between(log: str, t0: float, t1: float) -> tuple:
    """(missed deadlines, cycles) the box reported between wall times t0 and t1 (BOX_STATUS page 0 in the log)."""
    db = Database(os.path.join(ROOT, "config", "cutbox.dbc"))
    dec = decode.Decoder(db)
    sid = db.message("BOX_STATUS").can_id
    first = last = None
    with open(log) as fh:
        for line in fh:
            f, _ = parse_candump_line(line)
            if f is None or f.can_id != sid or not t0 <= f.t_us / 1e6 <= t1:
                continue
            _, verdict, v = dec.decode(f.iface, sid, f.data)
            if verdict != "good" or int(v.get("Page", 0)) != 0:
                continue
            first = first or v
            last = v
    if first is None:
        return None, None
    return int(last["MissedDeadlines"]) - int(first["MissedDeadlines"]), (int(last["Cycle"]) - int(first["Cycle"])) \
        & 0xFFFFFFFF


def metrics(url: str) -> dict:
    import urllib.request
    base = url.split("/?")[0]
    with urllib.request.urlopen(base + "/metrics", timeout=10) as r:
        body = r.read().decode()
    out = {}
    for fam in text_string_to_metric_families(body):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def pctl(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def session(a, d: str, guest: subprocess.Popen):
    ready = wait_file(os.path.join(d, "stage.ready"), 600, guest, d)
    R.log(f"guest ready: {ready}")
    log = os.path.join(d, "bus.log")
    t_a0 = time.time()
    time.sleep(a.window_s)
    t_a1 = time.time()
    url_file = os.path.join(d, "host.url")
    events = os.path.join(d, "host.events.jsonl")
    # Niced as the unit runs it, and the browser more: on this 2-core machine they share
    # the CPUs with the guest, whose missed deadlines are measured.
    mon = subprocess.Popen(["nice", "-n", "10", MONITOR, "--follow", log, "--port", "0", "--url-file", url_file,
                            "--events", events, "--quiet"], stdout=open(os.path.join(d, "host.monitor.out"), "w"),
                           stderr=subprocess.STDOUT)
    try:
        wait_file(url_file, 30, guest, d)
        url = open(url_file).read().strip()
        with cdp.Browser(width=1280, height=900, nice=19) as br:
            page = br.open(url)
            c0, w0 = procs.cpu_s(mon.pid), time.monotonic()
            t_b0 = time.time()
            idle = ("document.body.dataset.state === 'IDLE' && window.cutboxMonitor.lastStatus && "
                    "window.cutboxMonitor.lastStatus.absent.length === 0 && window.cutboxMonitor.lastStatus.trace_on")
            overrun = "(s => s && s.state === 'FAULT' && s.fault === 'LOOP_OVERRUN')(window.cutboxMonitor.lastStatus)"
            shown = False
            for attempt in range(1, 4):
                try:
                    got = page.wait_for(f"({idle}) ? 'idle' : ({overrun}) ? 'overrun' : false", 60)
                except TimeoutError as e:
                    R.check(False, f"the page never showed IDLE with both nodes and the trace: {e}")
                    break
                if got == "idle":
                    shown = R.check(True, "the page shows IDLE, both nodes present, BOX_TRACE on")
                    break
                # A loaded host made the guest miss deadlines: the box's own safe reaction,
                # shown as such; the guest resets it (as monitor_guest.sh does before an engage).
                R.log(f"the page shows FAULT LOOP_OVERRUN (attempt {attempt}): the guest resets the box")
                go(d, f"reset{attempt}")
                wait_file(os.path.join(d, f"stage.reset{attempt}"), 120, guest, d)
            if not shown:
                R.check(False, "the page showed IDLE within 3 attempts")
            time.sleep(max(0.0, a.window_s - (time.time() - t_b0)))
            t_b1 = time.time()
            page.screenshot(os.path.join(a.shots, "monitor-idle.png"))
            c1, w1 = procs.cpu_s(mon.pid), time.monotonic()

            go(d, "engage")
            R.log(f"guest engaged: {wait_file(os.path.join(d, 'stage.active'), 300, guest, d)}")
            try:
                page.wait_for("document.body.dataset.state === 'ACTIVE' && "
                              "document.getElementById('mode').textContent === 'U'", 30)
                R.check(True, "after the engage the page shows ACTIVE, mode U")
            except TimeoutError as e:
                R.check(False, f"the page never showed ACTIVE U: {e}")
            time.sleep(a.active_s)
            pts = page.evaluate("window.cutboxMonitor.points")
            R.check(all(pts.get(k, 0) > 10 for k in ("fm_x", "f_lat", "d_tot_mm", "yaw_err_deg")),
                    f"the four plots received points: {pts}")
            page.screenshot(os.path.join(a.shots, "monitor-active.png"))
            lat = page.evaluate("window.cutboxMonitor.latency")
            upd = page.evaluate("[window.cutboxMonitor.updates, (performance.now() - "
                                "window.cutboxMonitor.firstUpdateAt) / 1000, window.cutboxMonitor.draws]")

            go(d, "kill")
            fault = wait_file(os.path.join(d, "stage.fault"), 120, guest, d)
            try:
                page.wait_for("document.body.dataset.state === 'FAULT'", 30)
            except TimeoutError as e:
                R.check(False, f"the page never showed FAULT: {e}")
            time.sleep(0.5)
            shown = page.evaluate("[document.getElementById('fault').textContent, "
                                  "document.getElementById('fault-words').textContent]")
            R.check(fault == "SLAVE_TIMEOUT" and shown[0].startswith("SLAVE_TIMEOUT") and
                    "silent while armed" in shown[1],
                    f"the page shows the guest's fault ({fault}) in words: {shown[0]!r}, {shown[1]!r}")
            states = page.evaluate("window.cutboxMonitor.states")
            # The last three distinct states shown: IDLE, ACTIVE in U, FAULT (an earlier LOOP_OVERRUN
            # and its reset, which the guest reports in stage.active, may come before).
            got = [s if s.startswith("ACTIVE") else s.split("/")[0] for s in states
                   if s.split("/")[0] in ("IDLE", "ACTIVE", "FAULT")]
            dedup = [x for i, x in enumerate(got) if i == 0 or got[i - 1] != x]
            R.check(dedup[-3:] == ["IDLE", "ACTIVE/U", "FAULT"],
                    f"the page's state sequence: {states} (ends IDLE -> ACTIVE/U -> FAULT)")
            items = page.evaluate("Array.from(document.querySelectorAll('#events li')).map(li => li.textContent)")
            R.check(any("FAULT SLAVE_TIMEOUT" in x for x in items) and any("-> ACTIVE (U)" in x for x in items),
                    f"the page's event list names the engage and the fault ({len(items)} events)")
            page.screenshot(os.path.join(a.shots, "monitor-fault.png"))
            errs = [m for m in page.console_messages() if m.get("level") in ("error", "exception")]
            R.check(not errs, f"the page logged no errors: {errs[:3]}")
            m = metrics(url)
            R.check(m.get(("cutbox_box_state", (("state", "FAULT"),))) == 1.0,
                    "/metrics (Prometheus parser): cutbox_box_state{state=FAULT} 1")
            R.check(m.get(("cutbox_faults_total", (("fault", "SLAVE_TIMEOUT"),)), 0) >= 1,
                    "/metrics: cutbox_faults_total{fault=SLAVE_TIMEOUT} >= 1")
            good = m.get(("cutbox_frames_total", (("node", "slave"), ("result", "good"))), 0)
            R.check(good > 100, f"/metrics: {good:.0f} good SLAVE_STATE frames counted")
            R.check(m.get(("cutbox_input_age_seconds_count", (("node", "master"),)), 0) > 0,
                    "/metrics: the input-age histogram has samples")
    finally:
        procs.stop(mon)
    evs = procs.read_jsonl(events)
    if shutil.which("journalctl") and os.path.exists("/run/systemd/journal/socket"):
        r = subprocess.run(["journalctl", "-o", "json", "SYSLOG_IDENTIFIER=cutbox-monitor", "--since", "-10min"],
                           capture_output=True, text=True, check=False)
        jr = [json.loads(x) for x in r.stdout.splitlines() if x.strip()]
        R.check(any(e.get("CUTBOX_FAULT") == "SLAVE_TIMEOUT" for e in jr), "journalctl shows the fault's entry")
    else:
        R.log("no journal on this machine: the events are checked in the monitor's JSON Lines")
    kinds = [e["kind"] for e in evs]
    R.check("fault" in kinds and any(e["fault"] == "SLAVE_TIMEOUT" and e["subcode"] == 1 for e in evs),
            f"the monitor's events hold FAULT SLAVE_TIMEOUT, sub-code 1 with its fields ({len(evs)} events)")
    R.check(all({"state", "fault", "subcode", "cycle"} <= set(e) for e in evs),
            "every event carries state, fault, sub-code and cycle")

    wa, ca = missed_between(log, t_a0, t_a1)
    wb, cb = missed_between(log, t_b0, t_b1)
    R.measure(f"box missed deadlines: {wa} in {ca} cycles before the monitor, {wb} in {cb} cycles with the monitor "
              f"following and the page open ({ready})")
    R.measure(f"host monitor CPU (following the log, one page open): {c1 - c0:.2f} s in {w1 - w0:.1f} s = "
              f"{100 * (c1 - c0) / (w1 - w0):.1f} % of one CPU")
    if upd[1] > 0:
        R.measure(f"page: {upd[0]} updates in {upd[1]:.1f} s = {upd[0] / upd[1]:.1f}/s, {upd[2]} draws")
    if lat:
        R.measure(f"frame to screen (kernel receive time of the newest frame to the page's draw; through "
                  f"cutbox-record --follow and the log): p50 {1000 * pctl(lat, 0.5):.0f} ms, p95 "
                  f"{1000 * pctl(lat, 0.95):.0f} ms, max {1000 * max(lat):.0f} ms over {len(lat)} draws")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shots", help="keep the screenshots here (default: the run directory)")
    ap.add_argument("--window-s", type=float, default=8.0, help="each missed-deadline window")
    ap.add_argument("--active-s", type=float, default=6.0, help="seconds in ACTIVE before the kill")
    ap.add_argument("--keep", action="store_true", help="keep the run directory")
    a = ap.parse_args()
    parent = os.path.join(os.environ.get("TMPDIR", "/tmp"), "cutbox-vcan-tests")
    os.makedirs(parent, exist_ok=True)
    d = tempfile.mkdtemp(prefix="monitor.", dir=parent)
    a.shots = a.shots or d
    os.makedirs(a.shots, exist_ok=True)
    env = dict(os.environ)
    guest = subprocess.Popen([os.path.join(ROOT, "host_tools", "with-vcan"), "--timeout", "900", "--",
                              os.path.join(HERE, "monitor_guest.sh"), d], env=env)
    ok = True
    try:
        session(a, d, guest)
        wait_file(os.path.join(d, "stage.requests"), 300, guest, d)
        go(d, "done")
        rc = guest.wait(timeout=300)
        R.check(rc == 0, f"the guest side exited {rc}")
    except (RuntimeError, TimeoutError, OSError) as e:
        ok = R.check(False, str(e))
    finally:
        go(d, "engage"), go(d, "kill"), go(d, "done")
        if guest.poll() is None:
            try:
                guest.wait(timeout=120)
            except subprocess.TimeoutExpired:
                guest.kill()
    rc = R.done()
    if rc == 0 and ok and not a.keep:
        shutil.rmtree(d, ignore_errors=True)
    else:
        print(f"monitor_test: run directory kept: {d}", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
