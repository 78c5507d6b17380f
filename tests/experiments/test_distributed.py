"""A sweep on a real local Ray with two workers gives exactly the in-process results."""

from __future__ import annotations

import pytest

from worminator.experiments.runner import run_experiment

pytestmark = pytest.mark.distributed


def test_ray_two_workers_equals_in_process(small_spec, tmp_path, same_outputs):
    pytest.importorskip("ray")
    import ray

    assert not ray.is_initialized()
    local = run_experiment(small_spec, tmp_path / "local")
    remote = run_experiment(small_spec, tmp_path / "ray", workers=2)
    assert not ray.is_initialized()  # the local Ray it started is shut down
    assert len(remote.ran) == len(local.ran) == 6
    same_outputs(tmp_path / "local", tmp_path / "ray")

