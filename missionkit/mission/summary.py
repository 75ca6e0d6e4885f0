"""What a mission file holds, in a few lines (missionkit show)."""
from __future__ import annotations

from collections import Counter

import numpy as np
from pyproj import Geod

from missionkit.mission.item import COMMAND_NAMES, MAV_CMD_DO_CHANGE_SPEED, MissionItem

_GEOD = Geod(ellps="WGS84")


def path_length_m(items: list[MissionItem]) -> float:
    """Geodesic length of the path through the positioned items after home."""
    pts = np.array([(i.lon, i.lat) for i in items[1:] if i.frame != 2 and (i.x or i.y)])
    if len(pts) < 2:
        return 0.0
    return float(_GEOD.line_length(pts[:, 0], pts[:, 1]))


def describe(items: list[MissionItem], source: str) -> str:
    """Item count, commands used, path length and speed range of one mission."""
    counts = Counter(COMMAND_NAMES.get(i.command, f"MAV_CMD {i.command}") for i in items[1:])
    speeds = [i.param2 for i in items if i.command == MAV_CMD_DO_CHANGE_SPEED]
    home = items[0] if items else None
    lines = [
        f"{source}: {len(items)} items (home + {max(len(items) - 1, 0)})",
        "commands: " + (", ".join(f"{n} {name}" for name, n in sorted(counts.items())) or "none"),
        f"path: {path_length_m(items):.1f} m",
        f"speed: {min(speeds):.2f}-{max(speeds):.2f} m/s" if speeds else "speed: no DO_CHANGE_SPEED (vehicle default)",
    ]
    if home is not None:
        lines.append(f"home: {home.lat:.7f}, {home.lon:.7f}")
    return "\n".join(lines)
