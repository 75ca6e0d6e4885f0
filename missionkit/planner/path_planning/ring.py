"""A closed continuous-curvature loop along a ring (a headland line, a field outline): a CC corner
turn tangent to both edges at every vertex, vertices merged or dropped where neighbouring corners
overlap, and corners that would cut outside the allowed area shifted inward or turned into loops.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np
import shapely
from scipy.special import fresnel
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from missionkit.planner.clothoid import Piece, cc_turn, chain, displacement, line, sample_pieces
from missionkit.planner.path_planning.connect import _clothoid_pair

CHECK_DS_M = 0.25
FIT_DS_M = 0.5
FINE_DS_M = 0.02
TOL_M = 1e-9
SHIFT_MARGIN_M = 1e-3
MAX_ROUNDS = 40
MAX_SHIFTS = 8
CUSP_RAD = math.pi - 1e-6
TWO_PI = 2 * math.pi

ClearanceFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


class RingInfeasible(ValueError):
    """No closed CC loop follows the ring: it is too small for the curvature limits."""


@dataclass(frozen=True)
class RingPath:
    """A closed loop ready to chain from `start` (x, y, heading), the middle of its longest straight.

    `corner_kinds` says, in driving order, how each corner is turned: "turn" (at a ring vertex),
    "merged" (at the meeting point of edges around several vertices), "shifted" (moved inward to stay
    inside) or "loop" (turned 360° - |θ| the other way). `corners` are those vertices, and
    `max_violation_m` the furthest a sample (0.25 m apart) lies outside the allowed area (or the
    largest value of the clearance function given instead).
    """

    start: tuple[float, float, float]
    pieces: tuple[Piece, ...]
    corner_kinds: tuple[str, ...]
    max_violation_m: float
    corners: tuple[tuple[float, float], ...] = ()

    @property
    def length(self) -> float:
        return sum(p.length for p in self.pieces)


@dataclass(frozen=True)
class Straight:
    """A straight stretch of a closed path: where it begins (pose), its length, and how far along the
    path from its start it begins (it may run on past the path's end into its first piece)."""

    start: tuple[float, float, float]
    length: float
    s_start: float


def allowed_violation(allowed: BaseGeometry) -> ClearanceFn:
    """The default clearance check: how far each sample (x, y, heading) lies outside `allowed` (0 inside).
    Its `segments(a, b)` gives the same for whole straight segments a -> b, exactly where they are inside,
    and `triangles(a, v, b)` whether each triangle lies inside (a corner turn from a to b tangent to
    the edges through v, turning towards v, lies in it)."""
    shapely.prepare(allowed)

    def violation(x: np.ndarray, y: np.ndarray, heading: np.ndarray) -> np.ndarray:
        out = np.zeros(len(x))
        inside = shapely.contains_xy(allowed, x, y)
        if not inside.all():
            out[~inside] = shapely.distance(allowed, shapely.points(x[~inside], y[~inside]))
        return out

    def segments(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out = np.zeros(len(a))
        inside = shapely.covers(allowed, shapely.linestrings(np.stack([a, b], axis=1)))
        for k in np.nonzero(~inside)[0]:
            out[k] = violation(*segment_points(a[k:k + 1], b[k:k + 1], FIT_DS_M)).max()
            if out[k] <= 1e-6:
                out[k] = violation(*segment_points(a[k:k + 1], b[k:k + 1], FINE_DS_M)).max()
        return out

    def triangles(a: np.ndarray, v: np.ndarray, b: np.ndarray) -> np.ndarray:
        return shapely.covers(allowed, shapely.polygons(np.stack([a, v, b, a], axis=1)))

    violation.segments = segments
    violation.triangles = triangles
    return violation


def segment_points(a: np.ndarray, b: np.ndarray, ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points at most ds apart along each segment a -> b (rows), ends included: x, y, heading."""
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    count = np.ceil(length / ds).astype(int) + 1
    idx = np.repeat(np.arange(len(a)), count)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    frac = (np.arange(int(count.sum())) - first[idx]) / np.maximum(count - 1, 1)[idx]
    pts = a[idx] + frac[:, None] * d[idx]
    return pts[:, 0], pts[:, 1], np.arctan2(d[:, 1], d[:, 0])[idx]


@dataclass(frozen=True, eq=False)
class _Geometry:
    """Edges and corners of a closed polyline: edge i runs from vertex i to vertex i+1; corner i
    turns by theta[i] from edge i-1 to edge i and its turn starts `tangent[i]` before the vertex."""

    unit: np.ndarray
    heading: np.ndarray
    length: np.ndarray
    theta: np.ndarray
    tangent: np.ndarray

    @property
    def slack(self) -> np.ndarray:
        """Straight left on each edge between the two corner turns (negative when they overlap)."""
        return self.length - self.tangent - np.concatenate([self.tangent[1:], self.tangent[:1]])


def _turn_angle(theta: float, loop: bool) -> float:
    return -math.copysign(TWO_PI - abs(theta), theta) if loop else theta


def _tangent(theta: np.ndarray, loop: np.ndarray, kappa: float, sigma: float) -> np.ndarray:
    """Distance from a vertex back to where its symmetric corner turn starts (and on to where it ends):
    the turn's midpoint projected on its chord, over cos(θ/2); negative for loops, which start past the
    vertex. Infinite at cusps."""
    a = np.abs(theta)
    looped = loop.any()
    phi = np.where(loop, TWO_PI - a, a) if looped else a
    tau = kappa**2 / (2 * sigma)
    ix, iy, _, _ = _clothoid_pair(kappa, sigma)
    c, s = np.cos(0.5 * phi), np.sin(0.5 * phi)
    proj = ix * c + iy * s + np.sin(0.5 * phi - tau) / kappa
    small = phi < 2 * tau
    if small.any():
        scale = math.sqrt(math.pi / sigma)
        fs, fc = fresnel(np.sqrt(phi[small] / sigma) / scale)
        proj[small] = scale * (fc * c[small] + fs * s[small])
    if looped:
        proj[loop] = -proj[loop]
    with np.errstate(divide="ignore"):
        tangent = proj / np.cos(0.5 * a)
    tangent[a >= CUSP_RAD] = np.inf
    return tangent


def _geometry(pts: np.ndarray, loop: np.ndarray, kappa: float, sigma: float) -> _Geometry:
    edge = np.concatenate([pts[1:], pts[:1]]) - pts
    length = np.hypot(edge[:, 0], edge[:, 1])
    unit = edge / length[:, None]
    heading = np.arctan2(unit[:, 1], unit[:, 0])
    theta = np.remainder(heading - np.concatenate([heading[-1:], heading[:-1]]) + math.pi, TWO_PI) - math.pi
    return _Geometry(unit, heading, length, theta, _tangent(theta, loop, kappa, sigma))


@lru_cache(maxsize=32)
def _entry_samples(kappa: float, sigma: float, ds: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples at most ds apart along the clothoid 0 -> kappa from the origin at heading 0, its end
    included: s and the position as x + iy."""
    s = np.linspace(0.0, kappa / sigma, int(math.ceil(kappa / sigma / ds)) + 1)
    x, y = displacement(0.0, 0.0, sigma, s)
    return s, x + 1j * y


def _turn_points(pts, loop, geo: _Geometry, corners, kappa: float, sigma: float,
                 ds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points at most about ds apart along the corner turns at `corners` (x, y, heading), all corners at
    once, in complex numbers: the first half of each turn sampled (entry clothoid, half the arc), the
    second half its mirror image across the perpendicular of the chord."""
    corners = np.asarray(corners, dtype=int)
    theta = geo.theta[corners]
    turn = np.where(loop[corners], -np.sign(theta) * (TWO_PI - np.abs(theta)), theta)
    corners, turn = corners[turn != 0], turn[turn != 0]
    if len(corners) == 0:
        return np.empty(0), np.empty(0), np.empty(0)
    a = np.abs(turn)[:, None]
    tau = kappa**2 / (2 * sigma)
    s, entry = _entry_samples(kappa, sigma, ds)
    end = np.minimum(np.sqrt(a / sigma), kappa / sigma)
    scale = math.sqrt(math.pi / sigma)
    fs, fc = fresnel(end / scale)
    joint = scale * (fc + 1j * fs)
    first = np.where(s > end, joint, entry)
    h_first = 0.5 * sigma * np.minimum(s, end) ** 2
    half_arc = np.maximum(a / 2 - tau, 0.0)
    m = int(math.ceil(float(half_arc.max()) / (kappa * ds))) + 1
    h_arc = np.minimum(a / 2, tau) + half_arc * (np.arange(m) / max(m - 1, 1))
    arc = joint + (np.exp(1j * h_arc) - np.exp(1j * h_arc[:, :1])) / (1j * kappa)
    half = np.hstack([first, arc])
    h = np.hstack([h_first, h_arc])
    u = np.exp(0.5j * a)
    mirrored = half - 2 * ((half - half[:, -1:]) * u.conj()).real * u
    z = np.hstack([half, mirrored])
    h = np.hstack([h, a - h])
    right = turn < 0
    z[right] = z[right].conj()
    h[right] = -h[right]
    h_in = geo.heading[corners - 1][:, None]
    start = pts[corners] - geo.tangent[corners, None] * geo.unit[corners - 1]
    z = (start[:, :1] + 1j * start[:, 1:]) + np.exp(1j * h_in) * z
    return z.real.ravel(), z.imag.ravel(), (h_in + h).ravel()


def _straight_segments(pts, geo: _Geometry, edges) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of the straight part of each edge in `edges` (none where corners overlap)."""
    edges = np.asarray(edges, dtype=int)
    nxt = (edges + 1) % len(pts)
    t0, t1 = geo.tangent[edges], geo.tangent[nxt]
    ok = np.isfinite(t0) & np.isfinite(t1) & (geo.length[edges] - t0 - t1 > 0)
    edges, nxt = edges[ok], nxt[ok]
    unit = geo.unit[edges]
    return pts[edges] + t0[ok, None] * unit, pts[nxt] - t1[ok, None] * unit


def _window(n: int, first: int, last: int, pad: int = 4) -> tuple[np.ndarray, int]:
    """Indices of a window `pad` vertices either side of corners first..last (whole ring when small)
    and the window position of `first`: enough that the window's own wrap-around leaves their turns
    and straights alone."""
    if n < last - first + 2 * pad + 2:
        return np.arange(n), first % n
    return np.arange(first - pad, last + pad + 1) % n, pad


@dataclass(frozen=True)
class _Candidate:
    """A change to the polyline: `count` vertices from i + `first` replaced by `pts` (with their kinds,
    origins and shift records); `around` the corners whose turns change and `chord` a new shortcut
    edge to check whole, both indexed from the first new vertex."""

    area: float
    first: int
    count: int
    pts: list
    kinds: list
    origins: list
    shifts: list
    around: range
    chord: int | None


def _meet(p: np.ndarray, u: np.ndarray, q: np.ndarray, w: np.ndarray, back_p: float = 0.0,
          back_q: float = 0.0) -> np.ndarray | None:
    """Where the line through p along u meets the line through q along w: ahead of p and behind q
    (the two edges extended), or, up to `back_p` behind p and `back_q` ahead of q, on the edges
    themselves (a hook of the ring cut off, both edges kept on their lines). None otherwise."""
    denom = u[0] * w[1] - u[1] * w[0]
    if abs(denom) <= 1e-9:
        return None
    d = q - p
    a = (d[0] * w[1] - d[1] * w[0]) / denom
    b = (u[0] * d[1] - u[1] * d[0]) / denom
    return p + a * u if a > 1e-9 - back_p and b > 1e-9 - back_q else None


class _Ring:
    """The working polyline: vertices, how each corner is turned, where it was before any shift, and
    how often it has been shifted."""

    def __init__(self, pts: np.ndarray, allowed_left: bool, violation: ClearanceFn, kappa: float, sigma: float):
        self.pts = pts
        self.kinds = ["turn"] * len(pts)
        self.origin = pts.copy()
        self.shifts = np.zeros((len(pts), 4))
        self.left = 1.0 if allowed_left else -1.0
        self.violation = violation
        self.kappa, self.sigma = kappa, sigma
        self._fine: dict[bytes, float] = {}

    @property
    def loop(self) -> np.ndarray:
        return np.array([k == "loop" for k in self.kinds], dtype=bool)

    def geometry(self) -> _Geometry:
        return _geometry(self.pts, self.loop, self.kappa, self.sigma)

    def local_violation(self, pts: np.ndarray, loop: np.ndarray, corners: range, chord: int | None = None,
                        outward_too: bool = False, ds: float = FIT_DS_M) -> float:
        """Worst violation of the turns at `corners` (only the inward-cutting ones unless `outward_too`),
        of the straights beside them and of the whole of edge `chord` (a new shortcut between two
        vertices), over the closed polyline `pts` or a `_window` of it: turns sampled ds apart, straights
        whole when the clearance check can take segments, else FINE_DS_M apart (a straight can clip a
        reflex point of the boundary between coarser samples). When the straights already leave, that
        is all it reports (a lower bound: the turns are not sampled)."""
        n = len(pts)
        geo = _geometry(pts, loop, self.kappa, self.sigma)
        corners = [c % n for c in corners]
        checked = [c for c in corners if math.isfinite(geo.tangent[c])
                   and (outward_too or loop[c] or geo.theta[c] * self.left >= 0)]
        edges = sorted({(c - 1) % n for c in corners} | set(corners))
        a, b = _straight_segments(pts, geo, edges)
        if chord is not None:
            a = np.vstack([a, pts[chord % n]])
            b = np.vstack([b, pts[(chord + 1) % n]])
        worst = 0.0
        if len(a):
            segments = getattr(self.violation, "segments", None)
            if segments is not None:
                worst = float(segments(a, b).max())
            else:
                x, y, h = segment_points(a, b, FIT_DS_M)
                worst = float(self.violation(x, y, h).max())
                if worst <= 1e-6:
                    worst = float(self.violation(*segment_points(a, b, FINE_DS_M)).max())
        if worst > 1e-6 or not checked:
            return worst
        triangles = getattr(self.violation, "triangles", None)
        if triangles is not None:
            plain = [c for c in checked if not loop[c] and geo.theta[c] != 0]
            if plain:
                corner = pts[plain]
                t = geo.tangent[plain, None]
                covered = triangles(corner - t * geo.unit[np.array(plain) - 1], corner, corner + t * geo.unit[plain])
                checked = [c for c in checked if c not in {k for k, ok in zip(plain, covered) if ok}]
            if not checked:
                return worst
        tx, ty, th = _turn_points(pts, loop, geo, checked, self.kappa, self.sigma, ds)
        return max(worst, float(self.violation(tx, ty, th).max())) if len(tx) else worst

    def _candidates(self, i: int, geo: _Geometry) -> list[_Candidate]:
        """Ways to clear the overlap on edge i (vertices i, i+1), least area changed first: the meeting
        point of the outer edges, either vertex dropped, both dropped, and a dropped reflex vertex
        whose shortcut is moved in to pass through it (sliding its ends along the edges beyond)."""
        n = len(self.pts)
        j = (i + 1) % n
        q = self.pts[np.arange(i - 2, i + 4) % n]
        u_before, u_after = geo.unit[(i - 1) % n], geo.unit[j]
        out = []
        x = _meet(q[2], u_before, q[3], u_after, float(geo.length[(i - 1) % n]), float(geo.length[j]))
        if x is not None:
            out.append(_Candidate(_area(np.array([q[2], x, q[3]])), 0, 2, [x], ["merged"], [x], [np.zeros(4)],
                                  range(-1, 2), None))
        keep_j = (self.kinds[j], self.origin[j], self.shifts[j])
        keep_i = (self.kinds[i], self.origin[i], self.shifts[i])
        out.append(_Candidate(_area(q[1:4]), 0, 2, [q[3]], [keep_j[0]], [keep_j[1]], [keep_j[2]], range(-1, 1), -1))
        out.append(_Candidate(_area(q[2:5]), 0, 2, [q[2]], [keep_i[0]], [keep_i[1]], [keep_i[2]], range(0, 2), 0))
        if n > 4:
            out.append(_Candidate(_area(q[1:5]), 0, 2, [], [], [], [], range(-1, 1), -1))
        if n > 5:
            for d in (i, j):
                if geo.theta[d] * self.left < 0:
                    c = self._through_dent(d, i)
                    if c is not None:
                        out.append(c)
        out.sort(key=lambda c: c.area)
        return out

    def _through_dent(self, d: int, i: int, reach: int = 8) -> _Candidate | None:
        """Reflex vertex d dropped, its shortcut moved in to pass through it: the line through d parallel
        to the chord of its neighbours replaces every vertex on the outer side of it, between the two
        places it crosses the polyline (at most `reach` vertices either way)."""
        n = len(self.pts)
        pts = self.pts
        direction = pts[(d + 1) % n] - pts[(d - 1) % n]

        def side(k: int) -> float:
            v = pts[k % n] - pts[d]
            return self.left * (direction[0] * v[1] - direction[1] * v[0])

        back, ahead = d - 1, d + 1
        while side(back) <= 1e-9:
            back -= 1
            if d - back > reach:
                return None
        while side(ahead) <= 1e-9:
            ahead += 1
            if ahead - d > reach:
                return None
        if ahead - back >= n - 1:
            return None
        ends = []
        for inner, outer in ((back, back + 1), (ahead, ahead - 1)):
            a, b = side(inner), side(outer)
            ends.append(pts[inner % n] + a / (a - b) * (pts[outer % n] - pts[inner % n]))
        replaced = pts[np.arange(back + 1, ahead) % n]
        area = _area(np.vstack([ends[0], replaced, ends[1]]))
        return _Candidate(area, back + 1 - i, ahead - back - 1, ends, ["merged"] * 2, ends, [np.zeros(4)] * 2,
                          range(-1, 3), 0)

    def fit(self) -> _Geometry:
        """Merge or drop vertices until every pair of neighbouring corner turns fits on its edge: of the
        `_candidates`, the one that changes the least area while staying inside (or, if none does, the
        one that leaves it least)."""
        while True:
            geo = self.geometry()
            slack = geo.slack
            i = int(np.argmin(slack))
            if slack[i] >= -TOL_M:
                return geo
            n = len(self.pts)
            if n <= 3:
                raise RingInfeasible(f"the ring is too small for corner turns at curvature {self.kappa:.3f} 1/m")
            loop_all = self.loop
            best = None
            for c in self._candidates(i, geo):
                rest = np.arange(i + c.first + c.count, i + c.first + n) % n
                pts = np.vstack([np.reshape(c.pts, (-1, 2)), self.pts[rest]])
                loop = np.concatenate([np.array([k == "loop" for k in c.kinds], dtype=bool), loop_all[rest]])
                win, first = _window(len(pts), c.around.start, c.around.stop - 1)
                offset = first - c.around.start
                v = self.local_violation(pts[win], loop[win], range(c.around.start + offset, c.around.stop + offset),
                                         None if c.chord is None else c.chord + offset)
                if best is None or v < best[0]:
                    best = (v, pts, c.kinds + [self.kinds[k] for k in rest],
                            np.vstack([np.reshape(c.origins, (-1, 2)), self.origin[rest]]),
                            np.vstack([np.reshape(c.shifts, (-1, 4)), self.shifts[rest]]))
                if v <= 1e-6:
                    break
            _, self.pts, self.kinds, self.origin, self.shifts = best

    def corner_violation(self, k: int, loop_it: bool = False, ds: float = CHECK_DS_M) -> tuple[float, _Geometry, int]:
        """Violation of corner k's turn and the straights beside it, with the geometry of the window
        around it and k's place in that window."""
        win, pos = _window(len(self.pts), k, k)
        loop = self.loop[win]
        loop[pos] = loop_it or loop[pos]
        pts = self.pts[win]
        v = self.local_violation(pts, loop, range(pos, pos + 1), outward_too=True, ds=ds)
        return v, _geometry(pts, loop, self.kappa, self.sigma), pos

    def fine_turn_violation(self, k: int, geo: _Geometry) -> float:
        """Violation of corner k's turn sampled FINE_DS_M apart: an outward-cutting turn passes close to
        a reflex point of the boundary, which coarser samples can straddle. Cached on the three vertices
        that fix the turn."""
        n = len(self.pts)
        key = self.pts[np.arange(k - 1, k + 2) % n].tobytes()
        if key not in self._fine:
            x, y, h = _turn_points(self.pts, self.loop, geo, [k], self.kappa, self.sigma, FINE_DS_M)
            self._fine[key] = float(self.violation(x, y, h).max()) if len(x) else 0.0
        return self._fine[key]

    def settle(self, k: int, seen: float, geo: _Geometry) -> None:
        """Keep corner k, seen `seen` m outside, inside: shift its vertex towards the allowed side along
        the bisector, by a secant step on the violation against the distance moved (a few rounds may be
        needed); once MAX_SHIFTS shifts have not been enough for an outward-cutting corner, loop it the
        other way round at its original place if that leaves less outside (a shift, when it works, is
        always the shorter). `shifts[k]` holds: how many shifts, the distance moved before the last one
        and the violation seen then, the distance moved so far."""
        count, d_prev, v_prev, moved = self.shifts[k]
        bisector = geo.unit[k] - geo.unit[k - 1]
        if math.hypot(*bisector) < 1e-12:
            return
        outward = geo.theta[k] * self.left < 0
        if count < MAX_SHIFTS:
            slope = math.cos(abs(geo.theta[k]) / 2)
            if count > 0 and v_prev > seen:
                slope = max((v_prev - seen) / (moved - d_prev), 0.2 * slope)
            step = seen / slope + SHIFT_MARGIN_M + self.kappa * CHECK_DS_M**2 / 8
            inward = (-1.0 if outward else 1.0) * bisector / math.hypot(*bisector)
            self.pts = self.pts.copy()
            self.pts[k] = self.pts[k] + step * inward
            self.kinds[k] = "shifted"
            self.shifts[k, 1:] = moved, seen, moved + step
        elif outward:
            shifted = self.pts[k].copy()
            self.pts = self.pts.copy()
            self.pts[k] = self.origin[k]
            v_loop, _, _ = self.corner_violation(k, loop_it=True)
            if v_loop < seen:
                self.kinds[k] = "loop"
            else:
                self.pts[k] = shifted
        self.shifts[k, 0] += 1

    def assemble(self, geo: _Geometry) -> tuple[tuple[float, float, float], list[Piece], np.ndarray, np.ndarray]:
        """The loop from the middle of the longest straight: start pose, pieces, the corner (in driving
        order, -1 on straights) each piece belongs to, and the vertex index of each corner in driving order."""
        n = len(self.pts)
        loop = self.loop
        straight = np.maximum(geo.slack, 0.0)
        i0 = int(np.argmax(straight))
        mid = self.pts[i0] + (geo.tangent[i0] + 0.5 * straight[i0]) * geo.unit[i0]
        pieces = line(0.5 * straight[i0])
        owner = [-1] * len(pieces)
        order = (i0 + 1 + np.arange(n)) % n
        for m, k in enumerate(order):
            turn = cc_turn(_turn_angle(float(geo.theta[k]), bool(loop[k])), self.kappa, self.sigma)
            run = line(0.5 * straight[k] if k == i0 else straight[k])
            pieces += turn + run
            owner += [m] * len(turn) + [-1] * len(run)
        start = (float(mid[0]), float(mid[1]), float(geo.heading[i0]))
        return start, pieces, np.array(owner), order


def _area(poly: np.ndarray) -> float:
    pts = poly.tolist()
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1])))


