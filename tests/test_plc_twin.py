"""The PLC twin: GVL access, watchdog, hand-shake, e-stop, exact ramps, odometry, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import fresnel

from navexec.hardware.plc.symbols import READ_SYMBOLS, SYMBOLS, WRITE_SYMBOLS, Symbol
from navexec.hardware.plc.twin import PlcTwin, WheelErrors
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.kinematics import CALIBRATED_WHEEL_BASE, PLC_SCALING_FACTOR, arc_pose

B = CALIBRATED_WHEEL_BASE
SF = PLC_SCALING_FACTOR
A = 0.5  # default wheel acceleration [m/s²]
DT = 0.01


class Host:
    """The navigation computer's side: a sum write every ``period`` cycles.

    Each write flips ``ros_coms`` (when ``heartbeat``), so a rising edge reaches the
    PLC every second write: with the default 20 Hz writes, one edge every 100 ms.
    """

    def __init__(self, twin: PlcTwin, period: int = 5) -> None:
        self.twin = twin
        self.period = period
        self.i = 0
        self.coms = bool(twin.read("GVL.ros_coms"))
        self.last_edge_cycle: int | None = None

    def step(self, vx_mm: float, vth: float, heartbeat: bool = True) -> None:
        if self.i % self.period == 0:
            if heartbeat:
                self.coms = not self.coms
                if self.coms:
                    self.last_edge_cycle = self.twin.cycles
            self.twin.write_many({"GVL.Vx": vx_mm, "GVL.Vth": vth, "GVL.ros_coms": self.coms})
        self.twin.cycle()
        self.i += 1

    def drive(self, seconds: float, vx_mm: float, vth: float, heartbeat: bool = True) -> None:
        for _ in range(round(seconds / DT)):
            self.step(vx_mm, vth, heartbeat)


def handshake(twin: PlcTwin) -> int:
    """Set ros_start and cycle until ros_ready; returns the cycles it took."""
    twin.write("GVL.ros_start", True)
    for n in range(1, 1000):
        twin.cycle()
        if twin.read("GVL.ros_ready"):
            return n
    raise AssertionError("ros_ready never came")


def ready_twin(**kwargs) -> tuple[PlcTwin, Host]:
    twin = PlcTwin(**kwargs)
    handshake(twin)
    return twin, Host(twin)


def pose_tuple(p: Pose2D) -> tuple[float, float, float]:
    return (p.x, p.y, p.theta)


# --- symbols ----------------------------------------------------------------------------


def test_symbol_table_matches_the_plc_interface():
    expected = {
        "GVL.Vx": ("LREAL", "to_plc", "mm/s"),
        "GVL.Vth": ("LREAL", "to_plc", "rad/s"),
        "GVL.ros_start": ("BOOL", "to_plc", ""),
        "GVL.ros_coms": ("BOOL", "to_plc", ""),
        "GVL.ros_ready": ("BOOL", "from_plc", ""),
        "GVL.x": ("LREAL", "from_plc", "mm"),
        "GVL.y": ("LREAL", "from_plc", "mm"),
        "GVL.th": ("LREAL", "from_plc", "rad"),
        "GVL.Vxx": ("LREAL", "from_plc", "mm/s"),
        "GVL.Vyy": ("LREAL", "from_plc", "mm/s"),
        "GVL.Vthth": ("LREAL", "from_plc", "rad/s"),
        "GVL.B": ("LREAL", "constant", "mm"),
    }
    required = {n: (s.plc_type, s.direction, s.unit) for n, s in SYMBOLS.items()
                if not s.optional}
    assert required == expected
    # read only when the profile names it (plc.reset_button_symbol)
    assert [n for n, s in SYMBOLS.items() if s.optional] == ["GVL.estop_reset"]
    assert all(s.name == n and s.meaning for n, s in SYMBOLS.items())
    assert all(SYMBOLS[n].direction == "to_plc" for n in WRITE_SYMBOLS)
    assert all(SYMBOLS[n].direction == "from_plc" for n in READ_SYMBOLS)
    assert "GVL.ros_start" not in WRITE_SYMBOLS  # written at hand-shake and stop only
    assert set(READ_SYMBOLS) == {n for n, s in SYMBOLS.items()
                                 if s.direction == "from_plc" and not s.optional}
    with pytest.raises(ValueError, match="plc_type"):
        Symbol("GVL.z", "REAL", "to_plc", "", "")  # type: ignore[arg-type]


# --- GVL access -------------------------------------------------------------------------


def test_gvl_starts_at_rest_with_B_in_mm():
    twin = PlcTwin(wheel_base=0.55)
    assert twin.read("GVL.B") == pytest.approx(550.0)
    assert twin.read_many(READ_SYMBOLS) == [0.0] * 6 + [False]
    assert not twin.watchdog_ok and not twin.powered


def test_write_checks_names_types_and_direction():
    twin = PlcTwin()
    with pytest.raises(KeyError, match=r"GVL\.Vz.*GVL\.Vx"):
        twin.write("GVL.Vz", 1.0)
    with pytest.raises(KeyError, match=r"GVL\.nope"):
        twin.read("GVL.nope")
    with pytest.raises(PermissionError, match=r"GVL\.ros_ready"):
        twin.write("GVL.ros_ready", True)
    with pytest.raises(PermissionError, match=r"GVL\.B"):
        twin.write("GVL.B", 500.0)
    with pytest.raises(TypeError, match=r"GVL\.Vx"):
        twin.write("GVL.Vx", True)
    with pytest.raises(TypeError, match=r"GVL\.Vx"):
        twin.write("GVL.Vx", "300")
    with pytest.raises(TypeError, match=r"GVL\.ros_coms"):
        twin.write("GVL.ros_coms", 2)
    with pytest.raises(TypeError, match=r"GVL\.ros_start"):
        twin.write("GVL.ros_start", 1.0)
    twin.write("GVL.Vx", 250)
    twin.write("GVL.ros_coms", 1)
    twin.write("GVL.Vth", np.float32(0.25))
    assert twin.read_many(["GVL.ros_coms", "GVL.Vx", "GVL.Vth"]) == [True, 250.0, 0.25]
    assert isinstance(twin.read("GVL.Vx"), float) and isinstance(twin.read("GVL.ros_coms"), bool)
    twin.write("GVL.x", 12.5, force=True)
    assert twin.read("GVL.x") == 12.5


def test_write_many_writes_nothing_when_one_value_is_bad():
    twin = PlcTwin()
    with pytest.raises(TypeError):
        twin.write_many({"GVL.Vx": 100.0, "GVL.ros_coms": "yes"})
    assert twin.read("GVL.Vx") == 0.0


def test_bad_configuration_is_rejected_by_name():
    with pytest.raises(ValueError, match="wheel_acc"):
        PlcTwin(wheel_acc=1.5)
    with pytest.raises(ValueError, match="wheel_max_vel"):
        PlcTwin(wheel_max_vel=0.0)
    with pytest.raises(ValueError, match="slip_std"):
        WheelErrors(slip_std=-0.1)
    with pytest.raises(ValueError, match="right_diameter_scale"):
        WheelErrors(right_diameter_scale=float("nan"))


def test_run_rounds_to_whole_cycles():
    twin = PlcTwin()
    twin.run(0.104)
    assert twin.cycles == 10
    assert twin.time == pytest.approx(0.1)
    twin.run(0.004)
    assert twin.cycles == 10


# --- acceptance: straight line and arc ------------------------------------------------


def test_straight_command_travels_v_T_less_the_ramp():
    """(0.3 m/s, 0) for 10 s: v·T − v²/(2a) = 3.0 − 0.09 m, the ramp taking 0.6 s."""
    twin, host = ready_twin()
    host.drive(10.0, 300.0, 0.0)
    expected = 0.3 * 10.0 - 0.3**2 / (2 * A)
    true = twin.true_pose
    assert true.x == pytest.approx(expected, abs=1e-9)
    assert true.y == 0.0 and true.theta == 0.0
    odom = twin.odometry
    assert abs(odom.x - expected) <= 0.5 * SF + 1e-9  # the encoders' half increment
    assert odom.y == 0.0 and odom.theta == 0.0
    assert twin.read("GVL.Vxx") == pytest.approx(300.0)
    assert twin.read("GVL.Vthth") == 0.0
    assert twin.wheel_speeds == (pytest.approx(0.3), pytest.approx(0.3))


def _arc_closed_form(v, w, T, a=A, b=B):
    """End pose of a (v, ω) command from standstill, each wheel ramping at ``a``.

    With both wheel targets positive and V_L < V_R, the left wheel arrives first:
    1. 0 ≤ t ≤ t_L = V_L/a: both wheels at a·t, a straight line of length a·t_L²/2;
    2. τ = t − t_L in [0, τ₂ = (V_R − V_L)/a]: v_L = V_L, v_R = V_L + a·τ, so
       ω = a·τ/B, θ = c·τ² with c = a/(2B), v = V_L + a·τ/2, and
       x = ∫ v cos θ dτ = V_L·√(π/2c)·C(τ√(2c/π)) + (B/2)·sin(cτ²),
       y = ∫ v sin θ dτ = V_L·√(π/2c)·S(τ√(2c/π)) + (B/2)·(1 − cos(cτ²))
       with the Fresnel integrals S, C;
    3. the rest is the constant arc (v, ω) for T − t_R (arc_pose).
    """
    v_r, v_l = v + w * b / 2, v - w * b / 2
    assert 0 < v_l < v_r
    t_l, t_r = v_l / a, v_r / a
    x1 = 0.5 * a * t_l**2
    c = a / (2 * b)
    tau2 = t_r - t_l
    k = math.sqrt(math.pi / (2 * c))
    s_f, c_f = fresnel(tau2 / k)
    x2 = v_l * k * c_f + 0.5 * b * math.sin(c * tau2**2)
    y2 = v_l * k * s_f + 0.5 * b * (1 - math.cos(c * tau2**2))
    th2 = c * tau2**2
    # the test checks its own maths: phase 2 by numerical quadrature
    vel = lambda tau: v_l + 0.5 * a * tau  # noqa: E731
    assert x2 == pytest.approx(quad(lambda t: vel(t) * math.cos(c * t * t), 0, tau2)[0], 1e-12)
    assert y2 == pytest.approx(quad(lambda t: vel(t) * math.sin(c * t * t), 0, tau2)[0], 1e-12)
    return arc_pose(v, w, T - t_r, start=(x1 + x2, y2, th2))


def test_arc_command_ends_where_the_closed_form_says():
    v, w, T = 0.2, 0.3, 8.0
    twin, host = ready_twin()
    host.drive(T, v * 1000.0, w)
    x, y, th = _arc_closed_form(v, w, T)
    true = twin.true_pose
    # the per-cycle arc is exact while the wheel-speed ratio is constant; in the ramps
    # the curvature changes within a cycle and the chord's direction is off by about
    # (a/B)·dt²/12: a fraction of a micrometre in all
    assert math.hypot(true.x - x, true.y - y) < 5e-6
    assert true.theta == pytest.approx(th, abs=1e-8)
    odom = twin.odometry
    assert math.hypot(odom.x - x, odom.y - y) < 1e-3
    assert odom.theta == pytest.approx(th, abs=2 * SF / B)
    assert twin.read("GVL.Vthth") == pytest.approx(w)
    assert math.hypot(twin.read("GVL.Vxx"), twin.read("GVL.Vyy")) == pytest.approx(v * 1000.0)
    assert math.atan2(twin.read("GVL.Vyy"), twin.read("GVL.Vxx")) == pytest.approx(
        math.remainder(odom.theta, 2 * math.pi)
    )


# --- watchdog ---------------------------------------------------------------------------


def test_without_heartbeat_the_command_is_forced_to_zero():
    twin, host = ready_twin()
    host.drive(2.0, 300.0, 0.2, heartbeat=False)
    assert twin.true_pose == Pose2D() and twin.odometry == Pose2D()
    assert twin.read("GVL.Vx") == 0.0 and twin.read("GVL.Vth") == 0.0
    assert not twin.watchdog_ok


def test_holding_ros_coms_true_is_not_a_heartbeat():
    twin, host = ready_twin()
    twin.write("GVL.ros_coms", True)  # one edge, then a constant level
    host.coms = True
    host.drive(2.0, 300.0, 0.0, heartbeat=False)
    assert twin.wheel_speeds == (0.0, 0.0)
    assert 0.0 < twin.true_pose.x < 0.02  # moved only while the one edge's timer ran


def test_a_pulse_between_two_cycles_is_never_seen():
    """Setting ros_coms true then false before the PLC samples it makes no edge."""
    twin, _ = ready_twin()
    for _ in range(200):
        twin.write_many({"GVL.Vx": 300.0, "GVL.Vth": 0.0, "GVL.ros_coms": True})
        twin.write("GVL.ros_coms", False)
        twin.cycle()
    assert twin.true_pose == Pose2D()


def test_edges_every_100_ms_keep_it_moving():
    twin, host = ready_twin()
    oks = []
    for _ in range(300):
        host.step(300.0, 0.0)
        oks.append(twin.watchdog_ok)
    assert all(oks)
    assert twin.read("GVL.Vx") == 300.0
    assert twin.wheel_speeds == (pytest.approx(0.3), pytest.approx(0.3))


def test_losing_the_heartbeat_stops_within_150_ms_at_wheel_acc():
    twin, host = ready_twin()
    host.drive(2.0, 300.0, 0.0)  # at cruise speed
    last_edge = host.last_edge_cycle
    forced_at = x_forced = None
    speeds = []
    for _ in range(200):  # the host still writes 300 mm/s, but the heartbeat is gone
        x_before, cycle = twin.true_pose.x, twin.cycles
        host.step(300.0, 0.0, heartbeat=False)
        if forced_at is None and twin.read("GVL.Vx") == 0.0:
            forced_at, x_forced = cycle, x_before
        if forced_at is not None:
            speeds.append(twin.wheel_speeds[0])
    assert forced_at is not None
    # zero by the end of the cycle 150 ms after the edge's, counting the cycle it came in
    assert 0.15 - DT < (forced_at - last_edge + 1) * DT <= 0.15 + 1e-9
    # the wheels halt at the default deceleration: 0.3 m/s − a·t, 0.6 s, v²/(2a) = 9 cm
    expected = np.maximum(0.3 - A * DT * np.arange(1, len(speeds) + 1), 0.0)
    np.testing.assert_allclose(speeds, expected, atol=1e-12)
    assert twin.true_pose.x - x_forced == pytest.approx(0.3**2 / (2 * A), abs=1e-9)
    assert twin.read("GVL.Vxx") == 0.0


# --- hand-shake, stop and e-stop ------------------------------------------------------


@pytest.mark.parametrize(("ready_delay", "cycles"), [(0.05, 5), (0.2, 20), (0.0, 1)])
def test_hand_shake_takes_ready_delay_and_nothing_moves_meanwhile(ready_delay, cycles):
    twin = PlcTwin(ready_delay=ready_delay)
    host = Host(twin)
    host.drive(1.0, 300.0, 0.0)  # commands and heartbeat, but no ros_start
    assert twin.true_pose == Pose2D() and not twin.powered
    twin.write("GVL.x", 1234.0, force=True)  # the odometry must be zeroed
    twin.write("GVL.ros_start", True)
    readiness = []
    for _ in range(cycles):
        host.step(300.0, 0.0)
        readiness.append(twin.read("GVL.ros_ready"))
        if not readiness[-1]:
            assert twin.true_pose == Pose2D() and twin.read("GVL.x") == 0.0
    assert readiness == [False] * (cycles - 1) + [True]
    assert twin.powered
    host.drive(1.0, 300.0, 0.0)
    assert twin.true_pose.x > 0.1


def test_ros_start_false_unpowers_and_halts_but_keeps_the_odometry():
    twin, host = ready_twin()
    host.drive(2.0, 300.0, 0.0)
    odom, encoders = twin.odometry, twin.encoder_counts
    twin.write("GVL.ros_start", False)
    host.step(300.0, 0.0)
    assert not twin.read("GVL.ros_ready") and not twin.powered
    assert twin.wheel_speeds == (0.0, 0.0) and twin.read("GVL.Vxx") == 0.0
    stopped = twin.true_pose
    host.drive(1.0, 300.0, 0.0)
    assert twin.true_pose == stopped
    assert twin.odometry == odom and twin.encoder_counts == encoders
    # a new hand-shake latches the encoders and starts the odometry from zero (a stale
    # command with a live heartbeat would start moving in the very cycle ros_ready rises)
    twin.write("GVL.Vx", 0.0)
    handshake(twin)
    assert twin.odometry == Pose2D() and twin.encoder_counts == (0, 0)
    host.drive(1.0, 300.0, 0.0)
    assert twin.odometry.x == pytest.approx(twin.true_pose.x - stopped.x, abs=SF)


def test_emergency_stop_resets_and_waits_for_a_new_ros_start():
    twin, host = ready_twin()
    host.drive(3.0, 200.0, 0.2)
    twin.press_estop()
    host.step(200.0, 0.2)
    assert twin.estop_pressed
    assert not twin.read("GVL.ros_start") and not twin.read("GVL.ros_ready")
    assert twin.read_many(["GVL.x", "GVL.y", "GVL.th", "GVL.Vxx", "GVL.Vyy", "GVL.Vthth"]) == [
        0.0
    ] * 6
    assert twin.wheel_speeds == (0.0, 0.0)
    held = twin.true_pose
    for _ in range(100):  # commands, heartbeat and even ros_start: nothing moves
        twin.write("GVL.ros_start", True)
        host.step(200.0, 0.2)
        assert not twin.read("GVL.ros_start")
    assert twin.true_pose == held and twin.odometry == Pose2D()
    twin.release_estop()
    host.drive(1.0, 200.0, 0.2)
    assert twin.true_pose == held and not twin.read("GVL.ros_ready")
    n = handshake(twin)
    assert n == 5
    host.drive(1.0, 200.0, 0.2)
    assert twin.true_pose.distance_to(held) > 0.05
    assert twin.odometry.x > 0.05


# --- velocity program -----------------------------------------------------------------


@pytest.mark.parametrize(("v", "w"), [(0.45, 0.7), (-0.4, 1.0), (0.0, 3.0), (0.8, 0.0)])
def test_saturation_scales_both_wheels_and_keeps_the_curvature(v, w):
    twin, host = ready_twin()
    host.drive(5.0, v * 1000.0, w)
    t_r, t_l = v + w * B / 2, v - w * B / 2
    k = 0.5 / max(abs(t_r), abs(t_l))
    assert k < 1.0  # the command does saturate
    v_r, v_l = twin.wheel_speeds
    assert max(abs(v_r), abs(v_l)) == pytest.approx(0.5)
    assert v_r == pytest.approx(k * t_r) and v_l == pytest.approx(k * t_l)
    assert twin.read("GVL.Vthth") == pytest.approx(k * w)
    speed = math.copysign(math.hypot(twin.read("GVL.Vxx"), twin.read("GVL.Vyy")), v)
    assert speed == pytest.approx(k * v * 1000.0, abs=1e-9)


def test_non_finite_commands_never_move_the_robot():
    twin, host = ready_twin()
    host.drive(1.0, float("nan"), float("inf"))
    assert twin.true_pose == Pose2D()
    assert any("GVL.Vx" in f for f in twin.faults) and any("GVL.Vth" in f for f in twin.faults)
    # while driving straight, an infinite turn rate is ignored and a NaN speed halts
    host.drive(2.0, 300.0, 0.0)
    host.drive(1.0, 300.0, float("-inf"))
    assert twin.true_pose.theta == 0.0 and twin.wheel_speeds[0] == pytest.approx(0.3)
    x = twin.true_pose.x
    host.drive(1.0, float("nan"), 0.0)
    assert twin.wheel_speeds == (0.0, 0.0)
    assert twin.true_pose.x - x == pytest.approx(0.3**2 / (2 * A), abs=1e-9)


def test_a_new_command_replaces_the_running_one_and_reverses_through_zero():
    twin, host = ready_twin()
    host.drive(2.0, 300.0, 0.0)
    speeds = []
    for _ in range(150):
        host.step(-300.0, 0.0)
        speeds.append(twin.wheel_speeds[1])
    expected = np.maximum(0.3 - A * DT * np.arange(1, 151), -0.3)
    np.testing.assert_allclose(speeds, expected, atol=1e-12)


# --- wheel errors and the encoders ----------------------------------------------------


@pytest.mark.parametrize(("side", "sign"), [("right", 1.0), ("left", -1.0)])
def test_a_larger_wheel_curves_the_true_path_while_odometry_says_straight(side, sign):
    errors = WheelErrors(**{f"{side}_diameter_scale": 1.01})
    twin, host = ready_twin(errors=errors)
    host.drive(10.0, 300.0, 0.0)
    odom, true = twin.odometry, twin.true_pose
    assert odom.y == 0.0 and odom.theta == 0.0
    wheel_travel = 0.3 * 10.0 - 0.3**2 / (2 * A)  # each motor's travel
    assert true.theta == pytest.approx(sign * 0.01 * wheel_travel / B, rel=1e-9)
    assert math.copysign(1.0, true.y) == sign  # larger right wheel: a left (CCW) turn


def test_wheel_base_error_scales_the_true_rotation():
    scale = 1.02
    twin, host = ready_twin(errors=WheelErrors(wheel_base_scale=scale))
    host.drive(10.0, 0.0, 0.5)
    odom, true = twin.odometry, twin.true_pose
    assert odom.theta > 4.0
    assert true.theta / odom.theta == pytest.approx(1.0 / scale, rel=1e-4)
    assert math.hypot(true.x, true.y) < 1e-9  # on the spot, both ways
    assert math.hypot(odom.x, odom.y) < 1e-3 * SF


def _slip_run(seed: int | None) -> PlcTwin:
    errors = WheelErrors(slip_std=0.02 if seed is not None else 0.0)
    twin, host = ready_twin(errors=errors, seed=seed or 0)
    host.drive(5.0, 250.0, 0.3)
    return twin


def test_slip_noise_is_seeded_and_reaches_the_ground_not_the_encoders():
    a, b, c, clean = _slip_run(1), _slip_run(1), _slip_run(2), _slip_run(None)
    assert a.true_pose == b.true_pose
    assert a.true_pose.distance_to(c.true_pose) > 1e-4
    assert a.true_pose.distance_to(clean.true_pose) > 1e-4
    assert a.odometry == c.odometry == clean.odometry


def test_odometry_counts_whole_encoder_increments():
    twin, host = ready_twin()
    host.drive(10.0, 300.0, 0.0)
    x_mm = twin.read("GVL.x")
    counts = x_mm / (SF * 1000.0)
    assert counts == pytest.approx(round(counts), abs=1e-6)
    assert twin.encoder_counts[0] == twin.encoder_counts[1] == round(counts)
    assert twin.read("GVL.y") == 0.0 and twin.read("GVL.th") == 0.0


def test_slow_motion_below_one_increment_per_cycle_does_not_drift():
    """1 mm/s rolls 0.01 mm a cycle, under one 0.01534 mm increment: fractions carry."""
    twin, host = ready_twin()
    host.drive(10.0, 1.0, 0.0)
    assert twin.true_pose.x == pytest.approx(0.01 - 0.001**2 / (2 * A), abs=1e-12)
    assert abs(twin.odometry.x - twin.true_pose.x) <= 0.5 * SF + 1e-12
    assert twin.odometry.x > 0.0095


def test_same_inputs_same_run():
    def run() -> list:
        twin = PlcTwin(errors=WheelErrors(0.99, 1.005, 1.01, 0.01), seed=7)
        handshake(twin)
        host = Host(twin)
        host.drive(2.0, 250.0, 0.4)
        host.drive(1.0, -100.0, -0.2)
        return [*pose_tuple(twin.true_pose), *twin.read_many(READ_SYMBOLS)]

    assert run() == run()


def test_set_true_pose_moves_the_robot_in_the_world_only():
    twin, host = ready_twin(start_pose=Pose2D(1.0, 2.0, math.pi / 2))
    host.drive(2.0, 300.0, 0.0)
    true, odom = twin.true_pose, twin.odometry
    assert true.x == pytest.approx(1.0, abs=1e-9)
    assert true.y - 2.0 == pytest.approx(odom.x, abs=SF)
    twin.set_true_pose(Pose2D(-3.0, 0.0, 0.0))
    host.drive(1.0, 300.0, 0.0)
    assert twin.true_pose.x == pytest.approx(-3.0 + 0.3, abs=1e-9)
    assert twin.odometry.x == pytest.approx(odom.x + 0.3, abs=SF)
