"""Clothoid, arc and line pieces: exact positions and continuous-curvature turns."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from missionkit.planner.clothoid import Piece, cc_displacement, cc_turn, chain, displacement, sample_pieces


def _numeric(h0, k0, sigma, s):
    h = lambda t: h0 + k0 * t + 0.5 * sigma * t * t  # noqa: E731
    return (quad(lambda t: math.cos(h(t)), 0, s, epsabs=1e-13, limit=200)[0],
            quad(lambda t: math.sin(h(t)), 0, s, epsabs=1e-13, limit=200)[0])


@settings(max_examples=60, deadline=None)
@given(h0=st.floats(-4, 4), k0=st.floats(-0.5, 0.5), sigma=st.floats(-0.4, 0.4), s=st.floats(0.01, 15))
def test_displacement_matches_numerical_integration(h0, k0, sigma, s):
    dx, dy = displacement(h0, k0, sigma, s)
    ex, ey = _numeric(h0, k0, sigma, s)
    assert abs(float(dx) - ex) < 1e-9 and abs(float(dy) - ey) < 1e-9


def test_quarter_circle_and_line_known_answers():
    dx, dy = displacement(0.0, 0.5, 0.0, 2 * math.pi)  # half a circle of radius 2
    assert float(dx) == pytest.approx(0.0, abs=1e-12) and float(dy) == pytest.approx(4.0)
    dx, dy = displacement(math.pi / 2, 0.0, 0.0, 3.0)
    assert float(dx) == pytest.approx(0.0, abs=1e-12) and float(dy) == pytest.approx(3.0)


def test_clothoid_from_zero_curvature_is_fresnel():
    # c(s) = g s: x = ∫cos(g t²/2), the textbook clothoid with A² = 1/g
    g, s = 0.2, 3.0
    dx, dy = displacement(0.0, 0.0, g, s)
    ex, ey = _numeric(0.0, 0.0, g, s)
    assert (float(dx), float(dy)) == pytest.approx((ex, ey), abs=1e-12)


@settings(max_examples=80, deadline=None)
@given(theta=st.floats(-2 * math.pi, 2 * math.pi).filter(lambda t: abs(t) > 1e-4),
       kappa=st.floats(0.05, 1.0), sigma=st.floats(0.02, 1.0), h0=st.floats(-3.2, 3.2))
def test_cc_turn_heading_curvature_and_continuity(theta, kappa, sigma, h0):
    pieces = cc_turn(theta, kappa, sigma)
    assert sum(p.turn for p in pieces) == pytest.approx(theta, abs=1e-9)
    assert pieces[0].k0 == 0 and abs(pieces[-1].k1) < 1e-9
    for a, b in zip(pieces, pieces[1:]):
        assert a.k1 == pytest.approx(b.k0, abs=1e-9)
    assert max(abs(p.k0) for p in pieces) <= kappa + 1e-12
    assert all(abs(p.sigma) in (0.0, sigma) for p in pieces)
    poses = chain(pieces, 0.0, 0.0, h0)
    smp = sample_pieces(pieces, poses, 0.05)
    ds = np.diff(smp["s"])
    assert np.all(np.abs(np.diff(smp["curvature"])) <= sigma * ds + 1e-9)
    assert np.abs(smp["curvature"]).max() <= kappa + 1e-9
    # the fast closed form agrees with the chained pieces
    assert cc_displacement(theta, kappa, sigma, h0) == pytest.approx(tuple(poses[-1, :2]), abs=1e-9)


def test_sampled_positions_follow_the_chain():
    pieces = [Piece(0.0, 0.0, 5.0)] + cc_turn(-math.pi, 0.3, 0.1) + [Piece(0.0, 0.0, 5.0)]
    poses = chain(pieces, 10.0, -3.0, 0.4)
    smp = sample_pieces(pieces, poses, 0.1)
    step = np.hypot(np.diff(smp["x"]), np.diff(smp["y"]))
    assert step.max() <= 5.0 + 1e-9
    assert smp["x"][-1] == poses[-1, 0] and smp["y"][-1] == poses[-1, 1]
    # the heading integrates to the positions (chord directions agree with the mean heading)
    chord = np.arctan2(np.diff(smp["y"]), np.diff(smp["x"]))
    mean = (smp["heading"][1:] + smp["heading"][:-1]) / 2
    assert np.allclose(np.angle(np.exp(1j * (chord - mean))), 0, atol=1e-3)
