"""Plan coverage trajectories for fleets of car-like farm robots and turn them into ArduPilot missions.

The pipeline is pure functions over immutable values: `load_field`, `load_fleet`, `virtual_robot`,
`plan`; files, sockets and the terminal live in the CLI and the writers.
"""
from missionkit.constraints import VirtualRobot, table_one, virtual_robot
from missionkit.errors import FieldError, FleetError, InputError
from missionkit.field import Field, load_field
from missionkit.fleet import Fleet, load_fleet
from missionkit.planner.plan import FleetPlan, plan

__version__ = "0.1.0"
__all__ = [
    "Field", "FieldError", "Fleet", "FleetError", "FleetPlan", "InputError", "VirtualRobot",
    "load_field", "load_fleet", "plan", "table_one", "virtual_robot",
]
