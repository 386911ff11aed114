"""Tests of the daemon's command line and life cycle (rtos_shim/cutbox_main.cc),
on the host, without a CAN bus: --null-port runs the real loop over in-process
ports. Nothing here asserts a duration.

Image targets and real time (CONTROL_SPEC 7 "Image and start-up"). A cell
image without --emulator refuses to run without real time (exit 3, before the
loop: no READY=1, no statistics); the rights are dropped with prlimit (and, as
root, setpriv: no CAP_SYS_NICE, no CAP_IPC_LOCK). The emulator profile boots
only with --emulator, which the kernel's link kind allows only on virtual CAN
links (lo, a real link on any Linux, has none; a CAN controller's kind "can" is
simulated in tests/unit/link_kind_test.cc). The installed unit never has
--emulator.

The link keys (docs/authentication.md). --keys FILE, else
$CREDENTIALS_DIRECTORY/cutbox.keys (systemd LoadCredential=), else the public
TEST keys with --emulator only;
without keys, or with the TEST keys, a cell run is refused (exit 4) before the
Session is drawn; a store that does not load is exit 1 naming the mode or the
line. Runs without --emulator here use a secret store made by the test (random
keys, mode 0600); $CREDENTIALS_DIRECTORY is removed from the environment of
every run that does not set it.

Run with /usr/bin/python3 -m unittest -v cutbox_daemon_test (from tests/tools).
The binary is $CUTBOX_BIN_DIR/cutbox (default: build/bin of this repository).
"""

import functools
import json
import os
import pathlib
import shutil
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
# --priority 0: the tests must not compete with real-time work on the machine;
# --emulator: without it a cell image (the defaults) refuses --priority 0
# (CONTROL_SPEC 7 "Image and start-up").
QUIET = ["--emulator", "--priority", "0"]
EMULATOR_TOML = REPO / "config" / "profiles" / "emulator.toml"
# The daemon boots from a parameter image (--image) or a store: the build compiles
# the profiles into <build>/config (cutbox-param compile).
IMAGE_DIR = pathlib.Path(os.environ.get("CUTBOX_IMAGE_DIR", str(BIN_DIR.parent / "config")))
EMULATOR_CBP = IMAGE_DIR / "emulator.cbp"
SUB_PARAM_TARGET = 0x0109  # firmware/include/cutbox/fault_subcodes.h kParamTarget
TEST_KEYS = REPO / "config" / "test.keys"
EXIT_NO_KEYS = 4  # rtos_shim/cutbox_main.cc kExitNoKeys
LINKS = ("master", "slave", "console")
# drivers/key_store.cc: the public TEST keys (ASCII by design).
TEST_KEY_BYTES = {"master": b"TEST-KEY-master!", "slave": b"TEST-KEY-slave!!", "console": b"TEST-KEY-console"}


def write_secret_store(path, links=LINKS, mode=0o600):
    """A store of random keys (key ID 1) in the key store's text format: {link: key bytes}."""
    keys = {link: os.urandom(16) for link in links}
    path = pathlib.Path(path)
    path.write_text("# made by cutbox_daemon_test\ncutbox-keys v1\n" +
                    "".join(f"{link} 1 {key.hex()}\n" for link, key in keys.items()))
    path.chmod(mode)
    return keys


_KEYS_DIR = tempfile.TemporaryDirectory(prefix="cutbox-daemon-keys-")
SECRET_KEYS_PATH = pathlib.Path(_KEYS_DIR.name) / "cutbox.keys"
SECRET_KEYS = write_secret_store(SECRET_KEYS_PATH)
# A cell run (no --emulator) needs keys that are not the TEST keys.
CELL_KEYS = ["--keys", str(SECRET_KEYS_PATH)]


def key_fingerprint(key: bytes):
    """auth::fingerprint, independently (python3-cryptography): the first 8
    bytes of AES-128-CMAC(K, "cutbox key fingerprint v1"); None without it."""
    try:
        from cryptography.hazmat.primitives.ciphers import algorithms
        from cryptography.hazmat.primitives.cmac import CMAC
    except ImportError:
        return None
    c = CMAC(algorithms.AES(key))
    c.update(b"cutbox key fingerprint v1")
    return c.finalize()[:8].hex()


