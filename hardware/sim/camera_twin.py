"""The floor camera's twin: 640 × 480 frames of the QR codes under the robot.

Each frame is made like the real one, in this order:

1. the floor: mid grey with a seeded low-frequency texture (fixed in the image);
2. every code in view, drawn from its own modules (:func:`nav_stack.qr.qr_modules`,
   error correction L, a white quiet zone of 4 modules; the symbol ``size`` excludes the
   quiet zone), rendered once per code at twice the camera's resolution and placed
   with one ``cv2.warpAffine`` through the exact chain
   ``pixel ← base_link ← code``: ``base_link_T_code = map_T_base⁻¹ · map_T_code`` and
   the inverse of mission.md's ``x = (v0 - v)·s, y = (u0 - u)·s``. So
   :func:`nav_stack.qr.code_pose_in_base_link` on the true corners gives back the
   true pose;
3. motion blur: the code is drawn at sub-poses spread over the exposure along the
   robot's arc (constant v, ω) and averaged, so translation smears along the
   image direction of motion (``v·T/s`` px) and rotation smears more far from the
   axis; the frame shows the mid-exposure pose;
4. the robot's own parts (bumper, wheels, case) as fixed dark polygons
   (``occluders``), then lens blur (Gaussian, ``optics_sigma`` px) and seeded
   Gaussian noise (``noise_std`` grey levels).

Reference occluders (my estimate of the reference robot, see
:data:`REFERENCE_OCCLUDERS`): the bumper covers the rows above v = 110 (floor more
than 0.12 m ahead of the axle), the wheels and gearboxes the columns left of
u = 150 and right of u = 490 (|y| > 0.14 m), the case the rows below v = 400
(0.115 m behind the axle). The free window is 340 × 290 px (0.28 m × 0.24 m); a
60 mm code with its quiet zone needs about 98 px, so after a stop it is often cut
by the window's edge, as on the real robot.

:class:`CameraTwin` is also a :class:`~hardware.camera.driver.FrameSource`: with a
``pose_source`` (the true robot pose in map) and a clock, :meth:`CameraTwin.latest`
takes a new frame at the camera's rate (a :class:`TwinFrame`, painted when its image
is first read: by the QR decode's thread in a run).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from navexec.hardware.camera.driver import CameraHealth, Frame
from navexec.nav_stack.clock import Clock
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.qr import CameraModel, qr_modules

QUIET_ZONE_MODULES = 4
_SUPERSAMPLE = 2.0


@runtime_checkable
class FloorCodeLike(Protocol):
    """A QR code lying on the floor (``hardware.sim.world.FloorCode`` fits).

    ``pose``: the code's centre in map, its heading the code's own "up" (+x, from
    its centre to its top edge midpoint); ``size``: side of the printed symbol (m),
    quiet zone excluded.
    """

    @property
    def text(self) -> str: ...

    @property
    def pose(self) -> Pose2D: ...

    @property
    def size(self) -> float: ...


@dataclass(frozen=True)
class Occluder:
    """A part of the robot seen by the camera: a pixel polygon and its grey level."""

    name: str
    polygon: tuple[tuple[float, float], ...]
    level: float = 40.0


#: The reference robot's parts in the camera view (pixels); see the module docstring.
REFERENCE_OCCLUDERS: tuple[Occluder, ...] = (
    Occluder("bumper", ((0, 0), (640, 0), (640, 100), (490, 110), (150, 110), (0, 100)), 55.0),
    Occluder("left wheel", ((0, 100), (150, 110), (150, 400), (0, 420)), 25.0),
    Occluder("right wheel", ((640, 100), (640, 420), (490, 400), (490, 110)), 25.0),
    Occluder(
        "case", ((0, 420), (150, 400), (490, 400), (640, 420), (640, 480), (0, 480)), 65.0
    ),
)
#: The free window the reference occluders leave: (u_min, v_min, u_max, v_max) px.
REFERENCE_FREE_WINDOW: tuple[int, int, int, int] = (150, 110, 490, 400)


@dataclass(frozen=True, eq=False)
class _Sprite:
    """A code rendered once: (value, alpha) float32 and its pixel ↔ code-frame scale."""

    image: np.ndarray  # (H, W, 2): paper/ink level, 1.0 alpha
    px_per_m: float
    half_extent: float  # half side including the quiet zone (m)


def _exp_twist(v: float, w: float, t: float) -> Pose2D:
    """Where the robot is after ``t`` s at constant (v, ω), in its starting frame."""
    th = w * t
    if abs(th) < 1e-9:
        return Pose2D(v * t, 0.0, th)
    r = v / w
    return Pose2D(r * math.sin(th), r * (1.0 - math.cos(th)), th)


def _blur_radius(sigma: float) -> int:
    """Half the kernel size OpenCV's GaussianBlur takes for ``sigma`` on float images."""
    return (round(sigma * 4 * 2 + 1) | 1) // 2


