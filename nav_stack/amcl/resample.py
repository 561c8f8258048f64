"""KLD-adaptive resampling and the cluster statistics of a particle set (ROS ``pf.c``).

**Bins.** A pose falls in the histogram bin ``(⌊x/0.5⌋, ⌊y/0.5⌋, ⌊θ/10°⌋)``
(``pf_kdtree``'s cell size). θ is wrapped to [-π, π) first, so there are 36 heading
bins, and bins 0 and 35 are neighbours (ROS does not wrap, which can split a cluster
at ±π).

**How many particles** (:func:`kld_limit`, ``pf_resample_limit``; Fox, "Adapting the
sample size in particle filters through KLD-sampling", 2003). With ``k`` occupied
bins, the sample size that keeps the KL divergence between the sample-based and the
true distribution below ``ε = kld_err`` with probability given by ``z = kld_z`` is

    n = ⌈ (k − 1) / (2ε) · (1 − 2/(9(k − 1)) + √(2/(9(k − 1))) · z)³ ⌉

clamped to ``[min_particles, max_particles]``; ``k ≤ 1`` gives ``max_particles``.
As in ROS, ``kld_z`` is used as the normal quantile itself (0.99 means z = 0.99, not
the 99 % quantile 2.33).

**Drawing** (:func:`kld_resample`). ROS draws one particle at a time (independently,
in proportion to the weights, or a uniform random pose with probability
``max(0, 1 − w_fast/w_slow)``) and stops as soon as the count exceeds the limit for
the bins filled so far. Here that is done without a per-particle loop: all
``max_particles`` such draws are made at once, the number of distinct bins among the
first ``j`` draws is a cumulative count of first occurrences, and the stopping point
is the first ``j`` with ``j > limit(k_j)`` — exactly ROS's rule on the same kind of
draws. (All the draws come from the generator, but only a prefix long enough to hold
the stop is looked up and binned; with ``min_particles = max_particles`` every limit
is ``max_particles`` and none is.) The ``n`` particles kept are then drawn again with
one low-variance (systematic) comb over the weights (Probabilistic Robotics, table
4.4), which ROS says it "can't (easily) combine" with KLD: its count comes from the
first pass, its spread is the low-variance one. Random poses are injected at the
same rate.

**Clusters** (:func:`cluster_stats`, ``pf_cluster_stats``): occupied bins that touch
(the 26 neighbours in x, y, θ) form one cluster; each cluster's weight, weighted mean
(circular mean for θ) and covariance (x–y block from the weighted second moments, θ
variance ``−2 ln R`` with R the mean resultant length, no x–θ terms) are computed
from weighted sums over each cluster's particles, added in particle order
(``np.bincount`` over the cluster labels; a running sum when there is one cluster).
ROS divides the θ moments of a cluster by the total weight instead of the cluster's;
here they are normalised per cluster.

**Cost.** At 500 particles numpy's fixed cost per call is most of the time, so the
clusters are found in a few dozen small calls: the occupied bins of a tracking cloud
fit in a small box and are counted per bin of that box rather than sorted, and a few
dozen bins are joined by closing their adjacency matrix rather than by a graph
library. The numbers are those of the plain computation (``np.unique`` of the bin
keys, ``scipy.sparse.csgraph.connected_components``, whose cluster numbering is kept,
one ``np.bincount`` per sum), bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.amcl.motion import wrap_headings

#: pf_kdtree's bin size: 0.5 m, 0.5 m, 10 degrees.
BIN_SIZE: tuple[float, float, float] = (0.5, 0.5, math.radians(10.0))
_N_TH = round(2.0 * math.pi / BIN_SIZE[2])  # 36 heading bins
_OFF = 1 << 20  # offset that makes x/y bin indices non-negative for packing
_KEY_TH = 64  # room for the heading bin in a packed key
_KEY_Y = 1 << 21
# The 13 neighbour offsets (dx, dy, dθ) > (0, 0, 0), one per undirected edge: packed
# x-y part and heading part.
_HALF = np.array(
    [(dx, dy, dt) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dt in (-1, 0, 1)], np.int64
)
_HALF = _HALF[[tuple(o) > (0, 0, 0) for o in _HALF.tolist()]]
_HALF_XY = (_HALF[:, 0] * _KEY_Y + _HALF[:, 1]) * _KEY_TH
_HALF_TH = _HALF[:, 2]
# ⌊θ/10°⌋ mod 36 for ⌊θ/10°⌋ = -18..18 (θ wrapped to [-π, π]), indexed from -18.
_TH_MOD = np.arange(-(_N_TH // 2), _N_TH // 2 + 1) % _N_TH

#: Largest bounding box of bins (x × y × 36) that :func:`_occupied_bins` counts bin by
#: bin instead of sorting (or 8 bins per particle, when that is more).
_DENSE_BINS = 1 << 15
#: Up to this many occupied bins :func:`label_bins` uses a dense adjacency matrix.
_SMALL_K = 48
# Indexed by θ_i − θ_j + 35 for heading bins θ 0..35: True where the two bins touch (equal,
# or one apart round the circle).
_TH_NEAR = np.isin(np.arange(-(_N_TH - 1), _N_TH) % _N_TH, (_N_TH - 1, 0, 1))
_COLUMN = np.arange(8)[:, None]  # the column index of :func:`_sums`, one per row
_SQ_A, _SQ_B = [0, 0, 1], [0, 1, 1]  # mx·mx, mx·my, my·my in :func:`_from_sums`

RandomPoses = Callable[[int], NDArray[np.float64]]
HeadingTrig = NDArray[np.float64]  # (2, N): cos θ, sin θ


def kld_limit(
    k: NDArray[np.integer] | int,
    kld_err: float,
    kld_z: float,
    min_particles: int,
    max_particles: int,
) -> NDArray[np.int64]:
    """ROS's ``pf_resample_limit`` for bin counts ``k`` (vectorised; see the module doc)."""
    k = np.asarray(k, dtype=np.int64)
    km1 = np.maximum(k - 1, 1).astype(float)
    b = 2.0 / (9.0 * km1)
    x = 1.0 - b + np.sqrt(b) * kld_z
    n = np.ceil(km1 / (2.0 * kld_err) * x**3)
    n = np.clip(n, min_particles, max_particles).astype(np.int64)
    return np.where(k <= 1, max_particles, n)


