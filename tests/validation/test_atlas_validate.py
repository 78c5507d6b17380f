"""validate_atlas end to end: on a synthetic atlas that the real network made (so it must
beat its shuffles), on the real atlas with a small budget, and through the CLI."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from worminator.cli import main
from worminator.connectome.types import Connectome
from worminator.engine import compile_network
from worminator.validation.atlas import direct_weights, signed_by_transmitters, validate_atlas
from worminator.validation.atlas_data import MeasuredAtlas
from worminator.validation.experiment import Protocol, simulate_responses
from worminator.validation.names import map_names
from worminator.validation.report import to_markdown, write_report


def _random_worm(n: int = 14, m: int = 40, seed: int = 3) -> Connectome:
    rng = np.random.default_rng(seed)
    cells = [f"N{i}" for i in range(n)]
    edges = {}
    while len(edges) < m:
        a, b = rng.integers(0, n, 2)
        if a != b:
            edges[(int(a), int(b))] = float(rng.choice([-12, -6, 8, 12, 20, 35]))
    return Connectome.from_edges([(cells[a], cells[b], w) for (a, b), w in edges.items()], cells=cells, name="rnd")


def _atlas_made_by(worm: Connectome, protocol: Protocol) -> MeasuredAtlas:
    """An 'atlas' whose every off-diagonal pair is the real network's own simulated response."""
    net = compile_network(worm, "busbice", readout=None)
    n = worm.n_cells
    dff = simulate_responses(net, np.arange(n), protocol)
    measured = ~np.eye(n, dtype=bool)
    dff[~measured] = np.nan
    q = np.where(np.abs(dff) > 1e-9, 0.001, 0.5)
    return MeasuredAtlas(worm.cells, dff, q, measured, measured & (q < 0.05), 0.05, "synthetic")


def test_network_that_made_the_atlas_beats_its_shuffles(tmp_path) -> None:
    worm = _random_worm()
    protocol = Protocol()
    atlas = _atlas_made_by(worm, protocol)
    res = validate_atlas(worm, atlas, ["busbice"], n_shuffles=5, seed=0, protocol=protocol)
    real = res.scores["busbice"][0]
    assert real.stats["sign_agreement"] == 1.0
    assert real.stats["spearman_rho"] == pytest.approx(1.0)
    assert real.stats["auroc"] == pytest.approx(1.0)
    for k in ("sign_agreement", "spearman_rho"):
        assert real.null[k].shape == (5,)
        assert np.all(real.null[k] < real.stats[k])
        assert real.p_shuffle[k] == pytest.approx(1 / 6)  # the smallest p five shuffles allow
    assert res.pairs.sum() == worm.n_cells * (worm.n_cells - 1)
    paths = write_report(res, tmp_path)
    report = json.loads(paths["json"].read_text())
    assert report["scores"]["busbice"][0]["p_shuffle"]["spearman_rho"] == pytest.approx(1 / 6)
    assert len(report["scores"]["busbice"][0]["null"]["auroc"]) == 5
    assert "5 shuffles cannot show p < 0.05" in to_markdown(res)
    assert paths["matrices"].stat().st_size > 0 and paths["null"].stat().st_size > 0


def test_anatomical_baseline_and_transmitter_signs() -> None:
    worm = Connectome.from_edges([("A", "B", 3.0), ("B", "A", 2.0), ("A", "C", 4.0, "electrical")], cells="ABC")
    names = map_names(("C", "B", "A"), worm.cells)  # atlas order differs from the connectome's
    w = direct_weights(worm, names)
    # atlas space [i, j] = weight j -> i; atlas index 0 = C, 1 = B, 2 = A
    assert w[1, 2] == 3.0 and w[2, 1] == 2.0 and w[0, 2] == 4.0 and w[2, 0] == 0.0
    signs = np.zeros((3, 3), np.int8)
    signs[1, 2] = -1  # A -> B predicted inhibitory
    signs[0, 2] = -1  # an electrical edge: not a chemical synapse, left alone
    signed, counts = signed_by_transmitters(worm, names, signs)
    assert direct_weights(signed, names)[1, 2] == -3.0
    assert direct_weights(signed, names)[0, 2] == 4.0
    assert counts["signed_by_data"] == 1 and counts["sign_flipped"] == 1


