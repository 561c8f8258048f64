"""``navexec calibrate``: corrected odometry parameters from measured test drives.

``navexec calibrate linear --odom MM --measured MM [MM ...] --scaling-factor SF``
gives the corrected encoder scaling factor (mm per increment) from straight-line
tests; ``navexec calibrate angular --odom DEG --measured DEG [DEG ...] --wheel-base MM``
gives the corrected wheel base from rotate-in-place tests. See
:mod:`nav_stack.calibration` for the formulas. ``--json`` prints one JSON object
instead of the table.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from navexec.nav_stack.calibration import CalibrationResult, angular_calibration, linear_calibration
from navexec.nav_stack.kinematics import INCREMENTS_PER_REV, diameter_from_scaling_factor

EXIT_OK = 0


def _finite(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return x


def _positive(text: str) -> float:
    x = _finite(text)
    if x <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return x


def _nonzero(text: str) -> float:
    x = _finite(text)
    if x == 0.0:
        raise argparse.ArgumentTypeError(f"must be nonzero, got {text!r}")
    return x


def register(subparsers: Any) -> None:
    """Add the ``calibrate`` sub-command with its ``linear`` and ``angular`` modes."""
    parser = subparsers.add_parser(
        "calibrate",
        help="corrected scaling factor / wheel base from measured test drives",
        description=(
            "Odometry calibration. Drive the test several times, measure each run, and "
            "give the odometry's value and the measurements; the average of the "
            "per-test errors corrects the parameter."
        ),
    )
    modes = parser.add_subparsers(dest="mode", metavar="MODE", required=True)

    lin = modes.add_parser(
        "linear",
        help="straight-line test: corrected encoder scaling factor",
        description="SF_corrected = SF / (1 + mean error), error = (odom - measured) / measured.",
    )
    lin.add_argument("--odom", type=_positive, required=True, metavar="MM",
                     help="distance driven by odometry (the commanded one) [mm]")
    lin.add_argument("--measured", type=_positive, nargs="+", required=True, metavar="MM",
                     help="measured distance of each test run [mm]")
    lin.add_argument("--scaling-factor", type=_positive, required=True, metavar="SF",
                     help="encoder scaling factor used in the tests [mm per increment]")
    lin.add_argument("--json", action="store_true", help="print one JSON object")
    lin.set_defaults(func=_run_linear)

    ang = modes.add_parser(
        "angular",
        help="rotate-in-place test: corrected wheel base",
        description=(
            "B_corrected = B * (1 + mean error), error = (odom - measured) / measured. "
            "Clockwise tests use negative angles; all must have the same sign."
        ),
    )
    ang.add_argument("--odom", type=_nonzero, required=True, metavar="DEG",
                     help="rotation by odometry (the commanded one, several turns) [deg]")
    ang.add_argument("--measured", type=_nonzero, nargs="+", required=True, metavar="DEG",
                     help="measured rotation of each test run [deg]")
    ang.add_argument("--wheel-base", type=_positive, required=True, metavar="MM",
                     help="wheel base used in the tests [mm]")
    ang.add_argument("--json", action="store_true", help="print one JSON object")
    ang.set_defaults(func=_run_angular)


def _run_linear(args: argparse.Namespace) -> int:
    result = linear_calibration(args.odom, args.measured, args.scaling_factor)
    if args.json:
        _print_json(result)
    else:
        d0 = diameter_from_scaling_factor(result.original)
        d1 = diameter_from_scaling_factor(result.corrected)
        _print_table(result, "mm")
        print(f"scaling factor: {result.original:.7f} -> {result.corrected:.7f} mm/increment")
        print(f"wheel diameter: {d0:.3f} -> {d1:.3f} mm (at {INCREMENTS_PER_REV} increments/rev)")
    return EXIT_OK


def _run_angular(args: argparse.Namespace) -> int:
    result = angular_calibration(args.odom, args.measured, args.wheel_base)
    if args.json:
        _print_json(result)
    else:
        _print_table(result, "deg")
        print(f"wheel base: {result.original:.3f} -> {result.corrected:.3f} mm")
    return EXIT_OK


def _print_json(result: CalibrationResult) -> None:
    print(json.dumps({
        "percent_error": result.percent_error,
        result.parameter: result.corrected,
        "per_test_percent_error": list(result.per_test_percent_error),
    }))


def _print_table(result: CalibrationResult, unit: str) -> None:
    print(f"{result.kind} calibration, odometry {result.odom:g} {unit} per test")
    head = f"measured [{unit}]"
    print(f"  {'test':>7}  {head:>15}  {'error [%]':>10}")
    for i, (m, e) in enumerate(zip(result.measured, result.per_test_percent_error, strict=True)):
        print(f"  {i + 1:>7}  {m:>15.3f}  {e:>+10.4f}")
    print(f"  {'average':>7}  {'':>15}  {result.percent_error:>+10.4f}")
