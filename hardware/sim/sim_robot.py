"""The simulated robot: every twin stepped together on one simulated clock.

:class:`SimRobot` implements :class:`hardware.robot.Robot`. Time moves only in
:meth:`SimRobot.advance`; each 10 ms the PLC twin cycles, the real
:class:`~hardware.plc.link.PlcLink` steps on its own period through an in-process
transport, the lidar twin's LD06 bytes go through the real parser and scan
assembler, people walk, and the robot's true footprint is checked against the
world. Camera frames are rendered by the camera twin when asked for and read by the
real QR detector. The same seed gives the same run.

:class:`Disturbances` schedules what scenario tests need: PLC link drops, a silent
lidar, emergency stops, a failed camera, wheel errors and lidar dropouts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from navexec.hardware.camera.detector import Detection, QrDetector
from navexec.hardware.camera.driver import CameraHealth, Frame
from navexec.hardware.lidar.assembler import Ld06Pipeline
from navexec.hardware.lidar.ld06 import PACKET_SIZE
from navexec.hardware.plc.factory import link_kwargs, twin_from_profile
from navexec.hardware.plc.lockstep import LockstepPlc
from navexec.hardware.plc.twin import WheelErrors
from navexec.hardware.robot import DeviceHealth, device_health
from navexec.hardware.sim import step_aside
from navexec.hardware.sim.camera_twin import CameraTwin
from navexec.hardware.sim.lidar_twin import LidarTwin
from navexec.hardware.sim.world import FloorCode, Person, World, signed_distance_to_polygon
from navexec.nav_stack import footprint as fpt
from navexec.nav_stack.clock import SimClock
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.kinematics import body_twist
from navexec.nav_stack.qr import CameraModel
from navexec.nav_stack.scan import LaserScan

Window = tuple[float, float]


def _active(windows: list[Window], t: float) -> bool:
    if not windows:  # the usual case, asked several times a PLC cycle
        return False
    return any(a <= t < b for a, b in windows)


@dataclass
class Disturbances:
    """Things that go wrong, scheduled in simulated seconds."""

    link_drops: list[Window] = field(default_factory=list)
    lidar_silent: list[Window] = field(default_factory=list)
    camera_fail: list[Window] = field(default_factory=list)
    estops: list[Window] = field(default_factory=list)  # (pressed, released)
    # the operator's reset after an e-stop: navexec reset at these times (s), or the
    # reset button wired to GVL.estop_reset held down in these windows
    resets: list[float] = field(default_factory=list)
    reset_button: list[Window] = field(default_factory=list)
    wheel_errors: WheelErrors | None = None
    # the robot lifted and set down (a bump, a push, wheels that slipped): at each time
    # (s) it is moved by (dx, dy m, dθ rad) in its own frame; the odometry sees nothing
    carried: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)
    lidar_dropout: float = 0.0
    lidar_noise: float | None = None  # None: the profile's range noise
    show_codes: bool = True  # a person shows the world's shown_codes
    polite_people: bool = True  # people mind the robot (False: they walk through it)
    # people do not give way: they keep walking and stop only short of touching the
    # robot (FIRM manners); False: POLITE manners (they wait, turn back, step aside)
    firm_people: bool = False
    # with firm_people: only the people of these names are firm, the rest polite (None:
    # everyone; a zoo keeps firm only those the robot has room to pass)
    firm_names: frozenset[str] | None = None
    # people who stand at their path's first point until the robot's body has come
    # within BLOCKER_NEAR of them, then stand this many seconds more and walk on, away
    # from the robot (a person chatting in a doorway): name -> seconds
    blockers: dict[str, float] = field(default_factory=dict)
    shown_at: float = 3.0  # when the person starts showing the first code (s)
    shown_for: float = 8.0


@dataclass(frozen=True)
class Manners:
    """How simulated people treat the robot (metres, seconds).

    A person looks ``lookahead`` s along their path; when walking on would bring them
    within ``gap`` of the robot's body, nearer than they are now, they wait where they
    are. Kept waiting ``turn_back_after`` s they turn back along their path;
    ``back_off`` True: they also turn back when the robot closes in on them while they
    wait, and then keep ``wary_gap`` for ``wary_for`` s; ``step_aside`` True: one whose
    way back leads into the robot too steps aside (:mod:`hardware.sim.step_aside`).
    """

    lookahead: float
    gap: float
    turn_back_after: float
    back_off: bool
    step_aside: bool
    wary_gap: float
    wary_for: float


#: People who give way: they keep a quarter metre, turn back after 4 s of waiting and
#: step out of the robot's way.
POLITE = Manners(lookahead=0.6, gap=0.25, turn_back_after=4.0, back_off=True,
                 step_aside=True, wary_gap=0.6, wary_for=20.0)
#: People who do not: they walk their path, stop only a hand's breadth short of the
#: body, never step aside, and turn back only after standing half a minute in front
#: of a robot that does not move for them. The robot must wait, yield or pass.
FIRM = Manners(lookahead=0.1, gap=0.05, turn_back_after=30.0, back_off=False,
               step_aside=False, wary_gap=0.05, wary_for=0.0)
#: A blocker's start delay until the robot comes near (s): longer than any mission.
BLOCKED_FOREVER = 1.0e7
#: A blocker leaves once the robot's body has come this near (m), after their hold.
BLOCKER_NEAR = 1.5


@dataclass
class TruthRecord:
    """What really happened, for the summary and the tests."""

    poses: list[tuple[float, Pose2D]] = field(default_factory=list)
    min_clearance: float = math.inf
    min_clearance_at: tuple[float, Pose2D] | None = None  # when and where
    collisions: int = 0
    collision_times: list[float] = field(default_factory=list)
    distance: float = 0.0
    # (t, Vx mm/s, Vth rad/s) as the PLC holds them, every 50 ms.
    plc_commands: list[tuple[float, float, float]] = field(default_factory=list)


class SimRobot:
    """A robot in a simulated world; see the module docstring."""

    PLC_DT = 0.01
    CHECK_EVERY = 5  # PLC cycles between collision checks (50 ms)
    LOG_EVERY = 10  # PLC cycles between recorded true poses (100 ms)

    def __init__(
        self,
        world: World,
        profile,
        seed: int = 0,
        disturbances: Disturbances | None = None,
        clock: SimClock | None = None,
        start_pose: Pose2D | None = None,
        plc=None,
        lidar: bool = True,
    ) -> None:
        """``plc``: a factory ``plc(twin, clock)`` of what cycles the PLC twin each
        10 ms (``tick()``, ``transport``, ``link``); default a
        :class:`~hardware.plc.lockstep.LockstepPlc` with the real link in lockstep.
        ``lidar`` False: no lidar is cast here (the hardware-in-the-loop world, whose
        lidar twin is a process of its own)."""
        self.world = world
        self.profile = profile
        self.seed = seed
        self.dist = disturbances or Disturbances()
        self.clock = clock or SimClock()
        start = start_pose or world.robot_start
        twin = twin_from_profile(profile, self.dist.wheel_errors, seed, start)
        self.plc = plc(twin, self.clock) if plc is not None else LockstepPlc(
            twin, self.clock, **link_kwargs(profile))
        self.link = self.plc.link
        self.twin = twin
        self._lidar_on = lidar
        noise = self.dist.lidar_noise
        if noise is None:
            noise = profile.lidar.range_noise
        self.lidar_twin = LidarTwin.from_profile(
            world, profile, seed=seed, noise_std=noise, dropout_prob=self.dist.lidar_dropout
        )
        self.lidar_mount = self.lidar_twin.mount
        self.pipeline = Ld06Pipeline.from_profile(profile, filters=True)
        self.camera_model = CameraModel.from_profile(profile)
        self._floor_codes = list(world.codes)
        self.camera = CameraTwin(
            self._floor_codes,
            self.camera_model,
            seed=seed,
            pose_source=lambda: self.twin.true_pose,
            velocity_source=lambda: self._true_twist(),
            clock=self.clock,
        )
        self._detector = QrDetector()
        self.footprint = profile.footprint
        self._body_reach = fpt.circumscribed_radius(self.footprint)
        self.truth = TruthRecord()
        self._scan: LaserScan | None = None
        self._scan_listeners: list[Callable[[LaserScan], None]] = []
        self._lidar_t = 0.0
        self._pending: list[tuple[int, int, float, Pose2D]] = []  # lidar packets to cast
        self._k = 0
        self._yield_next = 0  # first PLC cycle at which people look at the robot again
        self._waited: dict[int, float] = {}  # person index -> seconds kept waiting
        self._aside: dict[int, step_aside.Aside] = {}  # person index -> stepping aside
        self._wary: dict[int, float] = {}  # person index -> keeps the wider gap until
        self.manners = [FIRM if self._firm(p.name) else POLITE for p in self.world.people]
        self._blocking = self._blockers()  # person index -> hold (s), still standing
        self._estop_state = False
        self._shown_index = 0
        self._shown_since: float | None = None
        self._shown_anchor: Pose2D | None = None
        self._held: FloorCode | None = None
        self._last_pose = start
        self._check(0.0)

    # -- Robot interface -----------------------------------------------------------
    def start(self) -> None:
        self.link.begin()

    def stop(self) -> None:
        self.link.halt()
        self.advance(0.1)
        self.link.stop()

    def latest_scan(self) -> LaserScan | None:
        return self._scan

    def add_scan_listener(self, listener: Callable[[LaserScan], None]) -> None:
        """Call ``listener`` with every complete scan, as it completes (in
        :meth:`advance`): a tick sees only the newest, and the lidar turns faster than
        the control loop ticks (a recording wants every turn)."""
        self._scan_listeners.append(listener)

    def latest_frame(self) -> Frame | None:
        if self.camera.health is not CameraHealth.OK:
            return None
        return self.camera.latest()

    def detect_codes(self, frame: Frame) -> list[Detection]:
        return self._detector.detect(frame.image)

    def health(self) -> dict[str, DeviceHealth]:
        out = device_health(self.link, None, self.camera)
        t = self.clock.now()
        last = self._scan.stamp if self._scan is not None else None
        silent = _active(self.dist.lidar_silent, t)
        out["lidar"] = DeviceHealth(
            ok=last is not None and t - last < 0.35 and not silent,
            state="streaming" if last is not None and t - last < 0.35 else "stale",
            message="no scan" if last is None else "",
            last_data=last,
        )
        return out

    # -- time ------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Step the world ``dt`` seconds in 10 ms PLC cycles.

        The lidar's packets of each cycle are cast from the robot's pose in that cycle
        but all at once at the end (one ray cast instead of one a cycle; nothing reads
        the scan in between), then handed to the driver as each cycle's bytes with
        their arrival times, parsed in one pass (``Ld06Pipeline.feed_chunks``).
        """
        for _ in range(max(1, round(dt / self.PLC_DT))):
            self._cycle()
        self._flush_lidar()

    def _flush_lidar(self) -> None:
        """Cast the packets of the cycles since the last flush and feed them in."""
        pending, self._pending = self._pending, []
        runs: list[list[tuple[int, int, float, Pose2D]]] = []
        for item in pending:  # contiguous packet ranges (a silent lidar leaves gaps)
            if runs and runs[-1][-1][1] == item[0]:
                runs[-1].append(item)
            else:
                runs.append([item])
        for run in runs:
            first = run[0][0]
            poses = np.repeat(np.array([tuple(pose) for _, _, _, pose in run], dtype=float),
                              [p1 - p0 for p0, p1, _, _ in run], axis=0)
            data = self.lidar_twin.simulate(first, run[-1][1], poses).to_bytes()
            n = PACKET_SIZE
            chunks = [(data[(p0 - first) * n:(p1 - first) * n], stamp) for p0, p1, stamp, _ in run]
            for scan in self.pipeline.feed_chunks(chunks):  # as if cycle by cycle
                self._scan = scan
                for listener in self._scan_listeners:
                    listener(scan)

    def _cycle(self) -> None:
        t0 = self.clock.now()
        self._disturb(t0)
        self.plc.tick()  # advances the clock by one PLC cycle
        t1 = self.clock.now()
        self._k += 1
        pose = self.twin.true_pose
        if self._lidar_on and not _active(self.dist.lidar_silent, t0):
            p0, p1 = self.lidar_twin.packet_range(self._lidar_t, t1)
            if p1 > p0:  # cast in _flush_lidar
                self._pending.append((p0, p1, t1, pose))
        self._lidar_t = t1
        self.truth.distance += math.hypot(pose.x - self._last_pose.x, pose.y - self._last_pose.y)
        self._last_pose = pose
        if self._k % self.CHECK_EVERY == 0:
            self._check(t1)
        if self._k % self.LOG_EVERY == 0:
            self.truth.poses.append((t1, pose))
        self._show_codes(t1, pose)
        if self._blocking:
            self._release_blockers(t1, pose)
        if self.dist.polite_people and self.world.people:
            if self._aside:
                self._aside_legs(t1)
            self._people_yield(t1, pose)

    def _disturb(self, t: float) -> None:
        self.plc.transport.online = not _active(self.dist.link_drops, t)
        pressed = _active(self.dist.estops, t)
        if pressed != self._estop_state:
            if pressed:
                self.twin.press_estop()
            else:
                self.twin.release_estop()
            self._estop_state = pressed
        if self.dist.reset_button:
            self.twin.set_reset_button(_active(self.dist.reset_button, t))
        if self.dist.resets and any(t <= r < t + self.PLC_DT for r in self.dist.resets):
            self.link.request_reset()
        for when, move in self.dist.carried:
            if when <= t < when + self.PLC_DT:
                self.twin.set_true_pose(self.twin.true_pose.compose(Pose2D(*move)))
        if _active(self.dist.camera_fail, t):
            self.camera.fail("camera unplugged (simulated)")
        elif self.camera.health is CameraHealth.DISCONNECTED:
            self.camera.restore()

    def _check(self, t: float) -> None:
        self.truth.plc_commands.append(
            (t, float(self.twin.read("GVL.Vx")), float(self.twin.read("GVL.Vth")))
        )
        # Only a value below the smallest so far is kept, so the exact distance is
        # needed only up to it (a cap above 0 keeps every touch a collision).
        cap = min(1.0, max(self.truth.min_clearance, self.world.resolution))
        c = self.world.clearance(self.footprint, self.twin.true_pose, t, max_distance=cap)
        if c < self.truth.min_clearance:
            self.truth.min_clearance = c
            self.truth.min_clearance_at = (t, self.twin.true_pose)
        if c <= 0.0:
            if not self.truth.collision_times or t - self.truth.collision_times[-1] > 1.0:
                self.truth.collisions += 1
            self.truth.collision_times.append(t)

    ROBOT_TOP_SPEED = 1.0  # m/s: more than base_link can go (0.5 m/s a wheel)
    TURN_BACK_AFTER = POLITE.turn_back_after  # s (the polite people's, for the tests)

    def _firm(self, name: str) -> bool:
        """Whether the person of ``name`` has FIRM manners (``Disturbances``)."""
        names = self.dist.firm_names
        return self.dist.firm_people and (names is None or name in names)

    def _blockers(self) -> dict[int, float]:
        """The blockers (``Disturbances.blockers``), standing at their first point."""
        names = {p.name: i for i, p in enumerate(self.world.people)}
        missing = sorted(set(self.dist.blockers) - set(names))
        if missing:
            raise ValueError(f"blockers: no person named {', '.join(missing)} in the world")
        out = {}
        for name, hold in self.dist.blockers.items():
            if not (hold >= 0.0 and math.isfinite(hold)):
                raise ValueError(f"blockers: {name}: hold must be >= 0 s, got {hold}")
            i = names[name]
            self.world.people[i] = replace(self.world.people[i], start_delay=BLOCKED_FOREVER)
            out[i] = float(hold)
        return out

    def _release_blockers(self, t: float, pose: Pose2D) -> None:
        """A blocker still standing walks on ``hold`` s after the robot came near, away
        from it: when their path leads toward the robot and its mirror through where
        they stand is as clear, they take the mirror (out of a door on the far side)."""
        people = self.world.people
        for i, hold in list(self._blocking.items()):
            p = people[i]
            x, y = p.position_at(t)
            if math.hypot(x - pose.x, y - pose.y) - p.radius > self._body_reach + BLOCKER_NEAR:
                continue
            path = np.asarray(p.path, dtype=float)
            mirror = 2.0 * path[0] - path[1:]
            here = np.array([pose.x, pose.y])
            if (np.linalg.norm(mirror[-1] - here) > np.linalg.norm(path[-1] - here)
                    and self._clear_walk(np.vstack([path[:1], mirror]), p.radius)):
                p = replace(p, path=np.vstack([path[:1], mirror]))
            people[i] = replace(p, start_delay=t + hold)
            del self._blocking[i]

    def _clear_walk(self, path: np.ndarray, radius: float) -> bool:
        """Whether a person of ``radius`` can walk ``path`` (K, 2) clear of the map's walls
        and the obstacles (every 5 cm)."""
        grid = self.world.grid
        room = self.world.room_for_key(0)
        seg = np.diff(path, axis=0)
        n = max(2, int(np.ceil(np.hypot(*seg.T).sum() / 0.05)) + 1)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*seg.T))])
        s = np.linspace(0.0, cum[-1], n)
        pts = np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], axis=1)
        cells = grid.world_to_cell(pts)
        if not grid.in_bounds(cells).all():
            return False
        return bool((room[cells[:, 1], cells[:, 0]][1:] >= radius).all())

    def _people_yield(self, t: float, pose: Pose2D) -> None:
        """People walk their paths but, like people, do not walk into the robot (see
        :class:`Manners`, POLITE or FIRM): one whose position ``lookahead`` s ahead
        comes within ``gap`` of the robot's body, nearer than they are now, waits where
        they are (their schedule slips by one cycle). One kept waiting
        ``turn_back_after`` s (a robot that waits for them in turn), or (``back_off``)
        that the robot comes within ``gap`` of while they wait, turns back along their
        path (:meth:`~hardware.sim.world.Person.turned_back`), and for ``wary_for`` s
        keeps ``wary_gap`` to the robot instead, room to drive round them. With
        ``step_aside``, one whose way back would close on the robot too (the end of
        their line) steps aside instead (:mod:`hardware.sim.step_aside`); one kept
        waiting while aside steps aside again from where they stand."""
        if self._k < self._yield_next:
            return  # nobody can be within reach yet (see below)
        ms = self.manners  # each person's
        people = self.world.people
        ahead = np.array([p.position_at(t + m.lookahead) for p, m in zip(people, ms,
                                                                           strict=True)])
        now_xy = np.array([p.position_at(t) for p in people])
        radii = np.array([p.radius for p in people])
        # Nobody within reach (the body's farthest corner plus the widest gap): no one
        # waits, the exact test below would find the same; and nobody can be before
        # the gap closes at the people's and the robot's top speeds.
        reach = self._body_reach + max(max(m.gap, m.wary_gap) for m in ms)
        near = np.minimum(np.hypot(ahead[:, 0] - pose.x, ahead[:, 1] - pose.y),
                          np.hypot(now_xy[:, 0] - pose.x, now_xy[:, 1] - pose.y)) - radii
        slack = float(near.min()) - reach
        if slack > 0.0:
            self._waited.clear()
            closing = max(p.speed for p in people) + self.ROBOT_TOP_SPEED
            self._yield_next = self._k + int(slack / (closing * self.PLC_DT))
            return
        local = pose.inverse().transform_points(ahead)
        gap = signed_distance_to_polygon(local, self.footprint) - radii
        keep = np.array([m.wary_gap if t < self._wary.get(i, -math.inf) else m.gap
                         for i, m in enumerate(ms)])
        now_gap = (signed_distance_to_polygon(pose.inverse().transform_points(now_xy),
                                              self.footprint) - radii)
        # wait only when walking on would bring them nearer (never when walking away)
        waiting = set(np.flatnonzero((gap < keep) & (gap < now_gap)).tolist())
        crowded = now_gap < np.array([m.gap for m in ms])  # closing in on them: step back
        if waiting:
            self._flush_lidar()  # the packets so far saw the people as they were
        for i in range(len(people)):
            if i not in waiting:
                self._waited.pop(i, None)
                continue
            p, m = people[i], ms[i]
            self._waited[i] = self._waited.get(i, 0.0) + self.PLC_DT
            tired = self._waited[i] >= m.turn_back_after
            aside = self._aside.get(i)  # while aside they never turn back
            fresh = t >= self._wary.get(i, -math.inf)  # not already stepping back
            backs_off = m.back_off and crowded[i] and fresh
            back = (p.turned_back(t) if aside is None and (tired or backs_off) else None)
            if tired and m.step_aside and (aside is not None or back is None
                          or not self._walks_away(back, t + m.lookahead, pose, now_gap[i])):
                spot = step_aside.find_spot(self.world, t, p.position_at(t), p.radius, pose,
                                            pose.transform_points(self.footprint), keep[i])
                if spot is not None:  # aside already: again, from where they stand
                    people[i], self._aside[i] = (step_aside.leave(p, t, spot) if aside is None
                                                 else step_aside.again(p, aside, t, spot))
                    self._waited.pop(i)
                    continue
            if back is not None:
                people[i] = back
                self._waited.pop(i)
                self._wary[i] = t + m.wary_for
            else:
                people[i] = replace(p, start_delay=p.start_delay + self.PLC_DT)

    def _walks_away(self, person: Person, then: float, pose: Pose2D, gap: float) -> bool:
        """Whether ``person``, walking on, is farther from the body than ``gap`` at
        ``then`` (now plus their lookahead)."""
        ahead = pose.inverse().transform_points(np.array([person.position_at(then)]))
        return float(signed_distance_to_polygon(ahead, self.footprint)[0]) - person.radius > gap

    def _aside_legs(self, t: float) -> None:
        """People stepping aside take their next leg when they finish one."""
        people = self.world.people
        for i, aside in list(self._aside.items()):
            nxt = step_aside.advance(people[i], aside, t)
            if nxt is None:
                continue
            self._flush_lidar()  # the packets so far saw the leg they leave
            people[i], rec = nxt
            if rec is None:
                del self._aside[i]
            else:
                self._aside[i] = rec

    def _true_twist(self) -> tuple[float, float]:
        vr, vl = self.twin.true_wheel_speeds
        return body_twist(vr, vl, self.twin.wheel_base)

    # -- for a world stepped on the wall clock (hardware.sim.hil) ---------------------
    def step_world(self) -> None:
        """One 10 ms cycle of the world: the PLC, people, shown codes, the truth."""
        self._cycle()

    @property
    def true_twist(self) -> tuple[float, float]:
        """The body's true (v m/s, w rad/s), from the true wheel speeds."""
        return self._true_twist()

    @property
    def held_code(self) -> FloorCode | None:
        """The code a person holds under the camera now, if any."""
        return self._held if self._shown_since is not None else None

    def _show_codes(self, t: float, pose: Pose2D) -> None:
        """A person holds the next shown code under the camera, centred, until the
        robot drives off (or ``shown_for`` runs out); then the next one, 2 s later. A
        robot still standing after the last one gets them all shown again, as a person
        would: a robot that was slow to start (the real drivers on a busy computer)
        still gets its goal."""
        shown = self.world.shown_codes if self.dist.show_codes else ()
        if self._shown_index >= len(shown):
            return
        if self._shown_since is None:
            if t >= self.dist.shown_at:
                self._shown_since = t
                self._shown_anchor = pose
                self._held = FloorCode(shown[self._shown_index], pose, size=0.06)
                self._floor_codes.append(self._held)
                self.camera.codes = list(self._floor_codes)
            return
        moved = self._shown_anchor is not None and (
            pose.distance_to(self._shown_anchor) > 0.05
            or abs(pose.theta - self._shown_anchor.theta) > 0.1
        )
        if moved or t - self._shown_since > self.dist.shown_for:
            self._floor_codes.remove(self._held)
            self.camera.codes = list(self._floor_codes)
            self._shown_index += 1
            if not moved and self._shown_index >= len(shown):
                self._shown_index = 0  # none was taken: show them again
            self._shown_since = None
            self.dist = replace(self.dist, shown_at=t + 2.0)

    @property
    def true_pose(self) -> Pose2D:
        return self.twin.true_pose
