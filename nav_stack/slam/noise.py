"""Seeded noisy odometry made from a reference trajectory, for SLAM and AMCL tests.

Public data sets often hold only the corrected trajectory. :func:`noisy_odometry` turns
it back into odometry with the errors wheel odometry has, so that map building and
localisation can be measured against the reference:

1. Take the reference motion between consecutive poses in the robot's frame,
   ``uₖ = refₖ₋₁⁻¹ ∘ refₖ = (dx, dy, dθ)``, with ``d = |(dx, dy)|``.
2. **Drift** (systematic, drawn once per seed): a scale error ``s ~ N(0, scale_sigma)``
   on the distance travelled, a heading drift ``b ~ N(0, drift_sigma)`` rad per metre
   (a wheel-diameter difference turns the robot as it drives), and a turn scale error
   ``q ~ N(0, turn_scale_sigma)`` (a wrong wheel base)::

       dx' = (1 + s) dx,  dy' = (1 + s) dy,  dθ' = (1 + q) dθ + b d

3. **Noise** (per step, independent): ``dx' += N(0, σ_t)``, ``dy' += N(0, σ_t)`` with
   ``σ_t = trans_noise · d + trans_floor``, and ``dθ' += N(0, σ_θ)`` with
   ``σ_θ = rot_noise · |dθ| + rot_per_m · d + rot_floor``.
4. Chain the noisy motions from the first reference pose: ``odom₀ = ref₀``,
   ``odomₖ = odomₖ₋₁ ∘ uₖ'``.

The defaults (:class:`OdometryNoise`) are those of a worn indoor platform: 2 % scale,
0.01 rad/m heading drift, 1 % turn scale, 5 % translational and rotational noise and
0.5°/m of heading noise. One seed always gives the same odometry.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.geometry import compose_arrays, inverse_arrays, wrap_angle


@dataclass(frozen=True)
class OdometryNoise:
    """Parameters of :func:`noisy_odometry` (see the module docstring). Units: metres,
    radians; ``*_sigma`` and ``*_noise`` are fractions unless named per metre."""

    scale_sigma: float = 0.02
    drift_sigma: float = 0.01
    turn_scale_sigma: float = 0.02
    trans_noise: float = 0.02
    trans_floor: float = 0.002
    rot_noise: float = 0.02
    rot_per_m: float = 0.0087
    rot_floor: float = 0.001

    def __post_init__(self) -> None:
        bad = [k for k, v in asdict(self).items() if not (np.isfinite(v) and v >= 0)]
        if bad:
            raise ValueError(f"OdometryNoise: {', '.join(bad)} must be finite and >= 0")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class DriftDraw:
    """The systematic errors drawn for one seed."""

    scale: float
    drift_per_m: float
    turn_scale: float


def draw_drift(seed: int, noise: OdometryNoise | None = None) -> DriftDraw:
    """The systematic errors (scale, heading drift per metre, turn scale) of ``seed``."""
    n = noise if noise is not None else OdometryNoise()
    rng = np.random.default_rng([int(seed), 0x0D0])
    s, b, q = rng.standard_normal(3)
    return DriftDraw(float(s * n.scale_sigma), float(b * n.drift_sigma),
                     float(q * n.turn_scale_sigma))


def relative_motions(poses: ArrayLike) -> NDArray[np.float64]:
    """``(N−1, 3)`` motions ``posesₖ₋₁⁻¹ ∘ posesₖ`` in the robot's frame."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    return compose_arrays(inverse_arrays(p[:-1]), p[1:])


def chain(start: ArrayLike, motions: ArrayLike) -> NDArray[np.float64]:
    """Poses from ``start`` by composing ``motions`` one after the other."""
    m = np.asarray(motions, dtype=float).reshape(-1, 3)
    out = np.empty((len(m) + 1, 3))
    out[0] = np.asarray(start, dtype=float).reshape(3)
    # Headings add up; translations are rotated by the heading before each step.
    th = out[0, 2] + np.concatenate([[0.0], np.cumsum(m[:, 2])])
    c, s = np.cos(th[:-1]), np.sin(th[:-1])
    out[1:, 0] = out[0, 0] + np.cumsum(c * m[:, 0] - s * m[:, 1])
    out[1:, 1] = out[0, 1] + np.cumsum(s * m[:, 0] + c * m[:, 1])
    out[:, 2] = wrap_angle(th)
    return out


def noisy_odometry(
    reference: ArrayLike, seed: int, noise: OdometryNoise | None = None
) -> NDArray[np.float64]:
    """``(N, 3)`` odometry poses: ``reference`` with drift and noise (module docstring)."""
    ref = np.asarray(reference, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(ref)):
        raise ValueError("noisy_odometry: the reference poses must be finite")
    if len(ref) < 2:
        return ref.copy()
    n = noise if noise is not None else OdometryNoise()
    drift = draw_drift(seed, n)
    u = relative_motions(ref)
    d = np.hypot(u[:, 0], u[:, 1])
    rng = np.random.default_rng([int(seed), 0x0D1])
    z = rng.standard_normal((len(u), 3))
    sig_t = n.trans_noise * d + n.trans_floor
    sig_r = n.rot_noise * np.abs(u[:, 2]) + n.rot_per_m * d + n.rot_floor
    v = np.empty_like(u)
    v[:, 0] = (1.0 + drift.scale) * u[:, 0] + sig_t * z[:, 0]
    v[:, 1] = (1.0 + drift.scale) * u[:, 1] + sig_t * z[:, 1]
    v[:, 2] = (1.0 + drift.turn_scale) * u[:, 2] + drift.drift_per_m * d + sig_r * z[:, 2]
    return chain(ref[0], v)
