"""Mission files: Mission Planner `.waypoints`, QGroundControl `.plan`, and GeoJSON/KML views of a fleet."""
from __future__ import annotations

import colorsys
import json
import math
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator

from missionkit.errors import InputError
from missionkit.mission.item import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SET_REVERSE,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    Mission,
    MissionItem,
)

WPL_HEADER = "QGC WPL 110"
WPL_FIELDS = ("INDEX", "CURRENT", "FRAME", "COMMAND", "P1", "P2", "P3", "P4", "LAT", "LON", "ALT", "AUTOCONTINUE")
_WPL_INT_MAX = {"INDEX": 65535, "CURRENT": 255, "FRAME": 255, "COMMAND": 65535, "AUTOCONTINUE": 255}
_WPL_SEP = re.compile(r"[\s,]+")
_INT = re.compile(r"[+-]?\d+")
_FLOAT = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity)", re.IGNORECASE)
KML_NS = "http://www.opengis.net/kml/2.2"
if TYPE_CHECKING:
    from shapely.geometry import MultiPolygon, Polygon

    Polygonal = Polygon | MultiPolygon


def _num(v: float) -> str:
    """Shortest text that reads back to the same float; integral values as Mission Planner writes them."""
    v = float(v)
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "Infinity" if v > 0 else "-Infinity"
    if v.is_integer() and abs(v) < 1e15:
        return f"{v:.6f}"
    return repr(v)


def _deg(e7: int) -> str:
    return f"{e7 / 1e7:.8f}"


def waypoints_text(mission: Mission) -> str:
    """The mission as a Mission Planner `.waypoints` file (QGC WPL 110), one TAB-separated line per item."""
    lines = [WPL_HEADER]
    for it in mission.items:
        fields = [str(it.seq), str(it.current), str(it.frame), str(it.command)]
        fields += [_num(p) for p in (it.param1, it.param2, it.param3, it.param4)]
        fields += [_deg(it.x), _deg(it.y), _num(it.z), str(it.autocontinue)]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def _latlon_e7(lat: float, lon: float, fail: Callable[[str], InputError]) -> tuple[int, int]:
    """Degrees to int32·1e7 after checking they are finite and on the globe; `fail(what)` raises."""
    for name, v, lim in (("LAT", lat, 90.0), ("LON", lon, 180.0)):
        if not math.isfinite(v):
            raise fail(f"{name} is {v!r}, expected a finite number")
        if abs(v) > lim:
            raise fail(f"{name} {v!r} is outside ±{lim:g}°")
    return round(lat * 1e7), round(lon * 1e7)


def parse_waypoints(text: str, source: str) -> list[MissionItem]:
    """Read a QGC WPL 110 file as Mission Planner does (TAB, space or comma separators, `#` comments)."""
    lines = text.removeprefix("\ufeff").splitlines()
    rows = [(n, ln.strip()) for n, ln in enumerate(lines, 1) if ln.strip() and not ln.lstrip().startswith("#")]

    def fail(n: int, what: str) -> InputError:
        return InputError(f"{source}: line {n}: {' '.join(what.split())}")

    if not rows:
        raise fail(1, f"empty file, expected the header '{WPL_HEADER}'")
    n, header = rows[0]
    if header.split() != WPL_HEADER.split():
        raise fail(n, f"expected the header '{WPL_HEADER}', got {header[:40]!r}")
    if len(rows) == 1:
        raise fail(n, "no mission items after the header")
    items = []
    for n, line in rows[1:]:
        parts = [p for p in _WPL_SEP.split(line) if p]
        if len(parts) != len(WPL_FIELDS):
            raise fail(n, f"{len(parts)} fields, expected {len(WPL_FIELDS)} ({' '.join(WPL_FIELDS)})")
        values: dict[str, Any] = {}
        for i, (name, raw) in enumerate(zip(WPL_FIELDS, parts), 1):
            if name in _WPL_INT_MAX:
                if not _INT.fullmatch(raw):
                    raise fail(n, f"field {i} ({name}) is not an integer: {raw!r}")
                values[name] = int(raw)
                if not 0 <= values[name] <= _WPL_INT_MAX[name]:
                    raise fail(n, f"field {i} ({name}) {raw} is outside 0..{_WPL_INT_MAX[name]}")
            elif _FLOAT.fullmatch(raw):
                values[name] = float(raw)
            else:
                raise fail(n, f"field {i} ({name}) is not a number: {raw!r}")
        if values["INDEX"] != len(items):
            raise fail(n, f"INDEX {values['INDEX']}, expected {len(items)} (indices must run 0, 1, 2, ... in order)")
        x, y = _latlon_e7(values["LAT"], values["LON"], lambda what: fail(n, what))
        items.append(
            MissionItem(
                seq=values["INDEX"],
                command=values["COMMAND"],
                frame=values["FRAME"],
                param1=values["P1"],
                param2=values["P2"],
                param3=values["P3"],
                param4=values["P4"],
                x=x,
                y=y,
                z=values["ALT"],
                current=values["CURRENT"],
                autocontinue=values["AUTOCONTINUE"],
            )
        )
    return items


