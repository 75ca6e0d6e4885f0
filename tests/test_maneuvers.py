"""U-turn strategies: the fleet realigned during its turns (Fig. 6a), before them (Fig. 6b) and turning
independently (Fig. 6c), against formation."""
from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from conftest import MONTOLDRE_L93, metric_field, rectangle, shipped_fleet
from missionkit.compare import compare, shortest
from missionkit.field import load_field
from missionkit.mission.items import build_missions
from missionkit.planner.clothoid import cc_turn, chain
from missionkit.planner.coverage import coverage, min_separation
from missionkit.planner.formation import own_turn_dynamics
from missionkit.planner.plan import plan
from missionkit.planner.timing import clear, schedule, separation, waiting_s
from missionkit.planner.trajectory import SEGMENT_KINDS
from test_formation import make_fleet, near_convex

PAPER = [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"), ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")]
TURN = SEGMENT_KINDS.index("turn")


def realigned(fleet):
    return fleet.with_plan(maneuver="realign-during")


def assert_within_own_limits(p):
    """Every robot on every sample: its own curvature, speed, steering-rate and acceleration limits,
    and half a working width inside the field."""
    veh = p.fleet.vehicle
    c_max = math.tan(math.radians(veh.max_steer_deg)) / veh.wheelbase_m
    inner = p.field.polygon.buffer(-veh.working_width_m / 2 + 1e-6)
    for r in p.robots:
        dt = np.diff(r.t)
        assert (dt > 0).all()
        assert np.abs(r.curvature).max() <= c_max + 1e-9
        assert 0 <= r.speed.min() and r.speed.max() <= veh.max_speed_m_s + 1e-9
        steer = np.degrees(np.arctan(veh.wheelbase_m * r.curvature))
        assert (np.abs(np.diff(steer)) <= veh.max_steer_rate_deg_s * dt * (1 + 1e-6) + 1e-9).all()
        assert (np.abs(np.diff(r.speed)) <= veh.max_accel_m_s2 * dt * (1 + 1e-6) + 1e-9).all()
        assert shapely.contains_xy(inner, r.x, r.y).all()


def turn_runs(traj):
    """(first, last) sample of every U-turn: the turn's samples and the one where the next pass starts."""
    turn = traj.segment == TURN
    starts = np.flatnonzero(turn & ~np.r_[False, turn[:-1]])
    ends = np.flatnonzero(turn & ~np.r_[turn[1:], False]) + 1
    return list(zip(starts.tolist(), ends.tolist()))


@pytest.fixture(scope="module")
def paper_plans():
    return {f: (plan(load_field(f), shipped_fleet(fl)), plan(load_field(f), realigned(shipped_fleet(fl))))
            for f, fl in PAPER}


@pytest.mark.parametrize("fid", [f for f, _ in PAPER])
def test_paper_fields_realigned_during_the_turns(paper_plans, fid):
    formation, p = paper_plans[fid]
    assert_within_own_limits(p)
    d = p.fleet.vehicle.working_width_m
    cov = coverage(p.field.polygon, list(p.robots), d)
    assert cov.field >= 0.98 and cov.overlap <= 0.05, cov
    assert cov.min_separation_m >= d - 1e-6, "robots d apart, centre to centre, at every instant"
    assert p.turn_counts["loop"] + p.turn_counts["flat"] + p.turn_counts["shifted"] == len(p.layout.turns)
    assert np.median(p.layout.depths) < np.median(formation.layout.depths)
    assert p.virtual.duration_s < formation.virtual.duration_s


@pytest.mark.parametrize("fid", ["F1", "F2", "F3", "F4"])
def test_realigning_shrinks_the_headland_for_four_and_eight_robots(paper_plans, fid):
    """The formation turns about the outer robot's wider circle; realigned, every robot takes its own
    tight turn: 11-17 m of headland come down to 3-4 m."""
    formation, p = paper_plans[fid]
    assert p.headland_m < 0.5 * formation.headland_m


