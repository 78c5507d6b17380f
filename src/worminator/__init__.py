"""Worminator: connectome-driven robotics.

A connectome (any weighted directed graph) becomes a batched simulated nervous system with
virtual electrodes; sensors of a body feed sensory cells, motor cells drive the body.

Data flows one way::

    connectome file / dataset -> Connectome -> compiled Network -> Simulation (batched)
    body (arena, robot, scanner) -> sensor map -> electrodes -> motor map -> physics
"""

from worminator.errors import WorminatorError

__version__ = "0.1.0"

__all__ = ["WorminatorError", "__version__"]
