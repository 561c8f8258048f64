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
odometry) is written with ``--trajectory`` (``t x y theta``) and is in the JSON. When
the log has true poses, the errors against them are reported: RMS, mean and max of the
position and heading error over all scans, and **after convergence**: from the first
filter update at which the particle set's position standard deviation (the larger
axis of its covariance) is at most ``--converged-std`` (0.15 m) onwards, all scans
counted. A run that never converges exits 1.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np

from executive.commands.map_cmd import (
    add_log_arguments,
    noisy_from_truth,
    read_recording,
    write_log_trajectory,
)
from executive.profile_args import add_robot_argument, load_robot
from nav_stack.errors import InputError
from nav_stack.outputs import check_output_path

EXIT_OK = 0
EXIT_FAILED = 1


def replay(
    grid: Any,
    log: Any,
    params: Any,
    odom: np.ndarray,
    seed: int,
    initial: tuple[float, float, float],
) -> dict[str, np.ndarray]:
    """Run the filter over the log: per scan the pose, the set's position std and
    whether the filter updated."""
    from nav_stack.amcl.filter import AmclFilter
    from nav_stack.geometry import Pose2D

    frame = log.scans[0].frame_id if len(log) else "lidar_frame"
    amcl = AmclFilter(grid, params, log.mount, seed, laser_frame=frame)
    amcl.initialise(Pose2D(*initial), params.initial_cov)
    n = len(log)
    poses = np.zeros((n, 3))
    std = np.full(n, np.nan)
    updated = np.zeros(n, dtype=bool)
    particles = np.zeros(n, dtype=int)
    for k, scan in enumerate(log.scans):
        o = Pose2D(*odom[k])
        updated[k] = amcl.update(o, scan)
        m2o = amcl.map_to_odom()
        poses[k] = (m2o.compose(o) if m2o is not None else amcl.estimate().pose).as_array()
        cov = amcl.estimate().set_cov
        std[k] = math.sqrt(max(0.0, float(np.linalg.eigvalsh(cov[:2, :2]).max())))
        particles[k] = amcl.particle_count
    return {"poses": poses, "std": std, "updated": updated, "particles": particles}


def _errors(poses: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    from nav_stack.slam.evaluate import absolute_errors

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
    from nav_stack.amcl.filter import AmclParams
    from nav_stack.maps import load_map

    # --converged-std and --initial are range-checked as parsed (cli.FLAG_RANGES)
    if args.trajectory:  # before the replay: a typo must not cost it
        check_output_path(args.trajectory, "--trajectory")
    profile = load_robot(args)
    grid = load_map(args.map)
    log = read_recording(args.log, args)
    if len(log) == 0:
        raise InputError(f"{args.log}: no scans")
    odom = log.odom
    if args.noisy_odometry is not None:
        odom = noisy_from_truth(log, args.noisy_odometry, args.log)
    if args.initial is not None:
        initial = tuple(args.initial)
    elif log.truth is not None:
        initial = tuple(float(v) for v in log.truth[0])
    else:
        raise InputError(f"{args.log}: no true poses in the log; give --initial X Y THETA")
    params = AmclParams.from_section(profile.nav.amcl)
    t0 = time.perf_counter()
    run = replay(grid, log, params, odom, args.seed, initial)  # type: ignore[arg-type]
    seconds = time.perf_counter() - t0
    poses, std, updated = run["poses"], run["std"], run["updated"]
    ok = updated & (std <= args.converged_std)
    converged = int(np.argmax(ok)) if ok.any() else None
    report: dict[str, Any] = {
        "map": args.map,
        "log": args.log,
        "scans": len(log),
        "updates": int(updated.sum()),
        "seed": args.seed,
        "noisy_odometry_seed": args.noisy_odometry,
        "initial": list(initial),
        "converged_std": args.converged_std,
        "converged_at_scan": converged,
        "converged_at_stamp": None if converged is None else float(log.log_stamps[converged]),
        "final_std": float(std[-1]),
        "seconds": round(seconds, 3),
    }
    if log.truth is not None:
        report["error_all"] = _errors(poses, log.truth, np.ones(len(log), bool))
        after = np.zeros(len(log), bool)
        if converged is not None:
            after[converged:] = True
        report["error_after_convergence"] = _errors(poses, log.truth, after)
    if args.trajectory:
        write_log_trajectory(args.trajectory, log, poses,
                             f"navexec localise: {args.log} on {args.map}")
    if args.json:
        report["trajectory"] = np.column_stack([log.log_stamps, poses]).round(6).tolist()
        print(json.dumps(report, indent=2))
    else:
        print(f"{args.log}: {len(log)} scans, {report['updates']} filter updates "
              f"({seconds:.1f} s) on {args.map}")
        if converged is None:
            print(f"never converged (particle set std never <= {args.converged_std} m; "
                  f"last {report['final_std']:.3f} m)")
        else:
            print(f"converged at scan {converged} (set std <= {args.converged_std} m)")
        for key, title in (("error_all", "all scans"),
                           ("error_after_convergence", "after convergence")):
            e = report.get(key)
            if e and e.get("scans"):
                print(f"error, {title} ({e['scans']} scans): position RMS {e['trans_rms']:.3f} m"
                      f", mean {e['trans_mean']:.3f}, max {e['trans_max']:.3f}; heading RMS "
                      f"{math.degrees(e['rot_rms']):.2f}°, max {math.degrees(e['rot_max']):.2f}°")
        if log.truth is None:
            print("(the log has no true poses: no errors)")
    return EXIT_OK if converged is not None else EXIT_FAILED


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``localise`` to the ``navexec`` command line."""
    p = sub.add_parser(
        "localise",
        help="replay a recording through AMCL on a map; errors against its true poses",
        description="Replay a recording (CARMEN log or ROS bag) through AMCL on a map and "
        "report the trajectory and, when the log holds true or corrected poses, the RMS, "
        "mean and max position and heading errors (all scans, and after convergence: "
        "from the first update with the particle set's position std <= --converged-std).",
    )
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="map_server map")
    p.add_argument("--log", required=True, metavar="INPUT", help="recording to replay")
    add_robot_argument(p)
    p.add_argument("--seed", type=int, default=0, help="the filter's random seed (0)")
    p.add_argument("--noisy-odometry", type=int, metavar="SEED",
                   help="replace the odometry by the true poses with seeded drift and noise")
    p.add_argument("--initial", type=float, nargs=3, metavar=("X", "Y", "THETA"),
                   help="initial pose (default: the log's first true pose)")
    p.add_argument("--converged-std", type=float, default=0.15,
                   help="position std of the particle set that counts as converged, m")
    p.add_argument("--trajectory", metavar="PATH", help="write the poses (t x y theta)")
    add_log_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_run)

