"""Costmap layers and layered costmaps: ROS semantics, checked against plain references."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from navexec import missions
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.costmap.grid import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
)
from navexec.nav_stack.costmap.layered import GlobalCostmap, LayeredCostmap, LocalCostmap
from navexec.nav_stack.costmap.layers import (
    InflationParams,
    ObservationSource,
    ObstacleLayer,
    ObstacleParams,
    StaticParams,
    inflate,
    interpret_map,
    lethal_distance_sq,
    shift_grid,
)
from navexec.nav_stack.errors import ConfigError, InputError, MapError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OccupancyGrid, load_map
from navexec.nav_stack.scan import LaserScan

ROBOT = np.array([
    [0.123, 0.32], [0.123, 0.1325], [0.1835, 0.1325], [0.1835, -0.1325],
    [0.123, -0.1325], [0.123, -0.32], [0.0, -0.32], [0.0, -0.3675],
    [-0.662, -0.3675], [-0.662, -0.115], [-0.752, -0.115], [-0.752, 0.115],
    [-0.662, 0.115], [-0.662, 0.32]])  # fmt: skip
PROFILE = load_profile(missions.path("robots", "reference.yaml"))
# The robot's own ROS file: ROS semantics (the shipped profile adds navexec's
# marking_confirmations, which needs several scans before a cell is marked).
ROS_PROFILE = load_profile(Path(__file__).parent / "data" / "reference_params.yaml")
LD06_MOUNT = Pose2D(0.0958, 0.0, math.pi)  # upside down, 0 deg to the back: 180 deg about z


# ----------------------------------------------------------------------------- references


def ros_line(x0: int, y0: int, x1: int, y1: int, max_length: int) -> list:
    """costmap_2d raytraceLine + bresenham2D, step by step as the C++ does."""
    dx, dy = x1 - x0, y1 - y0
    sgn = lambda v: 1 if v > 0 else -1  # noqa: E731 - costmap_2d's sign()
    dist = math.hypot(dx, dy)
    scale = 1.0 if dist == 0.0 else min(1.0, max_length / dist)
    if abs(dx) >= abs(dy):
        da, db, ea, eb = abs(dx), abs(dy), (sgn(dx), 0), (0, sgn(dy))
    else:
        da, db, ea, eb = abs(dy), abs(dx), (0, sgn(dy)), (sgn(dx), 0)
    err, x, y, out = da // 2, x0, y0, []
    for _ in range(min(int(scale * da), da)):
        out.append((x, y))
        x, y = x + ea[0], y + ea[1]
        err += db
        if err >= da:
            x, y = x + eb[0], y + eb[1]
            err -= da
    out.append((x, y))
    return out


def brute_force_inflation(
    costs: np.ndarray,
    res: float,
    inflation_radius: float,
    inscribed: float,
    k: float,
    inflate_unknown: bool = False,
) -> np.ndarray:
    """The ROS inflation cell by cell: nearest LETHAL cell by exhaustive search."""
    lethal = np.argwhere(costs == LETHAL_OBSTACLE)  # (row, col)
    out = costs.copy()
    r_cells = math.ceil(inflation_radius / res)  # costmap_2d cellDistance
    if r_cells == 0 or len(lethal) == 0:
        return out
    h, w = costs.shape
    for row in range(h):
        for col in range(w):
            dist = math.sqrt(min((row - lr) ** 2 + (col - lc) ** 2 for lr, lc in lethal))
            if dist > r_cells:
                continue
            if dist == 0:
                cost = 254
            elif dist * res <= inscribed:
                cost = 253
            else:
                cost = int(252 * math.exp(-1.0 * k * (dist * res - inscribed)))
            old = costs[row, col]
            if old == 255:
                if (cost > 0) if inflate_unknown else (cost >= 253):
                    out[row, col] = cost
            else:
                out[row, col] = max(old, cost)
    return out


def ros_raytrace(grid: np.ndarray, origin, res, ox, oy, points, raytrace_range) -> None:
    """costmap_2d ObstacleLayer::raytraceFreespace, point by point, on ``grid`` in place."""
    h, w = grid.shape
    gx, gy = origin
    if ox < gx or oy < gy or int((ox - gx) / res) >= w or int((oy - gy) / res) >= h:
        return
    x0, y0 = int((ox - gx) / res), int((oy - gy) / res)
    end_x, end_y = gx + w * res, gy + h * res
    cap = math.ceil(raytrace_range / res)
    for wx, wy in points:
        a, b = wx - ox, wy - oy
        if wx < gx:
            t = (gx - ox) / a
            wx, wy = gx, oy + b * t
        if wy < gy:
            t = (gy - oy) / b
            wx, wy = ox + a * t, gy
        if wx > end_x:
            t = (end_x - ox) / a
            wx, wy = end_x - 0.001, oy + b * t
        if wy > end_y:
            t = (end_y - oy) / b
            wx, wy = ox + a * t, end_y - 0.001
        if wx < gx or wy < gy:
            continue
        x1, y1 = int((wx - gx) / res), int((wy - gy) / res)
        if x1 >= w or y1 >= h:
            continue
        for c, r in ros_line(x0, y0, x1, y1, cap):
            grid[r, c] = FREE_SPACE


def random_costs(rng: np.random.Generator, shape, p_lethal=0.03, p_unknown=0.1) -> np.ndarray:
    u = rng.random(shape)
    costs = np.zeros(shape, np.uint8)
    costs[u < p_unknown + p_lethal] = NO_INFORMATION
    costs[u < p_lethal] = LETHAL_OBSTACLE
    some = rng.random(shape) < 0.05
    costs[some & (costs == 0)] = rng.integers(1, 253, size=int((some & (costs == 0)).sum()))
    return costs


def scan_of(angles, ranges, stamp=0.0, **kw) -> LaserScan:
    return LaserScan(stamp, np.asarray(angles, float), np.asarray(ranges, float), **kw)


def sector(a0: float, a1: float, n: int) -> np.ndarray:
    return np.linspace(a0, a1, n)


def small_local(**kw) -> LocalCostmap:
    """A 4 m x 4 m local costmap at 0.05 m without inflation, centred on (0, 0) after moving."""
    src = kw.pop("source", ObservationSource(obstacle_range=2.5, raytrace_range=3.0))
    obstacle = ObstacleParams(
        track_unknown_space=kw.pop("track_unknown_space", False),
        footprint_clearing_enabled=kw.pop("footprint_clearing_enabled", True),
        obstacle_timeout=kw.pop("obstacle_timeout", 0.0),
        sources=(src,),
        marking_confirmations=kw.pop("marking_confirmations", 1),
        confirmation_window=kw.pop("confirmation_window", 1.0),
    )
    return LocalCostmap(
        4.0,
        4.0,
        0.05,
        footprint=kw.pop("footprint", fpt.pad(ROBOT, 0.01)),
        obstacle=obstacle,
        inflation=kw.pop("inflation", None),
        track_unknown_space=obstacle.track_unknown_space,
        **kw,
    )


# ----------------------------------------------------------------------------- inflation


@pytest.mark.parametrize("engine", ["numba", "opencv", "scipy"])
@pytest.mark.parametrize(
    "res, radius, inscribed, k, inflate_unknown",
    [
        (0.05, 0.55, 0.18, 10.0, False),  # ROS defaults, inscribed about the robot's
        (0.05, 0.37, 0.0, 3.0, False),  # radius not a whole number of cells: ceil
        (0.1, 1.0, 0.2, 1.5, True),  # inflate_unknown; 2 cells = 0.2 m: <= inscribed
        (0.025, 0.3, 0.1935, 6.0, False),  # the robot's local resolution
    ],
)
def test_inflation_equals_ros_cost_function(engine, res, radius, inscribed, k, inflate_unknown):
    rng = np.random.default_rng(int(radius * 1000) + (engine == "scipy"))
    for shape in [(23, 31), (40, 17)]:
        costs = random_costs(rng, shape)
        got = inflate(
            costs, res, radius, inscribed, k, inflate_unknown=inflate_unknown, engine=engine
        )
        expect = brute_force_inflation(costs, res, radius, inscribed, k, inflate_unknown)
        np.testing.assert_array_equal(got, expect)
    assert (got == INSCRIBED_INFLATED_OBSTACLE).any() or inscribed == 0.0


def test_inflation_reference_parameters_on_a_real_map() -> None:
    """The robot's values: inflation_radius 1.0, cost_scaling_factor 6.0, real footprint."""
    grid = load_map(missions_path := "tests/data/maps/tb3_sandbox.yaml")
    assert missions_path
    costs = interpret_map(grid.data, StaticParams(track_unknown_space=True))
    lethal_rows, lethal_cols = np.nonzero(costs == LETHAL_OBSTACLE)
    r0, c0 = int(np.median(lethal_rows)) - 30, int(np.median(lethal_cols)) - 30
    crop = costs[r0 : r0 + 60, c0 : c0 + 55].copy()
    assert (crop == LETHAL_OBSTACLE).sum() > 20 and (crop == NO_INFORMATION).any()
    inscribed = fpt.inscribed_radius(fpt.pad(ROBOT, 0.01))
    got = inflate(crop, grid.resolution, 1.0, inscribed, 6.0)
    expect = brute_force_inflation(crop, grid.resolution, 1.0, inscribed, 6.0)
    np.testing.assert_array_equal(got, expect)
    assert (got == INSCRIBED_INFLATED_OBSTACLE).sum() > (crop == LETHAL_OBSTACLE).sum()


