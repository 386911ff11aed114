"""cutbox-monitor without a bus: decoder, sub-code words, events, metrics, the
followed log, the web API's checks and the command line (ctest monitor_py)."""

from __future__ import annotations

import http.client
import json
import math
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import unittest

import monitor_fixtures as fx
from cutbox_monitor import decode, model, server, sources, subcodes
from cutbox_monitor import metrics as metrics_mod
from prometheus_client.parser import text_string_to_metric_families

from cutbox_analysis.canlog import parse_candump_line

_LOGS = {}


def setUpModule():
    d = fx.tmpdir()
    _LOGS["dir"] = d
    _LOGS["trace"] = fx.trial_log(os.path.join(d, "u_trace"), "U", "L", trace=True)
    _LOGS["plain"] = fx.trial_log(os.path.join(d, "c_plain"), "C", "B", trace=False)


def tearDownModule():
    shutil.rmtree(_LOGS["dir"], ignore_errors=True)


def text(path: str) -> str:
    with open(path) as fh:
        return fh.read()


def frames_of(path: str, limit: int | None = None):
    with open(path) as fh:
        for i, line in enumerate(fh):
            if limit is not None and i >= limit:
                return
            f, _ = parse_candump_line(line)
            if f is not None:
                yield f


def names(db):
    return {s: db.value_names("BOX_STATUS", s) for s in ("FaultCode", "Event", "Mode", "Phase", "BlockedBy")}


def feed_log(mon, dec, lines):
    for line in lines:
        f, _ = parse_candump_line(line)
        if f is None:
            continue
        name, verdict, values = dec.decode(f.iface, f.can_id, f.data)
        mon.feed(f.t_us / 1e6, f.iface, name, dec.sender(f.can_id), verdict, values, len(f.data), f.fd)


def session_lines():
    """The U trial with BOX_TRACE, then the box in FAULT(SLAVE_TIMEOUT, 1) and a reset to IDLE."""
    lines = text(_LOGS["trace"]).splitlines(keepends=True)
    last = parse_candump_line(lines[-1])[0]
    t_end = last.t_us / 1e6
    tail = fx.fault_tail(t_end, 1_000_000, n=20)
    sid = fx.db().message("BOX_STATUS").can_id
    idle = fx.encode("BOX_STATUS", {"State": 1, "Page": 0, "Cycle": 1_000_500, "Event": 17, "ChainClosed": 1}, 250)
    tail.append(fx.candump_line(t_end + 0.5, "vcan0", sid, idle))
    return lines + tail


class DecoderTest(unittest.TestCase):
    def test_every_signal_as_canmatrix_decodes_it(self):
        db = fx.db()
        dec = decode.Decoder(db)
        seen = {}
        for f in frames_of(_LOGS["trace"], 60000):
            n = seen.get(f.can_id, 0)
            if n >= 40 or f.can_id not in db.messages:
                continue
            seen[f.can_id] = n + 1
            name, verdict, vals = dec.decode(f.iface + str(n), f.can_id, f.data)  # a fresh iface: never stale
            self.assertEqual(verdict, decode.GOOD, name)
            ref = db.decode_frame(f.can_id, f.data)
            for k, x in vals.items():
                r = ref[k]
                if math.isnan(r):
                    self.assertTrue(math.isnan(x), f"{name}.{k}: {x} where canmatrix says NaN")
                else:
                    self.assertAlmostEqual(x, r, delta=1e-9 * max(1.0, abs(r)), msg=f"{name}.{k}")
        for msg in ("BOX_STATUS", "BOX_TRACE", "MASTER_STATE", "SLAVE_STATE", "MASTER_CMD", "SLAVE_CMD"):
            self.assertGreater(seen.get(db.message(msg).can_id, 0), 0, f"no {msg} in the trial log")

    def test_bad_frames_are_named_not_raised(self):
        db = fx.db()
        dec = decode.Decoder(db)
        sid = db.message("BOX_STATUS").can_id
        good = fx.encode("BOX_STATUS", {"State": 1, "Cycle": 5}, 7)
        self.assertEqual(dec.decode("a", sid, good)[1], decode.GOOD)
        self.assertEqual(dec.decode("a", sid, good)[1], decode.STALE, "the same counter again")
        self.assertEqual(dec.decode("b", sid, good)[1], decode.GOOD, "the counter is judged per interface")
        bad = bytearray(fx.encode("BOX_STATUS", {"State": 1, "Cycle": 6}, 8))
        bad[20] ^= 0x40
        self.assertEqual(dec.decode("a", sid, bytes(bad))[1], decode.BAD_CRC)
        self.assertEqual(dec.decode("a", sid, good[:48])[1], decode.BAD_LENGTH)
        self.assertEqual(dec.decode("a", 0x7F0, b"\x00")[1], decode.UNKNOWN)
        self.assertEqual(dec.sender(sid), "box")
        self.assertEqual(dec.sender(db.message("SLAVE_STATE").can_id), "slave")


