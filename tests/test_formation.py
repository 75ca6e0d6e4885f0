"""Formation keeping over whole plans: every robot within its limits on every sample, inside the
field with half a working width to spare, and synchronised with the fleet (eq. 10, 13, 20)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPoint, Point, Polygon, box
import shapely.affinity

from conftest import MONTOLDRE_L93, lonlat_of, metric_field, shipped_fleet
from missionkit.errors import InputError
from missionkit.field import load_field
from missionkit.fleet import Robot, Vehicle
from missionkit.planner.formation import turn_dynamics
from missionkit.planner.coverage import coverage
from missionkit.planner.plan import RAMP_DS_M, plan
from missionkit.constraints import virtual_robot


def make_fleet(n, d=1.0, cap=None, speed=2.0, turn="auto", headland=None, accel=1.0, lateral=None):
    base = shipped_fleet("paper-n4")
    vehicle = Vehicle(**{**base.vehicle.__dict__, "working_width_m": d, "max_accel_m_s2": accel,
                         "max_lateral_accel_m_s2": lateral})
    robots = [Robot(f"r{i}", i, f"udp:127.0.0.1:{14550 + i}") for i in range(1, n + 1)]
    fleet = base.with_robots(robots).with_plan(max_steer_deg=cap, speed_m_s=speed, turn=turn, headland_m=headland)
    return fleet.__class__(vehicle, fleet.plan, fleet.robots, None, "<test>")


def assert_admissible(p):
    """Item 4 of the issue on every sample of every robot, plus the inside-the-field guarantee."""
    veh = p.fleet.vehicle
    c_max = math.tan(math.radians(veh.max_steer_deg)) / veh.wheelbase_m
    omega = veh.max_steer_rate_deg_s
    inner = p.field.polygon.buffer(-veh.working_width_m / 2 + 1e-6)
    g = p.dynamics.sharpness_1_m2
    for r in p.robots:
        assert np.abs(r.curvature).max() <= c_max + 1e-9
        assert r.speed.max() <= veh.max_speed_m_s + 1e-9
        assert r.speed.min() >= 0
        dt = np.diff(r.t)
        steer = np.degrees(np.arctan(veh.wheelbase_m * r.curvature))
        assert (np.abs(np.diff(steer)) <= omega * dt * (1 + 1e-6) + 1e-9).all()
        assert (np.abs(np.diff(r.speed)) <= veh.max_accel_m_s2 * dt * (1 + 1e-6) + 1e-9).all()
        assert shapely.contains_xy(inner, r.x, r.y).all()
    v = p.virtual
    ds = np.hypot(np.diff(v.x), np.diff(v.y))
    assert (np.abs(np.diff(v.curvature)) <= g * ds * (1 + 1e-4) + 1e-9).all(), "curvature jumps (ds is the chord)"
    assert np.all(np.diff(v.t) > 0)


@pytest.mark.parametrize("fid, fleet", [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"),
                                        ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")])
def test_paper_setups_plan_and_are_admissible(fid, fleet):
    p = plan(load_field(fid), shipped_fleet(fleet))
    assert_admissible(p)
    assert len(p.layout.turns) == p.passes.count - 1
    assert p.headland_auto and p.headland_m > 0


def test_inner_robot_would_outsteer_with_the_papers_g():
    """n = 8 at 12°: along eq. 20's clothoid the inner robot steers ~5.3x faster than the virtual one."""
    fleet = shipped_fleet("paper-n8")
    vr = virtual_robot(fleet)
    L, c, o = 1.2, vr.curvature_max_1_m, 3.5
    ci = c / (1 - o * c)
    factor = 1 / ((1 + (L * ci) ** 2) * (1 - o * c) ** 2)
    assert 5.0 < factor < 5.6
    dyn = turn_dynamics(vr, fleet)
    paper_rate = math.degrees(L * dyn.sharpness_eq20_at_turn_speed_1_m2 * dyn.turn_speed_m_s * factor)
    assert paper_rate > 4 * 45
    p = plan(load_field("F3"), fleet)
    peak = max(ch.max_steer_rate_deg_s for ch in p.checks)
    assert peak <= 45 * (1 + 1e-6)
    assert peak > 40, "the sharpness used leaves no steering rate on the table"
    assert dyn.sharpness_1_m2 < dyn.sharpness_paper_1_m2


def test_outer_robot_speed_and_inner_robot_speed_in_a_turn():
    p = plan(load_field("F3"), shipped_fleet("paper-n8"))
    k = np.argmax(np.abs(p.virtual.curvature))
    c, v = p.virtual.curvature[k], p.virtual.speed[k]
    for r, o in zip(p.robots, p.fleet.offsets_m):
        assert r.speed[k] == pytest.approx(v * (1 - o * c))
        assert r.curvature[k] == pytest.approx(c / (1 - o * c))


