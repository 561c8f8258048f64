"""CARMEN log files (plain text or gzip) read into a :class:`~nav_stack.drivelog.DriveLog`.

A CARMEN log is one message per line, fields separated by white space:

* ``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp``
  (the old front-laser format; ``RLASER`` is the same for the rear laser): ``n`` ranges
  in metres, ``x y theta`` the robot's pose as the log's author knew it (in the
  "corrected" logs of the public data sets: the reference trajectory), ``odom_*`` the
  odometry at the scan.
* ``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n
  r1..rn m e1..em laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
  forward_safety side_safety turn_axis timestamp host logger_timestamp`` (the newer
  format, which carries its own angles and range limit).
* ``ODOM x y theta tv rv accel timestamp host logger_timestamp``.
* ``PARAM name value [timestamp host logger_timestamp]``; ``#`` starts a comment line.
  Other messages (``NEFF``, ``SYNC``, ``TRUEPOS``, ``RAWLASER*``...) are counted and
  skipped.

What :func:`read_carmen` makes of it:

* **Angles.** Old-format lasers carry no angles. A SICK front laser covers 180°
  starting at −90° (right) with 1° or 0.5° steps, so the resolution is ``π/(n−1)`` for
  an odd count (181, 361: both ends included) and ``π/n`` for an even one (180, 360:
  −90° .. +89° resp. +89.5°). Measured on the Radish logs with their corrected poses:
  this convention gives the sharpest maps (median point-to-neighbour-scan distance
  15.0 mm on intel against 15.9 mm for 180 steps over the full 180°; a ±0.5° turn of
  all beams is worse for every data set tried). A PARAM ``laser_front_laser_fov``
  overrides the 180°.
* **Mount.** In a corrected log the poses on old-format laser lines are the laser's
  own pose, so ``mount`` is the identity: measured with the corrected poses, moving the
  laser by the logged ``robot_frontlaser_offset`` makes the maps worse (freiburg-101,
  offset −0.04 m: median point distance 15.9 mm against 14.2 mm without). In a raw log
  the laser line carries both the laser's pose and the robot's odometry, so the mount is
  what lies between them, ``odom⁻¹ ∘ laser pose``, when it is the same on every line
  (freiburg-079: 0.04 m behind the robot's centre, its ``robot_frontlaser_offset``).
  The SLAM benchmark's relations are motions of the robot, not of the laser: the
  freiburg-079 SLAM trajectory scores 0.050 m as the laser's poses and 0.037 m moved
  to the robot's centre. With ``mount_from_params=True`` the mount is
  ``robot_frontlaser_offset`` (forward, m), ``robot_frontlaser_side_offset`` and
  ``robot_frontlaser_angular_offset`` (the rear laser's ``robot_rearlaser_*``, looking
  backwards). ``ROBOTLASER`` lines carry both poses, so their mount is
  ``robot_pose⁻¹ ∘ laser_pose`` of the first line. When a PARAM appears more than once
  the first value counts (the corrected logs put their own header in front of the
  original one).
* **No returns.** A SICK reports "nothing" as its largest value (81.83/81.91 m, about
  50–51.25 m or 32.767 m, depending on the unit and its mode), sometimes a few
  centimetres below it. By default (``range_max=None``) readings within 1 % of the
  largest reading of the whole log are no returns: ``range_max`` is 0.99 × that value
  (for ``ROBOTLASER1``: its own ``max_range``).
* **What kind of log.** A *corrected* log is the output of a SLAM run (the Radish
  "corrected" logs are GMapping's): its laser lines' ``x y theta`` are the corrected
  trajectory, their ``odom_*`` fields repeat them, and after every scan an ODOM line
  re-anchors the odometry at that scan's corrected pose. A *raw* log is what the robot
  wrote: the laser lines' poses are its wheel odometry. ``kind="auto"`` calls a log
  corrected when at least :data:`CORRECTED_FRACTION` of its scans have odometry fields
  equal to their poses and an ODOM line right after them re-anchored there; anything
  else is raw. ``kind="corrected"`` / ``"raw"`` say it explicitly.
* **Poses.** ``truth`` = the laser lines' ``x y theta`` in a corrected log, None in a
  raw one (odometry is not ground truth). ``odom``:

  - ``odometry="rebuilt"`` (the default for a corrected log): the raw odometry between
    scans taken from the ODOM lines. The last ODOM line before scan k, seen from the
    anchor after scan k−1, is the raw motion from k−1 to k; chained from the first
    corrected pose. Measured on freiburg-079 against its raw log, the rebuilt
    increments match the raw laser-pose increments to 0.1 mm. When fewer than
    :data:`CORRECTED_FRACTION` of the steps have such an ODOM line (orebro) the
    odometry cannot be rebuilt: the reader falls back to the fields and says so.
  - ``odometry="fields"``: the laser lines' own pose fields: in a raw log (its default)
    the robot's ``odom_*`` fields, the laser placed by the mount above (where the
    lines give no single mount, the laser's ``x y theta`` with the identity mount); in
    a corrected log ``x y theta``, the corrected trajectory itself, so anything scored
    against ``truth`` is circular; ``extras["odometry"]`` says so.

  ``extras["kind"]``, ``extras["odometry"]`` and ``extras["kind_evidence"]`` tell what
  was found; all ODOM lines are kept in ``extras["odom_lines"]`` as ``(stamps, poses)``.
* **Stamps.** The logger timestamp of each scan. ``stamps="auto"`` keeps them unless
  they go backwards or more than half of them repeat the one before (several Radish
  logs print them with 6 digits, as 0 or counting down); then it numbers the scans 0,
  1, 2, ... seconds, noting why in ``extras["stamps"]``. ``"log"`` insists on the
  logged ones, ``"index"`` always numbers. Whatever the scans' stamps, the DriveLog's
  ``log_stamps`` are the lines' ipc timestamps as written (the ones the SLAM
  benchmark's relations name, which may go backwards) and ``extras["logger_stamps"]``
  the logger timestamps.

Every problem raises :class:`~hardware.logs.errors.LogError` with the file and line.

The file is read through :mod:`nav_stack.inputs`: a regular file of at most 1 GiB, a
gzip one at most 1 GiB once decompressed (a gzip bomb is refused as soon as it passes
that), and no line longer than 4 MiB (kinds ``carmen_log`` and ``carmen_line``).
"""

