"""QR codes in camera frames, found with ``cv2.QRCodeDetectorAruco``.

The Aruco-based detector finds far more of the small (about 74 px) floor codes
than ``cv2.QRCodeDetector`` and does not throw on frames without a code; still,
every OpenCV call here is guarded: an error gives an empty result and is counted
in :attr:`QrDetector.stats`, never an exception.

For each code the detector reports (:class:`Detection`):

* the text: only codes whose text is not empty are reported (a quadrilateral
  without text is counted as ``undecoded``, its corners are not used). A found but
  undecoded code is decoded again from its region upscaled (1.5x to 3x), which
  recovers nearly all small, slightly blurred codes;
* the corners, top-left first and clockwise on screen, refined: the three finder
  corners (0, 1, 3) by ``cv2.cornerSubPix`` and the fourth completed as a
  parallelogram (the camera looks straight down, so the floor is imaged by a
  similarity); the raw corners are kept in ``raw_corners``;
* whether the image is mirrored (from the symbol's format information, see
  :func:`nav_stack.qr.symbol_is_mirrored`; corner order cannot show it);
* ``visible``: the fraction of a ring in the code's quiet zone that is inside the
  image and as light as the code's light modules. A code partly under the robot's
  parts, or cut by the image edge, scores below 1.

Several codes in one frame are all reported.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from navexec.nav_stack.qr import CameraModel, QrReading, read_code, symbol_is_mirrored

log = logging.getLogger(__name__)

#: Corner noise (px, one standard deviation) assumed for refined and raw corners.
SIGMA_REFINED_PX = 0.3
SIGMA_RAW_PX = 0.8
_DEFAULT_MODULES = 25  # a version-2 symbol, what the mission's short texts give
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.01)


@dataclass(frozen=True, eq=False)
class Detection:
    """One decoded code in a frame (pixel coordinates, OpenCV convention)."""

    text: str
    corners: np.ndarray  # (4, 2) float64: top-left first, clockwise on screen; refined
    raw_corners: np.ndarray  # (4, 2) float64 as the OpenCV detector gave them
    refined: bool
    mirrored: bool | None  # None: could not tell
    visible: float  # fraction of the quiet-zone ring seen (1.0: fully visible)
    modules: int | None  # symbol size in modules (21, 25, ...), None if unknown
    sigma_px: float  # corner noise to assume for this detection

    def read(self, camera: CameraModel, **kwargs: Any) -> QrReading:
        """Text, code pose and robot pose (see :func:`nav_stack.qr.read_code`)."""
        kwargs.setdefault("sigma_px", self.sigma_px)
        return read_code(
            self.text,
            self.corners,
            camera,
            mirrored=self.mirrored,
            visible=self.visible,
            **kwargs,
        )


class BadFrameError(ValueError):
    """A frame that is not an image."""


def to_gray(frame: Any) -> np.ndarray:
    """A uint8 grey image from a grey, BGR or BGRA frame; :class:`BadFrameError` if none."""
    if not isinstance(frame, np.ndarray):
        raise BadFrameError(f"a frame must be a numpy array, got {type(frame).__name__}")
    img = frame
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise BadFrameError(f"a frame must be (H, W), (H, W, 3) or (H, W, 4), got {img.shape}")
    if img.shape[0] < 21 or img.shape[1] < 21:
        raise BadFrameError(f"a frame of {img.shape[1]}x{img.shape[0]} px cannot hold a QR code")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise BadFrameError(f"frames must be uint8 (or uint16), got {img.dtype}")
    if img.ndim == 3:
        code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        img = cv2.cvtColor(np.ascontiguousarray(img), code)
    return np.ascontiguousarray(img)


def _module_count(straight: Any) -> int | None:
    if not isinstance(straight, np.ndarray) or straight.ndim != 2:
        return None
    n = straight.shape[0]
    if straight.shape[1] != n or n < 21 or (n - 17) % 4:
        return None
    return n


def _side(corners: np.ndarray) -> float:
    return float(np.mean(np.hypot(*(np.roll(corners, -1, axis=0) - corners).T)))


def refine_corners(gray: np.ndarray, corners: np.ndarray, modules: int) -> np.ndarray | None:
    """Corners with the finder corners (0, 1, 3) refined to sub-pixel and corner 2
    completed as a parallelogram; None when the refinement cannot be trusted (a
    corner moved more than 0.7 module, or corner 2 is more than two modules from
    the parallelogram, as for a tilted code held up to the camera)."""
    module = _side(corners) / modules
    win = int(np.clip(round(0.6 * module), 2, 6))
    h, w = gray.shape
    pick = corners[[0, 1, 3]]
    if np.any(pick < win + 1) or np.any(pick > np.array([w, h]) - win - 2):
        return None
    pts = pick.astype(np.float32).reshape(-1, 1, 2).copy()
    refined = cv2.cornerSubPix(gray, pts, (win, win), (-1, -1), _SUBPIX_CRITERIA)
    refined = refined.reshape(3, 2).astype(np.float64)
    # less than a module, so it cannot have slid to the finder's inner ring
    if np.any(np.hypot(*(refined - pick).T) > max(2.0, 0.7 * module)):
        return None
    c0, c1, c3 = refined
    c2 = c1 + c3 - c0
    # OpenCV's own fourth corner is its least precise one (often 2-3 px off)
    if float(np.hypot(*(c2 - corners[2]))) > max(4.0, 2.0 * module):
        return None
    return np.array([c0, c1, c2, c3])


def quiet_zone_visible(
    gray: np.ndarray, corners: np.ndarray, modules: int, offsets: tuple[float, ...] = (0.75, 1.5)
) -> float:
    """Fraction of a ring ``offsets`` modules outside the code that is inside the
    image and lighter than half-way between the code's dark and light modules."""
    centre = corners.mean(axis=0)
    half = 0.5 * _side(corners)
    module = 2.0 * half / modules
    t = np.linspace(0.0, 1.0, 24, endpoint=False)
    edge_pts = (corners[:, None, :] + (np.roll(corners, -1, axis=0) - corners)[:, None, :]
                * t[None, :, None]).reshape(-1, 2)  # fmt: skip
    ring = np.concatenate(
        [centre + (edge_pts - centre) * (1.0 + off * module / half) for off in offsets]
    )
    h, w = gray.shape
    ui = np.rint(ring[:, 0]).astype(int)
    vi = np.rint(ring[:, 1]).astype(int)
    inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    # Light and dark levels of the symbol itself, from its bounding box.
    lo = np.floor(corners.min(axis=0)).astype(int).clip(0, [w - 1, h - 1])
    hi = np.ceil(corners.max(axis=0)).astype(int).clip(0, [w - 1, h - 1])
    box = gray[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1]
    if box.size < 4:
        return 0.0
    dark, light = np.percentile(box, [10, 90])
    if light - dark < 20:
        return 0.0
    values = np.zeros(len(ring))
    values[inside] = gray[vi[inside], ui[inside]]
    return float(np.mean(inside & (values > 0.5 * (dark + light))))


