"""The simulated world: loading and validation, people walking, collision checks, the
shipped lab and depot worlds, and ``navexec sim camera``."""

from __future__ import annotations

import heapq
import itertools
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import distance_transform_edt

import navexec.executive.cli as cli
from navexec import missions
from navexec.hardware.sim import lab_world
from navexec.hardware.sim.world import (
    FloorCode,
    Person,
    World,
    WorldError,
    load_world,
    points_in_polygon,
    polygon_self_intersects,
    rasterise_polygons,
    rect_polygon,
)
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid, load_map, read_map_yaml

LAB = missions.path("worlds", "lab", "lab.yaml")
DEPOT = missions.path("worlds", "depot", "depot_world.yaml")
FOOTPRINT = load_profile(missions.path("robots", "reference.yaml")).footprint
HALF_WIDTH = 0.3675  # the footprint's widest side from base_link (y from -0.3675 to 0.32)


@pytest.fixture(scope="module")
def lab() -> World:
    return load_world(LAB)


def empty_world(size: float = 10.0, res: float = 0.05, **kw) -> World:
    """A free square map with one ring of walls around it, origin at (0, 0)."""
    n = round(size / res)
    data = np.zeros((n, n), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    return World(grid=OccupancyGrid(data, res), **kw)


# --------------------------------------------------------------------------- polygons


def test_points_in_polygon_even_odd_with_a_concave_outline() -> None:
    # The footprint is concave (the notches at the front and the tail).
    pts = np.array([[0.0, 0.0], [0.15, 0.2], [0.15, 0.0], [-0.7, 0.0], [-0.7, 0.2], [0.2, 0.0]])
    inside = points_in_polygon(pts, FOOTPRINT)
    np.testing.assert_array_equal(inside, [True, False, True, True, False, False])


def test_self_intersection_is_found_and_simple_polygons_pass() -> None:
    assert polygon_self_intersects([[0, 0], [1, 1], [1, 0], [0, 1]])  # a bow tie
    assert not polygon_self_intersects(FOOTPRINT)
    assert not polygon_self_intersects(rect_polygon(0, 0, 1, 2))


def test_rasterise_marks_cells_whose_centres_are_inside() -> None:
    grid = OccupancyGrid(np.zeros((20, 20), np.int8), 0.1, origin=(-1.0, -1.0, 0.0))
    mask = rasterise_polygons(grid, [rect_polygon(-0.5, 0.0, 0.2, 0.3)])
    cols = np.flatnonzero(mask.any(axis=0))
    rows = np.flatnonzero(mask.any(axis=1))
    # x from -0.5 to 0.2 covers columns 5..11, y from 0 to 0.3 rows 10..12.
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (5, 11, 10, 12)
    assert mask.sum() == 7 * 3


# --------------------------------------------------------------------------- people


def test_pingpong_walks_there_and_back_at_constant_speed() -> None:
    p = Person("p", 0.25, 0.5, np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]), "pingpong", 1.0)
    assert p.position_at(0.0) == (0.0, 0.0)
    assert p.position_at(1.0) == (0.0, 0.0)  # start_delay
    assert p.position_at(3.0) == pytest.approx((1.0, 0.0))
    assert p.position_at(5.0) == pytest.approx((2.0, 0.0))  # the corner
    assert p.position_at(6.0) == pytest.approx((2.0, 0.5))
    assert p.position_at(7.0) == pytest.approx((2.0, 1.0))  # the end: turn round
    assert p.position_at(8.0) == pytest.approx((2.0, 0.5))
    assert p.position_at(11.0) == pytest.approx((1.0, 0.0))  # on its way back
    assert p.position_at(13.0) == pytest.approx((0.0, 0.0))  # back at the start
    assert p.position_at(15.0) == pytest.approx((1.0, 0.0))  # and off again


def test_loop_closes_the_path_back_to_the_first_point() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    p = Person("p", 0.2, 1.0, square, "loop")
    assert p.length == pytest.approx(4.0)
    assert p.position_at(3.5) == pytest.approx((0.0, 0.5))  # on the closing edge
    assert p.position_at(4.25) == pytest.approx((0.25, 0.0))  # round again


