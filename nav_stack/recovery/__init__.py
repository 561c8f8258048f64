"""Recoveries: what a stuck robot tries before navigation is tried again.

One action per module, each with :meth:`~nav_stack.recovery.action.RecoveryAction.start`
(None, or why it cannot run here) and :meth:`~nav_stack.recovery.action.RecoveryAction.step`
(one control cycle: done, and the velocity to command), on a
:class:`~nav_stack.recovery.action.RecoveryContext` of what the tree knows this tick:

* :mod:`~nav_stack.recovery.action` — the context and the common interface.
* :mod:`~nav_stack.recovery.room` — whether the long body has room to turn or back up here.
* :mod:`~nav_stack.recovery.clear` — forget obstacles away from the robot (:class:`ClearCostmaps`).
* :mod:`~nav_stack.recovery.wait` — stand still a while (:class:`Wait`).
* :mod:`~nav_stack.recovery.spin` — turn in place, 90° or 360° (:class:`Spin`).
* :mod:`~nav_stack.recovery.back_up` — reverse a short distance (:class:`BackUp`).
* :mod:`~nav_stack.recovery.manoeuvre` — a searched way out of a pinch (:class:`ManoeuvreOut`).
* :mod:`~nav_stack.recovery.closest` — drive to the reachable point closest to the goal
  and look around there (:class:`ClosestReachable`).
* :mod:`~nav_stack.recovery.settle` — after a move, stand still until the estimate is refined.
* :mod:`~nav_stack.recovery.params` — their thresholds (:class:`RecoveryParams`).
"""

from navexec.nav_stack.recovery.action import STOP, RecoveryAction, RecoveryContext
from navexec.nav_stack.recovery.back_up import BackUp
from navexec.nav_stack.recovery.clear import ClearCostmaps
from navexec.nav_stack.recovery.closest import ClosestReachable
from navexec.nav_stack.recovery.manoeuvre import ManoeuvreOut
from navexec.nav_stack.recovery.params import RecoveryParams
from navexec.nav_stack.recovery.settle import SETTLE_TIME, Settle
from navexec.nav_stack.recovery.spin import Spin
from navexec.nav_stack.recovery.wait import Wait

__all__ = ["SETTLE_TIME", "STOP", "BackUp", "ClearCostmaps", "ClosestReachable", "ManoeuvreOut",
           "RecoveryAction", "RecoveryContext", "RecoveryParams", "Settle", "Spin", "Wait"]