from __future__ import annotations

import gzip
import math
import os
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navexec.hardware.logs.errors import LogError
from navexec.nav_stack.drivelog import DriveLog
from navexec.nav_stack.errors import finite_floats
from navexec.nav_stack.geometry import Pose2D, angle_diff, compose_arrays, inverse_arrays
from navexec.nav_stack.inputs import InputLimitError, open_decompressed, read_line
from navexec.nav_stack.scan import LaserScan
from navexec.nav_stack.slam.noise import chain

#: Laser messages per laser: the old and the new format.
LASER_MESSAGES: dict[str, tuple[str, ...]] = {
    "front": ("FLASER", "ROBOTLASER1"),
    "rear": ("RLASER", "ROBOTLASER2"),
}
STAMP_MODES: tuple[str, ...] = ("auto", "log", "index")
#: What a log may be declared as (``kind``) and where its odometry comes from.
KINDS: tuple[str, ...] = ("auto", "corrected", "raw")
ODOMETRY_SOURCES: tuple[str, ...] = ("auto", "rebuilt", "fields")
#: Fraction of scans that must show a corrected log's signs (module docstring), and of
#: steps that must have an ODOM line, for the odometry to be rebuilt.
CORRECTED_FRACTION = 0.9
#: Readings within this fraction of the log's largest reading count as no return.
NO_RETURN_FRACTION = 0.01


@dataclass
class _LaserLine:
    """One parsed laser message."""

    line: int
    ranges: np.ndarray
    pose: tuple[float, float, float]
    odom: tuple[float, float, float]
    stamp: float
    ipc: float = 0.0
    odom_before: int = -1  # index of the last ODOM line before this scan
    start_angle: float | None = None  # ROBOTLASER1 only
    resolution: float | None = None
    max_range: float | None = None
    laser_pose: tuple[float, float, float] | None = None


