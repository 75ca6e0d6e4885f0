"""Routes of legs: driven backwards, the same curve with the curvature's sign flipped."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from missionkit.planner.clothoid import cc_turn, chain, line, sample_pieces
from missionkit.planner.sampling import Leg, reversed_legs


def _samples(legs):
    xs, ys, ks = [], [], []
    for leg in legs:
        smp = sample_pieces(list(leg.pieces), chain(list(leg.pieces), *leg.start), 0.05)
        xs.append(smp["x"]), ys.append(smp["y"]), ks.append(smp["curvature"])
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ks)


@settings(max_examples=30, deadline=None)
@given(turn=st.floats(-3.0, 3.0).filter(lambda a: abs(a) > 0.05), a=st.floats(1.0, 30.0), b=st.floats(1.0, 30.0),
       h=st.floats(-math.pi, math.pi))
def test_a_route_driven_backwards_is_the_same_curve(turn, a, b, h):
    first = Leg("pass", (10.0, -5.0, h), tuple(line(a)), (0.5 * a,))
    bend = Leg("turn", first.end, tuple(cc_turn(turn, 0.25, 0.05)))
    last = Leg("pass", bend.end, tuple(line(b)))
    back = reversed_legs([first, bend, last])
    assert [leg.kind for leg in back] == ["pass", "turn", "pass"]
    assert np.allclose(back[0].start[:2], last.end[:2]) and np.allclose(back[-1].end[:2], first.start[:2], atol=1e-6)
    assert math.isclose(math.cos(back[-1].end[2] - first.start[2]), -1.0, abs_tol=1e-9)
    assert back[-1].marks == (0.5 * a,) and math.isclose(back[-1].length, a)
    x, y, k = _samples([first, bend, last])
    bx, by, bk = _samples(back)
    gap = np.hypot(bx[:, None] - x[None, :], by[:, None] - y[None, :]).min(axis=1)
    assert gap.max() < 0.03  # every backwards sample lies on the forward curve (samples 5 cm apart)
    assert math.isclose(np.abs(bk).max(), np.abs(k).max(), rel_tol=1e-9)
    assert math.isclose(bk[np.argmax(np.abs(bk))], -k[np.argmax(np.abs(k))], rel_tol=1e-9)


@settings(max_examples=25, deadline=None)
@given(turns=st.lists(st.tuples(st.floats(-3.0, 3.0).filter(lambda a: abs(a) > 0.05), st.floats(0.0, 25.0),
                                st.floats(0.0, 25.0), st.floats(-math.pi, math.pi)), min_size=1, max_size=6))
def test_many_short_paths_sampled_at_once_are_each_as_sampled_alone(turns):
    """rest_to_rest samples every leg as a lone leg that starts and ends at rest, from time 0: the
    same samples, speeds and time stamps as route_trajectory gives each on its own."""
    from missionkit.planner.sampling import rest_to_rest, route_trajectory
    legs = [Leg("turn", (3.0 * k, -2.0 * k, h), tuple(line(a) + cc_turn(turn, 0.25, 0.05) + line(b)))
            for k, (turn, a, b, h) in enumerate(turns)]
    together = rest_to_rest(legs, 0.8, 2.0, 0.5)
    assert len(together) == len(legs)
    for leg, got in zip(legs, together):
        alone = route_trajectory([leg], 0.8, 2.0, 0.5, halt=("turn",))
        assert len(got.t) == len(alone.t) and got.speed[0] == 0.0 == got.speed[-1]
        for field in ("x", "y", "heading", "curvature", "speed", "t"):
            np.testing.assert_allclose(getattr(got, field), getattr(alone, field), atol=1e-9, err_msg=field)
        np.testing.assert_allclose((got.x[-1], got.y[-1]), leg.end[:2], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(length=st.floats(0.5, 40.0), frac=st.lists(st.floats(0.0, 1.0), max_size=12),
       close=st.lists(st.floats(0.0, 2e-3), max_size=4), h=st.floats(-math.pi, math.pi))
def test_a_straight_is_sampled_at_its_marks_and_densely_on_its_ramps(length, frac, close, h):
    """A pass with marks (where robots start or stop working, some within a millimetre of each other
    or of an end) gets a sample at every mark that is not within MIN_CUT_M of an end or of the cut
    before it, and every sample lies on the pass; samples are RAMP_DS_M apart where the speed ramps
    (from rest at the start of a halted leg, down to the turn speed before the curve) and the speed
    stays within the acceleration limit."""
    from missionkit.planner.sampling import MIN_CUT_M, RAMP_DS_M, route_trajectory
    marks = sorted({length * f for f in frac} | {length * frac[0] + c for c in close} if frac else set())
    marks = tuple(m for m in marks if 0 < m < length)
    leg = Leg("pass", (5.0, -3.0, h), tuple(line(length)), marks)
    bend = Leg("turn", leg.end, tuple(cc_turn(2.0, 0.25, 0.05)))
    tr = route_trajectory([leg, bend], 0.8, 2.0, 0.5, halt=("pass",))
    on = tr.segment == tr.segment[0]
    s = np.hypot(tr.x[on] - 5.0, tr.y[on] + 3.0)
    assert np.all(np.diff(s) > 0) and math.isclose(s[0], 0.0, abs_tol=1e-12)
    np.testing.assert_allclose(np.abs(np.sin(h) * (tr.x[on] - 5.0) - np.cos(h) * (tr.y[on] + 3.0)), 0.0, atol=1e-9)
    cuts = [0.0]
    for m in marks:
        if MIN_CUT_M <= m <= length - MIN_CUT_M and m - cuts[-1] >= MIN_CUT_M:
            cuts.append(m)
    for m in cuts[1:]:
        assert np.abs(s - m).min() < 1e-9, m
    speed = tr.speed[on]
    ramp = (speed < 2.0 - 1e-9)[:-1]
    gaps = np.diff(s)
    assert np.all(gaps[ramp & (speed[1:] < 2.0 - 1e-9)] <= RAMP_DS_M + 1e-9)
    dv = np.diff(speed ** 2) / (2 * np.maximum(gaps, 1e-12))
    assert np.all(np.abs(dv) <= 0.5 + 1e-6)


@settings(max_examples=60, deadline=None)
@given(s=st.lists(st.floats(0.0, 50.0), max_size=120), a=st.lists(st.floats(-5.0, 55.0), max_size=30),
       shared=st.integers(0, 5), side=st.sampled_from(["left", "right"]), ascending=st.booleans())
def test_the_speed_profile_places_the_samples_among_the_curves_as_searchsorted_does(s, a, shared, side, ascending):
    """Samples (ascending, some exactly at a curve's start or end, or not ascending at all) get the
    same place among the curves' starts and ends as numpy's searchsorted gives them."""
    from missionkit.planner.speed import _rank
    s = np.round(np.array(s, float), 1)
    s = np.sort(s) if ascending else s
    a = np.sort(np.round(np.concatenate([a, s[:shared]]), 1))
    assert np.array_equal(_rank(a, s, side), np.searchsorted(a, s, side=side))