def daemon_env(**extra):
    """The test's environment without a $CREDENTIALS_DIRECTORY of its own, plus extra."""
    env = {k: v for k, v in os.environ.items() if k != "CREDENTIALS_DIRECTORY"}
    env.update(extra)
    return env


def assert_not_engaged(test, box):
    """IDLE, or FAULT(LOOP_OVERRUN) when a loaded machine stalled the loop for
    more than overrun_max deadlines: never ENGAGE or ACTIVE."""
    test.assertIn(box["state"], ("IDLE", "FAULT"), box)
    if box["state"] == "FAULT":
        test.assertEqual(box["fault"], 15, box)


def run(args, timeout=120, env=None):
    p = subprocess.run([CUTBOX, *args], capture_output=True, text=True, timeout=timeout,
                       env=env if env is not None else daemon_env())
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
        self.assert_usage(["--bogus"], "--bogus")
        self.assert_usage(["--null-port", "--cycles"], "--cycles")
        self.assert_usage(["--null-port", "--cycles", "0"], "--cycles wants a positive number")
        self.assert_usage(["--null-port", "--cycles=0"], "--cycles wants a positive number")
        self.assert_usage(["--null-port", "--priority", "99"], "reserved for the kernel")
        self.assert_usage(["--null-port", "--priority", "high"], "--priority wants 0..98")
        self.assert_usage(["--null-port", "--cpu", "-1"], "--cpu wants a CPU number")
        self.assert_usage(["--null-port", "--image", "a.cbp", "--store", "b.store"], "exclude each other")
        self.assert_usage(["--null-port", "--image=a.cbp", "--store=b.store"], "--image and --store exclude each other")
        # CONTROL_SPEC 7 "Image and start-up": no real time asked for a cell image (the defaults) without --emulator
        self.assert_usage(["--null-port", "--priority", "0"], "--priority 0 (no real time) is refused for a cell image")

    def test_params_is_gone_and_the_error_names_image_and_store(self):
        # The daemon reads no TOML: a source is compiled into an image by cutbox-param.
        rc, out, err = run(["--null-port", "--params", str(EMULATOR_TOML), *QUIET])
        self.assertEqual((rc, out), (2, ""), err)
        self.assertIn("cutbox: --params is not a daemon option", err)
        self.assertIn("--image FILE", err)
        self.assertIn("--store FILE", err)
        self.assertIn("usage: cutbox --master-if IF --slave-if IF [--image FILE | --store FILE]", err)

    def test_an_empty_image_or_store_name_is_a_usage_error_not_the_defaults(self):
        # An unset variable in a unit (--image ${IMAGE}) must not boot the schema defaults.
        for flag in ("--image", "--store"):
            rc, out, err = run(["--null-port", *QUIET, flag, ""])
            self.assertEqual((rc, out), (2, ""), err)
            self.assertIn(f"cutbox: {flag} needs a parameter", err)

    def test_help_exits_0(self):
        for flag in ("--help", "-h"):
            rc, out, err = run([flag])
            self.assertEqual((rc, err), (0, ""))
            self.assertTrue(out.startswith("usage: cutbox --master-if IF --slave-if IF [--image FILE | --store FILE]"),
                            out)
            for needle in ("--image FILE", "--keys FILE", "--version", "never the keys"):
                self.assertIn(needle, out)
            self.assertNotIn("--params", out)

    def test_version(self):
        rc, out, err = run(["--version"])
        self.assertEqual((rc, err), (0, ""))
        self.assertRegex(out, r"^cutbox \S+ \(parameter schema 0x[0-9A-F]{8} v\d+\)\n$")


