"""The electrode set of one tick for one instance, as the fused kernels need it."""

from __future__ import annotations

import numba as nb


@nb.njit(cache=True, inline="always")
def electrode_set(t, b, n_inst, shared_ptr, shared_cell, inst_ptr, inst_cell, mark, out):
    """Cells fired by electrode in tick ``t`` for instance ``b``, each once (S is a set).

    Shared events (``shared_ptr`` CSR over ticks) apply to every instance; per-instance ones
    (``inst_ptr`` CSR over tick * n_inst + b, or a length-1 array when there are none) to
    ``b`` only. ``mark`` (N,) bool scratch must be all False on entry and is left so.
    Writes the cells to ``out`` and returns how many.
    """
    n = 0
    for k in range(shared_ptr[t], shared_ptr[t + 1]):
        s = shared_cell[k]
        if not mark[s]:
            mark[s] = True
            out[n] = s
            n += 1
    if inst_ptr.shape[0] > 1:
        q = t * n_inst + b
        for k in range(inst_ptr[q], inst_ptr[q + 1]):
            s = inst_cell[k]
            if not mark[s]:
                mark[s] = True
                out[n] = s
                n += 1
    for k in range(n):
        mark[out[k]] = False
    return n
