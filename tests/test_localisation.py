"""The Localiser in the simulator: tracking, global localisation, a kidnapped robot,
initial_pos codes, odometry resets after an e-stop, and the confidence signal.

Everything runs in lockstep on a SimClock: the PLC twin (with a 1 % larger right
wheel) drives the robot along the lab world's routes, the lidar twin ray-casts the
world (its people walking, the obstacles the map does not know, 0.045 m noise) and the
Localiser gets the link's odometry every cycle and a scan every 0.1 s, as on the robot.
The filter uses the reference robot's amcl parameters unless a test says otherwise.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections.abc import Callable

import numpy as np
import pytest

from navexec import missions
from navexec.hardware.plc.lockstep import LockstepPlc
from navexec.hardware.plc.twin import PlcTwin, WheelErrors
from navexec.hardware.sim.lab_world import ROUTES
from navexec.hardware.sim.lidar_twin import LidarTwin
from navexec.hardware.sim.raycast import WorldCaster
from navexec.hardware.sim.world import load_world
from navexec.nav_stack.amcl.filter import AmclParams
from navexec.nav_stack.config import load_profile
from navexec.nav_stack.errors import ConfigError, InputError
from navexec.nav_stack.geometry import Pose2D, angle_diff
from navexec.nav_stack.localisation import Localiser, LocaliserParams, profile_mount
from navexec.nav_stack.qr import robot_pose_from_code

WORLD = load_world(missions.path("worlds", "lab", "lab.yaml"))
PROFILE = load_profile(missions.path("robots", "reference.yaml"))
MOUNT = profile_mount(PROFILE)
WHEELS = WheelErrors(right_diameter_scale=1.01)


def amcl(**overrides) -> AmclParams:
    return AmclParams.from_section(PROFILE.nav.amcl, **overrides)


def error(a: Pose2D, b: Pose2D) -> tuple[float, float]:
    return a.distance_to(b), abs(float(angle_diff(a.theta, b.theta)))


class Sim:
    """PLC twin + link + lidar twin + Localiser, stepped one 10 ms PLC cycle at a time.

    ``samples`` is the lidar's points per second (4500 = the LD06; fewer makes the
    long tests cheaper; the filter uses 30 beams either way); with ``skew`` every
    point is cast from where the robot is when it is measured.
    """

    def __init__(
        self,
        start: Pose2D,
        seed: int,
        params: AmclParams | None = None,
        settings: LocaliserParams | None = None,
        samples: float = 4500.0,
        skew: bool = True,
    ) -> None:
        self.twin = PlcTwin(errors=WHEELS, seed=seed, start_pose=start)
        self.plc = LockstepPlc(self.twin)
        assert self.plc.run_until_ready()
        self.lidar = LidarTwin(WORLD, MOUNT, seed=seed, noise_std=0.045, samples_per_s=samples)
        self.loc = Localiser(WORLD.grid, params or amcl(), MOUNT, seed, settings)
        self.skew = skew
        self.times: list[float] = []
        self.truth: list[Pose2D] = []
        self.travel = 0.0
        self.k = 0
        self.scans = 0
        self.updates = 0

    def pose_at(self, t: float) -> Pose2D:
        i = min(bisect.bisect_left(self.times, t), len(self.truth) - 1)
        return self.truth[max(i, 0)]

    def step(self, cmd: tuple[float, float] | None) -> bool:
        """One PLC cycle; True when a scan updated the filter."""
        if cmd is not None:
            self.plc.link.command(*cmd)
        before = self.twin.true_pose
        self.plc.tick()
        now = self.plc.clock.now()
        self.times.append(now)
        self.truth.append(self.twin.true_pose)
        self.travel += before.distance_to(self.twin.true_pose)
        od = self.plc.link.odometry
        if od is not None:
            self.loc.on_odometry(od.pose, od.epoch, od.stamp)
        self.k += 1
        if self.k % 10:
            return False
        self.scans += 1
        scan = self.lidar.scan_at(now, self.pose_at if self.skew else self.twin.true_pose)
        updated = self.loc.on_scan(scan)
        self.updates += updated
        return updated

    def error(self) -> tuple[float, float]:
        """Error of the Localiser's current estimate against the true pose now."""
        return error(self.loc.estimate().pose, self.twin.true_pose)

    def hold(self, seconds: float) -> None:
        for _ in range(round(seconds / 0.01)):
            self.step((0.0, 0.0))