def _clean(ring_xy) -> np.ndarray:
    """Vertices without repeats, closing duplicates or straight-through points."""
    pts = np.asarray(ring_xy, dtype=float).reshape(-1, 2)
    while len(pts) > 1 and np.hypot(*(pts[0] - pts[-1])) < 1e-9:
        pts = pts[:-1]
    keep = np.hypot(*(pts - np.roll(pts, 1, axis=0)).T) >= 1e-9
    pts = pts[keep]
    while len(pts) >= 3:
        a, b = np.roll(pts, 1, axis=0) - pts, np.roll(pts, -1, axis=0) - pts
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        dot = (a * b).sum(axis=1)
        through = (np.abs(cross) <= 1e-12 * np.hypot(*a.T) * np.hypot(*b.T)) & (dot < 0)
        if not through.any():
            break
        pts = pts[~through]
    if len(pts) < 3:
        raise RingInfeasible("a ring needs at least 3 distinct, non-collinear vertices")
    return pts


def _loop_violation(start, pieces: list[Piece], owner: np.ndarray, violation: ClearanceFn) -> tuple[np.ndarray, np.ndarray, float]:
    """A loop's violations: on its corner turns, sampled CHECK_DS_M apart (the corner of each sample
    and its value), and the worst of its straights, whole when the check takes segments."""
    smp = _sample(start, pieces, CHECK_DS_M)
    corner_of = owner[smp["piece"]]
    turn = corner_of >= 0
    v = violation(smp["x"][turn], smp["y"][turn], smp["heading"][turn])
    poses = chain(pieces, *start)
    flat = np.flatnonzero((owner < 0) & (np.array([p.length for p in pieces]) > 0))
    a, b = poses[flat, :2], poses[flat + 1, :2]
    segments = getattr(violation, "segments", None)
    if not len(flat):
        straights = 0.0
    elif segments is not None:
        straights = float(segments(a, b).max())
    else:
        x, y, h = segment_points(a, b, CHECK_DS_M)
        straights = float(violation(x, y, h).max())
    return corner_of[turn], v, straights