def test_slowing_for_a_turn_starts_before_it():
    """With a lateral-acceleration limit the turn is slower than cruise: the ramp down at
    max_accel ends where the turn begins, and every robot keeps within its limits."""
    fleet = make_fleet(4, speed=2.0, cap=18, lateral=0.5)
    p = plan(load_field("F5"), fleet)
    assert_admissible(p)
    v = p.virtual
    vt = p.dynamics.turn_speed_m_s
    c = p.dynamics.curvature_1_m
    assert vt == pytest.approx(math.sqrt(0.5 / (c * (1 + 1.5 * c))))
    for r in p.robots:
        assert (r.speed**2 * np.abs(r.curvature)).max() <= 0.5 * (1 + 1e-6)
    s = np.concatenate([[0], np.cumsum(np.hypot(np.diff(v.x), np.diff(v.y)))])
    curved = np.flatnonzero(v.curvature != 0)
    first = curved[0]
    slowing = np.flatnonzero((v.speed < 2.0 - 1e-9) & (np.arange(len(v.x)) < first))
    assert len(slowing) and (v.curvature[slowing] == 0).all()  # the ramp lies on the straight before
    ramp = (2.0**2 - vt**2) / (2 * 1.0)
    assert s[first] - s[slowing[0]] == pytest.approx(ramp, abs=RAMP_DS_M + 1e-6)
    assert v.speed[first] == pytest.approx(vt)


def test_fixed_headland_too_small_is_refused():
    with pytest.raises(InputError, match="headland"):
        plan(load_field("F3"), shipped_fleet("paper-n8").with_plan(headland_m=1.0))


def test_auto_headland_is_the_smallest_that_fits():
    p = plan(load_field("F4"), shipped_fleet("paper-n8"))
    from missionkit.planner.layout import turn_slacks, turns_for

    inner = p.field.polygon.buffer(-0.5)
    offs = np.array([-3.5, 0.0, 3.5])
    shallower = turns_for(p.passes, p.layout.order, np.maximum(p.layout.depths - 0.1, 0), p.dynamics, "auto")
    slack = turn_slacks(inner, shallower, offs)
    deep = p.layout.depths > 0.1
    assert (slack[deep] < 0).mean() > 0.9, "10 cm less headland puts (almost) every turn outside"


@pytest.mark.parametrize("turn", ["loop", "shifted"])
def test_forced_turn_kinds(turn):
    p = plan(load_field("F4"), shipped_fleet("paper-n8").with_plan(turn=turn))
    assert_admissible(p)
    counts = p.turn_counts
    assert counts[turn] == sum(counts.values()) if turn == "loop" else counts["shifted"] > counts["loop"]


def test_flat_turns_for_passes_wider_than_the_turn():
    fleet = make_fleet(2, d=6.0)  # R = L(1/tan 30° + Δ/2L) = 5.1 m: passes 12 m apart clear a half turn
    p = plan(load_field("F1"), fleet.with_plan(turn="flat"))
    assert_admissible(p)
    assert p.turn_counts["flat"] == len(p.layout.turns)


def test_an_unknown_maneuver_is_refused_not_ignored():
    with pytest.raises(InputError, match="'zigzag' is not a U-turn strategy"):
        plan(load_field("F1"), shipped_fleet("paper-n4").with_plan(maneuver="zigzag"))


# What the random-field tests require of every drawn field: small fields for wide fleets lose their
# acute tips and the slivers between rings and passes (README: how much it works).
NEAR_CONVEX_MIN_COVER = 0.92
CONCAVE_MIN_COVER = 0.95


@st.composite
def near_convex(draw):
    k = draw(st.integers(4, 10))
    r = draw(st.floats(90, 250))
    angles = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=k, max_size=k, unique=True))))
    radii = np.array(draw(st.lists(st.floats(0.75, 1.0), min_size=k, max_size=k))) * r
    x0, y0 = MONTOLDRE_L93
    pts = np.column_stack([x0 + radii * np.cos(angles), y0 + radii * np.sin(angles)])
    poly = MultiPoint(pts).convex_hull if draw(st.booleans()) else Polygon(pts)
    return poly


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(poly=near_convex(), n=st.integers(1, 10), cap=st.sampled_from([None, 12.0, 18.0]))
def test_random_fields_and_fleets_are_planned_whole_and_admissible(poly, n, cap):
    if not poly.is_valid or poly.area < 8000 or poly.geom_type != "Polygon":
        return
    if not lonlat_of(poly).is_valid:
        with pytest.raises(InputError, match="invalid polygon"):
            metric_field(poly)  # a near-degenerate outline that the lon/lat round trip made self-intersect
        return
    p = plan(metric_field(poly), make_fleet(n, cap=cap))  # one robot of 1 m always fits: never refused
    assert_admissible(p)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.overlap <= 0.05, (cov, p.warnings)
    assert cov.field >= NEAR_CONVEX_MIN_COVER, (cov, p.warnings)


