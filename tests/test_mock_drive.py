"""The driving mock: vehicle model known answers, Rover's S-curve navigation, AUTO and GUIDED behaviour."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.navigation import (NAV_WAYPOINT, DO_CHANGE_SPEED, DO_SET_REVERSE, Driver, Events, SCurve, latlon_of, offset_ne)
from sitl.rover_model import Demand, RoverModel, RoverState, step, varied

HOME = (463376013, 34336255)
IDEAL = RoverModel(speed_tau_s=1e-3, steer_tau_s=1e-3, speed_scale=1.0, start_latency_s=0.0,
                   yaw_disturbance_rad_s=0.0, steer_ff_per_m_s=0.0)
DT = 0.02


def drive_model(model: RoverModel, demand: Demand, seconds: float) -> list[RoverState]:
    states = [RoverState()]
    for _ in range(round(seconds / DT)):
        states.append(step(states[-1], demand, DT, model))
    return states


def circle_radius(states: list[RoverState]) -> float:
    """Least-squares circle through the positions."""
    x = np.array([s.north for s in states])
    y = np.array([s.east for s in states])
    a = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    (cx, cy, c), *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    return math.sqrt(c + cx * cx + cy * cy)


@pytest.mark.parametrize("steer_deg", [5.0, 12.0, 20.0])
def test_steady_turn_radius_is_wheelbase_over_tan_steer(steer_deg):
    v = 1.5
    rate = v * math.tan(math.radians(steer_deg)) / IDEAL.wheelbase_m
    states = drive_model(IDEAL, Demand(v, rate), 60.0)
    radius = circle_radius(states[len(states) // 2:])
    assert radius == pytest.approx(IDEAL.wheelbase_m / math.tan(math.radians(steer_deg)), rel=0.01)


def test_steering_saturates_at_the_smallest_turning_circle():
    states = drive_model(IDEAL, Demand(1.0, 5.0), 40.0)
    assert max(abs(s.steer) for s in states) == pytest.approx(math.radians(30.0))
    assert circle_radius(states[len(states) // 2:]) == pytest.approx(1.2 / math.tan(math.radians(30.0)), rel=0.01)
    assert IDEAL.min_turn_radius_m == pytest.approx(2.078, abs=1e-3)


def test_speed_ramps_at_max_accel_and_stops_at_max_speed():
    states = drive_model(IDEAL, Demand(10.0, 0.0), 6.0)
    speed = np.array([s.speed for s in states])
    assert speed[round(1.0 / DT)] == pytest.approx(1.0, abs=0.03)
    assert speed[round(2.0 / DT)] == pytest.approx(2.0, abs=0.03)
    assert np.diff(speed).max() <= IDEAL.max_accel_m_s2 * DT + 1e-9
    assert speed[-1] == pytest.approx(IDEAL.max_speed_m_s)


def test_steering_angle_moves_no_faster_than_the_steering_rate_limit():
    states = drive_model(IDEAL, Demand(1.0, 5.0), 1.0)
    steer = np.degrees([s.steer for s in states])
    assert np.diff(steer).max() <= 45.0 * DT + 1e-9
    assert steer[round(0.2 / DT)] == pytest.approx(9.0, abs=0.5)
    assert steer[round(0.6 / DT)] < 30.0 <= steer[round(0.7 / DT)] + 1e-9


def test_speed_lag_is_first_order():
    model = RoverModel(speed_tau_s=0.5, max_accel_m_s2=100.0, speed_scale=1.0, yaw_disturbance_rad_s=0.0,
                       steer_ff_per_m_s=0.0)
    states = drive_model(model, Demand(1.0, 0.0), 0.5)
    assert states[-1].speed == pytest.approx(1 - math.exp(-1), abs=0.01)


def test_per_robot_variation_is_seeded_and_differs_between_robots():
    base = RoverModel()
    assert varied(base, 7, 1) == varied(base, 7, 1)
    assert varied(base, 7, 1) != varied(base, 7, 2)
    assert varied(base, 7, 1) != varied(base, 8, 1)
    for sysid in range(1, 9):
        m = varied(base, 0, sysid)
        assert abs(m.speed_scale / base.speed_scale - 1) <= 0.005
        assert base.start_latency_s <= m.start_latency_s <= base.start_latency_s + 0.3
        assert abs(m.speed_tau_s / base.speed_tau_s - 1) <= 0.15


def test_scurve_leg_is_rest_to_rest_and_long_legs_reach_the_speed_limit():
    for length in (0.5, 1.5, 4.0, 40.0):
        leg = SCurve()
        leg.calculate_track(length, 0.0, 2.0, 1.0, 15.0, 1.0)
        ts = np.linspace(0, leg.time_end, 2000)
        v = np.array([leg.javp(t)[2] for t in ts])
        assert leg.javp(leg.time_end)[3] == pytest.approx(length, abs=1e-4)
        assert v[-1] == pytest.approx(0.0, abs=1e-6) and v.min() >= -1e-6
        assert v.max() <= 2.0 + 1e-6
    long_leg = SCurve()
    long_leg.calculate_track(40.0, 0.0, 2.0, 1.0, 15.0, 1.0)
    assert max(long_leg.javp(t)[2] for t in np.linspace(0, long_leg.time_end, 500)) == pytest.approx(2.0, abs=1e-3)
    short = SCurve()
    short.calculate_track(1.5, 0.0, 2.0, 1.0, 15.0, 1.0)
    assert max(short.javp(t)[2] for t in np.linspace(0, short.time_end, 500)) < 0.85


def items_for(points_ne: list[tuple[float, float]], speeds: dict[int, float] | None = None):
    """Mission items (seq, command, lat, lon, p1, p2) from north/east points; speeds[k]: a DO_CHANGE_SPEED
    before the k-th waypoint."""
    out, seq = [], 1
    for k, (n, e) in enumerate(points_ne):
        if speeds and k in speeds:
            out.append((seq, DO_CHANGE_SPEED, 0, 0, 1.0, speeds[k]))
            seq += 1
        lat, lon = latlon_of(HOME[0], HOME[1], n, e)
        out.append((seq, NAV_WAYPOINT, round(lat), round(lon), 0.0, 0.0))
        seq += 1
    return out


def run_driver(drv: Driver, seconds: float, now: float = 0.0) -> tuple[list[tuple], float]:
    ev, events = Events(), []
    for _ in range(round(seconds / DT)):
        drv.step(DT, now, ev)
        now += DT
        events += [(now, *e) for e in ev.items]
        ev.items.clear()
    return events, now


def driver(**params: float) -> Driver:
    defaults = {"WP_SPEED": 2.0, "WP_RADIUS": 2.0, "ATC_ACCEL_MAX": 1.0, "PSC_POS_P": 1.0}
    values = defaults | params
    return Driver(RoverModel(start_latency_s=0.0), lambda n, d: values.get(n, d), HOME, 0.0)


def test_auto_runs_speed_items_when_the_previous_waypoint_completes_and_ends_with_mission_complete():
    drv = driver()
    items = items_for([(0, 0), (30, 0), (60, 0), (60, 20)], speeds={0: 1.0, 2: 1.8})
    ev = Events()
    drv.start_auto(items, 1, 0.0, ev)
    texts = [e[2] for e in ev.items if e[0] == "text"]
    assert texts[:3] == ["Mission: 1 ChangeSpeed", "speed: 1.0 m/s", "Mission: 2 WP"]
    events, end = run_driver(drv, 120.0)
    texts = [e[3] for e in events if e[1] == "text"]
    assert "Mission: 4 ChangeSpeed" in texts and "speed: 1.8 m/s" in texts
    assert texts.index("Reached waypoint #3") < texts.index("Mission: 4 ChangeSpeed") < texts.index("Mission: 5 WP")
    assert texts[-1] == "Mission Complete"
    reached = [e[2] for e in events if e[1] == "reached"]
    assert reached == sorted(reached) and reached[-1] == 6
    n, e = offset_ne(HOME[0], HOME[1], items[-1][2], items[-1][3])
    assert math.hypot(drv.state.north - n, drv.state.east - e) < 2.5
    assert abs(drv.state.speed) < 0.05


def test_driving_is_deterministic_for_a_seed_and_differs_between_robots():
    items = items_for([(0, 0), (25, 0), (25, 15), (0, 15)], speeds={0: 1.5})

    def final(seed, sysid):
        values = {"PSC_POS_P": 1.0}
        drv = Driver(varied(RoverModel(), seed, sysid), lambda n, d: values.get(n, d), HOME, 0.0,
                     seed=f"{seed}:{sysid}")
        drv.start_auto(items, 1, 0.0, Events())
        run_driver(drv, 30.0)
        return drv.state

    assert final(3, 1) == final(3, 1)
    assert final(3, 1) != final(3, 2)


def test_closely_spaced_waypoints_cap_the_speed():
    arc = [(10 * math.sin(a), 10 * (1 - math.cos(a))) for a in np.linspace(0, math.pi, 22)]
    drv = driver(WP_SPEED=2.5)
    ev = Events()
    drv.start_auto(items_for(arc), 1, 0.0, ev)
    speeds = []
    for _ in range(round(40 / DT)):
        drv.step(DT, 0.0, ev)
        if any(e[0] == "complete" for e in ev.items):
            break
        speeds.append(drv.state.speed)
    chord = math.dist(arc[0], arc[1])
    assert chord == pytest.approx(1.5, abs=0.02)
    assert 0.6 < float(np.median(speeds)) < 1.0


def test_guided_velocity_target_times_out_after_three_seconds():
    drv = driver()
    guided = drv.start_guided()
    guided.set_velocity(1.0, 0.0, 0.0)
    events, now = run_driver(drv, 2.9)
    assert drv.state.speed > 0.5 and not [e for e in events if e[1] == "text"]
    events, now = run_driver(drv, 0.3, now)
    assert [e[3] for e in events if e[1] == "text"] == ["target not received last 3secs, stopping"]
    run_driver(drv, 3.0, now)
    assert abs(drv.state.speed) < 0.01


def test_guided_position_target_is_reached_and_held():
    drv = driver()
    guided = drv.start_guided()
    guided.set_position(drv.kinematics(), 20.0, 5.0, 0.0)
    events, _ = run_driver(drv, 40.0)
    assert ("reached", 0) in [e[1:] for e in events]
    assert math.hypot(drv.state.north - 20.0, drv.state.east - 5.0) < 2.0
    assert abs(drv.state.speed) < 0.05


def test_stop_brakes_within_the_acceleration_limit():
    drv = driver()
    drv.start_guided().set_velocity(2.0, 0.0, 0.0)
    _, now = run_driver(drv, 2.5)
    v0 = drv.state.speed
    drv.brake()
    run_driver(drv, 0.5, now)
    assert v0 - drv.state.speed <= 0.5 * 1.0 + 0.05
    run_driver(drv, 5.0, now + 0.5)
    assert abs(drv.state.speed) < 0.01


# --- the driving mock over MAVLink --------------------------------------------------------------------

import importlib.util  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from missionkit.fleet import Robot  # noqa: E402
from missionkit.link.fleet import upload_fleet  # noqa: E402
from missionkit.link.upload import load_params  # noqa: E402
from sitl import vehicle_state as vs  # noqa: E402
from sitl.mock import MockRover  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
QUICK = dict(init_seconds=0.2, gps_fix_s=0.3, prearm_s=0.3, ekf_ready_s=0.4)
TRACKING = load_params(ROOT / "missions/params/rover-tracking.parm")


def bench():
    """bench/drive.py (missions, homes, the plan projection and the figures compared with real SITL)."""
    spec = importlib.util.spec_from_file_location("bench_drive", ROOT / "bench" / "drive.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_drive", module)
    spec.loader.exec_module(sys.modules["bench_drive"])
    return sys.modules["bench_drive"]


class Gcs:
    """A ground station on one mock: commands, and every message it got, by type."""

    def __init__(self, mock: MockRover) -> None:
        self.mock = mock
        self.conn = mavutil.mavlink_connection(mock.gcs_connection, source_system=255, source_component=190)
        self.got: dict[str, list] = {}

    def pump(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is not None and msg.get_srcSystem() == self.mock.sysid:
                self.got.setdefault(msg.get_type(), []).append(msg)

    def command(self, command: int, *params: float) -> int | None:
        """COMMAND_LONG; the result of its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        before = len(self.got.get("COMMAND_ACK", []))
        self.conn.mav.command_long_send(self.mock.sysid, 1, command, 0, *p)
        for _ in range(200):
            self.pump(0.01)
            acks = [a for a in self.got.get("COMMAND_ACK", [])[before:] if a.command == command]
            if acks:
                return acks[-1].result
        return None

    def texts(self) -> list[str]:
        return [t.text for t in self.got.get("STATUSTEXT", [])]

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def gcs():
    made = []

    def make(**options) -> Gcs:
        mock = MockRover(**(QUICK | options)).start()
        g = Gcs(mock)
        made.append(g)
        g.pump(0.3)
        return g

    yield make
    for g in made:
        g.close()
        g.mock.stop()


