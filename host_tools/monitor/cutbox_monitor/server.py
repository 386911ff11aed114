"""The monitor's web server: the page, its live stream, /metrics and the requests.

Routes (GET unless said):
  /?token=T              the page (token required)
  /static/NAME           the page's script, style and the vendored uPlot (no secret in them)
  /events?token=T        server-sent events: a "status" message at most every
                         1/rate_hz s (default 20 Hz) and at once on a status or
                         event change, carrying the snapshot, new events and the
                         plot points decimated since the last message
  /api/state?token=T     the snapshot as JSON
  /metrics               Prometheus text (read-only, no token: scrapers)
  POST /api/request      {"action": "engage", "mode": "U"} | disengage | reset,
                         header X-Cutbox-Token: T; only with --allow-requests

Who may talk to it. The server binds 127.0.0.1 only. Every request must name
this server in Host (127.0.0.1:PORT or localhost:PORT: a DNS-rebinding page
names its own host and is refused). A request with an Origin must come from
this server's origin; a POST must carry one (a browser always sends it on a
POST), so a page elsewhere cannot post here. The token (32 random bytes from
secrets, made at start, printed in the URL) is compared in constant time; a
process on this machine that cannot read the URL cannot use the page, the stream
or the requests. Responses say no-store, no-referrer (the token stays out of
Referer), frame-ancestors none and a Content-Security-Policy of 'self' only:
the page fetches nothing from anywhere else.

Requests go out through cutbox-console (its own console ID, sealed with the
console key of --keys, its own state file): the authenticated path every other
console uses. The box still requires the deadman on the master to engage: the
page is a convenience, never a safety channel.
"""

from __future__ import annotations

import hmac
import http.server
import json
import mimetypes
import os
import secrets
import socketserver
import subprocess
import threading
import time
from urllib.parse import parse_qs, urlsplit

try:
    from . import metrics as metrics_mod
except ImportError as e:  # python3-prometheus-client is a Recommends: /metrics says what is missing
    metrics_mod, METRICS_MISSING = None, f"/metrics needs python3-prometheus-client ({e})"

WEB = os.path.join(os.path.dirname(os.path.dirname(os.path.realpath(__file__))), "web")
STATIC = {"monitor.js", "monitor.css", "vendor/uPlot.iife.min.js", "vendor/uPlot.min.css", "vendor/uPlot.LICENSE"}
CSP = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
       "frame-ancestors 'none'; base-uri 'none'; form-action 'none'")
ACTIONS = {"engage", "disengage", "reset"}


