"""``worminator info SOURCE``: what a connectome holds.

A whole-brain source (``flywire-synthetic`` or a FlyWire folder, see
:mod:`worminator.connectome.flywire`) is summarised by its numbers instead (neurons,
edges, synapses, excitatory fractions, degree percentiles, memory): it has no cell names,
kinds or groups.
"""

from __future__ import annotations

import json

from worminator.cli.common import add_source_argument, load_source


def register(sub) -> None:
    p = sub.add_parser("info", help="summarise a connectome (cells by kind, edges by class, groups)")
    add_source_argument(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args) -> int:
    from worminator.connectome.datasets import is_whole_brain_source

    if args.source is not None and is_whole_brain_source(args.source):
        return _run_whole_brain(args)
    c = load_source(args)
    summary = c.summary()
    from worminator.connectome.groups import list_groups

    groups = {g.name: len(g.cells) for g in list_groups(c)}
    summary["groups"] = groups
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{summary['name'] or c.source}: {summary['cells']} cells, {summary['edges']} edges")
    print("  cells:  " + ", ".join(f"{k} {v}" for k, v in summary["cells_by_kind"].items()))
    print("  edges:  " + ", ".join(f"{k} {v}" for k, v in summary["edges_by_class"].items()))
    counts = summary.get("source_counts")
    if counts:  # what the file held before parallel connections were summed into edges
        details = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in counts.items() if k != "connections" and v)
        notes = [note for key, note in (("inhibitory", "inhibitory: of negative sign, among the others"),
                                        ("electrical", "a gap junction is an edge each way"))
                 if counts.get(key)]
        notes = f" ({'; '.join(notes)})" if notes else ""
        print(f"  file:   {counts.get('connections')} connections ({details}), merged into {summary['edges']} edges"
              + notes)
    if summary["edges"]:
        kind = "integer" if summary["weight_is_integer"] else "real"
        print(f"  weights: {kind}, {summary['weight_min']:g} .. {summary['weight_max']:g}")
    print("  groups: " + ", ".join(f"{k} ({v})" for k, v in groups.items()))
    return 0


def whole_brain_summary(conn) -> dict:
    """Numbers of a SparseConnectome: counts, excitatory fractions (of edges, of synapses,
    of neurons with out-edges), in- and out-degree percentiles, and the bytes its arrays take."""
    import numpy as np

    n = conn.n_neurons
    synapses = int(conn.synapses.sum(dtype=np.int64))
    sends = np.zeros(n, bool)
    sends[conn.pre] = True
    sends_excitation = np.zeros(n, bool)
    sends_excitation[conn.pre[conn.excitatory]] = True

    def degrees(index: np.ndarray) -> dict:
        d = np.bincount(index, minlength=n)
        p50, p90, p99 = np.percentile(d, [50, 90, 99]) if n else (0, 0, 0)
        return {"mean": float(d.mean()), "p50": float(p50), "p90": float(p90), "p99": float(p99),
                "max": int(d.max())}

    memory = sum(a.nbytes for a in (conn.neuron_id, conn.pre, conn.post, conn.synapses, conn.excitatory))
    return {
        "name": conn.name, "source": conn.source, "whole_brain": True,
        "neurons": n, "edges": conn.n_edges, "synapses": synapses,
        "excitatory_edge_fraction": float(conn.excitatory.mean()) if conn.n_edges else 0.0,
        "excitatory_synapse_fraction": (float(conn.synapses[conn.excitatory].sum(dtype=np.int64)) / synapses
                                        if synapses else 0.0),
        "excitatory_neuron_fraction": float(sends_excitation[sends].mean()) if sends.any() else 0.0,
        "out_degree": degrees(conn.pre), "in_degree": degrees(conn.post),
        "memory_bytes": int(memory), "bytes_per_edge": memory / conn.n_edges if conn.n_edges else 0.0,
    }


def _run_whole_brain(args) -> int:
    from worminator.connectome.datasets import load_whole_brain
    from worminator.errors import ConfigError

    given = [f"{flag} {value}" for flag, value in (("--format", args.fmt), ("--weight-attr", args.weight_attr))
             if value is not None]
    if given:
        raise ConfigError(f"{' and '.join(given)}: SOURCE {args.source!r} is a whole-brain connectome, which comes "
                          "in its own format and weights; these flags are for connectome files")
    s = whole_brain_summary(load_whole_brain(args.source))
    if args.json:
        print(json.dumps(s, indent=2))
        return 0

    def deg(d: dict) -> str:
        return f"mean {d['mean']:.1f}, median {d['p50']:g}, p90 {d['p90']:g}, p99 {d['p99']:g}, max {d['max']:,}"

    print(f"{s['name'] or s['source']}: {s['neurons']:,} neurons, {s['edges']:,} edges, {s['synapses']:,} synapses")
    print(f"  excitatory: {s['excitatory_edge_fraction']:.3f} of edges, {s['excitatory_synapse_fraction']:.3f} of "
          f"synapses, {s['excitatory_neuron_fraction']:.3f} of presynaptic neurons")
    print(f"  out-degree: {deg(s['out_degree'])}")
    print(f"  in-degree:  {deg(s['in_degree'])}")
    print(f"  memory: {s['memory_bytes'] / 1e6:,.1f} MB in the loaded arrays ({s['bytes_per_edge']:.1f} bytes per edge)")
    print(f"  source: {s['source']}; whole-brain: run it with `worminator wholebrain`")
    return 0
