"""``navexec scenarios [--suite matrix|zoo] [--seeds N] [--jobs J] [--json PATH] ...``.

Runs the scenario matrix of :mod:`executive.scenarios` (missions x disturbances x
seeds) in the simulator on all cores and prints a table per cell. Exit 0 when every
feasible cell succeeded on every seed with zero collisions and every infeasible
cell failed cleanly with a reason, 1 otherwise, 2 for bad arguments.

``--suite zoo`` runs :mod:`executive.zoo` instead (generated and real buildings x
robots x people, on the ``--split`` seed range); exit 0 when at least 99 % of its
feasible runs succeed, none collides and every infeasible one fails cleanly.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.outputs import check_output_path, write_atomic


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "scenarios",
        help="run the scenario matrix (missions x disturbances x seeds) on all cores",
        description="Run every mission of the scenario matrix under every disturbance "
        "(people, lidar dropouts, PLC link drops, partly visible codes, odometry errors) "
        "for seeds 0..N-1 (or S..S+N-1), each run in its own process, and print success rate, "
        "collisions, mean sim and wall time and recoveries per cell. Exit 0 when every "
        "cell meets its expectation, 1 when one does not, 2 on bad arguments. The full "
        "matrix at --seeds 20 is a release job (hours); --quick is the CI slice.",
    )
    p.add_argument("--seeds", type=int, metavar="N",
                   help="N seeds per cell, 0..N-1 (default 3; 1 with --quick)")
    p.add_argument("--first-seed", type=int, default=0, metavar="S",
                   help="start at seed S: seeds S..S+N-1 (default 0; to split the "
                        "release matrix over machines, or extend a run)")
    p.add_argument("--jobs", type=int, metavar="J",
                   help=f"worker processes (default: the cores, {os.cpu_count()})")
    p.add_argument("--json", metavar="PATH", help="also write the report as JSON ('-': stdout)")
    p.add_argument("--only", nargs="+", metavar="PATTERN",
                   help="run only cells matching these shell patterns, e.g. 'reference/*'")
    p.add_argument("--quick", action="store_true",
                   help="the CI slice: 1 seed, 2 short cells (link drops, infeasible goal)")
    p.add_argument("--list", action="store_true", help="list the cells and exit")
    p.add_argument("--suite", choices=("matrix", "zoo"), default="matrix",
                   help="matrix: the missions x disturbances (default); zoo: generated and "
                        "real buildings x both robots x polite and firm people")
    p.add_argument("--split", choices=("report", "tune", "validation"), default="report",
                   help="zoo: the world seeds to run: report (2000-2049, never tuned on; "
                        "default), tune (0-49) or validation (1000-1049, the report range "
                        "until two of its runs were looked at)")
    p.add_argument("--full", action="store_true",
                   help="zoo: every seed with every robot and people (4x the runs)")
    p.add_argument("--no-buildings", action="store_true",
                   help="zoo: generated worlds only")
    p.add_argument("--rrd-dir", metavar="DIR",
                   help="zoo: write a Rerun recording of the first run of each world kind here")
    p.add_argument("--cluster", metavar="ADDRESS",
                   help="run each run as a task on the Dask cluster whose scheduler is at "
                        "ADDRESS (tcp://host:8786; pip install 'navexec[cluster]')")
    p.add_argument("--resume", metavar="REPORT",
                   help="take the runs a report (--json of a stopped or finished suite) "
                        "holds and run only the missing ones; the report is rewritten "
                        "unless --json names another")
    p.set_defaults(func=_run)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _run_zoo(args: argparse.Namespace, jobs: int) -> int:
    from pathlib import Path

    from navexec.executive import scenarios, zoo

    if args.quick or args.only or args.first_seed or args.resume:
        raise InputError("--suite zoo: --quick, --only, --first-seed and --resume are for "
                         "the matrix; choose the worlds with --split, --seeds, --full, "
                         "--no-buildings")
    cases = zoo.cases(args.split, args.seeds, full=args.full,
                      with_buildings=not args.no_buildings)
    if args.list:
        for c in cases:
            kind = "feasible" if c.feasible else "infeasible"
            print(f"{c.name:<40} seed {c.seed:<5} {kind:<10} {c.source}")
        return 0
    if args.json and args.json != "-":  # before the runs: a typo must not cost their hours
        check_output_path(args.json, "--json")
    rrd_dir = Path(args.rrd_dir) if args.rrd_dir else None
    if rrd_dir is not None:
        rrd_dir.mkdir(parents=True, exist_ok=True)
    where = f"{jobs} processes"
    if args.cluster:
        jobs, where = cluster_workers(args.cluster)
    est = scenarios.estimate_message([c.wall_s for c in cases], jobs)
    sys.stderr.write(f"navexec scenarios --suite zoo ({args.split} seeds): {len(cases)} runs "
                     f"on {where}, {est}\n")
    report = _terminable(lambda: zoo.run_zoo(cases, jobs, rrd_dir, cluster=args.cluster))
    report["split"] = args.split
    return _emit(args.json, report, zoo.format_table)


def _terminable(work: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """``work()`` with SIGTERM unwinding like Ctrl-C: a terminated suite (kill, a CI
    timeout) stops its runs too."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return work()
    finally:
        signal.signal(signal.SIGTERM, previous)


