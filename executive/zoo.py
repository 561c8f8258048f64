"""``navexec scenarios --suite zoo``: buildings and robots navexec was never tuned on.

The zoo is the test of issue 26: generated buildings (:mod:`hardware.sim.worldgen`,
office / warehouse / corridors, each from its seed), the real buildings shipped in
``missions/worlds/zoo`` (maps built from public lidar logs), two robots (the
reference robot and the TurtleBot3 Burger, each from its own profile) and two kinds of
people: ``polite`` ones, who give way, and ``firm`` ones, who do not
(:data:`hardware.sim.sim_robot.FIRM`; in generated buildings one of them also stands
in a doorway near a goal until the robot comes, and for :data:`BLOCKER_HOLD` s more,
then steps out of it and leaves along the hall beyond). A firm person walks only a
lane where the robot can pass them (:func:`firm_people`); in a narrower one the
person is polite. A pacer who never steps aside in a corridor too narrow to pass
them, turning round inside it, shuts off whatever lies beyond their turning point
for good, from any robot slower than they are: no navigation can pass that test,
and no hallway poses it.

World seeds come in ranges: :data:`TUNE_SEEDS`, the worlds navexec may be looked
at and tuned on, and :data:`REPORT_SEEDS`, the worlds the report is made on and
nobody tunes on; :data:`VALIDATION_SEEDS` were the report range until two of its
failures were looked at, and are kept to check changes on. A range's seeds are
spread over the kinds, robots and people in turn (seed ``i`` of the range: kind
``i mod 3``, robot ``(i div 3) mod 2``, people ``(i div 6) mod 2``), so 50 seeds
give each combination four or five worlds; ``full`` runs every seed with every robot
and people instead. Every real building runs with every robot and people.

Infeasible by design: every :data:`NARROW_EVERY`-th seed also gives a
``narrow_door`` run: one door of the generated office on the map made narrower
than the robot (:data:`NARROW_FRACTION` of the largest disc inside its body, and two
map cells less than that disc: :func:`door_gap`), and a goal behind it that no other
way reaches. It passes when the robot gives up with "cannot be reached on
the map" within :data:`NARROW_FAIL_WITHIN` s of mission time, without a collision.

Every run is a fresh process (the pool of :mod:`executive.scenarios`); a run's world,
mission and robot depend only on the case, so the same case gives the same run.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navexec import missions

#: The robots, by name: their profiles under ``missions/``.
ROBOTS: dict[str, str] = {
    "reference": "robots/reference.yaml",
    "burger": "robots/turtlebot3_burger.yaml",
}
#: The people: polite ones give way, firm ones do not.
PEOPLE: tuple[str, ...] = ("polite", "firm")
#: World seeds navexec may be developed and tuned on.
TUNE_SEEDS = range(0, 50)
#: World seeds the report is made on: never used while tuning.
REPORT_SEEDS = range(2000, 2050)
#: The report range until two of its failures (seeds 1006 and 1007) were traced to
#: make the collision monitor's people and stop-hold rules: seen, so no longer a
#: report's; kept for checking changes.
VALIDATION_SEEDS = range(1000, 1050)
SPLITS: dict[str, range] = {"tune": TUNE_SEEDS, "validation": VALIDATION_SEEDS,
                            "report": REPORT_SEEDS}
#: Every this-many-th seed of a range also gives an infeasible narrow-door run.
NARROW_EVERY = 5
#: The narrowed door's width as a fraction of the largest disc inside the body.
NARROW_FRACTION = 0.8
#: An infeasible goal must be given up within this much mission time (s).
NARROW_FAIL_WITHIN = 60.0
#: How long the doorway blocker stands there once the robot has come near (s).
BLOCKER_HOLD = 20.0
#: The blocker steps this far out of the doorway when they go (m) ...
BLOCKER_OUT = 1.0
#: ... and then walks this far along the hall there, at most, and leaves (m).
BLOCKER_WALK = 4.0
#: Kept clear of walls along the blocker's way out (m): a person's radius and a little.
BLOCKER_CLEARANCE = 0.3
#: The gap a robot keeps to a wall and to a person as it passes them (m): a firm
#: person walks only where the robot has its width and this on both sides of it to
#: spare beside them (:func:`firm_people`).
PASS_CLEARANCE = 0.1
#: Rough wall time of a run on one core (s), to start long runs first.
WALL_S = {"generated": 150.0, "building": 300.0, "narrow_door": 20.0}
ZOO_DIR = "worlds/zoo"


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class ZooCase:
    """One run of the zoo: a world, a robot, the people and a seed.

    ``source``: ``generated`` (``world`` is a worldgen kind, built from ``seed``),
    ``building`` (``world`` names a folder of ``missions/worlds/zoo``; ``seed`` seeds
    the simulation) or ``narrow_door`` (a generated ``world`` with a door narrowed
    below the robot's width: infeasible by design).
    """

    source: str
    world: str
    seed: int
    robot: str
    people: str
    split: str = "report"

    @property
    def feasible(self) -> bool:
        return self.source != "narrow_door"

    @property
    def row(self) -> str:
        """The report table's row: the kind, the building, or ``narrow_door``."""
        return "narrow_door" if self.source == "narrow_door" else self.world

    @property
    def name(self) -> str:
        """The cell: row/robot/people (e.g. ``office/burger/firm``)."""
        return f"{self.row}/{self.robot}/{self.people}"

    @property
    def wall_s(self) -> float:
        return WALL_S[self.source]


def buildings() -> list[str]:
    """The real buildings shipped in ``missions/worlds/zoo`` (folders with a mission)."""
    root = missions.path(*ZOO_DIR.split("/"))
    if not root.is_dir():
        return []
    return sorted(d.name for d in root.iterdir()
                  if d.is_dir() and (d / f"{d.name}_mission.yaml").is_file())


def cases(split: str = "report", seeds: int | None = None, full: bool = False,
          with_buildings: bool = True) -> list[ZooCase]:
    """The zoo's runs on a seed range (``seeds``: only its first N)."""
    from navexec.hardware.sim.worldgen import KINDS

    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
    rng = list(SPLITS[split])[: seeds if seeds is not None else None]
    robots = list(ROBOTS)
    out: list[ZooCase] = []
    for i, seed in enumerate(rng):
        kind = KINDS[i % len(KINDS)]
        if full:
            out += [ZooCase("generated", kind, seed, r, p, split) for r in robots for p in PEOPLE]
        else:
            r = robots[(i // len(KINDS)) % len(robots)]
            p = PEOPLE[(i // (len(KINDS) * len(robots))) % len(PEOPLE)]
            out.append(ZooCase("generated", kind, seed, r, p, split))
        if i % NARROW_EVERY == 0:  # offices have doors (corridors and warehouses none)
            r = robots[(i // NARROW_EVERY) % len(robots)]
            out.append(ZooCase("narrow_door", "office", seed, r, "polite", split))
    if with_buildings:
        first = rng[0] if rng else 0
        out += [ZooCase("building", b, first, r, p, split)
                for b in buildings() for r in robots for p in PEOPLE]
    return out


# --------------------------------------------------------------------------- worlds


def door_gap(footprint: np.ndarray, resolution: float) -> float:
    """How wide a door the robot certainly cannot pass (m): :data:`NARROW_FRACTION` of
    the diameter of the largest disc inside its body, and two map cells narrower than
    that disc (a map cannot show a gap finer than its cells)."""
    from navexec.nav_stack.reachability import largest_inscribed_disc

    d = 2.0 * largest_inscribed_disc(footprint)[1]
    return max(0.0, min(NARROW_FRACTION * d, d - 2.0 * resolution))


def narrow_door(world: Any, door: Any, gap: float) -> Any:
    """``world`` with ``door`` (a :class:`~hardware.sim.worldgen.Passage`) walled in on
    the map to a ``gap`` m opening in its middle (the robot's map and the world alike)."""
    from navexec.nav_stack.maps import OccupancyGrid

    grid = world.grid
    x0, y0, x1, y1 = door.rect
    rows, cols = np.mgrid[0:grid.height, 0:grid.width]
    xy = grid.cell_to_world(np.stack([cols.ravel(), rows.ravel()], axis=-1))
    x, y = xy[:, 0].reshape(rows.shape), xy[:, 1].reshape(rows.shape)
    inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    across, mid = (y, 0.5 * (y0 + y1)) if door.axis == "x" else (x, 0.5 * (x0 + x1))
    wall = inside & (np.abs(across - mid) > 0.5 * gap)
    data = grid.data.copy()
    data[wall] = 100
    new = OccupancyGrid(data, grid.resolution, grid.origin, grid.mode, grid.source)
    return world.with_changes(grid=new)


def _behind(before: Any, world: Any, door: Any, fp: np.ndarray, start: Any) -> Any:
    """A free goal pose just past ``door``, facing through it, that the world
    ``before`` connects to ``start`` and the narrowed ``world`` no longer does; None if
    neither side is one."""
    from navexec.hardware.sim.worldgen import poses_connected
    from navexec.nav_stack.geometry import Pose2D

    x0, y0, x1, y1 = door.rect
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    reach = float(np.max(np.hypot(fp[:, 0], fp[:, 1])))
    for sign in (1.0, -1.0):
        d = sign * (reach + 0.6)
        if door.axis == "x":
            pose = Pose2D(cx + d, cy, 0.0 if sign > 0 else math.pi)
        else:
            pose = Pose2D(cx, cy + d, math.pi / 2 if sign > 0 else -math.pi / 2)
        if world.collides(fp, pose, 0.0, 0.05):
            continue
        if (not poses_connected(world, [start, pose], fp)
                and poses_connected(before, [start, pose], fp)):
            return pose
    return None


class NoNarrowDoorError(RuntimeError):
    """A generated office with no door whose narrowing closes off a goal: its
    narrow-door case cannot be made, and is skipped (not a navigation result)."""


def _narrow_door_setup(case: ZooCase, folder: Path,
                       footprint: np.ndarray) -> tuple[Path, Any, Any, Any]:
    """The infeasible run's mission and world: a door narrowed below the robot's
    width, a goal behind it (returned too, with the start it is closed off from)."""
    from navexec.hardware.sim import worldgen
    from navexec.hardware.sim.world import load_world

    gw = worldgen.generate(case.world, case.seed, folder)
    world = load_world(gw.world)
    gap = door_gap(footprint, world.resolution)
    order = np.random.default_rng([case.seed, 0xD00]).permutation(len(gw.doors))
    for k in order:
        door = gw.doors[int(k)]
        narrowed = narrow_door(world, door, gap)
        goal = _behind(world, narrowed, door, np.asarray(footprint, float), gw.start)
        if goal is not None:
            break
    else:
        raise NoNarrowDoorError(f"{gw.name}: no door closes off a goal")
    text = (f"mission: {gw.name}-narrow-door\n"
            f"description: \"a goal behind a door narrowed to {gap:.2f} m, infeasible\"\n"
            f"world: {gw.world.name}\nmax_time: 300\n"
            "steps:\n  - localise_qr: {timeout: 60, search: turn}\n"
            f"  - goto: {{pose: [{goal.x:.3f}, {goal.y:.3f}, {goal.theta:.4f}], frame: map, "
            "timeout: 200}\n"
            "recovery: {behaviours: [clear_costmap, manoeuvre, spin_90, wait, back_up], "
            "budget: 5}\n")
    path = folder / f"{gw.name}_narrow_mission.yaml"
    path.write_text(text)
    return path, narrowed, goal, gw.start


def _blocker(world: Any, gw: Any, seed: int) -> Any:
    """One more person, standing in a door near a goal of the tour (seeded among those
    within 6 m of one), who when they go steps :data:`BLOCKER_OUT` m out of it and
    walks up to :data:`BLOCKER_WALK` m along the hall there (the longest way clear of
    the walls, at least half of it), once, and leaves (into another room: a person
    who stood in a door for a while does not then stand in the hall for good); None
    when no door has such a way out.
    Walked through the door the other way (the robot coming from that side), the way
    is mirrored through the door (:meth:`hardware.sim.sim_robot.SimRobot`'s release)."""
    from navexec.hardware.sim.world import Person

    if not gw.doors:
        return None
    goals = np.array([[p.x, p.y] for p in gw.goals])
    room = world.room_for_key(0)
    grid = world.grid

    def clear(a: np.ndarray, b: np.ndarray) -> bool:
        pts = a + np.linspace(0.0, 1.0, 2 + int(np.hypot(*(b - a)) / 0.1))[:, None] * (b - a)
        cells = grid.world_to_cell(pts)
        return bool(grid.in_bounds(cells).all()
                    and (room[cells[:, 1], cells[:, 0]][1:] >= BLOCKER_CLEARANCE).all())

    options = []
    for door in gw.doors:
        x0, y0, x1, y1 = door.rect
        c = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
        if np.min(np.hypot(*(goals - c).T)) > 6.0:
            continue
        axis = np.array([1.0, 0.0]) if door.axis == "x" else np.array([0.0, 1.0])
        for sign in (1.0, -1.0):
            out = c + sign * BLOCKER_OUT * axis
            if not clear(c, out):
                continue
            for turn in (1.0, -1.0):
                along = turn * axis[::-1]
                walk = next((d for d in np.linspace(BLOCKER_WALK, 0.5 * BLOCKER_WALK, 5)
                             if clear(out, out + d * along)), None)
                if walk is not None:
                    options.append(np.array([c, out, out + walk * along]))
    if not options:
        return None
    path = options[int(np.random.default_rng([seed, 0xB10C]).integers(len(options)))]
    return Person("doorway", 0.25, 0.6, path, mode="leave")


def firm_people(world: Any, footprint: np.ndarray) -> frozenset[str]:
    """The people of ``world`` who may be firm for a robot of ``footprint``: those
    who beside every point of their walk (every 10 cm) leave the robot its width
    (across base_link's y) and :data:`PASS_CLEARANCE` on both sides of it, on one
    side or the other, between their disc and the map's walls and obstacles."""
    from navexec.hardware.sim.raycast import WorldCaster

    fp = np.asarray(footprint, dtype=float)
    need = float(fp[:, 1].max() - fp[:, 1].min()) + 2.0 * PASS_CLEARANCE
    caster = WorldCaster.of(world)
    out = set()
    for person in world.people:
        path = np.asarray(person.path, dtype=float)
        seg = np.diff(path, axis=0)
        length = np.hypot(*seg.T)
        pts, normals = [], []
        for a, d, n in zip(path[:-1], seg, length, strict=True):
            if n <= 0.0:
                continue
            k = np.linspace(0.0, 1.0, 2 + int(n / 0.1))[:, None]
            pts.append(a + k * d)
            normals.append(np.broadcast_to(math.atan2(d[1], d[0]) + math.pi / 2, len(k)))
        if not pts:
            continue
        xy, ang = np.vstack(pts), np.concatenate(normals)
        reach = need + person.radius + 0.5
        left = caster.cast(xy, ang, reach, people=False)
        right = caster.cast(xy, ang + math.pi, reach, people=False)
        if (np.maximum(left, right) - person.radius >= need).all():
            out.add(person.name)
    return frozenset(out)


# --------------------------------------------------------------------------- one run


def _record(case: ZooCase) -> dict[str, Any]:
    return {
        "cell": case.name, "source": case.source, "world": case.world, "row": case.row,
        "robot": case.robot, "people": case.people, "seed": case.seed, "split": case.split,
        "feasible": case.feasible, "success": False, "reason": None, "collisions": 0,
        "sim_time_s": None, "wall_time_s": None, "recoveries": 0, "recovery_kinds": [],
        "legs": 0, "legs_reached": 0, "min_clearance_m": None, "blocker": False,
        "firm": [], "error": None,
    }


#: What an infeasible run's reason must say.
NARROW_REASON = "cannot be reached on the map"


def judge(case: ZooCase, rec: dict[str, Any]) -> tuple[bool, str]:
    """Whether a run met its case's expectation, and if not, why."""
    from navexec.executive.scenarios import judge_run

    return judge_run(rec, case.feasible, NARROW_REASON, NARROW_FAIL_WITHIN)


def run_case(case: ZooCase, rrd: str | None = None) -> dict[str, Any]:
    """Build the case's world, run its mission (in a worker process) and return the
    record; never raises."""
    rec = _record(case)
    wall0 = time.perf_counter()
    try:
        from navexec.executive.runner import RunOptions, run
        from navexec.executive.scenarios import crash_fields, summary_fields
        from navexec.hardware.sim import worldgen
        from navexec.hardware.sim.sim_robot import Disturbances
        from navexec.hardware.sim.world import load_world
        from navexec.nav_stack.config import load_profile

        robot = missions.path(*ROBOTS[case.robot].split("/"))
        firm = case.people == "firm"
        blockers: dict[str, float] = {}
        with tempfile.TemporaryDirectory(prefix="navexec-zoo-") as tmp:
            folder = Path(tmp)
            world = None
            if case.source == "narrow_door":
                fp = load_profile(robot).footprint
                mission, world, _, _ = _narrow_door_setup(case, folder, np.asarray(fp, float))
            elif case.source == "generated":
                gw = worldgen.generate(case.world, case.seed, folder)
                mission = gw.mission
                if firm:
                    world = load_world(gw.world)
                    person = _blocker(world, gw, case.seed)
                    if person is not None:
                        world = world.with_changes(people=[*world.people, person])
                        blockers = {person.name: BLOCKER_HOLD}
                        rec["blocker"] = True
            else:
                mission = missions.path(*ZOO_DIR.split("/"), case.world,
                                        f"{case.world}_mission.yaml")
            names = None
            if firm:
                if world is None:
                    from navexec.executive.mission import load_mission

                    world = load_world(load_mission(mission).world)
                fp = np.asarray(load_profile(robot).footprint, float)
                names = firm_people(world, fp) | set(blockers)
                rec["firm"] = sorted(names)
            dist = Disturbances(firm_people=firm, firm_names=frozenset(names or ()),
                                blockers=blockers)
            opts = RunOptions(mission=Path(mission), robot=robot, seed=case.seed,
                              progress=False, disturbances=dist, world_override=world,
                              rrd=Path(rrd) if rrd else None)
            s = run(opts).summary
        rec.update(summary_fields(s))
    except NoNarrowDoorError as exc:  # no such case in this world: skipped, not counted
        rec.update(skipped=str(exc), reason=f"skipped: {exc}")
    except Exception as exc:  # a crash is a result too: it is reported, not raised
        rec.update(crash_fields(exc))
    rec["wall_time_s"] = time.perf_counter() - wall0
    rec["met"], rec["why"] = (None, rec["reason"]) if rec.get("skipped") else judge(case, rec)
    return rec


@dataclass(frozen=True)
class ZooJob:
    """A case for the pool of :func:`executive.scenarios.run_jobs` (``rrd``: record it)."""

    case: ZooCase
    rrd: str | None = None

    @property
    def name(self) -> str:
        return self.case.name

    @property
    def seed(self) -> int:
        return self.case.seed

    @property
    def wall_s(self) -> float:
        return self.case.wall_s

    def run(self) -> dict[str, Any]:
        return run_case(self.case, self.rrd)

    def crashed(self, why: str) -> dict[str, Any]:
        rec = _record(self.case)
        rec.update(reason=why, error=why, met=False, why="the run crashed")
        return rec


def jobs_for(zoo_cases: Sequence[ZooCase], rrd_dir: Path | None = None) -> list[ZooJob]:
    """A job per case; with ``rrd_dir``, the first case of each row is recorded there."""
    out, recorded = [], set()
    for c in zoo_cases:
        rrd = None
        if rrd_dir is not None and c.row not in recorded:
            recorded.add(c.row)
            rrd = str(Path(rrd_dir) / f"zoo_{c.row}_{c.robot}_{c.people}_{c.seed}.rrd")
        out.append(ZooJob(c, rrd))
    return out


# --------------------------------------------------------------------------- the report


def summarise(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The report: per cell and per table entry (row x robot x people), and totals."""
    from navexec.executive.scenarios import _mean

    skipped = [r for r in records if r.get("skipped")]
    records = [r for r in records if not r.get("skipped")]
    cells: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        cells.setdefault(r["cell"], []).append(r)
    cell_reports = []
    for name, recs in cells.items():
        met = sum(1 for r in recs if r["met"])
        cell_reports.append({
            "cell": name, "row": recs[0]["row"], "robot": recs[0]["robot"],
            "people": recs[0]["people"], "feasible": recs[0]["feasible"], "runs": len(recs),
            "seeds": [r["seed"] for r in recs],
            "successes": sum(1 for r in recs if r["success"]), "met": met,
            "collisions": sum(int(r["collisions"] or 0) for r in recs),
            "mean_sim_time_s": _mean(r["sim_time_s"] for r in recs),
            "mean_wall_time_s": _mean(r["wall_time_s"] for r in recs),
            "mean_recoveries": _mean(r["recoveries"] for r in recs),
            "failures": [{"seed": r["seed"], "reason": r["reason"], "why": r["why"],
                          "legs_reached": r.get("legs_reached"), "legs": r.get("legs")}
                         for r in recs if not r["met"]],
        })
    feasible = [r for r in records if r["feasible"]]
    infeasible = [r for r in records if not r["feasible"]]
    ok_f = sum(1 for r in feasible if r["met"])
    rate = ok_f / len(feasible) if feasible else 0.0
    collisions = sum(int(r["collisions"] or 0) for r in records)
    ok = (bool(records) and rate >= 0.99 and collisions == 0
          and all(r["met"] for r in infeasible))
    return {
        "ok": ok,
        "cells": cell_reports,
        "totals": {
            "runs": len(records), "feasible_runs": len(feasible), "feasible_met": ok_f,
            "feasible_rate": rate, "infeasible_runs": len(infeasible),
            "infeasible_met": sum(1 for r in infeasible if r["met"]),
            "collisions": collisions,
            "skipped": [{"cell": r["cell"], "seed": r["seed"], "why": r["skipped"]}
                        for r in skipped],
        },
    }


def format_table(report: dict[str, Any]) -> str:
    """Rows (kinds, buildings, narrow doors) x columns (robot / people): met of runs."""
    cols = [(r, p) for r in ROBOTS for p in PEOPLE]
    by = {(c["row"], c["robot"], c["people"]): c for c in report["cells"]}
    rows = list(dict.fromkeys(c["row"] for c in report["cells"]))
    head = f"{'world':<16}" + "".join(f"{r + ' / ' + p:>20}" for r, p in cols) + "  coll"
    lines = [head, "-" * len(head)]
    for row in rows:
        line = f"{row:<16}"
        coll = 0
        for r, p in cols:
            c = by.get((row, r, p))
            line += f"{(str(c['met']) + '/' + str(c['runs'])) if c else '-':>20}"
            coll += c["collisions"] if c else 0
        lines.append(line + f"  {coll:>4}")
    notes = []
    for c in report["cells"]:
        for f in c["failures"]:
            legs = f" (legs {f['legs_reached']}/{f['legs']})" if f.get("legs") else ""
            notes.append(f"  {c['cell']} seed {f['seed']}: {f['why']}: {f['reason']}{legs}")
    if notes:
        lines += ["", "not met:", *notes]
    t = report["totals"]
    if t.get("skipped"):
        lines += ["", "skipped (no such case in the world):",
                  *(f"  {k['cell']} seed {k['seed']}: {k['why']}" for k in t["skipped"])]
    lines += ["", f"feasible {t['feasible_met']}/{t['feasible_runs']} "
                  f"({100 * t['feasible_rate']:.1f} %), infeasible failed cleanly "
                  f"{t['infeasible_met']}/{t['infeasible_runs']}, collisions "
                  f"{t['collisions']}: {'PASS' if report['ok'] else 'FAIL'}"]
    return "\n".join(lines)


def run_zoo(zoo_cases: Sequence[ZooCase], workers: int, rrd_dir: Path | None = None,
            progress: bool = True, cluster: str | None = None) -> dict[str, Any]:
    """Run the cases on ``workers`` processes (or as tasks on the Dask cluster at
    ``cluster``) and return the report (JSON-ready)."""
    from navexec.executive.bench import machine_info
    from navexec.executive.scenarios import progress_line, run_jobs

    wall0 = time.perf_counter()
    records = run_jobs(jobs_for(zoo_cases, rrd_dir), workers,
                       progress_line if progress else None, cluster=cluster)
    report = summarise(records)
    report.update(suite="zoo", jobs=workers, machine=machine_info(), runs=records)
    report["totals"]["wall_time_s"] = time.perf_counter() - wall0
    return report
