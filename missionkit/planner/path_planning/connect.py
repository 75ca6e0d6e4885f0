"""Continuous-curvature paths between two poses (turn, straight, turn) and sideways lane changes.

Every path is CC turns (`cc_turn`) and straights, so it starts and ends at curvature 0 with
|c| <= kappa and |dc/ds| <= sigma. Headings are radians from +x, curvature positive to the left.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import shapely
from scipy.optimize import brentq
from scipy.special import fresnel
from shapely.geometry.base import BaseGeometry

from missionkit.planner.clothoid import Piece, cc_displacement, cc_turn, chain, line, sample_pieces

TWO_PI = 2 * math.pi
HALF_PI = math.pi / 2
FAMILIES = {"LSL": (1, 1), "RSR": (-1, -1), "LSR": (1, -1), "RSL": (-1, 1)}
_GRID = 96


def cc_turn_length(theta, kappa: float, sigma: float) -> np.ndarray:
    """Length of `cc_turn(theta, kappa, sigma)` (broadcasts over theta)."""
    a = np.abs(np.asarray(theta, dtype=float))
    return np.where(a >= kappa**2 / sigma, 2 * kappa / sigma + (a - kappa**2 / sigma) / kappa, 2 * np.sqrt(a / sigma))


@lru_cache(maxsize=64)
def _clothoid_pair(kappa: float, sigma: float) -> tuple[float, float, float, float]:
    """End points of the left clothoids 0 -> kappa and kappa -> 0 started at heading 0."""
    lc = kappa / sigma
    up = chain([Piece(0.0, sigma, lc)], 0.0, 0.0, 0.0)[-1]
    down = chain([Piece(kappa, -sigma, lc)], 0.0, 0.0, 0.0)[-1]
    return float(up[0]), float(up[1]), float(down[0]), float(down[1])


def cc_turn_displacement(theta, kappa: float, sigma: float, h0=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Where `cc_turn(theta, kappa, sigma)` ends when started at the origin with heading h0: the
    vectorised `cc_displacement` (broadcasts over theta and h0)."""
    theta, h0 = np.broadcast_arrays(np.asarray(theta, dtype=float), np.asarray(h0, dtype=float))
    a = np.abs(theta)
    sign = np.where(theta < 0, -1.0, 1.0)
    tau = kappa**2 / (2 * sigma)
    ix, iy, ox, oy = _clothoid_pair(kappa, sigma)
    arc = a - 2 * tau
    h_arc, h_out = h0 + sign * tau, h0 + sign * (a - tau)
    x = (ix * np.cos(h0) - sign * iy * np.sin(h0) + sign * (np.sin(h_arc + sign * arc) - np.sin(h_arc)) / kappa
         + ox * np.cos(h_out) - sign * oy * np.sin(h_out))
    y = (ix * np.sin(h0) + sign * iy * np.cos(h0) + sign * (np.cos(h_arc) - np.cos(h_arc + sign * arc)) / kappa
         + ox * np.sin(h_out) + sign * oy * np.cos(h_out))
    shape = theta.shape
    x, y, a, h0, sign = (np.atleast_1d(v).astype(float) for v in (x, y, a, h0, sign))
    small = a < 2 * tau
    if small.any():
        t, h, sg = a[small], h0[small], sign[small]
        scale = math.sqrt(math.pi / sigma)
        fs, fc = fresnel(np.sqrt(t / sigma) / scale)
        chord = 2 * scale * (fc * np.cos(t / 2) + fs * np.sin(t / 2))
        x[small] = chord * np.cos(h + sg * t / 2)
        y[small] = chord * np.sin(h + sg * t / 2)
    return x.reshape(shape), y.reshape(shape)


def _second_angle(t: np.ndarray, delta: float, s1: int, s2: int, branch: float) -> np.ndarray:
    """Signed second turn s2·g(t) with g = s2(delta - s1 t) + 2π·branch, continuous in t."""
    return s2 * (s2 * (delta - s1 * t) + TWO_PI * branch)


def _family_solutions(start, goal, kappa: float, sigma: float, s1: int, s2: int) -> list[tuple[float, float, float]]:
    """(first angle, straight, second angle) of every turn-straight-turn path of one family: roots in
    the first turn's magnitude t of the straight's sideways miss, one branch of the second angle at a time."""
    x0, y0, h0 = start
    x1, y1, h1 = goal
    delta = h1 - h0
    dx, dy = x1 - x0, y1 - y0
    t_break = (s1 * delta) % TWO_PI
    intervals = [(0.0, t_break), (t_break, TWO_PI)] if t_break > 1e-12 else [(0.0, TWO_PI)]

    def miss(t, branch):
        t = np.asarray(t, dtype=float)
        th1 = s1 * t
        th2 = _second_angle(t, delta, s1, s2, branch)
        e1 = cc_turn_displacement(th1, kappa, sigma, h0)
        h_mid = h0 + th1
        e2 = cc_turn_displacement(th2, kappa, sigma, h_mid)
        rx, ry = dx - e1[0] - e2[0], dy - e1[1] - e2[1]
        c, s = np.cos(h_mid), np.sin(h_mid)
        return c * ry - s * rx, c * rx + s * ry

    def miss1(t, branch):
        th1 = s1 * t
        th2 = float(_second_angle(np.float64(t), delta, s1, s2, branch))
        e1 = cc_displacement(th1, kappa, sigma, h0)
        h_mid = h0 + th1
        e2 = cc_displacement(th2, kappa, sigma, h_mid)
        return math.cos(h_mid) * (dy - e1[1] - e2[1]) - math.sin(h_mid) * (dx - e1[0] - e2[0])

    found = []
    for lo, hi in intervals:
        mid = 0.5 * (lo + hi)
        g_mid = s2 * (delta - s1 * mid)
        branch = -math.floor(g_mid / TWO_PI)
        t = np.linspace(lo, hi, _GRID)
        side, _ = miss(t, branch)
        roots = list(t[side == 0])
        change = np.nonzero(np.sign(side[:-1]) * np.sign(side[1:]) < 0)[0]
        for k in change:
            fa, fb = miss1(t[k], branch), miss1(t[k + 1], branch)
            if fa * fb < 0:
                roots.append(brentq(miss1, t[k], t[k + 1], args=(branch,), xtol=1e-15, rtol=4 * np.finfo(float).eps))
            else:
                roots.append(t[k] if abs(fa) <= abs(fb) else t[k + 1])
        for r in roots:
            _, along = miss(r, branch)
            along = float(along)
            if along >= -1e-9:
                th2 = float(_second_angle(np.float64(r), delta, s1, s2, branch))
                found.append((s1 * float(r), max(along, 0.0), th2))
    return found


