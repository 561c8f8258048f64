"""Bench entries of the global planner (see :mod:`executive.bench`).

All on the warehouse map (missions/maps/warehouse.yaml, 1006 × 1674 cells at
0.03 m) as a full-map global costmap with the reference robot's parameters, with the
footprint test on (it passes on these routes, so no footprint-aware second search).
The search is compiled (numba, :mod:`nav_stack.planner.search`) and stops at the goal;
the compile happens when the planner is constructed (``_setup``, before timing).

* ``plan.warehouse``: corner-to-corner (63 m), Dijkstra, on an unchanged costmap: the
  replanning case (the planner keeps its work arrays; the costmap is copied and searched
  anew every plan). The goal is at the far corner, so Dijkstra settles 1.15 M of the
  1.3 M reachable cells before it stops. Target ≤ 150 ms p99. ROS 1 (noetic) on the
  same costmap bytes and route, C++ -O2, interleaved with navexec on a 2 GHz EPYC
  (CPU ms; this machine's speed drifts, so only interleaved figures compare): navfn
  32-35 (its neutral cost and cost factor are fixed at 50 and 0.8), global_planner
  Dijkstra 46-50 with the grid path; navexec 39-44, A* 24-30, cold 46-52 (the README's
  Speed section). global_planner's A* finds no path with the gradient path, and with
  the grid path a 66 m one in 3 ms: its heuristic and step costs make it no
  minimum-cost search.
* ``plan.warehouse_astar``: the same route with A* (about half the cells settled).
* ``plan.warehouse_cold``: the same route with a new planner each time: the costmap
  copy, the search's work arrays and the footprint raster made anew (only the compiled
  kernels, once per process, are shared): the first plan on a new map.
* ``plan.warehouse_short``: a 5 m route (the search stops after a few thousand cells).
"""

from __future__ import annotations

from typing import Any

from navexec.executive.bench import entry

CORNER_START = (-13.4, -23.4, 0.785)
CORNER_GOAL = (13.5, 23.6, 0.785)
SHORT_START = (0.0, 0.0, 0.0)
SHORT_GOAL = (3.0, 4.0, 0.0)


def _setup() -> tuple[Any, Any, Any]:

    from navexec import missions
    from navexec.nav_stack import footprint as fpt
    from navexec.nav_stack.config import load_profile
    from navexec.nav_stack.costmap.layered import GlobalCostmap
    from navexec.nav_stack.maps import load_map
    from navexec.nav_stack.planner.global_planner import PlannerParams

    profile = load_profile(missions.path("robots", "reference.yaml"))
    grid = load_map(missions.path("maps", "warehouse.yaml"))
    costmap = GlobalCostmap.from_params(
        profile.nav.global_costmap, grid, rolling_window=False
    ).costmap
    params = PlannerParams.from_section(profile.nav.global_planner)
    return costmap, params, fpt.from_params(profile.nav.global_costmap)


def _timed(planner_name: str, start: tuple, goal: tuple, cold: bool = False):
    from navexec.nav_stack.planner.global_planner import GlobalPlanner

    costmap, params, footprint = _setup()

    def make() -> GlobalPlanner:
        return GlobalPlanner(params, footprint=footprint)

    planner = make()

    def run() -> dict[str, Any]:
        p = make() if cold else planner
        r = p.make_plan(costmap, start, goal, planner_name)
        if not r.found:
            raise RuntimeError(f"plan failed: {r.reason}")
        return {
            "expansions": r.expansions,
            "cost": r.cost,
            "length_m": r.length_m,
            "footprint_conflicts": len(r.footprint_conflicts),
        }

    return run


@entry(
    "plan.warehouse",
    repeats=30,
    quick_repeats=5,
    warmup=2,
    description="corner-to-corner Dijkstra plan on the warehouse map (target <= 150 ms p99)",
)
def _plan_warehouse():
    return _timed("dijkstra", CORNER_START, CORNER_GOAL)


@entry(
    "plan.warehouse_astar",
    repeats=20,
    quick_repeats=5,
    warmup=2,
    description="corner-to-corner A* plan on the warehouse map",
)
def _plan_warehouse_astar():
    return _timed("astar", CORNER_START, CORNER_GOAL)


@entry(
    "plan.warehouse_cold",
    repeats=10,
    quick_repeats=3,
    warmup=1,
    description="corner-to-corner Dijkstra plan, new planner each time (weights rebuilt)",
)
def _plan_warehouse_cold():
    return _timed("dijkstra", CORNER_START, CORNER_GOAL, cold=True)


@entry(
    "plan.warehouse_short",
    repeats=50,
    quick_repeats=10,
    warmup=2,
    description="5 m Dijkstra plan on the warehouse map",
)
def _plan_warehouse_short():
    return _timed("dijkstra", SHORT_START, SHORT_GOAL)
