"""Fleet files: the shared vehicle model, the planning settings and the robots to fly them."""
from __future__ import annotations

import dataclasses
import difflib
import ipaddress
import math
import os
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NoReturn

import yaml

from missionkit.errors import FleetError
from missionkit.resources import missions_dir

MANEUVERS = ("formation", "realign-during", "realign-before", "independent", "auto")
TURNS = ("auto", "loop", "flat", "shifted")
CORNERS = ("auto", "curve", "fishtail")
NETWORK_SCHEMES = ("tcp", "tcpin", "udp", "udpin", "udpout")


@dataclass(frozen=True)
class Vehicle:
    """The car-like robot model shared by every robot of the fleet."""

    wheelbase_m: float
    max_steer_deg: float
    max_steer_rate_deg_s: float
    max_speed_m_s: float
    working_width_m: float
    max_accel_m_s2: float = 1.0
    max_lateral_accel_m_s2: float | None = None


@dataclass(frozen=True)
class PlanSettings:
    """How the virtual robot at the fleet centre is planned and how the fleet turns."""

    speed_m_s: float
    max_steer_deg: float | None = None
    maneuver: str = "formation"
    turn: str = "auto"
    headland_m: float | None = None
    waypoint_tolerance_m: float = 0.1
    max_mission_items: int = 655
    work_headland: bool = True
    corners: str = "auto"
    safety_m: float | None = None


@dataclass(frozen=True)
class Signing:
    """MAVLink2 signing: the passphrase is read from the environment variable `key_env`."""

    key_env: str


@dataclass(frozen=True)
class Robot:
    """One robot of the fleet and how to reach its autopilot."""

    name: str
    sysid: int
    connection: str


@dataclass(frozen=True)
class Fleet:
    """A fleet file: robots listed left to right, looking along the driving direction."""

    vehicle: Vehicle
    plan: PlanSettings
    robots: tuple[Robot, ...]
    signing: Signing | None = None
    source: str = "<memory>"

    @property
    def n(self) -> int:
        """The number of robots."""
        return len(self.robots)

    @property
    def offsets_m(self) -> tuple[float, ...]:
        """Lateral offset of each robot from the fleet centre, positive to the left."""
        d = self.vehicle.working_width_m
        return tuple(((self.n + 1) / 2 - i) * d for i in range(1, self.n + 1))

    @property
    def safety_m(self) -> float:
        """How far apart (centre to centre) the plan keeps robots that drive paths of their own in the
        U-turns: `plan.safety_m`, else the working width (side by side they are that far apart)."""
        return self.plan.safety_m if self.plan.safety_m is not None else self.vehicle.working_width_m

    def with_robots(self, robots: Iterable[Robot]) -> Fleet:
        """A copy of this fleet with other robots."""
        return dataclasses.replace(self, robots=tuple(robots))

    def with_plan(self, **changes: Any) -> Fleet:
        """A copy of this fleet with some plan settings changed."""
        return dataclasses.replace(self, plan=dataclasses.replace(self.plan, **changes))


def shipped_fleet_names() -> list[str]:
    """Names of the fleets shipped in missions/fleets (e.g. paper-n8)."""
    return sorted(p.stem for p in (missions_dir() / "fleets").glob("*.yaml"))


