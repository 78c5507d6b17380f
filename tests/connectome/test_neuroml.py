"""NeuroML 2 networks: populations to cells, projections to chemical/electrical edges."""

from __future__ import annotations

import re

import neuroml as nml
import numpy as np
import pytest

from worminator.connectome.neuroml import document_to_connectome, parse_neuroml
from worminator.connectome.readers import read_connectome
from worminator.errors import ConnectomeError


def edges_of(c):
    return {
        (c.cells[a], c.cells[b], str(k)): float(w)
        for a, b, w, k in zip(c.pre, c.post, c.weight, c.synapse_class, strict=True)
    }


@pytest.mark.parametrize("filename", ["small.nml", "small.net.nml", "small.xml"])
def test_populations_and_every_connection_form(
    tmp_path, filename, small_nml_document, write_nml, nml_cells, nml_edges
):
    path = write_nml(small_nml_document, tmp_path / filename)
    c = read_connectome(path)
    assert c.cells == nml_cells
    assert edges_of(c) == nml_edges
    assert c.name == "small_net"
    assert c.source == str(path)


def test_population_properties_and_locations_become_cell_info(tmp_path, small_nml_document, write_nml):
    c = read_connectome(write_nml(small_nml_document, tmp_path / "m.nml"))
    aval = c.info["AVAL"]
    assert (aval.kind, aval.neurotransmitter, aval.position_um) == ("interneuron", "Glutamate", (1.5, -2.0, 3.0))
    assert aval.extra == {"color": "1 0 0", "component": "GenericNeuronCell"}
    assert c.info["VB[2]"].kind == "motor" and c.info["VB[2]"].position_um == (2.0, 0.0, 0.0)
    # No type property: the kind comes from the component name, no position without instances.
    assert c.info["DD[0]"].kind == "muscle" and c.info["DD[0]"].position_um is None


def test_gap_junction_listed_both_ways_sums(small_nml_document, nml_edges):
    network = small_nml_document.networks[0]
    network.electrical_projections.append(
        nml.ElectricalProjection(
            id="AVAR_AVAL_gj",
            presynaptic_population="AVAR",
            postsynaptic_population="AVAL",
            electrical_connection_instance_ws=[
                nml.ElectricalConnectionInstanceW(
                    id=0, pre_cell="../AVAR/0/GenericNeuronCell",
                    post_cell="../AVAL/0/GenericNeuronCell", synapse="gj", weight=0.25,
                )
            ],
        )
    )
    c = document_to_connectome(small_nml_document, source="memory")
    edges = edges_of(c)
    assert edges[("AVAL", "AVAR", "electrical")] == edges[("AVAR", "AVAL", "electrical")] == 0.75


def test_parse_from_bytes_matches_file(tmp_path, small_nml_document, write_nml, nml_edges):
    path = write_nml(small_nml_document, tmp_path / "b.nml")
    c = parse_neuroml(path.read_bytes(), source="bytes")
    assert edges_of(c) == nml_edges and c.source == "bytes"


def test_synaptic_connection_and_instance_ids_out_of_order(tmp_path, write_nml):
    population = nml.Population(
        id="P", component="c", size=2, type="populationList",
        instances=[nml.Instance(id=5), nml.Instance(id=2)],
    )
    network = nml.Network(
        id="n",
        populations=[population],
        synaptic_connections=[nml.SynapticConnection(from_="P[5]", to="P[2]", synapse="s")],
    )
    c = read_connectome(write_nml(nml.NeuroMLDocument(id="d", networks=[network]), tmp_path / "s.nml"))
    assert c.cells == ("P[5]", "P[2]")
    assert edges_of(c) == {("P[5]", "P[2]", "chemical"): 1.0}