def test_arming_is_refused_until_the_prearm_checks_pass(gcs):
    g = gcs(prearm_s=30.0, gps_fix_s=20.0, ekf_ready_s=40.0)
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_FAILED
    g.pump(0.1)
    assert any(t.startswith("Arm: ") for t in g.texts()) and not g.mock.armed


def test_auto_is_refused_without_an_ekf_position(gcs):
    g = gcs(ekf_ready_s=60.0)
    upload_fleet(_one_robot(g.mock), {"r1": _square_mission(g.mock)}, timeout=5)
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, vs.AUTO) == mav.MAV_RESULT_FAILED
    g.pump(0.1)
    assert "Flight mode change failed" in g.texts() and g.mock.mode != vs.AUTO


def _one_robot(mock: MockRover):
    from missionkit.fleet import load_fleet
    return load_fleet("paper-n3").with_robots([Robot("r1", mock.sysid, mock.gcs_connection)])


def _square_mission(mock: MockRover, side: float = 20.0):
    from missionkit.mission.item import MissionItem
    lat0, lon0 = (round(v * 1e7) for v in mock.home_position[:2])
    out = [MissionItem(0, 16, 0, x=lat0, y=lon0, current=1), MissionItem(1, 178, 2, param1=1, param2=1.5, param3=-1)]
    for n, e in ((0, 0), (side, 0), (side, side), (0, side)):
        lat, lon = latlon_of(lat0, lon0, n, e)
        out.append(MissionItem(len(out), 16, 3, x=round(lat), y=round(lon)))
    return out


