"""Rerun logging of a run: recordings are read back with ``rerun.chunk.RrdReader``.

Most tests drive :class:`executive.rerun_log.RerunLogger` with a small hand-built
tree, blackboard and stack, where every expected value is known; the last one runs
the real executive for a few simulated seconds (the acceptance test).
"""

from __future__ import annotations

import logging
import math
import time
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
import rerun.blueprint as rrb
from py_trees.common import Status
from rerun.chunk import RrdReader

from navexec.behaviours.blackboard import Goal, MissionState, PoseEstimate, SafetyState
from navexec.behaviours.gather import CameraToBlackboard
from navexec.executive.blueprint import make_blueprint, save_blueprint
from navexec.executive.rerun_log import (
    CLEARANCE_CAP,
    SERIES,
    STATUS_COLOURS,
    RerunLogger,
    costmap_to_occupancy,
    nearest_lethal,
    tree_layout,
    tree_nodes,
    viewer_plan,
)
from navexec.hardware.camera.driver import Frame
from navexec.hardware.plc.link import OdometrySample
from navexec.hardware.sim.world import Person, World
from navexec.nav_stack.clock import SimClock
from navexec.nav_stack.costmap.grid import Costmap2D
from navexec.nav_stack.dwa.planner import DWAResult
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.localisation import LocalisationQuality
from navexec.nav_stack.maps import OccupancyGrid
from navexec.nav_stack.qr import CameraModel, QrReading
from navexec.nav_stack.scan import LaserScan

# --------------------------------------------------------------------------- reading back


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """entity path (without the leading /) -> rows, static first, then by tick. A row
    maps each component column to its value, plus ``tick`` and ``sim_time`` (s)."""
    out: dict[str, list[dict]] = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        rb = chunk.to_record_batch()
        names = [n for n in rb.schema.names if n not in ("rerun.controls.RowId", "log_time")]
        cols = {}
        for n in names:
            col = rb.column(n)
            cols[n] = (col.cast("int64").to_pylist() if n == "sim_time" else col.to_pylist())
        for i in range(rb.num_rows):
            row = {n: cols[n][i] for n in names}
            row["sim_time"] = None if row.get("sim_time") is None else row["sim_time"] / 1e9
            row.setdefault("tick", None)
            out[chunk.entity_path.lstrip("/")].append(row)
    for rows in out.values():
        rows.sort(key=lambda r: -1 if r["tick"] is None else r["tick"])
    return dict(out)


def values(rows: list[dict], component: str) -> list:
    """The non-null values of one component, in order."""
    return [r[component] for r in rows if r.get(component) is not None]


def rgb(packed: int) -> tuple[int, int, int]:
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def pose_of(row: dict) -> Pose2D:
    """The 2-D pose a logged Transform3D holds (it must rotate about z only)."""
    (t,) = row["Transform3D:translation"]
    (q,) = row["Transform3D:quaternion"]
    assert q[:2] == [0.0, 0.0] and q[2] ** 2 + q[3] ** 2 == pytest.approx(1.0)
    return Pose2D(t[0], t[1], 2.0 * math.atan2(q[2], q[3]))


def transforms(rows: dict[str, list[dict]], entity: str) -> list[tuple[int | None, Pose2D]]:
    """(tick, pose) of each transform logged on ``entity``, static (tick None) first."""
    return [(r["tick"], pose_of(r)) for r in rows.get(entity, [])
            if r.get("Transform3D:translation") is not None]


def series(rows: dict[str, list[dict]], entity: str) -> dict[int, float]:
    """tick -> the scalar a time series has at that tick."""
    out = {}
    for r in rows.get(entity, []):
        if r.get("Scalars:scalars") is not None:
            (out[r["tick"]],) = r["Scalars:scalars"]
    return out


# --------------------------------------------------------------------------- a small run


class Scripted(py_trees.behaviour.Behaviour):
    """Returns the statuses it is given, one per tick, then the last one forever."""

    def __init__(self, name: str, statuses: list[Status]) -> None:
        super().__init__(name)
        self.statuses = list(statuses)

    def update(self) -> Status:
        return self.statuses.pop(0) if len(self.statuses) > 1 else self.statuses[0]


class FakeDetection:
    def __init__(self, corners: np.ndarray, text: str) -> None:
        self.corners, self.text = corners, text

    def read(self, model) -> QrReading:
        return QrReading(self.text, corners=self.corners)


CORNERS = np.array([[10.0, 20.0], [50.0, 20.0], [50.0, 60.0], [10.0, 60.0]])


class FakeCameraRobot:
    """What CameraToBlackboard needs: a new frame every tick, one code in each."""

    camera_model = None

    def __init__(self, clock: SimClock) -> None:
        self.clock, self.seq = clock, 0

    def latest_frame(self) -> Frame:
        self.seq += 1
        img = np.full((48, 64, 3), 40 + self.seq, np.uint8)
        return Frame(self.clock.now(), img, self.seq)

    def detect_codes(self, frame: Frame) -> list[FakeDetection]:
        return [FakeDetection(CORNERS, f"goal {frame.seq} 0 0 map")]


