"""Continuous-curvature paths: closed loops along a ring, turn-straight-turn links, lane changes.

Every path must start and end at curvature 0, keep |c| <= kappa and |dc/ds| <= sigma, and end
where it is asked to (rings: where they started).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box

from conftest import star_rings

from missionkit.planner.clothoid import Piece, cc_displacement, cc_turn, chain, line, sample_pieces
from missionkit.planner.path_planning import (
    RingInfeasible,
    allowed_violation,
    cc_turn_length,
    connect,
    connect_all,
    connect_all_to,
    connect_inside,
    lane_change,
    lane_change_forward,
    path_violation,
    ring_path,
    ring_path_longest_straight,
    simplified_ring,
)

KAPPA, SIGMA = 0.2, 0.05


def _samples(pieces, start, ds=0.05):
    pieces = list(pieces)
    return sample_pieces(pieces, chain(pieces, *start), ds)


def _assert_drivable(pieces, start, kappa, sigma):
    """Curvature 0 at both ends, continuous from piece to piece, within kappa and sigma."""
    pieces = list(pieces)
    assert abs(pieces[0].k0) < 1e-12 and abs(pieces[-1].k1) < 1e-9
    for a, b in zip(pieces, pieces[1:]):
        assert abs(a.k1 - b.k0) < 1e-9
    smp = _samples(pieces, start)
    c = smp["curvature"]
    assert np.abs(c).max() <= kappa * (1 + 1e-12)
    assert np.all(np.abs(np.diff(c)) <= sigma * np.diff(smp["s"]) * (1 + 1e-6) + 1e-15)


def _end(pieces, start):
    return chain(list(pieces), *start)[-1]


def _assert_closed(rp):
    end = _end(rp.pieces, rp.start)
    assert math.hypot(end[0] - rp.start[0], end[1] - rp.start[1]) < 1e-6
    assert abs(math.remainder(end[2] - rp.start[2], 2 * math.pi)) < 1e-9


def _corner_turns(rp):
    """Heading change of each corner: the runs of curved pieces between straights."""
    turns, run = [], 0.0
    for p in rp.pieces:
        if p.k0 == 0 and p.sigma == 0:
            if run:
                turns.append(run)
            run = 0.0
        else:
            run += p.turn
    if run:
        turns.append(run)
    return turns


def _quarter_turn_geometry(kappa, sigma):
    """For a CC quarter turn tangent to two perpendicular edges: how far before the corner it starts
    (its end lies (T, T) from its start) and how far its midpoint lies from the corner."""
    turn = cc_turn(math.pi / 2, kappa, sigma)
    tangent = float(chain(turn, 0.0, 0.0, 0.0)[-1, 0])
    half = [turn[0], Piece(turn[1].k0, 0.0, turn[1].length / 2)]
    mid = chain(half, 0.0, 0.0, 0.0)[-1]
    return tangent, math.hypot(mid[0] - tangent, mid[1])


def test_square_ring_is_four_quarter_turns_of_known_length():
    side = 60.0
    ring = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float)
    rp = ring_path(ring, Polygon(ring).buffer(0.01), KAPPA, SIGMA)
    assert rp.corner_kinds == ("turn",) * 4
    _assert_closed(rp)
    _assert_drivable(rp.pieces, rp.start, KAPPA, SIGMA)
    assert _corner_turns(rp) == pytest.approx([math.pi / 2] * 4, abs=1e-12)
    tangent, _ = _quarter_turn_geometry(KAPPA, SIGMA)
    quarter = sum(p.length for p in cc_turn(math.pi / 2, KAPPA, SIGMA))
    assert rp.length == pytest.approx(4 * (side - 2 * tangent) + 4 * quarter, abs=1e-9)
    middles = {(30.0, 0.0, 0.0), (60.0, 30.0, math.pi / 2), (30.0, 60.0, math.pi), (0.0, 30.0, -math.pi / 2)}
    assert any(np.allclose(rp.start, m, atol=1e-9) for m in middles)
    assert rp.max_violation_m == 0.0


def test_rectangle_loop_stays_within_the_corner_cut_of_the_ring():
    """Inside the rectangle, never deeper than the quarter turns' midpoints (on the bisectors), and
    no further from any corner than those midpoints."""
    ring = np.array([[0, 0], [80, 0], [80, 50], [0, 50]], dtype=float)
    rp = ring_path(ring, Polygon(ring), 0.25, 0.1)
    _, cut = _quarter_turn_geometry(0.25, 0.1)
    smp = _samples(rp.pieces, rp.start, 0.02)
    pts = shapely.points(smp["x"], smp["y"])
    outline = Polygon(ring)
    assert shapely.distance(outline, pts).max() < 1e-9
    assert shapely.distance(outline.exterior, pts).max() == pytest.approx(cut / math.sqrt(2), abs=1e-4)
    path = LineString(np.column_stack([smp["x"], smp["y"]]))
    assert shapely.hausdorff_distance(path, outline.exterior, densify=0.01) == pytest.approx(cut, abs=1e-3)


def test_clockwise_ring_turns_right_the_same_amounts():
    ring = np.array([[0, 0], [0, 40], [70, 40], [70, 0]], dtype=float)
    ccw = ring_path(ring[::-1], Polygon(ring).buffer(0.01), KAPPA, SIGMA)
    cw = ring_path(ring, Polygon(ring).buffer(0.01), KAPPA, SIGMA)
    _assert_closed(cw)
    assert _corner_turns(cw) == pytest.approx([-math.pi / 2] * 4, abs=1e-12)
    assert cw.length == pytest.approx(ccw.length, abs=1e-9)
    assert cw.max_violation_m == 0.0


@pytest.mark.parametrize("reverse", [False, True])
def test_reflex_corner_is_shifted_inside_and_passes_close(reverse):
    ring = np.array([[0, 0], [60, 0], [60, 30], [30, 30], [30, 60], [0, 60]], dtype=float)
    allowed = Polygon(ring).buffer(0.01)
    rp = ring_path(ring[::-1] if reverse else ring, allowed, KAPPA, SIGMA)
    _assert_closed(rp)
    _assert_drivable(rp.pieces, rp.start, KAPPA, SIGMA)
    assert sorted(rp.corner_kinds) == ["shifted"] + ["turn"] * 5
    assert rp.max_violation_m == 0.0
    smp = _samples(rp.pieces, rp.start, 0.01)
    assert allowed_violation(allowed)(smp["x"], smp["y"], smp["heading"]).max() < 1e-3
    gap = np.hypot(smp["x"] - 30, smp["y"] - 30).min()
    assert gap < 0.05
    shifted = rp.corners[rp.corner_kinds.index("shifted")]
    assert shifted[0] < 30 and shifted[1] < 30


def test_looped_reflex_corner_turns_the_other_way_round_and_closes(monkeypatch):
    """With no shift allowed, the reflex corner of an L is looped: 270° to the left instead of 90° to
    the right, through the corner twice, inside the L."""
    import missionkit.planner.path_planning.ring as ring_module

    ring = np.array([[0, 0], [60, 0], [60, 30], [30, 30], [30, 60], [0, 60]], dtype=float)
    allowed = Polygon(ring).buffer(0.01)
    shifted = ring_path(ring, allowed, KAPPA, SIGMA)
    monkeypatch.setattr(ring_module, "MAX_SHIFTS", 0)
    rp = ring_path(ring, allowed, KAPPA, SIGMA)
    assert sorted(rp.corner_kinds) == ["loop"] + ["turn"] * 5
    assert rp.corners[rp.corner_kinds.index("loop")] == pytest.approx((30.0, 30.0))
    _assert_closed(rp)
    _assert_drivable(rp.pieces, rp.start, KAPPA, SIGMA)
    assert sorted(_corner_turns(rp)) == pytest.approx([math.pi / 2] * 5 + [1.5 * math.pi], abs=1e-12)
    assert rp.max_violation_m == 0.0
    assert rp.length > shifted.length


def test_reflex_corner_with_room_outside_is_not_shifted():
    ring = np.array([[0, 0], [60, 0], [60, 30], [30, 30], [30, 60], [0, 60]], dtype=float)
    rp = ring_path(ring, Polygon(ring).buffer(5.0), KAPPA, SIGMA)
    assert rp.corner_kinds == ("turn",) * 6
    assert rp.max_violation_m == 0.0
    assert sorted(_corner_turns(rp)) == pytest.approx([-math.pi / 2] + [math.pi / 2] * 5, abs=1e-12)


def _kinked_rectangle(length, width, step, amplitude, seed):
    rng = np.random.default_rng(seed)
    sides = []
    for a, b in [((0, 0), (length, 0)), ((length, 0), (length, width)), ((length, width), (0, width)),
                 ((0, width), (0, 0))]:
        a, b = np.array(a, float), np.array(b, float)
        n = int((b - a).dot(b - a) ** 0.5 // step)
        t = np.arange(n) / n
        normal = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        pts = a + t[:, None] * (b - a)
        pts[1:] += rng.uniform(-amplitude, amplitude, (n - 1, 1)) * normal
        sides.append(pts)
    return np.vstack(sides)


def test_kinked_outline_merges_corners_and_stays_inside():
    ring = _kinked_rectangle(120, 60, 1.5, 0.3, seed=3)
    allowed = Polygon(ring).buffer(0.01)
    rp = ring_path(ring, allowed, 0.25, 0.08)
    _assert_closed(rp)
    _assert_drivable(rp.pieces, rp.start, 0.25, 0.08)
    assert len(rp.corner_kinds) < 0.8 * len(ring)
    assert "merged" in rp.corner_kinds
    assert rp.max_violation_m == 0.0
    smp = _samples(rp.pieces, rp.start, 0.02)
    assert allowed_violation(allowed)(smp["x"], smp["y"], smp["heading"]).max() < 1e-3
    assert sum(_corner_turns(rp)) == pytest.approx(2 * math.pi, abs=1e-9)


def test_simplified_ring_drops_the_kinks_and_stays_inside():
    ring = _kinked_rectangle(120, 60, 1.5, 0.3, seed=3)
    outline = Polygon(ring)
    rp = ring_path(ring, outline.buffer(0.01), 0.25, 0.08, simplify_m=0.35)
    _assert_closed(rp)
    _assert_drivable(rp.pieces, rp.start, 0.25, 0.08)
    kinked = ring_path(ring, outline.buffer(0.01), 0.25, 0.08)
    assert len(rp.corner_kinds) < len(kinked.corner_kinds) / 4
    assert rp.max_violation_m == 0.0
    simple = simplified_ring(ring, 0.35)
    assert outline.buffer(1e-9).contains(Polygon(simple))
    assert shapely.hausdorff_distance(Polygon(simple).exterior, outline.exterior) <= 2 * 0.35 + 0.35


@settings(max_examples=60, deadline=None)
@given(ring=star_rings(), kappa=st.floats(0.18, 0.32), sigma=st.floats(0.02, 0.2))
def test_ring_paths_are_closed_drivable_and_inside(ring, kappa, sigma):
    allowed = Polygon(ring).buffer(0.01)
    rp = ring_path(ring, allowed, kappa, sigma)
    _assert_closed(rp)
    _assert_drivable(rp.pieces, rp.start, kappa, sigma)
    assert rp.max_violation_m == 0.0
    smp = _samples(rp.pieces, rp.start, 0.25)
    assert shapely.contains_xy(allowed, smp["x"], smp["y"]).all()
    assert abs(sum(_corner_turns(rp)) - 2 * math.pi * (1 if Polygon(ring).exterior.is_ccw else -1)) < 1e-9 \
        or "loop" in rp.corner_kinds


def test_ring_too_small_to_turn_in_is_refused():
    ring = np.array([[0, 0], [3, 0], [1.5, 2.5]])
    with pytest.raises(RingInfeasible):
        ring_path(ring, Polygon(ring).buffer(0.01), KAPPA, SIGMA)


def test_longest_straight_joins_the_halves_around_the_start():
    ring = np.array([[0, 0], [80, 0], [80, 50], [0, 50]], dtype=float)
    rp = ring_path(ring, Polygon(ring).buffer(0.01), KAPPA, SIGMA)
    tangent, _ = _quarter_turn_geometry(KAPPA, SIGMA)
    assert rp.start == pytest.approx((40.0, 0.0, 0.0), abs=1e-9)
    straight = ring_path_longest_straight(rp)
    assert straight.length == pytest.approx(80 - 2 * tangent, abs=1e-9)
    assert straight.start == pytest.approx((tangent, 0.0, 0.0), abs=1e-9)
    assert straight.s_start == pytest.approx(rp.length - (40 - tangent), abs=1e-9)


def test_clearance_fn_replaces_the_allowed_area():
    ring = np.array([[0, 0], [60, 0], [60, 30], [30, 30], [30, 60], [0, 60]], dtype=float)
    inner = Polygon(ring).buffer(0.01)
    seen = []

    def clearance(x, y, heading):
        seen.append(len(x))
        return allowed_violation(inner)(x, y, heading)

    custom = ring_path(ring, box(-100, -100, 100, 100), KAPPA, SIGMA, clearance_fn=clearance)
    default = ring_path(ring, inner, KAPPA, SIGMA)
    assert seen and custom.corner_kinds == default.corner_kinds
    assert custom.length == pytest.approx(default.length, abs=1e-9)


def _lsl_goal(angle, straight, kappa, sigma):
    x1, y1 = cc_displacement(angle, kappa, sigma, 0.0)
    x2, y2 = cc_displacement(angle, kappa, sigma, angle)
    return (x1 + straight * math.cos(angle) + x2, y1 + straight * math.sin(angle) + y2, 2 * angle)


def test_lsl_of_known_turns_has_the_hand_computed_length():
    kappa, sigma, straight = 0.2, 0.1, 50.0
    goal = _lsl_goal(math.pi / 4, straight, kappa, sigma)
    path = connect((0.0, 0.0, 0.0), goal, kappa, sigma)
    turn = 2 * kappa / sigma + (math.pi / 4 - kappa**2 / sigma) / kappa
    assert sum(p.length for p in path) == pytest.approx(2 * turn + straight, abs=1e-9)
    assert connect_all((0.0, 0.0, 0.0), goal, kappa, sigma)[0][0] == "LSL"
    expected = cc_turn(math.pi / 4, kappa, sigma) + line(straight) + cc_turn(math.pi / 4, kappa, sigma)
    for got, want in zip(path, expected):
        assert (got.k0, got.sigma, got.length) == pytest.approx((want.k0, want.sigma, want.length), abs=1e-9)


@settings(max_examples=80, deadline=None)
@given(h0=st.floats(-math.pi, math.pi), h1=st.floats(-math.pi, math.pi), dist=st.floats(20, 150),
       bearing=st.floats(-math.pi, math.pi), kappa=st.floats(0.18, 0.32), sigma=st.floats(0.02, 0.2))
def test_connect_lands_on_the_goal_pose(h0, h1, dist, bearing, kappa, sigma):
    start = (3.0, -7.0, h0)
    goal = (3.0 + dist * math.cos(bearing), -7.0 + dist * math.sin(bearing), h1)
    path = connect(start, goal, kappa, sigma)
    assert path is not None
    end = _end(path, start)
    assert math.hypot(end[0] - goal[0], end[1] - goal[1]) < 1e-6
    assert abs(math.remainder(end[2] - goal[2], 2 * math.pi)) < 1e-9
    _assert_drivable(path, start, kappa, sigma)
    assert sum(p.length for p in path) >= dist - 1e-9
    lengths = [sum(p.length for p in ps) for _, ps in connect_all(start, goal, kappa, sigma)]
    assert lengths == sorted(lengths)


@settings(max_examples=40, deadline=None)
@given(h0=st.floats(-math.pi, math.pi), goals=st.lists(st.tuples(st.floats(0.5, 60.0), st.floats(-math.pi, math.pi),
                                                               st.floats(-math.pi, math.pi)), min_size=1, max_size=4),
       kappa=st.floats(0.1, 0.5), sigma=st.floats(0.02, 0.4))
def test_paths_to_many_goals_at_once_are_the_paths_to_each(h0, goals, kappa, sigma):
    """The transits to several goals, their roots found together, are bit for bit the paths found
    goal by goal (families, order and pieces), including goals that no path reaches."""
    start = (3.0, -7.0, h0)
    targets = [(3.0 + d * math.cos(b), -7.0 + d * math.sin(b), h1) for d, b, h1 in goals]
    together = connect_all_to(start, targets, kappa, sigma)
    assert together == [connect_all(start, g, kappa, sigma) for g in targets]
    assert any(together)


def test_connect_gives_none_when_no_turn_straight_turn_fits():
    assert connect((0.0, 0.0, 0.0), (1.375, -0.201, -0.359), 0.3, 0.2) is None


def test_connect_inside_skips_paths_that_leave():
    start, goal = (0.0, 0.0, 0.0), (0.0, 12.0, math.pi)
    paths = connect_all(start, goal, KAPPA, SIGMA)
    shortest, other = paths[0][1], paths[1][1]
    room = LineString(np.column_stack([_samples(other, start)["x"], _samples(other, start)["y"]])).buffer(0.5)
    assert path_violation(shortest, start, room) > 0
    got = connect_inside(start, goal, KAPPA, SIGMA, room)
    assert got is not None and path_violation(got, start, room) == 0.0
    assert sum(p.length for p in got) >= sum(p.length for p in shortest)
    assert connect_inside(start, goal, KAPPA, SIGMA, box(-1, -1, 1, 13)) is None


@pytest.mark.parametrize("offset", [0.3, -2.5, 6.0, -15.0, 40.0])
def test_lane_change_shifts_exactly_and_ends_parallel(offset):
    pieces = lane_change(offset, KAPPA, SIGMA)
    end = _end(pieces, (0.0, 0.0, 0.0))
    assert end[1] == pytest.approx(offset, abs=1e-9)
    assert abs(end[2]) < 1e-12
    assert lane_change_forward(offset, KAPPA, SIGMA) == pytest.approx(end[0], abs=1e-12)
    _assert_drivable(pieces, (0.0, 0.0, 0.0), KAPPA, SIGMA)
    rotated = _end(pieces, (5.0, 5.0, 1.0))
    assert rotated[2] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("offset", [0.5, 4.0, 12.0, 30.0])
def test_lane_change_is_the_shortest_s_curve(offset):
    best = sum(p.length for p in lane_change(offset, KAPPA, SIGMA))
    for psi in np.linspace(0.02, math.pi / 2, 200):
        lateral = 2 * cc_displacement(psi, KAPPA, SIGMA, 0.0)[1]
        if lateral <= offset:
            straight = (offset - lateral) / math.sin(psi)
            assert best <= 2 * float(cc_turn_length(psi, KAPPA, SIGMA)) + straight + 1e-9


def test_no_lane_change_for_no_offset():
    assert lane_change(0.0, KAPPA, SIGMA) == ()
    assert lane_change_forward(0.0, KAPPA, SIGMA) == 0.0


def _square_loop(K: float = 0.25, S: float = 0.1):
    """One robot (1 m wide) round a 40 m square field, its centre on the line 0.5 m inside, CC corners
    of radius 4 m: (start pose, pieces, the centre's allowed area)."""
    from missionkit.planner.clothoid import cc_displacement, cc_turn
    d, _ = cc_displacement(math.pi / 2, K, S, 0.0)
    turn = cc_turn(math.pi / 2, K, S)
    pieces = [Piece(0.0, 0.0, 39.5 - d - 20.0)] + turn
    for _ in range(3):
        pieces += [Piece(0.0, 0.0, 39.0 - 2 * d)] + turn
    pieces += [Piece(0.0, 0.0, 20.0 - 0.5 - d)]
    return (20.0, 0.5, 0.0), tuple(pieces), shapely.box(0.5, 0.5, 39.5, 39.5)


def _worked(start, pieces, width: float = 1.0):
    poses = chain(list(pieces), *start)
    strips = []
    for p, q in zip(pieces, poses):
        if not (p.idle or p.reverse):
            smp = sample_pieces([p], np.array([q]), 0.05)
            strips.append(shapely.LineString(np.column_stack([smp["x"], smp["y"]])).buffer(width / 2, cap_style="flat"))
    return shapely.union_all(strips), poses


def test_fishtails_work_a_square_fields_corners_to_the_tip_and_end_where_the_curves_do():
    """The CC corners of radius 4 m leave the square's corner tips unworked (88 % of the 1 m edge strip);
    a fishtail at each of the four corners (forward into it, straight back, idle turn, back into the next
    edge) works 99.8 %, keeps the robot inside on every sample, reverses on straights only, and ends the
    loop at the pose the curves did."""
    from missionkit.planner.path_planning.fishtail import with_fishtails
    from missionkit.planner.path_planning.ring import allowed_violation
    start, pieces, allowed = _square_loop()
    out, done = with_fishtails(start, pieces, allowed_violation(allowed), 1.0, 0.5, 1.0)
    assert done == 4
    strip = shapely.box(0, 0, 40, 40).difference(shapely.box(1, 1, 39, 39))
    curves, curve_poses = _worked(start, pieces)
    tails, tail_poses = _worked(start, out)
    assert curves.intersection(strip).area / strip.area < 0.9
    assert tails.intersection(strip).area / strip.area > 0.995
    assert tail_poses[-1] == pytest.approx(curve_poses[-1], abs=1e-9)
    assert all(p.k0 == 0 and p.sigma == 0 for p in out if p.reverse)
    assert sum(p.reverse for p in out) == 8
    smp = sample_pieces(list(out), tail_poses, 0.05)
    assert allowed_violation(allowed)(smp["x"], smp["y"], smp["heading"]).max() < 1e-5
    for vx, vy in ((39.5, 0.5), (39.5, 39.5), (0.5, 39.5), (0.5, 0.5)):
        assert np.hypot(smp["x"] - vx, smp["y"] - vy).min() < 0.11


def test_no_fishtail_where_the_corner_gains_less_than_asked_or_is_gentler_than_30_degrees():
    from missionkit.planner.path_planning.fishtail import with_fishtails
    from missionkit.planner.path_planning.ring import allowed_violation
    start, pieces, allowed = _square_loop()
    assert with_fishtails(start, pieces, allowed_violation(allowed), 1.0, 1e6, 1.0) == (pieces, 0)
    room = allowed_violation(shapely.box(-5, -30, 60, 30))
    for degrees, expected in ((20.0, 0), (40.0, 1)):
        bend = (Piece(0.0, 0.0, 20.0), *cc_turn(math.radians(degrees), 0.25, 0.1), Piece(0.0, 0.0, 20.0))
        assert with_fishtails((0.0, 0.0, 0.0), bend, room, 1.0, 0.0, 1.0)[1] == expected


def test_a_straight_longer_than_the_region_is_measured_at_its_ends():
    """A ring fit once proposed a straight 1e8 m long across a 168 m field; sampling it every few
    centimetres asked for 8 GiB. It cannot lie inside: only its ends are measured."""
    from missionkit.planner.clearance import fleet_clearance
    from missionkit.planner.headland_generator.paths import within_reach

    region = box(0.0, 0.0, 168.0, 120.0)
    clear = fleet_clearance(region.buffer(-0.5), np.array([-1.0, 0.0, 1.0]))
    a, b = np.array([[10.0, 10.0]]), np.array([[1e8, 10.0]])
    for check in (clear, within_reach(region, 20.0, clear)):
        worst = check.segments(a, b)
        assert worst[0] == pytest.approx(1e8 - 167.5, rel=1e-6)
    inside = check.segments(np.array([[10.0, 10.0]]), np.array([[150.0, 10.0]]))
    assert inside[0] == 0.0


def test_the_first_sample_over_is_found_in_every_run_however_many_lie_just_outside_before_it():
    """Rays that run just outside the room (less than the tolerance) for many samples before they
    leave it: each run's first sample over is found, past the first few looked at, as one run alone."""
    from missionkit.planner.clearance import fleet_clearance

    clear = fleet_clearance(box(0.0, 0.0, 100.0, 100.0), np.array([0.0]))
    s = np.arange(40) * 0.5
    rays = [(s, 100.0 + 0.001 * s), (50.0 + s, 100.0 + np.where(s < 12.0, 0.01, 1.0)), (s + 10.0, np.full(40, 50.0))]
    x = np.concatenate([r[0] for r in rays])
    y = np.concatenate([r[1] for r in rays])
    h = np.zeros(len(x))
    found = clear.first_overs(x, y, h, [40, 40, 40], 0.0152)
    assert found.tolist() == [31, 24, -1]
    assert [clear.first_over(rx, ry, np.zeros(40), 0.0152) for rx, ry in rays] == [31, 24, None]


@settings(max_examples=60, deadline=None)
@given(ring=star_rings(), seed=st.integers(0, 2**32 - 1), radius=st.floats(5.0, 90.0),
       count=st.integers(1, 300), jumble=st.booleans())
def test_clearance_checks_equal_the_point_by_point_answer(ring, seed, radius, count, jumble):
    """The clearance checks first test whole polylines through the samples; whatever they skip,
    they must give each sample's exact value: every robot's distance outside its room (the worst
    robot's), the first sample further out than a tolerance, and within_reach's depth inside the
    region, for paths inside, leaving, and in any order."""
    from missionkit.planner.clearance import fleet_clearance
    from missionkit.planner.headland_generator.paths import within_reach
    from missionkit.planner.layout import clearance_violation

    rng = np.random.default_rng(seed)
    region = Polygon(ring)
    inner = region.buffer(-0.5)
    offsets = np.array([-1.5, -0.5, 0.5, 1.5])
    h = np.cumsum(rng.normal(0.0, 0.2, count)) + rng.uniform(0, 2 * math.pi)
    step = rng.uniform(0.05, 2.0)
    start = rng.uniform(-radius, radius, 2) * 0.5
    x = start[0] + np.cumsum(step * np.cos(h))
    y = start[1] + np.cumsum(step * np.sin(h))
    if jumble:
        order = rng.permutation(count)
        x, y, h = x[order], y[order], h[order]

    def outside(geom, px, py):
        d = shapely.distance(geom, shapely.points(px, py))
        return np.where(shapely.contains_xy(geom, px, py), 0.0, d)

    px = x[None, :] - offsets[:, None] * np.sin(h)[None, :]
    py = y[None, :] + offsets[:, None] * np.cos(h)[None, :]
    expected = np.max([outside(inner, px[k], py[k]) for k in range(len(offsets))], axis=0)
    clear = fleet_clearance(inner, offsets)
    assert np.array_equal(clear(x, y, h), expected)
    for tolerance in (0.0, 1e-9, 0.3):
        over = np.flatnonzero(expected > tolerance)
        assert clear.first_over(x, y, h, tolerance) == (int(over[0]) if len(over) else None)
        cuts = np.sort(rng.choice(np.arange(1, count), size=min(count - 1, int(rng.integers(0, 6))), replace=False))
        sizes = np.diff(np.concatenate([[0], cuts, [count]]))
        runs = np.split(np.arange(count), cuts)
        firsts = [clear.first_over(x[r], y[r], h[r], tolerance) for r in runs]
        assert clear.first_overs(x, y, h, sizes, tolerance).tolist() == [-1 if f is None else f for f in firsts]
    reach = 12.0
    deep = region.buffer(-reach, join_style="mitre", mitre_limit=10.0)
    if not deep.is_empty:
        depth = np.where(shapely.contains_xy(deep, x, y), shapely.distance(deep.boundary, shapely.points(x, y)), 0.0)
        assert np.array_equal(within_reach(region, reach, clear)(x, y, h), np.maximum(expected, depth))
    assert clearance_violation(inner, x, y) == float(outside(inner, x, y).max())
