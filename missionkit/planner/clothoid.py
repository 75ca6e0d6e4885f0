"""Lines, circle arcs and clothoids as pieces of linear curvature, with exact positions (Fresnel).

A piece starts at pose (x0, y0, h0) with curvature k0 and has curvature k0 + sigma·s over its
length: sigma = 0 gives lines and arcs, sigma ≠ 0 clothoids (paper §II-D, c(s) = g·s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import fresnel


@dataclass(frozen=True)
class Piece:
    """One piece of a curvature profile: start curvature k0 (1/m), sharpness sigma (1/m²), length (m).
    `reverse` pieces are straights driven backwards (the robot moves against its heading); `idle`
    pieces are driven with the implement up (not worked)."""

    k0: float
    sigma: float
    length: float
    reverse: bool = False
    idle: bool = False

    def __init__(self, k0: float, sigma: float, length: float, reverse: bool = False, idle: bool = False) -> None:
        # The planner makes tens of thousands of pieces a plan: filling the frozen instance's
        # __dict__ at once halves what the generated __init__ (one object.__setattr__ a field) costs.
        if reverse and (k0 != 0 or sigma != 0):
            raise ValueError("only straight pieces can be driven in reverse")
        self.__dict__.update(k0=k0, sigma=sigma, length=length, reverse=reverse, idle=idle)

    @property
    def k1(self) -> float:
        return self.k0 + self.sigma * self.length

    @property
    def turn(self) -> float:
        """Heading change over the piece (rad)."""
        return self.k0 * self.length + 0.5 * self.sigma * self.length**2


def _scaled_fresnel(u: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """∫0^u cos(σt²/2) dt and ∫0^u sin(σt²/2) dt for σ > 0."""
    scale = np.sqrt(np.pi / sigma)
    s, c = fresnel(u / scale)
    return scale * c, scale * s


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(32)


def _gauss_legendre(h0, k0, sigma, s) -> tuple[np.ndarray, np.ndarray]:
    """∫ (cos, sin)(h0 + k0 t + σt²/2) dt over [0, s] by 32-point Gauss-Legendre: for clothoids so
    gentle (|k0/σ| > 1e4) that the Fresnel form would cancel catastrophically."""
    t = 0.5 * s[:, None] * (_GL_NODES[None, :] + 1)
    h = h0[:, None] + k0[:, None] * t + 0.5 * sigma[:, None] * t * t
    w = 0.5 * s[:, None] * _GL_WEIGHTS[None, :]
    return (w * np.cos(h)).sum(axis=1), (w * np.sin(h)).sum(axis=1)


def displacement(h0, k0, sigma, s) -> tuple[np.ndarray, np.ndarray]:
    """Position after arc length s along a piece starting at the origin with heading h0 (broadcasts)."""
    h0, k0, sigma, s = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (h0, k0, sigma, s)))
    sigma = np.where(np.abs(sigma) < 1e-12, 0.0, sigma)
    k0 = np.where(np.abs(k0) < 1e-12, 0.0, k0)
    dx = np.empty(s.shape)
    dy = np.empty(s.shape)
    straight = (sigma == 0) & (k0 == 0)
    arc = (sigma == 0) & (k0 != 0)
    clo = sigma != 0
    if straight.any():
        h, t = h0[straight], s[straight]
        dx[straight] = t * np.cos(h)
        dy[straight] = t * np.sin(h)
    if arc.any():
        h, k, t = h0[arc], k0[arc], s[arc]
        end = h + k * t
        dx[arc] = (np.sin(end) - np.sin(h)) / k
        dy[arc] = (np.cos(h) - np.cos(end)) / k
    flat = clo & (np.abs(k0) > 1e4 * np.abs(sigma))
    clo &= ~flat
    if flat.any():
        dx[flat], dy[flat] = _gauss_legendre(h0[flat], k0[flat], sigma[flat], s[flat])
    if clo.any():
        sg = sigma[clo]
        m = np.sign(sg)
        g = np.abs(sg)
        h, k, t = m * h0[clo], m * k0[clo], s[clo]
        u0 = k / g
        big_h = h - 0.5 * g * u0**2
        c0, s0 = _scaled_fresnel(u0, g)
        c1, s1 = _scaled_fresnel(u0 + t, g)
        dc, ds = c1 - c0, s1 - s0
        ch, sh = np.cos(big_h), np.sin(big_h)
        dx[clo] = ch * dc - sh * ds
        dy[clo] = m * (sh * dc + ch * ds)
    return dx, dy


def _sampled_displacement(h0: np.ndarray, k0: np.ndarray, sigma: np.ndarray, piece: np.ndarray,
                          s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`displacement(h0[piece], k0[piece], sigma[piece], s)`, the same values, with what depends on
    the piece alone (its kind, the sine and cosine of its heading, a clothoid's Fresnel start)
    worked out once a piece rather than once a sample."""
    sigma = np.where(np.abs(sigma) < 1e-12, 0.0, sigma)
    k0 = np.where(np.abs(k0) < 1e-12, 0.0, k0)
    kind = np.where(sigma != 0, np.where(np.abs(k0) > 1e4 * np.abs(sigma), 3, 2), np.where(k0 != 0, 1, 0))
    each = kind[piece]
    dx = np.empty(s.shape)
    dy = np.empty(s.shape)
    cos_h, sin_h = np.cos(h0), np.sin(h0)
    straight = each == 0
    if straight.any():
        p, t = piece[straight], s[straight]
        dx[straight] = t * cos_h[p]
        dy[straight] = t * sin_h[p]
    arc = each == 1
    if arc.any():
        p, t = piece[arc], s[arc]
        h, k = h0[p], k0[p]
        end = h + k * t
        dx[arc] = (np.sin(end) - sin_h[p]) / k
        dy[arc] = (cos_h[p] - np.cos(end)) / k
    flat = each == 3
    if flat.any():
        p = piece[flat]
        dx[flat], dy[flat] = _gauss_legendre(h0[p], k0[p], sigma[p], s[flat])
    clo = each == 2
    if clo.any():
        m = np.sign(sigma)
        g = np.abs(sigma)
        u0 = np.divide(m * k0, g, out=np.zeros_like(g), where=kind == 2)
        big_h = m * h0 - 0.5 * g * u0**2
        scale = np.sqrt(np.divide(np.pi, g, out=np.ones_like(g), where=kind == 2))
        f0s, f0c = fresnel(u0 / scale)
        c0, s0 = scale * f0c, scale * f0s
        ch, sh = np.cos(big_h), np.sin(big_h)
        p, t = piece[clo], s[clo]
        f1s, f1c = fresnel((u0[p] + t) / scale[p])
        dc, ds = scale[p] * f1c - c0[p], scale[p] * f1s - s0[p]
        dx[clo] = ch[p] * dc - sh[p] * ds
        dy[clo] = m[p] * (sh[p] * dc + ch[p] * ds)
    return dx, dy


