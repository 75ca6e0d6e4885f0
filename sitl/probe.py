"""Probe MAVLink vehicles with the same checks and print the answers side by side: the mock, real ArduRover
SITL, or any running vehicle. It replaces the vehicle's mission (it uploads one to time the scheduler loop).

Usage: python -m sitl.probe [--mock] [--sitl | --binary PATH] [--connection C ...] [--sysid N] [--timeout S]
`--mock` starts a MockRover with its default options on a free port; `--binary PATH` (or `--sitl`, with the
ARDUROVER environment variable or `ardurover` on PATH) starts one real SITL instance (`--instance K`,
TCP 5760 + 10·K) and connects as it boots; `--connection` probes a vehicle that is already running, so its
boot-time figures are "not seen". Times are seconds on the vehicle's own clock (time_boot_ms) where it
sends one.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink

INITIALISING = 16
MODE_NAMES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE",
              10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING"}
RESULTS = {value: entry.name.removeprefix("MAV_MISSION_") for value, entry in mav.enums["MAV_MISSION_RESULT"].items()}
UNKNOWN_PARAM = "PROBE_NO_SUCH_P"
CAPACITY_ASK = 10000
UPLOAD_ITEMS = 100
SPEED_SEQ = 2
SPEED_ITEM = (2, 178, 1.0, 1.5, -1.0, 0.0)  # frame MISSION, DO_CHANGE_SPEED ground speed 1.5 m/s
PLACE = (463368000, 34304000)
EKF_POS_HORIZ_ABS = 16
GPS_FIX_3D = 3
FAST_STREAMS = (mav.MAVLINK_MSG_ID_GPS_RAW_INT, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT)  # asked at 10 Hz
FAST_INTERVAL_US = 100_000
UNSUPPORTED_SETTLE_S = 0.1  # after the first reply, before asking again while initialising
TEXT_WITH_REPLY_S = 0.05    # a STATUSTEXT this soon after a MISSION_ACK goes with it
_RATE_TYPES = ("HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "EKF_STATUS_REPORT")
_HEALTH_BITS = (("GPS", mav.MAV_SYS_STATUS_SENSOR_GPS), ("AHRS", mav.MAV_SYS_STATUS_AHRS),
                ("PREARM", mav.MAV_SYS_STATUS_PREARM_CHECK))
_ONLY = re.compile(r"Only (\d+) items are supported")


class ProbeError(Exception):
    """The vehicle could not be reached or started: one line for the user."""


@dataclass(frozen=True)
class Record:
    """One message received (kind = its type) or one thing the probe did (kind = '>' + label), at local
    time `t` in seconds."""

    t: float
    kind: str
    fields: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ProbeResult:
    """The answers of one vehicle; None means not seen. Times are seconds after the vehicle booted."""

    target: str
    heartbeat: str | None
    modes: tuple[str, ...]
    first_heartbeat_s: float | None
    init_end_s: float | None
    first_reply: str | None
    initialising_count_reply: str | None
    capacity: int | None
    gps_fix_s: float | None
    gps_fix: str | None
    ekf_flags: tuple[int, ...]
    ekf_position_s: float | None
    home_position: str | None
    home_before_fix: tuple[int, int, float] | None
    home_after_fix: tuple[int, int, float] | None
    speed_frame: int | None
    speed_params: tuple[float, float, float] | None
    unknown_param_reply: str | None
    seconds_per_item: float | None
    health: tuple[str, ...]
    rates_hz: tuple[tuple[str, float], ...]

    @property
    def loop_hz(self) -> float | None:
        """The scheduler loop rate a lockstep upload shows: one item per loop."""
        return None if not self.seconds_per_item else 1.0 / self.seconds_per_item


# --- pure: records -> ProbeResult -> table ------------------------------------------------------------


def boot_offset(records: Sequence[Record]) -> float | None:
    """Local time of the vehicle's boot: the smallest t - time_boot_ms of the messages that carry it
    (the one that travelled fastest)."""
    offsets = [r.t - r.fields["time_boot_ms"] / 1000.0 for r in records
               if not r.kind.startswith(">") and isinstance(r.fields.get("time_boot_ms"), int)]
    return min(offsets) if offsets else None


def _after(records: Sequence[Record], label: str) -> tuple[float, list[Record]] | None:
    """(time, records after it) for the last action `label`, None if it was never done."""
    for i in range(len(records) - 1, -1, -1):
        if records[i].kind == ">" + label:
            return records[i].t, list(records[i + 1:])
    return None


def _first(records: Iterable[Record], kinds: Sequence[str],
           cond: Callable[[Record], bool] = lambda r: True) -> Record | None:
    return next((r for r in records if r.kind in kinds and cond(r)), None)


def _reply_text(reply: Record | None, texts: Sequence[Record], sent_at: float) -> str | None:
    if reply is None:
        return None
    if reply.kind == "MISSION_ACK":
        words = f"MISSION_ACK {RESULTS.get(reply.fields.get('type'), reply.fields.get('type'))}"
    else:
        words = reply.kind
    text = next((r.fields.get("text") for r in texts if reply.t - 0.005 <= r.t <= reply.t + TEXT_WITH_REPLY_S
                 and "items are supported" in str(r.fields.get("text"))), None)
    words += f' "{text}"' if text else ""
    return f"{words} after {(reply.t - sent_at) * 1000:.0f} ms"


def _item(records: Sequence[Record], label: str, seq: int) -> Record | None:
    found = _after(records, label)
    return None if found is None else _first(found[1], ("MISSION_ITEM_INT",), lambda r: r.fields.get("seq") == seq)


def analyse(records: Sequence[Record], target: str) -> ProbeResult:
    """Turn what the probe recorded (its actions and every message received) into its answers."""
    offset = boot_offset(records)

    def boot_t(t: float) -> float | None:
        return None if offset is None else round(t - offset, 3)

    beats = [r for r in records if r.kind == "HEARTBEAT"]
    heartbeat = None
    if beats:
        heartbeat = f"type {beats[0].fields.get('type')}, autopilot {beats[0].fields.get('autopilot')}"
    modes: list[str] = []
    for r in beats:
        name = MODE_NAMES.get(r.fields.get("custom_mode"), str(r.fields.get("custom_mode")))
        if not modes or modes[-1] != name:
            modes.append(name)
    saw_init = bool(beats) and beats[0].fields.get("custom_mode") == INITIALISING
    first_heartbeat_s = boot_t(beats[0].t) if saw_init else None
    end = _first(beats, ("HEARTBEAT",), lambda r: r.fields.get("custom_mode") != INITIALISING)
    init_end_s = boot_t(end.t) if saw_init and end is not None else None
    texts = [r for r in records if r.kind == "STATUSTEXT"]
    replies = ("MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_COUNT")

    first_reply = None
    found = _after(records, "first")
    if found:
        first_reply = _reply_text(_first(found[1], replies), texts, found[0])
    init_reply = None
    found = _after(records, "initialising_count")
    if found and (saw_init and (end is None or end.t > found[0])):
        init_reply = _reply_text(_first(found[1], replies), texts, found[0])

    capacity = None
    found = _after(records, "capacity")
    if found:
        only = _first(found[1], ("STATUSTEXT",), lambda r: _ONLY.search(str(r.fields.get("text"))) is not None)
        asked = _first(found[1], ("MISSION_REQUEST", "MISSION_REQUEST_INT"))
        if only is not None:
            capacity = int(_ONLY.search(str(only.fields["text"])).group(1))
        elif asked is not None:
            capacity = CAPACITY_ASK

    gps = [r for r in records if r.kind == "GPS_RAW_INT"]
    fixed = _first(gps, ("GPS_RAW_INT",), lambda r: r.fields.get("fix_type", 0) >= GPS_FIX_3D)
    gps_fix_s = gps_fix = None
    if fixed is not None:
        f = fixed.fields
        gps_fix = f"fix_type {f.get('fix_type')}, {f.get('satellites_visible')} satellites, eph {f.get('eph')}"
        if saw_init or (gps and gps[0].fields.get("fix_type", 0) < GPS_FIX_3D):
            stamp = f.get("time_usec", 0)
            gps_fix_s = round(stamp / 1e6, 3) if stamp else boot_t(fixed.t)

    ekf = [r for r in records if r.kind == "EKF_STATUS_REPORT"]
    flags: list[int] = []
    for r in ekf:
        if not flags or flags[-1] != r.fields.get("flags"):
            flags.append(r.fields.get("flags"))
    located = _first(ekf, ("EKF_STATUS_REPORT",), lambda r: bool(r.fields.get("flags", 0) & EKF_POS_HORIZ_ABS))
    ekf_position_s = None
    if located is not None and (saw_init or not ekf[0].fields.get("flags", 0) & EKF_POS_HORIZ_ABS):
        ekf_position_s = boot_t(located.t)

    homes = [r for r in records if r.kind == "HOME_POSITION"]
    home_position = None
    if homes:
        home_position = f"{len(homes)} sent, first at {boot_t(homes[0].t)} s"

    def xyz(r: Record | None) -> tuple[int, int, float] | None:
        return None if r is None else (r.fields.get("x"), r.fields.get("y"), round(r.fields.get("z", 0.0), 3))

    speed = _item(records, "readback", SPEED_SEQ)
    unknown = None
    found = _after(records, "unknown_param")
    if found:
        answer = _first(found[1], ("PARAM_VALUE", "PARAM_ERROR"),
                        lambda r: r.fields.get("param_id") == UNKNOWN_PARAM and r.t <= found[0] + 1.0)
        unknown = "no reply within 1 s" if answer is None else answer.kind

    seconds_per_item = None
    found = _after(records, "upload")
    if found:
        asked = _first(found[1], ("MISSION_REQUEST", "MISSION_REQUEST_INT"))
        done = _first(found[1], ("MISSION_ACK",))
        if asked is not None and done is not None and done.fields.get("type") == mav.MAV_MISSION_ACCEPTED:
            seconds_per_item = round((done.t - asked.t) / UPLOAD_ITEMS, 5)

    status = [r for r in records if r.kind == "SYS_STATUS"]
    health = ()
    if status:
        bits = status[-1].fields.get("onboard_control_sensors_health", 0)
        health = tuple(name for name, bit in _HEALTH_BITS if bits & bit)

    rates: list[tuple[str, float]] = []
    streamed = [r.t for r in records if r.kind == "SYS_STATUS"]
    if len(streamed) >= 2:
        start, stop = streamed[0], records[-1].t
        for kind in _RATE_TYPES:
            n = sum(1 for r in records if r.kind == kind and start <= r.t < stop)
            rates.append((kind, round(n / (stop - start), 2)))
    return ProbeResult(
        target=target, heartbeat=heartbeat, modes=tuple(modes), first_heartbeat_s=first_heartbeat_s,
        init_end_s=init_end_s, first_reply=first_reply if saw_init else None,
        initialising_count_reply=init_reply, capacity=capacity, gps_fix_s=gps_fix_s, gps_fix=gps_fix,
        ekf_flags=tuple(flags), ekf_position_s=ekf_position_s, home_position=home_position,
        home_before_fix=xyz(_item(records, "home_before_fix", 0)),
        home_after_fix=xyz(_item(records, "home_after_fix", 0)),
        speed_frame=None if speed is None else speed.fields.get("frame"),
        speed_params=None if speed is None else tuple(round(speed.fields.get(f"param{i}"), 4) for i in (1, 2, 3)),
        unknown_param_reply=unknown, seconds_per_item=seconds_per_item, health=health, rates_hz=tuple(rates))


def _cell(value: Any) -> str:
    if value is None:
        return "not seen"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return " → ".join(_cell(v) for v in value) if value else "not seen"
    return str(value)


ROWS: tuple[tuple[str, Callable[[ProbeResult], Any]], ...] = (
    ("HEARTBEAT", lambda r: r.heartbeat),
    ("modes", lambda r: r.modes),
    ("first HEARTBEAT at (s)", lambda r: r.first_heartbeat_s),
    ("INITIALISING ends at (s)", lambda r: r.init_end_s),
    ("first reply after connecting", lambda r: r.first_reply),
    ("MISSION_COUNT while initialising", lambda r: r.initialising_count_reply),
    ("capacity (items, home included)", lambda r: r.capacity),
    ("3-D GPS fix at (s)", lambda r: r.gps_fix_s),
    ("GPS_RAW_INT with the fix", lambda r: r.gps_fix),
    ("EKF_STATUS_REPORT flags", lambda r: r.ekf_flags),
    ("EKF_POS_HORIZ_ABS at (s)", lambda r: r.ekf_position_s),
    ("HOME_POSITION", lambda r: r.home_position),
    ("item 0 before the fix (x, y, z)", lambda r: None if r.home_before_fix is None else str(r.home_before_fix)),
    ("item 0 after the fix (x, y, z)", lambda r: None if r.home_after_fix is None else str(r.home_after_fix)),
    ("DO_CHANGE_SPEED read-back frame", lambda r: r.speed_frame),
    ("DO_CHANGE_SPEED params 1-3", lambda r: None if r.speed_params is None else str(r.speed_params)),
    ("unknown PARAM_SET", lambda r: r.unknown_param_reply),
    ("lockstep upload (ms per item)", lambda r: None if r.seconds_per_item is None else
     round(r.seconds_per_item * 1000, 2)),
    ("scheduler loop (Hz)", lambda r: None if r.loop_hz is None else round(r.loop_hz, 1)),
    ("SYS_STATUS health at the end", lambda r: ", ".join(r.health) or None),
    ("stream rates (Hz; GPS, EKF asked 10)", lambda r: ", ".join(f"{k} {v:g}" for k, v in r.rates_hz) or None),
)


def format_table(results: Sequence[ProbeResult]) -> str:
    """One row per check, one column per vehicle."""
    header = ["check"] + [r.target for r in results]
    rows = [header] + [[label] + [_cell(get(r)) for r in results] for label, get in ROWS]
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# --- I/O: drive one vehicle ---------------------------------------------------------------------------


class _Session:
    """One pymavlink connection, a reader thread recording every message, and the probe's actions."""

    def __init__(self, connection: str, sysid: int, connect_timeout_s: float) -> None:
        self.sysid = sysid
        self.records: list[Record] = []
        self._lock = threading.Lock()
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                self.conn = mavutil.mavlink_connection(connection, source_system=255, source_component=190,
                                                       retries=0)
                break
            except (OSError, ValueError) as exc:
                if time.monotonic() > deadline or isinstance(exc, ValueError):
                    raise ProbeError(f"{connection}: cannot connect ({exc})") from None
                time.sleep(0.02)
        self.connected_at = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):
                return
            if msg is None or msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != self.sysid:
                continue
            fields = {k: v for k, v in msg.to_dict().items() if k != "mavpackettype"}
            with self._lock:
                self.records.append(Record(time.monotonic(), msg.get_type(), fields))

    def act(self, label: str, send: Callable[[Any], None] | None = None) -> float:
        """Record the action `label`, then do it."""
        now = time.monotonic()
        with self._lock:
            self.records.append(Record(now, ">" + label))
        if send is not None:
            send(self.conn.mav)
        return now

    def wait(self, kinds: Sequence[str], since: float, timeout_s: float,
             cond: Callable[[Record], bool] = lambda r: True) -> Record | None:
        deadline = time.monotonic() + timeout_s
        seen = 0
        while True:
            with self._lock:
                fresh = self.records[seen:]
                seen = len(self.records)
            for r in fresh:
                if r.t >= since and r.kind in kinds and cond(r):
                    return r
            if time.monotonic() > deadline:
                return None
            time.sleep(0.002)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.conn.close()


