"""Experiments: perturbations as values, specs, sweeps, behavioural metrics, reports.

    from worminator.experiments import Ablate, WeightNoise, load_spec, run_experiment

    spec = load_spec("paper")                       # or a TOML file
    result = run_experiment(spec, "results/paper")  # runs, tables, figures, report.md
"""

from worminator.experiments.perturbations import (
    Ablate,
    Compose,
    Lesion,
    Perturbation,
    ScaleWeights,
    WeightNoise,
    compose,
)
from worminator.experiments.runner import ExperimentResult, execute_run, run_experiment
from worminator.experiments.spec import (
    Condition,
    ExperimentSpec,
    RunSpec,
    load_preset,
    load_spec,
    run_seed,
)

__all__ = [
    "Ablate",
    "Compose",
    "Condition",
    "ExperimentResult",
    "ExperimentSpec",
    "Lesion",
    "Perturbation",
    "RunSpec",
    "ScaleWeights",
    "WeightNoise",
    "compose",
    "execute_run",
    "load_preset",
    "load_spec",
    "run_experiment",
    "run_seed",
]
