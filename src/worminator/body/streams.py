"""Per-robot random streams for the fused body kernels.

Every stochastic part of the body (range noise, actuation noise) draws from one stream per
robot: a xoshiro256** generator whose 256-bit state is a row of a ``(n_robots, 4) uint64``
array. Robot ``i``'s stream is seeded from ``SeedSequence(seed).spawn(...)[i]``, so what
robot ``i`` experiences depends only on ``(seed, i)``: not on the batch size, nor on which
other robots were sensed or moved (a robot alone or in a batch of 1024 follows the same
rollout). Numba kernels draw from a row without any Python call, which keeps per-tick
overhead to a few array arguments.

The algorithm is xoshiro256** (Blackman and Vigna, 2018): period 2^256 - 1, passes
BigCrush; uniform doubles take the top 53 bits; normals use Marsaglia's polar method.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from worminator.errors import ConfigError

_TWO_M53 = 1.0 / 9007199254740992.0  # 2**-53


@njit(cache=True, inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(cache=True)
def next_u64(state, i):
    """Advance robot ``i``'s stream; returns a uint64. ``state``: (n_robots, 4) uint64."""
    s0 = state[i, 0]
    s1 = state[i, 1]
    s2 = state[i, 2]
    s3 = state[i, 3]
    result = _rotl(s1 * np.uint64(5), 7) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    state[i, 0] = s0
    state[i, 1] = s1
    state[i, 2] = s2
    state[i, 3] = s3
    return result


@njit(cache=True)
def uniform(state, i):
    """A double uniform in [0, 1) from robot ``i``'s stream."""
    return np.float64(next_u64(state, i) >> np.uint64(11)) * _TWO_M53


@njit(cache=True)
def normal(state, i):
    """A standard normal from robot ``i``'s stream (Marsaglia polar method; the second
    variate of each pair is discarded so every draw costs the same, stream-wise)."""
    while True:
        u = 2.0 * uniform(state, i) - 1.0
        v = 2.0 * uniform(state, i) - 1.0
        s = u * u + v * v
        if 0.0 < s < 1.0:
            return u * np.sqrt(-2.0 * np.log(s) / s)


@njit(cache=True)
def _fill_normal(state, out):
    """out[i, j] = normal draw from robot i's stream (rows in order, then columns)."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = normal(state, i)


def make_streams(seed, n_robots: int) -> np.ndarray:
    """(n_robots, 4) uint64 states; robot i's row depends only on (seed, i).

    ``seed``: an int, a sequence of ints, or a ``np.random.SeedSequence``. ``None`` draws
    fresh OS entropy (not reproducible)."""
    if n_robots < 1:
        raise ConfigError(f"n_robots must be >= 1, got {n_robots}")
    if isinstance(seed, np.random.Generator):
        raise ConfigError("seed must be an int or SeedSequence, not a Generator (streams are per robot)")
    try:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid seed {seed!r} ({exc})") from None
    # A fresh copy, so spawning does not depend on (or change) what the caller spawned before.
    children = np.random.SeedSequence(ss.entropy, spawn_key=ss.spawn_key).spawn(n_robots)
    state = np.empty((n_robots, 4), np.uint64)
    for i, child in enumerate(children):
        row = child.generate_state(4, np.uint64)
        if not row.any():  # the one forbidden xoshiro state; probability 2**-256
            row[0] = 1
        state[i] = row
    return state


def standard_normal(state: np.ndarray, shape_per_robot: int) -> np.ndarray:
    """(n_robots, shape_per_robot) standard normals, row i from robot i's stream."""
    out = np.empty((state.shape[0], int(shape_per_robot)))
    _fill_normal(state, out)
    return out


__all__ = ["make_streams", "next_u64", "normal", "standard_normal", "uniform"]