def _displacement1(h0: float, k0: float, sigma: float, s: float) -> tuple[float, float]:
    """`displacement` for one piece, in plain floats (the turn solvers call it thousands of times)."""
    if abs(sigma) < 1e-12:
        if abs(k0) < 1e-12:
            return s * math.cos(h0), s * math.sin(h0)
        return (math.sin(h0 + k0 * s) - math.sin(h0)) / k0, (math.cos(h0) - math.cos(h0 + k0 * s)) / k0
    x, y = _clothoid_displacement(k0, sigma, s)
    c, t = math.cos(h0), math.sin(h0)
    return c * x - t * y, t * x + c * y


@lru_cache(maxsize=4096)
def _clothoid_displacement(k0: float, sigma: float, s: float) -> tuple[float, float]:
    """Where a clothoid piece ends when started at the origin with heading 0: the CC turns reuse a
    handful of clothoids, so each is computed once and turned to its start heading."""
    if abs(k0) > 1e4 * abs(sigma):
        x, y = _gauss_legendre(np.array([0.0]), np.array([k0]), np.array([sigma]), np.array([s]))
        return float(x[0]), float(y[0])
    m = 1.0 if sigma > 0 else -1.0
    g = abs(sigma)
    u0 = m * k0 / g
    big_h = -0.5 * g * u0 * u0
    scale = math.sqrt(math.pi / g)
    s0, c0 = fresnel(u0 / scale)
    s1, c1 = fresnel((u0 + s) / scale)
    dc, ds = scale * (c1 - c0), scale * (s1 - s0)
    ch, sh = math.cos(big_h), math.sin(big_h)
    return ch * dc - sh * ds, m * (sh * dc + ch * ds)


