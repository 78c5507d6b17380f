"""An episode's measures computed in one compiled pass over its records.

:func:`worminator.learning.evaluate._measures` computes every measure of a batch from the
recorded poses and events with numpy: about twenty passes over (T+1, B) arrays (distances,
steps, onsets, a sort of every robot's grid cells), a fifth of a 64 x 8 generation's CPU
after the episodes. :func:`measure_world` gives the same numbers from one compiled call per
world (``nogil``, so it runs in the rollout's slice thread), reading the world's own
contiguous records where the episode kernel left them.

Equal, not close: the per-robot counts, minima and firsts are exact in any order; the three
sums over time (``proximity``, ``distance_m``, ``contact_free_m``) are left to numpy on the
very rows ``_measures`` sums (each robot's (T,) values as one contiguous row, so the same
pairwise rounding), and the few element-wise formulas after them are the same numpy
expressions. tests/learning/test_episode_measures.py checks every measure against
``_measures`` on recorded episodes and on edge cases (no contact, no touch, no food).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: the (b, K) integer results of :func:`_scan`, by column
_FIRST, _INSIDE, _COVERAGE, _CONTACTS, _TOUCHES, _REVERSED = range(6)


@njit(cache=True, nogil=True, boundscheck=False)
def _scan(xs, ys, contact, touch, backward, food, radius_m, grid_m, window, d_start, d_rows, step_rows, free_rows,
          counts, cells):
    """One pass over a world's records.

    xs, ys (T+1, b) float64; contact, touch, backward (T, b) bool; food (F, 2) the sources
    (F may be 0: every distance NaN); window: ticks a reversal may follow a touch onset.
    Writes the distance to the nearest source at the start, d_start (b,), and after each
    tick, d_rows (b, T) (each robot's own contiguous row, as _measures sums it), step_rows (b, T)
    each tick's step length, free_rows (b, T) the step before the robot's first contact
    (else 0), counts (b, 6) int64 (see the column names above); cells: scratch (T+1,) int64.
    """
    T1, b = xs.shape
    T = T1 - 1
    n_food = food.shape[0]
    for k in range(b):
        # distance to the nearest source (numpy's min propagates NaN; sources are finite)
        for t in range(T1):
            best = np.nan
            if n_food:
                best = math.hypot(xs[t, k] - food[0, 0], ys[t, k] - food[0, 1])
                for f in range(1, n_food):
                    dd = math.hypot(xs[t, k] - food[f, 0], ys[t, k] - food[f, 1])
                    if dd < best or dd != dd:
                        best = dd
            if t == 0:
                d_start[k] = best
            else:
                d_rows[k, t - 1] = best
        # the first tick within radius_m (T if never), and how many
        first, inside = T, 0
        for t in range(T):
            if d_rows[k, t] <= radius_m:
                inside += 1
                if inside == 1:
                    first = t + 1
        counts[k, _FIRST] = first
        counts[k, _INSIDE] = inside
        # contact onsets; the first onset is the first contact
        first_contact, n_onset, prev = T, 0, False
        for t in range(T):
            c = contact[t, k]
            if c and not prev:
                n_onset += 1
                if first_contact == T:
                    first_contact = t
            prev = c
        counts[k, _CONTACTS] = n_onset
        for t in range(T):
            s = math.hypot(xs[t + 1, k] - xs[t, k], ys[t + 1, k] - ys[t, k])
            step_rows[k, t] = s
            free_rows[k, t] = s if t < first_contact else 0.0
        # touch onsets and those followed by a backward program within the window
        # (at ticks t..t+window, clipped to the episode)
        n_touch, n_rev, prev = 0, 0, False
        for t in range(T):
            tc = touch[t, k]
            if tc and not prev:
                n_touch += 1
                for u in range(t, min(t + window + 1, T)):
                    if backward[u, k]:
                        n_rev += 1
                        break
            prev = tc
        counts[k, _TOUCHES] = n_touch
        counts[k, _REVERSED] = n_rev
        # distinct grid cells: the cells' codes sorted, counted where they change
        gx0 = gy0 = np.iinfo(np.int64).max
        gx1 = gy1 = np.iinfo(np.int64).min
        for t in range(T1):
            gx = np.int64(math.floor(xs[t, k] / grid_m))
            gy = np.int64(math.floor(ys[t, k] / grid_m))
            gx0, gx1, gy0, gy1 = min(gx0, gx), max(gx1, gx), min(gy0, gy), max(gy1, gy)
        span = gy1 - gy0 + 1
        for t in range(T1):
            gx = np.int64(math.floor(xs[t, k] / grid_m))
            gy = np.int64(math.floor(ys[t, k] / grid_m))
            cells[t] = (gx - gx0) * span + (gy - gy0)
        cells.sort()
        n_cells = 1
        for t in range(1, T1):
            if cells[t] != cells[t - 1]:
                n_cells += 1
        counts[k, _COVERAGE] = n_cells


def measure_world(xs, ys, contact, touch, backward, food_m, control_m, *, radius_m: float, grid_m: float,
                  reversal_window_s: float, dt_s: float) -> dict[str, np.ndarray]:
    """Every measure (name -> (b,)) of one world's b robots, equal to what
    :func:`~worminator.learning.evaluate._measures` gives for them.

    xs, ys (T+1, b) float64 and contact, touch, backward (T, b) bool, C-contiguous (the
    episode kernel's own records); food_m (F, 2) the world's sources (F = 0: distances NaN);
    control_m (2,) the assay's control point (unused without food)."""
    T1, b = xs.shape
    T = T1 - 1
    d0 = np.empty(b)
    d_rows = np.empty((b, T))
    step_rows = np.empty((b, T))
    free_rows = np.empty((b, T))
    counts = np.empty((b, 6), np.int64)
    food = np.ascontiguousarray(np.asarray(food_m, np.float64).reshape(-1, 2))
    window = int(round(reversal_window_s / dt_s))
    _scan(xs, ys, contact, touch, backward, food, float(radius_m), float(grid_m), window, d0, d_rows, step_rows,
          free_rows, counts, np.empty(T1, np.int64))
    d_end = d_rows[:, -1] if T else d0
    if food.shape[0]:
        dc = np.hypot(xs[-1] - control_m[0], ys[-1] - control_m[1])
    else:
        dc = np.full(b, np.nan)
    r = radius_m
    # the same element-wise formulas as _measures, on the same rows
    with np.errstate(invalid="ignore", divide="ignore"):
        approach = (d0 - d_end) / d0
        proximity = 1.0 - d_rows.sum(axis=1) / T / d0
    ci = np.where(d_end <= r, 1.0, np.where(dc <= r, -1.0, 0.0))
    ci[np.isnan(d_end)] = np.nan
    n_touch = counts[:, _TOUCHES]
    rev = np.where(n_touch > 0, counts[:, _REVERSED] / np.maximum(n_touch, 1), 0.0)
    return {
        "chemotaxis_index": ci,
        "approach": approach,
        "proximity": proximity,
        "final_distance_m": d_end.copy(),
        "time_to_source_s": np.where(np.isnan(d_end), np.nan, counts[:, _FIRST] * dt_s),
        "time_at_source_s": counts[:, _INSIDE] * dt_s,
        "coverage_cells": counts[:, _COVERAGE].astype(np.float64),
        "distance_m": step_rows.sum(axis=1),
        "contacts": counts[:, _CONTACTS].astype(np.float64),
        "contact_free_m": free_rows.sum(axis=1),
        "reversal_fraction": rev.astype(np.float64),
    }


__all__ = ["measure_world"]
