"""candump -L logs and their decoding through the project's DBC.

Log format (can-utils `candump -L`, also written by `log2long`'s inverse and
read by `canplayer` and python-can), one frame per line:

    (1700000000.123456) vcan1 111##1<128 hex digits>     CAN FD, flags nibble
    (1700000000.123456) vcan0 123#DEADBEEF               classic CAN
    (1700000000.123456) vcan0 123#R / 123#R4             classic remote frame
    (1700000000.123456) vcan0 123#11223344_E             classic, len8_dlc 0xE

IDs have 3 hex digits (11-bit) or 8 (29-bit; bit 29 = error frame). Lines that
do not parse are counted by reason and skipped (never an exception); blank
lines and lines starting with '#' are ignored.

Decoding. The DBC (config/cutbox.dbc, printed from the protocol table in
firmware/src/protocol.cc by another tool) is read with canmatrix
(python3-canmatrix); it is required: Database() raises DbcError naming the path
when it is missing or unreadable. Bulk decoding is vectorised with numpy from
the signal layouts canmatrix parsed (start bit, length, signedness, factor,
offset); canmatrix's own per-frame Frame.decode runs at ~20 us per frame, 70 s
for an hour of SLAVE_STATE, so it is kept as the reference path
(Database.decode_frame) that the tests compare the bulk path against.

Protocol rules applied (firmware/include/cutbox/protocol.h):
- a signed signal whose raw value is the most negative one (INT32_MIN for the
  32-bit signals, kNaRawI32) is "not available" and decodes to NaN;
- E2E: bytes 0-1 hold CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no
  reflection, xorout 0; check 0x29B1 over "123456789") over bytes 2..len-1
  followed by the message's 16-bit data ID, low byte first. Frames with a bad
  CRC or a length other than the DBC's are dropped and counted. The data ID
  comes from the DBC message attribute `E2EDataId` (any letter case) when present, else from
  KNOWN_DATA_IDS (a copy of protocol.cc's kMessages, checked against that file
  by tests/analysis/test_canlog.py);
- byte 2 is the alive counter: a frame repeating the previous accepted
  counter of that message on that interface is stale (the same sample sent
  again) and dropped (counted).

Multiplexed messages (frames v2: BOX_STATUS by Page, BOX_TRACE by TareSel).
The DBC marks the selector "M" and a page's signals "m<page>" (canmatrix:
signal.multiplex == 'Multiplexor', or the page number). A page's signals share
bits with other pages' signals, so a frame only carries the signals of its own
page: in the bulk path every page signal is NaN in the frames of another page
(as canmatrix's Frame.decode, which leaves them out), and DecodedSeries.stats
counts the frames per page. BOX_STATUS page 1 (every 10th status frame)
carries the box's Session and the consoles' Seq, page 0 the rest of the
diagnostics: box_status_samples() keeps both apart.
"""

from __future__ import annotations

import binascii
import logging
import os
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = [
    "CanFrame",
    "LogStats",
    "FrameSeries",
    "CanLog",
    "DbcError",
    "Database",
    "DecodedSeries",
    "parse_candump_line",
    "read_candump",
    "read_frames_bin",
    "FrameFileError",
    "SLAVE_STATE_BIN",
    "crc16_ccitt_false",
    "KNOWN_DATA_IDS",
    "CAN_FD_LENGTHS",
    "slave_state_samples",
    "box_status_samples",
    "join_u64",
]

CAN_FD_LENGTHS = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF

# E2E data IDs by CAN ID, as in firmware/src/protocol.cc kMessages. Used only
# when the DBC has no E2EDataID attribute for the message.
KNOWN_DATA_IDS = {
    0x100: 0xCB00,  # MASTER_CMD
    0x101: 0xCB01,  # SLAVE_CMD
    0x110: 0xCB02,  # MASTER_STATE
    0x111: 0xCB03,  # SLAVE_STATE
    0x120: 0xCB04,  # OPERATOR_CMD
    0x130: 0xCB05,  # BOX_STATUS
    0x140: 0xCB06,  # BOX_TRACE
    0x150: 0xCB07,  # KEY_HELLO_MASTER
    0x151: 0xCB08,  # KEY_HELLO_SLAVE
    0x152: 0xCB09,  # KEY_HELLO_CONSOLE
    0x158: 0xCB0A,  # KEY_SESSION
}

_MAX_LINE = 512


class CanFrame(NamedTuple):
    t_us: int  # timestamp, microseconds (the log's clock)
    iface: str
    can_id: int  # without the EFF/ERR flag bits
    extended: bool
    fd: bool
    flags: int  # FD flags nibble (bit 0 BRS, bit 1 ESI); 0 for classic
    rtr: bool
    error: bool  # error frame (CAN_ERR_FLAG)
    data: bytes


