"""Odometry calibration: worked examples, bad input, and the ``navexec calibrate`` CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from navexec.executive import cli
from navexec.nav_stack.calibration import angular_calibration, linear_calibration
from navexec.nav_stack.errors import InputError

SF = 0.015340  # mm per increment, the PLC's nominal value


# --- linear -----------------------------------------------------------------------------


def test_linear_worked_example():
    # Odometry says 1000 mm each time; the pen lines measure 990, 992, 988 mm.
    # Errors: 10/990 = 1.010101 %, 8/992 = 0.806452 %, 12/988 = 1.214575 %;
    # average 1.010376 %; SF = 0.015340 / 1.01010376 = 0.01518656 mm/increment.
    r = linear_calibration(1000.0, [990.0, 992.0, 988.0], SF)
    assert r.per_test_percent_error == pytest.approx([1.010101, 0.806452, 1.214575], abs=1e-6)
    assert r.percent_error == pytest.approx(1.010376, abs=1e-6)
    assert r.corrected == pytest.approx(0.01518656, abs=1e-8)
    assert r.original == SF and r.parameter == "scaling_factor" and r.kind == "linear"
    assert r.measured == (990.0, 992.0, 988.0)


def test_linear_uses_average_of_errors_not_error_of_average():
    # 900 and 1100 average to 1000 (zero error), but the errors are +11.11 % and −9.09 %.
    r = linear_calibration(1000.0, [900.0, 1100.0], 1.0)
    assert r.percent_error == pytest.approx((100 / 900 - 100 / 1100) / 2 * 100)
    assert r.percent_error == pytest.approx(1.010101, abs=1e-6)
    assert r.corrected == pytest.approx(1.0 / 1.01010101, rel=1e-8)


def test_linear_single_test_recovers_the_robots_wheel():
    # A 101 mm wheel run with the 100 mm scaling factor: odometry reads 1000 mm while
    # the robot really drives 1010 mm. The corrected factor is SF · measured / odom.
    r = linear_calibration(1000.0, [1010.0], SF)
    assert r.percent_error < 0
    assert r.corrected == pytest.approx(SF * 1.01, rel=1e-12)


def test_linear_accurate_odometry_changes_nothing():
    r = linear_calibration(2000.0, [2000.0, 2000.0, 2000.0], SF)
    assert r.percent_error == 0.0 and r.corrected == SF


# --- angular ----------------------------------------------------------------------------


def test_angular_worked_example():
    # Three turns (1080°) by odometry; measured 1071°, 1074°, 1068°.
    # Errors: 9/1071 = 0.840336 %, 6/1074 = 0.558659 %, 12/1068 = 1.123596 %;
    # average 0.840864 %; B = 550 · 1.00840864 = 554.6247 mm.
    r = angular_calibration(1080.0, [1071.0, 1074.0, 1068.0], 550.0)
    assert r.per_test_percent_error == pytest.approx([0.840336, 0.558659, 1.123596], abs=1e-6)
    assert r.percent_error == pytest.approx(0.840864, abs=1e-6)
    assert r.corrected == pytest.approx(554.6247, abs=1e-4)
    assert r.parameter == "wheel_base" and r.kind == "angular"


def test_angular_single_test_recovers_the_calibrated_wheel_base():
    # The robot's 545.38 mm: ten turns by odometry with B = 550 mm measure 3630.496°.
    r = angular_calibration(3600.0, [3600.0 * 550.0 / 545.38], 550.0)
    assert r.corrected == pytest.approx(545.38, rel=1e-12)


def test_angular_clockwise_gives_the_same_result():
    ccw = angular_calibration(1080.0, [1071.0, 1074.0, 1068.0], 550.0)
    cw = angular_calibration(-1080.0, [-1071.0, -1074.0, -1068.0], 550.0)
    assert cw.percent_error == pytest.approx(ccw.percent_error, rel=1e-15)
    assert cw.corrected == pytest.approx(ccw.corrected, rel=1e-15)


# --- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("odom", "measured", "sf", "name"),
    [
        (1000.0, [], SF, "measured_mm"),
        (1000.0, [990.0, math.nan], SF, r"measured_mm\[1\]"),
        (1000.0, [990.0, 0.0], SF, r"measured_mm\[1\]"),
        (1000.0, [-990.0], SF, r"measured_mm\[0\]"),
        (1000.0, [math.inf], SF, r"measured_mm\[0\]"),
        (1000.0, ["abc"], SF, r"measured_mm\[0\]"),
        (1000.0, "990", SF, "measured_mm"),
        (0.0, [990.0], SF, "odom_mm"),
        (-1000.0, [990.0], SF, "odom_mm"),
        (math.nan, [990.0], SF, "odom_mm"),
        (1000.0, [990.0], 0.0, "scaling_factor"),
        (1000.0, [990.0], -SF, "scaling_factor"),
        (1000.0, [990.0], math.inf, "scaling_factor"),
    ],
)
def test_linear_bad_input(odom, measured, sf, name):
    with pytest.raises(InputError, match=name):
        linear_calibration(odom, measured, sf)


@pytest.mark.parametrize(
    ("odom", "measured", "b", "name"),
    [
        (1080.0, [], 550.0, "measured_deg"),
        (1080.0, [1071.0, -1074.0], 550.0, r"measured_deg\[1\].*sign"),
        (-1080.0, [-1071.0, 1074.0], 550.0, r"measured_deg\[1\].*sign"),
        (1080.0, [0.0], 550.0, r"measured_deg\[0\]"),
        (1080.0, [math.nan], 550.0, r"measured_deg\[0\]"),
        (0.0, [1071.0], 550.0, "odom_deg"),
        (math.inf, [1071.0], 550.0, "odom_deg"),
        (1080.0, [1071.0], 0.0, "wheel_base_mm"),
        (1080.0, [1071.0], -550.0, "wheel_base_mm"),
        (1080.0, [1071.0], math.nan, "wheel_base_mm"),
    ],
)
def test_angular_bad_input(odom, measured, b, name):
    with pytest.raises(InputError, match=name):
        angular_calibration(odom, measured, b)


def test_measurements_may_be_a_numpy_array():
    r = linear_calibration(1000.0, np.array([990.0, 992.0, 988.0]), SF)
    assert r.percent_error == pytest.approx(1.010376, abs=1e-6)


# --- command line -----------------------------------------------------------------------


@pytest.fixture
def navexec(monkeypatch):
    """``navexec`` with only the calibrate command; returns the exit code, even argparse's."""
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("navexec.executive.commands.calibrate_cmd",))

    def run(*argv: str) -> int:
        try:
            return cli.main(list(argv))
        except SystemExit as exc:
            return int(exc.code)

    return run


