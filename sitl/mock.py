"""MockRover: one ArduPilot-Rover-like MAVLink vehicle (one sysid, compid 1) on a TCP or UDP port."""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping, NamedTuple

from sitl import items as it
from sitl import vehicle_state as vs
from sitl.faults import Faults, FaultLine
from sitl.mission import MissionConfig, MissionServer
from sitl.params import READ_ONLY, SYSID_NAMES, ParamTable
from sitl.transport import Hub, Peer
from sitl.wire import Message, Packer, mavlink2 as m, text

COMPID = 1
LOOP_HZ = 400.0
DEFAULT_HOME = (46.3368, 3.4304, 250.0)
_LOG_MAX = 100_000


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

    Timers default to ArduPilot's values; faults are seeded and per direction. Thread-safe views
    (`mission_items`, `params`, `uploads_started`, `received`, `sent`) are for tests.

    Incoming messages are handled once per scheduler loop, `loop_hz` times a second (Rover runs
    GCS::update_receive at 400 Hz): what arrives between two loops waits for the next one, so a
    lockstep upload moves one item per loop, as on ArduPilot. `loop_hz=0` handles each at once.
    """

    def __init__(
        self,
        connection: str = "tcp:127.0.0.1:0",
        *,
        sysid: int = 1,
        home: tuple[float, float, float] = DEFAULT_HOME,
        init_seconds: float = 0.5,
        initial_mode: int = vs.HOLD,
        capacity: int = 1312,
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
    ) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be 1..255, got {sysid}")
        if not (loop_hz >= 0 and math.isfinite(loop_hz)):
            raise ValueError(f"loop_hz must be a finite rate >= 0, got {loop_hz}")
        if initial_mode not in vs.SETTABLE_MODES:
            raise ValueError(f"initial_mode {initial_mode} is not a Rover mode number")
        self._lock = threading.RLock()
        self._sysid = sysid
        self.home_position = home
        self.init_seconds = init_seconds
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
        self._boot_time = self._now = time.monotonic()
        self._init_until = self._now + init_seconds
        self._silent_until: float | None = None
        self._reboot_at: float | None = None
        self._rebooted_on_items = False
        self._next_telemetry = self._now
        self._started = False
        self._loop_period = 1.0 / loop_hz if loop_hz else 0.0
        self._epoch = self._now
        self._input_since: float | None = None
        self._loops = 0

    # --- lifecycle --------------------------------------------------------------------------------

    def start(self) -> MockRover:
        """Boot (INITIALISING for init_seconds) and serve on the background I/O thread."""
        with self._lock:
            if not self._started:
                self._started = True
                self._boot(time.monotonic())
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
            self._reboot(time.monotonic())

    # --- read-only views --------------------------------------------------------------------------

    @property
    def sysid(self) -> int:
        """The MAVLink system id in use (a new MAV_SYSID takes effect at reboot)."""
        return self._sysid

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
            self._now = now
            link = self._link(peer)
            link.inp.push(msg, now)
            if self._loop_period:
                if self._input_since is None:
                    self._input_since = now
            else:
                self._drain_incoming(peer, link, now)

    def tick(self, now: float) -> None:
        """Timers: reboot, end of INITIALISING, delayed messages, mission timeouts, telemetry."""
        with self._lock:
            if not self._started:
                return
            self._now = now
            if self._reboot_at is not None and now >= self._reboot_at:
                self._reboot_at = None
                self._reboot(now)
            if self._silent_until is not None:
                if now < self._silent_until:
                    return
                self._boot(now)
            if self._mode == vs.INITIALISING and now >= self._init_until:
                self._finish_init()
            if now >= self._input_wake():
                self._input_since = None
                self._loops += 1 if self._loop_period else 0
                for peer, link in list(self._links.items()):
                    self._drain_incoming(peer, link, now)
            self._mission.tick(now)
            if now >= self._next_telemetry:
                self._next_telemetry = max(self._next_telemetry + self.telemetry_period, now)
                self._send_telemetry()
            for peer, link in list(self._links.items()):
                if peer.closed:
                    del self._links[peer]
                else:
                    self._flush(peer, link, now)

    def next_wake(self) -> float:
        """The earliest time `tick` has something to do (timers, delayed messages, telemetry)."""
        with self._lock:
            if not self._started:
                return math.inf
            times = [self._next_telemetry]
            for t in (self._reboot_at, self._silent_until, self._mission.next_wake()):
                if t is not None:
                    times.append(t)
            if self._mode == vs.INITIALISING:
                times.append(self._init_until)
            times.append(self._input_wake())
            for link in self._links.values():
                t = link.out.next_due()
                if t is not None:
                    times.append(t)
            return min(times)

    def _input_wake(self) -> float:
        """When the next received message is handled: at once without a loop rate, else at the
        first scheduler loop after it arrived (or after its added latency ends)."""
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
        return self._epoch + math.ceil((first - self._epoch) / self._loop_period) * self._loop_period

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
        """Seq 0 as downloads show it: the vehicle's home."""
        return it.home_item(*self.home_position)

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
    }

    def _handle(self, peer: Peer, msg: Message, now: float) -> None:
        if self._mission.handle(peer, msg, now):
            return
        handler = self._HANDLERS.get(msg.get_type())
        if handler is not None:
            getattr(self, handler)(peer, msg)

    def _boot(self, now: float) -> None:
        self._silent_until = None
        self._sysid = int(self._params.get("MAV_SYSID"))
        self._boot_time = now
        self._mode, self._armed, self._current_seq = vs.INITIALISING, False, 0
        self._init_until = now + self.init_seconds
        self._next_telemetry = now
        for link in self._links.values():
            link.packer.reset(self._sysid)
            link.out.clear()
            link.inp.clear()

    def _finish_init(self) -> None:
        if self.armed_auto:
            self._mode, self._armed, self._current_seq = vs.AUTO, True, 1
        else:
            self._mode = self.initial_mode

    def _reboot(self, now: float) -> None:
        self._silent_until = now + self.reboot_seconds
        self._mission.abort()
        self._armed = False
        for link in self._links.values():
            link.out.clear()
            link.inp.clear()

    # --- telemetry --------------------------------------------------------------------------------

    def _telemetry(self) -> list[Message]:
        lat, lon, alt = self.home_position
        boot_ms = int((self._now - self._boot_time) * 1000) & 0xFFFFFFFF
        count = len(self._mission.items)
        if count <= 1:
            state = m.MISSION_STATE_NO_MISSION
        else:
            state = m.MISSION_STATE_ACTIVE if self._mode == vs.AUTO else m.MISSION_STATE_NOT_STARTED
        return [
            vs.heartbeat(self._mode, self._armed, self.mav_type),
            m.MAVLink_global_position_int_message(boot_ms, round(lat * 1e7), round(lon * 1e7),
                                                  round(alt * 1000), 0, 0, 0, 0, 0),
            m.MAVLink_mission_current_message(self._current_seq, max(count - 1, 0), state,
                                              1 if self._mode == vs.AUTO else 0),
        ]

    def _send_telemetry(self) -> None:
        msgs = self._telemetry()
        for peer in self._hub.peers():
            for msg in msgs:
                self.reply(peer, msg)

    # --- parameters -------------------------------------------------------------------------------

    def _param_value(self, name: str) -> m.MAVLink_param_value_message:
        value = float(len(self._mission.items)) if name == "MIS_TOTAL" else self._params.get(name)
        return m.MAVLink_param_value_message(text(name), value, self._params.kind(name), len(self._params),
                                             self._params.index(name))

    def _param_error(self, peer: Peer, msg: Message, index: int, error: int) -> None:
        """PARAM_ERROR as ArduPilot master sends it; only with param_errors=True (4.6 and older stay silent)."""
        if self.param_errors:
            self.reply(peer, m.MAVLink_param_error_message(
                msg.get_srcSystem(), msg.get_srcComponent(), text(msg.param_id), index, error))

    def _on_param_read(self, peer: Peer, msg: Message) -> None:
        name = self._params.by_index(msg.param_index) if msg.param_index >= 0 else msg.param_id
        if name is not None and name in self._params:
            self.reply(peer, self._param_value(name))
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
        reply = self._param_value(name)
        reply.param_index = 65535  # AP_Param::notify sends index -1 to every link
        for p in self._hub.peers():
            self.reply(p, reply)

    # --- commands and modes -----------------------------------------------------------------------

    def _set_mode(self, mode: int) -> bool:
        """Rover::set_mode: known modes only, not while initialising, AUTO needs a mission."""
        if mode not in vs.SETTABLE_MODES or self._mode == vs.INITIALISING:
            return False
        if mode == vs.AUTO and self._mode != vs.AUTO:
            if len(self._mission.items) <= 1:
                self.send_text(None, m.MAV_SEVERITY_NOTICE, "No Mission. Can't set AUTO.")
                return False
            self._current_seq = max(self._current_seq, 1)
        self._mode = mode
        return True

    def _set_mode_common(self, base: int, custom: int) -> int:
        if base & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return m.MAV_RESULT_ACCEPTED if self._set_mode(custom) else m.MAV_RESULT_FAILED
        return m.MAV_RESULT_DENIED

    def _command_result(self, command: int, p: tuple[float, ...]) -> int:
        if command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1:
                if self._mode == vs.INITIALISING:
                    return m.MAV_RESULT_FAILED
                self._armed = True
            elif p[0] == 0:
                self._armed = False
            else:
                return m.MAV_RESULT_DENIED
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_DO_SET_MODE:
            return self._set_mode_common(int(p[0]), int(p[1]))
        if command == m.MAV_CMD_DO_SET_MISSION_CURRENT:
            if 0 <= int(p[0]) < max(len(self._mission.items), 1):
                self._current_seq = int(p[0])
                return m.MAV_RESULT_ACCEPTED
            return m.MAV_RESULT_DENIED
        if command == m.MAV_CMD_MISSION_START:
            return m.MAV_RESULT_ACCEPTED if self._set_mode(vs.AUTO) else m.MAV_RESULT_FAILED
        if command == m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN and p[0] == 1:
            if self._armed:
                return m.MAV_RESULT_FAILED
            self._reboot_at = self._now + 0.05
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            return m.MAV_RESULT_ACCEPTED
        if command == m.MAV_CMD_REQUEST_MESSAGE:
            return m.MAV_RESULT_ACCEPTED if self._requested_message(p[0]) else m.MAV_RESULT_FAILED
        return m.MAV_RESULT_UNSUPPORTED

    def _requested_message(self, msgid: float) -> Message | None:
        """The telemetry message MAV_CMD_REQUEST_MESSAGE asks for, None for one this vehicle lacks
        (ArduPilot then answers MAV_RESULT_FAILED)."""
        wanted = {m.MAVLINK_MSG_ID_HEARTBEAT: 0, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1,
                  m.MAVLINK_MSG_ID_MISSION_CURRENT: 2}.get(int(msgid) if math.isfinite(msgid) else -1)
        return None if wanted is None else self._telemetry()[wanted]

    def _on_command(self, peer: Peer, msg: Message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        result = self._command_result(msg.command, p)
        self.reply(peer, m.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        if msg.command == m.MAV_CMD_REQUEST_MESSAGE and result == m.MAV_RESULT_ACCEPTED:
            self.reply(peer, self._requested_message(p[0]))

    def _on_set_mode(self, peer: Peer, msg: Message) -> None:
        result = self._set_mode_common(msg.base_mode, msg.custom_mode)
        self.reply(peer, m.MAVLink_command_ack_message(
            m.MAVLINK_MSG_ID_SET_MODE, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_mission_set_current(self, peer: Peer, msg: Message) -> None:
        if 0 <= msg.seq < max(len(self._mission.items), 1):
            self._current_seq = msg.seq
            for p in self._hub.peers():
                self.reply(p, self._telemetry()[2])