def test_inflation_cut_is_at_whole_cells() -> None:
    """At 0.03 m, R = ceil(1.0 / 0.03) = 34 cells = 1.02 m: a cell 1.02 m away still gets
    trunc(252 exp(-6 (1.02 - 0.1935))) = 1, as costmap_2d's cell radius gives it."""
    costs = np.zeros((1, 80), np.uint8)
    costs[0, 0] = LETHAL_OBSTACLE
    got = inflate(costs, 0.03, 1.0, 0.1935, 6.0)[0]
    assert got[0] == LETHAL_OBSTACLE and (got[1:7] == INSCRIBED_INFLATED_OBSTACLE).all()
    assert got[7] == int(252 * math.exp(-6.0 * (7 * 0.03 - 0.1935)))  # 0.21 m > inscribed
    assert got[34] == 1 and got[35] == 0
    assert (np.diff(got[1:36].astype(int)) <= 0).all()


def test_inflation_box_is_exact_and_radius_zero_is_off() -> None:
    rng = np.random.default_rng(5)
    costs = random_costs(rng, (60, 70), p_lethal=0.01)
    full = inflate(costs, 0.05, 0.4, 0.1, 5.0)
    box = (20, 15, 45, 41)
    part = inflate(costs, 0.05, 0.4, 0.1, 5.0, box=box)
    np.testing.assert_array_equal(part[15:41, 20:45], full[15:41, 20:45])
    outside = np.ones(costs.shape, bool)
    outside[15:41, 20:45] = False
    np.testing.assert_array_equal(part[outside], costs[outside])
    np.testing.assert_array_equal(inflate(costs, 0.05, 0.0, 0.1, 5.0), costs)
    in_place = costs.copy()
    assert inflate(in_place, 0.05, 0.4, 0.1, 5.0, out=in_place) is in_place
    np.testing.assert_array_equal(in_place, full)


def test_lethal_distance_engines_agree() -> None:
    mask = np.random.default_rng(8).random((120, 90)) < 0.004
    a = lethal_distance_sq(mask, engine="opencv")
    b = lethal_distance_sq(mask, engine="scipy")
    np.testing.assert_array_equal(a, b)
    assert (lethal_distance_sq(mask, cap=25) <= 26).all()
    assert (lethal_distance_sq(np.zeros((4, 4), bool), cap=9) == 10).all()


def test_numba_distance_transform_is_exact() -> None:
    """The compiled integer transform against SciPy's, with and without caps (a cap that
    is not a square too: distances up to it must stay exact), on sparse and dense masks."""
    rng = np.random.default_rng(31)
    for shape, p in [((120, 90), 0.004), ((37, 61), 0.3), ((1, 50), 0.05), ((64, 1), 0.05),
                     ((80, 80), 0.0005)]:
        mask = rng.random(shape) < p
        mask.flat[rng.integers(mask.size)] = True
        exact = lethal_distance_sq(mask, engine="scipy")
        np.testing.assert_array_equal(lethal_distance_sq(mask, engine="numba"), exact)
        for cap in (0, 1, 25, 30, 200, 5000):
            np.testing.assert_array_equal(
                lethal_distance_sq(mask, cap=cap, engine="numba"), np.minimum(exact, cap + 1)
            )
    assert (lethal_distance_sq(np.zeros((4, 4), bool), cap=9, engine="numba") == 10).all()


