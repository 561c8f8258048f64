"""``navexec map``: build, clean, evaluate and inspect ROS map_server maps.

Sub-commands (``navexec map <sub>``), each added by one function in
:data:`SUBCOMMANDS`:

* ``info MAP.yaml [--json]``: size, resolution, origin and cell counts of a map.
* ``build INPUT --out MAP.yaml [--resolution R] [--poses truth|odometry|slam]
  [--image pgm|png] [--noisy-odometry SEED] [--trajectory PATH] [--rrd PATH]``: a map
  from a recording (any log :func:`hardware.logs.read_log` reads): log-odds occupancy
  of the scans at the recorded true / corrected poses, at the odometry poses, or at the
  poses 2-D graph SLAM (:mod:`nav_stack.slam`) finds, saved with a PGM (default) or an
  8-bit grayscale PNG image. Progress goes to standard error; when the log holds true
  poses the relative pose error of the poses used is printed too.
* ``clean MAP.yaml [--out OUT.yaml] [--min-speck N] [--erase POLYGONS.yaml]``:
  isolated occupied specks set free, polygons overwritten (:mod:`nav_stack.slam.clean`).
* ``eval ESTIMATE REFERENCE [--separations K ...] [--by index|distance] [--json]``:
  relative pose error (Kümmerle et al. 2009) of one trajectory against another. Each is
  a trajectory file (``t x y theta`` per line, :mod:`nav_stack.slam.trajectory`) or a
  recording: as the estimate its odometry (``--noisy-odometry SEED``: made noisy from
  its true poses first), as the reference its true poses. An estimate equal to the
  reference pose for pose is reported as circular.
* ``eval ESTIMATE --relations FILE [--json]``: the same metric over a benchmark's
  ground-truth relations (:mod:`nav_stack.slam.relations`), matched to the estimate's
  stamps exactly (a recording's: the stamps its log wrote).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.maps import load_map, read_map_yaml, save_map
from navexec.nav_stack.outputs import check_output_path, write_atomic

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def map_info(yaml_path: str) -> dict[str, Any]:
    """Summary of a map for ``map info``: size, resolution, origin, thresholds, counts."""
    meta = read_map_yaml(yaml_path)
    grid = load_map(meta)
    counts = grid.counts()
    return {
        "map": str(meta.yaml_path),
        "image": str(meta.image),
        "mode": meta.mode,
        "width": grid.width,
        "height": grid.height,
        "resolution": grid.resolution,
        "origin": list(grid.origin),
        "size_m": [round(grid.width * grid.resolution, 9), round(grid.height * grid.resolution, 9)],
        "negate": int(meta.negate),
        "occupied_thresh": meta.occupied_thresh,
        "free_thresh": meta.free_thresh,
        "free": counts["free"],
        "occupied": counts["occupied"],
        "unknown": counts["unknown"],
        "other": counts["other"],
    }


def _format_info(info: dict[str, Any]) -> str:
    total = info["width"] * info["height"]

    def count(key: str) -> str:
        return f"{info[key]:>10d}  ({100.0 * info[key] / total:5.1f} %)"

    x, y, yaw = info["origin"]
    w_m, h_m = info["size_m"]
    rows = [
        ("map", info["map"]),
        ("image", info["image"]),
        ("mode", info["mode"] + (" (negated)" if info["negate"] else "")),
        ("width", f"{info['width']} cells ({w_m:g} m)"),
        ("height", f"{info['height']} cells ({h_m:g} m)"),
        ("resolution", f"{info['resolution']:g} m/cell"),
        ("origin", f"x {x:g} m, y {y:g} m, yaw {yaw:g} rad"),
        ("thresholds", f"free < {info['free_thresh']:g}, occupied > {info['occupied_thresh']:g}"),
        ("free", count("free")),
        ("occupied", count("occupied")),
        ("unknown", count("unknown")),
    ]
    if info["other"]:
        rows.append(("other", count("other")))
    return "\n".join(f"{name:<11} {value}" for name, value in rows)


def _run_info(args: argparse.Namespace) -> int:
    info = map_info(args.map)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(_format_info(info))
    return EXIT_OK


def _register_info(sub: Any) -> None:
    p = sub.add_parser(
        "info",
        help="size, resolution, origin and cell counts of a map",
        description="Load a map_server map (YAML + image) and print its size, resolution, "
        "origin and how many cells are free, occupied and unknown.",
    )
    p.add_argument("map", metavar="MAP.yaml", help="map_server YAML file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.set_defaults(func=_run_info)


# --------------------------------------------------------------------------- shared


def _is_recording(path: str) -> bool:
    """True for a CARMEN log or a ROS bag (file or folder), False for a trajectory file."""
    from navexec.hardware.logs import is_carmen

    p = Path(path)
    return is_carmen(p) or p.is_dir() or p.suffix.lower() in (".bag", ".mcap", ".db3")


def add_log_arguments(p: argparse.ArgumentParser) -> None:
    """``--log-kind`` and ``--log-odometry``: how a CARMEN log is read
    (:mod:`hardware.logs.carmen`); ignored for bags."""
    from navexec.hardware.logs.carmen import KINDS, ODOMETRY_SOURCES

    p.add_argument("--log-kind", choices=KINDS, default="auto",
                   help="CARMEN logs: corrected (its poses are a SLAM result, the truth) or "
                   "raw (its poses are odometry); auto detects it (default)")
    p.add_argument("--log-odometry", choices=ODOMETRY_SOURCES, default="auto",
                   help="CARMEN logs: odometry rebuilt from the ODOM lines (the default for "
                   "a corrected log) or the laser lines' pose fields (a raw log's)")


def read_recording(path: str, args: argparse.Namespace | None = None) -> Any:
    """:func:`hardware.logs.read_log` with its errors as :class:`InputError` (exit 2);
    ``args`` with :func:`add_log_arguments`' options says how to read a CARMEN log."""
    from navexec.hardware.logs import is_carmen, read_log
    from navexec.hardware.logs.errors import LogError

    if not os.path.exists(path):
        raise InputError(f"{path}: no such file or folder")
    options: dict[str, Any] = {}
    if args is not None and is_carmen(path):
        options = {"kind": getattr(args, "log_kind", "auto"),
                   "odometry": getattr(args, "log_odometry", "auto")}
    try:
        return read_log(path, **options)
    except LogError as exc:
        raise InputError(str(exc)) from None
    except ImportError as exc:  # a reader that is not installed
        raise InputError(f"{path}: cannot read this kind of recording here ({exc})") from None


