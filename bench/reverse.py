"""Bench: how real ArduPilot Rover SITL drives in reverse (AUTO with DO_SET_REVERSE, and GUIDED).

Starts one real SITL instance (binary from --binary or env ARDUROVER, defaults rover.parm beside it) in a
temporary directory, waits for an EKF absolute position, then runs, one after the other on the same vehicle:

  A  AUTO, one straight line from the start pose: DO_CHANGE_SPEED 2, WP1 20 m, WP2 40 m (cusp),
     DO_SET_REVERSE 1, WP3 25 m (15 m back), DO_SET_REVERSE 0, WP4 60 m
  B  as A with DO_CHANGE_SPEED 1.0 after DO_SET_REVERSE 1 and DO_CHANGE_SPEED 2 after DO_SET_REVERSE 0
  C  fishtail corner: forward to a cusp at 30 m, reverse 8 m straight back, forward 90-degree left turn
     of radius 6 m through 4 waypoints, reverse 3 m along the new direction, forward 20 m along it
  D  GUIDED, SET_POSITION_TARGET_GLOBAL_INT velocity + yaw rate (type_mask 0x5C7) at 10 Hz vehicle time:
     vx -1 for 10 s, vx -1 yaw_rate +0.2 for 10 s, vx +1 for 10 s, vx +1 yaw_rate +0.2 for 10 s, vx 0

Every experiment is planned from the vehicle's pose when it starts (the line heading is its yaw then).
Logged at 20 Hz vehicle time: SIMSTATE / SIM_STATE (truth), ATTITUDE, GLOBAL_POSITION_INT, VFR_HUD,
NAV_CONTROLLER_OUTPUT, MISSION_CURRENT, MISSION_ITEM_REACHED, STATUSTEXT, HEARTBEAT. Vehicle time is the
latest time_boot_ms seen (ATTITUDE, GLOBAL_POSITION_INT, SYSTEM_TIME), never the wall clock.

Run:  ARDUROVER=/work/shared/ardupilot/ardurover python bench/reverse.py --speedup 5 [--save log.json]
      python bench/reverse.py --load log.json        (analyse a saved log again)
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

MANUAL, HOLD, AUTO, GUIDED = 0, 4, 10, 15
SPEED_AND_TURN_RATE = 0x5C7  # position, acceleration and yaw ignored: velocity and yaw rate used
MAV_CMD_DO_SET_REVERSE = 194
SCALE = 0.011131884502145034  # ArduPilot LOCATION_SCALING_FACTOR: metres per 1e-7 degree of latitude
PARAMS = ("WP_RADIUS", "WP_SPEED", "WP_ACCEL", "WP_JERK", "WP_OVERSHOOT", "WP_PIVOT_ANGLE", "WP_PIVOT_RATE",
          "ATC_ACCEL_MAX", "ATC_DECEL_MAX", "ATC_TURN_MAX_G", "ATC_STR_ACC_MAX", "ATC_STR_RAT_MAX",
          "CRUISE_SPEED", "CRUISE_THROTTLE", "PSC_POS_P", "NAVL1_PERIOD", "MIS_RESTART", "FRAME_CLASS")
STREAMS = {  # message id: Hz (vehicle time)
    mav.MAVLINK_MSG_ID_SIMSTATE: 20, mav.MAVLINK_MSG_ID_SIM_STATE: 20, mav.MAVLINK_MSG_ID_ATTITUDE: 25,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20, mav.MAVLINK_MSG_ID_VFR_HUD: 10,
    mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 10, mav.MAVLINK_MSG_ID_MISSION_CURRENT: 10,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: 10, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10,
    mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 5,
}


# ----------------------------------------------------------------------------------------------- SITL
class Sitl:
    """One ardurover process in its own temporary directory; stop() ends it by its PID."""

    def __init__(self, binary: str, defaults: list[str], instance: int, speedup: float,
                 home: tuple[float, float, float, float]) -> None:
        self.workdir = Path(tempfile.mkdtemp(prefix="reverse-sitl-"))
        (self.workdir / "id.parm").write_text("MAV_SYSID 1\n")
        self.cmd = [binary, "--model", "rover", "--speedup", f"{speedup:g}", "-I", str(instance), "-w",
                    "--defaults", ",".join([*defaults, str(self.workdir / "id.parm")]),
                    "--home", ",".join(f"{v:.9g}" for v in home)]
        self.port = 5760 + 10 * instance
        self.log = open(self.workdir / "sitl.log", "wb")
        self.proc = subprocess.Popen(self.cmd, cwd=self.workdir, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        shutil.rmtree(self.workdir, ignore_errors=True)


# ----------------------------------------------------------------------------------------------- link
class Link:
    """The MAVLink connection, the vehicle clock and everything recorded."""

    def __init__(self, port: int, speedup: float) -> None:
        self.speedup = speedup
        deadline = time.monotonic() + 60
        while True:
            try:
                self.c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                                    source_component=190, retries=0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.sysid = 1
        self.t = 0.0  # vehicle seconds since boot (latest time_boot_ms)
        self.mode = None
        self.armed = False
        self.ekf_flags = 0
        self.fix = 0
        self.att = None  # (yaw, yawspeed)
        self.gpi = None  # (lat, lon, vx, vy) degE7, m/s
        self.vfr_gs = math.nan
        self.seq = -1
        self.nav = None
        self.sim_vel = None
        self.params: dict[str, float] = {}
        self.rows: list[list] = []  # per SIMSTATE
        self.events: list[list] = []
        self.inbox: list = []
        self.exp = ""
        self.last_hb = 0.0
        self.sim_state_seen = False

    def send_heartbeat(self) -> None:
        now = time.monotonic()
        if now - self.last_hb > 1.0:
            self.last_hb = now
            self.c.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def event(self, kind: str, *data) -> None:
        self.events.append([self.exp, round(self.t, 3), kind, *data])

    def pump(self, wait: float = 0.002) -> None:
        self.send_heartbeat()
        got = False
        while True:
            m = self.c.recv_msg()
            if m is None:
                break
            got = True
            self._handle(m)
        if not got and wait > 0:
            time.sleep(wait)

    def _handle(self, m) -> None:
        kind = m.get_type()
        if kind == "BAD_DATA" or m.get_srcSystem() != self.sysid:
            return
        if hasattr(m, "time_boot_ms") and kind in ("ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME"):
            self.t = max(self.t, m.time_boot_ms / 1000.0)
        if kind == "HEARTBEAT":
            if m.get_srcComponent() != 1:
                return
            armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            if m.custom_mode != self.mode or armed != self.armed:
                self.event("mode", int(m.custom_mode), armed)
            self.mode, self.armed = m.custom_mode, armed
        elif kind == "ATTITUDE":
            self.att = (m.yaw, m.yawspeed)
        elif kind == "GLOBAL_POSITION_INT":
            self.gpi = (m.lat, m.lon, m.vx / 100.0, m.vy / 100.0)
        elif kind == "VFR_HUD":
            self.vfr_gs = m.groundspeed
        elif kind == "EKF_STATUS_REPORT":
            self.ekf_flags = m.flags
        elif kind == "GPS_RAW_INT":
            self.fix = m.fix_type
        elif kind == "NAV_CONTROLLER_OUTPUT":
            self.nav = (m.nav_bearing, m.target_bearing, m.wp_dist, m.xtrack_error)
        elif kind == "MISSION_CURRENT":
            if m.seq != self.seq:
                self.event("current", int(m.seq))
            self.seq = m.seq
        elif kind == "MISSION_ITEM_REACHED":
            self.event("reached", int(m.seq))
        elif kind == "STATUSTEXT":
            self.event("text", m.text)
        elif kind == "COMMAND_ACK":
            self.event("ack", int(m.command), int(m.result))
        elif kind == "PARAM_VALUE":
            self.params[m.param_id] = float(m.param_value)
        elif kind == "POSITION_TARGET_GLOBAL_INT":
            if self.exp == "D":
                self.event("target", int(m.type_mask), m.vx, m.vy, m.yaw_rate)
        elif kind == "SIM_STATE":
            self.sim_state_seen = True
            self.sim_vel = (m.vn, m.ve)
        elif kind == "SIMSTATE":
            if self.gpi is None or self.att is None:
                return
            nav = self.nav or (math.nan,) * 4
            sv = self.sim_vel or (math.nan, math.nan)
            self.rows.append([self.exp, round(self.t, 3), m.lat, m.lng, m.yaw, sv[0], sv[1],
                              self.gpi[0], self.gpi[1], self.gpi[2], self.gpi[3], self.att[0], self.att[1],
                              self.vfr_gs, self.seq, self.mode, int(self.armed), nav[2], nav[3]])
        if kind in ("COMMAND_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"):
            self.inbox.append(m)

    def take(self, *kinds: str) -> list:
        out = [m for m in self.inbox if m.get_type() in kinds]
        self.inbox = [m for m in self.inbox if m.get_type() not in kinds] if out else self.inbox
        if len(self.inbox) > 5000:
            self.inbox = self.inbox[-1000:]
        return out

    def run_for(self, vehicle_s: float) -> None:
        end = self.t + vehicle_s
        while self.t < end:
            self.pump()

    def command(self, cmd: int, *p: float, wall_timeout: float = 5.0) -> int | None:
        """COMMAND_LONG, resent every 0.5 s wall until COMMAND_ACK; its result (None: no answer)."""
        p = list(p) + [0.0] * (7 - len(p))
        deadline = time.monotonic() + wall_timeout
        while time.monotonic() < deadline:
            self.take("COMMAND_ACK")
            self.c.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 0.5:
                self.pump()
                for a in self.take("COMMAND_ACK"):
                    if a.command == cmd:
                        return a.result
        return None

    def set_mode(self, mode: int) -> None:
        for _ in range(5):
            r = self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 2.0 and self.mode != mode:
                self.pump()
            if self.mode == mode:
                return
            print(f"  set mode {mode}: ack {r}, still in mode {self.mode}; retrying", flush=True)
        raise RuntimeError(f"vehicle would not enter mode {mode}")

    def arm(self) -> None:
        if self.armed:
            return
        r = self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
        if r != mav.MAV_RESULT_ACCEPTED:
            print(f"  arm: result {r}; force-arming (param2 21196)", flush=True)
            r = self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
        t0 = time.monotonic()
        while not self.armed and time.monotonic() - t0 < 5:
            self.pump()
        if not self.armed:
            raise RuntimeError(f"vehicle refused to arm (last result {r}); events: {self.events[-8:]}")

    def read_params(self, names) -> dict[str, float]:
        for _ in range(3):
            missing = [n for n in names if n not in self.params]
            if not missing:
                break
            for n in missing:
                self.c.mav.param_request_read_send(self.sysid, 1, n.encode(), -1)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.5:
                self.pump()
        return {n: self.params.get(n) for n in names}

    def upload(self, items: list[dict]) -> None:
        """MISSION_COUNT → MISSION_REQUEST_INT (or MISSION_REQUEST) → MISSION_ITEM_INT … → MISSION_ACK."""
        n = len(items)
        for attempt in range(5):
            self.take("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK")
            self.c.mav.mission_count_send(self.sysid, 1, n, 0)
            last = time.monotonic()
            while time.monotonic() - last < 2.0:
                self.pump()
                for m in self.take("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"):
                    if m.get_type() == "MISSION_ACK":
                        if m.type == mav.MAV_MISSION_ACCEPTED:
                            return
                        print(f"  upload: MISSION_ACK {m.type} (attempt {attempt + 1})", flush=True)
                        last = -1e9
                        break
                    it = items[m.seq]
                    self.c.mav.mission_item_int_send(
                        self.sysid, 1, m.seq, it["frame"], it["cmd"], 1 if m.seq == 0 else 0, 1,
                        *it["p"], it.get("x", 0), it.get("y", 0), it.get("z", 0.0), 0)
                    last = time.monotonic()
        raise RuntimeError("mission upload failed")

    def pose(self) -> tuple[int, int, float]:
        """EKF position (degE7) and yaw (rad, clockwise from north)."""
        return self.gpi[0], self.gpi[1], self.att[0]


# ----------------------------------------------------------------------------------------------- geometry
class Frame:
    """Local east/north metres around (lat0, lon0) in ArduPilot's own scaling; u = unit heading."""

    def __init__(self, lat0: int, lon0: int, yaw: float) -> None:
        self.lat0, self.lon0, self.yaw = lat0, lon0, yaw
        self.k = math.cos(math.radians(lat0 * 1e-7))
        self.u = np.array([math.sin(yaw), math.cos(yaw)])
        self.n = np.array([-math.cos(yaw), math.sin(yaw)])  # left of the heading

    def to_en(self, lat, lon):
        lat, lon = np.asarray(lat, float), np.asarray(lon, float)
        return (lon - self.lon0) * SCALE * self.k, (lat - self.lat0) * SCALE

    def point(self, along: float, left: float = 0.0) -> tuple[int, int]:
        e, n = along * self.u + left * self.n
        return round(self.lat0 + n / SCALE), round(self.lon0 + e / (SCALE * self.k))

    def line(self, e, n):
        """(along, left) of east/north points."""
        e, n = np.asarray(e), np.asarray(n)
        return e * self.u[0] + n * self.u[1], e * self.n[0] + n * self.n[1]

    def to_dict(self) -> dict:
        return {"lat0": self.lat0, "lon0": self.lon0, "yaw": self.yaw}