@settings(max_examples=60, deadline=None)
@given(
    t=st.floats(0.0, 200.0),
    dt=st.floats(0.001, 0.05),
    mode=st.sampled_from(["loop", "pingpong"]),
    speed=st.floats(0.1, 1.5),
)
def test_people_move_at_their_speed_and_stay_on_their_path(t, dt, mode, speed) -> None:
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [1.0, 4.0]])
    p = Person("p", 0.25, speed, path, mode, 0.0)
    a, b = np.array(p.position_at(t)), np.array(p.position_at(t + dt))
    # Never faster than the speed; exactly the speed unless a corner or an end is in
    # between (then the chord is shorter).
    assert np.linalg.norm(b - a) <= speed * dt + 1e-9
    walk = np.vstack([path, path[:1]]) if mode == "loop" else path
    seg_a, seg_b = walk[:-1], walk[1:]
    ab = seg_b - seg_a
    u = np.clip(np.einsum("ij,ij->i", a - seg_a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    off = np.min(np.linalg.norm(seg_a + u[:, None] * ab - a, axis=1))
    assert off < 1e-9


def test_world_people_at_gives_positions_and_radii(lab: World) -> None:
    at = lab.people_at(12.5)
    assert at.shape == (2, 3)
    for row, person in zip(at, lab.people, strict=True):
        assert tuple(row[:2]) == pytest.approx(person.position_at(12.5))
        assert row[2] == person.radius
    assert lab.people_at(np.array([0.0, 1.0, 2.0])).shape == (3, 2, 3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"path": [[0, 0]]}, "path"),
        ({"speed": -1.0}, "speed"),
        ({"radius": 0.0}, "radius"),
        ({"mode": "random"}, "mode"),
        ({"start_delay": -1.0}, "start_delay"),
    ],
)
def test_person_rejects_bad_values(kwargs, match) -> None:
    args = {"name": "p", "radius": 0.25, "speed": 0.5, "path": [[0, 0], [1, 0]]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Person(**args)


# --------------------------------------------------------------------------- collisions


def test_clearance_of_the_footprint_to_a_box() -> None:
    world = empty_world(obstacles=[rect_polygon(3.0, 4.0, 4.0, 6.0)])
    # Facing the box: the front (x = 0.1835) is the nearest part.
    assert world.clearance(FOOTPRINT, Pose2D(2.0, 5.0, 0.0)) == pytest.approx(0.8165)
    # Backing towards it: the tail (x = -0.752) is.
    assert world.clearance(FOOTPRINT, Pose2D(2.0, 5.0, math.pi)) == pytest.approx(0.248)
    # Beside it, turned: the left side (y = 0.32) faces the box's south face.
    assert world.clearance(FOOTPRINT, Pose2D(3.5, 3.0, 0.0)) == pytest.approx(0.68)
    # A corner: the box's corner (3, 4) to the footprint's front-left corner.
    pose = Pose2D(2.5, 3.5, 0.0)
    corner = pose.transform_points(np.array([0.123, 0.32]))
    front = pose.transform_points(np.array([0.1835, 0.1325]))
    expect = min(
        np.hypot(*(np.array([3.0, 4.0]) - corner)), np.hypot(3.0 - front[0], 4.0 - front[1])
    )
    assert world.clearance(FOOTPRINT, pose) == pytest.approx(expect)
    # Capped, and zero once it touches or overlaps.
    assert world.clearance(FOOTPRINT, Pose2D(1.5, 5.0, 0.0), max_distance=0.5) == 0.5
    assert world.clearance(FOOTPRINT, Pose2D(2.9, 5.0, 0.0)) == 0.0
    assert world.clearance(FOOTPRINT, Pose2D(3.5, 5.0, 0.3)) == 0.0  # fully inside
    assert world.collides(FOOTPRINT, Pose2D(2.9, 5.0, 0.0))
    assert not world.collides(FOOTPRINT, Pose2D(2.0, 5.0, 0.0))
    assert world.collides(FOOTPRINT, Pose2D(2.0, 5.0, math.pi), margin=0.3)


def test_a_thin_spike_through_a_cell_is_a_collision() -> None:
    # A single occupied cell pierced by a narrow triangle whose vertices all lie
    # outside it and which contains none of its corners or its centre.
    data = np.zeros((40, 40), np.int8)
    data[20, 20] = OCCUPIED  # cell [1.0, 1.05] x [1.0, 1.05]
    world = World(grid=OccupancyGrid(data, 0.05))
    spike = np.array([[0.9, 1.02], [1.2, 1.015], [1.2, 1.03]])
    assert not points_in_polygon([[1.025, 1.025]], spike)[0]
    assert world.polygon_clearance(spike) == 0.0
    assert not world.is_free(spike)
    assert world.is_free(spike + np.array([0.0, 0.1]))


def test_clearance_to_people_is_disc_distance(lab: World) -> None:
    world = empty_world(people=[Person("p", 0.25, 0.0, np.array([[5.0, 5.0], [6.0, 5.0]]))])
    assert world.clearance(FOOTPRINT, Pose2D(4.0, 5.0, 0.0)) == pytest.approx(5.0 - 4.1835 - 0.25)
    assert world.clearance(FOOTPRINT, Pose2D(5.2, 5.0, 0.0)) < 0.0  # inside the body


def test_off_the_map_counts_as_blocked() -> None:
    data = np.zeros((40, 40), np.int8)  # no walls at all
    world = World(grid=OccupancyGrid(data, 0.05))
    assert world.clearance(FOOTPRINT, Pose2D(1.0, 1.0, 0.0)) == pytest.approx(1.0 - 0.752 - 0.0)
    assert world.collides(FOOTPRINT, Pose2D(0.5, 1.0, 0.0))


def test_timed_obstacles_come_and_go_and_changes_make_a_new_world() -> None:
    world = empty_world()
    box = rect_polygon(4.0, 4.0, 5.0, 5.0)
    blocked = world.with_obstacle(box, active=(10.0, 30.0), name="cart")
    assert blocked is not world and not world.timed_obstacles
    cell = blocked.grid.world_to_cell([4.5, 4.5])
    assert not blocked.blocked(9.9)[cell[1], cell[0]]
    assert blocked.blocked(10.0)[cell[1], cell[0]]
    assert not blocked.blocked(30.0)[cell[1], cell[0]]
    assert not blocked.static_grid().data[cell[1], cell[0]]
    static = world.with_obstacle(box)
    assert static.static_grid().data[cell[1], cell[0]] == OCCUPIED
    assert static.static_grid() is static.static_grid()  # cached
    assert world.static_grid().data[cell[1], cell[0]] == 0  # the original is untouched


# --------------------------------------------------------------------------- loading


def write(tmp_path: Path, body: str, name: str = "w.yaml") -> Path:
    """A world file next to a copy of the lab map."""
    for f in ("lab_map.yaml", "lab_map.pgm"):
        target = tmp_path / f
        if not target.exists():
            target.write_bytes(missions.path("worlds", "lab", f).read_bytes())
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


def test_a_minimal_world_needs_only_a_map(tmp_path: Path) -> None:
    world = load_world(write(tmp_path, "map: lab_map.yaml\n"))
    assert world.name == "w" and world.seed == 0
    assert world.codes == [] and world.people == [] and world.obstacles == []
    assert world.source == tmp_path / "w.yaml"


def test_map_path_is_relative_to_the_world_file(tmp_path: Path) -> None:
    sub = tmp_path / "sub"
    sub.mkdir()
    write(tmp_path, "x: 1\n", "unused.yaml")
    (sub / "w.yaml").write_text("map: ../lab_map.yaml\n")
    assert load_world(sub / "w.yaml").grid.width == 260


BAD = [
    ("", "empty file"),
    ("- 1\n", "top level must be a mapping"),
    ("name: x\n", "missing required key 'map'"),
    ("map: nowhere.yaml\n", "nowhere.yaml: map file not found"),
    ("map: lab_map.yaml\npeople: {}\n", "people (line 2): must be a list"),
    ("map: lab_map.yaml\nseed: -3\n", "seed (line 2): must be an integer >= 0"),
    ("map: lab_map.yaml\npeopel: []\n", "peopel (line 2): unknown key (did you mean 'people'?)"),
    ("map: lab_map.yaml\nrobot_start: [1, 2]\n", "robot_start (line 2): must be a list [x, y"),
    ("map: lab_map.yaml\nrobot_start: [6.5, 1.0, 0]\n", "robot_start (line 2): (6.5, 1) is in a"),
    ("map: lab_map.yaml\nrobot_start: [1, .nan, 0]\n", "robot_start[1] (line 2): must be finite"),
    (
        "map: lab_map.yaml\nobstacles:\n  - polygon: [[0, 0], [1, 1]]\n",
        "obstacles[0].polygon (line 3): needs at least 3 points",
    ),
    (
        "map: lab_map.yaml\nobstacles:\n  - polygon: [[0, 0], [1, 1], [1, 0], [0, 1]]\n",
        "obstacles[0].polygon (line 3): crosses itself",
    ),
    (
        "map: lab_map.yaml\nobstacles:\n  - polygon: [[0, 0], [1, 1], [2, 2]]\n",
        "obstacles[0].polygon (line 3): has no area",
    ),
    (
        "map: lab_map.yaml\nobstacles:\n  - polygon: [[0, 0], [1, a], [2, 0]]\n",
        "obstacles[0].polygon[1][1] (line 3): must be a number, got 'a'",
    ),
    (
        "map: lab_map.yaml\nobstacles:\n  - rect: [2, 0, 1, 1]\n",
        "obstacles[0].rect (line 3): needs x_min < x_max",
    ),
    (
        "map: lab_map.yaml\nobstacles:\n"
        "  - {rect: [0, 0, 1, 1], polygon: [[0, 0], [1, 0], [1, 1]]}\n",
        "obstacles[0] (line 3): needs exactly one of 'polygon'",
    ),
    (
        "map: lab_map.yaml\nobstacles:\n  - rect: [0, 0, 1, 1]\n    active: [5, 5]\n",
        "obstacles[0].active (line 4): needs t_start < t_end",
    ),
    (
        "map: lab_map.yaml\ncodes:\n  - text: ''\n    pose: [1, 1, 0]\n",
        "codes[0].text (line 3): must be a non-empty string",
    ),
    ("map: lab_map.yaml\ncodes:\n  - text: hi\n", "codes[0] (line 3): missing required key 'pose'"),
    (
        "map: lab_map.yaml\ncodes:\n  - {text: hi, pose: [1, 1, 0], size: -0.06}\n",
        "codes[0].size (line 3): must be > 0",
    ),
    (
        "map: lab_map.yaml\ncodes:\n  - {text: hi, pose: [40, 1, 0]}\n",
        "codes[0].pose (line 3): (40, 1) is off the map",
    ),
    (
        "map: lab_map.yaml\ncodes:\n  - {text: hi, pose: [1, 1, 0], colour: red}\n",
        "codes[0].colour (line 3): unknown key",
    ),
    ("map: lab_map.yaml\nshown_codes: ['']\n", "shown_codes[0] (line 2): must be a non-empty"),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1, path: [[1, 1]]}\n",
        "people[0].path (line 3): needs at least 2 points [[x, y], ...], got 1 points",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: -0.5, path: [[1, 1], [2, 1]]}\n",
        "people[0].speed (line 3): must be >= 0, got -0.5",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1, radius: 0, path: [[1, 1], [2, 1]]}\n",
        "people[0].radius (line 3): must be > 0",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1, mode: zigzag, path: [[1, 1], [2, 1]]}\n",
        "people[0].mode (line 3): must be one of loop, pingpong",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1, start_delay: -2, path: [[1, 1], [2, 1]]}\n",
        "people[0].start_delay (line 3): must be >= 0",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1, path: [[1, 1], [99, 1]]}\n",
        "people[0].path[1] (line 3): (99, 1) is off the map",
    ),
    ("map: lab_map.yaml\npeople:\n  - {path: [[1, 1], [2, 1]]}\n", "missing required key 'speed'"),
    (
        "map: lab_map.yaml\ncodes:\n  - {text: hi, pose: [1, 1, 0], size: 1e308}\n",
        "codes[0].size (line 3): must be <= 1, got 1e+308",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1e308, path: [[1, 1], [2, 1]]}\n",
        "people[0].speed (line 3): must be <= 3, got 1e+308",
    ),
    (
        "map: lab_map.yaml\npeople:\n  - {speed: 1, radius: 1e308, path: [[1, 1], [2, 1]]}\n",
        "people[0].radius (line 3): must be <= 1, got 1e+308",
    ),
    ("map: lab_map.yaml\npoints: {a: [1, 2]}\n", "points.a (line 2): must be a list [x, y, theta]"),
    ("map: [lab_map.yaml\n", "YAML syntax error"),
]


