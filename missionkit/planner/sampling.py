"""A route of legs (pieces chained from a pose, each of one segment kind) sampled into the virtual
robot's trajectory: exact positions (Fresnel), speed within the acceleration limit, time stamps."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from missionkit.planner.clothoid import Piece, chain, line, sample_arrays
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


def route_trajectory(legs: list[Leg], turn_speed: float, cruise: float, accel: float,
                     halt: tuple[str, ...] = ()) -> Trajectory:
    """Sample every leg: curves and reverse straights every CURVE_DS_M, straights at their ends and
    densely (RAMP_DS_M) where the speed ramps between cruise and the turn speed, or down to rest
    at a cusp, and at every leg mark. Reverse straights are driven at the turn speed; reverse and
    idle pieces are `transit` (not worked). Legs of the kinds in `halt` start and end at rest."""
    return _sampled(legs, turn_speed, cruise, accel, halt)[0]


def rest_to_rest(legs: list[Leg], turn_speed: float, cruise: float, accel: float,
                 chains: list[np.ndarray] | None = None) -> list[Trajectory]:
    """Each leg sampled on its own from rest to rest, as route_trajectory([leg], ..., halt=(leg.kind,))
    samples it (time from 0), all in one pass: many short paths cost little more than one. `chains`
    (per leg, its pieces' chained poses) spares chaining them again."""
    keep = [k for k, leg in enumerate(legs) if leg.pieces]
    legs = [legs[k] for k in keep]
    if not legs:
        return []
    chains = None if chains is None else [chains[k] for k in keep]
    tr, first, ends = _sampled(legs, turn_speed, cruise, accel, tuple({leg.kind for leg in legs}), chains)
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


def _straight_cuts(length: np.ndarray, r0: np.ndarray, r1: np.ndarray, marks: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The straights (row per straight) cut where their ramps end (r0 from the start, r1 before the
    end) and at their `marks` (padded with inf), dropping cuts within MIN_CUT_M of an end or of the
    cut before. Returns each row's edges (0, cuts..., length, inf padding), how many parts it has,
    and per part whether it lies on a ramp (dense)."""
    cand = np.sort(np.column_stack([marks, r0, length - r1]), axis=1)
    ok = (cand >= MIN_CUT_M) & (cand <= (length - MIN_CUT_M)[:, None])
    last = np.zeros(len(length))
    for r in range(cand.shape[1]):
        ok[:, r] &= cand[:, r] - last >= MIN_CUT_M
        last = np.where(ok[:, r], cand[:, r], last)
    kept = ok.sum(axis=1)
    edges = np.full((len(length), cand.shape[1] + 2), np.inf)
    edges[:, 0] = 0.0
    edges[:, 1:-1] = np.sort(np.where(ok, cand, np.inf), axis=1)
    rows = np.arange(len(length))
    edges[rows, kept + 1] = length
    edges = np.where(np.arange(edges.shape[1]) > (kept + 1)[:, None], length[:, None], edges)
    parts = np.where(length > 1e-9, kept + 1, 0)
    dense = np.zeros((len(length), cand.shape[1] + 1), bool)
    b = np.zeros(len(length))
    for r in range(cand.shape[1] + 1):
        q = edges[:, r + 1] - edges[:, r]
        nb = b + q
        dense[:, r] = (nb - q < r0 - 1e-9) | (nb > length - r1 + 1e-9)
        b = nb
    return edges, parts, dense


def _sampled(legs: list[Leg], turn_speed: float, cruise: float, accel: float,
             halt: tuple[str, ...], chains: list[np.ndarray] | None = None
             ) -> tuple[Trajectory, np.ndarray, list[np.ndarray]]:
    """route_trajectory's samples, the index of each non-empty leg's first sample, and its end pose;
    `chains` (per leg, its pieces' chained poses) spares chaining them again."""
    ramp = ramp_length(cruise, turn_speed, accel)
    stop_ramp = ramp_length(cruise, 0.0, accel)
    transit = SEGMENT_KINDS.index("transit")
    rows: list[tuple[float, float, float, bool, bool]] = []
    pose_parts, leg_ends, kind_of, size, rest_at, marked = [], [], [], [], [], []
    for i, leg in enumerate(legs):
        if not leg.pieces:
            continue
        chained = chain(list(leg.pieces), *leg.start) if chains is None else chains[i]
        if leg.kind in halt:
            rest_at += [len(rows), len(rows) + len(leg.pieces)]
        if leg.marks:
            marked.append((len(rows), len(leg.pieces), leg.marks))
        rows += [(p.k0, p.sigma, p.length, p.reverse, p.idle) for p in leg.pieces]
        pose_parts.append(chained[:-1])
        leg_ends.append(chained[-1])
        kind_of.append(SEGMENT_KINDS.index(leg.kind))
        size.append(len(leg.pieces))
    table = np.array(rows, float).reshape(-1, 5)
    k0, sg, ln = table[:, 0], table[:, 1], table[:, 2]
    back, idle = table[:, 3] != 0, table[:, 4] != 0
    pose = np.vstack(pose_parts)
    end = leg_ends[-1]
    nleg = len(size)
    leg_of = np.repeat(np.arange(nleg), size)
    kind = np.where(back | idle, transit, np.asarray(kind_of)[leg_of])
    at_rest = np.zeros(len(ln) + 1, dtype=bool)
    at_rest[rest_at] = True
    at_rest[1:-1] |= back[1:] != back[:-1]
    curved = (k0 != 0) | (sg != 0)
    slow_flat = curved | back
    straight = np.flatnonzero(~slow_flat)
    piece_marks: dict[int, list[float]] = {}
    for first, count, marks in marked:
        offsets = np.concatenate([[0.0], np.cumsum(ln[first:first + count])])
        for j in range(count):
            inside = [m - offsets[j] for m in marks if offsets[j] < m < offsets[j + 1]]
            if inside and not slow_flat[first + j]:
                piece_marks[first + j] = inside
    width = max((len(v) for v in piece_marks.values()), default=0)
    marks_arr = np.full((len(straight), width), np.inf)
    if width:
        where = np.searchsorted(straight, list(piece_marks))
        for w, v in zip(where, piece_marks.values()):
            marks_arr[w, :len(v)] = v
    L = ln[straight]
    r0 = np.minimum(np.where(at_rest[:-1][straight], stop_ramp, ramp), L)
    r1 = np.minimum(np.where(at_rest[1:][straight], stop_ramp, ramp), L)
    over = r0 + r1 > L
    r0, r1 = np.where(over, L / 2, r0), np.where(over, L / 2, r1)
    edges, parts, dense_parts = _straight_cuts(L, r0, r1, marks_arr)
    count = np.ones(len(ln), int)
    count[straight] = parts
    parent = np.repeat(np.arange(len(ln)), count)
    rank = np.arange(len(parent)) - np.repeat(np.cumsum(count) - count, count)
    row = np.full(len(ln), -1)
    row[straight] = np.arange(len(straight))
    srow = row[parent]
    is_part = srow >= 0
    start = pose[parent]
    lengths = ln[parent]
    dense = np.ones(len(parent), bool)
    if is_part.any():
        sr, rk = srow[is_part], rank[is_part]
        a = edges[sr, rk]
        lengths[is_part] = edges[sr, rk + 1] - a
        dense[is_part] = dense_parts[sr, rk]
        start[is_part, 0] += a * np.cos(start[is_part, 2])
        start[is_part, 1] += a * np.sin(start[is_part, 2])
    slow = slow_flat[parent]
    reverse = back[parent]
    pk0, psg = np.where(is_part, 0.0, k0[parent]), np.where(is_part, 0.0, sg[parent])
    ds = np.where(slow, CURVE_DS_M, np.where(dense, RAMP_DS_M, np.inf))
    smp = sample_arrays(pk0, psg, lengths, reverse, np.vstack([start, end[None, :]]), ds)
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    flat_starts = np.concatenate([[0.0], np.cumsum(ln)])
    stops = np.concatenate([starts[1:-1][reverse[1:] != reverse[:-1]], flat_starts[rest_at]])
    v = speed_profile(smp["s"], starts[:-1][slow], starts[1:][slow], cruise, turn_speed, accel, stops)
    back_smp = reverse[smp["piece"]]
    back_smp[-1] = False
    first = np.searchsorted(leg_of[parent][smp["piece"]], np.arange(nleg))
    return Trajectory(
        name="virtual",
        x=smp["x"],
        y=smp["y"],
        heading=smp["heading"],
        curvature=smp["curvature"],
        speed=v,
        t=time_stamps(smp["s"], v),
        segment=kind[parent][smp["piece"]].astype(np.uint8),
        reverse=back_smp if back_smp.any() else None,
    ), first, leg_ends
