"""DWA: ROS dwa_local_planner's sampled-trajectory controller, numpy and numba.

* :mod:`~nav_stack.dwa.planner` — the controller (:class:`~nav_stack.dwa.planner.DWAPlanner`):
  one ``compute()`` per control period, its critics and its stop/rotate rules.
* :mod:`~nav_stack.dwa.params` — its ROS parameters (``DWAPlannerROS``) and their meanings.
* :mod:`~nav_stack.dwa.trajectories` — velocity samples and their forward-simulated arcs.
* :mod:`~nav_stack.dwa.mapgrid` — the path and goal distance fields the critics read.
* :mod:`~nav_stack.dwa.escape` — the moves that may leave cells a stuck robot touches.
* :mod:`~nav_stack.dwa.scenes` — fixed scenes for the benchmark and tests.
"""
