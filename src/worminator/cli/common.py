"""Arguments and helpers shared by several subcommands."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from worminator.errors import ConfigError


def add_source_argument(parser: argparse.ArgumentParser, optional: bool = True) -> None:
    """SOURCE (dataset name or file; default: the bundled ``celegans``) and --weight-attr."""
    parser.add_argument(
        "source", metavar="SOURCE", nargs="?" if optional else None, default=None,
        help="dataset name (see `worminator datasets`) or connectome file (GraphML, GEXF, GML, "
             "node-link JSON, CSV/TSV edge list, Pajek, NeuroML 2); default: celegans",
    )
    # default None, not "weight": so that a --weight-attr given with a dataset can be told
    parser.add_argument("--weight-attr", default=None, metavar="NAME",
                        help="edge attribute of a connectome file holding the weight (default: weight)")
    parser.add_argument("--format", dest="fmt", default=None, metavar="FMT",
                        help="connectome file format when the suffix does not tell "
                             "(graphml, gexf, gml, json, csv, tsv, ...)")


def load_source(args: argparse.Namespace):
    """The Connectome that SOURCE, --weight-attr and --format name (see
    :func:`add_source_argument`); --format or --weight-attr with a dataset is a ConfigError."""
    from worminator.connectome import load

    check_file_flags(args.source, weight_attr=args.weight_attr, fmt=args.fmt)
    return load(args.source, weight_attr=args.weight_attr or "weight", fmt=args.fmt)


def check_file_flags(source: str | None, *, weight_attr: str | None, fmt: str | None) -> None:
    """ConfigError naming the flag when --format or --weight-attr comes with a dataset name
    (or no SOURCE: the bundled dataset): they only describe files, and a dataset would
    silently ignore them. A file wins over a dataset of the same name, as in ``load``."""
    from worminator.connectome.datasets import DEFAULT_DATASET, is_dataset_name

    given = [f"{flag} {value}" for flag, value in (("--format", fmt), ("--weight-attr", weight_attr))
             if value is not None]
    if not given:
        return
    if source is None:
        what = f"no SOURCE was given, so the bundled dataset {DEFAULT_DATASET!r} is loaded"
    elif not Path(source).exists() and is_dataset_name(source):
        what = f"SOURCE {source!r} is a dataset name"
    else:
        return
    raise ConfigError(f"{' and '.join(given)}: {what}, and datasets come in their own format and weights; "
                      "these flags are for connectome files (drop them, or give a file)")


def require_at_least(flag: str, value: int, minimum: int) -> None:
    """ConfigError naming ``flag`` unless ``value >= minimum`` (checked here, before the
    library, whose messages would name its own parameter instead of the flag)."""
    if value < minimum:
        raise ConfigError(f"{flag} must be >= {minimum}, got {value}")


def require_positive(flag: str, value: float | None) -> None:
    """ConfigError naming ``flag`` unless ``value`` is None or a finite number > 0."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag} must be a positive number of seconds, got {value:g}")


def require_file(flag: str, path: Path) -> None:
    """ConfigError ``FLAG PATH: no such file`` (or: not a file) before anything opens it;
    ``flag`` "" for a positional argument."""
    where = f"{flag} {path}" if flag else str(path)
    if not path.exists():
        raise ConfigError(f"{where}: no such file")
    if not path.is_file():
        raise ConfigError(f"{where}: not a file")


def brain_period_s(config) -> float:
    """The brain's tick of a LoopConfig: its brain_dt_s, else its scanner's period."""
    if config.brain_dt_s is not None:
        return float(config.brain_dt_s)
    from worminator.body.scanner import load_scanner

    return float(load_scanner(config.scanner).period_s)


def require_duration(flag: str, duration_s: float, period_s: float) -> None:
    """A run shorter than one brain period would simulate nothing ("0 s", an empty figure)."""
    require_positive(flag, duration_s)
    if duration_s < period_s:
        raise ConfigError(f"{flag} {duration_s:g}: shorter than one brain period ({period_s:g} s), "
                          f"so nothing would run; give at least {period_s:g}")


def writable_folder(flag: str, out: Path) -> Path:
    """Create the output folder ``out`` (and parents); ConfigError naming ``flag`` if it cannot be."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{flag} {out}: cannot create the folder ({exc.strerror or exc})") from None
    return out


#: bytes a closed loop keeps per robot per brain tick at least (the Trajectories columns:
#: five float64 pose/speed columns, two int64 motor sums, three one-byte flags)
TRAJECTORY_BYTES_PER_ROBOT_TICK = 5 * 8 + 2 * 8 + 3


def machine_memory_bytes() -> int | None:
    """This machine's physical memory (None where the OS does not say)."""
    import os

    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def require_loop_memory(robots_flag: str, n_robots: int, n_cells: int, n_ticks: int = 0,
                        duration_flag: str = "--duration") -> None:
    """ConfigError naming the flags when ``n_robots`` brains (state and fired flag of
    ``n_cells`` cells each) and ``n_ticks`` ticks of their trajectories cannot fit in this
    machine's memory: found before numpy fails to allocate them, part way into a run (a
    lower bound; the run needs other buffers too)."""
    have = machine_memory_bytes()
    need = n_robots * (n_cells * 9 + n_ticks * TRAJECTORY_BYTES_PER_ROBOT_TICK)
    if have is not None and need > have:
        over = f"{robots_flag} {n_robots}" + (f" for {n_ticks} brain ticks ({duration_flag})" if n_ticks else "")
        raise ConfigError(f"{over} needs at least {need / 2**30:,.1f} GiB of memory, more than this machine's "
                          f"{have / 2**30:,.1f} GiB; run fewer robots" + (" or a shorter run" if n_ticks else ""))


_PLUGIN_FILES: dict[str, object] = {}


def load_plugin_files(flag: str, paths) -> None:
    """Import each Python file in ``paths`` once per process: a plug-in that registers a
    sensor, a motor law or map, a robot, a neuron model... (docs/body.md "Writing a
    sensor"), so that the names it registers work in the flags after it. ConfigError, one
    line naming ``flag`` and the file, when one is missing or fails to import."""
    import hashlib
    import sys

    from worminator.kernel_codegen import import_file

    for raw in paths or ():
        file = Path(raw).expanduser()
        if file.suffix != ".py":
            raise ConfigError(f"{flag} {raw}: expected a Python file ending in .py")
        if not file.is_file():
            raise ConfigError(f"{flag} {raw}: no such file")
        key = str(file.resolve())
        if key in _PLUGIN_FILES:
            continue
        # a name stable across processes: numba's cache of the file's kernels (cache=True)
        # names their module, and a later process must import the same name. The file's
        # stem, as `import my_light` names it in Python (docs/body.md), where that is free
        name = file.stem
        if not name.isidentifier() or name in sys.modules:
            name = "worminator_plugin_" + hashlib.sha1(key.encode()).hexdigest()[:16]
        try:
            module = import_file(file, name)
        except Exception as exc:  # the user's file: any error is told in one line, naming it
            text = " ".join(str(exc).split())
            raise ConfigError(f"{flag} {raw} failed to import: {type(exc).__name__}: {text}") from None
        _PLUGIN_FILES[key] = module