def wp(lat: int, lon: int) -> dict:
    return {"cmd": mav.MAV_CMD_NAV_WAYPOINT, "frame": mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            "p": (0.0, 0.0, 0.0, 0.0), "x": lat, "y": lon, "z": 0.0}


def do(cmd: int, *p: float) -> dict:
    p = tuple(p) + (0.0,) * (4 - len(p))
    return {"cmd": cmd, "frame": mav.MAV_FRAME_MISSION, "p": p}


def speed(v: float) -> dict:
    return do(mav.MAV_CMD_DO_CHANGE_SPEED, 1.0, v, -1.0, 0.0)


def reverse(on: bool) -> dict:
    return do(MAV_CMD_DO_SET_REVERSE, 1.0 if on else 0.0)


def line_mission(f: Frame, slow_reverse: bool) -> tuple[list[dict], list[dict]]:
    """(mission items, the reference legs: each nav waypoint's seq, point (along, left), direction, speed)."""
    items = [{**wp(f.lat0, f.lon0), "frame": mav.MAV_FRAME_GLOBAL}, speed(2.0),
             wp(*f.point(20)), wp(*f.point(40)), reverse(True)]
    if slow_reverse:
        items.append(speed(1.0))
    items += [wp(*f.point(25)), reverse(False)]
    if slow_reverse:
        items.append(speed(2.0))
    items.append(wp(*f.point(60)))
    seqs = [i for i, it in enumerate(items) if it["cmd"] == mav.MAV_CMD_NAV_WAYPOINT and i > 0]
    legs = [{"seq": seqs[0], "to": (20, 0), "reverse": False, "speed": 2.0},
            {"seq": seqs[1], "to": (40, 0), "reverse": False, "speed": 2.0},
            {"seq": seqs[2], "to": (25, 0), "reverse": True, "speed": 1.0 if slow_reverse else 2.0},
            {"seq": seqs[3], "to": (60, 0), "reverse": False, "speed": 2.0}]
    return items, legs


