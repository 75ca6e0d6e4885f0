"""Fleet upload against the SITL-compatible mock autopilot, on loopback: every robot verified by
read-back, or failed with a clear reason while the others go on."""
from __future__ import annotations

import json
import time
from collections import Counter

import pytest

from conftest import free_port, received
from missionkit.field import load_field
from missionkit.fleet import Robot, Signing, load_fleet, parse_fleet
from missionkit.link.fleet import ARDUPILOT_WINDOW, upload_fleet
from missionkit.mission.item import MissionItem
from missionkit.planner.plan import plan
from missionkit.mission.items import build_missions
from sitl.fixture import fleet_dict
from sitl.fleet import start_mocks, start_shared, start_shared_udp, stop_all
from sitl.mock import MockRover


def items(n: int, lat0: int = 463368000, lon0: int = 34304000) -> list[MissionItem]:
    home = MissionItem(0, 16, 0, x=lat0, y=lon0, current=1)
    body = []
    for i in range(1, n):
        if i % 5 == 1:
            body.append(MissionItem(i, 178, 2, param1=1.0, param2=round(1.0 + 0.01 * i, 2), param3=-1.0))
        else:
            body.append(MissionItem(i, 16, 3, x=lat0 + 37 * i, y=lon0 + 53 * i))
    return [home] + body


def stored(mock: MockRover) -> list[tuple]:
    return [(i.seq, i.command, i.x, i.y, round(i.param2, 4)) for i in mock.mission_items]


def sent(mission: list[MissionItem]) -> list[tuple]:
    return [(i.seq, i.command, i.x, i.y, round(i.param2, 4)) for i in mission]


@pytest.fixture
def mocks(request):
    options = getattr(request, "param", {})
    started = start_mocks(options.pop("n", 2), init_seconds=0.2, **options)
    yield started
    stop_all(started)


def fleet_for(mocks, **plan) -> object:
    data = fleet_dict([m.gcs_connection for m in mocks])
    data["plan"].update(plan)
    return parse_fleet(data, "<test>")


def with_connections(fleet, pilots):
    """The fleet's robots on the autopilots' connections and system ids."""
    return fleet.with_robots([Robot(r.name, sysid, c)
                              for r, sysid, c in zip(fleet.robots, pilots.sysids, pilots.connections)])


def test_f3_with_eight_robots_uploads_and_verifies_concurrently(autopilots):
    pilots = autopilots(8)
    p = plan(load_field("F3"), load_fleet("paper-n8"))
    missions = {rm.robot: list(rm.missions[0].items) for rm in build_missions(p)}
    t = time.monotonic()
    results = upload_fleet(with_connections(p.fleet, pilots), missions, timeout=10)
    elapsed = time.monotonic() - t
    assert [r.result for r in results] == ["verified"] * 8, [r.error for r in results]
    for i, r in enumerate(results):
        assert r.items == len(missions[r.robot]) and r.error is None
        assert pilots.stored_items(i)[1:] == sent(missions[r.robot])[1:]
    assert elapsed < 30


def test_missions_split_at_the_vehicles_capacity_upload_part_by_part(autopilots):
    """F3 for 4 robots needs two parts each at 655 items (ArduRover's capacity on 16 KB boards); the
    unsplit mission is refused with that capacity named."""
    pilots = autopilots(2)
    p = plan(load_field("F3"), load_fleet("paper-n4"))
    fleet = with_connections(p.fleet.with_robots(list(p.fleet.robots[:2])), pilots)
    split = {rm.robot: rm.missions for rm in build_missions(p, max_items=655)[:2]}
    assert all(len(parts) == 2 and all(len(m.items) <= 655 for m in parts) for parts in split.values())
    for part in (0, 1):
        missions = {robot: list(parts[part].items) for robot, parts in split.items()}
        results = upload_fleet(fleet, missions, timeout=10)
        assert [r.result for r in results] == ["verified", "verified"], [r.error for r in results]
        for i, r in enumerate(results):
            assert pilots.stored_items(i)[1:] == sent(missions[r.robot])[1:]
    whole = {rm.robot: list(rm.missions[0].items) for rm in build_missions(p, max_items=100_000)[:2]}
    assert all(len(m) > 655 for m in whole.values())
    results = upload_fleet(fleet, whole, timeout=10)
    for r in results:
        assert r.result == "failed" and "no space" in r.error and "at most 655 items" in r.error, r.error


