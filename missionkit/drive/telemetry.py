"""What one vehicle last told us, as a frozen snapshot fed pymavlink messages: link liveness, mode and
arming, GPS fix, EKF flags, position and heading, recent STATUSTEXTs. Pure, so `preflight` can judge it."""
from __future__ import annotations

import os
from dataclasses import dataclass, replace

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

TEXTS_KEPT = 8
_NO_HEADING = 65535


@dataclass(frozen=True)
class Telemetry:
    """One vehicle's last reported state. Times (`heard_at`, `heartbeat_at`) are the caller's clock at
    receipt; `time_boot_ms` is the vehicle's own. None means not reported yet (or, for lat/lon and
    heading, reported as unknown: ArduPilot sends 0, 0 before it has a position and hdg 65535)."""

    sysid: int
    heard_at: float | None = None
    heartbeat_at: float | None = None
    mode: int | None = None
    armed: bool | None = None
    fix_type: int | None = None
    ekf_flags: int | None = None
    lat: float | None = None
    lon: float | None = None
    heading_deg: float | None = None
    time_boot_ms: int | None = None
    texts: tuple[str, ...] = ()

    @property
    def ekf_position(self) -> bool:
        """The EKF has an absolute horizontal position (EKF_POS_HORIZ_ABS) and is initialised."""
        flags = self.ekf_flags
        return flags is not None and bool(flags & mav.EKF_POS_HORIZ_ABS) and not flags & mav.EKF_UNINITIALIZED


def _text(value: str | bytes) -> str:
    return (value.decode(errors="replace") if isinstance(value, bytes) else value).rstrip("\x00")


def update(t: Telemetry, msg, now: float) -> Telemetry:
    """`t` after `msg` (a pymavlink message) arrived at `now`. Messages from other systems, and
    HEARTBEATs of components that are not an autopilot, change nothing. A GLOBAL_POSITION_INT whose
    time_boot_ms went backwards means the vehicle rebooted: everything known before is dropped."""
    if msg is None or msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != t.sysid:
        return t
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        if msg.autopilot == mav.MAV_AUTOPILOT_INVALID:
            return t
        return replace(t, heard_at=now, heartbeat_at=now, mode=msg.custom_mode,
                       armed=bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED))
    t = replace(t, heard_at=now)
    if kind == "GPS_RAW_INT":
        return replace(t, fix_type=msg.fix_type)
    if kind == "EKF_STATUS_REPORT":
        return replace(t, ekf_flags=msg.flags)
    if kind == "GLOBAL_POSITION_INT":
        if t.time_boot_ms is not None and msg.time_boot_ms < t.time_boot_ms:
            t = Telemetry(sysid=t.sysid, heard_at=now)
        known = (msg.lat, msg.lon) != (0, 0)
        return replace(t, time_boot_ms=msg.time_boot_ms,
                       lat=msg.lat * 1e-7 if known else None, lon=msg.lon * 1e-7 if known else None,
                       heading_deg=msg.hdg / 100.0 if msg.hdg != _NO_HEADING else None)
    if kind == "STATUSTEXT":
        return replace(t, texts=(t.texts + (_text(msg.text),))[-TEXTS_KEPT:])
    return t
