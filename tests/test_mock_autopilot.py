"""The mock autopilot against plain pymavlink ground stations, on loopback only."""
from __future__ import annotations

import contextlib
import math
import os
import socket
import time
from collections.abc import Callable, Iterator
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from missionkit.fleet import parse_fleet  # noqa: E402
from sitl.fixture import make_mock_fleet, mock_fleet  # noqa: E402,F401
from sitl.fleet import MockFleet, start_shared_udp, stop_all  # noqa: E402
from sitl import vehicle_state as vs  # noqa: E402
from sitl.mock import MockRover  # noqa: E402

m = mavutil.mavlink
HOME = (46.3368, 3.4304, 250.0)
FAST = {"init_seconds": 0.1, "telemetry_hz": 10.0, "gps_fix_s": 0.2, "home_delay_s": 0.0, "prearm_s": 0.2,
        "ekf_ready_s": 0.3}


# --- helpers --------------------------------------------------------------------------------------


@pytest.fixture
def stack() -> Iterator[contextlib.ExitStack]:
    with contextlib.ExitStack() as s:
        yield s


@pytest.fixture
def rover(stack: contextlib.ExitStack) -> Callable[..., MockRover]:
    """Start a MockRover (fast timers unless overridden), stopped at teardown."""
    def start(**options: Any) -> MockRover:
        return stack.enter_context(MockRover(**{**FAST, **options}))
    return start


@pytest.fixture
def gcs(stack: contextlib.ExitStack) -> Callable[..., Any]:
    """Open a pymavlink ground station on a mock (source_system 255 by default), closed at teardown."""
    def connect(mock: MockRover, source_system: int = 255) -> Any:
        conn = mavutil.mavlink_connection(mock.gcs_connection, source_system=source_system)
        stack.callback(conn.close)
        return conn
    return connect


def recv(conn: Any, types: str | list[str], timeout: float = 2.0,
         cond: Callable[[Any], bool] = lambda msg: True) -> Any:
    """The next message of one of `types` satisfying `cond`, or None after `timeout`."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=types, blocking=True, timeout=left)
        if msg is not None and cond(msg):
            return msg
    return None


def collect(conn: Any, types: str | list[str], seconds: float) -> list[Any]:
    """Every message of `types` for `seconds`."""
    out, deadline = [], time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=types, blocking=True, timeout=left)
        if msg is not None:
            out.append(msg)
    return out


def ready(mock: MockRover, timeout: float = 3.0) -> None:
    """Wait until the mock has left INITIALISING."""
    deadline = time.monotonic() + timeout
    while mock.mode == 16:
        assert time.monotonic() < deadline, "mock never left INITIALISING"
        time.sleep(0.01)


def booted_for(mock: MockRover, seconds: float, timeout: float = 3.0) -> None:
    """Wait until the mock's own clock says `seconds` since boot."""
    deadline = time.monotonic() + timeout
    while mock.boot_seconds < seconds:
        assert time.monotonic() < deadline, f"mock never reached {seconds} s after boot"
        time.sleep(0.01)


def waypoints(n: int, frame: int = 3) -> list[tuple]:
    """n items: a placeholder home at seq 0, then NAV_WAYPOINTs 1 m apart (degE7 lat/lon)."""
    items = [(0, 0, 16, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)]
    for seq in range(1, n):
        items.append((seq, frame, 16, 0.0, 0.0, 0.0, 0.0,
                      round((HOME[0] + seq * 9e-6) * 1e7), round(HOME[1] * 1e7), 0.0))
    return items


def send_item(conn: Any, item: tuple, target: int = 1) -> None:
    seq, frame, cmd, p1, p2, p3, p4, x, y, z = item
    conn.mav.mission_item_int_send(target, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, 0)


def upload(conn: Any, items: list[tuple], target: int = 1, timeout: float = 3.0) -> tuple[Any, list[str]]:
    """Upload `items` answering every request; returns (final MISSION_ACK or None, request types seen)."""
    conn.mav.mission_count_send(target, 1, len(items), 0)
    kinds: list[str] = []
    while True:
        msg = recv(conn, ["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], timeout,
                   lambda msg: msg.get_srcSystem() == target)
        if msg is None or msg.get_type() == "MISSION_ACK":
            return msg, kinds
        kinds.append(msg.get_type())
        send_item(conn, items[msg.seq], target)


def download(conn: Any, target: int = 1) -> list[Any]:
    """Download the mission with MISSION_REQUEST_INT and end with the GCS's MISSION_ACK."""
    conn.mav.mission_request_list_send(target, 1, 0)
    count = recv(conn, "MISSION_COUNT", cond=lambda msg: msg.get_srcSystem() == target)
    assert count is not None
    out = []
    for seq in range(count.count):
        conn.mav.mission_request_int_send(target, 1, seq, 0)
        item = recv(conn, "MISSION_ITEM_INT", cond=lambda msg, s=seq: msg.seq == s)
        assert item is not None, f"no MISSION_ITEM_INT {seq}"
        out.append(item)
    conn.mav.mission_ack_send(target, 1, m.MAV_MISSION_ACCEPTED, 0)
    return out


# --- telemetry and boot ---------------------------------------------------------------------------


def test_heartbeat_and_position(rover, gcs):
    mock = rover(sysid=3)
    conn = gcs(mock)
    ready(mock)
    hb = recv(conn, "HEARTBEAT", cond=lambda msg: msg.custom_mode == vs.MANUAL)
    assert hb is not None
    assert (hb.type, hb.autopilot, hb.mavlink_version) == (m.MAV_TYPE_GROUND_ROVER, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 3)
    # MANUAL disarmed, as ArduRover 4.7 SITL reports it: custom mode and manual input, system ACTIVE
    assert hb.base_mode == m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED == 65
    assert hb.system_status == m.MAV_STATE_ACTIVE
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (3, 1)
    pos = recv(conn, "GLOBAL_POSITION_INT", cond=lambda msg: msg.lat != 0)  # once the GPS has a fix
    assert (pos.lat, pos.lon) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7))
    assert recv(conn, "MISSION_CURRENT") is not None