def test_an_upload_started_while_initialising_waits_and_verifies(autopilots):
    from pymavlink import mavutil

    pilots = autopilots(2, booted=False)
    conn = mavutil.mavlink_connection(pilots.connections[0], source_system=250)
    try:
        conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                   mavutil.mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
    finally:
        conn.close()
    assert hb is not None and hb.custom_mode == 16, "the vehicle should still be INITIALISING"
    mission = items(40)
    results = upload_fleet(parse_fleet(pilots.fleet_dict(), "<test>"), {"r1": mission, "r2": mission}, timeout=10)
    assert [r.result for r in results] == ["verified", "verified"], [r.error for r in results]
    assert pilots.stored_items(0)[1:] == sent(mission)[1:]


@pytest.mark.parametrize("request_int", [False, True])
def test_legacy_and_int_requests_both_work(request_int):
    mocks = start_mocks(1, init_seconds=0.1, request_int=request_int)
    try:
        mission = items(60)
        [res] = upload_fleet(fleet_for(mocks), {"r1": mission}, timeout=5)
        kinds = set(mocks[0].received_types)
    finally:
        stop_all(mocks)
    assert res.result == "verified", res.error
    assert "MISSION_ITEM_INT" in kinds and "MISSION_ITEM" not in kinds


def test_lossy_link_with_duplicates_and_reordering_still_verifies_exactly():
    faults = dict(loss_in=0.2, loss_out=0.2, duplicate_in=0.1, duplicate_out=0.1, reorder_in=0.1, reorder_out=0.1)
    mocks = [MockRover("tcp:127.0.0.1:0", sysid=s, init_seconds=0.1, seed=s, **faults).start() for s in (1, 2)]
    try:
        mission = items(80)
        results = upload_fleet(fleet_for(mocks), {"r1": mission, "r2": mission}, timeout=10)
        for m in mocks:
            assert stored(m)[1:] == sent(mission)[1:]  # nothing lost, nothing duplicated
    finally:
        stop_all(mocks)
    assert [r.result for r in results] == ["verified", "verified"], [r.error for r in results]


def test_no_space_is_explained_and_the_others_succeed():
    small = MockRover("tcp:127.0.0.1:0", sysid=1, init_seconds=0.1, capacity=50).start()
    big = MockRover("tcp:127.0.0.1:0", sysid=2, init_seconds=0.1).start()
    try:
        r1, r2 = upload_fleet(fleet_for([small, big]), {"r1": items(80), "r2": items(80)}, timeout=5)
    finally:
        stop_all([small, big])
    assert r1.result == "failed" and "no space" in r1.error and "--max-items" in r1.error
    assert "at most 50 items" in r1.error  # from ArduPilot's "Only 50 items are supported"
    assert r2.result == "verified"


def test_denied_while_another_ground_station_uploads():
    from pymavlink import mavutil

    mocks = start_mocks(2, init_seconds=0.1)
    other = mavutil.mavlink_connection(mocks[0].gcs_connection, source_system=250)
    try:
        time.sleep(0.3)
        other.mav.mission_count_send(1, 1, 400, 0)  # starts an upload and never feeds it
        time.sleep(0.2)
        r1, r2 = upload_fleet(fleet_for(mocks), {"r1": items(30), "r2": items(30)}, timeout=5)
    finally:
        other.close()
        stop_all(mocks)
    assert r1.result == "failed" and "denied" in r1.error.lower()
    assert r2.result == "verified"


