#!/usr/bin/python3
"""Writes the seed corpus of the fuzz targets (tests/fuzz/corpus/<target>/).

Deterministic; rerun after a change of an input format (see the comment at the
top of each fuzz_<target>.cc) and commit the result. The param_image seeds
embed a compiled default image: pass it with --image (e.g.
build/release/config/default.cbp).
corpus/param_image/store_b_period_3048 is not generated: an input the fuzzer
found (slot B booting with loop.period_us 3048; it caught a harness bug, the
boot check stepping at 1 ms) kept as a regression.
Usage: make_seeds.py [--image FILE] [--out DIR]
"""
import argparse
import os
import random
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
# --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__)))),
                                "host_tools", "support"))
import cutbox_version  # noqa: E402


def write(out, target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(bytes(data))


# Payload lengths of the protocol table (firmware/src/protocol.cc), by message index.
LENS = [32, 32, 64, 64, 24, 64, 64, 24, 24, 24, 32]
BOX_STATUS, BOX_TRACE = 5, 6


def frame_seeds(out):
    # fuzz_frame.cc flags: bits 0-3 message, 0x10 fix the CRC, 0x20 the
    # message's length, 0x40 classic CAN, 0x80 a page selector byte follows.
    CRC, LEN, CLASSIC, PAGE = 0x10, 0x20, 0x40, 0x80
    rng = random.Random(6)
    for sel, n in enumerate(LENS):
        write(out, "frame", f"msg{sel}_fixed_crc", [sel | CRC | LEN] + [0] * n + [3, 1, 2, 2, 9, 0])
        write(out, "frame", f"msg{sel}_random", [sel | CRC | LEN] + [rng.randrange(256) for _ in range(n)])
        write(out, "frame", f"msg{sel}_bad_crc", [sel | LEN] + [rng.randrange(256) for _ in range(n)])
    # Both status pages and a page without signals; every trace tare selector.
    for page in (0, 1, 2):
        write(out, "frame", f"status_page{page}", [BOX_STATUS | CRC | LEN | PAGE, page] +
              [rng.randrange(256) for _ in range(64)])
    for sel in range(4):
        write(out, "frame", f"trace_tare_sel{sel}", [BOX_TRACE | CRC | LEN | PAGE, sel] +
              [rng.randrange(256) for _ in range(64)])
    # NA raw values in the states' signed signals, valid CRC: MASTER_STATE
    # int32 Px..YawRate at bytes 12..43; SLAVE_STATE int32 pose at 12..27,
    # int24 velocities at 28, 31, 34, 37, int32 wrench at 40..55.
    na = [0] * 64
    for off in range(12, 44, 4):
        na[off:off + 4] = [0, 0, 0, 0x80]
    write(out, "frame", "master_state_na", [2 | CRC | LEN] + na)
    na = [0] * 64
    for off in list(range(12, 28, 4)) + list(range(40, 56, 4)):
        na[off:off + 4] = [0, 0, 0, 0x80]
    for off in (28, 31, 34, 37):
        na[off:off + 3] = [0, 0, 0x80]
    write(out, "frame", "slave_state_na", [3 | CRC | LEN] + na)
    # A raw 11-bit ID (0x110) as a classic frame of 8 bytes; a 48-byte SLAVE_STATE.
    write(out, "frame", "raw_id_classic", [15 | CLASSIC, 0x10, 0x01, 8] + list(range(8)))
    write(out, "frame", "wrong_length", [3 | CRC, 48] + [0] * 48)


def image_seeds(out, image):
    write(out, "param_image", "default_as_is", [0] + list(image))
    write(out, "param_image", "default_fixed", [3] + list(image))
    bad_bool = bytearray(image)
    bad_bool[-1] = 2
    write(out, "param_image", "bad_bool_fixed", [3] + list(bad_bool))
    write(out, "param_image", "truncated", [0] + list(image[:100]))
    write(out, "param_image", "empty", [0])
    img2 = bytearray(image)
    img2[20:24] = struct.pack("<I", 7)
    half = (len(image) + 3) // 4
    write(out, "param_image", "store_two_slots", [4 | 2, half] + list(image[:half * 4]) + list(img2))
    write(out, "param_image", "store_b_newer", [4 | 2, (len(image) + 3) // 4] + list(image) + [0] * 3 + list(img2))


def box_seeds(out):
    # fuzz_box.cc: a configuration byte, then chunks [ctl, rep, ...].
    NODES = 0x07  # master + slave frames, deadman pressed
    SHARED, TRACE, TRACE_OWN = 0x01, 0x02, 0x04
    CONSOLE_SLAVE_BUS, CONSOLE_OWN = 1 << 3, 2 << 3

    def idle(n, ctl=NODES):
        b = []
        while n > 0:
            k = min(n, 64)
            b += [ctl, k - 1]
            n -= k
        return b

    def op_frame(request, mode=0, console=0, step=1, wrong_session=False, iface=None, stale=False, seq=None,
                 mac=None):
        # step 0 the same Seq, 1..4 +step, 5 +seq_window, 6 +seq_window+1, 7 `seq` (16 bits)
        # mac (variant 2): 0 the console key, 1 a wrong key, 2 none, 3 another Session's console key
        assert [wrong_session, stale, mac is not None].count(True) <= 1
        kind = 0 | (console << 3) | (0x60 if wrong_session else 0) | (0x20 if stale else 0)
        kind |= 0x40 if mac is not None else 0
        kind |= 0x80 if iface is not None else 0
        step = 7 if seq is not None else step
        b = [kind] + ([iface] if iface is not None else []) + [request | (mode << 3) | (step << 5)]
        b += list(struct.pack("<H", seq)) if seq is not None else []
        return b + ([mac] if mac is not None else [])

    def op(request, mode=0, ctl=NODES, **kw):
        return [ctl | (1 << 5), 0] + op_frame(request, mode, **kw)

    def extras(frames, ctl=NODES, rep=0):
        assert 1 <= len(frames) <= 7
        return [ctl | (len(frames) << 5), rep] + [b for f in frames for b in f]

    def raw(index, iface=0, data=None, fix_crc=True, length=None, mac=0):
        # Raw frame: ID kIds[index], on `iface`, the message's length (or `length`);
        # with fix_crc, mac 0 its sender's key, 1 a wrong key, 2 zeros, 3 as it is.
        s_ = index | (iface << 4) | (0x40 if length is None else 0)
        n = LENS[index] if length is None else length
        payload = list(data) if data is not None else [0] * n
        return [1 | (0x08 if fix_crc else 0) | (mac << 4), s_] + ([] if length is None else [length]) + payload

    def perturb(sel, value, ctl=NODES, rep=0):
        return [ctl, 0x40 | rep, sel] + list(struct.pack("<I", value & 0xFFFFFFFF))

    def flags(slave, enabled=0, chain_open=False, limited=False, echo=0, fault=False, mac=0, reboot=False):
        # mac: the model seals its states with 0 its key, 1 a wrong key, 2 nothing; reboot: a fresh Nonce
        sel = (1 if slave else 0) | (3 << 1)
        v = (1 if fault else 0) | (enabled << 1) | (8 if chain_open else 0) | (16 if limited else 0)
        v |= (mac << 5) | (0x80 if reboot else 0)
        v |= (echo & 0xFF) << 16
        return sel, v

    def engage(mode=1, **kw):
        return idle(30) + op(1, mode, **kw) + idle(800)

    for mode, name in ((1, "T"), (2, "U"), (3, "C")):
        write(out, "box", f"engage_{name}_disengage", [0] + engage(mode) + op(2, step=2) + idle(20))
    # Shared bus, the console on its own interface, the trace on its own: engage, disengage.
    write(out, "box", "shared_console_own_trace",
          [SHARED | CONSOLE_OWN | TRACE | TRACE_OWN] + engage(2) + op(2, step=2) + idle(20))
    # The console on the slave bus; a request on the master bus is not taken.
    write(out, "box", "console_slave_bus",
          [CONSOLE_SLAVE_BUS | TRACE] + idle(30) + op(1, 1, iface=0) + idle(20) + engage(1) + op(2, step=2) + idle(20))
    # A request for another Session is refused (not consumed); the right one engages.
    write(out, "box", "wrong_session_then_engage",
          [0] + idle(30) + op(1, 1, wrong_session=True) + idle(20) + op(1, 1, step=0) + idle(800) +
          op(2, wrong_session=True) + idle(20))
    # Seq: a repeat is ignored, beyond the window refused, per console.
    write(out, "box", "seq_repeat_window_consoles",
          [0] + idle(30) + op(1, 1) + idle(5) + op(2, step=0) + idle(5) + op(1, 1, step=6) + idle(5) +
          op(1, 2, console=1) + idle(800) + op(2, console=2, seq=0x1234) + idle(20) +
          op(1, 3, console=3, step=5, stale=True) + idle(100))
    # A request on the wrong interface (slave bus), then on the trace interface.
    write(out, "box", "request_wrong_bus",
          [0] + idle(30) + op(1, 1, iface=1) + idle(10) + op(1, 1, iface=2) + idle(10) + engage(1))
    # Foreign sender: a BOX_STATUS received in IDLE blocks engage for block_hold_ms;
    # then engage, and a SLAVE_CMD received in ACTIVE: FAULT(FOREIGN_SENDER).
    write(out, "box", "foreign_sender_idle_active",
          [0] + idle(30) + extras([raw(BOX_STATUS)]) + op(1, 1) + idle(1100) + op(1, 1) + idle(700) +
          extras([raw(1, iface=1)]) + idle(20))
    # The new IDs: KEY_HELLO_* on their own and on a wrong bus, KEY_SESSION (only the box sends it).
    write(out, "box", "key_frames",
          [0] + idle(30) + extras([raw(7), raw(8, iface=1), raw(9, iface=0), raw(8, iface=0), raw(7, iface=3)]) +
          idle(10) + engage(2) + extras([raw(7), raw(9)]) + idle(10) + extras([raw(10, iface=1)]) + idle(20))
    # Nodes that lie about Enabled: a slave that never reports 1 is never
    # acknowledged (FAULT SLAVE_DISABLED, NO_ACK); after rest and reset a master
    # reporting the opposite of what it is asked blocks engage (REFUSED_MASTER_ENABLED),
    # and so does a slave always reporting 1.
    sel, v = flags(True, enabled=1)
    b = [0] + perturb(sel, v) + idle(30) + op(1, 1) + idle(200) + [0x03, 0x80 | 9] + op(3, ctl=0x03) + idle(10)
    sel, v = flags(False, enabled=3)
    b += perturb(sel, v) + op(1, 2) + idle(100)
    sel, v = flags(True, enabled=2)
    b += [NODES, 0x80 | 9] + perturb(sel, v) + op(1, 3) + idle(50)
    write(out, "box", "nodes_lie_enabled", b)
    # The enabling chain open refuses engage; opening it in ACTIVE goes IDLE.
    sel, v = flags(True, chain_open=True)
    sel2, v2 = flags(True)
    write(out, "box", "chain_open",
          [0] + perturb(sel, v) + idle(30) + op(1, 1) + idle(20) + perturb(sel2, v2) + op(1, 1) + idle(700) +
          perturb(sel, v) + idle(20))
    # Echo age: in ACTIVE the slave echoes old cycles (stale: timeout), then cycles not yet sent (bad).
    sel, v = flags(True, echo=-6)
    sel2, v2 = flags(False, echo=2, limited=True)
    write(out, "box", "echo_stale_future",
          [0] + engage(1) + perturb(sel, v) + idle(40) + [NODES, 0x80 | 9] + op(3, ctl=0x03) + idle(10) +
          engage(3) + perturb(sel2, v2) + idle(20))
    # Twins (same counter, another payload), states on the wrong bus, a burst beyond the drain budget.
    write(out, "box", "twins_wrong_bus_burst",
          [0] + engage(1) + extras([[6, 10, 0x40], [5 | 0x08, 0], [5, 1]]) + idle(10) +
          extras([[6 | 0x08, 20, 0x01]]) + idle(10) +
          extras([raw(11, iface=1, data=[0x55] * 8, length=8), [7, 100]]) + idle(10) +
          extras([[2, 0], [7, 70]]) + idle(20))
    # Engage, the slave falls silent (SLAVE_TIMEOUT), deadman released, reset, engage again.
    b = (idle(30) + op(1, 1) + idle(700) + [0x05, 63] + [0x03, 9] + op(3, ctl=0x03) + [0x03, 9] +
         idle(10) + op(1, 2) + idle(700))
    write(out, "box", "fault_slave_timeout_reset", [0] + b)
    # Engage, then a large environment force on the slave (perturbation, persistent).
    b = engage(3) + perturb(1 | (2 << 1) | (2 << 3), 1000000, rep=20) + idle(30)
    write(out, "box", "active_ext_force", [0] + b)
    # Engage, then the master moves fast (a pose step) and velocity noise.
    b = engage(1) + perturb(0, -400000, rep=5) + perturb(0 | (1 << 1) | (1 << 3), 30000, rep=5) + idle(50)
    write(out, "box", "active_master_moves", [0] + b)
    # Engage, then late, early and backward cycles.
    b = engage(2) + [NODES | (2 << 3), 10, 40] + [NODES | (3 << 3), 3, 50] + [NODES | (2 << 3), 10, 4] + idle(100)
    write(out, "box", "active_time_jitter", [0] + b)
    # Engage, then bad frames: a zero SLAVE_STATE on the master bus, a short
    # MASTER_STATE, stale and jumped counters, a NaN signal, an engage while
    # active, a short OPERATOR_CMD.
    garbage = extras([
        raw(3, iface=0),
        raw(2, iface=0, data=[0xAA] * 48, fix_crc=False, length=48),
        [2, 0],
        [2 | 0x08, 7],
        [3, 8] + list(struct.pack("<I", 0x80000000)),
        op_frame(1, 0),
        raw(4, iface=0, data=[1] * 8, fix_crc=False, length=8),
    ], rep=29)
    write(out, "box", "active_bad_frames", [0] + engage(1) + garbage + idle(30))
    # Engage, then a bus goes error-passive with failed sends, later bus-off on
    # the slave bus, and loop overruns (harness events, not frames).
    health = lambda b: extras([[4, b]])
    b = (engage(2) + health(0x04 | 0x30) + idle(20) + health(0x01 | 0x02) + idle(20) +
         [0x03, 9] + health(0x00) + health(0x01) + op(3, ctl=0x03) + idle(10) + health(0xF0) + idle(30))
    write(out, "box", "active_bus_error_overruns", [0] + b)
    rng = random.Random(66)
    write(out, "box", "random", [rng.randrange(256) for _ in range(400)])

    # --- authentication. The node models key through KEY_HELLO in the
    # first cycle (the harness); these seeds attack it.
    NO_PROVIDER, NO_CONSOLE_KEY, NEAR_WRAP = 0x20, 0x40, 0x80
    WRONG_KEY, NO_MAC, TAMPERED = 1, 2, 3

    def forged(slave=False, n=1, more=()):
        # Each cycle, just after the node's real state, a copy with the next
        # counter (the one its next real state carries) sealed with a wrong key.
        kind = 2 | (0x08 if slave else 0) | (WRONG_KEY << 4)
        return [b for _ in range(n) for b in extras([[kind, 1]] + list(more))]
    # A forged MASTER_STATE before each real one: in IDLE engage is refused
    # (REFUSED_AUTH); after block_hold_ms it engages; in ACTIVE: MASTER_AUTH.
    write(out, "box", "auth_forged_master_state",
          [0] + idle(30) + forged(n=20) + forged(more=[op_frame(1, 1)]) + idle(1200) + op(1, 1) + idle(700) +
          forged(n=3) + idle(20))
    # The same for the slave's pose: SLAVE_AUTH in ACTIVE.
    write(out, "box", "auth_forged_slave_pose",
          [0] + engage(2) + forged(slave=True, n=3) + idle(20))
    # Forged requests for this Session: a wrong key, no MAC, another Session's
    # console key (refused, not consumed); then the right one engages; in
    # ACTIVE a DISENGAGE with a wrong MAC is honoured, and a tampered twin.
    write(out, "box", "auth_forged_requests",
          [0] + idle(30) + op(1, 1, mac=WRONG_KEY) + idle(5) + op(1, 1, step=0, mac=NO_MAC) + idle(5) +
          op(1, 1, step=0, mac=3) + idle(5) + op(1, 1, step=0) + idle(700) + op(2, mac=WRONG_KEY) + idle(20) +
          engage(1) + extras([[6 | (TAMPERED << 4), 20, 0x01], [3 | (NO_MAC << 4), 5, 0, 0, 0, 0]]) + idle(20))
    # The slave reboots in ACTIVE (a fresh Nonce): silent, SLAVE_TIMEOUT; its
    # KEY_HELLO is answered in FAULT, it keys again; deadman released, reset,
    # engage again.
    sel, v = flags(True, reboot=True)
    write(out, "box", "auth_node_reboot_fault_reset",
          [0] + engage(1) + perturb(sel, v) + idle(40) + [0x03, 9] + op(3, ctl=0x03) + [0x03, 9] + idle(10) +
          op(1, 3) + idle(700))
    # A master with the wrong key: not yet keyed within keying_ms, then MAC
    # failures (engage refused); then its own key again (a reboot re-keys it).
    sel, v = flags(False, mac=WRONG_KEY)
    sel2, v2 = flags(False, reboot=True)
    write(out, "box", "auth_wrong_key_node",
          [0] + perturb(sel, v) + idle(300) + op(1, 1) + idle(5) + perturb(sel2, v2) + idle(1300) + op(1, 1) +
          idle(700))
    # KEY_HELLOs of their own: the nodes' links are live in IDLE (refused), a
    # console's (answered), a wrong key (not answered), on the wrong bus; then
    # the master silent, a replayed hello with another Nonce takes the link in
    # FAULT, the master model re-keys on its watchdog; no KEY_SESSION in ACTIVE.
    nonce = lambda x: [0, 0, 0, 0] + list(struct.pack("<Q", x)) + [0] * 12
    write(out, "box", "auth_key_hellos",
          [0] + idle(30) + extras([raw(7, data=nonce(0x1111)), raw(8, iface=1, data=nonce(0x2222)),
                                   raw(9, data=nonce(0x3333)), raw(7, data=nonce(0x4444), mac=WRONG_KEY),
                                   raw(8, iface=0, data=nonce(0x5555))]) +
          engage(1) + extras([raw(7, data=nonce(0x6666)), raw(9, data=nonce(0x7777))]) + idle(10) +
          [0x03, 9] + op(3, ctl=0x03) + [0x02, 20] + extras([raw(7, data=nonce(0x8888))], ctl=0x02) + idle(200) +
          op(3) + idle(30))
    # Raw states with their CRC fixed: sealed with the node's key (garbage
    # values past the MAC), a wrong key, zeros, as they are.
    rng = random.Random(12)
    rnd = lambda n: [rng.randrange(256) for _ in range(n)]
    write(out, "box", "auth_raw_macs",
          [0] + idle(30) + extras([raw(2, data=rnd(64), mac=m) for m in range(4)] + [raw(3, iface=1, data=rnd(64))]) +
          idle(10) + op(1, 1) + idle(1150) + op(1, 1) + idle(700) +
          extras([raw(3, iface=1, data=rnd(64), mac=m) for m in range(4)]) + idle(20))
    # No MacProvider: nothing verifies, the box never engages.
    write(out, "box", "auth_no_provider", [NO_PROVIDER] + engage(1) + op(2) + idle(20))
    # No console key: no request verifies (engage refused), a DISENGAGE still goes through.
    write(out, "box", "auth_no_console_key", [NO_CONSOLE_KEY | TRACE] + engage(2) + op(2, mac=NO_MAC) + idle(20))
    # The 32-bit Cycle wrap inside ACTIVE: commands, states, status keep verifying.
    write(out, "box", "auth_cycle_wrap", [NEAR_WRAP] + engage(3) + op(2, step=2) + idle(20))


def bench_seeds(out):
    # fuzz_bench.cc: a configuration byte, then chunks [ctl, arg] (ctl bits 0-2
    # what, bits 3-7 ticks - 1; "corrupt" takes two more bytes).
    CLEAN, REQ, LOSE_FROM, CORRUPT, LOSE_TO, LATE, BUS, OFF = range(8)
    ENGAGE, DISENGAGE, RESET = 1, 2, 3

    def ticks(what, n, arg=0):
        return [what | ((n - 1) << 3), arg]

    def run(n):
        b = []
        while n > 0:
            k = min(n, 32)
            b += ticks(CLEAN, k)
            n -= k
        return b

    def engage(mode):
        return run(100) + ticks(REQ, 1, ENGAGE | (mode << 3)) + run(1500)

    def reset():
        return run(50) + ticks(REQ, 1, RESET) + run(100)

    for mode, name in ((1, "T"), (2, "U"), (3, "C")):
        write(out, "bench", f"engage_{name}_disengage",
              [0] + run(50) + engage(mode) + ticks(REQ, 1, DISENGAGE) + run(100))
    # ACTIVE, then each kind of trouble once, each followed by a reset and a new engage.
    write(out, "bench", "active_slave_lost", [0] + engage(1) + ticks(LOSE_FROM, 32, 2) + reset() + engage(2))
    write(out, "bench", "active_master_cmd_lost", [1] + engage(2) + ticks(LOSE_TO, 32, 1) + reset() + engage(3))
    write(out, "bench", "active_corrupt_frames",
          [0] + engage(3) + sum((ticks(CORRUPT, 2, k & 1) + [5 + k, 0x40] for k in range(12)), []) + run(200))
    write(out, "bench", "active_late_cycles",
          [0] + engage(1) + sum((ticks(LATE, 3, 20 * k) for k in range(1, 10)), []) + run(200))
    write(out, "bench", "active_bus_faults",
          [2] + engage(2) + ticks(BUS, 4, 0x04) + ticks(BUS, 4, 0x31) + ticks(BUS, 2, 0x08) + ticks(BUS, 8, 0x02)
          + reset() + engage(1))
    write(out, "bench", "active_nodes_and_box_off",
          [0] + engage(3) + ticks(OFF, 32, 4) + reset() + engage(1) + ticks(OFF, 32, 1) + reset()
          + engage(2) + ticks(OFF, 8, 2) + reset())
    write(out, "bench", "requests_out_of_table", [0] + run(20) + [REQ, 6, REQ, 7 | (3 << 3)] + engage(1) + [REQ, 7])


def main():
    ap = argparse.ArgumentParser(allow_abbrev=False, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--image", help="a compiled default parameter image (.cbp)")
    ap.add_argument("--out", default=os.path.join(HERE, "corpus"), help="corpus directory (default: %(default)s)")
    cutbox_version.add_version_argument(ap)
    a = ap.parse_args()
    frame_seeds(a.out)
    box_seeds(a.out)
    bench_seeds(a.out)
    if a.image:
        with open(a.image, "rb") as f:
            image_seeds(a.out, f.read())
    else:
        print("make_seeds: no --image: param_image seeds left as they are", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
