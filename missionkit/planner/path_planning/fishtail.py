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


def _swath(a: np.ndarray, b: np.ndarray, width: float):
    """The strip a fleet `width` wide works driving straight from a to b."""
    if np.hypot(*(b - a)) < 1e-9:
        return shapely.Polygon()
    return shapely.LineString([a, b]).buffer(width / 2, cap_style="flat")


def _vertex_distances(ta: np.ndarray, ua: np.ndarray, tb: np.ndarray, ub: np.ndarray) -> tuple[float, float]:
    """Distances from ta forward along ua and from tb back along ub to where the two lines meet."""
    m = np.column_stack([ua, ub])
    if abs(np.linalg.det(m)) < 1e-9:
        return 0.0, 0.0
    t, u = np.linalg.solve(m, tb - ta)
    return max(float(t), 0.0), max(float(u), 0.0)


def _straight_run(pieces: tuple[Piece, ...], first: int, step: int) -> float:
    """Length of the straight pieces from index `first` on, walking by `step` (+1 ahead, -1 back)."""
    total, i = 0.0, first
    while 0 <= i < len(pieces) and pieces[i].k0 == 0 and pieces[i].sigma == 0 and not pieces[i].reverse:
        total += pieces[i].length
        i += step
    return total


def fishtail(pieces: tuple[Piece, ...], poses: np.ndarray, c: Corner, clearance, width_m: float, run_m: float):
    """The fishtail that replaces corner `c`: (pieces, area it works that the curve does not, m²),
    or None where the corner leaves no room for one. The turn, idle, is entered and left at the turn
    speed: the fleet backs `run_m` further than it came and drives on `run_m` past the turn before it
    backs into the next edge, so it speeds up and slows down on straights only."""
    if _straight_run(pieces, c.first - 1, -1) < run_m or _straight_run(pieces, c.last + 1, 1) < run_m:
        return None
    ta, tb = poses[c.first], poses[c.last + 1]
    ua = np.array([math.cos(ta[2]), math.sin(ta[2])])
    ub = np.array([math.cos(tb[2]), math.sin(tb[2])])
    to_a, to_b = _vertex_distances(ta[:2], ua, tb[:2], ub)
    a = reach(clearance, ta, 1.0, to_a + width_m)
    b_most = reach(clearance, tb, -1.0, to_b + width_m)
    if a < MIN_SPUR_M:
        return None
    spur_a = _swath(ta[:2], ta[:2] + a * ua, width_m)
    turn = list(pieces[c.first:c.last + 1])
    smp = sample_pieces(turn, chain(turn, *ta), CURVE_DS_M)
    curve = shapely.LineString(np.column_stack([smp["x"], smp["y"]])).buffer(width_m / 2, cap_style="flat")
    best_b = 0.0
    tries = np.linspace(0.0, b_most, B_TRIES)[1:]
    tries = tries[tries >= 1e-9]
    if len(tries):
        tails = tb[:2] - tries[:, None] * ub
        lines = shapely.linestrings(np.stack([tails, np.broadcast_to(tb[:2], tails.shape)], axis=1))
        spurs_b = shapely.buffer(lines, width_m / 2, cap_style="flat")
        score = tries * width_m - 2 * shapely.area(shapely.intersection(spurs_b, spur_a))
        k = int(np.argmax(score))
        best_b = float(tries[k]) if score[k] > 0 else 0.0
    spurs = shapely.union(spur_a, _swath(tb[:2] - best_b * ub, tb[:2], width_m))
    gain = float(spurs.difference(curve).area)
    out = [Piece(0.0, 0.0, a), Piece(0.0, 0.0, a + run_m, reverse=True)]
    out += [Piece(0.0, 0.0, run_m, idle=True)] if run_m > 0 else []
    out += [Piece(p.k0, p.sigma, p.length, idle=True) for p in turn]
    if best_b >= MIN_SPUR_M:
        out += [Piece(0.0, 0.0, run_m, idle=True)] if run_m > 0 else []
        out += [Piece(0.0, 0.0, run_m + best_b, reverse=True), Piece(0.0, 0.0, best_b)]
    return tuple(out), gain


def with_fishtails(start: tuple[float, float, float], pieces: tuple[Piece, ...], clearance, width_m: float,
                   min_gain_m2: float, run_m: float = 0.0) -> tuple[tuple[Piece, ...], int]:
    """A headland loop (pieces chained from `start`, the field on the left) with every left corner of
    at least MIN_DEFLECTION_RAD that a fishtail works `min_gain_m2` more of turned into one; and how
    many were. `clearance(x, y, heading)` > 0 where a robot of the fleet would leave its room;
    `run_m` the straight the fleet needs to reach its turn speed from rest."""
    poses = chain(list(pieces), *start)
    out: list[Piece] = []
    done, at = 0, 0
    for c in corners(pieces):
        if c.deflection_rad < MIN_DEFLECTION_RAD:
            continue
        found = fishtail(pieces, poses, c, clearance, width_m, run_m)
        if found is None or found[1] < min_gain_m2:
            continue
        out += list(pieces[at:c.first]) + list(found[0])
        at = c.last + 1
        done += 1
    out += list(pieces[at:])
    return tuple(out), done
