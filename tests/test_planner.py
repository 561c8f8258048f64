"""Tests of the global planner (nav_stack.planner.global_planner): exact costs against an
independent csgraph reference, the ROS parameters' effects on real maps, goal tolerance, unknown
space, orientation modes, the footprint test for the long robot, and the compiled
early-exit search against scipy's full search (nav_stack.planner.search)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.sparse import csgraph

from navexec import missions
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import load_map
from navexec.nav_stack.planner import footprint as planner_footprint
from navexec.nav_stack.planner import search as planner_search
from navexec.nav_stack.planner.footprint import FootprintRaster, blocked_cells, check_path, fit_maps
from navexec.nav_stack.planner.global_planner import (
    BACKWARD,
    FORWARD,
    FORWARDTHENINTERPOLATE,
    INTERPOLATE,
    LEFTWARD,
    NONE,
    RIGHTWARD,
    GlobalPlanner,
    PlannerParams,
    orient_path,
)
from navexec.nav_stack.planner.graph import MOVE_HEADING, MOVES

MAPS = Path(__file__).parent / "data" / "maps"
FOOTPRINT = np.array(
    [[0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325], [0.123, -0.1325],
     [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675], [-0.662, -0.3675], [-0.662, -0.115],
     [-0.752, -0.115], [-0.752, 0.115], [-0.662, 0.115], [-0.662, 0.32]]
)


# --------------------------------------------------------------------------- helpers


def inflated(occupied: np.ndarray, resolution: float, radius: float = 1.0, csf: float = 6.0,
             inscribed: float = 0.18, unknown: np.ndarray | None = None,
             origin: tuple[float, float] = (0.0, 0.0)) -> tuple[Costmap2D, np.ndarray]:
    """A costmap_2d-style inflated costmap of an occupancy mask, and the distance (m) of
    every cell to the nearest occupied one. Written here, independent of the stack."""
    d = ndimage.distance_transform_edt(~occupied) * resolution
    c = np.zeros(occupied.shape)
    near = d <= radius
    c[near] = np.floor(252.0 * np.exp(-csf * (d[near] - inscribed)))
    c[d <= inscribed] = 253
    c[occupied] = 254
    out = c.astype(np.uint8)
    if unknown is not None:
        out[unknown & (out < 253)] = NO_INFORMATION
    return Costmap2D(out, resolution, origin), d


def real_map(name: str) -> tuple[Costmap2D, np.ndarray]:
    grid = load_map(MAPS / f"{name}.yaml")
    return inflated(grid.data >= 100, grid.resolution, unknown=grid.data == -1,
                    origin=grid.origin[:2])


def reference_cost(costmap: Costmap2D, p: PlannerParams, s: tuple[int, int],
                   g: tuple[int, int]) -> float:
    """Shortest-path cost from cell s to cell g (row, col) on an 8-connected graph built
    here from the rule in the planner's docstring, with scipy.sparse.csgraph."""
    c = costmap.data.astype(float)
    passable = costmap.data < p.lethal_cost - 1
    if p.allow_unknown:
        passable |= costmap.data == NO_INFORMATION
    if p.outline_map:
        passable[[0, -1], :] = False
        passable[:, [0, -1]] = False
    tc = np.minimum(p.neutral_cost + p.cost_factor * c, p.lethal_cost - 1)
    h, w = c.shape
    idx = np.arange(h * w).reshape(h, w)
    src, dst, wt = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            for r in range(h):  # rows in Python: small maps only, clear on purpose
                rr = r + dr
                if not 0 <= rr < h:
                    continue
                for col in range(max(0, -dc), min(w, w - dc)):
                    cc = col + dc
                    if not passable[rr, cc]:
                        continue
                    if dr and dc and not (passable[rr, col] and passable[r, cc]):
                        continue
                    src.append(idx[r, col])
                    dst.append(idx[rr, cc])
                    wt.append(math.hypot(dr, dc) * tc[rr, cc])
    graph = sp.csr_matrix((wt, (src, dst)), shape=(h * w, h * w))
    dist = csgraph.dijkstra(graph, indices=idx[s], min_only=True)
    return float(dist[idx[g]])


def reference_cost_fast(costmap: Costmap2D, p: PlannerParams, s: tuple[int, int],
                        g: tuple[int, int]) -> float:
    """The same graph as :func:`reference_cost`, built with array slices for big maps
    (:func:`reference_graph`)."""
    return float(full_search(costmap, p, s)[g])


def cell_of(costmap: Costmap2D, xy) -> tuple[int, int]:
    col, row = costmap.world_to_cell(np.asarray(xy[:2], dtype=float))
    return int(row), int(col)


def centre(costmap: Costmap2D, rc: tuple[int, int], theta: float = 0.0) -> tuple:
    x, y = costmap.cell_to_world([rc[1], rc[0]])
    return (float(x), float(y), theta)


def assert_valid_path(result, costmap: Costmap2D, p: PlannerParams) -> None:
    """Consecutive cells are neighbours, every cell after the start is passable, and the
    reported cost is the docstring's sum over the path's cells."""
    cells = np.array([cell_of(costmap, xy) for xy in result.path])
    steps = np.abs(np.diff(cells, axis=0))
    assert steps.max() <= 1
    vals = costmap.data[cells[1:, 0], cells[1:, 1]]
    ok = (vals < p.lethal_cost - 1) | (p.allow_unknown & (vals == NO_INFORMATION))
    assert ok.all()
    tc = np.minimum(p.neutral_cost + p.cost_factor * vals.astype(float), p.lethal_cost - 1)
    length = np.where(steps[:, 0] & steps[:, 1], math.sqrt(2.0), np.where(steps.any(1), 1, 0))
    assert result.cost == pytest.approx(float(np.sum(length * tc)), rel=1e-12)