class StartUp(unittest.TestCase):
    def test_an_image_that_does_not_load_runs_in_fault(self):
        # As a store that does not boot: the box runs and reports FAULT(PARAM_INVALID).
        with tempfile.TemporaryDirectory() as d:
            bad = pathlib.Path(d) / "bad.cbp"
            bad.write_bytes(EMULATOR_CBP.read_bytes()[:-3])
            # A directory cannot be read (EISDIR): the same, never a crash.
            for image, sub in ((bad, None), (pathlib.Path(d) / "missing.cbp", 0x0101), (pathlib.Path(d), 0x0101)):
                stats = pathlib.Path(d) / "stats.json"
                rc, out, err = run(["--null-port", "--cycles", "5", *QUIET, "--stats-json", str(stats),
                                    "--image", str(image)])
                self.assertEqual(rc, 0, err)
                box = json.loads(stats.read_text())["box"]
                self.assertEqual((box["state"], box["fault"]), ("FAULT", 1), err)  # PARAM_INVALID
                if sub is not None:
                    self.assertEqual(box["fault_sub"], sub)  # kParamImageMissing
                self.assertIn(f"cutbox: warning: parameter image {image}: ", err)
                self.assertIn("stays in FAULT(PARAM_INVALID)", err)
                self.assertIn(f"parameters: image {image}", out)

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
        s, out, _ = self.run_json(["--cycles", "3", "--image", str(EMULATOR_CBP)])
        profile = tomllib.loads((REPO / "config" / "profiles" / "emulator.toml").read_text())
        self.assertEqual(s["period_us"], profile["loop"]["period_us"])
        self.assertNotEqual(s["period_us"], 1000, "the profile's period, not the default")
        self.assertIn(f"parameters: image {EMULATOR_CBP}: ", out)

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
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=daemon_env())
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
        env = daemon_env(NOTIFY_SOCKET="@" + name, WATCHDOG_USEC="20000")  # ping every 10 ms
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


@functools.lru_cache(maxsize=None)
def asan_build():
    """True when the daemon is an AddressSanitizer build (it skips mlockall)."""
    rc, _, err = run(["--null-port", "--cycles", "1", *QUIET])
    return rc == 0 and "AddressSanitizer" in err


def rights_dropped(sched=True, memlock=True):
    """A command prefix that takes the rights for SCHED_FIFO (sched) and for
    mlockall (memlock) away: rlimits RTPRIO 0 and MEMLOCK 64 KiB, and as root
    also CAP_SYS_NICE / CAP_IPC_LOCK (which override them) out of the bounding
    and inheritable sets, so the exec'd daemon cannot have them. None when
    prlimit or setpriv is missing."""
    if shutil.which("prlimit") is None:
        return None
    pre = ["prlimit"] + (["--rtprio=0"] if sched else []) + (["--memlock=65536"] if memlock else [])
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            return None
        caps = ",".join(c for c, on in (("-sys_nice", sched), ("-ipc_lock", memlock)) if on)
        pre += ["setpriv", f"--bounding-set={caps}", f"--inh-caps={caps}", "--"]
    return pre


def run_observed(prefix, args, timeout=120, env=None):
    """Runs prefix + cutbox --null-port --stats-json F ARGS with a NOTIFY_SOCKET
    (READY=1 is sent when the loop starts): (rc, out, err, datagrams, stats or None)."""
    name = f"cutbox-daemon-rt-{os.getpid()}-{time.monotonic_ns()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    try:
        with tempfile.TemporaryDirectory() as d:
            stats = pathlib.Path(d) / "stats.json"
            env = dict(env if env is not None else daemon_env(), NOTIFY_SOCKET="@" + name)
            p = subprocess.run([*prefix, CUTBOX, "--null-port", "--stats-json", str(stats), *args], env=env,
                               capture_output=True, text=True, timeout=timeout)
            msgs = []
            sock.setblocking(False)
            while True:
                try:
                    msgs.append(sock.recv(256).decode())
                except BlockingIOError:
                    break
            s = json.loads(stats.read_text()) if stats.exists() else None
            return p.returncode, p.stdout, p.stderr, msgs, s
    finally:
        sock.close()


SCHED_EPERM = "sched_setscheduler(SCHED_FIFO, 80) failed: Operation not permitted (EPERM)"
MLOCK_ENOMEM = "mlockall(MCL_CURRENT|MCL_FUTURE) failed: Cannot allocate memory (ENOMEM)"
REFUSAL = "cutbox: refusing to run without real time (a cell image, no --emulator)"


