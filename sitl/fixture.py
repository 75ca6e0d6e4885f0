"""pytest fixtures: n autopilots — mock rovers, or real ArduPilot SITL with MISSIONKIT_SITL=ardupilot — and
their fleet file, with the few things a test needs to do to either kind (silence one, read back what it holds).

Register with `pytest_plugins = ["sitl.fixture"]` in tests/conftest.py. Real SITL comes from the ARDUROVER
environment variable (or `ardurover` on PATH); MISSIONKIT_SITL_INSTANCE sets the first instance (-I, default 50,
so TCP 6260 + 10·i, away from a SITL of your own on 5760).
"""
from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import pytest

from sitl import launch_sitl
from sitl.fleet import start_mocks, stop_all

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

VEHICLE = {"wheelbase_m": 1.2, "max_steer_deg": 30, "max_steer_rate_deg_s": 45, "max_speed_m_s": 3.5,
           "working_width_m": 1.0, "max_accel_m_s2": 1.0}
PLAN = {"speed_m_s": 2.0, "max_steer_deg": 12}
# Mock options that only shorten what real SITL takes its own time for: dropped for real instances.
_TIMING_OPTIONS = frozenset({"init_seconds", "gps_fix_s", "ekf_ready_s", "prearm_s", "home_delay_s",
                             "first_heartbeat_s", "mission_unsupported_s", "speedup"})
_SITL_OPTIONS = frozenset({"home"})
_READ_AHEAD = 5  # requests in flight while reading back; ArduPilot answers each one on its own


def fleet_dict(connections: list[str]) -> dict[str, Any]:
    """A fleet-file mapping with robots r1..rn, sysids 1..n, on the given connections."""
    robots = [{"name": f"r{i}", "sysid": i, "connection": c} for i, c in enumerate(connections, start=1)]
    return {"vehicle": dict(VEHICLE), "plan": dict(PLAN), "robots": robots}


def wants_real_sitl() -> bool:
    """MISSIONKIT_SITL=ardupilot: the fixture-based tests are to run against real ArduPilot SITL."""
    return os.environ.get("MISSIONKIT_SITL", "").lower() == "ardupilot"


def real_sitl_binary() -> launch_sitl.SitlBinary:
    """The SITL binary to use, or a pytest skip that says why there is none."""
    try:
        return launch_sitl.find_binary()
    except launch_sitl.SitlError as exc:
        pytest.skip(f"MISSIONKIT_SITL=ardupilot but {exc}")


def use_real_sitl() -> bool:
    """MISSIONKIT_SITL=ardupilot and a SITL binary that can be found."""
    if not wants_real_sitl():
        return False
    try:
        launch_sitl.find_binary()
    except launch_sitl.SitlError:
        return False
    return True


def first_instance() -> int:
    return int(os.environ.get("MISSIONKIT_SITL_INSTANCE", "50"))


@dataclass
class Autopilots:
    """The running autopilots of one test: `vehicles` are MockRovers or SitlInstances, in robot order."""

    kind: str
    vehicles: list[Any]
    connections: list[str]
    sysids: list[int]
    stopped: set[int] = field(default_factory=set)

    @property
    def real(self) -> bool:
        return self.kind == "ardupilot"

    def fleet_dict(self) -> dict[str, Any]:
        data = fleet_dict(self.connections)
        for robot, sysid in zip(data["robots"], self.sysids):
            robot["sysid"] = sysid
        return data

    def silence(self, i: int) -> None:
        """Make vehicle i silent: a mock drops everything it sends; a real instance is stopped (SIGSTOP), so
        its TCP port still accepts a connection and nothing answers."""
        if self.real:
            self.vehicles[i].process.send_signal(signal.SIGSTOP)
            self.stopped.add(i)
        else:
            self.vehicles[i].go_silent()

    def stored_items(self, i: int, timeout: float = 10.0) -> list[tuple]:
        """(seq, command, x, y, param2) of every item vehicle i holds, downloaded over MAVLink (seq 0 is its home)."""
        return download_items(self.connections[i], self.sysids[i], timeout)

    def param(self, i: int, name: str, timeout: float = 5.0) -> float | None:
        """Parameter `name` of vehicle i as it answers PARAM_REQUEST_READ (None: no answer)."""
        return read_param(self.connections[i], self.sysids[i], name, timeout)


def _gcs(connection: str) -> Any:
    conn = mavutil.mavlink_connection(connection, source_system=253, source_component=190)
    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return conn


