"""Figures of an experiment's measures: speed per condition, radial occupancy, coverage."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from worminator.plots.trajectories import _pyplot

#: raster resolution of the PNG files (the SVG files are vector). Figures are made at this
#: dpi too, so the layout pass and the PNG draw share one renderer and its text metrics.
SAVE_DPI = 120
#: zlib level 1 for the PNG files rather than PIL's default 6: the same pixels, files about
#: 10 % larger, encoded in about half the time (the last figures' encoding is on the
#: experiment's critical path, after its last run)
PNG_OPTIONS = {"pil_kwargs": {"compress_level": 1}}
#: axes titles at a fixed height (axes fraction; the title pad above it) rather than matplotlib's
#: automatic one, which lays out the y tick labels of every titled axes again in every draw only
#: to dodge tick labels at the top and offset texts, neither of which these figures have
TITLE_Y = 1.0


@dataclass(frozen=True)
class PanelPaths:
    """What a trajectory panel draws of a run: every robot's path and touch sensing.

    x_m, y_m: (n_ticks, n_robots) positions; ticked, touch: (n_ticks, n_robots) bool (a
    brain tick happened; the touch sensor read true); start_m: (x, y) of the start. Plain
    arrays, so a figure can be drawn in a process that never imports the simulator.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    ticked: np.ndarray
    touch: np.ndarray
    start_m: tuple[float, float] = (0.0, 0.0)

    @property
    def n_robots(self) -> int:
        return int(self.x_m.shape[1])

    @classmethod
    def of(cls, traj) -> PanelPaths:
        """From a :class:`worminator.loop.Trajectories` (or a PanelPaths, returned as is)."""
        if isinstance(traj, cls):
            return traj
        start = (float(traj.config.get("start_x_m", 0.0)), float(traj.config.get("start_y_m", 0.0)))
        return cls(np.asarray(traj.x_m), np.asarray(traj.y_m), np.asarray(traj.ticked, bool),
                   np.asarray(traj.touch, bool), start)


@dataclass(frozen=True)
class ArenaOutline:
    """An arena's walls as drawn: circles (n, 3) cx, cy, r and segments (n, 4) ax, ay, bx, by
    in metres, and its bounds (x0, y0, x1, y1); duck-types the Arena for ``draw_arena``."""

    circles: np.ndarray
    segments: np.ndarray
    bounds: tuple[float, float, float, float]

    def bounds_m(self) -> tuple[float, float, float, float]:
        return self.bounds

    @classmethod
    def of(cls, arena) -> ArenaOutline:
        """From a :class:`worminator.body.arena.Arena` (or an ArenaOutline, returned as is)."""
        if isinstance(arena, cls):
            return arena
        return cls(np.asarray(arena.circles, np.float64).reshape(-1, 3),
                   np.asarray(arena.segments, np.float64).reshape(-1, 4),
                   tuple(float(v) for v in arena.bounds_m()))


def plot_metric_bars(conditions: Sequence[tuple[str, np.ndarray]], path_stem: str | Path, *, ylabel: str,
                     title: str | None = None, reference: dict[str, tuple[float, float]] | None = None) -> list[Path]:
    """One bar per condition (mean, SEM error bar) with each robot's value as a dot.

    conditions: (label, per-robot values); NaN values are left out. reference: label ->
    (value, sem) drawn as a hollow diamond with its error bar (e.g. the paper's values).
    """
    plt = _pyplot()
    n = len(conditions)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * n + 1.5), 4.2), layout="constrained", dpi=SAVE_DPI)
    rng = np.random.default_rng(0)  # jitter of the dots only
    for k, (label, values) in enumerate(conditions):
        v = np.asarray(values, np.float64)
        v = v[~np.isnan(v)]
        mean = v.mean() if v.size else np.nan
        sem = v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0
        ax.bar(k, mean, color="C0" if k == 0 else "C1", alpha=0.55, width=0.7)
        ax.errorbar(k, mean, yerr=sem, color="k", capsize=4, lw=1.2)
        ax.plot(k + rng.uniform(-0.18, 0.18, v.size), v, ".", color="k", ms=3, alpha=0.6)
        if reference and label in reference:
            rv, rs = reference[label]
            ax.errorbar(k + 0.3, rv, yerr=rs, fmt="D", mfc="white", mec="C3", ecolor="C3", capsize=3,
                        label="paper" if k == min(i for i, (lb, _) in enumerate(conditions) if lb in reference) else None)
    ax.set_xticks(range(n), [c[0] for c in conditions], rotation=30, ha="right")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, y=TITLE_Y)
    if reference:
        ax.legend(frameon=False)
    ax.spines[["top", "right"]].set_visible(False)
    return _save(fig, path_stem)


