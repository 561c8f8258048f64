"""Differential-drive kinematics, the PLC odometry and encoder quantisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from navexec.nav_stack.errors import InputError
from navexec.nav_stack.kinematics import (
    CALIBRATED_WHEEL_BASE,
    INCREMENTS_PER_REV,
    NOMINAL_WHEEL_DIAMETER,
    PLC_SCALING_FACTOR,
    Encoder,
    arc_pose,
    body_twist,
    diameter_from_scaling_factor,
    distance_to_increments,
    increments_to_distance,
    integrate_odometry,
    odometry_step,
    reported_velocities,
    scaling_factor_from_diameter,
    wheel_speeds,
)

B = CALIBRATED_WHEEL_BASE
DT = 0.01  # the PLC cycle

speeds = st.floats(-3.0, 3.0, allow_nan=False)
rates = st.floats(-6.0, 6.0, allow_nan=False)
bases = st.floats(0.1, 2.0)


def _loop_reference(d_r, d_l, wheel_base, start):
    """The PLC's formulas verbatim, one cycle at a time (independent of the module)."""
    x, y, th = start
    out = [(x, y, th)]
    for dr, dl in zip(d_r, d_l, strict=True):
        ds = (dr + dl) / 2
        dth = (dr - dl) / wheel_base
        th_new = th + dth
        d = ds if dth == 0 else 2 * (ds / dth) * math.sin(dth / 2)
        th_avg = (th + th_new) / 2
        x, y, th = x + d * math.cos(th_avg), y + d * math.sin(th_avg), th_new
        out.append((x, y, th))
    return np.array(out)


def _constant_twist_wheels(v, w, n, dt=DT, wheel_base=B):
    v_r, v_l = wheel_speeds(v, w, wheel_base)
    return np.full(n, v_r * dt), np.full(n, v_l * dt)


# --- kinematics -------------------------------------------------------------------------


def test_wheel_speeds_worked_example():
    # v = 1 m/s, ω = 2 rad/s, B = 0.5 m: the right wheel is 0.5 m/s faster than v.
    v_r, v_l = wheel_speeds(1.0, 2.0, 0.5)
    assert v_r == pytest.approx(1.5)
    assert v_l == pytest.approx(0.5)


@given(v=speeds, w=rates, wheel_base=bases)
def test_forward_inverts_inverse_kinematics(v, w, wheel_base):
    v_r, v_l = wheel_speeds(v, w, wheel_base)
    v2, w2 = body_twist(v_r, v_l, wheel_base)
    scale = abs(v) + abs(w) * wheel_base + 1.0
    assert v2 == pytest.approx(v, abs=1e-12 * scale)
    assert w2 == pytest.approx(w, abs=1e-12 * scale / wheel_base)


@given(v_r=speeds, v_l=speeds, wheel_base=bases)
def test_inverse_inverts_forward_kinematics(v_r, v_l, wheel_base):
    v, w = body_twist(v_r, v_l, wheel_base)
    v_r2, v_l2 = wheel_speeds(v, w, wheel_base)
    assert v_r2 == pytest.approx(v_r, abs=1e-12)
    assert v_l2 == pytest.approx(v_l, abs=1e-12)


def test_kinematics_vectorised():
    v = np.array([0.0, 0.5, -0.3])
    w = np.array([1.0, 0.0, 0.2])
    v_r, v_l = wheel_speeds(v, w, B)
    assert np.allclose(v_r, v + w * B / 2)
    assert np.allclose(v_l, v - w * B / 2)
    v2, w2 = body_twist(v_r, v_l, B)
    assert np.allclose(v2, v) and np.allclose(w2, w)


def test_reported_velocities():
    # Heading 90°: all forward speed shows up in Vyy.
    vxx, vyy, vthth = reported_velocities(0.6, 0.4, math.pi / 2, 0.5)
    assert vxx == pytest.approx(0.0, abs=1e-15)
    assert vyy == pytest.approx(0.5)
    assert vthth == pytest.approx(0.4)
    vxx, vyy, _ = reported_velocities(np.array([1.0, 1.0]), np.array([1.0, 1.0]),
                                      np.array([0.0, math.pi]), 0.5)
    assert np.allclose(vxx, [1.0, -1.0]) and np.allclose(vyy, [0.0, 0.0], atol=1e-15)


# --- odometry ---------------------------------------------------------------------------


def test_integrated_odometry_matches_closed_form_arc():
    """1000 cycles of constant curvature land on the exact arc (8 rad: over a turn)."""
    v, w, n = 0.5, 0.8, 1000
    d_r, d_l = _constant_twist_wheels(v, w, n)
    start = (1.0, -2.0, 0.3)
    poses = integrate_odometry(d_r, d_l, B, start)
    assert poses.shape == (n + 1, 3)
    expected = arc_pose(v, w, DT * np.arange(n + 1), start)
    assert np.max(np.abs(poses[:, :2] - expected[:, :2])) < 1e-9
    assert np.max(np.abs(poses[:, 2] - expected[:, 2])) < 1e-9
    # The heading is integrated continuously, not wrapped.
    assert poses[-1, 2] == pytest.approx(0.3 + 8.0)


