"""Retries and absent vehicles: a robot whose transfer fails in a way a new attempt can mend is
uploaded again from MISSION_COUNT (up to --retries), others fail at once, and vehicles that are
not there cost one --timeout together, not one each."""
from __future__ import annotations

import dataclasses
import json
import os
import select
import socket
import threading
import time
from typing import Callable

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from conftest import free_port, received  # noqa: E402
from missionkit.fleet import Signing, parse_fleet  # noqa: E402
from missionkit.link.fleet import upload_fleet  # noqa: E402
from missionkit.link.transfer import LOCKSTEP_PATIENCE_S, LOCKSTEP_PROBES, Download, Upload  # noqa: E402
from missionkit.mission.item import MissionItem  # noqa: E402
from sitl.faults import FaultLine, Faults  # noqa: E402
from sitl.fixture import fleet_dict  # noqa: E402
from sitl.mock import MockRover  # noqa: E402

FAST = dict(init_seconds=0.1, loop_hz=0)


def items(n: int, lat0: int = 463368000, lon0: int = 34304000) -> list[MissionItem]:
    home = MissionItem(0, 16, 0, x=lat0, y=lon0, current=1)
    body = [MissionItem(i, 178, 2, param1=1.0, param2=round(1.0 + 0.01 * i, 2), param3=-1.0) if i % 5 == 1
            else MissionItem(i, 16, 3, x=lat0 + 37 * i, y=lon0 + 53 * i) for i in range(1, n)]
    return [home] + body


def held(mock: MockRover) -> list[tuple]:
    return [(i.seq, i.command, i.x, i.y, round(i.param2, 4)) for i in mock.mission_items][1:]


def sent(mission: list[MissionItem]) -> list[tuple]:
    return [(i.seq, i.command, i.x, i.y, round(i.param2, 4)) for i in mission][1:]


def fleet_on(*connections: str, sysids: list[int] | None = None):
    data = fleet_dict(list(connections))
    for robot, sysid in zip(data["robots"], sysids or []):
        robot["sysid"] = sysid
    return parse_fleet(data, "<test>")


Rule = Callable[[str, object, float], object]


