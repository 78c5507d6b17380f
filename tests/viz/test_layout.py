"""Where the neural pane draws each cell."""

from __future__ import annotations

import numpy as np

from worminator.viz.layout import (
    arbitrary_layout,
    body_layout,
    class_layout,
    connectome_positions,
    layouts,
)


def test_arbitrary_is_a_grid_in_cell_order(celegans):
    pos = np.array(arbitrary_layout(celegans.cells)["positions"])
    assert pos.shape == (397, 2) and pos.min() > 0 and pos.max() < 1
    assert len({tuple(p) for p in pos.tolist()}) == 397
    # row-major: reading the grid row by row gives the cells in their order
    order = np.lexsort((pos[:, 0], pos[:, 1]))
    assert order.tolist() == list(range(397))
    cols = len(np.unique(pos[:, 0]))
    assert 18 <= cols <= 22  # near square


def test_class_layout_has_one_band_per_kind(celegans):
    kinds = [celegans.info[c].kind for c in celegans.cells]
    lay = class_layout(celegans.cells, kinds)
    pos = np.array(lay["positions"])
    assert [lab["text"] for lab in lay["labels"]] == ["sensory (85)", "interneuron (89)", "motor (126)", "muscle (97)"]
    bands = ["sensory", "interneuron", "motor", "muscle"]
    for upper, lower in zip(bands, bands[1:], strict=False):
        up = pos[[k == upper for k in kinds], 1]
        lo = pos[[k == lower for k in kinds], 1]
        assert up.max() < lo.min()
    # sorted by name inside a band
    sensory = [i for i, k in enumerate(kinds) if k == "sensory"]
    by_pos = sorted(sensory, key=lambda i: (pos[i, 1], pos[i, 0]))
    assert [celegans.cells[i] for i in by_pos] == sorted(celegans.cells[i] for i in sensory)


def test_body_layout_places_known_positions_along_the_body(celegans):
    cells = celegans.cells
    positions = connectome_positions(cells, celegans.info)
    lay = body_layout(cells, positions)
    pos = np.array(lay["positions"])
    known = [i for i, p in enumerate(positions) if p is not None]
    unknown = [i for i, p in enumerate(positions) if p is None]
    assert len(known) == 134 and pos.min() >= 0 and pos.max() <= 1
    assert pos[known, 1].max() < pos[unknown, 1].min()  # the body above, the rest below
    # the anterior-posterior axis (y in the bundled data) runs left to right, monotonically
    ap = np.array([positions[i][1] for i in known])
    assert np.all(np.diff(pos[known, 0][np.argsort(ap)]) >= -1e-9)
    # the head (AVBL, anterior) is left of the tail motor neurons (DB7)
    idx = {c: i for i, c in enumerate(cells)}
    assert pos[idx["AVBL"], 0] < pos[idx["DB7"], 0]


def test_body_layout_needs_some_position():
    assert body_layout(["a", "b"], [None, None]) is None
    assert set(layouts(["a", "b"], ["sensory", "motor"], [None, None])) == {"arbitrary", "class"}
    lay = body_layout(["a", "b", "c"], [(0.0, 0.0, 0.0), (0.0, 100.0, 0.0), None])
    pos = np.array(lay["positions"])
    assert pos[0, 0] < pos[1, 0] and pos[2, 1] > pos[0, 1]
