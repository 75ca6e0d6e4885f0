"""missionkit drive on the driving mock (and on real ArduPilot SITL with MISSIONKIT_SITL=ardupilot): a start
in one burst, formation kept where open loop breaks it, every stop condition stopping every robot, resume,
mission parts, and a summary that the log alone reproduces."""
from __future__ import annotations

import contextlib
import json
import math
import time
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from pymavlink import mavutil

from conftest import free_port, metric_field, rectangle, shipped_fleet
from missionkit.errors import InputError
from missionkit.cli import main
from missionkit.drive.record import read_csv
from missionkit.fleet import Fleet, Robot
from missionkit.link.drive import DriveOptions, DriveState, drive
from missionkit.link.upload import mission_items, mocks_for
from missionkit.mission.start import mission_start
from missionkit.planner.plan import plan
from sitl import fixture, launch_sitl
from sitl import vehicle_state as vs

QUICK = dict(init_seconds=0.2, gps_fix_s=0.3, prearm_s=0.3, ekf_ready_s=0.4, home_delay_s=0.0)
SPEEDUP = 5.0
REAL = fixture.wants_real_sitl()
# Real SITL's rover steers as fast as Rover asks, and the heading law (the default) keeps formation best
# there; the mocks' robots are held to the fleet file's steering-rate limit, where Rover's heading
# controller lags and the turn-rate law keeps formation best (README "Driving the fleet").
STEER = "heading" if REAL else "turn-rate"


def small_plan(fleet: Fleet, length: float = 50.0, width: float = 12.0):
    """Two turns of a paper-n3 fleet: a 50 x 12 m rectangle, about 75 s of plan (passes only: the
    headland rounds would triple the drive and test nothing more about driving)."""
    return plan(metric_field(rectangle(length, width, 30.0)), fleet.with_plan(work_headland=False))


def local_fleet(name: str = "paper-n3") -> Fleet:
    f = shipped_fleet(name)
    return f.with_robots([Robot(r.name, r.sysid, f"tcp:127.0.0.1:{free_port()}") for r in f.robots])


@contextlib.contextmanager
def autopilots_for(p, max_items: int | None = None, **mock_options) -> Iterator[tuple[object, list]]:
    """(plan, vehicles): one autopilot per robot at its mission's start facing its first leg. Mocks at
    SPEEDUP on free ports; with MISSIONKIT_SITL=ardupilot, real SITL instances (speedup 5) and the plan's
    fleet re-pointed at them."""
    first = mission_items(p, 1, max_items)
    if REAL:
        binary = fixture.real_sitl_binary()
        homes = [mission_start(first[r.name]).home() for r in p.fleet.robots]
        with launch_sitl.launch(len(homes), binary=binary.path, defaults=binary.defaults, homes=homes,
                                first_instance=fixture.first_instance(), speedup=5.0, until="ready",
                                timeout_s=300) as sitl:
            fleet = p.fleet.with_robots([Robot(r.name, i.sysid, i.connection)
                                         for r, i in zip(p.fleet.robots, sitl.instances)])
            yield plan(p.field, fleet), list(sitl.instances)
        return
    options = {**QUICK, "speedup": SPEEDUP, **mock_options}
    with mocks_for(p.fleet, first, **options) as mocks:
        yield p, mocks


def gcs(vehicle) -> object:
    """A second ground station on a vehicle (the mock takes several; real SITL's SERIAL1 is on port + 2)."""
    conn = vehicle.gcs_connection if hasattr(vehicle, "gcs_connection") else f"tcp:127.0.0.1:{vehicle.port + 2}"
    c = mavutil.mavlink_connection(conn, source_system=250, source_component=190)
    c.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return c


def mode_of(vehicle) -> int:
    """The vehicle's mode: the mock's own, or real SITL's next HEARTBEAT read over its SERIAL0."""
    if hasattr(vehicle, "mode"):
        return vehicle.mode
    c = mavutil.mavlink_connection(vehicle.connection, source_system=250, source_component=190)
    try:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            m = c.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if m is not None and m.get_srcSystem() == vehicle.sysid and m.autopilot != 8:
                return m.custom_mode
        raise TimeoutError(f"{vehicle.connection}: no HEARTBEAT")
    finally:
        c.close()


