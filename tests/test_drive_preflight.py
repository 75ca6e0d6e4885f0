"""Vehicle telemetry fed pymavlink messages, and the preflight check that refuses to drive a robot
that is not ready: synthetic messages for each reason, then a live mock autopilot through its boot."""
from __future__ import annotations

import os
import time
from dataclasses import replace

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as m  # noqa: E402
from pyproj import Geod  # noqa: E402

from missionkit.drive.preflight import heading_error_deg, preflight  # noqa: E402
from missionkit.drive.telemetry import TEXTS_KEPT, Telemetry, update  # noqa: E402
from missionkit.mission.start import MissionStart  # noqa: E402
from sitl.mock import MockRover  # noqa: E402

START = MissionStart(46.3368, 3.4304, 30.0)
GEOD = Geod(ellps="WGS84")
EKF_GOOD = (m.EKF_ATTITUDE | m.EKF_VELOCITY_HORIZ | m.EKF_VELOCITY_VERT | m.EKF_POS_HORIZ_REL
            | m.EKF_POS_HORIZ_ABS | m.EKF_POS_VERT_ABS | m.EKF_PRED_POS_HORIZ_REL | m.EKF_PRED_POS_HORIZ_ABS)
MANUAL = 0


def sent(msg, sysid: int = 1, compid: int = 1):
    """`msg` as it arrives from system `sysid` (packing gives it its header)."""
    msg.pack(m.MAVLink(None, srcSystem=sysid, srcComponent=compid))
    return msg


def heartbeat(sysid: int = 1, mode: int = MANUAL, armed: bool = False, autopilot: int = m.MAV_AUTOPILOT_ARDUPILOTMEGA):
    base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return sent(m.MAVLink_heartbeat_message(m.MAV_TYPE_GROUND_ROVER, autopilot, base, mode, m.MAV_STATE_STANDBY, 3),
                sysid)


def gps(fix_type: int = 3, sysid: int = 1):
    return sent(m.MAVLink_gps_raw_int_message(0, fix_type, 0, 0, 0, 65535, 65535, 0, 0, 10), sysid)


def ekf(flags: int = EKF_GOOD, sysid: int = 1):
    return sent(m.MAVLink_ekf_status_report_message(flags, 0, 0, 0, 0, 0), sysid)


def position(lat: float = START.lat, lon: float = START.lon, heading_deg: float = START.heading_deg,
             boot_ms: int = 10_000, sysid: int = 1):
    hdg = 65535 if heading_deg is None else round(heading_deg * 100) % 36000
    return sent(m.MAVLink_global_position_int_message(boot_ms, round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0,
                                                      hdg), sysid)


def fed(*msgs, sysid: int = 1, now: float = 10.0) -> Telemetry:
    t = Telemetry(sysid=sysid)
    for msg in msgs:
        t = update(t, msg, now)
    return t


def ready_msgs(sysid: int = 1, **pos) -> list:
    return [heartbeat(sysid), gps(sysid=sysid), ekf(sysid=sysid), position(sysid=sysid, **pos)]


def check(name: str, t: Telemetry, now: float = 10.0, onboard: bool | None = True, force: bool = False,
          **limits) -> list[str]:
    return preflight(name, t, now, START, onboard, force, **limits)


# --- telemetry ------------------------------------------------------------------------------------


def test_update_records_what_the_vehicle_reports() -> None:
    t = fed(heartbeat(mode=4, armed=True), gps(fix_type=5), ekf(), position(heading_deg=123.45, boot_ms=777),
            sent(m.MAVLink_statustext_message(6, b"PreArm: hello")), now=3.5)
    assert (t.mode, t.armed, t.fix_type, t.ekf_flags, t.time_boot_ms) == (4, True, 5, EKF_GOOD, 777)
    assert t.lat == pytest.approx(START.lat, abs=1e-7) and t.lon == pytest.approx(START.lon, abs=1e-7)
    assert t.heading_deg == pytest.approx(123.45)
    assert t.heard_at == t.heartbeat_at == 3.5 and t.ekf_position
    assert t.texts == ("PreArm: hello",)


