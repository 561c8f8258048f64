"""Bench entries for AMCL: one filter update with 5000 and with 500 particles × 30 beams,
and the map agreement of a scan (the localisation quality's check).

What is timed, per call: :meth:`nav_stack.amcl.filter.AmclFilter.update` with an odometry pose
0.25 m (or, at the corners, 90°) on from the last one, so every call is a full update
(motion model + likelihood-field weights of 30 beams + normalisation), every second
call also resamples (``resample_interval: 2``; KLD draw of the full count, since
``min_particles = max_particles``), and then :meth:`~nav_stack.amcl.filter.AmclFilter.estimate`
(the cluster statistics). The scans are made beforehand by the lidar twin in the lab
world (450 points a turn, 0.045 m noise) along a closed 4 m × 1.75 m loop that the
odometry follows, so the particle cloud stays on the robot as in real use. Parameters
are the reference robot's amcl section apart from the particle counts; one thread.
"""

from __future__ import annotations

import math
from typing import Any

from navexec.executive.bench import entry

_STEP = 0.25  # m between updates (> update_min_d 0.2)


def _loop(x0: float, y0: float, length: float, width: float):
    """True poses around a rectangle: straight steps of _STEP, turns of 90° on the spot."""
    from navexec.nav_stack.geometry import Pose2D

    poses = []
    pose = Pose2D(x0, y0, 0.0)
    for side in (length, width, length, width):
        for _ in range(round(side / _STEP)):
            pose = pose.compose(Pose2D(_STEP, 0.0, 0.0))
            poses.append(pose)
        pose = pose.compose(Pose2D(0.0, 0.0, math.pi / 2.0))
        poses.append(pose)
    return poses


def _setup(n: int):
    return _filter(n)[1]


def _filter(n: int):
    """The filter on the lab loop, and a call that runs its next update."""
    from navexec import missions
    from navexec.hardware.sim.lidar_twin import LidarTwin
    from navexec.hardware.sim.world import load_world
    from navexec.nav_stack.amcl.filter import AmclFilter, AmclParams
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.localisation import profile_mount

    world = load_world(missions.path("worlds", "lab", "lab.yaml"))
    profile = load_profile(missions.path("robots", "reference.yaml"))
    mount = profile_mount(profile)
    lidar = LidarTwin.from_profile(world, profile, seed=1)
    truth = _loop(1.5, 1.2, 4.0, 1.75)
    start = truth[-1]
    scans = [lidar.scan_at(0.1 * (i + 1), p) for i, p in enumerate(truth)]
    params = AmclParams.from_section(
        profile.nav.amcl,
        min_particles=n,
        max_particles=n,
        initial_pose_x=start.x,
        initial_pose_y=start.y,
        initial_pose_a=start.theta,
        initial_cov_xx=0.05**2,
        initial_cov_yy=0.05**2,
        initial_cov_aa=0.05**2,
    )
    amcl = AmclFilter(world.grid, params, mount, seed=0)
    # Odometry = the true loop seen from its last pose; the loop closes, so lap after
    # lap the odometry goes through the same poses.
    to_odom = start.inverse()
    odom_loop = [to_odom.compose(p) for p in truth]
    amcl.update(odom_loop[-1], scans[-1])
    state: dict[str, Any] = {"i": 0}

    def update() -> dict[str, Any]:
        i = state["i"] % len(truth)
        state["i"] += 1
        amcl.update(odom_loop[i], scans[i])
        est = amcl.estimate()
        return {"particles": est.particles, "beams": len(amcl.last_beams or ())}

    return amcl, update


@entry(
    "amcl.5000x30",
    repeats=400,
    quick_repeats=60,
    warmup=10,
    description="one AMCL update, 5000 particles x 30 beams: motion + sensor + KLD "
    "resample every 2nd call + cluster estimate",
)
def _amcl_5000():
    return _setup(5000)


@entry(
    "amcl.500x30",
    repeats=400,
    quick_repeats=60,
    warmup=10,
    description="one AMCL update, 500 particles x 30 beams: motion + sensor + KLD "
    "resample every 2nd call + cluster estimate",
)
def _amcl_500():
    return _setup(500)


def _agreement_setup(off: Any):
    """The map agreement of the newest scan (:meth:`AmclFilter.beam_agreement`, the
    localisation quality's check on every tick) after a lap of updates, seen from the
    estimate, composed with ``off`` when given."""
    amcl, update = _filter(500)
    for _ in range(len(_loop(1.5, 1.2, 4.0, 1.75))):
        update()
    pose = amcl.estimate().pose
    if off is not None:
        pose = pose.compose(off)

    def agree() -> dict[str, Any]:
        explained, through = amcl.beam_agreement(pose)
        return {"explained": round(explained, 3), "through_walls": round(through, 3)}

    return agree


@entry(
    "amcl.agreement",
    repeats=400,
    quick_repeats=60,
    warmup=10,
    description="map agreement of one scan (30 beams) seen from the estimate: the "
    "unexplained beams' lines of sight traced through the map (the quality, per tick)",
)
def _agreement_tracking():
    return _agreement_setup(None)


@entry(
    "amcl.agreement_lost",
    repeats=400,
    quick_repeats=60,
    warmup=10,
    description="the same seen from 1 m and 0.3 rad off the estimate: most beams "
    "unexplained, so most lines of sight traced (a lost robot's tick)",
)
def _agreement_lost():
    from navexec.nav_stack.geometry import Pose2D

    return _agreement_setup(Pose2D(0.0, 1.0, 0.3))