TURN_R = 6.0
CUSP_C = 30.0
BACK_C = 8.0


def fishtail_mission(f: Frame) -> tuple[list[dict], list[dict], dict]:
    """Forward to 30 m, reverse 8 m, forward left quarter turn (r 6 m, 4 waypoints), reverse 3 m, forward 20 m."""
    p0 = CUSP_C - BACK_C
    arc = []
    for k in (1, 2, 3, 4):
        a = math.radians(22.5 * k)
        arc.append((p0 + TURN_R * math.sin(a), TURN_R * (1 - math.cos(a))))
    end = arc[-1]
    back = (end[0], end[1] - 3.0)
    final = (end[0], end[1] + 17.0)
    items = [{**wp(f.lat0, f.lon0), "frame": mav.MAV_FRAME_GLOBAL}, speed(2.0), wp(*f.point(15)),
             wp(*f.point(CUSP_C)), reverse(True), wp(*f.point(p0)), reverse(False)]
    legs = [{"to": (15, 0), "reverse": False}, {"to": (CUSP_C, 0), "reverse": False},
            {"to": (p0, 0), "reverse": True}]
    for q in arc:
        items.append(wp(*f.point(*q)))
        legs.append({"to": q, "reverse": False, "arc": True})
    items += [reverse(True), wp(*f.point(*back)), reverse(False), wp(*f.point(*final))]
    legs += [{"to": back, "reverse": True}, {"to": final, "reverse": False}]
    seqs = [i for i, it in enumerate(items) if it["cmd"] == mav.MAV_CMD_NAV_WAYPOINT and i > 0]
    for leg, s in zip(legs, seqs):
        leg["seq"], leg["speed"] = s, 2.0
    return items, legs, {"center": (p0, TURN_R), "radius": TURN_R}


