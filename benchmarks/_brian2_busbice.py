"""Busbice's synchronous rule in Brian2, the peer route of closed_loop.py and learn_generation.py.

One builder for the groups both benchmarks close through a World: ``copies`` copies of a
compiled busbice network in one NeuronGroup (one copy per robot), the recurrent synapses,
and one electrode cell per (copy, electrode set) whose synapses are the out-edges of the
set's neurons. The step's order is busbice's synchronous rule (``order="synchronous"``):
thresholds (cells and electrodes), then electrode input to the cells, then the reset of
fired cells, then the recurrent synapses: a fired cell restarts from zero and keeps only
what the fired cells deliver; a cell that did not fire gets the electrode input too.
The callers set the weights (``syn.w``, ``stim.w``) and add their network_operations.
"""

from __future__ import annotations

import numpy as np


def busbice_groups(b2, network, copies: int, sets, dt):
    """(cells, syn, electrodes, stim, stim_edge) for ``copies`` copies of ``network`` (an
    engine busbice Network: its CSR ``pre``/``post``/``indptr``, thresholds and can_fire).

    sets: per electrode set, the cell indices (int64) it fires; electrode cell
    ``copy * len(sets) + k`` fires set k of that copy. ``dt``: a Brian2 quantity. stim_edge
    (n,): the network's CSR edge each stimulation synapse of one copy delivers (in the
    synapses' order), so ``stim.w = np.tile(weight[stim_edge], copies)`` with CSR weights;
    ``syn.w = np.tile(weight, copies)`` likewise.
    """
    n = network.n_cells
    params = network.populations[0].params
    cells = b2.NeuronGroup(copies * n, "v : 1\nthr : 1 (constant)\ncan_fire : boolean (constant)",
                           threshold="can_fire and abs(v) > thr", reset="v = 0", dt=dt, name="cells")
    cells.thr = np.tile(params["threshold"].astype(np.float64), copies)
    cells.can_fire = np.tile(params["can_fire"], copies)
    syn = b2.Synapses(cells, cells, "w : 1", on_pre="v_post += w", dt=dt, name="synapses")
    offset = np.repeat(np.arange(copies) * n, network.n_edges)
    syn.connect(i=np.tile(network.pre, copies) + offset, j=np.tile(network.post, copies) + offset)
    K = len(sets)
    src, dst, edge = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    for k, members in enumerate(sets):
        for s in members:
            row = np.arange(network.indptr[s], network.indptr[s + 1])
            src.append(np.full(row.size, k, np.int64))
            dst.append(network.post[row].astype(np.int64))
            edge.append(row)
    src, dst, edge = (np.concatenate(x) for x in (src, dst, edge))
    electrodes = b2.NeuronGroup(copies * K, "on : boolean", threshold="on", reset="", dt=dt, name="electrodes")
    stim = b2.Synapses(electrodes, cells, "w : 1", on_pre="v_post += w", dt=dt, name="stimulation")
    robot = np.repeat(np.arange(copies), src.size)
    stim.connect(i=robot * K + np.tile(src, copies), j=robot * n + np.tile(dst, copies))
    # thresholds, then electrode input to cells that did not fire, then the reset, then the
    # recurrent synapses (busbice's synchronous rule)
    stim.pre.when, stim.pre.order = "thresholds", 1
    cells.resetter["spike"].when, cells.resetter["spike"].order = "thresholds", 2
    return cells, syn, electrodes, stim, edge


__all__ = ["busbice_groups"]
