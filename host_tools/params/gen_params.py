#!/usr/bin/python3
"""Generates the C++ parameter struct, tables and validator from config/params.toml.

Usage:
  gen_params.py --schema config/params.toml \
                --header OUT/cutbox/params_generated.h \
                --source OUT/params_generated.cc
  gen_params.py --help | --version

Contract:
  * The schema is checked completely before anything is written. Every problem is
    reported on stderr as "<schema>: <key>: <what is wrong>" and the exit code is 1;
    no output file is touched then.
  * Outputs are written only when their content changed (atomically, via a
    temporary file and rename), so an unchanged schema does not trigger rebuilds.
  * Exit codes: 0 success, 1 malformed schema or I/O error, 2 usage error.
  * The source includes the header as "cutbox/<header name>" when the header sits
    in a directory called cutbox, else as "<header name>".

Only the Python 3.11 standard library is used (tomllib).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import tomllib
import zlib
from dataclasses import dataclass
from typing import Any

U32_MAX = 0xFFFFFFFF
# Sub-codes are 0x1000 | field index and 0x2000 | rule index: indices must fit 12 bits.
MAX_INDEX = 0x0FFF

FIELD_ATTRS = ("type", "unit", "min", "max", "default", "source", "doc")
# Optional: names = ["cell", "emulator"] on a u32 field names its values 0..len-1
# (min must be 0 and max len - 1); sources may then give a value by its name.
FIELD_OPTIONAL = ("names",)
NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")
RULE_REQUIRED = ("id", "lhs", "op", "rhs", "doc")
RULE_OPTIONAL = ("lhs_scale", "rhs_scale")
TYPES = ("u32", "f64", "bool")
OPS = {"<": "kLt", "<=": "kLe", ">": "kGt", ">=": "kGe"}
CPP_TYPES = {"u32": "std::uint32_t", "f64": "double", "bool": "bool"}
CPP_PARAM_TYPES = {"u32": "ParamType::kU32", "f64": "ParamType::kF64", "bool": "ParamType::kBool"}

SECTION_RE = re.compile(r"^[a-z][a-z0-9_]*$")
KEY_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
RULE_ID_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

CPP_KEYWORDS = frozenset(
    """alignas alignof and and_eq asm auto bitand bitor bool break case catch char
    char8_t char16_t char32_t class compl concept const consteval constexpr constinit
    const_cast continue co_await co_return co_yield decltype default delete do double
    dynamic_cast else enum explicit export extern false float for friend goto if inline
    int long mutable namespace new noexcept not not_eq nullptr operator or or_eq private
    protected public register reinterpret_cast requires return short signed sizeof static
    static_assert static_cast struct switch template this thread_local throw true try
    typedef typeid typename union unsigned using virtual void volatile wchar_t while xor
    xor_eq""".split()
)
# Names the generated code itself uses inside namespace cutbox / struct Params.
RESERVED_TYPE_NAMES = frozenset(
    ["Params", "ParamType", "ParamInfo", "ParamOp", "ParamRule", "ParamError", "ParamErrors"]
)


class SchemaError(Exception):
    """Raised with the list of problems found in a schema."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


@dataclass(frozen=True)
class Field:
    section: str
    key: str
    type: str
    unit: str
    min: float
    max: float
    default: float  # bool: 0.0 / 1.0
    source: str
    doc: str
    names: tuple[str, ...] = ()

    @property
    def full_key(self) -> str:
        return f"{self.section}.{self.key}"


@dataclass(frozen=True)
class Rule:
    id: str
    lhs: int
    lhs_scale: float
    op: str
    rhs: int
    rhs_scale: float
    doc: str


# Constraint profiles (CONTROL_SPEC 8): profile 0 is the image's own fields, and
# PROFILE_SLOTS - 1 more slots each carry a 16-byte ASCII name and a value for
# every field of the schema's top-level `profile_fields`.
PROFILE_SLOTS = 4
PROFILE_NAME_SIZE = 16


@dataclass(frozen=True)
class Schema:
    version: int
    fields: list[Field]
    rules: list[Rule]
    profile_fields: tuple[int, ...] = ()  # field indices, in the order the schema lists them


# ---------------------------------------------------------------- CRC-32


def crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC: reflected, poly 0x04C11DB7, init and xorout 0xFFFFFFFF (zlib's crc32; check 0xCBF43926)."""
    return zlib.crc32(data) & 0xFFFFFFFF


def canonical_field(f: Field) -> str:
    """One field's line of the canonical text: key, type, unit, range, value names."""
    names = f":names={','.join(f.names)}" if f.names else ""
    return f"{f.full_key}:{f.type}:{f.unit}:{float(f.min)!r}:{float(f.max)!r}{names}\n"


def canonical_text(schema: Schema) -> str:
    """The text kParamSchemaHash is computed over (documented in the generated header)."""
    lines = [canonical_field(f) for f in schema.fields]
    for r in schema.rules:
        lhs = schema.fields[r.lhs].full_key
        rhs = schema.fields[r.rhs].full_key
        lines.append(f"rule:{r.id}:{lhs}:{r.lhs_scale!r}:{r.op}:{rhs}:{r.rhs_scale!r}\n")
    if schema.profile_fields:
        keys = ",".join(schema.fields[i].full_key for i in schema.profile_fields)
        lines.append(f"profiles:{PROFILE_SLOTS}:{PROFILE_NAME_SIZE}:{keys}\n")
    return "".join(lines)


def schema_hash(schema: Schema) -> int:
    return crc32(canonical_text(schema).encode("utf-8"))


# ---------------------------------------------------------------- schema checking


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return (isinstance(v, (int, float))) and not isinstance(v, bool)


def _has_control_chars(s: str) -> bool:
    return any(ord(ch) < 0x20 or ord(ch) == 0x7F for ch in s)


def camel(section: str) -> str:
    """Section name -> nested struct type name: loop -> Loop, e2e -> E2e, a_b -> AB."""
    return "".join(part[:1].upper() + part[1:] for part in section.split("_"))


def _fmt_num(v: float) -> str:
    """Number as written in messages: integers without a fraction."""
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return repr(v)


def _check_text(where: str, name: str, value: Any, problems: list[str], allow_empty: bool = False) -> str:
    if not isinstance(value, str):
        problems.append(f"{where}: '{name}' must be a string, got {type(value).__name__}")
        return ""
    if not allow_empty and not value.strip():
        problems.append(f"{where}: '{name}' must not be empty")
    if _has_control_chars(value):
        problems.append(f"{where}: '{name}' must be one line without control characters")
    return value


def _check_field(section: str, key: str, table: Any, problems: list[str]) -> Field | None:
    where = f"{section}.{key}"
    n_before = len(problems)
    if not KEY_RE.match(key) or "__" in key or key in CPP_KEYWORDS:
        problems.append(
            f"{where}: key '{key}' is not usable as a C++ member name "
            "(letters, digits, '_'; starts with a letter; no '__'; not a keyword)"
        )
    if key == camel(section):
        problems.append(f"{where}: key '{key}' collides with its section's struct type name")
    if not isinstance(table, dict):
        problems.append(f"{where}: must be a table [{where}] with {', '.join(FIELD_ATTRS)}")
        return None
    for attr in FIELD_ATTRS:
        if attr not in table:
            problems.append(f"{where}: missing attribute '{attr}'")
    for attr in table:
        if attr not in FIELD_ATTRS and attr not in FIELD_OPTIONAL:
            allowed = ", ".join(FIELD_ATTRS + FIELD_OPTIONAL)
            problems.append(f"{where}: unknown attribute '{attr}' (allowed: {allowed})")
    if len(problems) != n_before:
        return None

    ftype = table["type"]
    if ftype not in TYPES:
        problems.append(f"{where}: unknown type {ftype!r} (allowed: {', '.join(TYPES)})")
        return None
    unit = _check_text(where, "unit", table["unit"], problems)
    source = _check_text(where, "source", table["source"], problems)
    doc = _check_text(where, "doc", table["doc"], problems)

    values: dict[str, float] = {}
    for attr in ("min", "max", "default"):
        v = table[attr]
        if ftype == "u32":
            if not _is_int(v):
                problems.append(f"{where}: {attr} = {v!r} must be an integer for type u32")
            elif v < 0:
                problems.append(f"{where}: {attr} = {v} must not be negative for type u32")
            elif v > U32_MAX:
                problems.append(f"{where}: {attr} = {v} does not fit u32 (max {U32_MAX})")
            else:
                values[attr] = float(v)
        elif ftype == "f64":
            if not _is_number(v):
                problems.append(f"{where}: {attr} = {v!r} must be a number for type f64")
            elif not math.isfinite(v):
                problems.append(f"{where}: {attr} = {v!r} must be finite")
            elif _is_int(v) and float(v) != v:
                problems.append(f"{where}: {attr} = {v} is not exactly representable as a double")
            else:
                values[attr] = float(v)
        else:  # bool
            if attr == "default":
                if not isinstance(v, bool):
                    problems.append(f"{where}: default = {v!r} must be true or false for type bool")
                else:
                    values[attr] = 1.0 if v else 0.0
            else:
                want = 0 if attr == "min" else 1
                if not _is_int(v) or v != want:
                    problems.append(f"{where}: {attr} = {v!r} must be {want} for type bool")
                else:
                    values[attr] = float(v)
    names: tuple[str, ...] = ()
    if "names" in table:
        raw = table["names"]
        if ftype != "u32":
            problems.append(f"{where}: 'names' is only allowed on a u32 field")
        elif not isinstance(raw, list) or not raw:
            problems.append(f"{where}: names must be a non-empty array of strings")
        else:
            for n in raw:
                if not isinstance(n, str) or not NAME_RE.match(n):
                    problems.append(f"{where}: value name {n!r} must be lower snake case (a-z, 0-9, '_')")
            if len({n for n in raw if isinstance(n, str)}) != len(raw):
                problems.append(f"{where}: value names must be unique")
            names = tuple(n for n in raw if isinstance(n, str))
            if "min" in values and "max" in values and (values["min"] != 0.0 or values["max"] != len(raw) - 1):
                problems.append(
                    f"{where}: with {len(raw)} names the range must be [0, {len(raw) - 1}], "
                    f"not [{_fmt_num(values['min'])}, {_fmt_num(values['max'])}]"
                )
    if len(values) == 3:
        lo, hi, dflt = values["min"], values["max"], values["default"]
        if lo > hi:
            problems.append(f"{where}: min {_fmt_num(lo)} is greater than max {_fmt_num(hi)}")
        elif not lo <= dflt <= hi:
            problems.append(
                f"{where}: default {_fmt_num(dflt)} is outside [{_fmt_num(lo)}, {_fmt_num(hi)}]"
            )
    if len(problems) != n_before:
        return None
    return Field(section, key, ftype, unit, values["min"], values["max"], values["default"], source, doc, names)


def _check_rule(
    n: int, table: Any, index_of: dict[str, int], broken: set[str], problems: list[str]
) -> Rule | None:
    """index_of: the fields that passed their checks; broken: declared fields that did not
    (already reported, so a rule naming one is dropped without another message)."""
    if not isinstance(table, dict):
        problems.append(f"rule #{n + 1}: must be a [[rule]] table")
        return None
    rid = table.get("id")
    where = f"rule {rid}" if isinstance(rid, str) and rid else f"rule #{n + 1}"
    n_before = len(problems)
    for attr in RULE_REQUIRED:
        if attr not in table:
            problems.append(f"{where}: missing attribute '{attr}'")
    for attr in table:
        if attr not in RULE_REQUIRED and attr not in RULE_OPTIONAL:
            allowed = ", ".join(RULE_REQUIRED + RULE_OPTIONAL)
            problems.append(f"{where}: unknown attribute '{attr}' (allowed: {allowed})")
    if len(problems) != n_before:
        return None
    if not isinstance(rid, str) or not RULE_ID_RE.match(rid):
        problems.append(f"{where}: id {rid!r} must be an identifier (letters, digits, '_')")
    doc = _check_text(where, "doc", table["doc"], problems)
    op = table["op"]
    if op not in OPS:
        problems.append(f"{where}: unknown op {op!r} (allowed: {', '.join(OPS)})")
    sides: dict[str, int] = {}
    for side in ("lhs", "rhs"):
        name = table[side]
        if isinstance(name, str) and name in index_of:
            sides[side] = index_of[name]
        elif not (isinstance(name, str) and name in broken):
            problems.append(f"{where}: {side} {name!r} is not a field of the schema")
    scales: dict[str, float] = {}
    for attr in RULE_OPTIONAL:
        v = table.get(attr, 1.0)
        if not _is_number(v) or not math.isfinite(v):
            problems.append(f"{where}: {attr} = {v!r} must be a finite number")
        else:
            scales[attr] = float(v)
    if len(problems) != n_before or len(sides) != 2:
        return None
    return Rule(rid, sides["lhs"], scales["lhs_scale"], op, sides["rhs"], scales["rhs_scale"], doc)


def rule_holds(lhs: float, lhs_scale: float, op: str, rhs: float, rhs_scale: float) -> bool:
    """Same arithmetic as the generated validate(): IEEE doubles, NaN never holds."""
    a = lhs * lhs_scale
    b = rhs * rhs_scale
    if op == "<":
        return a < b
    if op == "<=":
        return a <= b
    if op == ">":
        return a > b
    return a >= b


def check_schema(doc: dict[str, Any]) -> Schema:
    """Checks a parsed TOML document; raises SchemaError listing every problem."""
    problems: list[str] = []
    version = doc.get("schema_version")
    if version is None:
        problems.append("schema_version: missing (top-level integer)")
    elif not _is_int(version) or not 0 <= version <= U32_MAX:
        problems.append(f"schema_version: {version!r} must be an integer in [0, {U32_MAX}]")

    fields: list[Field] = []
    declared: set[str] = set()
    seen_types: dict[str, str] = {}
    for section, body in doc.items():
        if section in ("schema_version", "rule", "profile_fields", "profiles"):
            continue
        if not isinstance(body, dict):
            problems.append(
                f"{section}: unknown top-level key (only schema_version, profile_fields, profiles, "
                "[section.key] tables and [[rule]])"
            )
            continue
        if not SECTION_RE.match(section) or "__" in section or section in CPP_KEYWORDS:
            problems.append(
                f"{section}: section name must be lower snake case (a-z, 0-9, '_'), no '__', not a keyword"
            )
            continue
        tname = camel(section)
        if tname in RESERVED_TYPE_NAMES:
            problems.append(f"{section}: section type name {tname} collides with a generated name")
            continue
        if tname in seen_types:
            problems.append(f"{section}: section type name {tname} collides with section {seen_types[tname]}")
            continue
        seen_types[tname] = section
        if not body:
            problems.append(f"{section}: section has no fields")
            continue
        for key, table in body.items():
            if not isinstance(table, dict):
                problems.append(
                    f"{section}.{key}: attribute outside a field table (write it under [{section}.<key>])"
                )
                continue
            declared.add(f"{section}.{key}")
            f = _check_field(section, key, table, problems)
            if f is not None:
                fields.append(f)
    if not fields and not problems:
        problems.append("schema: defines no fields")
    if len(fields) > MAX_INDEX + 1:
        problems.append(f"schema: {len(fields)} fields, at most {MAX_INDEX + 1} fit the sub-code")

    # Rules are checked even when some field failed, against the fields that passed; a
    # rule naming a field that failed its own check adds no message of its own.
    index_of = {f.full_key: i for i, f in enumerate(fields)}
    broken = declared - set(index_of)
    raw_rules = doc.get("rule", [])
    rules: list[Rule] = []
    if not isinstance(raw_rules, list):
        problems.append("rule: must be an array of tables, written [[rule]]")
        raw_rules = []
    seen_ids: set[str] = set()
    for n, table in enumerate(raw_rules):
        r = _check_rule(n, table, index_of, broken, problems)
        if r is None:
            continue
        if r.id in seen_ids:
            problems.append(f"rule {r.id}: duplicate rule id")
            continue
        seen_ids.add(r.id)
        rules.append(r)
    if len(raw_rules) > MAX_INDEX + 1:
        problems.append(f"rule: {len(raw_rules)} rules, at most {MAX_INDEX + 1} fit the sub-code")

    if not problems:
        for r in rules:
            lf, rf = fields[r.lhs], fields[r.rhs]
            if not rule_holds(lf.default, r.lhs_scale, r.op, rf.default, r.rhs_scale):
                problems.append(
                    f"rule {r.id}: the defaults violate it: {lf.full_key} ({_fmt_num(lf.default)}) "
                    f"* {r.lhs_scale!r} {r.op} {rf.full_key} ({_fmt_num(rf.default)}) * {r.rhs_scale!r}"
                )
    profile_fields: list[int] = []
    raw_pf = doc.get("profile_fields", [])
    if not isinstance(raw_pf, list) or not all(isinstance(k, str) for k in raw_pf):
        problems.append('profile_fields: must be an array of "section.key" strings')
        raw_pf = []
    for k in raw_pf:
        if k in broken:
            continue
        i = index_of.get(k)
        if i is None:
            problems.append(f"profile_fields: {k}: no such field")
        elif fields[i].type != "f64":
            problems.append(f"profile_fields: {k}: a profile field must be f64 (it is {fields[i].type})")
        elif i in profile_fields:
            problems.append(f"profile_fields: {k}: listed twice")
        else:
            profile_fields.append(i)
    if len(raw_pf) > 0x3F:
        problems.append(f"profile_fields: {len(raw_pf)} fields, at most 63 fit the sub-code (cutbox/profiles.h)")
    raw_profiles = doc.get("profiles", [])
    if not isinstance(raw_profiles, list) or not all(isinstance(k, str) for k in raw_profiles):
        problems.append("profiles: must be an array of file names (the default image's profile sources)")
    elif len(raw_profiles) > PROFILE_SLOTS - 1:
        problems.append(f"profiles: {len(raw_profiles)} sources, at most {PROFILE_SLOTS - 1} fit the image")
    elif raw_profiles and not raw_pf:
        problems.append("profiles: given without profile_fields")

    if problems:
        raise SchemaError(problems)
    assert isinstance(version, int)
    return Schema(version, fields, rules, tuple(profile_fields))


# ---------------------------------------------------------------- code generation


def cpp_string(s: str) -> str:
    """A C++ string literal for s: printable ASCII as is, everything else octal-escaped."""
    out = ['"']
    prev = ""
    for ch in s:
        if ch == "\\":
            out.append("\\\\")
        elif ch == '"':
            out.append('\\"')
        elif ch == "?" and prev == "?":
            out.append("\\?")  # never forms a trigraph
        elif 0x20 <= ord(ch) < 0x7F:
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode("utf-8"))
        prev = ch
    out.append('"')
    return "".join(out)