class SubcodeTest(unittest.TestCase):
    def test_every_constant_of_fault_subcodes_h_has_its_words(self):
        path = os.path.join(fx.ROOT, "firmware", "include", "cutbox", "fault_subcodes.h")
        consts = dict(re.findall(r"constexpr std::uint16_t (k\w+) = (0x[0-9A-Fa-f]+|\d+);", text(path)))
        self.assertGreater(len(consts), 40)
        for name, value in consts.items():
            self.assertIn(name, subcodes.ALL, f"{name} of fault_subcodes.h has no words in subcodes.py")
            self.assertEqual(subcodes.ALL[name][0], int(value, 0), name)
        self.assertEqual(set(subcodes.ALL), set(consts), "subcodes.py names a constant the header does not have")

    def test_words(self):
        self.assertEqual(subcodes.words("SLAVE_TIMEOUT", 1), "silent while armed")
        self.assertIn("stale echo", subcodes.words("MASTER_TIMEOUT", 3))
        self.assertEqual(subcodes.words("BUS_ERROR", 0x0101), "slave bus: bus-off")
        self.assertEqual(subcodes.words("PARAM_INVALID", 0x1005, {5: "loop.period_us"}), "loop.period_us out of range")
        self.assertEqual(subcodes.words("FOREIGN_SENDER", 0x100), "a frame with CAN ID 0x100, an ID only the box sends")
        self.assertEqual(subcodes.words("TRACKING", 99), "sub-code 99")
        self.assertEqual(subcodes.words("NONE", 0), "")