def formation_from_log(p, csv_dir: Path) -> dict:
    """Formation error, closest approach and cross-track recomputed from the robots' CSV files alone."""
    cols = [read_csv((csv_dir / f"{r.name}.csv").read_text()) for r in p.fleet.robots]
    steps = min(len(c["x_m"]) for c in cols)
    x = np.array([c["x_m"][:steps] for c in cols])
    y = np.array([c["y_m"][:steps] for c in cols])
    t = cols[0]["fleet_clock_s"][:steps]
    px = np.array([np.interp(t, r.t, r.x) for r in p.robots])
    py = np.array([np.interp(t, r.t, r.y) for r in p.robots])
    pair = np.abs(np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)) - np.hypot(np.diff(px, axis=0), np.diff(py, axis=0)))
    per_robot = np.zeros_like(x)
    per_robot[:-1] = pair
    per_robot[1:] = np.maximum(per_robot[1:], pair)
    sep = min(float(np.hypot(x[i] - x[j], y[i] - y[j]).min()) for i in range(len(x)) for j in range(i + 1, len(x)))
    xte = [np.abs(c["cross_track_m"][:steps]) for c in cols]
    return {"formation_p95": float(np.percentile(per_robot, 95)), "formation_max": float(per_robot.max()),
            "formation_p50": float(np.percentile(per_robot, 50)), "min_separation": sep,
            "xte_p95": [float(np.percentile(v, 95)) for v in xte], "xte_max": [float(v.max()) for v in xte],
            "duration": max(float(c["vehicle_time_s"][steps - 1] - c["vehicle_time_s"][0]) for c in cols)}


def test_guided_drive_keeps_the_formation_that_open_loop_breaks():
    """The same missions on the same seeded, differing robots: in AUTO alone (open loop) the line breaks
    open within the first turn; driven on one fleet clock it stays within d/2 and every robot completes."""
    p = small_plan(local_fleet())
    d = p.fleet.vehicle.working_width_m
    with autopilots_for(p) as (p, vehicles):
        open_loop = drive(p, DriveOptions(command="auto", formation_limit_m=math.inf, separation_limit_m=math.inf))
    with autopilots_for(p) as (p, vehicles):
        kept = drive(p, DriveOptions(command="guided", steer=STEER))
        modes = [mode_of(v) for v in vehicles]
    assert open_loop.result == "completed", open_loop.reason
    assert open_loop.summary["formation_error_m"]["max"] > 2 * d, open_loop.summary
    assert kept.result == "completed", kept.reason
    s = kept.summary
    assert all(r["completed"] for r in s["robots"])
    assert s["formation_error_m"]["max"] < d / 2, s
    assert s["formation_error_m"]["p95"] < 0.3 * d, s
    assert s["min_separation_m"] > d - 0.3, s
    assert s["duration_s"] < 1.3 * s["planned_duration_s"], s
    assert s["duration_s"] < open_loop.summary["duration_s"]
    assert modes == [vs.HOLD] * len(vehicles)


def test_open_loop_with_the_default_limits_is_stopped_for_its_formation_error():
    """The stop that supervision prevents: open loop, default limits, the fleet stops in HOLD, the robot named."""
    p = small_plan(local_fleet())
    with autopilots_for(p) as (p, vehicles):
        out = drive(p, DriveOptions(command="auto"))
        time.sleep(0.2)
        modes = [mode_of(v) for v in vehicles]
    assert out.result == "stopped"
    assert "formation error" in out.reason and "limit 0.50 m" in out.reason
    assert any(r.name in out.reason.split(":")[0] for r in p.fleet.robots)
    assert modes == [vs.HOLD] * 3
    assert out.state is not None and out.state.command == "auto"