def _upload(s: _Session, items: Sequence[tuple], timeout_s: float = 5.0) -> None:
    """Lockstep: each item when it is asked for."""
    t = s.act("upload", lambda m: m.mission_count_send(s.sysid, 1, len(items), 0))
    while True:
        r = s.wait(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), t, timeout_s)
        if r is None or r.kind == "MISSION_ACK":
            return
        t = r.t + 1e-9
        seq = r.fields["seq"]
        if 0 <= seq < len(items):
            frame, command, p1, p2, p3, p4, x, y, z = items[seq]
            s.conn.mav.mission_item_int_send(s.sysid, 1, seq, frame, command, 0, 1, p1, p2, p3, p4, x, y, z, 0)


def _read_items(s: _Session, label: str, seqs: Sequence[int]) -> None:
    t = s.act(label, lambda m: m.mission_request_list_send(s.sysid, 1, 0))
    s.wait(("MISSION_COUNT",), t, 2.0)
    for seq in seqs:
        t = time.monotonic()
        s.conn.mav.mission_request_int_send(s.sysid, 1, seq, 0)
        s.wait(("MISSION_ITEM_INT", "MISSION_ACK"), t, 2.0)
    s.conn.mav.mission_ack_send(s.sysid, 1, mav.MAV_MISSION_ACCEPTED, 0)


