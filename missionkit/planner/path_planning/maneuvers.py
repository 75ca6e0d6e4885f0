"""Each robot's own path through a U-turn when the line breaks up (paper §II-D, Fig. 6b, 6c).

`independent`: every robot drives its own continuous-curvature U-turn (loop, flat or shifted, as its
own gap asks) from the end of its pass to the start of its next one, keeping its place in the line.
`realign-before`: every robot changes lane onto the fleet's centre line beyond the pass ends, the
robots take the same tight U-turn one behind another, and change lane back out to their places.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from missionkit.planner.clothoid import Piece, chain, line, sample_pieces
from missionkit.planner.path_planning.connect import lane_change, lane_change_forward
from missionkit.planner.turns import canonical_turn

OWN_PATH_MANEUVERS = ("independent", "realign-before")


def own_uturn(end: tuple[float, float, float], start: tuple[float, float], kappa: float, sigma: float,
              mode: str) -> tuple[Piece, ...]:
    """A U-turn from pose `end` to point `start` of a pass driven the opposite way, ending exactly
    there: the canonical turn (loop, flat or shifted) with a straight before it when it would end
    past the next pass's start, after it when it ends short of it (the passes are not cut)."""
    x, y, h = (float(v) for v in end)
    c, s = math.cos(h), math.sin(h)
    rx, ry = float(start[0]) - x, float(start[1]) - y
    J, Y = rx * s - ry * c, rx * c + ry * s
    return _canonical_uturn(round(J, 9), round(Y, 9), kappa, sigma, mode)


@lru_cache(maxsize=4096)
def _canonical_uturn(J: float, Y: float, kappa: float, sigma: float, mode: str) -> tuple[Piece, ...]:
    _, pieces, before, after = canonical_turn(abs(J), Y, 1, kappa, sigma, mode)
    if J < 0:
        pieces = [Piece(-p.k0, -p.sigma, p.length) for p in pieces]
    return tuple(line(after) + pieces + line(before))


@lru_cache(maxsize=256)
def _lane_change(offset_m: float, kappa: float, sigma: float) -> tuple[tuple[Piece, ...], float]:
    return lane_change(offset_m, kappa, sigma), lane_change_forward(offset_m, kappa, sigma)


def robot_paths(name: str, end: tuple[float, float, float], start: tuple[float, float, float],
                offsets: np.ndarray, kappa: float, sigma: float, mode: str
                ) -> list[tuple[tuple[float, float, float], tuple[Piece, ...], Shared | None]]:
    """Per robot (at `offsets`, left of the driving direction), its start pose and pieces through the
    U-turn that the virtual robot would drive from pose `end` to pose `start`, under maneuver `name`,
    and the part of them every robot drives alike (realign-before's column), or None. Every robot
    ends at its own place (its offset, left of the next pass's direction)."""
    ex, ey, eh = (float(v) for v in end)
    sx, sy, sh = (float(v) for v in start)
    le, ls = (-math.sin(eh), math.cos(eh)), (-math.sin(sh), math.cos(sh))
    out = []
    if name == "independent":
        for o in (float(v) for v in offsets):
            ax, ay = ex + o * le[0], ey + o * le[1]
            b = (sx + o * ls[0], sy + o * ls[1])
            out.append(((ax, ay, eh), own_uturn((ax, ay, eh), b, kappa, sigma, mode), None))
        return out
    if name != "realign-before":
        raise ValueError(f"no own paths for maneuver {name!r}")
    changes = [(_lane_change(float(-o), kappa, sigma)[0], _lane_change(float(o), kappa, sigma)[0]) for o in offsets]
    forward = np.array([_lane_change(float(o), kappa, sigma)[1] for o in offsets])
    run = float(forward.max(initial=0.0))
    entry = (ex + run * math.cos(eh), ey + run * math.sin(eh), eh)
    exit_ = (sx - run * math.cos(sh), sy - run * math.sin(sh))
    column = own_uturn(entry, exit_, kappa, sigma, mode)
    for o, f, (inward, outward) in zip((float(v) for v in offsets), forward.tolist(), changes):
        gap = tuple(line(run - f))
        before = tuple(p for p in inward + gap if p.length > 0)
        after = tuple(p for p in gap + outward if p.length > 0)
        out.append(((ex + o * le[0], ey + o * le[1], eh), before + column + after,
                    Shared(len(before), len(before) + len(column), entry)))
    return out


@dataclass(frozen=True)
class Shared:
    """Pieces first..stop-1 of a robot's own path, which every robot drives alike from pose `start`
    (realign-before's column): chained from there, their samples are the same for all of them."""

    first: int
    stop: int
    start: tuple[float, float, float]


def canonical_gap(end: tuple[float, float, float], start: tuple[float, float]) -> tuple[float, float]:
    """Where the next pass starts seen from the end of the last one (x to the right, y ahead, to the
    micrometre): a U-turn's shape up to a rigid motion, so turns alike are planned once."""
    x, y, h = end
    c, s = math.cos(h), math.sin(h)
    rx, ry = start[0] - x, start[1] - y
    return round(rx * s - ry * c, 6), round(rx * c + ry * s, 6)