def test_every_robot_drives_the_same_turn_shifted_and_the_line_reforms_mirrored(paper_plans):
    """During a turn every robot is the virtual robot shifted by a fixed vector (so neighbours stay d
    apart though their paths cross); on the next pass each is back side by side, on the other side
    of the centre line from where it was."""
    _, p = paper_plans["F3"]
    v = p.virtual
    left = lambda h: np.column_stack([-np.sin(h), np.cos(h)])  # noqa: E731
    for a, b in turn_runs(v)[:6]:
        for r, o in zip(p.robots, p.fleet.offsets_m):
            shift = np.column_stack([r.x[a:b + 1] - v.x[a:b + 1], r.y[a:b + 1] - v.y[a:b + 1]])
            assert np.abs(shift - shift[0]).max() < 1e-9
            side_before = float(shift[0] @ left(v.heading[a : a + 1])[0])
            side_after = float(shift[-1] @ left(v.heading[b : b + 1])[0])
            assert abs(abs(side_before) - abs(o)) < 1e-9 and side_after == pytest.approx(-side_before, abs=1e-9)
            np.testing.assert_allclose(r.curvature[a:b], v.curvature[a:b], atol=1e-12)


def test_a_rectangle_needs_only_the_robots_own_quarter_turn_of_headland():
    """8 robots of 1 m on a 300 m x 200 m rectangle, passes 8 m apart: each robot's flat turn starts with
    its own CC quarter turn, whose reach along the pass is the headland (counted from where the passes
    would end half a working width inside); in formation the outer robot's wider turn needs several
    times that."""
    field = metric_field(rectangle(300, 200, 0))
    fleet = make_fleet(8)
    p = plan(field, realigned(fleet))
    dyn = own_turn_dynamics(p.fleet, p.dynamics.turn_speed_m_s)
    reach = float(chain(cc_turn(-math.pi / 2, dyn.curvature_1_m, dyn.sharpness_1_m2), 0.0, 0.0, math.pi / 2)[-1][1])
    assert p.turn_counts["flat"] == len(p.layout.turns)
    assert reach - 0.01 <= p.headland_m <= reach + 0.05
    assert plan(field, fleet).headland_m > 2 * p.headland_m


def test_missions_carry_the_realigned_turns(paper_plans):
    _, p = paper_plans["F5"]
    for traj, rm in zip(p.robots, build_missions(p)):
        w = rm.waypoints
        assert shapely.hausdorff_distance(LineString(w.xy), LineString(traj.xy()), densify=0.05) \
            <= p.fleet.plan.waypoint_tolerance_m + 1e-6


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(poly=near_convex(), n=st.integers(2, 8))
def test_random_fields_realigned_keep_limits_room_and_separation(poly, n):
    if not poly.is_valid or poly.area < 8000 or poly.geom_type != "Polygon":
        return
    field = metric_field(poly)
    p = plan(field, realigned(make_fleet(n)))
    assert_within_own_limits(p)
    assert min_separation(list(p.robots)) >= 1.0 - 1e-6
    cov = coverage(p.field.polygon, list(p.robots), 1.0)
    assert cov.overlap <= 0.05 and cov.field >= 0.92, cov


# --- the line broken up: realigned before the turn (Fig. 6b) and independent turns (Fig. 6c) ---------

OWN = ("independent", "realign-before")


@pytest.fixture(scope="module")
def own_plans():
    return {(f, m): plan(load_field(f), shipped_fleet(fl).with_plan(maneuver=m)) for f, fl in PAPER for m in OWN}


def assert_side_by_side_after_every_turn(p):
    """When the fleet sets off on the next pass, every robot is at its place in the line: its offset to
    the left of the virtual robot's heading, the line's order kept."""
    v = p.virtual
    for _, b in turn_runs(v):
        t = v.t[b]
        for r, o in zip(p.robots, p.fleet.offsets_m):
            x, y = np.interp(t, r.t, r.x), np.interp(t, r.t, r.y)
            assert math.hypot(x - (v.x[b] - o * math.sin(v.heading[b])), y - (v.y[b] + o * math.cos(v.heading[b]))) < 1e-6


