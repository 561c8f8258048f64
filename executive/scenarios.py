"""``navexec scenarios``: missions x disturbances x seeds in the simulator, on all cores.

The matrix is data: :data:`MISSIONS` (what to run), :data:`DISTURBANCES` (what goes
wrong) and :data:`MATRIX` (which disturbances each mission runs with) define the
cells; a cell is named ``mission/disturbance``. Each cell runs once per seed (0 ..
N-1, or from a first seed S: a release matrix split over machines), every run in
its own fresh process (a process pool, one task per process), so runs are
independent and each is deterministic for its seed.

A cell is *feasible* (every run must succeed with zero collisions) or *infeasible*
by design (e.g. a goal inside a desk: every run must fail cleanly, i.e. give up by
itself with a reason that matches the cell's expectation, before the time limit and
without a collision). The verdict: exit 0 when every cell meets its expectation on
every seed, 1 otherwise.

Disturbances (all seeded by the run's seed):

* ``people``: extra walkers, each pacing a straight free line in the open parts of
  the world (at least :data:`WALKER_CLEARANCE` from any wall, so no passage is
  blocked for good, and clear of the start and the goals);
* ``lidar_dropout``: each lidar point lost with a probability;
* ``link_drops``: the PLC link cut for a few windows of mission time;
* ``partly_visible``: every goal code on the floor moved forwards along its heading
  so that on arrival it lies across the edge of the camera's view (only for
  missions that read goal codes from the floor);
* ``odometry``: wheel diameters and wheel base off the PLC's figures, plus slip.

To extend the matrix, add a :class:`MissionSpec` or a :class:`DisturbanceSpec` and
name it in :data:`MATRIX`.
"""

from __future__ import annotations

import fnmatch
import logging
import math
import multiprocessing
import os
import re
import statistics
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from navexec import missions

if TYPE_CHECKING:
    from navexec.executive.runner import RunOptions
    from navexec.hardware.sim.world import World

Window = tuple[float, float]

# --------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class MissionSpec:
    """A mission of the matrix: a shipped file (``file``, relative to ``missions/``)
    or inline YAML (``text``; ``{missions}`` stands for the missions folder).

    ``floor_goal_codes``: the mission reads its goals from codes on the floor (the
    ``partly_visible`` disturbance needs that). ``feasible`` False: the mission cannot
    succeed by design; a run then passes when it fails cleanly with a reason matching
    ``expect_reason`` (a regular expression), within ``fail_within`` s of mission time
    when that is set. ``wall_s`` is the wall time of one run with no disturbance,
    measured (``--only '*/none' --jobs 1``, on 2 cores busy with other work), used to
    start long runs first and to estimate the total roughly (:func:`estimate_wall_s`).
    """

    name: str
    description: str
    file: str | None = None
    text: str | None = None
    floor_goal_codes: bool = False
    feasible: bool = True
    expect_reason: str | None = None
    fail_within: float | None = None
    wall_s: float = 60.0


@dataclass(frozen=True)
class DisturbanceSpec:
    """What goes wrong in a run (simulated seconds, metres, radians).

    ``link_drops``: PLC link cut during these windows; ``lidar_dropout``: probability
    that a lidar point is lost; ``wheel_errors``: fields of
    :class:`hardware.plc.twin.WheelErrors`; ``extra_people``: seeded walkers added to
    the world; ``code_offset``: goal codes on the floor moved this far forwards along
    their heading; ``needs``: features a mission must have (``floor_goal_codes``).
    """

    name: str
    description: str
    link_drops: tuple[Window, ...] = ()
    lidar_dropout: float = 0.0
    wheel_errors: dict[str, float] | None = None
    extra_people: int = 0
    code_offset: float = 0.0
    needs: tuple[str, ...] = ()


_UNREACHABLE = """\
mission: unreachable
description: a goal inside a desk of the lab; must give up with a reason
world: {missions}/worlds/lab/lab.yaml
max_time: 300
steps:
  - localise_qr: {{timeout: 30}}
  - goto: {{pose: [8.6, 6.0, 0.0], frame: map, timeout: 200}}
recovery: {{behaviours: [clear_costmap, wait, spin_90], budget: 3, wait_time: 2}}
"""

