"""NWB export: an open-loop Recording or a closed-loop run as one Neurodata Without Borders file.

pynwb is an optional extra (``pip install 'worminator[nwb]'``) and is imported inside the
functions that write, so the rest of worminator never needs it.

Layout of a file (one NWBFile per run; ``k`` = instance or robot number):

* general: ``session_description``, ``experiment_description``, ``identifier`` (a UUID),
  ``session_start_time`` (when the file was written: a simulation has no wall-clock
  session), ``protocol`` (the run's settings and package versions as JSON),
  ``surgery`` (the perturbations applied to the compiled network, in order, as JSON: in
  C. elegans, ablation is surgery), ``stimulus_notes`` (which electrodes fired what),
  ``subject`` (the simulated nervous system: species only where the connectome is the
  worm's).
* processing/connectome: ``cells`` (DynamicTable, one row per cell, id = the network's cell
  index: cell, kind, neurotransmitter, side, model, removed), ``synapses`` (the compiled
  network's edges that ran, after perturbations: pre and post as regions of ``cells``,
  weight, synapse_class), ``recorded_cells`` (one row per recorded cell: a region of
  ``cells``, the block and column of the state series holding it, the state's unit) and
  ``stimulated_cells`` (the same for the stimulus series of a Recording).
* acquisition: ``state_instance_k`` (Recording) / ``state_robot_k`` (run with recorded
  cells): TimeSeries (n_ticks, n_recorded) of each cell's primary state after each tick.
  busbice accumulators are dimensionless integers (unit ``a.u.``); lif's v is in mV.
* stimulus: Recording: ``electrode_fire_instance_k`` (n_ticks, n_stimulated) uint8, 1 where
  the electrode fired that cell in that tick. Run: ``sensor_electrode_<outcome>_robot_k``
  (n_ticks,) uint8, 1 where the sensor map fired that outcome's neurons in robot k: the
  first rule's, and the later rules' and the default's together (the trajectory records
  the first rule's outcome and whether the brain ticked, not which other outcome fired).
* units: a Recording's spikes (where any recorded cell fired), one unit per (instance, recorded cell) with columns cell (a
  region of ``cells``) and instance; a spike's time is the end of the tick it fired in.
* processing/motor (Recording): ``motor_instance_k`` (n_ticks, 2): left, right readout.
* processing/behavior (run): ``position`` (Position, one SpatialSeries (n_ticks, 2) per
  robot), ``heading`` (CompassDirection, one (n_ticks,) per robot) and ``robot_k``
  (BehavioralTimeSeries: linear_velocity, angular_velocity, motor_left, motor_right,
  action, brain_ticked, each (n_ticks,)).

Time is the longest axis of every series (nwbinspector's CRITICAL check_data_orientation):
series are per instance or robot, and a series with more columns than the run has ticks
is split into column blocks ``<name>_block_j`` of at most n_ticks columns (a series that
fits keeps its plain name). :func:`read_recording_nwb` joins them back.
Times are seconds from the start of the run: sample t is the end of tick t, so series are
regular (``starting_time`` = one tick, ``rate`` = 1 / tick) unless the times are not.
"""

from __future__ import annotations

import json
import re
import uuid
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from worminator.errors import ConfigError

#: the unit of a model that declares none (NeuronModel.state_unit is None).
UNKNOWN_UNIT = ("a.u.", "the model's primary state variable (units not declared)")
#: arrays with at least this many elements are written gzip-compressed.
COMPRESS_MIN_ELEMENTS = 4096
#: the bundled and cect connectomes are C. elegans; other graphs have no species.
_WORM_SOURCES = ("celegans", "cect", "cook20", "varshney", "white1986", "witvliet")
#: protocol["kind"] of an open-loop recording (what read_recording_nwb reads).
OPEN_LOOP_KIND = "open-loop simulation"


