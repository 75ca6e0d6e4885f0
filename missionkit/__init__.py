"""Plan coverage trajectories for fleets of car-like farm robots and turn them into ArduPilot missions.

The pipeline is pure functions over immutable values: `load_field`, `load_fleet`, `virtual_robot`,
`plan`; files, sockets and the terminal live in the CLI and the writers.
"""
from importlib import import_module
from typing import TYPE_CHECKING, Any

from missionkit.errors import FieldError, FleetError, InputError

_LAZY = {
    "VirtualRobot": "missionkit.constraints", "table_one": "missionkit.constraints",
    "virtual_robot": "missionkit.constraints", "Field": "missionkit.field", "load_field": "missionkit.field",
    "Fleet": "missionkit.fleet", "load_fleet": "missionkit.fleet", "FleetPlan": "missionkit.planner.plan",
    "plan": "missionkit.planner.plan", "compare": "missionkit.compare",
}

if TYPE_CHECKING:
    from missionkit.constraints import VirtualRobot, table_one, virtual_robot
    from missionkit.field import Field, load_field
    from missionkit.fleet import Fleet, load_fleet
    from missionkit.compare import compare
    from missionkit.planner.plan import FleetPlan, plan


def __getattr__(name: str) -> Any:
    """Import the planner (numpy, shapely, pyproj, scipy) on first use, so that commands which only
    move missions (`show`, `sitl`, `upload --missions`) start quickly."""
    if name not in _LAZY:
        raise AttributeError(f"module 'missionkit' has no attribute {name!r}")
    value = getattr(import_module(_LAZY[name]), name)
    globals()[name] = value
    return value

__version__ = "0.1.0"
__all__ = [
    "Field", "FieldError", "compare", "Fleet", "FleetError", "FleetPlan", "InputError", "VirtualRobot",
    "load_field", "load_fleet", "plan", "table_one", "virtual_robot",
]