@pytest.mark.parametrize("body, message", BAD, ids=[m[:40] for _, m in BAD])
def test_every_problem_names_the_file_and_the_key(tmp_path: Path, body: str, message: str) -> None:
    path = write(tmp_path, body)
    with pytest.raises(WorldError) as info:
        load_world(path)
    text = str(info.value)
    assert isinstance(info.value, InputError)
    assert text.startswith(str(path))
    assert message in text


def test_all_problems_are_reported_at_once(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        """\
        map: lab_map.yaml
        seed: x
        people:
          - {speed: -1, path: [[1, 1], [2, 1]]}
          - {speed: 1, path: [[1, 1]]}
        """,
    )
    with pytest.raises(WorldError) as info:
        load_world(path)
    assert len(info.value.problems) == 3
    assert "3 problems" in str(info.value)


def test_a_malformed_code_text_is_a_legitimate_scenario(tmp_path: Path) -> None:
    path = write(
        tmp_path, "map: lab_map.yaml\ncodes:\n  - {text: 'goal 1 x 0 mars', pose: [1, 1, 0]}\n"
    )
    assert load_world(path).codes[0].text == "goal 1 x 0 mars"


def test_missing_world_file_is_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        load_world(tmp_path / "none.yaml")


def test_timed_obstacle_from_the_file(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "map: lab_map.yaml\nobstacles:\n"
        "  - {name: door, rect: [6.0, 2.05, 7.5, 3.0], active: [0, 20]}\n"
        "  - {name: later, rect: [1.0, 1.0, 1.2, 1.2], active: [5, null]}\n",
    )
    world = load_world(path)
    assert [o.name for o in world.timed_obstacles] == ["door", "later"]
    assert world.timed_obstacles[1].active == (5.0, math.inf)
    assert world.obstacles == []