def test_silent_vehicle_is_named_and_the_others_succeed(autopilots):
    pilots = autopilots(3, silent=[0], init_seconds=0.2)
    fleet = parse_fleet(pilots.fleet_dict(), "<test>")
    r1, r2, r3 = upload_fleet(fleet, {r.name: items(20) for r in fleet.robots}, timeout=3)
    assert r1.result == "failed"
    assert "no HEARTBEAT" in r1.error and "sysid 1" in r1.error and pilots.connections[0] in r1.error
    assert r2.result == r3.result == "verified", (r2.error, r3.error)


def test_reboot_mid_upload_is_never_counted_and_is_uploaded_again():
    mocks = [MockRover("tcp:127.0.0.1:0", sysid=1, init_seconds=0.1, reboot_after_items=40).start() for _ in (1, 2)]
    try:
        [once] = upload_fleet(fleet_for(mocks[:1]), {"r1": items(120)}, timeout=5, retries=0)
        [again] = upload_fleet(fleet_for(mocks[1:]), {"r1": items(120)}, timeout=5)
        held = stored(mocks[1])
    finally:
        stop_all(mocks)
    assert once.result == "failed" and once.error and once.attempts == 1
    assert again.result == "verified" and again.attempts == 2, again.error
    assert held[1:] == sent(items(120))[1:]


def test_vehicle_armed_in_auto_is_refused_unless_forced():
    mocks = [MockRover("tcp:127.0.0.1:0", sysid=1, init_seconds=0.1, armed_auto=True).start()]
    try:
        [refused] = upload_fleet(fleet_for(mocks), {"r1": items(10)}, timeout=3)
        [forced] = upload_fleet(fleet_for(mocks), {"r1": items(10)}, timeout=3, force=True)
    finally:
        stop_all(mocks)
    assert refused.result == "failed" and "armed in AUTO" in refused.error and "--force" in refused.error
    assert forced.result == "verified"


def test_parameters_are_set_and_confirmed_and_unknown_ones_named(autopilots):
    pilots = autopilots(1)
    fleet = parse_fleet(pilots.fleet_dict(), "<test>")
    [ok] = upload_fleet(fleet, {"r1": items(10)}, params={"PSC_POS_P": 1.0, "WP_SPEED": 2.0}, timeout=5)
    assert ok.result == "verified", ok.error
    assert pilots.param(0, "PSC_POS_P") == pytest.approx(1.0)
    assert pilots.param(0, "WP_SPEED") == pytest.approx(2.0)
    [bad] = upload_fleet(fleet, {"r1": items(10)}, params={"NO_SUCH_PARAM": 1.0}, timeout=5)
    assert bad.result == "failed" and "NO_SUCH_PARAM" in bad.error


def test_several_vehicles_on_one_udp_port():
    mocks = start_shared_udp(3, init_seconds=0.1)
    try:
        fleet = fleet_for(mocks)
        assert len({r.connection for r in fleet.robots}) == 1
        results = upload_fleet(fleet, {f"r{i}": items(40 + i) for i in (1, 2, 3)}, timeout=5)
        for i, m in enumerate(mocks, start=1):
            assert len(m.mission_items) == 40 + i
    finally:
        stop_all(mocks)
    assert [r.result for r in results] == ["verified"] * 3, [r.error for r in results]