# -- the two entry points --------------------------------------------------------------
def recording_to_nwb(recording, path: str | Path, network, *, schedule=None, settings: dict | None = None,
                     session_description: str | None = None, identifier: str | None = None,
                     session_start_time: datetime | None = None) -> Path:
    """Write an open-loop ``Recording`` (of ``network``) as an NWB file at ``path``.

    recording: batched (state (T, B, R)) or one instance's view (state (T, R)).
    network: the compiled Network that ran (cells, edges, perturbations, dt_s).
    schedule: the electrode Schedule the run used (tick, cell, instance (-1: all)); None: none.
    settings: the run's settings (JSON-able), stored with the recording's meta in ``protocol``.
    Returns ``path``. Raises ConfigError when pynwb is missing or ``path`` cannot be written.
    """
    nwb = require_pynwb()
    rec = _batched(recording)
    if rec.n_ticks == 0:
        raise ConfigError(f"{path}: the recording has no ticks; nothing to export to NWB")
    n_ticks = rec.n_ticks
    n_instances = _n_instances(rec)
    dt_s = float(rec.meta.get("dt_s", network.dt_s))
    perturbations = list(network.perturbations)
    source = str(network.connectome.source or network.connectome.name)
    protocol = {"kind": OPEN_LOOP_KIND, "settings": settings or {}, "meta": rec.meta,
                "n_instances": n_instances, "dt_s": dt_s, "versions": _versions(), **_tick_record(rec, dt_s)}
    f = _new_file(nwb, session_description or f"open-loop simulation of {n_instances} instance(s) of the "
                  f"{source} connectome for {n_ticks} ticks of {dt_s} s",
                  experiment_description="virtual electrodes stimulate and record cells of a connectome "
                  "simulated by worminator (no animal: an in-silico nervous system)",
                  protocol=protocol, perturbations=perturbations, network=network,
                  stimulus_notes="electrode_fire_instance_k[_block_j]: 1 where an electrode fired the cell in "
                  "that tick of instance k (processing/connectome/stimulated_cells gives each cell's series and "
                  "column)",
                  identifier=identifier, session_start_time=session_start_time)
    cells = _add_connectome(nwb, f, network)
    clock = _Clock(nwb, rec.time_s, dt_s)
    if rec.state is not None and rec.cells:
        _add_states(nwb, f, network, cells, clock, rec.cells, rec.state, "instance", "tick")
    if schedule is not None and schedule.tick.size:
        if int(schedule.instance.max()) >= n_instances:
            raise ConfigError(f"{path}: the schedule fires instance {int(schedule.instance.max())}; the recording "
                              f"has {n_instances} instance(s)")
        _add_electrode_stimulus(nwb, f, network, cells, schedule, clock, rec.tick, n_instances)
    if rec.fired is not None and rec.fired.any():  # an empty units table trips nwbinspector's checks
        _add_units(nwb, f, network, cells, rec, dt_s)
    if rec.motor_left is not None:
        motor = f.create_processing_module("motor", "the network's motor readout after each tick")
        sides = ("left", "right")
        for b in range(n_instances):
            _add_blocked(motor.add, clock, nwb.TimeSeries, f"motor_instance_{b}",
                         np.column_stack([rec.motor_left[:, b], rec.motor_right[:, b]]), "a.u.",
                         lambda lo, hi, b=b: f"motor readout of instance {b}, "
                         + ", ".join(f"column {c - lo} = {sides[c]}" for c in range(lo, hi))
                         + ": the summed state of each side's muscle cells, or the count that fired")
    return _write(nwb, f, Path(path))