# --------------------------------------------------------------------------- exactness


@pytest.mark.parametrize("name", ["depot", "smoothers_world"])
def test_dijkstra_and_astar_match_reference_on_real_maps(name: str) -> None:
    costmap, d = real_map(name)
    p = PlannerParams(neutral_cost=55, cost_factor=0.8, lethal_cost=253)
    planner = GlobalPlanner(p)
    rng = np.random.default_rng(5)
    free = np.argwhere(d > 0.3)
    for _ in range(4):
        a, b = (tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=2))
        ref = reference_cost_fast(costmap, p, a, b)
        dij = planner.make_plan(costmap, centre(costmap, a), centre(costmap, b), "dijkstra")
        ast = planner.make_plan(costmap, centre(costmap, a), centre(costmap, b), "astar")
        if not math.isfinite(ref):
            assert not dij.found and not ast.found
            continue
        assert dij.found and ast.found
        assert dij.cost == pytest.approx(ref, rel=1e-6)
        assert ast.cost == pytest.approx(ref, rel=1e-6)
        assert_valid_path(dij, costmap, p)
        assert_valid_path(ast, costmap, p)


def test_reference_builders_agree() -> None:
    """The two test references are the same graph (the fast one checks the big maps)."""
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([0, 0, 0, 40, 120, 253, 254, 255], np.uint8), size=(14, 17))
    cm = Costmap2D(data, 0.1)
    p = PlannerParams(neutral_cost=20, cost_factor=2.0)
    for s, g in (((2, 2), (11, 14)), ((5, 1), (1, 15))):
        a, b = reference_cost(cm, p, s, g), reference_cost_fast(cm, p, s, g)
        assert a == b or (math.isinf(a) and math.isinf(b))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    density=st.floats(0.0, 0.45),
    allow_unknown=st.booleans(),
    neutral=st.integers(1, 120),
    factor=st.floats(0.0, 5.0),
)
def test_random_maps_match_reference(seed, density, allow_unknown, neutral, factor) -> None:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(4, 16, size=2)
    data = rng.integers(0, 252, size=(h, w)).astype(np.uint8)
    blocked = rng.random((h, w)) < density
    data[blocked] = rng.choice(np.array([253, 254, 255], np.uint8), size=int(blocked.sum()))
    cm = Costmap2D(data, 0.05)
    p = PlannerParams(neutral_cost=neutral, cost_factor=factor, allow_unknown=allow_unknown,
                      outline_map=bool(rng.integers(2)))
    s = (int(rng.integers(h)), int(rng.integers(w)))
    g = (int(rng.integers(h)), int(rng.integers(w)))
    data[s] = 0  # a start in a lethal cell is refused; that case is tested on its own
    ref = reference_cost(cm, p, s, g)
    planner = GlobalPlanner(p)
    for name in ("dijkstra", "astar"):
        r = planner.make_plan(cm, centre(cm, s), centre(cm, g), name)
        if s == g:
            assert r.found and r.cost == 0.0
        elif math.isfinite(ref):
            assert r.found, r.reason
            assert r.cost == pytest.approx(ref, rel=1e-6)
            assert_valid_path(r, cm, p)
        else:
            assert not r.found and r.reason


