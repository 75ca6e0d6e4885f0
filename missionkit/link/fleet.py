"""Upload to n vehicles at once: one receive loop over every connection, dispatching by source
system to per-vehicle jobs (heartbeat checks, parameters, upload, read-back), each a state machine
that starts the whole transfer again when it failed in a way a new attempt can mend."""
from __future__ import annotations

import errno
import hashlib
import math
import os
import re
import select
import socket
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from missionkit.errors import InputError  # noqa: E402
from missionkit.fleet import Fleet, Robot, parse_connection  # noqa: E402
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
RETRIES = 2
CONNECT_RETRY_S = 0.5
SEND_BUFFER_MAX = 1 << 16

# A new attempt cannot mend these: the vehicle answered for good, or a new attempt would overwrite
# another ground station's upload (DENIED) rather than wait for it.
FINAL_CODES = {
    mav.MAV_MISSION_DENIED: "another ground station is uploading to it and a retry would overwrite its mission; "
                            "upload again with --robots once it is done",
    mav.MAV_MISSION_UNSUPPORTED_FRAME: "the same items would be refused again",
    mav.MAV_MISSION_INVALID: "the same items would be refused again",
    **{code: "the same items would be refused again"
       for code in range(mav.MAV_MISSION_INVALID_PARAM1, mav.MAV_MISSION_INVALID_PARAM7 + 1)},
}
WAITED = "it had --timeout to answer"

Progress = Callable[[str, str, int, int], None]


@dataclass(frozen=True)
class RobotResult:
    """One robot's upload: `verified` only when the read-back matched what was sent; `attempts`
    counts the transfers started (1 + the retries used)."""

    robot: str
    sysid: int
    items: int
    result: str
    error: str | None
    seconds: float
    attempts: int = 1

    def as_dict(self) -> dict:
        return {"robot": self.robot, "sysid": self.sysid, "items": self.items, "result": self.result,
                "error": self.error, "seconds": round(self.seconds, 3), "attempts": self.attempts}


