"""MockRover: one ArduPilot-Rover-like MAVLink vehicle (one sysid, compid 1) on a TCP or UDP port, behaving
by default as ArduRover 4.7 SITL was measured to (boot timeline, telemetry, mission and parameter protocols)."""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping, NamedTuple

from sitl import items as it
from sitl import navigation as nav
from sitl import vehicle_state as vs
from sitl.faults import Faults, FaultLine
from sitl.mission import MissionConfig, MissionServer
from sitl.params import READ_ONLY, SYSID_NAMES, ParamTable
from sitl.rover_model import RoverModel, varied
from sitl.transport import Hub, Peer
from sitl.wire import Message, Packer, mavlink2 as m, text

COMPID = 1
LOOP_HZ = 50.0           # SCHED_LOOP_RATE of Rover 4.7 SITL: one lockstep upload item per 20 ms
CAPACITY = 655           # items, home included: "Only 655 items are supported"
TIMES = vs.BootTimes()   # the measured boot timeline
DEFAULT_HOME = (46.3368, 3.4304, 250.0)
_LOG_MAX = 100_000
_CONNECT_POLL_S = 0.01
_NO_INDEX = 65535        # param_index of a PARAM_VALUE that answers a read by name, or notifies a change

HEARTBEAT, SYS_STATUS, SYSTEM_TIME, GPS_RAW_INT = 0, 1, 2, 24
GLOBAL_POSITION_INT, MISSION_CURRENT, AUTOPILOT_VERSION, EKF_STATUS_REPORT, HOME_POSITION = 33, 42, 148, 193, 242
ATTITUDE, LOCAL_POSITION_NED, VFR_HUD, SIM_STATE, SIMSTATE = 30, 32, 74, 108, 164
# What SERIAL0 streams (at telemetry_hz, 1 Hz like SITL) once INITIALISING is over; HEARTBEAT from the start.
STREAMED = (HEARTBEAT, SYS_STATUS, SYSTEM_TIME, GPS_RAW_INT, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT,
            MISSION_CURRENT, VFR_HUD, SIMSTATE, EKF_STATUS_REPORT)
# What MAV_CMD_REQUEST_MESSAGE and MAV_CMD_SET_MESSAGE_INTERVAL accept (others: MAV_RESULT_FAILED).
REQUESTABLE = frozenset(STREAMED + (AUTOPILOT_VERSION, HOME_POSITION, SIM_STATE))
# REQUEST_DATA_STREAM: the messages each stream carries (of those this vehicle has), as measured on SITL.
DATA_STREAMS = {m.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT),
                m.MAV_DATA_STREAM_POSITION: (LOCAL_POSITION_NED, GLOBAL_POSITION_INT),
                m.MAV_DATA_STREAM_EXTRA1: (ATTITUDE, SIMSTATE), m.MAV_DATA_STREAM_EXTRA2: (VFR_HUD,),
                m.MAV_DATA_STREAM_EXTRA3: (SYSTEM_TIME, EKF_STATUS_REPORT)}
PHYSICS_DT = 0.02        # vehicle seconds per physics step (the 50 Hz scheduler)
_BATCH_WALL_S = 0.004    # at a high speedup, physics steps are run in batches at most this far apart (wall)
_POS_IGNORE, _VEL_IGNORE, _ACC_IGNORE = 0x7, 0x38, 0x1C0
_YAW_IGNORE, _YAW_RATE_IGNORE = 0x400, 0x800
FLIGHT_SW_VERSION = 0x04070000   # 4.7.0, FIRMWARE_VERSION_TYPE_DEV, as AUTOPILOT_VERSION reports it
CAPABILITIES = 61935             # AUTOPILOT_VERSION.capabilities of ArduRover 4.7 SITL


class Received(NamedTuple):
    """A message the vehicle got (after incoming faults), whoever it was addressed to, and the
    scheduler loop that handled it (counted from 1; 0 without a loop rate)."""

    time: float
    type: str
    sysid: int
    compid: int
    seq: int
    loop: int = 0


class Sent(NamedTuple):
    """A message the vehicle packed for one link, and what the outgoing faults did with it."""

    time: float
    peer: int
    seq: int
    type: str
    fate: str


@dataclass
class _Link:
    packer: Packer
    out: FaultLine
    inp: FaultLine


