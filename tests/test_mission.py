"""Mission files: the shipped ones are valid; broken ones are rejected with reasons."""

from __future__ import annotations

import pytest

from navexec import missions
from navexec.executive import cli
from navexec.executive.mission import MissionError, load_mission, parse_mission_text

SHIPPED = sorted(missions.ROOT.glob("*.yaml"))


def test_there_are_shipped_missions():
    names = {p.name for p in SHIPPED}
    assert {"reference.yaml", "depot_patrol.yaml", "recoveries.yaml"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_missions_are_valid(path, capsys):
    m = load_mission(path)
    assert m.steps and m.world is not None and m.world.exists()
    assert cli.main(["validate", str(path)]) == 0
    assert cli.main(["tree", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Mission" in out and "SafeStop" in out and "CollisionMonitor" in out


BROKEN = {
    "yaml syntax": ("mission: x\nsteps: [\n", r"YAML syntax error at line"),
    "not a mapping": ("- a\n- b\n", r"must be a mapping, got list"),
    "no name": ("steps: [wait: {duration: 1}]\n", r"mission: is required"),
    "no steps": ("mission: x\n", r"steps: is required"),
    "empty steps": ("mission: x\nsteps: []\n", r"steps: must hold at least one step"),
    "unknown kind": ("mission: x\nsteps:\n  - goot: {pose: [1, 2, 0]}\n",
                     r"steps\[0\]\.goot: unknown step kind \(did you mean 'goto'\?\).*line 3"),
    "bad pose": ("mission: x\nsteps:\n  - goto: {pose: [1, 2]}\n",
                 r"steps\[0\]\.goto\.pose: must be a pose \[x, y, th\], got \[1, 2\] \(line 3\)"),
    "unknown frame": ("mission: x\nsteps:\n  - goto: {pose: [1, 2, 0], frame: world}\n",
                      r"goto\.frame: must be one of map, odom, base_link, got 'world'"),
    "negative timeout": ("mission: x\nsteps:\n  - localise_qr: {timeout: -5}\n",
                         r"localise_qr\.timeout: must be > 0.0, got -5"),
    "nan timeout": ("mission: x\nsteps:\n  - localise_qr: {timeout: .nan}\n",
                    r"localise_qr\.timeout: must be finite"),
    "unknown option": ("mission: x\nsteps:\n  - qr_tour: {untill: legs}\n",
                       r"qr_tour\.untill: unknown field \(did you mean 'until'\?\)"),
    "bad until": ("mission: x\nsteps:\n  - qr_tour: {until: forever}\n",
                  r"qr_tour\.until: must be one of return_to_start, no_more_codes, legs"),
    "repeat without steps": ("mission: x\nsteps:\n  - repeat: {times: 2}\n",
                             r"repeat\.steps: is required"),
    "repeat zero": ("mission: x\nsteps:\n  - repeat: {times: 0, steps: [wait: {duration: 1}]}\n",
                    r"repeat\.times: must be >= 1, got 0"),
    "bad recovery": ("mission: x\nsteps: [wait: {duration: 1}]\n"
                     "recovery: {behaviours: [spin_45]}\n",
                     r"recovery\.behaviours: \[0\] must be one of .*spin_45.*did you mean"),
    "negative budget": ("mission: x\nsteps: [wait: {duration: 1}]\nrecovery: {budget: -1}\n",
                        r"recovery\.budget: must be >= 0, got -1"),
    "missing world": ("mission: x\nworld: nowhere.yaml\nsteps: [wait: {duration: 1}]\n",
                      r"world: file not found: .*nowhere\.yaml"),
    "unknown top key": ("mission: x\nsetps: []\nsteps: [wait: {duration: 1}]\n",
                        r"setps: unknown field \(did you mean 'steps'\?\)"),
    "duplicate key": ("mission: x\nmission: y\nsteps: [wait: {duration: 1}]\n",
                      r"mission: given twice \(lines 1 and 2\)"),
    "huge pose": ("mission: x\nsteps:\n  - goto: {pose: [1e308, 0, 0]}\n",
                  r"goto\.pose: the pose x is 1e\+308 m, outside the allowed range "
                  r"\[-10000, 10000\] m \(line 3\)"),
    "heading in degrees": ("mission: x\nsteps:\n  - waypoints: {poses: [[1, 2, 90]]}\n",
                           r"poses: \[0\] the pose heading is 90 rad.*90 degrees is 1.5708"),
    "timeout of years": ("mission: x\nsteps:\n  - qr_tour: {leg_timeout: 1e9}\n",
                         r"qr_tour\.leg_timeout: must be <= 86400"),
    "two kinds in a step": ("mission: x\nsteps:\n"
                            "  - {wait: {duration: 1}, goto: {pose: [0,0,0]}}\n",
                            r"steps\[0\]: a step is a mapping with exactly one kind"),
}


@pytest.mark.parametrize("text,pattern", BROKEN.values(), ids=BROKEN.keys())
def test_broken_missions_are_rejected_with_reasons(tmp_path, text, pattern, capsys):
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(MissionError, match=pattern):
        load_mission(path)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err


def test_all_problems_reported_at_once():
    with pytest.raises(MissionError) as exc:
        parse_mission_text("mission: x\nsteps:\n  - goto: {pose: [1], frame: w}\n"
                           "  - wait: {}\nrecovery: {budget: x}\n", check_files=False)
    assert len(exc.value.problems) == 4


def test_defaults_fill_in():
    m = parse_mission_text("mission: x\nsteps:\n  - qr_tour: {}\n", check_files=False)
    (step,) = m.steps
    assert step.options["first_goal"] == "shown" and step.options["until"] == "return_to_start"
    assert m.recovery.budget == 6 and m.recovery.behaviours[0] == "clear_costmap"


OFF_MAP = f"""mission: x
world: {missions.path("worlds", "lab", "lab.yaml")}
steps:
  - goto: {{pose: [50, 2, 0]}}
  - waypoints: {{poses: [[1, 1, 0], [4, 30, 0]], frame: map}}
  - goto: {{pose: [50, 2, 0], frame: base_link}}
recovery: {{spin_speed: 3}}
"""


def test_what_the_map_and_robot_cannot_do_fails_validate_and_run(tmp_path, capsys):
    """The lab's map covers x -0.5..12.5, y -0.5..9.5 m; the reference robot turns at
    most 0.5 rad/s. ``validate`` and ``run`` refuse the same goals before moving."""
    path = tmp_path / "m.yaml"
    path.write_text(OFF_MAP)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "steps[0].goto.pose: the goal (50.000, 2.000) m lies outside the map" in err
    assert "steps[1].waypoints.poses[1]: the goal (4.000, 30.000) m" in err
    assert "poses[0]" not in err and "steps[2]" not in err  # on the map; relative frame
    assert "recovery.spin_speed: 3 rad/s is more than the robot's" in err
    assert cli.main(["run", str(path), "--max-sim-time", "5", "--quiet"]) == 2
    assert "steps[0].goto.pose: the goal (50.000, 2.000) m lies outside the map" in (
        capsys.readouterr().err)
