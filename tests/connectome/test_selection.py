"""Cell selection: names, globs, groups, classes, lists, exclusions, errors."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import load
from worminator.connectome.selection import parse_spec, select, select_names
from worminator.connectome.types import Connectome
from worminator.errors import SelectionError, WorminatorError


@pytest.fixture(scope="module")
def c() -> Connectome:
    return load("celegans")


def names(c, spec) -> set[str]:
    return set(select_names(c, spec))


def test_result_is_sorted_unique_int64(c):
    idx = select(c, ["VD*", "VD1", "@gaba", "VD3"])
    assert idx.dtype == np.int64 and idx.ndim == 1
    assert (np.diff(idx) > 0).all()
    assert c.select("AVAL").tolist() == [c.index["AVAL"]]  # Connectome.select delegates


def test_exact_name(c):
    assert names(c, "AVAL") == {"AVAL"}
    assert names(c, "AVL") == {"AVL"}  # a cell of its own, not a class of AVL*


def test_globs(c):
    assert names(c, "VD*") == {f"VD{i}" for i in range(1, 14)}
    assert names(c, "DD?") == {f"DD{i}" for i in range(1, 7)}
    assert names(c, "MDL0[1-3]") == {"MDL01", "MDL02", "MDL03"}
    # the data spells DD1, Cook et al. DD01: a glob matches either spelling
    assert names(c, "DD0?") == {f"DD{i}" for i in range(1, 7)}
    assert names(c, "VD1?") == {"VD10", "VD11", "VD12", "VD13"}


def test_groups_with_and_without_at(c):
    assert names(c, "gaba") == names(c, "@gaba") == set(c.groups()["gaba"])
    assert names(c, "GABA") == names(c, "gaba")  # group names are case-insensitive
    assert names(c, "serotonergic") == names(c, "serotonin")
    assert names(c, "@table1-*") == (
        names(c, "table1-gaba") | names(c, "table1-serotonin") | names(c, "table1-dopamine"))


def test_classes(c):
    assert names(c, "DD") == {f"DD{i}" for i in range(1, 7)}
    assert names(c, "RME") == {"RMED", "RMEV", "RMEL", "RMER"}
    assert names(c, "ADF") == {"ADFL", "ADFR"}
    assert names(c, "IL1") == {"IL1L", "IL1R", "IL1DL", "IL1DR", "IL1VL", "IL1VR"}
    assert names(c, "MDL") == {f"MDL{i:02d}" for i in range(1, 25)}


def test_padded_spelling(c):
    assert names(c, "DD01") == {"DD1"}
    assert names(c, "VD13") == {"VD13"}


def test_lists_and_commas(c):
    assert names(c, "ASHL, ASHR,AVAL") == {"ASHL", "ASHR", "AVAL"}
    assert names(c, ["ASHL", "DD", "food"]) == {"ASHL"} | names(c, "DD") | names(c, "food")
    assert names(c, ("RME", "RMED")) == names(c, "RME")
    assert names(c, np.array(["AVAL", "AVAR"])) == {"AVAL", "AVAR"}


def test_exclusion(c):
    assert names(c, "VD*, -VD13, !VD1") == {f"VD{i}" for i in range(2, 13)}
    assert names(c, "-VD1, VD*") == names(c, "VD*, -VD1")  # order does not matter
    everything_but_muscles = names(c, "-muscle")
    assert everything_but_muscles == names(c, "neurons")
    assert names(c, ["table1-gaba", "-DD"]) == names(c, "table1-gaba") - names(c, "DD")


def test_unknown_name_suggests(c):
    with pytest.raises(SelectionError, match=r"unknown cell 'AVAQ' in celegans; did you mean .*AVA") as e:
        select(c, "AVAQ")
    assert isinstance(e.value, WorminatorError) and "\n" not in str(e.value)
    with pytest.raises(SelectionError, match=r"did you mean .*gaba"):
        select(c, "gabba")
    with pytest.raises(SelectionError, match="'NOPE'"):
        select(c, ["AVAL", "NOPE"])  # one bad token spoils the selection


def test_glob_or_group_matching_nothing(c):
    with pytest.raises(SelectionError, match=r"pattern 'XYZ\*' matches no cell in celegans"):
        select(c, "XYZ*")
    with pytest.raises(SelectionError, match=r"unknown group '@nosuch'"):
        select(c, "@nosuch")
    with pytest.raises(SelectionError, match="matches no group"):
        select(c, "@zzz*")


def test_known_group_without_members():
    tiny = load("celegans").replace(cells=("ASHL", "AVAL"), pre=[0], post=[1], weight=[1.0],
                                    synapse_class=None, info=None)
    with pytest.raises(SelectionError, match="group 'octopamine' has no members"):
        select(tiny, "@octopamine")


@pytest.mark.parametrize("spec", ["", " , ", [], ["", " "]])
def test_empty_selection(c, spec):
    with pytest.raises(SelectionError, match="empty cell selection"):
        select(c, spec)


@pytest.mark.parametrize("spec", [3, [1, 2], None])
def test_wrong_type(c, spec):
    with pytest.raises(SelectionError, match="cell selection"):
        select(c, spec)


def test_lone_minus():
    with pytest.raises(SelectionError, match="removes nothing"):
        parse_spec("AVAL, -")


def test_synthetic_graph_classes_and_names():
    g = Connectome.from_edges([("n1", "n2", 1.0), ("cellL", "cellR", 1.0)], name="syn")
    assert set(select_names(g, "cell")) == {"cellL", "cellR"}  # pair rule without any table
    assert set(select_names(g, "n*")) == {"n1", "n2"}
    assert set(select_names(g, "neurons")) == {"n1", "n2", "cellL", "cellR"}
