#!/usr/bin/python3
"""Tests of host_tools/params/gen_params.py (stdlib unittest; run with /usr/bin/python3).

  /usr/bin/python3 -m unittest discover -s tests/unit -p 'test_gen_params.py'
  /usr/bin/python3 tests/unit/test_gen_params.py

Checks that the generator carries every key, range and default of the real schema
into the generated source, that kParamSchemaHash is the CRC-32 of the documented
canonical text (recomputed here with zlib; the generator's crc32 checked against a bitwise CRC),
that each kind of malformed schema is refused with exit code 1 and a message naming
the key, and that outputs are rewritten only when they change.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import tempfile
import tomllib
import unittest
import zlib

REPO = os.environ.get("CUTBOX_SOURCE_DIR") or os.path.dirname(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
)
GENERATOR = os.path.join(REPO, "host_tools", "params", "gen_params.py")
SCHEMA = os.path.join(REPO, "config", "params.toml")
PYTHON = sys.executable or "/usr/bin/python3"


def load_generator_module():
    spec = importlib.util.spec_from_file_location("gen_params", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    sys.modules["gen_params"] = module  # dataclasses look the module up by name
    spec.loader.exec_module(module)
    return module


def run_generator(schema: str, out_dir: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            PYTHON,
            GENERATOR,
            "--schema",
            schema,
            "--header",
            os.path.join(out_dir, "cutbox", "params_generated.h"),
            "--source",
            os.path.join(out_dir, "params_generated.cc"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )


def cpp_double(v) -> str:
    """How a table value must appear in the generated source: a round-tripping double."""
    text = repr(float(v))
    return text if ("e" in text or "." in text) else text + ".0"


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def field(type_="u32", unit="ms", min_=1, max_=100, default=10, source="test", doc="A test field."):
    return {"type": type_, "unit": unit, "min": min_, "max": max_, "default": default, "source": source, "doc": doc}


def base_schema() -> dict:
    """A small valid schema: fields as {"section.key": attrs}, rules as a list."""
    return {
        "schema_version": 3,
        "fields": {
            "alpha.count": field(),
            "alpha.limit": field(min_=1, max_=1000, default=100),
            "beta.gain": field("f64", "N/m", 0.0, 50.0, 2.5),
            "beta.enable": field("bool", "1", 0, 1, False),
        },
        "rules": [
            {"id": "count_below_limit", "lhs": "alpha.count", "op": "<", "rhs": "alpha.limit", "doc": "count < limit"},
            {
                "id": "gain_scaled",
                "lhs": "beta.gain",
                "lhs_scale": 10.0,
                "op": "<=",
                "rhs": "alpha.limit",
                "doc": "10 gain <= limit",
            },
        ],
    }


def dump_schema(s: dict) -> str:
    lines = []
    if "schema_version" in s:
        lines.append(f"schema_version = {toml_value(s['schema_version'])}")
    for key, attrs in s["fields"].items():
        lines.append("")
        lines.append(f"[{key}]")
        for name, value in attrs.items():
            lines.append(f"{name} = {toml_value(value)}")
    for rule in s["rules"]:
        lines.append("")
        lines.append("[[rule]]")
        for name, value in rule.items():
            lines.append(f"{name} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


class GeneratorTestCase(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory(prefix="gen_params_test.")
        self.tmp = self._tmp.name

    def tearDown(self):
        self._tmp.cleanup()

    def write_schema(self, text: str, name: str = "params.toml") -> str:
        path = os.path.join(self.tmp, name)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        return path

    def generate_text(self, text: str) -> subprocess.CompletedProcess:
        out = os.path.join(self.tmp, "out")
        return run_generator(self.write_schema(text), out)


class RealSchemaTest(GeneratorTestCase):
    @classmethod
    def setUpClass(cls):
        with open(SCHEMA, "rb") as fh:
            cls.doc = tomllib.load(fh)
        cls.fields = []  # (full key, attrs) in file order
        for section, body in cls.doc.items():
            if section in ("schema_version", "rule", "profile_fields", "profiles"):
                continue
            for key, attrs in body.items():
                cls.fields.append((f"{section}.{key}", attrs))
        cls.rules = cls.doc.get("rule", [])

    def generate(self):
        out = os.path.join(self.tmp, "out")
        result = run_generator(SCHEMA, out)
        self.assertEqual(result.returncode, 0, result.stderr)
        with open(os.path.join(out, "params_generated.cc"), encoding="utf-8") as fh:
            source = fh.read()
        with open(os.path.join(out, "cutbox", "params_generated.h"), encoding="utf-8") as fh:
            header = fh.read()
        return header, source

    def test_every_key_range_and_default_in_source(self):
        header, source = self.generate()
        rows = [line.strip() for line in source.splitlines() if line.strip().startswith('{"')]
        info_rows = {}
        for row in rows:
            key = row[2 : row.index('"', 2)]
            info_rows.setdefault(key, row)
        self.assertGreater(len(self.fields), 0)
        cpp_type = {"u32": "ParamType::kU32", "f64": "ParamType::kF64", "bool": "ParamType::kBool"}
        for index, (key, a) in enumerate(self.fields):
            with self.subTest(key=key):
                self.assertIn(key, info_rows, f"no kParamInfo row for {key}")
                row = info_rows[key]
                want = (
                    f'{{"{key}", "{a["unit"]}", {cpp_type[a["type"]]}, '
                    f"{cpp_double(a['min'])}, {cpp_double(a['max'])}, {cpp_double(a['default'])}, "
                )
                self.assertTrue(row.startswith(want), f"{row!r} does not start with {want!r}")
                # default_params() assigns the default to the member of the same name.
                section, member = key.split(".")
                if a["type"] == "u32":
                    value = f"{a['default']}u"
                elif a["type"] == "bool":
                    value = "true" if a["default"] else "false"
                else:
                    value = cpp_double(a["default"])
                self.assertIn(f"  p.{section}.{member} = {value};\n", source)
                # get/set switch on the field's index.
                self.assertIn(f"    case {index}:  // {key}\n", source)
                # struct member of the right type inside its section's struct.
                ctype = {"u32": "std::uint32_t", "f64": "double", "bool": "bool"}[a["type"]]
                self.assertRegex(header, rf"\n    {re.escape(ctype)} {re.escape(member)};  ///<")
        self.assertIn(f"inline constexpr std::size_t kParamCount = {len(self.fields)};", header)
        self.assertIn(f"inline constexpr std::size_t kParamRuleCount = {len(self.rules)};", header)
        self.assertIn(f"inline constexpr std::uint32_t kParamSchemaVersion = {self.doc['schema_version']}u;", header)

    def test_every_rule_in_source(self):
        _, source = self.generate()
        keys = [k for k, _ in self.fields]
        ops = {"<": "kLt", "<=": "kLe", ">": "kGt", ">=": "kGe"}
        for rule in self.rules:
            with self.subTest(rule=rule["id"]):
                lhs, rhs = keys.index(rule["lhs"]), keys.index(rule["rhs"])
                want = (
                    f'{{"{rule["id"]}", {lhs} /* {rule["lhs"]} */, {cpp_double(rule.get("lhs_scale", 1.0))}, '
                    f"ParamOp::{ops[rule['op']]}, {rhs} /* {rule['rhs']} */, "
                    f"{cpp_double(rule.get('rhs_scale', 1.0))}, "
                )
                self.assertIn(want, source)

    def test_schema_hash_is_crc_of_canonical_text(self):
        header, _ = self.generate()
        # Ranges and value names are part of it (CONTROL_SPEC 7 "Image and start-up"): an
        # image compiled for other ranges is refused as another schema, not read against
        # ranges it never saw.
        text = "".join(
            f"{key}:{a['type']}:{a['unit']}:{float(a['min'])!r}:{float(a['max'])!r}"
            + (f":names={','.join(a['names'])}" if "names" in a else "")
            + "\n"
            for key, a in self.fields
        )
        for r in self.rules:
            text += (
                f"rule:{r['id']}:{r['lhs']}:{float(r.get('lhs_scale', 1.0))!r}:{r['op']}:"
                f"{r['rhs']}:{float(r.get('rhs_scale', 1.0))!r}\n"
            )
        # The constraint profiles' layout (CONTROL_SPEC 8): 4 slots, 16-byte names, these fields.
        if self.doc.get("profile_fields"):
            text += f"profiles:4:16:{','.join(self.doc['profile_fields'])}\n"
        want = zlib.crc32(text.encode("utf-8")) & 0xFFFFFFFF
        self.assertIn(f"inline constexpr std::uint32_t kParamSchemaHash = 0x{want:08X}u;", header)

    def test_header_shape(self):
        header, source = self.generate()
        self.assertTrue(
            header.startswith(
                "// Generated from config/params.toml by host_tools/params/gen_params.py. Do not edit.\n"
            )
        )
        self.assertIn("#pragma once", header)
        includes = re.findall(r"^#include\s+(\S+)", header, re.M)
        self.assertEqual(includes, ["<array>", "<cstddef>", "<cstdint>"])
        self.assertIn('#include "cutbox/params_generated.h"', source)
        # No allocation or exceptions in the code (string literals and comments aside).
        code = re.sub(r'"(?:\\.|[^"\\])*"', '""', header + source)
        code = re.sub(r"//[^\n]*|/\*.*?\*/", "", code, flags=re.S)
        for forbidden in (r"\bnew\b", r"\bdelete\b", r"\bmalloc\b", r"\bthrow\b", r"\btry\b", "std::string", "std::vector"):
            self.assertIsNone(re.search(forbidden, code), forbidden)
        decls = re.findall(r"^[A-Za-z][\w:<>, *]* \w+\([^)]*\)[^;{]*;$", header, re.M)
        self.assertEqual(len(decls), 8, decls)
        for decl in decls:
            self.assertTrue(decl.endswith(") noexcept;"), decl)
        self.assertEqual(re.findall(r"^#include\s+<(\S+)>", source, re.M), ["cmath", "cstring", "limits"])

    def test_outputs_written_only_when_changed(self):
        out = os.path.join(self.tmp, "out")
        self.assertEqual(run_generator(SCHEMA, out).returncode, 0)
        paths = [os.path.join(out, "cutbox", "params_generated.h"), os.path.join(out, "params_generated.cc")]
        old = 1_000_000_000
        for p in paths:
            os.utime(p, (old, old))
        result = run_generator(SCHEMA, out)
        self.assertEqual(result.returncode, 0, result.stderr)
        for p in paths:
            self.assertEqual(os.stat(p).st_mtime, old, f"{p} rewritten although unchanged")
        # A changed output is rewritten.
        with open(paths[1], "a", encoding="utf-8") as fh:
            fh.write("// stale\n")
        self.assertEqual(run_generator(SCHEMA, out).returncode, 0)
        self.assertNotEqual(os.stat(paths[1]).st_mtime, old)
        self.assertEqual(os.stat(paths[0]).st_mtime, old)
        with open(paths[1], encoding="utf-8") as fh:
            self.assertNotIn("// stale", fh.read())
        self.assertEqual(sorted(os.listdir(out)), ["cutbox", "params_generated.cc"])  # no temp files left

    def test_deterministic(self):
        first = self.generate()
        second = self.generate()
        self.assertEqual(first, second)

    def test_image_target_names(self):
        header, source = self.generate()
        index = [k for k, _ in self.fields].index("image.target")
        self.assertIn(f'constexpr const char* kNames{index}[] = {{"cell", "emulator"}};', source)
        self.assertRegex(source, rf'\{{"image\.target", .*, kNames{index}, 2\}},')
        self.assertIn("const char* param_value_name(std::size_t index, double value) noexcept;", header)
        self.assertIn("double param_name_value(std::size_t index, const char* name) noexcept;", header)


def schema_hash_of(text: str, tmp: str) -> str:
    out = os.path.join(tmp, "hash_out")
    path = os.path.join(tmp, "hash.toml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    result = run_generator(path, out)
    assert result.returncode == 0, result.stderr
    with open(os.path.join(out, "cutbox", "params_generated.h"), encoding="utf-8") as fh:
        return re.search(r"kParamSchemaHash = (0x[0-9A-F]{8})u;", fh.read()).group(1)


class SchemaHashCoversTest(GeneratorTestCase):
    """What the hash covers: ranges and value names too, not defaults or text."""

    def test_range_changes_the_hash(self):
        base = schema_hash_of(dump_schema(base_schema()), self.tmp)
        for key, attr, value in (("alpha.limit", "max", 999), ("beta.gain", "min", 0.5), ("beta.gain", "max", 49.0)):
            with self.subTest(key=key, attr=attr):
                s = base_schema()
                s["fields"][key][attr] = value
                self.assertNotEqual(schema_hash_of(dump_schema(s), self.tmp), base)

    def test_default_and_text_do_not(self):
        base = schema_hash_of(dump_schema(base_schema()), self.tmp)
        s = base_schema()
        s["fields"]["alpha.limit"]["default"] = 99
        s["fields"]["beta.gain"]["doc"] = "Another text."
        s["fields"]["beta.gain"]["source"] = "another source"
        self.assertEqual(schema_hash_of(dump_schema(s), self.tmp), base)

    def test_names_change_the_hash(self):
        s = base_schema()
        s["fields"]["alpha.mode"] = field("u32", "1", 0, 1, 0)
        plain = schema_hash_of(dump_schema(s), self.tmp)
        s["fields"]["alpha.mode"]["names"] = ["cell", "emulator"]
        named = schema_hash_of(dump_schema(s), self.tmp)
        s["fields"]["alpha.mode"]["names"] = ["cell", "bench"]
        renamed = schema_hash_of(dump_schema(s), self.tmp)
        self.assertEqual(len({plain, named, renamed}), 3)


def reference_crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC bit by bit (reflected poly 0xEDB88320, init and xorout 0xFFFFFFFF), independent of zlib."""
    c = 0xFFFFFFFF
    for b in data:
        c ^= b
        for _ in range(8):
            c = (c >> 1) ^ 0xEDB88320 if c & 1 else c >> 1
    return c ^ 0xFFFFFFFF


