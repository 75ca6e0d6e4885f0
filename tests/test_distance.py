"""Distances from many robot positions to a room's boundary, and whether they leave it: the
vectorised measures equal GEOS's point by point, the least per group skips only points that cannot
be the least, and a polyline test first changes no turn's answer."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from conftest import star_rings

from missionkit.planner.distance import FEW, STRIDE, least_signed_distance, signed_distance


def _walks(rng: np.random.Generator, count: int, radius: float, step: float, room: Polygon,
           aim: bool) -> tuple[np.ndarray, np.ndarray]:
    """A random walk (turning a little at every step) from a point around the origin; or (`aim`) a
    straight one from there at the nearest point of the room's boundary, whose distance falls by
    exactly each step (the bound one point puts on the next is then tight), turning back at a
    random step: the least is then a point just past whichever was measured first."""
    start = rng.uniform(-radius, radius, 2)
    if aim:
        near = np.asarray(shapely.shortest_line(room.boundary, shapely.Point(*start)).coords[0])
        h = np.full(count, math.atan2(*(near - start)[::-1]))
        h[rng.integers(0, count + 1):] += math.pi
    else:
        h = np.cumsum(rng.normal(0.0, 0.3, count)) + rng.uniform(0, 2 * math.pi)
    return start[0] + np.cumsum(step * np.cos(h)), start[1] + np.cumsum(step * np.sin(h))


@settings(max_examples=60, deadline=None)
@given(ring=star_rings(), seed=st.integers(0, 2**32 - 1), radius=st.floats(5.0, 90.0),
       count=st.one_of(st.integers(1, FEW), st.integers(FEW, 6 * FEW)), groups=st.integers(1, 40), step=st.floats(1e-4, 3.0),
       jumble=st.booleans(), hole=st.booleans(), aim=st.booleans())
def test_the_least_signed_distance_per_group_is_the_point_by_point_least(ring, seed, radius, count, groups, step,
                                                                         jumble, hole, aim):
    """Per group, the least signed distance (inside +, outside -) of walks inside, across and out of
    a star-shaped room (with a hole or not), wandering or straight at its boundary, grouped in runs
    or jumbled: exactly the least of GEOS's
    distance to the boundary, signed by containment, of every point; +inf for a group with none."""
    rng = np.random.default_rng(seed)
    room = Polygon(ring)
    if hole:
        room = room.difference(shapely.Point(0.0, 0.0).buffer(5.0))
    x, y = _walks(rng, count, radius, step, room, aim)
    group = np.sort(rng.integers(0, groups, count))
    if jumble:
        order = rng.permutation(count)
        x, y, group = x[order], y[order], group[order]
    points = shapely.points(x, y)
    each = np.where(shapely.contains_xy(room, x, y), 1.0, -1.0) * shapely.distance(room.boundary, points)
    assert np.allclose(signed_distance(room, x, y), each, rtol=0.0, atol=1e-9)
    expected = np.full(groups, np.inf)
    np.minimum.at(expected, group, signed_distance(room, x, y))
    assert np.array_equal(least_signed_distance(room, x, y, group, groups), expected)
    assert np.allclose(expected[np.isfinite(expected)],
                       [each[group == g].min() for g in np.flatnonzero(np.isfinite(expected))], rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("step", [1e-4, 1e-2, 0.3])
def test_the_least_is_found_just_past_a_measured_point(step):
    """A robot that drives straight at a field edge and turns back at any of 2·STRIDE samples in a
    row: its least distance is the turning point's, wherever that lies between the points measured
    first (their bound on it is tight: the distance falls by exactly each step)."""
    room = Polygon([(0, 0), (100, 0), (100, 1000), (0, 1000)])
    count = 2 * FEW
    for vertex in range(FEW, FEW + 2 * STRIDE):
        y = 10.0 + step * np.abs(np.arange(count) - vertex)
        x = np.full(count, 30.0)
        least = least_signed_distance(room, x, y, np.zeros(count, int), 1)
        assert least[0] == signed_distance(room, x[vertex:vertex + 1], y[vertex:vertex + 1])[0]


@settings(max_examples=60, deadline=None)
@given(ring=star_rings(), seed=st.integers(0, 2**32 - 1), radius=st.floats(5.0, 90.0),
       count=st.integers(0, 400), groups=st.integers(1, 12), step=st.floats(0.01, 3.0),
       jumble=st.booleans(), on_edge=st.integers(0, 3))
def test_the_turns_left_by_a_robot_are_those_a_point_test_finds(ring, seed, radius, count, groups, step, jumble,
                                                                on_edge):
    """The headland fit's last check (each turn's run of points tested as one polyline first): the
    turns with a point outside a star-shaped room, or on its boundary (some points put on its
    vertices), are exactly those a point-by-point containment test finds, for runs of one turn's
    points, single points and jumbled orders."""
    from missionkit.planner.layout import _outside

    rng = np.random.default_rng(seed)
    room = Polygon(ring)
    shapely.prepare(room)
    x, y = _walks(rng, count, radius, step, room, False)
    if count and on_edge:
        at = rng.integers(0, count, on_edge)
        x[at], y[at] = ring[at % len(ring), 0], ring[at % len(ring), 1]
    turn = np.sort(rng.integers(0, groups, count))
    if jumble:
        order = rng.permutation(count)
        x, y, turn = x[order], y[order], turn[order]
    expected = np.zeros(groups, bool)
    expected[turn[~shapely.contains_xy(room, x, y)]] = True
    assert np.array_equal(_outside(room, x, y, turn, groups), expected)