# ----------------------------------------------------------------------------------------------- experiments
def settle(link: Link, vehicle_s: float = 3.0) -> None:
    """Wait until the vehicle is at rest (EKF speed < 0.05 m/s for 1 s), at most vehicle_s + 20 s."""
    end = link.t + vehicle_s + 20
    still_since = None
    while link.t < end:
        link.pump()
        v = math.hypot(link.gpi[2], link.gpi[3]) if link.gpi else 1.0
        if v < 0.05:
            still_since = link.t if still_since is None else still_since
            if link.t - still_since > 1.0:
                return
        else:
            still_since = None


def run_auto(link: Link, name: str, build, limit_s: float) -> dict:
    link.exp = f"{name}-prep"
    link.set_mode(HOLD)
    settle(link)
    lat0, lon0, yaw = link.pose()
    f = Frame(lat0, lon0, yaw)
    built = build(f)
    items, legs = built[0], built[1]
    link.upload(items)
    link.c.mav.mission_set_current_send(link.sysid, 1, 1)
    link.run_for(0.5)
    link.arm()
    link.exp = name
    t0 = link.t
    link.set_mode(AUTO)
    print(f"  {name}: AUTO at vehicle {t0:.1f} s, {len(items)} items, heading {math.degrees(yaw):.1f} deg", flush=True)
    last = legs[-1]["seq"]
    done_at = None
    while link.t - t0 < limit_s:
        link.pump()
        if done_at is None and any(e[0] == name and e[2] == "reached" and e[3] == last for e in link.events):
            done_at = link.t
        if done_at is not None and link.t - done_at > 5.0:
            break
    if done_at is None:
        print(f"  {name}: last waypoint (seq {last}) not reached within {limit_s:g} vehicle s", flush=True)
    link.exp = f"{name}-end"
    link.set_mode(HOLD)
    out = {"frame": f.to_dict(), "legs": legs, "t0": t0, "done": done_at, "items": len(items)}
    if len(built) > 2:
        out["arc"] = built[2]
    return out


GUIDED_PHASES = [  # (label, vx, yaw_rate, vehicle seconds)
    ("reverse", -1.0, 0.0, 10.0),
    ("reverse_turn", -1.0, 0.2, 10.0),
    ("forward", 1.0, 0.0, 10.0),
    ("forward_turn", 1.0, 0.2, 10.0),
    ("stop", 0.0, 0.0, 6.0),
]