class Route:
    """Turn on the spot toward the next waypoint, then drive to it (a test's driver)."""

    def __init__(self, waypoints, v: float = 0.3, w: float = 0.5) -> None:
        self.wps, self.i, self.v, self.w = list(waypoints), 0, v, w

    def __call__(self, pose: Pose2D) -> tuple[float, float] | None:
        while self.i < len(self.wps):
            x, y = self.wps[self.i]
            d = math.hypot(x - pose.x, y - pose.y)
            if d < 0.05:
                self.i += 1
                continue
            err = float(angle_diff(math.atan2(y - pose.y, x - pose.x), pose.theta))
            w = max(-self.w, min(self.w, 2.0 * err))
            return (0.0, w) if abs(err) > 0.15 else (min(self.v, 0.8 * d + 0.05), w)
        return None


class Wander:
    """Drive straight until something is within 0.9 m ahead, then turn on the spot by a
    random 90..180 degrees (seeded): a driving pattern that keeps seeing structure."""

    def __init__(self, seed: int) -> None:
        self.caster = WorldCaster(WORLD)
        self.rng = np.random.default_rng(seed)
        self.rays = np.radians(np.linspace(-35, 35, 15))
        self.target: float | None = None
        self.k = 0

    def __call__(self, pose: Pose2D) -> tuple[float, float]:
        if self.target is not None:
            err = float(angle_diff(self.target, pose.theta))
            if abs(err) > 0.05:
                return 0.0, max(-0.5, min(0.5, 2.0 * err))
            self.target = None
        self.k += 1
        if self.k % 10 == 0:  # look ahead every 0.1 s
            r = self.caster.cast((pose.x, pose.y), pose.theta + self.rays, 5.0, people=False)
            if r.min() < 0.9:
                turn = self.rng.choice([-1.0, 1.0]) * self.rng.uniform(math.pi / 2, math.pi)
                self.target = pose.theta + turn
                return 0.0, 0.0
        return 0.3, 0.0


def drive(
    sim: Sim,
    driver: Callable[[Pose2D], tuple[float, float] | None],
    seconds: float,
    on_update: Callable[[], None] | None = None,
) -> None:
    for _ in range(round(seconds / 0.01)):
        cmd = driver(sim.twin.true_pose)
        if cmd is None:
            return
        if sim.step(cmd) and on_update is not None:
            on_update()


def free_pose(
    rng: np.random.Generator, near: Pose2D | None = None, dist: float = 3.0, clearance: float = 0.8
) -> Pose2D:
    """A random pose at least ``clearance`` from anything (``dist`` from ``near``)."""
    from scipy import ndimage

    grid = WORLD.static_grid()
    room = ndimage.distance_transform_edt(grid.data == 0) * grid.resolution
    for _ in range(10_000):
        if near is None:
            x, y = rng.uniform(0.0, 12.0), rng.uniform(0.0, 9.0)
        else:
            a = rng.uniform(-math.pi, math.pi)
            x, y = near.x + dist * math.cos(a), near.y + dist * math.sin(a)
        c = grid.world_to_cell(np.array([x, y]))
        if grid.in_bounds(c) and room[c[1], c[0]] > clearance:
            return Pose2D(x, y, float(rng.uniform(-math.pi, math.pi)))
    raise AssertionError("no free pose found")