def _speed(g: Gcs) -> float:
    gpi = g.got["GLOBAL_POSITION_INT"][-1]
    return math.hypot(gpi.vx, gpi.vy) / 100.0


def test_guided_velocity_target_drives_then_stops_after_three_seconds_and_hold_stops(gcs):
    g = gcs(speedup=5.0)
    g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, vs.GUIDED) == mav.MAV_RESULT_ACCEPTED
    mask = 0b0000_1101_1100_0111  # velocity only
    g.conn.mav.set_position_target_local_ned_send(0, g.mock.sysid, 1, mav.MAV_FRAME_LOCAL_NED, mask,
                                                  0, 0, 0, 1.5, 0, 0, 0, 0, 0, 0, 0)
    g.pump(2.5 / 5)
    assert _speed(g) > 0.8
    g.pump(2.0 / 5)
    assert "target not received last 3secs, stopping" in g.texts()
    g.pump(4.0 / 5)
    assert _speed(g) < 0.05
    for _ in range(3):
        g.conn.mav.set_position_target_local_ned_send(0, g.mock.sysid, 1, mav.MAV_FRAME_LOCAL_NED, mask,
                                                      0, 0, 0, 0, 1.5, 0, 0, 0, 0, 0, 0)
        g.pump(1.0 / 5)
    assert _speed(g) > 0.5
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, vs.HOLD) == mav.MAV_RESULT_ACCEPTED
    g.pump(8.0 / 5)  # HOLD coasts (zero throttle): v·e^(-t/2 s) as SITL's rover
    assert _speed(g) < 0.05


