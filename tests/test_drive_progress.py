"""Progress along a robot's own plan (windowed matching that never jumps to a crossing branch or the
neighbouring pass) and the fleet clock that keeps every robot on one schedule."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import shipped_fleet
from missionkit.drive.clock import ClockLimits, ClockState, start, step
from missionkit.drive.progress import (
    PathIndex, Progress, locate, path_index, plan_time_at, s_at_time, speed_at_time,
)
from missionkit.field import load_field
from missionkit.planner.plan import plan
from missionkit.planner.trajectory import SEGMENT_KINDS, polyline

WINDOW_M = 20.0
NOISE_M = 0.3


@pytest.fixture(scope="module")
def f5():
    return plan(load_field("F5"), shipped_fleet("paper-n3"))


@pytest.fixture(scope="module")
def r1(f5) -> PathIndex:
    return path_index(f5.robots[0])


@pytest.fixture(scope="module")
def paths(f5) -> tuple[PathIndex, ...]:
    return tuple(path_index(r) for r in f5.robots)


def at(index: PathIndex, s: float) -> Progress:
    """A robot matched exactly at arc length s of its plan."""
    return locate(index, *point_at(index, s), Progress(s, 0.0, 0.0, "pass", 0, max(s - 0.5, 0.0)), 1.0)


def point_at(index: PathIndex, s: float) -> tuple[float, float]:
    return float(np.interp(s, index.s, index.x)), float(np.interp(s, index.s, index.y))


def leg_point(index: PathIndex, leg: int, u: float) -> tuple[float, float, float]:
    """(x, y, s) of the point a fraction u along leg `leg`."""
    return (index.x[leg] + u * index.dx[leg], index.y[leg] + u * index.dy[leg],
            index.s[leg] + u * index.length[leg])


def behind(s: float, by: float) -> Progress:
    """A previous match whose window starts `by` metres behind s."""
    return Progress(s=s - by, t=0.0, cross_track_m=0.0, segment="pass", leg=0, reached_s=s - by)


# ---- locate: known answers ----------------------------------------------------------------------

def test_straight_path_known_answers():
    p = path_index(polyline("line", np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), np.array([0, 1, 1]), 2.0))
    left = locate(p, 4.0, 1.5, None, 8.0)
    assert (left.s, left.cross_track_m, left.leg, left.segment) == pytest.approx((4.0, 1.5, 0, "pass"))
    assert left.t == pytest.approx(2.0)
    right = locate(p, 10.5, 3.0, left, 10.0)
    assert (right.s, right.cross_track_m, right.leg, right.segment) == pytest.approx((13.0, -0.5, 1, "turn"))
    assert right.reached_s == pytest.approx(13.0)


@given(leg=st.integers(0, 6080), u=st.floats(0.0, 1.0), back=st.floats(0.0, 0.9))
def test_point_on_path_gives_its_own_s_and_zero_cross_track(r1, leg, u, back):
    x, y, s = leg_point(r1, leg, u)
    got = locate(r1, x, y, behind(s, back), WINDOW_M)
    assert got.s == pytest.approx(s, abs=1e-6)
    assert got.cross_track_m == pytest.approx(0.0, abs=1e-6)
    assert got.t == pytest.approx(plan_time_at(r1, s))
    assert got.segment == SEGMENT_KINDS[r1.segment[got.leg]]


@given(leg=st.integers(0, 6080), e=st.floats(-1.4, 1.4))
def test_lateral_offset_gives_signed_cross_track(r1, leg, e):
    """Offset from a leg's midpoint along its left normal: cross-track e (left positive), s unchanged.
    On turns (r1's tightest radius is 2.1 m) |e| is kept within 0.5 m, where the same leg stays closest."""
    x, y, s = leg_point(r1, leg, 0.5)
    nx, ny = -r1.dy[leg] / r1.length[leg], r1.dx[leg] / r1.length[leg]
    if SEGMENT_KINDS[r1.segment[leg]] != "pass":
        e = float(np.clip(e, -0.5, 0.5))
    got = locate(r1, x + e * nx, y + e * ny, behind(s, 0.5), WINDOW_M)
    assert got.cross_track_m == pytest.approx(e, abs=1e-6)
    assert got.s == pytest.approx(s, abs=1e-6)


def test_self_crossing_polyline_is_matched_on_the_branch_after_previous_progress():
    """Branch 1 runs east along y = 0 (s 0..10) and branch 2 runs south along x = 5 (s 20..30); they cross
    at (5, 0), s = 5 on one and s = 25 on the other."""
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [5.0, 5.0], [5.0, -5.0], [0.0, -5.0]])
    p = path_index(polyline("cross", pts, np.zeros(len(pts), dtype=np.uint8), 1.0))
    nearer_branch_2 = (5.1, 0.2)
    on_1 = locate(p, *nearer_branch_2, behind(4.0, 0.0), 10.0)
    assert (on_1.s, on_1.cross_track_m, on_1.leg) == pytest.approx((5.1, 0.2, 0))
    nearer_branch_1 = (5.2, 0.1)
    on_2 = locate(p, *nearer_branch_1, behind(24.0, 0.0), 10.0)
    assert (on_2.s, on_2.cross_track_m, on_2.leg) == pytest.approx((24.9, 0.2, 3))


