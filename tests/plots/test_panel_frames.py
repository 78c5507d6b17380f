"""Trajectory-panel figures laid out before their paths exist (prepare_trajectory_panels, the
runner's early frames): the same files as drawn in one go, and a frame is used only by the
figure it was made for."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from worminator.plots import experiments as PE  # noqa: E402


def _inputs():
    rng = np.random.default_rng(3)
    walk = np.cumsum(rng.normal(0, 0.05, (300, 2, 4)), axis=0)
    touch = rng.random((300, 4)) < 0.05
    paths = PE.PanelPaths(walk[:, 0], walk[:, 1], np.ones((300, 4), bool), touch, (0.0, 0.0))
    theta = np.linspace(0, 2 * np.pi, 5)
    arena = PE.ArenaOutline(np.array([[0.0, 0.0, 2.0]]), np.column_stack(
        [np.cos(theta[:-1]), np.sin(theta[:-1]), np.cos(theta[1:]), np.sin(theta[1:])]), (-2.0, -2.0, 2.0, 2.0))
    return [("first", paths), ("second", paths), ("third", paths)], arena


def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGBA"))


def _svg_body(path: Path) -> str:
    return re.sub(r"<metadata>.*?</metadata>", "", path.read_text(), flags=re.S)


def _same(a: list[Path], b: list[Path]) -> None:
    assert [p.name for p in a] == [p.name for p in b]
    for x, y in zip(a, b, strict=True):
        if x.suffix == ".png":
            assert np.array_equal(_pixels(x), _pixels(y)), x.name
        else:
            assert _svg_body(x) == _svg_body(y), x.name


def test_a_prepared_frame_gives_the_same_files_and_is_used_once(tmp_path, monkeypatch):
    panels, arena = _inputs()
    plain = PE.plot_trajectory_panels(panels, arena, tmp_path / "plain" / "fig", title="Panels", ncols=2)
    stem = tmp_path / "prepared" / "fig"
    assert PE.prepare_trajectory_panels([t for t, _ in panels], arena, stem, title="Panels", ncols=2) == []
    assert not stem.parent.exists()  # nothing written yet
    plt = PE._pyplot()
    made = []
    real = plt.subplots
    monkeypatch.setattr(plt, "subplots", lambda *a, **k: made.append(1) or real(*a, **k))
    prepared = PE.plot_trajectory_panels(panels, arena, stem, title="Panels", ncols=2)
    assert made == []  # the prepared frame was used, not a new figure
    assert not PE._FRAMES
    _same(plain, prepared)
    # byte for byte too (same draw, same encoder settings)
    assert plain[0].read_bytes() == prepared[0].read_bytes()


def test_a_frame_for_other_titles_or_another_stem_is_not_used(tmp_path):
    panels, arena = _inputs()
    plain = PE.plot_trajectory_panels(panels, arena, tmp_path / "plain" / "fig", ncols=2)
    PE.prepare_trajectory_panels(["other", "titles", "here"], arena, tmp_path / "b" / "fig", ncols=2)
    PE.prepare_trajectory_panels([t for t, _ in panels], arena, tmp_path / "elsewhere", ncols=2)
    try:
        drawn = PE.plot_trajectory_panels(panels, arena, tmp_path / "b" / "fig", ncols=2)
        assert len(PE._FRAMES) == 2  # neither was taken
    finally:
        for fig, _ in PE._FRAMES.values():
            PE._pyplot().close(fig)
        PE._FRAMES.clear()
    _same(plain, drawn)


def test_png_files_keep_their_pixels_at_the_faster_compression(tmp_path, monkeypatch):
    panels, arena = _inputs()
    (fast, _) = PE.plot_trajectory_panels(panels, arena, tmp_path / "fast" / "fig", ncols=2)
    monkeypatch.setattr(PE, "PNG_OPTIONS", {})  # matplotlib's and PIL's defaults
    (default, _) = PE.plot_trajectory_panels(panels, arena, tmp_path / "default" / "fig", ncols=2)
    assert fast.read_bytes() != default.read_bytes()  # another encoding ...
    assert np.array_equal(_pixels(fast), _pixels(default))  # ... of the same image