def test_start_is_one_burst_and_every_robot_moves_at_once():
    """Mode acknowledgements within a few milliseconds, and every robot leaves its start within 0.3 vehicle
    seconds of the others."""
    p = small_plan(local_fleet())
    with autopilots_for(p) as (p, vehicles):
        out = drive(p, DriveOptions(limit_s=8.0, steer=STEER))
    assert out.result == "stopped" and "time limit" in out.reason
    assert out.summary["start_spread_ms"][0] < 50.0
    moving = []
    for i in range(3):
        s = out.log.column("progress_m")[:, i]
        t = out.log.column("vehicle_time_s")[:, i]
        moving.append(t[np.argmax(s > 0.2)] - t[0])
    assert max(moving) - min(moving) < 0.3, moving


class Fault:
    """Injected into a drive from its status callback (called about once a wall second while driving)."""

    def __init__(self, action, after_calls: int = 2):
        self.action = action
        self.after = after_calls
        self.calls = 0
        self.at: float | None = None

    def __call__(self, rows) -> None:
        self.calls += 1
        if self.calls == self.after:
            self.at = time.monotonic()
            self.action()


def hold_within(vehicles, seconds_vehicle: float, speedup: float) -> bool:
    end = time.monotonic() + seconds_vehicle / speedup + 0.5
    while time.monotonic() < end:
        if all(v.mode == vs.HOLD for v in vehicles):
            return True
        time.sleep(0.005)
    return False


def _send_mode(vehicle, mode: int) -> None:
    c = gcs(vehicle)
    c.mav.command_long_send(vehicle.sysid, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0)
    time.sleep(0.05)
    c.close()


def _disarm(vehicle) -> None:
    c = gcs(vehicle)
    c.mav.command_long_send(vehicle.sysid, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0,
                            0, 0)
    time.sleep(0.05)
    c.close()


STOPS = {
    "hold by hand": (lambda vs_: _send_mode(vs_[1], vs.HOLD), "r2: left GUIDED (now HOLD)", {}),
    "disarmed by hand": (lambda vs_: _disarm(vs_[2]), "r3: disarmed", {}),
    "failsafe": (lambda vs_: vs_[0].send_text(None, 2, "Failsafe. Long event on, reason: GCS"), "r1: reports", {}),
    "silent link": (lambda vs_: vs_[1].go_silent(), "r2: link silent", {}),
    "formation limit": (lambda vs_: None, "formation error", {"formation_limit_m": 0.02}),
    "separation limit": (lambda vs_: None, "apart (limit 0.99 m)", {"separation_limit_m": 0.99}),
}


@pytest.mark.skipif(REAL, reason="faults are injected into mocks")
@pytest.mark.parametrize("case", sorted(STOPS))
def test_every_stop_condition_stops_every_robot_in_hold(case):
    """Each stop condition stops all robots in HOLD, names the robot and the reason, and says where."""
    action, expected, limits = STOPS[case]
    p = small_plan(local_fleet())
    with autopilots_for(p) as (p, vehicles):
        fault = Fault(lambda: action(vehicles))
        out = drive(p, DriveOptions(steer=STEER, **limits), status=fault)
        hold = [v.mode for v in vehicles]
    assert out.result == "stopped", out.reason
    assert expected in out.reason, out.reason
    assert " at 46." in out.reason  # where, in degrees
    live = [m for k, m in enumerate(hold) if not (case == "silent link" and k == 1)]
    assert live == [vs.HOLD] * len(live), hold
    stop_s = (out.summary["brake_ms"][0] + out.summary["hold_ms"][0]) * SPEEDUP / 1000.0
    assert stop_s < 1.0, out.summary
    assert out.state is not None and set(out.state.reached_m) == {"r1", "r2", "r3"}


