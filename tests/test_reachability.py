"""navexec.nav_stack.reachability: a certain answer to "can the body get there on this map"."""

from __future__ import annotations

import numpy as np
import pytest

from navexec.nav_stack.costmap.grid import LETHAL_OBSTACLE, Costmap2D
from navexec.nav_stack.geometry import Pose2D
from navexec.nav_stack.reachability import DiscReach, largest_inscribed_disc

RES = 0.05
BOX = np.array([[0.2, 0.3], [0.2, -0.3], [-0.6, -0.3], [-0.6, 0.3]])  # 0.6 m wide


def _wall_with_door(door: float, res: float = RES) -> Costmap2D:
    """A 10 m x 6 m room split at x = 5 m by a wall with a door of ``door`` m."""
    h, w = int(6.0 / res), int(10.0 / res)
    data = np.zeros((h, w), np.uint8)
    data[[0, -1], :] = data[:, [0, -1]] = LETHAL_OBSTACLE
    col = int(5.0 / res)
    ys = (np.arange(h) + 0.5) * res
    data[np.abs(ys - 3.0) > door / 2.0, col] = LETHAL_OBSTACLE
    return Costmap2D(data, res, (0.0, 0.0), "map")


def test_the_largest_disc_of_a_box_is_half_its_width_at_its_middle():
    (cx, cy), r = largest_inscribed_disc(BOX)
    assert r == pytest.approx(0.3, abs=0.006)
    assert cy == pytest.approx(0.0, abs=0.01) and -0.3 <= cx <= -0.1
    _, r_round = largest_inscribed_disc(
        np.stack([0.2 * np.cos(np.linspace(0, 2 * np.pi, 64, endpoint=False)),
                  0.2 * np.sin(np.linspace(0, 2 * np.pi, 64, endpoint=False))], axis=1))
    assert r_round == pytest.approx(0.2, abs=0.006)


@pytest.mark.parametrize("door, expect", [(0.3, False), (0.45, False), (0.8, True), (1.2, True)])
def test_a_door_narrower_than_the_body_closes_the_far_side_for_certain(door, expect):
    reach = DiscReach(_wall_with_door(door), BOX)
    a, b = Pose2D(2.0, 3.0, 0.0), Pose2D(8.0, 3.0, 0.0)
    assert reach.connected(a, b) is expect
    assert reach.connected(a, Pose2D(3.0, 2.0, 1.0)) is True  # same side


def test_the_answer_no_is_never_wrong_whatever_the_door_lies_on_the_grid():
    """A door exactly as wide as the body, shifted by fractions of a cell: never
    'disconnected' (discretisation may only join parts)."""
    for shift in np.linspace(0.0, RES, 7):
        cm = _wall_with_door(0.62)
        cm = Costmap2D(cm.data, RES, (shift, shift), "map")
        reach = DiscReach(cm, BOX)
        assert reach.connected(Pose2D(2.0 + shift, 3.0 + shift, 0.0),
                               Pose2D(8.0 + shift, 3.0 + shift, 0.0)) is not False


def test_a_disc_that_does_not_fit_gives_no_answer():
    reach = DiscReach(_wall_with_door(1.0), BOX)
    assert reach.connected(Pose2D(0.1, 3.0, 0.0), Pose2D(8.0, 3.0, 0.0)) is None
    assert reach.connected(Pose2D(-5.0, 3.0, 0.0), Pose2D(8.0, 3.0, 0.0)) is None


def test_a_two_cell_slot_closes_the_far_side_for_a_small_robot():
    """A TurtleBot3-sized body (a 0.14 m disc inside it) and a door two 5 cm cells wide:
    certainly closed, though the cells are free on the map."""
    small = np.array([[-0.105, -0.105], [-0.105, 0.105], [0.041, 0.105], [0.041, -0.105]])
    cm = _wall_with_door(0.06)  # keeps the two cells whose centres are 2.5 cm off the middle
    assert (cm.data[:, int(5.0 / RES)] == 0).sum() == 2
    reach = DiscReach(cm, small)
    assert reach.connected(Pose2D(2.0, 3.0, 0.0), Pose2D(8.0, 3.0, 0.0)) is False
    wide = DiscReach(_wall_with_door(0.2), small)
    assert wide.connected(Pose2D(2.0, 3.0, 0.0), Pose2D(8.0, 3.0, 0.0)) is True


def test_unknown_space_does_not_close_a_way():
    """Cells the map does not know (255) may be free: a way through them stays open."""
    from navexec.nav_stack.costmap.grid import NO_INFORMATION

    cm = _wall_with_door(1.0)
    data = cm.data.copy()
    data[:, int(5.0 / RES)] = NO_INFORMATION  # the wall is unknown, not occupied
    data[[0, -1], :] = LETHAL_OBSTACLE
    reach = DiscReach(Costmap2D(data, RES, (0.0, 0.0), "map"), BOX)
    assert reach.connected(Pose2D(2.0, 1.0, 0.0), Pose2D(8.0, 1.0, 0.0)) is True