def write_log_trajectory(path: str | os.PathLike[str], log: Any, poses: Any,
                         comment: str = "") -> Path:
    """A trajectory of one pose per scan of ``log``, stamped as the log wrote its scans
    (for CARMEN logs: the ipc timestamp, then the logger's as a fifth column)."""
    return write_trajectory_atomic(path, log.log_stamps, poses, comment,
                                   second_stamps=log.extras.get("logger_stamps"))


def write_trajectory_atomic(path: str | os.PathLike[str], stamps: Any, poses: Any,
                            comment: str = "", what: str = "--trajectory",
                            second_stamps: Any = None) -> Path:
    """:func:`nav_stack.slam.trajectory.write_trajectory`, but through a temporary file
    and a rename (:func:`nav_stack.outputs.write_atomic`): a crash leaves the old file
    or the new one, never half of one. An :class:`OSError` becomes an
    :class:`InputError` naming ``what``."""
    from navexec.nav_stack.slam.trajectory import write_trajectory

    with tempfile.TemporaryDirectory(prefix="navexec-trajectory-") as scratch:
        draft = write_trajectory(Path(scratch) / "trajectory.txt", stamps, poses, comment,
                                 second_stamps)
        try:
            return write_atomic(path, draft.read_bytes())
        except OSError as exc:
            raise InputError(f"{what} {path}: cannot write: {exc.strerror or exc}") from None


def noisy_from_truth(truth: np.ndarray | None, seed: int, where: str,
                     needs: str = "true or corrected poses in the log") -> np.ndarray:
    """True poses (one per scan) made into noisy odometry (:mod:`nav_stack.slam.noise`);
    InputError naming ``where`` and what was ``needs``-ed when there are none, or when
    some scans have none (NaN rows of a reference matched by stamp)."""
    from navexec.nav_stack.slam.noise import noisy_odometry

    if truth is None:
        raise InputError(f"{where}: --noisy-odometry needs {needs}")
    if not np.isfinite(truth).all():
        raise InputError(f"{where}: --noisy-odometry needs a reference pose at every scan")
    return noisy_odometry(truth, seed)