def test_update_ignores_other_systems_and_non_autopilot_heartbeats() -> None:
    t = fed(*ready_msgs())
    assert fed(*ready_msgs(), heartbeat(sysid=2, armed=True), gps(fix_type=0, sysid=2), ekf(0, sysid=2)) == t
    gcs_heartbeat = heartbeat(armed=True, mode=10, autopilot=m.MAV_AUTOPILOT_INVALID)
    assert update(t, gcs_heartbeat, 99.0) == t


def test_unknown_position_and_heading_are_none() -> None:
    t = fed(position(lat=0.0, lon=0.0, heading_deg=None))
    assert (t.lat, t.lon, t.heading_deg) == (None, None, None)


def test_a_reboot_forgets_the_fix_and_the_ekf() -> None:
    t = fed(*ready_msgs(), position(boot_ms=500, lat=0.0, lon=0.0))
    assert (t.fix_type, t.ekf_flags, t.mode, t.time_boot_ms) == (None, None, None, 500)
    assert check("r1", t) == ["r1: no HEARTBEAT heard from sysid 1"]


def test_only_the_latest_statustexts_are_kept() -> None:
    texts = [sent(m.MAVLink_statustext_message(6, f"text {i}".encode())) for i in range(TEXTS_KEPT + 3)]
    assert fed(*texts).texts == tuple(f"text {i}" for i in range(3, TEXTS_KEPT + 3))


# --- preflight ------------------------------------------------------------------------------------


def test_ready_when_everything_is_right() -> None:
    assert check("r1", fed(*ready_msgs())) == []


def test_far_from_the_start() -> None:
    lon, lat, _ = GEOD.fwd(START.lon, START.lat, 200.0, 3.4)
    assert check("r2", fed(*ready_msgs(lat=lat, lon=lon))) == ["r2: 3.4 m from its mission's start (at most 2.0 m)"]
    lon, lat, _ = GEOD.fwd(START.lon, START.lat, 200.0, 1.8)
    assert check("r2", fed(*ready_msgs(lat=lat, lon=lon))) == []
    assert check("r2", fed(*ready_msgs(lat=lat, lon=lon)), max_distance_m=1.5) == [
        "r2: 1.8 m from its mission's start (at most 1.5 m)"]


def test_heading_off_the_first_leg() -> None:
    assert check("r2", fed(*ready_msgs(heading_deg=77.0))) == ["r2: heading 47° off its first leg (at most 20°)"]
    assert check("r2", fed(*ready_msgs(heading_deg=15.0))) == []
    assert check("r2", fed(*ready_msgs(heading_deg=None))) == ["r2: no heading reported (GLOBAL_POSITION_INT)"]


@pytest.mark.parametrize("heading, wanted, error", [(350.0, 10.0, 20.0), (10.0, 350.0, 20.0), (0.0, 180.0, 180.0),
                                                    (359.0, 0.0, 1.0), (30.0, 30.0, 0.0), (200.0, 10.0, 170.0)])
def test_heading_error_wraps_round_north(heading: float, wanted: float, error: float) -> None:
    assert heading_error_deg(heading, wanted) == pytest.approx(error)


def test_no_3d_fix() -> None:
    t = fed(*ready_msgs(), gps(fix_type=1))
    assert check("r1", t) == ["r1: no 3-D GPS fix (fix_type 1)"]


def test_no_ekf_position_and_placement_is_not_judged_without_it() -> None:
    lon, lat, _ = GEOD.fwd(START.lon, START.lat, 90.0, 50.0)
    t = fed(*ready_msgs(lat=lat, lon=lon, heading_deg=200.0), ekf(EKF_GOOD & ~m.EKF_POS_HORIZ_ABS))
    assert check("r1", t) == ["r1: no EKF absolute position"]
    assert check("r1", replace(t, ekf_flags=EKF_GOOD | m.EKF_UNINITIALIZED)) == ["r1: no EKF absolute position"]


