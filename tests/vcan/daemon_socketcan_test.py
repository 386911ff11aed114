"""The daemon on real SocketCAN. Runs INSIDE the vcan harness:

    host_tools/with-vcan -- /usr/bin/python3 tests/vcan/daemon_socketcan_test.py BIN_DIR

Checks, with python-can as the peer on vcan0 and vcan1:
  - an interface that does not exist, one that is classic CAN (MTU 16) and one
    that is down are refused at start with exit 1 and a message naming them;
  - the box sends MASTER_CMD only on the master bus and SLAVE_CMD only on the
    slave bus, as CAN FD frames with BRS, and BOX_STATUS on both;
  - the receive filters: a frame with a box-received ID reaches the box (a
    classic one is judged bad length, one with a bad CRC is judged bad, a valid
    one is taken), and so does a command ID sent by someone else (v2: a foreign
    sender, counted), while an extended frame with the same 11 bits and an
    unknown ID never reach it;
  - SIGTERM: exit 0, and the last command on each bus is enable=0 with the
    alive counter and the cycle number continuing, as the nodes expect;
  - targets and real time (CONTROL_SPEC 7 "Image and start-up"): --emulator runs
    on vcan and vxcan links and is refused on a link of another kind (dummy, lo)
    with exit 1, before any frame; a cell image (the defaults) without --emulator
    and without the rights for real time (prlimit, setpriv) exits 3 naming the
    failed call, and not one frame appears on vcan0 or vcan1, while the same run
    with --emulator sends its commands;
  - v2, the Session and the console bus: the Session the daemon prints at start
    is the one BOX_STATUS page 1 carries, and a restart draws another;
    --console-if against an image with bus.console_bus 0 and an image with
    bus.console_bus = 2 without --console-if are bad flags (exit 2); with
    bus.console_bus = 2 and --console-if on a third vcan interface, BOX_STATUS
    goes out there too, an OPERATOR_CMD there is taken (its Seq consumed,
    reported on page 1) and the same request on the master bus is counted on
    the wrong bus (RxWrongBus) and consumes nothing.
Under user-mode-linux (CUTBOX_VCAN_ROUTE=uml) the daemon runs on the emulator
profile (the image <build>/config/emulator.cbp of config/profiles/emulator.toml: 8 ms
period); natively, on the defaults.
Every start passes --emulator (the harness's links are vcan) but the ones that
check what happens without it.
Asserts in frames and box counters, never in wall time. Exits 1 naming the
first failed check.
"""

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time

import can

import v2frames

REPO = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else REPO / "build" / "bin")
CUTBOX = str(BIN / "cutbox")
ROUTE = os.environ.get("CUTBOX_VCAN_ROUTE", "")
# The daemon boots from a parameter image: the build compiles the profiles into <build>/config.
IMAGE_DIR = pathlib.Path(os.environ.get("CUTBOX_IMAGE_DIR", str(BIN.parent / "config")))
PROFILE = ["--image", str(IMAGE_DIR / "emulator.cbp")] if ROUTE == "uml" else []

ID_MASTER_CMD, ID_SLAVE_CMD, ID_MASTER_STATE, ID_OPERATOR_CMD, ID_BOX_STATUS = 0x100, 0x101, 0x110, 0x120, 0x130
MASTER_STATE_LEN, MASTER_STATE_DATA_ID = 64, 0xCB02  # frames v2
CMD_LEN = 32

failures = []

# A run without --emulator needs link keys that are not the public TEST
# keys (else exit 4 before any socket): random ones, mode 0600, for this test only.
_KEYS_DIR = tempfile.TemporaryDirectory(prefix="cutbox-vcan-keys-")
CELL_KEYS_PATH = pathlib.Path(_KEYS_DIR.name) / "cutbox.keys"
CELL_KEYS_PATH.write_text("cutbox-keys v1\n" + "".join(f"{link} 1 {os.urandom(16).hex()}\n"
                                                         for link in ("master", "slave", "console")))
CELL_KEYS_PATH.chmod(0o600)
CELL_KEYS = ["--keys", str(CELL_KEYS_PATH)]


def check(cond, what):
    print(("daemon_socketcan_test: ok: " if cond else "daemon_socketcan_test: FAIL: ") + what, flush=True)
    if not cond:
        failures.append(what)
    return cond


