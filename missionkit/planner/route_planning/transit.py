"""Transits between cells: straight onto the next cell's start when a turn-straight-turn path
keeps every robot clear, else along the field's outermost headland line."""
from __future__ import annotations

import math

import numpy as np

from missionkit.planner.clothoid import Piece, chain
from missionkit.planner.route_planning.headland import (
    _candidates,
    connect_clear,
    join,
    reversed_loop,
    split_piece,
)

Pose = tuple[float, float, float]
EXIT_TRIES = 8  # points of a line tried for leaving it towards the goal


def loop_part(pieces: tuple[Piece, ...], length: float) -> tuple[Piece, ...]:
    """The first `length` metres of a chain of pieces."""
    out: list[Piece] = []
    left = length
    for p in pieces:
        if left <= 1e-9:
            break
        if p.length <= left:
            out.append(p)
            left -= p.length
        else:
            out.append(split_piece(p, left)[0])
            left = 0.0
    return tuple(out)


def along(start: Pose, ahead: tuple[Piece, ...], goal: Pose, clearance, kappa: float, sigma: float,
          tries: int = EXIT_TRIES) -> tuple[Piece, ...] | None:
    """From `start`, along the closed line `ahead` (pieces chained from `start`) to the point of it
    nearest `goal` from which a turn-straight-turn path reaches the goal with every robot clear."""
    for s in _candidates(ahead, start, np.asarray(goal[:2]), 3.0 / kappa)[:tries]:
        part = loop_part(ahead, float(s))
        exit_pose = chain(list(part), *start)[-1]
        link = connect_clear(tuple(float(v) for v in exit_pose), goal, kappa, sigma, clearance)
        if link is not None:
            return part + tuple(link)
    return None


def transit(start: Pose, goal: Pose, loop: tuple[Pose, tuple[Piece, ...]] | None, clearance,
            kappa: float, sigma: float, behind: tuple[Piece, ...] = ()) -> tuple[Piece, ...] | None:
    """A path from `start` to `goal` on which every robot stays clear: direct; or on along the
    closed line just driven (`behind`, a headland ring that ends at `start`) and off it; or onto
    `loop` (a closed line inside the field, tried both ways round), along it and off it."""
    direct = connect_clear(start, goal, kappa, sigma, clearance)
    if direct is not None:
        return direct
    if behind:
        on = along(start, behind, goal, clearance, kappa, sigma)
        if on is not None:
            return on
    if loop is None:
        return None
    best = None
    for way in (0, 1):
        st, pc = loop if way == 0 else reversed_loop(loop[1], loop[0])
        on = join(start, [(st, pc)], clearance, kappa, sigma)
        if on is None:
            continue
        _, entry, around, link_in = on
        for s in _candidates(around, entry, np.asarray(goal[:2]), 3.0 / kappa)[:EXIT_TRIES]:
            exit_pose = chain(list(loop_part(around, float(s))), *entry)[-1]
            link_out = connect_clear(tuple(float(v) for v in exit_pose), goal, kappa, sigma, clearance)
            if link_out is None:
                continue
            path = tuple(link_in) + loop_part(around, float(s)) + tuple(link_out)
            length = sum(p.length for p in path)
            if best is None or length < best[0]:
                best = (length, path)
            break
    return None if best is None else best[1]


def order_cells(starts: list[Pose], ends: list[Pose], first: int = 0) -> list[int]:
    """Cells in the order that keeps each hop from one cell's end to the next cell's start short
    (greedy nearest neighbour from `first`)."""
    left = [i for i in range(len(starts)) if i != first]
    order = [first]
    while left:
        e = ends[order[-1]]
        nxt = min(left, key=lambda i: math.hypot(starts[i][0] - e[0], starts[i][1] - e[1]))
        order.append(nxt)
        left.remove(nxt)
    return order