@dataclass
class _Parsed:
    """Everything one pass over the file collects."""

    lasers: list[_LaserLine] = field(default_factory=list)
    odom_stamps: list[float] = field(default_factory=list)
    odom_poses: list[tuple[float, float, float]] = field(default_factory=list)
    params: dict[str, str] = field(default_factory=dict)
    counts: Counter = field(default_factory=Counter)
    comments: list[str] = field(default_factory=list)
    lines: int = 0


def _open_lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of a plain or gzip file; gzip is recognised by its magic.

    Bounded by :mod:`nav_stack.inputs` (module docstring): a breach is a LogError naming
    the file, the limit and the line reached.
    """
    try:
        fh = open_decompressed(path, "carmen_log")
    except InputLimitError as exc:
        raise LogError(str(exc)) from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    n = 0
    try:
        with fh:
            while raw := read_line(fh, path, "carmen_line", n + 1):
                n += 1
                yield n, raw.decode("latin-1")
    except InputLimitError as exc:
        where = "" if exc.kind.key == "carmen_line" else f" (at line {n + 1})"
        raise LogError(f"{exc}{where}") from None
    except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
        raise LogError(
            f"{path}: line {n + 1}: the gzip stream is broken or truncated ({exc})"
        ) from None
    except OSError as exc:
        raise LogError(f"{path}: line {n + 1}: cannot read: {exc.strerror or exc}") from None


def _floats(tokens: list[str], where: str, what: str) -> list[float]:
    return finite_floats(tokens, f"{where}: {what}", LogError)


def _count(token: str, where: str, what: str) -> int:
    try:
        n = int(token)
    except ValueError:
        raise LogError(f"{where}: {what} {token!r} is not a whole number") from None
    if n < 0 or n > 100_000:
        raise LogError(f"{where}: {what} {n} is out of range")
    return n


def _parse_old_laser(tok: list[str], where: str) -> _LaserLine:
    """``FLASER n r1..rn x y th ox oy oth ts host lts``."""
    if len(tok) < 2:
        raise LogError(f"{where}: {tok[0]}: no beam count")
    n = _count(tok[1], where, "beam count")
    need = 2 + n + 6 + 3
    if len(tok) < need:
        raise LogError(
            f"{where}: {tok[0]}: {len(tok)} fields, need {need} for {n} beams "
            "(ranges, x y theta, odom x y theta, timestamp host logger_timestamp): "
            "line truncated?"
        )
    ranges = np.array(_floats(tok[2 : 2 + n], where, "ranges"))
    p = _floats(tok[2 + n : 2 + n + 6], where, "poses")
    stamp = _floats([tok[2 + n + 8]], where, "logger timestamp")[0]
    ipc = _floats([tok[2 + n + 6]], where, "timestamp")[0]
    return _LaserLine(0, ranges, (p[0], p[1], p[2]), (p[3], p[4], p[5]), stamp, ipc)


def _parse_robotlaser(tok: list[str], where: str) -> _LaserLine:
    """``ROBOTLASER1 type start fov res max acc rem n r.. m e.. lx ly lth rx ry rth ...``."""
    if len(tok) < 9:
        raise LogError(f"{where}: {tok[0]}: {len(tok)} fields, the header needs 9")
    start, _fov, res, max_range = _floats(tok[2:6], where, "laser settings")
    n = _count(tok[8], where, "beam count")
    k = 9 + n
    if len(tok) <= k:
        raise LogError(f"{where}: {tok[0]}: line ends inside the {n} ranges")
    m = _count(tok[k], where, "remission count")
    k += 1 + m
    need = k + 6 + 5 + 3
    if len(tok) < need:
        raise LogError(f"{where}: {tok[0]}: {len(tok)} fields, need {need}: line truncated?")
    ranges = np.array(_floats(tok[9 : 9 + n], where, "ranges"))
    p = _floats(tok[k : k + 6], where, "poses")
    stamp = _floats([tok[need - 1]], where, "logger timestamp")[0]
    ipc = _floats([tok[need - 3]], where, "timestamp")[0]
    return _LaserLine(
        0,
        ranges,
        (p[3], p[4], p[5]),
        (p[3], p[4], p[5]),
        stamp,
        ipc,
        start_angle=start,
        resolution=res,
        max_range=max_range,
        laser_pose=(p[0], p[1], p[2]),
    )


def _parse(path: Path, messages: tuple[str, ...], max_scans: int | None) -> _Parsed:
    out = _Parsed()
    for n, text in _open_lines(path):
        out.lines = n
        tok = text.split()
        if not tok:
            continue
        kind = tok[0]
        where = f"{path}: line {n}"
        if kind.startswith("#"):
            out.comments.append(text.strip())
            continue
        out.counts[kind] += 1
        if kind in messages:
            if max_scans is not None and len(out.lasers) >= max_scans:
                continue
            parse = _parse_robotlaser if kind.startswith("ROBOTLASER") else _parse_old_laser
            laser = parse(tok, where)
            laser.line = n
            laser.odom_before = len(out.odom_poses) - 1
            out.lasers.append(laser)
        elif kind == "ODOM":
            if len(tok) < 10:
                raise LogError(f"{where}: ODOM: {len(tok)} fields, need 10: line truncated?")
            v = _floats(tok[1:4], where, "ODOM pose")
            out.odom_poses.append((v[0], v[1], v[2]))
            out.odom_stamps.append(_floats([tok[9]], where, "ODOM logger timestamp")[0])
        elif kind == "PARAM":
            if len(tok) < 3:
                raise LogError(f"{where}: PARAM needs a name and a value")
            out.params.setdefault(tok[1], tok[2])  # the first value counts (module doc)
    return out


def _param(params: dict[str, str], name: str, default: float, path: Path) -> float:
    if name not in params:
        return default
    try:
        return float(params[name])
    except ValueError:
        raise LogError(f"{path}: PARAM {name} {params[name]!r} is not a number") from None


def _old_angles(n: int, fov: float) -> np.ndarray:
    """Beam angles of an old-format laser with ``n`` beams over ``fov`` (module doc)."""
    if n == 0:
        return np.zeros(0)
    step = fov / (n - 1) if n % 2 == 1 and n > 1 else fov / n
    return -0.5 * fov + step * np.arange(n)


def _mount(params: dict[str, str], laser: str, path: Path) -> Pose2D:
    pre = "robot_frontlaser" if laser == "front" else "robot_rearlaser"
    fwd = _param(params, f"{pre}_offset", 0.0, path)
    side = _param(params, f"{pre}_side_offset", 0.0, path)
    yaw = _param(params, f"{pre}_angular_offset", 0.0, path)
    if laser == "rear":
        return Pose2D(-fwd, -side, math.pi + yaw).normalized()
    return Pose2D(fwd, side, yaw)


def _stamps(lasers: list[_LaserLine], mode: str, path: Path) -> tuple[np.ndarray, str]:
    logged = np.array([las.stamp for las in lasers], dtype=float)
    step = np.diff(logged) if len(logged) > 1 else np.zeros(0)
    back = np.flatnonzero(step < 0)
    same = int(np.count_nonzero(step == 0))
    if mode == "index" or (mode == "auto" and (len(back) or same > 0.5 * len(step))):
        if mode == "index":
            why = "requested"
        elif len(back):
            why = (f"logged stamps go backwards {len(back)} times, first at line "
                   f"{lasers[back[0] + 1].line}")
        else:
            why = f"{same} of {len(step)} logged stamps repeat the one before"
        return np.arange(len(lasers), dtype=float), f"index (1 s per scan; {why})"
    if len(back):
        raise LogError(
            f"{path}: line {lasers[back[0] + 1].line}: scan timestamp "
            f"{logged[back[0] + 1]} is before the previous one ({logged[back[0]]})"
        )
    return logged, "log"


def _measured_mount(fields: np.ndarray, poses: np.ndarray) -> Pose2D | None:
    """The laser's mount on the robot as a raw log's lines give it, ``odom⁻¹ ∘ laser
    pose`` (the same on every line to 1 mm and 1 mrad), or None where it is not one."""
    m = compose_arrays(inverse_arrays(fields), poses)
    spread = np.abs(m - m[0])
    spread[:, 2] = np.abs(np.asarray(angle_diff(m[:, 2], m[0, 2])))
    if np.any(spread[:, :2] > 1e-3) or np.any(spread[:, 2] > 1e-3):
        return None
    x, y = np.median(m[:, :2], axis=0).round(6)
    return Pose2D(float(x), float(y), round(float(np.median(m[:, 2])), 6))


def _same_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per row: do poses ``a`` and ``b`` (N, 3) agree to the digits a log prints?"""
    tol = 1e-4 + 1e-5 * np.abs(a)
    d = np.abs(a - b)
    d[:, 2] = np.abs(np.asarray(angle_diff(a[:, 2], b[:, 2])))
    return np.all(d <= tol, axis=1)


