"""The layer around the AMCL filter that the executive talks to.

:class:`Localiser` owns an :class:`~nav_stack.amcl.filter.AmclFilter` and adds what the robot
needs around it:

* **Odometry, with resets.** :meth:`Localiser.on_odometry` takes every odometry sample
  (pose in ``odom``, the PLC link's epoch, stamp) and keeps a short history so a scan
  is matched with the odometry at its own time (interpolated). The PLC zeroes its
  odometry after an emergency stop; the link counts those restarts in ``epoch``. A
  reset is detected when the epoch changes, and also when the pose jumps further
  than the robot can move between two samples (``max_odom_speed`` and
  ``max_odom_turn_rate`` times the time between them, plus a margin): the link
  reports the zeroed pose while the e-stop is still pressed, before the epoch moves
  on. On a reset the robot has not moved (the axes are unpowered), so its map pose
  is kept and only map → odom is re-anchored: the filter's odometry reference is
  re-expressed in the new odom frame (``new_T_old = pose_new ∘ pose_old⁻¹``). The
  jump is never fed to the motion model.
* **Scans.** :meth:`Localiser.on_scan` feeds a scan with the odometry interpolated at
  ``scan.stamp + scan_time_offset`` (a scan is stamped when its turn ends; the
  default −0.05 s looks the odometry up in the middle of a 10 Hz turn). A scan older
  than the last reset is dropped: its odometry no longer exists.
* **QR re-anchoring.** :meth:`Localiser.on_initial_pos` takes the robot's map pose
  from an ``initial_pos`` code. When the filter is not confident, or the code is far
  from the estimate, the filter is re-initialised at the code's pose with the code's
  covariance: the reading's own (from the corner pixels; a fraction of a millimetre)
  plus how well a code's map pose is known at all (``qr_sigma_xy``, ``qr_sigma_theta``:
  placement on the floor and the map's accuracy, default σ 1 cm and 1°). When the filter
  is confident (:meth:`quality` ok) and the code agrees within a gate (Mahalanobis
  distance² ≤ ``qr_gate_chi2`` under the sum of both covariances), the code is a
  measurement instead: every particle's weight is multiplied by
  ``exp(−½ dᵀ Σ_code⁻¹ d)``, ``d`` = particle − code (heading wrapped), and the set
  is resampled. Either way the pose jump is logged and returned (:class:`PoseJump`).
* **Confidence** (:meth:`Localiser.quality`, for the watchdog): see
  :class:`LocalisationQuality` and the thresholds in :class:`LocaliserParams`.
* **Relocalising nearby.** While the quality is not ok but the particles are tight (a
  filter sure of a wrong pose, not one searching), every scan is also judged by
  :class:`~nav_stack.amcl.fit.FitJudge`: when a pose within ``relocalise_window_xy``
  and ``relocalise_window_theta`` of the estimate explains far more of the scan than
  the estimate does, and most of it (the judge's ``found_above``), the filter is
  re-initialised there (σ ``relocalise_sigma_xy``, ``relocalise_sigma_theta``; sensor
  resetting) and the jump logged (:attr:`Localiser.relocalisations`), at most
  :data:`RELOCALISE_PER_SPELL` times until the quality is ok again. Slipping wheels and
  a bumped robot are recovered this way, standing still too; a robot carried further
  than the window needs a floor code or global localisation. A filter whose quality
  is ok is never touched.

All poses are :class:`~nav_stack.geometry.Pose2D`; all covariances 3×3 over
``[x, y, θ]`` (m², rad²).
"""

from __future__ import annotations

import bisect
import logging
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.amcl.filter import AmclFilter, AmclParams, check_covariance
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D, angle_diff, interpolate, wrap_angle
from navexec.nav_stack.maps import OccupancyGrid
from navexec.nav_stack.scan import LaserScan

log = logging.getLogger(__name__)


#: Nearby relocalisations tried while the quality stays bad; more would hold a filter
#: that global localisation or augmented MCL is recovering to one wrong place.
RELOCALISE_PER_SPELL = 3


