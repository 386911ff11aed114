"""The monitor's page in headless Chromium, on a log being written (ctest
monitor_page): a U trial with BOX_TRACE (cutbox-trial, simulated time) is
written into a log line by line with its stamps moved to now, as
cutbox-record --follow writes a live bus; cutbox-monitor --follow serves the
page; tests/monitor/cdp.py drives Chromium. The writer stops at points the test
chooses, so each stage is seen without a timed assertion:

  IDLE      before the engage: IDLE, the nodes present, the trace on
  ACTIVE U  3 s of the cut: ACTIVE, mode U, points in all four plots
  FAULT     BOX_STATUS frames in FAULT(SLAVE_TIMEOUT, 1) with the slave absent:
            the fault and its sub-code in words, the event list, the state
            sequence IDLE -> ACTIVE/U -> FAULT; no error in the page's console.

The vcan session (ctest vcan_monitor) does the same against the real box.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
import unittest

import cdp
import monitor_fixtures as fx

from cutbox_analysis.canlog import parse_candump_line


class Writer(threading.Thread):
    """Writes lines into path, re-stamped to wall time, up to a chosen index."""

    def __init__(self, path: str, lines: list):
        super().__init__(daemon=True)
        self.path, self.lines = path, lines
        self.limit = 0
        self.pos = 0
        self.cv = threading.Condition()
        self.start()

    def release(self, upto: int):
        with self.cv:
            self.limit = min(upto, len(self.lines))
            self.cv.notify()

    def wait_written(self, upto: int, seconds: float = 60.0):
        end = time.monotonic() + seconds
        while self.pos < min(upto, len(self.lines)):
            if time.monotonic() > end:
                raise TimeoutError(f"the writer reached line {self.pos} of {upto}")
            time.sleep(0.02)

    def run(self):
        t_log0 = t_wall0 = None
        with open(self.path, "w") as fh:
            while self.pos < len(self.lines):
                with self.cv:
                    while self.pos >= self.limit:
                        self.cv.wait(0.1)
                        t_log0 = None  # a pause: the clock restarts from here
                line = self.lines[self.pos]
                f, _ = parse_candump_line(line)
                if f is not None:
                    t = f.t_us / 1e6
                    if t_log0 is None:
                        t_log0, t_wall0 = t, time.time()
                    wall = t_wall0 + (t - t_log0)
                    lag = wall - time.time()
                    if lag > 0.002:
                        fh.flush()
                        time.sleep(lag)
                    line = f"({wall:.6f}) " + line.split(") ", 1)[1]
                fh.write(line)
                self.pos += 1
                if self.pos % 50 == 0:
                    fh.flush()
            fh.flush()


class PageTest(unittest.TestCase):
    def test_idle_active_fault_as_a_person_sees_it(self):
        d = fx.tmpdir()
        shots = os.environ.get("CUTBOX_MONITOR_SHOTS", d)
        os.makedirs(shots, exist_ok=True)
        log = fx.trial_log(os.path.join(d, "u"), "U", "L", trace=True)
        with open(log) as fh:
            lines = fh.readlines()
        last = parse_candump_line(lines[-1])[0]
        tail = fx.fault_tail(last.t_us / 1e6, 1_000_000, n=60)
        engage_at = next(i for i, x in enumerate(lines) if " 120##" in x)  # OPERATOR_CMD
        active_at = engage_at + 5 * 700 + 3 * 5 * 1000  # ~0.7 s ALIGN/RAMP and 3 s of cut, 5 frames a cycle
        path = os.path.join(d, "bus.log")
        w = Writer(path, lines + tail)
        w.release(engage_at)
        url_file = os.path.join(d, "url")
        mon = subprocess.Popen([sys.executable, fx.MONITOR, "--follow", path, "--port", "0", "--url-file", url_file,
                                "--quiet", "--journal", "off"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            for _ in range(300):
                if os.path.exists(url_file) and os.path.getsize(url_file):
                    break
                time.sleep(0.05)
            with open(url_file) as fh:
                url = fh.read().strip()
            with cdp.Browser(width=1280, height=900) as br:
                page = br.open(url)
                page.wait_for("document.body.dataset.state === 'IDLE' && window.cutboxMonitor.lastStatus &&"
                              " window.cutboxMonitor.lastStatus.absent.length === 0", 30)
                page.screenshot(os.path.join(shots, "page-idle.png"))
                w.release(active_at)
                w.wait_written(active_at)
                page.wait_for("document.body.dataset.state === 'ACTIVE' && "
                              "document.getElementById('mode').textContent === 'U'", 30)
                page.wait_for("(p => p.fm_x > 50 && p.f_lat > 50 && p.d_tot_mm > 50 && p.yaw_err_deg > 50)"
                              "(window.cutboxMonitor.points)", 30)
                self.assertTrue(page.evaluate("document.getElementById('trace-note').hidden"),
                                "the trace note is hidden while BOX_TRACE arrives")
                self.assertGreater(page.evaluate("window.cutboxMonitor.latency.length"), 0)
                lat = page.evaluate("window.cutboxMonitor.latency")
                page.screenshot(os.path.join(shots, "page-active.png"))
                w.release(len(w.lines))
                page.wait_for("document.body.dataset.state === 'FAULT'", 60)
                fault, words = page.evaluate("[document.getElementById('fault').textContent, "
                                             "document.getElementById('fault-words').textContent]")
                self.assertEqual(fault, "SLAVE_TIMEOUT (1)")
                self.assertEqual(words, "silent while armed")
                self.assertEqual(page.evaluate("document.querySelector('#node-slave .present').textContent"),
                                 "ABSENT")
                items = page.evaluate("Array.from(document.querySelectorAll('#events li')).map(li => li.textContent)")
                self.assertTrue(any("FAULT SLAVE_TIMEOUT: silent while armed" in x for x in items), items)
                states = page.evaluate("window.cutboxMonitor.states")
                self.assertEqual(states, ["IDLE/NONE", "ENGAGE/U", "ACTIVE/U", "FAULT/U"])
                page.screenshot(os.path.join(shots, "page-fault.png"))
                errs = [m for m in page.console_messages() if m.get("level") in ("error", "exception")]
                self.assertEqual(errs, [])
                for name in ("page-idle.png", "page-active.png", "page-fault.png"):
                    with open(os.path.join(shots, name), "rb") as fh:
                        self.assertEqual(fh.read(8), b"\x89PNG\r\n\x1a\n")
                print(f"monitor_page: frame to screen on a followed log: median "
                      f"{1000 * sorted(lat)[len(lat) // 2]:.0f} ms over {len(lat)} draws", flush=True)
        finally:
            mon.terminate()
            _, err = mon.communicate(timeout=10)
            self.assertEqual(mon.returncode, 0, err)
        if shots != d:
            shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    unittest.main()