_DEPOT_SHORT = """\
mission: depot-short
description: localise on the depot map, then one 4 m leg east (the CI slice)
world: {missions}/worlds/depot/depot_world.yaml
max_time: 200
steps:
  - localise_qr: {{timeout: 30}}
  - goto: {{pose: [9.0, 7.5, 0.0], frame: map, timeout: 120}}
"""

MISSIONS: dict[str, MissionSpec] = {m.name: m for m in (
    MissionSpec("reference", "the reference QR tour 1-2-3-4-1 in the lab",
                file="reference.yaml", floor_goal_codes=True, wall_s=39.0),
    MissionSpec("depot_patrol", "waypoint patrol on the depot map, twice round",
                file="depot_patrol.yaml", wall_s=76.0),
    MissionSpec("recoveries", "the lab's passage blocked for 45 s, then open",
                file="recoveries.yaml", wall_s=31.0),
    MissionSpec("depot_short", "localise, one 4 m leg on the depot map",
                text=_DEPOT_SHORT, wall_s=6.0),
    MissionSpec("unreachable", "a goal inside a desk: infeasible by design",
                text=_UNREACHABLE, feasible=False,
                expect_reason=r"the goal cannot be reached on the map: .*lies in a wall",
                fail_within=60.0, wall_s=3.0),
)}

DISTURBANCES: dict[str, DisturbanceSpec] = {d.name: d for d in (
    DisturbanceSpec("none", "nothing goes wrong"),
    DisturbanceSpec("people", "four more people walking", extra_people=4),
    DisturbanceSpec("lidar_dropout", "a quarter of the lidar points lost", lidar_dropout=0.25),
    DisturbanceSpec("link_drops", "PLC link cut at 20 s (1.5 s), 60 s (2 s), 150 s (0.5 s)",
                    link_drops=((20.0, 21.5), (60.0, 62.0), (150.0, 150.5))),
    DisturbanceSpec("partly_visible", "goal codes 0.2 m ahead: across the camera's edge",
                    code_offset=0.2, needs=("floor_goal_codes",)),
    DisturbanceSpec("odometry", "wheels 1 % off each way, wheel base 3 % off, 1 % slip",
                    wheel_errors={"left_diameter_scale": 1.01, "right_diameter_scale": 0.99,
                                  "wheel_base_scale": 1.03, "slip_std": 0.01}),
)}

_ALL = tuple(DISTURBANCES)
#: Which disturbances each mission runs with (those it lacks the features for are
#: left out, e.g. ``partly_visible`` for missions that read no goal codes).
MATRIX: dict[str, tuple[str, ...]] = {
    "reference": _ALL,
    "depot_patrol": _ALL,
    "recoveries": _ALL,
    "depot_short": ("none", "link_drops"),
    "unreachable": ("none", "people", "link_drops"),
}
#: The CI slice (``--quick``, 1 seed): a short depot mission with PLC link drops and the
#: infeasible mission (a few seconds of wall time each).
QUICK: tuple[str, ...] = ("depot_short/link_drops", "unreachable/none")

#: Walkers keep this far from anything solid (m): open floor only, no passages.
WALKER_CLEARANCE = 0.75
#: ... and their whole path this far from the start, the goals and the codes (m).
WALKER_KEEP_OFF = 1.5


@dataclass(frozen=True)
class Cell:
    """One mission under one disturbance."""

    mission: MissionSpec
    disturbance: DisturbanceSpec

    @property
    def name(self) -> str:
        return f"{self.mission.name}/{self.disturbance.name}"

    @property
    def feasible(self) -> bool:
        return self.mission.feasible


def cells(only: Sequence[str] | None = None, quick: bool = False) -> list[Cell]:
    """The cells of the matrix (or of the quick slice), filtered by ``only`` (shell
    patterns on the cell name such as ``reference/*`` or ``*/people``)."""
    out = []
    for mname, dnames in MATRIX.items():
        m = MISSIONS[mname]
        for dname in dnames:
            d = DISTURBANCES[dname]
            if "floor_goal_codes" in d.needs and not m.floor_goal_codes:
                continue
            cell = Cell(m, d)
            if quick and cell.name not in QUICK:
                continue
            if only and not any(fnmatch.fnmatchcase(cell.name, p) for p in only):
                continue
            out.append(cell)
    return out


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class Job:
    """One run: a cell and a seed (``mission_path``: the file to load, where it is not
    there on the machine that runs it, as on a cluster's worker, the cell's mission is
    written again there); ``params_text``: a ROS parameter file's text laid over the
    robot's profile (``navexec tune``'s trials)."""

    cell: Cell
    seed: int
    mission_path: str
    params_text: str = ""

    @property
    def name(self) -> str:
        return self.cell.name

    @property
    def wall_s(self) -> float:
        return self.cell.mission.wall_s

    def run(self) -> dict[str, Any]:
        return run_job(self)

    def crashed(self, why: str) -> dict[str, Any]:
        """The record of a run whose worker process died."""
        return {"cell": self.cell.name, "mission": self.cell.mission.name,
                "disturbance": self.cell.disturbance.name, "seed": self.seed,
                "feasible": self.cell.feasible, "success": False, "reason": why,
                "collisions": 0, "sim_time_s": None, "wall_time_s": None, "recoveries": 0,
                "error": "worker process died", "met": False, "why": "the run crashed"}


