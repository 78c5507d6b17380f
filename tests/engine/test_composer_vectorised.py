"""The composed fused kernel's cell loops are vectorised by LLVM (packed double arithmetic).

The composer writes them branch-free for this (refractory and reset as selects, the fired
list compacted in a loop of its own, no per-division exception check); a branch put back in
the per-cell text would silently turn them scalar again. numba shows no machine code of a
kernel loaded from its cache, so the kernel is composed into an empty folder and compiled.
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
                                reason="looks for x86-64 packed double instructions")


def test_izhikevich_fused_kernel_uses_packed_double_arithmetic(tmp_path, monkeypatch):
    monkeypatch.setenv("WORMINATOR_KERNEL_DIR", str(tmp_path))
    monkeypatch.setattr(composer, "_MEMO", {})
    kernels = composer.compose(SPEC)
    assert kernels.path.parent == tmp_path  # a fresh file: compiled here, not loaded from a cache
    cells = ["a", "b", "c"]
    net = compile_network(Connectome(cells, np.array([0, 1]), np.array([1, 2]), np.array([2.0, 1.0])),
                          "izhikevich", readout=None)
    # the registered model keeps the kernels an earlier test composed: run the ones composed here
    monkeypatch.setattr(net.populations[0].model, "_kernels", kernels)
    sim = Simulation(net, 2)
    sim.stimulate("a", mode="inject", value=10.0, ticks=[0])
    sim.run(50, record=False)  # the fused kernel (run_range) compiles here
    asm = "\n".join(kernels.run_range.inspect_asm().values())
    # the step's ten multiplies as packed doubles (SSE2 mulpd / AVX vmulpd); the branchy cell
    # loop of before compiled to one vmulpd in the whole kernel, the vectorised one to 12 (AVX2)
    n_packed = len(re.findall(r"\bv?mulpd\b", asm))
    assert n_packed >= 8, f"run_range's cell loop is not vectorised ({n_packed} packed multiplies)"
