"""2-D map building: graph SLAM from scans and odometry, log-odds maps, cleaning, accuracy.

numpy/scipy, with the hot loops compiled by numba (:mod:`~nav_stack.slam.kernels`), like
the rest of :mod:`nav_stack`. The parts:

* :mod:`~nav_stack.slam.field` — the grids a scan is matched against (likelihood field
  and its max-pyramid for branch and bound, distance field, surfaces with normals).
* :mod:`~nav_stack.slam.matcher` — scan-to-map matching: exact correlative
  branch-and-bound search, then point-to-surface Gauss–Newton.
* :mod:`~nav_stack.slam.posegraph` — SE(2) pose graph, sparse Levenberg–Marquardt
  (``scipy.sparse`` + SuperLU) with Huber / Cauchy / DCS kernels on loop closures.
* :mod:`~nav_stack.slam.mapper` — the SLAM itself (:func:`run_slam`): prediction from
  odometry, matching against the last scans, loop closure against old submaps,
  optimisation.
* :mod:`~nav_stack.slam.grid` — log-odds occupancy from scans at known poses.
* :mod:`~nav_stack.slam.kernels` — the compiled kernels: block scores of the search,
  capped distance field, surfaces and the refinement's linearisation, the pose graph's
  normal equations, the log-odds counts.
* :mod:`~nav_stack.slam.clean` — specks and hand-drawn polygons out of a map.
* :mod:`~nav_stack.slam.noise` — seeded noisy odometry made from a reference trajectory.
* :mod:`~nav_stack.slam.evaluate` — relative pose error (Kümmerle et al. 2009).
* :mod:`~nav_stack.slam.relations` — the same metric over a benchmark's ground-truth
  relations.
* :mod:`~nav_stack.slam.trajectory` — trajectory files (``t x y theta``).

Why scipy and not gtsam for the optimisation: the issue asks for a well-kept library
unless a measured reason says otherwise. gtsam 4.3 (pip wheel) was measured against
:meth:`PoseGraph.optimise` on the ``slam.optimise`` bench graph (1000 poses, 1486 edges,
20 false loops, Cauchy k = 3, from odometry): both reach the same solution (poses within
14 mm of each other, every false loop weighted 0); gtsam's Levenberg–Marquardt takes
about 70 ms, this one about 95 ms on the bench machine (since its normal equations are
summed by a compiled kernel, 67 ms against 161 ms before, in one session on a slower
machine). The difference is small against the SLAM's own costs, gtsam is a compiled dependency
of ~30 MB that the navigation layer may not import (numpy/scipy/OpenCV/PyYAML only),
and scipy — the library used here — is as well kept. So gtsam is not a dependency.
"""

from __future__ import annotations

from navexec.nav_stack.slam.evaluate import ErrorStats, absolute_errors, relative_errors
from navexec.nav_stack.slam.grid import GridParams, LogOddsGrid, build_log_odds, build_map
from navexec.nav_stack.slam.mapper import GraphSlam, SlamParams, SlamResult, run_slam
from navexec.nav_stack.slam.noise import OdometryNoise, noisy_odometry
from navexec.nav_stack.slam.posegraph import PoseGraph

__all__ = [
    "ErrorStats",
    "GraphSlam",
    "GridParams",
    "LogOddsGrid",
    "OdometryNoise",
    "PoseGraph",
    "SlamParams",
    "SlamResult",
    "absolute_errors",
    "build_log_odds",
    "build_map",
    "noisy_odometry",
    "relative_errors",
    "run_slam",
]
