"""Command lines of the bus tools that need no CAN bus to judge (issue 3, requests
v2): cutbox-console's and cutbox-sim's flags, usage errors (exit 2 with the
usage) and the exit code when the interface cannot be opened (exit 1, nothing
sent, the console's state file untouched). What they do on a bus is the vcan
tests' (tests/vcan/*).

Run with /usr/bin/python3 -m unittest -v bus_tools_cli_test (from tests/tools).
The binaries are in $CUTBOX_BIN_DIR (default build/bin of this repository).
"""

import os
import pathlib
import subprocess
import tempfile
import unittest

REPO = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
CONSOLE = str(BIN_DIR / "cutbox-console")
SIM = str(BIN_DIR / "cutbox-sim")
NO_IF = "cbxnone0"  # an interface that does not exist


def run(*args):
    return subprocess.run(list(args), capture_output=True, text=True, timeout=60)


def cannot_open(test, r):
    """Exit 1 naming the interface: no CAN in this kernel (EAFNOSUPPORT) or no such interface."""
    test.assertEqual(r.returncode, 1, r.stderr)
    test.assertIn(NO_IF, r.stderr)
    test.assertTrue("EAFNOSUPPORT" in r.stderr or "no such interface" in r.stderr.lower(), r.stderr)
    test.assertNotIn("usage:", r.stderr)


class Console(unittest.TestCase):
    def assert_usage(self, args, needle):
        r = run(CONSOLE, *args)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("usage: cutbox-console", r.stderr)
        self.assertIn(needle, r.stderr)
        self.assertEqual(r.stdout, "")

    def test_help_names_the_v2_flags(self):
        r = run(CONSOLE, "--help")
        self.assertEqual(r.returncode, 0)
        for flag in ("--console N", "--session HEX", "--seq N", "--state-file FILE", "--wait-state STATE",
                     "--timeout S", "--json", "engage --mode T|U|C", "disengage", "reset", "status"):
            self.assertIn(flag, r.stdout)
        self.assertIn("page 1", r.stdout)  # requests wait for the box's Session and Seq

    def test_usage_errors_exit_2(self):
        self.assert_usage([], "--if is required")
        self.assert_usage(["--if", NO_IF], "a command is required")
        self.assert_usage(["--if", NO_IF, "engage"], "engage needs --mode")
        self.assert_usage(["--if", NO_IF, "reset", "--mode", "T"], "--mode is for engage only")
        self.assert_usage(["--if", NO_IF, "status", "reset"], "one command only")
        self.assert_usage(["--if", NO_IF, "status", "--bogus"], "unknown argument '--bogus'")
        self.assert_usage(["--if", NO_IF, "status", "--console"], "--console needs a value")
        for bad in ("4", "-1", "x", "1.5", ""):
            with self.subTest(console=bad):
                self.assert_usage(["--if", NO_IF, "--console", bad, "status"], "--console wants a console ID 0..3")
        for bad in ("", "0x", "xyz", "0x12345678901234567", "12 34", "-1"):
            with self.subTest(session=bad):
                self.assert_usage(["--if", NO_IF, "--session", bad, "reset"], "--session wants 1..16 hex digits")
        for bad in ("65536", "-1", "seven", "1e3"):
            with self.subTest(seq=bad):
                self.assert_usage(["--if", NO_IF, "--seq", bad, "reset"], "--seq wants 0..65535")
        self.assert_usage(["--if", NO_IF, "--seq", "3", "status"], "--session and --seq are for a request")
        self.assert_usage(["--if", NO_IF, "--session", "ab", "status"], "--session and --seq are for a request")
        self.assert_usage(["--if", NO_IF, "status", "--timeout", "0"], "--timeout wants a positive number")
        self.assert_usage(["--if", NO_IF, "status", "--wait-state", "RUNNING"], "--wait-state wants one of")

    def test_valid_flags_reach_the_interface_and_send_nothing_when_it_cannot_open(self):
        with tempfile.TemporaryDirectory() as d:
            state = pathlib.Path(d) / "console.state"
            cases = [
                ["status", "--json"],
                ["--console", "3", "engage", "--mode", "C", "--wait-state", "ACTIVE"],
                ["--console", "0", "--session", "0xFFFFFFFFFFFFFFFF", "--seq", "65535", "reset"],
                ["--session", "1", "--seq", "0", "engage", "--mode", "u"],
                ["disengage"],  # sent at once when the interface opens: here it cannot
            ]
            for args in cases:
                with self.subTest(args=args):
                    r = run(CONSOLE, "--if", NO_IF, "--state-file", str(state), "--timeout", "0.05", *args)
                    cannot_open(self, r)
                    self.assertFalse(state.exists(), "the state file changed although nothing was sent")

    def test_an_existing_state_file_is_left_alone_when_nothing_is_sent(self):
        with tempfile.TemporaryDirectory() as d:
            state = pathlib.Path(d) / "console.state"
            text = f"{NO_IF} 0 41 7 00000000deadbeef\nvcan9 2 5 1 0000000000000001\n"
            state.write_text(text)
            r = run(CONSOLE, "--if", NO_IF, "--state-file", str(state), "--timeout", "0.05", "disengage")
            cannot_open(self, r)
            self.assertEqual(state.read_text(), text)


class Sim(unittest.TestCase):
    def assert_usage(self, args, needle):
        r = run(SIM, *args)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("usage: cutbox-sim", r.stderr)
        self.assertIn(needle, r.stderr)

    def test_help_names_the_enabling_chain_and_lie_enabled(self):
        r = run(SIM, "--help")
        self.assertEqual(r.returncode, 0)
        self.assertIn("--chain-open-after-ms N", r.stdout)
        self.assertIn("SIGUSR1", r.stdout)
        self.assertIn("lie_enabled", r.stdout)

    def test_usage_errors_exit_2(self):
        self.assert_usage(["--role", "master", "--if", NO_IF, "--chain-open-after-ms", "100"],
                          "--chain-open-after-ms is for --role slave")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--chain-open-after-ms", "soon"],
                          "--chain-open-after-ms wants 0..3600000 ms")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--chain-open-after-ms"],
                          "--chain-open-after-ms needs a value")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--bad", "lie"], "unknown misbehaviour 'lie'")

    def test_valid_flags_reach_the_interface(self):
        for args in (["--role", "slave", "--chain-open-after-ms", "500"],
                     ["--role", "slave", "--bad", "lie_enabled,ignore_hold"],
                     ["--role", "master", "--bad", "lie_enabled"]):
            with self.subTest(args=args):
                r = run(SIM, "--if", NO_IF, "--seconds", "0.1", *args)
                cannot_open(self, r)


if __name__ == "__main__":
    unittest.main()
