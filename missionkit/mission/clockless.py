"""Whether a plan's missions may run on their own in AUTO: a mission carries paths and speeds but no
clock, so only strategies whose robots stay apart whatever their timing can run without `drive`."""
from __future__ import annotations

from missionkit.planner.path_planning.maneuvers import OWN_PATH_MANEUVERS


def auto_hazard(maneuver: str) -> str | None:
    """Why robots of this U-turn strategy can come too close when their missions run in AUTO, which
    keeps no fleet clock; None for formation, whose robots turn on parallel curves."""
    if maneuver in OWN_PATH_MANEUVERS:
        return (f"maneuver {maneuver} times each robot's own U-turn so that no two come too close, and an AUTO "
                "mission has no fleet clock to keep those times")
    if maneuver == "realign-during":
        return ("maneuver realign-during has the robots follow one another through every U-turn, their spacing "
                "apart, and in AUTO Rover drives the turns far slower than planned, so they keep their time apart "
                "but not their distance")
    return None


def auto_notice(maneuver: str) -> str | None:
    """The line that says missions of this strategy are not to be started in AUTO on their own, and why."""
    hazard = auto_hazard(maneuver)
    return None if hazard is None else \
        f"drive these missions with missionkit drive (guided), not in AUTO from a ground station: {hazard}"
