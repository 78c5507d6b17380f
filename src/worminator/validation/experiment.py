"""The in-silico stimulation experiment: stimulate each neuron, record every other.

As the atlas did optogenetically, each stimulated neuron gets a pulse train by electrode
(``fire`` electrodes: the neuron delivers its outgoing synapses at ``rate_hz`` for
``pulse_s``) and every cell is recorded. Every stimulated neuron is one instance of a
single batch, plus one control instance that nobody stimulates: B = n_stimulated + 1.
The response of cell i to the stimulation of j is the mean, over the response window
(pulse onset to ``window_s``), of i's primary state (busbice's accumulator, the membrane
potential of the others) in j's instance minus the same in the control instance. With
the same initial state in every instance the control is the exact counterfactual (the
atlas subtracts a pre-stimulus baseline because a real worm cannot be run twice).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from worminator.engine import Simulation
from worminator.engine.electrodes import Schedule
from worminator.errors import ConfigError

#: Most (ticks x instances x cells) state values held at once: the run is cut into chunks
#: of ticks that fit (the window mean is accumulated chunk by chunk).
CHUNK_VALUES = 4_000_000


@dataclass(frozen=True)
class Protocol:
    """The stimulation: a pulse train of ``pulse_s`` at ``rate_hz``, response averaged
    from pulse onset to ``window_s``. Times are simulated seconds of the network's clock.

    The atlas's light pulses were brief (sub-second) and its ΔF/F was averaged over a
    window of seconds, set by GCaMP6s and neuronal time constants of seconds; the models
    here have millisecond time constants, so the defaults scale the window to them.
    """

    pulse_s: float = 0.1
    rate_hz: float = 100.0
    window_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("pulse_s", "rate_hz", "window_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"stimulation protocol: {name} must be a positive number, got {v}")
        if self.window_s < self.pulse_s:
            raise ConfigError(f"stimulation protocol: window_s ({self.window_s}) must be at least "
                              f"pulse_s ({self.pulse_s})")

    def ticks(self, dt_s: float) -> tuple[np.ndarray, int]:
        """(fire ticks (k,) int64, ticks to run) on a clock of ``dt_s`` seconds per tick."""
        n_ticks = max(1, int(round(self.window_s / dt_s)))
        pulse_ticks = max(1, int(round(self.pulse_s / dt_s)))
        period = max(1, int(round(1.0 / (self.rate_hz * dt_s))))
        return np.arange(0, min(pulse_ticks, n_ticks), period, dtype=np.int64), n_ticks

    def to_dict(self) -> dict:
        return asdict(self)


def stimulation_schedule(stimulated: np.ndarray, fire_ticks: np.ndarray) -> Schedule:
    """Instance k fires cell ``stimulated[k]`` at each of ``fire_ticks``; time-major order."""
    s = stimulated.size
    tick = np.repeat(fire_ticks, s)
    cell = np.tile(stimulated.astype(np.int64), fire_ticks.size)
    inst = np.tile(np.arange(s, dtype=np.int64), fire_ticks.size)
    return Schedule(tick, cell, inst)


def simulate_responses(network, stimulated: np.ndarray, protocol: Protocol, *,
                       recorded: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """(n_recorded, n_stimulated) float64: response of recorded cell [r] to stimulating [k].

    network: a compiled Network (readout None: a motor readout that resets muscles would
    change their state). stimulated: (S,) cell indices. recorded: (R,) cell indices
    (default every cell; recording costs more than the tick, so record only what is used).
    """
    stimulated = np.asarray(stimulated, dtype=np.int64)
    if stimulated.size == 0:
        raise ConfigError("no neuron to stimulate: none of the atlas's stimulated neurons is in the connectome")
    fire_ticks, n_ticks = protocol.ticks(network.dt_s)
    n_inst = stimulated.size + 1
    sim = Simulation(network, n_inst, seed=seed)
    # a diverged instance (NaN / inf) is no measurable response: validate_atlas counts and
    # reports those pairs rather than stopping a run over 100 shuffled networks
    sim.stop_on_non_finite = False
    recorded = np.arange(network.n_cells) if recorded is None else np.asarray(recorded, dtype=np.int64)
    # the engine records its electrodes' cells sorted and once each
    kept, back = np.unique(recorded, return_inverse=True)
    sim.record([network.cells[i] for i in kept])
    schedule = stimulation_schedule(stimulated, fire_ticks)
    chunk = max(1, CHUNK_VALUES // (n_inst * max(1, kept.size)))
    total = np.zeros((n_inst, kept.size))
    done = 0
    while done < n_ticks:
        step = min(chunk, n_ticks - done)
        rec = sim.run(step, schedule, record=False)
        total += rec.state.sum(axis=0, dtype=np.float64)
        done += step
    mean = total / n_ticks
    return (mean[:-1] - mean[-1]).T[back]


__all__ = ["CHUNK_VALUES", "Protocol", "simulate_responses", "stimulation_schedule"]