class RobotJob:
    """Everything done for one robot, in order: wait for a HEARTBEAT, check the vehicle, wait out
    INITIALISING, set parameters, upload, download and compare. Fed messages from its sysid.

    A transfer that fails in a way a new attempt can mend (the vehicle cancelled or stopped
    answering, rebooted, the link dropped, the read-back differs) starts again from the HEARTBEAT
    wait, up to `retries` times; anything else ends the job at once."""

    def __init__(self, robot: Robot, items: list[MissionItem], params: dict[str, float], timeout: float,
                 any_vehicle: bool, force: bool, progress: Progress | None, now: float,
                 window: int = ARDUPILOT_WINDOW, retries: int = RETRIES, signed: bool = False,
                 check_only: bool = False):
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.robot = robot
        self.check_only = check_only
        self.window = window
        self.retries = retries
        self.signed = signed
        self.items = items
        self.params = dict(params)
        self.timeout = timeout
        self.any_vehicle = any_vehicle
        self.force = force
        self.progress = progress
        self.started = now
        self.error: str | None = None
        self.finished: float | None = None
        self.autopilot: int | None = None
        self.attempts = 1
        self.failures: list[str] = []
        self.link_note: str | None = None
        self.vehicle_signs = False
        self._begin(now)

    def _begin(self, now: float) -> None:
        """A fresh attempt: everything from the HEARTBEAT wait on."""
        self.phase = "heartbeat"
        self.deadline = now + self.timeout
        self.machine: Upload | Download | None = None
        self.component = 1
        self.capacity: int | None = None
        self.upload_note: str | None = None
        self._heartbeat_asked = -math.inf
        self._param_queue = list(self.params)
        self._param_sent = 0.0
        self._param_tries = 0

    @property
    def done(self) -> bool:
        return self.finished is not None

    def _retry(self, now: float, message: str) -> list:
        """This attempt failed in a way a new one can mend: start again, or end after the last."""
        if self.vehicle_signs and not self.signed:
            return self._give_up(now, f"{message}; the vehicle signs its messages and probably ignores unsigned "
                                      "ones: add signing: {key_env: NAME} to the fleet file",
                                 "the next attempt would be ignored too")
        if self.attempts > self.retries:
            return self._end(now, message, "--retries 0" if self.retries == 0 else None)
        self.failures.append(message)
        self.attempts += 1
        self._begin(now)
        if self.progress:
            self.progress(self.robot.name, f"attempt {self.attempts}", 0, 1)
        return []

    def _give_up(self, now: float, message: str, why: str) -> list:
        """A failure no new attempt can mend."""
        return self._end(now, message, f"{'the last ' if self.attempts > 1 else ''}not retried: {why}")

    def _end(self, now: float, message: str, note: str | None) -> list:
        """Fail for good; the error says how many attempts were made and how the one before ended."""
        n = self.attempts
        parts = [f"{n} attempt{'s' if n > 1 else ''}"] + ([note] if note else [])
        history = ""
        if self.failures and self._short(self.failures[-1]) != self._short(message):
            history = f"; attempt {n - 1}: {self._short(self.failures[-1])}"
        self.error = f"{message} ({', '.join(parts)}{history})"
        self.finished, self.phase = now, "failed"
        self._report(0, 1)
        return []

    def _short(self, message: str) -> str:
        prefix = f"{self._where()}: "
        return message[len(prefix):] if message.startswith(prefix) else message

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
            self.vehicle_signs = bool(msg.get_header().incompat_flags & mav.MAVLINK_IFLAG_SIGNED)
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
                return self._give_up(now, f"{self._where()} is not a ground rover (MAV_TYPE {msg.type}); use --any-vehicle",
                                     "the vehicle will not change")
            armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and msg.custom_mode == ROVER_AUTO and not self.force:
                return self._give_up(now, f"{self._where()} is armed in AUTO, driving the mission to be replaced; "
                                          "use --force", "the vehicle is driving")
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
            return self._give_up(now, f"{self._where()} kept {name} = {msg.param_value:g}, not {want:g}",
                                 "the vehicle refuses that value")
        self._param_queue.pop(0)
        return self._next_param(now)

    def _start_upload(self, now: float) -> list:
        if self.check_only:
            self.phase = "verify"
            self.machine = Download(self.robot.sysid, self.component, gcs_system=GCS_SYSTEM, window=self._window())
            return self.machine.start(now)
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
            code = m.outcome.code
            if code == mav.MAV_MISSION_NO_SPACE:
                self.phase, self.deadline = "no_space", now + NO_SPACE_GRACE_S
                return [] if self.capacity is None else self._no_space(now)
            if not m.outcome.ok and code is not None:
                message = f"{self._where()}: upload refused: {m.outcome.message}"
                if code in FINAL_CODES or code not in (mav.MAV_MISSION_OPERATION_CANCELLED, mav.MAV_MISSION_ERROR,
                                                       mav.MAV_MISSION_UNSUPPORTED):
                    return self._give_up(now, message, FINAL_CODES.get(code, "the vehicle refused it"))
                # UNSUPPORTED too: ArduPilot answers it to every mission message just after booting
                return self._retry(now, message)
            self.upload_note = None if m.outcome.ok else m.outcome.message
            self.phase = "verify"
            self.machine = Download(self.robot.sysid, self.component, gcs_system=GCS_SYSTEM, window=self._window())
            return self.machine.start(now)
        if not m.outcome.ok:
            note = f" (upload: {self.upload_note})" if self.upload_note else ""
            return self._retry(now, f"{self._where()}: read-back failed: {m.outcome.message}{note}")
        diff = compare(self.items, m.outcome.items)
        if self.check_only:
            self.finished, self.phase = now, "matches" if diff is None else "differs"
            self.error = None if diff is None else diff
            return []
        if diff is not None:
            return self._retry(now, f"{self._where()}: read-back does not match: {diff}")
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
        if self.capacity == 0:
            # "Only 0 items are supported": INITIALISING after all (a late HEARTBEAT from before a reboot)
            return self._retry(now, f"{self._where()}: upload refused: the vehicle was still initialising "
                                    "(NO_SPACE, 'Only 0 items are supported')")
        return self._give_up(now, f"{self._where()}: upload refused: "
                                  f"{result_message(mav.MAV_MISSION_NO_SPACE, len(self.items), self.capacity)}",
                             "the mission does not fit")

    def link_up(self) -> None:
        """The connection opened (again): ask for a HEARTBEAT at once."""
        self._heartbeat_asked = -math.inf

    def link_lost(self, now: float, reason: str) -> list:
        """The connection dropped (say, the vehicle rebooted): a transfer under way is lost with it;
        the HEARTBEAT waits go on, as the link may come back within them."""
        if self.done or self.phase in ("heartbeat", "initialising"):
            return []
        return self._retry(now, f"{self._where()}: connection lost during {self.phase}: {reason}")

    def tick(self, now: float) -> list:
        if self.done:
            return []
        if self.phase == "no_space" and now > self.deadline:
            return self._no_space(now)
        if self.phase == "heartbeat" and now > self.deadline:
            note = f": {self.link_note}" if self.link_note else ""
            return self._give_up(now, f"no HEARTBEAT from {self._where()} within {self.timeout:g} s{note}", WAITED)
        if self.phase == "initialising" and now > self.deadline:
            return self._give_up(now, f"{self._where()} is still INITIALISING after {self.timeout:g} s", WAITED)
        if self.phase in ("heartbeat", "initialising"):
            return self._ask_heartbeat(now)
        if self.phase == "params" and now - self._param_sent > PARAM_RETRY_S:
            self._param_tries += 1
            if self._param_tries > PARAM_RETRIES:
                return self._give_up(now, f"{self._where()} has no parameter {self._param_queue[0]} "
                                          "(PARAM_SET not confirmed)", "the vehicle lacks it")
            self._param_sent = now
            return [self._param_set(self._param_queue[0])]
        if self.phase in ("upload", "verify") and self.machine is not None:
            return self.machine.tick(now) + self._advance(now)
        return []

    def stop(self, now: float) -> None:
        """The command's time is up: fail a job still running."""
        if not self.done:
            self._give_up(now, f"{self._where()}: gave up after {now - self.started:.0f} s", "out of time")

    def result(self) -> RobotResult:
        end = self.finished if self.finished is not None else time.monotonic()
        if self.check_only and self.phase in ("matches", "differs"):
            return RobotResult(self.robot.name, self.robot.sysid, len(self.items), self.phase, self.error,
                               end - self.started, self.attempts)
        ok = self.phase == "verified"
        return RobotResult(self.robot.name, self.robot.sysid, len(self.items), "verified" if ok else "failed",
                           None if ok else (self.error or "did not finish"), end - self.started, self.attempts)


