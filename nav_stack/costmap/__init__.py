"""Costmaps: costmap_2d's grid, its layers and the layered global and local maps.

* :mod:`~nav_stack.costmap.grid` — :class:`~nav_stack.costmap.grid.Costmap2D`, the
  uint8 cost grid and costmap_2d's cell values.
* :mod:`~nav_stack.costmap.layers` — the static, obstacle and inflation layers.
* :mod:`~nav_stack.costmap.layered` — :class:`~nav_stack.costmap.layered.LayeredCostmap`,
  the master grid updated from its layers, rolling or static.
"""
