"""Bench: drive a field's missions on mock rovers and on real ArduRover SITL, and compare how they drive.

Same missions (`missionkit export`), same homes (each robot's first waypoint, heading along its first
leg), same parameters (none, or a .parm file sent with PARAM_SET), same commands to every vehicle at
once (mission current 1, arm, AUTO). Truth positions (SIMSTATE on real SITL, the model's truth on the
mock) are compared with the plan: speed on passes and in turns, time per turn, cross-track error
against the planned curve (p50/p95/max on passes and in turns), lag behind the plan's schedule and
time to complete, and how close each robot comes to another.

Run: python bench/drive.py --field F5 --fleet paper-n3 [--binary PATH | env ARDUROVER] [--speedup N]
     [--duration S] [--params FILE|none ...] [--save DIR] [--load DIR]
Without a binary it prints the mock only and says why.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missionkit.drive.progress import locate, path_index  # noqa: E402
from missionkit.errors import InputError  # noqa: E402
from missionkit.field import load_field  # noqa: E402
from missionkit.fleet import Robot, load_fleet  # noqa: E402
from missionkit.link.fleet import upload_fleet  # noqa: E402
from missionkit.link.upload import load_params  # noqa: E402
from missionkit.mission.items import build_missions  # noqa: E402
from missionkit.planner.plan import FleetPlan, plan  # noqa: E402
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory  # noqa: E402
from sitl import launch_sitl  # noqa: E402

PASS, TURN = SEGMENT_KINDS.index("pass"), SEGMENT_KINDS.index("turn")
LAG_AT_S = (300.0, 600.0, 1200.0, 2400.0)
MOVING_M_S = 0.2


# --- planning -----------------------------------------------------------------------------------------

def until_sample(traj: Trajectory, k: int) -> Trajectory:
    """The trajectory up to and including sample k."""
    return dataclasses.replace(traj, **{f.name: getattr(traj, f.name)[:k + 1] for f in dataclasses.fields(traj)
                                        if isinstance(getattr(traj, f.name), np.ndarray)})


def fleet_missions(field_spec: str, fleet_spec: str):
    """(plan, {robot: items}, [(lat, lon, alt, heading_deg)]) for part 1 of every robot's mission;
    the plan's robot trajectories end where part 1 ends, so that it is what they are compared with."""
    p = plan(load_field(field_spec), load_fleet(fleet_spec))
    built = build_missions(p)
    missions = {rm.robot: list(rm.missions[0].items) for rm in built}
    ends = {rm.robot: int(rm.waypoints.sample[rm.missions[0].meta["last_waypoint"]]) for rm in built}
    p = dataclasses.replace(p, robots=tuple(until_sample(t, ends[t.name]) for t in p.robots))
    homes = []
    for r in p.fleet.robots:
        nav = [i for i in missions[r.name] if i.command == 16][1:]
        homes.append(home_of(nav[0].x, nav[0].y, nav[1].x, nav[1].y))
    return p, missions, homes


def home_of(lat0: int, lon0: int, lat1: int, lon1: int) -> tuple[float, float, float, float]:
    """Home at the first waypoint, heading (deg clockwise from north) along the first leg."""
    la0, lo0, la1, lo1 = lat0 / 1e7, lon0 / 1e7, lat1 / 1e7, lon1 / 1e7
    hdg = math.degrees(math.atan2((lo1 - lo0) * math.cos(math.radians(la0)), la1 - la0)) % 360
    return la0, lo0, 250.0, hdg


# --- recording over MAVLink ---------------------------------------------------------------------------

@dataclass
class Record:
    """What one vehicle sent while driving; times are the vehicle's own (time_boot_ms)."""

    sysid: int
    gpi: list = field(default_factory=list)      # (wall, boot_ms, lat, lon, vx, vy, hdg)
    sim: list = field(default_factory=list)      # SIMSTATE (wall, boot_ms of last GPI, lat, lon, yaw)
    sim2: list = field(default_factory=list)     # SIM_STATE (wall, boot_ms of last GPI, lat, lon, vn, ve)
    events: list = field(default_factory=list)   # (wall, boot_ms, kind, value)
    auto_boot_ms: int | None = None
    complete_boot_ms: int | None = None