def parse_candump_line(line: str):
    """One candump -L line -> (CanFrame, None), (None, reason) or (None, None) for
    a blank/comment line. Never raises."""
    if len(line) > _MAX_LINE:
        return None, "line too long"
    s = line.strip()
    if not s or s[0] == "#":
        return None, None
    parts = s.split()
    if len(parts) != 3:
        return None, "not 3 fields"
    ts, iface, frame = parts
    if len(ts) < 3 or ts[0] != "(" or ts[-1] != ")":
        return None, "bad timestamp"
    sec, dot, usec = ts[1:-1].partition(".")
    if not dot or not (sec.isascii() and sec.isdigit()) or not (usec.isascii() and usec.isdigit()) or len(usec) != 6:
        return None, "bad timestamp"
    if len(sec) > 12:  # candump prints 10 digits; more would overflow int64 microseconds
        return None, "bad timestamp"
    t_us = int(sec) * 1_000_000 + int(usec)
    h = frame.find("#")
    if h < 0:
        return None, "no '#'"
    id_txt = frame[:h]
    if len(id_txt) not in (3, 8):
        return None, "bad id"
    if not id_txt.isascii() or not all(ch in "0123456789abcdefABCDEF" for ch in id_txt):
        return None, "bad id"
    raw_id = int(id_txt, 16)
    if len(id_txt) == 3 and raw_id > 0x7FF:
        return None, "bad id"
    extended = len(id_txt) == 8
    error = extended and bool(raw_id & CAN_ERR_FLAG)
    can_id = raw_id & CAN_EFF_MASK if extended else raw_id
    rest = frame[h + 1 :]
    fd = False
    flags = 0
    rtr = False
    if rest.startswith("#"):
        fd = True
        if len(rest) < 2:
            return None, "fd without flags"
        if rest[1] not in "0123456789abcdefABCDEF":
            return None, "bad fd flags"
        flags = int(rest[1], 16)
        hexdata = rest[2:]
    elif rest.startswith("_"):
        return None, "unsupported (CAN XL)"
    elif rest[:1] in ("R", "r"):
        rtr = True
        dlc = rest[1:]
        if dlc and not (len(dlc) == 1 and dlc in "012345678"):
            return None, "bad rtr dlc"
        hexdata = ""
    else:
        hexdata = rest
        u = hexdata.find("_")
        if u >= 0:  # len8_dlc suffix: DATA_<dlc 9..F>, only with 8 data bytes
            suffix = hexdata[u + 1 :]
            hexdata = hexdata[:u]
            if len(suffix) != 1 or suffix.upper() not in "9ABCDEF" or len(hexdata) != 16:
                return None, "bad len8_dlc"
    if len(hexdata) % 2:
        return None, "odd hex length"
    if "." in hexdata:
        return None, "bad hex data"
    try:
        data = bytes.fromhex(hexdata)
    except ValueError:
        return None, "bad hex data"
    if fd:
        if len(data) not in CAN_FD_LENGTHS:
            return None, "bad fd length"
    elif len(data) > 8:
        return None, "classic frame > 8 bytes"
    return CanFrame(t_us, iface, can_id, extended, fd, flags, rtr, error, data), None


@dataclass
class LogStats:
    lines: int = 0
    frames: int = 0
    ignored_lines: int = 0  # blank or comment
    malformed: int = 0
    malformed_by_reason: dict = field(default_factory=dict)
    malformed_examples: list = field(default_factory=list)  # (line number, reason, text) of the first few
    error_frames: int = 0
    remote_frames: int = 0
    filtered: int = 0  # valid frames not asked for (ids / ifaces)
    fast_parsed: int = 0  # lines the column-wise parser took (diagnostic, not in as_dict)

    def as_dict(self) -> dict:
        return {
            "lines": self.lines,
            "frames": self.frames,
            "ignored_lines": self.ignored_lines,
            "malformed": self.malformed,
            "malformed_by_reason": dict(self.malformed_by_reason),
            "malformed_examples": [list(e) for e in self.malformed_examples],
            "error_frames": self.error_frames,
            "remote_frames": self.remote_frames,
            "filtered": self.filtered,
        }


@dataclass
class FrameSeries:
    """All data frames of one CAN ID, in log order."""

    can_id: int
    t_us: np.ndarray  # int64 (n,)
    iface: np.ndarray  # object (n,) of str
    length: np.ndarray  # int16 (n,)
    fd: np.ndarray  # bool (n,)
    data: np.ndarray  # uint8 (n, max length), zero padded

    def __len__(self) -> int:
        return len(self.t_us)

    def select(self, mask) -> "FrameSeries":
        return FrameSeries(self.can_id, self.t_us[mask], self.iface[mask], self.length[mask], self.fd[mask], self.data[mask])


@dataclass
class CanLog:
    path: str
    series: dict  # can_id -> FrameSeries
    stats: LogStats


