#!/usr/bin/python3
"""The install and the Debian package (issue 16): a build installed into a
scratch root (host_tools/package/stage) has the FHS layout, its tools run from
there on their own data (no source path: the source tree is hidden from them
by CUTBOX_DATA_DIR being unset and the binaries holding no source path), the
installed unit verifies, the example gateway builds against the installed
CMake package, cutbox-doctor's JSON has every field, and the .deb that cpack
makes passes lintian without errors.

Environment: CUTBOX_BUILD_DIR (a build configured with CMAKE_INSTALL_PREFIX=/usr),
CUTBOX_SOURCE_DIR. Writes under $CUTBOX_BUILD_DIR/package-test/.
"""

import glob
import json
import os
import pathlib
import shutil
import stat
import subprocess
import sys
import time
import unittest

SRC = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR") or pathlib.Path(__file__).resolve().parents[2])
BUILD = pathlib.Path(os.environ.get("CUTBOX_BUILD_DIR") or SRC / "build" / "release")
WORK = BUILD / "package-test"
ROOT = WORK / "root"
USR = ROOT / "usr"
SHARE = USR / "share" / "cutbox"
CXX_TOOLS = ["cutbox", "cutbox-param", "cutbox-keys", "cutbox-console", "cutbox-sim", "cutbox-record",
             "cutbox-conformance", "cutbox-dbc", "cutbox-frames", "cutbox-busload", "cutbox-law", "cutbox-faults",
             "cutbox-trial", "cutbox-replay", "cutbox-soak", "cutbox-demo"]
INSTALLED_TOOLS = CXX_TOOLS + ["cutbox-doctor", "cutbox-analyze"]


def env_without_source():
    env = {k: v for k, v in os.environ.items() if not k.startswith("CUTBOX_")}
    env["PATH"] = f"{USR / 'bin'}:/usr/bin:/bin"
    return env


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env_without_source(),
                          check=False, timeout=kw.pop("timeout", 300), **kw)


