"""Differential-drive kinematics and the PLC's wheel odometry.

``base_link`` is the middle of the driven axle; ``B`` is the wheel base (distance
between the wheel contact points). Everything here is in metres, radians and
seconds: the PLC speaks millimetres, but that conversion belongs to the hardware
edge.

Inverse kinematics (body twist -> wheel speeds), as the PLC does it::

    v_R = v + ω·B/2,        v_L = 2·v − v_R

Forward kinematics (wheel speeds -> body twist)::

    v = (v_R + v_L)/2,      ω = (v_R − v_L)/B

Odometry, every PLC cycle, from the distances δ_R, δ_L the wheels rolled::

    δ_s = (δ_R + δ_L)/2,    δ_θ = (δ_R − δ_L)/B
    θ_{k+1} = θ_k + δ_θ
    d = 2·(δ_s/δ_θ)·sin(δ_θ/2)              (chord of the arc; d = δ_s if δ_θ = 0)
    x_{k+1} = x_k + d·cos θ̄,   y_{k+1} = y_k + d·sin θ̄,   θ̄ = (θ_k + θ_{k+1})/2

A constant-curvature arc's chord points along the mean heading θ̄, so this update
is exact for wheels turning at a constant ratio during the cycle, not a first-order
approximation. ``d = δ_s · sinc½(δ_θ)`` with ``sinc½(x) = sin(x/2)/(x/2)``, which is
evaluated by its Taylor series near 0: straight motion needs no special case and
has no 0/0.

The PLC integrates θ continuously (it is never wrapped), and so do these functions
by default; pass ``wrap=True`` to get θ in [−π, π).

Encoders count integer increments; one increment is ``scaling_factor`` metres of
wheel travel, ``scaling_factor = π·D / increments_per_rev`` for wheel diameter D.
The PLC is configured with 0.015340 mm per increment for the nominal 100 mm wheel,
i.e. 20480 increments per wheel revolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import angle_diff

#: A planar pose ``(x [m], y [m], θ [rad])``.
Pose = tuple[float, float, float]

#: Wheel base from the drawings [m].
NOMINAL_WHEEL_BASE = 0.550
#: Wheel base found by the angular calibration [m].
CALIBRATED_WHEEL_BASE = 0.54538
#: Wheel diameter from the drawings [m].
NOMINAL_WHEEL_DIAMETER = 0.100
#: Wheel diameter found by the linear calibration, approximately [m].
CALIBRATED_WHEEL_DIAMETER = 0.1010
#: Encoder increments per wheel revolution (π·100 mm / 0.015340 mm ≈ 20480).
INCREMENTS_PER_REV = 20480
#: Wheel travel per encoder increment configured in the PLC for the nominal wheel [m].
PLC_SCALING_FACTOR = 0.015340e-3

# Below this |x| the series of sin(x/2)/(x/2) is used; its first omitted term,
# x^6/322560, is then < 1e-23, far under double precision.
_SERIES_LIMIT = 1e-3


def _sinc_half(x: float) -> float:
    """sin(x/2)/(x/2), exact to double precision and equal to 1 at x = 0."""
    if abs(x) < _SERIES_LIMIT:
        x2 = x * x
        return 1.0 - x2 / 24.0 + x2 * x2 / 1920.0
    h = 0.5 * x
    return math.sin(h) / h


def _sinc_half_array(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vectorised :func:`_sinc_half`."""
    small = np.abs(x) < _SERIES_LIMIT
    x2 = x * x
    series = 1.0 - x2 / 24.0 + x2 * x2 / 1920.0
    h = np.where(small, 1.0, 0.5 * x)  # keep the division away from 0
    return np.where(small, series, np.sin(h) / h)


def _wrap(theta: ArrayLike) -> NDArray[np.float64]:
    """Angle(s) wrapped into [−π, π)."""
    return np.mod(np.asarray(theta, dtype=float) + math.pi, 2.0 * math.pi) - math.pi


def _wrap_scalar(theta: float) -> float:
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


def _check_wheel_base(wheel_base: float) -> None:
    if not (math.isfinite(wheel_base) and wheel_base > 0.0):
        raise InputError(f"wheel_base must be a finite number > 0 m, got {wheel_base!r}")


# --- kinematics -----------------------------------------------------------------------


