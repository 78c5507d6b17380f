"""Planar laser scanners as data (``body/data/scanner_<name>.toml``), default the LDS-01.

Beam ``j`` points at ``angle_min + j * angle_increment`` relative to the robot's forward axis,
counter-clockwise (ROS ``sensor_msgs/LaserScan`` geometry; the LDS-01 has beam 0 forward,
360 beams 1 degree apart). Ranges follow REP 117:

* a wall closer than ``range_min_m`` reads ``-inf`` (detected, too close to measure);
* no wall within ``range_max_m`` reads ``+inf``;
* otherwise the true distance plus Gaussian noise of standard deviation
  ``noise_stddev_m + noise_stddev_fraction * distance``, clipped to [range_min, range_max]
  (an in-range return always reports an in-range number).

True distances are exact (closed-form ray casting, :meth:`worminator.body.arena.Arena.cast_rays`)
from the scanner's mount point on the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from worminator.body.arena import Arena, ray_distance
from worminator.body.config import (
    Table,
    TomlData,
    bundled_names,
    load_config,
    parse_toml,
)
from worminator.errors import ConfigError


@dataclass(frozen=True)
class ScannerSpec(TomlData):
    """A planar laser scanner. Angles in degrees here (what a user edits); ``*_rad``
    properties give radians."""

    name: str = "lds01"
    n_beams: int = 360
    angle_min_deg: float = 0.0
    angle_increment_deg: float = 1.0
    range_min_m: float = 0.12
    range_max_m: float = 3.5
    rate_hz: float = 5.0
    noise_stddev_m: float = 0.01
    noise_stddev_fraction: float = 0.0
    description: str = ""
    sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        w = f"scanner {self.name!r}"
        if isinstance(self.n_beams, bool) or not isinstance(self.n_beams, int | np.integer) or self.n_beams < 1:
            raise ConfigError(f"{w}: n_beams must be a positive integer, got {self.n_beams!r}")
        if not (math.isfinite(self.angle_increment_deg) and self.angle_increment_deg != 0):
            raise ConfigError(f"{w}: angle_increment_deg must be a nonzero number, got {self.angle_increment_deg}")
        if not math.isfinite(self.angle_min_deg):
            raise ConfigError(f"{w}: angle_min_deg must be finite, got {self.angle_min_deg}")
        if not (0.0 <= self.range_min_m < self.range_max_m and math.isfinite(self.range_max_m)):
            raise ConfigError(
                f"{w}: need 0 <= range_min_m < range_max_m < inf, got {self.range_min_m}, {self.range_max_m}")
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ConfigError(f"{w}: rate_hz must be > 0, got {self.rate_hz}")
        if not (self.noise_stddev_m >= 0 and self.noise_stddev_fraction >= 0):
            raise ConfigError(f"{w}: noise standard deviations must be >= 0")
        if abs(self.n_beams * self.angle_increment_deg) > 360.0 + 1e-9:
            raise ConfigError(f"{w}: {self.n_beams} beams x {self.angle_increment_deg} deg exceed one turn")
        object.__setattr__(self, "n_beams", int(self.n_beams))
        object.__setattr__(self, "sources", tuple(self.sources))

    # -- geometry -------------------------------------------------------------------------
    @property
    def angle_min_rad(self) -> float:
        return math.radians(self.angle_min_deg)

    @property
    def angle_increment_rad(self) -> float:
        return math.radians(self.angle_increment_deg)

    @property
    def angle_max_rad(self) -> float:
        """Angle of the last beam (LaserScan.angle_max)."""
        return self.angle_min_rad + (self.n_beams - 1) * self.angle_increment_rad

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def beam_angles_rad(self, beams=None) -> np.ndarray:
        """(k,) beam angles relative to forward for ``beams`` (indices; all when None)."""
        idx = self._indices(beams)
        return self.angle_min_rad + idx * self.angle_increment_rad

    def _indices(self, beams) -> np.ndarray:
        if beams is None:
            return np.arange(self.n_beams, dtype=np.int64)
        idx = np.asarray(beams, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_beams):
            raise ConfigError(f"scanner {self.name!r}: beam indices must be in 0..{self.n_beams - 1}")
        return idx

    def noise_stddev(self, range_m) -> np.ndarray:
        """Standard deviation (m) of a reading at true distance ``range_m``."""
        return self.noise_stddev_m + self.noise_stddev_fraction * np.asarray(range_m, np.float64)

    # -- scanning -------------------------------------------------------------------------
    def scan(
        self,
        arena: Arena,
        x_m,
        y_m,
        heading_rad,
        *,
        mount_m: tuple[float, float] = (0.0, 0.0),
        rng: np.random.Generator | None = None,
        beams=None,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Ranges (n_robots, k) float64 for robots at (x, y, heading) (n_robots,).

        ``mount_m``: scanner position in the robot frame (``RobotProfile.scanner_mount_m``).
        ``rng``: a Generator for the range noise (None: noise-free). ``beams``: indices of
        the beams to compute (None: all), e.g. only the frontal sector a sensor map reads.
        """
        x = np.ascontiguousarray(x_m, np.float64).reshape(-1)
        n = x.shape[0]
        y = np.ascontiguousarray(y_m, np.float64).reshape(-1)
        h = np.ascontiguousarray(heading_rad, np.float64).reshape(-1)
        if y.shape[0] != n or h.shape[0] != n:
            raise ConfigError(f"scan: x_m, y_m, heading_rad must all have shape ({n},)")
        ang = self.beam_angles_rad(beams)
        k = ang.shape[0]
        if out is None:
            out = np.empty((n, k), np.float64)
        elif out.shape != (n, k) or out.dtype != np.float64:
            raise ConfigError(f"scan: out must be float64 of shape ({n}, {k})")
        noise = np.zeros((0, 0)) if rng is None else rng.standard_normal((n, k))
        mx, my = (float(v) for v in mount_m)
        scan_kernel(x, y, h, mx, my, np.cos(ang), np.sin(ang), self.range_min_m, self.range_max_m,
                    self.noise_stddev_m, self.noise_stddev_fraction, noise, arena.circles, arena.segments, out)
        return out

    # -- data -----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "sources": list(self.sources),
            "n_beams": self.n_beams,
            "angle_min_deg": self.angle_min_deg,
            "angle_increment_deg": self.angle_increment_deg,
            "range_min_m": self.range_min_m,
            "range_max_m": self.range_max_m,
            "rate_hz": self.rate_hz,
            "noise": {"stddev_m": self.noise_stddev_m, "stddev_fraction": self.noise_stddev_fraction},
        }



    @classmethod
    def from_dict(cls, data: dict, where: str = "scanner") -> ScannerSpec:
        t = Table(data, where)
        noise = t.table("noise", {})
        kwargs = dict(
            name=t.text("name"),
            description=t.text("description", ""),
            sources=t.texts("sources", ()),
            n_beams=t.integer("n_beams", minimum=1),
            angle_min_deg=t.number("angle_min_deg"),
            angle_increment_deg=t.number("angle_increment_deg"),
            range_min_m=t.number("range_min_m", minimum=0.0),
            range_max_m=t.number("range_max_m", positive=True),
            rate_hz=t.number("rate_hz", positive=True),
            noise_stddev_m=noise.number("stddev_m", 0.0, minimum=0.0),
            noise_stddev_fraction=noise.number("stddev_fraction", 0.0, minimum=0.0),
        )
        noise.done()
        t.done()
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @classmethod
    def from_toml(cls, text: str, where: str = "<scanner toml>") -> ScannerSpec:
        return cls.from_dict(parse_toml(text, where), where)


