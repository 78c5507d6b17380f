"""read_connectome / write_connectome: every format, node order, summing, metadata, errors."""

from __future__ import annotations

import bz2
import gzip
import io
import json
import math
import re
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from networkx.readwrite import json_graph

from worminator.connectome.readers import (
    FORMATS,
    SUFFIX_FORMATS,
    graph_to_connectome,
    normalise_kind,
    normalise_synapse_class,
    parse_connectome,
    read_connectome,
    write_connectome,
)
from worminator.connectome.types import CellInfo, Connectome
from worminator.errors import ConnectomeError, WorminatorError


def edges_of(c: Connectome) -> dict[tuple[str, str, str], float]:
    """(pre, post, class) -> weight of a connectome (already summed by Connectome)."""
    return {
        (c.cells[a], c.cells[b], str(k)): float(w)
        for a, b, w, k in zip(c.pre, c.post, c.weight, c.synapse_class, strict=True)
    }


# --------------------------------------------------------------------------------------
# NetworkX formats written by NetworkX itself
# --------------------------------------------------------------------------------------
def _write_graphml(g, path):
    nx.write_graphml(g, path)


def _write_gexf(g, path):
    nx.write_gexf(g, path)


def _write_gml(g, path):
    nx.write_gml(g, path)


def _write_node_link(g, path):
    path.write_text(json.dumps(json_graph.node_link_data(g, edges="edges")))


def _write_node_link_links(g, path):
    path.write_text(json.dumps(json_graph.node_link_data(g, edges="links")))


def _write_adjacency(g, path):
    path.write_text(json.dumps(json_graph.adjacency_data(g)))


def _write_pajek(g, path):
    # Pajek keeps no node attributes (NetworkX warns about each); write the bare graph.
    bare = nx.MultiDiGraph()
    bare.add_nodes_from(g.nodes)
    bare.add_edges_from(g.edges(data=True))
    nx.write_pajek(bare, path)


NODE_FORMATS = {
    "x.graphml": _write_graphml,
    "x.graphml.gz": _write_graphml,  # NetworkX compresses by suffix
    "x.gexf": _write_gexf,
    "x.gml": _write_gml,
    "x.json": _write_node_link,
    "links.json": _write_node_link_links,
    "adjacency.json": _write_adjacency,
    "x.net": _write_pajek,
    "x.paj": _write_pajek,
}


@pytest.mark.parametrize("filename", sorted(NODE_FORMATS))
def test_networkx_format_keeps_node_order_and_sums_parallel_edges(
    tmp_path, filename, ordered_graph, ordered_cells, ordered_edges
):
    path = tmp_path / filename
    NODE_FORMATS[filename](ordered_graph, path)
    c = read_connectome(path)
    assert c.cells == ordered_cells
    assert edges_of(c) == ordered_edges
    assert c.source == str(path)


@pytest.mark.parametrize("filename", ["x.graphml", "x.gexf", "x.gml", "x.json"])
def test_node_attributes_become_cell_info(tmp_path, filename, ordered_graph):
    NODE_FORMATS[filename](ordered_graph, tmp_path / filename)
    info = read_connectome(tmp_path / filename).info
    assert info["VD1"] == CellInfo(kind="motor", side="", neurotransmitter="GABA")
    assert info["AVAL"].kind == "interneuron" and info["AVAL"].side == "L"
    assert info["AVAL"].neurotransmitter == "Acetylcholine"
    assert info["MDL07"].kind == "muscle"
    assert info["ADAL"].kind == "sensory" and info["ADAL"].extra["lineage"] == "AB"
    assert info["ISO"] == CellInfo()


def test_cytoscape_json(tmp_path, ordered_graph, ordered_cells, ordered_edges):
    path = tmp_path / "cy.json"
    path.write_text(json.dumps(json_graph.cytoscape_data(ordered_graph)))
    c = read_connectome(path)
    assert c.cells == ordered_cells
    assert edges_of(c) == ordered_edges


@pytest.mark.parametrize("suffix", [".edgelist", ".edges", ".txt"])
def test_edgelist_with_data_dicts(tmp_path, suffix, ordered_graph, ordered_cells, ordered_edges):
    path = tmp_path / f"x{suffix}"
    nx.write_edgelist(ordered_graph, path, data=True)
    c = read_connectome(path)
    # write_edgelist goes through the adjacency (by source, in node order), so the first
    # appearances in the file are VD1 -> MDL07, then AVAL -> VD1, then ADAL -> AVAL.
    assert c.cells == ("VD1", "MDL07", "AVAL", "ADAL")
    assert edges_of(c) == ordered_edges


