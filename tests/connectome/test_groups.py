"""Named groups: kinds, transmitters, the paper's Table 1, sensor presets, sides."""

from __future__ import annotations

import pytest

from worminator.connectome import load
from worminator.connectome.groups import SENSORY_PRESETS, TABLE1, derive_groups, list_groups
from worminator.connectome.types import CellInfo, Connectome


@pytest.fixture(scope="module")
def celegans() -> Connectome:
    return load("celegans")


@pytest.fixture(scope="module")
def groups(celegans) -> dict[str, tuple[str, ...]]:
    return derive_groups(celegans)


def _in_order(c: Connectome, members) -> bool:
    idx = [c.index[m] for m in members]
    return idx == sorted(idx)


def test_table1_gaba(groups):
    expected = (
        {f"DD{i}" for i in range(1, 7)} | {f"VD{i}" for i in range(1, 14)}
        | {"RMED", "RMEV", "RMEL", "RMER", "AVL", "DVB", "RIS"}
    )
    assert set(groups["table1-gaba"]) == expected


def test_table1_serotonin_and_dopamine(groups):
    assert set(groups["table1-serotonin"]) == {"NSML", "NSMR", "RIH", "ADFL", "ADFR", "AIML", "AIMR"}
    assert set(groups["table1-dopamine"]) == {"ADEL", "ADER"}


def test_annotation_gaba_differs_from_table1_as_documented(groups):
    gaba, table1 = set(groups["gaba"]), set(groups["table1-gaba"])
    assert table1 <= gaba  # Wang et al. 2024 keeps every Table 1 cell GABAergic...
    assert gaba - table1 == {"ALA", "AVJL", "AVJR", "RIBL", "RIBR", "SMDDL", "SMDDR", "SMDVL", "SMDVR"}
    # ...while Table 1's serotonin list has RIH and AIM, which only take serotonin up.
    assert {"RIH", "AIML", "AIMR"}.isdisjoint(groups["serotonin"])
    assert {"HSNL", "HSNR", "NSML", "ADFL"} <= set(groups["serotonin"])


def test_kind_groups(celegans, groups):
    assert len(groups["muscle"]) == 97 and len(groups["neurons"]) == 300
    assert set(groups["neurons"]).isdisjoint(groups["muscle"])
    assert set(groups["sensory"]) | set(groups["interneuron"]) | set(groups["motor"]) == set(groups["neurons"])
    assert "ASHL" in groups["sensory"] and "AVAL" in groups["interneuron"] and "VB1" in groups["motor"]


def test_transmitter_groups_and_aliases(groups):
    assert groups["serotonergic"] == groups["serotonin"]
    assert groups["dopaminergic"] == groups["dopamine"]
    assert groups["gabaergic"] == groups["gaba"]
    assert set(groups["dopamine"]) == {"ADEL", "ADER", "CEPDL", "CEPDR", "CEPVL", "CEPVR", "PDEL", "PDER"}
    assert "DA1" in groups["cholinergic"] and "AVAL" in groups["cholinergic"]
    assert "ASHL" in groups["glutamatergic"]
    assert set(groups["octopamine"]) == {"RICL", "RICR"}
    assert set(groups["tyramine"]) == {"RIML", "RIMR"}


def test_sensory_presets(groups):
    assert set(groups["nose-touch"]) == set(SENSORY_PRESETS["nose-touch"][1])
    assert set(groups["nose-touch"]) == {
        "FLPL", "FLPR", "ASHL", "ASHR", "IL1VL", "IL1VR", "OLQDL", "OLQDR", "OLQVL", "OLQVR"}
    assert set(groups["food"]) == {"ADFL", "ADFR", "ASGL", "ASGR", "ASIL", "ASIR", "ASJL", "ASJR"}


def test_sides(groups):
    assert "ASHL" in groups["left"] and "MDL07" in groups["left"] and "MVL10" in groups["left"]
    assert "ASHR" in groups["right"] and "MVR24" in groups["right"]
    assert set(groups["left"]).isdisjoint(groups["right"])
    assert "AVL" not in groups["left"] and "RMED" not in groups["left"]


def test_members_in_connectome_order(celegans, groups):
    for members in groups.values():
        assert members and _in_order(celegans, members)


def test_list_groups_each_once_with_aliases(celegans, groups):
    listed = list_groups(celegans)
    names = [g.name for g in listed]
    assert len(names) == len(set(names))
    aliases = {a for g in listed for a in g.aliases}
    assert set(names) | aliases == set(groups)
    serotonin = next(g for g in listed if g.name == "serotonin")
    assert "serotonergic" in serotonin.aliases and serotonin.description


def test_only_non_empty_groups():
    c = Connectome.from_edges([("ASHL", "AVAL", 1.0)], name="tiny")
    from worminator.connectome.annotations import annotate

    g = derive_groups(annotate(c))
    assert "muscle" not in g and "octopamine" not in g and "table1-dopamine" not in g
    assert g["nose-touch"] == ("ASHL",)
    assert g["neurons"] == ("ASHL", "AVAL")


def test_unknown_graph_still_has_neurons_and_busbice_muscles():
    c = Connectome.from_edges([("n1", "n2", 1.0), ("n2", "MDL03", 2.0)], name="synthetic")
    from worminator.connectome.annotations import annotate

    g = derive_groups(annotate(c))
    assert g["neurons"] == ("n1", "n2") and g["muscle"] == ("MDL03",)


def test_transmitters_from_file_metadata():
    info = {"a": CellInfo(neurotransmitter="Serotonin_Acetylcholine"),
            "b": CellInfo(neurotransmitter="FMRFamide"),
            "c": CellInfo(neurotransmitter="Octapamine")}
    g = derive_groups(Connectome.from_edges([("a", "b", 1.0), ("b", "c", 1.0)], info=info, name="m"))
    assert g["serotonin"] == ("a",) and g["cholinergic"] == ("a",)
    assert g["fmrfamide"] == ("b",)
    assert g["octopamine"] == ("c",)  # the OpenWorm tables' misspelling


def test_table1_presets_are_classes():
    assert TABLE1["table1-gaba"] == ("AVL", "DD", "DVB", "RIS", "RME", "VD")
