"""QR codes: the text grammar, the pose of a code seen by the floor camera, and the
robot's pose in ``map`` from an ``initial_pos`` code.

Grammar (mission.md "QR codes"). A text is words separated by whitespace::

    goal X Y TH FRAME      FRAME in {base_link, odom, map}
    initial_pos X Y TH     the code itself lies at (X, Y, TH) in map

Parsing is strict, and every rejection names its reason (:data:`REASONS`):

* kinds and frames are case-sensitive (``Goal`` and ``MAP`` are refused, with a
  hint): ROS frame ids are case-sensitive and the first robot matched exactly;
* X, Y, TH are plain decimal numbers (``-1``, ``0.5``, ``.5``, ``2.``, ``1e-3``);
  hexadecimal, digit separators (``1_0``), decimal commas, non-ASCII digits, NaN
  and infinities are refused, and so is a number that overflows (``1e400``);
* X and Y lie within ``±COORDINATE_LIMIT`` m and TH within ``±HEADING_LIMIT`` rad
  (:mod:`nav_stack.bounds`): ``goal 1e308 0 0 map`` or a heading in degrees is refused
  as out of range; whether a pose lies on the map is checked where it is used;
* leading, trailing and repeated whitespace is allowed (it separates words).

Geometry (mission.md "Localising from a code on the floor"). The camera looks
straight down; pixel (u, v) lies at ``x = (v0 - v)·s``, ``y = (u0 - u)·s`` in
``base_link`` (:class:`CameraModel`). The detector gives the corners top-left first,
then clockwise on screen. The code's pose in ``base_link`` is the mean of the
corners and the direction from it to the midpoint of the top edge (the code's +x).
The robot's pose follows as ``map_T_robot = map_T_code · (base_link_T_code)⁻¹``.

Uncertainty. Each corner coordinate is taken as independent Gaussian noise of
``sigma_px`` pixels; the pose covariance is the first-order propagation
``J Σ Jᵀ`` through the maths above. For a square code of side L pixels this is
``σ_x = σ_y = s·σ_px/2`` and ``σ_θ = σ_px/L``: larger codes give better headings.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from navexec.nav_stack.bounds import pose_problem
from navexec.nav_stack.errors import InputError
from navexec.nav_stack.geometry import Pose2D

# --------------------------------------------------------------------------- grammar

GOAL = "goal"
INITIAL_POS = "initial_pos"
KINDS: tuple[str, ...] = (GOAL, INITIAL_POS)
GOAL_FRAMES: tuple[str, ...] = ("base_link", "odom", "map")

REASON_NOT_TEXT = "not text"
REASON_EMPTY = "empty"
REASON_UNKNOWN_KIND = "unknown kind"
REASON_FIELD_COUNT = "wrong number of fields"
REASON_NOT_A_NUMBER = "not a number"
REASON_NOT_FINITE = "NaN or infinite"
REASON_UNKNOWN_FRAME = "unknown frame"
REASON_OUT_OF_RANGE = "out of range"
#: Every reason a text can be rejected for (``QrTextError.reason``).
REASONS: tuple[str, ...] = (
    REASON_NOT_TEXT,
    REASON_EMPTY,
    REASON_UNKNOWN_KIND,
    REASON_FIELD_COUNT,
    REASON_NOT_A_NUMBER,
    REASON_NOT_FINITE,
    REASON_UNKNOWN_FRAME,
    REASON_OUT_OF_RANGE,
)

_FIELDS = {GOAL: ("X", "Y", "TH", "FRAME"), INITIAL_POS: ("X", "Y", "TH")}
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_NON_FINITE_WORDS = {"nan", "inf", "infinity"}


class QrTextError(InputError):
    """A QR text that does not follow the grammar.

    ``reason`` is one of :data:`REASONS`; ``detail`` says exactly what was wrong.
    """

    def __init__(self, text: object, reason: str, detail: str) -> None:
        self.text = text
        self.reason = reason
        self.detail = detail
        super().__init__(f"QR text {_show(text)}: {detail}")


class QrGeometryError(InputError):
    """Corners that cannot give a trustworthy code pose (``reason`` says why)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(f"QR code corners: {reason}")


