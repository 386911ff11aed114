"""The Python mirror of frame authentication (tests/vcan/v2frames.py, with
python3-cryptography's AES-CMAC) against the C++ one (firmware/src/auth.cc
through drivers/mac_nettle, driven by a keyed Box: tests/tools/seal_vectors.cc),
without CAN: every MAC and CRC the C++ side wrote is recomputed in Python from
the key spec alone (long-term key, node session key with the Nonce, console
session key), on the TEST keys and on a store of other keys, across the 2^32
wrap of the box's cycle. The vcan tests seal and verify with this mirror, so a
mistake in it would make them test nothing.

Run with /usr/bin/python3 -m unittest -v v2frames_mac_test (from tests/tools).
The binaries are in $CUTBOX_BIN_DIR (default build/bin of this repository).
"""

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import unittest

REPO = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
sys.path.insert(0, str(REPO / "tests" / "vcan"))

import v2frames as v2  # noqa: E402

CODEC = v2.Codec()
OTHER = {"master": bytes.fromhex("00112233445566778899aabbccddeeff"),
         "slave": bytes.fromhex("0f0e0d0c0b0a09080706050403020100"),
         "console": bytes.fromhex("a0a1a2a3a4a5a6a7a8a9aaabacadaeaf")}


def vectors(*args):
    r = subprocess.run([str(BIN_DIR / "seal_vectors"), *args], capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        raise AssertionError(r.stderr)
    return [json.loads(line) for line in r.stdout.splitlines()]


def key_of(v, long_keys):
    if v["key"] == "long":
        return long_keys[v["link"]]
    if v["key"] == "node":
        return v2.node_key(v["link"], v["session"], v["nonce"], long_keys[v["link"]])
    return v2.console_key(v["session"], long_keys["console"])


class Primitives(unittest.TestCase):
    def test_rfc4493_vectors(self):
        k = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
        self.assertEqual(v2.cmac(k, b"").hex(), "bb1d6929e95937287fa37d129b756746")
        self.assertEqual(v2.cmac(k, bytes.fromhex("6bc1bee22e409f96e93d7e117393172a")).hex(),
                         "070a16b46b4d4144f79bdd9dd04a287c")
        m40 = bytes.fromhex("6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e5130c81c46a35ce411")
        self.assertEqual(v2.cmac(k, m40).hex(), "dfa66747de9ae63030ca32611497c827")

    def test_the_test_keys_are_the_named_ascii_ones(self):
        self.assertEqual(v2.TEST_KEYS, {"master": b"TEST-KEY-master!", "slave": b"TEST-KEY-slave!!",
                                        "console": b"TEST-KEY-console"})
        self.assertTrue(all(len(k) == 16 for k in v2.TEST_KEYS.values()))
        # config/test.keys (cutbox-keys test-store) holds the same bytes.
        lines = [ln.split() for ln in (REPO / "config" / "test.keys").read_text().splitlines()
                 if ln.strip() and not ln.startswith("#")]
        store = {p[0]: (int(p[1]), bytes.fromhex(p[2])) for p in lines[1:]}
        self.assertEqual(store, {n: (1, k) for n, k in v2.TEST_KEYS.items()})


class AgainstCpp(unittest.TestCase):
    def check(self, vs, long_keys):
        names = {v["name"] for v in vs}
        for n in ("KEY_HELLO_MASTER", "KEY_HELLO_SLAVE", "KEY_SESSION", "MASTER_CMD", "SLAVE_CMD", "MASTER_STATE",
                  "SLAVE_STATE", "BOX_STATUS", "OPERATOR_CMD"):
            self.assertIn(n, names)
        for i, v in enumerate(vs):
            with self.subTest(i=i, name=v["name"]):
                data = bytes.fromhex(v["data"])
                key = key_of(v, long_keys)
                self.assertTrue(CODEC.crc_ok(v["name"], data))
                self.assertTrue(CODEC.mac_ok(v["name"], data, key, v["freshness"]))
                # seal() rebuilds the very frame (MAC, then the CRC over it) from its MAC-less bytes.
                m = CODEC.layout(v["name"])
                blank = data[:m.length - 8] + bytes(8)
                self.assertEqual(CODEC.seal(v["name"], blank, key, v["freshness"]), data)
                # Anything else changes the MAC: a payload bit, the freshness, the key.
                flipped = bytearray(data)
                flipped[3] ^= 0x01
                self.assertFalse(CODEC.mac_ok(v["name"], bytes(flipped), key, v["freshness"]))
                self.assertFalse(CODEC.mac_ok(v["name"], data, key, v["freshness"] + 1))
                self.assertFalse(CODEC.mac_ok(v["name"], data, bytes(16), v["freshness"]))
        return vs

    def test_test_keys_across_the_wrap(self):
        vs = self.check(vectors(), v2.TEST_KEYS)
        cmds = [v["freshness"] for v in vs if v["name"] == "MASTER_CMD"]
        self.assertLess(min(cmds), 2**32)
        self.assertGreater(max(cmds), 2**32)  # the 64-bit freshness, high word 1
        st = [v for v in vs if v["name"] == "BOX_STATUS"]
        self.assertTrue(any(CODEC.decode("BOX_STATUS", bytes.fromhex(v["data"]))["Page"] == 1 for v in st))

    def test_another_store(self):
        with tempfile.TemporaryDirectory() as d:
            p = pathlib.Path(d, "other.keys")
            p.write_text("cutbox-keys v1\n" + "".join(f"{n} {i} {OTHER[n].hex()}\n"
                                                      for i, n in ((3, "master"), (4, "slave"), (5, "console"))))
            p.chmod(0o600)
            vs = vectors("--keys", str(p), "--cycle-origin", "7")
        self.check(vs, OTHER)
        hello = CODEC.decode("KEY_HELLO_MASTER", bytes.fromhex(vs[0]["data"]))
        self.assertEqual(int(hello["KeyId"]), 3)
        # Under the TEST keys not one of them verifies.
        self.assertFalse(any(CODEC.mac_ok(v["name"], bytes.fromhex(v["data"]), key_of(v, v2.TEST_KEYS),
                                          v["freshness"]) for v in vs))

    def test_node_end_and_status_watch_on_cpp_frames(self):
        vs = vectors("--cycle-origin", "100")
        # NodeEnd: the KEY_HELLO it makes is the C++ node's (same Nonce, counter 0), and it adopts the box's
        # KEY_SESSION, after which its sealed state is the C++ node's.
        hello = next(v for v in vs if v["name"] == "KEY_HELLO_MASTER")
        node = v2.NodeEnd(CODEC, "master", hello["nonce"])
        self.assertEqual(node.hello(0).hex(), hello["data"])
        ks = [bytes.fromhex(v["data"]) for v in vs if v["name"] == "KEY_SESSION"]
        self.assertEqual([node.adopt(k) for k in ks].count(True), 1)  # its own link's only
        self.assertEqual(node.session, hello["session"])
        st = next(v for v in vs if v["name"] == "MASTER_STATE")
        data = bytes.fromhex(st["data"])
        self.assertEqual(node.seal_state(data[:-8] + bytes(8), st["freshness"]), data)
        other = v2.NodeEnd(CODEC, "master", hello["nonce"] + 1)
        self.assertEqual([other.adopt(k) for k in ks].count(True), 0)  # another Nonce: a replayed KEY_SESSION

        # StatusWatch verifies the box's BOX_STATUS (its daemon-like cycle high word 0).
        class Bus:
            def __init__(self, frames):
                self.frames = list(frames)

            def recv(self, timeout=0.0):
                if not self.frames:
                    return None
                data = self.frames.pop(0)

                class M:
                    arbitration_id = CODEC.can_id("BOX_STATUS")
                    is_extended_id = False
                    is_fd = True

                m = M()
                m.data = data
                return m

        frames = [bytes.fromhex(v["data"]) for v in vs if v["name"] == "BOX_STATUS"]
        spoiled = bytearray(frames[-1])
        spoiled[-1] ^= 0x80
        w = v2.StatusWatch(Bus(frames + [CODEC.recrc("BOX_STATUS", bytes(spoiled))]), CODEC)
        got = []
        while True:
            x = w.read(timeout=0.0)
            if x is None:
                break
            got.append(x)
        self.assertEqual(w.mac_failed, 1, w.mac_summary())
        self.assertEqual(w.mac_verified + w.mac_unverified, len(frames))
        self.assertGreater(w.mac_verified, 0)
        self.assertEqual(w.session, hello["session"])


if __name__ == "__main__":
    unittest.main()
