"""Bench: drive a fleet in formation on real ArduRover SITL in GUIDED, fed targets from the plan at one fleet clock.

Every robot starts at its first planned point. At each step (10 Hz vehicle time) the fleet clock T
(`missionkit.drive.clock`) advances, never more than `max_lead_s` ahead of the slowest robot, and every
robot gets SET_POSITION_TARGET_GLOBAL_INT:
  posvel  its plan position at T and the plan's tangent × the clock's commanded speed (acc/yaw ignored)
  pos     its plan position at T only
  vel     velocity only, from `missionkit.drive.guidance` (curvature feed-forward, or pure pursuit with
          --heading-p 0) at the commanded speed, rotated from grid to true north
Truth (SIMSTATE) is recorded and reported: formation error |neighbour distance − spacing|, min separation,
cross-track on passes/turns, and how far the fleet clock fell behind plan time.

Rover 4.7 uses the velocity of a target only when its position is ignored (then it steers to the
velocity's heading at its length, capped at WP_SPEED, and needs acc ignored); with a position it drives to
that location alone and reports the target's type_mask as position-only.

Run: python bench/guided.py --mode vel [--binary PATH | env ARDUROVER] [--speedup 2] [--duration 300]
     [--rate HZ] [--params F1,F2] [--no-ff-ground-speed] [--heading-p P --lead-s S ...] [--save FILE | --load FILE]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missionkit.drive.clock import ClockLimits, start, step  # noqa: E402
from missionkit.drive.guidance import Guidance, point_at, velocity_target  # noqa: E402
from missionkit.drive.progress import locate, path_index, s_at_time  # noqa: E402
from missionkit.field import load_field  # noqa: E402
from missionkit.fleet import load_fleet  # noqa: E402
from missionkit.link.upload import load_params  # noqa: E402
from missionkit.planner.plan import plan  # noqa: E402
from sitl import launch_sitl  # noqa: E402

IGNORE_POS = 0b111
IGNORE_VEL = 0b111000
IGNORE_ACC = 0b111000000
IGNORE_YAW = 0b10000000000
IGNORE_YAW_RATE = 0b100000000000
MASKS = {
    "posvel": IGNORE_ACC | IGNORE_YAW | IGNORE_YAW_RATE,
    "pos": IGNORE_VEL | IGNORE_ACC | IGNORE_YAW | IGNORE_YAW_RATE,
    "vel": IGNORE_POS | IGNORE_ACC | IGNORE_YAW | IGNORE_YAW_RATE,
}
GUIDED = 15
REPORTED_PARAMS = ("ATC_STR_ANG_P", "ATC_STR_ACC_MAX", "ATC_STR_RAT_MAX", "ATC_STR_RAT_P", "ATC_STR_RAT_I",
                   "ATC_STR_RAT_FF", "ATC_TURN_MAX_G", "ATC_SPEED_P", "ATC_SPEED_I", "ATC_ACCEL_MAX",
                   "CRUISE_SPEED", "CRUISE_THROTTLE", "WP_SPEED")
WINDOW_M = 6.0


def homes_of(p) -> list[tuple[float, float, float, float]]:
    """Each robot's first planned point and the heading of its first leg (deg clockwise from north)."""
    out = []
    for r in p.robots:
        lon, lat = p.field.to_wgs84(r.x[0], r.y[0])
        k = int(np.argmax(np.hypot(r.x - r.x[0], r.y - r.y[0]) > 0.5))
        hdg = math.degrees(math.atan2(r.x[k] - r.x[0], r.y[k] - r.y[0])) % 360
        out.append((float(lat), float(lon), 250.0, hdg))
    return out


def true_north_rotation(field, x: float, y: float) -> tuple[float, float]:
    """(cos, sin) of grid north's bearing from true north (clockwise) at (x, y): turns plan-frame velocities
    into east and north (Lambert 93 grid north is ~0.3 deg off true north on the F5 field)."""
    lon0, lat0 = field.to_wgs84(x, y)
    lon1, lat1 = field.to_wgs84(x, y + 100.0)
    de = (float(lon1) - float(lon0)) * math.cos(math.radians(float(lat0))) * 111_320.0
    dn = (float(lat1) - float(lat0)) * 110_574.0
    g = math.atan2(de, dn)
    return math.cos(g), math.sin(g)


