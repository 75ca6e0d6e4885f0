"""Upload to n vehicles at once: one receive loop per connection, dispatching by source system to
per-vehicle jobs (heartbeat checks, parameters, upload, read-back), each a state machine."""
from __future__ import annotations

import hashlib
import re
import math
import os
import select
import time
from dataclasses import dataclass
from typing import Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from missionkit.errors import InputError  # noqa: E402
from missionkit.fleet import Fleet, Robot  # noqa: E402
from missionkit.link.transfer import Download, Upload, compare, result_message  # noqa: E402
from missionkit.mission.item import MissionItem  # noqa: E402

GCS_SYSTEM = 255
GCS_COMPONENT = mav.MAV_COMP_ID_MISSIONPLANNER
ROVER_INITIALISING = 16
ROVER_AUTO = 10
PARAM_RETRY_S = 0.5
PARAM_RETRIES = 4
NO_SPACE_GRACE_S = 0.3
HEARTBEAT_REQUEST_S = 0.5
ARDUPILOT_WINDOW = 5  # MAVProxy, ArduPilot's own ground station, keeps 5 download requests in flight

Progress = Callable[[str, str, int, int], None]


@dataclass(frozen=True)
class RobotResult:
    """One robot's upload: `verified` only when the read-back matched what was sent."""

    robot: str
    sysid: int
    items: int
    result: str
    error: str | None
    seconds: float

    def as_dict(self) -> dict:
        return {"robot": self.robot, "sysid": self.sysid, "items": self.items, "result": self.result,
                "error": self.error, "seconds": round(self.seconds, 3)}


