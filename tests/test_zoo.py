"""The zoo suite (``navexec scenarios --suite zoo``): its cases, its infeasible doors,
its judgement and report, and one infeasible run end to end."""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest

from navexec import missions
from navexec.executive import cli, zoo
from navexec.hardware.sim import worldgen
from navexec.hardware.sim.world import load_world
from navexec.nav_stack.config import load_profile


def test_fifty_report_seeds_cover_every_kind_robot_and_people_and_never_the_tune_range():
    cases = zoo.cases("report", with_buildings=False)
    gen = [c for c in cases if c.source == "generated"]
    assert len(gen) == 50 and {c.seed for c in gen} == set(zoo.REPORT_SEEDS)
    assert not {c.seed for c in cases} & (set(zoo.TUNE_SEEDS) | set(zoo.VALIDATION_SEEDS))
    combos = Counter((c.world, c.robot, c.people) for c in gen)
    every = set(itertools.product(worldgen.KINDS, zoo.ROBOTS, zoo.PEOPLE))
    assert set(combos) == every and min(combos.values()) >= 4
    narrow = [c for c in cases if c.source == "narrow_door"]
    assert len(narrow) == 10 and not any(c.feasible for c in narrow)
    assert {c.robot for c in narrow} == set(zoo.ROBOTS)
    full = zoo.cases("tune", seeds=3, full=True, with_buildings=False)
    assert len([c for c in full if c.source == "generated"]) == 3 * 4
    names = [(c.name, c.seed) for c in zoo.cases("report")]
    assert len(names) == len(set(names))  # the pool's records are keyed by them


def test_every_shipped_building_runs_with_both_robots_and_both_kinds_of_people():
    shipped = zoo.buildings()
    assert shipped  # missions/worlds/zoo holds the real buildings
    runs = [c for c in zoo.cases("report", seeds=1) if c.source == "building"]
    assert Counter(c.world for c in runs) == dict.fromkeys(shipped, 4)


@pytest.mark.parametrize("robot", list(zoo.ROBOTS))
def test_a_narrowed_door_closes_off_the_goal_behind_it_for_that_robot(robot, tmp_path):
    fp = np.asarray(load_profile(missions.path(*zoo.ROBOTS[robot].split("/"))).footprint)
    case = zoo.ZooCase("narrow_door", "office", 1000, robot, "polite")
    mission, narrowed, pose, start = zoo._narrow_door_setup(case, tmp_path, fp)
    text = mission.read_text()
    assert "goto" in text and "localise_qr" in text and f"{pose.x:.3f}" in text
    gw_world = load_world(tmp_path / "office_1000.yaml")
    assert not narrowed.collides(fp, pose, 0.0, 0.05)  # the goal itself is free
    assert worldgen.poses_connected(gw_world, [start, pose], fp)  # open before
    assert not worldgen.poses_connected(narrowed, [start, pose], fp)  # closed after
    assert (narrowed.grid.data != gw_world.grid.data).sum() > 0
    gap = zoo.door_gap(fp, narrowed.resolution)
    assert gap < np.ptp(fp[:, 1]) and gap < np.ptp(fp[:, 0])  # narrower than the body
    from navexec.nav_stack.costmap.grid import Costmap2D
    from navexec.nav_stack.reachability import DiscReach

    reach = DiscReach(Costmap2D(np.where(narrowed.grid.data == 100, 254, 0).astype(np.uint8),
                                narrowed.resolution, narrowed.grid.origin[:2], "map"), fp)
    assert reach.connected(start, pose) is False  # certain: what the robot is told


def _rec(**kw):
    rec = {"success": False, "reason": None, "collisions": 0, "error": None,
           "sim_time_s": 10.0}
    rec.update(kw)
    return rec


