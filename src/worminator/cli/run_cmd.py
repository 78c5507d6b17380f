"""``worminator run``: the paper's closed loop on the embedded simulator."""

from __future__ import annotations

import json
import time
from pathlib import Path

from worminator.cli.common import (
    add_source_argument,
    brain_period_s,
    check_file_flags,
    load_plugin_files,
    load_source,
    require_at_least,
    require_duration,
    require_file,
    require_loop_memory,
    require_positive,
    writable_folder,
)
from worminator.connectome.readouts import READOUTS, describe_readout
from worminator.errors import ConfigError, SelectionError, SimulationError


def register(sub) -> None:
    p = sub.add_parser("run", help="drive robots in the ring arena with the connectome (the paper's setup)")
    add_source_argument(p)
    p.add_argument("--robots", type=int, default=10, help="number of robots (default 10)")
    p.add_argument("--duration", type=float, default=600.0, metavar="SECONDS", help="simulated seconds (default 600)")
    p.add_argument("--seed", type=int, default=0, help="seed of every source of variation (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default runs/latest; with --replay --nwb: the replayed file's folder)")
    p.add_argument("--model", default="busbice", metavar="NAME|FILE.py",
                   help="neuron model: a name from `worminator models`, or a model file (a model written in one "
                        "file: docs/models.md 'Writing a neuron model'); default busbice")
    p.add_argument("--population", action="append", default=[], metavar="MODEL:CELLS[@dt=STEP]",
                   help="run CELLS (names, globs, groups) with MODEL instead of --model, at its own time step "
                        "STEP if given (s, ms or us; a multiple of the finest); repeatable, first match wins; e.g. "
                        "--model lif --population hh:'ALM*,AVM,PLM*,AVA*,AVD*,AVB*,PVC*'@dt=0.025ms "
                        "(docs/models.md 'Mixed fidelity', 'Time')")
    p.add_argument("--model-param", action="append", default=[], metavar="[MODEL:]NAME=VALUE",
                   help="set a parameter of --model (or of MODEL, a --population's), e.g. --model lif --model-param "
                        "tau_m_s=0.02; repeatable; the names are those `worminator models` lists")
    p.add_argument("--robot", default="turtlebot3_burger", help="robot profile name or TOML file")
    p.add_argument("--world", "--arena", dest="arena", default="paper", metavar="NAME|FILE.toml",
                   help="world: a name from `worminator worlds` or a TOML file (default: paper, the 9.5 m ring; "
                        "--arena is the old name of this flag)")
    p.add_argument("--sensors", "--sensor-map", dest="sensor_map", default="paper", metavar="NAME[,NAME...]",
                   help="sensor map(s): paper (default: the laser's frontal touch, else food), chemotaxis, touch "
                        "(bumper), thermotaxis, a TOML file, or several joined by commas (paper,chemotaxis)")
    p.add_argument("--motor-map", default="busbice", help="motor map: busbice, differential or a TOML file")
    p.add_argument("--physics", default="kinematic", choices=("kinematic", "mujoco"),
                   help="body physics: kinematic (exact arcs, the fast default) or mujoco (MuJoCo dynamics and "
                        "ray casts; needs worminator[mujoco])")
    p.add_argument("--contact", default="stop", choices=("stop", "slide"),
                   help="kinematic body's wall contact: stop (default: a wall stops the robot) or slide (it scrapes "
                        "along the wall against Coulomb friction, as a Gazebo TurtleBot does); docs/body.md")
    p.add_argument("--readout", default="auto", choices=READOUTS,
                   help="motor readout: auto (default: Busbice's muscles where the connectome has "
                        "them, else all body-wall muscles, else head motor neurons; see docs/datasets.md)")
    p.add_argument("--random-initial-state", action="store_true", help="start each brain from a random state")
    p.add_argument("--record", metavar="CELLS", default=None, help="also record the state of these cells")
    p.add_argument("--ablate", metavar="CELLS", default=None, help="ablate these cells/groups (e.g. table1-gaba)")
    p.add_argument("--replay", type=Path, metavar="RUN.parquet", default=None,
                   help="re-run a saved run from its stored configuration and check it is identical")
    p.add_argument("--nwb", action="store_true",
                   help="also write DIR/trajectories.nwb (Neurodata Without Borders; needs worminator[nwb]); "
                        "with --replay, the replayed run's, beside RUN.parquet unless --out is given")
    p.add_argument("--load", action="append", default=[], metavar="FILE.py",
                   help="import a plug-in file first (a sensor, motor law, robot... that registers itself: "
                        "docs/body.md 'Writing a sensor'), so its names work in --sensors, --motor-map, --robot; "
                        "repeatable; give it to --replay too")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _body_flag(flag: str, value, load) -> None:
    """``load(value)``; a ConfigError again naming ``flag`` (file errors start with the file)."""
    try:
        load(value)
    except ConfigError as exc:
        text = str(value)
        raise ConfigError(f"{flag} {exc}" if str(exc).startswith(text) else f"{flag} {text}: {exc}") from None