def make_grid() -> OccupancyGrid:
    """A 4 m x 3 m room at 5 cm, walls around it and one block; origin (-1, -0.5)."""
    data = np.zeros((60, 80), np.int8)
    data[0, :] = data[-1, :] = 100
    data[:, 0] = data[:, -1] = 100
    data[10:20, 50:60] = 100
    data[50:, :10] = -1  # unknown top-left corner: tells up from down
    return OccupancyGrid(data, 0.05, (-1.0, -0.5, 0.0))


M2O = Pose2D(0.5, -0.25, 0.3)  # map_T_odom
ODOM = Pose2D(1.0, 0.5, 0.2)  # odom_T_base_link at the scan's time
MOUNT = Pose2D(0.1, 0.0, math.pi)  # base_link_T_lidar
FOOTPRINT = np.array([[0.3, 0.2], [0.3, -0.2], [-0.2, -0.2], [-0.2, 0.2]])
# Where the simulated body really is: 0.75 m below the top wall (y 2.45..2.5), the
# nearest solid thing (the block's top is at y 0.5, 0.8 m off; the person walks y 0).
TRUE_POSE = Pose2D(0.5, 1.5, 0.0)


def odom_at(k: int) -> Pose2D:
    """odom_T_base_link after ``k`` ticks of the small run: 1 cm a tick along odom x."""
    return Pose2D(1.0 + 0.01 * k, 0.5, 0.2)


def commands_at(k: int) -> tuple[tuple[float, float], tuple[float, float], OdometrySample]:
    """The small run's cmd_vel, cmd_out and odometry (0.25 m/s along the heading)."""
    th = odom_at(k).theta
    odom = OdometrySample(0.1 * k, odom_at(k), 0.25 * math.cos(th), 0.25 * math.sin(th),
                          -0.05, 0)
    return (0.02 * k, 0.3 - 0.01 * k), (0.01 * k, 0.1), odom


class Run:
    """A tree, a stack and a blackboard that the test changes between ticks."""

    def __init__(self, world: World) -> None:
        py_trees.blackboard.Blackboard.clear()
        self.clock = SimClock()
        self.camera = CameraToBlackboard(FakeCameraRobot(self.clock))
        self.step = Scripted("Step", [Status.RUNNING, Status.RUNNING, Status.SUCCESS])
        self.inner = Scripted("Inner", [Status.SUCCESS, Status.FAILURE])
        self.root = py_trees.composites.Sequence("Root", memory=False, children=[
            self.camera,
            py_trees.composites.Selector("Choose", memory=False, children=[
                py_trees.decorators.Inverter("Not", self.inner), self.step]),
        ])
        self.bt = py_trees.trees.BehaviourTree(self.root)
        rng = np.random.default_rng(1)
        self.particles = np.column_stack([rng.normal(1.5, 0.1, 5000),
                                          rng.normal(0.3, 0.1, 5000),
                                          rng.normal(0.0, 0.05, 5000)])
        self.localiser = SimpleNamespace(
            map_to_odom=lambda: M2O,
            odometry_at=lambda stamp: ODOM,
            last_odometry=odom_at(0),
            filter=SimpleNamespace(poses=self.particles),
        )
        self.robot = SimpleNamespace(clock=self.clock, lidar_mount=MOUNT, true_pose=TRUE_POSE,
                                     world=world, link=SimpleNamespace(odometry=None),
                                     camera_model=CameraModel())
        self.stack = SimpleNamespace(robot=self.robot, localiser=self.localiser,
                                     profile=SimpleNamespace(footprint=FOOTPRINT))
        self.statuses: dict[str, list[str]] = defaultdict(list)  # what the tree did

    def set(self, key: str, value) -> None:
        py_trees.blackboard.Blackboard.storage["/" + key] = value

    def tick(self, recorder: RerunLogger, dt: float = 0.1) -> None:
        self.clock.advance(dt)
        self.set("now", self.clock.now())
        t0 = time.perf_counter()
        self.bt.tick()
        tick_ms = 1e3 * (time.perf_counter() - t0)
        for n in tree_nodes(self.root):
            seq = self.statuses[n.path]
            if not seq or seq[-1] != n.behaviour.status.name:
                seq.append(n.behaviour.status.name)
        recorder.tick(self.stack, self.root, self.bt.count, tick_ms)


def make_scan(stamp: float) -> LaserScan:
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    ranges = 1.0 + 0.5 * np.cos(angles)
    ranges[::10] = np.nan  # no return
    return LaserScan(stamp, angles, ranges)