def build_header() -> str | None:
    """The build's generated header: $CUTBOX_BUILD_DIR's, else build/release's of this repository, if there."""
    for build in (os.environ.get("CUTBOX_BUILD_DIR"), os.path.join(REPO, "build", "release")):
        if build:
            path = os.path.join(build, "generated", "cutbox", "params_generated.h")
            if os.path.isfile(path):
                return path
    return None


class Crc32Test(unittest.TestCase):
    """The generator's crc32 is zlib's; these pin it to the CRC the schema hash always was."""

    def test_check_value(self):
        gen = load_generator_module()
        self.assertEqual(gen.crc32(b"123456789"), 0xCBF43926)
        self.assertEqual(gen.crc32(b""), 0)

    def test_matches_a_bitwise_crc(self):
        gen = load_generator_module()
        canonical = gen.canonical_text(gen.load_schema(SCHEMA)).encode("utf-8")
        for data in (b"a", b"loop.period_us:u32:us\n", bytes(range(256)) * 3, "\u00e9\n".encode(), canonical):
            self.assertEqual(gen.crc32(data), reference_crc32(data))

    def test_schema_hash_is_the_builds(self):
        """kParamSchemaHash of config/params.toml as the build generated it (0x183DC9EB when zlib came in)."""
        header = build_header()
        if header is None:
            self.skipTest("no build header (set CUTBOX_BUILD_DIR)")
        with open(header, encoding="utf-8") as fh:
            m = re.search(r"kParamSchemaHash = 0x([0-9A-F]{8})u;", fh.read())
        self.assertIsNotNone(m, header)
        gen = load_generator_module()
        self.assertEqual(f"{gen.schema_hash(gen.load_schema(SCHEMA)):08X}", m.group(1),
                         f"{header} is stale or the hash changed")


