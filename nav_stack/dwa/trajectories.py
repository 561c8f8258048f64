"""DWA's velocity samples and trajectory rollouts, vectorised over every sample and step.

This is base_local_planner's ``SimpleTrajectoryGenerator`` and ``VelocityIterator``:

* **Dynamic window** (``use_dwa``): for each of ``vx, vy, vθ``,
  ``[v − a·dt, v + a·dt] ∩ [min, max]`` with ``dt = 1/controller_frequency``
  (``sim_period``) and ``vθ ∈ [−max_vel_theta, max_vel_theta]``. Without
  ``use_dwa`` the window spans ``sim_time`` and ``max_vel_x/y`` are first cut to
  ``dist(goal)/sim_time``. When the measured velocity lies so far outside the limits
  that the window misses them, ROS would sample from the window's end to the limit,
  outside the limits; here the window collapses onto the nearest limit instead.
* **Samples**: ``n`` evenly spaced values from ``min`` to ``max``, both ends included
  (``n >= 2``; one value when min == max), plus 0 wherever two neighbouring values
  straddle it; every ``(vx, vy, vθ)`` combination, ``vx`` outermost, ``vθ`` innermost.
* **Generation**: a sample with ``|v| + 1e-4 < min_vel_trans`` *and*
  ``|vθ| + 1e-4 < min_vel_theta`` is dropped, as is one with
  ``|v| − 1e-4 > max_vel_trans`` (``|v| = hypot(vx, vy)``), and one needing zero
  steps. The rollout has ``n_s = ceil(max(|v|·T / sim_granularity,
  |vθ|·T / angular_sim_granularity))`` steps of ``dt_s = T / n_s`` and keeps the
  ``n_s`` poses *before* each step: the robot's pose first, the pose at ``T`` never.
  navexec keeps the pose at ``T`` apart (``Rollout.end``): a slow sample has one step,
  so ROS checks only the pose the robot already stands in, and the planner checks
  the end as well (see :mod:`nav_stack.dwa.planner`).
* **Motion**: with ``use_dwa`` the velocity is the sample throughout; without, it
  moves toward the sample by at most ``a·dt_s`` per step (ROS applies the ramp twice
  before the first move, and reports the velocity after one ramp). Positions follow
  ROS's forward Euler step ``x += (vx·cos θ − vy·sin θ)·dt``, ``θ += vθ·dt``, or, with
  ``integration="arc"``, the exact constant-velocity arc. Headings are continuous
  (not wrapped).

With ``use_dwa`` (constant velocity) every angle of a rollout depends on its sample
only through ``vθ`` and ``dt`` (which fixes the number of steps), so the sines and
cosines are computed once per distinct pair, by numpy, and a compiled kernel (:func:`_gather`,
numba) combines them with each sample's ``vx, vy``: the same operations as the
element-wise formulas, so the same poses bit for bit. The rollout hands the
headings' cosines and sines on (:attr:`Rollout.trig`) for the critics to reuse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.dwa.params import DWAParams
from navexec.nav_stack.planner.search import jit, once

_EPS = 1e-4  # SimpleTrajectoryGenerator's tolerance on the velocity limits


def velocity_values(lo: float, hi: float, n: int) -> NDArray[np.float64]:
    """ROS ``VelocityIterator(lo, hi, n)``: ``n`` values lo..hi (both included, the
    interior ones by repeated addition of the step, as ROS adds them) plus a 0
    between a negative and a positive neighbour."""
    if lo == hi:
        return np.array([float(lo)])
    n = max(2, int(n))
    step = (hi - lo) / max(1, n - 1)
    out = []
    cur = float(lo)
    for _ in range(n - 1):  # ROS's running sum (few values: a Python loop is cheapest)
        out.append(cur)
        nxt = cur + step
        if cur < 0.0 and nxt > 0.0:
            out.append(0.0)
        cur = nxt
    out.append(float(hi))
    return np.array(out)


@dataclass(frozen=True)
class Window:
    """The sampled velocity ranges ``lo[i]..hi[i]`` for ``(vx, vy, vθ)``."""

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]


def dynamic_window(
    params: DWAParams, velocity: NDArray[np.float64], goal_distance: float | None = None
) -> Window:
    """The velocity window for the measured body velocity ``(vx, vy, vθ)``."""
    p = params
    vel = np.asarray(velocity, dtype=float)
    acc = np.array([p.acc_lim_x, p.acc_lim_y, p.acc_lim_th])
    vmin = np.array([p.min_vel_x, p.min_vel_y, -p.max_vel_theta])
    vmax = np.array([p.max_vel_x, p.max_vel_y, p.max_vel_theta])
    if p.use_dwa:
        dt = p.sim_period
    else:
        dt = p.sim_time
        if goal_distance is not None:
            cap = goal_distance / p.sim_time
            vmax[0] = max(min(vmax[0], cap), vmin[0])
            vmax[1] = max(min(vmax[1], cap), vmin[1])
    hi = np.minimum(vmax, vel + acc * dt)
    lo = np.maximum(vmin, vel - acc * dt)
    miss = lo > hi  # the window lies wholly outside the limits
    snap = np.where(vel + acc * dt < vmin, vmin, vmax)
    lo = np.where(miss, snap, lo)
    hi = np.where(miss, snap, hi)
    return Window(lo, hi)


def sample_grid(params: DWAParams, window: Window) -> NDArray[np.float64]:
    """Every ``(vx, vy, vθ)`` sample of the window, in ROS's order, as ``(S, 3)``."""
    p = params
    vx = velocity_values(window.lo[0], window.hi[0], p.vx_samples)
    vy = velocity_values(window.lo[1], window.hi[1], p.vy_samples)
    vth = velocity_values(window.lo[2], window.hi[2], p.vth_samples)
    grid = np.empty((vx.size, vy.size, vth.size, 3))
    grid[..., 0] = vx[:, None, None]
    grid[..., 1] = vy[None, :, None]
    grid[..., 2] = vth[None, None, :]
    return grid.reshape(-1, 3)


