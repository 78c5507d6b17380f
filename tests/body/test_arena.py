"""Arena geometry: ray distances against closed forms, distances, placement, TOML."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worminator.body import Arena, Box, Circle, Polygon, Segment, arena_names, load_arena
from worminator.errors import ConfigError

angles = st.floats(-math.pi, math.pi, allow_nan=False)


def ring_distance(px, py, a, radius):
    """From inside a circle of ``radius`` at the origin: t = -p.d + sqrt((p.d)^2 - |p|^2 + R^2)."""
    dx, dy = math.cos(a), math.sin(a)
    pd = px * dx + py * dy
    return -pd + math.sqrt(pd * pd - (px * px + py * py) + radius * radius)


@settings(max_examples=200, deadline=None)
@given(r=st.floats(0, 0.999), phi=angles, a=angles, radius=st.floats(0.5, 50))
def test_ring_rays_match_closed_form(r, phi, a, radius):
    arena = Arena.ring(radius)
    px, py = r * radius * math.cos(phi), r * radius * math.sin(phi)
    got = arena.cast_rays([px], [py], [[a]])[0, 0]
    assert got == pytest.approx(ring_distance(px, py, a, radius), rel=1e-12, abs=1e-12)


def test_paper_arena_is_the_9_5_m_ring():
    a = Arena.paper()
    assert a.circles.tolist() == [[0.0, 0.0, 9.5]]
    assert a.segments.shape == (0, 4)
    assert a.start_m == (0.0, 0.0) and a.start_heading_deg == 0.0
    # from the center every ray travels 9.5 m
    d = a.cast_rays([0.0], [0.0], heading_rad=[0.3], beam_angle_rad=np.linspace(-np.pi, np.pi, 37))
    np.testing.assert_allclose(d, 9.5, rtol=0, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(px=st.floats(-0.99, 0.99), py=st.floats(-0.99, 0.99), a=angles,
       w=st.floats(0.5, 20), h=st.floats(0.5, 20))
def test_axis_aligned_box_from_inside(px, py, a, w, h):
    """Inside a w x h box: t = min over the two walls the ray faces of (wall - p) / d."""
    arena = Arena.box(w, h)
    x, y = px * w / 2, py * h / 2
    dx, dy = math.cos(a), math.sin(a)
    ts = []
    if dx > 0:
        ts.append((w / 2 - x) / dx)
    if dx < 0:
        ts.append((-w / 2 - x) / dx)
    if dy > 0:
        ts.append((h / 2 - y) / dy)
    if dy < 0:
        ts.append((-h / 2 - y) / dy)
    got = arena.cast_rays([x], [y], [[a]])[0, 0]
    assert got == pytest.approx(min(ts), rel=1e-9, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(rot=st.floats(-180, 180), px=st.floats(-0.9, 0.9), py=st.floats(-0.9, 0.9), a=angles,
       cx=st.floats(-5, 5), cy=st.floats(-5, 5))
def test_rotated_box_equals_rotated_frame(rot, px, py, a, cx, cy):
    """A box rotated by theta about its center, seen from a point rotated with it along a
    ray rotated with it, gives the axis-aligned distance (rigid motions preserve distance)."""
    w, h = 4.0, 2.0
    base = Arena.box(w, h)
    rotated = Arena((Box((cx, cy), (w, h), rot),))
    th = math.radians(rot)
    x0, y0 = px * w / 2, py * h / 2
    x1 = cx + math.cos(th) * x0 - math.sin(th) * y0
    y1 = cy + math.sin(th) * x0 + math.cos(th) * y0
    d0 = base.cast_rays([x0], [y0], [[a]])[0, 0]
    d1 = rotated.cast_rays([x1], [y1], [[a + th]])[0, 0]
    assert d1 == pytest.approx(d0, rel=1e-9, abs=1e-9)


def test_polygon_triangle_known_distances():
    tri = Arena((Polygon(((0.0, 0.0), (4.0, 0.0), (0.0, 3.0))),))
    # from (1, 1): down hits y = 0 at 1; left hits x = 0 at 1; up-right (45 deg) hits the
    # hypotenuse 3x + 4y = 12: (1 + t/sqrt2) * 7 = 12 -> t = 5 sqrt2 / 7
    d = tri.cast_rays([1.0], [1.0], [[-math.pi / 2, math.pi, math.pi / 4]])[0]
    np.testing.assert_allclose(d, [1.0, 1.0, 5 * math.sqrt(2) / 7], rtol=1e-12)
    # an open polyline has no closing edge: looking through the gap sees nothing
    open_ = Arena((Polygon(((0.0, 0.0), (4.0, 0.0), (0.0, 3.0)), closed=False),))
    assert open_.cast_rays([1.0], [1.0], [[math.pi]])[0, 0] == math.inf


@settings(max_examples=200, deadline=None)
@given(ox=st.floats(-10, 10), oy=st.floats(-10, 10), a=angles, r=st.floats(0.1, 3))
def test_obstacle_disc_from_outside(ox, oy, a, r):
    """Outside a disc: t = -p.d - sqrt((p.d)^2 - |p|^2 + r^2) when the ray faces it."""
    if ox * ox + oy * oy <= (r * 1.001) ** 2:
        return
    arena = Arena((Circle((0.0, 0.0), r),))
    dx, dy = math.cos(a), math.sin(a)
    pd = ox * dx + oy * dy
    disc = pd * pd - (ox * ox + oy * oy) + r * r
    expect = -pd - math.sqrt(disc) if (disc >= 0 and pd < 0) else math.inf
    got = arena.cast_rays([ox], [oy], [[a]])[0, 0]
    # near tangency the root is ill-conditioned: rounding eps |p|^2 in the discriminant moves
    # it by up to sqrt(eps) |p|
    tol = 1e-9 + 4 * math.sqrt(2.2e-16 * (ox * ox + oy * oy + r * r))
    if math.isinf(expect):
        assert math.isinf(got) or disc > -tol * tol
    else:
        assert math.isinf(got) and disc < tol * tol or got == pytest.approx(expect, rel=1e-9, abs=tol)


def test_nearest_of_several_walls_and_max_range():
    arena = load_arena("obstacles")  # ring 9.5 + disc of 0.5 at (3, 0) + ...
    d = arena.cast_rays([0.0], [0.0], [[0.0]])[0, 0]
    assert d == pytest.approx(2.5, abs=1e-12)  # the disc's near side, not the ring
    far = arena.cast_rays([0.0], [0.0], [[0.0]], max_range_m=2.0)[0, 0]
    assert far == math.inf
    assert arena.cast_rays([0.0], [0.0], [[0.0]], max_range_m=2.6)[0, 0] == pytest.approx(2.5)


def test_relative_and_absolute_angles_agree_and_batch():
    arena = load_arena("obstacles")
    rng = np.random.default_rng(3)
    x = rng.uniform(-2, 2, 50)
    y = rng.uniform(-2, 2, 50)
    h = rng.uniform(-np.pi, np.pi, 50)
    beams = np.radians(np.arange(0, 360, 7.5))
    rel = arena.cast_rays(x, y, heading_rad=h, beam_angle_rad=beams)
    ab = arena.cast_rays(x, y, h[:, None] + beams[None, :])
    np.testing.assert_allclose(rel, ab, rtol=1e-12, atol=1e-12)
    assert rel.shape == (50, beams.size)
    # one robot at a time gives the same rows: no coupling across the batch
    np.testing.assert_allclose(arena.cast_rays(x[7:8], y[7:8], heading_rad=h[7:8], beam_angle_rad=beams), rel[7:8])


def test_segment_wall_and_endpoints():
    wall = Arena((Segment((1.0, -1.0), (1.0, 1.0)),))
    d = wall.cast_rays([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [[0.0], [math.pi / 4], [math.atan2(1.5, 1.0)]])
    assert d[0, 0] == pytest.approx(1.0)
    assert d[1, 0] == pytest.approx(math.sqrt(2))  # exactly at the end point
    assert d[2, 0] == math.inf  # past the end


def test_distance_and_clearance():
    arena = load_arena("obstacles")
    assert arena.distance_to_walls([0.0], [0.0])[0] == pytest.approx(2.5)
    assert arena.distance_to_walls([0.0], [8.0])[0] == pytest.approx(1.5)  # ring side
    # the segment from (-5, -5) to (-2, -6.5): distance from its end point region
    assert arena.distance_to_walls([-1.0], [-6.5])[0] == pytest.approx(1.0)
    assert arena.clearance([0.0], [0.0], 0.1)[0] == pytest.approx(2.4)
    assert Arena().distance_to_walls([0.0], [0.0])[0] == math.inf


def test_placement_errors_name_the_robot():
    arena = Arena.paper()
    arena.check_placement([0.0, 9.0], [0.0, 0.0], 0.105)
    with pytest.raises(ConfigError, match="robot 1 at"):
        arena.check_placement([0.0, 9.45], [0.0, 0.0], 0.105)


def test_toml_round_trip_all_bundled():
    assert {"paper", "obstacles"} <= set(arena_names())
    for name in arena_names():
        a = load_arena(name)
        b = Arena.from_toml(a.to_toml())
        assert a == b
        np.testing.assert_array_equal(a.circles, b.circles)
        np.testing.assert_array_equal(a.segments, b.segments)


def test_toml_file_and_path(tmp_path):
    a = Arena.ring(3.0).with_shapes(Box((1.0, 0.5), (0.4, 0.2), 10.0), Segment((0, 0), (0.5, 0.5)))
    p = tmp_path / "my_arena.toml"
    a.save(p)
    assert load_arena(p) == a
    assert load_arena(str(p)) == a


@pytest.mark.parametrize(
    "text, match",
    [
        ('name = "x"\n[[shape]]\ntype = "circle"\ncenter_m = [0, 0]\nradius_m = -1\n', "radius_m"),
        ('name = "x"\n[[shape]]\ntype = "blob"\n', "type"),
        ('name = "x"\n[[shape]]\ntype = "circle"\ncenter_m = [0, 0]\nradius = 1\n', "missing key 'radius_m' .found 'radius'"),
        ('name = "x"\n[[shape]]\ntype = "box"\ncenter_m = [0, 0]\nsize_m = [1]\n', "size_m"),
        ('name = "x"\n[[shape]]\ntype = "polygon"\nvertices_m = [[0, 0], [1, 0]]\n', "at least 3"),
        ('name = "x"\n[[shape]]\ntype = "segment"\nstart_m = [1, 1]\nend_m = [1, 1]\n', "zero length"),
        ('name = "x"\n[start]\nx_m = "left"\n', "x_m"),
        ('name = "x"\nwalls = 3\n', "unknown key 'walls'"),
        ('name = "x"\n[[shape]\n', "invalid TOML"),
    ],
)
def test_bad_toml_is_a_config_error(text, match):
    with pytest.raises(ConfigError, match=match):
        Arena.from_toml(text, "bad.toml")


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="unknown arena 'papr'; did you mean paper"):
        load_arena("papr")
    with pytest.raises(ConfigError, match="no such file"):
        load_arena(tmp_path / "nope.toml")