def test_crossings_of_the_planned_path_are_matched_on_the_branch_driven(f5, r1):
    """F5's path crosses itself (loop turns, and turns overlapping in the headland): a position at a
    crossing is given the s of whichever branch the robot is on; the other, ≥ 40 m away along the
    path, is never taken."""
    assert f5.turn_counts["loop"] > 0
    from scipy.spatial import cKDTree
    mid = np.column_stack([r1.x[:-1] + r1.dx / 2, r1.y[:-1] + r1.dy / 2])
    pairs = cKDTree(mid).query_pairs(0.1, output_type="ndarray")
    gap = r1.s[pairs[:, 1]] - r1.s[pairs[:, 0]]
    crossings = pairs[(gap > 2 * WINDOW_M)]
    assert len(crossings) >= f5.turn_counts["loop"]
    # a fishtail retraces its line: a previous match 3 m back across a cusp is on the other branch by right
    near_cusp = lambda s: np.abs(s[:, None] - 2.0 - r1.cusps[None, :]).min(axis=1) < 2.5 if len(r1.cusps) else \
        np.zeros(len(s), dtype=bool)
    s_mid_all = r1.s[:-1] + r1.length / 2
    crossings = crossings[~near_cusp(s_mid_all[crossings[:, 0]]) & ~near_cusp(s_mid_all[crossings[:, 1]])]
    assert len(crossings) >= f5.turn_counts["loop"]
    rng = np.random.default_rng(5)
    s_mid = r1.s[:-1] + r1.length / 2
    for i, j in crossings:
        x, y = (mid[i] + mid[j]) / 2 + rng.uniform(-0.05, 0.05, 2)
        first = locate(r1, x, y, behind(s_mid[i], 3.0), WINDOW_M)
        second = locate(r1, x, y, behind(s_mid[j], 3.0), WINDOW_M)
        assert abs(first.s - s_mid[i]) < 0.5 and abs(second.s - s_mid[j]) < 0.5
        assert abs(first.cross_track_m) < 0.2 and abs(second.cross_track_m) < 0.2


def test_noisy_walk_along_r1_is_monotone_and_never_matches_the_neighbouring_pass(r1):
    """A 5 Hz fix every 0.5 m along r1 of F5 (paper-n3, passes 3 m apart), each off by up to 0.3 m."""
    s_true = np.arange(0.0, r1.length_m, 0.5)
    rng = np.random.default_rng(1)
    angle, radius = rng.uniform(0, 2 * np.pi, s_true.size), NOISE_M * np.sqrt(rng.uniform(0, 1, s_true.size))
    xs = np.interp(s_true, r1.s, r1.x) + radius * np.cos(angle)
    ys = np.interp(s_true, r1.s, r1.y) + radius * np.sin(angle)
    prev, got, reached = None, [], []
    for x, y in zip(xs, ys):
        prev = locate(r1, x, y, prev, 5.0)
        got.append((prev.s, prev.cross_track_m))
        reached.append(prev.reached_s)
    s, cross = np.array(got).T
    assert np.all(np.diff(reached) >= 0)
    assert np.abs(cross).max() <= NOISE_M + 1e-9
    # on a curve of radius R, noise n moves the closest point by up to n·R/(R − n): < 0.45 m for R ≥ 1 m;
    # next to a fishtail's cusp the line is driven both ways and a fix cannot tell the branches apart
    # within its noise, so there the match may be the mirror point (< 1.5 m off)
    err = np.abs(s - s_true)
    at_cusp = (np.abs(s_true[:, None] - r1.cusps[None, :]).min(axis=1) < 1.5 if len(r1.cusps)
               else np.zeros(len(s_true), dtype=bool))
    assert err[~at_cusp].max() < 0.45
    assert err.max() < 1.5
    assert reached[-1] > r1.length_m - 1.0