def signing_key(fleet: Fleet) -> bytes | None:
    """sha256 of the passphrase in the environment variable the fleet file names, or None."""
    if fleet.signing is None:
        return None
    phrase = os.environ.get(fleet.signing.key_env)
    if not phrase:
        raise InputError(f"{fleet.source}: signing.key_env: environment variable {fleet.signing.key_env} is not set")
    return hashlib.sha256(phrase.encode()).digest()


def _reason(err: int | OSError) -> str:
    """'connection refused', 'connection reset by peer', … for an errno or a socket error."""
    code = err if isinstance(err, int) else err.errno
    text = os.strerror(code) if code else str(err)
    return text[:1].lower() + text[1:]


class TcpFile(mavutil.mavfile):
    """pymavlink's mavfile (parser, signing) on a TCP socket that `Link` connected without
    blocking. A connection closed or reset by the vehicle sets `lost` (pymavlink's own mavtcp
    prints to stdout, and without autoreconnect goes on reading the closed socket)."""

    def __init__(self, sock: socket.socket, address: str):
        self.port = sock
        self.lost: str | None = None
        self._pending = b""
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        mavutil.set_dialect("ardupilotmega")
        super().__init__(sock.fileno(), address, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT)

    def recv(self, n: int | None = None) -> bytes:
        try:
            data = self.port.recv(n or 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as e:
            self.lost = _reason(e)
            return b""
        if not data:
            self.lost = "the vehicle closed the connection"
        return data

    def write(self, buf: bytes) -> None:
        """Send what the socket takes now, keep the rest for `flush` (dropped, as a full radio
        link would, once SEND_BUFFER_MAX bytes wait)."""
        if len(self._pending) < SEND_BUFFER_MAX:
            self._pending += buf
        self.flush()

    def flush(self) -> None:
        if not self._pending or self.lost:
            return
        try:
            sent = self.port.send(self._pending)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            self.lost = _reason(e)
            return
        self._pending = self._pending[sent:]

    def close(self) -> None:
        self.port.close()


def _resolve(host: str, port: int) -> Future:
    """getaddrinfo without blocking the loop: at once for an address, on a daemon thread for a
    name (a slow resolver then holds up only this link)."""
    found: Future = Future()
    try:
        found.set_result(socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_NUMERICHOST))
        return found
    except OSError:
        pass

    def lookup() -> None:
        try:
            found.set_result(socket.getaddrinfo(host, port, type=socket.SOCK_STREAM))
        except OSError as e:
            found.set_exception(e)

    threading.Thread(target=lookup, name=f"resolve {host}", daemon=True).start()
    return found


