"""Pose-graph optimisation on SE(2): sparse Levenberg–Marquardt with robust kernels.

Nodes are poses ``xᵢ = (x, y, θ)`` in the map frame. An edge ``(i, j, z, Ω)`` says
"``xⱼ`` seen from ``xᵢ`` is ``z``" with information ``Ω`` (3×3). Its error is

    e = [R_zᵀ (R_iᵀ (t_j − t_i) − t_z),  wrap(θ_j − θ_i − θ_z)]

and the optimiser minimises ``Σ ρ(eᵀ Ω e)`` over the free nodes (the first node, or
the ones listed in ``fixed``, stay where they are). ``ρ`` is the identity for
odometry and sequential edges and, for edges marked robust (loop closures), one of
:data:`KERNELS` with its parameter ``k`` on the Mahalanobis distance ``m = √(eᵀΩe)``,
applied by iteratively re-weighting: ``huber`` (weight 1 for m ≤ k, else k/m),
``cauchy`` (1 / (1 + m²/k²)) or ``dcs`` (dynamic covariance scaling, Agarwal et al.
2013: min(1, 2k² / (k² + m²)), k² being their Φ).

Each iteration builds the Jacobians of all edges and sums their 3×3 blocks of the
normal equations ``H Δ = −b`` in one compiled pass
(:func:`~nav_stack.slam.kernels.graph_system`); the blocks go into a ``scipy.sparse``
CSC matrix whose layout (which blocks can be non-zero) is worked out once per
optimisation, and it is solved with SuperLU (``scipy.sparse.linalg.splu``, minimum-degree
ordering on ``H + Hᵀ``, no pivoting: H is symmetric positive definite); the damping λ is
raised when a step increases the cost and lowered when it decreases it. scipy is the
well-kept library this uses: measured against gtsam 4.3 (see the README of the slam
package / the bench entry ``slam.optimise``), it is fast enough for the graphs navexec
builds and keeps the stack free of compiled extra dependencies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.sparse.linalg import splu

from navexec.nav_stack.geometry import wrap_angle
from navexec.nav_stack.slam.kernels import edge_errors, graph_system

KERNELS: tuple[str, ...] = ("none", "huber", "cauchy", "dcs")


@dataclass
class OptimiseResult:
    """What one optimisation did: iterations, cost before and after, final λ, and the
    weights the robust kernel gave each edge at the end."""

    iterations: int
    initial_cost: float
    final_cost: float
    lam: float
    weights: NDArray[np.float64]
    converged: bool


@dataclass
class PoseGraph:
    """Nodes (N, 3) and edges; add with :meth:`add_node` / :meth:`add_edge`."""

    nodes: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    fixed: set[int] = field(default_factory=lambda: {0})

    def __post_init__(self) -> None:
        self.nodes = np.asarray(self.nodes, dtype=float).reshape(-1, 3).copy()
        self._nodes_buf = self.nodes
        self._n = len(self.nodes)
        # Edges in arrays that grow by doubling (optimise reads them without copying).
        self._ne = 0
        self._ei = np.zeros(0, np.int64)
        self._ej = np.zeros(0, np.int64)
        self._ez = np.zeros((0, 3))
        self._einfo = np.zeros((0, 3, 3))
        self._erobust = np.zeros(0, bool)
        self._kind: list[str] = []

    # -- building -----------------------------------------------------------------------
    def add_node(self, pose: ArrayLike) -> int:
        """Append a node; returns its index."""
        if self._n == len(self._nodes_buf):
            grown = np.zeros((max(16, 2 * len(self._nodes_buf)), 3))
            grown[: self._n] = self._nodes_buf[: self._n]
            self._nodes_buf = grown
        self._nodes_buf[self._n] = np.asarray(pose, dtype=float).reshape(3)
        self._n += 1
        self.nodes = self._nodes_buf[: self._n]
        return self._n - 1

    def add_edge(
        self,
        i: int,
        j: int,
        z: ArrayLike,
        information: ArrayLike,
        robust: bool = False,
        kind: str = "odometry",
    ) -> int:
        """Add the constraint "node ``j`` seen from node ``i`` is ``z``"; returns its index."""
        n = len(self.nodes)
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"PoseGraph.add_edge: bad nodes {i}, {j} (graph has {n})")
        info = np.asarray(information, dtype=float).reshape(3, 3)
        if not np.all(np.isfinite(info)) or np.any(np.linalg.eigvalsh(0.5 * (info + info.T)) < 0):
            raise ValueError(f"PoseGraph.add_edge({i}, {j}): information must be PSD and finite")
        zz = np.asarray(z, dtype=float).reshape(3)
        if not np.all(np.isfinite(zz)):
            raise ValueError(f"PoseGraph.add_edge({i}, {j}): measurement must be finite")
        if self._ne == len(self._ei):
            cap = max(16, 2 * self._ne)
            for name in ("_ei", "_ej", "_ez", "_einfo", "_erobust"):
                old = getattr(self, name)
                grown = np.zeros((cap, *old.shape[1:]), old.dtype)
                grown[: self._ne] = old[: self._ne]
                setattr(self, name, grown)
        e = self._ne
        self._ei[e] = int(i)
        self._ej[e] = int(j)
        self._ez[e] = zz
        self._einfo[e] = 0.5 * (info + info.T)
        self._erobust[e] = bool(robust)
        self._kind.append(kind)
        self._ne += 1
        return e

    @property
    def edge_count(self) -> int:
        return self._ne

    def edges(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64],
                             NDArray[np.float64], NDArray[np.bool_]]:
        """(i, j, z (E, 3), information (E, 3, 3), robust (E,)) as arrays (views: do not
        write to them)."""
        n = self._ne
        return (self._ei[:n], self._ej[:n], self._ez[:n], self._einfo[:n],
                self._erobust[:n])

    def edge_kinds(self) -> list[str]:
        return list(self._kind)

    # -- maths --------------------------------------------------------------------------
    def errors(self, nodes: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(E, 3) edge errors at ``nodes`` (default: the current ones)."""
        x = self.nodes if nodes is None else nodes
        i, j, z, _, _ = self.edges()
        return _errors(x, i, j, z)[0]

    def cost(self, kernel: str = "cauchy", k: float = 1.0,
             nodes: NDArray[np.float64] | None = None) -> float:
        """``Σ ρ(eᵀΩe)`` (the robust ρ on robust edges)."""
        x = self.nodes if nodes is None else nodes
        i, j, z, info, robust = self.edges()
        e = _errors(x, i, j, z)[0]
        m2 = np.einsum("ei,eij,ej->e", e, info, e)
        return float(_rho(m2, robust, kernel, k).sum())

    def optimise(
        self,
        iterations: int = 20,
        kernel: str = "dcs",
        k: float = 3.0,
        lam: float = 1e-4,
        tolerance: float = 1e-6,
    ) -> OptimiseResult:
        """Levenberg–Marquardt over the free nodes (module docstring); updates
        :attr:`nodes` in place and returns what happened."""
        if kernel not in KERNELS:
            raise ValueError(f"optimise: kernel must be one of {KERNELS}, got {kernel!r}")
        i, j, z, info, robust = self.edges()
        x = self.nodes.copy()
        n = len(x)
        if n < 2 or len(i) == 0:
            return OptimiseResult(0, 0.0, 0.0, lam, np.ones(len(i)), True)
        free = np.ones(n, bool)
        for f in self.fixed:
            if 0 <= f < n:
                free[f] = False
        col = np.full(n, -1, np.int64)
        col[free] = np.arange(int(free.sum()))
        system = _System(i, j, col)
        e = np.empty((len(i), 3))
        m2 = np.empty(len(i))
        edge_errors(x, i, j, z, info, e, m2)
        cost = float(_rho(m2, robust, kernel, k).sum())
        initial = cost
        converged = False
        it = 0
        w = _weights(m2, robust, kernel, k)
        en = np.empty_like(e)
        m2n = np.empty_like(m2)
        for it in range(1, iterations + 1):  # noqa: B007 - reported below
            H, b = system.build(x, z, info, w)
            diag = H.data[system.diag_pos].copy()
            step = None
            while lam < 1e10:
                damped = H.copy()
                damped.data[system.diag_pos] += lam * (diag + 1e-9)
                try:  # H is symmetric positive definite: no pivoting, symmetric ordering
                    delta = -splu(damped, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                  options={"SymmetricMode": True}).solve(b)
                except RuntimeError:  # singular: damp more
                    lam *= 10.0
                    continue
                xn = x.copy()
                xn[free] += delta.reshape(-1, 3)
                xn[:, 2] = wrap_angle(xn[:, 2])
                edge_errors(xn, i, j, z, info, en, m2n)
                cost_n = float(_rho(m2n, robust, kernel, k).sum())
                if cost_n <= cost:
                    step = (xn, cost_n)
                    lam = max(lam / 3.0, 1e-12)
                    break
                lam *= 10.0
            if step is None:
                converged = True
                break
            x, new_cost = step
            rel = (cost - new_cost) / max(cost, 1e-12)
            cost = new_cost
            m2 = m2n.copy()
            w = _weights(m2, robust, kernel, k)
            if rel < tolerance:
                converged = True
                break
        self.nodes[:] = x
        return OptimiseResult(it, initial, cost, lam, w, converged)


