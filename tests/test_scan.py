"""LaserScan's range median: numpy's nanmedian of each ray's valid neighbours on its
own surface (within the gate)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navexec.nav_stack.scan import LaserScan, surface_gate


def reference(r: np.ndarray, window: int, min_valid: int,
              gate: float = math.inf) -> np.ndarray:
    """The median of the valid ranges within ``gate`` of its own of the ``window`` rays
    round each ray, wrapping round the turn, where the ray is valid and has
    ``min_valid`` such neighbours (an even window: one ray more before it than
    after)."""
    n, half = len(r), window // 2
    after = window - 1 - half
    out = r.copy()
    for i in range(n):
        if not np.isfinite(r[i]):
            continue
        near = r[[(i + k) % n for k in range(-half, after + 1)]]
        near = near[np.isfinite(near) & (np.abs(near - r[i]) <= gate)]
        if len(near) >= min_valid:
            out[i] = float(np.median(near))
    return out


@pytest.mark.parametrize("window", [2, 3, 4, 5, 6, 7])
@pytest.mark.parametrize("dropout", [0.0, 0.3, 0.8])
@pytest.mark.parametrize("gate", [math.inf, 2.0, 0.19])
def test_median_of_the_valid_neighbours_wrapping_round_the_turn(window, dropout, gate):
    rng = np.random.default_rng(window * 10 + int(dropout * 10))
    n = 450
    r = rng.uniform(0.05, 11.0, n)
    r[rng.random(n) < dropout] = np.nan
    scan = LaserScan(0.0, np.linspace(-math.pi, math.pi, n, endpoint=False), r)
    got = scan.median_filtered(window, min_valid=3, gate=gate).ranges
    np.testing.assert_array_equal(got, reference(r, window, 3, gate))


def test_a_lone_outlier_goes_and_an_edge_keeps_its_range():
    r = np.full(20, 2.0)
    r[5] = 9.0  # one spurious return on a wall
    r[10:] = 1.0  # an object nearer than the wall: two rays in, it keeps its range
    out = LaserScan(0.0, np.linspace(0.0, 1.0, 20), r).median_filtered(5).ranges
    assert out[5] == 2.0
    assert out[12] == 1.0 and out[3] == 2.0


SIGMA = 0.045  # the LD06's range error


def test_with_the_gate_a_noisy_edge_keeps_its_range():
    """A door jamb's face ends at ray 10, the room behind is 3 m off. Without the gate
    the edge ray takes the largest of its three neighbours on the face (about 0.85 σ
    too far, where a turning tail meets the corner); with it, the median of its own
    surface, as far off as the face's other rays."""
    rng = np.random.default_rng(3)
    draws, n = 4000, 20
    true = np.where(np.arange(n) < 10, 3.0, 0.7)
    a = np.linspace(0.0, 0.3, n)
    edge = {"gate": [], "none": []}
    for _ in range(draws):
        scan = LaserScan(0.0, a, true + rng.normal(0.0, SIGMA, n))
        edge["gate"].append(scan.median_filtered(5, gate=surface_gate(SIGMA)).ranges[10])
        edge["none"].append(scan.median_filtered(5).ranges[10])
    assert abs(np.mean(edge["gate"]) - 0.7) < 0.004
    assert np.mean(edge["none"]) - 0.7 > 0.8 * SIGMA


def test_with_the_gate_an_object_two_rays_wide_stays():
    """A table leg two rays wide in front of a wall: the plain median of five replaces
    both its rays by the wall's range (it needs three); with the gate, a ray with too
    few neighbours on its surface keeps its range, and the wall's rays theirs."""
    r = np.full(20, 2.0)
    r[8:10] = 0.8
    scan = LaserScan(0.0, np.linspace(0.0, 0.3, 20), r)
    assert np.all(scan.median_filtered(5).ranges[8:10] == 2.0)
    gated = scan.median_filtered(5, gate=surface_gate(SIGMA)).ranges
    np.testing.assert_array_equal(gated, r)


def test_the_gate_is_three_sigma_of_two_returns_difference():
    assert surface_gate(0.045) == pytest.approx(3 * math.sqrt(2) * 0.045)
    for bad in (-0.01, math.nan):
        with pytest.raises(ValueError, match="range_noise"):
            surface_gate(bad)
    scan = LaserScan(0.0, np.linspace(0.0, 0.3, 20), np.full(20, 1.0))
    with pytest.raises(ValueError, match="gate"):
        scan.median_filtered(5, gate=-1.0)


def test_points_are_the_valid_returns_through_the_pose_bit_for_bit():
    """points() and points_in() (one compiled pass, cos/sin kept per scan) give what
    the numpy formula and Pose2D.transform_points give, and a filtered copy too."""
    from navexec.nav_stack.geometry import Pose2D

    rng = np.random.default_rng(7)
    n = 450
    a = np.sort(rng.uniform(-math.pi, math.pi, n))
    r = rng.uniform(0.0, 13.0, n)
    r[rng.random(n) < 0.2] = np.nan
    r[:3] = [np.inf, -1.0, 0.01]  # not returns: infinite, negative, below range_min
    scan = LaserScan(0.0, a, r, origin=(0.0958, -0.01))
    keep = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
    expected = np.stack([0.0958 + r[keep] * np.cos(a[keep]),
                         -0.01 + r[keep] * np.sin(a[keep])], axis=1)
    np.testing.assert_array_equal(scan.points(), expected)
    pose = Pose2D(1.5, -2.0, 2.9)
    np.testing.assert_array_equal(scan.points_in(pose), pose.transform_points(expected))
    filtered = scan.median_filtered(5)
    np.testing.assert_array_equal(
        filtered.points_in(pose),
        pose.transform_points(LaserScan(0.0, a, filtered.ranges,
                                        origin=scan.origin).points()),
    )
    assert LaserScan(0.0, a, np.full(n, np.nan)).points().shape == (0, 2)


