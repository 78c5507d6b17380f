"""The brain node's logic without a middleware: scan in, velocity command out.

Per scan (:meth:`BrainCore.on_scan`):

1. advance the running motor program to ``now``; if it is still running (Busbice's timed
   programs keep the brain from ticking), the scan only feeds the watchdog;
2. otherwise the sensor map picks the outcome of the scan (:class:`ScanInterpreter`:
   REP 117 readings, sector from the scan's own angles and frame), the outcome's neurons are
   fired by electrode and the network runs one scan period (``scan_period_s``), as the
   embedded closed loop runs one body period: one busbice tick, or
   ``network.steps_per_period(scan_period_s)`` steps of a continuous-time model (lif: 200
   steps of 1 ms per 0.2 s scan), the electrodes firing at the first step and the motor
   readout summed over all of them (docs/body.md "Brain time in the closed loop");
3. the motor map turns the left/right muscle sums into a motor program and the node
   publishes its first command at once (this is the latency measured).

A control timer calls :meth:`BrainCore.advance` and :meth:`BrainCore.command` to follow the
program's segments in time. Times are seconds on any monotonic clock the caller chooses
(the ROS nodes use the ROS clock, so Gazebo's simulated time works).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from worminator.body.motor_map import (
    KIND_LAW,
    MAX_SEGMENTS,
    P_IDLE_V,
    P_IDLE_W,
    P_IDX,
    P_NSEG,
    SEG0,
)
from worminator.connectome.readouts import describe_readout, no_readout_message
from worminator.errors import ConfigError
from worminator.ros.scan import LaserMount, ScanInterpreter
from worminator.ros.tick import busbice_tick_one

#: rows of the activity array (``/worminator/activity``), in order.
ACTIVITY_ROWS = ("state", "fired", "stimulated")


@dataclass(frozen=True)
class TickOutcome:
    """What one brain tick did. ``outcome``: sensor-map outcome index; ``outcome_name``;
    ``motor_left``/``motor_right``: muscle sums; ``v_mps``/``omega_radps``: the command
    now; ``fired`` (crossed threshold) / ``stimulated`` (fired by electrode): (n_cells,) bool;
    ``fire_set``: the electrode set (``outcome + n_outcomes * binding word``)."""

    tick: int
    outcome: int
    outcome_name: str
    motor_left: float
    motor_right: float
    v_mps: float
    omega_radps: float
    fired: np.ndarray
    stimulated: np.ndarray
    fire_set: int = -1


class BrainCore:
    """One robot's brain: connectome network, sensor map, motor map (see module docstring)."""

    def __init__(self, params: dict[str, Any], log=None, compiled: bool = True) -> None:
        """``compiled``: tick with :func:`~worminator.ros.tick.busbice_tick_one` where the
        simulation's model offers the ``"fused"`` period loop (``Simulation.period_loop``;
        False: always ``Simulation.step``, the reference)."""
        from worminator.body.motor_map import load_motor_map
        from worminator.body.robots import load_robot
        from worminator.body.sensor_map import load_sensor_map
        from worminator.connectome import load
        from worminator.engine import Simulation, compile_network

        self.params = params
        self._log = log or (lambda level, msg: None)
        connectome = load(params["connectome"])
        network = compile_network(connectome, params["model"], order=params["order"], readout=params["readout"])
        if params["ablate"]:
            network = network.remove_cells(params["ablate"])
        if network.readout is None:
            raise ConfigError(f"parameter 'readout' = {params['readout']!r}: "
                              + no_readout_message(params["connectome"], network.cells))
        # said at start-up as `worminator run` prints it: auto's choice depends on the data
        self._log("info", describe_readout(network.readout, network.cells))
        self.network = network
        self.steps_per_scan = _steps_per_scan(network, params["scan_period_s"])
        self.sim = Simulation(network, 1, seed=params["seed"])
        self.sensor_map = load_sensor_map(params["sensor_map"])
        # senses beyond the laser (the map's [[bind]] tables): the node subscribes each
        # sensor's declared topic and feeds on_reading; sense() runs once per scan
        from worminator.ros.senses import SenseBindings

        self.senses = SenseBindings(self.sensor_map, params["scan_period_s"]) if self.sensor_map.sensors else None
        # inject / clamp bindings: applied to the brain around each tick, as the embedded loop does
        from worminator.loop.analogue import AnalogueInputs

        self._analogue = AnalogueInputs(
            self.sensor_map, [self.senses.columns.index(b.column) for b in self.sensor_map.analogue]
            if self.senses is not None else [], network, 1)
        self._ticked = np.ones(1, bool)
        self.robot = load_robot(params["robot"])
        self.motor_map = load_motor_map(params["motor_map"])
        self.executor = self.motor_map.executor(self.robot, 1)
        self.interpreter = ScanInterpreter(
            self.sensor_map, LaserMount(math.radians(params["laser_yaw_deg"]), params["laser_upside_down"]))
        self.outcome_names = self.sensor_map.outcome_names
        self.default_outcome = self.sensor_map.n_rules
        n = network.n_cells
        # electrode sets: outcome k with binding word b is set k + n_outcomes * b (the
        # embedded loop's fire_choice; without bindings, the outcomes themselves)
        self.n_outcomes = len(self.outcome_names)
        self._fire = np.zeros((self.sensor_map.n_fire_sets, 1, n), bool)
        for k, names in enumerate(self.sensor_map.outcome_neurons):
            present = [network.index[c] for c in names if c in network.index]
            missing = [c for c in names if c not in network.index]
            if names and not present:
                raise ConfigError(f"sensor map {self.sensor_map.name!r} outcome {self.outcome_names[k]!r}: "
                                  f"none of its neurons ({', '.join(names)}) is in the connectome")
            if missing:
                self._log("warn", f"outcome {self.outcome_names[k]!r}: cells not in the connectome, "
                                  f"left out: {', '.join(missing)}")
        for b in self.sensor_map.all_binds:
            if not any(c in network.index for c in b.neurons):
                raise ConfigError(f"sensor map {self.sensor_map.name!r} binding {b.name!r}: none of its neurons "
                                  f"({', '.join(b.neurons)}) is in the connectome")
        for k in range(self._fire.shape[0]):
            self._fire[k, 0, [network.index[c] for c in self.sensor_map.fire_set_neurons(k)
                              if c in network.index]] = True
        # each outcome's electrode set in CSR form, and the scratch of the compiled tick
        sets = [np.flatnonzero(self._fire[k, 0]) for k in range(self._fire.shape[0])]
        self._fire_ptr = np.zeros(len(sets) + 1, np.int64)
        np.cumsum([c.size for c in sets], out=self._fire_ptr[1:])
        self._fire_cells = np.concatenate(sets).astype(np.int64)
        self._tick_scratch = (np.zeros(2, np.int64), np.zeros(max(int(self._fire_ptr[-1]), 1), np.int64),
                              np.ones((1, 1), bool), np.zeros((1, 1, 2), np.int64), np.zeros((1, 3), np.int64),
                              np.zeros((1, 1, n), bool))
        self.compiled = compiled
        self.tick = 0
        self.scans = 0
        self.skipped_busy = 0
        self._last_t: float | None = None

    def warm_up(self) -> None:
        """Run every code path of a tick once (numba compiles or loads its cache), then put
        the brain back to its initial state, so the first real scan is not slowed down."""
        n = 8
        ranges = np.full(n, 1.0, np.float32)
        for k in range(len(self.outcome_names)):
            self._tick(k)
        self.interpreter.outcome(ranges, 0.0, 2 * math.pi / n, 0.1, 2.0, "")
        self.executor.start(np.array([1.0]), np.array([2.0]), food_tick=np.array([True]))
        self.executor.step(0.01)
        self.sim.reset()
        self._analogue.reset()
        if self._fused():
            self.sim.fused_plan()  # the plan follows the state array, which reset replaced
        self.executor.reset()
        if self.senses is not None:
            self.senses.reset()
        self.interpreter = ScanInterpreter(self.sensor_map, self.interpreter.mount, self.interpreter.frame_mounts)

    @property
    def cells(self) -> tuple[str, ...]:
        return self.network.cells

    def layout(self) -> dict:
        """What ``/worminator/cells`` publishes once: names and the activity layout."""
        return {
            "cells": list(self.cells),
            "rows": list(ACTIVITY_ROWS),
            "outcomes": list(self.outcome_names),
            "outcome_neurons": {name: list(ns) for name, ns in zip(self.outcome_names,
                                                                   self.sensor_map.outcome_neurons, strict=True)},
            "connectome": self.params["connectome"],
            "model": self.params["model"],
            "motor_map": self.motor_map.name,
            "robot": self.robot.name,
            "perturbations": list(self.network.perturbations),
            "readout": self.network.readout.name,
            "steps_per_scan": self.steps_per_scan,
            "scan_period_s": self.params["scan_period_s"],
            "sensors": [] if self.senses is None else [
                {"name": sn.name, "topic": sn.ros.topic, "message": sn.ros.message, "columns": list(sn.columns)}
                for sn in self.senses.sensors],
            "bindings": [b.to_dict() for b in self.sensor_map.all_binds],
            "observed_columns": [] if self.senses is None else list(self.senses.columns),
        }

    # -- time -----------------------------------------------------------------------------
    def advance(self, now_s: float) -> None:
        """Run the motor program up to ``now_s``."""
        if self._last_t is None:
            self._last_t = now_s
            return
        dt = now_s - self._last_t
        if dt > 0:
            self.executor.step(dt)
            self._last_t = now_s
        elif dt < 0:  # clock jumped back (simulated time reset): restart the timeline
            self._last_t = now_s

    @property
    def busy(self) -> bool:
        row = self.executor.prog[0]
        return bool(row[P_IDX] < row[P_NSEG])

    def command(self) -> tuple[float, float]:
        """(v_mps, omega_radps) the motor program commands now (``MotorExecutor.command``
        read for the one robot without its batch arrays: it runs on every scan)."""
        row = self.executor.prog[0]
        idx = int(row[P_IDX])
        if idx < row[P_NSEG]:
            c = SEG0 + 4 * min(idx, MAX_SEGMENTS - 1)
            return float(row[c + 1]), float(row[c + 2])
        return float(row[P_IDLE_V]), float(row[P_IDLE_W])

    def halt(self) -> None:
        """Drop the running program; the motors stand still until the next tick."""
        self.executor.reset()

    # -- scans ----------------------------------------------------------------------------
    def on_scan(self, ranges, angle_min_rad: float, angle_increment_rad: float, range_min_m: float,
                range_max_m: float, frame_id: str, now_s: float) -> TickOutcome | None:
        """Handle one scan at ``now_s``; a TickOutcome when the brain ticked, else None."""
        self.scans += 1
        self.advance(now_s)
        # the senses run every period, busy or not, so a derivative spans one period (as the
        # embedded loop's composed kernel reads every robot, masked or not)
        word = self.senses.sense() if self.senses is not None else 0
        if self.busy:
            self.skipped_busy += 1
            return None
        k = self.interpreter.outcome(ranges, angle_min_rad, angle_increment_rad, range_min_m, range_max_m,
                                     frame_id)
        fire_set = k + self.n_outcomes * word
        left, right, fired = self._tick(fire_set)
        self.tick += 1
        v, w = self.command()
        return TickOutcome(self.tick, k, self.outcome_names[k], left, right, v, w, fired, self._fire[fire_set, 0],
                           fire_set)

    def on_reading(self, sensor_index: int, values) -> None:
        """The latest reading of sensor ``sensor_index`` (``self.senses.sensors`` order),
        ``(n_values,)``; used at the next scan."""
        self.senses.on_reading(sensor_index, values)

    def _tick(self, k: int) -> tuple[float, float, np.ndarray]:
        """Fire electrode set ``k``'s neurons (outcome ``k % n_outcomes`` with its binding
        word), run the network for one scan period (``steps_per_scan`` engine steps), start
        the motor program; (motor_left, motor_right, fired (n_cells,) bool: fired at any
        step of the period)."""
        food = k % self.n_outcomes == self.default_outcome
        if self._analogue:
            self._analogue.before(self.sim, self.senses.observed[None], self._ticked, self.steps_per_scan)
            try:
                return self._tick_brain(k, food)
            finally:
                self._analogue.after(self.sim)
        return self._tick_brain(k, food)

    def _tick_brain(self, k: int, food: bool) -> tuple[float, float, np.ndarray]:
        # the compiled tick is the "fused" period loop's single tick, where the model offers
        # it (Simulation.period_loop asks the model, as the embedded loop does); a longer
        # period, a clamp binding's electrodes or a model without it take the engine's step;
        # a registered motor law's start is composed (body.motor_compose): the executor's own
        plan = self.sim.fused_plan() if self._fused() and self.executor.kind != KIND_LAW else None
        if plan is None:
            fire = self._fire[k]
            res = self.sim.step(fire, n_ticks=self.steps_per_scan)
            self.executor.start(res.motor_left, res.motor_right, food_tick=np.array([food]))
            fired = res.fired[0] if res.fired is not None else np.zeros(self.network.n_cells, bool)
            return float(res.motor_left[0]), float(res.motor_right[0]), fired
        accT, threshold, can_fire, _, _, _, _, out_ptr, out_post, _, synchronous, lc, rc, reset, headroom, w = plan
        inst_ptr, inst_cell, active, motor, overflow, fired = self._tick_scratch
        ex = self.executor
        if not busbice_tick_one(k, k if food else -1, self._fire_ptr, self._fire_cells, accT.T, threshold, can_fire,
                                out_ptr, out_post, w, synchronous, lc, rc, reset, headroom, inst_ptr, inst_cell, active,
                                motor, overflow, fired, ex.kind, ex.params, ex.prog):
            overflow[:, 2] = 0  # the instance, as Simulation.step reports it
            self.sim.raise_overflow(overflow)
        self.sim.tick += 1
        return float(motor[0, 0, 0]), float(motor[0, 0, 1]), fired[0, 0].copy()

    def _fused(self) -> bool:
        """Whether a scan's tick runs compiled (busbice_tick_one): the simulation's model
        offers the ``"fused"`` period loop for one tick per scan."""
        return self.compiled and self.sim.period_loop(self.steps_per_scan) == "fused"

    def activity(self, out: TickOutcome) -> np.ndarray:
        """(3, n_cells) float32 rows ACTIVITY_ROWS for the tick just done."""
        a = np.empty((3, self.network.n_cells), np.float32)
        a[0] = self.sim.state[0]
        a[1] = out.fired
        a[2] = out.stimulated
        return a


def _steps_per_scan(network, scan_period_s: float) -> int:
    """Engine steps per scan of ``network``; ConfigError naming the parameter when the
    period is not a whole number of the network's steps."""
    try:
        return network.steps_per_period(scan_period_s)
    except ConfigError as exc:
        raise ConfigError(f"parameter 'scan_period_s' = {scan_period_s:g} s must be a whole multiple of the "
                          f"network's dt_s = {network.dt_s:g} s: {exc}") from None


__all__ = ["ACTIVITY_ROWS", "BrainCore", "TickOutcome"]
