"""Graded transmission across populations: a graded cell's voltage drives cells of other
models (docs/models.md "How model families meet").

Inside a graded population the composed kernel forms ``graded_scale * sum_j w_ij s(V_j)``
itself (:class:`worminator.models.contract.GradedSynapses`). Here the same current reaches a
cell of another population along the edges of the presynaptic model's graded classes:

    I_i = graded_in_scale_i * sum_j w_ij s(V_j),  s(V) = 1 / (1 + exp((v_th_j - V) / delta_j))

with V_j the graded cell's membrane potential before the tick and v_th_j, delta_j its own
sigmoid; ``graded_in_scale`` (current per unit weight at full presynaptic activation, in the
target model's current unit) is a per-cell parameter of the target
(``NeuronModel.graded_input_scale`` by default; a graded target uses its ``graded_scale``).
The engine adds I to the target's held input current ``i_ext`` for the tick (as an inject
electrode's current enters) and takes it off after the tick. Models that take no graded
input (busbice: integer spike sums) are left out, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from worminator.models.contract import spec_of

#: the per-cell parameter of a target population: its current per unit weight of graded input
SCALE_PARAM = "graded_in_scale"


@dataclass(frozen=True)
class GradedLinks:
    """The cross-population graded edges of a network.

    pre: (n_src,) global indices of the graded cells that have such edges; v_th_mv, delta_mv:
    (n_src,) their sigmoids; weight_t: (N, n_src) CSR, row i the weights w_ij onto cell i;
    scale: (N,) each target's ``graded_in_scale`` (0 elsewhere); targets: per population
    index k, (global cells, local indices) of its cells that receive any.
    """

    pre: np.ndarray
    v_th_mv: np.ndarray
    delta_mv: np.ndarray
    weight_t: sparse.csr_matrix
    scale: np.ndarray
    targets: dict[int, tuple[np.ndarray, np.ndarray]]

    @classmethod
    def of(cls, network) -> GradedLinks | None:
        """The links of ``network`` (a :class:`~worminator.engine.network.Network`), or None."""
        n = network.n_cells
        owner = network.population_of()
        takes = np.zeros(n, bool)
        scale = np.zeros(n)
        for pop in network.populations:
            if SCALE_PARAM in pop.params:
                takes[pop.cells] = True
                scale[pop.cells] = pop.params[SCALE_PARAM]
        pre_parts, post_parts, w_parts = [], [], []
        v_th, delta = np.zeros(n), np.ones(n)
        for k, pop in enumerate(network.populations):
            spec = spec_of(pop.model)
            if spec is None or spec.graded is None:
                continue
            v_th[pop.cells] = pop.params["graded_v_th_mv"]
            delta[pop.cells] = pop.params["graded_delta_mv"]
            m = ((owner[network.pre] == k) & (owner[network.post] != k) & takes[network.post]
                 & np.isin(network.synapse_class, list(spec.graded.classes)))
            pre_parts.append(network.pre[m])
            post_parts.append(network.post[m])
            w_parts.append(network.weight[m])
        if not pre_parts or not sum(p.size for p in pre_parts):
            return None
        pre_e, post_e, w_e = (np.concatenate(x) for x in (pre_parts, post_parts, w_parts))
        src, col = np.unique(pre_e, return_inverse=True)
        weight_t = sparse.csr_matrix((w_e, (post_e, col)), shape=(n, src.size))
        weight_t.sum_duplicates()
        targets = {}
        receiving = np.unique(post_e)
        for k, pop in enumerate(network.populations):
            cells = receiving[owner[receiving] == k]
            if cells.size:
                targets[k] = (cells, np.searchsorted(pop.cells, cells))
        return cls(src.astype(np.int64), v_th[src], delta[src], weight_t, scale, targets)

    def currents(self, v: np.ndarray) -> np.ndarray:
        """(B, N) the graded input current of every cell, from v (B, N) the primary state
        (membrane potentials) before the tick."""
        s = 1.0 / (1.0 + np.exp((self.v_th_mv - v[:, self.pre]) / self.delta_mv))  # (B, n_src)
        summed = (self.weight_t @ s.T).T  # (B, N): sum_j w_ij s_j
        return self.scale * summed