class BrokenSchemaTest(GeneratorTestCase):
    """Each malformed schema: exit code 1, the key named on stderr, no output written."""

    def expect_failure(self, schema: dict | str, *needles: str):
        text = schema if isinstance(schema, str) else dump_schema(schema)
        result = self.generate_text(text)
        self.assertEqual(result.returncode, 1, f"stdout={result.stdout!r} stderr={result.stderr!r}\n{text}")
        for needle in needles:
            self.assertIn(needle, result.stderr)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "out")), "output written for a broken schema")
        return result.stderr

    def test_base_schema_is_valid(self):
        result = self.generate_text(dump_schema(base_schema()))
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertEqual(result.stderr, "")

    def test_profile_fields_must_name_f64_fields_once(self):
        text = dump_schema(base_schema())
        head = text.split("\n", 1)
        for fields, needle in (('["beta.gain", "nope.x"]', "profile_fields: nope.x: no such field"),
                               ('["alpha.count"]', "a profile field must be f64 (it is u32)"),
                               ('["beta.gain", "beta.gain"]', "profile_fields: beta.gain: listed twice"),
                               ('"beta.gain"', 'profile_fields: must be an array of "section.key" strings')):
            with self.subTest(fields=fields):
                self.expect_failure(f"{head[0]}\nprofile_fields = {fields}\n{head[1]}", needle)
        self.expect_failure(f'{head[0]}\nprofiles = ["a.toml"]\n{head[1]}', "profiles: given without profile_fields")

    def test_unknown_type(self):
        s = base_schema()
        s["fields"]["alpha.count"]["type"] = "i32"
        self.expect_failure(s, "alpha.count", "unknown type", "i32")

    def test_missing_attribute(self):
        for attr in ("type", "unit", "min", "max", "default", "source", "doc"):
            with self.subTest(attr=attr):
                s = base_schema()
                del s["fields"]["beta.gain"][attr]
                self.expect_failure(s, "beta.gain", f"missing attribute '{attr}'")

    def test_unknown_attribute(self):
        s = base_schema()
        s["fields"]["beta.gain"]["defualt"] = 1.0
        self.expect_failure(s, "beta.gain", "unknown attribute 'defualt'")

    def test_names_only_on_u32(self):
        s = base_schema()
        s["fields"]["beta.gain"]["names"] = ["a", "b"]
        self.expect_failure(s, "beta.gain", "'names' is only allowed on a u32 field")

    def test_names_must_match_the_range(self):
        s = base_schema()
        s["fields"]["alpha.count"]["names"] = ["a", "b"]  # range [1, 100]
        self.expect_failure(s, "alpha.count", "with 2 names the range must be [0, 1], not [1, 100]")

    def test_names_must_be_identifiers_and_unique(self):
        for names, needle in ((["Cell", "emulator"], "value name 'Cell'"), (["a", "a"], "must be unique"), ([], "non-empty")):
            with self.subTest(names=names):
                s = base_schema()
                s["fields"]["alpha.mode"] = field("u32", "1", 0, max(len(names) - 1, 0), 0)
                s["fields"]["alpha.mode"]["names"] = names
                self.expect_failure(s, "alpha.mode", needle)

    def test_default_above_max(self):
        s = base_schema()
        s["fields"]["alpha.limit"]["default"] = 1001
        self.expect_failure(s, "alpha.limit", "default 1001 is outside [1, 1000]")

    def test_default_below_min(self):
        s = base_schema()
        s["fields"]["beta.gain"]["default"] = -0.5
        self.expect_failure(s, "beta.gain", "default -0.5 is outside [0, 50]")

    def test_bool_default_not_bool(self):
        s = base_schema()
        s["fields"]["beta.enable"]["default"] = 2
        self.expect_failure(s, "beta.enable", "default")

    def test_min_greater_than_max(self):
        s = base_schema()
        s["fields"]["beta.gain"].update({"min": 60.0, "default": 60.0})
        self.expect_failure(s, "beta.gain", "min 60 is greater than max 50")

    def test_non_integer_u32(self):
        for attr, value in (("default", 10.5), ("min", 0.5), ("max", 99.5), ("default", 10.0), ("max", "100")):
            with self.subTest(attr=attr, value=value):
                s = base_schema()
                s["fields"]["alpha.count"][attr] = value
                self.expect_failure(s, "alpha.count", attr, "must be an integer")

    def test_negative_u32(self):
        for attr in ("min", "default"):
            with self.subTest(attr=attr):
                s = base_schema()
                s["fields"]["alpha.count"].update({"min": -5, "default": 10})
                if attr == "default":
                    s["fields"]["alpha.count"].update({"min": 0, "default": -1})
                self.expect_failure(s, "alpha.count", "must not be negative")

    def test_u32_too_large(self):
        s = base_schema()
        s["fields"]["alpha.limit"]["max"] = 2**32
        self.expect_failure(s, "alpha.limit", "does not fit u32")

    def test_f64_not_finite(self):
        s = base_schema()
        text = dump_schema(s).replace("max = 50.0", "max = inf")
        self.expect_failure(text, "beta.gain", "must be finite")

    def test_rule_unknown_field(self):
        for side in ("lhs", "rhs"):
            with self.subTest(side=side):
                s = base_schema()
                s["rules"][0][side] = "alpha.no_such"
                self.expect_failure(s, "count_below_limit", side, "alpha.no_such")

    def test_rule_unknown_op(self):
        s = base_schema()
        s["rules"][1]["op"] = "=="
        self.expect_failure(s, "gain_scaled", "unknown op", "==")

    def test_rule_missing_attribute(self):
        s = base_schema()
        del s["rules"][1]["doc"]
        self.expect_failure(s, "gain_scaled", "missing attribute 'doc'")

    def test_rule_bad_scale(self):
        s = base_schema()
        s["rules"][1]["lhs_scale"] = "ten"
        self.expect_failure(s, "gain_scaled", "lhs_scale")

    def test_duplicate_rule_id(self):
        s = base_schema()
        s["rules"][1]["id"] = "count_below_limit"
        self.expect_failure(s, "count_below_limit", "duplicate rule id")

    def test_defaults_violate_rule(self):
        s = base_schema()
        s["fields"]["alpha.count"]["default"] = 100  # count < limit (100) fails
        self.expect_failure(s, "count_below_limit", "defaults violate")

    def test_missing_schema_version(self):
        s = base_schema()
        del s["schema_version"]
        self.expect_failure(s, "schema_version")

    def test_bad_key_name(self):
        s = base_schema()
        s["fields"]["alpha.class"] = s["fields"].pop("alpha.limit")
        s["rules"] = []
        self.expect_failure(s, "alpha.class", "C++")

    def test_toml_syntax_error(self):
        self.expect_failure(dump_schema(base_schema()) + "[alpha.count\n", "TOML syntax error")

    def test_duplicate_field_is_a_toml_error(self):
        text = dump_schema(base_schema())
        text += "\n[alpha.count]\n" + "\n".join(f"{k} = {toml_value(v)}" for k, v in field().items()) + "\n"
        self.expect_failure(text, "alpha.count")

    def test_all_problems_reported(self):
        s = base_schema()
        s["fields"]["alpha.count"]["type"] = "i32"
        s["fields"]["beta.gain"]["default"] = 99.0
        err = self.expect_failure(s, "alpha.count", "beta.gain")
        self.assertGreaterEqual(len(err.strip().splitlines()), 2)

    def test_missing_schema_file(self):
        result = run_generator(os.path.join(self.tmp, "nope.toml"), os.path.join(self.tmp, "out"))
        self.assertEqual(result.returncode, 1)
        self.assertIn("nope.toml", result.stderr)