class Installed(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        WORK.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        r = subprocess.run([str(SRC / "host_tools" / "package" / "stage"), str(BUILD), str(ROOT)],
                           capture_output=True, text=True, check=False)
        cls.stage_s = time.monotonic() - t0
        if r.returncode != 0:
            raise AssertionError(f"stage failed:\n{r.stdout}\n{r.stderr}")
        print(f"package_test: measure: {r.stdout.strip()} in {cls.stage_s:.1f} s", flush=True)

    def test_fhs_layout(self):
        for t in INSTALLED_TOOLS:
            p = USR / "bin" / t
            self.assertTrue(os.access(p, os.X_OK), p)
        for f in ["config/cutbox.dbc", "config/params.toml", "config/models.toml", "config/profiles/novice.toml",
                  "config/profiles/expert.toml", "config/profiles/emulator.toml", "config/default.cbp",
                  "config/emulator.cbp", "host_tools/analysis/cutbox-analyze", "commit"]:
            self.assertTrue((SHARE / f).is_file(), f)
        for f in ["lib/systemd/system/cutbox.service", "lib/systemd/network/80-cutbox-master.network",
                  "lib/systemd/network/80-cutbox-slave.network", "usr/share/doc/cutbox/README.md",
                  "usr/share/doc/cutbox/docs/device_contract.md", "usr/share/doc/cutbox/copyright",
                  "usr/include/cutbox/node/gateway.h", "usr/include/cutbox/params_generated.h"]:
            self.assertTrue((ROOT / f).is_file(), f)
        self.assertEqual(glob.glob(str(USR / "lib" / "*" / "cmake" / "cutbox" / "cutbox-config.cmake")) != [], True)
        self.assertEqual(stat.S_IMODE((ROOT / "etc" / "cutbox").stat().st_mode), 0o700)
        self.assertTrue((ROOT / "var" / "lib" / "cutbox").is_dir())
        self.assertEqual(list(ROOT.rglob("__pycache__")), [])
        for t in INSTALLED_TOOLS:  # help2man's, from --help (config/CMakeLists.txt)
            self.assertTrue((USR / "share" / "man" / "man1" / f"{t}.1.gz").is_file(), f"no manual page for {t}")

    def test_no_source_or_build_path_in_the_binaries(self):
        for t in CXX_TOOLS:
            data = (USR / "bin" / t).read_bytes()
            for path in (str(SRC), str(BUILD)):
                self.assertNotIn(path.encode(), data, f"{t} holds {path}")

    def test_tools_run_on_their_installed_data(self):
        for t in INSTALLED_TOOLS:
            r = run([USR / "bin" / t, "--version"])
            self.assertEqual(r.returncode, 0, f"{t}: {r.stderr}")
            self.assertTrue(r.stdout.startswith(t + " ") and "parameter schema 0x" in r.stdout, r.stdout)
        # The installed schema compiles to exactly the installed default image.
        img = WORK / "default.cbp"
        r = run([USR / "bin" / "cutbox-param", "compile", SHARE / "config" / "params.toml", "-o", img])
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(img.read_bytes(), (SHARE / "config" / "default.cbp").read_bytes())
        r = run([USR / "bin" / "cutbox-dbc"])
        self.assertEqual(r.stdout, (SHARE / "config" / "cutbox.dbc").read_text())
        # A trial finds its models and its analysis under share/cutbox.
        out = WORK / "trial"
        shutil.rmtree(out, ignore_errors=True)
        r = run([USR / "bin" / "cutbox-trial", "--mode", "U", "--shape", "L", "--subject", "1", "--out", out])
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        metrics = json.loads((out / "metrics.json").read_text())
        self.assertIn(str(SHARE / "config" / "models.toml"), json.dumps(metrics))
        self.assertGreater(metrics["time_s"], 0.0)  # the installed cutbox-analyze ran on the log
        self.assertEqual(metrics["outcome"], "completed", metrics)
        # The monitor finds its DBC, its modules and its page under share/cutbox.
        r = run([USR / "bin" / "cutbox-monitor", "--log", out / "trial.log", "--speed", "0", "--no-http", "--summary",
                 "--quiet", "--journal", "off"])
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        doc = json.loads(r.stdout)
        self.assertEqual((doc["state"], doc["mode"]), ("ACTIVE", "U"))
        self.assertIn("state ENGAGE -> ACTIVE (U)", [e["text"] for e in doc["events"]])
        self.assertTrue((SHARE / "host_tools" / "monitor" / "web" / "vendor" / "uPlot.iife.min.js").is_file())

    def test_the_installed_unit_verifies_and_names_installed_paths(self):
        unit = (ROOT / "lib" / "systemd" / "system" / "cutbox.service").read_text()
        self.assertIn("ExecStart=/usr/bin/cutbox ", unit)
        self.assertIn("--store /var/lib/cutbox/params.store", unit)
        self.assertIn("LoadCredential=cutbox.keys:/etc/cutbox/cutbox.keys", unit)
        self.assertIn("Restart=no", unit)
        # systemd-analyze verify checks that ExecStart's binary exists: the copy
        # names the staged one (a --root= tree would need a whole systemd in it).
        copy = WORK / "cutbox.service"
        copy.write_text(unit.replace("ExecStart=/usr/bin/cutbox ", f"ExecStart={USR}/bin/cutbox "))
        r = run(["systemd-analyze", "verify", "--man=no", copy])
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertEqual(r.stderr.strip(), "", "systemd-analyze verify warns")
        mon = (ROOT / "lib" / "systemd" / "system" / "cutbox-monitor.service").read_text()
        self.assertIn("ExecStart=/usr/bin/cutbox-monitor --if can0 --if can1 ", mon)
        exec_line = next(x for x in mon.splitlines() if x.startswith("ExecStart="))
        self.assertNotIn("--allow-requests", exec_line, "the installed monitor only listens")
        copy = WORK / "cutbox-monitor.service"
        copy.write_text(mon.replace("ExecStart=/usr/bin/cutbox-monitor ", f"ExecStart={USR}/bin/cutbox-monitor "))
        r = run(["systemd-analyze", "verify", "--man=no", copy])
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertEqual(r.stderr.strip(), "", "systemd-analyze verify warns on cutbox-monitor.service")
        for role, iface in (("master", "can0"), ("slave", "can1")):
            net = (ROOT / "lib" / "systemd" / "network" / f"80-cutbox-{role}.network").read_text()
            self.assertIn(f"Name={iface}", net)
            self.assertIn("BitRate=1000000", net)
            self.assertIn("DataBitRate=5000000", net)
            self.assertIn("FDMode=yes", net)

    def test_the_example_gateway_built_against_the_installed_package(self):
        cache = (ROOT / "example" / "build" / "CMakeCache.txt").read_text()
        self.assertIn(f"cutbox_DIR:PATH={USR}/lib", cache)  # the staged package, not the build tree
        r = run([ROOT / "example" / "cutbox-example-gateway", "--role", "slave"])
        self.assertEqual(r.returncode, 2)
        self.assertIn("--if and --image are required", r.stderr)

    def test_doctor_json_has_every_field_and_exits_by_its_worst_finding(self):
        r = run([USR / "bin" / "cutbox-doctor", "--json", "--cyclictest-seconds", "0", "--master-if", "cbxnone0",
                 "--slave-if", "cbxnone1", "--store", WORK / "no.store", "--keys", WORK / "no.keys"])
        doc = json.loads(r.stdout)
        for key in ("tool", "version", "cpu", "priority", "exit_code", "worst", "findings"):
            self.assertIn(key, doc)
        self.assertEqual(r.returncode, doc["exit_code"])
        areas = {f["area"] for f in doc["findings"]}
        self.assertTrue({"kernel", "limits", "can master", "can slave", "store", "keys", "unit", "latency"} <= areas,
                        areas)
        for f in doc["findings"]:
            self.assertEqual(set(f), {"area", "check", "status", "value", "want", "fix"}, f)
            self.assertIn(f["status"], ("OK", "INFO", "WARN", "FAIL"))
            if f["status"] in ("WARN", "FAIL"):
                self.assertTrue(f["fix"], f)
        # A missing interface, store and keys are failures: exit 3.
        self.assertEqual(doc["worst"], "FAIL")
        self.assertEqual(r.returncode, 3)
        names = {(f["area"], f["check"]): f for f in doc["findings"]}
        self.assertEqual(names[("can master", "cbxnone0 present")]["status"], "FAIL")
        self.assertEqual(names[("store", "present")]["status"], "FAIL")
        r = run([USR / "bin" / "cutbox-doctor", "--cpu", "999"])
        self.assertEqual(r.returncode, 2)
        self.assertIn("--cpu 999", r.stderr)


class Package(unittest.TestCase):
    def test_cpack_deb_passes_lintian(self):
        out = WORK / "deb"
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.monotonic()
        r = subprocess.run(["cpack", "-G", "DEB", "-B", str(out), "--config", str(BUILD / "CPackConfig.cmake")],
                           capture_output=True, text=True, check=False, cwd=BUILD)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        debs = glob.glob(str(out / "*.deb"))
        self.assertEqual(len(debs), 1, debs)
        deb = debs[0]
        print(f"package_test: measure: {os.path.basename(deb)}: {os.path.getsize(deb) / 1e6:.2f} MB, cpack "
              f"{time.monotonic() - t0:.1f} s", flush=True)
        info = subprocess.run(["dpkg-deb", "-f", deb, "Depends"], capture_output=True, text=True, check=True).stdout
        for dep in ("libc6", "libstdc++6", "libnettle8", "python3"):
            self.assertIn(dep, info)
        if not shutil.which("lintian"):
            self.fail("lintian is not installed (host_tools/setup installs it)")
        r = subprocess.run(["lintian", "--no-tag-display-limit", deb], capture_output=True, text=True, check=False)
        print("package_test: lintian:\n" + (r.stdout or "(no output)"), flush=True)
        errors = [line for line in r.stdout.splitlines() if line.startswith("E:")]
        self.assertEqual(errors, [], r.stdout)
        # The one warning left is deliberate: the link keys' directory is root-only (0700).
        warnings = [line for line in r.stdout.splitlines() if line.startswith("W:")]
        self.assertEqual(warnings, ["W: cutbox: non-standard-dir-perm 0700 != 0755 [etc/cutbox/]"], r.stdout)


if __name__ == "__main__":
    unittest.main(verbosity=2)
