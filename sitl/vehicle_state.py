"""Rover modes, arming, the boot timeline and the status messages they produce, as measured on ArduRover
4.7 SITL (HEARTBEAT, SYS_STATUS, GPS_RAW_INT, EKF_STATUS_REPORT, HOME_POSITION): pure functions of state."""
from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.wire import mavlink2 as m

MANUAL, ACRO, STEERING, HOLD, LOITER, FOLLOW, SIMPLE, DOCK, CIRCLE = 0, 1, 3, 4, 5, 6, 7, 8, 9
AUTO, RTL, SMART_RTL, GUIDED, INITIALISING = 10, 11, 12, 15, 16
SETTABLE_MODES = frozenset({MANUAL, ACRO, STEERING, HOLD, LOITER, FOLLOW, SIMPLE, DOCK, CIRCLE,
                            AUTO, RTL, SMART_RTL, GUIDED})
MODE_NAMES = {MANUAL: "MANUAL", ACRO: "ACRO", STEERING: "STEERING", HOLD: "HOLD", LOITER: "LOITER",
              FOLLOW: "FOLLOW", SIMPLE: "SIMPLE", DOCK: "DOCK", CIRCLE: "CIRCLE", AUTO: "AUTO", RTL: "RTL",
              SMART_RTL: "SMART_RTL", GUIDED: "GUIDED", INITIALISING: "INITIALISING"}
# Rover's Mode::has_manual_input() and is_autopilot_mode() (Rover/mode.h)
_MANUAL_INPUT = frozenset({MANUAL, ACRO, STEERING, INITIALISING})
_AUTOPILOT = frozenset({AUTO, GUIDED, RTL, SMART_RTL, LOITER, FOLLOW, DOCK, CIRCLE})
# Rover's Mode::requires_position(): entering one of these while armed needs the EKF position
POSITION_MODES = _AUTOPILOT

# EKF_STATUS_REPORT flags in the order real SITL reports them: uninitialised (1024), none for a moment (0),
# then attitude, velocities, vertical position and constant-position mode (167), then with GPS horizontal
# positions too (831).
EKF_UNINITIALIZED = m.EKF_UNINITIALIZED
EKF_ALIGNED = (m.EKF_ATTITUDE | m.EKF_VELOCITY_HORIZ | m.EKF_VELOCITY_VERT | m.EKF_POS_VERT_ABS
               | m.EKF_CONST_POS_MODE)
EKF_POSITION = (m.EKF_ATTITUDE | m.EKF_VELOCITY_HORIZ | m.EKF_VELOCITY_VERT | m.EKF_POS_HORIZ_REL
                | m.EKF_POS_HORIZ_ABS | m.EKF_POS_VERT_ABS | m.EKF_PRED_POS_HORIZ_REL | m.EKF_PRED_POS_HORIZ_ABS)

# SYS_STATUS onboard_control_sensors_* of ArduRover 4.7 SITL (rover.parm), without GPS, AHRS, prearm, logging.
SENSORS_PRESENT = 322034703
SENSORS_ENABLED = 302088207
SENSORS_HEALTH = 51478799
_GPS = m.MAV_SYS_STATUS_SENSOR_GPS
_AHRS = m.MAV_SYS_STATUS_AHRS
_PREARM = m.MAV_SYS_STATUS_PREARM_CHECK
_LOGGING = m.MAV_SYS_STATUS_LOGGING

# What the simulated u-blox reports once it has a fix.
GPS_FIX_TYPE = m.GPS_FIX_TYPE_RTK_FIXED
GPS_SATELLITES = 10
GPS_EPH, GPS_EPV = 121, 200
GPS_ACCURACY_MM = 300
UNKNOWN_U16 = 65535


@dataclass(frozen=True)
class BootTimes:
    """Seconds after boot at which each stage is reached (ArduRover 4.7 SITL, speedup 1, measured).

    mission_unsupported_s: before it the mission protocol does not exist yet (MISSION_ACK UNSUPPORTED);
    first_heartbeat_s: the first HEARTBEAT, while still INITIALISING; init_s: INITIALISING ends;
    ekf_started_s: EKF flags no longer "uninitialised"; ekf_attitude_s: EKF aligned; gps_fix_s: 3-D fix;
    home_delay_s: from the fix to the home being set; prearm_s: arming checks pass; ekf_ready_s: EKF
    absolute horizontal position (never before the fix; the EKF stages come no later than it).
    """

    init_s: float = 2.37
    first_heartbeat_s: float = 1.0
    mission_unsupported_s: float = 0.03
    ekf_started_s: float = 5.7
    ekf_attitude_s: float = 6.1
    gps_fix_s: float = 9.8
    home_delay_s: float = 0.55
    prearm_s: float = 24.0
    ekf_ready_s: float = 41.9

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number of seconds >= 0, got {value!r}")

    @property
    def home_s(self) -> float:
        """When the home is set (HOME_POSITION, mission item 0)."""
        return self.gps_fix_s + self.home_delay_s