class MockRover:
    """An ArduPilot Rover stand-in: telemetry, parameters, commands and the mission protocol.

    Timers and the boot timeline default to what ArduRover 4.7 SITL does at speedup 1 (`TIMES`): on TCP
    it boots when the first ground station connects (`boot_on_connect`, as SITL's SERIAL0 waits for
    one); for `mission_unsupported_s` every mission request gets MISSION_ACK UNSUPPORTED; the first
    HEARTBEAT comes at `first_heartbeat_s`; INITIALISING (NO_SPACE, "Only 0 items are supported") lasts
    `init_seconds`, then `initial_mode` (MANUAL) and the telemetry streams start; a 3-D fix at
    `gps_fix_s` and the home `home_delay_s` later (item 0 reads back 0, 0, 0 before); arming allowed
    from `prearm_s`; EKF absolute position at `ekf_ready_s`. Shorten them for tests. Faults are seeded and per direction.
    Thread-safe views (`mission_items`, `params`, `uploads_started`, `received`, `sent`) are for tests.

    Incoming messages are handled once per scheduler loop, `loop_hz` times a second (50, Rover's
    SCHED_LOOP_RATE): what arrives between two loops waits for the next one, so a lockstep upload
    moves one item per loop, as on ArduPilot. `loop_hz=0` handles each at once.

    It drives: a kinematic bicycle (`model`, from the fleet file's `vehicle` limits, varied per sysid
    from `seed`) starting at `home` facing `heading_deg`, navigated as Rover 4.7 does in AUTO (the
    uploaded mission) and GUIDED (SET_POSITION_TARGET_*), stopped in other modes (sitl/navigation.py).
    Everything runs on the vehicle clock, `speedup` times wall time (time_boot_ms, scheduler, timers,
    50 Hz physics); SIMSTATE / SIM_STATE carry the truth, GLOBAL_POSITION_INT the estimate.

    Telemetry is built in one place (`_message`) and sent by one per-message scheduler (`_streams`),
    which MAV_CMD_SET_MESSAGE_INTERVAL adjusts (for every link at once, where ArduPilot keeps
    one schedule per link).
    """

    def __init__(
        self,
        connection: str = "tcp:127.0.0.1:0",
        *,
        sysid: int = 1,
        home: tuple[float, float, float] = DEFAULT_HOME,
        init_seconds: float = TIMES.init_s,
        first_heartbeat_s: float | None = None,
        gps_fix_s: float = TIMES.gps_fix_s,
        home_delay_s: float = TIMES.home_delay_s,
        prearm_s: float = TIMES.prearm_s,
        ekf_ready_s: float = TIMES.ekf_ready_s,
        mission_unsupported_s: float = TIMES.mission_unsupported_s,
        boot_on_connect: bool = True,
        set_mode_ack: bool = False,
        initial_mode: int = vs.MANUAL,
        capacity: int = CAPACITY,
        request_int: bool = False,
        item_resend_s: float = 1.0,
        upload_timeout_s: float = 8.0,
        answer_legacy_request_with_int: bool = False,
        telemetry_hz: float = 1.0,
        armed_auto: bool = False,
        reboot_after_items: int | None = None,
        reboot_seconds: float = 1.0,
        seed: int | str = 0,
        loss_in: float = 0.0,
        loss_out: float = 0.0,
        duplicate_in: float = 0.0,
        duplicate_out: float = 0.0,
        reorder_in: float = 0.0,
        reorder_out: float = 0.0,
        latency_in_s: float = 0.0,
        latency_out_s: float = 0.0,
        params: Mapping[str, float] | None = None,
        param_errors: bool = False,
        hub: Hub | None = None,
        signing_key: bytes | None = None,
        mav_type: int = 10,
        loop_hz: float = LOOP_HZ,
        heading_deg: float = 0.0,
        vehicle: Any = None,
        model: RoverModel | None = None,
        speedup: float = 1.0,
    ) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {sysid}")
        if not (loop_hz >= 0 and math.isfinite(loop_hz)):
            raise ValueError(f"loop_hz must be a finite rate >= 0, got {loop_hz}")
        if initial_mode not in vs.SETTABLE_MODES:
            raise ValueError(f"initial_mode {initial_mode} is not a Rover mode number")
        if not (speedup > 0 and math.isfinite(speedup)):
            raise ValueError(f"speedup must be a finite number > 0, got {speedup}")
        if first_heartbeat_s is None:
            first_heartbeat_s = min(TIMES.first_heartbeat_s, init_seconds / 2)
        self.times = vs.BootTimes(init_s=init_seconds, first_heartbeat_s=first_heartbeat_s,
                                  mission_unsupported_s=min(mission_unsupported_s, init_seconds),
                                  gps_fix_s=gps_fix_s, home_delay_s=home_delay_s, prearm_s=prearm_s,
                                  ekf_ready_s=ekf_ready_s)
        self._lock = threading.RLock()
        self._sysid = sysid
        self.home_position = home
        self.init_seconds = init_seconds
        self.boot_on_connect = boot_on_connect
        self.set_mode_ack = set_mode_ack
        self.initial_mode = initial_mode
        self.telemetry_period = 1.0 / telemetry_hz
        self.armed_auto = armed_auto
        self.reboot_after_items = reboot_after_items
        self.reboot_seconds = reboot_seconds
        self.seed = seed
        self.param_errors = param_errors
        self.faults_in = Faults(loss_in, duplicate_in, reorder_in, latency_in_s)
        self.faults_out = Faults(loss_out, duplicate_out, reorder_out, latency_out_s)
        self._params = ParamTable({**{n: sysid for n in SYSID_NAMES}, "INITIAL_MODE": initial_mode, **(params or {})})
        self._mission = MissionServer(self, MissionConfig(
            capacity, request_int, item_resend_s, upload_timeout_s, answer_legacy_request_with_int))
        self.signing_key = signing_key if hub is None else hub.signing_key
        self.mav_type = mav_type
        self._hub = hub if hub is not None else Hub(connection, signing_key)
        self._links: dict[Peer, _Link] = {}
        self._received: deque[Received] = deque(maxlen=_LOG_MAX)
        self._sent: deque[Sent] = deque(maxlen=_LOG_MAX)
        self._mode = vs.INITIALISING
        self._armed = False
        self._current_seq = 0
        self._speedup = float(speedup)
        self._wall0 = self._veh0 = time.monotonic()
        self._boot_time = self._now = self._clock()
        base = model if model is not None else (RoverModel.from_vehicle(vehicle) if vehicle is not None else RoverModel())
        self.model = varied(base, seed, sysid) if model is None else model
        home_e7 = (round(home[0] * 1e7), round(home[1] * 1e7))
        self._driver = nav.Driver(self.model, self._param_or, home_e7, heading_deg, seed=f"{seed}:{sysid}")
        self._physics_t = self._now
        self._init_until = self._now + init_seconds
        self._awaiting_connection = False
        self._home_announced = False
        self._silent_until: float | None = None
        self._reboot_at: float | None = None
        self._rebooted_on_items = False
        self._intervals: dict[int, float] = {}
        self._due: dict[int, float] = {}
        self._texts_after_reply: list[tuple[int, str]] = []
        self._total_notice = False
        self._started = False
        self._loop_period = 1.0 / loop_hz if loop_hz else 0.0
        self._epoch = self._now
        self._input_since: float | None = None
        self._loops = 0

    # --- lifecycle --------------------------------------------------------------------------------

    def start(self) -> MockRover:
        """Serve on the background I/O thread and boot: at once, or on TCP with boot_on_connect when
        the first ground station connects."""
        with self._lock:
            if not self._started:
                self._started = True
                self._now = self._clock()
                self._awaiting_connection = self.boot_on_connect and self._hub.kind == "tcp"
                if not self._awaiting_connection:
                    self._boot(self._now)
                self._hub.attach(self)
        self._hub.start()
        return self

    def stop(self) -> None:
        """Stop serving; the sockets close when the last vehicle on them stops."""
        with self._lock:
            self._started = False
        if self._hub.detach(self) == 0:
            self._hub.stop()

    def __enter__(self) -> MockRover:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def reboot(self) -> None:
        """Go silent for reboot_seconds, lose any upload in progress, then boot again."""
        with self._lock:
            self._reboot(self._clock())

    # --- vehicle time -----------------------------------------------------------------------------

    def _clock(self) -> float:
        """Vehicle time now: wall time scaled by the speedup (time_boot_ms and every timer run on it)."""
        return self._veh0 + (time.monotonic() - self._wall0) * self._speedup

    def _vehicle_time(self, wall: float) -> float:
        return self._veh0 + (wall - self._wall0) * self._speedup

    def _wall_time(self, vehicle: float) -> float:
        return self._wall0 + (vehicle - self._veh0) / self._speedup

    @property
    def speedup(self) -> float:
        """How many times faster than wall time the vehicle's clock runs (SITL's --speedup)."""
        return self._speedup

    @speedup.setter
    def speedup(self, value: float) -> None:
        """Change the speedup from now on (a mock convenience: SITL fixes it at start)."""
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"speedup must be a finite number > 0, got {value}")
        with self._lock:
            now_wall = time.monotonic()
            self._veh0, self._wall0, self._speedup = self._vehicle_time(now_wall), now_wall, float(value)

    @property
    def truth(self) -> nav.RoverState:
        """The simulated rover's true state (metres north/east of home, yaw, speed, steering)."""
        with self._lock:
            return self._driver.state

    # --- read-only views --------------------------------------------------------------------------

    @property
    def sysid(self) -> int:
        """The MAVLink system id in use (a new MAV_SYSID takes effect at reboot)."""
        return self._sysid

    @property
    def booted(self) -> bool:
        """False while waiting for the first connection (boot_on_connect on TCP)."""
        with self._lock:
            return self._started and not self._awaiting_connection

    @property
    def boot_seconds(self) -> float:
        """Seconds since the vehicle booted, on its own clock (time_boot_ms)."""
        with self._lock:
            return 0.0 if self._awaiting_connection else self._clock() - self._boot_time

    @property
    def loop_hz(self) -> float:
        """Scheduler loops a second that handle received messages (0: each at once)."""
        return 1.0 / self._loop_period if self._loop_period else 0.0

    @property
    def port(self) -> int:
        """The TCP or UDP port served."""
        return self._hub.port

    @property
    def connection(self) -> str:
        """The serving connection string (tcp:HOST:PORT or udp:HOST:PORT)."""
        return self._hub.connection

    @property
    def gcs_connection(self) -> str:
        """What a ground station passes to pymavlink to reach this vehicle (tcp: or udpout:)."""
        return self._hub.gcs_connection

    @property
    def mode(self) -> int:
        """The Rover mode number (custom_mode)."""
        with self._lock:
            return self._mode

    @property
    def armed(self) -> bool:
        """True when armed (HEARTBEAT base_mode has MAV_MODE_FLAG_SAFETY_ARMED)."""
        with self._lock:
            return self._armed

    @property
    def mission_items(self) -> list[it.Item]:
        """Stored items as the vehicle holds them (seq 0 as uploaded; downloads show home there)."""
        with self._lock:
            return list(self._mission.items)

    @property
    def params(self) -> Mapping[str, float]:
        """A snapshot of every parameter value."""
        with self._lock:
            values = self._params.as_dict()
            values["MIS_TOTAL"] = float(len(self._mission.items))
            return MappingProxyType(values)

    @property
    def uploads_started(self) -> int:
        """How many MISSION_COUNTs started an upload (restarts included)."""
        with self._lock:
            return self._mission.uploads_started

    @property
    def receiving(self) -> bool:
        """True while an upload is in progress."""
        with self._lock:
            return self._mission.receiving

    @property
    def received(self) -> list[Received]:
        """Every message delivered to the vehicle (after incoming faults), oldest first."""
        with self._lock:
            return list(self._received)

    @property
    def received_types(self) -> list[str]:
        """The message types of `received`."""
        return [r.type for r in self.received]

    @property
    def sent(self) -> list[Sent]:
        """Every message packed for a link, with its fate ('sent', 'lost', 'held', 'duplicated')."""
        with self._lock:
            return list(self._sent)

    # --- hub callbacks ----------------------------------------------------------------------------

    def on_message(self, peer: Peer, msg: Message, now: float) -> None:
        """A message arrived from `peer`: through the incoming faults, then handled."""
        with self._lock:
            if not self._started or self._silent_until is not None:
                return
            now = self._vehicle_time(now)
            self._drive(now)
            self._now = now
            if self._awaiting_connection:
                self._boot(now)
            link = self._link(peer)
            link.inp.push(msg, now)
            if self._loop_period:
                if self._input_since is None:
                    self._input_since = now
            else:
                self._drain_incoming(peer, link, now)

    def tick(self, now: float) -> None:
        """Timers: boot on connection, reboot, end of INITIALISING, home, delayed messages, mission
        timeouts, telemetry."""
        with self._lock:
            if not self._started:
                return
            now = self._vehicle_time(now)
            self._now = now
            if self._awaiting_connection:
                if not self._hub.peers():
                    return
                self._boot(now)
            if self._reboot_at is not None and now >= self._reboot_at:
                self._reboot_at = None
                self._reboot(now)
            if self._silent_until is not None:
                if now < self._silent_until:
                    return
                self._boot(now)
            if self._mode == vs.INITIALISING and now >= self._init_until:
                self._finish_init(now)
            if not self._home_announced and now >= self._home_time():
                self._home_announced = True
                self._broadcast(HOME_POSITION)
            self._drive(now)
            if now >= self._input_wake():
                self._input_since = None
                self._loops += 1 if self._loop_period else 0
                for peer, link in list(self._links.items()):
                    self._drain_incoming(peer, link, now)
            self._mission.tick(now)
            self._streams(now)
            for peer, link in list(self._links.items()):
                if peer.closed:
                    del self._links[peer]
                else:
                    self._flush(peer, link, now)

    def next_wake(self) -> float:
        """The earliest wall time `tick` has something to do (timers, delayed messages, telemetry,
        physics), from the vehicle-time schedule."""
        with self._lock:
            if not self._started:
                return math.inf
            if self._awaiting_connection:
                return self._wall_time(self._now) + _CONNECT_POLL_S
            return self._wall_time(self._vehicle_wake())

    def _vehicle_wake(self) -> float:
        """The earliest vehicle time `tick` has something to do."""
        if self._silent_until is not None:
            return self._silent_until
        times = list(self._due.values())
        if self._driving():
            times.append(self._physics_t + max(PHYSICS_DT, _BATCH_WALL_S * self._speedup))
        for t in (self._reboot_at, self._silent_until, self._mission.next_wake()):
            if t is not None:
                times.append(t)
        if self._mode == vs.INITIALISING:
            times.append(self._init_until)
        if not self._home_announced:
            times.append(self._home_time())
        times.append(self._input_wake())
        for link in self._links.values():
            t = link.out.next_due()
            if t is not None:
                times.append(t)
        return min(times)

    def _input_wake(self) -> float:
        """When the next received message is handled: at once without a loop rate, else at the
        first scheduler loop after it arrived (or after its added latency ends); the first loop runs
        one period after boot."""
        due = [] if self._input_since is None else [self._input_since]
        for link in self._links.values():
            t = link.inp.next_due()
            if t is not None and (t > 0.0 or not self._loop_period):
                due.append(t)
        if not due:
            return math.inf
        first = min(due)
        if not self._loop_period:
            return first
        loops = max(1, math.ceil((first - self._epoch) / self._loop_period))
        return self._epoch + loops * self._loop_period

    # --- MissionHost ------------------------------------------------------------------------------

    def reply(self, peer: Any, msg: Message) -> None:
        """Send one message on one link."""
        if self._silent_until is not None:
            return
        link = self._link(peer)
        seq, frame = link.packer.pack(msg)
        fate = link.out.push(frame, self._now)
        self._sent.append(Sent(self._now, peer.ordinal, seq, msg.get_type(), fate))
        self._flush(peer, link, self._now)

    def send_text(self, peer: Any | None, severity: int, message: str) -> None:
        """STATUSTEXT on one link, or on every link when peer is None."""
        msg = m.MAVLink_statustext_message(severity, text(message[:50]))
        for p in [peer] if peer is not None else self._hub.peers():
            self.reply(p, msg)

    def home(self) -> it.Item:
        """Seq 0 as downloads show it: the vehicle's home, or all zeros until the GPS fix sets it."""
        if not self._sensors().home_set:
            return it.Item(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)
        return it.home_item(*self.home_position)

    def protocol_ready(self) -> bool:
        """ArduPilot creates its mission protocol handlers on the first telemetry pass after boot."""
        return self._now - self._boot_time >= self.times.mission_unsupported_s

    def total_changed(self, total: int) -> None:
        """AP_Param notifies every link of MIS_TOTAL as items are appended or cut (not when the home
        is written into an empty mission)."""
        if total != 1:
            self._total_notice = True

    def mission_replaced(self) -> None:
        """A new mission (or none): MISSION_CURRENT goes out at once, as on ArduPilot."""
        self._broadcast(MISSION_CURRENT)

    def capacity_now(self) -> int:
        """No items fit before AP_Mission is initialised (hence NO_SPACE while INITIALISING)."""
        return 0 if self._mode == vs.INITIALISING else self._mission.config.capacity

    def mission_running(self) -> bool:
        """AP_Mission runs while in AUTO: MISSION_CLEAR_ALL then fails."""
        return self._mode == vs.AUTO

    def item_written(self, received_in_upload: int) -> bool:
        """Reboot once after reboot_after_items items of an upload; True if it did."""
        k = self.reboot_after_items
        if k is not None and not self._rebooted_on_items and received_in_upload >= k:
            self._rebooted_on_items = True
            self._reboot(self._now)
            return True
        return False

    # --- internals --------------------------------------------------------------------------------

    def go_silent(self) -> None:
        """Send nothing more on any link, now or later, while every connection stays open: a frozen vehicle,
        as a SIGSTOPped SITL is."""
        with self._lock:
            self.faults_out = Faults(1.0, 0.0, 0.0, 0.0)
            for link in self._links.values():
                link.out = FaultLine(self.faults_out, "silent")

    def _link(self, peer: Peer) -> _Link:
        link = self._links.get(peer)
        if link is None:
            base = f"{self.seed}:{self._sysid}:{peer.ordinal}"
            link = _Link(Packer(self._sysid, COMPID, self.signing_key), FaultLine(self.faults_out, base + ":out"),
                         FaultLine(self.faults_in, base + ":in"))
            self._links[peer] = link
        return link

    def _flush(self, peer: Peer, link: _Link, now: float) -> None:
        for frame in link.out.due(now):
            self._hub.send(peer, frame)

    def _drain_incoming(self, peer: Peer, link: _Link, now: float) -> None:
        for msg in link.inp.due(now):
            if self._silent_until is not None:
                return
            self._received.append(Received(now, msg.get_type(), msg.get_srcSystem(),
                                           msg.get_srcComponent(), msg.get_seq(), self._loops))
            if self._addressed_to_me(msg):
                self._handle(peer, msg, now)

    def _addressed_to_me(self, msg: Message) -> bool:
        """MAVLink routing: our sysid or broadcast 0, and component ours or 0; untargeted messages too."""
        target_system = getattr(msg, "target_system", None)
        if target_system is not None and target_system not in (0, self._sysid):
            return False
        target_component = getattr(msg, "target_component", None)
        return target_component is None or target_component in (0, COMPID)

    _HANDLERS = {
        "PARAM_REQUEST_READ": "_on_param_read",
        "PARAM_REQUEST_LIST": "_on_param_list",
        "PARAM_SET": "_on_param_set",
        "COMMAND_LONG": "_on_command",
        "COMMAND_INT": "_on_command",
        "SET_MODE": "_on_set_mode",
        "MISSION_SET_CURRENT": "_on_mission_set_current",
        "SET_POSITION_TARGET_LOCAL_NED": "_on_position_target",
        "SET_POSITION_TARGET_GLOBAL_INT": "_on_position_target",
        "REQUEST_DATA_STREAM": "_on_request_data_stream",
    }

    def _handle(self, peer: Peer, msg: Message, now: float) -> None:
        if self._mission.handle(peer, msg, now):
            if self._total_notice:  # after the protocol's own answer, as the notification lags on ArduPilot
                self._total_notice = False
                self._notify_param("MIS_TOTAL")
            return
        handler = self._HANDLERS.get(msg.get_type())
        if handler is not None:
            getattr(self, handler)(peer, msg)

    def _boot(self, now: float) -> None:
        self._awaiting_connection = False
        self._silent_until = None
        self._sysid = int(self._params.get("MAV_SYSID"))
        self._boot_time = self._epoch = now
        self._mode, self._armed, self._current_seq = vs.INITIALISING, False, 0
        self._driver.stop()
        self._physics_t = now
        self._init_until = now + self.init_seconds
        self._home_announced = False
        self._intervals = {msgid: self.telemetry_period for msgid in STREAMED}
        self._due = {HEARTBEAT: now + self.times.first_heartbeat_s}
        for link in self._links.values():
            link.packer.reset(self._sysid)
            link.out.clear()
            link.inp.clear()

    def _finish_init(self, now: float) -> None:
        """INITIALISING is over: the initial mode, a HEARTBEAT at once, then every stream."""
        if self.armed_auto:
            self._mode, self._armed, self._current_seq = vs.AUTO, True, 1
        else:
            self._mode = self.initial_mode
        self._broadcast(HEARTBEAT)
        for msgid in self._intervals:
            self._schedule(msgid, now)

    def _home_time(self) -> float:
        return self._boot_time + self.times.home_s

    def _reboot(self, now: float) -> None:
        self._silent_until = now + self.reboot_seconds
        self._mission.abort()
        self._armed = False
        for link in self._links.values():
            link.out.clear()
            link.inp.clear()

    # --- driving ----------------------------------------------------------------------------------

    def _param_or(self, name: str, default: float) -> float:
        return self._params.get(name) if name in self._params else default

    def _driving(self) -> bool:
        """Physics has to run: navigation active while armed, or the rover still moving."""
        d = self._driver
        return (self._armed and d.active is not None) or abs(d.state.speed) > 1e-4

    def _drive(self, now: float) -> None:
        """Run physics (PHYSICS_DT steps of vehicle time) up to `now`, sending what navigation says and
        every telemetry stream at the vehicle time it falls due."""
        if not self._driving() or self._silent_until is not None or self._mode == vs.INITIALISING:
            self._physics_t = max(self._physics_t, now - PHYSICS_DT)
            return
        while self._physics_t + PHYSICS_DT <= now:
            self._physics_t += PHYSICS_DT
            t = self._now = self._physics_t
            ev = nav.Events()
            if self._armed:
                self._driver.step(PHYSICS_DT, t, ev)
            else:
                self._driver.stop()
                self._driver.step(PHYSICS_DT, t, ev)
            self._navigation_events(ev)
            self._streams(t)
            if not self._driving():
                break
        self._now = now

    def _navigation_events(self, ev: nav.Events) -> None:
        for e in ev.items:
            if e[0] == "text":
                self.send_text(None, e[1], e[2])
            elif e[0] == "reached":
                for peer in self._hub.peers():
                    self.reply(peer, m.MAVLink_mission_item_reached_message(e[1]))
            elif e[0] == "current":
                self._current_seq = e[1]
                self._broadcast(MISSION_CURRENT)

    def _mission_steps(self) -> list[tuple[int, int, int, int, float, float]]:
        return [(i.seq, i.command, i.x, i.y, i.param1, i.param2) for i in self._mission.items[1:]]

    def _start_navigation(self, mode: int) -> None:
        """What entering `mode` does to the driving: AUTO starts the mission at the current item,
        GUIDED waits for targets, every other mode stops the rover."""
        ev = nav.Events()
        if mode == vs.AUTO:
            self._driver.start_auto(self._mission_steps(), max(self._current_seq, 1), self._now, ev)
        elif mode == vs.GUIDED:
            self._driver.start_guided()
        else:
            self._driver.stop()
        self._navigation_events(ev)

    def _guided(self) -> nav.GuidedTarget | None:
        active = self._driver.active
        return active if self._mode == vs.GUIDED and isinstance(active, nav.GuidedTarget) else None

    def _on_position_target(self, peer: Peer, msg: Message) -> None:
        """SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT as GCS_MAVLINK_Rover handles them: GUIDED only;
        a position target drives there; else a velocity becomes heading and speed (or turn rate and
        speed, with yaw rate); accelerations are refused with a STATUSTEXT."""
        guided = self._guided()
        if guided is None or not self._sensors().ekf_position:
            return
        kind = msg.get_type()
        local = kind == "SET_POSITION_TARGET_LOCAL_NED"
        frame = msg.coordinate_frame
        if local and frame not in (m.MAV_FRAME_LOCAL_NED, m.MAV_FRAME_LOCAL_OFFSET_NED, m.MAV_FRAME_BODY_NED,
                                   m.MAV_FRAME_BODY_OFFSET_NED):
            return
        if not local and frame not in (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                       m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                                       m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT):
            return
        mask = msg.type_mask
        k = self._driver.kinematics()
        body = local and frame in (m.MAV_FRAME_BODY_NED, m.MAV_FRAME_BODY_OFFSET_NED)
        target = (k.north, k.east)
        if not mask & _POS_IGNORE:
            if local:
                x, y = msg.x, msg.y
                if body:
                    x, y = x * math.cos(k.yaw) - y * math.sin(k.yaw), x * math.sin(k.yaw) + y * math.cos(k.yaw)
                target = (k.north + x, k.east + y) if frame != m.MAV_FRAME_LOCAL_NED else (x, y)
            else:
                if not (abs(msg.lat_int) <= 900_000_000 and abs(msg.lon_int) <= 1_800_000_000):
                    return
                target = nav.offset_ne(*self._driver.home_e7, msg.lat_int, msg.lon_int)
        speed = heading = 0.0
        if not mask & _VEL_IGNORE:
            limit = self._param_or("WP_SPEED", 2.0)
            speed = min(math.hypot(msg.vx, msg.vy), limit)
            heading = math.atan2(msg.vy, msg.vx) + (k.yaw if body else 0.0)
        if not mask & _YAW_IGNORE:
            heading = msg.yaw + (k.yaw if body else 0.0)
        rate = 0.0 if mask & _YAW_RATE_IGNORE else msg.yaw_rate
        if not mask & _VEL_IGNORE and (not mask & _YAW_IGNORE or not mask & _YAW_RATE_IGNORE) and msg.vx < 0:
            speed = -speed
        if not mask & _ACC_IGNORE:
            self.send_text(peer, m.MAV_SEVERITY_INFO, f"Ignoring {kind}; set ACC_IGNORE in mask")
            return
        if not mask & _POS_IGNORE:
            guided.set_position(k, target[0], target[1], self._now)
        elif not mask & _VEL_IGNORE and mask & _YAW_IGNORE and not mask & _YAW_RATE_IGNORE:
            guided.set_turn_rate_and_speed(rate, speed, self._now)
        elif not mask & _VEL_IGNORE:
            guided.set_heading_and_speed(heading, speed, self._now)
        elif not mask & _YAW_IGNORE and mask & _YAW_RATE_IGNORE:
            guided.set_heading_and_speed(heading, 0.0, self._now)
        elif mask & _YAW_IGNORE and not mask & _YAW_RATE_IGNORE:
            guided.set_turn_rate_and_speed(rate, 0.0, self._now)

    def _on_request_data_stream(self, peer: Peer, msg: Message) -> None:
        """REQUEST_DATA_STREAM: a stream's messages at req_message_rate Hz (0 or stop: off)."""
        streams = DATA_STREAMS if msg.req_stream_id == m.MAV_DATA_STREAM_ALL else (
            {msg.req_stream_id: DATA_STREAMS.get(msg.req_stream_id, ())})
        for ids in streams.values():
            for msgid in ids:
                on = msg.start_stop and msg.req_message_rate > 0
                self._intervals[msgid] = 1.0 / msg.req_message_rate if on else math.inf
                self._schedule(msgid, self._now)

    # --- telemetry --------------------------------------------------------------------------------

    def _sensors(self) -> vs.Sensors:
        return vs.sensors_at(self._now - self._boot_time, self.times)

    def _position(self) -> tuple[float, float, float]:
        """Where the vehicle thinks it is (the EKF estimate: lat, lon degrees; alt metres AMSL)."""
        lat_e7, lon_e7 = self._driver.estimate_latlon_e7()
        return lat_e7 * 1e-7, lon_e7 * 1e-7, self.home_position[2]

    def _motion_message(self, msgid: int, boot_ms: int, sensors: vs.Sensors) -> Message | None:
        """The messages that carry the vehicle's motion: estimate (ATTITUDE, LOCAL_POSITION_NED,
        VFR_HUD, GLOBAL_POSITION_INT's velocities and heading) and truth (SIMSTATE, SIM_STATE)."""
        truth = self._driver.state
        k = self._driver.kinematics()
        yaw_rate = truth.yaw_rate(self.model)
        if msgid == ATTITUDE:
            return m.MAVLink_attitude_message(boot_ms, 0.0, 0.0, k.yaw, 0.0, 0.0, yaw_rate)
        if msgid == LOCAL_POSITION_NED:
            return m.MAVLink_local_position_ned_message(boot_ms, k.north, k.east, 0.0, k.vn, k.ve, 0.0)
        if msgid == VFR_HUD:
            throttle = round(100 * min(1.0, abs(truth.speed) / max(self.model.max_speed_m_s, 1e-3)))
            return m.MAVLink_vfr_hud_message(abs(k.speed), abs(k.speed), round(math.degrees(k.yaw)) % 360,
                                             throttle, self.home_position[2], 0.0)
        lat_e7, lon_e7 = (round(v) for v in self._driver.latlon_e7())
        if msgid == SIMSTATE:
            return m.MAVLink_simstate_message(0.0, 0.0, truth.yaw, 0.0, 0.0, -nav.GRAVITY, 0.0, 0.0, yaw_rate,
                                              lat_e7, lon_e7)
        if msgid == SIM_STATE:
            c, sn = math.cos(truth.yaw / 2), math.sin(truth.yaw / 2)
            return m.MAVLink_sim_state_message(c, 0.0, 0.0, sn, 0.0, 0.0, truth.yaw, 0.0, 0.0, -nav.GRAVITY, 0.0,
                                               0.0, yaw_rate, lat_e7 * 1e-7, lon_e7 * 1e-7, self.home_position[2],
                                               0.0, 0.0, truth.vn, truth.ve, 0.0, lat_e7, lon_e7)
        return None

    def _message(self, msgid: int) -> Message | None:
        """The telemetry message `msgid` as the vehicle would send it now; None if it has none to send
        (HOME_POSITION before the home is set)."""
        sensors = self._sensors()
        boot_us = int((self._now - self._boot_time) * 1e6)
        boot_ms = (boot_us // 1000) & 0xFFFFFFFF
        lat, lon, alt = self._position()
        lat_e7, lon_e7, alt_mm = round(lat * 1e7), round(lon * 1e7), round(alt * 1000)
        if msgid == HEARTBEAT:
            return vs.heartbeat(self._mode, self._armed, self.mav_type)
        if msgid == SYS_STATUS:
            return vs.sys_status(sensors, self._armed)
        if msgid == SYSTEM_TIME:
            return m.MAVLink_system_time_message(int(time.time() * 1e6) if sensors.gps_fix else 0, boot_ms)
        if msgid == GPS_RAW_INT:
            return vs.gps_raw_int(sensors, boot_us, lat_e7, lon_e7, alt_mm)
        if msgid == GLOBAL_POSITION_INT:
            if not sensors.gps_fix:
                return m.MAVLink_global_position_int_message(boot_ms, 0, 0, 0, 0, 0, 0, 0, 0)
            home_alt_mm = round(self.home_position[2] * 1000)
            k = self._driver.kinematics()
            hdg = round(math.degrees(k.yaw) * 100) % 36000
            return m.MAVLink_global_position_int_message(boot_ms, lat_e7, lon_e7, alt_mm, alt_mm - home_alt_mm,
                                                         round(k.vn * 100), round(k.ve * 100), 0, hdg)
        if msgid == MISSION_CURRENT:
            count = len(self._mission.items)
            if count <= 1:
                state = m.MISSION_STATE_NO_MISSION
            else:
                state = m.MISSION_STATE_ACTIVE if self._mode == vs.AUTO else m.MISSION_STATE_NOT_STARTED
            return m.MAVLink_mission_current_message(self._current_seq, max(count - 1, 0), state,
                                                     1 if self._mode == vs.AUTO else 0)
        if msgid == EKF_STATUS_REPORT:
            return vs.ekf_status_report(sensors)
        if msgid == HOME_POSITION:
            if not sensors.home_set:
                return None
            home_lat, home_lon, home_alt = self.home_position
            return vs.home_position(sensors, boot_us, round(home_lat * 1e7), round(home_lon * 1e7),
                                    round(home_alt * 1000))
        if msgid in (ATTITUDE, LOCAL_POSITION_NED, VFR_HUD, SIMSTATE, SIM_STATE):
            return self._motion_message(msgid, boot_ms, sensors)
        if msgid == AUTOPILOT_VERSION:
            return m.MAVLink_autopilot_version_message(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                       [0] * 8, 0, 0, 0)
        return None

    def _broadcast(self, msgid: int) -> None:
        """Send one telemetry message to every link now."""
        msg = self._message(msgid)
        if msg is not None:
            for peer in self._hub.peers():
                self.reply(peer, msg)

    def _schedule(self, msgid: int, now: float) -> None:
        """Put `msgid` on the stream schedule at its interval (streams other than HEARTBEAT wait for
        the end of INITIALISING)."""
        interval = self._intervals.get(msgid, math.inf)
        if math.isinf(interval) or (self._mode == vs.INITIALISING and msgid != HEARTBEAT):
            self._due.pop(msgid, None)
        else:
            self._due[msgid] = now + interval

    def _streams(self, now: float) -> None:
        """Send every stream that is due, in message-id order, and schedule its next one."""
        for msgid in sorted(self._due):
            due = self._due[msgid]
            if due <= now:
                self._due[msgid] = max(due + self._intervals[msgid], now)
                self._broadcast(msgid)

    # --- parameters -------------------------------------------------------------------------------

    def _param_value(self, name: str, index: int | None = None) -> m.MAVLink_param_value_message:
        """PARAM_VALUE of `name`, with `index` (its own index unless told)."""
        value = float(len(self._mission.items)) if name == "MIS_TOTAL" else self._params.get(name)
        return m.MAVLink_param_value_message(text(name), value, self._params.kind(name), len(self._params),
                                             self._params.index(name) if index is None else index)

    def _notify_param(self, name: str) -> None:
        """AP_Param::notify: the new value, index -1, on every link."""
        reply = self._param_value(name, _NO_INDEX)
        for p in self._hub.peers():
            self.reply(p, reply)

    def _param_error(self, peer: Peer, msg: Message, index: int, error: int) -> None:
        """PARAM_ERROR as ArduPilot master sends it; only with param_errors=True (4.6 and older stay silent)."""
        if self.param_errors:
            self.reply(peer, m.MAVLink_param_error_message(
                msg.get_srcSystem(), msg.get_srcComponent(), text(msg.param_id), index, error))

    def _on_param_read(self, peer: Peer, msg: Message) -> None:
        """By index when param_index >= 0, else by name; a read by name is answered with index -1."""
        by_index = msg.param_index >= 0
        name = self._params.by_index(msg.param_index) if by_index else msg.param_id
        if name is not None and name in self._params:
            self.reply(peer, self._param_value(name, None if by_index else _NO_INDEX))
        else:
            self._param_error(peer, msg, msg.param_index, m.MAV_PARAM_ERROR_DOES_NOT_EXIST)

    def _on_param_list(self, peer: Peer, msg: Message) -> None:
        for name in self._params.names:
            self.reply(peer, self._param_value(name))

    def _on_param_set(self, peer: Peer, msg: Message) -> None:
        name = msg.param_id
        if name not in self._params:
            self._param_error(peer, msg, -1, m.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return  # without param_errors: ignored without a word, as ArduPilot 4.6 and older do
        if not math.isfinite(msg.param_value):
            self._param_error(peer, msg, -1, m.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
            return
        if name in READ_ONLY:
            self.send_text(peer, m.MAV_SEVERITY_WARNING, f"Param write denied ({name})")
        else:
            self._params.set(name, msg.param_value)
            if name in SYSID_NAMES:
                for other in SYSID_NAMES:
                    self._params.set(other, msg.param_value)
        self._notify_param(name)

    # --- commands and modes -----------------------------------------------------------------------

    def _text_after_reply(self, severity: int, message: str) -> None:
        """A STATUSTEXT for every link that ArduPilot sends just after the COMMAND_ACK it goes with."""
        self._texts_after_reply.append((severity, message))

    def _flush_texts(self) -> None:
        texts, self._texts_after_reply = self._texts_after_reply, []
        for severity, message in texts:
            self.send_text(None, severity, message)

    def _set_mode(self, mode: int) -> bool:
        """Rover::set_mode: known modes only, not while initialising, AUTO needs a mission; a change
        sends a HEARTBEAT at once."""
        if mode not in vs.SETTABLE_MODES or self._mode == vs.INITIALISING:
            return False
        if mode == vs.AUTO and self._mode != vs.AUTO:
            if len(self._mission.items) <= 1:
                self._text_after_reply(m.MAV_SEVERITY_NOTICE, "No Mission. Can't set AUTO.")
                self._text_after_reply(m.MAV_SEVERITY_WARNING, "Flight mode change failed")
                return False
        if (mode != self._mode and mode in vs.POSITION_MODES and self._armed
                and not self._sensors().ekf_position):
            self._text_after_reply(m.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return False
        if mode == vs.AUTO and self._mode != vs.AUTO:
            self._current_seq = max(self._current_seq, 1)
        changed = mode != self._mode
        self._mode = mode
        if changed:
            self._broadcast(HEARTBEAT)
            self._start_navigation(mode)
        return True

    def _set_mode_common(self, base: int, custom: int) -> int:
        if base & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return m.MAV_RESULT_ACCEPTED if self._set_mode(custom) else m.MAV_RESULT_FAILED
        return m.MAV_RESULT_DENIED

    def _arm(self, arm: float) -> int:
        """Arming fails until the prearm checks pass (SITL: "Arm: Accels inconsistent"); ArduPilot
        announces the change, not a repeat."""
        if arm == 1:
            if self._mode == vs.INITIALISING:
                return m.MAV_RESULT_FAILED
            if not self._armed:
                if not self._sensors().prearm_ok:
                    self._text_after_reply(m.MAV_SEVERITY_CRITICAL, "Arm: Accels inconsistent")
                    return m.MAV_RESULT_FAILED
                self._armed = True
                self._text_after_reply(m.MAV_SEVERITY_INFO, "Throttle armed")
            return m.MAV_RESULT_ACCEPTED
        if arm == 0:
            if self._armed:
                self._armed = False
                self._text_after_reply(m.MAV_SEVERITY_INFO, "Throttle disarmed")
                if self._mode != vs.AUTO:
                    self._driver.stop()
            return m.MAV_RESULT_ACCEPTED
        return m.MAV_RESULT_DENIED

    def _set_interval(self, msgid: float, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: > 0 microseconds, 0 the default, -1 off."""
        if not math.isfinite(msgid) or int(msgid) not in REQUESTABLE or not math.isfinite(interval_us):
            return m.MAV_RESULT_FAILED
        msgid = int(msgid)
        if interval_us == 0:
            interval = self.telemetry_period if msgid in STREAMED else math.inf
        elif interval_us < 0:
            interval = math.inf
        else:
            interval = interval_us * 1e-6
        self._intervals[msgid] = interval
        self._schedule(msgid, self._now)
        return m.MAV_RESULT_ACCEPTED

    def _command_result(self, command: int, p: tuple[float, ...]) -> int:
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0])
        if command == m.MAV_CMD_DO_SET_MODE:
            return self._set_mode_common(int(p[0]), int(p[1]))
        if command == m.MAV_CMD_DO_SET_MISSION_CURRENT:
            if 0 <= int(p[0]) < max(len(self._mission.items), 1):
                self._current_seq = int(p[0])
                if self._mode == vs.AUTO:
                    self._start_navigation(vs.AUTO)
                return m.MAV_RESULT_ACCEPTED
            return m.MAV_RESULT_DENIED
        if command == m.MAV_CMD_DO_CHANGE_SPEED:
            ok = self._mode in (vs.AUTO, vs.GUIDED) and self._driver.set_speed(p[1])
            return m.MAV_RESULT_ACCEPTED if ok else m.MAV_RESULT_FAILED
        if command == m.MAV_CMD_MISSION_START:
            return m.MAV_RESULT_ACCEPTED if self._set_mode(vs.AUTO) else m.MAV_RESULT_FAILED
        if command == m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN and p[0] == 1:
            if self._armed:
                return m.MAV_RESULT_FAILED
            self._reboot_at = self._now + 0.05
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(p[0], p[1])
        if command == m.MAV_CMD_REQUEST_MESSAGE:
            known = math.isfinite(p[0]) and int(p[0]) in REQUESTABLE
            return m.MAV_RESULT_ACCEPTED if known else m.MAV_RESULT_FAILED
        return m.MAV_RESULT_UNSUPPORTED

    def _on_command(self, peer: Peer, msg: Message) -> None:
        """COMMAND_LONG / COMMAND_INT: the COMMAND_ACK, then what goes with it (a requested message,
        STATUSTEXTs)."""
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        result = self._command_result(msg.command, p)
        self.reply(peer, m.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        if msg.command == m.MAV_CMD_REQUEST_MESSAGE and result == m.MAV_RESULT_ACCEPTED:
            requested = self._message(int(p[0]))
            if requested is not None:
                self.reply(peer, requested)
        self._flush_texts()

    def _on_set_mode(self, peer: Peer, msg: Message) -> None:
        """SET_MODE: ArduRover 4.7 answers with no COMMAND_ACK (set_mode_ack=True: as 4.6 and older)."""
        result = self._set_mode_common(msg.base_mode, msg.custom_mode)
        if self.set_mode_ack:
            self.reply(peer, m.MAVLink_command_ack_message(
                m.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        self._flush_texts()

    def _on_mission_set_current(self, peer: Peer, msg: Message) -> None:
        if 0 <= msg.seq < max(len(self._mission.items), 1):
            self._current_seq = msg.seq
            if self._mode == vs.AUTO:
                self._start_navigation(vs.AUTO)
            self._broadcast(MISSION_CURRENT)
