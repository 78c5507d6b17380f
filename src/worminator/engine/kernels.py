"""Numba kernels of the general (mixed-model) engine path."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, boundscheck=False)
def _deliver_range(lo, hi, fired, stim_fire, indptr, post, weight, syn_total, syn_after, stim):
    """Deliver weights of fired and electrode-fired cells, event-driven.

    fired, stim_fire: (B, N) bool. Outputs (B, N) float64, overwritten:
    syn_total[b, i] = sum of w_ji over fired j; syn_after[b, i] = same over fired j > i;
    stim[b, i] = sum of w_si over electrode-fired s.
    """
    n_cells = fired.shape[1]
    for b in range(lo, hi):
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


@nb.njit(cache=True, parallel=True)
def deliver(fired, stim_fire, indptr, post, weight, syn_total, syn_after, stim):
    """:func:`_deliver_range` over all instances, split over threads."""
    n = fired.shape[0]
    n_chunks = min(n, nb.get_num_threads())
    for k in nb.prange(n_chunks):
        _deliver_range(k * n // n_chunks, (k + 1) * n // n_chunks, fired, stim_fire, indptr, post, weight,
                       syn_total, syn_after, stim)


@nb.njit(cache=True)
def deliver_serial(fired, stim_fire, indptr, post, weight, syn_total, syn_after, stim):
    _deliver_range(0, fired.shape[0], fired, stim_fire, indptr, post, weight, syn_total, syn_after, stim)


def empty3(dtype) -> np.ndarray:
    """A (0, 0, 0) array: tells a kernel not to record that quantity."""
    return np.zeros((0, 0, 0), dtype=dtype)


@nb.njit(cache=True)
def chosen_sets_csr(ptr, cells, choice, out_ptr, out_cells):
    """Per-instance electrode CSR for one tick: instance b fires set ``choice[b]`` (-1: none).

    ptr (K+1,), cells: K sets in CSR form; out_ptr (B+1,) and out_cells (>= total) are
    filled; returns the number of entries written.
    """
    n = 0
    out_ptr[0] = 0
    for b in range(choice.shape[0]):
        k = choice[b]
        if k >= 0:
            for e in range(ptr[k], ptr[k + 1]):
                out_cells[n] = cells[e]
                n += 1
        out_ptr[b + 1] = n
    return n
