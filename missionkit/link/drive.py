"""Drive a fleet on its autopilots: preflight, a start in one burst, formation kept on one fleet clock,
every robot to HOLD when something goes wrong, mission parts in turn, and a record of where each was.

Each robot's link feeds a `DriveJob` (telemetry, acknowledgements, position fixes); the fleet-level
steps here read them, decide with the pure functions of `missionkit.drive`, and queue what to send.
Times that matter are vehicle seconds: the rate of the vehicles' `time_boot_ms` against the wall clock
is measured, so control steps, silence and stop limits hold at any SITL speedup.
"""
from __future__ import annotations

import gc
import json
import math
import os
import select
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402
from pyproj import Geod  # noqa: E402

from missionkit.drive import clock as fleet_clock  # noqa: E402
from missionkit.drive.guidance import Guidance, point_at, velocity_target  # noqa: E402
from missionkit.drive.preflight import heading_error_deg, preflight  # noqa: E402
from missionkit.drive.progress import PathIndex, Progress, locate, path_index, s_at_time  # noqa: E402
from missionkit.drive.record import DriveLog, summarise  # noqa: E402
from missionkit.drive.steering import Steering, integrate, turn_rate  # noqa: E402
from missionkit.drive.telemetry import Telemetry, update  # noqa: E402
from missionkit.drive.watch import Stop, StopLimits, formation_errors, mode_name, stop_reasons  # noqa: E402
from missionkit.planner.path_planning.maneuvers import OWN_PATH_MANEUVERS  # noqa: E402
from missionkit.mission.clockless import auto_hazard  # noqa: E402
from missionkit.errors import InputError  # noqa: E402
from missionkit.fleet import Fleet, Robot  # noqa: E402
from missionkit.link.fleet import Link, signing_key, upload_fleet  # noqa: E402
from missionkit.mission.item import MissionItem  # noqa: E402
from missionkit.mission.start import mission_start  # noqa: E402

HOLD, AUTO, GUIDED = 4, 10, 15
VELOCITY_ONLY = 0xDC7  # SET_POSITION_TARGET type_mask: position, acceleration, yaw and yaw rate ignored
SPEED_AND_TURN_RATE = 0x5C7  # position, acceleration and yaw ignored: |velocity| and yaw rate
WINDOW_M = 6.0
STREAM_HZ = {mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20.0, mav.MAVLINK_MSG_ID_HEARTBEAT: 4.0,
             mav.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 2.0,
             mav.MAVLINK_MSG_ID_SIMSTATE: 10.0}
DONE_M = 0.5          # a robot within this of its path's end, and stopped, has completed
STOPPED_M_S = 0.1
COMMAND_RETRY_S = 0.25
WAITING_SAY_S = 5.0      # wall seconds between the lines saying what the preflight still waits for
BRAKE_S = 0.6            # vehicle seconds of braking along the paths before HOLD, on a stop
BRAKE_SHARE = 0.8        # of max_accel, for stopping at a path's or a part's end
BRAKE_RESPONSE_S = 0.4   # how long Rover's speed takes to answer a command, measured on SITL and the mock
_GEOD = Geod(ellps="WGS84")


@dataclass(frozen=True)
class DriveOptions:
    """How to drive. `command`: `guided` streams velocity targets from the plan at the fleet clock
    (formation kept); `auto` runs the uploaded missions in AUTO and only watches (open loop).
    Stop limits of None are the fleet's d/2 (the formation limit d where the robots turn on paths of
    their own, `independent` and `realign-before`: a robot leaving a stop lags its plan by its response
    time, and the separation limit still guards them); `off` (math.inf) never stops for that reason. A robot
    must stand within `max_distance_m` and `max_heading_deg` of its mission's start; on a resume,
    within `resume_*` of its path where it came to rest (a robot stopped in HOLD coasts straight on
    and may leave a turn), from where GUIDED brings it back onto its path."""

    command: str = "guided"
    steer: str = "heading"
    rate_hz: float = 10.0
    formation_limit_m: float | None = None
    separation_limit_m: float | None = None
    silent_s: float = 1.0
    max_distance_m: float = 2.0
    max_heading_deg: float = 20.0
    resume_distance_m: float = 5.0
    resume_heading_deg: float = 60.0
    force: bool = False
    timeout_s: float = 10.0
    ready_timeout_s: float = 120.0
    hold_timeout_s: float = 1.0
    guidance: Guidance = Guidance()
    steering: Steering = Steering()
    gain_1_s: float = 1.0
    max_lead_s: float = 0.5
    max_lead_m: float | None = 0.15
    response_s: float = 0.3
    params: dict = field(default_factory=dict)
    max_items: int | None = None
    retries: int = 2
    limit_s: float | None = None

    def __post_init__(self) -> None:
        if self.command not in ("guided", "auto"):
            raise InputError(f"--command: guided or auto, got {self.command!r}")
        if self.steer not in ("turn-rate", "heading"):
            raise InputError(f"--steer: turn-rate or heading, got {self.steer!r}")
        if not (math.isfinite(self.rate_hz) and 5.0 <= self.rate_hz <= 50.0):
            raise InputError(f"--rate: between 5 and 50 commands a second per robot, got {self.rate_hz}")
        for name in ("formation_limit_m", "separation_limit_m"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise InputError(f"--{name.replace('_limit_m', '-limit')}: a distance > 0 in metres or off, got {v}")
        for name in ("silent_s", "max_distance_m", "max_heading_deg", "timeout_s", "ready_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name}: must be a positive number, got {v}")


@dataclass(frozen=True)
class DriveState:
    """Where a stopped drive left off, enough to resume it: the part, the fleet clock and each
    robot's furthest progress along its own path (m)."""

    field: str
    fleet: str
    command: str
    part: int
    fleet_clock_s: float
    reached_m: dict
    reason: str

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2) + "\n"

    @staticmethod
    def from_json(text: str, source: str) -> "DriveState":
        try:
            d = json.loads(text)
            state = DriveState(field=str(d["field"]), fleet=str(d["fleet"]), command=str(d["command"]),
                               part=int(d["part"]), fleet_clock_s=float(d["fleet_clock_s"]),
                               reached_m={str(k): float(v) for k, v in d["reached_m"].items()},
                               reason=str(d.get("reason", "")))
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            raise InputError(f"{source}: not a drive state file ({type(e).__name__}: {e})") from None
        return state


