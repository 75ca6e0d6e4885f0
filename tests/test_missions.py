"""Densified waypoints, speed items and capacity parts, checked against the planned curves."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from conftest import shipped_fleet
from missionkit.field import load_field
from missionkit.fleet import Vehicle
from missionkit.mission.densify import chord_budget, densify
from missionkit.mission.item import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_DO_SET_REVERSE, MAV_CMD_NAV_WAYPOINT
from missionkit.mission.items import SPEED_PERIOD_S, build_missions
from missionkit.planner.clothoid import Piece, chain, sample_pieces
from missionkit.planner.plan import plan
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

PAPER = [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"), ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")]


@pytest.fixture(scope="module")
def plans():
    return {f: plan(load_field(f), shipped_fleet(fl)) for f, fl in PAPER}


@pytest.fixture(scope="module")
def missions(plans):
    return {f: build_missions(p) for f, p in plans.items()}


def _traj(pieces, ds=0.05):
    poses = chain(pieces, 0.0, 0.0, 0.0)
    smp = sample_pieces(pieces, poses, ds)
    n = len(smp["x"])
    return Trajectory("t", smp["x"], smp["y"], smp["heading"], smp["curvature"], np.full(n, 2.0),
                      smp["s"] / 2.0, np.zeros(n, dtype=np.uint8))


def test_a_straight_pass_is_two_waypoints():
    w = densify(_traj([Piece(0.0, 0.0, 350.0)]), 0.1)
    assert w.count == 2 and w.lower_bound == 2


def test_circle_needs_the_known_number_of_chords():
    # R = 5 m, half a turn, tol 0.1: budget 2R·acos(1 - tol/R) = 2.0003 m per chord -> ceil(15.708 / 2.0003) = 8
    R, tol = 5.0, 0.1
    traj = _traj([Piece(1 / R, 0.0, math.pi * R)], ds=0.01)
    assert chord_budget(np.array([1 / R]), tol)[0] == pytest.approx(2 * R * math.acos(1 - tol / R))
    w = densify(traj, tol)
    assert w.lower_bound == 8 + 1
    assert w.count <= math.ceil(1.3 * w.lower_bound)
    line = LineString(w.xy)
    assert shapely.hausdorff_distance(line, LineString(traj.xy()), densify=0.01) <= tol + 1e-6
    # vertices pushed outward: every interior waypoint lies outside the circle
    r = np.hypot(w.xy[1:-1, 0], w.xy[1:-1, 1] - R)
    assert (r > R).all()


def test_polylines_stay_within_tolerance_of_the_planned_curves(plans, missions):
    for f, p in plans.items():
        tol = p.fleet.plan.waypoint_tolerance_m
        for traj, rm in zip(p.robots, missions[f]):
            w = rm.waypoints
            d = shapely.hausdorff_distance(LineString(w.xy), LineString(traj.xy()), densify=0.02)
            assert d <= tol + 1e-6, (f, traj.name, d)
            assert w.count <= 1.3 * w.lower_bound, (f, traj.name, w.count, w.lower_bound)
            legs = np.hypot(*np.diff(w.xy, axis=0).T)
            assert legs.min() > tol  # never legs shorter than the tolerance requires


def test_items_are_well_formed_and_rounded(plans, missions):
    p, robots = plans["F3"], missions["F3"]
    for rm, traj in zip(robots, p.robots):
        lon, lat = p.field.to_wgs84(rm.waypoints.xy[:, 0], rm.waypoints.xy[:, 1])
        navs = [i for m in rm.missions for i in m.items[1:] if i.command == MAV_CMD_NAV_WAYPOINT]
        # parts repeat their joining waypoint; drop the repeats to compare with the waypoints
        seen = []
        for m in rm.missions:
            part = [i for i in m.items[1:] if i.command == MAV_CMD_NAV_WAYPOINT]
            seen += part if not seen else part[1:]
        assert [i.x for i in seen] == list(np.round(np.asarray(lat) * 1e7).astype(int))
        assert [i.y for i in seen] == list(np.round(np.asarray(lon) * 1e7).astype(int))
        for m in rm.missions:
            assert m.items[0].seq == 0 and m.items[0].frame == 0 and m.items[0].current == 1
            assert [i.seq for i in m.items] == list(range(len(m.items)))
            assert m.items[1].command == MAV_CMD_DO_CHANGE_SPEED
            for i in m.items[1:]:
                if i.command == MAV_CMD_NAV_WAYPOINT:
                    assert i.frame == 3 and i.param1 == 0
                elif i.command == MAV_CMD_DO_SET_REVERSE:
                    assert i.frame == 2 and i.param1 in (0.0, 1.0)
                else:
                    assert (i.frame, i.param1, i.param3) == (2, 1.0, -1.0)
                    assert 0.05 <= i.param2 <= p.fleet.vehicle.max_speed_m_s and math.isfinite(i.param2)
        assert len(navs) >= rm.waypoints.count


def test_speed_items_follow_each_robots_own_speed(plans, missions):
    p, robots = plans["F3"], missions["F3"]
    accel = p.fleet.vehicle.max_accel_m_s2
    for rm, traj in zip(robots, p.robots):
        w = rm.waypoints
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w.xy, axis=0).T))])
        t = traj.t[w.sample]
        prev = rm.changes[0]
        assert prev.speed == pytest.approx(traj.speed[0], abs=0.05)
        for c in rm.changes[1:]:
            assert c.speed == pytest.approx(traj.speed[w.sample[c.target]], abs=0.05)  # the plan's speed there
            assert c.host < c.target
            assert t[c.host] - t[prev.host] >= SPEED_PERIOD_S - 1e-9 or prev.host < 0
            prev = c
    # the outer robot of a turn is faster than the inner one
    outer = max(max(c.speed for c in rm.changes) for rm in robots)
    assert outer > 3.0 and min(min(c.speed for c in rm.changes) for rm in robots) < 1.0


def test_slowdown_for_a_turn_is_hosted_a_ramp_ahead():
    base = shipped_fleet("paper-n4")
    fleet = base.__class__(Vehicle(**{**base.vehicle.__dict__, "max_lateral_accel_m_s2": 0.5}), base.plan,
                           base.robots, None, "<test>")
    p = plan(load_field("F5"), fleet)
    rm = build_missions(p)[1]
    traj = p.robots[1]
    w = rm.waypoints
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w.xy, axis=0).T))])
    turn_start = np.flatnonzero(np.abs(traj.curvature[w.sample]) > 0)[0]
    vt = p.dynamics.turn_speed_m_s
    slow = [c for c in rm.changes[1:] if c.target <= turn_start + 2 and c.speed < 2.0 - 0.05]
    assert slow, "a slowdown before the first turn"
    c = slow[0]
    ramp = (2.0**2 - c.speed**2) / (2 * fleet.vehicle.max_accel_m_s2)
    assert s[c.target] - s[c.host] >= ramp - 1e-6
    assert 1.0 < s[turn_start] - s[c.host] < 10.0  # a few metres before the turn
    assert vt < 2.0


def test_capacity_parts_fit_join_and_never_split_a_curve(plans):
    p = plans["F1"]
    robots = build_missions(p, max_items=120)
    for rm, traj in zip(robots, p.robots):
        assert len(rm.missions) > 3
        for k, m in enumerate(rm.missions):
            assert len(m.items) <= 120 and m.parts == len(rm.missions) and m.part == k + 1
            assert m.stem == f"{rm.robot}-{k + 1}"
        for a, b in zip(rm.missions, rm.missions[1:]):
            last_nav = [i for i in a.items if i.command == MAV_CMD_NAV_WAYPOINT][-1]
            first_nav = b.items[2]
            assert (first_nav.x, first_nav.y) == (last_nav.x, last_nav.y) == (b.items[0].x, b.items[0].y)
            cut = a.meta["last_waypoint"]
            before = traj.curvature[rm.waypoints.sample[cut - 1] : rm.waypoints.sample[cut] + 1]
            after = traj.curvature[rm.waypoints.sample[cut] : rm.waypoints.sample[cut + 1] + 1]
            assert (before == 0).all() or (after == 0).all(), "a part boundary inside a curve"
            # the part opens at the speed the robot was commanded at the cut
            commanded = [c.speed for c in rm.changes if c.host < cut][-1]
            assert b.items[1].param2 == pytest.approx(commanded)
    one = build_missions(p)
    assert all(len(rm.missions) == 1 or max(len(m.items) for m in rm.missions) <= p.fleet.plan.max_mission_items for rm in one)


def test_fishtail_cusps_carry_set_reverse_and_no_crawl(plans, missions):
    """Every cusp of a robot's plan is a waypoint followed by DO_SET_REVERSE giving the direction of the leg
    after it; walking the items, the direction Rover holds on each leg is the plan's, every part starts
    forward, and no speed below half the turn speed is commanded at a cusp (Rover stops there by itself)."""
    seen = 0
    for f, p in plans.items():
        for rm, traj in zip(missions[f], p.robots):
            cusps = set(traj.cusps.tolist())
            seen += len(cusps)
            sample = rm.waypoints.sample
            assert cusps <= set(sample.tolist())
            for m in rm.missions:
                a = m.meta["first_waypoint"]
                backwards, w = False, a - 1
                for it in m.items[1:]:
                    if it.command == MAV_CMD_NAV_WAYPOINT:
                        w += 1
                        if w > a:
                            assert traj.backwards[sample[w - 1]] == backwards, (f, rm.robot, w)
                    elif it.command == MAV_CMD_DO_SET_REVERSE:
                        assert int(sample[w]) in cusps
                        backwards = it.param1 == 1.0
                        assert backwards == traj.backwards[sample[w]]
                assert not traj.backwards[sample[a]]
            reverses = sum(it.command == MAV_CMD_DO_SET_REVERSE for m in rm.missions for it in m.items)
            assert reverses == len(cusps)
            slow = [c.speed for c in rm.changes if int(sample[c.target]) in cusps]
            assert all(v >= 0.5 * min(traj.speed.max(), 1.0) for v in slow), slow
    assert seen > 0