def test_floor_code_corners_top_left_first_then_clockwise() -> None:
    code = FloorCode("x", Pose2D(1.0, 2.0, math.pi / 2), 0.06)  # its "up" is map +y
    c = code.corners()
    np.testing.assert_allclose(c.mean(axis=0), [1.0, 2.0])
    # Up = +y, so its left is -x: top-left is (-x, +y), then top-right (+x, +y).
    np.testing.assert_allclose(c[0], [0.97, 2.03])
    np.testing.assert_allclose(c[1], [1.03, 2.03])
    # Clockwise seen from above: negative signed area.
    x, y = c[:, 0], c[:, 1]
    assert np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) < 0


# --------------------------------------------------------------------------- the lab


def test_lab_map_is_the_drawn_geometry() -> None:
    """The shipped PGM cannot drift from hardware/sim/lab_world.py."""
    shipped = load_map(missions.path("worlds", "lab", "lab_map.yaml"))
    fresh = lab_world.lab_grid()
    assert shipped.resolution == fresh.resolution
    assert shipped.origin == fresh.origin
    np.testing.assert_array_equal(shipped.data, fresh.data)
    meta = read_map_yaml(missions.path("worlds", "lab", "lab_map.yaml"))
    assert meta.mode == "trinary"


def test_lab_is_twelve_by_nine_metres_inside_its_walls(lab: World) -> None:
    grid = lab.grid
    free = np.argwhere(grid.data == 0)  # (row, col)
    lo = grid.cell_to_world(free[:, ::-1].min(axis=0)) - grid.resolution / 2
    hi = grid.cell_to_world(free[:, ::-1].max(axis=0)) + grid.resolution / 2
    np.testing.assert_allclose(hi - lo, [12.0, 9.0])
    # Walls all round: every free cell is enclosed (no free cell on the map's edge, and
    # the occupied ring separates free from unknown).
    ring = np.concatenate([grid.data[0], grid.data[-1], grid.data[:, 0], grid.data[:, -1]])
    assert np.all(ring == -1)


def passage_profile(grid: OccupancyGrid, y: float) -> tuple[np.ndarray, np.ndarray]:
    """For each column: x of its centre and the width of the free run through ``y``."""
    row = grid.world_to_cell([0.0, y])[1]
    free = grid.data == 0
    xs, widths = [], []
    for col in range(grid.width):  # a test measurement, once per column
        if not free[row, col]:
            xs.append(grid.cell_to_world([col, row])[0])
            widths.append(0.0)
            continue
        up = row
        while up + 1 < grid.height and free[up + 1, col]:
            up += 1
        down = row
        while down - 1 >= 0 and free[down - 1, col]:
            down -= 1
        xs.append(grid.cell_to_world([col, row])[0])
        widths.append((up - down + 1) * grid.resolution)
    return np.array(xs), np.array(widths)


def test_the_tight_passage_measured_from_the_map(lab: World) -> None:
    xs, widths = passage_profile(lab.grid, 2.55)
    narrow = (widths > 0) & (widths < 1.2)
    np.testing.assert_allclose(widths[narrow], 0.95)  # the robot is 0.6875 m wide
    run = xs[narrow]
    assert run.max() - run.min() + lab.grid.resolution == pytest.approx(1.5)
    footprint_width = FOOTPRINT[:, 1].max() - FOOTPRINT[:, 1].min()
    assert 0.2 < 0.95 - footprint_width < 0.3  # it only just fits


def cspace_path_length(world: World, t: float, start: Pose2D, goal: Pose2D) -> float:
    """Shortest 8-connected path for a disc of the robot's half width (inf: none)."""
    grid = world.grid
    free = ~world.blocked(t)
    clear = distance_transform_edt(free) * grid.resolution - grid.resolution / 2
    ok = clear >= HALF_WIDTH + 0.02
    s = tuple(grid.world_to_cell([start.x, start.y])[::-1])
    g = tuple(grid.world_to_cell([goal.x, goal.y])[::-1])
    assert ok[s] and ok[g]
    dist = {s: 0.0}
    heap = [(0.0, s)]
    steps = [(a, b, math.hypot(a, b)) for a in (-1, 0, 1) for b in (-1, 0, 1) if a or b]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == g:
            return d * grid.resolution
        if d > dist[(r, c)]:
            continue
        for dr, dc, w in steps:
            n = (r + dr, c + dc)
            if 0 <= n[0] < ok.shape[0] and 0 <= n[1] < ok.shape[1] and ok[n]:
                nd = d + w
                if nd < dist.get(n, math.inf):
                    dist[n] = nd
                    heapq.heappush(heap, (nd, n))
    return math.inf


def test_the_passage_is_the_only_short_way_from_2_to_3(lab: World) -> None:
    p2, p3 = lab.points["2"], lab.points["3"]
    direct = cspace_path_length(lab, 0.0, p2, p3)
    assert direct == pytest.approx(p2.distance_to(p3), rel=0.02)
    blocked = lab.with_obstacle(rect_polygon(*lab_world.PASSAGE), active=(0.0, 20.0))
    around = cspace_path_length(blocked, 10.0, p2, p3)
    assert 2.0 * direct < around < math.inf  # the long way round exists
    assert cspace_path_length(blocked, 20.0, p2, p3) == pytest.approx(direct)


def test_four_codes_with_the_reference_texts(lab: World) -> None:
    pts = lab.points
    assert sorted(pts) == ["1", "2", "3", "4"]
    texts = [c.text for c in lab.codes]
    assert texts[0] == "initial_pos 1.5 1.5 0"
    assert lab.shown_codes == ["goal 4.6 2.55 0 map"]

    def pose_of(text: str) -> Pose2D:
        words = text.split()
        assert words[-1] == "map" and words[0] == "goal"
        return Pose2D(*(float(w) for w in words[1:4]))

    def same(a: Pose2D, b: Pose2D) -> bool:
        return a.distance_to(b) < 1e-9 and abs(a.theta - b.theta) < 1e-9

    # The initial_pos text is the true pose of the code it is printed on.
    x, y, th = (float(w) for w in texts[0].split()[1:])
    assert same(Pose2D(x, y, th), lab.codes[0].pose)
    # Code k lies on point k; its text is the goal at the next point (4 -> 1).
    for k, code in enumerate(lab.codes, start=1):
        assert code.size == pytest.approx(0.06)
        assert same(code.pose, pts[str(k)])
        if k > 1:
            assert same(pose_of(code.text), pts[str(k % 4 + 1)])
    assert same(pose_of(lab.shown_codes[0]), pts["2"])
    # The robot starts on point 1 with the code under the camera (near base_link).
    assert lab.robot_start.distance_to(pts["1"]) < 0.1