def run(a) -> dict:
    p = plan(load_field(a.field), load_fleet(a.fleet))
    paths = [path_index(r) for r in p.robots]
    homes = homes_of(p)
    n = len(paths)
    sysids = [r.sysid for r in p.fleet.robots]
    vmax = p.fleet.vehicle.max_speed_m_s
    limits = ClockLimits((vmax,) * n, (p.fleet.vehicle.max_accel_m_s2,) * n, gain_1_s=a.gain, max_lead_s=a.lead)
    params: dict = {}
    for f in (a.params.split(",") if a.params else []):
        params.update(load_params(f))
    guidance = Guidance(lookahead_m=a.lookahead, lookahead_s=a.lookahead_s, heading_p=a.heading_p,
                        lead_s=a.lead_s, curve_m=a.curve_m)
    cg, sg = true_north_rotation(p.field, float(paths[0].x[0]), float(paths[0].y[0]))
    fleet = launch_sitl.launch(n, binary=a.binary, homes=homes, first_instance=a.first_instance,
                               speedup=a.speedup, until="ready", timeout_s=300)
    log: dict = {"mode": a.mode, "rate_hz": a.rate, "mask": MASKS[a.mode], "speedup": a.speedup,
                 "guidance": vars(guidance), "params": params,
                 "ff_ground_speed": a.ff_ground_speed, "gain": a.gain, "lead": a.lead,
                 "truth": [[] for _ in range(n)],
                 "ekf": [[] for _ in range(n)], "clock": [], "events": [[] for _ in range(n)],
                 "targets_reported": [[] for _ in range(n)], "params_read": [{} for _ in range(n)]}
    conns = []
    try:
        conns = [mavutil.mavlink_connection(c, source_system=255, source_component=190) for c in fleet.connections]
        for c, s in zip(conns, sysids):
            c.wait_heartbeat(timeout=10)
            for msgid, hz in ((mav.MAVLINK_MSG_ID_SIMSTATE, 10), (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10),
                              (mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, 2)):
                c.mav.command_long_send(s, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msgid, 1e6 / hz, 0, 0, 0, 0, 0)
            for name, value in params.items():
                c.mav.param_set_send(s, 1, name.encode(), float(value), mav.MAV_PARAM_TYPE_REAL32)
            for name in REPORTED_PARAMS:
                c.mav.param_request_read_send(s, 1, name.encode(), -1)
        pos = [None] * n
        ground = [0.0] * n
        boot = [0] * n

        def pump() -> None:
            w = time.monotonic()
            for i, c in enumerate(conns):
                while (m := c.recv_msg()) is not None:
                    if m.get_srcSystem() != sysids[i] or m.get_srcComponent() != 1:
                        continue
                    t = m.get_type()
                    if t == "GLOBAL_POSITION_INT":
                        boot[i] = m.time_boot_ms
                        pos[i] = (m.lat / 1e7, m.lon / 1e7)
                        ground[i] = math.hypot(m.vx, m.vy) / 100.0
                        log["ekf"][i].append((w, m.time_boot_ms, m.lat, m.lon))
                    elif t == "SIMSTATE":
                        log["truth"][i].append((w, boot[i], m.lat, m.lng))
                    elif t == "PARAM_VALUE":
                        log["params_read"][i][m.param_id] = m.param_value
                    elif t == "POSITION_TARGET_GLOBAL_INT":
                        log["targets_reported"][i].append((w, m.type_mask, m.lat_int, m.lon_int, m.vx, m.vy))
                    elif t in ("STATUSTEXT", "COMMAND_ACK", "HEARTBEAT"):
                        ev = (m.text if t == "STATUSTEXT" else [m.command, m.result] if t == "COMMAND_ACK"
                              else [m.custom_mode, m.base_mode & 128])
                        if t != "HEARTBEAT" or not log["events"][i] or log["events"][i][-1][2] != ev:
                            log["events"][i].append((w, boot[i], ev))

        t_end = time.monotonic() + 5
        while time.monotonic() < t_end:
            pump()
            time.sleep(0.01)
        for c, s in zip(conns, sysids):
            c.mav.command_long_send(s, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)
            c.mav.command_long_send(s, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        t_end = time.monotonic() + 2
        while time.monotonic() < t_end:
            pump()
            time.sleep(0.01)

        def progress(prev):
            out = []
            for i in range(n):
                lat, lon = pos[i]
                x, y = p.field.to_metric(lon, lat)
                out.append(locate(paths[i], float(x), float(y), prev[i] if prev else None, WINDOW_M))
            return out

        prog = progress(None)
        state = start(prog)
        dt = 1.0 / a.rate
        w0 = time.monotonic()
        next_w, next_hb = w0, 0.0
        steps = 0
        while True:
            now = time.monotonic()
            vehicle_s = (now - w0) * a.speedup
            if vehicle_s > a.duration:
                break
            if now >= next_hb:
                next_hb = now + 1.0
                for c in conns:
                    c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            pump()
            if now < next_w:
                time.sleep(min(0.002, next_w - now))
                continue
            next_w += dt / a.speedup
            prog = progress(prog)
            state_t = state.t
            state, cmds = step(state, prog, dt, limits, paths)
            log["clock"].append((now, state_t, [pr.t for pr in prog], [cm.speed_m_s for cm in cmds]))
            for i, (c, s) in enumerate(zip(conns, sysids)):
                v = cmds[i].speed_m_s
                if a.mode == "vel":
                    lat, lon = pos[i]
                    x, y = p.field.to_metric(lon, lat)
                    vx, vy = velocity_target(paths[i], prog[i], float(x), float(y), v, guidance,
                                             ground[i] if a.ff_ground_speed else None)
                    ve, vn = vx * cg + vy * sg, vy * cg - vx * sg
                    tlat = tlon = 0
                else:
                    sx, sy, ux, uy = point_at(paths[i], s_at_time(paths[i], state.t))
                    ve, vn = v * ux, v * uy
                    lon, lat = p.field.to_wgs84(sx, sy)
                    tlat, tlon = round(float(lat) * 1e7), round(float(lon) * 1e7)
                c.mav.set_position_target_global_int_send(
                    0, s, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MASKS[a.mode], tlat, tlon, 0.0,
                    vn, ve, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            steps += 1
            if steps % int(30 / dt) == 0:
                print(f"  vehicle {vehicle_s:.0f} s, clock T {state.t:.1f}, tau {[round(pr.t, 1) for pr in prog]}, "
                      f"xte {[round(pr.cross_track_m, 2) for pr in prog]}", flush=True)
        log["w0"] = w0
        log["plan"] = {"field": a.field, "fleet": a.fleet}
    finally:
        for c in conns:
            c.close()
        fleet.stop()
    return log


def analyse(log: dict) -> dict:
    """Formation, separation, cross-track and clock figures from a recorded run (truth = SIMSTATE)."""
    fleet = load_fleet(log["plan"]["fleet"])
    p = plan(load_field(log["plan"]["field"]), fleet)
    paths = [path_index(r) for r in p.robots]
    spacing = p.fleet.vehicle.working_width_m
    n = len(paths)
    sp = log["speedup"]
    w0 = log["w0"]
    tr = [np.asarray(t, dtype=float) for t in log["truth"]]
    w_lo = max(w0, *(t[0, 0] for t in tr))
    w_hi = min(t[-1, 0] for t in tr)
    grid = np.arange(w_lo, w_hi, 0.2 / sp)
    xy = []
    for t in tr:
        x, y = p.field.to_metric(t[:, 3] / 1e7, t[:, 2] / 1e7)
        xy.append((np.interp(grid, t[:, 0], x), np.interp(grid, t[:, 0], y)))
    out: dict = {"mode": log["mode"], "rate_hz": log.get("rate_hz", 10.0), "mask": log["mask"],
                 "vehicle_s": float((grid[-1] - w0) * sp)}
    form = []
    for i in range(n - 1):
        d = np.hypot(xy[i][0] - xy[i + 1][0], xy[i][1] - xy[i + 1][1])
        form.append(np.abs(d - spacing))
    fe = np.concatenate(form)
    plan_t = np.interp(grid, [c[0] for c in log["clock"]], [c[1] for c in log["clock"]])
    pxy = [(np.interp(plan_t, r.t, r.x), np.interp(plan_t, r.t, r.y)) for r in p.robots]
    pe = np.concatenate([np.abs(np.hypot(pxy[i][0] - pxy[i + 1][0], pxy[i][1] - pxy[i + 1][1]) - spacing)
                         for i in range(n - 1)])
    out["plan_formation_err_p95"] = float(np.percentile(pe, 95))
    out["plan_formation_err_max"] = float(pe.max())
    rel = np.concatenate([np.abs(np.hypot(xy[i][0] - xy[i + 1][0], xy[i][1] - xy[i + 1][1])
                                 - np.hypot(pxy[i][0] - pxy[i + 1][0], pxy[i][1] - pxy[i + 1][1]))
                          for i in range(n - 1)])
    out["err_vs_plan_distance_p95"] = float(np.percentile(rel, 95))
    out["err_vs_plan_distance_max"] = float(rel.max())
    pos_err = np.concatenate([np.hypot(xy[i][0] - pxy[i][0], xy[i][1] - pxy[i][1]) for i in range(n)])
    out["dist_to_plan_point_at_T_p95"] = float(np.percentile(pos_err, 95))
    out["dist_to_plan_point_at_T_max"] = float(pos_err.max())
    ekf = [np.asarray(e, dtype=float) for e in log["ekf"]]
    out["vehicle_s_by_boot_ms"] = [round(float((e[-1, 1] - np.interp(w0, e[:, 0], e[:, 1])) / 1000), 1) for e in ekf]
    out["formation_err_p50"] = float(np.percentile(fe, 50))
    out["formation_err_p95"] = float(np.percentile(fe, 95))
    out["formation_err_max"] = float(fe.max())
    mins = []
    for i in range(n):
        for j in range(i + 1, n):
            mins.append(float(np.hypot(xy[i][0] - xy[j][0], xy[i][1] - xy[j][1]).min()))
    out["min_separation_m"] = min(mins)
    xte = {"pass": [], "turn": []}
    for i in range(n):
        prev = None
        for x, y in zip(*xy[i]):
            prev = locate(paths[i], float(x), float(y), prev, WINDOW_M)
            xte[prev.segment].append(abs(prev.cross_track_m))
    for k, v in xte.items():
        if v:
            out[f"xte_{k}_p50"] = float(np.percentile(v, 50))
            out[f"xte_{k}_p95"] = float(np.percentile(v, 95))
            out[f"xte_{k}_max"] = float(np.max(v))
    clock = log["clock"]
    out["clock_T_end"] = float(clock[-1][1])
    out["clock_vehicle_s"] = float((clock[-1][0] - clock[0][0]) * sp)
    out["clock_behind_s"] = out["clock_vehicle_s"] - (out["clock_T_end"] - float(clock[0][1]))
    out["robot_tau_end"] = [round(float(t), 1) for t in clock[-1][2]]
    reported = [sorted({r[1] for r in rr}) for rr in log["targets_reported"]]
    out["reported_type_masks"] = reported
    out["params_read"] = log.get("params_read")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--field", default="F5")
    ap.add_argument("--fleet", default="paper-n3")
    ap.add_argument("--binary", default=None)
    ap.add_argument("--mode", choices=sorted(MASKS), default="vel")
    ap.add_argument("--speedup", type=float, default=2.0)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--first-instance", type=int, default=20)
    ap.add_argument("--params", default=str(ROOT / "missions/params/rover-guided.parm"),
                    help="parameter files set before driving, comma-separated")
    ap.add_argument("--rate", type=float, default=10.0, help="targets per vehicle second")
    ap.add_argument("--gain", type=float, default=0.5)
    ap.add_argument("--lead", type=float, default=2.0)
    g = Guidance()
    ap.add_argument("--lookahead", type=float, default=g.lookahead_m, help="vel mode: correction distance at least (m)")
    ap.add_argument("--lookahead-s", type=float, default=g.lookahead_s, help="vel mode: correction distance per m/s (s)")
    ap.add_argument("--heading-p", type=float, default=g.heading_p,
                    help="vel mode: Rover's ATC_STR_ANG_P for the curvature feed-forward; 0 = pure pursuit")
    ap.add_argument("--lead-s", type=float, default=g.lead_s, help="vel mode: tangent and curvature read this far ahead (s)")
    ap.add_argument("--curve-m", type=float, default=g.curve_m, help="vel mode: tangent/curvature half-window (m)")
    ap.add_argument("--ff-ground-speed", action=argparse.BooleanOptionalAction, default=True,
                    help="vel mode: curvature feed-forward at the measured ground speed (else the commanded one)")
    ap.add_argument("--save", default=None)
    ap.add_argument("--load", default=None)
    a = ap.parse_args(argv)
    if a.load:
        log = json.loads(Path(a.load).read_text())
    else:
        log = run(a)
        if a.save:
            Path(a.save).write_text(json.dumps(log))
    print(json.dumps(analyse(log), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