def _sample(start, pieces: list[Piece], ds: float) -> dict[str, np.ndarray]:
    return sample_pieces(pieces, chain(pieces, *start), ds)


def simplified_ring(ring_xy: np.ndarray, tolerance_m: float) -> np.ndarray:
    """The ring shrunk by `tolerance_m` and simplified (Douglas-Peucker) by as much, in the same
    orientation: it lies inside the ring's polygon, at most 2·tolerance_m from its outline, with the
    kinks smaller than the tolerance gone."""
    pts = _clean(ring_xy)
    poly = Polygon(pts)
    inner = poly.buffer(-tolerance_m, join_style="mitre")
    if inner.is_empty:
        raise RingInfeasible(f"the ring shrunk by {tolerance_m} m is empty")
    if isinstance(inner, MultiPolygon):
        inner = max(inner.geoms, key=lambda g: g.area)
    out = np.asarray(inner.simplify(tolerance_m, preserve_topology=True).exterior.coords)[:-1]
    return out if Polygon(out).exterior.is_ccw == poly.exterior.is_ccw else out[::-1]


def ring_path(ring_xy: np.ndarray, allowed: BaseGeometry, kappa: float, sigma: float,
              clearance_fn: ClearanceFn | None = None, simplify_m: float = 0.0) -> RingPath:
    """A closed CC loop along the closed polyline `ring_xy` (k, 2), driven in its vertex order, that keeps
    its samples inside `allowed`: a symmetric CC turn tangent to both edges at each vertex; vertices merged
    where corner turns overlap; corners cutting outside shifted inward (or looped when a shift cannot stay
    inside). `clearance_fn(x, y, heading)`, if given, replaces the check against `allowed`: metres by
    which each sample is out of bounds (0 when clear). `simplify_m` > 0 first replaces the ring by its
    `simplified_ring` (fewer, smoother corners, up to 2·simplify_m further in). Raises RingInfeasible
    for rings too small to turn in."""
    pts = _clean(simplified_ring(ring_xy, simplify_m) if simplify_m > 0 else ring_xy)
    signed = 0.5 * float(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1)))
    violation = clearance_fn if clearance_fn is not None else allowed_violation(allowed)
    ring = _Ring(pts, signed > 0, violation, kappa, sigma)
    for _ in range(MAX_ROUNDS):
        geo = ring.fit()
        start, pieces, owner, order = ring.assemble(geo)
        corner_of, v, straights = _loop_violation(start, pieces, owner, violation)
        worst = np.zeros(len(order))
        np.maximum.at(worst, corner_of, v)
        loop = ring.loop
        for m, k in enumerate(order):
            if worst[m] <= TOL_M and geo.theta[k] * ring.left < 0 and not loop[k]:
                worst[m] = ring.fine_turn_violation(int(k), geo)
        todo = [(int(order[m]), float(worst[m])) for m in np.nonzero(worst > TOL_M)[0]]
        todo = [(k, seen) for k, seen in todo if not loop[k] and ring.shifts[k, 0] <= MAX_SHIFTS]
        if not todo:
            break
        for k, seen in todo:
            ring.settle(k, seen, geo)
    else:
        geo = ring.fit()
        start, pieces, owner, order = ring.assemble(geo)
        _, v, straights = _loop_violation(start, pieces, owner, violation)
    return RingPath(start, tuple(pieces), tuple(ring.kinds[k] for k in order), max(float(v.max(initial=0.0)), straights),
                    tuple((float(ring.pts[k, 0]), float(ring.pts[k, 1])) for k in order))


