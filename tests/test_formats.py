"""Mission files: .waypoints against pymavlink and Mission Planner variants, .plan, GeoJSON and KML."""
import os

os.environ["MAVLINK20"] = "1"

import dataclasses
import json
import math
import random
import xml.etree.ElementTree as ET

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavwp
from shapely.geometry import MultiPolygon, Polygon, box

from missionkit.errors import InputError
from missionkit.mission.formats import (
    KML_NS,
    fleet_geojson,
    fleet_kml,
    parse_plan,
    parse_waypoints,
    plan_json,
    read_mission_file,
    waypoints_text,
)
from missionkit.mission.item import Mission, MissionItem

NS = {"k": KML_NS}


def home(lat: float, lon: float, alt: float = 0.0) -> MissionItem:
    return MissionItem(0, 16, 0, x=round(lat * 1e7), y=round(lon * 1e7), z=alt, current=1)


def wp(seq: int, lat: float, lon: float, hold: float = 0.0, yaw: float = 0.0) -> MissionItem:
    return MissionItem(seq, 16, 3, param1=hold, param4=yaw, x=round(lat * 1e7), y=round(lon * 1e7))


def speed(seq: int, m_s: float) -> MissionItem:
    return MissionItem(seq, 178, 2, param1=1.0, param2=m_s, param3=-1.0)


def mission(lat0: float, lon0: float, robot: str = "r1", sysid: int = 1, part: int = 1, parts: int = 1) -> Mission:
    """Home, an initial speed, three waypoints with a slower stretch between them."""
    d = 1e-4
    items = (
        home(lat0, lon0, 0.0),
        speed(1, 2.0),
        wp(2, lat0 + d, lon0),
        wp(3, lat0 + 2 * d, lon0 + d, hold=1.5),
        speed(4, 1.25),
        wp(5, lat0 + 2 * d, lon0 + 2 * d, yaw=math.nan),
        speed(6, 2.45),
    )
    return Mission(robot, sysid, part, parts, items, cruise_speed_m_s=2.0)


MONTOLDRE = mission(46.3371234, 3.4345678)
WEST = mission(46.3371234, -1.5512345, robot="r2", sysid=2)
SOUTH = mission(-33.8712345, 151.2098765, robot="r3", sysid=3)
EXTREMES = Mission(
    "rx", 9, 1, 1, (MissionItem(0, 16, 0, x=-900000000, y=1800000000, current=1), wp(1, 89.9999999, -179.9999999)), 0.5
)
MISSIONS = [MONTOLDRE, WEST, SOUTH, EXTREMES]


def key(items: list[MissionItem]) -> list[tuple]:
    """Items as tuples that compare bit-exactly, NaN included."""
    return [tuple(repr(v) if isinstance(v, float) else v for v in dataclasses.astuple(it)) for it in items]


def test_text_layout():
    lines = waypoints_text(MONTOLDRE).split("\n")
    assert lines[0] == "QGC WPL 110" and lines[-1] == ""
    assert lines[1] == "0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t46.33712340\t3.43456780\t0.000000\t1"
    assert lines[2].split("\t")[:8] == ["1", "0", "2", "178", "1.000000", "2.000000", "-1.000000", "0.000000"]
    assert lines[3].split("\t")[8:] == ["46.33722340", "3.43456780", "0.000000", "1"]
    assert all(len(ln.split("\t")) == 12 for ln in lines[1:-1])


@pytest.mark.parametrize("m", MISSIONS, ids=lambda m: m.robot)
def test_pymavlink_loads_what_we_write(tmp_path, m):
    path = tmp_path / f"{m.stem}.waypoints"
    path.write_text(waypoints_text(m))
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(m.items)
    for ours, theirs in zip(m.items, (loader.wp(i) for i in range(loader.count()))):
        assert (theirs.seq, theirs.command, theirs.frame) == (ours.seq, ours.command, ours.frame)
        assert (theirs.current, theirs.autocontinue) == (ours.current, ours.autocontinue)
        theirs_p = [theirs.param1, theirs.param2, theirs.param3, theirs.param4, theirs.z]
        ours_p = [ours.param1, ours.param2, ours.param3, ours.param4, ours.z]
        assert list(map(repr, theirs_p)) == list(map(repr, ours_p))
        assert abs(theirs.x - ours.lat) < 1e-7 and abs(theirs.y - ours.lon) < 1e-7


