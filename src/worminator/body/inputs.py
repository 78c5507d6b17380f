"""The checks of what callers hand a world's ``act`` and ``set_pose``, shared by both bodies.

:class:`~worminator.body.world.World` (kinematic) and
:class:`~worminator.body.mujoco_world.MujocoWorld` take the same arguments in ``act``
(muscle sums, which brains ticked, the step, food ticks) and ``set_pose`` (poses, a mask):
one checker for each, so that both bodies accept and refuse the same inputs with the same
one-line ConfigError.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from worminator.errors import ConfigError


class ActInputs(NamedTuple):
    """``act``'s arguments as its kernels take them: (n,) float64 muscle sums ``left`` and
    ``right``, (n,) bool ``ticked`` and ``pause``, ``pause_from_outcome`` (True: a food tick
    is read from the last sensed outcome, not from ``pause``) and the step ``dt_s``."""

    left: np.ndarray
    right: np.ndarray
    ticked: np.ndarray
    pause: np.ndarray
    pause_from_outcome: bool
    dt_s: float


def act_inputs(left, right, ticked, dt_s, pause, n: int, period_s: float, busy: np.ndarray, zeros: np.ndarray,
               none: np.ndarray) -> ActInputs:
    """Check ``act(left, right, ticked, dt_s, pause)`` for a world of n robots: dt_s
    defaults to period_s (seconds), ticked to ~busy where left/right are given; ``zeros``
    (n,) float and ``none`` (n,) bool (the world's own, all zero) stand in where nothing
    is given. ConfigError naming the bad argument."""
    dt = period_s if dt_s is None else float(dt_s)
    if not 0.0 <= dt < math.inf:
        raise ConfigError(f"dt_s must be finite and >= 0, got {dt_s!r}")
    if left is None or right is None:
        if left is not None or right is not None:
            raise ConfigError("act: give both left and right, or neither")
        lf = rt = zeros
        tk = none
    else:
        lf = float_array(left, n, "left")
        rt = float_array(right, n, "right")
        tk = ~busy if ticked is None else bool_mask(ticked, n)
    if pause is None:
        return ActInputs(lf, rt, tk, none, True, dt)
    return ActInputs(lf, rt, tk, bool_mask(pause, n), False, dt)


def pose_component(a, n: int, what: str) -> np.ndarray:
    """A finite pose component: a number or (n,), as a fresh float64 array."""
    arr = np.asarray(a, np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ConfigError(f"{what} must be a number or shape ({n},), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ConfigError(f"{what} must be finite")
    return np.ascontiguousarray(arr)


def float_array(a, n: int, what: str) -> np.ndarray:
    """(n,) float64 muscle sums; a contiguous float64 array passes through uncopied."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,) and a.flags.c_contiguous:
        return a
    arr = np.asarray(a, np.float64)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ConfigError(f"{what} must be a number or shape ({n},), got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def bool_mask(a, n: int, what: str = "mask") -> np.ndarray:
    """(n,) bool from a bool or (n,); a contiguous bool array passes through uncopied.
    ``what`` names the argument in the ConfigError for a wrong shape (the worlds' act and
    set_pose masks, the motor map's ``mask`` and ``food_tick``)."""
    if type(a) is np.ndarray and a.dtype == np.bool_ and a.shape == (n,) and a.flags.c_contiguous:
        return a
    arr = np.asarray(a)
    if arr.ndim == 0:
        return np.full(n, bool(arr), np.bool_)
    if arr.shape != (n,):
        raise ConfigError(f"{what} must have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(arr, np.bool_)


__all__ = ["ActInputs", "act_inputs", "bool_mask", "float_array", "pose_component"]