@dataclass(frozen=True)
class QrGoal:
    """``goal X Y TH FRAME``: navigate to (x, y, theta) in ``frame``."""

    kind: ClassVar[str] = GOAL
    x: float
    y: float
    theta: float
    frame: str

    @property
    def pose(self) -> Pose2D:
        """The goal as a pose in :attr:`frame`."""
        return Pose2D(self.x, self.y, self.theta)

    def to_text(self) -> str:
        """The canonical text; ``parse_qr_text(g.to_text()) == g``."""
        return f"{GOAL} {self.x!r} {self.y!r} {self.theta!r} {self.frame}"


@dataclass(frozen=True)
class QrInitialPose:
    """``initial_pos X Y TH``: the code lies at (x, y, theta) in ``map``."""

    kind: ClassVar[str] = INITIAL_POS
    x: float
    y: float
    theta: float

    @property
    def pose(self) -> Pose2D:
        """``map_T_code``."""
        return Pose2D(self.x, self.y, self.theta)

    def to_text(self) -> str:
        """The canonical text; ``parse_qr_text(p.to_text()) == p``."""
        return f"{INITIAL_POS} {self.x!r} {self.y!r} {self.theta!r}"


QrValue = QrGoal | QrInitialPose


def _show(text: object, limit: int = 80) -> str:
    s = repr(text)
    return s if len(s) <= limit else s[: limit - 4] + "...'"


def _number(word: str, name: str, text: str) -> float:
    if word.lower().lstrip("+-") in _NON_FINITE_WORDS:
        raise QrTextError(text, REASON_NOT_FINITE, f"{name} is {word!r}: NaN or infinite")
    if not _DECIMAL.fullmatch(word):
        hint = ""
        if "," in word:
            hint = " (use a decimal point, not a comma)"
        elif word.lower().startswith(("0x", "-0x", "+0x")):
            hint = " (hexadecimal is not allowed)"
        raise QrTextError(
            text,
            REASON_NOT_A_NUMBER,
            f"{name} is {word!r}: not a number; a decimal number is expected, e.g. 0.5{hint}",
        )
    value = float(word)
    if not math.isfinite(value):
        raise QrTextError(
            text, REASON_NOT_FINITE, f"{name} is {word!r}: NaN or infinite (it overflows)"
        )
    return value


def parse_qr_text(text: str) -> QrValue:
    """Parse a QR text strictly; raise :class:`QrTextError` naming the reason."""
    if not isinstance(text, str):
        raise QrTextError(text, REASON_NOT_TEXT, f"expected text, got {type(text).__name__}")
    words = text.split()
    if not words:
        raise QrTextError(text, REASON_EMPTY, "empty; expected 'goal ...' or 'initial_pos ...'")
    kind, args = words[0], words[1:]
    if kind not in _FIELDS:
        hint = ""
        if kind.lower() in _FIELDS:
            hint = f" (kinds are lower case: did you mean {kind.lower()!r}?)"
        raise QrTextError(
            text,
            REASON_UNKNOWN_KIND,
            f"unknown kind {kind!r}; expected 'goal' or 'initial_pos'{hint}",
        )
    names = _FIELDS[kind]
    if len(args) != len(names):
        raise QrTextError(
            text,
            REASON_FIELD_COUNT,
            f"wrong number of fields: {kind} takes {len(names)} ({' '.join(names)}), "
            f"got {len(args)}",
        )
    x, y, th = (_number(w, n, text) for w, n in zip(args[:3], names[:3], strict=True))
    far = pose_problem(x, y, th, kind)
    if far:
        raise QrTextError(text, REASON_OUT_OF_RANGE, far)
    if kind == INITIAL_POS:
        return QrInitialPose(x, y, th)
    frame = args[3]
    if frame not in GOAL_FRAMES:
        hint = ""
        if frame.lower() in GOAL_FRAMES:
            hint = f" (frames are case-sensitive: did you mean {frame.lower()!r}?)"
        raise QrTextError(
            text,
            REASON_UNKNOWN_FRAME,
            f"unknown frame {frame!r}; expected one of {', '.join(GOAL_FRAMES)}{hint}",
        )
    return QrGoal(x, y, th, frame)