class RealTime(unittest.TestCase):
    """A cell image without --emulator refuses to run without real time (CONTROL_SPEC 7)."""

    def setUp(self):
        self.dropped = rights_dropped()
        if self.dropped is None:
            self.skipTest("prlimit/setpriv missing: cannot take the rights away")

    def test_cell_image_without_the_rights_refuses_before_the_loop(self):
        rc, out, err, msgs, stats = run_observed(self.dropped, ["--cycles", "50", *CELL_KEYS])  # a cell image
        self.assertEqual(rc, 3, err)
        self.assertIn(REFUSAL, err)
        self.assertIn("cutbox: error: " + SCHED_EPERM, err)  # each failure named with its errno
        if not asan_build():
            self.assertIn("cutbox: error: " + MLOCK_ENOMEM, err)
        self.assertNotIn("warning: sched_setscheduler", err)
        # Refused before the loop's first cycle: no READY=1, no statistics, no
        # frame (the final safe commands are part of the loop's end).
        self.assertEqual(msgs, [])
        self.assertIsNone(stats)
        self.assertNotIn("running", out)
        self.assertNotIn("session", out)

    def test_the_same_run_with_emulator_warns_and_runs(self):
        # The positive control of the test above: the same observation sees a run.
        rc, out, err, msgs, stats = run_observed(self.dropped, ["--cycles", "50", "--emulator"])
        self.assertEqual(rc, 0, err)
        self.assertIn("cutbox: warning: " + SCHED_EPERM, err)
        self.assertNotIn(REFUSAL, err)
        self.assertIn("--emulator: in-process null ports; image target cell; real time not required", out)
        self.assertEqual(msgs[:1], ["READY=1"])
        self.assertEqual(msgs[-1:], ["STOPPING=1"])
        self.assertEqual(stats["cycles"], 50)
        self.assertTrue(stats["loop"]["final_sent"])
        assert_not_engaged(self, stats["box"])

    def test_each_missing_right_alone_is_refused(self):
        if os.geteuid() != 0:
            self.skipTest("needs root: one right taken, the other kept")
        rc, out, err, msgs, stats = run_observed(rights_dropped(memlock=False), ["--cycles", "50", *CELL_KEYS])
        self.assertEqual(rc, 3, err)
        self.assertIn(SCHED_EPERM, err)
        self.assertNotIn("mlockall(", err)
        self.assertEqual((msgs, stats), ([], None))
        if asan_build():
            return  # mlockall skipped: nothing to refuse
        rc, out, err, msgs, stats = run_observed(rights_dropped(sched=False), ["--cycles", "50", *CELL_KEYS])
        self.assertEqual(rc, 3, err)
        self.assertIn(MLOCK_ENOMEM, err)
        self.assertNotIn("sched_setscheduler", err)
        self.assertIn("scheduling SCHED_FIFO priority 80", out)  # that part worked
        self.assertEqual((msgs, stats), ([], None))

    def test_with_the_rights_a_cell_image_runs_in_real_time(self):
        if os.geteuid() != 0:
            self.skipTest("needs root (or LimitRTPRIO and LimitMEMLOCK) for real time")
        rc, out, err, msgs, stats = run_observed([], ["--cycles", "20", *CELL_KEYS])
        self.assertEqual(rc, 0, err)
        self.assertIn("scheduling SCHED_FIFO priority 80", out)
        self.assertIn("image target cell; real time in place", out)
        self.assertEqual((stats["rt"]["policy"], stats["rt"]["priority"]), ("SCHED_FIFO", 80))
        self.assertEqual(stats["rt"]["memory_locked"], not asan_build())
        self.assertEqual(msgs[:1], ["READY=1"])


