"""Tests of cutbox-keys (host_tools/tools/cutbox_keys.cc), the link key store
tool (docs/authentication.md): generate, show, rotate, install, test-store,
fingerprint.

What they hold the tool to: files are created mode 0600 whatever the umask and
never half-written (no temp file left behind), two generates give different
keys, nothing the tool prints contains a key (fingerprints only, checked
against an independent AES-CMAC from python3-cryptography), rotate changes
one link under key ID + 1 and nothing else, install refuses a source others
can read and the public TEST keys, bad flags exit 2 with the usage, and a
corrupt store is refused naming its line.

Run with /usr/bin/python3 -m unittest -v cutbox_keys_test (from tests/tools).
The binary is $CUTBOX_BIN_DIR/cutbox-keys (default: build/bin of this repository).
"""

import os
import pathlib
import re
import stat
import subprocess
import tempfile
import unittest

REPO = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
KEYS = str(BIN_DIR / "cutbox-keys")
TEST_KEYS = REPO / "config" / "test.keys"
LINKS = ("master", "slave", "console")
# drivers/key_store.cc: the TEST keys are these ASCII strings (public by design).
TEST_KEY_BYTES = {"master": b"TEST-KEY-master!", "slave": b"TEST-KEY-slave!!", "console": b"TEST-KEY-console"}


def run(args, umask=None, timeout=60):
    p = subprocess.run([KEYS, *args], capture_output=True, text=True, timeout=timeout,
                       preexec_fn=(lambda: os.umask(umask)) if umask is not None else None)
    return p.returncode, p.stdout, p.stderr


def parse_store(path):
    """{link: (key_id, key_hex)} of a store file, read as the format says."""
    out = {}
    lines = [ln.strip() for ln in pathlib.Path(path).read_text().splitlines()]
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    assert body[0] == "cutbox-keys v1", body
    for ln in body[1:]:
        link, kid, key = ln.split()
        out[link] = (int(kid), key)
    return out


def fingerprint(key: bytes) -> str:
    """auth::fingerprint, independently: the first 8 bytes of AES-128-CMAC(K, label)."""
    from cryptography.hazmat.primitives.ciphers import algorithms
    from cryptography.hazmat.primitives.cmac import CMAC
    c = CMAC(algorithms.AES(key))
    c.update(b"cutbox key fingerprint v1")
    return c.finalize()[:8].hex()


def have_cryptography():
    try:
        import cryptography.hazmat.primitives.cmac  # noqa: F401
        return True
    except ImportError:
        return False


def printed_fingerprints(out):
    """{link: (key_id, fingerprint)} from the tool's link lines."""
    return {m[1]: (int(m[2]), m[3]) for m in re.finditer(r"^\s+(\w+)\s+key ID\s+(\d+)\s+fingerprint ([0-9a-f]{16})$",
                                                          out, re.M)}


