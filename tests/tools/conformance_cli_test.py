"""cutbox-conformance's command line without a CAN bus: --help on
stdout with exit 0, --version, usage errors on stderr with the usage and exit 2,
--opt=value, and exit 1 naming the interface when it cannot be opened (or the
key store when it cannot be used, before any interface). What the tool judges
on a bus is tests/vcan/bus_conformance_test.sh's.

Run with /usr/bin/python3 -m unittest -v conformance_cli_test (from tests/tools).
The binaries are in $CUTBOX_BIN_DIR (default build/release/bin of this repository).
"""

import os
import pathlib
import re
import subprocess
import tempfile
import unittest

REPO = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "release" / "bin")))
CONF = str(BIN_DIR / "cutbox-conformance")
NO_IF = "cbxnone0"  # an interface that does not exist
FLAGS = ("--role master|slave", "--if IF", "--seconds N", "--params FILE", "--image FILE", "--store FILE",
         "--watchdog-ms N", "--probe-N F", "--json FILE", "--priority N", "--node-force-limit N",
         "--node-torque-limit NM", "--node-rate-limit N_PER_S", "--node-torque-rate-limit NM_PER_S", "--keys PATH")


def run(*args):
    return subprocess.run([CONF, *args], capture_output=True, text=True, timeout=60)


class Help(unittest.TestCase):
    def test_help_on_stdout_exit_0_with_every_flag_and_the_exit_codes(self):
        for flag in ("--help", "-h"):
            with self.subTest(flag=flag):
                r = run(flag)
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertEqual(r.stderr, "")
                self.assertTrue(r.stdout.startswith("usage: cutbox-conformance --role master|slave --if IF"), r.stdout)
                for f in FLAGS:
                    self.assertIn(f, r.stdout)
                self.assertIn("docs/device_contract.md", r.stdout)
                self.assertIn("Exit 0: conforming; 1: a check failed", r.stdout)

    def test_version_names_the_commit_and_the_parameter_schema(self):
        r = run("--version")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertRegex(r.stdout, r"^cutbox-conformance \S+ \(parameter schema 0x[0-9A-F]{8} v\d+\)\n$")


class UsageErrors(unittest.TestCase):
    def assert_usage(self, args, needle):
        r = run(*args)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertEqual(r.stdout, "")
        self.assertTrue(r.stderr.startswith("cutbox-conformance: "), r.stderr)
        self.assertIn("usage: cutbox-conformance --role master|slave", r.stderr)
        self.assertIn(needle, r.stderr)

    def test_usage_errors_exit_2_with_the_usage(self):
        base = ["--role", "master", "--if", NO_IF]
        self.assert_usage([], "--role is required")
        self.assert_usage(["--if", NO_IF], "--role is required")
        self.assert_usage(["--role", "slave"], "--if is required")
        self.assert_usage(["--role", "boss", "--if", NO_IF], "--role wants master or slave, got 'boss'")
        self.assert_usage(base + ["--bogus", "1"], "--bogus")
        self.assert_usage(base + ["stray"], "stray")
        self.assert_usage(base + ["--json"], "--json")
        self.assert_usage(base + ["--keys", ""], "--keys wants a file")
        self.assert_usage(base + ["--params", "a.toml", "--image", "b.cbp"], "--params excludes --image")
        self.assert_usage(base + ["--store", ""], "--store: needs a file name")  # never the defaults in its place
        for flag, value, want in (("--seconds", "0", "0.1..3600"), ("--seconds", "abc", "0.1..3600"),
                                  ("--watchdog-ms", "0", "1..60000"), ("--probe-N", "30", "0.1..20 N"),
                                  ("--priority", "99", "0..98"), ("--node-force-limit", "0.01", "0.1..1000 N"),
                                  ("--node-torque-limit", "200", "0.01..100 Nm"),
                                  ("--node-rate-limit", "0.5", "1..1000000 N/s"),
                                  ("--node-torque-rate-limit", "1e6", "0.1..100000 Nm/s")):
            with self.subTest(flag=flag, value=value):
                self.assert_usage(base + [flag, value], f"{flag} wants {want}, got '{value}'")
                self.assert_usage(base + [f"{flag}={value}"], f"{flag} wants {want}, got '{value}'")


def cannot_open(test, r):
    """Exit 1 naming the interface: no CAN in this kernel (EAFNOSUPPORT) or no such interface."""
    test.assertEqual(r.returncode, 1, r.stderr)
    test.assertIn(NO_IF, r.stderr)
    test.assertNotIn("usage:", r.stderr)


class Interface(unittest.TestCase):
    def test_valid_flags_reach_the_interface(self):
        for args in (["--role", "master", "--if", NO_IF],
                     ["--role=slave", f"--if={NO_IF}", "--seconds=2", "--probe-N=2", "--watchdog-ms=30",
                      "--node-force-limit=20", "--node-rate-limit=1000", "--node-torque-rate-limit=100"],
                     ["--role", "master", "--role", "slave", "--if", NO_IF],  # the last one given counts
                     ["--role", "master", "--if", NO_IF, "--params", str(REPO / "config" / "params.toml")],
                     ["--role", "master", "--if", NO_IF, "--keys", str(REPO / "config" / "test.keys")]):
            with self.subTest(args=args):
                r = run(*args)
                cannot_open(self, r)
                self.assertEqual(r.stdout, "")  # nothing is printed before the bus is open

    def test_parameters_or_keys_that_cannot_be_used_exit_1_before_the_bus(self):
        with tempfile.TemporaryDirectory() as d:
            for args, needle in ((["--params", str(pathlib.Path(d) / "missing.toml")], "cannot use the parameters"),
                                 (["--keys", str(pathlib.Path(d) / "missing.keys")], "cannot use the key store")):
                with self.subTest(args=args):
                    r = run("--role", "slave", "--if", NO_IF, *args)
                    self.assertEqual(r.returncode, 1, r.stderr)
                    self.assertIn(needle, r.stderr)
                    self.assertNotIn(NO_IF, r.stderr)


if __name__ == "__main__":
    unittest.main()
