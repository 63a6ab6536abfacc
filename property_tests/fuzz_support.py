"""What the parser fuzz suites share: the check that a bad input gives the documented one-line
error and nothing else, and strategies that damage a valid file.

Each suite starts from a valid file and draws one damage:

* bytes: truncated at a drawn byte, bytes inserted or changed at a drawn place, the text in
  another encoding (latin-1, cp1252, UTF-16, UTF-32, a UTF-8 BOM), random bytes, empty;
* JSON: a drawn field replaced by a value of another type, NaN / inf, a huge number, a huge
  string, a deeply nested list;
* TOML / YAML / line formats: a drawn line's value (or a drawn token) replaced by a drawn
  literal of the format (dates, inline tables, ``nan``, 64-bit limits, NUL bytes...).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

from hetnav.errors import HetnavError

__all__ = [
    "HUGE_INT_DIGITS",
    "awkward_json",
    "bad_json_values",
    "byte_damage",
    "expect_user_error",
    "json_field_damage",
    "line_value_damage",
    "toml_text",
    "token_damage",
]

#: more digits than Python's int/str conversion limit (4300)
HUGE_INT_DIGITS = 5000
_RAW = {
    "__HUGE_INT__": "9" * HUGE_INT_DIGITS,  # beyond int() of a string
    "__BIG_INT__": "1" + "0" * 400,  # an int, but beyond float()
    "__DEEP_LIST__": "[" * 5000 + "]" * 5000,  # beyond the recursion limit
    "__BIG_EXP__": "1e999999",  # inf
}
ENCODINGS = ("latin-1", "cp1252", "utf-16", "utf-16-be", "utf-32", "utf-8-sig")


def expect_user_error(
    call: Callable[[], Any],
    cls: type[HetnavError],
    path: Path | str | tuple[Path | str, ...],
    *needles: str,
) -> BaseException | None:
    """Run ``call``. It may succeed (the damage left a valid input: returns None); if it
    raises, the exception must be ``cls``, its message one line naming ``path`` (or one of a
    tuple of paths: a file and the files it names) and each of ``needles``. Anything else
    (KeyError, TypeError, UnicodeDecodeError, numpy's errors, a warning turned error,
    RecursionError...) fails the test."""
    try:
        call()
    except cls as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "\r" not in msg, f"not one line: {msg!r}"
        paths = path if isinstance(path, tuple) else (path,)
        # a path with a line break in its name reads folded, as one line must
        named = [str(HetnavError(str(p))) for p in paths]
        assert any(n in msg for n in named), f"does not name {path}: {msg!r}"
        for n in needles:
            assert n in msg, f"does not name {n!r}: {msg!r}"
        return exc
    except Exception as exc:  # the contract: nothing but cls may escape
        raise AssertionError(
            f"{type(exc).__name__} escaped instead of {cls.__name__}: {exc!r}"
        ) from exc
    return None


# -- bytes ------------------------------------------------------------------------------------
def byte_damage(valid: bytes) -> st.SearchStrategy[bytes]:
    """``valid`` damaged at the byte level (see the module docstring)."""
    n = len(valid)
    try:
        text = valid.decode("utf-8")
    except UnicodeDecodeError:  # a binary format: its bytes as latin-1 text
        text = valid.decode("latin-1")

    def insert(t: tuple[int, bytes]) -> bytes:
        return valid[: t[0]] + t[1] + valid[t[0] :]

    def change(t: tuple[int, int]) -> bytes:
        return valid[: t[0]] + bytes([t[1]]) + valid[t[0] + 1 :]

    return st.one_of(
        st.integers(0, n - 1).map(lambda i: valid[:i]),
        st.tuples(st.integers(0, n), st.binary(min_size=1, max_size=16)).map(insert),
        st.tuples(st.integers(0, n - 1), st.integers(0, 255)).map(change),
        st.sampled_from(ENCODINGS).map(lambda enc: ("\u00e9" + text).encode(enc)),
        st.binary(max_size=300),
        st.just(b""),
        st.just(b"\xef\xbb\xbf" + valid),
    )


# -- JSON -------------------------------------------------------------------------------------
def bad_json_values() -> st.SearchStrategy[Any]:
    """Values of every JSON type and the awkward numbers (placeholders of :data:`_RAW` are
    written out raw by :func:`dump_json`)."""
    return st.one_of(
        st.sampled_from(
            [None, True, False, "", "x", [], {}, [[]], {"a": 1}, [1, "a"], 0, -1, 2**63, 10**30]
        ),
        st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324]),
        st.sampled_from(sorted(_RAW)),
        st.integers(),
        st.floats(),
        st.text(max_size=12),
        st.just("x" * 5000),
    )


def dump_json(doc: Any) -> str:
    text = json.dumps(doc, allow_nan=True)
    for key, raw in _RAW.items():
        text = text.replace(json.dumps(key), raw)
    return text


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):  # the first few entries of a long list are enough
            out += _paths(v, (*prefix, i))
    return out


def _replace(doc: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(doc, dict):
        return {k: (_replace(v, rest, value) if k == head else v) for k, v in doc.items()}
    return [(_replace(v, rest, value) if i == head else v) for i, v in enumerate(doc)]


def _last_key(path: tuple) -> str:
    return next((str(k) for k in reversed(path) if isinstance(k, str)), "")


def awkward_json(doc: Any, path: tuple) -> list[str]:
    """Whole files and ``doc`` with the value at ``path`` replaced, for the values a drawn
    damage may miss: huge and deep numbers and lists, NaN, a BOM, JSON that is not an object."""
    whole = ["{", "null", "[]", '"x"', "\ufeff{}", "NaN", *_RAW.values()]
    return (
        whole
        + [dump_json(_replace(doc, path, key)) for key in _RAW]
        + [dump_json(_replace(doc, path, v)) for v in (None, "x", [], {}, True, math.nan, math.inf)]
    )


@st.composite
def json_field_damage(draw, doc: Any) -> tuple[str, str, bool]:
    """``(text, key, typed)``: ``doc`` with one drawn field replaced, as JSON text; ``key`` is
    the name of the (innermost named) field replaced; ``typed`` is True when the new value is
    not a number, so an error must name that field (a number may be refused elsewhere, e.g. a
    goal outside a shrunk extent)."""
    paths = _paths(doc)
    path = draw(st.sampled_from(paths))
    value = draw(bad_json_values())
    if isinstance(value, str) and value in _RAW:
        typed = False  # raw numbers and nesting: refused where the JSON is parsed
    else:
        typed = isinstance(value, bool) or not isinstance(value, int | float)
    return dump_json(_replace(doc, path, value)), _last_key(path), typed


# -- TOML / YAML / line formats ---------------------------------------------------------------
TOML_LITERALS = (
    "nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "-9223372036854775808",
    "9223372036854775808",
    "1e308",
    "-1",
    "0",
    "0.5",
    '"x"',
    '""',
    '"\\u0000"',
    "true",
    "[]",
    "[1, 'a']",
    "[[1], [2]]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
    "1979-05-27",
    "07:32:00",
    "'../../etc/passwd'",
    "'/etc/passwd'",
    "=",
    '"unterminated',
)
YAML_LITERALS = (
    ".nan",
    ".inf",
    "-.inf",
    "~",
    "null",
    "[]",
    "{}",
    "yes",
    '"x"',
    "''",
    '"\\0"',
    "9" * 500,
    "-" + "9" * 500,
    "1.0e+400",
    "2001-12-14",
    "!!binary aGk=",
    "!!python/object/apply:os.system ['true']",
    "!!python/name:os.system",
    "&a [*a]",
    "[1, [2, [3]]]",
    "{a: 1}",
    "*undefined",
    "'../../etc/passwd'",
    "/etc/passwd",
    "- 1",
    ": :",
)


@st.composite
def line_value_damage(draw, text: str, sep: str, literals: tuple[str, ...]) -> tuple[str, str]:
    """``(text, key)``: the value of a drawn ``key SEP value`` line replaced by a drawn
    literal (or any drawn text)."""
    lines = text.splitlines()
    pat = re.compile(rf"^(\s*)([A-Za-z_][\w.-]*)\s*{re.escape(sep)}\s*(.*)$")
    idx = [i for i, ln in enumerate(lines) if pat.match(ln)]
    i = draw(st.sampled_from(idx))
    m = pat.match(lines[i])
    assert m is not None
    value = draw(st.one_of(st.sampled_from(literals), st.text(max_size=10)))
    lines[i] = f"{m.group(1)}{m.group(2)} {sep} {value}".replace("\n", " ").replace("\r", " ")
    return "\n".join(lines) + "\n", m.group(2)


WORDS = ("nan", "inf", "-inf", "1e999", "-1", "0", "x", "", "1" * 400, "0x10", "1,5", "\t")


@st.composite
def token_damage(draw, text: str) -> tuple[str, int]:
    """``(text, lineno)``: one whitespace-separated token of a drawn non-empty line replaced
    (by an awkward word or any drawn text), dropped or doubled."""
    lines = text.splitlines()
    idx = [i for i, ln in enumerate(lines) if ln.split()]
    i = draw(st.sampled_from(idx))
    tok = lines[i].split(" ")
    j = draw(st.integers(0, len(tok) - 1))
    how = draw(st.sampled_from(["replace", "drop", "double"]))
    if how == "replace":
        tok[j] = draw(st.one_of(st.sampled_from(WORDS), st.text(max_size=6)))
    elif how == "drop":
        del tok[j]
    else:
        tok.insert(j, tok[j])
    lines[i] = " ".join(tok).replace("\n", " ").replace("\r", " ")
    return "\n".join(lines) + "\n", i + 1


def toml_text(data: dict[str, Any]) -> str:
    """A TOML document of nested dicts of scalars and lists (enough for the configs)."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            if math.isnan(v):
                return "nan"
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise TypeError(type(v))

    top = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    out = list(top)
    for k, v in data.items():
        if isinstance(v, dict):
            out.append(f"\n[{k}]")
            out += [f"{kk} = {value(vv)}" for kk, vv in v.items() if not isinstance(vv, dict)]
    return "\n".join(out) + "\n"
