"""Scenario tests: the real executive against the twins, checking outcomes.

Each runs a mission in the simulator (lockstep, as fast as it goes) and checks what
happened in the simulated world: goals reached within tolerance, no collision, the
robot stopped in time, the mission's reason when it fails.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from navexec import missions
from navexec.executive.runner import RunOptions, run
from navexec.hardware.sim.sim_robot import Disturbances
from navexec.hardware.sim.world import FloorCode, load_world
from navexec.nav_stack.geometry import Pose2D

pytestmark = pytest.mark.slow

LAB = missions.path("worlds", "lab", "lab.yaml")
XY_TOL, YAW_TOL = 0.05, 0.05
# The estimate decides "reached", but it is refined against the map at rest and the
# controller aims inside the tolerances (goal_aim): the true pose must be within them too.
TRUE_XY, TRUE_YAW = XY_TOL, YAW_TOL


def write_mission(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "mission.yaml"
    p.write_text(f"mission: test\nworld: {LAB}\n{body}")
    return p


GOTO_3 = """
steps:
  - localise_qr: {timeout: 30}
  - goto: {pose: [4.6, 2.55, 0.0], frame: map, timeout: 120}
max_time: 200
"""


def check_success(s: dict, legs: int | None = None) -> None:
    assert s["success"], s["reason"]
    assert s["collisions"] == 0
    if legs is not None:
        assert len(s["legs"]) == legs
    for leg in s["legs"]:
        assert leg["reached"]
        assert leg["error_xy_m"] <= XY_TOL + 1e-9 and leg["error_yaw_rad"] <= YAW_TOL + 1e-9
        ex, eyaw = leg["true_error"]
        assert ex <= TRUE_XY and eyaw <= TRUE_YAW, leg


# Issue 7's acceptance was seeds 0-9; CI drives two of them (a full tour each, a
# minute of CPU on a loaded machine), and the matrix's reference/people cell the rest
# (`navexec scenarios --only 'reference/people' --seeds 10`).
@pytest.mark.parametrize("seed", range(2))
def test_reference_mission_with_people(seed):
    res = run(RunOptions(seed=seed, progress=False))
    check_success(res.summary, legs=4)
    assert res.summary["min_clearance_m"] > 0.0


def test_plc_link_drop_mid_leg(tmp_path):
    drop = (12.0, 14.0)
    res = run(RunOptions(mission=write_mission(tmp_path, GOTO_3), progress=False,
                         disturbances=Disturbances(link_drops=[drop])))
    check_success(res.summary)
    truth = res.robot.truth
    # The PLC's own watchdog stopped the wheels: no motion from 150 ms + the
    # deceleration after the cut until the link was back.
    moving = [(t, p) for t, p in truth.poses if drop[0] + 0.8 <= t <= drop[1]]
    xs = np.array([[p.x, p.y] for _, p in moving])
    assert np.ptp(xs, axis=0).max() < 0.01
    kinds = [e["event"] for e in res.summary["watchdog_events"]]
    assert any("PLC link" in k for k in kinds) and any("resumed" in k for k in kinds)


def test_lidar_silent_safe_stop_then_resume(tmp_path):
    silent = (10.0, 13.0)
    res = run(RunOptions(mission=write_mission(tmp_path, GOTO_3), progress=False,
                         disturbances=Disturbances(lidar_silent=[silent])))
    check_success(res.summary)
    cmds = res.robot.truth.plc_commands
    moving_before = [vx for t, vx, _ in cmds if silent[0] - 1.0 <= t < silent[0]]
    assert max(abs(v) for v in moving_before) > 50.0  # it was driving (mm/s)
    zero_at = next(t for t, vx, vth in cmds if t >= silent[0] and vx == 0.0 and vth == 0.0)
    assert zero_at - silent[0] <= 0.5
    assert all(vx == 0.0 for t, vx, _ in cmds if zero_at <= t < silent[1])
    events = [e["event"] for e in res.summary["watchdog_events"]]
    assert any("lidar silent" in e for e in events)


def test_a_robot_pushed_aside_relocalises_nearby_and_completes(tmp_path):
    """Pushed 0.3 m sideways and turned 6 degrees mid-leg (the odometry sees none of it):
    the scans no longer fit the map from the estimate, a pose nearby fits them, the
    localiser takes it, and the leg ends within tolerance."""
    res = run(RunOptions(mission=write_mission(tmp_path, GOTO_3), progress=False,
                         disturbances=Disturbances(carried=[(8.0, (0.0, 0.3, 0.1))])))
    check_success(res.summary)
    events = [e["event"] for e in res.summary["events"]]
    assert any(e.startswith("relocalised nearby: pose jump 0.3") for e in events), events


def test_a_robot_carried_off_stops_and_the_mission_fails_as_lost(tmp_path):
    """Carried 1.5 m back along its way: once the localisation has been unsure for
    loc_grace (3 s) the robot holds still, and lost_timeout (here 10 s) later the
    mission ends as lost instead of standing until its time limit."""
    params = tmp_path / "lost.yaml"
    params.write_text("navigation:\n  navexec:\n    guards: {lost_timeout: 10.0}\n")
    carried = 8.0
    res = run(RunOptions(mission=write_mission(tmp_path, GOTO_3), progress=False,
                         params=(params,),
                         disturbances=Disturbances(carried=[(carried, (-1.5, 0.0, 0.0))])))
    s = res.summary
    assert not s["success"] and s["reason"].startswith("lost: the localisation was not "
                                                       "confident")
    assert s["collisions"] == 0
    ended = res.robot.truth.poses[-1][0]
    assert ended - carried <= 3.0 + 10.0 + 1.5
    # Held from the safe stop (loc_grace and the braking after it) to the end.
    assert _held_still(res, carried + 3.0 + 1.5, ended)


def _held_still(res, t0: float, t1: float) -> bool:
    held = [p for t, p in res.robot.truth.poses if t0 <= t <= t1]
    return len(held) > 10 and max(a.distance_to(b) for a, b in itertools.pairwise(held)) < 1e-9


def test_emergency_stop_released_waits_for_the_reset_then_completes(tmp_path):
    """Press at 11 s, release at 14 s: no motion for the 10 s after the release, until
    the operator resets at 24 s; then the mission goes on where it was and completes."""
    estop, reset = (11.0, 14.0), 24.0
    res = run(RunOptions(mission=write_mission(tmp_path, GOTO_3), progress=False,
                         disturbances=Disturbances(estops=[estop], resets=[reset])))
    check_success(res.summary)
    assert _held_still(res, estop[0] + 0.05, reset)
    moved = [t for (t, a), (_, b) in itertools.pairwise(res.robot.truth.poses)
             if t > reset and a.distance_to(b) > 1e-6]
    assert moved and moved[0] - reset < 3.0  # it went on soon after the reset
    events = [e["event"] for e in res.summary["watchdog_events"]]
    assert any("emergency stop: waiting for a deliberate reset" in e for e in events), events
    assert any("resumed" in e for e in events)


def test_emergency_stop_reset_by_the_plcs_reset_button(tmp_path):
    robot = tmp_path / "robot.yaml"
    robot.write_text(missions.path("robots", "reference.yaml").read_text().replace(
        'reset_button_symbol: ""', "reset_button_symbol: GVL.estop_reset"))
    mission = write_mission(tmp_path, GOTO_3 + f"robot: {robot}\n")
    res = run(RunOptions(mission=mission, progress=False, disturbances=Disturbances(
        estops=[(11.0, 14.0)], reset_button=[(12.0, 12.5), (20.0, 20.3)])))
    check_success(res.summary)
    # the press while the e-stop was still down did nothing; the one after it reset it
    assert _held_still(res, 11.05, 20.0)


def test_emergency_stop_auto_reset_is_a_bench_option(tmp_path):
    robot = tmp_path / "robot.yaml"
    robot.write_text(missions.path("robots", "reference.yaml").read_text().replace(
        "estop_auto_reset: false", "estop_auto_reset: true"))
    mission = write_mission(tmp_path, GOTO_3 + f"robot: {robot}\n")
    res = run(RunOptions(mission=mission, progress=False,
                         disturbances=Disturbances(estops=[(11.0, 14.0)])))
    check_success(res.summary)
    assert _held_still(res, 11.05, 14.0)
    assert not _held_still(res, 14.0, 24.0)  # it went on by itself


def test_malformed_code_on_the_floor_is_ignored(tmp_path):
    world = load_world(LAB)
    # Beside the initial_pos code under the camera at the start, where the first goal
    # is fetched.
    bad = FloorCode("goal 3.0 north 0 map", Pose2D(1.535, 1.38, 0.05), 0.06)
    world = world.with_changes(codes=[*world.codes, bad], shown_codes=["goal 4.6 2.55 0 map"])
    body = ("steps:\n  - localise_qr: {timeout: 30}\n"
            "  - qr_tour: {first_goal: shown, until: legs, legs: 1}\nmax_time: 200\n")
    res = run(RunOptions(mission=write_mission(tmp_path, body), progress=False,
                         world_override=world))
    check_success(res.summary, legs=1)
    assert any("goal 3.0 north 0 map" in w and "not a number" in w
               for w in res.summary["warnings"]), res.summary["warnings"]


HOSTILE_SHOWN = ["goal 1e308 0 0 map", "goal nan 1 0 map", "initial_pos 1 2 inf",
                 "goal 40 0 0 map"]


def test_hostile_codes_are_reported_and_the_reference_mission_completes():
    """Codes that overflow, are not numbers or lie off the map, shown to the camera and
    on the floor beside the start code, are each reported and ignored."""
    world = load_world(LAB)
    off_map = FloorCode("initial_pos 60 60 0", Pose2D(1.535, 1.38, 0.05), 0.06)
    world = world.with_changes(codes=[*world.codes, off_map],
                               shown_codes=[*HOSTILE_SHOWN, *world.shown_codes])
    # each shown for 5 s (of the person's default 8), so all fit in the fetch timeout
    res = run(RunOptions(progress=False, world_override=world,
                         disturbances=Disturbances(shown_for=5.0)))
    check_success(res.summary, legs=4)
    warnings = res.summary["warnings"]
    for text in [*HOSTILE_SHOWN, "initial_pos 60 60 0"]:
        assert sum(text in w for w in warnings) == 1, (text, warnings)
    assert any("goal 40 0 0 map" in w and "outside the map" in w for w in warnings)


def test_blocked_passage_then_open_is_recovered_from_or_driven_round():
    """missions/recoveries.yaml: the passage and the door are blocked for the first 45 s.
    The robot gets through either after recovering (the cart in the passage gone) or
    round by the north corridor and the door (open by the time it gets there)."""
    res = run(RunOptions(mission=missions.path("recoveries.yaml"), progress=False))
    s = res.summary
    check_success(s, legs=2)
    detour = any(p.y > 4.6 for _, p in res.robot.truth.poses)
    assert len(s["recoveries"]) >= 1 or detour


def test_coming_at_the_passage_from_the_side_it_lines_up_and_drives_it_straight(tmp_path):
    """From north of the tight passage (as after the recoveries mission's detour), the
    path bends 90° into it 0.6 m before the mouth: driven by DWA the long body swung
    in at an angle and wedged. It stops on the axis first, turns, and follows the
    axis through (nav_stack.approach)."""
    body = ("steps:\n  - localise_qr: {timeout: 30}\n"
            "  - goto: {pose: [5.3, 3.7, -1.5708], frame: map, timeout: 120}\n"
            "  - goto: {pose: [9.3, 2.55, 0.0], frame: map, timeout: 200}\n"
            "max_time: 400\n")
    res = run(RunOptions(mission=write_mission(tmp_path, body), progress=False))
    s = res.summary
    check_success(s, legs=2)
    assert any("lined up for the passage" in e["event"] for e in s["events"]), s["events"]
    inside = [p for _, p in res.robot.truth.poses if 6.0 + 0.76 <= p.x <= 7.5]  # all in
    assert inside
    assert max(abs(p.y - 2.525) for p in inside) < 0.04
    assert max(abs(math.remainder(p.theta, 2 * math.pi)) for p in inside) < 0.06


def test_goal_code_only_partly_in_view_on_arrival_is_found(tmp_path):
    """At point 2 the next code lies 21.5 cm ahead of the robot's axis, half out of the
    camera's view (which reaches 0.21 m ahead): the robot searches and reads it."""
    world = load_world(LAB)
    codes = [c for c in world.codes if c.text != "goal 9.3 2.55 0 map"]
    half = FloorCode("goal 5.6 2.55 0 map", Pose2D(4.6 + 0.215, 2.55, 0.0), 0.06)
    world = world.with_changes(codes=[*codes, half])
    body = ("steps:\n  - localise_qr: {timeout: 30}\n"
            "  - qr_tour: {first_goal: shown, until: legs, legs: 2, fetch_timeout: 40}\n"
            "max_time: 300\n")
    res = run(RunOptions(mission=write_mission(tmp_path, body), progress=False,
                         world_override=world))
    check_success(res.summary, legs=2)
    assert res.summary["legs"][1]["goal"][:2] == pytest.approx([5.6, 2.55])


def test_safe_stops_do_not_restart_a_steps_timeout(tmp_path):
    """No code to localise from, and the lidar falls silent four times: the 8 s
    localise_qr step still fails 8 s of mission time after it began."""
    world = load_world(LAB)
    world = world.with_changes(codes=[c for c in world.codes
                                      if not c.text.startswith("initial_pos")])
    silent = [(1.0, 2.0), (3.0, 4.0), (5.0, 6.0), (7.0, 7.8)]
    body = "steps:\n  - localise_qr: {timeout: 8}\nmax_time: 100\n"
    res = run(RunOptions(mission=write_mission(tmp_path, body), progress=False,
                         world_override=world, disturbances=Disturbances(lidar_silent=silent)))
    s = res.summary
    assert not s["success"] and "no whole initial_pos code seen within 8 s" in s["reason"]
    stops = [e for e in s["watchdog_events"] if "lidar silent" in e["event"]]
    assert len(stops) >= 3  # the safe stops happened
    assert s["sim_time_s"] <= 8.0 + 1.0  # the first tick, the tick that sees it, the end


#: A goal the map leaves open but an unmapped box covers (the lab's point 3): only
#: the lidar can tell it is unreachable, so the recoveries get their turn.
WALLED_GOAL = (9.3, 2.55)


def _walled_in_lab(half: float = 0.3):
    """The lab with an unmapped box on ``WALLED_GOAL``."""
    from navexec.hardware.sim.world import rect_polygon

    x, y = WALLED_GOAL
    world = load_world(missions.path("worlds", "lab", "lab.yaml"))
    return world.with_obstacle(rect_polygon(x - half, y - half, x + half, y + half))


def run_unreachable(tmp_path: Path, timeout: float, budget: int, wait_time: float,
                    on_map: bool = False) -> dict:
    """The summary of a goto no plan reaches, after localising, with the recoveries
    clear_costmap, wait, spin_90: a goal under an unmapped box, or (``on_map``)
    one inside a desk of the lab's map."""
    goal = "[8.6, 6.0, 0.0]" if on_map else f"[{WALLED_GOAL[0]}, {WALLED_GOAL[1]}, 0.0]"
    body = ("steps:\n  - localise_qr: {timeout: 30}\n"
            f"  - goto: {{pose: {goal}, frame: map, timeout: {timeout}}}\n"
            "recovery: {behaviours: [clear_costmap, wait, spin_90], "
            f"budget: {budget}, wait_time: {wait_time}}}\nmax_time: 300\n")
    world = None if on_map else _walled_in_lab()
    return run(RunOptions(mission=write_mission(tmp_path, body), progress=False,
                          world_override=world)).summary


def test_recoveries_do_not_restart_a_legs_timeout(tmp_path):
    """A goal under an unmapped box with a 20 s leg timeout and a budget of 8
    recoveries: the leg ends on its timeout, counted across the recoveries, not on the
    budget."""
    s = run_unreachable(tmp_path, timeout=20, budget=8, wait_time=4)
    assert not s["success"] and "leg timed out after 20 s" in s["reason"], s["reason"]
    localised = next(e["t"] for e in s["events"] if "localised from" in e["event"])
    assert s["sim_time_s"] <= localised + 20.0 + 0.5
    assert len(s["recoveries"]) < 8 and s["collisions"] == 0


def test_a_goal_only_the_lidar_sees_blocked_fails_cleanly_after_the_budget(tmp_path):
    s = run_unreachable(tmp_path, timeout=260, budget=3, wait_time=2)
    assert not s["success"] and "cannot be reached on the map" not in s["reason"]
    assert "gave up after 3 recoveries" in s["reason"], s["reason"]
    assert [r["kind"] for r in s["recoveries"]] == ["clear_costmap", "wait", "spin_90"]
    assert s["collisions"] == 0
    assert s["sim_time_s"] < 300  # it gave up; it did not time out


def test_a_goal_the_map_itself_closes_off_fails_at_once_without_recoveries(tmp_path):
    """A goal inside a desk of the map: no recovery can open a wall, so the leg fails
    as soon as no plan comes, with the reason."""
    s = run_unreachable(tmp_path, timeout=200, budget=3, wait_time=2, on_map=True)
    assert not s["success"] and s["collisions"] == 0
    assert "the goal cannot be reached on the map" in s["reason"], s["reason"]
    assert "lies in a wall" in s["reason"] and "gave up after" not in s["reason"]
    assert s["recoveries"] == []
    localised = next(e["t"] for e in s["events"] if "localised from" in e["event"])
    assert s["sim_time_s"] - localised < 10.0


def test_closest_reachable_drives_up_to_the_unreachable_goal_then_gives_up(tmp_path):
    """A goal under an unmapped box: no plan, so the robot drives to the
    reachable point closest to it, looks round there, and only then gives up
    (limitation 2)."""
    body = ("steps:\n  - localise_qr: {timeout: 30}\n"
            f"  - goto: {{pose: [{WALLED_GOAL[0]}, {WALLED_GOAL[1]}, 0.0], frame: map, "
            "timeout: 300}\n"
            "recovery: {behaviours: [closest_reachable], budget: 1}\n"
            "max_time: 400\n")
    res = run(RunOptions(mission=write_mission(tmp_path, body), progress=False,
                         world_override=_walled_in_lab()))
    s = res.summary
    assert not s["success"] and "gave up after 1 recoveries" in s["reason"]
    assert s["collisions"] == 0
    assert any("closest reachable point" in e["event"] for e in s["events"]), s["events"]
    _, end = res.robot.truth.poses[-1]
    # it drove toward the desk (from 7.3 m away; alice walking the corridor may stop it)
    assert math.hypot(end.x - WALLED_GOAL[0], end.y - WALLED_GOAL[1]) < 3.5
    assert s["sim_time_s"] < 200


def test_the_estimate_deals_the_runs_longest_first_and_never_beats_the_longest_run():
    from navexec.executive.scenarios import RUN_OVERHEAD_S, estimate_wall_s

    each = RUN_OVERHEAD_S
    # the longest run bounds it, however many processes
    assert estimate_wall_s([100, 1, 1, 1], jobs=4, cores=4) == pytest.approx(100 + each)
    # four equal runs on two processes: two after two
    assert estimate_wall_s([10] * 4, jobs=2, cores=2) == pytest.approx(2 * (10 + each))
    # processes beyond the cores share them: no faster
    assert estimate_wall_s([10] * 4, jobs=8, cores=2) == pytest.approx(2 * (10 + each))
    # longest first: 6 | 4+2 beats the 6+2 | 4 of dealing in order
    assert estimate_wall_s([4, 2, 6], jobs=2, cores=2) == pytest.approx(6 + 2 * each)


def test_the_matrix_estimate_counts_every_seed_and_is_said_as_a_rough_figure():
    from navexec.executive.scenarios import RUN_OVERHEAD_S, Matrix, cells, format_estimate

    quick = cells(quick=True)
    m = Matrix(quick, seeds=3, jobs=1)
    assert m.estimate_s() == pytest.approx(
        3 * sum(c.mission.wall_s + RUN_OVERHEAD_S for c in quick))
    assert format_estimate(4.0) == "roughly 5 s"
    assert format_estimate(94.0) == "roughly 2 min"
    assert format_estimate(3600.0) == "roughly 60 min"


def test_an_empty_kernel_cache_adds_the_compile_time_and_says_so(tmp_path, monkeypatch):
    from navexec.executive.scenarios import (
        COMPILE_S,
        estimate_message,
        estimate_wall_s,
        format_estimate,
    )

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    walls = [6.0, 3.0]
    cold = estimate_message(walls, 2)
    assert cold.startswith(format_estimate(estimate_wall_s(walls, 2) + COMPILE_S))
    assert "compiling the numba kernels" in cold
    (tmp_path / "nav_stack" / "__pycache__").mkdir(parents=True)
    (tmp_path / "nav_stack" / "__pycache__" / "kernels.f-1.py311.nbi").write_bytes(b"")
    assert estimate_message(walls, 2) == format_estimate(estimate_wall_s(walls, 2))
