"""Fishtail corners for headland rounds: where the formation's CC corner turn cuts off a tip of the
field, the fleet drives on into the corner, backs out, turns with the implement up and backs into
the next edge before working along it. Every reverse is a straight, so the robots stay side by side."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from missionkit.planner.clothoid import Piece, chain, sample_pieces

MIN_DEFLECTION_RAD = math.radians(30.0)
REACH_DS_M = 0.1
REACH_TOL_M = 1e-9
MIN_SPUR_M = 0.2
B_TRIES = 12
CURVE_DS_M = 0.25


@dataclass(frozen=True)
class Corner:
    """A corner turn of a loop: pieces first..last (inclusive) are curved, the ones around them straight."""

    first: int
    last: int
    deflection_rad: float


def corners(pieces: tuple[Piece, ...]) -> list[Corner]:
    """The loop's corner turns: maximal runs of curved pieces with a straight on either side."""
    curved = [p.k0 != 0 or p.sigma != 0 for p in pieces]
    out, i = [], 0
    while i < len(pieces):
        if not curved[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(pieces) and curved[j + 1]:
            j += 1
        if i > 0 and j + 1 < len(pieces):
            out.append(Corner(i, j, float(sum(p.turn for p in pieces[i:j + 1]))))
        i = j + 1
    return out


def reach(clearance, pose: np.ndarray, sign: float, longest: float) -> float:
    """How far the fleet centre can drive straight from `pose` (forwards for sign +1, backwards for
    -1, heading kept) with every robot clear, up to `longest`."""
    if longest <= 0:
        return 0.0
    d = np.arange(0.0, longest + REACH_DS_M / 2, REACH_DS_M)
    x = pose[0] + sign * d * math.cos(pose[2])
    y = pose[1] + sign * d * math.sin(pose[2])
    h = np.full(len(d), pose[2])
    first_over = getattr(clearance, "first_over", None)
    if first_over is not None:
        bad = first_over(x, y, h, REACH_TOL_M)
    else:
        over = np.flatnonzero(clearance(x, y, h) > REACH_TOL_M)
        bad = int(over[0]) if len(over) else None
    if bad is None:
        return float(d[-1])
    return float(d[bad - 1]) if bad > 0 else 0.0


def _vertex_distances(ta: np.ndarray, ua: np.ndarray, tb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, distances from ta forward along ua and from tb back along ub to where the two lines
    meet (0 where they are parallel, or where the meeting point lies behind)."""
    m = np.stack([ua, ub], axis=2)
    t, u = np.zeros(len(ta)), np.zeros(len(ta))
    ok = np.abs(np.linalg.det(m)) >= 1e-9
    if ok.any():
        tu = np.linalg.solve(m[ok], (tb - ta)[ok][..., None])[..., 0]
        t[ok], u[ok] = np.maximum(tu[:, 0], 0.0), np.maximum(tu[:, 1], 0.0)
    return t, u


def _straight_run(pieces: tuple[Piece, ...], first: int, step: int) -> float:
    """Length of the straight pieces from index `first` on, walking by `step` (+1 ahead, -1 back)."""
    total, i = 0.0, first
    while 0 <= i < len(pieces) and pieces[i].k0 == 0 and pieces[i].sigma == 0 and not pieces[i].reverse:
        total += pieces[i].length
        i += step
    return total


def _reaches(clearance, poses: list[np.ndarray], signs: list[float], longest: list[float]) -> list[float]:
    """`reach` from each of `poses`, all rays measured in one clearance call where the check takes
    runs of samples (`first_overs`)."""
    first_overs = getattr(clearance, "first_overs", None)
    if first_overs is None:
        return [reach(clearance, p, g, m) for p, g, m in zip(poses, signs, longest)]
    out = [0.0] * len(poses)
    rays = [k for k, m in enumerate(longest) if m > 0]
    if not rays:
        return out
    ds = [np.arange(0.0, longest[k] + REACH_DS_M / 2, REACH_DS_M) for k in rays]
    xs = [poses[k][0] + signs[k] * d * math.cos(poses[k][2]) for k, d in zip(rays, ds)]
    ys = [poses[k][1] + signs[k] * d * math.sin(poses[k][2]) for k, d in zip(rays, ds)]
    hs = [np.full(len(d), poses[k][2]) for k, d in zip(rays, ds)]
    bad = first_overs(np.concatenate(xs), np.concatenate(ys), np.concatenate(hs), [len(d) for d in ds], REACH_TOL_M)
    for k, d, b in zip(rays, ds, bad.tolist()):
        out[k] = float(d[-1]) if b < 0 else (float(d[b - 1]) if b > 0 else 0.0)
    return out


def fishtails(pieces: tuple[Piece, ...], poses: np.ndarray, cs: list[Corner], clearance, width_m: float,
              run_m: float) -> list[tuple[tuple[Piece, ...], float] | None]:
    """The fishtail that replaces each corner of `cs`: (pieces, area it works that the curve does
    not, m²), or None where the corner leaves no room for one; all corners at once (each on its
    own, from the loop as it is). The turn, idle, is entered and left at the turn speed: the fleet
    backs `run_m` further than it came and drives on `run_m` past the turn before it backs into the
    next edge, so it speeds up and slows down on straights only."""
    out: list[tuple[tuple[Piece, ...], float] | None] = [None] * len(cs)
    room = [i for i, c in enumerate(cs)
            if _straight_run(pieces, c.first - 1, -1) >= run_m and _straight_run(pieces, c.last + 1, 1) >= run_m]
    if not room:
        return out
    ta, tb = poses[[cs[i].first for i in room]], poses[[cs[i].last + 1 for i in room]]
    ua = np.array([[math.cos(h), math.sin(h)] for h in ta[:, 2].tolist()])
    ub = np.array([[math.cos(h), math.sin(h)] for h in tb[:, 2].tolist()])
    to_a, to_b = _vertex_distances(ta[:, :2], ua, tb[:, :2], ub)
    k = len(room)
    reached = _reaches(clearance, list(ta) + list(tb), [1.0] * k + [-1.0] * k,
                       [float(t) + width_m for t in to_a] + [float(t) + width_m for t in to_b])
    a, b_most = np.array(reached[:k]), np.array(reached[k:])
    keep = np.flatnonzero(a >= MIN_SPUR_M)
    if not len(keep):
        return out
    room = [room[j] for j in keep]
    ta, tb, ua, ub, a, b_most = ta[keep], tb[keep], ua[keep], ub[keep], a[keep], b_most[keep]
    spur_a = shapely.buffer(shapely.linestrings(np.stack([ta[:, :2], ta[:, :2] + a[:, None] * ua], axis=1)),
                            width_m / 2, cap_style="flat")
    turns = [list(pieces[cs[i].first:cs[i].last + 1]) for i in room]
    chains = [chain(turn, *t) for turn, t in zip(turns, ta)]
    every = [p for turn in turns for p in turn]
    smp = sample_pieces(every, np.vstack([ch[:-1] for ch in chains] + [chains[-1][-1:]]), CURVE_DS_M)
    corner_of = np.repeat(np.arange(len(turns)), [len(turn) for turn in turns])[smp["piece"][:-1]]
    cut = np.searchsorted(corner_of, np.arange(len(turns)), side="right")
    ends = np.array([ch[-1, :2] for ch in chains])
    cx = np.insert(smp["x"][:-1], cut, ends[:, 0])
    cy = np.insert(smp["y"][:-1], cut, ends[:, 1])
    curve = shapely.buffer(shapely.linestrings(cx, cy, indices=np.insert(corner_of, cut, np.arange(len(turns)))),
                           width_m / 2, cap_style="flat")
    tries = [np.linspace(0.0, float(m), B_TRIES)[1:] for m in b_most]
    tries = [t[t >= 1e-9] for t in tries]
    best_b = np.zeros(len(room))
    owner = np.repeat(np.arange(len(room)), [len(t) for t in tries])
    if len(owner):
        flat = np.concatenate(tries)
        tails = tb[owner, :2] - flat[:, None] * ub[owner]
        lines = shapely.linestrings(np.stack([tails, tb[owner, :2]], axis=1))
        spurs_b = shapely.buffer(lines, width_m / 2, cap_style="flat")
        score = flat * width_m - 2 * shapely.area(shapely.intersection(spurs_b, spur_a[owner]))
        at = 0
        for j, t in enumerate(tries):
            if len(t):
                m = at + int(np.argmax(score[at:at + len(t)]))
                best_b[j] = float(flat[m]) if score[m] > 0 else 0.0
            at += len(t)
    tails = tb[:, :2] - best_b[:, None] * ub
    lengths = np.hypot(*(tb[:, :2] - tails).T)
    spur_b = np.array([shapely.Polygon()] * len(room), dtype=object)
    some = lengths >= 1e-9
    if some.any():
        spur_b[some] = shapely.buffer(shapely.linestrings(np.stack([tails[some], tb[some, :2]], axis=1)), width_m / 2,
                                      cap_style="flat")
    gains = shapely.area(shapely.difference(shapely.union(spur_a, spur_b), curve))
    for j, i in enumerate(room):
        aj, bj = float(a[j]), float(best_b[j])
        tail = [Piece(0.0, 0.0, aj), Piece(0.0, 0.0, aj + run_m, reverse=True)]
        tail += [Piece(0.0, 0.0, run_m, idle=True)] if run_m > 0 else []
        tail += [Piece(p.k0, p.sigma, p.length, idle=True) for p in turns[j]]
        if bj >= MIN_SPUR_M:
            tail += [Piece(0.0, 0.0, run_m, idle=True)] if run_m > 0 else []
            tail += [Piece(0.0, 0.0, run_m + bj, reverse=True), Piece(0.0, 0.0, bj)]
        out[i] = (tuple(tail), float(gains[j]))
    return out


def with_fishtails(start: tuple[float, float, float], pieces: tuple[Piece, ...], clearance, width_m: float,
                   min_gain_m2: float, run_m: float = 0.0) -> tuple[tuple[Piece, ...], int]:
    """A headland loop (pieces chained from `start`, the field on the left) with every left corner of
    at least MIN_DEFLECTION_RAD that a fishtail works `min_gain_m2` more of turned into one; and how
    many were. `clearance(x, y, heading)` > 0 where a robot of the fleet would leave its room;
    `run_m` the straight the fleet needs to reach its turn speed from rest."""
    poses = chain(list(pieces), *start)
    sharp = [c for c in corners(pieces) if c.deflection_rad >= MIN_DEFLECTION_RAD]
    out: list[Piece] = []
    done, at = 0, 0
    for c, found in zip(sharp, fishtails(pieces, poses, sharp, clearance, width_m, run_m)):
        if found is None or found[1] < min_gain_m2:
            continue
        out += list(pieces[at:c.first]) + list(found[0])
        at = c.last + 1
        done += 1
    out += list(pieces[at:])
    return tuple(out), done
