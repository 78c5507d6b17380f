"""The embodied world: a batch of robots in one arena, sensing and moving in fused kernels.

A :class:`World` holds ``n_robots`` independent robots of one profile in one arena (robots
do not see or collide with each other: each is its own experiment, as in the paper's ten
separate Gazebo runs). Per closed-loop tick the runner calls two methods, each a single
numba kernel over the whole batch:

    outcome = world.sense(mask=~world.busy)     # (n,) sensor-map outcome per robot
    ticked = ~world.busy                        # brains that tick this tick
    ... the brain ticks those robots, firing world.sensor_map.outcome_neurons[outcome] ...
    world.act(left, right, ticked, dt_s)        # motor programs + exact physics

``sense`` casts only the beams the sensor map reads (the frontal 61 of the LDS-01's 360)
and skips robots farther from every wall than a reading could fire at (``cull_m``).
``act`` starts the motor program of every robot whose brain ticked, then drives each robot
through its program's constant-command pieces with :func:`worminator.body.kinematics.drive`
(exact arcs, acceleration ramps, exact wall contact).

Randomness: range noise (the scanner's) and actuation noise (the robot profile's) come from
one stream per robot seeded from ``(seed, robot index)`` (:mod:`worminator.body.streams`),
so a robot's rollout does not depend on the batch it runs in.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from worminator.body.arena import Arena, distance_to_walls, load_arena, ray_distance
from worminator.body.inputs import act_inputs, bool_mask, pose_component
from worminator.body.kinematics import (
    MIN_PLACEMENT_GAP_M,
    RAMP_TOLERANCE_M,
    WALL_FRICTION,
    check_ramp_tolerance,
    drive,
    drive_pair,
    drive_shadow,
    limits_array,
    same_float,
    slide_friction,
    store_pose,
    unowned,
)
from worminator.body.motor_map import (
    KIND_LAW,
    MOTOR_MAP_TYPES,
    P_IDX,
    P_NSEG,
    BusbiceMotorMap,
    MotorExecutor,
    MotorMap,
    load_motor_map,
    next_piece,
    start_noisy_program,
)
from worminator.body.records import ActState, SenseState
from worminator.body.robots import RobotProfile, load_robot
from worminator.body.scanner import ScannerSpec, load_scanner, rep117_reading
from worminator.body.sensor_map import SensorMap, load_sensor_map
from worminator.body.streams import make_streams, normal
from worminator.errors import ConfigError


class World:
    """``n_robots`` robots in an arena with a scanner, a sensor map and a motor map.

    Each component is an object or the name/path of its TOML file. Defaults are the paper's
    setup: ``arena="paper"`` (ring of 9.5 m), ``robot="turtlebot3_burger"``,
    ``scanner="lds01"``, ``sensor_map="paper"``, ``motor_map="busbice"``. ``seed`` seeds
    every robot's random stream; x_m, y_m, heading_rad: start poses (default: the arena's
    start). ``ramp_tolerance_m``: position error allowed per sub-step of a velocity ramp
    (1e-5 m; larger is faster, see :mod:`worminator.body.kinematics`). ``contact``: the
    contact model, ``stop`` (default) or ``slide`` (scrape along the wall with Coulomb
    friction ``wall_friction``; :data:`worminator.body.kinematics.CONTACTS`). ``streams``:
    (n_robots, 4) uint64, each robot's random stream to start from instead of ``seed``'s
    (spawning a seed's streams costs ~80 us a robot; learning gives each robot its start's).

    State (read them, do not rebind them): ``x_m``, ``y_m``, ``heading_rad`` in [-pi, pi),
    ``v_mps``, ``omega_radps`` (actual body velocity), ``contact`` (a wall stopped the robot
    during the last ``act``), ``outcome`` (last sensed outcome; -1 where not sensed):
    all (n_robots,). ``time_s``: simulated seconds so far. ``motor``: the MotorExecutor.
    Wheel odometry (what Gazebo's diff-drive plugin publishes on /odom: the commanded wheel
    speeds, after the profile's limits and ramps, integrated without the walls, so it keeps
    counting while a wall blocks the robot), in the world frame, restarted at the pose by
    :meth:`reset` and :meth:`set_pose`: ``x_odom_m``, ``y_odom_m``, ``heading_odom_rad``,
    ``v_odom_mps``, ``omega_odom_radps``, all (n_robots,).
    """

    def __init__(
        self,
        n_robots: int = 1,
        *,
        arena: Arena | str | Path = "paper",
        robot: RobotProfile | str | Path = "turtlebot3_burger",
        scanner: ScannerSpec | str | Path = "lds01",
        sensor_map: SensorMap | str | Path = "paper",
        motor_map: MotorMap | str | Path = "busbice",
        seed=0,
        x_m=None,
        y_m=None,
        heading_rad=None,
        ramp_tolerance_m: float = RAMP_TOLERANCE_M,
        contact: str = "stop",
        wall_friction: float = WALL_FRICTION,
        streams=None,
    ) -> None:
        if isinstance(n_robots, bool) or not isinstance(n_robots, int | np.integer) or n_robots < 1:
            raise ConfigError(f"n_robots must be a positive integer, got {n_robots!r}")
        self.n_robots = int(n_robots)
        self.arena = arena if isinstance(arena, Arena) else load_arena(arena)
        self.robot = robot if isinstance(robot, RobotProfile) else load_robot(robot)
        self.scanner = scanner if isinstance(scanner, ScannerSpec) else load_scanner(scanner)
        self.sensor_map = sensor_map if isinstance(sensor_map, SensorMap) else load_sensor_map(sensor_map)
        self.motor_map = motor_map if isinstance(motor_map, MOTOR_MAP_TYPES) else load_motor_map(motor_map)
        self.motor = MotorExecutor(self.motor_map, self.robot, self.n_robots)
        #: the acting kernel (called as ``act_entry(left, right, ticked, pause, from_outcome,
        #: dt_s, *act_state())``): :func:`act_kernel`, or the one composed around the motor
        #: map's registered law (:mod:`worminator.body.motor_compose`; same arguments)
        self.act_entry = act_kernel
        if self.motor.kind == KIND_LAW:
            from worminator.body.motor_compose import compose_law

            self.act_entry = compose_law(self.motor_map.law).act_kernel
        if isinstance(self.motor_map, BusbiceMotorMap):
            try:
                self.pause_outcome = self.sensor_map.outcome_index(self.motor_map.pause_after)
            except ConfigError as exc:
                raise ConfigError(f"motor map {self.motor_map.name!r} pause_after: {exc}") from None
        else:
            self.pause_outcome = -2  # never matches an outcome
        self._compiled = self.sensor_map.compile(self.scanner)
        self._bind_sensors()
        self._limits = limits_array(self.robot)
        self.ramp_tolerance_m = check_ramp_tolerance(ramp_tolerance_m)
        self._slide_mu = slide_friction(contact, wall_friction)
        self.contact_model = contact
        self.seed = seed
        n = self.n_robots
        self.x_m = np.zeros(n)
        self.y_m = np.zeros(n)
        self.heading_rad = np.zeros(n)
        # kept with the pose by the kernels: cos/sin of the heading (carried by exact
        # rotations) and a lower bound on the gap to the walls (saves a distance query per tick)
        self._cos_h = np.ones(n)
        self._sin_h = np.zeros(n)
        self._gap_lb = np.zeros(n)
        self.v_mps = np.zeros(n)
        self.omega_radps = np.zeros(n)
        self.contact = np.zeros(n, np.bool_)
        self.x_odom_m = np.zeros(n)
        self.y_odom_m = np.zeros(n)
        self.heading_odom_rad = np.zeros(n)
        self._cos_odom = np.ones(n)
        self._sin_odom = np.zeros(n)
        self.v_odom_mps = np.zeros(n)
        self.omega_odom_radps = np.zeros(n)
        self.outcome = np.full(n, -1, np.int64)
        self._allocate_sensors()
        self._beam_buf = np.empty(self._compiled.beams.shape[0])
        self._all = np.ones(n, np.bool_)
        self._none = np.zeros(n, np.bool_)
        self._zeros = np.zeros(n)
        self._period_s = self.scanner.period_s
        # busy is kept by the act kernel; callers get a read-only view of it
        self._busy = np.zeros(n, np.bool_)
        self._busy_view = self._busy.view()
        self._busy_view.flags.writeable = False
        self.reset(x_m, y_m, heading_rad, streams=streams)

    # -- state ----------------------------------------------------------------------------
    def reset(self, x_m=None, y_m=None, heading_rad=None, seed=None, streams=None) -> None:
        """Place the robots (default: the arena's start pose), stop them, clear programs and
        restart the random streams (from ``streams`` (n_robots, 4) uint64 when given, else
        from ``seed``, or the seed given at construction)."""
        x0, y0 = self.arena.start_m
        self.set_pose(x0 if x_m is None else x_m, y0 if y_m is None else y_m,
                      self.arena.start_heading_rad if heading_rad is None else heading_rad)
        n = self.n_robots
        self.v_mps[:] = 0.0
        self.omega_radps[:] = 0.0
        self.v_odom_mps[:] = 0.0
        self.omega_odom_radps[:] = 0.0
        self.contact[:] = False
        self.outcome[:] = -1
        self._reset_sensors()
        self.motor.reset()
        self._busy[:] = False
        if seed is not None:
            self.seed = seed
        if streams is None:
            self.streams = make_streams(self.seed, n)
        else:
            rows = np.asarray(streams)
            if rows.shape != (n, 4) or rows.dtype != np.uint64:
                raise ConfigError(f"streams must be ({n}, 4) uint64, got {rows.shape} {rows.dtype}")
            self.streams = np.array(rows, np.uint64, order="C")
        self.time_s = 0.0

    def set_pose(self, x_m, y_m, heading_rad, mask=None) -> None:
        """Move robots (all, or those in ``mask``) to new poses; velocities and programs are
        kept. Use this (or :meth:`reset`), not assignment to ``x_m`` etc.: the kernels keep
        derived state with the pose. ConfigError if a robot would overlap a wall."""
        n = self.n_robots
        m = np.ones(n, np.bool_) if mask is None else bool_mask(mask, n)
        x = np.where(m, pose_component(x_m, n, "x_m"), self.x_m)
        y = np.where(m, pose_component(y_m, n, "y_m"), self.y_m)
        h = np.where(m, pose_component(heading_rad, n, "heading_rad"), self.heading_rad)
        self.arena.check_placement(x, y, self.robot.radius_m, MIN_PLACEMENT_GAP_M)
        self.x_m[:] = x
        self.y_m[:] = y
        self.heading_rad[:] = (h + math.pi) % (2 * math.pi) - math.pi
        self._cos_h[:] = np.cos(self.heading_rad)
        self._sin_h[:] = np.sin(self.heading_rad)
        self._gap_lb[:] = self.arena.clearance(self.x_m, self.y_m, self.robot.radius_m)
        # odometry restarts at the new pose (its velocity, like the body's, is kept)
        self.x_odom_m[m] = self.x_m[m]
        self.y_odom_m[m] = self.y_m[m]
        self.heading_odom_rad[m] = self.heading_rad[m]
        self._cos_odom[m] = self._cos_h[m]
        self._sin_odom[m] = self._sin_h[m]

    @property
    def busy(self) -> np.ndarray:
        """(n_robots,) bool, read-only, updated by :meth:`act`: still running a motor program
        (its brain must not tick)."""
        return self._busy_view

    @property
    def outcome_names(self) -> tuple[str, ...]:
        return self.sensor_map.outcome_names

    def positions_m(self) -> np.ndarray:
        """(n_robots, 2) copy of (x, y)."""
        return np.stack([self.x_m, self.y_m], axis=1)

    # -- the tick -------------------------------------------------------------------------
    def sense(self, mask=None) -> np.ndarray:
        """Scan and apply the sensor map for robots in ``mask`` (default all).

        Returns ``self.outcome``: (n_robots,) int64, index into ``outcome_names`` (rules in
        order, then the default), -1 for robots not in ``mask``. Range noise comes from each
        robot's stream (none is drawn for robots beyond ``cull_m`` of every wall)."""
        m = self._all if mask is None else bool_mask(mask, self.n_robots)
        self.sense_entry(m, self._beam_buf, *self.sense_state())
        return self.outcome

    def act(self, left=None, right=None, ticked=None, dt_s: float | None = None, pause=None) -> None:
        """Start motor programs for robots whose brain ticked, then advance ``dt_s``.

        left, right: (n_robots,) muscle sums (only read where ``ticked``; None: no robot
        ticked). ticked: (n_robots,) bool (default: every robot that is not busy, when
        left/right are given). dt_s: seconds (default: the scanner period, 0.2 s for the
        LDS-01). pause: (n_robots,) bool, which ticks were food ticks (default: where the
        last sensed outcome is the motor map's ``pause_after`` outcome).
        """
        lf, rt, tk, pz, from_outcome, dt = act_inputs(left, right, ticked, dt_s, pause, self.n_robots, self._period_s,
                                                      self._busy, self._zeros, self._none)
        self.act_entry(lf, rt, tk, pz, from_outcome, dt, *self.act_state())
        self.time_s += dt

    # -- sensors beyond the laser rules (the sensor map's [[bind]] tables) -------------------
    def _bind_sensors(self) -> None:
        """The sensing kernel for this map: :func:`sense_kernel` for laser rules alone (the
        paper's), else the one composed from the sensors the bindings read
        (:mod:`worminator.body.sensors.compose`), with each sensor's params and the
        bindings as arrays."""
        from worminator.body.sensors import compose, get_sensor

        smap = self.sensor_map
        self.sensors = tuple(get_sensor(name) for name in smap.sensors)
        cols, units = [], []
        offsets = [0]
        params, period_k = [], []
        for s in self.sensors:
            opts = smap.options_for(s.name)
            params.append(np.ascontiguousarray(s.bind(opts, self.robot, self.scanner), np.float64))
            period_k.append(int(opts["period_k"]))
            cols += [o.name for o in s.observables]
            units += [o.unit for o in s.observables]
            offsets.append(len(cols))
        deriv = list(dict.fromkeys(b.column[:-len("_per_s")] for b in smap.all_binds if b.use == "derivative"))
        deriv_src = [cols.index(c) for c in deriv]
        units += [f"{units[j]}/s" for j in deriv_src]
        cols += [c + "_per_s" for c in deriv]
        #: trajectory columns of what the sensors read (values, then derivatives), and units
        self.observable_columns = tuple(cols)
        self.observable_units = dict(zip(cols, units, strict=True))
        self._sensor_params = tuple(params)
        self._offsets = np.array(offsets, np.int64)
        self._period_k = np.array(period_k, np.int64)
        self._deriv_src = np.array(deriv_src, np.int64)
        self._bind_col = np.array([cols.index(b.column) for b in smap.binds], np.int64)
        self._bind_lo = np.array([b.above for b in smap.binds], np.float64)
        self._bind_hi = np.array([b.below for b in smap.binds], np.float64)
        #: (len(sensor_map.analogue),) int64: the ``observed`` column each inject / clamp
        #: binding reads (applied to the brain by :mod:`worminator.loop.analogue`)
        self.analogue_columns = np.array([cols.index(b.column) for b in smap.analogue], np.int64)
        #: seconds between sense calls, the derivative's dt (ClosedLoop sets its brain period)
        self.sense_period_s = self.scanner.period_s
        #: the sensing kernel (called as ``sense_entry(mask, buf, *sense_state())``)
        self.sense_entry = compose(self.sensors) if self.sensors else sense_kernel

    def _allocate_sensors(self) -> None:
        n = self.n_robots
        n_val = int(self._offsets[-1])
        self.readings = np.zeros((n, n_val))
        self._prev = np.full((n, n_val), np.nan)
        self._count = np.zeros((n, len(self.sensors)), np.int64)
        #: (n, len(observable_columns)) what the sensors read at the last sense
        self.observed = np.zeros((n, len(self.observable_columns)))
        #: (n,) the electrode set each robot fires (``sensor_map.fire_set_neurons``; -1 not
        #: sensed): the outcome itself for a map without bindings
        self.fire_choice = np.full(n, -1, np.int64) if self.sensors else self.outcome

    def _reset_sensors(self) -> None:
        self.readings[:] = 0.0
        self._prev[:] = np.nan
        self._count[:] = 0
        self.observed[:] = 0.0
        self.fire_choice[:] = -1

    # -- the kernels' arguments, for callers that run them in compiled loops ----------------
    def sense_state(self, lo: int = 0, hi: int | None = None) -> SenseState | tuple:
        """The arguments of :attr:`sense_entry` after ``(mask, beam_buffer)`` for robots
        lo..hi-1: views of this world's arrays (the kernel updates ``outcome``,
        ``fire_choice``, ``readings`` and ``observed`` in them) and its current settings;
        build it again after changing a setting. A :class:`~worminator.body.records.SenseState`
        (:func:`sense_kernel`'s, by name) for laser rules alone; for a map with bindings, that
        record's fields followed by the composed kernel's (a plain tuple: its length depends
        on the sensors). Compiled callers pass it on as ``*as_args(state)``."""
        r = slice(lo, hi)
        c = self._compiled
        sc = self.scanner
        mx, my = self.robot.scanner_mount_m
        laser = SenseState(self.x_m[r], self.y_m[r], self._cos_h[r], self._sin_h[r], float(mx), float(my),
                           c.cos_beam, c.sin_beam, c.mask, c.closer_than_m, c.min_beams, float(c.min_valid_m),
                           float(c.cull_m), float(sc.range_min_m), float(sc.range_max_m), float(sc.noise_stddev_m),
                           float(sc.noise_stddev_fraction), self.arena.circles, self.arena.segments,
                           self.streams[r], self.outcome[r])
        if self.sense_entry is sense_kernel:
            return laser
        f = self.arena.field_arrays
        return (*laser, f.food, f.repellent, f.temperature, *self._sensor_params, self._offsets, self._period_k,
                self._count[r], self.readings[r], self._prev[r], self.observed[r], self._deriv_src,
                float(self.sense_period_s), self._bind_col, self._bind_lo, self._bind_hi,
                int(len(self.sensor_map.outcome_names)), self.fire_choice[r])

    def act_state(self, lo: int = 0, hi: int | None = None) -> ActState:
        """The arguments of :func:`act_kernel` after ``(left, right, ticked, pause,
        pause_from_outcome, dt)`` for robots lo..hi-1: views of this world's arrays and its
        current settings (see :meth:`sense_state`), as an
        :class:`~worminator.body.records.ActState`: callers read its fields by name and
        pass it on as ``*as_args(state)``."""
        r = slice(lo, hi)
        e = self.motor
        return ActState(e.kind, e.params, float(self.robot.linear_noise_fraction), float(self.robot.angular_noise_fraction),
                self.outcome[r], self.pause_outcome, self._limits, float(self.ramp_tolerance_m), self.arena.circles,
                self.arena.segments, self.x_m[r], self.y_m[r], self.heading_rad[r], self._cos_h[r], self._sin_h[r],
                self._gap_lb[r], self.v_mps[r], self.omega_radps[r], self.contact[r], self.streams[r], e.prog[r],
                self._busy[r], float(self._slide_mu), self.x_odom_m[r], self.y_odom_m[r], self.heading_odom_rad[r],
                self._cos_odom[r], self._sin_odom[r], self.v_odom_mps[r], self.omega_odom_radps[r])

    @property
    def beam_buffer_size(self) -> int:
        """Length of the scratch buffer :func:`sense_kernel` needs (one per thread)."""
        return int(self._beam_buf.shape[0])

    def scan(self, rng: np.random.Generator | None = None, beams=None) -> np.ndarray:
        """Full (or ``beams``-subset) scans (n_robots, k) of the current poses, e.g. for a
        LaserScan message or a view; noise from ``rng`` (None: noise-free), so viewing
        never disturbs the robots' own streams."""
        return self.scanner.scan(self.arena, self.x_m, self.y_m, self.heading_rad,
                                 mount_m=self.robot.scanner_mount_m, rng=rng, beams=beams)

    def __repr__(self) -> str:
        return (f"World(n_robots={self.n_robots}, arena={self.arena.name!r}, robot={self.robot.name!r}, "
                f"scanner={self.scanner.name!r}, sensor_map={self.sensor_map.name!r}, "
                f"motor_map={self.motor_map.name!r})")


# -- fused kernels ------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def sense_kernel(mask, buf, x, y, cos_h, sin_h, mount_x, mount_y, cos_beam, sin_beam, rule_mask, closer_than,
                 min_beams, min_valid, cull_m, range_min, range_max, sd_m, sd_frac, circles, segments,
                 streams, outcome):
    """outcome[i] = first firing rule, n_rules if none, -1 if not mask[i]."""
    n_rules = closer_than.shape[0]
    n_beams = cos_beam.shape[0]
    noisy = sd_m > 0.0 or sd_frac > 0.0
    for i in range(x.shape[0]):
        if not mask[i]:
            outcome[i] = -1
            continue
        outcome[i] = n_rules
        if n_rules == 0:
            continue
        ch = cos_h[i]
        sh = sin_h[i]
        ox = x[i] + ch * mount_x - sh * mount_y
        oy = y[i] + sh * mount_x + ch * mount_y
        if distance_to_walls(ox, oy, circles, segments) > cull_m:
            continue  # every beam is longer than any reading that could fire
        # Beams are read lazily, rule by rule, and a rule stops reading once it fires: the
        # outcome is the first rule that fires, so later beams cannot change it. A beam
        # longer than cull_m cannot fire any rule either, so its noise is not drawn.
        for j in range(n_beams):
            buf[j] = np.nan
        for q in range(n_rules):
            thr = closer_than[q]
            need = min_beams[q]
            count = 0
            for j in range(n_beams):
                if not rule_mask[q, j]:
                    continue
                r = buf[j]
                if r != r:
                    dx = ch * cos_beam[j] - sh * sin_beam[j]
                    dy = sh * cos_beam[j] + ch * sin_beam[j]
                    t = ray_distance(ox, oy, dx, dy, circles, segments, np.inf)
                    if t > cull_m:
                        r = t
                    else:
                        z = normal(streams, i) if noisy and range_min <= t <= range_max else 0.0
                        r = rep117_reading(t, z, range_min, range_max, sd_m, sd_frac)
                    buf[j] = r
                if r < thr and (r > min_valid or r == -np.inf):
                    count += 1
                    if count >= need:
                        break
            if count >= need:
                outcome[i] = q
                break


