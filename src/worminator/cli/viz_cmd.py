"""``worminator viz``: the live web view of the closed loop (or of a saved run)."""

from __future__ import annotations

import sys
from pathlib import Path

from worminator.cli.common import require_file
from worminator.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser(
        "viz", help="live web view: neurons and robots side by side in a browser",
        description="Run the closed loop live and serve a web page showing every cell's activity "
                    "beside the robots in their arena (the paper's Figure 1), with controls to pause, "
                    "change speed, stimulate, ablate and trace cells. Or replay a saved run.")
    p.add_argument("source", metavar="SOURCE", nargs="?", default=None,
                   help="dataset name (see `worminator datasets`) or connectome file; default: celegans")
    p.add_argument("--robots", type=int, default=None, metavar="N", help="robots in the arena (default 1)")
    p.add_argument("--model", default=None, help="neuron model (busbice, lif; default busbice)")
    p.add_argument("--seed", type=int, default=None, help="seed of the run (default 0)")
    p.add_argument("--world", "--arena", dest="arena", default=None, metavar="NAME|FILE.toml",
                   help="world: a name from `worminator worlds` or a TOML file (default: paper, the 9.5 m ring)")
    p.add_argument("--sensors", dest="sensor_map", default=None, metavar="NAME[,NAME...]",
                   help="sensor map(s), as `worminator run --sensors` (default: paper)")
    p.add_argument("--robot", default=None, help="robot profile name or TOML file (default: turtlebot3_burger)")
    p.add_argument("--load", action="append", default=[], metavar="FILE.py",
                   help="import a plug-in file first (a sensor, motor law, robot... that registers itself), "
                        "as `worminator run --load`")
    p.add_argument("--replay", type=Path, default=None, metavar="RUN.parquet",
                   help="replay a run saved by `worminator run` instead of running live")
    p.add_argument("--host", default="127.0.0.1",
                   help="interface to listen on (default 127.0.0.1; anything else exposes the view, "
                        "which has no authentication, to the network)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0 picks a free one)")
    p.add_argument("--layout", choices=("arbitrary", "class", "body"), default="arbitrary",
                   help="first layout of the neurons (the page can switch): a grid in arbitrary order "
                        "as in the paper (default), bands by class, or body position where known")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulated seconds per wall-clock second (default 1: real time)")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second sent to each viewer (default 30)")
    p.add_argument("--open", action="store_true", help="open the page in a web browser")
    p.set_defaults(func=run)


def _driver(args):
    from worminator.cli.common import load_plugin_files
    from worminator.viz.driver import LiveDriver, ReplayDriver

    load_plugin_files("--load", args.load)  # before any name it registers is looked up
    if args.replay is not None:
        given = [f"--{n}" for n in ("robots", "model", "seed", "robot") if getattr(args, n) is not None]
        given += [flag for flag, key in (("--world", "arena"), ("--sensors", "sensor_map"))
                  if getattr(args, key) is not None]
        if args.source is not None:
            given.insert(0, "SOURCE")
        if given:
            raise ConfigError(f"--replay takes the run's settings from its file; drop {', '.join(given)}")
        require_file("--replay", args.replay)
        return ReplayDriver.from_file(args.replay, speed=args.speed, paused=args.paused)
    from worminator.loop import ClosedLoop, LoopConfig

    cfg = {"n_robots": 1 if args.robots is None else args.robots, "source": args.source,
           "seed": 0 if args.seed is None else args.seed}
    if args.model is not None:
        cfg["model"] = args.model
    if args.arena is not None:
        from worminator.cli.worlds_cmd import load_world

        load_world("--world", args.arena)  # a bad name or file is told naming the flag, with close names
        cfg["arena"] = args.arena
    if args.sensor_map is not None:
        from worminator.body.sensor_map import load_sensor_map

        try:
            load_sensor_map(args.sensor_map)
        except ConfigError as exc:
            raise ConfigError(f"--sensors: {exc}") from None
        cfg["sensor_map"] = args.sensor_map
    if args.robot is not None:
        from worminator.body.robots import load_robot
        from worminator.cli.run_cmd import _body_flag

        _body_flag("--robot", args.robot, load_robot)
        cfg["robot"] = args.robot
    if cfg["n_robots"] < 1:
        raise ConfigError(f"--robots must be >= 1, got {cfg['n_robots']}")
    from worminator.cli.common import require_loop_memory
    from worminator.connectome import load

    connectome = load(args.source)
    require_loop_memory("--robots", cfg["n_robots"], connectome.n_cells)  # live: no trajectory kept
    return LiveDriver(ClosedLoop(LoopConfig(**cfg), connectome=connectome), speed=args.speed, paused=args.paused)


def run(args) -> int:
    import asyncio
    import importlib.util

    from worminator.viz.protocol import SPEED_RANGE
    from worminator.viz.server import VizError, VizServer

    if importlib.util.find_spec("websockets") is None:
        raise VizError("the live view needs the websockets package (part of worminator's base install): "
                       "pip install 'websockets>=13'")
    if not SPEED_RANGE[0] <= args.speed <= SPEED_RANGE[1]:
        raise ConfigError(f"--speed must be in [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}], got {args.speed:g}")
    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be in 0..65535, got {args.port}")
    if not 1 <= args.fps <= 120:  # the server's range, checked here to name the flag
        raise ConfigError(f"--fps must be in [1, 120], got {args.fps:g}")
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    driver = _driver(args)
    hello = driver.hello()
    if args.layout not in hello["layouts"]:
        raise ConfigError(f"--layout {args.layout}: no cell of this connectome has a body position; "
                          f"use {' or '.join(sorted(hello['layouts']))}")
    server = VizServer(driver, args.host, args.port, fps=args.fps, layout=args.layout)

    def ready(srv) -> None:
        what = (f"replay of {args.replay} ({hello['n_robots']} robot(s), {hello['replay']['n_ticks']} ticks)"
                if args.replay is not None else
                f"{hello['source']} ({len(hello['cells'])} cells, {hello['model']}), {hello['n_robots']} robot(s)")
        print(f"worminator viz: {what}")
        for w in getattr(driver, "warnings", ()):
            print(f"worminator viz: note: {w}", file=sys.stderr)
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            print(f"worminator viz: warning: listening on {args.host}: anyone who can reach this port can "
                  "watch and control the run (no authentication)", file=sys.stderr)
        print(f"worminator viz: open {srv.url}  (Ctrl-C to stop)", flush=True)
        if args.open:
            import webbrowser

            webbrowser.open(srv.url)

    try:
        asyncio.run(server.serve_forever(ready))
    except KeyboardInterrupt:
        print("worminator viz: stopped", file=sys.stderr)
    return 0
