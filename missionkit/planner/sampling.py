"""A route of legs (pieces chained from a pose, each of one segment kind) sampled into the virtual
robot's trajectory: exact positions (Fresnel), speed within the acceleration limit, time stamps."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from missionkit.planner.clothoid import Piece, chain, line, sample_pieces
from missionkit.planner.speed import ramp_length, speed_profile, time_stamps
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

CURVE_DS_M = 0.1
RAMP_DS_M = 0.25
MIN_CUT_M = 1e-3


@dataclass(frozen=True)
class Leg:
    """Pieces driven from `start` (x, y, heading), all of one segment kind; `marks` are arc lengths
    along the leg's straights where a sample must fall (where a robot starts or stops working)."""

    kind: str
    start: tuple[float, float, float]
    pieces: tuple[Piece, ...]
    marks: tuple[float, ...] = ()

    @property
    def length(self) -> float:
        return float(sum(p.length for p in self.pieces))

    @property
    def end(self) -> tuple[float, float, float]:
        e = chain(list(self.pieces), *self.start)[-1]
        return float(e[0]), float(e[1]), float(e[2])


def straight_leg(kind: str, a: np.ndarray, b: np.ndarray, marks: tuple[float, ...] = ()) -> Leg:
    """A straight leg from point a to point b."""
    d = np.asarray(b, float) - np.asarray(a, float)
    return Leg(kind, (float(a[0]), float(a[1]), float(np.arctan2(d[1], d[0]))), tuple(line(float(np.hypot(*d)))), marks)


def reversed_legs(legs: list[Leg] | tuple[Leg, ...]) -> list[Leg]:
    """The same route driven the other way: legs in reverse order, each piece traversed backwards
    (curvature k(s) becomes -k(L - s)), marks measured from the other end. The robots swap sides
    of the path, which a fleet symmetric about its centre does not notice."""
    out = []
    for leg in reversed(legs):
        x, y, h = leg.end
        pieces = tuple(Piece(-p.k1, p.sigma, p.length, p.reverse, p.idle) for p in reversed(leg.pieces))
        out.append(Leg(leg.kind, (x, y, h + np.pi), pieces, tuple(sorted(leg.length - m for m in leg.marks))))
    return out


def _cut_straight(p: Piece, pose: np.ndarray, cuts: list[float]) -> tuple[list[Piece], list[tuple[float, float, float]]]:
    """A straight piece cut at the given distances from its start."""
    inner = sorted(c for c in (float(c) for c in cuts) if MIN_CUT_M <= c <= p.length - MIN_CUT_M)
    edges = [0.0]
    for c in inner:
        if c - edges[-1] >= MIN_CUT_M:
            edges.append(c)
    edges.append(p.length)
    x, y, h = (float(v) for v in pose)
    c, s = math.cos(h), math.sin(h)
    pieces, poses = [], []
    for a, b in zip(edges, edges[1:]):
        if b - a > 1e-9:
            pieces.append(Piece(0.0, 0.0, b - a))
            poses.append((x + a * c, y + a * s, h))
    return pieces, poses


def route_trajectory(legs: list[Leg], turn_speed: float, cruise: float, accel: float,
                     halt: tuple[str, ...] = ()) -> Trajectory:
    """Sample every leg: curves and reverse straights every CURVE_DS_M, straights at their ends and
    densely (RAMP_DS_M) where the speed ramps between cruise and the turn speed, or down to rest
    at a cusp, and at every leg mark. Reverse straights are driven at the turn speed; reverse and
    idle pieces are `transit` (not worked). Legs of the kinds in `halt` start and end at rest."""
    return _sampled(legs, turn_speed, cruise, accel, halt)[0]


def rest_to_rest(legs: list[Leg], turn_speed: float, cruise: float, accel: float) -> list[Trajectory]:
    """Each leg sampled on its own from rest to rest, as route_trajectory([leg], ..., halt=(leg.kind,))
    samples it (time from 0), all in one pass: many short paths cost little more than one."""
    legs = [leg for leg in legs if leg.pieces]
    if not legs:
        return []
    tr, first, ends = _sampled(legs, turn_speed, cruise, accel, tuple({leg.kind for leg in legs}))
    stops = [int(first[k + 1]) if k + 1 < len(legs) else len(tr.t) - 1 for k in range(len(legs))]
    end = np.array(ends, float)
    last = {"x": end[:, 0], "y": end[:, 1], "heading": end[:, 2], "curvature": [leg.pieces[-1].k1 for leg in legs],
            "speed": np.zeros(len(legs)), "t": tr.t[stops]}
    columns = {f: np.insert(getattr(tr, f), stops, last[f]) for f in last}
    segment = np.insert(tr.segment, stops, tr.segment[np.asarray(stops) - 1])
    back = np.insert(tr.backwards, stops, False)
    out = []
    for k in range(len(legs)):
        a, b = int(first[k]) + k, stops[k] + k + 1
        cut = {f: v[a:b] for f, v in columns.items()}
        cut["t"] = cut["t"] - cut["t"][0]
        rev = back[a:b]
        out.append(Trajectory(name=tr.name, segment=segment[a:b], reverse=rev if rev.any() else None, **cut))
    return out