def mission_file(spec: MissionSpec, folder: Path) -> Path:
    """The mission's file: the shipped one, or its inline text written to ``folder``."""
    if spec.file is not None:
        return missions.path(spec.file)
    path = folder / f"{spec.name}.yaml"
    path.write_text((spec.text or "").format(missions=missions.ROOT))
    return path


def make_jobs(cells: Sequence[Cell], seeds: Iterable[int], folder: str | Path,
              params_text: str = "") -> list[Job]:
    """Every cell on every seed, the missions' files written to ``folder`` where they
    are inline text; ``params_text``: a ROS parameter file laid over each run's profile."""
    seeds = list(seeds)
    paths = {c.mission.name: str(mission_file(c.mission, Path(folder))) for c in cells}
    return [Job(c, s, paths[c.mission.name], params_text) for c in cells for s in seeds]


def _goal_points(steps: Iterable[Any]) -> list[tuple[float, float]]:
    """Map-frame goal positions named in a mission's steps (goto, waypoints)."""
    out: list[tuple[float, float]] = []
    for s in steps:
        if s.options.get("frame", "map") == "map":
            if s.kind == "goto":
                out.append((float(s.options["pose"][0]), float(s.options["pose"][1])))
            elif s.kind == "waypoints":
                out += [(float(p[0]), float(p[1])) for p in s.options["poses"]]
        out += _goal_points(s.steps)
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(K, M) distance from points ``p`` (M, 2) to segments ``a``-``b`` (K, 2)."""
    ab = b - a
    ap = p[None, :, :] - a[:, None, :]
    den = np.maximum(np.einsum("ki,ki->k", ab, ab), 1e-12)[:, None]
    u = np.clip(np.einsum("kmi,ki->km", ap, ab) / den, 0.0, 1.0)
    return np.linalg.norm(ap - u[..., None] * ab[:, None, :], axis=-1)


def add_walkers(world: World, n: int, seed: int, keep_off: Sequence[tuple[float, float]],
                clearance: float = WALKER_CLEARANCE, keep_off_m: float = WALKER_KEEP_OFF,
                ) -> World:
    """``world`` with ``n`` seeded walkers, each pacing a straight 2-6 m line whose
    every point is ``clearance`` from anything solid (walls, obstacles, timed ones
    too) and ``keep_off_m`` from each point of ``keep_off``. Fewer when the world has
    no room for ``n``. Vectorised rejection sampling over candidate segments."""
    from navexec.hardware.sim.world import Person

    if n <= 0:
        return world
    rng = np.random.default_rng([seed, 0x5CE1])
    grid = world.grid
    room = world.room_for_key((1 << len(world.timed_obstacles)) - 1)
    rows, cols = np.nonzero(room >= clearance)
    if len(rows) == 0:
        return world
    k = 4000
    i = rng.integers(len(rows), size=(k, 2))
    ends = grid.cell_to_world(np.stack([cols[i], rows[i]], axis=-1))  # (k, 2, 2)
    a, b = ends[:, 0], ends[:, 1]
    length = np.linalg.norm(b - a, axis=1)
    ok = (length >= 2.0) & (length <= 6.0)
    t = np.linspace(0.0, 1.0, 60)
    pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # (k, 60, 2)
    cells = grid.world_to_cell(pts)
    inside = grid.in_bounds(cells).all(axis=1)
    c = np.clip(cells, 0, [grid.width - 1, grid.height - 1])
    ok &= inside & (room[c[..., 1], c[..., 0]] >= clearance).all(axis=1)
    if keep_off:
        ok &= (_segment_distance(np.asarray(keep_off, float), a, b) >= keep_off_m).all(axis=1)
    chosen = np.flatnonzero(ok)[:n]
    people = list(world.people)
    for j, idx in enumerate(chosen):
        people.append(Person(
            name=f"walker{j}", radius=0.25, speed=float(rng.uniform(0.4, 0.8)),
            path=np.stack([a[idx], b[idx]]), mode="pingpong",
            start_delay=float(rng.uniform(0.0, 10.0)),
        ))
    return world.with_changes(people=people)


def shift_goal_codes(world: World, offset: float) -> World:
    """``world`` with every ``goal`` code on the floor moved ``offset`` m forwards
    along its heading (the way the robot faces when it arrives to read it)."""
    from navexec.hardware.sim.world import FloorCode
    from navexec.nav_stack.geometry import Pose2D

    codes = [FloorCode(c.text, c.pose @ Pose2D(offset, 0.0, 0.0), c.size)
             if c.text.split()[:1] == ["goal"] else c for c in world.codes]
    return world.with_changes(codes=codes)


def _setup(job: Job, folder: Path | None = None) -> tuple[RunOptions, int]:
    """The run's options: the mission, its disturbances and (if changed) its world;
    ``folder`` takes the files the run needs that are not on this machine (its
    mission, its parameters)."""
    from navexec.executive.mission import load_mission
    from navexec.executive.runner import RunOptions
    from navexec.hardware.plc.twin import WheelErrors
    from navexec.hardware.sim.sim_robot import Disturbances
    from navexec.hardware.sim.world import load_world

    mission_path = Path(job.mission_path)
    if not mission_path.is_file() and folder is not None:
        mission_path = mission_file(job.cell.mission, folder)
    d = job.cell.disturbance
    dist = Disturbances(
        link_drops=[tuple(w) for w in d.link_drops],
        lidar_dropout=d.lidar_dropout,
        wheel_errors=WheelErrors(**d.wheel_errors) if d.wheel_errors else None,
    )
    world = None
    people_added = 0
    if d.extra_people or d.code_offset:
        mission = load_mission(mission_path)
        world = load_world(mission.world or missions.path("worlds", "lab", "lab.yaml"))
        if d.code_offset:
            world = shift_goal_codes(world, d.code_offset)
        if d.extra_people:
            keep = [(world.robot_start.x, world.robot_start.y)]
            keep += [(p.x, p.y) for p in world.points.values()]
            keep += [(c.pose.x, c.pose.y) for c in world.codes]
            keep += _goal_points(mission.steps)
            before = len(world.people)
            world = add_walkers(world, d.extra_people, job.seed, keep)
            people_added = len(world.people) - before
    params: tuple[Path, ...] = ()
    if job.params_text:
        if folder is None:
            raise ValueError("a job with parameters needs a folder to write them to")
        (folder / "params.yaml").write_text(job.params_text)
        params = (folder / "params.yaml",)
    opts = RunOptions(mission=mission_path, seed=job.seed, progress=False, params=params,
                      disturbances=dist, world_override=world)
    return opts, people_added


def judge_run(rec: dict[str, Any], feasible: bool, expect_reason: str | None = None,
              fail_within: float | None = None) -> tuple[bool, str]:
    """Whether a run's record meets its expectation (success, or a clean failure with
    a reason matching ``expect_reason`` within ``fail_within`` s), and if not, why."""
    if rec.get("error"):
        return False, "the run crashed"
    if rec["collisions"]:
        return False, f"{rec['collisions']} collision(s)"
    if feasible:
        return (True, "") if rec["success"] else (False, "failed")
    if rec["success"]:
        return False, "succeeded, but the mission is infeasible"
    reason = rec.get("reason") or ""
    if not reason.strip():
        return False, "failed without a reason"
    if reason.startswith("mission time limit"):
        return False, "ran into the time limit instead of giving up"
    if expect_reason and not re.search(expect_reason, reason):
        return False, f"reason does not match {expect_reason!r}"
    took = rec.get("sim_time_s")
    if fail_within is not None and took is not None and took > fail_within:
        return False, f"gave up after {took:.0f} s, not within {fail_within:.0f} s"
    return True, ""


def judge(cell: Cell, rec: dict[str, Any]) -> tuple[bool, str]:
    """Whether a run met its cell's expectation, and if not, why."""
    return judge_run(rec, cell.feasible, cell.mission.expect_reason, cell.mission.fail_within)


