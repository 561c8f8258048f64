"""Record a drive in the simulator with wheel errors, build a SLAM map, compare it to the world.

(The whole acceptance of issue 9 — the full reference mission recorded, mapped with
``--poses slam`` and navigated again on the built map — takes about three minutes
and is measured by hand; this is its first leg.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from navexec import missions
from navexec.executive import cli
from navexec.executive.runner import RunOptions, run
from navexec.hardware.plc.twin import WheelErrors
from navexec.hardware.sim.sim_robot import Disturbances
from navexec.nav_stack.maps import load_map

pytestmark = pytest.mark.slow


def test_a_recorded_drive_with_wheel_errors_maps_onto_the_lab(tmp_path: Path) -> None:
    bag = tmp_path / "drive"
    wheels = WheelErrors(left_diameter_scale=1.01, right_diameter_scale=0.99,
                         wheel_base_scale=1.02, slip_std=0.01)
    res = run(RunOptions(seed=0, progress=False, record=bag, max_sim_time=40.0,
                         disturbances=Disturbances(wheel_errors=wheels)))
    assert res.summary["legs"][0]["reached"]
    out = tmp_path / "built.yaml"
    assert cli.main(["map", "build", str(bag), "--out", str(out), "--poses", "slam",
                     "--anchor", "estimate", "--max-range", "12"]) == 0
    built, lab = load_map(out), load_map(missions.path("worlds", "lab", "lab_map.yaml"))
    occ = np.argwhere(built.data == 100)
    xy = occ[:, ::-1] * built.resolution + np.array(built.origin[:2]) + built.resolution / 2
    ij = np.floor((xy - np.array(lab.origin[:2])) / lab.resolution).astype(int)
    inside = (ij >= 0).all(axis=1) & (ij[:, 0] < lab.width) & (ij[:, 1] < lab.height)
    near_wall = ndimage.binary_dilation(lab.data == 100, iterations=2)
    on_walls = near_wall[ij[inside, 1], ij[inside, 0]]
    assert len(occ) > 300 and inside.mean() > 0.99
    assert on_walls.mean() > 0.9  # the built walls lie on the world's (2 cells = 10 cm)
