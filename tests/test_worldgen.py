"""The world generator (hardware.sim.worldgen) and ``navexec world``.

Generated worlds are reproducible (same kind and seed: the same bytes), load as worlds
and missions, have the corridor and door widths the module documents (measured on the
map), and put the QR tour where the long reference robot fits, can turn and can drive
from one pose to the next. One slow test drives a generated office tour with the real
executive.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from navexec import missions
from navexec.executive.mission import load_mission, use_problems
from navexec.hardware.sim import worldgen
from navexec.hardware.sim.world import blocked_cells, load_world
from navexec.nav_stack.errors import InputError, MapError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.maps import load_map, read_png
from navexec.nav_stack.qr import QrGoal, QrInitialPose, parse_qr_text

SEEDS = (0, 1, 2)
CASES = list(itertools.product(worldgen.KINDS, SEEDS))
FOOTPRINT = worldgen.reference_footprint()
#: The generated office whose tour the slow test drives (a short tour, 4 legs; the
#: zoo suite drives the longer ones through doors).
SLOW_OFFICE_SEED = 1


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> dict[tuple[str, int], worldgen.GeneratedWorld]:
    """Every kind for a few seeds, generated once for the module."""
    out = tmp_path_factory.mktemp("worlds")
    return {(k, s): worldgen.generate(k, s, out / k) for k, s in CASES}


def _tour(world) -> list[Pose2D]:
    return [c.pose for c in world.codes]


# --------------------------------------------------------------------------- bytes


@pytest.mark.parametrize("kind", worldgen.KINDS)
def test_same_seed_gives_the_same_bytes(kind, generated, tmp_path):
    first = generated[(kind, 1)]
    again = worldgen.generate(kind, 1, tmp_path)
    assert [p.name for p in again.paths] == [p.name for p in first.paths]
    for a, b in zip(first.paths, again.paths, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name
    assert again.goals == first.goals


@pytest.mark.parametrize("kind", worldgen.KINDS)
def test_different_seeds_give_different_worlds(kind, generated):
    worlds = [generated[(kind, s)] for s in SEEDS]
    for a, b in itertools.combinations(worlds, 2):
        assert a.map_image.read_bytes() != b.map_image.read_bytes()
        assert a.world.read_bytes() != b.world.read_bytes()
        assert a.goals != b.goals


def test_files_are_named_after_kind_and_seed(generated):
    g = generated[("warehouse", 2)]
    assert [p.name for p in g.paths] == [
        "warehouse_2_map.pgm", "warehouse_2_map.yaml", "warehouse_2.yaml",
        "warehouse_2_mission.yaml",
    ]
    assert all(p.is_file() for p in g.paths)
    line = g.describe()
    assert "\n" not in line and "warehouse_2" in line and "goals" in line


# --------------------------------------------------------------------------- loading


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_world_and_mission_load(kind, seed, generated):
    g = generated[(kind, seed)]
    world = load_world(g.world)
    mission = load_mission(g.mission)
    assert mission.world == g.world.resolve()
    assert use_problems(mission, world.grid) == []
    assert [s.kind for s in mission.steps] == ["localise_qr", "qr_tour"]
    tour = mission.steps[1].options
    assert tour["first_goal"] == "shown" and tour["until"] == "return_to_start"
    assert tour["leg_timeout"] >= 300 and mission.max_time >= 600
    assert "closest_reachable" in mission.recovery.behaviours
    # the map: map_server trinary, 0.05 m cells, walls occupied, unknown outside
    grid = load_map(g.map_yaml)
    assert grid.resolution == pytest.approx(0.05) and grid.mode == "trinary"
    assert set(np.unique(grid.data).tolist()) == {-1, 0, 100}
    assert (grid.data[0] == -1).all() and (grid.data[:, -1] == -1).all()


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_codes_chain_the_tour_back_to_the_start(kind, seed, generated):
    g = generated[(kind, seed)]
    world = load_world(g.world)
    assert 3 <= len(g.goals) <= 5
    poses = _tour(world)
    assert poses == [g.start, *g.goals]
    first = parse_qr_text(world.codes[0].text)
    assert isinstance(first, QrInitialPose) and first.pose == g.start
    nexts = [*g.goals[1:], g.start]
    for code, target in zip(world.codes[1:], nexts, strict=True):
        value = parse_qr_text(code.text)
        assert isinstance(value, QrGoal) and value.frame == "map"
        assert value.pose == target
    shown = parse_qr_text(world.shown_codes[0])
    assert isinstance(shown, QrGoal) and shown.pose == g.goals[0]
    # consecutive poses far apart; the robot starts with the start code beside the axis
    ring = [g.start, *g.goals, g.start]
    for a, b in itertools.pairwise(ring):
        assert math.hypot(b.x - a.x, b.y - a.y) >= worldgen.MIN_LEG - 1e-9
    rs = world.robot_start
    assert 0.06 <= math.hypot(rs.x - g.start.x, rs.y - g.start.y) <= 0.1
    assert not world.collides(FOOTPRINT, rs)
    assert len(g.leg_lengths) == len(g.goals) + 1
    assert all(worldgen.MIN_LEG - 0.1 <= v <= worldgen.MAX_LEG for v in g.leg_lengths)


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_people_and_obstacles_keep_off_the_codes(kind, seed, generated):
    g = generated[(kind, seed)]
    world = load_world(g.world)
    codes = np.array([[p.x, p.y] for p in _tour(world)])
    assert 1 <= len(world.people) <= 3
    for person in world.people:
        assert person.mode == "pingpong" and person.radius == 0.25
        assert 0.4 <= person.speed <= 0.9 and 0.0 <= person.start_delay <= 8.0
        assert 3.0 - 1e-6 <= person.length <= 8.0 + 1e-6
        walk = person.positions_at(np.linspace(person.start_delay, person.start_delay
                                               + person.length / person.speed, 50))
        d = np.hypot(walk[:, None, 0] - codes[None, :, 0], walk[:, None, 1] - codes[None, :, 1])
        assert d.min() >= worldgen.PEOPLE_CODE_CLEARANCE - 0.05
        # the whole walk is on free floor (map and obstacles)
        assert world.room(0.0)[tuple(world.grid.world_to_cell(walk)[:, ::-1].T)].min() >= 0.25
    assert 1 <= len(world.obstacles) <= 4
    mapped = blocked_cells(world.grid)
    for poly in world.obstacles:
        centre = poly.mean(axis=0)
        assert np.hypot(*(codes - centre).T).min() >= worldgen.OBSTACLE_CODE_CLEARANCE - 0.05
        cell = world.grid.world_to_cell(centre)
        assert not mapped[cell[1], cell[0]]  # unmapped: on free floor of the map


# --------------------------------------------------------------------------- widths


def _runs_across(grid, rect, axis) -> np.ndarray:
    """Free run (cells) across the passage at each station along it, through its
    middle line (vectorised over the stations)."""
    free = grid.data == 0
    ox, oy, _ = grid.origin
    res = grid.resolution
    c0, r0, c1, r1 = (round(v) for v in ((rect[0] - ox) / res, (rect[1] - oy) / res,
                                                (rect[2] - ox) / res, (rect[3] - oy) / res))
    if axis == "x":  # stations are columns, the run goes along the rows
        block, mid = free[:, c0:c1], (r0 + r1) // 2
    else:
        block, mid = free[r0:r1, :].T, (c0 + c1) // 2
    assert block[mid].all(), "the passage's middle line is not free"
    up = np.argmin(block[mid:], axis=0)
    down = np.argmin(block[mid::-1], axis=0)
    return up + down - 1


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_corridor_and_door_widths_on_the_map(kind, seed, generated):
    g = generated[(kind, seed)]
    grid = load_map(g.map_yaml)
    lo, hi = worldgen.CORRIDOR_WIDTH
    assert g.corridors
    for p in g.corridors:
        measured = _runs_across(grid, p.rect, p.axis).min() * grid.resolution
        assert measured == pytest.approx(p.width), p.name
        assert lo - 1e-9 <= measured <= hi + 1e-9, p.name
    if kind == "office":
        assert g.doors
    lo, hi = worldgen.DOOR_WIDTH
    for p in g.doors:
        runs = _runs_across(grid, p.rect, p.axis)  # along the wall, through the opening
        assert runs.min() == runs.max(), p.name  # a doorway through the wall, jambs square
        measured = runs.min() * grid.resolution
        assert measured == pytest.approx(p.width), p.name
        assert lo - 1e-9 <= measured <= hi + 1e-9, p.name


def test_widths_cover_their_ranges(generated):
    """Over the worlds of the module the widths are spread over the documented ranges."""
    corridors = [p.width for g in generated.values() for p in g.corridors]
    doors = [p.width for g in generated.values() for p in g.doors]
    assert min(corridors) < 1.6 and max(corridors) > 2.5
    assert min(doors) < 1.0 and max(doors) > 1.4


# --------------------------------------------------------------------------- tour


@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_goal_poses_are_free_turnable_and_connected(kind, seed, generated):
    g = generated[(kind, seed)]
    world = load_world(g.world)
    poses = _tour(world)
    for p in poses:  # the exact footprint fits, at every heading: the robot can turn there
        for a in range(0, 360, 10):
            q = Pose2D(p.x, p.y, p.theta + math.radians(a))
            assert not world.collides(FOOTPRINT, q, margin=0.05), (p, a)
    # the generator's configuration space (drive and turn) joins them, obstacles in
    assert worldgen.poses_connected(world, poses)
    # and, independently, a necessary condition: the free space eroded by the robot's
    # half-width is one piece from each pose to the next
    half = float(np.abs(FOOTPRINT[:, 1]).max())
    room = world.room(0.0)
    labels, _ = ndimage.label(room >= half)
    cells = [world.grid.world_to_cell(np.array([p.x, p.y])) for p in poses]
    ids = {int(labels[c[1], c[0]]) for c in cells}
    assert len(ids) == 1 and 0 not in ids


def test_configuration_space_matches_the_exact_footprint():
    """Poses the configuration space calls free have the exact footprint clear of walls
    by the margin, up to the cell rounding (a cell counts when its centre is within
    margin + res/2, so a square corner can come res * (1/sqrt(2) - 1/2) nearer)."""
    g = load_world(missions.path("worlds", "lab", "lab.yaml")).with_changes(people=[])
    cs, frame = worldgen.configuration_space(g)
    slack = frame.res * (1.0 / math.sqrt(2.0) - 0.5)
    rng = np.random.default_rng(0)
    k, rows, cols = np.nonzero(cs.free)
    for i in rng.choice(len(k), 300, replace=False):
        x, y = frame.centres(np.array([rows[i]]), np.array([cols[i]]))[0]
        pose = Pose2D(float(x), float(y), k[i] * math.pi / 4)
        assert g.clearance(FOOTPRINT, pose, max_distance=0.3) >= worldgen.ROUTE_MARGIN - slack
    spin_rows, spin_cols = np.nonzero(cs.turn_free())
    for i in rng.choice(len(spin_rows), 50, replace=False):
        x, y = frame.centres(np.array([spin_rows[i]]), np.array([spin_cols[i]]))[0]
        for a in range(0, 360, 15):
            pose = Pose2D(float(x), float(y), math.radians(a))
            assert (g.clearance(FOOTPRINT, pose, max_distance=0.3)
                    >= worldgen.TURN_SWEEP_MARGIN - slack)


def test_lab_tour_is_connected_and_its_passage_too_tight_for_tours():
    """On the shipped lab map the configuration space joins the reference tour's points
    (the long way round); the 0.95 m passage (13 cm a side) is drivable with 8 cm of
    margin but not with the generator's, and nobody turns inside it."""
    lab = load_world(missions.path("worlds", "lab", "lab.yaml")).with_changes(obstacles=[],
                                                                               people=[])
    points = [lab.points[k] for k in ("1", "2", "3", "4")]
    assert worldgen.poses_connected(lab, points)
    strict, frame = worldgen.configuration_space(lab)
    loose = worldgen.ConfigSpace(frame.blocked, frame.res, FOOTPRINT, margin=0.08)
    r, c = frame.cell([6.75, 2.53])
    assert loose.free[0, r, c] and not loose.turn_free()[r, c]
    assert not strict.free[0, r, c]


