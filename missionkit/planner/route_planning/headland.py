"""The headland rounds as legs: from where the mainland ends, a transit to each ring in turn (the
innermost round first, out to the field boundary), each ring driven once around."""
from __future__ import annotations

import math

import numpy as np

from missionkit.planner.clothoid import Piece, chain, sample_pieces
from missionkit.planner.path_planning.connect import connect_all, connect_all_to
from missionkit.planner.sampling import Leg

JOIN_STEP_M = 2.0
JOIN_TRIES = 10
CHECK_DS_M = 0.25


def connect_clear(start, goal, kappa: float, sigma: float, clearance,
                  paths: list[tuple[str, tuple[Piece, ...]]] | None = None) -> tuple[Piece, ...] | None:
    """The shortest turn-straight-turn CC path from `start` to `goal` on which every robot stays clear
    (a check that can look for the first sample outside stops there); `paths`: `connect_all`'s,
    where worked out already."""
    first_over = getattr(clearance, "first_over", None)
    for _, pieces in connect_all(start, goal, kappa, sigma) if paths is None else paths:
        smp = sample_pieces(list(pieces), chain(list(pieces), *start), CHECK_DS_M)
        x, y, h = smp["x"], smp["y"], smp["heading"]
        if (first_over(x, y, h, 0.0) is None) if first_over is not None else clearance(x, y, h).max(initial=0.0) <= 0.0:
            return pieces
    return None


def split_piece(p: Piece, s: float) -> tuple[Piece, Piece]:
    """A piece cut at arc length s into two that chain into it."""
    return (Piece(p.k0, p.sigma, s, p.reverse, p.idle),
            Piece(p.k0 + p.sigma * s, p.sigma, p.length - s, p.reverse, p.idle))


def loop_from(pieces: tuple[Piece, ...], start: tuple[float, float, float], s: float):
    """A closed loop re-started at arc length s: (start pose there, pieces once around)."""
    ln = np.array([p.length for p in pieces])
    edges = np.concatenate([[0.0], np.cumsum(ln)])
    s = float(s) % float(edges[-1])
    i = int(np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(pieces) - 1))
    poses = chain(list(pieces), *start)
    local = s - edges[i]
    if local <= 1e-9:
        head, tail = list(pieces[i:]), list(pieces[:i])
        pose = poses[i]
    else:
        a, b = split_piece(pieces[i], local)
        head, tail = [b, *pieces[i + 1 :]], [*pieces[:i], a]
        pose = chain([a], *poses[i])[-1]
    return (float(pose[0]), float(pose[1]), float(pose[2])), tuple(head + tail)


def reversed_loop(pieces: tuple[Piece, ...], start: tuple[float, float, float]):
    """The same closed loop driven the other way round, from the same point."""
    back = tuple(Piece(-p.k1, p.sigma, p.length, p.reverse, p.idle) for p in reversed(pieces))
    return (start[0], start[1], start[2] + math.pi), back


def _candidates(pieces, start, here: np.ndarray, reach: float) -> np.ndarray:
    """Arc lengths on the straights of a loop to try joining it at (curvature is zero there, as at
    a transit's end): points about `reach` away from `here` first (a transit needs room to turn)."""
    ln = np.array([p.length for p in pieces])
    edges = np.concatenate([[0.0], np.cumsum(ln)])
    straight = np.array([p.k0 == 0 and p.sigma == 0 for p in pieces])
    smp = sample_pieces(list(pieces), chain(list(pieces), *start), JOIN_STEP_M)
    on = straight[smp["piece"]] & (smp["s"] < edges[-1] - 1e-6)
    d = np.hypot(smp["x"][on] - here[0], smp["y"][on] - here[1])
    return smp["s"][on][np.argsort(np.abs(d - reach))]


def join(pose, loops: list[tuple[tuple, tuple[Piece, ...]]], clearance, kappa: float, sigma: float):
    """The shortest transit that keeps the robots clear from `pose` onto one of `loops` (each given
    as (start, pieces) and tried both ways round) near `pose`: (loop index, start pose there, loop
    pieces from there, transit pieces) or None. Every way's first candidate's paths are worked out
    together."""
    here = np.asarray(pose[:2])
    ways = []
    for i, (start, pieces) in enumerate(loops):
        for way in (0, 1):
            st, pc = (start, pieces) if way == 0 else reversed_loop(pieces, start)
            ways.append((i, st, pc, _candidates(pc, st, here, 3.0 / kappa)))
    firsts = [loop_from(pc, st, float(cand[0])) if len(cand) else None for _, st, pc, cand in ways]
    far = [k for k, f in enumerate(firsts) if f is not None and math.hypot(f[0][0] - pose[0], f[0][1] - pose[1]) >= 1e-6]
    ahead = dict(zip(far, connect_all_to(tuple(pose), [firsts[k][0] for k in far], kappa, sigma))) if far else {}
    best = None
    for k, (i, st, pc, cand) in enumerate(ways):
        tried = 0
        for m, s in enumerate(cand):
            if tried >= JOIN_TRIES:
                break
            goal, around = firsts[k] if m == 0 else loop_from(pc, st, float(s))
            if math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < 1e-6:
                link: tuple[Piece, ...] | None = ()
            else:
                tried += 1
                link = connect_clear(tuple(pose), goal, kappa, sigma, clearance, ahead.get(k) if m == 0 else None)
            if link is None:
                continue
            length = sum(p.length for p in link)
            if best is None or length < best[0]:
                best = (length, i, goal, around, link)
            break
    return None if best is None else best[1:]


def headland_legs(pose, rounds: list[list[tuple[tuple, tuple[Piece, ...]]]], clearance,
                  kappa: float, sigma: float) -> tuple[list[Leg], list[int]]:
    """Legs that drive every ring of every round once, innermost round first, each reached by a
    transit on which the robots stay clear; and the rounds (index) with rings no transit reaches."""
    legs: list[Leg] = []
    missed: list[int] = []
    for k in range(len(rounds) - 1, -1, -1):
        todo = list(rounds[k])
        while todo:
            found = join(pose, todo, clearance, kappa, sigma)
            if found is None:
                missed.append(k)
                break
            i, goal, around, link = found
            if link:
                legs.append(Leg("transit", tuple(pose), link))
            legs.append(Leg("headland", goal, around))
            pose = goal
            todo.pop(i)
    return legs, missed
