"""Experiments: perturbations as values, specs, sweeps, behavioural metrics, reports."""
