"""The versions a run records: looked up once per process, a fresh dict per run."""

from __future__ import annotations

from importlib import metadata

from worminator.loop.runner import versions


def test_versions_are_the_installed_ones_and_each_call_a_new_dict():
    first = versions()
    assert first["numpy"] == metadata.version("numpy")
    assert first["numba"] == metadata.version("numba")
    assert "mujoco" not in first
    first["numpy"] = "edited by a caller"
    again = versions()
    assert again is not first
    assert again["numpy"] == metadata.version("numpy")
    assert set(versions("mujoco")) == set(first) | {"mujoco"}
