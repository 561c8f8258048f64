"""move_base's parameters act as in ROS, or are reported as not supported.

Recoveries (``recovery_behaviors``, ``recovery_behavior_enabled``,
``clearing_rotation_allowed``, ``conservative_reset_dist``), the progress check
(``oscillation_timeout`` / ``oscillation_distance``), ``planner_frequency`` 0 and the
plugins navexec replaces.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from py_trees.common import Status

from navexec import missions
from navexec.behaviours.compute_path import ComputePath
from navexec.behaviours.recovery import ClearCostmapRecovery, SpinRecovery
from navexec.behaviours.recovery_round_robin import RecoveryRoundRobin
from navexec.executive.mission import load_mission
from navexec.executive.recoveries import effective_policy
from navexec.executive.tree import describe, describe_mission
from navexec.nav_stack.config import load_config, parse_profile_text

REFERENCE = missions.path("robots", "reference.yaml")

ROS_RECOVERIES = """
move_base:
  recovery_behaviors:
    - {name: conservative_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
    - {name: rotate_recovery, type: rotate_recovery/RotateRecovery}
    - {name: aggressive_reset, type: clear_costmap_recovery/ClearCostmapRecovery}
  conservative_reset: {reset_distance: 2.5}
  aggressive_reset: {reset_distance: 1.84}
"""


def _profile(tmp_path, text: str, name: str = "move_base.yaml"):
    f = tmp_path / name
    f.write_text(textwrap.dedent(text))
    return load_config([REFERENCE, f])


def _mission(tmp_path, recovery: str = ""):
    f = tmp_path / "mission.yaml"
    f.write_text("mission: m\nsteps:\n  - goto: {pose: [2.0, 1.5, 0.0]}\n" + recovery)
    return load_mission(f)


def _round_robin(tree) -> RecoveryRoundRobin:
    return next(n for n in tree.iterate() if isinstance(n, RecoveryRoundRobin))


def test_recovery_behaviors_give_the_recoveries_in_order_each_once(tmp_path):
    profile = _profile(tmp_path, ROS_RECOVERIES)
    tree = describe_mission(_mission(tmp_path), profile)
    rr = _round_robin(tree)
    assert [c.name for c in rr.children] == ["conservative_reset", "rotate_recovery",
                                             "aggressive_reset"]
    assert [c.kind for c in rr.children] == ["clear_costmap", "spin_360", "clear_costmap"]
    assert rr.budget == 3  # move_base runs each once, then aborts
    clears = [c for c in rr.children if isinstance(c, ClearCostmapRecovery)]
    assert [c.action.radius for c in clears] == [2.5, 1.84]  # each entry's reset_distance
    assert "conservative_reset" in describe(tree)


def test_the_missions_own_list_wins_over_recovery_behaviors(tmp_path):
    profile = _profile(tmp_path, ROS_RECOVERIES)
    m = _mission(tmp_path, "recovery: {behaviours: [wait, back_up]}\n")
    policy, notes = effective_policy(m.recovery, profile.nav.move_base)
    assert policy.behaviours == ("wait", "back_up")
    assert any("recovery_behaviors is not used" in n for n in notes)


def test_conservative_reset_dist_is_the_clear_radius_unless_the_mission_gives_one(tmp_path):
    profile = _profile(tmp_path, "move_base: {conservative_reset_dist: 1.25}\n")
    rr = _round_robin(describe_mission(_mission(tmp_path), profile))
    clear = next(c for c in rr.children if c.kind == "clear_costmap")
    assert clear.action.radius == 1.25
    m = _mission(tmp_path, "recovery: {clear_radius: 4.0}\n")
    rr = _round_robin(describe_mission(m, profile))
    assert next(c for c in rr.children if c.kind == "clear_costmap").action.radius == 4.0


def test_clearing_rotation_allowed_false_leaves_out_the_turns_in_place(tmp_path):
    m = _mission(tmp_path)
    kinds = [c.kind for c in _round_robin(describe_mission(m, load_config([REFERENCE])))
             .children]
    assert {"spin_90", "spin_360"} <= set(kinds)
    profile = _profile(tmp_path, "move_base: {clearing_rotation_allowed: false}\n")
    rr = _round_robin(describe_mission(m, profile))
    assert not any(isinstance(c, SpinRecovery) for c in rr.children)
    assert [c.kind for c in rr.children] == [k for k in kinds if not k.startswith("spin")]


def test_recovery_behavior_enabled_false_fails_the_leg_at_the_first_failure(tmp_path):
    profile = _profile(tmp_path, "move_base: {recovery_behavior_enabled: false}\n")
    tree = describe_mission(_mission(tmp_path), profile)
    rr = _round_robin(tree)
    assert rr.children == [] and rr.budget == 0
    leg = next(n for n in tree.iterate() if n.name == "NavigateLeg")
    assert leg.num_failures == 1  # one try, no retry


def test_a_recovery_type_navexec_lacks_is_refused_with_what_there_is(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("move_base:\n  recovery_behaviors:\n"
                 "    - {name: stepback, type: stepback_and_steerturn_recovery/StepBack}\n")
    with pytest.raises(Exception) as err:
        load_config([REFERENCE, f])
    text = str(err.value)
    assert "stepback_and_steerturn_recovery/StepBack" in text and "not supported" in text
    assert "rotate_recovery/RotateRecovery" in text and "navexec/<kind>" in text


def test_navexec_recoveries_can_be_named_in_a_ros_list(tmp_path):
    profile = _profile(tmp_path, """
        move_base:
          recovery_behaviors:
            - {name: out, type: navexec/manoeuvre}
            - {name: look, type: navexec/spin_90}
        """)
    rr = _round_robin(describe_mission(_mission(tmp_path), profile))
    assert [(c.name, c.kind) for c in rr.children] == [("out", "manoeuvre"),
                                                       ("look", "spin_90")]


def test_a_misspelt_recovery_namespace_is_warned_about(tmp_path):
    profile = _profile(tmp_path, ROS_RECOVERIES + "  agressive_reset: {reset_distance: 1.0}\n")
    assert any("agressive_reset" in w and "did you mean 'aggressive_reset'" in w
               for w in profile.warnings)


@pytest.mark.parametrize("text, key", [
    ("move_base: {shutdown_costmaps: true}\n", "shutdown_costmaps"),
    ("move_base: {make_plan_clear_costmap: false}\n", "make_plan_clear_costmap"),
    ("move_base: {base_local_planner: teb_local_planner/TebLocalPlannerROS}\n",
     "base_local_planner"),
    ("move_base: {base_global_planner: navfn/NavfnROS}\n", "base_global_planner"),
])
def test_what_navexec_does_not_do_is_reported_as_not_supported(text, key):
    profile = parse_profile_text(text)
    warned = [w for w in profile.warnings if key in w]
    assert warned and "not supported" in warned[0]


def test_supported_plugins_and_defaults_are_not_warned_about():
    profile = parse_profile_text(
        "move_base: {base_global_planner: global_planner/GlobalPlanner, "
        "base_local_planner: dwa_local_planner/DWAPlannerROS, shutdown_costmaps: false}\n")
    assert not profile.warnings


@pytest.mark.parametrize("timeout, fails_at", [(20.0, 21.0), (5.0, 6.0), (0.0, None)])
def test_oscillation_timeout_is_the_no_progress_check_and_0_turns_it_off(timeout, fails_at):
    """FollowPath over a controller that drives but never gets anywhere."""
    from tests.test_follow_path import _setup, _tick

    node, _, bb, m = _setup()
    node.progress_time = timeout
    for t in np.arange(0.0, 60.01, 1.0):
        status = _tick(node, bb, float(t))
        if fails_at is not None and t >= fails_at:
            assert status == Status.FAILURE and m.reason.startswith("no progress")
            return
        assert status == Status.RUNNING
    assert fails_at is None


def test_the_tree_takes_the_progress_check_from_move_base(tmp_path):
    from navexec.behaviours.follow_path import FollowPath

    profile = _profile(tmp_path, "move_base: {oscillation_timeout: 7.5, "
                                 "oscillation_distance: 0.4}\n")
    node = next(n for n in describe_mission(_mission(tmp_path), profile).iterate()
                if isinstance(n, FollowPath))
    assert (node.progress_time, node.progress_distance) == (7.5, 0.4)


def test_planner_frequency_0_plans_only_for_a_new_goal_or_when_asked(tmp_path):
    f = tmp_path / "robot.yaml"
    text = REFERENCE.read_text().replace("planner_frequency: 1.0", "planner_frequency: 0.0")
    f.write_text(text)
    node = next(n for n in describe_mission(_mission(tmp_path), load_config([f])).iterate()
                if isinstance(n, ComputePath))
    assert node.planner_period == float("inf")
    node = next(n for n in describe_mission(_mission(tmp_path),
                                            load_config([REFERENCE])).iterate()
                if isinstance(n, ComputePath))
    assert node.planner_period == pytest.approx(1.0)


def test_the_loaders_own_recovery_namespaces_key_cannot_be_written():
    from navexec.nav_stack.errors import ConfigError

    with pytest.raises(ConfigError, match="recovery_namespaces: is filled in by the loader"):
        parse_profile_text("move_base: {recovery_namespaces: {0: null}}\n")