def converged_within(sim: Sim, driver, max_travel: float, *, hold_for: float = 1.0) -> float | None:
    """Drive until the estimate has stayed within 0.25 m and 10° of the truth for
    ``hold_for`` metres; returns the travel (from now) at which it got there, or None
    if that did not happen within ``max_travel`` metres."""
    base = sim.travel
    since: float | None = None
    while sim.travel - base < max_travel + hold_for:
        if sim.step(driver(sim.twin.true_pose)):
            d, a = sim.error()
            if d < 0.25 and a < math.radians(10.0):
                since = sim.travel - base if since is None else since
                if sim.travel - base >= since + hold_for:
                    return since
            else:
                since = None
            if since is None and sim.travel - base > max_travel:
                return None
    return since if since is not None and since <= max_travel else None


# --------------------------------------------------------------------------- acceptance


@pytest.mark.slow
def test_tracking_60s_with_wheel_errors_and_lidar_noise():
    start = WORLD.robot_start
    params = amcl(
        initial_pose_x=start.x + 0.2, initial_pose_y=start.y - 0.1, initial_pose_a=start.theta + 0.1
    )  # wrong by 22 cm, 6° (cov: 0.5 m, 15°)
    sim = Sim(start, seed=0, params=params)
    errors: list[tuple[float, float]] = []

    def record() -> None:
        if sim.travel > 2.0:  # after convergence
            errors.append(sim.error())

    route = ROUTES["1-2"] + ROUTES["2-3"][1:] + ROUTES["3-4"][1:]
    drive(sim, Route(route), 60.0, record)
    assert sim.plc.clock.now() >= 59.9 and sim.travel > 12.0  # it really drove
    e = np.array(errors)
    assert len(e) > 40
    assert math.sqrt(np.mean(e[:, 0] ** 2)) <= 0.05
    assert math.degrees(math.sqrt(np.mean(e[:, 1] ** 2))) <= 2.0
    # Odometry alone would be off by far more (the wheel error turns the robot).
    odo = sim.plc.link.odometry.pose
    dead_reckoning = start.compose(odo)
    assert error(dead_reckoning, sim.twin.true_pose)[0] > 0.1
    assert sim.loc.quality().ok, sim.loc.quality().reasons


@pytest.mark.slow
def test_global_localisation_converges_within_10m():
    """9 of 10 seeds from particles over the whole free space. 20000 particles: with
    the robot's 5000 the lab's 86 m² of free space leave about one particle within
    0.3 m and 0.2 rad of the truth, and 7 of these 10 seeds converge."""
    converged = []
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        sim = Sim(free_pose(rng), seed, amcl(max_particles=20000), samples=1800, skew=False)
        sim.loc.global_localisation()
        assert sim.loc.filter.particle_count == 20000
        converged.append(converged_within(sim, Wander(seed), 10.0))
    ok = [c for c in converged if c is not None]
    assert len(ok) >= 9, converged


@pytest.mark.slow
def test_kidnapped_robot_recovers_within_10m():
    """Localised, then carried 3 m away (any new heading); recovery alphas on. ROS
    restarts w_slow and w_fast after every injection, which stops the injection long
    before a random particle lands near the truth; ``recovery_reset=False`` keeps the
    averages (augmented MCL as in Probabilistic Robotics)."""
    recovered = []
    for seed in range(10):
        rng = np.random.default_rng(200 + seed)
        start = free_pose(rng)
        params = amcl(
            max_particles=20000,
            recovery_alpha_slow=0.001,
            recovery_alpha_fast=0.1,
            recovery_reset=False,
            initial_pose_x=start.x,
            initial_pose_y=start.y,
            initial_pose_a=start.theta,
            initial_cov_xx=0.01,
            initial_cov_yy=0.01,
            initial_cov_aa=0.01,
        )
        sim = Sim(start, seed, params, samples=1800, skew=False)
        wander = Wander(seed)
        while sim.travel < 1.5:
            sim.step(wander(sim.twin.true_pose))
        assert sim.error()[0] < 0.1  # localised before the kidnapping
        new = free_pose(rng, near=sim.twin.true_pose, dist=3.0)
        sim.twin.set_true_pose(new)
        sim.truth[-1] = new
        assert sim.error()[0] > 2.0
        recovered.append(converged_within(sim, wander, 10.0))
    ok = [r for r in recovered if r is not None]
    assert len(ok) >= 8, recovered


