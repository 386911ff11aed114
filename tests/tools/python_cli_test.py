"""The command-line conventions of cutbox's Python and bash tools,
the same as the C++ tools' (rtos_shim/command_line.h):

  --help       usage and options on stdout, nothing on stderr, exit 0;
  a bad flag   the problem named and the usage on stderr, nothing on stdout, exit 2;
  --opt=value  parsed as --opt value (a bad value so given is named);
  --op         an abbreviation of an option is an unknown option (argparse's
               allow_abbrev=False), as CLI11 has it;
  --version    "<prog> <git commit> (parameter schema 0x<hash> v<N>)" on stdout, exit 0,
               the hash and version those of the build (kParamSchemaHash and
               kParamSchemaVersion of $CUTBOX_BUILD_DIR/generated/cutbox/params_generated.h)
               or, without a build, as host_tools/params/gen_params.py computes them.

Only argument handling: no CAN bus, no user-mode-linux, no build; every command
here must answer before anything needs them (a tool that went on would fail
its own way, or time out). The commands run two at a time before the checks.

Run with /usr/bin/python3 -m unittest -v python_cli_test (from tests/tools).
"""

import concurrent.futures
import importlib.util
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import unittest

REPO = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR") or pathlib.Path(__file__).resolve().parents[2])
PYTHON = sys.executable or "/usr/bin/python3"
NOWHERE = "/nonexistent/cutbox-python-cli-test"  # a path no tool gets to open
TMP = tempfile.TemporaryDirectory(prefix="python_cli_test.")  # where a tool that went on would write


def tool(path):
    return str(REPO / path)


# prog (as its usage and --version name it), command, the arguments that make
# the command line valid but for a "--bogus" put before them (argparse reports
# missing required arguments before unknown ones), and (args, what stderr must
# name) of bad values.
PYTHON_TOOLS = [
    ("gen_params.py", [PYTHON, tool("host_tools/params/gen_params.py")],
     ["--schema", tool("config/params.toml"), "--header", f"{TMP.name}/h.h", "--source", f"{TMP.name}/s.cc"],
     [(["--schema"], "--schema"),
      # no abbreviations (allow_abbrev=False), as in the C++ tools
      (["--sche", tool("config/params.toml"), "--header", f"{TMP.name}/h.h", "--source", f"{TMP.name}/s.cc"],
       "--sche")]),
    ("cutbox_version.py", [PYTHON, tool("host_tools/support/cutbox_version.py")], ["x"], []),
    ("gen_networkd.py", [PYTHON, tool("host_tools/params/gen_networkd.py")],
     ["--schema", tool("config/params.toml"), "--out-dir", f"{TMP.name}/network"],
     [(["--schema"], "--schema"), (["--schema", tool("config/params.toml")], "--out-dir")]),
    ("cutbox-doctor", [PYTHON, tool("host_tools/doctor/cutbox-doctor")], ["--cyclictest-seconds", "0"],
     [(["--cpu", "x"], "--cpu"), (["--priority", "99"], "--priority 99"), (["--cpu", "4096"], "--cpu 4096"),
      (["--cyclictest-seconds=-1"], "--cyclictest-seconds")]),
    ("cutbox-monitor", [PYTHON, tool("host_tools/monitor/cutbox-monitor")], ["--log", NOWHERE],
     [(["--log", NOWHERE, "--speed", "-1"], "--speed"), (["--log", NOWHERE, "--port=70000"], "--port"),
      (["--log", NOWHERE, "--allow-requests"], "--allow-requests"), (["--follow"], "--follow"),
      (["--log", NOWHERE, "--follo", NOWHERE], "--follo")]),
    ("monitor-cpu", [PYTHON, tool("host_tools/bench/monitor-cpu")], [],
     [(["--seconds", "0"], "--seconds"), (["--clients=x"], "--clients")]),
    ("busrun.py", [PYTHON, tool("host_tools/vcan/busrun.py")], [NOWHERE],
     [([NOWHERE, "--period-us=fast"], "--period-us")]),
    ("make_seeds.py", [PYTHON, tool("tests/fuzz/make_seeds.py")], ["--out", f"{TMP.name}/corpus"],
     [(["--out"], "--out"), (["--ou", f"{TMP.name}/corpus"], "--ou")]),
    ("fake-trial", [PYTHON, tool("tests/study/fake_trial.py")], [],
     [(["--subject=one"], "--subject"), (["--mode", "X", "--subject", "1", "--out", TMP.name], "--mode"),
      (["--mode", "T", "--shape", "L", "--subject", "1"], "--out is required"),
      (["--mode", "T", "--shape", "L", "--subject", "1", "--out", f"{TMP.name}/t", "--set", "no.such=1"],
       "unknown model constant no.such")]),
    ("bus_check.py", [PYTHON, tool("tests/vcan/bus_check.py")], ["engage", NOWHERE, "--period-us", "1000"],
     [(["engage", NOWHERE, "--period-us=1ms"], "--period-us"), (["lunch", NOWHERE, "--period-us", "1"], "lunch")]),
    ("bus_inject.py", [PYTHON, tool("tests/vcan/bus_inject.py")], [NOWHERE, NOWHERE, NOWHERE, "1000"],
     [([NOWHERE, NOWHERE, NOWHERE], "PERIOD_US"), ([NOWHERE, NOWHERE, NOWHERE, "1ms"], "1ms")]),
    ("bus_replay.py", [PYTHON, tool("tests/vcan/bus_replay.py")], ["idle", NOWHERE, NOWHERE, "--period-us", "1000"],
     [(["idle", NOWHERE, NOWHERE, "--period-us=x"], "--period-us"),
      (["nap", NOWHERE, NOWHERE, "--period-us", "1"], "nap")]),
    ("bus_requests.py", [PYTHON, tool("tests/vcan/bus_requests.py")],
     ["session", NOWHERE, NOWHERE, "--period-us", "1000"],
     [(["auth", NOWHERE, NOWHERE, "--period-us", "1", "--auth-window=many"], "--auth-window")]),
]