@dataclass(frozen=True)
class Fix:
    """A robot's latest GLOBAL_POSITION_INT: its vehicle time (s), position (deg), velocity (m/s, north
    and east) and the wall-clock time it arrived."""

    boot_s: float
    lat: float
    lon: float
    vn: float
    ve: float
    wall: float


class DriveJob:
    """One robot's side of the drive links: fed every message from its sysid, it keeps the telemetry,
    the latest position fix, command acknowledgements and new STATUSTEXTs; `send` queues what goes out."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.telemetry = Telemetry(sysid=robot.sysid)
        self.fix: Fix | None = None
        self.first_fix: Fix | None = None
        self.truth: tuple[float, float] | None = None
        self.acks: dict[int, tuple[int, float]] = {}
        self.texts: list[str] = []
        self.lost: str | None = None
        self.reached_seq = -1
        self.component = 1
        self.link_note: str | None = None
        self._out: list = []

    done = False

    def feed(self, msg, now: float) -> list:
        kind = msg.get_type()
        self.telemetry = update(self.telemetry, msg, now)
        if kind == "HEARTBEAT" and msg.autopilot != mav.MAV_AUTOPILOT_INVALID:
            self.component = msg.get_srcComponent()
        elif kind == "GLOBAL_POSITION_INT" and (msg.lat, msg.lon) != (0, 0):
            fix = Fix(msg.time_boot_ms / 1000.0, msg.lat * 1e-7, msg.lon * 1e-7, msg.vx / 100.0, msg.vy / 100.0, now)
            if self.first_fix is None or fix.boot_s < self.fix.boot_s:
                self.first_fix = fix
            self.fix = fix
        elif kind == "SIMSTATE":
            self.truth = (msg.lat * 1e-7, msg.lng * 1e-7)
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = (msg.result, now)
        elif kind == "STATUSTEXT":
            self.texts.append(self.telemetry.texts[-1])
        elif kind == "MISSION_ITEM_REACHED":
            self.reached_seq = max(self.reached_seq, msg.seq)
        return []

    def send(self, *msgs) -> None:
        self._out.extend(msgs)

    def tick(self, now: float) -> list:
        out, self._out = self._out, []
        return out

    def link_up(self) -> None:
        self.lost = None

    def link_lost(self, now: float, reason: str) -> list:
        self.lost = reason
        return []

    def stop(self, now: float) -> None:
        pass

    def command(self, command: int, *params: float) -> None:
        self.acks.pop(command, None)
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mav.MAVLink_command_long_message(self.robot.sysid, self.component, command, 0, *p))

    def set_mode(self, mode: int) -> None:
        self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def take_texts(self) -> list[str]:
        out, self.texts = self.texts, []
        return out


@dataclass(frozen=True)
class DriveResult:
    """How a drive ended (`completed`, `stopped` or `failed`), why, its summary and log; `truth` holds
    what simulators report as the true position (SIMSTATE lat, lon per step and robot; NaN elsewhere)."""

    result: str
    reason: str | None
    summary: dict
    log: DriveLog | None
    state: DriveState | None
    lines: tuple[str, ...] = ()
    truth: np.ndarray | None = None


class _Failed(Exception):
    """The drive cannot go on; the message says which robot and why."""


class _Stopped(Exception):
    def __init__(self, stops: list[Stop]):
        super().__init__("; ".join(s.line() for s in stops))
        self.stops = stops


Status = Callable[[list[dict]], None]


class FleetDrive:
    """One drive of a planned fleet (see the module's docstring). `run()` does all of it."""

    def __init__(self, plan, fleet: Fleet, options: DriveOptions, resume: DriveState | None = None,
                 status: Status | None = None, say: Callable[[str], None] | None = None):
        from missionkit.mission.items import build_missions

        self.plan = plan
        self.fleet = fleet
        self.o = options
        self.resume = resume
        self.status = status
        self.say = say or (lambda line: None)
        self.names = [r.name for r in fleet.robots]
        self.n = len(self.names)
        self.paths = [path_index(t) for t in plan.robots]
        self.missions = build_missions(plan, options.max_items)
        self.parts = len(self.missions[0].missions)
        d = fleet.vehicle.working_width_m
        own = plan.fleet.plan.maneuver in OWN_PATH_MANEUVERS
        self.limits = StopLimits(
            formation_m=None if options.formation_limit_m == math.inf else (options.formation_limit_m or (d if own else d / 2)),
            separation_m=None if options.separation_limit_m == math.inf else (options.separation_limit_m or d / 2),
            silent_s=options.silent_s)
        self.clock_limits = fleet_clock.ClockLimits((fleet.vehicle.max_speed_m_s,) * self.n,
                                                    (fleet.vehicle.max_accel_m_s2,) * self.n,
                                                    gain_1_s=options.gain_1_s, max_lead_s=options.max_lead_s,
                                                    max_lead_m=options.max_lead_m, response_s=options.response_s)
        self.part_end_t = [self._part_end(k) for k in range(1, self.parts + 1)]
        self.north, self.east = self._grid_axes()
        self.jobs: list[DriveJob] = []
        self.links: list[Link] = []
        self.log = DriveLog(self.names)
        self.truth: list[list[tuple[float, float]]] = []
        self.progress: list[Progress | None] = [None] * self.n
        self.state: fleet_clock.ClockState | None = None
        self.lines: list[str] = []
        self.rate = 1.0
        self.part = resume.part if resume else 1
        self.hold_ms: list[float] = []
        self.brake_ms: list[float] = []
        self.start_spread_ms: list[float] = []
        self.completed = [False] * self.n
        self.xte_integral = [0.0] * self.n
        self.formed = False
        self.last_status = 0.0

    # ---- plan-side helpers (pure) ----
    def _part_end(self, k: int) -> float:
        """Plan time at which the fleet holds at the end of part k: the earliest of the robots' part ends."""
        if k >= self.parts:
            return math.inf
        ends = []
        for rm, traj in zip(self.missions, self.plan.robots):
            w = rm.missions[k - 1].meta["last_waypoint"]
            ends.append(float(traj.t[rm.waypoints.sample[w]]))
        return min(ends)

    def _grid_axes(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Unit vectors of true north and east in the plan's metric frame at the field's centre."""
        c = self.plan.field.polygon.centroid
        lon, lat = self.plan.field.to_wgs84(c.x, c.y)
        lon2, lat2, _ = _GEOD.fwd(float(lon), float(lat), 0.0, 10.0)
        x1, y1 = self.plan.field.to_metric(lon2, lat2)
        nx, ny = (float(x1) - c.x) / 10.0, (float(y1) - c.y) / 10.0
        norm = math.hypot(nx, ny)
        nx, ny = nx / norm, ny / norm
        return (nx, ny), (ny, -nx)

    def _to_grid(self, vn: float, ve: float) -> tuple[float, float]:
        return (vn * self.north[0] + ve * self.east[0], vn * self.north[1] + ve * self.east[1])

    def _to_true(self, vx: float, vy: float) -> tuple[float, float]:
        return (vx * self.north[0] + vy * self.north[1], vx * self.east[0] + vy * self.east[1])

    # ---- links ----
    def _open(self) -> None:
        key = signing_key(self.fleet)
        self.jobs = [DriveJob(r) for r in self.fleet.robots]
        by_conn: dict[str, list[DriveJob]] = {}
        for j in self.jobs:
            by_conn.setdefault(j.robot.connection, []).append(j)
        self.links = [Link(c, js, key) for c, js in by_conn.items()]

    def _close(self) -> None:
        for link in self.links:
            link.close()
        self.links = []

    def _service(self, wait_s: float = 0.002) -> float:
        reads = [fd for fd in (link.read_fd() for link in self.links) if fd is not None]
        writes = [fd for fd in (link.write_fd() for link in self.links) if fd is not None]
        if reads or writes:
            select.select(reads, writes, [], wait_s)
        else:
            time.sleep(wait_s)
        now = time.monotonic()
        for link in self.links:
            link.service(now)
        return now

    def _flush(self) -> None:
        now = time.monotonic()
        for link in self.links:
            link.service(now)

    def _pump(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._service()
            self._measure_rate()
            if until is not None and until():
                return True
        return until() if until is not None else True

    def _measure_rate(self) -> None:
        """Vehicle seconds per wall second, from the robots' time_boot_ms (the fastest robot: a frozen
        or silent one must not slow the measure)."""
        rates = []
        for j in self.jobs:
            a, b = j.first_fix, j.fix
            if a is not None and b is not None and b.wall - a.wall > 0.5:
                rates.append((b.boot_s - a.boot_s) / (b.wall - a.wall))
        if rates:
            self.rate = max(max(rates), 1e-3)

    def _streams(self) -> None:
        for j in self.jobs:
            for msgid, hz in STREAM_HZ.items():
                j.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz)
        self._flush()

    # ---- vehicle-side views ----
    def _age_s(self, j: DriveJob, now: float) -> float:
        """Vehicle seconds since robot j's latest fix (inf without one)."""
        return math.inf if j.fix is None else (now - j.fix.wall) * self.rate

    def _silent_s(self, j: DriveJob, now: float) -> float:
        if j.lost is not None:
            return math.inf
        heard = j.telemetry.heard_at
        return math.inf if heard is None else (now - heard) * self.rate

    def _position(self, j: DriveJob, now: float) -> tuple[float, float]:
        """Robot j's position in the plan's frame, carried forward by its velocity to `now`."""
        f = j.fix
        x, y = self.plan.field.to_metric(f.lon, f.lat)
        age = min(self._age_s(j, now), 0.5)
        vx, vy = self._to_grid(f.vn, f.ve)
        return float(x) + vx * age, float(y) + vy * age

    # ---- phases ----
    def run(self) -> DriveResult:
        """Drive with everything allocated so far frozen out of the garbage collector: a full
        collection over a large heap stalls the control loop for a tenth of a second or more, and
        the fleet drifts off its clock meanwhile."""
        gc.freeze()
        try:
            return self._run()
        finally:
            self._close()
            gc.unfreeze()

    def _run(self) -> DriveResult:
        try:
            self._check_missions(self.part)
            self._open()
            self._streams()
            self._preflight()
            while True:
                self._start()
                self._drive()
                if all(self.completed):
                    self._hold("mission complete")
                    return self._result("completed", None)
                self._hold(f"end of part {self.part}")
                self._close()
                self.part += 1
                self.say(f"part {self.part - 1} done: uploading part {self.part} of {self.parts}")
                self._upload(self.part)
                self._open()
                self._streams()
                self._wait_ready(resumed=True)
        except _Stopped as e:
            self.say(f"stopping every robot: {e}")
            self._brake()
            self._hold(str(e))
            return self._result("stopped", str(e))
        except KeyboardInterrupt:
            self.say("Ctrl-C: stopping every robot")
            self._brake()
            self._hold("interrupted (Ctrl-C)")
            return self._result("stopped", "interrupted (Ctrl-C)")
        except _Failed as e:
            if self.state is not None:
                self._hold(str(e))
            return self._result("failed", str(e))

    def _items(self, part: int) -> dict[str, list[MissionItem]]:
        return {rm.robot: list(rm.missions[part - 1].items) for rm in self.missions}

    def _vehicle_params(self) -> dict[str, float]:
        """Parameters that make Rover able to do what the plan asks, unless --params sets them: GUIDED
        velocity targets are capped at WP_SPEED, so it is the fleet's speed limit; the heading law's
        feed-forward assumes Rover's heading gain ATC_STR_ANG_P is the one it divides by."""
        wanted = {"WP_SPEED": float(self.fleet.vehicle.max_speed_m_s)}
        if self.o.command == "guided" and self.o.steer == "heading":
            wanted["ATC_STR_ANG_P"] = self.o.guidance.heading_p
        return {**wanted, **self.o.params}

    def _check_missions(self, part: int) -> None:
        """The mission on board equals part `part` of the plan's, or is uploaded and verified (with the
        parameters); a robot that cannot be checked or uploaded fails the drive before anything moves."""
        items = self._items(part)
        o = self.o
        checks = upload_fleet(self.fleet, items, timeout=o.timeout_s, force=True, params=self._vehicle_params(),
                              retries=o.retries, check_only=True)
        failed = [f"{c.robot}: {c.error}" for c in checks if c.result not in ("matches", "differs")]
        if failed:
            raise _Failed("; ".join(failed))
        differs = [c.robot for c in checks if c.result == "differs"]
        for c in checks:
            self.say(f"{c.robot}: the mission on board {'equals' if c.result == 'matches' else 'differs from'} "
                     f"part {part} of the plan" + (f" ({c.error})" if c.error else ""))
        if differs:
            self._upload(part, differs)

    def _upload(self, part: int, robots: list[str] | None = None) -> None:
        items = self._items(part)
        fleet = self.fleet if robots is None else replace(
            self.fleet, robots=tuple(r for r in self.fleet.robots if r.name in robots))
        results = upload_fleet(fleet, {r.name: items[r.name] for r in fleet.robots}, timeout=self.o.timeout_s,
                               force=False, params=self._vehicle_params(), retries=self.o.retries)
        bad = [f"{r.robot}: {r.error}" for r in results if r.result != "verified"]
        if bad:
            raise _Failed("upload failed: " + "; ".join(bad))
        for r in results:
            self.say(f"{r.robot}: part {part} uploaded and verified ({r.items} items)")

    def _start_pose(self, i: int) -> tuple[float, float, float]:
        """(lat, lon, heading) where robot i must stand before it moves: its mission's start, or on a
        resume the point of its path it had reached, facing along the path there."""
        if self.resume is None and self.part == 1:
            s = mission_start(self._items(1)[self.names[i]])
            return s.lat, s.lon, s.heading_deg
        j = self.jobs[i] if i < len(self.jobs) else None
        if j is not None and j.fix is not None and self.progress[i] is not None:
            # where it came to rest on its own path, found forward of where it was last seen
            x, y = self._position(j, time.monotonic())
            self.progress[i] = locate(self.paths[i], x, y, self.progress[i], WINDOW_M)
        s = self.progress[i].s if self.progress[i] is not None else 0.0
        x, y, ux, uy = point_at(self.paths[i], s)
        if self.progress[i] is not None and self.paths[i].backwards(self.progress[i].leg):
            ux, uy = -ux, -uy
        lon, lat = self.plan.field.to_wgs84(x, y)
        vn, ve = self._to_true(ux, uy)
        return float(lat), float(lon), math.degrees(math.atan2(ve, vn)) % 360.0

    def _preflight(self) -> None:
        if self.resume is not None:
            for i, name in enumerate(self.names):
                if name not in self.resume.reached_m:
                    raise _Failed(f"{name}: not in the drive state being resumed")
                s = self.resume.reached_m[name]
                self.progress[i] = Progress(s=s, t=float(np.interp(s, self.paths[i].s, self.paths[i].t)),
                                            cross_track_m=0.0, segment="pass", leg=0, reached_s=s)
        self._wait_ready(resumed=self.resume is not None)

    def _wait_ready(self, resumed: bool) -> None:
        """Wait until every robot passes preflight (ready_timeout_s at most); else fail, one line per reason."""
        from missionkit.mission.start import MissionStart

        end = time.monotonic() + self.o.ready_timeout_s
        heard_by = time.monotonic() + self.o.timeout_s
        told = time.monotonic()
        reasons: list[str] = []
        while True:
            self._pump(0.25)
            now = time.monotonic()
            reasons = []
            for i, j in enumerate(self.jobs):
                lat, lon, hdg = self._start_pose(i)
                silent_after = max(self.o.silent_s, 1.5) / max(self.rate, 1e-3)
                distance, heading = ((self.o.resume_distance_m, self.o.resume_heading_deg) if resumed
                                     else (self.o.max_distance_m, self.o.max_heading_deg))
                reasons += preflight(j.robot.name, j.telemetry, now, MissionStart(lat, lon, hdg), True,
                                     self.o.force or resumed, distance, heading,
                                     silent_after_s=silent_after,
                                     start_label="where it stopped" if resumed else "its mission's start")
            if not reasons and all(j.first_fix and j.fix.wall - j.first_fix.wall > 0.5 for j in self.jobs):
                return
            if now > end or (now > heard_by and any(j.telemetry.heartbeat_at is None for j in self.jobs)):
                raise _Failed("not ready: " + "; ".join(reasons))
            if reasons and now - told > WAITING_SAY_S:
                told = now
                self.say("waiting for: " + "; ".join(reasons))

    def _burst(self, what: str, send: Callable[[DriveJob], None], command: int,
               ok: Callable[[DriveJob], bool], wait_s: float = 3.0) -> list[float]:
        """Send to every robot at once, then wait for each to acknowledge `command`; the receipt times."""
        for j in self.jobs:
            send(j)
        t0 = time.monotonic()
        self._flush()
        self._pump(wait_s, lambda: all(command in j.acks for j in self.jobs))
        times = [(j.acks[command][1] - t0) * 1000.0 if command in j.acks else math.nan for j in self.jobs]
        self._pump(wait_s, lambda: all(command in j.acks and ok(j) for j in self.jobs))
        refused = []
        for j in self.jobs:
            ack = j.acks.get(command)
            if ack is None:
                refused.append(f"{j.robot.name}: no answer to {what}")
            elif ack[0] != mav.MAV_RESULT_ACCEPTED:
                texts = "; ".join(j.take_texts()[-2:])
                refused.append(f"{j.robot.name}: {what} refused (result {ack[0]})" + (f": {texts}" if texts else ""))
            elif not ok(j):
                refused.append(f"{j.robot.name}: accepted {what} but its HEARTBEAT says {mode_name(j.telemetry.mode)}, "
                               f"{'armed' if j.telemetry.armed else 'disarmed'}")
        if refused:
            raise _Failed("; ".join(refused))
        return times

    def _start(self) -> None:
        """Start together: HOLD, mission current, armed, then the driving mode to all robots in one burst."""
        driving = GUIDED if self.o.command == "guided" else AUTO

        def shows(mode: int, armed: bool) -> Callable[[DriveJob], bool]:
            """The robot's HEARTBEAT, sent after it acknowledged the last command, shows `mode` and `armed`."""
            def ok(j: DriveJob) -> bool:
                t, ack = j.telemetry, j.acks.get(mav.MAV_CMD_DO_SET_MODE)
                return (ack is not None and t.heartbeat_at is not None and t.heartbeat_at > ack[1]
                        and t.mode == mode and bool(t.armed) == armed)
            return ok

        self._burst("HOLD", lambda j: j.set_mode(HOLD), mav.MAV_CMD_DO_SET_MODE, lambda j: j.telemetry.mode == HOLD)
        seqs = self._current_items()
        self._burst("set mission current", lambda j: j.command(mav.MAV_CMD_DO_SET_MISSION_CURRENT, seqs[j.robot.name]),
                    mav.MAV_CMD_DO_SET_MISSION_CURRENT, lambda j: True)
        self._burst("arming", lambda j: j.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                    mav.MAV_CMD_COMPONENT_ARM_DISARM, lambda j: True)
        now = time.monotonic()
        self._measure_progress(now)
        self.formed = False
        if self.state is None:
            self.state = fleet_clock.start([p for p in self.progress])
        else:
            self.state = fleet_clock.ClockState(t=min(p.t for p in self.progress), commands=(0.0,) * self.n)
        if driving == GUIDED:
            self._command_step(now, 0.0, record=False)
        for j in self.jobs:
            j.texts.clear()
        times = self._burst(mode_name(driving), lambda j: j.set_mode(driving), mav.MAV_CMD_DO_SET_MODE,
                            shows(driving, True))
        spread = max(times) - min(times)
        self.start_spread_ms.append(spread)
        self.say(f"started {self.n} robots in {mode_name(driving)} at fleet clock {self.state.t:.1f} s; "
                 f"acknowledgements within {spread:.1f} ms of each other")

    def _current_items(self) -> dict[str, int]:
        """The mission item each robot's mission should be current at: the first waypoint, or on a
        resume the first waypoint ahead of where it stopped."""
        out = {}
        for i, (rm, traj) in enumerate(zip(self.missions, self.plan.robots)):
            mission = rm.missions[self.part - 1]
            items = mission.items
            nav_seqs = [it.seq for it in items if it.is_nav][1:]
            first = mission.meta["first_waypoint"]
            seq = nav_seqs[0]
            if self.progress[i] is not None:
                s_wp = self.paths[i].s[rm.waypoints.sample[first:first + len(nav_seqs)]]
                ahead = np.flatnonzero(s_wp > self.progress[i].reached_s)
                seq = nav_seqs[int(ahead[0])] if len(ahead) else nav_seqs[-1]
            out[rm.robot] = seq
        return out

    def _measure_progress(self, now: float) -> tuple[list[tuple[float, float]], float]:
        xy = []
        for i, j in enumerate(self.jobs):
            if j.fix is None:
                raise _Stopped([Stop(j.robot.name, "no position reported")])
            x, y = self._position(j, now)
            xy.append((x, y))
            self.progress[i] = locate(self.paths[i], x, y, self.progress[i], WINDOW_M)
        return xy, 0.0

    def _stop_s(self, i: int) -> float:
        """Arc length where robot i must be at rest: its path's end, or its point at the part's hold time."""
        t_end = self.part_end_t[self.part - 1]
        return self.paths[i].length_m if t_end == math.inf else float(s_at_time(self.paths[i], t_end))

    def _command_step(self, now: float, dt: float, record: bool = True) -> None:
        """One control step: progress, fleet clock, every robot's velocity target, stop checks, log row."""
        xy, _ = self._measure_progress(now)
        guided = self.o.command == "guided"
        t_before = self.state.t
        if guided:
            state, cmds = fleet_clock.step(self.state, self.progress, dt, self.clock_limits, self.paths)
            t_hold = self.part_end_t[self.part - 1]
            speeds = []
            for i, c in enumerate(cmds):
                v_now = math.hypot(self.jobs[i].fix.vn, self.jobs[i].fix.ve)
                room = max(self._stop_s(i) - self.progress[i].s - v_now * BRAKE_RESPONSE_S, 0.0)
                brake = math.sqrt(2.0 * BRAKE_SHARE * self.fleet.vehicle.max_accel_m_s2 * room)
                speeds.append(min(c.speed_m_s, brake))
            self.state = fleet_clock.ClockState(t=min(state.t, t_hold), commands=tuple(speeds))
            for i, j in enumerate(self.jobs):
                self.xte_integral[i] = integrate(self.xte_integral[i], self.progress[i], dt, speeds[i], self.o.steering)
                j.send(self._target(i, j, xy[i], speeds[i]))
            self._flush()
        else:
            speeds = [math.hypot(j.fix.vn, j.fix.ve) for j in self.jobs]
            self.state = fleet_clock.ClockState(t=self.state.t + dt, commands=tuple(speeds))
        if not record:
            return
        plan_xy = [point_at(p, s_at_time(p, t_before))[:2] for p in self.paths]
        x = np.array([p[0] for p in xy])
        y = np.array([p[1] for p in xy])
        fe = formation_errors(x, y, np.array([p[0] for p in plan_xy]), np.array([p[1] for p in plan_xy]))
        for i, j in enumerate(self.jobs):
            pr = self.progress[i]
            f = j.fix
            lon, lat = self.plan.field.to_wgs84(x[i], y[i])
            self.log.add(i, (f.boot_s + self._age_s(j, now), t_before, float(lat), float(lon), x[i], y[i], pr.s, pr.t,
                             pr.cross_track_m, pr.segment, math.hypot(f.vn, f.ve), self.state.commands[i],
                             mode_name(j.telemetry.mode), fe[i]))
            end = self._stop_s(i) if self.part_end_t[self.part - 1] == math.inf else math.inf
            if pr.s >= end - DONE_M and math.hypot(f.vn, f.ve) < STOPPED_M_S:
                self.completed[i] = True
            if not guided and j.reached_seq >= self._last_seq(i):
                self.completed[i] = True
        self.truth.append([j.truth if j.truth is not None else (math.nan, math.nan) for j in self.jobs])
        self._watch(now, x, y, fe)
        self._show(now, fe)

    def _target(self, i: int, j: DriveJob, xy: tuple[float, float], v: float):
        """Robot i's SET_POSITION_TARGET_GLOBAL_INT for this step: speed and turn rate (`turn-rate`, and on
        every leg driven in reverse, for a velocity alone cannot ask Rover to back up), or a velocity whose
        direction Rover's heading controller follows (`heading`). At rest it still says which way the path
        goes, at a speed that does not move it."""
        v = max(v, 1e-3)
        ground = math.hypot(j.fix.vn, j.fix.ve)
        backwards = self.paths[i].backwards(self.progress[i].leg)
        if (self.o.steer == "turn-rate" or backwards) and j.telemetry.heading_deg is not None:
            h = math.radians(j.telemetry.heading_deg)
            gx, gy = self._to_grid(math.cos(h), math.sin(h))
            omega = turn_rate(self.paths[i], self.progress[i], math.atan2(gy, gx), v, self.o.steering,
                              self.xte_integral[i], ground_speed_m_s=ground)
            return mav.MAVLink_set_position_target_global_int_message(
                0, j.robot.sysid, j.component, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, SPEED_AND_TURN_RATE, 0, 0, 0.0,
                -v if backwards else v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -omega)
        vx, vy = velocity_target(self.paths[i], self.progress[i], xy[0], xy[1], v, self.o.guidance,
                                 ground_speed_m_s=ground)
        vn, ve = self._to_true(vx, vy)
        return mav.MAVLink_set_position_target_global_int_message(
            0, j.robot.sysid, j.component, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, VELOCITY_ONLY, 0, 0, 0.0,
            vn, ve, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _last_seq(self, i: int) -> int:
        return self.missions[i].missions[self.part - 1].items[-1].seq

    def _watch(self, now: float, x: np.ndarray, y: np.ndarray, fe: np.ndarray) -> None:
        driving = GUIDED if self.o.command == "guided" else AUTO
        lat = [j.fix.lat if j.fix else None for j in self.jobs]
        lon = [j.fix.lon if j.fix else None for j in self.jobs]
        silent = [self._silent_s(j, now) for j in self.jobs]
        texts = [j.take_texts() for j in self.jobs]
        limits = self.limits
        if limits.formation_m is not None and not self.formed:
            # after a resume or a part's hold the robots may stand apart; the line is re-formed first
            self.formed = bool(fe.max() < limits.formation_m)
            limits = replace(limits, formation_m=None)
        stops = stop_reasons(self.names, [j.telemetry for j in self.jobs], silent, x, y, fe, lat, lon,
                             driving, limits, texts)
        for j in self.jobs:
            if j.lost is not None:
                stops.insert(0, Stop(j.robot.name, f"connection lost: {j.lost}", j.fix.lat if j.fix else None,
                                     j.fix.lon if j.fix else None))
        if stops:
            raise _Stopped(stops)

    def _show(self, now: float, fe: np.ndarray) -> None:
        if self.status is None or now - self.last_status < 1.0:
            return
        self.last_status = now
        rows = []
        for i, j in enumerate(self.jobs):
            pr = self.progress[i]
            rows.append({"robot": self.names[i], "progress_m": pr.s, "of_m": self.paths[i].length_m,
                         "speed_m_s": math.hypot(j.fix.vn, j.fix.ve), "cross_track_m": pr.cross_track_m,
                         "lag_s": self.state.t - pr.t, "formation_error_m": float(fe[i]),
                         "mode": mode_name(j.telemetry.mode), "part": self.part, "clock_s": self.state.t})
        self.status(rows)

    def _drive(self) -> None:
        """Control steps at rate_hz vehicle time until every robot completed its part (or a stop)."""
        dt = 1.0 / self.o.rate_hz
        started = time.monotonic()
        last = started
        t_hold = self.part_end_t[self.part - 1]
        while True:
            now = self._service(0.001)
            self._measure_rate()
            if (now - last) * self.rate < dt:
                continue
            step_dt, last = (now - last) * self.rate, now
            self._command_step(now, min(step_dt, 5 * dt))
            if all(self.completed):
                return
            if t_hold != math.inf and self.state.t >= t_hold and all(
                    self.progress[i].s >= self._stop_s(i) - DONE_M and math.hypot(j.fix.vn, j.fix.ve) < STOPPED_M_S
                    for i, j in enumerate(self.jobs)):
                return
            if self.o.limit_s is not None and (now - started) * self.rate > self.o.limit_s:
                raise _Stopped([Stop("fleet", f"time limit of {self.o.limit_s:g} vehicle seconds reached")])

    def _brake(self) -> None:
        """In GUIDED, a speed of zero along each robot's own path to every robot that still answers, for at
        most BRAKE_S vehicle seconds (less once all are at rest): Rover brakes at its deceleration limit and
        keeps steering along the path, where HOLD only cuts the throttle and centres the steering (it
        coasts straight on, about 5 m from 2.5 m/s on SITL)."""
        if self.o.command != "guided" or self.state is None or not self.jobs:
            return
        t0 = time.monotonic()
        last = -math.inf
        try:
            while (time.monotonic() - t0) * self.rate < BRAKE_S:
                now = self._service(0.002)
                live = [(i, j) for i, j in enumerate(self.jobs) if j.fix is not None and j.lost is None
                        and j.telemetry.mode == GUIDED and self._silent_s(j, now) < self.limits.silent_s]
                if not live or all(math.hypot(j.fix.vn, j.fix.ve) < STOPPED_M_S for _, j in live):
                    break
                if (now - last) * self.rate < 1.0 / self.o.rate_hz:
                    continue
                last = now
                for i, j in live:
                    x, y = self._position(j, now)
                    self.progress[i] = locate(self.paths[i], x, y, self.progress[i], WINDOW_M)
                    j.send(self._target(i, j, (x, y), 0.0))
                self._flush()
        except KeyboardInterrupt:
            pass
        self.brake_ms.append((time.monotonic() - t0) * 1000.0)

    def _hold(self, why: str) -> None:
        """Every robot to HOLD at once, sent again every COMMAND_RETRY_S until each acknowledged it and its
        HEARTBEAT says HOLD (hold_timeout_s at most). Robots that did not are named."""
        t0 = time.monotonic()
        pending = [j for j in self.jobs if j.lost is None]
        for j in pending:
            j.set_mode(HOLD)
            j.send(mav.MAVLink_set_mode_message(j.robot.sysid, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD))
        self._flush()
        done_at: dict[str, float] = {}
        deadline = t0 + max(self.o.hold_timeout_s, 0.1) / max(self.rate, 1e-3) + 2.0
        resent = t0
        while pending and time.monotonic() < deadline:
            now = self._service(0.002)
            for j in list(pending):
                ack = j.acks.get(mav.MAV_CMD_DO_SET_MODE)
                if ack is not None and ack[0] == mav.MAV_RESULT_ACCEPTED:
                    done_at[j.robot.name] = ack[1]
                    pending.remove(j)
            if now - resent > COMMAND_RETRY_S:
                resent = now
                for j in pending:
                    j.set_mode(HOLD)
                self._flush()
        ms = [(t - t0) * 1000.0 for t in done_at.values()]
        if ms:
            self.hold_ms.append(max(ms))
        missing = [j.robot.name for j in self.jobs if j.robot.name not in done_at]
        self._settle()
        note = f"; no HOLD acknowledged by {', '.join(missing)}" if missing else ""
        self.say(f"HOLD ({why}): {len(done_at)} of {self.n} robots acknowledged within "
                 f"{max(ms) if ms else 0:.0f} ms{note}")
        if missing:
            self.lines.append(f"no HOLD acknowledged by {', '.join(missing)}")

    def _settle(self, vehicle_s: float = 12.0) -> None:
        """Follow the robots while they brake to a stop, so that the progress saved for a resume is where
        they came to rest, not where the stop began."""
        if self.state is None or not self.jobs:
            return
        end = time.monotonic() + vehicle_s / max(self.rate, 1e-3)
        while time.monotonic() < end:
            now = self._service(0.005)
            live = [(i, j) for i, j in enumerate(self.jobs) if j.fix is not None and j.lost is None
                    and self._silent_s(j, now) < self.limits.silent_s]
            for i, j in live:
                x, y = self._position(j, now)
                self.progress[i] = locate(self.paths[i], x, y, self.progress[i], WINDOW_M)
            if all(math.hypot(j.fix.vn, j.fix.ve) < STOPPED_M_S and self._age_s(j, now) < 0.2 for _, j in live):
                return

    def _result(self, result: str, reason: str | None) -> DriveResult:
        t_start = self.resume.fleet_clock_s if self.resume else 0.0
        planned = max(float(p.t[-1]) for p in self.paths) - t_start
        extra = {"command": self.o.command, "part": self.part, "parts": self.parts,
                 "fleet_clock_s": round(self.state.t, 2) if self.state else None,
                 "start_spread_ms": [round(v, 2) for v in self.start_spread_ms],
                 "hold_ms": [round(v, 1) for v in self.hold_ms],
                 "brake_ms": [round(v, 1) for v in self.brake_ms]}
        summary = summarise(self.names, [r.sysid for r in self.fleet.robots], self.completed,
                            {c: self.log.column(c) for c in ("cross_track_m", "segment", "x_m", "y_m", "progress_m",
                                                             "formation_error_m", "vehicle_time_s")},
                            planned, result, reason, **extra) if self.log.steps else {
            "result": result, "reason": reason, "robots": [
                {"name": n, "sysid": r.sysid, "completed": False} for n, r in zip(self.names, self.fleet.robots)],
            **extra}
        state = None
        if result != "completed" and self.state is not None:
            state = DriveState(field=str(self.plan.field.source), fleet=str(self.fleet.source), command=self.o.command,
                               part=self.part, fleet_clock_s=self.state.t,
                               reached_m={n: (p.reached_s if p else 0.0) for n, p in zip(self.names, self.progress)},
                               reason=reason or "")
        truth = np.array(self.truth[: self.log.steps], dtype=float).reshape(-1, self.n, 2) if self.truth else None
        return DriveResult(result, reason, summary, self.log if self.log.steps else None, state, tuple(self.lines),
                           truth)


def drive(plan, options: DriveOptions = DriveOptions(), resume: DriveState | None = None,
          status: Status | None = None, say: Callable[[str], None] | None = None) -> DriveResult:
    """Drive `plan`'s fleet on its vehicles (the fleet file's connections) and report how it went."""
    hazard = auto_hazard(plan.fleet.plan.maneuver)
    if options.command == "auto" and hazard:
        raise InputError(f"--command auto: {hazard}; drive it in guided")
    if resume is not None:
        unknown = sorted(set(resume.reached_m) - {r.name for r in plan.fleet.robots})
        if unknown:
            raise InputError(f"--resume: the saved drive names robots this fleet lacks: {', '.join(unknown)}")
        if resume.command != options.command:
            raise InputError(f"--resume: the saved drive used --command {resume.command}, not {options.command}")
    return FleetDrive(plan, plan.fleet, options, resume, status, say).run()
