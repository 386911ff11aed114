#!/usr/bin/python3
"""Bad frames for the box, injected with can-utils' cansend. Runs
INSIDE the vcan harness, called by tests/vcan/bus_badframes_test.sh while the
box runs (the master simulator stopped, the slave simulator running):

    bus_inject.py BIN_DIR STATE_FILE EVENTS_FILE PERIOD_US

Each step sends frames with cansend, waits for the box to have read them, and
reads BOX_STATUS through cutbox-console (E2eBadTotal, RxUnknown, state, fault,
and page 1's AuthBadMaster):
  MASTER_STATE (the master's own simulator stopped, so the link and its counter
    are ours): the script keys the master link itself (KEY_HELLO_MASTER under
    the master's TEST key, once the box no longer hears the real master; the
    KEY_SESSION adopted: v2frames.NodeEnd) and seals every MASTER_STATE it means
    to be good, so the counter rules are what judge them: a first frame
    (resynchronisation: bad or not, depending on the counter the box saw
    last), then valid counter+1 (+0 bad), the same counter again (stale: +0
    bad), a jump of 10 (+1 bad, resynchronised; tried again, up to four
    times, when the box missed a deadline meanwhile and so forgave it), valid
    again (+0); then
    (authentication) the next counter with another payload and a wrong MAC (CRC
    good): not a bad frame (+0), an authentication failure (AuthBadMaster +1),
    and it changes no receiver state: the good frame with that same counter
    that follows is +0 (had the forged one been taken, it would be a twin, +1);
  SLAVE_STATE (its simulator running): a wrong CRC (+1), a wrong length (32 of
    64 bytes, CRC over what is sent: +1), a classic CAN frame (+1);
  an unknown ID (0x7F0): never reaches the box (the socket's filters), +0, and
    RxUnknown +0;
  then a burst of bad-CRC SLAVE_STATE frames (cangen, one process, no gap):
    SLAVE_E2E (sub-code 2, CRC);
  then random frames on the box's IDs: the box keeps answering.
Writes "steps" (JSON list), "burst", "burst_n", "garbage_n", "alive_after_garbage"
into EVENTS_FILE for bus_check.py badframes.
"""

import argparse
import json
import os
import random
import subprocess
import sys
import time

import v2frames as v2

# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))),
                                "host_tools", "support"))
import cutbox_version  # noqa: E402

_ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
_ap.add_argument("bin_dir", metavar="BIN_DIR", help="where cutbox-console is")
_ap.add_argument("state_file", metavar="STATE_FILE", help="cutbox-console's --state-file")
_ap.add_argument("events_file", metavar="EVENTS_FILE", help="appended: what bus_check.py badframes reads")
_ap.add_argument("period_us", metavar="PERIOD_US", type=int, help="the box's loop.period_us")
cutbox_version.add_version_argument(_ap)
_args = _ap.parse_args()
BIN, STATE, EVENTS, PERIOD_US = _args.bin_dir, _args.state_file, _args.events_file, _args.period_us
CODEC = v2.Codec()
MASTER_STATE, SLAVE_STATE, OPERATOR = 0x110, 0x111, 0x120
DATA_ID = {MASTER_STATE: 0xCB02, SLAVE_STATE: 0xCB03}
LEN = {MASTER_STATE: 64, SLAVE_STATE: 64}  # frames v2


def crc16_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def payload(can_id: int, counter: int, length: int | None = None, bad_crc: bool = False, x: int = -800000) -> bytes:
    n = length or LEN[can_id]
    d = bytearray(n)
    d[2] = counter & 0xFF
    # a plausible pose inside the workspace (the values do not matter for E2E)
    d[12:16] = int(x).to_bytes(4, "little", signed=True)
    crc = crc16_ccitt_false(bytes(d[2:]) + bytes([DATA_ID[can_id] & 0xFF, DATA_ID[can_id] >> 8]))
    if bad_crc:
        crc ^= 0x5A5A
    d[0], d[1] = crc & 0xFF, crc >> 8
    return bytes(d)