class Targets(unittest.TestCase):
    """An emulator image boots only with --emulator (CONTROL_SPEC 7 "Image and start-up")."""

    def test_emulator_image_without_emulator_is_param_invalid_target(self):
        with tempfile.TemporaryDirectory() as d:
            stats = pathlib.Path(d) / "stats.json"
            # --priority 0 without --emulator: this image does not boot, the box
            # never engages, real time is not required of it.
            rc, out, err = run(["--null-port", "--cycles", "5", "--priority", "0", "--stats-json", str(stats),
                                "--image", str(EMULATOR_CBP), *CELL_KEYS])
            self.assertEqual(rc, 0, err)
            s = json.loads(stats.read_text())
        self.assertEqual((s["box"]["state"], s["box"]["fault"], s["box"]["fault_sub"]),
                         ("FAULT", 1, SUB_PARAM_TARGET))
        self.assertEqual(s["period_us"], 1000, "on the defaults' known-good timing, not the image's")
        self.assertIn("cutbox: warning: image target is emulator: start with --emulator on a virtual CAN link", err)
        self.assertIn("box FAULT (fault 1, sub-code 0x0109)", out)

    def test_emulator_image_with_emulator_is_idle(self):
        with tempfile.TemporaryDirectory() as d:
            stats = pathlib.Path(d) / "stats.json"
            rc, out, err = run(["--null-port", "--cycles", "5", *QUIET, "--stats-json", str(stats),
                                f"--image={EMULATOR_CBP}"])
            self.assertEqual(rc, 0, err)
            s = json.loads(stats.read_text())
        assert_not_engaged(self, s["box"])
        self.assertNotEqual(s["box"]["fault_sub"], SUB_PARAM_TARGET)
        self.assertNotIn("image target is emulator", err)
        self.assertIn("--emulator: in-process null ports; image target emulator", out)

    def test_emulator_image_in_a_store(self):
        param = BIN_DIR / "cutbox-param"
        if not os.access(param, os.X_OK):
            self.skipTest(f"{param} not built")
        with tempfile.TemporaryDirectory() as d:
            img, store, stats = (pathlib.Path(d) / n for n in ("emu.cbp", "params.store", "stats.json"))
            for cmd in (["compile", str(EMULATOR_TOML), "-o", str(img)], ["flash", str(img), "--store", str(store)]):
                p = subprocess.run([str(param), *cmd], capture_output=True, text=True, timeout=60)
                self.assertEqual(p.returncode, 0, p.stderr)
            got = {}
            for flags in (CELL_KEYS, ["--emulator"]):
                rc, _, err = run(["--null-port", "--cycles", "5", "--priority", "0", "--store", str(store),
                                  "--stats-json", str(stats), *flags])
                self.assertEqual(rc, 0, err)
                got["--emulator" in flags] = json.loads(stats.read_text())["box"]
        self.assertEqual((got[False]["state"], got[False]["fault_sub"]), ("FAULT", SUB_PARAM_TARGET))
        assert_not_engaged(self, got[True])


class EmulatorLinks(unittest.TestCase):
    """--emulator only on virtual CAN links (the kernel's link kind; CONTROL_SPEC 7)."""

    def assert_refused(self, args, needle):
        rc, out, err = run(["--emulator", "--priority", "0", "--cycles", "3", *args])
        self.assertEqual(rc, 1, err)
        self.assertIn(needle, err)
        self.assertNotIn("running", out)
        self.assertNotIn("session", out)  # refused before the Session is even printed

    def test_a_link_without_a_kind_is_refused(self):
        # lo: on every Linux, no IFLA_INFO_KIND (checked before any CAN socket:
        # the same on a kernel without CAN).
        self.assert_refused(["--master-if", "lo", "--slave-if", "lo"],
                            "cutbox: --emulator runs only on virtual CAN links (vcan, vxcan): lo reports no link kind; "
                            "not starting")

    def test_a_missing_interface_is_named(self):
        self.assert_refused(["--master-if", "cbxnone0", "--slave-if", "cbxnone1"], "cbxnone0: no such interface")

    def test_a_link_of_another_kind_is_refused(self):
        if os.geteuid() != 0 or shutil.which("ip") is None:
            self.skipTest("needs root and ip(8) to create a link")
        name = f"cbxk{os.getpid() % 100000}"
        for kind in (["type", "dummy"], ["type", "veth", "peer", "name", name + "p"]):
            if subprocess.run(["ip", "link", "add", name, *kind], capture_output=True).returncode == 0:
                break
        else:
            self.skipTest("neither a dummy nor a veth link can be created here")
        try:
            self.assert_refused(["--master-if", name, "--slave-if", name], f"{name} is '{kind[1]}'")
        finally:
            subprocess.run(["ip", "link", "delete", name], capture_output=True)

    def test_null_port_counts_as_virtual(self):
        # No bus at all: the interface names are labels, no link is looked up.
        rc, out, err = run(["--emulator", "--null-port", "--master-if", "can0", "--slave-if", "can1", "--cycles", "3",
                            "--priority", "0"])
        self.assertEqual(rc, 0, err)
        self.assertIn("--emulator: in-process null ports", out)