ROUTE_HEADINGS = {"1-2": (0.0, 0.0), "2-3": (0.0, 0.0), "3-4": (0.0, 3.1416), "4-1": (3.1416, 0.0)}


@pytest.mark.parametrize("leg", sorted(lab_world.ROUTES))
def test_every_leg_is_drivable_by_the_real_footprint(lab: World, leg: str) -> None:
    route = lab_world.ROUTES[leg]
    a, b = leg.split("-")
    assert route[0] == pytest.approx((lab.points[a].x, lab.points[a].y))
    assert route[-1] == pytest.approx((lab.points[b].x, lab.points[b].y))
    assert ROUTE_HEADINGS[leg] == (lab.points[a].theta, lab.points[b].theta)
    poses = lab_world.route_poses(route, *ROUTE_HEADINGS[leg])
    still = lab.with_changes(people=[])  # static things only: people get out of the way
    clearance = [still.clearance(FOOTPRINT, Pose2D(*p), max_distance=0.5) for p in poses]
    assert min(clearance) > 0.1


def test_leg_4_to_1_is_the_longest_and_most_complex() -> None:
    def length(route):
        return sum(math.dist(p, q) for p, q in itertools.pairwise(route))

    lengths = {leg: length(r) for leg, r in lab_world.ROUTES.items()}
    turns = {leg: len(r) - 2 for leg, r in lab_world.ROUTES.items()}
    assert max(lengths, key=lengths.get) == "4-1"
    assert lengths["4-1"] > 1.5 * max(v for k, v in lengths.items() if k != "4-1")
    assert turns["4-1"] >= 4 and turns["4-1"] > max(v for k, v in turns.items() if k != "4-1")


def test_two_people_cross_the_routes_and_walk_in_free_space(lab: World) -> None:
    assert len(lab.people) == 2
    blocked = lab.blocked(0.0)
    for person in lab.people:
        assert person.mode == "pingpong" and 0.5 <= person.speed <= 1.0
        assert person.radius == 0.25
        ts = np.linspace(0.0, 2 * person.length / person.speed + person.start_delay, 400)
        for x, y in person.positions_at(ts):
            # The disc is clear of every blocked cell.
            disc = np.array(
                [
                    [x + 0.25 * math.cos(a), y + 0.25 * math.sin(a)]
                    for a in np.linspace(0, 2 * math.pi, 24)
                ]
                + [[x, y]]
            )
            cells = lab.grid.world_to_cell(disc)
            assert not blocked[cells[:, 1], cells[:, 0]].any()
    # Each person's path meets a leg's route (within the robot's half width).
    for person in lab.people:
        near = False
        for route in lab_world.ROUTES.values():
            poses = lab_world.route_poses(route, 0.0, 0.0)
            ts = np.linspace(0, person.length / max(person.speed, 1e-9) + person.start_delay, 200)
            pos = person.positions_at(ts)
            d = np.linalg.norm(pos[:, None, :] - poses[None, :, :2], axis=-1)
            near |= bool(d.min() < HALF_WIDTH)
        assert near, person.name


