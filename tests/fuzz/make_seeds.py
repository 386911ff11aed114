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


def write(out, target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(bytes(data))


def frame_seeds(out):
    lens = [24, 24, 48, 64, 8, 48, 64]
    rng = random.Random(6)
    for sel, n in enumerate(lens):
        write(out, "frame", f"msg{sel}_fixed_crc", [sel | 0x08 | 0x10] + [0] * n + [3, 1, 2, 2, 9, 0])
        write(out, "frame", f"msg{sel}_random", [sel | 0x08 | 0x10] + [rng.randrange(256) for _ in range(n)])
        write(out, "frame", f"msg{sel}_bad_crc", [sel | 0x10] + [rng.randrange(256) for _ in range(n)])
    # NA raw values in the state's signed signals, valid CRC.
    na = [0] * 48
    for off in range(12, 48, 4):
        na[off:off + 4] = [0, 0, 0, 0x80]
    write(out, "frame", "master_state_na", [2 | 0x08 | 0x10] + na)
    write(out, "frame", "raw_id_classic", [7 | 0x20, 0x10, 0x01, 8] + list(range(8)))
    write(out, "frame", "wrong_length", [3 | 0x08, 48] + [0] * 48)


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
    NODES = 0x07  # master + slave frames, deadman pressed

    def idle(n):
        b = []
        while n > 0:
            k = min(n, 64)
            b += [NODES, k - 1]
            n -= k
        return b

    def op(request, mode=0, ctl=NODES):
        return [ctl | (1 << 5), 0, 0, request | (mode << 2) | 0x10]

    for mode, name in ((1, "T"), (2, "U"), (3, "C")):
        b = idle(30) + op(1, mode) + idle(800) + op(2) + idle(20)
        write(out, "box", f"engage_{name}_disengage", b)
    # Engage, the slave falls silent (SLAVE_TIMEOUT), deadman released, reset, engage again.
    b = (idle(30) + op(1, 1) + idle(700) + [0x05, 63] + [0x03, 9] + op(3, 0, 0x03) + [0x03, 9] +
         idle(10) + op(1, 2) + idle(700))
    write(out, "box", "fault_slave_timeout_reset", b)
    # Engage, then a large environment force on the slave (perturbation, persistent).
    b = idle(30) + op(1, 3) + idle(700) + [NODES, 0x40 | 20, 1 | (2 << 1) | (2 << 3)] + list(
        struct.pack("<i", 1000000)) + idle(30)
    write(out, "box", "active_ext_force", b)
    # Engage, then the master moves fast (a pose step) and velocity noise.
    b = idle(30) + op(1, 1) + idle(700) + [NODES, 0x40 | 5, 0 | (0 << 1) | (0 << 3)] + list(
        struct.pack("<i", -400000)) + [NODES, 0x40 | 5, 0 | (1 << 1) | (1 << 3)] + list(struct.pack("<i", 30000)) + idle(50)
    write(out, "box", "active_master_moves", b)
    # Engage, then late, early and backward cycles.
    b = idle(30) + op(1, 2) + idle(700) + [NODES | (2 << 3), 10, 40] + [NODES | (3 << 3), 3, 50] + [
        NODES | (2 << 3), 10, 4] + idle(100)
    write(out, "box", "active_time_jitter", b)
    # Engage, then bad frames: raw garbage, stale and jumped counters, a NaN signal.
    garbage = [NODES | (7 << 5), 30,
               1 | (3 << 2) | 0x20 | 0x80] + [0] * 64 + [
               1 | (2 << 2), 48] + [0xAA] * 48 + [
               2, 0, 2 | 4, 7,
               3, 8] + list(struct.pack("<I", 0x80000000)) + [
               0, 0x11, 1 | (4 << 2), 8] + [1] * 8 + [1 | (7 << 2) | 0x20, ]
    write(out, "box", "active_bad_frames", idle(30) + op(1, 1) + idle(700) + garbage + idle(30))
    # Engage, then a bus goes error-passive with failed sends, later bus-off on
    # the slave bus, and loop overruns (harness events, not frames).
    health = lambda b: [NODES | (1 << 5), 0, 1 | (7 << 2) | 0x80, b]
    b = (idle(30) + op(1, 2) + idle(700) + health(0x04 | 0x30) + idle(20) + health(0x01 | 0x02) + idle(20) +
         [0x03, 9] + health(0x00) + health(0x01) + op(3, 0, 0x03) + idle(10) + health(0xF0) + idle(30))
    write(out, "box", "active_bus_error_overruns", b)
    rng = random.Random(66)
    write(out, "box", "random", [rng.randrange(256) for _ in range(400)])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--image", help="a compiled default parameter image (.cbp)")
    ap.add_argument("--out", default=os.path.join(HERE, "corpus"))
    a = ap.parse_args()
    frame_seeds(a.out)
    box_seeds(a.out)
    if a.image:
        with open(a.image, "rb") as f:
            image_seeds(a.out, f.read())
    else:
        print("make_seeds: no --image: param_image seeds left as they are", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
