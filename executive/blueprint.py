"""The Rerun layout of a mission run: which view shows which entities, and where.

The entity tree is the one :mod:`executive.rerun_log` writes::

    world/…            map, costmaps, robot, scan, path, DWA, particles, people (map frame)
    world/map/odom/base_link/…   the frame tree (REP-105): each entity a frame
    plots/…            time series: velocity, clearance, localisation spread, tick time
    camera/image       the newest camera frame, with camera/corners of the codes read
    tree/graph         the behaviour tree, coloured by status
    tree/status/<pos>  one status lane per node (position path "0/3/1")
    tree/legend        which behaviour is at which position
    blackboard         a snapshot of the main keys
    log                mission and safety events, navexec warnings
    summary            the run's summary

The map view is a 3-D view looked at from above: :class:`rerun.GridMap` (map and
costmaps) is drawn as a plane in space, and a 2-D view would show the map with its
y axis pointing down. The tree view keeps the positions the logger computes (a
layered tree layout), so its forces are off.
"""

from __future__ import annotations

from pathlib import Path

import rerun.blueprint as rrb
from rerun.blueprint import archetypes as bpa

#: The application id recordings and blueprints share (a blueprint applies to it).
APPLICATION_ID = "navexec"

#: The time-series views: origin -> title (each shows the series under its origin).
PLOTS: dict[str, str] = {
    "plots/velocity": "Velocity: v (m/s), w (rad/s)",
    "plots/clearance": "Clearance (m)",
    "plots/localisation": "Localisation spread",
    "plots/time": "Tick time (ms)",
}


def map_eye(bounds: tuple[float, float, float, float] | None) -> rrb.EyeControls3D | None:
    """A camera above the middle of ``bounds`` = (x_min, y_min, x_max, y_max) (m), high
    enough to see all of it, tilted a few degrees so "up" on screen is +y."""
    if bounds is None:
        return None
    x0, y0, x1, y1 = bounds
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    height = max(x1 - x0, y1 - y0, 1.0) * 1.1
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=[cx, cy - 0.05 * height, height],
        look_target=[cx, cy, 0.0],
        eye_up=[0.0, 0.0, 1.0],
    )


def make_blueprint(
    map_bounds: tuple[float, float, float, float] | None = None,
) -> rrb.Blueprint:
    """The layout: the map large on the left; camera and tree on the right; a row of
    plots (:data:`PLOTS`); the tree's status lanes, then the log, blackboard, summary
    and tree positions (tabs) along the bottom."""
    map_view = rrb.Spatial3DView(
        origin="world",
        name="Map",
        background=[30, 30, 34],
        line_grid=bpa.LineGrid3D(visible=False),
        eye_controls=map_eye(map_bounds),
    )
    camera = rrb.Spatial2DView(origin="camera", name="Camera")
    graph = rrb.GraphView(
        origin="tree/graph",
        name="Behaviour tree",
        force_link=bpa.ForceLink(enabled=False),
        force_many_body=bpa.ForceManyBody(enabled=False),
        force_center=bpa.ForceCenter(enabled=False),
        force_position=bpa.ForcePosition(enabled=False),
        force_collision_radius=bpa.ForceCollisionRadius(enabled=False),
    )
    lanes = rrb.StateTimelineView(origin="tree/status", name="Tree status")
    texts = rrb.Tabs(
        rrb.TextLogView(origin="log", name="Log"),
        rrb.TextDocumentView(origin="blackboard", name="Blackboard"),
        rrb.TextDocumentView(origin="summary", name="Summary"),
        rrb.TextDocumentView(origin="tree/legend", name="Tree positions"),
    )
    plots = rrb.Horizontal(*(rrb.TimeSeriesView(origin=origin, name=name)
                             for origin, name in PLOTS.items()))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(map_view, rrb.Vertical(camera, graph), column_shares=[3, 2]),
            plots,
            rrb.Horizontal(lanes, texts, column_shares=[3, 2]),
            row_shares=[3, 1.5, 2],
        ),
        rrb.TimePanel(timeline="sim_time"),
        collapse_panels=False,
    )


def save_blueprint(path: str | Path,
                   map_bounds: tuple[float, float, float, float] | None = None) -> Path:
    """Write the layout as an ``.rbl`` file (open it in the viewer next to a recording)."""
    path = Path(path)
    make_blueprint(map_bounds).save(APPLICATION_ID, path)
    return path
