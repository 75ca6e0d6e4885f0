"""MissionItem: one MAVLink mission item as MISSION_ITEM_INT carries it, and a robot's mission part."""
from __future__ import annotations

from dataclasses import dataclass, field

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_SET_REVERSE = 194
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
COMMAND_NAMES = {MAV_CMD_NAV_WAYPOINT: "NAV_WAYPOINT", MAV_CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
                 MAV_CMD_DO_SET_REVERSE: "DO_SET_REVERSE"}


@dataclass(frozen=True)
class MissionItem:
    """One mission item. Positions are int32 degrees·1e7 (x = latitude, y = longitude), as in
    MISSION_ITEM_INT; items without a position have x = y = 0 and frame MAV_FRAME_MISSION."""

    seq: int
    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    @property
    def is_nav(self) -> bool:
        return self.command == MAV_CMD_NAV_WAYPOINT and self.seq > 0


@dataclass(frozen=True)
class Mission:
    """One part of one robot's mission: the items to upload (seq 0 is the home placeholder)."""

    robot: str
    sysid: int
    part: int
    parts: int
    items: tuple[MissionItem, ...]
    cruise_speed_m_s: float = 0.0
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def home(self) -> MissionItem:
        return self.items[0]

    @property
    def stem(self) -> str:
        """File name stem: `<robot>` when the mission fits in one part, else `<robot>-<k>`."""
        return self.robot if self.parts == 1 else f"{self.robot}-{self.part}"