class Requests:
    """Runs one operator request at a time through cutbox-console."""

    def __init__(self, console_bin: str, iface: str, console_id: int, keys: str | None, state_file: str):
        self.argv = [console_bin, "--if", iface, "--console", str(console_id), "--state-file", state_file]
        if keys:
            self.argv += ["--keys", keys]
        self.lock = threading.Lock()
        self.log = []

    def run(self, action: str, mode: str | None) -> tuple:
        if not self.lock.acquire(blocking=False):
            return 409, {"error": "another request is still running"}
        try:
            argv = self.argv + [action] + (["--mode", mode] if action == "engage" else [])
            argv += ["--json", "--timeout", "5"]
            t0 = time.monotonic()
            try:
                r = subprocess.run(argv, capture_output=True, text=True, timeout=30, check=False,
                                   stdin=subprocess.DEVNULL)
            except (OSError, subprocess.SubprocessError) as e:
                return 502, {"error": f"cutbox-console could not run: {e}"}
            out = {"action": action, "mode": mode, "exit": r.returncode, "seconds": round(time.monotonic() - t0, 3),
                   "stderr": r.stderr.strip()[-500:]}
            try:
                out["status"] = json.loads(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else None
            except (ValueError, IndexError):
                out["status"] = None
            self.log.append(out)
            return (200 if r.returncode == 0 else 502), out
        finally:
            self.lock.release()


class Server(socketserver.ThreadingMixIn, http.server.HTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, port: int, mon, requests: Requests | None, rate_hz: float = 20.0, quiet: bool = True):
        self.mon = mon
        self.requests = requests
        self.rate_hz = rate_hz
        self.quiet = quiet
        self.token = secrets.token_urlsafe(32)
        self.registry = metrics_mod.registry(mon) if metrics_mod is not None else None
        self.stopping = threading.Event()
        super().__init__(("127.0.0.1", port), Handler)
        self.port = self.server_address[1]
        self.hosts = {f"127.0.0.1:{self.port}", f"localhost:{self.port}"}
        self.origins = {f"http://{h}" for h in self.hosts}

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/?token={self.token}"


class Handler(http.server.BaseHTTPRequestHandler):
    server: Server
    protocol_version = "HTTP/1.1"

    def log_message(self, fmt, *args):  # noqa: D102 (quiet by default: the journal has the story)
        if not self.server.quiet:
            super().log_message(fmt, *args)

    # -- checks
    def _refuse(self, code: int, why: str):
        body = json.dumps({"error": why}).encode()
        self.send_response(code)
        self._common("application/json", len(body))
        self.end_headers()
        self.wfile.write(body)

    def _common(self, ctype: str, length: int | None = None):
        self.send_header("Content-Type", ctype)
        if length is not None:
            self.send_header("Content-Length", str(length))
        self.send_header("Cache-Control", "no-store")
        self.send_header("Referrer-Policy", "no-referrer")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("X-Frame-Options", "DENY")
        self.send_header("Content-Security-Policy", CSP)

    def _host_ok(self) -> bool:
        if self.headers.get("Host", "") not in self.server.hosts:
            self._refuse(421, f"Host must be one of {sorted(self.server.hosts)}")
            return False
        origin = self.headers.get("Origin")
        if origin is not None and origin not in self.server.origins:
            self._refuse(403, "cross-origin request refused")
            return False
        return True

    def _token_ok(self, given: str | None) -> bool:
        if not given or not hmac.compare_digest(given.encode(), self.server.token.encode()):
            self._refuse(401, "token missing or wrong (use the URL the monitor printed)")
            return False
        return True

    def _query_token(self, url) -> str | None:
        return (parse_qs(url.query).get("token") or [None])[0]

    # -- routes
    def do_GET(self):  # noqa: N802
        if not self._host_ok():
            return
        url = urlsplit(self.path)
        if url.path == "/metrics":
            if metrics_mod is None:
                self._refuse(503, METRICS_MISSING)
                return
            body = metrics_mod.text(self.server.registry)
            self.send_response(200)
            self._common("text/plain; version=0.0.4; charset=utf-8", len(body))
            self.end_headers()
            self.wfile.write(body)
            return
        if url.path.startswith("/static/"):
            self._static(url.path[len("/static/"):])
            return
        if url.path in ("/", "/index.html", "/events", "/api/state", "/api/config"):
            if not self._token_ok(self._query_token(url)):
                return
            if url.path == "/events":
                self._events()
            elif url.path == "/api/state":
                self._json(200, self.server.mon.snapshot())
            elif url.path == "/api/config":
                self._json(200, {"requests": self.server.requests is not None, "rate_hz": self.server.rate_hz})
            else:
                self._static("index.html", ctype="text/html; charset=utf-8")
            return
        self._refuse(404, f"no such page: {url.path}")

    def do_POST(self):  # noqa: N802
        if not self._host_ok():
            return
        if self.headers.get("Origin") is None:
            self._refuse(403, "a request must carry an Origin (sent by the page)")
            return
        if not self._token_ok(self.headers.get("X-Cutbox-Token")):
            return
        if urlsplit(self.path).path != "/api/request":
            self._refuse(404, "no such endpoint")
            return
        if self.server.requests is None:
            self._refuse(403, "requests are off: start cutbox-monitor with --allow-requests")
            return
        try:
            n = int(self.headers.get("Content-Length", "0"))
            if not 0 < n <= 4096:
                raise ValueError("a body of 1..4096 bytes")
            body = json.loads(self.rfile.read(n))
            action, mode = body.get("action"), body.get("mode")
            if action not in ACTIONS:
                raise ValueError(f"action must be one of {sorted(ACTIONS)}")
            if action == "engage" and mode not in ("T", "U", "C"):
                raise ValueError("engage needs mode T, U or C")
        except (ValueError, AttributeError) as e:
            self._refuse(400, f"bad request: {e}")
            return
        code, out = self.server.requests.run(action, mode if action == "engage" else None)
        self._json(code, out)

    def _json(self, code: int, doc):
        body = json.dumps(_clean(doc), allow_nan=False, default=str).encode()
        self.send_response(code)
        self._common("application/json", len(body))
        self.end_headers()
        self.wfile.write(body)

    def _static(self, name: str, ctype: str | None = None):
        if name != "index.html" and name not in STATIC:
            self._refuse(404, f"no such file: {name}")
            return
        with open(os.path.join(WEB, name), "rb") as fh:
            body = fh.read()
        self.send_response(200)
        self._common(ctype or (mimetypes.guess_type(name)[0] or "application/octet-stream"), len(body))
        self.end_headers()
        self.wfile.write(body)

    def _events(self):
        self.send_response(200)
        self._common("text/event-stream")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        srv, mon = self.server, self.server.mon
        period = 1.0 / srv.rate_hz
        since_ev, since_pt, version, last = 0, 0, -1, 0.0
        try:
            while not srv.stopping.is_set():
                version = mon.wait(version, period)
                wait = period - (time.monotonic() - last)
                if wait > 0:
                    time.sleep(wait)
                snap, evs, pts, since_pt = mon.take_updates(since_ev, since_pt)
                if evs:
                    since_ev = evs[-1]["serial"]
                last = time.monotonic()
                msg = {"status": snap, "events": evs, "points": pts, "sent_t": time.time()}
                data = json.dumps(_clean(msg), allow_nan=False, separators=(",", ":"))
                self.wfile.write(b"event: status\ndata: " + data.encode() + b"\n\n")
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, ValueError):
            pass  # the page went away


def _clean(x):
    """NaN and infinities as null (JSON has neither; the page's JSON.parse would refuse the message)."""
    if isinstance(x, float):
        return x if x == x and x not in (float("inf"), float("-inf")) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x
