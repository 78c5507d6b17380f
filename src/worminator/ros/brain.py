"""The brain node's logic without a middleware: scan in, velocity command out.

Per scan (:meth:`BrainCore.on_scan`):

1. advance the running motor program to ``now``; if it is still running (Busbice's timed
   programs keep the brain from ticking), the scan only feeds the watchdog;
2. otherwise the sensor map picks the outcome of the scan (:class:`ScanInterpreter`:
   REP 117 readings, sector from the scan's own angles and frame), the outcome's neurons are
   fired by electrode and the network ticks once;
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

from worminator.errors import ConfigError
from worminator.ros.scan import LaserMount, ScanInterpreter

#: rows of the activity array (``/worminator/activity``), in order.
ACTIVITY_ROWS = ("state", "fired", "stimulated")


@dataclass(frozen=True)
class TickOutcome:
    """What one brain tick did. ``outcome``: sensor-map outcome index; ``outcome_name``;
    ``motor_left``/``motor_right``: muscle sums; ``v_mps``/``omega_radps``: the command
    now; ``fired`` (crossed threshold) / ``stimulated`` (fired by electrode): (n_cells,) bool."""

    tick: int
    outcome: int
    outcome_name: str
    motor_left: float
    motor_right: float
    v_mps: float
    omega_radps: float
    fired: np.ndarray
    stimulated: np.ndarray


class BrainCore:
    """One robot's brain: connectome network, sensor map, motor map (see module docstring)."""

    def __init__(self, params: dict[str, Any], log=None) -> None:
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
            raise ConfigError(f"connectome {params['connectome']!r} has none of the motor readout cells; "
                              "the brain cannot drive the robot")
        self.network = network
        self.sim = Simulation(network, 1, seed=params["seed"])
        self.sensor_map = load_sensor_map(params["sensor_map"])
        self.robot = load_robot(params["robot"])
        self.motor_map = load_motor_map(params["motor_map"])
        self.executor = self.motor_map.executor(self.robot, 1)
        self.interpreter = ScanInterpreter(
            self.sensor_map, LaserMount(math.radians(params["laser_yaw_deg"]), params["laser_upside_down"]))
        self.outcome_names = self.sensor_map.outcome_names
        self.default_outcome = self.sensor_map.n_rules
        n = network.n_cells
        self._fire = np.zeros((len(self.outcome_names), 1, n), bool)
        for k, names in enumerate(self.sensor_map.outcome_neurons):
            present = [network.index[c] for c in names if c in network.index]
            missing = [c for c in names if c not in network.index]
            if names and not present:
                raise ConfigError(f"sensor map {self.sensor_map.name!r} outcome {self.outcome_names[k]!r}: "
                                  f"none of its neurons ({', '.join(names)}) is in the connectome")
            if missing:
                self._log("warn", f"outcome {self.outcome_names[k]!r}: cells not in the connectome, "
                                  f"left out: {', '.join(missing)}")
            self._fire[k, 0, present] = True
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
            self.sim.step(self._fire[k])
        self.interpreter.outcome(ranges, 0.0, 2 * math.pi / n, 0.1, 2.0, "")
        self.executor.start(np.array([1.0]), np.array([2.0]), food_tick=np.array([True]))
        self.executor.step(0.01)
        self.sim.reset()
        self.executor.reset()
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
        return bool(self.executor.busy[0])

    def command(self) -> tuple[float, float]:
        """(v_mps, omega_radps) the motor program commands now."""
        v, w = self.executor.command  # a property
        return float(v[0]), float(w[0])

    def halt(self) -> None:
        """Drop the running program; the motors stand still until the next tick."""
        self.executor.reset()

    # -- scans ----------------------------------------------------------------------------
    def on_scan(self, ranges, angle_min_rad: float, angle_increment_rad: float, range_min_m: float,
                range_max_m: float, frame_id: str, now_s: float) -> TickOutcome | None:
        """Handle one scan at ``now_s``; a TickOutcome when the brain ticked, else None."""
        self.scans += 1
        self.advance(now_s)
        if self.busy:
            self.skipped_busy += 1
            return None
        k = self.interpreter.outcome(ranges, angle_min_rad, angle_increment_rad, range_min_m, range_max_m,
                                     frame_id)
        fire = self._fire[k]
        res = self.sim.step(fire)
        left = float(res.motor_left[0])
        right = float(res.motor_right[0])
        self.executor.start(res.motor_left, res.motor_right, food_tick=np.array([k == self.default_outcome]))
        self.tick += 1
        v, w = self.command()
        return TickOutcome(self.tick, k, self.outcome_names[k], left, right, v, w,
                           res.fired[0] if res.fired is not None else np.zeros(self.network.n_cells, bool),
                           fire[0])

    def activity(self, out: TickOutcome) -> np.ndarray:
        """(3, n_cells) float32 rows ACTIVITY_ROWS for the tick just done."""
        a = np.empty((3, self.network.n_cells), np.float32)
        a[0] = self.sim.state[0]
        a[1] = out.fired
        a[2] = out.stimulated
        return a


__all__ = ["ACTIVITY_ROWS", "BrainCore", "TickOutcome"]