@pytest.mark.parametrize("fid", [f for f, _ in PAPER])
@pytest.mark.parametrize("maneuver", OWN)
def test_paper_fields_with_the_line_broken_up_in_the_turns(own_plans, paper_plans, fid, maneuver):
    """Every robot within its own limits and half a working width inside on every sample, the field
    covered, the robots never closer than the safety distance (the working width) at any instant, and
    side by side again, in their order, on every next pass."""
    p = own_plans[(fid, maneuver)]
    assert_within_own_limits(p)
    d = p.fleet.vehicle.working_width_m
    cov = coverage(p.field.polygon, list(p.robots), d)
    assert cov.field >= 0.98 and cov.overlap <= 0.05, cov
    assert p.fleet.safety_m == d
    assert separation(p.robots).min_m >= d - 0.01
    assert_side_by_side_after_every_turn(p)
    assert len(p.turn_timings) == sum(leg.kind == "turn" for leg in p.legs) > 0


@pytest.mark.parametrize("fid", ["F1", "F2", "F3", "F4"])
@pytest.mark.parametrize("maneuver", OWN)
def test_broken_up_turns_need_less_headland_than_formation_for_four_and_eight_robots(own_plans, paper_plans, fid,
                                                                                     maneuver):
    formation, _ = paper_plans[fid]
    assert own_plans[(fid, maneuver)].headland_m < formation.headland_m


def test_independent_robots_wait_where_their_turns_cross_and_the_plan_says_how_long(own_plans):
    """F1, 4 robots turning on their own: the inner robot's loop crosses the outer robots' flat turns,
    so some start later; a robot with a delay stands at its pass end until then, and the fleet sets
    off when the last one is at its next pass start."""
    p = own_plans[("F1", "independent")]
    waited = [t for t in p.turn_timings if max(t.delays_s) > 0]
    assert waited
    timing = waited[0]
    k = int(np.argmax(timing.delays_s))
    r = p.robots[k]
    during = (r.t >= timing.t_s - 1e-9) & (r.t <= timing.t_s + timing.delays_s[k] + 1e-9)
    assert during.sum() >= 2
    assert np.ptp(r.x[during]) < 1e-9 and np.ptp(r.y[during]) < 1e-9
    assert max(waiting_s(r) for r in p.robots) > 0


def test_realigned_before_the_turn_the_robots_take_one_tight_turn_one_behind_another(own_plans):
    """Fig. 6b: beyond the pass ends every robot changes lane onto the fleet's centre line; they share
    the same U-turn (at least the half turn at their own curvature limit), at different times."""
    p = own_plans[("F3", "realign-before")]
    a, b = turn_runs(p.virtual)[3]
    t0, t1 = p.virtual.t[a], p.virtual.t[b]
    paths = []
    for r in p.robots:
        sel = (r.t >= t0) & (r.t <= t1)
        paths.append(LineString(np.column_stack([r.x[sel], r.y[sel]])))
    half_turn = math.pi / own_turn_dynamics(p.fleet, p.dynamics.turn_speed_m_s).curvature_1_m
    core = paths[0]
    for other in paths[1:]:
        assert core.buffer(0.01).intersection(other).length >= half_turn


def test_missions_carry_the_independent_turns(own_plans):
    p = own_plans[("F5", "independent")]
    for traj, rm in zip(p.robots, build_missions(p)):
        w = rm.waypoints
        assert shapely.hausdorff_distance(LineString(w.xy), LineString(traj.xy()), densify=0.05) \
            <= p.fleet.plan.waypoint_tolerance_m + 1e-6


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(poly=near_convex(), n=st.integers(2, 8), maneuver=st.sampled_from(OWN))
def test_random_fields_with_the_line_broken_up_keep_limits_room_separation_and_order(poly, n, maneuver):
    if not poly.is_valid or poly.area < 8000 or poly.geom_type != "Polygon":
        return
    p = plan(metric_field(poly), make_fleet(n).with_plan(maneuver=maneuver))
    assert_within_own_limits(p)
    assert separation(p.robots).min_m >= 1.0 - 0.01
    assert_side_by_side_after_every_turn(p)
    cov = coverage(p.field.polygon, list(p.robots), 1.0)
    assert cov.overlap <= 0.05 and cov.field >= 0.92, cov