@pytest.mark.parametrize("inflate_unknown", [False, True])
def test_numba_inflation_equals_the_transform_engines(inflate_unknown) -> None:
    """Boxes anywhere (at the edges, empty, whole), in place, into another array and into
    a non-contiguous one: the compiled inflation writes what OpenCV's transform gives."""
    rng = np.random.default_rng(32 + inflate_unknown)
    for shape, p_lethal in [((70, 90), 0.01), ((41, 33), 0.2), ((50, 60), 0.0)]:
        costs = random_costs(rng, shape, p_lethal=p_lethal)
        h, w = shape
        boxes = [None, (0, 0, w, h), (5, 3, 20, 30), (w - 7, h - 9, w, h), (10, 10, 10, 20)]
        for _ in range(6):
            c0, c1 = sorted(rng.integers(0, w + 1, 2))
            r0, r1 = sorted(rng.integers(0, h + 1, 2))
            boxes.append((int(c0), int(r0), int(c1), int(r1)))
        for box in boxes:
            args = (0.05, 0.6, 0.18, 4.0)
            kw = dict(inflate_unknown=inflate_unknown, box=box)
            expect = inflate(costs, *args, engine="opencv", **kw)
            np.testing.assert_array_equal(inflate(costs, *args, engine="numba", **kw), expect)
            same = costs.copy()
            assert inflate(same, *args, engine="numba", out=same, **kw) is same
            np.testing.assert_array_equal(same, expect)
            strided = np.zeros((h, 2 * w), np.uint8)[:, ::2]
            inflate(costs, *args, engine="numba", out=strided, **kw)
            np.testing.assert_array_equal(strided, expect)


def test_fixed_costmap_inflates_the_map_once_and_stays_exact() -> None:
    """A fixed global costmap keeps the inflation of the map's walls and each update
    transforms only the obstacles off them: the same grids as a costmap inflating
    everything every time (OpenCV), also when an overwriting obstacle layer clears a wall
    (then the box is inflated in full)."""
    grid = load_map("tests/data/maps/tb3_sandbox.yaml")
    rng = np.random.default_rng(12)
    angles = np.linspace(-math.pi, math.pi, 180, endpoint=False)
    for method in (1, 0):
        obstacle = ObstacleParams(combination_method=method, sources=(
            ObservationSource(obstacle_range=4.0, raytrace_range=4.5),))
        fast, slow = (
            GlobalCostmap(grid, footprint=fpt.pad(ROBOT, 0.01), obstacle=obstacle,
                          inflation=InflationParams(1.0, 6.0), track_unknown_space=True,
                          engine=engine)
            for engine in ("numba", "opencv")
        )
        np.testing.assert_array_equal(fast.costmap.data, slow.costmap.data)
        robot = Pose2D(-2.0, -0.5, 0.3)
        for i in range(8):
            scan = scan_of(angles, rng.uniform(0.3, 5.0, 180), stamp=float(i))
            for gc in (fast, slow):
                gc.update(scan, robot.compose(LD06_MOUNT), robot, stamp=float(i))
            np.testing.assert_array_equal(fast.costmap.data, slow.costmap.data)
            robot = robot.compose(Pose2D(0.3, 0.0, 0.4))
        assert fast.layer("inflation_layer")._base is not None


# ----------------------------------------------------------------------------- static layer


def test_static_layer_interprets_map_values() -> None:
    data = np.array([[-1, 0, 50, 99, 100, 101, 127]], dtype=np.int8)
    tracked = interpret_map(data, StaticParams(track_unknown_space=True))
    assert tracked.tolist() == [[255, 0, 0, 0, 254, 254, 254]]
    assert interpret_map(data, StaticParams(track_unknown_space=False))[0, 0] == FREE_SPACE
    scaled = interpret_map(data, StaticParams(trinary_costmap=False))
    assert scaled.tolist() == [[255, 0, 127, 251, 254, 254, 254]]  # trunc(v / 100 * 254)
    low = interpret_map(data, StaticParams(lethal_cost_threshold=50))
    assert low.tolist() == [[255, 0, 254, 254, 254, 254, 254]]
    # unknown_cost_value is compared as a byte, as costmap_2d stores it
    other = interpret_map(np.array([[-1, 7]], np.int8), StaticParams(unknown_cost_value=7))
    assert other.tolist() == [[254, 255]]


def test_global_costmap_is_the_static_map_inflated() -> None:
    grid = load_map("tests/data/maps/tb3_sandbox.yaml")
    gc = GlobalCostmap.from_params(PROFILE.nav.global_costmap, grid, rolling_window=False)
    assert gc.shape == grid.data.shape and gc.resolution == grid.resolution
    assert gc.origin == grid.origin[:2] and gc.default_value == NO_INFORMATION
    static = interpret_map(grid.data, StaticParams(track_unknown_space=True))
    expect = inflate(static, grid.resolution, 1.0, gc.inscribed_radius, 6.0)
    np.testing.assert_array_equal(gc.costmap.data, expect)
    assert [x.name for x in gc.layers] == ["static_layer", "obstacle_layer", "inflation_layer"]
    with pytest.raises(ValueError):
        gc.costmap.data[0, 0] = 0  # the planners' view is read-only


def test_global_costmap_bounded_updates_equal_a_full_rebuild() -> None:
    grid = load_map("tests/data/maps/tb3_sandbox.yaml")
    gc = GlobalCostmap.from_params(ROS_PROFILE.nav.global_costmap, grid, rolling_window=False)
    rng = np.random.default_rng(11)
    robot = Pose2D(-2.0, -0.5, 0.3)
    for i in range(3):
        angles = np.linspace(-math.pi, math.pi, 180, endpoint=False)
        scan = scan_of(angles, rng.uniform(0.3, 5.0, 180), stamp=i)
        gc.update(scan, robot.compose(LD06_MOUNT), robot, stamp=float(i))
        robot = robot.compose(Pose2D(0.4, 0.0, 0.2))
    # a wall seen, then seen through: its inflation must go, also outside the rays' box
    robot = Pose2D(-3.0, 1.0, 0.0)
    narrow = np.linspace(-0.05, 0.05, 5)
    for i, r in enumerate([1.0, 2.0, 1.5, 3.0]):
        gc.update(scan_of(narrow, np.full(5, r)), robot, robot, stamp=10.0 + i)
    obstacle = gc.layer("obstacle_layer").data
    master = interpret_map(grid.data, StaticParams(track_unknown_space=True))
    take = (obstacle != 255) & ((master == 255) | (master < obstacle))  # updateWithMax
    master[take] = obstacle[take]
    expect = inflate(master, grid.resolution, 1.0, gc.inscribed_radius, 6.0)
    np.testing.assert_array_equal(gc.costmap.data, expect)
    assert (obstacle == LETHAL_OBSTACLE).sum() > 50