def test_a_smaller_robot_gets_a_tour_too(tmp_path):
    small = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])
    g = worldgen.generate("corridors", 5, tmp_path, footprint=small)
    world = load_world(g.world)
    assert all(not world.collides(small, p, margin=0.1) for p in _tour(world))


def test_bad_arguments(tmp_path):
    with pytest.raises(InputError, match="kind"):
        worldgen.generate("castle", 0, tmp_path)
    with pytest.raises(InputError, match="seed"):
        worldgen.generate("office", -1, tmp_path)
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(InputError, match="is a file"):
        worldgen.generate("office", 0, target)
    with pytest.raises(InputError, match="name"):
        worldgen.from_map(missions.path("worlds", "depot", "depot.yaml"), 0, tmp_path, "a/b")


# --------------------------------------------------------------------------- from_map

MAPS = Path(__file__).resolve().parent / "data" / "maps"


@pytest.mark.parametrize("name", ["depot", "smoothers_world", "warehouse"])
def test_from_map_puts_a_tour_on_a_real_map(name, tmp_path):
    src = MAPS / f"{name}.yaml"
    g = worldgen.from_map(src, 3, tmp_path, f"{name}_tour", n_goals=3, n_people=2)
    world = load_world(g.world)
    load_mission(g.mission)
    assert len(g.goals) == 3 and g.kind == "map"
    assert np.array_equal(world.grid.data, load_map(src).data)  # the map, copied
    assert g.map_yaml.parent == tmp_path and g.map_image.parent == tmp_path
    poses = _tour(world)
    assert all(not world.collides(FOOTPRINT, p, margin=0.05) for p in poses)
    assert worldgen.poses_connected(world, poses)
    for a, b in itertools.pairwise([*poses, poses[0]]):
        assert math.hypot(b.x - a.x, b.y - a.y) >= worldgen.MIN_LEG - 1e-9
    # reproducible
    again = worldgen.from_map(src, 3, tmp_path / "again", f"{name}_tour", n_goals=3,
                              n_people=2)
    for a, b in zip(g.paths, again.paths, strict=True):
        assert a.read_bytes() == b.read_bytes()


