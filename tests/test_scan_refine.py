"""Pose refinement against the map: millimetres from a few noisy LD06 scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navexec import missions
from navexec.hardware.lidar.assembler import REFERENCE_MOUNT
from navexec.hardware.sim.lidar_twin import LidarTwin
from navexec.hardware.sim.world import load_world
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.scan_refine import SignedDistanceField, refine_pose

WORLD = load_world(missions.path("worlds", "lab", "lab.yaml"))
SDF = SignedDistanceField(WORLD.grid)


def points_at(truth: Pose2D, scans: int, seed: int) -> np.ndarray:
    twin = LidarTwin(WORLD, REFERENCE_MOUNT, seed=seed, noise_std=0.045)
    pts = [twin.scan_at(0.1 * (k + 1), truth).to_base_link(REFERENCE_MOUNT)
           for k in range(scans)]
    return np.vstack(pts)


def test_the_field_is_zero_on_the_walls_and_signed() -> None:
    # the passage's south wall surface is y = 2.05 (x 6.0 .. 7.5)
    s, _, gy = SDF.sample(np.array([[6.7, 2.05], [6.7, 2.15], [6.7, 1.99]]))
    assert s[0] == pytest.approx(0.0, abs=1e-9)
    assert s[1] == pytest.approx(0.10, abs=1e-9) and s[2] < 0.0 and gy[1] > 0.0


@pytest.mark.parametrize("truth", [Pose2D(9.3, 2.55, 0.0), Pose2D(10.6, 7.0, math.pi),
                                   Pose2D(4.6, 2.55, 0.0), Pose2D(1.5, 1.5, 0.0)])
def test_five_scans_fix_the_pose_to_millimetres(truth: Pose2D) -> None:
    pts = points_at(truth, 5, seed=3)
    start = Pose2D(truth.x + 0.04, truth.y - 0.03, truth.theta + 0.04)  # AMCL-sized error
    res = refine_pose(SDF, pts, start)
    err = res.pose.between(truth)
    assert res.ok, res
    assert math.hypot(err.x, err.y) < 0.01 and abs(err.theta) < 0.005


def test_too_few_points_or_nothing_near_a_wall_is_not_ok() -> None:
    assert not refine_pose(SDF, np.zeros((3, 2)), Pose2D(5.0, 5.0, 0.0)).ok
    far = np.random.default_rng(0).uniform(-0.05, 0.05, (100, 2))  # all at the robot
    assert not refine_pose(SDF, far, Pose2D(5.0, 5.0, 0.0)).ok
