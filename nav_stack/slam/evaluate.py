"""Trajectory accuracy: relative pose error as in Kümmerle et al. 2009, and absolute error.

Kümmerle et al., "On measuring the accuracy of SLAM algorithms" (Autonomous Robots,
2009), compare the *relative* displacements ``δᵢⱼ = xᵢ⁻¹ ∘ xⱼ`` of an estimate with those
of the reference, ``δ*ᵢⱼ``, over a set of pose pairs, instead of the poses themselves:
an error made once (a bad turn) then counts once, not at every later pose. Per pair the
error is ``εᵢⱼ = δ*ᵢⱼ⁻¹ ∘ δᵢⱼ``; its translation ``|ε_xy|`` (m) and rotation ``|ε_θ|``
(rad) are reported separately — mean, standard deviation, RMS, max and count — as the
paper's tables do.

The pairs here are at fixed separations (:func:`relative_errors`):

* ``by="index"`` (default): every pair ``(i, i + k)`` for each separation ``k`` (scans);
* ``by="distance"``: for each ``i``, ``j`` is the first pose at least ``k`` metres of
  reference path further on.

:func:`absolute_errors` compares the poses themselves (no alignment: for estimates in
the reference's frame, such as AMCL on a map built from the reference poses).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.geometry import compose_arrays, inverse_arrays, wrap_angle

PAIRINGS: tuple[str, ...] = ("index", "distance")


@dataclass(frozen=True)
class ErrorStats:
    """Statistics of one error series: translation (m) and rotation (rad)."""

    separation: float
    pairs: int
    trans_mean: float
    trans_std: float
    trans_rms: float
    trans_max: float
    rot_mean: float
    rot_std: float
    rot_rms: float
    rot_max: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _stats(sep: float, trans: NDArray[np.float64], rot: NDArray[np.float64]) -> ErrorStats:
    if len(trans) == 0:
        nan = float("nan")
        return ErrorStats(sep, 0, nan, nan, nan, nan, nan, nan, nan, nan)
    return ErrorStats(
        float(sep),
        len(trans),
        float(trans.mean()),
        float(trans.std()),
        float(np.sqrt(np.mean(trans**2))),
        float(trans.max()),
        float(rot.mean()),
        float(rot.std()),
        float(np.sqrt(np.mean(rot**2))),
        float(rot.max()),
    )


def _check(estimate: ArrayLike, reference: ArrayLike) -> tuple[NDArray, NDArray]:
    est = np.asarray(estimate, dtype=float).reshape(-1, 3)
    ref = np.asarray(reference, dtype=float).reshape(-1, 3)
    if est.shape != ref.shape:
        raise ValueError(
            f"trajectories differ in length: estimate {len(est)}, reference {len(ref)} poses"
        )
    if not (np.all(np.isfinite(est)) and np.all(np.isfinite(ref))):
        raise ValueError("trajectories must be finite")
    return est, ref


def pair_errors(
    estimate: ArrayLike, reference: ArrayLike, i: ArrayLike, j: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Translation and rotation errors of the relative motions over pairs ``(i, j)``."""
    est, ref = _check(estimate, reference)
    i = np.asarray(i, dtype=np.intp)
    j = np.asarray(j, dtype=np.intp)
    d_est = compose_arrays(inverse_arrays(est[i]), est[j])
    d_ref = compose_arrays(inverse_arrays(ref[i]), ref[j])
    e = compose_arrays(inverse_arrays(d_ref), d_est)
    return np.hypot(e[:, 0], e[:, 1]), np.abs(wrap_angle(e[:, 2]))


def pairs_at(reference: ArrayLike, separation: float, by: str = "index") -> tuple[NDArray, NDArray]:
    """The pose pairs ``(i, j)`` at one separation (module docstring)."""
    ref = np.asarray(reference, dtype=float).reshape(-1, 3)
    n = len(ref)
    if by == "index":
        k = round(separation)
        if k < 1:
            raise ValueError(f"index separation must be >= 1, got {separation}")
        i = np.arange(max(0, n - k))
        return i, i + k
    if by == "distance":
        if not separation > 0:
            raise ValueError(f"distance separation must be > 0 m, got {separation}")
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref[:, :2], axis=0).T))])
        j = np.searchsorted(s, s + separation, side="left")
        ok = j < n
        return np.flatnonzero(ok), j[ok]
    raise ValueError(f"pairing must be one of {PAIRINGS}, got {by!r}")


def relative_errors(
    estimate: ArrayLike,
    reference: ArrayLike,
    separations: ArrayLike = (1, 10, 100),
    by: str = "index",
) -> list[ErrorStats]:
    """Relative pose error statistics at each separation (module docstring)."""
    est, ref = _check(estimate, reference)
    out = []
    for sep in np.atleast_1d(np.asarray(separations, dtype=float)):
        i, j = pairs_at(ref, float(sep), by)
        t, r = pair_errors(est, ref, i, j)
        out.append(_stats(float(sep), t, r))
    return out


def absolute_errors(
    estimate: ArrayLike, reference: ArrayLike, mask: ArrayLike | None = None
) -> ErrorStats:
    """Pose errors ``|est − ref|`` (position, m; heading, rad) over the poses ``mask``
    selects (all by default); ``separation`` is reported as 0."""
    est, ref = _check(estimate, reference)
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        est, ref = est[m], ref[m]
    t = np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1])
    r = np.abs(wrap_angle(est[:, 2] - ref[:, 2]))
    return _stats(0.0, t, r)
