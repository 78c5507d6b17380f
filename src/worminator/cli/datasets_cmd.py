"""``worminator datasets``: the connectomes available by name."""

from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser("datasets", help="list the connectome datasets available by name")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args) -> int:
    from worminator.connectome.datasets import list_datasets

    infos = list_datasets()
    if args.json:
        print(json.dumps([i.__dict__ for i in infos], indent=2))
        return 0
    width = max(len(i.name) for i in infos)
    for i in infos:
        status = "bundled" if i.needs_extra is None else ("ready" if i.available else f"needs [{i.needs_extra}]")
        print(f"{i.name:<{width}}  {status:<14} {i.description}")
    return 0