@given(v=speeds, w=rates, wheel_base=bases)
def test_integrated_odometry_matches_arc_for_any_twist(v, w, wheel_base):
    n = 200
    d_r, d_l = _constant_twist_wheels(v, w, n, wheel_base=wheel_base)
    end = integrate_odometry(d_r, d_l, wheel_base)[-1]
    assert np.allclose(end, arc_pose(v, w, n * DT), rtol=0.0, atol=1e-9)


def test_arc_pose_worked_examples():
    # Half a circle of radius 1 m from the origin, facing +x: ends at (0, 2), facing −x.
    x, y, th = arc_pose(1.0, 1.0, math.pi)
    assert (x, y, th) == pytest.approx((0.0, 2.0, math.pi), abs=1e-12)
    # Straight line along 45°.
    x, y, th = arc_pose(2.0, 0.0, 1.5, (1.0, 1.0, math.pi / 4))
    assert (x, y, th) == pytest.approx((1.0 + 3 / math.sqrt(2), 1.0 + 3 / math.sqrt(2),
                                        math.pi / 4))
    assert arc_pose(1.0, 0.5, np.zeros((2, 3))).shape == (2, 3, 3)


def test_straight_line():
    n = 500
    d = np.full(n, 0.004)
    poses = integrate_odometry(d, d, B, (0.0, 0.0, math.pi / 6))
    assert np.all(poses[:, 2] == math.pi / 6)
    assert poses[-1, 0] == pytest.approx(2.0 * math.cos(math.pi / 6), abs=1e-12)
    assert poses[-1, 1] == pytest.approx(2.0 * math.sin(math.pi / 6), abs=1e-12)
    assert odometry_step((0.0, 0.0, 0.0), 0.01, 0.01, B) == (0.01, 0.0, 0.0)


def test_pure_rotation_stays_in_place():
    n = 1000
    d = 0.002
    poses = integrate_odometry(np.full(n, d), np.full(n, -d), B, (0.5, 0.25, 0.0))
    assert np.all(poses[:, 0] == 0.5) and np.all(poses[:, 1] == 0.25)
    assert poses[-1, 2] == pytest.approx(n * 2 * d / B)
    x, y, th = odometry_step((0.5, 0.25, 1.0), -d, d, B)
    assert (x, y) == (0.5, 0.25) and th == pytest.approx(1.0 - 2 * d / B)


def test_tiny_rotation_has_no_nan_and_no_precision_loss():
    for target in (1e-12, -1e-12, 1e-300, 5e-4, 2e-3):
        d_r = 0.01 + target * B / 2
        d_l = 0.01 - target * B / 2
        x, y, th = odometry_step((0.0, 0.0, 0.0), d_r, d_l, B)
        assert all(math.isfinite(c) for c in (x, y, th))
        # The δθ the wheel distances really encode (1e-300 is lost in 0.01 + 1e-300).
        dth = (d_r - d_l) / B
        assert th == dth
        # Exact arc: chord 2·(δs/δθ)·sin(δθ/2) along the mean heading δθ/2.
        ds = (d_r + d_l) / 2
        chord = ds if dth == 0 else 2 * (ds / dth) * math.sin(dth / 2)
        assert x == pytest.approx(chord * math.cos(dth / 2), rel=1e-15)
        assert y == pytest.approx(chord * math.sin(dth / 2), rel=1e-14, abs=0.0)
        assert (y == 0.0) == (dth == 0.0)
        poses = integrate_odometry(np.array([d_r, d_r]), np.array([d_l, d_l]), B)
        assert np.all(np.isfinite(poses))


def test_vectorised_integration_equals_step_by_step_loop():
    rng = np.random.default_rng(7)
    n = 2000
    d_r = rng.normal(0.004, 0.003, n)
    d_l = rng.normal(0.004, 0.003, n)
    d_l[::10] = d_r[::10]  # some exactly straight cycles
    start = (2.0, 3.0, -1.0)
    poses = integrate_odometry(d_r, d_l, B, start)
    assert np.allclose(poses, _loop_reference(d_r, d_l, B, start), rtol=0.0, atol=1e-12)
    pose = start
    stepped = [pose]
    for dr, dl in zip(d_r, d_l, strict=True):
        pose = odometry_step(pose, dr, dl, B)
        stepped.append(pose)
    assert np.allclose(poses, np.array(stepped), rtol=0.0, atol=1e-12)


