"""TOML text of plain values and two-level dicts (``tomllib`` reads it back equal)."""

from __future__ import annotations

import math
import re
from typing import Any, Mapping


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_string(s: str) -> str:
    out = ['"']
    esc = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b",
           "\f": "\\f"}
    for ch in s:
        if ch in esc:
            out.append(esc[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_value(v) -> str:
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
        return _toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else _toml_string(k)


def dict_to_toml(d: Mapping[str, Any]) -> str:
    """Write a two-level dict (top-level scalars, then ``[tables]`` of scalars/arrays/inline
    tables; a list of tables is written as ``[[array of tables]]``)."""
    def is_tables(v):
        return isinstance(v, (list, tuple)) and v and all(isinstance(b, Mapping) for b in v)

    lines = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in d.items()
             if not isinstance(v, Mapping) and not is_tables(v)]
    for sec, body in d.items():
        for b, head in ([(body, f"[{_toml_key(sec)}]")] if isinstance(body, Mapping) else
                        [(x, f"[[{_toml_key(sec)}]]") for x in body] if is_tables(body) else []):
            if lines:
                lines.append("")
            lines.append(head)
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in b.items()]
    return "\n".join(lines) + "\n"
