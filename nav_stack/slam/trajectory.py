"""Trajectory files: one 2-D pose per line, ``t x y theta`` (TUM-style, planar).

Format (what :func:`write_trajectory` writes and :func:`read_trajectory` reads)::

    # navexec trajectory: t x y theta (s, m, m, rad), map_T_base_link
    0.000000 1.250000 -0.300000 0.015000
    1.000000 2.240000 -0.310000 0.021000

* one pose per line: stamp (s), x, y (m), heading (rad), separated by white space or
  commas; ``#`` starts a comment, blank lines are skipped; a fifth number is a second
  stamp (s), read and ignored: for CARMEN logs ``t`` is the scan's ipc timestamp (the
  one the SLAM benchmark's relations name) and the fifth the logger's;
* stamps are kept as written, also when they go backwards;
* a line of exactly 8 numbers is read as TUM's 3-D ``t x y z qx qy qz qw``, so
  trajectories from other tools can be compared too (z ignored, the heading from the
  quaternion, which must be a turn about z).

Two trajectories are paired (:func:`associate`) pose by pose when they have the same
length, otherwise by stamp (each estimate pose with the reference pose nearest in time,
within ``max_dt``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.errors import InputError, finite_floats
from navexec.nav_stack.geometry import quaternion_to_yaw
from navexec.nav_stack.inputs import read_input_text

HEADER = "# navexec trajectory: t x y theta (s, m, m, rad), map_T_base_link"
HEADER_5 = ("# navexec trajectory: t x y theta logger_t (s, m, m, rad, s), map_T_base_link; "
            "t the log's (ipc) timestamp")


def write_trajectory(
    path: str | os.PathLike[str], stamps: ArrayLike, poses: ArrayLike, comment: str = "",
    second_stamps: ArrayLike | None = None,
) -> Path:
    """Write ``(N,)`` stamps and ``(N, 3)`` poses (and, given, a fifth column of
    ``second_stamps``); returns the path."""
    t = np.asarray(stamps, dtype=float).reshape(-1)
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(t) != len(p):
        raise ValueError(f"write_trajectory: {len(t)} stamps but {len(p)} poses")
    columns = [t[:, None], p]
    header = HEADER
    if second_stamps is not None:
        t2 = np.asarray(second_stamps, dtype=float).reshape(-1)
        if len(t2) != len(p):
            raise ValueError(f"write_trajectory: {len(t2)} second stamps but {len(p)} poses")
        columns.append(t2[:, None])
        header = HEADER_5
    out = Path(path)
    lines = [header]
    lines += [f"# {c}" for c in comment.splitlines() if c.strip()]
    body = np.hstack(columns)
    lines += [" ".join(f"{v:.6f}" for v in row) for row in body]
    try:
        out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{out}: cannot write: {exc.strerror or exc}") from None
    return out


def read_text(src: Path, kind: str) -> str:
    """The text of a bounded input file (:mod:`nav_stack.inputs` ``kind``); every
    problem an InputError naming the file."""
    try:
        return read_input_text(src, kind)
    except FileNotFoundError:
        raise InputError(f"{src}: file not found") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{src}: not a text file (bad byte at offset {exc.start})") from None
    except OSError as exc:
        raise InputError(f"{src}: cannot read: {exc.strerror or exc}") from None


def read_trajectory(path: str | os.PathLike[str]) -> tuple[NDArray[np.float64],
                                                            NDArray[np.float64]]:
    """``(stamps (N,), poses (N, 3))`` from a trajectory file (module docstring).

    The file must be a regular file of at most 64 MiB (:mod:`nav_stack.inputs`, kind
    ``trajectory``); a breach is an InputError naming the file, the kind and the limit.
    """
    src = Path(path)
    text = read_text(src, "trajectory")
    stamps, poses = [], []
    for n, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].replace(",", " ").split()
        if not body:
            continue
        v = finite_floats(body, f"{src}: line {n}")
        if len(v) in (4, 5):
            stamps.append(v[0])
            poses.append(v[1:4])
        elif len(v) == 8:
            try:
                yaw = quaternion_to_yaw(v[4:8])
            except ValueError as exc:
                raise InputError(f"{src}: line {n}: {exc}") from None
            stamps.append(v[0])
            poses.append([v[1], v[2], yaw])
        else:
            raise InputError(
                f"{src}: line {n}: expected 4 numbers (t x y theta), 5 (and a second stamp) "
                f"or 8 (TUM t x y z qx qy qz qw), got {len(v)}"
            )
    if not poses:
        raise InputError(f"{src}: no poses")
    return np.array(stamps), np.array(poses)


def associate(
    est_t: ArrayLike, est: ArrayLike, ref_t: ArrayLike, ref: ArrayLike, max_dt: float = 0.02
) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
    """Paired ``(estimate, reference)`` poses and how they were paired (module doc)."""
    e = np.asarray(est, dtype=float).reshape(-1, 3)
    r = np.asarray(ref, dtype=float).reshape(-1, 3)
    if len(e) == len(r):
        return e, r, "by index"
    et = np.asarray(est_t, dtype=float).reshape(-1)
    rt = np.asarray(ref_t, dtype=float).reshape(-1)
    if len(rt) < 2 or np.any(np.diff(rt) <= 0):
        raise InputError(
            f"cannot pair {len(e)} with {len(r)} poses: the reference stamps must increase "
            "(or give trajectories of the same length)"
        )
    k = np.clip(np.searchsorted(rt, et), 1, len(rt) - 1)
    nearer = np.where(np.abs(rt[k - 1] - et) <= np.abs(rt[k] - et), k - 1, k)
    ok = np.abs(rt[nearer] - et) <= max_dt
    if np.count_nonzero(ok) < 2:
        raise InputError(
            f"only {int(np.count_nonzero(ok))} of {len(e)} estimate poses have a reference "
            f"pose within {max_dt} s"
        )
    return e[ok], r[nearer[ok]], f"by stamp (within {max_dt} s; {int(ok.sum())} pairs)"


def align_rigid(src: ArrayLike, dst: ArrayLike) -> NDArray[np.float64]:
    """The rigid transform ``[x, y, θ]`` that best maps points ``src`` (N, 2) onto
    ``dst`` (N, 2) in least squares (Umeyama / Kabsch in the plane, no scale)."""
    a = np.asarray(src, dtype=float).reshape(-1, 2)
    b = np.asarray(dst, dtype=float).reshape(-1, 2)
    if len(a) != len(b) or len(a) < 2:
        raise InputError(f"align_rigid: need two matching point sets of >= 2, got {len(a)}, "
                         f"{len(b)}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (a - ca).T @ (b - cb)
    th = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(th), math.sin(th)
    t = cb - np.array([c * ca[0] - s * ca[1], s * ca[0] + c * ca[1]])
    return np.array([t[0], t[1], th])
