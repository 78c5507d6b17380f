"""izhikevich stays finite in the default closed loop, and a non-finite state stops a run
with a clear error (issue 10, task Q).

The bundled connectome's arrivals reach hundreds of mV in one tick at weight_scale 3 mV;
before the bound on v (models/izhikevich.py, v_min_mv and the spike cut-off) AVAL's v went
to inf and then NaN within the first 0.2 s period, silently.
"""

from __future__ import annotations

import numpy as np
import pytest

from worminator.cli import main
from worminator.connectome import load
from worminator.engine import Simulation, compile_network
from worminator.errors import SimulationError
from worminator.loop import ClosedLoop, LoopConfig


def _all_finite(loop: ClosedLoop) -> bool:
    return all(np.isfinite(a).all() for a in loop.sim.population_state(0).values() if isinstance(a, np.ndarray)
               and a.dtype.kind == "f")


@pytest.mark.parametrize("random_initial_state", [False, True])
def test_default_izhikevich_closed_loop_stays_finite_for_5_s_compiled(random_initial_state):
    loop = ClosedLoop(LoopConfig(n_robots=4, model="izhikevich", seed=0, duration_s=5.0,
                                 random_initial_state=random_initial_state))
    traj = loop.run()
    assert _all_finite(loop)
    # the brains still drive the robots (the reason for weight_scale 3 mV)
    assert np.abs(traj.motor_left).sum() + np.abs(traj.motor_right).sum() > 0


@pytest.mark.parametrize("random_initial_state", [False, True])
def test_default_izhikevich_closed_loop_stays_finite_for_5_s_stepped(random_initial_state):
    loop = ClosedLoop(LoopConfig(n_robots=4, model="izhikevich", seed=0, duration_s=5.0,
                                 random_initial_state=random_initial_state))
    for _ in range(25):  # 25 periods of 0.2 s
        loop.step()
        assert _all_finite(loop)


#: weight_scale huge, and the lower bound of v moved out of the way (the default bound keeps
#: even this finite: an arrival only moves v to the bound or the cut-off)
ABSURD = {"weight_scale": 1e300, "v_min_mv": -1e300}


def _absurd_network():
    return compile_network(load(), "izhikevich", params={"izhikevich": ABSURD})


def test_absurd_weight_scale_in_simulation_run_raises_naming_model_variable_cell_instance_tick():
    net = _absurd_network()
    sim = Simulation(net, n_instances=2, seed=0)
    sim.stimulate("ASHL", "fire", ticks=[0])
    with pytest.raises(SimulationError) as info:
        sim.run(50)
    msg = str(info.value)
    assert "izhikevich" in msg and "instance" in msg and "tick" in msg and "weight_scale" in msg
    assert any(f" {c} " in msg for c in net.cells), msg  # the cell by name
    assert ("'v_mv'" in msg) or ("'u'" in msg), msg
    assert "\n" not in msg


def test_absurd_weight_scale_in_compiled_closed_loop_raises_naming_the_period():
    loop = ClosedLoop(LoopConfig(n_robots=2, model="izhikevich", seed=0, duration_s=2.0,
                                 model_params={"izhikevich": ABSURD}))
    with pytest.raises(SimulationError, match=r"izhikevich .*within periods 0\.\.9 .*weight_scale"):
        loop.run()


def test_absurd_weight_scale_in_stepped_closed_loop_raises():
    loop = ClosedLoop(LoopConfig(n_robots=2, model="izhikevich", seed=0, model_params={"izhikevich": ABSURD}))
    with pytest.raises(SimulationError, match=r"izhikevich .*instance .*within ticks"):
        for _ in range(10):
            loop.step()


def test_default_bound_keeps_a_huge_weight_scale_finite():
    loop = ClosedLoop(LoopConfig(n_robots=2, model="izhikevich", seed=0, duration_s=2.0,
                                 model_params={"izhikevich": {"weight_scale": 1e300}}))
    loop.run()
    assert _all_finite(loop)


def test_cli_run_izhikevich_2_s_exits_0(tmp_path, capsys):
    rc = main(["run", "--model", "izhikevich", "--duration", "2", "--robots", "2", "--no-progress",
               "--out", str(tmp_path / "out")])
    assert rc == 0
    assert "Traceback" not in capsys.readouterr().err


def test_cli_simulate_diverging_izhikevich_exits_with_one_line_naming_cell_and_tick(tmp_path, capsys):
    # (no CLI flag sets a model parameter; a 10 ms step diverges the quadratic half steps)
    stim = tmp_path / "stim.csv"
    stim.write_text("tick,neuron\n0,ASHL\n1,ASHR\n5,ASHL\n10,AVAL\n")
    out = tmp_path / "rec.npz"
    rc = main(["simulate", "--model", "izhikevich", "--dt", "0.01", "--ticks", "200", "--stimulus", str(stim),
               "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and "Traceback" not in err and len(err.splitlines()) == 1, err
    assert "izhikevich state 'v_mv' became non-finite in cell " in err and " at tick " in err
    assert not out.exists()


def test_a_stopped_run_keeps_the_periods_before_the_failing_step():
    loop = ClosedLoop(LoopConfig(n_robots=2, model="izhikevich", seed=0, duration_s=2.0))
    loop.compiled_run = False
    step = loop.step

    def step_with_a_fault():
        if loop.n_ticks == 3:  # a diverged value in instance 1's cell 7 before the 4th period
            loop.sim.population_state(0)["u"][1, 7] = np.inf
        step()

    loop.step = step_with_a_fault
    with pytest.raises(SimulationError, match=r"in instance 1 within ticks 600\.\.799") as info:
        loop.run()
    done = info.value.trajectories
    assert done.n_ticks == 3 and np.isfinite(done.x_m).all()
    assert f"cell {loop.network.cells[7]} " in str(info.value)
