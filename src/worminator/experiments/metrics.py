"""Behaviour measured from trajectories: per-robot metrics and their summary over robots.

Speed is path length over duration: the path is the polyline through the poses at every
brain tick (5 Hz by default), exact for the straight and in-place segments of Busbice's
motor programs, a chord otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from worminator.loop.trajectory import ACTION_CODE, Trajectories


def path_length_m(traj: Trajectories) -> np.ndarray:
    """(n_robots,) metres travelled (from the arena start pose)."""
    x = np.vstack([np.full((1, traj.n_robots), traj.config.get("start_x_m", 0.0)), traj.x_m]) if traj.n_ticks else traj.x_m
    y = np.vstack([np.full((1, traj.n_robots), traj.config.get("start_y_m", 0.0)), traj.y_m]) if traj.n_ticks else traj.y_m
    return np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)).sum(axis=0)


def mean_speed_mps(traj: Trajectories) -> np.ndarray:
    """(n_robots,) path length / duration."""
    duration = float(traj.t_s[-1]) if traj.n_ticks else 0.0
    if duration <= 0:
        return np.zeros(traj.n_robots)
    return path_length_m(traj) / duration


def touch_onsets(traj: Trajectories) -> np.ndarray:
    """(n_robots,) barrier contacts: sensed touch after a sensed non-touch (or the start)."""
    sensed = traj.ticked
    touch = traj.touch
    counts = np.zeros(traj.n_robots, np.int64)
    for b in range(traj.n_robots):
        t = touch[sensed[:, b], b]
        counts[b] = int(t[0]) + int(np.sum(t[1:] & ~t[:-1])) if t.size else 0
    return counts


def reversals(traj: Trajectories) -> np.ndarray:
    """(n_robots,) motor programs that drove backward."""
    return (traj.action == ACTION_CODE["backward"]).sum(axis=0)


def per_robot(traj: Trajectories) -> dict[str, np.ndarray]:
    return {
        "mean_speed_mps": mean_speed_mps(traj),
        "path_length_m": path_length_m(traj),
        "touch_ticks": traj.touch.sum(axis=0),
        "barrier_contacts": touch_onsets(traj),
        "reversals": reversals(traj),
    }


def sem(values: np.ndarray) -> float:
    """Standard error of the mean (ddof=1); 0 for fewer than two values."""
    v = np.asarray(values, np.float64)
    return float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0


def summarize(traj: Trajectories) -> dict:
    """Mean speed with SEM over robots, touches, reversals: the run's headline numbers."""
    m = per_robot(traj)
    return {
        "robots": traj.n_robots,
        "duration_s": float(traj.t_s[-1]) if traj.n_ticks else 0.0,
        "mean_speed_mps": float(m["mean_speed_mps"].mean()),
        "mean_speed_sem_mps": sem(m["mean_speed_mps"]),
        "touch_ticks": int(m["touch_ticks"].sum()),
        "barrier_contacts": int(m["barrier_contacts"].sum()),
        "reversals": int(m["reversals"].sum()),
        "per_robot": {k: v.tolist() for k, v in m.items()},
    }
