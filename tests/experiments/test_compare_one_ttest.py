"""metrics.compare runs Welch's t-test once per pair: its t, p, df and CI come from one
scipy.stats.ttest_ind result (the analysis of the paper preset makes 64 comparisons)."""

from __future__ import annotations

import numpy as np
import pytest

stats = pytest.importorskip("scipy.stats")


def test_compare_runs_one_welch_test_with_the_same_numbers(monkeypatch):
    from worminator.experiments import metrics as M

    rng = np.random.default_rng(5)
    control, treated = rng.normal(0.09, 0.01, 10), rng.normal(0.07, 0.02, 10)
    calls = []
    real = stats.ttest_ind

    def counted(*args, **kwargs):
        calls.append(kwargs.get("equal_var"))
        return real(*args, **kwargs)

    monkeypatch.setattr(stats, "ttest_ind", counted)
    out = M.compare(control, treated, seed=1, n_boot=200)
    assert calls == [False]
    res = real(treated, control, equal_var=False)
    ci = res.confidence_interval(confidence_level=0.95)
    assert (out["welch_t"], out["welch_p"], out["welch_df"]) == (float(res.statistic), float(res.pvalue),
                                                                 float(res.df))
    assert (out["welch_ci_low"], out["welch_ci_high"]) == (float(ci.low), float(ci.high))
    assert M.welch_ci(control, treated) == (float(ci.low), float(ci.high), float(res.df))


def test_constant_groups_need_no_test():
    from worminator.experiments import metrics as M

    out = M.compare(np.full(5, 0.1), np.full(5, 0.3), seed=0, n_boot=100)
    assert np.isnan(out["welch_t"]) and np.isnan(out["welch_df"])
    assert out["welch_ci_low"] == out["welch_ci_high"] == pytest.approx(0.2)