def crc16_ccitt_false(data):
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def e2e_frame(length, data_id, counter, good_crc=True):
    """An all-zero state payload with a correct (or broken) E2E header."""
    d = bytearray(length)
    d[2] = counter
    crc = crc16_ccitt_false(bytes(d[2:]) + bytes([data_id & 0xFF, data_id >> 8]))
    if not good_crc:
        crc ^= 0x5A5A
    d[0], d[1] = crc & 0xFF, crc >> 8
    return bytes(d)


def refused(args, needle, what, emulator=True):
    flags = ["--emulator", "--priority", "0"] if emulator else CELL_KEYS  # without: the default priority, real time
    p = subprocess.run([CUTBOX, *args, *flags, "--cycles", "3"], capture_output=True, text=True, timeout=300)
    check(p.returncode == 1 and needle in p.stderr, f"{what}: exit {p.returncode}, stderr {p.stderr.strip()!r}")


def ip(*args):
    return subprocess.run(["ip", *args], capture_output=True, text=True)


def start_refusals():
    refused(["--master-if", "vcan9", "--slave-if", "vcan1"], "vcan9: no such interface", "missing interface vcan9")
    refused(["--master-if", "vcan9", "--slave-if", "vcan1"], "vcan9: no such interface",
            "missing interface vcan9, without --emulator (the SocketCAN port's refusal)", emulator=False)
    name = "cbxclassic0"
    r = ip("link", "add", "dev", name, "type", "vcan")
    if not check(r.returncode == 0, f"ip link add {name} type vcan ({r.stderr.strip()})"):
        return
    try:
        ip("link", "set", name, "mtu", "16")  # vcan defaults to CAN FD (72): make it classic
        ip("link", "set", name, "up")
        refused(["--master-if", name, "--slave-if", "vcan1"], f"{name}: MTU is 16, not 72",
                "classic CAN interface (MTU 16)")
        ip("link", "set", name, "down")
        ip("link", "set", name, "mtu", "72")
        refused(["--master-if", "vcan0", "--slave-if", name], f"{name}: the interface is down", "interface down")
    finally:
        ip("link", "delete", "dev", name)


def collect(bus, until, seconds):
    """Frames from `bus` until until(frames) holds or `seconds` pass."""
    frames, end = [], time.monotonic() + seconds
    while time.monotonic() < end and not until(frames):
        m = bus.recv(timeout=0.5)
        if m is not None:
            frames.append(m)
    return frames


def count(frames, can_id):
    return sum(1 for m in frames if m.arbitration_id == can_id and not m.is_extended_id)


def add_link(name, *kind):
    """ip link add NAME KIND...; under user-mode-linux the module is loaded
    first when the harness did not (it loads can, can-raw, can-dev, vcan)."""
    r = ip("link", "add", "dev", name, *kind)
    if r.returncode != 0:
        module = {"vxcan": "drivers/net/can/vxcan.ko", "dummy": "drivers/net/dummy.ko"}[kind[1]]
        if ROUTE == "uml":
            subprocess.run(["insmod", f"/usr/lib/uml/modules/{os.uname().release}/kernel/{module}"],
                           capture_output=True)
        else:
            subprocess.run(["modprobe", kind[1]], capture_output=True)
        r = ip("link", "add", "dev", name, *kind)
    return check(r.returncode == 0, f"ip link add {name} {' '.join(kind)} ({r.stderr.strip()})")


def quiet_after(buses, p_args, what):
    """Runs the daemon with p_args while listening on `buses`; the frames seen
    during the run and after it (the sockets keep what they received)."""
    p = subprocess.run(p_args, capture_output=True, text=True, timeout=300)
    frames = []
    for b in buses:
        frames += collect(b, lambda f: False, 2)
    print(f"daemon_socketcan_test: {what}: exit {p.returncode}, {len(frames)} frame(s) seen", flush=True)
    return p, frames