def test_robot_beyond_the_window_is_matched_at_its_far_end_and_the_window_catches_up(r1):
    leg = int(np.searchsorted(r1.s, 12.0) - 1)
    x, y, s = leg_point(r1, leg, (12.0 - r1.s[leg]) / r1.length[leg])
    got = locate(r1, x, y, None, 5.0)
    assert got.s == pytest.approx(5.0)
    again = locate(r1, x, y, got, 5.0)
    assert again.s == pytest.approx(min(s, 10.0))


@given(leg=st.integers(0, 6080), u=st.floats(0.0, 1.0))
def test_plan_time_interpolates_the_trajectory_time(r1, leg, u):
    s = r1.s[leg] + u * r1.length[leg]
    assert plan_time_at(r1, r1.s[leg]) == pytest.approx(r1.t[leg])
    assert plan_time_at(r1, s) == pytest.approx(r1.t[leg] + u * (r1.t[leg + 1] - r1.t[leg]))
    assert s_at_time(r1, plan_time_at(r1, s)) == pytest.approx(s, abs=1e-6)


def test_plan_time_is_held_at_the_ends_and_vectorised(r1):
    t = plan_time_at(r1, np.array([-5.0, 0.0, r1.length_m, r1.length_m + 5.0]))
    assert t.tolist() == pytest.approx([r1.t[0], r1.t[0], r1.t[-1], r1.t[-1]])


def test_bad_window_and_short_trajectory_are_refused(r1):
    with pytest.raises(ValueError, match="window_m"):
        locate(r1, 0.0, 0.0, None, 0.0)
    with pytest.raises(ValueError, match="at least 2 samples"):
        path_index(polyline("dot", np.array([[0.0, 0.0]]), np.array([0]), 1.0))


# ---- fleet clock --------------------------------------------------------------------------------

def limits_for(f5, **kw) -> ClockLimits:
    v = f5.fleet.vehicle
    n = f5.fleet.n
    return ClockLimits((v.max_speed_m_s,) * n, (v.max_accel_m_s2,) * n, **kw)


def at_time(path: PathIndex, t: float) -> Progress:
    return at(path, s_at_time(path, t))


def planned(paths, t):
    return np.array([speed_at_time(p, t) for p in paths])


@given(t=st.floats(1.0, 3400.0), dt=st.sampled_from([0.1, 0.2]))
def test_robots_on_time_are_commanded_their_planned_speeds(f5, paths, t, dt):
    state = ClockState(t, tuple(planned(paths, t - dt)))
    new, cmds = step(state, [at_time(p, t) for p in paths], dt, limits_for(f5), paths)
    assert new.t == pytest.approx(t + dt)
    assert [c.speed_m_s for c in cmds] == pytest.approx(planned(paths, t).tolist(), abs=1e-6)
    assert [c.lead_s for c in cmds] == pytest.approx([0.0] * len(paths), abs=1e-6)


@given(t=st.floats(10.0, 3400.0), lag=st.floats(0.2, 1.5))
def test_lagging_robot_speeds_up_and_leading_robot_slows_down(f5, paths, t, lag):
    lim = limits_for(f5)
    state = ClockState(t, tuple(planned(paths, t)))
    progs = [at_time(paths[0], t - lag), at_time(paths[1], t), at_time(paths[2], t + lag)]
    new, cmds = step(state, progs, 0.2, lim, paths)
    assert new.t == pytest.approx(t + 0.2)
    vp = planned(paths, t)
    assert vp[0] < cmds[0].speed_m_s <= lim.max_speed_m_s[0]
    assert 0.0 <= cmds[2].speed_m_s < vp[2]
    assert cmds[0].lead_s < 0 < cmds[2].lead_s


def test_far_behind_robot_is_held_at_its_max_speed(f5, paths):
    lim = limits_for(f5)
    state = ClockState(1000.0, (lim.max_speed_m_s[0], *planned(paths, 1000.0)[1:]))
    progs = [at_time(paths[0], 900.0), at_time(paths[1], 1000.0), at_time(paths[2], 1000.0)]
    _, cmds = step(state, progs, 0.2, lim, paths)
    assert cmds[0].speed_m_s == lim.max_speed_m_s[0]


