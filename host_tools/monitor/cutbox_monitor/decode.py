"""One frame at a time through the project's DBC, fast enough for a live bus.

canmatrix's own Frame.decode costs ~20 us a frame; at 1 kHz the box's buses
carry ~5 frames a cycle (both commands, both states, BOX_STATUS, BOX_TRACE), so
the monitor compiles each message's signal layouts (read by canmatrix, through
cutbox_analysis.canlog.Database) into shift-and-mask extractors over one Python
integer per frame: 2-4 us a frame (tests/monitor/test_monitor.py compares every
signal against canmatrix's path on recorded frames).

The protocol rules are the analysis's (canlog.py): a frame of another length
than the DBC's is bad; the E2E CRC (CRC-16/CCITT-FALSE over bytes 2.. and the
data ID, canlog.crc16_ccitt_false) must match; a repeated alive counter on the same
interface is stale; a signed signal at its most negative raw value is "not
available" (NaN). Multiplexed messages decode the page's signals only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cutbox_analysis.canlog import Database, MessageLayout, crc16_ccitt_false

GOOD, BAD_LENGTH, BAD_CRC, STALE, UNKNOWN = "good", "bad_length", "bad_crc", "stale", "unknown"

#: Which node sends a message (its DBC transmitter), as the monitor counts frames per node.
SENDERS = {"MASTER": "master", "SLAVE": "slave", "BOX": "box", "CONSOLE": "console"}


@dataclass(frozen=True)
class _Sig:
    name: str
    shift: int
    mask: int
    sign: int  # 1 << (length - 1) for signed signals, else 0
    div: float  # raw / div (a decimal factor 10^-k), or 0: raw * factor
    factor: float
    offset: float
    page: object  # None, "M" or the page number


def _compile(m: MessageLayout) -> tuple:
    out = []
    for s in m.signals:
        if not s.little_endian or s.is_float:
            raise ValueError(f"{m.name}.{s.name}: only Intel integer signals are compiled")
        inv = round(1.0 / s.factor) if s.factor else 0
        div = float(inv) if 1 <= inv < 2**53 and abs(1.0 / s.factor - inv) <= 1e-9 * inv else 0.0
        out.append(_Sig(s.name, s.start_bit, (1 << s.length) - 1, (1 << (s.length - 1)) if s.signed else 0, div,
                        s.factor, s.offset, s.mux))
    return tuple(out)


class Decoder:
    """decode(iface, can_id, data) -> (message name, verdict, {signal: value} or None)."""

    def __init__(self, db: Database):
        self.db = db
        self._msgs = {}
        for can_id, m in db.messages.items():
            sender = SENDERS.get((db.transmitter(can_id) or "").upper())
            sel = m.selector
            self._msgs[can_id] = (m, _compile(m), sel.name if sel else None, sender)
        self._last_counter = {}

    def sender(self, can_id: int) -> str | None:
        e = self._msgs.get(can_id)
        return e[3] if e else None

    def name(self, can_id: int) -> str | None:
        e = self._msgs.get(can_id)
        return e[0].name if e else None

    def decode(self, iface: str, can_id: int, data: bytes):
        e = self._msgs.get(can_id)
        if e is None:
            return None, UNKNOWN, None
        m, sigs, sel_name, _ = e
        if len(data) != m.length:
            return m.name, BAD_LENGTH, None
        if m.data_id is not None and m.length >= 3:
            crc = crc16_ccitt_false(bytes(data[2:]) + bytes((m.data_id & 0xFF, m.data_id >> 8)))
            if crc != (data[0] | (data[1] << 8)):
                return m.name, BAD_CRC, None
            key = (iface, can_id)
            if self._last_counter.get(key) == data[2]:
                return m.name, STALE, None
            self._last_counter[key] = data[2]
        v = int.from_bytes(data, "little")
        page = None
        if sel_name is not None:
            for s in sigs:
                if s.page == "M":
                    page = (v >> s.shift) & s.mask
                    break
        out = {}
        for s in sigs:
            if isinstance(s.page, int) and s.page != page:
                continue
            raw = (v >> s.shift) & s.mask
            if s.sign:
                if raw & s.sign:
                    raw -= s.mask + 1
                    if raw == -s.sign:
                        out[s.name] = math.nan
                        continue
            x = raw / s.div if s.div else raw * s.factor
            out[s.name] = x + s.offset if s.offset else x
        return m.name, GOOD, out