@pytest.fixture
def world() -> World:
    people = [Person("walker", 0.25, 0.5, np.array([[0.0, 0.0], [2.0, 0.0]]))]
    obstacle = np.array([[2.0, 1.0], [2.4, 1.0], [2.4, 1.4]])
    return World(make_grid(), obstacles=[obstacle], people=people)


@pytest.fixture
def recorded(tmp_path, world):
    """A 3 s run of the small tree; returns (rows by entity, the Run, the logger)."""
    run = Run(world)
    warnings_logger = logging.getLogger("navexec.nav_stack.test_rerun")
    rec = RerunLogger(tmp_path / "small.rrd", world=world, costmap_period=1.0,
                      camera_fps=2.0, max_particles=1000, max_candidates=5)
    mission = MissionState(phase="localising", events=[(0.0, "mission started")])
    safety = SafetyState()
    run.set("mission", mission)
    run.set("safety", safety)
    run.set("localised", True)
    glob = Costmap2D(np.zeros((30, 40), np.uint8), 0.1, (-1.0, -0.5))
    glob.data[5, 7] = 254
    local = Costmap2D(np.zeros((20, 20), np.uint8), 0.05, (0.2, -0.5), "odom")
    local.data[3, 4] = 253
    local.data[10, 12] = 254  # lethal: its centre is at odom (0.825, 0.025)
    run.set("global_costmap", glob)
    run.set("local_costmap", local)
    run.set("loc_quality", LocalisationQuality(0.12, 0.05, None, None, True))
    rec.static(run.stack, run.root)
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.3], [2.0, 1.0, 0.6]])
    s = 3
    trajs = np.zeros((s, 4, 3))
    trajs[:, :, 0] = np.arange(4) * 0.1
    trajs[:, :, 1] = np.array([-0.1, 0.0, 0.1])[:, None] * np.arange(4)
    dwa = DWAResult((0.2, 0.0), "driving", trajectory=trajs[1], trajectories=trajs,
                    lengths=np.array([4, 2, 4]), scores=np.array([3.0, 1.0, np.inf]),
                    best=1)
    for k in range(30):  # 3 s at 10 Hz
        t = run.clock.now() + 0.1
        run.set("scan", make_scan(t) if k % 2 == 0 else py_trees.blackboard.Blackboard
                .storage.get("/scan"))
        run.set("pose", PoseEstimate(Pose2D(1.5, 0.3, 0.1), np.diag([0.01, 0.04, 0.01]), t))
        cmd, out, odom = commands_at(k)
        run.set("cmd_vel", cmd)
        run.set("cmd_out", out)
        run.robot.link.odometry = odom
        run.localiser.last_odometry = odom.pose
        if k == 5:
            run.set("path", path)
            run.set("dwa", dwa)
            run.set("current_goal", Goal(Pose2D(2.0, 1.0, 0.6), "shown", "goal 2 1 0.6 map"))
            mission.events.append((t, "goal from shown code"))
            warnings_logger.warning("lidar hiccup")
        if k == 12:
            safety.events.append((t, "safe stop: lidar silent"))
        if k == 20:
            glob = glob.copy()
            glob.data[6, 7] = 254
            run.set("global_costmap", glob)
            run.set("path", None)
        run.tick(rec)
    rec.finish({"mission": "small", "success": True, "reason": None})
    return read_rrd(tmp_path / "small.rrd"), run, rec


# --------------------------------------------------------------------------- pure parts