def test_lab_world_writes_its_map(tmp_path: Path) -> None:
    yaml_path = lab_world.write_lab_map(tmp_path)
    np.testing.assert_array_equal(load_map(yaml_path).data, lab_world.lab_grid().data)
    assert lab_world.main([str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "lab_map.pgm").exists()


# --------------------------------------------------------------------------- depot


def test_depot_world_loads_with_its_start_in_free_space() -> None:
    world = load_world(DEPOT)
    assert world.name == "depot" and world.grid.width == 604
    assert len(world.codes) >= 3 and len(world.people) == 1
    assert world.clearance(FOOTPRINT, world.robot_start) > 0.5
    for code in world.codes:
        assert not world.collides(FOOTPRINT, code.pose), code.text
    shipped = missions.path("worlds", "depot", "depot.pgm").read_bytes()
    assert shipped == (Path(__file__).parent / "data" / "maps" / "depot.pgm").read_bytes()


# --------------------------------------------------------------------------- CLI


@pytest.fixture
def sim_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.sim_cmd",))


def test_sim_camera_saves_frames(sim_only, tmp_path: Path, capsys) -> None:
    pytest.importorskip("navexec.hardware.sim.camera_twin",
                        reason="the camera twin is not written yet")
    out = tmp_path / "frames"
    rc = cli.main(["sim", "camera", "--world", str(LAB), "--out", str(out), "--count", "2"])
    text = capsys.readouterr().out
    assert rc == 0
    frames = sorted(out.glob("*.png"))
    assert [f.name for f in frames] == ["frame_000.png", "frame_001.png"]
    import cv2

    img = cv2.imread(str(frames[0]), cv2.IMREAD_UNCHANGED)
    assert img.shape[:2] == (480, 640)
    assert "initial_pos 1.5 1.5 0" in text  # the start pose has the code in view


def test_sim_camera_bad_input_exits_2(sim_only, tmp_path: Path, capsys) -> None:
    rc = cli.main(["sim", "camera", "--world", str(tmp_path / "no.yaml"), "--out", str(tmp_path)])
    assert rc == 2
    assert "no.yaml" in capsys.readouterr().err
    rc = cli.main(
        ["sim", "camera", "--world", str(LAB), "--pose", "99", "0", "0", "--out", str(tmp_path)]
    )
    assert rc == 2
    assert "off the map" in capsys.readouterr().err


def test_sim_without_a_twin_prints_help_and_exits_2(sim_only, capsys) -> None:
    assert cli.main(["sim"]) == 2
    assert "lidar" in capsys.readouterr().err


@pytest.mark.parametrize("mode, path", [("pingpong", [[0.0, 0.0], [4.0, 0.0]]),
                                        ("loop", [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])])
def test_a_person_turned_back_walks_the_other_way_from_where_they_are(mode, path) -> None:
    from navexec.hardware.sim.world import Person

    p = Person("x", 0.25, 1.0, np.array(path), mode, start_delay=1.0)
    t = 10.3
    back = p.turned_back(t)
    here, ahead = np.array(p.position_at(t)), np.array(p.position_at(t + 0.5))
    assert np.allclose(back.position_at(t), here)
    step = np.array(back.position_at(t + 0.5)) - here
    assert np.allclose(step, -(ahead - here))  # the same speed, the other way
    assert Person("y", 0.25, 1.0, np.array(path), mode, start_delay=1.0).turned_back(0.5) is None


def test_sim_robot_casts_each_plc_cycle_from_its_own_pose():
    """SimRobot casts a control period's lidar packets at once, each from the pose of
    the PLC cycle that sent it, with the people as they were then: the bytes and the
    stamps fed to the driver are those of casting cycle by cycle, while a person waits
    for the robot too."""
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import Person, load_world

    world = load_world(LAB)
    # a person walking at the robot, who will stop and wait for it
    start = world.robot_start
    walker = Person("dan", 0.25, 0.6, ((start.x + 1.6, start.y), (start.x - 3.0, start.y)))
    world = world.with_changes(people=[walker])
    profile = load_profile(missions.path("robots", "reference.yaml"))
    robot = SimRobot(world, profile, seed=4)
    fed: list[tuple[bytes, float]] = []
    feed = robot.pipeline.feed_chunks
    robot.pipeline.feed_chunks = lambda chunks: (fed.extend(chunks), feed(chunks))[1]
    cycles: list[tuple[float, float, Pose2D, tuple]] = []
    tick = robot.plc.tick

    def traced_tick():
        t0 = robot.clock.now()
        tick()
        cycles.append((t0, robot.clock.now(), robot.twin.true_pose, tuple(robot.world.people)))

    robot.plc.tick = traced_tick
    robot.start()
    robot.link.command(0.2, 0.4)
    for _ in range(10):
        robot.advance(0.2)
    assert robot._waited or robot.world.people[0] is not walker  # someone waited
    twin = robot.lidar_twin
    expected = []
    for t0, t1, pose, people in cycles:
        twin.world.people = list(people)
        data = twin.packets_between(t0, t1, pose)
        if data:
            expected.append((data, t1))
    assert len(fed) > 100 and fed == expected


def test_people_far_from_the_robot_skip_the_yield_test_without_changing_anything():
    """The simulator looks at people far from the robot again only when they could have
    come within reach: walkers that wait for the robot do so exactly as when every
    person is tested every PLC cycle."""
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import Person, load_world

    start = load_world(LAB).robot_start
    walkers = [Person("dan", 0.25, 0.8, ((start.x + 4.0, start.y), (start.x - 3.0, start.y))),
               Person("eve", 0.25, 0.6, ((start.x + 0.3, start.y + 3.0),
                                         (start.x + 0.3, start.y - 0.3)))]
    profile = load_profile(missions.path("robots", "reference.yaml"))

    def drive(exhaustive: bool):
        world = load_world(LAB).with_changes(people=list(walkers))
        robot = SimRobot(world, profile, seed=2)
        if exhaustive:
            robot._body_reach = 1e9  # everyone always within reach: the exact test each cycle
        robot.start()
        robot.link.command(0.15, 0.0)
        for _ in range(40):
            robot.advance(0.2)
        return robot

    def state(robot):
        return [(p.name, p.start_delay, p.direction) for p in robot.world.people]

    fast, slow = drive(False), drive(True)
    assert state(fast) == state(slow)
    assert any(p.start_delay > 0.0 for p in fast.world.people)  # somebody waited
    assert fast.twin.true_pose == slow.twin.true_pose


def test_a_person_the_robot_blocks_at_the_end_of_their_line_steps_aside_and_comes_back():
    """A person at the end of their line with the robot across it cannot turn back
    (that leads into the robot again): they step a metre square to the robot's heading,
    stand there, come back and go on with their walk, never touching the robot."""
    from navexec.hardware.sim import step_aside
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import Person, load_world, signed_distance_to_polygon

    world = load_world(LAB)
    start = world.robot_start
    home = start.transform_points(np.array([[0.75, 0.0]]))[0]
    far = start.transform_points(np.array([[-2.5, 0.0]]))[0]
    line = np.array([home, far])
    world = world.with_changes(people=[Person("fay", 0.25, 0.6, line)])
    robot = SimRobot(world, load_profile(missions.path("robots", "reference.yaml")), seed=1)
    robot.start()
    seen = []
    for _ in range(110):  # 22 s, the robot standing still
        robot.advance(0.2)
        t = robot.clock.now()
        person = robot.world.people[0]
        seen.append((t, np.array(person.position_at(t)), np.array_equal(person.path, line)))
    body = start.transform_points(robot.footprint)
    gaps = np.array([signed_distance_to_polygon(xy[None, :], body)[0] - 0.25 for _, xy, _ in seen])
    assert gaps.min() > 0.0
    t_aside = SimRobot.TURN_BACK_AFTER + step_aside.STEP / 0.6 + 1.0
    local = start.inverse().transform_points(np.array([xy for t, xy, _ in seen if t > t_aside][:5]))
    assert np.allclose(local[:, 0], 0.75, atol=0.05) and np.allclose(local[:, 1], 1.0, atol=0.05)
    back = [t for t, xy, own in seen if t > t_aside + step_aside.STAND and own
            and np.allclose(xy, home, atol=0.05)]
    assert back  # home again, on their own walk (waiting for the robot again)


def test_the_way_home_from_a_second_step_aside_runs_back_the_way_the_person_came():
    """Stepping aside again on the way out or on the way home: the new leg starts where
    they stand, and the way home runs back through there along the floor walked."""
    from navexec.hardware.sim import step_aside
    from navexec.hardware.sim.world import Person

    walk = Person("gus", 0.25, 0.5, ((0.0, 0.0), (4.0, 0.0)))
    out, aside = step_aside.leave(walk, 2.0, (1.0, 1.0))  # at (1, 0) at t = 2: out to (1, 1)
    here = out.position_at(3.0)  # half way out
    out2, aside2 = step_aside.again(out, aside, 3.0, (2.0, 0.5))
    assert np.allclose(out2.path, [here, (2.0, 0.5)]) and out2.start_delay == 3.0
    assert aside2.home == aside.home and aside2.walk is walk and aside2.since == 2.0
    t_there = 3.0 + out2.length / 0.5
    back, aside3 = step_aside.advance(out2, aside2, t_there)
    assert np.allclose(back.path, [(2.0, 0.5), here, aside.home])  # by the way they came
    # kept waiting on the way home, between the spot and ``here``: out again from there,
    # and home through the corner not passed yet
    t_mid = back.start_delay + 0.5 * math.dist((2.0, 0.5), here) / 0.5
    mid = back.position_at(t_mid)
    out3, aside4 = step_aside.again(back, aside3, t_mid, (2.5, 1.5))
    assert not aside4.back and np.allclose(aside4.way, [mid, here])
    back2, _ = step_aside.advance(out3, aside4, t_mid + out3.length / 0.5)
    assert np.allclose(back2.path, [(2.5, 1.5), mid, here, aside.home])


def test_a_person_the_robot_comes_up_to_while_they_step_aside_steps_aside_again():
    """A person on their way to a spot aside whom the robot stands in front of (it drove
    up to them) does not wait there for good: after ``TURN_BACK_AFTER`` s they step
    aside again, away from the robot, come home the way they went and walk on, never
    touching it."""
    from navexec.hardware.sim import step_aside
    from navexec.hardware.sim.sim_robot import SimRobot
    from navexec.hardware.sim.world import Person, load_world, signed_distance_to_polygon

    world = load_world(LAB)
    start = world.robot_start
    home, spot, far = start.transform_points(np.array([[0.1, 1.6], [0.1, 0.2], [0.1, 3.0]]))
    walk = Person("hal", 0.25, 0.6, (home, far))
    robot = SimRobot(world.with_changes(people=[walk]),
                     load_profile(missions.path("robots", "reference.yaml")), seed=1)
    robot.world.people[0], robot._aside[0] = step_aside.leave(walk, 0.0, tuple(spot))
    robot.start()
    seen, spots = [], set()
    for _ in range(125):  # 25 s, the robot standing still
        robot.advance(0.2)
        t = robot.clock.now()
        seen.append(np.array(robot.world.people[0].position_at(t)))
        if 0 in robot._aside:
            spots.add(robot._aside[0].spot)
    gaps = signed_distance_to_polygon(np.array(seen), start.transform_points(robot.footprint))
    assert (gaps - 0.25).min() > 0.0
    assert len(spots) == 2  # the first spot, then one away from the robot
    (other,) = spots - {tuple(spot)}
    assert math.dist(other, home) < math.dist(tuple(spot), home)
    assert 0 not in robot._aside and np.array_equal(robot.world.people[0].path, walk.path)


def _walk_at_robot(firm: bool, seconds: float, blockers=None, person=None, firm_names=None):
    """A person walking straight at the robot's nose, the robot standing still."""
    from navexec.hardware.sim.sim_robot import Disturbances, SimRobot
    from navexec.hardware.sim.world import Person, load_world

    world = load_world(LAB)
    start = world.robot_start
    if person is None:
        a, b = start.transform_points(np.array([[2.5, 0.0], [-1.5, 0.0]]))
        person = Person("ida", 0.25, 0.6, np.array([a, b]), mode="once")
    robot = SimRobot(world.with_changes(people=[person]),
                     load_profile(missions.path("robots", "reference.yaml")), seed=1,
                     disturbances=Disturbances(firm_people=firm, blockers=blockers or {},
                                               firm_names=firm_names))
    robot.start()
    seen = []
    for _ in range(round(seconds / 0.2)):
        robot.advance(0.2)
        t = robot.clock.now()
        seen.append((t, np.array(robot.world.people[0].position_at(t))))
    return robot, start, seen


def _gaps(robot, start, seen):
    from navexec.hardware.sim.world import signed_distance_to_polygon

    body = start.transform_points(robot.footprint)
    return np.array([signed_distance_to_polygon(xy[None, :], body)[0] - 0.25 for _, xy in seen])


def test_firm_people_walk_up_to_the_robot_and_stand_there_instead_of_giving_way():
    """A firm person keeps walking until a hand's breadth from the body (polite ones keep
    a quarter metre and turn back within seconds), never touches it, and after standing
    FIRM.turn_back_after s in front of a robot that does not move goes back."""
    from navexec.hardware.sim.sim_robot import FIRM, POLITE

    robot, start, seen = _walk_at_robot(True, FIRM.turn_back_after + 12.0)
    gaps = _gaps(robot, start, seen)
    t = np.array([t for t, _ in seen])
    standing = gaps[(t > 8.0) & (t < FIRM.turn_back_after)]
    assert gaps.min() > 0.0  # never into the body
    assert standing.max() < POLITE.gap  # closer than a polite person ever comes
    assert np.ptp(standing) < 1e-3  # standing, not turning back
    assert gaps[-1] > 1.0  # tired of waiting: gone back
    polite, pstart, pseen = _walk_at_robot(False, 8.0)
    assert _gaps(polite, pstart, pseen).min() >= POLITE.gap - 0.05
    # firm_names: only the people named are firm, the others keep polite manners
    other, ostart, oseen = _walk_at_robot(True, 8.0, firm_names=frozenset({"someone"}))
    assert _gaps(other, ostart, oseen).min() >= POLITE.gap - 0.05
    named, nstart, nseen = _walk_at_robot(True, 12.0, firm_names=frozenset({"ida"}))
    assert _gaps(named, nstart, nseen).min() < POLITE.gap


def test_a_blocker_stands_until_the_robot_comes_near_then_holds_and_walks_on():
    """A blocker (a person chatting in a doorway) stands at their first point however
    long the robot is away; once the robot is near they stand ``hold`` s more and walk
    their path once."""
    from navexec.hardware.sim.world import Person, load_world

    start = load_world(LAB).robot_start
    a, b = start.transform_points(np.array([[1.6, 0.0], [1.6, 3.0]]))
    blocker = Person("jo", 0.25, 0.6, np.array([a, b]), mode="once")
    _, _, seen = _walk_at_robot(False, 12.0, blockers={"jo": 6.0}, person=blocker)
    early = [xy for t, xy in seen if t < 6.0]
    assert np.allclose(early, a, atol=1e-6)  # stands there while the robot is near
    assert np.allclose(seen[-1][1], b, atol=0.05)  # then walked to the end and stays
    # their path leads toward the robot: they leave the other way, through where they stand
    a2, toward_end, away_end = start.transform_points(
        np.array([[1.6, 0.4], [1.6, -0.5], [1.6, 1.3]]))
    toward = Person("jo", 0.25, 0.6, np.array([a2, toward_end]), mode="once")
    _, _, seen = _walk_at_robot(False, 14.0, blockers={"jo": 6.0}, person=toward)
    assert np.allclose(seen[-1][1], away_end, atol=0.05)
    far = Person("jo", 0.25, 0.6, np.array([a + np.array([30.0, 0.0]), b]), mode="once")
    with pytest.raises(ValueError, match="no person named"):
        _walk_at_robot(False, 0.2, blockers={"kim": 1.0}, person=far)


def test_a_person_walking_once_stays_at_the_end_and_turns_back_the_way_they_came():
    from navexec.hardware.sim.world import Person

    p = Person("lu", 0.25, 1.0, ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0)), mode="once")
    assert np.allclose(p.positions_at([1.0, 3.0, 10.0]), [[1.0, 0.0], [2.0, 1.0], [2.0, 2.0]])
    back = p.turned_back(3.0)
    assert np.allclose(back.path, [[2.0, 1.0], [2.0, 0.0], [0.0, 0.0]])
    assert np.allclose(back.position_at(4.0), (2.0, 0.0))
    assert p.turned_back(10.0) is None  # at the end: nothing to turn back along


