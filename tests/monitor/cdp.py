"""Minimal Chrome DevTools Protocol driver for headless Chromium, Python standard library only.

CDP goes over ``--remote-debugging-pipe`` (Chromium reads NUL-terminated JSON on fd 3, writes on fd 4), as
Playwright does, so no websocket library is needed.  Every failure raises RuntimeError (error reply:
"<method> failed: <message>"; dead Chromium: exit code + last stderr lines) or TimeoutError.

    with Browser(width=1280, height=900, timeout=30.0) as browser:   # close() on exit
        page = browser.open("http://127.0.0.1:8000/")   # new tab, WxH viewport, returns after the load event
        page.wait_for("document.querySelectorAll('tr').length > 3", timeout=10)  # polls every 50 ms; a JS
        # exception counts as falsy; TimeoutError carries the last value
        title = page.evaluate("document.title")           # by value, promises awaited, JS exception raises
        page.screenshot("/tmp/shot.png")
        assert not [m for m in page.console_messages() if m["type"] in ("error", "exception")]

The temp dir is the profile and XDG_CONFIG_HOME/XDG_CACHE_HOME (nothing lands under $HOME); close() sends
Browser.close, SIGKILLs what is left (its session, its crashpad handlers), waits until those pids are gone
and removes the dir.  Browser.send(method, params, session) and Page.send(method, params) are raw CDP.
"""
import base64
import collections
import contextlib
import fcntl
import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from typing import Any, Dict, List, Optional

FLAGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--remote-debugging-pipe"]


def _our_pids(sid: int, marker: str) -> List[int]:
    """Pids (zombies included) in session *sid*, or whose command line contains *marker*."""
    pids = []
    for name in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError, IndexError, ValueError):
            with open("/proc/%s/stat" % name, "rb") as f, open("/proc/%s/cmdline" % name, "rb") as g:
                if int(f.read().rsplit(b")", 1)[1].split()[3]) == sid or marker.encode() in g.read():
                    pids.append(int(name))
    return pids


