"""AMCL's parts against their definitions: the motion models' moments, the likelihood
field, KLD resampling, clustering, and the filter's update rules (ROS amcl semantics).

The scenario tests (tracking, global localisation, kidnapping, QR codes, odometry
resets) drive the whole Localiser in the simulator: tests/test_localisation.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navexec import missions
from navexec.hardware.sim.raycast import RayCaster
from navexec.nav_stack.amcl.filter import AmclFilter, AmclParams, check_covariance
from navexec.nav_stack.amcl.motion import odometry_step, sample_motion, wrap_heading, wrap_headings
from navexec.nav_stack.amcl.resample import (
    bin_indices,
    bin_keys,
    cluster_stats,
    distinct_prefix_counts,
    kld_limit,
    kld_resample,
    kld_sample_count,
    label_bins,
    systematic_indices,
)
from navexec.nav_stack.amcl.sensor import LikelihoodField, beam_step, select_beams
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.config.ros import AMCL
from navexec.nav_stack.errors import ConfigError, FrameError, InputError
from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.maps import FREE, OCCUPIED, OccupancyGrid
from navexec.nav_stack.scan import LaserScan

PI = math.pi
MOUNT = Pose2D(0.0958, 0.0, PI)


def wrap(a):
    return np.mod(np.asarray(a, dtype=float) + PI, 2 * PI) - PI


# --------------------------------------------------------------------------- motion model


def expected_step(old: Pose2D, new: Pose2D):
    """navigation.md's decomposition, written out independently of the module."""
    dx, dy = new.x - old.x, new.y - old.y
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < 0.01 else float(wrap(math.atan2(dy, dx) - old.theta))
    rot2 = float(wrap(new.theta - old.theta - rot1))

    def noise(d: float) -> float:
        return min(abs(float(wrap(d))), abs(float(wrap(d - PI))))

    return rot1, trans, rot2, noise(rot1), noise(rot2)


def expected_sigmas(old, new, alphas, model):
    a1, a2, a3, a4 = alphas
    _, t, _, n1, n2 = expected_step(old, new)
    v1 = a1 * n1**2 + a2 * t**2
    vt = a3 * t**2 + a4 * n1**2 + a4 * n2**2
    v3 = a1 * n2**2 + a2 * t**2
    if model == "diff-corrected":
        return math.sqrt(v1), math.sqrt(vt), math.sqrt(v3)
    return v1, vt, v3  # ROS's old model: the expressions are used as standard deviations


N_MOTION = 200_000


def check_mean(samples, mu, sigma):
    n = len(samples)
    assert abs(samples.mean() - mu) <= 5.0 * sigma / math.sqrt(n) + 1e-12


def check_var(samples, sigma):
    n = len(samples)
    assert abs(samples.var() - sigma**2) <= 5.0 * sigma**2 * math.sqrt(2.0 / n) + 1e-15


@pytest.mark.parametrize(
    ("model", "alphas"),
    [("diff-corrected", (0.02, 0.01, 0.02, 0.01)), ("diff", (0.4, 0.2, 0.3, 0.2))],
)
def test_motion_samples_match_the_formulas_moments_forward(model, alphas):
    old = Pose2D(0.3, -0.2, 0.4)
    new = old.compose(Pose2D(0.25, 0.05, 0.3))
    start = np.array([1.0, 2.0, 0.7])  # the particles' own heading differs from odom's
    particles = np.tile(start, (N_MOTION, 1))
    out = sample_motion(particles, old, new, alphas, np.random.default_rng(3), model)
    rot1, trans, rot2, _, _ = expected_step(old, new)
    s1, st, s3 = expected_sigmas(old, new, alphas, model)
    disp = out[:, :2] - start[:2]
    dist = np.hypot(disp[:, 0], disp[:, 1])
    bearing = wrap(np.arctan2(disp[:, 1], disp[:, 0]) - start[2])
    dth = wrap(out[:, 2] - start[2])
    check_mean(bearing, rot1, s1)
    check_var(bearing, s1)
    check_mean(dist, trans, st)
    check_var(dist, st)
    check_mean(dth, rot1 + rot2, math.hypot(s1, s3))
    check_var(dth, math.hypot(s1, s3))
    # The turn before the line and the total turn share the same draw of rot1.
    cov = np.mean((bearing - bearing.mean()) * (dth - dth.mean()))
    bound = 5.0 * math.sqrt((s1**2 * (s1**2 + s3**2) + s1**4) / N_MOTION)
    assert abs(cov - s1**2) <= bound


