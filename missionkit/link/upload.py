"""`missionkit upload` and `missionkit sitl` in Python: plan -> missions -> fleet upload, optionally
against mock autopilots started on the robots' own connections."""
from __future__ import annotations

import difflib
import math
import re
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

from missionkit.errors import InputError
from missionkit.fleet import Fleet, parse_connection
from missionkit.link.fleet import ARDUPILOT_WINDOW, RETRIES, RobotResult, signing_key, upload_fleet
from missionkit.link.report import progress_bars
from missionkit.mission.formats import read_mission_file
from missionkit.mission.item import MissionItem

if TYPE_CHECKING:
    from missionkit.planner.plan import FleetPlan

_PARAM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


def load_params(path: str | Path) -> dict[str, float]:
    """An ArduPilot .parm file: `NAME VALUE` (or `NAME,VALUE`) per line, `#` comments."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{source}: cannot read parameter file: {getattr(e, 'strerror', None) or e}") from None
    params: dict[str, float] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = re.split(r"[\s,]+", line)
        if len(fields) != 2:
            raise InputError(f"{source}: line {n}: expected 'NAME VALUE', got {raw.strip()!r}")
        name, value = fields
        if not _PARAM_NAME.match(name):
            raise InputError(f"{source}: line {n}: {name!r} is not an ArduPilot parameter name (A-Z, 0-9, _; 16 at most)")
        try:
            v = float(value)
        except ValueError:
            raise InputError(f"{source}: line {n}: {name} value {value!r} is not a number") from None
        if not math.isfinite(v):
            raise InputError(f"{source}: line {n}: {name} value {value!r} is not finite")
        params[name] = v
    if not params:
        raise InputError(f"{source}: no parameters in the file")
    return params


def mission_items(plan: FleetPlan, part: int, max_items: int | None) -> dict[str, list[MissionItem]]:
    """Part `part` of every robot's mission."""
    from missionkit.mission.items import build_missions

    out = {}
    for rm in build_missions(plan, max_items):
        if part > len(rm.missions):
            raise InputError(f"--part {part}: {rm.robot}'s mission has only {len(rm.missions)} part(s)")
        out[rm.robot] = list(rm.missions[part - 1].items)
    return out


def part_counts(plan: FleetPlan, max_items: int | None) -> dict[str, int]:
    """How many parts each robot's mission is split into."""
    from missionkit.mission.items import build_missions

    return {rm.robot: len(rm.missions) for rm in build_missions(plan, max_items)}


def parts_left(counts: dict[str, int], part: int) -> str | None:
    """A line saying which robots have work beyond part `part`, and how it gets to them; None when
    the part uploaded ends every robot's mission."""
    more = {r: n for r, n in counts.items() if n > part}
    if not more:
        return None
    names = ", ".join(f"{r} ({n} parts)" for r, n in more.items())
    only = "" if len(more) == len(counts) else f" --robots {','.join(more)}"
    return (f"part {part} uploaded; the field's work goes on in further parts for {names}: upload "
            f"--part {part + 1}{only} once part {part} is driven, or let `missionkit drive` upload each part in turn")


def select_robots(fleet: Fleet, names: list[str] | None) -> Fleet:
    """The fleet narrowed to the robots named (in fleet order), e.g. to retry the ones that failed;
    all of them when `names` is None. An unknown name is bad input."""
    if names is None:
        return fleet
    known = [r.name for r in fleet.robots]
    for name in names:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise InputError(f"--robots: {fleet.source} has no robot {name!r}{hint}; it has {', '.join(known)}")
    return fleet.with_robots(r for r in fleet.robots if r.name in set(names))


def load_mission_dir(fleet: Fleet, directory: str | Path, part: int = 1) -> dict[str, list[MissionItem]]:
    """Every robot's mission from an export directory: `<robot>.waypoints` (or `.plan`), or
    `<robot>-<part>` when the missions were split; two candidates for one robot are refused."""
    d = Path(directory)
    if not d.is_dir():
        raise InputError(f"{d}: not a directory of exported missions")
    stems = [f"{{r}}-{part}", "{r}"] if part == 1 else [f"{{r}}-{part}"]
    out = {}
    for r in fleet.robots:
        found = [d / f"{stem.format(r=r.name)}{ext}" for stem in stems for ext in (".waypoints", ".plan")]
        found = [f for f in found if f.is_file()]
        if not found:
            names = " or ".join(f"{stem.format(r=r.name)}.waypoints" for stem in stems)
            raise InputError(f"{d}: no mission for robot {r.name} (part {part}): expected {names} (or .plan)")
        waypoints = [f for f in found if f.suffix == ".waypoints"]
        if len({f.stem for f in found}) > 1:
            raise InputError(f"{d}: both {found[0].name} and {found[-1].name} hold a mission for {r.name}; "
                             "remove the one left from an older export")
        out[r.name] = read_mission_file((waypoints or found)[0])
    return out