@dataclass
class _Odometry:
    """What the lines say about the log's kind, and the odometry rebuilt if it can be."""

    fields_equal: int
    anchored: int
    covered: int
    steps: int
    rebuilt: np.ndarray | None

    def corrected(self, scans: int) -> bool:
        return min(self.fields_equal, self.anchored) >= CORRECTED_FRACTION * scans

    def evidence(self, scans: int) -> str:
        return (f"{self.fields_equal} of {scans} scans have odometry fields equal to their "
                f"poses, {self.anchored} are re-anchored by the ODOM line after them, "
                f"{self.covered} of {self.steps} steps have an ODOM line")


def _odometry(lasers: list[_LaserLine], odom_poses: list[tuple[float, float, float]]
              ) -> _Odometry:
    """Corrected-log evidence and the raw odometry rebuilt from the ODOM lines (module
    docstring)."""
    n = len(lasers)
    pose = np.array([las.pose for las in lasers], dtype=float)
    fields = np.array([las.odom for las in lasers], dtype=float)
    op = np.array(odom_poses, dtype=float).reshape(-1, 3)
    before = np.array([las.odom_before for las in lasers], dtype=np.intp)
    after = before + 1  # the ODOM line right after each scan: its anchor, if re-anchored
    limit = np.append(before[1:], len(op) - 1)  # it must come before the next scan
    has = after <= limit
    anchored = np.zeros(n, dtype=bool)
    anchored[has] = _same_pose(op[after[has]], pose[has])
    # Step k-1 -> k: a re-anchored k-1 and an ODOM line after its anchor, before scan k.
    covered = anchored[:-1] & (before[1:] > after[:-1])
    equal = int(_same_pose(fields, pose).sum())
    steps = max(0, n - 1)
    rebuilt = None
    if n and covered.sum() >= CORRECTED_FRACTION * steps:
        u = np.zeros((steps, 3))
        k = np.flatnonzero(covered)
        u[k] = compose_arrays(inverse_arrays(op[after[k]]), op[before[k + 1]])
        rebuilt = chain(pose[0], u)
    return _Odometry(equal, int(anchored.sum()), int(covered.sum()), steps, rebuilt)