def trajectories_to_nwb(traj, path: str | Path, network, *, sensor_map=None, session_description: str | None = None,
                        identifier: str | None = None, session_start_time: datetime | None = None) -> Path:
    """Write a closed-loop run (``Trajectories`` of robots driven by ``network``) as NWB.

    traj: arrays (n_ticks, n_robots); its ``config`` (the run's full configuration) goes in
    ``protocol``; recorded neural states (``traj.neural_state`` (T, B, R)) where present.
    network: the compiled Network the brains ran (cells, edges, perturbations).
    sensor_map: the run's SensorMap: names the electrodes of the first rule (touch) and of
    the other outcomes together (later rules or the default: the trajectory does not tell
    them apart); None: a generic ``touch`` electrode.
    Returns ``path``. Raises ConfigError when pynwb is missing or ``path`` cannot be written.
    """
    nwb = require_pynwb()
    if traj.n_ticks == 0:
        raise ConfigError(f"{path}: the run has no brain ticks; nothing to export to NWB")
    config = dict(traj.config)
    # a run's first sample is the end of its first brain period, so t_s[0] is one period
    dt_s = float(config.get("brain_dt_s") or traj.t_s[0])
    perturbations = list(network.perturbations)
    source = str(network.connectome.source or network.connectome.name)
    protocol = {"kind": "closed-loop run", "config": config, "versions": {**_versions(), **traj.versions}}
    outcomes = _sensor_outcomes(sensor_map)
    f = _new_file(nwb, session_description or f"closed loop: {traj.n_robots} robot(s) driven by the {source} "
                  f"connectome for {traj.n_ticks} brain periods of {dt_s} s",
                  experiment_description="simulated robots whose laser scans fire sensory cells of a simulated "
                  "connectome and whose motor cells drive them (worminator closed loop; no animal)",
                  protocol=protocol, perturbations=perturbations, network=network,
                  stimulus_notes=_sensor_notes(sensor_map, outcomes),
                  identifier=identifier, session_start_time=session_start_time)
    cells = _add_connectome(nwb, f, network)
    clock = _Clock(nwb, traj.t_s, dt_s)
    touch = np.asarray(traj.touch, bool)
    ticked = np.asarray(traj.ticked, bool)
    # the trajectory records the first rule's outcome (touch) and whether the brain ticked
    # (sensed and fired an outcome): that tells the first rule from the rest, no more
    fired_by = {"first": touch, "rest": ticked & ~touch, "ticked": ticked}
    for name, what, which in outcomes:
        for k in range(traj.n_robots):
            f.add_stimulus(clock.series(
                nwb.TimeSeries, f"sensor_electrode_{name}_robot_{k}", fired_by[which][:, k].astype(np.uint8),
                "n/a", f"1 where the sensor map fired {what} by electrode in robot {k}"))
    states = getattr(traj, "neural_state", None)
    if states is not None:
        _add_states(nwb, f, network, cells, clock, tuple(traj.neural_cells), states, "robot", "brain period")
    _add_behavior(nwb, f, traj, clock)
    return _write(nwb, f, Path(path))


def read_recording_nwb(path: str | Path):
    """The ``Recording`` a file of :func:`recording_to_nwb` holds, batched: state and fired
    (T, B, R), motor_left/right (T, B), with the cells, ticks, times and meta as written.

    State and motor come from their series (joined over column blocks); fired from the
    units table (all False where it has none). Raises ConfigError for a missing file or
    one that is not an open-loop recording (a closed-loop run's, say).
    """
    from worminator.engine.recording import Recording

    nwb = require_pynwb()
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        io = nwb.NWBHDF5IO(str(path), "r")
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a readable NWB file ({exc})") from None
    with io:
        f = io.read()
        try:
            protocol = json.loads(f.protocol or "{}")
        except json.JSONDecodeError:
            protocol = {}
        if protocol.get("kind") != OPEN_LOOP_KIND:
            raise ConfigError(f"{path}: not an open-loop recording written by worminator "
                              f"(protocol kind {protocol.get('kind')!r}); read it with pynwb")
        n_instances, dt_s = int(protocol["n_instances"]), float(protocol["dt_s"])
        connectome = f.processing["connectome"]
        cell_names = list(connectome["cells"]["cell"].data[:])
        cells, state, fired, motor = (), None, None, None
        if "recorded_cells" in connectome.data_interfaces:
            table = connectome["recorded_cells"]
            cell_idx = np.asarray(table["cell"].data[:], np.int64)
            cells = tuple(str(cell_names[i]) for i in cell_idx)
            state = _read_blocked(f.acquisition, "state_instance", n_instances, table, "state_block")
        if "motor" in f.processing:
            motor = _read_blocked(f.processing["motor"].data_interfaces, "motor_instance", n_instances)
        if state is None and motor is None:
            raise ConfigError(f"{path}: the recording holds neither state nor motor series")
        series = (_first_series(f.acquisition, "state_instance") if state is not None
                  else _first_series(f.processing["motor"].data_interfaces, "motor_instance"))
        n_ticks = series.data.shape[0]
        tick = np.asarray(protocol.get("ticks") or protocol["first_tick"] + np.arange(n_ticks), np.int64)
        if protocol.get("time_is_end_of_tick"):
            time_s = (tick + 1) * dt_s
        elif series.timestamps is not None:
            time_s = np.asarray(series.timestamps[:], np.float64)
        else:
            time_s = series.starting_time + np.arange(n_ticks) * dt_s
        if cells:
            fired = np.zeros((n_ticks, n_instances, len(cells)), bool)
            if f.units is not None:
                column_of = {int(c): j for j, c in enumerate(cell_idx)}
                spikes = f.units.to_dataframe(index=True)
                for b, c, times in zip(spikes["instance"], f.units["cell"].data[:], spikes["spike_times"],
                                       strict=True):
                    fired[np.searchsorted(time_s, np.asarray(times, np.float64)), int(b), column_of[int(c)]] = True
    return Recording(cells, tick, time_s, state, fired, None if motor is None else motor[..., 0],
                     None if motor is None else motor[..., 1], protocol.get("meta", {}))


