"""U-turns between passes: each type's end pose matches the pass it joins (1 mm, 0.01°)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from missionkit.planner.clothoid import chain, sample_pieces
from missionkit.planner.turns import TurnInfeasible, loop_core, plan_turn, u_turn_width

KAPPA = math.tan(math.radians(12)) / 1.2
SIGMA = 0.062


def _goal(end, J, Y):
    x, y, h = end
    fwd = np.array([math.cos(h), math.sin(h)])
    right = np.array([math.sin(h), -math.cos(h)])
    return np.array([x, y]) + J * right + Y * fwd, h + math.pi


def _check_joins(turn, end, J, Y):
    """The turn leaves the (possibly cut) pass end on its line and lands on the next pass line,
    heading the opposite way, at the (possibly cut) next pass start."""
    x, y, h = end
    fwd = np.array([math.cos(h), math.sin(h)])
    start = np.array(turn.start[:2])
    assert np.allclose(start, np.array([x, y]) - turn.cut_before * fwd, atol=1e-9)
    assert turn.start[2] == h
    pose = chain(list(turn.pieces), *turn.start)[-1]
    target, heading = _goal(end, J, Y)
    target = target - turn.cut_after * fwd  # the next pass runs along -fwd
    assert np.hypot(*(pose[:2] - target)) < 1e-3
    assert abs(math.degrees(math.remainder(pose[2] - heading, 2 * math.pi))) < 0.01
    assert turn.cut_before == 0 or turn.cut_after == 0
    assert np.hypot(*(np.asarray(turn.end[:2]) - pose[:2])) < 1e-6  # the end it states is where it ends
    assert abs(math.remainder(turn.end[2] - pose[2], 2 * math.pi)) < 1e-9


@settings(max_examples=150, deadline=None)
@given(J=st.floats(-80, 80).filter(lambda j: abs(j) > 0.5), Y=st.floats(-30, 30), h=st.floats(-math.pi, math.pi),
       sigma=st.floats(0.02, 0.5), steer=st.floats(5, 35))
def test_every_turn_lands_on_the_next_pass(J, Y, h, sigma, steer):
    kappa = math.tan(math.radians(steer)) / 1.2
    end = (100.0, -50.0, h)
    target, _ = _goal(end, J, Y)
    jump = int(math.copysign(max(1, round(abs(J) / 4)), J))
    turn = plan_turn(end, tuple(target), jump, kappa, sigma, "auto")
    _check_joins(turn, end, J, Y)
    smp = sample_pieces(list(turn.pieces), chain(list(turn.pieces), *turn.start), 0.05)
    assert np.abs(smp["curvature"]).max() <= kappa + 1e-9
    assert np.all(np.abs(np.diff(smp["curvature"])) <= sigma * np.diff(smp["s"]) + 1e-9)
    assert abs(smp["curvature"][0]) < 1e-12 and abs(smp["curvature"][-1]) < 1e-9


def test_turn_kinds_follow_the_pass_spacing():
    w_u = u_turn_width(KAPPA, SIGMA)
    end = (0.0, 0.0, math.pi / 2)
    near = plan_turn(end, (w_u * 0.7, 0.0), 1, KAPPA, SIGMA, "auto")
    assert near.kind == "loop"
    far = plan_turn(end, (3 * w_u, 0.0), 1, KAPPA, SIGMA, "auto")
    assert far.kind == "flat"
    shifted = plan_turn(end, (3 * w_u, 0.0), 3, KAPPA, SIGMA, "auto")
    assert shifted.kind == "shifted"
    # a flat turn between square ends: two quarter turns and a straight across
    assert sum(p.turn for p in far.pieces) == pytest.approx(-math.pi)
    straight = [p for p in far.pieces if p.k0 == 0 and p.sigma == 0]
    assert len(straight) == 1 and straight[0].length > 0


def test_loop_turn_turns_away_first_and_is_symmetric():
    pieces, rise = loop_core(8.0, KAPPA, SIGMA)
    assert pieces[0].sigma > 0  # first away (left) from a pass on the right
    assert rise == pytest.approx(0.0, abs=1e-9)
    total = sum(p.turn for p in pieces)
    assert total == pytest.approx(-math.pi)
    alpha = pieces[0].turn + pieces[1].turn  # the first CC turn, away from the next pass
    assert 0 < alpha < math.pi / 2
    assert sum(abs(p.turn) for p in pieces) == pytest.approx(math.pi + 4 * alpha)


def test_shifted_turn_follows_an_oblique_headland():
    # the next pass starts 30° "up" the boundary: the straight leg runs along that boundary
    J = 40.0
    Y = J * math.tan(math.radians(30))
    turn = plan_turn((0.0, 0.0, math.pi / 2), (J, Y), 5, KAPPA, SIGMA, "auto")
    assert turn.kind == "shifted"
    poses = chain(list(turn.pieces), *turn.start)
    legs = [i for i, p in enumerate(turn.pieces) if p.k0 == 0 and p.sigma == 0]
    assert len(legs) == 1
    assert math.degrees(poses[legs[0], 2]) == pytest.approx(30.0, abs=1e-9)
    assert turn.cut_before == pytest.approx(0, abs=1e-9) or turn.cut_after < 1.0


@pytest.mark.parametrize("mode, J", [("loop", 40.0), ("flat", 4.0), ("shifted", 4.0)])
def test_forced_turn_kinds_that_cannot_join_say_so(mode, J):
    with pytest.raises(TurnInfeasible, match=mode):
        plan_turn((0.0, 0.0, 0.0), (0.0, -J), 1, KAPPA, SIGMA, mode)


def test_turn_on_the_left_is_the_mirror_image():
    right = plan_turn((0.0, 0.0, math.pi / 2), (8.0, 3.0), 1, KAPPA, SIGMA, "auto")
    left = plan_turn((0.0, 0.0, math.pi / 2), (-8.0, 3.0), -1, KAPPA, SIGMA, "auto")
    assert [p.length for p in right.pieces] == pytest.approx([p.length for p in left.pieces])
    assert [p.k0 for p in right.pieces] == pytest.approx([-p.k0 for p in left.pieces])
