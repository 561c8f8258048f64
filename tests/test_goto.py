"""``navexec goto X Y TH``: one goal without a mission file, run as ``navexec run``."""

from __future__ import annotations

import json
import math

import pytest

from navexec import missions
from navexec.executive import cli
from navexec.executive.commands.goto_cmd import goto_mission
from navexec.executive.mission import parse_mission_text


def test_the_goal_becomes_a_localise_then_goto_mission():
    m = parse_mission_text(goto_mission(4.6, 2.55, 0.5, "map", 120.0,
                                        world=missions.path("worlds", "lab", "lab.yaml")))
    assert [s.kind for s in m.steps] == ["localise_qr", "goto"]
    goto = m.steps[1].options
    assert goto["pose"] == [4.6, 2.55, 0.5] and goto["frame"] == "map"
    assert goto["timeout"] == 120.0 and m.max_time >= 120.0 + 60.0
    bare = parse_mission_text(goto_mission(1.0, 0.0, 0.0, "base_link", localise=False))
    assert [s.kind for s in bare.steps] == ["goto"] and bare.world is None


@pytest.mark.parametrize("argv", [
    ["goto", "1", "2"], ["goto", "1", "x", "0"], ["goto", "1", "2", "nan"],
    ["goto", "1e9", "2", "0"], ["goto", "1", "2", "90"],
    ["goto", "1", "2", "0", "--frame", "world"],
    ["goto", "1", "2", "0", "--timeout", "0"],
])
def test_bad_arguments_are_refused(argv, capsys):
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip()


@pytest.mark.slow
def test_goto_in_the_lab_reaches_the_goal(tmp_path, capsys):
    """The issue's acceptance: ``navexec goto 4.6 2.55 0`` in the lab world succeeds."""
    out = tmp_path / "s.json"
    assert cli.main(["goto", "4.6", "2.55", "0", "--quiet", "--summary-json", str(out)]) == 0
    assert "mission goto: SUCCESS" in capsys.readouterr().out
    s = json.loads(out.read_text())
    assert s["success"] and s["collisions"] == 0 and len(s["legs"]) == 1
    leg = s["legs"][0]
    assert leg["reached"] and leg["goal"] == [4.6, 2.55, 0.0]
    xy, yaw = leg["true_error"]
    assert xy < 0.1 and abs(yaw) < math.radians(5)