class ModelTest(unittest.TestCase):
    def run_session(self):
        db = fx.db()
        mon = model.Monitor(names(db))
        mon.frame_seconds = lambda n, fd: sources.frame_seconds(n, fd, 1e6, 5e6)
        feed_log(mon, decode.Decoder(db), session_lines())
        return mon

    def test_the_story_of_a_session(self):
        mon = self.run_session()
        texts = [e["text"] for e in mon.events]
        kinds = [e["kind"] for e in mon.events]
        self.assertEqual(texts[0], "box seen: IDLE")
        self.assertIn("state IDLE -> ENGAGE (U)", texts)
        self.assertIn("state ENGAGE -> ACTIVE (U)", texts)
        self.assertIn("ENGAGE_ACCEPTED", texts)
        self.assertIn("FAULT SLAVE_TIMEOUT: silent while armed (sub-code 1)", texts)
        self.assertIn("state ACTIVE -> FAULT", texts)
        self.assertIn("slave absent", texts)
        self.assertIn("reset: FAULT -> IDLE", texts)
        self.assertIn("RESET_ACCEPTED", texts)
        self.assertLess(texts.index("state ENGAGE -> ACTIVE (U)"), texts.index("state ACTIVE -> FAULT"))
        self.assertEqual(kinds.count("fault"), 1, "one fault, however many status frames repeat it")
        fault = next(e for e in mon.events if e["kind"] == "fault")
        self.assertEqual((fault["fault"], fault["subcode"], fault["cycle"], fault["priority"]),
                         ("SLAVE_TIMEOUT", 1, 1_000_000, 3))
        snap = mon.snapshot()
        self.assertEqual((snap["state"], snap["fault"]), ("IDLE", "NONE"))
        self.assertEqual(mon.faults["SLAVE_TIMEOUT"], 1)

    def test_a_box_that_starts_again_is_followed_not_ignored(self):
        db = fx.db()
        mon = model.Monitor(names(db))
        dec = decode.Decoder(db)
        sid = db.message("BOX_STATUS").can_id
        lines = [fx.candump_line(1.0 + i * 0.01, "vcan0", sid, fx.encode("BOX_STATUS", {
            "State": 3, "Mode": 1, "Page": 0, "Cycle": 50_000 + 10 * i, "ChainClosed": 1}, i)) for i in range(5)]
        lines.append(fx.candump_line(1.05, "vcan1", sid, fx.encode("BOX_STATUS", {
            "State": 3, "Mode": 1, "Page": 0, "Cycle": 50_030, "ChainClosed": 1}, 3)))  # the other bus's copy
        lines += [fx.candump_line(9.0 + i * 0.01, "vcan0", sid, fx.encode("BOX_STATUS", {
            "State": 1, "Page": 0, "Cycle": 1 + 10 * i, "ChainClosed": 1}, 100 + i)) for i in range(3)]
        feed_log(mon, dec, lines)
        texts = [e["text"] for e in mon.events]
        self.assertEqual(texts, ["box seen: ACTIVE", "box restarted: cycle 50040 -> 1", "box seen: IDLE"])
        self.assertEqual((mon.snapshot()["state"], mon.snapshot()["cycle"]), ("IDLE", 21))
        self.assertEqual(mon.age_n["master"], 5 + 3, "the other bus's copy of cycle 50030 taken once")

    def test_status_taken_once_per_cycle_from_both_buses(self):
        mon = self.run_session()
        n_status = sum(1 for f in frames_of(_LOGS["trace"]) if f.can_id == 0x130 and f.iface == "vcan0")
        self.assertGreater(n_status, 100)
        self.assertEqual(mon.age_n["master"], n_status + 20 + 1 - sum(
            1 for f in frames_of(_LOGS["trace"]) if f.can_id == 0x130 and f.iface == "vcan0" and f.data[4] >> 4 == 1),
            "page 0 of each cycle once (the slave bus's copy dropped), the fault tail and the reset")

    def test_decimation_keeps_at_most_one_point_per_bucket_and_the_peak(self):
        mon = self.run_session()
        pts = list(mon._points)
        ts = [t for t, _ in pts]
        self.assertEqual(len(ts), len(set(ts)))
        span = ts[-1] - ts[0]
        self.assertLessEqual(len(pts), span / mon.bucket_s + 2)
        for k in model.SERIES:
            self.assertTrue(any(k in p for _, p in pts), f"no {k} point")
        # the decimated peak equals the raw peak of |F_m x| over the trace
        db = fx.db()
        dec = decode.Decoder(db)
        raw = max(abs(dec.decode("x", f.can_id, f.data)[2]["FmX"]) for f in frames_of(_LOGS["trace"])
                  if f.can_id == db.message("BOX_TRACE").can_id)
        self.assertAlmostEqual(max(abs(p["fm_x"]) for _, p in pts if "fm_x" in p), raw, places=9)

    def test_trace_off_is_said(self):
        db = fx.db()
        mon = model.Monitor(names(db))
        feed_log(mon, decode.Decoder(db), text(_LOGS["plain"]).splitlines(keepends=True))
        snap = mon.snapshot()
        self.assertFalse(snap["trace_on"])
        self.assertEqual(snap["trace_frames"], 0)
        self.assertTrue(any("f_lat" in p for _, p in mon._points), "the lateral force needs no trace")
        self.assertFalse(any("d_tot_mm" in p for _, p in mon._points))

    def test_metrics_parse_and_agree(self):
        mon = self.run_session()
        text = metrics_mod.text(metrics_mod.registry(mon)).decode()
        got = {}
        for fam in text_string_to_metric_families(text):
            for s in fam.samples:
                got[(s.name, tuple(sorted(s.labels.items())))] = s.value
        self.assertEqual(got[("cutbox_box_state", (("state", "IDLE"),))], 1.0)
        self.assertEqual(got[("cutbox_box_state", (("state", "FAULT"),))], 0.0)
        self.assertEqual(got[("cutbox_faults_total", (("fault", "SLAVE_TIMEOUT"),))], 1.0)
        self.assertEqual(got[("cutbox_events_total", (("kind", "reset"),))], 1.0)
        dec = decode.Decoder(fx.db())
        n_slave = sum(1 for f in frames_of(_LOGS["trace"]) if dec.sender(f.can_id) == "slave")  # states, KEY_HELLO
        self.assertEqual(got[("cutbox_frames_total", (("node", "slave"), ("result", "good")))], n_slave)
        self.assertEqual(got[("cutbox_input_age_seconds_count", (("node", "master"),))], mon.age_n["master"])
        inf = got[("cutbox_input_age_seconds_bucket", (("le", "+Inf"), ("node", "slave")))]
        self.assertEqual(inf, mon.age_n["slave"])
        load = got[("cutbox_bus_load_ratio", (("iface", "vcan0"),))]
        self.assertTrue(0.2 < load < 0.8, f"bus load of vcan0 {load}")