@pytest.mark.parametrize("m", MISSIONS, ids=lambda m: m.robot)
def test_waypoints_round_trip_examples(m):
    assert key(parse_waypoints(waypoints_text(m), "x.waypoints")) == key(list(m.items))


def test_degrees_text_round_trip_is_exact():
    rng = random.Random(7)
    xs = [0, 1, -1, 900000000, -900000000, 1800000000, -1800000000]
    xs += [rng.randint(-1800000000, 1800000000) for _ in range(50000)]
    assert all(round(float(f"{x / 1e7:.8f}") * 1e7) == x for x in xs)


lat_e7 = st.integers(-900000000, 900000000)
lon_e7 = st.integers(-1800000000, 1800000000)
three_decimals = st.integers(50, 10000).map(lambda n: n / 1000)
any_float = st.floats(allow_nan=False, allow_infinity=False)
nav = st.tuples(st.just("wp"), lat_e7, lon_e7, st.one_of(st.just(0.0), three_decimals, any_float),
                st.one_of(st.just(0.0), st.just(math.nan)), any_float)
spd = st.tuples(st.just("speed"), three_decimals)


@settings(max_examples=150, deadline=None)
@given(lat_e7, lon_e7, any_float, st.lists(st.one_of(nav, spd), max_size=12), three_decimals)
def test_waypoints_and_plan_round_trip(hx, hy, hz, specs, cruise):
    items = [MissionItem(0, 16, 0, x=hx, y=hy, z=hz, current=1)]
    for seq, s in enumerate(specs, 1):
        if s[0] == "wp":
            items.append(MissionItem(seq, 16, 3, param1=s[3], param4=s[4], x=s[1], y=s[2], z=s[5]))
        else:
            items.append(speed(seq, s[1]))
    m = Mission("r1", 1, 1, 1, tuple(items), cruise)
    assert key(parse_waypoints(waypoints_text(m), "h.waypoints")) == key(items)
    text = json.dumps(plan_json(m), allow_nan=False)
    assert key(parse_plan(text, "h.plan")) == key(items)


def mp_variants(text: str) -> dict[str, str]:
    lines = text.splitlines()
    return {
        "spaces": "\n".join(ln.replace("\t", "  ") for ln in lines),
        "commas": "\n".join(ln.replace("\t", ",") for ln in lines),
        "comma-space": "\n".join(ln.replace("\t", ", ") for ln in lines),
        "comments": "\n".join([lines[0], "# exported by hand", ""] + [f"{ln}\n  # after {i}" for i, ln in enumerate(lines[1:])]),
        "crlf": "\r\n".join(lines) + "\r\n",
        "bom-no-final-newline": "\ufeff" + "\n".join(lines),
        "mixed": "\r\n".join(ln.replace("\t", " \t ") for ln in lines) + "\r\n\r\n",
    }


@pytest.mark.parametrize("variant", list(mp_variants(waypoints_text(WEST))))
def test_mission_planner_variants_parse_the_same(variant):
    text = mp_variants(waypoints_text(WEST))[variant]
    assert key(parse_waypoints(text, "mp.waypoints")) == key(list(WEST.items))


GOOD = waypoints_text(MONTOLDRE).splitlines()


def with_line(n: int, line: str) -> str:
    """The good file with line n (1-based, header is 1) replaced."""
    lines = list(GOOD)
    lines[n - 1] = line
    return "\n".join(lines) + "\n"


