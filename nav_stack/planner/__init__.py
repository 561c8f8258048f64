"""The global planner: global_planner's costs, searched exactly with the real footprint.

* :mod:`~nav_stack.planner.global_planner` — the planner
  (:class:`~nav_stack.planner.global_planner.GlobalPlanner`): traversal cost, the
  footprint-checked graph, the path and its orientations.
* :mod:`~nav_stack.planner.graph` — the 8-connected grid graph and its moves.
* :mod:`~nav_stack.planner.footprint` — which cells the rotated footprint may stand on.
* :mod:`~nav_stack.planner.search` — the compiled (numba) Dijkstra / A* search.
* :mod:`~nav_stack.planner.server` — plans on their own thread, as move_base's planner
  thread: requested, handed back at a later tick.
"""
