"""Where each cell is drawn in the neural pane.

Every layout maps the n_cells of a network to points in the unit square (x right, y down,
both in [0, 1]) plus a few text labels, so the page only scales them to its canvas:

* ``arbitrary`` -- a grid in the network's cell order, as in the paper's Figure 1;
* ``class`` -- one band per kind (sensory, interneuron, motor, muscle, other), cells sorted
  by name inside their band;
* ``body`` -- cells with a ``position_um`` placed by body position (the longest axis of the
  data runs left to right, the next one top to bottom); cells without one in a grid strip
  under the body.

Pure functions of names and metadata: no I/O, no numpy state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from worminator.connectome.types import CELL_KINDS

LAYOUTS = ("arbitrary", "class", "body")

#: margin kept free around the unit square (fraction of the side).
_MARGIN = 0.03


def _grid(n: int, x0: float, y0: float, x1: float, y1: float, aspect: float = 1.0) -> list[tuple[float, float]]:
    """n points in row-major order on a near-square grid filling the box (x0, y0)-(x1, y1).

    aspect: the box's width / height on screen, so grid cells come out square.
    """
    if n <= 0:
        return []
    w, h = max(x1 - x0, 1e-9), max(y1 - y0, 1e-9)
    cols = max(1, min(n, round(math.sqrt(n * aspect * w / h))))
    rows = math.ceil(n / cols)
    dx, dy = w / cols, h / rows
    return [(x0 + (k % cols + 0.5) * dx, y0 + (k // cols + 0.5) * dy) for k in range(n)]


def _round(points: Sequence[tuple[float, float]]) -> list[list[float]]:
    return [[round(x, 5), round(y, 5)] for x, y in points]


def arbitrary_layout(cells: Sequence[str], aspect: float = 1.0) -> dict:
    """A grid in cell order (the paper's "arbitrary order")."""
    m = _MARGIN
    return {"positions": _round(_grid(len(cells), m, m, 1 - m, 1 - m, aspect)), "labels": []}


def class_layout(cells: Sequence[str], kinds: Sequence[str], aspect: float = 1.0) -> dict:
    """Bands by kind, top to bottom in CELL_KINDS order; band height proportional to the
    number of rows its cells need; each band labelled with its kind and count."""
    n = len(cells)
    by_kind: dict[str, list[int]] = {k: [] for k in CELL_KINDS}
    for i, kind in enumerate(kinds):
        by_kind.setdefault(str(kind), []).append(i)
    bands = [(k, sorted(ix, key=lambda i: cells[i])) for k, ix in by_kind.items() if ix]
    m, label_h = _MARGIN, 0.035
    width = 1 - 2 * m
    free = 1 - 2 * m - label_h * len(bands)
    # rows each band needs if every band used the same square cell size
    cols = max(1, round(math.sqrt(n * aspect * width / max(free, 1e-9))))
    rows = [math.ceil(len(ix) / cols) for _, ix in bands]
    total_rows = max(sum(rows), 1)
    positions: list[tuple[float, float]] = [(0.5, 0.5)] * n
    labels = []
    y = m
    for (kind, ix), r in zip(bands, rows, strict=True):
        labels.append({"text": f"{kind} ({len(ix)})", "x": round(m, 5), "y": round(y + label_h * 0.7, 5)})
        y += label_h
        h = free * r / total_rows
        dx = width / cols
        for k, i in enumerate(ix):
            positions[i] = (m + (k % cols + 0.5) * dx, y + (k // cols + 0.5) * h / r)
        y += h
    return {"positions": _round(positions), "labels": labels}


def body_layout(cells: Sequence[str], positions_um: Sequence[tuple[float, float, float] | None],
                aspect: float = 1.0) -> dict | None:
    """Cells placed by body position; None when no cell has one.

    The axis with the largest spread (the worm's anterior-posterior axis in the bundled
    data) runs left to right, the next largest top to bottom, aspect kept within the body
    box. Cells without a position go in a grid strip under it, labelled.
    """
    known = [i for i, p in enumerate(positions_um) if p is not None]
    if not known:
        return None
    pts = [tuple(float(v) for v in positions_um[i]) for i in known]
    spread = [max(p[a] for p in pts) - min(p[a] for p in pts) for a in range(3)]
    order = sorted(range(3), key=lambda a: -spread[a])
    ax, ay = order[0], order[1]
    unknown = [i for i, p in enumerate(positions_um) if p is None]
    m, label_h = _MARGIN, 0.035
    body_bottom = 0.5 if unknown else 1 - m
    bx0, by0, bx1, by1 = m, m + label_h, 1 - m, body_bottom
    lo_x, hi_x = min(p[ax] for p in pts), max(p[ax] for p in pts)
    lo_y, hi_y = min(p[ay] for p in pts), max(p[ay] for p in pts)
    span_x, span_y = max(hi_x - lo_x, 1e-9), max(hi_y - lo_y, 1e-9)
    # one scale for both axes (micrometres to unit square), limited by whichever side binds
    # equal pixels per micrometre on both axes: sy * height = sx * width
    aspect = aspect or 1.0
    sx = min((bx1 - bx0) / span_x, (by1 - by0) / (span_y * aspect))
    sy = sx * aspect
    cx, cy = (bx0 + bx1) / 2, (by0 + by1) / 2
    positions: list[tuple[float, float]] = [(0.5, 0.5)] * len(cells)
    for i, p in zip(known, pts, strict=True):
        positions[i] = (cx + (p[ax] - (lo_x + hi_x) / 2) * sx, cy + (p[ay] - (lo_y + hi_y) / 2) * sy)
    axis = "xyz"
    labels = [{"text": f"body position ({len(known)} cells; {axis[ax]} across, {axis[ay]} down)",
               "x": m, "y": round(m + label_h * 0.7, 5)}]
    if unknown:
        labels.append({"text": f"no position in the data ({len(unknown)} cells)", "x": m,
                       "y": round(body_bottom + label_h * 0.7, 5)})
        grid = _grid(len(unknown), m, body_bottom + label_h, 1 - m, 1 - m, aspect)
        for i, p in zip(unknown, grid, strict=True):
            positions[i] = p
    return {"positions": _round(positions), "labels": labels}


def layouts(cells: Sequence[str], kinds: Sequence[str],
            positions_um: Sequence[tuple[float, float, float] | None], aspect: float = 1.0) -> dict[str, dict]:
    """Every layout that applies to these cells, by name (``body`` only where some cell has a
    position)."""
    out = {"arbitrary": arbitrary_layout(cells, aspect), "class": class_layout(cells, kinds, aspect)}
    body = body_layout(cells, positions_um, aspect)
    if body is not None:
        out["body"] = body
    return out


def connectome_positions(cells: Sequence[str], info: Mapping) -> list[tuple[float, float, float] | None]:
    """position_um of each cell from a Connectome's ``info`` (None where unknown)."""
    out = []
    for c in cells:
        ci = info.get(c)
        out.append(tuple(ci.position_um) if ci is not None and ci.position_um is not None else None)
    return out
