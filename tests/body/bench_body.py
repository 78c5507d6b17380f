"""Micro-benchmark of the body per closed-loop tick (not a test; pytest does not collect it).

    python tests/body/bench_body.py

Times ``World.sense`` + ``World.act`` (sensing, motor program, physics) per tick at 1 and
1024 robots, the brain replaced by a table of random muscle sums (every program kind, ramps
and wall contacts included). CPU time of this process (``time.process_time``), best of
several repeats, so other load on the machine inflates it less.
"""

from __future__ import annotations

import time

import numpy as np

from worminator.body import World


def per_tick_us(world: World, left: np.ndarray, right: np.ndarray, ticks: int, reps: int = 5) -> float:
    k = 0

    def tick():
        nonlocal k
        ticked = ~world.busy
        world.sense(ticked)
        world.act(left[k % left.shape[0]], right[k % left.shape[0]], ticked, 0.2)
        k += 1

    for _ in range(min(ticks, 200)):  # compile, spread the robots out
        tick()
    best = float("inf")
    for _ in range(reps):
        t = time.process_time()
        for _ in range(ticks):
            tick()
        best = min(best, (time.process_time() - t) / ticks)
    return best * 1e6


def main() -> None:
    rng = np.random.default_rng(0)
    print(f"{'motor map':<13}{'robot':<19}{'n':>6}{'us/tick':>10}{'ns/robot':>10}")
    for motor in ("busbice", "differential"):
        for robot in ("turtlebot3_burger", "kobuki"):
            for n, ticks in ((1, 5000), (1024, 200)):
                lr = rng.integers(-200, 200, (2, 64, n)).astype(np.float64)
                w = World(n, robot=robot, motor_map=motor, seed=1)
                us = per_tick_us(w, lr[0], lr[1], ticks)
                print(f"{motor:<13}{robot:<19}{n:>6}{us:>10.1f}{us * 1e3 / n:>10.0f}")
    w = World(1, seed=1)
    lr = rng.integers(-200, 200, (2, 64, 1)).astype(np.float64)
    t = time.process_time()
    for k in range(18000):  # one robot, one hour at 5 Hz
        ticked = ~w.busy
        w.sense(ticked)
        w.act(lr[0, k % 64], lr[1, k % 64], ticked, 0.2)
    print(f"one robot, one hour at 5 Hz (18000 ticks): {time.process_time() - t:.3f} s of body time")


if __name__ == "__main__":
    main()