def _rpe_rows(est: np.ndarray, ref: np.ndarray, separations: list[float],
              by: str) -> list[dict[str, Any]]:
    from navexec.nav_stack.slam.evaluate import relative_errors

    return [e.as_dict() for e in relative_errors(est, ref, separations, by)]


def _format_rpe(rows: list[dict[str, Any]], by: str) -> str:
    unit = "scans" if by == "index" else "m"
    lines = [f"{'separation':>12} {'pairs':>6}  {'trans mean':>10} {'std':>7} {'rms':>7} "
             f"{'max':>7}  {'rot mean':>8} {'std':>6} {'max':>6}"]
    for r in rows:
        sep = f"{r['separation']:g} {unit}"
        if r["pairs"] == 0:
            lines.append(f"{sep:>12} {0:>6}  (no pairs)")
            continue
        lines.append(
            f"{sep:>12} {r['pairs']:>6}  {r['trans_mean']:>8.3f} m {r['trans_std']:>7.3f} "
            f"{r['trans_rms']:>7.3f} {r['trans_max']:>7.3f}  "
            f"{math.degrees(r['rot_mean']):>6.2f} ° {math.degrees(r['rot_std']):>6.2f} "
            f"{math.degrees(r['rot_max']):>6.2f}"
        )
    return "\n".join(lines)


# --------------------------------------------------------------------------- build

POSE_SOURCES = ("truth", "odometry", "slam")
#: ``--image`` formats of ``map build`` and the suffix of the image each writes.
IMAGE_SUFFIXES = {"pgm": ".pgm", "png": ".png"}