class CameraTwin:
    """Renders what the floor camera sees of ``codes`` from a robot pose in map."""

    def __init__(
        self,
        codes: Sequence[FloorCodeLike],
        camera: CameraModel | None = None,
        seed: int = 0,
        noise_std: float = 2.0,
        occluders: Sequence[Occluder] | None = REFERENCE_OCCLUDERS,
        optics_sigma: float = 0.6,
        motion_blur: bool = True,
        color: bool = False,
        paper: float = 215.0,
        ink: float = 35.0,
        floor_level: float = 118.0,
        floor_contrast: float = 14.0,
        pose_source: Callable[[], Pose2D] | None = None,
        velocity_source: Callable[[], tuple[float, float]] | None = None,
        clock: Clock | None = None,
        fps: float = 30.0,
        exposure: float = 1.0 / 30.0,
    ) -> None:
        self.codes = list(codes)
        for i, c in enumerate(self.codes):
            if not (isinstance(c.text, str) and c.text and float(c.size) > 0):
                raise ValueError(f"code {i}: needs a non-empty text and a size > 0, got {c!r}")
        self.camera = camera or CameraModel()
        self.noise_std = float(noise_std)
        self.optics_sigma = float(optics_sigma)
        self.motion_blur = motion_blur
        self.color = color
        self.paper, self.ink = float(paper), float(ink)
        self.occluders = tuple(occluders or ())
        self.pose_source = pose_source
        self.velocity_source = velocity_source
        self.clock = clock
        self.fps = float(fps)
        self.exposure = float(exposure)
        self._rng = np.random.default_rng(seed)
        w, h = self.camera.width, self.camera.height
        self._floor = self._make_floor(floor_level, floor_contrast)
        self._noise = [
            self.noise_std * self._rng.normal(0.0, 1.0, (h + 32, w + 32)).astype(np.float32)
            for _ in range(4)
        ]
        self._mask = np.zeros((h, w), np.uint8)
        self._occ = np.zeros((h, w), np.float32)
        for occ in self.occluders:
            poly = np.rint(np.asarray(occ.polygon, dtype=float)).astype(np.int32)
            cv2.fillPoly(self._mask, [poly], 1)
            cv2.fillPoly(self._occ, [poly], float(occ.level))
        if self.occluders:  # a little shading so the parts are not flat
            self._occ += self._floor - self._floor.mean()
        self._occ_mask = self._mask.astype(bool)
        self._sprites: dict[tuple[str, float], _Sprite] = {}
        self._bare: np.ndarray | None = None  # the blurred floor with no code in view
        self._floor_occ: np.ndarray = self._floor  # the floor and the parts (unblurred)
        # the last frame's code rows: (pose/speeds/exposure key, codes, rows)
        self._rows_cache: tuple[tuple[str, ...], tuple[FloorCodeLike, ...],
                                tuple[int, np.ndarray] | None] | None = None
        self._failed: str | None = None
        self._frame: Frame | None = None
        self._frame_index: int | None = None
        self._seq = 0
        self._lock = threading.RLock()  # the caches below, for a painting thread

    # -- rendering -------------------------------------------------------------------
    def _make_floor(self, level: float, contrast: float) -> np.ndarray:
        w, h = self.camera.width, self.camera.height
        coarse = self._rng.normal(0.0, 1.0, (max(2, h // 60), max(2, w // 60))).astype(np.float32)
        fine = self._rng.normal(0.0, 1.0, (max(2, h // 8), max(2, w // 8))).astype(np.float32)
        floor = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC) * contrast
        floor += cv2.resize(fine, (w, h), interpolation=cv2.INTER_CUBIC) * (0.25 * contrast)
        return (floor + level).astype(np.float32)

    def sprite(self, code: FloorCodeLike) -> _Sprite:
        """The code rendered once at twice the camera's resolution (cached)."""
        key = (code.text, float(code.size))
        sp = self._sprites.get(key)
        if sp is not None:
            return sp
        core = qr_modules(code.text)
        n = core.shape[0]
        q = QUIET_ZONE_MODULES
        full = cv2.copyMakeBorder(core, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
        m = full.shape[0]
        extent = m * code.size / n  # side including the quiet zone (m)
        side = max(8, round(extent / self.camera.meters_per_pixel * _SUPERSAMPLE))
        big = cv2.resize(full, (m * 16, m * 16), interpolation=cv2.INTER_NEAREST)
        small = cv2.resize(big, (side, side), interpolation=cv2.INTER_AREA).astype(np.float32)
        value = self.ink + (small / 255.0) * (self.paper - self.ink)
        image = np.dstack([value, np.ones_like(value)]).astype(np.float32)
        sp = _Sprite(image, side / extent, 0.5 * extent)
        self._sprites[key] = sp
        return sp

    def code_corners(self, code: FloorCodeLike, robot_pose: Pose2D) -> np.ndarray:
        """The true corners (pixels) of ``code``'s symbol: top-left first, clockwise on
        screen, as the detector reports them."""
        h = 0.5 * float(code.size)
        local = np.array([[h, h], [h, -h], [-h, -h], [-h, h]])
        base_T_code = robot_pose.inverse().compose(code.pose)
        return self.camera.base_to_pixel(base_T_code.transform_points(local))

    def _affine(self, sp: _Sprite, base_T_code: Pose2D) -> np.ndarray:
        """3x3 map from sprite pixels (j, i) to camera pixels (u, v)."""
        c = 0.5 * (sp.image.shape[0] - 1)
        k = sp.px_per_m
        sprite_to_code = np.array([[0.0, -1.0 / k, c / k], [-1.0 / k, 0.0, c / k], [0, 0, 1.0]])
        return self.camera.base_to_pixel_matrix() @ base_T_code.as_matrix() @ sprite_to_code

    def _draw_code(
        self,
        img: np.ndarray,
        code: FloorCodeLike,
        robot_pose: Pose2D,
        velocity: tuple[float, float],
        exposure: float,
    ) -> tuple[int, int, int, int] | None:
        """Draw ``code`` into ``img``; the pixel box ``(x0, y0, x1, y1)`` it touched."""
        sp = self.sprite(code)
        base_T_code = robot_pose.inverse().compose(code.pose)
        s = self.camera.meters_per_pixel
        w, h = self.camera.width, self.camera.height
        reach = math.hypot(base_T_code.x, base_T_code.y) + sp.half_extent * math.sqrt(2.0)
        v, om = velocity
        smear = 0.0
        if self.motion_blur and exposure > 0:
            smear = (abs(v) + abs(om) * reach) * exposure / s  # px at the code's far corner
        k = int(min(32, max(1, math.ceil(smear / 0.5) + 1))) if smear > 0.25 else 1
        poses = [base_T_code]
        if k > 1:
            ts = (np.arange(k) + 0.5) / k * exposure - 0.5 * exposure
            poses = [_exp_twist(v, om, float(t)).inverse().compose(base_T_code) for t in ts]
        # Bounding box of the drawn square over the exposure.
        he = sp.half_extent
        square = np.array([[he, he], [he, -he], [-he, -he], [-he, he]])
        pix = np.concatenate([self.camera.base_to_pixel(p.transform_points(square)) for p in poses])
        x0, y0 = np.floor(pix.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(pix.max(axis=0)).astype(int) + 2
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 <= x0 or y1 <= y0:
            return None
        acc = np.zeros((y1 - y0, x1 - x0, 2), np.float32)
        shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        for p in poses:
            A = (shift @ self._affine(sp, p))[:2]
            acc += cv2.warpAffine(
                sp.image, A, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT, borderValue=(0.0, 0.0, 0.0, 0.0),
            )  # fmt: skip
        if k > 1:
            acc /= k
        roi = img[y0:y1, x0:x1]
        roi *= 1.0 - acc[:, :, 1]
        roi += acc[:, :, 0]
        return int(x0), int(y0), int(x1), int(y1)

    def codes_in_view(self, robot_pose: Pose2D) -> list[FloorCodeLike]:
        """The codes whose square (with quiet zone) reaches into the image."""
        s = self.camera.meters_per_pixel
        w, h = self.camera.width, self.camera.height
        out = []
        inv = robot_pose.inverse()
        for code in self.codes:
            b = inv.compose(code.pose)
            u, v = self.camera.base_to_pixel([b.x, b.y])
            r = self.sprite(code).half_extent * math.sqrt(2.0) / s + 2.0
            if -r < u < w + r and -r < v < h + r:
                out.append(code)
        return out

    def render(
        self,
        robot_pose: Pose2D,
        velocity: tuple[float, float] = (0.0, 0.0),
        exposure: float | None = None,
    ) -> np.ndarray:
        """One frame: (480, 640) uint8 grey, or (480, 640, 3) BGR with ``color``.

        ``robot_pose`` is the true ``map_T_base_link`` at mid-exposure; ``velocity``
        the robot's (v m/s, ω rad/s) for motion blur.
        """
        return self._paint(self._shoot(robot_pose, velocity, exposure))

    def _shoot(self, robot_pose: Pose2D, velocity: tuple[float, float],
               exposure: float | None) -> _Shot:
        """What a frame taken now depends on: the pose, the speeds, the codes in view
        and its draw of the noise (the random stream is used here, in frame order, so
        when and whether the pixels are made changes no frame)."""
        exposure = self.exposure if exposure is None else float(exposure)
        with self._lock:
            codes = tuple(self.codes_in_view(robot_pose))
        noise = None
        if self.noise_std > 0:
            bank = int(self._rng.integers(len(self._noise)))
            dy, dx = (int(i) for i in self._rng.integers(0, 32, 2))
            noise = (bank, dy, dx)
        return _Shot(robot_pose, (float(velocity[0]), float(velocity[1])), exposure,
                     codes, noise)

    def _paint(self, shot: _Shot) -> np.ndarray:
        """The pixels of ``shot`` (thread-safe: the decode thread paints the frames it
        reads)."""
        with self._lock:
            return self._paint_locked(shot)

    def _paint_locked(self, shot: _Shot) -> np.ndarray:
        codes, robot_pose, velocity = shot.codes, shot.pose, shot.velocity
        base = self._bare_floor()
        strip = (self._code_rows(codes, robot_pose, velocity, shot.exposure)
                 if codes else None)
        noise = None
        if shot.noise is not None:
            bank, dy, dx = shot.noise
            h, w = base.shape
            # the banks are scaled by noise_std
            noise = self._noise[bank][dy : dy + h, dx : dx + w]
        out = base + noise if noise is not None else base.copy()
        if strip is not None:  # the rows the codes changed
            wa, rows = strip
            wb = wa + len(rows)
            out[wa:wb] = rows + noise[wa:wb] if noise is not None else rows
        out += 0.5
        np.clip(out, 0.0, 255.0, out=out)
        img = out.astype(np.uint8)
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if self.color else img

    def _bare_floor(self) -> np.ndarray:
        """The floor, the robot's parts and the lens blur with no code in view (made
        once: every frame starts from it)."""
        if self._bare is None:
            img = self._floor.copy()
            if self.occluders:
                np.copyto(img, self._occ, where=self._occ_mask)
            self._floor_occ = img.copy()
            if self.optics_sigma > 0:
                img = cv2.GaussianBlur(img, (0, 0), self.optics_sigma)
            self._bare = img
        return self._bare

    def _code_rows(
        self, codes: Sequence[FloorCodeLike], robot_pose: Pose2D,
        velocity: tuple[float, float], exposure: float,
    ) -> tuple[int, np.ndarray] | None:
        """:meth:`_draw_codes`, kept for the next frame: a robot standing still over
        a code (the same pose, speeds and codes, to the bit) gets the same rows."""
        key = tuple(float(v).hex() for v in (*robot_pose, *velocity, exposure,
                                               self.optics_sigma, self.motion_blur))
        cached = self._rows_cache
        if (cached is not None and cached[0] == key and len(cached[1]) == len(codes)
                and all(a is b for a, b in zip(cached[1], codes, strict=True))):
            return cached[2]
        rows = self._draw_codes(codes, robot_pose, velocity, exposure)
        self._rows_cache = (key, tuple(codes), rows)
        return rows

    def _draw_codes(
        self, codes: Sequence[FloorCodeLike], robot_pose: Pose2D,
        velocity: tuple[float, float], exposure: float,
    ) -> tuple[int, np.ndarray] | None:
        """The rows of the frame that ``codes`` change (before the noise): the first
        row's index and the rows, or None when no code reaches into the image.

        The frame is the floor and the robot's parts with the codes drawn between them,
        then blurred. Only the rows the codes touch differ from the bare floor, so only
        a strip of full rows round them is blurred (the lens blur of a full-width strip
        gives the whole image's pixels bit for bit, but for its border rows, which are
        cut off)."""
        img = self._floor_occ.copy()  # the parts are drawn again over each code's box
        boxes = [b for b in (self._draw_code(img, code, robot_pose, velocity, exposure)
                             for code in codes) if b is not None]
        if not boxes:
            return None
        for x0, y0, x1, y1 in boxes:
            if self.occluders:
                np.copyto(img[y0:y1, x0:x1], self._occ[y0:y1, x0:x1],
                          where=self._occ_mask[y0:y1, x0:x1])
        ya = min(b[1] for b in boxes)
        yb = max(b[3] for b in boxes)
        if self.optics_sigma <= 0:
            return ya, img[ya:yb]
        h = img.shape[0]
        r = _blur_radius(self.optics_sigma) + 2
        wa, wb = max(0, ya - r), min(h, yb + r)  # rows the codes change after the blur
        sa, sb = max(0, wa - r), min(h, wb + r)  # and the rows they are made from
        strip = cv2.GaussianBlur(img[sa:sb], (0, 0), self.optics_sigma)
        return wa, strip[wa - sa : wb - sa]

    # -- FrameSource -------------------------------------------------------------------
    @property
    def health(self) -> CameraHealth:
        """``OK`` with a pose source, ``DISCONNECTED`` after :meth:`fail`, else
        ``OFFLINE``."""
        if self._failed is not None:
            return CameraHealth.DISCONNECTED
        if self.pose_source is None or self.clock is None:
            return CameraHealth.OFFLINE
        return CameraHealth.OK

    @property
    def last_error(self) -> str | None:
        """Why the twin gives no new frames (after :meth:`fail`)."""
        return self._failed

    def fail(self, message: str = "camera twin unplugged") -> None:
        """Pretend the camera disappeared: :meth:`latest` keeps the last frame."""
        self._failed = message

    def restore(self) -> None:
        """Undo :meth:`fail`."""
        self._failed = None

    def latest(self) -> Frame | None:
        """The frame of the current camera period, rendered on first request."""
        if self.pose_source is None or self.clock is None or self._failed is not None:
            return self._frame
        index = math.floor(self.clock.now() * self.fps + 1e-9)
        if index != self._frame_index:
            velocity = self.velocity_source() if self.velocity_source else (0.0, 0.0)
            shot = self._shoot(self.pose_source(), velocity, None)
            self._seq += 1
            self._frame = TwinFrame(index / self.fps, self._seq, "camera twin",
                                    lambda: self._paint(shot))
            self._frame_index = index
        return self._frame


@dataclass(frozen=True)
class _Shot:
    """A frame as taken: what its pixels are made from (:meth:`CameraTwin._shoot`)."""

    pose: Pose2D
    velocity: tuple[float, float]
    exposure: float
    codes: tuple[FloorCodeLike, ...]
    noise: tuple[int, int, int] | None  # bank, row and column offsets


class TwinFrame(Frame):
    """A twin's :class:`~hardware.camera.driver.Frame` whose pixels are made when
    ``image`` is first read, by whoever reads it: the QR decode's thread in a run, and
    never for a frame nobody reads (the decoder skips the frames of its busy periods).
    The frame is fixed when taken (:meth:`CameraTwin._shoot`), so the pixels are the
    same whenever they are made."""

    def __init__(self, stamp: float, seq: int, source: str,
                 paint: Callable[[], np.ndarray]) -> None:
        object.__setattr__(self, "stamp", stamp)
        object.__setattr__(self, "seq", seq)
        object.__setattr__(self, "source", source)
        object.__setattr__(self, "_paint", paint)
        object.__setattr__(self, "_image", None)
        object.__setattr__(self, "_paint_lock", threading.Lock())

    @property
    def image(self) -> np.ndarray:  # type: ignore[override]
        """(H, W) grey or (H, W, 3) BGR, uint8: made on the first read."""
        with self._paint_lock:
            if self._image is None:
                object.__setattr__(self, "_image", self._paint())
                object.__setattr__(self, "_paint", None)
            return self._image