def test_crossing_paths_are_timed_apart_and_a_path_through_a_waiting_robot_is_refused():
    """Two robots on crossing straights: one waits until the other has passed, and they never come
    closer than the safety distance; a path that runs over where another robot stands is refused."""
    from missionkit.planner.clothoid import Piece
    from missionkit.planner.sampling import Leg, route_trajectory
    go = lambda x, y, h, length: route_trajectory([Leg("turn", (x, y, h), (Piece(0.0, 0.0, length),))],  # noqa: E731
                                                  1.0, 1.0, 1.0, halt=("turn",))
    a, b = go(0.0, 0.0, 0.0, 20.0), go(10.0, -10.0, math.pi / 2, 20.0)
    plan_ = schedule([a, b], 2.0)
    assert plan_ is not None and min(plan_.delays_s) == 0 and max(plan_.delays_s) > 0
    ta, tb = plan_.delays_s
    moved = [dataclasses.replace(a, t=a.t + ta), dataclasses.replace(b, t=b.t + tb)]
    assert separation(moved).min_m >= 2.0 - 0.01
    assert schedule([a, go(10.0, 1.0, -math.pi / 2, 2.0)], 2.0) is None


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 8), gap=st.floats(0.5, 6.0))
def test_every_pair_of_paths_that_comes_near_is_checked(seed, n, gap):
    """The timing checks every pair of paths that comes within the safety distance (it may check
    more: their robots then always pass)."""
    from missionkit.planner.timing import _near
    from missionkit.planner.trajectory import polyline
    rng = np.random.default_rng(seed)
    paths = []
    for k in range(n):
        h = np.cumsum(rng.normal(0.0, 0.4, 30)) + rng.uniform(0, 2 * math.pi)
        xy = rng.uniform(-40, 40, 2) + np.cumsum(np.column_stack([np.cos(h), np.sin(h)]), axis=0)
        paths.append(polyline(f"r{k}", xy, np.full(len(xy), TURN), 1.0))
    near = _near(paths, gap)
    assert not near.diagonal().any() and np.array_equal(near, near.T)
    for i in range(n):
        for j in range(i + 1, n):
            d = LineString(np.column_stack([paths[i].x, paths[i].y])).distance(
                LineString(np.column_stack([paths[j].x, paths[j].y])))
            if d < gap:
                assert near[i, j]


def test_paths_whose_boxes_overlap_but_that_stay_apart_are_driven_at_once():
    """Two L-shaped paths nested 5 m apart (their bounding boxes overlap): no robot waits."""
    from missionkit.planner.clothoid import Piece
    from missionkit.planner.sampling import Leg, route_trajectory
    go = lambda x, y, length: route_trajectory(  # noqa: E731
        [Leg("turn", (x, y, 0.0), (Piece(0.0, 0.0, length), *cc_turn(math.pi / 2, 0.5, 0.5), Piece(0.0, 0.0, length)))],
        1.0, 1.0, 1.0, halt=("turn",))
    plan_ = schedule([go(0.0, 0.0, 20.0), go(0.0, 5.0, 14.0)], 2.0)
    assert plan_ is not None and plan_.delays_s == (0.0, 0.0)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 6), seed=st.integers(0, 2**16), safety=st.floats(0.5, 4.0))
def test_robots_are_clear_when_every_robot_is_clear_of_the_others(n, seed, safety):
    """Robots on gridded paths (random walks, each its own length) started at random instants: one
    robot is clear of the others exactly when it is clear of each of them, checked as a pair on
    its own (whichever robot of the fleet finishes last), and the fleet is clear exactly when
    every robot is."""
    rng = np.random.default_rng(seed)
    steps = rng.integers(1, 30, n)
    walk = np.cumsum(rng.normal(0.0, 0.4, (2, n, int(steps.max()) + 1)), axis=2) + rng.uniform(-3, 3, (2, n, 1))
    xs, ys = walk[0], walk[1]
    for k in range(n):
        xs[k, steps[k] + 1:], ys[k, steps[k] + 1:] = xs[k, steps[k]], ys[k, steps[k]]
    for _ in range(5):
        starts = rng.integers(0, 40, n)
        each = []
        for r in range(n):
            pairs = [clear(xs[[r, j]], ys[[r, j]], steps[[r, j]], starts[[r, j]], safety) for j in range(n) if j != r]
            each.append(clear(xs, ys, steps, starts, safety, only=r))
            assert each[-1] == all(pairs)
        assert clear(xs, ys, steps, starts, safety) == all(each)