def test_changed_costmap_replans_like_a_fresh_planner() -> None:
    """The planner keeps its edge weights between plans; a changed costmap must give
    the same plan as a new planner (the weights are patched where cells changed)."""
    costmap, _ = real_map("depot")
    p = PlannerParams(neutral_cost=55, cost_factor=0.8)
    start, goal = (17.125, 0.875, 0.0), (14.225, 4.375, 0.0)
    kept = GlobalPlanner(p)
    first = kept.make_plan(costmap, start, goal)
    changed = costmap.copy()
    mid = cell_of(changed, first.path[len(first.path) // 2])
    changed.data[mid[0] - 3 : mid[0] + 4, mid[1] - 3 : mid[1] + 4] = LETHAL_OBSTACLE
    again = kept.make_plan(changed, start, goal)
    fresh = GlobalPlanner(p).make_plan(changed, start, goal)
    assert again.found and fresh.found
    assert again.cost == pytest.approx(fresh.cost, rel=1e-12)
    assert again.cost > first.cost
    assert again.cost == pytest.approx(reference_cost_fast(changed, p, cell_of(changed, start),
                                                           cell_of(changed, goal)), rel=1e-6)


# --------------------------------------------------------------------------- ROS parameters

ROUTES = {
    "depot": [((17.125, 0.875), (14.225, 4.375)), ((14.525, 1.325), (24.725, 7.225))],
    "smoothers_world": [((5.275, 0.775), (7.575, 4.575)), ((11.375, 4.475), (14.325, 13.025))],
}


def interior_clearance(result, d: np.ndarray, costmap: Costmap2D) -> float:
    """Smallest obstacle distance along the path, away from the start and the goal."""
    p = result.path[:, :2]
    away = (np.hypot(*(p - p[0]).T) > 0.8) & (np.hypot(*(p - p[-1]).T) > 0.8)
    cells = costmap.world_to_cell(p[away])
    return float(d[cells[:, 1], cells[:, 0]].min())


@pytest.mark.parametrize("name", sorted(ROUTES))
def test_raising_cost_factor_raises_clearance(name: str) -> None:
    costmap, d = real_map(name)
    for s, g in ROUTES[name]:
        clear = []
        for factor in (0.1, 3.0):
            r = GlobalPlanner(PlannerParams(neutral_cost=55, cost_factor=factor)).make_plan(
                costmap, (*s, 0.0), (*g, 0.0))
            assert r.found
            clear.append(interior_clearance(r, d, costmap))
        assert clear[1] > clear[0] + 0.2


@pytest.mark.parametrize("name", sorted(ROUTES))
def test_neutral_cost_trades_length_against_clearance(name: str) -> None:
    """Cost = neutral · length + cost_factor · (inflation along the path), so for exact
    minimum-cost paths a higher neutral_cost can only shorten the path and a lower one
    only lengthen it: (n_a − n_b)(L_a − L_b) <= 0. (navigation.md says lowering
    neutral_cost gives straighter paths; for length the exchange argument says the
    opposite, see the module docstring of nav_stack.planner.global_planner.)"""
    costmap, _ = real_map(name)
    for s, g in ROUTES[name]:
        lengths = []
        for neutral in (150, 55, 10):
            r = GlobalPlanner(PlannerParams(neutral_cost=neutral, cost_factor=3.0)).make_plan(
                costmap, (*s, 0.0), (*g, 0.0))
            assert r.found
            lengths.append(r.length_m)
        assert lengths[0] <= lengths[1] + 1e-9 <= lengths[2] + 2e-9
        assert lengths[0] < lengths[2] - 0.2


def test_params_from_the_reference_profile() -> None:
    prof = load_profile(missions.path("robots", "reference.yaml"))
    p = PlannerParams.from_section(prof.nav.global_planner)
    assert (p.lethal_cost, p.neutral_cost, p.cost_factor, p.orientation_mode) == (253, 55, 0.8, 0)
    planner = GlobalPlanner.from_section(prof.nav.global_planner)
    assert planner.params == p


def test_bad_params_are_named() -> None:
    with pytest.raises(InputError, match="orientation_mode"):
        PlannerParams(orientation_mode=9)
    with pytest.raises(InputError, match="neutral_cost"):
        PlannerParams(neutral_cost=-1)
    with pytest.raises(InputError, match="planner"):
        GlobalPlanner().make_plan(Costmap2D.empty(1, 1, 0.1), (0.5, 0.5, 0), (0.6, 0.6, 0),
                                  "bfs")
    with pytest.raises(InputError, match="start"):
        GlobalPlanner().make_plan(Costmap2D.empty(1, 1, 0.1), (math.nan, 0.5, 0), (0.6, 0.6, 0))


# --------------------------------------------------------------------------- goals, unknown


def room(width=60, height=40, res=0.05) -> np.ndarray:
    occ = np.zeros((height, width), bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    return occ


def test_goal_in_obstacle_needs_default_tolerance() -> None:
    occ = room()
    occ[15:25, 35:45] = True  # a block; the goal is inside it
    cm, _ = inflated(occ, 0.05, radius=0.3, inscribed=0.1)
    start, goal = (0.5, 1.0, 0.0), (2.0, 1.0, 1.0)
    strict = GlobalPlanner(PlannerParams(default_tolerance=0.0)).make_plan(cm, start, goal)
    assert not strict.found
    assert "blocked cell" in strict.reason and "(2.000, 1.000)" in strict.reason
    too_small = GlobalPlanner(PlannerParams(default_tolerance=0.2)).make_plan(cm, start, goal)
    assert not too_small.found and "default_tolerance 0.2" in too_small.reason
    tol = 0.6
    r = GlobalPlanner(PlannerParams(default_tolerance=tol)).make_plan(cm, start, goal)
    assert r.found and r.goal is not None
    end = r.path[-1]
    dist = math.hypot(end[0] - goal[0], end[1] - goal[1])
    assert dist <= tol
    assert end[2] == pytest.approx(goal[2])
    # nearest: no passable cell centre is closer to the goal
    tc_ok = cm.data < 252
    rows, cols = np.nonzero(tc_ok)
    xy = cm.cell_to_world(np.stack([cols, rows], axis=1))
    assert dist <= np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1]).min() + 1e-9


def test_enclosed_goal_is_unreachable() -> None:
    occ = room()
    occ[10:30, 30] = occ[10:30, 50] = True
    occ[10, 30:51] = occ[29, 30:51] = True  # a closed box
    cm, _ = inflated(occ, 0.05, radius=0.2, inscribed=0.1)
    r = GlobalPlanner().make_plan(cm, (0.5, 1.0, 0.0), (2.0, 1.0, 0.0))
    assert not r.found and "unreachable" in r.reason


def test_allow_unknown() -> None:
    """The only way through is a strip of unknown cells: allowed, at the unknown cost."""
    occ = room()
    occ[:, 30] = True
    unknown = np.zeros_like(occ)
    unknown[5:35, 26:35] = True
    occ[5:35, 30] = False
    cm, _ = inflated(occ, 0.05, radius=0.1, inscribed=0.05, unknown=unknown)
    start, goal = (0.5, 1.0, 0.0), (2.5, 1.0, 0.0)
    p_on = PlannerParams(allow_unknown=True, neutral_cost=50, cost_factor=3.0)
    on = GlobalPlanner(p_on).make_plan(cm, start, goal)
    assert on.found
    assert on.cost == pytest.approx(reference_cost(cm, p_on, cell_of(cm, start),
                                                   cell_of(cm, goal)), rel=1e-9)
    cells = np.array([cell_of(cm, xy) for xy in on.path])
    assert np.any(cm.data[cells[:, 0], cells[:, 1]] == NO_INFORMATION)
    off = GlobalPlanner(PlannerParams(allow_unknown=False)).make_plan(cm, start, goal)
    assert not off.found and "unreachable" in off.reason


def test_start_and_goal_errors() -> None:
    cm, _ = inflated(room(), 0.05, radius=0.2, inscribed=0.1)
    planner = GlobalPlanner()
    off = planner.make_plan(cm, (-1.0, 1.0, 0.0), (1.0, 1.0, 0.0))
    assert not off.found and "start" in off.reason and "off the costmap" in off.reason
    off = planner.make_plan(cm, (1.0, 1.0, 0.0), (1.0, 9.0, 0.0))
    assert not off.found and "goal" in off.reason and "off the costmap" in off.reason
    lethal = planner.make_plan(cm, (0.01, 1.0, 0.0), (1.0, 1.0, 0.0))
    assert not lethal.found and "start in lethal cell" in lethal.reason
    same = GlobalPlanner(PlannerParams(orientation_mode=NONE)).make_plan(
        cm, (1.01, 1.01, 0.3), (1.02, 1.03, 1.2))
    assert same.found and same.cost == 0.0 and len(same.path) == 2
    np.testing.assert_allclose(same.path, [[1.01, 1.01, 0.3], [1.02, 1.03, 1.2]], atol=1e-12)


# --------------------------------------------------------------------------- orientation


def l_path() -> np.ndarray:
    """10 points east, then 10 points north (0.1 m apart)."""
    east = np.stack([np.arange(10) * 0.1, np.zeros(10)], axis=1)
    north = np.stack([np.full(10, 0.9), 0.1 + np.arange(10) * 0.1], axis=1)
    return np.vstack([east, north])


@pytest.mark.parametrize(
    ("mode", "shift"), [(FORWARD, 0.0), (BACKWARD, math.pi), (LEFTWARD, -math.pi / 2),
                        (RIGHTWARD, math.pi / 2)]
)
def test_orientation_along_the_path(mode: int, shift: float) -> None:
    xy = l_path()
    th = orient_path(xy, start_theta=2.0, goal_theta=-1.0, mode=mode)
    expected_east = math.remainder(0.0 + shift, 2 * math.pi)
    expected_north = math.remainder(math.pi / 2 + shift, 2 * math.pi)
    np.testing.assert_allclose(np.cos(th[:8] - expected_east), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cos(th[11:-1] - expected_north), 1.0, atol=1e-12)
    assert th[-1] == pytest.approx(-1.0)


def test_orientation_none_and_interpolate() -> None:
    xy = l_path()
    none = orient_path(xy, 2.0, -1.0, NONE)
    assert none[0] == pytest.approx(2.0) and none[-1] == pytest.approx(-1.0)
    assert np.all(none[1:-1] == 0.0)
    inter = orient_path(xy, 0.5, 2.5, INTERPOLATE)
    np.testing.assert_allclose(inter, np.linspace(0.5, 2.5, len(xy)), atol=1e-12)
    # the short way round: from 3.0 to -3.0 is +0.28 rad, not -6
    wrap = orient_path(xy, 3.0, -3.0, INTERPOLATE)
    steps = np.diff(np.unwrap(wrap))
    np.testing.assert_allclose(steps, (2 * math.pi - 6.0) / (len(xy) - 1), atol=1e-12)


def test_orientation_forward_then_interpolate() -> None:
    xy = l_path()
    th = orient_path(xy, 1.0, math.pi, FORWARDTHENINTERPOLATE)
    assert th[0] == pytest.approx(1.0)
    np.testing.assert_allclose(th[1:8], 0.0, atol=1e-12)  # forward on the first leg
    last_leg = th[10:]  # turns evenly from the leg's heading to the goal's
    steps = np.diff(np.unwrap(last_leg))
    np.testing.assert_allclose(steps, steps[0], atol=1e-9)
    assert np.unwrap(last_leg)[-1] == pytest.approx(math.pi)


def test_orientation_window_smooths_a_staircase() -> None:
    xy = np.cumsum(np.tile([[0.1, 0.0], [0.0, 0.1]], (10, 1)), axis=0)  # 45° staircase
    raw = orient_path(xy, 0.0, 0.0, FORWARD, window=1)
    wide = orient_path(xy, 0.0, 0.0, FORWARD, window=4)
    assert np.ptp(wide[4:-5]) < 0.3 * np.ptp(raw[4:-5])
    np.testing.assert_allclose(wide[4:-5], math.pi / 4, atol=0.25)


def test_plan_headings_follow_the_mode() -> None:
    cm, _ = inflated(room(), 0.05, radius=0.2, inscribed=0.1)
    start, goal = (0.5, 1.0, 0.4), (2.5, 1.0, -0.7)
    fwd = GlobalPlanner(PlannerParams(orientation_mode=FORWARD)).make_plan(cm, start, goal)
    assert fwd.path[-1, 2] == pytest.approx(-0.7)
    np.testing.assert_allclose(fwd.path[2:-2, 2], 0.0, atol=1e-9)  # straight east
    none = GlobalPlanner(PlannerParams(orientation_mode=NONE)).make_plan(cm, start, goal)
    assert none.path[0, 2] == pytest.approx(0.4) and none.path[-1, 2] == pytest.approx(-0.7)
    np.testing.assert_allclose(none.path[:, :2], fwd.path[:, :2])
    np.testing.assert_allclose(none.path[[0, -1], :2], [start[:2], goal[:2]])


# --------------------------------------------------------------------------- footprint


def wall_with_gaps(narrow: float = 0.5, wide: float = 1.5, res: float = 0.05):
    """A 9 m × 7 m room split by a wall at x = 4.5 m with a narrow gap (centred at
    y = 1.5 m) and a wide one (centred at y = 5.5 m)."""
    w, h = round(9.0 / res), round(7.0 / res)
    occ = room(w, h)
    col = round(4.5 / res)
    occ[:, col : col + 2] = True
    for yc, width in ((1.5, narrow), (5.5, wide)):
        r0, r1 = round((yc - width / 2) / res), round((yc + width / 2) / res)
        occ[r0:r1, col : col + 2] = False
    return inflated(occ, res, radius=0.6, csf=6.0, inscribed=0.18)


def test_raster_covers_the_polygon() -> None:
    ras = FootprintRaster(FOOTPRINT, 0.05, n_headings=72)
    for k in (0, 9, 18, 45):
        cells = ras.offsets[k]
        area = len(cells) * 0.05**2
        assert 0.55 <= area <= 0.85  # polygon area 0.573 m² plus its outline cells
    # heading 0: the tail reaches x = -0.752 (15 cells back), the nose x = 0.1835
    c0 = ras.offsets[0]
    assert c0[:, 1].min() == -15 and c0[:, 1].max() == 4
    # heading pi/2: the tail points to -y
    c18 = ras.offsets[18]
    assert c18[:, 0].min() == -15 and c18[:, 0].max() == 4


def test_check_path_reports_what_the_body_touches() -> None:
    cm = Costmap2D.empty(4.0, 4.0, 0.05)
    free = check_path([[2.0, 2.0, 0.0]], cm, FOOTPRINT)
    assert free == []
    cm.data[40, 26] = LETHAL_OBSTACLE  # 0.65 m behind base_link at (2, 2): under the body
    hit = check_path([[2.0, 2.0, 0.0], [2.0, 2.0, math.pi]], cm, FOOTPRINT, sweep=False)
    assert [(c.index, c.max_cost) for c in hit] == [(0, LETHAL_OBSTACLE)]
    assert hit[0].pose == Pose2D(2.0, 2.0, 0.0)
    # turning in place from pi to 0 sweeps the tail through the obstacle
    swept = check_path([[2.0, 2.0, math.pi], [2.0, 2.0, 0.1]], cm, FOOTPRINT)
    assert [c.index for c in swept] == [1]
    edge = check_path([[0.3, 2.0, 0.0]], Costmap2D.empty(4.0, 4.0, 0.05), FOOTPRINT)
    assert [(c.index, c.max_cost) for c in edge] == [(0, NO_INFORMATION)]  # tail off the map
    unk = Costmap2D.empty(4.0, 4.0, 0.05)
    unk.data[40, 26] = NO_INFORMATION
    assert check_path([[2.0, 2.0, 0.0]], unk, FOOTPRINT, unknown_is_obstacle=False) == []
    assert len(check_path([[2.0, 2.0, 0.0]], unk, FOOTPRINT)) == 1


def test_narrow_gap_fits_a_circle_but_not_the_robot() -> None:
    cm, _ = wall_with_gaps()
    start, goal = (1.5, 1.5, 0.0), (7.5, 1.5, 0.0)
    p = PlannerParams(neutral_cost=55, cost_factor=0.8, orientation_mode=FORWARD)
    plain = GlobalPlanner(p).make_plan(cm, start, goal)
    assert plain.found
    crossing = plain.path[np.argmin(np.abs(plain.path[:, 0] - 4.55))]
    assert abs(crossing[1] - 1.5) < 0.3  # the centre-point planner takes the narrow gap
    conflicts = check_path(plain.path, cm, FOOTPRINT)
    assert conflicts
    assert all(abs(c.pose.x - 4.55) < 1.0 for c in conflicts)
    assert max(c.max_cost for c in conflicts) == LETHAL_OBSTACLE

    checked = GlobalPlanner(p, footprint=FOOTPRINT, footprint_mode="check").make_plan(
        cm, start, goal)
    np.testing.assert_allclose(checked.path, plain.path)
    assert checked.footprint_conflicts and not checked.footprint_replanned

    fitted = GlobalPlanner(p, footprint=FOOTPRINT).make_plan(cm, start, goal)
    assert fitted.found and fitted.footprint_replanned
    assert fitted.footprint_conflicts == []
    crossing = fitted.path[np.argmin(np.abs(fitted.path[:, 0] - 4.55))]
    assert abs(crossing[1] - 5.5) < 0.5  # through the wide gap
    assert fitted.cost > plain.cost
    assert check_path(fitted.path, cm, FOOTPRINT) == []


def test_no_way_for_the_body_keeps_the_path_and_says_so() -> None:
    cm, _ = wall_with_gaps(narrow=0.5, wide=0.55)
    p = PlannerParams(orientation_mode=FORWARD)
    r = GlobalPlanner(p, footprint=FOOTPRINT).make_plan(cm, (1.5, 1.5, 0.0), (7.5, 1.5, 0.0))
    assert r.found and r.footprint_replanned
    assert r.footprint_conflicts
    assert "footprint does not fit" in r.reason


# --------------------------------------------------------------------------- early exit


def reference_graph(costmap: Costmap2D, p: PlannerParams, fit: np.ndarray | None = None,
                    start: tuple[int, int] | None = None) -> sp.csr_matrix:
    """The graph of :func:`reference_cost_fast` as a matrix; with ``fit`` (``(8, h, w)``
    fit maps in nav_stack.planner.graph.MOVES order) a step in direction d also needs ``fit[d]``
    at both of its cells, except at ``start``, the cell it leaves from."""
    data = costmap.data
    passable = data < p.lethal_cost - 1
    if p.allow_unknown:
        passable |= data == NO_INFORMATION
    if p.outline_map:
        passable[[0, -1], :] = False
        passable[:, [0, -1]] = False
    tc = np.minimum(p.neutral_cost + p.cost_factor * data.astype(float), p.lethal_cost - 1)
    h, w = data.shape
    idx = np.arange(h * w).reshape(h, w)
    src, dst, wt = [], [], []
    for d, (dr, dc, length) in enumerate(MOVES):
        rs = slice(max(0, -dr), h - max(0, dr))
        cs = slice(max(0, -dc), w - max(0, dc))
        rt = slice(max(0, dr), h - max(0, -dr))
        ct = slice(max(0, dc), w - max(0, -dc))
        ok = passable[rt, ct].copy()
        if dr and dc:
            ok &= passable[rt, cs] & passable[rs, ct]
        if fit is not None:
            leave = fit[d][rs, cs].copy()
            if start is not None:
                leave[idx[rs, cs] == idx[start]] = True
            ok &= leave & fit[d][rt, ct]
        src.append(idx[rs, cs][ok])
        dst.append(idx[rt, ct][ok])
        wt.append(length * tc[rt, ct][ok])
    return sp.csr_matrix(
        (np.concatenate(wt), (np.concatenate(src), np.concatenate(dst))), shape=(h * w, h * w)
    )


def full_search(costmap: Costmap2D, p: PlannerParams, s: tuple[int, int], **kw) -> np.ndarray:
    """scipy's Dijkstra over the whole reference graph from ``s``: every cell's cost."""
    graph = reference_graph(costmap, p, start=s, **kw)
    dist = csgraph.dijkstra(graph, indices=s[0] * costmap.width + s[1], min_only=True)
    return dist.reshape(costmap.data.shape)


def warehouse() -> tuple[Costmap2D, np.ndarray]:
    return real_map("warehouse")


EARLY_PARAMS = [
    PlannerParams(neutral_cost=55, cost_factor=0.8),
    PlannerParams(neutral_cost=10, cost_factor=3.0, allow_unknown=False, lethal_cost=200),
]


@pytest.mark.parametrize("name", ["depot", "smoothers_world", "tb3_sandbox", "warehouse"])
@pytest.mark.parametrize("pi", range(len(EARLY_PARAMS)))
def test_early_exit_matches_the_full_search(name: str, pi: int) -> None:
    """Dijkstra and A* stop at the goal; their costs are the full scipy search's, for
    near and far goals, reachable or not, on real maps."""
    costmap, d = real_map(name)
    p = EARLY_PARAMS[pi]
    planner = GlobalPlanner(p)
    rng = np.random.default_rng(11 + pi)
    free = np.argwhere((d > 0.25) & (costmap.data < p.lethal_cost - 1))
    starts = [tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=2)]
    for s in starts:
        ref = full_search(costmap, p, s)
        far = np.unravel_index(np.argmax(np.where(np.isfinite(ref), ref, -1)), ref.shape)
        goals = [tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=3)]
        goals.append((int(far[0]), int(far[1])))
        for g in goals:
            for name_ in ("dijkstra", "astar"):
                r = planner.make_plan(costmap, centre(costmap, s), centre(costmap, g), name_)
                if not math.isfinite(ref[g]):
                    assert not r.found
                    why = ("unreachable", "boxed in", "blocked cell")
                    assert any(w in r.reason for w in why), r.reason
                    continue
                assert r.found, r.reason
                assert r.cost == pytest.approx(ref[g], rel=1e-9)
                assert_valid_path(r, costmap, p)
                assert r.expansions <= np.count_nonzero(np.isfinite(ref))


