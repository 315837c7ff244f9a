"""NS16 drill path: waypoints, the whole-path NLP, its chained-IK start and the paper's baseline.

The names below load their modules on first use, so importing a light submodule (e.g.
``waypoints`` for ``SegmentKind``) does not load CasADi.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from coordplan.lazy import lazy_names

if TYPE_CHECKING:
    from coordplan.manipulator.baseline import solve_per_waypoint
    from coordplan.manipulator.path import solve_path
    from coordplan.manipulator.result import PathChecks, PathResult
    from coordplan.manipulator.settings import PathSettings
    from coordplan.manipulator.waypoints import Kind, Segment, Waypoints, WaypointSettings, build_waypoints

_WHERE = {
    "solve_per_waypoint": "baseline", "solve_path": "path", "PathChecks": "result", "PathResult": "result",
    "PathSettings": "settings", "Kind": "waypoints", "Segment": "waypoints", "Waypoints": "waypoints",
    "WaypointSettings": "waypoints", "build_waypoints": "waypoints",
}

__all__ = [
    "Kind", "PathChecks", "PathResult", "PathSettings", "Segment", "WaypointSettings", "Waypoints",
    "build_waypoints", "solve_path", "solve_per_waypoint",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE, __all__, globals())
