"""Behaviour measured from trajectories: per-robot metrics and their summary over robots.

Speed is path length over duration: the path is the polyline through the poses at every
brain tick (5 Hz by default), exact for the straight and in-place segments of Busbice's
motor programs, a chord otherwise.
"""

from __future__ import annotations

import math
import warnings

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


def mean_odom_speed_mps(traj: Trajectories) -> np.ndarray:
    """(n_robots,) the wheel odometry's path length / duration: the speed a robot's own
    /odom reports (it keeps counting against a wall); NaN where odometry was not recorded."""
    duration = float(traj.t_s[-1]) if traj.n_ticks else 0.0
    if duration <= 0:
        return np.zeros(traj.n_robots)
    x0 = np.full((1, traj.n_robots), traj.config.get("start_x_m", 0.0))
    y0 = np.full((1, traj.n_robots), traj.config.get("start_y_m", 0.0))
    x, y = np.vstack([x0, traj.x_odom_m]), np.vstack([y0, traj.y_odom_m])
    return np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)).sum(axis=0) / duration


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
    """Mean speed with SEM over robots (from the true pose, and from the wheel odometry:
    ``mean_odom_speed_mps``, None where not recorded), touches, reversals: the run's
    headline numbers."""
    m = per_robot(traj)
    odom = mean_odom_speed_mps(traj)
    recorded = bool(np.isfinite(odom).all())
    return {
        "robots": traj.n_robots,
        "duration_s": float(traj.t_s[-1]) if traj.n_ticks else 0.0,
        "mean_speed_mps": float(m["mean_speed_mps"].mean()),
        "mean_speed_sem_mps": sem(m["mean_speed_mps"]),
        "mean_odom_speed_mps": float(odom.mean()) if recorded else None,
        "mean_odom_speed_sem_mps": sem(odom) if recorded else None,
        "touch_ticks": int(m["touch_ticks"].sum()),
        "barrier_contacts": int(m["barrier_contacts"].sum()),
        "reversals": int(m["reversals"].sum()),
        "per_robot": {k: v.tolist() for k, v in m.items()},
    }


# -- behaviour beyond speed ---------------------------------------------------------------
# Every function below takes a Trajectories and returns one value per robot, (n_robots,),
# unless it says otherwise. Positions are those at the end of each brain tick, preceded by
# the arena's start pose.


def _positions(traj: Trajectories) -> tuple[np.ndarray, np.ndarray]:
    """(n_ticks + 1, n_robots) x and y, the start pose first."""
    x0 = np.full((1, traj.n_robots), traj.config.get("start_x_m", 0.0))
    y0 = np.full((1, traj.n_robots), traj.config.get("start_y_m", 0.0))
    return np.vstack([x0, traj.x_m]), np.vstack([y0, traj.y_m])


def _touch_onset_ticks(traj: Trajectories, b: int) -> np.ndarray:
    """Tick indices where robot b's sensed touch begins (as :func:`touch_onsets` counts)."""
    sensed = np.flatnonzero(traj.ticked[:, b])
    t = traj.touch[sensed, b]
    if not t.size:
        return sensed[:0]
    onset = np.empty(t.size, bool)
    onset[0] = t[0]
    onset[1:] = t[1:] & ~t[:-1]
    return sensed[onset]


def contact_reversals(traj: Trajectories, window_s: float = 2.0) -> np.ndarray:
    """(n_robots,) barrier contacts followed by a backward program within ``window_s``.

    A contact is a touch onset (:func:`touch_onsets`); it counts as reversed when a
    ``backward`` program starts at the contact's tick or at a tick up to ``window_s``
    later (Busbice's programs last 0.5-1.3 s, so 2 s covers the first one or two answers).
    """
    out = np.zeros(traj.n_robots, np.int64)
    backward = traj.action == ACTION_CODE["backward"]
    for b in range(traj.n_robots):
        onsets = _touch_onset_ticks(traj, b)
        if not onsets.size:
            continue
        ends = np.searchsorted(traj.t_s, traj.t_s[onsets] + window_s + 1e-9, side="right")
        csum = np.concatenate([[0], np.cumsum(backward[:, b])])
        out[b] = int(np.sum(csum[ends] - csum[onsets] > 0))
    return out


def contact_reversal_fraction(traj: Trajectories, window_s: float = 2.0) -> np.ndarray:
    """(n_robots,) contacts followed by a reversal / contacts (NaN for no contact)."""
    contacts = touch_onsets(traj).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(contacts > 0, contact_reversals(traj, window_s) / contacts, np.nan)


