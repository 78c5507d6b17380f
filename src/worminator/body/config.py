"""TOML configuration for the body: reading with clear errors, writing, bundled data files.

Every body component (arena, robot profile, scanner, sensor map, motor map) is plain data
that round-trips through TOML: ``X.from_dict(d, where)`` / ``X.to_dict()``, with
``load_*(name_or_path)`` accepting either the name of a bundled file in ``body/data`` or a
path. Bundled files are flat (``data/<kind>_<name>.toml``) so the package-data glob
``body/data/*`` ships them.

Reading is strict: an unknown key, a missing key or a value of the wrong type raises
:class:`~worminator.errors.ConfigError` with a one-line message naming the file, the table
and the key, so a typo in a user's file never passes silently.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from worminator.errors import ConfigError
from worminator.tomlio import dumps

_MISSING = object()


# -- reading ------------------------------------------------------------------------------
def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file into a dict; a ConfigError naming the file on any failure."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from None
    return parse_toml(text, str(p))


def parse_toml(text: str, where: str = "<string>") -> dict[str, Any]:
    """Parse TOML text; ConfigError with ``where`` and the parser's message on bad syntax."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: invalid TOML ({exc})") from None


class Table:
    """Typed, strict access to one TOML table.

    ``where`` names the table for messages (``"arena.toml [start]"``). Every key read is
    remembered; :meth:`done` raises on keys never read (typos, unsupported options).
    """

    def __init__(self, data: Mapping[str, Any], where: str) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a table, got {type(data).__name__}")
        self.data = data
        self.where = where
        self._read: set[str] = set()

    def _get(self, key: str, default: Any) -> Any:
        self._read.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            unread = [k for k in self.data if k not in self._read]
            close = difflib.get_close_matches(key, unread, n=1)
            hint = f" (found {close[0]!r}: a typo?)" if close else ""
            raise ConfigError(f"{self.where}: missing key {key!r}{hint}")
        return default

    def has(self, key: str) -> bool:
        return key in self.data

    def text(self, key: str, default: Any = _MISSING, choices: Sequence[str] | None = None) -> str:
        v = self._get(key, default)
        if not isinstance(v, str):
            raise ConfigError(f"{self.where}: {key!r} must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise ConfigError(f"{self.where}: {key!r} is {v!r}; expected one of {', '.join(choices)}")
        return v

    def flag(self, key: str, default: Any = _MISSING) -> bool:
        v = self._get(key, default)
        if not isinstance(v, bool):
            raise ConfigError(f"{self.where}: {key!r} must be true or false, got {v!r}")
        return v

    def integer(self, key: str, default: Any = _MISSING, minimum: int | None = None) -> int:
        v = self._get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{self.where}: {key!r} must be an integer, got {v!r}")
        if minimum is not None and v < minimum:
            raise ConfigError(f"{self.where}: {key!r} must be >= {minimum}, got {v}")
        return v

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        positive: bool = False,
        allow_inf: bool = False,
    ) -> float:
        v = self._get(key, default)
        return check_float(v, f"{self.where}: {key!r}", minimum=minimum, positive=positive, allow_inf=allow_inf)

    def numbers(self, key: str, default: Any = _MISSING, length: int | None = None) -> tuple[float, ...]:
        v = self._get(key, default)
        if not isinstance(v, list | tuple):
            raise ConfigError(f"{self.where}: {key!r} must be an array of numbers, got {v!r}")
        out = tuple(check_float(x, f"{self.where}: {key!r}") for x in v)
        if length is not None and len(out) != length:
            raise ConfigError(f"{self.where}: {key!r} must have {length} numbers, got {len(out)}")
        return out

    def points(self, key: str, default: Any = _MISSING, min_points: int = 1) -> tuple[tuple[float, float], ...]:
        v = self._get(key, default)
        if not isinstance(v, list | tuple) or not all(isinstance(p, list | tuple) for p in v):
            raise ConfigError(f"{self.where}: {key!r} must be an array of [x, y] pairs, got {v!r}")
        pts = []
        for p in v:
            if len(p) != 2:
                raise ConfigError(f"{self.where}: {key!r}: each point must be [x, y], got {list(p)!r}")
            pts.append((check_float(p[0], f"{self.where}: {key!r}"), check_float(p[1], f"{self.where}: {key!r}")))
        if len(pts) < min_points:
            raise ConfigError(f"{self.where}: {key!r} needs at least {min_points} points, got {len(pts)}")
        return tuple(pts)

    def texts(self, key: str, default: Any = _MISSING) -> tuple[str, ...]:
        v = self._get(key, default)
        if not isinstance(v, list | tuple) or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{self.where}: {key!r} must be an array of strings, got {v!r}")
        return tuple(v)

    def table(self, key: str, default: Any = _MISSING) -> Table:
        v = self._get(key, default)
        return Table(v, f"{self.where} [{key}]")

    def tables(self, key: str, default: Any = _MISSING) -> list[Table]:
        v = self._get(key, default)
        if not isinstance(v, list) or not all(isinstance(x, Mapping) for x in v):
            raise ConfigError(f"{self.where}: {key!r} must be an array of tables ([[{key}]]), got {v!r}")
        return [Table(x, f"{self.where} [[{key}]] #{i + 1}") for i, x in enumerate(v)]

    def done(self) -> None:
        """Raise on any key that was never read: an unknown option is a user error."""
        extra = [k for k in self.data if k not in self._read]
        if extra:
            known = sorted(self._read)
            close = difflib.get_close_matches(extra[0], known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known keys: {', '.join(known)}"
            raise ConfigError(f"{self.where}: unknown key {extra[0]!r}{hint}")


def check_float(
    v: Any, what: str, *, minimum: float | None = None, positive: bool = False, allow_inf: bool = False
) -> float:
    """``v`` as a float, or ConfigError("what must be ..."). NaN is always rejected."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{what} must be a number, got {v!r}")
    f = float(v)
    if math.isnan(f) or (math.isinf(f) and not allow_inf):
        raise ConfigError(f"{what} must be a finite number, got {v!r}")
    if positive and not f > 0:
        raise ConfigError(f"{what} must be > 0, got {v!r}")
    if minimum is not None and f < minimum:
        raise ConfigError(f"{what} must be >= {minimum}, got {v!r}")
    return f


# -- writing ------------------------------------------------------------------------------
def dumps_toml(data: Mapping[str, Any]) -> str:
    """Serialise nested dicts of str/int/float/bool/lists into TOML that ``tomllib`` reads back
    to an equal dict (floats via ``repr``, so every float round-trips exactly; +-inf as
    ``inf``/``-inf``). Lists of dicts become arrays of tables."""
    return dumps(data)


class TomlData:
    """Mixin for the body's data classes: ``to_toml`` and ``save`` from their ``to_dict``."""

    def to_toml(self) -> str:
        return dumps_toml(self.to_dict())

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml(), encoding="utf-8")


