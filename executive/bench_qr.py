"""Bench entries of the QR work: ``qr.detect`` (see :mod:`executive.bench`)."""

from __future__ import annotations

from navexec.executive.bench import entry


@entry(
    "qr.detect",
    repeats=100,
    quick_repeats=20,
    description="QR detection in one 640 x 480 twin frame holding one 60 mm (74 px) code",
)
def _qr_detect():
    from navexec.hardware.camera.detector import QrDetector
    from navexec.hardware.sim.camera_twin import CameraTwin
    from navexec.hardware.sim.world import FloorCode
    from navexec.nav_stack.geometry import Pose2D
    from navexec.nav_stack.qr import CameraModel

    camera = CameraModel()
    code = FloorCode("initial_pos 1.25 -0.5 0.785", Pose2D(1.25, -0.5, 0.785), 0.060)
    # The code 2 cm ahead of and 1 cm left of the axis, turned 0.6 rad.
    robot = code.pose.compose(Pose2D(0.02, 0.01, 0.6).inverse())
    frame = CameraTwin([code], camera, seed=1).render(robot)
    detector = QrDetector()
    if not detector.detect(frame):
        raise RuntimeError(f"qr.detect: the bench frame does not decode ({detector.stats})")

    def detect() -> dict[str, int]:
        return {"codes": len(detector.detect(frame))}

    return detect