def _pieces(th1: float, straight: float, th2: float, kappa: float, sigma: float) -> tuple[Piece, ...]:
    return tuple(cc_turn(th1, kappa, sigma) + line(straight) + cc_turn(th2, kappa, sigma))


def connect_all(start, goal, kappa: float, sigma: float) -> list[tuple[str, tuple[Piece, ...]]]:
    """Every turn-straight-turn CC path (LSL, RSR, LSR, RSL) from pose `start` to pose `goal` that ends
    on the goal exactly (1e-6 m), shortest first, with its family name."""
    out = []
    for name, (s1, s2) in FAMILIES.items():
        for th1, straight, th2 in _family_solutions(start, goal, kappa, sigma, s1, s2):
            pieces = _pieces(th1, straight, th2, kappa, sigma)
            end = chain(list(pieces), *start)[-1]
            if math.hypot(end[0] - goal[0], end[1] - goal[1]) <= 1e-6:
                out.append((sum(p.length for p in pieces), name, pieces))
    out.sort(key=lambda c: c[0])
    return [(name, pieces) for _, name, pieces in out]


def connect(start, goal, kappa: float, sigma: float) -> tuple[Piece, ...] | None:
    """The shortest turn-straight-turn CC path from pose `start` (x, y, heading) to pose `goal`, or None
    when no such path exists (poses too close for two turns and a straight)."""
    paths = connect_all(start, goal, kappa, sigma)
    return paths[0][1] if paths else None


def path_violation(pieces, start, allowed: BaseGeometry, ds: float = 0.25) -> float:
    """Largest distance (m) by which a sample (at most ds apart) of the path leaves `allowed`; 0 inside."""
    if not pieces:
        return float(shapely.distance(allowed, shapely.points(start[:2])))
    smp = sample_pieces(list(pieces), chain(list(pieces), *start), ds)
    inside = shapely.contains_xy(allowed, smp["x"], smp["y"])
    if inside.all():
        return 0.0
    return float(shapely.distance(allowed, shapely.points(smp["x"][~inside], smp["y"][~inside])).max())


def connect_inside(start, goal, kappa: float, sigma: float, allowed: BaseGeometry,
                   ds: float = 0.25) -> tuple[Piece, ...] | None:
    """The shortest turn-straight-turn CC path from `start` to `goal` whose samples (ds apart) all stay
    in `allowed`, or None."""
    shapely.prepare(allowed)
    for _, pieces in connect_all(start, goal, kappa, sigma):
        if path_violation(pieces, start, allowed, ds) == 0.0:
            return pieces
    return None


def lane_change(offset_m: float, kappa: float, sigma: float) -> tuple[Piece, ...]:
    """The shortest S-curve (CC turn +psi, straight, CC turn -psi) that shifts the path `offset_m`
    sideways (positive left) and ends at the start heading: back-to-back turns when two quarter
    turns would overshoot (the length falls as psi grows), else two quarter turns and a straight."""
    if abs(offset_m) < 1e-12:
        return ()
    sign = 1.0 if offset_m > 0 else -1.0
    h = abs(offset_m)
    lateral = lambda psi: 2 * cc_displacement(psi, kappa, sigma, 0.0)[1] - h  # noqa: E731
    if lateral(HALF_PI) > 0:
        psi = brentq(lateral, 1e-12, HALF_PI, xtol=1e-15, rtol=4 * np.finfo(float).eps)
        straight = 0.0
    else:
        psi, straight = HALF_PI, -lateral(HALF_PI)
    pieces = cc_turn(psi, kappa, sigma) + line(straight) + cc_turn(-psi, kappa, sigma)
    return tuple(Piece(sign * p.k0, sign * p.sigma, p.length) for p in pieces)


def lane_change_forward(offset_m: float, kappa: float, sigma: float) -> float:
    """How far `lane_change(offset_m, kappa, sigma)` advances along its start heading (m)."""
    pieces = lane_change(offset_m, kappa, sigma)
    return float(chain(list(pieces), 0.0, 0.0, 0.0)[-1, 0]) if pieces else 0.0