class Browser:
    """A headless Chromium driven over the CDP pipe; use it as a context manager."""

    def __init__(self, width: int = 1280, height: int = 900, timeout: float = 30.0,
                 executable: str = "/usr/bin/chromium", nice: int = 0) -> None:
        """nice: the browser's niceness (e.g. 19 beside a guest whose timing is measured)."""
        self.width, self.height, self.timeout = width, height, timeout
        self._lock, self._cond = threading.Lock(), threading.Condition()  # pipe writes; all state below
        self._replies: Dict[int, Dict[str, Any]] = {}
        self._events: collections.deque = collections.deque(maxlen=10000)
        self._consoles: Dict[str, List[Dict[str, str]]] = {}
        self._next_id, self._dead, self._closed = 0, False, False
        self._tmp = tempfile.mkdtemp(prefix="cdp-chromium-")
        self._stderr = tempfile.TemporaryFile()
        env = dict(os.environ, XDG_CONFIG_HOME=self._tmp + "/config", XDG_CACHE_HOME=self._tmp + "/cache")
        child_in, self._wfd = os.pipe()
        self._rfd, child_out = os.pipe()

        def remap() -> None:  # in the child: child_in -> fd 3, child_out -> fd 4 (dup2 makes them inheritable)
            a, b = (fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (child_in, child_out))  # clear of 3, 4
            os.dup2(a, 3)
            os.dup2(b, 4)
            if nice:
                os.nice(nice)
        argv = [executable, *FLAGS, "--user-data-dir=%s/profile" % self._tmp,
                "--window-size=%d,%d" % (width, height), "about:blank"]
        try:  # PEP 446: our other fds are non-inheritable, so close_fds=False leaks nothing
            self._proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._stderr, stderr=self._stderr,
                                          env=env, close_fds=False, preexec_fn=remap, start_new_session=True)
        except BaseException:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise
        finally:
            os.close(child_in)
            os.close(child_out)
        self._reader = threading.Thread(target=self._read_loop, name="cdp-reader", daemon=True)
        self._reader.start()
        try:
            self.send("Browser.getVersion")
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _read_loop(self) -> None:
        buf = bytearray()
        try:
            while True:
                chunk = os.read(self._rfd, 1 << 20)
                if not chunk:
                    break
                buf += chunk
                if b"\0" not in chunk:  # big replies (screenshots) come in many chunks
                    continue
                *messages, rest = buf.split(b"\0")
                buf = bytearray(rest)
                with self._cond:
                    for msg in map(json.loads, messages):
                        if "id" in msg:
                            self._replies[msg["id"]] = msg
                            continue
                        self._events.append(msg)
                        p, method = msg.get("params", {}), msg.get("method")
                        if method == "Runtime.consoleAPICalled":
                            text = " ".join(str(a.get("value", a.get("description", a.get("type"))))
                                            for a in p.get("args", []))
                            entry = {"type": p.get("type", "log"), "text": text}
                        elif method == "Runtime.exceptionThrown":
                            d = p.get("exceptionDetails", {})
                            entry = {"type": "exception", "text": d.get("exception", {}).get("description")
                                     or d.get("text", "")}
                        else:
                            continue
                        self._consoles.setdefault(msg.get("sessionId", ""), []).append(entry)
                    self._cond.notify_all()
        finally:
            with self._cond:
                self._dead = True
                self._cond.notify_all()

    def _death(self) -> RuntimeError:
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._proc.wait(timeout=5)
        self._stderr.seek(0)
        tail = "\n".join(self._stderr.read().decode(errors="replace").splitlines()[-15:])
        return RuntimeError("chromium died (exit code %s); last stderr lines:\n%s" % (self._proc.returncode, tail))

    def send(self, method: str, params: Optional[Dict[str, Any]] = None, session: Optional[str] = None,
             timeout: Optional[float] = None) -> Dict[str, Any]:
        """Send one CDP command (to *session*, if given) and return its result."""
        timeout = self.timeout if timeout is None else timeout
        with self._cond:
            if self._closed or self._dead:
                raise RuntimeError("browser is closed") if self._closed else self._death()
            self._next_id += 1
            cid = self._next_id
        msg = {"id": cid, "method": method, "params": params or {}, **({"sessionId": session} if session else {})}
        data = json.dumps(msg).encode() + b"\0"
        with self._lock:
            try:
                while data:
                    data = data[os.write(self._wfd, data):]
            except OSError:
                raise self._death() from None
        deadline = time.monotonic() + timeout
        with self._cond:
            while cid not in self._replies:
                if self._dead:
                    raise self._death()
                if time.monotonic() >= deadline:
                    raise TimeoutError("no reply to %s within %.1fs" % (method, timeout))
                self._cond.wait(deadline - time.monotonic())
            reply = self._replies.pop(cid)
        if "error" in reply:
            raise RuntimeError("%s failed: %s %s" % (method, reply["error"].get("message"),
                                                     reply["error"].get("data", "")))
        return reply.get("result", {})

    def wait_event(self, method: str, session: Optional[str], timeout: float) -> Dict[str, Any]:
        """Remove and return the params of the first queued event *method* of *session*."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for ev in self._events:
                    if ev.get("method") == method and ev.get("sessionId") == session:
                        self._events.remove(ev)
                        return ev.get("params", {})
                if self._dead:
                    raise self._death()
                if time.monotonic() >= deadline:
                    raise TimeoutError("no %s event within %.1fs" % (method, timeout))
                self._cond.wait(deadline - time.monotonic())

    def open(self, url: str) -> "Page":
        """Open *url* in a new tab and wait for its load event."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        sid = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for method in ("Page.enable", "Runtime.enable"):
            self.send(method, session=sid)
        self.send("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False}, session=sid)
        with self._cond:  # forget about:blank's events
            self._events = collections.deque((e for e in self._events if e.get("sessionId") != sid), 10000)
            self._consoles[sid] = []
        deadline = time.monotonic() + self.timeout
        try:
            nav = self.send("Page.navigate", {"url": url}, session=sid)  # replies once the response has begun
            if nav.get("errorText"):
                raise RuntimeError("navigation to %s failed: %s" % (url, nav["errorText"]))
            self.wait_event("Page.loadEventFired", sid, deadline - time.monotonic())
        except TimeoutError:
            raise RuntimeError("%s fired no load event within %.1fs" % (url, self.timeout)) from None
        return Page(self, target, sid)

    def close(self) -> None:
        """Close Chromium politely, then SIGKILL what is left of it; remove the temp dir."""
        if self._closed:
            return
        pids = _our_pids(self._proc.pid, self._tmp)  # before exit: a zombie's cmdline is empty
        with contextlib.suppress(RuntimeError, TimeoutError, subprocess.TimeoutExpired):
            if not self._dead:
                self.send("Browser.close", timeout=5)
            self._proc.wait(timeout=5)
        self._closed = True
        pids += _our_pids(self._proc.pid, self._tmp)
        for pid in [-self._proc.pid] + pids:  # its own process group, then stragglers by pid
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        self._proc.wait()
        self._reader.join(5)
        for fd in (self._wfd, self._rfd):
            os.close(fd)
        self._stderr.close()
        deadline = time.monotonic() + 5  # orphans stay zombies until pid 1 reaps them
        while time.monotonic() < deadline and any(os.path.exists("/proc/%d" % p) for p in pids):
            time.sleep(0.05)
        shutil.rmtree(self._tmp, ignore_errors=True)


class Page:
    """One tab, attached through a flat CDP session."""

    def __init__(self, browser: Browser, target_id: str, session_id: str) -> None:
        self.browser, self.target_id, self.session_id = browser, target_id, session_id

    def send(self, method: str, params: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
        return self.browser.send(method, params, session=self.session_id)

    def evaluate(self, expr: str) -> Any:
        """Evaluate *expr* in the page and return its value; RuntimeError on a JS exception."""
        r = self.send("Runtime.evaluate", {"expression": expr, "returnByValue": True, "awaitPromise": True})
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise RuntimeError("JS exception in %r: %s" % (expr, d.get("exception", {}).get("description")
                                                           or d.get("text")))
        return r.get("result", {}).get("value")

    def wait_for(self, expr: str, timeout: float = 10.0) -> Any:
        """Poll *expr* every 50 ms until truthy and return it; TimeoutError with the last value."""
        deadline, last = time.monotonic() + timeout, None
        while True:
            try:
                last = self.evaluate(expr)
                if last:
                    return last
            except RuntimeError as e:
                if not str(e).startswith("JS exception"):
                    raise
                last = e
            if time.monotonic() >= deadline:
                raise TimeoutError("%r not truthy after %.1fs; last value: %r" % (expr, timeout, last))
            time.sleep(0.05)

    def screenshot(self, path: str) -> None:
        """Write a PNG of the viewport to *path*."""
        with open(path, "wb") as f:
            f.write(base64.b64decode(self.send("Page.captureScreenshot", {"format": "png"})["data"]))

    def console_messages(self) -> List[Dict[str, str]]:
        """Console calls and uncaught exceptions: [{"type": "log"|"error"|...|"exception", "text": ...}]."""
        with self.browser._cond:
            return list(self.browser._consoles.get(self.session_id, []))