def placed(x: np.ndarray, y: np.ndarray, end: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Points given from the canonical pass end (origin, heading +y) moved to pose `end`."""
    phi = end[2] - math.pi / 2
    c, s = math.cos(phi), math.sin(phi)
    return end[0] + c * x - s * y, end[1] + s * x + c * y


def _chained(pose: tuple[float, float, float], path: tuple[Piece, ...], shared: Shared | None,
             column: np.ndarray | None) -> np.ndarray:
    """A path's chained poses; its `shared` part chained from that part's own start (`column`, when
    chained already), so that every robot's poses along it are the same."""
    if shared is None:
        return chain(list(path), *pose)
    if column is None:
        column = chain(list(path[shared.first:shared.stop]), *shared.start)
    x, y, h = (float(v) for v in column[-1])
    return np.vstack([chain(list(path[:shared.first]), *pose)[:-1], column[:-1],
                      chain(list(path[shared.stop:]), x, y, h)])


@lru_cache(maxsize=1024)
def canonical_paths(own: OwnTurns, gap: tuple[float, float], offsets: tuple[float, ...]
                    ) -> tuple[tuple[tuple[float, float, float], tuple[Piece, ...], np.ndarray, Shared | None], ...]:
    """Every robot's own path through the canonical U-turn with this gap (from the origin heading
    +y): start pose, pieces, their chained poses and the part all robots share; planned once for
    the headland fit, which samples it twice, and the timing of the turn."""
    out = []
    column = None
    for pose, path, shared in own.paths((0.0, 0.0, math.pi / 2), (*gap, -math.pi / 2), np.asarray(offsets)):
        poses = _chained(pose, path, shared, column)
        if shared is not None and column is None:
            column = poses[shared.first:shared.stop + 1]
        poses.setflags(write=False)
        out.append((pose, path, poses, shared))
    return tuple(out)


@lru_cache(maxsize=256)
def canonical_samples(own: OwnTurns, gaps: tuple[tuple[float, float], ...], offsets: tuple[float, ...],
                      ds: float, robots: tuple[int, ...] | None = None
                      ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
    """Per gap, the own paths of every robot (or of those at `robots`) through the canonical U-turn
    with that gap, sampled every `ds` (all gaps' and robots' pieces at once), each path's end
    included: x, y and each sample's robot (its place among those sampled), -1 for the samples of
    the part all robots share, which are taken once."""
    pieces, starts, ends, counts, owners = [], [], [], [], []
    for gap in gaps:
        paths = canonical_paths(own, gap, offsets)
        taken = False
        for k, (pose, path, chained, shared) in enumerate(paths if robots is None else [paths[r] for r in robots]):
            every = np.arange(len(path))
            if shared is None:
                keep, owner = every, np.full(len(path), k)
            else:
                mine = (every < shared.first) | (every >= shared.stop)
                keep = every if not taken else every[mine]
                owner = np.where(mine, k, -1)[keep]
                taken = True
            pieces += [path[i] for i in keep.tolist()]
            starts.append(chained[keep])
            ends.append(chained[-1])
            counts.append(len(keep))
            owners.append(owner)
    n = len(offsets) if robots is None else len(robots)
    if not pieces:
        return tuple((np.zeros(0), np.zeros(0), np.zeros(0, int)) for _ in gaps)
    smp = sample_pieces(pieces, np.vstack(starts + [ends[-1][None, :]]), ds)
    entry = np.repeat(np.arange(len(counts)), counts)
    cut = np.searchsorted(entry[smp["piece"][:-1]], np.arange(len(counts) + 1))
    tips = np.array(ends)
    x = np.insert(smp["x"][:-1], cut[1:], tips[:, 0])
    y = np.insert(smp["y"][:-1], cut[1:], tips[:, 1])
    owner = np.insert(np.concatenate(owners)[smp["piece"][:-1]], cut[1:], np.tile(np.arange(n), len(gaps)))
    first = cut + np.arange(len(cut))
    out = []
    for k in range(len(gaps)):
        a, b = first[k * n], first[(k + 1) * n]
        out.append((x[a:b], y[a:b], owner[a:b]))
    return tuple(out)


def path_end(pose: tuple[float, float, float], pieces: tuple[Piece, ...]) -> np.ndarray:
    """Where a path of pieces driven from `pose` ends (x, y, heading)."""
    return chain(list(pieces), *pose)[-1]


@dataclass(frozen=True)
class OwnTurns:
    """How the robots drive the U-turns on paths of their own: the maneuver (`OWN_PATH_MANEUVERS`),
    one robot's own curvature limit and sharpness, and the turn mode (auto | loop | flat | shifted)."""

    name: str
    kappa: float
    sigma: float
    mode: str

    def paths(self, end: tuple[float, float, float], start: tuple[float, float, float],
              offsets: np.ndarray) -> list[tuple[tuple[float, float, float], tuple[Piece, ...], Shared | None]]:
        return robot_paths(self.name, end, start, offsets, self.kappa, self.sigma, self.mode)