# The master link, keyed by this script (the real master is stopped): its good
# frames are sealed under the session key, EchoCycle 0 (freshness 0; in IDLE
# any echo age keeps a node present).
NODE = v2.NodeEnd(CODEC, "master", random.SystemRandom().getrandbits(64))


def master(counter: int, x: int = -800000, mac: str = "good") -> bytes:
    d = payload(MASTER_STATE, counter, x=x)
    if mac == "good":
        return NODE.seal_state(d, 0)
    return CODEC.seal("MASTER_STATE", d, bytes(16), 0)  # a valid CRC, a MAC under a key nobody holds


def cansend(iface: str, can_id: int, data: bytes, fd: bool = True):
    spec = f"{can_id:03X}##1{data.hex().upper()}" if fd else f"{can_id:03X}#{data.hex().upper()}"
    subprocess.run(["cansend", iface, spec], check=True)


def status(iface="vcan0"):
    for _ in range(5):
        p = subprocess.run([f"{BIN}/cutbox-console", "--if", iface, "--state-file", STATE, "status", "--json",
                            "--timeout", "10"], capture_output=True, text=True)
        if p.returncode == 0:
            doc = json.loads(p.stdout)
            if doc.get("status_mac_failed"):
                raise RuntimeError(f"BOX_STATUS failed its MAC at the console: {p.stderr.strip()}")
            return doc
    raise RuntimeError(f"no BOX_STATUS: {p.stderr.strip()}")


def settle():
    time.sleep(0.2)  # the box reads the frames in its next cycle (8 ms); a status follows every cycle there


steps = []


def step(what, want_bad, send, want_unknown=0, want_auth=0, stall_forgives=False):
    """One step; with stall_forgives, returns False (not recorded) when the box
    missed a deadline meanwhile and counted nothing: a counter jump read in a
    stalled cycle is the box's own fault, never the node's (CONTROL_SPEC 7), so
    the caller tries again."""
    before = status()
    send()
    settle()
    after = status()
    d_bad = after["e2e_bad_total"] - before["e2e_bad_total"]
    d_unk = after["rx_unknown"] - before["rx_unknown"]
    d_auth = after["auth_bad_master"] - before["auth_bad_master"]
    d_missed = after["missed_deadlines"] - before["missed_deadlines"]
    if stall_forgives and d_bad == 0 and d_missed > 0:
        print(f"bus_inject: again: {what}: the box missed {d_missed} deadline(s) meanwhile and forgave the jump",
              flush=True)
        return False
    ok = ((want_bad is None or d_bad == want_bad) and d_unk == want_unknown and d_auth == want_auth
          and after["fault"] == "NONE")
    steps.append({"what": what, "want_bad": "?" if want_bad is None else want_bad, "bad_before": before["e2e_bad_total"],
                  "bad_after": after["e2e_bad_total"], "unknown_before": before["rx_unknown"],
                  "unknown_after": after["rx_unknown"], "auth_before": before["auth_bad_master"],
                  "auth_after": after["auth_bad_master"], "want_auth": want_auth, "state": after["state"],
                  "fault": after["fault"], "ok": ok})
    print(f"bus_inject: {'ok' if ok else 'FAIL'}: {what}: E2eBadTotal +{d_bad}, RxUnknown +{d_unk}, "
          f"AuthBadMaster +{d_auth}, missed deadlines +{d_missed}, state {after['state']}, fault {after['fault']}",
          flush=True)
    return True


def key_master_link() -> bool:
    """KEY_HELLO_MASTER until the box answers (it does once the real master's
    link is no longer live: its watchdog timeout after the stop)."""
    tx = v2.open_bus("vcan0", [0x7FE])
    rx = v2.open_bus("vcan0", [CODEC.can_id("KEY_SESSION")])
    t0 = time.monotonic()
    ok = NODE.key_up(tx, rx, timeout=20.0)
    tx.shutdown()
    rx.shutdown()
    print(f"bus_inject: {'ok' if ok else 'FAIL'}: the script keyed the master link (KEY_SESSION adopted after "
          f"{time.monotonic() - t0:.1f} s; Session {NODE.session:#018x})" if ok else
          "bus_inject: FAIL: no KEY_SESSION for the script's KEY_HELLO_MASTER within 20 s", flush=True)
    return ok


