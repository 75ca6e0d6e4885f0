"""The probe: its analysis of recorded messages, its table, its command line, and the same checks run on
the mock and (MISSIONKIT_SITL=ardupilot) on real ArduRover SITL, which must give the measured answers."""
from __future__ import annotations

import os

import pytest

from conftest import free_port
from sitl import launch_sitl
from sitl import probe as pr
from sitl.fixture import first_instance, wants_real_sitl
from sitl.mock import DEFAULT_HOME, MockRover

HOME_E7 = (round(DEFAULT_HOME[0] * 1e7), round(DEFAULT_HOME[1] * 1e7))


def rec(t: float, kind: str, **fields) -> pr.Record:
    return pr.Record(t, kind, fields)


def boot_session(offset: float = 100.0) -> list[pr.Record]:
    """What a vehicle booting at local time `offset` might answer, in probe order."""
    o = offset
    return [
        rec(o + 0.001, ">first"),
        rec(o + 0.026, "MISSION_ACK", type=3),
        rec(o + 0.130, ">initialising_count"),
        rec(o + 0.140, "MISSION_ACK", type=4),
        rec(o + 0.141, "STATUSTEXT", text="Only 0 items are supported"),
        rec(o + 1.0, "HEARTBEAT", type=10, autopilot=3, custom_mode=16),
        rec(o + 2.37, "HEARTBEAT", type=10, autopilot=3, custom_mode=0),
        rec(o + 2.40, ">home_before_fix"),
        rec(o + 2.42, "MISSION_ITEM_INT", seq=0, frame=0, x=0, y=0, z=0.0),
        rec(o + 2.45, ">capacity"),
        rec(o + 2.47, "MISSION_ACK", type=4),
        rec(o + 2.47, "STATUSTEXT", text="Only 655 items are supported"),
        rec(o + 3.052, "SYS_STATUS", onboard_control_sensors_health=51478799),
        rec(o + 3.052, "SYSTEM_TIME", time_boot_ms=3050, time_unix_usec=0),
        rec(o + 3.1, "GPS_RAW_INT", fix_type=0, time_usec=0),
        rec(o + 3.2, ">upload"),
        rec(o + 3.21, "MISSION_REQUEST", seq=0),
        rec(o + 3.21 + pr.UPLOAD_ITEMS * 0.02, "MISSION_ACK", type=0),
        rec(o + 5.3, ">readback"),
        rec(o + 5.33, "MISSION_ITEM_INT", seq=2, frame=0, x=0, y=0, z=0.0, param1=1.0, param2=1.5, param3=-1.0),
        rec(o + 5.4, ">unknown_param"),
        rec(o + 6.1, "EKF_STATUS_REPORT", flags=1024),
        rec(o + 7.1, "EKF_STATUS_REPORT", flags=167),
        rec(o + 9.9, "GPS_RAW_INT", fix_type=6, time_usec=9_835_000, satellites_visible=10, eph=121),
        rec(o + 10.37, "HOME_POSITION"),
        rec(o + 10.4, ">home_after_fix"),
        rec(o + 10.42, "MISSION_ITEM_INT", seq=0, frame=0, x=HOME_E7[0], y=HOME_E7[1], z=0.2),
        rec(o + 41.95, "EKF_STATUS_REPORT", flags=831),
        rec(o + 42.05, "SYS_STATUS", onboard_control_sensors_health=322011439),
    ]


def test_analyse_reads_each_answer_on_the_vehicle_clock():
    r = pr.analyse(boot_session(), "v")
    assert r.heartbeat == "type 10, autopilot 3" and r.modes == ("INITIALISING", "MANUAL")
    assert (r.first_heartbeat_s, r.init_end_s) == pytest.approx((0.998, 2.368), abs=1e-3)
    assert r.first_reply == "MISSION_ACK UNSUPPORTED after 25 ms"
    assert r.initialising_count_reply == 'MISSION_ACK NO_SPACE "Only 0 items are supported" after 10 ms'
    assert r.capacity == 655
    assert r.gps_fix_s == 9.835 and r.gps_fix == "fix_type 6, 10 satellites, eph 121"
    assert r.ekf_flags == (1024, 167, 831) and r.ekf_position_s == pytest.approx(41.948, abs=1e-3)
    assert (r.home_before_fix, r.home_after_fix) == ((0, 0, 0.0), (*HOME_E7, 0.2))
    assert (r.speed_frame, r.speed_params) == (0, (1.0, 1.5, -1.0))
    assert r.unknown_param_reply == "no reply within 1 s"
    assert r.loop_hz == pytest.approx(50.0) and r.health == ("GPS", "AHRS", "PREARM")