def cpp_double(v: float) -> str:
    """A double literal that round-trips (Python repr is the shortest such text)."""
    text = repr(float(v))
    if "e" not in text and "." not in text:
        text += ".0"
    return text


def cpp_value(f: Field, v: float) -> str:
    if f.type == "u32":
        return f"{int(v)}u"
    if f.type == "bool":
        return "true" if v != 0.0 else "false"
    return cpp_double(v)


def comment_text(s: str) -> str:
    return s.replace("\\", "/")  # a trailing backslash would continue the // comment


def _sections(schema: Schema) -> list[tuple[str, list[Field]]]:
    out: dict[str, list[Field]] = {}
    for f in schema.fields:
        out.setdefault(f.section, []).append(f)
    return list(out.items())


def _range_comment(f: Field) -> str:
    if f.type == "bool":
        return f"default {cpp_value(f, f.default)}"
    unit = "" if f.unit == "1" else f" {f.unit}"
    return f"[{_fmt_num(f.min)}, {_fmt_num(f.max)}]{unit}, default {_fmt_num(f.default)}"


def generate_header(schema: Schema, origin: str) -> str:
    h = schema_hash(schema)
    w = []
    w.append(f"// Generated from {origin} by host_tools/params/gen_params.py. Do not edit.")
    w.append("//")
    w.append("// The parameter set of the box: one nested struct per schema section, fields in")
    w.append("// schema order with the schema's key names; ranges, defaults and cross-field")
    w.append("// rules as tables; validate() checks a set against them. Firmware-safe: no heap,")
    w.append("// no exceptions, every function noexcept.")
    w.append("//")
    w.append("// kParamSchemaHash is CRC-32/ISO-HDLC (zlib crc32; check value 0xCBF43926 for")
    w.append("// \"123456789\") over the UTF-8 canonical text made of")
    w.append("//   for each field, in file order:  \"section.key:type:unit:min:max\\n\"")
    w.append("//     (min, max as Python's repr of a float; a field with value names appends")
    w.append("//     \":names=a,b\" before the newline)")
    w.append("//   then for each rule, in order:   \"rule:id:lhs:lhs_scale:op:rhs:rhs_scale\\n\"")
    w.append("//   then, when the schema names profile_fields: \"profiles:slots:name_size:k1,k2,...\\n\"")
    w.append("// where lhs/rhs are \"section.key\", op is as written (<, <=, >, >=) and the scales")
    w.append("// are printed as Python's repr of a float (\"1.0\", \"1000.0\"). It changes whenever")
    w.append("// the image layout (order, types, units), a range, a value name or a rule changes,")
    w.append("// not when a default or text changes.")
    w.append("#pragma once")
    w.append("")
    w.append("#include <array>")
    w.append("#include <cstddef>")
    w.append("#include <cstdint>")
    w.append("")
    w.append("namespace cutbox {")
    w.append("")
    w.append("/// Constraint profiles (CONTROL_SPEC 8): profile 0 is the image's own fields;")
    w.append("/// slots 1..kProfileSlots-1 each carry a name and a value for every field of")
    w.append("/// kProfileFields (the schema's profile_fields), in that order.")
    w.append(f"inline constexpr std::size_t kProfileSlots = {PROFILE_SLOTS};")
    w.append(f"inline constexpr std::size_t kProfileNameSize = {PROFILE_NAME_SIZE};")
    w.append(f"inline constexpr std::size_t kProfileFieldCount = {len(schema.profile_fields)};")
    w.append("")
    w.append("struct ParamProfile {")
    w.append("  /// ASCII, NUL-padded; all zero: the slot is empty.")
    w.append("  std::array<char, kProfileNameSize> name;")
    w.append("  std::array<double, kProfileFieldCount> value;")
    w.append("};")
    w.append("")
    w.append("struct Params {")
    for si, (section, fields) in enumerate(_sections(schema)):
        if si:
            w.append("")
        w.append(f"  struct {camel(section)} {{")
        for f in fields:
            w.append(f"    /// {comment_text(f.doc)}")
            w.append(f"    {CPP_TYPES[f.type]} {f.key};  ///< {comment_text(_range_comment(f))}")
        w.append(f"  }} {section};")
    w.append("")
    w.append("  /// Profiles 1..kProfileSlots-1 (profile_name(), apply_profile(): cutbox/profiles.h).")
    w.append("  std::array<ParamProfile, kProfileSlots - 1> profile;")
    w.append("};")
    w.append("")
    w.append("/// schema_version of the schema this code was generated from.")
    w.append(f"inline constexpr std::uint32_t kParamSchemaVersion = {schema.version}u;")
    w.append("/// CRC-32 of the canonical schema text (see the top of this file).")
    w.append(f"inline constexpr std::uint32_t kParamSchemaHash = 0x{h:08X}u;")
    w.append("/// Number of fields, i.e. of entries of kParamInfo; field indices are 0..kParamCount-1.")
    w.append(f"inline constexpr std::size_t kParamCount = {len(schema.fields)};")
    w.append("/// Number of cross-field rules, i.e. of entries of kParamRules.")
    w.append(f"inline constexpr std::size_t kParamRuleCount = {len(schema.rules)};")
    w.append("")
    w.append("enum class ParamType : std::uint8_t { kU32 = 0, kF64 = 1, kBool = 2 };")
    w.append("")
    w.append("/// One field: key is \"section.key\"; min/max/default_value as doubles (bool: 0/1).")
    w.append("struct ParamInfo {")
    w.append("  const char* key;")
    w.append("  const char* unit;")
    w.append("  ParamType type;")
    w.append("  double min;")
    w.append("  double max;")
    w.append("  double default_value;")
    w.append("  const char* source;")
    w.append("  const char* doc;")
    w.append("  /// u32 fields with value names: names[v] names value v (v < name_count); else null.")
    w.append("  const char* const* names;")
    w.append("  std::size_t name_count;")
    w.append("};")
    w.append("")
    w.append("/// Field table, in schema (= struct = image) order.")
    w.append("extern const std::array<ParamInfo, kParamCount> kParamInfo;")
    w.append("")
    w.append("/// The fields a profile sets: indices into kParamInfo, in the profile's value order.")
    w.append("extern const std::array<std::uint16_t, kProfileFieldCount> kProfileFields;")
    w.append("")
    w.append("enum class ParamOp : std::uint8_t { kLt, kLe, kGt, kGe };")
    w.append("")
    w.append("/// Cross-field rule: holds when value(lhs) * lhs_scale  op  value(rhs) * rhs_scale,")
    w.append("/// computed in double. lhs/rhs are field indices into kParamInfo.")
    w.append("struct ParamRule {")
    w.append("  const char* id;")
    w.append("  std::uint16_t lhs;")
    w.append("  double lhs_scale;")
    w.append("  ParamOp op;")
    w.append("  std::uint16_t rhs;")
    w.append("  double rhs_scale;")
    w.append("  const char* doc;")
    w.append("};")
    w.append("")
    w.append("/// Rule table, in schema order.")
    w.append("extern const std::array<ParamRule, kParamRuleCount> kParamRules;")
    w.append("")
    w.append("/// Every field at its schema default. The result passes validate().")
    w.append("Params default_params() noexcept;")
    w.append("")
    w.append("/// Field `index` as a double (bool -> 0 or 1); NaN when index >= kParamCount.")
    w.append("double param_get(const Params& p, std::size_t index) noexcept;")
    w.append("")
    w.append("/// Sets field `index` from a double. Returns false (and leaves p unchanged) when index is")
    w.append("/// out of range, or the value is not representable in the field's type (u32: not an")
    w.append("/// integer or outside [0, 2^32-1]; bool: not 0 or 1). f64 fields take any value, NaN and")
    w.append("/// infinities included. Ranges are not checked here: that is validate()'s job.")
    w.append("bool param_set(Params& p, std::size_t index, double value) noexcept;")
    w.append("")
    w.append("/// Field index for \"section.key\", or kParamCount when unknown (or key is null).")
    w.append("std::size_t param_index(const char* key) noexcept;")
    w.append("")
    w.append("/// Name of value `value` of field `index` (a field with value names), or null when the")
    w.append("/// field has no names or the value has none.")
    w.append("const char* param_value_name(std::size_t index, double value) noexcept;")
    w.append("")
    w.append("/// Value of the name `name` of field `index`, or NaN when the field has no such name.")
    w.append("double param_name_value(std::size_t index, const char* name) noexcept;")
    w.append("")
    w.append("struct ParamError {")
    w.append("  enum class Kind : std::uint8_t { kNotFinite = 1, kBelowMin = 2, kAboveMax = 3, kRule = 4 };")
    w.append("  Kind kind;")
    w.append("  std::uint16_t index;  ///< field index, or rule index for kRule")
    w.append("};")
    w.append("")
    w.append("struct ParamErrors {")
    w.append("  std::array<ParamError, kParamCount + kParamRuleCount> items;  ///< items[0..count) are valid")
    w.append("  std::size_t count;")
    w.append("};")
    w.append("")
    w.append("/// Every field out of its range (each once: not finite, below min or above max, in field")
    w.append("/// order), then every violated rule (in rule order). count == 0 means valid. NaN is never")
    w.append("/// in range. A rule whose lhs or rhs field already has an error is not evaluated (it would")
    w.append("/// only repeat that error), so the first error always names the root cause.")
    w.append("ParamErrors validate(const Params& p) noexcept;")
    w.append("")
    w.append("/// Sub-code for FAULT(PARAM_INVALID) reporting the first error: 0x1000 | field index for a")
    w.append("/// range/finite error, 0x2000 | rule index for a rule; 0 when there is none.")
    w.append("std::uint16_t param_error_subcode(const ParamErrors& e) noexcept;")
    w.append("")
    w.append("}  // namespace cutbox")
    w.append("")
    return "\n".join(w)