def test_costs_map_to_occupancy_values_as_costmap_2d_publishes_them():
    costs = np.array([[0, 1, 128, 252], [253, 254, 255, 0]], np.uint8)
    occ = costmap_to_occupancy(costs).view(np.int8)
    assert occ.tolist() == [[0, 1, 1 + (97 * 127) // 251, 98], [99, 100, -1, 0]]
    full = costmap_to_occupancy(np.arange(1, 253, dtype=np.uint8)).astype(int)
    assert np.all(np.diff(full) >= 0) and full.min() == 1 and full.max() == 98


def test_tree_nodes_are_named_by_position_and_laid_out_as_a_tree():
    a, b, c = (py_trees.behaviours.Success(n) for n in "abc")
    root = py_trees.composites.Sequence("R", memory=False, children=[
        a, py_trees.decorators.Inverter("Inv", b), c])
    nodes = tree_nodes(root)
    assert [(n.path, n.parent, n.behaviour.name) for n in nodes] == [
        ("0", None, "R"), ("0/0", "0", "a"), ("0/1", "0", "Inv"), ("0/1/0", "0/1", "b"),
        ("0/2", "0", "c")]
    pos = tree_layout(nodes)
    leaves = [pos[p][0] for p in ("0/0", "0/1/0", "0/2")]
    assert leaves == sorted(leaves) and len(set(leaves)) == 3
    assert pos["0/1"][0] == pos["0/1/0"][0]  # a decorator sits over its child
    assert pos["0"][0] == pytest.approx(0.5 * (leaves[0] + leaves[2]))
    assert pos["0"][1] < pos["0/0"][1] < pos["0/1/0"][1]  # one row per depth


def test_nearest_lethal_measures_only_the_cells_that_can_be_nearest():
    rng = np.random.default_rng(3)
    body = Pose2D(1.0, 1.0, 0.7)
    for _ in range(20):
        cm = Costmap2D(np.zeros((60, 60), np.uint8), 0.05, (0.0, 0.0))
        cm.data[rng.random((60, 60)) < 0.05] = 254  # ~180 lethal cells
        cm.data[rng.random((60, 60)) < 0.05] = 253  # inscribed: not an obstacle
        lethal = cm.cell_to_world(np.argwhere(cm.data == 254)[:, ::-1])
        x, y = body.inverse().transform_points(lethal).T  # in base_link
        dx = np.maximum(np.maximum(-0.2 - x, x - 0.3), 0.0)
        dy = np.maximum(np.maximum(-0.2 - y, y - 0.2), 0.0)
        brute = float(np.hypot(dx, dy).min())  # to the box, from every lethal cell
        assert nearest_lethal(cm, FOOTPRINT, body) == pytest.approx(min(brute, CLEARANCE_CAP))
    empty = Costmap2D(np.zeros((10, 10), np.uint8), 0.05, (0.0, 0.0))
    assert nearest_lethal(empty, FOOTPRINT, body) == CLEARANCE_CAP
    far = empty.copy()
    far.data[9, 9] = 254  # centre (0.475, 0.475): 0.1 m past the cap behind the body
    behind = Pose2D(0.475 + 0.2 + CLEARANCE_CAP + 0.1, 0.475, 0.0)
    assert nearest_lethal(far, FOOTPRINT, behind) == CLEARANCE_CAP
    nearer = Pose2D(behind.x - 0.2, 0.475, 0.0)
    assert nearest_lethal(far, FOOTPRINT, nearer) == pytest.approx(CLEARANCE_CAP - 0.1)


def test_viewer_plan():
    assert viewer_plan(True, "/usr/bin/rerun", port_busy=True) == "connect"
    assert viewer_plan(True, "/usr/bin/rerun", port_busy=False) == "spawn"
    assert viewer_plan(False, "/usr/bin/rerun", port_busy=False) == "serve"
    assert viewer_plan(True, None, port_busy=False) == "serve"


def test_bad_rrd_paths_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        RerunLogger(tmp_path / "no" / "such" / "run.rrd")
    with pytest.raises(InputError, match="is a folder"):
        RerunLogger(tmp_path)


def test_blueprint_has_every_view_and_saves(tmp_path):
    def views(part):
        if isinstance(part, rrb.View):
            return [(part.class_identifier, str(part.origin))]
        return [v for child in part.contents for v in views(child)]

    bp = make_blueprint((-1.0, -0.5, 3.0, 2.5))
    assert sorted(views(bp.root_container)) == sorted([
        ("3D", "world"), ("2D", "camera"), ("Graph", "tree/graph"),
        ("StateTimeline", "tree/status"), ("TextLog", "log"),
        ("TextDocument", "blackboard"), ("TextDocument", "summary"),
        ("TextDocument", "tree/legend"), ("TimeSeries", "plots/velocity"),
        ("TimeSeries", "plots/clearance"), ("TimeSeries", "plots/localisation"),
        ("TimeSeries", "plots/time")])
    out = save_blueprint(tmp_path / "navexec.rbl")
    assert out.stat().st_size > 0
    assert RrdReader(out).blueprints()


# --------------------------------------------------------------------------- the recording


def test_map_is_static_flipped_and_placed(recorded):
    rows, _, _ = recorded
    (m,) = rows["world/map"]
    assert m["tick"] is None  # static
    fmt = m["GridMap:format"][0]
    assert (fmt["width"], fmt["height"]) == (80, 60)
    img = np.array(m["GridMap:data"][0], np.uint8).reshape(60, 80)
    grid = make_grid()
    assert np.array_equal(img, np.flipud(grid.data).view(np.uint8))  # first row = top
    assert img[0, 0] == 255 and img[-1, 0] == 100  # unknown corner is at the top left
    assert m["GridMap:translation"][0] == pytest.approx([-1.0, -0.5, 0.0])
    assert m["GridMap:cell_size"][0] == pytest.approx(0.05)


def test_scan_is_in_map_at_the_pose_of_its_time(recorded):
    rows, _, _ = recorded
    scans = rows["world/scan"]
    assert len(scans) == 15  # a new scan every second tick, each logged once
    pts = np.array(scans[-1]["Points3D:positions"])
    expected = make_scan(0.0).points_in(M2O @ ODOM @ MOUNT)
    assert pts.shape == (81, 3)  # the 9 rays without a return are left out
    assert pts[:, :2] == pytest.approx(expected, abs=1e-5)


def test_path_is_logged_on_change_and_cleared(recorded):
    rows, _, _ = recorded
    strips = values(rows["world/path"], "LineStrips3D:strips")
    assert len(strips) == 1
    assert np.array(strips[0][0])[:, :2] == pytest.approx(np.array([[0, 0], [1, 0.5], [2, 1]]))
    cleared = [r for r in rows["world/path"] if r.get("Clear:is_recursive") is not None]
    assert [r["tick"] for r in cleared] == [21]  # path set to None at the 21st tick


def test_tree_statuses_follow_the_tree(recorded):
    rows, run, _ = recorded
    nodes = tree_nodes(run.root)
    changed_somewhere = False
    for n in nodes:
        lane = rows[f"tree/status/{n.path}"]
        config = [r for r in lane if r["tick"] is None]
        assert config[0]["StateConfiguration:values"] == list(STATUS_COLOURS)
        assert f"{n.behaviour.name}: RUNNING" in config[0]["StateConfiguration:labels"]
        logged = [v[0] for v in values(lane, "StateChange:state")]
        assert logged == ["INVALID", *run.statuses[n.path]], n.path
        changed_somewhere |= len(set(logged)) > 2
    assert changed_somewhere
    graph = rows["tree/graph"]
    edges = values(graph, "GraphEdges:edges")[0]
    assert {(e["first"], e["second"]) for e in edges} == {
        (n.parent, n.path) for n in nodes if n.parent}
    last = [r for r in graph if r.get("GraphNodes:node_ids")][-1]
    assert last["GraphNodes:node_ids"] == [n.path for n in nodes]
    assert last["GraphNodes:labels"] == [n.behaviour.name for n in nodes]
    colours = [rgb(c) for c in last["GraphNodes:colors"]]
    assert colours == [STATUS_COLOURS[n.behaviour.status.name] for n in nodes]


def test_costmaps_are_throttled_changed_only_and_local_is_moved_into_map(recorded):
    rows, _, _ = recorded
    glob = rows["world/global_costmap"]
    assert len(glob) == 2  # logged once, then once more after it changed
    img = np.array(glob[0]["GridMap:data"][0], np.uint8).reshape(30, 40)
    assert img[30 - 1 - 5, 7] == 100  # lethal → 100, rows flipped
    local = rows["world/local_costmap"]
    assert 1 <= len(local) <= 4  # at most once per second of a 3 s run
    origin = M2O @ Pose2D(0.2, -0.5, 0.0)
    assert local[0]["GridMap:translation"][0][:2] == pytest.approx([origin.x, origin.y])
    rot = local[0]["GridMap:rotation_axis_angle"][0]
    assert rot["angle"] == pytest.approx(M2O.theta)


def test_robot_particles_people_and_goal(recorded):
    rows, _, _ = recorded
    (body,) = rows["world/map/odom/base_link/footprint"]  # in its own frame: static
    assert body["tick"] is None
    fp = np.array(body["LineStrips3D:strips"][0])[:, :2]
    assert fp[:-1] == pytest.approx(FOOTPRINT, abs=1e-6)
    assert fp[0] == pytest.approx(fp[-1])  # closed
    ellipse = np.array(rows["world/robot/uncertainty"][-1]["LineStrips3D:strips"][0])
    assert ellipse[:, :2].mean(axis=0) == pytest.approx([1.5, 0.3], abs=0.02)  # the estimate
    true_fp = np.array(rows["world/robot/true_footprint"][-1]["LineStrips3D:strips"][0])
    assert true_fp[0, :2] == pytest.approx(TRUE_POSE.transform_points(
        FOOTPRINT[:1])[0], abs=1e-5)
    parts = rows["world/particles"]
    assert 10 <= len(parts) <= 16  # every 0.2 s of a 3 s run
    assert 0 < len(parts[-1]["Points3D:positions"]) <= 1000
    people = rows["world/people"][-1]
    assert people["Points3D:radii"] == [pytest.approx(0.25)]
    assert people["Points3D:positions"][0][0] == pytest.approx(1.5, abs=1e-4)  # 0.5 m/s, 3 s
    goal = values(rows["world/goal"], "Arrows3D:origins")
    assert goal[0][0][:2] == pytest.approx([2.0, 1.0])


def test_the_frame_tree_is_the_entity_tree(recorded):
    rows, _, _ = recorded
    ((tick, m2o),) = transforms(rows, "world/map/odom")  # logged when it changed: once
    assert tick == 1 and tuple(m2o) == pytest.approx(tuple(M2O), abs=1e-6)
    base = transforms(rows, "world/map/odom/base_link")
    assert [t for t, _ in base] == list(range(1, 31))  # it moved every tick
    for t, pose in base:
        assert tuple(pose) == pytest.approx(tuple(odom_at(t - 1)), abs=1e-6)
    ((tick, lidar),) = transforms(rows, "world/map/odom/base_link/lidar_frame")
    assert tick is None and tuple(lidar) == pytest.approx(tuple(MOUNT), abs=1e-6)
    ((tick, cam),) = transforms(rows, "world/map/odom/base_link/camera")
    # the middle of the 640 x 480 image: 18 px in front of the axis pixel (v 258)
    assert tick is None and tuple(cam) == pytest.approx((18 * 0.0008125, 0.0, 0.0), abs=1e-6)
    (view,) = values(rows["world/map/odom/base_link/camera/view"], "LineStrips3D:strips")
    assert np.ptp(np.array(view[0])[:, :2], axis=0) == pytest.approx([0.39, 0.52], abs=1e-5)
    for frame in ("world/map/odom", "world/map/odom/base_link"):
        assert values(rows[frame], "TransformAxes3D:axis_length")


def test_each_plot_has_a_sample_per_tick(recorded):
    rows, _, rec = recorded
    ticks = list(range(1, 31))
    for entity, (name, _) in SERIES.items():
        assert values(rows[entity], "SeriesLines:names") == [[name]], entity
    expected = {"v/cmd_vel": lambda k: commands_at(k)[0][0],
                "w/cmd_vel": lambda k: commands_at(k)[0][1],
                "v/cmd_out": lambda k: commands_at(k)[1][0],
                "w/cmd_out": lambda k: commands_at(k)[1][1],
                "v/odometry": lambda k: 0.25, "w/odometry": lambda k: -0.05}
    for part, fn in expected.items():
        got = series(rows, f"plots/velocity/{part}")
        assert list(got) == ticks, part
        assert [got[t] for t in ticks] == pytest.approx([fn(t - 1) for t in ticks]), part
    true = series(rows, "plots/clearance/true")
    assert list(true) == ticks and list(true.values()) == pytest.approx([0.75] * 30)
    local = series(rows, "plots/clearance/local_costmap")
    for t in ticks:  # the lethal cell's centre seen from base_link, to the box
        px, py = odom_at(t - 1).inverse().transform_points([[0.825, 0.025]])[0]
        dx, dy = max(-0.2 - px, 0.0, px - 0.3), max(-0.2 - py, 0.0, py - 0.2)
        assert local[t] == pytest.approx(math.hypot(dx, dy), abs=1e-9)
    for part, value in (("xy", 0.05 ** 0.5), ("heading", 0.1), ("xy_all", 0.12)):
        got = series(rows, f"plots/localisation/{part}")
        assert list(got) == ticks and list(got.values()) == pytest.approx([value] * 30), part
    tick_ms = series(rows, "plots/time/tick")
    assert list(tick_ms) == ticks and all(0 < v < 1e3 for v in tick_ms.values())
    own = series(rows, "plots/time/rerun")  # each tick logs the one before's cost
    assert list(own) == ticks[1:]
    assert list(own.values()) == pytest.approx([1e3 * s for s in rec.tick_seconds[:-1]])


def test_dwa_candidates_are_moved_into_map_and_coloured_by_score(recorded):
    rows, _, _ = recorded
    (cand,) = rows["world/dwa/candidates"]
    strips = [np.array(s)[:, :2] for s in cand["LineStrips3D:strips"]]
    assert len(strips) == 3
    # past its length (2) a trajectory stays at its last pose
    assert strips[1][2:] == pytest.approx(np.repeat(strips[1][1:2], 2, axis=0))
    assert strips[1][1] == pytest.approx(M2O.transform_points([[0.1, 0.0]])[0], abs=1e-5)
    odom = np.column_stack([np.arange(4) * 0.1, -0.1 * np.arange(4)])
    assert strips[0] == pytest.approx(M2O.transform_points(odom), abs=1e-5)
    colours = [rgb(c) for c in cand["LineStrips3D:colors"]]
    assert colours[2] == (180, 60, 60)  # rejected (inf)
    assert colours[1][0] < colours[0][0]  # the better (lower) score is greener
    chosen = np.array(rows["world/dwa/chosen"][0]["LineStrips3D:strips"][0])[:, :2]
    assert chosen[-1] == pytest.approx(M2O.transform_points([[0.3, 0.0]])[0], abs=1e-5)


def test_camera_frames_are_throttled_and_carry_their_corners(recorded):
    rows, _, _ = recorded
    images = rows["camera/image"]
    assert 5 <= len(images) <= 7  # 2 per second of sim time out of 10 frames per second
    assert images[0]["EncodedImage:media_type"] == ["image/jpeg"]
    corners = rows["camera/corners"]
    assert [r["tick"] for r in corners] == [r["tick"] for r in images]
    quad = np.array(corners[0]["LineStrips2D:strips"][0])
    assert quad == pytest.approx(np.vstack([CORNERS, CORNERS[:1]]))
    # the label is the text read in that very frame: the codes are decoded off the
    # control thread, so the frame shown is the one taken the tick before (seq = tick
    # number here)
    assert corners[0]["LineStrips2D:labels"] == [f"goal {images[0]['tick'] - 1} 0 0 map"]


def test_log_has_each_event_once_and_navexec_warnings(recorded):
    rows, _, _ = recorded
    texts = [t[0] for t in values(rows["log"], "TextLog:text")]
    assert sum("mission started" in t for t in texts) == 1
    assert sum("goal from shown code" in t for t in texts) == 1
    assert sum("safe stop: lidar silent" in t for t in texts) == 1
    (hiccup,) = [r for r in rows["log"] if "lidar hiccup" in r["TextLog:text"][0]]
    assert hiccup["TextLog:text"] == ["navexec.nav_stack.test_rerun: lidar hiccup"]
    # logged between ticks 5 and 6: it carries the time of the latest tick
    assert hiccup["TextLog:level"] == ["WARN"] and hiccup["tick"] == 5
    assert texts[-1] == "mission small: SUCCESS"


def test_blackboard_summary_and_blueprint(recorded, tmp_path):
    rows, _, rec = recorded
    docs = values(rows["blackboard"], "TextDocument:text")
    assert 3 <= len(docs) <= 4
    assert "**phase** localising" in docs[-1][0] and "goal 2 1 0.6 map" in docs[-1][0]
    (summary,) = values(rows["summary"], "TextDocument:text")
    assert "mission small: SUCCESS" in summary[0]
    assert RrdReader(tmp_path / "small.rrd").blueprints()
    assert rec.errors == {}
    assert len(rec.tick_seconds) == 30


def test_finish_detaches_from_the_loggers(recorded):
    _, _, rec = recorded
    for name in ("navexec", "navexec.executive", "navexec.nav_stack"):
        assert rec._handler not in logging.getLogger(name).handlers


def test_a_failing_part_is_reported_once_and_the_rest_goes_on(tmp_path, world):
    run = Run(world)

    class Broken:
        @property
        def poses(self):
            raise RuntimeError("particles unavailable")

    run.localiser.filter = Broken()
    rec = RerunLogger(tmp_path / "broken.rrd", world=world)
    rec.static(run.stack, run.root)
    run.set("pose", PoseEstimate(Pose2D(1.0, 0.0, 0.0), np.eye(3) * 0.01, 0.0))
    for _ in range(5):
        run.tick(rec)
    rec.finish({"mission": "broken", "success": False, "reason": "test"})
    rows = read_rrd(tmp_path / "broken.rrd")
    assert "world/particles" not in rows
    assert len(rows["world/robot/uncertainty"]) == 5
    texts = [t[0] for t in values(rows["log"], "TextLog:text")]
    assert sum("particles unavailable" in t for t in texts) == 1
    assert "particles" in rec.errors


def test_two_runs_in_one_process_do_not_mix(tmp_path, world):
    a_world = world
    b_world = world.with_changes(grid=OccupancyGrid(np.zeros((10, 12), np.int8), 0.1))
    run_a, rec_a = Run(a_world), RerunLogger(tmp_path / "a.rrd", world=a_world)
    rec_b = RerunLogger(tmp_path / "b.rrd", world=b_world)
    rec_a.static(run_a.stack, run_a.root)
    rec_b.static(run_a.stack, run_a.root)
    run_a.set("path", np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]))
    rec_a.tick(run_a.stack, run_a.root, 1)
    rec_a.finish({"mission": "a", "success": True})
    rec_b.finish({"mission": "b", "success": True})
    a, b = read_rrd(tmp_path / "a.rrd"), read_rrd(tmp_path / "b.rrd")
    assert a["world/map"][0]["GridMap:format"][0]["width"] == 80
    assert b["world/map"][0]["GridMap:format"][0]["width"] == 12
    assert "world/path" in a and "world/path" not in b
    ids = {r.recording_id for r in RrdReader(tmp_path / "a.rrd").recordings()}
    assert ids.isdisjoint(r.recording_id for r in RrdReader(tmp_path / "b.rrd").recordings())


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """10 s of the default mission in simulation (it reads its goal, then drives),
    recorded: (rows by entity, RunResult)."""
    from navexec.executive.runner import RunOptions, run

    rrd = tmp_path_factory.mktemp("real") / "run.rrd"
    result = run(RunOptions(max_sim_time=10.0, rrd=rrd, progress=False))
    return read_rrd(rrd), result