def test_bounded_update_reaches_the_whole_inflation_radius() -> None:
    """A lone mark that expires changes one cell; its inflation, R = 10 cells away
    along the axes, must go too."""
    grid = OccupancyGrid(np.zeros((60, 60), np.int8), 0.05)
    marking_only = ObservationSource(obstacle_range=5.0, clearing=False)
    gc = GlobalCostmap(
        grid,
        obstacle=ObstacleParams(obstacle_timeout=1.0, sources=(marking_only,)),
        inflation=InflationParams(inflation_radius=0.5, cost_scaling_factor=1.0),
    )
    gc.update(np.array([[1.525, 1.525]]), (0.2, 0.2), stamp=0.0)
    assert gc.costmap.data[30, 30] == LETHAL_OBSTACLE
    assert gc.costmap.data[30, 40] == int(252 * math.exp(-0.5)) == gc.costmap.data[20, 30]
    gc.update(stamp=1.0)
    assert (gc.costmap.data == FREE_SPACE).all()


def test_rolling_global_costmap_samples_the_map() -> None:
    grid = load_map("tests/data/maps/tb3_sandbox.yaml")
    # the robot's own file: rolling 8 m at 0.05 (the runner keeps the global costmap
    # the whole map; the class can roll)
    ros = load_profile("tests/data/reference_params.yaml")
    gc = GlobalCostmap.from_params(ros.nav.global_costmap, grid)
    assert gc.rolling_window and gc.shape == (160, 160)
    robot = Pose2D(-1.0, 0.7, 0.0)
    gc.update(robot_pose=robot)
    centres = gc.costmap.cell_to_world(np.argwhere(np.ones(gc.shape, bool))[:, ::-1])
    cells = grid.world_to_cell(centres)
    static = interpret_map(grid.data, StaticParams(track_unknown_space=True))
    on_map = grid.in_bounds(cells)
    sampled = np.full(len(centres), NO_INFORMATION, np.uint8)
    sampled[on_map] = static[cells[on_map, 1], cells[on_map, 0]]
    sampled = sampled.reshape(gc.shape)
    # footprint clearing frees the robot's own cells in the obstacle layer; the static
    # map is combined by maximum, so those cells still show the map
    expect = inflate(sampled, 0.05, 1.0, gc.inscribed_radius, 6.0)
    np.testing.assert_array_equal(gc.costmap.data, expect)


def test_rotated_map_needs_a_rolling_window() -> None:
    grid = OccupancyGrid(np.zeros((10, 10), np.int8), 0.1, origin=(0.0, 0.0, 0.3))
    with pytest.raises(MapError, match="yaw"):
        GlobalCostmap(grid)
    GlobalCostmap(grid, rolling_window=True, width=1.0, height=1.0).update(robot_pose=(0, 0))


# ----------------------------------------------------------------------------- obstacle layer


def test_raytrace_and_mark_match_costmap_2d() -> None:
    """Random returns, some off the grid and beyond the ranges, against the C++ steps."""
    rng = np.random.default_rng(21)
    src = ObservationSource(obstacle_range=1.6, raytrace_range=2.2)
    lc = small_local(source=src, footprint_clearing_enabled=False, track_unknown_space=True)
    lc.update_origin((0.3, -0.2))
    layer: ObstacleLayer = lc.layer("obstacle_layer")
    layer.data[...] = LETHAL_OBSTACLE  # everything marked: clearing shows every ray cell
    sensor = (0.41, -0.13)
    pts = sensor + rng.uniform(-3.5, 3.5, size=(300, 2))
    expect = layer.data.copy()
    ros_raytrace(expect, lc.origin, lc.resolution, *sensor, pts, src.raytrace_range)
    d = np.hypot(*(pts - sensor).T)
    for x, y in pts[d < src.obstacle_range]:
        c, r = int((x - lc.origin[0]) / 0.05), int((y - lc.origin[1]) / 0.05)
        if x >= lc.origin[0] and y >= lc.origin[1] and c < 80 and r < 80:
            expect[r, c] = LETHAL_OBSTACLE
    layer.update(pts, sensor, stamp=0.0)
    np.testing.assert_array_equal(layer.data, expect)
    assert (expect == FREE_SPACE).sum() > 1000


def test_wall_seen_then_gone_is_cleared() -> None:
    lc = small_local()
    robot = Pose2D(0.0, 0.0, 0.0)
    angles = sector(-0.3, 0.3, 40)
    lc.update(scan_of(angles, np.full(40, 1.5)), robot, robot, stamp=0.0)
    wall = np.stack([1.5 * np.cos(angles), 1.5 * np.sin(angles)], axis=1)
    assert (lc.cost_at(wall) == LETHAL_OBSTACLE).all()
    # the wall is gone: the same rays now reach 2.8 m (beyond obstacle_range 2.5, so
    # not marked, within raytrace_range 3.0) and clear through where it was
    lc.update(scan_of(angles, np.full(40, 2.8)), robot, robot, stamp=0.1)
    assert (lc.cost_at(wall) == FREE_SPACE).all()
    assert not lc.lethal_mask().any()


def test_obstacle_range_and_raytrace_range_caps() -> None:
    src = ObservationSource(obstacle_range=1.0, raytrace_range=1.5)
    lc = small_local(source=src, footprint_clearing_enabled=False)
    layer = lc.layer("obstacle_layer")
    robot = Pose2D(0.0, 0.0, 0.0)
    lc.update_origin(robot)
    # obstacles placed by hand at 1.2 m and 1.8 m straight ahead
    for x in (1.2, 1.8):
        c, r = lc.costmap.world_to_cell([x, 0.01])
        layer.data[r, c] = LETHAL_OBSTACLE
    lc.update(scan_of([0.0, 0.05], [0.9, 2.0]), robot, robot, stamp=0.0)
    assert lc.cost_at([0.9, 0.0]) == LETHAL_OBSTACLE  # < obstacle_range: marked
    p2 = [2.0 * math.cos(0.05), 2.0 * math.sin(0.05)]
    assert lc.cost_at(p2) == FREE_SPACE  # beyond obstacle_range: not marked
    lc.update(scan_of([0.0], [2.0]), robot, robot, stamp=0.1)
    assert lc.cost_at([1.2, 0.01]) == FREE_SPACE  # inside raytrace_range: cleared
    assert lc.cost_at([1.8, 0.01]) == LETHAL_OBSTACLE  # beyond raytrace_range: kept
    assert lc.cost_at([2.0, 0.0]) == FREE_SPACE


def test_ray_end_cell_is_cleared_before_marking() -> None:
    src = ObservationSource(obstacle_range=1.0, raytrace_range=3.0)
    lc = small_local(source=src, footprint_clearing_enabled=False)
    robot = Pose2D(0.0, 0.0, 0.0)
    lc.update_origin(robot)
    end = [1.5, 0.0]
    c, r = lc.costmap.world_to_cell(end)
    lc.layer("obstacle_layer").data[r, c] = LETHAL_OBSTACLE
    lc.update(scan_of([0.0], [1.5]), robot, robot)  # a return beyond obstacle_range
    assert lc.cost_at(end) == FREE_SPACE  # ROS's Bresenham visits the end cell too


