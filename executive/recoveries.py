"""The recoveries a run uses: the mission's list or move_base's, as the profile allows.

move_base's parameters act as they do in ROS:

* ``recovery_behaviors`` (a list of ``{name, type}``) gives the recoveries, in order,
  each once (the budget is the list's length), when the mission gives no
  ``recovery.behaviours`` of its own; each type maps onto a navexec recovery
  (:data:`nav_stack.config.ros.RECOVERY_TYPES`) and a ClearCostmapRecovery's
  ``reset_distance`` (its own namespace) is that entry's clear radius;
* ``conservative_reset_dist`` is the clear radius of a clear_costmap without one
  (the mission's ``recovery.clear_radius`` wins);
* ``clearing_rotation_allowed: false`` leaves out the recoveries that turn in place;
* ``recovery_behavior_enabled: false`` leaves none: a leg fails at its first
  navigation failure, as move_base aborts.

:func:`effective_policy` returns the policy and notes saying what each of these
changed, for ``navexec validate`` and the run's log.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from navexec.executive.mission import RecoveryPolicy
from navexec.nav_stack.config.ros import RECOVERY_TYPES, ROTATING_RECOVERIES


def effective_policy(policy: RecoveryPolicy, move_base: Any) -> tuple[RecoveryPolicy, list[str]]:
    """The mission's ``policy`` as move_base's parameters (a resolved ``move_base``
    section) leave it, and a note for each change."""
    notes: list[str] = []
    mb = move_base
    given = policy.given
    if "clear_radius" not in given and mb.is_set("conservative_reset_dist"):
        policy = dataclasses.replace(policy, clear_radius=float(mb.conservative_reset_dist))
        notes.append(f"clear_costmap clears beyond {policy.clear_radius:g} m "
                     "(move_base.conservative_reset_dist)")
    ros_list = tuple(mb.recovery_behaviors)
    if ros_list and "behaviours" in given:
        notes.append("move_base.recovery_behaviors is not used: the mission's "
                     "recovery.behaviours is")
    elif ros_list:
        spaces = mb.recovery_namespaces
        kinds, names, options = [], [], []
        for name, ros_type in ros_list:
            kind = RECOVERY_TYPES[ros_type]
            opts: dict[str, Any] = {}
            space = spaces.get(name)
            if kind == "clear_costmap" and space is not None:
                opts["clear_radius"] = float(space.reset_distance)
            kinds.append(kind)
            names.append(name)
            options.append(opts)
        budget = policy.budget if "budget" in given else len(kinds)
        policy = dataclasses.replace(policy, behaviours=tuple(kinds), names=tuple(names),
                                     options=tuple(options), budget=budget)
        notes.append("recoveries from move_base.recovery_behaviors: " + ", ".join(
            f"{n} -> {k}" for k, n, _ in policy.entries()) + f" (budget {budget})")
    if not mb.clearing_rotation_allowed:
        keep = [i for i, k in enumerate(policy.behaviours) if k not in ROTATING_RECOVERIES]
        dropped = [policy.behaviours[i] for i in range(len(policy.behaviours)) if i not in keep]
        if dropped:
            entries = policy.entries()
            policy = dataclasses.replace(
                policy, behaviours=tuple(entries[i][0] for i in keep),
                names=tuple(entries[i][1] for i in keep),
                options=tuple(entries[i][2] for i in keep))
            notes.append(f"left out {', '.join(dropped)}: move_base.clearing_rotation_allowed "
                         "is false")
    if not mb.recovery_behavior_enabled:
        policy = dataclasses.replace(policy, behaviours=(), names=(), options=(), budget=0)
        notes.append("no recoveries: move_base.recovery_behavior_enabled is false (a leg "
                     "fails at its first navigation failure)")
    return policy, notes