def bin_indices(poses: NDArray[np.float64]) -> NDArray[np.int64]:
    """``(N, 3)`` integer bins ``[⌊x/0.5⌋, ⌊y/0.5⌋, ⌊θ/10°⌋ mod 36]`` of poses ``(N, 3)``."""
    return _bin_rows(poses).T


def _bin_rows(poses: NDArray[np.float64]) -> NDArray[np.int64]:
    """:func:`bin_indices` as ``(3, N)``: x, y and heading bins, each row contiguous."""
    q = np.empty((3, poses.shape[0]))
    np.divide(poses[:, 0], BIN_SIZE[0], out=q[0])
    np.divide(poses[:, 1], BIN_SIZE[1], out=q[1])
    np.divide(wrap_headings(poses[:, 2]), BIN_SIZE[2], out=q[2])
    np.floor(q, out=q)
    out = q.astype(np.int64)
    # ⌊θ/10°⌋ of a wrapped θ is in -18..18; the mod 36 as a table look-up (mode="clip"
    # only matters for a NaN heading, which names some bin, as the % 36 did).
    out[2] += _N_TH // 2
    np.take(_TH_MOD, out[2], out=out[2], mode="clip")
    return out


def _pack(bx: NDArray[np.int64], by: NDArray[np.int64], bth: NDArray[np.int64]) -> NDArray:
    return ((bx + _OFF) * _KEY_Y + (by + _OFF)) * _KEY_TH + bth


def bin_keys(poses: NDArray[np.float64]) -> NDArray[np.int64]:
    """One int64 per pose naming its bin (equal keys = same bin)."""
    return _pack(*_bin_rows(poses))