def test_cli_linear_json(navexec, capsys):
    code = navexec("calibrate", "linear", "--odom", "1000", "--measured", "990", "992", "988",
                   "--scaling-factor", "0.015340", "--json")
    assert code == 0
    out = json.loads(capsys.readouterr().out)  # exactly one JSON document
    assert out["percent_error"] == pytest.approx(1.010376, abs=1e-6)
    assert out["scaling_factor"] == pytest.approx(0.01518656, abs=1e-8)
    assert out["per_test_percent_error"] == pytest.approx([1.010101, 0.806452, 1.214575],
                                                          abs=1e-6)
    assert "wheel_base" not in out


def test_cli_angular_json_clockwise(navexec, capsys):
    code = navexec("calibrate", "angular", "--odom", "-1080", "--measured", "-1071", "-1074",
                   "-1068", "--wheel-base", "550", "--json")
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["percent_error"] == pytest.approx(0.840864, abs=1e-6)
    assert out["wheel_base"] == pytest.approx(554.6247, abs=1e-4)
    assert "scaling_factor" not in out


def test_cli_table(navexec, capsys):
    assert navexec("calibrate", "linear", "--odom", "1000", "--measured", "990", "992", "988",
                   "--scaling-factor", "0.015340") == 0
    out = capsys.readouterr().out
    assert "+1.0101" in out and "+0.8065" in out and "+1.2146" in out
    assert "average" in out and "+1.0104" in out
    assert "0.0151866" in out
    assert navexec("calibrate", "angular", "--odom", "1080", "--measured", "1071",
                   "--wheel-base", "550") == 0
    out = capsys.readouterr().out
    assert "+0.8403" in out and "554.622" in out  # 550 · 1080/1071 = 554.6218


@pytest.mark.parametrize(
    "argv",
    [
        ("calibrate", "linear", "--odom", "abc", "--measured", "990", "--scaling-factor", "1"),
        ("calibrate", "linear", "--odom", "1000", "--measured", "x", "--scaling-factor", "1"),
        ("calibrate", "linear", "--odom", "1000", "--measured", "nan", "--scaling-factor", "1"),
        ("calibrate", "linear", "--odom", "1000", "--measured", "990", "--scaling-factor", "0"),
        ("calibrate", "linear", "--odom", "-5", "--measured", "990", "--scaling-factor", "1"),
        ("calibrate", "linear", "--odom", "1000", "--scaling-factor", "1"),
        ("calibrate", "linear", "--odom", "1000", "--measured", "--scaling-factor", "1"),
        ("calibrate", "angular", "--odom", "1080", "--measured", "1071", "-1074",
         "--wheel-base", "550"),
        ("calibrate", "angular", "--odom", "0", "--measured", "1071", "--wheel-base", "550"),
        ("calibrate", "angular", "--odom", "1080", "--measured", "1071", "--wheel-base", "inf"),
        ("calibrate", "sideways", "--odom", "1"),
        ("calibrate",),
    ],
)
def test_cli_bad_input_exits_2_with_a_message(navexec, capsys, argv):
    assert navexec(*argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "error" in captured.err and "Traceback" not in captured.err


def test_cli_bad_value_message_names_the_option(navexec, capsys):
    navexec("calibrate", "linear", "--odom", "abc", "--measured", "990", "--scaling-factor", "1")
    assert "--odom" in capsys.readouterr().err
    navexec("calibrate", "angular", "--odom", "1080", "--measured", "1071", "-1074",
            "--wheel-base", "550")
    assert "measured_deg[1]" in capsys.readouterr().err
