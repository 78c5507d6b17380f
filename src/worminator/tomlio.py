"""A small TOML writer: body data files, experiment specs, perturbations.

Python reads TOML with :mod:`tomllib` but has no writer; specs hold only strings, numbers,
booleans, lists of those, inline tables and tables, so a few lines cover them. ``None``
values are left out (TOML has no null). Floats round-trip exactly (``repr``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else _string(k)


def _string(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def value(v: Any) -> str:
    """One TOML value (inline form)."""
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
        return _string(v)
    if isinstance(v, Mapping):
        items = [f"{_key(str(k))} = {value(x)}" for k, x in v.items() if x is not None]
        return "{ " + ", ".join(items) + " }" if items else "{}"
    if isinstance(v, Sequence):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if hasattr(v, "item"):  # numpy scalar
        return value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, Sequence) and not isinstance(v, str) and bool(v) and all(isinstance(x, Mapping) for x in v)


def dumps(data: Mapping[str, Any], *, inline_arrays: bool = False) -> str:
    """A TOML document for ``data``: scalars first, then tables, then arrays of tables.

    inline_arrays: write lists of tables inline (``[{...}, {...}]``) instead of ``[[x]]``.
    """
    lines: list[str] = []
    _table(lines, (), data, inline_arrays)
    return "\n".join(lines).strip() + "\n"


def _table(lines: list[str], path: tuple[str, ...], data: Mapping[str, Any], inline_arrays: bool) -> None:
    scalars, tables, arrays = [], [], []
    for k, v in data.items():
        if v is None:
            continue
        if isinstance(v, Mapping):
            tables.append((k, v))
        elif _is_table_array(v) and not inline_arrays:
            arrays.append((k, v))
        else:
            scalars.append((k, v))
    for k, v in scalars:
        lines.append(f"{_key(str(k))} = {value(v)}")
    for k, v in tables:
        sub = path + (str(k),)
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in sub) + "]")
        _table(lines, sub, v, inline_arrays)
    for k, items in arrays:
        sub = path + (str(k),)
        for item in items:
            lines.append("")
            lines.append("[[" + ".".join(_key(p) for p in sub) + "]]")
            _table(lines, sub, item, True)
