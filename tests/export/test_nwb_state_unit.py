"""NWB files take each cell's state unit from its model's declaration (NeuronModel.state_unit),
so a model the exporter has never heard of (every contract model) is written in its unit."""

from __future__ import annotations

import pytest

pynwb = pytest.importorskip("pynwb")

from worminator.connectome import load  # noqa: E402
from worminator.engine import Simulation, compile_network  # noqa: E402
from worminator.export import recording_to_nwb  # noqa: E402

N_TICKS = 40  # longer than the recorded cells are many: time stays the longest axis


@pytest.fixture(scope="module")
def worm():
    return load()


def _units(worm, tmp_path, model, populations=None, cells="AVAL,AVAR,DB1,VB1"):
    net = compile_network(worm, model, populations=populations)
    sim = Simulation(net, 1, seed=0)
    sim.record(cells)
    rec = sim.run(N_TICKS)
    path = tmp_path / f"{model}.nwb"
    recording_to_nwb(rec, path, net)
    with pynwb.NWBHDF5IO(str(path), "r") as io:
        f = io.read()
        table = f.processing["connectome"]["recorded_cells"].to_dataframe()
        series = f.acquisition["state_instance_0"]
        return list(table["state_unit"]), list(table["state_description"]), series.unit


def test_contract_model_state_is_written_in_its_declared_unit(worm, tmp_path):
    units, what, series_unit = _units(worm, tmp_path, "izhikevich")
    assert set(units) == {"mV"} and series_unit == "mV"
    assert all("izhikevich v_mv" in w and "membrane potential" in w for w in what)


def test_mixed_models_keep_each_cells_unit(worm, tmp_path):
    units, what, series_unit = _units(worm, tmp_path, "busbice", populations=[("hh", "AVA*")])
    assert units[:2] == ["mV", "mV"] and units[2:] == ["a.u.", "a.u."]
    assert "Busbice accumulator" in what[2]
    assert series_unit == "a.u."  # one series of mixed units points to recorded_cells.state_unit