class FollowTest(unittest.TestCase):
    def test_a_log_being_written_partial_lines_and_truncation(self):
        d = fx.tmpdir()
        path = os.path.join(d, "bus.log")
        lines = text(_LOGS["plain"]).splitlines(keepends=True)[:3000]
        got, stop = [], sources.Stop()

        def sink(t, iface, can_id, data, fd):
            got.append((t, can_id))

        th = threading.Thread(target=sources.follow, args=(path, sink, stop), kwargs={"poll_s": 0.005}, daemon=True)
        th.start()
        time.sleep(0.05)  # the file does not exist yet: follow waits for it
        with open(path, "w") as fh:
            fh.write("".join(lines[:1000]))
            fh.write(lines[1000][:20])  # half a line
            fh.flush()
            self._until(lambda: len(got) >= 1000)
            time.sleep(0.05)
            self.assertEqual(len(got), 1000, "a line without its newline is not taken")
            fh.write(lines[1000][20:] + "".join(lines[1001:2000]))
            fh.flush()
            self._until(lambda: len(got) >= 2000)
        with open(path, "w") as fh:  # truncated and rewritten (a new recording)
            fh.write("".join(lines[2000:2500]))
        self._until(lambda: len(got) >= 2500)
        stop.event.set()
        th.join(2)
        self.assertEqual(len(got), 2500)
        want = [parse_candump_line(x)[0] for x in lines[:2500]]
        self.assertEqual(got, [(f.t_us / 1e6, f.can_id) for f in want])
        shutil.rmtree(d)

    def _until(self, cond, seconds=10.0):
        end = time.monotonic() + seconds
        while not cond():
            if time.monotonic() > end:
                self.fail("timed out waiting for the follower")
            time.sleep(0.005)

    def test_malformed_lines_are_counted(self):
        d = fx.tmpdir()
        path = os.path.join(d, "bad.log")
        with open(path, "w") as fh:
            first = text(_LOGS["plain"]).splitlines(keepends=True)[0]
            fh.write("garbage\n(1.000000) vcan0 12G#00\n" + first + "\n# comment\n")
        got = []
        st = sources.play(path, lambda *x: got.append(x), sources.Stop(), speed=0)
        self.assertEqual(len(got), 1)
        self.assertEqual(sum(st.bad.values()), 2, dict(st.bad))
        shutil.rmtree(d)


class ApiTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        db = fx.db()
        cls.mon = model.Monitor(names(db))
        feed_log(cls.mon, decode.Decoder(db), session_lines()[:40000])
        cls.dir = fx.tmpdir()
        fake = os.path.join(cls.dir, "fake-console")
        with open(fake, "w") as fh:
            fh.write("#!/bin/sh\necho \"$@\" >> " + os.path.join(cls.dir, "argv") +
                     "\necho '{\"state\": \"ACTIVE\"}'\n")
        os.chmod(fake, 0o755)
        reqs = server.Requests(fake, "vcan0", 3, "/etc/k.keys", os.path.join(cls.dir, "st"))
        cls.srv = server.Server(0, cls.mon, reqs, rate_hz=50)
        cls.off = server.Server(0, cls.mon, None)
        for s in (cls.srv, cls.off):
            threading.Thread(target=s.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()

    @classmethod
    def tearDownClass(cls):
        for s in (cls.srv, cls.off):
            s.stopping.set()
            s.shutdown()
            s.server_close()
        shutil.rmtree(cls.dir)

    def req(self, srv, method, path, body=None, headers=None, host=True, origin=True, token=True):
        c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=10)
        h = {}
        if host:
            h["Host"] = f"127.0.0.1:{srv.port}"
        if origin and method == "POST":
            h["Origin"] = f"http://127.0.0.1:{srv.port}"
        if token and method == "POST":
            h["X-Cutbox-Token"] = srv.token
        if token and method == "GET" and path != "/metrics" and not path.startswith("/static"):
            path += ("&" if "?" in path else "?") + "token=" + srv.token
        h.update(headers or {})
        c.putrequest(method, path, skip_host=True)
        for k, v in h.items():
            c.putheader(k, v)
        data = json.dumps(body).encode() if isinstance(body, dict) else (body or b"")
        if method == "POST":
            c.putheader("Content-Length", str(len(data)))
        c.endheaders(data if method == "POST" else None)
        r = c.getresponse()
        out = r.read()
        hdrs = dict(r.getheaders())
        c.close()
        return r.status, out, hdrs

    def test_the_page_needs_the_token_and_this_host(self):
        code, body, h = self.req(self.srv, "GET", "/")
        self.assertEqual(code, 200)
        self.assertIn(b"cutbox monitor", body)
        self.assertIn("default-src 'none'", h["Content-Security-Policy"])
        self.assertEqual(h["Referrer-Policy"], "no-referrer")
        self.assertEqual(h["Cache-Control"], "no-store")
        self.assertEqual(self.req(self.srv, "GET", "/", token=False)[0], 401)
        self.assertEqual(self.req(self.srv, "GET", "/?token=" + "x" * 43, token=False)[0], 401)
        self.assertEqual(self.req(self.srv, "GET", "/", headers={"Host": "attacker.example:8470"})[0], 421)
        self.assertEqual(self.req(self.srv, "GET", "/", host=False)[0], 421)
        self.assertEqual(self.req(self.srv, "GET", "/", headers={"Origin": "http://attacker.example"})[0], 403)
        self.assertEqual(self.req(self.srv, "GET", "/static/vendor/uPlot.iife.min.js", token=False)[0], 200)
        self.assertEqual(self.req(self.srv, "GET", "/static/../server.py", token=False)[0], 404)
        self.assertEqual(self.req(self.srv, "GET", "/nothing")[0], 404)
        self.assertEqual(self.srv.server_address[0], "127.0.0.1")

    def test_state_and_metrics(self):
        code, body, _ = self.req(self.srv, "GET", "/api/state")
        self.assertEqual(code, 200)
        self.assertEqual(json.loads(body)["state"], self.mon.snapshot()["state"])
        code, body, h = self.req(self.srv, "GET", "/metrics", token=False)
        self.assertEqual(code, 200)
        self.assertTrue(h["Content-Type"].startswith("text/plain; version=0.0.4"))
        self.assertTrue(any(f.name == "cutbox_box_state" for f in text_string_to_metric_families(body.decode())))

    def test_event_stream(self):
        c = http.client.HTTPConnection("127.0.0.1", self.srv.port, timeout=10)
        c.request("GET", f"/events?token={self.srv.token}", headers={"Host": f"127.0.0.1:{self.srv.port}"})
        r = c.getresponse()
        self.assertEqual(r.status, 200)
        self.assertEqual(r.getheader("Content-Type"), "text/event-stream")
        msgs = []
        while len(msgs) < 2:
            line = r.fp.readline()
            if line.startswith(b"data: "):
                msgs.append(json.loads(line[6:]))
        c.close()
        first = msgs[0]
        self.assertEqual(first["status"]["state"], self.mon.snapshot()["state"])
        self.assertEqual([e["serial"] for e in first["events"]], [e["serial"] for e in self.mon.events])
        self.assertGreater(len(first["points"]), 100, "the first message carries the points so far")
        self.assertEqual(msgs[1]["events"], [], "events are sent once")
        self.assertEqual(self.req(self.srv, "GET", "/events", token=False)[0], 401)

    def test_requests_only_when_allowed_and_only_from_the_page(self):
        argv = os.path.join(self.dir, "argv")
        self.assertEqual(self.req(self.off, "POST", "/api/request", {"action": "reset"})[0], 403)
        self.assertEqual(self.req(self.srv, "POST", "/api/request", {"action": "reset"}, origin=False)[0], 403)
        self.assertEqual(self.req(self.srv, "POST", "/api/request", {"action": "reset"},
                                  headers={"Origin": "http://localhost.attacker.example"})[0], 403)
        self.assertEqual(self.req(self.srv, "POST", "/api/request", {"action": "reset"}, token=False)[0], 401)
        self.assertEqual(self.req(self.srv, "POST", "/api/request", {"action": "engage", "mode": "X"})[0], 400)
        self.assertEqual(self.req(self.srv, "POST", "/api/request", {"action": "shutdown"})[0], 400)
        self.assertEqual(self.req(self.srv, "POST", "/api/request", b"{")[0], 400)
        self.assertFalse(os.path.exists(argv), "no refused request ran cutbox-console")
        code, body, _ = self.req(self.srv, "POST", "/api/request", {"action": "engage", "mode": "U"})
        self.assertEqual(code, 200, body)
        self.assertEqual(json.loads(body)["status"], {"state": "ACTIVE"})
        ran = text(argv).split()
        self.assertEqual(ran[:8], ["--if", "vcan0", "--console", "3", "--state-file", os.path.join(self.dir, "st"),
                                   "--keys", "/etc/k.keys"])
        self.assertEqual(ran[8:11], ["engage", "--mode", "U"])
        code, _, _ = self.req(self.srv, "POST", "/api/request", {"action": "disengage", "mode": "T"},
                              headers={"Origin": f"http://localhost:{self.srv.port}"})
        self.assertEqual(code, 200)
        self.assertEqual(text(argv).splitlines()[-1].split()[8:], ["disengage", "--json", "--timeout", "5"])


