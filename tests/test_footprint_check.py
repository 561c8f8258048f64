"""The footprint checker: exact collision, an upper bound of the cost, its precomputation.

The reference here rasterises the footprint by plain geometry, one pose at a time: a
cell is under the footprint when the closed polygon and the closed square share a
point (a vertex inside the square, a square corner inside the polygon, or two edges
crossing). The checker must never call free what this calls a collision.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.dwa.scenes import inflate
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.footprint_check import (
    COLLISION,
    OFF_MAP,
    FootprintChecker,
    InflationCostModel,
    circle_cover,
    convex_pieces,
    footprint_radii,
)

#: The reference robot's footprint (base_link, metres).
ROBOT = np.array(
    [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
     [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
     [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
     [-0.662, 0.115], [-0.662, 0.32]]
)  # fmt: skip
RES = 0.025
MODEL = InflationCostModel(0.18, 1.0, 6.0)


# --------------------------------------------------------------------------- reference


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _on_segment(a, b, p, d):
    return (
        (d == 0)
        & (np.minimum(a[..., 0], b[..., 0]) <= p[..., 0])
        & (p[..., 0] <= np.maximum(a[..., 0], b[..., 0]))
        & (np.minimum(a[..., 1], b[..., 1]) <= p[..., 1])
        & (p[..., 1] <= np.maximum(a[..., 1], b[..., 1]))
    )


def segments_meet(p1, p2, q1, q2):
    """Closed segments share a point (vectorised)."""
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    return (
        proper
        | _on_segment(q1, q2, p1, d1)
        | _on_segment(q1, q2, p2, d2)
        | _on_segment(p1, p2, q1, d3)
        | _on_segment(p1, p2, q2, d4)
    )


def point_in_polygon(poly, pts):
    x, y = pts[..., 0], pts[..., 1]
    inside = np.zeros(x.shape, dtype=bool)
    for i in range(len(poly)):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % len(poly)]
        if y1 != y2:
            inside ^= ((y1 > y) != (y2 > y)) & (x < x1 + (y - y1) * (x2 - x1) / (y2 - y1))
    return inside


def placed(footprint, pose):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    fp = np.asarray(footprint, dtype=float)
    return np.stack(
        [pose[0] + c * fp[:, 0] - s * fp[:, 1], pose[1] + s * fp[:, 0] + c * fp[:, 1]], 1
    )


def cells_under(footprint, pose, origin, res):
    """Rows and columns (unbounded) of every cell the closed footprint touches."""
    pw = placed(footprint, pose)
    lo = np.floor((pw.min(axis=0) - origin) / res).astype(int) - 1
    hi = np.floor((pw.max(axis=0) - origin) / res).astype(int) + 1
    cols, rows = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    x0 = origin[0] + cols * res
    y0 = origin[1] + rows * res
    corners = [
        np.stack([x0 + dx * res, y0 + dy * res], -1) for dx, dy in ((0, 0), (1, 0), (1, 1), (0, 1))
    ]
    hit = np.zeros(cols.shape, dtype=bool)
    for v in pw:
        hit |= (x0 <= v[0]) & (v[0] <= x0 + res) & (y0 <= v[1]) & (v[1] <= y0 + res)
    for corner in corners:
        hit |= point_in_polygon(pw, corner)
    for i in range(len(pw)):
        a = np.broadcast_to(pw[i], (*cols.shape, 2))
        b = np.broadcast_to(pw[(i + 1) % len(pw)], (*cols.shape, 2))
        for k in range(4):
            hit |= segments_meet(a, b, corners[k], corners[(k + 1) % 4])
    return rows[hit], cols[hit]


def reference(footprint, pose, costmap):
    """(collides, max cost under the footprint) by plain geometry."""
    origin = np.asarray(costmap.origin, dtype=float)
    rows, cols = cells_under(footprint, pose, origin, costmap.resolution)
    h, w = costmap.data.shape
    off = (rows < 0) | (rows >= h) | (cols < 0) | (cols >= w)
    if off.any():
        return True, None
    vals = costmap.data[rows, cols]
    return bool((vals >= LETHAL_OBSTACLE).any()), int(vals.max())


def collides_nearby(footprint, pose, costmap, eps=1e-6):
    """Whether a pose moved by ``eps`` in some direction collides (for touching cases)."""
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        p = (pose[0] + dx * eps, pose[1] + dy * eps, pose[2])
        if reference(footprint, p, costmap)[0]:
            return True
    return False


def layout(seed, n_cells, n_lines, unknown, size=96):
    """A costmap of scattered lethal cells, wall segments and unknown cells, inflated."""
    rng = np.random.default_rng(seed)
    data = np.zeros((size, size), dtype=np.uint8)
    data[rng.integers(0, size, n_cells), rng.integers(0, size, n_cells)] = LETHAL_OBSTACLE
    for _ in range(n_lines):
        r, c = rng.integers(0, size, 2)
        n = int(rng.integers(3, size // 2))
        if rng.random() < 0.5:
            data[r, c : c + n] = LETHAL_OBSTACLE
        else:
            data[r : r + n, c] = LETHAL_OBSTACLE
    data[rng.integers(0, size, unknown), rng.integers(0, size, unknown)] = NO_INFORMATION
    data = inflate(
        data, RES, MODEL.inscribed_radius, MODEL.inflation_radius, MODEL.cost_scaling_factor
    )
    return Costmap2D(data, RES, (-size * RES / 2, -size * RES / 2))


# --------------------------------------------------------------------------- geometry


def test_circle_cover_covers_the_footprint_and_bulges_at_most_the_bulge():
    cover = circle_cover(ROBOT, bulge=0.04)
    rng = np.random.default_rng(0)
    lo, hi = ROBOT.min(axis=0) - 0.1, ROBOT.max(axis=0) + 0.1
    pts = rng.uniform(lo, hi, size=(20000, 2))
    inside = point_in_polygon(ROBOT, pts)
    edge_t = rng.random(4000)
    k = rng.integers(0, len(ROBOT), 4000)
    edge_pts = ROBOT[k] + edge_t[:, None] * (np.roll(ROBOT, -1, axis=0)[k] - ROBOT[k])
    for p in (pts[inside], edge_pts, ROBOT):
        d = np.hypot(
            p[:, None, 0] - cover.centres[None, :, 0], p[:, None, 1] - cover.centres[None, :, 1]
        )
        assert (d <= cover.radius[None, :]).any(axis=1).all(), (
            "a point of the footprint is uncovered"
        )
    # Every disk stays within the footprint grown by the bulge: sample each disk's rim.
    ang = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    for c, r in zip(cover.centres, cover.radius, strict=True):
        rim = c + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        out = ~point_in_polygon(ROBOT, rim)
        a, b = ROBOT, np.roll(ROBOT, -1, axis=0)
        t = np.clip(
            np.einsum("mij,ij->mi", rim[:, None] - a, b - a) / np.einsum("ij,ij->i", b - a, b - a),
            0,
            1,
        )
        dist = np.hypot(*(rim[:, None] - (a + t[..., None] * (b - a))).transpose(2, 0, 1)).min(
            axis=1
        )
        assert (dist[out] <= 0.04 + 1e-9).all()
    # Inner disks lie inside the footprint.
    for c, r in zip(cover.centres, cover.inner, strict=True):
        rim = c + 0.999 * r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        assert point_in_polygon(ROBOT, rim).all() or r < 1e-9


def test_convex_pieces_tile_the_footprint():
    pieces = convex_pieces(ROBOT)
    area = 0.0
    for p in pieces:
        assert all(_cross(p[k - 1], p[k], p[(k + 1) % len(p)]) > 0 for k in range(len(p)))
        x, y = p[:, 0], p[:, 1]
        area += 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    x, y = ROBOT[:, 0], ROBOT[:, 1]
    assert area == pytest.approx(
        abs(0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))
    )
    pts = np.random.default_rng(1).uniform(ROBOT.min(0), ROBOT.max(0), size=(5000, 2))
    in_any = np.zeros(len(pts), dtype=bool)
    for p in pieces:
        in_any |= point_in_polygon(p, pts)
    np.testing.assert_array_equal(in_any, point_in_polygon(ROBOT, pts))


def test_footprint_radii_follow_costmap_2d():
    inscribed, circumscribed = footprint_radii(ROBOT)
    assert inscribed == pytest.approx(math.hypot(0.123, 0.1325))
    assert circumscribed == pytest.approx(math.hypot(0.752, 0.115))


@pytest.mark.parametrize(
    ("bad", "words"),
    [
        ([[0, 0], [1, 0]], "N >= 3"),
        ([[0, 0], [1, 0], [float("nan"), 1]], "finite"),
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "cross"),
        ([[0, 0], [1, 0], [2, 0]], "no area"),
        ("square", "points"),
    ],
)
def test_bad_footprints_are_refused_with_a_reason(bad, words):
    with pytest.raises(InputError, match=words):
        FootprintChecker(bad, RES)


# --------------------------------------------------------------------------- collision


@pytest.mark.slow
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_cells=st.integers(0, 40),
    n_lines=st.integers(0, 4),
    unknown=st.integers(0, 6),
    with_model=st.booleans(),
)
def test_collision_is_exact_against_plain_geometry(seed, n_cells, n_lines, unknown, with_model):
    cm = layout(seed, n_cells, n_lines, unknown)
    fc = FootprintChecker(ROBOT, RES, cost_model=MODEL if with_model else None)
    fc.prepare(cm)
    rng = np.random.default_rng(seed + 1)
    poses = np.column_stack(
        [rng.uniform(-1.1, 1.1, 40), rng.uniform(-1.1, 1.1, 40), rng.uniform(-np.pi, np.pi, 40)]
    )
    got = fc.costs(poses)
    for pose, cost in zip(poses, got, strict=True):
        hit, true_max = reference(ROBOT, pose, cm)
        if hit:
            assert cost == COLLISION, f"accepted a colliding pose {pose.tolist()}"
        elif cost == COLLISION:
            assert collides_nearby(ROBOT, pose, cm), f"rejected a free pose {pose.tolist()}"
        else:
            assert cost >= min(true_max, 253), "the cost must bound the cost under the footprint"


def test_exact_tier_agrees_with_plain_geometry_next_to_walls():
    """Poses within a few centimetres of walls and posts, where the circle cover cannot
    decide: the exact tier must agree with the reference on every one."""
    data = np.zeros((96, 96), dtype=np.uint8)
    data[60, 10:90] = LETHAL_OBSTACLE
    data[20:70, 75] = LETHAL_OBSTACLE
    data[30, 30] = LETHAL_OBSTACLE
    cm = Costmap2D(data, RES, (-1.2, -1.2))
    fc = FootprintChecker(ROBOT, RES)
    fc.prepare(cm)
    rng = np.random.default_rng(11)
    # Along the wall y = 0.3 (row 60): left side at y + 0.32 within +-5 cm of it.
    n = 150
    poses = np.column_stack(
        [
            rng.uniform(-0.5, 0.5, n),
            0.3 - 0.32 + rng.uniform(-0.05, 0.05, n),
            rng.normal(0, 0.05, n),
        ]
    )
    got = fc.collides(poses)
    assert fc.stats.exact > n // 3  # the exact tier did most of the work
    for pose, hit in zip(poses, got, strict=True):
        ref = reference(ROBOT, pose, cm)[0]
        assert hit == ref or (hit and collides_nearby(ROBOT, pose, cm))


def test_thin_walls_and_single_cells_are_caught_between_the_circles():
    """A one-cell-thick wall or a lone lethal cell just inside the outline, where the
    circle cover cannot decide, is found by the exact tier; one just outside is not."""
    n = 120
    data = np.zeros((n, n), dtype=np.uint8)
    origin = (-1.5, -1.5)
    fc = FootprintChecker(ROBOT, RES)
    # A wall along row 80, whose cells start at y = 0.5; the left side is at y + 0.32.
    walled = data.copy()
    walled[80, :] = LETHAL_OBSTACLE
    cmap = Costmap2D(walled, RES, origin)
    fc.prepare(cmap)
    for gap, expect in ((1e-4, False), (-1e-4, True)):
        pose = (0.0, 0.5 - 0.32 - gap, 0.0)
        assert fc.collides(np.array([pose]))[0] == expect
        assert reference(ROBOT, pose, cmap)[0] == expect
    assert fc.stats.exact == 1  # the circle cover could not tell
    # A lethal cell in the notch beside the front bumper is free; one under the bumper is not.
    d = data.copy()
    notch = (0.15, 0.2)  # in front of (0.123, 0.2), beside the bumper (y <= 0.1325)
    bumper = (0.17, 0.0)
    for (x, y), expect in ((notch, False), (bumper, True)):
        d = data.copy()
        d[int((y + 1.5) / RES), int((x + 1.5) / RES)] = LETHAL_OBSTACLE
        cmap = Costmap2D(d, RES, origin)
        fc.prepare(cmap)
        assert fc.collides(np.array([(0.0, 0.0, 0.0)]))[0] == expect
        assert reference(ROBOT, (0.0, 0.0, 0.0), cmap)[0] == expect


def test_off_map_base_link_and_footprint_off_the_edge():
    cm = Costmap2D(np.zeros((80, 80), dtype=np.uint8), RES, (0.0, 0.0))
    fc = FootprintChecker(ROBOT, RES)
    fc.prepare(cm)
    costs = fc.costs(
        np.array([[-0.01, 1.0, 0.0], [0.3, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.9, 0.0]])
    )
    assert costs[0] == OFF_MAP  # base_link off the map (ROS: footprintCost -7)
    assert costs[1] == COLLISION  # the tail hangs off the left edge
    assert costs[2] >= 0.0
    assert costs[3] == COLLISION  # the side hangs off the top edge


def test_unknown_cells_count_as_collision():
    data = np.zeros((80, 80), dtype=np.uint8)
    data[40, 30] = NO_INFORMATION
    cm = Costmap2D(data, RES, (-1.0, -1.0))
    fc = FootprintChecker(ROBOT, RES)
    fc.prepare(cm)
    assert fc.collides(np.array([[0.0, 0.0, 0.0]]))[0]  # the cell lies under the body
    assert not fc.collides(np.array([[0.0, 0.6, 0.0]]))[0]


def test_prepare_is_required():
    fc = FootprintChecker(ROBOT, RES)
    with pytest.raises(RuntimeError, match="prepare"):
        fc.costs(np.zeros((1, 3)))


# --------------------------------------------------------------------------- cost


def test_cost_bound_is_tight_enough_far_from_obstacles_and_exact_at_zero():
    data = np.zeros((160, 160), dtype=np.uint8)
    data[:, 150:] = LETHAL_OBSTACLE
    cm = Costmap2D(inflate(data, RES, 0.18, 1.0, 6.0), RES, (-2.0, -2.0))
    for model in (MODEL, None):
        fc = FootprintChecker(ROBOT, RES, cost_model=model)
        fc.prepare(cm)
        # The wall's face is at x = 1.75; the robot's bumper is 0.19 m ahead of base_link.
        far = fc.costs(np.array([[-0.2, 0.0, 0.0]]))[0]  # 1.76 m of clearance: beyond inflation
        assert far == 0.0
        near = fc.costs(np.array([[1.2, 0.0, 0.0]]))[0]  # 0.37 m: graded cost
        true = reference(ROBOT, (1.2, 0.0, 0.0), cm)[1]
        assert true <= near <= 253
        slack = 0.04 + RES * math.sqrt(2) + RES  # bulge + discretisation of the bound
        worst = MODEL.cost(max(0.0, 1.75 - 1.2 - 0.1835 - slack), RES)
        assert near <= worst + 1e-9


def test_inflation_cost_model_matches_the_inflation_layer():
    data = np.zeros((100, 100), dtype=np.uint8)
    data[50, 50] = LETHAL_OBSTACLE
    inflated = inflate(data, RES, 0.18, 1.0, 6.0)
    rr, cc = np.mgrid[0:100, 0:100]
    d = np.hypot(rr - 50, cc - 50) * RES
    np.testing.assert_array_equal(MODEL.cost(d, RES).astype(np.uint8), inflated)


# --------------------------------------------------------------------------- trajectories


def test_trajectory_evaluation_agrees_with_pose_by_pose_costs():
    cm = layout(5, 25, 3, 2)
    fc = FootprintChecker(ROBOT, RES, cost_model=MODEL)
    fc.prepare(cm)
    rng = np.random.default_rng(3)
    s, t = 60, 15
    start = np.array([0.0, 0.0, 0.3])
    steps = rng.normal(0.0, 0.05, size=(s, t, 3))
    steps[:, 0] = 0.0
    poses = start + np.cumsum(steps, axis=1)
    lengths = rng.integers(1, t + 1, s)
    for i in range(s):  # pad with the last pose, as rollouts do
        poses[i, lengths[i] :] = poses[i, lengths[i] - 1]
    active = rng.random(s) < 0.8
    for sum_scores in (False, True):
        res = fc.evaluate_trajectories(poses, lengths, active, sum_scores=sum_scores)
        for i in range(s):
            if not active[i]:
                assert not res.valid[i] and np.isnan(res.cost[i])
                continue
            per = fc.costs(poses[i, : lengths[i]])
            bad = per < 0
            assert res.valid[i] == (not bad.any())
            if bad.any():
                first = int(np.argmax(bad))
                if per[first] == OFF_MAP:
                    assert res.off_map[i]
                else:
                    assert res.collision_step[i] == first
            else:
                agg = per.sum() if sum_scores else per.max()
                assert res.cost[i] == pytest.approx(agg, abs=1e-3)


def test_collides_is_costs_below_zero_for_any_input_layout():
    cm = layout(7, 30, 4, 3)
    fc = FootprintChecker(ROBOT, RES, cost_model=MODEL)
    fc.prepare(cm)
    rng = np.random.default_rng(8)
    poses = np.column_stack(
        [rng.uniform(-1.4, 1.4, 400), rng.uniform(-1.4, 1.4, 400), rng.uniform(-4, 4, 400)]
    )
    costs = fc.costs(poses)
    np.testing.assert_array_equal(fc.collides(poses), costs < 0.0)
    frozen = np.asfortranarray(poses)  # another layout, read-only: the same answers
    frozen.flags.writeable = False
    np.testing.assert_array_equal(fc.costs(frozen), costs)
    np.testing.assert_array_equal(fc.costs(poses[::-1])[::-1], costs)
    assert fc.costs(np.zeros((0, 3))).shape == (0,)


def test_prepare_reuses_an_equal_costmap_and_sees_a_change_in_place():
    cm = layout(9, 10, 0, 0)
    fc = FootprintChecker(ROBOT, RES, cost_model=MODEL)
    pose = np.array([[0.0, 0.0, 0.3]])
    fc.prepare(cm)
    free = fc.costs(pose)[0]
    assert free >= 0.0
    arrays = fc._e_bad
    fc.prepare(Costmap2D(cm.data.copy(), cm.resolution, cm.origin))  # the same cells
    assert fc._e_bad is arrays and fc.costs(pose)[0] == free
    cm.data[48, 48] = LETHAL_OBSTACLE  # under base_link, written into the same array
    fc.prepare(cm)
    assert fc._e_bad is not arrays and fc.costs(pose)[0] == COLLISION
    moved = Costmap2D(cm.data, cm.resolution, (cm.origin[0] + 1.5, cm.origin[1]))
    fc.prepare(moved)  # same cells elsewhere: prepared again
    assert fc.costs(pose)[0] == OFF_MAP