CHAIN_LOOP_MAX = 64  # chains this short are walked in plain floats (`_displacement1` inlined; numpy's setup costs 110 µs)


def chain(pieces: list[Piece], x0: float, y0: float, h0: float) -> np.ndarray:
    """Start pose (x, y, heading) of every piece and the end pose: shape (len(pieces) + 1, 3)."""
    if len(pieces) <= CHAIN_LOOP_MAX:
        x, y, h = x0, y0, h0
        rows = [(x, y, h)]
        cos, sin = math.cos, math.sin
        for p in pieces:
            k0, sigma, length = p.k0, p.sigma, p.length
            s = -length if p.reverse else length
            if abs(sigma) < 1e-12:
                if abs(k0) < 1e-12:
                    dx, dy = s * cos(h), s * sin(h)
                else:
                    e = h + k0 * s
                    dx, dy = (sin(e) - sin(h)) / k0, (cos(h) - cos(e)) / k0
            else:
                cx, cy = _clothoid_displacement(k0, sigma, s)
                c, t = cos(h), sin(h)
                dx, dy = c * cx - t * cy, t * cx + c * cy
            x, y, h = x + dx, y + dy, h + k0 * length + 0.5 * sigma * length**2
            rows.append((x, y, h))
        return np.array(rows, dtype=float)
    poses = np.empty((len(pieces) + 1, 3))
    poses[0] = (x0, y0, h0)
    if pieces:
        k0 = np.array([p.k0 for p in pieces])
        sg = np.array([p.sigma for p in pieces])
        ln = np.array([p.length for p in pieces])
        turns = k0 * ln + 0.5 * sg * ln**2
        headings = h0 + np.concatenate([[0.0], np.cumsum(turns)])
        back = np.array([p.reverse for p in pieces])
        dx, dy = displacement(headings[:-1], k0, sg, np.where(back, -ln, ln))
        poses[1:, 0] = x0 + np.cumsum(dx)
        poses[1:, 1] = y0 + np.cumsum(dy)
        poses[:, 2] = headings
    return poses


def cc_turn(theta: float, kappa: float, sigma: float) -> list[Piece]:
    """Continuous-curvature turn by theta (rad, positive left): clothoid up, arc at kappa, clothoid down.

    When theta is too small to reach kappa, the two clothoids meet at sqrt(|theta|·sigma).
    """
    a = abs(theta)
    if a == 0:
        return []
    sign = 1.0 if theta > 0 else -1.0
    if a >= kappa**2 / sigma:
        lc = kappa / sigma
        pieces = [Piece(sign * 0.0, sign * sigma, lc), Piece(sign * kappa, sign * 0.0, (a - kappa**2 / sigma) / kappa),
                  Piece(sign * kappa, sign * -sigma, lc)]
    else:
        peak = math.sqrt(a * sigma)
        pieces = [Piece(sign * 0.0, sign * sigma, peak / sigma), Piece(sign * peak, sign * -sigma, peak / sigma)]
    return [p for p in pieces if p.length > 0]