def test_weighted_edgelist_and_class_column(tmp_path):
    path = tmp_path / "w.txt"
    path.write_text(
        "# pre post weight [class]\n"
        "B A 2\n"
        "\n"
        "A B 1.5 gap_junction  # trailing comment\n"
        "B A 3\n"
        "A A -1 chemical\n"
    )
    c = read_connectome(path)
    assert c.cells == ("B", "A")
    assert edges_of(c) == {("B", "A", "chemical"): 5.0, ("A", "B", "electrical"): 1.5,
                           ("A", "A", "chemical"): -1.0}


def test_networkx_weighted_edgelist_writer(tmp_path, ordered_graph):
    path = tmp_path / "w.edgelist"
    nx.write_weighted_edgelist(ordered_graph, path)
    c = read_connectome(path)
    assert edges_of(c) == {("AVAL", "VD1", "chemical"): 5.0, ("ADAL", "AVAL", "chemical"): -1.5,
                           ("VD1", "MDL07", "chemical"): 4.0, ("MDL07", "MDL07", "chemical"): 1.0}


def test_undirected_graph_is_read_as_both_directions(tmp_path):
    g = nx.Graph()
    g.add_nodes_from(["B", "A", "C"])
    g.add_edge("A", "B", weight=2)
    g.add_edge("C", "C", weight=7)  # an undirected self-loop is one edge, not two
    nx.write_graphml(g, tmp_path / "u.graphml")
    c = read_connectome(tmp_path / "u.graphml")
    assert c.cells == ("B", "A", "C")
    assert edges_of(c) == {("A", "B", "chemical"): 2.0, ("B", "A", "chemical"): 2.0,
                           ("C", "C", "chemical"): 7.0}


def test_gexf_and_gml_nodes_named_by_their_labels(tmp_path):
    gexf = tmp_path / "gephi.gexf"
    gexf.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<gexf xmlns="http://gexf.net/1.3" version="1.3"><graph defaultedgetype="directed">'
        '<nodes><node id="0" label="RIML"/><node id="1" label="AVBL"/></nodes>'
        '<edges><edge id="0" source="1" target="0" weight="3.5"/></edges></graph></gexf>'
    )
    c = read_connectome(gexf)
    assert c.cells == ("RIML", "AVBL")
    assert edges_of(c) == {("AVBL", "RIML", "chemical"): 3.5}
    gml = tmp_path / "ids.gml"
    gml.write_text(
        'graph [ directed 1 node [ id 7 label "RIML" ] node [ id 3 label "AVBL" ]\n'
        "edge [ source 3 target 7 weight 2 ] ]\n"
    )
    c = read_connectome(gml)
    assert c.cells == ("RIML", "AVBL")
    assert edges_of(c) == {("AVBL", "RIML", "chemical"): 2.0}


def test_gml_without_labels_uses_ids(tmp_path):
    gml = tmp_path / "nolabel.gml"
    gml.write_text("graph [ directed 1 node [ id 5 ] node [ id 2 ] edge [ source 5 target 2 weight 1 ] ]")
    c = read_connectome(gml)
    assert c.cells == ("5", "2")


def test_xml_suffix_is_sniffed(tmp_path, ordered_graph, ordered_cells):
    path = tmp_path / "graph.xml"
    nx.write_graphml(ordered_graph, path)
    assert read_connectome(path).cells == ordered_cells
    nx.write_gexf(ordered_graph, path)
    assert read_connectome(path).cells == ordered_cells


def test_fmt_overrides_suffix(tmp_path, ordered_graph, ordered_cells):
    path = tmp_path / "graph.dat"
    nx.write_gml(ordered_graph, path)
    assert read_connectome(path, fmt="gml").cells == ordered_cells
    assert read_connectome(path, fmt=".GML").cells == ordered_cells


def test_busbice_graphml_order_and_edges_match_the_csv(busbice_dir):
    graph = read_connectome(busbice_dir / "busbice2014.graphml")
    table = read_connectome(busbice_dir / "busbice2014_edges.csv")
    cells = tuple((busbice_dir / "cells.txt").read_text().split())
    assert len(cells) == 397
    assert graph.cells == cells
    assert graph.n_edges == 3689 == table.n_edges
    assert edges_of(graph) == edges_of(table)
    assert graph.summary()["weight_min"] == -18 and graph.summary()["weight_max"] == 37