def test_early_exit_settles_less() -> None:
    """A short route on the big map settles a small share of it, and A* settles fewer
    cells than Dijkstra on the long one."""
    costmap, _ = warehouse()
    p = PlannerParams(neutral_cost=55, cost_factor=0.8)
    planner = GlobalPlanner(p)
    short = planner.make_plan(costmap, (0.0, 0.0, 0.0), (3.0, 4.0, 0.0), "dijkstra")
    assert short.found and short.expansions < 0.05 * costmap.data.size
    dij = planner.make_plan(costmap, (-13.4, -23.4, 0.0), (13.5, 23.6, 0.0), "dijkstra")
    ast = planner.make_plan(costmap, (-13.4, -23.4, 0.0), (13.5, 23.6, 0.0), "astar")
    assert dij.cost == pytest.approx(ast.cost, rel=1e-12)
    assert ast.expansions < 0.7 * dij.expansions


def nearest_reachable(costmap: Costmap2D, ref: np.ndarray, goal, tol: float):
    """Brute force: the reachable cell nearest to ``goal`` within ``tol`` (ties: the
    cheaper cell), by the full search's costs ``ref``."""
    rows, cols = np.nonzero(np.isfinite(ref))
    xy = costmap.cell_to_world(np.stack([cols, rows], axis=1))
    dist = np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1])
    ok = dist <= tol
    if not np.any(ok):
        return None
    rows, cols, dist = rows[ok], cols[ok], dist[ok]
    near = np.flatnonzero(dist == dist.min())
    cost = costmap.data[rows[near], cols[near]]
    k = near[int(np.argmin(cost))]
    return int(rows[k]), int(cols[k])


