"""The GUIDED velocity each robot is sent: along its path at the commanded speed, back toward the path from
an offset, ahead of the tangent in a turn (curvature feed-forward), zero to stop, clamped at the path's end."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from missionkit.drive.guidance import Guidance, point_at, tangent_curvature, velocity_target
from missionkit.drive.progress import PathIndex, Progress, locate, path_index
from missionkit.planner.trajectory import Trajectory

RADIUS_M = 5.0
PURE_PURSUIT = Guidance(lookahead_m=1.5, lookahead_s=1.0, heading_p=0.0)


def trajectory(x: np.ndarray, y: np.ndarray, speed: float = 2.0) -> Trajectory:
    n = x.size
    return Trajectory("r", x, y, np.zeros(n), np.zeros(n), np.full(n, speed),
                      np.linspace(0.0, 50.0, n), np.ones(n, dtype=np.uint8))


@pytest.fixture(scope="module")
def line() -> PathIndex:
    """100 m due +x, sampled every 0.1 m."""
    x = np.linspace(0.0, 100.0, 1001)
    return path_index(trajectory(x, np.zeros_like(x)))


@pytest.fixture(scope="module")
def circle() -> PathIndex:
    """A left (counter-clockwise) turn of radius 5 m from angle 0 to 3 rad, sampled every ~0.1 m."""
    a = np.linspace(0.0, 3.0, 151)
    return path_index(trajectory(RADIUS_M * np.cos(a), RADIUS_M * np.sin(a)))


def matched(index: PathIndex, x: float, y: float) -> Progress:
    return locate(index, x, y, None, index.length_m)


def heading(v: tuple[float, float]) -> float:
    return math.atan2(v[1], v[0])


def turned(a: float, b: float) -> float:
    """The angle from b to a, in (-pi, pi]."""
    return math.remainder(a - b, math.tau)


@pytest.mark.parametrize("g", [Guidance(), PURE_PURSUIT], ids=["feed-forward", "pure-pursuit"])
def test_on_a_straight_path_the_velocity_is_along_it_at_the_commanded_speed(line, g):
    vx, vy = velocity_target(line, matched(line, 30.0, 0.0), 30.0, 0.0, 2.5, g)
    assert vx == pytest.approx(2.5) and vy == pytest.approx(0.0, abs=1e-9)


def test_from_a_lateral_offset_it_heads_back_at_the_correction_distance(line):
    g = Guidance(lookahead_m=1.5, lookahead_s=1.0)
    left = velocity_target(line, matched(line, 30.0, 0.5), 30.0, 0.5, 2.0, g)
    right = velocity_target(line, matched(line, 30.0, -0.5), 30.0, -0.5, 1.0, g)
    assert heading(left) == pytest.approx(-math.atan(0.5 / 2.0))
    assert heading(right) == pytest.approx(math.atan(0.5 / 1.5))
    assert math.hypot(*left) == pytest.approx(2.0) and math.hypot(*right) == pytest.approx(1.0)


def test_pure_pursuit_aims_at_the_path_point_a_lookahead_ahead(line):
    v = velocity_target(line, matched(line, 30.0, 0.5), 30.0, 0.5, 2.0, PURE_PURSUIT)
    assert heading(v) == pytest.approx(math.atan2(-0.5, 2.0))


def test_a_circle_reads_as_its_tangent_and_curvature(circle):
    direction, curvature = tangent_curvature(circle, 10.0, 0.3)
    assert turned(direction, 10.0 / RADIUS_M + math.pi / 2) == pytest.approx(0.0, abs=1e-3)
    assert curvature == pytest.approx(1 / RADIUS_M, rel=1e-3)


def test_on_a_circle_the_heading_leads_the_tangent_by_the_delay_and_the_feed_forward(circle):
    g = Guidance(heading_p=2.0, lead_s=0.2)
    a = 1.0
    x, y = RADIUS_M * math.cos(a), RADIUS_M * math.sin(a)
    v = velocity_target(circle, matched(circle, x, y), x, y, 2.0, g)
    tangent = a + math.pi / 2
    lead = 2.0 * 0.2 / RADIUS_M
    feed_forward = 2.0 / RADIUS_M / 2.0
    assert turned(heading(v), tangent) == pytest.approx(lead + feed_forward, abs=2e-3)
    assert turned(heading(velocity_target(circle, matched(circle, x, y), x, y, 2.0, PURE_PURSUIT)), tangent) > 0


@pytest.mark.parametrize("speed", [0.0, -1.0])
def test_zero_or_negative_speed_stops(circle, speed):
    assert velocity_target(circle, matched(circle, RADIUS_M, 0.0), RADIUS_M, 0.0, speed) == (0.0, 0.0)


@pytest.mark.parametrize("g", [Guidance(), PURE_PURSUIT], ids=["feed-forward", "pure-pursuit"])
def test_at_the_path_end_it_keeps_the_last_direction(line, g):
    v = velocity_target(line, matched(line, 100.0, 0.0), 100.0, 0.0, 1.0, g)
    assert v == pytest.approx((1.0, 0.0), abs=1e-9)
    assert point_at(line, 150.0)[:2] == pytest.approx((100.0, 0.0))
    assert point_at(line, -5.0)[:2] == pytest.approx((0.0, 0.0))


def test_near_the_ends_the_tangent_is_the_path_s_own_not_a_degenerate_chord(circle):
    end = circle.length_m
    direction, curvature = tangent_curvature(circle, end + 3.0, 0.3)
    assert turned(direction, (end - 0.6) / RADIUS_M + math.pi / 2) == pytest.approx(0.0, abs=1e-3)
    assert curvature == pytest.approx(1 / RADIUS_M, rel=1e-3)


@pytest.mark.parametrize("kwargs", [dict(lookahead_m=0.0), dict(lookahead_s=-1.0), dict(heading_p=-1.0),
                                    dict(lead_s=-0.1), dict(curve_m=0.0)])
def test_invalid_guidance_is_refused(kwargs):
    with pytest.raises(ValueError):
        Guidance(**kwargs)


@given(s=st.floats(0.0, 15.0), offset=st.floats(-2.0, 2.0), speed=st.floats(0.01, 4.0),
       pure=st.booleans())
def test_the_commanded_speed_is_the_velocity_s_length(circle, s, offset, speed, pure):
    px, py, ux, uy = point_at(circle, s)
    x, y = px - uy * offset, py + ux * offset
    v = velocity_target(circle, matched(circle, x, y), x, y, speed, PURE_PURSUIT if pure else Guidance())
    assert math.hypot(*v) == pytest.approx(speed, rel=1e-9)


def test_the_feed_forward_turns_at_the_ground_speed_when_it_is_known(circle):
    g = Guidance(heading_p=2.0, lead_s=0.0)
    a = 1.0
    x, y = RADIUS_M * math.cos(a), RADIUS_M * math.sin(a)
    p = matched(circle, x, y)
    tangent = a + math.pi / 2
    slower = velocity_target(circle, p, x, y, 2.0, g, ground_speed_m_s=1.0)
    assert turned(heading(slower), tangent) == pytest.approx(1.0 / RADIUS_M / 2.0, abs=2e-3)
    assert math.hypot(*slower) == pytest.approx(2.0)
    assert velocity_target(circle, p, x, y, 2.0, g, ground_speed_m_s=None) == pytest.approx(
        velocity_target(circle, p, x, y, 2.0, g, ground_speed_m_s=2.0))