def test_no_return_rays_clear_only_with_inf_is_valid() -> None:
    for inf_is_valid in (False, True):
        src = ObservationSource(obstacle_range=2.5, raytrace_range=1.5, inf_is_valid=inf_is_valid)
        lc = small_local(source=src, track_unknown_space=True, footprint_clearing_enabled=False)
        robot = Pose2D(0.0, 0.0, 0.0)
        lc.update(scan_of([0.0, 1.0], [np.nan, np.inf], range_max=2.0), robot, robot)
        ahead = lc.cost_at([[1.0, 0.0], [math.cos(1.0), math.sin(1.0)]])
        if inf_is_valid:  # free rays to range_max, capped at raytrace_range, never marked
            assert (ahead == FREE_SPACE).all()
            assert lc.cost_at([1.7, 0.0]) == NO_INFORMATION
            assert not lc.lethal_mask().any()
        else:
            assert (ahead == NO_INFORMATION).all()


def test_footprint_clearing() -> None:
    robot = Pose2D(0.1, -0.2, 0.6)
    inside = robot.transform_points([[-0.5, 0.1], [-0.3, -0.2], [0.1, 0.0], [-0.7, 0.0]])
    outside = robot.transform_points([[0.6, 0.0], [-0.9, 0.3]])
    for enabled in (True, False):
        lc = small_local(footprint_clearing_enabled=enabled)
        lc.update(np.vstack([inside, outside]), robot.compose(LD06_MOUNT), robot)
        assert (lc.cost_at(outside) == LETHAL_OBSTACLE).all()
        expect = FREE_SPACE if enabled else LETHAL_OBSTACLE
        assert (lc.cost_at(inside) == expect).all()
    under = lc.footprint_cells(robot)
    lc2 = small_local()
    lc2.update(np.vstack([inside, outside]), robot.compose(LD06_MOUNT), robot)
    assert (lc2.costmap.data[under[:, 1], under[:, 0]] == FREE_SPACE).all()


def test_track_unknown_space_initial_state() -> None:
    tracked = small_local(track_unknown_space=True)
    assert (tracked.layer("obstacle_layer").data == NO_INFORMATION).all()
    assert (tracked.costmap.data == NO_INFORMATION).all()
    robot = Pose2D(0.0, 0.0, 0.0)
    tracked.update(scan_of([0.0], [1.0]), robot, robot)
    assert tracked.cost_at([0.5, 0.0]) == FREE_SPACE
    assert tracked.cost_at([1.0, 0.0]) == LETHAL_OBSTACLE
    assert tracked.cost_at([0.0, 1.5]) == NO_INFORMATION
    untracked = small_local(track_unknown_space=False)
    assert (untracked.costmap.data == FREE_SPACE).all()
    assert (untracked.layer("obstacle_layer").data == FREE_SPACE).all()


def test_obstacle_timeout_clears_ghosts_only_when_on() -> None:
    robot = Pose2D(0.0, 0.0, 0.0)
    angles = sector(2.0, 2.4, 8)  # the ghost's sector: hidden (no returns) afterwards
    seen = sector(-0.2, 0.2, 8)  # an obstacle that stays in view
    first = scan_of(np.r_[angles, seen], np.full(16, 1.2))
    later = scan_of(np.r_[angles, seen], np.r_[np.full(8, np.nan), np.full(8, 1.2)])
    ghost = np.stack([1.2 * np.cos(angles), 1.2 * np.sin(angles)], axis=1)
    wall = np.stack([1.2 * np.cos(seen), 1.2 * np.sin(seen)], axis=1)
    for timeout in (0.0, 2.0):
        lc = small_local(obstacle_timeout=timeout)
        lc.update(first, robot, robot, stamp=10.0)
        for t in (10.5, 11.0, 11.9):
            lc.update(later, robot, robot, stamp=t)
        assert (lc.cost_at(ghost) == LETHAL_OBSTACLE).all()
        lc.update(later, robot, robot, stamp=12.0)
        expect = FREE_SPACE if timeout else LETHAL_OBSTACLE
        assert (lc.cost_at(ghost) == expect).all()
        assert (lc.cost_at(wall) == LETHAL_OBSTACLE).all()  # re-marked every scan
        lc.update(robot_pose=robot, stamp=100.0)
        assert (lc.cost_at(wall) == (FREE_SPACE if timeout else LETHAL_OBSTACLE)).all()


def test_marking_confirmations_keep_a_noisy_wall_where_it_is() -> None:
    """Evidence counts every ray: a wall 0.45 m beside the robot, seen by many rays a cell
    with the LD06's 45 mm range noise, stays marked at (or just behind) its surface, and
    the cells 5 cm and more in front of it are cleared. (Counting a cell once a scan, the
    cells just in front of the wall catch a stray return in most scans and stay marked,
    which closes a 0.95 m passage for the 0.69 m robot.)"""
    rng = np.random.default_rng(7)
    robot = Pose2D(0.0, 0.0, 0.0)
    angles = np.linspace(-math.pi, math.pi, 450, endpoint=False)
    lc = small_local(marking_confirmations=3, confirmation_window=1.0)
    wall_y = -0.45
    down = np.sin(angles) < -0.2  # the rays that reach the wall y = -0.45
    true = np.where(down, wall_y / np.where(down, np.sin(angles), -1.0), np.nan)
    true[np.abs(true) > 3.0] = np.nan
    for k in range(30):
        ranges = true + rng.normal(0.0, 0.045, true.shape)
        lc.update(scan_of(angles, ranges), robot, robot, stamp=0.1 * k)
    lethal = lc.lethal_points()
    near = lethal[np.abs(lethal[:, 0]) < 1.0]
    assert len(near) and near[:, 1].max() < wall_y + 0.05 - 1e-9  # nothing 5 cm inside
    # the wall is continuous from x -1 to 1: every column has a mark within 5 cm of it
    cols = np.unique(np.floor(near[np.abs(near[:, 1] - wall_y) < 0.05, 0] / 0.05))
    assert len(cols) >= 40