def with_field(n: int, field: int, value: str) -> str:
    parts = GOOD[n - 1].split("\t")
    parts[field - 1] = value
    return with_line(n, "\t".join(parts))


BAD_WAYPOINTS = {
    "empty": ("", 1, "empty file"),
    "blank only": ("\n\n  \n", 1, "empty file"),
    "wrong header": (with_line(1, "QGC WPL 100"), 1, "QGC WPL 110"),
    "no header": ("\n".join(GOOD[1:]), 1, "header"),
    "header only": ("QGC WPL 110\n", 1, "no mission items"),
    "11 fields": (with_line(3, "\t".join(GOOD[2].split("\t")[:11])), 3, "11 fields, expected 12"),
    "13 fields": (with_line(4, GOOD[3] + "\t0"), 4, "13 fields, expected 12"),
    "lat not a number": (with_field(4, 9, "abc"), 4, "field 9 (LAT) is not a number: 'abc'"),
    "decimal comma": (with_field(3, 6, "2,5"), 3, "13 fields, expected 12"),
    "alt not a number": (with_field(3, 11, "1_000"), 3, "field 11 (ALT) is not a number"),
    "nan lat": (with_field(4, 9, "nan"), 4, "LAT is nan"),
    "inf lon": (with_field(5, 10, "-inf"), 5, "LON is -inf"),
    "lat > 90": (with_field(4, 9, "90.5"), 4, "LAT 90.5 is outside ±90°"),
    "lon < -180": (with_field(2, 10, "-180.00000010"), 2, "LON -180.0000001 is outside ±180°"),
    "index not integer": (with_field(3, 1, "1.5"), 3, "field 1 (INDEX) is not an integer: '1.5'"),
    "frame not integer": (with_field(3, 3, "3.0"), 3, "field 3 (FRAME) is not an integer"),
    "command not integer": (with_field(4, 4, "WAYPOINT"), 4, "field 4 (COMMAND) is not an integer"),
    "current not integer": (with_field(2, 2, "true"), 2, "field 2 (CURRENT) is not an integer"),
    "autocontinue not integer": (with_field(5, 12, "1e0"), 5, "field 12 (AUTOCONTINUE) is not an integer"),
    "negative frame": (with_field(5, 3, "-1"), 5, "field 3 (FRAME) -1 is outside 0..255"),
    "index skipped": (with_field(4, 1, "3"), 4, "INDEX 3, expected 2"),
    "index not from 0": (with_field(2, 1, "1"), 2, "INDEX 1, expected 0"),
}


@pytest.mark.parametrize("case", list(BAD_WAYPOINTS))
def test_malformed_waypoints_name_path_and_line(case):
    text, line, what = BAD_WAYPOINTS[case]
    with pytest.raises(InputError) as exc:
        parse_waypoints(text, "fields/bad.waypoints")
    msg = str(exc.value)
    assert msg.startswith(f"fields/bad.waypoints: line {line}: ")
    assert what in msg and "\n" not in msg


