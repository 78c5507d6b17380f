"""kinematics.unowned: a view holding no reference reads and writes its array's own data
(same shape, strides and dtype, slices of it too), so the act kernels that pass such views
of the arena and the motor programs to their per-robot callees compute what they did."""

from __future__ import annotations

import numpy as np
from numba import njit

from worminator.body.kinematics import unowned


@njit
def _through_view(a, b):
    v = unowned(a)
    w = unowned(b)
    total = 0.0
    for i in range(v.shape[0]):
        for j in range(v.shape[1]):
            total += v[i, j] * (i + 1)
    w[1] = total  # writes reach b's data
    e = v[:0]  # an empty slice of the view, as act_kernel's no_circles
    return total, e.shape[0], v.shape[0], v.shape[1], v.strides[0], v.strides[1]


def test_unowned_view_is_the_array():
    a = np.arange(12.0).reshape(4, 3)
    a.setflags(write=False)  # the arena's arrays are read-only
    b = np.zeros(3)
    total, empty, n0, n1, s0, s1 = _through_view(a, b)
    want = float(sum(a[i].sum() * (i + 1) for i in range(4)))
    assert total == want and b[1] == want and empty == 0
    assert (n0, n1, s0, s1) == (4, 3, *a.strides)
    t = np.asfortranarray(np.arange(6.0).reshape(2, 3))[:, ::2]  # strided
    assert _through_view(t, b)[0] == float(t[0].sum() + 2 * t[1].sum())