def distinct_prefix_counts(keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """``out[j]`` = number of distinct values among ``keys[:j + 1]``."""
    if keys.size == 0:
        return np.zeros(0, dtype=np.int64)
    _, first = np.unique(keys, return_index=True)
    is_first = np.zeros(keys.size, dtype=np.int64)
    is_first[first] = 1
    return np.cumsum(is_first)


def kld_sample_count(
    keys: NDArray[np.int64],
    kld_err: float,
    kld_z: float,
    min_particles: int,
    max_particles: int,
) -> int:
    """How many of the draws ``keys`` (in drawing order) ROS would keep.

    ROS adds draws one at a time and stops after draw ``j`` (1-based) as soon as
    ``j > limit(bins among the first j)``, or at ``max_particles``.
    """
    m = min(keys.size, max_particles)
    if m == 0:
        return 0
    k = distinct_prefix_counts(keys[:m])
    # The limit of each bin count 0..k_max once, then looked up per draw.
    limit = kld_limit(np.arange(k[-1] + 1), kld_err, kld_z, min_particles, max_particles)
    stop = np.arange(1, m + 1) > limit[k]
    first = int(np.argmax(stop))
    return first + 1 if stop[first] else m


def systematic_indices(weights: NDArray[np.float64], n: int, u0: float) -> NDArray[np.intp]:
    """Low-variance resampling: ``n`` indices from one comb ``(u0 + i)/n``, ``u0 ∈ [0, 1)``."""
    cdf = np.cumsum(weights)
    cdf /= cdf[-1]
    comb = np.arange(n, dtype=float)
    comb += u0
    comb /= n
    idx = np.searchsorted(cdf, comb, side="right")
    return np.minimum(idx, len(weights) - 1, out=idx)


def kld_resample(
    poses: NDArray[np.float64],
    weights: NDArray[np.float64],
    rng: np.random.Generator,
    *,
    kld_err: float,
    kld_z: float,
    min_particles: int,
    max_particles: int,
    random_fraction: float = 0.0,
    random_poses: RandomPoses | None = None,
) -> NDArray[np.float64]:
    """Resample ``poses`` ``(N, 3)`` by ``weights`` to a KLD-adaptive count (module doc).

    ``random_fraction`` is ROS's ``w_diff``: the probability that a draw is a uniform
    random pose from ``random_poses(n)`` instead of a copy. Returns the new poses
    (their weights are uniform).

    All ``max_particles`` first-pass draws are taken from ``rng`` (so the stream does
    not depend on where the count stops), but only as many of them are looked up and
    binned as it takes to find the stop: a prefix of about twice the current count,
    grown if the stop is not in it (the first stop in a prefix is the first stop). With
    ``min_particles >= max_particles`` every limit is ``max_particles`` and none are.
    """
    out, _, _ = kld_resample_indexed(
        poses,
        weights,
        rng,
        kld_err=kld_err,
        kld_z=kld_z,
        min_particles=min_particles,
        max_particles=max_particles,
        random_fraction=random_fraction,
        random_poses=random_poses,
    )
    return out


def kld_resample_indexed(
    poses: NDArray[np.float64],
    weights: NDArray[np.float64],
    rng: np.random.Generator,
    *,
    kld_err: float,
    kld_z: float,
    min_particles: int,
    max_particles: int,
    random_fraction: float = 0.0,
    random_poses: RandomPoses | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.intp], NDArray[np.bool_] | None]:
    """:func:`kld_resample`, also returning the index of the particle each new one copies
    and, when random poses were injected, which of the new ones are random."""
    m = max_particles
    total = float(weights.sum())
    if not (total > 0.0 and math.isfinite(total)):
        weights = np.full(len(weights), 1.0 / len(weights))
        total = 1.0
    inject = random_fraction > 0.0 and random_poses is not None
    # Pass 1: ROS's independent draws, to find where it would stop.
    u = rng.random(m)
    is_random = rand = None
    if inject:
        is_random = rng.random(m) < random_fraction
        n_rand = int(is_random.sum())
        if n_rand:
            rand = random_poses(n_rand)
    if min_particles >= max_particles:
        n = m
    else:
        cdf = np.cumsum(weights) / total
        j = min(m, 2 * len(poses) + min_particles + 1)
        while True:
            idx = np.searchsorted(cdf, u[:j], side="right")
            draws = np.take(poses, np.minimum(idx, len(weights) - 1, out=idx), axis=0)
            if rand is not None:
                mask = is_random[:j]
                draws[mask] = rand[: int(np.count_nonzero(mask))]
            n = kld_sample_count(bin_keys(draws), kld_err, kld_z, min_particles, max_particles)
            if n < j or j == m:
                break
            j = min(m, 4 * j)
    # Pass 2: the n particles from one systematic comb, the random share re-drawn.
    pick = systematic_indices(weights, n, float(rng.random()))
    out = np.take(poses, pick, axis=0)
    if inject:
        is_random = rng.random(n) < random_fraction
        n_rand = int(is_random.sum())
        if n_rand:
            out[is_random] = random_poses(n_rand)
            return out, pick, is_random
    return out, pick, None