def test_wrap_option_keeps_positions_and_wraps_heading():
    n = 1000
    d_r, d_l = _constant_twist_wheels(0.3, 1.2, n)  # 12 rad
    raw = integrate_odometry(d_r, d_l, B)
    wrapped = integrate_odometry(d_r, d_l, B, wrap=True)
    assert np.array_equal(raw[:, :2], wrapped[:, :2])
    assert np.all((wrapped[:, 2] >= -math.pi) & (wrapped[:, 2] < math.pi))
    assert np.allclose(np.cos(raw[:, 2]), np.cos(wrapped[:, 2]))
    assert np.allclose(np.sin(raw[:, 2]), np.sin(wrapped[:, 2]))
    # Stepping with wrapped headings across ±π gives the same positions.
    pose = (0.0, 0.0, 0.0)
    for dr, dl in zip(d_r, d_l, strict=True):
        pose = odometry_step(pose, dr, dl, B, wrap=True)
        assert -math.pi <= pose[2] < math.pi
    assert np.allclose(pose, wrapped[-1], atol=1e-9)
    assert np.allclose(arc_pose(0.3, 1.2, n * DT, wrap=True), wrapped[-1], atol=1e-9)


def test_integrate_rejects_bad_arguments():
    with pytest.raises(InputError, match="d_r and d_l"):
        integrate_odometry(np.zeros(3), np.zeros(4), B)
    with pytest.raises(InputError, match="wheel_base"):
        integrate_odometry(np.zeros(3), np.zeros(3), 0.0)
    assert integrate_odometry([], [], B, (1.0, 2.0, 3.0)).tolist() == [[1.0, 2.0, 3.0]]


# --- encoders ---------------------------------------------------------------------------


def test_scaling_factor_and_diameter():
    sf = scaling_factor_from_diameter(NOMINAL_WHEEL_DIAMETER)
    # The PLC's 0.015340 mm per increment is π·100 mm / 20480, rounded.
    assert sf == pytest.approx(PLC_SCALING_FACTOR, rel=2e-5)
    assert diameter_from_scaling_factor(sf) == pytest.approx(NOMINAL_WHEEL_DIAMETER, rel=1e-15)
    assert math.pi * NOMINAL_WHEEL_DIAMETER / PLC_SCALING_FACTOR == pytest.approx(
        INCREMENTS_PER_REV, abs=0.5)
    # One wheel revolution is π·D of travel.
    assert increments_to_distance(INCREMENTS_PER_REV, sf) == pytest.approx(math.pi * 0.1)


def test_increments_round_trip():
    sf = PLC_SCALING_FACTOR
    inc = np.array([0, 1, -1, 7, 123456, -98765])
    assert np.array_equal(distance_to_increments(increments_to_distance(inc, sf), sf), inc)
    assert distance_to_increments(increments_to_distance(5, sf), sf) == 5
    assert distance_to_increments(0.4 * sf, sf) == 0
    assert distance_to_increments(-2.6 * sf, sf) == -3


def test_quantisation_does_not_drift():
    sf = PLC_SCALING_FACTOR
    n = 100_000
    step = 0.37 * sf  # less than half an increment per cycle
    inc = distance_to_increments(np.full(n, step), sf)
    assert inc.dtype.kind == "i"
    assert set(np.unique(inc)) <= {0, 1}
    travelled = np.cumsum(inc) * sf
    truth = np.arange(1, n + 1) * step
    assert np.max(np.abs(travelled - truth)) <= 0.5 * sf * (1 + 1e-6)
    assert int(inc.sum()) == round(n * 0.37)


def test_stateful_encoder_matches_vectorised_quantisation():
    sf = PLC_SCALING_FACTOR
    rng = np.random.default_rng(3)
    dist = rng.normal(0.003, 0.004, 5000)  # forwards and backwards
    enc = Encoder(sf)
    stepped = np.array([enc.step(float(d)) for d in dist])
    assert np.array_equal(stepped, distance_to_increments(dist, sf))
    assert enc.count == int(stepped.sum())
    assert abs(enc.distance - dist.sum()) <= 0.5 * sf * (1 + 1e-6)


def test_encoder_odometry_pipeline_tracks_true_arc():
    """Quantised encoders feeding the odometry stay within a few increments of the arc."""
    sf = PLC_SCALING_FACTOR
    v, w, n = 0.4, 0.3, 1000
    d_r, d_l = _constant_twist_wheels(v, w, n)
    meas_r = increments_to_distance(distance_to_increments(d_r, sf), sf)
    meas_l = increments_to_distance(distance_to_increments(d_l, sf), sf)
    end = integrate_odometry(meas_r, meas_l, B)[-1]
    true_end = arc_pose(v, w, n * DT)
    assert np.hypot(*(end[:2] - true_end[:2])) < 20 * sf
    assert abs(end[2] - true_end[2]) < 2 * sf / B


def test_encoder_rejects_bad_scaling_factor():
    for bad in (0.0, -1e-5, math.nan, math.inf):
        with pytest.raises(InputError, match="scaling_factor"):
            Encoder(bad)
        with pytest.raises(InputError, match="scaling_factor"):
            distance_to_increments(0.1, bad)