def test_a_person_who_leaves_is_gone_for_the_lidar_and_for_collisions() -> None:
    from navexec.hardware.sim.raycast import WorldCaster

    p = Person("ed", 0.25, 1.0, ((2.0, 5.0), (6.0, 5.0)), mode="leave", start_delay=1.0)
    assert np.allclose(p.positions_at([0.0, 3.0, 5.0]), [[2.0, 5.0], [4.0, 5.0], [6.0, 5.0]])
    world = empty_world(people=[p])
    caster = WorldCaster(world)
    seen = caster.cast(np.array([[5.0, 3.0]]), np.array([math.pi / 2]), 8.0, t=4.0)
    gone = caster.cast(np.array([[5.0, 3.0]]), np.array([math.pi / 2]), 8.0, t=5.5)
    assert seen[0] < 2.0 < 4.5 < gone[0]  # through the person to the wall beyond
    square = [[5.6, 4.6], [6.4, 4.6], [6.4, 5.4], [5.6, 5.4]]  # where the walk ended
    assert world.polygon_clearance(square, t=5.0) < 0.0 < world.polygon_clearance(square, t=5.5)
    assert p.turned_back(5.5) is None  # gone: nobody to turn back
    back = p.turned_back(3.0)  # turned back before the end: leaves where they came from
    assert back.mode == "leave" and np.allclose(back.path[-1], (2.0, 5.0))