def read_carmen(
    path: str | os.PathLike[str],
    *,
    laser: str = "front",
    range_max: float | None = None,
    stamps: str = "auto",
    kind: str = "auto",
    odometry: str = "auto",
    max_scans: int | None = None,
    mount_from_params: bool = False,
) -> DriveLog:
    """Read a CARMEN log (plain or gzip) into a DriveLog (see the module docstring).

    ``laser`` ``"front"`` (FLASER / ROBOTLASER1) or ``"rear"`` (RLASER / ROBOTLASER2);
    ``range_max`` (m) overrides the no-return detection; ``stamps`` one of
    :data:`STAMP_MODES`; ``kind`` one of :data:`KINDS` (is the log corrected or raw?)
    and ``odometry`` one of :data:`ODOMETRY_SOURCES` (module docstring); ``max_scans``
    stops after that many scans (the rest is still checked);
    ``mount_from_params`` places the laser by the log's PARAMs (module docstring).
    """
    p = Path(path)
    if laser not in LASER_MESSAGES:
        raise LogError(f"{p}: laser must be one of {sorted(LASER_MESSAGES)}, got {laser!r}")
    if stamps not in STAMP_MODES:
        raise LogError(f"{p}: stamps must be one of {STAMP_MODES}, got {stamps!r}")
    if kind not in KINDS:
        raise LogError(f"{p}: kind must be one of {KINDS}, got {kind!r}")
    if odometry not in ODOMETRY_SOURCES:
        raise LogError(f"{p}: odometry must be one of {ODOMETRY_SOURCES}, got {odometry!r}")
    if range_max is not None and not (math.isfinite(range_max) and range_max > 0):
        raise LogError(f"{p}: range_max must be a positive number of metres, got {range_max}")
    parsed = _parse(p, LASER_MESSAGES[laser], max_scans)
    return _drivelog(p, parsed, laser, range_max, stamps, kind, odometry, mount_from_params)