@pytest.mark.slow
def test_a_short_real_run_records_map_scan_path_and_tree(real_run):
    rows, result = real_run
    (m,) = rows["world/map"]
    fmt = m["GridMap:format"][0]
    assert fmt["width"] * fmt["height"] == len(m["GridMap:data"][0]) > 0
    scans = values(rows["world/scan"], "Points3D:positions")
    assert len(scans) >= 10 and all(len(s) > 50 for s in scans)
    paths = values(rows["world/path"], "LineStrips3D:strips")
    assert paths and len(paths[0][0]) >= 2
    lanes = {k: v for k, v in rows.items() if k.startswith("tree/status/")}
    assert len(lanes) == len(tree_nodes(result.tree))
    root_states = [v[0] for v in values(lanes["tree/status/0"], "StateChange:state")]
    assert root_states[0] == "INVALID" and "RUNNING" in root_states
    seen = {v[0] for lane in lanes.values() for v in values(lane, "StateChange:state")}
    assert {"RUNNING", "SUCCESS"} <= seen <= set(STATUS_COLOURS)
    assert values(rows["tree/graph"], "GraphNodes:colors")
    assert rows["world/map/odom/base_link/footprint"] and rows["world/robot/true_footprint"]
    (summary,) = values(rows["summary"], "TextDocument:text")
    assert result.summary["mission"] in summary[0]