def test_motion_backwards_costs_the_same_noise_as_forwards():
    """A step backwards has rot1 = ±π; ñ = min(|δ|, |π − δ|) keeps its noise small."""
    alphas = (0.05, 0.01, 0.02, 0.01)
    old = Pose2D(0.0, 0.0, 0.2)
    new = old.compose(Pose2D(-0.3, 0.0, 0.1))
    rot1, trans, rot2, n1, n2 = expected_step(old, new)
    assert abs(abs(rot1) - PI) < 1e-9 and n1 < 1e-9
    assert n2 == pytest.approx(0.1, abs=1e-9)
    step = odometry_step(old, new)
    assert step.rot1_noise == pytest.approx(n1, abs=1e-9)
    assert step.rot2_noise == pytest.approx(n2, abs=1e-9)
    start = np.array([0.0, 0.0, -1.0])
    out = sample_motion(
        np.tile(start, (N_MOTION, 1)), old, new, alphas, np.random.default_rng(4), "diff-corrected"
    )
    s1, st, s3 = expected_sigmas(old, new, alphas, "diff-corrected")
    disp = out[:, :2] - start[:2]
    # The particle moves backwards along its own heading.
    along = disp @ np.array([math.cos(start[2]), math.sin(start[2])])
    check_mean(-along, trans, st)
    bearing_err = wrap(np.arctan2(disp[:, 1], disp[:, 0]) - start[2] - rot1)
    check_mean(bearing_err, 0.0, s1)
    check_var(bearing_err, s1)
    dth_err = wrap(out[:, 2] - start[2] - (rot1 + rot2))
    check_mean(dth_err, 0.0, math.hypot(s1, s3))
    check_var(dth_err, math.hypot(s1, s3))
    # Forwards by the same amount gets the same translation noise.
    fwd = expected_sigmas(old, old.compose(Pose2D(0.3, 0.0, 0.1)), alphas, "diff-corrected")
    assert st == pytest.approx(fwd[1], rel=1e-9)


def test_motion_turn_in_place_has_no_bearing():
    alphas = (0.05, 0.01, 0.02, 0.01)
    old = Pose2D(1.0, 1.0, 0.0)
    new = Pose2D(1.004, 1.0, 0.6)  # 4 mm: under the 0.01 m threshold
    step = odometry_step(old, new)
    assert step.rot1 == 0.0
    assert step.rot2 == pytest.approx(0.6)
    start = np.array([0.0, 0.0, 2.0])
    out = sample_motion(
        np.tile(start, (N_MOTION, 1)), old, new, alphas, np.random.default_rng(5), "diff-corrected"
    )
    s1, _, s3 = expected_sigmas(old, new, alphas, "diff-corrected")
    assert s1 == pytest.approx(math.sqrt(alphas[1]) * 0.004)  # ñrot1 = 0: only α2·δtrans²
    dth = wrap(out[:, 2] - start[2])
    check_mean(dth, 0.6, math.hypot(s1, s3))
    check_var(dth, math.hypot(s1, s3))


