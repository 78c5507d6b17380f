"""Two body helpers merged or narrowed this session: the motor map's mask check is
``inputs.bool_mask`` (one scalar broadcast and shape check, the argument named in the
error), and the act module ``motor_compose`` generates for a motor law imports only the
names its copied kernels read (it copied every global of world and mujoco_world before)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from worminator.body import motor_compose
from worminator.body.inputs import bool_mask
from worminator.body.motor_map import MotorLaw, _mask
from worminator.errors import ConfigError


def test_bool_mask_names_the_argument_and_broadcasts():
    a = np.array([True, False, True])
    assert bool_mask(a, 3) is a  # contiguous bool: uncopied
    assert bool_mask(True, 2).tolist() == [True, True]
    assert bool_mask([1, 0], 2).dtype == np.bool_
    with pytest.raises(ConfigError, match=r"^mask must have shape \(3,\), got \(2,\)$"):
        bool_mask([True, False], 3)
    with pytest.raises(ConfigError, match=r"^food_tick must have shape \(3,\), got \(2, 2\)$"):
        bool_mask(np.ones((2, 2), bool), 3, "food_tick")


def test_motor_map_mask_is_bool_mask_with_a_default():
    assert _mask(None, 3, "food_tick", False).tolist() == [False] * 3
    assert _mask(None, 2, "mask", True).tolist() == [True, True]
    assert _mask(False, 2, "mask", True).tolist() == [False, False]
    a = np.array([False, True])
    assert _mask(a, 2, "mask", True) is a
    with pytest.raises(ConfigError, match=r"^food_tick must have shape \(2,\), got \(3,\)$"):
        _mask([1, 0, 1], 2, "food_tick", False)


@njit(cache=True)
def _probe_command(left, right, p):
    return 0.0, 0.0


def test_generated_act_module_imports_only_what_its_kernels_read():
    from worminator.body import world

    law = MotorLaw(name="imports_probe", description="probe", command=_probe_command,
                   bind=lambda o, r: np.zeros(0), options={}, option_units={})
    src = motor_compose.generate_source(law)
    assert "globals().update" not in src and "_mujoco_world" not in src
    imports = [line for line in src.splitlines() if line.startswith("from worminator.body.world import ")]
    assert len(imports) == 1
    names = imports[0].split(" import ", 1)[1].split(", ")
    assert "start_noisy_program" not in names  # the head's law-aware one is the kernels'
    assert {"drive", "drive_pair", "next_piece", "store_pose"} <= set(names)
    assert all(n in world.act_kernel.py_func.__code__.co_names and hasattr(world, n) for n in names)
