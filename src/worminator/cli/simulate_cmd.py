"""``worminator simulate``: run a connectome open loop under an electrode schedule."""

from __future__ import annotations

from pathlib import Path

from worminator.cli.common import (
    add_source_argument,
    load_source,
    machine_memory_bytes,
    require_at_least,
    require_file,
    require_positive,
    writable_folder,
)
from worminator.connectome.readouts import READOUTS, choose_readout, describe_readout, readout_sizes
from worminator.errors import ConfigError, SelectionError


def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a connectome under an electrode schedule; save the recording")
    add_source_argument(p)
    p.add_argument("--model", default="busbice", metavar="NAME|FILE.py",
                   help="neuron model: a name from `worminator models` or a model file (default busbice)")
    p.add_argument("--stimulus", metavar="SCHEDULE.csv", type=Path,
                   help="CSV with columns tick,neuron (optional instance): each row fires that neuron by electrode")
    p.add_argument("--ticks", type=int, required=True, metavar="N", help="number of ticks to run")
    p.add_argument("--out", type=Path, required=True, metavar="REC.npz",
                   help="recording to write (.npz; .parquet for a table; .nwb for NWB, needs worminator[nwb])")
    p.add_argument("--order", choices=("file", "synchronous"), default="file",
                   help="update order of a model with an order option (busbice's; default: file, the "
                        "original's sweep)")
    p.add_argument("--motor-readout", choices=READOUTS, default="published",
                   help="motor readout, as `run --readout`: Busbice's muscle lists as published (default; "
                        "MDL21/MVL21 on the right list) or corrected, every body-wall muscle (muscles), "
                        "head motor neurons (motor-neurons, fired cells counted), or auto; see docs/datasets.md")
    p.add_argument("--instances", type=int, default=1, metavar="B", help="batch size (default 1)")
    p.add_argument("--dtype", choices=("int32", "int64"), default=None,
                   help="state type of a model with a dtype option (busbice's accumulators; default int64)")
    p.add_argument("--dt", dest="dt_s", type=float, default=None, metavar="SECONDS", help="tick duration")
    p.add_argument("--record", metavar="CELLS", default=None,
                   help="cells to record (names, globs, groups; default every cell)")
    p.set_defaults(func=run)


def run(args) -> int:
    from worminator.engine import Schedule, Simulation, compile_network
    from worminator.models.base import get_model

    # flags checked here so that messages name the flag, not the library's parameter
    require_at_least("--ticks", args.ticks, 0)
    require_at_least("--instances", args.instances, 1)
    require_positive("--dt", args.dt_s)
    if args.stimulus is not None:
        require_file("--stimulus", args.stimulus)
    if args.out.suffix not in (".npz", ".parquet", ".nwb"):
        raise ConfigError(f"--out {args.out}: use a .npz, .parquet or .nwb file name")
    if args.out.is_dir():  # found now, not when the finished recording is moved into place
        raise ConfigError(f"--out {args.out}: is a folder; give the recording's file name (e.g. {args.out}/rec.npz)")
    if args.out.suffix == ".nwb":
        from worminator.export.nwb import require_pynwb

        require_pynwb()  # before the run: a missing extra is told at once
    try:
        model = get_model(args.model)  # a registered name or a model file
    except ConfigError as exc:
        raise ConfigError(f"--model {args.model}: {exc}") from None
    # --order and --dtype are the model's constructor options, where it has them
    options = model.options()
    if args.dtype is not None and "dtype" not in options:
        raise ConfigError(f"--dtype {args.dtype}: model {model.name} has no dtype option "
                          f"(its options: {', '.join(options) or 'none'})")
    if args.order != "file" and "order" not in options:  # it would do nothing, and be recorded
        raise ConfigError(f"--order {args.order}: model {model.name} has no update order "
                          f"(its options: {', '.join(options) or 'none'})")
    given = {k: v for k, v in (("order", args.order), ("dtype", args.dtype)) if k in options and v is not None}
    model = model.with_options(**given)
    connectome = load_source(args)
    net = compile_network(connectome, model, readout=args.motor_readout, dt_s=args.dt_s, order=args.order)
    _tell_readout(args.motor_readout, net, connectome.name or str(connectome.source))
    schedule = Schedule.from_csv(args.stimulus, net) if args.stimulus else None
    if schedule is not None:
        # a row past the run would be dropped without a word: say so instead
        schedule.check_fits(args.ticks, args.instances, ticks_name="--ticks", instances_name="--instances")
    n_recorded = net.n_cells
    if args.record:
        try:
            n_recorded = len(net.select(args.record))
        except SelectionError as exc:
            raise SelectionError(f"--record {args.record}: {exc}") from None
    # the recording keeps each cell's primary state in its model's dtype
    itemsize = max(p.model.init_state(p.params, 1)[p.model.primary].dtype.itemsize for p in net.populations)
    _check_memory(args.ticks, args.instances, net.n_cells, n_recorded, itemsize)
    sim = Simulation(net, args.instances)
    if args.record:
        sim.record(args.record)
    writable_folder("--out", args.out.parent)
    rec = sim.run(args.ticks, schedule)
    rec.meta.update({"source": str(connectome.source), "model": args.model, "order": args.order,
                     "motor_readout": net.readout.name if net.readout is not None else None})
    if args.out.suffix == ".nwb":
        from worminator.export.nwb import recording_to_nwb

        settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items() if k != "func"}
        recording_to_nwb(rec, args.out, net, schedule=schedule, settings=settings)
    else:
        if args.out.suffix == ".npz" and args.instances == 1:
            rec = rec.instance(0)  # (ticks x cells), the reference trace's layout
        rec.save(args.out)
    fired = int(rec.fired.sum()) if rec.fired is not None else 0
    print(f"simulated {args.ticks} ticks of {len(net.cells)} cells x {args.instances} instance(s) "
          f"({args.model}{f', order {args.order}' if 'order' in options else ''}); {fired} spikes; "
          f"wrote {args.out}")
    return 0


def _tell_readout(asked: str, net, connectome_name: str) -> None:
    """Print which cells the motor columns read, or why there are none (a readout whose
    cells the connectome lacks leaves the recording without motor columns)."""
    if net.readout is not None:
        print(describe_readout(net.readout, net.cells))
        return
    found = "; ".join(f"{n}: {left} left, {right} right" for n, (left, right) in readout_sizes(net.cells).items())
    fits = choose_readout(net.cells)
    hint = f"; --motor-readout {fits} (or auto) reads this connectome" if fits else ""
    print(f"note: --motor-readout {asked} finds no cells in {connectome_name}, so the recording has no "
          f"motor_left/motor_right ({found}){hint}")


def _check_memory(n_ticks: int, n_instances: int, n_cells: int, n_recorded: int, itemsize: int) -> None:
    """ConfigError naming the flags when the state (instances x cells) and the recording
    (ticks x instances: the recorded cells' state, every cell's fired flag) cannot fit in
    this machine's memory, found before numpy fails to allocate them (a lower bound: the
    run needs other buffers too)."""
    need = n_instances * n_cells * itemsize + n_ticks * n_instances * (n_recorded * itemsize + n_cells)
    have = machine_memory_bytes()
    if have is not None and need > have:  # None: the OS does not say; numpy's own error will
        raise ConfigError(f"--ticks {n_ticks} x --instances {n_instances} x {n_recorded} recorded cells need at "
                          f"least {_gib(need)} of memory, more than this machine's {_gib(have)}; run fewer "
                          "--ticks or --instances, or --record fewer cells")


def _gib(n_bytes: int) -> str:
    return f"{n_bytes / 2**30:,.1f} GiB"
