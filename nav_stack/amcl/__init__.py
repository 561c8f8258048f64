"""AMCL: ROS amcl's adaptive particle filter, vectorised with numpy.

* :mod:`~nav_stack.amcl.filter` — the filter (:class:`~nav_stack.amcl.filter.AMCL`):
  parameters, update cycle, estimate and covariance.
* :mod:`~nav_stack.amcl.motion` — the odometry motion models (``diff``, ``omni`` and
  their ``-corrected`` forms).
* :mod:`~nav_stack.amcl.sensor` — the laser models (likelihood field, beam) on the map.
* :mod:`~nav_stack.amcl.resample` — KLD-adaptive low-variance resampling and clustering.
"""
