"""Odometry calibration from measured test drives (the robot spec's procedure).

Linear test: the robot drives a commanded straight distance by its odometry
(``x_odom``); the real distance is measured on the floor (a pen line). Angular test:
the robot turns in place a commanded angle, several full turns, and the real angle
is measured. Each test is repeated (three times on the robot); for test i::

    e_i = (x_odom − x_measured,i) / x_measured,i          ē = mean(e_i)

and the **average of the per-test errors** ē corrects the parameter:

* linear:  ``SF_corrected = SF / (1 + ē)`` - odometry that reads long (ē > 0)
  overstates the travel per encoder increment; equivalently ``D / (1 + ē)``;
* angular: ``B_corrected = B · (1 + ē)`` - odometry that over-counts rotation
  (ē > 0) divides the wheel difference by too short a wheel base.

With one test, ``SF_corrected = SF · measured / odom`` and
``B_corrected = B · odom / measured``. Do the linear test first: the angular test
measures B with whatever scaling factor the PLC was using.

Errors are reported in percent (ē × 100).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from navexec.nav_stack.errors import InputError


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of one calibration: the errors and the corrected parameter.

    ``original`` and ``corrected`` are in the units they were given in (the scaling
    factor in mm per increment, say, or the wheel base in mm).
    """

    kind: str  # "linear" or "angular"
    parameter: str  # "scaling_factor" or "wheel_base"
    odom: float
    measured: tuple[float, ...]
    per_test_percent_error: tuple[float, ...]
    percent_error: float  # average of the per-test errors, in percent
    original: float
    corrected: float


def _finite(value: object, name: str) -> float:
    """``value`` as a float, or an InputError naming ``name``."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name} must be a finite number, got {x!r}")
    return x


def _positive(value: object, name: str, what: str) -> float:
    x = _finite(value, name)
    if x <= 0.0:
        raise InputError(f"{name} ({what}) must be > 0, got {x!r}")
    return x


def _measurements(measured: Sequence[float], name: str) -> tuple[float, ...]:
    items: list[object] | None = None
    if not isinstance(measured, str | bytes):
        try:
            items = list(measured)
        except TypeError:
            items = None
    if items is None:
        raise InputError(f"{name} must be a sequence of numbers, got {measured!r}")
    if not items:
        raise InputError(f"{name} is empty: give at least one measurement")
    return tuple(_finite(m, f"{name}[{i}]") for i, m in enumerate(items))


def _errors(odom: float, measured: tuple[float, ...]) -> tuple[tuple[float, ...], float]:
    """Per-test relative errors and their mean (as fractions)."""
    errors = tuple((odom - m) / m for m in measured)
    mean = math.fsum(errors) / len(errors)
    if not math.isfinite(mean):
        raise InputError(
            f"odometry {odom!r} and measurements {measured!r} are too far apart to calibrate"
        )
    return errors, mean


def linear_calibration(
    odom_mm: float, measured_mm: Sequence[float], scaling_factor: float
) -> CalibrationResult:
    """Corrected encoder scaling factor from straight-line tests.

    ``odom_mm`` is the distance the odometry reported (the commanded one, > 0),
    ``measured_mm`` the real distances of the repeated tests (> 0), and
    ``scaling_factor`` the factor in use during the tests (> 0, any unit; the
    corrected one comes back in the same unit).
    """
    odom = _positive(odom_mm, "odom_mm", "commanded straight distance")
    meas = _measurements(measured_mm, "measured_mm")
    for i, m in enumerate(meas):
        if m <= 0.0:
            raise InputError(
                f"measured_mm[{i}] (measured straight distance) must be > 0, got {m!r}"
            )
    sf = _positive(scaling_factor, "scaling_factor", "wheel travel per encoder increment")
    errors, mean = _errors(odom, meas)
    return CalibrationResult(
        kind="linear",
        parameter="scaling_factor",
        odom=odom,
        measured=meas,
        per_test_percent_error=tuple(100.0 * e for e in errors),
        percent_error=100.0 * mean,
        original=sf,
        corrected=sf / (1.0 + mean),
    )


def angular_calibration(
    odom_deg: float, measured_deg: Sequence[float], wheel_base_mm: float
) -> CalibrationResult:
    """Corrected wheel base from rotate-in-place tests.

    ``odom_deg`` is the rotation the odometry reported (the commanded one) and
    ``measured_deg`` the real rotations of the repeated tests. Counter-clockwise
    (positive) and clockwise (negative) tests are both accepted, but the commanded
    angle must be nonzero and every measurement must have its sign: a measurement of
    the other sign (or zero) is a mistake in writing it down, not a calibration
    error, and is rejected. ``wheel_base_mm`` is the wheel base in use during the
    tests (> 0; the corrected one comes back in the same unit).
    """
    odom = _finite(odom_deg, "odom_deg")
    if odom == 0.0:
        raise InputError("odom_deg (commanded rotation) must be nonzero, got 0.0")
    meas = _measurements(measured_deg, "measured_deg")
    for i, m in enumerate(meas):
        if m == 0.0 or (m > 0.0) != (odom > 0.0):
            sense = "counter-clockwise, > 0" if odom > 0.0 else "clockwise, < 0"
            raise InputError(
                f"measured_deg[{i}] = {m!r} must have the sign of odom_deg = {odom!r} "
                f"({sense}); mixed or zero rotations cannot be compared"
            )
    b = _positive(wheel_base_mm, "wheel_base_mm", "wheel base")
    errors, mean = _errors(odom, meas)
    return CalibrationResult(
        kind="angular",
        parameter="wheel_base",
        odom=odom,
        measured=meas,
        per_test_percent_error=tuple(100.0 * e for e in errors),
        percent_error=100.0 * mean,
        original=b,
        corrected=b * (1.0 + mean),
    )
