#!/usr/bin/env python
"""Build the bundled C. elegans dataset and the cell annotation table from cect's data.

Writes into ``src/worminator/connectome/data/``:

* ``celegans_cells.txt``       the 397 cells, one per line, in update order
* ``celegans_edges.csv.gz``    pre,post,weight,synapse_class (Busbice's weighting)
* ``celegans.json``            provenance: source file and hash, cect version, rules, counts
* ``cell_annotations.csv.gz``  kind, side, neurotransmitter, class, position... per cell
* ``cell_annotations.json``    provenance of the table

Usage (needs ``pip install 'worminator[cect]'``, which brings xlrd and openpyxl)::

    python scripts/build_celegans_dataset.py            # (re)write the files
    python scripts/build_celegans_dataset.py --check    # exit 1 if the shipped files differ
    python scripts/build_celegans_dataset.py --compare PATH/busbice2014.graphml

The output is byte-for-byte reproducible for a given cect version (gzip without a
timestamp, sorted rows, no dates in the JSON), so ``--check`` can run in CI.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import gzip
import hashlib
import io
import json
import sys
import warnings
import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from importlib import metadata
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA_DIR = REPO / "src" / "worminator" / "connectome" / "data"
BUILD_COMMAND = "python scripts/build_celegans_dataset.py"

sys.path.insert(0, str(REPO / "src"))  # run from a checkout without installing

from worminator.connectome.annotations import COLUMNS, derive_class, derive_side  # noqa: E402
from worminator.connectome.datasets import update_order_key  # noqa: E402

# Busbice's program updates cells in the order of its name list, and the result of a tick
# depends on that order (a firing cell keeps only input from cells later in the sweep).
# That list is the ASCII order of the OpenWorm names (unpadded DD1, VA10 between VA1 and
# VA2, muscles MDL01.. interleaved alphabetically) except that IL2L and IL2R come before
# IL2DL; update_order_key applies the same rule, so the bundled connectome sweeps its
# cells exactly as the original does.
busbice_order_key = update_order_key


# --------------------------------------------------------------------------------------
# Source files
# --------------------------------------------------------------------------------------
def cect_dir() -> Path:
    try:
        import cect
    except ImportError:
        sys.exit("this script needs cect: pip install 'worminator[cect]'")
    return Path(cect.__file__).resolve().parent


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_neuron_tables(path: Path):
    """Rows of CElegansNeuronTables.xls: (pre, post, type, count, nt) and NMJ rows."""
    import xlrd

    book = xlrd.open_workbook(str(path))
    conn = book.sheet_by_name("Connectome")
    nmj = book.sheet_by_name("NeuronsToMuscle")
    expect_conn = ["Origin", "Target", "Type", "Number of Connections", "Neurotransmitter"]
    expect_nmj = ["Neuron", "Muscle", "Number of Connections", "Neurotransmitter"]
    if conn.row_values(0) != expect_conn or nmj.row_values(0) != expect_nmj:
        sys.exit(f"{path}: unexpected sheet headers; the script needs updating")
    synapses = []
    for r in range(1, conn.nrows):
        pre, post, kind, count, nt = conn.row_values(r)
        if kind not in ("Send", "GapJunction"):
            sys.exit(f"{path}: row {r + 1}: unknown connection type {kind!r}")
        synapses.append((str(pre), str(post), kind, _count(count, path, r), str(nt)))
    junctions = []
    for r in range(1, nmj.nrows):
        pre, post, count, nt = nmj.row_values(r)
        junctions.append((str(pre), str(post), _count(count, path, r), str(nt)))
    return synapses, junctions


def _count(value, path, row) -> int:
    n = int(value)
    if n != value or n <= 0:
        sys.exit(f"{path}: row {row + 1}: synapse count {value!r} is not a positive integer")
    return n


# --------------------------------------------------------------------------------------
# The connectome
# --------------------------------------------------------------------------------------
def build_connectome(synapses, junctions):
    """cells in update order and (pre, post, weight, class) edges, Busbice's weighting.

    weight = number of synapses: chemical ("Send") and electrical ("GapJunction") rows
    stay separate edges, so an engine that sums classes gets Busbice's chemical + gap
    count. Gap junctions are listed per direction in the source (almost all both ways),
    and each listed direction becomes one electrical edge. Neuromuscular junctions are
    chemical edges whose weight is the count, negative where the sheet's own
    Neurotransmitter column says GABA -- the only place Busbice's weights are negative.
    """
    weights: Counter = Counter()
    for pre, post, kind, count, _nt in synapses:
        weights[(pre, post, "electrical" if kind == "GapJunction" else "chemical")] += count
    for pre, post, count, nt in junctions:
        weights[(pre, post, "chemical")] += -count if nt.strip() == "GABA" else count
    names = {p for p, _, _ in weights} | {q for _, q, _ in weights}
    cells = sorted(names, key=busbice_order_key)
    order = {c: i for i, c in enumerate(cells)}
    class_rank = {"chemical": 0, "electrical": 1}
    edges = sorted(
        ((p, q, w, k) for (p, q, k), w in weights.items() if w != 0),
        key=lambda e: (order[e[0]], order[e[1]], class_rank[e[3]]),
    )
    return cells, edges


def gaba_nmj_neurons(junctions) -> list[str]:
    return sorted({pre for pre, _, _, nt in junctions if nt.strip() == "GABA"}, key=busbice_order_key)


# --------------------------------------------------------------------------------------
# The annotation table
# --------------------------------------------------------------------------------------
_RELEASED = ("Acetylcholine", "Glutamate", "GABA", "Dopamine", "Serotonin", "Octopamine",
             "Tyramine", "Betaine")
_UPTAKE = {"GABA_Uptake": "GABA", "Serotonin_Uptake": "Serotonin"}
_OTHER_NT = {
    "Unknown_Orphan_Neurotransmitter": "orphan",
    "Unknown_Monoaminergic_Neurotransmitter": "unknown monoamine",
    "5-HTP": "5-HTP",
    "Possible_PEOH": "PEOH?",
    "5-HTP_synthesis_5-HT_uptake": "5-HTP (synthesis) + Serotonin (uptake)",
}
_KIND_BY_PRIMARY = {"sensory neuron": "sensory", "interneuron": "interneuron",
                    "motor neuron": "motor"}
_KIND_BY_SIM = {"Sensory": "sensory", "Interneuron": "interneuron", "Motorneuron": "motor"}


def _quiet():
    """cect prints progress on stdout and openpyxl warns about Excel extensions."""
    stack = contextlib.ExitStack()
    stack.enter_context(contextlib.redirect_stdout(io.StringIO()))
    stack.enter_context(warnings.catch_warnings())
    warnings.simplefilter("ignore")
    return stack


def wang2024_neurotransmitters() -> dict[str, list[str]]:
    """cell -> Wang et al. 2024 labels (cect's reading of eLife 95402 supp. files 2 and 3).

    Hermaphrodite values for the shared neurons, the male file for male-only neurons.
    """
    from cect.readers.Cook2019DataReader import HERMAPHRODITE, MALE
    from cect.readers.Wang2024Reader import Wang2024Reader

    with _quiet():
        herm = Wang2024Reader(HERMAPHRODITE).all_neurotransmitters
        male = Wang2024Reader(MALE).all_neurotransmitters
    out = {c: [x for x in v if x] for c, v in male.items()}
    out.update({c: [x for x in v if x] for c, v in herm.items()})
    return out


def split_neurotransmitters(labels: list[str]) -> tuple[str, str, str]:
    """(released, uptake, other) strings, each "+"-joined, from Wang 2024 labels."""
    released, uptake, other = [], [], []
    for label in labels:
        if label in _RELEASED:
            released.append(label)
        elif label in _UPTAKE:
            uptake.append(_UPTAKE[label])
        elif label in _OTHER_NT:
            other.append(_OTHER_NT[label])
        else:
            sys.exit(f"unknown Wang 2024 neurotransmitter label {label!r}; update the script")
    join = lambda xs: "+".join(dict.fromkeys(xs))  # noqa: E731 - keep order, drop repeats
    return join(released), join(uptake), join(other)


def wormatlas_neurotransmitters(path: Path) -> dict[str, str]:
    """cell -> "+"-joined transmitters of OpenWorm's WormAtlas dump ("db dump" csv)."""
    out: dict[str, list[str]] = defaultdict(list)
    with path.open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["Relationship"] == "Neurotransmitter":
                out[row["Entity1"].strip()].append(row["Entity2"].strip())
    return {c: "+".join(dict.fromkeys(v)) for c, v in out.items()}


def c302_positions(path: Path) -> dict[str, tuple[float, float, float]]:
    """cell -> (x, y, z) um of the single instance of each population in a c302 network."""
    ns = {"nml": "http://www.neuroml.org/schema/neuroml2"}
    root = ET.parse(path).getroot()
    out = {}
    for pop in root.iter(f"{{{ns['nml']}}}population"):
        locs = pop.findall("nml:instance/nml:location", ns)
        if len(locs) == 1:
            loc = locs[0]
            out[pop.get("id")] = tuple(round(float(loc.get(a)), 3) for a in "xyz")
    return out


def descriptions(path: Path) -> dict[str, str]:
    out = {}
    with path.open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            text = row["Name details"].strip()
            if text and "To be added" not in text:
                out[row["Cell name"].strip()] = text
    return out


def build_annotations(cect_root: Path, extra_cells: list[str]) -> list[dict[str, str]]:
    with _quiet():
        import cect.Cells as C

        primary = C.get_primary_classification()
    data = cect_root / "data"
    names = list(dict.fromkeys(list(C.ALL_PREFERRED_CELL_NAMES) + list(extra_cells)))
    population = set(names)
    neurons = set(C.ALL_PREFERRED_NEURON_NAMES)
    muscles = set(C.PREFERRED_MUSCLE_NAMES)
    wang = wang2024_neurotransmitters()
    wormatlas = wormatlas_neurotransmitters(data / "Modified celegans db dump.csv")
    positions = c302_positions(data / "NeuroML" / "c302_C2_FW.net.nml")
    desc = descriptions(data / "all_cell_info.csv")
    rows = []
    for name in sorted(names, key=busbice_order_key):
        if name in muscles:
            tissue, kind = "muscle", "muscle"
        elif name in neurons:
            tissue = "neuron"
            kind = _KIND_BY_PRIMARY.get(primary.get(name, ""))
            if kind is None:  # pharyngeal polymodal neurons, CAN (unknown function)
                kind = _KIND_BY_SIM.get(C.get_SIM_class(name), "other")
        else:
            tissue, kind = "other", "other"
        released, uptake, other = split_neurotransmitters(wang.get(name, []))
        pos = positions.get(name)
        rows.append({
            "name": name,
            "kind": kind,
            "side": derive_side(name, population),
            "neurotransmitter": released,
            "x_um": "" if pos is None else repr(pos[0]),
            "y_um": "" if pos is None else repr(pos[1]),
            "z_um": "" if pos is None else repr(pos[2]),
            "class": derive_class(name, population),
            "tissue": tissue,
            "nt_uptake": uptake,
            "nt_other": other,
            "nt_wormatlas": wormatlas.get(name, ""),
            "description": desc.get(name, ""),
        })
    return rows


# --------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------
def render(cect_root: Path) -> dict[str, bytes]:
    """Every output file, name -> bytes."""
    xls = cect_root / "data" / "CElegansNeuronTables.xls"
    synapses, junctions = read_neuron_tables(xls)
    cells, edges = build_connectome(synapses, junctions)
    cect_version = metadata.version("cect")
    out: dict[str, bytes] = {}

    header = (
        "# Worminator bundled C. elegans connectome: cells in update order (see celegans.json)\n"
    )
    out["celegans_cells.txt"] = (header + "".join(c + "\n" for c in cells)).encode()

    buf = io.StringIO()
    buf.write(f"# from OpenWorm CElegansNeuronTables.xls (cect {cect_version}); see celegans.json\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["pre", "post", "weight", "synapse_class"])
    w.writerows(edges)
    out["celegans_edges.csv.gz"] = gzip.compress(buf.getvalue().encode(), mtime=0)

    by_class = Counter(k for *_, k in edges)
    n_nmj = sum(1 for p, q, *_ in edges if q in {m for _, m, _, _ in junctions})
    muscles = sorted({m for _, m, _, _ in junctions}, key=busbice_order_key)
    out["celegans.json"] = _json({
        "name": "celegans",
        "description": "C. elegans hermaphrodite connectome with Busbice's (2014) weighting, "
                       "from OpenWorm's CElegansNeuronTables.xls",
        "source": {
            "file": "CElegansNeuronTables.xls",
            "sha256": sha256(xls),
            "package": f"cect {cect_version} (cect/data/CElegansNeuronTables.xls)",
            "origin": "OpenWorm's legacy connectome table (also in c302), assembled from "
                      "WormAtlas data: White et al. 1986 as revised by Varshney et al. 2011",
            "licence": "MIT (OpenWorm); cect is MIT",
        },
        "build_command": BUILD_COMMAND,
        "rules": {
            "cells": "every cell named in the Connectome and NeuronsToMuscle sheets",
            "order": "ASCII order of the OpenWorm names, except IL2L and IL2R before IL2DL "
                     "(the order of Busbice's program)",
            "chemical": "'Send' rows: one chemical edge pre->post, weight = count",
            "electrical": "'GapJunction' rows: one electrical edge per listed direction, "
                          "weight = count",
            "neuromuscular": "NeuronsToMuscle rows: chemical edge neuron->muscle, weight = "
                             "count, negated where the row's Neurotransmitter is GABA",
            "gaba_nmj_neurons": gaba_nmj_neurons(junctions),
        },
        "counts": {
            "cells": len(cells),
            "muscles": len(muscles),
            "neurons": len(cells) - len(muscles),
            "edges": len(edges),
            "chemical_edges": by_class["chemical"],
            "electrical_edges": by_class["electrical"],
            "neuromuscular_edges": n_nmj,
            "negative_edges": sum(1 for e in edges if e[2] < 0),
        },
    })

    rows = build_annotations(cect_root, cells)
    buf = io.StringIO()
    buf.write(f"# Worminator C. elegans cell table (cect {cect_version}); see cell_annotations.json\n")
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    out["cell_annotations.csv.gz"] = gzip.compress(buf.getvalue().encode(), mtime=0)
    data = cect_root / "data"
    out["cell_annotations.json"] = _json({
        "description": "kind, side, neurotransmitter, class and body position of every cell "
                       "cect knows (hermaphrodite and male)",
        "package": f"cect {cect_version}",
        "build_command": BUILD_COMMAND,
        "licence": "MIT (cect / OpenWorm); underlying data from the cited papers",
        "columns": {
            "kind": "cect.Cells.get_primary_classification (WormAtlas colour-code classes; "
                    "Cook et al. 2019 lists); pharyngeal polymodal neurons by "
                    "cect.Cells.get_SIM_class; muscles from cect.Cells.PREFERRED_MUSCLE_NAMES",
            "side": "L/R of a bilateral pair (both names known) or of a body-wall muscle",
            "class": "worminator.connectome.annotations.derive_class",
            "neurotransmitter": "Wang et al. 2024, eLife 13:RP95402 (supplementary files 2 "
                                "and 3, as read by cect.readers.Wang2024Reader): transmitters "
                                "made and released",
            "nt_uptake": "Wang et al. 2024: transmitter taken up only",
            "nt_other": "Wang et al. 2024: orphan / unknown monoamine / 5-HTP",
            "nt_wormatlas": "OpenWorm's WormAtlas dump (cect/data/Modified celegans db dump.csv)",
            "x_um,y_um,z_um": "cect/data/NeuroML/c302_C2_FW.net.nml (c302 cell positions; "
                              "only the cells of that network)",
            "description": "cect/data/all_cell_info.csv (WormAtlas name expansions)",
        },
        "sources": {
            name: sha256(data / name)
            for name in ("elife-95402-supp2-v1.xlsx", "elife-95402-supp3-v1.xlsx",
                         "Modified celegans db dump.csv", "all_cell_info.csv",
                         "NeuroML/c302_C2_FW.net.nml")
        },
        "counts": {
            "cells": len(rows),
            "by_kind": dict(sorted(Counter(r["kind"] for r in rows).items())),
            "with_neurotransmitter": sum(1 for r in rows if r["neurotransmitter"]),
            "with_position": sum(1 for r in rows if r["x_um"]),
        },
    })
    return out


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode()


def compare(graphml: Path) -> str:
    """Markdown report: the bundled dataset against a Busbice graphml."""
    import networkx as nx

    from worminator.connectome import datasets
    from worminator.connectome.types import Connectome

    g = nx.read_graphml(graphml)
    other = Connectome.from_edges(
        ((u, v, float(d.get("weight", 1))) for u, v, d in g.edges(data=True)),
        cells=list(g.nodes), name=graphml.stem, source=str(graphml),
    )
    ours = datasets.load_dataset("celegans")
    return datasets.compare_connectomes(ours, other).to_markdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DATA_DIR, help="output folder")
    ap.add_argument("--check", action="store_true",
                    help="rebuild in memory and exit 1 if any shipped file differs")
    ap.add_argument("--compare", type=Path, metavar="GRAPHML",
                    help="print how the shipped dataset differs from this graph, then exit")
    args = ap.parse_args(argv)
    if args.compare:
        print(compare(args.compare))
        return 0
    files = render(cect_dir())
    if args.check:
        stale = [n for n, b in files.items() if not (args.out / n).exists() or (args.out / n).read_bytes() != b]
        for n in stale:
            print(f"out of date: {args.out / n}")
        return 1 if stale else 0
    args.out.mkdir(parents=True, exist_ok=True)
    for name, blob in files.items():
        (args.out / name).write_bytes(blob)
        print(f"wrote {args.out / name} ({len(blob)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