def _interval(conn, sysid: int, msgid: int, hz: float) -> None:
    conn.mav.command_long_send(sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, 1e6 / hz, 0, 0, 0, 0, 0)


def drive(connections: list[str], sysids: list[int], duration_s: float, speedup: float, rate_hz: float = 10.0,
          ready_timeout_s: float = 300.0, log=print) -> list[Record]:
    """Wait for each vehicle's GPS fix and EKF position, then to all at once: mission current 1, arm,
    AUTO; record until every vehicle says "Mission Complete" or duration_s of vehicle time passed."""
    conns = [mavutil.mavlink_connection(c, source_system=255, source_component=190) for c in connections]
    recs = [Record(s) for s in sysids]
    last_ms = [0] * len(conns)
    ekf_ok = [False] * len(conns)
    fix_ok = [False] * len(conns)
    mode: list = [None] * len(conns)
    for c, s in zip(conns, sysids):
        for msgid in (mav.MAVLINK_MSG_ID_SIMSTATE, mav.MAVLINK_MSG_ID_SIM_STATE,
                      mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT):
            _interval(c, s, msgid, rate_hz)
    next_hb = [0.0]

    def pump(i: int) -> None:
        r, c = recs[i], conns[i]
        while (msg := c.recv_msg()) is not None:
            if msg.get_srcSystem() != sysids[i] or msg.get_srcComponent() != 1:
                continue
            t, w = msg.get_type(), time.monotonic()
            if t == "GLOBAL_POSITION_INT":
                last_ms[i] = msg.time_boot_ms
                r.gpi.append((w, msg.time_boot_ms, msg.lat, msg.lon, msg.vx, msg.vy, msg.hdg))
            elif t == "SIMSTATE":
                r.sim.append((w, last_ms[i], msg.lat, msg.lng, msg.yaw))
            elif t == "SIM_STATE":
                r.sim2.append((w, last_ms[i], msg.lat, msg.lon, msg.vn, msg.ve))
            elif t == "EKF_STATUS_REPORT":
                ekf_ok[i] = bool(msg.flags & 16) and not msg.flags & 1024
            elif t == "GPS_RAW_INT":
                fix_ok[i] = msg.fix_type >= 3
            elif t == "HEARTBEAT":
                now_mode = [msg.custom_mode, msg.base_mode & 128]
                if mode[i] != now_mode:
                    r.events.append((w, last_ms[i], "MODE", now_mode))
                mode[i] = now_mode
            elif t == "STATUSTEXT":
                r.events.append((w, last_ms[i], "STATUSTEXT", [msg.severity, msg.text]))
                if "Mission Complete" in msg.text and r.complete_boot_ms is None:
                    r.complete_boot_ms = last_ms[i]
            elif t == "MISSION_ITEM_REACHED":
                r.events.append((w, last_ms[i], "REACHED", msg.seq))
            elif t == "MISSION_CURRENT":
                if not r.events or r.events[-1][2] != "CURRENT" or r.events[-1][3] != msg.seq:
                    r.events.append((w, last_ms[i], "CURRENT", msg.seq))
            elif t == "COMMAND_ACK":
                r.events.append((w, last_ms[i], "ACK", [msg.command, msg.result]))

    def beat() -> None:
        if time.monotonic() >= next_hb[0]:
            next_hb[0] = time.monotonic() + 1.0
            for c in conns:
                c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    deadline = time.monotonic() + ready_timeout_s
    try:
        while not (all(ekf_ok) and all(fix_ok)):
            if time.monotonic() > deadline:
                raise RuntimeError(f"vehicles not ready within {ready_timeout_s:.0f} s (EKF {ekf_ok}, fix {fix_ok})")
            beat()
            for i in range(len(conns)):
                pump(i)
            time.sleep(0.005)
        for c, s in zip(conns, sysids):
            c.mav.command_long_send(s, 1, mav.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 1, 0, 0, 0, 0, 0, 0)
            c.mav.command_long_send(s, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            c.mav.command_long_send(s, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0)
        for i in range(len(conns)):
            recs[i].auto_boot_ms = last_ms[i]
        start = last_log = time.monotonic()
        while time.monotonic() - start < duration_s / speedup + 5.0:
            beat()
            for i in range(len(conns)):
                pump(i)
            if all(r.complete_boot_ms is not None for r in recs):
                break
            if all(last_ms[i] - (recs[i].auto_boot_ms or 0) > duration_s * 1000 for i in range(len(conns))):
                break
            if time.monotonic() - last_log > 30:
                last_log = time.monotonic()
                log(f"  t={(last_ms[0] - (recs[0].auto_boot_ms or 0)) / 1000:.0f} s vehicle time")
            time.sleep(0.002)
        end = time.monotonic() + 3.0 / speedup + 0.5
        while time.monotonic() < end:
            for i in range(len(conns)):
                pump(i)
            time.sleep(0.005)
    finally:
        for c in conns:
            c.close()
    return recs


# --- real SITL ----------------------------------------------------------------------------------------

def run_real(binary: str | None, p: FleetPlan, missions: dict, homes: list, params: dict | None, speedup: float,
             duration_s: float, first_instance: int, defaults: str | None, log=print) -> list[Record]:
    """The missions on real SITL instances started with sitl.launch_sitl (sysids 1..n, instances
    first_instance.., homes as given), at `speedup`."""
    fleet_sitl = launch_sitl.launch(len(homes), binary=binary, defaults=defaults, homes=homes,
                                    first_instance=first_instance, speedup=speedup, until="booted")
    try:
        conns = [inst.connection for inst in fleet_sitl.instances]
        fleet = p.fleet.with_robots([Robot(r.name, r.sysid, c) for r, c in zip(p.fleet.robots, conns)])
        results = upload_fleet(fleet, missions, timeout=30, params=params)
        bad = [f"{r.robot}: {r.error}" for r in results if r.result != "verified"]
        if bad:
            raise RuntimeError("upload failed: " + "; ".join(bad))
        return drive(conns, [r.sysid for r in p.fleet.robots], duration_s, speedup, log=log)
    finally:
        fleet_sitl.stop()


def run_mock(p: FleetPlan, missions: dict, homes: list, params: dict | None, speedup: float, duration_s: float,
             seed: int, rate_hz: float = 5.0, log=print) -> list[Record]:
    """The same on MockRovers on free loopback ports: booted and uploaded at speedup 1 (their mission
    timers would otherwise run `speedup` times faster than the uploader), then driven at `speedup`.
    They share this process (one core), so truth is recorded at `rate_hz` and other streams at 0.2 Hz."""
    from sitl.mock import MockRover
    mocks = []
    try:
        for r, home in zip(p.fleet.robots, homes):
            mocks.append(MockRover("tcp:127.0.0.1:0", sysid=r.sysid, home=home[:3], heading_deg=home[3],
                                   vehicle=p.fleet.vehicle, seed=seed, telemetry_hz=0.2).start())
        fleet = p.fleet.with_robots([Robot(r.name, r.sysid, m.gcs_connection) for r, m in zip(p.fleet.robots, mocks)])
        results = upload_fleet(fleet, missions, timeout=30, params=params)
        bad = [f"{r.robot}: {r.error}" for r in results if r.result != "verified"]
        if bad:
            raise RuntimeError("upload failed: " + "; ".join(bad))
        for m in mocks:
            m.speedup = speedup
        return drive([m.gcs_connection for m in mocks], [r.sysid for r in p.fleet.robots], duration_s, speedup,
                     rate_hz=rate_hz, log=log)
    finally:
        for m in mocks:
            m.stop()


def simulate(p: FleetPlan, missions: dict, homes: list, params: dict | None, duration_s: float, seed: int,
             dt: float = 0.02, sample_s: float = 0.1, **response: float) -> list[Trace]:
    """The mock's driving without MAVLink (same vehicle model and navigation), for quick calibration."""
    from sitl.navigation import Driver, Events
    from sitl.params import ROVER_DEFAULTS
    from sitl.rover_model import RoverModel, varied
    values = {n: v for n, v, _ in ROVER_DEFAULTS} | (params or {})
    out = []
    for r, home in zip(p.fleet.robots, homes):
        model = varied(RoverModel.from_vehicle(p.fleet.vehicle, **response), seed, r.sysid)
        home_e7 = (round(home[0] * 1e7), round(home[1] * 1e7))
        drv = Driver(model, lambda n, d: values.get(n, d), home_e7, home[3], seed=f"{seed}:{r.sysid}")
        items = [(i.seq, i.command, i.x, i.y, i.param1, i.param2) for i in missions[r.name] if i.seq > 0]
        ev = Events()
        drv.start_auto(items, 1, 0.0, ev)
        rows, now, done, every = [], 0.0, None, max(1, round(sample_s / dt))
        n = 0
        while now < duration_s and done is None:
            drv.step(dt, now, ev)
            now += dt
            n += 1
            if n % every == 0:
                lat, lon = drv.latlon_e7()
                rows.append((now, lat, lon, abs(drv.state.speed)))
            if ev.items and any(e[0] == "complete" for e in ev.items):
                done = now
            ev.items.clear()
        a = np.asarray(rows)
        x, y = p.field.to_metric(a[:, 2] / 1e7, a[:, 1] / 1e7)
        out.append(Trace(a[:, 0], np.asarray(x), np.asarray(y), a[:, 3], done))
    return out


# --- analysis -----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Trace:
    """A truth trace: vehicle seconds since AUTO, metric x/y (the plan's CRS), speed (m/s)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    speed: np.ndarray
    complete_s: float | None


def trace_of(rec: dict, p: FleetPlan) -> Trace:
    """Truth from a record: SIMSTATE positions (lat/lon·1e7 as integers; SIM_STATE's float32 lat/lon
    are only good to ~0.3 m) with SIM_STATE's velocities, timed by the vehicle clock (wall arrival
    times mapped through GLOBAL_POSITION_INT's time_boot_ms)."""
    gpi = np.asarray(rec["gpi"], dtype=float)
    sim = np.asarray(rec["sim"], dtype=float)
    sim2 = np.asarray(rec["sim2"], dtype=float)
    boot = np.interp(sim[:, 0], gpi[:, 0], gpi[:, 1]) / 1000.0
    t = boot - rec["auto_boot_ms"] / 1000.0
    keep = t >= 0
    x, y = p.field.to_metric(sim[keep, 3] / 1e7, sim[keep, 2] / 1e7)
    vn = np.interp(sim[keep, 0], sim2[:, 0], sim2[:, 4])
    ve = np.interp(sim[keep, 0], sim2[:, 0], sim2[:, 5])
    done = rec.get("complete_boot_ms")
    return Trace(t[keep], np.asarray(x), np.asarray(y), np.hypot(vn, ve),
                 None if done is None else (done - rec["auto_boot_ms"]) / 1000.0)


class PlanTrack:
    """A robot's planned curve as legs, for projecting truth points onto it."""

    def __init__(self, traj: Trajectory) -> None:
        self.ax, self.ay = traj.x[:-1], traj.y[:-1]
        self.dx, self.dy = np.diff(traj.x), np.diff(traj.y)
        self.len = np.hypot(self.dx, self.dy)
        self.s0 = traj.s[:-1]
        self.kind = traj.segment[:-1]
        self.t_plan, self.s_plan = traj.t - traj.t[0], traj.s
        self.duration = traj.duration_s
        turn_start = np.r_[True, self.kind[1:] != self.kind[:-1]] & (self.kind == TURN)
        self.turn_id = np.where(self.kind == TURN, np.cumsum(turn_start), 0)
        self.index = path_index(traj)

    def project(self, x: np.ndarray, y: np.ndarray, back_m: float = 3.0, ahead_m: float = 4.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance to the curve, arc length of the foot, leg index) for every point of a trace in
        driving order, matched as `drive` matches a robot (`locate`): within [s - back_m, s + ahead_m]
        of the furthest match, so turns that share the headland are not confused, never past a cusp
        the robot has not reached nor back before one it has (a robot backing up along the line it
        came in on is matched on the reverse leg, not on the way in)."""
        best_d, best_s = np.zeros(len(x)), np.zeros(len(x))
        best_leg = np.zeros(len(x), dtype=int)
        previous = None
        for i in range(len(x)):
            previous = locate(self.index, float(x[i]), float(y[i]), previous, ahead_m, back_m)
            best_d[i], best_s[i], best_leg[i] = abs(previous.cross_track_m), previous.s, previous.leg
        return best_d, best_s, best_leg


def metrics(tr: Trace, track: PlanTrack) -> dict:
    """The comparison figures for one robot's trace, up to "Mission Complete" (the rover stops after)."""
    if tr.complete_s is not None:
        keep = tr.t <= tr.complete_s
        tr = Trace(tr.t[keep], tr.x[keep], tr.y[keep], tr.speed[keep], tr.complete_s)
    d, s, leg = track.project(tr.x, tr.y)
    kind = track.kind[leg]
    moving = tr.speed > MOVING_M_S
    out: dict = {}
    for name, k in (("pass", PASS), ("turn", TURN)):
        sel = (kind == k) & moving
        out[f"speed_{name}_p50"] = float(np.median(tr.speed[sel])) if sel.any() else math.nan
        out[f"xte_{name}_p50"] = float(np.percentile(d[sel], 50)) if sel.any() else math.nan
        out[f"xte_{name}_p95"] = float(np.percentile(d[sel], 95)) if sel.any() else math.nan
        out[f"xte_{name}_max"] = float(d[sel].max()) if sel.any() else math.nan
    tid = track.turn_id[leg]
    durations = []
    for k in np.unique(tid[tid > 0]):
        ts = tr.t[tid == k]
        if len(ts) > 2:
            durations.append(float(ts[-1] - ts[0]))
    plan_turn = []
    for k in np.unique(track.turn_id[track.turn_id > 0]):
        legs = np.flatnonzero(track.turn_id == k)
        plan_turn.append(float(track.t_plan[legs[-1] + 1] - track.t_plan[legs[0]]))
    out["turn_time_p50"] = statistics.median(durations) if durations else math.nan
    out["plan_turn_time_p50"] = statistics.median(plan_turn) if plan_turn else math.nan
    s_mono = np.maximum.accumulate(s)
    for T in LAG_AT_S:
        if tr.t[-1] >= T:
            sT = float(np.interp(T, tr.t, s_mono))
            out[f"lag_{T:.0f}"] = T - float(np.interp(sT, track.s_plan, track.t_plan))
        else:
            out[f"lag_{T:.0f}"] = math.nan
    out["complete_s"] = tr.complete_s if tr.complete_s is not None else math.nan
    out["plan_s"] = track.duration
    moving_t = tr.t[np.flatnonzero(moving)[0]] if moving.any() else math.nan
    out["start_s"] = float(moving_t)
    return out


def closest_approach(traces: list[Trace]) -> list[float]:
    """Each robot's closest approach (m) to any other at the same instant (seconds since AUTO, which
    every vehicle got in one burst), the others' truth interpolated at its own samples; a robot that
    has stopped after "Mission Complete" still counts where it stands."""
    out = []
    for i, a in enumerate(traces):
        best = math.inf
        for j, b in enumerate(traces):
            at = (a.t >= b.t[0]) & (a.t <= b.t[-1])
            if j != i and at.any():
                gap = np.hypot(a.x[at] - np.interp(a.t[at], b.t, b.x), a.y[at] - np.interp(a.t[at], b.t, b.y))
                best = min(best, float(gap.min()))
        out.append(best)
    return out


ROWS = (("speed_pass_p50", "median speed on passes (m/s)"), ("speed_turn_p50", "median speed in turns (m/s)"),
        ("turn_time_p50", "median time per turn (s)"), ("plan_turn_time_p50", "  planned time per turn (s)"),
        ("xte_pass_p50", "cross-track passes p50 (m)"), ("xte_pass_p95", "cross-track passes p95 (m)"),
        ("xte_pass_max", "cross-track passes max (m)"), ("xte_turn_p50", "cross-track turns p50 (m)"),
        ("xte_turn_p95", "cross-track turns p95 (m)"), ("xte_turn_max", "cross-track turns max (m)"),
        *((f"lag_{T:.0f}", f"behind plan after {T:.0f} s (s)") for T in LAG_AT_S),
        ("complete_s", "time to Mission Complete (s)"), ("plan_s", "  planned duration (s)"),
        ("start_s", "first motion after AUTO (s)"), ("closest_m", "closest approach to another robot (m)"))


def table(columns: dict[str, list[dict]], robots: list[str]) -> str:
    """Rows of figures, one column per (run, robot)."""
    heads = [f"{name}:{r}" for name in columns for r in robots]
    lines = [f"{'':34s}" + "".join(f"{h:>14s}" for h in heads)]
    for key, label in ROWS:
        vals = [m[key] for ms in columns.values() for m in ms]
        lines.append(f"{label:34s}" + "".join(f"{v:14.3f}" for v in vals))
    return "\n".join(lines)


def records_from(path: Path) -> list[dict]:
    return json.loads(path.read_text())["records"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--field", default="F5")
    ap.add_argument("--fleet", default="paper-n3")
    ap.add_argument("--binary", default=None, help="ardurover SITL binary (else ARDUROVER, else PATH)")
    ap.add_argument("--defaults", default=None,
                    help="SITL defaults files, comma-separated (default: ARDUROVER_DEFAULTS, else rover.parm beside "
                         "the binary)")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--mock-speedup", type=float, default=30.0)
    ap.add_argument("--duration", type=float, default=7200.0, help="vehicle seconds at most")
    ap.add_argument("--params", action="append", default=None,
                    help="parameter file sent with PARAM_SET before driving, or 'none' (repeatable; default both "
                         "missions/params/rover-tracking.parm and none)")
    ap.add_argument("--first-instance", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", default=None, help="directory to save the records in")
    ap.add_argument("--load", default=None, help="directory of saved real-SITL records to compare with")
    ap.add_argument("--no-mock", action="store_true")
    a = ap.parse_args(argv)
    try:
        p, missions, homes = fleet_missions(a.field, a.fleet)
        sets = a.params or [str(ROOT / "missions/params/rover-tracking.parm"), "none"]
        param_sets = {(Path(s).stem if s != "none" else "none"): (None if s == "none" else load_params(s))
                      for s in sets}
    except InputError as e:
        print(f"drive: {e}", file=sys.stderr)
        return 2
    try:
        binary = str(launch_sitl.find_binary(a.binary, a.defaults).path)
    except launch_sitl.SitlNotFound as e:
        binary = None
        if a.load is None:
            print(f"real SITL not run: {e}; mock only", flush=True)
    robots = [r.name for r in p.fleet.robots]
    tracks = [PlanTrack(t) for t in p.robots]
    columns: dict[str, list[dict]] = {}
    for label, params in param_sets.items():
        runs: dict[str, list[dict]] = {}
        if not a.no_mock:
            t0 = time.monotonic()
            recs = run_mock(p, missions, homes, params, a.mock_speedup, a.duration, a.seed, log=print)
            print(f"mock ({label}) drove in {time.monotonic() - t0:.0f} s wall", flush=True)
            runs["mock"] = [r.__dict__ for r in recs]
        if a.load:
            src = Path(a.load) / f"real-{Path(a.field).stem}-{Path(a.fleet).stem}-{label}.json"
            if src.exists():
                runs["real"] = records_from(src)
            else:
                print(f"no saved real run {src}", flush=True)
        elif binary:
            t0 = time.monotonic()
            recs = run_real(binary, p, missions, homes, params, a.speedup, a.duration, a.first_instance,
                            a.defaults, log=print)
            print(f"real ({label}) drove in {time.monotonic() - t0:.0f} s wall", flush=True)
            runs["real"] = [r.__dict__ for r in recs]
        for kind, recs in runs.items():
            if a.save:
                Path(a.save).mkdir(parents=True, exist_ok=True)
                Path(a.save, f"{kind}-{Path(a.field).stem}-{Path(a.fleet).stem}-{label}.json").write_text(
                    json.dumps({"meta": {"speedup": a.speedup if kind == "real" else a.mock_speedup,
                                         "params": label}, "records": recs}))
            traces = [trace_of(r, p) for r in recs]
            columns[f"{kind}/{label}"] = [metrics(t, tr) | {"closest_m": c}
                                          for t, tr, c in zip(traces, tracks, closest_approach(traces))]
    print(table(columns, robots))
    return 0


if __name__ == "__main__":
    sys.exit(main())
