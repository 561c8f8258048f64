"""navexec's own navigation parameters: the profile's ``navigation.navexec`` section.

Beside the ROS sections, these are the values navexec adds to ROS's navigation: the
straight drive through tight passages and round tight corners (``line_up``), route
keeping against detours (``route``), the collision monitor (``collision_monitor``),
the recoveries' own thresholds (``recovery``), the safety guards (``guards``), the
goal check (``goal``), waiting for people in the way (``people``) and relocalising
nearby (``localiser``). Every one has
a unit and a meaning; where a threshold depends on the robot's size it is a margin
beside the footprint (a passage is tight when the body has less than
``line_up.tight_margin`` to spare on either side), so a robot of another size gets
thresholds of its own from the same values.

Each module that uses them has a parameter dataclass with the same names and
defaults (``tests/test_tuning.py`` holds them equal), so it can be used on its own.
"""

from __future__ import annotations

from navexec.nav_stack.config.schema import Group, Table, boolean, integer, real

LINE_UP: Table = {
    "tight_margin": real(
        0.12, "a passage is tight (driven straight along its axis) where the path leaves "
        "the body less than this to spare on either side (m)", ge=0, le=1),
    "corner_margin": real(
        0.15, "a corner is tight (driven up to, turned on, driven out of) where the path "
        "rounds it within the body's reach (its farthest point from base_link) plus this "
        "of an obstacle (m)", ge=0, le=1),
    "speed": real(0.25, "speed of the straight drive (m/s; at most DWAPlannerROS.max_vel_x "
                  "and max_vel_trans, so a slower robot drives at its own top speed)",
                  gt=0, le=3),
    "look_ahead": real(4.0, "how far along the path a tight place is looked for (m)",
                       gt=0, le=50),
    "patience": real(
        3.0, "time without a valid command toward an approach pose before the robot "
        "drives on without lining up (s)", gt=0, le=600),
    "blocked_patience": real(
        10.0, "time blocked on the axis before the straight drive hands back to DWA (s)",
        gt=0, le=600),
    "horizon": real(
        1.5, "time of the line-following law checked with the footprint before each "
        "command of the straight drive (s)", gt=0, le=10),
    "pivot_margin": real(
        0.07, "room kept round the body for the turn in place at a tight corner (m)",
        ge=0, le=0.5),
    "exit_margin": real(
        0.10, "the straight drive ends this far past the point where the body's rear "
        "leaves the passage (m)", ge=0, le=2),
    "lateral_tolerance": real(
        0.03, "how far off the axis the robot may stand and count as lined up (m)",
        gt=0, le=0.5),
    "heading_tolerance": real(
        0.05, "how far off the axis' heading the robot may stand and count as lined up "
        "(rad)", gt=0, le=0.5),
}

ROUTE: Table = {
    "patience": real(
        10.0, "a detour replaces the route only after detours have been offered this long "
        "on end (s); 0 takes every new plan", ge=0, le=600),
    "detour_ratio": real(
        1.25, "a new plan is a detour when longer than this times the rest of the route "
        "plus detour_margin", ge=1, le=10),
    "detour_margin": real(1.0, "see detour_ratio (m)", ge=0, le=100),
}

COLLISION_MONITOR: Table = {
    "stop_margin": real(
        0.03, "a command stops when its motion brings the body within this of a scan point "
        "(m)", ge=0, le=0.5),
    "slow_margin": real(
        0.05, "within this of a point (beyond stop_margin) the command slows (m)", ge=0,
        le=1),
    "slow_ratio": real(0.5, "the speed kept near a point (fraction)", gt=0, le=1),
    "time_horizon": real(
        1.0, "how far ahead a command's motion is checked (s)", gt=0, le=10),
    "steps": integer(10, "poses checked along that motion", ge=1, le=200),
    "min_points": integer(
        2, "scan points needed inside a zone before it acts (fewer are noise)", ge=1,
        le=100),
    "obstacle_gap": real(
        0.05, "points nearer each other than this are one obstacle (m)", gt=0, le=1),
    "people_speed": real(
        0.5, "how fast something the map does not have (a person) may come toward the "
        "robot while it approaches them: the command is held to the speed the body can "
        "stop from, at DWAPlannerROS.acc_lim_x and acc_lim_th, within one control period, "
        "short of them (m/s; 0: off)", ge=0, le=5),
    "stop_hold": real(
        1.0, "a stop holds this long against the same motion (one reversing neither its "
        "speed nor its turn), so that scan noise cannot let the body creep onto what "
        "stopped it (s; 0: off)", ge=0, le=10),
}

RECOVERY: Table = {
    "settle_time": real(
        2.0, "after a recovery that moved, stand still this long for the estimate (s)",
        ge=0, le=60),
    "closest_near_enough": real(
        0.3, "closest_reachable: nearer than this to the reachable point, only look round "
        "(m)", ge=0, le=10),
    "closest_progress": real(
        0.2, "closest_reachable: getting this much nearer resets its stuck timer (m)",
        gt=0, le=10),
    "closest_stuck_after": real(
        20.0, "closest_reachable: time without progress before it gives up (s)", gt=0,
        le=600),
    "closest_drive_timeout": real(
        90.0, "closest_reachable: longest drive to the point (s)", gt=0, le=3600),
    "closest_look_timeout": real(
        40.0, "closest_reachable: longest look round there (s)", gt=0, le=3600),
    "closest_comfortable_cost": integer(
        128, "closest_reachable: the costliest cell counted as room for the body (0-252)",
        ge=1, le=252),
    "manoeuvre_escape_margin": real(
        0.05, "manoeuvre: how far beyond the cells it stands on a robot touching an "
        "obstacle may move (m; never deeper)", ge=0, le=0.5),
    "manoeuvre_blocked_patience": real(
        5.0, "manoeuvre: time waiting for a move's way to clear before giving up (s)",
        gt=0, le=600),
    "manoeuvre_max_nodes": integer(
        12000, "manoeuvre: poses the search may expand before it gives up", ge=100,
        le=1_000_000),
}

