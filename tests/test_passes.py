"""Passes spaced n·d across the field, each robot's pass at its own offset, obstacles respected."""
from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point, box

from conftest import MONTOLDRE_L93, metric_field, rectangle, shipped_fleet
from missionkit.field import load_field
from missionkit.fleet import Robot, Vehicle
from missionkit.planner.direction import search_direction
from missionkit.planner.headland import working_area
from missionkit.planner.passes import plan_passes, swath_intervals
from missionkit.planner.plan import plan
from missionkit.planner.trajectory import SEGMENT_KINDS


def make_fleet(n, d=1.0, headland=None, steer_cap=None):
    base = shipped_fleet("paper-n4")
    vehicle = Vehicle(**{**base.vehicle.__dict__, "working_width_m": d})
    robots = [Robot(f"r{i}", i, f"udp:127.0.0.1:{14550 + i}") for i in range(1, n + 1)]
    fleet = base.with_robots(robots).with_plan(headland_m=headland, max_steer_deg=steer_cap)
    return fleet.__class__(vehicle, fleet.plan, fleet.robots, None, "<test>")


def test_rectangle_passes_fill_its_width_with_swaths_inside():
    # 200 m x 60 m along azimuth 30; 4 robots of 1 m: 15 passes 4 m apart fill the 60 m exactly
    poly = rectangle(200, 60, 30)
    d = search_direction(poly, poly.buffer(-5), 4.0)
    passes = plan_passes(poly.buffer(-0.5), d, 4.0, half_width=1.5)
    assert passes.count == 15
    assert np.allclose(np.diff(passes.x), 4.0)
    # robot centres may come to 0.5 m of the ends: 199 m of pass, before the turns take their headland
    assert np.allclose(passes.y1 - passes.y0, 199.0, atol=1e-6)
    ends = passes.endpoints()
    heading = np.degrees(np.arctan2(*(ends[:, 1] - ends[:, 0]).T[::-1]))
    first = 60 if abs(heading[0] - 60) < 1e-6 else -120
    assert np.allclose(heading[0::2], first, atol=1e-6)
    assert np.allclose(heading[1::2], first - 180 if first > 0 else first + 180, atol=1e-6)


def test_oblique_end_swath_interval_is_exact():
    # a parallelogram whose ends are at 45°: a 4 m band must start 2 m further along than its centre line
    x0, y0 = MONTOLDRE_L93
    poly = box(x0, y0, x0 + 40, y0 + 100)
    from shapely.affinity import skew

    poly = skew(poly, ys=45, origin=(x0, y0))
    d = search_direction(poly, poly, 4.0)
    assert d.grid_azimuth_deg == pytest.approx(0)
    xs, lo, hi = swath_intervals(poly, d, 4.0, 2.0)
    # both ends rise along y = x (45°): over a band of half-width 2 the usable length is 100 - 4 m
    assert np.allclose(np.diff(lo), 4.0, atol=1e-6)
    assert np.allclose(hi - lo, 100 - 4.0, atol=1e-6)


@pytest.mark.parametrize("n", [1, 2, 4, 8])
def test_robots_keep_their_side_and_spacing(n):
    p = plan(load_field("F3"), make_fleet(n))
    h = p.virtual.heading
    left = np.column_stack([-np.sin(h), np.cos(h)])
    lateral = np.array([np.einsum("ij,ij->i", r.xy() - p.virtual.xy(), left) for r in p.robots])
    # at every time stamp robot i is at its offset, r1 leftmost, neighbours d apart along the normal
    assert np.allclose(lateral, np.asarray(p.fleet.offsets_m)[:, None], atol=1e-9)
    if n > 1:
        gaps = np.hypot(np.diff([r.x for r in p.robots], axis=0), np.diff([r.y for r in p.robots], axis=0))
        assert np.allclose(gaps, 1.0, atol=1e-9)
    for r in p.robots:
        assert np.array_equal(r.t, p.virtual.t)