BASH_TOOLS = [
    ("stage", [tool("host_tools/package/stage")], [], [([NOWHERE], "usage: host_tools/package/stage")]),
    ("run-bench", [tool("host_tools/bench/run-bench")], [], [([NOWHERE, NOWHERE], "one BUILD_DIR only")]),
    ("bench-all", [tool("host_tools/bench/bench-all")], [],
     [(["--cycles=many"], "--cycles"), (["--cycles"], "--cycles needs a value")]),
    ("loop-vs-cyclictest", [tool("host_tools/bench/loop-vs-cyclictest")], [],
     [(["--priority=99"], "--priority"), (["--rounds", "x"], "--rounds"), (["--cpu"], "--cpu needs a value")]),
    ("run-fuzz", [tool("host_tools/fuzz/run-fuzz")], [],
     [(["--seconds=x"], "--seconds"), (["--jobs", "0"], "--jobs"), (["--targets=frame,box"], "frame,box"),
      (["--seconds"], "--seconds needs a value")]),
    ("run-main", [tool("host_tools/run-main")], [],
     [(["--shape=circle"], "--shape"), (["--out"], "--out"), ([NOWHERE], NOWHERE),
      (["--monitor", "--monitor-port", "x"], "--monitor-port"), (["--monitor-port"], "--monitor-port needs")]),
    ("with-vcan", [tool("host_tools/with-vcan")], ["--", "true"],
     [(["--route=moon", "--", "true"], "--route"), (["--timeout", "0", "--", "true"], "--timeout"),
      (["true"], "--"), (["--"], "no command")]),
    ("main-job.sh", [tool("host_tools/vcan/main-job.sh")], [],
     [(["--shape=circle"], "--shape"), (["--out="], "--out"), (["--shape"], "--shape needs a value"),
      (["--monitor-log"], "--monitor-log needs a file")]),
    ("measure.sh", [tool("host_tools/vcan/measure.sh")], [],
     [(["--route=moon"], "--route"), (["--timeout", "x"], "--timeout"), (["--route"], "--route needs a value")]),
]

TOOLS = PYTHON_TOOLS + BASH_TOOLS
# -h and an unknown --flag=value too: each bash tool parses by hand; argparse
# does it alike for every Python tool (those two are the quick ones to start).
FULL = {t[0] for t in BASH_TOOLS} | {"gen_params.py", "cutbox_version.py"}


def expected_schema():
    """("XXXXXXXX", "N"): the build's kParamSchemaHash and kParamSchemaVersion, else gen_params' of params.toml."""
    build = os.environ.get("CUTBOX_BUILD_DIR")
    if build:
        text = (pathlib.Path(build) / "generated" / "cutbox" / "params_generated.h").read_text()
        h = re.search(r"kParamSchemaHash = 0x([0-9A-Fa-f]{8})u;", text)
        v = re.search(r"kParamSchemaVersion = (\d+)u;", text)
        assert h and v, "no kParamSchemaHash / kParamSchemaVersion in the build's params_generated.h"
        return h.group(1).upper(), v.group(1)
    spec = importlib.util.spec_from_file_location("gen_params", REPO / "host_tools" / "params" / "gen_params.py")
    gen = importlib.util.module_from_spec(spec)
    sys.modules["gen_params"] = gen  # dataclasses look the module up by name
    spec.loader.exec_module(gen)
    schema = gen.load_schema(str(REPO / "config" / "params.toml"))
    return f"{gen.schema_hash(schema):08X}", str(schema.version)


ENV = {k: v for k, v in os.environ.items() if k not in ("CUTBOX_GIT_COMMIT", "CUTBOX_VCAN_ROUTE")}
RESULTS = {}


