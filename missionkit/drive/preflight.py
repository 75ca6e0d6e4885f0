"""Whether one robot may start driving: every reason it may not, one line each naming the robot and the
figure, so `missionkit drive` can refuse to move any robot until all of them are ready."""
from __future__ import annotations

import math

from pyproj import Geod

from missionkit.drive.telemetry import Telemetry
from missionkit.mission.start import MissionStart

_GEOD = Geod(ellps="WGS84")
ROVER_INITIALISING = 16
GPS_3D_FIX = 3


def heading_error_deg(heading_deg: float, wanted_deg: float) -> float:
    """How far `heading_deg` is from `wanted_deg` either way round, 0..180 degrees."""
    return abs((heading_deg - wanted_deg + 180.0) % 360.0 - 180.0)


def preflight(robot_name: str, telemetry: Telemetry, now: float, start: MissionStart,
              onboard_matches: bool | None, force: bool, max_distance_m: float = 2.0,
              max_heading_deg: float = 20.0, silent_after_s: float = 1.0,
              start_label: str = "its mission's start") -> list[str]:
    """Every reason `robot_name` is not ready to drive its mission from `start`, empty when it is.

    `onboard_matches` is whether the mission read back from the vehicle equals the plan's (None: not
    checked, which is not ready). Armed is refused unless `force`. A silent link, or no HEARTBEAT at
    all, is the only reason given (the rest would be stale); distance and heading are judged only once
    the EKF has an absolute position, since before that the reported position means nothing.
    """
    for name, value in (("max_distance_m", max_distance_m), ("max_heading_deg", max_heading_deg),
                        ("silent_after_s", silent_after_s)):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"preflight: {name} must be a finite number >= 0, got {value!r}")
    t = telemetry
    if t.heartbeat_at is None:
        return [f"{robot_name}: no HEARTBEAT heard from sysid {t.sysid}"]
    silent = now - (t.heard_at if t.heard_at is not None else t.heartbeat_at)
    if silent > silent_after_s:
        return [f"{robot_name}: link silent for {silent:.1f} s"]

    reasons = []
    if t.mode == ROVER_INITIALISING:
        reasons.append(f"{robot_name}: still initialising")
    if t.armed and not force:
        reasons.append(f"{robot_name}: armed; use --force")
    if onboard_matches is None:
        reasons.append(f"{robot_name}: the mission on board has not been compared with the plan")
    elif not onboard_matches:
        reasons.append(f"{robot_name}: the mission on board differs from the plan")
    if t.fix_type is None:
        reasons.append(f"{robot_name}: no GPS_RAW_INT heard yet")
    elif t.fix_type < GPS_3D_FIX:
        reasons.append(f"{robot_name}: no 3-D GPS fix (fix_type {t.fix_type})")
    if t.ekf_flags is None:
        reasons.append(f"{robot_name}: no EKF_STATUS_REPORT heard yet")
    elif not t.ekf_position:
        reasons.append(f"{robot_name}: no EKF absolute position")
    else:
        reasons += _placement(robot_name, t, start, max_distance_m, max_heading_deg, start_label)
    return reasons


def _placement(robot_name: str, t: Telemetry, start: MissionStart, max_distance_m: float,
               max_heading_deg: float, start_label: str) -> list[str]:
    """Distance from the mission's start and heading off its first leg, as far as they are reported."""
    if t.time_boot_ms is None:
        return [f"{robot_name}: no GLOBAL_POSITION_INT heard yet"]
    reasons = []
    if t.lat is None or t.lon is None:
        reasons.append(f"{robot_name}: no position reported (GLOBAL_POSITION_INT)")
    else:
        _, _, distance = _GEOD.inv(t.lon, t.lat, start.lon, start.lat)
        if distance > max_distance_m:
            reasons.append(f"{robot_name}: {distance:.1f} m from {start_label} (at most {max_distance_m:.1f} m)")
    if t.heading_deg is None:
        reasons.append(f"{robot_name}: no heading reported (GLOBAL_POSITION_INT)")
    else:
        off = heading_error_deg(t.heading_deg, start.heading_deg)
        if off > max_heading_deg:
            along = "its first leg" if start_label == "its mission's start" else f"its path {start_label}"
            reasons.append(f"{robot_name}: heading {off:.0f}° off {along} (at most {max_heading_deg:.0f}°)")
    return reasons
