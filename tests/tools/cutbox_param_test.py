"""Tests of the parameter image tool cutbox-param (host_tools/tools/cutbox_param.cc).

Run with /usr/bin/python3 -m unittest -v cutbox_param_test (from tests/tools).
The binaries are in $CUTBOX_BIN_DIR (default build/bin of this repository); the
schema is $CUTBOX_SOURCE_DIR/config/params.toml; the images the build produced
are in $CUTBOX_IMAGE_DIR (default: BIN_DIR/../config).

Images are also built here from the layout in docs/param_image.md with struct and
zlib.crc32 (CRC-32/ISO-HDLC), independently of the C++ encoder, so these tests
check the documented format, not only that the tool agrees with itself.
"""

import math
import os
import pathlib
import re
import struct
import subprocess
import tempfile
import tomllib
import unittest
import zlib

REPO = pathlib.Path(__file__).resolve().parents[2]
SOURCE_DIR = pathlib.Path(os.environ.get("CUTBOX_SOURCE_DIR", str(REPO)))
BIN_DIR = pathlib.Path(os.environ.get("CUTBOX_BIN_DIR", str(REPO / "build" / "bin")))
IMAGE_DIR = pathlib.Path(os.environ.get("CUTBOX_IMAGE_DIR", str(BIN_DIR.parent / "config")))
TOOL = str(BIN_DIR / "cutbox-param")
DEMO = str(BIN_DIR / "cutbox-demo")
SCHEMA_PATH = SOURCE_DIR / "config" / "params.toml"

HEADER = struct.Struct("<IHHIIIII")  # magic, version, header size, schema hash, schema version, payload, seq, crc
MAGIC = 0x50584243
STORE_SIZE = 8192
SLOT_SIZE = 4096


def load_schema():
    with open(SCHEMA_PATH, "rb") as fh:
        doc = tomllib.load(fh)
    fields = []
    for section, body in doc.items():
        if section in ("schema_version", "rule", "profile_fields", "profiles"):
            continue
        for key, entry in body.items():
            fields.append(dict(key=f"{section}.{key}", section=section, name=key, **entry))
    return doc["schema_version"], fields, doc.get("rule", [])


SCHEMA_VERSION, FIELDS, RULES = load_schema()
WIDTH = {"f64": 8, "u32": 4, "bool": 1}
with open(SCHEMA_PATH, "rb") as _fh:
    PROFILE_FIELDS = tomllib.load(_fh).get("profile_fields", [])
# Constraint profiles after the fields: slots 1..3, a 16-byte name and an f64 per profile field.
PROFILE_BYTES = 3 * (16 + 8 * len(PROFILE_FIELDS))
FIELDS_BYTES = sum(WIDTH[f["type"]] for f in FIELDS)
PAYLOAD = FIELDS_BYTES + PROFILE_BYTES


