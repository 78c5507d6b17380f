"""The composed row kernel keeps a cell's held value without masked stores.

Keeping an old value as ``x[i] = new if c else x[i]`` (a Python conditional, or a select
whose kept side is the value just loaded from the same place) is if-converted by LLVM into
``vmaskmovpd`` / ``vpmaskmovq``, microcoded and slow on AMD Zen; the composer reads the
cells' own state from one row buffer and writes it to another, through ``_select`` (one
LLVM select). numba shows no machine code of a kernel loaded from its cache, so the kernel
is composed into an empty folder and compiled.
"""

from __future__ import annotations

import platform
import re

import numpy as np
import pytest

from worminator.connectome.types import Connectome
from worminator.engine import Simulation, compile_network, composer
from worminator.models.izhikevich import SPEC

pytestmark = pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                                reason="looks for x86-64 instructions")


def test_izhikevich_fused_kernel_has_no_masked_stores(tmp_path, monkeypatch):
    monkeypatch.setenv("WORMINATOR_KERNEL_DIR", str(tmp_path))
    monkeypatch.setattr(composer, "_MEMO", {})
    kernels = composer.compose(SPEC)
    assert kernels.path.parent == tmp_path
    net = compile_network(Connectome(["a", "b", "c"], np.array([0, 1]), np.array([1, 2]), np.array([2.0, 1.0])),
                          "izhikevich", readout=None)
    # the registered model keeps the kernels an earlier test composed: run the ones composed here
    monkeypatch.setattr(net.populations[0].model, "_kernels", kernels)
    sim = Simulation(net, 2)
    sim.stimulate("a", mode="inject", value=10.0, ticks=[0])
    sim.run(50, record=False)
    asm = "\n".join(kernels.run_range.inspect_asm().values())
    masked = re.findall(r"\bv(?:p)?maskmov[dq]|\bvmaskmovp[sd]\b", asm)
    assert not masked, f"run_range keeps values with masked stores: {sorted(set(masked))}"
    assert len(re.findall(r"\bv?mulpd\b", asm)) >= 8  # and its cell loops are still vectorised


def test_select_is_a_conditional_of_both_values():
    from numba import njit

    @njit
    def pick(c, a, b):
        return composer.select(c, a, b)

    assert pick(True, 1.5, 2.5) == 1.5 and pick(False, 1.5, 2.5) == 2.5
    assert pick(True, 3, 4) == 3 and pick(False, 3, 4) == 4
    assert pick(False, 1, 2.5) == 2.5  # unified to float64
