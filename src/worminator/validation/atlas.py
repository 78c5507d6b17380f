"""``validate atlas``: the simulated worm against the measured signal propagation atlas.

For each model, the real network, ``n_shuffles`` degree-preserving shuffles of it and
(where wormneuroatlas can predict them) the network with its chemical synapses signed
from neurotransmitter and receptor expression are each stimulated neuron by neuron
(:mod:`worminator.validation.experiment`, one batch per network). Their responses are
compared with the atlas on the pairs it measured (:mod:`worminator.validation.stats`);
each statistic of the real network gets a p-value against its shuffles. The anatomical
baseline (the atlas paper's own: the direct connectome weight j -> i as the prediction of
i's response to j) is scored the same way, against the shuffles' direct weights.

Matrices in the result are in the atlas's index space [responding, stimulated] (n_atlas,
n_atlas), NaN outside the pairs used.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from worminator.connectome.shuffles import degree_preserving_shuffle
from worminator.connectome.types import Connectome
from worminator.errors import ConfigError
from worminator.validation.atlas_data import MeasuredAtlas
from worminator.validation.experiment import Protocol, simulate_responses
from worminator.validation.names import NameMap, map_names
from worminator.validation.stats import STATISTICS, all_statistics, shuffle_p_value

#: Synapse classes whose direct weight is the anatomical prediction.
ANATOMY_CLASSES = ("chemical", "electrical")


@dataclass
class PredictionScore:
    """One prediction's statistics, and (when shuffled) its null distribution and p-values.

    stats: name -> value (STATISTICS and analytic p-values). null: name -> (n_shuffles,)
    values on the shuffled networks. p_shuffle: name -> one-sided p against ``null``.
    """

    label: str
    stats: dict[str, float]
    null: dict[str, np.ndarray] = field(default_factory=dict)
    p_shuffle: dict[str, float] = field(default_factory=dict)

    def beats_shuffles(self, name: str, alpha: float = 0.05) -> bool | None:
        """True where p < alpha, False where not, None without shuffles or value."""
        p = self.p_shuffle.get(name)
        if p is None or not np.isfinite(p):
            return None
        return bool(p < alpha)


@dataclass
class AtlasValidation:
    """The whole comparison: per model, the scores of every prediction."""

    atlas: MeasuredAtlas
    names: NameMap
    pairs: np.ndarray  # (n_atlas, n_atlas) bool, the measured pairs with both neurons mapped
    significant: np.ndarray  # (n_atlas, n_atlas) bool, pairs & atlas-significant
    protocol: Protocol
    n_shuffles: int
    seed: int
    connectome: str
    scores: dict[str, list[PredictionScore]]  # model (or "anatomy") -> scores
    responses: dict[str, np.ndarray]  # model -> real network's response matrix
    anatomy: np.ndarray  # direct weights j -> i in atlas space
    sign_note: str
    timings_s: dict[str, float] = field(default_factory=dict)
    #: model -> network name -> response values that were not finite (scored as silent)
    diverged: dict[str, dict[str, int]] = field(default_factory=dict)
    #: model -> the time step its networks ran at (s); given: the models whose step was set
    dt_s: dict[str, float] = field(default_factory=dict)
    dt_given: tuple[str, ...] = ()


def to_atlas_space(block: np.ndarray, rows: np.ndarray, cols: np.ndarray, n_atlas: int) -> np.ndarray:
    """(len(rows), len(cols)) responses -> (n_atlas, n_atlas) with them at [rows, cols], NaN elsewhere."""
    out = np.full((n_atlas, n_atlas), np.nan)
    out[np.ix_(rows, cols)] = block
    return out


def direct_weights(connectome: Connectome, names: NameMap, classes: Sequence[str] = ANATOMY_CLASSES) -> np.ndarray:
    """(n_atlas, n_atlas) summed weight of the edges j -> i, in atlas space [i, j]."""
    w = connectome.weight_matrix(classes).toarray()  # [pre, post]
    mapped = names.mapped
    idx = names.cell_index[mapped]
    n = len(names.atlas_ids)
    out = np.full((n, n), np.nan)
    out[np.ix_(mapped, mapped)] = w[np.ix_(idx, idx)].T
    return out


def signed_by_transmitters(connectome: Connectome, names: NameMap, signs: np.ndarray) -> tuple[Connectome, dict]:
    """The connectome with each chemical edge j -> i given the sign ``signs[i, j]`` (atlas
    space; +1, -1, 0 = keep) and its magnitude kept; returns it and counts of what changed."""
    atlas_of_cell = np.full(connectome.n_cells, -1, np.int64)
    atlas_of_cell[names.cell_index[names.mapped]] = names.mapped
    a_pre = atlas_of_cell[connectome.pre]
    a_post = atlas_of_cell[connectome.post]
    chem = (connectome.synapse_class == "chemical") & (a_pre >= 0) & (a_post >= 0)
    s = np.zeros(connectome.n_edges, np.int8)
    s[chem] = signs[a_post[chem], a_pre[chem]]
    w = connectome.weight.copy()
    has = s != 0
    w[has] = s[has] * np.abs(w[has])
    counts = {"chemical_edges": int((connectome.synapse_class == "chemical").sum()),
              "signed_by_data": int(has.sum()),
              "sign_flipped": int((np.sign(connectome.weight[has]) != s[has]).sum()),
              "inhibitory_after": int((w[connectome.synapse_class == "chemical"] < 0).sum()),
              "inhibitory_before": int((connectome.weight[connectome.synapse_class == "chemical"] < 0).sum())}
    name = f"{connectome.name}+transmitter-signs" if connectome.name else "transmitter-signs"
    return connectome.replace(weight=w, name=name), counts


def validate_atlas(
    connectome: Connectome,
    atlas: MeasuredAtlas,
    models: Sequence[str] = ("busbice",),
    *,
    n_shuffles: int = 100,
    seed: int = 0,
    protocol: Protocol | None = None,
    signs: np.ndarray | None = None,
    sign_note: str = "",
    n_swaps_per_edge: int = 10,
    shuffle_signed: bool = False,
    dt_s: Mapping[str, float] | None = None,
    progress: Callable[[str], None] | None = None,
) -> AtlasValidation:
    """Run the comparison; ``signs`` (atlas space, from ``load_synapse_signs``) adds the
    transmitter-signed network, and ``shuffle_signed`` gives it p-values against its own
    shuffles (same seeds; each edge keeps its sign as it moves), simulated too;
    ``dt_s`` (model -> seconds) sets a model's time step (default: the model's own, e.g.
    hh 0.025 ms, else 1 ms; the protocol's times stay in seconds, so a coarser step means
    fewer ticks); ``progress(label)`` is called after each simulation."""
    import time

    from worminator.engine import compile_network

    protocol = protocol or Protocol()
    dt_s = dict(dt_s or {})
    for m, v in dt_s.items():
        if m not in models:
            raise ConfigError(f"--dt-s {m}=...: {m} is not among the models run ({', '.join(models)})")
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"--dt-s {m}={v:g}: the time step must be a positive number of seconds")
    if n_shuffles < 0:
        raise ConfigError(f"--shuffles must be >= 0, got {n_shuffles}")
    names = map_names(atlas.neuron_ids, connectome.cells)
    mapped = np.zeros(len(atlas.neuron_ids), bool)
    mapped[names.mapped] = True
    pairs = atlas.measured & mapped[:, None] & mapped[None, :]
    if not pairs.any():
        raise ConfigError(f"{connectome.name or connectome.source}: no measured atlas pair has both neurons "
                          f"in the connectome (names matched: {mapped.sum()} of {mapped.size})")
    significant = atlas.significant & pairs
    stim_atlas = np.flatnonzero(pairs.any(axis=0))
    stim_cells = names.cell_index[stim_atlas]
    resp_atlas = np.flatnonzero(pairs.any(axis=1))
    resp_cells = names.cell_index[resp_atlas]
    timings: dict[str, float] = {}

    t0 = time.perf_counter()
    shuffles = [degree_preserving_shuffle(connectome, seed + 1 + k, n_swaps_per_edge=n_swaps_per_edge)
                for k in range(n_shuffles)]
    timings["shuffles"] = time.perf_counter() - t0

    def score(pred: np.ndarray, label: str) -> PredictionScore:
        return PredictionScore(label, all_statistics(pred, atlas.dff, pairs, significant))

    def with_null(real: PredictionScore, null_preds: list[dict[str, float]]) -> PredictionScore:
        for name in STATISTICS:
            real.null[name] = np.array([s[name] for s in null_preds], dtype=np.float64)
            real.p_shuffle[name] = shuffle_p_value(real.stats[name], real.null[name])
        return real

    anatomy = direct_weights(connectome, names)
    scores: dict[str, list[PredictionScore]] = {}
    base = with_null(score(anatomy, "anatomical weights (direct j -> i)"),
                     [all_statistics(direct_weights(s, names), atlas.dff, pairs, significant) for s in shuffles])
    # What sign agreement is worth: the atlas's significant responses are mostly
    # excitatory, so "every pair excites" scores their excitatory fraction.
    always = np.where(pairs, 1.0, np.nan)
    scores["anatomy"] = [base, score(always, "every pair excitatory (+1, constant)")]
    signed = None
    if signs is not None:
        signed, counts = signed_by_transmitters(connectome, names, signs)
        sign_note = (sign_note + " " if sign_note else "") + (
            f"{counts['signed_by_data']} of {counts['chemical_edges']} chemical edges signed by the data, "
            f"{counts['sign_flipped']} flipped; inhibitory chemical edges {counts['inhibitory_before']} -> "
            f"{counts['inhibitory_after']}.")
        signed_base = score(direct_weights(signed, names), "anatomical weights, transmitter signs")
        signed_shuffles = []
        if shuffle_signed:
            signed_shuffles = [degree_preserving_shuffle(signed, seed + 1 + k, n_swaps_per_edge=n_swaps_per_edge)
                               for k in range(n_shuffles)]
            signed_base = with_null(signed_base, [all_statistics(direct_weights(s, names), atlas.dff, pairs,
                                                                 significant) for s in signed_shuffles])
        scores["anatomy"].append(signed_base)

    responses: dict[str, np.ndarray] = {}
    diverged_by_model: dict[str, dict[str, int]] = {}
    step_by_model: dict[str, float] = {}
    for model in models:
        t0 = time.perf_counter()
        diverged: dict[str, int] = {}

        def run(c: Connectome, model: str = model, diverged: dict = diverged) -> np.ndarray:
            net = compile_network(c, model, readout=None, dt_s=dt_s.get(model))
            step_by_model[model] = float(net.dt_s)
            block = simulate_responses(net, stim_cells, protocol, recorded=resp_cells, seed=seed)
            bad = ~np.isfinite(block)
            if bad.any():
                # a model whose state diverged (NaN/inf) for a pair: no measurable response,
                # scored as silent so that every network is scored on the same pairs; counted
                diverged[c.name or "network"] = int(bad.sum())
                block = np.where(bad, 0.0, block)
            return to_atlas_space(block, resp_atlas, stim_atlas, len(atlas.neuron_ids))

        real_resp = run(connectome)
        if progress:
            progress(f"{model}: real network")
        null_stats = []
        for k, s in enumerate(shuffles):
            null_stats.append(all_statistics(run(s), atlas.dff, pairs, significant))
            if progress:
                progress(f"{model}: shuffle {k + 1}/{n_shuffles}")
        model_scores = [with_null(score(real_resp, "simulated, real network"), null_stats)]
        if signed is not None:
            signed_score = score(run(signed), "simulated, transmitter signs")
            if progress:
                progress(f"{model}: transmitter-signed network")
            if signed_shuffles:
                signed_null = []
                for k, s in enumerate(signed_shuffles):
                    signed_null.append(all_statistics(run(s), atlas.dff, pairs, significant))
                    if progress:
                        progress(f"{model}: signed shuffle {k + 1}/{n_shuffles}")
                signed_score = with_null(signed_score, signed_null)
            model_scores.append(signed_score)
        scores[model] = model_scores
        responses[model] = real_resp
        if diverged:
            diverged_by_model[model] = diverged
        timings[model] = time.perf_counter() - t0

    return AtlasValidation(
        atlas=atlas, names=names, pairs=pairs, significant=significant, protocol=protocol,
        n_shuffles=n_shuffles, seed=seed, connectome=connectome.name or connectome.source,
        scores=scores, responses=responses, anatomy=anatomy, sign_note=sign_note, timings_s=timings,
        diverged=diverged_by_model, dt_s=step_by_model, dt_given=tuple(m for m in models if m in dt_s),
    )


def simulations_per_model(n_shuffles: int, with_signs: bool, shuffle_signed: bool = False) -> int:
    """Simulations one model runs: the real network, its shuffles, the signed network (and its shuffles)."""
    return 1 + n_shuffles + int(with_signs) * (1 + (n_shuffles if shuffle_signed else 0))


__all__ = ["ANATOMY_CLASSES", "AtlasValidation", "PredictionScore", "direct_weights", "signed_by_transmitters",
           "simulations_per_model", "to_atlas_space", "validate_atlas"]
