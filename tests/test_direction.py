"""Driving direction by brute force (paper §II-E): known answers and properties."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod
from shapely.geometry import Point, Polygon, box

from conftest import MONTOLDRE_L93, metric_field, rectangle, shipped_fleet
from missionkit.errors import InputError
from missionkit.fleet import Robot
from missionkit.planner.direction import score_rotations, search_direction
from missionkit.planner.plan import plan

GEOD = Geod(ellps="WGS84")


@pytest.mark.parametrize("azimuth", [0, 17, 45, 90, 123, 179])
def test_rotated_rectangle_direction_is_its_long_side(azimuth):
    poly = rectangle(400, 100, azimuth)
    d = search_direction(poly, poly.buffer(-5), spacing=4.0)
    assert d.continuous
    assert d.grid_azimuth_deg == pytest.approx(azimuth % 180, abs=1e-9)
    assert d.rect_area_m2 == pytest.approx(400 * 100, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    azimuth=st.integers(0, 179),
    length=st.floats(150, 800),
    aspect=st.floats(1.3, 3.5),
    n=st.integers(1, 10),
)
def test_rectangle_direction_property(azimuth, length, aspect, n):
    field = metric_field(rectangle(length, length / aspect, azimuth))
    fleet = shipped_fleet("paper-n4")
    fleet = fleet.with_robots([Robot(f"r{i}", i, f"udp:127.0.0.1:{14550 + i}") for i in range(1, n + 1)])
    fleet = fleet.with_plan(max_steer_deg=None)
    p = plan(field, fleet)
    assert p.direction.grid_azimuth_deg == pytest.approx(azimuth, abs=1e-6)
    # the true azimuth is the geodesic azimuth of the long edge, near the grid one (convergence < 1°)
    ext = np.asarray(field.lonlat.exterior.coords)
    edge_az = [GEOD.inv(*ext[i], *ext[i + 1])[0] % 180 for i in range(4)]
    edge_len = [GEOD.inv(*ext[i], *ext[i + 1])[2] for i in range(4)]
    long_az = edge_az[int(np.argmax(edge_len))]
    diff = (p.azimuth_deg - long_az + 90) % 180 - 90
    assert abs(diff) < 0.01
    assert abs((p.azimuth_deg - azimuth + 90) % 180 - 90) < 1.0


def _u_shape() -> Polygon:
    """300 m wide, 400 m tall, with a 100 m slot 300 m deep from the top: prongs along y."""
    x0, y0 = MONTOLDRE_L93
    outer = box(x0, y0, x0 + 300, y0 + 400)
    slot = box(x0 + 100, y0 + 100, x0 + 200, y0 + 400)
    return outer.difference(slot)


def test_discontinuity_is_detected_across_the_prongs():
    u = _u_shape()
    sc = score_rotations(u, u.buffer(-5), 4.0, 4.0, np.array([90.0, 180.0]), (u.centroid.x, u.centroid.y))
    # rotation 180: passes along y, down the prongs: continuous; rotation 90: passes along x, across both prongs
    assert sc.discontinuous_passes[1] == 0
    assert sc.discontinuous_passes[0] > 0
    d = search_direction(u, u.buffer(-5), 4.0)
    assert d.continuous
    assert d.grid_azimuth_deg == pytest.approx(0)


def test_small_kinks_do_not_make_a_field_unplannable():
    x0, y0 = MONTOLDRE_L93
    # 120 m x 400 m, the long sides carrying 2 m sawtooth kinks every 25 m
    ys = np.arange(0, 401, 12.5)
    right = [(x0 + 120 + (2 if i % 2 else 0), y0 + y) for i, y in enumerate(ys)]
    left = [(x0 - (2 if i % 2 else 0), y0 + y) for i, y in reversed(list(enumerate(ys)))]
    poly = Polygon(right + left)
    raw = score_rotations(poly, poly, 4.0, 0.0, np.array([180.0]), (poly.centroid.x, poly.centroid.y))
    assert raw.discontinuous_passes[0] > 0, "the kinks do cut the raw outline"
    d = search_direction(poly, poly.buffer(-5.7), 4.0)
    assert d.continuous
    assert d.grid_azimuth_deg == pytest.approx(0)


def test_no_continuous_direction_falls_back_and_says_so(fleet_n4):
    x0, y0 = MONTOLDRE_L93
    # a ring cut open: every line across it meets it twice
    ring = Point(x0, y0).buffer(200).difference(Point(x0, y0).buffer(140))
    field = metric_field(ring.difference(box(x0, y0 - 5, x0 + 250, y0 + 5)))
    d = search_direction(field.polygon, field.polygon.buffer(-5), 4.0)
    assert not d.continuous and d.qualifying_rotations == 0 and d.discontinuous_passes > 0
    p = plan(field, fleet_n4)
    assert any("no single driving direction" in w and f"{len(p.cells)} cells" in w for w in p.warnings)
    assert len(p.cells) > 1 and p.pass_count > 0


def test_fallback_loses_least_pass_length():
    x0, y0 = MONTOLDRE_L93
    ring = Point(x0, y0).buffer(200).difference(Point(x0, y0).buffer(140))
    c_shape = ring.difference(box(x0, y0 - 5, x0 + 250, y0 + 5))
    work = c_shape.buffer(-5)
    d = search_direction(c_shape, work, 4.0)
    angles = np.arange(1.0, 361.0)
    sc = score_rotations(c_shape, work, 4.0, 4.0, angles, d.origin)
    assert d.lost_length_m == pytest.approx(sc.lost_length_m[sc.long_side_y].min())


@pytest.mark.parametrize("fid, fleet", [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"),
                                        ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")])
def test_paper_fields_have_a_continuous_direction(fid, fleet):
    from missionkit.field import load_field

    p = plan(load_field(fid), shipped_fleet(fleet))
    assert p.direction.continuous
    assert 0 <= p.azimuth_deg < 180
    # long side along the driving direction: the passes are longer than the field is wide
    assert np.median(p.passes.y1 - p.passes.y0) > 0
    assert (p.passes.x.max() - p.passes.x.min()) <= np.ptp(np.r_[p.passes.y0, p.passes.y1]) + p.passes.spacing_m


def test_the_search_scores_continuity_only_where_the_long_side_runs_along_the_passes():
    """Scored for the search (`long_only`), every rotation with the long side along y gets the same
    discontinuous passes and lost length as when all are scored, bitwise; the others are not scored
    (-1, NaN) and the rectangles are the same for all."""
    u = Polygon([(0, 0), (60, 0), (60, 120), (40, 120), (40, 40), (20, 40), (20, 120), (0, 120)])
    angles = np.arange(1.0, 181.0)
    origin = (u.centroid.x, u.centroid.y)
    full = score_rotations(u, u.buffer(-5), 4.0, 4.0, angles, origin)
    part = score_rotations(u, u.buffer(-5), 4.0, 4.0, angles, origin, long_only=True)
    long_y = full.long_side_y
    assert 0 < long_y.sum() < len(angles)
    assert np.array_equal(part.rect_area_m2, full.rect_area_m2) and np.array_equal(part.long_side_y, long_y)
    assert np.array_equal(part.discontinuous_passes[long_y], full.discontinuous_passes[long_y])
    assert np.array_equal(part.lost_length_m[long_y], full.lost_length_m[long_y])
    assert (full.discontinuous_passes[long_y] > 0).any() and (full.discontinuous_passes[long_y] == 0).any()
    assert (part.discontinuous_passes[~long_y] == -1).all() and np.isnan(part.lost_length_m[~long_y]).all()