def load_fleet(path: str | os.PathLike[str]) -> Fleet:
    """Read and check a fleet YAML file (or a shipped fleet by name); problems raise a one-line FleetError."""
    source = os.fsdecode(path)
    if not os.path.exists(source) and source in shipped_fleet_names():
        path = source = str(missions_dir() / "fleets" / f"{source}.yaml")
    try:
        with open(path, encoding="utf-8") as file:
            text = file.read()
    except UnicodeDecodeError as exc:
        raise FleetError(f"{source}: cannot read fleet file: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise FleetError(_one_line(f"{source}: cannot read fleet file: {exc.strerror or exc}")) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FleetError(_yaml_error(source, exc)) from None
    return parse_fleet(data, source)


def parse_fleet(data: object, source: str = "<memory>") -> Fleet:
    """Check already-loaded fleet data (as from `yaml.safe_load`) and build the Fleet."""
    return _Parser(source).fleet(data)


_HOSTNAME = re.compile(r"[A-Za-z0-9_]([A-Za-z0-9_-]*[A-Za-z0-9_])?(\.[A-Za-z0-9_]([A-Za-z0-9_-]*[A-Za-z0-9_])?)*\.?")
_NETWORK = re.compile(r"(?P<scheme>[a-z]+):(?P<host>\[[^\]]*\]|[^:\[\]]*):(?P<port>[0-9]+)")
_SERIAL = re.compile(r"(?P<device>/dev/[^\s,]+|(?i:COM)[1-9][0-9]*)(,(?P<baud>[0-9]+))?")


def parse_connection(text: str) -> tuple[str, str, int | None]:
    """Split a pymavlink-style connection string into (kind, host or device, port or baud)."""
    network = _NETWORK.fullmatch(text) if isinstance(text, str) else None
    if network and network["scheme"] in NETWORK_SCHEMES:
        host, port = network["host"], int(network["port"])
        if _valid_host(host) and 1 <= port <= 65535:
            return network["scheme"], host.strip("[]"), port
    serial = _SERIAL.fullmatch(text) if isinstance(text, str) else None
    if serial and (serial["baud"] is None or int(serial["baud"]) > 0):
        return "serial", serial["device"], None if serial["baud"] is None else int(serial["baud"])
    raise FleetError(
        f"malformed connection string {_show(text)}: expected tcp:HOST:PORT, tcpin:, udp:, udpin:, "
        "udpout:HOST:PORT (PORT 1-65535), /dev/DEVICE[,BAUD] or COMn[,BAUD]"
    )


def _valid_host(host: str) -> bool:
    """A host name, a dotted IPv4 address or a bracketed IPv6 address."""
    if host.startswith("["):
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            return False
        return True
    if re.fullmatch(r"[0-9.]+", host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            return False
        return True
    return len(host) <= 253 and _HOSTNAME.fullmatch(host) is not None


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _show(value: object) -> str:
    """A short, one-line rendering of a YAML value for an error message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _yaml_error(source: str, exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "YAML"
    return _one_line(f"{source}: {where}: invalid YAML: {problem}")


_VEHICLE_REQUIRED = ("wheelbase_m", "max_steer_deg", "max_steer_rate_deg_s", "max_speed_m_s", "working_width_m")
_VEHICLE_OPTIONAL = ("max_accel_m_s2", "max_lateral_accel_m_s2")
_PLAN_OPTIONAL = (
    "max_steer_deg", "maneuver", "turn", "headland_m", "waypoint_tolerance_m", "max_mission_items", "work_headland",
    "corners", "safety_m",
)
_ROBOT_KEYS = ("name", "sysid", "connection")

_METRES = "a positive number of metres"
_DEGREES = "a number of degrees strictly between 0 and 90"
_SPEED = "a positive number of metres per second"
_ACCEL = "a positive number of metres per second squared"


def _positive(x: float) -> bool:
    return x > 0


def _steering(x: float) -> bool:
    return 0 < x < 90


class _Parser:
    """Walks the loaded YAML, failing with `<source>: <key path>: <problem>`."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, what: str) -> NoReturn:
        raise FleetError(_one_line(f"{self.source}: {key}: {what}"))

    def fleet(self, data: object) -> Fleet:
        if data is None:
            self.fail("top level", "the fleet file is empty; expected sections vehicle, plan and robots")
        top = self.mapping(data, "", ("vehicle", "plan", "robots"), ("signing",), "section")
        signing = top.get("signing")
        return Fleet(
            vehicle=self.vehicle(top["vehicle"]),
            plan=self.plan(top["plan"]),
            robots=self.robots(top["robots"]),
            signing=None if signing is None else self.signing(signing),
            source=self.source,
        )

    def mapping(
        self, value: object, key: str, required: tuple[str, ...], optional: tuple[str, ...], kind: str = "key"
    ) -> Mapping[Any, Any]:
        allowed = required + optional
        if not isinstance(value, Mapping):
            self.fail(key or "top level", f"must be a mapping with {kind}s {', '.join(allowed)}, got {_show(value)}")
        for name in value:
            if name not in allowed:
                close = difflib.get_close_matches(str(name), allowed, n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                self.fail(_join(key, name), f"unknown {kind}{hint}; allowed {kind}s: {', '.join(allowed)}")
        for name in required:
            if name not in value:
                self.fail(_join(key, name), f"missing required {kind}")
        return value

    def number(self, section: Mapping[Any, Any], key: str, name: str, ok: Callable[[float], bool], need: str,
               default: Any = ...) -> Any:
        if name not in section and default is not ...:
            return default
        value = section[name]
        if value is None and default is None:
            return None
        path = _join(key, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = " (a string)" if isinstance(value, str) else " (a boolean)" if isinstance(value, bool) else ""
            self.fail(path, f"must be {need}, got {_show(value)}{kind}")
        try:
            x = float(value)
        except OverflowError:
            x = math.inf
        if not math.isfinite(x) or not ok(x):
            self.fail(path, f"must be {need}, got {_show(value)}")
        return x

    def integer(self, value: object, path: str, low: int, high: int | None) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
            need = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"
            self.fail(path, f"must be {need}, got {_show(value)}")
        return value

    def choice(self, section: Mapping[Any, Any], key: str, name: str, choices: tuple[str, ...]) -> str:
        value = section.get(name, choices[0])
        if not isinstance(value, str) or value not in choices:
            self.fail(_join(key, name), f"must be one of {', '.join(choices)}, got {_show(value)}")
        return value

    def vehicle(self, data: object) -> Vehicle:
        v = self.mapping(data, "vehicle", _VEHICLE_REQUIRED, _VEHICLE_OPTIONAL)
        return Vehicle(
            wheelbase_m=self.number(v, "vehicle", "wheelbase_m", _positive, _METRES),
            max_steer_deg=self.number(v, "vehicle", "max_steer_deg", _steering, _DEGREES),
            max_steer_rate_deg_s=self.number(
                v, "vehicle", "max_steer_rate_deg_s", _positive, "a positive number of degrees per second"
            ),
            max_speed_m_s=self.number(v, "vehicle", "max_speed_m_s", _positive, _SPEED),
            working_width_m=self.number(v, "vehicle", "working_width_m", _positive, _METRES),
            max_accel_m_s2=self.number(v, "vehicle", "max_accel_m_s2", _positive, _ACCEL, 1.0),
            max_lateral_accel_m_s2=self.number(v, "vehicle", "max_lateral_accel_m_s2", _positive, _ACCEL, None),
        )

    def plan(self, data: object) -> PlanSettings:
        p = self.mapping(data, "plan", ("speed_m_s",), _PLAN_OPTIONAL)
        headland = p.get("headland_m", "auto")
        headland_m = None if headland is None or headland == "auto" else self.number(
            p, "plan", "headland_m", lambda x: x >= 0, "'auto' or a number of metres >= 0"
        )
        return PlanSettings(
            speed_m_s=self.number(p, "plan", "speed_m_s", _positive, _SPEED),
            max_steer_deg=self.number(p, "plan", "max_steer_deg", _steering, _DEGREES, None),
            maneuver=self.choice(p, "plan", "maneuver", MANEUVERS),
            turn=self.choice(p, "plan", "turn", TURNS),
            headland_m=headland_m,
            waypoint_tolerance_m=self.number(p, "plan", "waypoint_tolerance_m", _positive, _METRES, 0.1),
            max_mission_items=self.integer(p.get("max_mission_items", 655), "plan.max_mission_items", 3, None),
            work_headland=self.flag(p.get("work_headland", True), "plan.work_headland"),
            corners=self.choice(p, "plan", "corners", CORNERS),
            safety_m=self.number(p, "plan", "safety_m", _positive, _METRES, None),
        )

    def flag(self, value: object, name: str) -> bool:
        if not isinstance(value, bool):
            self.fail(name, f"must be true or false, got {_show(value)}")
        return value

    def signing(self, data: object) -> Signing:
        s = self.mapping(data, "signing", ("key_env",), ())
        key_env = s["key_env"]
        if not isinstance(key_env, str) or not key_env.strip():
            self.fail("signing.key_env", f"must be the name of an environment variable, got {_show(key_env)}")
        return Signing(key_env=key_env)

    def robots(self, data: object) -> tuple[Robot, ...]:
        if not isinstance(data, list):
            self.fail("robots", f"must be a list of robots (name, sysid, connection), got {_show(data)}")
        if not data:
            self.fail("robots", "must list at least one robot")
        robots: list[Robot] = []
        names: dict[str, int] = {}
        sysids: dict[int, int] = {}
        for i, entry in enumerate(data):
            key = f"robots[{i}]"
            r = self.mapping(entry, key, _ROBOT_KEYS, ())
            name = r["name"]
            if not isinstance(name, str) or not name.strip():
                self.fail(f"{key}.name", f"must be a non-empty string, got {_show(name)}")
            if name in names:
                self.fail(f"{key}.name", f"{name!r} is used by robots[{names[name]}] too")
            sysid = self.integer(r["sysid"], f"{key}.sysid", 1, 255)
            if sysid in sysids:
                self.fail(f"{key}.sysid", f"{sysid} is used by robots[{sysids[sysid]}] too")
            try:
                parse_connection(r["connection"])
            except FleetError as exc:
                self.fail(f"{key}.connection", str(exc))
            names[name], sysids[sysid] = i, i
            robots.append(Robot(name=name, sysid=sysid, connection=r["connection"]))
        return tuple(robots)


def _join(prefix: str, name: object) -> str:
    return f"{prefix}.{name}" if prefix else str(name)