def load_scanner(name_or_path: str | Path = "lds01") -> ScannerSpec:
    """A scanner by bundled name (see :func:`scanner_names`) or from a TOML file."""
    data, where = load_config("scanner", name_or_path)
    return ScannerSpec.from_dict(data, where)


def scanner_names() -> tuple[str, ...]:
    return bundled_names("scanner")


@njit(cache=True, inline="always")
def rep117_reading(true_m, z, range_min, range_max, sd_m, sd_frac):
    """A reading from a true distance (``inf`` = no wall) and a standard normal ``z``."""
    if true_m > range_max:
        return np.inf
    if true_m < range_min:
        return -np.inf
    r = true_m + (sd_m + sd_frac * true_m) * z
    return min(max(r, range_min), range_max)


@njit(cache=True)
def scan_kernel(x, y, heading, mount_x, mount_y, cos_beam, sin_beam, range_min, range_max,
                sd_m, sd_frac, noise, circles, segments, out):
    """out[i, j]: REP 117 reading of beam j for robot i; ``noise`` (n, k) standard normals,
    or an empty array for noise-free readings."""
    noisy = noise.shape[0] > 0
    for i in range(x.shape[0]):
        ch = np.cos(heading[i])
        sh = np.sin(heading[i])
        ox = x[i] + ch * mount_x - sh * mount_y
        oy = y[i] + sh * mount_x + ch * mount_y
        for j in range(cos_beam.shape[0]):
            dx = ch * cos_beam[j] - sh * sin_beam[j]
            dy = sh * cos_beam[j] + ch * sin_beam[j]
            t = ray_distance(ox, oy, dx, dy, circles, segments, np.inf)
            z = noise[i, j] if noisy else 0.0
            out[i, j] = rep117_reading(t, z, range_min, range_max, sd_m, sd_frac)


__all__ = ["ScannerSpec", "load_scanner", "rep117_reading", "scan_kernel", "scanner_names"]