class UsageTest(unittest.TestCase):
    def test_missing_arguments_exit_2(self):
        result = subprocess.run([PYTHON, GENERATOR, "--schema", SCHEMA], capture_output=True, text=True, check=False)
        self.assertEqual(result.returncode, 2)
        self.assertIn("usage", result.stderr)

    def test_unknown_argument_exit_2(self):
        result = subprocess.run([PYTHON, GENERATOR, "--bogus"], capture_output=True, text=True, check=False)
        self.assertEqual(result.returncode, 2)
        self.assertIn("usage:", result.stderr)
        with tempfile.TemporaryDirectory(prefix="gen_params_test.") as tmp:
            header, source = os.path.join(tmp, "params_generated.h"), os.path.join(tmp, "params_generated.cc")
            result = subprocess.run([PYTHON, GENERATOR, "--schema", SCHEMA, "--header", header, "--source", source,
                                     "--bogus"], capture_output=True, text=True, check=False)
            self.assertEqual(result.returncode, 2)
            self.assertIn("usage:", result.stderr)
            self.assertIn("--bogus", result.stderr)
            self.assertEqual(result.stdout, "")
            self.assertFalse(os.path.exists(header) or os.path.exists(source))

    def test_help_and_version_exit_0(self):
        result = subprocess.run([PYTHON, GENERATOR, "--help"], capture_output=True, text=True, check=False)
        self.assertEqual(result.returncode, 0)
        self.assertTrue(result.stdout.startswith("usage: gen_params.py"), result.stdout)
        self.assertIn("--version", result.stdout)
        gen = load_generator_module()
        schema = gen.load_schema(SCHEMA)
        result = subprocess.run([PYTHON, GENERATOR, "--version"], capture_output=True, text=True, check=False)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertRegex(result.stdout, r"^gen_params\.py \S+ \(parameter schema 0x"
                         + f"{gen.schema_hash(schema):08X} v{schema.version}" + r"\)\n$")


if __name__ == "__main__":
    unittest.main()