class QrDetector:
    """One ``cv2.QRCodeDetectorAruco`` (constructed once) behind a lock.

    ``stats`` counts frames, bad frames, OpenCV errors, undecoded codes and so on;
    ``last_error`` keeps the newest error message.
    """

    def __init__(
        self, refine: bool = True, retry_scales: tuple[float, ...] = (1.5, 2.0, 2.5, 3.0)
    ) -> None:
        self.refine = refine
        self.retry_scales = retry_scales
        self._det = cv2.QRCodeDetectorAruco()
        self._lock = threading.Lock()
        self.stats: Counter[str] = Counter()
        self.last_error: str | None = None

    def _error(self, kind: str, message: str) -> None:
        self.stats[kind] += 1
        self.last_error = message
        log.debug("%s", message)

    def _raw(self, gray: np.ndarray) -> list[tuple[str, np.ndarray, Any]]:
        """(text, corners (4, 2), straight code) for every quadrilateral found."""
        try:
            ok, texts, points, straight = self._det.detectAndDecodeMulti(gray)
        except cv2.error as exc:
            self._error("cv2_errors", f"QRCodeDetectorAruco failed: {exc}")
            return []
        if not ok or points is None:
            return []
        points = np.asarray(points, dtype=np.float64).reshape(-1, 4, 2)
        texts = list(texts) if texts is not None else []
        straight = list(straight) if straight is not None else []
        out = []
        for i, p in enumerate(points):
            text = texts[i] if i < len(texts) and isinstance(texts[i], str) else ""
            s = straight[i] if i < len(straight) else None
            out.append((text, p, s))
        return out

    def _retry(self, gray: np.ndarray, corners: np.ndarray) -> tuple[str, np.ndarray, Any] | None:
        """Decode a found-but-undecoded code from its region, upscaled."""
        centre = corners.mean(axis=0)
        half = 1.6 * float(np.max(np.abs(corners - centre)))
        h, w = gray.shape
        x0, y0 = (max(0, int(centre[i] - half)) for i in (0, 1))
        x1, y1 = min(w, int(centre[0] + half) + 1), min(h, int(centre[1] + half) + 1)
        roi = gray[y0:y1, x0:x1]
        if roi.shape[0] < 21 or roi.shape[1] < 21:
            return None
        for f in self.retry_scales:
            big = cv2.resize(roi, None, fx=f, fy=f, interpolation=cv2.INTER_CUBIC)
            best = None
            for text, p, s in self._raw(big):
                if not text:
                    continue
                back = (p + 0.5) / f - 0.5 + (x0, y0)
                dist = float(np.hypot(*(back.mean(axis=0) - centre)))
                if dist < 0.5 * half and (best is None or dist < best[0]):
                    best = (dist, (text, back, s))
            if best is not None:
                self.stats["decoded_on_retry"] += 1
                return best[1]
        return None

    def detect(self, frame: Any) -> list[Detection]:
        """Every decoded code in ``frame`` (grey, BGR or BGRA uint8). Never raises."""
        with self._lock:
            self.stats["frames"] += 1
            try:
                gray = to_gray(frame)
            except BadFrameError as exc:
                self._error("bad_frames", f"bad frame: {exc}")
                return []
            try:
                return self._detect(gray)
            except Exception as exc:  # guard against anything OpenCV or numpy throws
                self._error("other_errors", f"QR detection failed: {type(exc).__name__}: {exc}")
                return []

    def _detect(self, gray: np.ndarray) -> list[Detection]:
        found: list[Detection] = []
        for text, raw, straight in self._raw(gray):
            if not text:
                retried = self._retry(gray, raw)
                if retried is None:
                    self.stats["undecoded"] += 1
                    continue
                text, raw, straight = retried
            modules = _module_count(straight)
            n = modules or _DEFAULT_MODULES
            corners = None
            if self.refine:
                try:
                    corners = refine_corners(gray, raw, n)
                except cv2.error as exc:
                    self._error("cv2_errors", f"corner refinement failed: {exc}")
            refined = corners is not None
            if corners is None:
                corners = raw.copy()
            centre, near = corners.mean(axis=0), 0.25 * _side(corners)
            if any(
                d.text == text and np.hypot(*(d.corners.mean(axis=0) - centre)) < near
                for d in found
            ):
                continue  # the same code twice (from a retry)
            self.stats["decoded"] += 1
            found.append(
                Detection(
                    text=text,
                    corners=corners,
                    raw_corners=raw.copy(),
                    refined=refined,
                    mirrored=symbol_is_mirrored(straight) if modules else None,
                    visible=quiet_zone_visible(gray, corners, n),
                    modules=modules,
                    sigma_px=SIGMA_REFINED_PX if refined else SIGMA_RAW_PX,
                )
            )
        return found


_shared: QrDetector | None = None
_shared_lock = threading.Lock()


def shared_detector() -> QrDetector:
    """The process-wide detector used by :func:`detect_codes` (made on first use)."""
    global _shared
    with _shared_lock:
        if _shared is None:
            _shared = QrDetector()
        return _shared


def detect_codes(frame: Any) -> list[Detection]:
    """Every decoded code in ``frame``, with the shared :class:`QrDetector`."""
    return shared_detector().detect(frame)
