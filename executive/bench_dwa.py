"""Bench entries of the DWA local planner and its footprint checker.

``dwa.heavy`` is the target (p99 <= 5 ms on the 2-core reference machine): one full
control cycle with the reference robot's heavy parameter set (vx_samples 20,
vth_samples 40, sim_time 4.0 s, sim_granularity 0.075 m, a 4 m × 4 m local costmap at
0.025 m, the real padded footprint), driving through a cluttered room.
``dwa.heavy_corridor`` is the hard case: the same in a 0.95 m corridor the robot only
just fits, where most footprint poses are too close for the circle cover to decide and
go to the exact scanline. ``dwa.escape`` is the same corridor with the robot's side
pressed onto a wall, so ``escape_margin`` and its guard (:mod:`nav_stack.dwa.escape`)
run. ``footprint.16k`` times the checker alone on 16 000 poses. ``approach.passage``
is what one tick of the passage drive asks of ``nav_stack`` in that corridor (instead
of a DWA cycle): the centre line from the walls, the line-following law's 1.5 s
closed-loop rollout and the footprint check of it and of the straight-on fallback.
``manoeuvre.corridor`` is the whole search of the ``manoeuvre`` recovery
(:mod:`nav_stack.manoeuvre`) out of a pinch beside a corridor wall, which the robot
waits for standing still; ``manoeuvre.dead_end`` is its worst case, the whole
``max_nodes`` budget spent with no way out (the recovery spreads it over ticks).
"""

from __future__ import annotations

import numpy as np

from navexec.executive.bench import entry


def _planner(**overrides):
    from navexec import missions
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.dwa.planner import DWAPlanner

    return DWAPlanner.from_profile(
        load_profile(missions.path("robots", "reference.yaml")), **overrides
    )


def _cycle(planner, pose, velocity, plan, costmap, goal):
    def run():
        planner.reset()  # the same state every call: no oscillation locks carried over
        return planner.compute(pose, velocity, plan, costmap, goal)

    res = run()
    if res.state != "driving":
        raise RuntimeError(f"bench scene is broken: {res.state} ({res.reason})")
    return run


@entry(
    "dwa.heavy",
    repeats=200,
    quick_repeats=30,
    description="one DWA cycle, heavy set (861 samples, 4 s), cluttered room, 4 m local map",
)
def _dwa_heavy():
    from navexec.nav_stack.dwa.scenes import cluttered_world
    from navexec.nav_stack.geometry import Pose2D

    planner = _planner()
    world = cluttered_world(seed=3, boxes=25, keep_clear=(0.0, 0.0, 1.0))
    costmap = world.local_costmap((0.0, 0.0), inscribed_radius=planner.checker.inscribed_radius)
    n = 200
    plan = np.column_stack([np.linspace(0, 4, n), np.linspace(0, 3, n), np.zeros(n)])
    return _cycle(planner, (0.0, 0.0, 0.6), (0.2, 0.1), plan, costmap, Pose2D(4.0, 3.0, 0.0))


@entry(
    "dwa.heavy_corridor",
    repeats=200,
    quick_repeats=30,
    description="one DWA cycle, heavy set, inside a 0.95 m corridor (12 cm clearance a side)",
)
def _dwa_corridor():
    from navexec.nav_stack.dwa.scenes import corridor_world
    from navexec.nav_stack.geometry import Pose2D

    planner = _planner(plan_relative_obstacle_cost=True)
    world = corridor_world(width=0.95, length=3.0, margin=4.0)
    pose = (1.0, 0.02, 0.02)
    costmap = world.local_costmap(pose[:2], inscribed_radius=planner.checker.inscribed_radius)
    n = 201
    plan = np.column_stack([np.linspace(-1, 4, n), np.zeros(n), np.zeros(n)])
    return _cycle(planner, pose, (0.3, 0.0), plan, costmap, Pose2D(4.0, 0.0, 0.0))


@entry(
    "approach.passage",
    repeats=200,
    quick_repeats=30,
    description="one tick of the passage drive in the 0.95 m corridor: centre line from "
    "the walls, 1.5 s closed-loop rollout, footprint checks",
)
def _approach_passage():
    from navexec.nav_stack.approach import Approach, axis_rollout, centre_line, follow_axis
    from navexec.nav_stack.dwa.scenes import corridor_world
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.kinematics import arc_pose

    checker = _planner().checker
    world = corridor_world(width=0.95, length=3.0, margin=4.0)
    pose = Pose2D(1.0, 0.02, 0.02)
    costmap = world.local_costmap((pose.x, pose.y), inscribed_radius=checker.inscribed_radius)
    by_map = Approach(Pose2D(0.0, 0.0, 0.0), (0.0, 0.0), -1)
    if centre_line(costmap, pose, 0.0) is None:
        raise RuntimeError("approach.passage: the bench corridor's walls are not seen")

    def tick() -> bool:
        line = centre_line(costmap, pose, 0.0) or by_map
        v, _ = follow_axis(pose, line, 0.25)
        checker.prepare(costmap)
        ahead = axis_rollout(pose, line, v, 1.5)
        straight = arc_pose(v, 0.0, np.arange(0.1, 1.51, 0.1), (pose.x, pose.y, pose.theta))
        return bool(checker.collides(ahead).any()) and bool(checker.collides(straight).any())

    return tick