def _read_blocked(container, base: str, n_owners: int, table=None, block_column: str = "") -> np.ndarray:
    """(T, n_owners, C) from the series ``base_k`` or their blocks ``base_k_block_j``; with
    ``table``, its ``block_column`` gives each column's block (files written before blocks
    have no such column: one series)."""
    out = []
    for k in range(n_owners):
        name = f"{base}_{k}"
        if name in container:
            out.append(np.asarray(container[name].data[:]))
            continue
        n_blocks = 0
        while f"{name}_block_{n_blocks}" in container:
            n_blocks += 1
        expected = int(np.max(table[block_column].data[:])) + 1 if table is not None else n_blocks
        if n_blocks == 0 or n_blocks != expected:
            raise ConfigError(f"{name}: {n_blocks} column blocks in the file, {expected} expected")
        out.append(np.concatenate([np.asarray(container[f"{name}_block_{j}"].data[:]) for j in range(n_blocks)],
                                  axis=1))
    return np.stack(out, axis=1)


def _first_series(container, base: str):
    """``base``_0, or its first block: the series whose timing every series shares."""
    return container[f"{base}_0"] if f"{base}_0" in container else container[f"{base}_0_block_0"]


# -- pieces ----------------------------------------------------------------------------
def require_pynwb():
    """The pynwb module, or a ConfigError naming the extra that installs it."""
    try:
        import pynwb
    except ImportError:
        raise ConfigError("NWB export needs pynwb, which is not installed: pip install 'worminator[nwb]'") from None
    return pynwb


class _Clock:
    """Timing of every series of one file: ``rate`` and ``starting_time`` where the times
    (T,) are regular to 1 ns, else explicit timestamps held by the first series (the
    others link to it, as NWB recommends)."""

    def __init__(self, nwb, time_s: np.ndarray, dt_s: float) -> None:
        self.time_s = np.asarray(time_s, np.float64)
        expected = self.time_s[0] + np.arange(self.time_s.size) * dt_s
        self.regular = bool(np.all(np.abs(self.time_s - expected) <= 1e-9))
        self.dt_s = dt_s
        self._first = None

    def series(self, cls, name: str, data, unit: str, description: str, **kw):
        data = _compressed(data)
        if self.regular:
            return cls(name=name, data=data, unit=unit, description=description,
                       starting_time=float(self.time_s[0]), rate=1.0 / self.dt_s, **kw)
        ts = cls(name=name, data=data, unit=unit, description=description,
                 timestamps=self.time_s if self._first is None else self._first, **kw)
        self._first = self._first or ts
        return ts


def _compressed(data):
    """Large arrays gzip-compressed in the file (recorded states compress several-fold, as
    the .npz recordings do); small ones as they are (chunking would cost more than it saves)."""
    data = np.asarray(data)
    if data.size < COMPRESS_MIN_ELEMENTS:
        return data
    from hdmf.backends.hdf5 import H5DataIO

    return H5DataIO(data, compression="gzip", compression_opts=4, shuffle=True)


def _batched(rec):
    """The recording with a batch axis: a one-instance view (state (T, R)) gains B = 1."""
    from worminator.engine.recording import Recording

    def add_axis(x, ndim):
        return x if x is None or x.ndim == ndim else x[:, None]

    return Recording(rec.cells, rec.tick, rec.time_s, add_axis(rec.state, 3), add_axis(rec.fired, 3),
                     add_axis(rec.motor_left, 2), add_axis(rec.motor_right, 2), dict(rec.meta))


def _n_instances(rec) -> int:
    for x in (rec.state, rec.fired, rec.motor_left):
        if x is not None:
            return int(x.shape[1])
    return 1