def test_passes_stop_at_obstacles():
    x0, y0 = MONTOLDRE_L93
    outer = box(x0, y0, x0 + 100, y0 + 300)
    hole = Point(x0 + 50, y0 + 150).buffer(10)
    field = outer.difference(hole)
    d = search_direction(outer, outer.buffer(-5), 4.0)
    inner = field.buffer(-0.505)
    passes = plan_passes(inner, d, 4.0, half_width=1.5)
    for o in (-1.5, 0.0, 1.5):
        for seg in passes.endpoints(o):
            # every robot's pass keeps half a working width from the obstacle
            assert LineString(seg).distance(hole) >= 0.5 - 1e-6
    cut = passes.y1 - passes.y0 < 298.9
    assert 4 <= cut.sum() <= 7  # the passes whose band meets the obstacle keep their longer side


@pytest.mark.parametrize("cx, cy, r", [(50, 150, 10), (10, 150, 4), (50, 40, 5), (90, 250, 3)])
def test_obstacles_are_driven_around(cx, cy, r):
    """A field with an obstacle is planned: every robot keeps half a working width off it on every
    sample, and the round around it with the passes split at it work the field once."""
    import shapely

    from missionkit.planner.coverage import coverage

    x0, y0 = MONTOLDRE_L93
    hole = Point(x0 + cx, y0 + cy).buffer(r)
    field = metric_field(box(x0, y0, x0 + 100, y0 + 300).difference(hole))
    assert field.holes == 1
    p = plan(field, make_fleet(4))
    grown = shapely.Polygon(p.field.polygon.interiors[0]).buffer(0.5 - 1e-3)
    for robot in p.robots:
        assert not shapely.contains_xy(grown, robot.x, robot.y).any()
    cov = coverage(p.field.polygon, list(p.robots), 1.0)
    assert cov.field >= 0.98 and cov.overlap <= 0.05, (cov, p.warnings)


def test_headland_that_swallows_the_field_is_an_input_error():
    from missionkit.errors import InputError

    with pytest.raises(InputError, match="no working area"):
        working_area(box(0, 0, 20, 20), 15.0, "tiny")


def test_samples_are_marked_pass_turn_headland_or_transit(fleet_n4):
    p = plan(load_field("F1"), fleet_n4)
    kinds = np.array(SEGMENT_KINDS)[p.virtual.segment]
    assert set(kinds) == {"pass", "turn", "headland", "transit"}
    assert (p.virtual.curvature[kinds == "pass"] == 0).all()
    # the mainland first, passes alternating with turns; then a transit before each headland round
    mainland = np.flatnonzero(kinds == "transit")[0]
    assert set(kinds[:mainland]) == {"pass", "turn"} and set(kinds[mainland:]) == {"headland", "transit"}
    runs = np.flatnonzero(np.diff(p.virtual.segment[:mainland].astype(int)) != 0)
    assert len(runs) == 2 * (sum(1 for leg in p.legs if leg.kind == "pass") - 1)
    # a fishtail's reverses and idle turn are transit too: a round starts after a transit without reverses
    tail, back = kinds[mainland:], p.virtual.backwards[mainland:]
    edges = np.flatnonzero(tail[1:] != tail[:-1]) + 1
    runs = np.split(np.arange(len(tail)), edges)
    starts = [k for k in range(1, len(runs)) if tail[runs[k][0]] == "headland" and not back[runs[k - 1]].any()]
    fishtails = [r for r in runs if tail[r[0]] == "transit" and back[r].any()]
    assert len(starts) == p.headland.rounds
    assert len(fishtails) > 0 and all(tail[r[-1] + 1] == "headland" for r in fishtails if r[-1] + 1 < len(tail))


def test_a_field_its_obstacles_fill_is_refused_saying_where():
    """Obstacles that leave less than one working width anywhere: refused, naming the obstacle
    that takes most room and where it is (its centre, in WGS84)."""
    import pytest

    from missionkit.errors import InputError

    x0, y0 = MONTOLDRE_L93
    outline = box(x0, y0, x0 + 60, y0 + 60)
    pond = box(x0 + 0.4, y0 + 0.4, x0 + 59.6, y0 + 59.6)
    field = metric_field(outline.difference(pond))
    with pytest.raises(InputError) as e:
        plan(field, make_fleet(4))
    message = str(e.value)
    import re

    lon, lat = field.to_wgs84(x0 + 30, y0 + 30)
    where = [float(v) for v in re.findall(r"centred at (-?[0-9.]+), (-?[0-9.]+)", message)[0]]
    assert "obstacles leave no room" in message and "\n" not in message
    assert where == pytest.approx([float(lat), float(lon)], abs=2e-6)