def try_parse_qr_text(text: str) -> tuple[QrValue | None, str | None]:
    """``(value, None)`` for a good text, ``(None, why)`` for a bad one; never raises."""
    try:
        return parse_qr_text(text), None
    except QrTextError as exc:
        return None, exc.detail


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class CameraModel:
    """The floor camera: image size, floor scale and where the rotation axis appears.

    ``base_to_pixel`` and ``pixel_to_base`` are exact inverses; pixel coordinates are
    OpenCV's (pixel centres at integers, u to the right, v down).
    """

    width: int = 640
    height: int = 480
    meters_per_pixel: float = 0.0008125
    axis_u: float = 320.0
    axis_v: float = 258.0

    def __post_init__(self) -> None:
        bad = []
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, numbers.Integral) and v > 0):
                bad.append(f"{name} must be a positive integer, got {v!r}")
        s = self.meters_per_pixel
        if not (isinstance(s, numbers.Real) and math.isfinite(s) and s > 0):
            bad.append(f"meters_per_pixel must be a positive number, got {s!r}")
        for name in ("axis_u", "axis_v"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v)):
                bad.append(f"{name} must be a finite number, got {v!r}")
        if bad:
            raise InputError("CameraModel: " + "; ".join(bad))

    @classmethod
    def from_profile(cls, profile: Any) -> CameraModel:
        """From a robot profile (``profile.camera``) or its camera section (a mapping)."""
        cam: Mapping[str, Any] = getattr(profile, "camera", profile)
        u0, v0 = cam["robot_axis_pixel"]
        return cls(
            width=int(cam["width"]),
            height=int(cam["height"]),
            meters_per_pixel=float(cam["meters_per_pixel"]),
            axis_u=float(u0),
            axis_v=float(v0),
        )

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.width, self.height

    def pixel_to_base(self, uv: ArrayLike) -> NDArray[np.float64]:
        """``(..., 2)`` pixels (u, v) → floor points (x, y) in ``base_link``."""
        p = np.asarray(uv, dtype=float)
        s = self.meters_per_pixel
        return np.stack([(self.axis_v - p[..., 1]) * s, (self.axis_u - p[..., 0]) * s], axis=-1)

    def base_to_pixel(self, xy: ArrayLike) -> NDArray[np.float64]:
        """``(..., 2)`` floor points (x, y) in ``base_link`` → pixels (u, v)."""
        p = np.asarray(xy, dtype=float)
        s = self.meters_per_pixel
        return np.stack([self.axis_u - p[..., 1] / s, self.axis_v - p[..., 0] / s], axis=-1)

    def base_to_pixel_matrix(self) -> NDArray[np.float64]:
        """3x3 homogeneous matrix of :meth:`base_to_pixel` (a reflection and scale)."""
        s = self.meters_per_pixel
        return np.array([[0.0, -1.0 / s, self.axis_u], [-1.0 / s, 0.0, self.axis_v], [0, 0, 1.0]])


# --------------------------------------------------------------------------- geometry