class _System:
    """The normal equations' sparsity of one graph (module docstring): the blocks that
    can be non-zero, laid out once as a CSC matrix, filled per iteration from the 3 × 3
    blocks :func:`~nav_stack.slam.kernels.graph_system` sums."""

    def __init__(self, i: NDArray[np.int64], j: NDArray[np.int64],
                 col: NDArray[np.int64]) -> None:
        nf = int((col >= 0).sum())
        ci, cj = col[i], col[j]
        both = (ci >= 0) & (cj >= 0)
        lo, hi = np.minimum(ci, cj), np.maximum(ci, cj)
        pairs, inv = np.unique(lo[both] * max(nf, 1) + hi[both], return_inverse=True)
        self.slot = np.full(len(i), -1, np.int64)
        self.slot[both] = inv
        p, q = pairs // max(nf, 1), pairs % max(nf, 1)
        self.nf, self.npairs = nf, len(pairs)
        r3 = np.arange(3)
        # Scalar entries: every diagonal block, every pair's block and its transpose;
        # each refers to its value in concat(D.ravel(), O.ravel()).
        dr = (3 * np.arange(nf))[:, None, None] + r3[None, :, None]
        dc = (3 * np.arange(nf))[:, None, None] + r3[None, None, :]
        pr = (3 * p)[:, None, None] + r3[None, :, None]
        pc = (3 * q)[:, None, None] + r3[None, None, :]
        shape9 = (-1, 3, 3)
        src_d = np.arange(9 * nf).reshape(shape9)
        src_o = 9 * nf + np.arange(9 * len(pairs)).reshape(shape9)
        rows = np.concatenate([np.broadcast_to(dr, src_d.shape).ravel(),
                               np.broadcast_to(pr, src_o.shape).ravel(),
                               np.broadcast_to(pc, src_o.shape).ravel()])
        cols = np.concatenate([np.broadcast_to(dc, src_d.shape).ravel(),
                               np.broadcast_to(pc, src_o.shape).ravel(),
                               np.broadcast_to(pr, src_o.shape).ravel()])
        src = np.concatenate([src_d.ravel(), src_o.ravel(), src_o.ravel()])
        m = sparse.csc_matrix((src.astype(float) + 1.0, (rows, cols)), shape=(3 * nf, 3 * nf))
        m.sort_indices()
        self.perm = m.data.astype(np.int64) - 1
        self.indices, self.indptr = m.indices, m.indptr
        rows_of = m.indices
        cols_of = np.repeat(np.arange(3 * nf), np.diff(m.indptr))
        self.diag_pos = np.flatnonzero(rows_of == cols_of)
        self.D = np.zeros((nf, 3, 3))
        self.O = np.zeros((len(pairs), 3, 3))
        self.b = np.zeros(3 * nf)
        self.i, self.j, self.col = i, j, col

    def build(self, x: NDArray[np.float64], z: NDArray[np.float64], info: NDArray[np.float64],
              w: NDArray[np.float64]) -> tuple[sparse.csc_matrix, NDArray[np.float64]]:
        """``H = Σ JᵀΩJ`` (CSC) and ``b = Σ JᵀΩe`` over the free nodes at ``x``."""
        graph_system(x, self.i, self.j, z, info, w, self.col, self.slot, self.D, self.O,
                     self.b)
        vals = np.concatenate([self.D.ravel(), self.O.ravel()])
        n = 3 * self.nf
        H = sparse.csc_matrix((vals[self.perm], self.indices, self.indptr), shape=(n, n))
        return H, self.b.copy()