def test_default_timers_are_ardurover_4_7_sitls():
    """The figures measured on ArduRover 4.7 SITL at speedup 1 (see the probe)."""
    mock = MockRover()
    try:
        config = mock._mission.config
        assert (config.item_resend_s, config.upload_timeout_s, config.capacity) == (1.0, 8.0, 655)
        assert (mock.init_seconds, mock.telemetry_period, mock.home_position[:2]) == (2.37, 1.0, HOME[:2])
        assert mock.loop_hz == 50.0  # SCHED_LOOP_RATE: one lockstep item per 20 ms
        t = mock.times
        assert (t.mission_unsupported_s, t.first_heartbeat_s, t.gps_fix_s, t.home_s, t.prearm_s, t.ekf_ready_s) \
            == pytest.approx((0.03, 1.0, 9.8, 10.35, 24.0, 41.9))
        assert mock.initial_mode == vs.MANUAL and mock.boot_on_connect and not mock.set_mode_ack
    finally:
        mock.stop()


def test_initialising_then_manual_and_no_space_meanwhile(rover, gcs):
    mock = rover(init_seconds=0.5)
    conn = gcs(mock)
    assert recv(conn, "HEARTBEAT").custom_mode == 16
    conn.mav.mission_count_send(1, 1, 5, 0)
    ack = recv(conn, "MISSION_ACK")
    assert ack.type == m.MAV_MISSION_NO_SPACE
    assert (ack.target_system, ack.target_component) == (255, 0)
    assert mock.uploads_started == 0
    after = recv(conn, "HEARTBEAT", cond=lambda msg: msg.custom_mode != 16)
    assert after.custom_mode == vs.MANUAL
    ack, _ = upload(conn, waypoints(3))
    assert ack.type == m.MAV_MISSION_ACCEPTED


