#!/usr/bin/python3
"""cutbox-monitor live on SocketCAN with requests on, INSIDE the vcan harness
(called by tests/vcan/monitor_guest.sh after the box latched FAULT with the
slave killed, and the slave simulator restarted):

1. The box's missed deadlines over a window without the monitor (cutbox-console
   status before and after), then the monitor started on the interfaces
   (--allow-requests, its own console ID 3) with one client on its event
   stream, and the same window again: both counts and the monitor's CPU use
   (utime + stime of /proc/PID/stat over wall time) are printed as measures.
2. Who may use the API: no token 401, a wrong token 401, a foreign Host 421, a
   foreign Origin 403, a POST without Origin 403, a bad body 400: the box sees
   none of them (its console Seq unchanged).
3. Through the page's endpoint: reset (FAULT -> IDLE), engage U (ACTIVE, mode
   U, read by cutbox-console as well), disengage (IDLE); the monitor's events
   (JSON Lines) hold the reset and both state changes.
Exit 1 when a check failed.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import subprocess
import sys
import threading
import time

import v2frames as v2

HERE = os.path.dirname(os.path.realpath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "monitor"))
import procs  # noqa: E402

R = v2.Report("monitor_requests")
MONITOR = os.path.join(HERE, "..", "..", "host_tools", "monitor", "cutbox-monitor")


def status(bin_dir: str, state_file: str) -> dict | None:
    r = subprocess.run([os.path.join(bin_dir, "cutbox-console"), "--if", "vcan0", "--state-file", state_file, "status",
                        "--json", "--timeout", "20"], capture_output=True, text=True, check=False)
    try:
        return json.loads(r.stdout)
    except ValueError:
        return None


class Api:
    def __init__(self, url: str):
        self.port = int(url.split(":")[2].split("/")[0])
        self.token = url.split("token=")[1]

    def call(self, method: str, path: str, body=None, headers=None, token=True):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        h = {"Host": f"127.0.0.1:{self.port}"}
        if method == "POST":
            h["Origin"] = f"http://127.0.0.1:{self.port}"
            if token:
                h["X-Cutbox-Token"] = self.token
        h.update(headers or {})
        h = {k: v for k, v in h.items() if v is not None}
        if method == "GET" and token:
            path += ("&" if "?" in path else "?") + "token=" + self.token
        data = json.dumps(body).encode() if isinstance(body, dict) else body
        c.request(method, path, body=data, headers=h)
        r = c.getresponse()
        out = r.read()
        c.close()
        try:
            return r.status, json.loads(out)
        except ValueError:
            return r.status, out

    def state(self) -> dict:
        return self.call("GET", "/api/state")[1]

    def wait_state(self, want: str, seconds: float = 60.0) -> dict:
        end = time.monotonic() + seconds
        s = {}
        while time.monotonic() < end:
            s = self.state()
            if s.get("state") == want:
                return s
            time.sleep(0.2)
        return s


def sse_client(api: Api, stop: threading.Event, got: list):
    c = http.client.HTTPConnection("127.0.0.1", api.port, timeout=30)
    c.request("GET", f"/events?token={api.token}", headers={"Host": f"127.0.0.1:{api.port}"})
    r = c.getresponse()
    while not stop.is_set():
        line = r.fp.readline()
        if not line:
            break
        if line.startswith(b"data: "):
            got.append(len(line))
    c.close()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--dir", required=True)
    ap.add_argument("--ifaces", required=True)
    ap.add_argument("--period-us", type=int, required=True)
    ap.add_argument("--window-s", type=float, default=10.0)
    a = ap.parse_args()
    st_file = os.path.join(a.dir, "requests.console.state")

    # 1. missed deadlines without, then with the monitor
    s0 = status(a.bin, st_file)
    time.sleep(a.window_s)
    s1 = status(a.bin, st_file)
    if not R.check(s0 is not None and s1 is not None, "the box's status read before and after the first window"):
        return 1
    url_file = os.path.join(a.dir, "guest.url")
    events = os.path.join(a.dir, "guest.events.jsonl")
    argv = [MONITOR, "--port", "0", "--url-file", url_file, "--events", events, "--quiet", "--allow-requests",
            "--console-id", "3", "--console-bin", os.path.join(a.bin, "cutbox-console")]
    for i in a.ifaces.split(","):
        argv += ["--if", i]
    mon = subprocess.Popen(argv, stdout=open(os.path.join(a.dir, "guest.monitor.out"), "w"), stderr=subprocess.STDOUT)
    try:
        for _ in range(300):
            if os.path.exists(url_file) and os.path.getsize(url_file) > 0:
                break
            time.sleep(0.1)
        api = Api(open(url_file).read().strip())
        stop, got = threading.Event(), []
        t = threading.Thread(target=sse_client, args=(api, stop, got), daemon=True)
        t.start()
        time.sleep(1.0)
        s2, c0, w0 = status(a.bin, st_file), procs.cpu_s(mon.pid), time.monotonic()
        time.sleep(a.window_s)
        s3, c1, w1 = status(a.bin, st_file), procs.cpu_s(mon.pid), time.monotonic()
        without = s1["missed_deadlines"] - s0["missed_deadlines"]
        with_mon = s3["missed_deadlines"] - s2["missed_deadlines"]
        cyc_without = (s1["cycle"] - s0["cycle"]) & 0xFFFFFFFF
        cyc_with = (s3["cycle"] - s2["cycle"]) & 0xFFFFFFFF
        R.check(len(got) > 0, f"the event stream delivered {len(got)} messages in the window")
        R.measure(f"missed deadlines: {without} in {cyc_without} cycles without the monitor, {with_mon} in "
                  f"{cyc_with} cycles with it (live on {a.ifaces}, one stream client; period {a.period_us} us)")
        R.measure(f"monitor CPU: {c1 - c0:.2f} s in {w1 - w0:.1f} s wall = {100 * (c1 - c0) / (w1 - w0):.1f} % of "
                  f"one CPU, live at the period of {a.period_us} us, {len(got) / (w1 - w0):.1f} stream messages/s")
        snap = api.state()
        R.check(snap.get("state") == "FAULT" and snap.get("fault") == "SLAVE_TIMEOUT",
                f"the live monitor reads the latched fault: {snap.get('state')} {snap.get('fault')} "
                f"({snap.get('fault_words')})")

        # 2. who may use the API
        seq0 = (status(a.bin, st_file) or {}).get("console_seqs")
        checks = [
            ("GET /api/state without the token", api.call("GET", "/api/state", token=False), 401),
            ("GET /api/state with a wrong token", api.call("GET", "/api/state?token=wrong", token=False), 401),
            ("GET /metrics with a foreign Host", api.call("GET", "/metrics", headers={"Host": "evil.example:80"},
                                                          token=False), 421),
            ("POST reset from a foreign Origin", api.call("POST", "/api/request", {"action": "reset"},
                                                          headers={"Origin": "http://evil.example"}), 403),
            ("POST reset without an Origin", api.call("POST", "/api/request", {"action": "reset"},
                                                      headers={"Origin": None}), 403),
            ("POST reset without the token", api.call("POST", "/api/request", {"action": "reset"}, token=False), 401),
            ("POST engage without a mode", api.call("POST", "/api/request", {"action": "engage"}), 400),
            ("POST a body that is not JSON", api.call("POST", "/api/request", b"reset"), 400),
        ]
        for what, (code, _), want in checks:
            R.check(code == want, f"{what}: HTTP {code} (want {want})")
        seq1 = (status(a.bin, st_file) or {}).get("console_seqs")
        R.check(seq0 == seq1, f"none of them reached the box: console Seq {seq0} -> {seq1}")
        R.check(api.state().get("state") == "FAULT", "the box is still in FAULT after the refused requests")

        # 3. requests through the page's endpoint
        code, out = api.call("POST", "/api/request", {"action": "reset"})
        rc = out.get("exit") if isinstance(out, dict) else out
        R.check(code == 200, f"POST reset: HTTP {code}, cutbox-console exit {rc}")
        s = api.wait_state("IDLE")
        R.check(s.get("state") == "IDLE", f"after the reset the monitor reads {s.get('state')}")
        code, out = api.call("POST", "/api/request", {"action": "engage", "mode": "U"})
        R.check(code == 200, f"POST engage U: HTTP {code}")
        s = api.wait_state("ACTIVE")
        R.check(s.get("state") == "ACTIVE" and s.get("mode") == "U", f"engaged: {s.get('state')} mode {s.get('mode')}")
        c = status(a.bin, st_file) or {}
        R.check(c.get("state") == "ACTIVE", f"cutbox-console reads the same: {c.get('state')}")
        code, out = api.call("POST", "/api/request", {"action": "disengage"})
        R.check(code == 200, f"POST disengage: HTTP {code}")
        s = api.wait_state("IDLE")
        R.check(s.get("state") == "IDLE", f"disengaged: {s.get('state')}")
        time.sleep(0.5)
        stop.set()
    finally:
        rc = procs.stop(mon)
    R.check(rc == 0, f"the monitor exited {rc} on SIGTERM")
    evs = procs.read_jsonl(events)
    texts = [e["text"] for e in evs]
    R.check(any(e["kind"] == "reset" for e in evs), "the events hold the reset")
    R.check(any("-> ACTIVE (U)" in x for x in texts) and any("ACTIVE -> IDLE" in x for x in texts),
            f"the events hold ACTIVE (U) and back to IDLE ({len(evs)} events)")
    return R.done()


if __name__ == "__main__":
    sys.exit(main())
