"""Mission items as AP_Mission checks, stores and returns them (mavlink_int_to_mission_cmd and back)."""
from __future__ import annotations

import math
from typing import NamedTuple

from sitl.params import float32
from sitl.wire import mavlink2 as m

# Commands AP_Mission::mavlink_int_to_mission_cmd knows; anything else is MAV_MISSION_UNSUPPORTED.
KNOWN_COMMANDS = frozenset({
    16, 17, 18, 19, 20, 21, 22, 30, 31, 82, 83, 84, 85, 92, 93, 94, 112, 114, 115,
    177, 178, 179, 181, 182, 183, 184, 189, 191, 193, 194, 195, 197, 201, 202, 203, 205, 206,
    207, 208, 210, 211, 212, 213, 214, 215, 216, 217, 218, 222, 223, 531, 532, 534, 600, 601,
    1000, 2000, 2001, 2500, 2501, 3000, 42600, 42702, 42703,
})
# AP_Mission::stored_in_location: only these carry a position, and only their frame is checked.
LOCATION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 92, 179, 189, 191, 201, 84, 85, 94})
# Commands whose param4 may be NaN (sanity_check_params); param3 too for VTOL_LAND.
_NAN_PARAM4_OK = frozenset({16, 21, 22, 84, 85})
ABSOLUTE_FRAMES = frozenset({0, 2, 5})   # GLOBAL, MISSION, GLOBAL_INT
RELATIVE_FRAMES = frozenset({3, 6})      # GLOBAL_RELATIVE_ALT(_INT)
TERRAIN_FRAMES = frozenset({10, 11})     # GLOBAL_TERRAIN_ALT(_INT), SITL has terrain
LOCATION_ALT_MAX_M = 83000.0
_INVALID_PARAM = (m.MAV_MISSION_INVALID_PARAM1, m.MAV_MISSION_INVALID_PARAM2,
                  m.MAV_MISSION_INVALID_PARAM3, m.MAV_MISSION_INVALID_PARAM4)


class Item(NamedTuple):
    """One mission item in MISSION_ITEM_INT form (x, y in degE7)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @classmethod
    def from_msg(cls, msg: m.MAVLink_message) -> Item:
        """From a MISSION_ITEM_INT (or an already converted MISSION_ITEM)."""
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                   msg.param1, msg.param2, msg.param3, msg.param4, int(msg.x), int(msg.y), msg.z)


def from_float_item(msg: m.MAVLink_message) -> tuple[int, Item | None]:
    """AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT: (result, item) for a legacy MISSION_ITEM."""
    x, y = msg.x, msg.y
    if msg.command not in (202, 203, 1000, 42703):
        if not abs(x) <= 90:
            return m.MAV_MISSION_INVALID_PARAM5_X, None
        if not abs(y) <= 180:
            return m.MAV_MISSION_INVALID_PARAM6_Y, None
        x, y = float32(float32(x) * float32(1e7)), float32(float32(y) * float32(1e7))
    return m.MAV_MISSION_ACCEPTED, Item(
        msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
        msg.param1, msg.param2, msg.param3, msg.param4, math.trunc(x), math.trunc(y), msg.z)


def check_and_store(item: Item) -> tuple[int, Item | None]:
    """Validate like mavlink_int_to_mission_cmd; returns (MAV_MISSION_RESULT, stored form or None)."""
    params = (item.param1, item.param2, item.param3, item.param4)
    for i, value in enumerate(params):
        nan_ok = (i == 3 and item.command in _NAN_PARAM4_OK) or (i == 2 and item.command == 85)
        if math.isinf(value) or (math.isnan(value) and not nan_ok):
            return _INVALID_PARAM[i], None
    if item.command == 0:
        return m.MAV_MISSION_INVALID, None
    if item.command not in KNOWN_COMMANDS:
        return m.MAV_MISSION_UNSUPPORTED, None
    frame, x, y, z = 0, 0, 0, 0.0
    if item.command in LOCATION_COMMANDS:
        if abs(item.x) > 90 * 10**7:
            return m.MAV_MISSION_INVALID_PARAM5_X, None
        if abs(item.y) > 180 * 10**7:
            return m.MAV_MISSION_INVALID_PARAM6_Y, None
        if math.isnan(item.z) or abs(item.z) >= LOCATION_ALT_MAX_M:
            return m.MAV_MISSION_INVALID_PARAM7, None
        frame = _stored_frame(item.frame)
        if frame is None:
            return m.MAV_MISSION_UNSUPPORTED_FRAME, None
        x, y, z = item.x, item.y, _alt_round_trip(item.z)
    p = _stored_params(item.command, params)
    return m.MAV_MISSION_ACCEPTED, Item(item.seq, frame, item.command, 0, 1, *p, x, y, z)


def home_item(lat: float, lon: float, alt_m: float) -> Item:
    """What seq 0 reads back as: the vehicle's home, absolute altitude (MAV_FRAME_GLOBAL)."""
    return Item(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), _alt_round_trip(alt_m))


