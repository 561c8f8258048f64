"""The controller server's work: following a global path to the goal, in ``odom``.

* :mod:`~nav_stack.controller.follow` — one DWA cycle for a path given in ``map``.
"""