def test_guided_position_target_global_int_is_reached(gcs):
    g = gcs(speedup=10.0)
    g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
    g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    g.command(mav.MAV_CMD_DO_SET_MODE, 1, vs.GUIDED)
    lat0, lon0 = (round(v * 1e7) for v in g.mock.home_position[:2])
    lat, lon = latlon_of(lat0, lon0, 15.0, 10.0)
    g.conn.mav.set_position_target_global_int_send(0, g.mock.sysid, 1, mav.MAV_FRAME_GLOBAL_INT, 0b0000_1101_1111_1000,
                                                   round(lat), round(lon), 0, 0, 0, 0, 0, 0, 0, 0, 0)
    g.pump(30.0 / 10)
    gpi = g.got["GLOBAL_POSITION_INT"][-1]
    n, e = offset_ne(round(lat), round(lon), gpi.lat, gpi.lon)
    assert math.hypot(n, e) < 1.0 and _speed(g) < 0.1
    assert [r.seq for r in g.got.get("MISSION_ITEM_REACHED", [])] == [0]


def test_change_speed_command_in_auto_takes_effect_at_once_and_fails_in_hold(gcs):
    g = gcs(speedup=5.0)
    g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
    upload_fleet(_one_robot(g.mock), {"r1": _square_mission(g.mock, side=60.0)}, timeout=5)
    assert g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 1.0, -1) == mav.MAV_RESULT_FAILED
    g.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, 1)
    g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, vs.AUTO) == mav.MAV_RESULT_ACCEPTED
    g.pump(10.0 / 5)
    assert _speed(g) == pytest.approx(1.5, abs=0.1)
    assert g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 2.5, -1) == mav.MAV_RESULT_ACCEPTED
    g.pump(4.0 / 5)
    assert _speed(g) > 2.2


