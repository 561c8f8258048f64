"""Bench entries of the LD06 driver (see :mod:`executive.bench`)."""

from __future__ import annotations

from navexec.executive.bench import entry


def _revolution(k: int = 0) -> bytes:
    """One 10 Hz turn of 456 points (38 packets) with a realistic mix of returns."""
    import numpy as np

    from navexec.hardware.lidar.ld06 import encode_revolution

    rng = np.random.default_rng(4)
    n = 456
    d = rng.uniform(150.0, 8000.0, n)
    d[rng.random(n) < 0.1] = 0.0  # no return
    inten = rng.integers(0, 256, n)
    return encode_revolution(d, inten, speed_dps=3600, timestamp_ms=100.0 * k)


@entry(
    "ld06.parse",
    repeats=2000,
    quick_repeats=300,
    description="parse one revolution's bytes (38 LD06 packets, 1786 bytes)",
)
def _ld06_parse():
    from navexec.hardware.lidar.ld06 import Ld06Parser

    data = _revolution()
    parser = Ld06Parser()

    def run() -> dict[str, int]:
        return {"packets": len(parser.feed(data)), "bytes": len(data)}

    return run


@entry(
    "ld06.pipeline",
    repeats=1000,
    quick_repeats=200,
    description="bytes -> filtered scan: parse, assemble and self/blind filter one turn",
)
def _ld06_pipeline():
    from navexec import missions
    from navexec.hardware.lidar.assembler import Ld06Pipeline, mount_pose
    from navexec.nav_stack.config import load_profile

    profile = load_profile(missions.path("robots", "reference.yaml"))
    pipeline = Ld06Pipeline(
        mount=mount_pose(profile.lidar),
        footprint=profile.footprint,
        self_filter_margin=profile.lidar["self_filter_margin"],
        blind_sectors=[[2.9, -2.9], [-1.7, -1.4]],  # two sectors, one across +-pi
    )
    data = _revolution()
    pipeline.feed(data)

    def run() -> dict[str, int]:
        scans = pipeline.feed(data)  # each call closes the turn the previous one opened
        return {"scans": len(scans), "points": sum(len(s) for s in scans)}

    return run
