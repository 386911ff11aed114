"""Process helpers the monitor's tests share (host and guest side)."""

from __future__ import annotations

import json
import os
import subprocess


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (/proc/PID/stat)."""
    with open(f"/proc/{pid}/stat") as fh:
        f = fh.read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def stop(proc: subprocess.Popen, seconds: float = 10.0) -> int:
    """SIGTERM, then SIGKILL after `seconds`; the exit status."""
    proc.terminate()
    try:
        return proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def read_jsonl(path: str) -> list:
    """The objects of a JSON Lines file; [] when it does not exist."""
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return [json.loads(x) for x in fh if x.strip()]