@pytest.mark.slow
def test_a_short_real_run_records_the_frame_tree(real_run):
    rows, result = real_run
    m2o = transforms(rows, "world/map/odom")
    base = transforms(rows, "world/map/odom/base_link")
    assert m2o and len(base) >= 10  # logged when it changed: while the robot moves
    # the newest of each is what the localiser had at the end, and map -> base_link is
    # its estimate, within a few centimetres of where the simulated robot really is
    assert tuple(m2o[-1][1]) == pytest.approx(tuple(result.blackboard["map_to_odom"]),
                                              abs=1e-5)
    est = m2o[-1][1].compose(base[-1][1])
    assert tuple(est) == pytest.approx(tuple(result.blackboard["pose"].pose), abs=1e-4)
    assert est.distance_to(result.robot.true_pose) < 0.1
    moved = max(p.distance_to(base[0][1]) for _, p in base)
    assert moved > 0.5  # base_link moves in odom (about 1.7 m in these 10 s)
    ((_, lidar),) = transforms(rows, "world/map/odom/base_link/lidar_frame")
    assert tuple(lidar) == pytest.approx(tuple(result.robot.lidar_mount), abs=1e-6)
    assert transforms(rows, "world/map/odom/base_link/camera")


@pytest.mark.slow
def test_a_short_real_run_plots_velocity_clearance_and_spread(real_run):
    from navexec.executive.runner import RunOptions, load_setup

    rows, result = real_run
    dwa = load_setup(RunOptions())[1].nav.dwa
    n = len(result.tick_ms)
    assert n >= 40  # 10 s of ticks
    for part, limit in (("v", max(dwa.max_vel_x, -dwa.min_vel_x)), ("w", dwa.max_vel_theta)):
        wanted = series(rows, f"plots/velocity/{part}/cmd_vel")
        sent = series(rows, f"plots/velocity/{part}/cmd_out")
        measured = series(rows, f"plots/velocity/{part}/odometry")
        for got in (wanted, sent, measured):
            assert len(got) >= 0.9 * n, part
            assert all(abs(v) <= 1.1 * limit + 0.02 for v in got.values()), part
        assert max(abs(v) for v in measured.values()) > 0.2 * limit  # it drove
        # the collision monitor only ever lowers a command
        assert all(abs(sent[t]) <= abs(wanted[t]) + 1e-9 for t in sent if t in wanted)
    true = series(rows, "plots/clearance/true")
    assert len(true) >= 0.9 * n and all(0 < v <= CLEARANCE_CAP for v in true.values())
    local = series(rows, "plots/clearance/local_costmap")
    assert len(local) >= 0.9 * n and all(0 <= v <= CLEARANCE_CAP for v in local.values())
    # what the local costmap holds agrees with the truth to a few centimetres (its
    # 5 cm cells, the odometry's drift): median 0.013 m, at most 0.11 m in this run
    gaps = [abs(local[t] - true[t]) for t in true if t in local and max(local[t], true[t]) <
            CLEARANCE_CAP]
    assert len(gaps) >= 0.5 * n and np.median(gaps) < 0.05
    for part in ("xy", "heading", "xy_all"):
        spread = series(rows, f"plots/localisation/{part}")
        assert len(spread) >= 0.9 * n, part
        assert all(math.isfinite(v) and v >= 0 for v in spread.values()), part
    xy = series(rows, "plots/localisation/xy")
    assert 0 < xy[max(xy)] < 0.5  # localised at the end
    own = series(rows, "plots/time/rerun")
    assert len(own) >= 0.9 * n and all(0 < v < 1e3 for v in own.values())


@pytest.mark.slow
def test_a_short_real_run_plots_the_tree_tick_time(real_run):
    rows, result = real_run
    tick_ms = series(rows, "plots/time/tick")
    assert list(tick_ms.values()) == pytest.approx(result.tick_ms)
