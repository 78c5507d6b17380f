"""The lane kernel's overflow guard (a running unsigned max of |a| over the cells, tested
once per tick) stops at the same tick, cell and instance as the row kernel's per-cell test:
an idle lane's large value does not stop a run, an active one does, positive or negative."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.engine import Simulation, compile_network
from worminator.errors import SimulationError
from worminator.models.busbice import LANE_BLOCK, BusbiceModel

BATCH = LANE_BLOCK + 16  # a full block and a partial one


def _pair(connectome, dtype, init):
    net = compile_network(connectome, BusbiceModel(dtype=dtype))
    lanes, rows = Simulation(net, BATCH), Simulation(net, BATCH)
    rows.lane_kernel = False
    for sim in (lanes, rows):
        sim.state = init
    return net, lanes, rows


def _outcome(sim, **step):
    try:
        sim.step(**step)
    except SimulationError as exc:
        return str(exc)
    return sim.state.copy()


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
@pytest.mark.parametrize("sign", [1, -1])
def test_large_value_stops_only_active_lanes(busbice_connectome, dtype, sign):
    big = sign * np.iinfo(dtype).max
    rng = np.random.default_rng(5)
    init = rng.integers(-40, 41, size=(BATCH, busbice_connectome.n_cells)).astype(dtype)
    net, lanes, rows = _pair(busbice_connectome, dtype, init)
    cell = net.index["AVAL"]
    init[70, cell] = big  # in the partial block
    init[3, net.index["PVCL"]] = big  # in the full block
    for sim in (lanes, rows):
        sim.state = init
    idle = np.ones(BATCH, bool)
    idle[[3, 70]] = False
    # the two large lanes idle: both kernels tick the rest and agree
    a, b = _outcome(lanes, active=idle), _outcome(rows, active=idle)
    assert not isinstance(a, str) and not isinstance(b, str)
    assert np.array_equal(a, b)
    assert a[70, cell] == big
    # every lane active: both stop, naming the same cell and instance (the first in order)
    a, b = _outcome(lanes), _outcome(rows)
    assert isinstance(a, str) and a == b
    assert "PVCL in instance 3" in a


def test_guard_fires_at_the_same_tick_as_the_row_kernel():
    # a cell fed every tick by electrode and never reset grows until the next tick could overflow
    from worminator.connectome import Connectome

    c = Connectome.from_edges([("N", "MDL01", 50_000_000), ("N", "M", 1)])
    messages = []
    for lane_kernel in (True, False):
        sim = Simulation(compile_network(c, BusbiceModel(dtype=np.int32), readout=None), BATCH)
        sim.lane_kernel = lane_kernel
        sim.stimulate("N")
        with pytest.raises(SimulationError, match="overflow") as exc:
            sim.run(100)
        messages.append(str(exc.value))
    assert messages[0] == messages[1]