@pytest.mark.skipif(REAL, reason="the interruption is injected from the status callback")
def test_ctrl_c_stops_every_robot_and_resume_completes_from_where_they_stopped(tmp_path):
    """Ctrl-C in mid-drive: every robot in HOLD, the state saved; --resume restarts all together from the
    progress reached (not from the start) and completes."""
    p = small_plan(local_fleet())

    def interrupt():
        raise KeyboardInterrupt

    with autopilots_for(p) as (p, vehicles):
        out = drive(p, DriveOptions(steer=STEER), status=Fault(interrupt, after_calls=2))
        assert out.result == "stopped" and "Ctrl-C" in out.reason
        assert [v.mode for v in vehicles] == [vs.HOLD] * 3
        saved = DriveState.from_json(out.state.to_json(), "state")
        assert all(s > 5.0 for s in saved.reached_m.values()), saved
        again = drive(p, DriveOptions(steer=STEER), resume=saved)
    assert again.result == "completed", again.reason
    first = again.log.column("progress_m")[0]
    for i, r in enumerate(p.fleet.robots):
        assert first[i] == pytest.approx(saved.reached_m[r.name], abs=0.6)
    assert again.summary["formation_error_m"]["max"] < 0.5


@pytest.mark.skipif(REAL, reason="uses the mocks' stored missions")
def test_split_missions_hold_at_each_part_end_upload_the_next_and_complete():
    """With 30 items per mission the drive runs in parts: the fleet holds at the end of each, the next part is
    uploaded and verified on every robot, and the fleet restarts together and completes."""
    p = small_plan(local_fleet())
    parts = [len(v) for v in (mission_items(p, k, 25) for k in (1, 2))]
    assert parts
    with autopilots_for(p, max_items=25) as (p, vehicles):
        lines = []
        out = drive(p, DriveOptions(max_items=25, steer=STEER), say=lines.append)
        stored = [[(i.seq, i.command, i.x, i.y) for i in v.mission_items[1:]] for v in vehicles]
    assert out.result == "completed", out.reason
    assert out.summary["parts"] >= 2
    last = mission_items(p, out.summary["parts"], 25)
    for r, got in zip(p.fleet.robots, stored):
        assert got == [(i.seq, i.command, i.x, i.y) for i in last[r.name][1:]]
    uploads = [line for line in lines if "uploaded and verified" in line]
    assert len(uploads) == 3 * out.summary["parts"]
    assert len(out.summary["start_spread_ms"]) == out.summary["parts"]
    speed = out.log.column("speed_m_s")
    assert (speed.max(axis=1) < 0.1).any(), "the fleet never stood still between parts"
    assert out.summary["formation_error_m"]["max"] < 0.5


@pytest.mark.skipif(REAL, reason="mocks placed off their start")
def test_preflight_refuses_a_robot_off_its_start_and_nothing_moves():
    """r2 stands 20 m north of its mission's start: the drive fails naming r2 alone, and nobody is armed."""
    from missionkit.link import upload as upload_mod
    from sitl.mock import MockRover
    from sitl.transport import Hub

    p = small_plan(local_fleet())
    first = mission_items(p, 1, None)
    with contextlib.ExitStack() as stack:
        mocks = []
        for r in p.fleet.robots:
            s = mission_start(first[r.name])
            lat = s.lat + (20.0 / 111_000 if r.name == "r2" else 0.0)
            hub = Hub(upload_mod._mock_endpoint(r.connection))
            stack.callback(hub.stop)
            m = MockRover(sysid=r.sysid, hub=hub, vehicle=p.fleet.vehicle, home=(lat, s.lon, 0.0),
                          heading_deg=s.heading_deg, speedup=SPEEDUP, **QUICK).start()
            stack.callback(m.stop)
            mocks.append(m)
        out = drive(p, DriveOptions(ready_timeout_s=1.0))
        armed = [m.armed for m in mocks]
    assert out.result == "failed"
    assert "r2:" in out.reason and "from its mission's start" in out.reason
    assert "r1:" not in out.reason and "r3:" not in out.reason
    assert armed == [False] * 3


