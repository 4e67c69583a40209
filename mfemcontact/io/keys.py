"""Key specifications of the scene fields: type, unit, default, allowed range, documentation.

Every field of a scene section is declared with :func:`_spec`; its :class:`KeySpec` turns
a value from a TOML file or the command line into the field's type (:func:`_coerce`), or
raises the one ``InputError`` that names the field, the value and what is allowed.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import field
from typing import Any, Callable, Mapping, NamedTuple

from ..errors import InputError
from .toml_text import _toml_value


# --------------------------------------------------------------------------- intervals


class Interval:
    """A closed/open interval written as text, e.g. ``"(0, inf)"``, ``"[1, 3]"``."""

    _RE = re.compile(r"^([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])$")

    def __init__(self, text: str):
        m = self._RE.match(text)
        if not m:
            raise ValueError(f"bad interval {text!r}")
        self.text = text
        self.lo_closed = m.group(1) == "["
        self.hi_closed = m.group(4) == "]"
        self.lo = float(m.group(2))
        self.hi = float(m.group(3))

    def __contains__(self, x: float) -> bool:
        if x < self.lo or (x == self.lo and not self.lo_closed):
            return False
        if x > self.hi or (x == self.hi and not self.hi_closed):
            return False
        return True

    def __str__(self) -> str:
        return self.text


# --------------------------------------------------------------------------- key specs


class KeySpec(NamedTuple):
    """Description of one TOML key: type, default, documentation and check."""

    section: str
    name: str
    type: str                       # float | int | bool | str | floats | vec3 | strs | table
    default: Any
    doc: str
    unit: str = "-"
    interval: Interval | None = None
    choices: tuple[str, ...] | None = None
    used: Callable[["Scene"], bool] | None = None
    default_doc: str | None = None  # for defaults that depend on other fields

    @property
    def key(self) -> str:
        return f"{self.section}.{self.name}"

    def allowed(self) -> str:
        """Human-readable allowed values."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        base = {
            "float": "a number",
            "int": "an integer",
            "bool": "true or false",
            "str": "a string",
            "floats": "a list of numbers",
            "vec3": "a list of 3 numbers",
            "strs": "a list of strings",
            "table": "a table of name = number",
        }[self.type]
        if self.interval is not None:
            each = " each" if self.type in ("floats", "vec3") else ""
            base += f"{each} in {self.interval}"
        if self.unit not in ("-", ""):
            base += f" [{self.unit}]"
        return base

    def default_text(self) -> str:
        if self.default_doc is not None:
            return self.default_doc
        return _toml_value(self.default)


_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
               list: "a list", tuple: "a list", dict: "a table"}


def _type_name(v) -> str:
    return _TYPE_NAMES.get(type(v), type(v).__name__)


def _spec(default, doc, unit="-", *, type="float", interval=None, choices=None, used=None,
          default_doc=None):
    """Dataclass field carrying a KeySpec (section filled in by ``_register``)."""
    if isinstance(default, list):
        default = tuple(default)
    md = dict(type=type, doc=doc, unit=unit,
              interval=Interval(interval) if interval else None,
              choices=tuple(choices) if choices else None, used=used, default_doc=default_doc)
    return field(default=default, metadata={"spec": md})


def _suggest(word, candidates) -> str:
    if not isinstance(word, str):
        return ""
    low = {c.lower(): c for c in candidates}
    m = difflib.get_close_matches(word.lower(), list(low), n=1, cutoff=0.6)
    return f" (did you mean {low[m[0]]!r}?)" if m else ""


def _as_float(key: str, v, allowed: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(key, v, f"expected {allowed}, got {_type_name(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise InputError(key, v, f"expected {allowed}; the number is too large") from None
    if not math.isfinite(x):
        raise InputError(key, v, f"expected {allowed}; must be finite")
    return x


def _coerce(spec: KeySpec, v):
    """Check the type, range and choices of one value; return it normalised."""
    key, allowed = spec.key, spec.allowed()
    t = spec.type
    if t == "bool":
        if not isinstance(v, bool):
            raise InputError(key, v, f"expected true or false, got {_type_name(v)}")
        return v
    if t == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(key, v, f"expected {allowed}, got {_type_name(v)}")
        if spec.interval is not None and v not in spec.interval:
            raise InputError(key, v, f"out of range: expected {allowed}")
        return v
    if t == "float":
        x = _as_float(key, v, allowed)
        if spec.interval is not None and x not in spec.interval:
            raise InputError(key, v, f"out of range: expected {allowed}")
        return x
    if t == "str":
        if not isinstance(v, str):
            raise InputError(key, v, f"expected {allowed}, got {_type_name(v)}")
        try:
            v.encode("utf-8")
        except UnicodeEncodeError:
            raise InputError(key, v, "expected a valid unicode string") from None
        if spec.choices is not None and v not in spec.choices:
            raise InputError(key, v, f"expected {allowed}{_suggest(v, spec.choices)}")
        return v
    if t in ("floats", "vec3"):
        if not isinstance(v, (list, tuple)):
            raise InputError(key, v, f"expected {allowed}, got {_type_name(v)}")
        if t == "vec3" and len(v) != 3:
            raise InputError(key, v, f"expected {allowed}, got {len(v)} entries")
        out = []
        for i, item in enumerate(v):
            x = _as_float(f"{key}[{i}]", item, allowed)
            if spec.interval is not None and x not in spec.interval:
                raise InputError(f"{key}[{i}]", item, f"out of range: expected {allowed}")
            out.append(x)
        return tuple(out)
    if t == "strs":
        if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) and x for x in v):
            raise InputError(key, v, f"expected {allowed} (non-empty names)")
        if len(set(v)) != len(v):
            raise InputError(key, list(v), "a name is given twice")
        return tuple(v)
    if t == "table":
        if isinstance(v, tuple):
            v = dict(v)
        if not isinstance(v, Mapping):
            raise InputError(key, v, f"expected {allowed}, got {_type_name(v)}")
        out = []
        for name in sorted(v):
            if not isinstance(name, str) or not re.match(r"^[A-Za-z_][A-Za-z0-9_/ .-]*$", name):
                raise InputError(f"{key}.{name}", v[name], "expected a parameter name")
            out.append((name, _as_float(f"{key}.{name}", v[name], "a number")))
        return tuple(out)
    raise AssertionError(t)  # pragma: no cover