def route_mask(world):
    """The cells near the shortest drivable paths of a world's tour, recomputed the
    way :func:`worldgen.from_map` computes them (on the map, without the obstacles)."""
    frame = worldgen._frame(world.grid, blocked_cells(world.grid))
    cs = worldgen.ConfigSpace(frame.blocked, frame.res, FOOTPRINT)
    poses = _tour(world)
    rows, cols = frame.cell([poses[0].x, poses[0].y])
    comp = cs.component(int(rows), int(cols), poses[0].theta)
    geo = worldgen._Geodesic(cs, frame, comp)
    tour = worldgen._Tour(poses[0], poses[1:], [], comp, geo.reach, geo)
    return worldgen._route_near(tour, frame), frame, geo.reach


def test_from_map_puts_people_and_obstacles_on_the_tour_route(tmp_path):
    """On a map bigger than the tour, people walk and obstacles stand where the robot
    drives (near its shortest paths), not anywhere it could drive."""
    g = worldgen.from_map(MAPS / "warehouse.yaml", 5, tmp_path, "w", n_goals=3, n_people=2,
                          min_leg=8.0)
    world = load_world(g.world)
    assert world.people and world.obstacles
    mask, frame, reach = route_mask(world)
    assert 0 < mask.sum() < 0.5 * reach.sum()  # the tour drives a part of the building
    near = ndimage.distance_transform_edt(~mask) * frame.res
    for person in world.people:
        path = np.asarray(person.path)
        pts = path[0] + np.linspace(0, 1, 30)[:, None] * (path[-1] - path[0])
        assert frame.sample(near, pts, np.inf).max() <= 0.5 + frame.res, person.name
    for poly in world.obstacles:
        assert frame.sample(near, poly.mean(axis=0)[None], np.inf)[0] <= 1.0 + frame.res
    poses = _tour(world)
    for a, b in itertools.pairwise([*poses, poses[0]]):  # spread by min_leg
        assert math.hypot(b.x - a.x, b.y - a.y) >= 8.0 - 1e-9
    assert "--min-leg 8" in g.world.read_text().splitlines()[1]