class CommandLineTest(unittest.TestCase):
    def run_monitor(self, *args):
        return subprocess.run([sys.executable, fx.MONITOR, *args], capture_output=True, text=True, timeout=120)

    def test_help_version_usage(self):
        r = self.run_monitor("--help")
        self.assertEqual(r.returncode, 0)
        self.assertIn("usage: cutbox-monitor", r.stdout)
        r = self.run_monitor("--version")
        self.assertEqual(r.returncode, 0)
        self.assertTrue(r.stdout.startswith("cutbox-monitor "))
        for bad, what in ((["--log", "x", "--speed", "-1"], "--speed"), (["--log", "x", "--port", "70000"], "--port"),
                          (["--log", "x", "--allow-requests"], "--allow-requests"), ([], "required"),
                          (["--log", "x", "--if", "vcan0"], "not allowed with"),
                          (["--log", "x", "--bogus"], "--bogus")):
            r = self.run_monitor(*bad)
            self.assertEqual(r.returncode, 2, bad)
            self.assertIn(what, r.stderr)
            self.assertIn("usage:", r.stderr)

    def test_missing_log_and_summary(self):
        r = self.run_monitor("--log", "/nonexistent/bus.log", "--no-http")
        self.assertEqual(r.returncode, 1)
        self.assertIn("/nonexistent/bus.log", r.stderr)
        r = self.run_monitor("--log", _LOGS["plain"], "--speed", "0", "--no-http", "--summary", "--quiet",
                             "--journal", "off")
        self.assertEqual(r.returncode, 0, r.stderr)
        doc = json.loads(r.stdout)
        self.assertEqual(doc["state"], "ACTIVE")
        self.assertEqual(doc["mode"], "C")
        self.assertFalse(doc["trace_on"])


if __name__ == "__main__":
    unittest.main()
