"""Where the monitor's frames come from: a live SocketCAN interface, a candump
-L log played back (at real speed, faster, or as fast as it reads), or a candump
log still being written (followed as `tail -f` does, from its start).

Each source calls sink(t, iface, can_id, data, fd) per frame, in bus order; t is
the frame's time in seconds (the kernel's receive time live, the log's stamp
otherwise). Lines of a log that do not parse are counted by reason, never
raised (cutbox_analysis.canlog.parse_candump_line).
"""

from __future__ import annotations

import collections
import os
import select
import socket
import struct
import threading
import time

from cutbox_analysis.canlog import parse_candump_line

CAN_RAW_FD_FRAMES = 5
SO_TIMESTAMP = getattr(socket, "SO_TIMESTAMP", 29)  # Linux's value; Python's socket module does not export it
_FRAME = struct.Struct("=IBBBB64s")


def frame_seconds(length: int, fd: bool, nominal_bps: float, data_bps: float) -> float:
    """Worst-case time on the wire of one base-format frame (bit counts as
    host_tools/tools/bus_load.h: ISO 11898-1:2015 with worst-case stuffing),
    CAN FD with bit-rate switch, or classic CAN at the nominal rate."""
    if not fd:
        bits = 44 + 8 * length
        return (bits + (34 + 8 * length - 1) // 4) / nominal_bps
    arb = 17 + 4 + 13
    data = 5 + 8 * length
    data += (17 + 5 + 8 * length - 1) // 4 - 4
    data += 4 + (17 if length <= 16 else 21) + (6 if length <= 16 else 7)
    return arb / nominal_bps + data / data_bps


class Stop:
    def __init__(self):
        self.event = threading.Event()

    def __call__(self) -> bool:
        return self.event.is_set()


class LogStats:
    def __init__(self):
        self.lines = 0
        self.frames = 0
        self.bad = collections.Counter()


def _feed_line(line: str, sink, stats: LogStats) -> float | None:
    stats.lines += 1
    f, why = parse_candump_line(line)
    if f is None:
        if why:
            stats.bad[why] += 1
        return None
    if f.error or f.rtr:
        return None
    stats.frames += 1
    t = f.t_us / 1e6
    sink(t, f.iface, f.can_id, f.data, f.fd)
    return t


def play(path: str, sink, stop: Stop, speed: float = 1.0, stats: LogStats | None = None) -> LogStats:
    """A finished log, paced by its stamps divided by speed (0: no pacing)."""
    stats = stats or LogStats()
    t0_log = t0_wall = None
    with open(path, encoding="ascii", errors="replace") as fh:
        for line in fh:
            if stop():
                break
            t = _feed_line(line, sink, stats)
            if t is None or speed <= 0:
                continue
            if t0_log is None:
                t0_log, t0_wall = t, time.monotonic()
            wait = (t - t0_log) / speed - (time.monotonic() - t0_wall)
            if wait > 0.002:
                time.sleep(wait)
    return stats


def follow(path: str, sink, stop: Stop, poll_s: float = 0.02, wait_s: float = 60.0,
           stats: LogStats | None = None) -> LogStats:
    """A log still being written: read to its end, then wait for more (every
    poll_s), until stop(). Waits up to wait_s for the file to appear; a file
    that shrinks (truncated or replaced) is read again from its start. A line
    is taken only once its newline is written."""
    stats = stats or LogStats()
    deadline = time.monotonic() + wait_s
    while not os.path.exists(path):
        if stop() or time.monotonic() > deadline:
            raise FileNotFoundError(f"{path}: no such candump log (waited {wait_s:.0f} s for it to appear)")
        time.sleep(poll_s)
    fh = open(path, "rb")  # noqa: SIM115 (reopened on truncation)
    ino = os.fstat(fh.fileno()).st_ino
    pending = b""
    try:
        while not stop():
            chunk = fh.read(1 << 16)
            if chunk:
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for raw in lines:
                    _feed_line(raw.decode("ascii", errors="replace"), sink, stats)
                continue
            try:
                st = os.stat(path)
            except FileNotFoundError:
                st = None
            if st is not None and (st.st_ino != ino or st.st_size < fh.tell()):
                fh.close()
                fh = open(path, "rb")  # noqa: SIM115
                ino, pending = os.fstat(fh.fileno()).st_ino, b""
                continue
            time.sleep(poll_s)
    finally:
        fh.close()
    return stats


def live(ifaces: list, sink, stop: Stop, ids=None) -> None:
    """Frames of SocketCAN interfaces (CAN FD enabled), with the kernel's
    receive time (SO_TIMESTAMP), in the order they are read."""
    socks = []
    try:
        for name in ifaces:
            s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
            s.setsockopt(socket.SOL_CAN_RAW, CAN_RAW_FD_FRAMES, 1)
            s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMP, 1)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
            if ids:
                filt = b"".join(struct.pack("=II", i, 0x7FF) for i in sorted(ids))
                s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, filt)
            try:
                s.bind((name,))
            except OSError as e:
                raise OSError(e.errno, f"cannot open CAN interface {name}: {e.strerror}") from e
            socks.append((s, name))
        by_fd = {s.fileno(): (s, n) for s, n in socks}
        anc = socket.CMSG_SPACE(16)
        while not stop():
            ready, _, _ = select.select(list(by_fd), [], [], 0.2)
            for fd in ready:
                s, name = by_fd[fd]
                for _ in range(256):  # drain, without blocking
                    try:
                        buf, cmsgs, _, _ = s.recvmsg(72, anc, socket.MSG_DONTWAIT)
                    except BlockingIOError:
                        break
                    t = time.time()
                    for level, kind, data in cmsgs:
                        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMP and len(data) >= 16:
                            sec, usec = struct.unpack("=qq", data[:16])
                            t = sec + usec / 1e6
                    can_id, length = struct.unpack_from("=IB", buf)
                    if can_id & 0x60000000:  # RTR or error frames
                        continue
                    fd_frame = len(buf) == 72
                    sink(t, name, can_id & 0x1FFFFFFF, bytes(buf[8:8 + length]), fd_frame)
    finally:
        for s, _ in socks:
            s.close()