def scan_time_offset(profile: Any) -> float:
    """From a scan's stamp (its turn ended) to the time its points stand for: half a turn
    earlier (s)."""
    return -0.5 / float(profile.lidar.scan_hz)


@dataclass(frozen=True)
class LocaliserParams:
    """Settings of the layer around the filter (navexec's own, not ROS parameters).

    QR codes: ``qr_sigma_xy`` (m) and ``qr_sigma_theta`` (rad) say how well a code's map
    pose is known (placement, map accuracy); their covariance is added to the reading's
    own (or used alone when a reading comes without one); ``qr_mode`` ``"auto"``
    (measurement when confident and agreeing, else re-initialise) or ``"reinit"``
    (always re-initialise); ``qr_gate_chi2`` the gate on the squared Mahalanobis
    distance (11.34 = χ²₃ at 99 %).

    Quality thresholds (all must hold for ``ok``): ``max_xy_std`` (0.25 m) on the
    largest standard deviation of the position; ``max_theta_std`` (10°) on the
    heading's; ``min_ess_fraction`` (0.05) on the effective sample size of the last
    laser update over the particle count; ``min_beams_explained`` (0.5) on the share of
    the last scan's beams that end within ``explained_sigmas`` (3) × ``laser_sigma_hit``
    of a wall when seen from the estimate, which fails only together with
    ``max_beams_contradicting`` (0.15) on the share whose line of sight passes through a
    wall of the map: people and boxes the map does not have shorten beams (a short
    lidar in a hall full of crates may see them more than the walls), only a wrong
    pose sees through walls.

    Measured in the lab world with the reference parameters (60 s drives): while
    tracking (pose error 3..4 cm RMS) the position std is 5..14 cm, the heading's
    2..4.5°, 73..100 % of the beams are explained and the ESS fraction is 0.7..0.96
    (hence 0.25 m rather than a tighter bound); right after a kidnapping 0..25 % of the
    beams are explained; with particles over the whole map the std is metres. ROS's additive
    sensor model (1 + Σ pz³) keeps the weights even, so the ESS fraction stays above
    0.3 even when the filter is lost: its threshold only catches a scan that no
    particle fits at all. The beams explained are the signal that the pose is wrong.

    Odometry: ``max_odom_speed`` (m/s) and ``max_odom_turn_rate`` (rad/s) bound what
    the robot can do between two samples, ``odom_jump_margin`` (m, rad) is added on
    top; a larger step is a reset. ``odom_history`` (s) is how much odometry is kept
    for matching scans. ``scan_time_offset`` (s) is added to a scan's stamp to get
    the time its odometry is looked up at.

    At rest: with ``refine_at_rest``, once the robot has stood still for
    ``refine_scans`` scans, their points are fitted to the map's walls
    (:func:`nav_stack.scan_refine.refine_pose`) and the filter is re-initialised at the
    fitted pose when the fit is good and within ``refine_max_jump`` (metres, and the same
    number in radians) of the estimate: a few millimetres instead of AMCL's few centimetres,
    which is what a 5 cm goal tolerance needs. :attr:`Localiser.settled` says the
    estimate was refined since the robot last moved.

    Relocalising nearby (module docstring; the profile's ``navexec.localiser``):
    ``relocalise`` on or off, ``relocalise_window_xy`` (m) / ``_theta`` (rad) how far
    from the estimate a better pose is looked for, ``relocalise_sigma_xy`` (m) /
    ``_theta`` (rad) the spread of the particles re-drawn round it.
    """

    qr_sigma_xy: float = 0.01
    qr_sigma_theta: float = math.radians(1.0)
    qr_mode: str = "auto"
    qr_gate_chi2: float = 11.34
    max_xy_std: float = 0.25
    max_theta_std: float = math.radians(10.0)
    min_ess_fraction: float = 0.05
    min_beams_explained: float = 0.5
    max_beams_contradicting: float = 0.15
    explained_sigmas: float = 3.0
    max_odom_speed: float = 1.0
    max_odom_turn_rate: float = 4.0
    odom_jump_margin: float = 0.05
    odom_history: float = 2.0
    scan_time_offset: float = -0.05
    refine_at_rest: bool = True
    refine_scans: int = 5
    refine_max_jump: float = 0.2
    relocalise: bool = True
    relocalise_window_xy: float = 0.5
    relocalise_window_theta: float = 0.2618  # 15°
    relocalise_sigma_xy: float = 0.1
    relocalise_sigma_theta: float = 0.05236  # 3°

    def __post_init__(self) -> None:
        problems = []
        positive = (
            "qr_sigma_xy",
            "qr_sigma_theta",
            "qr_gate_chi2",
            "max_xy_std",
            "max_theta_std",
            "explained_sigmas",
            "relocalise_window_xy",
            "relocalise_window_theta",
            "relocalise_sigma_xy",
            "relocalise_sigma_theta",
            "max_odom_speed",
            "max_odom_turn_rate",
            "odom_history",
        )
        for key in positive:
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                problems.append(f"localiser.{key}: must be a finite number > 0, got {v!r}")
        for key in ("min_ess_fraction", "min_beams_explained", "max_beams_contradicting"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                problems.append(f"localiser.{key}: must be in [0, 1], got {v!r}")
        for key in ("odom_jump_margin", "scan_time_offset"):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                problems.append(f"localiser.{key}: must be a finite number, got {v!r}")
        if self.odom_jump_margin < 0:
            problems.append(
                f"localiser.odom_jump_margin: must be >= 0, got {self.odom_jump_margin}"
            )
        if not (isinstance(self.refine_scans, int) and self.refine_scans >= 1):
            problems.append(f"localiser.refine_scans: must be an integer >= 1, got "
                            f"{self.refine_scans!r}")
        if not (math.isfinite(self.refine_max_jump) and self.refine_max_jump > 0.0):
            problems.append(f"localiser.refine_max_jump: must be > 0, got {self.refine_max_jump}")
        if self.qr_mode not in ("auto", "reinit"):
            problems.append(f"localiser.qr_mode: must be 'auto' or 'reinit', got {self.qr_mode!r}")
        if problems:
            from navexec.nav_stack.errors import ConfigError

            raise ConfigError(problems, "localiser")

    @property
    def qr_cov(self) -> NDArray[np.float64]:
        """The default covariance of a code's pose."""
        return np.diag([self.qr_sigma_xy**2, self.qr_sigma_xy**2, self.qr_sigma_theta**2])


class PoseEstimate(NamedTuple):
    """The robot's pose in ``map`` now, with its 3×3 covariance; unpacks as (pose, cov)."""

    pose: Pose2D
    cov: NDArray[np.float64]


@dataclass(frozen=True)
class LocalisationQuality:
    """The watchdog's view of the localisation, with the reasons it is not ok.

    ``cov_xy_max_std`` (m): square root of the largest eigenvalue of the position
    covariance of the whole particle set (several clusters make it large);
    ``cov_th_std`` (rad): the heading's standard deviation; ``ess_fraction``: effective
    sample size of the last laser update / particle count (None before one);
    ``beams_explained``: share of the last scan's beams explained by the map from the
    estimate, ``beams_contradicting`` the share seen through its walls (None before a
    scan). ``ok`` when every available value is within its
    threshold (:class:`LocaliserParams`) and the filter has seen a scan.
    """

    cov_xy_max_std: float
    cov_th_std: float
    ess_fraction: float | None
    beams_explained: float | None
    ok: bool
    reasons: list[str] = field(default_factory=list)
    beams_contradicting: float | None = None


@dataclass(frozen=True)
class PoseJump:
    """How much a QR code moved the estimate: ``before`` → ``after`` (map poses)."""

    mode: str  # "reinit" or "measurement" (codes), "relocalise" (a better fit nearby)
    before: Pose2D | None
    after: Pose2D
    code_pose: Pose2D
    stamp: float | None

    @property
    def distance(self) -> float:
        """Translation of the jump (m); 0 when there was no estimate before."""
        return 0.0 if self.before is None else self.before.distance_to(self.after)

    @property
    def rotation(self) -> float:
        """Heading change of the jump (rad, signed)."""
        return (
            0.0 if self.before is None else float(angle_diff(self.after.theta, self.before.theta))
        )


class Localiser:
    """AMCL plus odometry resets, QR re-anchoring and a confidence signal.

    ``grid`` the map; ``params`` the amcl parameters (:class:`AmclParams`, e.g.
    ``AmclParams.from_section(profile.nav.amcl)``); ``mount`` the lidar mount
    ``base_link_T_lidar_frame``; ``seed`` the filter's seed; ``settings`` the layer's
    own :class:`LocaliserParams`.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        params: AmclParams | None = None,
        mount: Pose2D = Pose2D(),  # noqa: B008 - Pose2D is frozen
        seed: int | None = 0,
        settings: LocaliserParams | None = None,
    ) -> None:
        self.filter = AmclFilter(grid, params, mount, seed)
        self.settings = settings if settings is not None else LocaliserParams()
        self._stamps: deque[float] = deque()
        self._poses: deque[Pose2D] = deque()
        self._epoch: int | None = None
        self._reset_stamp = -math.inf
        self.resets = 0
        self.jumps: list[PoseJump] = []
        self.scans_used = 0
        self.scans_dropped = 0
        self.mount = mount
        self.grid = grid
        self._sdf = None
        self._rest_odom: Pose2D | None = None
        self._rest_points: list[NDArray[np.float64]] = []
        self.settled = False
        self.refinements: list[Any] = []  # RefineResult of every fit tried
        self.relocalisations: list[PoseJump] = []
        self._judge: Any = None
        self._relocalised_in_spell = 0
        self._quality: tuple[Any, LocalisationQuality] | None = None

    @classmethod
    def from_profile(
        cls, grid: OccupancyGrid, profile: Any, seed: int | None = 0, **settings: Any
    ) -> Localiser:
        """From a robot profile: its amcl section, its lidar mount and scan rate, and its
        ``navexec.localiser`` section."""
        mount = profile_mount(profile)
        kw: dict[str, Any] = {"scan_time_offset": scan_time_offset(profile)}
        navexec = getattr(profile, "navexec", None)
        if navexec is not None and "localiser" in navexec:
            kw.update(dict(navexec["localiser"]))
        kw.update(settings)
        return cls(
            grid, AmclParams.from_section(profile.nav.amcl), mount, seed, LocaliserParams(**kw)
        )

    # -- odometry ---------------------------------------------------------------------
    @property
    def last_odometry(self) -> Pose2D | None:
        """The newest odometry pose (in the current odom frame)."""
        return self._poses[-1] if self._poses else None

    def on_odometry(self, pose_in_odom: Pose2D, epoch: int = 0, stamp: float = 0.0) -> bool:
        """One odometry sample; returns True when it was a reset (map → odom re-anchored)."""
        if not all(math.isfinite(v) for v in pose_in_odom) or not math.isfinite(stamp):
            raise InputError(f"odometry must be finite, got {pose_in_odom} at {stamp}")
        reset = False
        if self._poses:
            prev, t_prev = self._poses[-1], self._stamps[-1]
            if stamp < t_prev:
                log.debug(
                    "odometry at %.3f s is older than the last (%.3f s): ignored", stamp, t_prev
                )
                return False
            why = None
            if epoch != self._epoch:
                why = f"odometry epoch {self._epoch} -> {epoch}"
            else:
                why = self._implausible(prev, pose_in_odom, stamp - t_prev)
            if why is not None:
                self._reanchor(prev, pose_in_odom, stamp, why)
                reset = True
        self._epoch = epoch
        self._stamps.append(float(stamp))
        self._poses.append(pose_in_odom)
        horizon = stamp - self.settings.odom_history
        while len(self._stamps) > 2 and self._stamps[1] < horizon:
            self._stamps.popleft()
            self._poses.popleft()
        return reset

    def _implausible(self, prev: Pose2D, new: Pose2D, dt: float) -> str | None:
        s = self.settings
        d = prev.distance_to(new)
        a = abs(float(angle_diff(new.theta, prev.theta)))
        if d > s.max_odom_speed * dt + s.odom_jump_margin:
            return f"odometry jumped {d:.3f} m in {dt:.3f} s"
        if a > s.max_odom_turn_rate * dt + s.odom_jump_margin:
            return f"odometry turned {math.degrees(a):.1f} deg in {dt:.3f} s"
        return None

    def _reanchor(self, old: Pose2D, new: Pose2D, stamp: float, why: str) -> None:
        """The odom frame restarted: keep the map pose, move map → odom."""
        before = self.map_to_odom()
        new_T_old = new.compose(old.inverse())
        self.filter.reanchor_odom(new_T_old)
        self._stamps.clear()
        self._poses.clear()
        self._reset_stamp = stamp
        self.resets += 1
        log.info(
            "odometry reset (%s): map pose kept, map->odom %s -> %s",
            why,
            before,
            self.map_to_odom(),
        )

    def odometry_at(self, stamp: float) -> Pose2D | None:
        """Odometry interpolated at ``stamp`` (clamped to the history); None if empty."""
        if not self._poses:
            return None
        i = bisect.bisect_left(self._stamps, stamp)
        if i <= 0:
            return self._poses[0]
        if i >= len(self._stamps):
            return self._poses[-1]
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        f = 0.0 if t1 <= t0 else (stamp - t0) / (t1 - t0)
        return interpolate(self._poses[i - 1], self._poses[i], f)

    # -- scans ------------------------------------------------------------------------
    def on_scan(self, scan: LaserScan, stamp: float | None = None) -> bool:
        """Feed a scan (``stamp`` defaults to ``scan.stamp``); True if the filter updated."""
        t = (scan.stamp if stamp is None else stamp) + self.settings.scan_time_offset
        odom = self.odometry_at(t)
        if odom is None or t < self._reset_stamp:
            self.scans_dropped += 1
            return False
        updated = self.filter.update(odom, scan)
        self.scans_used += 1
        if self.settings.refine_at_rest and self.filter.initialised:
            self._at_rest(scan, odom)
        if self.settings.relocalise and self.filter.initialised:
            q = self.quality()
            tight = (q.cov_xy_max_std <= self.settings.max_xy_std
                     and q.cov_th_std <= self.settings.max_theta_std)
            if q.ok:
                self._relocalised_in_spell = 0
            elif tight and self._relocalised_in_spell < RELOCALISE_PER_SPELL:
                self._relocalise(scan, odom, scan.stamp if stamp is None else stamp)
        return updated

    def _relocalise(self, scan: LaserScan, odom: Pose2D, stamp: float) -> None:
        """Re-initialise at a nearby pose that fits ``scan`` far better (module doc)."""
        from navexec.nav_stack.amcl.fit import FitJudge, FitParams

        s = self.settings
        if self._judge is None:
            fit = FitParams(window_xy=s.relocalise_window_xy,
                            window_theta=s.relocalise_window_theta,
                            tolerance_sigmas=s.explained_sigmas)
            self._judge = FitJudge(self.grid, self.filter.field,
                                   self.filter.params.laser_sigma_hit, self.mount, fit)
        m2o = self.filter.map_to_odom()
        if m2o is None:
            return
        before = m2o.compose(odom)
        self._judge.judge(scan, before)
        better = self._judge.recovery
        if better is None:
            return
        self._relocalised_in_spell += 1
        cov = np.diag([s.relocalise_sigma_xy**2, s.relocalise_sigma_xy**2,
                       s.relocalise_sigma_theta**2])
        self.filter.initialise(better, cov, odom_pose=odom)
        jump = PoseJump("relocalise", before, better, better, stamp)
        self.relocalisations.append(jump)
        log.warning("relocalised nearby: the scan fits %.0f %% of its beams at a pose "
                    "%.2f m, %.1f deg from the estimate (%.0f %% there)",
                    100 * (self._judge.better_explained or 0.0), jump.distance,
                    math.degrees(jump.rotation), 100 * (self._judge.explained or 0.0))

    def _at_rest(self, scan: LaserScan, odom: Pose2D) -> None:
        """Collect the scans taken standing still; fit them to the map once enough."""
        # Still: within 1 mm and 1 mrad of where this rest began (not merely of the
        # scan before: a slow creep or turn would pass that test scan by scan).
        still = (self._rest_odom is not None and odom.distance_to(self._rest_odom) < 0.001
                 and abs(angle_diff(odom.theta, self._rest_odom.theta)) < 0.001)
        if not still:
            self._rest_odom, self._rest_points, self.settled = odom, [], False
            return
        if self.settled:
            return
        self._rest_points.append(scan.to_base_link(self.mount))
        if len(self._rest_points) < self.settings.refine_scans:
            return
        from navexec.nav_stack.scan_refine import SignedDistanceField, refine_pose

        if self._sdf is None:
            self._sdf = SignedDistanceField(self.grid)
        est = self.estimate().pose
        res = refine_pose(self._sdf, np.vstack(self._rest_points), est)
        self.refinements.append(res)
        self.settled = True  # tried: a fit that is not good is not retried until it moves
        jump = est.between(res.pose)
        if (res.ok and math.hypot(jump.x, jump.y) <= self.settings.refine_max_jump
                and abs(jump.theta) <= self.settings.refine_max_jump):
            floor = np.array([0.003**2, 0.003**2, 0.002**2])
            cov = np.diag(np.maximum(np.diag(res.cov), 0.0) + floor)
            self.filter.initialise(res.pose, cov, odom_pose=self.last_odometry)
            log.info("refined at rest: moved %.1f mm, %.2f deg", 1e3 * math.hypot(jump.x, jump.y),
                     math.degrees(jump.theta))

    def global_localisation(self) -> None:
        """Spread the particles over the map's free space (the robot is lost)."""
        self.filter.global_localisation(odom_pose=self.last_odometry)
        log.info(
            "global localisation: %d particles over the free space", self.filter.particle_count
        )

    # -- QR codes ---------------------------------------------------------------------
    def on_initial_pos(
        self, robot_pose_in_map: Pose2D, cov: ArrayLike | None = None, stamp: float | None = None
    ) -> PoseJump:
        """An ``initial_pos`` code gave the robot's map pose (and optionally the reading's
        3×3 covariance, to which ``qr_sigma_*`` are added): re-initialise or re-weight
        (module docstring); logs and returns the jump of the estimate. Call it with the
        robot standing still: the pose is taken to hold at the newest odometry."""
        if not all(math.isfinite(v) for v in robot_pose_in_map):
            raise InputError(f"initial_pos: robot pose must be finite, got {robot_pose_in_map}")
        c = self.settings.qr_cov
        if cov is not None:
            c = c + check_covariance(cov, "initial_pos covariance")
        before = self.estimate().pose if self.filter.initialised else None
        mode = "reinit"
        if self.settings.qr_mode == "auto" and before is not None and self.quality().ok:
            est = self.estimate()
            d = _pose_error(robot_pose_in_map, est.pose)
            s = est.cov + c
            m2 = float(d @ np.linalg.solve(s + 1e-12 * np.eye(3), d))
            if m2 <= self.settings.qr_gate_chi2:
                mode = "measurement"
        if mode == "measurement":
            self._measure(robot_pose_in_map, c)
        else:
            self.filter.initialise(robot_pose_in_map, c, odom_pose=self.last_odometry)
        after = self.estimate().pose
        jump = PoseJump(mode, before, after, robot_pose_in_map, stamp)
        self.jumps.append(jump)
        log.info(
            "initial_pos code (%s): pose jump %.3f m, %.2f deg (%s -> %s)",
            mode,
            jump.distance,
            math.degrees(jump.rotation),
            before,
            after,
        )
        return jump

    def _measure(self, pose: Pose2D, cov: NDArray[np.float64]) -> None:
        """Weight the particles by a Gaussian on their difference to ``pose``, resample.

        The particles stand for the pose at the filter's odometry reference; the code
        is read now, so it is moved back by the odometry since then first.
        """
        f = self.filter
        ref, now = f.odom_reference, self.last_odometry
        code_at_ref = pose
        if ref is not None and now is not None:
            code_at_ref = pose.compose(now.inverse().compose(ref))
        d = f.poses - code_at_ref.as_array()
        d[:, 2] = wrap_angle(d[:, 2])
        info = np.linalg.inv(cov + 1e-12 * np.eye(3))
        ll = -0.5 * np.einsum("ni,ij,nj->n", d, info, d)
        f.reweight(ll)
        f.resample()

    # -- outputs ----------------------------------------------------------------------
    def map_to_odom(self) -> Pose2D | None:
        """``map_T_odom`` from the filter (None before the first scan)."""
        return self.filter.map_to_odom()

    def estimate(self) -> PoseEstimate:
        """The robot's pose in ``map`` now: map → odom ∘ the newest odometry.

        Before any scan (or without odometry) it is the filter's estimate itself. The
        covariance is the filter's (heaviest cluster).
        """
        est = self.filter.estimate()
        m2o = self.filter.map_to_odom()
        odom = self.last_odometry
        if m2o is None or odom is None:
            return PoseEstimate(est.pose, est.cov)
        return PoseEstimate(m2o.compose(odom), est.cov)

    def quality(self) -> LocalisationQuality:
        """Covariance, effective sample size and map agreement, against the thresholds.

        Kept until the particles, their weights, the newest scan or the settings
        change: the scan's relocalisation check and the tree's tick both ask for it."""
        f = self.filter
        key = (f.version, self.settings)
        if self._quality is not None and self._quality[0] == key:
            return self._quality[1]
        q = self._judge_quality()
        self._quality = (key, q)
        return q

    def _judge_quality(self) -> LocalisationQuality:
        s = self.settings
        f = self.filter
        est = f.estimate()
        cov = est.set_cov
        xy_std = float(math.sqrt(max(0.0, float(np.linalg.eigvalsh(cov[:2, :2]).max()))))
        th_std = float(math.sqrt(max(0.0, float(cov[2, 2]))))
        ess = f.last_ess_fraction
        agreement = f.beam_agreement(None, s.explained_sigmas)  # the newest scan, from there
        explained, contra = agreement if agreement is not None else (None, None)
        reasons: list[str] = []
        if not f.initialised or f.last_beams is None:
            reasons.append("no laser update yet")
        if xy_std > s.max_xy_std:
            reasons.append(f"position std {xy_std:.3f} m > {s.max_xy_std:.3f} m")
        if th_std > s.max_theta_std:
            reasons.append(
                f"heading std {math.degrees(th_std):.1f} deg > "
                f"{math.degrees(s.max_theta_std):.1f} deg"
            )
        if ess is not None and ess < s.min_ess_fraction:
            reasons.append(
                f"effective sample size {ess:.1%} of particles < {s.min_ess_fraction:.1%}"
            )
        if (explained is not None and explained < s.min_beams_explained
                and contra > s.max_beams_contradicting):
            reasons.append(
                f"{explained:.0%} of beams explained by the map < {s.min_beams_explained:.0%}"
                f" and {contra:.0%} seen through its walls > {s.max_beams_contradicting:.0%}"
            )
        return LocalisationQuality(xy_std, th_std, ess, explained, not reasons, reasons,
                                   contra)


def _pose_error(a: Pose2D, b: Pose2D) -> NDArray[np.float64]:
    """``a − b`` as ``[dx, dy, dθ]`` (heading wrapped)."""
    return np.array([a.x - b.x, a.y - b.y, float(angle_diff(a.theta, b.theta))])


def profile_mount(profile: Any) -> Pose2D:
    """``base_link_T_lidar_frame`` from a profile's ``lidar.mount`` (yaw from the quaternion)."""
    from navexec.nav_stack.geometry import quaternion_to_yaw

    m = profile.lidar.mount
    t = m["translation"]
    return Pose2D(float(t[0]), float(t[1]), quaternion_to_yaw(m["rotation_xyzw"]))