def test_vehicles_calling_one_listening_ground_station_port():
    """Three vehicles sending to one udpin port (SITL --out, mavlink-router): the ground station
    cannot speak first, and one socket carries every vehicle."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    mocks = start_shared(3, f"udpout:127.0.0.1:{port}", init_seconds=0.1, telemetry_hz=2.0)
    try:
        fleet = fleet_for(mocks)
        assert {r.connection for r in fleet.robots} == {f"udpin:127.0.0.1:{port}"}
        missions = {f"r{i}": items(30 + i) for i in (1, 2, 3)}
        results = upload_fleet(fleet, missions, timeout=5)
        held = [stored(m) for m in mocks]
    finally:
        stop_all(mocks)
    assert [r.result for r in results] == ["verified"] * 3, [r.error for r in results]
    assert [h[1:] for h in held] == [sent(missions[f"r{i}"])[1:] for i in (1, 2, 3)]


def test_upload_cli_main_job_with_sitl(capsys, tmp_path):
    from missionkit.cli import main

    data = fleet_dict([f"tcp:127.0.0.1:{free_port()}" for _ in range(3)])
    data["plan"]["max_steer_deg"] = 21
    path = tmp_path / "fleet.json.yaml"
    import yaml

    path.write_text(yaml.safe_dump(data))
    code = main(["upload", "--field", "F5", "--fleet", str(path), "--sitl", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert [r["result"] for r in out] == ["verified"] * 3
    assert set(out[0]) == {"robot", "sysid", "items", "result", "error", "seconds", "attempts"}


def test_an_independent_autopilot_receives_the_upload_exactly(mavsdk_autopilot):
    """MAVSDK's MissionRawServer (a C++ MAVLink implementation, configured as an autopilot)."""
    sysid, port, got = mavsdk_autopilot
    data = fleet_dict([f"udpout:127.0.0.1:{port}"])
    data["robots"][0]["sysid"] = sysid
    mission = items(120)
    [res] = upload_fleet(parse_fleet(data, "<mavsdk>"), {"r1": mission}, timeout=5, any_vehicle=True)
    deadline = time.monotonic() + 3
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    assert res.result == "verified", res.error
    assert got == [(1, received(mission))]  # MissionRawServerResult.SUCCESS


def test_signed_upload_succeeds_and_unsigned_traffic_is_ignored(monkeypatch):
    import hashlib

    from pymavlink import mavutil

    monkeypatch.setenv("MK_TEST_KEY", "correct horse battery staple")
    key = hashlib.sha256(b"correct horse battery staple").digest()
    signed = MockRover("tcp:127.0.0.1:0", sysid=1, init_seconds=0.1, signing_key=key).start()
    unsigned = MockRover("tcp:127.0.0.1:0", sysid=2, init_seconds=0.1).start()
    try:
        fleet = fleet_for([signed, unsigned])
        fleet = fleet.__class__(fleet.vehicle, fleet.plan, fleet.robots, Signing("MK_TEST_KEY"), fleet.source)
        r1, r2 = upload_fleet(fleet, {"r1": items(40), "r2": items(40)}, timeout=1.5)
        assert r1.result == "verified", r1.error
        assert r2.result == "failed" and "no HEARTBEAT" in r2.error  # its unsigned messages are dropped
        # an unsigned ground station gets nothing from the signed vehicle and changes nothing
        before = stored(signed)
        gcs = mavutil.mavlink_connection(signed.gcs_connection, source_system=250)
        gcs.mav.mission_count_send(1, 1, 5, 0)
        heard = gcs.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=1.0)
        gcs.close()
        assert heard is None
        assert stored(signed) == before and signed.uploads_started == 1
    finally:
        stop_all([signed, unsigned])


def test_missing_signing_passphrase_is_bad_input(monkeypatch):
    from missionkit.errors import InputError

    monkeypatch.delenv("MK_NOT_SET", raising=False)
    mocks = start_mocks(1, init_seconds=0.1)
    try:
        fleet = fleet_for(mocks)
        fleet = fleet.__class__(fleet.vehicle, fleet.plan, fleet.robots, Signing("MK_NOT_SET"), fleet.source)
        with pytest.raises(InputError, match="MK_NOT_SET"):
            upload_fleet(fleet, {"r1": items(5)})
    finally:
        stop_all(mocks)