def _errors(
    x: NDArray[np.float64],
    i: NDArray[np.intp],
    j: NDArray[np.intp],
    z: NDArray[np.float64],
    jacobians: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64] | None]:
    xi, xj = x[i], x[j]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    # t_ij = R_iᵀ (t_j − t_i)
    tx = ci * dx + si * dy
    ty = -si * dx + ci * dy
    ux, uy = tx - z[:, 0], ty - z[:, 1]
    e = np.empty((len(i), 3))
    e[:, 0] = cz * ux + sz * uy
    e[:, 1] = -sz * ux + cz * uy
    e[:, 2] = wrap_angle(xj[:, 2] - xi[:, 2] - z[:, 2])
    if not jacobians:
        return e, None, None
    # M = R_zᵀ R_iᵀ = R(−(θ_i + θ_z))
    cm, sm = np.cos(xi[:, 2] + z[:, 2]), np.sin(xi[:, 2] + z[:, 2])
    A = np.zeros((len(i), 3, 3))
    B = np.zeros((len(i), 3, 3))
    B[:, 0, 0], B[:, 0, 1] = cm, sm
    B[:, 1, 0], B[:, 1, 1] = -sm, cm
    B[:, 2, 2] = 1.0
    A[:, :2, :2] = -B[:, :2, :2]
    # ∂e_t/∂θ_i = R_zᵀ (dR_iᵀ/dθ) (t_j − t_i);  dR_iᵀ/dθ (d) = (−s dx + c dy, −c dx − s dy)
    gx = -si * dx + ci * dy
    gy = -ci * dx - si * dy
    A[:, 0, 2] = cz * gx + sz * gy
    A[:, 1, 2] = -sz * gx + cz * gy
    A[:, 2, 2] = -1.0
    return e, A, B