def test_armed_needs_force() -> None:
    t = fed(*ready_msgs(), heartbeat(armed=True))
    assert check("r3", t) == ["r3: armed; use --force"]
    assert check("r3", t, force=True) == []


def test_the_mission_on_board_must_match() -> None:
    t = fed(*ready_msgs())
    assert check("r3", t, onboard=False) == ["r3: the mission on board differs from the plan"]
    assert check("r3", t, onboard=None) == ["r3: the mission on board has not been compared with the plan"]


def test_a_silent_link_is_the_only_reason() -> None:
    t = fed(*ready_msgs(), heartbeat(armed=True), gps(fix_type=1), now=10.0)
    assert check("r1", t, now=12.3) == ["r1: link silent for 2.3 s"]
    assert check("r1", t, now=12.3, silent_after_s=3.0) == ["r1: armed; use --force",
                                                                   "r1: no 3-D GPS fix (fix_type 1)"]


def test_no_heartbeat_yet() -> None:
    assert check("r4", fed(gps(), ekf(), position(), sysid=4)) == ["r4: no HEARTBEAT heard from sysid 4"]


def test_every_reason_at_once_and_nothing_yet_heard() -> None:
    t = fed(heartbeat(mode=16, armed=True))
    assert check("r5", t, onboard=False) == [
        "r5: still initialising", "r5: armed; use --force", "r5: the mission on board differs from the plan",
        "r5: no GPS_RAW_INT heard yet", "r5: no EKF_STATUS_REPORT heard yet"]
    assert check("r5", fed(heartbeat(), gps(), ekf())) == ["r5: no GLOBAL_POSITION_INT heard yet"]
    assert check("r5", fed(*ready_msgs(lat=0.0, lon=0.0))) == ["r5: no position reported (GLOBAL_POSITION_INT)"]


def test_bad_limits_are_refused() -> None:
    with pytest.raises(ValueError, match="max_distance_m"):
        check("r1", fed(*ready_msgs()), max_distance_m=float("nan"))
    with pytest.raises(ValueError, match="silent_after_s"):
        check("r1", fed(*ready_msgs()), silent_after_s=-1.0)


# --- a live mock autopilot --------------------------------------------------------------------------


def test_a_booting_mock_becomes_ready_at_its_home() -> None:
    start = MissionStart(46.3368, 3.4304, 30.0)
    mock = MockRover(sysid=7, home=(start.lat, start.lon, 250.0), heading_deg=start.heading_deg,
                     init_seconds=0.1, telemetry_hz=10.0, gps_fix_s=0.5, home_delay_s=0.0, prearm_s=0.5,
                     ekf_ready_s=0.9).start()
    conn = mavutil.mavlink_connection(mock.gcs_connection, source_system=255)
    try:
        t, seen, deadline = Telemetry(sysid=7), [], time.monotonic() + 5.0
        while time.monotonic() < deadline:
            msg = conn.recv_match(blocking=True, timeout=0.2)
            now = time.monotonic()
            t = update(t, msg, now)
            if t.fix_type is not None and t.ekf_flags is not None:
                reasons = preflight("r7", t, now, start, True, False)
                seen.append(reasons)
                if not reasons:
                    break
    finally:
        conn.close()
        mock.stop()
    assert seen and seen[-1] == [], seen[-3:]
    early = seen[0]
    assert "r7: no 3-D GPS fix (fix_type 0)" in early and "r7: no EKF absolute position" in early
    assert any(r == ["r7: no EKF absolute position"] for r in seen), "the fix comes before the EKF position"
    assert t.fix_type >= 3 and t.ekf_position and t.armed is False
    _, _, distance = GEOD.inv(t.lon, t.lat, start.lon, start.lat)
    assert distance < 0.05 and heading_error_deg(t.heading_deg, start.heading_deg) < 1.0
