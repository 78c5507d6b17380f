"""The motor readout's semantics come from the model's declared attribute
(NeuronModel.readout_state), not its name: a renamed busbice subclass reads as busbice."""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from worminator.connectome import load
from worminator.engine import Simulation, compile_network
from worminator.models.busbice import BusbiceModel


class RenamedBusbice(BusbiceModel):
    """busbice under another name, nothing else changed."""

    name: ClassVar[str] = "busbice-renamed"


def test_renamed_busbice_reads_muscles_as_busbice():
    """Same readout (muscle state, reset) and the same motor output tick for tick."""
    worm = load("celegans")
    ref = compile_network(worm, "busbice", readout="auto")
    renamed = compile_network(worm, RenamedBusbice(), readout="auto")
    assert ref.readout.variable == "state" and ref.readout.reset
    assert (renamed.readout.variable, renamed.readout.reset, renamed.readout.name) == (
        ref.readout.variable, ref.readout.reset, ref.readout.name)
    fire = np.zeros((1, ref.n_cells), bool)
    fire[0, [ref.index[c] for c in ("PLML", "PLMR", "AVBL", "AVBR")]] = True
    a, b = Simulation(ref, 1, seed=0), Simulation(renamed, 1, seed=0)
    for _ in range(40):
        ra, rb = a.step(fire), b.step(fire)
        assert np.array_equal(ra.motor_left, rb.motor_left) and np.array_equal(ra.motor_right, rb.motor_right)
    assert np.array_equal(a.state, b.state)


def test_readout_state_is_declared_by_busbice_only():
    from worminator.models import get_model
    from worminator.models.base import NeuronModel

    assert BusbiceModel.readout_state is True
    assert NeuronModel.readout_state is False
    assert get_model("lif").readout_state is False