@dataclass
class Rollout:
    """Trajectories of ``S`` samples, stored time-major.

    ``x``, ``y``, ``theta`` ``(T, S)``: trajectory ``s`` is its first ``lengths[s]``
    rows; later rows repeat its last pose (all the start pose for samples not
    generated). ``velocity`` ``(S, 3)``: the velocity each trajectory commands (ROS
    ``xv_``, ``yv_``, ``thetav_``); ``generated``: the sample passed the limits and has
    steps; ``dt``: its time step; ``end`` ``(S, 3)``: the pose at ``sim_time``, after
    the last step (not part of the trajectory; the start pose for samples not
    generated).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    theta: NDArray[np.float64]
    lengths: NDArray[np.int64]
    velocity: NDArray[np.float64]
    generated: NDArray[np.bool_]
    dt: NDArray[np.float64]
    end: NDArray[np.float64]
    _trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None

    @property
    def trig(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(cos θ, sin θ)`` ``(T, S)`` of the headings (numpy's values; computed
        once, by the rollout where it can share them between samples)."""
        if self._trig is None:
            self._trig = (
                np.ascontiguousarray(np.cos(self.theta)), np.ascontiguousarray(np.sin(self.theta))
            )
        return self._trig

    @property
    def poses(self) -> NDArray[np.float64]:
        """``(S, T, 3)`` poses (a new array)."""
        return np.stack([self.x.T, self.y.T, self.theta.T], axis=-1)

    def trajectory(self, s: int) -> NDArray[np.float64]:
        """Trajectory ``s`` as ``(lengths[s], 3)``."""
        n = int(self.lengths[s])
        return np.stack([self.x[:n, s], self.y[:n, s], self.theta[:n, s]], axis=-1)