class Base(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = pathlib.Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def generate(self, name="a.keys", extra=()):
        path = self.dir / name
        rc, out, err = run(["generate", "--out", str(path), *extra])
        self.assertEqual(rc, 0, err)
        return path, out, err

    def assert_no_key_in(self, text, store):
        for link, (_, key) in store.items():
            self.assertNotIn(key, text.lower(), f"the {link} key printed")
            self.assertNotIn(key[:16], text.lower(), f"half of the {link} key printed")

    def assert_no_temp_files(self):
        left = [p.name for p in self.dir.rglob("*") if ".tmp-" in p.name]
        self.assertEqual(left, [], "temp files left behind")


class Usage(unittest.TestCase):
    def assert_usage(self, args, needle):
        rc, out, err = run(args)
        self.assertEqual(rc, 2, (args, err))
        self.assertIn("usage: cutbox-keys", err)
        self.assertIn(needle, err)
        self.assertEqual(out, "")

    def test_help_to_stdout_exit_0(self):
        for args in (["--help"], ["-h"]):
            rc, out, err = run(args)
            self.assertEqual(rc, 0, err)
            self.assertTrue(out.startswith("usage: cutbox-keys generate --out PATH"), out)
            self.assertIn("one link's fingerprint (16 hex digits), for scripts", out)
            self.assertEqual(err, "")
        rc, out, err = run(["show", "--help"])  # a command's help: its own usage first
        self.assertEqual((rc, err), (0, ""))
        self.assertTrue(out.startswith("usage: cutbox-keys show PATH\n"), out)

    def test_version(self):
        rc, out, err = run(["--version"])
        self.assertEqual((rc, err), (0, ""))
        self.assertRegex(out, r"^cutbox-keys \S+ \(parameter schema 0x[0-9A-F]{8} v\d+\)\n$")

    def test_bad_flags_exit_2_with_usage(self):
        self.assert_usage([], "missing command")
        self.assert_usage(["bogus"], "unknown command 'bogus'")
        self.assert_usage(["generate"], "--out is required")
        self.assert_usage(["generate", "--out"], "--out")
        self.assert_usage(["generate", "--out="], "--out")
        self.assert_usage(["generate", "--out", ""], "--out: needs a value")
        self.assert_usage(["generate", "--out", "x", "--out", ""], "--out: needs a value")  # the last one counts
        self.assert_usage(["generate", "--out", "x", "--links", "master,boss"], "unknown link 'boss'")
        self.assert_usage(["generate", "--out=x", "--links=master,boss"], "unknown link 'boss'")
        self.assert_usage(["generate", "--out", "x", "--links", "master,master"], "master given twice")
        self.assert_usage(["generate", "--out", "x", "--links", "master,"], "unknown link ''")
        self.assert_usage(["generate", "--out", "x", "--link", "master"], "--link")
        self.assert_usage(["generate", "--out", "x", "--bogus"], "--bogus")
        self.assert_usage(["generate", "--out", "x", "--force=yes"], "--force")
        self.assert_usage(["show"], "PATH is required")
        self.assert_usage(["show", "a", "b"], "not expected: b")
        self.assert_usage(["show", "a", "--force"], "--force")
        self.assert_usage(["rotate", "a"], "--link is required")
        self.assert_usage(["rotate", "a", "--link", "boss"], "unknown link 'boss'")
        self.assert_usage(["rotate", "a", "--link=boss"], "unknown link 'boss'")
        self.assert_usage(["fingerprint", "a"], "--link is required")
        self.assert_usage(["install"], "SRC is required")
        self.assert_usage(["install", "a", "--out", "b"], "--out")
        self.assert_usage(["test-store"], "--out is required")
        self.assert_usage(["test-store", "--out", "x", "--links", "master"], "--links")

    def test_bad_flags_write_nothing(self):
        with tempfile.TemporaryDirectory() as d:
            rc, _, _ = run(["generate", "--out", str(pathlib.Path(d) / "a.keys"), "--links", "boss"])
            self.assertEqual(rc, 2)
            self.assertEqual(os.listdir(d), [])


class Generate(Base):
    def test_mode_0600_whatever_the_umask(self):
        for umask in (0o000, 0o022, 0o777):
            path = self.dir / f"u{umask:o}.keys"
            rc, _, err = run(["generate", "--out", str(path)], umask=umask)
            self.assertEqual(rc, 0, err)
            self.assertEqual(stat.S_IMODE(path.stat().st_mode), 0o600, f"umask {umask:o}")
        self.assert_no_temp_files()

    def test_every_link_key_id_1_128_bits(self):
        path, out, _ = self.generate()
        s = parse_store(path)
        self.assertEqual(sorted(s), sorted(LINKS))
        for link, (kid, key) in s.items():
            self.assertEqual(kid, 1)
            self.assertRegex(key, r"^[0-9a-f]{32}$")
        self.assertEqual(len({key for _, key in s.values()}), 3, "one key per link, all different")

    def test_two_generates_differ(self):
        a, out_a, _ = self.generate("a.keys")
        b, out_b, _ = self.generate("b.keys")
        sa, sb = parse_store(a), parse_store(b)
        for link in LINKS:
            self.assertNotEqual(sa[link][1], sb[link][1], link)
        fa, fb = printed_fingerprints(out_a), printed_fingerprints(out_b)
        self.assertEqual(sorted(fa), sorted(LINKS))
        for link in LINKS:
            self.assertNotEqual(fa[link][1], fb[link][1], link)

    def test_prints_key_ids_and_fingerprints_never_a_key(self):
        path, out, err = self.generate()
        s = parse_store(path)
        self.assert_no_key_in(out + err, s)
        fps = printed_fingerprints(out)
        self.assertEqual({link: kid for link, (kid, _) in fps.items()}, {link: 1 for link in LINKS})
        if have_cryptography():
            for link in LINKS:
                self.assertEqual(fps[link][1], fingerprint(bytes.fromhex(s[link][1])), link)

    def test_links_subset(self):
        path, out, _ = self.generate(extra=["--links=master,slave"])
        self.assertEqual(sorted(parse_store(path)), ["master", "slave"])
        self.assertRegex(out, r"console\s+\(no key\)")

    def test_an_existing_file_is_kept_unless_force(self):
        path, _, _ = self.generate()
        before = path.read_bytes()
        rc, out, err = run(["generate", "--out", str(path)])
        self.assertEqual(rc, 1)
        self.assertIn("exists: not replaced (--force replaces it)", err)
        self.assertEqual(path.read_bytes(), before)
        rc, _, err = run(["generate", "--out", str(path), "--force"])
        self.assertEqual(rc, 0, err)
        self.assertNotEqual(path.read_bytes(), before)
        self.assertEqual(stat.S_IMODE(path.stat().st_mode), 0o600)
        self.assert_no_temp_files()

    def test_a_directory_that_does_not_exist_is_an_error(self):
        rc, _, err = run(["generate", "--out", str(self.dir / "none" / "a.keys")])
        self.assertEqual(rc, 1)
        self.assertIn("cannot create a temp file in", err)


class Show(Base):
    def test_links_ids_fingerprints_no_key_bytes(self):
        path, gen_out, _ = self.generate()
        rc, out, err = run(["show", str(path)])
        self.assertEqual(rc, 0, err)
        self.assertIn("mode 0600", out)
        self.assertEqual(printed_fingerprints(out), printed_fingerprints(gen_out))
        self.assert_no_key_in(out + err, parse_store(path))
        self.assertNotIn("TEST", out + err)

    def test_warns_about_the_test_keys(self):
        rc, out, err = run(["show", str(TEST_KEYS)])
        self.assertEqual(rc, 0, err)
        self.assertIn("warning:", err)
        self.assertIn("holds the public TEST keys (master, slave, console)", err)
        if have_cryptography():
            fps = printed_fingerprints(out)
            for link in LINKS:
                self.assertEqual(fps[link], (1, fingerprint(TEST_KEY_BYTES[link])), link)

    def test_a_store_others_can_read_is_refused_naming_the_mode(self):
        path, _, _ = self.generate()
        path.chmod(0o640)
        rc, out, err = run(["show", str(path)])
        self.assertEqual(rc, 1)
        self.assertIn("mode 0640 lets others read the link keys", err)
        self.assertEqual(out, "")

    def test_a_corrupt_store_is_refused_naming_the_line(self):
        path, _, _ = self.generate()
        lines = path.read_text().splitlines()
        cases = {
            "slave 1 " + "g" * 32: "the key of slave has a character that is not hex",
            "slave 0 " + "0" * 32: "key id '0' of slave is not in 1..255",
            "slave 256 " + "0" * 32: "key id '256' of slave is not in 1..255",
            "slave 1 abcd": "the key of slave must be 32 hex digits (128 bits), not 4 characters",
            "boss 1 " + "0" * 32: "unknown link 'boss'",
            "master 2 " + "0" * 32: "a second key for master",
        }
        for bad, needle in cases.items():
            with self.subTest(bad=bad):
                # line 4: after the comment, the header and the master line
                path.write_text("\n".join(lines[:3] + [bad] + lines[4:]) + "\n")
                path.chmod(0o600)
                for cmd in (["show", str(path)], ["fingerprint", str(path), "--link", "master"],
                            ["rotate", str(path), "--link", "master"]):
                    rc, out, err = run(cmd)
                    self.assertEqual(rc, 1, (cmd, err))
                    self.assertIn(f"{path}: line 4: {needle}", err)
                    self.assertEqual(out, "")
                    self.assertNotIn(lines[2].split()[2], err, "a key in the message")
        path.write_text("cutbox keys v0\n")
        rc, _, err = run(["show", str(path)])
        self.assertEqual(rc, 1)
        self.assertIn("line 1: expected the header 'cutbox-keys v1'", err)

    def test_a_missing_file_is_named(self):
        rc, _, err = run(["show", str(self.dir / "none.keys")])
        self.assertEqual(rc, 1)
        self.assertIn("none.keys: No such file or directory", err)


class Fingerprint(Base):
    def test_one_link_for_scripts(self):
        path, gen_out, _ = self.generate(extra=["--links", "master,slave"])
        rc, out, err = run(["fingerprint", str(path), "--link=slave"])
        self.assertEqual(rc, 0, err)
        self.assertEqual(out, printed_fingerprints(gen_out)["slave"][1] + "\n")
        rc, out, err = run(["fingerprint", str(path), "--link", "console"])
        self.assertEqual(rc, 1)
        self.assertIn("holds no key for the console link", err)
        self.assertEqual(out, "")


class Rotate(Base):
    def test_bumps_the_id_and_changes_only_that_link(self):
        path, _, _ = self.generate()
        before, before_text = parse_store(path), path.read_text()
        old_fp = run(["fingerprint", str(path), "--link", "slave"])[1].strip()
        rc, out, err = run(["rotate", str(path), "--link", "slave"])
        self.assertEqual(rc, 0, err)
        after = parse_store(path)
        self.assertEqual(after["slave"][0], 2)
        self.assertNotEqual(after["slave"][1], before["slave"][1])
        self.assertEqual(after["master"], before["master"])
        self.assertEqual(after["console"], before["console"])
        new_fp = run(["fingerprint", str(path), "--link", "slave"])[1].strip()
        self.assertNotEqual(new_fp, old_fp)
        self.assertIn(f"slave key ID 1 -> 2, fingerprint {old_fp} -> {new_fp}", out)
        self.assert_no_key_in(out + err, before)
        self.assert_no_key_in(out + err, after)
        self.assertEqual(stat.S_IMODE(path.stat().st_mode), 0o600)
        self.assertNotEqual(path.read_text(), before_text)
        rc, _, err = run(["rotate", str(path), "--link", "slave"])
        self.assertEqual(rc, 0, err)
        self.assertEqual(parse_store(path)["slave"][0], 3)
        self.assert_no_temp_files()

    def test_keeps_a_read_only_mode(self):
        path, _, _ = self.generate()
        path.chmod(0o400)
        rc, _, err = run(["rotate", str(path), "--link", "master"])
        self.assertEqual(rc, 0, err)
        self.assertEqual(stat.S_IMODE(path.stat().st_mode), 0o400)
        self.assertEqual(parse_store(path)["master"][0], 2)

    def test_key_id_255_is_refused(self):
        path, _, _ = self.generate()
        key = parse_store(path)["console"][1]
        path.write_text(path.read_text().replace(f"console 1 {key}", f"console 255 {key}"))
        before = path.read_bytes()
        rc, out, err = run(["rotate", str(path), "--link", "console"])
        self.assertEqual(rc, 1)
        self.assertIn("has key ID 255, the last one: it cannot be rotated", err)
        self.assertEqual(path.read_bytes(), before)
        self.assertEqual(out, "")

    def test_a_link_without_a_key_and_the_test_keys_are_refused(self):
        path, _, _ = self.generate(extra=["--links", "master"])
        rc, _, err = run(["rotate", str(path), "--link", "slave"])
        self.assertEqual(rc, 1)
        self.assertIn("holds no key for the slave link: nothing to rotate", err)
        test = self.dir / "t.keys"
        self.assertEqual(run(["test-store", "--out", str(test)])[0], 0)
        before = test.read_bytes()
        rc, _, err = run(["rotate", str(test), "--link", "master"])
        self.assertEqual(rc, 1)
        self.assertIn("holds the public TEST keys", err)
        self.assertEqual(test.read_bytes(), before)

    def test_a_store_others_can_read_is_not_rotated(self):
        path, _, _ = self.generate()
        path.chmod(0o604)
        before = path.read_bytes()
        rc, _, err = run(["rotate", str(path), "--link", "master"])
        self.assertEqual(rc, 1)
        self.assertIn("mode 0604 lets others read the link keys", err)
        self.assertEqual(path.read_bytes(), before)


class Install(Base):
    def test_copies_to_a_0700_directory_as_0600(self):
        path, _, _ = self.generate()
        dest = self.dir / "etc" / "cutbox" / "cutbox.keys"
        rc, out, err = run(["install", str(path), "--dest", str(dest)], umask=0o000)
        self.assertEqual(rc, 0, err)
        self.assertEqual(parse_store(dest), parse_store(path))
        self.assertEqual(stat.S_IMODE(dest.stat().st_mode), 0o600)
        for d in (dest.parent, dest.parent.parent):
            self.assertEqual(stat.S_IMODE(d.stat().st_mode), 0o700, d)
        if os.geteuid() == 0:
            self.assertEqual((dest.stat().st_uid, dest.stat().st_gid), (0, 0))
            self.assertIn("owner root", out)
        self.assertIn(f"LoadCredential=cutbox.keys:{dest.resolve()}", out)
        self.assert_no_key_in(out + err, parse_store(path))
        # A second install replaces the first (a rotated store).
        self.assertEqual(run(["rotate", str(path), "--link", "master"])[0], 0)
        rc, _, err = run(["install", str(path), "--dest", str(dest)])
        self.assertEqual(rc, 0, err)
        self.assertEqual(parse_store(dest)["master"][0], 2)
        self.assert_no_temp_files()

    def test_refuses_a_source_others_can_read(self):
        path, _, _ = self.generate()
        dest = self.dir / "etc" / "cutbox.keys"
        for mode in (0o644, 0o640, 0o604):
            path.chmod(mode)
            rc, out, err = run(["install", str(path), "--dest", str(dest)])
            self.assertEqual(rc, 1, oct(mode))
            self.assertIn(f"mode {mode:04o} lets others read the link keys", err)
            self.assertFalse(dest.exists())
            self.assertFalse(dest.parent.exists(), "nothing created")

    def test_refuses_the_test_keys_unless_allowed(self):
        dest = self.dir / "etc" / "cutbox.keys"
        rc, _, err = run(["install", str(TEST_KEYS), "--dest", str(dest)])
        self.assertEqual(rc, 1)
        self.assertIn("holds the public TEST keys (master, slave, console)", err)
        self.assertIn("--allow-test-keys", err)
        self.assertFalse(dest.exists())
        rc, _, err = run(["install", str(TEST_KEYS), "--dest", str(dest), "--allow-test-keys"])
        self.assertEqual(rc, 0, err)
        self.assertIn("installed the public TEST keys", err)
        self.assertEqual(parse_store(dest), parse_store(TEST_KEYS))
        self.assertEqual(stat.S_IMODE(dest.stat().st_mode), 0o600)

    def test_refuses_a_corrupt_source(self):
        src = self.dir / "bad.keys"
        src.write_text("cutbox-keys v1\nmaster 1 00\n")
        src.chmod(0o600)
        rc, _, err = run(["install", str(src), "--dest", str(self.dir / "d" / "cutbox.keys")])
        self.assertEqual(rc, 1)
        self.assertIn("line 2: the key of master must be 32 hex digits", err)


class TestStore(Base):
    def test_the_committed_file_is_the_tools_test_store(self):
        out = self.dir / "t.keys"
        rc, stdout, err = run(["test-store", "--out", str(out)])
        self.assertEqual(rc, 0, err)
        self.assertEqual(out.read_text(), TEST_KEYS.read_text(), "config/test.keys: cutbox-keys test-store")
        self.assertEqual(stat.S_IMODE(out.stat().st_mode), 0o600)
        text = out.read_text()
        self.assertIn("TEST keys", text)
        self.assertIn("NOT SECRET", text)
        self.assertIn("public TEST keys", stdout)
        s = parse_store(out)
        self.assertEqual(s, {link: (1, TEST_KEY_BYTES[link].hex()) for link in LINKS})
        rc, _, err = run(["test-store", "--out", str(out)])
        self.assertEqual(rc, 1)
        self.assertIn("exists", err)

    def test_only_the_test_store_is_exempt_from_the_mode_check(self):
        # config/test.keys is 0644 in a checkout: accepted, its keys are public.
        t = self.dir / "t.keys"
        self.assertEqual(run(["test-store", "--out", str(t)])[0], 0)
        t.chmod(0o644)
        self.assertEqual(run(["show", str(t)])[0], 0)
        # One secret key among the TEST keys: the mode check applies again.
        lines = t.read_text().splitlines()
        key = parse_store(self.generate()[0])["console"][1]
        mixed = self.dir / "m.keys"
        mixed.write_text("\n".join(ln if not ln.startswith("console ") else f"console 1 {key}" for ln in lines) + "\n")
        mixed.chmod(0o644)
        rc, _, err = run(["show", str(mixed)])
        self.assertEqual(rc, 1)
        self.assertIn("mode 0644 lets others read the link keys", err)
        self.assertNotIn(key, err)


if __name__ == "__main__":
    unittest.main()
