"""Command lines of the bus tools that need no CAN bus to judge (requests v2):
cutbox-console's, cutbox-sim's, cutbox-record's and cutbox-soak's flags
(rtos_shim/command_line.h: --help and --version on stdout exit 0,
--opt=value), usage errors (exit 2 with the usage) and the exit code when the
interface cannot be opened (exit 1, nothing sent, the console's state file
untouched); the link keys: --keys of the console and the recorder (--verify),
a store that cannot be used is exit 1 naming it (never a key), before any
interface is opened. What they do on a bus is the vcan tests' (tests/vcan/*).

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
RECORD = str(BIN_DIR / "cutbox-record")
SOAK = str(BIN_DIR / "cutbox-soak")
KEY_HEX = "00112233445566778899aabbccddeeff"


def store(d, lines, mode=0o600, name="x.keys"):
    p = pathlib.Path(d) / name
    p.write_text("cutbox-keys v1\n" + "".join(f"{ln}\n" for ln in lines))
    p.chmod(mode)
    return str(p)
NO_IF = "cbxnone0"  # an interface that does not exist


def run(*args):
    return subprocess.run(list(args), capture_output=True, text=True, timeout=60)


def cannot_open(test, r):
    """Exit 1 naming the interface: no CAN in this kernel (EAFNOSUPPORT) or no such interface."""
    test.assertEqual(r.returncode, 1, r.stderr)
    test.assertIn(NO_IF, r.stderr)
    test.assertTrue("EAFNOSUPPORT" in r.stderr or "no such interface" in r.stderr.lower(), r.stderr)
    test.assertNotIn("usage:", r.stderr)


class Version(unittest.TestCase):
    def test_every_bus_tool_prints_its_version_and_help_on_stdout(self):
        for tool, name in ((CONSOLE, "cutbox-console"), (SIM, "cutbox-sim"), (RECORD, "cutbox-record"),
                           (SOAK, "cutbox-soak")):
            with self.subTest(tool=name):
                r = run(tool, "--version")
                self.assertEqual(r.returncode, 0, r.stderr)
                self.assertEqual(r.stderr, "")
                self.assertRegex(r.stdout, rf"^{name} \S+ \(parameter schema 0x[0-9A-F]{{8}} v\d+\)\n$")
                for flag in ("--help", "-h"):
                    r = run(tool, flag)
                    self.assertEqual(r.returncode, 0, r.stderr)
                    self.assertEqual(r.stderr, "")
                    self.assertTrue(r.stdout.startswith(f"usage: {name}"), r.stdout)
                r = run(tool, "--no-such-flag")
                self.assertEqual(r.returncode, 2)
                self.assertEqual(r.stdout, "")
                self.assertTrue(r.stderr.startswith(f"{name}: "), r.stderr)
                self.assertIn(f"usage: {name}", r.stderr)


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
        self.assertEqual(r.stderr, "")
        self.assertTrue(r.stdout.startswith("usage: cutbox-console --if IF"), r.stdout)
        self.assertIn("Exit status: 0 done", r.stdout)
        for flag in ("--console N", "--session HEX", "--seq N", "--state-file FILE", "--wait-state STATE",
                     "--timeout S", "--json", "engage --mode T|U|C", "disengage", "reset", "status",
                     "--keys FILE", "status [--follow]", "--follow"):
            self.assertIn(flag, r.stdout)
        self.assertIn("page 1", r.stdout)  # requests wait for the box's Session and Seq

    def test_profile_name_is_found_in_the_image_or_named_missing(self):
        image = BIN_DIR.parent / "config" / "default.cbp"
        r = run(CONSOLE, "--if", NO_IF, "profile", "nobody", "--image", str(image), "--timeout", "0.05")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("holds no profile 'nobody' (it holds 0 default, 1 novice, 2 expert)", r.stderr)
        r = run(CONSOLE, "--if", NO_IF, "profile", "expert", "--image", "/nonexistent.cbp", "--timeout", "0.05")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertIn("--image", r.stderr)
        # A known name gets as far as the interface (which does not exist here).
        r = run(CONSOLE, "--if", NO_IF, "profile", "expert", "--image", str(image), "--timeout", "0.05")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertNotIn("holds no profile", r.stderr)
        self.assertIn(NO_IF, r.stderr)

    def test_usage_errors_exit_2(self):
        self.assert_usage([], "--if is required")
        self.assert_usage(["--if", NO_IF], "a command is required")
        self.assert_usage(["--if", NO_IF, "engage"], "engage needs --mode")
        self.assert_usage(["--if", NO_IF, "reset", "--mode", "T"], "--mode is for engage only")
        self.assert_usage(["--if", NO_IF, "status", "reset"], "one command only")
        self.assert_usage(["--if", NO_IF, "status", "--bogus"], "not expected: --bogus")
        self.assert_usage(["--if", NO_IF, "status", "bogus"], "unknown argument 'bogus'")
        self.assert_usage(["--if", NO_IF, "status", "--console"], "--console: 1 required N missing")
        # profile NAME|INDEX (CONTROL_SPEC 8): an index 0..3, a name only with the box's image.
        self.assert_usage(["--if", NO_IF, "profile"], "profile needs a NAME or an INDEX 0..3")
        self.assert_usage(["--if", NO_IF, "profile", "4"], "profile: an INDEX is 0..3, got '4'")
        self.assert_usage(["--if", NO_IF, "profile", "novice"], "a name needs --image FILE")
        self.assert_usage(["--if", NO_IF, "status", "--image", "x.cbp"], "--image is for profile NAME only")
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
        self.assert_usage(["--if", NO_IF, "status", "--keys"], "--keys: 1 required FILE missing")
        self.assert_usage(["--if", NO_IF, "status", "--keys", ""], "--keys wants a key store file")
        # status --follow: status only, and not with --wait-state.
        self.assert_usage(["--if", NO_IF, "reset", "--follow"], "--follow is for status only, not reset")
        self.assert_usage(["--if", NO_IF, "--follow", "engage", "--mode", "T"],
                          "--follow is for status only, not engage")
        self.assert_usage(["--if", NO_IF, "disengage", "--follow", "--json"], "--follow is for status only")
        self.assert_usage(["--if", NO_IF, "status", "--follow", "--wait-state", "IDLE"],
                          "--follow and --wait-state: one or the other")
        self.assert_usage(["--if", NO_IF, "--follow"], "a command is required")

    def test_key_stores_that_cannot_be_used_exit_1_before_the_bus(self):
        with tempfile.TemporaryDirectory() as d:
            state = pathlib.Path(d) / "console.state"
            loose = store(d, [f"console 1 {KEY_HEX}"], mode=0o640, name="loose.keys")
            no_console = store(d, [f"master 1 {KEY_HEX}"], name="master_only.keys")
            garbled = store(d, ["console 1 nothex"], name="garbled.keys")
            cases = [
                (["--keys", str(pathlib.Path(d) / "missing.keys"), "status"], "missing.keys"),
                (["--keys", loose, "status"], "mode 0640"),
                (["--keys", garbled, "reset"], "line 2"),
                (["--keys", no_console, "engage", "--mode", "T"], "has no console key"),
                (["--keys", no_console, "status"], "has no console key"),
            ]
            for args, needle in cases:
                with self.subTest(args=args):
                    r = run(CONSOLE, "--if", NO_IF, "--state-file", str(state), "--timeout", "0.05", *args)
                    self.assertEqual(r.returncode, 1, r.stderr)
                    self.assertIn(needle, r.stderr)
                    self.assertNotIn(NO_IF, r.stderr)  # judged before any interface
                    self.assertNotIn(KEY_HEX, r.stdout + r.stderr)
                    self.assertFalse(state.exists())
            # Without a console key a DISENGAGE still goes out (unsealed): it reaches the interface.
            r = run(CONSOLE, "--if", NO_IF, "--state-file", str(state), "--timeout", "0.05", "--keys", no_console,
                    "disengage")
            cannot_open(self, r)
            # A good store, and the committed TEST store (0644 in a checkout, accepted: public keys).
            for keys in (store(d, [f"master 2 {KEY_HEX}", f"slave 2 {KEY_HEX}", f"console 2 {KEY_HEX}"]),
                         str(REPO / "config" / "test.keys")):
                with self.subTest(keys=keys):
                    r = run(CONSOLE, "--if", NO_IF, "--state-file", str(state), "--timeout", "0.05", "--keys", keys,
                            "status")
                    cannot_open(self, r)
                    self.assertNotIn(KEY_HEX, r.stdout + r.stderr)

    def test_valid_flags_reach_the_interface_and_send_nothing_when_it_cannot_open(self):
        with tempfile.TemporaryDirectory() as d:
            state = pathlib.Path(d) / "console.state"
            cases = [
                ["status", "--json"],
                ["status", "--follow"],
                ["status", "--follow", "--json", "--console", "1"],
                ["--console", "3", "engage", "--mode", "C", "--wait-state", "ACTIVE"],
                ["--console=2", "engage", "--mode=T", "--wait-state=ACTIVE", "--seq=7", "--session=0xab"],
                ["--console", "0", "--session", "0xFFFFFFFFFFFFFFFF", "--seq", "65535", "reset"],
                ["--session", "1", "--seq", "0", "engage", "--mode", "u"],
                ["disengage"],  # sent at once when the interface opens: here it cannot
            ]
            for args in cases:
                with self.subTest(args=args):
                    r = run(CONSOLE, f"--if={NO_IF}", f"--state-file={state}", "--timeout=0.05", *args)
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


class Record(unittest.TestCase):
    def test_keys_and_verify(self):
        with tempfile.TemporaryDirectory() as d:
            out = str(pathlib.Path(d) / "bus.log")
            r = run(RECORD, "--help")
            self.assertEqual(r.returncode, 0)
            self.assertIn("--verify", r.stdout)
            self.assertIn("--keys FILE", r.stdout)
            r = run(RECORD, "--if", NO_IF, "-o", out, "--keys", str(REPO / "config" / "test.keys"))
            self.assertEqual(r.returncode, 2, r.stderr)
            self.assertIn("--keys is for --verify", r.stderr)
            self.assertIn("usage: cutbox-record", r.stderr)
            for args, needle in ((["--if", NO_IF], "-o FILE is required"), (["-o", out], "--if is required"),
                                 (["--if", f"{NO_IF},", "-o", out], "--if: empty interface name"),
                                 (["--if", NO_IF, "-o", out, "--batch-ms=0"], "--batch-ms wants 1..1000"),
                                 (["--if", NO_IF, "-o", out, "--seconds", "0"], "--seconds wants a positive number"),
                                 (["--if", NO_IF, "-o", out, "--bogus"], "not expected: --bogus")):
                with self.subTest(args=args):
                    r = run(RECORD, *args)
                    self.assertEqual(r.returncode, 2, r.stderr)
                    self.assertIn(needle, r.stderr)
                    self.assertIn("usage: cutbox-record", r.stderr)
            r = run(RECORD, f"--if={NO_IF}", "-o", out, "--seconds=0.1", "--batch-ms=5")
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn(NO_IF, r.stderr)
            r = run(RECORD, "--if", NO_IF, "-o", out, "--verify", "--keys", str(pathlib.Path(d) / "missing.keys"))
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("missing.keys", r.stderr)
            r = run(RECORD, "--if", NO_IF, "-o", out, "--verify", "--keys", store(d, [f"master 1 {KEY_HEX}"]))
            self.assertEqual(r.returncode, 1, r.stderr)
            self.assertIn("has no console key", r.stderr)
            for extra in ([], ["--keys", store(d, [f"console 7 {KEY_HEX}"], name="c.keys")]):
                with self.subTest(extra=extra):
                    r = run(RECORD, "--if", NO_IF, "-o", out, "--seconds", "0.1", "--verify", *extra)
                    self.assertEqual(r.returncode, 1, r.stderr)
                    self.assertIn(NO_IF, r.stderr)
                    self.assertNotIn(KEY_HEX, r.stdout + r.stderr)
            self.assertFalse(pathlib.Path(out).exists())


class Sim(unittest.TestCase):
    def assert_usage(self, args, needle):
        r = run(SIM, *args)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("usage: cutbox-sim", r.stderr)
        self.assertIn(needle, r.stderr)

    def test_help_names_the_enabling_chain_and_lie_enabled(self):
        r = run(SIM, "--help")
        self.assertEqual(r.returncode, 0)
        self.assertEqual(r.stderr, "")
        for flag in ("--params FILE", "--image FILE", "--store FILE", "--watchdog-ms N", "--keys PATH"):
            self.assertIn(flag, r.stdout)
        self.assertIn("--chain-open-after-ms N", r.stdout)
        self.assertIn("SIGUSR1", r.stdout)
        self.assertIn("lie_enabled", r.stdout)

    def test_usage_errors_exit_2(self):
        self.assert_usage(["--role", "master", "--if", NO_IF, "--chain-open-after-ms", "100"],
                          "--chain-open-after-ms is for --role slave")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--chain-open-after-ms", "soon"],
                          "--chain-open-after-ms wants 0..3600000 ms")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--chain-open-after-ms"],
                          "--chain-open-after-ms: 1 required N missing")
        self.assert_usage(["--role=slave", f"--if={NO_IF}", "--chain-open-after-ms=soon"],
                          "--chain-open-after-ms wants 0..3600000 ms")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--bogus"], "not expected: --bogus")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--params", "a.toml", "--image", "b.cbp"],
                          "--params excludes --image")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--store", "s", "--image", "b.cbp"],
                          "excludes")
        self.assert_usage(["--role", "slave", "--if", NO_IF, "--bad", "lie"], "unknown misbehaviour 'lie'")

    def test_valid_flags_reach_the_interface(self):
        for args in (["--role", "slave", "--chain-open-after-ms", "500"],
                     ["--role", "slave", "--bad", "lie_enabled,ignore_hold"],
                     ["--role", "master", "--bad", "lie_enabled"],
                     ["--role=slave", "--chain-open-after-ms=500", "--bad=lie_enabled"]):
            with self.subTest(args=args):
                r = run(SIM, "--if", NO_IF, "--seconds", "0.1", *args)
                cannot_open(self, r)


class Soak(unittest.TestCase):
    def test_usage_errors_exit_2(self):
        for args, needle in ((["--minutes", "0"], "the duration must be a positive number"),
                             (["--minutes=x"], "the duration must be a positive number"),
                             (["--hours", "1", "--minutes", "1"], "--hours and --minutes given twice"),
                             (["--seed", "one"], "--seed needs a whole number"),
                             (["--hours", "2000"], "at most 4e9 cycles"),
                             (["--minutes"], "--minutes: 1 required M missing")):
            with self.subTest(args=args):
                r = run(SOAK, *args)
                self.assertEqual(r.returncode, 2, r.stderr)
                self.assertEqual(r.stdout, "")
                self.assertIn(needle, r.stderr)
                self.assertIn("usage: cutbox-soak [--hours H | --minutes M]", r.stderr)


if __name__ == "__main__":
    unittest.main()