class Keys(unittest.TestCase):
    """Where the link keys come from, and what is refused (docs/authentication.md)."""

    def assert_refused(self, args, rc_want, needle, env=None):
        """Refused before the loop: no READY=1, no statistics, no Session drawn or printed."""
        rc, out, err, msgs, stats = run_observed([], ["--cycles", "5", *args], env=env)
        self.assertEqual(rc, rc_want, err)
        self.assertIn(needle, err)
        self.assertEqual((msgs, stats), ([], None))
        self.assertNotIn("session", out)
        self.assertNotIn("running", out)
        return err

    def assert_no_key_printed(self, text, keys):
        for link, key in keys.items():
            self.assertNotIn(key.hex(), text.lower(), f"the {link} key printed")
            self.assertNotIn(key.hex()[:16], text.lower(), f"half of the {link} key printed")

    def key_line(self, out):
        lines = [ln for ln in out.splitlines() if ln.startswith("cutbox: link keys from ")]
        self.assertEqual(len(lines), 1, out)
        return lines[0]

    def assert_fingerprints(self, line, keys):
        for link, key in keys.items():
            fp = key_fingerprint(key)
            if fp is None:
                self.assertRegex(line, rf"{link} key ID 1 fingerprint [0-9a-f]{{16}}")
            else:
                self.assertIn(f"{link} key ID 1 fingerprint {fp}", line)

    def test_no_keys_without_emulator_is_refused(self):
        # The defaults (a cell image) at the default priority: refused before real time is even tried.
        err = self.assert_refused([], EXIT_NO_KEYS, "cutbox: no link keys: give --keys FILE")
        self.assertIn("LoadCredential=cutbox.keys:/etc/cutbox/cutbox.keys", err)
        self.assertIn(f"exit {EXIT_NO_KEYS}", err)
        self.assertNotIn("sched_setscheduler", err)

    def test_emulator_without_keys_runs_on_the_test_keys_with_a_warning(self):
        rc, out, err = run(["--null-port", "--cycles", "3", *QUIET])
        self.assertEqual(rc, 0, err)
        self.assertIn("cutbox: warning: --emulator without --keys or $CREDENTIALS_DIRECTORY: running on the public "
                      "TEST keys", err)
        line = self.key_line(out)
        self.assertIn("the public TEST keys", line)
        self.assert_fingerprints(line, TEST_KEY_BYTES)
        self.assert_no_key_printed(out + err, TEST_KEY_BYTES)

    def test_the_test_keys_without_emulator_are_refused(self):
        # config/test.keys as committed (0644: the TEST store alone is exempt from the mode check) ...
        err = self.assert_refused(["--keys", str(TEST_KEYS)], EXIT_NO_KEYS,
                                  "the public TEST keys (master, slave, console) are refused without --emulator")
        self.assertIn(str(TEST_KEYS), err)
        # ... a 0600 copy, and a store with one TEST key among secret ones.
        with tempfile.TemporaryDirectory() as d:
            copy = pathlib.Path(d) / "t.keys"
            copy.write_text(TEST_KEYS.read_text())
            copy.chmod(0o600)
            self.assert_refused(["--keys", str(copy)], EXIT_NO_KEYS, "the public TEST keys (master, slave, console)")
            mixed = pathlib.Path(d) / "m.keys"
            keys = write_secret_store(mixed, links=("master", "console"))
            mixed.write_text(mixed.read_text() + f"slave 1 {TEST_KEY_BYTES['slave'].hex()}\n")
            err = self.assert_refused(["--keys", str(mixed)], EXIT_NO_KEYS, "the public TEST keys (slave)")
            self.assert_no_key_printed(err, keys)

    def test_the_test_keys_with_emulator_run_with_a_warning(self):
        rc, out, err = run(["--null-port", "--cycles", "3", *QUIET, "--keys", str(TEST_KEYS)])
        self.assertEqual(rc, 0, err)
        self.assertIn(f"cutbox: warning: link keys {TEST_KEYS}: the public TEST keys (master, slave, console)", err)
        self.assert_fingerprints(self.key_line(out), TEST_KEY_BYTES)

    def test_a_secret_store_runs_and_only_its_fingerprints_are_printed(self):
        with tempfile.TemporaryDirectory() as d:
            stats = pathlib.Path(d) / "stats.json"
            rc, out, err = run(["--null-port", "--cycles", "5", *QUIET, *CELL_KEYS, "--stats-json", str(stats)])
            self.assertEqual(rc, 0, err)
            assert_not_engaged(self, json.loads(stats.read_text())["box"])
        line = self.key_line(out)
        self.assertIn(f"--keys {SECRET_KEYS_PATH}", line)
        self.assert_fingerprints(line, SECRET_KEYS)
        self.assertNotIn("TEST", out + err)
        self.assert_no_key_printed(out + err, SECRET_KEYS)

    def test_a_store_others_can_read_is_refused_naming_the_mode(self):
        with tempfile.TemporaryDirectory() as d:
            path = pathlib.Path(d) / "open.keys"
            keys = write_secret_store(path, mode=0o644)
            for extra in ([], QUIET):  # with --emulator too: the mode protects a secret store everywhere
                err = self.assert_refused(["--keys", str(path), *extra], 1,
                                          f"cutbox: link keys: {path}: mode 0644 lets others read the link keys; "
                                          f"allowed: owner only (chmod 600 {path}); not starting")
                self.assert_no_key_printed(err, keys)
            path.chmod(0o640)
            self.assert_refused(["--keys", str(path)], 1, "mode 0640 lets others read the link keys")

    def test_a_store_that_does_not_load_is_refused_naming_the_line(self):
        with tempfile.TemporaryDirectory() as d:
            path = pathlib.Path(d) / "bad.keys"
            keys = write_secret_store(path)
            lines = path.read_text().splitlines()
            lines[3] = "slave 1 " + keys["slave"].hex()[:30] + "zz"  # line 4
            path.write_text("\n".join(lines) + "\n")
            err = self.assert_refused(["--keys", str(path)], 1,
                                      f"cutbox: link keys: {path}: line 4: the key of slave has a character that is "
                                      "not hex; not starting")
            self.assert_no_key_printed(err, keys)
            self.assert_refused(["--keys", str(pathlib.Path(d) / "none.keys")], 1,
                                "none.keys: No such file or directory; not starting")

    def test_credentials_directory_is_picked_up(self):
        with tempfile.TemporaryDirectory() as d:
            cred = pathlib.Path(d) / "credentials"
            cred.mkdir(mode=0o500 | 0o200)
            keys = write_secret_store(cred / "cutbox.keys", mode=0o400)  # as systemd writes a credential
            env = daemon_env(CREDENTIALS_DIRECTORY=str(cred))
            rc, out, err = run(["--null-port", "--cycles", "3", *QUIET], env=env)
            self.assertEqual(rc, 0, err)
            line = self.key_line(out)
            self.assertIn(f"$CREDENTIALS_DIRECTORY/cutbox.keys ({cred}/cutbox.keys)", line)
            self.assert_fingerprints(line, keys)
            self.assertNotIn("TEST keys", out + err)
            self.assert_no_key_printed(out + err, keys)
            # --keys wins over the credential.
            rc, out, _ = run(["--null-port", "--cycles", "3", *QUIET, *CELL_KEYS], env=env)
            self.assertEqual(rc, 0)
            self.assert_fingerprints(self.key_line(out), SECRET_KEYS)
            # Without --emulator the credential is what is judged: a TEST store there is refused,
            # a broken one is named with its path, an empty directory has no cutbox.keys.
            (cred / "cutbox.keys").chmod(0o600)
            (cred / "cutbox.keys").write_text(TEST_KEYS.read_text())
            self.assert_refused([], EXIT_NO_KEYS, f"link keys {cred}/cutbox.keys: the public TEST keys", env=env)
            (cred / "cutbox.keys").write_text("cutbox-keys v2\n")
            self.assert_refused([], 1, f"{cred}/cutbox.keys: line 1: expected the header 'cutbox-keys v1'", env=env)
            (cred / "cutbox.keys").unlink()
            self.assert_refused([], 1, f"{cred}/cutbox.keys: No such file or directory", env=env)

    def test_with_real_time_a_cell_runs_on_the_credential(self):
        if os.geteuid() != 0:
            self.skipTest("needs root (or LimitRTPRIO and LimitMEMLOCK) for a cell image in real time")
        with tempfile.TemporaryDirectory() as d:
            keys = write_secret_store(pathlib.Path(d) / "cutbox.keys", mode=0o400)
            rc, out, err, msgs, stats = run_observed([], ["--cycles", "5"], env=daemon_env(CREDENTIALS_DIRECTORY=d))
        self.assertEqual(rc, 0, err)
        self.assertIn("real time in place", out)
        self.assert_fingerprints(self.key_line(out), keys)
        self.assertEqual(msgs[:1], ["READY=1"])

    def test_a_link_without_a_key_is_warned_about(self):
        with tempfile.TemporaryDirectory() as d:
            path = pathlib.Path(d) / "two.keys"
            write_secret_store(path, links=("master", "slave"))
            rc, out, err = run(["--null-port", "--cycles", "3", *QUIET, "--keys", str(path)])
        self.assertEqual(rc, 0, err)
        self.assertIn("no key for the console link: its frames cannot be verified, the box never engages", err)
        self.assertIn("console (no key)", self.key_line(out))

    def test_keys_flag_needs_a_value(self):
        rc, out, err = run(["--null-port", *QUIET, "--keys"])
        self.assertEqual(rc, 2)
        self.assertIn("cutbox: --keys: 1 required FILE missing", err)
        rc, out, err = run(["--null-port", *QUIET, "--keys", ""])
        self.assertEqual(rc, 2)
        self.assertIn("--keys needs a key store file", err)
        rc, out, err = run(["--null-port", *QUIET, "--keys="])
        self.assertEqual(rc, 2)
        self.assertIn("--keys", err)