def generate_source(schema: Schema, origin: str, include: str) -> str:
    w = []
    w.append(f"// Generated from {origin} by host_tools/params/gen_params.py. Do not edit.")
    w.append(f'#include "{include}"')
    w.append("")
    w.append("#include <cmath>")
    w.append("#include <cstring>")
    w.append("#include <limits>")
    w.append("")
    w.append("namespace cutbox {")
    w.append("")
    w.append("static_assert(kParamCount <= 0x1000u, \"field index must fit the 12-bit sub-code\");")
    w.append("static_assert(kParamRuleCount <= 0x1000u, \"rule index must fit the 12-bit sub-code\");")
    w.append("")
    named = [(i, f) for i, f in enumerate(schema.fields) if f.names]
    if named:
        w.append("namespace {")
        w.append("")
        for i, f in named:
            w.append(f"// Value names of {f.full_key}.")
            names = ", ".join(cpp_string(n) for n in f.names)
            w.append(f"constexpr const char* kNames{i}[] = {{{names}}};")
        w.append("")
        w.append("}  // namespace")
        w.append("")
    w.append("const std::array<ParamInfo, kParamCount> kParamInfo{{")
    for i, f in enumerate(schema.fields):
        names = f"kNames{i}, {len(f.names)}" if f.names else "nullptr, 0"
        w.append(
            f"    {{{cpp_string(f.full_key)}, {cpp_string(f.unit)}, {CPP_PARAM_TYPES[f.type]}, "
            f"{cpp_double(f.min)}, {cpp_double(f.max)}, {cpp_double(f.default)}, "
            f"{cpp_string(f.source)}, {cpp_string(f.doc)}, {names}}},"
        )
    w.append("}};")
    w.append("")
    if schema.rules:
        w.append("const std::array<ParamRule, kParamRuleCount> kParamRules{{")
        for r in schema.rules:
            w.append(
                f"    {{{cpp_string(r.id)}, {r.lhs} /* {schema.fields[r.lhs].full_key} */, "
                f"{cpp_double(r.lhs_scale)}, ParamOp::{OPS[r.op]}, "
                f"{r.rhs} /* {schema.fields[r.rhs].full_key} */, {cpp_double(r.rhs_scale)}, "
                f"{cpp_string(r.doc)}}},"
            )
        w.append("}};")
    else:
        w.append("const std::array<ParamRule, kParamRuleCount> kParamRules{};")
    w.append("")
    w.append("const std::array<std::uint16_t, kProfileFieldCount> kProfileFields{{")
    for i in schema.profile_fields:
        w.append(f"    {i},  // {schema.fields[i].full_key}")
    w.append("}};")
    w.append("")
    w.append("Params default_params() noexcept {")
    w.append("  Params p{};")
    for f in schema.fields:
        w.append(f"  p.{f.section}.{f.key} = {cpp_value(f, f.default)};")
    w.append("  return p;")
    w.append("}")
    w.append("")
    w.append("double param_get(const Params& p, std::size_t index) noexcept {")
    w.append("  switch (index) {")
    for i, f in enumerate(schema.fields):
        member = f"p.{f.section}.{f.key}"
        if f.type == "u32":
            expr = f"static_cast<double>({member})"
        elif f.type == "bool":
            expr = f"{member} ? 1.0 : 0.0"
        else:
            expr = member
        w.append(f"    case {i}:  // {f.full_key}")
        w.append(f"      return {expr};")
    w.append("    default:")
    w.append("      return std::numeric_limits<double>::quiet_NaN();")
    w.append("  }")
    w.append("}")
    w.append("")
    w.append("namespace {")
    w.append("")
    w.append("// True when v is an integer in [0, 2^32-1] (false for NaN and infinities).")
    w.append("bool fits_u32(double v) noexcept {")
    w.append("  return v >= 0.0 && v <= 4294967295.0 && std::trunc(v) == v;")
    w.append("}")
    w.append("")
    w.append("// True when v is exactly 0 or 1.")
    w.append("bool fits_bool(double v) noexcept { return v == 0.0 || v == 1.0; }")
    w.append("")
    w.append("// Whether a op b holds; false whenever a or b is NaN.")
    w.append("bool compare(double a, ParamOp op, double b) noexcept {")
    w.append("  switch (op) {")
    w.append("    case ParamOp::kLt:")
    w.append("      return a < b;")
    w.append("    case ParamOp::kLe:")
    w.append("      return a <= b;")
    w.append("    case ParamOp::kGt:")
    w.append("      return a > b;")
    w.append("    case ParamOp::kGe:")
    w.append("      return a >= b;")
    w.append("  }")
    w.append("  return false;  // not a ParamOp value")
    w.append("}")
    w.append("")
    w.append("void push(ParamErrors& e, ParamError::Kind kind, std::size_t index) noexcept {")
    w.append("  if (e.count < e.items.size()) {")
    w.append("    e.items[e.count] = ParamError{kind, static_cast<std::uint16_t>(index)};")
    w.append("    ++e.count;")
    w.append("  }")
    w.append("}")
    w.append("")
    w.append("}  // namespace")
    w.append("")
    w.append("// The signature is the header's contract; -Wconversion catches swapped arguments.")
    w.append("// NOLINTNEXTLINE(bugprone-easily-swappable-parameters)")
    w.append("bool param_set(Params& p, std::size_t index, double value) noexcept {")
    w.append("  switch (index) {")
    for i, f in enumerate(schema.fields):
        member = f"p.{f.section}.{f.key}"
        w.append(f"    case {i}:  // {f.full_key}")
        if f.type == "u32":
            w.append("      if (!fits_u32(value)) {")
            w.append("        return false;")
            w.append("      }")
            w.append(f"      {member} = static_cast<std::uint32_t>(value);")
        elif f.type == "bool":
            w.append("      if (!fits_bool(value)) {")
            w.append("        return false;")
            w.append("      }")
            w.append(f"      {member} = (value == 1.0);")
        else:
            w.append(f"      {member} = value;")
        w.append("      return true;")
    w.append("    default:")
    w.append("      return false;")
    w.append("  }")
    w.append("}")
    w.append("")
    w.append("std::size_t param_index(const char* key) noexcept {")
    w.append("  if (key == nullptr) {")
    w.append("    return kParamCount;")
    w.append("  }")
    w.append("  for (std::size_t i = 0; i < kParamCount; ++i) {")
    w.append("    if (std::strcmp(kParamInfo[i].key, key) == 0) {")
    w.append("      return i;")
    w.append("    }")
    w.append("  }")
    w.append("  return kParamCount;")
    w.append("}")
    w.append("")
    w.append("const char* param_value_name(std::size_t index, double value) noexcept {")
    w.append("  if (index >= kParamCount || kParamInfo[index].names == nullptr) {")
    w.append("    return nullptr;")
    w.append("  }")
    w.append("  const ParamInfo& info = kParamInfo[index];")
    w.append("  for (std::size_t v = 0; v < info.name_count; ++v) {")
    w.append("    if (static_cast<double>(v) == value) {")
    w.append("      return info.names[v];")
    w.append("    }")
    w.append("  }")
    w.append("  return nullptr;")
    w.append("}")
    w.append("")
    w.append("double param_name_value(std::size_t index, const char* name) noexcept {")
    w.append("  if (index < kParamCount && name != nullptr && kParamInfo[index].names != nullptr) {")
    w.append("    const ParamInfo& info = kParamInfo[index];")
    w.append("    for (std::size_t v = 0; v < info.name_count; ++v) {")
    w.append("      if (std::strcmp(info.names[v], name) == 0) {")
    w.append("        return static_cast<double>(v);")
    w.append("      }")
    w.append("    }")
    w.append("  }")
    w.append("  return std::numeric_limits<double>::quiet_NaN();")
    w.append("}")
    w.append("")
    w.append("ParamErrors validate(const Params& p) noexcept {")
    w.append("  ParamErrors e{};")
    w.append("  std::array<bool, kParamCount> bad{};")
    w.append("  for (std::size_t i = 0; i < kParamCount; ++i) {")
    w.append("    const double v = param_get(p, i);")
    w.append("    const ParamInfo& info = kParamInfo[i];")
    w.append("    if (!std::isfinite(v)) {")
    w.append("      push(e, ParamError::Kind::kNotFinite, i);")
    w.append("    } else if (v < info.min) {")
    w.append("      push(e, ParamError::Kind::kBelowMin, i);")
    w.append("    } else if (v > info.max) {")
    w.append("      push(e, ParamError::Kind::kAboveMax, i);")
    w.append("    } else {")
    w.append("      continue;")
    w.append("    }")
    w.append("    bad[i] = true;")
    w.append("  }")
    w.append("  std::size_t next_rule = 0;")
    w.append("  for (const ParamRule& rule : kParamRules) {")
    w.append("    const std::size_t r = next_rule++;")
    w.append("    if (bad[rule.lhs] || bad[rule.rhs]) {")
    w.append("      continue;")
    w.append("    }")
    w.append("    const double a = param_get(p, rule.lhs) * rule.lhs_scale;")
    w.append("    const double b = param_get(p, rule.rhs) * rule.rhs_scale;")
    w.append("    if (!compare(a, rule.op, b)) {")
    w.append("      push(e, ParamError::Kind::kRule, r);")
    w.append("    }")
    w.append("  }")
    w.append("  return e;")
    w.append("}")
    w.append("")
    w.append("std::uint16_t param_error_subcode(const ParamErrors& e) noexcept {")
    w.append("  if (e.count == 0) {")
    w.append("    return 0;")
    w.append("  }")
    w.append("  const ParamError& first = e.items[0];")
    w.append("  const unsigned index = first.index & 0x0FFFu;")
    w.append("  const unsigned base = (first.kind == ParamError::Kind::kRule) ? 0x2000u : 0x1000u;")
    w.append("  return static_cast<std::uint16_t>(base | index);")
    w.append("}")
    w.append("")
    w.append("}  // namespace cutbox")
    w.append("")
    return "\n".join(w)


