"""Property tests: NetworkX-written graphs read back equal; garbage never escapes as a crash."""

from __future__ import annotations

import csv
import io
import json
import math
import string
from collections import defaultdict

import networkx as nx
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from networkx.readwrite import json_graph

from worminator.connectome.readers import FORMATS, parse_connectome, read_connectome
from worminator.connectome.types import Connectome
from worminator.errors import ConnectomeError

# Names every format can carry unquoted: no whitespace, quotes, backslash, '#' (comment in
# edge lists), ',' (CSV) or '{' (a dict in edge lists).
NAME_ALPHABET = string.ascii_letters + string.digits + "_-.:+[]()<>&;=@*"
names = st.text(alphabet=NAME_ALPHABET, min_size=1, max_size=8)
weights = st.one_of(
    st.integers(min_value=-1000, max_value=1000),
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False),
)

PROPERTY_SETTINGS = settings(max_examples=40, deadline=None, database=None)
FUZZ_SETTINGS = settings(
    max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)


@st.composite
def random_graphs(draw) -> nx.MultiDiGraph | nx.DiGraph:
    """A DiGraph or MultiDiGraph (parallel edges) with 1..8 named cells and 0..20 edges."""
    cells = draw(st.lists(names, min_size=1, max_size=8, unique=True))
    multi = draw(st.booleans())
    graph = nx.MultiDiGraph() if multi else nx.DiGraph()
    graph.add_nodes_from(cells)
    endpoints = st.sampled_from(cells)
    for u, v, w in draw(st.lists(st.tuples(endpoints, endpoints, weights), max_size=20)):
        graph.add_edge(u, v, weight=w)
    return graph


def expected_weights(graph) -> dict[tuple[str, str], float]:
    sums: dict[tuple[str, str], list[float]] = defaultdict(list)
    for u, v, w in graph.edges(data="weight"):
        sums[(u, v)].append(float(w))
    return {k: math.fsum(ws) for k, ws in sums.items()}


def first_appearance(graph) -> tuple[str, ...]:
    """Cell order of an edge-only file written in ``graph.edges`` order."""
    order: dict[str, None] = {}
    for u, v in graph.edges():
        order.setdefault(u)
        order.setdefault(v)
    return tuple(order)


def _via(writer):
    def write(graph) -> bytes:
        buffer = io.BytesIO()
        writer(graph, buffer)
        return buffer.getvalue()

    return write


def _csv_bytes(graph, delimiter=",") -> bytes:
    out = io.StringIO()
    writer = csv.writer(out, delimiter=delimiter)
    writer.writerow(["pre", "post", "weight"])
    for u, v, w in graph.edges(data="weight"):
        writer.writerow([u, v, repr(w)])
    return out.getvalue().encode()


def _pajek(graph, buffer):
    # Pajek can hold no node attributes; these graphs have none.
    nx.write_pajek(graph, buffer)


