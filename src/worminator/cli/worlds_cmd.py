"""``worminator worlds``: the bundled worlds (arenas), what each contains, and their figures."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from worminator.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("worlds", help="list the worlds `worminator run --world` accepts")
    p.add_argument("worlds", nargs="*", metavar="WORLD",
                   help="only these worlds: bundled names or .toml files of your own (default: every bundled one)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--plot", type=Path, default=None, metavar="DIR",
                   help="also draw each world (walls, field heat map, start pose, goal) as DIR/<name>.png")
    p.set_defaults(func=run)


def load_world(flag: str, value):
    """The Arena a ``--world`` value names (bundled name or .toml file); a ConfigError
    naming the flag otherwise (with close names for a misspelt one)."""
    import difflib

    from worminator.body.arena import arena_names, load_arena

    text = str(value)
    is_path = isinstance(value, Path) or text.endswith(".toml") or "/" in text or "\\" in text
    if not is_path and text not in arena_names():
        close = difflib.get_close_matches(text, arena_names(), n=2)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        raise ConfigError(f"{flag} {text}: no such world{hint} (worlds: {', '.join(arena_names())}; "
                          "see `worminator worlds`, or give a .toml file)")
    try:
        return load_arena(value)
    except ConfigError as exc:
        # file errors already start with the file's name
        raise ConfigError(f"{flag} {exc}" if str(exc).startswith(text) else f"{flag} {text}: {exc}") from None


def world_info(arena) -> dict:
    """What a world contains, as plain data (the ``--json`` record)."""
    walls = Counter(type(s).__name__.lower() for s in arena.shapes)
    info = {
        "name": arena.name,
        "description": arena.description,
        "start": {"x_m": arena.start_m[0], "y_m": arena.start_m[1], "heading_deg": arena.start_heading_deg},
        "walls": dict(sorted(walls.items())),
        "n_primitives": arena.n_primitives,
        "bounds_m": list(arena.bounds_m()),
        "fields": [{"kind": f.kind, "profile": f.profile, "unit": f.unit, "summary": f.describe(), **f.to_dict()}
                   for f in arena.fields],
        "goal": None if arena.goal_m is None else {"x_m": arena.goal_m[0], "y_m": arena.goal_m[1],
                                                    "radius_m": arena.goal_radius_m},
    }
    return info


def _walls_text(walls: dict) -> str:
    return ", ".join(f"{n} {kind}{'s' if n > 1 else ''}" for kind, n in walls.items()) or "-"


def run(args) -> int:
    from worminator.body.arena import arena_names, load_arena

    given = list(getattr(args, "worlds", None) or [])
    worlds = [load_world("WORLD", w) for w in given] if given else [load_arena(n) for n in arena_names()]
    # a figure's file is named by the world's name (a file's: its stem when it has none)
    names = [a.name or Path(w).stem for a, w in zip(worlds, given, strict=True)] if given else list(arena_names())
    infos = [world_info(a) for a in worlds]
    written = []
    if args.plot is not None:
        from worminator.body.robots import load_robot
        from worminator.body.scanner import load_scanner
        from worminator.cli.common import writable_folder
        from worminator.plots.worlds import plot_world

        writable_folder("--plot", args.plot)
        # drawn with the default robot and scanner of `worminator run`
        radius_m = load_robot("turtlebot3_burger").radius_m
        range_m = load_scanner("lds01").range_max_m
        for name, arena in zip(names, worlds, strict=True):
            written += plot_world(arena, args.plot / name, radius_m, range_m)
    if args.json:
        print(json.dumps(infos, indent=2))
        return 0
    rows = [(i["name"], _walls_text(i["walls"]),
             ", ".join(f"{f['kind']} ({f['profile']})" for f in i["fields"]) or "-",
             "yes" if i["goal"] else "-", i["description"]) for i in infos]
    header = ("NAME", "WALLS", "FIELDS", "GOAL", "DESCRIPTION")
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(4)]
    for r in [header, *rows]:
        print("  ".join(f"{r[k]:<{widths[k]}}" for k in range(4)) + "  " + r[4])
    print("\nDefault: paper. Use one with `worminator run --world NAME`, or give a .toml file of your own (see docs/body.md, Worlds).")
    if written:
        print(f"wrote {', '.join(str(p) for p in written)}")
    return 0
