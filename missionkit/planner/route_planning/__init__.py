"""The route: the order in which the passes, the headland rounds and the transits between them are driven."""
from missionkit.planner.route_planning.mainland import mainland_legs, work_marks

__all__ = ["mainland_legs", "work_marks"]