def _new_file(nwb, session_description, *, experiment_description, protocol, perturbations, network,
              stimulus_notes, identifier, session_start_time, subject=None):
    from pynwb.file import Subject

    connectome = network.connectome
    source = str(connectome.source or connectome.name)
    worm = _is_worm(connectome)
    fields = {
        "subject_id": f"{connectome.name or source}-in-silico",
        "description": f"no animal: the nervous system is the {source} connectome ({connectome.n_cells} cells, "
                       f"{connectome.n_edges} edges) simulated by worminator",
        # NWB asks for sex and age; a simulation has neither, so: the reconstructed animal's
        # sex where the dataset's name tells it (C. elegans: XX hermaphrodite, XO male), and
        # the open-ended age range "at least 0 days" (the dataset's description gives the stage).
        "species": "Caenorhabditis elegans" if worm else None,
        "sex": ("XO" if "male" in source.lower().replace("female", "") else "XX") if worm else "U",
        "age": "P0D/", "age__reference": "birth",
    }
    fields.update(subject or {})
    try:
        subject_obj = Subject(**fields)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"NWB subject {fields}: {exc}") from None
    return nwb.NWBFile(
        session_description=session_description,
        identifier=identifier or str(uuid.uuid4()),
        session_start_time=session_start_time or datetime.now(UTC).replace(microsecond=0),
        experiment_description=experiment_description,
        keywords=["worminator", "connectome", "simulation", "C. elegans" if worm else "neural network"],
        protocol=json.dumps(protocol, sort_keys=True, default=_json_default),
        surgery=json.dumps({"perturbations": perturbations}),
        stimulus_notes=stimulus_notes,
        subject=subject_obj,
    )


def _is_worm(connectome) -> bool:
    """Whether the connectome is a C. elegans dataset (bundled or cect), by its name."""
    names = (str(connectome.source), str(connectome.name))
    return any(n.lower().startswith(_WORM_SOURCES) for n in names)


def _add_connectome(nwb, f, network):
    """processing/connectome with the cells and synapses tables; returns the cells table."""
    from hdmf.common import DynamicTable, DynamicTableRegion, VectorData

    connectome = network.connectome
    model_of = np.empty(network.n_cells, dtype=object)
    for pop in network.populations:
        model_of[pop.cells] = pop.model.name
    info = [connectome.info.get(c) for c in network.cells]
    module = f.create_processing_module(
        "connectome", f"the simulated connectome {connectome.name or ''} from {connectome.source or 'memory'}: "
                      "its cells and the edges of the compiled network that ran (after perturbations)")

    def col(name, description, data):
        return VectorData(name=name, description=description, data=data)

    cells = DynamicTable(name="cells", description="one row per cell; id = the network's cell index (update order)",
                         id=np.arange(network.n_cells), columns=[
        col("cell", "cell name", list(network.cells)),
        col("kind", "sensory, interneuron, motor, muscle or other", [str(k) for k in network.kinds]),
        col("neurotransmitter", "as the data names it; empty when unknown", [i.neurotransmitter for i in info]),
        col("side", "L, R or empty (unpaired or unknown)", [i.side for i in info]),
        col("model", "neuron model the cell runs", [str(m) for m in model_of]),
        col("removed", "ablated by a perturbation (no edges, never fires)", np.asarray(network.removed, bool)),
    ])
    module.add(cells)
    synapses = DynamicTable(
        name="synapses", description="directed edges of the compiled network that ran, sorted by (pre, post)",
        id=np.arange(network.n_edges), columns=[
            DynamicTableRegion(name="pre", description="presynaptic cell", data=network.pre, table=cells),
            DynamicTableRegion(name="post", description="postsynaptic cell", data=network.post, table=cells),
            col("weight", "synaptic weight in the connectome's units (busbice adds it to the target's "
                          "accumulator)", np.asarray(network.weight, np.float64)),
            col("synapse_class", "chemical or electrical (gap junction, one edge per conducting direction)",
                [str(s) for s in network.synapse_class]),
        ])
    module.add(synapses)
    return cells