@dataclass(frozen=True)
class Sensors:
    """What the vehicle knows `t` seconds after boot."""

    gps_fix: bool
    home_set: bool
    prearm_ok: bool
    ekf_flags: int

    @property
    def ekf_position(self) -> bool:
        return bool(self.ekf_flags & m.EKF_POS_HORIZ_ABS)


def sensors_at(t: float, times: BootTimes) -> Sensors:
    """The sensor state at `t` seconds after boot."""
    fix = t >= times.gps_fix_s
    ready = max(times.ekf_ready_s, times.gps_fix_s)
    if t >= ready:
        flags = EKF_POSITION
    elif t >= min(times.ekf_attitude_s, ready):
        flags = EKF_ALIGNED
    elif t >= min(times.ekf_started_s, ready):
        flags = 0
    else:
        flags = EKF_UNINITIALIZED
    return Sensors(fix, t >= times.home_s, t >= times.prearm_s, flags)


def base_mode(mode: int, armed: bool) -> int:
    """MAV_MODE_FLAG bits as Rover reports them (GCS_MAVLINK_Rover::base_mode)."""
    flags = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mode in _MANUAL_INPUT:
        flags |= m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if mode in _AUTOPILOT:
        flags |= m.MAV_MODE_FLAG_GUIDED_ENABLED
    if armed and mode != INITIALISING:
        flags |= m.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def system_status(mode: int) -> int:
    """MAV_STATE as Rover reports it: calibrating while initialising, standby in HOLD, active otherwise
    (armed or not)."""
    if mode == INITIALISING:
        return m.MAV_STATE_CALIBRATING
    return m.MAV_STATE_STANDBY if mode == HOLD else m.MAV_STATE_ACTIVE


def heartbeat(mode: int, armed: bool, mav_type: int = m.MAV_TYPE_GROUND_ROVER) -> m.MAVLink_heartbeat_message:
    """A Rover HEARTBEAT (type GROUND_ROVER unless told, autopilot ARDUPILOTMEGA, custom_mode = mode)."""
    return m.MAVLink_heartbeat_message(
        mav_type, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode(mode, armed), mode, system_status(mode), 3)


def sys_status(sensors: Sensors, armed: bool) -> m.MAVLink_sys_status_message:
    """SYS_STATUS: GPS present, enabled and healthy from the fix; AHRS enabled and prearm healthy once the
    arming checks pass; AHRS healthy with the EKF position; logging enabled while armed."""
    present, enabled, health = SENSORS_PRESENT, SENSORS_ENABLED, SENSORS_HEALTH
    if sensors.gps_fix:
        present, enabled, health = present | _GPS, enabled | _GPS, health | _GPS
    if sensors.prearm_ok:
        enabled, health = enabled | _AHRS, health | _PREARM
    if sensors.ekf_position:
        health |= _AHRS
    if armed:
        enabled |= _LOGGING
    return m.MAVLink_sys_status_message(present, enabled, health, 0, 12600, 0, 100, 0, 0, 0, 0, 0, 0)


def gps_raw_int(sensors: Sensors, boot_us: int, lat_e7: int, lon_e7: int, alt_mm: int) -> m.MAVLink_gps_raw_int_message:
    """GPS_RAW_INT: all zeros (accuracies unknown) before the fix, then an RTK-fixed position."""
    if not sensors.gps_fix:
        return m.MAVLink_gps_raw_int_message(0, m.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, UNKNOWN_U16, UNKNOWN_U16, 0, 0, 0,
                                             0, 0, 0, 0, 0, 0)
    return m.MAVLink_gps_raw_int_message(boot_us, GPS_FIX_TYPE, lat_e7, lon_e7, alt_mm, GPS_EPH, GPS_EPV, 0, 0,
                                         GPS_SATELLITES, alt_mm, GPS_ACCURACY_MM, GPS_ACCURACY_MM, 0, 0, 0)


def ekf_status_report(sensors: Sensors) -> m.MAVLink_ekf_status_report_message:
    """EKF_STATUS_REPORT with the flags of the boot stage (variances zero: a still, perfect simulation)."""
    return m.MAVLink_ekf_status_report_message(sensors.ekf_flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def home_position(sensors: Sensors, boot_us: int, lat_e7: int, lon_e7: int,
                  alt_mm: int) -> m.MAVLink_home_position_message:
    """HOME_POSITION; its local x, y, z are NaN until the EKF has a position."""
    local = 0.0 if sensors.ekf_position else math.nan
    return m.MAVLink_home_position_message(lat_e7, lon_e7, alt_mm, local, local, local, [math.nan] * 4,
                                           0.0, 0.0, 0.0, boot_us)
