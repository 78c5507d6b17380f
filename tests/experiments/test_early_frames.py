"""The runner has each trajectory-panel figure's frame (axes, arena, titles, layout) made as the
runs start, and the figure's job after its runs uses it: the work left after a figure's last
run is its paths and its files only."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")


def test_the_runner_prepares_each_panel_figure_before_its_runs_and_uses_the_frame(small_spec, tmp_path,
                                                                                  monkeypatch):
    from worminator.experiments import runner
    from worminator.plots import experiments as PE
    from worminator.plots.worker import FigureWorker

    events = []
    real_prepare, real_run = PE.prepare_trajectory_panels, runner.execute_run

    def prepare(titles, arena, path_stem, **kwargs):
        events.append(("prepare", path_stem.name))
        return real_prepare(titles, arena, path_stem, **kwargs)

    def execute_run(spec, run):
        events.append(("run", run.condition))
        return real_run(spec, run)

    monkeypatch.setattr(PE, "prepare_trajectory_panels", prepare)
    monkeypatch.setattr(runner, "execute_run", execute_run)
    # drawn in this process (the same jobs as the worker's), so that the frames can be seen
    result = runner.run_experiment(small_spec, tmp_path / "x", figure_worker=FigureWorker(parallel=False))
    assert result.figures_during_runs == ["panels"]
    assert events[0] == ("prepare", "panels")  # before the first run
    assert [e for e in events if e[0] == "prepare"] == [("prepare", "panels")]
    assert not PE._FRAMES  # taken by the figure's job, not left over
    assert (tmp_path / "x" / "figures" / "panels.png").exists()