def test_time_boot_ms_runs_at_the_speedup(gcs):
    g = gcs(speedup=20.0)
    g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
    g.pump(0.1)
    t0, b0 = time.monotonic(), g.got["GLOBAL_POSITION_INT"][-1].time_boot_ms
    g.pump(0.5)
    t1, b1 = time.monotonic(), g.got["GLOBAL_POSITION_INT"][-1].time_boot_ms
    assert (b1 - b0) / 1000.0 / (t1 - t0) == pytest.approx(20.0, rel=0.15)


def drive_fleet(field: str, fleet: str, vehicle_s: float, speedup: float, params=None):
    """Missions from the plan on one mock per robot (home at its first waypoint, heading along the first
    leg), uploaded at speedup 1, then at `speedup`: mission current 1, arm, AUTO to all; truth and
    position at 2 Hz, other streams at 0.2 Hz (the mocks share one Python process, so one core); the
    bench's figures per robot."""
    b = bench()
    p, missions, homes = b.fleet_missions(field, fleet)
    mocks = [MockRover(sysid=r.sysid, home=h[:3], heading_deg=h[3], vehicle=p.fleet.vehicle, speedup=1.0, **QUICK,
                       params=params, telemetry_hz=0.2).start() for r, h in zip(p.fleet.robots, homes)]
    try:
        robots = p.fleet.with_robots([Robot(r.name, r.sysid, m.gcs_connection) for r, m in zip(p.fleet.robots, mocks)])
        results = upload_fleet(robots, missions, timeout=10)
        assert [r.result for r in results] == ["verified"] * len(mocks), [r.error for r in results]
        for m in mocks:
            m.speedup = speedup
        recs = b.drive([m.gcs_connection for m in mocks], [m.sysid for m in mocks], vehicle_s, speedup, rate_hz=2.0,
                       log=lambda s: None)
        modes = [m.mode for m in mocks]
    finally:
        for m in mocks:
            m.stop()
    tracks = [b.PlanTrack(t) for t in p.robots]
    return p, [b.metrics(b.trace_of(r.__dict__, p), t) for r, t in zip(recs, tracks)], recs, modes