def _data_dir():
    return resources.files("worminator.body") / "data"


def bundled_names(kind: str) -> tuple[str, ...]:
    """Names of the bundled ``data/<kind>_<name>.toml`` files, sorted."""
    prefix = f"{kind}_"
    names = []
    for entry in _data_dir().iterdir():
        n = entry.name
        if n.startswith(prefix) and n.endswith(".toml"):
            names.append(n[len(prefix) : -len(".toml")])
    return tuple(sorted(names))


def load_config(kind: str, name_or_path: str | Path, aliases: Mapping[str, str] | None = None) -> tuple[dict, str]:
    """(parsed TOML, where) for a bundled name (or alias) or a file path.

    A string is a path when it ends in ``.toml`` or contains a path separator; otherwise
    it names a bundled file, and an unknown name is a ConfigError listing the known ones.
    """
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith(".toml") or "/" in s or "\\" in s:
        return read_toml(s), s
    name = (aliases or {}).get(s, s)
    names = bundled_names(kind)
    if name not in names:
        choices = sorted({*names, *(aliases or {})})
        close = difflib.get_close_matches(s, choices, n=2)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ConfigError(f"unknown {kind} {s!r}{hint} (known: {', '.join(choices)}; or give a .toml path)")
    entry = _data_dir() / f"{kind}_{name}.toml"
    return parse_toml(entry.read_text(encoding="utf-8"), f"{kind} {name!r} ({entry.name})"), f"{kind} {name!r}"


__all__ = [
    "Table",
    "bundled_names",
    "check_float",
    "dumps_toml",
    "load_config",
    "parse_toml",
    "read_toml",
]
