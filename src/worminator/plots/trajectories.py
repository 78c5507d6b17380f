"""Robot trajectories inside the drawn arena, like the paper's Figure 2 panels."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def draw_arena(ax, arena) -> None:
    """Walls and obstacles to scale: circles as rings, segments as lines."""
    from matplotlib.patches import Circle

    for cx, cy, r in np.asarray(arena.circles).reshape(-1, 3):
        ax.add_patch(Circle((cx, cy), r, fill=False, lw=2.0, color="0.25"))
    for ax_, ay, bx, by in np.asarray(arena.segments).reshape(-1, 4):
        ax.plot([ax_, bx], [ay, by], color="0.25", lw=2.0)
    x0, y0, x1, y1 = arena.bounds_m()
    pad = 0.03 * max(x1 - x0, y1 - y0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")


def draw_trajectories(ax, traj, arena, title: str | None = None) -> None:
    """All robots' paths (one colour each), start marked, touches as dots."""
    draw_arena(ax, arena)
    cmap = _pyplot().get_cmap("tab10")
    for b in range(traj.n_robots):
        colour = cmap(b % 10)
        ax.plot(traj.x_m[:, b], traj.y_m[:, b], lw=0.8, color=colour, alpha=0.9)
        t = traj.touch[:, b]
        if t.any():
            ax.plot(traj.x_m[t, b], traj.y_m[t, b], ".", ms=2, color=colour)
    if traj.n_ticks:
        ax.plot(traj.x_m[0, 0], traj.y_m[0, 0], "k+", ms=10, mew=2)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)


def save_figure(fig, path_stem: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Write the figure once per format; returns the paths."""
    path_stem = Path(path_stem)
    path_stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for fmt in formats:
        p = path_stem.with_suffix(f".{fmt}")
        fig.savefig(p, dpi=150, bbox_inches="tight")
        out.append(p)
    _pyplot().close(fig)
    return out


def plot_trajectories(traj, arena, path_stem: str | Path, title: str | None = None) -> list[Path]:
    """One panel; PNG and SVG."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 6))
    draw_trajectories(ax, traj, arena, title)
    return save_figure(fig, path_stem)


def plot_panels(panels: Sequence[tuple[str, object]], arena, path_stem: str | Path, ncols: int = 2) -> list[Path]:
    """Several (title, Trajectories) panels in a grid, as the paper's Figure 2."""
    plt = _pyplot()
    n = len(panels)
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(5 * ncols, 5 * nrows), squeeze=False)
    for ax, (title, traj) in zip(axes.flat, panels, strict=False):
        draw_trajectories(ax, traj, arena, title)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    return save_figure(fig, path_stem)
