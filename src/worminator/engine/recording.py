"""Recordings: what recording electrodes saw, with cell names and time; save/load to disk."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from worminator.errors import ConfigError


@dataclass
class Recording:
    """Recorded quantities of a run.

    cells: names of the recorded cells (R,). tick: (T,) absolute tick numbers; time_s: (T,)
    end time of each tick. state: (T, B, R) the primary state variable after each tick.
    fired: (T, B, R) bool, cells that fired in the tick. motor_left/motor_right: (T, B).
    """

    cells: tuple[str, ...]
    tick: np.ndarray
    time_s: np.ndarray
    state: np.ndarray | None = None
    fired: np.ndarray | None = None
    motor_left: np.ndarray | None = None
    motor_right: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n_ticks(self) -> int:
        return int(self.tick.size)

    def instance(self, b: int) -> Recording:
        """The recording of one instance, arrays (T, R) and (T,)."""
        def pick(x):
            return None if x is None else x[:, b]
        return Recording(self.cells, self.tick, self.time_s, pick(self.state), pick(self.fired),
                         pick(self.motor_left), pick(self.motor_right), dict(self.meta))

    def cell(self, name: str) -> np.ndarray:
        """State trace of one recorded cell: (T, B) (or (T,) for a single-instance view)."""
        if self.state is None:
            raise ConfigError("this recording has no state")
        try:
            k = self.cells.index(name)
        except ValueError:
            raise ConfigError(f"cell {name!r} was not recorded") from None
        return self.state[..., k]

    def to_arrays(self) -> dict[str, np.ndarray]:
        out = {"cells": np.array(self.cells), "tick": self.tick, "time_s": self.time_s}
        for k in ("state", "fired", "motor_left", "motor_right"):
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        return out

    def save(self, path: str | Path) -> Path:
        """Write ``.npz`` (keys as the attributes), or ``.parquet`` (one row per tick/instance)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".parquet":
            self._save_parquet(path)
            return path
        if path.suffix != ".npz":
            raise ConfigError(f"{path}: recordings are saved as .npz or .parquet")
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **self.to_arrays())
        tmp.replace(path)  # atomic: a crash never leaves a half-written recording
        return path

    def _save_parquet(self, path: Path) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        state = self.state if self.state is not None and self.state.ndim == 3 else None
        if state is None:
            raise ConfigError("parquet export needs a batched recording with state")
        T, B, R = state.shape
        cols = {"tick": np.repeat(self.tick, B), "time_s": np.repeat(self.time_s, B), "instance": np.tile(np.arange(B), T)}
        if self.motor_left is not None:
            cols["motor_left"] = self.motor_left.reshape(-1)
            cols["motor_right"] = self.motor_right.reshape(-1)
        for k, name in enumerate(self.cells):
            cols[name] = state[:, :, k].reshape(-1)
        table = pa.table(cols)
        table = table.replace_schema_metadata({b"worminator": repr(self.meta).encode()})
        pq.write_table(table, path)

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        path = Path(path)
        try:
            d = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: not a readable recording ({exc})") from None
        get = d.get if hasattr(d, "get") else (lambda k: d[k] if k in d else None)
        n = d["state"].shape[0] if "state" in d else d["motor_left"].shape[0]
        tick = d["tick"] if "tick" in d else np.arange(n)
        time_s = d["time_s"] if "time_s" in d else tick.astype(float)
        return cls(tuple(str(c) for c in d["cells"]), tick, time_s, get("state"), get("fired"),
                   get("motor_left"), get("motor_right"))
