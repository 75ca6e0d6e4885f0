"""Where a robot's mission starts: its first waypoint and the heading of its first leg, so that a
simulated rover (SITL's --home, the mock's home) can be put there facing the right way."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from pyproj import Geod

from missionkit.mission.item import MissionItem

_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class MissionStart:
    """First waypoint (degrees) and the true bearing from it to the next distinct waypoint (degrees,
    clockwise from north; 0 when the mission has a single waypoint)."""

    lat: float
    lon: float
    heading_deg: float

    def home(self, alt_m: float = 0.0) -> tuple[float, float, float, float]:
        """(lat, lon, alt, heading) as SITL's --home takes it."""
        return (self.lat, self.lon, alt_m, self.heading_deg)


def mission_start(items: Sequence[MissionItem]) -> MissionStart:
    """The start of a mission: its first NAV_WAYPOINT after home, facing the next one that differs."""
    nav = [i for i in items if i.is_nav]
    if not nav:
        raise ValueError("the mission has no waypoint after home")
    first = nav[0]
    for nxt in nav[1:]:
        if (nxt.x, nxt.y) != (first.x, first.y):
            azimuth, _, _ = _GEOD.inv(first.lon, first.lat, nxt.lon, nxt.lat)
            return MissionStart(first.lat, first.lon, math.fmod(azimuth + 360.0, 360.0))
    return MissionStart(first.lat, first.lon, 0.0)