def to_float_fields(item: Item) -> tuple[float, float]:
    """x, y for a legacy MISSION_ITEM reply (degE7 * 1e-7 in float32)."""
    if item.command in (202, 203, 1000, 42703):
        return float(item.x), float(item.y)
    return float32(item.x * float32(1e-7)), float32(item.y * float32(1e-7))


def _stored_frame(frame: int) -> int | None:
    """The frame mission_cmd_to_mavlink_int reports for a stored location, None if refused."""
    if frame in ABSOLUTE_FRAMES:
        return 0
    if frame in RELATIVE_FRAMES:
        return 3
    if frame in TERRAIN_FRAMES:
        return 10
    return None


def _alt_round_trip(z: float) -> float:
    """Location.alt holds centimetres as an integer: z * 100 truncated, read back * 0.01."""
    cm = math.trunc(float32(float32(z) * float32(100.0)))
    return float32(cm * float32(0.01))


def _u16(v: float) -> float:
    return float(max(0, min(65535, math.trunc(v)))) if math.isfinite(v) else 0.0


def _u8(v: float) -> float:
    return float(max(0, min(255, math.trunc(v)))) if math.isfinite(v) else 0.0


def _i16(v: float) -> float:
    return float(max(-32768, min(32767, math.trunc(v)))) if math.isfinite(v) else 0.0


def _stored_params(command: int, p: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """param1..4 after the store and read-back of the Rover build (unlisted commands: float32 copies)."""
    p1, p2, p3, p4 = (float32(v) for v in p)
    if command in (16, 82, 19, 179, 194, 201, 92, 207, 208, 215, 193):
        # NAV_WAYPOINT on Rover keeps only the hold time, as a uint16 in p1.
        extra = (0.0, -1.0 if p3 < 0 else 1.0, 1.0 if p4 > 0 else 0.0) if command == 19 else (0.0, 0.0, 0.0)
        return (_u16(p1), *extra)
    if command == 17:
        radius = _u16(abs(p3))
        return (0.0, 0.0, -radius if p3 < 0 else radius, 0.0)
    if command == 18:
        radius = _u8(abs(p3)) if abs(p3) <= 255 else _u8(abs(p3) * 0.1) * 10
        return (_u8(min(255.0, p1)), 0.0, -radius if p3 < 0 else radius, 1.0 if p4 > 0 else 0.0)
    if command == 20:
        return (0.0, 0.0, 0.0, 0.0)
    if command in (112, 114):
        return (p1, 0.0, 0.0, 0.0)
    if command == 177:
        return (_u16(p1), _i16(p2), 0.0, 0.0)
    if command == 178:
        return (_u8(p1), p2, p3, 0.0)
    if command == 183:
        return (_u8(p1), _u16(p2), 0.0, 0.0)
    if command == 181:
        return (_u8(p1), _u8(p2), 0.0, 0.0)
    return (p1, p2, p3, p4)