def test_marking_confirmations_ignore_single_noisy_returns() -> None:
    """navexec's marking_confirmations: a cell is marked once returns fell in it in that
    many scans within the window; a ray through it in between starts the count again."""
    robot = Pose2D(0.0, 0.0, 0.0)
    angles = sector(-0.2, 0.2, 9)
    wall = scan_of(angles, np.full(9, 1.5))
    short = scan_of(angles, np.full(9, 1.2))  # a noisy return in front of the wall
    near = np.stack([1.2 * np.cos(angles), 1.2 * np.sin(angles)], axis=1)
    far = np.stack([1.5 * np.cos(angles), 1.5 * np.sin(angles)], axis=1)
    ros = small_local()
    ros.update(short, robot, robot, stamp=0.0)
    assert (ros.cost_at(near) == LETHAL_OBSTACLE).all()  # ROS marks at the first return
    lc = small_local(marking_confirmations=3, confirmation_window=0.5)
    for k, t in enumerate((0.0, 0.1)):
        lc.update(wall, robot, robot, stamp=t)
        assert (lc.cost_at(far) != LETHAL_OBSTACLE).all(), k
    lc.update(wall, robot, robot, stamp=0.2)
    assert (lc.cost_at(far) == LETHAL_OBSTACLE).all()  # three scans in a row
    for t in (0.3, 0.4):  # two stray returns in front of the wall: not yet marked
        lc.update(short, robot, robot, stamp=t)
        assert (lc.cost_at(near) != LETHAL_OBSTACLE).all()
    lc.update(wall, robot, robot, stamp=0.5)  # rays through them: their count restarts
    lc.update(short, robot, robot, stamp=0.6)
    # Without the restart all nine would be marked now (third return each); a Bresenham
    # ray may pass beside the cell its own return fell in, so allow one.
    assert np.count_nonzero(lc.cost_at(near) == LETHAL_OBSTACLE) <= 1
    late = small_local(marking_confirmations=2, confirmation_window=0.5)
    late.update(wall, robot, robot, stamp=0.0)
    late.update(wall, robot, robot, stamp=2.0)  # too far apart to confirm each other
    assert (late.cost_at(far) != LETHAL_OBSTACLE).all()
    with pytest.raises(InputError, match="marking_confirmations"):
        ObstacleParams(marking_confirmations=0)


def test_scans_in_other_frames_give_the_same_costmap() -> None:
    """The LD06 is mounted turned by 180 deg: a scan in lidar_frame, the same scan in
    base_link, and its points in odom must all mark and clear the same cells."""
    rng = np.random.default_rng(2)
    angles = np.linspace(-math.pi, math.pi, 450, endpoint=False)
    ranges = rng.uniform(0.9, 2.2, 450)
    ranges[rng.random(450) < 0.1] = np.nan
    scan = scan_of(angles, ranges)
    robot = Pose2D(0.4, -0.3, 2.0)
    sensor_pose = robot.compose(LD06_MOUNT)
    maps = []
    for data, pose in [
        (scan, sensor_pose),
        (scan.transformed(LD06_MOUNT, "base_link"), robot),
        (scan.points_in(sensor_pose), sensor_pose),
    ]:
        lc = small_local(track_unknown_space=True)
        lc.update(data, pose, robot)
        maps.append(lc.costmap.data.copy())
    np.testing.assert_array_equal(maps[0], maps[1])
    np.testing.assert_array_equal(maps[0], maps[2])
    # the lidar's 0 deg (angles[225]) looks to the back of the robot
    behind = sensor_pose.transform_points([ranges[225], 0.0]) - [robot.x, robot.y]
    assert math.cos(math.atan2(behind[1], behind[0]) - robot.theta) < -0.99
    assert lc.cost_at(sensor_pose.transform_points([ranges[225], 0.0])) == LETHAL_OBSTACLE


# ----------------------------------------------------------------------------- rolling window


def test_rolling_window_keeps_the_world_and_the_buffers() -> None:
    lc = small_local(track_unknown_space=True)
    robot = Pose2D(0.0, 0.0, 0.0)
    lc.update(scan_of([0.0, 0.5], [1.0, 1.5]), robot, robot)
    obstacle = np.array([[1.0, 0.0], [1.5 * math.cos(0.5), 1.5 * math.sin(0.5)]])
    assert (lc.cost_at(obstacle) == LETHAL_OBSTACLE).all()
    buf = lc.costmap.data.ctypes.data
    layer_buf = lc.layer("obstacle_layer").data
    view = lc.costmap
    before = lc.origin
    robot = Pose2D(0.73, 0.41, 0.0)
    shift = lc.update_origin(robot)
    lc.update_map()
    assert shift == (int((0.73 - 79.5 * 0.025 - before[0]) / 0.05), int(
        (0.41 - 79.5 * 0.025 - before[1]) / 0.05
    )) == (13, 7)
    assert lc.origin == pytest.approx((before[0] + shift[0] * 0.05, before[1] + shift[1] * 0.05))
    assert (lc.cost_at(obstacle) == LETHAL_OBSTACLE).all()  # same world place
    assert lc.costmap.data.ctypes.data == buf and lc.costmap is view
    assert np.shares_memory(lc.layer("obstacle_layer").data, layer_buf)
    # the strips that came into view are unknown (the default with track_unknown_space)
    assert (lc.costmap.data[:, -shift[0] :] == NO_INFORMATION).all()
    assert (lc.costmap.data[-shift[1] :, :] == NO_INFORMATION).all()
    # the robot is near the window's centre: origin = robot - (cells - 0.5) res / 2
    centre = np.array(lc.origin) + 0.5 * 80 * 0.05
    assert np.abs(centre - [robot.x, robot.y]).max() <= 0.05 + 1e-9
    # a jump farther than the window resets everything
    lc.update_origin((50.0, 50.0))
    assert (lc.layer("obstacle_layer").data == NO_INFORMATION).all()
    with pytest.raises(InputError, match="robot pose"):
        lc.update(scan_of([0.0], [1.0]), robot)


def test_rolling_origin_follows_costmap_2d() -> None:
    lc = small_local()
    for x, y in [(0.0, 0.0), (0.013, -0.049), (-0.37, 0.26), (1.234, -2.5)]:
        ox, oy = lc.origin
        new_x, new_y = x - 79.5 * 0.05 / 2, y - 79.5 * 0.05 / 2
        dcol, drow = int((new_x - ox) / 0.05), int((new_y - oy) / 0.05)
        assert lc.update_origin((x, y)) == (dcol, drow)
        assert lc.origin == pytest.approx((ox + dcol * 0.05, oy + drow * 0.05))


def test_shift_grid_compiled_equals_numpy() -> None:
    """The compiled shift (C-ordered uint8 / float64 grids) and numpy's slices (any other
    grid) move the same cells."""
    rng = np.random.default_rng(14)
    for dtype, fill in ((np.uint8, 255), (np.float64, -np.inf)):
        grid = rng.integers(0, 250, (23, 31)).astype(dtype)
        for dcol, drow in [(0, 0), (3, 0), (-2, 0), (0, 4), (0, -5), (2, -3), (-7, 6),
                           (30, 1), (-31, 0), (0, 23), (1, -40)]:
            fast = grid.copy()
            slow = np.asfortranarray(grid)  # not C-ordered: numpy's path
            shift_grid(fast, dcol, drow, fill)
            shift_grid(slow, dcol, drow, fill)
            np.testing.assert_array_equal(fast, slow)
            expect = np.full(grid.shape, fill, dtype)
            for r in range(23):
                for c in range(31):
                    if 0 <= r + drow < 23 and 0 <= c + dcol < 31:
                        expect[r, c] = grid[r + drow, c + dcol]
            np.testing.assert_array_equal(fast, expect)