@pytest.mark.parametrize("name", ["depot", "tb3_sandbox"])
def test_moved_goals_match_the_full_search(name: str) -> None:
    """Goals in walls and goals the start cannot reach move by default_tolerance to the
    nearest reachable cell, and the path there costs what the full search says."""
    costmap, d = real_map(name)
    tol = 0.4
    p = PlannerParams(neutral_cost=55, cost_factor=0.8, default_tolerance=tol)
    planner = GlobalPlanner(p)
    rng = np.random.default_rng(2)
    free = np.argwhere(d > 0.3)
    s = tuple(int(v) for v in free[rng.integers(len(free))])
    ref = full_search(costmap, p, s)
    walls = np.argwhere(costmap.data == 254)
    lost = np.argwhere((~np.isfinite(ref)) & (costmap.data < 252))  # passable, unreachable
    goals = [tuple(int(v) for v in walls[i]) for i in rng.integers(len(walls), size=4)]
    goals += [tuple(int(v) for v in lost[i]) for i in rng.integers(len(lost), size=3)]
    moved = 0
    for g in goals:
        goal = centre(costmap, g, 0.5)
        want = nearest_reachable(costmap, ref, goal[:2], tol)
        for name_ in ("dijkstra", "astar"):
            r = planner.make_plan(costmap, centre(costmap, s), goal, name_)
            if want is None:
                assert not r.found and "default_tolerance 0.4" in r.reason
                continue
            assert r.found, r.reason
            assert r.goal is not None and cell_of(costmap, r.path[-1]) == want
            assert r.cost == pytest.approx(ref[want], rel=1e-9)
            moved += 1
    assert moved >= 4