def run(args) -> int:
    from worminator.loop import ClosedLoop, LoopConfig

    load_plugin_files("--load", args.load)  # before any name it registers is looked up
    if args.replay is not None:
        return _replay(args)
    if args.out is None:
        args.out = Path("runs/latest")
    # flags checked here so that messages name the flag, not LoopConfig's field
    require_at_least("--robots", args.robots, 1)
    require_at_least("--seed", args.seed, 0)
    require_positive("--duration", args.duration)
    check_file_flags(args.source, weight_attr=args.weight_attr, fmt=args.fmt)  # before --out is made
    from worminator.cli.worlds_cmd import load_world

    load_world("--world", args.arena)  # a bad name or file is told now, naming the flag
    from worminator.body.sensor_map import load_sensor_map

    try:
        load_sensor_map(args.sensor_map)
    except ConfigError as exc:
        hint = ("; a sensor written in a file of its own is loaded with --load FILE.py"
                if "no sensor named" in str(exc) and not args.load else "")
        raise ConfigError(f"--sensors: {exc}{hint}") from None
    from worminator.body.motor_map import load_motor_map
    from worminator.body.robots import load_robot

    _body_flag("--robot", args.robot, load_robot)
    _body_flag("--motor-map", args.motor_map, load_motor_map)
    if args.nwb:
        from worminator.export.nwb import require_pynwb

        require_pynwb()  # before the run: a missing extra is told at once
    if args.physics == "mujoco":
        from worminator.body.mujoco_world import require_mujoco

        try:
            require_mujoco()
        except ConfigError as exc:
            raise ConfigError(f"--physics mujoco: {exc}") from None
    from worminator.models.base import get_model

    try:
        get_model(args.model)  # a registered name or a model file, told now naming the flag
    except ConfigError as exc:
        raise ConfigError(f"--model {args.model}: {exc}") from None
    populations = parse_populations(args.population)
    model_params = parse_model_params(args.model_param, args.model)
    config = LoopConfig(
        n_robots=args.robots, duration_s=args.duration, seed=args.seed, source=args.source, model=args.model,
        model_params=model_params,
        robot=args.robot, arena=args.arena, sensor_map=args.sensor_map, motor_map=args.motor_map, physics=args.physics,
        contact=args.contact, random_initial_state=args.random_initial_state, record_cells=args.record, readout=args.readout,
        populations=populations,
    )
    period_s = brain_period_s(config)
    require_duration("--duration", args.duration, period_s)
    connectome = load_source(args)
    require_loop_memory("--robots", args.robots, connectome.n_cells, int(args.duration / period_s))
    for model, cells in populations:
        try:
            connectome.select(_split_dt(cells)[0])
        except SelectionError as exc:
            raise SelectionError(f"--population {model}:{cells}: {exc}") from None
    writable_folder("--out", args.out)  # before the run, not after it
    for flag, cells in (("--record", args.record), ("--ablate", args.ablate)):
        if cells:
            try:
                connectome.select(cells)
            except SelectionError as exc:
                raise SelectionError(f"{flag} {cells}: {exc}") from None
    loop = ClosedLoop(config, connectome=connectome)
    print(describe_readout(loop.network.readout, loop.network.cells))
    if args.ablate:
        loop.set_network(loop.base_network.remove_cells(args.ablate))
    t0 = time.perf_counter()
    try:
        traj = loop.run(progress=not args.no_progress)
    except SimulationError as exc:
        # a stopped run keeps the periods it completed (busbice's overflow, a diverged brain)
        done = getattr(exc, "trajectories", None)
        if done is None or not done.n_ticks:
            if "need integer weights" in str(exc):  # which input, and what to do
                raise SimulationError(f"{exc}: SOURCE {args.source or 'celegans'} has fractional weights; run it "
                                      "with a continuous model (--model lif, graded, izhikevich, hh)") from None
            raise
        args.out.mkdir(parents=True, exist_ok=True)
        path = done.save(args.out / "trajectories.partial.parquet")
        raise SimulationError(f"{exc}; the {done.n_ticks} periods before it are in {path}") from None
    wall = time.perf_counter() - t0
    return _write_outputs(args.out, traj, loop, wall, nwb=args.nwb, ablated=args.ablate)


