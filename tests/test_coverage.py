"""What a fleet works: side-by-side passes tile the field exactly, however many there are (the
union of many runs is taken in two halves at once) and in whatever order the robots drive them."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box
import shapely
import shapely.affinity

from missionkit.planner.coverage import OVERLAP_M, SPLIT_RUNS, coverage, same_work
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory, polyline


@settings(max_examples=15, deadline=None)
@given(n=st.integers(2, 2 * SPLIT_RUNS), length=st.floats(5.0, 300.0), d=st.floats(0.5, 4.0),
       angle=st.floats(0.0, 180.0), seed=st.integers(0, 2**16), mixed=st.booleans())
def test_side_by_side_passes_tile_the_field_exactly(n, length, d, angle, seed, mixed):
    """n runs d apart from one base line (of differing lengths; all passes, or passes and headland
    runs taking turns), each worked d wide, in a field that holds them all: the covered area is each
    run's d·L (each swath reaching OVERLAP_M past its edges) less the slivers where neighbours
    overlap, which are what is worked twice, and each kind's area is its runs', whether the union is
    taken whole, by kind or in halves (n of SPLIT_RUNS or more) and in whatever order the runs come."""
    order = np.random.default_rng(seed).permutation(n)
    a = math.radians(angle)
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    runs = length * (0.5 + (np.arange(n) % 7) / 7)
    headland = mixed & (np.arange(n) % 2 == 1)
    kinds = np.where(headland, SEGMENT_KINDS.index("headland"), SEGMENT_KINDS.index("pass"))
    trajs = []
    for k in order:
        start = (k + 0.5) * d * v
        pts = np.array([start + s * u for s in np.linspace(0.0, runs[k], 5)])
        trajs.append(polyline(f"r{k}", pts, np.full(len(pts), kinds[k]), 1.0))
    field = shapely.affinity.rotate(box(-1.0, -1.0, 1.5 * length + 1.0, n * d + 1.0), angle, origin=(0, 0))
    cov = coverage(field, trajs, d, apart=False)
    twice = float(np.minimum(runs[1:], runs[:-1]).sum()) * 2 * OVERLAP_M
    each = runs * (d + 2 * OVERLAP_M)
    assert math.isclose(cov.worked_m2, each.sum() - twice, rel_tol=1e-9)
    assert math.isclose(cov.overlap_m2, twice, rel_tol=1e-3, abs_tol=1e-7)
    assert math.isclose(cov.by_kind_m2["pass"], each[~headland].sum(), rel_tol=1e-9)
    assert math.isclose(cov.by_kind_m2.get("headland", 0.0), each[headland].sum(), rel_tol=1e-9)
    assert math.isclose(cov.field, cov.worked_m2 / field.area, rel_tol=1e-12)
    serial = coverage(field, trajs, d, apart=False, split=False)
    assert (serial.field, serial.overlap, serial.by_kind_m2) == (cov.field, cov.overlap, cov.by_kind_m2)


@settings(max_examples=25, deadline=None)
@given(radius=st.floats(2.0, 50.0), sweep=st.floats(0.3, 3.0), step=st.floats(0.005, 0.2),
       straight=st.one_of(st.just(0.0), st.floats(0.5, 40.0)), d=st.floats(0.5, 3.0), gap=st.integers(0, 3))
def test_a_robots_worked_runs_are_its_sampled_curve_worked_wide(radius, sweep, step, straight, d, gap):
    """A robot that works a straight (sampled at six points), then an arc sampled every `step` rad,
    drives `gap` legs with its implement up and works on along a straight: each worked run's area is
    that of its corners (the straights' ends and every arc sample) buffered d/2 (+ OVERLAP_M) with
    square ends and joins of 2 segments a quadrant, to 1e-9, and the swath's exact area (straight
    + arc length, d wide; the arc's radius at least d/2) to within its sampling (0.2 step²): samples in line with their neighbours add
    nothing, every curved one stays, and no run takes in the legs between."""
    k = max(2, int(math.ceil(sweep / step)))
    a = np.linspace(0.0, sweep, k + 1)
    arc = np.column_stack([radius * np.sin(a), radius * (1 - np.cos(a))])
    lead = np.column_stack([np.linspace(-straight, 0.0, 6)[:-1], np.zeros(5)]) if straight > 0 else np.zeros((0, 2))
    tip, heading = arc[-1], np.array([math.cos(sweep), math.sin(sweep)])
    up = tip + np.outer(np.arange(1, gap + 1), heading) * d
    away = (up[-1] if gap else tip) + np.outer(np.arange(1, 4), heading) * 5.0
    pts = np.vstack([lead, arc, up, away])
    first = len(lead) + len(arc) - 1
    kinds = np.full(len(pts), SEGMENT_KINDS.index("headland"))
    kinds[first:first + gap] = SEGMENT_KINDS.index("turn")
    kinds[first + gap:] = SEGMENT_KINDS.index("pass")
    traj = polyline("r", pts, kinds, 1.0)
    field = box(-straight - 200.0, -200.0, 200.0, 200.0)
    cov = coverage(field, [traj], d, apart=False)
    width = d + 2 * OVERLAP_M
    swath = lambda p: shapely.buffer(shapely.LineString(p), width / 2, cap_style="flat", quad_segs=2).area  # noqa: E731
    corners = np.vstack([lead[:1], arc]) if straight > 0 else arc
    assert math.isclose(cov.by_kind_m2["headland"], swath(corners), rel_tol=1e-9)
    assert math.isclose(cov.by_kind_m2["pass"], swath(np.vstack([pts[first + gap], away[-1]])), rel_tol=1e-9)
    assert math.isclose(cov.by_kind_m2["headland"], (straight + radius * sweep) * width,
                        rel_tol=0.2 * (sweep / k) ** 2)


def _waiting_in_turns(traj: Trajectory, wait_s: float) -> Trajectory:
    """The same path with the robot at rest `wait_s` at the start of every turn interval (the sample
    repeated), the clock moved on by as much from there: what re-timing a U-turn does."""
    turn = np.flatnonzero(traj.segment[:-1] == SEGMENT_KINDS.index("turn"))
    at = np.sort(np.concatenate([np.arange(len(traj.t)), turn]))
    again = np.concatenate([[False], at[1:] == at[:-1]])
    return Trajectory(traj.name, traj.x[at], traj.y[at], traj.heading[at], traj.curvature[at], traj.speed[at],
                      traj.t[at] + wait_s * np.cumsum(again), traj.segment[at])


def test_work_is_the_same_where_only_the_clock_and_the_idle_legs_differ():
    """Two fleets work the same (so the same coverage of any field) when their worked runs match
    point for point: waiting in the turns changes nothing, a pass point moved by a nanometre, a
    pass sample relabelled or a robot left out does."""
    kinds = np.array([SEGMENT_KINDS.index(k) for k in
                      ("pass", "pass", "pass", "turn", "turn", "turn", "pass", "pass", "headland", "headland", "headland")])
    pts = np.array([[0, 0], [5, 0], [10, 0], [12, 1], [12, 3], [10, 4], [5, 4], [0, 4], [-2, 6], [-2, 10], [3, 12]], float)
    fleet = [polyline(f"r{k}", pts + [0.0, 0.5 * k], kinds, 1.0) for k in range(3)]
    waited = [_waiting_in_turns(t, 2.0 + k) for k, t in enumerate(fleet)]
    assert all(len(w.t) > len(t.t) and w.t[-1] > t.t[-1] for w, t in zip(waited, fleet))
    assert same_work(fleet, waited)
    field = box(-5, -5, 20, 20)
    a, b = coverage(field, fleet, 1.0, apart=False), coverage(field, waited, 1.0, apart=False)
    assert (a.field, a.overlap) == (b.field, b.overlap)
    moved = fleet[1].x.copy()
    moved[1] += 1e-9
    assert not same_work(fleet, fleet[:1] + [dataclasses.replace(fleet[1], x=moved)] + fleet[2:])
    relabelled = fleet[2].segment.copy()
    relabelled[6] = SEGMENT_KINDS.index("turn")
    assert not same_work(fleet, fleet[:2] + [dataclasses.replace(fleet[2], segment=relabelled)])
    assert not same_work(fleet, fleet[:2])
