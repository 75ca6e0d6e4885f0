"""Field outlines: read GeoJSON/KML polygons, validate them and project them to a metric CRS."""
from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pyproj
import shapely
from shapely.geometry.polygon import orient
from shapely.validation import explain_validity

from missionkit.errors import FieldError
from missionkit.resources import missions_dir

Ring = list[tuple[float, float]]
WGS84 = "EPSG:4326"
LAMBERT93 = "EPSG:2154"
MIN_AREA_M2 = 1.0


@dataclass(frozen=True)
class Field:
    """A validated field outline in WGS84 and in a metric CRS; holes are obstacles."""

    name: str
    source: str
    crs: str
    lonlat: shapely.Polygon
    polygon: shapely.Polygon
    forward: pyproj.Transformer = field(compare=False, repr=False)
    inverse: pyproj.Transformer = field(compare=False, repr=False)

    def to_metric(self, lon: Any, lat: Any) -> tuple[np.ndarray, np.ndarray]:
        """Project WGS84 lon/lat (scalars or arrays) to metric x/y."""
        x, y = self.forward.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return np.asarray(x), np.asarray(y)

    def to_wgs84(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Unproject metric x/y (scalars or arrays) to WGS84 (lon, lat)."""
        lon, lat = self.inverse.transform(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return np.asarray(lon), np.asarray(lat)

    @property
    def area_m2(self) -> float:
        """Area in the metric CRS, holes excluded."""
        return float(self.polygon.area)

    @property
    def area_ha(self) -> float:
        """Area in hectares, holes excluded."""
        return self.area_m2 / 10_000.0

    @property
    def holes(self) -> int:
        """Number of interior rings (obstacles)."""
        return len(self.polygon.interiors)

    @property
    def vertices(self) -> int:
        """Distinct exterior vertices, without the closing repeat."""
        return len(self.polygon.exterior.coords) - 1


def _fail(path: str, reason: str) -> FieldError:
    return FieldError(f"{path}: {' '.join(reason.split())}")


def _fields_dir() -> Path:
    return missions_dir() / "fields"


def builtin_field_ids() -> list[str]:
    """Sorted ids of the shipped fields (file stems in missions/fields)."""
    return sorted(p.stem for p in _fields_dir().glob("*.geojson"))


def _resolve(spec: str | os.PathLike) -> Path:
    text = os.fspath(spec)
    ids = {i.upper(): i for i in builtin_field_ids()}
    if text.upper() in ids:
        return _fields_dir() / f"{ids[text.upper()]}.geojson"
    return Path(text)


@lru_cache(maxsize=1)
def _lambert93_bounds() -> tuple[float, float, float, float]:
    aou = pyproj.CRS(LAMBERT93).area_of_use
    assert aou is not None
    return aou.west, aou.south, aou.east, aou.north


def choose_crs(lon: float, lat: float) -> str:
    """Lambert-93 inside its area of use, else the WGS84 UTM zone containing (lon, lat)."""
    west, south, east, north = _lambert93_bounds()
    if west <= lon <= east and south <= lat <= north:
        return LAMBERT93
    zone = min(max(math.floor((lon + 180.0) / 6.0) + 1, 1), 60)
    return f"EPSG:{32600 + zone if lat >= 0 else 32700 + zone}"


@lru_cache(maxsize=32)
def _transformers(crs: str) -> tuple[pyproj.Transformer, pyproj.Transformer]:
    return (
        pyproj.Transformer.from_crs(WGS84, crs, always_xy=True),
        pyproj.Transformer.from_crs(crs, WGS84, always_xy=True),
    )


def _check_crs(crs: str, path: str) -> str:
    try:
        parsed = pyproj.CRS(crs)
    except pyproj.exceptions.CRSError as exc:
        raise _fail(path, f"invalid CRS {crs!r}: {exc}") from None
    units = {a.unit_name for a in parsed.axis_info}
    if not parsed.is_projected or not units <= {"metre", "meter"}:
        raise _fail(path, f"CRS {crs!r} is not a projected CRS in metres")
    return crs


def _ring_label(index: int) -> str:
    return "exterior ring" if index == 0 else f"hole {index}"


def _clean_ring(raw: Sequence[Any], index: int, path: str) -> Ring:
    """Check each position and drop consecutive duplicates and the closing repeat."""
    label = _ring_label(index)
    if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence):
        raise _fail(path, f"{label} is not a list of positions")
    ring: Ring = []
    for n, pos in enumerate(raw, start=1):
        where = f"{label}, vertex {n}"
        if isinstance(pos, (str, bytes)) or not isinstance(pos, Sequence) or len(pos) < 2:
            raise _fail(path, f"{where}: {pos!r} is not a [lon, lat] position")
        lon, lat = pos[0], pos[1]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lon, lat)):
            raise _fail(path, f"{where}: coordinate {[lon, lat]!r} is not numeric")
        lon, lat = float(lon), float(lat)
        if not (math.isfinite(lon) and math.isfinite(lat)):
            raise _fail(path, f"{where}: coordinate ({lon}, {lat}) is not finite")
        if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
            raise _fail(path, f"{where}: coordinate ({lon}, {lat}) is outside lon ±180 / lat ±90")
        if not ring or ring[-1] != (lon, lat):
            ring.append((lon, lat))
    if len(ring) > 1 and ring[0] == ring[-1]:
        ring.pop()
    if len(set(ring)) < 3:
        raise _fail(path, f"{label} has {len(set(ring))} distinct vertices, need at least 3")
    return ring


def _build(rings: Sequence[Sequence[Any]], name: str, path: str, crs: str | None) -> Field:
    if not rings:
        raise _fail(path, "polygon has no rings")
    shell, *holes = [_clean_ring(r, i, path) for i, r in enumerate(rings)]
    lonlat = shapely.Polygon(shell, holes)
    if shapely.Polygon(shell).convex_hull.area < 1e-12:
        raise _fail(path, "polygon has zero area")
    if not lonlat.is_valid:
        raise _fail(path, f"invalid polygon: {explain_validity(lonlat)}")
    lonlat = orient(lonlat, sign=1.0)
    if crs is None:
        c = lonlat.centroid
        crs = choose_crs(c.x, c.y)
    else:
        _check_crs(crs, path)
    fwd, inv = _transformers(crs)

    def project(xy: np.ndarray) -> np.ndarray:
        return np.column_stack(fwd.transform(xy[:, 0], xy[:, 1]))

    metric = shapely.transform(lonlat, project)
    if not np.all(np.isfinite(shapely.get_coordinates(metric))):
        raise _fail(path, f"coordinates cannot be projected to {crs}")
    if not metric.is_valid:
        raise _fail(path, f"invalid polygon in {crs}: {explain_validity(metric)}")
    if metric.area < MIN_AREA_M2:
        raise _fail(path, f"polygon has zero area ({metric.area:.3g} m² in {crs})")
    return Field(name, path, crs, lonlat, orient(metric, sign=1.0), fwd, inv)


def field_from_lonlat(
    poly_lonlat: shapely.Polygon, name: str, source: str, crs: str | None = None
) -> Field:
    """Validate a WGS84 polygon (x=lon, y=lat) and build its Field."""
    if not isinstance(poly_lonlat, shapely.Polygon) or poly_lonlat.is_empty:
        raise _fail(source, f"expected a non-empty Polygon, got {type(poly_lonlat).__name__}")
    rings = [poly_lonlat.exterior.coords, *(r.coords for r in poly_lonlat.interiors)]
    return _build([[tuple(p) for p in r] for r in rings], name, source, crs)


def _geojson_rings(doc: Any, path: str) -> list[Any]:
    if not isinstance(doc, dict):
        raise _fail(path, f"GeoJSON top level is a {type(doc).__name__}, expected an object")
    kind = doc.get("type")
    if kind == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise _fail(path, "FeatureCollection has no 'features' list")
        polys = [
            f for f in feats
            if isinstance(f, dict) and isinstance(f.get("geometry"), dict)
            and f["geometry"].get("type") in ("Polygon", "MultiPolygon")
        ]
        if len(polys) != 1:
            raise _fail(path, f"FeatureCollection has {len(polys)} polygon features, expected exactly 1")
        return _geojson_rings(polys[0]["geometry"], path)
    if kind == "Feature":
        geom = doc.get("geometry")
        if not isinstance(geom, dict):
            raise _fail(path, "Feature has no geometry, expected a Polygon")
        return _geojson_rings(geom, path)
    coords = doc.get("coordinates")
    if kind == "MultiPolygon":
        if not isinstance(coords, list) or len(coords) != 1:
            parts = len(coords) if isinstance(coords, list) else 0
            raise _fail(path, f"MultiPolygon has {parts} parts, expected exactly 1")
        coords = coords[0]
    elif kind != "Polygon":
        raise _fail(path, f"geometry is a {kind}, expected a Polygon")
    if not isinstance(coords, list):
        raise _fail(path, "Polygon coordinates are not a list of rings")
    return coords


def _local(tag: Any) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _kml_coords(ring: ET.Element, label: str, path: str) -> list[Any]:
    text = next((e.text or "" for e in ring.iter() if _local(e.tag) == "coordinates"), None)
    if text is None:
        raise _fail(path, f"KML {label} has no <coordinates>")
    out: list[Any] = []
    for n, token in enumerate(text.split(), start=1):
        parts = token.split(",")
        try:
            out.append([float(parts[0]), float(parts[1])])
        except (ValueError, IndexError):
            raise _fail(path, f"{label}, vertex {n}: coordinate {token!r} is not numeric lon,lat") from None
    return out


def _kml_rings(data: bytes, path: str) -> list[Any]:
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise _fail(path, f"invalid XML: {exc}") from None
    polys = [e for e in root.iter() if _local(e.tag) == "Polygon"]
    if len(polys) != 1:
        raise _fail(path, f"KML has {len(polys)} Polygons, expected exactly 1")

    def rings_under(boundary: str) -> list[ET.Element]:
        return [
            r for b in polys[0] if _local(b.tag) == boundary
            for r in b.iter() if _local(r.tag) == "LinearRing"
        ]

    outer, inner = rings_under("outerBoundaryIs"), rings_under("innerBoundaryIs")
    if len(outer) != 1:
        raise _fail(path, f"KML Polygon has {len(outer)} outer rings, expected exactly 1")
    return [_kml_coords(r, _ring_label(i), path) for i, r in enumerate(outer + inner)]


def load_field(spec: str | os.PathLike, crs: str | None = None) -> Field:
    """Load a built-in field id ("F3", case-insensitive) or a GeoJSON/KML file path."""
    p = _resolve(spec)
    path = str(p)
    if not p.exists():
        raise _fail(path, "file not found")
    if not p.is_file():
        raise _fail(path, "not a regular file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise _fail(path, f"cannot read file: {exc.strerror or exc}") from None
    if not data.strip():
        raise _fail(path, "empty file")
    if p.suffix.lower() == ".kml" or data.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"<"):
        rings = _kml_rings(data, path)
    else:
        try:
            doc = json.loads(data.decode("utf-8-sig"))
        except UnicodeDecodeError as exc:
            raise _fail(path, f"invalid JSON: not UTF-8 text ({exc.reason})") from None
        except json.JSONDecodeError as exc:
            raise _fail(path, f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
        rings = _geojson_rings(doc, path)
    return _build(rings, p.stem, path, crs)
