"""navexec's own navigation parameters (``navigation.navexec``) reach what they tune.

Every parameter of :data:`nav_stack.config.tuning.NAVEXEC` is loaded from a profile
with a value other than its default and found in the tree the mission builds; the
modules' own defaults equal the table's; and the thresholds that depend on the
robot's size follow its footprint.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from navexec import missions
from navexec.behaviours.command import CollisionMonitor
from navexec.behaviours.compute_path import ComputePath
from navexec.behaviours.follow_path import FollowPath
from navexec.behaviours.recovery import ClosestReachableRecovery, ManoeuvreRecovery
from navexec.behaviours.recovery_settle import SettleAfterMove
from navexec.behaviours.watch import GuardLimits, SafeStop
from navexec.executive.mission import load_mission
from navexec.executive.tree import describe_mission
from navexec.nav_stack.collision_monitor import CollisionRules
from navexec.nav_stack.config import load_config
from navexec.nav_stack.config.tuning import NAVEXEC
from navexec.nav_stack.controller.lineup import LineUpController, LineUpParams
from navexec.nav_stack.recovery import RecoveryParams
from navexec.nav_stack.route import RouteKeeper
from navexec.nav_stack.unmapped import WaitParams

REFERENCE = missions.path("robots", "reference.yaml")
ROUTE_FIELDS = {"patience": "patience", "detour_ratio": "ratio", "detour_margin": "margin"}


def _cases(where: str = "tree"):
    """Every navexec parameter that acts in the tree (or, ``"localiser"``, in the
    Localiser, which the tree only holds on a real robot)."""
    for group, spec in NAVEXEC.items():
        if (group == "localiser") != (where == "localiser"):
            continue
        for key, param in spec.table.items():
            yield group, key, param


def _other(param):
    """A valid value other than the default (inside the parameter's range)."""
    d = param.default
    for v in ((d + 1, d - 1) if param.kind == "int" else (d * 1.5, d * 0.5, d + 0.5)):
        try:
            if param.convert(v) != d:
                return type(d)(v)
        except Exception:
            continue
    raise AssertionError(f"no other value for {param}")


def _tree(tmp_path, text: str = ""):
    robot = tmp_path / "robot.yaml"
    robot.write_text(text or "{}\n")
    mission = tmp_path / "mission.yaml"
    mission.write_text("mission: m\nsteps:\n  - goto: {pose: [2.0, 1.5, 0.0]}\n"
                       "recovery: {behaviours: [manoeuvre, closest_reachable]}\n")
    return describe_mission(load_mission(mission), load_config([REFERENCE, robot]))


def _found(tree, group: str, key: str):
    """Where the tree holds ``navexec.group.key``."""
    nodes = list(tree.iterate())

    def node(kind):
        return next(n for n in nodes if isinstance(n, kind))

    if group == "line_up":
        return getattr(node(FollowPath).controller.params, key)
    if group == "goal":
        return getattr(node(FollowPath), key)
    if group == "people":
        return getattr(node(FollowPath).people, key)  # the watch: test_follow_path_waits
    if group == "route":
        return getattr(node(ComputePath).route, ROUTE_FIELDS[key])
    if group == "collision_monitor":
        monitors = [n for n in nodes if isinstance(n, CollisionMonitor)]
        values = {getattr(m.rules, key) for m in monitors}
        assert len(monitors) == 2 and len(values) == 1  # the refresh and the output one
        return values.pop()
    if group == "guards":
        return getattr(node(SafeStop).limits, key)
    if group == "recovery":
        if key == "settle_time":
            return node(SettleAfterMove).settle.limit
        kind = ManoeuvreRecovery if key.startswith("manoeuvre") else ClosestReachableRecovery
        return getattr(node(kind).action.params, key)
    raise AssertionError(group)


@pytest.mark.parametrize("group, key, param", list(_cases()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_each_parameter_reaches_the_tree(tmp_path, group, key, param):
    assert _found(_tree(tmp_path), group, key) == param.default
    value = _other(param)
    tree = _tree(tmp_path, f"navigation:\n  navexec:\n    {group}: {{{key}: {value!r}}}\n")
    assert _found(tree, group, key) == value


@pytest.mark.parametrize("group, key, param", list(_cases("localiser")),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_each_localiser_parameter_reaches_the_localiser(tmp_path, group, key, param):
    import numpy as np

    from navexec.nav_stack.localisation import Localiser
    from navexec.nav_stack.maps import OccupancyGrid

    grid = OccupancyGrid(np.zeros((20, 20), np.int8), 0.1)

    def settings(text: str = "{}\n"):
        robot = tmp_path / "robot.yaml"
        robot.write_text(text)
        return Localiser.from_profile(grid, load_config([REFERENCE, robot])).settings

    assert getattr(settings(), key) == param.default
    value = (not param.default) if param.kind == "bool" else _other(param)
    over = f"navigation:\n  navexec:\n    {group}: {{{key}: {str(value).lower()}}}\n"
    assert getattr(settings(over), key) == value


def test_the_modules_defaults_are_the_tables():
    def defaults(cls):
        return {f.name: f.default for f in dataclasses.fields(cls)}

    def table(group):
        return {k: p.default for k, p in NAVEXEC[group].table.items()}

    assert defaults(LineUpParams) == table("line_up")
    assert defaults(RecoveryParams) == table("recovery")
    assert defaults(GuardLimits) == table("guards")
    from navexec.nav_stack.localisation import LocaliserParams

    loc = defaults(LocaliserParams)
    assert {k: loc[k] for k in table("localiser")} == table("localiser")
    assert defaults(WaitParams) == table("people")
    route = defaults(RouteKeeper)
    assert {k: route[f] for k, f in ROUTE_FIELDS.items()} == table("route")
    sig = inspect.signature(CollisionRules.__init__).parameters
    assert {k: sig[k].default for k in table("collision_monitor")} == table("collision_monitor")
    assert inspect.signature(FollowPath.__init__).parameters["settle_timeout"].default == \
        table("goal")["settle_timeout"]


def test_the_top_level_navexec_section_works_too(tmp_path):
    tree = _tree(tmp_path, "navexec:\n  route: {patience: 4.0}\n")
    assert _found(tree, "route", "patience") == 4.0


def test_a_misspelt_parameter_is_warned_about_with_the_name_meant(tmp_path):
    robot = tmp_path / "robot.yaml"
    robot.write_text("navigation:\n  navexec:\n    line_up: {tite_margin: 0.2}\n")
    warnings = load_config([REFERENCE, robot]).warnings
    assert any("tite_margin" in w and "did you mean 'tight_margin'" in w for w in warnings)


# -- the thresholds that depend on the robot's size follow its footprint -------------

SMALL = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])  # a 0.4 m box


def test_a_passage_is_tight_relative_to_the_body_not_to_a_width(tmp_path):
    from navexec.nav_stack.dwa.scenes import corridor_world

    reference = np.asarray(load_config([REFERENCE]).footprint)
    corridor = corridor_world(width=1.2, length=6.0, resolution=0.05).local_costmap(
        (3.0, 0.0), 12.0)
    path = np.column_stack([np.linspace(-2.0, 6.5, 171), np.zeros(171)])

    def approach(footprint, margin):
        ctl = LineUpController(None, None, footprint, LineUpParams(tight_margin=margin))
        return ctl.tight, ctl._find_approach(path, corridor)

    tight, a = approach(reference, 0.12)  # 0.37 m half-width + 0.12 < 0.6 m to the walls
    assert tight == pytest.approx(0.3675 + 0.12) and a is None
    tight, a = approach(reference, 0.30)  # more margin asked: the 1.2 m corridor is tight
    assert tight == pytest.approx(0.6675) and a is not None
    tight, a = approach(SMALL, 0.30)  # the small robot has room to spare there
    assert tight == pytest.approx(0.5) and a is None


def test_a_corner_is_tight_within_the_bodys_reach_plus_the_margin():
    ctl = LineUpController(None, None, SMALL, LineUpParams(corner_margin=0.1))
    assert ctl._corner_near == pytest.approx(np.hypot(0.2, 0.2) + 0.1)


def test_the_collision_monitors_stop_margin_acts():
    footprint = np.asarray(load_config([REFERENCE]).footprint)
    wall = np.stack([np.full(20, 0.1835 + 0.045), np.linspace(-0.3, 0.3, 20)], axis=1)
    near = CollisionRules(footprint, stop_margin=0.03)
    wide = CollisionRules(footprint, stop_margin=0.06, slow_margin=0.08)
    assert near.clamp((0.1, 0.0), wall)[1] != "stop"
    assert wide.clamp((0.1, 0.0), wall) == ((0.0, 0.0), "stop")


def test_route_patience_decides_when_a_detour_is_taken():
    current = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
    for patience, taken_at in ((10.0, 10.0), (2.0, 2.0)):
        keeper = RouteKeeper(patience=patience)
        taken = [t for t in np.arange(0.0, 12.01, 1.0)
                 if keeper.take(current, 30.0, (0.0, 0.0), float(t))]
        assert taken[0] == taken_at


def test_no_literal_in_the_navigation_code_names_a_place():
    """Neither a string in the code nor a comment justifying a value by a world's
    feature ("the lab's passage") names one of the shipped worlds."""
    import ast
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parents[1]
    worlds = {p.name for p in (root / "missions" / "worlds").iterdir() if p.is_dir()}
    worlds |= {"lab", "depot", "warehouse", "office"}
    word = re.compile(rf"\b({'|'.join(sorted(worlds))})\b", re.IGNORECASE)
    possessive = re.compile(rf"\b({'|'.join(sorted(worlds))})'s\b", re.IGNORECASE)
    found = []
    for path in [*(root / "behaviours").rglob("*.py"), *(root / "nav_stack").rglob("*.py")]:
        text = path.read_text()
        tree = ast.parse(text)
        docs = {id(n.body[0].value) for n in ast.walk(tree)
                if isinstance(n, ast.Module | ast.ClassDef | ast.FunctionDef
                              | ast.AsyncFunctionDef)
                and n.body and isinstance(n.body[0], ast.Expr)
                and isinstance(n.body[0].value, ast.Constant)}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                    and id(node) not in docs and word.search(node.value)):
                found.append(f"{path.relative_to(root)}:{node.lineno}: {node.value[:60]!r}")
        for i, line in enumerate(text.splitlines(), 1):
            if possessive.search(line):
                found.append(f"{path.relative_to(root)}:{i}: {line.strip()[:60]}")
    assert found == []
