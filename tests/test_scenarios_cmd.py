"""``navexec scenarios``: the matrix table, the disturbances it builds, the verdict.

The fast tests check the pieces (cell table, seeded walkers, shifted codes, the
judgement of a run, the report); one slow test runs the CI slice (``--quick``)
through the real command in worker processes and checks its table, JSON and exit
code.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from navexec import missions
from navexec.executive import cli, scenarios
from navexec.executive.scenarios import (
    DISTURBANCES,
    MATRIX,
    MISSIONS,
    QUICK,
    Cell,
    add_walkers,
    judge,
    shift_goal_codes,
    summarise_cell,
)
from navexec.hardware.sim.world import load_world
from navexec.nav_stack.qr import CameraModel

LAB = missions.path("worlds", "lab", "lab.yaml")


def test_the_matrix_names_only_known_missions_and_disturbances() -> None:
    for mission, dists in MATRIX.items():
        assert mission in MISSIONS and set(dists) <= set(DISTURBANCES)
    names = [c.name for c in scenarios.cells()]
    assert len(names) == len(set(names))
    assert {"reference/partly_visible", "depot_patrol/odometry", "unreachable/none"} <= set(names)
    # partly_visible needs goal codes on the floor: only the QR tour has them.
    assert [n for n in names if n.endswith("/partly_visible")] == ["reference/partly_visible"]
    assert [c.name for c in scenarios.cells(quick=True)] == list(QUICK)
    assert [c.name for c in scenarios.cells(["*/link_drops"], quick=True)] == [
        "depot_short/link_drops"
    ]
    assert {c.name for c in scenarios.cells(["reference/*"])} == {
        f"reference/{d}" for d in MATRIX["reference"]
    }
    infeasible = [c for c in scenarios.cells() if not c.feasible]
    assert infeasible and all(c.mission.expect_reason for c in infeasible)


def test_shipped_missions_of_the_matrix_exist() -> None:
    for m in MISSIONS.values():
        assert (m.file is None) != (m.text is None)
        if m.file:
            assert missions.path(m.file).is_file()


def _record(**kw) -> dict:
    rec = {"success": True, "reason": None, "collisions": 0, "error": None}
    rec.update(kw)
    return rec


def test_judge_feasible_and_infeasible_runs() -> None:
    ok = Cell(MISSIONS["reference"], DISTURBANCES["none"])
    bad = Cell(MISSIONS["unreachable"], DISTURBANCES["none"])
    assert judge(ok, _record()) == (True, "")
    assert judge(ok, _record(success=False, reason="x"))[0] is False
    assert judge(ok, _record(collisions=2)) == (False, "2 collision(s)")
    assert judge(ok, _record(error="Boom"))[0] is False
    reason = ("the goal cannot be reached on the map: the goal (8.60, 6.00) lies in a wall or "
              "obstacle of the map")
    assert judge(bad, _record(success=False, reason=reason, sim_time_s=12.0)) == (True, "")
    slow = _record(success=False, reason=reason, sim_time_s=75.0)
    assert judge(bad, slow) == (False, "gave up after 75 s, not within 60 s")
    assert judge(bad, _record())[0] is False  # an infeasible mission must not succeed
    assert judge(bad, _record(success=False, reason=""))[1] == "failed without a reason"
    timed_out = _record(success=False, reason="mission time limit of 300 s reached")
    assert "time limit" in judge(bad, timed_out)[1]
    other = _record(success=False, reason="localisation failed: no code in view")
    assert "does not match" in judge(bad, other)[1]
    assert judge(bad, _record(success=False, reason=reason, collisions=1))[0] is False


def test_summary_and_table_of_a_cell() -> None:
    cell = Cell(MISSIONS["reference"], DISTURBANCES["people"])
    runs = [
        {"seed": 0, "success": True, "reason": None, "collisions": 0, "sim_time_s": 200.0,
         "wall_time_s": 60.0, "recoveries": 0, "met": True, "why": ""},
        {"seed": 1, "success": False, "reason": "no progress", "collisions": 1,
         "sim_time_s": 400.0, "wall_time_s": 90.0, "recoveries": 3, "met": False,
         "why": "1 collision(s)", "legs_reached": 1, "legs": 4},
    ]
    c = summarise_cell(cell, runs)
    assert (c["runs"], c["successes"], c["success_rate"], c["collisions"]) == (2, 1, 0.5, 1)
    assert c["mean_sim_time_s"] == 300.0 and c["mean_wall_time_s"] == 75.0
    assert c["mean_recoveries"] == 1.5 and c["reasons"] == {"no progress": 1}
    assert c["failures"] == [{"seed": 1, "reason": "no progress", "why": "1 collision(s)",
                              "legs_reached": 1, "legs": 4}]
    assert not c["ok"]
    report = {"cells": [c], "ok": False, "seeds": 2, "jobs": 2,
              "totals": {"cells": 1, "cells_ok": 0, "runs": 2, "wall_time_s": 90.0}}
    table = scenarios.format_table(report)
    row = next(line for line in table.splitlines() if line.startswith("reference/people"))
    assert row.split()[1:8] == ["success", "2", "50%", "50%", "1", "300.0", "75.0"]
    assert row.endswith("FAIL") and "1 x no progress" in table
    assert "seed 1: not met: 1 collision(s) (legs reached 1/4)" in table


def test_walkers_are_seeded_in_open_floor_away_from_the_goals() -> None:
    world = load_world(LAB)
    keep = [(world.robot_start.x, world.robot_start.y), *((p.x, p.y) for p in
                                                          world.points.values())]
    a = add_walkers(world, 4, seed=3, keep_off=keep)
    b = add_walkers(world, 4, seed=3, keep_off=keep)
    c = add_walkers(world, 4, seed=4, keep_off=keep)
    new = a.people[len(world.people):]
    assert len(new) == 4 and len(a.people) == len(world.people) + 4
    assert [p.path.tolist() for p in new] == [p.path.tolist() for p in b.people[2:]]
    assert [p.path.tolist() for p in new] != [p.path.tolist() for p in c.people[2:]]
    t = np.linspace(0.0, 120.0, 241)
    blocked = world.blocked_for_key((1 << len(world.timed_obstacles)) - 1)
    room = distance_transform_edt(~blocked) * world.grid.resolution  # m to the nearest wall
    for p in new:
        assert 2.0 <= np.linalg.norm(p.path[1] - p.path[0]) <= 6.0
        xy = p.positions_at(t)
        # Open floor: the walker's disc stays well clear of anything solid.
        cells = world.grid.world_to_cell(xy)
        assert np.all(room[cells[:, 1], cells[:, 0]] >= 0.7)
        for q in keep:
            assert np.min(np.hypot(*(xy - q).T)) >= scenarios.WALKER_KEEP_OFF - 0.05
    # The passage (0.95 m wide) and the rooms' doors never hold a walker.
    for p in new:
        xy = p.positions_at(t)
        assert not np.any((xy[:, 0] > 5.9) & (xy[:, 0] < 7.6) & (xy[:, 1] < 3.5))


def test_shifted_goal_codes_lie_across_the_camera_edge_on_arrival() -> None:
    world = load_world(LAB)
    shifted = shift_goal_codes(world, DISTURBANCES["partly_visible"].code_offset)
    cam = CameraModel()
    goals = [c for c in shifted.codes if c.text.startswith("goal")]
    assert len(goals) == 3
    assert [c for c in shifted.codes if c.text.startswith("initial_pos")] == [
        c for c in world.codes if c.text.startswith("initial_pos")]
    for before, after in zip(world.codes[1:], shifted.codes[1:], strict=True):
        arrival = before.pose  # the robot stops on the code, facing its heading
        px = cam.base_to_pixel(arrival.inverse().transform_points(after.corners()))
        inside = (px[:, 0] >= 0) & (px[:, 0] < cam.width) & (px[:, 1] >= 0) & (
            px[:, 1] < cam.height)
        assert 0 < inside.sum() < 4, px  # partly in view
        assert math.isclose(after.pose.distance_to(before.pose), 0.2, abs_tol=1e-9)


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["scenarios", "--seeds", "0"]) == 2
    assert cli.main(["scenarios", "--jobs", "0", "--quick"]) == 2
    assert cli.main(["scenarios", "--only", "nothing/*"]) == 2
    assert cli.main(["scenarios", "--first-seed", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--seeds: must be in [1, 100000]" in err and "no cell matches" in err
    assert "--first-seed: must be in [0, 4294967295]" in err
    assert "reference/none" in err  # the message lists the cells


def test_list_prints_the_cells(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["scenarios", "--list", "--only", "unreachable/*"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[:2] for line in out] == [
        [f"unreachable/{d}", "infeasible"] for d in MATRIX["unreachable"]]


@pytest.mark.slow
def test_quick_slice_through_the_command(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    out_json = tmp_path / "scenarios.json"
    code = cli.main(["scenarios", "--quick", "--jobs", "2", "--json", str(out_json)])
    captured = capsys.readouterr()
    report = json.loads(out_json.read_text())
    assert code == (0 if report["ok"] else 1)
    assert code == 0, captured.out
    assert [c["cell"] for c in report["cells"]] == list(QUICK)
    assert report["seeds"] == 1 and report["totals"]["runs"] == len(QUICK)
    by = {c["cell"]: c for c in report["cells"]}
    drops = by["depot_short/link_drops"]
    assert drops["success_rate"] == 1.0 and drops["collisions"] == 0 and drops["ok"]
    assert drops["mean_sim_time_s"] > 21.5  # it drove through the link drop at 20 s
    infeasible = by["unreachable/none"]
    assert infeasible["success_rate"] == 0.0 and infeasible["met_rate"] == 1.0
    (reason,) = infeasible["reasons"]
    assert "cannot be reached on the map" in reason and "gave up after" not in reason
    for r in report["runs"]:
        assert r["error"] is None and r["met"] and r["wall_time_s"] > 0
    lines = captured.out.splitlines()
    assert lines[0].split()[:4] == ["cell", "expect", "runs", "success"]
    row = next(line for line in lines if line.startswith("unreachable/none"))
    assert row.split()[1:5] == ["clean", "fail", "1", "0%"] and row.endswith("PASS")
    assert lines[-1].startswith("2/2 cells pass") and lines[-1].endswith("PASS")
    assert "[2/2]" in captured.err  # progress, one line per finished run


@pytest.mark.slow
def test_first_seed_shifts_the_seeds(tmp_path) -> None:
    """--first-seed 5 --seeds 2 runs seeds 5 and 6 (a release matrix split over
    machines): the infeasible cell, a few seconds a run."""
    out_json = tmp_path / "scenarios.json"
    cli.main(["scenarios", "--only", "unreachable/none", "--seeds", "2", "--first-seed", "5",
              "--jobs", "2", "--json", str(out_json)])
    report = json.loads(out_json.read_text())
    assert report["first_seed"] == 5 and report["seeds"] == 2
    assert sorted(r["seed"] for r in report["runs"]) == [5, 6]


def _group(pgid: int) -> list[int]:
    """Live processes in process group ``pgid`` (from /proc; zombies left out)."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_a_terminated_matrix_stops_its_runs_too() -> None:
    """SIGTERM to ``navexec scenarios`` (a kill, a CI timeout) exits 130 and stops the
    worker processes under way: none is left running the mission to its end."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "navexec.executive.cli", "scenarios", "--only", "depot_patrol/none",
         "--seeds", "2", "--jobs", "2"], start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while len(_group(proc.pid)) < 4 and time.monotonic() < deadline:  # + server, 2 runs
            time.sleep(0.2)
        assert len(_group(proc.pid)) >= 4, "the workers never started"
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)  # to the command only, not its group
        assert proc.wait(timeout=30) == 130
        deadline = time.monotonic() + 10.0
        while _group(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _group(proc.pid) == []
    finally:
        if _group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
