"""Tests for fleet files: the shipped fleets, defaults, connection strings and every bad input."""
from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from missionkit.cli import main
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from missionkit.errors import FleetError
from missionkit.fleet import (
    MANEUVERS, TURNS, Fleet, PlanSettings, Robot, Signing, Vehicle, load_fleet, parse_connection, parse_fleet,
)
from missionkit.resources import missions_dir

FLEETS = missions_dir() / "fleets"

BASE: dict[str, Any] = {
    "vehicle": {
        "wheelbase_m": 1.2,
        "max_steer_deg": 30,
        "max_steer_rate_deg_s": 45,
        "max_speed_m_s": 3.5,
        "working_width_m": 1.0,
    },
    "plan": {"speed_m_s": 2.0},
    "robots": [
        {"name": "r1", "sysid": 1, "connection": "tcp:127.0.0.1:5760"},
        {"name": "r2", "sysid": 2, "connection": "tcp:127.0.0.1:5770"},
        {"name": "r3", "sysid": 3, "connection": "tcp:127.0.0.1:5780"},
    ],
}


def write(tmp_path: Path, data: Any, name: str = "fleet.yaml") -> Path:
    """Dump `data` as YAML into a file under tmp_path."""
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return path


def changed(change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    """A deep copy of BASE with `change` applied."""
    data = copy.deepcopy(BASE)
    change(data)
    return data


def setter(section: str, key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    return lambda d: d[section].__setitem__(key, value)


def robot(i: int, key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    return lambda d: d["robots"][i].__setitem__(key, value)


@pytest.mark.parametrize(
    ("n", "cap", "maneuver"), [(3, 21, "formation"), (4, 18, "formation"), (8, 12, "formation")]
)
def test_shipped_fleets(n: int, cap: float, maneuver: str) -> None:
    path = FLEETS / f"paper-n{n}.yaml"
    fleet = load_fleet(path)
    assert fleet.source == str(path)
    assert fleet.n == n
    assert fleet.vehicle == Vehicle(1.2, 30.0, 45.0, 3.5, 1.0, 1.0, None)
    assert fleet.plan == PlanSettings(2.0, float(cap), maneuver, "auto", None, 0.1, 655)
    assert fleet.signing is None
    assert [r.name for r in fleet.robots] == [f"r{i}" for i in range(1, n + 1)]
    assert [r.sysid for r in fleet.robots] == list(range(1, n + 1))
    assert [parse_connection(r.connection) for r in fleet.robots] == [
        ("tcp", "127.0.0.1", 5760 + 10 * i) for i in range(n)
    ]


@pytest.mark.parametrize(
    ("n", "expected"),
    [
        (1, (0.0,)),
        (3, (1.0, 0.0, -1.0)),
        (4, (1.5, 0.5, -0.5, -1.5)),
        (8, (3.5, 2.5, 1.5, 0.5, -0.5, -1.5, -2.5, -3.5)),
    ],
)
def test_offsets(n: int, expected: tuple[float, ...]) -> None:
    fleet = parse_fleet(changed(lambda d: d.__setitem__("robots", [
        {"name": f"r{i}", "sysid": i, "connection": f"udpin:0.0.0.0:{14550 + i}"} for i in range(1, n + 1)
    ])))
    assert fleet.offsets_m == pytest.approx(expected)


def test_offsets_scale_with_working_width() -> None:
    assert parse_fleet(changed(setter("vehicle", "working_width_m", 2.5))).offsets_m == (2.5, 0.0, -2.5)


def test_defaults(tmp_path: Path) -> None:
    fleet = load_fleet(write(tmp_path, BASE))
    assert fleet.vehicle.max_accel_m_s2 == 1.0
    assert fleet.vehicle.max_lateral_accel_m_s2 is None
    assert fleet.plan == PlanSettings(speed_m_s=2.0)
    assert fleet.plan.maneuver == "formation" and fleet.plan.turn == "auto"
    assert fleet.plan.headland_m is None
    assert fleet.plan.waypoint_tolerance_m == 0.1 and fleet.plan.max_mission_items == 655
    assert fleet.signing is None


def test_all_optional_keys(tmp_path: Path) -> None:
    data = changed(lambda d: (
        d["vehicle"].update(max_accel_m_s2=0.5, max_lateral_accel_m_s2=2.0),
        d["plan"].update(max_steer_deg=18, maneuver="realign-before", turn="loop", headland_m=12.5,
                         waypoint_tolerance_m=0.3, max_mission_items=100),
        d.__setitem__("signing", {"key_env": "MISSIONKIT_KEY"}),
    ))
    fleet = load_fleet(write(tmp_path, data))
    assert fleet.vehicle.max_accel_m_s2 == 0.5 and fleet.vehicle.max_lateral_accel_m_s2 == 2.0
    assert fleet.plan == PlanSettings(2.0, 18.0, "realign-before", "loop", 12.5, 0.3, 100)
    assert fleet.signing == Signing("MISSIONKIT_KEY")


@pytest.mark.parametrize(("value", "expected"), [("auto", None), (0, 0.0), (7, 7.0), (12.5, 12.5)])
def test_headland(value: Any, expected: float | None) -> None:
    assert parse_fleet(changed(setter("plan", "headland_m", value))).plan.headland_m == expected


def test_helpers() -> None:
    fleet = parse_fleet(BASE)
    one = fleet.with_robots([Robot("solo", 9, "COM3")])
    assert one.n == 1 and one.robots == (Robot("solo", 9, "COM3"),) and one.vehicle == fleet.vehicle
    slower = fleet.with_plan(speed_m_s=1.0, turn="flat")
    assert slower.plan.speed_m_s == 1.0 and slower.plan.turn == "flat" and slower.robots == fleet.robots
    assert fleet.plan.speed_m_s == 2.0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("tcp:127.0.0.1:5760", ("tcp", "127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5760", ("tcpin", "0.0.0.0", 5760)),
        ("udp:localhost:14550", ("udp", "localhost", 14550)),
        ("udpin:0.0.0.0:14550", ("udpin", "0.0.0.0", 14550)),
        ("udpout:robot-3.farm.lan:65535", ("udpout", "robot-3.farm.lan", 65535)),
        ("tcp:[::1]:5760", ("tcp", "::1", 5760)),
        ("udpout:[fe80::1]:1", ("udpout", "fe80::1", 1)),
        ("/dev/ttyUSB0", ("serial", "/dev/ttyUSB0", None)),
        ("/dev/ttyACM1,57600", ("serial", "/dev/ttyACM1", 57600)),
        ("/dev/serial/by-id/usb-ArduPilot-if00,115200", ("serial", "/dev/serial/by-id/usb-ArduPilot-if00", 115200)),
        ("COM3", ("serial", "COM3", None)),
        ("COM12,921600", ("serial", "COM12", 921600)),
    ],
)
def test_parse_connection_good(text: str, expected: tuple[str, str, int | None]) -> None:
    assert parse_connection(text) == expected


@pytest.mark.parametrize(
    "text",
    [
        "", "tcp", "tcp:", "tcp:127.0.0.1", "tcp::5760", "tcp:127.0.0.1:0", "tcp:127.0.0.1:65536",
        "tcp:127.0.0.1:port", "tcp:127.0.0.1:-1", "ftp:127.0.0.1:21", "TCP:127.0.0.1:5760",
        "tcp:300.1.1.1:5760", "tcp:::1:5760", "tcp:[::g]:5760", "tcp:host name:5760", "tcp:-bad:5760",
        " tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760:1", "udp:127.0.0.1:5760,57600",
        "/dev/", "/dev/ttyUSB0,", "/dev/ttyUSB0,0", "/dev/ttyUSB0,fast", "/dev/tty USB0", "ttyUSB0",
        "COM", "COM0", "COM3,", "COM3,-9600", "LPT1",
    ],
)
def test_parse_connection_bad(text: str) -> None:
    with pytest.raises(FleetError, match="malformed connection string"):
        parse_connection(text)


def _raw(text: str | bytes) -> Callable[[Path], Path]:
    def make(tmp_path: Path) -> Path:
        path = tmp_path / "fleet.yaml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return path
    return make


def _data(change: Callable[[dict[str, Any]], None]) -> Callable[[Path], Path]:
    return lambda tmp_path: write(tmp_path, changed(change))


def _drop(section: str, key: str | None = None) -> Callable[[dict[str, Any]], None]:
    return lambda d: d.pop(section) if key is None else d[section].pop(key)


BAD: list[tuple[str, Callable[[Path], Path], str]] = [
    ("missing file", lambda p: p / "nope.yaml", "cannot read fleet file"),
    ("directory", lambda p: p, "cannot read fleet file"),
    ("not utf-8", _raw(b"vehicle: {wheelbase_m: \xff}\n"), "cannot read fleet file"),
    ("empty file", _raw(""), "top level"),
    ("only comments", _raw("# nothing here\n"), "top level"),
    ("invalid yaml", _raw("vehicle:\n  wheelbase_m: 1.2\n bad: [1, 2\n"), "line "),
    ("tab yaml", _raw("vehicle:\n\twheelbase_m: 1.2\n"), "line 2, column 1"),
    ("top level list", _raw("- vehicle\n- plan\n"), "top level"),
    ("top level scalar", _raw("hello\n"), "top level"),
    ("missing vehicle", _data(_drop("vehicle")), "vehicle"),
    ("missing plan", _data(_drop("plan")), "plan"),
    ("missing robots", _data(_drop("robots")), "robots"),
    ("vehicle not mapping", _data(lambda d: d.__setitem__("vehicle", [1.2, 30])), "vehicle"),
    ("plan null", _data(lambda d: d.__setitem__("plan", None)), "plan"),
    ("missing wheelbase", _data(_drop("vehicle", "wheelbase_m")), "vehicle.wheelbase_m"),
    ("missing steer rate", _data(_drop("vehicle", "max_steer_rate_deg_s")), "vehicle.max_steer_rate_deg_s"),
    ("missing speed", _data(_drop("plan", "speed_m_s")), "plan.speed_m_s"),
    ("missing robot name", _data(lambda d: d["robots"][1].pop("name")), "robots[1].name"),
    ("missing connection", _data(lambda d: d["robots"][2].pop("connection")), "robots[2].connection"),
    ("unknown section", _data(lambda d: d.__setitem__("vehicles", {})), "vehicles"),
    ("unknown vehicle key", _data(setter("vehicle", "wheel_base_m", 1.2)), "vehicle.wheel_base_m"),
    ("unknown plan key", _data(setter("plan", "speed", 2.0)), "plan.speed"),
    ("unknown robot key", _data(robot(0, "port", 5760)), "robots[0].port"),
    ("unknown signing key", _data(lambda d: d.__setitem__("signing", {"key_env": "K", "key": "x"})), "signing.key"),
    ("string number", _data(setter("vehicle", "wheelbase_m", "1.2")), "vehicle.wheelbase_m"),
    ("boolean number", _data(setter("vehicle", "max_speed_m_s", True)), "vehicle.max_speed_m_s"),
    ("null number", _data(setter("vehicle", "working_width_m", None)), "vehicle.working_width_m"),
    ("list number", _data(setter("plan", "speed_m_s", [2.0])), "plan.speed_m_s"),
    ("numeric name", _data(robot(0, "name", 1)), "robots[0].name"),
    ("empty name", _data(robot(0, "name", "")), "robots[0].name"),
    ("numeric connection", _data(robot(1, "connection", 5760)), "robots[1].connection"),
    ("numeric maneuver", _data(setter("plan", "maneuver", 3)), "plan.maneuver"),
    ("negative wheelbase", _data(setter("vehicle", "wheelbase_m", -1.2)), "vehicle.wheelbase_m"),
    ("zero wheelbase", _data(setter("vehicle", "wheelbase_m", 0)), "vehicle.wheelbase_m"),
    ("zero width", _data(setter("vehicle", "working_width_m", 0.0)), "vehicle.working_width_m"),
    ("negative headland", _data(setter("plan", "headland_m", -1)), "plan.headland_m"),
    ("bad headland word", _data(setter("plan", "headland_m", "automatic")), "plan.headland_m"),
    ("zero tolerance", _data(setter("plan", "waypoint_tolerance_m", 0)), "plan.waypoint_tolerance_m"),
    ("zero steering", _data(setter("vehicle", "max_steer_deg", 0)), "vehicle.max_steer_deg"),
    ("right-angle steering", _data(setter("vehicle", "max_steer_deg", 90)), "vehicle.max_steer_deg"),
    ("negative plan steering", _data(setter("plan", "max_steer_deg", -18)), "plan.max_steer_deg"),
    ("huge plan steering", _data(setter("plan", "max_steer_deg", 120)), "plan.max_steer_deg"),
    ("zero steer rate", _data(setter("vehicle", "max_steer_rate_deg_s", 0)), "vehicle.max_steer_rate_deg_s"),
    ("zero max speed", _data(setter("vehicle", "max_speed_m_s", 0)), "vehicle.max_speed_m_s"),
    ("negative cruise speed", _data(setter("plan", "speed_m_s", -2.0)), "plan.speed_m_s"),
    ("zero accel", _data(setter("vehicle", "max_accel_m_s2", 0)), "vehicle.max_accel_m_s2"),
    ("negative lateral accel", _data(setter("vehicle", "max_lateral_accel_m_s2", -2)),
     "vehicle.max_lateral_accel_m_s2"),
    ("nan", _raw("vehicle: {wheelbase_m: .nan, max_steer_deg: 30, max_steer_rate_deg_s: 45, max_speed_m_s: 3.5,"
                 " working_width_m: 1}\nplan: {speed_m_s: 2}\nrobots: [{name: r1, sysid: 1, connection: COM1}]\n"),
     "vehicle.wheelbase_m"),
    ("inf", _data(setter("plan", "speed_m_s", float("inf"))), "plan.speed_m_s"),
    ("huge int", _data(setter("vehicle", "max_speed_m_s", 10**400)), "vehicle.max_speed_m_s"),
    ("few mission items", _data(setter("plan", "max_mission_items", 2)), "plan.max_mission_items"),
    ("float mission items", _data(setter("plan", "max_mission_items", 655.5)), "plan.max_mission_items"),
    ("string mission items", _data(setter("plan", "max_mission_items", "655")), "plan.max_mission_items"),
    ("unknown maneuver", _data(setter("plan", "maneuver", "zigzag")), "plan.maneuver"),
    ("unknown turn", _data(setter("plan", "turn", "u-turn")), "plan.turn"),
    ("duplicate name", _data(robot(2, "name", "r1")), "robots[2].name"),
    ("duplicate sysid", _data(robot(2, "sysid", 1)), "robots[2].sysid"),
    ("zero sysid", _data(robot(0, "sysid", 0)), "robots[0].sysid"),
    ("sysid 256", _data(robot(1, "sysid", 256)), "robots[1].sysid"),
    ("float sysid", _data(robot(1, "sysid", 2.0)), "robots[1].sysid"),
    ("string sysid", _data(robot(1, "sysid", "2")), "robots[1].sysid"),
    ("boolean sysid", _data(robot(1, "sysid", True)), "robots[1].sysid"),
    ("malformed connection", _data(robot(1, "connection", "tcp:127.0.0.1")), "robots[1].connection"),
    ("bad port", _data(robot(2, "connection", "udp:127.0.0.1:70000")), "robots[2].connection"),
    ("zero robots", _data(lambda d: d.__setitem__("robots", [])), "robots"),
    ("robots mapping", _data(lambda d: d.__setitem__("robots", {"r1": {"sysid": 1}})), "robots"),
    ("robots null", _data(lambda d: d.__setitem__("robots", None)), "robots"),
    ("robot entry string", _data(lambda d: d["robots"].__setitem__(1, "r2")), "robots[1]"),
    ("robot entry list", _data(lambda d: d["robots"].__setitem__(0, ["r1", 1, "COM1"])), "robots[0]"),
    ("signing not mapping", _data(lambda d: d.__setitem__("signing", "MISSIONKIT_KEY")), "signing"),
    ("signing missing key", _data(lambda d: d.__setitem__("signing", {})), "signing.key_env"),
    ("signing empty", _data(lambda d: d.__setitem__("signing", {"key_env": ""})), "signing.key_env"),
    ("signing number", _data(lambda d: d.__setitem__("signing", {"key_env": 12})), "signing.key_env"),
]


@pytest.mark.parametrize(("make", "key"), [case[1:] for case in BAD], ids=[case[0] for case in BAD])
def test_bad_input(tmp_path: Path, make: Callable[[Path], Path], key: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = make(tmp_path)
    with pytest.raises(FleetError) as info:
        load_fleet(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert key in message
    assert "\n" not in message and "\r" not in message
    for argv in (["constraints", "--fleet", str(path)], ["plan", "--field", "F1", "--fleet", str(path), "--out", str(tmp_path / "out")]):
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err


def test_messages_read_well(tmp_path: Path) -> None:
    def message(change: Callable[[dict[str, Any]], None]) -> str:
        path = write(tmp_path, changed(change))
        with pytest.raises(FleetError) as info:
            load_fleet(path)
        return str(info.value).removeprefix(f"{path}: ")

    assert message(setter("vehicle", "wheelbase_m", -1.2)) == (
        "vehicle.wheelbase_m: must be a positive number of metres, got -1.2"
    )
    assert message(robot(2, "sysid", 1)) == "robots[2].sysid: 1 is used by robots[0] too"
    assert message(setter("plan", "maneuver", "zigzag")) == (
        "plan.maneuver: must be one of formation, realign-during, realign-before, independent, auto, got 'zigzag'"
    )
    typo = message(setter("vehicle", "wheelbase", 1.2))
    assert typo.startswith("vehicle.wheelbase: unknown key (did you mean wheelbase_m?)")
    assert "max_lateral_accel_m_s2" in typo
    assert "(a string)" in message(setter("vehicle", "wheelbase_m", "1.2"))


def test_parse_fleet_names_source() -> None:
    with pytest.raises(FleetError, match=r"^<memory>: top level: "):
        parse_fleet([1, 2])
    with pytest.raises(FleetError, match=r"^fleets/x\.yaml: plan\.speed_m_s: "):
        parse_fleet(changed(setter("plan", "speed_m_s", 0)), "fleets/x.yaml")


positive = st.floats(min_value=0, max_value=1e9, exclude_min=True, allow_nan=False, allow_infinity=False)
steering = st.floats(min_value=0, max_value=90, exclude_min=True, exclude_max=True)
names = st.text(st.characters(blacklist_categories=("Cs", "Cc")), min_size=1, max_size=8).filter(str.strip)
connections = st.one_of(
    st.builds("tcp:127.0.0.1:{}".format, st.integers(1, 65535)),
    st.builds("udpout:[::1]:{}".format, st.integers(1, 65535)),
    st.builds("/dev/ttyUSB{},{}".format, st.integers(0, 9), st.integers(1, 10**7)),
    st.builds("COM{}".format, st.integers(1, 256)),
)


@st.composite
def fleets(draw: st.DrawFn) -> Fleet:
    """A random valid fleet."""
    n = draw(st.integers(1, 8))
    robots = tuple(
        Robot(name, sysid, draw(connections))
        for name, sysid in zip(
            draw(st.lists(names, min_size=n, max_size=n, unique=True)),
            draw(st.lists(st.integers(1, 255), min_size=n, max_size=n, unique=True)),
        )
    )
    vehicle = Vehicle(*(draw(x) for x in (positive, steering, positive, positive, positive, positive)),
                      draw(st.none() | positive))
    plan = PlanSettings(
        speed_m_s=draw(positive),
        max_steer_deg=draw(st.none() | steering),
        maneuver=draw(st.sampled_from(MANEUVERS)),
        turn=draw(st.sampled_from(TURNS)),
        headland_m=draw(st.none() | st.floats(0, 1e6)),
        waypoint_tolerance_m=draw(positive),
        max_mission_items=draw(st.integers(3, 10**6)),
    )
    signing = draw(st.none() | st.builds(Signing, names))
    return Fleet(vehicle, plan, robots, signing)


def as_yaml_data(fleet: Fleet) -> dict[str, Any]:
    """The fleet as fleet-file data, with optional None values left out or written as auto."""
    plan = dataclasses.asdict(fleet.plan)
    plan["headland_m"] = "auto" if plan["headland_m"] is None else plan["headland_m"]
    data: dict[str, Any] = {
        "vehicle": {k: v for k, v in dataclasses.asdict(fleet.vehicle).items() if v is not None},
        "plan": {k: v for k, v in plan.items() if v is not None},
        "robots": [dataclasses.asdict(r) for r in fleet.robots],
    }
    if fleet.signing is not None:
        data["signing"] = dataclasses.asdict(fleet.signing)
    return data


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fleet=fleets())
def test_round_trip(tmp_path: Path, fleet: Fleet) -> None:
    path = write(tmp_path, as_yaml_data(fleet), "round-trip.yaml")
    assert load_fleet(path) == dataclasses.replace(fleet, source=str(path))


def test_shipped_fleet_by_name():
    from missionkit.fleet import shipped_fleet_names

    assert shipped_fleet_names() == ["paper-n3", "paper-n4", "paper-n8"]
    assert load_fleet("paper-n8").n == 8
