"""A twin of the TwinCAT motion PLC: its GVL and its 10 ms cycle, in plain Python.

The twin holds the GVL variables in the PLC's units (mm, mm/s, rad, rad/s, bool),
lets the navigation computer read and write them as it would over ADS, and runs the
PLC program one cycle at a time. It also knows what the PLC cannot: where the robot
truly is, given wheels that differ from what the PLC assumes (:class:`WheelErrors`).

Each :meth:`PlcTwin.cycle` does, in this order:

1. **Emergency stop.** While the button is pressed the PLC clears ``ros_start`` and
   ``ros_ready``, resets the odometry (x, y, th) and the reported velocities to 0 and
   unpowers the axes. An unpowered stepper has no torque, and the twin keeps that
   simple: the wheel speeds drop to 0 at once, nothing moves. After the release
   nothing happens until the computer sets ``ros_start`` again.
2. **Watchdog.** A rising edge of ``ros_coms`` (false last cycle, true now) restarts a
   ``watchdog_time`` off-delay timer. The timer is modelled as TwinCAT's: it runs on the
   task's clock (cycle start times), and in each cycle its elapsed time is compared
   ``ET >= PT``. It counts from the start of the previous cycle, the last one that saw
   ``ros_coms`` false, because the edge may have been written at any moment since:
   the cycle in which the PLC notices the edge is counted, and the drives get zero no
   later than ``watchdog_time`` after the edge was written, whatever its phase. Once
   the timer has run out (and from power-on, before any edge) ``Vx`` and ``Vth`` are
   overwritten with 0 every cycle, before the velocity program of that same cycle, so
   the wheels halt.
3. **Navigation state.** With ``ros_start`` true and ``ros_ready`` false the PLC
   latches the encoders, zeroes the odometry, powers and resets both axes and, after
   ``ready_delay``, sets ``ros_ready``; the wheels stand still meanwhile. With
   ``ros_start`` false the axes are unpowered (speeds to 0 at once, as above) and
   ``ros_ready`` is false; the odometry keeps its value until the next hand-shake.
4. **Velocity program** (only while ready). Wheel targets from the command, as the
   PLC computes them: ``v_R = v + ω·B/2``, ``v_L = 2·v − v_R``. If either exceeds
   ``wheel_max_vel`` both are scaled by the same factor, which keeps the ratio
   ``v_R : v_L`` and so the path's curvature ``ω/v``: the robot drives the commanded
   path more slowly instead of a different one. A non-finite ``Vx``/``Vth`` counts
   as 0 (and was recorded in :attr:`PlcTwin.faults` when written).
5. **Motion.** Each wheel's speed ramps linearly at ``wheel_acc`` toward its target
   (up or down, a halt when the target is 0), reaching it mid-cycle if it is close,
   then holds. The distance it rolls is the exact area under that piecewise-linear
   profile. The encoders count that motor-side travel in whole increments of
   ``scaling_factor`` without losing fractions (:class:`~nav_stack.kinematics.Encoder`),
   and the PLC integrates the increments with
   :func:`~nav_stack.kinematics.odometry_step` and its ``B`` into ``x``, ``y``, ``th``.
   The ground travel is the motor travel × the wheel's diameter scale × (1 + slip
   noise), integrated the same way with the true wheel base into :attr:`true_pose`.
   ``Vxx``, ``Vyy``, ``Vthth`` come from the axes' speeds at the end of the cycle:
   ``v = (v_R + v_L)/2``, ``Vxx = v·cos th``, ``Vyy = v·sin th``,
   ``Vthth = (v_R − v_L)/B``.

The per-cycle path is scalar :mod:`math` (the simulator runs 100 cycles per simulated
second, much faster than real time); numpy is used only to draw slip noise in blocks.
The twin is not thread-safe: whoever shares it (the ADS test server) holds a lock
around :meth:`~PlcTwin.cycle`, :meth:`~PlcTwin.read_many` and
:meth:`~PlcTwin.write_many`.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from navexec.hardware.plc.symbols import SYMBOLS
from navexec.nav_stack import kinematics
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.kinematics import CALIBRATED_WHEEL_BASE, PLC_SCALING_FACTOR, Encoder

Value = float | bool

_NOISE_BLOCK = 1024  # slip draws per numpy call (two per cycle)
_EPS = 1e-9  # tolerance when turning durations into whole cycles


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise InputError(f"PlcTwin: {name} must be a finite number > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class WheelErrors:
    """How the real wheels differ from what the PLC assumes.

    ``left_diameter_scale``, ``right_diameter_scale``: true wheel diameter / the
    diameter behind the PLC's scaling factor (1.01 = the wheel is 1 % larger, so it
    rolls 1 % further than the encoder says). ``wheel_base_scale``: true wheel base /
    the PLC's ``B``. ``slip_std``: standard deviation of a multiplicative noise on each
    wheel's ground travel, drawn anew every cycle (seeded by the twin's ``seed``).
    """

    left_diameter_scale: float = 1.0
    right_diameter_scale: float = 1.0
    wheel_base_scale: float = 1.0
    slip_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("left_diameter_scale", "right_diameter_scale", "wheel_base_scale"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0.0):
                raise InputError(f"WheelErrors.{name} must be a finite number > 0, got {v!r}")
        s = self.slip_std
        if not (isinstance(s, numbers.Real) and math.isfinite(s) and s >= 0.0):
            raise InputError(f"WheelErrors.slip_std must be a finite number >= 0, got {s!r}")


def _ramp(u0: float, target: float, acc: float, dt: float) -> tuple[float, float]:
    """One wheel over one cycle: ``(end speed, distance)``.

    The speed moves from ``u0`` toward ``target`` at ``acc``; if it gets there within
    ``dt`` (after ``t₁ = |target − u0|/acc``) it holds. The distance is the exact area
    under that profile: a trapezoid, plus a rectangle once the target is reached.
    """
    du = target - u0
    step = acc * dt
    if du > step:
        u1 = u0 + step
        return u1, 0.5 * (u0 + u1) * dt
    if du < -step:
        u1 = u0 - step
        return u1, 0.5 * (u0 + u1) * dt
    t1 = abs(du) / acc
    return target, 0.5 * (u0 + target) * t1 + target * (dt - t1)


class PlcTwin:
    """The motion PLC, cycle by cycle: its GVL, watchdog, hand-shake, drives and odometry.

    Keyword arguments default to the reference robot: ``wheel_base`` [m] is the PLC's
    ``B`` (shown as ``GVL.B`` in mm), ``scaling_factor`` [m per increment] the
    encoders' configured scaling, ``wheel_acc`` [m/s²] the axes' default acceleration
    (at most ``wheel_max_acc``), ``wheel_max_vel`` [m/s] each wheel's limit,
    ``errors`` the true wheels' deviations, ``seed`` the slip noise's seed,
    ``start_pose`` the true pose in the world, ``ready_delay`` [s] how long powering and
    resetting the axes takes, ``cycle_time`` and ``watchdog_time`` [s].
    """

    def __init__(
        self,
        *,
        wheel_base: float = CALIBRATED_WHEEL_BASE,
        scaling_factor: float = PLC_SCALING_FACTOR,
        wheel_acc: float = 0.5,
        wheel_max_acc: float = 1.0,
        wheel_max_vel: float = 0.5,
        errors: WheelErrors | None = None,
        seed: int = 0,
        start_pose: Pose2D = Pose2D(),  # noqa: B008 - Pose2D is frozen
        ready_delay: float = 0.05,
        cycle_time: float = 0.01,
        watchdog_time: float = 0.15,
    ) -> None:
        self.wheel_base = _positive("wheel_base", wheel_base)
        self.scaling_factor = _positive("scaling_factor", scaling_factor)
        self.wheel_acc = _positive("wheel_acc", wheel_acc)
        self.wheel_max_acc = _positive("wheel_max_acc", wheel_max_acc)
        if self.wheel_acc > self.wheel_max_acc:
            raise InputError(
                f"PlcTwin: wheel_acc {wheel_acc} m/s² exceeds wheel_max_acc "
                f"{wheel_max_acc} m/s²"
            )
        self.wheel_max_vel = _positive("wheel_max_vel", wheel_max_vel)
        self.cycle_time = _positive("cycle_time", cycle_time)
        self.watchdog_time = _positive("watchdog_time", watchdog_time)
        if not (math.isfinite(ready_delay) and ready_delay >= 0.0):
            raise InputError(
                f"PlcTwin: ready_delay must be a finite number >= 0 s, got {ready_delay!r}"
            )
        self.ready_delay = float(ready_delay)
        self.errors = errors if errors is not None else WheelErrors()
        self.seed = seed

        # Durations as whole cycles, so the timers cannot drift with float sums. The
        # watchdog's PT is rounded down: a PT between two cycle starts trips at the
        # earlier one, so the drives never get zero later than watchdog_time.
        self._ready_cycles = max(0, math.ceil(self.ready_delay / self.cycle_time - _EPS))
        self._watchdog_cycles = math.floor(self.watchdog_time / self.cycle_time + _EPS)
        if self._watchdog_cycles < 3:
            raise InputError(
                f"PlcTwin: watchdog_time {watchdog_time!r} s is shorter than 3 cycles of "
                f"{cycle_time!r} s: a heartbeat needs a cycle low and a cycle high, and the "
                "cycle before the edge counts, so the watchdog would always trip"
            )

        self._gvl: dict[str, Value] = {
            name: (False if s.plc_type == "BOOL" else 0.0) for name, s in SYMBOLS.items()
        }
        self._gvl["GVL.B"] = self.wheel_base * 1000.0

        self.faults: list[str] = []
        self.cycles = 0
        self._estop = False
        self._prev_coms = False
        self._wd_start: int | None = None  # cycle the watchdog timer counts from; None: no edge yet
        self._wd_out = True  # the timer had run out in the last cycle (zero forced)
        self._powered = False
        self._powering = 0  # cycles into the hand-shake, 0 when not in it
        self._v_r = 0.0  # axis (motor-side) profile speeds [m/s]
        self._v_l = 0.0
        self._enc_r = Encoder(self.scaling_factor)
        self._enc_l = Encoder(self.scaling_factor)
        self._latch = (0, 0)
        self._true: kinematics.Pose = (start_pose.x, start_pose.y, start_pose.theta)

        self._rng = np.random.default_rng(seed)
        self._noise: list[float] = []
        self._noise_i = 0

    # --- the GVL ----------------------------------------------------------------------

    def read(self, name: str) -> Value:
        """Current value of a GVL symbol, in the PLC's units."""
        try:
            return self._gvl[name]
        except KeyError:
            raise KeyError(_unknown(name)) from None

    def read_many(self, names: Iterable[str]) -> list[Value]:
        """Values of several symbols, in order (the ADS sum read)."""
        g = self._gvl
        try:
            return [g[n] for n in names]
        except KeyError:
            return [self.read(n) for n in names]  # names the unknown one

    def write(self, name: str, value: object, *, force: bool = False) -> None:
        """Write a symbol as the navigation computer would.

        The value must fit the symbol's type (LREAL: a real number, not a bool; BOOL:
        a bool or 0/1), else TypeError. Only ``to_plc`` symbols are writable; a
        ``from_plc`` or ``constant`` one raises PermissionError unless ``force`` (for
        tests that need to set the PLC's own state).
        """
        self._store(name, self._check(name, value, force))

    def write_many(self, values: Mapping[str, object], *, force: bool = False) -> None:
        """Write several symbols (the ADS sum write); all are checked before any is set."""
        checked = [(n, self._check(n, v, force)) for n, v in values.items()]
        for n, v in checked:
            self._store(n, v)

    def _check(self, name: str, value: object, force: bool) -> Value:
        sym = SYMBOLS.get(name)
        if sym is None:
            raise KeyError(_unknown(name))
        if sym.direction != "to_plc" and not force:
            raise PermissionError(
                f"PLC symbol {name} is {sym.direction.replace('_', ' ')}: "
                "the navigation computer cannot write it"
            )
        kind = type(value)  # the link writes plain floats and bools: those first
        if kind is float and sym.plc_type != "BOOL" and name != "GVL.B":
            return value
        if kind is bool and sym.plc_type == "BOOL":
            return value
        if sym.plc_type == "BOOL":
            if isinstance(value, bool | np.bool_):
                return bool(value)
            if isinstance(value, numbers.Integral) and value in (0, 1):
                return bool(value)
            raise TypeError(f"PLC symbol {name} is BOOL: expected a bool or 0/1, got {value!r}")
        if isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_):
            v = float(value)
            if name == "GVL.B" and not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"PLC symbol GVL.B must be a finite number > 0 mm, got {value!r}")
            return v
        raise TypeError(f"PLC symbol {name} is LREAL: expected a real number, got {value!r}")

    def _store(self, name: str, value: Value) -> None:
        if name in ("GVL.Vx", "GVL.Vth") and not math.isfinite(value):
            self.faults.append(
                f"{name} = {value!r} written at t = {self.time:.3f} s: not finite, "
                "the velocity program treats it as 0"
            )
        self._gvl[name] = value

    # --- inputs and views -------------------------------------------------------------

    def press_estop(self) -> None:
        """Press the emergency button (takes effect at the next cycle)."""
        self._estop = True

    def release_estop(self) -> None:
        """Release the emergency button; the computer must set ``ros_start`` again."""
        self._estop = False

    @property
    def estop_pressed(self) -> bool:
        return self._estop

    def set_reset_button(self, pressed: bool) -> None:
        """Press or let go of the reset button wired to ``GVL.estop_reset``."""
        self._gvl["GVL.estop_reset"] = bool(pressed)

    @property
    def watchdog_ok(self) -> bool:
        """True if in the last cycle the watchdog had not run out (the command went through)."""
        return not self._wd_out

    @property
    def powered(self) -> bool:
        """True while the axes are powered (from the hand-shake until stop or e-stop)."""
        return self._powered

    @property
    def time(self) -> float:
        """Twin time [s]: cycles run × cycle time."""
        return self.cycles * self.cycle_time

    @property
    def true_pose(self) -> Pose2D:
        """Where the robot truly is in the world (θ continuous, not wrapped)."""
        return Pose2D(*self._true)

    def set_true_pose(self, pose: Pose2D) -> None:
        """Place the robot in the world (the simulator's and tests' hand)."""
        self._true = (float(pose.x), float(pose.y), float(pose.theta))

    @property
    def odometry(self) -> Pose2D:
        """The PLC's odometry from ``GVL.x``, ``GVL.y``, ``GVL.th``, in metres."""
        g = self._gvl
        return Pose2D(g["GVL.x"] * 1e-3, g["GVL.y"] * 1e-3, g["GVL.th"])

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """The axes' current profile speeds ``(v_R, v_L)`` [m/s], as the PLC sees them."""
        return self._v_r, self._v_l

    @property
    def true_wheel_speeds(self) -> tuple[float, float]:
        """Ground speeds ``(v_R, v_L)`` [m/s] of the true wheels, without the slip noise."""
        e = self.errors
        return self._v_r * e.right_diameter_scale, self._v_l * e.left_diameter_scale

    @property
    def encoder_counts(self) -> tuple[int, int]:
        """Encoder counts ``(right, left)`` since the last hand-shake latched them."""
        return self._enc_r.count - self._latch[0], self._enc_l.count - self._latch[1]

    # --- the PLC program --------------------------------------------------------------

    def run(self, seconds: float) -> None:
        """Run as many cycles as fit in ``seconds`` (rounded to the nearest count)."""
        if not (math.isfinite(seconds) and seconds >= 0.0):
            raise InputError(f"PlcTwin.run: seconds must be a finite number >= 0, got {seconds!r}")
        for _ in range(round(seconds / self.cycle_time)):
            self.cycle()

    def cycle(self) -> None:
        """One PLC cycle: e-stop, watchdog, navigation state, velocity program, motion."""
        g = self._gvl
        dt = self.cycle_time

        # 1. emergency stop
        if self._estop:
            g["GVL.ros_start"] = False
            g["GVL.ros_ready"] = False
            g["GVL.x"] = g["GVL.y"] = g["GVL.th"] = 0.0

        # 2. watchdog: an off-delay timer restarted by each rising edge of ros_coms. The
        # edge was written after the previous cycle sampled ros_coms false, so the timer
        # counts from that cycle's start; ET >= PT in whole cycles (TwinCAT's TOF).
        coms = g["GVL.ros_coms"]
        if coms and not self._prev_coms:
            self._wd_start = self.cycles - 1
        self._prev_coms = coms
        self._wd_out = (
            self._wd_start is None or self.cycles - self._wd_start >= self._watchdog_cycles
        )
        if self._wd_out:
            g["GVL.Vx"] = 0.0
            g["GVL.Vth"] = 0.0

        # 3. navigation state
        if g["GVL.ros_start"]:
            if not g["GVL.ros_ready"]:
                if self._powering == 0:  # hand-shake begins: latch, zero, power, reset
                    self._latch = (self._enc_r.count, self._enc_l.count)
                    g["GVL.x"] = g["GVL.y"] = g["GVL.th"] = 0.0
                    self._powered = True
                    self._v_r = self._v_l = 0.0
                self._powering += 1
                if self._powering >= self._ready_cycles:
                    g["GVL.ros_ready"] = True
                    self._powering = 0
        else:
            g["GVL.ros_ready"] = False
            self._powered = False
            self._powering = 0
            self._v_r = self._v_l = 0.0

        # 4. velocity program: wheel targets, saturated with the curvature kept
        b_mm = g["GVL.B"]
        if self._powered and g["GVL.ros_ready"]:
            vx = g["GVL.Vx"]
            w = g["GVL.Vth"]
            v = vx * 1e-3 if math.isfinite(vx) else 0.0
            if not math.isfinite(w):
                w = 0.0
            t_r, t_l = kinematics.wheel_speeds(v, w, b_mm * 1e-3)
            peak = max(abs(t_r), abs(t_l))
            if peak > self.wheel_max_vel:
                k = self.wheel_max_vel / peak
                t_r *= k
                t_l *= k
        else:
            t_r = t_l = 0.0

        # 5. motion: exact per-wheel ramps, encoders, the PLC's odometry, the true pose
        acc = self.wheel_acc
        self._v_r, d_r = _ramp(self._v_r, t_r, acc, dt)
        self._v_l, d_l = _ramp(self._v_l, t_l, acc, dt)
        inc_r = self._enc_r.step(d_r)
        inc_l = self._enc_l.step(d_l)
        if inc_r or inc_l:
            sf_mm = self.scaling_factor * 1000.0
            x, y, th = kinematics.odometry_step(
                (g["GVL.x"], g["GVL.y"], g["GVL.th"]), inc_r * sf_mm, inc_l * sf_mm, b_mm
            )
            g["GVL.x"], g["GVL.y"], g["GVL.th"] = x, y, th
        e = self.errors
        if e.slip_std > 0.0:
            n_r, n_l = self._slip_pair()
            s = e.slip_std
            d_r *= 1.0 + s * n_r
            d_l *= 1.0 + s * n_l
        if d_r or d_l:
            self._true = kinematics.odometry_step(
                self._true,
                d_r * e.right_diameter_scale,
                d_l * e.left_diameter_scale,
                self.wheel_base * e.wheel_base_scale,
            )
        v = 0.5 * (self._v_r + self._v_l)
        th = g["GVL.th"]
        g["GVL.Vxx"] = 1000.0 * v * math.cos(th)
        g["GVL.Vyy"] = 1000.0 * v * math.sin(th)
        g["GVL.Vthth"] = (self._v_r - self._v_l) / (b_mm * 1e-3)
        self.cycles += 1

    def _slip_pair(self) -> tuple[float, float]:
        """Two standard-normal draws, taken from a block drawn in one numpy call."""
        i = self._noise_i
        if i + 2 > len(self._noise):
            self._noise = self._rng.standard_normal(_NOISE_BLOCK).tolist()
            i = 0
        self._noise_i = i + 2
        return self._noise[i], self._noise[i + 1]


def _unknown(name: str) -> str:
    close = difflib.get_close_matches(str(name), SYMBOLS, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown PLC symbol {name!r}{hint}"