def test_points_in_polygon_equals_the_vectorised_even_odd_formula() -> None:
    rng = np.random.default_rng(3)
    for k in range(300):
        poly = rng.normal(0.0, 1.0, (int(rng.integers(3, 10)), 2))
        if k % 3 == 0:
            poly = np.round(poly * 4) / 4  # horizontal edges, points on edges below
        pts = np.round(rng.normal(0.0, 1.5, (40, 2)) * 4) / 4
        a, b = poly[None], np.roll(poly, -1, axis=0)[None]
        px, py = pts[:, 0:1], pts[:, 1:2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[..., 0] + (py - a[..., 1]) * (b[..., 0] - a[..., 0]) / (
                b[..., 1] - a[..., 1])
        want = np.count_nonzero(((a[..., 1] > py) != (b[..., 1] > py)) & (px < x_cross),
                                axis=1) % 2 == 1
        assert np.array_equal(points_in_polygon(pts, poly), want), k


def test_a_person_shows_the_codes_again_to_a_robot_that_took_none() -> None:
    """A robot standing still through the whole showing (slow to start: the real
    drivers on a busy computer) gets the shown codes again; one that drives off after
    a code gets no repeat."""
    from navexec.hardware.sim.sim_robot import Disturbances, SimRobot

    world = load_world(LAB)
    profile = load_profile(missions.path("robots", "reference.yaml"))
    dist = Disturbances(shown_at=1.0, shown_for=2.0)
    robot = SimRobot(world, profile, seed=1, disturbances=dist)
    robot.start()
    held = []
    for _ in range(60):  # 12 s standing still: shown 1-3 s, again 5-7 s, 9-11 s
        robot.advance(0.2)
        held.append((robot.clock.now(), robot.held_code))
    shown = [t for t, code in held if code is not None]
    assert shown and all(code.text == world.shown_codes[0] for _, code in held if code)
    starts = [t for (_, prev), (t, c) in itertools.pairwise(held)
              if c is not None and prev is None]
    assert len(starts) >= 2 and starts[1] - starts[0] == pytest.approx(4.0, abs=0.25)
    robot.stop()


def test_a_robot_that_drives_off_after_the_code_is_shown_it_no_more() -> None:
    from navexec.hardware.sim.sim_robot import Disturbances, SimRobot

    world = load_world(LAB)
    profile = load_profile(missions.path("robots", "reference.yaml"))
    robot = SimRobot(world, profile, seed=1, disturbances=Disturbances(shown_at=1.0,
                                                                        shown_for=2.0))
    robot.start()
    while robot.held_code is None:
        robot.advance(0.2)
    held = []
    for k in range(50):  # drives off for 1 s, then stands 9 s
        robot.link.command(0.2 if k < 5 else 0.0, 0.0)
        robot.advance(0.2)
        held.append(robot.held_code)
    assert robot.true_pose.distance_to(world.robot_start) > 0.1
    assert all(code is None for code in held[10:])
    robot.stop()
