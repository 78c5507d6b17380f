"""The simulator engine: compile a Connectome into a Network, run batched Simulations.

    net = compile_network(connectome, model="busbice")
    sim = Simulation(net, n_instances=1024, seed=0)
    sim.stimulate("nose-touch", ticks=range(50))
    sim.record("MDL*")
    rec = sim.run(300)
"""

from worminator.engine.electrodes import Record, Schedule, Stimulus
from worminator.engine.network import MotorReadout, Network, Population, compile_network
from worminator.engine.recording import Recording
from worminator.engine.simulation import Simulation, TickResult

__all__ = [
    "MotorReadout",
    "Network",
    "Population",
    "Record",
    "Recording",
    "Schedule",
    "Simulation",
    "Stimulus",
    "TickResult",
    "compile_network",
]