def test_fitted_path_matches_the_full_search_of_the_fit_graph() -> None:
    """Where the body does not fit, the second search's cost is the full scipy search's
    over the graph with the footprint rule, also when the way round is long (the search
    windows have to grow)."""
    for wide_at, narrow in ((5.5, 0.5), (6.2, 0.45)):
        res = 0.05
        w, h = round(9.0 / res), round(7.0 / res)
        occ = room(w, h)
        col = round(4.5 / res)
        occ[:, col : col + 2] = True
        for yc, width in ((1.5, narrow), (wide_at, 1.5)):
            r0, r1 = round((yc - width / 2) / res), round((yc + width / 2) / res)
            occ[r0:r1, col : col + 2] = False
        cm, _ = inflated(occ, res, radius=0.6, csf=6.0, inscribed=0.18)
        p = PlannerParams(neutral_cost=55, cost_factor=0.8, orientation_mode=FORWARD)
        start, goal = (1.5, 1.5, 0.0), (7.5, 1.5, 0.0)
        raster = FootprintRaster(FOOTPRINT, res)
        fit = fit_maps(blocked_cells(cm), raster, MOVE_HEADING)
        s, g = cell_of(cm, start), cell_of(cm, goal)
        ref = full_search(cm, p, s, fit=fit)
        for name_ in ("dijkstra", "astar"):
            r = GlobalPlanner(p, footprint=FOOTPRINT).make_plan(cm, start, goal, name_)
            assert r.found and r.footprint_replanned
            assert r.cost == pytest.approx(ref[g], rel=1e-9)
            assert_valid_path(r, cm, p)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), factor=st.sampled_from([0.0, 0.5, 3.0]))