# --------------------------------------------------------------------------------------
# Weight and synapse-class attributes
# --------------------------------------------------------------------------------------
def test_weight_attr_selects_the_attribute(tmp_path):
    g = nx.DiGraph()
    g.add_edge("A", "B", weight=1, count=9)
    nx.write_graphml(g, tmp_path / "w.graphml")
    assert edges_of(read_connectome(tmp_path / "w.graphml", weight_attr="count")) == {
        ("A", "B", "chemical"): 9.0
    }


def test_synapse_class_guessed_from_type_attribute(tmp_path):
    g = nx.MultiDiGraph()
    g.add_edge("A", "B", weight=1, type="Send")
    g.add_edge("A", "B", weight=2, type="GapJunction")
    g.add_edge("B", "A", weight=2, type="EJ")
    g.add_edge("B", "A", weight=5, type="R")  # a WormAtlas receive row: skipped
    g.add_edge("B", "C", weight=4)  # no attribute: chemical
    nx.write_graphml(g, tmp_path / "t.graphml")
    assert edges_of(read_connectome(tmp_path / "t.graphml")) == {
        ("A", "B", "chemical"): 1.0,
        ("A", "B", "electrical"): 2.0,
        ("B", "A", "electrical"): 2.0,
        ("B", "C", "chemical"): 4.0,
    }


def test_explicit_and_disabled_synapse_class_attr(tmp_path):
    g = nx.DiGraph()
    g.add_edge("A", "B", weight=1, type="excitatory", junction="electrical")
    path = tmp_path / "c.gml"
    nx.write_gml(g, path)
    with pytest.raises(ConnectomeError, match=r"edge A -> B has type 'excitatory'"):
        read_connectome(path)
    assert edges_of(read_connectome(path, synapse_class_attr="junction")) == {
        ("A", "B", "electrical"): 1.0
    }
    assert edges_of(read_connectome(path, synapse_class_attr="")) == {("A", "B", "chemical"): 1.0}
    with pytest.raises(ConnectomeError, match=r"c\.gml: no edge has the synapse class attribute 'kind'"):
        read_connectome(path, synapse_class_attr="kind")


def test_numeric_string_weights_are_accepted(tmp_path):
    g = nx.DiGraph()
    g.add_edge("A", "B", weight="2.5")
    nx.write_graphml(g, tmp_path / "s.graphml")
    assert edges_of(read_connectome(tmp_path / "s.graphml")) == {("A", "B", "chemical"): 2.5}


@pytest.mark.parametrize(
    ("spelling", "expected"),
    [("chemical", "chemical"), ("Send", "chemical"), ("Sp", "chemical"), ("NMJ", "chemical"),
     ("", "chemical"), ("electrical", "electrical"), ("GapJunction", "electrical"),
     ("gap junction", "electrical"), ("EJ", "electrical"), ("gap", "electrical"),
     ("R", None), ("Rp", None)],
)
def test_normalise_synapse_class(spelling, expected):
    assert normalise_synapse_class(spelling) == expected


def test_normalise_synapse_class_rejects_unknown():
    with pytest.raises(ValueError):
        normalise_synapse_class("excitatory")


@pytest.mark.parametrize(
    ("spelling", "expected"),
    [("sensory", "sensory"), ("Sensory neuron", "sensory"), ("interneuron", "interneuron"),
     ("inter", "interneuron"), ("MOTOR", "motor"), ("motor neuron", "motor"),
     ("body wall muscle", "muscle"), ("GenericMuscleCell", "muscle"),
     ("sensory, motor", "sensory"), ("neuron", "other"), ("", "other")],
)
def test_normalise_kind(spelling, expected):
    assert normalise_kind(spelling) == expected


# --------------------------------------------------------------------------------------
# CSV / TSV
# --------------------------------------------------------------------------------------
def test_csv_sums_repeated_rows_and_reads_classes(tmp_path):
    path = tmp_path / "e.csv"
    path.write_text(
        "pre,post,weight,synapse_class,comment\n"
        "VD1,AVAL,2,chemical,x\n"
        "AVAL,VD1,1,electrical,\n"
        "VD1,AVAL,3,Send,\n"
        "\n"
        "# a comment row\n"
        "AVAL,AVAL,0.25,,\n"
    )
    c = read_connectome(path)
    assert c.cells == ("VD1", "AVAL")
    assert edges_of(c) == {("VD1", "AVAL", "chemical"): 5.0, ("AVAL", "VD1", "electrical"): 1.0,
                           ("AVAL", "AVAL", "chemical"): 0.25}
    assert c.name == "e"


