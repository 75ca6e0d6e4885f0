"""U-turn strategies: the fleet realigned during its turns (Fig. 6a), against formation."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from conftest import MONTOLDRE_L93, metric_field, rectangle, shipped_fleet
from missionkit.field import load_field
from missionkit.mission.items import build_missions
from missionkit.planner.clothoid import cc_turn, chain
from missionkit.planner.coverage import coverage, min_separation
from missionkit.planner.formation import own_turn_dynamics
from missionkit.planner.plan import plan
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