class Link:
    """One MAVLink connection: a 1 Hz ground-station HEARTBEAT and one receive loop for its jobs.

    A TCP link connects without blocking, so n absent vehicles cost one --timeout, not n: a
    refused connection is tried again every CONNECT_RETRY_S (a vehicle may be starting) until its
    jobs give up, and one the vehicle closes (a reboot) is opened again the same way."""

    def __init__(self, connection: str, jobs: list[RobotJob], key: bytes | None):
        self.connection = connection
        self.jobs = {j.robot.sysid: j for j in jobs}
        self.key = key
        self.conn = None
        self._beat = 0.0
        self._stream = False
        self._tcp: tuple[str, int] | None = None
        self._address: Future | None = None
        self._sock: socket.socket | None = None
        self._next_try = 0.0
        self._tries = 0
        self._why: str | None = None
        self._rejected = 0
        self._drops = 0
        scheme, host, port = parse_connection(connection)
        if scheme == "tcp":
            self._tcp = (host, port)
            self._address = _resolve(host, port)
            return
        try:
            conn = mavutil.mavlink_connection(connection, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT,
                                              dialect="ardupilotmega", autoreconnect=False)
        except Exception as e:  # noqa: BLE001 - pymavlink raises many kinds for a bad endpoint
            for j in jobs:
                j._give_up(time.monotonic(), f"cannot open {connection} for {j.robot.name}: {e}", "the endpoint is unusable")
            return
        self._opened(conn)

    def _opened(self, conn) -> None:
        self.conn = conn
        if self.key is not None:
            conn.setup_signing(self.key, sign_outgoing=True, allow_unsigned_callback=self._reject)
        self._stream = isinstance(conn, (TcpFile, mavutil.mavtcp, mavutil.mavtcpin))
        self._beat = 0.0
        self._why = None
        for j in self.jobs.values():
            j.link_up()

    def _reject(self, _mav, _msgid: int) -> bool:
        """Count (and refuse) unsigned messages on a signed link, to say so if no HEARTBEAT comes."""
        self._rejected += 1
        return False

    def _note(self) -> str | None:
        """Why no HEARTBEAT came, as far as the link knows."""
        if self.conn is None:
            if self._why is None:
                return "the TCP connection was not established (no answer)"
            return f"{self._why}, {self._tries} tr{'ies' if self._tries != 1 else 'y'}"
        signing = self.conn.mav.signing
        wrong = signing.badsig_count + self._rejected
        if self.key is not None and wrong:
            return (f"{wrong} messages were unsigned or signed with another key (check the fleet file's "
                    "signing.key_env)")
        if self._drops:
            return f"connected, but the far end closed the connection {self._drops} time{'s' if self._drops > 1 else ''}"
        return None

    def _connect(self, now: float) -> None:
        """One step of a non-blocking TCP connect: start one, or see how the one under way went."""
        if self._sock is None:
            if now < self._next_try or self._address is None or not self._address.done():
                return
            try:
                family, kind, proto, _, addr = self._address.result()[0]
            except OSError as e:
                self._why = f"cannot resolve {self._tcp[0]}: {e.strerror or e}"
                self._address = None
                return
            self._tries += 1
            sock = socket.socket(family, kind, proto)
            sock.setblocking(False)
            err = sock.connect_ex(addr)
            if err not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EALREADY):
                sock.close()
                self._why, self._next_try = _reason(err), now + CONNECT_RETRY_S
                return
            self._sock = sock
        if not select.select([], [self._sock], [], 0)[1]:
            return
        sock, self._sock = self._sock, None
        err = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if err:
            sock.close()
            self._why, self._next_try = _reason(err), now + CONNECT_RETRY_S
            return
        self._opened(TcpFile(sock, self.connection))

    def _lost(self, now: float, reason: str) -> None:
        self._drops += 1
        self.conn.close()
        self.conn = None
        self._why, self._next_try = reason, now + CONNECT_RETRY_S
        for j in self.jobs.values():
            j.link_lost(now, reason)

    def _send(self, msgs: list) -> None:
        """Pack and send; on TCP the frames of one pass go out in a single write (fewer syscalls)."""
        if self.conn is None:
            return
        mav_ = self.conn.mav
        frames = []
        for m in msgs:
            frames.append(m.pack(mav_))
            mav_.seq = (mav_.seq + 1) % 256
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
        return all(j.done for j in self.jobs.values())

    def read_fd(self) -> int | None:
        fd = getattr(self.conn, "fd", None) if self.conn is not None else None
        return fd if isinstance(fd, int) and fd >= 0 else None

    def write_fd(self) -> int | None:
        """The socket of a TCP connect under way (writable once it is decided)."""
        if self._sock is not None:
            return self._sock.fileno()
        if isinstance(self.conn, TcpFile) and self.conn._pending:
            return self.conn.fd
        return None

    def service(self, now: float) -> None:
        """Connect if need be, send the 1 Hz heartbeat, dispatch every message waiting, tick every job."""
        if self.conn is None and self._tcp is not None:
            self._connect(now)
        if self.conn is not None:
            self._receive(now)
        note = self._note()
        for job in self.jobs.values():
            job.link_note = note
            self._send(job.tick(time.monotonic()))
        if isinstance(self.conn, TcpFile):
            self.conn.flush()
            if self.conn.lost:
                self._lost(now, self.conn.lost)

    def _receive(self, now: float) -> None:
        if now - self._beat >= 1.0:
            self._beat = now
            self._send([mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      mav.MAV_STATE_ACTIVE, 3)])
        while self.conn is not None:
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

    def close(self) -> None:
        now = time.monotonic()
        for j in self.jobs.values():
            j.stop(now)
        if self.conn is not None:
            self.conn.close()
        if self._sock is not None:
            self._sock.close()