def test_a_vehicle_that_is_not_a_rover_is_refused_unless_asked():
    plane = MockRover("tcp:127.0.0.1:0", sysid=1, init_seconds=0.1, mav_type=1).start()
    try:
        [refused] = upload_fleet(fleet_for([plane]), {"r1": items(10)}, timeout=3)
        [accepted] = upload_fleet(fleet_for([plane]), {"r1": items(10)}, timeout=3, any_vehicle=True)
    finally:
        plane.stop()
    assert refused.result == "failed" and "not a ground rover" in refused.error and "--any-vehicle" in refused.error
    assert accepted.result == "verified"


def test_upload_asks_for_the_heartbeat_instead_of_waiting_for_it():
    """A vehicle whose periodic heartbeat is far off (0.02 Hz) is still reached within a 3 s timeout:
    the uploader asks for HEARTBEAT with MAV_CMD_REQUEST_MESSAGE, also to see INITIALISING end."""
    mock = MockRover(init_seconds=0.6, telemetry_hz=0.02).start()
    try:
        mission = items(30)
        [res] = upload_fleet(fleet_for([mock]), {"r1": mission}, timeout=3)
        asked = [r for r in mock.received if r.type == "COMMAND_LONG"]
        reads = [r for r in mock.received if r.type == "MISSION_REQUEST_INT"]
    finally:
        mock.stop()
    assert res.result == "verified", res.error
    assert len(asked) >= 2  # once at once, again while it was INITIALISING
    # ArduPilot answers each read-back request on its own: the first `window` went out together
    w = ARDUPILOT_WINDOW
    assert len(reads) == 30 and len({r.loop for r in reads[:w]}) == 1 and reads[w].loop > reads[0].loop
    assert stored(mock)[1:] == sent(mission)[1:]