@pytest.mark.parametrize(
    "header",
    ["source,target,weight", "from,to,count", "Presynaptic,Postsynaptic,Weight",
     "Neuron 1,Neuron 2,Nbr", "pre_cell,post_cell,synapses"],
)
def test_csv_header_aliases(tmp_path, header):
    path = tmp_path / "a.csv"
    path.write_text(f"{header}\nA,B,4\n")
    assert edges_of(read_connectome(path)) == {("A", "B", "chemical"): 4.0}


def test_wormatlas_style_table(tmp_path):
    # NeuronConnect.xls exported: R/Rp rows mirror S/Sp rows and are skipped.
    path = tmp_path / "NeuronConnect.csv"
    path.write_text(
        "Neuron 1;Neuron 2;Type;Nbr\n"
        "ADAL;ADAR;EJ;1\n"
        "ADAL;AIBL;S;1\n"
        "AIBL;ADAL;R;1\n"
        "ADAL;AVAL;Sp;2\n"
        "VD1;MDL07;NMJ;3\n"
    )
    assert edges_of(read_connectome(path)) == {
        ("ADAL", "ADAR", "electrical"): 1.0,
        ("ADAL", "AIBL", "chemical"): 1.0,
        ("ADAL", "AVAL", "chemical"): 2.0,
        ("VD1", "MDL07", "chemical"): 3.0,
    }


def test_tsv_and_custom_columns(tmp_path):
    path = tmp_path / "e.tsv"
    path.write_text("src\tdst\tgj\tnsyn\nA\tB\tgap\t7\nB\tA\tchemical\t1\n")
    c = read_connectome(path, weight_attr="nsyn", synapse_class_attr="gj")
    assert edges_of(c) == {("A", "B", "electrical"): 7.0, ("B", "A", "chemical"): 1.0}


