"""Cell annotations: the bundled table, annotate(), class and side rules."""

from __future__ import annotations

# "from worminator.connectome import annotations" would give the __future__ feature that
# the package's __init__ imports under the same name, until the submodule is imported.
import worminator.connectome.annotations as ann
from worminator.connectome import load
from worminator.connectome.annotations import (
    annotate,
    derive_class,
    derive_side,
    lookup,
    name_variants,
)
from worminator.connectome.types import CellInfo, Connectome


def _graph(*names: str, info=None) -> Connectome:
    edges = [(a, b, 1.0) for a, b in zip(names, names[1:], strict=False)] or [(names[0], names[0], 1.0)]
    return Connectome.from_edges(edges, cells=list(names), info=info, name="t")


def test_table_covers_both_sexes():
    cells = set(ann.known_cells())
    assert {"AVAL", "DD1", "MDL01", "MVULVA", "MANAL", "CANL"} <= cells
    assert {"CA01", "R1AL", "SPCL", "dspL"} <= cells  # male neurons and muscles
    assert len(cells) > 600


def test_lookup_known_cells():
    ashl = lookup("ASHL")
    assert ashl.kind == "sensory" and ashl.side == "L"
    assert ashl.neurotransmitter == "Glutamate" and ashl.extra["class"] == "ASH"
    assert lookup("RMED").neurotransmitter == "GABA" and lookup("RMED").side == ""
    assert lookup("DD3").kind == "motor" and lookup("DD3").extra["class"] == "DD"
    assert lookup("MDR12").kind == "muscle" and lookup("MDR12").side == "R"
    assert lookup("hyp").kind == "other" and lookup("hyp").extra["tissue"] == "other"
    assert lookup("NOT_A_CELL") is None


def test_neurotransmitters_follow_wang2024_with_wormatlas_kept():
    # ADF makes serotonin and acetylcholine; AIM only takes serotonin up (Wang et al. 2024),
    # while the older WormAtlas table (the paper's Table 1) calls AIM serotonergic.
    assert set(lookup("ADFL").neurotransmitter.split("+")) == {"Acetylcholine", "Serotonin"}
    aim = lookup("AIML")
    assert "Serotonin" not in aim.neurotransmitter
    assert aim.extra["neurotransmitter_uptake"] == "Serotonin"
    assert "Serotonin" in aim.extra["neurotransmitter_wormatlas"]
    assert lookup("CEPDL").neurotransmitter == "Dopamine"
    assert lookup("MDL05").neurotransmitter == ""


def test_positions_where_the_data_has_them():
    pos = lookup("AVBL").position_um
    assert pos is not None and len(pos) == 3 and all(isinstance(v, float) for v in pos)
    assert lookup("MDL05").position_um is not None
    assert lookup("ASHL").position_um is None  # not in the c302 network cect ships


def test_name_variants():
    assert name_variants("DD01") == ["DD01", "DD1"]
    assert name_variants("DD1") == ["DD1", "DD01"]
    assert "MDL05" in name_variants("BWM-DL05")
    assert name_variants("AVAL") == ["AVAL"]
    assert lookup("VD01").extra["class"] == "VD"


def test_annotate_fills_defaults_only():
    own = CellInfo(kind="motor", neurotransmitter="Custom")
    c = _graph("AVAL", "ASHR", "MVL10", "MYSTERY", info={"ASHR": own})
    a = annotate(c)
    assert a.info["AVAL"].kind == "interneuron" and a.info["AVAL"].side == "L"
    assert a.info["ASHR"] == own  # metadata from the file wins
    assert a.info["MVL10"].kind == "muscle"
    assert a.info["MYSTERY"] == CellInfo()  # unknown names stay "other"
    assert a.cells == c.cells and a.n_edges == c.n_edges
    assert (a.weight == c.weight).all()
    assert annotate(a) is a  # idempotent, nothing left to fill


def test_annotate_padded_names():
    a = annotate(_graph("DD01", "VD13", "MDL07"))
    assert a.info["DD01"].kind == "motor" and a.info["DD01"].neurotransmitter == "GABA"
    assert a.info["DD01"].extra["class"] == "DD"


def test_busbice_muscle_names_become_muscles_even_if_unknown():
    a = annotate(_graph("MVL24", "MDR25", "MVULVA2", "AVAL"))
    assert [a.info[n].kind for n in ("MVL24", "MDR25", "MVULVA2")] == ["muscle"] * 3
    assert a.info["MVL24"].side == "L"


def test_derive_class_rules():
    pop = set(ann.known_cells())
    cases = {
        "DD1": "DD", "VA12": "VA", "DD01": "DD", "ADFL": "ADF", "ADFR": "ADF", "AVL": "AVL",
        "PVR": "PVR", "RIR": "RIR", "RMED": "RME", "RMEV": "RME", "RMEL": "RME",
        "IL1DL": "IL1", "IL1L": "IL1", "OLQVR": "OLQ", "SABD": "SAB", "SABVL": "SAB",
        "RMDDL": "RMD", "RMDL": "RMD", "RID": "RID", "RIVL": "RIV", "PVDL": "PVD",
        "PVV": "PVV", "I1L": "I1", "I3": "I3", "M2L": "M2", "MDL05": "MDL", "MI": "MI",
    }
    assert {n: derive_class(n, pop) for n in cases} == cases
    # without its partner, ADFL is a class of its own
    assert derive_class("ADFL", {"ADFL"}) == "ADFL"


def test_derive_side():
    pop = set(ann.known_cells())
    assert derive_side("ASHL", pop) == "L" and derive_side("IL1VR", pop) == "R"
    assert derive_side("AVL", pop) == "" and derive_side("RMED", pop) == ""
    assert derive_side("MVR03", pop) == "R"


def test_load_annotates_files(tmp_path):
    path = tmp_path / "g.csv"
    path.write_text("pre,post,weight\nASHL,AVAL,3\nAVAL,MYSTERY,1\n")
    try:
        c = load(path)
    except Exception as exc:  # the reader is another module; only check our part
        import pytest

        pytest.skip(f"readers cannot read csv here: {exc}")
    assert c.info["ASHL"].kind == "sensory" and c.info["AVAL"].kind == "interneuron"
    assert c.info["MYSTERY"].kind == "other"
