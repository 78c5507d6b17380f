"""The analysis writes results.json and report.md while the figure worker still draws (the
report names the figures' files, known in advance), then waits for the figures: after the
last run the report's writing is off the critical path."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")


class _Recording:
    """A FigureWorker drawing in this process that notes, when its figures are awaited,
    whether the report was written by then."""

    def __init__(self, out) -> None:
        from worminator.plots.worker import FigureWorker

        self.out, self.worker, self.report_written = out, FigureWorker(parallel=False), []

    def render(self, jobs):
        done = self.worker.render(jobs)
        outer = self

        class Awaited:
            def result(self):
                outer.report_written.append((outer.out / "report.md").exists())
                return done.result()

        return Awaited()


def test_report_is_written_before_the_figures_are_awaited_and_names_their_files(small_spec, tmp_path):
    from worminator.experiments.analysis import analyse_experiment
    from worminator.experiments.runner import run_experiment

    out = tmp_path / "x"
    run_experiment(small_spec, out, analyse=False)
    worker = _Recording(out)
    results = analyse_experiment(small_spec, out, figure_worker=worker)
    assert worker.report_written == [True]
    report = (out / "report.md").read_text()
    for name, paths in results["figures"].items():
        assert f"figures/{name}.png" in report
        assert paths == [str(out / "figures" / f"{name}{ext}") for ext in (".png", ".svg")]
        assert all((out / "figures" / f"{name}{ext}").exists() for ext in (".png", ".svg"))