# --------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------
def raises_for(path, pattern):
    with pytest.raises(ConnectomeError) as info:
        read_connectome(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message, message
    assert re.search(pattern, message), message


def _one_projection(pre_cell: str, post_cell: str, weight=1.0):
    pops = [nml.Population(id=p, component="c", size=1) for p in ("A", "B")]
    projection = nml.Projection(
        id="proj", presynaptic_population="A", postsynaptic_population="B", synapse="s",
        connection_wds=[nml.ConnectionWD(id=0, pre_cell_id=pre_cell, post_cell_id=post_cell,
                                         weight=weight, delay="0ms")],
    )
    return nml.NeuroMLDocument(id="d", networks=[nml.Network(id="n", populations=pops, projections=[projection])])


@pytest.mark.parametrize(
    ("pre", "post", "weight", "pattern"),
    [
        ("../A/0/c", "../B/3/c", 1.0, r"projection proj: no cell 3 in population B"),
        ("../A/0/c", "../Q/0/c", 1.0, r"cell reference '\.\./Q/0/c' is not in population B"),
        ("nonsense", "../B/0/c", 1.0, r"cannot read cell reference 'nonsense'"),
        ("../A/0/c", "../B/0/c", float("nan"), r"edge A -> B has weight nan \(not a finite number\)"),
    ],
)
def test_bad_connections(tmp_path, write_nml, pre, post, weight, pattern):
    raises_for(write_nml(_one_projection(pre, post, weight), tmp_path / "bad.nml"), pattern)


def test_projection_to_unknown_population(tmp_path, write_nml):
    doc = _one_projection("../A/0/c", "../B/0/c")
    doc.networks[0].projections[0].postsynaptic_population = "Q"
    doc.networks[0].projections[0].connection_wds[0].post_cell_id = "../Q/0/c"
    raises_for(write_nml(doc, tmp_path / "q.nml"), r"projection proj: unknown population Q")


def test_population_without_size_or_instances(tmp_path, write_nml):
    doc = nml.NeuroMLDocument(id="d", networks=[nml.Network(id="n", populations=[nml.Population(id="A", component="c")])])
    raises_for(write_nml(doc, tmp_path / "p.nml"), r"population A has neither instances nor a size")


def test_absurd_population_size(tmp_path):
    path = tmp_path / "huge.nml"
    path.write_text(
        '<neuroml xmlns="http://www.neuroml.org/schema/neuroml2" id="d"><network id="n">'
        '<population id="A" component="c" size="999999999999"/></network></neuroml>'
    )
    raises_for(path, r"population A has size 999999999999")


def test_no_network(tmp_path, write_nml):
    raises_for(write_nml(nml.NeuroMLDocument(id="d"), tmp_path / "n.nml"), r"has no <network>")


def test_empty_network(tmp_path, write_nml):
    doc = nml.NeuroMLDocument(id="d", networks=[nml.Network(id="n")])
    raises_for(write_nml(doc, tmp_path / "e.nml"), r"no cells")


@pytest.mark.parametrize(
    ("content", "pattern"),
    [
        (b"<neuroml><network id='n'>", r"malformed NeuroML \(.*line 1"),
        (b"<notneuroml/>", r"not a NeuroML 2 document"),
        (b"", r"malformed NeuroML"),
        (b"<neuroml xmlns='http://www.neuroml.org/schema/neuroml2'><network id='n'>"
         b"<population id='A' component='c' size='many'/></network></neuroml>", r"malformed NeuroML"),
    ],
)
def test_malformed_neuroml(tmp_path, content, pattern):
    path = tmp_path / "m.nml"
    path.write_bytes(content)
    raises_for(path, pattern)


# --------------------------------------------------------------------------------------
# Files shipped by cect / c302
# --------------------------------------------------------------------------------------
def test_reads_shipped_networks(cect_neuroml_files):
    for path in cect_neuroml_files:
        c = read_connectome(path)
        assert c.n_cells > 0 and c.n_edges > 0, path
        electrical = c.weight_matrix(["electrical"]).toarray()
        np.testing.assert_array_equal(electrical, electrical.T)  # gap junctions are symmetric


def test_c302_network_names_cells_by_population(cect_neuroml_files):
    path = next((p for p in cect_neuroml_files if p.name == "c302_C2_FW.net.nml"), None)
    if path is None:
        pytest.skip("c302_C2_FW.net.nml not shipped")
    c = read_connectome(path)
    populations = re.findall(r'<population id="([^"]+)"', path.read_text())
    assert c.cells == tuple(populations)
    assert c.summary()["cells_by_kind"] == {"interneuron": 2, "motor": 37, "muscle": 95}
    assert c.info["DB1"].neurotransmitter == "Acetylcholine"
    assert set(np.unique(c.synapse_class)) == {"chemical", "electrical"}