def code_reading(robot: Pose2D) -> Pose2D:
    """The robot pose an initial_pos code gives: the code's map pose from its text, and
    where it lies in base_link (here exact; nav_stack.qr measures it from pixels)."""
    code = WORLD.codes[0]
    assert code.text.startswith("initial_pos")
    _, x, y, th = code.text.split()
    code_in_map = Pose2D(float(x), float(y), float(th))
    code_in_base = robot.inverse().compose(code.pose)
    return robot_pose_from_code(code_in_map, code_in_base)


def test_initial_pos_code_reinitialises_a_wrong_filter(caplog):
    start = WORLD.robot_start
    params = amcl(
        initial_pose_x=start.x + 2.0, initial_pose_y=start.y + 1.0, initial_pose_a=start.theta - 1.0
    )  # localisation wrong by 2.2 m, 57°
    sim = Sim(start, seed=3, params=params)
    sim.hold(1.0)
    assert sim.error()[0] > 1.5
    assert not sim.loc.quality().ok
    with caplog.at_level(logging.INFO, logger="navexec.nav_stack.localisation"):
        reading_cov = np.diag([2e-4**2, 2e-4**2, 0.007**2])  # from the corner pixels
        jump = sim.loc.on_initial_pos(code_reading(sim.twin.true_pose), reading_cov, 1.0)
    assert jump.mode == "reinit"
    assert jump.distance == pytest.approx(error(jump.before, start)[0], abs=0.05)
    assert any("initial_pos" in r.message and "pose jump" in r.message for r in caplog.records)
    d, a = sim.error()
    assert d <= 0.01 and math.degrees(a) <= 1.0
    # The cloud is as wide as the code's placement is known (1 cm, 1°), plus the reading.
    cov = sim.loc.estimate().cov
    assert math.sqrt(cov[0, 0]) == pytest.approx(0.01, rel=0.1)
    assert math.sqrt(cov[2, 2]) == pytest.approx(math.hypot(math.radians(1.0), 0.007), rel=0.1)
    # The filter keeps it from there on, scans and all.
    drive(sim, Route(ROUTES["1-2"]), 12.0)
    d, a = sim.error()
    assert d <= 0.05 and math.degrees(a) <= 2.0


def test_initial_pos_code_is_a_measurement_when_confident():
    start = WORLD.robot_start
    params = amcl(
        initial_pose_x=start.x,
        initial_pose_y=start.y,
        initial_pose_a=start.theta,
        initial_cov_xx=0.05**2,
        initial_cov_yy=0.05**2,
        initial_cov_aa=0.05**2,
    )
    sim = Sim(start, seed=4, params=params)
    drive(sim, Route([(3.0, 1.5)]), 5.0)
    sim.hold(0.5)
    assert sim.loc.quality().ok
    before = sim.loc.estimate().pose
    truth = sim.twin.true_pose
    jump = sim.loc.on_initial_pos(code_reading(truth))
    assert jump.mode == "measurement"
    after = sim.loc.estimate().pose
    assert error(after, truth)[0] <= min(0.01, error(before, truth)[0])
    assert math.degrees(error(after, truth)[1]) <= 1.0
    # A code that disagrees with a confident filter re-initialises it.
    far = truth.compose(Pose2D(0.0, 1.0, 0.0))
    assert sim.loc.on_initial_pos(far).mode == "reinit"
    assert error(sim.loc.estimate().pose, far)[0] <= 0.01
    # With qr_mode "reinit" a code always re-initialises.
    sim.loc.settings = LocaliserParams(qr_mode="reinit")
    assert sim.loc.on_initial_pos(code_reading(truth)).mode == "reinit"


