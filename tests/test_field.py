"""Tests for missionkit.field: loading, formats, CRS choice, round trips and validation."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyproj
import pytest

from missionkit.cli import main
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from missionkit.errors import FieldError
from missionkit.field import builtin_field_ids, choose_crs, field_from_lonlat, load_field
from missionkit.resources import missions_dir

GEOD = pyproj.Geod(ellps="WGS84")
SQUARE = [[3.43, 46.33], [3.434, 46.33], [3.434, 46.333], [3.43, 46.333], [3.43, 46.33]]
HOLE = [[3.431, 46.331], [3.432, 46.331], [3.432, 46.332], [3.431, 46.332], [3.431, 46.331]]


def _props(field_id: str) -> dict:
    doc = json.loads((missions_dir() / "fields" / f"{field_id}.geojson").read_text())
    return doc["features"][0]["properties"]


def _square(lon: float, lat: float, d: float = 0.004) -> shapely.Polygon:
    return shapely.Polygon([(lon, lat), (lon + d, lat), (lon + d, lat + d), (lon, lat + d)])


def _write(tmp_path: Path, name: str, content: str | dict) -> Path:
    p = tmp_path / name
    p.write_text(content if isinstance(content, str) else json.dumps(content))
    return p


def _kml(outer: list, inner: list | None = None) -> str:
    def ring(coords: list) -> str:
        text = " ".join(f"{lon},{lat},0" for lon, lat in coords)
        return f"<LinearRing><coordinates>{text}</coordinates></LinearRing>"

    holes = f"<innerBoundaryIs>{ring(inner)}</innerBoundaryIs>" if inner else ""
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'
        f"<Document><Placemark><Polygon><outerBoundaryIs>{ring(outer)}</outerBoundaryIs>{holes}"
        "</Polygon></Placemark></Document></kml>"
    )


def test_builtin_ids() -> None:
    assert builtin_field_ids() == ["F1", "F2", "F3", "F4", "F5", "F6"]


@pytest.mark.parametrize("field_id", ["F1", "F2", "F3", "F4", "F5", "F6"])
def test_builtin_fields_load(field_id: str) -> None:
    f = load_field(field_id)
    props = _props(field_id)
    assert f.name == field_id
    assert f.crs == "EPSG:2154"
    assert f.area_ha == pytest.approx(props["area_ha"], rel=0.005)
    assert f.vertices == props["vertices"]
    assert f.holes == 0
    assert f.lonlat.exterior.is_ccw and f.polygon.exterior.is_ccw
    assert f.polygon.is_valid and f.lonlat.is_valid


def test_builtin_id_case_insensitive() -> None:
    assert load_field("f3").source == load_field("F3").source


@pytest.mark.parametrize(
    ("lon", "lat", "crs"),
    [
        (-47.9, -15.8, "EPSG:32723"),
        (36.8, -1.3, "EPSG:32737"),
        (10.7, 59.9, "EPSG:32632"),
        (-122.4, 37.8, "EPSG:32610"),
        (3.43, 46.34, "EPSG:2154"),
        (-180.0, 10.0, "EPSG:32601"),
        (180.0, -10.0, "EPSG:32760"),
    ],
)
def test_choose_crs(lon: float, lat: float, crs: str) -> None:
    assert choose_crs(lon, lat) == crs


@pytest.mark.parametrize(
    ("lon", "lat", "crs"),
    [(-47.9, -15.8, "EPSG:32723"), (36.8, -1.3, "EPSG:32737"), (10.7, 59.9, "EPSG:32632")],
)
def test_field_outside_france_gets_utm(lon: float, lat: float, crs: str) -> None:
    f = field_from_lonlat(_square(lon, lat), "x", "synthetic")
    assert f.crs == crs
    assert f.area_m2 > 5e4


def test_crs_override(tmp_path: Path) -> None:
    p = _write(tmp_path, "sq.geojson", {"type": "Polygon", "coordinates": [SQUARE]})
    default, utm = load_field(p), load_field(p, crs="EPSG:32631")
    assert default.crs == "EPSG:2154" and utm.crs == "EPSG:32631"
    assert utm.area_m2 == pytest.approx(default.area_m2, rel=0.01)
    assert utm.polygon.bounds[1] > 5e6


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:2249", "NOT-A-CRS", "EPSG:999999"])
def test_bad_crs_rejected(tmp_path: Path, crs: str) -> None:
    p = _write(tmp_path, "sq.geojson", {"type": "Polygon", "coordinates": [SQUARE]})
    with pytest.raises(FieldError, match=crs) as info:
        load_field(p, crs=crs)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def _roundtrip_error_m(f, lon: np.ndarray, lat: np.ndarray) -> float:
    back_lon, back_lat = f.to_wgs84(*f.to_metric(lon, lat))
    _, _, dist = GEOD.inv(lon, lat, back_lon, back_lat)
    return float(np.max(dist))


def test_roundtrip_builtin() -> None:
    f = load_field("F3")
    lon, lat = (np.asarray(c) for c in f.lonlat.exterior.xy)
    x, y = f.to_metric(lon, lat)
    assert isinstance(x, np.ndarray) and x.shape == lon.shape
    assert np.allclose(np.column_stack([x, y]), np.asarray(f.polygon.exterior.coords), atol=1e-6)
    assert _roundtrip_error_m(f, lon, lat) < 1e-3


@settings(max_examples=40, deadline=None)
@given(
    lon0=st.floats(-179.9, 179.9),
    lat0=st.floats(-84.0, 83.99),
    u=st.lists(st.floats(0, 1), min_size=1, max_size=20),
    v=st.lists(st.floats(0, 1), min_size=1, max_size=20),
)
def test_roundtrip_anywhere(lon0: float, lat0: float, u: list, v: list) -> None:
    d = 0.01
    f = field_from_lonlat(_square(lon0, lat0, d), "rand", "synthetic")
    n = min(len(u), len(v))
    lon, lat = lon0 + d * np.asarray(u[:n]), lat0 + d * np.asarray(v[:n])
    assert _roundtrip_error_m(f, lon, lat) < 1e-3


def test_formats_agree(tmp_path: Path) -> None:
    poly = {"type": "Polygon", "coordinates": [SQUARE]}
    feature = {"type": "Feature", "properties": {}, "geometry": poly}
    files = [
        _write(tmp_path, "poly.geojson", poly),
        _write(tmp_path, "multi.geojson", {"type": "MultiPolygon", "coordinates": [[SQUARE]]}),
        _write(tmp_path, "feature.json", feature),
        _write(tmp_path, "fc.geojson", {"type": "FeatureCollection", "features": [feature]}),
        _write(tmp_path, "field.kml", _kml(SQUARE)),
        _write(tmp_path, "kml_no_ext.txt", _kml(SQUARE)),
        _write(tmp_path, "open.geojson", {"type": "Polygon", "coordinates": [SQUARE[:-1]]}),
    ]
    areas = [load_field(p).area_m2 for p in files]
    geodesic, _ = GEOD.polygon_area_perimeter(*zip(*SQUARE))
    assert areas[0] == pytest.approx(abs(geodesic), rel=0.005)
    assert areas == pytest.approx([areas[0]] * len(files), rel=1e-9)
    assert all(load_field(p).vertices == 4 for p in files)
    assert load_field(files[3]).name == "fc"


def test_duplicate_vertices_dropped(tmp_path: Path) -> None:
    coords = [SQUARE[0], SQUARE[0], SQUARE[1], SQUARE[2], SQUARE[2], SQUARE[3], SQUARE[0]]
    f = load_field(_write(tmp_path, "dup.geojson", {"type": "Polygon", "coordinates": [coords]}))
    assert f.vertices == 4


def test_clockwise_input_oriented(tmp_path: Path) -> None:
    f = load_field(_write(tmp_path, "cw.geojson", {"type": "Polygon", "coordinates": [SQUARE[::-1]]}))
    assert f.lonlat.exterior.is_ccw and f.polygon.exterior.is_ccw


@pytest.mark.parametrize("fmt", ["geojson", "kml"])
def test_hole_kept(tmp_path: Path, fmt: str) -> None:
    content = (
        {"type": "Polygon", "coordinates": [SQUARE, HOLE]} if fmt == "geojson" else _kml(SQUARE, HOLE)
    )
    full = load_field(_write(tmp_path, "full.geojson", {"type": "Polygon", "coordinates": [SQUARE]}))
    f = load_field(_write(tmp_path, f"holed.{fmt}", content))
    assert f.holes == 1 and f.lonlat.interiors[0].is_ccw is False
    assert len(f.polygon.interiors) == 1
    hole_m2 = shapely.Polygon(f.polygon.interiors[0]).area
    assert 5_000 < hole_m2 < 15_000
    assert f.area_m2 == pytest.approx(full.area_m2 - hole_m2, rel=1e-9)


def test_field_from_lonlat_rejects_invalid() -> None:
    bowtie = shapely.Polygon([(0, 0), (1, 1), (1, 0), (0, 1)])
    with pytest.raises(FieldError, match="synthetic: invalid polygon: Self-intersection"):
        field_from_lonlat(bowtie, "b", "synthetic")


def _poly(*rings: list) -> dict:
    return {"type": "Polygon", "coordinates": list(rings)}


def _pt(lon: float, lat: float) -> dict:
    return {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [lon, lat]}}


def _feat(geom: dict) -> dict:
    return {"type": "Feature", "properties": {}, "geometry": geom}


BOWTIE = [[3.43, 46.33], [3.434, 46.333], [3.434, 46.33], [3.43, 46.333], [3.43, 46.33]]
LINE = [[3.43, 46.33], [3.431, 46.331], [3.432, 46.332], [3.43, 46.33]]
FAR_HOLE = [[3.44, 46.34], [3.441, 46.34], [3.441, 46.341], [3.44, 46.34]]

BAD_CASES: dict[str, tuple[str, str | dict | None, str]] = {
    "missing": ("missing.geojson", None, "file not found"),
    "directory": ("adir", "DIR", "not a regular file"),
    "empty": ("empty.geojson", "  \n", "empty file"),
    "bad_json": ("bad.geojson", '{"type": "Polygon", ', "invalid JSON"),
    "bad_xml": ("bad.kml", "<kml><Polygon></kml>", "invalid XML"),
    "point": ("point.geojson", {"type": "Point", "coordinates": [3.4, 46.3]}, "Point"),
    "linestring": ("line.geojson", {"type": "LineString", "coordinates": SQUARE}, "LineString"),
    "fc_zero": ("fc0.geojson", {"type": "FeatureCollection", "features": [_pt(3.4, 46.3)]}, "0 polygon"),
    "fc_two": (
        "fc2.geojson",
        {"type": "FeatureCollection", "features": [_feat(_poly(SQUARE)), _feat(_poly(SQUARE))]},
        "2 polygon",
    ),
    "multi_two": ("mp.geojson", {"type": "MultiPolygon", "coordinates": [[SQUARE], [SQUARE]]}, "2 parts"),
    "kml_no_polygon": ("none.kml", "<kml><Document/></kml>", "0 Polygons"),
    "two_vertices": ("tiny.geojson", _poly([[3.43, 46.33], [3.44, 46.33], [3.43, 46.33]]), "2 distinct"),
    "non_numeric": ("nn.geojson", _poly([[3.43, 46.33], ["x", 46.33], [3.44, 46.34]]), "vertex 2"),
    "nan": ("nan.geojson", '{"type":"Polygon","coordinates":[[[3.4,46.3],[NaN,46.3],[3.5,46.4]]]}', "finite"),
    "inf": ("inf.geojson", '{"type":"Polygon","coordinates":[[[3.4,46.3],[3.5,Infinity],[3.5,46.4]]]}', "finite"),
    "lon_range": ("lon.geojson", _poly([[3.43, 46.33], [200.0, 46.33], [3.44, 46.34]]), "(200.0, 46.33)"),
    "lat_range": ("lat.geojson", _poly([[3.43, 46.33], [3.44, 95.0], [3.44, 46.34]]), "(3.44, 95.0)"),
    "kml_non_numeric": ("nn.kml", _kml([[3.43, 46.33], ["abc", 46.33], [3.44, 46.34]]), "vertex 2"),
    "self_intersecting": ("bowtie.geojson", _poly(BOWTIE), "Self-intersection"),
    "zero_area": ("flat.geojson", _poly(LINE), "zero area"),
    "zero_area_exact": ("flat2.geojson", _poly([[3.5, 46.0], [3.6, 46.0], [3.7, 46.0]]), "zero area"),
    "hole_outside": ("hole.geojson", _poly(SQUARE, FAR_HOLE), "Hole lies outside shell"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input_raises(tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]) -> None:
    name, content, expected = BAD_CASES[case]
    path = tmp_path / name
    if content == "DIR":
        path.mkdir()
    elif content is not None:
        _write(tmp_path, name, content)
    with pytest.raises(FieldError) as info:
        load_field(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert expected in message
    assert "\n" not in message
    code = main(["plan", "--field", str(path), "--fleet", "paper-n4", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