def test_a_turn_like_one_already_timed_keeps_its_start_times_only_where_they_stay_clear():
    """Start times of a turn already timed are kept for a turn whose paths take as long (one amount
    more for every robot), or its mirror image (robots in reverse order), when they keep the robots
    apart; a hint that would bring them too close is not taken, and the search times them apart."""
    from missionkit.planner.clothoid import Piece
    from missionkit.planner.sampling import Leg, route_trajectory
    from missionkit.planner.timing import GRID_S, Schedule
    go = lambda x, y, h, length: route_trajectory([Leg("turn", (x, y, h), (Piece(0.0, 0.0, length),))],  # noqa: E731
                                                  1.0, 1.0, 1.0, halt=("turn",))

    def apart(paths, timed):
        moved = [dataclasses.replace(p, t=p.t + tau) for p, tau in zip(paths, timed.delays_s)]
        return separation(moved).min_m

    a, b = go(0.0, 0.0, 0.0, 20.0), go(10.0, -10.0, math.pi / 2, 26.0)
    searched = schedule([a, b], 2.0)
    longer = [go(0.0, 0.0, 0.0, 23.0), go(10.0, -10.0, math.pi / 2, 29.0)]
    kept = schedule(longer, 2.0, (searched,))
    assert kept.delays_s == searched.delays_s and apart(longer, kept) >= 2.0 - 0.01
    mirrored = schedule([b, a], 2.0, (searched,))
    assert mirrored.delays_s == searched.delays_s[::-1] and apart([b, a], mirrored) >= 2.0 - 0.01
    together = Schedule((0.0, 0.0), searched.duration_s, searched.steps)
    assert apart([a, b], together) < 1.0
    assert schedule([a, b], 2.0, (together,)).delays_s == searched.delays_s
    late = Schedule((0.0, 4.0), searched.duration_s + 4.0, searched.steps)
    sooner = schedule([b, a], 2.0, (late,))
    wait = sooner.delays_s[0]
    assert sooner.delays_s[1] == 0.0 and 0 < wait < 4.0 and apart([b, a], sooner) >= 2.0 - 0.01
    early = Schedule((wait - 2 * GRID_S, 0.0), sooner.duration_s, sooner.steps)
    assert apart([b, a], early) < 2.0 - 0.01


def test_compare_figures_are_those_of_the_plans_and_auto_picks_the_soonest_done():
    """`compare` on F5 with paper-n3: each strategy's figures are measured on its own plan (time to the
    last robot done, deepest headland, coverage, closest approach) and `maneuver: auto` plans the
    strategy compare calls shortest."""
    field, fleet = load_field("F5"), shipped_fleet("paper-n3")
    figs, plans = compare(field, fleet)
    assert [f.maneuver for f in figs] == ["formation", "realign-during", "realign-before", "independent"]
    for f in figs:
        assert f.error is None
        p = plan(field, fleet.with_plan(maneuver=f.maneuver))
        assert f.total_s == pytest.approx(max(r.t[-1] for r in p.robots))
        assert f.headland_m == pytest.approx(p.headland_m)
        assert f.coverage_field == pytest.approx(coverage(field.polygon, list(p.robots), 1.0).field)
        assert f.min_separation_m == pytest.approx(separation(p.robots).min_m, abs=1e-4)
        assert f.turns == len(turn_runs(p.virtual))
        assert f.turn_s_median > 0 and f.headland_traffic_m_per_ha > 0
    auto = plan(field, fleet.with_plan(maneuver="auto"))
    assert auto.fleet.plan.maneuver == shortest(figs)
    assert max(r.t[-1] for r in auto.robots) == pytest.approx(min(f.total_s for f in figs))
    assert any("maneuver auto chose" in w for w in auto.warnings)