def _json_num(v: float) -> float | None:
    return None if math.isnan(v) else v


def plan_json(mission: Mission) -> dict:
    """The mission as a QGroundControl `.plan` document; home goes to plannedHomePosition, not the items."""
    home = mission.home
    items = [
        {
            "type": "SimpleItem",
            "command": it.command,
            "frame": it.frame,
            "autoContinue": bool(it.autocontinue),
            "doJumpId": k,
            "params": [_json_num(float(p)) for p in (it.param1, it.param2, it.param3, it.param4)]
            + [it.x / 1e7, it.y / 1e7, _json_num(float(it.z))],
        }
        for k, it in enumerate(mission.items[1:], 1)
    ]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "missionkit",
        "mission": {
            "version": 2,
            "firmwareType": 3,
            "vehicleType": 10,
            "cruiseSpeed": mission.cruise_speed_m_s,
            "hoverSpeed": mission.cruise_speed_m_s,
            "plannedHomePosition": [home.x / 1e7, home.y / 1e7, home.z],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _type_name(v: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), "a number"
    )


def parse_plan(text: str, source: str) -> list[MissionItem]:
    """Read a QGroundControl `.plan` (SimpleItems only); seq 0 is home, rebuilt from plannedHomePosition."""

    def fail(where: str, what: str) -> InputError:
        return InputError(f"{source}: {where}: {' '.join(what.split())}")

    def get(obj: dict, key: str, where: str, kind: type, label: str) -> Any:
        path = f"{where}.{key}" if where else key
        if key not in obj:
            raise fail(where or "top level", f"missing key '{key}'")
        v = obj[key]
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise fail(path, f"expected {label}, got {_type_name(v)}")
        return v

    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise fail(f"line {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    if not isinstance(doc, dict):
        raise fail("top level", f"expected an object, got {_type_name(doc)}")
    if doc.get("fileType") != "Plan":
        raise fail("fileType", f"expected 'Plan', got {doc.get('fileType')!r}")
    mission = get(doc, "mission", "", dict, "an object")
    home_pos = get(mission, "plannedHomePosition", "mission", list, "a list [lat, lon, alt]")
    if len(home_pos) != 3 or not all(_is_num(v) for v in home_pos):
        got = json.dumps(home_pos)[:60]
        raise fail("mission.plannedHomePosition", f"expected 3 numbers [lat, lon, alt], got {got}")
    hx, hy = _latlon_e7(home_pos[0], home_pos[1], lambda what: fail("mission.plannedHomePosition", what))
    items = [
        MissionItem(0, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, x=hx, y=hy, z=float(home_pos[2]), current=1)
    ]
    for k, raw in enumerate(get(mission, "items", "mission", list, "a list")):
        where = f"mission.items[{k}]"
        if not isinstance(raw, dict):
            raise fail(where, f"expected an object, got {_type_name(raw)}")
        kind = get(raw, "type", where, str, "a string")
        if kind == "ComplexItem":
            raise fail(where, f"ComplexItem ({raw.get('complexItemType', 'unknown')}) is not supported, only SimpleItem")
        if kind != "SimpleItem":
            raise fail(f"{where}.type", f"unknown item type {kind!r}, expected 'SimpleItem'")
        command = get(raw, "command", where, int, "an integer")
        frame = get(raw, "frame", where, int, "an integer")
        auto = get(raw, "autoContinue", where, bool, "true or false")
        params = get(raw, "params", where, list, "a list of 7 numbers")
        if len(params) != 7 or not all(p is None or _is_num(p) for p in params):
            raise fail(f"{where}.params", f"expected a list of 7 numbers or null, got {json.dumps(params)[:60]}")
        p = [math.nan if v is None else float(v) for v in params]
        x, y = _latlon_e7(p[4], p[5], lambda what: fail(f"{where}.params", what))
        items.append(MissionItem(k + 1, command, frame, p[0], p[1], p[2], p[3], x, y, p[6], 0, int(auto)))
    return items


def read_mission_file(path: str | os.PathLike) -> list[MissionItem]:
    """Load a `.waypoints`/`.txt` (QGC WPL 110) or `.plan` mission file by its extension."""
    p = Path(path)
    readers = {".waypoints": parse_waypoints, ".txt": parse_waypoints, ".plan": parse_plan}
    reader = readers.get(p.suffix.lower())
    if reader is None:
        raise InputError(f"{p}: unknown mission file type {p.suffix or '(none)'!r}, expected .waypoints, .txt or .plan")
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{p}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not a text file (byte {exc.start} is not UTF-8)") from None
    return reader(text, str(p))


def _lonlat(it: MissionItem) -> tuple[float, float]:
    return it.y / 1e7, it.x / 1e7


def _nav_items(mission: Mission) -> list[MissionItem]:
    return [it for it in mission.items if it.is_nav]


def _do_items(mission: Mission, command: int) -> Iterator[tuple[MissionItem, tuple[float, float]]]:
    """Each item of this DO command with the position of the NAV waypoint before it (home when none)."""
    at = _lonlat(mission.home)
    for it in mission.items[1:]:
        if it.is_nav:
            at = _lonlat(it)
        elif it.command == command:
            yield it, at


def fleet_geojson(field_lonlat: Polygonal, work_lonlat: Polygonal, missions: list[Mission]) -> dict:
    """A FeatureCollection: field, working area, each mission part's waypoints, its speed changes and
    where it changes direction (DO_SET_REVERSE)."""
    from shapely.geometry import mapping

    features: list[dict] = [
        {"type": "Feature", "properties": {"kind": "field"}, "geometry": mapping(field_lonlat)},
        {"type": "Feature", "properties": {"kind": "working_area"}, "geometry": mapping(work_lonlat)},
    ]
    for m in missions:
        coords = [list(_lonlat(it)) for it in _nav_items(m)]
        features.append(
            {
                "type": "Feature",
                "properties": {
                    "kind": "waypoints",
                    "robot": m.robot,
                    "sysid": m.sysid,
                    "part": m.part,
                    "parts": m.parts,
                    "items": len(m.items),
                },
                "geometry": {"type": "LineString" if len(coords) >= 2 else "MultiPoint", "coordinates": coords},
            }
        )
        for it, at in _do_items(m, MAV_CMD_DO_CHANGE_SPEED):
            features.append(
                {
                    "type": "Feature",
                    "properties": {
                        "kind": "speed",
                        "robot": m.robot,
                        "part": m.part,
                        "seq": it.seq,
                        "speed_m_s": it.param2,
                    },
                    "geometry": {"type": "Point", "coordinates": list(at)},
                }
            )
        for it, at in _do_items(m, MAV_CMD_DO_SET_REVERSE):
            features.append(
                {
                    "type": "Feature",
                    "properties": {"kind": "reverse", "robot": m.robot, "part": m.part, "seq": it.seq,
                                   "backwards": it.param1 == 1.0},
                    "geometry": {"type": "Point", "coordinates": list(at)},
                }
            )
    return {"type": "FeatureCollection", "features": features}


def _robot_colour(i: int) -> str:
    """Opaque KML colour (aabbggrr) number `i` of a golden-ratio hue sequence."""
    r, g, b = colorsys.hsv_to_rgb((0.02 + i * 0.618034) % 1.0, 0.85, 0.95)
    return "ff" + "".join(f"{round(255 * c):02x}" for c in (b, g, r))


def _el(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    e = ET.SubElement(parent, f"{{{KML_NS}}}{tag}", attrib)
    if text is not None:
        e.text = text
    return e


def _kml_coords(points: Any) -> str:
    return " ".join(f"{lon:.8f},{lat:.8f},0" for lon, lat, *_ in points)


def _kml_style(doc: ET.Element, sid: str, colour: str, fill: bool = False) -> None:
    style = _el(doc, "Style", id=sid)
    line = _el(style, "LineStyle")
    _el(line, "color", colour)
    _el(line, "width", "2")
    icon = _el(style, "IconStyle")
    _el(icon, "color", colour)
    _el(icon, "scale", "0.6")
    poly = _el(style, "PolyStyle")
    _el(poly, "fill", "1" if fill else "0")
    _el(poly, "outline", "1")


def _kml_polygon_placemark(doc: ET.Element, name: str, style: str, geom: Polygonal) -> None:
    pm = _el(doc, "Placemark")
    _el(pm, "name", name)
    _el(pm, "styleUrl", f"#{style}")
    parent = _el(pm, "MultiGeometry") if geom.geom_type == "MultiPolygon" else pm
    for poly in getattr(geom, "geoms", [geom]):
        kpoly = _el(parent, "Polygon")
        rings = [("outerBoundaryIs", poly.exterior)] + [("innerBoundaryIs", r) for r in poly.interiors]
        for tag, ring in rings:
            _el(_el(_el(kpoly, tag), "LinearRing"), "coordinates", _kml_coords(ring.coords))


def fleet_kml(field_lonlat: Polygonal, work_lonlat: Polygonal, missions: list[Mission]) -> str:
    """A Google Earth KML 2.2 document: field and working-area outlines, one line per mission part, speed changes and direction changes."""
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _el(root, "Document")
    _el(doc, "name", "missionkit fleet")
    _kml_style(doc, "field", "ff00ffff")
    _kml_style(doc, "working_area", "ff00aa00")
    robots = list(dict.fromkeys(m.robot for m in missions))
    style_of = {r: f"robot{i}" for i, r in enumerate(robots)}
    for i, r in enumerate(robots):
        _kml_style(doc, style_of[r], _robot_colour(i))
    _kml_polygon_placemark(doc, "field", "field", field_lonlat)
    _kml_polygon_placemark(doc, "working area", "working_area", work_lonlat)
    for m in missions:
        pm = _el(doc, "Placemark")
        _el(pm, "name", m.stem)
        _el(pm, "description", f"robot {m.robot}, sysid {m.sysid}, part {m.part}/{m.parts}, {len(m.items)} items")
        _el(pm, "styleUrl", f"#{style_of[m.robot]}")
        line = _el(pm, "LineString")
        _el(line, "tessellate", "1")
        _el(line, "coordinates", _kml_coords(_lonlat(it) for it in _nav_items(m)))
    folder = _el(doc, "Folder")
    _el(folder, "name", "speed changes")
    for m in missions:
        for it, (lon, lat) in _do_items(m, MAV_CMD_DO_CHANGE_SPEED):
            pm = _el(folder, "Placemark")
            _el(pm, "name", f"{m.robot} {it.param2:g} m/s")
            _el(pm, "styleUrl", f"#{style_of[m.robot]}")
            _el(_el(pm, "Point"), "coordinates", f"{lon:.8f},{lat:.8f},0")
    reversals = [(m, it, at) for m in missions for it, at in _do_items(m, MAV_CMD_DO_SET_REVERSE)]
    if reversals:
        folder = _el(doc, "Folder")
        _el(folder, "name", "direction changes")
        for m, it, (lon, lat) in reversals:
            pm = _el(folder, "Placemark")
            _el(pm, "name", f"{m.robot} {'reverse' if it.param1 == 1.0 else 'forward'}")
            _el(pm, "styleUrl", f"#{style_of[m.robot]}")
            _el(_el(pm, "Point"), "coordinates", f"{lon:.8f},{lat:.8f},0")
    ET.register_namespace("", KML_NS)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"