def probe_items() -> list[tuple]:
    """What the probe uploads: a placeholder home, waypoints 1 m apart, a DO_CHANGE_SPEED at seq 2."""
    items = [(0, 16, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)]
    for seq in range(1, UPLOAD_ITEMS):
        if seq == SPEED_SEQ:
            frame, command, p1, p2, p3, p4 = SPEED_ITEM
            items.append((frame, command, p1, p2, p3, p4, 0, 0, 0.0))
        else:
            items.append((3, 16, 0.0, 0.0, 0.0, 0.0, PLACE[0] + 90 * seq, PLACE[1], 0.0))
    return items


def record_probe(connection: str, *, sysid: int = 1, timeout_s: float = 75.0,
                 connect_timeout_s: float = 10.0) -> list[Record]:
    """Connect and run every check on one vehicle; returns what was done and received."""
    s = _Session(connection, sysid, connect_timeout_s)
    try:
        t = s.act("first", lambda m: m.mission_count_send(sysid, 1, 3, 0))
        s.wait(("MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT"), t, 1.0)
        time.sleep(UNSUPPORTED_SETTLE_S)
        t = s.act("initialising_count", lambda m: m.mission_count_send(sysid, 1, 3, 0))
        s.wait(("MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT"), t, 1.0)
        for msgid in FAST_STREAMS:
            t = s.act(f"interval {msgid}", lambda m, i=msgid: m.command_long_send(
                sysid, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, i, FAST_INTERVAL_US, 0, 0, 0, 0, 0))
            s.wait(("COMMAND_ACK",), t, 1.0)
        if s.wait(("HEARTBEAT",), s.connected_at, connect_timeout_s) is None:
            raise ProbeError(f"{connection}: no HEARTBEAT from sysid {sysid} within {connect_timeout_s:g} s")
        deadline = s.connected_at + timeout_s
        s.wait(("HEARTBEAT",), s.connected_at, max(0.0, deadline - time.monotonic()),
               lambda r: r.fields.get("custom_mode") != INITIALISING)
        fixed = lambda r: r.fields.get("fix_type", 0) >= GPS_FIX_3D  # noqa: E731
        had_fix = s.wait(("GPS_RAW_INT",), s.connected_at, 0.0, fixed) is not None
        if not had_fix:
            _read_items(s, "home_before_fix", [0])
        t = s.act("capacity", lambda m: m.mission_count_send(sysid, 1, CAPACITY_ASK, 0))
        if s.wait(("MISSION_REQUEST", "MISSION_REQUEST_INT"), t, 0.5) is not None:
            s.act("cancel", lambda m: m.mission_ack_send(sysid, 1, mav.MAV_MISSION_OPERATION_CANCELLED, 0))
        s.wait(("STATUSTEXT",), t, 0.5, lambda r: "items are supported" in str(r.fields.get("text")))
        _upload(s, probe_items())
        _read_items(s, "readback", [SPEED_SEQ])
        t = s.act("unknown_param", lambda m: m.param_set_send(sysid, 1, UNKNOWN_PARAM.encode(), 1.0,
                                                             mav.MAV_PARAM_TYPE_REAL32))
        time.sleep(max(0.0, t + 1.0 - time.monotonic()))
        fix = s.wait(("GPS_RAW_INT",), s.connected_at, max(0.0, deadline - time.monotonic()), fixed)
        if fix is not None:
            s.wait(("HOME_POSITION",), s.connected_at, 3.0)
            _read_items(s, "home_after_fix", [0])
        s.wait(("EKF_STATUS_REPORT",), s.connected_at, max(0.0, deadline - time.monotonic()),
               lambda r: bool(r.fields.get("flags", 0) & EKF_POS_HORIZ_ABS))
        s.wait(("SYS_STATUS",), time.monotonic(), 1.5)
        return list(s.records)
    finally:
        s.close()