def test_csv_with_byte_order_mark(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes("pre,post,weight\nA,B,1\n".encode("utf-8-sig"))
    assert read_connectome(path).cells == ("A", "B")


@pytest.mark.parametrize("compression", [".gz", ".bz2", ".xz"])
def test_compressed_csv(tmp_path, compression):
    import lzma

    compress = {".gz": gzip.compress, ".bz2": bz2.compress, ".xz": lzma.compress}[compression]
    path = tmp_path / f"e.csv{compression}"
    path.write_bytes(compress(b"pre,post,weight\nA,B,2\n"))
    c = read_connectome(path)
    assert edges_of(c) == {("A", "B", "chemical"): 2.0}
    assert c.name == "e"


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------
@pytest.fixture
def rich_connectome() -> Connectome:
    return Connectome.from_edges(
        [("Z", "A", 2), ("A", "Z", 1.5, "electrical"), ("Z", "A", 3, "electrical"), ("M", "M", -1)],
        cells=["Z", "Q", "A", "M"],
        info={
            "Z": CellInfo(kind="motor", side="L", neurotransmitter="GABA", position_um=(1.0, 2.0, 3.5)),
            "A": CellInfo(kind="sensory", side="R"),
        },
        name="rich",
    )


@pytest.mark.parametrize("filename", ["w.graphml", "w.gexf", "w.gml", "w.json", "w.graphml.gz", "w.gml.bz2"])
def test_write_then_read_graph_formats(tmp_path, filename, rich_connectome):
    path = write_connectome(rich_connectome, tmp_path / filename)
    back = read_connectome(path)
    assert back.cells == rich_connectome.cells
    assert edges_of(back) == edges_of(rich_connectome)
    assert back.info == rich_connectome.info
    assert back.name == "rich"


@pytest.mark.parametrize("filename", ["w.csv", "w.tsv", "w.csv.gz"])
def test_write_then_read_edge_tables(tmp_path, filename, rich_connectome):
    back = read_connectome(write_connectome(rich_connectome, tmp_path / filename))
    assert back.cells == ("Z", "A", "M")  # the isolated Q has no row
    assert edges_of(back) == edges_of(rich_connectome)


def test_written_integer_weights_stay_integers(tmp_path):
    c = Connectome.from_edges([("A", "B", 2.0), ("B", "A", -3.0)])
    text = write_connectome(c, tmp_path / "i.csv").read_text()
    assert text.splitlines() == ["pre,post,weight,synapse_class", "A,B,2,chemical", "B,A,-3,chemical"]
    graphml = write_connectome(c, tmp_path / "i.graphml").read_text()
    assert 'attr.name="weight" attr.type="long"' in graphml


def test_write_to_unwritable_format_or_place(tmp_path, rich_connectome):
    with pytest.raises(ConnectomeError, match=r"w\.net: cannot write format 'pajek'"):
        write_connectome(rich_connectome, tmp_path / "w.net")
    with pytest.raises(ConnectomeError, match=r"cannot write"):
        write_connectome(rich_connectome, tmp_path / "missing-dir" / "w.csv")


def test_graph_to_connectome_from_memory(ordered_graph, ordered_cells, ordered_edges):
    c = graph_to_connectome(ordered_graph, source="memory")
    assert c.cells == ordered_cells and edges_of(c) == ordered_edges
    assert c.name == "ordered"


def test_parse_connectome_from_text():
    c = parse_connectome("pre,post,weight\nA,B,1\n", "csv", source="inline")
    assert c.source == "inline" and c.cells == ("A", "B")


# --------------------------------------------------------------------------------------
# Bad input: every case a one-line ConnectomeError naming the file
# --------------------------------------------------------------------------------------
def raises_for(path: Path, pattern: str, **kwargs) -> ConnectomeError:
    with pytest.raises(ConnectomeError) as info:
        read_connectome(path, **kwargs)
    message = str(info.value)
    assert isinstance(info.value, WorminatorError)
    assert message.startswith(str(path)), message
    assert "\n" not in message, message
    assert info.value.__cause__ is None or isinstance(info.value.__cause__, ConnectomeError)
    assert re.search(pattern, message), message
    return info.value


def test_missing_file(tmp_path):
    raises_for(tmp_path / "nope.graphml", r"no such file")


def test_directory_instead_of_file(tmp_path):
    (tmp_path / "d.csv").mkdir()
    raises_for(tmp_path / "d.csv", r"is a directory")


def test_unknown_suffix_lists_supported(tmp_path):
    path = tmp_path / "x.xlsx"
    path.write_bytes(b"PK")
    error = raises_for(path, r"unknown file type '\.xlsx'")
    for suffix in SUFFIX_FORMATS:
        assert suffix in str(error)


def test_no_suffix(tmp_path):
    path = tmp_path / "connectome"
    path.write_text("x")
    raises_for(path, r"no file suffix")


def test_unknown_fmt(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("pre,post,weight\n")
    error = raises_for(path, r"unknown format 'excel'", fmt="excel")
    assert all(f in str(error) for f in FORMATS)


@pytest.mark.parametrize(
    ("filename", "content", "pattern"),
    [
        ("bad.graphml", b"<graphml><graph><node id='A'></graph>", r"malformed GraphML \(.*mismatched tag"),
        ("bad.gexf", b"<gexf><graph></gexf", r"malformed GEXF"),
        ("bad.gml", b"graph [ node [ id 1 ", r"malformed GML"),
        ("bad.json", b'{"nodes": [', r"malformed JSON \(.*line 1"),
        ("list.json", b"[1, 2]", r"JSON top level is a list"),
        ("keys.json", b'{"vertices": []}', r"none of the keys 'nodes'"),
        ("bad.net", b"*Vertices 3\n1 \"A\"\n", r"malformed Pajek"),
        ("bad.xml", b"<?xml version='1.0'?><!-- c --><html/>", r"root element <html> is not NeuroML"),
        ("empty.xml", b"", r"no XML root element"),
        ("bad.graphml.gz", b"not gzip at all", r"not valid gz data"),
        ("latin1.csv", "pre,post,weight\nCaf\xe9,B,1\n".encode("latin-1"), r"not UTF-8 text"),
        ("line.edgelist", b"A B 1\nA\n", r"line 2: expected 'pre post weight'"),
        ("dict.edgelist", b"A B {'weight': \n", r"line 1: edge data .* is not a dict literal"),
    ],
)
def test_malformed_content(tmp_path, filename, content, pattern):
    path = tmp_path / filename
    path.write_bytes(content)
    raises_for(path, pattern)


def test_missing_weight_names_the_edge(tmp_path):
    g = nx.DiGraph()
    g.add_edge("A", "B", weight=1)
    g.add_edge("B", "C", count=2)
    nx.write_graphml(g, tmp_path / "m.graphml")
    raises_for(tmp_path / "m.graphml", r"edge B -> C has no 'weight' attribute \(it has: count\)")
    (tmp_path / "m.txt").write_text("A B {'count': 1}\n")
    raises_for(tmp_path / "m.txt", r"line 1: edge A -> B has no 'weight' attribute")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "heavy"])
