"""Adaptive Monte Carlo localisation: ROS amcl's particle filter, vectorised with numpy.

The filter estimates the robot's pose in ``map`` from odometry (in ``odom``) and laser
scans, with the parameters and meanings of ROS amcl (``amcl_node.cpp``, ``pf.c``):

* **Particles.** ``max_particles`` drawn from N(initial pose, initial covariance)
  (``initial_pose_*``, ``initial_cov_*``) or, for global localisation, uniformly over
  the map's free cells (each at a random point of its cell, any heading).
* **When to update** (:meth:`AmclFilter.update`). The first scan after (re)initialising
  only records the odometry pose and weighs the particles. After that a scan updates
  the filter only when the odometry moved more than ``update_min_d`` in x *or* in y
  (each axis of ``odom`` separately, as ROS compares them) or turned more than
  ``update_min_a``; otherwise it is ignored. An update moves every particle with the
  motion model (:mod:`nav_stack.amcl.motion`, ``odom_model_type`` ``diff`` or
  ``diff-corrected``, ``odom_alpha1..4``), multiplies its weight by the
  likelihood-field model (:mod:`nav_stack.amcl.sensor`), normalises, and every
  ``resample_interval``-th update resamples (:mod:`nav_stack.amcl.resample`: KLD count
  between ``min_particles`` and ``max_particles`` with ``kld_err``, ``kld_z``;
  low-variance draw). With ``selective_resampling`` the resampling is skipped while
  the effective sample size is above half the particle count.
* **Augmented MCL.** After each sensor update the mean likelihood ``w_avg`` feeds two
  running averages, ``w_slow += α_slow (w_avg − w_slow)`` and
  ``w_fast += α_fast (w_avg − w_fast)`` (``recovery_alpha_slow``/``_fast``; an
  average at 0 is set to ``w_avg`` directly). Resampling replaces each draw by a
  uniform free-space pose with probability ``max(0, 1 − w_fast/w_slow)``, and after
  such an injection both averages restart from 0 (ROS, "to avoid spiraling off into
  complete randomness"). ``w_avg`` here is the weighted mean of the particles'
  likelihoods ``Σ wᵢ pᵢ`` (weights normalised before), which ROS divides by the
  particle count; the ratio that matters is the same unless the count changed
  between updates, where ROS's version jumps and this one does not.
* **Estimate.** Particles are clustered by touching histogram bins; the estimate is the
  mean and covariance of the heaviest cluster; :attr:`Estimate.set_cov` is the whole
  set's covariance (what ROS publishes with the pose).
* **map → odom** = estimate ∘ (odometry pose of the last update)⁻¹, so that
  ``map_T_odom ∘ odom_T_base_link`` is the estimate. How long it may be reused
  (``transform_tolerance``) is the executive's business.

**Where navexec differs from ROS**, on purpose (each behind a parameter when the
difference changes results on a ROS map):

* ``likelihood_field_from`` (default ``"surface"``): the distance field is measured
  from the occupied cells that touch a non-occupied cell. ROS (``"occupied"``) measures
  from every occupied cell, so an end point anywhere inside a solid block scores as a
  perfect hit, and a map with filled furniture (like navexec's simulated lab) only
  constrains a pose from one side of each wall: the filter drifts into the blocks.
  On maps whose walls are at most two cells thick (SLAM maps) both give the same field.
* ``likelihood_field_subdivision`` (default 1 = ROS): compute the field on cells that
  many times finer, so distances are measured to the cells' faces, not their centres.
* ``recovery_reset`` (default True = ROS): after random poses were injected ROS
  restarts ``w_slow`` and ``w_fast`` from 0; both then start at the same value and
  injection stops until the likelihood drops further, which in the tests leaves a
  kidnapped robot lost. False keeps the averages (Probabilistic Robotics, table 8.3).
* No parameter, no change on ROS maps: an end point falls in the cell containing it
  (ROS rounds to the nearest cell centre, a half-cell shift); a rotated map origin is
  honoured; headings are wrapped and the heading bins wrap round; a cluster's heading
  moments are normalised by its own weight; ``w_avg`` does not depend on the particle
  count; a random pose is anywhere in its free cell (ROS: the cell's centre); the
  resampled set is drawn with a low-variance comb (see :mod:`nav_stack.amcl.resample`).
* Kept from ROS although odd: ``kld_z`` is the normal quantile itself; one occupied
  histogram bin asks for ``max_particles``, so a tight cloud that fits in one
  0.5 m × 0.5 m × 10° bin is resampled to ``max_particles`` (and back to
  ``min_particles + 1`` once it straddles two bins).

Only ``laser_model_type: likelihood_field`` and the two ``diff`` motion models are
implemented; other values are rejected with a :class:`~nav_stack.errors.ConfigError`
naming the key. Parameters that only concern ROS plumbing (frame names, publish rates,
``tf_broadcast``...) are read by the executive, not here. ``do_beamskip`` and the
beam-model parameters have no effect in ROS's ``likelihood_field`` model either.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.amcl.motion import MOTION_MODELS, sample_motion, wrap_heading
from navexec.nav_stack.amcl.resample import (
    ClusterStats,
    HeadingTrig,
    cluster_stats,
    kld_resample_indexed,
)
from navexec.nav_stack.amcl.sensor import FIELD_SOURCES, BeamSet, LikelihoodField, select_beams
from navexec.nav_stack.errors import ConfigError, FrameError, InputError
from navexec.nav_stack.geometry import Pose2D, wrap_angle
from navexec.nav_stack.maps import FREE, OccupancyGrid
from navexec.nav_stack.scan import LIDAR_FRAME, LaserScan

#: Sensor models implemented (ROS ``laser_model_type``).
LASER_MODELS: tuple[str, ...] = ("likelihood_field",)


@dataclass(frozen=True)
class AmclParams:
    """The amcl parameters the filter uses, under their ROS names; defaults are ROS's.

    Build from a profile with :meth:`from_section` (``profile.nav.amcl``), or with
    keywords. Units: metres, radians. The last four fields are navexec's own (see the
    module docstring): ``base_frame_id`` (ROS's name, used to accept scans already in
    base_link), ``likelihood_field_from``, ``likelihood_field_subdivision`` and
    ``recovery_reset``.
    """

    min_particles: int = 100
    max_particles: int = 5000
    kld_err: float = 0.01
    kld_z: float = 0.99
    update_min_d: float = 0.2
    update_min_a: float = math.pi / 6.0
    resample_interval: int = 2
    recovery_alpha_slow: float = 0.001
    recovery_alpha_fast: float = 0.1
    selective_resampling: bool = False
    initial_pose_x: float = 0.0
    initial_pose_y: float = 0.0
    initial_pose_a: float = 0.0
    initial_cov_xx: float = 0.5 * 0.5
    initial_cov_yy: float = 0.5 * 0.5
    initial_cov_aa: float = (math.pi / 12.0) ** 2
    laser_min_range: float = -1.0
    laser_max_range: float = -1.0
    laser_max_beams: int = 30
    laser_z_hit: float = 0.95
    laser_z_rand: float = 0.05
    laser_sigma_hit: float = 0.2
    laser_likelihood_max_dist: float = 2.0
    laser_model_type: str = "likelihood_field"
    odom_model_type: str = "diff"
    odom_alpha1: float = 0.2
    odom_alpha2: float = 0.2
    odom_alpha3: float = 0.2
    odom_alpha4: float = 0.2
    base_frame_id: str = "base_link"
    #: navexec: which occupied cells the likelihood field is measured from, "surface"
    #: (those touching a non-occupied cell) or "occupied" (all of them, as ROS).
    likelihood_field_from: str = "surface"
    #: navexec: the distance field is computed on cells this many times finer than the
    #: map's (1 = the map's cells, as ROS).
    likelihood_field_subdivision: int = 1
    #: navexec: after random poses were injected, restart w_slow and w_fast from 0
    #: (True, as ROS) or keep them (False, augmented MCL as in Probabilistic Robotics).
    recovery_reset: bool = True

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise ConfigError(problems, "amcl")

    def problems(self, prefix: str = "amcl") -> list[str]:
        """Every bad value, each naming its key path."""
        out: list[str] = []

        def bad(key: str, msg: str) -> None:
            out.append(f"{prefix}.{key}: {msg}, got {getattr(self, key)!r}")

        for key in ("min_particles", "max_particles", "resample_interval"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                bad(key, "must be an integer >= 1")
        v = self.laser_max_beams
        if isinstance(v, bool) or not isinstance(v, int) or v < 2:
            bad("laser_max_beams", "must be an integer >= 2")
        if (
            isinstance(self.min_particles, int)
            and isinstance(self.max_particles, int)
            and self.min_particles > self.max_particles
        ):
            out.append(
                f"{prefix}.min_particles: must be <= max_particles ({self.max_particles}), "
                f"got {self.min_particles}"
            )
        for key in ("kld_err", "kld_z"):
            if not _finite(getattr(self, key)) or not 0.0 < getattr(self, key) < 1.0:
                bad(key, "must be in (0, 1)")
        for key in ("recovery_alpha_slow", "recovery_alpha_fast", "laser_z_hit", "laser_z_rand"):
            if not _finite(getattr(self, key)) or not 0.0 <= getattr(self, key) <= 1.0:
                bad(key, "must be in [0, 1]")
        nonneg = (
            "update_min_d",
            "update_min_a",
            "initial_cov_xx",
            "initial_cov_yy",
            "initial_cov_aa",
            "odom_alpha1",
            "odom_alpha2",
            "odom_alpha3",
            "odom_alpha4",
        )
        for key in nonneg:
            if not _finite(getattr(self, key)) or getattr(self, key) < 0.0:
                bad(key, "must be a finite number >= 0")
        for key in ("laser_sigma_hit", "laser_likelihood_max_dist"):
            if not _finite(getattr(self, key)) or getattr(self, key) <= 0.0:
                bad(key, "must be a finite number > 0")
        for key in ("initial_pose_x", "initial_pose_y", "initial_pose_a"):
            if not _finite(getattr(self, key)):
                bad(key, "must be a finite number")
        for key in ("laser_min_range", "laser_max_range"):
            if not _finite(getattr(self, key)):
                bad(key, "must be a finite number (-1 = the sensor's)")
        if self.laser_model_type not in LASER_MODELS:
            bad(
                "laser_model_type",
                f"navexec implements only {', '.join(LASER_MODELS)}",
            )
        v = self.likelihood_field_subdivision
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 16:
            bad("likelihood_field_subdivision", "must be an integer in 1..16")
        if not isinstance(self.recovery_reset, bool):
            bad("recovery_reset", "must be true or false")
        if not isinstance(self.selective_resampling, bool):
            bad("selective_resampling", "must be true or false")
        if self.likelihood_field_from not in FIELD_SOURCES:
            bad("likelihood_field_from", f"must be one of {', '.join(FIELD_SOURCES)}")
        if self.odom_model_type not in MOTION_MODELS:
            bad("odom_model_type", f"navexec implements only {', '.join(MOTION_MODELS)}")
        return out

    @classmethod
    def from_section(cls, section: Mapping[str, Any], **overrides: Any) -> AmclParams:
        """From a profile's ``nav.amcl`` Section (or any mapping with ROS names).

        Keys the filter does not use are ignored; ``overrides`` win over the section.
        Bad values raise :class:`ConfigError` naming ``<section>.<key>``.
        """
        names = {f.name for f in fields(cls)}
        values = {k: section[k] for k in names if k in section}
        values.update(overrides)
        prefix = getattr(section, "key_path", "amcl")
        try:
            return cls(**values)
        except ConfigError as exc:
            raise ConfigError(
                [p.replace("amcl.", f"{prefix}.", 1) for p in exc.problems], prefix
            ) from None

    @property
    def alphas(self) -> tuple[float, float, float, float]:
        """``(odom_alpha1, odom_alpha2, odom_alpha3, odom_alpha4)``."""
        return (self.odom_alpha1, self.odom_alpha2, self.odom_alpha3, self.odom_alpha4)

    @property
    def initial_pose(self) -> Pose2D:
        """``initial_pose_x/y/a`` as a pose."""
        return Pose2D(self.initial_pose_x, self.initial_pose_y, self.initial_pose_a)

    @property
    def initial_cov(self) -> NDArray[np.float64]:
        """``diag(initial_cov_xx, initial_cov_yy, initial_cov_aa)``."""
        return np.diag([self.initial_cov_xx, self.initial_cov_yy, self.initial_cov_aa])


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_covariance(cov: ArrayLike, what: str = "covariance") -> NDArray[np.float64]:
    """A 3×3 symmetric positive semi-definite covariance, or an :class:`InputError`."""
    try:
        c = np.array(cov, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{what}: must be a 3x3 matrix of numbers, got {cov!r}") from None
    if c.shape != (3, 3):
        raise InputError(f"{what}: must be 3x3, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise InputError(f"{what}: every entry must be finite, got {c.tolist()}")
    if not np.allclose(c, c.T, rtol=1e-9, atol=1e-12):
        raise InputError(f"{what}: must be symmetric, got {c.tolist()}")
    c = 0.5 * (c + c.T)
    lo = float(np.linalg.eigvalsh(c).min())
    if lo < -1e-12 * max(1.0, float(np.abs(c).max())):
        raise InputError(f"{what}: must be positive semi-definite (eigenvalue {lo:.3g})")
    return c


@dataclass(frozen=True)
class Estimate:
    """The filter's answer: the heaviest cluster's mean pose and covariance.

    ``cov`` is that cluster's 3×3 covariance ([x, y, θ]; no x–θ terms, as ROS);
    ``set_cov`` the covariance of the whole particle set; ``weight`` the cluster's
    share of the weight; ``clusters`` how many clusters there are; ``particles`` the
    particle count; ``odom_pose`` the odometry pose the estimate belongs to (None
    before the first scan).
    """

    pose: Pose2D
    cov: NDArray[np.float64]
    set_cov: NDArray[np.float64]
    weight: float
    clusters: int
    particles: int
    odom_pose: Pose2D | None


class AmclFilter:
    """ROS amcl's particle filter over one map (see the module docstring).

    ``grid`` the map; ``params`` an :class:`AmclParams` (ROS defaults if None);
    ``mount`` the lidar mount ``base_link_T_lidar_frame``; ``seed`` seeds the one
    random generator used for every draw, so the same seed and inputs give the same
    run. ``laser_frame`` is the frame the mount belongs to; scans in
    ``params.base_frame_id`` need no mount.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        params: AmclParams | None = None,
        mount: Pose2D = Pose2D(),  # noqa: B008 - Pose2D is frozen
        seed: int | None = 0,
        *,
        laser_frame: str = LIDAR_FRAME,
    ) -> None:
        self.grid = grid
        self.params = params if params is not None else AmclParams()
        self.mount = mount
        self.laser_frame = laser_frame
        self.rng = np.random.default_rng(seed)
        p = self.params
        self.field = LikelihoodField(
            grid,
            p.laser_likelihood_max_dist,
            p.laser_z_hit,
            p.laser_z_rand,
            p.laser_sigma_hit,
            p.likelihood_field_from,
            p.likelihood_field_subdivision,
        )
        cols_rows = np.nonzero(grid.data.T == FREE)
        self._free_cells = np.stack(cols_rows, axis=1).astype(float)  # (F, 2) [col, row]
        self._poses = np.zeros((0, 3))
        self._weights = np.zeros(0)
        self._odom_ref: Pose2D | None = None
        self._force = False
        self._resample_count = 0
        self.w_slow = 0.0
        self.w_fast = 0.0
        self.updates = 0
        self.resamples = 0
        self.last_ess: float | None = None
        self.last_ess_fraction: float | None = None
        self.last_beams: BeamSet | None = None
        self.newest_beams: tuple[BeamSet, Pose2D] | None = None  # and its odometry pose
        self.last_injected = 0.0
        self._stats: ClusterStats | None = None
        #: Counts every change of the particles, their weights or the newest scan, so
        #: what is computed from them can be kept until it moves on.
        self.version = 0
        # cos θ, sin θ of the headings of the array in _trig_of (see _heading_trig)
        self._trig: HeadingTrig | None = None
        self._trig_of: NDArray[np.float64] | None = None
        self.initialise(p.initial_pose, p.initial_cov)

    # -- state ------------------------------------------------------------------------
    @property
    def poses(self) -> NDArray[np.float64]:
        """``(N, 3)`` particle poses in ``map`` (a read-only view)."""
        v = self._poses.view()
        v.flags.writeable = False
        return v

    @property
    def weights(self) -> NDArray[np.float64]:
        """``(N,)`` normalised particle weights (a read-only view)."""
        v = self._weights.view()
        v.flags.writeable = False
        return v

    @property
    def particle_count(self) -> int:
        return int(self._poses.shape[0])

    @property
    def initialised(self) -> bool:
        """True once a scan has anchored the filter to the odometry (ROS ``pf_init_``)."""
        return self._odom_ref is not None

    @property
    def odom_reference(self) -> Pose2D | None:
        """The odometry pose of the last update (what the particles correspond to)."""
        return self._odom_ref

    @property
    def stats(self) -> ClusterStats:
        """Cluster statistics of the current set."""
        if self._stats is None:
            self._stats = cluster_stats(self._poses, self._weights, self._heading_trig())
        return self._stats

    def _heading_trig(self) -> HeadingTrig:
        """``(2, N)``: cos θ and sin θ of the particles' headings, computed once per set
        of poses: the sensor model and the cluster statistics both need them."""
        if self._trig_of is not self._poses or self._trig is None:
            th = self._poses[:, 2]
            trig = np.empty((2, len(th)))
            np.cos(th, out=trig[0])
            np.sin(th, out=trig[1])
            self._trig, self._trig_of = trig, self._poses
        return self._trig

    def effective_sample_size(self) -> float:
        """``1 / Σ wᵢ²`` of the current weights."""
        w = self._weights
        return float(1.0 / (w * w).sum())

    # -- (re)initialisation -----------------------------------------------------------
    def _set(self, poses: NDArray[np.float64], odom_pose: Pose2D | None) -> None:
        self.version += 1
        self._poses = poses
        self._weights = np.full(len(poses), 1.0 / len(poses))
        self.w_slow = self.w_fast = 0.0
        self._stats = None
        self._resample_count = 0
        self.last_ess = None
        self.last_ess_fraction = None
        # ROS sets pf_init_ = false: the next scan re-anchors to the odometry. Given the
        # odometry pose of this moment instead, the next scan is a forced update that
        # applies the motion since now.
        self._odom_ref = odom_pose
        self._force = odom_pose is not None

    def initialise(self, mean: Pose2D, cov: ArrayLike, odom_pose: Pose2D | None = None) -> None:
        """``max_particles`` drawn from N(``mean``, ``cov``) (ROS ``pf_init``).

        ``cov`` is 3×3 over [x, y, θ] (any correlations). ``odom_pose``: the odometry
        pose at which ``mean`` holds; without it the next scan anchors the filter.
        """
        c = check_covariance(cov, "initial pose covariance")
        if not all(math.isfinite(v) for v in mean):
            raise InputError(f"initial pose must be finite, got {mean}")
        lam, vec = np.linalg.eigh(c)
        z = self.rng.standard_normal((self.params.max_particles, 3))
        poses = mean.as_array() + (z * np.sqrt(np.clip(lam, 0.0, None))) @ vec.T
        poses[:, 2] = wrap_angle(poses[:, 2])
        self._set(poses, odom_pose)

    def global_localisation(self, odom_pose: Pose2D | None = None) -> None:
        """``max_particles`` uniform over the free cells, any heading (ROS
        ``global_localization``)."""
        self._set(self.uniform_free_poses(self.params.max_particles), odom_pose)

    def uniform_free_poses(self, n: int) -> NDArray[np.float64]:
        """``n`` poses uniform over the free cells (a random point in a random free cell)."""
        if len(self._free_cells) == 0:
            raise InputError(
                f"map {self.grid.source or '<grid>'} has no free cells to spread particles over"
            )
        pick = self._free_cells[self.rng.integers(0, len(self._free_cells), n)]
        local = pick + self.rng.random((n, 2))
        out = np.empty((n, 3))
        out[:, :2] = self.grid.cell_to_world(local - 0.5)
        out[:, 2] = self.rng.uniform(-math.pi, math.pi, n)
        return out

    def force_update(self) -> None:
        """Make the next scan update the filter even without motion (ROS nomotion_update)."""
        self._force = True

    def reanchor_odom(self, new_T_old: Pose2D) -> None:
        """The odometry frame was reset: re-express the last update's odometry pose.

        ``new_T_old`` maps the old odom frame into the new one (for the same physical
        robot pose, ``new_T_old ∘ pose_in_old = pose_in_new``). The particles (in
        ``map``) are untouched; only map → odom changes, and no motion is applied.
        """
        if self._odom_ref is not None:
            self._odom_ref = new_T_old.compose(self._odom_ref)
            self.version += 1

    # -- the update -------------------------------------------------------------------
    def beams_of(self, scan: LaserScan) -> BeamSet:
        """The beams of ``scan`` the sensor model uses, as end points in base_link."""
        if scan.frame_id == self.laser_frame:
            mount = self.mount
        elif scan.frame_id == self.params.base_frame_id:
            mount = Pose2D()
        else:
            raise FrameError(
                f"amcl: scan in frame {scan.frame_id!r}, expected {self.laser_frame!r} "
                f"or {self.params.base_frame_id!r}"
            )
        p = self.params
        return select_beams(scan, p.laser_max_beams, mount, p.laser_min_range, p.laser_max_range)

    def update(self, odom_pose: Pose2D, scan: LaserScan) -> bool:
        """Feed one scan with the odometry pose at its time; True if the filter updated.

        See the module docstring for when a scan is used and what an update does.
        """
        p = self.params
        ref = self._odom_ref
        beams = self.beams_of(scan)  # a scan in a wrong frame fails before any change
        # the newest scan, update or not: the map agreement of a robot standing still
        # must follow what it sees now (a person who stood in front has gone)
        self.newest_beams = (beams, odom_pose)
        self.version += 1
        if ref is None:
            self._resample_count = 0
        else:
            dx, dy = odom_pose.x - ref.x, odom_pose.y - ref.y
            dth = wrap_heading(odom_pose.theta - ref.theta)
            moved = abs(dx) > p.update_min_d or abs(dy) > p.update_min_d
            if not (moved or abs(dth) > p.update_min_a or self._force):
                return False
        if ref is not None:
            self._poses = sample_motion(
                self._poses, ref, odom_pose, p.alphas, self.rng, p.odom_model_type
            )
        self._force = False
        self._sensor_update(self.field.weights(self._poses, beams, self._heading_trig()))
        self.last_beams = beams
        self._odom_ref = odom_pose
        self.updates += 1
        self._resample_count += 1
        if self._resample_count % p.resample_interval == 0:
            self.resample(selective=p.selective_resampling)
        self._stats = None
        return True

    def _sensor_update(self, likelihood: NDArray[np.float64]) -> None:
        """Multiply the weights by ``likelihood``, normalise, update w_slow / w_fast."""
        w = self._weights * likelihood
        total = float(w.sum())
        if total > 0.0 and math.isfinite(total):
            self._weights = w / total
            w_avg = total  # Σ wᵢ pᵢ with Σ wᵢ = 1 before (see the module docstring)
            p = self.params
            self.w_slow = (
                w_avg
                if self.w_slow == 0.0
                else self.w_slow + p.recovery_alpha_slow * (w_avg - self.w_slow)
            )
            self.w_fast = (
                w_avg
                if self.w_fast == 0.0
                else self.w_fast + p.recovery_alpha_fast * (w_avg - self.w_fast)
            )
        else:
            self._weights = np.full(len(w), 1.0 / len(w))
        self.last_ess = self.effective_sample_size()
        self.last_ess_fraction = self.last_ess / len(self._weights)
        self._stats = None

    def reweight(self, log_likelihood: NDArray[np.float64]) -> None:
        """Multiply the weights by ``exp(log_likelihood)`` (a measurement other than the
        laser, e.g. a floor code); stable for very negative values. The running averages
        w_slow / w_fast are not touched."""
        ll = np.asarray(log_likelihood, dtype=float)
        self.version += 1
        if ll.shape != self._weights.shape:
            raise ValueError(f"reweight: need {self._weights.shape} values, got {ll.shape}")
        logw = np.log(np.maximum(self._weights, 1e-300)) + ll
        logw -= logw.max()
        w = np.exp(logw)
        self._weights = w / w.sum()
        self._stats = None

    def random_fraction(self) -> float:
        """ROS's ``w_diff = max(0, 1 − w_fast/w_slow)``: the share of random draws."""
        if self.w_slow <= 0.0:
            return 0.0
        return max(0.0, 1.0 - self.w_fast / self.w_slow)

    def resample(self, selective: bool = False) -> bool:
        """KLD-adaptive low-variance resampling (with augmented-MCL injection).

        With ``selective`` nothing happens while the effective sample size exceeds half
        the particle count. Returns True if the set was resampled.
        """
        n = self.particle_count
        if selective and self.effective_sample_size() > 0.5 * n:
            return False
        self.version += 1
        p = self.params
        w_diff = self.random_fraction()
        trig = self._trig if self._trig_of is self._poses else None
        self._poses, pick, is_random = kld_resample_indexed(
            self._poses,
            self._weights,
            self.rng,
            kld_err=p.kld_err,
            kld_z=p.kld_z,
            min_particles=p.min_particles,
            max_particles=p.max_particles,
            random_fraction=w_diff,
            random_poses=self.uniform_free_poses if len(self._free_cells) else None,
        )
        if trig is not None and is_random is None:  # every new particle copies an old one
            self._trig = np.take(trig, pick, axis=1)
            self._trig_of = self._poses
        self._weights = np.full(self.particle_count, 1.0 / self.particle_count)
        self.last_injected = w_diff
        if w_diff > 0.0 and p.recovery_reset:
            self.w_slow = self.w_fast = 0.0
        self.resamples += 1
        self._stats = None
        return True

    # -- outputs ----------------------------------------------------------------------
    def estimate(self) -> Estimate:
        """The heaviest cluster's mean and covariance (see :class:`Estimate`)."""
        st = self.stats
        best = st.best
        x, y, th = best.mean.tolist()
        pose = Pose2D(x, y, wrap_heading(th))
        return Estimate(
            pose, best.cov, st.cov, best.weight, len(st), self.particle_count, self._odom_ref
        )

    def map_to_odom(self) -> Pose2D | None:
        """``map_T_odom`` = estimate ∘ (odometry pose of the last update)⁻¹; None before
        the first scan."""
        if self._odom_ref is None:
            return None
        return self.estimate().pose.compose(self._odom_ref.inverse())

    def beam_agreement(self, pose: Pose2D | None = None,
                       multiple: float = 3.0) -> tuple[float, float] | None:
        """``(explained, contradicting)`` for the newest scan's used beams seen from
        ``pose`` (default: the estimate, moved on by the odometry since the last update
        to where that scan was taken): the share of beams ending within ``multiple ·
        laser_sigma_hit`` of an occupied cell, and the share of the others whose line of
        sight passes through an occupied cell more than that before its end. Something
        the map does not have (people, boxes) can only shorten beams: it lowers the
        first, never raises the second; a wrong pose sees through the map's walls. None
        before any scan or when the scan had no usable beam."""
        if self.newest_beams is None:
            return None
        beams, at = self.newest_beams
        if len(beams) == 0:
            return None
        if pose is None:
            pose = self.estimate().pose
            if self._odom_ref is not None:
                pose = pose.compose(self._odom_ref.inverse().compose(at))
        tol = multiple * self.params.laser_sigma_hit
        ends = pose.transform_points(beams.points)
        near = self.field.distance_at(ends) < tol
        through = self._crosses_wall(pose, beams, ends[~near], tol)  # the others only
        return float(np.mean(near)), float(np.count_nonzero(through)) / len(near)

    def _crosses_wall(self, pose: Pose2D, beams: BeamSet, ends: NDArray[np.float64],
                      tol: float) -> NDArray[np.bool_]:
        """Which beams ending at ``ends`` (map; rays from ``beams.origin`` seen from
        ``pose``) pass through an occupied cell of the map before the last ``tol`` of
        their length, sampled every half cell."""
        start = np.asarray(pose.transform_points(np.array([beams.origin])))[0]
        seg = ends - start
        length = np.hypot(seg[:, 0], seg[:, 1])
        step = 0.5 * self.field.cell
        k = max(1, int(np.ceil(length.max() / step)) if len(length) else 1)
        t = np.arange(1, k + 1) * step  # distances along the ray
        pts = start + (t[None, :, None] / np.maximum(length, 1e-9)[:, None, None]) * seg[:, None, :]
        inside = self.field.distance_at(pts) < 0.5 * self.field.cell
        inside &= t[None, :] < (length - tol)[:, None]
        return inside.any(axis=1)