def test_odometry_reset_after_an_estop_keeps_the_map_pose():
    start = WORLD.robot_start
    params = amcl(
        initial_pose_x=start.x,
        initial_pose_y=start.y,
        initial_pose_a=start.theta,
        initial_cov_xx=0.05**2,
        initial_cov_yy=0.05**2,
        initial_cov_aa=0.05**2,
    )
    # (without the refinement at rest, which would rightly move the estimate meanwhile)
    sim = Sim(start, seed=5, params=params, settings=LocaliserParams(refine_at_rest=False))
    route = Route(ROUTES["1-2"] + ROUTES["2-3"][1:])
    drive(sim, route, 8.0)
    odom_before = sim.plc.link.odometry
    assert odom_before.pose.distance_to(Pose2D()) > 1.0 and odom_before.speed > 0.2
    pose_before, m2o_before = sim.loc.estimate().pose, sim.loc.map_to_odom()
    particles, updates = sim.loc.filter.poses.copy(), sim.updates
    sim.twin.press_estop()  # while driving: the robot stops dead, the PLC zeroes x, y, th
    sim.hold(0.6)
    sim.twin.release_estop()
    sim.plc.link.request_reset()  # the operator resets it
    for _ in range(300):  # the link re-asserts ros_start; the PLC comes back at zero
        sim.step((0.0, 0.0))
    odom_after = sim.plc.link.odometry
    assert odom_after.epoch == odom_before.epoch + 1
    assert odom_after.pose.distance_to(Pose2D()) < 1e-9
    assert sim.loc.resets >= 1
    # Same map pose (the robot rolled at most one 20 ms odometry sample further), a new
    # map -> odom, and the jump never reached the motion model.
    assert error(sim.loc.estimate().pose, pose_before)[0] < 0.015
    assert sim.loc.map_to_odom().distance_to(m2o_before) > 1.0
    assert sim.updates == updates and np.array_equal(sim.loc.filter.poses, particles)
    drive(sim, route, 12.0)
    d, a = sim.error()
    assert sim.travel > 5.0 and d <= 0.05 and math.degrees(a) <= 2.0


def test_quality_signal_and_its_reasons():
    start = WORLD.robot_start
    params = amcl(
        initial_pose_x=start.x,
        initial_pose_y=start.y,
        initial_pose_a=start.theta,
        initial_cov_xx=0.05**2,
        initial_cov_yy=0.05**2,
        initial_cov_aa=0.05**2,
    )
    sim = Sim(start, seed=6, params=params)
    q = sim.loc.quality()
    assert not q.ok and "no laser update yet" in q.reasons
    drive(sim, Route([(3.5, 1.8)]), 8.0)
    q = sim.loc.quality()
    assert q.ok and q.reasons == []
    assert q.cov_xy_max_std < 0.25 and q.beams_explained > 0.7 and 0 < q.ess_fraction <= 1
    # Lost: particles everywhere.
    sim.loc.global_localisation()
    sim.hold(0.3)
    q = sim.loc.quality()
    assert not q.ok and any("position std" in r for r in q.reasons)
    # Confidently wrong: a tight cloud 1 m off; the scans do not fit the map there.
    wrong = sim.twin.true_pose.compose(Pose2D(0.0, 1.0, 0.3))
    sim.loc.settings = LocaliserParams(qr_mode="reinit", relocalise=False)
    sim.loc.on_initial_pos(wrong)
    sim.loc.filter.force_update()
    sim.hold(0.2)
    q = sim.loc.quality()
    assert q.beams_explained < 0.5 and q.beams_contradicting > 0.25
    assert not q.ok and any("beams explained" in r for r in q.reasons)


