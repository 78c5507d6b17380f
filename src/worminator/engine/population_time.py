"""Per-population time steps: the ``@dt=`` suffix of a population's selection, and the
clock rules that turn the populations' steps into engine ticks (docs/models.md "Time").

A population may run its own time step (the paper's "variable levels of simulation
resolution"): ``compile_network(worm, "lif", populations=[("hh", "AVA*@dt=0.01ms")])``,
``("hh", "AVA*", 1e-5)``, or ``worminator run --population hh:'AVA*'@dt=0.01ms``. The
engine ticks at the finest step of any population; a population whose step is k engine
ticks long steps on every k-th tick (the last of its k) and receives, at that step, the
sum of what was delivered to it over its k ticks.
"""

from __future__ import annotations

import re

from worminator.errors import ConfigError

#: seconds per unit of a written time step
_UNITS_S = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
_DT = re.compile(r"^\s*(?P<num>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(?P<unit>s|ms|us)\s*$")
#: relative slack when a step must be a whole number of ticks (float round-off only)
_WHOLE_TOL = 1e-9


def parse_dt_s(text: str, where: str) -> float:
    """``"0.025ms"``, ``"25us"``, ``"1e-5s"`` -> seconds; ConfigError naming ``where``."""
    m = _DT.match(text)
    if m is None:
        raise ConfigError(f"{where}: time step {text!r} is not a number with a unit s, ms or us (e.g. 0.025ms)")
    value = float(m["num"]) * _UNITS_S[m["unit"]]
    if not value > 0:
        raise ConfigError(f"{where}: time step {text!r} must be positive")
    return value


def split_selection_dt(selection: str, where: str = "population") -> tuple[str, float | None]:
    """``"AVA*,AVB*@dt=0.01ms"`` -> (``"AVA*,AVB*"``, 1e-5); no suffix: (selection, None)."""
    head, sep, tail = selection.rpartition("@dt=")
    if not sep:
        return selection, None
    if not head.strip():
        raise ConfigError(f"{where} {selection!r}: no cells before @dt=")
    return head.strip(), parse_dt_s(tail, f"{where} {selection!r}")


def whole_ticks(step_s: float, tick_s: float) -> int | None:
    """round(step_s / tick_s) when step_s is a whole number (>= 1) of ticks, else None."""
    ratio = step_s / tick_s
    k = round(ratio)
    if k < 1 or abs(ratio - k) > _WHOLE_TOL * k:
        return None
    return int(k)


def fmt_dt(dt_s: float) -> str:
    """A time step for messages: ``0.025 ms``."""
    return f"{dt_s * 1e3:g} ms"
