"""The monitor's events to the systemd journal, and as JSON Lines.

In the journal (python3-systemd's journal.send, native protocol) each event is
one entry: MESSAGE the event in words, PRIORITY (3 a fault or FAULT, 4 a
refusal or an absent node, 5 a state change, 6 the rest), SYSLOG_IDENTIFIER
cutbox-monitor, and the fields CUTBOX_STATE, CUTBOX_MODE, CUTBOX_FAULT,
CUTBOX_SUBCODE, CUTBOX_CYCLE, CUTBOX_EVENT_KIND, so that

    journalctl -u cutbox-monitor                       the session's story
    journalctl -u cutbox-monitor CUTBOX_FAULT=SLAVE_TIMEOUT

both work. Where there is no journal (no /run/systemd/journal/socket: a
container, a CI runner, user-mode-linux) `--journal auto` says so once on
stderr and writes only the JSON Lines file (--events), which carries the same
fields.
"""

from __future__ import annotations

import json
import os
import threading

SOCKET = "/run/systemd/journal/socket"


class Journal:
    def __init__(self, mode: str = "auto", events_path: str | None = None, echo=None):
        """mode: auto (the journal when its socket exists), on (required), off."""
        self.send = None
        self.why_not = None
        self.lock = threading.Lock()
        self.echo = echo
        if mode != "off":
            try:
                from systemd import journal as _j  # python3-systemd
            except ImportError:
                _j, self.why_not = None, "python3-systemd is not installed"
            if _j is not None and not os.path.exists(SOCKET):
                _j, self.why_not = None, f"no journal here ({SOCKET} does not exist)"
            if _j is not None:
                self.send = _j.send
            elif mode == "on":
                raise RuntimeError(f"--journal on: {self.why_not}")
        self.events = open(events_path, "a", encoding="utf-8") if events_path else None  # noqa: SIM115
        self.sent = 0

    def describe(self) -> str:
        if self.send is not None:
            return "journal: on (systemd journal, SYSLOG_IDENTIFIER=cutbox-monitor)"
        return f"journal: off ({self.why_not or '--journal off'})"

    def event(self, e: dict):
        with self.lock:
            if self.send is not None:
                self.send(f"cutbox: {e['text']} (cycle {e['cycle']})", PRIORITY=str(e["priority"]),
                          SYSLOG_IDENTIFIER="cutbox-monitor", CUTBOX_STATE=e["state"], CUTBOX_MODE=e["mode"],
                          CUTBOX_FAULT=e["fault"], CUTBOX_SUBCODE=str(e["subcode"]), CUTBOX_CYCLE=str(e["cycle"]),
                          CUTBOX_EVENT_KIND=e["kind"])
            if self.events is not None:
                self.events.write(json.dumps(e, sort_keys=True) + "\n")
                self.events.flush()
            if self.echo is not None:
                print(f"cutbox-monitor: cycle {e['cycle']}: {e['text']}", file=self.echo, flush=True)
            self.sent += 1

    def close(self):
        if self.events is not None:
            self.events.close()
