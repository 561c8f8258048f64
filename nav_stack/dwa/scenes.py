"""Synthetic worlds and rolling local costmaps for DWA tests, benches and demos.

A :class:`World` is a lethal-cell mask on a grid. :meth:`World.local_costmap` cuts
the rolling window a costmap_2d local costmap would hold around the robot (its
origin snapped to whole cells, as ``updateOrigin`` does) and inflates it with
costmap_2d's formula (:func:`inflate`), so the DWA sees what it would see from the
obstacle and inflation layers with every cell observed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from navexec.nav_stack.costmap.grid import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Costmap2D,
)


def inflate(
    data: NDArray[np.uint8],
    resolution: float,
    inscribed_radius: float,
    inflation_radius: float,
    cost_scaling_factor: float,
) -> NDArray[np.uint8]:
    """costmap_2d's inflation of the LETHAL cells of ``data``: within
    ``ceil(inflation_radius/res)`` cells, 253 while the centre distance is at most
    the inscribed radius, else ``trunc(252·exp(−k·(d − inscribed)))``; each cell keeps
    the larger value, and unknown cells take only 253 or more."""
    lethal = data == LETHAL_OBSTACLE
    out = data.copy()
    if not lethal.any():
        return out
    d = cv2.distanceTransform(
        np.where(lethal, np.uint8(0), np.uint8(1)), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    ).astype(np.float64)
    reach = math.ceil(inflation_radius / resolution)
    dist = d * resolution
    cost = np.floor(252.0 * np.exp(-cost_scaling_factor * (dist - inscribed_radius)))
    cost = np.where(dist <= inscribed_radius, INSCRIBED_INFLATED_OBSTACLE, cost)
    cost = np.where(d > reach + 1e-9, 0, cost)
    cost = np.where(lethal, LETHAL_OBSTACLE, cost).astype(np.uint8)
    unknown = data == NO_INFORMATION
    new = np.maximum(out, cost)
    new[unknown] = np.where(cost[unknown] >= INSCRIBED_INFLATED_OBSTACLE, cost[unknown], 255)
    return new


@dataclass
class World:
    """Lethal cells ``(H, W)`` (row 0 at the bottom) with ``origin`` and ``resolution``."""

    lethal: NDArray[np.bool_]
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def add_box(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Mark every cell whose centre lies in the box as lethal."""
        res = self.resolution
        h, w = self.lethal.shape
        c0 = max(0, math.ceil((x0 - self.origin[0]) / res - 0.5))
        c1 = min(w, math.floor((x1 - self.origin[0]) / res - 0.5) + 1)
        r0 = max(0, math.ceil((y0 - self.origin[1]) / res - 0.5))
        r1 = min(h, math.floor((y1 - self.origin[1]) / res - 0.5) + 1)
        self.lethal[r0:r1, c0:c1] = True

    def local_costmap(
        self,
        centre: tuple[float, float],
        size_m: float = 4.0,
        inscribed_radius: float = 0.18,
        inflation_radius: float = 1.0,
        cost_scaling_factor: float = 6.0,
        frame_id: str = "odom",
    ) -> Costmap2D:
        """The rolling window of ``size_m`` centred on ``centre`` (cells off the world
        are unknown), inflated."""
        res = self.resolution
        n = round(size_m / res)
        ox = math.floor((centre[0] - size_m / 2.0) / res) * res
        oy = math.floor((centre[1] - size_m / 2.0) / res) * res
        c0 = round((ox - self.origin[0]) / res)
        r0 = round((oy - self.origin[1]) / res)
        data = np.full((n, n), NO_INFORMATION, dtype=np.uint8)
        h, w = self.lethal.shape
        sr0, sr1 = max(0, r0), min(h, r0 + n)
        sc0, sc1 = max(0, c0), min(w, c0 + n)
        if sr1 > sr0 and sc1 > sc0:
            win = self.lethal[sr0:sr1, sc0:sc1]
            data[sr0 - r0 : sr1 - r0, sc0 - c0 : sc1 - c0] = np.where(win, LETHAL_OBSTACLE, 0)
        data = inflate(data, res, inscribed_radius, inflation_radius, cost_scaling_factor)
        return Costmap2D(data, res, (ox, oy), frame_id)


def corridor_world(
    width: float = 0.95,
    length: float = 6.0,
    resolution: float = 0.025,
    margin: float = 3.0,
) -> World:
    """A straight corridor along +x, ``width`` between its walls' inner faces, from
    x = 0 to ``length``, open rooms of ``margin`` at both ends; centred on y = 0."""
    size_x = length + 2 * margin
    size_y = 2 * margin + width
    h = round(size_y / resolution)
    w = round(size_x / resolution)
    world = World(np.zeros((h, w), dtype=bool), resolution, (-margin, -size_y / 2.0))
    half = width / 2.0
    world.add_box(0.0, half, length, half + 0.1)
    world.add_box(0.0, -half - 0.1, length, -half)
    return world


def cluttered_world(
    seed: int = 0,
    size: float = 10.0,
    resolution: float = 0.025,
    boxes: int = 25,
    keep_clear: tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> World:
    """A square room with walls and ``boxes`` random boxes (0.1–0.5 m), none within
    ``keep_clear[2]`` of ``keep_clear[:2]``; seeded."""
    rng = np.random.default_rng(seed)
    n = round(size / resolution)
    world = World(np.zeros((n, n), dtype=bool), resolution, (-size / 2.0, -size / 2.0))
    half = size / 2.0
    for x0, y0, x1, y1 in (
        (-half, -half, half, -half + 0.1),
        (-half, half - 0.1, half, half),
        (-half, -half, -half + 0.1, half),
        (half - 0.1, -half, half, half),
    ):
        world.add_box(x0, y0, x1, y1)
    kx, ky, kr = keep_clear
    placed = 0
    while placed < boxes:
        w, h = rng.uniform(0.1, 0.5, size=2)
        x, y = rng.uniform(-half + 0.5, half - 0.5, size=2)
        if math.hypot(x - kx, y - ky) < kr + max(w, h):
            continue
        world.add_box(x - w / 2, y - h / 2, x + w / 2, y + h / 2)
        placed += 1
    return world