def _mock_endpoint(connection: str) -> str:
    """The address a mock must serve so that the ground station's `connection` reaches it."""
    scheme, host, port = parse_connection(connection)
    if scheme == "tcp":
        return f"tcp:{host}:{port}"
    if scheme == "udpout":
        return f"udp:{host}:{port}"
    if scheme in ("udpin", "udp"):
        # the ground station listens: the mock calls it, as SITL's --out does
        host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
        return f"udpout:{host}:{port}"
    raise InputError(f"{connection}: --sitl serves tcp:, udpout: and udpin: connections only")


@contextmanager
def mocks_for(fleet: Fleet, missions: dict[str, list[MissionItem]] | None = None, **options) -> Iterator[list]:
    """One mock ArduPilot Rover per robot on the robot's own connection (robots sharing a connection
    share one endpoint, distinct sysids), driving with the fleet file's vehicle limits and, given the
    missions, standing at each robot's first waypoint facing its first leg; stopped on exit."""
    from missionkit.mission.start import mission_start
    from sitl.mock import MockRover
    from sitl.transport import Hub

    key = signing_key(fleet)
    hubs: dict[str, object] = {}
    mocks = []
    try:
        for r in fleet.robots:
            endpoint = _mock_endpoint(r.connection)
            if endpoint not in hubs:
                try:
                    hubs[endpoint] = Hub(endpoint, key)
                except OSError as e:
                    raise InputError(f"{r.connection}: cannot serve a mock for {r.name} there: {e.strerror or e}") from None
            mission = (missions or {}).get(r.name)
            start = mission_start(mission) if mission and any(i.is_nav for i in mission) else None
            place = {} if start is None else {"home": (start.lat, start.lon, 0.0), "heading_deg": start.heading_deg}
            mocks.append(MockRover(sysid=r.sysid, hub=hubs[endpoint], vehicle=fleet.vehicle, **place,
                                   **options).start())
        yield mocks
    finally:
        for m in reversed(mocks):
            m.stop()
        for hub in hubs.values():
            hub.stop()


def run_upload(plan: FleetPlan, part: int = 1, max_items: int | None = None, robots: list[str] | None = None,
               **options) -> list[RobotResult]:
    """Build every robot's mission (planned for the whole fleet) and upload part `part` to the
    robots named (all by default) at once, proving each by read-back (options as for
    `upload_missions`)."""
    fleet = select_robots(plan.fleet, robots)
    missions = mission_items(plan, part, max_items)
    return upload_missions(fleet, {r.name: missions[r.name] for r in fleet.robots}, **options)


def upload_missions(fleet: Fleet, missions: dict[str, list[MissionItem]], timeout: float = 10.0,
                    any_vehicle: bool = False, force: bool = False, params: dict[str, float] | None = None,
                    sitl: bool = False, progress: bool = False, window: int = ARDUPILOT_WINDOW,
                    retries: int = RETRIES) -> list[RobotResult]:
    """Upload each robot's mission to all robots at once, proving each by read-back; with `sitl`,
    against mocks started on the robots' connections; `progress` draws one bar per robot;
    `window` items in flight to ArduPilot vehicles (1: one at a time); `retries` new attempts for a
    robot whose transfer failed in a way that a new attempt can mend."""
    robots = [r.name for r in fleet.robots]

    def go() -> list[RobotResult]:
        with progress_bars(robots, progress) as update:
            return upload_fleet(fleet, missions, timeout=timeout, any_vehicle=any_vehicle, force=force,
                                params=params, progress=update, window=window, retries=retries)

    if not sitl:
        return go()
    with mocks_for(fleet, missions):
        return go()


def serve_mocks(fleet: Fleet, loss: float = 0.0, duplicate: float = 0.0, reorder: float = 0.0,
                latency: float = 0.0, seed: int = 0, request_int: bool = False, capacity: int = 655,
                loop_hz: float = 50.0) -> None:
    """Run one mock per robot until interrupted (Ctrl-C); the defaults are ArduRover 4.7 SITL's
    (655 items, a 50 Hz scheduler loop)."""
    for name, p in (("--loss", loss), ("--duplicate", duplicate), ("--reorder", reorder)):
        if not 0 <= p <= 1:
            raise InputError(f"{name}: a probability in [0, 1], got {p}")
    if latency < 0 or capacity < 1:
        raise InputError("--latency must be >= 0 and --capacity >= 1")
    if not 0 <= loop_hz < float("inf"):
        raise InputError(f"--loop-hz: a rate >= 0 (0 handles each message at once), got {loop_hz}")
    options = dict(loss_in=loss, loss_out=loss, duplicate_in=duplicate, duplicate_out=duplicate, reorder_in=reorder,
                   reorder_out=reorder, latency_in_s=latency, latency_out_s=latency, seed=seed,
                   request_int=request_int, capacity=capacity, loop_hz=loop_hz)
    with mocks_for(fleet, **options):
        for r in fleet.robots:
            print(f"{r.name}: mock ArduPilot Rover sysid {r.sysid} on {r.connection}", flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