def run(*args, timeout=120):
    p = subprocess.run([TOOL, *map(str, args)], capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def header_of(data):
    return HEADER.unpack_from(data, 0)


def crc_of(data):
    """CRC-32/ISO-HDLC over bytes [0, 24) and the payload, as documented."""
    return zlib.crc32(data[:24] + data[28:]) & 0xFFFFFFFF


def with_crc(data):
    data = bytearray(data)
    struct.pack_into("<I", data, 24, crc_of(data))
    return bytes(data)


def fmt(v):
    """A value as TOML text."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def source_text(values):
    """A sparse values source: {"section.key": value} -> TOML text (one line per value)."""
    by_section = {}
    for key, v in values.items():
        section, name = key.split(".", 1)
        by_section.setdefault(section, []).append((name, v))
    lines = []
    for section, items in by_section.items():
        lines.append(f"[{section}]")
        lines.extend(f"{name} = {fmt(v)}" for name, v in items)
        lines.append("")
    return "\n".join(lines)


def changed_value(f):
    """A value of field f other than its default, inside its range, near the
    default (so the cross-field rules, which hold for the defaults, keep holding)."""
    lo, hi, d = f["min"], f["max"], f["default"]
    if f["type"] == "bool":
        return not d
    if f["type"] == "u32":
        return d + 1 if d + 1 <= hi else d - 1
    up = d * 1.0123456789 if d != 0 else (hi - lo) * 1e-3 + 1.23456789e-7
    if d < 0:
        up = d * 0.9876543211  # toward zero: keeps min < max boxes from closing
    v = up if lo <= up <= hi else d - (d - lo) * 0.0123456789
    assert lo <= v <= hi and v != d, f["key"]
    return v


def parse_show(test, text):
    """show's value lines -> {key: (marked, value text, rest)}."""
    values = {}
    for line in text.splitlines():
        m = re.match(r"^([* ]) (\S+) = (\S+)(.*)$", line)
        if m:
            values[m.group(2)] = (m.group(1) == "*", m.group(3), m.group(4))
    test.assertEqual(len(values), len(FIELDS), "show prints every field once:\n" + text)
    return values


class ToolCase(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory(prefix="cutbox_param_test.")
        self.tmp = pathlib.Path(self._tmp.name)

    def tearDown(self):
        self._tmp.cleanup()

    def write(self, name, text):
        p = self.tmp / name
        p.write_text(text)
        return p

    def compile_ok(self, src, name="out.cbp"):
        out = self.tmp / name
        rc, stdout, err = run("compile", src, "-o", out)
        self.assertEqual(rc, 0, err)
        self.assertTrue(out.exists())
        return out

    def compile_fails(self, text):
        src = self.write("bad.toml", text)
        out = self.tmp / "bad.cbp"
        rc, _, err = run("compile", src, "-o", out)
        self.assertEqual(rc, 1, err)
        self.assertFalse(out.exists(), "no image is written on error")
        self.assertIn("no image written", err)
        return err, str(src)


class CompileShowRoundTrip(ToolCase):
    def test_every_field_round_trips(self):
        values = {f["key"]: changed_value(f) for f in FIELDS}
        src = self.write("all.toml", source_text(values))
        image = self.compile_ok(src)
        data = image.read_bytes()
        self.assertEqual(len(data), 28 + PAYLOAD)
        rc, out, err = run("show", image)
        self.assertEqual(rc, 0, err)
        shown = parse_show(self, out)
        for f in FIELDS:
            key = f["key"]
            marked, text, rest = shown[key]
            self.assertTrue(marked, f"{key} differs from its default and must be marked")
            want = values[key]
            if f["type"] == "bool":
                self.assertEqual(text, fmt(want), key)
            elif "names" in f:
                self.assertEqual(text, f["names"][want], f"{key}: a named value is shown by its name")
            elif f["type"] == "u32":
                self.assertEqual(int(text), want, key)
            else:
                self.assertEqual(float(text), want, f"{key}: shown {text}, compiled {want!r}")
            if f["unit"] != "1":
                self.assertTrue(rest.startswith(" " + f["unit"]), f"{key}: unit missing in {rest!r}")
            self.assertIn("(default ", rest, key)
        # The source and its image have the same values; against the defaults all differ.
        rc, out, err = run("diff", src, image)
        self.assertEqual((rc, out), (0, ""), err)
        rc, out, err = run("diff", self.write("defaults.toml", ""), image)
        self.assertEqual(rc, 1, err)
        self.assertEqual(len(out.splitlines()), len(FIELDS))
        # params.toml names two profiles as well: each name and value differs from an empty slot.
        rc, out, err = run("diff", SCHEMA_PATH, image)
        self.assertEqual(len(out.splitlines()), len(FIELDS) + 2 * (1 + len(PROFILE_FIELDS)), out)

    def test_payload_follows_the_documented_layout(self):
        values = {f["key"]: changed_value(f) for f in FIELDS}
        data = self.compile_ok(self.write("all.toml", source_text(values))).read_bytes()
        magic, version, hsize, shash, sver, plen, seq, crc = header_of(data)
        self.assertEqual(data[:4], b"CBXP")
        self.assertEqual((magic, version, hsize, sver, plen, seq), (MAGIC, 1, 28, SCHEMA_VERSION, PAYLOAD, 0))
        self.assertEqual(crc, crc_of(data), "CRC-32/ISO-HDLC over header[0:24] + payload")
        off = 28
        for f in FIELDS:
            want = values[f["key"]]
            if f["type"] == "f64":
                self.assertEqual(struct.unpack_from("<d", data, off)[0], want, f["key"])
            elif f["type"] == "u32":
                self.assertEqual(struct.unpack_from("<I", data, off)[0], want, f["key"])
            else:
                self.assertEqual(data[off], 1 if want else 0, f["key"])
            off += WIDTH[f["type"]]
        # A source without `profiles`: the three slots empty (all zero).
        self.assertEqual(data[off:], bytes(PROFILE_BYTES))
        off += PROFILE_BYTES
        self.assertEqual(off, len(data))

    def test_image_built_from_the_doc_verifies(self):
        # An image made here from docs/param_image.md alone is one the tool accepts.
        # The defaults without profiles (params.toml itself names two).
        default = self.compile_ok(self.write("defaults.toml", "")).read_bytes()
        shash = header_of(default)[3]
        payload = b""
        for f in FIELDS:
            d = f["default"]
            payload += {"f64": lambda v: struct.pack("<d", float(v)), "u32": lambda v: struct.pack("<I", v),
                        "bool": lambda v: bytes([1 if v else 0])}[f["type"]](d)
        payload += bytes(PROFILE_BYTES)
        data = with_crc(HEADER.pack(MAGIC, 1, 28, shash, SCHEMA_VERSION, len(payload), 0, 0) + payload)
        self.assertEqual(data, default)
        path = self.tmp / "doc.cbp"
        path.write_bytes(data)
        rc, out, err = run("verify", path)
        self.assertEqual(rc, 0, err)
        self.assertIn("valid", out)

    def test_show_header_and_defaults_unmarked(self):
        image = self.compile_ok(SCHEMA_PATH)
        rc, out, err = run("show", image)
        self.assertEqual(rc, 0, err)
        self.assertIn("format    version 1, header 28 bytes", out)
        self.assertIn(f"total {28 + PAYLOAD} bytes", out)
        self.assertIn("CRC-32/ISO-HDLC", out)
        self.assertIn("sequence  0 (not flashed)", out)
        self.assertIn("0 differ from the defaults", out)
        shown = parse_show(self, out)
        self.assertFalse(any(marked for marked, _, _ in shown.values()))
        self.assertEqual(shown["loop.period_us"][1:], ("1000", " us"))


class SourceErrors(ToolCase):
    def test_out_of_range_names_key_line_value_and_range(self):
        err, src = self.compile_fails("[gains]\nK_x = 10.0\n\n[unicycle]\nK_lm = -3.0\n")
        self.assertIn(f"{src}:5: unicycle.K_lm = -3 is out of range [0, 5000] N/m", err)

    def test_every_range_is_enforced_with_its_message(self):
        for f in FIELDS:
            if f["type"] == "bool":
                continue
            for bad, side in ((f["min"] - (1 if f["type"] == "u32" else abs(f["min"]) * 0.5 + 1)), "min"), \
                             ((f["max"] + (1 if f["type"] == "u32" else abs(f["max"]) * 0.5 + 1)), "max"):
                if f["type"] == "u32" and bad < 0:
                    continue  # not storable: reported as out of range by the loader as well, tested below
                with self.subTest(key=f["key"], side=side):
                    err, src = self.compile_fails(source_text({f["key"]: bad}))
                    self.assertRegex(err, rf"{re.escape(src)}:2: {re.escape(f['key'])} = \S+ is out of range "
                                          rf"\[{re.escape(self.num(f['min']))}, {re.escape(self.num(f['max']))}\]")

    @staticmethod
    def num(v):
        return str(int(v)) if float(v).is_integer() else repr(float(v))

    def test_negative_u32(self):
        err, src = self.compile_fails("[loop]\noverrun_max = -1\n")
        self.assertIn(f"{src}:2: loop.overrun_max = -1 is out of range [0, 10000] cycles", err)

    def test_every_cross_field_rule_is_enforced_with_its_message(self):
        by_key = {f["key"]: f for f in FIELDS}
        for rule in RULES:
            lhs, rhs = by_key[rule["lhs"]], by_key[rule["rhs"]]
            ls, rs = rule.get("lhs_scale", 1.0), rule.get("rhs_scale", 1.0)
            # Violate the rule with both values in range: move lhs to the end of its
            # range that breaks it, else rhs.
            op = rule["op"]
            candidates = [(lhs, v, rhs, rhs["default"]) for v in (lhs["min"], lhs["max"])]
            candidates += [(lhs, lhs["default"], rhs, v) for v in (rhs["min"], rhs["max"])]
            candidates += [(lhs, lv, rhs, rv) for lv in (lhs["min"], lhs["max"]) for rv in (rhs["min"], rhs["max"])]
            values = None
            for lf, lv, rf, rv in candidates:
                a, b = lv * ls, rv * rs
                holds = {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]
                if not holds:
                    values = {lf["key"]: self.typed(lf, lv), rf["key"]: self.typed(rf, rv)}
                    break
            self.assertIsNotNone(values, f"rule {rule['id']} cannot be violated within the ranges")
            with self.subTest(rule=rule["id"]):
                err, _ = self.compile_fails(source_text(values))
                self.assertIn(f"rule {rule['id']} violated", err)
                self.assertIn(rule["lhs"], err)
                self.assertIn(rule["rhs"], err)
                self.assertIn(rule["doc"], err)

    @staticmethod
    def typed(f, v):
        return int(v) if f["type"] == "u32" else float(v)

    def test_unknown_key_and_section(self):
        err, src = self.compile_fails("[gains]\nK_q = 1.0\n[gainz]\nK_x = 1.0\n")
        self.assertIn(f"{src}:2: unknown key 'gains.K_q'", err)
        self.assertIn(f"{src}:3: unknown section 'gainz'", err)
        self.assertIn("did you mean", err)

    def test_duplicate_key(self):
        err, src = self.compile_fails("[gains]\nK_x = 1.0\nK_x = 2.0\n")
        self.assertIn(f"{src}:3:", err)
        self.assertIn("duplicate", err)

    def test_wrong_type(self):
        err, src = self.compile_fails('[loop]\nperiod_us = "fast"\n[trace]\nenable = 1\n')
        self.assertIn(f'{src}:2: loop.period_us = "fast" is a string', err)
        self.assertIn("[250, 20000] us", err)
        self.assertIn(f"{src}:4: trace.enable = 1 is an integer, expected true or false", err)

    def test_all_errors_reported_at_once(self):
        err, _ = self.compile_fails("[gains]\nK_x = -1.0\nK_y = -2.0\nK_zz = 1.0\n")
        self.assertIn("gains.K_x = -1", err)
        self.assertIn("gains.K_y = -2", err)
        self.assertIn("gains.K_zz", err)
        self.assertIn("3 errors", err)

    def test_missing_source(self):
        rc, _, err = run("compile", self.tmp / "nope.toml", "-o", self.tmp / "x.cbp")
        self.assertEqual(rc, 1)
        self.assertIn("nope.toml", err)


class Verify(ToolCase):
    def default_image(self):
        return self.compile_ok(SCHEMA_PATH).read_bytes()

    def verify_bytes(self, data):
        p = self.tmp / "v.cbp"
        p.write_bytes(data)
        return run("verify", p)

    def test_valid(self):
        rc, out, err = self.verify_bytes(self.default_image())
        self.assertEqual((rc, err), (0, ""))
        self.assertIn("valid (sequence 0", out)

    def test_corrupt(self):
        data = bytearray(self.default_image())
        data[100] ^= 0x20
        rc, _, err = self.verify_bytes(bytes(data))
        self.assertEqual(rc, 1)
        self.assertIn("CRC-32/ISO-HDLC mismatch", err)
        self.assertIn("sub-code 0x0102", err)

    def test_old_version(self):
        data = bytearray(self.default_image())
        struct.pack_into("<H", data, 4, 0)
        rc, _, err = self.verify_bytes(with_crc(data))
        self.assertEqual(rc, 1)
        self.assertIn("format version 0, this build reads version 1", err)
        self.assertIn("sub-code 0x0103", err)

    def test_wrong_schema(self):
        data = bytearray(self.default_image())
        struct.pack_into("<I", data, 8, header_of(data)[3] ^ 1)
        rc, _, err = self.verify_bytes(with_crc(data))
        self.assertEqual(rc, 1)
        self.assertIn("schema hash", err)
        self.assertIn("sub-code 0x0104", err)

    def test_every_reason_is_listed(self):
        data = bytearray(self.default_image())
        struct.pack_into("<I", data, 8, 0xDEADBEEF)  # schema hash
        data[60] ^= 1                                # and a corrupt payload
        rc, _, err = self.verify_bytes(bytes(data))
        self.assertEqual(rc, 1)
        self.assertIn("CRC-32/ISO-HDLC mismatch", err)
        self.assertIn("schema hash 0xDEADBEEF", err)

    def test_truncated_and_not_an_image(self):
        rc, _, err = self.verify_bytes(self.default_image()[:-1])
        self.assertEqual(rc, 1)
        self.assertIn("the header says 28 + ", err)
        rc, _, err = self.verify_bytes(b"[gains]\nK_x = 1\n")
        self.assertEqual(rc, 1)
        self.assertIn("not a cutbox parameter image", err)
        rc, _, err = self.verify_bytes(b"")
        self.assertEqual(rc, 1)
        self.assertIn("0 bytes", err)

    def test_bad_bool(self):
        data = bytearray(self.default_image())
        off = 28
        for f in FIELDS:
            if f["type"] == "bool":
                data[off] = 2
                break
            off += WIDTH[f["type"]]
        rc, _, err = self.verify_bytes(with_crc(data))
        self.assertEqual(rc, 1)
        self.assertIn("(bool) byte is 2, expected 0 or 1", err)

    def test_out_of_range_and_rule(self):
        data = bytearray(self.default_image())
        off = 28
        for f in FIELDS:
            if f["key"] == "loop.period_us":
                struct.pack_into("<I", data, off, 100)
            if f["key"] == "workspace.x_min_m":
                struct.pack_into("<d", data, off, 0.5)
            off += WIDTH[f["type"]]
        rc, _, err = self.verify_bytes(with_crc(data))
        self.assertEqual(rc, 1)
        self.assertIn("loop.period_us = 100 is out of range [250, 20000] us", err)
        self.assertIn("rule workspace_x violated", err)
        rc, _, err = run("show", self.tmp / "v.cbp")
        self.assertEqual(rc, 1, "show exits 1 on an invalid image, after showing it")
        self.assertIn("loop.period_us = 100 is out of range", err)


class FlashRead(ToolCase):
    def test_flash_read_cycle(self):
        store = self.tmp / "params.store"
        default = self.compile_ok(SCHEMA_PATH, "default.cbp")
        expert = self.compile_ok(SOURCE_DIR / "config" / "examples" / "soft_walls.toml", "soft_walls.cbp")
        rc, out, err = run("flash", default, "--store", store)
        self.assertEqual(rc, 0, err)
        self.assertIn("slot A, sequence 1", out)
        self.assertEqual(store.stat().st_size, STORE_SIZE)
        rc, out, err = run("flash", expert, "--store", store)
        self.assertEqual(rc, 0, err)
        self.assertIn("slot B, sequence 2 (previous: slot A, sequence 1)", out)
        booted = self.tmp / "booted.cbp"
        rc, out, err = run("read", "--store", store, "-o", booted)
        self.assertEqual(rc, 0, err)
        self.assertIn("slot B, sequence 2", out)
        data = booted.read_bytes()
        self.assertEqual(header_of(data)[6], 2, "the image carries the store's sequence")
        self.assertEqual(data[28:], expert.read_bytes()[28:], "payload exactly as compiled")
        self.assertEqual(header_of(data)[7], crc_of(data))
        rc, out, _ = run("diff", booted, expert)
        self.assertEqual((rc, out), (0, ""))
        rc, out, _ = run("show", booted)
        self.assertIn("sequence  2\n", out)
        # The store file: slot A holds sequence 1, slot B sequence 2, erased after the images.
        raw = store.read_bytes()
        self.assertEqual(header_of(raw[:SLOT_SIZE])[6], 1)
        self.assertEqual(header_of(raw[SLOT_SIZE:])[6], 2)
        self.assertEqual(set(raw[SLOT_SIZE + len(data):]), {0xFF})

    def test_flash_refuses_invalid_and_leaves_store(self):
        store = self.tmp / "params.store"
        good = self.compile_ok(SCHEMA_PATH, "good.cbp")
        self.assertEqual(run("flash", good, "--store", store)[0], 0)
        before = store.read_bytes()
        data = bytearray(good.read_bytes())
        data[200] ^= 1
        bad = self.tmp / "bad.cbp"
        bad.write_bytes(bytes(data))
        rc, _, err = run("flash", bad, "--store", store)
        self.assertEqual(rc, 1)
        self.assertIn("CRC-32/ISO-HDLC mismatch", err)
        self.assertIn("refused", err)
        self.assertEqual(store.read_bytes(), before)
        rc, _, err = run("flash", bad, "--store", self.tmp / "new.store")
        self.assertEqual(rc, 1)
        self.assertFalse((self.tmp / "new.store").exists())

    def test_flash_refuses_a_file_that_is_not_a_store(self):
        notes = self.write("notes.txt", "keep me\n")
        good = self.compile_ok(SCHEMA_PATH)
        rc, _, err = run("flash", good, "--store", notes)
        self.assertEqual(rc, 1)
        self.assertIn("not a parameter store", err)
        self.assertEqual(notes.read_text(), "keep me\n")

    def test_read_without_a_valid_image(self):
        rc, _, err = run("read", "--store", self.tmp / "missing.store", "-o", self.tmp / "x.cbp")
        self.assertEqual(rc, 1)
        self.assertIn("sub-code 0x0101", err)
        store = self.tmp / "params.store"
        self.assertEqual(run("flash", self.compile_ok(SCHEMA_PATH), "--store", store)[0], 0)
        raw = bytearray(store.read_bytes())
        raw[300] ^= 1
        store.write_bytes(bytes(raw))
        rc, _, err = run("read", "--store", store, "-o", self.tmp / "x.cbp")
        self.assertEqual(rc, 1)
        self.assertIn("slot A: CRC-32/ISO-HDLC mismatch", err)
        self.assertIn("slot B: erased", err)
        self.assertIn("sub-code 0x0102", err)
        self.assertFalse((self.tmp / "x.cbp").exists())


class Diff(ToolCase):
    def test_sources_and_images(self):
        expert_src = SOURCE_DIR / "config" / "examples" / "soft_walls.toml"
        expert = self.compile_ok(expert_src)
        rc, out, err = run("diff", SCHEMA_PATH, expert)
        self.assertEqual(rc, 1, err)
        self.assertIn("unicycle.K_lm: 500 -> 300 N/m", out)
        self.assertIn("carlike.K_zm: 1.2 -> 0.8 Nm/rad", out)
        self.assertEqual(run("diff", expert_src, expert)[:2], (0, ""))
        self.assertEqual(run("diff", expert, expert)[:2], (0, ""))

    def test_unusable_input(self):
        bad = self.write("bad.toml", "[gains]\nK_x = -1.0\n")
        rc, _, err = run("diff", SCHEMA_PATH, bad)
        self.assertEqual(rc, 2)
        self.assertIn("out of range", err)
        rc, _, err = run("diff", SCHEMA_PATH, self.tmp / "missing")
        self.assertEqual(rc, 2)


class Usage(ToolCase):
    def test_usage_errors_exit_2(self):
        for args in ([], ["frobnicate"], ["compile", SCHEMA_PATH], ["compile", "-o"],
                     ["compile", SCHEMA_PATH, "-o", "x", "extra"], ["show"], ["show", "a", "b"],
                     ["diff", "a"], ["verify"], ["flash", "x.cbp"], ["read", "-o", "x"],
                     ["read", "--store", "s"], ["verify", "--bogus", "x"], ["show", "x", "-o", "y"],
                     ["flash", "x", "--store="]):
            with self.subTest(args=args):
                rc, out, err = run(*args)
                self.assertEqual(rc, 2, (out, err))
                self.assertIn("usage: cutbox-param", err)

    def test_an_option_given_twice_takes_the_last_value(self):
        # rtos_shim/command_line.h: the last one counts (a script may override an earlier default)
        a, b = str(self.tmp / "a.store"), str(self.tmp / "b.store")
        rc, out, err = run("flash", str(self.tmp / "missing.cbp"), "--store", a, "--store", b)
        self.assertEqual(rc, 1, (out, err))
        self.assertIn(f"{b} unchanged", err)
        self.assertNotIn(a, err)

    def test_help(self):
        for args in (["--help"], ["-h"], ["help"]):
            with self.subTest(args=args):
                rc, out, err = run(*args)
                self.assertEqual(rc, 0)
                self.assertEqual(err, "")
                self.assertTrue(out.startswith("usage: cutbox-param compile SRC -o IMAGE\n"), out)
                self.assertIn("Exit 0 ok, 1 invalid/failed (diff: differ), 2 usage.", out)
        rc, out, _ = run("flash", "--help")
        self.assertEqual(rc, 0)
        self.assertTrue(out.startswith("usage: cutbox-param flash IMAGE --store FILE\n"), out)

    def test_version(self):
        rc, out, err = run("--version")
        self.assertEqual((rc, err), (0, ""))
        self.assertRegex(out, r"^cutbox-param \S+ \(parameter schema 0x[0-9A-F]{8} v\d+\)\n$")

    def test_usage_names_the_problem(self):
        rc, _, err = run("frobnicate")
        self.assertIn("unknown command 'frobnicate'", err)
        rc, _, err = run()
        self.assertIn("missing command", err)
        rc, _, err = run("compile", SCHEMA_PATH)
        self.assertEqual(rc, 2)
        self.assertIn("-o", err)
        self.assertIn("usage: cutbox-param compile SRC -o IMAGE", err)

    def test_store_with_equals(self):
        image = self.compile_ok(SCHEMA_PATH)
        store = self.tmp / "eq.store"
        rc, out, err = run("flash", image, f"--store={store}")
        self.assertEqual(rc, 0, err)
        back = self.tmp / "back.cbp"
        rc, out, err = run("read", f"--store={store}", "-o", back)
        self.assertEqual(rc, 0, err)


class BuildProducts(ToolCase):
    def test_default_image_is_config_params_toml(self):
        built = IMAGE_DIR / "default.cbp"
        self.assertTrue(built.exists(), f"the build must produce {built}")
        self.assertEqual(built.read_bytes(), self.compile_ok(SCHEMA_PATH).read_bytes())
        self.assertEqual(run("verify", built)[0], 0)

    def test_emulator_profile(self):
        built = IMAGE_DIR / "emulator.cbp"
        self.assertTrue(built.exists(), f"the build must produce {built}")
        rc, out, err = run("show", built)
        self.assertEqual(rc, 0, err)
        shown = parse_show(self, out)
        period = int(shown["loop.period_us"][1])
        self.assertTrue(shown["loop.period_us"][0], "the profile sets its own period")
        self.assertGreaterEqual(period, 4000, "user-mode-linux cannot keep 1 kHz (docs/vcan.md)")
        for key in ("watchdog.master_timeout_ms", "watchdog.slave_timeout_ms"):
            self.assertGreaterEqual(int(shown[key][1]), 40, key)
        # The overrun window still spans about one second of cycles.
        self.assertEqual(int(shown["loop.overrun_window"][1]) * period, 1_000_000)


FIELD_INDEX = {f["key"]: i for i, f in enumerate(FIELDS)}
UNIT = {f["key"]: ("" if f["unit"] == "1" else " " + f["unit"]) for f in FIELDS}

# CONTROL_SPEC 7's unsafe-but-valid cell images: (what, values, key judged, value text, "above"/"below", bound text).
UNSAFE = [
    ("20 ms period", {"loop.period_us": 20000, "watchdog.master_timeout_ms": 40, "watchdog.slave_timeout_ms": 40,
                      "engage.enable_ack_ms": 80}, "loop.period_us", "20000", "above", "2000"),
    ("2 s slave timeout", {"watchdog.slave_timeout_ms": 2000}, "watchdog.slave_timeout_ms", "2000", "above", "20"),
    ("2 s master timeout", {"watchdog.master_timeout_ms": 2000}, "watchdog.master_timeout_ms", "2000", "above", "20"),
    ("999 of 1000 bad frames", {"e2e.window": 1000, "e2e.bad_max": 999}, "e2e.bad_max", "999", "above", "20"),
    ("zero damping at the envelope's maximum stiffness", {"gains.K_x": 4000.0, "gains.D_x": 0.0}, "gains.D_x", "0",
     "below", "55.67"),
    ("slave rate limit at the schema's maximum", {"limits.F_s_rate_max_Nps": 100000.0}, "limits.F_s_rate_max_Nps",
     "100000", "above", "5000"),
    ("0.5 m tracking bound", {"faults.track_max_m": 0.5}, "faults.track_max_m", "0.5", "above", "0.05"),
]


def set_target(data, target):
    """The image with image.target (the last field, u32) set and the CRC recomputed:
    a cell image outside the envelope that compile would not have written."""
    assert FIELDS[-1]["key"] == "image.target"
    data = bytearray(data)
    struct.pack_into("<I", data, 28 + FIELDS_BYTES - 4, target)
    return with_crc(data)


class Envelope(ToolCase):
    """A cell image outside the safety envelope (docs/envelope.md) is refused by
    compile, verify, show and flash, naming the parameter, value, bound and
    derivation; an emulator image is not held to it but is told to be one."""

    def test_compile_refuses_each_unsafe_cell_image(self):
        for what, values, key, value, side, bound in UNSAFE:
            with self.subTest(what):
                err, src = self.compile_fails(source_text(values))
                want = f"{src}: {key} = {value}{UNIT[key]} is {side} the safety envelope's {bound}{UNIT[key]} ("
                self.assertIn(want, err)
                line = next(l for l in err.splitlines() if l.startswith(want))
                self.assertRegex(line, r"cell images\): \S.{20,}", "the derivation follows")
                self.assertIn(f"sub-code 0x{0x3000 | FIELD_INDEX[key]:04X}", err)
                self.assertIn("a cell image outside the safety envelope", err)

    def test_a_row_names_its_derivation(self):
        err, src = self.compile_fails("[watchdog]\nslave_timeout_ms = 2000\n")
        self.assertIn(f"{src}: watchdog.slave_timeout_ms = 2000 ms is above the safety envelope's 20 ms "
                      "(cell images): at most 20 ms:", err)
        self.assertIn("d = F t^2 / (2 m)", err)

    def test_the_same_values_compile_as_an_emulator_image(self):
        for what, values, *_ in UNSAFE:
            with self.subTest(what):
                src = self.write("emu.toml", source_text(values) + '\n[image]\ntarget = "emulator"\n')
                out = self.tmp / "emu.cbp"
                rc, stdout, err = run("compile", src, "-o", out)
                self.assertEqual(rc, 0, err)
                self.assertIn("emulator image: the safety envelope does not apply", stdout)
                self.assertIn("--emulator", stdout)

    def test_emulator_image_keeps_the_schema_ranges(self):
        err, src = self.compile_fails('[image]\ntarget = "emulator"\n\n[unicycle]\nK_lm = -3.0\n')
        self.assertIn(f"{src}:5: unicycle.K_lm = -3 is out of range [0, 5000] N/m", err)

    def test_target_by_name_or_number(self):
        for text, shown in (('"cell"', "cell"), ("0", "cell"), ('"emulator"', "emulator"), ("1", "emulator")):
            with self.subTest(text):
                image = self.compile_ok(self.write("t.toml", f"[image]\ntarget = {text}\n"))
                rc, out, err = run("show", image)
                self.assertEqual(rc, 0, err)
                self.assertIn(parse_show(self, out)["image.target"][1], shown)
        err, src = self.compile_fails('[image]\ntarget = "bench"\n')
        self.assertIn(f'{src}:2: image.target = "bench" is not a name of its values (allowed [0, 1] '
                      "(0 cell, 1 emulator))", err)

    def test_flash_verify_and_show_refuse_a_cell_image_outside(self):
        # Built as an emulator image, then retargeted to cell by hand (compile would refuse it).
        src = self.write("u.toml", '[faults]\ntrack_max_m = 0.5\n\n[image]\ntarget = "emulator"\n')
        emu = self.compile_ok(src, "emu.cbp")
        cell = self.tmp / "cell.cbp"
        cell.write_bytes(set_target(emu.read_bytes(), 0))
        code = f"0x{0x3000 | FIELD_INDEX['faults.track_max_m']:04X}"
        store = self.tmp / "params.store"
        rc, out, err = run("flash", cell, "--store", store)
        self.assertEqual(rc, 1, out)
        self.assertIn(f"{cell}: faults.track_max_m = 0.5 m is above the safety envelope's 0.05 m (cell images): ", err)
        self.assertIn(f"sub-code {code}", err)
        self.assertIn("refused", err)
        self.assertFalse(store.exists(), "a refused flash creates no store")
        rc, _, err = run("verify", cell)
        self.assertEqual(rc, 1)
        self.assertIn(f"sub-code {code} (faults.track_max_m outside the safety envelope (cell image))", err)
        rc, out, err = run("show", cell)
        self.assertEqual(rc, 1, "show exits 1: the box would not run it")
        self.assertIn("faults.track_max_m = 0.5", out)
        self.assertIn("outside the safety envelope", err)
        # The emulator image itself flashes, and says what it is.
        rc, out, err = run("flash", emu, "--store", store)
        self.assertEqual(rc, 0, err)
        self.assertIn("slot A, sequence 1", out)
        self.assertIn("emulator image", out)
        rc, out, err = run("verify", emu)
        self.assertEqual(rc, 0, err)
        self.assertIn("emulator image", out)

    def test_default_and_expert_are_cell_images_inside(self):
        for src in (SCHEMA_PATH, SOURCE_DIR / "config" / "examples" / "soft_walls.toml"):
            with self.subTest(str(src)):
                image = self.compile_ok(src)
                rc, out, err = run("verify", image)
                self.assertEqual(rc, 0, err)
                self.assertIn("cell image, inside the safety envelope", out)

    def test_emulator_profile_is_an_emulator_image(self):
        rc, out, err = run("show", IMAGE_DIR / "emulator.cbp")
        self.assertEqual(rc, 0, err)
        self.assertEqual(parse_show(self, out)["image.target"][:2], (True, "emulator"))
        self.assertIn("target    emulator", out)


class Profiles(ToolCase):
    """Constraint profiles (CONTROL_SPEC 8): listed by show, compared by diff,
    refused at compile and verify when one is outside the envelope."""

    def test_show_lists_the_default_images_profiles(self):
        rc, out, err = run("show", IMAGE_DIR / "default.cbp")
        self.assertEqual(rc, 0, err)
        self.assertIn("profiles  3 (selected in IDLE", out)
        self.assertRegex(out, r"\n  1 novice\n    \* unicycle.K_lm = 800 N/m +\(profile 0: 500\)")
        self.assertRegex(out, r"\n  2 expert\n")
        self.assertRegex(out, r"\n      scaling.sigma = 1\n      scaling.phi = 1\ntarget")

    def test_a_cell_profile_outside_the_envelope_is_refused_at_compile(self):
        self.write("stiff.toml", 'name = "stiff"\n[unicycle]\nK_lm = 1200.0\nB_lm = 40.0\n')
        err, src = self.compile_fails('profiles = ["stiff.toml"]\n')
        self.assertIn(f"{src}: profile 1 'stiff': unicycle.K_lm = 1200 N/m is above the safety envelope's 1000 N/m",
                      err)
        self.assertIn("sub-code 0x41C0", err)
        # The same profile in an emulator image compiles (its schema range allows 5000) ...
        emu = self.compile_ok(self.write("emu.toml", 'profiles = ["stiff.toml"]\n[image]\ntarget = "emulator"\n'))
        # ... and retargeted to a cell by hand, flash and verify refuse it.
        cell = self.tmp / "cell.cbp"
        cell.write_bytes(set_target(emu.read_bytes(), 0))
        store = self.tmp / "params.store"
        rc, _, err = run("flash", cell, "--store", store)
        self.assertEqual(rc, 1, err)
        self.assertIn("profile 1 'stiff': unicycle.K_lm = 1200 N/m is above the safety envelope's 1000 N/m", err)
        self.assertFalse(store.exists(), "a refused flash creates no store")
        rc, _, err = run("verify", cell)
        self.assertEqual(rc, 1, err)
        self.assertIn("sub-code 0x41C0 (profile 1: outside the safety envelope (cell image) at unicycle.K_lm)", err)

    def test_diff_names_a_profiles_changed_value(self):
        self.write("a.toml", 'name = "soft"\n[unicycle]\nK_lm = 300.0\nB_lm = 12.4\n')
        self.write("b.toml", 'name = "soft"\n[unicycle]\nK_lm = 350.0\nB_lm = 12.4\n')
        ia = self.compile_ok(self.write("ma.toml", 'profiles = ["a.toml"]\n'), "a.cbp")
        ib = self.compile_ok(self.write("mb.toml", 'profiles = ["b.toml"]\n'), "b.cbp")
        rc, out, _ = run("diff", ia, ib)
        self.assertEqual(rc, 1)
        self.assertEqual(out, "profile 1 'soft': unicycle.K_lm: 300 -> 350 N/m\n")

    def test_verify_refuses_an_image_with_a_broken_slot(self):
        image = bytearray(self.compile_ok(SCHEMA_PATH).read_bytes())
        # Slot 1's name starts right after the fields: upper-case its first letter, re-seal.
        off = 28 + FIELDS_BYTES
        self.assertEqual(bytes(image[off:off + 6]), b"novice")
        image[off] = ord("N")
        crc = zlib.crc32(bytes(image[:24]) + bytes(image[28:])) & 0xFFFFFFFF
        image[24:28] = crc.to_bytes(4, "little")
        bad = self.tmp / "bad.cbp"
        bad.write_bytes(bytes(image))
        rc, _, err = run("verify", bad)
        self.assertEqual(rc, 1)
        self.assertIn("profile 1 'Novice': name not [a-z][a-z0-9_-]*", err)
        self.assertIn("sub-code 0x4180", err)


class DemoBootsFromTheStore(ToolCase):
    def test_boots_flashed_image(self):
        store = self.tmp / "params.store"
        self.assertEqual(run("flash", self.compile_ok(SOURCE_DIR / "config" / "examples" / "soft_walls.toml"),
                             "--store", store)[0], 0)
        p = subprocess.run([DEMO, "--quick", "--store", str(store)], capture_output=True, text=True, timeout=300)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("slot A, sequence 1", p.stdout)
        self.assertIn("ACTIVE", p.stdout)

    def test_refuses_a_corrupt_store(self):
        store = self.tmp / "params.store"
        self.assertEqual(run("flash", self.compile_ok(SCHEMA_PATH), "--store", store)[0], 0)
        raw = bytearray(store.read_bytes())
        raw[77] ^= 0x40
        store.write_bytes(bytes(raw))
        p = subprocess.run([DEMO, "--quick", "--store", str(store)], capture_output=True, text=True, timeout=300)
        self.assertEqual(p.returncode, 1)
        self.assertIn("FAULT(PARAM_INVALID), sub-code 0x0102", p.stderr)
        self.assertNotIn("ACTIVE", p.stdout)


if __name__ == "__main__":
    unittest.main()