def test_motion_is_seeded():
    p = np.zeros((100, 3))
    a = sample_motion(p, Pose2D(), Pose2D(0.3, 0.1, 0.2), (0.1,) * 4, np.random.default_rng(9))
    b = sample_motion(p, Pose2D(), Pose2D(0.3, 0.1, 0.2), (0.1,) * 4, np.random.default_rng(9))
    c = sample_motion(p, Pose2D(), Pose2D(0.3, 0.1, 0.2), (0.1,) * 4, np.random.default_rng(8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_wrap_helpers_are_wrap_angle_bit_for_bit():
    edges = [0.0, -0.0, PI, -PI, 2 * PI, -2 * PI, 3 * PI, 1e-300, -1e-300, 1e300, math.inf]
    edges += [float(np.nextafter(v, d)) for v in (PI, -PI, 2 * PI) for d in (-9.0, 9.0)]
    rng = np.random.default_rng(11)
    for a in (np.array(edges), rng.uniform(-20, 20, 5000), rng.normal(0.3, 0.01, 500)):
        with np.errstate(invalid="ignore"):
            want = wrap_angle(a)
            got = wrap_headings(a)
            one = np.array([wrap_heading(float(v)) for v in a])
        for x in (got, one):
            assert np.array_equal(x, want, equal_nan=True)
            assert np.array_equal(np.signbit(x), np.signbit(want))


# --------------------------------------------------------------------------- sensor model


def box_grid(res: float = 0.1, origin=(-1.0, -2.0, 0.0)) -> OccupancyGrid:
    """A 4 m x 4 m room (walls one cell thick) with a solid 0.5 m block inside."""
    data = np.full((40, 40), FREE, dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = OCCUPIED
    data[25:30, 10:15] = OCCUPIED
    return OccupancyGrid(data, res, origin)


def brute_force_z(grid: OccupancyGrid, points: np.ndarray, max_dist: float, cells=None):
    """Distance from each point's cell centre to the nearest occupied cell centre."""
    occ = np.argwhere(grid.data == OCCUPIED) if cells is None else cells  # (row, col)
    centres = grid.cell_to_world(occ[:, ::-1])
    cells_pt = grid.world_to_cell(points)
    inside = grid.in_bounds(cells_pt)
    own = grid.cell_to_world(cells_pt)
    d = np.linalg.norm(own[:, None, :] - centres[None, :, :], axis=2).min(axis=1)
    return np.where(inside, np.minimum(d, max_dist), max_dist)


def expected_weight(z, z_hit, z_rand, sigma, range_max):
    pz = z_hit * np.exp(-(z**2) / (2 * sigma**2)) + z_rand / range_max
    return 1.0 + np.sum(pz**3)


def scan_of(points_base: np.ndarray, frame: str = "base_link", range_max: float = 12.0):
    r = np.hypot(points_base[:, 0], points_base[:, 1])
    a = np.arctan2(points_base[:, 1], points_base[:, 0])
    return LaserScan(0.0, a, r, frame_id=frame, range_max=range_max)


def test_beam_selection_follows_ros_step_and_skips():
    assert beam_step(450, 30) == 15  # (450 - 1) // (30 - 1)
    assert beam_step(20, 30) == 1
    angles = np.linspace(-PI, PI, 450, endpoint=False)
    ranges = np.full(450, 3.0)
    ranges[15] = np.nan  # no return
    ranges[30] = 12.0  # at range_max: no return either
    ranges[45] = 0.01  # shorter than range_min: amcl turns it into range_max
    ranges[60] = 11.0
    scan = LaserScan(0.0, angles, ranges, range_min=0.02, range_max=12.0)
    beams = select_beams(scan, 30, Pose2D())
    expected = [i for i in range(0, 450, 15) if i not in (15, 30, 45)]
    assert beams.indices.tolist() == expected
    assert beams.range_max == 12.0
    narrowed = select_beams(scan, 30, Pose2D(), laser_max_range=10.0)
    assert 60 not in narrowed.indices and narrowed.range_max == 10.0
    raised = select_beams(scan, 30, Pose2D(), laser_min_range=3.5)
    assert raised.indices.tolist() == [60]  # the 3 m ranges are now "short": skipped
    # End points go through the mount: a beam straight ahead of an upside-down lidar.
    one = LaserScan(0.0, [0.0], [2.0])
    p = select_beams(one, 30, MOUNT).points
    assert p[0] == pytest.approx([0.0958 - 2.0, 0.0])


def test_likelihood_matches_the_formula_per_particle():
    grid = box_grid()
    field = LikelihoodField(
        grid, max_dist=0.5, z_hit=0.9, z_rand=0.1, sigma_hit=0.08, field_from="occupied"
    )
    rng = np.random.default_rng(0)
    pts = rng.uniform([-1.5, -1.5], [2.5, 2.5], size=(25, 2))  # some fall off the map
    beams = select_beams(scan_of(pts), 30, Pose2D())
    particles = np.array([[0.3, -0.4, 0.0], [1.0, 0.5, 0.8], [-0.2, 0.1, -2.5]])
    got = field.weights(particles, beams)
    for k, (x, y, th) in enumerate(particles):
        world = Pose2D(x, y, th).transform_points(beams.points)
        z = brute_force_z(grid, world, 0.5)
        assert got[k] == pytest.approx(expected_weight(z, 0.9, 0.1, 0.08, 12.0), rel=1e-5)
    # Off the map a beam counts as max_dist.
    far = select_beams(scan_of(np.array([[50.0, 0.0]])), 30, Pose2D())
    w = field.weights(np.zeros((1, 3)), far)
    assert w[0] == pytest.approx(expected_weight(np.array([0.5]), 0.9, 0.1, 0.08, 12.0))


def test_likelihood_with_a_rotated_map_origin():
    grid = box_grid(origin=(2.0, 1.0, PI / 2))
    field = LikelihoodField(grid, max_dist=1.0, sigma_hit=0.1, field_from="occupied")
    pts = np.random.default_rng(1).uniform(-2.0, 2.0, size=(20, 2))
    beams = select_beams(scan_of(pts), 30, Pose2D())
    pose = Pose2D(0.5, 2.5, 0.3)
    z = brute_force_z(grid, pose.transform_points(beams.points), 1.0)
    got = field.weights(pose.as_array()[None, :], beams)[0]
    assert got == pytest.approx(expected_weight(z, 0.95, 0.05, 0.1, 12.0), rel=1e-5)


def plain_weights(field: LikelihoodField, particles: np.ndarray, beams) -> np.ndarray:
    """The likelihood field's weights written plainly (as navexec had them first)."""
    table = field._table(beams.range_max)
    h_pad, w_pad = field.distance.shape[0] + 2, field.distance.shape[1] + 2
    o, k = field._origin_inv, field._inv_res
    co, so = math.cos(o.theta), math.sin(o.theta)
    px, py, th = particles[:, 0], particles[:, 1], particles[:, 2] + o.theta
    gx = (o.x + co * px - so * py) * k + 1.0
    gy = (o.y + so * px + co * py) * k + 1.0
    b = np.empty((3, len(beams)), dtype=np.float32)
    b[0], b[1], b[2] = beams.points[:, 0] * k, beams.points[:, 1] * k, 1.0
    a = np.empty((len(particles), 3), dtype=np.float32)
    a[:, 0], a[:, 1], a[:, 2] = np.cos(th), -np.sin(th), gx
    u = np.clip(a @ b, 0.0, w_pad - 1)
    a[:, 0], a[:, 1], a[:, 2] = np.sin(th), np.cos(th), gy
    v = np.clip(a @ b, 0.0, h_pad - 1)
    flat = v.astype(np.int32) * w_pad + u.astype(np.int32)
    return 1.0 + table[flat].sum(axis=1, dtype=np.float64)


@pytest.mark.parametrize("origin", [(-1.0, -2.0, 0.0), (2.0, 1.0, PI / 2)])
def test_likelihood_weights_are_the_plain_computation(origin):
    grid = box_grid(origin=origin)
    field = LikelihoodField(grid, max_dist=0.5, sigma_hit=0.08)
    rng = np.random.default_rng(5)
    beams = select_beams(scan_of(rng.uniform(-2.0, 2.0, size=(30, 2))), 30, Pose2D())
    for n in (1, 7, 500, 1500, 300):  # the work arrays grow, then are reused
        particles = np.column_stack(
            [rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-PI, PI, n)]
        )
        want = plain_weights(field, particles, beams)
        assert np.array_equal(field.weights(particles, beams), want)
        trig = np.stack([np.cos(particles[:, 2]), np.sin(particles[:, 2])])
        assert np.array_equal(field.weights(particles, beams, trig), want)


def test_surface_field_grows_inside_solid_blocks():
    grid = box_grid()
    centre = grid.cell_to_world(np.array([12, 27]))  # middle of the 5 x 5 block
    ros = LikelihoodField(grid, field_from="occupied")
    surface = LikelihoodField(grid, field_from="surface")
    assert ros.distance_at(centre[None, :])[0] == 0.0
    assert surface.distance_at(centre[None, :])[0] == pytest.approx(0.2)  # two cells deep
    # On the walls (one cell thick) and in free space both fields agree.
    assert np.array_equal(ros.distance[:, :5], surface.distance[:, :5])


def test_subdivided_field_measures_to_the_cell_faces():
    grid = box_grid()  # wall column 0 covers x in [-1.0, -0.9)
    coarse = LikelihoodField(grid, field_from="occupied")
    fine = LikelihoodField(grid, field_from="occupied", subdivision=5)
    p = np.array([[-0.63, 0.0]])  # 0.27 m from the wall's face
    assert coarse.distance_at(p)[0] == pytest.approx(0.3)  # centre to centre
    assert abs(fine.distance_at(p)[0] - 0.27) <= 0.02 + 1e-9


def test_subdivision_is_bounded():
    grid = OccupancyGrid(np.zeros((3000, 3000), dtype=np.int8), 0.05)
    with pytest.raises(InputError, match="likelihood_field_subdivision"):
        LikelihoodField(grid, subdivision=3)


# --------------------------------------------------------------------------- resampling


def test_kld_limit_is_rosses_formula():
    def ros(k, err, z, lo, hi):
        if k <= 1:
            return hi
        b = 2.0 / (9.0 * (k - 1))
        x = 1.0 - b + math.sqrt(b) * z
        n = math.ceil((k - 1) / (2.0 * err) * x**3)
        return min(max(n, lo), hi)

    ks = np.array([0, 1, 2, 3, 10, 57, 100, 1000])
    got = kld_limit(ks, 0.05, 0.99, 100, 5000)
    assert got.tolist() == [ros(int(k), 0.05, 0.99, 100, 5000) for k in ks]
    assert kld_limit(1000, 0.01, 3.0, 10, 10**6) == ros(1000, 0.01, 3.0, 10, 10**6)
    assert got[1] == 5000  # one bin: ROS keeps max_particles


def test_kld_count_equals_drawing_one_at_a_time():
    def ros_loop(keys, err, z, lo, hi):
        seen = set()
        for j, key in enumerate(keys[:hi], start=1):
            seen.add(int(key))
            if j > int(kld_limit(len(seen), err, z, lo, hi)):
                return j
        return min(len(keys), hi)

    rng = np.random.default_rng(2)
    for trial in range(30):
        n_bins = int(rng.integers(1, 400))
        keys = rng.integers(0, n_bins, size=3000)
        lo, hi = int(rng.integers(1, 200)), int(rng.integers(200, 3000))
        assert kld_sample_count(keys, 0.05, 0.99, lo, hi) == ros_loop(keys, 0.05, 0.99, lo, hi), (
            trial
        )
    assert distinct_prefix_counts(np.array([5, 5, 2, 5, 7, 2])).tolist() == [1, 1, 2, 2, 3, 3]


def test_systematic_resampling_has_low_variance():
    rng = np.random.default_rng(3)
    w = rng.random(200) ** 3
    w /= w.sum()
    for n in (50, 200, 999):
        idx = systematic_indices(w, n, float(rng.random()))
        counts = np.bincount(idx, minlength=len(w))
        # Each particle gets floor(n·w) or ceil(n·w) copies, never more or fewer.
        assert np.all(counts >= np.floor(n * w) - 1e-9)
        assert np.all(counts <= np.ceil(n * w) + 1e-9)
        assert counts.sum() == n


def test_kld_resample_counts_and_injection():
    rng = np.random.default_rng(4)
    kw = {"kld_err": 0.05, "kld_z": 0.99, "min_particles": 100, "max_particles": 4000}
    # Everything inside one bin: ROS's k <= 1 rule keeps max_particles.
    tight = np.tile([0.25, 0.25, 0.05], (500, 1)) + rng.normal(0, 0.01, (500, 3))
    out = kld_resample(tight, np.full(500, 1 / 500), rng, **kw)
    assert len(out) == 4000
    # Two neighbouring bins: the bound is tiny, min_particles wins; ROS stops at the
    # first count above the limit, so min_particles + 1.
    two = tight.copy()
    two[::2, 0] += 0.5
    assert len(kld_resample(two, np.full(500, 1 / 500), rng, **kw)) == 101
    # A wide cloud needs many more.
    wide = rng.uniform([-5, -5, -PI], [5, 5, PI], (3000, 3))
    n_wide = len(kld_resample(wide, np.full(3000, 1 / 3000), rng, **kw))
    assert 1000 < n_wide <= 4000
    # Heavier particles get more copies.
    w = np.zeros(500)
    w[:10] = 1.0
    out = kld_resample(two, w / w.sum(), rng, **kw)
    assert set(map(tuple, out)) <= set(map(tuple, two[:10]))

    # Injection: each draw is random with probability random_fraction.
    def marked(n):
        return np.full((n, 3), 99.0)

    out = kld_resample(
        tight, np.full(500, 1 / 500), rng, random_fraction=0.3, random_poses=marked, **kw
    )
    share = np.mean(out[:, 0] == 99.0)
    assert abs(share - 0.3) < 5 * math.sqrt(0.3 * 0.7 / len(out))


def plain_kld_resample(
    poses,
    weights,
    rng,
    *,
    kld_err,
    kld_z,
    min_particles,
    max_particles,
    random_fraction=0.0,
    random_poses=None,
):
    """kld_resample written plainly: every first-pass draw looked up and binned."""
    m = max_particles
    cdf = np.cumsum(weights) / float(weights.sum())
    inject = random_fraction > 0.0 and random_poses is not None
    idx = np.minimum(np.searchsorted(cdf, rng.random(m), side="right"), len(weights) - 1)
    draws = poses[idx]
    if inject:
        is_random = rng.random(m) < random_fraction
        if is_random.any():
            draws[is_random] = random_poses(int(is_random.sum()))
    n = kld_sample_count(bin_keys(draws), kld_err, kld_z, min_particles, max_particles)
    out = poses[systematic_indices(weights, n, float(rng.random()))]
    if inject:
        is_random = rng.random(n) < random_fraction
        if is_random.any():
            out[is_random] = random_poses(int(is_random.sum()))
    return out


def test_kld_resample_bins_only_the_draws_it_needs():
    rng = np.random.default_rng(6)
    tight = np.tile([0.25, 0.25, 0.05], (300, 1)) + rng.normal(0, 0.01, (300, 3))
    two = tight.copy()
    two[::2, 0] += 0.5
    ring = np.column_stack([rng.normal(0, 3, 800), rng.normal(0, 3, 800), rng.uniform(-4, 4, 800)])
    for k, poses in enumerate((tight, two, ring, ring[:50])):
        w = rng.random(len(poses)) ** 4
        w /= w.sum()
        for lo, hi, frac in ((100, 4000, 0.0), (10, 3000, 0.2), (500, 500, 0.0), (300, 200, 0.1)):
            kw = {"kld_err": 0.05, "kld_z": 0.99, "min_particles": lo, "max_particles": hi}
            extra = {
                "random_fraction": frac,
                "random_poses": lambda n: ring[np.arange(n) % 800] + 9,
            }
            want = plain_kld_resample(poses, w, np.random.default_rng(k), **kw, **extra)
            gen = np.random.default_rng(k)
            got = kld_resample(poses, w, gen, **kw, **extra)
            assert np.array_equal(got, want), (k, lo, hi, frac)
            # ... and leaves the generator where the plain version does
            ref = np.random.default_rng(k)
            plain_kld_resample(poses, w, ref, **kw, **extra)
            assert gen.random() == ref.random()


def plain_cluster_stats(poses, weights):
    """cluster_stats written plainly: np.unique of the bins, scipy's components, one
    np.bincount per weighted sum (as navexec had it first)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    w = weights / weights.sum()
    bins = np.empty(poses.shape, dtype=np.int64)
    bins[:, :2] = np.floor(poses[:, :2] / 0.5)
    bins[:, 2] = np.floor(wrap_angle(poses[:, 2]) / math.radians(10.0)).astype(np.int64) % 36
    ubins, inverse = np.unique(bins, axis=0, return_inverse=True)  # rows in key order
    n_bins = len(ubins)
    assert np.array_equal(bin_indices(poses), bins)
    d = ubins[:, None, :] - ubins[None, :, :]
    touch = (np.abs(d[..., :2]) <= 1).all(axis=2) & np.isin(d[..., 2] % 36, (0, 1, 35))
    r, c = np.nonzero(touch)
    graph = coo_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(n_bins, n_bins))
    n, bin_label = connected_components(graph, directed=False)
    labels = bin_label[inverse.reshape(-1)]
    x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
    wx, wy = w * x, w * y
    cols = (w, wx, wy, w * np.cos(th), w * np.sin(th), wx * x, wx * y, wy * y)
    sums = np.stack([np.bincount(labels, weights=v, minlength=n) for v in cols], axis=1)

    def stats(s):
        wt = s[:, 0]
        m = s[:, 1:] / np.where(wt > 0.0, wt, 1.0)[:, None]
        mx, my, mc, ms = m[:, 0], m[:, 1], m[:, 2], m[:, 3]
        mean = np.stack([mx, my, np.arctan2(ms, mc)], axis=1)
        cov = np.zeros((len(wt), 3, 3))
        cov[:, 0, 0] = np.maximum(m[:, 4] - mx * mx, 0.0)
        cov[:, 0, 1] = cov[:, 1, 0] = m[:, 5] - mx * my
        cov[:, 1, 1] = np.maximum(m[:, 6] - my * my, 0.0)
        cov[:, 2, 2] = -2.0 * np.log(np.clip(np.hypot(mc, ms), 1e-300, 1.0))
        return wt, mean, cov

    wt, mean, cov = stats(sums)
    _, gmean, gcov = stats(sums.sum(axis=0, keepdims=True))
    order = np.argsort(-wt, kind="stable")
    counts = np.bincount(labels, minlength=n)
    return wt[order], counts[order], mean[order], cov[order], gmean[0], gcov[0], n_bins


def test_cluster_stats_are_the_plain_computation():
    rng = np.random.default_rng(8)
    clouds = []
    for spread, heading in ((0.01, 0.0), (0.1, PI), (0.3, 1.0), (0.05, -0.02), (2.0, 0.0)):
        n = int(rng.integers(1, 1500))
        clouds.append(
            np.column_stack(
                [
                    rng.normal(1.3, spread, n),
                    rng.normal(-0.7, spread, n),
                    rng.normal(heading, 0.1, n),
                ]
            )
        )
    blobs = [
        np.column_stack(
            [rng.normal(cx, 0.1, 300), rng.normal(cy, 0.1, 300), rng.normal(0.5, 0.05, 300)]
        )
        for cx, cy in ((0, 0), (3, 0), (0, 3))
    ]
    clouds.append(np.vstack(blobs))  # three clusters
    clouds.append(rng.uniform([-40, -40, -PI], [40, 40, PI], (3000, 3)))  # global: sorted bins
    clouds.append(np.zeros((5, 3)))
    edges = [-PI, PI, np.nextafter(PI, 0.0), np.nextafter(-PI, -9.0), 0.0, -1e-18, 3 * PI]
    clouds.append(np.column_stack([rng.normal(0, 0.3, 70), -rng.random(70), rng.choice(edges, 70)]))
    for poses in clouds:
        w = rng.random(len(poses)) ** 3 + 1e-9
        st = cluster_stats(poses, w)
        want = plain_cluster_stats(poses, w)
        got = (st.weights, st.counts, st.means, st.covs, st.mean, st.cov, st.bins)
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))
        trig = np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
        st2 = cluster_stats(poses, w, trig)
        assert np.array_equal(st2.means, st.means) and np.array_equal(st2.cov, st.cov)


def test_label_bins_numbers_clusters_as_scipy_does():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(9)
    for trial in range(120):
        k = int(rng.integers(1, 40 if trial % 2 else 600))
        span = int(rng.integers(1, 12))
        bins = np.column_stack(
            [
                rng.integers(-span, span + 1, k),
                rng.integers(-span, span + 1, k),
                rng.integers(0, 36, k),
            ]
        )
        bins = np.unique(bins, axis=0)
        rng.shuffle(bins)
        d = bins[:, None, :] - bins[None, :, :]
        touch = (np.abs(d[..., :2]) <= 1).all(axis=2) & np.isin(d[..., 2] % 36, (0, 1, 35))
        r, c = np.nonzero(touch)
        n, want = connected_components(coo_matrix((np.ones(len(r)), (r, c))), directed=False)
        labels, got_n = label_bins(bins)
        assert got_n == n and np.array_equal(labels, want), trial


def test_clusters_by_touching_bins():
    bins = np.array([[0, 0, 0], [1, 1, 1], [5, 5, 0], [5, 5, 35], [9, 0, 10]])
    labels, n = label_bins(bins)
    assert n == 3
    assert labels[0] == labels[1]  # diagonal neighbours
    assert labels[2] == labels[3]  # headings 0 and 35 touch across ±π
    assert len({labels[0], labels[2], labels[4]}) == 3


def test_cluster_stats_means_and_covariances():
    rng = np.random.default_rng(5)
    a = np.column_stack(
        [rng.normal(1.0, 0.05, 3000), rng.normal(2.0, 0.08, 3000), wrap(rng.normal(PI, 0.1, 3000))]
    )  # heading around ±π
    b = np.column_stack(
        [rng.normal(6.0, 0.05, 1000), rng.normal(2.0, 0.05, 1000), rng.normal(0.5, 0.05, 1000)]
    )
    poses = np.vstack([a, b])
    w = np.concatenate([np.full(3000, 0.7 / 3000), np.full(1000, 0.3 / 1000)])
    st = cluster_stats(poses, w)
    assert len(st) == 2
    best = st.best
    assert best.weight == pytest.approx(0.7)
    assert best.count == 3000
    assert best.mean[:2] == pytest.approx([1.0, 2.0], abs=0.01)
    assert abs(wrap(best.mean[2] - PI)) < 0.01
    assert math.sqrt(best.cov[0, 0]) == pytest.approx(0.05, rel=0.05)
    assert math.sqrt(best.cov[1, 1]) == pytest.approx(0.08, rel=0.05)
    # θ variance = −2 ln R, R the mean resultant length (≈ σ² for small spreads).
    r = np.hypot(np.cos(a[:, 2]).mean(), np.sin(a[:, 2]).mean())
    assert best.cov[2, 2] == pytest.approx(-2 * math.log(r), rel=1e-6)
    second = st.cluster(1)
    assert second.weight == pytest.approx(0.3)
    assert second.mean == pytest.approx([6.0, 2.0, 0.5], abs=0.01)
    # The whole set's covariance spans both clusters.
    assert st.cov[0, 0] > 4.0
    assert st.bins == len(np.unique(bin_keys(poses)))


# --------------------------------------------------------------------------- the filter


def room_filter(**kw) -> tuple[AmclFilter, RayCaster]:
    grid = box_grid(res=0.05, origin=(0.0, 0.0, 0.0))
    params = AmclParams(
        **{
            "laser_sigma_hit": 0.05,
            "odom_model_type": "diff-corrected",
            "odom_alpha1": 0.01,
            "odom_alpha2": 0.01,
            "odom_alpha3": 0.01,
            "odom_alpha4": 0.01,
            "initial_pose_x": 0.8,
            "initial_pose_y": 0.7,
            "initial_pose_a": 0.2,
            "initial_cov_xx": 0.01,
            "initial_cov_yy": 0.01,
            "initial_cov_aa": 0.01,
            "max_particles": 1000,
            "min_particles": 50,
            **kw,
        }
    )
    return AmclFilter(grid, params, MOUNT, seed=1), RayCaster.from_grid(grid)


def cast_scan(caster: RayCaster, pose: Pose2D, stamp: float = 0.0) -> LaserScan:
    lidar = pose.compose(MOUNT)
    angles = np.linspace(-PI, PI, 360, endpoint=False)
    r = caster.cast((lidar.x, lidar.y), lidar.theta + angles, 12.0)
    return LaserScan(stamp, angles, np.where(np.isfinite(r), r, np.nan))


def test_update_rules_follow_amcl_node():
    f, caster = room_filter()
    truth = Pose2D(0.8, 0.7, 0.2)
    before = f.poses.copy()
    assert f.update(Pose2D(), cast_scan(caster, truth))  # the first scan anchors
    assert np.array_equal(f.poses, before)  # ... weighs, does not move
    assert f.odom_reference == Pose2D()
    assert not f.update(Pose2D(0.15, 0.15, 0.4), cast_scan(caster, truth))  # under thresholds
    assert np.array_equal(f.poses, before)
    # Each odom axis is compared on its own: |dy| > update_min_d alone updates.
    assert f.update(Pose2D(0.0, 0.21, 0.0), cast_scan(caster, truth))
    assert f.resamples == 1  # the 2nd update resamples (resample_interval 2)
    assert not f.update(Pose2D(0.0, 0.3, 0.5), cast_scan(caster, truth))
    assert f.update(Pose2D(0.0, 0.3, 0.55), cast_scan(caster, truth))  # turned > π/6
    assert f.resamples == 1
    f.force_update()
    assert f.update(Pose2D(0.0, 0.3, 0.55), cast_scan(caster, truth))
    assert f.resamples == 2


def test_first_update_moves_particles_by_the_odometry_step():
    f, caster = room_filter(min_particles=1000, resample_interval=10)
    f.update(Pose2D(1.0, 1.0, 0.0), cast_scan(caster, Pose2D(0.8, 0.7, 0.2)))
    before = f.poses.copy()
    f.update(Pose2D(1.3, 1.0, 0.0), cast_scan(caster, Pose2D(1.1, 0.76, 0.2)))
    step = np.hypot(*(f.poses[:, :2] - before[:, :2]).T)
    assert np.median(step) == pytest.approx(0.3, abs=0.01)
    heading = np.arctan2(*(f.poses[:, :2] - before[:, :2]).T[::-1])
    assert np.median(np.abs(wrap(heading - before[:, 2]))) < 0.05  # along their own headings


def test_estimate_and_map_to_odom():
    f, caster = room_filter()
    odom = Pose2D(3.0, -1.0, 1.0)
    f.update(odom, cast_scan(caster, Pose2D(0.8, 0.7, 0.2)))
    est = f.estimate()
    assert est.pose.distance_to(Pose2D(0.8, 0.7, 0.2)) < 0.05
    m2o = f.map_to_odom()
    got = m2o.compose(odom)
    assert got.as_array() == pytest.approx(est.pose.as_array(), abs=1e-9)
    # After an odometry reset the map pose stays, map -> odom moves.
    new_T_old = Pose2D(-3.0, 0.5, -0.4)
    f.reanchor_odom(new_T_old)
    again = f.map_to_odom().compose(new_T_old.compose(odom))
    assert again.as_array() == pytest.approx(est.pose.as_array(), abs=1e-9)


def test_initial_pose_draws_the_given_gaussian():
    f, _ = room_filter(max_particles=20000)
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.005], [0.0, 0.005, 0.03]])
    f.initialise(Pose2D(1.0, 1.5, 0.3), cov)
    assert f.particle_count == 20000
    p = f.poses
    assert p.mean(axis=0) == pytest.approx([1.0, 1.5, 0.3], abs=0.01)
    assert np.cov(p.T) == pytest.approx(cov, abs=0.003)
    assert not f.initialised  # the next scan anchors it to the odometry
    with pytest.raises(InputError, match="positive semi-definite"):
        f.initialise(Pose2D(), np.diag([0.1, -0.1, 0.1]))
    with pytest.raises(InputError, match="3x3"):
        check_covariance(np.eye(2))


def test_global_localisation_spreads_over_free_cells():
    f, _ = room_filter(max_particles=5000)
    f.global_localisation()
    p = f.poses
    cells = f.grid.world_to_cell(p[:, :2])
    assert np.all(f.grid.in_bounds(cells))
    assert np.all(f.grid.data[cells[:, 1], cells[:, 0]] == FREE)
    free = np.argwhere(f.grid.data == FREE)
    covered = len({(int(c), int(r)) for c, r in cells})
    assert covered > 0.9 * (1 - math.exp(-5000 / len(free))) * len(free)
    assert np.hypot(np.cos(p[:, 2]).mean(), np.sin(p[:, 2]).mean()) < 0.05  # any heading


def test_augmented_mcl_injects_when_the_likelihood_drops():
    for reset in (True, False):
        f, caster = room_filter(
            recovery_alpha_slow=0.001,
            recovery_alpha_fast=0.1,
            recovery_reset=reset,
            resample_interval=1,
        )
        truth = Pose2D(0.8, 0.7, 0.2)
        f.update(Pose2D(), cast_scan(caster, truth))
        assert f.w_slow == f.w_fast > 0.0  # both start at the first w_avg
        assert f.random_fraction() == 0.0
        injected = []
        for k in range(1, 4):  # the robot was carried away: scans from elsewhere
            f.update(Pose2D(0.25 * k, 0, 0), cast_scan(caster, Pose2D(1.5, 0.4, -2.0)))
            injected.append(f.last_injected)
        assert injected[0] > 0.0  # w_fast fell below w_slow: random poses drawn
        if reset:
            # ROS: both averages restart after an injection, so while the likelihood
            # stays as low as it is, nothing more is injected.
            assert injected[1:] == [0.0, 0.0]
        else:
            assert all(v > 0.0 for v in injected) and f.w_fast < f.w_slow


def test_selective_resampling_waits_for_uneven_weights():
    f, caster = room_filter()
    f.update(Pose2D(), cast_scan(caster, Pose2D(0.8, 0.7, 0.2)))
    f.reweight(np.zeros(f.particle_count))
    f.resample()
    assert not f.resample(selective=True)  # uniform weights: ESS = N > N/2
    ll = np.zeros(f.particle_count)
    ll[: f.particle_count // 4] = 5.0  # a quarter of the particles much likelier
    f.reweight(ll)
    assert f.effective_sample_size() < 0.5 * f.particle_count
    assert f.resample(selective=True)


def test_scan_frames():
    f, caster = room_filter()
    scan = cast_scan(caster, Pose2D(0.8, 0.7, 0.2))
    with pytest.raises(FrameError, match="camera"):
        f.update(Pose2D(), scan.replace(frame_id="camera"))
    in_base = scan.transformed(MOUNT, "base_link")
    a = f.beams_of(scan).points
    b = f.beams_of(in_base).points  # the same rays, re-sorted by their base_link angle
    assert np.sort(a, axis=0) == pytest.approx(np.sort(b, axis=0))


def test_same_seed_same_run():
    runs = []
    for seed in (7, 7, 8):
        f, caster = room_filter()
        f.rng = np.random.default_rng(seed)
        f.global_localisation()
        for k in range(6):
            pose = Pose2D(0.8 + 0.25 * k, 0.7, 0.2)
            f.update(Pose2D(0.25 * k, 0.0, 0.0), cast_scan(caster, pose))
        runs.append(f.poses.copy())
    assert np.array_equal(runs[0], runs[1])
    assert runs[0].shape != runs[2].shape or not np.array_equal(runs[0], runs[2])


def test_shared_heading_trig_changes_nothing():
    f, caster = room_filter(min_particles=50, max_particles=400)
    f.global_localisation()
    for k in range(8):
        pose = Pose2D(0.8 + 0.25 * k, 0.7, 0.2)
        before = f.poses.copy()
        beams = f.beams_of(cast_scan(caster, pose))
        want_w = f.field.weights(before, beams)
        assert np.array_equal(f.field.weights(before, beams, f._heading_trig()), want_w)
        f.update(Pose2D(0.25 * k, 0.0, 0.0), cast_scan(caster, pose))
        st = cluster_stats(f.poses, f.weights)
        est = f.estimate()
        assert np.array_equal(est.cov, st.best.cov) and np.array_equal(est.set_cov, st.cov)
        assert est.pose == Pose2D(*st.best.mean[:2], float(wrap_angle(st.best.mean[2])))


# --------------------------------------------------------------------------- parameters


def test_params_from_the_robot_profile():
    profile = load_profile(missions.path("robots", "reference.yaml"))
    p = AmclParams.from_section(profile.nav.amcl)
    for key in (
        "odom_model_type",
        "odom_alpha1",
        "odom_alpha3",
        "laser_sigma_hit",
        "kld_err",
        "min_particles",
        "max_particles",
        "update_min_a",
        "laser_max_beams",
    ):
        assert getattr(p, key) == profile.nav.amcl[key], key
    assert p.odom_model_type == "diff-corrected" and p.laser_sigma_hit == 0.045


def test_plain_defaults_are_rosses():
    p = AmclParams()
    for name in (
        "min_particles",
        "max_particles",
        "kld_err",
        "kld_z",
        "update_min_d",
        "update_min_a",
        "resample_interval",
        "recovery_alpha_slow",
        "recovery_alpha_fast",
        "laser_max_beams",
        "laser_z_hit",
        "laser_z_rand",
        "laser_sigma_hit",
        "laser_likelihood_max_dist",
        "odom_model_type",
        "odom_alpha1",
        "initial_cov_xx",
        "initial_cov_aa",
        "selective_resampling",
        "laser_min_range",
    ):
        assert getattr(p, name) == AMCL[name].default, name


def test_bad_params_name_their_key():
    with pytest.raises(ConfigError, match=r"amcl\.laser_model_type.*likelihood_field"):
        AmclParams.from_section({"laser_model_type": "beam"})
    with pytest.raises(ConfigError, match=r"amcl\.odom_model_type"):
        AmclParams(odom_model_type="omni")
    with pytest.raises(ConfigError, match=r"min_particles: must be <= max_particles"):
        AmclParams(min_particles=600, max_particles=500)
    with pytest.raises(ConfigError) as err:
        AmclParams(kld_err=1.5, laser_sigma_hit=0.0, resample_interval=0)
    assert len(err.value.problems) == 3