def test_from_map_can_write_the_map_as_png(tmp_path):
    src = MAPS / "depot.yaml"
    g = worldgen.from_map(src, 2, tmp_path, "d", n_goals=3, n_people=1, image_suffix="png")
    assert g.map_image == tmp_path / "d_map.png"
    assert read_png(g.map_image).shape == load_map(src).data.shape
    assert np.array_equal(load_map(g.map_yaml).data, load_map(src).data)  # the same cells
    assert g.map_image.stat().st_size * 3 < (MAPS / "depot.pgm").stat().st_size
    assert "--image png" in g.world.read_text().splitlines()[1]
    # from that PNG map again, as it is: the bytes are copied
    again = worldgen.from_map(g.map_yaml, 2, tmp_path / "again", "d", n_goals=3, n_people=1)
    assert again.map_image.read_bytes() == g.map_image.read_bytes()
    with pytest.raises(InputError, match="image format"):
        worldgen.from_map(src, 2, tmp_path / "x", "d", image_suffix="jpg")


def _hall_with_windows(tmp_path: Path) -> Path:
    """A 30 x 12 m hall: walls on the map round its west 22 m, windows round the rest
    (no wall on the map: the unknown the lidar saw through, as in freiburg-101)."""
    from navexec.nav_stack.maps import OCCUPIED, UNKNOWN, OccupancyGrid, save_map

    res, m = 0.05, 10
    w, h = round(30 / res), round(12 / res)
    data = np.full((h + 2 * m, w + 2 * m), UNKNOWN, np.int8)
    data[m - 4 : m + h + 4, m - 4 : m + round(22 / res)] = OCCUPIED
    data[m : m + h, m : m + w] = 0
    return save_map(OccupancyGrid(data, res, (-m * res, -m * res, 0.0)), tmp_path / "hall.yaml")


