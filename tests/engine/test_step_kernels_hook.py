"""Simulation picks lif's hand-written step() kernels by the model's declared
NeuronModel.step_kernels, not by isinstance(LIFModel)."""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from worminator.connectome import load
from worminator.engine import Simulation, compile_network
from worminator.models.base import NeuronModel
from worminator.models.lif import LIFModel


class RenamedLIF(LIFModel):
    name: ClassVar[str] = "lif-renamed"


class OwnStepLIF(LIFModel):
    """A lif variant that would change the step: it opts out of lif's hand-written kernels."""

    name: ClassVar[str] = "lif-own-step"
    step_kernels: ClassVar[str | None] = None


def _run(model) -> tuple[str, np.ndarray]:
    net = compile_network(load("celegans"), model, readout="auto")
    sim = Simulation(net, 2, seed=0)
    fire = np.zeros((2, net.n_cells), bool)
    fire[:, [net.index[c] for c in ("PLML", "PLMR")]] = True
    for _ in range(30):
        sim.step(fire)
    return sim._fast_path(1, [], []), sim.state.copy()


def test_step_kernels_are_declared():
    assert NeuronModel.step_kernels is None and LIFModel.step_kernels == "lif"


def test_lif_subclasses_follow_the_declaration():
    path, ref = _run(LIFModel())
    assert path == "lif"
    path, renamed = _run(RenamedLIF())
    assert path == "lif" and np.array_equal(renamed, ref)
    path, own = _run(OwnStepLIF())
    assert path == "general"  # the three-phase path runs the model's own step()
    assert np.allclose(own, ref, atol=1e-9)