def generated_mask(params: DWAParams, samples: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which samples SimpleTrajectoryGenerator keeps (the velocity-limit rules)."""
    p = params
    vmag = np.hypot(samples[:, 0], samples[:, 1])
    slow_v = (vmag + _EPS < p.min_vel_trans) if p.min_vel_trans >= 0 else np.zeros(len(vmag), bool)
    slow_w = np.abs(samples[:, 2]) + _EPS < p.min_vel_theta
    if p.min_vel_theta < 0:
        slow_w[:] = False
    too_slow = slow_v & slow_w
    too_fast = vmag - _EPS > p.max_vel_trans
    return ~(too_slow | too_fast)


def step_counts(params: DWAParams, samples: NDArray[np.float64]) -> NDArray[np.int64]:
    """ROS's number of steps per sample (0: no motion)."""
    p = params
    vmag = np.hypot(samples[:, 0], samples[:, 1])
    dist = vmag * p.sim_time
    ang = np.abs(samples[:, 2]) * p.sim_time
    return np.ceil(np.maximum(dist / p.sim_granularity, ang / p.angular_sim_granularity)).astype(
        np.int64
    )


def rollout(
    params: DWAParams,
    pose: NDArray[np.float64],
    velocity: NDArray[np.float64],
    samples: NDArray[np.float64],
) -> Rollout:
    """Simulate every sample from ``pose`` ``(x, y, θ)`` for ``sim_time``, at once."""
    p = params
    samples = np.asarray(samples, dtype=float).reshape(-1, 3)
    s_n = samples.shape[0]
    steps = step_counts(p, samples)
    gen = generated_mask(p, samples) & (steps > 0)
    lengths = np.where(gen, steps, 0)
    t_n = int(max(1, lengths.max(initial=0)))
    dt = np.where(gen, p.sim_time / np.maximum(steps, 1), 0.0)
    x0, y0, th0 = (float(v) for v in pose)
    last = np.maximum(lengths - 1, 0)
    vel = np.asarray(velocity, dtype=float)
    dtr = dt[None, :]
    trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    if p.use_dwa:
        # Every angle of a constant-velocity rollout depends on the sample only through
        # vθ, dt and its length: samples differing only in vx / vy share their sines
        # and cosines, which are most of the work. They are computed once per distinct
        # (vθ, dt, length) (by bit pattern, so each value is exactly the one the sample
        # would get) and gathered. Time-major (T, S): the step index of every row,
        # clipped so that the padding repeats each trajectory's last pose; row t_n: the
        # pose at sim_time.
        cols, inv = _distinct_columns(samples[:, 2], dt, lengths)
        if p.integration == "arc":
            k = np.minimum(
                np.arange(t_n + 1, dtype=float)[:, None], last[None, cols].astype(float)
            )
            k[t_n] = lengths[cols]
            vth_u = samples[None, cols, 2]
            dt_u = dtr[:, cols]
            th_u = th0 + (vth_u * dt_u) * k
            t_u = dt_u * k
            a_u, b_u = _arc_basis(vth_u, t_u)  # S, C of the body-frame displacement
        else:
            # _euler_basis with its arithmetic compiled (two passes) and numpy's sines
            # and cosines in between: the same values, without its temporaries
            # _euler_basis with its arithmetic compiled and numpy's sines and cosines
            # taken once per distinct angle: a column's rows past its last step repeat
            # it, and the mid angle of an odd step k is the heading of step (k − 1)/2
            # (checked value by value). The same arguments, so the same values.
            vth_c = np.ascontiguousarray(samples[cols, 2])
            dt_c = np.ascontiguousarray(dt[cols])
            last_c = last[cols].astype(np.int64)
            length_c = lengths[cols].astype(np.int64)
            th_u, th_a, kh_a, mid_a, mid_of, half = _euler_angles(
                th0, vth_c, dt_c, last_c, length_c, t_n
            )
            t_u, a_u, b_u, cos_u, sin_u = _euler_fill(
                th_u, np.cos(th_a), np.sin(th_a), np.sin(kh_a), np.cos(mid_a), np.sin(mid_a),
                mid_of, np.sin(half), half, dt_c, last_c, length_c,
            )
        if p.integration == "arc":
            cos_u = np.cos(th_u[:t_n])
            sin_u = np.sin(th_u[:t_n])
        x, y, theta, cos_t, sin_t, end = _gather(
            t_u, a_u, b_u, th_u, cos_u, sin_u, inv.astype(np.int64),
            samples[:, 0].copy(), samples[:, 1].copy(), x0, y0, math.cos(th0),
            math.sin(th0), p.integration == "arc",
        )
        trig = (cos_t, sin_t)
        cmd = samples.copy()
    else:
        acc = np.array([p.acc_lim_x, p.acc_lim_y, p.acc_lim_th])
        k = np.arange(t_n + 1, dtype=float)[:, None, None]
        ramp = acc[None, None, :] * dt[None, :, None] * (k + 2.0)
        diff = samples[None, :, :] - vel[None, None, :]
        v = vel[None, None, :] + np.clip(diff, -ramp, ramp)  # (T, S, 3): velocity of step k
        cmd = vel[None, :] + np.clip(samples - vel[None, :], -acc * dt[:, None], acc * dt[:, None])
        theta = th0 + _exclusive_cumsum(v[..., 2] * dtr)
        x, y = _euler(x0, y0, theta, v[..., 0], v[..., 1], dtr)
        cols = np.arange(s_n)
        end = np.stack([x[lengths, cols], y[lengths, cols], theta[lengths, cols]], axis=-1)
        rows = np.minimum(np.arange(t_n)[:, None], last[None, :])
        x, y, theta = x[rows, cols[None, :]], y[rows, cols[None, :]], theta[rows, cols[None, :]]
    return Rollout(
        np.ascontiguousarray(x), np.ascontiguousarray(y), np.ascontiguousarray(theta),
        lengths.astype(np.int64), cmd, gen, dt, end, trig,
    )


@jit
def _gather(t_u, a_u, b_u, th_u, cos_u, sin_u, inv, vx, vy, x0, y0, ct, st, arc):  # type: ignore[no-untyped-def]
    """The rollout's poses from the per-(vθ, dt, length) columns ``(T + 1, U)``: sample
    ``j`` takes column ``inv[j]`` and its own ``vx, vy`` (the vectorised formulas,
    operation for operation). Returns ``x, y, θ, cos θ, sin θ`` ``(T, S)`` and the
    poses at sim_time (row T) ``(S, 3)``."""
    t1, _ = t_u.shape
    t_n = t1 - 1
    s_n = inv.size
    x = np.empty((t_n, s_n))
    y = np.empty((t_n, s_n))
    theta = np.empty((t_n, s_n))
    cos_t = np.empty((t_n, s_n))
    sin_t = np.empty((t_n, s_n))
    end = np.empty((s_n, 3))
    for t in range(t1):
        for j in range(s_n):
            u = inv[j]
            if arc:  # x0 + R(th0)·t·(vx·S − vy·C, vx·C + vy·S)
                bx = t_u[t, u] * (vx[j] * a_u[t, u] - vy[j] * b_u[t, u])
                by = t_u[t, u] * (vx[j] * b_u[t, u] + vy[j] * a_u[t, u])
                px = x0 + ct * bx - st * by
                py = y0 + st * bx + ct * by
            else:  # x0 + scale·(vx·c − vy·s), y0 + scale·(vx·s + vy·c)
                px = x0 + t_u[t, u] * (vx[j] * a_u[t, u] - vy[j] * b_u[t, u])
                py = y0 + t_u[t, u] * (vx[j] * b_u[t, u] + vy[j] * a_u[t, u])
            if t < t_n:
                x[t, j] = px
                y[t, j] = py
                theta[t, j] = th_u[t, u]
                cos_t[t, j] = cos_u[t, u]
                sin_t[t, j] = sin_u[t, u]
            else:
                end[j, 0] = px
                end[j, 1] = py
                end[j, 2] = th_u[t, u]
    return x, y, theta, cos_t, sin_t, end


@jit
def _euler_angles(th0, vth, dt, last, length, t_n):  # type: ignore[no-untyped-def]
    """The angles of :func:`_euler_basis` for the distinct columns ``(U,)``, in numpy's
    order of operations. Column ``u`` uses the step indices ``k = 0..K_u`` (``K_u =
    max(last, length)``): row ``t`` of the ``(T + 1, U)`` arrays has ``k = min(t, last)``,
    row ``T`` the length. Returns the headings ``th0 + (vθ·dt)·k`` ``(T + 1, U)``, and
    flat, column by column, the headings of ``k = 0..last``, the ``k·φ/2`` of every
    ``k``, the mid angles ``th0 + (k − 1)·φ/2`` not equal to a heading already listed,
    ``mid_of`` (per column and ``k``, offset by the column's start: the mid angle's
    index, or ``−1 − i`` for heading ``i``), and ``φ/2`` ``(U,)``."""
    u_n = vth.size
    phi = np.empty(u_n)
    half = np.empty(u_n)
    n_th = 0
    n_k = 0
    for u in range(u_n):
        phi[u] = vth[u] * dt[u]
        half[u] = phi[u] / 2.0
        n_th += last[u] + 1
        n_k += max(last[u], length[u]) + 1
    th = np.empty((t_n + 1, u_n))
    for t in range(t_n + 1):
        for u in range(u_n):
            kv = min(np.float64(t), np.float64(last[u])) if t < t_n else np.float64(length[u])
            th[t, u] = th0 + phi[u] * kv
    th_a = np.empty(n_th)
    kh_a = np.empty(n_k)
    mid_a = np.empty(n_k)
    mid_of = np.empty(n_k, np.int64)
    i_th = 0
    i_k = 0
    n_mid = 0
    for u in range(u_n):
        base = i_th
        for kk in range(last[u] + 1):
            th_a[i_th] = th0 + phi[u] * np.float64(kk)
            i_th += 1
        for kk in range(max(last[u], length[u]) + 1):
            kv = np.float64(kk)
            kh_a[i_k] = kv * half[u]
            mid = th0 + (kv - 1.0) * half[u]
            m = (kk - 1) // 2
            if kk % 2 == 1 and m <= last[u] and mid == th_a[base + m] and mid != 0.0:
                mid_of[i_k] = -1 - (base + m)
            else:
                mid_a[n_mid] = mid
                mid_of[i_k] = n_mid
                n_mid += 1
            i_k += 1
    return th, th_a, kh_a, mid_a[:n_mid], mid_of, half


@jit
def _euler_fill(  # type: ignore[no-untyped-def]
    th, cos_th, sin_th, sin_kh, cos_mid, sin_mid, mid_of, sin_half, half, dt, last, length,
):
    """:func:`_euler_basis`'s ``(scale, cos, sin)`` ``(T + 1, U)`` and the headings'
    cosines and sines ``(T, U)``, from numpy's sines and cosines of
    :func:`_euler_angles`'s flat angles: ``scale = dt·ρ_k`` with ``ρ_k =
    sin(kφ/2) / sin(φ/2)``, or ``k`` where ``|φ/2| < 1e-9``."""
    t1, u_n = th.shape
    t_n = t1 - 1
    scale = np.empty((t1, u_n))
    a = np.empty((t1, u_n))
    b = np.empty((t1, u_n))
    c = np.empty((t_n, u_n))
    s = np.empty((t_n, u_n))
    base_th = np.empty(u_n, np.int64)
    base_k = np.empty(u_n, np.int64)
    n_th = 0
    n_k = 0
    for u in range(u_n):
        base_th[u] = n_th
        base_k[u] = n_k
        n_th += last[u] + 1
        n_k += max(last[u], length[u]) + 1
    for t in range(t1):
        for u in range(u_n):
            kk = min(t, last[u]) if t < t_n else length[u]
            i = base_k[u] + kk
            rho = np.float64(kk) if abs(half[u]) < 1e-9 else sin_kh[i] / sin_half[u]
            scale[t, u] = dt[u] * rho
            mo = mid_of[i]
            if mo >= 0:
                a[t, u] = cos_mid[mo]
                b[t, u] = sin_mid[mo]
            else:
                a[t, u] = cos_th[-1 - mo]
                b[t, u] = sin_th[-1 - mo]
            if t < t_n:
                c[t, u] = cos_th[base_th[u] + kk]
                s[t, u] = sin_th[base_th[u] + kk]
    return scale, a, b, c, s


@once
def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`_gather` and the Euler kernels once
    per process (the DWA planner calls it when constructed)."""
    z = np.zeros((2, 1))
    _gather(z, z, z, z, z[:1], z[:1], np.zeros(1, np.int64), np.zeros(1), np.zeros(1),
            0.0, 0.0, 1.0, 0.0, False)
    zero, one = np.zeros(1, np.int64), np.ones(1, np.int64)
    th, th_a, kh_a, mid_a, mid_of, half = _euler_angles(0.0, np.ones(1), np.ones(1), zero, one, 1)
    _euler_fill(th, th_a, th_a, kh_a, mid_a, mid_a, mid_of, half, half, np.ones(1), zero, one)


def _distinct_columns(
    *keys: NDArray,
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The first sample of each distinct combination of ``keys`` (``(S,)`` arrays,
    compared by bit pattern) and, per sample, the index of its combination."""
    bits = [np.ascontiguousarray(k, dtype=np.float64).view(np.int64) for k in keys]
    order = np.lexsort(bits[::-1])  # stable: a group's first member is its lowest index
    new = np.zeros(order.size, dtype=bool)
    new[:1] = True
    for b in bits:
        sb = b[order]
        new[1:] |= sb[1:] != sb[:-1]
    group = np.cumsum(new) - 1
    inv = np.empty(order.size, dtype=np.intp)
    inv[order] = group
    return order[new], inv


def _euler_basis(
    th0: float,
    phi: NDArray[np.float64],
    dt: NDArray[np.float64],
    k: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """ROS's forward Euler steps at constant velocity, summed in closed form: the pose
    before step ``k`` is ``x0 + scale·(vx·c − vy·s)``, ``y0 + scale·(vx·s + vy·c)``;
    returns ``(scale, c, s)`` (any broadcastable shapes; ``φ = vθ·dt``).

    Step ``j`` moves ``dt·(vx, vy)`` rotated by ``θ_j = th0 + j·φ``, so the pose before
    step ``k`` is ``x0 + dt·Σ_{j<k} R(θ_j)·(vx, vy)`` and
    ``Σ_{j<k} e^{iθ_j} = (sin(kφ/2) / sin(φ/2))·e^{i(th0 + (k−1)φ/2)}`` (``k·e^{iθ0}``
    when ``φ = 0``): no running sum.
    """
    half = phi / 2.0
    small = np.abs(half) < 1e-9
    s_half = np.where(small, 1.0, np.sin(half))
    rho_k = np.where(small, k, np.sin(k * half) / s_half)  # = k·ρ_k
    mid = th0 + (k - 1.0) * half
    return dt * rho_k, np.cos(mid), np.sin(mid)


def _euler(
    x0: float,
    y0: float,
    theta: NDArray[np.float64],
    vx: NDArray[np.float64],
    vy: NDArray[np.float64],
    dt: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Forward Euler positions with per-step velocities: the pose before step k sums
    steps 0..k−1, each along the heading at its start."""
    c, s = np.cos(theta), np.sin(theta)
    sx = (vx * c - vy * s) * dt
    sy = (vx * s + vy * c) * dt
    return x0 + _exclusive_cumsum(sx), y0 + _exclusive_cumsum(sy)


def _exclusive_cumsum(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Running sum over time (axis 0) that starts at 0 (the pose before each step)."""
    out = np.zeros_like(a)
    np.cumsum(a[:-1], axis=0, out=out[1:])
    return out


def _arc_basis(
    w: NDArray[np.float64], t: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The exact constant-velocity arc after ``t`` at body velocity ``(vx, vy, w)``:
    returns ``(S, C)`` of the body-frame displacement
    ``t·(vx·S − vy·C, vx·C + vy·S)`` (then rotated by the start heading).

    With ``a = w·t``: ``S = sin(a)/a`` and ``C = (1 − cos a)/a`` (``S → 1``, ``C → 0``
    as ``a → 0``).
    """
    a = w * t
    s_ = np.sinc(a / math.pi)
    half = a / 2.0
    c_ = half * np.sinc(half / math.pi) ** 2
    return s_, c_