def _drivelog(p: Path, parsed: _Parsed, laser: str, range_max: float | None, stamps: str,
              kind: str, odometry: str, mount_from_params: bool) -> DriveLog:
    """The DriveLog of a parsed file (:func:`read_carmen`'s arguments, checked)."""
    lasers = parsed.lasers
    if any(las.start_angle is not None for las in lasers):
        # New logs write each scan twice (ROBOTLASER and the old format): keep the one
        # that carries its own angles.
        lasers = [las for las in lasers if las.start_angle is not None]
    if not lasers:
        raise LogError(
            f"{p}: no {' or '.join(LASER_MESSAGES[laser])} messages in {parsed.lines} lines"
        )
    fov = _param(parsed.params, "laser_front_laser_fov", math.pi, p)
    first = lasers[0]
    poses = np.array([las.pose for las in lasers])
    fields = np.array([las.odom for las in lasers])
    found = _odometry(lasers, parsed.odom_poses)
    is_corrected = found.corrected(len(lasers)) if kind == "auto" else kind == "corrected"
    source = odometry if odometry != "auto" else "rebuilt" if is_corrected else "fields"
    if source == "rebuilt" and found.rebuilt is None:
        if odometry == "rebuilt":
            raise LogError(f"{p}: the raw odometry cannot be rebuilt from the ODOM lines "
                           f"({found.evidence(len(lasers))})")
        source = "fields"
    # The robot's own odometry fields and the laser's mount, where the lines give both.
    robot_fields = first.laser_pose is None and source == "fields" and (
        mount_from_params or not is_corrected)
    if first.laser_pose is not None:
        mount = Pose2D(*first.pose).between(Pose2D(*first.laser_pose)).normalized()
    elif mount_from_params:
        mount = _mount(parsed.params, laser, p)
    elif robot_fields:
        measured = _measured_mount(fields, poses)
        robot_fields = measured is not None
        mount = measured if measured is not None else Pose2D()
    else:
        mount = Pose2D()
    largest = max(float(las.ranges.max()) for las in lasers if las.ranges.size)
    auto_max = (1.0 - NO_RETURN_FRACTION) * largest
    times, stamp_source = _stamps(lasers, stamps, p)
    scans = []
    angle_cache: dict[int, np.ndarray] = {}
    for las, t in zip(lasers, times, strict=True):
        n = las.ranges.size
        if las.start_angle is not None:
            angles = las.start_angle + las.resolution * np.arange(n)
            rmax = range_max if range_max is not None else las.max_range
        else:
            if n not in angle_cache:
                angle_cache[n] = _old_angles(n, fov)
            angles = angle_cache[n]
            rmax = range_max if range_max is not None else auto_max
        if not (rmax and rmax > 0):
            raise LogError(f"{p}: line {las.line}: maximum range {rmax} must be > 0")
        scans.append(
            LaserScan(
                float(t), angles, las.ranges, None, "lidar_frame", 0.0, float(rmax)
            )
        )
    if source == "rebuilt":
        odom = found.rebuilt
        said = (f"rebuilt from the ODOM lines between scans ({found.covered} of "
                f"{found.steps} steps)")
    else:
        odom = fields if robot_fields else poses
        said = "the laser lines' " + ("odom_x odom_y odom_theta (the robot's)" if robot_fields
                                      else "x y theta") + " fields"
        if is_corrected:
            said += (" (they are the corrected poses: anything scored against the truth is "
                     "circular" + ("; the ODOM lines cannot rebuild the raw odometry"
                                   if found.rebuilt is None else "") + ")")
    truth = poses if is_corrected else None
    extras: dict[str, Any] = {
        "format": "carmen",
        "laser_message": sorted({_kind_of(las) for las in lasers}),
        "stamps": stamp_source,
        "kind": "corrected" if is_corrected else "raw",
        "kind_evidence": ("declared" if kind != "auto" else "detected") + ": "
        + found.evidence(len(lasers)),
        "odometry": said,
        "lines": [las.line for las in lasers],
        "logger_stamps": np.array([las.stamp for las in lasers]),
        "params": dict(parsed.params),
        "odom_lines": (np.array(parsed.odom_stamps), np.array(parsed.odom_poses).reshape(-1, 3)),
    }
    try:
        return DriveLog(scans, odom, truth, mount, str(p), extras,
                        log_stamps=np.array([las.ipc for las in lasers]))
    except ValueError as exc:
        raise LogError(f"{p}: {exc}") from None


