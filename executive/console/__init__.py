"""The operator's web console (``navexec serve``): a page served from the robot.

* :mod:`~executive.console.session` — the live session: one robot (simulated or real),
  its navigation stack, and the tree of whatever the operator asked for (a goal, a
  mission, or standing by), ticked on a thread of its own.
* :mod:`~executive.console.app` — the JSON API, the WebSocket state stream and the
  page (Starlette on uvicorn); the page uses nothing but the API.
"""
