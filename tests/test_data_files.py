"""Finding worlds, missions and profiles: by path from the mission's folder, the
working directory or the shipped data, or by a shipped file's name; ``navexec worlds``
lists them; ``validate`` warns about a map goal with no localisation before it."""

from __future__ import annotations

import json

import pytest

from navexec import missions
from navexec.executive import cli
from navexec.executive.mission import load_mission, mission_warnings, parse_mission_text
from navexec.executive.runner import RunOptions, find_file, load_setup, world_file
from navexec.nav_stack.errors import InputError

LAB = missions.path("worlds", "lab", "lab.yaml")


def test_the_catalogue_holds_every_shipped_kind():
    shipped = {(s.kind, s.name): s.path for s in missions.catalogue()}
    assert shipped[("world", "lab")] == LAB
    assert shipped[("world", "depot_world")].name == "depot_world.yaml"
    assert shipped[("mission", "reference")] == missions.path("reference.yaml")
    assert shipped[("profile", "turtlebot3_burger")].name == "turtlebot3_burger.yaml"
    # maps and ROS parameter files are not worlds, missions or profiles
    assert not any(p.name in ("lab_map.yaml", "warehouse.yaml") for p in shipped.values())
    assert all(p.exists() for p in shipped.values())


def test_names_and_paths_resolve_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert missions.resolve("lab", "world") == LAB
    assert missions.resolve("depot", "world").name == "depot_world.yaml"  # its own name:
    assert missions.resolve("reference.yaml", "profile") == missions.path(
        "robots", "reference.yaml")
    assert missions.resolve("worlds/lab/lab.yaml", "world") == LAB  # shipped-relative
    assert missions.resolve("lab", "profile") is None  # a world is not a profile
    # a file of the user's own comes first: the mission's folder, then the cwd
    (tmp_path / "lab").write_text("mine")
    assert missions.resolve("lab", "world") == tmp_path / "lab"
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "lab").write_text("the mission's")
    assert missions.resolve("lab", "world", base=sub) == sub / "lab"
    assert missions.resolve("nowhere", "world") is None
    why = missions.not_found("nowhere", "world")
    assert str(tmp_path / "nowhere") in why and "shipped: " in why and "lab_blocked" in why


def test_a_mission_saved_anywhere_finds_its_shipped_world(tmp_path, monkeypatch):
    """The README's example mission (``world: worlds/lab/lab.yaml``) and one naming its
    world and robot by name both load from a folder of the user's."""
    monkeypatch.chdir(tmp_path)
    text = ("mission: mine\nworld: worlds/lab/lab.yaml\nrobot: turtlebot3_burger\n"
            "steps:\n  - localise_qr: {timeout: 60}\n")
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    m = load_mission(path)
    assert m.world == LAB
    assert m.robot == missions.path("robots", "turtlebot3_burger.yaml")
    path.write_text(text.replace("worlds/lab/lab.yaml", "lab_blocked"))
    assert load_mission(path).world == missions.path("worlds", "lab", "lab_blocked.yaml")
    path.write_text(text.replace("worlds/lab/lab.yaml", "nowhere.yaml"))
    with pytest.raises(InputError, match=r"world: file not found: nowhere\.yaml .*shipped"):
        load_mission(path)


def test_world_and_robot_options_override_and_resolve(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    opts = RunOptions(mission="recoveries", world="depot", robot="turtlebot3_burger")
    mission, profile = load_setup(opts)
    assert mission.name == "recoveries"  # a shipped mission by name
    assert world_file(opts, mission).name == "depot_world.yaml"  # --world wins
    assert profile.footprint is not None
    assert world_file(RunOptions(), mission) == missions.path("worlds", "lab",
                                                              "lab_blocked.yaml")
    with pytest.raises(InputError, match=r"--robot: file not found: nobody .*turtlebot3"):
        find_file("nobody", "profile", "--robot")


def test_navexec_worlds_lists_names_and_paths(capsys):
    assert cli.main(["worlds"]) == 0
    out = capsys.readouterr().out
    assert "lab_blocked" in out and str(LAB) in out and "turtlebot3_burger" in out
    assert cli.main(["worlds", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {"kind": "world", "name": "lab", "path": str(LAB)}.items() <= next(
        r for r in rows if r["name"] == "lab").items()


def test_run_with_an_unknown_world_fails_naming_it(capsys):
    assert cli.main(["run", "--world", "atlantis", "--max-sim-time", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--world: file not found: atlantis" in err and "lab_blocked" in err


@pytest.mark.parametrize(("steps", "warned"), [
    ("  - goto: {pose: [4.6, 2.55, 0.0]}\n", "steps[0].goto"),
    ("  - wait: {duration: 1}\n  - qr_tour: {first_goal: floor}\n", "steps[1].qr_tour"),
    ("  - repeat:\n      times: 2\n      steps:\n        - waypoints: {poses: [[1, 1, 0]]}\n",
     "steps[0].repeat.steps[0].waypoints"),
    ("  - localise_qr: {timeout: 60}\n  - goto: {pose: [4.6, 2.55, 0.0]}\n", None),
    ("  - goto: {pose: [1.0, 0.0, 0.0], frame: base_link}\n", None),
])
def test_validate_warns_of_a_map_goal_before_any_localisation(steps, warned, tmp_path,
                                                              capsys):
    text = f"mission: m\nworld: {LAB}\nsteps:\n{steps}"
    warnings = mission_warnings(parse_mission_text(text))
    if warned is None:
        assert warnings == []
        return
    assert len(warnings) == 1 and warnings[0].startswith(warned)
    assert "localise_qr" in warnings[0] and "initial_pose_x" in warnings[0]
    path = tmp_path / "m.yaml"
    path.write_text(text)
    assert cli.main(["validate", str(path)]) == 0  # a warning, not an error
    assert f"warning: {warned}" in capsys.readouterr().out