def simulate(f5, paths, caps, steps, dt=0.2, lim=None):
    """Closed loop: each robot drives its command, capped at caps[i] m/s; yields (state, progresses, commands)."""
    lim = lim or limits_for(f5)
    s = np.zeros(len(paths))
    progs = [at(p, 0.0) for p in paths]
    state = start(progs)
    for _ in range(steps):
        state, cmds = step(state, progs, dt, lim, paths)
        s = np.minimum(s + np.minimum([c.speed_m_s for c in cmds], caps) * dt, [p.length_m for p in paths])
        progs = [at(p, si) for p, si in zip(paths, s)]
        yield state, progs, cmds


def test_clock_never_runs_ahead_of_the_slowest_robot_by_more_than_the_bound(f5, paths):
    lim = limits_for(f5, max_lead_s=1.5)
    caps = [3.5, 1.4, 3.5]
    last_t, spread = 0.0, []
    for state, progs, _ in simulate(f5, paths, caps, 1500, lim=lim):
        tau = [p.t for p in progs]
        assert state.t <= min(tau) + lim.max_lead_s + 1e-9
        assert state.t >= last_t
        last_t = state.t
        spread.append(max(tau) - min(tau))
    assert last_t > 100.0
    # a robot leading T by 1/gain seconds of its own speed is commanded to stop
    assert max(spread) <= lim.max_lead_s + 1.0 / lim.gain_1_s + 0.5


def test_unhindered_fleet_keeps_to_the_plan(f5, paths):
    """Starting at rest on a plan that starts at cruise speed, a robot ramping up at `a` falls behind by
    at most v/(2a) seconds; once caught up, it stays on the fleet clock."""
    v, a = f5.fleet.plan.speed_m_s, f5.fleet.vehicle.max_accel_m_s2
    for state, progs, _ in simulate(f5, paths, [3.5] * 3, 1000):
        off = max(abs(p.t - state.t) for p in progs)
        assert off <= v / (2 * a) + 1e-6
        if state.t > 10.0:
            assert off < 0.1
    assert state.t == pytest.approx(1000 * 0.2)


def test_commands_respect_the_acceleration_and_speed_limits_step_to_step(f5, paths):
    lim = limits_for(f5, gain_1_s=3.0)
    rng = np.random.default_rng(3)
    state = ClockState(500.0, (0.0, 0.0, 0.0))
    dt = 0.2
    for _ in range(300):
        tau = state.t + rng.uniform(-3.0, 3.0, 3)
        new, cmds = step(state, [at_time(p, ti) for p, ti in zip(paths, tau)], dt, lim, paths)
        v = np.array([c.speed_m_s for c in cmds])
        assert np.all(np.abs(v - state.commands) <= np.array(lim.max_accel_m_s2) * dt + 1e-12)
        assert np.all((v >= 0) & (v <= np.array(lim.max_speed_m_s)))
        state = new


def test_robot_at_its_path_end_is_stopped_and_the_clock_stops_at_the_plan_end(f5, paths):
    lim = limits_for(f5)
    end = paths[0].duration_s
    state = ClockState(end - 0.1, (2.0, 2.0, 2.0))
    progs = [at(p, p.length_m) for p in paths]
    new, cmds = step(state, progs, 0.2, lim, paths)
    assert new.t == pytest.approx(end)
    assert [c.speed_m_s for c in cmds] == pytest.approx([2.0 - 0.2 * a for a in lim.max_accel_m_s2])


def test_mismatched_inputs_are_refused(f5, paths):
    with pytest.raises(ValueError, match="must match"):
        step(ClockState(0.0, (0.0, 0.0)), [at(p, 0.0) for p in paths], 0.2, limits_for(f5), paths)
    with pytest.raises(ValueError, match="max speeds"):
        ClockLimits((3.5, 3.5), (1.0,))


def fishtail_line() -> PathIndex:
    """Forward 10 m east, back 6 m along the same line, forward 12 m: cusps at s = 10 and s = 16."""
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [4.0, 0.0], [16.0, 0.0]])
    t = polyline("fishtail", pts, np.zeros(4, dtype=np.uint8), 1.0)
    from dataclasses import replace
    t = replace(t, heading=np.zeros(4), reverse=np.array([False, True, False, False]))
    return path_index(t)


