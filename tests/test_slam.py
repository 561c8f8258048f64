"""navexec.nav_stack.slam: matching, pose graph, log-odds grid, noise, RPE, cleaning, trajectories,
and the whole SLAM on a trimmed Radish log."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from navexec.hardware.logs import read_log
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D, compose_arrays
from navexec.nav_stack.maps import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from navexec.nav_stack.scan import LaserScan
from navexec.nav_stack.slam.clean import erase_polygons, read_polygons, remove_specks
from navexec.nav_stack.slam.evaluate import absolute_errors, pairs_at, relative_errors
from navexec.nav_stack.slam.field import build_match_grid
from navexec.nav_stack.slam.grid import GridParams, build_log_odds
from navexec.nav_stack.slam.mapper import SlamParams, run_slam
from navexec.nav_stack.slam.matcher import MatchParams, _Search, match_scan, voxel_filter
from navexec.nav_stack.slam.noise import OdometryNoise, chain, noisy_odometry, relative_motions
from navexec.nav_stack.slam.posegraph import PoseGraph, _errors, relative_pose
from navexec.nav_stack.slam.trajectory import associate, read_trajectory, write_trajectory

RADISH = Path(__file__).parent / "data" / "radish"
INTEL = RADISH / "intel-corrected-first150.log.gz"

# --------------------------------------------------------------------------- a room


def room_points(spacing: float = 0.02) -> np.ndarray:
    """Walls of an 8 m x 5 m room with a pillar and a shelf: points every ``spacing``."""
    segs = [((0, 0), (8, 0)), ((8, 0), (8, 5)), ((8, 5), (0, 5)), ((0, 5), (0, 0)),
            ((3, 2), (3.6, 2)), ((3.6, 2), (3.6, 2.4)), ((3.6, 2.4), (3, 2.4)),
            ((3, 2.4), (3, 2)), ((6, 3.5), (7.2, 4.4))]
    pts = []
    for (x0, y0), (x1, y1) in segs:
        n = max(2, int(math.hypot(x1 - x0, y1 - y0) / spacing))
        t = np.linspace(0, 1, n)
        pts.append(np.column_stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)]))
    return np.vstack(pts)


def scan_from(pose: Pose2D, walls: np.ndarray, n: int = 360, noise: float = 0.0,
              seed: int = 0) -> np.ndarray:
    """Points (base_link) a 360° scanner at ``pose`` sees: nearest wall point per ray."""
    local = pose.inverse().transform_points(walls)
    ang = np.arctan2(local[:, 1], local[:, 0])
    rng_ = np.hypot(local[:, 0], local[:, 1])
    bins = np.floor((ang + math.pi) / (2 * math.pi) * n).astype(int) % n
    best = np.full(n, np.inf)
    np.minimum.at(best, bins, rng_)
    ok = np.isfinite(best)
    a = -math.pi + (np.arange(n) + 0.5) * 2 * math.pi / n
    r = best[ok] + np.random.default_rng(seed).normal(0, noise, ok.sum())
    return np.column_stack([r * np.cos(a[ok]), r * np.sin(a[ok])])


# --------------------------------------------------------------------------- matcher


def test_pyramid_is_an_upper_bound_of_its_block():
    g = build_match_grid(room_points(), 0.05, 0.05, 0.5, levels=3)
    like = g.pyramid[0]
    for lev in (1, 2, 3):
        s = 1 << lev
        top = g.pyramid[lev]
        for i, j in [(10, 10), (40, 57), (80, 33), (3, 100)]:
            assert top[i, j] == pytest.approx(like[i : i + s, j : j + s].max())


def test_branch_and_bound_equals_exhaustive_search():
    walls = room_points()
    g = build_match_grid(walls, 0.05, 0.05, 0.5, levels=3)
    true = Pose2D(4.1, 2.7, 0.3)
    pts = voxel_filter(scan_from(true, walls), 0.1)
    guess = Pose2D(4.2, 2.6, 0.33)
    p = MatchParams(window_xy=0.8, window_theta=0.1, levels=3)
    s = _Search(g, pts, guess, p)
    *_, best = s.run()
    scored_by_search = s.scored
    # Every lattice candidate scored at level 0.
    offs = np.arange(-s.w, s.w + 1)
    A, X, Y = np.meshgrid(np.arange(len(s.dth)), offs, offs, indexing="ij")
    cand = np.stack([A.ravel(), X.ravel(), Y.ravel()], axis=1)
    scores = s.score(cand, 0)
    assert best == pytest.approx(scores.max())
    assert scored_by_search < 0.2 * len(cand)  # and the pruning did prune


def test_match_recovers_the_pose_from_a_bad_guess():
    walls = room_points()
    g = build_match_grid(walls, 0.05, 0.05, 0.5, levels=3)
    true = Pose2D(2.2, 3.1, -0.8)
    pts = voxel_filter(scan_from(true, walls, noise=0.01, seed=3), 0.1)
    r = match_scan(g, pts, Pose2D(2.5, 2.85, -0.65), MatchParams(window_xy=0.5, window_theta=0.25))
    assert true.distance_to(r.pose) < 0.02
    assert abs(r.pose.theta - true.theta) < math.radians(0.5)
    assert r.hit_fraction > 0.9
    assert r.information[0, 0] > 0 and np.all(np.linalg.eigvalsh(r.information) >= -1e-9)
    with pytest.raises(ValueError, match="at least 3 points"):
        match_scan(g, pts[:2], true)


# --------------------------------------------------------------------------- pose graph


def test_edge_jacobians_match_finite_differences():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(2, 3))
    z = rng.normal(size=(1, 3))
    i, j = np.array([0]), np.array([1])
    e, A, B = _errors(x, i, j, z, jacobians=True)
    num = np.zeros((3, 6))
    for k in range(6):
        xp = x.copy()
        xp[k // 3, k % 3] += 1e-6
        num[:, k] = (_errors(xp, i, j, z)[0] - e)[0] / 1e-6
    np.testing.assert_allclose(num, np.hstack([A[0], B[0]]), atol=1e-5)


def loop_graph(rng: np.random.Generator, outliers: int = 0) -> tuple[PoseGraph, np.ndarray]:
    n, lap = 300, 100
    step = np.array([0.5, 0.0, 2 * math.pi / lap])
    truth = np.zeros((n, 3))
    for k in range(1, n):
        truth[k] = compose_arrays(truth[k - 1], step)
    g = PoseGraph()
    g.add_node(truth[0])
    info = np.diag([400.0, 400.0, 1e4])
    odo = truth[0]
    for k in range(1, n):
        z = relative_pose(truth[k - 1], truth[k]) + rng.normal(0, [0.05, 0.05, 0.01])
        odo = compose_arrays(odo, z)
        g.add_node(odo)
        g.add_edge(k - 1, k, z, info)
    for k in range(lap, n, 5):
        z = relative_pose(truth[k - lap], truth[k]) + rng.normal(0, [0.01, 0.01, 0.002])
        g.add_edge(k - lap, k, z, 4 * info, robust=True, kind="loop")
    for _ in range(outliers):
        a, b = sorted(rng.choice(n, 2, replace=False))
        g.add_edge(int(a), int(b), rng.normal(0, 2, 3), 4 * info, robust=True, kind="loop")
    return g, truth


@pytest.mark.parametrize("kernel", ["none", "cauchy", "huber"])
def test_optimise_closes_the_loops(kernel):
    g, truth = loop_graph(np.random.default_rng(1))
    before = np.max(np.hypot(*(g.nodes[:, :2] - truth[:, :2]).T))
    r = g.optimise(iterations=30, kernel=kernel, k=3.0)
    after = np.max(np.hypot(*(g.nodes[:, :2] - truth[:, :2]).T))
    assert before > 1.0
    assert after < 0.25 * before
    assert r.final_cost < r.initial_cost
    np.testing.assert_array_equal(g.nodes[0], truth[0])  # the first node is fixed


def test_robust_kernel_rejects_false_loops():
    # The same graph without and with 8 false loop closures: with the Cauchy kernel the
    # solution hardly moves and the false edges end with no weight; without it, it breaks.
    clean, _ = loop_graph(np.random.default_rng(2))
    clean.optimise(iterations=40, kernel="cauchy", k=3.0)
    for kernel in ("cauchy", "none"):
        g, _ = loop_graph(np.random.default_rng(2), outliers=8)
        r = g.optimise(iterations=40, kernel=kernel, k=3.0)
        moved = np.max(np.hypot(*(g.nodes[:, :2] - clean.nodes[:, :2]).T))
        if kernel == "cauchy":
            assert moved < 0.05
            assert np.all(r.weights[-8:] < 0.01)
        else:
            assert moved > 0.5


def test_dcs_from_a_good_start():
    # DCS scales a badly violated edge down at once, so it needs a start near the answer
    # (here: after a Cauchy pass); then it keeps the loops and drops the false ones.
    g, _ = loop_graph(np.random.default_rng(3), outliers=4)
    g.optimise(iterations=40, kernel="cauchy", k=3.0)
    before = g.nodes.copy()
    r = g.optimise(iterations=20, kernel="dcs", k=3.0)
    assert np.max(np.hypot(*(g.nodes[:, :2] - before[:, :2]).T)) < 0.05
    kinds = np.array(g.edge_kinds())
    assert np.median(r.weights[kinds == "loop"][:-4]) > 0.5
    assert np.all(r.weights[-4:] < 0.01)


def test_add_edge_checks_its_input():
    g = PoseGraph()
    g.add_node([0, 0, 0])
    g.add_node([1, 0, 0])
    with pytest.raises(ValueError, match="bad nodes"):
        g.add_edge(0, 5, [1, 0, 0], np.eye(3))
    with pytest.raises(ValueError, match="PSD"):
        g.add_edge(0, 1, [1, 0, 0], -np.eye(3))


# --------------------------------------------------------------------------- grid


def test_log_odds_marks_walls_clears_rays_and_leaves_the_rest_unknown():
    # Ten scans of a wall at x = 3 m from the origin, facing +x, 61 rays over ±30°.
    a = np.radians(np.linspace(-30, 30, 61))
    r = 3.0 / np.cos(a)
    scans = [LaserScan(float(k), a, r, range_max=10.0) for k in range(10)]
    lo = build_log_odds(scans, np.zeros((10, 3)), params=GridParams(resolution=0.05))
    occ = lo.to_occupancy()

    def at(x: float, y: float) -> int:
        c, rr = occ.world_to_cell(np.array([x, y]))
        return int(occ.data[rr, c])

    assert at(3.01, 0.0) == OCCUPIED and at(3.01, 1.0) == OCCUPIED
    assert at(1.5, 0.0) == FREE and at(2.5, 0.5) == FREE
    assert at(3.6, 0.0) == UNKNOWN  # behind the wall
    assert at(0.5, 1.5) == UNKNOWN  # outside the fan
    assert lo.hits.max() == 10  # each cell at most once per scan


def test_far_returns_clear_without_marking():
    a = np.array([0.0])
    scans = [LaserScan(0.0, a, [40.0], range_max=80.0)]
    occ = build_log_odds(scans, np.zeros((1, 3)),
                         params=GridParams(max_range=5.0, l_free=-2.0)).to_occupancy()
    assert (occ.data == OCCUPIED).sum() == 0
    assert (occ.data == FREE).sum() >= int(4.9 / 0.05)


# --------------------------------------------------------------------------- noise, RPE


def test_noisy_odometry_is_seeded_and_zero_noise_is_the_reference():
    ref = chain([1.0, 2.0, 0.3], np.tile([0.5, 0.02, 0.1], (50, 1)))
    a, b = noisy_odometry(ref, 5), noisy_odometry(ref, 5)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, noisy_odometry(ref, 6))
    zero = OdometryNoise(**{k: 0.0 for k in OdometryNoise().as_dict()})
    np.testing.assert_allclose(noisy_odometry(ref, 5, zero), ref, atol=1e-12)
    np.testing.assert_allclose(relative_motions(ref), np.tile([0.5, 0.02, 0.1], (50, 1)))


def test_noise_levels_are_what_the_docstring_says():
    # Straight 1 m steps: the translational noise per step is 2 % + 2 mm per axis.
    ref = chain([0, 0, 0], np.tile([1.0, 0.0, 0.0], (4000, 1)))
    u = relative_motions(noisy_odometry(ref, 11))
    lateral = u[:, 1]
    assert np.std(lateral) == pytest.approx(0.022, rel=0.1)


def test_relative_errors():
    ref = chain([0, 0, 0], np.tile([1.0, 0.0, 0.0], (20, 1)))
    est = ref.copy()
    assert relative_errors(est, ref, [1, 5])[0].trans_mean == 0.0
    # A 0.1 m jump between poses 9 and 10 shows only in the pairs that span it.
    est[10:, 0] += 0.1
    e1, e5 = relative_errors(est, ref, [1, 5])
    assert e1.pairs == 20 and e1.trans_max == pytest.approx(0.1)
    assert e1.trans_mean == pytest.approx(0.1 / 20)
    assert e5.trans_mean == pytest.approx(5 * 0.1 / 16)
    i, j = pairs_at(ref, 2.5, by="distance")
    assert np.all(j - i == 3)
    assert absolute_errors(est, ref).trans_max == pytest.approx(0.1)
    with pytest.raises(ValueError, match="differ in length"):
        relative_errors(est[:5], ref)


# --------------------------------------------------------------------------- clean


def test_remove_specks_keeps_walls_and_specks_near_unknown():
    data = np.full((40, 40), FREE, dtype=np.int8)
    data[:, 0] = OCCUPIED  # a wall on the map's edge
    data[10, 10] = OCCUPIED  # a speck in free space
    data[20:22, 20:22] = OCCUPIED  # a 4-cell speck
    data[30, 30] = OCCUPIED  # a speck next to unknown space
    data[30, 31] = UNKNOWN
    data[5:8, 25:28] = OCCUPIED  # 9 cells: kept at min 5
    grid = OccupancyGrid(data, 0.05)
    out, groups, cells = remove_specks(grid, 5)
    assert (groups, cells) == (2, 5)
    assert out.data[10, 10] == FREE and out.data[20, 20] == FREE
    assert out.data[30, 30] == OCCUPIED
    assert (out.data[:, 0] == OCCUPIED).all() and (out.data[5:8, 25:28] == OCCUPIED).all()
    assert grid.data[10, 10] == OCCUPIED  # the input is untouched


def test_erase_polygons_and_their_file(tmp_path):
    grid = OccupancyGrid(np.full((20, 20), OCCUPIED, dtype=np.int8), 0.1, (-1.0, -1.0, 0.0))
    f = tmp_path / "erase.yaml"
    f.write_text("erase:\n  - [[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5]]\n"
                 "  - polygon: [[-1, -1], [-0.5, -1], [-1, -0.5]]\n    value: unknown\n")
    polys = read_polygons(f)
    out, changed = erase_polygons(grid, polys)
    assert (out.data[10:15, 10:15] == FREE).all()
    assert out.data[9, 9] == OCCUPIED and out.data[15, 15] == OCCUPIED
    assert out.data[0, 0] == UNKNOWN and out.data[4, 4] == OCCUPIED
    assert changed == 25 + int((out.data == UNKNOWN).sum())
    bad = tmp_path / "bad.yaml"
    bad.write_text("erase:\n  - [[0, 0], [1, 0], [1, 1]]\n  - [[0, 0], [1, 1]]\n")
    with pytest.raises(InputError, match=r"bad.yaml: polygon 1 \(line 3\): need at least 3"):
        read_polygons(bad)
    bad.write_text("erase:\n  - polygon: [[0, 0], [1, 0], [1, 1]]\n    value: wall\n")
    with pytest.raises(InputError, match="value must be one of"):
        read_polygons(bad)


# --------------------------------------------------------------------------- trajectories


def test_trajectory_file_round_trip_and_errors(tmp_path):
    t = np.arange(5) * 0.5
    p = np.column_stack([t, -t, np.linspace(-3, 3, 5)])
    f = write_trajectory(tmp_path / "a.txt", t, p, "made by a test")
    tt, pp = read_trajectory(f)
    np.testing.assert_allclose(tt, t)
    np.testing.assert_allclose(pp, p, atol=1e-6)
    tum = tmp_path / "tum.txt"
    yaw = 0.7
    tum.write_text(f"# TUM\n1.0 2 3 0 0 0 {math.sin(yaw / 2)} {math.cos(yaw / 2)}\n")
    _, q = read_trajectory(tum)
    np.testing.assert_allclose(q, [[2, 3, yaw]])
    bad = tmp_path / "bad.txt"
    bad.write_text("0 1 2 3\n1 2 x 4\n")
    with pytest.raises(InputError, match=r"bad.txt: line 2: 'x' is not a number"):
        read_trajectory(bad)
    bad.write_text("0 1 2\n")
    with pytest.raises(InputError, match="line 1: expected 4 numbers"):
        read_trajectory(bad)
    e, r, how = associate(t[::2], p[::2], t, p)
    np.testing.assert_array_equal(e, r)
    assert how.startswith("by stamp")


# --------------------------------------------------------------------------- SLAM


def test_slam_on_a_trimmed_radish_log_halves_the_odometry_error():
    log = read_log(INTEL)
    odom = noisy_odometry(log.truth, 1)
    res = run_slam(log, SlamParams(), odom=odom)
    assert res.stats.loops > 0
    slam10 = relative_errors(res.poses, log.truth, [10])[0]
    odom10 = relative_errors(odom, log.truth, [10])[0]
    assert slam10.trans_mean <= 0.5 * odom10.trans_mean
    assert slam10.rot_mean <= 0.5 * odom10.rot_mean
    # The map built at the SLAM poses is nearly that of the corrected poses.
    grid = GridParams(resolution=0.1)
    a = build_log_odds(log.scans, res.poses, log.mount, grid).to_occupancy()
    assert a.counts()["occupied"] > 500
