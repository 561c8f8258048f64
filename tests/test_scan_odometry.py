"""Wheel odometry checked against consecutive scans (nav_stack.scan_odometry)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from navexec.hardware.logs import read_log
from navexec.nav_stack.geometry import Pose2D, compose_arrays, inverse_arrays
from navexec.nav_stack.scan_odometry import ScanOdometryParams, checked_odometry
from navexec.nav_stack.slam.noise import chain, relative_motions

DATA = Path(__file__).parent / "data"
FR079 = DATA / "radish" / "freiburg-079-corrected-first300.log.gz"


def test_params_are_checked():
    with pytest.raises(ValueError, match="window_xy"):
        ScanOdometryParams(window_xy=0.0)
    with pytest.raises(ValueError, match="min_hits"):
        ScanOdometryParams(min_hits=1.5)


def test_odometry_that_counts_forward_while_reversing_is_corrected_by_the_scans():
    """As freiburg-079's wheels do: for 20 scans the odometry says forward by as much as
    the robot really went (its corrected poses, scans 0.1 m apart)."""
    log = read_log(FR079)
    truth_steps = relative_motions(log.truth)
    bad = truth_steps.copy()
    bad[100:120, 0] = -bad[100:120, 0]  # the sign of the translation lost
    bad[100:120, 1] = -bad[100:120, 1]
    wheels = chain(log.truth[0], bad)
    fixed, so = checked_odometry(log.scans, wheels, log.mount)
    assert so.steps == len(log) - 1
    err_wheels = np.hypot(*(relative_motions(wheels)[:, :2] - truth_steps[:, :2]).T)
    err_fixed = np.hypot(*(relative_motions(fixed)[:, :2] - truth_steps[:, :2]).T)
    moving = np.hypot(*truth_steps[100:120, :2].T) > 0.05
    assert moving.sum() >= 5
    # Where the wheels were wrong, the scans' motion is taken (the corrected poses
    # themselves are good to a centimetre or two a step)...
    assert np.all(err_fixed[100:120][moving] < 0.07)
    assert np.median(err_fixed[100:120][moving]) < 0.02
    assert err_wheels[100:120][moving].min() > 0.1
    # ...and where they were right it changes little.
    ok = np.r_[0:100, 120:len(err_fixed)]
    assert np.median(err_fixed[ok]) < 0.01
    # Seen from its first pose the corrected drive ends near the truth, the wheels' not.
    end = lambda p: Pose2D(*compose_arrays(inverse_arrays(p[:1]), p[-1:])[0])  # noqa: E731
    assert end(fixed).distance_to(end(log.truth)) < 0.3
    assert end(wheels).distance_to(end(log.truth)) > 1.0


def test_steps_too_long_to_match_are_left_to_the_wheels():
    """Keyframes a metre apart: one match is as good as another along a corridor."""
    log = read_log(FR079).subset(slice(0, 300, 10))  # about 1 m between scans
    steps = relative_motions(log.truth)
    assert np.median(np.hypot(*steps[:, :2].T)) > ScanOdometryParams().max_step_xy
    wheels = chain(log.truth[0], steps * np.array([1.2, 1.0, 1.0]))  # 20 % long
    fixed, checker = checked_odometry(log.scans, wheels, log.mount)
    assert checker.replaced == 0
    long_steps = np.hypot(*steps[:, :2].T) * 1.2 > ScanOdometryParams().max_step_xy
    np.testing.assert_allclose(relative_motions(fixed)[long_steps],
                               relative_motions(wheels)[long_steps], atol=1e-9)