@pytest.mark.parametrize("phase", [0.0, 0.3, 0.6, 0.9])
def test_the_figures_follow_a_robot_that_backs_up_along_the_line_it_came_in_on(phase):
    """Forward 20 m, back 6 m along the same line, forward 30 m (the fleet backing up to reach the headland
    rounds): a trace sampled every metre, from any phase, is matched on each leg as driven (0 m off, arc
    length at most where a cusp leaves it ambiguous), not on the way in, from where it would never find the path again."""
    from missionkit.planner.clothoid import Piece
    from missionkit.planner.sampling import Leg, route_trajectory
    legs = [Leg("pass", (0.0, 0.0, 0.0), (Piece(0.0, 0.0, 20.0),)),
            Leg("transit", (20.0, 0.0, 0.0), (Piece(0.0, 0.0, 6.0, reverse=True), Piece(0.0, 0.0, 30.0)))]
    traj = route_trajectory(legs, 1.0, 2.0, 0.5)
    s = np.arange(phase, traj.s[-1], 1.0)
    d, matched, _ = bench().PlanTrack(traj).project(np.interp(s, traj.s, traj.x), np.interp(s, traj.s, traj.y))
    assert d.max() < 1e-6
    assert np.abs(matched - s).max() <= 1.5
    assert matched[-1] == pytest.approx(s[-1])


def test_each_robot_s_closest_approach_is_to_whichever_robot_comes_nearest_at_the_same_instant():
    """Two robots meeting head-on 2 m apart (closest at t = 5 s, though their paths come nearer at other
    times), one known only for part of the run, and a third standing 10 m beyond the first one's end."""
    b = bench()
    t = np.linspace(0.0, 10.0, 101)
    a = b.Trace(t, t.copy(), np.zeros_like(t), np.ones_like(t), None)
    late = (t >= 2.0) & (t <= 8.0)
    c = b.Trace(t[late], 10.0 - t[late], np.full(late.sum(), 2.0), np.ones(late.sum()), None)
    parked = b.Trace(t, np.full_like(t, 20.0), np.zeros_like(t), np.zeros_like(t), None)
    near = b.closest_approach([a, c, parked])
    assert near[0] == pytest.approx(2.0) and near[1] == pytest.approx(2.0)
    assert near[2] == pytest.approx(10.0)


def test_f5_leading_portion_drives_like_real_sitl():
    """The first 700 s of F5 for paper-n3 (three mocks at speedup 60): schedule lag and cross-track error
    within the range real ArduRover 4.7 SITL showed on the same missions (bench/drive.py with
    rover-tracking.parm: lag at 600 s 154-163 s; cross-track passes p95 0.053-0.054 m, turns p95
    0.22-0.31 m; median speed on the samples marked turn 0.97-0.98 m/s)."""
    _, figures, _, _ = drive_fleet("F5", "paper-n3", 700.0, 60.0, TRACKING)
    for f in figures:
        assert 130.0 < f["lag_600"] < 185.0, f
        assert 0.015 < f["xte_pass_p50"] and f["xte_pass_p95"] < 0.12, f
        assert f["xte_turn_p95"] < 0.6, f
        assert 0.85 < f["speed_turn_p50"] < 1.15, f
        assert 1.9 < f["speed_pass_p50"] < 2.05, f
    assert len({round(f["lag_600"], 1) for f in figures}) == 3