# ---------------------------------------------------------------- driver


def _origin(schema_path: str) -> str:
    """How the header names its schema: relative to the repository when inside it."""
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    rel = os.path.relpath(os.path.abspath(schema_path), repo)
    if rel.startswith(".."):
        return os.path.basename(schema_path)
    return rel.replace(os.sep, "/")


def _include_name(header_path: str) -> str:
    name = os.path.basename(header_path)
    parent = os.path.basename(os.path.dirname(os.path.abspath(header_path)))
    return f"cutbox/{name}" if parent == "cutbox" else name


def write_if_changed(path: str, text: str) -> bool:
    """Writes text to path unless it already holds exactly that. Returns True when written."""
    data = text.encode("utf-8")
    try:
        with open(path, "rb") as fh:
            if fh.read() == data:
                return False
    except FileNotFoundError:
        pass
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".gen_params.", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return True


def load_schema(path: str) -> Schema:
    """Reads and checks a schema file; raises SchemaError (also for I/O and TOML syntax)."""
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise SchemaError([f"cannot read schema: {exc.strerror}"]) from exc
    except tomllib.TOMLDecodeError as exc:
        # tomllib names keys as tuples, ('loop', 'period_us'): show them as loop.period_us.
        text = re.sub(
            r"\(('[^']*'(?:, '[^']*')*),?\)",
            lambda m: ".".join(part.strip("'") for part in m.group(1).split(", ")),
            str(exc),
        )
        raise SchemaError([f"TOML syntax error: {text}"]) from exc
    return check_schema(doc)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False,
        prog="gen_params.py", description="Generate the C++ parameter struct from params.toml."
    )
    parser.add_argument("--schema", required=True, help="path of params.toml")
    parser.add_argument("--header", required=True, help="output header, e.g. OUT/cutbox/params_generated.h")
    parser.add_argument("--source", required=True, help="output source, e.g. OUT/params_generated.cc")
    # --version as every cutbox tool prints it (host_tools/support/cutbox_version.py).
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.realpath(__file__))), "support"))
    import cutbox_version  # pylint: disable=import-outside-toplevel

    cutbox_version.add_version_argument(parser)
    args = parser.parse_args(argv)  # --help, --version: exit 0; a usage error: exit 2

    try:
        schema = load_schema(args.schema)
    except SchemaError as exc:
        for problem in exc.problems:
            print(f"gen_params.py: {args.schema}: {problem}", file=sys.stderr)
        return 1

    origin = _origin(args.schema)
    header = generate_header(schema, origin)
    source = generate_source(schema, origin, _include_name(args.header))
    try:
        write_if_changed(args.header, header)
        write_if_changed(args.source, source)
    except OSError as exc:
        print(f"gen_params.py: cannot write output: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