def plot_radial(edges_m: np.ndarray, conditions: Sequence[tuple[str, np.ndarray]], path_stem: str | Path, *,
                wall_m: float | None = None, title: str | None = None) -> list[Path]:
    """Radial occupancy: fraction of time per ring, mean over robots (band: SEM), per condition.

    conditions: (label, occupancy (n_robots, n_bins)).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.2), layout="constrained", dpi=SAVE_DPI)
    mids = 0.5 * (edges_m[1:] + edges_m[:-1])
    for k, (label, occ) in enumerate(conditions):
        occ = np.asarray(occ, np.float64)
        mean = occ.mean(axis=0)
        sem = occ.std(axis=0, ddof=1) / np.sqrt(occ.shape[0]) if occ.shape[0] > 1 else np.zeros_like(mean)
        ax.plot(mids, mean, drawstyle="steps-mid", color=f"C{k % 10}", label=label)
        ax.fill_between(mids, mean - sem, mean + sem, step="mid", color=f"C{k % 10}", alpha=0.2, lw=0)
    if wall_m is not None:
        ax.axvline(wall_m, color="0.3", ls="--", lw=1)
        ax.text(wall_m, ax.get_ylim()[1], " wall", va="top", ha="left", color="0.3", fontsize=8)
    ax.set_xlabel("distance from the start (m)")
    ax.set_ylabel("fraction of time")
    if title:
        ax.set_title(title, y=TITLE_Y)
    ax.legend(frameon=False, fontsize=8)
    ax.spines[["top", "right"]].set_visible(False)
    return _save(fig, path_stem)


#: trajectory-panel figures built and laid out before their runs were done
#: (:func:`prepare_trajectory_panels`), waiting for their paths: frame key -> (figure, axes)
_FRAMES: dict[tuple, tuple] = {}


def _frame_key(titles: Sequence[str], arena, path_stem, title: str | None, ncols: int) -> tuple:
    """Everything a panel figure's frame (axes, arena, ticks, titles, layout) depends on."""
    walls = None
    if arena is not None:
        outline = ArenaOutline.of(arena)
        walls = (outline.circles.tobytes(), outline.segments.tobytes(), outline.bounds)
    return str(Path(path_stem)), tuple(titles), title, int(ncols), walls


def prepare_trajectory_panels(titles: Sequence[str], arena, path_stem: str | Path, *, title: str | None = None,
                              ncols: int = 2) -> list[Path]:
    """Build :func:`plot_trajectory_panels`'s figure without its paths and solve its layout
    now, while the runs that it draws are still going on: the axes, the arena, the ticks,
    the titles and the constrained layout (about half of the figure's cost) depend on the
    arena and the titles only (the paths are clipped to the axes, which the layout leaves
    out). The :func:`plot_trajectory_panels` call with the same titles, arena, stem, title
    and ncols then only adds the paths and saves; the same files as without. Writes nothing."""
    key = _frame_key(titles, arena, path_stem, title, ncols)
    _FRAMES[key] = _panel_frame(titles, arena, title, ncols)
    return []


def _panel_frame(titles: Sequence[str], arena, title: str | None, ncols: int):
    """(figure, axes) of a trajectory-panel figure: everything but the paths, layout solved."""
    from matplotlib.ticker import MaxNLocator

    from worminator.plots.trajectories import draw_arena

    plt = _pyplot()
    n = len(titles)
    ncols = max(1, min(ncols, n))
    nrows = int(np.ceil(n / ncols))
    # Every panel shows the same arena: shared axes, tick labels on the outer panels only and
    # at most 5 ticks per axis (the text layout of tick labels is most of a figure's cost).
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 4.6 * nrows + (0.4 if title else 0)),
                             squeeze=False, sharex=True, sharey=True, layout="constrained", dpi=SAVE_DPI)
    for k, (ax, panel_title) in enumerate(zip(axes.flat, titles, strict=False)):
        draw_arena(ax, arena)  # sets the limits: the paths added later leave them as they are
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.yaxis.set_major_locator(MaxNLocator(5))
        bottom = k + ncols >= n  # no panel below this one
        ax.tick_params(labelbottom=bottom, labelleft=k % ncols == 0)
        ax.set_title(panel_title, y=TITLE_Y)
        if bottom:
            ax.set_xlabel("x (m)")
        if k % ncols == 0:
            ax.set_ylabel("y (m)")
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    if title:
        fig.suptitle(title)
    _solve_layout(fig)
    return fig, axes