# Outlines the random-field test drew whose passes are too short for the turns at their ends: once
# refused, then worked in headland rounds, with a warning that says so. The second steps along its
# passes: cut there, both of its cells have passes (88 % worked, against 82 % in rounds).
_TOO_SHORT_FOR_TURNS = [
    ([(733085.0551281554, 6581866.518351802), (733227.2400564144, 6581822.074927765),
      (733297.9427800411, 6581859.139207661), (733376.1524168696, 6582000.0)], 4, 12.0, "rounds"),
    ([(733399.584544894, 6582000.0), (733399.5865407595, 6582000.0), (733349.5028321662, 6582007.4813771285),
      (733345.7162223306, 6582079.60513507), (733207.9789624832, 6582171.040298544),
      (733123.26189061, 6582147.691846254), (733111.8408013781, 6582144.604148844),
      (733379.7450797957, 6581957.210926634)], 8, None, "steps"),
]


@pytest.mark.parametrize("outline, n, cap, how", _TOO_SHORT_FOR_TURNS)
def test_fields_too_short_for_the_turns_are_worked(outline, n, cap, how):
    poly = Polygon(outline)
    assert poly.is_valid and poly.area > 8000 and lonlat_of(poly).is_valid
    p = plan(metric_field(poly), make_fleet(n, cap=cap))
    assert_admissible(p)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.overlap <= 0.05
    if how == "rounds":
        assert any("too short for the turns" in w and "headland rounds instead" in w for w in p.warnings)
        assert p.layout is None and p.headland_rounds > 1
        assert cov.field > 0.65
    else:
        assert any("too short for the turns" in w for w in p.warnings), "the one-cell way's refusal is named"
        assert any("where its boundary steps" in w for w in p.warnings)
        assert len(p.cells) == 2 and all(c.layout is not None for c in p.cells)
        assert cov.field > 0.85


def test_a_sawtooth_edge_is_not_refused_for_a_ring_bulging_between_its_check_samples():
    """An outline the random-field test drew, with a sawtooth on one side: a headland ring checked every
    0.25 m bulged 0.03 mm past half a working width between two samples, and the field was refused."""
    poly = Polygon([(733365.015625, 6582000), (733378.9781498587, 6582002.796761196),
                    (733364.9350575213, 6582005.15589901), (733378.6505044153, 6582011.180217894),
                    (733342.8884624742, 6582027.110029473), (733125.509716258, 6582162.764239402),
                    (733022.7913431085, 6582025.260481442), (733365.1567906343, 6581951.938351376)])
    p = plan(metric_field(poly), make_fleet(6))
    assert_admissible(p)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.field > 0.9 and cov.overlap <= 0.05, cov


@st.composite
def concave_or_holed(draw):
    """A rotated rectangle with a notch cut from one side (an L or a U) or with an obstacle inside."""
    w, h = draw(st.floats(120, 240)), draw(st.floats(120, 240))
    outline = box(0, 0, w, h)
    kind = draw(st.sampled_from(["L", "U", "hole"]))
    if kind == "L":
        cut = box(draw(st.floats(0.35, 0.65)) * w, draw(st.floats(0.35, 0.65)) * h, w + 1, h + 1)
    elif kind == "U":
        x1 = draw(st.floats(0.3, 0.45)) * w
        cut = box(x1, draw(st.floats(0.3, 0.6)) * h, x1 + draw(st.floats(0.2, 0.4)) * w, h + 1)
    else:
        r = draw(st.floats(3, 12))
        cut = Point(draw(st.floats(r + 25, w - r - 25)), draw(st.floats(r + 25, h - r - 25))).buffer(r)
    shape = shapely.affinity.rotate(outline.difference(cut), draw(st.floats(0, 180)), origin=(0, 0))
    return kind, shapely.affinity.translate(shape, *MONTOLDRE_L93)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(shape=concave_or_holed(), n=st.sampled_from([3, 4, 8]))
def test_concave_and_holed_fields_are_planned_whole_and_admissible(shape, n):
    kind, poly = shape
    p = plan(metric_field(poly), make_fleet(n))
    assert_admissible(p)
    if kind == "hole":
        grown = Polygon(p.field.polygon.interiors[0]).buffer(0.5 - 1e-3)
        assert not any(shapely.contains_xy(grown, r.x, r.y).any() for r in p.robots)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.overlap <= 0.05, (cov, p.warnings)
    assert cov.field >= CONCAVE_MIN_COVER, (cov, p.warnings)


