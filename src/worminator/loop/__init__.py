"""The closed loop: a batch of robots in an arena, each driven by its own brain.

    loop = ClosedLoop(LoopConfig(n_robots=10, duration_s=600, seed=0))
    traj = loop.run()
"""

from worminator.loop.config import LoopConfig
from worminator.loop.runner import ClosedLoop, replay, versions
from worminator.loop.trajectory import ACTIONS, Trajectories

__all__ = ["ACTIONS", "ClosedLoop", "LoopConfig", "Trajectories", "replay", "versions"]