def emulator_links():
    """--emulator only on virtual CAN links (the kernel's link kind)."""
    a, b = "cbxvx0", "cbxvx1"
    if add_link(a, "type", "vxcan", "peer", "name", b):
        try:
            for n in (a, b):
                ip("link", "set", n, "mtu", "72")
                ip("link", "set", n, "up")
            p = subprocess.run([CUTBOX, "--emulator", "--master-if", a, "--slave-if", "vcan1", "--priority", "0",
                                "--cycles", "5", *PROFILE], capture_output=True, text=True, timeout=300)
            check(p.returncode == 0 and f"virtual CAN links {a} vxcan, vcan1 vcan" in p.stdout,
                  f"--emulator on a vxcan link and a vcan link runs: exit {p.returncode} "
                  f"({(p.stderr.strip() or p.stdout.strip())[-300:]!r})")
        finally:
            ip("link", "delete", "dev", a)
    bus0 = can.Bus(interface="socketcan", channel="vcan0", fd=True)
    bus1 = can.Bus(interface="socketcan", channel="vcan1", fd=True)
    try:
        name = "cbxdummy0"
        if add_link(name, "type", "dummy"):
            try:
                ip("link", "set", name, "up")
                p, frames = quiet_after([bus1], [CUTBOX, "--emulator", "--master-if", name, "--slave-if", "vcan1",
                                                 "--priority", "0", "--cycles", "5", *PROFILE], "--emulator on dummy")
                check(p.returncode == 1 and f"--emulator runs only on virtual CAN links (vcan, vxcan): {name} is "
                      f"'dummy'; not starting" in p.stderr and not frames,
                      f"--emulator on a link of kind dummy: exit 1, refused by name, no frame on vcan1 "
                      f"(exit {p.returncode}, {len(frames)} frames, {p.stderr.strip()!r})")
            finally:
                ip("link", "delete", "dev", name)
        p, frames = quiet_after([bus0], [CUTBOX, "--emulator", "--master-if", "vcan0", "--slave-if", "lo",
                                         "--priority", "0", "--cycles", "5", *PROFILE], "--emulator with lo")
        check(p.returncode == 1 and "lo reports no link kind" in p.stderr and not frames,
              f"--emulator with the slave on lo (no link kind): exit 1, no frame on vcan0 "
              f"(exit {p.returncode}, {len(frames)} frames, {p.stderr.strip()!r})")
    finally:
        bus0.shutdown()
        bus1.shutdown()


def realtime_refusal():
    """A cell image without --emulator and without real time: exit 3, no frame."""
    drop = ["prlimit", "--rtprio=0", "--memlock=65536"]
    if os.geteuid() == 0:
        drop += ["setpriv", "--bounding-set=-sys_nice,-ipc_lock", "--inh-caps=-sys_nice,-ipc_lock", "--"]
    bus0 = can.Bus(interface="socketcan", channel="vcan0", fd=True)
    bus1 = can.Bus(interface="socketcan", channel="vcan1", fd=True)
    try:
        base = [*drop, CUTBOX, "--master-if", "vcan0", "--slave-if", "vcan1", "--cycles", "30", *CELL_KEYS]  # cell
        p, frames = quiet_after([bus0, bus1], base, "cell image without the rights for real time")
        check(p.returncode == 3 and "refusing to run without real time" in p.stderr and
              "sched_setscheduler(SCHED_FIFO, 80) failed: Operation not permitted (EPERM)" in p.stderr and
              "mlockall(MCL_CURRENT|MCL_FUTURE) failed" in p.stderr and not frames,
              f"a cell image without real time: exit 3 naming SCHED_FIFO and mlockall, not one frame on vcan0/vcan1 "
              f"(exit {p.returncode}, {len(frames)} frames, {p.stderr.strip()[-400:]!r})")
        # The positive control: the same run, the same listeners, with --emulator.
        p, frames = quiet_after([bus0, bus1], [*base, "--emulator"], "the same with --emulator")
        check(p.returncode == 0 and "warning: sched_setscheduler(SCHED_FIFO, 80) failed" in p.stderr and
              count(frames, ID_MASTER_CMD) >= 1 and count(frames, ID_SLAVE_CMD) >= 1,
              f"the same run with --emulator warns and runs: its commands are seen (exit {p.returncode}, "
              f"MASTER_CMD {count(frames, ID_MASTER_CMD)}, SLAVE_CMD {count(frames, ID_SLAVE_CMD)})")
    finally:
        bus0.shutdown()
        bus1.shutdown()