def run_links(links: list[Link], stop_at: float) -> None:
    """One receive loop over every link: select on their sockets (and on TCP connects under
    way), service them all every few milliseconds, for timeouts and heartbeats."""
    try:
        live = [link for link in links if not link.done]
        while live and time.monotonic() < stop_at:
            reads = [fd for fd in (link.read_fd() for link in live) if fd is not None]
            writes = [fd for fd in (link.write_fd() for link in live) if fd is not None]
            if reads or writes:
                select.select(reads, writes, [], 0.005)
            else:
                time.sleep(0.005)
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
                 window: int = ARDUPILOT_WINDOW, retries: int = RETRIES,
                 check_only: bool = False) -> list[RobotResult]:
    """Upload every robot's mission concurrently and prove each by reading it back. One robot
    failing never stops the others; results come in the fleet's order. `window`: items and
    requests in flight to an ArduPilot vehicle (1: one at a time); `retries`: new attempts, from
    MISSION_COUNT on, for a robot whose transfer failed in a way a new attempt can mend.
    With `check_only`, nothing is uploaded: the parameters are set, the mission on board is read
    back and compared, and each result is `matches` or `differs` (the difference in `error`)."""
    key = signing_key(fleet)
    now = time.monotonic()
    jobs = [RobotJob(r, missions[r.name], params or {}, timeout, any_vehicle, force, progress, now, window,
                     retries, signed=key is not None, check_only=check_only)
            for r in fleet.robots]
    by_conn: dict[str, list[RobotJob]] = {}
    for j in jobs:
        by_conn.setdefault(j.robot.connection, []).append(j)
    links = [Link(c, js, key) for c, js in by_conn.items()]
    run_links(links, now + limit_s)
    return [j.result() for j in jobs]