@pytest.mark.parametrize("maneuver", OWN)
def test_the_headland_fit_samples_each_robot_where_its_own_path_runs(own_plans, maneuver):
    """The fit's robot points (own paths planned once per turn shape and moved into place) are the
    samples of each robot's own path planned where the turn is, robot by robot, for the robots asked,
    at the fit's coarse spacing (where only those are sampled) and at its check spacing; the column
    that realign-before's robots all drive is sampled once, not once a robot."""
    from missionkit.planner.clothoid import sample_pieces
    from missionkit.planner.layout import _robot_points
    from missionkit.planner.plan import uturn_dynamics
    p = own_plans[("F3", maneuver)]
    own = uturn_dynamics(p.fleet, p.dynamics)[2]
    offsets = np.asarray(p.fleet.offsets_m)
    turns = p.layout.turns
    for ds, pick in itertools.product((1.0, 0.25), (np.array([0, len(offsets) - 1]), np.arange(len(offsets)),
                                                     np.array([2]), np.array([len(offsets) - 1, 1]))):
        px, py, owner = _robot_points(turns, offsets, ds, own=own, pick=pick)
        for j, turn in enumerate(turns):
            paths = own.paths(turn.start, turn.end, offsets)
            ref, shared = [], 0
            for k in pick:
                pose, pieces, common = paths[int(k)]
                smp = sample_pieces(list(pieces), chain(list(pieces), *pose), ds)
                ref.append(np.column_stack([smp["x"], smp["y"]]))
                if common is not None:
                    shared = int(np.count_nonzero((smp["piece"][:-1] >= common.first)
                                                  & (smp["piece"][:-1] < common.stop)))
            ref = np.vstack(ref)
            got = np.column_stack([px[owner == j], py[owner == j]])
            assert len(got) == len(ref) - (len(pick) - 1) * shared
            assert (maneuver == "realign-before") == (shared > 0)
            apart = np.hypot(got[:, None, 0] - ref[None, :, 0], got[:, None, 1] - ref[None, :, 1])
            assert apart.min(axis=0).max() < 1e-6
            assert apart.min(axis=1).max() < 1e-6


@pytest.mark.parametrize("maneuver", OWN)
def test_the_route_is_chosen_alike_when_the_coverage_is_worked_out_again(own_plans, maneuver, monkeypatch):
    """The coverage that chooses the route is worked out from the robots' parallel curves while
    their own paths are timed; where the timed robots did not work the same, it is worked out again
    from them, and the same route (the same trajectories) comes out."""
    import missionkit.planner.plan as planner
    p = own_plans[("F3", maneuver)]
    asked = []
    monkeypatch.setattr(planner, "same_work", lambda a, b: asked.append(len(a)) and False)
    again = plan(p.field, p.fleet)
    assert asked == [len(p.robots)]
    assert [r.name for r in again.robots] == [r.name for r in p.robots]
    for a, b in zip(again.robots, p.robots):
        assert np.array_equal(a.x, b.x) and np.array_equal(a.t, b.t) and np.array_equal(a.segment, b.segment)
    assert again.warnings == p.warnings


@pytest.mark.parametrize("maneuver", OWN)
def test_the_robots_clearance_is_their_parallel_curves_outside_the_turns_and_their_own_paths_in_them(
        own_plans, maneuver):
    """Robots on paths of their own in the U-turns are checked against the field in two parts (the
    first while their own paths are timed): their parallel curves outside the U-turns, and their
    samples in the U-turns (the virtual robot's re-timed trajectory has the same samples as the
    route it was timed from). Together these are every sample they drive: against rooms shrunk until
    they leave them, the two parts' worst equals the worst over their whole trajectories."""
    from missionkit.planner.formation import offset_trajectories
    from missionkit.planner.layout import clearance_violation
    turn = SEGMENT_KINDS.index("turn")
    for f, _ in PAPER:
        p = own_plans[(f, maneuver)]
        curves = offset_trajectories(p.virtual, tuple(r.name for r in p.robots), np.asarray(p.fleet.offsets_m))
        outside_turns = np.concatenate([np.column_stack([c.x, c.y])[c.segment != turn] for c in curves])
        got = {tuple(v) for v in np.column_stack([np.concatenate([r.x for r in p.robots]),
                                                  np.concatenate([r.y for r in p.robots])]).tolist()}
        assert {tuple(v) for v in outside_turns.tolist()} <= got
        seen = 0
        for shrink in (0.5, 2.0, 6.0):
            room = p.field.polygon.buffer(-p.fleet.vehicle.working_width_m / 2 - shrink)
            whole = max(clearance_violation(room, r.x, r.y) for r in p.robots)
            parts = max(max(clearance_violation(room, c.x[c.segment != turn], c.y[c.segment != turn]) for c in curves),
                        max(clearance_violation(room, r.x[r.segment == turn], r.y[r.segment == turn])
                            for r in p.robots))
            assert parts == whole
            seen += whole > 0
        assert seen
