"""Both compiled period loops (busbice's run_periods, the model contract's
run_contract_periods) write their trajectory rows through one helper, fused.write_row:
every column, observables and odometry included, equals the row step() records."""

from __future__ import annotations

import numpy as np
import pytest

from worminator.loop import ClosedLoop, LoopConfig, contract_periods, fused


@pytest.mark.parametrize("model", ["busbice", "lif"])
def test_compiled_rows_equal_stepping(model):
    # the chemotaxis map on the food plate: observed columns, touches, every action code
    # (busbice's motor programs; lif with the differential map: float motor sums, cast)
    cfg = LoopConfig(n_robots=40, duration_s=20.0, seed=5, model=model, arena="food-patch",
                     sensor_map="chemotaxis", motor_map="busbice" if model == "busbice" else "differential")
    fast, slow = ClosedLoop(cfg), ClosedLoop(cfg)
    slow.compiled_run = False
    a, b = fast.run(), slow.run()
    assert a.observed.shape[2] > 0
    for name in (*fused.OUT_COLUMNS, "observed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.equals(b)
    assert a.motor_left.dtype == np.int64
    assert (a.motor_left[~a.ticked] == 0).all()


def test_one_row_writer():
    # the contract loop has no row writer of its own
    assert contract_periods.write_row is fused.write_row