def _sampled(legs: list[Leg], turn_speed: float, cruise: float, accel: float,
             halt: tuple[str, ...]) -> tuple[Trajectory, np.ndarray, list[np.ndarray]]:
    """route_trajectory's samples, the index of each non-empty leg's first sample, and its end pose."""
    ramp = ramp_length(cruise, turn_speed, accel)
    stop_ramp = ramp_length(cruise, 0.0, accel)
    flat: list[tuple[Piece, np.ndarray, int, tuple[float, ...]]] = []
    leg_of: list[int] = []
    rest_at: list[int] = []
    end = None
    nleg = 0
    leg_ends = []
    transit = SEGMENT_KINDS.index("transit")
    for leg in legs:
        lp = list(leg.pieces)
        if not lp:
            continue
        chained = chain(lp, *leg.start)
        offset = 0.0
        k = SEGMENT_KINDS.index(leg.kind)
        if leg.kind in halt:
            rest_at += [len(flat), len(flat) + len(lp)]
        for p, pose in zip(lp, chained[:-1]):
            marks = tuple(m - offset for m in leg.marks if offset < m < offset + p.length)
            flat.append((p, pose, transit if (p.reverse or p.idle) else k, marks))
            leg_of.append(nleg)
            offset += p.length
        end = chained[-1]
        leg_ends.append(end)
        nleg += 1
    back = np.array([p.reverse for p, *_ in flat], dtype=bool)
    at_rest = np.zeros(len(flat) + 1, dtype=bool)
    at_rest[rest_at] = True
    at_rest[1:-1] |= back[1:] != back[:-1]
    cusp_before, cusp_after = at_rest[:-1], at_rest[1:]
    pieces: list[Piece] = []
    poses: list[np.ndarray] = []
    kinds: list[int] = []
    dense: list[bool] = []
    owner: list[int] = []
    for i, (p, pose, k, marks) in enumerate(flat):
        if p.k0 != 0 or p.sigma != 0 or p.reverse:
            pieces.append(p), poses.append(pose), kinds.append(k), dense.append(True), owner.append(leg_of[i])
            continue
        r0 = min(stop_ramp if cusp_before[i] else ramp, p.length)
        r1 = min(stop_ramp if cusp_after[i] else ramp, p.length)
        if r0 + r1 > p.length:
            r0 = r1 = p.length / 2
        cut_p, cut_pose = _cut_straight(p, pose, sorted([*marks, r0, p.length - r1]))
        b = 0.0
        for q, qp in zip(cut_p, cut_pose):
            b += q.length
            pieces.append(q), poses.append(qp), kinds.append(k), owner.append(leg_of[i])
            dense.append(b - q.length < r0 - 1e-9 or b > p.length - r1 + 1e-9)
    pose_arr = np.vstack([np.asarray(poses, dtype=float).reshape(-1, 3), end[None, :]])
    kind_arr = np.asarray(kinds)
    slow = np.array([p.k0 != 0 or p.sigma != 0 or p.reverse for p in pieces])
    reverse = np.array([p.reverse for p in pieces], dtype=bool)
    ds = np.where(slow, CURVE_DS_M, np.where(np.asarray(dense), RAMP_DS_M, np.inf))
    smp = sample_pieces(pieces, pose_arr, ds)
    lengths = np.array([p.length for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    flat_starts = np.concatenate([[0.0], np.cumsum([p.length for p, *_ in flat])])
    stops = np.concatenate([starts[1:-1][reverse[1:] != reverse[:-1]], flat_starts[rest_at]])
    v = speed_profile(smp["s"], starts[:-1][slow], starts[1:][slow], cruise, turn_speed, accel, stops)
    back_smp = reverse[smp["piece"]]
    back_smp[-1] = False
    first = np.searchsorted(np.asarray(owner)[smp["piece"]], np.arange(nleg))
    return Trajectory(
        name="virtual",
        x=smp["x"],
        y=smp["y"],
        heading=smp["heading"],
        curvature=smp["curvature"],
        speed=v,
        t=time_stamps(smp["s"], v),
        segment=kind_arr[smp["piece"]].astype(np.uint8),
        reverse=back_smp if back_smp.any() else None,
    ), first, leg_ends