def test_the_map_agreement_of_a_robot_standing_still_follows_what_it_sees_now():
    """Stopped (no filter update for want of motion), the robot sees what the map
    does not have: people crowding it only shorten the beams, so it stays sure of its
    pose; a scan that sees through the map's walls (taken 1 m and 17 degrees off) says
    the pose is wrong; once the scans fit again all is well, still without a filter
    update (it used to judge the last update's scan for as long as the robot stood,
    and a safe stop on it never ended)."""
    import dataclasses

    start = WORLD.robot_start
    params = amcl(initial_pose_x=start.x, initial_pose_y=start.y, initial_pose_a=start.theta,
                  initial_cov_xx=0.05**2, initial_cov_yy=0.05**2, initial_cov_aa=0.05**2)
    sim = Sim(start, seed=6, params=params)
    drive(sim, Route([(3.5, 1.8)]), 8.0)
    sim.hold(3.0)  # stopped (and any refinement at rest done)
    assert sim.loc.quality().ok
    updates = sim.updates
    now, here = sim.plc.clock.now(), sim.twin.true_pose
    scan = sim.lidar.scan_at(now, here)
    sim.loc.on_scan(dataclasses.replace(scan, ranges=np.minimum(scan.ranges, 0.35)))
    q = sim.loc.quality()
    assert q.beams_explained < 0.5 and q.beams_contradicting == 0.0 and q.ok  # crowded
    sim.loc.on_scan(sim.lidar.scan_at(now, here.compose(Pose2D(0.0, 1.0, 0.3))))
    q = sim.loc.quality()
    assert not q.ok and any("seen through its walls" in r for r in q.reasons)
    sim.hold(0.3)  # the scans fit the map again
    assert sim.loc.quality().ok and sim.updates == updates


def test_same_seed_same_run():
    def run(seed: int) -> list[tuple[float, float, float]]:
        start = WORLD.robot_start
        sim = Sim(
            start,
            seed,
            amcl(initial_pose_x=start.x, initial_pose_y=start.y, initial_pose_a=start.theta),
        )
        out = []
        drive(sim, Route(ROUTES["1-2"]), 6.0, lambda: out.append(tuple(sim.loc.estimate().pose)))
        return out

    a, b, c = run(1), run(1), run(2)
    assert len(a) > 5 and a == b
    assert a != c


# --------------------------------------------------------------------------- units


def plain_localiser(**settings) -> Localiser:
    return Localiser(WORLD.grid, amcl(), MOUNT, 0, LocaliserParams(**settings))


def test_odometry_is_interpolated_at_the_scan_time():
    loc = plain_localiser()
    assert loc.odometry_at(0.0) is None
    loc.on_odometry(Pose2D(0.0, 0.0, 0.0), 1, 1.0)
    loc.on_odometry(Pose2D(0.02, 0.0, 0.1), 1, 1.02)
    mid = loc.odometry_at(1.015)
    assert mid.x == pytest.approx(0.015) and mid.theta == pytest.approx(0.075)
    assert loc.odometry_at(0.5) == Pose2D(0.0, 0.0, 0.0)  # clamped to the history
    assert loc.odometry_at(9.0) == Pose2D(0.02, 0.0, 0.1)


def test_reset_detection_by_epoch_and_by_jump():
    loc = plain_localiser()
    loc.on_odometry(Pose2D(1.0, 0.0, 0.0), 1, 0.00)
    assert not loc.on_odometry(Pose2D(1.005, 0.0, 0.0), 1, 0.02)  # 0.25 m/s: plausible
    assert loc.on_odometry(Pose2D(1.005, 0.0, 0.0), 2, 0.04)  # new epoch
    assert loc.on_odometry(Pose2D(0.0, 0.0, 0.0), 2, 0.06)  # 1 m in 20 ms: a reset
    assert not loc.on_odometry(Pose2D(0.0, 0.0, 0.05), 2, 0.08)
    assert loc.on_odometry(Pose2D(0.0, 0.0, 1.0), 2, 0.10)  # 0.95 rad in 20 ms
    assert loc.resets == 3
    # A scan from before the last reset has no odometry any more: dropped.
    scan = LidarTwin(WORLD, MOUNT, seed=0).scan_at(0.09, WORLD.robot_start)
    assert not loc.on_scan(scan, stamp=0.09)
    assert loc.scans_dropped == 1