def test_zero_cost_steps_match_reference(seed: int, factor: float) -> None:
    """neutral_cost 0 gives steps that weigh nothing: the search then settles cells
    again where a step improves them, and still matches the reference."""
    rng = np.random.default_rng(seed)
    h, w = rng.integers(4, 16, size=2)
    data = rng.choice(np.array([0, 0, 0, 0, 10, 120, 254], np.uint8), size=(h, w))
    cm = Costmap2D(data, 0.05)
    p = PlannerParams(neutral_cost=0, cost_factor=factor, outline_map=False)
    s = (int(rng.integers(h)), int(rng.integers(w)))
    g = (int(rng.integers(h)), int(rng.integers(w)))
    data[s] = 0
    ref = reference_cost(cm, p, s, g)
    for name_ in ("dijkstra", "astar"):
        r = GlobalPlanner(p).make_plan(cm, centre(cm, s), centre(cm, g), name_)
        if s == g:
            assert r.found and r.cost == 0.0
        elif math.isfinite(ref):
            assert r.found, r.reason
            assert r.cost == pytest.approx(ref, rel=1e-9, abs=1e-9)
        else:
            assert not r.found


def test_small_bucket_ring_grows_and_plans_alike(monkeypatch: pytest.MonkeyPatch) -> None:
    """Buckets that fill up are grown mid-search without changing the result."""
    costmap, _ = real_map("depot")
    p = PlannerParams(neutral_cost=55, cost_factor=0.8)
    start, goal = (14.525, 1.325, 0.0), (24.725, 7.225, 0.0)
    want = GlobalPlanner(p).make_plan(costmap, start, goal)
    monkeypatch.setattr(planner_search, "RING_ROOM", 8)
    for name_ in ("dijkstra", "astar"):
        got = GlobalPlanner(p).make_plan(costmap, start, goal, name_)
        assert got.cost == pytest.approx(want.cost, rel=1e-12)