# format name for parse_connectome -> (writer, whether the format lists isolated cells)
WRITERS = {
    "graphml": ("graphml", _via(nx.write_graphml), True),
    "gexf": ("gexf", _via(nx.write_gexf), True),
    "gml": ("gml", _via(nx.write_gml), True),
    "node-link json": ("json", lambda g: json.dumps(json_graph.node_link_data(g, edges="edges")).encode(), True),
    "pajek": ("pajek", _via(_pajek), True),
    "edgelist": ("edgelist", _via(lambda g, b: nx.write_edgelist(g, b, data=True)), False),
    "weighted edgelist": ("edgelist", _via(nx.write_weighted_edgelist), False),
    "csv": ("csv", _csv_bytes, False),
    "tsv": ("tsv", lambda g: _csv_bytes(g, "\t"), False),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
@PROPERTY_SETTINGS
@given(graph=random_graphs())
def test_networkx_written_graph_reads_back_equal(writer, graph):
    fmt, write, lists_nodes = WRITERS[writer]
    data = write(graph)
    expected_cells = tuple(graph.nodes) if lists_nodes else first_appearance(graph)
    if not expected_cells:
        with pytest.raises(ConnectomeError, match="no cells"):
            parse_connectome(data, fmt, source="random")
        return
    c = parse_connectome(data, fmt, source="random")
    assert c.cells == expected_cells
    got = {(c.cells[a], c.cells[b]): float(w) for a, b, w in zip(c.pre, c.post, c.weight, strict=True)}
    expected = expected_weights(graph)
    assert got.keys() == expected.keys()
    for key, weight in expected.items():
        assert got[key] == pytest.approx(weight, rel=1e-9, abs=1e-9), key
    assert set(c.synapse_class) <= {"chemical"}


# --------------------------------------------------------------------------------------
# Garbage in: a Connectome or a ConnectomeError, never another exception
# --------------------------------------------------------------------------------------
def _seed_documents() -> dict[str, bytes]:
    """One valid document per format, for the mutation fuzzer to corrupt."""
    graph = nx.MultiDiGraph()
    graph.add_node("AVAL", kind="interneuron", side="L")
    graph.add_node("VD1", neurotransmitter="GABA")
    graph.add_node("ISO")
    graph.add_edge("AVAL", "VD1", weight=2, synapse_class="chemical")
    graph.add_edge("AVAL", "VD1", weight=1.5, synapse_class="electrical")
    graph.add_edge("VD1", "VD1", weight=-3, synapse_class="chemical")
    bare = nx.MultiDiGraph(graph.edges(data=True))
    seeds = {
        "graphml": _via(nx.write_graphml)(graph),
        "gexf": _via(nx.write_gexf)(graph),
        "gml": _via(nx.write_gml)(graph),
        "json": json.dumps(json_graph.node_link_data(graph, edges="edges")).encode(),
        "pajek": _via(_pajek)(bare),
        "edgelist": _via(lambda g, b: nx.write_edgelist(g, b, data=True))(graph),
        "csv": b"pre,post,weight,synapse_class\nAVAL,VD1,2,chemical\nAVAL,VD1,1.5,gap\nVD1,VD1,-3,\n",
        "tsv": b"pre\tpost\tweight\nAVAL\tVD1\t2\nVD1\tVD1\t-3\n",
        "neuroml": (
            b'<neuroml xmlns="http://www.neuroml.org/schema/neuroml2" id="d"><network id="n">'
            b'<population id="A" component="c" size="1"><property tag="type" value="motor"/>'
            b'<instance id="0"><location x="1" y="2" z="3"/></instance></population>'
            b'<population id="B" component="c" size="2"/>'
            b'<projection id="p" presynapticPopulation="A" postsynapticPopulation="B" synapse="s">'
            b'<connectionWD id="0" preCellId="../A/0/c" postCellId="../B/1/c" weight="2.5" delay="0ms"/>'
            b"</projection>"
            b'<electricalProjection id="e" presynapticPopulation="B" postsynapticPopulation="B">'
            b'<electricalConnectionInstanceW id="0" preCell="../B/0/c" postCell="../B/1/c" synapse="g" weight="0.5"/>'
            b"</electricalProjection></network></neuroml>"
        ),
    }
    seeds["xml"] = seeds["graphml"]
    assert set(seeds) == set(FORMATS)
    return seeds


SEEDS = _seed_documents()

# Byte strings that tend to reach deeper code than random bytes do.
INTERESTING = [b"nan", b"inf", b"-1e999", b"1e400", b"", b'"', b"'", b"<", b">", b"{", b"}",
               b"[", b"]", b",", b"\t", b"\n", b"\x00", b"\xff\xfe", b"-", b"999999", b"R",
               b"electrical", b"type", b"weight", b"#", b"*arcs", b"&#0;", b"../", b"[0]"]

mutations = st.lists(
    st.tuples(
        st.sampled_from(["delete", "insert", "replace"]),
        st.floats(min_value=0, max_value=1),
        st.integers(min_value=0, max_value=8),
        st.one_of(st.sampled_from(INTERESTING), st.binary(max_size=4)),
    ),
    min_size=1,
    max_size=4,
)


def mutate(data: bytes, ops) -> bytes:
    for op, where, length, payload in ops:
        i = int(where * len(data))
        if op == "delete":
            data = data[:i] + data[i + length :]
        elif op == "insert":
            data = data[:i] + payload + data[i:]
        else:
            data = data[:i] + payload + data[i + max(length, 1) :]
    return data


def assert_connectome_or_clean_error(data: bytes, fmt: str) -> None:
    try:
        result = parse_connectome(data, fmt, source="fuzzed")
    except ConnectomeError as exc:
        message = str(exc)
        assert message.startswith("fuzzed"), message
        assert "\n" not in message, message
    else:
        assert isinstance(result, Connectome)
        assert result.n_cells > 0


@pytest.mark.parametrize("fmt", FORMATS)
@FUZZ_SETTINGS
@given(data=st.binary(max_size=400))
def test_random_bytes_never_crash(fmt, data):
    assert_connectome_or_clean_error(data, fmt)


@pytest.mark.parametrize("fmt", FORMATS)
@FUZZ_SETTINGS
@given(ops=mutations)
def test_mutated_documents_never_crash(fmt, ops):
    assert_connectome_or_clean_error(mutate(SEEDS[fmt], ops), fmt)


@pytest.mark.parametrize("fmt", FORMATS)
def test_seed_documents_are_valid(fmt):
    assert parse_connectome(SEEDS[fmt], fmt).n_cells >= 2


@settings(max_examples=60, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    suffix=st.sampled_from([".graphml", ".gexf", ".gml", ".json", ".net", ".txt", ".csv",
                            ".tsv", ".nml", ".xml", ".graphml.gz", ".csv.bz2", ".json.xz"]),
    data=st.one_of(st.binary(max_size=200), st.sampled_from(list(SEEDS.values()))),
)
def test_garbage_files_never_crash(tmp_path, suffix, data):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(data)
    try:
        result = read_connectome(path)
    except ConnectomeError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)
    else:
        assert isinstance(result, Connectome)