def probe(connection: str, target: str | None = None, **options: Any) -> ProbeResult:
    """Probe one vehicle (options as for record_probe) and analyse what it answered."""
    return analyse(record_probe(connection, **options), target or connection)


# --- command line -------------------------------------------------------------------------------------


def _probe_mock(timeout_s: float) -> ProbeResult:
    from sitl.mock import MockRover

    mock = MockRover("tcp:127.0.0.1:0").start()
    try:
        return probe(mock.gcs_connection, "mock", timeout_s=timeout_s)
    finally:
        mock.stop()


def _probe_binary(binary: str | None, instance: int, timeout_s: float) -> ProbeResult:
    from sitl import launch_sitl

    try:
        found = launch_sitl.find_binary(binary)
        fleet = launch_sitl.launch(1, binary=found.path, defaults=found.defaults, first_instance=instance,
                                   until="listening", timeout_s=30.0)
    except (launch_sitl.SitlError, ValueError) as exc:
        raise ProbeError(str(exc)) from None
    try:
        return probe(fleet.instances[0].connection, f"ArduRover SITL -I{instance}", timeout_s=timeout_s)
    finally:
        fleet.stop()


def main(argv: list[str] | None = None) -> int:
    """Probe every target given, all at once, and print the table; exit 2 on bad input."""
    parser = argparse.ArgumentParser(prog="python -m sitl.probe", description=__doc__.splitlines()[0])
    parser.add_argument("--mock", action="store_true", help="probe a MockRover with its default options")
    parser.add_argument("--sitl", action="store_true", help="probe real SITL: $ARDUROVER or ardurover on PATH")
    parser.add_argument("--binary", metavar="PATH", help="probe real SITL started from this ardurover binary")
    parser.add_argument("--instance", type=int, default=10, help="SITL instance for --sitl/--binary (default 10)")
    parser.add_argument("--connection", action="append", default=[], metavar="C",
                        help="probe a running vehicle (pymavlink connection string; repeatable)")
    parser.add_argument("--sysid", type=int, default=1, help="system id of the --connection vehicles (default 1)")
    parser.add_argument("--timeout", type=float, default=75.0, help="seconds to wait for the EKF (default 75)")
    parser.add_argument("--connect-timeout", type=float, default=10.0,
                        help="seconds to wait for a connection and a HEARTBEAT (default 10)")
    args = parser.parse_args(argv)
    if not (args.mock or args.sitl or args.binary or args.connection):
        print("probe: give at least one of --mock, --sitl, --binary PATH, --connection C", file=sys.stderr)
        return 2
    timeouts_ok = all(math.isfinite(v) and v > 0 for v in (args.timeout, args.connect_timeout))
    if not timeouts_ok or not 1 <= args.sysid <= 255 or args.instance < 0:
        print("probe: --timeout and --connect-timeout must be > 0, --sysid 1..255 and --instance >= 0",
              file=sys.stderr)
        return 2
    jobs: list[tuple[str, Callable[[], ProbeResult]]] = []
    if args.mock:
        jobs.append(("mock", lambda: _probe_mock(args.timeout)))
    if args.sitl or args.binary:
        jobs.append(("sitl", lambda: _probe_binary(args.binary, args.instance, args.timeout)))
    for c in args.connection:
        jobs.append((c, lambda c=c: probe(c, c, sysid=args.sysid, timeout_s=args.timeout,
                                          connect_timeout_s=args.connect_timeout)))
    results: list[ProbeResult | None] = [None] * len(jobs)
    errors: list[str] = []

    def run(i: int, job: Callable[[], ProbeResult]) -> None:
        try:
            results[i] = job()
        except ProbeError as exc:
            errors.append(str(exc))

    threads = [threading.Thread(target=run, args=(i, job)) for i, (_, job) in enumerate(jobs)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    if errors:
        print(f"probe: {errors[0]}", file=sys.stderr)
        return 2
    print(format_table([r for r in results if r is not None]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