def run_guided(link: Link) -> dict:
    link.exp = "D-prep"
    link.set_mode(HOLD)
    settle(link)
    lat0, lon0, yaw = link.pose()
    f = Frame(lat0, lon0, yaw)
    link.arm()
    link.set_mode(GUIDED)
    link.exp = "D"
    phases = []
    t_next = link.t
    for label, vx, yr, dur in GUIDED_PHASES:
        t_start = link.t
        phases.append({"label": label, "vx": vx, "yaw_rate": yr, "t": t_start, "dur": dur})
        link.event("phase", label, vx, yr)
        while link.t - t_start < dur:
            link.pump(0.0005)
            if link.t >= t_next:
                t_next = max(t_next + 0.1, link.t - 0.05)
                link.c.mav.set_position_target_global_int_send(
                    int(link.t * 1000), link.sysid, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, SPEED_AND_TURN_RATE,
                    0, 0, 0.0, vx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yr)
    link.exp = "D-end"
    link.set_mode(HOLD)
    return {"frame": f.to_dict(), "phases": phases}


def run(a) -> dict:
    binary = a.binary or os.environ.get("ARDUROVER")
    if not binary:
        sys.exit("no SITL binary: give --binary or set ARDUROVER")
    defaults = a.defaults.split(",") if a.defaults else [str(Path(binary).resolve().parent / "rover.parm")]
    home = tuple(float(v) for v in a.home.split(","))
    wall0 = time.monotonic()
    sitl = Sitl(binary, defaults, a.instance, a.speedup, home)
    print("SITL:", " ".join(sitl.cmd), flush=True)
    log: dict = {"command": sitl.cmd, "speedup": a.speedup}
    old = signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        link = Link(sitl.port, a.speedup)
        link.c.wait_heartbeat(timeout=30)
        for msgid, hz in STREAMS.items():
            link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz, wall_timeout=3)
        link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2e5, wall_timeout=3)
        link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GPS_RAW_INT, 2e5, wall_timeout=3)
        deadline = time.monotonic() + 300 / max(a.speedup, 0.2) + 60
        while not (link.ekf_flags & mav.EKF_POS_HORIZ_ABS and link.fix >= 3 and link.gpi and link.att):
            link.pump()
            if time.monotonic() > deadline:
                raise RuntimeError(f"no EKF position: flags {link.ekf_flags:#x}, fix {link.fix}")
        log["ekf_ready_vehicle_s"] = link.t
        print(f"EKF absolute position at vehicle {link.t:.1f} s (wall {time.monotonic() - wall0:.1f} s)", flush=True)
        link.run_for(5.0)  # let the EKF settle a little
        log["params"] = link.read_params(PARAMS)
        print("params:", json.dumps(log["params"]), flush=True)
        log["sim_state"] = link.sim_state_seen
        exps = {}
        wanted = a.only.upper() if a.only else "ABCD"
        if "A" in wanted:
            exps["A"] = run_auto(link, "A", lambda f: line_mission(f, False), a.limit)
        if "B" in wanted:
            exps["B"] = run_auto(link, "B", lambda f: line_mission(f, True), a.limit)
        if "C" in wanted:
            exps["C"] = run_auto(link, "C", fishtail_mission, a.limit)
        if "D" in wanted:
            exps["D"] = run_guided(link)
        log["experiments"] = exps
        log["rows"] = link.rows
        log["events"] = link.events
        log["vehicle_s_end"] = link.t
        link.c.close()
    finally:
        sitl.stop()
        signal.signal(signal.SIGTERM, old)
    log["wall_s"] = time.monotonic() - wall0
    print(f"done: wall {log['wall_s']:.0f} s, vehicle {log['vehicle_s_end']:.0f} s", flush=True)
    return log


# ----------------------------------------------------------------------------------------------- analysis
COLS = ["exp", "t", "lat", "lon", "yaw", "svn", "sve", "elat", "elon", "evx", "evy", "eyaw", "eyawrate",
        "vfr", "seq", "mode", "armed", "wpdist", "xtrack"]


def table(log: dict, exp: str) -> dict[str, np.ndarray]:
    rows = [r for r in log["rows"] if r[0] == exp]
    out = {c: np.array([r[i] for r in rows], dtype=float) for i, c in enumerate(COLS) if c != "exp"}
    # truth speed: SIM_STATE vn/ve if present, else differentiated SIMSTATE positions; signed along the yaw
    return out


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def signed_speed(d: dict, f: Frame) -> np.ndarray:
    e, n = f.to_en(d["lat"], d["lon"])
    if np.isfinite(d["svn"]).all():
        vn, ve = d["svn"], d["sve"]
    else:
        vn, ve = np.gradient(n, d["t"]), np.gradient(e, d["t"])
    return vn * np.cos(d["yaw"]) + ve * np.sin(d["yaw"])


