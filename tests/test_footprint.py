"""Footprint geometry: radii, padding, placement, even-odd tests, Bresenham, rasterising."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navexec import missions
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D

ROBOT = np.array(
    [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
     [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
     [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
     [-0.662, 0.115], [-0.662, 0.32]]
)  # fmt: skip

# A U: two arms (x in [0, 1] and [2, 3], y in [0, 3]) joined by a base (y in [0, 1]).
U_SHAPE = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]], float)


# ----------------------------------------------------------------------------- references


def ros_line(x0: int, y0: int, x1: int, y1: int, max_length: int = 2**32 - 1) -> list:
    """costmap_2d raytraceLine + bresenham2D, step by step as the C++ does."""
    dx, dy = x1 - x0, y1 - y0
    adx, ady = abs(dx), abs(dy)
    sgn = lambda v: 1 if v > 0 else -1  # noqa: E731 - costmap_2d's sign()
    dist = math.hypot(dx, dy)
    scale = 1.0 if dist == 0.0 else min(1.0, max_length / dist)
    if adx >= ady:
        da, db, ea, eb, err = adx, ady, (sgn(dx), 0), (0, sgn(dy)), adx // 2
    else:
        da, db, ea, eb, err = ady, adx, (0, sgn(dy)), (sgn(dx), 0), ady // 2
    end = min(int(scale * da), da)
    x, y, out = x0, y0, []
    for _ in range(end):
        out.append((x, y))
        x, y = x + ea[0], y + ea[1]
        err += db
        if err >= da:
            x, y = x + eb[0], y + eb[1]
            err -= da
    out.append((x, y))
    return out


def winding_inside(poly: np.ndarray, p: tuple[float, float]) -> bool:
    """Winding-number test (a different algorithm from the even-odd crossing count)."""
    wn = 0
    n = len(poly)
    for i in range(n):
        (x0, y0), (x1, y1) = poly[i], poly[(i + 1) % n]
        cross = (x1 - x0) * (p[1] - y0) - (p[0] - x0) * (y1 - y0)
        if y0 <= p[1] < y1 and cross > 0:
            wn += 1
        elif y1 <= p[1] < y0 and cross < 0:
            wn -= 1
    return wn != 0


# ----------------------------------------------------------------------------- radii


def test_robot_radii() -> None:
    # The nearest edge point is the corner (0.123, 0.1325) of the lidar's cut-out;
    # the farthest vertices are the castor's (-0.752, +-0.115).
    assert fpt.inscribed_radius(ROBOT) == pytest.approx(math.hypot(0.123, 0.1325), abs=1e-12)
    assert fpt.circumscribed_radius(ROBOT) == pytest.approx(math.hypot(0.752, 0.115), abs=1e-12)
    assert 0.18 < fpt.inscribed_radius(ROBOT) < 0.181
    assert 0.76 < fpt.circumscribed_radius(ROBOT) < 0.761


def test_radii_of_simple_shapes() -> None:
    square = [[1, 1], [-1, 1], [-1, -1], [1, -1]]
    assert fpt.inscribed_radius(square) == pytest.approx(1.0)
    assert fpt.circumscribed_radius(square) == pytest.approx(math.sqrt(2))
    # base_link near the front edge, as on the robot
    rect = [[0.1, -1], [0.1, 1], [-2, 1], [-2, -1]]
    assert fpt.inscribed_radius(rect) == pytest.approx(0.1)
    assert fpt.circumscribed_radius(rect) == pytest.approx(math.hypot(2, 1))
    # the distance is to edge *segments*: the line through (1,0)-(2,1) passes at
    # 1/sqrt(2) from the origin, but its nearest point lies off the segment
    tri = [[1, 0], [2, 1], [2, -1]]
    assert fpt.inscribed_radius(tri) == pytest.approx(1.0)
    # clockwise order gives the same radii
    assert fpt.inscribed_radius(ROBOT[::-1]) == pytest.approx(fpt.inscribed_radius(ROBOT))


def test_bad_footprints_are_named() -> None:
    with pytest.raises(InputError, match="at least 3 points"):
        fpt.inscribed_radius([[0, 0], [1, 1]])
    with pytest.raises(InputError, match=r"point 1 is not finite"):
        fpt.circumscribed_radius([[0, 0], [np.nan, 1], [1, 0]])
    with pytest.raises(InputError, match=r"shape \(N, 2\)"):
        fpt.pad([[0, 0, 0], [1, 1, 1], [1, 0, 0]], 0.1)


# ----------------------------------------------------------------------------- padding, placing


def test_pad_moves_vertices_along_both_axes() -> None:
    padded = fpt.pad([[1, 1], [-1, 1], [-1, -1], [1, -1]], 0.1)
    np.testing.assert_allclose(padded, [[1.1, 1.1], [-1.1, 1.1], [-1.1, -1.1], [1.1, -1.1]])
    # sign(0) = 0: a vertex on an axis only moves away from the other axis
    np.testing.assert_allclose(fpt.pad([[0, 1], [-1, -1], [1, -1]], 0.1)[0], [0.0, 1.1])
    robot = fpt.pad(ROBOT, 0.01)
    np.testing.assert_allclose(robot[6], [0.0, -0.33])  # [0.0, -0.32]
    np.testing.assert_allclose(robot[2], [0.1935, 0.1425])
    # padding the robot moves its nearest edge to the front one, x = 0.1835 + 0.01
    assert fpt.inscribed_radius(robot) == pytest.approx(0.1935)


def test_from_radius_and_from_params() -> None:
    circle = fpt.from_radius(0.46)
    assert circle.shape == (16, 2)
    np.testing.assert_allclose(np.hypot(*circle.T), 0.46)
    np.testing.assert_allclose(circle[0], [0.46, 0.0], atol=1e-15)
    profile = load_profile(missions.path("robots", "reference.yaml"))
    np.testing.assert_allclose(
        fpt.from_params(profile.nav.local_costmap), fpt.pad(ROBOT, 0.01)
    )  # footprint_padding defaults to 0.01, as in costmap_2d
    no_fp = {"footprint": (), "robot_radius": 0.3, "footprint_padding": 0.0}
    np.testing.assert_allclose(np.hypot(*fpt.from_params(no_fp).T), 0.3)


def test_transform_rotates_then_translates() -> None:
    out = fpt.transform(ROBOT, Pose2D(1.0, 2.0, math.pi / 2))
    np.testing.assert_allclose(out[0], [1.0 - 0.32, 2.0 + 0.123])
    batch = fpt.transform(ROBOT, np.array([[1.0, 2.0, math.pi / 2], [0.0, 0.0, 0.0]]))
    assert batch.shape == (2, len(ROBOT), 2)
    np.testing.assert_allclose(batch[0], out)
    np.testing.assert_allclose(batch[1], ROBOT)
    assert fpt.inscribed_radius(out - [1.0, 2.0]) == pytest.approx(fpt.inscribed_radius(ROBOT))


# ----------------------------------------------------------------------------- even-odd


def test_polygon_contains_u_shape() -> None:
    inside = fpt.polygon_contains(U_SHAPE, [[0.5, 2.5], [2.5, 2.5], [1.5, 0.5], [1.5, 2.0]])
    assert inside.tolist() == [True, True, True, False]  # the notch is outside
    pts = np.random.default_rng(3).uniform(-0.5, 3.5, size=(500, 2))
    expect = [winding_inside(U_SHAPE, tuple(p)) for p in pts]
    assert fpt.polygon_contains(U_SHAPE, pts).tolist() == expect
    grid = np.random.default_rng(4).uniform(-0.8, 0.2, size=(20, 25, 2))
    assert fpt.polygon_contains(ROBOT, grid).shape == (20, 25)


# ----------------------------------------------------------------------------- Bresenham


lines = st.tuples(
    *(st.integers(-30, 30) for _ in range(4)), st.one_of(st.none(), st.integers(0, 40))
)


@settings(max_examples=300, deadline=None)
@given(st.lists(lines, min_size=1, max_size=6))
def test_bresenham_matches_costmap_2d(spec: list) -> None:
    starts = np.array([s[:2] for s in spec])
    ends = np.array([s[2:4] for s in spec])
    for cap in {s[4] for s in spec}:
        cells, line = fpt.bresenham(starts, ends, max_cells=cap)
        for k, (x0, y0, x1, y1, _) in enumerate(spec):
            ref = ros_line(x0, y0, x1, y1) if cap is None else ros_line(x0, y0, x1, y1, cap)
            assert [tuple(c) for c in cells[line == k]] == ref
        # the flat, single-origin version visits the same cells
        width = 200
        x0, y0 = spec[0][:2]
        flat = fpt.bresenham_flat((x0 + 100, y0 + 100), ends + 100, width, max_cells=cap)
        ref_cells, _ = fpt.bresenham(np.broadcast_to([x0, y0], ends.shape), ends, max_cells=cap)
        ref_flat = (ref_cells[:, 1] + 100) * width + (ref_cells[:, 0] + 100)
        assert sorted(flat.tolist()) == sorted(ref_flat.tolist())


def test_bresenham_includes_both_ends() -> None:
    cells, _ = fpt.bresenham([[0, 0]], [[5, 2]])
    assert cells[0].tolist() == [0, 0] and cells[-1].tolist() == [5, 2]
    assert len(cells) == 6
    cells, _ = fpt.bresenham([[0, 0]], [[10, 0]], max_cells=4)
    assert cells[:, 0].tolist() == [0, 1, 2, 3, 4]


# ----------------------------------------------------------------------------- rasterising


def test_rasterise_u_shape_is_not_filled_convexly() -> None:
    res = 0.25
    cells = fpt.rasterise(U_SHAPE, resolution=res, origin=(0.0, 0.0), include_outline=False)
    centres = (cells + 0.5) * res
    assert all(winding_inside(U_SHAPE, tuple(c)) for c in centres)
    # every cell whose centre is inside is there: area 7 m^2 = 112 cells
    assert len(cells) == 112
    notch = (centres[:, 0] > 1) & (centres[:, 0] < 2) & (centres[:, 1] > 1)
    assert not notch.any()
    # the outline cells are costmap_2d's Bresenham lines between the vertex cells
    with_outline = {tuple(c) for c in fpt.rasterise(U_SHAPE, resolution=res)}
    vcells = np.floor(U_SHAPE / res).astype(int)
    outline = {
        c
        for i in range(len(vcells))
        for c in ros_line(*vcells[i], *vcells[(i + 1) % len(vcells)])
    }
    assert with_outline == {tuple(c) for c in cells} | outline


def test_rasterise_on_a_grid_clips_and_orders() -> None:
    from navexec.nav_stack.costmap.grid import Costmap2D

    grid = Costmap2D(np.zeros((8, 8), np.uint8), 0.5, origin=(0.0, 0.0))
    cells = fpt.rasterise(U_SHAPE + np.array([2.5, 2.5]), grid)  # partly off the 4 m x 4 m grid
    assert cells.min() >= 0 and cells.max() < 8
    order = cells[:, 1] * 8 + cells[:, 0]
    assert (np.diff(order) > 0).all()  # unique, row-major
    full = fpt.rasterise(U_SHAPE + np.array([2.5, 2.5]), resolution=0.5)
    assert len(full) > len(cells)


def test_rasterised_robot_matches_brute_force() -> None:
    res = 0.025
    placed = fpt.transform(ROBOT, Pose2D(0.31, -0.07, 0.7))
    cells = fpt.rasterise(placed, resolution=res, origin=(-1.0, -1.0), include_outline=False)
    lo = np.floor((placed.min(axis=0) + 1.0) / res).astype(int) - 1
    hi = np.floor((placed.max(axis=0) + 1.0) / res).astype(int) + 1
    expect = {
        (c, r)
        for c in range(lo[0], hi[0] + 1)
        for r in range(lo[1], hi[1] + 1)
        if winding_inside(placed, (-1.0 + (c + 0.5) * res, -1.0 + (r + 0.5) * res))
    }
    assert {tuple(c) for c in cells} == expect
    area = len(cells) * res * res
    shoelace = 0.5 * abs(np.dot(ROBOT[:, 0], np.roll(ROBOT[:, 1], 1)) - np.dot(
        ROBOT[:, 1], np.roll(ROBOT[:, 0], 1)
    ))
    assert area == pytest.approx(shoelace, rel=0.03)


# ----------------------------------------------------------------------------- masks


def test_footprint_masks() -> None:
    res = 0.05
    masks = fpt.FootprintMasks(ROBOT, res)
    assert masks.n_headings == 72 and len(masks.offsets) == 72
    assert masks.bin(0.0) == 0 and masks.bin(2 * math.pi) == 0 and masks.bin(-math.pi / 36) == 71
    assert masks.bin(math.pi / 36 * 0.49) == 0 and masks.bin(math.pi / 36 * 0.51) == 1
    np.testing.assert_array_equal(masks.bin(np.array([0.0, math.pi])), [0, 36])
    # a pose at a cell centre with a bin's heading gives exactly the rasterised footprint
    origin = (-3.0, -2.0)
    pose = Pose2D(-3.0 + 41.5 * res, -2.0 + 17.5 * res, masks.headings[9])
    got = masks.cells(pose, origin=origin)
    expect = fpt.rasterise(fpt.transform(ROBOT, pose), resolution=res, origin=origin)
    assert {tuple(c) for c in got} == {tuple(c) for c in expect}
    # heading 180 deg: the long tail points to +x
    tail = masks.offsets_for(math.pi)
    assert tail[:, 0].max() * res > 0.7 and tail[:, 0].min() * res < -0.1
    for k in (0, 20, 50):
        padded = masks.padded[k]
        assert {tuple(c) for c in padded} == {tuple(c) for c in masks.offsets[k]}
    with pytest.raises(InputError, match="resolution"):
        fpt.FootprintMasks(ROBOT, 0.0)


def _edge_distance_numpy(poly, p):
    """The vectorised formula that the compiled edge distance must equal bit for bit."""
    poly, p = np.asarray(poly, float), np.asarray(p, float)
    px, py = p[..., 0, None], p[..., 1, None]
    ax, ay = poly[:, 0], poly[:, 1]
    dx, dy = np.roll(ax, -1) - ax, np.roll(ay, -1) - ay
    len_sq = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        t = ((px - ax) * dx + (py - ay) * dy) / len_sq
    t = np.where(len_sq > 0.0, np.clip(t, 0.0, 1.0), 0.0)
    return np.sqrt(((px - ax - t * dx) ** 2 + (py - ay - t * dy) ** 2).min(axis=-1))


def test_the_compiled_edge_distance_equals_the_vectorised_formula_bit_for_bit():
    from navexec.nav_stack.footprint import edge_distance

    rng = np.random.default_rng(7)
    for k in range(400):
        n = int(rng.integers(3, 10))
        poly = rng.normal(0.0, 1.0, (n, 2))
        if k % 4 == 0:
            poly = np.round(poly * 4) / 4  # grid corners, collinear runs
            poly[1] = poly[0]  # and a zero-length edge
        pts = rng.normal(0.0, 1.5, (int(rng.integers(1, 40)), 2))
        pts[0] = poly[int(rng.integers(n))]  # on a vertex
        if k % 9 == 0:
            pts[-1] = [np.nan, 0.3]
        got, want = edge_distance(poly, pts), _edge_distance_numpy(poly, pts)
        assert np.array_equal(got, want, equal_nan=True), k
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    assert edge_distance(square, np.zeros((3, 4, 2))).shape == (3, 4)
    assert float(edge_distance(square, [0.5, 0.2])) == pytest.approx(0.2)
