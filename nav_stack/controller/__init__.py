"""The controller server's work: following a global path to the goal, in ``odom``.

* :mod:`~nav_stack.controller.follow` — one DWA cycle for a path given in ``map``.
* :mod:`~nav_stack.controller.lineup` — the controller's modes: DWA on the path, and
  tight passages and corners lined up for and driven straight.
"""