def test_bad_input_is_rejected_with_a_reason():
    loc = plain_localiser()
    with pytest.raises(InputError, match="finite"):
        loc.on_initial_pos(Pose2D(math.nan, 0.0, 0.0))
    with pytest.raises(InputError, match="initial_pos covariance"):
        loc.on_initial_pos(Pose2D(1.0, 1.0, 0.0), cov=np.ones((3, 3)) * -1)
    with pytest.raises(InputError, match="odometry"):
        loc.on_odometry(Pose2D(math.inf, 0.0, 0.0), 0, 0.0)
    with pytest.raises(ConfigError, match=r"localiser\.qr_mode"):
        LocaliserParams(qr_mode="sometimes")
    with pytest.raises(ConfigError, match=r"localiser\.max_xy_std"):
        LocaliserParams(max_xy_std=-1.0)


def test_from_profile_uses_the_profile():
    loc = Localiser.from_profile(WORLD.grid, PROFILE, seed=0)
    assert loc.filter.mount.as_array() == pytest.approx([0.0958, 0.0, math.pi])
    assert loc.filter.params.laser_sigma_hit == 0.045
    assert loc.settings.scan_time_offset == pytest.approx(-0.05)  # half a 10 Hz turn


def test_standing_still_refines_the_estimate_to_millimetres():
    """AMCL alone is a few centimetres off; after five scans at rest the estimate is
    fitted to the map's walls (refine_at_rest) and is millimetres from the truth."""
    start = WORLD.robot_start
    params = amcl(initial_pose_x=start.x, initial_pose_y=start.y, initial_pose_a=start.theta,
                  initial_cov_xx=0.05**2, initial_cov_yy=0.05**2, initial_cov_aa=0.05**2)
    sim = Sim(start, seed=2, params=params)
    drive(sim, Route(ROUTES["1-2"] + ROUTES["2-3"][1:]), 8.0)
    for _ in range(60):  # stop
        sim.step((0.0, 0.0))
    assert not sim.loc.settled
    before = sim.error()
    for _ in range(100):  # 1 s at rest: ten scans
        sim.step((0.0, 0.0))
    assert sim.loc.settled and sim.loc.refinements and sim.loc.refinements[-1].ok
    err = error(sim.loc.estimate().pose, sim.twin.true_pose)
    assert err[0] < 0.01 and err[1] < 0.005 and err[0] < before[0]
    sim.step((0.2, 0.0))
    for _ in range(30):
        sim.step((0.2, 0.0))
    assert not sim.loc.settled  # moving again


def test_a_filter_sure_of_a_pose_a_little_off_relocalises_nearby(caplog):
    """Wheels that slipped or a bump: the filter is tight round a pose 0.3 m and 8
    degrees off, where the scans do not fit the map. A pose nearby that the scans do fit
    takes over, standing still; 1.5 m off is beyond the search, and left to the codes
    and global localisation."""
    start = WORLD.robot_start
    sim = Sim(start, seed=6, params=amcl(initial_pose_x=start.x, initial_pose_y=start.y,
                                         initial_pose_a=start.theta))
    drive(sim, Route([(3.5, 1.8)]), 8.0)
    assert sim.loc.quality().ok and sim.error()[0] < 0.1
    settings = sim.loc.settings
    sim.loc.settings = LocaliserParams(qr_mode="reinit")
    sim.loc.on_initial_pos(sim.twin.true_pose.compose(Pose2D(0.25, -0.15, 0.14)))
    sim.loc.settings = settings
    assert sim.error()[0] > 0.25
    with caplog.at_level(logging.WARNING, logger="navexec.nav_stack.localisation"):
        sim.hold(1.0)
    assert len(sim.loc.relocalisations) >= 1
    assert sim.loc.relocalisations[0].mode == "relocalise"
    assert any("relocalised nearby" in r.message for r in caplog.records)
    d, a = sim.error()
    assert d < 0.06 and math.degrees(a) < 2.0
    sim.hold(1.0)
    assert sim.loc.quality().ok
    # Far off: nothing nearby fits, nothing is moved.
    sim.loc.settings = LocaliserParams(qr_mode="reinit")
    sim.loc.on_initial_pos(sim.twin.true_pose.compose(Pose2D(0.0, 1.5, 0.4)))
    sim.loc.settings = settings
    before = len(sim.loc.relocalisations)
    sim.hold(1.0)
    assert sim.error()[0] > 1.0 and not sim.loc.quality().ok
    assert len(sim.loc.relocalisations) - before <= 3