@njit(cache=True, nogil=True)
def act_kernel(left, right, ticked, pause, pause_from_outcome, dt, kind, params, fv, fw, outcome, pause_outcome,
               limits, ramp_tol, circles, segments, x, y, heading, cos_h, sin_h, gap_lb, v, w, contact, streams,
               prog, busy, slide_mu, x_odom, y_odom, heading_odom, cos_odom, sin_odom, v_odom, w_odom):
    """Start programs where ticked (actuation noise from each robot's stream, one draw per
    command component; a food tick is ``pause[i]``, or ``outcome[i] == pause_outcome``),
    then drive every robot through dt of its program; busy[i] = its program still runs.
    slide_mu: the contact model (:func:`~worminator.body.kinematics.drive`). The
    odometry (x_odom .. w_odom) is driven through the same pieces without walls: with the
    body in one drive while the two share their velocity
    (:func:`~worminator.body.kinematics.drive_pair`, the same numbers for about one drive's
    cost instead of two), on its own otherwise."""
    vmax = limits[0]
    wmax = limits[1]
    av = limits[2]
    aw = limits[3]
    radius = limits[4]
    # views holding no reference for the arrays the per-robot drives and program starts
    # take (kinematics.unowned: no atomic incref/decref per call; 5% of sense + act)
    circles = unowned(circles)
    segments = unowned(segments)
    streams = unowned(streams)
    prog = unowned(prog)
    params = unowned(params)
    no_circles = circles[:0]
    no_segments = segments[:0]
    for i in range(x.shape[0]):
        if ticked[i]:
            food = outcome[i] == pause_outcome if pause_from_outcome else pause[i]
            start_noisy_program(i, left[i], right[i], kind, params, fv, fw, food, streams, prog)
        xi = x[i]
        yi = y[i]
        th = heading[i]
        ch = cos_h[i]
        sh = sin_h[i]
        vi = v[i]
        wi = w[i]
        gap = gap_lb[i]
        xo = x_odom[i]
        yo = y_odom[i]
        tho = heading_odom[i]
        cho = cos_odom[i]
        sho = sin_odom[i]
        vo = v_odom[i]
        wo = w_odom[i]
        hit_any = False
        t_left = dt
        while t_left > 0.0:
            vc, wc, d = next_piece(i, prog, t_left)
            if not (vo == vi and wo == wi):
                xi, yi, th, ch, sh, vi, wi, hit, gap = drive(xi, yi, th, ch, sh, vi, wi, vc, wc, d, vmax, wmax, av, aw,
                                                             radius, circles, segments, gap, ramp_tol, slide_mu)
                # the wheels' own record of the same command: no walls, so it never stops
                xo, yo, tho, cho, sho, vo, wo, _hit, _gap = drive(xo, yo, tho, cho, sho, vo, wo, vc, wc, d, vmax,
                                                                  wmax, av, aw, radius, no_circles, no_segments,
                                                                  np.inf, ramp_tol, -1.0)
            elif same_float(tho, th) and same_float(cho, ch) and same_float(sho, sh):
                # the odometry's heading the body's too (until a wall first stops the
                # robot): one arc per sub-step for both
                xi, yi, th, ch, sh, vi, wi, hit, gap, xo, yo, tho, cho, sho, vo, wo = drive_shadow(
                    xi, yi, th, ch, sh, vi, wi, xo, yo, vc, wc, d, vmax, wmax, av, aw, radius, circles, segments,
                    gap, ramp_tol, slide_mu)
            else:
                # the odometry's velocity still the body's (always so until a wall first
                # stops the robot, and again once both reach the same command): one drive
                # for both, whose sub-steps they share
                xi, yi, th, ch, sh, vi, wi, hit, gap, xo, yo, tho, cho, sho, vo, wo = drive_pair(
                    xi, yi, th, ch, sh, vi, wi, xo, yo, tho, cho, sho, vc, wc, d, vmax, wmax, av, aw, radius,
                    circles, segments, gap, ramp_tol, slide_mu)
            hit_any = hit_any or hit
            t_left -= d
        store_pose(i, xi, yi, th, ch, sh, vi, wi, x, y, heading, cos_h, sin_h, v, w)
        gap_lb[i] = gap
        contact[i] = hit_any
        busy[i] = prog[i, P_IDX] < prog[i, P_NSEG]
        store_pose(i, xo, yo, tho, cho, sho, vo, wo, x_odom, y_odom, heading_odom, cos_odom, sin_odom, v_odom, w_odom)


__all__ = ["World", "act_kernel", "sense_kernel"]