def test_kept_work_arrays_plan_like_fresh_ones() -> None:
    """One planner for many plans (its work arrays reset between them) plans exactly as
    a new planner each time, down to the cells settled."""
    costmap, d = real_map("smoothers_world")
    p = PlannerParams(neutral_cost=55, cost_factor=0.8, default_tolerance=0.3)
    kept = GlobalPlanner(p)
    rng = np.random.default_rng(4)
    cells = np.argwhere(d > 0.2)
    for i in range(8):
        a, b = (tuple(int(v) for v in cells[j]) for j in rng.integers(len(cells), size=2))
        name_ = ("dijkstra", "astar")[i % 2]
        one = kept.make_plan(costmap, centre(costmap, a), centre(costmap, b), name_)
        new = GlobalPlanner(p).make_plan(costmap, centre(costmap, a), centre(costmap, b), name_)
        assert one.found == new.found and one.expansions == new.expansions
        np.testing.assert_array_equal(one.path, new.path)


def test_kernels_compile_without_a_disk_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where numba finds no writable cache directory (a read-only install), the kernels
    are compiled in memory instead of failing at import."""
    import numba

    real = numba.njit
    calls = []

    def njit(*args, **kw):
        calls.append(kw.get("cache", False))
        if kw.get("cache"):
            raise RuntimeError("cannot cache function 'f': no locator available for file 'x'")
        return real(*args, **kw)

    monkeypatch.setattr(numba, "njit", njit)

    def twice(x):
        return 2 * x

    f = planner_search.jit(twice)
    assert f(21) == 42 and calls == [True, False]


def test_constructing_a_planner_compiles_the_kernels() -> None:
    GlobalPlanner()
    assert planner_search.warm_up.done() and planner_footprint.warm_up.done()
    for kernel in (planner_search._search_kernel, planner_search._walk_kernel,
                   planner_footprint._inside_kernel, planner_footprint._worst_kernel):
        assert kernel.dispatcher.signatures  # compiled (or loaded) for the plans' types


def test_once_runs_a_warm_up_once_waits_for_it_and_retries_after_a_failure():
    """The kernels' warm-ups: one run per process, other threads wait for it, a call
    from inside returns at once, and a run that raised runs again next time."""
    import threading

    from navexec.nav_stack.planner.search import once

    runs: list[str] = []
    fail = [True]
    go = threading.Event()

    @once
    def warm() -> None:
        runs.append(threading.current_thread().name)
        warm()  # re-entrant: returns at once
        if fail[0]:
            fail[0] = False
            raise RuntimeError("first try")
        go.wait()

    with pytest.raises(RuntimeError):
        warm()
    finished: list[str] = []
    threads = [threading.Thread(target=lambda: (warm(), finished.append("done")))
               for _ in range(4)]
    for t in threads:
        t.start()
    threads[0].join(0.2)
    assert finished == []  # all wait while the warm-up runs
    go.set()
    for t in threads:
        t.join()
    assert len(runs) == 2 and finished == ["done"] * 4  # the failed try and one more
    warm()
    assert len(runs) == 2 and warm.done()


def test_a_kernel_cache_numba_cannot_load_is_dropped_and_compiled_anew():
    """A disk cache written under another module layout (an older navexec's
    ``nav_stack.planner.search``) fails to load with an ImportError: the kernel's cache
    is flushed and the call made again, once."""
    from navexec.nav_stack.planner.search import jit

    flushed = []

    class Cache:
        def flush(self) -> None:
            flushed.append(True)

    class Dispatcher:
        _cache = Cache()
        calls = 0

        def __call__(self, x):
            Dispatcher.calls += 1
            if Dispatcher.calls == 1:
                raise ModuleNotFoundError("No module named 'nav_stack'")
            return x + 1

    k = jit(lambda x: x + 1)
    k._compiled = Dispatcher()
    assert k(1) == 2 and flushed == [True]

    class Broken(Dispatcher):
        def __call__(self, x):
            raise ModuleNotFoundError("No module named 'nav_stack'")

    k = jit(lambda x: x + 1)
    k._compiled = Broken()
    with pytest.raises(ModuleNotFoundError):  # a second failure is not hidden
        k(1)