def test_an_unsure_localisation_is_re_anchored_on_a_code_in_view():
    """The tree's RelocaliseFromCode: unsure, a whole initial_pos code in view and the
    robot still: the Localiser takes the code's pose, once per sighting; confident, or
    moving, it is left alone."""
    import py_trees

    from navexec.behaviours.blackboard import Sighting
    from navexec.behaviours.localise import RelocaliseFromCode
    from navexec.hardware.plc.link import OdometrySample
    from navexec.nav_stack.qr import QrReading, parse_qr_text

    start = WORLD.robot_start
    sim = Sim(start, seed=6, params=amcl(initial_pose_x=start.x, initial_pose_y=start.y,
                                         initial_pose_a=start.theta))
    sim.hold(1.0)
    sim.loc.settings = LocaliserParams(qr_mode="reinit", relocalise=False)
    sim.loc.on_initial_pos(sim.twin.true_pose.compose(Pose2D(0.0, 1.5, 0.4)))
    sim.hold(0.3)
    assert not sim.loc.quality().ok and sim.error()[0] > 1.0
    truth = sim.twin.true_pose
    text = WORLD.codes[0].text
    reading = QrReading(text, parse_qr_text(text), robot_in_map=code_reading(truth),
                        robot_in_map_cov=np.diag([1e-6, 1e-6, 1e-5]))
    py_trees.blackboard.Blackboard.clear()
    node = RelocaliseFromCode(sim.loc)
    bb = py_trees.blackboard.Client(name="test")
    for key in ("now", "detections", "odometry", "loc_quality", "localised", "mission"):
        bb.register_key(key, access=py_trees.common.Access.WRITE)
    od = sim.plc.link.odometry
    bb.now, bb.localised, bb.loc_quality = 20.0, True, sim.loc.quality()
    bb.detections = [Sighting(reading, 19.9)]
    moving = OdometrySample(od.stamp, od.pose, 0.2, 0.0, 0.0, od.epoch)
    bb.odometry = moving
    node.tick_once()
    assert sim.error()[0] > 1.0  # not read while moving
    bb.odometry = OdometrySample(od.stamp, od.pose, 0.0, 0.0, 0.0, od.epoch)
    node.tick_once()
    assert node.status == py_trees.common.Status.SUCCESS
    assert sim.error()[0] < 0.02
    events = [e for _, e in bb.mission.events]
    assert any(e.startswith(f"relocalised from '{text}'") for e in events)
    node.tick_once()  # the same sighting is not used twice
    assert len([e for _, e in bb.mission.events if e.startswith("relocalised")]) == 1
    py_trees.blackboard.Blackboard.clear()


def test_the_quality_is_kept_until_the_filter_or_the_scan_changes():
    start = WORLD.robot_start
    sim = Sim(start, seed=6, params=amcl(initial_pose_x=start.x, initial_pose_y=start.y,
                                         initial_pose_a=start.theta))
    sim.hold(0.5)
    q = sim.loc.quality()
    assert sim.loc.quality() is q  # asked twice in a tick: judged once
    sim.hold(0.1)  # a new scan
    q2 = sim.loc.quality()
    assert q2 is not q
    sim.loc.filter.reanchor_odom(Pose2D(0.0, 0.0, 0.1))
    assert sim.loc.quality() is not q2
    sim.loc.settings = LocaliserParams(min_beams_explained=0.9)
    assert sim.loc.quality() is not q2