def test_from_map_keeps_the_tour_where_the_lidar_sees_the_map(tmp_path):
    """Beams that end on unknown cells (solid for the simulator, no wall in AMCL's map)
    are not explained; poses and routes there stop the robot (localisation not
    confident), so the tour stays where most beams end on mapped walls."""
    from navexec.hardware.sim.world import BLOCKING_VALUE

    src = _hall_with_windows(tmp_path)
    grid = load_map(src)
    frame = worldgen._frame(grid, blocked_cells(grid))
    occupied = worldgen._frame(grid, grid.data >= BLOCKING_VALUE).blocked
    near = ndimage.distance_transform_edt(~occupied) * frame.res
    share = worldgen._explained(frame, near, np.array([[4.0, 6.0], [28.0, 6.0]]))
    assert share[0] > 0.95 and share[1] < 0.2
    # tours are drawn again until every pose is seen well (seeds 0 and 2 had poses by
    # the windows in their first draws)
    for seed in (0, 2):
        g = worldgen.from_map(src, seed, tmp_path / str(seed), "hall", n_goals=3, n_people=1)
        poses = _tour(load_world(g.world))
        xy = np.array([[p.x, p.y] for p in poses])
        assert (worldgen._explained(frame, near, xy) >= worldgen.MIN_EXPLAINED).all()
        assert (xy[:, 0] < 22.0).all()


def test_from_map_says_when_the_lidar_sees_too_little_anywhere(tmp_path):
    from navexec.nav_stack.maps import UNKNOWN, OccupancyGrid, save_map

    data = np.full((260, 460), UNKNOWN, np.int8)
    data[10:250, 10:450] = 0  # a 22 x 12 m hall seen only through windows
    src = save_map(OccupancyGrid(data, 0.05), tmp_path / "glass.yaml")
    with pytest.raises(InputError, match="the lidar would see too little of the map"):
        worldgen.from_map(src, 0, tmp_path / "out", "glass", n_goals=3)


def test_from_map_says_when_the_robot_cannot_turn_anywhere(tmp_path):
    # the TurtleBot3 sandbox: a few metres across, pillars a metre apart
    with pytest.raises(InputError, match="turn on the spot"):
        worldgen.from_map(MAPS / "tb3_sandbox.yaml", 0, tmp_path, "tb3")