_HEX = np.full(256, 255, dtype=np.uint8)
for _i, _c in enumerate(b"0123456789"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i
    _HEX[_c - 32] = 10 + _i
_DEC = np.full(256, 255, dtype=np.uint8)
_DEC[48:58] = np.arange(10)
_FD_LEN_OK = np.zeros(65, dtype=bool)
_FD_LEN_OK[list(CAN_FD_LENGTHS)] = True


class _Block:
    """Parsed frames of one chunk of the log (columns)."""

    __slots__ = ("line", "t_us", "iface", "can_id", "fd", "length", "data")

    def __init__(self, line, t_us, iface, can_id, fd, length, data):
        self.line, self.t_us, self.iface, self.can_id = line, t_us, iface, can_id
        self.fd, self.length, self.data = fd, length, data


def _fast_rows(arr, starts, ends, rows):
    """Vectorised parse of lines rows (indices into starts/ends) that all share
    one layout. Returns (ok mask over rows, block of the ok rows)."""
    L = int(ends[rows[0]] - starts[rows[0]])
    # rows x L copy of the lines through a strided view (no rows x L index array)
    G = np.lib.stride_tricks.sliding_window_view(arr, L)[starts[rows]]
    n = len(rows)
    # The separators are in the first 80 columns (timestamp, iface, id); a
    # stray space or '#' further right fails the hex check of the data and the
    # line goes to the scalar parser.
    W = min(L, 80)
    P = G[:, :W]
    sp = P == 32
    good = sp.sum(axis=1) == 2
    p1 = np.argmax(sp, axis=1)
    p2 = W - 1 - np.argmax(sp[:, ::-1], axis=1)
    cols = np.arange(W)
    hm = (P == 35) & (cols[None, :] > p2[:, None])
    good &= hm.any(axis=1)
    h = np.argmax(hm, axis=1)
    fdm = np.zeros(n, dtype=bool)
    inside = h + 1 < L
    fdm[inside] = G[np.flatnonzero(inside), h[inside] + 1] == 35
    ok = np.zeros(n, dtype=bool)
    out = []
    cand = np.flatnonzero(good)
    if cand.size == 0:
        return ok, None
    key = ((p1[cand].astype(np.int64) * 1024 + p2[cand]) * 1024 + h[cand]) * 2 + fdm[cand]
    uk_key, inv = np.unique(key, return_inverse=True)
    uk = [(int(k) // 2 // 1024 // 1024, int(k) // 2 // 1024 % 1024, int(k) // 2 % 1024, int(k) % 2) for k in uk_key]
    for gi, (a, b, c, fd) in enumerate(uk):
        if len(uk) == 1:
            sub = cand
            g = G if len(cand) == n else G[sub]
        else:
            sub = cand[inv.ravel() == gi]
            g = G[sub]
        v = np.ones(len(sub), dtype=bool)
        # timestamp: "(" sec "." usec(6) ")"
        if a < 10 or a - 9 > 12 or g[0, 0] != 40:
            continue
        v &= (g[:, 0] == 40) & (g[:, a - 8] == 46) & (g[:, a - 1] == 41)
        sec = _DEC[g[:, 1 : a - 8]]
        usec = _DEC[g[:, a - 7 : a - 1]]
        v &= np.all(sec != 255, axis=1) & np.all(usec != 255, axis=1)
        # iface: printable ASCII without spaces
        if b <= a + 1:
            continue
        ifb = g[:, a + 1 : b]
        v &= np.all((ifb > 32) & (ifb < 127), axis=1)
        # id: 3 or 8 hex digits
        id_len = c - b - 1
        if id_len not in (3, 8):
            continue
        idh = _HEX[g[:, b + 1 : c]]
        v &= np.all(idh != 255, axis=1)
        if fd:
            if c + 2 >= L:
                continue
            flags = _HEX[g[:, c + 2]]
            v &= flags != 255
            dh = np.take(_HEX, g[:, c + 3 :])
            nhex = L - (c + 3)
        else:
            flags = np.zeros(len(sub), dtype=np.uint8)
            dh = np.take(_HEX, g[:, c + 1 :])
            nhex = L - (c + 1)
        if nhex % 2:
            continue
        nbytes = nhex // 2
        if (fd and (nbytes > 64 or not _FD_LEN_OK[nbytes])) or (not fd and nbytes > 8):
            continue
        v &= np.all(dh != 255, axis=1)
        ident = np.zeros(len(sub), dtype=np.int64)
        for j in range(id_len):
            ident = ident * 16 + idh[:, j]
        if id_len == 3:
            v &= ident <= 0x7FF
        else:
            v &= (ident & CAN_ERR_FLAG) == 0  # error frames: the scalar parser reports them
            ident &= CAN_EFF_MASK
        if not v.any():
            continue
        sv = np.flatnonzero(v)
        t_sec = np.zeros(len(sv), dtype=np.int64)
        for j in range(sec.shape[1]):
            t_sec = t_sec * 10 + sec[sv, j]
        t_usec = np.zeros(len(sv), dtype=np.int64)
        for j in range(6):
            t_usec = t_usec * 10 + usec[sv, j]
        data = np.zeros((len(sv), 64), dtype=np.uint8)
        if nbytes:
            data[:, :nbytes] = (dh[sv, 0::2] << 4) | dh[sv, 1::2]
        iface_rows = np.ascontiguousarray(ifb[sv]).view(f"S{b - a - 1}").ravel()
        uif, iinv = np.unique(iface_rows, return_inverse=True)
        names = np.array([r.decode("ascii") for r in uif], dtype=object)
        ok[sub[sv]] = True
        out.append(
            _Block(
                rows[sub[sv]],
                t_sec * 1_000_000 + t_usec,
                names[iinv.ravel()],
                ident[sv],
                np.full(len(sv), bool(fd)),
                np.full(len(sv), nbytes, dtype=np.int16),
                data,
            )
        )
    return ok, out


def _parse_chunk(buf: bytes, first_line: int, stats: "LogStats", max_examples: int, fast: bool):
    """Parses complete lines of buf (ending with a newline). Returns blocks."""
    arr = np.frombuffer(buf, dtype=np.uint8)
    nl = np.flatnonzero(arr == 10)
    starts = np.concatenate([[0], nl[:-1] + 1]).astype(np.int64)
    ends = nl.astype(np.int64)
    cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    ends = ends - cr
    n_lines = len(starts)
    stats.lines += n_lines
    lengths = ends - starts
    done = np.zeros(n_lines, dtype=bool)
    blocks = []
    if fast and n_lines:
        cand = np.flatnonzero((lengths >= 16) & (lengths <= _MAX_LINE) & (arr[np.minimum(starts, len(arr) - 1)] == 40))
        if cand.size:
            ul, linv = np.unique(lengths[cand], return_inverse=True)
            for li in range(len(ul)):
                rows = cand[linv == li]
                ok, bl = _fast_rows(arr, starts, ends, rows)
                done[rows[ok]] = True
                if bl:
                    blocks.extend(bl)
    n_fast = int(done.sum())
    stats.frames += n_fast
    stats.fast_parsed += n_fast
    rest = np.flatnonzero(~done)
    if rest.size:
        recs = []
        for i in rest:
            line = buf[starts[i] : ends[i]].decode("utf-8", errors="replace")
            frame, reason = parse_candump_line(line)
            if frame is None:
                if reason is None:
                    stats.ignored_lines += 1
                else:
                    stats.malformed += 1
                    stats.malformed_by_reason[reason] = stats.malformed_by_reason.get(reason, 0) + 1
                    if len(stats.malformed_examples) < max_examples:
                        stats.malformed_examples.append((first_line + int(i), reason, line[:120]))
                continue
            stats.frames += 1
            if frame.error:
                stats.error_frames += 1
                continue
            if frame.rtr:
                stats.remote_frames += 1
                continue
            recs.append((int(i), frame))
        if recs:
            data = np.zeros((len(recs), 64), dtype=np.uint8)
            for j, (_, fr) in enumerate(recs):
                data[j, : len(fr.data)] = np.frombuffer(fr.data, dtype=np.uint8)
            blocks.append(
                _Block(
                    np.array([r[0] for r in recs], dtype=np.int64),
                    np.array([r[1].t_us for r in recs], dtype=np.int64),
                    np.array([r[1].iface for r in recs], dtype=object),
                    np.array([r[1].can_id for r in recs], dtype=np.int64),
                    np.array([r[1].fd for r in recs], dtype=bool),
                    np.array([len(r[1].data) for r in recs], dtype=np.int16),
                    data,
                )
            )
    for bl in blocks:
        bl.line = bl.line + first_line
    return blocks, n_lines


def read_candump(path: str, ids=None, ifaces=None, max_examples: int = 5, fast: bool = True,
                 chunk_bytes: int = 32 << 20) -> CanLog:
    """Reads a candump -L log. `ids` / `ifaces` (iterables) keep only those.

    Raises OSError when the file cannot be opened or read; malformed lines are
    counted in stats, never raised. Error and remote frames are counted and not
    kept. Lines that match the regular layout are parsed column-wise with
    numpy (`fast`); every other line goes through parse_candump_line, which
    decides what it is; both give the same frames (tested).
    """
    want_ids = None if ids is None else np.array(sorted(set(int(i) for i in ids)), dtype=np.int64)
    want_if = None if ifaces is None else set(ifaces)
    stats = LogStats()
    kept = []
    line_no = 1
    with open(path, "rb") as f:
        carry = b""
        while True:
            piece = f.read(chunk_bytes)
            if not piece:
                buf = carry
                if buf and not buf.endswith(b"\n"):
                    buf += b"\n"
                carry = b""
            else:
                buf = carry + piece
                cut = buf.rfind(b"\n")
                if cut < 0:
                    carry = buf
                    continue
                buf, carry = buf[: cut + 1], buf[cut + 1 :]
            if buf:
                blocks, n = _parse_chunk(buf, line_no, stats, max_examples, fast)
                line_no += n
                for bl in blocks:
                    keep = np.ones(len(bl.line), dtype=bool)
                    if want_ids is not None:
                        keep &= np.isin(bl.can_id, want_ids)
                    if want_if is not None:
                        keep &= np.array([i in want_if for i in bl.iface], dtype=bool)
                    stats.filtered += int((~keep).sum())
                    if keep.any():
                        kept.append(_Block(*(getattr(bl, k)[keep] for k in _Block.__slots__)))
            if not piece:
                break
    stats.malformed_examples.sort()
    del stats.malformed_examples[max_examples:]
    series = {}
    if kept:
        cat = {k: np.concatenate([getattr(b, k) for b in kept]) for k in _Block.__slots__}
        order = np.argsort(cat["line"], kind="stable")
        cat = {k: v[order] for k, v in cat.items()}
        for can_id in np.unique(cat["can_id"]):
            m = cat["can_id"] == can_id
            width = int(cat["length"][m].max())
            series[int(can_id)] = FrameSeries(
                int(can_id),
                cat["t_us"][m],
                cat["iface"][m],
                cat["length"][m],
                cat["fd"][m],
                np.ascontiguousarray(cat["data"][m][:, :width]),
            )
    return CanLog(path, series, stats)


# ------------------------------------------------------------------ slave_state.bin

SLAVE_STATE_BIN = "slave_state.bin"
_BIN_MAGIC = b"CUTBOXSS"
_BIN_RECORD = np.dtype([("t_us", "<u8"), ("bus", "u1"), ("length", "u1"), ("fd", "u1"), ("brs", "u1"),
                        ("pad", "V4"), ("data", "u1", (64,))])


class FrameFileError(ValueError):
    """slave_state.bin is not one (bad magic, version or record size, truncated)."""


def read_frames_bin(path: str, can_id: int = 0x111) -> CanLog:
    """The frames cutbox-trial wrote to slave_state.bin (host_tools/tools/trial_files.h):
    the SLAVE_STATE frames of its trial.log, the same bytes in the same order,
    as a CanLog with the one series read_candump(trial.log, ids=[can_id])
    gives (interface vcan<bus>, as the log names it). Decoding it
    (slave_state_samples) therefore gives the same samples, bit for bit, without
    parsing the text of the log (tests/analysis/test_canlog.py,
    tests/study/test_study_e2e.py). Raises OSError or FrameFileError."""
    with open(path, "rb") as f:
        head = f.read(16)
        if len(head) != 16 or head[:8] != _BIN_MAGIC:
            raise FrameFileError(f"{path}: not a slave_state.bin (magic)")
        version = int.from_bytes(head[8:12], "little")
        size = int.from_bytes(head[12:16], "little")
        if version != 1 or size != _BIN_RECORD.itemsize:
            raise FrameFileError(f"{path}: version {version}, record size {size}: expected 1, {_BIN_RECORD.itemsize}")
        raw = f.read()
    if len(raw) % size:
        raise FrameFileError(f"{path}: truncated ({len(raw)} bytes of records, not a multiple of {size})")
    rec = np.frombuffer(raw, dtype=_BIN_RECORD)
    n = len(rec)
    stats = LogStats(lines=n, frames=n)
    if n == 0:
        return CanLog(path, {}, stats)
    length = rec["length"].astype(np.int16)
    buses, inv = np.unique(rec["bus"], return_inverse=True)
    names = np.array([f"vcan{int(b)}" for b in buses], dtype=object)
    width = int(length.max())
    series = FrameSeries(int(can_id), rec["t_us"].astype(np.int64), names[inv.ravel()], length,
                         rec["fd"].astype(bool), np.ascontiguousarray(rec["data"][:, :width]))
    return CanLog(path, {int(can_id): series}, stats)


# ------------------------------------------------------------------ CRC


def crc16_ccitt_false(data, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of bytes (binascii.crc_hqx: poly 0x1021, no reflection,
    xorout 0; init 0xFFFF). Check: 0x29B1 for b"123456789"."""
    return binascii.crc_hqx(bytes(data), crc)


def _crc16_rows(rows: np.ndarray) -> np.ndarray:
    """CRC-16/CCITT-FALSE of every row of a uint8 (n, m) array.

    binascii.crc_hqx on a memoryview slice per row: as fast as a table-driven
    loop vectorised over the rows (numpy, one pass per column) on 24 k rows of
    62 bytes (29 ms either way, docs/analysis.md), and the CRC is the library's."""
    rows = np.ascontiguousarray(rows, dtype=np.uint8)
    n, w = rows.shape
    if n == 0 or w == 0:
        return np.full(n, 0xFFFF, dtype=np.uint16)
    mv = memoryview(rows.reshape(-1))
    crc = binascii.crc_hqx
    return np.fromiter((crc(mv[i : i + w], 0xFFFF) for i in range(0, n * w, w)), dtype=np.uint16, count=n)


# ------------------------------------------------------------------ DBC


class DbcError(RuntimeError):
    """The DBC is missing, unreadable or lacks a message the tool needs."""


@dataclass(frozen=True)
class SignalLayout:
    name: str
    start_bit: int  # Intel: bit position of the LSB
    length: int
    signed: bool
    little_endian: bool
    is_float: bool
    factor: float
    offset: float
    unit: str
    mux: object = None  # None: in every frame; "M": the page selector; int: only in frames of that page


@dataclass(frozen=True)
class MessageLayout:
    name: str
    can_id: int
    length: int
    fd: bool
    data_id: int | None  # E2E data ID, None when unknown
    data_id_source: str
    signals: tuple  # of SignalLayout

    def signal(self, name: str) -> SignalLayout:
        for s in self.signals:
            if s.name == name:
                return s
        raise DbcError(f"message {self.name} has no signal {name}")

    @property
    def selector(self) -> SignalLayout | None:
        """The page selector of a multiplexed message, else None."""
        for s in self.signals:
            if s.mux == "M":
                return s
        return None

    def pages(self) -> tuple:
        """The pages that have signals of their own, sorted (empty: not multiplexed)."""
        return tuple(sorted({s.mux for s in self.signals if isinstance(s.mux, int)}))


@dataclass
class DecodedSeries:
    """Decoded frames of one message: time and one float array per signal."""

    message: str
    can_id: int
    t_us: np.ndarray
    iface: np.ndarray
    values: dict  # signal name -> float64 (n,), NaN = not available
    stats: dict  # n_in, bad_length, bad_crc, stale, n_out, e2e

    def __len__(self) -> int:
        return len(self.t_us)


def _import_canmatrix():
    # canmatrix logs "ldf is not supported" (and similar) when its optional
    # format plugins are missing; that is noise for this tool.
    logging.getLogger("canmatrix").setLevel(logging.ERROR)
    for name in ("canmatrix.formats", "canmatrix.formats.__init__"):
        logging.getLogger(name).setLevel(logging.ERROR)
    import warnings

    with warnings.catch_warnings():
        # python3-future's "past" (a canmatrix dependency) imports the deprecated imp module
        warnings.simplefilter("ignore", DeprecationWarning)
        import canmatrix  # noqa: F401
        import canmatrix.formats

    return canmatrix


class Database:
    """The CAN database, read with canmatrix. Required: no DBC, no decoding."""

    def __init__(self, path: str):
        self.path = path
        if not os.path.isfile(path):
            raise DbcError(
                f"CAN database not found: {path} (the DBC printed from firmware/src/protocol.cc; "
                "pass another one with --dbc)"
            )
        cm = _import_canmatrix()
        try:
            db = cm.formats.loadp_flat(path)
        except Exception as e:  # canmatrix raises many types on bad input
            raise DbcError(f"cannot read CAN database {path}: {e}") from e
        if db is None or not db.frames:
            raise DbcError(f"CAN database {path} has no messages")
        self._cm = cm
        self._db = db
        self.messages = {}
        self._by_name = {}
        self._frames = {}
        for fr in db.frames:
            can_id = int(fr.arbitration_id.id)
            sigs = tuple(
                SignalLayout(
                    s.name,
                    int(s.start_bit),
                    int(s.size),
                    bool(s.is_signed),
                    bool(s.is_little_endian),
                    bool(s.is_float),
                    float(s.factor),
                    float(s.offset),
                    str(s.unit or ""),
                    _mux_of(s),
                )
                for s in fr.signals
            )
            layout_sel = [x for x in sigs if x.mux == "M"]
            if len(layout_sel) > 1 or (not layout_sel and any(isinstance(x.mux, int) for x in sigs)):
                raise DbcError(f"CAN database {path}: message {fr.name} has page signals but "
                               f"{len(layout_sel)} page selectors (simple multiplexing needs one)")
            attrs = {str(k).lower(): v for k, v in getattr(fr, "attributes", {}).items()}
            attr = attrs.get("e2edataid")
            if attr not in (None, ""):
                data_id, src = int(str(attr), 0), "DBC attribute E2EDataId"
            elif can_id in KNOWN_DATA_IDS:
                data_id, src = KNOWN_DATA_IDS[can_id], "built-in table (protocol.cc)"
            else:
                data_id, src = None, "unknown"
            m = MessageLayout(fr.name, can_id, int(fr.size), bool(getattr(fr, "is_fd", False)), data_id, src, sigs)
            self.messages[can_id] = m
            self._by_name[fr.name] = m
            self._frames[can_id] = fr

    def message(self, name: str) -> MessageLayout:
        m = self._by_name.get(name)
        if m is None:
            raise DbcError(f"CAN database {self.path} has no message {name}")
        return m

    def transmitter(self, can_id: int) -> str | None:
        """The DBC's sending node of a message (BO_ ... NODE), or None."""
        fr = self._frames.get(can_id)
        tx = getattr(fr, "transmitters", None) if fr is not None else None
        return str(tx[0]) if tx else None

    def value_names(self, message: str, signal: str) -> dict:
        """The DBC's value table (VAL_) of one signal: {raw value: name}, empty when it has none."""
        fr = self._frames[self.message(message).can_id]
        sig = fr.signal_by_name(signal)
        if sig is None:
            raise DbcError(f"CAN database {self.path}: message {message} has no signal {signal}")
        return {int(k): str(v) for k, v in (sig.values or {}).items()}

    # -- reference path: canmatrix, one frame at a time
    def decode_frame(self, can_id: int, data: bytes) -> dict:
        """Physical values of one frame via canmatrix's Frame.decode (NaN for "not available")."""
        fr = self._frames.get(can_id)
        if fr is None:
            raise DbcError(f"CAN database {self.path} has no message with id 0x{can_id:X}")
        # canmatrix leaves out the signals of the other pages: NaN here, as in decode_series.
        layouts = {s.name: s for s in self.messages[can_id].signals}
        out = {name: float("nan") for name in layouts}
        for name, dec in fr.decode(bytes(data)).items():
            lay = layouts[name]
            raw = int(dec.raw_value)
            if lay.signed and raw == -(1 << (lay.length - 1)):
                out[name] = float("nan")
            else:
                out[name] = float(dec.phys_value)
        return out

    # -- bulk path: numpy, all frames of one message at once
    def decode_series(self, series: FrameSeries, check_e2e: bool = True, drop_stale: bool = True,
                      signals=None) -> DecodedSeries:
        """The frames' physical values (NaN: not available), after the E2E checks.
        signals: decode only these (and the page selector); default all."""
        m = self.messages.get(series.can_id)
        if m is None:
            raise DbcError(f"CAN database {self.path} has no message with id 0x{series.can_id:X}")
        n_in = len(series)
        ok = series.length == m.length
        bad_length = int((~ok).sum())
        s = series.select(ok)
        data = s.data[:, : m.length] if len(s) else np.zeros((0, m.length), dtype=np.uint8)
        bad_crc = 0
        e2e = "not checked"
        has_e2e = m.length >= 3 and {"E2E_CRC", "E2E_Counter"} <= {x.name for x in m.signals}
        if check_e2e and has_e2e and m.data_id is not None and len(s):
            ext = np.concatenate(
                [data[:, 2:], np.tile(np.array([m.data_id & 0xFF, m.data_id >> 8], dtype=np.uint8), (len(s), 1))],
                axis=1,
            )
            crc = _crc16_rows(ext)
            got = data[:, 0].astype(np.uint16) | (data[:, 1].astype(np.uint16) << 8)
            good = crc == got
            bad_crc = int((~good).sum())
            s = s.select(good)
            data = data[good]
            e2e = f"CRC checked, data ID 0x{m.data_id:04X} from {m.data_id_source}"
        elif check_e2e and has_e2e:
            e2e = "not checked: no data ID for this message"
        stale = 0
        if drop_stale and has_e2e and len(s):
            keep = np.ones(len(s), dtype=bool)
            counter = data[:, 2]
            _, inv, _ = _unique_names(s.iface)
            for code in range(int(inv.max()) + 1):
                idx = np.flatnonzero(inv == code)
                c = counter[idx]
                keep[idx[1:]] = c[1:] != c[:-1]
            stale = int((~keep).sum())
            s = s.select(keep)
            data = data[keep]
        want = None if signals is None else set(signals) | {x.name for x in m.signals if x.mux == "M"}
        values = {sig.name: self._extract(sig, data, m) for sig in m.signals if want is None or sig.name in want}
        stats = {
            "n_in": n_in,
            "bad_length": bad_length,
            "bad_crc": bad_crc,
            "stale": stale,
            "n_out": len(s),
            "e2e": e2e,
        }
        sel = m.selector
        if sel is not None:
            # A page's signals are in its own frames only (they share bits with other pages).
            page = values[sel.name]
            for sig in m.signals:
                if isinstance(sig.mux, int) and sig.name in values:
                    values[sig.name] = np.where(page == sig.mux, values[sig.name], np.nan)
            pages, counts = np.unique(page.astype(np.int64), return_counts=True) if len(page) else ([], [])
            stats["pages"] = {int(p): int(c) for p, c in zip(pages, counts)}
        return DecodedSeries(m.name, m.can_id, s.t_us, s.iface, values, stats)

    def _extract(self, sig: SignalLayout, data: np.ndarray, m: MessageLayout) -> np.ndarray:
        n = data.shape[0]
        if n == 0:
            return np.zeros(0)
        if not sig.little_endian or sig.is_float or sig.length > 57 - (sig.start_bit % 8):
            # Motorola, float or >8-byte spans: canmatrix per frame (none in cutbox's protocol).
            return np.array([self.decode_frame(m.can_id, bytes(row))[sig.name] for row in data])
        lo = sig.start_bit // 8
        hi = (sig.start_bit + sig.length - 1) // 8
        raw = np.zeros(n, dtype=np.uint64)
        for i, byte in enumerate(range(lo, hi + 1)):
            raw |= data[:, byte].astype(np.uint64) << np.uint64(8 * i)
        raw >>= np.uint64(sig.start_bit % 8)
        raw &= np.uint64((1 << sig.length) - 1)
        if sig.signed:
            sign = np.uint64(1 << (sig.length - 1))
            val = raw.astype(np.int64) - ((raw & sign) != 0).astype(np.int64) * (1 << sig.length)
            na = val == -(1 << (sig.length - 1))
            phys = _scale(val.astype(np.float64), sig)
            phys[na] = np.nan
            return phys
        return _scale(raw.astype(np.float64), sig)


def _mux_of(sig):
    """canmatrix's multiplex attribute as SignalLayout.mux: None, "M" or the page."""
    if getattr(sig, "is_multiplexer", False) or getattr(sig, "multiplex", None) == "Multiplexor":
        return "M"
    val = getattr(sig, "mux_val", None)
    return None if val is None else int(val)


def join_u64(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Two decoded 32-bit words (float64, exact) as one uint64 array; NaN rows give 0."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    ok = np.isfinite(lo) & np.isfinite(hi)
    out = np.zeros(lo.shape, dtype=np.uint64)
    out[ok] = (hi[ok].astype(np.uint64) << np.uint64(32)) | lo[ok].astype(np.uint64)
    return out


def _scale(raw: np.ndarray, sig: SignalLayout) -> np.ndarray:
    """raw * factor + offset; a decimal factor 10^-k divides by 10^k instead, so
    the result is the float nearest to the decimal value (as canmatrix's
    Decimal arithmetic gives): 459026 * 1e-7 is 0.045902599999999995, 459026 / 1e7
    is 0.0459026."""
    inv = round(1.0 / sig.factor) if sig.factor else 0
    if 1 <= inv < 2**53 and abs(1.0 / sig.factor - inv) <= 1e-9 * inv:
        out = raw / float(inv)
    else:
        out = raw * sig.factor
    return out + sig.offset if sig.offset else out


SLAVE_STATE = "SLAVE_STATE"
_SLAVE_SIGNALS = ("Px", "Py", "Pz", "Yaw", "Fex", "Fey", "Fez")


def _unique_names(names: np.ndarray):
    """(sorted distinct names as a list of str, index of each element's name, counts) of an
    object array of str: np.unique on fixed-width unicode, several times faster than on objects."""
    if len(names) == 0:
        return [], np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    u, inv, counts = np.unique(names.astype(str), return_inverse=True, return_counts=True)
    return [str(x) for x in u], inv.ravel(), counts


def slave_state_samples(log: CanLog, db: Database, iface: str | None = None, check_e2e: bool = True) -> dict:
    """SLAVE_STATE decoded into the metric inputs, sorted by time.

    Returns a dict of float arrays t_s (seconds from the first kept frame), x,
    y, z (m), yaw (rad), fe_x, fe_y, fe_z (N), plus "iface" (the interface
    used), "t0_us" and "decode" (the decoder's counters). When the message
    appears on several interfaces and `iface` is None, the one with the most
    frames is used (a recorder that sees both the slave bus and a mirror of it
    would otherwise double every sample); "ifaces_seen" lists them all.
    Raises DbcError when the DBC lacks SLAVE_STATE or one of its signals.
    """
    m = db.message(SLAVE_STATE)
    for name in _SLAVE_SIGNALS:
        m.signal(name)
    series = log.series.get(m.can_id)
    empty = {k: np.zeros(0) for k in ("t_s", "x", "y", "z", "yaw", "fe_x", "fe_y", "fe_z")}
    if series is None or len(series) == 0:
        return dict(empty, iface=iface, ifaces_seen={}, t0_us=0, decode={"n_in": 0, "n_out": 0})
    names, inv, counts = _unique_names(series.iface)
    seen = {str(k): int(v) for k, v in zip(names, counts)}
    if iface is None:
        iface = str(names[np.argmax(counts)])
    series = series.select(inv == names.index(iface) if iface in names else np.zeros(len(series), dtype=bool))
    dec = db.decode_series(series, check_e2e=check_e2e, signals=_SLAVE_SIGNALS)
    order = np.argsort(dec.t_us, kind="stable")
    t_us = dec.t_us[order]
    t0 = int(t_us[0]) if len(t_us) else 0
    v = {k: a[order] for k, a in dec.values.items()}
    return {
        "t_s": (t_us - t0).astype(np.float64) * 1e-6,
        "x": v["Px"],
        "y": v["Py"],
        "z": v["Pz"],
        "yaw": v["Yaw"],
        "fe_x": v["Fex"],
        "fe_y": v["Fey"],
        "fe_z": v["Fez"],
        "iface": iface,
        "ifaces_seen": seen,
        "t0_us": t0,
        "decode": dec.stats,
    }


BOX_STATUS = "BOX_STATUS"
_STATUS_COMMON = ("State", "Mode", "Phase", "FaultCode", "Cycle")


def box_status_samples(log: CanLog, db: Database, iface: str | None = None, check_e2e: bool = True) -> dict:
    """BOX_STATUS decoded and split by page, sorted by time.

    The box sends the same status frame on each bus it serves; `iface` None
    takes the interface with the most BOX_STATUS frames. Returns a dict with
    "t_us" (int64), "page" (int64), "values" (signal name -> float64, NaN where
    the frame's page does not carry the signal), "page0" / "page1" (boolean
    masks), "session" (uint64: the box's Session on page-1 frames, 0 on the
    others), "sessions" (the distinct Sessions seen, sorted: more than one in
    a log means the box rebooted), "iface", "ifaces_seen" and "decode".
    Raises DbcError when the DBC lacks BOX_STATUS, its Page selector or the
    signals used here.
    """
    m = db.message(BOX_STATUS)
    if m.selector is None or m.selector.name != "Page":
        raise DbcError(f"CAN database {db.path}: {BOX_STATUS} is not multiplexed by Page (frames v2)")
    for name in _STATUS_COMMON + ("SessionLo", "SessionHi"):
        m.signal(name)
    series = log.series.get(m.can_id)
    empty_i = np.zeros(0, dtype=np.int64)
    if series is None or len(series) == 0:
        return {"t_us": empty_i, "page": empty_i, "values": {s.name: np.zeros(0) for s in m.signals},
                "page0": np.zeros(0, dtype=bool), "page1": np.zeros(0, dtype=bool),
                "session": np.zeros(0, dtype=np.uint64), "sessions": [], "iface": iface, "ifaces_seen": {},
                "decode": {"n_in": 0, "n_out": 0}}
    names, counts = np.unique(series.iface, return_counts=True)
    seen = {str(k): int(v) for k, v in zip(names, counts)}
    if iface is None:
        iface = str(names[np.argmax(counts)])
    dec = db.decode_series(series.select(series.iface == iface), check_e2e=check_e2e)
    order = np.argsort(dec.t_us, kind="stable")
    values = {k: a[order] for k, a in dec.values.items()}
    page = values["Page"].astype(np.int64)
    session = join_u64(values["SessionLo"], values["SessionHi"])
    session[page != 1] = 0
    return {
        "t_us": dec.t_us[order],
        "page": page,
        "values": values,
        "page0": page == 0,
        "page1": page == 1,
        "session": session,
        "sessions": sorted({int(x) for x in session[page == 1]}),
        "iface": iface,
        "ifaces_seen": seen,
        "decode": dec.stats,
    }