def test_real_atlas_small_budget() -> None:
    pytest.importorskip("wormneuroatlas")
    from worminator.connectome import load
    from worminator.validation.atlas_data import load_measured_atlas

    atlas = load_measured_atlas()
    assert atlas.dff.shape == (300, 300) and atlas.significant.sum() > 1000
    worm = load("celegans")
    res = validate_atlas(worm, atlas, ["busbice"], n_shuffles=2, seed=0)
    real = res.scores["busbice"][0]
    assert res.pairs.sum() > 20000 and res.pairs.any(axis=0).sum() > 150
    for k in ("sign_agreement", "spearman_rho", "auroc"):
        assert np.isfinite(real.stats[k]) and real.null[k].shape == (2,)
        assert real.p_shuffle[k] in (pytest.approx(1 / 3), pytest.approx(2 / 3), pytest.approx(1.0))
    assert res.scores["anatomy"][0].null["auroc"].shape == (2,)


def test_cli_validate_atlas_writes_the_report(tmp_path, capsys) -> None:
    pytest.importorskip("wormneuroatlas")
    out = tmp_path / "atlas"
    rc = main(["validate", "atlas", "--shuffles", "1", "--no-signs", "--no-progress", "--out", str(out)])
    assert rc == 0
    assert "report.md" in capsys.readouterr().out
    text = (out / "report.md").read_text()
    assert "Model `busbice`" in text and "Anatomical baselines" in text
    assert (out / "matrices.png").exists() and (out / "null.png").exists()


def test_cli_says_how_to_install_the_atlas_when_it_is_missing(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "wormneuroatlas", None)  # as if not installed: import fails
    rc = main(["validate", "atlas", "--shuffles", "1", "--no-progress", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "pip install 'worminator[atlas]'" in err and "Traceback" not in err


@pytest.mark.parametrize(("flags", "message"), [
    (["--model", "nosuch"], "--model: unknown neuron model 'nosuch'"),
    (["--shuffles", "-1"], "--shuffles must be >= 0"),
    (["--pulse-s", "0.5", "--window-s", "0.1"], "--window-s (0.1) must be at least --pulse-s (0.5)"),
    (["--q", "2"], "--q must lie between 0 and 1"),
    (["--dataset", "nosuchdataset"], "--dataset nosuchdataset:"),
    (["--shuffle-signed", "--no-signs"], "--shuffle-signed shuffles the transmitter-signed network"),
])
def test_cli_bad_flags_are_named(tmp_path, capsys, flags, message) -> None:
    rc = main(["validate", "atlas", "--no-progress", "--out", str(tmp_path / "x"), *flags])
    assert rc == 2
    assert message in capsys.readouterr().err


def test_diverging_model_state_is_scored_silent_and_reported() -> None:
    """hh at 1 ms steps (40x its 0.025 ms default) blows up (NaN) under strong drive: the pair
    is counted and reported, not NaN-poisoned, and the engine's non-finite guard
    (Simulation.stop_on_non_finite) does not stop the validation."""
    worm = Connectome.from_edges([("A", "B", 400.0), ("B", "C", 5.0), ("C", "A", 5.0)], cells="ABC", name="hot")
    protocol = Protocol(pulse_s=0.1, rate_hz=1000.0, window_s=0.2)
    net = compile_network(worm, "hh", readout=None, dt_s=1e-3)
    raw = simulate_responses(net, np.array([0]), protocol)
    assert not np.isfinite(raw).all()
    n = worm.n_cells
    dff = np.where(np.eye(n, dtype=bool), np.nan, 0.1)
    measured = ~np.eye(n, dtype=bool)
    atlas = MeasuredAtlas(worm.cells, dff, np.full((n, n), 0.01), measured, measured, 0.05, "synthetic")
    res = validate_atlas(worm, atlas, ["hh"], n_shuffles=0, protocol=protocol, dt_s={"hh": 1e-3})
    assert res.diverged["hh"]["hot"] >= 1
    assert np.isfinite(res.scores["hh"][0].stats["sign_agreement"])
    assert "diverged" in to_markdown(res)


def test_transmitter_signed_network_with_its_own_shuffles() -> None:
    worm = _random_worm()
    protocol = Protocol()
    atlas = _atlas_made_by(worm, protocol)
    n = worm.n_cells
    signs = np.where(np.random.default_rng(1).random((n, n)) < 0.5, -1, 1).astype(np.int8)
    res = validate_atlas(worm, atlas, ["busbice"], n_shuffles=2, protocol=protocol, signs=signs,
                         shuffle_signed=True)
    labels = [s.label for s in res.scores["busbice"]]
    assert labels == ["simulated, real network", "simulated, transmitter signs"]
    signed = res.scores["busbice"][1]
    assert signed.null["spearman_rho"].shape == (2,) and "auroc" in signed.p_shuffle
    assert res.scores["anatomy"][-1].null["auroc"].shape == (2,)
    assert "flipped" in res.sign_note