def run(args, env=None):
    try:
        return subprocess.run(args, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
                              env=env or ENV, check=False)
    except subprocess.TimeoutExpired as e:  # a tool that went on instead of answering
        return subprocess.CompletedProcess(args, -1, e.stdout or "", f"timed out: {e}")


def setUpModule():  # pylint: disable=invalid-name
    jobs = {}
    for prog, cmd, valid, bad_values in TOOLS:
        jobs[(prog, "help")] = cmd + ["--help"]
        jobs[(prog, "version")] = cmd + ["--version"]
        # Before the valid arguments: with-vcan's end with "-- CMD", which take anything after them.
        jobs[(prog, "bogus")] = cmd + ["--bogus"] + valid
        if prog in FULL:
            jobs[(prog, "-h")] = cmd + ["-h"]
            jobs[(prog, "bogus=")] = cmd + ["--bogus=1"] + valid
        for i, (args, _) in enumerate(bad_values):
            jobs[(prog, f"bad{i}")] = cmd + args
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        futures = {key: pool.submit(run, args) for key, args in jobs.items()}
        for key, f in futures.items():
            RESULTS[key] = f.result()


def tearDownModule():  # pylint: disable=invalid-name
    TMP.cleanup()


def describe(r):
    return f"{' '.join(map(str, r.args))}: exit {r.returncode}\nstdout: {r.stdout[-2000:]}\nstderr: {r.stderr[-2000:]}"


class Conventions(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.schema_hash, cls.schema_version = expected_schema()

    def test_help_on_stdout_exit_0(self):
        for prog, *_ in TOOLS:
            for key in ("help", "-h") if prog in FULL else ("help",):
                with self.subTest(tool=prog, flag=key):
                    r = RESULTS[(prog, key)]
                    self.assertEqual(r.returncode, 0, describe(r))
                    self.assertEqual(r.stderr, "", describe(r))
                    self.assertTrue(r.stdout.startswith("usage: "), describe(r))
                    self.assertIn(prog, r.stdout.splitlines()[0], describe(r))
                    self.assertIn("--version", r.stdout, describe(r))

    def test_unknown_flag_is_a_usage_error(self):
        for prog, *_ in TOOLS:
            for key in ("bogus", "bogus=") if prog in FULL else ("bogus",):
                with self.subTest(tool=prog, args=key):
                    r = RESULTS[(prog, key)]
                    self.assertEqual(r.returncode, 2, describe(r))
                    self.assertEqual(r.stdout, "", describe(r))
                    self.assertIn("usage: ", r.stderr, describe(r))
                    self.assertIn(prog, r.stderr, describe(r))
                    self.assertIn("--bogus", r.stderr, describe(r))

    def test_bad_values_are_usage_errors_naming_them(self):
        for prog, _, _, bad_values in TOOLS:
            for i, (args, needle) in enumerate(bad_values):
                with self.subTest(tool=prog, args=args):
                    r = RESULTS[(prog, f"bad{i}")]
                    self.assertEqual(r.returncode, 2, describe(r))
                    self.assertEqual(r.stdout, "", describe(r))
                    self.assertIn("usage: ", r.stderr, describe(r))
                    self.assertIn(needle, r.stderr, describe(r))

    def test_version_names_the_commit_and_the_builds_schema(self):
        commit_re = r"[0-9a-f]{7,40}|\S+-g[0-9a-f]{7,40}"
        if not (REPO / ".git").exists():
            commit_re += "|unknown"
        want = re.compile(rf"(?:{commit_re})(?:-dirty)? \(parameter schema 0x{self.schema_hash} "
                          rf"v{self.schema_version}\)\n")
        lines = set()
        for prog, *_ in TOOLS:
            with self.subTest(tool=prog):
                r = RESULTS[(prog, "version")]
                self.assertEqual(r.returncode, 0, describe(r))
                self.assertEqual(r.stderr, "", describe(r))
                self.assertTrue(r.stdout.startswith(prog + " "), describe(r))
                self.assertTrue(want.fullmatch(r.stdout[len(prog) + 1:]), describe(r))
                lines.add(r.stdout[len(prog) + 1:])
        # Python and bash alike: one commit, one schema (unless a file changed in between).
        self.assertLessEqual(len(lines), 2, lines)

    def test_version_takes_the_commit_from_the_environment(self):
        env = dict(ENV, CUTBOX_GIT_COMMIT="0123456789ab-test")
        for prog, cmd, *_ in (PYTHON_TOOLS[0], BASH_TOOLS[0]):
            with self.subTest(tool=prog):
                r = run(cmd + ["--version"], env=env)
                self.assertEqual(r.returncode, 0, describe(r))
                self.assertEqual(r.stdout, f"{prog} 0123456789ab-test (parameter schema 0x{self.schema_hash} "
                                           f"v{self.schema_version})\n")

    def test_nothing_was_written(self):
        self.assertEqual(os.listdir(TMP.name), [])


if __name__ == "__main__":
    unittest.main()
