"""SE(2) poses, angle wrapping and quaternions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from navexec.nav_stack.geometry import (
    Pose2D,
    angle_diff,
    compose_arrays,
    interpolate,
    inverse_arrays,
    quaternion_to_rpy,
    quaternion_to_yaw,
    transform_points_arrays,
    wrap_angle,
    yaw_to_quaternion,
)

coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-20, 20, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def close(a: Pose2D, b: Pose2D, tol: float = 1e-9) -> bool:
    return (
        abs(a.x - b.x) < tol and abs(a.y - b.y) < tol and abs(angle_diff(a.theta, b.theta)) < tol
    )


def test_wrap_angle_range_and_values():
    a = np.linspace(-50, 50, 10001)
    w = wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert isinstance(wrap_angle(1.0), float)


def test_compose_known_values():
    a = Pose2D(1.0, 2.0, math.pi / 2)
    b = Pose2D(1.0, 0.0, 0.0)
    # One metre forward when facing +y lands at (1, 3).
    assert close(a @ b, Pose2D(1.0, 3.0, math.pi / 2))
    assert np.allclose(a.transform_points([[1.0, 0.0], [0.0, 1.0]]), [[1.0, 3.0], [0.0, 2.0]])


@given(poses, poses)
def test_compose_matches_matrices(a, b):
    m = a.as_matrix() @ b.as_matrix()
    assert close(a @ b, Pose2D.from_matrix(m), 1e-7)


@given(poses)
def test_inverse_is_identity(a):
    assert close(a.inverse() @ a, Pose2D(), 1e-7)
    assert close(a @ a.inverse(), Pose2D(), 1e-7)


@given(poses, poses)
def test_between(a, b):
    assert close(a @ a.between(b), b.normalized(), 1e-6)


@given(st.lists(st.tuples(coord, coord, angle), min_size=1, max_size=20), poses)
def test_array_versions_match_scalar(rows, p):
    arr = np.array(rows)
    out = compose_arrays(p.as_array(), arr)
    for r, o in zip(rows, out, strict=True):
        assert close(p @ Pose2D(*r), Pose2D(*o), 1e-7)
    inv = inverse_arrays(arr)
    for r, o in zip(rows, inv, strict=True):
        assert close(Pose2D(*r).inverse(), Pose2D(*o), 1e-7)
    pts = arr[:, :2]
    tp = transform_points_arrays(arr[:3], pts)
    for i in range(min(3, len(rows))):
        assert np.allclose(tp[i], Pose2D(*rows[i]).transform_points(pts))


def test_quaternions():
    # The LD06 mount: upside down with 0 deg backwards = a half turn about z.
    assert quaternion_to_yaw((0.0, 0.0, 1.0, 0.0)) == pytest.approx(math.pi)
    for yaw in np.linspace(-3.1, 3.1, 13):
        assert quaternion_to_yaw(yaw_to_quaternion(yaw)) == pytest.approx(yaw)
    # A lidar flipped about x alone is a mirror in 2-D: refused with a reason.
    with pytest.raises(ValueError, match="tilts the z axis"):
        quaternion_to_yaw((1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="4 numbers"):
        quaternion_to_yaw((0.0, 1.0))
    with pytest.raises(ValueError, match="no direction"):
        quaternion_to_yaw((0.0, 0.0, 0.0, 0.0))
    r, p, y = quaternion_to_rpy((math.sin(0.25), 0.0, 0.0, math.cos(0.25)))
    assert (r, p, y) == pytest.approx((0.5, 0.0, 0.0))


def test_interpolate_takes_short_way_round():
    a = Pose2D(0.0, 0.0, math.pi - 0.1)
    b = Pose2D(2.0, 0.0, -math.pi + 0.1)
    m = interpolate(a, b, 0.5)
    assert m.x == pytest.approx(1.0)
    assert abs(angle_diff(m.theta, math.pi)) < 1e-9


def test_rotate_vectors_turns_directions_without_moving_them():
    p = Pose2D(5.0, -2.0, math.pi / 2)
    assert np.allclose(p.rotate_vectors([1.0, 0.0]), [0.0, 1.0])
    v = np.array([[0.3, -0.4], [1.0, 2.0]])
    assert np.allclose(p.rotate_vectors(v), p.transform_points(v) - p.transform_points([0.0, 0.0]))