def main_run():
    with tempfile.TemporaryDirectory() as d:
        stats = pathlib.Path(d) / "stats.json"
        bus0 = can.Bus(interface="socketcan", channel="vcan0", fd=True)
        bus1 = can.Bus(interface="socketcan", channel="vcan1", fd=True)
        cmd = [CUTBOX, "--emulator", "--master-if", "vcan0", "--slave-if", "vcan1", "--priority", "0", "--stats-json",
               str(stats), *PROFILE]
        print("$ " + " ".join(cmd), flush=True)
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            f0 = collect(bus0, lambda f: count(f, ID_MASTER_CMD) >= 10, 120)
            f1 = collect(bus1, lambda f: count(f, ID_SLAVE_CMD) >= 10, 120)
            check(count(f0, ID_MASTER_CMD) >= 10, f"MASTER_CMD on vcan0 ({count(f0, ID_MASTER_CMD)} seen)")
            check(count(f1, ID_SLAVE_CMD) >= 10, f"SLAVE_CMD on vcan1 ({count(f1, ID_SLAVE_CMD)} seen)")
            check(count(f0, ID_SLAVE_CMD) == 0 and count(f1, ID_MASTER_CMD) == 0, "each command only on its own bus")
            cmds = [m for m in f0 if m.arbitration_id == ID_MASTER_CMD]
            check(all(m.is_fd and m.bitrate_switch and len(m.data) == CMD_LEN for m in cmds),
                  f"commands are CAN FD frames with BRS, {CMD_LEN} bytes")
            check(all(m.data[3] & 1 == 0 for m in cmds), "IDLE: every command has enable=0")
            s0 = collect(bus0, lambda f: count(f, ID_BOX_STATUS) >= 1, 60)
            s1 = collect(bus1, lambda f: count(f, ID_BOX_STATUS) >= 1, 60)
            check(count(s0, ID_BOX_STATUS) >= 1 and count(s1, ID_BOX_STATUS) >= 1, "BOX_STATUS on both buses")
            page1 = v2frames.StatusWatch(bus0, CODEC).wait_page1(300)
            session_on_bus = v2frames.session_of(page1) if page1 is not None else None

            # What the filters must pass and stop. First drop what queued in the test's
            # own socket while it waited for page 1 (else the 20 commands counted below
            # may all be old ones and SIGTERM may reach the box before it read the frames).
            while bus0.recv(timeout=0) is not None:
                pass
            send = lambda **kw: bus0.send(can.Message(**kw))
            send(arbitration_id=ID_MASTER_STATE, is_extended_id=False, is_fd=False, data=bytes(8))  # classic
            send(arbitration_id=ID_MASTER_STATE, is_extended_id=False, is_fd=True, bitrate_switch=True,
                 data=e2e_frame(MASTER_STATE_LEN, MASTER_STATE_DATA_ID, 1, good_crc=False))
            send(arbitration_id=ID_MASTER_STATE, is_extended_id=False, is_fd=True, bitrate_switch=True,
                 data=e2e_frame(MASTER_STATE_LEN, MASTER_STATE_DATA_ID, 2))
            send(arbitration_id=ID_MASTER_STATE, is_extended_id=True, is_fd=True, bitrate_switch=True,
                 data=e2e_frame(MASTER_STATE_LEN, MASTER_STATE_DATA_ID, 3))
            send(arbitration_id=0x7FF, is_extended_id=False, is_fd=True, data=bytes(8))
            send(arbitration_id=ID_MASTER_CMD, is_extended_id=False, is_fd=True, data=bytes(CMD_LEN))
            # Let the box run some cycles (counted in its own commands, not in time).
            late = {0: collect(bus0, lambda f: count(f, ID_MASTER_CMD) >= 20, 120), 1: []}
            p.send_signal(signal.SIGTERM)
            out, err = p.communicate(timeout=300)
        finally:
            if p.poll() is None:
                p.kill()
                p.communicate()
        check(p.returncode == 0, f"SIGTERM: exit {p.returncode} (stderr {err.strip()!r})")
        check("stopped (signal SIGTERM)" in out, "the daemon reports the stop")
        printed = printed_session(out)
        check(printed is not None and printed != 0 and printed == session_on_bus,
              f"the Session printed at start ({hex(printed or 0)}) is the one BOX_STATUS page 1 carries "
              f"({hex(session_on_bus or 0)})")
        SESSIONS.append(printed)

        for k, bus, can_id, name in ((0, bus0, ID_MASTER_CMD, "MASTER_CMD"), (1, bus1, ID_SLAVE_CMD, "SLAVE_CMD")):
            rest = late[k] + collect(bus, lambda f: False, 2)
            tail = [m for m in rest if m.arbitration_id == can_id]
            if not check(len(tail) >= 2, f"{name}: frames up to the end ({len(tail)})"):
                continue
            prev, last = tail[-2], tail[-1]
            check(last.data[3] & 1 == 0, f"{name}: the last command has enable=0")
            check(last.data[2] == (prev.data[2] + 1) % 256, f"{name}: the alive counter continues "
                  f"({prev.data[2]} -> {last.data[2]})")
            cyc = lambda m: int.from_bytes(m.data[4:8], "little")
            check(cyc(last) == cyc(prev) + 1, f"{name}: the cycle continues ({cyc(prev)} -> {cyc(last)})")
        bus0.shutdown()
        bus1.shutdown()

        s = json.loads(stats.read_text())
        box = s["box"]
        port0 = s["ports"][0]
        print(f"daemon_socketcan_test: box {box}", flush=True)
        print(f"daemon_socketcan_test: vcan0 {port0}", flush=True)
        check(port0["name"] == "vcan0" and port0["rx_frames"] == 4 and port0["rx_classic"] == 1,
              "vcan0 passed up exactly the 4 frames with a protocol ID (1 classic, 1 MASTER_CMD of another sender): "
              "not the extended or the unknown ID")
        check(box["rx"] == 4 and box["rx_bad"] == 2 and box["rx_unknown"] == 0 and box["rx_foreign"] == 1,
              "the box judged 4 frames: bad length, bad CRC, valid, and a MASTER_CMD it did not send (foreign sender)")
        check(box["state"] in ("IDLE", "FAULT") and (box["state"] == "IDLE" or box["fault"] == 15),
              f"never engaged (state {box['state']}, fault {box['fault']})")
        check(s["loop"]["final_sent"], "the final safe commands were sent")