def coverage_cells(traj: Trajectories, grid_m: float = 0.5) -> np.ndarray:
    """(n_robots,) square grid cells (side ``grid_m``) the path passed through.

    The path between ticks is sampled at most ``grid_m / 4`` apart, so a cell crossed
    between two ticks counts; the cells are anchored at (0, 0).
    """
    if grid_m <= 0:
        raise ValueError("grid_m must be positive")
    x, y = _positions(traj)
    n_robots = traj.n_robots
    if not n_robots:
        return np.zeros(0, np.int64)
    # every robot's segments in one flat array, robot after robot ((n_ticks, n_robots) -> .T):
    # the same sample points as sampling each robot on its own, and one sort for all robots
    # instead of one np.unique(axis=0) each (a sort of row views, most of this function's time)
    x0, y0 = x[:-1].T.ravel(), y[:-1].T.ravel()
    dx, dy = np.diff(x, axis=0).T.ravel(), np.diff(y, axis=0).T.ravel()
    n = np.maximum(1, np.ceil(np.hypot(dx, dy) / (grid_m / 4.0)).astype(np.int64))
    seg = np.repeat(np.arange(dx.size), n)
    frac = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    px = np.concatenate([x0[seg] + frac * dx[seg], x[-1]])  # and each robot's last position
    py = np.concatenate([y0[seg] + frac * dy[seg], y[-1]])
    robot = np.concatenate([seg // max(x.shape[0] - 1, 1), np.arange(n_robots)])
    cx = np.floor(px / grid_m).astype(np.int64)
    cy = np.floor(py / grid_m).astype(np.int64)
    # (robot, cell x, cell y) as one int64 key; distinct keys per robot are its cells
    cx -= cx.min()
    cy -= cy.min()
    width, height = int(cx.max()) + 1, int(cy.max()) + 1
    if n_robots * width * height < 2**62:
        keys = np.unique((robot * width + cx) * height + cy)
        return np.bincount(keys // (width * height), minlength=n_robots).astype(np.int64)
    order = np.lexsort((cy, cx, robot))  # a path too wide for one key (never in an arena)
    r, cx, cy = robot[order], cx[order], cy[order]
    first = np.ones(r.size, bool)
    first[1:] = (r[1:] != r[:-1]) | (cx[1:] != cx[:-1]) | (cy[1:] != cy[:-1])
    return np.bincount(r[first], minlength=n_robots).astype(np.int64)


def coverage_m2(traj: Trajectories, grid_m: float = 0.5) -> np.ndarray:
    """(n_robots,) area covered: :func:`coverage_cells` x grid_m**2."""
    return coverage_cells(traj, grid_m) * grid_m * grid_m


def radius_m(traj: Trajectories, center_m: tuple[float, float] | None = None) -> np.ndarray:
    """(n_ticks, n_robots) distance from ``center_m`` (default: the start position)."""
    cx, cy = center_m if center_m is not None else (traj.config.get("start_x_m", 0.0), traj.config.get("start_y_m", 0.0))
    return np.hypot(traj.x_m - cx, traj.y_m - cy)


def radial_occupancy(traj: Trajectories, bin_m: float = 0.5, max_radius_m: float | None = None,
                     center_m: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fraction of ticks each robot spent in each ring of width ``bin_m`` around the centre.

    Returns (edges_m (n_bins + 1,), occupancy (n_robots, n_bins)); each row sums to 1 (0 for
    a run without ticks). max_radius_m: outer edge (default: the farthest point reached,
    rounded up to a bin); farther points fall in the last bin.
    """
    r = radius_m(traj, center_m)
    top = max_radius_m if max_radius_m is not None else float(r.max()) if r.size else bin_m
    n_bins = max(1, int(math.ceil(top / bin_m - 1e-9)))
    edges = np.arange(n_bins + 1) * bin_m
    idx = np.minimum((r / bin_m).astype(np.int64), n_bins - 1)
    occ = np.zeros((traj.n_robots, n_bins))
    for b in range(traj.n_robots):
        occ[b] = np.bincount(idx[:, b], minlength=n_bins)[:n_bins]
    if traj.n_ticks:
        occ /= traj.n_ticks
    return edges, occ


def turning_rad_per_m(traj: Trajectories) -> np.ndarray:
    """(n_robots,) tortuosity: total absolute heading change per metre travelled.

    0 for a straight path; in-place rotations count fully (Busbice's rotate programs), so a
    robot that mostly spins scores high. NaN for a robot that never moved.
    """
    h = traj.heading_rad
    if "start_heading_rad" in traj.config:  # else the turn before the first tick is not seen
        h = np.vstack([np.full((1, traj.n_robots), traj.config["start_heading_rad"]), h])
    dh = np.abs((np.diff(h, axis=0) + math.pi) % (2 * math.pi) - math.pi).sum(axis=0)
    length = path_length_m(traj)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0, dh / length, np.nan)


def straightness(traj: Trajectories) -> np.ndarray:
    """(n_robots,) net displacement / path length, in [0, 1] (Batschelet's straightness
    index; 1 for a straight line, near 0 for a tortuous path). NaN if it never moved."""
    x, y = _positions(traj)
    disp = np.hypot(x[-1] - x[0], y[-1] - y[0])
    length = path_length_m(traj)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0, disp / length, np.nan)


def moving_fraction(traj: Trajectories, moving_mps: float = 0.01) -> np.ndarray:
    """(n_robots,) fraction of brain ticks over which the robot moved faster than
    ``moving_mps`` on average (displacement in the tick / tick length)."""
    if not traj.n_ticks:
        return np.zeros(traj.n_robots)
    x, y = _positions(traj)
    dt = np.diff(np.concatenate([[0.0], traj.t_s]))[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)) / dt
    return (speed > moving_mps).mean(axis=0)


#: behaviour() keys, with units, in table order.
BEHAVIOUR_METRICS = {
    "mean_speed_mps": "mean speed (m/s)",
    "path_length_m": "path length (m)",
    "barrier_contacts": "barrier contacts",
    "contact_reversals": "contacts followed by a reversal",
    "contact_reversal_fraction": "fraction of contacts followed by a reversal",
    "reversals": "backward programs",
    "touch_fraction": "fraction of ticks touching",
    "coverage_m2": "area covered (m^2)",
    "mean_radius_m": "mean distance from the start (m)",
    "max_radius_m": "farthest distance from the start (m)",
    "turning_rad_per_m": "heading change per metre (rad/m)",
    "straightness": "straightness (displacement / path length)",
    "moving_fraction": "fraction of time moving",
}


def behaviour(traj: Trajectories, *, reversal_window_s: float = 2.0, grid_m: float = 0.5,
              moving_mps: float = 0.01) -> dict[str, np.ndarray]:
    """Every per-robot measure of :data:`BEHAVIOUR_METRICS`: name -> (n_robots,) array."""
    r = radius_m(traj)
    n = max(traj.n_ticks, 1)
    return {
        "mean_speed_mps": mean_speed_mps(traj),
        "path_length_m": path_length_m(traj),
        "barrier_contacts": touch_onsets(traj),
        "contact_reversals": contact_reversals(traj, reversal_window_s),
        "contact_reversal_fraction": contact_reversal_fraction(traj, reversal_window_s),
        "reversals": reversals(traj),
        "touch_fraction": traj.touch.sum(axis=0) / n,
        "coverage_m2": coverage_m2(traj, grid_m),
        "mean_radius_m": r.mean(axis=0) if traj.n_ticks else np.zeros(traj.n_robots),
        "max_radius_m": r.max(axis=0) if traj.n_ticks else np.zeros(traj.n_robots),
        "turning_rad_per_m": turning_rad_per_m(traj),
        "straightness": straightness(traj),
        "moving_fraction": moving_fraction(traj, moving_mps),
    }


# -- comparing conditions -----------------------------------------------------------------
def hedges_g(control: np.ndarray, treated: np.ndarray) -> float:
    """Hedges' g of treated - control: Cohen's d (pooled SD, ddof=1) times the small-sample
    correction 1 - 3 / (4 (n1 + n2) - 9). NaN when the pooled SD is 0 or a group has < 2."""
    a, b = np.asarray(control, np.float64), np.asarray(treated, np.float64)
    n1, n2 = a.size, b.size
    if n1 < 2 or n2 < 2:
        return float("nan")
    pooled = math.sqrt(((n1 - 1) * a.var(ddof=1) + (n2 - 1) * b.var(ddof=1)) / (n1 + n2 - 2))
    if pooled == 0:
        return float("nan")
    return float((b.mean() - a.mean()) / pooled * (1.0 - 3.0 / (4.0 * (n1 + n2) - 9.0)))


def _mean_difference(treated, control, axis=-1):
    """mean(treated) - mean(control) along ``axis`` (vectorized, as scipy.stats.bootstrap calls it)."""
    return np.mean(treated, axis=axis) - np.mean(control, axis=axis)


def bootstrap_ci(control: np.ndarray, treated: np.ndarray, *, seed: int, n_boot: int = 10000,
                 confidence: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap CI of mean(treated) - mean(control), each group resampled with
    replacement on its own (``scipy.stats.bootstrap``, unpaired); seeded, so the same inputs
    and seed give the same interval. NaN when a group has fewer than 2 values (nothing to
    resample); the point interval when both groups are constant."""
    from scipy import stats

    a, b = np.asarray(control, np.float64), np.asarray(treated, np.float64)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    with warnings.catch_warnings():  # constant groups: scipy warns of a degenerate distribution
        warnings.simplefilter("ignore", RuntimeWarning)  # DegenerateDataWarning is one
        res = stats.bootstrap((b, a), _mean_difference, n_resamples=int(n_boot), confidence_level=confidence,
                              method="percentile", vectorized=True, rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def welch_ci(control: np.ndarray, treated: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Welch's CI of mean(treated) - mean(control) and its Welch-Satterthwaite df
    (``scipy.stats.ttest_ind(..., equal_var=False).confidence_interval``). NaN when a group
    has fewer than 2 values; the point interval (df NaN) when both groups are constant."""
    return _welch(np.asarray(control, np.float64), np.asarray(treated, np.float64), confidence)[1:]


def _welch(a: np.ndarray, b: np.ndarray, confidence: float):
    """(the ttest_ind result or None, CI low, CI high, df) of :func:`welch_ci`: one t-test
    gives both the CI and :func:`compare`'s t and p."""
    from scipy import stats

    if a.size < 2 or b.size < 2:
        return None, float("nan"), float("nan"), float("nan")
    if a.var() == 0 and b.var() == 0:  # no spread: the difference is known exactly
        diff = float(b.mean() - a.mean())
        return None, diff, diff, float("nan")
    res = stats.ttest_ind(b, a, equal_var=False)
    ci = res.confidence_interval(confidence_level=confidence)
    return res, float(ci.low), float(ci.high), float(res.df)


def compare(control: np.ndarray, treated: np.ndarray, *, seed: int = 0, n_boot: int = 10000,
            confidence: float = 0.95) -> dict[str, float]:
    """treated vs control: difference of means, Welch's t, Mann-Whitney U, Hedges' g, CIs.

    NaN values (e.g. the reversal fraction of a robot without contacts) are left out.
    Welch's t is NaN when both groups are constant; Mann-Whitney U (two-sided, with the
    tie correction) is then 1 for equal groups and small for separated ones.
    """
    from scipy import stats

    a = np.asarray(control, np.float64)
    b = np.asarray(treated, np.float64)
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    out = {"n_control": int(a.size), "n": int(b.size),
           "mean_control": float(a.mean()) if a.size else float("nan"),
           "mean": float(b.mean()) if b.size else float("nan")}
    out["difference"] = out["mean"] - out["mean_control"]
    out["welch_t"] = out["welch_p"] = out["welch_df"] = float("nan")
    out["mannwhitney_u"] = out["mannwhitney_p"] = float("nan")
    with warnings.catch_warnings():  # near-constant groups: scipy warns, the numbers stand
        warnings.simplefilter("ignore", RuntimeWarning)
        if a.size >= 2 and b.size >= 2:
            res, lo, hi, df = _welch(a, b, confidence)
            out["welch_df"] = df
            if res is not None:  # a spread to test
                out["welch_t"], out["welch_p"] = float(res.statistic), float(res.pvalue)
            out["welch_ci_low"], out["welch_ci_high"] = lo, hi
        else:
            out["welch_ci_low"] = out["welch_ci_high"] = float("nan")
        if a.size and b.size:
            res = stats.mannwhitneyu(b, a, alternative="two-sided")
            out["mannwhitney_u"], out["mannwhitney_p"] = float(res.statistic), float(res.pvalue)
    out["hedges_g"] = hedges_g(a, b)
    out["bootstrap_ci_low"], out["bootstrap_ci_high"] = bootstrap_ci(a, b, seed=seed, n_boot=n_boot,
                                                                     confidence=confidence)
    return out
