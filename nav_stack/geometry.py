"""Planar rigid-body geometry: SE(2) poses, angle wrapping and quaternions.

A pose ``a_T_b`` is frame ``b`` expressed in frame ``a``: a point ``p_b`` in ``b`` is
``a_T_b * p_b`` in ``a``, and poses chain as ``a_T_c = a_T_b @ b_T_c``. Frames follow
REP-103 (x forward, y left, counter-clockwise positive).

The scalar :class:`Pose2D` is for readable code; the ``*_arrays`` functions do the
same maths on ``(N, 3)`` arrays of ``[x, y, theta]`` for particles and trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

TWO_PI = 2.0 * math.pi


def wrap_angle(a: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angles to [-pi, pi); works on scalars and arrays."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, TWO_PI) - math.pi
    return float(w) if np.ndim(w) == 0 else w


def _wrap(a: float) -> float:
    """Scalar wrap to [-pi, pi) without numpy overhead."""
    w = math.fmod(a + math.pi, TWO_PI)
    if w < 0.0:
        w += TWO_PI
    return w - math.pi


def angle_diff(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64] | float:
    """Shortest signed angle ``a - b``, in [-pi, pi)."""
    return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def quaternion_to_rpy(q_xyzw: Sequence[float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw (ZYX Euler angles) of a quaternion given as (x, y, z, w)."""
    x, y, z, w = _unit_quaternion(q_xyzw)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sinp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_to_yaw(q_xyzw: Sequence[float], max_tilt: float = 1e-6) -> float:
    """Heading of a quaternion (x, y, z, w) that rotates about z only.

    A 2-D stack cannot represent a tilted mount, so a quaternion whose rotation
    axis is not vertical (tilt above ``max_tilt`` radians) is rejected. An upside-
    down sensor whose two flips cancel, like the LD06 mount (0, 0, 1, 0), is a pure
    yaw of pi and passes.
    """
    x, y, z, w = _unit_quaternion(q_xyzw)
    # The rotation axis is vertical iff the rotated z axis is still +z.
    zz = 1.0 - 2.0 * (x * x + y * y)
    tilt = math.acos(max(-1.0, min(1.0, zz)))
    if tilt > max_tilt:
        raise ValueError(
            f"quaternion {tuple(q_xyzw)} tilts the z axis by {math.degrees(tilt):.3f} deg; "
            "only rotations about z can be used in 2-D"
        )
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def _unit_quaternion(q: Sequence[float]) -> tuple[float, float, float, float]:
    if len(q) != 4:
        raise ValueError(f"a quaternion needs 4 numbers (x, y, z, w), got {len(q)}")
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {tuple(q)} has no direction (norm {n})")
    return x / n, y / n, z / n, w / n


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A rigid transform in the plane: translation (x, y) and rotation theta."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    @classmethod
    def from_array(cls, a: ArrayLike) -> Pose2D:
        """From ``[x, y, theta]``."""
        x, y, th = np.asarray(a, dtype=float).reshape(3)
        return cls(float(x), float(y), float(th))

    @classmethod
    def from_matrix(cls, m: ArrayLike) -> Pose2D:
        """From a 3x3 homogeneous matrix."""
        m = np.asarray(m, dtype=float)
        return cls(float(m[0, 2]), float(m[1, 2]), math.atan2(m[1, 0], m[0, 0]))

    def as_array(self) -> NDArray[np.float64]:
        """``[x, y, theta]``."""
        return np.array([self.x, self.y, self.theta])

    def as_matrix(self) -> NDArray[np.float64]:
        """3x3 homogeneous matrix."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])

    def normalized(self) -> Pose2D:
        """The same pose with theta wrapped to [-pi, pi)."""
        return Pose2D(self.x, self.y, _wrap(self.theta))

    def compose(self, other: Pose2D) -> Pose2D:
        """``self @ other``: apply ``other`` in this pose's frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            _wrap(self.theta + other.theta),
        )

    __matmul__ = compose

    def inverse(self) -> Pose2D:
        """The transform back: ``p.inverse() @ p`` is the identity."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, _wrap(-self.theta))

    def between(self, other: Pose2D) -> Pose2D:
        """``self⁻¹ @ other``: where ``other`` is, seen from this pose."""
        return self.inverse().compose(other)

    def transform_points(self, pts: ArrayLike) -> NDArray[np.float64]:
        """Map ``(..., 2)`` points from this pose's frame into its parent's."""
        p = np.asarray(pts, dtype=float)
        c, s = math.cos(self.theta), math.sin(self.theta)
        out = np.empty(np.broadcast_shapes(p.shape, (2,)))
        out[..., 0] = self.x + c * p[..., 0] - s * p[..., 1]
        out[..., 1] = self.y + s * p[..., 0] + c * p[..., 1]
        return out

    def rotate_vectors(self, vecs: ArrayLike) -> NDArray[np.float64]:
        """Map ``(..., 2)`` directions (velocities, headings) from this pose's frame
        into its parent's: rotated by ``theta``, not moved."""
        return Pose2D(0.0, 0.0, self.theta).transform_points(vecs)

    def distance_to(self, other: Pose2D) -> float:
        """Euclidean distance between the two positions."""
        return math.hypot(other.x - self.x, other.y - self.y)

    def __iter__(self):
        return iter((self.x, self.y, self.theta))


IDENTITY = Pose2D()


def compose_arrays(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Row-wise ``a @ b`` for broadcastable ``(..., 3)`` arrays of poses."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    shape = np.broadcast_shapes(a.shape, b.shape)
    out = np.empty(shape)
    out[..., 0] = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    out[..., 1] = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    out[..., 2] = wrap_angle(a[..., 2] + b[..., 2])
    return out


def inverse_arrays(a: ArrayLike) -> NDArray[np.float64]:
    """Row-wise inverse of ``(..., 3)`` poses."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(a.shape)
    out[..., 0] = -c * a[..., 0] - s * a[..., 1]
    out[..., 1] = s * a[..., 0] - c * a[..., 1]
    out[..., 2] = wrap_angle(-a[..., 2])
    return out


def transform_points_arrays(poses: ArrayLike, pts: ArrayLike) -> NDArray[np.float64]:
    """Points ``(M, 2)`` seen from each of ``(N, 3)`` poses: returns ``(N, M, 2)``."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    c = np.cos(poses[:, 2])[:, None]
    s = np.sin(poses[:, 2])[:, None]
    out = np.empty((poses.shape[0], pts.shape[0], 2))
    out[..., 0] = poses[:, 0:1] + c * pts[None, :, 0] - s * pts[None, :, 1]
    out[..., 1] = poses[:, 1:2] + s * pts[None, :, 0] + c * pts[None, :, 1]
    return out


def interpolate(a: Pose2D, b: Pose2D, f: float) -> Pose2D:
    """Pose a fraction ``f`` of the way from ``a`` to ``b`` (linear position,
    shortest-way heading), as tf interpolates between two stamped transforms."""
    dth = float(angle_diff(b.theta, a.theta))
    return Pose2D(
        a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), float(wrap_angle(a.theta + f * dth))
    )