class Relay:
    """A UDP relay between a ground station (udpout: to `connection`) and a vehicle listening on
    `target`: seeded faults per direction (sitl.faults.FaultLine, one datagram one item) and a
    `rule(direction, msg, now)` that passes a message on, returns None to drop it, or returns the
    message changed (it is packed again). Directions are 'up' (to the vehicle) and 'down'."""

    def __init__(self, target: tuple[str, int], faults: Faults = Faults(), seed: str = "0",
                 rule: Rule | None = None):
        self.target, self.rule = target, rule
        self.gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_side.bind(("127.0.0.1", 0))
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.lines = {"up": FaultLine(faults, f"{seed}:up"), "down": FaultLine(faults, f"{seed}:down")}
        self.parsers = {d: mav.MAVLink(None) for d in self.lines}
        for p in self.parsers.values():
            p.robust_parsing = True
        self.counts: dict[tuple[str, str], int] = {}
        self._gcs: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @property
    def connection(self) -> str:
        return f"udpout:127.0.0.1:{self.gcs_side.getsockname()[1]}"

    def __enter__(self) -> Relay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.gcs_side.close()
        self.vehicle_side.close()

    def _filter(self, direction: str, data: bytes, now: float) -> bytes | None:
        msgs = [m for m in self.parsers[direction].parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        if len(msgs) != 1:
            return data
        msg = msgs[0]
        key = (direction, msg.get_type())
        self.counts[key] = self.counts.get(key, 0) + 1
        if self.rule is None:
            return data
        out = self.rule(direction, msg, now)
        if out is None:
            return None
        if out is msg and not getattr(msg, "_changed", False):
            return data
        packer = mav.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
        packer.seq = msg.get_seq()
        return out.pack(packer)

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            due = [t for t in (line.next_due() for line in self.lines.values()) if t is not None]
            wait = 0.01 if not due else min(max(0.0, min(due) - now), 0.01)
            ready, _, _ = select.select([self.gcs_side, self.vehicle_side], [], [], wait)
            now = time.monotonic()
            for sock in ready:
                data, addr = sock.recvfrom(65536)
                direction = "up" if sock is self.gcs_side else "down"
                if direction == "up":
                    self._gcs = addr
                data = self._filter(direction, data, now)
                if data is not None:
                    self.lines[direction].push(data, now)
            for data in self.lines["up"].due(now):
                self.vehicle_side.sendto(data, self.target)
            if self._gcs is not None:
                for data in self.lines["down"].due(now):
                    self.gcs_side.sendto(data, self._gcs)


def blackout_after(kind: str, count: int, seconds: float, directions: tuple[str, ...] = ("up", "down")) -> Rule:
    """Drop everything going `directions` for `seconds` from the `count`-th `kind` sent up (once)."""
    seen, start = [0], [None]

    def rule(direction: str, msg, now: float):
        if start[0] is None and direction == "up" and msg.get_type() == kind:
            seen[0] += 1
            if seen[0] == count:
                start[0] = now
        dark = start[0] is not None and now - start[0] < seconds and direction in directions
        return None if dark else msg
    return rule


def corrupt_item(seq: int, times: int | None = None) -> Rule:
    """Shift item `seq`'s latitude on its way up, the first `times` times it is sent (every time: None)."""
    done = [0]

    def rule(direction: str, msg, now: float):
        if direction == "up" and msg.get_type() == "MISSION_ITEM_INT" and msg.seq == seq:
            if times is None or done[0] < times:
                done[0] += 1
                msg.x += 1000
                msg._changed = True
        return msg
    return rule


def via_relay(mock: MockRover, rule: Rule | None = None, faults: Faults = Faults(), seed: str = "0") -> Relay:
    return Relay(("127.0.0.1", mock.port), faults, seed, rule)


# --- a failure a new attempt mends ----------------------------------------------------------------

def test_a_reboot_mid_upload_is_mended_by_a_second_attempt():
    mock = MockRover("tcp:127.0.0.1:0", reboot_after_items=40, reboot_seconds=0.5, **FAST).start()
    try:
        mission = items(120)
        [res] = upload_fleet(fleet_on(mock.gcs_connection), {"r1": mission}, timeout=5)
        assert (res.result, res.attempts, res.error) == ("verified", 2, None)
        assert mock.uploads_started == 2
        assert held(mock) == sent(mission)
    finally:
        mock.stop()


def test_a_cancelled_transfer_is_started_again_from_mission_count():
    """Items lost for longer than the vehicle waits: it answers OPERATION_CANCELLED, and the
    upload starts again with a new MISSION_COUNT."""
    mock = MockRover("udp:127.0.0.1:0", upload_timeout_s=0.4, item_resend_s=0.1, **FAST).start()
    dark = blackout_after("MISSION_ITEM_INT", 30, 0.6, directions=("up",))
    acks = []

    def rule(direction: str, msg, now: float):
        if direction == "down" and msg.get_type() == "MISSION_ACK":
            acks.append(msg.type)
        return dark(direction, msg, now)
    try:
        with via_relay(mock, rule) as relay:
            mission = items(80)
            [res] = upload_fleet(fleet_on(relay.connection), {"r1": mission}, timeout=3)
            counts = relay.counts
        assert (res.result, res.attempts) == ("verified", 2), res.error
        assert acks[0] == mav.MAV_MISSION_OPERATION_CANCELLED and acks[-1] == mav.MAV_MISSION_ACCEPTED
        assert counts[("up", "MISSION_COUNT")] == 2
        assert held(mock) == sent(mission)
    finally:
        mock.stop()


def test_a_read_back_that_differs_is_uploaded_again():
    mock = MockRover("udp:127.0.0.1:0", **FAST).start()
    try:
        with via_relay(mock, corrupt_item(17, times=1)) as relay:
            mission = items(50)
            [res] = upload_fleet(fleet_on(relay.connection), {"r1": mission}, timeout=3)
        assert (res.result, res.attempts) == ("verified", 2), res.error
        assert held(mock) == sent(mission)
    finally:
        mock.stop()


def test_a_robot_that_keeps_failing_stops_after_one_plus_retries_attempts():
    mock = MockRover("udp:127.0.0.1:0", **FAST).start()
    try:
        with via_relay(mock, corrupt_item(17)) as relay:
            [three] = upload_fleet(fleet_on(relay.connection), {"r1": items(50)}, timeout=3)
            [two] = upload_fleet(fleet_on(relay.connection), {"r1": items(50)}, timeout=3, retries=1)
            counts = relay.counts
    finally:
        mock.stop()
    assert (three.result, three.attempts, two.attempts) == ("failed", 3, 2)
    assert counts[("up", "MISSION_COUNT")] == 5
    assert "read-back does not match: item 17 differs" in three.error and "(3 attempts)" in three.error
    assert "(2 attempts)" in two.error


def test_a_vehicle_that_restarts_and_drops_the_tcp_connection_is_reconnected_and_uploaded_again():
    """Real SITL closes its TCP port when it reboots: the link is opened again and the upload
    starts over once the vehicle is back (and out of INITIALISING)."""
    first = MockRover("tcp:127.0.0.1:0", **FAST).start()
    port, restarted = first.port, []

    def restart_mid_upload() -> None:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and first.received_types.count("MISSION_ITEM_INT") < 30:
            time.sleep(0.005)
        first.stop()
        time.sleep(0.3)
        restarted.append(MockRover(f"tcp:127.0.0.1:{port}", init_seconds=0.3, loop_hz=0).start())

    killer = threading.Thread(target=restart_mid_upload)
    killer.start()
    try:
        mission = items(400)
        [res] = upload_fleet(fleet_on(first.gcs_connection), {"r1": mission}, timeout=5)
        killer.join()
        assert (res.result, res.attempts) == ("verified", 2), res.error
        assert held(restarted[0]) == sent(mission)
    finally:
        killer.join()
        first.stop()
        for m in restarted:
            m.stop()


# --- failures a new attempt cannot mend --------------------------------------------------------------

def test_no_space_is_not_retried():
    mock = MockRover("tcp:127.0.0.1:0", capacity=30, **FAST).start()
    try:
        [res] = upload_fleet(fleet_on(mock.gcs_connection), {"r1": items(80)}, timeout=3)
        counts = mock.received_types.count("MISSION_COUNT")
    finally:
        mock.stop()
    assert (res.result, res.attempts, counts) == ("failed", 1, 1)
    assert "at most 30 items" in res.error and "not retried: the mission does not fit" in res.error


@pytest.mark.parametrize("options, upload, expect", [
    (dict(mav_type=1), {}, "not a ground rover"),
    (dict(armed_auto=True), {}, "armed in AUTO"),
    ({}, dict(params={"NO_SUCH_PARAM": 1.0}), "has no parameter NO_SUCH_PARAM"),
])
def test_a_refused_vehicle_is_not_retried(options, upload, expect):
    mock = MockRover("tcp:127.0.0.1:0", **FAST, **options).start()
    try:
        [res] = upload_fleet(fleet_on(mock.gcs_connection), {"r1": items(10)}, timeout=3, **upload)
        counts = mock.received_types.count("MISSION_COUNT")
    finally:
        mock.stop()
    assert (res.result, res.attempts, counts) == ("failed", 1, 0)
    assert expect in res.error and "(1 attempt, not retried:" in res.error


def test_denied_is_not_retried_so_another_ground_stations_upload_is_not_overwritten():
    from pymavlink import mavutil

    mock = MockRover("tcp:127.0.0.1:0", **FAST).start()
    other = mavutil.mavlink_connection(mock.gcs_connection, source_system=250)
    try:
        time.sleep(0.2)
        other.mav.mission_count_send(1, 1, 400, 0)  # another ground station starts an upload
        time.sleep(0.1)
        [res] = upload_fleet(fleet_on(mock.gcs_connection), {"r1": items(30)}, timeout=3)
        counts = [r for r in mock.received if r.type == "MISSION_COUNT" and r.sysid == 255]
    finally:
        other.close()
        mock.stop()
    assert (res.result, res.attempts, len(counts)) == ("failed", 1, 1)
    assert "denied" in res.error.lower() and "--robots" in res.error


def test_a_wrong_signing_key_is_named_and_not_retried(monkeypatch):
    import hashlib

    monkeypatch.setenv("MK_RETRY_KEY", "not the vehicle's passphrase")
    mock = MockRover("tcp:127.0.0.1:0", signing_key=hashlib.sha256(b"the vehicle's").digest(), **FAST).start()
    try:
        fleet = dataclasses.replace(fleet_on(mock.gcs_connection), signing=Signing("MK_RETRY_KEY"))
        [res] = upload_fleet(fleet, {"r1": items(10)}, timeout=1.5)
    finally:
        mock.stop()
    assert (res.result, res.attempts) == ("failed", 1)
    assert "no HEARTBEAT" in res.error and "signed with another key" in res.error


# --- absent vehicles ---------------------------------------------------------------------------------

def test_eight_absent_vehicles_cost_one_timeout_and_a_live_one_still_verifies():
    live = MockRover("tcp:127.0.0.1:0", sysid=9, **FAST).start()
    absent = [f"tcp:127.0.0.1:{free_port()}" for _ in range(8)]
    try:
        fleet = fleet_on(*absent, live.gcs_connection, sysids=list(range(1, 10)))
        t = time.monotonic()
        results = upload_fleet(fleet, {r.name: items(40) for r in fleet.robots}, timeout=3)
        elapsed = time.monotonic() - t
    finally:
        live.stop()
    *gone, here = results
    assert here.result == "verified", here.error
    for r, conn in zip(gone, absent):
        assert r.result == "failed" and r.attempts == 1
        assert f"no HEARTBEAT from {r.robot} (sysid {r.sysid}, {conn}) within 3 s: connection refused" in r.error
        assert 2.9 < r.seconds < 4
    assert elapsed < 3 + 3


def test_upload_cli_json_has_attempts_and_names_an_absent_robot(capsys, tmp_path):
    """Through the command line: --json stays JSON (pymavlink's connect retries printed to stdout),
    each robot has `attempts`, --retries 0 leaves a mendable failure at one attempt."""
    import yaml

    from missionkit.cli import main

    live = MockRover("tcp:127.0.0.1:0", sysid=2, reboot_after_items=20, reboot_seconds=0.3, **FAST).start()
    try:
        data = fleet_dict([f"tcp:127.0.0.1:{free_port()}", live.gcs_connection])
        data["plan"]["max_steer_deg"] = 21
        fleet = tmp_path / "fleet.yaml"
        fleet.write_text(yaml.safe_dump(data))
        out = tmp_path / "out"
        assert main(["export", "--field", "F5", "--fleet", str(fleet), "--out", str(out), "--format", "waypoints"]) == 0
        capsys.readouterr()
        args = ["upload", "--missions", str(out), "--fleet", str(fleet), "--timeout", "2", "--json"]
        code = main(args + ["--retries", "0"])
        once = json.loads(capsys.readouterr().out)
        code_again = main(args)
        again = json.loads(capsys.readouterr().out)
    finally:
        live.stop()
    assert code == code_again == 1
    assert [(r["robot"], r["result"], r["attempts"]) for r in once] == [("r1", "failed", 1), ("r2", "failed", 1)]
    assert "connection refused" in once[0]["error"] and "--retries 0" in once[1]["error"]
    assert [(r["result"], r["attempts"]) for r in again] == [("failed", 1), ("verified", 1)]


def test_upload_cli_refuses_negative_retries(capsys):
    from missionkit.cli import main

    code = main(["upload", "--field", "F5", "--fleet", "paper-n3", "--retries", "-1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--retries" in err[0] and "-1" in err[0]


# --- one item at a time (any autopilot but ArduPilot) --------------------------------------------------

def vehicle_msg(msg):
    msg.pack(mav.MAVLink(None, srcSystem=7, srcComponent=1))
    msg._header.srcSystem, msg._header.srcComponent = 7, 1
    return msg


def test_lockstep_upload_leaves_re_requesting_to_the_vehicle_after_a_few_probes():
    """MAVSDK's server restarts its own re-request timer on every item, even a stale one: items
    resent without end would keep it from asking for the one it misses. After LOCKSTEP_PROBES
    resends the uploader waits for a request, and gives up LOCKSTEP_PATIENCE_S after the last."""
    u = Upload([MissionItem(i, 16, 3, x=i, y=i) for i in range(10)], 7)
    u.start(0.0)
    u.feed(vehicle_msg(mav.MAVLink_mission_request_int_message(255, 0, 3, 0)), 0.0)
    sent_at = [t / 100 for t in range(1, 300) if u.tick(t / 100)]
    assert len(sent_at) == LOCKSTEP_PROBES
    out = u.feed(vehicle_msg(mav.MAVLink_mission_request_int_message(255, 0, 4, 0)), 3.0)
    assert [m.seq for m in out] == [4]
    t = 3.0
    while not u.done and t < 20:
        t += 0.01
        u.tick(t)
    assert u.outcome is not None and not u.outcome.ok and "after item 4" in u.outcome.message
    assert 3.0 + LOCKSTEP_PATIENCE_S < t < 3.0 + LOCKSTEP_PATIENCE_S + 0.5   # its last timeout included


def test_lockstep_read_back_asks_for_the_item_before_when_a_request_stays_unanswered():
    """A server that answers only the request after the item it last sent (MAVSDK's) ignores a
    request once a late duplicate moved it back; asking for the item before puts it right."""
    d = Download(7)
    d.start(0.0)
    d.feed(vehicle_msg(mav.MAVLink_mission_count_message(255, 0, 5, 0)), 0.0)
    for seq in (0, 1):
        d.feed(vehicle_msg(mav.MAVLink_mission_item_int_message(255, 0, seq, 3, 16, 0, 1, 0, 0, 0, 0, seq, seq, 0, 0)),
               0.01)
    first = d.tick(0.5)
    second = d.tick(1.0)
    assert [m.seq for m in first] == [2] and [m.seq for m in second] == [1, 2]


# --- an independent autopilot through a lossy link -------------------------------------------------------

def test_mavsdk_through_a_lossy_link_ends_verified(mavsdk_autopilot):
    """10 % loss each way, 5 % duplicates and 5 % reordering (seeded) to MAVSDK's server."""
    sysid, port, got = mavsdk_autopilot
    faults = Faults(loss=0.1, duplicate=0.05, reorder=0.05)
    with Relay(("127.0.0.1", port), faults, seed="0") as relay:
        mission = items(150)
        [res] = upload_fleet(fleet_on(relay.connection, sysids=[sysid]), {"r1": mission}, timeout=5,
                             any_vehicle=True)
    assert res.result == "verified", res.error
    assert got and got[-1] == (1, received(mission))


def test_mavsdk_that_gave_up_a_transfer_gets_a_second_attempt(mavsdk_autopilot):
    """The link goes dead for 4 s mid-upload: MAVSDK's server gives the transfer up (keeping
    nothing), missionkit's first attempt fails, the second, on a good link again, verifies."""
    sysid, port, got = mavsdk_autopilot
    with Relay(("127.0.0.1", port), rule=blackout_after("MISSION_ITEM_INT", 40, 4.0)) as relay:
        mission = items(100)
        [res] = upload_fleet(fleet_on(relay.connection, sysids=[sysid]), {"r1": mission}, timeout=5,
                             any_vehicle=True)
    assert (res.result, res.attempts) == ("verified", 2), res.error
    assert [r for r, _ in got] == [5, 1]  # MissionRawServerResult TIMEOUT, then SUCCESS