def _split_dt(cells: str, where: str = "--population") -> tuple[str, float | None]:
    """(cells, own step or None) of a --population value's CELLS[@dt=STEP] (lazy: the engine's
    package imports numba)."""
    from worminator.engine.population_time import split_selection_dt as split

    return split(cells, where)


def parse_populations(values: list[str]) -> tuple[tuple[str, str], ...]:
    """``--population MODEL:CELLS`` values -> ((model, cells), ...); ConfigError naming the
    flag and the value for a missing part or an unknown model."""
    from worminator.models.base import get_model

    out = []
    for value in values:
        model, sep, cells = value.partition(":")
        model, cells = model.strip(), cells.strip()
        if not sep or not model or not cells:
            raise ConfigError(f"--population {value!r}: expected MODEL:CELLS[@dt=STEP], e.g. hh:'AVA*,AVB*'@dt=0.01ms")
        _split_dt(cells, f"--population {model}:")  # a bad @dt= is told here, naming the flag
        try:
            get_model(model)  # a registered name or a model file (FILE.py)
        except ConfigError as exc:
            raise ConfigError(f"--population {value!r}: {exc}") from None
        out.append((model, cells))
    return tuple(out)


def parse_model_params(values: list[str], model: str) -> dict[str, dict]:
    """``--model-param [MODEL:]NAME=VALUE`` values -> LoopConfig's ``model_params`` (MODEL:
    default ``model``, the --model); VALUE an integer, else a number, else a string (a
    preset's name). ConfigError naming the flag, the value, the parameter and the model's
    parameters for a malformed value, an unknown parameter or a value the model refuses
    (:func:`worminator.loop.config.check_model_param`, the check a TOML's model_params has)."""
    from worminator.loop.config import check_model_param

    out: dict[str, dict] = {}
    for raw in values:
        target, eq, text = raw.partition("=")
        owner, colon, name = target.rpartition(":")
        owner, name, text = (owner.strip() if colon else model), name.strip(), text.strip()
        if not eq or not name or not text:
            raise ConfigError(f"--model-param {raw!r}: expected [MODEL:]NAME=VALUE, e.g. --model lif --model-param "
                              "tau_m_s=0.02 (`worminator models` lists each model's parameters)")
        value = _parse_value(text)
        try:
            check_model_param(owner, name, value)
        except ConfigError as exc:
            raise ConfigError(f"--model-param {raw}: {exc}") from None
        out.setdefault(owner, {})[name] = value
    return out