def _kind_of(las: _LaserLine) -> str:
    return "ROBOTLASER" if las.start_angle is not None else "old-format laser"


def carmen_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a CARMEN log holds, with units in the keys: message counts, what kind of log
    it is and where its odometry and true poses come from, the laser, the time span of
    both timestamps and the length of the drive."""
    p = Path(path)
    parsed = _parse(p, LASER_MESSAGES["front"], None)
    info: dict[str, Any] = {
        "path": str(p),
        "format": "carmen",
        "lines": parsed.lines,
        "messages": dict(sorted(parsed.counts.items())),
        "comments": len(parsed.comments),
        "params": len(parsed.params),
        "scans": len(parsed.lasers),
    }
    if not parsed.lasers:
        return info
    log = _drivelog(p, parsed, "front", None, "auto", "auto", "auto", False)
    lasers = parsed.lasers
    beams = Counter(len(s) for s in log.scans)
    angles = log.scans[0].angles
    ipc, logger = log.log_stamps, log.extras["logger_stamps"]

    def length(poses: np.ndarray) -> float:
        return float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()) if len(poses) > 1 else 0.0

    info.update({
        "kind": log.extras["kind"],
        "kind_evidence": log.extras["kind_evidence"],
        "odometry": log.extras["odometry"],
        "truth": ("the laser lines' x y theta (the corrected trajectory)"
                  if log.truth is not None else "none (a raw log's poses are odometry)"),
        "laser_message": log.extras["laser_message"],
        "beams": {str(k): v for k, v in sorted(beams.items())},
        "fov_deg": round(math.degrees(float(angles[-1] - angles[0])), 3) if len(angles) else 0.0,
        "range_max_m": round(float(log.scans[0].range_max), 3),
        "largest_range_m": float(max(las.ranges.max() for las in lasers if las.ranges.size)),
        "mount_m_rad": [round(v, 6) for v in log.mount.as_array().tolist()],
        "timestamp_first_s": float(ipc[0]),
        "timestamp_last_s": float(ipc[-1]),
        "logger_timestamp_first_s": float(logger[0]),
        "logger_timestamp_last_s": float(logger[-1]),
        "stamps_monotonic": bool(np.all(np.diff(ipc) >= 0)),
        "scan_stamps": log.extras["stamps"],
        "odometry_path_m": round(length(log.odom), 3),
        "extent_m": [round(float(v), 3) for v in np.ptp(log.odom[:, :2], axis=0)],
    })
    if log.truth is not None:
        info["truth_path_m"] = round(length(log.truth), 3)
    return info