def test_analyse_of_a_vehicle_that_was_already_running_says_not_seen():
    """No INITIALISING heartbeat and a fix from the start: no boot-time figures, no pre-fix home."""
    records = [r for r in boot_session() if r.kind not in (">home_before_fix",) and not
               (r.kind == "HEARTBEAT" and r.fields["custom_mode"] == 16) and not
               (r.kind == "GPS_RAW_INT" and r.fields["fix_type"] == 0)]
    records = [r for r in records if not (r.kind == "MISSION_ITEM_INT" and r.fields["seq"] == 0 and r.fields["x"] == 0)]
    records = [r for r in records if not (r.kind == "EKF_STATUS_REPORT" and r.fields["flags"] != 831)]
    r = pr.analyse(records, "running")
    assert (r.first_heartbeat_s, r.init_end_s, r.first_reply, r.initialising_count_reply) == (None,) * 4
    assert (r.gps_fix_s, r.ekf_position_s, r.home_before_fix) == (None, None, None)
    assert r.capacity == 655 and r.modes == ("MANUAL",)


def test_unknown_parameter_answer_is_named_when_there_is_one():
    records = boot_session()
    i = next(k for k, r in enumerate(records) if r.kind == ">unknown_param")
    records.insert(i + 1, rec(records[i].t + 0.05, "PARAM_ERROR", param_id=pr.UNKNOWN_PARAM, error=1))
    assert pr.analyse(records, "v").unknown_param_reply == "PARAM_ERROR"


def test_table_puts_vehicles_side_by_side():
    a, b = pr.analyse(boot_session(), "mock"), pr.analyse(boot_session(50.0)[:8], "short")
    lines = pr.format_table([a, b]).splitlines()
    assert lines[0].split() == ["check", "mock", "short"]
    row = next(line for line in lines if line.startswith("capacity"))
    assert "655" in row and "not seen" in row
    assert len(lines) == len(pr.ROWS) + 2
    assert any(line.startswith("scheduler loop (Hz)") and " 50 " in line + " " for line in lines)


def assert_ardurover_answers(r: pr.ProbeResult, home_e7: tuple[int, int]) -> None:
    """What ArduRover 4.7 SITL answered when measured, and the mock must answer too."""
    assert r.heartbeat == "type 10, autopilot 3"
    assert r.modes[:2] == ("INITIALISING", "MANUAL")
    assert r.first_reply is not None and r.first_reply.startswith("MISSION_ACK UNSUPPORTED")
    assert r.initialising_count_reply.startswith('MISSION_ACK NO_SPACE "Only 0 items are supported"')
    assert r.capacity == 655
    assert r.loop_hz is not None and 40.0 <= r.loop_hz <= 55.0
    assert r.speed_frame == 0 and r.speed_params == (1.0, 1.5, -1.0)
    assert r.unknown_param_reply == "no reply within 1 s"
    assert r.home_before_fix == (0, 0, 0.0)
    x, y, _ = r.home_after_fix
    assert abs(x - home_e7[0]) <= 5 and abs(y - home_e7[1]) <= 5
    assert r.gps_fix is not None and r.gps_fix.startswith("fix_type 6, 10 satellites")
    assert r.ekf_flags[-1] == 831 and "PREARM" in r.health


def test_probe_of_a_mock_finds_what_real_sitl_answered():
    mock = MockRover("tcp:127.0.0.1:0", init_seconds=0.5, gps_fix_s=3.0, prearm_s=3.2, ekf_ready_s=3.5).start()
    try:
        r = pr.probe(mock.gcs_connection, "mock", timeout_s=10)
    finally:
        mock.stop()
    assert_ardurover_answers(r, HOME_E7)
    assert r.init_end_s == pytest.approx(0.5, abs=0.05)
    assert r.gps_fix_s == pytest.approx(3.0, abs=0.15) and r.ekf_position_s == pytest.approx(3.5, abs=0.15)


def _real_sitl_reason() -> str | None:
    if not wants_real_sitl():
        return "real SITL probe needs MISSIONKIT_SITL=ardupilot"
    try:
        launch_sitl.find_binary()
    except launch_sitl.SitlError as exc:
        return f"real SITL probe: {exc}"
    return None


@pytest.mark.skipif(_real_sitl_reason() is not None, reason=str(_real_sitl_reason()))
def test_probe_of_real_sitl_gives_the_measured_answers():
    """One ArduRover instance, probed from its boot: the figures the mock's defaults are made of."""
    r = pr._probe_binary(os.environ.get("ARDUROVER"), first_instance(), timeout_s=90)
    assert_ardurover_answers(r, (round(launch_sitl.DEFAULT_HOME[0] * 1e7), round(launch_sitl.DEFAULT_HOME[1] * 1e7)))
    assert r.init_end_s == pytest.approx(2.37, abs=0.3)
    assert r.gps_fix_s == pytest.approx(9.8, abs=1.0) and r.ekf_position_s == pytest.approx(41.9, abs=3.0)


# --- command line ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("argv, words", [
    ([], "give at least one of --mock"),
    (["--connection", "tcp:127.0.0.1:{port}", "--connect-timeout", "0.3"], "cannot connect"),
    (["--binary", "/nonexistent/ardurover"], "/nonexistent/ardurover: no such file"),
    (["--mock", "--timeout", "0"], "--timeout and --connect-timeout must be > 0"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, words):
    argv = [a.format(port=free_port()) for a in argv]
    assert pr.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err and "Traceback" not in err