def _parse_value(text: str):
    """An integer, else a float, else the text itself (a preset's name)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _replay(args) -> int:
    """run --replay RUN.parquet [--nwb]: re-run the saved run, check it is identical and,
    with --nwb, write the NWB of the re-run (beside RUN.parquet, or in --out DIR)."""
    from worminator.loop.runner import replay_loop

    require_file("--replay", args.replay)
    nwb_path = None
    if args.nwb:
        from worminator.export.nwb import require_pynwb

        require_pynwb()  # before the replay: a missing extra is told at once
        folder = args.out if args.out is not None else args.replay.parent
        nwb_path = writable_folder("--out", folder) / (
            "trajectories.nwb" if args.out is not None else args.replay.with_suffix(".nwb").name)
    try:
        saved, loop = replay_loop(args.replay)
    except ConfigError as exc:
        if "no sensor named" not in str(exc) or args.load:
            raise
        raise ConfigError(f"{exc}; a sensor written in a file of its own is loaded with --load FILE.py, "
                          "as in the run") from None
    again = loop.run(saved.t_s[-1] if saved.n_ticks else 0.0)
    same = saved.equals(again)
    print(f"replayed {args.replay}: {saved.n_robots} robots, {saved.t_s[-1] if saved.n_ticks else 0:.1f} s: "
          + ("identical" if same else "DIFFERENT"))
    if nwb_path is not None:
        if not same:  # the re-run is not the saved run: an NWB of it would be mislabelled
            print(f"no NWB written: the re-run differs from {args.replay}")
        else:
            from worminator.export.nwb import trajectories_to_nwb

            trajectories_to_nwb(again, nwb_path, loop.network, sensor_map=loop.world.sensor_map)
            print(f"wrote {nwb_path}")
    return 0 if same else 1


def _write_outputs(out: Path, traj, loop, wall_s: float, nwb: bool = False, ablated: str | None = None) -> int:
    from worminator.experiments.metrics import summarize
    from worminator.plots.trajectories import plot_trajectories

    out.mkdir(parents=True, exist_ok=True)
    traj.save(out / "trajectories.parquet")
    if getattr(traj, "neural_state", None) is not None:
        import numpy as np

        np.savez_compressed(out / "neural.npz", cells=np.array(traj.neural_cells), state=traj.neural_state,
                            t_s=traj.t_s)
    # the figure must tell an ablated run from an unmodified one on its own
    network = loop.connectome.name or "connectome"
    if ablated:
        network += f", ablated {ablated}"
    title = f"{network}: {traj.n_robots} robots, {traj.t_s[-1] if traj.n_ticks else 0:.0f} s"
    figs = plot_trajectories(traj, loop.arena, out / "trajectories", title=title)
    summary = summarize(traj)
    summary["wall_s"] = round(wall_s, 3)
    summary["config"] = traj.config
    summary["brain"] = traj.brain  # each population's time step and steps per period
    from worminator.learning.evaluate import chemotaxis_summary

    chem = chemotaxis_summary(traj.x_m[-1], traj.y_m[-1], loop.arena) if traj.n_ticks else None
    if chem is not None:  # a world with food: the assay's index, (A - C) / N (docs/learning.md)
        summary["chemotaxis_index"] = chem["chemotaxis_index"]
        summary["final_distance_to_food_m"] = chem["mean_final_distance_to_food_m"]
        summary["chemotaxis"] = chem
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if nwb:
        from worminator.export.nwb import trajectories_to_nwb

        trajectories_to_nwb(traj, out / "trajectories.nwb", loop.network, sensor_map=loop.world.sensor_map)
    print(f"{traj.n_robots} robots x {summary['duration_s']:.0f} s simulated in {wall_s:.2f} s")
    print(f"mean speed {summary['mean_speed_mps']:.4f} m/s (SEM {summary['mean_speed_sem_mps']:.4f}), "
          f"barrier contacts {summary['barrier_contacts']}, reversals {summary['reversals']}"
          + (f", chemotaxis index {chem['chemotaxis_index']:.2f}, final distance to food "
             f"{chem['mean_final_distance_to_food_m']:.2f} m" if chem is not None else ""))
    print(f"wrote {out / 'trajectories.parquet'}, {', '.join(str(f) for f in figs)}, {out / 'summary.json'}"
          + (f", {out / 'trajectories.nwb'}" if nwb else ""))
    _tell_silent_readout(traj)
    return 0


def _tell_silent_readout(traj) -> None:
    """One line on stderr when the motor readout was 0 in every period of the run: no robot
    drove, which a mean speed of 0 alone does not explain (lif's default synaptic scale,
    1 mV per unit weight against a 15 mV threshold gap, never carries the sensory electrodes'
    input to the muscles)."""
    import sys

    import numpy as np

    if not traj.n_ticks or np.any(traj.motor_left) or np.any(traj.motor_right):
        return
    model = (traj.config or {}).get("model")
    hint = "; e.g. --model-param weight_scale_mv=3 for lif" if model == "lif" else ""
    print(f"note: the motor readout was 0 in all {traj.n_ticks} periods, so no robot drove: the sensors' input "
          f"never reached the readout cells (too weak a synaptic scale, or too short a run{hint})", file=sys.stderr)