class RobotJob:
    """Everything done for one robot, in order: wait for a HEARTBEAT, check the vehicle, wait out
    INITIALISING, set parameters, upload, download and compare. Fed messages from its sysid."""

    def __init__(self, robot: Robot, items: list[MissionItem], params: dict[str, float], timeout: float,
                 any_vehicle: bool, force: bool, progress: Progress | None, now: float,
                 window: int = ARDUPILOT_WINDOW):
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.robot = robot
        self.window = window
        self.items = items
        self.params = dict(params)
        self.timeout = timeout
        self.any_vehicle = any_vehicle
        self.force = force
        self.progress = progress
        self.started = now
        self.phase = "heartbeat"
        self.deadline = now + timeout
        self.error: str | None = None
        self.finished: float | None = None
        self.machine = None
        self.component = 1
        self.capacity: int | None = None
        self.autopilot: int | None = None
        self.upload_note: str | None = None
        self._heartbeat_asked = -math.inf
        self._param_queue = list(self.params)
        self._param_sent = 0.0
        self._param_tries = 0

    @property
    def done(self) -> bool:
        return self.finished is not None

    def _fail(self, now: float, message: str) -> list:
        self.error, self.finished, self.phase = message, now, "failed"
        self._report(0, 1)
        return []

    def _report(self, done: int, total: int) -> None:
        if self.progress:
            self.progress(self.robot.name, self.phase, done, total)

    def _where(self) -> str:
        return f"{self.robot.name} (sysid {self.robot.sysid}, {self.robot.connection})"

    def feed(self, msg, now: float) -> list:
        if self.done:
            return []
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            found = re.search(r"Only (\d+) items are supported", msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace"))
            if found:
                self.capacity = int(found.group(1))
                if self.phase == "no_space":
                    return self._no_space(now)
            return []
        if kind == "HEARTBEAT" and msg.autopilot != mav.MAV_AUTOPILOT_INVALID:
            out = self._heartbeat(msg, now)
            if out is not None:
                return out
        if self.phase == "params" and kind == "PARAM_VALUE":
            return self._param_value(msg, now)
        if self.phase in ("upload", "verify") and self.machine is not None:
            out = self.machine.feed(msg, now)
            return out + self._advance(now)
        return []

    def _heartbeat(self, msg, now: float) -> list | None:
        if self.phase in ("heartbeat", "initialising", "params"):
            if msg.type != mav.MAV_TYPE_GROUND_ROVER and not self.any_vehicle:
                return self._fail(now, f"{self._where()} is not a ground rover (MAV_TYPE {msg.type}); use --any-vehicle")
            armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and msg.custom_mode == ROVER_AUTO and not self.force:
                return self._fail(now, f"{self._where()} is armed in AUTO, driving the mission to be replaced; use --force")
        if self.phase == "heartbeat":
            self.component = msg.get_srcComponent()
            self.autopilot = msg.autopilot
            self.phase = "initialising"
            self.deadline = now + self.timeout
        if self.phase == "initialising":
            if msg.custom_mode == ROVER_INITIALISING:
                return []
            return self._start_params(now)
        return None

    def _start_params(self, now: float) -> list:
        self.phase = "params"
        return self._next_param(now)

    def _next_param(self, now: float) -> list:
        if not self._param_queue:
            return self._start_upload(now)
        name = self._param_queue[0]
        self._param_sent, self._param_tries = now, 0
        self._report(len(self.params) - len(self._param_queue), max(len(self.params), 1))
        return [self._param_set(name)]

    def _param_set(self, name: str):
        return mav.MAVLink_param_set_message(self.robot.sysid, self.component, name.encode(), float(self.params[name]),
                                             mav.MAV_PARAM_TYPE_REAL32)

    def _param_value(self, msg, now: float) -> list:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        name = name.rstrip("\x00")
        if not self._param_queue or name != self._param_queue[0]:
            return []
        want = float(self.params[name])
        if not math.isclose(msg.param_value, want, rel_tol=1e-6, abs_tol=1e-6):
            return self._fail(now, f"{self._where()} kept {name} = {msg.param_value:g}, not {want:g}")
        self._param_queue.pop(0)
        return self._next_param(now)

    def _start_upload(self, now: float) -> list:
        self.phase = "upload"
        self.machine = Upload(self.items, self.robot.sysid, self.component, gcs_system=GCS_SYSTEM,
                              window=self._window())
        self._report(0, len(self.items))
        return self.machine.start(now)

    def _advance(self, now: float) -> list:
        m = self.machine
        self._report(m.progress, len(self.items))
        if not m.done:
            return []
        if self.phase == "upload":
            if m.outcome.code == mav.MAV_MISSION_NO_SPACE:
                self.phase, self.deadline = "no_space", now + NO_SPACE_GRACE_S
                return [] if self.capacity is None else self._no_space(now)
            if not m.outcome.ok and m.outcome.code is not None:
                return self._fail(now, f"{self._where()}: upload refused: {m.outcome.message}")
            self.upload_note = None if m.outcome.ok else m.outcome.message
            self.phase = "verify"
            self.machine = Download(self.robot.sysid, self.component, gcs_system=GCS_SYSTEM, window=self._window())
            return self.machine.start(now)
        if not m.outcome.ok:
            note = f" (upload: {self.upload_note})" if self.upload_note else ""
            return self._fail(now, f"{self._where()}: read-back failed: {m.outcome.message}{note}")
        diff = compare(self.items, m.outcome.items)
        if diff is not None:
            return self._fail(now, f"{self._where()}: read-back does not match: {diff}")
        self.finished, self.phase = now, "verified"
        self._report(len(self.items), len(self.items))
        return []

    def _window(self) -> int:
        """Items (upload) and requests (read-back) in flight: several for ArduPilot, which stores any
        item it expects next and answers each MISSION_REQUEST_INT on its own, handling all that
        reached it in one scheduler loop; one at a time, as the spec says, for anything else."""
        return self.window if self.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA else 1

    def _ask_heartbeat(self, now: float) -> list:
        """MAV_CMD_REQUEST_MESSAGE(HEARTBEAT) every HEARTBEAT_REQUEST_S while waiting for the vehicle
        or for it to leave INITIALISING, so neither wait lasts a whole 1 Hz heartbeat period."""
        if now - self._heartbeat_asked < HEARTBEAT_REQUEST_S:
            return []
        self._heartbeat_asked = now
        return [mav.MAVLink_command_long_message(self.robot.sysid, 0, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                 mav.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)]

    def _no_space(self, now: float) -> list:
        return self._fail(now, f"{self._where()}: upload refused: "
                               f"{result_message(mav.MAV_MISSION_NO_SPACE, len(self.items), self.capacity)}")

    def tick(self, now: float) -> list:
        if self.done:
            return []
        if self.phase == "no_space" and now > self.deadline:
            return self._no_space(now)
        if self.phase == "heartbeat" and now > self.deadline:
            return self._fail(now, f"no HEARTBEAT from {self._where()} within {self.timeout:g} s")
        if self.phase == "initialising" and now > self.deadline:
            return self._fail(now, f"{self._where()} is still INITIALISING after {self.timeout:g} s")
        if self.phase in ("heartbeat", "initialising"):
            return self._ask_heartbeat(now)
        if self.phase == "params" and now - self._param_sent > PARAM_RETRY_S:
            self._param_tries += 1
            if self._param_tries > PARAM_RETRIES:
                return self._fail(now, f"{self._where()} has no parameter {self._param_queue[0]} (PARAM_SET not confirmed)")
            self._param_sent = now
            return [self._param_set(self._param_queue[0])]
        if self.phase in ("upload", "verify") and self.machine is not None:
            return self.machine.tick(now) + self._advance(now)
        return []

    def result(self) -> RobotResult:
        ok = self.phase == "verified"
        end = self.finished if self.finished is not None else time.monotonic()
        return RobotResult(self.robot.name, self.robot.sysid, len(self.items), "verified" if ok else "failed",
                           None if ok else (self.error or "did not finish"), end - self.started)


def signing_key(fleet: Fleet) -> bytes | None:
    """sha256 of the passphrase in the environment variable the fleet file names, or None."""
    if fleet.signing is None:
        return None
    phrase = os.environ.get(fleet.signing.key_env)
    if not phrase:
        raise InputError(f"{fleet.source}: signing.key_env: environment variable {fleet.signing.key_env} is not set")
    return hashlib.sha256(phrase.encode()).digest()


class Link:
    """One MAVLink connection: a 1 Hz ground-station HEARTBEAT and one receive loop for its jobs."""

    def __init__(self, connection: str, jobs: list[RobotJob], key: bytes | None):
        self.connection = connection
        self.jobs = {j.robot.sysid: j for j in jobs}
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT,
                                                   dialect="ardupilotmega", autoreconnect=False)
        except Exception as e:  # noqa: BLE001 - pymavlink raises many kinds for a bad endpoint
            self.conn = None
            for j in jobs:
                j._fail(time.monotonic(), f"cannot open {connection} for {j.robot.name}: {e}")
            return
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
        self._beat = 0.0
        self._stream = type(self.conn).__name__ in ("mavtcp", "mavtcpin")

    def _send(self, msgs: list) -> None:
        """Pack and send; on TCP the frames of one pass go out in a single write (fewer syscalls)."""
        mav = self.conn.mav
        frames = []
        for m in msgs:
            frames.append(m.pack(mav))
            mav.seq = (mav.seq + 1) % 256
        if not frames:
            return
        try:
            if self._stream:
                self.conn.write(b"".join(frames))
            else:
                for f in frames:
                    self.conn.write(f)
        except OSError:
            pass

    @property
    def done(self) -> bool:
        return self.conn is None or all(j.done for j in self.jobs.values())

    def fileno(self) -> int | None:
        fd = getattr(self.conn, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    def service(self, now: float) -> None:
        """Send the 1 Hz heartbeat, dispatch every message waiting, tick every job."""
        if now - self._beat >= 1.0:
            self._beat = now
            self._send([mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      mav.MAV_STATE_ACTIVE, 3)])
        while True:
            try:
                data = self.conn.recv(65536)
            except (OSError, ConnectionError):
                data = b""
            msgs = self.conn.mav.parse_buffer(data) if data else None
            if not msgs:
                if not data:
                    break
                continue
            out = []
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    continue
                job = self.jobs.get(msg.get_srcSystem())
                if job is not None:
                    out += job.feed(msg, time.monotonic())
            self._send(out)
        for job in self.jobs.values():
            self._send(job.tick(time.monotonic()))

    def close(self) -> None:
        now = time.monotonic()
        for j in self.jobs.values():
            if not j.done:
                j._fail(now, f"{j._where()}: gave up after {now - j.started:.0f} s")
        if self.conn is not None:
            self.conn.close()


