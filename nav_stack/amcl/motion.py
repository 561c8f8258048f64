"""AMCL's odometry motion models, vectorised over particles.

Both models are ``sample_motion_model_odometry`` (Probabilistic Robotics, table 5.6)
as ROS amcl implements it (``amcl_odom.cpp``). Between two odometry poses ``old`` and
``new`` (in ``odom``), the step is split into a turn, a straight line and a turn:

    δtrans = √(Δx² + Δy²)
    δrot1  = atan2(Δy, Δx) − θ_old      (0 when δtrans < 0.01 m: a turn in place)
    δrot2  = (θ_new − θ_old) − δrot1

with Δx, Δy taken in ``odom`` and every angle difference wrapped to the shortest
way. A step backwards has δrot1 ≈ ±π; so that it costs as much noise as the same step
forwards, the rotation terms use ñ = min(|δ|, |π − δ|) (with δ wrapped). Each
particle draws its own noisy turn–line–turn and applies it from its own heading:

    δ̂rot1  = δrot1 − ε1,   δ̂trans = δtrans − ε2,   δ̂rot2 = δrot2 − ε3
    x += δ̂trans cos(θ + δ̂rot1),  y += δ̂trans sin(θ + δ̂rot1),  θ += δ̂rot1 + δ̂rot2

with εi ~ N(0, σi²). The two models differ only in σ:

* ``diff-corrected``:
  σ1 = √(α1 ñrot1² + α2 δtrans²), σ2 = √(α3 δtrans² + α4 ñrot1² + α4 ñrot2²),
  σ3 = √(α1 ñrot2² + α2 δtrans²);
* ``diff`` (ROS's original model, kept for old parameter files): the same
  expressions *without* the square roots are passed to the Gaussian as its standard
  deviation, so the α's act on the noise very differently (a variance used as a
  standard deviation). Parameter files tuned for ``diff`` have much larger α's.

ROS leaves θ unwrapped; here every heading is wrapped to [-π, π).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.geometry import Pose2D, wrap_angle

#: Motion models supported, by their ROS ``odom_model_type`` names.
MOTION_MODELS: tuple[str, ...] = ("diff", "diff-corrected")

#: Below this step length (m) δrot1 is taken as 0 (amcl_odom.cpp's threshold).
MIN_BEARING_STEP = 0.01


_TWO_PI = 2.0 * math.pi


def wrap_heading(a: float) -> float:
    """:func:`~nav_stack.geometry.wrap_angle` of one float, the same float, without numpy."""
    if not math.isfinite(a):
        return float(wrap_angle(a))
    w = math.fmod(a + math.pi, _TWO_PI)  # np.mod is fmod, plus 2π where negative
    if w < 0.0:
        w += _TWO_PI
    return w - math.pi


def _angle_diff(a: float, b: float) -> float:
    """Shortest signed ``a - b`` (scalar); the same float as ``wrap_angle(a - b)``."""
    return wrap_heading(a - b)


def wrap_headings(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`~nav_stack.geometry.wrap_angle` of a float64 array, bit for bit, faster.

    ``np.mod(a + π, 2π)`` is ``a + π`` itself when that is already in [0, 2π) (one
    min and one max tell), otherwise ``fmod`` plus 2π where negative, which is how
    numpy computes it. Returns a new array.
    """
    w = a + math.pi
    if w.size and not (w.min() >= 0.0 and w.max() < _TWO_PI):
        np.fmod(w, _TWO_PI, out=w)
        w += (w < 0.0) * _TWO_PI
    w -= math.pi
    return w


class OdometryStep(NamedTuple):
    """One odometry step as turn–line–turn, with the noise terms ñ of the rotations."""

    rot1: float
    trans: float
    rot2: float
    rot1_noise: float
    rot2_noise: float


class MotionSigmas(NamedTuple):
    """Standard deviations of the three noise draws (σ1 of rot1, σ2 of trans, σ3 of rot2)."""

    rot1: float
    trans: float
    rot2: float


def odometry_step(old: Pose2D, new: Pose2D) -> OdometryStep:
    """The turn–line–turn decomposition of the step from ``old`` to ``new`` (both in odom)."""
    dx = new.x - old.x
    dy = new.y - old.y
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < MIN_BEARING_STEP else _angle_diff(math.atan2(dy, dx), old.theta)
    rot2 = _angle_diff(_angle_diff(new.theta, old.theta), rot1)
    n1 = min(abs(_angle_diff(rot1, 0.0)), abs(_angle_diff(rot1, math.pi)))
    n2 = min(abs(_angle_diff(rot2, 0.0)), abs(_angle_diff(rot2, math.pi)))
    return OdometryStep(rot1, trans, rot2, n1, n2)


def motion_sigmas(
    step: OdometryStep, alphas: tuple[float, float, float, float], model: str = "diff-corrected"
) -> MotionSigmas:
    """The noise standard deviations of ``model`` for one step (see the module docstring)."""
    a1, a2, a3, a4 = alphas
    t2 = step.trans * step.trans
    n1 = step.rot1_noise * step.rot1_noise
    n2 = step.rot2_noise * step.rot2_noise
    s1 = a1 * n1 + a2 * t2
    st = a3 * t2 + a4 * n1 + a4 * n2
    s3 = a1 * n2 + a2 * t2
    if model == "diff-corrected":
        return MotionSigmas(math.sqrt(s1), math.sqrt(st), math.sqrt(s3))
    if model == "diff":
        return MotionSigmas(s1, st, s3)
    raise ValueError(f"unknown motion model {model!r}; expected one of {MOTION_MODELS}")


def sample_motion(
    particles: NDArray[np.float64],
    old: Pose2D,
    new: Pose2D,
    alphas: tuple[float, float, float, float],
    rng: np.random.Generator,
    model: str = "diff-corrected",
) -> NDArray[np.float64]:
    """Move every particle ``(N, 3)`` by its own noisy draw of the step ``old`` → ``new``.

    Returns a new ``(N, 3)`` array (headings wrapped). Three standard normal draws per
    particle are taken from ``rng`` in one call, so the same seed gives the same cloud.
    """
    step = odometry_step(old, new)
    sig = motion_sigmas(step, alphas, model)
    n = particles.shape[0]
    eps = rng.standard_normal((3, n))
    # δ̂ = δ − σ ε, computed in place in the rows of eps.
    d = eps
    d *= np.array([[sig.rot1], [sig.trans], [sig.rot2]])
    np.subtract(np.array([[step.rot1], [step.trans], [step.rot2]]), d, out=d)
    turns = wrap_headings(d[::2])  # δ̂rot1, δ̂rot2
    heading, rot2, trans = turns[0], turns[1], d[1]
    heading += particles[:, 2]
    out = np.empty_like(particles)
    np.cos(heading, out=out[:, 0])
    out[:, 0] *= trans
    out[:, 0] += particles[:, 0]
    np.sin(heading, out=out[:, 1])
    out[:, 1] *= trans
    out[:, 1] += particles[:, 1]
    heading += rot2
    out[:, 2] = wrap_headings(heading)
    return out