@pytest.mark.skipif(REAL, reason="the CLI's --sitl drives mocks")
def test_cli_drive_log_and_json_summary_are_recomputed_from_the_csv_files(tmp_path, capsys):
    """`missionkit drive --sitl --log DIR --json`: the summary's figures follow from the CSV files alone."""
    field = tmp_path / "field.geojson"
    import shapely.geometry
    from conftest import lonlat_of
    field.write_text(json.dumps({"type": "Feature", "properties": {},
                                 "geometry": shapely.geometry.mapping(lonlat_of(rectangle(50.0, 12.0, 30.0)))}))
    fleet_file = tmp_path / "fleet.yaml"
    f = local_fleet()
    text = (Path(__file__).parent.parent / "missions/fleets/paper-n3.yaml").read_text()
    for k, r in enumerate(f.robots):
        text = text.replace(f"tcp:127.0.0.1:{5760 + 10 * k}", r.connection)
    fleet_file.write_text(text)
    code = main(["drive", "--field", str(field), "--fleet", str(fleet_file), "--sitl", "--speedup", str(SPEEDUP),
                 "--log", str(tmp_path / "log"), "--json", "--state", str(tmp_path / "state.json"),
                 "--steer", STEER])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary
    assert summary == json.loads((tmp_path / "log/summary.json").read_text())
    assert not (tmp_path / "state.json").exists()
    p = plan(__import__("missionkit.field", fromlist=["load_field"]).load_field(str(field)),
             __import__("missionkit.fleet", fromlist=["load_fleet"]).load_fleet(str(fleet_file)))
    again = formation_from_log(p, tmp_path / "log")
    fe = summary["formation_error_m"]
    assert fe["p95"] == pytest.approx(again["formation_p95"], abs=2e-3)
    assert fe["max"] == pytest.approx(again["formation_max"], abs=2e-3)
    assert fe["p50"] == pytest.approx(again["formation_p50"], abs=2e-3)
    assert summary["min_separation_m"] == pytest.approx(again["min_separation"], abs=2e-3)
    for r, p95, mx in zip(summary["robots"], again["xte_p95"], again["xte_max"]):
        assert r["cross_track_m"]["p95"] == pytest.approx(p95, abs=2e-3)
        assert r["cross_track_m"]["max"] == pytest.approx(mx, abs=2e-3)
    assert summary["duration_s"] == pytest.approx(again["duration"], abs=0.02)
    assert summary["result"] == "completed" and summary["reason"] is None
    header = (tmp_path / "log/r1.csv").read_text().splitlines()[0]
    assert header.split(",")[:4] == ["vehicle_time_s", "fleet_clock_s", "lat", "lon"]