def download_items(connection: str, sysid: int, timeout: float = 10.0) -> list[tuple]:
    """A plain lockstep pymavlink download, independent of missionkit's own read-back."""
    conn = _gcs(connection)
    try:
        deadline = time.monotonic() + timeout
        count = None
        while count is None and time.monotonic() < deadline:
            conn.mav.mission_request_list_send(sysid, 1, 0)
            msg = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=1.0)
            if msg is not None and msg.get_srcSystem() == sysid:
                count = msg.count
        if count is None:
            raise TimeoutError(f"{connection}: no MISSION_COUNT from sysid {sysid}")
        got: dict[int, tuple] = {}
        deadline = time.monotonic() + timeout + 0.05 * count
        while len(got) < count and time.monotonic() < deadline:
            missing = [seq for seq in range(count) if seq not in got][:_READ_AHEAD]
            for seq in missing:
                conn.mav.mission_request_int_send(sysid, 1, seq, 0)
            for _ in missing:
                msg = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=0.5)
                if msg is None:
                    break
                if msg.get_srcSystem() == sysid and msg.seq < count:
                    got[msg.seq] = (msg.seq, msg.command, msg.x, msg.y, round(msg.param2, 4))
        conn.mav.mission_ack_send(sysid, 1, 0, 0)
        if len(got) < count:
            raise TimeoutError(f"{connection}: read {len(got)} of {count} items from sysid {sysid}")
        return [got[seq] for seq in range(count)]
    finally:
        conn.close()


def read_param(connection: str, sysid: int, name: str, timeout: float = 5.0) -> float | None:
    conn = _gcs(connection)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            conn.mav.param_request_read_send(sysid, 1, name.encode(), -1)
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.get_srcSystem() == sysid and msg.param_id == name:
                return float(msg.param_value)
        return None
    finally:
        conn.close()


@contextlib.contextmanager
def make_autopilots(n: int = 2, *, silent: Sequence[int] = (), booted: bool = True,
                    **options: Any) -> Iterator[Autopilots]:
    """Start n autopilots (sysids 1..n), yield them, stop them. `silent` vehicles never answer. On real SITL,
    timing options are dropped, other mock-only options skip the test, and `booted=False` returns as soon as
    the processes run (so the test meets INITIALISING)."""
    if wants_real_sitl():
        binary = real_sitl_binary()
        extra = set(options) - _TIMING_OPTIONS - _SITL_OPTIONS
        if extra:
            pytest.skip(f"options {sorted(extra)} need the mock autopilot, not real SITL")
        home = tuple(options.get("home", launch_sitl.DEFAULT_HOME))
        home = home + (0.0,) * (4 - len(home))
        with launch_sitl.launch(n, binary=binary.path, defaults=binary.defaults, homes=[home] * n,
                                first_instance=first_instance(), until="booted" if booted else "listening") as sitl:
            pilots = Autopilots("ardupilot", sitl.instances, sitl.connections, [i.sysid for i in sitl.instances])
            for i in silent:
                pilots.silence(i)
            yield pilots
        return
    mocks = start_mocks(n, **options)
    try:
        pilots = Autopilots("mock", mocks, [m.gcs_connection for m in mocks], [m.sysid for m in mocks])
        for i in silent:
            pilots.silence(i)
        yield pilots
    finally:
        stop_all(mocks)


@pytest.fixture
def autopilots() -> Iterator[Callable[..., Autopilots]]:
    """A function (n, silent=(), booted=True, **mock_options) -> Autopilots; all stop at teardown."""
    with contextlib.ExitStack() as stack:
        yield lambda n=2, **options: stack.enter_context(make_autopilots(n, **options))


@contextlib.contextmanager
def make_mock_fleet(n: int = 2, **options: Any) -> Iterator[tuple[list[Any], dict[str, Any]]]:
    """Start n autopilots, yield (vehicles, fleet_dict), stop them (see make_autopilots)."""
    with make_autopilots(n, **options) as pilots:
        yield pilots.vehicles, pilots.fleet_dict()


@pytest.fixture
def mock_fleet(request: pytest.FixtureRequest) -> Iterator[tuple[list[Any], dict[str, Any]]]:
    """Two autopilots by default; parametrize indirectly with n or {"n": n, **options}."""
    param = getattr(request, "param", 2)
    options = dict(param) if isinstance(param, dict) else {"n": param}
    with make_mock_fleet(options.pop("n", 2), **options) as fleet:
        yield fleet


@pytest.fixture
def mock_fleet_factory() -> Iterator[Callable[..., tuple[list[Any], dict[str, Any]]]]:
    """A function (n, **options) -> (vehicles, fleet_dict); everything it started stops at teardown."""
    with contextlib.ExitStack() as stack:
        yield lambda n=2, **options: stack.enter_context(make_mock_fleet(n, **options))