def _corners(corners: ArrayLike) -> NDArray[np.float64]:
    try:
        c = np.asarray(corners, dtype=float)
    except (TypeError, ValueError):
        raise QrGeometryError("corners must be 4 (u, v) pixel pairs") from None
    if c.shape != (4, 2):
        raise QrGeometryError(f"corners must be 4 (u, v) pixel pairs, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise QrGeometryError("corners contain NaN or infinite values")
    return c


def code_pose_in_base_link(corners: ArrayLike, camera: CameraModel) -> Pose2D:
    """``base_link_T_code`` from the corners (top-left first, clockwise on screen).

    Centre = mean of the corners; heading = direction from the centre to the
    midpoint of the top edge (corners 0 and 1), both in ``base_link``.
    """
    p = camera.pixel_to_base(_corners(corners))
    centre = p.mean(axis=0)
    d = 0.5 * (p[0] + p[1]) - centre
    return Pose2D(float(centre[0]), float(centre[1]), math.atan2(d[1], d[0]))


def code_pose_covariance(
    corners: ArrayLike, camera: CameraModel, sigma_px: float = 0.5
) -> NDArray[np.float64]:
    """3x3 covariance of :func:`code_pose_in_base_link` for corner noise ``sigma_px``.

    First-order propagation with independent corner coordinates: ``J σ² Jᵀ`` where
    J (3x8) is the derivative of (x, y, θ) with respect to (u0, v0, ..., u3, v3).
    """
    p = camera.pixel_to_base(_corners(corners))
    s = camera.meters_per_pixel
    d = 0.5 * (p[0] + p[1]) - p.mean(axis=0)
    r2 = float(d @ d)
    if r2 <= 0.0:
        raise QrGeometryError("degenerate corners: the top edge midpoint is the centre")
    # d(x_b, y_b)/d(u, v) = [[0, -s], [-s, 0]]
    dpix = np.array([[0.0, -s], [-s, 0.0]])
    J = np.zeros((3, 8))
    dtheta_dd = np.array([-d[1], d[0]]) / r2
    weights = (0.25, 0.25, -0.25, -0.25)  # d = (p0 + p1 - p2 - p3) / 4
    for i in range(4):
        J[0:2, 2 * i : 2 * i + 2] = 0.25 * dpix
        J[2, 2 * i : 2 * i + 2] = weights[i] * (dtheta_dd @ dpix)
    return (sigma_px**2) * (J @ J.T)


def robot_pose_from_code(code_in_map: Pose2D, code_in_base: Pose2D) -> Pose2D:
    """``map_T_robot = map_T_code · (base_link_T_code)⁻¹``."""
    return code_in_map.compose(code_in_base.inverse())


def robot_pose_covariance(
    code_in_map: Pose2D,
    code_in_base: Pose2D,
    code_in_base_cov: ArrayLike,
    code_in_map_cov: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """3x3 covariance of :func:`robot_pose_from_code`.

    With ``θ_r = θ_m - θ_b`` and ``t_r = t_m - R(θ_r)·t_b`` the Jacobians are
    ``∂(t_r, θ_r)/∂(t_b, θ_b) = [[-R(θ_r), R'(θ_r)·t_b], [0, -1]]`` and, for the map
    pose, ``[[I, -R'(θ_r)·t_b], [0, 1]]``. The map pose is exact unless
    ``code_in_map_cov`` (e.g. how well the code was placed) is given.
    """
    th_r = code_in_map.theta - code_in_base.theta
    c, s = math.cos(th_r), math.sin(th_r)
    R = np.array([[c, -s], [s, c]])
    dR = np.array([[-s, -c], [c, -s]])
    tb = np.array([code_in_base.x, code_in_base.y])
    Jb = np.zeros((3, 3))
    Jb[0:2, 0:2] = -R
    Jb[0:2, 2] = dR @ tb
    Jb[2, 2] = -1.0
    cov = Jb @ np.asarray(code_in_base_cov, dtype=float) @ Jb.T
    if code_in_map_cov is not None:
        Jm = np.eye(3)
        Jm[0:2, 2] = -(dR @ tb)
        cov = cov + Jm @ np.asarray(code_in_map_cov, dtype=float) @ Jm.T
    return cov


def _segments_cross(a: NDArray, b: NDArray, c: NDArray, d: NDArray) -> bool:
    def orient(p: NDArray, q: NDArray, r: NDArray) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    return orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0


def check_corners(
    corners: ArrayLike,
    camera: CameraModel | None = None,
    expected_side: float | None = None,
    *,
    min_side_px: float = 21.0,
    side_ratio: float = 1.25,
    max_angle_error: float = math.radians(15.0),
    size_tolerance: float = 0.15,
) -> str | None:
    """Why these corners cannot give a trustworthy pose, or None when they can.

    Refused: not 4 finite points; self-intersecting; counter-clockwise on screen
    (a mirrored image: it would give a reflected heading); not convex; not roughly
    square (sides differing by more than ``side_ratio``, corner angles off 90° by
    more than ``max_angle_error``); smaller than ``min_side_px`` (a version-1 code
    has 21 modules, so less than a pixel per module); outside the image; and, with
    ``expected_side`` (metres, needs ``camera``), a size off by more than
    ``size_tolerance`` (a code printed at another size, or not lying on the floor).
    """
    try:
        c = _corners(corners)
    except QrGeometryError as exc:
        return exc.reason
    if _segments_cross(c[0], c[1], c[2], c[3]) or _segments_cross(c[1], c[2], c[3], c[0]):
        return "self-intersecting corners (not a quadrilateral)"
    u, v = c[:, 0], c[:, 1]
    area2 = float(np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v))
    if area2 < 0:
        return (
            "mirrored: the corners run counter-clockwise on screen; a mirrored image "
            "gives a reflected heading"
        )
    if area2 == 0:
        return "degenerate corners (zero area)"
    e = np.roll(c, -1, axis=0) - c  # edge i: corner i -> i+1
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    if np.any(cross <= 0):
        return "not convex"
    sides = np.hypot(e[:, 0], e[:, 1])
    if sides.min() < min_side_px:
        return f"too small: a side is {sides.min():.1f} px (at least {min_side_px:g} px needed)"
    if sides.max() / sides.min() > side_ratio:
        return (
            f"not square: sides from {sides.min():.1f} to {sides.max():.1f} px "
            f"(ratio above {side_ratio:g})"
        )
    cosines = -np.sum(e * np.roll(e, -1, axis=0), axis=1) / (sides * np.roll(sides, -1))
    angles = np.arccos(np.clip(cosines, -1.0, 1.0))
    worst = float(np.max(np.abs(angles - math.pi / 2)))
    if worst > max_angle_error:
        return (
            f"not square: a corner angle is {math.degrees(math.pi / 2 + worst):.0f} or "
            f"{math.degrees(math.pi / 2 - worst):.0f} deg (90 +/- "
            f"{math.degrees(max_angle_error):.0f} expected)"
        )
    if camera is not None:
        outside = (u < -0.5) | (u > camera.width - 0.5) | (v < -0.5) | (v > camera.height - 0.5)
        if np.any(outside):
            return "a corner lies outside the image"
        if expected_side is not None:
            side_m = float(sides.mean()) * camera.meters_per_pixel
            if abs(side_m / expected_side - 1.0) > size_tolerance:
                return (
                    f"wrong size: the code is {side_m * 1000:.1f} mm across, expected "
                    f"{expected_side * 1000:.1f} mm (printed at another size, or not on "
                    "the floor)"
                )
    return None


@dataclass(frozen=True, eq=False)
class CodeMeasurement:
    """A code's pose in ``base_link`` with its covariance and its side length (m)."""

    pose: Pose2D
    covariance: NDArray[np.float64]
    side: float


def measure_code(
    corners: ArrayLike,
    camera: CameraModel,
    sigma_px: float = 0.5,
    expected_side: float | None = None,
) -> CodeMeasurement:
    """Check the corners (:func:`check_corners`) and measure the code's pose.

    Raises :class:`QrGeometryError` with the reason when the corners are implausible.
    """
    why = check_corners(corners, camera, expected_side)
    if why is not None:
        raise QrGeometryError(why)
    c = _corners(corners)
    sides = np.hypot(*(np.roll(c, -1, axis=0) - c).T)
    return CodeMeasurement(
        pose=code_pose_in_base_link(c, camera),
        covariance=code_pose_covariance(c, camera, sigma_px),
        side=float(sides.mean()) * camera.meters_per_pixel,
    )


# --------------------------------------------------------------------------- orientation


def _bch_format(data: int) -> int:
    """The 15-bit format word of 5 data bits: BCH(15, 5), generator 0x537."""
    v = data << 10
    for bit in range(14, 9, -1):
        if v & (1 << bit):
            v ^= 0x537 << (bit - 10)
    return (data << 10) | v


#: The 32 valid format words, after the standard mask 101010000010010.
FORMAT_WORDS: NDArray[np.int64] = np.array([_bch_format(d) ^ 0x5412 for d in range(32)])
# Copy 1 of the format bits, around the top-left finder, as (row, col), MSB first.
_FORMAT1 = ((8, 0), (8, 1), (8, 2), (8, 3), (8, 4), (8, 5), (8, 7), (8, 8),
            (7, 8), (5, 8), (4, 8), (3, 8), (2, 8), (1, 8), (0, 8))  # fmt: skip


def _format_distance(dark: NDArray[np.bool_]) -> int:
    """Bit errors of the two format-info copies against the nearest valid words."""
    n = dark.shape[0]
    copy2 = [(n - 1 - i, 8) for i in range(7)] + [(8, n - 8 + i) for i in range(8)]
    total = 0
    for cells in (_FORMAT1, copy2):
        word = 0
        for r, c in cells:
            word = (word << 1) | int(dark[r, c])
        total += min(bin(word ^ int(w)).count("1") for w in FORMAT_WORDS)
    return total


def symbol_is_mirrored(modules: ArrayLike, margin: int = 2) -> bool | None:
    """Whether a sampled symbol (N×N, dark < 128) was read from a mirrored image.

    ``modules`` is the grid as the detector oriented it (its corner 0 top-left). A
    mirrored code still shows its finder patterns at three corners, so corner
    order cannot reveal it; the format information can: read in the detector's
    orientation it is a valid BCH word, read transposed it is not (and the other
    way round for a mirror image). None when the two readings are too close
    (within ``margin`` bit errors) to tell, or the grid is not a QR symbol size.
    """
    m = np.asarray(modules)
    n = m.shape[0] if m.ndim == 2 else 0
    if m.ndim != 2 or m.shape[1] != n or n < 21 or (n - 17) % 4:
        return None
    dark = m < 128
    normal, transposed = _format_distance(dark), _format_distance(dark.T)
    if transposed + margin <= normal:
        return True
    if normal + margin <= transposed:
        return False
    return None


#: OpenCV's error correction levels by name (L: 7 %, M: 15 %, Q: 25 %, H: 30 %).
CORRECTION_LEVELS: dict[str, int] = {"L": 0, "M": 1, "Q": 2, "H": 3}


def qr_modules(text: str, correction: str = "L") -> NDArray[np.uint8]:
    """The QR symbol of ``text`` as N×N modules (0 dark, 255 light), no quiet zone.

    Level L (the default) gives the fewest, largest modules for a given print size,
    which is what a 640 × 480 camera seeing a 6 cm code needs most.
    """
    if correction not in CORRECTION_LEVELS:
        raise InputError(
            f"error correction must be one of {', '.join(CORRECTION_LEVELS)}, got {correction!r}"
        )
    if not isinstance(text, str) or not text:
        raise InputError(f"cannot encode {text!r}: a QR code needs a non-empty text")
    params = cv2.QRCodeEncoder.Params()
    params.correction_level = CORRECTION_LEVELS[correction]
    try:
        q = cv2.QRCodeEncoder.create(params).encode(text)
    except cv2.error as exc:
        raise InputError(f"cannot encode {_show(text)} as a QR code: {exc}") from None
    if q is None or q.size == 0 or not np.any(q < 128):
        raise InputError(f"cannot encode {_show(text)} as a QR code (too long?)")
    # OpenCV's encoder adds a border of light modules; cut it to the symbol itself.
    dark = np.argwhere(q < 128)
    (r0, c0), (r1, c1) = dark.min(axis=0), dark.max(axis=0)
    return np.ascontiguousarray(q[r0 : r1 + 1, c0 : c1 + 1])


# --------------------------------------------------------------------------- reading


def _rounded(values: Sequence[float], nd: int = 6) -> list[float]:
    return [round(float(v), nd) for v in values]


@dataclass(frozen=True, eq=False)
class QrReading:
    """Everything one code in one frame tells: its text, pose and, for an
    ``initial_pos`` code, the robot's pose in ``map``.

    ``error`` is why the reading cannot be used (bad text; for ``initial_pos`` also
    bad geometry), None when it can. ``pose_error`` is why there is no code pose; a
    goal code only needs its text, so for it a pose error is not an error.
    """

    text: str
    value: QrValue | None = None
    corners: NDArray[np.float64] | None = None
    code_in_base: Pose2D | None = None
    code_in_base_cov: NDArray[np.float64] | None = None
    robot_in_map: Pose2D | None = None
    robot_in_map_cov: NDArray[np.float64] | None = None
    error: str | None = None
    pose_error: str | None = None
    flags: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """True when the reading can be acted on."""
        return self.error is None

    @property
    def kind(self) -> str | None:
        """``"goal"``, ``"initial_pos"``, or None for a malformed text."""
        return None if self.value is None else self.value.kind

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: text, kind, corners, code_in_base_link, robot_in_map, goal,
        error, plus pose_error, the standard deviations and flags."""

        def pose(p: Pose2D | None) -> list[float] | None:
            return None if p is None else _rounded(p)

        def std(cov: NDArray | None) -> list[float] | None:
            return None if cov is None else _rounded(np.sqrt(np.diag(cov)), 7)

        goal = None
        if isinstance(self.value, QrGoal):
            g = self.value
            goal = [g.x, g.y, g.theta, g.frame]
        return {
            "text": self.text,
            "kind": self.kind,
            "corners": None if self.corners is None else [_rounded(c, 3) for c in self.corners],
            "code_in_base_link": pose(self.code_in_base),
            "code_in_base_link_std": std(self.code_in_base_cov),
            "robot_in_map": pose(self.robot_in_map),
            "robot_in_map_std": std(self.robot_in_map_cov),
            "goal": goal,
            "error": self.error,
            "pose_error": self.pose_error,
            "flags": list(self.flags),
        }


def read_code(
    text: str,
    corners: ArrayLike | None,
    camera: CameraModel,
    *,
    sigma_px: float = 0.5,
    expected_side: float | None = None,
    mirrored: bool | None = None,
    visible: float | None = None,
    min_visible: float = 0.95,
    image_size: tuple[int, int] | None = None,
) -> QrReading:
    """Parse the text and measure the code; never raises.

    ``mirrored`` (from :func:`symbol_is_mirrored`) and ``visible`` (the fraction of
    the code's quiet zone seen, from the detector) refuse a pose from a mirrored
    or partly hidden code; ``image_size`` (w, h) refuses one from an image that is
    not a camera frame of :attr:`CameraModel.size`.
    """
    value, why = try_parse_qr_text(text)
    pose_error: str | None = None
    flags: list[str] = []
    measurement: CodeMeasurement | None = None
    corner_array = None
    if corners is None:
        pose_error = "no corners"
    else:
        try:
            corner_array = _corners(corners)
        except QrGeometryError as exc:
            pose_error = exc.reason
    if pose_error is None and image_size is not None and tuple(image_size) != camera.size:
        pose_error = (
            f"the image is {image_size[0]}x{image_size[1]} px, not a {camera.width}x"
            f"{camera.height} camera frame, so pixel positions do not map to the floor"
        )
    if pose_error is None and mirrored:
        flags.append("mirrored")
        pose_error = "mirrored image: the code decodes but its heading would be reflected"
    if pose_error is None and visible is not None and visible < min_visible:
        flags.append("partly_hidden")
        pose_error = (
            f"partly hidden: only {100 * visible:.0f} % of the quiet zone around the code "
            "is visible (robot parts or the image edge cover the rest)"
        )
    if pose_error is None:
        try:
            measurement = measure_code(corner_array, camera, sigma_px, expected_side)
        except QrGeometryError as exc:
            pose_error = exc.reason
    robot = robot_cov = None
    error = why
    if isinstance(value, QrInitialPose):
        if measurement is None:
            error = f"no robot pose: {pose_error}"
        else:
            robot = robot_pose_from_code(value.pose, measurement.pose)
            robot_cov = robot_pose_covariance(value.pose, measurement.pose, measurement.covariance)
    return QrReading(
        text=text,
        value=value,
        corners=corner_array,
        code_in_base=None if measurement is None else measurement.pose,
        code_in_base_cov=None if measurement is None else measurement.covariance,
        robot_in_map=robot,
        robot_in_map_cov=robot_cov,
        error=error,
        pose_error=pose_error,
        flags=tuple(flags),
    )