def test_plan_document_is_exactly_qgc_layout():
    m = Mission("r1", 1, 1, 1, (home(46.33, 3.43, 0.0), speed(1, 2.45), wp(2, 46.3301, 3.4301, yaw=math.nan)), 2.5)
    doc = json.loads(json.dumps(plan_json(m)))
    assert doc == {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "missionkit",
        "mission": {
            "version": 2,
            "firmwareType": 3,
            "vehicleType": 10,
            "cruiseSpeed": 2.5,
            "hoverSpeed": 2.5,
            "plannedHomePosition": [46.33, 3.43, 0.0],
            "items": [
                {"type": "SimpleItem", "command": 178, "frame": 2, "autoContinue": True, "doJumpId": 1,
                 "params": [1.0, 2.45, -1.0, 0.0, 0.0, 0.0, 0.0]},
                {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True, "doJumpId": 2,
                 "params": [0.0, 0.0, 0.0, None, 46.3301, 3.4301, 0.0]},
            ],
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }


@pytest.mark.parametrize("m", MISSIONS, ids=lambda m: m.robot)
def test_plan_round_trip_examples(m):
    text = json.dumps(plan_json(m), indent=4, allow_nan=False)
    assert key(parse_plan(text, "x.plan")) == key(list(m.items))


def plan_with(change) -> str:
    doc = plan_json(MONTOLDRE)
    change(doc)
    return json.dumps(doc)


def _set(path: list, value):
    def change(doc):
        obj = doc
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return change


def _drop(path: list):
    def change(doc):
        obj = doc
        for k in path[:-1]:
            obj = obj[k]
        del obj[path[-1]]
    return change


BAD_PLANS = {
    "invalid json": ('{"fileType": "Plan",\n "mission": [}', "line 2: invalid JSON"),
    "not an object": ("[1, 2]", "top level: expected an object"),
    "wrong fileType": (plan_with(_set(["fileType"], "GeoFence")), "fileType: expected 'Plan', got 'GeoFence'"),
    "no mission": (plan_with(_drop(["mission"])), "top level: missing key 'mission'"),
    "no items": (plan_with(_drop(["mission", "items"])), "mission: missing key 'items'"),
    "items not a list": (plan_with(_set(["mission", "items"], {})), "mission.items: expected a list, got an object"),
    "no home": (plan_with(_drop(["mission", "plannedHomePosition"])), "mission: missing key 'plannedHomePosition'"),
    "short home": (plan_with(_set(["mission", "plannedHomePosition"], [46.3, 3.4])), "mission.plannedHomePosition: expected 3"),
    "home lat": (plan_with(_set(["mission", "plannedHomePosition"], [95.0, 3.4, 0])), "mission.plannedHomePosition: LAT 95.0"),
    "item not object": (plan_with(_set(["mission", "items", 1], 3)), "mission.items[1]: expected an object, got a number"),
    "complex item": (plan_with(_set(["mission", "items", 2], {"type": "ComplexItem", "complexItemType": "survey"})),
                     "mission.items[2]: ComplexItem (survey) is not supported"),
    "unknown type": (plan_with(_set(["mission", "items", 0, "type"], "Thing")), "mission.items[0].type: unknown item type"),
    "no command": (plan_with(_drop(["mission", "items", 3, "command"])), "mission.items[3]: missing key 'command'"),
    "command string": (plan_with(_set(["mission", "items", 3, "command"], "16")),
                       "mission.items[3].command: expected an integer, got a string"),
    "frame bool": (plan_with(_set(["mission", "items", 3, "frame"], True)), "mission.items[3].frame: expected an integer"),
    "autoContinue int": (plan_with(_set(["mission", "items", 0, "autoContinue"], 1)),
                         "mission.items[0].autoContinue: expected true or false"),
    "params 6": (plan_with(_set(["mission", "items", 3, "params"], [0, 0, 0, 0, 46.3, 3.4])), "mission.items[3].params: expected a list of 7"),
    "params string": (plan_with(_set(["mission", "items", 3, "params"], [0, 0, 0, "a", 46.3, 3.4, 0])),
                      "mission.items[3].params: expected a list of 7"),
    "params null lat": (plan_with(_set(["mission", "items", 3, "params"], [0, 0, 0, 0, None, 3.4, 0])),
                        "mission.items[3].params: LAT is nan"),
    "params lon": (plan_with(_set(["mission", "items", 3, "params"], [0, 0, 0, 0, 46.3, 181, 0])),
                   "mission.items[3].params: LON 181"),
}


@pytest.mark.parametrize("case", list(BAD_PLANS))
def test_malformed_plans_name_path_and_json_path(case):
    text, what = BAD_PLANS[case]
    with pytest.raises(InputError) as exc:
        parse_plan(text, "out/r1.plan")
    msg = str(exc.value)
    assert msg.startswith("out/r1.plan: ") and what in msg and "\n" not in msg


def test_read_mission_file_by_extension(tmp_path):
    for name in ("r2.waypoints", "r2.TXT"):
        (tmp_path / name).write_text(waypoints_text(WEST))
        assert key(read_mission_file(tmp_path / name)) == key(list(WEST.items))
    (tmp_path / "r2.plan").write_text(json.dumps(plan_json(WEST)))
    assert key(read_mission_file(str(tmp_path / "r2.plan"))) == key(list(WEST.items))
    (tmp_path / "bad.waypoints").write_text(with_field(4, 9, "abc"))
    with pytest.raises(InputError, match=r"bad\.waypoints: line 4: field 9 \(LAT\)"):
        read_mission_file(tmp_path / "bad.waypoints")


@pytest.mark.parametrize("name, what", [
    ("missing.waypoints", "cannot read"),
    ("dir.plan", "cannot read"),
    ("binary.plan", "not a text file"),
    ("r1.kml", "unknown mission file type '.kml'"),
    ("r1", "unknown mission file type '(none)'"),
])
def test_read_mission_file_errors(tmp_path, name, what):
    (tmp_path / "dir.plan").mkdir()
    (tmp_path / "binary.plan").write_bytes(b"\xff\xfe\x00\x81")
    (tmp_path / "r1.kml").write_text("<kml/>")
    (tmp_path / "r1").write_text(waypoints_text(WEST))
    with pytest.raises(InputError) as exc:
        read_mission_file(tmp_path / name)
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / name) + ": ") and what in msg and "\n" not in msg


