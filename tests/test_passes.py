"""Passes spaced n·d across the working area, and each robot's pass at its own offset."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, MultiPoint, Point, box
from shapely.ops import unary_union

from conftest import MONTOLDRE_L93, metric_field, rectangle, shipped_fleet
from missionkit.field import load_field
from missionkit.fleet import Robot
from missionkit.planner.headland import headland_estimate, working_area
from missionkit.planner.plan import plan
from missionkit.planner.trajectory import SEGMENT_KINDS


def _fleet(n, d=1.0, headland=None):
    base = shipped_fleet("paper-n4")
    vehicle = base.vehicle.__class__(**{**base.vehicle.__dict__, "working_width_m": d})
    robots = [Robot(f"r{i}", i, f"udp:127.0.0.1:{14550 + i}") for i in range(1, n + 1)]
    fleet = base.with_robots(robots).with_plan(headland_m=headland, max_steer_deg=None)
    return fleet.__class__(vehicle, fleet.plan, fleet.robots, None, "<test>")


def test_rectangle_pass_count_and_spacing():
    # 200 m x 60 m along azimuth 30, headland 4 m -> working area 52 m wide, 4 robots of 1 m -> 13 passes
    p = plan(metric_field(rectangle(200, 60, 30)), _fleet(4, headland=4.0))
    assert p.passes.count == 13
    assert np.allclose(np.diff(p.passes.x), 4.0)
    assert np.allclose(p.passes.y1 - p.passes.y0, 192.0, atol=1e-3)
    ends = p.passes.endpoints()
    heading = np.degrees(np.arctan2(*(ends[:, 1] - ends[:, 0]).T[::-1]))
    # alternate directions along grid azimuth 30 (math angle 60) and 210 (math angle -120)
    first = 60 if abs(heading[0] - 60) < 1e-6 else -120
    assert np.allclose(heading[0::2], first, atol=1e-6)
    assert np.allclose(heading[1::2], first - 180 if first > 0 else first + 180, atol=1e-6)


def test_passes_cover_the_working_area_of_a_rectangle():
    p = plan(metric_field(rectangle(300, 97, 77)), _fleet(3, d=1.5, headland=6.0))
    w = p.passes.spacing_m
    strips = unary_union([LineString(e).buffer(w / 2, cap_style="flat") for e in p.passes.endpoints()])
    assert strips.intersection(p.working_area).area / p.working_area.area > 0.999


@pytest.mark.parametrize("n", [1, 2, 4, 8])
def test_robot_passes_keep_their_side_and_spacing(n):
    p = plan(load_field("F3"), _fleet(n))
    virt = p.passes.endpoints()
    direction = virt[:, 1] - virt[:, 0]
    unit = direction / np.linalg.norm(direction, axis=1)[:, None]
    left = np.column_stack([-unit[:, 1], unit[:, 0]])
    lateral = []
    for traj, o in zip(p.robots, p.fleet.offsets_m):
        ends = traj.xy().reshape(-1, 2, 2)
        # each robot's pass is the virtual pass moved by its offset to the left of the driving direction
        assert np.allclose(ends, virt + o * left[:, None, :], atol=1e-9)
        lateral.append(np.einsum("ij,ij->i", ends[:, 0] - virt[:, 0], left))
    lateral = np.array(lateral)
    assert np.allclose(np.diff(lateral, axis=0), -1.0)  # r1 leftmost, neighbours d apart on every pass


def test_holes_clip_passes_and_are_reported():
    x0, y0 = MONTOLDRE_L93
    outer = box(x0, y0, x0 + 100, y0 + 300)
    field_poly = outer.difference(Point(x0 + 50, y0 + 150).buffer(10))
    p = plan(metric_field(field_poly), _fleet(4, headland=5.0))
    assert p.field.holes == 1
    grown_hole = Point(x0 + 50, y0 + 150).buffer(15 - 0.05)
    for e in p.passes.endpoints():
        assert not LineString(e).intersects(grown_hole)
    assert any("obstacle" in w for w in p.warnings)


def test_auto_headland_is_the_estimate(fleet_n8):
    p = plan(load_field("F3"), fleet_n8)
    assert p.headland_auto
    assert p.headland_m == pytest.approx(headland_estimate(p.robot))
    assert p.headland_m == pytest.approx(1.2 / np.tan(np.radians(12)) + 3.5 + 0.5)


def test_headland_that_swallows_the_field_is_an_input_error():
    from missionkit.errors import InputError

    with pytest.raises(InputError, match="no working area"):
        working_area(box(0, 0, 20, 20), 15.0, "tiny")


def test_trajectory_marks_passes_and_connections(fleet_n4):
    p = plan(load_field("F1"), fleet_n4)
    kinds = np.array(SEGMENT_KINDS)[p.virtual.segment]
    assert (kinds[0::2] == "pass").all()
    assert (kinds[1:-1:2] == "connection").all()
    assert p.virtual.t[-1] == pytest.approx(p.virtual.length_m / 2.0)


@st.composite
def convex_fields(draw):
    k = draw(st.integers(3, 12))
    r = draw(st.floats(80, 400))
    angles = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=k, max_size=k, unique=True))))
    radii = np.array(draw(st.lists(st.floats(0.6, 1.0), min_size=k, max_size=k))) * r
    x0, y0 = MONTOLDRE_L93
    pts = np.column_stack([x0 + radii * np.cos(angles), y0 + radii * np.sin(angles)])
    hull = MultiPoint(pts).convex_hull
    return hull


@settings(max_examples=40, deadline=None)
@given(poly=convex_fields(), n=st.integers(1, 10), d=st.floats(0.5, 3.0))
def test_passes_lie_inside_the_working_area(poly, n, d):
    if poly.geom_type != "Polygon" or poly.area < 2000:
        return
    fleet = _fleet(n, d=d)
    p = plan(metric_field(poly), fleet)
    assert p.direction.continuous  # a convex field always has a continuous direction
    work = p.working_area.buffer(1e-6)
    for e in p.passes.endpoints():
        assert work.covers(LineString(e))
    assert np.allclose(np.diff(p.passes.x), n * d) or p.passes.count == 1
    for traj in p.robots:
        assert p.field.polygon.buffer(1e-6).covers(MultiPoint(traj.xy()))