def wheel_speeds(v: ArrayLike, w: ArrayLike, wheel_base: float) -> tuple[ArrayLike, ArrayLike]:
    """Inverse kinematics: wheel speeds ``(v_R, v_L)`` [m/s] for a body twist ``(v, ω)``.

    Floats or numpy arrays (broadcast). Written as the PLC computes it,
    ``v_L = 2·v − v_R``, which equals ``v − ω·B/2``.
    """
    v_r = v + w * (0.5 * wheel_base)
    v_l = 2.0 * v - v_r
    return v_r, v_l


def body_twist(v_r: ArrayLike, v_l: ArrayLike, wheel_base: float) -> tuple[ArrayLike, ArrayLike]:
    """Forward kinematics: body twist ``(v [m/s], ω [rad/s])`` from wheel speeds."""
    return 0.5 * (v_r + v_l), (v_r - v_l) / wheel_base


def reported_velocities(
    v_r: ArrayLike, v_l: ArrayLike, th: ArrayLike, wheel_base: float
) -> tuple[ArrayLike, ArrayLike, ArrayLike]:
    """The velocities the PLC reports: ``(Vxx, Vyy, Vthth)`` in the odometry frame.

    ``v = (v_R + v_L)/2`` from the measured wheel speeds, ``Vxx = v·cos θ``,
    ``Vyy = v·sin θ``, ``Vthth = (v_R − v_L)/B``.
    """
    v, w = body_twist(v_r, v_l, wheel_base)
    return v * np.cos(th), v * np.sin(th), w


# --- odometry -------------------------------------------------------------------------


def odometry_step(
    pose: Pose, d_r: float, d_l: float, wheel_base: float, *, wrap: bool = False
) -> Pose:
    """One PLC odometry cycle: the pose after the wheels rolled ``d_r``, ``d_l`` [m].

    Scalar and cheap (plain :mod:`math`, no checks) so a 10 ms cycle can call it.
    θ̄ is formed as ``θ_k + δ_θ/2``, which equals the PLC's ``(θ_k + θ_{k+1})/2``
    and stays right when ``wrap=True`` wraps the headings.
    """
    x, y, th = pose
    ds = 0.5 * (d_r + d_l)
    dth = (d_r - d_l) / wheel_base
    d = ds * _sinc_half(dth)
    th_mid = th + 0.5 * dth
    th_new = th + dth
    if wrap:
        th_new = _wrap_scalar(th_new)
    return (x + d * math.cos(th_mid), y + d * math.sin(th_mid), th_new)


def integrate_odometry(
    d_r: ArrayLike,
    d_l: ArrayLike,
    wheel_base: float,
    start: Pose = (0.0, 0.0, 0.0),
    *,
    wrap: bool = False,
) -> NDArray[np.float64]:
    """Poses after each of N odometry cycles, vectorised: array ``(N+1, 3)`` of x, y, θ.

    ``d_r``, ``d_l`` are the per-cycle wheel distances [m] (1-D, same length N); row 0
    is ``start``. Same update as :func:`odometry_step`, computed with cumulative sums
    instead of a loop over cycles.
    """
    _check_wheel_base(wheel_base)
    dr = np.asarray(d_r, dtype=float)
    dl = np.asarray(d_l, dtype=float)
    if dr.ndim != 1 or dr.shape != dl.shape:
        raise InputError(
            "integrate_odometry: d_r and d_l must be 1-D arrays of the same length, "
            f"got shapes {dr.shape} and {dl.shape}"
        )
    x0, y0, th0 = (float(c) for c in start)
    ds = 0.5 * (dr + dl)
    dth = (dr - dl) / wheel_base
    th = np.empty(dr.size + 1)
    th[0] = th0
    np.cumsum(dth, out=th[1:])
    th[1:] += th0
    th_mid = th[:-1] + 0.5 * dth
    d = ds * _sinc_half_array(dth)
    poses = np.empty((dr.size + 1, 3))
    poses[0, :2] = x0, y0
    poses[1:, 0] = x0 + np.cumsum(d * np.cos(th_mid))
    poses[1:, 1] = y0 + np.cumsum(d * np.sin(th_mid))
    poses[:, 2] = _wrap(th) if wrap else th
    return poses