def test_bad_weight_in_csv_names_edge_value_and_line(tmp_path, value):
    path = tmp_path / "w.csv"
    path.write_text(f"pre,post,weight\nA,B,1\nB,C,{value}\n")
    raises_for(path, rf"line 3: edge B -> C has weight '{value}' \(not a (finite )?number\)")


@pytest.mark.parametrize(
    ("value", "shown"), [(math.nan, "nan"), (math.inf, "inf"), ("heavy", "'heavy'"), (True, "True")]
)
def test_bad_weight_in_json_names_edge_and_value(tmp_path, value, shown):
    data = {"directed": True, "multigraph": False, "graph": {},
            "nodes": [{"id": "A"}, {"id": "B"}], "edges": [{"source": "A", "target": "B", "weight": value}]}
    path = tmp_path / "w.json"
    path.write_text(json.dumps(data))  # json writes NaN/Infinity, which json.loads reads back
    raises_for(path, rf"edge A -> B has weight {shown} \(not a")


def test_bad_weight_in_gml(tmp_path):
    path = tmp_path / "w.gml"
    path.write_text('graph [ directed 1 node [ id 0 label "A" ] edge [ source 0 target 0 weight "x" ] ]')
    raises_for(path, r"edge A -> A has weight 'x'")


@pytest.mark.parametrize(
    ("filename", "content"),
    [
        ("empty.graphml", '<graphml xmlns="http://graphml.graphdrawing.org/xmlns"><graph edgedefault="directed"/></graphml>'),
        ("empty.csv", "pre,post,weight\n"),
        ("empty.txt", "# nothing here\n"),
        ("empty.json", '{"nodes": [], "edges": []}'),
    ],
)
def test_empty_graph(tmp_path, filename, content):
    path = tmp_path / filename
    path.write_text(content)
    raises_for(path, r"no cells")


def test_csv_missing_columns_are_named(tmp_path):
    path = tmp_path / "cols.csv"
    path.write_text("source,value\nA,1\n")
    raises_for(path, r"missing columns post, weight \(header: source, value\)")
    raises_for(path, r"missing columns post, nsyn", weight_attr="nsyn")
    path.write_text("pre,post,weight\nA,B,1\n")
    raises_for(path, r"missing column kind", synapse_class_attr="kind")


def test_csv_without_header(tmp_path):
    path = tmp_path / "blank.csv"
    path.write_text("\n\n")
    raises_for(path, r"no header row")


def test_csv_short_row_and_empty_name(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("pre,post,weight\nA,B,1\nA,B\n")
    raises_for(path, r"line 3: expected at least 3 fields, found 2")
    path.write_text("pre,post,weight\n ,B,1\n")
    raises_for(path, r"line 2: empty cell name")


def test_csv_unknown_synapse_class(tmp_path):
    path = tmp_path / "cls.csv"
    path.write_text("pre,post,weight,type\nA,B,1,inhibitory\n")
    raises_for(path, r"line 2: edge A -> B has type 'inhibitory', not a synapse class")


def test_duplicate_cell_names_after_str(tmp_path):
    path = tmp_path / "dup.json"
    path.write_text('{"nodes": [{"id": 1}, {"id": "1"}], "edges": []}')
    raises_for(path, r"cell '1' appears twice")


def test_messages_do_not_chain_parser_tracebacks(tmp_path):
    path = tmp_path / "bad.graphml"
    path.write_text("<graphml><")
    error = raises_for(path, r"malformed GraphML")
    assert error.__cause__ is None and error.__suppress_context__


def test_weights_are_float64_and_finite(tmp_path, ordered_graph):
    nx.write_graphml(ordered_graph, tmp_path / "f.graphml")
    c = read_connectome(tmp_path / "f.graphml")
    assert c.weight.dtype == np.float64 and np.isfinite(c.weight).all()


def test_gexf_written_to_buffer_parses_from_bytes(ordered_graph, ordered_cells):
    buffer = io.BytesIO()
    nx.write_gexf(ordered_graph, buffer)
    assert parse_connectome(buffer.getvalue(), "gexf").cells == ordered_cells