def test_from_map_of_a_broken_map(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.2\n")
    with pytest.raises(MapError):
        worldgen.from_map(bad, 0, tmp_path / "out", "bad")


# --------------------------------------------------------------------------- command


@pytest.fixture
def cli():
    """``executive.cli.main`` (the world command is one of its sub-commands)."""
    import navexec.executive.cli as cli_mod

    assert "navexec.executive.commands.world_cmd" in cli_mod.COMMAND_MODULES
    return cli_mod.main


def test_command_constants_match_the_generator():
    from navexec.executive.commands import world_cmd

    assert world_cmd.KINDS == worldgen.KINDS
    assert world_cmd.CORRIDOR_WIDTH == worldgen.CORRIDOR_WIDTH
    assert world_cmd.DOOR_WIDTH == worldgen.DOOR_WIDTH
    assert (world_cmd.MIN_LEG, world_cmd.MAX_LEG) == (worldgen.MIN_LEG, worldgen.MAX_LEG)
    assert tuple(f".{s}" for s in world_cmd.IMAGES) == worldgen.IMAGE_SUFFIXES


def test_world_generate_command(cli, tmp_path, capsys):
    out = tmp_path / "new" / "worlds"
    assert cli(["world", "generate", "--kind", "corridors", "--seed", "4", "--out",
                str(out)]) == 0
    text = capsys.readouterr().out
    for name in ("corridors_4_map.pgm", "corridors_4_map.yaml", "corridors_4.yaml",
                 "corridors_4_mission.yaml"):
        assert f"wrote {out / name}" in text
        assert (out / name).is_file()
    assert "corridors_4: corridors world (seed 4)" in text
    load_mission(out / "corridors_4_mission.yaml")


def test_world_from_map_command_png_and_min_leg(cli, tmp_path, capsys):
    src = MAPS / "depot.yaml"
    assert cli(["world", "from-map", str(src), "--seed", "2", "--out", str(tmp_path),
                "--goals", "3", "--people", "1", "--image", "png", "--min-leg", "5"]) == 0
    text = capsys.readouterr().out
    assert f"wrote {tmp_path / 'depot_2_map.png'}" in text
    assert read_png(tmp_path / "depot_2_map.png").shape == load_map(src).data.shape
    header = (tmp_path / "depot_2.yaml").read_text().splitlines()[1]
    assert "--goals 3 --people 1 --min-leg 5 --image png" in header
    for bad in (["--image", "gif"], ["--min-leg", "-1"], ["--min-leg", "25"]):
        assert cli(["world", "from-map", str(src), "--seed", "2", "--out", str(tmp_path / "b"),
                    *bad]) == 2
        assert "Traceback" not in capsys.readouterr().err


def test_world_from_map_command(cli, tmp_path, capsys):
    src = MAPS / "depot.yaml"
    assert cli(["world", "from-map", str(src), "--seed", "2", "--out", str(tmp_path),
                "--goals", "3", "--people", "1"]) == 0
    text = capsys.readouterr().out
    assert f"wrote {tmp_path / 'depot_2.yaml'}" in text
    world = load_world(tmp_path / "depot_2.yaml")
    assert len(world.codes) == 4 and len(world.people) == 1


@pytest.mark.parametrize("argv", [
    ["world", "generate", "--kind", "castle", "--seed", "0", "--out", "OUT"],
    ["world", "generate", "--kind", "office", "--seed", "-3", "--out", "OUT"],
    ["world", "generate", "--kind", "office", "--seed", "0", "--out", "FILE"],
    ["world", "generate", "--kind", "office", "--seed", "0", "--out", "bad\x00name"],
    ["world", "generate", "--kind", "office", "--seed", "0", "--out", "x" * 300],
    ["world", "from-map", "BROKEN", "--seed", "0", "--out", "OUT"],
    ["world", "from-map", "MISSING", "--seed", "0", "--out", "OUT"],
    ["world", "from-map", str(MAPS / "depot.yaml"), "--seed", "0", "--out", "OUT",
     "--goals", "0"],
    ["world", "from-map", str(MAPS / "depot.yaml"), "--seed", "0", "--out", "OUT",
     "--name", "../x"],
    ["world", "from-map", str(MAPS / "tb3_sandbox.yaml"), "--seed", "0", "--out", "OUT"],
    ["world"],
])
def test_bad_input_exits_2(cli, tmp_path, capsys, argv):
    file = tmp_path / "a_file"
    file.write_text("not a folder")
    broken = tmp_path / "broken.yaml"
    broken.write_text("image: [\n")
    subst = {"OUT": str(tmp_path / "out"), "FILE": str(file), "BROKEN": str(broken),
             "MISSING": str(tmp_path / "missing.yaml")}
    assert cli([subst.get(a, a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.strip()
    assert "Traceback" not in err


def test_shipped_files_are_not_overwritten_without_force(cli, tmp_path, capsys):
    depot = missions.path("worlds", "depot")
    before = {p.name: p.read_bytes() for p in depot.iterdir() if p.is_file()}
    argv = ["world", "from-map", str(depot / "depot.yaml"), "--seed", "0", "--out", str(depot),
            "--name", "depot_world"]
    assert cli(argv) == 2
    assert "shipped file" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in depot.iterdir() if p.is_file()} == before
    # the map itself is never an output
    argv = ["world", "from-map", str(depot / "depot.yaml"), "--seed", "0", "--out", str(depot),
            "--name", "depot", "--force"]
    assert cli(argv) == 2
    assert "input map" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in depot.iterdir() if p.is_file()} == before


# --------------------------------------------------------------------------- slow


@pytest.mark.slow
def test_generated_office_tour_runs_through_the_executive(tmp_path):
    from navexec.executive.runner import RunOptions, run

    g = worldgen.generate("office", SLOW_OFFICE_SEED, tmp_path)
    result = run(RunOptions(mission=g.mission, seed=0, progress=False))
    s = result.summary
    assert s["success"], (s["reason"], [leg["reason"] for leg in s["legs"]])
    assert s["collisions"] == 0
    assert len(s["legs"]) == len(g.goals) + 1