class InstalledUnit(unittest.TestCase):
    def test_the_installed_unit_never_runs_the_emulator(self):
        unit = (REPO / "config" / "cutbox.service").read_text()
        self.assertNotIn("--emulator", unit)
        execs = [line for line in unit.splitlines() if line.startswith("ExecStart=")]
        self.assertEqual(len(execs), 1, execs)
        words = execs[0].split()
        self.assertEqual(words[0], "ExecStart=/usr/bin/cutbox")  # the package's (config/CMakeLists.txt)
        prio = int(words[words.index("--priority") + 1]) if "--priority" in words else 80
        self.assertTrue(1 <= prio <= 98, f"real time in the unit: --priority {prio}")

    def test_the_installed_unit_loads_the_keys_as_a_credential(self):
        # docs/authentication.md: the store reaches the daemon through
        # LoadCredential= (it reads $CREDENTIALS_DIRECTORY/cutbox.keys), never as
        # a path the daemon opens itself.
        unit = (REPO / "config" / "cutbox.service").read_text()
        creds = [line for line in unit.splitlines() if line.startswith("LoadCredential=")]
        self.assertEqual(creds, ["LoadCredential=cutbox.keys:/etc/cutbox/cutbox.keys"])
        execs = [line for line in unit.splitlines() if line.startswith("ExecStart=")]
        words = execs[0].split()
        if "--keys" in words:
            self.assertIn(words[words.index("--keys") + 1], ("%d/cutbox.keys", "${CREDENTIALS_DIRECTORY}/cutbox.keys"))
        self.assertNotIn("test.keys", unit)


if __name__ == "__main__":
    unittest.main()
