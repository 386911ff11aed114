"""Shared fixtures of the monitor's tests: the DBC, trial logs made by
cutbox-trial (simulated time, no bus), and BOX_STATUS frames encoded from
values (to write a fault into a log the simulation would not produce)."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "host_tools", "monitor"))
sys.path.insert(0, os.path.join(ROOT, "host_tools", "analysis"))

sys.path.insert(0, os.path.join(ROOT, "tests", "vcan"))

import v2frames  # noqa: E402
from cutbox_analysis.canlog import Database  # noqa: E402

DBC = os.path.join(ROOT, "config", "cutbox.dbc")
BIN = os.environ.get("CUTBOX_BIN_DIR", os.path.join(ROOT, "build", "release", "bin"))
MONITOR = os.path.join(ROOT, "host_tools", "monitor", "cutbox-monitor")
_DB = None
_CODEC = None


def db() -> Database:
    global _DB
    if _DB is None:
        _DB = Database(DBC)
    return _DB


def trial_log(out_dir: str, mode: str = "U", shape: str = "L", trace: bool = True) -> str:
    """A trial's candump log (1 kHz, both buses; BOX_TRACE on the master bus when trace)."""
    argv = [os.path.join(BIN, "cutbox-trial"), "--mode", mode, "--shape", shape, "--subject", "1", "--out", out_dir,
            "--no-metrics", "--no-csv", "--quiet"]
    if trace:
        src = os.path.join(out_dir + ".trace.toml")
        with open(src, "w") as fh:
            fh.write("[trace]\nenable = true\n")
        argv += ["--params", src]
    subprocess.run(argv, check=True)
    return os.path.join(out_dir, "trial.log")


def encode(name: str, values: dict, counter: int) -> bytes:
    """A frame of message `name` with these physical values (others 0), its alive
    counter and E2E CRC, by the vcan tests' codec (no MAC: the monitor does not
    verify it)."""
    global _CODEC
    if _CODEC is None:
        _CODEC = v2frames.Codec(DBC)
    return _CODEC.encode(name, values, counter)


def candump_line(t: float, iface: str, can_id: int, data: bytes, fd: bool = True) -> str:
    sep = "##1" if fd else "#"
    return f"({t:.6f}) {iface} {can_id:03X}{sep}{data.hex().upper()}\n"


def fault_tail(last_t: float, cycle: int, n: int = 30, fault: str = "SLAVE_TIMEOUT", sub: int = 1,
               period: float = 0.001) -> list:
    """candump lines: n BOX_STATUS page-0 frames in FAULT(fault, sub) after last_t, the slave absent."""
    d = db()
    codes = {v: k for k, v in d.value_names("BOX_STATUS", "FaultCode").items()}
    sid = d.message("BOX_STATUS").can_id
    out = []
    for i in range(n):
        vals = {"State": 4, "Mode": 2, "Page": 0, "FaultCode": codes[fault], "FaultSub": sub, "Cycle": cycle + 10 * i,
                "FaultCycle": cycle, "AbsentNodes": 2, "MasterAgeCycles": 1, "SlaveAgeCycles": 255, "ChainClosed": 1}
        out.append(candump_line(last_t + (i + 1) * 10 * period, "vcan0", sid, encode("BOX_STATUS", vals, 200 + i)))
    return out


def tmpdir() -> str:
    return tempfile.mkdtemp(prefix="cutbox-monitor-test.")