@lru_cache(maxsize=64)
def _clothoid_ends(kappa: float, sigma: float) -> tuple[float, float, float, float, float]:
    """Displacements of the left clothoids 0 → kappa and kappa → 0 (start heading 0), and the
    heading change of each: the fixed shape every CC turn of this kappa and sigma reuses."""
    lc = kappa / sigma
    ix, iy = _displacement1(0.0, 0.0, sigma, lc)
    ox, oy = _displacement1(0.0, kappa, -sigma, lc)
    return ix, iy, ox, oy, kappa * kappa / (2 * sigma)


def cc_displacement(theta: float, kappa: float, sigma: float, h0: float) -> tuple[float, float]:
    """Where `cc_turn(theta, kappa, sigma)` ends when started at the origin with heading h0."""
    a = abs(theta)
    if a == 0:
        return 0.0, 0.0
    sign = 1.0 if theta > 0 else -1.0
    ix, iy, ox, oy, tau = _clothoid_ends(kappa, sigma)
    if a < 2 * tau:
        x, y, h = 0.0, 0.0, h0
        for p in cc_turn(theta, kappa, sigma):
            dx, dy = _displacement1(h, p.k0, p.sigma, p.length)
            x, y, h = x + dx, y + dy, h + p.turn
        return x, y
    arc = a - 2 * tau
    ax, ay = math.sin(arc) / kappa, (1 - math.cos(arc)) / kappa

    def rot(x: float, y: float, ang: float) -> tuple[float, float]:
        c, s = math.cos(ang), math.sin(ang)
        return c * x - s * y, s * x + c * y

    p1 = rot(ix, sign * iy, h0)
    p2 = rot(ax, sign * ay, h0 + sign * tau)
    p3 = rot(ox, sign * oy, h0 + sign * (a - tau))
    return p1[0] + p2[0] + p3[0], p1[1] + p2[1] + p3[1]


def line(length: float) -> list[Piece]:
    """A straight piece (none if the length is not positive)."""
    return [Piece(0.0, 0.0, length)] if length > 1e-12 else []


def sample_pieces(pieces: list[Piece], poses: np.ndarray, ds) -> dict[str, np.ndarray]:
    """Samples at most ds apart along each piece (ds may be per piece; inf gives the ends only),
    with exact positions. Returns x, y, heading, curvature, s (from the start) and piece (index)."""
    return sample_arrays(np.array([p.k0 for p in pieces]), np.array([p.sigma for p in pieces]),
                         np.array([p.length for p in pieces]), np.array([p.reverse for p in pieces], bool), poses, ds)


def sample_arrays(k0: np.ndarray, sg: np.ndarray, ln: np.ndarray, back: np.ndarray, poses: np.ndarray,
                  ds) -> dict[str, np.ndarray]:
    """`sample_pieces` for pieces given as arrays of start curvature, sharpness, length and reverse."""
    counts = np.maximum(np.ceil(ln / np.broadcast_to(ds, ln.shape)), 1).astype(int)
    idx = np.repeat(np.arange(len(ln)), counts)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    local = (np.arange(counts.sum()) - np.repeat(first, counts)) * (ln / counts)[idx]
    dx, dy = _sampled_displacement(poses[:len(ln), 2], k0, sg, idx, np.where(back[idx], -local, local))
    starts = np.concatenate([[0.0], np.cumsum(ln)])
    x = np.append(poses[idx, 0] + dx, poses[-1, 0])
    y = np.append(poses[idx, 1] + dy, poses[-1, 1])
    heading = np.append(poses[idx, 2] + k0[idx] * local + 0.5 * sg[idx] * local**2, poses[-1, 2])
    curvature = np.append(k0[idx] + sg[idx] * local, k0[-1] + sg[-1] * ln[-1])
    s = np.append(starts[idx] + local, starts[-1])
    return {"x": x, "y": y, "heading": heading, "curvature": curvature, "s": s, "piece": np.append(idx, len(ln) - 1)}