def test_judge_feasible_runs_and_infeasible_doors():
    ok = zoo.ZooCase("generated", "office", 1, "reference", "firm")
    door = zoo.ZooCase("narrow_door", "office", 1, "burger", "polite")
    assert zoo.judge(ok, _rec(success=True)) == (True, "")
    assert zoo.judge(ok, _rec(success=True, collisions=1)) == (False, "1 collision(s)")
    assert zoo.judge(ok, _rec(reason="leg timed out")) == (False, "failed")
    why = "the goal cannot be reached on the map: the body does not fit the map at (1, 2)"
    assert zoo.judge(door, _rec(reason=why)) == (True, "")
    assert zoo.judge(door, _rec(reason=why, sim_time_s=75.0))[0] is False
    assert zoo.judge(door, _rec(reason="no progress; gave up after 5 recoveries"))[0] is False
    assert zoo.judge(door, _rec(success=True))[0] is False
    assert zoo.judge(door, _rec(reason=why, error="Boom"))[0] is False


def test_report_table_counts_met_runs_per_world_robot_and_people():
    def rec(case, met, coll=0):
        r = zoo._record(case)
        r.update(met=met, why="" if met else "failed", success=met, collisions=coll,
                 sim_time_s=100.0, wall_time_s=50.0, recoveries=0, reason=None if met else "x")
        return r

    a = zoo.ZooCase("generated", "office", 1, "reference", "polite")
    b = zoo.ZooCase("generated", "office", 2, "reference", "polite")
    c = zoo.ZooCase("generated", "warehouse", 3, "burger", "firm")
    d = zoo.ZooCase("narrow_door", "office", 1, "burger", "polite")
    report = zoo.summarise([rec(a, True), rec(b, False), rec(c, True), rec(d, True)])
    t = report["totals"]
    assert (t["feasible_runs"], t["feasible_met"], t["infeasible_met"]) == (3, 2, 1)
    assert not report["ok"]  # 2 of 3 is below 99 %
    table = zoo.format_table(report)
    office = next(line for line in table.splitlines() if line.startswith("office"))
    assert office.split()[1] == "1/2"
    assert "office/reference/polite seed 2: failed" in table
    assert zoo.summarise([rec(a, True), rec(c, True)])["ok"]
    assert not zoo.summarise([rec(a, True), rec(c, True, coll=1)])["ok"]