def test_footprint_clearing_frees_the_rasterised_cells() -> None:
    """Footprint clearing frees exactly footprint.rasterise's cells (outline included),
    also for a robot partly off the grid, and marks their box dirty."""
    rng = np.random.default_rng(15)
    lc = small_local(footprint_clearing_enabled=True)
    lc.update_origin((0.0, 0.0))
    layer: ObstacleLayer = lc.layer("obstacle_layer")
    fp = lc.footprint
    for _ in range(25):
        pose = Pose2D(*rng.uniform(-2.3, 2.3, 2), rng.uniform(-math.pi, math.pi))
        layer.data[...] = LETHAL_OBSTACLE
        layer.dirty = None
        layer.clear_footprint(pose, fp)
        cells = fpt.rasterise(fpt.transform(fp, pose), lc.costmap)
        expect = np.full(layer.data.shape, LETHAL_OBSTACLE, np.uint8)
        expect[cells[:, 1], cells[:, 0]] = FREE_SPACE
        np.testing.assert_array_equal(layer.data, expect)
        if len(cells):
            assert layer.dirty == (cells[:, 0].min(), cells[:, 1].min(),
                                   cells[:, 0].max() + 1, cells[:, 1].max() + 1)
        else:
            assert layer.dirty is None


def test_marking_confirmations_evidence_equals_a_numpy_reference() -> None:
    """The compiled evidence count against the rule written out with numpy: returns add
    two units to their cell, each ray through a cell (not ending in one of its returns)
    takes one away, at most two a scan, LETHAL from 2k units; old evidence is forgotten."""
    rng = np.random.default_rng(16)
    k, window = 2, 0.35
    src = ObservationSource(obstacle_range=1.8, raytrace_range=2.4)
    lc = small_local(source=src, footprint_clearing_enabled=False, marking_confirmations=k,
                     confirmation_window=window)
    robot = Pose2D(0.1, -0.05, 0.0)
    lc.update_origin(robot)
    layer: ObstacleLayer = lc.layer("obstacle_layer")
    h, w = layer.data.shape
    (gx, gy), res = lc.origin, lc.resolution
    angles = np.linspace(-math.pi, math.pi, 120, endpoint=False)
    true = 1.0 + 0.8 * np.abs(np.sin(2 * angles))
    for i in range(12):
        stamp = 0.1 * i + (0.5 if i > 8 else 0.0)
        ranges = true + rng.normal(0.0, 0.06, true.shape) + (rng.random(120) < 0.1) * 1.5
        scan = scan_of(angles, ranges)
        pts = robot.transform_points(scan.points())
        data, hits, last = layer.data.copy(), layer.hits.copy(), layer.last_hit.copy()
        # returns' cells (floor) and the ray cells (costmap_2d's lines)
        rc = np.floor((pts - (gx, gy)) / res).astype(int)
        on = (rc >= 0).all(axis=1) & (rc[:, 0] < w) & (rc[:, 1] < h)
        own = np.bincount(rc[on, 1] * w + rc[on, 0], minlength=h * w)
        passes = np.zeros(h * w, int)
        for x, y in pts:  # how many rays pass each cell: one ray at a time
            one = np.ones((h, w), int)
            ros_raytrace(one, (gx, gy), res, robot.x, robot.y, [(x, y)], src.raytrace_range)
            passes += (one == FREE_SPACE).reshape(-1)
        passed = passes > 0
        data.reshape(-1)[passed] = FREE_SPACE
        n = np.minimum(np.maximum(passes - own, 0), 2)
        left = np.maximum(hits.reshape(-1).astype(int) - n, 0)
        hits.reshape(-1)[passed] = left[passed]
        data.reshape(-1)[passed & (left >= 2 * k)] = LETHAL_OBSTACLE
        # marking: returns within obstacle_range, their cells by trunc
        d = np.hypot(*(pts - (robot.x, robot.y)).T)
        near = pts[(d < src.obstacle_range) & (pts[:, 0] >= gx) & (pts[:, 1] >= gy)]
        mc = ((near - (gx, gy)) / res).astype(int)
        mc = mc[(mc[:, 0] < w) & (mc[:, 1] < h)]
        cells, counts = np.unique(mc[:, 1] * w + mc[:, 0], return_counts=True)
        hf, lf = hits.reshape(-1), last.reshape(-1)
        hf[cells[stamp - lf[cells] > window]] = 0
        hf[cells] = np.minimum(hf[cells] + 2 * counts, 2 * (k + 2))
        lf[cells] = stamp
        data.reshape(-1)[cells[hf[cells] >= 2 * k]] = LETHAL_OBSTACLE
        lc.update(scan, robot, robot, stamp=stamp)
        np.testing.assert_array_equal(layer.hits, hits)
        np.testing.assert_array_equal(layer.last_hit, last)
        np.testing.assert_array_equal(layer.data, data)
    assert (layer.data == LETHAL_OBSTACLE).sum() > 20


def test_clear_outside_forgets_far_obstacles() -> None:
    lc = small_local(track_unknown_space=False)
    robot = Pose2D(0.0, 0.0, 0.0)
    angles = np.array([0.0, 1.0, 2.0, 3.0])
    ranges = np.array([0.9, 1.7, 0.6, 1.9])
    lc.update(scan_of(angles, ranges), robot, robot)
    pts = np.stack([ranges * np.cos(angles), ranges * np.sin(angles)], axis=1)
    assert (lc.cost_at(pts) == LETHAL_OBSTACLE).all()
    lc.clear_outside(2.0, (robot.x, robot.y))  # keep a 2 m square: 1 m each way
    near = np.abs(pts).max(axis=1) < 0.95
    assert (lc.cost_at(pts[near]) == LETHAL_OBSTACLE).all()
    assert (lc.cost_at(pts[~near]) == FREE_SPACE).all()  # the default shows through
    layer = lc.layer("obstacle_layer")
    c, r = lc.costmap.world_to_cell(pts[~near][0])
    assert layer.data[r, c] == NO_INFORMATION  # as clear_costmap_recovery's clearArea
    lc.reset()
    assert not lc.lethal_mask().any()