def _column_blocks(n_columns: int, n_ticks: int) -> list[tuple[int, int]]:
    """(lo, hi) column ranges covering 0..n_columns, each no wider than ``n_ticks`` and as
    even as possible: the fewest series whose time axis is the longest (nwbinspector's
    CRITICAL check_data_orientation)."""
    n_blocks = max(1, -(-n_columns // max(n_ticks, 1)))
    return [(j * n_columns // n_blocks, (j + 1) * n_columns // n_blocks) for j in range(n_blocks)]


def _block_name(base: str, block: int, n_blocks: int) -> str:
    """Name of column block ``block`` of the series ``base``: ``base`` itself when it is whole."""
    return base if n_blocks == 1 else f"{base}_block_{block}"


def _add_blocked(add, clock, cls, base: str, data, unit: str, describe, **kw) -> list[tuple[int, int]]:
    """Add ``data`` (T, C) as one series per column block (see _column_blocks) through
    ``add``; ``describe(lo, hi)`` gives the description of columns lo..hi-1; ``kw`` go to
    every series. Returns the blocks."""
    blocks = _column_blocks(data.shape[1], data.shape[0])
    for j, (lo, hi) in enumerate(blocks):
        add(clock.series(cls, _block_name(base, j, len(blocks)), data[:, lo:hi], unit, describe(lo, hi), **kw))
    return blocks


def _block_columns(n_columns: int, n_ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """(block, column) (n_columns,) int64 of each column of a (n_ticks, n_columns) array."""
    block, column = np.zeros(n_columns, np.int64), np.zeros(n_columns, np.int64)
    for j, (lo, hi) in enumerate(_column_blocks(n_columns, n_ticks)):
        block[lo:hi], column[lo:hi] = j, np.arange(hi - lo)
    return block, column


def _add_states(nwb, f, network, cells, clock, names: tuple[str, ...], state, owner: str, step: str) -> None:
    """processing/connectome/recorded_cells and acquisition/state_<owner>_k[_block_j].

    state: (T, B, R), R = len(names); one series per instance/robot and block of at most T
    cells, so time is always the longest axis; recorded_cells row j names the series
    (state_block) and column (state_column) of cell j.
    """
    from hdmf.common import DynamicTable, DynamicTableRegion, VectorData

    n_ticks = state.shape[0]
    idx = np.array([network.connectome.index[c] for c in names], np.int64)
    # each model declares its state's unit (NeuronModel.state_unit): a new model needs no entry here
    unit_of = {int(c): tuple(pop.model.state_unit or UNKNOWN_UNIT) for pop in network.populations for c in pop.cells}
    units = [unit_of[int(i)] for i in idx]
    block, column = _block_columns(idx.size, n_ticks)
    n_blocks = int(block[-1]) + 1
    where = (f"acquisition/state_{owner}_k" if n_blocks == 1 else
             f"acquisition/state_{owner}_k_block_<state_block> (one series per block of at most {n_ticks} cells, "
             "so that time is the longest axis)")
    table = DynamicTable(
        name="recorded_cells", description=f"one row per recorded cell; its state in {owner} k is column "
                                            f"state_column of {where}",
        id=np.arange(idx.size), columns=[
            DynamicTableRegion(name="cell", description="the recorded cell", data=idx, table=cells),
            VectorData(name="state_block", description=f"block of the state_{owner}_k series holding the cell "
                                                       "(0 when the state is one series)", data=block),
            VectorData(name="state_column", description="column of the cell in that series", data=column),
            VectorData(name="state_unit", description="unit of the cell's state",
                       data=[u for u, _ in units]),
            VectorData(name="state_description", description="what the cell's state is",
                       data=[w for _, w in units]),
        ])
    f.processing["connectome"].add(table)
    distinct = sorted(set(units))
    unit, what = distinct[0] if len(distinct) == 1 else (
        "a.u.", "each cell's primary state, in the unit of recorded_cells.state_unit (mixed models)")
    for b in range(state.shape[1]):
        _add_blocked(f.add_acquisition, clock, nwb.TimeSeries, f"state_{owner}_{b}", state[:, b, :], unit,
                     lambda lo, hi, b=b: f"{what}, after each {step}, of {owner} {b}; columns = "
                     f"connectome/recorded_cells rows {lo}..{hi - 1}: {', '.join(names[lo:hi])}")


def _add_electrode_stimulus(nwb, f, network, cells, schedule, clock, tick: np.ndarray, n_instances: int) -> None:
    """stimulus/electrode_fire_instance_k[_block_j] (T, <= T stimulated cells) uint8 from
    the schedule's events inside the run's ticks ``tick`` (T,) (absolute, consecutive)."""
    from hdmf.common import DynamicTable, DynamicTableRegion, VectorData

    n_ticks = tick.size
    rel = schedule.tick - tick[0]  # schedule ticks are absolute; the run may not start at 0
    inside = (rel >= 0) & (rel < n_ticks)
    if not inside.any():
        return
    t, cell, inst = rel[inside], schedule.cell[inside], schedule.instance[inside]
    stimulated = np.unique(cell)
    column = np.searchsorted(stimulated, cell)
    fire = np.zeros((n_instances, n_ticks, stimulated.size), np.uint8)
    shared = inst < 0  # an event without an instance fires in every instance
    fire[:, t[shared], column[shared]] = 1
    fire[inst[~shared], t[~shared], column[~shared]] = 1
    block, col = _block_columns(stimulated.size, n_ticks)
    f.processing["connectome"].add(DynamicTable(
        name="stimulated_cells", description="one row per stimulated cell; its electrode in instance k is column "
        "stimulus_column of stimulus/electrode_fire_instance_k (electrode_fire_instance_k_block_<stimulus_block> "
        "when the cells outnumber the ticks)",
        id=np.arange(stimulated.size),
        columns=[DynamicTableRegion(name="cell", description="the stimulated cell", data=stimulated, table=cells),
                 VectorData(name="stimulus_block", description="block of the electrode_fire_instance_k series "
                                                               "(0 when it is one series)", data=block),
                 VectorData(name="stimulus_column", description="column of the cell in that series", data=col)]))
    names = [network.cells[c] for c in stimulated]
    for b in range(n_instances):
        _add_blocked(f.add_stimulus, clock, nwb.TimeSeries, f"electrode_fire_instance_{b}", fire[b], "n/a",
                     lambda lo, hi, b=b: f"1 where an electrode fired the cell in that tick of instance {b}; "
                     f"sample t = the end of tick t; columns = connectome/stimulated_cells rows {lo}..{hi - 1}: "
                     f"{', '.join(names[lo:hi])}")


def _tick_record(rec, dt_s: float) -> dict:
    """What the protocol keeps of the run's ticks so that a reader restores them exactly:
    the first tick (ticks are consecutive), or every tick; and whether time_s is exactly
    (tick + 1) * dt_s (a series stores only starting_time and rate)."""
    tick = np.asarray(rec.tick, np.int64)
    out: dict = {"first_tick": int(tick[0])}
    if not np.array_equal(tick, tick[0] + np.arange(tick.size)):
        out["ticks"] = tick.tolist()
    out["time_is_end_of_tick"] = bool(np.array_equal(rec.time_s, (tick + 1) * dt_s))
    return out


def _add_units(nwb, f, network, cells, rec, dt_s: float) -> None:
    """units: one row per (instance, recorded cell), spike times = end of the tick fired in."""
    from hdmf.common import DynamicTableRegion, ElementIdentifiers, VectorData, VectorIndex
    from pynwb.misc import Units

    T, B, R = rec.fired.shape
    b, r, t = np.nonzero(rec.fired.transpose(1, 2, 0))  # sorted by instance, cell, then tick
    ends = np.cumsum(np.bincount(b * R + r, minlength=B * R))
    cell_idx = np.array([network.connectome.index[c] for c in rec.cells], np.int64)
    spike_times = VectorData(name="spike_times", description="end of each tick the cell fired in, seconds",
                             data=_compressed(np.asarray(rec.time_s, np.float64)[t]))
    f.units = Units(
        name="units", description="spikes of each recorded cell in each instance (fired in a tick)",
        resolution=dt_s, id=ElementIdentifiers(name="id", data=np.arange(B * R)),
        columns=[
            spike_times,
            VectorIndex(name="spike_times_index", data=ends, target=spike_times),
            DynamicTableRegion(name="cell", description="the cell", data=np.tile(cell_idx, B), table=cells),
            VectorData(name="instance", description="instance (batch row) of the simulation",
                       data=np.repeat(np.arange(B), R)),
        ])


def _add_behavior(nwb, f, traj, clock) -> None:
    from worminator.loop.trajectory import ACTIONS

    behavior = f.create_processing_module("behavior", "the simulated robots: pose, velocity and motor commands "
                                                      "at the end of each brain period")
    frame = ("the arena's frame: x, y in metres as in the arena file; heading 0 along +x, "
             "counter-clockwise positive")
    position = nwb.behavior.Position(name="position")
    heading = nwb.behavior.CompassDirection(name="heading")
    for k in range(traj.n_robots):
        # (T, 2); a one-period run's becomes robot_k_block_0 (x) and _block_1 (y): time the longest axis
        _add_blocked(position.add_spatial_series, clock, nwb.behavior.SpatialSeries, f"robot_{k}",
                     np.column_stack([traj.x_m[:, k], traj.y_m[:, k]]), "meters",
                     lambda lo, hi, k=k: f"position ({', '.join('xy'[lo:hi])}) of robot {k}",
                     reference_frame=frame)
        heading.add_spatial_series(clock.series(
            nwb.behavior.SpatialSeries, f"robot_{k}", traj.heading_rad[:, k], "radians", f"heading of robot {k}",
            reference_frame=frame))
    behavior.add(position)
    behavior.add(heading)
    actions = ", ".join(f"{k}: {a}" for k, a in enumerate(ACTIONS))
    for k in range(traj.n_robots):
        # one container per robot, each series (n_ticks,): time stays the longest axis
        # whatever the number of robots (nwbinspector's check_data_orientation)
        robot = nwb.behavior.BehavioralTimeSeries(name=f"robot_{k}")
        for name, data, unit, what in (
            ("linear_velocity", traj.v_mps[:, k], "m/s", "forward velocity commanded"),
            ("angular_velocity", traj.omega_radps[:, k], "rad/s",
             "angular velocity commanded (counter-clockwise positive)"),
            ("motor_left", traj.motor_left[:, k], "a.u.", "left motor readout of the brain"),
            ("motor_right", traj.motor_right[:, k], "a.u.", "right motor readout of the brain"),
            ("action", np.asarray(traj.action[:, k], np.int8), "n/a", f"motor program started, code: {actions}"),
            ("brain_ticked", np.asarray(traj.ticked[:, k], np.uint8), "n/a",
             "1 where the brain ticked (busbice brains skip ticks while a motor program runs)"),
        ):
            robot.add_timeseries(clock.series(nwb.TimeSeries, name, data, unit, f"{what}, robot {k}"))
        behavior.add(robot)


def _sensor_outcomes(sensor_map) -> list[tuple[str, str, str]]:
    """(series name, what fired, which mask) of each stimulus series the trajectory can
    give: which is ``first`` (the first rule fired: ``touch``), ``rest`` (the brain ticked
    and another outcome fired: one of the later rules or the default, which the trajectory
    does not tell apart) or ``ticked`` (a map without rules fires its default every tick)."""
    def fires(label: str, neurons) -> str:
        return f"{label} ({', '.join(neurons)})" if neurons else f"{label} (which fires no neuron)"

    if sensor_map is None:
        return [("touch", "the touch outcome's neurons", "first")]
    default = fires(f"the default {sensor_map.default_name!r}", sensor_map.default_neurons)
    if not sensor_map.rules:
        return [(_nwb_name(sensor_map.default_name), default, "ticked")] if sensor_map.default_neurons else []
    first, rest = sensor_map.rules[0], sensor_map.rules[1:]
    out = [(_nwb_name(first.name), fires(f"rule {first.name!r}", first.neurons), "first")]
    if rest or sensor_map.default_neurons:
        names = [r.name for r in rest] + [sensor_map.default_name]
        what = " or ".join([fires(f"rule {r.name!r}", r.neurons) for r in rest] + [default])
        out.append(("_or_".join(_nwb_name(n) for n in names), what, "rest"))
    return out


def _sensor_notes(sensor_map, outcomes) -> str:
    """stimulus_notes of a run: each sensor_electrode series, and the bindings not exported."""
    notes = [f"sensor_electrode_{name}_robot_k: 1 where the sensor map fired {what} in robot k"
             for name, what, _ in outcomes]
    binds = getattr(sensor_map, "binds", ())
    if binds:  # their firing depends on readings the trajectory does not keep
        notes.append("not exported: the sensor bindings " + ", ".join(
            f"{b.name!r} ({', '.join(b.neurons)})" for b in binds) + " also fire neurons, at ticks the "
            "trajectory does not record")
    return "; ".join(notes) or "no sensor electrode fires neurons"


def _nwb_name(text: str) -> str:
    """``text`` usable in an NWB object name (no '/' or ':'; outcome names are free text)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def _write(nwb, f, path: Path) -> Path:
    """Write atomically (a failed write never leaves a half-written file at ``path``)."""
    tmp = path.with_name(path.name + ".tmp.nwb")  # pynwb warns on a name not ending in .nwb
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with nwb.NWBHDF5IO(str(tmp), "w") as io:
            io.write(f)
        tmp.replace(path)
    except OSError as exc:
        if tmp.parent.is_dir():
            tmp.unlink(missing_ok=True)
        raise ConfigError(f"{path}: cannot write the NWB file ({exc.strerror or exc})") from None
    return path


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for pkg in ("worminator", "numpy", "pynwb", "hdmf"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _json_default(x: Any):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)