def arc_pose(
    v: ArrayLike,
    w: ArrayLike,
    t: ArrayLike,
    start: Pose = (0.0, 0.0, 0.0),
    *,
    wrap: bool = False,
) -> NDArray[np.float64]:
    """Closed-form pose after driving at constant ``(v, ω)`` for ``t`` seconds.

    The exact constant-curvature arc: ``θ = θ₀ + ω·t`` and a chord of length
    ``v·t·sinc½(ω·t)`` along the mean heading ``θ₀ + ω·t/2`` (a straight line when
    ω = 0). ``v``, ``w``, ``t`` broadcast; the result has shape ``(*shape, 3)``.
    """
    v_a, w_a, t_a = np.broadcast_arrays(
        np.asarray(v, dtype=float), np.asarray(w, dtype=float), np.asarray(t, dtype=float)
    )
    x0, y0, th0 = (float(c) for c in start)
    dth = w_a * t_a
    d = v_a * t_a * _sinc_half_array(dth)
    th_mid = th0 + 0.5 * dth
    th = th0 + dth
    return np.stack(
        (x0 + d * np.cos(th_mid), y0 + d * np.sin(th_mid), _wrap(th) if wrap else th),
        axis=-1,
    )


# --- encoders -------------------------------------------------------------------------


def scaling_factor_from_diameter(
    diameter: float, increments_per_rev: int = INCREMENTS_PER_REV
) -> float:
    """Wheel travel per encoder increment, ``π·D / increments_per_rev`` (units of D)."""
    return math.pi * diameter / increments_per_rev


def diameter_from_scaling_factor(
    scaling_factor: float, increments_per_rev: int = INCREMENTS_PER_REV
) -> float:
    """Wheel diameter ``scaling_factor · increments_per_rev / π`` (units of the factor)."""
    return scaling_factor * increments_per_rev / math.pi


def increments_to_distance(increments: ArrayLike, scaling_factor: float) -> ArrayLike:
    """Wheel distance [m] for encoder increments: ``increments · scaling_factor``."""
    out = np.asarray(increments, dtype=float) * scaling_factor
    return float(out) if out.ndim == 0 else out


def distance_to_increments(distances: ArrayLike, scaling_factor: float) -> int | NDArray[np.int64]:
    """Integer encoder increments for a sequence of per-cycle wheel distances [m].

    An encoder cannot count fractions, but it does not lose them either: the count
    after cycle k is the nearest integer (ties to even) to the true travelled
    distance ``S_k / scaling_factor``, and cycle k reports the difference of
    consecutive counts. Rounding each cycle on its own would drift (0.4 increment a
    cycle would read as 0 forever); this way the summed increments are always within
    half an increment of the truth. A scalar distance is simply rounded.
    """
    if not (math.isfinite(scaling_factor) and scaling_factor > 0.0):
        raise InputError(f"scaling_factor must be a finite number > 0, got {scaling_factor!r}")
    d = np.asarray(distances, dtype=float)
    if d.ndim == 0:
        return int(np.rint(d / scaling_factor))
    if d.ndim != 1:
        raise InputError(f"distances must be a scalar or 1-D array, got shape {d.shape}")
    counts = np.rint(np.cumsum(d / scaling_factor)).astype(np.int64)
    return np.diff(counts, prepend=np.int64(0))


@dataclass
class Encoder:
    """A wheel encoder fed one cycle at a time (the simulator's side of the PLC).

    :meth:`step` turns the distance the wheel rolled this cycle into integer
    increments and carries the fraction over to the next cycle, exactly as
    :func:`distance_to_increments` does for a whole array.
    """

    scaling_factor: float
    count: int = 0
    _remainder: float = field(default=0.0, repr=False)

    def __post_init__(self) -> None:
        sf = self.scaling_factor
        if not (math.isfinite(sf) and sf > 0.0):
            raise InputError(f"Encoder scaling_factor must be a finite number > 0, got {sf!r}")

    def step(self, distance: float) -> int:
        """Increments counted while the wheel rolled ``distance`` [m]."""
        r = self._remainder + distance / self.scaling_factor
        inc = round(r)  # nearest, ties to even, like numpy.rint
        self._remainder = r - inc
        self.count += inc
        return inc

    @property
    def distance(self) -> float:
        """Total wheel distance the counted increments stand for [m]."""
        return self.count * self.scaling_factor


class TurnCounter:
    """The angle turned since :meth:`reset`, from odometry headings (either way)."""

    def __init__(self) -> None:
        self.turned = 0.0
        self._last = 0.0

    def reset(self, heading: float) -> None:
        self.turned, self._last = 0.0, heading

    def update(self, heading: float) -> float:
        self.turned += abs(float(angle_diff(heading, self._last)))
        self._last = heading
        return self.turned