def _cli_fleet(tmp_path, n: int = 3, maneuver: str | None = None):
    import socket

    import yaml

    ports = []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        ports.append(s.getsockname()[1])
        s.close()
    data = fleet_dict([f"tcp:127.0.0.1:{p}" for p in ports])
    data["plan"]["max_steer_deg"] = 21
    if maneuver is not None:
        data["plan"]["maneuver"] = maneuver
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_upload_cli_sitl_calls_a_listening_ground_station(capsys, tmp_path):
    """--sitl with robots on one udpin: connection starts mocks that call that port."""
    import socket

    import yaml

    from missionkit.cli import main

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    data = fleet_dict([f"udpin:0.0.0.0:{port}"] * 3)
    data["plan"]["max_steer_deg"] = 21
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(data))
    code = main(["upload", "--field", "F5", "--fleet", str(path), "--sitl", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and [r["result"] for r in out] == ["verified"] * 3, out


def test_upload_cli_sends_exported_files_as_they_are(capsys, tmp_path):
    """`upload --missions DIR` uploads what `export` wrote (here edited by hand first) and proves it."""
    from missionkit.cli import main
    from missionkit.mission.formats import read_mission_file

    fleet = _cli_fleet(tmp_path)
    out = tmp_path / "out"
    assert main(["export", "--field", "F5", "--fleet", str(fleet), "--out", str(out), "--format", "waypoints,plan"]) == 0

    def first(robot: str, ext: str):
        whole = out / f"{robot}.{ext}"
        return whole if whole.exists() else out / f"{robot}-1.{ext}"  # part 1 of a split mission

    lines = first("r2", "waypoints").read_text().splitlines()
    first("r2", "waypoints").write_text("\n".join(lines[:40]) + "\n")  # a user trims r2's mission
    first("r3", "waypoints").unlink()                                   # and keeps only r3's .plan
    capsys.readouterr()
    code = main(["upload", "--missions", str(out), "--fleet", str(fleet), "--sitl", "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and [r["result"] for r in res] == ["verified"] * 3
    assert [r["items"] for r in res] == [len(read_mission_file(first("r1", "waypoints"))), 39,
                                         len(read_mission_file(first("r3", "plan")))]


def test_upload_cli_window_1_goes_one_item_at_a_time(capsys, tmp_path, monkeypatch):
    """`--window 1` reaches the uploader: every item waits for its request."""
    from missionkit.cli import main
    from missionkit.link import fleet as link_fleet

    windows = []
    real = link_fleet.Upload

    def spy(*args, **kwargs):
        windows.append(kwargs.get("window"))
        return real(*args, **kwargs)

    monkeypatch.setattr(link_fleet, "Upload", spy)
    fleet = _cli_fleet(tmp_path, n=2)
    out = tmp_path / "out"
    assert main(["export", "--field", "F5", "--fleet", str(fleet), "--out", str(out), "--format", "waypoints",
                 "--max-items", "100"]) == 0  # one item per 20 ms scheduler loop each way: keep it short
    capsys.readouterr()
    code = main(["upload", "--missions", str(out), "--fleet", str(fleet), "--sitl", "--json", "--window", "1",
                 "--part", "1"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and [r["result"] for r in res] == ["verified"] * 2
    assert windows == [1, 1]


@pytest.mark.parametrize("setup, args, message", [
    (lambda d: None, ["--missions", "{d}/nowhere"], "not a directory of exported missions"),
    (lambda d: (d / "r1.waypoints").unlink(), ["--missions", "{d}"], "no mission for robot r1 (part 1)"),
    (lambda d: (d / "r1-1.waypoints").write_text((d / "r1.waypoints").read_text()), ["--missions", "{d}"],
     "remove the one left from an older export"),
    (lambda d: None, ["--missions", "{d}", "--part", "2"], "expected r1-2.waypoints"),
    (lambda d: None, ["--missions", "{d}", "--max-items", "100"], "apply only with --field"),
])
def test_upload_cli_refuses_a_bad_missions_directory(capsys, tmp_path, setup, args, message):
    from missionkit.cli import main

    fleet = _cli_fleet(tmp_path)
    out = tmp_path / "out"
    assert main(["export", "--field", "F5", "--fleet", str(fleet), "--out", str(out), "--format", "waypoints",
                 "--max-items", "3000"]) == 0  # one file per robot
    setup(out)
    capsys.readouterr()
    code = main(["upload", "--fleet", str(fleet), *[a.format(d=out) for a in args]])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


def test_upload_cli_robots_uploads_a_subset_of_the_same_plan(capsys, tmp_path):
    """--robots r2 (a retry) sends r2 exactly the mission a full upload sends it."""
    from missionkit.cli import main

    fleet = _cli_fleet(tmp_path)
    assert main(["upload", "--field", "F5", "--fleet", str(fleet), "--sitl", "--json"]) == 0
    full = {r["robot"]: r for r in json.loads(capsys.readouterr().out)}
    assert main(["upload", "--field", "F5", "--fleet", str(fleet), "--sitl", "--json", "--robots", "r2"]) == 0
    [only] = json.loads(capsys.readouterr().out)
    assert (only["robot"], only["result"], only["items"]) == ("r2", "verified", full["r2"]["items"])
    assert full["r1"]["items"] != full["r2"]["items"]  # robots' missions differ: the subset is not r1's


@pytest.mark.parametrize("value, message", [
    ("r22", "has no robot 'r22' (did you mean r2?); it has r1, r2, r3"),
    ("r2,tractor", "has no robot 'tractor'; it has r1, r2, r3"),
    (" , ", "give robot names separated by commas"),
])
def test_upload_cli_refuses_unknown_robots(capsys, tmp_path, value, message):
    from missionkit.cli import main

    fleet = _cli_fleet(tmp_path)
    code = main(["upload", "--field", "F5", "--fleet", str(fleet), "--robots", value])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


def test_upload_over_a_serial_device():
    """A robot on `/dev/...,57600` (a pty relayed to the mock): pymavlink's serial path, pyserial."""
    from sitl.serial_link import SerialLink

    mock = MockRover("tcp:127.0.0.1:0", init_seconds=0.1).start()
    try:
        with SerialLink("127.0.0.1", mock.port) as link:
            fleet = fleet_for([mock])
            fleet = fleet.with_robots([Robot("r1", 1, f"{link.device},57600")])
            mission = items(60)
            [res] = upload_fleet(fleet, {"r1": mission}, timeout=5)
        held = stored(mock)
    finally:
        mock.stop()
    assert res.result == "verified", res.error
    assert held[1:] == sent(mission)[1:]


def items_per_loop(mock: MockRover) -> Counter:
    """How many MISSION_ITEM_INTs each scheduler loop of the mock handled."""
    return Counter(r.loop for r in mock.received if r.type == "MISSION_ITEM_INT")


def test_a_windowed_upload_moves_up_to_window_items_per_loop():
    """ArduPilot stores any item it expects next, requested or not: with 4 items in flight the
    mock's loops handle several items each (one at a time would need a loop per item), and the
    mission arrives exactly."""
    mock = MockRover(init_seconds=0.1, loop_hz=50).start()
    try:
        mission = items(60)
        [res] = upload_fleet(fleet_for([mock]), {"r1": mission}, timeout=3, window=4)
        per = items_per_loop(mock)
    finally:
        mock.stop()
    assert res.result == "verified", res.error
    assert max(per.values()) >= 3 and len(per) <= 40
    assert stored(mock)[1:] == sent(mission)[1:]


def test_sitl_mocks_stand_at_each_robots_first_waypoint_with_the_fleets_limits():
    import dataclasses
    import math

    from missionkit.link.upload import mocks_for
    from missionkit.mission.start import mission_start

    fleet = load_fleet("paper-n3").with_robots([Robot(f"r{i}", i, f"tcp:127.0.0.1:{free_port()}") for i in (1, 2, 3)])
    fleet = dataclasses.replace(fleet, vehicle=dataclasses.replace(fleet.vehicle, wheelbase_m=2.5))
    missions = {rm.robot: list(rm.missions[0].items) for rm in build_missions(plan(load_field("F5"), fleet))}
    with mocks_for(fleet, missions) as mocks:
        for mock, robot in zip(mocks, fleet.robots):
            start = mission_start(missions[robot.name])
            assert mock.home_position[:2] == (start.lat, start.lon)
            assert math.degrees(mock.truth.yaw) % 360 == pytest.approx(start.heading_deg, abs=0.01)
            assert mock.model.wheelbase_m == 2.5


def test_upload_cli_says_which_robots_have_further_parts(capsys, tmp_path):
    """A field whose missions need more than the vehicles hold: part 1 is uploaded and proven, and
    one line says which robots have more parts and how to send them."""
    from missionkit.cli import main
    from missionkit.link.upload import part_counts

    path = _cli_fleet(tmp_path)
    counts = part_counts(plan(load_field("F5"), load_fleet(str(path))), None)
    assert max(counts.values()) > 1
    assert main(["upload", "--field", "F5", "--fleet", str(path), "--sitl"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    more = [r for r, n in counts.items() if n > 1]
    assert last.startswith("part 1 uploaded") and all(f"{r} ({counts[r]} parts)" in last for r in more)
    assert "--part 2" in last and (len(more) == len(counts) or f"--robots {','.join(more)}" in last)


def test_upload_cli_says_realigned_missions_are_for_drive_not_for_auto(capsys, tmp_path):
    """Robots realigned during their turns follow one another d apart, kept so only by the plan's
    clock: the upload is proven as any other, and a line says to drive these missions in guided."""
    from missionkit.cli import main

    assert main(["upload", "--field", "F5", "--fleet", str(_cli_fleet(tmp_path, maneuver="realign-during")),
                 "--sitl"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    warned = [line for line in lines if "not in AUTO" in line]
    assert len(warned) == 1 and "maneuver realign-during" in warned[0]
    assert lines[-1].startswith("part 1 uploaded")