def summary_fields(s: dict[str, Any]) -> dict[str, Any]:
    """A run record's outcome fields, from the run's summary."""
    return {
        "success": bool(s["success"]), "reason": s["reason"],
        "collisions": int(s["collisions"] or 0), "sim_time_s": float(s["sim_time_s"]),
        "recoveries": len(s["recoveries"]), "recovery_kinds": [r["kind"] for r in s["recoveries"]],
        "legs": len(s["legs"]), "legs_reached": sum(1 for leg in s["legs"] if leg["reached"]),
        "min_clearance_m": s["min_clearance_m"], "min_clearance_at": s.get("min_clearance_at"),
    }


def crash_fields(exc: Exception) -> dict[str, Any]:
    """A run record's fields when the run raised (a crash is a result too)."""
    return {"error": f"{type(exc).__name__}: {exc}",
            "reason": f"crashed: {type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=8)}


def progress_line(rec: dict[str, Any], done: int, total: int, tail: str = "") -> None:
    """One finished run on standard error: its outcome and whether it met its cell's."""
    state = ("skipped" if rec.get("skipped") else
             "ok" if rec["met"] else f"NOT MET ({rec['why']})")
    result = "success" if rec["success"] else f"failed: {rec['reason']}"
    sys.stderr.write(f"[{done}/{total}] {rec['cell']} seed {rec['seed']}: {result} "
                     f"({_fmt(rec['wall_time_s'])} s wall) {state}{tail}\n")
    sys.stderr.flush()


class Progress:
    """The progress of a suite: a line per finished run with the runs not met so far
    and the time left, estimated from the finished runs themselves (their wall time
    since the start, scaled by the runs left) rather than from a fixed table."""

    def __init__(self, total: int, already: int = 0, show: bool = True) -> None:
        self.total = total
        self.already = already  # done before this process started (--resume)
        self.show = show
        self.failed = 0
        self.t0 = time.perf_counter()

    def left_s(self, done: int) -> float | None:
        """Seconds left by the pace so far, after ``done`` of this process's runs."""
        todo = self.total - self.already
        if done <= 0 or done >= todo:
            return None
        return (time.perf_counter() - self.t0) / done * (todo - done)

    def __call__(self, rec: dict[str, Any], done: int, total: int) -> None:
        if not rec.get("met", True):
            self.failed += 1
        if not self.show:
            return
        left = self.left_s(done)
        tail = f"; {self.failed} not met so far" if self.failed else ""
        if left is not None:
            tail += f"; about {format_estimate(left).removeprefix('roughly ')} left"
        progress_line(rec, self.already + done, self.total, tail)


def run_job(job: Job) -> dict[str, Any]:
    """Run one job (in a worker process) and return its record; never raises."""
    rec: dict[str, Any] = {
        "cell": job.cell.name, "mission": job.cell.mission.name,
        "disturbance": job.cell.disturbance.name, "seed": job.seed,
        "feasible": job.cell.feasible, "success": False, "reason": None, "collisions": 0,
        "sim_time_s": None, "wall_time_s": None, "recoveries": 0, "recovery_kinds": [],
        "legs": 0, "legs_reached": 0, "min_clearance_m": None, "people_added": 0,
        "error": None,
    }
    wall0 = time.perf_counter()
    try:
        from navexec.executive.runner import run

        with tempfile.TemporaryDirectory(prefix="navexec-run-") as folder:
            opts, rec["people_added"] = _setup(job, Path(folder))
            s = run(opts).summary
        rec.update(summary_fields(s))
    except Exception as exc:  # a crash is a result too: it is reported, not raised
        rec.update(crash_fields(exc))
    rec["wall_time_s"] = time.perf_counter() - wall0
    rec["met"], rec["why"] = judge(job.cell, rec)
    return rec


# --------------------------------------------------------------------------- the pool


def _init_worker() -> None:
    """Workers stay quiet: their warnings (recoveries, ...) end in the records. Their
    simulations run the servers' jobs inline (:func:`navexec.nav_stack.worker.run_inline`):
    one core a run, the same runs."""
    from navexec.nav_stack.worker import run_inline

    logging.getLogger().addHandler(logging.NullHandler())
    logging.getLogger().setLevel(logging.ERROR)
    run_inline(True)


_PRELOAD = ["navexec.executive.runner", "navexec.executive.tree",
            "navexec.hardware.sim.sim_robot", "navexec.hardware.sim.world",
            "navexec.nav_stack.planner.global_planner", "navexec.nav_stack.dwa.planner"]


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's worker processes: a stopped matrix must not leave runs going
    (the executor would otherwise wait for each to finish, minutes)."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.kill()


def _run_one(job: Any) -> dict[str, Any]:
    return job.run()


def run_jobs(jobs: Sequence[Any], workers: int,
             on_done: Callable[[dict[str, Any], int, int], None] | None = None,
             cluster: str | None = None) -> list[dict[str, Any]]:
    """Run every job in a pool of ``workers`` processes, one fresh process per job
    (forked from a server that has imported the stack once). Long missions first.
    With ``cluster`` (a Dask scheduler's address) the jobs are tasks on that cluster
    instead (:mod:`navexec.executive.cluster`), each in a fresh process on a worker.

    A job has a ``name`` and a ``seed`` (together unique), a rough ``wall_s``,
    ``run()`` (in the worker: its record, never raising) and ``crashed(why)`` (the
    record of a run whose process died): :class:`Job`, :class:`executive.zoo.ZooJob`.

    As in any multiprocessing program, a calling script's ``__main__`` must be safe to
    import (``if __name__ == "__main__":``): each worker imports it again.
    """
    if cluster is not None:
        from navexec.executive.cluster import run_jobs_on_cluster

        return run_jobs_on_cluster(jobs, cluster, on_done)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    order = sorted(jobs, key=lambda j: -j.wall_s)
    records: list[dict[str, Any]] = []
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, max_tasks_per_child=1,
                               initializer=_init_worker)
    try:
        futures: dict[Future, Any] = {pool.submit(_run_one, j): j for j in order}
        for fut in as_completed(futures):
            job = futures[fut]
            try:
                rec = fut.result()
            except BrokenProcessPool as exc:  # a worker died (killed, out of memory)
                rec = job.crashed(f"worker process died: {exc}")
            records.append(rec)
            if on_done is not None:
                on_done(rec, len(records), len(order))
    except BaseException:  # interrupted (Ctrl-C, SIGTERM): stop the runs under way too
        _stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    key = {(j.name, j.seed): i for i, j in enumerate(jobs)}
    records.sort(key=lambda r: key[(r["cell"], r["seed"])])
    return records


