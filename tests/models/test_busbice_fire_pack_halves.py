"""pack_fire_events counts one large array ordered by (tick, instance) as two halves on two
threads (split where the key steps up); the same arrays as the serial count for ordered
arrays, ordered ones with dropped ticks and out-of-range neighbours at the split, and for
the arrays it must hand back to the serial count (unordered, shared events)."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from worminator.engine import fire_pack

N_TICKS, N_INST = 40, 1500


def _serial(events, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(fire_pack, "PARALLEL_COUNT_MIN", 1 << 62)
        return fire_pack.pack_fire_events(N_TICKS, N_INST, events)


def _events(rng, kind):
    n = 1 << 20
    t = rng.integers(-1, N_TICKS + 1, n)
    b = rng.integers(0, N_INST, n)
    c = rng.integers(0, 300, n)
    if kind != "unordered":
        o = np.lexsort((b, t))
        t, b, c = t[o], b[o], c[o]
    if kind == "ordered":
        keep = (t >= 0) & (t < N_TICKS)
        t, b, c = t[keep], b[keep], c[keep]
    if kind == "shared":
        b[rng.random(n) < 0.01] = -1
    if kind == "dropped_at_split":
        mid = n // 2
        t[mid - 3:mid + 3] = N_TICKS + 5  # out of range around the middle: the split moves on
    return [(t, c, b)]


@pytest.mark.skipif(nb.get_num_threads() < 2, reason="needs two numba threads")
@pytest.mark.parametrize("kind", ["ordered", "with_dropped", "dropped_at_split", "unordered", "shared"])
def test_halves_equal_the_serial_count(kind, monkeypatch):
    rng = np.random.default_rng(hash(kind) % 2**32)
    events = _events(rng, kind if kind != "with_dropped" else "sorted")
    got = fire_pack.pack_fire_events(N_TICKS, N_INST, events)
    want = _serial(events, monkeypatch)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)


@pytest.mark.skipif(nb.get_num_threads() < 2, reason="needs two numba threads")
def test_halves_used_for_an_ordered_array(monkeypatch):
    calls = []
    real = fire_pack._count_fire_events

    def spy(t, *args):
        calls.append(t.size)
        return real(t, *args)

    events = _events(np.random.default_rng(2), "ordered")
    monkeypatch.setattr(fire_pack, "_count_fire_events", spy)
    fire_pack.pack_fire_events(N_TICKS, N_INST, events)
    assert len(calls) == 2 and sum(calls) == events[0][0].size


def test_instance_out_of_range_still_raises():
    from worminator.errors import ConfigError

    t = np.repeat(np.arange(N_TICKS), 20_000)
    b = np.tile(np.arange(20_000), N_TICKS) % (N_INST + 1)
    b = np.sort(b.reshape(N_TICKS, -1), axis=1).ravel()
    with pytest.raises(ConfigError, match="out of range"):
        fire_pack.pack_fire_events(N_TICKS, N_INST, [(t, np.zeros_like(t), b)])