def test_cli_drive_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    code = main(["drive", "--field", "F5", "--fleet", "paper-n3", "--resume", "--state", str(tmp_path / "none.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "none.json" in err[0] and "no stopped drive" in err[0]
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    code = main(["drive", "--field", "F5", "--fleet", "paper-n3", "--resume", "--state", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "bad.json: not a drive state file" in err[0]
    with pytest.raises(SystemExit) as e:
        main(["drive", "--field", "F5", "--fleet", "paper-n3", "--formation-limit", "-1"])
    assert e.value.code == 2


def test_drive_fails_before_moving_when_a_robot_does_not_answer():
    """No HEARTBEAT from one robot's connection: the drive fails naming it; nothing is armed."""
    p = small_plan(local_fleet())
    with mocks_for(p.fleet.with_robots(p.fleet.robots[:2]), mission_items(p, 1, None), speedup=SPEEDUP,
                   **QUICK) as vehicles:
        out = drive(p, DriveOptions(timeout_s=1.5))
        armed = [v.armed for v in vehicles]
    assert out.result == "failed" and "r3" in out.reason
    assert armed == [False, False]


def guided_in_formation(p, formation_m: float = 0.5, separation_m: float | None = None):
    """Drive the plan in GUIDED to the end; every robot completes, within `formation_m` of its planned
    place on the fleet clock, never closer to another than `separation_m` (default the planned 1 m
    less 0.3 m or less the two robots' worst formation errors: robots realigned in a turn follow one
    another exactly 1 m apart, so a lag closes the gap one for one), in less than 1.4 times the
    plan's time."""
    with autopilots_for(p) as (p, vehicles):
        out = drive(p, DriveOptions(command="guided", steer=STEER))
    assert out.result == "completed", out.reason
    s = out.summary
    assert all(r["completed"] for r in s["robots"])
    assert s["formation_error_m"]["max"] < formation_m, s
    floor = 1.0 - max(0.3, 2 * s["formation_error_m"]["max"]) if separation_m is None else separation_m
    assert s["min_separation_m"] > floor, s
    assert s["duration_s"] < 1.4 * s["planned_duration_s"], s
    return out


def test_guided_drive_through_fishtails_backs_up_at_every_cusp_and_keeps_the_formation():
    """A 25 m square for paper-n3: headland rounds with a fishtail at every corner (28 cusps per robot).
    GUIDED drives it to the end within the default limits, every robot passing within 0.3 m of each of
    its cusps (the tips it must back out of)."""
    p = plan(metric_field(rectangle(25.0, 25.0, 30.0)), local_fleet())
    assert all(len(r.cusps) >= 8 for r in p.robots)
    out = guided_in_formation(p)
    x, y = out.log.column("x_m"), out.log.column("y_m")
    for i, r in enumerate(p.robots):
        gap = np.hypot(x[:, i][:, None] - r.x[r.cusps][None, :], y[:, i][:, None] - r.y[r.cusps][None, :]).min(axis=0)
        assert gap.max() < 0.3, (r.name, gap.max())


@pytest.mark.parametrize("maneuver", ["independent", "realign-before"])
def test_guided_drive_of_turns_timed_apart_waits_where_the_plan_waits_and_keeps_the_robots_apart(maneuver):
    """A 60 m x 30 m field for paper-n3 turning independently or realigned before the turn: at every
    U-turn the robots stop at their pass ends, set off at the times the plan gives (their paths cross),
    wait at their next pass starts and leave together; GUIDED follows the waits on the fleet clock.
    A robot leaving a stop lags its plan by Rover's response time while its neighbour drives on, so the
    formation limit is d here (real SITL: up to 0.63 m), and the drive completes within its stop limits:
    never closer than half the 1 m safety distance (real SITL, heading law: 0.91 m; turn-rate law on
    both: independent 0.81 m real, 0.76-0.77 m mocks; realign-before 0.84 m real, 0.60 m mocks, whose
    inner robot swings 0.43 m across its line in a slow headland corner where real SITL's stays
    within 0.15 m)."""
    p = plan(metric_field(rectangle(60.0, 30.0, 30.0)), local_fleet().with_plan(maneuver=maneuver))
    assert len(p.turn_timings) >= 2 and max(max(t.delays_s) for t in p.turn_timings) > 0
    guided_in_formation(p, formation_m=1.0, separation_m=0.5)


@pytest.mark.parametrize("maneuver", ["independent", "realign-before", "realign-during"])
def test_turns_the_robots_share_are_not_driven_in_auto_which_has_no_clock(maneuver):
    """Independent and realigned turns put the robots on crossing paths, kept apart only by the plan's
    times (realign-during: one behind another, d apart); AUTO keeps no fleet clock, and on ArduRover
    SITL F5's realign-during missions in AUTO brought two robots within 0.17 m, so drive refuses it."""
    p = plan(metric_field(rectangle(60.0, 30.0, 30.0)), local_fleet().with_plan(maneuver=maneuver))
    with pytest.raises(InputError, match="--command auto: maneuver .* drive it in guided"):
        drive(p, DriveOptions(command="auto"))


def test_guided_drive_of_turns_realigned_during_them_keeps_every_robot_on_its_own_turn():
    """A 60 m x 30 m field for paper-n3 realigned during its U-turns: in every turn the robots drive one
    behind another, each its own tight turn, and come out side by side, swapped; GUIDED keeps each on
    its own trajectory and clock."""
    p = plan(metric_field(rectangle(60.0, 30.0, 30.0)), local_fleet().with_plan(maneuver="realign-during"))
    assert len(p.layout.turns) >= 2
    guided_in_formation(p)