CODEC = v2frames.Codec()
SESSIONS = []


def printed_session(out: str):
    for line in out.splitlines():
        if line.startswith("cutbox: session 0x"):
            return int(line.split()[2], 16)
    return None


def usage_refused(args, needle, what):
    p = subprocess.run([CUTBOX, "--emulator", *args, "--priority", "0", "--cycles", "3"], capture_output=True,
                       text=True, timeout=300)
    check(p.returncode == 2 and needle in p.stderr, f"{what}: exit {p.returncode} (want 2), stderr "
          f"{p.stderr.strip().splitlines()[0] if p.stderr.strip() else ''!r}")


def copy_of_source(path: pathlib.Path) -> str:
    """The text of a parameter source for a copy elsewhere: its constraint
    profiles (profiles = [...], relative to it) named by absolute paths."""
    def absolute(m):
        names = [n.strip().strip('"') for n in m.group(1).split(",") if n.strip()]
        return "profiles = [" + ", ".join(f'"{path.parent / n}"' for n in names) + "]"
    return re.sub(r"^profiles = \[(.*)\]$", absolute, path.read_text(), flags=re.M)


def console_bus_run():
    """bus.console_bus = 2: the console on a third interface (--console-if)."""
    usage_refused(["--master-if", "vcan0", "--slave-if", "vcan1", "--console-if", "vcan9", *PROFILE],
                  "--console-if vcan9 is only for bus.console_bus = 2", "--console-if with bus.console_bus 0")
    with tempfile.TemporaryDirectory() as d:
        params = pathlib.Path(d) / "console2.toml"
        base = copy_of_source(REPO / "config" / "profiles" / "emulator.toml") if PROFILE else ""
        params.write_text(base + "\n[bus]\nconsole_bus = 2\n")
        image = pathlib.Path(d) / "console2.cbp"
        r = subprocess.run([str(BIN / "cutbox-param"), "compile", str(params), "-o", str(image)], capture_output=True,
                           text=True, timeout=120)
        if not check(r.returncode == 0, f"cutbox-param compile {params} ({r.stderr.strip()})"):
            return
        usage_refused(["--master-if", "vcan0", "--slave-if", "vcan1", "--image", str(image)],
                      "--console-if IF is required", "bus.console_bus = 2 without --console-if")
        name = "cbxconsole0"
        r = ip("link", "add", "dev", name, "type", "vcan")
        if not check(r.returncode == 0, f"ip link add {name} type vcan ({r.stderr.strip()})"):
            return
        try:
            ip("link", "set", name, "mtu", "72")
            ip("link", "set", name, "up")
            busc = can.Bus(interface="socketcan", channel=name, fd=True)
            bus0 = can.Bus(interface="socketcan", channel="vcan0", fd=True)
            cmd = [CUTBOX, "--emulator", "--master-if", "vcan0", "--slave-if", "vcan1", "--console-if", name,
                   "--priority", "0", "--image", str(image)]
            print("$ " + " ".join(cmd), flush=True)
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            try:
                wc = v2frames.StatusWatch(busc, CODEC)
                page1 = wc.wait_page1(600)
                if not check(page1 is not None, f"BOX_STATUS page 1 on the console's own interface {name}"):
                    return
                session = v2frames.session_of(page1)
                # The same engage request (console 2, Seq 100, this boot's Session) first on
                # the master bus (not the console bus: counted, consumes nothing), then on
                # the console's interface (taken: no nodes, so refused, but its Seq consumed).
                for k, bus in enumerate((bus0, busc)):
                    bus.send(can.Message(arbitration_id=ID_OPERATOR_CMD, is_extended_id=False, is_fd=True,
                                         bitrate_switch=True,
                                         data=CODEC.request("ENGAGE", session, "T", console=2, seq=100,
                                                            counter=k)))  # sealed: the console key of this Session
                    wc.drain()
                    # the second page 1 after the frame: the first may have left before the box read it
                    got = wc.wait_page1(300) and wc.wait_page1(300)
                    got0 = wc.page0
                    if not check(got is not None and got0 is not None, "BOX_STATUS pages 0 and 1 after the request"):
                        return
                    valid = int(got["SeqValid"]) >> 2 & 1
                    if k == 0:
                        check(valid == 0 and got0["RxWrongBus"] >= 1,
                              f"OPERATOR_CMD on the master bus with bus.console_bus = 2: counted on the wrong bus "
                              f"(RxWrongBus {got0['RxWrongBus']}), nothing consumed (SeqValid bit 2 = {valid})")
                    else:
                        ev = CODEC.name_of("BOX_STATUS", "Event", got0["Event"])
                        check(valid == 1 and got["Seq2"] == 100 and got0["RxWrongBus"] == 1,
                              f"OPERATOR_CMD on {name}: taken (Seq2 {got['Seq2']}, SeqValid bit 2 = {valid}, event "
                              f"{ev}), RxWrongBus still {got0['RxWrongBus']}")
                p.send_signal(signal.SIGTERM)
                out, err = p.communicate(timeout=300)
            finally:
                if p.poll() is None:
                    p.kill()
                    p.communicate()
                busc.shutdown()
                bus0.shutdown()
            check(p.returncode == 0, f"console bus run: SIGTERM, exit {p.returncode} ({err.strip()[-200:]!r})")
            check(f"console on {name} (its own interface)" in out, "the daemon names the console's interface")
            printed = printed_session(out)
            check(printed == session, f"the printed Session {hex(printed or 0)} is page 1's {hex(session)}")
            SESSIONS.append(printed)
            check(len(SESSIONS) == 2 and SESSIONS[0] != SESSIONS[1],
                  f"each start draws a new Session ({[hex(x or 0) for x in SESSIONS]})")
        finally:
            ip("link", "delete", "dev", name)


def main():
    print(f"daemon_socketcan_test: route {ROUTE or '?'}, profile {'emulator' if PROFILE else 'defaults'}", flush=True)
    check(ROUTE in ("native", "uml"), "run through host_tools/with-vcan")
    check(os.access(CUTBOX, os.X_OK), f"{CUTBOX} exists")
    if failures:
        return 1
    start_refusals()
    emulator_links()
    realtime_refusal()
    main_run()
    console_bus_run()
    if failures:
        print(f"daemon_socketcan_test: {len(failures)} failure(s): {failures[0]}", file=sys.stderr)
        return 1
    print("daemon_socketcan_test: all passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