@dataclass(frozen=True)
class Cluster:
    """Statistics of one cluster: total weight, particle count, mean ``[x, y, θ]``, 3×3 cov."""

    weight: float
    count: int
    mean: NDArray[np.float64]
    cov: NDArray[np.float64]


@dataclass(frozen=True)
class ClusterStats:
    """The clusters of a set as arrays, heaviest first, and the whole set's mean and cov.

    ``weights`` (C,), ``counts`` (C,), ``means`` (C, 3), ``covs`` (C, 3, 3); ``bins`` is
    the number of occupied histogram bins.
    """

    weights: NDArray[np.float64]
    counts: NDArray[np.int64]
    means: NDArray[np.float64]
    covs: NDArray[np.float64]
    mean: NDArray[np.float64]
    cov: NDArray[np.float64]
    bins: int

    def __len__(self) -> int:
        return int(self.weights.shape[0])

    def cluster(self, i: int) -> Cluster:
        """The ``i``-th heaviest cluster."""
        return Cluster(
            float(self.weights[i]), int(self.counts[i]), self.means[i].copy(), self.covs[i].copy()
        )

    @property
    def best(self) -> Cluster:
        """The heaviest cluster (amcl's estimate)."""
        return self.cluster(0)


def _sums(
    labels: NDArray[np.intp] | None,
    n_labels: int,
    w: NDArray[np.float64],
    poses: NDArray[np.float64],
    heading_cos_sin: HeadingTrig | None = None,
) -> NDArray[np.float64]:
    """Per-label weighted sums ``(n_labels, 8)``: w, wx, wy, w cos θ, w sin θ, wx², wxy, wy².

    One ``np.bincount`` over the eight columns side by side (column ``c`` of label ``l``
    is bin ``c · n_labels + l``): each sum still adds its particles in order, as eight
    calls would. One label (``labels`` may then be None): a running sum of each column,
    the same numbers.
    """
    cols = np.empty((8, len(w)))
    cols[0] = w
    np.multiply(poses[:, :2].T, w, out=cols[1:3])  # w x, w y
    if heading_cos_sin is None:
        np.cos(poses[:, 2], out=cols[3])
        np.sin(poses[:, 2], out=cols[4])
        cols[3:5] *= w
    else:
        np.multiply(heading_cos_sin, w, out=cols[3:5])
    np.multiply(cols[1], poses[:, 0], out=cols[5])  # wx x
    np.multiply(cols[1:3], poses[:, 1], out=cols[6:8])  # wx y, wy y
    if n_labels == 1:
        # np.bincount adds in order from 0.0, and so does a running sum once a first -0.0
        # is made +0.0 (0.0 + x); the running sum is the cheaper of the two.
        cols[:, 0] += 0.0
        return np.cumsum(cols, axis=1)[:, -1].reshape(1, 8)
    bins = labels + _COLUMN * n_labels
    sums = np.bincount(bins.ravel(), weights=cols.ravel(), minlength=8 * n_labels)
    return np.ascontiguousarray(sums.reshape(8, n_labels).T)