keyed = key_master_link()
ev_keyed = {"keyed": "yes" if keyed else "no"}
k = 100
step("MASTER_STATE, first injected frame (counter resynchronisation)", None,
     lambda: cansend("vcan0", MASTER_STATE, master(k)))
step("MASTER_STATE, valid (counter +1)", 0, lambda: cansend("vcan0", MASTER_STATE, master(k + 1)))
step("MASTER_STATE, repeated counter (stale, not bad)", 0, lambda: cansend("vcan0", MASTER_STATE, master(k + 1)))
# A loaded host can stall the box's loop just as the jump arrives: each try
# jumps 10 further from the counter the last one resynchronised to.
for attempt in range(4):
    k += 10
    jump = k + 1
    if step("MASTER_STATE, counter jumping by 10 (bad, resynchronised)", 1,
            lambda: cansend("vcan0", MASTER_STATE, master(jump)), stall_forgives=attempt < 3):
        break
step("MASTER_STATE, valid after the jump", 0, lambda: cansend("vcan0", MASTER_STATE, master(k + 2)))
step("MASTER_STATE, the next counter with another payload and a wrong MAC (CRC good): not a bad frame, an "
     "authentication failure", 0, lambda: cansend("vcan0", MASTER_STATE, master(k + 3, x=-700000, mac="wrong")),
     want_auth=1)
step("MASTER_STATE, valid with that same counter: the forged frame changed no receiver state (else a twin: +1)", 0,
     lambda: cansend("vcan0", MASTER_STATE, master(k + 3)))
step("SLAVE_STATE, wrong CRC", 1, lambda: cansend("vcan1", SLAVE_STATE, payload(SLAVE_STATE, 7, bad_crc=True)))
step("SLAVE_STATE, wrong length (32 of 64 bytes)", 1,
     lambda: cansend("vcan1", SLAVE_STATE, payload(SLAVE_STATE, 7, length=32)))
step("SLAVE_STATE, classic CAN frame (8 bytes)", 1,
     lambda: cansend("vcan1", SLAVE_STATE, payload(SLAVE_STATE, 7, length=8), fd=False))
step("unknown ID 0x7F0 (filtered by the box's socket: never judged)", 0,
     lambda: cansend("vcan0", 0x7F0, bytes(range(16))), want_unknown=0)

ev = {"steps": json.dumps(steps), **ev_keyed}
burst = 12
# One process, one frame per box period: cansend per frame is too slow under
# user-mode-linux (the slave's own frames would dilute the burst below the
# window's bound), and all at once would be more than 8 in one box cycle
# (babbling, sub-code 5, judged before the CRC count).
subprocess.run(["cangen", "vcan1", "-f", "-b", "-I", f"{SLAVE_STATE:03X}", "-L", "64", "-D",
                payload(SLAVE_STATE, 0, bad_crc=True).hex().upper(), "-n", str(burst), "-g",
                str(max(1, PERIOD_US // 1000)), "-p", "10"], check=True)
settle()
s = status()
ev["burst"] = json.dumps(s)
ev["burst_n"] = str(burst)
print(f"bus_inject: burst of {burst} bad-CRC SLAVE_STATE: state {s['state']} fault {s['fault']} sub {s['fault_sub']}",
      flush=True)

rng = random.Random(3)
garbage = 100
for i in range(garbage):
    can_id = rng.choice((MASTER_STATE, SLAVE_STATE, OPERATOR))
    fd = rng.random() < 0.8
    n = rng.choice((0, 1, 8, 12, 24, 32, 48, 64)) if fd else rng.randint(0, 8)
    cansend(rng.choice(("vcan0", "vcan1")), can_id, bytes(rng.getrandbits(8) for _ in range(n)), fd=fd)
settle()
try:
    status()
    status("vcan1")
    ev["alive_after_garbage"] = "yes"
except RuntimeError as e:
    ev["alive_after_garbage"] = f"no: {e}"
ev["garbage_n"] = str(garbage)
with open(EVENTS, "a", encoding="utf-8") as f:
    for key, val in ev.items():
        f.write(f"{key} {val}\n")
