"""Several ticks of the lane kernel run each block on an int16 copy of the state while its
values allow (``_lanes_blocks_narrow``), widening a block when its overflow guard trips
and going on from that tick's threshold pass: against the row kernel, for a never-firing
cell that grows past int16 mid-run (fed by an electrode and an injection every tick, so
that an injection re-added on resuming would show), a clamp, idle lanes, lanes that start
past int16, file and synchronous order, int32 and int64, and the int32 overflow report."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.connectome import Connectome
from worminator.engine import Simulation, compile_network
from worminator.engine.electrodes import Schedule
from worminator.errors import SimulationError
from worminator.models.busbice import LANE_BLOCK, BusbiceModel

BATCH = 2 * LANE_BLOCK + 16  # two full blocks and a partial one
TICKS = 300


def _connectome():
    # E: electrode cell; MDL01 (a muscle: never fires, and no readout resets it) grows by
    # up to 150 + 40 a tick; T and P fire back and forth; C is clamped
    edges = [("E", "MDL01", 150), ("E", "T", 9), ("T", "P", 4), ("P", "T", 5), ("T", "MDL01", -2), ("C", "T", 3),
             ("P", "C", 7)]
    return Connectome.from_edges(edges, cells=["E", "T", "P", "C", "MDL01"])


def _pair(order, dtype, init):
    net = compile_network(_connectome(), BusbiceModel(order=order, dtype=dtype), readout=None)
    lanes, rows = Simulation(net, BATCH), Simulation(net, BATCH)
    rows.lane_kernel = False
    for sim in (lanes, rows):
        sim.state = init
        sim.stimulate("MDL01", mode="inject", value=40)
        sim.stimulate("C", mode="clamp", value=-12)
    return net, lanes, rows


def _schedule(net, rng, start):
    fire = rng.random((TICKS, BATCH)) < 0.6
    t, b = np.nonzero(fire)
    return Schedule(tick=t + start, cell=np.full(t.size, net.index["E"]), instance=b)


@pytest.mark.parametrize("order", ["file", "synchronous"])
@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_blocks_widen_mid_run_as_the_row_kernel(order, dtype):
    rng = np.random.default_rng(11)
    init = rng.integers(-40, 41, size=(BATCH, 5)).astype(dtype)
    init[:, 4] = rng.integers(-3000, 3000, size=BATCH)  # the blocks trip at different ticks
    init[5, 4] = 40_000  # the first block starts past int16: wide throughout
    init[LANE_BLOCK + 7, 1] = -33_000  # the second too (T fires at once)
    net, lanes, rows = _pair(order, dtype, init)
    schedule = _schedule(net, rng, 0)
    a = lanes.run(TICKS, schedule, record=True)
    b = rows.run(TICKS, schedule, record=True)
    assert np.abs(lanes.state[:, 4]).max() > 40_000  # every block went past int16
    assert np.array_equal(lanes.state, rows.state)
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(a.fired, b.fired)


def test_idle_lanes_and_a_second_call():
    rng = np.random.default_rng(3)
    init = rng.integers(-40, 41, size=(BATCH, 5)).astype(np.int32)
    init[9, 4] = 2_000_000_000  # idle throughout: keeps its value, and its block runs wide
    net, lanes, rows = _pair("file", np.int32, init)
    for sim in (lanes, rows):
        sim.remove_electrode(sim.stimuli[0])  # no injection: lane 9 alone would overflow
    active = np.ones((TICKS, BATCH), bool)
    active[:, 9] = False
    active[100:150, 20:90] = False
    for start in (0, TICKS):
        schedule = _schedule(net, rng, start)
        out = []
        for sim in (lanes, rows):
            fire_events = [(schedule.tick - sim.tick, schedule.cell, schedule.instance)]
            res = sim._advance(TICKS, fire_events, active, record_cells=np.arange(5), want_fired=True)
            out.append(res)
        assert np.array_equal(lanes.state, rows.state)
        assert np.array_equal(out[0]["state"], out[1]["state"])
        assert np.array_equal(out[0]["fired"], out[1]["fired"])
    assert lanes.state[9, 4] == 2_000_000_000


def test_int32_overflow_reported_as_by_the_row_kernel():
    # int16 sums (16000 < 2**14), one lane near the int32 top: its block runs wide from the
    # start, the other narrow, and both kernels stop at the same tick, cell and instance
    c = Connectome.from_edges([("N", "MDL01", 16_000), ("N", "M", 1)])
    messages = []
    for lane_kernel in (True, False):
        net = compile_network(c, BusbiceModel(dtype=np.int32), readout=None)
        sim = Simulation(net, BATCH)
        init = np.zeros((BATCH, net.n_cells), np.int32)
        init[LANE_BLOCK + 3, net.index["MDL01"]] = np.iinfo(np.int32).max - 50 * 16_000
        sim.state = init
        sim.lane_kernel = lane_kernel
        sim.stimulate("N")
        with pytest.raises(SimulationError, match="overflow") as exc:
            sim.run(100)
        messages.append(str(exc.value))
    assert messages[0] == messages[1]
    assert f"instance {LANE_BLOCK + 3}" in messages[0]