def test_no_space_over_capacity(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    conn.mav.mission_count_send(1, 1, 656, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_NO_SPACE
    assert "Only 655 items are supported" in recv(conn, "STATUSTEXT").text
    conn.mav.mission_count_send(1, 1, 655, 0)
    assert recv(conn, ["MISSION_REQUEST", "MISSION_ACK"]).get_type() == "MISSION_REQUEST"


# --- upload ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("request_int, expected", [(False, "MISSION_REQUEST"), (True, "MISSION_REQUEST_INT")])
def test_upload_20_items(rover, gcs, request_int, expected):
    mock = rover(request_int=request_int)
    conn = gcs(mock)
    ready(mock)
    ack, kinds = upload(conn, waypoints(20))
    assert ack.type == m.MAV_MISSION_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 0)
    assert kinds == [expected] * 20
    assert len(mock.mission_items) == 20 and mock.uploads_started == 1
    assert not mock.receiving


def items_per_loop(mock: MockRover) -> list[int]:
    loops: dict[int, int] = {}
    for r in mock.received:
        if r.type == "MISSION_ITEM_INT":
            loops[r.loop] = loops.get(r.loop, 0) + 1
    return [loops[k] for k in sorted(loops)]


def test_an_item_waits_for_the_next_scheduler_loop(rover, gcs):
    """One upload item per loop when the ground station waits for each request, as on ArduPilot."""
    mock = rover(loop_hz=20)
    conn = gcs(mock)
    ready(mock)
    t = time.monotonic()
    ack, _ = upload(conn, waypoints(12))
    took = time.monotonic() - t
    assert ack is not None and ack.type == m.MAV_MISSION_ACCEPTED
    assert items_per_loop(mock) == [1] * 12
    assert took >= 11 / 20  # eleven loops at least between the first item and the last


def test_items_sent_ahead_are_stored_in_one_loop(rover, gcs):
    """ArduPilot takes any item whose seq it expects next, requested or not: twelve items that
    arrive together are all handled, in order, by one loop."""
    mock = rover(loop_hz=20)
    conn = gcs(mock)
    ready(mock)
    items = waypoints(12)
    conn.mav.mission_count_send(1, 1, len(items), 0)
    assert recv(conn, "MISSION_REQUEST", cond=lambda msg: msg.seq == 0) is not None
    for item in items:
        send_item(conn, item)
    ack = recv(conn, "MISSION_ACK")
    assert ack is not None and ack.type == m.MAV_MISSION_ACCEPTED
    assert items_per_loop(mock) == [12]
    assert [i.seq for i in mock.mission_items] == list(range(12))


def test_rerequest_after_resend_interval(rover, gcs):
    mock = rover(item_resend_s=0.3)
    conn = gcs(mock)
    ready(mock)
    conn.mav.mission_count_send(1, 1, 3, 0)
    first = recv(conn, "MISSION_REQUEST")
    t0 = time.monotonic()
    again = recv(conn, "MISSION_REQUEST")  # the item is withheld
    assert again.seq == first.seq == 0
    assert 0.25 <= time.monotonic() - t0 < 0.9
    send_item(conn, waypoints(3)[0])
    assert recv(conn, "MISSION_REQUEST").seq == 1


def test_invalid_sequence_then_upload_goes_on(rover, gcs):
    mock = rover(item_resend_s=0.3)
    conn = gcs(mock)
    ready(mock)
    items = waypoints(4)
    conn.mav.mission_count_send(1, 1, 4, 0)
    assert recv(conn, "MISSION_REQUEST").seq == 0
    send_item(conn, items[2])
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_INVALID_SEQUENCE
    assert mock.receiving
    request = recv(conn, "MISSION_REQUEST")
    assert request.seq == 0  # asked again after the resend interval
    for item in items:
        send_item(conn, item)
        msg = recv(conn, ["MISSION_REQUEST", "MISSION_ACK"])
    assert msg.get_type() == "MISSION_ACK" and msg.type == m.MAV_MISSION_ACCEPTED


def test_second_gcs_denied_first_upload_completes(rover, gcs):
    mock = rover()
    first, second = gcs(mock), gcs(mock, source_system=254)
    ready(mock)
    items = waypoints(5)
    first.mav.mission_count_send(1, 1, 5, 0)
    assert recv(first, "MISSION_REQUEST").seq == 0
    send_item(first, items[0])
    assert recv(first, "MISSION_REQUEST").seq == 1
    second.mav.mission_count_send(1, 1, 3, 0)
    denied = recv(second, "MISSION_ACK")
    assert denied.type == m.MAV_MISSION_DENIED and denied.target_system == 254
    # an item from the other GCS is DENIED too; ArduPilot sends that answer on the uploading link
    send_item(second, items[1])
    quirk = recv(first, "MISSION_ACK")
    assert quirk.type == m.MAV_MISSION_DENIED and quirk.target_system == 254
    for item in items[1:]:
        send_item(first, item)
        msg = recv(first, ["MISSION_REQUEST", "MISSION_ACK"])
    assert msg.type == m.MAV_MISSION_ACCEPTED and msg.target_system == 255
    assert mock.uploads_started == 1 and len(mock.mission_items) == 5


def test_upload_cancelled_after_timeout(rover, gcs):
    mock = rover(item_resend_s=0.3, upload_timeout_s=0.8)
    conn = gcs(mock)
    ready(mock)
    conn.mav.mission_count_send(1, 1, 3, 0)
    t0 = time.monotonic()
    texts = []
    ack = recv(conn, ["MISSION_ACK", "STATUSTEXT"], timeout=3.0,
               cond=lambda msg: msg.get_type() == "MISSION_ACK" or texts.append(msg.text))
    assert ack.type == m.MAV_MISSION_OPERATION_CANCELLED
    assert 0.75 <= time.monotonic() - t0 < 1.5
    assert texts == ["Mission upload timeout"]  # sent just before the ACK
    assert not mock.receiving
    send_item(conn, waypoints(3)[0])
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_ERROR  # nobody is receiving any more


def test_reboot_after_k_items(rover, gcs):
    mock = rover(reboot_after_items=3, reboot_seconds=0.6, init_seconds=0.3)
    conn = gcs(mock)
    ready(mock)
    items = waypoints(6)
    conn.mav.mission_count_send(1, 1, 6, 0)
    for seq in range(3):
        assert recv(conn, "MISSION_REQUEST").seq == seq
        send_item(conn, items[seq])
    t_reboot = time.monotonic()
    # silent for reboot_seconds: no request, no ACK; then heartbeats again, INITIALISING
    hb = recv(conn, ["HEARTBEAT", "MISSION_REQUEST", "MISSION_ACK"], timeout=2.0,
              cond=lambda msg: msg.get_type() != "HEARTBEAT" or msg.custom_mode == 16)
    assert hb.get_type() == "HEARTBEAT" and time.monotonic() - t_reboot > 0.45
    assert [i.seq for i in mock.mission_items] == [0, 1, 2]  # what was written stays
    assert not mock.receiving
    assert recv(conn, "HEARTBEAT", cond=lambda msg: msg.custom_mode == vs.MANUAL, timeout=2.0)
    ack, _ = upload(conn, items)  # it reboots once only
    assert ack.type == m.MAV_MISSION_ACCEPTED and mock.uploads_started == 2


def test_heartbeats_stop_during_reboot(rover, gcs):
    mock = rover(reboot_seconds=0.5)
    conn = gcs(mock)
    ready(mock)
    assert recv(conn, "HEARTBEAT")
    t0 = time.monotonic()
    mock.reboot()
    hb = recv(conn, "HEARTBEAT", timeout=2.0, cond=lambda msg: msg.custom_mode == 16)
    assert time.monotonic() - t0 >= 0.5  # silent for reboot_seconds, then INITIALISING
    assert hb.get_seq() <= 1  # sequence numbers restart after a reboot


# --- item checks ----------------------------------------------------------------------------------


def one_item_upload(conn: Any, item: tuple) -> Any:
    """Upload placeholder home + `item`; the ACK after the second item."""
    return upload(conn, [waypoints(1)[0], item])[0]


def test_nan_and_inf_params(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    x, y = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
    nan, inf = float("nan"), float("inf")
    assert one_item_upload(conn, (1, 3, 16, nan, 0, 0, 0, x, y, 0)).type == m.MAV_MISSION_INVALID_PARAM1
    assert not mock.receiving  # a rejected item ends the upload
    assert one_item_upload(conn, (1, 3, 16, 0, 0, 0, nan, x, y, 0)).type == m.MAV_MISSION_ACCEPTED
    assert one_item_upload(conn, (1, 3, 16, 0, 0, 0, inf, x, y, 0)).type == m.MAV_MISSION_INVALID_PARAM4
    assert one_item_upload(conn, (1, 2, 178, 1, nan, -1, 0, 0, 0, 0)).type == m.MAV_MISSION_INVALID_PARAM2
    assert one_item_upload(conn, (1, 3, 16, 0, 0, 0, 0, x, y, nan)).type == m.MAV_MISSION_INVALID_PARAM7


def test_frames(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    x, y = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
    assert one_item_upload(conn, (1, m.MAV_FRAME_LOCAL_NED, 16, 0, 0, 0, 0, x, y, 0)).type \
        == m.MAV_MISSION_UNSUPPORTED_FRAME
    assert one_item_upload(conn, (1, 8, 16, 0, 0, 0, 0, x, y, 0)).type == m.MAV_MISSION_UNSUPPORTED_FRAME
    frames = [0, 2, 3, 5, 6, 10, 11]
    items = [waypoints(1)[0]] + [(i, f, 16, 0, 0, 0, 0, x + i, y, 5.0) for i, f in enumerate(frames, 1)]
    assert upload(conn, items)[0].type == m.MAV_MISSION_ACCEPTED
    # frames come back as mission_cmd_to_mavlink_int writes them
    assert [item.frame for item in download(conn)[1:]] == [0, 0, 3, 0, 3, 10, 10]
    # an item without a position has its frame ignored
    assert one_item_upload(conn, (1, 1, 178, 1, 1.5, -1, 0, 0, 0, 0)).type == m.MAV_MISSION_ACCEPTED


def test_download_matches_upload_except_home(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    x, y = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
    items = waypoints(6) + [(6, 2, 178, 1, 1.5, -1, 0, 0, 0, 0), (7, 3, 16, 3, 0, 0, 0, x + 7, y - 7, 1.234)]
    assert upload(conn, items)[0].type == m.MAV_MISSION_ACCEPTED
    assert mock.mission_items[0].x == 0  # seq 0 is stored as uploaded...
    booted_for(mock, mock.times.home_s)
    got = download(conn)
    assert len(got) == len(items)
    home = got[0]  # ...but reads back as home
    assert (home.frame, home.command, home.x, home.y, home.z) == (0, 16, x, y, 250.0)
    for sent, back in zip(items[1:6], got[1:6]):
        assert (back.seq, back.frame, back.command, back.x, back.y) == (sent[0], sent[1], sent[2], sent[7], sent[8])
    speed = got[6]
    assert (speed.command, speed.param1, speed.param2, speed.frame) == (178, 1, 1.5, 0)
    assert (got[7].param1, got[7].x, got[7].y) == (3, x + 7, y - 7)
    assert math.isclose(got[7].z, 1.23, abs_tol=1e-6)  # altitude kept in centimetres
    assert all(item.target_system == 255 and item.autocontinue == 1 for item in got)


def test_uploads_are_not_atomic(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    old = waypoints(6)
    assert upload(conn, old)[0].type == m.MAV_MISSION_ACCEPTED
    new = [(s, f, c, p1, p2, p3, p4, xx + 100, yy, z) for (s, f, c, p1, p2, p3, p4, xx, yy, z) in old]
    new[3] = (3, 3, 16, float("nan"), 0, 0, 0, new[3][7], new[3][8], 0)
    assert upload(conn, new)[0].type == m.MAV_MISSION_INVALID_PARAM1
    xs = [item.x for item in mock.mission_items]
    assert xs == [new[0][7], new[1][7], new[2][7], old[3][7], old[4][7], old[5][7]]


def test_legacy_request_gets_float_item_like_ardupilot(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    assert upload(conn, waypoints(3))[0].type == m.MAV_MISSION_ACCEPTED
    assert recv(conn, "STATUSTEXT").text == "Flight plan received"  # just after the MISSION_ACK
    conn.mav.mission_request_send(1, 1, 1, 0)
    assert "use MISSION_REQUEST_INT" in recv(conn, "STATUSTEXT").text
    item = recv(conn, ["MISSION_ITEM", "MISSION_ITEM_INT"])
    assert item.get_type() == "MISSION_ITEM" and abs(item.x - (HOME[0] + 9e-6)) < 1e-5
    conn.mav.mission_request_send(1, 1, 9, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_INVALID_SEQUENCE
    other = rover(answer_legacy_request_with_int=True)
    conn2 = gcs(other)
    ready(other)
    conn2.mav.mission_request_send(1, 1, 0, 0)
    assert recv(conn2, ["MISSION_ITEM", "MISSION_ITEM_INT"]).get_type() == "MISSION_ITEM_INT"


def test_float_mission_item_is_accepted(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    conn.mav.mission_count_send(1, 1, 2, 0)
    texts: list[str] = []
    keep = lambda msg: msg.get_type() != "STATUSTEXT" or texts.append(msg.text)  # noqa: E731
    for seq in range(2):
        assert recv(conn, ["MISSION_REQUEST", "STATUSTEXT"], cond=keep).seq == seq
        conn.mav.mission_item_send(1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, HOME[0], HOME[1], 0)
    assert recv(conn, ["MISSION_ACK", "STATUSTEXT"], cond=keep).type == m.MAV_MISSION_ACCEPTED
    assert texts == ["got MISSION_ITEM; GCS should send MISSION_ITEM_INT"]
    assert recv(conn, "STATUSTEXT").text == "Flight plan received"  # after the ACK, as ArduPilot sends it
    assert abs(mock.mission_items[1].x - HOME[0] * 1e7) < 100  # float32 precision only


# --- clear, modes, arming -------------------------------------------------------------------------


def command(conn: Any, cmd: int, *params: float) -> Any:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return recv(conn, "COMMAND_ACK", cond=lambda msg: msg.command == cmd)


def test_clear_all_and_armed_in_auto(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    assert upload(conn, waypoints(3))[0].type == m.MAV_MISSION_ACCEPTED
    booted_for(mock, max(mock.times.prearm_s, mock.times.ekf_ready_s))  # armed, AUTO needs a position
    assert command(conn, m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    assert command(conn, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10).result \
        == m.MAV_RESULT_ACCEPTED
    hb = recv(conn, "HEARTBEAT")
    assert hb.custom_mode == 10 and hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    conn.mav.mission_clear_all_send(1, 1, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_ERROR
    assert len(mock.mission_items) == 3
    assert command(conn, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4).result \
        == m.MAV_RESULT_ACCEPTED
    conn.mav.mission_clear_all_send(1, 1, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    assert mock.mission_items == []
    assert command(conn, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10).result \
        == m.MAV_RESULT_FAILED  # no mission, no AUTO


def test_request_message_sends_the_heartbeat_at_once_and_fails_for_a_message_it_lacks(rover, gcs):
    mock = rover(init_seconds=5.0, first_heartbeat_s=60.0, gps_fix_s=5.0)  # no heartbeat of its own yet
    conn = gcs(mock)
    assert command(conn, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HEARTBEAT).result == m.MAV_RESULT_ACCEPTED
    hb = recv(conn, "HEARTBEAT", timeout=1.0)
    assert hb is not None and (hb.type, hb.autopilot) == (m.MAV_TYPE_GROUND_ROVER, m.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.custom_mode == vs.INITIALISING and hb.base_mode == 65 and hb.system_status == m.MAV_STATE_CALIBRATING
    assert command(conn, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result \
        == m.MAV_RESULT_ACCEPTED
    version = recv(conn, "AUTOPILOT_VERSION", timeout=1.0)
    assert version is not None and version.flight_sw_version >> 16 == 0x0407  # 4.7
    # HOME_POSITION is known but there is no home before the fix: accepted, nothing sent
    assert command(conn, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION).result == m.MAV_RESULT_ACCEPTED
    assert recv(conn, "HOME_POSITION", timeout=0.3) is None
    assert command(conn, m.MAV_CMD_REQUEST_MESSAGE, 9999).result == m.MAV_RESULT_FAILED


def test_armed_auto_option(rover, gcs):
    mock = rover(armed_auto=True)
    conn = gcs(mock)
    hb = recv(conn, "HEARTBEAT", cond=lambda msg: msg.custom_mode != 16)
    assert hb.custom_mode == 10 and hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    conn.mav.mission_clear_all_send(1, 1, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_ERROR


# --- boot, telemetry and commands as ArduRover 4.7 SITL does them ----------------------------------


def test_boot_waits_for_the_first_connection_then_unsupported_then_no_space(rover, stack):
    """On TCP SITL boots when a ground station connects; a mission request handled in its first moments
    gets UNSUPPORTED (no protocol handler yet), then NO_SPACE "Only 0" until INITIALISING ends."""
    mock = rover(init_seconds=1.0, mission_unsupported_s=0.3)
    time.sleep(0.4)
    assert not mock.booted and mock.mode == vs.INITIALISING and mock.boot_seconds == 0.0
    conn = mavutil.mavlink_connection(mock.gcs_connection, source_system=255)
    stack.callback(conn.close)
    conn.mav.mission_count_send(1, 1, 5, 0)
    first = recv(conn, ["MISSION_ACK", "STATUSTEXT"])
    assert (first.get_type(), first.type) == ("MISSION_ACK", m.MAV_MISSION_UNSUPPORTED)
    assert mock.booted and mock.boot_seconds < 0.3
    booted_for(mock, 0.3)
    conn.mav.mission_count_send(1, 1, 5, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_NO_SPACE
    assert recv(conn, "STATUSTEXT").text == "Only 0 items are supported"
    hb = recv(conn, "HEARTBEAT")
    assert hb.custom_mode == vs.INITIALISING  # the 0.4 s before connecting did not count
    assert recv(conn, "HEARTBEAT", cond=lambda msg: msg.custom_mode != vs.INITIALISING).custom_mode == vs.MANUAL


def test_udp_vehicle_boots_at_once(rover):
    mock = rover(connection="udp:127.0.0.1:0")
    assert mock.booted


def test_telemetry_follows_the_boot_timeline(rover, gcs):
    """Only HEARTBEAT while initialising; then SYS_STATUS, GPS_RAW_INT, EKF_STATUS_REPORT, ...; the GPS
    fix, home (one HOME_POSITION), prearm and EKF position arrive in the measured order, each visible in
    the bits and fields a readiness check reads."""
    mock = rover(init_seconds=0.2, gps_fix_s=0.5, home_delay_s=0.1, prearm_s=0.7, ekf_ready_s=0.9, telemetry_hz=20.0)
    conn = gcs(mock)
    kinds = ["HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT", "HOME_POSITION", "GLOBAL_POSITION_INT",
             "SYSTEM_TIME"]
    got, deadline = [], time.monotonic() + 1.3
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=kinds, blocking=True, timeout=left)
        if msg is not None:
            got.append((mock.boot_seconds, msg))
    first = {}
    for t, msg in got:
        first.setdefault(msg.get_type(), t)
    assert first["SYS_STATUS"] >= 0.2 and first["HEARTBEAT"] < 0.2
    gps = [(t, msg) for t, msg in got if msg.get_type() == "GPS_RAW_INT"]
    before = [msg for t, msg in gps if msg.fix_type == 0]
    after = [msg for t, msg in gps if msg.fix_type != 0]
    assert before and after and all(t >= 0.5 for t, msg in gps if msg.fix_type != 0)
    assert (before[0].lat, before[0].eph, before[0].satellites_visible) == (0, 65535, 0)
    fix = after[0]
    assert (fix.fix_type, fix.satellites_visible, fix.eph, fix.epv) == (m.GPS_FIX_TYPE_RTK_FIXED, 10, 121, 200)
    assert fix.lat == round(HOME[0] * 1e7) and fix.time_usec >= 500_000
    flags = [msg.flags for t, msg in got if msg.get_type() == "EKF_STATUS_REPORT"]
    assert flags[0] == m.EKF_UNINITIALIZED and flags[-1] == vs.EKF_POSITION == 831
    assert all(t >= 0.9 for t, msg in got if msg.get_type() == "EKF_STATUS_REPORT" and msg.flags & 16)
    homes = [(t, msg) for t, msg in got if msg.get_type() == "HOME_POSITION"]
    assert len(homes) == 1 and homes[0][0] >= 0.6 and homes[0][1].latitude == round(HOME[0] * 1e7)
    status = [(t, msg) for t, msg in got if msg.get_type() == "SYS_STATUS"]
    gps_bit, prearm_bit, ahrs_bit = m.MAV_SYS_STATUS_SENSOR_GPS, m.MAV_SYS_STATUS_PREARM_CHECK, m.MAV_SYS_STATUS_AHRS
    for t, msg in status:
        assert bool(msg.onboard_control_sensors_health & gps_bit) == (t >= 0.5)
        assert bool(msg.onboard_control_sensors_health & prearm_bit) == (t >= 0.7)
        assert bool(msg.onboard_control_sensors_health & ahrs_bit) == (t >= 0.9)
    assert status[0][1].onboard_control_sensors_present == 322034703  # what SITL reports before the fix
    positions = [msg for t, msg in got if msg.get_type() == "GLOBAL_POSITION_INT"]
    assert positions[0].lat == 0 and positions[-1].lat == round(HOME[0] * 1e7)


def test_home_item_reads_back_zeros_until_the_fix_has_set_the_home(rover, gcs):
    mock = rover(gps_fix_s=0.5, home_delay_s=0.5)
    conn = gcs(mock)
    ready(mock)
    assert upload(conn, waypoints(2))[0].type == m.MAV_MISSION_ACCEPTED
    before = download(conn)[0]
    assert (before.seq, before.frame, before.command, before.x, before.y, before.z) == (0, 0, 16, 0, 0, 0.0)
    booted_for(mock, 0.6)
    assert download(conn)[0].x == 0  # a fix, but no home yet
    booted_for(mock, 1.0)
    home = download(conn)[0]
    assert (home.x, home.y, home.z) == (round(HOME[0] * 1e7), round(HOME[1] * 1e7), 250.0)


def test_first_stream_rate_is_1_hz_and_set_message_interval_changes_it(rover, gcs):
    mock = rover(telemetry_hz=1.0)
    conn = gcs(mock)
    ready(mock)
    assert len(collect(conn, "GPS_RAW_INT", 1.5)) in (1, 2)
    assert command(conn, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GPS_RAW_INT, 50_000).result \
        == m.MAV_RESULT_ACCEPTED
    assert len(collect(conn, "GPS_RAW_INT", 0.5)) >= 7  # 20 Hz
    assert command(conn, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GPS_RAW_INT, -1).result \
        == m.MAV_RESULT_ACCEPTED
    collect(conn, "GPS_RAW_INT", 0.1)
    assert collect(conn, "GPS_RAW_INT", 1.2) == []
    assert command(conn, m.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000).result == m.MAV_RESULT_FAILED


def test_set_mode_message_gets_no_ack_but_a_heartbeat_at_once(rover, gcs):
    mock = rover(telemetry_hz=0.2)
    conn = gcs(mock)
    ready(mock)
    conn.mav.set_mode_send(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, vs.HOLD)
    hb = recv(conn, ["HEARTBEAT", "COMMAND_ACK"], timeout=0.5, cond=lambda msg: msg.get_type() == "COMMAND_ACK"
              or msg.custom_mode == vs.HOLD)
    assert hb.get_type() == "HEARTBEAT"  # within 0.5 s although the stream is at 0.2 Hz
    assert (hb.base_mode, hb.system_status) == (m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, m.MAV_STATE_STANDBY)
    assert recv(conn, "COMMAND_ACK", timeout=0.5) is None
    conn.mav.set_mode_send(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, vs.AUTO)  # no mission
    texts = [msg.text for msg in collect(conn, "STATUSTEXT", 0.3)]
    assert texts == ["No Mission. Can't set AUTO.", "Flight mode change failed"] and mock.mode == vs.HOLD
    older = rover(set_mode_ack=True)
    conn2 = gcs(older)
    ready(older)
    conn2.mav.set_mode_send(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, vs.HOLD)
    ack = recv(conn2, "COMMAND_ACK")
    assert (ack.command, ack.result) == (m.MAVLINK_MSG_ID_SET_MODE, m.MAV_RESULT_ACCEPTED)


def test_arming_fails_until_the_prearm_checks_pass(rover, gcs):
    mock = rover(prearm_s=0.6)
    conn = gcs(mock)
    ready(mock)
    assert command(conn, m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_FAILED
    assert recv(conn, "STATUSTEXT").text == "Arm: Accels inconsistent" and not mock.armed
    booted_for(mock, 0.6)
    assert command(conn, m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
    assert recv(conn, "STATUSTEXT").text == "Throttle armed"
    hb = recv(conn, "HEARTBEAT")
    assert hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == m.MAV_STATE_ACTIVE
    assert command(conn, m.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == m.MAV_RESULT_ACCEPTED
    assert recv(conn, "STATUSTEXT").text == "Throttle disarmed" and not mock.armed


def test_mission_changes_are_announced_like_ardupilot(rover, gcs):
    """MIS_TOTAL is notified (index -1) as items are appended and when cleared, not for the home alone;
    MISSION_CURRENT goes out when an upload completes; MISSION_CLEAR_ALL is acknowledged without a text."""
    mock = rover(telemetry_hz=0.2)
    conn = gcs(mock)
    ready(mock)
    conn.mav.mission_count_send(1, 1, 5, 0)
    totals = []
    while True:
        msg = recv(conn, ["MISSION_REQUEST", "MISSION_ACK", "PARAM_VALUE"])
        if msg.get_type() == "PARAM_VALUE":
            assert (msg.param_id, msg.param_index) == ("MIS_TOTAL", 65535)
            totals.append(msg.param_value)
        elif msg.get_type() == "MISSION_ACK":
            break
        else:
            send_item(conn, waypoints(5)[msg.seq])
    current = recv(conn, "MISSION_CURRENT", timeout=0.5)
    assert current is not None and (current.total, current.mission_state) == (4, m.MISSION_STATE_NOT_STARTED)
    totals += [msg.param_value for msg in collect(conn, "PARAM_VALUE", 0.2)]
    assert totals == [2, 3, 4, 5]
    conn.mav.mission_clear_all_send(1, 1, 0)
    assert recv(conn, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
    assert [v.param_value for v in collect(conn, "PARAM_VALUE", 0.2)] == [0]
    assert recv(conn, "STATUSTEXT", timeout=0.3) is None


# --- parameters and addressing --------------------------------------------------------------------


def test_param_read_and_set(rover, gcs):
    mock = rover(sysid=2)
    conn = gcs(mock)
    for name in ("SYSID_THISMAV", "MAV_SYSID"):
        conn.mav.param_request_read_send(2, 1, name.encode(), -1)
        assert recv(conn, "PARAM_VALUE", cond=lambda msg, n=name: msg.param_id == n).param_value == 2
    index = list(mock.params).index("WP_SPEED")
    conn.mav.param_request_read_send(2, 1, b"", index)
    value = recv(conn, "PARAM_VALUE")
    assert (value.param_id, value.param_value, value.param_index, value.param_type) == ("WP_SPEED", 2.0, index, 9)
    conn.mav.param_request_read_send(2, 1, b"WP_SPEED", -1)
    assert recv(conn, "PARAM_VALUE").param_index == 65535  # a read by name is answered with index -1
    assert value.param_count == len(mock.params)
    conn.mav.param_set_send(2, 1, b"WP_SPEED", 3.25, m.MAV_PARAM_TYPE_REAL32)
    assert recv(conn, "PARAM_VALUE").param_value == 3.25
    conn.mav.param_set_send(2, 1, b"CRUISE_THROTTLE", 60.7, m.MAV_PARAM_TYPE_INT8)
    assert recv(conn, "PARAM_VALUE").param_value == 60
    assert (mock.params["WP_SPEED"], mock.params["CRUISE_THROTTLE"]) == (3.25, 60)


def test_unknown_param_set_is_ignored(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, m.MAV_PARAM_TYPE_REAL32)
    assert recv(conn, "PARAM_VALUE", timeout=0.5) is None
    assert "PARAM_SET" in mock.received_types
    assert recv(conn, "HEARTBEAT") is not None  # still alive


def test_param_errors_option(rover, gcs):
    mock = rover(param_errors=True)
    conn = gcs(mock)
    conn.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, m.MAV_PARAM_TYPE_REAL32)
    error = recv(conn, ["PARAM_ERROR", "PARAM_VALUE"])
    assert (error.get_type(), error.param_id, error.error) == ("PARAM_ERROR", "NO_SUCH_PARAM",
                                                               m.MAV_PARAM_ERROR_DOES_NOT_EXIST)
    conn.mav.param_set_send(1, 1, b"WP_SPEED", float("nan"), m.MAV_PARAM_TYPE_REAL32)
    assert recv(conn, ["PARAM_ERROR", "PARAM_VALUE"]).error == m.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    assert mock.params["WP_SPEED"] == 2.0


def test_param_request_list(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    conn.mav.param_request_list_send(1, 1)
    values = collect(conn, "PARAM_VALUE", 0.5)
    names = {v.param_id for v in values}
    assert len(names) == len(mock.params) >= 20
    assert {"WP_SPEED", "WP_RADIUS", "ATC_ACCEL_MAX", "PSC_POS_P", "TURN_RADIUS", "WP_JERK"} <= names
    assert all(v.param_count == len(mock.params) for v in values)


def test_messages_for_other_systems_are_ignored(rover, gcs):
    mock = rover()
    conn = gcs(mock)
    ready(mock)
    conn.mav.param_request_read_send(7, 1, b"WP_SPEED", -1)
    conn.mav.mission_request_list_send(7, 1, 0)
    conn.mav.mission_count_send(1, 42, 3, 0)  # another component of this system
    assert recv(conn, ["PARAM_VALUE", "MISSION_COUNT", "MISSION_REQUEST", "MISSION_ACK"], timeout=0.4) is None
    assert mock.uploads_started == 0


# --- faults ---------------------------------------------------------------------------------------


def observed_gaps(mock: MockRover, gcs: Callable[..., Any]) -> tuple[set[int], list[int]]:
    """Sequence numbers missing, and the arrival order, among the first n the vehicle sent us.

    PARAM_REQUEST_LIST makes it send n = len(params) messages at once; telemetry may be among them,
    but fates follow sequence numbers, not message types or timing.
    """
    conn = gcs(mock)
    conn.mav.param_request_list_send(1, 1)
    seqs = [msg.get_seq() for msg in collect(conn, ["PARAM_VALUE", "HEARTBEAT", "GLOBAL_POSITION_INT",
                                                    "MISSION_CURRENT"], 0.6)]
    n = len(mock.params)
    assert len(seqs) > n // 2
    fates = [s.fate for s in mock.sent if s.seq < n]
    assert len(fates) == n and {"lost", "held", "duplicated", "sent"} <= set(fates)
    return set(range(n)) - set(seqs), [s for s in seqs if s < n]


def test_outgoing_faults_are_seeded(rover, gcs):
    faults = {"loss_out": 0.2, "duplicate_out": 0.1, "reorder_out": 0.1, "telemetry_hz": 1.0}
    gaps_a, order_a = observed_gaps(rover(seed=7, **faults), gcs)
    gaps_b, order_b = observed_gaps(rover(seed=7, **faults), gcs)
    gaps_c, _ = observed_gaps(rover(seed=8, **faults), gcs)
    assert gaps_a and gaps_a == gaps_b and gaps_a != gaps_c
    assert order_a == order_b
    assert len(order_a) != len(set(order_a))  # duplicates
    assert order_a != sorted(order_a)  # reordering


def test_incoming_loss_is_seeded(rover, gcs):
    def delivered(seed: int) -> list[int]:
        mock = rover(seed=seed, loss_in=0.3, duplicate_in=0.1)
        conn = gcs(mock)
        for i in range(30):
            conn.mav.param_request_read_send(1, 1, b"", i % 20)
        time.sleep(0.3)
        return [r.seq for r in mock.received if r.sysid == 255]
    a, b, c = delivered(3), delivered(3), delivered(4)
    assert a == b and a != c
    assert 0 < len(set(a)) < 30


def test_latency(rover, gcs):
    mock = rover(latency_out_s=0.3)
    conn = gcs(mock)
    ready(mock)
    collect(conn, "PARAM_VALUE", 0.1)
    t0 = time.monotonic()
    conn.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
    assert recv(conn, "PARAM_VALUE") is not None
    assert 0.25 <= time.monotonic() - t0 < 0.8


# --- transports and fleets ------------------------------------------------------------------------


def test_udp_replies_to_sender(rover, gcs):
    mock = rover(connection="udp:127.0.0.1:0")
    assert mock.gcs_connection.startswith("udpout:")
    conn = gcs(mock)
    conn.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    assert recv(conn, "PARAM_VALUE").param_value == 2.0
    assert recv(conn, "HEARTBEAT") is not None  # telemetry now streams to this peer


def test_udpout_calls_a_listening_ground_station(rover, stack):
    """Like SITL's --out: the vehicle sends first, to a ground station that only listens."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    stack.callback(conn.close)
    mock = rover(connection=f"udpout:127.0.0.1:{port}")
    assert mock.gcs_connection == f"udpin:127.0.0.1:{port}"
    assert recv(conn, "HEARTBEAT").get_srcSystem() == 1
    conn.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    assert recv(conn, "PARAM_VALUE").param_value == 2.0


def test_shared_udp_answers_per_sysid(stack, gcs):
    mocks = start_shared_udp(3, **FAST)
    stack.callback(stop_all, mocks)
    assert len({mock.port for mock in mocks}) == 1
    conn = gcs(mocks[0])
    conn.mav.param_request_read_send(2, 1, b"SYSID_THISMAV", -1)
    values = collect(conn, "PARAM_VALUE", 0.4)
    assert [(v.get_srcSystem(), v.param_value) for v in values] == [(2, 2.0)]
    beats = {hb.get_srcSystem() for hb in collect(conn, "HEARTBEAT", 0.4)}
    assert beats == {1, 2, 3}
    for mock in mocks:
        ready(mock)
    conn.mav.mission_request_list_send(0, 0, 0)  # broadcast: every vehicle answers
    counts = collect(conn, "MISSION_COUNT", 0.4)
    assert sorted(c.get_srcSystem() for c in counts) == [1, 2, 3]
    ack, _ = upload(conn, waypoints(4), target=3)
    assert ack.type == m.MAV_MISSION_ACCEPTED
    assert [len(mock.mission_items) for mock in mocks] == [0, 0, 4]


def test_several_tcp_clients_all_get_telemetry(rover, gcs):
    mock = rover()
    a, b = gcs(mock), gcs(mock, source_system=254)
    assert recv(a, "HEARTBEAT") and recv(b, "HEARTBEAT")
    b.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
    assert recv(b, "PARAM_VALUE") is not None
    assert recv(a, "PARAM_VALUE", timeout=0.3) is None  # the reply went to the asker only


def test_stop_closes_promptly():
    mock = MockRover(**FAST).start()
    port = mock.port
    t0 = time.monotonic()
    mock.stop()
    assert time.monotonic() - t0 < 0.5
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()


def test_mock_fleet_context_and_fleet_dict():
    with MockFleet(3, **FAST) as mocks, make_mock_fleet(2, **FAST) as (others, fleet):
        assert [mock.sysid for mock in mocks] == [1, 2, 3]
        assert len({mock.port for mock in mocks + others}) == 5
        parsed = parse_fleet(fleet)
        assert [(r.name, r.sysid) for r in parsed.robots] == [("r1", 1), ("r2", 2)]
        conn = mavutil.mavlink_connection(fleet["robots"][1]["connection"], source_system=255)
        try:
            assert recv(conn, "HEARTBEAT").get_srcSystem() == 2
        finally:
            conn.close()


@pytest.mark.parametrize("mock_fleet", [{"n": 3, **FAST}], indirect=True)
def test_mock_fleet_fixture(mock_fleet):
    mocks, fleet = mock_fleet
    assert len(mocks) == len(fleet["robots"]) == 3
    assert fleet["plan"] == {"speed_m_s": 2.0, "max_steer_deg": 12}
    assert parse_fleet(fleet).n == 3