# Formats whose node names are quoted or escaped carry any printable text as a name.
unicode_names = st.text(
    alphabet=st.characters(blacklist_categories=("Cs", "Cc", "Co", "Cn")), min_size=1, max_size=8
)


@st.composite
def unicode_graphs(draw) -> nx.MultiDiGraph:
    cells = draw(st.lists(unicode_names, min_size=1, max_size=6, unique=True))
    graph = nx.MultiDiGraph()
    graph.add_nodes_from(cells)
    endpoints = st.sampled_from(cells)
    for u, v, w in draw(st.lists(st.tuples(endpoints, endpoints, weights), max_size=10)):
        graph.add_edge(u, v, weight=w)
    return graph


@pytest.mark.parametrize("writer", ["graphml", "gexf", "gml", "node-link json"])
@PROPERTY_SETTINGS
@given(graph=unicode_graphs())
def test_unicode_names_read_back(writer, graph):
    fmt, write, _ = WRITERS[writer]
    c = parse_connectome(write(graph), fmt, source="unicode")
    assert c.cells == tuple(graph.nodes)
    got = {(c.cells[a], c.cells[b]): float(w) for a, b, w in zip(c.pre, c.post, c.weight, strict=True)}
    assert got == pytest.approx(expected_weights(graph), rel=1e-9, abs=1e-9)


@st.composite
def random_connectomes(draw) -> Connectome:
    """Connectomes with both synapse classes, parallel edges, and unicode cell names."""
    cells = draw(st.lists(unicode_names, min_size=1, max_size=6, unique=True))
    index = st.integers(min_value=0, max_value=len(cells) - 1)
    rows = draw(st.lists(st.tuples(index, index, weights, st.sampled_from(["chemical", "electrical"])),
                         max_size=12))
    return Connectome(
        cells,
        [r[0] for r in rows],
        [r[1] for r in rows],
        [r[2] for r in rows],
        [r[3] for r in rows],
        name="random",
    )


@pytest.mark.parametrize("fmt", ["graphml", "gexf", "gml", "json", "csv", "tsv"])
@PROPERTY_SETTINGS
@given(connectome=random_connectomes())
def test_write_connectome_reads_back_equal(fmt, connectome):
    from worminator.connectome.readers import format_connectome

    data = format_connectome(connectome, fmt)
    named = {connectome.cells[i] for i in (*connectome.pre, *connectome.post)}
    if fmt in ("csv", "tsv"):
        assume(named)  # an edge table of a connectome without edges holds no cells
        assume(all(c == c.strip() for c in named))  # CSV readers strip names
    back = parse_connectome(data, fmt, source="written")
    if fmt in ("csv", "tsv"):
        assert set(back.cells) == named
    else:
        assert back.cells == connectome.cells
        assert back.info == connectome.info

    def edges(c):
        return {(c.cells[a], c.cells[b], str(k)): float(w)
                for a, b, w, k in zip(c.pre, c.post, c.weight, c.synapse_class, strict=True)}

    assert edges(back) == pytest.approx(edges(connectome), rel=1e-12, abs=1e-12)