def _emit(json_path: str | None, report: dict[str, Any],
          table: Callable[[dict[str, Any]], str]) -> int:
    """The report as JSON on standard output (``-``), or as its table and, with a path,
    JSON written there (temporary file + rename: an old report stays whole until
    replaced); the exit code."""
    from navexec.executive import scenarios

    text = json.dumps(scenarios.finite_json(report), indent=2, default=str, allow_nan=False)
    if json_path == "-":
        print(text)
    else:
        print(table(report))
        if json_path:
            try:
                write_atomic(json_path, text + "\n")
            except OSError as exc:
                raise InputError(f"--json {json_path}: cannot write the report: "
                                 f"{exc.strerror or exc}") from None
    return 0 if report["ok"] else 1


def _run(args: argparse.Namespace) -> int:
    from navexec.executive import scenarios

    # --seeds, --first-seed and --jobs are range-checked as parsed (cli.FLAG_RANGES)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if args.suite == "zoo":
        return _run_zoo(args, jobs)
    if args.full or args.no_buildings or args.rrd_dir or args.split != "report":
        raise InputError("--split, --full, --no-buildings and --rrd-dir are for --suite zoo")
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else 3)
    cells = scenarios.cells(args.only, quick=args.quick)
    if not cells:
        known = ", ".join(c.name for c in scenarios.cells(quick=args.quick))
        raise InputError(f"--only {' '.join(args.only or [])}: no cell matches; cells: {known}")
    if args.list:
        for c in cells:
            kind = "feasible" if c.feasible else "infeasible"
            print(f"{c.name:<30} {kind:<10} {c.mission.description}; "
                  f"{c.disturbance.description}")
        return 0
    resume = _load_resume(args.resume) if args.resume else None
    json_path = args.json or args.resume
    if json_path and json_path != "-":  # before the matrix: a typo must not cost its hours
        check_output_path(json_path, "--json")
    where = f"{jobs} processes"
    if args.cluster:
        jobs, where = cluster_workers(args.cluster)
    matrix = scenarios.Matrix(cells, seeds=seeds, jobs=jobs, first_seed=args.first_seed)
    held = len(resume["runs"]) if resume else 0
    sys.stderr.write(f"navexec scenarios: {len(cells)} cells x {seeds} seeds = "
                     f"{len(cells) * seeds} runs on {where}, "
                     f"{scenarios.estimate_message(matrix.walls(), jobs)}"
                     + (f"; {held} runs taken from {args.resume}" if resume else "") + "\n")
    stream = json_path if json_path and json_path != "-" else None
    report = _terminable(lambda: scenarios.run_matrix(
        matrix, progress=True, json_path=stream, resume=resume, cluster=args.cluster))
    return _emit(json_path, report, scenarios.format_table)


def _load_resume(path: str) -> dict[str, Any]:
    """The report ``--resume`` names: a scenarios report with its runs."""
    try:
        with open(path, encoding="utf-8") as f:
            report = json.load(f)
    except OSError as exc:
        raise InputError(f"--resume {path}: cannot read it: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise InputError(f"--resume {path}: not a JSON report ({exc})") from None
    runs = report.get("runs") if isinstance(report, dict) else None
    if not isinstance(runs, list) or not all(
            isinstance(r, dict) and "cell" in r and "seed" in r for r in runs):
        raise InputError(f"--resume {path}: not a navexec scenarios report (no runs list "
                         "with cell and seed)")
    return report


def cluster_workers(address: str) -> tuple[int, str]:
    """The runs the cluster at ``address`` runs at once, and how to say where."""
    from navexec.executive.cluster import ClusterError, cluster_size

    try:
        n = cluster_size(address)
    except ClusterError as exc:
        raise InputError(str(exc)) from None
    return n, f"the cluster at {address} ({n} at once)"
