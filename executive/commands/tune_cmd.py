"""``navexec tune``: a parameter search against a scenario suite (see
:mod:`navexec.executive.tune`); needs the ``tune`` extra (Optuna, matplotlib)."""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.outputs import check_output_path


def _seed_range(text: str) -> range:
    """``A-B`` (inclusive) or ``A`` as a range of seeds."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+))?\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"a seed range is A-B (e.g. 0-99), got {text!r}")
    a = int(m.group(1))
    b = int(m.group(2) or a)
    if b < a or b > 2**32 - 1:
        raise argparse.ArgumentTypeError(f"a seed range is A-B with A <= B < 2^32, got {text!r}")
    return range(a, b + 1)


def register(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser(
        "tune",
        help="search navigation parameters against a scenario suite (Optuna)",
        description="Search the parameters of SPACE.yaml (ROS and navexec ones, each with "
        "its range or choices) against scenario-matrix cells: each trial runs the cells "
        "on seeds drawn from the tuning range; the objective is the feasible runs' "
        "success rate first, then the mean mission time, with any collision making a "
        "trial infeasible. The best set is scored again beside the reference profile on "
        "seeds no trial saw and written as a ROS parameter file (navexec run --params "
        "takes it), with a report (trials table, plot) beside it.",
    )
    t.add_argument("--space", required=True, metavar="SPACE.yaml",
                   help="the parameters and their ranges (see executive/tune.py)")
    t.add_argument("--suite", required=True, nargs="+", metavar="PATTERN",
                   help="matrix cells to score on, as scenarios --only (e.g. 'depot_short/*')")
    t.add_argument("--trials", type=int, default=20, metavar="N",
                   help="trials (default 20)")
    t.add_argument("--seeds-per-trial", type=int, default=5, metavar="K",
                   help="seeds each trial draws from the tuning range (default 5)")
    t.add_argument("--tune-seeds", type=_seed_range, default=range(0, 100), metavar="A-B",
                   help="the tuning seed range (default 0-99)")
    t.add_argument("--test-seeds", type=_seed_range, default=range(1000, 1005),
                   metavar="A-B", help="the unseen seeds the winner and the reference are "
                   "scored on (default 1000-1004)")
    t.add_argument("--jobs", type=int, metavar="J",
                   help=f"worker processes (default: the cores, {os.cpu_count()})")
    t.add_argument("--cluster", metavar="ADDRESS",
                   help="run the trials' runs on the Dask cluster at ADDRESS")
    t.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    t.add_argument("--out", required=True, metavar="BEST.yaml",
                   help="the best parameters, as a ROS parameter file")
    t.set_defaults(func=_tune)


def _tune(args: argparse.Namespace) -> int:
    from navexec.executive import scenarios, tune

    try:
        import matplotlib  # noqa: F401
        import optuna  # noqa: F401
    except ImportError:
        raise InputError("navexec tune needs Optuna and matplotlib: pip install "
                         "'navexec[tune]'") from None
    space = tune.load_space(args.space)
    cells = scenarios.cells(args.suite)
    if not cells:
        raise InputError(f"--suite {' '.join(args.suite)}: no cell matches")
    overlap = set(args.tune_seeds) & set(args.test_seeds)
    if overlap:
        raise InputError(f"--test-seeds must be seeds no trial sees; {len(overlap)} are in "
                         "--tune-seeds")
    out = Path(args.out)
    check_output_path(out, "--out")
    jobs = args.jobs or os.cpu_count() or 1
    if args.cluster:
        from navexec.executive.commands.scenarios_cmd import cluster_workers

        jobs, _ = cluster_workers(args.cluster)
    sys.stderr.write(f"navexec tune: {len(space)} parameters, {len(cells)} cells x "
                     f"{args.seeds_per_trial} seeds a trial, {args.trials} trials\n")
    report = tune.tune(space, cells, args.trials, args.tune_seeds, args.seeds_per_trial,
                       list(args.test_seeds), jobs, out, args.cluster, args.seed,
                       log=lambda line: print(line, file=sys.stderr, flush=True))
    w, ref = report["winner_unseen"], report["reference_unseen"]
    print(f"best parameters written to {out}: on the unseen seeds success "
          f"{100 * w['success_rate']:.0f} %, mean {w['mean_time_s']:.1f} s, collisions "
          f"{w['collisions']} (reference {100 * ref['success_rate']:.0f} %, "
          f"{ref['mean_time_s']:.1f} s, {ref['collisions']})")
    return 0 if report["winner_at_least_as_good"] else 1
