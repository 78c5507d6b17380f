"""Numba kernels of the general (mixed-model) engine path."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, parallel=True, boundscheck=False)
def deliver(fired, stim_fire, indptr, post, weight, syn_total, syn_after, stim):
    """Deliver weights of fired and electrode-fired cells, event-driven.

    fired, stim_fire: (B, N) bool. Outputs (B, N) float64, overwritten:
    syn_total[b, i] = sum of w_ji over fired j; syn_after[b, i] = same over fired j > i;
    stim[b, i] = sum of w_si over electrode-fired s.
    """
    n_inst, n_cells = fired.shape
    for b in nb.prange(n_inst):
        for i in range(n_cells):
            syn_total[b, i] = 0.0
            syn_after[b, i] = 0.0
            stim[b, i] = 0.0
        for j in range(n_cells):
            if fired[b, j]:
                for e in range(indptr[j], indptr[j + 1]):
                    i = post[e]
                    syn_total[b, i] += weight[e]
                    if j > i:
                        syn_after[b, i] += weight[e]
            if stim_fire[b, j]:
                for e in range(indptr[j], indptr[j + 1]):
                    stim[b, post[e]] += weight[e]


def empty3(dtype) -> np.ndarray:
    """A (0, 0, 0) array: tells a kernel not to record that quantity."""
    return np.zeros((0, 0, 0), dtype=dtype)
