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
        pieces = tuple(Piece(-p.k1, p.sigma, p.length) for p in reversed(leg.pieces))
        out.append(Leg(leg.kind, (x, y, h + np.pi), pieces, tuple(sorted(leg.length - m for m in leg.marks))))
    return out


def _cut_straight(p: Piece, pose: np.ndarray, cuts: list[float]) -> tuple[list[Piece], list[tuple[float, float, float]]]:
    """A straight piece cut at the given distances from its start."""
    edges = sorted({min(max(float(c), 0.0), p.length) for c in (0.0, *cuts, p.length)})
    x, y, h = (float(v) for v in pose)
    c, s = math.cos(h), math.sin(h)
    pieces, poses = [], []
    for a, b in zip(edges, edges[1:]):
        if b - a > 1e-9:
            pieces.append(Piece(0.0, 0.0, b - a))
            poses.append((x + a * c, y + a * s, h))
    return pieces, poses


def route_trajectory(legs: list[Leg], turn_speed: float, cruise: float, accel: float) -> Trajectory:
    """Sample every leg: curves every CURVE_DS_M, straights at their ends and densely (RAMP_DS_M)
    where the speed ramps between cruise and the turn speed, and at every leg mark."""
    ramp = ramp_length(cruise, turn_speed, accel)
    pieces: list[Piece] = []
    poses: list[np.ndarray] = []
    kinds: list[int] = []
    dense: list[bool] = []
    end = None
    for leg in legs:
        lp = list(leg.pieces)
        if not lp:
            continue
        chained = chain(lp, *leg.start)
        offset = 0.0
        k = SEGMENT_KINDS.index(leg.kind)
        for p, pose in zip(lp, chained[:-1]):
            curved = p.k0 != 0 or p.sigma != 0
            if curved:
                pieces.append(p), poses.append(pose), kinds.append(k), dense.append(True)
            else:
                r = min(ramp, p.length / 2)
                marks = [m - offset for m in leg.marks if offset < m < offset + p.length]
                cut_p, cut_pose = _cut_straight(p, pose, sorted(marks + [r, p.length - r]))
                ends = np.cumsum([q.length for q in cut_p])
                starts = ends - [q.length for q in cut_p]
                for q, qp, a, b in zip(cut_p, cut_pose, starts, ends):
                    pieces.append(q), poses.append(qp), kinds.append(k)
                    dense.append(a < r - 1e-9 or b > p.length - r + 1e-9)
            offset += p.length
        end = chained[-1]
    pose_arr = np.vstack([np.asarray(poses, dtype=float).reshape(-1, 3), end[None, :]])
    kind_arr = np.asarray(kinds)
    curved = np.array([p.k0 != 0 or p.sigma != 0 for p in pieces])
    ds = np.where(curved, CURVE_DS_M, np.where(np.asarray(dense), RAMP_DS_M, np.inf))
    smp = sample_pieces(pieces, pose_arr, ds)
    lengths = np.array([p.length for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    v = speed_profile(smp["s"], starts[:-1][curved], starts[1:][curved], cruise, turn_speed, accel)
    return Trajectory(
        name="virtual",
        x=smp["x"],
        y=smp["y"],
        heading=smp["heading"],
        curvature=smp["curvature"],
        speed=v,
        t=time_stamps(smp["s"], v),
        segment=kind_arr[smp["piece"]].astype(np.uint8),
    )
