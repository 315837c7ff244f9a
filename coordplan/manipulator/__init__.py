"""NS16 drill path: waypoints, the whole-path NLP, its chained-IK start and the paper's baseline.

The names below load their modules on first use, so importing a light submodule (e.g.
``waypoints`` for ``SegmentKind``) does not load CasADi.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"coordplan.manipulator.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'coordplan.manipulator' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
