"""The busbice model: the original program's trace, golden traces from the rule, all paths."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Schedule, Simulation, compile_network
from worminator.errors import SimulationError
from worminator.models.busbice import BusbiceModel
from worminator.models.busbice_reference import BusbiceReference

TOUCH = "FLPR FLPL ASHL ASHR IL1VL IL1VR OLQDL OLQDR OLQVR OLQVL".split()
FOOD = "ADFL ADFR ASGR ASGL ASIL ASIR ASJR ASJL".split()

# (fused, lane kernel, dtype, batch): the three code paths of the engine.
PATHS = [
    pytest.param(True, False, np.int64, 1, id="rows-int64"),
    pytest.param(True, True, np.int32, 20, id="lanes-int32"),
    pytest.param(True, True, np.int64, 17, id="lanes-int64"),
    pytest.param(False, False, np.int64, 2, id="general"),
]


def _sim(connectome, fused, lanes, dtype, batch, **kw):
    net = compile_network(connectome, BusbiceModel(order=kw.pop("order", "file"), dtype=dtype), **kw)
    sim = Simulation(net, batch, fused=fused)
    sim.lane_kernel = lanes
    return sim


@pytest.mark.parametrize(("fused", "lanes", "dtype", "batch"), PATHS)
def test_reproduces_original_program_trace(busbice_connectome, busbice_dir, busbice_trace, fused, lanes, dtype, batch):
    sim = _sim(busbice_connectome, fused, lanes, dtype, batch)
    schedule = Schedule.from_csv(busbice_dir / "touch50_food250.stimulus.csv", sim.network)
    rec = sim.run(300, schedule)
    assert rec.cells == tuple(busbice_trace["cells"])
    for b in range(batch):
        one = rec.instance(b)
        np.testing.assert_array_equal(one.state, busbice_trace["state"])
        np.testing.assert_array_equal(one.fired, busbice_trace["fired"])
        np.testing.assert_array_equal(one.motor_left, busbice_trace["motor_left"])
        np.testing.assert_array_equal(one.motor_right, busbice_trace["motor_right"])


def _reference_run(connectome, sets_per_tick, order="file", readout="published"):
    edges = [(connectome.cells[a], connectome.cells[b], int(w))
             for a, b, w in zip(connectome.pre, connectome.post, connectome.weight, strict=True)]
    ref = BusbiceReference(connectome.cells, edges, order=order, readout=readout)
    states, motors = [], []
    for s in sets_per_tick:
        left, right, _ = ref.tick(s)
        states.append([ref.acc[c] for c in connectome.cells])
        motors.append((left, right))
    return np.array(states), np.array(motors)


def _random_sets(rng, n_ticks):
    out = []
    for _ in range(n_ticks):
        r = rng.random()
        out.append(TOUCH if r < 0.3 else FOOD if r < 0.9 else list(rng.choice(TOUCH + FOOD, 3, replace=False)))
    return out


@pytest.mark.parametrize(("fused", "lanes", "dtype", "batch"), PATHS)
@pytest.mark.parametrize("order", ["file", "synchronous"])
@pytest.mark.parametrize("readout", ["published", "corrected"])
def test_matches_per_cell_reference_on_random_schedules(busbice_connectome, fused, lanes, dtype, batch, order, readout):
    """Each instance gets its own random electrode schedule; every one equals the rule."""
    rng = np.random.default_rng(7)
    n_ticks = 60
    per_instance = [_random_sets(rng, n_ticks) for _ in range(batch)]
    sim = _sim(busbice_connectome, fused, lanes, dtype, batch, order=order, readout=readout)
    events = [(t, name, b) for b, sets in enumerate(per_instance) for t, s in enumerate(sets) for name in s]
    rec = sim.run(n_ticks, Schedule.from_events(events, sim.network.index))
    for b in range(min(batch, 3)):
        states, motors = _reference_run(busbice_connectome, per_instance[b], order, readout)
        np.testing.assert_array_equal(rec.state[:, b], states)
        np.testing.assert_array_equal(rec.motor_left[:, b], motors[:, 0])
        np.testing.assert_array_equal(rec.motor_right[:, b], motors[:, 1])


def test_another_node_order_follows_its_own_sweep(busbice_connectome):
    """Reversing the file order changes the result, exactly as the rule says it should."""
    rng = np.random.default_rng(3)
    c = busbice_connectome
    perm = rng.permutation(c.n_cells)
    shuffled = Connectome(
        [c.cells[i] for i in perm], np.argsort(perm)[c.pre], np.argsort(perm)[c.post], c.weight,
    )
    sets = _random_sets(rng, 80)
    states, motors = _reference_run(shuffled, sets)
    for fused, batch in ((True, 1), (True, 32), (False, 1)):
        sim = Simulation(compile_network(shuffled), batch, fused=fused)
        events = [(t, n) for t, s in enumerate(sets) for n in s]
        rec = sim.run(80, Schedule.from_events(events, sim.network.index))
        np.testing.assert_array_equal(rec.state[:, 0], states)
        np.testing.assert_array_equal(rec.motor_left[:, 0], motors[:, 0])
    original_states, _ = _reference_run(c, sets)
    assert not np.array_equal(original_states[:, np.argsort(perm)], states)


@pytest.mark.parametrize("fused", [True, False])
def test_inject_and_clamp_electrodes(fused):
    # A -> B (w 10), B -> C (w 5). Injection lands at the start of the tick, so A (31) fires
    # in tick 0 itself.
    c = Connectome.from_edges([("A", "B", 10), ("B", "C", 5), ("C", "A", -2)])
    sim = Simulation(compile_network(c, readout=None), 1, fused=fused)
    sim.stimulate("A", mode="inject", value=31, ticks=[0])
    sim.stimulate("C", mode="clamp", value=7, ticks=None)
    rec = sim.run(3)
    # tick 0: A fires -> 0, B += 10, C held at 7 (7 <= 30: never fires). Then nothing changes.
    np.testing.assert_array_equal(rec.state[:, 0], [[0, 10, 7], [0, 10, 7], [0, 10, 7]])
    np.testing.assert_array_equal(rec.fired[:, 0], [[True, False, False], [False] * 3, [False] * 3])


def test_electrode_fire_targets_only_non_fired_cells_and_own_state_untouched():
    c = Connectome.from_edges([("S", "X", 4), ("S", "Y", 4), ("Y", "X", 1)])
    for fused in (True, False):
        sim = Simulation(compile_network(c, readout=None), 1, fused=fused)
        sim.state = np.array([[5, 0, 40]])  # S=5, X=0, Y=40 (Y fires this tick)
        rec = sim.run(1, Schedule.from_events([(0, "S")], sim.network.index))
        # S untouched by its own stimulation; X gets 4 from S and 1 from fired Y;
        # Y fired: it loses S's stimulation, keeps only input from fired cells after it (none).
        np.testing.assert_array_equal(rec.state[0, 0], [5, 5, 0])


def test_overflow_is_detected_not_silent():
    # a neuron fired by electrode every tick feeds a cell that is never reset: it grows by 1e8 per tick
    c = Connectome.from_edges([("N", "MDL01", 100_000_000)])
    sim = Simulation(compile_network(c, BusbiceModel(dtype=np.int32), readout=None), 1)
    sim.stimulate("N")
    with pytest.raises(SimulationError, match="MDL01.*int32"):
        sim.run(100)
    for lanes_batch in (16, 2):
        sim = Simulation(compile_network(c, BusbiceModel(dtype=np.int32), readout=None), lanes_batch)
        sim.stimulate("N")
        with pytest.raises(SimulationError, match="overflow"):
            sim.run(100)
    sim64 = Simulation(compile_network(c, BusbiceModel(dtype=np.int64), readout=None), 1)
    sim64.stimulate("N")
    rec = sim64.run(100)
    assert rec.state[-1, 0, 1] == 100 * 100_000_000


def test_active_mask_holds_idle_instances(busbice_connectome):
    for batch in (2, 16):
        sim = Simulation(compile_network(busbice_connectome), batch)
        fire = np.zeros((batch, busbice_connectome.n_cells), bool)
        fire[:, [busbice_connectome.index[n] for n in FOOD]] = True
        active = np.zeros(batch, bool)
        active[0] = True
        for _ in range(5):
            res = sim.step(fire=fire, active=active)
        st = sim.state
        assert np.any(st[0] != 0)
        assert np.all(st[1] == 0)
        assert res.motor_left[1] == 0


def test_same_seed_same_random_initial_state(busbice_connectome):
    net = compile_network(busbice_connectome)
    a = Simulation(net, 4, seed=5, random_initial_state=True)
    b = Simulation(net, 4, seed=5, random_initial_state=True)
    c = Simulation(net, 4, seed=6, random_initial_state=True)
    np.testing.assert_array_equal(a.state, b.state)
    assert not np.array_equal(a.state, c.state)
    assert np.abs(a.state).max() <= 30
    np.testing.assert_array_equal(a.run(20).state, b.run(20).state)