def dedupe(d: dict) -> dict:
    """Rows with a strictly increasing vehicle time (several SIMSTATE can share one time stamp)."""
    t = d["t"]
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    return {k: v[keep] for k, v in d.items()}


def reached_times(log: dict, exp: str, nav_seqs: list[int]) -> dict[int, float]:
    """When each nav waypoint was reached. Rover 4.7 also sends MISSION_ITEM_REACHED for DO items, and when a
    DO item follows a waypoint only the DO item's seq arrives (one per loop: the later overwrites), so a
    waypoint counts as reached at the first of: MISSION_ITEM_REACHED of it or of a DO item after it (before
    the next waypoint), or STATUSTEXT "Reached waypoint #seq"."""
    out: dict[int, float] = {}
    bounds = list(zip(nav_seqs, nav_seqs[1:] + [10**6]))
    for e in log["events"]:
        if e[0] != exp:
            continue
        seq = None
        if e[2] == "reached":
            seq = next((a for a, b in bounds if a <= e[3] < b), None)
        elif e[2] == "text" and e[3].startswith("Reached waypoint #"):
            seq = int(e[3].split("#")[1].split()[0])
        if seq is not None and seq in nav_seqs:
            out[seq] = min(out.get(seq, math.inf), e[1])
    return out


def item_reached_raw(log: dict, exp: str) -> list[int]:
    return [e[3] for e in log["events"] if e[0] == exp and e[2] == "reached"]