def test_a_retraced_line_is_matched_on_the_branch_being_driven_across_both_cusps():
    """A noisy walk along the fishtail (fixes every 0.2 m, ±0.1 m across): the match follows the true arc
    length through both reversals, and a robot short of a cusp by more than the reach stays before it."""
    p = fishtail_line()
    assert p.cusps.tolist() == [10.0, 16.0] and p.reverse.tolist() == [False, True, False]
    rng = np.random.default_rng(3)
    prev = None
    for s_true in np.arange(0.0, 28.0, 0.2):
        x = s_true if s_true <= 10 else (20 - s_true if s_true <= 16 else s_true - 12)
        prev = locate(p, x + rng.uniform(-0.02, 0.02), rng.uniform(-0.1, 0.1), prev, 6.0)
        assert prev.s == pytest.approx(s_true, abs=0.35), s_true
        assert p.backwards(prev.leg) == (10.0 <= prev.s < 16.0) or abs(prev.s - 10.0) < 1e-9
    short = locate(p, 9.5, 0.0, behind(9.0, 0.0), 6.0)
    assert short.s == pytest.approx(9.5) and not p.backwards(short.leg)
    there = locate(p, 9.8, 0.0, short, 6.0)
    assert there.s == pytest.approx(9.8) and there.reached_s == pytest.approx(9.8)
    turned = locate(p, 9.8, 0.0, there, 6.0)
    assert turned.s == pytest.approx(10.2) and p.backwards(turned.leg)


def test_tangent_and_steering_never_read_across_a_cusp():
    """At 0.1 m before the first cusp the path's direction of travel is east, just after it west; a robot
    facing east on the reverse leg, on the line, is asked for no turn (its direction of travel is west)."""
    from missionkit.drive.guidance import tangent_curvature
    from missionkit.drive.steering import turn_rate
    p = fishtail_line()
    before, _ = tangent_curvature(p, 9.9, 0.3, p.run(0))
    after, k = tangent_curvature(p, 10.1, 0.3, p.run(1))
    assert before == pytest.approx(0.0, abs=1e-9) and abs(after) == pytest.approx(np.pi) and k == 0.0
    on_reverse = locate(p, 8.0, 0.0, Progress(12.0, 0.0, 0.0, "pass", 1, 12.0), 1.0)
    assert turn_rate(p, on_reverse, 0.0, 1.0) == pytest.approx(0.0, abs=1e-9)
    assert turn_rate(p, on_reverse, 0.1, 1.0) < 0


@pytest.fixture(scope="module")
def independent():
    p = plan(load_field("F5"), shipped_fleet("paper-n3").with_plan(maneuver="independent"))
    return p, tuple(path_index(t) for t in p.robots)


def test_the_clock_runs_through_the_waits_of_independent_turns(independent):
    """Robots that drive their commands exactly: the clock passes every U-turn's waits (a robot standing
    still while its plan stands still is on time) and keeps the plan's pace, as tight as drive holds it."""
    p, paths = independent
    lim = ClockLimits((3.5,) * 3, (1.0,) * 3, gain_1_s=1.0, max_lead_s=0.5, max_lead_m=0.15)
    first_turns = [t for t in p.turn_timings if t.t_s + t.duration_s < 400.0]
    assert len(first_turns) >= 3 and max(max(t.delays_s) for t in first_turns) > 0
    last = None
    for last, _, _ in simulate(p, paths, [3.5] * 3, 2600, lim=lim):
        pass
    assert last.t > max(t.t_s + t.duration_s for t in first_turns)
    assert last.t > 0.85 * 2600 * 0.2  # 0.90 measured: the stops and starts at every turn cost a step's lag each


def test_a_robot_settled_near_where_its_plan_waits_is_on_time(independent):
    """Rover stops a few decimetres off where it was told to: while the plan holds a robot at rest, the
    robot within a metre of that point holds neither the clock nor the others."""
    p, paths = independent
    k, timing = next((k, t) for t in p.turn_timings for k, d in enumerate(t.delays_s) if d > 1.0)
    t = timing.t_s + 0.5 * timing.delays_s[k]
    here = [at_time(q, t) for q in paths]
    here[k] = at(paths[k], s_at_time(paths[k], t) - 0.6)
    state = ClockState(t, tuple(planned(paths, t)))
    lim = ClockLimits((3.5,) * 3, (1.0,) * 3, max_lead_s=0.5, max_lead_m=0.15)
    on_the_spot, _ = step(state, [at_time(q, t) for q in paths], 0.2, lim, paths)
    short, cmds = step(state, here, 0.2, lim, paths)
    assert short.t == pytest.approx(on_the_spot.t) and short.t > t
    others = [i for i in range(3) if i != k]
    assert [cmds[i].speed_m_s for i in others] == pytest.approx(planned(paths, t)[others].tolist(), abs=1e-6)
