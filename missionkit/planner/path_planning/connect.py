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
ROOT_STEPS = 60
ROOT_XTOL = 1e-15
ROOT_FTOL = 1e-12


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
    shape = theta.shape
    theta, h0 = np.atleast_1d(theta), np.atleast_1d(h0)
    a = np.abs(theta)
    sign = np.where(theta < 0, -1.0, 1.0)
    tau = kappa**2 / (2 * sigma)
    ix, iy, ox, oy = _clothoid_pair(kappa, sigma)
    h_arc, h_out = h0 + sign * tau, h0 + sign * (a - tau)
    c0, s0, ca, sa, co, so = np.cos(h0), np.sin(h0), np.cos(h_arc), np.sin(h_arc), np.cos(h_out), np.sin(h_out)
    x = ix * c0 - sign * iy * s0 + sign * (so - sa) / kappa + ox * co - sign * oy * so
    y = ix * s0 + sign * iy * c0 + sign * (ca - co) / kappa + ox * so + sign * oy * co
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


def _refine(f, a: np.ndarray, b: np.ndarray, fa: np.ndarray, fb: np.ndarray, steps: int = ROOT_STEPS) -> np.ndarray:
    """Roots of f in the brackets [a, b] (f(a)·f(b) < 0), all at once: Illinois steps (regula falsi
    that halves a stale end's value), each bracket kept until its root is found exactly."""
    for _ in range(steps):
        live = (np.abs(fb) > ROOT_FTOL) & (np.abs(b - a) > ROOT_XTOL)
        if not live.any():
            break
        c = np.where(live, (a * fb - b * fa) / np.where(live, fb - fa, 1.0), b)
        fc = np.where(live, f(c), fb)
        flip = live & (fc * fb < 0)
        a, fa = np.where(flip, b, a), np.where(flip, fb, np.where(live, fa / 2, fa))
        b, fb = np.where(live, c, b), fc
    return np.where(np.abs(fb) <= np.abs(f(a)), b, a)


def _solutions_to(start, goals, kappa: float, sigma: float) -> list[list[tuple[str, float, float, float]]]:
    """`_solutions` from `start` to each of `goals`, the roots of all of them found together."""
    x0, y0, h0 = start
    rows = []
    for g, (x1, y1, h1) in enumerate(goals):
        delta = h1 - h0
        for name, (s1, s2) in FAMILIES.items():
            t_break = (s1 * delta) % TWO_PI
            for lo, hi in ([(0.0, t_break), (t_break, TWO_PI)] if t_break > 1e-12 else [(0.0, TWO_PI)]):
                g_mid = s2 * (delta - s1 * 0.5 * (lo + hi))
                rows.append((name, s1, s2, -math.floor(g_mid / TWO_PI), lo, hi, g, delta, x1 - x0, y1 - y0))
    s1, s2, branch, lo, hi, delta, dx, dy = (np.array([r[k] for r in rows], float)[:, None] for k in (1, 2, 3, 4, 5, 7, 8, 9))

    def miss(t, a1, a2, br, dl, mx, my):
        th1 = a1 * t
        th2 = _second_angle(t, dl, a1, a2, br)
        h_mid = h0 + th1
        th1, th2, h_mid = np.broadcast_arrays(th1, th2, h_mid)
        ex, ey = cc_turn_displacement(np.stack([th1, th2]), kappa, sigma, np.stack([np.full(th1.shape, h0), h_mid]))
        rx, ry = mx - ex[0] - ex[1], my - ey[0] - ey[1]
        c, s = np.cos(h_mid), np.sin(h_mid)
        return c * ry - s * rx, c * rx + s * ry

    t = lo + (hi - lo) * np.linspace(0.0, 1.0, _GRID)[None, :]
    side, _ = miss(t, s1, s2, branch, delta, dx, dy)
    zr, zk = np.nonzero(side == 0)
    cr, ck = np.nonzero(np.sign(side[:, :-1]) * np.sign(side[:, 1:]) < 0)
    a1, a2, br, dl, mx, my = (v[cr, 0] for v in (s1, s2, branch, delta, dx, dy))
    roots = _refine(lambda x: miss(x, a1, a2, br, dl, mx, my)[0], t[cr, ck], t[cr, ck + 1], side[cr, ck],
                    side[cr, ck + 1])
    r = np.concatenate([zr, cr])
    root = np.concatenate([t[zr, zk], roots])
    _, along = miss(root, *(v[r, 0] for v in (s1, s2, branch, delta, dx, dy)))
    th2 = _second_angle(root, delta[r, 0], s1[r, 0], s2[r, 0], branch[r, 0])
    out: list[list[tuple[str, float, float, float]]] = [[] for _ in goals]
    for i, x, al, b2 in zip(r.tolist(), root, along, th2):
        if al >= -1e-9:
            out[rows[i][6]].append((rows[i][0], float(s1[i, 0] * x), max(float(al), 0.0), float(b2)))
    return out


def _pieces(th1: float, straight: float, th2: float, kappa: float, sigma: float) -> tuple[Piece, ...]:
    return tuple(cc_turn(th1, kappa, sigma) + line(straight) + cc_turn(th2, kappa, sigma))


def connect_all(start, goal, kappa: float, sigma: float) -> list[tuple[str, tuple[Piece, ...]]]:
    """Every turn-straight-turn CC path (LSL, RSR, LSR, RSL) from pose `start` to pose `goal` that ends
    on the goal exactly (1e-6 m), shortest first, with its family name."""
    return connect_all_to(start, [goal], kappa, sigma)[0]


def connect_all_to(start, goals, kappa: float, sigma: float) -> list[list[tuple[str, tuple[Piece, ...]]]]:
    """`connect_all` from `start` to each of `goals`, their paths' roots found together (the same
    paths as one by one)."""
    found = []
    for goal, solutions in zip(goals, _solutions_to(start, goals, kappa, sigma)):
        out = []
        for name, th1, straight, th2 in solutions:
            pieces = _pieces(th1, straight, th2, kappa, sigma)
            end = chain(list(pieces), *start)[-1]
            if math.hypot(end[0] - goal[0], end[1] - goal[1]) <= 1e-6:
                out.append((sum(p.length for p in pieces), name, pieces))
        out.sort(key=lambda c: c[0])
        found.append([(name, pieces) for _, name, pieces in out])
    return found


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