def seg_dist(px, py, a, b):
    """Signed distance (left +) of points from segment a→b and the along-segment fraction."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    L = math.hypot(dx, dy)
    ux, uy = dx / L, dy / L
    along = (px - ax) * ux + (py - ay) * uy
    left = -(px - ax) * uy + (py - ay) * ux
    return along, left, L


def analyse_auto(log: dict, name: str) -> dict:
    x = log["experiments"][name]
    f = Frame(x["frame"]["lat0"], x["frame"]["lon0"], x["frame"]["yaw"])
    d = dedupe(table(log, name))
    t = d["t"]
    e, n = f.to_en(d["lat"], d["lon"])
    s, l = f.line(e, n)  # along / left of the experiment's line, metres
    v = signed_speed(d, f)
    ee, en = f.to_en(d["elat"], d["elon"])
    ekf_err = np.hypot(ee - e, en - n)
    t0 = x["t0"]
    legs = x["legs"]
    reached = reached_times(log, name, [g["seq"] for g in legs])
    step = np.hypot(np.diff(e), np.diff(n))
    cum = np.concatenate([[0.0], np.cumsum(step)])
    out = {"auto_start_vehicle_s": round(t0, 2), "reached_last_at_s": None if x["done"] is None else round(x["done"] - t0, 2),
           "ekf_vs_truth_max_m": round(float(ekf_err.max()), 3),
           "reached_rel_s": {str(k): round(v_ - t0, 2) for k, v_ in sorted(reached.items())},
           "mission_item_reached_seqs": item_reached_raw(log, name),
           "mission_current_seqs": [e[3] for e in log["events"] if e[0] == name and e[2] == "current"],
           "legs": [], "cusps": []}
    prev_pt, prev_t = (0.0, 0.0), t0
    prev_rev = False
    for i, leg in enumerate(legs):
        to = tuple(leg["to"])
        tr = reached.get(leg["seq"])
        if tr is None:
            out["legs"].append({"seq": leg["seq"], "reached": False})
            break
        m = (t >= prev_t) & (t <= tr)
        along, left, L = seg_dist(s[m], l[m], prev_pt, to)
        seg_bearing = math.atan2(to[1] - prev_pt[1], to[0] - prev_pt[0])  # CCW from the line, in (s,l)
        # heading error vs the leg direction (for reverse legs the body should point opposite the travel)
        yaw_line = -wrap(d["yaw"][m] - f.yaw)  # CCW-positive heading relative to the line
        want = seg_bearing + (math.pi if leg["reverse"] else 0.0)
        herr = np.degrees(wrap(yaw_line - want))
        vv = v[m]
        plateau = vv[np.abs(vv) >= 0.8 * np.abs(vv).max()] if len(vv) else vv
        core = (along > 0.25 * L) & (along < 0.75 * L)  # middle half of the leg
        rec = {"seq": leg["seq"], "reverse": leg["reverse"], "commanded_m_s": leg["speed"],
               "from": [round(c, 2) for c in prev_pt], "to": [round(c, 2) for c in to], "length_m": round(L, 2),
               "time_s": round(tr - prev_t, 2), "ideal_time_s": round(L / leg["speed"], 2),
               "driven_m": round(float(cum[m][-1] - cum[m][0]), 2),
               "speed_min_m_s": round(float(vv.min()), 3), "speed_max_m_s": round(float(vv.max()), 3),
               "speed_median_mid_m_s": round(float(np.median(vv[core])), 3) if core.any() else None,
               "speed_plateau_m_s": round(float(np.median(plateau)), 3),
               "xte_max_abs_m": round(float(np.abs(left).max()), 3),
               "xte_mid_max_abs_m": round(float(np.abs(left[core]).max()), 3) if core.any() else None,
               "xte_p95_m": round(float(np.percentile(np.abs(left), 95)), 3),
               "heading_err_mid_max_deg": round(float(np.abs(herr[core]).max()), 2) if core.any() else None,
               "heading_err_mid_mean_deg": round(float(herr[core].mean()), 2) if core.any() else None,
               "heading_err_max_abs_deg": round(float(np.abs(herr).max()), 2)}
        if leg.get("arc"):
            c, r = x["arc"]["center"], x["arc"]["radius"]
            rad = np.hypot(s[m] - c[0], l[m] - c[1]) - r
            rec["arc_radial_err_max_abs_m"] = round(float(np.abs(rad).max()), 3)
            rec["arc_radial_err_mean_m"] = round(float(rad.mean()), 3)
        out["legs"].append(rec)
        prev_pt, prev_t, prev_rev = to, tr, leg["reverse"]
    # each direction change: the waypoint where it happens, approached along the incoming leg
    pts = [(0.0, 0.0)] + [tuple(g["to"]) for g in legs]
    for i in range(len(legs) - 1):
        if legs[i]["reverse"] == legs[i + 1]["reverse"]:
            continue
        seq = legs[i]["seq"]
        tr = reached.get(seq)
        tnext = reached.get(legs[i + 1]["seq"], t[-1])
        if tr is None:
            continue
        tprev = reached.get(legs[i - 1]["seq"], t0) if i > 0 else t0
        a, b = pts[i], pts[i + 1]
        along, left, L = seg_dist(s, l, a, b)
        win = (t >= tprev) & (t <= tnext)
        k_r = int(np.argmin(np.abs(t - tr)))
        incoming_sign = -1.0 if legs[i]["reverse"] else 1.0
        vi = v * incoming_sign  # > 0 while still travelling the incoming way
        # the direction flip: first time after reaching where the speed has the outgoing sign
        after = win & (t >= tr)
        flip_idx = np.where(after & (vi < -0.05))[0]
        k_flip = int(flip_idx[0]) if len(flip_idx) else None
        # overshoot: furthest along the incoming leg beyond the waypoint, up to the flip
        upto = win & (t <= (t[k_flip] if k_flip is not None else tnext))
        over = float(along[upto].max() - L)
        k_min = int(np.where(upto)[0][np.argmin(np.abs(v[upto]))])
        # stopped time around the cusp: contiguous |v| < thr around the zero crossing
        def dwell(thr):
            k = k_min
            i0 = k
            while i0 > 0 and abs(v[i0 - 1]) < thr and win[i0 - 1]:
                i0 -= 1
            i1 = k
            while i1 < len(t) - 1 and abs(v[i1 + 1]) < thr and win[i1 + 1]:
                i1 += 1
            return round(float(t[i1] - t[i0]), 2)
        # turnaround: from leaving the incoming cruise (|v| < 90 % of the incoming leg's plateau) to 90 % of the
        # outgoing leg's plateau
        inc = out["legs"][i]["speed_plateau_m_s"] if i < len(out["legs"]) else 0
        outg = out["legs"][i + 1]["speed_plateau_m_s"] if i + 1 < len(out["legs"]) else 0
        before = np.where(win & (t <= t[k_min]) & (np.abs(v) >= 0.9 * abs(inc)))[0]
        aft = np.where(win & (t >= t[k_min]) & (np.abs(v) >= 0.9 * abs(outg)))[0]
        turn = None
        if len(before) and len(aft):
            turn = round(float(t[aft[0]] - t[before[-1]]), 2)
        out["cusps"].append({
            "at_seq": seq, "kind": "forward->reverse" if not legs[i]["reverse"] else "reverse->forward",
            "waypoint": [round(c, 2) for c in b],
            "reached_dist_before_wp_m": round(float(L - along[k_r]), 3),
            "reached_dist_to_wp_m": round(float(math.hypot(s[k_r] - b[0], l[k_r] - b[1])), 3),
            "speed_at_reached_m_s": round(float(v[k_r]), 3),
            "overshoot_past_wp_m": round(over, 3),
            "min_abs_speed_m_s": round(float(abs(v[k_min])), 4),
            "min_speed_dist_from_wp_m": round(float(along[k_min] - L), 3),
            "min_speed_after_reached_s": round(float(t[k_min] - tr), 2),
            "stopped_s_below_0.05": dwell(0.05), "stopped_s_below_0.2": dwell(0.2),
            "turnaround_90pct_s": turn,
            "heading_change_deg": round(float(np.degrees(np.ptp(np.unwrap(d["yaw"][win & (np.abs(t - t[k_min]) < 2)])))) if (win & (np.abs(t - t[k_min]) < 2)).any() else 0.0, 2),
        })
    return out


def analyse_guided(log: dict) -> dict:
    x = log["experiments"]["D"]
    f = Frame(x["frame"]["lat0"], x["frame"]["lon0"], x["frame"]["yaw"])
    d = dedupe(table(log, "D"))
    t = d["t"]
    e, n = f.to_en(d["lat"], d["lon"])
    v = signed_speed(d, f)
    yaw = np.unwrap(d["yaw"])
    out = {"phases": []}
    ph = x["phases"]
    for i, p in enumerate(ph):
        ta, tb = p["t"], p["t"] + p["dur"]
        m = (t >= ta) & (t < tb)
        tt, vv, yy = t[m], v[m], yaw[m]
        rec = {"label": p["label"], "vx": p["vx"], "yaw_rate_cmd": p["yaw_rate"], "dur_s": p["dur"]}
        if not m.any():
            out["phases"].append(rec)
            continue
        late = tt >= ta + 0.5 * p["dur"]
        rec["speed_end_m_s"] = round(float(vv[-1]), 3)
        rec["speed_late_half_mean_m_s"] = round(float(vv[late].mean()), 3)
        rec["speed_late_half_std"] = round(float(vv[late].std()), 3)
        rec["yaw_change_deg"] = round(float(np.degrees(yy[-1] - yy[0])), 2)
        if late.sum() > 3:
            rate = np.polyfit(tt[late], yy[late], 1)[0]
            rec["yaw_rate_late_half_rad_s"] = round(float(rate), 4)
        # straightness: lateral offset from the line through the phase start along the initial heading
        e0, n0 = e[m][0], n[m][0]
        h0 = d["yaw"][m][0]
        lat_off = -(e[m] - e0) * math.cos(h0) + (n[m] - n0) * math.sin(h0)
        alo = (e[m] - e0) * math.sin(h0) + (n[m] - n0) * math.cos(h0)
        rec["along_m"] = round(float(alo[-1]), 3)
        rec["lateral_max_abs_m"] = round(float(np.abs(lat_off).max()), 3)
        rec["driven_m"] = round(float(np.hypot(np.diff(e[m]), np.diff(n[m])).sum()), 3)
        # time to reach 90 % of the commanded speed (sign included) from the phase start
        if p["vx"] != 0:
            ok = np.where(vv * np.sign(p["vx"]) >= 0.9 * abs(p["vx"]))[0]
            rec["t_to_90pct_s"] = round(float(tt[ok[0]] - ta), 2) if len(ok) else None
            sign_ok = np.where(vv * np.sign(p["vx"]) > 0.02)[0]
            rec["t_speed_sign_matches_s"] = round(float(tt[sign_ok[0]] - ta), 2) if len(sign_ok) else None
        else:
            ok = np.where(np.abs(vv) < 0.05)[0]
            rec["t_to_stop_s"] = round(float(tt[ok[0]] - ta), 2) if len(ok) else None
        out["phases"].append(rec)
    tm = [ev for ev in log["events"] if ev[0] == "D" and ev[2] == "target"]
    out["reported_target"] = sorted({(ev[3], round(ev[4], 2), round(ev[6], 2)) for ev in tm})[:12]
    return out


def analyse(log: dict) -> dict:
    out = {"command": " ".join(log["command"]), "speedup": log["speedup"], "wall_s": round(log.get("wall_s", 0), 1),
           "vehicle_s": round(log["vehicle_s_end"], 1), "ekf_ready_vehicle_s": round(log["ekf_ready_vehicle_s"], 1),
           "params": log["params"], "sim_state_seen": log.get("sim_state")}
    rate = {}
    for exp in log["experiments"]:
        tt = np.unique([r[1] for r in log["rows"] if r[0] == exp])
        if len(tt) > 1:
            rate[exp] = round(float((len(tt) - 1) / (tt[-1] - tt[0])), 1)
    out["truth_rows_per_vehicle_s"] = rate
    for exp in log["experiments"]:
        out[exp] = analyse_guided(log) if exp == "D" else analyse_auto(log, exp)
    out["texts"] = [e for e in log["events"] if e[2] == "text"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=None, help="ardurover (default: env ARDUROVER)")
    ap.add_argument("--defaults", default=None, help="defaults files, comma-separated (default: rover.parm beside it)")
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--instance", type=int, default=7, help="SITL instance: TCP 5760 + 10 * instance")
    ap.add_argument("--home", default="46.3376,3.4336,250,62")
    ap.add_argument("--limit", type=float, default=240.0, help="vehicle seconds allowed per AUTO experiment")
    ap.add_argument("--only", default=None, help="a subset of ABCD")
    ap.add_argument("--save", default=None, help="write the raw log (JSON) here")
    ap.add_argument("--load", default=None, help="analyse a saved raw log instead of running")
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
