"""Tests of the daemon's command line and life cycle (rtos_shim/cutbox_main.cc),
on the host, without a CAN bus: --null-port runs the real loop over in-process
ports. Nothing here asserts a duration.

Run with /usr/bin/python3 -m unittest -v cutbox_daemon_test (from tests/tools).
The binary is $CUTBOX_BIN_DIR/cutbox (default: build/bin of this repository).
"""

import json
import os
import pathlib
import signal
import socket
import subprocess
import tempfile
import tomllib
import time
import unittest

REPO = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
CUTBOX = str(BIN_DIR / "cutbox")
# --priority 0: the tests must not compete with real-time work on the machine.
QUIET = ["--priority", "0"]


def assert_not_engaged(test, box):
    """IDLE, or FAULT(LOOP_OVERRUN) when a loaded machine stalled the loop for
    more than overrun_max deadlines: never ENGAGE or ACTIVE."""
    test.assertIn(box["state"], ("IDLE", "FAULT"), box)
    if box["state"] == "FAULT":
        test.assertEqual(box["fault"], 15, box)


def run(args, timeout=120):
    p = subprocess.run([CUTBOX, *args], capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


class Usage(unittest.TestCase):
    def assert_usage(self, args, needle):
        rc, out, err = run(args)
        self.assertEqual(rc, 2, err)
        self.assertIn("usage: cutbox", err)
        self.assertIn(needle, err)
        self.assertEqual(out, "")

    def test_bad_flags_exit_2_with_usage(self):
        self.assert_usage([], "--master-if and --slave-if are required")
        self.assert_usage(["--bogus"], "unknown argument '--bogus'")
        self.assert_usage(["--null-port", "--cycles"], "--cycles needs a value")
        self.assert_usage(["--null-port", "--cycles", "0"], "--cycles wants a positive number")
        self.assert_usage(["--null-port", "--priority", "99"], "reserved for the kernel")
        self.assert_usage(["--null-port", "--priority", "high"], "--priority wants 0..98")
        self.assert_usage(["--null-port", "--cpu", "-1"], "--cpu wants a CPU number")
        self.assert_usage(["--null-port", "--params", "a.toml", "--store", "b.store"], "exclude each other")

    def test_help_exits_0(self):
        rc, out, _ = run(["--help"])
        self.assertEqual(rc, 0)
        self.assertIn("usage: cutbox", out)


class StartUp(unittest.TestCase):
    def test_bad_parameter_source_prints_every_error_and_exits_1(self):
        with tempfile.TemporaryDirectory() as d:
            src = pathlib.Path(d) / "bad.toml"
            src.write_text("[loop]\nperiod_us = 5\n[gains]\nK_x = -3\n")
            rc, out, err = run(["--null-port", "--params", str(src), *QUIET])
        self.assertEqual(rc, 1)
        self.assertIn("bad.toml:2: loop.period_us = 5 is out of range", err)
        self.assertIn("bad.toml:4: gains.K_x = -3 is out of range", err)
        self.assertNotIn("running", out)

    def test_missing_interface_is_named_and_exits_1(self):
        rc, out, err = run(["--master-if", "cbxnone0", "--slave-if", "cbxnone1", *QUIET])
        self.assertEqual(rc, 1)
        self.assertIn("cbxnone0", err)
        # No CAN in this kernel: EAFNOSUPPORT; with CAN: the interface does not exist.
        self.assertTrue("EAFNOSUPPORT" in err or "no such interface" in err, err)
        self.assertNotIn("running", out)


class Runs(unittest.TestCase):
    def run_json(self, extra):
        with tempfile.TemporaryDirectory() as d:
            stats = pathlib.Path(d) / "stats.json"
            rc, out, err = run(["--null-port", "--stats-json", str(stats), *QUIET, *extra])
            self.assertEqual(rc, 0, err)
            return json.loads(stats.read_text()), out, err

    def test_cycle_limit_ends_idle_with_safe_commands_and_statistics(self):
        s, out, _ = self.run_json(["--cycles", "40"])
        self.assertEqual(s["cycles"], 40)
        self.assertEqual(s["period_us"], 1000)
        self.assertEqual(s["end"], "cycle limit")
        assert_not_engaged(self, s["box"])  # never engaged by itself
        self.assertTrue(s["loop"]["final_sent"])
        self.assertEqual(s["wake_latency_us"]["count"], 40)
        self.assertEqual(sum(n for _, n in s["wake_latency_us"]["histogram"]) + s["wake_latency_us"]["overflow"], 40)
        self.assertLessEqual(s["wake_latency_us"]["min"], s["wake_latency_us"]["p99"])
        self.assertLessEqual(s["wake_latency_us"]["p99"], s["wake_latency_us"]["max"])
        self.assertEqual([p["name"] for p in s["ports"]], ["null-master", "null-slave"])
        self.assertIn("PREEMPT_RT", out)
        self.assertIn("wake-up latency:", out)

    def test_shared_interface_is_one_port(self):
        s, out, _ = self.run_json(["--cycles", "5", "--master-if", "bus0", "--slave-if", "bus0"])
        self.assertEqual([p["name"] for p in s["ports"]], ["bus0"])
        self.assertIn("one shared bus", out)

    def test_period_comes_from_the_parameters(self):
        s, _, _ = self.run_json(["--cycles", "3", "--params", str(REPO / "config" / "profiles" / "emulator.toml")])
        profile = tomllib.loads((REPO / "config" / "profiles" / "emulator.toml").read_text())
        self.assertEqual(s["period_us"], profile["loop"]["period_us"])
        self.assertNotEqual(s["period_us"], 1000, "the profile's period, not the default")

    def test_store_that_does_not_boot_runs_in_fault(self):
        with tempfile.TemporaryDirectory() as d:
            s, _, err = self.run_json(["--cycles", "5", "--store", str(pathlib.Path(d) / "none.store")])
        self.assertEqual(s["box"]["state"], "FAULT")
        self.assertEqual(s["box"]["fault"], 1)  # PARAM_INVALID
        self.assertIn("stays in FAULT(PARAM_INVALID)", err)

    def test_sigterm_stops_cleanly_with_exit_0(self):
        with tempfile.TemporaryDirectory() as d:
            stats = pathlib.Path(d) / "stats.json"
            p = subprocess.Popen([CUTBOX, "--null-port", "--stats-json", str(stats), *QUIET],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                line = ""
                while "running" not in line:
                    line = p.stdout.readline()
                    self.assertNotEqual(line, "", "the daemon ended before it ran")
                time.sleep(0.2)  # let it cycle (any number of cycles will do)
                p.send_signal(signal.SIGTERM)
                out, err = p.communicate(timeout=60)
            finally:
                if p.poll() is None:
                    p.kill()
                    p.wait()
            self.assertEqual(p.returncode, 0, err)
            self.assertIn("stopped (signal SIGTERM)", out)
            s = json.loads(stats.read_text())
        self.assertEqual(s["end"], "signal SIGTERM")
        self.assertTrue(s["loop"]["final_sent"])
        assert_not_engaged(self, s["box"])

    def test_systemd_notifications_ready_watchdog_stopping(self):
        # The manager's side of Type=notify: an abstract AF_UNIX datagram socket.
        name = f"cutbox-daemon-test-{os.getpid()}"
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        sock.bind("\0" + name)
        sock.settimeout(30)
        env = dict(os.environ, NOTIFY_SOCKET="@" + name, WATCHDOG_USEC="20000")  # ping every 10 ms
        msgs = []
        try:
            # Read while it runs, as systemd does: a datagram queue holds only ~10.
            stats = tempfile.NamedTemporaryFile(suffix=".json", delete=False)
            stats.close()
            p = subprocess.Popen([CUTBOX, "--null-port", "--cycles", "100", "--stats-json", stats.name, *QUIET], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            sock.settimeout(0.2)
            while p.poll() is None or not msgs or msgs[-1] != "STOPPING=1":
                try:
                    msgs.append(sock.recv(256).decode())
                except socket.timeout:
                    if p.poll() is not None:
                        break
            out, err = p.communicate(timeout=60)
            self.assertEqual(p.returncode, 0, err)
            self.assertIn("WATCHDOG=1 every 10 ms", out)
            s = json.loads(pathlib.Path(stats.name).read_text())
        finally:
            sock.close()
            os.unlink(stats.name)
        self.assertEqual(msgs[0], "READY=1")
        self.assertEqual(msgs[-1], "STOPPING=1")
        pings = msgs[1:-1]
        self.assertTrue(pings and all(m == "WATCHDOG=1" for m in pings), msgs)
        # At most one ping per 10 ms of loop time; the loop's time line spans its
        # cycles and the deadlines it skipped (a loaded machine stalls it).
        span_ms = (s["cycles"] + s["missed_deadlines"]) * s["period_us"] / 1000
        self.assertLessEqual(len(pings), span_ms / 10 + 1)


if __name__ == "__main__":
    unittest.main()