def run_links(links: list[Link], stop_at: float) -> None:
    """One receive loop over every link: select on their sockets, service the ready ones (and all
    of them every few milliseconds, for timeouts and heartbeats)."""
    try:
        live = [link for link in links if link.conn is not None]
        while live and time.monotonic() < stop_at:
            fds = [link.fileno() for link in live]
            if all(fd is not None for fd in fds):
                select.select(fds, [], [], 0.005)
            else:
                time.sleep(0.002)
            now = time.monotonic()
            for link in live:
                link.service(now)
            live = [link for link in live if not link.done]
    finally:
        for link in links:
            link.close()


def upload_fleet(fleet: Fleet, missions: dict[str, list[MissionItem]], timeout: float = 10.0,
                 any_vehicle: bool = False, force: bool = False, params: dict[str, float] | None = None,
                 progress: Progress | None = None, limit_s: float = 600.0,
                 window: int = ARDUPILOT_WINDOW) -> list[RobotResult]:
    """Upload every robot's mission concurrently and prove each by reading it back. One robot
    failing never stops the others; results come in the fleet's order. `window`: items and
    requests in flight to an ArduPilot vehicle (1: one at a time)."""
    key = signing_key(fleet)
    now = time.monotonic()
    jobs = [RobotJob(r, missions[r.name], params or {}, timeout, any_vehicle, force, progress, now, window)
            for r in fleet.robots]
    by_conn: dict[str, list[RobotJob]] = {}
    for j in jobs:
        by_conn.setdefault(j.robot.connection, []).append(j)
    links = [Link(c, js, key) for c, js in by_conn.items()]
    run_links(links, now + limit_s)
    return [j.result() for j in jobs]
