"""validate atlas --dt-s: a model's time step, set and stated (issue 12: hh's 0.025 ms is too dear for 100 shuffles)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from worminator.cli import main
from worminator.connectome.types import Connectome
from worminator.engine import compile_network
from worminator.validation.atlas import validate_atlas
from worminator.validation.atlas_data import MeasuredAtlas
from worminator.validation.experiment import Protocol, simulate_responses
from worminator.validation.report import to_markdown, write_report


def _worm() -> Connectome:
    edges = [("A", "B", 20.0), ("B", "C", 12.0), ("C", "D", -8.0), ("D", "A", 12.0), ("A", "C", 35.0),
             ("B", "D", 8.0)]
    return Connectome.from_edges(edges, cells="ABCD", name="square")


def _atlas(worm: Connectome) -> MeasuredAtlas:
    net = compile_network(worm, "lif", readout=None)
    dff = simulate_responses(net, np.arange(worm.n_cells), Protocol())
    measured = ~np.eye(worm.n_cells, dtype=bool)
    dff[~measured] = np.nan
    q = np.where(np.abs(dff) > 1e-9, 0.001, 0.5)
    return MeasuredAtlas(worm.cells, dff, q, measured, measured & (q < 0.05), 0.05, "synthetic")


def test_dt_s_sets_the_models_step_and_the_report_states_every_step(tmp_path) -> None:
    worm = _worm()
    atlas = _atlas(worm)
    res = validate_atlas(worm, atlas, ["busbice", "lif"], n_shuffles=1, protocol=Protocol(), dt_s={"lif": 5e-4})
    assert res.dt_s == {"busbice": 1e-3, "lif": 5e-4} and res.dt_given == ("lif",)
    # the response is the simulation at that step: the same as simulating it by hand
    net = compile_network(worm, "lif", readout=None, dt_s=5e-4)
    block = simulate_responses(net, np.arange(4), Protocol())
    off = ~np.eye(4, dtype=bool)
    np.testing.assert_allclose(res.responses["lif"][off], block[off])
    text = to_markdown(res)
    assert "Time step: `busbice` 1 ms, `lif` 0.5 ms (set by --dt-s)." in text
    report = json.loads(write_report(res, tmp_path)["json"].read_text())
    assert report["dt_s"] == {"busbice": 1e-3, "lif": 5e-4} and report["dt_given"] == ["lif"]


def test_default_step_is_the_models_own() -> None:
    worm = _worm()
    res = validate_atlas(worm, _atlas(worm), ["hh"], n_shuffles=0, protocol=Protocol(pulse_s=0.01, window_s=0.01))
    assert res.dt_s == {"hh": 2.5e-5} and res.dt_given == ()


@pytest.mark.parametrize(("flags", "message"), [
    (["--dt-s", "hh=0"], "--dt-s 'hh=0': expected MODEL=SECONDS with a positive step"),
    (["--dt-s", "hh"], "--dt-s 'hh': expected MODEL=SECONDS"),
    (["--dt-s", "lif=1e-4"], "--dt-s lif=1e-4: 'lif' is not among --model (busbice)"),
])
def test_cli_bad_dt_s_is_named(tmp_path, capsys, flags, message) -> None:
    rc = main(["validate", "atlas", "--no-progress", "--out", str(tmp_path / "x"), *flags])
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