def test_zoo_flags_belong_to_the_zoo(capsys):
    assert cli.main(["scenarios", "--full", "--list"]) == 2
    assert "--suite zoo" in capsys.readouterr().err
    assert cli.main(["scenarios", "--suite", "zoo", "--quick"]) == 2
    assert cli.main(["scenarios", "--suite", "zoo", "--split", "tune", "--seeds", "5",
                     "--no-buildings", "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 5 + 1 and out[0].startswith("office/reference/polite")
    assert any(line.startswith("narrow_door/") and "infeasible" in line for line in out)


@pytest.mark.slow
def test_a_door_narrower_than_the_robot_fails_at_once_with_its_reason():
    """The infeasible case end to end: localise, then give up on the goal behind the
    narrowed door within a minute of mission time, without recoveries or a collision."""
    rec = zoo.run_case(zoo.ZooCase("narrow_door", "office", 1000, "reference", "polite"))
    assert rec["error"] is None, rec.get("traceback")
    assert rec["met"], (rec["why"], rec["reason"])
    assert "cannot be reached on the map" in rec["reason"]
    assert rec["sim_time_s"] < zoo.NARROW_FAIL_WITHIN and rec["recoveries"] == 0


@pytest.mark.parametrize("seed", [0, 6, 13])
def test_the_doorway_blocker_steps_out_and_leaves_along_the_hall_clear_of_walls(seed, tmp_path):
    gw = worldgen.generate("office", seed, tmp_path)
    world = load_world(gw.world)
    person = zoo._blocker(world, gw, seed)
    assert person is not None and person.mode == "leave"
    c, out, end = person.path
    door = min(gw.doors, key=lambda d: np.hypot(0.5 * (d.rect[0] + d.rect[2]) - c[0],
                                                 0.5 * (d.rect[1] + d.rect[3]) - c[1]))
    x0, y0, x1, y1 = door.rect
    assert x0 <= c[0] <= x1 and y0 <= c[1] <= y1  # they start in the doorway
    assert np.hypot(*(out - c)) == pytest.approx(zoo.BLOCKER_OUT)
    walk = np.hypot(*(end - out))
    assert 0.5 * zoo.BLOCKER_WALK - 1e-9 <= walk <= zoo.BLOCKER_WALK + 1e-9
    assert abs(np.dot(out - c, end - out)) < 1e-9  # they turn along the hall
    # they end up away from the door, and then leave the hall
    done = person.length / person.speed
    assert np.allclose(person.position_at(done - 1e-6), end, atol=1e-5)
    assert not np.allclose(person.position_at(done + 0.1), end)
    t = np.linspace(0.0, done - 1e-6, 200)
    cells = world.grid.world_to_cell(person.positions_at(t))
    room = world.room_for_key(0)
    assert (room[cells[:, 1], cells[:, 0]][1:] >= zoo.BLOCKER_CLEARANCE - 1e-9).all()


def _corridor(width: float):
    """A 12 m corridor ``width`` wide along x, a person pacing its centre line."""
    from navexec.hardware.sim.world import Person, World
    from navexec.nav_stack.maps import OCCUPIED, OccupancyGrid

    res = 0.05
    data = np.full((round((width + 0.2) / res), round(12.0 / res)), 0, dtype=np.int8)
    data[:2, :] = data[-2:, :] = OCCUPIED
    y = 0.5 * data.shape[0] * res
    pacer = Person("pat", 0.25, 0.6, np.array([[3.0, y], [9.0, y]]))
    return World(grid=OccupancyGrid(data, res), people=[pacer])


@pytest.mark.parametrize("width", [1.85, 2.6])
def test_a_person_is_firm_only_where_the_robot_has_room_to_pass_them(width):
    """Beside a pacer on a corridor's centre line the robot needs its width and
    PASS_CLEARANCE on both sides of it: 1.85 m is room for the Burger, not for the
    reference robot (0.64 m wide); 2.6 m is room for both."""
    world = _corridor(width)
    firm = {}
    for robot in zoo.ROBOTS:
        fp = np.asarray(load_profile(missions.path(*zoo.ROBOTS[robot].split("/"))).footprint)
        wide = fp[:, 1].max() - fp[:, 1].min()
        side = 0.5 * (width - 0.5)  # free on either side of the person (0.5 m across)
        assert (side >= wide + 2 * zoo.PASS_CLEARANCE) == bool(zoo.firm_people(world, fp))
        firm[robot] = bool(zoo.firm_people(world, fp))
    assert firm == ({"reference": False, "burger": True} if width < 2 else
                    {"reference": True, "burger": True})


def test_an_office_with_no_door_to_narrow_skips_its_narrow_door_case(monkeypatch):
    """Office 2000 has no door whose narrowing closes off a goal: its narrow-door run
    is skipped with the reason and left out of the counts, not a crash."""
    def no_door(case, folder, footprint):
        raise zoo.NoNarrowDoorError(f"office_{case.seed}: no door closes off a goal")

    monkeypatch.setattr(zoo, "_narrow_door_setup", no_door)
    case = zoo.ZooCase("narrow_door", "office", 2000, "reference", "polite", "report")
    rec = zoo.run_case(case)
    assert rec["skipped"] and rec["met"] is None and rec["error"] is None
    ok = dict(zoo._record(zoo.ZooCase("generated", "office", 2001, "burger", "polite")),
              success=True, met=True, why="")
    report = zoo.summarise([rec, ok])
    assert report["totals"]["runs"] == 1 and report["totals"]["infeasible_runs"] == 0
    assert report["totals"]["skipped"][0]["seed"] == 2000
    assert "skipped (no such case in the world)" in zoo.format_table(report)