@pytest.mark.parametrize("n", [3, 4, 8])
def test_an_l_shaped_field_is_worked_whole(n):
    """200 m × 160 m with a 100 m × 80 m corner cut out: passes, turns and rounds work ≥ 98 % of it,
    ≤ 5 % twice, every robot inside and within its limits."""
    poly = shapely.affinity.translate(box(0, 0, 200, 160).difference(box(100, 80, 201, 161)), *MONTOLDRE_L93)
    p = plan(metric_field(poly), make_fleet(n))
    assert_admissible(p)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.field >= 0.98 and cov.overlap <= 0.05, (cov, p.warnings)


@pytest.mark.parametrize("n", [3, 4, 8])
def test_a_u_shaped_field_with_arms_along_the_passes_is_worked_whole(n):
    """200 m × 240 m with a 60 m × 140 m slot between its arms: the passes run along the arms, and the
    field is cut along them at the slot's sides where one cell falls short, so that no U-turn between
    a pass beside the slot and one ending at its bottom cuts the longer pass short (8 robots: 88.7 %
    worked as one cell; 3 and 4 robots reach 98 % as one cell)."""
    x0, y0 = MONTOLDRE_L93
    poly = box(x0, y0, x0 + 200, y0 + 240).difference(box(x0 + 70, y0 + 100, x0 + 130, y0 + 241))
    p = plan(metric_field(poly), make_fleet(n))
    assert_admissible(p)
    assert round(p.direction.grid_azimuth_deg) % 180 == 0
    if n == 8:
        assert len(p.cells) == 3, "its arms and the base between them"
        assert any("where its boundary steps" in w for w in p.warnings), p.warnings
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.field >= 0.98 and cov.overlap <= 0.05, (cov, p.warnings)


@pytest.mark.parametrize("n", [3, 4, 8])
def test_a_field_with_an_obstacle_in_the_middle_is_worked_whole(n):
    """100 m × 300 m around a pond 20 m across at its centre: ≥ 98 % worked, ≤ 5 % twice, every
    robot half a working width off the pond and the boundary, within its limits."""
    x0, y0 = MONTOLDRE_L93
    pond = Point(x0 + 50, y0 + 150).buffer(10)
    p = plan(metric_field(box(x0, y0, x0 + 100, y0 + 300).difference(pond)), make_fleet(n))
    assert_admissible(p)
    assert len(p.cells) > 1
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.field >= 0.98 and cov.overlap <= 0.05, (cov, p.warnings)


def test_a_spike_beside_a_notch_keeps_the_outer_round_on_the_boundary():
    """A 5.8 ha field whose outline has a notch and a spike side by side: the outer round cannot
    follow the spike and drops it, which takes it a little deeper than a round may reach; the round
    is given that reach rather than shrunk inward, which only took it deeper until it was given up
    (the boundary strip left unworked: 85 % covered)."""
    x0, y0 = MONTOLDRE_L93
    outline = [(192.2, 56.2), (169.1, 53.5), (177.6, 62.6), (-48.6, 212.4), (-158.8, 142.9), (-176.8, 114.6),
               (-185.1, -17.9), (191.5, -1.0)]
    fleet = shipped_fleet("paper-n8").with_plan(corners="curve")  # the rings' fit, without fishtails
    p = plan(metric_field(Polygon([(x0 + x, y0 + y) for x, y in outline])), fleet)
    assert_admissible(p)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.field >= 0.95 and cov.overlap <= 0.03, (cov, p.warnings)


def test_a_hooked_corner_is_cut_off_and_the_long_edge_kept_on_its_line():
    """A 1.1 ha field whose east corner is a hook (a spike beside a kink): the rounds cannot turn
    round the hook, and cutting it off where the two long edges meet keeps both on their lines;
    a chord across the corner would tilt the long edge and leave a wedge beside it unworked."""
    x0, y0 = MONTOLDRE_L93
    outline = [(72.6, 0.9), (61.3, 58.5), (30.9, 82.6), (15.7, 73.8), (-57.6, 62.8), (16.3, -68.9), (79.6, -4.6)]
    fleet = shipped_fleet("paper-n4").with_plan(corners="curve")  # the rings' fit, without fishtails
    p = plan(metric_field(Polygon([(x0 + x, y0 + y) for x, y in outline])), fleet)
    assert_admissible(p)
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    assert cov.field >= 0.98 and cov.overlap <= 0.01, (cov, p.warnings)