class _BuildRecorder:
    """The Rerun recording of ``map build``: the scans as they come in, then the map,
    the trajectories and the loop closures (entities under ``world/``)."""

    def __init__(self, path: str) -> None:
        import rerun as rr

        from navexec.executive.blueprint import APPLICATION_ID
        from navexec.executive.rerun_log import check_rrd_path

        self.rr = rr
        self.path = check_rrd_path(Path(path))
        self.stream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        try:
            self.stream.set_sinks(rr.FileSink(str(self.path)))
        except Exception as e:  # the bindings raise their own error types
            raise InputError(f"--rrd {self.path}: cannot write the recording: {e}") from e
        self.stream.send_blueprint(self.blueprint(None))

    def blueprint(self, bounds: tuple[float, float, float, float] | None) -> Any:
        """The map view (from above when the map's ``bounds`` are known) and a summary."""
        import rerun.blueprint as rrb

        from navexec.executive.blueprint import map_eye

        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="Map", background=[30, 30, 34],
                                  eye_controls=map_eye(bounds)),
                rrb.TextDocumentView(origin="summary", name="Summary"),
                column_shares=[4, 1],
            ),
            rrb.TimePanel(timeline="scan"),
        )

    def scan(self, k: int, stamp: float, pose: np.ndarray, points_map: np.ndarray) -> None:
        rr = self.rr
        self.stream.set_time("scan", sequence=k)
        self.stream.set_time("stamp", duration=float(stamp))
        xyz = np.column_stack([points_map, np.full(len(points_map), 0.07)]).astype(np.float32)
        self.stream.log("world/scan", rr.Points3D(xyz, radii=0.03, colors=[255, 80, 80]))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        self.stream.log("world/robot", rr.Arrows3D(
            origins=[[pose[0], pose[1], 0.08]], vectors=[[0.5 * c, 0.5 * s, 0.0]],
            colors=[[80, 200, 255]], radii=0.04))

    def final(self, grid: Any, trajectories: dict[str, np.ndarray], loops: list[Any],
              poses: np.ndarray, summary: str) -> None:
        from navexec.executive.rerun_log import _grid_map
        from navexec.nav_stack.geometry import Pose2D

        rr = self.rr
        corners = grid.cell_to_world(np.array([[0, 0], [grid.width - 1, grid.height - 1]]))
        (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
        self.stream.send_blueprint(self.blueprint((float(x0), float(y0), float(x1), float(y1))))
        self.stream.log("world/map", _grid_map(grid.data, grid.resolution, Pose2D(*grid.origin),
                                               0.0, rr.components.Colormap.RvizMap, 0.0),
                        static=True)
        colours = {"slam": [60, 220, 90], "truth": [240, 240, 240], "odometry": [250, 160, 40],
                   "frontend": [120, 120, 255]}
        for name, traj in trajectories.items():
            xyz = np.column_stack([traj[:, :2], np.full(len(traj), 0.05)])
            self.stream.log(f"world/trajectory/{name}", rr.LineStrips3D(
                [xyz], radii=0.03, colors=[colours.get(name, [200, 200, 200])]), static=True)
        if loops:
            segs = [[[poses[lp.j, 0], poses[lp.j, 1], 0.06], [poses[lp.k, 0], poses[lp.k, 1], 0.06]]
                    for lp in loops]
            self.stream.log("world/loops", rr.LineStrips3D(segs, radii=0.015,
                                                           colors=[[255, 0, 200]]), static=True)
        self.stream.log("summary", rr.TextDocument(summary, media_type="text/markdown"),
                        static=True)

    def close(self) -> None:
        self.stream.flush()
        self.stream.disconnect()


def _anchor_to_estimate(log: Any, poses: Any) -> Any:
    """``poses`` moved rigidly onto the recording's pose estimate (after its first 2 s:
    the robot localises from a code first)."""
    import numpy as np

    from navexec.nav_stack.geometry import compose_arrays
    from navexec.nav_stack.slam.trajectory import align_rigid

    est = log.extras.get("amcl_pose")
    if not est or len(est[0]) < 2:
        raise InputError(f"{log.source}: --anchor estimate needs a pose estimate "
                         "(/amcl_pose) in the recording")
    times, pose_est = np.asarray(est[0], float), np.asarray(est[1], float)
    stamps = log.stamps
    keep = stamps >= times[0] + 2.0
    if keep.sum() < 2:
        raise InputError(f"{log.source}: too few scans after the first pose estimate to anchor")
    idx = np.clip(np.searchsorted(times, stamps[keep]), 0, len(times) - 1)
    tf = align_rigid(np.asarray(poses)[keep, :2], pose_est[idx, :2])
    return compose_arrays(tf, np.asarray(poses))


def build_map_from_log(
    log: Any,
    poses: str = "slam",
    resolution: float = 0.05,
    odom: np.ndarray | None = None,
    max_range: float = 30.0,
    progress: Callable[[str], None] | None = None,
    recorder: _BuildRecorder | None = None,
    anchor: str = "none",
) -> dict[str, Any]:
    """Poses (truth, odometry or SLAM) and the log-odds map of a DriveLog; returns a dict
    with ``grid``, ``poses``, ``slam`` (the SlamResult or None) and timings."""
    from navexec.nav_stack.slam.grid import GridParams, build_log_odds
    from navexec.nav_stack.slam.mapper import SlamParams, run_slam

    say = progress or (lambda _msg: None)
    o = log.odom if odom is None else odom
    result = None
    t0 = time.perf_counter()
    if poses == "truth":
        if log.truth is None:
            raise InputError(f"{log.source}: --poses truth needs true or corrected poses in "
                             "the log")
        used = log.truth
    elif poses == "odometry":
        used = o
    else:
        n = len(log)
        step = max(1, n // 20)
        started = time.perf_counter()

        def tick(k: int, total: int, slam: Any) -> None:
            if recorder is not None:
                pose = slam.frontend[-1]
                from navexec.nav_stack.geometry import Pose2D

                pts = Pose2D(*pose).transform_points(slam.nodes[-1].match_points)
                recorder.scan(k, float(log.scans[k].stamp), pose, pts)
            if k % step == 0 or k == total - 1:
                say(f"slam: scan {k + 1}/{total}, {len(slam.loops)} loop closures, "
                    f"{time.perf_counter() - started:.1f} s")

        result = run_slam(log, SlamParams(match_range=min(20.0, max_range)), odom=o,
                          progress=tick)
        used = result.poses
    t_poses = time.perf_counter() - t0
    if recorder is not None and result is None:
        from navexec.nav_stack.geometry import Pose2D

        for k, scan in enumerate(log.scans):
            pts = Pose2D(*used[k]).compose(log.mount).transform_points(scan.points())
            recorder.scan(k, float(scan.stamp), used[k], pts[:: max(1, len(pts) // 200)])
    if anchor == "estimate":
        used = _anchor_to_estimate(log, used)
        say("anchored to the recorded pose estimate")
    say(f"map: log-odds occupancy of {len(log)} scans at {resolution:g} m")
    t0 = time.perf_counter()
    try:
        lo = build_log_odds(log.scans, used, log.mount,
                            GridParams(resolution=resolution, max_range=max_range))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    grid = lo.to_occupancy()
    return {"grid": grid, "poses": used, "slam": result, "pose_seconds": t_poses,
            "map_seconds": time.perf_counter() - t0}


def _run_build(args: argparse.Namespace) -> int:  # --resolution, --max-range: cli ranges
    # every output before the recording is read and the map built (exit 2 at once)
    out = check_output_path(args.out, "--out")
    image_name = out.stem + IMAGE_SUFFIXES[args.image]
    check_output_path(out.parent / image_name, "--out (its image)")
    if args.trajectory:
        check_output_path(args.trajectory, "--trajectory")
    if args.rrd:
        check_output_path(args.rrd, "--rrd")
    log = read_recording(args.input, args)
    if args.limit is not None:
        if args.limit < 2:
            raise InputError(f"--limit must be at least 2 scans, got {args.limit}")
        log = log.subset(slice(0, args.limit))
    odom = None
    if args.noisy_odometry is not None:
        odom = noisy_from_truth(log.truth, args.noisy_odometry, args.input)

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    recorder = _BuildRecorder(args.rrd) if args.rrd else None

    say(f"{args.input}: {len(log)} scans; poses from {args.poses}")
    if log.extras.get("kind"):
        say(f"{log.extras['kind']} log; odometry: {log.extras['odometry']}; true poses: "
            + ("the corrected trajectory" if log.truth is not None else "none"))
    try:
        built = build_map_from_log(log, args.poses, args.resolution, odom, args.max_range,
                                   say, recorder, anchor=args.anchor)
        grid = built["grid"]
        save_map(grid, out, image_name)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    poses = built["poses"]
    if args.trajectory:
        write_log_trajectory(args.trajectory, log, poses,
                             f"poses: {args.poses}; from {args.input}")
    counts = grid.counts()
    report: dict[str, Any] = {
        "input": args.input,
        "scans": len(log),
        "poses": args.poses,
        "noisy_odometry_seed": args.noisy_odometry,
        "log_kind": log.extras.get("kind"),
        "odometry": log.extras.get("odometry"),
        "map": str(out),
        "image": str(out.parent / image_name),
        "width": grid.width,
        "height": grid.height,
        "resolution": grid.resolution,
        "origin": list(grid.origin),
        "free": counts["free"],
        "occupied": counts["occupied"],
        "unknown": counts["unknown"],
        "pose_seconds": round(built["pose_seconds"], 3),
        "map_seconds": round(built["map_seconds"], 3),
    }
    res = built["slam"]
    if res is not None:
        report["slam"] = {"loop_closures": len(res.loops), **res.stats.as_dict()}
    trajectories = {args.poses: poses}
    if log.truth is not None and args.poses != "truth":
        seps = [1, 10, 100]
        report["rpe"] = {"by": "index", "poses": _rpe_rows(poses, log.truth, seps, "index")}
        if args.poses == "slam":
            o = log.odom if odom is None else odom
            report["rpe"]["odometry"] = _rpe_rows(o, log.truth, seps, "index")
        trajectories["truth"] = log.truth
    if args.poses == "slam":
        trajectories["odometry"] = log.odom if odom is None else odom
    if recorder is not None:
        summary = "\n".join(f"* **{k}**: {v}" for k, v in report.items()
                            if not isinstance(v, dict))
        recorder.final(grid, trajectories, res.loops if res is not None else [], poses,
                       summary)
        recorder.close()
        report["rrd"] = str(recorder.path)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"map {out}: {grid.width} x {grid.height} cells at {grid.resolution:g} m, "
              f"{counts['free']} free, {counts['occupied']} occupied, "
              f"{counts['unknown']} unknown")
        print(f"poses: {args.poses} ({report['pose_seconds']:.1f} s), map "
              f"({report['map_seconds']:.1f} s)")
        if res is not None:
            print(f"slam: {len(res.loops)} loop closures, {res.stats.matches_failed} scans "
                  "left at odometry (match too poor)")
        if "rpe" in report:
            print(f"relative pose error of the {args.poses} poses against the log's true poses:")
            print(_format_rpe(report["rpe"]["poses"], "index"))
            if "odometry" in report["rpe"]:
                print("and of the odometry it started from:")
                print(_format_rpe(report["rpe"]["odometry"], "index"))
    return EXIT_OK


def _register_build(sub: Any) -> None:
    p = sub.add_parser(
        "build",
        help="build a map from a recording (2-D SLAM, or recorded poses)",
        description="Build a map_server map from a recording (CARMEN log or ROS bag): "
        "log-odds occupancy of its scans at the recorded true poses, at the odometry "
        "poses, or at the poses 2-D graph SLAM finds (scan-to-map matching, loop "
        "closure, pose-graph optimisation).",
    )
    p.add_argument("input", metavar="INPUT", help="recording: CARMEN log (.log/.gz) or ROS bag")
    p.add_argument("--out", required=True, metavar="MAP.yaml",
                   help="map to write (YAML + image beside it, named after it)")
    p.add_argument("--image", choices=tuple(IMAGE_SUFFIXES), default="pgm",
                   help="image format: pgm (map_saver's, the default) or png (8-bit "
                   "grayscale, the same cells in some 30 times fewer bytes)")
    p.add_argument("--resolution", type=float, default=0.05, help="cell size, m (0.05)")
    p.add_argument("--poses", choices=POSE_SOURCES, default="slam",
                   help="where the scans are placed: recorded true poses, odometry, or SLAM")
    p.add_argument("--noisy-odometry", type=int, metavar="SEED",
                   help="replace the odometry by the true poses with seeded drift and noise "
                   "(nav_stack.slam.noise)")
    p.add_argument("--max-range", type=float, default=30.0,
                   help="longest return drawn into the map, m (30)")
    p.add_argument("--limit", type=int, metavar="N", help="use the first N scans only")
    p.add_argument("--anchor", choices=("none", "estimate"), default="none",
                   help="estimate: express the map in the frame of the recording's pose "
                   "estimate (/amcl_pose; the frame the QR codes define) instead of where the "
                   "first scan was taken")
    p.add_argument("--trajectory", metavar="PATH", help="also write the poses (t x y theta; "
                   "t the log's own stamps, for CARMEN logs then the logger's)")
    add_log_arguments(p)
    p.add_argument("--rrd", metavar="PATH", help="write a Rerun recording of the build")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run_build)


# --------------------------------------------------------------------------- clean


def _run_clean(args: argparse.Namespace) -> int:
    from navexec.nav_stack.slam.clean import erase_polygons, read_polygons, remove_specks

    if args.min_speck is not None and args.min_speck < 1:
        raise InputError(f"--min-speck must be at least 1 cell, got {args.min_speck}")
    if args.out:  # before the cleaning
        check_output_path(args.out, "--out")
    meta = read_map_yaml(args.map)
    if not args.out:  # in place: the map's own files must be writable
        check_output_path(args.map, "MAP.yaml (cleaned in place)")
    grid = load_map(meta)
    polygons = read_polygons(args.erase) if args.erase else []
    groups = cells = 0
    min_speck = args.min_speck if args.min_speck is not None else 5
    if min_speck > 1:
        grid, groups, cells = remove_specks(grid, min_speck)
    erased = 0
    if polygons:
        grid, erased = erase_polygons(grid, polygons)
    out = Path(args.out) if args.out else Path(args.map)
    image = None
    if out.resolve() == Path(args.map).resolve():
        image = os.path.relpath(meta.image, out.parent)
        if Path(image).suffix.lower() not in (".pgm", ".png"):
            image = None
    save_map(grid, out, image)
    report = {"map": str(out), "specks_removed": groups, "speck_cells": cells,
              "min_speck": min_speck, "polygons": len(polygons), "cells_erased": erased}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{out}: removed {groups} specks ({cells} cells, groups < {min_speck} cells); "
              f"{len(polygons)} polygons changed {erased} cells")
    return EXIT_OK


def _register_clean(sub: Any) -> None:
    p = sub.add_parser(
        "clean",
        help="remove isolated specks and erase polygons from a map",
        description="Set free the isolated groups of occupied cells smaller than "
        "--min-speck cells that lie in free space (ghost points), and overwrite the "
        "cells inside the polygons of an --erase YAML file (format: nav_stack.slam.clean).",
    )
    p.add_argument("map", metavar="MAP.yaml", help="map_server YAML file")
    p.add_argument("--out", metavar="OUT.yaml", help="where to write (default: in place)")
    p.add_argument("--min-speck", type=int, metavar="N",
                   help="remove groups of fewer than N cells (default 5; 1 turns it off)")
    p.add_argument("--erase", metavar="POLYGONS.yaml", help="polygons to overwrite")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run_clean)


# --------------------------------------------------------------------------- eval


def _trajectory_of(path: str, role: str, seed: int | None, args: argparse.Namespace,
                   stamps: str = "scan") -> tuple[np.ndarray, np.ndarray, str]:
    """(stamps, poses, what) of a trajectory file or a recording (module docstring);
    a recording's stamps are its scans' (``"scan"``, always increasing) or the ones the
    log wrote (``"log"``: the ipc timestamps of a CARMEN log)."""
    from navexec.nav_stack.slam.trajectory import read_trajectory

    if _is_recording(path):
        log = read_recording(path, args)
        t = log.log_stamps if stamps == "log" else log.stamps
        if role == "reference":
            if log.truth is None:
                raise InputError(f"{path}: the reference recording has no true poses"
                                 + _raw_hint(log))
            return t, log.truth, "recorded true poses"
        if seed is not None:
            return t, noisy_from_truth(log.truth, seed, path), f"noisy odometry (seed {seed})"
        what = "recorded odometry"
        if log.extras.get("odometry"):
            what += f": {log.extras['odometry']}"
        return t, log.odom, what
    if role == "estimate" and seed is not None:
        raise InputError("--noisy-odometry applies to a recording as the estimate only")
    t, p = read_trajectory(path)
    return t, p, "trajectory file"


def _raw_hint(log: Any) -> str:
    if log.extras.get("kind") == "raw":
        return " (a raw CARMEN log: its poses are odometry; score it with --relations)"
    return ""


def _format_relations(score: dict[str, Any]) -> str:
    return "\n".join([
        f"relations: {score['relations_used']} of {score['relations_total']} matched by stamp",
        f"translational error {score['trans_mean_m']:.4f} ± {score['trans_std_m']:.4f} m "
        f"(max {score['trans_max_m']:.4f} m); squared {score['trans_sq_mean_m2']:.4f} ± "
        f"{score['trans_sq_std_m2']:.4f} m²",
        f"rotational error    {score['rot_mean_deg']:.3f} ± {score['rot_std_deg']:.3f} ° "
        f"(max {score['rot_max_deg']:.3f} °); squared {score['rot_sq_mean_deg2']:.3f} ± "
        f"{score['rot_sq_std_deg2']:.3f} deg²",
    ])


def _run_relations(args: argparse.Namespace) -> int:
    from navexec.nav_stack.slam.relations import read_relations, score_relations

    if args.reference is not None:
        raise InputError("give a REFERENCE or --relations, not both")
    relations = read_relations(args.relations)
    et, ep, ewhat = _trajectory_of(args.estimate, "estimate", args.noisy_odometry, args, "log")
    score = score_relations(et, ep, relations).as_dict()
    if score["relations_used"] == 0:
        raise InputError(
            f"{args.relations}: none of its {len(relations)} relations has both times among "
            f"the stamps of {args.estimate} (relations {relations.t1.min():.6f} .. "
            f"{relations.t2.max():.6f} s, poses {et.min():.6f} .. {et.max():.6f} s): the "
            "trajectory must carry the log's own (ipc) timestamps")
    report = {"estimate": args.estimate, "estimate_is": ewhat, "relations": args.relations,
              **score}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"estimate  {args.estimate} ({ewhat}); relations {args.relations}")
        print(_format_relations(score))
    return EXIT_OK