GUARDS: Table = {
    "scan_max_age": real(0.3, "oldest lidar scan the robot drives on (s)", gt=0, le=10),
    "odom_max_age": real(0.3, "oldest odometry the robot drives on (s)", gt=0, le=10),
    "camera_max_age": real(
        1.0, "oldest camera frame a step that needs the camera waits on (s)", gt=0, le=60),
    "loc_grace": real(
        3.0, "how long the localisation may be unsure before the robot stops (s)", ge=0,
        le=600),
    "resume_after": real(
        0.5, "every guard healthy this long before the mission resumes (s)", ge=0, le=60),
    "lost_timeout": real(
        30.0, "held for an unsure localisation, the robot waits this long for the floor "
        "codes or a nearby relocalisation to restore it before the mission fails as lost "
        "(s)", gt=0, le=3600),
}

GOAL: Table = {
    "settle_timeout": real(
        4.0, "at a goal, how long the robot holds still for the estimate refined at rest "
        "(s)", ge=0, le=60),
}

PEOPLE: Table = {
    "wait": real(
        45.0, "blocked (no valid command, or no progress) with something the map does not "
        "have within people.near of the body, the robot holds still up to this long for "
        "the way to clear before its controller_patience and progress check run on "
        "(s; 0: never waits)", ge=0, le=3600),
    "near": real(
        0.5, "a scan point is in the way within this of the body (m)", ge=0, le=5),
    "map_tolerance": real(
        0.15, "a scan point within this of the map's walls or unknown space is the map's, "
        "not in the way: the localisation's error and the lidar's noise (m)", ge=0, le=2),
    "min_points": integer(
        2, "scan points needed in the way (fewer are noise)", ge=1, le=100),
    "pass_gap": real(
        0.1, "the robot does not wait, and drives on, while its plan goes round what is in "
        "the way, keeping the body's half width plus this from every point of it (m)",
        ge=0, le=2),
    "predict": real(
        0.0, "plans keep out of where the nearest person in the way walks over this long, "
        "as they have been walking, and it steps aside for one coming head on whose walk "
        "over this long reaches its body (s; 0, the default: neither; 6 s helped a small "
        "robot among walkers and hurt a long one in generated and real buildings)",
        ge=0, le=60),
    "head_on": real(
        0.7854, "someone walking within this of straight at the robot (against its heading) "
        "meets it head on, and it holds and steps aside for them when their walk over "
        "people.predict comes to its body (rad)", ge=0, le=3.1416),
    "aside_after": real(
        5.0, "held this long for something in the way, the robot steps aside off its line "
        "(someone walking where the robot stands) (s; 0: never)", ge=0, le=3600),
    "aside_tries": integer(
        3, "steps aside per wait: one blocked (they walked on into the room it was making) "
        "is searched again from where the robot stands", ge=1, le=100),
    "aside_blocked": real(
        1.0, "a step aside whose next move has been blocked this long is given up (s)",
        gt=0, le=60),
    "aside_reach": real(
        1.0, "the farthest from where it stands the robot steps aside to (m)", ge=0, le=5),
    "aside_room": real(
        0.5, "the room beside its line a person walking past needs: a spot aside with more "
        "is no better (m)", ge=0, le=5),
}

LOCALISER: Table = {
    "relocalise": boolean(
        True, "while the localisation is unsure but its particles are tight, re-draw them "
        "round a pose nearby that fits the scan far better (nav_stack.localisation)"),
    "relocalise_window_xy": real(
        0.5, "how far from the estimate a better-fitting pose is looked for (m)", gt=0,
        le=5),
    "relocalise_window_theta": real(
        0.2618, "how far in heading from the estimate it is looked for (rad; 15°)", gt=0,
        le=3.1416),
    "relocalise_sigma_xy": real(
        0.1, "position spread of the particles re-drawn round it (m)", gt=0, le=2),
    "relocalise_sigma_theta": real(
        0.05236, "heading spread of the particles re-drawn round it (rad; 3°)", gt=0,
        le=1),
}

NAVEXEC: Table = {
    "line_up": Group(LINE_UP, "tight passages and corners driven straight"),
    "route": Group(ROUTE, "keeping the route against detours"),
    "collision_monitor": Group(COLLISION_MONITOR, "the last check on every command"),
    "recovery": Group(RECOVERY, "the recoveries' own thresholds"),
    "guards": Group(GUARDS, "the safety guards' freshness limits"),
    "goal": Group(GOAL, "reaching a goal"),
    "people": Group(PEOPLE, "waiting for people and what the map does not have"),
    "localiser": Group(LOCALISER, "relocalising nearby when the localisation is unsure"),
}