@pytest.mark.slow
def test_f5_whole_missions_reach_mission_complete_in_the_time_real_sitl_takes():
    """Part 1 of every robot's F5 mission (three mocks at speedup 60, about 90 s): "Mission Complete"
    after the planned time to its last waypoint x 1.168 (real SITL on the same missions, with
    rover-tracking.parm: 4243-5131 s for 3651-4366 s planned, x1.162-1.175, 4 to 28 DO_SET_REVERSE
    among them) within 3 %, then stopped
    in AUTO as Rover 4.7 stays."""
    p, figures, recs, modes = drive_fleet("F5", "paper-n3", 5600.0, 60.0, TRACKING)
    for f, r in zip(figures, recs):
        assert f["complete_s"] == pytest.approx(1.168 * f["plan_s"], rel=0.03), f
        assert f["xte_pass_p95"] < 0.12 and f["xte_turn_p95"] < 0.6, f
        assert "Mission Complete" in [e[3][1] for e in r.events if e[2] == "STATUSTEXT"]
    assert modes == [vs.AUTO] * 3


def test_set_reverse_drives_the_next_leg_backwards_after_a_stop_at_the_cusp_as_on_sitl():
    """bench/reverse.py on ArduRover 4.7 SITL (rover.parm, WP_RADIUS 3, PSC_POS_P 0.2, speed 2 m/s): forward to
    40 m, DO_SET_REVERSE 1, back to 25 m, DO_SET_REVERSE 0, forward to 60 m. Rover stopped 0.06 m past the cusp,
    reached 90 % of the reverse speed 3.24 s after the cusp, drove the 15 m back at a -1.99 m/s plateau in 9.14 s,
    the items reached reported as 1, 2, 4, 6, 7 and "Mission: 4 SetReverse" said."""
    drv = Driver(varied(RoverModel(), 0, 1), lambda n, d: {"WP_SPEED": 5.0, "WP_RADIUS": 3.0,
                                                         "PSC_POS_P": 0.2}.get(n, d), HOME, 0.0, seed="0:1")
    line = items_for([(20, 0), (40, 0), (25, 0), (60, 0)], speeds={0: 2.0})
    items = line[:3] + [(4, DO_SET_REVERSE, 0, 0, 1.0, 0.0), (5, *line[3][1:]),
                        (6, DO_SET_REVERSE, 0, 0, 0.0, 0.0), (7, *line[4][1:])]
    ev = Events()
    drv.start_auto(items, 1, 0.0, ev)
    t, rows, reached, texts = 0.0, [], {}, []
    while t < 120.0 and 7 not in reached:
        drv.step(DT, t, ev)
        t += DT
        rows.append((t, drv.state.north, drv.state.east, drv.state.speed))
        reached |= {e[1]: t for e in ev.items if e[0] == "reached"}
        texts += [e[2] for e in ev.items if e[0] == "text"]
        ev.items.clear()
    a = np.array(rows)
    assert sorted(reached) == [1, 2, 4, 6, 7]
    assert "Mission: 4 SetReverse" in texts and "Mission: 6 SetReverse" in texts
    backwards = a[(a[:, 0] > reached[4]) & (a[:, 0] < reached[6])]
    assert backwards[:, 1].max() == pytest.approx(40.0, abs=0.3)
    turned = backwards[backwards[:, 3] < -0.9 * 2.0, 0][0] - reached[4]
    assert turned == pytest.approx(3.24, rel=0.25)
    assert np.median(backwards[backwards[:, 3] < -1.5, 3]) == pytest.approx(-1.99, abs=0.05)
    assert reached[6] - reached[4] == pytest.approx(9.14, rel=0.1)
    assert np.abs(a[:, 2]).max() < 0.3
    assert a[-1, 1] == pytest.approx(60.0, abs=3.0)
