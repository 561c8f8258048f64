"""The floor camera: the capture driver and the QR detector.

* :mod:`hardware.camera.driver`: :class:`CameraDriver` (frames from
  ``cv2.VideoCapture``, reconnection with back-off, health), :class:`FrameSource`
  (what the executive reads; the camera twin implements it too), :class:`Frame`,
  :class:`CameraHealth`;
* :mod:`hardware.camera.detector`: :func:`detect_codes` / :class:`QrDetector` giving
  :class:`Detection` s with refined corners, mirror and visibility flags.
"""

from __future__ import annotations

from navexec.hardware.camera.detector import Detection, QrDetector, detect_codes
from navexec.hardware.camera.driver import (
    CameraDriver,
    CameraHealth,
    CameraStatus,
    Frame,
    FrameSource,
)

__all__ = [
    "CameraDriver",
    "CameraHealth",
    "CameraStatus",
    "Detection",
    "Frame",
    "FrameSource",
    "QrDetector",
    "detect_codes",
]
