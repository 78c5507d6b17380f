"""Perturbations are values (compare, hash, print, serialise, compose) that change networks as stated."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worminator.connectome import load
from worminator.engine import compile_network
from worminator.errors import ConfigError, SelectionError
from worminator.experiments.perturbations import (
    Ablate,
    Compose,
    Lesion,
    ScaleWeights,
    WeightNoise,
    compose,
    from_dict,
    from_toml,
    parse_list,
    to_toml,
)


@pytest.fixture(scope="module")
def net():
    return compile_network(load("celegans"))


@pytest.fixture(scope="module")
def lif_net():
    return compile_network(load("celegans"), "lif")


# -- values -----------------------------------------------------------------------------
def test_equal_hashable_and_canonical_selection():
    assert Ablate("DD*,VD*") == Ablate(["VD*", "DD*"]) == Ablate(["VD*, DD*", "DD*"])
    assert hash(Ablate("DD*,VD*")) == hash(Ablate(["VD*", "DD*"]))
    assert Ablate("gaba") != Ablate("table1-gaba")
    assert WeightNoise(1, seed=2) == WeightNoise(1.0, seed=2) != WeightNoise(1.0, seed=3)
    assert len({Ablate("gaba"), Ablate(["gaba"]), Lesion(synapse_class="electrical")}) == 2
    with pytest.raises(AttributeError):
        Ablate("gaba").cells = ("x",)  # frozen


def test_print():
    p = Ablate("table1-gaba") + WeightNoise(std=0.5, relative=True, seed=3)
    assert str(p) == "ablate(table1-gaba) + weight_noise(std=0.5, relative, seed=3)"
    assert repr(Ablate("gaba")) == "Ablate(cells=('gaba',))"
    assert repr(p).startswith("Compose(Ablate(cells=('table1-gaba',)), WeightNoise(std=0.5, relative=True")
    assert str(Compose()) == "unmodified"
    assert str(Lesion(pre="AVA*", synapse_class="chemical")) == "lesion(AVA*->all, chemical)"
    assert str(ScaleWeights(2, post="VA*")) == "scale_weights(2, all->VA*)"


def test_compose_flattens_and_orders():
    a, b, c = Ablate("gaba"), Lesion(synapse_class="electrical"), WeightNoise(1, seed=0)
    assert (a + b) + c == a + (b + c) == compose(a, b, c)
    assert (a + b).steps == (a, b)
    assert a + b != b + a  # order matters
    assert list(compose(a, b)) == [a, b] and len(compose()) == 0


ALL = [
    Ablate("table1-gaba"),
    Ablate(["AVAL", "AVAR", "@serotonin"]),
    Lesion(pre="AVA*", post="VA*"),
    Lesion(synapse_class=["chemical", "electrical"]),
    ScaleWeights(0.5, synapse_class="electrical", integer=False),
    WeightNoise(2.0),
    WeightNoise(0.25, relative=True, seed=7, keep_sign=True, integer=True, pre="DD*"),
]


@pytest.mark.parametrize("p", ALL, ids=str)
def test_dict_and_toml_round_trip(p):
    assert from_dict(p.to_dict()) == p
    assert from_toml(to_toml(p)) == compose(p)
    assert p.to_dict()["type"] == type(p).type


def test_compose_round_trip():
    p = compose(*ALL)
    assert from_dict(p.to_dict()) == p
    assert from_toml(to_toml(p)) == p
    assert parse_list(p.to_list()) == p


@settings(max_examples=60, deadline=None)
@given(std=st.floats(0, 1e6, allow_nan=False), seed=st.none() | st.integers(0, 2**63),
       relative=st.booleans(), keep_sign=st.booleans(), integer=st.sampled_from(["auto", True, False]),
       pre=st.none() | st.lists(st.text("ABCDVLR*?,-", min_size=1, max_size=6), min_size=1, max_size=3))
def test_weight_noise_round_trip_any_values(std, seed, relative, keep_sign, integer, pre):
    try:
        p = WeightNoise(std, relative=relative, seed=seed, keep_sign=keep_sign, integer=integer, pre=pre)
    except ConfigError:  # e.g. a selection of only commas
        return
    assert from_toml(to_toml(p)) == compose(p)


@pytest.mark.parametrize("data, message", [
    ({"cells": ["gaba"]}, "missing 'type'"),
    ({"type": "ablat", "cells": ["gaba"]}, "unknown perturbation type 'ablat'"),
    ({"type": "ablate", "cell": ["gaba"]}, "has no setting 'cell'"),
    ({"type": "ablate"}, "ablate"),
    ({"type": "lesion"}, "lesion needs pre, post or synapse_class"),
    ({"type": "lesion", "synapse_class": "gap"}, "synapse_class must be one of"),
    ({"type": "weight_noise", "std": -1}, "std must be >= 0"),
    ({"type": "weight_noise", "std": "1"}, "std must be a number"),
    ({"type": "weight_noise", "std": 1, "seed": -3}, "seed must be a non-negative integer"),
    ({"type": "weight_noise", "std": 1, "relative": "yes"}, "relative must be true or false"),
    ({"type": "scale_weights", "factor": float("nan")}, "factor must be finite"),
    ({"type": "scale_weights", "factor": 2, "integer": "round"}, "integer must be"),
])
def test_bad_values_are_one_line_errors(data, message):
    with pytest.raises(ConfigError, match=message) as exc:
        from_dict(data)
    assert "\n" not in str(exc.value)


# -- effects ----------------------------------------------------------------------------
def test_ablate_removes_the_cells_edges_and_leaves_the_original(net):
    before = net.weight.copy()
    out = Ablate("table1-gaba").apply(net)
    gaba = net.select("table1-gaba")
    assert gaba.size == 26
    assert out.removed[gaba].all() and out.removed.sum() == 26
    assert not np.isin(out.pre, gaba).any() and not np.isin(out.post, gaba).any()
    touching = np.isin(net.pre, gaba) | np.isin(net.post, gaba)
    assert out.n_edges == net.n_edges - touching.sum()
    assert np.array_equal(net.weight, before) and not net.removed.any()
    assert out.cells == net.cells  # indices stay
    assert out.perturbations[-1].startswith("remove_cells(AVL,DD1")


def test_ablate_groups_by_transmitter(net):
    assert Ablate("gaba").apply(net).removed.sum() == net.select("gaba").size
    assert Ablate("table1-dopamine").apply(net).removed.sum() == net.select("ADE*").size
    with pytest.raises(SelectionError):
        Ablate("no-such-group").apply(net)


def test_lesion_removes_only_selected_edges(net):
    out = Lesion(synapse_class="electrical").apply(net)
    assert out.n_edges == int((net.synapse_class == "chemical").sum())
    assert set(out.synapse_class) == {"chemical"}
    out = Lesion(pre="AVAL", post="VA*").apply(net)
    ava, va = net.select("AVAL"), net.select("VA*")
    gone = np.isin(net.pre, ava) & np.isin(net.post, va)
    assert gone.sum() > 0 and out.n_edges == net.n_edges - gone.sum()
    assert not (np.isin(out.pre, ava) & np.isin(out.post, va)).any()


def test_scale_weights_scales_and_rounds_for_the_integer_model(net, lif_net):
    m = net.synapse_class == "electrical"
    out = ScaleWeights(0.5, synapse_class="electrical").apply(net)
    assert np.array_equal(out.weight[~m], net.weight[~m])
    assert np.array_equal(out.weight[m], np.rint(net.weight[m] * 0.5))  # busbice: half to even
    assert out.integer_weights()
    exact = ScaleWeights(0.5, synapse_class="electrical").apply(lif_net)
    assert np.array_equal(exact.weight[m], lif_net.weight[m] * 0.5)  # lif keeps fractions
    assert np.array_equal(ScaleWeights(0.5, integer=False).apply(net).weight, net.weight * 0.5)


def test_weight_noise_is_normal_around_the_weights(lif_net):
    w = lif_net.weight
    out = WeightNoise(2.0, seed=11).apply(lif_net)
    d = out.weight - w
    # 3927 draws: mean 0 and SD 2 within a few standard errors
    assert abs(d.mean()) < 4 * 2 / np.sqrt(w.size)
    assert abs(d.std() - 2.0) < 0.1
    rel = WeightNoise(0.5, relative=True, seed=11).apply(lif_net)
    z = (rel.weight - w) / np.abs(w)
    assert abs(z.std() - 0.5) < 0.03
    # the same seed scales the same draws
    assert np.allclose(WeightNoise(4.0, seed=11).apply(lif_net).weight - w, 2 * d)


def test_weight_noise_signs(lif_net):
    w = lif_net.weight
    free = WeightNoise(3.0, seed=1).apply(lif_net).weight
    assert (np.sign(free) != np.sign(w)).sum() > 100  # signs flip by default
    kept = WeightNoise(3.0, seed=1, keep_sign=True).apply(lif_net).weight
    assert np.all(np.sign(kept[w != 0]) == np.sign(w[w != 0]))
    # truncated normal: for w = 1, sigma = 3 the mean of N(1, 3) on (0, inf) is about 2.97
    ones = kept[w == 1]
    assert ones.size > 500 and abs(ones.mean() - 2.97) < 0.25


def test_weight_noise_rounds_for_busbice(net):
    out = WeightNoise(1.5, seed=4).apply(net)
    assert out.integer_weights()
    assert np.array_equal(out.weight, np.rint(WeightNoise(1.5, seed=4, integer=False).apply(net).weight))


def test_weight_noise_seed_and_run_seed(net):
    own = WeightNoise(1.0, seed=5)
    assert np.array_equal(own.apply(net).weight, own.apply(net, seed=99).weight)  # own seed wins
    free = WeightNoise(1.0)
    with pytest.raises(ConfigError, match="needs a seed"):
        free.apply(net)
    a, b = free.apply(net, seed=1), free.apply(net, seed=2)
    assert not np.array_equal(a.weight, b.weight)
    assert np.array_equal(a.weight, free.apply(net, seed=1).weight)
    assert np.array_equal(compose(free).apply(net, seed=1).weight, a.weight)
    assert "run seed 1" in a.perturbations[-1]
    # two unseeded steps in one composition draw different streams
    two = compose(WeightNoise(1.0, pre="AVA*"), WeightNoise(1.0, pre="AVB*")).apply(net, seed=1)
    assert two.n_edges == net.n_edges


def test_noise_on_selected_edges_only(lif_net):
    out = WeightNoise(1.0, seed=3, synapse_class="chemical").apply(lif_net)
    m = lif_net.synapse_class == "chemical"
    assert np.array_equal(out.weight[~m], lif_net.weight[~m])
    assert not np.array_equal(out.weight[m], lif_net.weight[m])


def test_compose_applies_in_order(net):
    p = Ablate("table1-gaba") + Lesion(synapse_class="electrical")
    out = p.apply(net)
    ref = net.remove_cells("table1-gaba").remove_edges(synapse_class="electrical")
    assert np.array_equal(out.pre, ref.pre) and np.array_equal(out.weight, ref.weight)
    assert np.array_equal(out.removed, ref.removed)
    assert Compose().apply(net) is net