# --------------------------------------------------------------------------- the report


def _mean(values: Iterable[float | None]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return statistics.fmean(vals) if vals else None


def summarise_cell(cell: Cell, records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, collisions, mean times and recoveries of one cell's runs."""
    runs = len(records)
    successes = sum(1 for r in records if r["success"])
    met = sum(1 for r in records if r["met"])
    failed = [r for r in records if not r["success"]]
    return {
        "cell": cell.name,
        "mission": cell.mission.name,
        "disturbance": cell.disturbance.name,
        "description": f"{cell.mission.description}; {cell.disturbance.description}",
        "feasible": cell.feasible,
        "expect": "success" if cell.feasible else "clean failure",
        "runs": runs,
        "seeds": [r["seed"] for r in records],
        "successes": successes,
        "success_rate": successes / runs if runs else 0.0,
        "met": met,
        "met_rate": met / runs if runs else 0.0,
        "collisions": sum(int(r["collisions"] or 0) for r in records),
        "mean_sim_time_s": _mean(r["sim_time_s"] for r in records),
        "mean_wall_time_s": _mean(r["wall_time_s"] for r in records),
        "mean_recoveries": _mean(r["recoveries"] for r in records),
        "reasons": dict(Counter(r["reason"] or "(none)" for r in failed).most_common()),
        "failures": [{"seed": r["seed"], "reason": r["reason"], "why": r["why"],
                      "legs_reached": r.get("legs_reached"), "legs": r.get("legs")}
                     for r in records if not r["met"]],
        "ok": runs > 0 and met == runs,
    }


def finite_json(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value


def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def format_table(report: dict[str, Any]) -> str:
    """The terminal table: one line per cell, then the failure reasons."""
    head = (f"{'cell':<30} {'expect':<10} {'runs':>4} {'success':>8} {'met':>6} {'coll':>4} "
            f"{'sim s':>7} {'wall s':>7} {'recov':>5}  verdict")
    lines = [head, "-" * len(head)]
    for c in report["cells"]:
        lines.append(
            f"{c['cell']:<30} {'success' if c['feasible'] else 'clean fail':<10} {c['runs']:>4} "
            f"{100 * c['success_rate']:>7.0f}% {100 * c['met_rate']:>5.0f}% "
            f"{c['collisions']:>4} {_fmt(c['mean_sim_time_s']):>7} "
            f"{_fmt(c['mean_wall_time_s']):>7} {_fmt(c['mean_recoveries']):>5}  "
            f"{'PASS' if c['ok'] else 'FAIL'}"
        )
    notes = []
    for c in report["cells"]:
        if not c["reasons"] and not c["failures"]:
            continue
        label = "failure reasons" if c["feasible"] else "reasons (infeasible by design)"
        notes.append(f"{c['cell']}: {label}")
        for reason, n in c["reasons"].items():
            notes.append(f"  {n} x {reason}")
        for f in c["failures"]:
            legs = f" (legs reached {f['legs_reached']}/{f['legs']})" if f.get("legs") else ""
            notes.append(f"  seed {f['seed']}: not met: {f['why']}{legs}")
    if notes:
        lines += ["", *notes]
    t = report["totals"]
    lines += ["", f"{t['cells_ok']}/{t['cells']} cells pass, {t['runs']} runs "
                  f"({report['seeds']} seeds) on {report['jobs']} processes in "
                  f"{t['wall_time_s']:.0f} s: {'PASS' if report['ok'] else 'FAIL'}"]
    return "\n".join(lines)


@dataclass
class Matrix:
    """What to run: the cells, the seeds and the number of worker processes."""

    cells: list[Cell]
    seeds: int = 1
    jobs: int = field(default_factory=lambda: os.cpu_count() or 1)
    first_seed: int = 0  # seeds first_seed .. first_seed + seeds - 1

    def walls(self) -> list[float]:
        """The missions' ``wall_s`` of every run: each cell once a seed."""
        return [c.mission.wall_s for c in self.cells] * self.seeds

    def estimate_s(self) -> float:
        """Rough wall time of the whole matrix (s), with the kernels compiled:
        :func:`estimate_wall_s` of :meth:`walls`."""
        return estimate_wall_s(self.walls(), self.jobs)


#: Wall time a run costs beyond its own (s): the pool's start and a fresh worker process
#: a run; measured, 157 s for five runs whose records add up to 155 s.
RUN_OVERHEAD_S = 0.5


def estimate_wall_s(walls: Sequence[float], jobs: int, cores: int | None = None) -> float:
    """Rough wall time (s) of runs taking ``walls`` seconds each on their own, on
    ``jobs`` processes of a machine with ``cores`` cores (default: this one's).

    The runs are dealt longest first to whichever process is free first, as
    :func:`run_jobs` does, so the longest run alone bounds it from below however many
    processes there are; processes beyond the cores share them and run no faster.
    """
    cores = cores if cores is not None else (os.cpu_count() or 1)
    lanes = [0.0] * max(1, min(jobs, cores, len(walls)))
    for w in sorted(walls, reverse=True):
        i = lanes.index(min(lanes))
        lanes[i] += w + RUN_OVERHEAD_S
    return max(lanes)


#: Wall time (s) the numba kernels take to compile when their disk cache is empty (a
#: fresh install or checkout): measured, the quick slice took 113 s with an empty
#: NUMBA_CACHE_DIR and 6 s with the cache filled. Paid about once: the first processes
#: compile in parallel and write the cache, later ones load it.
COMPILE_S = 110.0


def kernels_cached() -> bool:
    """Whether numba's disk cache holds navexec's compiled kernels (its ``*.nbi`` index
    files, in ``NUMBA_CACHE_DIR`` when set, else beside the sources). A cache made for
    older sources still counts: this tells a fresh install from a used one, no more."""
    from navexec import nav_stack

    where = os.environ.get("NUMBA_CACHE_DIR")
    root = Path(where) if where else Path(nav_stack.__file__).parent
    return next(root.rglob("*.nbi"), None) is not None


def estimate_message(walls: Sequence[float], jobs: int) -> str:
    """What ``navexec scenarios`` says before the runs: :func:`estimate_wall_s`, plus
    :data:`COMPILE_S` when the kernels are not compiled yet (and it says so)."""
    est = estimate_wall_s(walls, jobs)
    if kernels_cached():
        return format_estimate(est)
    return (f"{format_estimate(est + COMPILE_S)} (about {COMPILE_S / 60:.0f} min of it "
            "compiling the numba kernels, once after an install)")


def format_estimate(seconds: float) -> str:
    """``roughly 40 s`` / ``roughly 12 min``: a guess, said as one (runs vary with the
    disturbance, the seed and what else the machine is doing)."""
    if seconds < 90:
        return f"roughly {max(5, 5 * round(seconds / 5)):.0f} s"
    return f"roughly {max(2, round(seconds / 60)):.0f} min"


def run_matrix(matrix: Matrix, progress: bool = True, json_path: str | Path | None = None,
               resume: dict[str, Any] | None = None,
               cluster: str | None = None) -> dict[str, Any]:
    """Run the matrix and return the report (the JSON object).

    With ``json_path`` the report is written there after every finished run (whole
    and valid each time, ``"complete": false`` until the last), so a stopped suite
    leaves what it has done. ``resume`` (such a report) supplies the runs it holds:
    only the missing ones are run. ``cluster``: a Dask scheduler's address
    (:func:`run_jobs`)."""
    wall0 = time.perf_counter()
    known = {(r["cell"], r["seed"]): r for r in (resume or {}).get("runs", [])}
    with tempfile.TemporaryDirectory(prefix="navexec-scenarios-") as folder:
        jobs = make_jobs(matrix.cells,
                         range(matrix.first_seed, matrix.first_seed + matrix.seeds), folder)
        done = [known[(j.name, j.seed)] for j in jobs if (j.name, j.seed) in known]
        todo = [j for j in jobs if (j.name, j.seed) not in known]
        shown = Progress(len(jobs), len(done), show=progress)

        def on_done(rec: dict[str, Any], n: int, total: int) -> None:
            done.append(rec)
            shown(rec, n, total)
            if json_path is not None:
                _write_report(json_path, matrix_report(matrix, jobs, done, wall0))

        if json_path is not None and done:
            _write_report(json_path, matrix_report(matrix, jobs, done, wall0))
        run_jobs(todo, matrix.jobs, on_done, cluster=cluster)
    report = matrix_report(matrix, jobs, done, wall0)
    report["resumed_runs"] = len(jobs) - len(todo)
    if cluster is not None:
        report["cluster"] = cluster
    return report


def _write_report(path: str | Path, report: dict[str, Any]) -> None:
    """The report as JSON at ``path``, atomically (a reader never sees half of it)."""
    import json

    from navexec.nav_stack.outputs import write_atomic

    write_atomic(path, json.dumps(finite_json(report), indent=2, default=str,
                                  allow_nan=False) + "\n")


def matrix_report(matrix: Matrix, jobs: Sequence[Job], done: Sequence[dict[str, Any]],
                  wall0: float) -> dict[str, Any]:
    """The report of the runs ``done`` so far of ``jobs`` (complete when all are)."""
    from navexec.executive.bench import machine_info

    order = {(j.name, j.seed): i for i, j in enumerate(jobs)}
    records = sorted((r for r in done if (r["cell"], r["seed"]) in order),
                     key=lambda r: order[(r["cell"], r["seed"])])
    by_cell: dict[str, list[dict[str, Any]]] = {c.name: [] for c in matrix.cells}
    for r in records:
        by_cell[r["cell"]].append(r)
    cell_reports = [summarise_cell(c, by_cell[c.name]) for c in matrix.cells]
    complete = len(records) == len(jobs)
    ok = complete and bool(cell_reports) and all(c["ok"] for c in cell_reports)
    return {
        "ok": ok,
        "complete": complete,
        "missing": len(jobs) - len(records),
        "seeds": matrix.seeds,
        "first_seed": matrix.first_seed,
        "jobs": matrix.jobs,
        "machine": machine_info(),
        "totals": {
            "cells": len(cell_reports),
            "cells_ok": sum(1 for c in cell_reports if c["ok"]),
            "runs": len(records),
            "wall_time_s": time.perf_counter() - wall0,
        },
        "cells": cell_reports,
        "runs": records,
        "definitions": {
            "missions": {c.mission.name: asdict(c.mission) for c in matrix.cells},
            "disturbances": {c.disturbance.name: asdict(c.disturbance) for c in matrix.cells},
        },
    }

