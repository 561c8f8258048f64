"""Bench entries of the simulated world and the lidar twin (see :mod:`executive.bench`)."""

from __future__ import annotations

import math

from navexec.executive.bench import entry

_POSES = 64  # the timed calls cycle through this many seeded free poses


def _free_poses(world, n: int, seed: int):
    """``n`` seeded poses in free cells of ``world`` (array (n, 3))."""
    import numpy as np

    rng = np.random.default_rng(seed)
    grid = world.grid
    free = np.argwhere(~world.blocked(0.0))  # (row, col)
    pick = free[rng.integers(len(free), size=n)]
    xy = grid.cell_to_world(pick[:, ::-1])
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])


@entry(
    "sim.raycast",
    repeats=500,
    quick_repeats=100,
    description="one 450-ray scan, 12 m, on the depot map (604 x 307 cells) + 1 person",
)
def _sim_raycast():
    import numpy as np

    from navexec import missions
    from navexec.hardware.sim.raycast import raycast
    from navexec.hardware.sim.world import load_world

    world = load_world(missions.path("worlds", "depot", "depot_world.yaml"))
    poses = _free_poses(world, _POSES, seed=1)
    angles = np.linspace(-math.pi, math.pi, 450, endpoint=False)
    raycast(world, poses[0, :2], angles, 12.0)  # builds and caches the clearance field
    state = {"i": 0}

    def run() -> None:
        i = state["i"] = (state["i"] + 1) % _POSES
        x, y, th = poses[i]
        raycast(world, (x, y), th + angles, 12.0, t=0.1 * i)

    return run


@entry(
    "sim.lidar_turn",
    repeats=200,
    quick_repeats=40,
    description="lidar twin: one turn of LD06 packets (450 points) in the lab, noise on",
)
def _sim_lidar_turn():
    from navexec import missions
    from navexec.hardware.sim.lidar_twin import LidarTwin
    from navexec.hardware.sim.world import load_world

    world = load_world(missions.path("worlds", "lab", "lab.yaml"))
    twin = LidarTwin(world)
    pose = world.robot_start
    twin.packets_between(0.0, 0.1, pose)
    state = {"t": 0.0}

    def run() -> None:
        t = state["t"]
        twin.packets_between(t, t + 0.1, pose)
        state["t"] = t + 0.1

    return run


@entry(
    "sim.clearance",
    repeats=500,
    quick_repeats=100,
    description="footprint clearance (1 m horizon) against the lab's cells and people",
)
def _sim_clearance():
    from navexec import missions
    from navexec.hardware.sim.world import load_world
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.geometry import Pose2D

    world = load_world(missions.path("worlds", "lab", "lab.yaml"))
    footprint = load_profile(missions.path("robots", "reference.yaml")).footprint
    poses = _free_poses(world, _POSES, seed=2)
    state = {"i": 0}

    def run() -> None:
        i = state["i"] = (state["i"] + 1) % _POSES
        world.clearance(footprint, Pose2D(*poses[i]), t=0.1 * i, max_distance=1.0)

    return run


def _reference_session(seed: int = 0):
    """The reference mission in the lab world, ready to tick."""
    from navexec.executive.runner import RunOptions, prepare

    ses = prepare(RunOptions(seed=seed, progress=False))
    ses.robot.start()
    return ses


@entry(
    "tick.full",
    repeats=200,
    quick_repeats=40,
    warmup=0,
    description="one control tick of the whole tree (gather, AMCL, costmaps, DWA, guards, "
    "monitor) in the reference mission, from 12 s in; the planner and the QR decode on "
    "their threads, the simulator's step, its wait for the server jobs due and the camera "
    "render untimed",
)
def _tick_full():
    import time

    ses = _reference_session()
    t0 = ses.robot.clock.now()
    while ses.robot.clock.now() - t0 < 12.0:  # localised, the goal fetched, driving leg 1
        ses.robot.advance(ses.period)
        ses.bt.tick()

    from navexec.nav_stack.worker import settle_due

    def run() -> dict:
        ses.robot.advance(ses.period)
        settle_due(ses.robot.clock.now())  # lockstep: due server jobs finish (simulator)
        ses.robot.latest_frame()  # the camera twin takes this period's frame (simulator)
        t, c = time.perf_counter(), time.thread_time()
        ses.bt.tick()
        return {"elapsed_s": time.perf_counter() - t, "cpu_s": time.thread_time() - c}

    return run, ses.robot.stop


@entry(
    "sim.rtf",
    repeats=1,
    quick_repeats=1,
    warmup=0,
    description="simulated seconds per wall second: the reference mission run headless "
    "(quick: its first 30 s); median_ms is the wall time of the run",
)
def _sim_rtf(quick: bool = False):
    from navexec.executive.runner import RunOptions, run

    def go() -> dict:
        r = run(RunOptions(seed=0, progress=False, max_sim_time=30.0 if quick else None))
        s = r.summary
        return {"value": s["sim_time_s"] / s["wall_time_s"], "sim_time_s": s["sim_time_s"],
                "mission_success": s["success"]}

    return go