def plot_trajectory_panels(panels: Sequence[tuple[str, object]], arena, path_stem: str | Path, *,
                           title: str | None = None, ncols: int = 2, contacts: bool = True) -> list[Path]:
    """The paper's Figure 2 layout: one panel per condition, every robot's path in the arena.

    panels: (title, Trajectories or PanelPaths). Each robot has its own colour; the start is a black
    cross; with ``contacts`` each barrier contact (touch onset) is a dot. Lighter than
    :func:`worminator.plots.trajectories.plot_panels` for long runs: one line collection per
    panel and one dot per contact rather than per touching tick. A frame made by
    :func:`prepare_trajectory_panels` with the same titles, arena, stem, title and ncols is
    used (once) rather than built here.
    """
    from matplotlib.collections import LineCollection

    plt = _pyplot()
    titles = [t for t, _ in panels]
    frame = _FRAMES.pop(_frame_key(titles, arena, path_stem, title, ncols), None)
    fig, axes = frame if frame is not None else _panel_frame(titles, arena, title, ncols)
    cmap = plt.get_cmap("tab10")
    for ax, (_, traj) in zip(axes.flat, panels, strict=False):
        traj = PanelPaths.of(traj)
        x0, y0 = traj.start_m
        paths, colours, dots = [], [], []
        for b in range(traj.n_robots):
            xy = np.column_stack([np.concatenate([[x0], traj.x_m[:, b]]), np.concatenate([[y0], traj.y_m[:, b]])])
            paths.append(xy)
            colours.append(cmap(b % 10))
            if contacts:
                sensed = np.flatnonzero(traj.ticked[:, b])
                t = traj.touch[sensed, b]
                if t.size:
                    onset = np.concatenate([[t[0]], t[1:] & ~t[:-1]])
                    dots.append((traj.x_m[sensed[onset], b], traj.y_m[sensed[onset], b], cmap(b % 10)))
        ax.add_collection(LineCollection(paths, colors=colours, linewidths=0.7, alpha=0.9))
        for x, y, c in dots:
            ax.plot(x, y, "o", ms=2.5, color=c, mec="k", mew=0.3)
        ax.plot([x0], [y0], "k+", ms=10, mew=2)
    return _save(fig, path_stem)


def _solve_layout(fig) -> None:
    """Run the figure's layout engine once and remove it: with an engine attached every
    savefig draws the whole figure twice (a layout pass, then the real one), and the text
    layout of the tick labels is most of the cost of a draw."""
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine(None)


def figure_paths(path_stem: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """The files a plot function of this module writes for ``path_stem``, in its order."""
    return [Path(path_stem).with_suffix(f".{fmt}") for fmt in formats]


def _save(fig, path_stem: str | Path, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """Write the figure once per format; returns the paths.

    The constrained layout is solved once, here, and the engine then removed: with an
    engine attached every savefig draws the whole figure twice (a layout pass, then the
    real one), and the text layout of the tick labels is most of the cost of a draw. No
    tight bounding box either (the layout is constrained already; it costs another draw).
    """
    path_stem = Path(path_stem)
    path_stem.parent.mkdir(parents=True, exist_ok=True)
    _solve_layout(fig)
    out = []
    for fmt, p in zip(formats, figure_paths(path_stem, formats), strict=True):
        # SVG text as text (not one path per glyph): smaller files, editable labels, and
        # no glyph outlines to convert; a fixed salt for the SVG's element ids (else a random
        # one per file), so the same figure gives the same file wherever it is drawn
        with _pyplot().rc_context({"svg.fonttype": "none", "svg.hashsalt": "worminator"}):
            fig.savefig(p, **(PNG_OPTIONS if fmt == "png" else {}))
        out.append(p)
    _pyplot().close(fig)
    return out