def ring_path_longest_straight(path: RingPath) -> Straight:
    """The longest straight of a closed path (joining its last and first pieces when both are straight,
    and preferring that one on ties: a ring path starts in the middle of its longest straight), e.g.
    where to change lanes to the next ring."""
    pieces = list(path.pieces)
    poses = chain(pieces, *path.start)
    straight = np.array([p.k0 == 0 and p.sigma == 0 for p in pieces])
    ln = np.array([p.length for p in pieces])
    s0 = np.concatenate([[0.0], np.cumsum(ln)])
    runs: list[tuple[float, int, int]] = []
    i = 0
    while i < len(pieces):
        if straight[i]:
            j = i
            while j + 1 < len(pieces) and straight[j + 1]:
                j += 1
            runs.append((float(ln[i:j + 1].sum()), i, j))
            i = j + 1
        else:
            i += 1
    if not runs:
        x, y, h = path.start
        return Straight((x, y, h), 0.0, 0.0)
    if len(runs) > 1 and runs[0][1] == 0 and runs[-1][2] == len(pieces) - 1:
        first, last = runs.pop(0), runs.pop()
        runs.insert(0, (first[0] + last[0], last[1], first[2]))
    length, i, _ = max(runs, key=lambda r: round(r[0], 9))
    x, y, h = poses[i]
    return Straight((float(x), float(y), math.remainder(float(h), TWO_PI)), length, float(s0[i]))
