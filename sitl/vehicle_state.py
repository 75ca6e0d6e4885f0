"""Rover modes, arming and the HEARTBEAT fields they produce (GCS_Rover::base_mode and system status)."""
from __future__ import annotations

from sitl.wire import mavlink2 as m

MANUAL, ACRO, STEERING, HOLD, LOITER, FOLLOW, SIMPLE, DOCK, CIRCLE = 0, 1, 3, 4, 5, 6, 7, 8, 9
AUTO, RTL, SMART_RTL, GUIDED, INITIALISING = 10, 11, 12, 15, 16
SETTABLE_MODES = frozenset({MANUAL, ACRO, STEERING, HOLD, LOITER, FOLLOW, SIMPLE, DOCK, CIRCLE,
                            AUTO, RTL, SMART_RTL, GUIDED})
MODE_NAMES = {MANUAL: "MANUAL", ACRO: "ACRO", STEERING: "STEERING", HOLD: "HOLD", LOITER: "LOITER",
              FOLLOW: "FOLLOW", SIMPLE: "SIMPLE", DOCK: "DOCK", CIRCLE: "CIRCLE", AUTO: "AUTO", RTL: "RTL",
              SMART_RTL: "SMART_RTL", GUIDED: "GUIDED", INITIALISING: "INITIALISING"}
_MANUAL_INPUT = frozenset({MANUAL, ACRO, STEERING})
_AUTOPILOT = frozenset({AUTO, GUIDED, RTL, SMART_RTL, LOITER, FOLLOW, DOCK, CIRCLE})


def base_mode(mode: int, armed: bool) -> int:
    """MAV_MODE_FLAG bits as Rover reports them: custom mode always, armed flag when armed."""
    flags = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mode in _MANUAL_INPUT:
        flags |= m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if mode in _AUTOPILOT:
        flags |= m.MAV_MODE_FLAG_GUIDED_ENABLED | m.MAV_MODE_FLAG_STABILIZE_ENABLED
    if armed:
        flags |= m.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def system_status(mode: int, armed: bool) -> int:
    """MAV_STATE: calibrating while initialising, active when armed, standby otherwise."""
    if mode == INITIALISING:
        return m.MAV_STATE_CALIBRATING
    return m.MAV_STATE_ACTIVE if armed else m.MAV_STATE_STANDBY


def heartbeat(mode: int, armed: bool, mav_type: int = m.MAV_TYPE_GROUND_ROVER) -> m.MAVLink_heartbeat_message:
    """A Rover HEARTBEAT (type GROUND_ROVER unless told, autopilot ARDUPILOTMEGA, custom_mode = mode)."""
    return m.MAVLink_heartbeat_message(
        mav_type, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode(mode, armed), mode,
        system_status(mode, armed), 3)
