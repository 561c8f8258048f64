"""``navexec localise``: replay a recording through AMCL on a map and report the result.

``navexec localise --map MAP.yaml --log INPUT [--robot PROFILE] [--params FILE ...]
[--seed N] [--noisy-odometry SEED] [--initial X Y TH] [--trajectory PATH] [--json]``

Every scan of the recording (any log :func:`hardware.logs.read_log` reads) goes to
:class:`nav_stack.amcl.filter.AmclFilter` with the odometry pose at its stamp, as on the robot
(the filter updates when the odometry moved ``update_min_d`` / ``update_min_a``). The
parameters are the robot profile's amcl section (``--robot``, ``--params``); the laser
is the log's: its mount, and each scan's own angles and range limits (a Radish SICK
covers 180° out to 50–80 m, the LD06 360° to 12 m). The filter starts at ``--initial``,
else at the log's first true pose, with the profile's initial covariance.

The trajectory (the pose at every scan: map → odom of the last update ∘ the scan's
odometry) is written with ``--trajectory`` (``t x y theta``, stamped as the log wrote
its scans) and is in the JSON.

**Converged, tracking, lost.** The spread of the particles says how sure the filter is,
not whether it is right; the scan says that (:mod:`nav_stack.amcl.fit`): every scan's
explained fraction, seen from the pose, feeds a :class:`~nav_stack.amcl.fit.FitMonitor`
(``tracking`` / ``lost`` with hysteresis). The run has **converged** at the first filter
update where the set's position standard deviation (the larger axis of its covariance)
is at most ``--converged-std`` (0.15 m) and the scan fits (tracking, explained at least
``found_above``). After that every scan is ``tracking`` or ``lost``; the lost spells are
reported (scans, stamps). A run that never converges, or that was lost at any time,
exits 1 and says so.

**Odometry.** The log's (or ``--noisy-odometry`` / ``--worse-odometry``), checked
against consecutive scans by default (:mod:`nav_stack.scan_odometry`: where they
disagree, the scans' motion; ``--no-scan-odometry`` feeds the wheels' as they are).

**Errors** against a reference: the log's true poses (a corrected log), or
``--reference TRAJ``, a trajectory file whose stamps are the log's own (a SLAM run's
``--trajectory``), matched pose by pose by equal stamps. Reported: RMS, mean and max of
the position and heading error over all scans, after convergence, and over the scans
called tracking.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from navexec.executive.commands.map_cmd import (
    add_log_arguments,
    noisy_from_truth,
    read_recording,
    write_log_trajectory,
)
from navexec.executive.profile_args import add_robot_argument, load_robot
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.outputs import check_output_path

EXIT_OK = 0
EXIT_FAILED = 1
#: Standard deviations (x, y m; θ rad) of the particles re-drawn round a better-fitting
#: pose (``--recover``).
RECOVER_SIGMAS = (0.1, 0.1, math.radians(3.0))


def replay(
    grid: Any,
    log: Any,
    params: Any,
    odom: np.ndarray,
    seed: int,
    initial: tuple[float, float, float],
    fit: Any = None,
    recover: bool = False,
) -> dict[str, Any]:
    """Run the filter over the log: per scan the pose, the set's position std, whether
    the filter updated, the scan's explained fraction, whether the judge called it
    lost (:mod:`nav_stack.amcl.fit`), and ``doubted``: the scans that are not
    tracking (lost, or ones a nearby pose fitted far better, each with the run of
    poorly fitting scans that led up to it: the estimate was already going wrong)."""
    from navexec.nav_stack.amcl.filter import AmclFilter
    from navexec.nav_stack.amcl.fit import FitJudge
    from navexec.nav_stack.geometry import Pose2D

    frame = log.scans[0].frame_id if len(log) else "lidar_frame"
    amcl = AmclFilter(grid, params, log.mount, seed, laser_frame=frame)
    amcl.initialise(Pose2D(*initial), params.initial_cov)
    judge = FitJudge(grid, amcl.field, params.laser_sigma_hit, log.mount, fit)
    recoveries = 0
    n = len(log)
    poses = np.zeros((n, 3))
    std = np.full(n, np.nan)
    explained = np.full(n, np.nan)
    lost = np.zeros(n, dtype=bool)
    doubted = np.zeros(n, dtype=bool)
    updated = np.zeros(n, dtype=bool)
    particles = np.zeros(n, dtype=int)
    for k, scan in enumerate(log.scans):
        o = Pose2D(*odom[k])
        updated[k] = amcl.update(o, scan)
        m2o = amcl.map_to_odom()
        pose = m2o.compose(o) if m2o is not None else amcl.estimate().pose
        poses[k] = pose.as_array()
        cov = amcl.estimate().set_cov
        std[k] = math.sqrt(max(0.0, float(np.linalg.eigvalsh(cov[:2, :2]).max())))
        particles[k] = amcl.particle_count
        lost[k] = judge.judge(scan, pose) == "lost"
        if lost[k] and k and not lost[k - 1]:  # lost since its first bad scan
            lost[max(0, k - judge.bad_run + 1):k] = True
        explained[k] = np.nan if judge.explained is None else judge.explained
        if lost[k] or judge.better is not None:
            first = k
            while (first > 0 and k - first < judge.params.lost_window
                   and explained[first - 1] < judge.params.found_above):
                first -= 1
            doubted[first:k + 1] = True
        if recover and judge.recovery is not None:
            amcl.initialise(judge.recovery, np.diag(RECOVER_SIGMAS) ** 2, odom_pose=o)
            recoveries += 1
    return {"poses": poses, "std": std, "updated": updated, "particles": particles,
            "explained": explained, "lost": lost, "doubted": doubted | lost,
            "recoveries": recoveries,
            "searches": judge.searches}


def spells(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` index of each run of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _reference(path: str, log: Any) -> tuple[np.ndarray, np.ndarray]:
    """Poses of a reference trajectory at the log's scans, matched by equal stamps
    (NaN rows where the file has no pose), and the mask of matched scans."""
    from navexec.nav_stack.slam.relations import match_stamps
    from navexec.nav_stack.slam.trajectory import read_trajectory

    t, p = read_trajectory(path)
    k = match_stamps(t, log.log_stamps)
    ok = k >= 0
    if not ok.any():
        raise InputError(f"--reference {path}: none of its {len(t)} stamps is the stamp of a "
                         f"scan of the log (scans {log.log_stamps.min():.6f} .. "
                         f"{log.log_stamps.max():.6f} s): write it from the same log")
    out = np.full((len(log), 3), np.nan)
    out[ok] = p[k[ok]]
    return out, ok


def _errors(poses: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    from navexec.nav_stack.slam.evaluate import absolute_errors

    if not mask.any():
        return {"scans": 0}
    e = absolute_errors(poses, truth, mask)
    return {
        "scans": e.pairs,
        "trans_rms": e.trans_rms,
        "trans_mean": e.trans_mean,
        "trans_max": e.trans_max,
        "rot_rms": e.rot_rms,
        "rot_mean": e.rot_mean,
        "rot_max": e.rot_max,
    }


def _run(args: argparse.Namespace) -> int:
    from navexec.nav_stack.amcl.filter import AmclParams
    from navexec.nav_stack.maps import load_map

    # --converged-std and --initial are range-checked as parsed (cli.FLAG_RANGES)
    if args.trajectory:  # before the replay: a typo must not cost it
        check_output_path(args.trajectory, "--trajectory")
    profile = load_robot(args)
    grid = load_map(args.map)
    log = read_recording(args.log, args)
    if len(log) == 0:
        raise InputError(f"{args.log}: no scans")
    truth, truth_is = log.truth, "the log's true poses"
    if args.reference is not None:
        truth, matched = _reference(args.reference, log)
        truth_is = f"{args.reference} ({int(matched.sum())} of {len(log)} scans matched)"
    odom = log.odom
    if args.worse_odometry is not None:
        if args.noisy_odometry is not None:
            raise InputError("give --noisy-odometry or --worse-odometry, not both")
        from navexec.nav_stack.slam.noise import noisy_odometry

        odom = noisy_odometry(log.odom, args.worse_odometry)
    if args.noisy_odometry is not None:
        odom = noisy_from_truth(truth, args.noisy_odometry, args.log,
                                "true poses or --reference")
    if args.initial is not None:
        initial = tuple(args.initial)
    elif truth is not None and np.isfinite(truth).all(axis=1).any():
        initial = tuple(float(v) for v in truth[np.isfinite(truth).all(axis=1)][0])
    else:
        raise InputError(f"{args.log}: no true poses in the log; give --initial X Y THETA "
                         "or --reference TRAJ")
    params = AmclParams.from_section(profile.nav.amcl)
    t0 = time.perf_counter()
    checked = None
    if args.scan_odometry:
        from navexec.nav_stack.scan_odometry import checked_odometry

        odom, checked = checked_odometry(log.scans, odom, log.mount)
    run = replay(grid, log, params, odom, args.seed, initial,  # type: ignore[arg-type]
                 recover=args.recover)
    seconds = time.perf_counter() - t0
    poses, std, updated, lost = run["poses"], run["std"], run["updated"], run["lost"]
    ok = updated & (std <= args.converged_std) & ~lost
    converged = int(np.argmax(ok)) if ok.any() else None
    stamps = log.log_stamps
    after = np.zeros(len(log), bool)
    if converged is not None:
        after[converged:] = True
    lost_spells = [{"first_scan": a, "last_scan": b, "first_stamp": float(stamps[a]),
                    "last_stamp": float(stamps[b])} for a, b in spells(lost & after)]
    report: dict[str, Any] = {
        "map": args.map,
        "log": args.log,
        "scans": len(log),
        "updates": int(updated.sum()),
        "seed": args.seed,
        "noisy_odometry_seed": args.noisy_odometry,
        "worse_odometry_seed": args.worse_odometry,
        "initial": list(initial),
        "converged_std": args.converged_std,
        "converged_at_scan": converged,
        "converged_at_stamp": None if converged is None else float(stamps[converged]),
        "status": ("never converged" if converged is None
                   else "lost" if lost_spells else "converged"),
        "lost": bool(lost_spells),
        "lost_spells": lost_spells,
        "lost_scans": int((lost & after).sum()),
        "doubted_scans": int((run["doubted"] & after).sum()),
        "final_std": float(std[-1]),
        "final_explained": float(run["explained"][-1]),
        "recoveries": run["recoveries"],
        "scan_odometry": None if checked is None else {
            "steps": checked.steps, "replaced": checked.replaced},
        "fit_searches": run["searches"],
        "seconds": round(seconds, 3),
    }
    if truth is not None:
        have = np.isfinite(truth).all(axis=1)
        report["errors_against"] = truth_is
        report["error_all"] = _errors(poses, truth, have)
        report["error_after_convergence"] = _errors(poses, truth, have & after)
        report["error_while_tracking"] = _errors(poses, truth, have & after & ~run["doubted"])
    if args.trajectory:
        write_log_trajectory(args.trajectory, log, poses,
                             f"navexec localise: {args.log} on {args.map}")
    if args.json:
        report["trajectory"] = np.column_stack([stamps, poses]).round(6).tolist()
        print(json.dumps(report, indent=2))
    else:
        _print(report, args, seconds)
    return EXIT_OK if report["status"] == "converged" else EXIT_FAILED


def _print(report: dict[str, Any], args: argparse.Namespace, seconds: float) -> None:
    print(f"{args.log}: {report['scans']} scans, {report['updates']} filter updates "
          f"({seconds:.1f} s) on {args.map}")
    so = report["scan_odometry"]
    if so is not None:
        print(f"odometry checked against the scans: {so['replaced']} of {so['steps']} steps "
              "taken from the scans")
    converged = report["converged_at_scan"]
    if converged is None:
        print(f"never converged (particle set std never <= {args.converged_std} m with the "
              f"scan fitting the map; last std {report['final_std']:.3f} m)")
    else:
        print(f"converged at scan {converged} (set std <= {args.converged_std} m, the scan "
              "fitting the map)")
    for spell in report["lost_spells"]:
        print(f"lost: scans {spell['first_scan']}..{spell['last_scan']} "
              f"({spell['first_stamp']:.3f} .. {spell['last_stamp']:.3f} s): the scans did "
              "not fit the map seen from the estimate")
    if report["lost"]:
        print(f"lost for {report['lost_scans']} scans in {len(report['lost_spells'])} spells")
    if "errors_against" in report:
        print(f"errors against {report['errors_against']}:")
    for key, title in (("error_all", "all scans"),
                       ("error_after_convergence", "after convergence"),
                       ("error_while_tracking", "while tracking (not lost or doubted)")):
        e = report.get(key)
        if e and e.get("scans"):
            print(f"error, {title} ({e['scans']} scans): position RMS {e['trans_rms']:.3f} m"
                  f", mean {e['trans_mean']:.3f}, max {e['trans_max']:.3f}; heading RMS "
                  f"{math.degrees(e['rot_rms']):.2f}°, max {math.degrees(e['rot_max']):.2f}°")
    if "errors_against" not in report:
        print("(no true poses in the log and no --reference: no errors)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``localise`` to the ``navexec`` command line."""
    p = sub.add_parser(
        "localise",
        help="replay a recording through AMCL on a map; lost or not; errors against its "
        "true poses",
        description="Replay a recording (CARMEN log or ROS bag) through AMCL on a map and "
        "report the trajectory, when it converged (the particle set's position std <= "
        "--converged-std with the scan fitting the map), when it was lost (the scans no "
        "longer fit the map seen from the estimate), and, against the log's true poses or "
        "--reference, the RMS, mean and max position and heading errors. Exits 1 when it "
        "never converged or was lost.",
    )
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="map_server map")
    p.add_argument("--log", required=True, metavar="INPUT", help="recording to replay")
    add_robot_argument(p)
    p.add_argument("--seed", type=int, default=0, help="the filter's random seed (0)")
    p.add_argument("--noisy-odometry", type=int, metavar="SEED",
                   help="replace the odometry by the true (or --reference) poses with seeded "
                   "drift and noise (nav_stack.slam.noise)")
    p.add_argument("--initial", type=float, nargs=3, metavar=("X", "Y", "THETA"),
                   help="initial pose (default: the first true or reference pose)")
    p.add_argument("--converged-std", type=float, default=0.15,
                   help="position std of the particle set that counts as converged, m")
    p.add_argument("--worse-odometry", type=int, metavar="SEED",
                   help="the log's own odometry with seeded drift and noise added on top "
                   "(nav_stack.slam.noise: 2 %% scale, 0.01 rad/m drift, 2 %% noise...)")
    p.add_argument("--scan-odometry", action=argparse.BooleanOptionalAction, default=True,
                   help="check the wheel odometry against consecutive scans and take the "
                   "scans' motion where they disagree (nav_stack.scan_odometry; default on)")
    p.add_argument("--recover", action=argparse.BooleanOptionalAction, default=True,
                   help="when a pose near the estimate fits the scan much better, draw the "
                   "particles again round it (sensor resetting; default on)")
    p.add_argument("--reference", metavar="TRAJ",
                   help="score against this trajectory file (stamps as the log's, e.g. a "
                   "SLAM run's --trajectory) instead of the log's true poses")
    p.add_argument("--trajectory", metavar="PATH", help="write the poses (t x y theta)")
    add_log_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)