def test_the_median_over_earlier_scans_matches_the_reference_on_their_stack():
    """With history the window takes every row's returns on the same rays: the
    reference on each ray's pooled neighbours, gated by the newest range."""
    rng = np.random.default_rng(7)
    n, gate = 200, 0.19
    a = np.linspace(-math.pi, math.pi, n, endpoint=False)
    rows = rng.uniform(0.5, 3.0, (3, n))
    rows[rng.random((3, n)) < 0.2] = np.nan
    got = LaserScan(0.0, a, rows[0]).median_filtered(5, 3, gate, history=rows[1:]).ranges
    for i in range(n):
        if not np.isfinite(rows[0, i]):
            assert np.isnan(got[i])
            continue
        near = rows[:, [(i + k) % n for k in range(-2, 3)]].ravel()
        near = near[np.isfinite(near) & (np.abs(near - rows[0, i]) <= gate)]
        assert got[i] == (float(np.median(near)) if len(near) >= 3 else rows[0, i])


def test_three_scans_place_a_standing_wall_better_than_one():
    """Five rays of three scans: the wall's σ about 0.32 σ, against 0.54 σ from one."""
    rng = np.random.default_rng(3)
    a = np.linspace(-0.3, 0.3, 61)
    true = 1.0 / np.cos(a)
    one, three = [], []
    for _ in range(200):
        rows = true + rng.normal(0.0, SIGMA, (3, len(a)))
        scan = LaserScan(0.0, a, rows[0])
        gate = surface_gate(SIGMA)
        one.append(scan.median_filtered(5, gate=gate).ranges[5:-5] - true[5:-5])
        three.append(scan.median_filtered(5, gate=gate, history=rows[1:]).ranges[5:-5]
                     - true[5:-5])
    s1, s3 = np.std(one), np.std(three)
    assert s1 == pytest.approx(0.54 * SIGMA, rel=0.15)
    assert s3 == pytest.approx(0.32 * SIGMA, rel=0.15)
    assert abs(np.mean(three)) < 0.05 * SIGMA


def test_a_history_row_of_another_length_is_refused():
    scan = LaserScan(0.0, np.linspace(0.0, 1.0, 20), np.ones(20))
    with pytest.raises(ValueError, match=r"history\[0\] has shape \(19,\)"):
        scan.median_filtered(5, history=[np.ones(19)])


def test_points_go_to_the_nearest_ray_and_the_nearest_point_wins():
    a = np.linspace(-1.0, 1.0, 21)  # 0.1 rad apart
    scan = LaserScan(0.0, a, np.full(21, 2.0), origin=(0.5, 0.0))
    # the scan's own points come back on their own rays
    np.testing.assert_allclose(scan.rays_of(scan.points()), scan.ranges)
    pts = np.array([[0.5 + 1.0 * math.cos(0.34), 1.0 * math.sin(0.34)],  # ray 13 (0.3)
                    [0.5 + 1.5 * math.cos(0.26), 1.5 * math.sin(0.26)],  # ray 13 too
                    [0.5 + 1.0 * math.cos(1.3), 1.0 * math.sin(1.3)],  # beyond the fan
                    [0.5 - 1.0, 0.0]])  # behind: a full turn away from every ray
    got = scan.rays_of(pts)
    assert got[13] == pytest.approx(1.0)
    assert np.isnan(np.delete(got, 13)).all()


def test_rays_of_a_full_turn_wraps_round():
    n = 360
    a = np.linspace(-math.pi, math.pi, n, endpoint=False)
    scan = LaserScan(0.0, a, np.ones(n))
    just_under_pi = math.pi - 0.2 * (2 * math.pi / n)  # nearest ray: -pi, index 0
    got = scan.rays_of([[2.0 * math.cos(just_under_pi), 2.0 * math.sin(just_under_pi)]])
    assert got[0] == pytest.approx(2.0) and np.isnan(got[1:]).all()


def rays_reference(scan: LaserScan, p: np.ndarray) -> np.ndarray:
    """rays_of in numpy: nearest ray by bearing (ties to the lower), within half the
    mean spacing, the nearest range per ray."""
    a, n = scan.angles, len(scan)
    out = np.full(n, np.nan)
    dx, dy = p[:, 0] - scan.origin[0], p[:, 1] - scan.origin[1]
    bearing, rng = np.arctan2(dy, dx), np.hypot(dx, dy)
    diff = np.abs((a[None, :] - bearing[:, None] + math.pi) % (2 * math.pi) - math.pi)
    ray = np.argmin(diff, axis=1)
    keep = diff[np.arange(len(p)), ray] <= 0.5 * (a[-1] - a[0]) / (n - 1)
    np.fmin.at(out, ray[keep], rng[keep])
    return out


@pytest.mark.parametrize("full_turn", [True, False])
def test_rays_of_matches_a_numpy_reference(full_turn):
    rng = np.random.default_rng(11)
    n = 450 if full_turn else 100
    a = (np.linspace(-math.pi, math.pi, n, endpoint=False) if full_turn
         else np.linspace(-0.5, 0.5, n))
    scan = LaserScan(0.0, a, np.ones(n), origin=(0.1, -0.05))
    p = rng.uniform(-4.0, 4.0, (2000, 2))
    np.testing.assert_array_equal(scan.rays_of(p), rays_reference(scan, p))