FIELD = box(3.4340, 46.3368, 3.4360, 46.3378).difference(box(3.4348, 46.3371, 3.4350, 46.3373))
WORK = MultiPolygon([box(3.4342, 46.3369, 3.4346, 46.3377), box(3.4352, 46.3369, 3.4358, 46.3377)])
FLEET = [
    mission(46.3371234, 3.4345678, robot="r1", sysid=1, part=1, parts=2),
    mission(46.3381234, 3.4345678, robot="r1", sysid=1, part=2, parts=2),
    mission(46.3371234, 3.4355678, robot="r3", sysid=3),
]


def test_fleet_geojson_features():
    doc = json.loads(json.dumps(fleet_geojson(FIELD, WORK, FLEET), allow_nan=False))
    assert doc["type"] == "FeatureCollection"
    feats = doc["features"]
    kinds = [f["properties"]["kind"] for f in feats]
    assert kinds[:2] == ["field", "working_area"]
    assert feats[0]["geometry"]["type"] == "Polygon" and len(feats[0]["geometry"]["coordinates"]) == 2
    assert feats[1]["geometry"]["type"] == "MultiPolygon"
    lines = [f for f in feats if f["properties"]["kind"] == "waypoints"]
    speeds = [f for f in feats if f["properties"]["kind"] == "speed"]
    assert len(lines) == 3 and len(speeds) == 9 and len(feats) == 14
    for f, m in zip(lines, FLEET):
        assert f["properties"] == {"kind": "waypoints", "robot": m.robot, "sysid": m.sysid, "part": m.part,
                                   "parts": m.parts, "items": len(m.items)}
        assert f["geometry"] == {"type": "LineString",
                                 "coordinates": [[it.y / 1e7, it.x / 1e7] for it in m.items if it.is_nav]}
    m = FLEET[2]
    mine = [f for f in speeds if f["properties"]["robot"] == "r3"]
    assert [f["properties"] for f in mine] == [
        {"kind": "speed", "robot": "r3", "part": 1, "seq": s, "speed_m_s": v} for s, v in ((1, 2.0), (4, 1.25), (6, 2.45))
    ]
    assert [f["geometry"]["coordinates"] for f in mine] == [
        [m.items[i].y / 1e7, m.items[i].x / 1e7] for i in (0, 3, 5)
    ]