def _from_sums(sums: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Weight ``(L,)``, mean ``(L, 3)`` and covariance ``(L, 3, 3)`` from :func:`_sums`."""
    wt = sums[:, 0]
    m = sums[:, 1:] / np.where(wt > 0.0, wt, 1.0)[:, None]
    mean = m[:, :3].copy()  # mx, my and (replaced below) the heading
    mc, ms = m[:, 2], m[:, 3]
    np.arctan2(ms, mc, out=mean[:, 2])
    r = np.hypot(mc, ms)
    np.minimum(np.maximum(r, 1e-300, out=r), 1.0, out=r)
    # x², xy, y² moments less mx·mx, mx·my, my·my
    second = m[:, 4:] - m[:, _SQ_A] * m[:, _SQ_B]
    cov = np.zeros((len(wt), 3, 3))
    cov[:, 0, 0] = np.maximum(second[:, 0], 0.0)
    cov[:, 0, 1] = cov[:, 1, 0] = second[:, 1]
    cov[:, 1, 1] = np.maximum(second[:, 2], 0.0)
    cov[:, 2, 2] = np.log(r) * -2.0
    return wt, mean, cov


def _from_row(sums: NDArray[np.float64]) -> tuple[float, NDArray, NDArray]:
    """:func:`_from_sums` of one row of sums ``(8,)``, in Python floats: the same
    operations in the same order (IEEE doubles both; ``arctan2``, ``hypot`` and ``log``
    still numpy's), without numpy's per-call cost on arrays of one element."""
    wt, sx, sy, sc, ss, sxx, sxy, syy = sums.tolist()
    safe = wt if wt > 0.0 else 1.0
    mx, my, mc, ms = sx / safe, sy / safe, sc / safe, ss / safe
    r = min(max(float(np.hypot(mc, ms)), 1e-300), 1.0)  # NaN stays NaN, as np.clip
    mean = np.array([mx, my, float(np.arctan2(ms, mc))])
    vxy = sxy / safe - mx * my
    cov = np.array(
        [
            [_nonneg(sxx / safe - mx * mx), vxy, 0.0],
            [vxy, _nonneg(syy / safe - my * my), 0.0],
            [0.0, 0.0, float(np.log(r)) * -2.0],
        ]
    )
    return wt, mean, cov


def _nonneg(v: float) -> float:
    """``np.maximum(v, 0.0)`` of one float: NaN stays NaN, -0.0 becomes 0.0."""
    return v if v > 0.0 or v != v else 0.0


def label_bins(bins: NDArray[np.int64]) -> tuple[NDArray[np.intp], int]:
    """Connected components of occupied bins ``(K, 3)`` (unique rows) under 26-adjacency.

    Returns a label per bin and the number of clusters, labels numbered in the order
    of each cluster's first bin in packed-key order (lexicographic x, y, θ; what
    ``scipy.sparse.csgraph.connected_components`` numbers them by on the same graph).
    Each bin looks up 13 of its 26 neighbours (each undirected edge once) among the
    sorted packed keys in one ``searchsorted``; the components come from
    :func:`_components`.
    """
    k = bins.shape[0]
    if k <= 1:
        return np.zeros(k, dtype=np.intp), k
    if k <= _SMALL_K:
        return _label_small(bins)
    xy = _pack(bins[:, 0], bins[:, 1], 0)  # packed key of the bin's heading-0 row
    th = bins[:, 2]
    keys = xy + th
    order = np.argsort(keys)
    sorted_keys = keys[order]
    # Packing is linear in x and y, so a neighbour's key is the key plus a constant,
    # except for the heading, which wraps.
    nk = (xy[:, None] + _HALF_XY) + (th[:, None] + _HALF_TH) % _N_TH  # (K, 13)
    nk = nk.ravel()
    pos = np.searchsorted(sorted_keys, nk)
    np.minimum(pos, k - 1, out=pos)
    hit = np.flatnonzero(sorted_keys[pos] == nk)
    return _components(k, hit // len(_HALF_TH), order[pos[hit]])


def _label_small(bins: NDArray[np.int64]) -> tuple[NDArray[np.intp], int]:
    """:func:`label_bins` for a few bins: the (K, K) adjacency matrix, closed under
    boolean matrix products (reach in 2, 4, 8... steps) until it stops growing; each
    bin's label is then the smallest bin it reaches."""
    k = bins.shape[0]
    near = np.abs(bins[:, None, :2] - bins[None, :, :2]) <= 1
    reach = near[..., 0] & near[..., 1]
    th = bins[:, 2]
    reach &= np.take(_TH_NEAR, (th + (_N_TH - 1))[:, None] - th[None, :])
    links = np.count_nonzero(reach)
    while links < k * k:  # (all linked: one cluster)
        reach = reach @ reach
        more = np.count_nonzero(reach)
        if more == links:
            break
        links = more
    if links == k * k:
        return np.zeros(k, dtype=np.intp), 1
    first = reach.argmax(axis=1)
    roots = np.flatnonzero(first == np.arange(k))
    return np.searchsorted(roots, first), len(roots)


def _components(k: int, a: NDArray[np.intp], b: NDArray[np.intp]) -> tuple[NDArray[np.intp], int]:
    """Connected components of ``k`` nodes joined by the edges ``a[i]``–``b[i]``.

    Labels ``0..n-1`` numbered by each component's smallest node. Vectorised
    hook-and-jump: every round each root hooks onto the smallest root it shares an edge
    with (``np.minimum.at``), then pointer jumping makes every node point at its root;
    the number of components still to merge at least halves per round, and edges
    inside one component are dropped. Each root ends as its component's smallest node.
    """
    lab = np.arange(k)
    while a.size:
        la, lb = lab[a], lab[b]
        apart = np.flatnonzero(la != lb)
        if apart.size == 0:
            break
        a, b, la, lb = a[apart], b[apart], la[apart], lb[apart]
        np.minimum.at(lab, np.maximum(la, lb), np.minimum(la, lb))
        while True:
            up = lab[lab]
            if np.array_equal(up, lab):
                break
            lab = up
    roots = lab == np.arange(k)
    number = np.cumsum(roots) - 1
    return number[lab], int(number[-1]) + 1


def _occupied_bins(
    rows: NDArray[np.int64],
) -> tuple[NDArray[np.int64], Callable[[], NDArray[np.intp]]]:
    """The occupied bins ``(K, 3)`` of bins ``(3, N)`` (:func:`_bin_rows`) in packed-key
    order, and a function giving each pose's index among them (``np.unique`` of the
    packed keys with ``return_inverse``; only needed when there are several clusters).

    When the bins' bounding box holds at most ``_DENSE_BINS`` bins (or 8 per pose),
    which a cloud that is tracking always does, a count per bin of that box replaces
    the sort: box order is the packed keys' order (x, then y, then θ). The bins are then
    given relative to the box's corner (the same adjacency, the same order).
    """
    n = rows.shape[1]
    bx, by, bth = rows
    (x0, y0), (x1, y1) = rows[:2].min(axis=1).tolist(), rows[:2].max(axis=1).tolist()
    ny = y1 - y0 + 1
    size = (x1 - x0 + 1) * ny * _N_TH
    if size <= max(_DENSE_BINS, 8 * n):
        ids = bx - x0
        ids *= ny
        ids += by
        ids -= y0
        ids *= _N_TH
        ids += bth
        occupied = np.flatnonzero(np.bincount(ids, minlength=size))
        ubins = np.empty((3, len(occupied)), dtype=np.int64)
        xy, ubins[2] = np.divmod(occupied, _N_TH)
        ubins[0], ubins[1] = np.divmod(xy, ny)

        def inverse() -> NDArray[np.intp]:
            slot = np.empty(size, dtype=np.intp)
            slot[occupied] = np.arange(len(occupied))
            return np.take(slot, ids)

        return ubins.T, inverse
    ukeys, inv = np.unique(_pack(bx, by, bth), return_inverse=True)
    th = ukeys % _KEY_TH
    rest = ukeys // _KEY_TH
    ubins = np.stack([rest // _KEY_Y - _OFF, rest % _KEY_Y - _OFF, th], axis=1)
    return ubins, lambda: inv.reshape(-1)


def cluster_stats(
    poses: NDArray[np.float64],
    weights: NDArray[np.float64],
    heading_cos_sin: HeadingTrig | None = None,
) -> ClusterStats:
    """Clusters of the set (heaviest first) and the overall mean/covariance (module doc).

    ``heading_cos_sin``: ``(2, N)``, ``cos θ`` and ``sin θ`` of the poses' headings if
    the caller already has them.
    """
    n = poses.shape[0]
    if n == 0:
        raise ValueError("cluster_stats: empty particle set")
    w = np.asarray(weights, dtype=float)
    total = w.sum()
    w = w / total if total > 0.0 else np.full(n, 1.0 / n)
    ubins, inverse = _occupied_bins(_bin_rows(poses))
    bin_label, n_clusters = label_bins(ubins)
    if n_clusters == 1:
        # The whole set is the one cluster: sums.sum(axis=0) of one row would be 0.0 +
        # that row, the same numbers (no sum of _sums is -0.0).
        wt, mean, cov = _from_row(_sums(None, 1, w, poses, heading_cos_sin)[0])
        return ClusterStats(
            np.array([wt]),
            np.array([n]),
            mean[None],
            cov[None],
            mean.copy(),
            cov.copy(),
            len(ubins),
        )
    labels = np.take(bin_label, inverse())
    sums = _sums(labels, n_clusters, w, poses, heading_cos_sin)
    # The clusters and, as the last row, the whole set.
    wt, mean, cov = _from_sums(np.concatenate([sums, sums.sum(axis=0, keepdims=True)]))
    gmean, gcov = mean[-1], cov[-1]
    wt, mean, cov = wt[:-1], mean[:-1], cov[:-1]
    counts = np.bincount(labels, minlength=n_clusters)
    order = np.argsort(-wt, kind="stable")
    return ClusterStats(wt[order], counts[order], mean[order], cov[order], gmean, gcov, len(ubins))
