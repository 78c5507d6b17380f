"""Arguments and helpers shared by several subcommands."""

from __future__ import annotations

import argparse


def add_source_argument(parser: argparse.ArgumentParser, optional: bool = True) -> None:
    """SOURCE (dataset name or file; default: the bundled ``celegans``) and --weight-attr."""
    parser.add_argument(
        "source", metavar="SOURCE", nargs="?" if optional else None, default=None,
        help="dataset name (see `worminator datasets`) or connectome file (GraphML, GEXF, GML, "
             "node-link JSON, CSV/TSV edge list, Pajek, NeuroML 2); default: celegans",
    )
    parser.add_argument("--weight-attr", default="weight", metavar="NAME",
                        help="edge attribute holding the weight (default: weight)")
    parser.add_argument("--format", dest="fmt", default=None, metavar="FMT",
                        help="file format when the suffix does not tell (graphml, gexf, gml, json, csv, tsv, ...)")


def load_source(args: argparse.Namespace):
    from worminator.connectome import load

    return load(args.source, weight_attr=args.weight_attr, fmt=args.fmt)