def test_fleet_kml_structure():
    text = fleet_kml(FIELD, WORK, FLEET)
    root = ET.fromstring(text.encode())
    assert root.tag == f"{{{KML_NS}}}kml"
    doc = root.find("k:Document", NS)
    colours = {s.get("id"): s.find("k:LineStyle/k:color", NS).text for s in doc.findall("k:Style", NS)}
    assert {"field", "working_area", "robot0", "robot1"} <= set(colours)
    assert len(set(colours.values())) == len(colours)
    assert all(len(c) == 8 and int(c, 16) >> 24 == 0xFF for c in colours.values())
    outlines = [pm for pm in doc.findall("k:Placemark", NS) if pm.find(".//k:Polygon", NS) is not None]
    assert [pm.find("k:name", NS).text for pm in outlines] == ["field", "working area"]
    assert len(outlines[0].findall(".//k:innerBoundaryIs", NS)) == 1
    assert len(outlines[1].findall("k:MultiGeometry/k:Polygon", NS)) == 2
    fill = {s.get("id"): s.find("k:PolyStyle/k:fill", NS).text for s in doc.findall("k:Style", NS)}
    assert fill["field"] == fill["working_area"] == "0"
    lines = [pm for pm in doc.findall("k:Placemark", NS) if pm.find("k:LineString", NS) is not None]
    assert [pm.find("k:name", NS).text for pm in lines] == ["r1-1", "r1-2", "r3"]
    assert [pm.find("k:styleUrl", NS).text for pm in lines] == ["#robot0", "#robot0", "#robot1"]
    for pm, m in zip(lines, FLEET):
        coords = pm.find("k:LineString/k:coordinates", NS).text.split()
        nav = [it for it in m.items if it.is_nav]
        assert len(coords) == len(nav)
        lon, lat, alt = coords[0].split(",")
        assert (round(float(lon) * 1e7), round(float(lat) * 1e7), alt) == (nav[0].y, nav[0].x, "0")
    folder = doc.find("k:Folder", NS)
    assert folder.find("k:name", NS).text == "speed changes"
    names = [pm.find("k:name", NS).text for pm in folder.findall("k:Placemark", NS)]
    assert len(names) == 9 and names[-3:] == ["r3 2 m/s", "r3 1.25 m/s", "r3 2.45 m/s"]


def test_direction_changes_are_features_and_placemarks_at_their_waypoints():
    d = 1e-4
    items = (home(46.3371, 3.4345, 0.0), speed(1, 2.0), wp(2, 46.3371 + d, 3.4345),
             MissionItem(3, 194, 2, param1=1.0), wp(4, 46.3371 + d / 2, 3.4345),
             MissionItem(5, 194, 2, param1=0.0), wp(6, 46.3371 + 2 * d, 3.4345))
    m = Mission("r1", 1, 1, 1, items, cruise_speed_m_s=2.0)
    feats = fleet_geojson(FIELD, WORK, [m])["features"]
    rev = [f for f in feats if f["properties"]["kind"] == "reverse"]
    assert [(f["properties"]["seq"], f["properties"]["backwards"]) for f in rev] == [(3, True), (5, False)]
    assert [f["geometry"]["coordinates"] for f in rev] == [[3.4345, 46.3371 + d], [3.4345, 46.3371 + d / 2]]
    root = ET.fromstring(fleet_kml(FIELD, WORK, [m]).encode())
    folders = {f.find("k:name", NS).text: f for f in root.find("k:Document", NS).findall("k:Folder", NS)}
    names = [pm.find("k:name", NS).text for pm in folders["direction changes"].findall("k:Placemark", NS)]
    assert names == ["r1 reverse", "r1 forward"]
    assert "direction changes" not in {f.find("k:name", NS).text
                                       for f in ET.fromstring(fleet_kml(FIELD, WORK, FLEET).encode())
                                       .find("k:Document", NS).findall("k:Folder", NS)}