def test_clear_outside_on_a_global_costmap_shows_the_map_again() -> None:
    grid = OccupancyGrid(np.full((40, 40), -1, np.int8), 0.1)
    gc = GlobalCostmap(grid, track_unknown_space=True, inflation=None, footprint=None)
    robot = Pose2D(2.0, 2.0, 0.0)
    gc.update(scan_of([0.0, math.pi / 2], [1.6, 0.5]), robot, robot)
    assert gc.cost_at([3.0, 2.0]) == FREE_SPACE  # seen free over unknown
    gc.clear_outside(2.0, (2.0, 2.0))
    assert gc.cost_at([3.5, 2.0]) == NO_INFORMATION  # forgotten: the map's unknown
    assert gc.cost_at([2.0, 2.5]) == LETHAL_OBSTACLE


# ----------------------------------------------------------------------------- parameters


def test_local_costmap_from_reference_params() -> None:
    lc = LocalCostmap.from_params(ROS_PROFILE.nav.local_costmap)
    assert lc.shape == (160, 160) and lc.resolution == 0.025 and lc.frame_id == "odom"
    assert [x.name for x in lc.layers] == ["obstacle_layer", "inflation_layer"]
    assert lc.default_value == NO_INFORMATION  # track_unknown_space: true
    assert lc.inscribed_radius == pytest.approx(0.1935)
    layer = lc.layer("obstacle_layer")
    src = layer.source(None)
    assert (src.name, src.obstacle_range, src.raytrace_range) == ("laser_scan_sensor", 4.0, 4.0)
    assert lc.layer("inflation_layer").cell_radius == 40
    robot = Pose2D(1.0, 2.0, 0.5)
    scan = scan_of(np.linspace(-math.pi, math.pi, 450, endpoint=False), np.full(450, 1.5))
    lc.update(scan, robot.compose(LD06_MOUNT), robot, stamp=0.0)
    assert lc.lethal_mask().sum() > 100 and (lc.costmap.data == 253).any()
    np.testing.assert_allclose(
        np.hypot(*(lc.lethal_points() - robot.transform_points([0.0958, 0.0])).T), 1.5, atol=0.04
    )
    with pytest.raises(InputError, match="no obstacle layer has an observation source 'bumper'"):
        lc.update(scan, robot, robot, source="bumper")
    with pytest.raises(ConfigError, match="static layer but no map"):
        LocalCostmap.from_params(PROFILE.nav.local_costmap)  # static_map: true
    free = OccupancyGrid(np.zeros((200, 200), np.int8), 0.05, (-5.0, -5.0, 0.0))
    shipped = LocalCostmap.from_params(PROFILE.nav.local_costmap, free)  # 3 confirmations
    counts = []
    for t in (0.0, 0.1, 0.2):
        shipped.update(scan, robot.compose(LD06_MOUNT), robot, stamp=t)
        counts.append(int(shipped.lethal_mask().sum()))
    # about one ray a cell at 1.5 m: only the cells two rays reach are marked at once
    assert counts[0] < counts[2] / 4 and counts[2] > 100  # the third scan confirms the ring
    with pytest.raises(InputError, match="unknown observation source 'bumper'"):
        layer.source("bumper")


def test_local_static_layer_follows_map_to_odom() -> None:
    """With ``static_map`` the map's walls show in the odom costmap where map -> odom
    puts them, nowhere before localisation, and clearing never removes them."""
    data = np.zeros((100, 100), np.int8)
    data[40:60, 50] = 100  # a wall at x 0.00 .. 0.05, y -1.0 .. 0.0 (map frame)
    grid = OccupancyGrid(data, 0.05, (-2.5, -3.0, 0.0))
    lc = LocalCostmap.from_params(PROFILE.nav.local_costmap, grid)
    assert lc.layers[0].name == "static_layer"
    robot = Pose2D(0.0, 0.0, 0.0)  # in odom
    lc.update(None, None, robot, 0.0)
    assert not lc.lethal_mask().any()  # not placed: not localised yet
    map_from_odom = Pose2D(0.5, 0.2, math.pi / 2)  # odom = map turned a quarter, moved
    lc.set_map_pose(map_from_odom)
    lc.update(None, None, robot, 0.1)
    pts = lc.lethal_points()
    in_map = map_from_odom.transform_points(pts)
    assert len(pts) == 2 * 40  # 1.0 m x 0.05 m at 0.025 m
    assert in_map[:, 0].min() > 0.0 and in_map[:, 0].max() < 0.05
    assert in_map[:, 1].min() > -1.0 and in_map[:, 1].max() < 0.0
    lc.clear_outside(0.0, (robot.x, robot.y))  # clearing is for observations only
    assert len(lc.lethal_points()) == 80
    lc.set_map_pose(None)
    lc.update(None, None, robot, 0.2)
    assert not lc.lethal_mask().any()


def test_layered_costmap_checks_its_input() -> None:
    with pytest.raises(InputError, match="at least 1 x 1"):
        LayeredCostmap(0, 5, 0.05)
    with pytest.raises(InputError, match="less than one cell"):
        LocalCostmap(0.01, 1.0, 0.05)
    with pytest.raises(InputError, match="OccupancyGrid"):
        GlobalCostmap(np.zeros((3, 3)))
    with pytest.raises(InputError, match="combination_method"):
        ObstacleParams(combination_method=2)
    with pytest.raises(InputError, match="inflation_radius"):
        InflationParams(inflation_radius=-1.0)
    lc = small_local()
    with pytest.raises(InputError, match=r"shape \(M, 2\)"):
        lc.update(np.zeros((3, 3)), (0, 0), (0, 0, 0))
    with pytest.raises(InputError, match="sensor pose"):
        lc.update(np.zeros((3, 2)), (0, np.nan), (0, 0, 0))


@pytest.mark.parametrize("density", [0.002, 0.02, 0.2, 0.6])
def test_bounded_inflation_equals_scipy_at_any_density(density) -> None:
    """The compiled inflation (rows by stretches where obstacles are sparse, in one
    sweep where they are dense) gives SciPy's costs in random boxes, unknown cells too."""
    rng = np.random.default_rng(int(density * 1000))
    for _ in range(12):
        h, w = (int(v) for v in rng.integers(20, 90, 2))
        costs = rng.choice(np.array([0, 0, 0, 40, 255], np.uint8), size=(h, w))
        costs[rng.random((h, w)) < density] = 254
        c0, c1 = sorted(int(v) for v in rng.integers(0, w, 2))
        r0, r1 = sorted(int(v) for v in rng.integers(0, h, 2))
        box = (c0, r0, c1 + 1, r1 + 1)
        unknown = bool(rng.random() < 0.5)
        a, b = (inflate(costs, 0.05, 0.4, 0.12, 4.0, inflate_unknown=unknown, box=box,
                        engine=e) for e in ("numba", "scipy"))
        np.testing.assert_array_equal(a, b)
