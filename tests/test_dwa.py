"""The DWA local planner: ROS's sampling, rollout, critics, oscillation and goal handling.

Reference behaviour comes from dwa_local_planner / base_local_planner (Noetic): the
VelocityIterator, SimpleTrajectoryGenerator, MapGrid, OscillationCostFunction and
LatchedStopRotateController rules are re-implemented here the plain way (loops) and
compared with the vectorised planner. Collisions are checked with the exact
rasterisation of ``test_footprint_check``.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_footprint_check import ROBOT, reference

from navexec import missions
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, NO_INFORMATION, Costmap2D
from navexec.nav_stack.dwa.escape import EscapeGuard
from navexec.nav_stack.dwa.mapgrid import BLOCKED, OK, UNREACHABLE, MapGrid, densify, wavefront
from navexec.nav_stack.dwa.planner import (
    COLLISION,
    OSCILLATION,
    SCORED,
    DWAParams,
    DWAPlanner,
)
from navexec.nav_stack.dwa.scenes import World, corridor_world
from navexec.nav_stack.dwa.trajectories import (
    dynamic_window,
    generated_mask,
    rollout,
    sample_grid,
    step_counts,
    velocity_values,
)
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.footprint_check import InflationCostModel, footprint_radii
from navexec.nav_stack.geometry import Pose2D

DATA = Path(__file__).resolve().parent / "data"
REF = yaml.safe_load((DATA / "reference_params.yaml").read_text())
RES = 0.025
PADDED = ROBOT + np.sign(ROBOT) * 0.01  # costmap_2d's default footprint_padding
INSCRIBED = footprint_radii(PADDED)[0]
MODEL = InflationCostModel(INSCRIBED, 1.0, 6.0)


def params(**over) -> DWAParams:
    return DWAParams.from_section(REF["DWAPlannerROS"], **over)


def planner(**over) -> DWAPlanner:
    return DWAPlanner(params(**over), PADDED, cost_model=MODEL)


def open_costmap(centre=(0.0, 0.0), size=4.0) -> Costmap2D:
    world = World(np.zeros((400, 400), dtype=bool), RES, (-5.0, -5.0))
    return world.local_costmap(centre, size, inscribed_radius=INSCRIBED)


def line_plan(a, b, n=121) -> np.ndarray:
    return np.column_stack([np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n), np.zeros(n)])


# --------------------------------------------------------------------------- sampling


def ros_velocity_iterator(lo, hi, n):
    """VelocityIterator, line by line."""
    if lo == hi:
        return [lo]
    n = max(2, n)
    step = (hi - lo) / max(1, n - 1)
    out, nxt = [], lo
    for _ in range(n - 1):
        cur = nxt
        nxt += step
        out.append(cur)
        if cur < 0 and nxt > 0:
            out.append(0.0)
    out.append(hi)
    return out


@pytest.mark.parametrize(
    ("lo", "hi", "n"),
    [(-0.06, 0.06, 20), (0.14, 0.26, 20), (-0.14, 0.14, 40), (0.1, 0.1, 5), (-0.3, -0.1, 5),
     (-1.0, 1.0, 1), (-0.05, 0.05, 3), (-0.2, 0.7, 7)],
)  # fmt: skip
def test_velocity_values_follow_ros_velocity_iterator(lo, hi, n):
    got = velocity_values(lo, hi, n)
    np.testing.assert_array_equal(got, ros_velocity_iterator(lo, hi, n))


def test_zero_is_added_only_when_the_window_straddles_it():
    assert len(velocity_values(-0.06, 0.06, 20)) == 21  # 19 steps: 0 falls between two
    assert 0.0 in velocity_values(-0.06, 0.06, 20)
    assert len(velocity_values(-0.05, 0.05, 3)) == 3  # 0 is itself a sample
    assert len(velocity_values(0.14, 0.26, 20)) == 20
    v = velocity_values(0.14, 0.26, 20)
    assert v[0] == 0.14 and v[-1] == 0.26


def test_dynamic_window_spans_one_control_period_within_the_limits():
    p = params()  # acc 0.3 / 0.7, 5 Hz: ±0.06 m/s, ±0.14 rad/s
    w = dynamic_window(p, np.array([0.2, 0.0, 0.45]))
    np.testing.assert_allclose(w.lo, [0.14, 0.0, 0.31])
    np.testing.assert_allclose(w.hi, [0.26, 0.0, 0.5])  # ω capped at max_vel_theta
    w = dynamic_window(p, np.array([-0.28, 0.0, -0.5]))
    np.testing.assert_allclose(w.lo, [-0.3, 0.0, -0.5])
    np.testing.assert_allclose(w.hi, [-0.22, 0.0, -0.36])
    # A measured velocity beyond the limits: the window collapses onto the limit.
    w = dynamic_window(p, np.array([0.5, 0.0, 0.9]))
    np.testing.assert_allclose(w.lo, [0.3, 0.0, 0.5])
    np.testing.assert_allclose(w.hi, [0.3, 0.0, 0.5])
    # Without use_dwa the window spans sim_time and vx is cut to dist / sim_time.
    p2 = params(use_dwa=False)
    w = dynamic_window(p2, np.array([0.0, 0.0, 0.0]), goal_distance=0.4)
    np.testing.assert_allclose(w.lo, [-0.3, 0.0, -0.5])
    np.testing.assert_allclose(w.hi, [0.1, 0.0, 0.5])


def test_sample_grid_is_every_combination_in_ros_order():
    p = params()
    win = dynamic_window(p, np.array([0.0, 0.0, 0.0]))
    s = sample_grid(p, win)
    assert s.shape == (21 * 41, 3)  # both windows straddle 0: one extra sample each
    np.testing.assert_array_equal(s[:41, 0], win.lo[0])  # vx outermost, vθ innermost
    np.testing.assert_array_equal(s[:41, 2], velocity_values(win.lo[2], win.hi[2], 40))
    assert win.lo[0] == pytest.approx(-0.06) and win.hi[2] == pytest.approx(0.14)


def test_generation_rules_follow_simple_trajectory_generator():
    p = params()  # min_vel_trans 0.01, min_vel_theta 0.01, max_vel_trans 0.3
    s = np.array(
        [[0.005, 0, 0.005], [0.005, 0, 0.02], [0.0, 0, 0.0], [0.3, 0, 0.0], [0.3001, 0, 0.0],
         [0.301, 0, 0.0], [0.2, 0.25, 0.0], [0.00995, 0, 0.0]]
    )  # fmt: skip
    np.testing.assert_array_equal(
        generated_mask(p, s), [False, True, False, True, True, False, False, True]
    )
    n = step_counts(p, np.array([[0.3, 0.0, 0.1], [0.05, 0.0, 0.5], [0.0, 0.0, 0.0]]))
    assert n.tolist() == [
        math.ceil(max(0.3 * 4.0 / 0.075, 0.1 * 4.0 / 0.1)),
        math.ceil(max(0.05 * 4.0 / 0.075, 0.5 * 4.0 / 0.1)),
        0,
    ]


# --------------------------------------------------------------------------- rollout


def ros_rollout(pose, sample, p, vel=(0.0, 0.0, 0.0)):
    """SimpleTrajectoryGenerator::generateTrajectory, line by line (double precision)."""
    vmag = math.hypot(sample[0], sample[1])
    n = math.ceil(max(vmag * p.sim_time / p.sim_granularity,
                      abs(sample[2]) * p.sim_time / p.angular_sim_granularity))  # fmt: skip
    dt = p.sim_time / n
    acc = (p.acc_lim_x, p.acc_lim_y, p.acc_lim_th)

    def ramp(target, v):
        return [
            min(t, vi + a * dt) if vi < t else max(t, vi - a * dt)
            for t, vi, a in zip(target, v, acc, strict=True)
        ]

    pos = list(pose)
    loop = list(sample) if p.use_dwa else ramp(sample, vel)
    pts = []
    for _ in range(n):
        pts.append(list(pos))
        if not p.use_dwa:
            loop = ramp(sample, loop)
        pos = [
            pos[0] + (loop[0] * math.cos(pos[2]) + loop[1] * math.cos(math.pi / 2 + pos[2])) * dt,
            pos[1] + (loop[0] * math.sin(pos[2]) + loop[1] * math.sin(math.pi / 2 + pos[2])) * dt,
            pos[2] + loop[2] * dt,
        ]
    return np.array(pts)


SAMPLES = np.array([[0.3, 0.0, 0.5], [0.2, 0.0, -0.3], [0.0, 0.0, 0.5], [0.25, 0.0, 0.0],
                    [-0.1, 0.0, 0.2], [0.2, 0.1, 0.3]])  # fmt: skip


@pytest.mark.parametrize("use_dwa", [True, False])
def test_euler_rollout_matches_ros_step_by_step(use_dwa):
    p = params(use_dwa=use_dwa, max_vel_y=0.2, min_vel_y=-0.2)
    pose = np.array([1.0, -2.0, 0.7])
    vel = np.array([0.1, 0.0, -0.1])
    ro = rollout(p, pose, vel, SAMPLES)
    poses = ro.poses
    for i, s in enumerate(SAMPLES):
        ref = ros_rollout(pose, s, p, vel)
        n = len(ref)
        assert ro.lengths[i] == n
        np.testing.assert_allclose(poses[i, :n], ref, atol=1e-12)
        np.testing.assert_array_equal(
            poses[i, n:], np.broadcast_to(poses[i, n - 1], poses[i, n:].shape)
        )


def test_arc_rollout_is_the_exact_constant_velocity_arc():
    p = params(integration="arc")
    pose = np.array([0.5, 0.2, -0.4])
    ro = rollout(p, pose, np.zeros(3), SAMPLES[:5])
    poses = ro.poses
    for i, (v, _, w) in enumerate(SAMPLES[:5]):
        t = np.arange(ro.lengths[i]) * ro.dt[i]
        th = pose[2] + w * t
        if w == 0.0:
            x, y = pose[0] + v * t * math.cos(pose[2]), pose[1] + v * t * math.sin(pose[2])
        else:
            x = pose[0] + v / w * (np.sin(th) - math.sin(pose[2]))
            y = pose[1] - v / w * (np.cos(th) - math.cos(pose[2]))
        n = ro.lengths[i]
        np.testing.assert_allclose(poses[i, :n], np.column_stack([x, y, th]), atol=1e-12)
    # ROS's Euler steps drift off the arc by about v·ω·dt·T/2 at the end: small but real.
    euler = rollout(params(), pose, np.zeros(3), SAMPLES[:1]).poses[0]
    n = ro.lengths[0]
    drift = np.hypot(*(euler[n - 1, :2] - poses[0, n - 1, :2]))
    assert 0.0 < drift < 0.3 * 0.5 * ro.dt[0] * p.sim_time


@pytest.mark.parametrize("integration", ["euler", "arc"])
def test_rollout_of_many_samples_is_each_sample_rolled_out_alone(integration):
    """The rollout shares sines and cosines between samples of the same (vθ, dt) and
    assembles the poses compiled: bit for bit what each sample gives on its own."""
    p = params(integration=integration, max_vel_y=0.2, min_vel_y=-0.2, vy_samples=3)
    pose = np.array([0.4, -1.3, 2.9])
    vel = np.array([0.12, 0.05, -0.2])
    samples = sample_grid(p, dynamic_window(p, vel))
    ro = rollout(p, pose, vel, samples)
    cos_th, sin_th = ro.trig
    np.testing.assert_array_equal(cos_th, np.cos(ro.theta))
    np.testing.assert_array_equal(sin_th, np.sin(ro.theta))
    for i in range(0, len(samples), 7):
        one = rollout(p, pose, vel, samples[i : i + 1])
        n = int(one.lengths[0])
        assert ro.lengths[i] == n
        np.testing.assert_array_equal(ro.poses[i, :n], one.poses[0, :n])
        np.testing.assert_array_equal(ro.end[i], one.end[0])


# --------------------------------------------------------------------------- critics


def bfs(blocked, targets):
    h, w = blocked.shape
    big = h * w + 1
    d = np.full((h, w), big, dtype=np.int64)
    q = deque()
    for c, r in targets:
        d[r, c] = 0
        q.append((r, c))
    while q:
        r, c = q.popleft()
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and d[rr, cc] == big and not blocked[rr, cc]:
                d[rr, cc] = d[r, c] + 1
                q.append((rr, cc))
    return d


@pytest.mark.parametrize("seed", range(6))
def test_grid_distances_are_the_ros_wavefront(seed):
    rng = np.random.default_rng(seed)
    h, w = 36, 44
    data = np.zeros((h, w), dtype=np.uint8)
    for _ in range(6):  # walls with gaps: detours are needed
        r = int(rng.integers(2, h - 2))
        data[r, : int(rng.integers(5, w))] = 253 if seed % 2 else LETHAL_OBSTACLE
    data[rng.integers(0, h, 20), rng.integers(0, w, 20)] = NO_INFORMATION
    grid = MapGrid(Costmap2D(data, RES))
    blocked = data >= 253
    free_cells = np.argwhere(~blocked)
    k = 1 if seed < 3 else 5
    tg = free_cells[rng.choice(len(free_cells), k, replace=False)][:, ::-1]
    field = grid.field(tg)
    rr, cc = np.nonzero(np.ones((h, w), dtype=bool))
    got = field.values(cc, rr).reshape(h, w)
    ref = bfs(blocked, tg)
    reach = ~blocked & (ref <= h * w)
    np.testing.assert_array_equal(got[reach], ref[reach])
    assert (got[blocked] == grid.obstacle_value).all()
    assert (got[~blocked & ~reach] == grid.unreachable_value).all()
    fails = field.failures(cc, rr).reshape(h, w)
    assert (fails[blocked] == BLOCKED).all()
    assert (fails[~blocked & ~reach] == UNREACHABLE).all()
    assert (fails[reach] == OK).all()
    np.testing.assert_array_equal(
        np.minimum(wavefront(blocked, tg), h * w + 1), np.minimum(ref, h * w + 1)
    )


def test_grid_distances_need_no_full_wavefront_on_open_ground():
    data = np.zeros((60, 60), dtype=np.uint8)
    data[10:20, 40:50] = LETHAL_OBSTACLE
    grid = MapGrid(Costmap2D(data, RES))
    field = grid.field(np.array([[30, 30]]))
    got = field.values(np.array([5, 55, 30]), np.array([5, 5, 55]))
    assert got.tolist() == [50, 50, 25]
    assert not field.used_exact


def test_several_targets_need_no_full_wavefront_on_open_ground():
    data = np.zeros((60, 60), dtype=np.uint8)
    data[10:20, 40:50] = LETHAL_OBSTACLE
    grid = MapGrid(Costmap2D(data, RES))
    field = grid.field(np.array([[30, c] for c in range(20, 41)]))  # a column of targets
    got = field.values(np.array([5, 55, 30, 29]), np.array([5, 5, 55, 30]))
    assert got.tolist() == [40, 40, 15, 1]
    assert not field.used_exact


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_search_is_the_vectorised_wavefront(seed):
    rng = np.random.default_rng(seed)
    h, w = 30, 47
    blocked = rng.random((h, w)) < 0.3
    free_cells = np.argwhere(~blocked)
    tg = free_cells[rng.choice(len(free_cells), 1 + seed, replace=False)][:, ::-1]
    tg = np.vstack([tg, [[0, 0]]])  # a blocked target passes too
    blocked[0, 0] = True
    data = np.where(blocked, LETHAL_OBSTACLE, 0).astype(np.uint8)
    field = MapGrid(Costmap2D(data, RES)).field(tg)
    np.testing.assert_array_equal(field._full().dist, wavefront(blocked, field.targets))


def test_plan_targets_are_the_first_run_on_known_cells():
    data = np.zeros((40, 40), dtype=np.uint8)
    data[20, 30] = NO_INFORMATION
    cm = Costmap2D(data, RES, (0.0, 0.0))
    grid = MapGrid(cm)
    plan = line_plan((-0.4875, 0.5125), (1.5125, 0.5125), 9)  # starts off the map, crosses it
    dense = densify(plan[:, :2], RES)
    assert np.hypot(*np.diff(dense, axis=0).T).max() <= RES + 1e-12
    cells = grid.plan_run(plan[:, :2])
    assert cells[0].tolist() == [0, 20]
    assert cells[-1].tolist() == [29, 20]  # stops before the unknown cell at column 30
    assert (np.diff(cells[:, 0]) >= 0).all()


# --------------------------------------------------------------------------- the planner


def check_limits(res, p, vel):
    v, w = res.cmd
    assert p.min_vel_x - 1e-12 <= v <= p.max_vel_x + 1e-12
    assert abs(w) <= p.max_vel_theta + 1e-12
    if res.state == "driving":
        dt = p.sim_period
        assert abs(v - vel[0]) <= p.acc_lim_x * dt + 1e-9
        assert abs(w - vel[1]) <= p.acc_lim_th * dt + 1e-9
        assert abs(v) >= p.min_vel_trans - 1e-4 or abs(w) >= p.min_vel_theta - 1e-4


def boxes_costmap(seed, n_boxes, centre=(0.0, 0.0)):
    rng = np.random.default_rng(seed)
    world = World(np.zeros((240, 240), dtype=bool), RES, (-3.0, -3.0))
    for _ in range(n_boxes):
        x, y = rng.uniform(-2.0, 2.0, 2)
        a, b = rng.uniform(0.05, 0.4, 2)
        world.add_box(x - a, y - b, x + a, y + b)
    return world.local_costmap(centre, inscribed_radius=INSCRIBED)


@pytest.mark.slow
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_boxes=st.integers(1, 12),
    heading=st.floats(-math.pi, math.pi),
    v=st.floats(-0.3, 0.3),
    w=st.floats(-0.5, 0.5),
    goal_angle=st.floats(-math.pi, math.pi),
)
def test_the_chosen_trajectory_never_touches_a_lethal_cell(
    seed, n_boxes, heading, v, w, goal_angle
):
    cm = boxes_costmap(seed, n_boxes)
    pose = np.array([0.0, 0.0, heading])
    assume(not reference(PADDED, pose, cm)[0])
    p = params()
    goal = (1.8 * math.cos(goal_angle), 1.8 * math.sin(goal_angle))
    res = planner().compute(pose, (v, w), line_plan((0.0, 0.0), goal), cm, Pose2D(*goal, 0.0))
    check_limits(res, p, (v, w))
    if res.trajectory is None:
        assert res.cmd == (0.0, 0.0) and res.reason
        return
    for q in res.trajectory:
        assert not reference(PADDED, q, cm)[0], (
            f"pose {q.tolist()} of the chosen trajectory collides"
        )
    # Every sample the planner scored is collision-free too (spot check a few).
    scored = np.flatnonzero(res.rejections == SCORED)
    for s in scored[:: max(1, len(scored) // 5)]:
        for q in res.trajectories[s, : res.lengths[s]]:
            assert not reference(PADDED, q, cm)[0]


def test_commands_respect_the_limits_and_the_dynamic_window():
    p = params()
    rng = np.random.default_rng(4)
    cm = open_costmap()
    pl = planner()
    for _ in range(8):
        vel = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.5, 0.5)))
        goal = rng.uniform(-1.8, 1.8, 2)
        res = pl.compute((0.0, 0.0, float(rng.uniform(-3, 3))), vel, line_plan((0, 0), goal), cm,
                         Pose2D(*goal, 0.0))  # fmt: skip
        assert res.state == "driving"
        check_limits(res, p, vel)
        assert res.trajectory is not None and np.allclose(res.trajectory[0, :2], 0.0)


def test_it_drives_along_the_plan_toward_the_goal():
    cm = open_costmap()
    res = planner().compute(
        (0.0, 0.0, 0.0), (0.3, 0.0), line_plan((0, 0), (1.9, 0)), cm, Pose2D(1.9, 0, 0)
    )
    assert res.state == "driving"
    assert res.cmd[0] == pytest.approx(0.3) and abs(res.cmd[1]) < 0.02
    assert res.local_goal is not None and res.local_goal[0] > 1.8


def test_a_wall_across_the_path_makes_it_stop_short():
    world = World(np.zeros((200, 200), dtype=bool), RES, (-2.5, -2.5))
    world.add_box(0.6, -1.0, 0.7, 1.0)
    cm = world.local_costmap((0.0, 0.0), inscribed_radius=INSCRIBED)
    plan = line_plan((0, 0), (1.9, 0))
    res = planner().compute((0.0, 0.0, 0.0), (0.1, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    assert res.state == "driving"
    scored = res.rejections == SCORED
    ends = res.trajectories[np.arange(len(scored)), np.maximum(res.lengths - 1, 0)]
    # Trajectories whose base_link would enter the wall's inscribed zone are rejected.
    assert (ends[scored, 0] < 0.6 - INSCRIBED).all()
    assert not scored[res.samples[:, 0] > 0.15].any()
    for q in res.trajectory:
        assert not reference(PADDED, q, cm)[0]
    # At full speed nothing can stop in time: the window only holds 0.24..0.3 m/s.
    fast = planner().compute((0.0, 0.0, 0.0), (0.3, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    assert fast.state == "no_valid_trajectory" and fast.cmd == (0.0, 0.0)


def test_no_valid_trajectory_gives_zero_and_a_reason():
    # Lethal cells all round the robot, 3 cm off its outline: every motion collides.
    world = World(np.zeros((200, 200), dtype=bool), RES, (-2.5, -2.5))
    lo, hi = PADDED.min(axis=0) - 0.03, PADDED.max(axis=0) + 0.03
    world.add_box(lo[0] - 0.1, lo[1] - 0.1, hi[0] + 0.1, lo[1])
    world.add_box(lo[0] - 0.1, hi[1], hi[0] + 0.1, hi[1] + 0.1)
    world.add_box(lo[0] - 0.1, lo[1], lo[0], hi[1])
    world.add_box(hi[0], lo[1], hi[0] + 0.1, hi[1])
    cm = world.local_costmap((0.0, 0.0), inscribed_radius=INSCRIBED)
    assert not reference(PADDED, (0.0, 0.0, 0.0), cm)[0]
    plan = line_plan((0, 0), (1.9, 0))
    res = planner().compute((0.0, 0.0, 0.0), (0.0, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    assert res.state == "no_valid_trajectory"
    assert res.cmd == (0.0, 0.0) and res.trajectory is None
    assert np.isinf(res.scores).all()
    # The robot's own cell is inscribed-inflated: the path and goal critics reject first.
    assert (
        res.reason.startswith("no valid trajectory among 861 samples") and "inscribed" in res.reason
    )
    # A lethal cell under the robot's tail, and no path or goal critics: the footprint
    # check alone rejects every sample (each trajectory starts at the robot's pose).
    open_world = World(np.zeros((200, 200), dtype=bool), RES, (-2.5, -2.5))
    open_world.add_box(-0.72, -0.02, -0.68, 0.02)
    cm = open_world.local_costmap((0.0, 0.0), inscribed_radius=INSCRIBED)
    res = planner(path_distance_bias=0.0, goal_distance_bias=0.0).compute(
        (0.0, 0.0, 0.0), (0.0, 0.0), plan, cm, Pose2D(1.9, 0, 0)
    )
    assert res.state == "no_valid_trajectory" and "footprint in collision" in res.reason
    moving = res.rejections != 1
    assert moving.any() and (res.rejections[moving] == COLLISION).all()


def test_local_plan_is_the_part_near_the_robot_and_prune_plan_drops_the_past():
    cm = open_costmap()
    plan = line_plan((-3.0, 0.0), (3.0, 0.0), 241)  # a point every 2.5 cm
    pl = planner()
    res = pl.compute((0.0, 0.0, 0.0), (0.1, 0.0), plan, cm, Pose2D(3, 0, 0))
    assert res.local_plan[0, 0] == pytest.approx(-2.0) and res.local_plan[-1, 0] == pytest.approx(
        2.0
    )
    pruned = planner(prune_plan=True)
    res = pruned.compute((0.0, 0.0, 0.0), (0.1, 0.0), plan, cm, Pose2D(3, 0, 0))
    assert res.local_plan[0, 0] > -1.0 and res.local_plan[-1, 0] == pytest.approx(2.0)
    # ROS erases as many points from the front of the stored plan as it pruned from the
    # local one (the 41 from x = -2 to -1): the plan's x <= -2 is gone for good.
    res = pruned.compute((-2.5, 0.0, 0.0), (0.1, 0.0), plan, cm, Pose2D(3, 0, 0))
    assert res.local_plan[0, 0] == pytest.approx(-1.975)
    res = pl.compute((-2.5, 0.0, 0.0), (0.1, 0.0), plan, cm, Pose2D(3, 0, 0))
    assert res.local_plan[0, 0] == pytest.approx(-3.0)


def test_twirling_and_acc_lim_theta_alias():
    assert DWAParams.from_section({"acc_lim_theta": 1.5}).acc_lim_th == 1.5
    cm = open_costmap()
    res = planner(twirling_scale=0.5).compute(
        (0.0, 0.0, 0.0), (0.1, 0.2), line_plan((0, 0), (1.9, 0)), cm, Pose2D(1.9, 0, 0)
    )
    ok = res.rejections == SCORED
    np.testing.assert_allclose(res.costs["twirling"][ok], 0.5 * np.abs(res.samples[ok, 2]))


def test_plans_it_cannot_use_are_reported():
    cm = open_costmap()
    pl = planner()
    res = pl.compute((0.0, 0.0, 0.0), (0.0, 0.0), np.zeros((0, 3)), cm, Pose2D(1, 0, 0))
    assert res.state == "no_valid_trajectory" and "empty" in res.reason
    res = pl.compute((0.0, 0.0, 0.0), (0.0, 0.0), line_plan((5, 5), (6, 6)), cm, Pose2D(6, 6, 0))
    assert res.state == "no_valid_trajectory" and "within 2.00 m" in res.reason


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"pose": (0.0, float("nan"), 0.0)}, "pose must be 3 finite"),
        ({"velocity": (0.1, 0.0, 0.0, 0.0)}, "velocity must be 2 or 3"),
        ({"plan": np.zeros((4, 5))}, r"global_plan must be \(N, 2\) or \(N, 3\)"),
        ({"plan": np.array([[0.0, 0.0], [np.inf, 1.0]])}, "point 1 is not finite"),
    ],
)
def test_bad_inputs_are_refused_with_a_reason(kwargs, words):
    args = {"pose": (0.0, 0.0, 0.0), "velocity": (0.0, 0.0), "plan": line_plan((0, 0), (1, 0))}
    args.update(kwargs)
    with pytest.raises(InputError, match=words):
        planner().compute(
            args["pose"], args["velocity"], args["plan"], open_costmap(), Pose2D(1, 0, 0)
        )


@pytest.mark.parametrize(
    ("over", "words"),
    [({"sim_time": -1.0}, "sim_time must be > 0"), ({"vx_samples": 0}, "vx_samples"),
     ({"min_vel_x": 0.5}, "min_vel_x"), ({"integration": "rk4"}, "integration"),
     ({"bogus": 1}, "unknown parameter 'bogus'")],
)  # fmt: skip
def test_bad_parameters_are_refused_naming_the_key(over, words):
    with pytest.raises(InputError, match=words):
        params(**over)


def test_from_profile_takes_the_reference_robot():
    pl = DWAPlanner.from_profile(load_profile(missions.path("robots", "reference.yaml")))
    p = pl.params
    assert (p.sim_time, p.vx_samples, p.vth_samples, p.controller_frequency) == (4.0, 20, 40, 5.0)
    assert (p.acc_lim_th, p.max_vel_theta, p.sim_granularity) == (0.7, 0.5, 0.075)
    # goal_aim 0.6: the controller stops within 3 cm / 0.03 rad of the 5 cm / 0.05 rad
    assert (p.xy_goal_tolerance, p.yaw_goal_tolerance) == pytest.approx((0.03, 0.03))
    assert p.judged_xy_goal_tolerance == pytest.approx(0.05)  # where it may settle
    assert pl.footprint[:, 0].min() == pytest.approx(-0.762)  # padded by 0.01
    model = pl.checker.cost_model
    assert model.inscribed_radius == pytest.approx(INSCRIBED)
    assert (model.inflation_radius, model.cost_scaling_factor) == (1.0, 6.0)
    assert pl.checker.resolution == 0.025


# --------------------------------------------------------------------------- oscillation


def test_reversing_locks_the_old_direction_until_the_robot_has_moved():
    pl = planner()
    osc = pl._osc
    p = pl.params
    here = np.array([0.0, 0.0, 0.0])
    osc.update(here, np.array([0.1, 0.0, 0.0]), p)
    assert not osc.locked
    osc.update(here, np.array([-0.1, 0.0, 0.0]), p)  # forward, then backward
    assert osc.locked
    fwd = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0], [0.0, 0.0, 0.3]])
    assert osc.forbidden(fwd).tolist() == [True, False, False]
    osc.update(np.array([0.04, 0.0, 0.0]), np.array([-0.1, 0.0, 0.0]), p)
    assert osc.locked  # 4 cm < oscillation_reset_dist 5 cm
    osc.update(np.array([0.06, 0.0, 0.0]), np.array([-0.1, 0.0, 0.0]), p)
    assert not osc.locked
    # Rotation flags only while |vx| <= min_vel_trans; a turn of 0.2 rad resets them.
    osc.update(here, np.array([0.0, 0.0, 0.3]), p)
    osc.update(here, np.array([0.0, 0.0, -0.3]), p)
    assert osc.forbidden(fwd).tolist() == [False, False, True]
    osc.update(np.array([0.0, 0.0, 0.21]), np.array([0.0, 0.0, -0.3]), p)
    assert not osc.locked


def test_the_planner_rejects_locked_directions_and_a_new_plan_clears_them():
    pl = planner()
    cm = open_costmap()
    plan = line_plan((0, 0), (1.9, 0))
    first = pl.compute((0.0, 0.0, 0.0), (0.05, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    assert first.cmd[0] > 0
    # A wall right in front: only backing away is left.
    world = World(np.zeros((200, 200), dtype=bool), RES, (-2.5, -2.5))
    world.add_box(0.2, -1.0, 0.3, 1.0)
    blocked = world.local_costmap((0.0, 0.0), inscribed_radius=INSCRIBED)
    back = pl.compute((0.0, 0.0, 0.0), (0.0, 0.0), plan, blocked, Pose2D(1.9, 0, 0))
    assert back.cmd[0] < 0 and pl.oscillation_locked
    again = pl.compute((0.0, 0.0, 0.0), (-0.01, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    forward = again.samples[:, 0] > 0
    assert (again.rejections[forward & (again.rejections != 1)] == OSCILLATION).all()
    assert again.cmd[0] <= 0
    fresh = pl.compute(
        (0.0, 0.0, 0.0), (-0.01, 0.0), line_plan((0, 0.01), (1.9, 0)), cm, Pose2D(1.9, 0, 0)
    )
    assert not pl.oscillation_locked and fresh.cmd[0] > 0
    # move_base hands over every plan it makes: the same path again clears them too
    assert pl.compute((0.0, 0.0, 0.0), (0.05, 0.0), plan, cm, Pose2D(1.9, 0, 0)).cmd[0] > 0
    pl.compute((0.0, 0.0, 0.0), (0.0, 0.0), plan, blocked, Pose2D(1.9, 0, 0))
    assert pl.oscillation_locked
    pl.compute((0.0, 0.0, 0.0), (-0.01, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    assert pl.oscillation_locked  # an unchanged plan keeps the lock
    pl.new_plan()
    same = pl.compute((0.0, 0.0, 0.0), (-0.01, 0.0), plan, cm, Pose2D(1.9, 0, 0))
    assert not pl.oscillation_locked and same.cmd[0] > 0


# --------------------------------------------------------------------------- the goal


def test_at_the_goal_position_it_stops_first_then_turns_in_place():
    pl = planner()
    p = pl.params
    cm = open_costmap()
    plan = line_plan((-1.0, 0), (0.0, 0))
    goal = Pose2D(0.0, 0.0, 0.6)
    pose = (0.02, 0.01, 0.0)
    stop = pl.compute(pose, (0.2, 0.2), plan, cm, goal)
    assert stop.state == "stopping"
    assert stop.cmd == pytest.approx((0.2 - p.acc_lim_x * 0.2, 0.2 - p.acc_lim_th * 0.2))
    turn = pl.compute(pose, (0.05, 0.0), plan, cm, goal)  # |v| <= trans_stopped_vel: stopped
    assert turn.state == "rotating_to_goal"
    assert turn.cmd == (0.0, pytest.approx(p.acc_lim_th * 0.2))  # limited by the window
    late = pl.compute((0.02, 0.01, 0.52), (0.0, 0.1), plan, cm, goal)
    # |Δθ| = 0.08: ω = |Δθ| lies in the window; sqrt(2·acc·|Δθ|) = 0.33 does not bind.
    assert late.cmd[1] == pytest.approx(0.08)
    back = pl.compute((0.02, 0.01, 1.0), (0.0, 0.0), plan, cm, goal)
    assert back.cmd[1] < 0  # the shorter way round
    done = pl.compute((0.02, 0.01, 0.63), (0.0, 0.02), plan, cm, goal)
    assert done.state == "goal_reached" and done.goal_reached and done.cmd == (0.0, 0.0)
    assert pl.is_goal_reached((0.02, 0.01, 0.63), goal, (0.0, 0.02))
    assert not pl.is_goal_reached((0.02, 0.01, 0.63), goal, (0.0, 0.2))  # still turning


@pytest.mark.parametrize("latch", [True, False])
def test_the_xy_latch_keeps_the_position_reached(latch):
    pl = planner(latch_xy_goal_tolerance=latch)
    cm = open_costmap()
    plan = line_plan((-1.0, 0), (0.0, 0))
    goal = Pose2D(0.0, 0.0, 1.0)
    assert pl.compute((0.01, 0.0, 0.0), (0.0, 0.0), plan, cm, goal).state == "rotating_to_goal"
    drifted = pl.compute((0.12, 0.0, 0.3), (0.0, 0.1), plan, cm, goal)
    assert drifted.state == ("rotating_to_goal" if latch else "driving")


def test_same_inputs_give_the_same_output():
    cm = boxes_costmap(3, 8)
    plan = line_plan((0, 0), (1.7, 0.8))
    runs = []
    for _ in range(2):
        pl = planner()
        out = [
            pl.compute((0.0, 0.0, 0.2), (v, 0.1), plan, cm, Pose2D(1.7, 0.8, 0))
            for v in (0.0, 0.1, 0.2)
        ]
        runs.append(out)
    for a, b in zip(*runs, strict=True):
        assert a.cmd == b.cmd and a.state == b.state
        np.testing.assert_array_equal(a.scores, b.scores)
        np.testing.assert_array_equal(a.rejections, b.rejections)


def test_a_costmap_changed_in_place_is_seen_by_the_next_cycle():
    """The planner and its checker keep the last costmaps' precomputation and reuse it
    for equal cells: a costmap written in place (the layered costmap's view is) must
    still be taken as new."""
    cm = open_costmap()
    plan = line_plan((0.0, 0.0), (1.8, 0.0))
    goal = Pose2D(1.8, 0.0, 0.0)
    pl = planner()
    first = pl.compute((0.0, 0.0, 0.0), (0.2, 0.0), plan, cm, goal)
    pl.reset()
    again = pl.compute((0.0, 0.0, 0.0), (0.2, 0.0), plan, cm.copy(), goal)
    np.testing.assert_array_equal(first.scores, again.scores)
    walled = World(np.zeros((400, 400), dtype=bool), RES, (-5.0, -5.0))
    walled.add_box(0.6, -1.0, 0.7, 1.0)
    cm.data[:] = walled.local_costmap((0.0, 0.0), inscribed_radius=INSCRIBED).data
    pl.reset()
    seen = pl.compute((0.0, 0.0, 0.0), (0.2, 0.0), plan, cm, goal)
    fresh = planner().compute((0.0, 0.0, 0.0), (0.2, 0.0), plan, cm.copy(), goal)
    assert seen.cmd == fresh.cmd
    np.testing.assert_array_equal(seen.scores, fresh.scores)
    np.testing.assert_array_equal(seen.rejections, fresh.rejections)
    assert not np.array_equal(seen.scores, first.scores)


def test_a_cycle_never_compiles():
    """The kernels are compiled when the planner is built, for the arrays a cycle hands
    them, read-only costmaps (the layered costmap's view) and inputs included."""
    from navexec.nav_stack import footprint_check
    from navexec.nav_stack.dwa import escape, mapgrid, trajectories
    from navexec.nav_stack.dwa import planner as dwa_planner

    pl = planner(escape_margin=0.06, plan_relative_obstacle_cost=True, tail_point_distance=0.3)
    kernels = [
        getattr(mod, name)
        for mod in (footprint_check, escape, mapgrid, trajectories, dwa_planner)
        for name in dir(mod)
        if isinstance(getattr(mod, name), type(footprint_check._footprint_kernel))
    ]
    assert len(kernels) >= 10
    before = [len(k.dispatcher.signatures) for k in kernels]
    world = corridor_world(width=0.95, length=3.0, resolution=RES, margin=4.0)
    plan = line_plan((-1.0, 0.0), (4.0, 0.0), 201)
    plan.flags.writeable = False
    for pose in ((1.0, 0.02, 0.02), (1.0, -0.112, 0.0)):  # the second one touches a wall
        cm = world.local_costmap(pose[:2], inscribed_radius=INSCRIBED)
        cm.data.flags.writeable = False
        arr = np.array(pose)
        arr.flags.writeable = False
        pl.compute(arr, (0.2, 0.0), plan, cm, Pose2D(4.0, 0.0, 0.0))
    assert pl._guard is not None  # the escape rule ran too
    assert [len(k.dispatcher.signatures) for k in kernels] == before


# --------------------------------------------------------------------------- closed loop


def closed_loop(world, start, goal, plan, limit, **over):
    """DWA at 5 Hz driving the PLC twin through its link, in lockstep on a SimClock;
    the local costmap is the world's rolling window around the odometry pose."""
    from navexec.hardware.plc.lockstep import LockstepPlc
    from navexec.hardware.plc.twin import PlcTwin

    world_cm = Costmap2D(
        np.where(world.lethal, LETHAL_OBSTACLE, 0).astype(np.uint8), RES, world.origin
    )
    pl = planner(**over)
    p = pl.params
    plc = LockstepPlc(PlcTwin(start_pose=start))
    assert plc.run_until_ready()
    res = None
    t = 0.0
    while t < limit:
        od = plc.link.odometry
        pose = start.compose(od.pose)
        vel = (od.vx * math.cos(od.pose.theta) + od.vy * math.sin(od.pose.theta), od.vth)
        cm = world.local_costmap((pose.x, pose.y), inscribed_radius=INSCRIBED)
        res = pl.compute(pose, vel, plan, cm, goal)
        v, w = res.cmd
        assert p.min_vel_x - 1e-12 <= v <= p.max_vel_x + 1e-12 and abs(w) <= p.max_vel_theta + 1e-12
        true = plc.twin.true_pose
        assert not reference(ROBOT, (true.x, true.y, true.theta), world_cm)[0], f"hit at t={t:.1f}"
        if res.goal_reached:
            break
        plc.link.command(v, w)
        plc.advance(1.0 / p.controller_frequency)
        t += 1.0 / p.controller_frequency
    true = plc.twin.true_pose
    return res, true, t


@pytest.mark.slow
def test_closed_loop_reaches_a_goal_three_metres_away():
    world = World(np.zeros((400, 400), dtype=bool), RES, (-5.0, -5.0))
    world.add_box(1.2, 1.0, 1.6, 2.0)  # something to stay clear of
    start, goal = Pose2D(0.0, 0.0, 0.0), Pose2D(3.0, 0.5, 0.6)
    res, true, t = closed_loop(world, start, goal, line_plan((0, 0), (3.0, 0.5)), limit=60.0)
    assert res.goal_reached, f"not reached after {t:.1f} s: {res.state} {res.reason}"
    assert math.hypot(true.x - goal.x, true.y - goal.y) <= 0.05
    assert abs(math.remainder(true.theta - goal.theta, 2 * math.pi)) <= 0.05


@pytest.mark.slow
def test_closed_loop_goes_through_a_corridor_the_robot_only_just_fits():
    # 0.95 m between the walls for a 0.71 m wide (padded) robot: 12 cm each side.
    world = corridor_world(width=0.95, length=3.0, resolution=RES, margin=4.0)
    start, goal = Pose2D(-1.0, 0.0, 0.0), Pose2D(4.0, 0.0, 0.0)
    plan = line_plan((-1.0, 0.0), (4.0, 0.0), 201)
    res, true, t = closed_loop(
        world, start, goal, plan, limit=60.0, plan_relative_obstacle_cost=True
    )
    assert res.goal_reached, f"not reached after {t:.1f} s: {res.state} {res.reason}"
    assert math.hypot(true.x - goal.x, true.y - goal.y) <= 0.05
    assert abs(math.remainder(true.theta - goal.theta, 2 * math.pi)) <= 0.05


@pytest.mark.slow
def test_with_ros_absolute_obstacle_cost_it_creeps_before_the_corridor():
    """ROS's scoring (the default): entering costs occdist_scale·253 = 2.53, more than
    the goal critics gain within one window, so it stops at the entrance."""
    world = corridor_world(width=0.95, length=3.0, resolution=RES, margin=4.0)
    start, goal = Pose2D(-1.0, 0.0, 0.0), Pose2D(4.0, 0.0, 0.0)
    _, true, _ = closed_loop(
        world, start, goal, line_plan((-1.0, 0.0), (4.0, 0.0), 201), limit=20.0
    )
    assert true.x < -0.3  # the bumper never reaches the walls' ends at x = 0


def test_escaping_a_touch_never_pushes_deeper(monkeypatch):
    """``escape_margin``: the right wheel's housing touches a shelf corner ahead of it
    (the lidar's blind spot). The way out may back off or turn away, never press on:
    without the guard of :mod:`nav_stack.dwa.escape` the chosen rollout drives into it."""
    xs = -5.0 + (np.arange(400) + 0.5) * RES
    X, Y = np.meshgrid(xs, xs)
    occ = (X > 0.0) & (X < 1.5) & (Y < -0.35) & (Y > -1.5)  # corner at (0, -0.35)
    cm = World(occ, RES, (-5.0, -5.0)).local_costmap((0.0, 0.0), 4.0, inscribed_radius=INSCRIBED)
    corner = np.array([[0.0125, -0.3625]])  # the corner cell's centre, touching the body
    guard = EscapeGuard(PADDED, 0.1)
    d0 = float(guard.distance([[0.0, 0.0, 0.0]], corner)[0, 0])
    assert abs(d0 - 0.0125) < 1e-3

    def chosen():
        p = planner(escape_margin=0.06)
        p.checker.prepare(cm)
        assert p.checker.collides(np.zeros((1, 3)))[0]  # it starts "in collision"
        res = p.compute((0.0, 0.0, 0.0), (0.0, 0.0), line_plan((0, 0), (1.9, 0)), cm,
                        Pose2D(1.9, 0, 0))
        assert res.state == "driving", res.reason
        return float(guard.distance(res.trajectory, corner).min())

    assert chosen() >= min(d0, RES / math.sqrt(2.0)) - 1e-3
    monkeypatch.setattr(DWAPlanner, "_goes_deeper",
                        lambda self, ro, used, alive, esc: np.zeros(alive.shape, bool))
    assert chosen() < -0.01  # unguarded, it runs the housing into the shelf


def test_a_slow_command_never_ends_in_a_wall():
    """The tail stands 1.3 cm from a wall and the plan leads back through it. A sample
    slow enough for one rollout step keeps only the robot's own pose (ROS's rule),
    so its motion went unchecked and the robot crept into the wall a few millimetres a
    cycle; navexec checks the pose at ``sim_time`` too."""
    xs = -5.0 + (np.arange(400) + 0.5) * RES
    X, _ = np.meshgrid(xs, xs)
    cm = World(X < -0.775, RES, (-5.0, -5.0)).local_costmap((0.0, 0.0), 4.0,
                                                             inscribed_radius=INSCRIBED)
    p = planner()
    p.checker.prepare(cm)
    assert not p.checker.collides(np.zeros((1, 3)))[0]
    res = p.compute((0.0, 0.0, 0.0), (0.0, 0.0), line_plan((0, 0), (-0.45, 0)), cm,
                    Pose2D(-0.45, 0, 0))
    assert res.state == "driving", res.reason
    v, w = res.cmd
    t = p.params.sim_time
    end = Pose2D(v * t * math.cos(w * t / 2), v * t * math.sin(w * t / 2), w * t)
    assert not p.checker.collides(np.array([[end.x, end.y, end.theta]]))[0], res.cmd
    scored = np.flatnonzero(res.rejections == SCORED)
    assert scored.size and (res.samples[scored, 0] >= 0.0).all()  # nothing backs up


def test_the_tail_point_lines_the_body_up_with_the_plan():
    """``tail_point_distance``: with only the forward point scored, the robot 40 cm off
    a straight plan and angled 0.9 rad toward it ends its best rollout with the rear
    23 cm off the plan; scoring a point 0.7 m behind base_link too brings the rear
    nearer (the body more along the plan)."""
    cm = open_costmap()
    pose = (0.0, -0.4, 0.9)
    plan = line_plan((-1.0, 0.0), (1.9, 0.0), 200)

    def rear(tail):
        res = planner(tail_point_distance=tail).compute(pose, (0.2, 0.0), plan, cm,
                                                         Pose2D(1.9, 0.0, 0.0))
        assert res.state == "driving", res.reason
        _, y, th = res.trajectory[-1]
        return abs(y - 0.7 * math.sin(th))

    assert rear(0.7) < rear(0.0) - 0.04


def test_stuck_short_of_the_aimed_tolerance_it_settles_within_the_judged_one():
    """``goal_aim`` 0.6: the controller aims at 3 cm and a leg is judged at 5 cm
    (``judged_xy_goal_tolerance``, as :meth:`DWAPlanner.from_profile` sets it). A robot
    4 cm from the goal and across its heading that cannot close the last centimetre
    (here: it does not move) keeps driving for good without the rule; after
    ``SETTLE_TIME`` it takes the position as reached and turns to the goal heading."""
    p = planner(judged_xy_goal_tolerance=0.05, xy_goal_tolerance=0.03, yaw_goal_tolerance=0.03)
    cm = open_costmap()
    goal = Pose2D(0.0, 0.04, 0.0)
    pose = (0.0, 0.0, 1.0)
    plan = line_plan((0.0, 0.0), (0.0, 0.04), 5)
    cycles = int(DWAPlanner.SETTLE_TIME * p.params.controller_frequency)
    states = [p.compute(pose, (0.0, 0.0), plan, cm, goal).state for _ in range(cycles)]
    assert "rotating_to_goal" not in states[:-1] and states[-1] == "rotating_to_goal"
    # the estimate refined at rest puts it 6 cm off: settled no longer holds, it drives
    moved = (0.0, -0.02, 1.0)
    assert p.compute(moved, (0.0, 0.0), plan, cm, goal).state not in (
        "rotating_to_goal", "goal_reached")
    far = planner(judged_xy_goal_tolerance=0.05, xy_goal_tolerance=0.03, yaw_goal_tolerance=0.03)
    away = Pose2D(0.0, 0.06, 0.0)  # outside the judged 5 cm: no settling
    states = [far.compute(pose, (0.0, 0.0), line_plan((0, 0), (0, 0.06), 5), cm, away).state
              for _ in range(cycles + 1)]
    assert "rotating_to_goal" not in states


def _turn_at_goal(check: str, width: float, error: float) -> list[str]:
    """The states of a turn in place at the goal position in a corridor ``width`` m
    wide toward a heading ``error`` rad away, cycle by cycle (the odometry follows
    the command), until it ends or is refused."""
    cm = corridor_world(width=width, length=8.0, resolution=RES).local_costmap(
        (3.0, 0.0), 4.0, inscribed_radius=INSCRIBED)
    pl = planner(goal_rotation_check=check)
    plan, goal = line_plan((2.0, 0.0), (3.0, 0.0)), Pose2D(3.0, 0.0, error)
    th, w, states = 0.0, 0.0, []
    for _ in range(60):
        r = pl.compute((3.01, 0.0, th), (0.0, w), plan, cm, goal)
        states.append(r.state)
        if r.goal_reached or r.reason:
            break
        w = r.cmd[1]
        th += w * pl.params.sim_period
    return states


@pytest.mark.parametrize("width, error", [(1.3, 0.157), (1.5, 0.3)])
def test_the_turn_to_the_goal_heading_is_checked_only_as_far_as_it_goes(width, error):
    """ROS checks the turn in place at the goal with the command held for the whole
    sim_time (4 s: a sweep of 30° and more) and refuses the long body a 9° turn in a
    1.3 m corridor that leaves its rear corner 15 cm from the wall; ``heading_error``
    checks the turn itself and its stopping overshoot, and the robot turns."""
    assert _turn_at_goal("sim_time", width, error)[-1] == "no_valid_trajectory"
    turned = _turn_at_goal("heading_error", width, error)
    assert turned[-1] == "goal_reached" and "no_valid_trajectory" not in turned


def test_a_turn_that_really_hits_the_walls_is_refused_either_way():
    """34° in 1.3 m swings the rear corner 2.5 cm past the walls."""
    assert _turn_at_goal("heading_error", 1.3, 0.6)[-1] == "no_valid_trajectory"