def _weights(m2: NDArray[np.float64], robust: NDArray[np.bool_], kernel: str,
             k: float) -> NDArray[np.float64]:
    """IRLS weights ρ'(m²) of the kernels (1 on non-robust edges)."""
    w = np.ones_like(m2)
    if kernel == "none" or not robust.any():
        return w
    m2r = m2[robust]
    if kernel == "huber":
        m = np.sqrt(m2r)
        wr = np.where(m <= k, 1.0, k / np.maximum(m, 1e-12))
    elif kernel == "cauchy":
        wr = 1.0 / (1.0 + m2r / (k * k))
    else:  # dcs: the scale s = min(1, 2Φ/(Φ + χ²)) multiplies the information by s²
        s = np.minimum(1.0, 2.0 * k * k / (k * k + m2r))
        wr = s * s
    w[robust] = wr
    return w


def _rho(m2: NDArray[np.float64], robust: NDArray[np.bool_], kernel: str,
         k: float) -> NDArray[np.float64]:
    """Per-edge cost ρ(m²) (m² itself on non-robust edges)."""
    out = m2.copy()
    if kernel == "none" or not robust.any():
        return out
    m2r = m2[robust]
    if kernel == "huber":
        m = np.sqrt(m2r)
        r = np.where(m <= k, m2r, 2.0 * k * m - k * k)
    elif kernel == "cauchy":
        r = k * k * np.log1p(m2r / (k * k))
    else:  # dcs (its cost: Agarwal et al. 2013, eq. 16 with the optimal s)
        phi = k * k
        s = np.minimum(1.0, 2.0 * phi / (phi + m2r))
        r = s * s * m2r + phi * (s - 1.0) ** 2
    out[robust] = r
    return out


def relative_pose(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """``a⁻¹ ∘ b`` for poses ``[x, y, θ]`` (the measurement of an edge from a to b)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(b[2] - a[2]))])
