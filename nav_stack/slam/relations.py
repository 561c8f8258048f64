"""The SLAM benchmark's metric: a trajectory scored against ground-truth relations.

Kümmerle et al., "On measuring the accuracy of SLAM algorithms" (Autonomous Robots,
2009), publish for each benchmark log a set of *relations*: the relative motion
``δ*ᵢⱼ`` of the robot from the scan at time ``tᵢ`` to the scan at ``tⱼ``, in the frame
of the first pose, established by a human-checked scan alignment. A trajectory ``x`` is
scored by the error of its own relative motions over the same pairs,
``εᵢⱼ = δ*ᵢⱼ⁻¹ ∘ (xᵢ⁻¹ ∘ xⱼ)``: per relation the translational error ``|ε_xy|`` (m) and
the rotational error ``|ε_θ|`` (here in degrees), reported as mean, standard deviation
and maximum, and squared (m², deg²) as the paper's tables also give them.

Relations file (what :func:`read_relations` reads): one relation per line,
``t1 t2 x y z roll pitch yaw`` (s, s, m, m, m, rad, rad, rad; z, roll and pitch are
zero for a planar robot and ignored); ``#`` starts a comment. The times are the scans'
timestamps as the log wrote them (in CARMEN logs the ipc timestamp, the third field
from the end of a laser line), so a relation is matched to the trajectory's poses by
equal stamps (within :data:`STAMP_MATCH`, half the 1 µs the files print), never to the
nearest pose.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.errors import InputError, finite_floats
from navexec.nav_stack.geometry import compose_arrays, inverse_arrays, wrap_angle
from navexec.nav_stack.slam.trajectory import read_text

#: Stamps equal within this, s: both files print microseconds.
STAMP_MATCH = 0.5e-6 + 1e-9


@dataclass(frozen=True)
class Relations:
    """``t1``, ``t2`` (N,) and the relative motions ``motion`` (N, 3): x, y (m), yaw."""

    t1: NDArray[np.float64]
    t2: NDArray[np.float64]
    motion: NDArray[np.float64]
    source: str = "<memory>"

    def __len__(self) -> int:
        return len(self.t1)


@dataclass(frozen=True)
class RelationScore:
    """The benchmark metric of one trajectory (module docstring)."""

    relations_total: int
    relations_used: int
    trans_mean_m: float
    trans_std_m: float
    trans_max_m: float
    trans_sq_mean_m2: float
    trans_sq_std_m2: float
    rot_mean_deg: float
    rot_std_deg: float
    rot_max_deg: float
    rot_sq_mean_deg2: float
    rot_sq_std_deg2: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def read_relations(path: str | os.PathLike[str]) -> Relations:
    """The relations of a file (module docstring); InputError naming file and line."""
    src = Path(path)
    text = read_text(src, "relations")
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].split()
        if not body:
            continue
        if len(body) != 8:
            raise InputError(f"{src}: line {n}: expected 8 numbers (t1 t2 x y z roll pitch "
                             f"yaw), got {len(body)}")
        rows.append(finite_floats(body, f"{src}: line {n}"))
    if not rows:
        raise InputError(f"{src}: no relations")
    a = np.array(rows)
    return Relations(a[:, 0], a[:, 1], a[:, [2, 3, 7]], str(src))


def match_stamps(stamps: ArrayLike, wanted: ArrayLike) -> NDArray[np.intp]:
    """Index into ``stamps`` of each ``wanted`` stamp, −1 where none is equal (within
    :data:`STAMP_MATCH`); ``stamps`` may be in any order (the first of equal ones wins)."""
    t = np.asarray(stamps, dtype=float).reshape(-1)
    w = np.asarray(wanted, dtype=float).reshape(-1)
    if len(t) == 0:
        return np.full(len(w), -1, dtype=np.intp)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    k = np.clip(np.searchsorted(ts, w - STAMP_MATCH, side="left"), 0, len(ts) - 1)
    ok = np.abs(ts[k] - w) <= STAMP_MATCH
    return np.where(ok, order[k], -1)


def relation_errors(
    stamps: ArrayLike, poses: ArrayLike, relations: Relations
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Per relation: translational (m) and rotational (rad) error, and whether both its
    times matched a pose (errors are NaN where not)."""
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    i = match_stamps(stamps, relations.t1)
    j = match_stamps(stamps, relations.t2)
    used = (i >= 0) & (j >= 0)
    trans = np.full(len(relations), np.nan)
    rot = np.full(len(relations), np.nan)
    if used.any():
        est = compose_arrays(inverse_arrays(p[i[used]]), p[j[used]])
        e = compose_arrays(inverse_arrays(relations.motion[used]), est)
        trans[used] = np.hypot(e[:, 0], e[:, 1])
        rot[used] = np.abs(wrap_angle(e[:, 2]))
    return trans, rot, used


def score_relations(stamps: ArrayLike, poses: ArrayLike, relations: Relations) -> RelationScore:
    """The benchmark metric of a trajectory (module docstring); NaN statistics when no
    relation matched."""
    trans, rot, used = relation_errors(stamps, poses, relations)
    t = trans[used]
    r = np.degrees(rot[used])
    if len(t) == 0:
        nan = math.nan
        return RelationScore(len(relations), 0, *([nan] * 10))
    return RelationScore(
        len(relations), int(used.sum()),
        float(t.mean()), float(t.std()), float(t.max()),
        float((t**2).mean()), float((t**2).std()),
        float(r.mean()), float(r.std()), float(r.max()),
        float((r**2).mean()), float((r**2).std()),
    )