def _run_eval(args: argparse.Namespace) -> int:
    from navexec.nav_stack.slam.trajectory import associate

    if args.relations is not None:
        return _run_relations(args)
    if args.reference is None:
        raise InputError("give a REFERENCE (trajectory file or recording) or --relations FILE")
    et, ep, ewhat = _trajectory_of(args.estimate, "estimate", args.noisy_odometry, args)
    rt, rp, rwhat = _trajectory_of(args.reference, "reference", None, args)
    est, ref, how = associate(et, ep, rt, rp, args.max_dt)
    try:
        rows = _rpe_rows(est, ref, args.separations, args.by)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    circular = bool(len(est) and np.abs(est - ref).max() < 1e-9)
    report = {"estimate": args.estimate, "estimate_is": ewhat, "reference": args.reference,
              "reference_is": rwhat, "pairing": how, "poses": len(est), "by": args.by,
              "circular": circular, "relative_error": rows}
    if circular:
        print(f"warning: the estimate is the reference itself, pose for pose ({ewhat}): a "
              "zero error here measures nothing", file=sys.stderr)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"estimate  {args.estimate} ({ewhat}), reference {args.reference} ({rwhat}); "
              f"{len(est)} poses paired {how}")
        print(f"relative pose error (Kümmerle et al. 2009), pairs at fixed {args.by} "
              "separations:")
        print(_format_rpe(rows, args.by))
    return EXIT_OK