@entry(
    "dwa.escape",
    repeats=200,
    quick_repeats=30,
    description="one DWA cycle, heavy set, in the 0.95 m corridor with the body 1 cm into a "
    "wall (escape_margin and its guard)",
)
def _dwa_escape():
    from navexec.nav_stack.dwa.scenes import corridor_world
    from navexec.nav_stack.geometry import Pose2D

    planner = _planner(plan_relative_obstacle_cost=True)
    world = corridor_world(width=0.95, length=3.0, margin=4.0)
    pose = (1.0, -0.108, 0.0)  # the padded wheel housing 1 cm into the wall at y -0.475
    costmap = world.local_costmap(pose[:2], inscribed_radius=planner.checker.inscribed_radius)
    planner.checker.prepare(costmap)
    if not planner.checker.collides(np.array([pose]))[0]:
        raise RuntimeError("bench scene is broken: the robot does not touch the wall")
    n = 201
    plan = np.column_stack([np.linspace(-1, 4, n), np.zeros(n), np.zeros(n)])
    return _cycle(planner, pose, (0.0, 0.0), plan, costmap, Pose2D(4.0, 0.0, 0.0))


@entry(
    "footprint.16k",
    repeats=200,
    quick_repeats=30,
    description="footprint cost/collision of 16 000 poses in a cluttered 4 m local map",
)
def _footprint_16k():
    from navexec.nav_stack.dwa.scenes import cluttered_world

    planner = _planner()
    checker = planner.checker
    world = cluttered_world(seed=3, boxes=25, keep_clear=(0.0, 0.0, 1.0))
    costmap = world.local_costmap((0.0, 0.0), inscribed_radius=checker.inscribed_radius)
    checker.prepare(costmap)
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [rng.uniform(-1.2, 1.2, 16000), rng.uniform(-1.2, 1.2, 16000), rng.uniform(-3, 3, 16000)]
    )
    return lambda: checker.costs(poses)


def _pinch(wall_across: float | None = None):
    """The manoeuvre benches' scene: the reference robot 5 cm from the wall of a 1.1 m
    corridor, turned toward it, the path on the centre line; with ``wall_across``, a
    wall across the corridor there. Returns the start, the path and the checker."""
    from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
    from navexec.nav_stack.dwa.scenes import corridor_world

    checker = _planner().checker
    world = corridor_world(width=1.1, length=4.0, margin=3.0)
    start = (1.0, 0.12, 0.15)
    costmap = world.local_costmap(start[:2], inscribed_radius=checker.inscribed_radius)
    if wall_across is not None:
        cols = costmap.world_to_cell(np.array([[wall_across, 0.0], [wall_across + 0.1, 0.0]]))
        data = costmap.data.copy()
        data[:, cols[0, 0]:cols[1, 0] + 1] = LETHAL_OBSTACLE
        costmap = Costmap2D(data, costmap.resolution, costmap.origin, costmap.frame_id)
    checker.prepare(costmap)
    if checker.collides(np.array([start]))[0]:
        raise RuntimeError("bench scene is broken: the robot touches the wall")
    n = 121
    path = np.column_stack([np.linspace(0.0, 3.0, n), np.zeros(n), np.zeros(n)])
    return start, path, checker


@entry(
    "manoeuvre.corridor",
    repeats=30,
    quick_repeats=5,
    description="the manoeuvre recovery's search out of a pinch: 1.1 m corridor, the body "
    "5 cm from a wall and turned toward it, back onto the path 0.8 m on",
)
def _manoeuvre_corridor():
    from navexec.nav_stack.manoeuvre import ManoeuvrePlanner

    start, path, checker = _pinch()

    def search() -> None:
        if ManoeuvrePlanner(start, path, checker.costs).solve() is None:
            raise RuntimeError("manoeuvre.corridor: no manoeuvre found")

    return search


@entry(
    "manoeuvre.dead_end",
    repeats=10,
    quick_repeats=3,
    description="the manoeuvre search's worst case: the same pinch with the corridor "
    "walled off 0.55 m ahead, so it expands its whole max_nodes budget and gives up",
)
def _manoeuvre_dead_end():
    from navexec.nav_stack.manoeuvre import ManoeuvrePlanner

    start, path, checker = _pinch(wall_across=1.55)

    def search() -> None:
        search = ManoeuvrePlanner(start, path, checker.costs)
        if search.solve() is not None or "within" not in (search.reason or ""):
            raise RuntimeError(f"manoeuvre.dead_end: the search should exhaust its budget, "
                               f"got {search.reason!r}")

    return search