def _register_eval(sub: Any) -> None:
    p = sub.add_parser(
        "eval",
        help="relative pose error of a trajectory against a reference or relations",
        description="Relative pose error (Kümmerle et al., 'On measuring the accuracy of "
        "SLAM algorithms', 2009): translation and rotation errors of the relative "
        "motions over pose pairs, mean and standard deviation. The pairs are a "
        "benchmark's ground-truth relations (--relations FILE: t1 t2 x y z roll pitch "
        "yaw per line, matched to the trajectory's stamps exactly), or pairs at fixed "
        "separations of a REFERENCE. ESTIMATE and REFERENCE are trajectory files "
        "(t x y theta [t2] per line; or TUM t x y z qx qy qz qw) or recordings (the "
        "estimate's odometry, the reference's true poses).",
    )
    p.add_argument("estimate", metavar="ESTIMATE", help="trajectory file or recording")
    p.add_argument("reference", metavar="REFERENCE", nargs="?",
                   help="trajectory file or recording (not with --relations)")
    p.add_argument("--relations", metavar="FILE",
                   help="score against a benchmark's relations (t1 t2 x y z roll pitch yaw)")
    p.add_argument("--separations", type=float, nargs="+", default=[1, 10, 100],
                   metavar="K", help="pair separations (scans, or m with --by distance)")
    p.add_argument("--by", choices=("index", "distance"), default="index",
                   help="separations in poses (index) or metres of reference path")
    p.add_argument("--noisy-odometry", type=int, metavar="SEED",
                   help="with a recording as ESTIMATE: use its true poses made noisy")
    p.add_argument("--max-dt", type=float, default=0.02,
                   help="largest stamp difference when pairing by time, s (0.02)")
    add_log_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run_eval)


#: One function per ``navexec map`` sub-command.
SUBCOMMANDS: tuple[Callable[[Any], None], ...] = (
    _register_info,
    _register_build,
    _register_clean,
    _register_eval,
)


def register(subparsers: Any) -> None:
    """Add ``map`` and its sub-commands to the ``navexec`` command line."""
    parser = subparsers.add_parser(
        "map",
        help="build, clean, evaluate and inspect ROS map_server maps",
        description="Build maps from recordings (2-D SLAM), clean them, compare "
        "trajectories and inspect ROS map_server maps (YAML + PGM/PNG image).",
    )
    sub = parser.add_subparsers(dest="map_command", metavar="MAP_COMMAND")
    for add in SUBCOMMANDS:
        add(sub)

    def no_subcommand(args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT

    parser.set_defaults(func=no_subcommand)
