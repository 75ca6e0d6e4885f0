"""Headland rounds: K bands of the fleet's working width along the field boundary (and around
every obstacle), the mainland they leave, and the ring the fleet centre follows in each band."""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

MAX_ROUNDS = 12
RING_MARGIN_M = 0.01
EXTRA_ROUNDS = 3
TIE_SHARE = 1e-3
SPLIT_ROUNDS = 4  # from this many rounds to weigh, they are weighed in two halves at once


@dataclass(frozen=True, eq=False)
class Headland:
    """`rounds` bands `width_m` wide inside the field boundary; `mainland` is what lies inside them."""

    field: BaseGeometry
    width_m: float
    rounds: int
    mainland: BaseGeometry

    @property
    def depth_m(self) -> float:
        return self.rounds * self.width_m


def _mainland(field: BaseGeometry, depth: float) -> BaseGeometry:
    return field.buffer(-depth, join_style="mitre", mitre_limit=10.0) if depth > 0 else field


@dataclass(frozen=True, eq=False)
class Sweeps:
    """Rounds 1..K of a field, what `headland_for` weighs them by: per K, the ground the rounds'
    rings sweep (`swept`, each ring a working width wide; parts narrower than a turn left out) and
    the mainland inside them. Computed on their own (they do not depend on the passes), so that
    they can be worked out while the passes are planned."""

    width_m: float
    turn_radius_m: float
    swept: tuple[BaseGeometry, ...]
    mainland: tuple[BaseGeometry, ...]


def sweeps(field: BaseGeometry, width_m: float, turn_radius_m: float, rounds: int,
           known: Sweeps | None = None) -> Sweeps:
    """`Sweeps` of rounds 1..`rounds` (at least), extending `known` (of the same field, width and
    radius) where it holds fewer; each step one vectorised GEOS call over all the new rounds."""
    done = len(known.swept) if known is not None else 0
    if known is not None and (known.width_m, known.turn_radius_m) != (width_m, turn_radius_m):
        raise ValueError("sweeps of another width or turn radius")
    if done >= rounds:
        return known
    k = np.arange(done + 1, rounds + 1, dtype=float)
    rings = shapely.buffer(field, -((k - 0.5) * width_m + RING_MARGIN_M), quad_segs=16, join_style="mitre",
                           mitre_limit=10.0)
    if turn_radius_m > 0:
        full = ~shapely.is_empty(rings)
        rings[full] = shapely.buffer(shapely.buffer(rings[full], -turn_radius_m, quad_segs=16), turn_radius_m,
                                     quad_segs=16)
    strips = shapely.buffer(shapely.boundary(rings), width_m / 2, quad_segs=4)
    swept = list(known.swept) if known is not None else []
    last = swept[-1] if swept else shapely.Polygon()
    for strip in strips:
        last = shapely.union(last, strip)
        swept.append(last)
    mainland = shapely.buffer(field, -k * width_m, quad_segs=16, join_style="mitre", mitre_limit=10.0)
    return Sweeps(width_m, turn_radius_m, tuple(swept),
                  (known.mainland if known is not None else ()) + tuple(mainland))


def _worked(field: BaseGeometry, swept: np.ndarray, mainland: np.ndarray, swaths: BaseGeometry) -> np.ndarray:
    """Per number of rounds, the field worked by them and by the passes' swaths inside their mainland."""
    return shapely.area(shapely.intersection(shapely.union(swept, shapely.intersection(mainland, swaths)), field))


def own_copy(geom: BaseGeometry) -> BaseGeometry:
    """A copy of a shape for another thread: GEOS shapes are not safe to share between threads
    (a prepared one crashes)."""
    return shapely.from_wkb(shapely.to_wkb(geom))


def headland_for(field: BaseGeometry, width_m: float, pass_ends: np.ndarray, swaths: BaseGeometry,
                 turn_radius_m: float = 0.0, known: Sweeps | None = None) -> Headland:
    """The number of rounds that works most of the field together with the passes: the rounds'
    strips (each ring swept a working width wide; rings in parts of the field narrower than the
    rounds vanish) and the passes' swaths (`swaths`) inside the mainland they leave. Too few rounds
    leave the field between the deepest pass ends (`pass_ends`, (P, 2) points of every robot) and
    the mainland unworked; too many take work from the passes and leave thin rings. Of rounds that
    work about as much (within TIE_SHARE of the field), the fewest. A ring is counted only where
    its region leaves room to turn (`turn_radius_m`): parts narrower than a turn are not driven.
    `known`: the field's `sweeps`, worked out beforehand. The rounds are weighed in two halves at
    once (GEOS lets go of Python's lock), each on its own copy of the shapes."""
    boundary = field.boundary
    deepest = float(shapely.distance(boundary, shapely.points(pass_ends)).max(initial=0.0))
    reach = min(MAX_ROUNDS, max(1, math.ceil(deepest / width_m - 1e-9)) + EXTRA_ROUNDS)
    sw = sweeps(field, width_m, turn_radius_m, reach, known)
    swept = np.array(sw.swept[:reach], dtype=object)
    mainland = np.array(sw.mainland[:reach], dtype=object)
    half = reach // 2
    if half >= SPLIT_ROUNDS // 2:
        with ThreadPoolExecutor(max_workers=1) as pool:
            deep = pool.submit(_worked, own_copy(field), swept[half:], mainland[half:], own_copy(swaths))
            worked = np.concatenate([_worked(field, swept[:half], mainland[:half], swaths), deep.result()])
    else:
        worked = _worked(field, swept, mainland, swaths)
    best = float(worked.max())
    k = 1 + int(np.flatnonzero(worked >= best - TIE_SHARE * field.area)[0])
    return Headland(field, width_m, k, sw.mainland[k - 1])


def ring_regions(field: BaseGeometry, width_m: float, rounds: int) -> tuple[BaseGeometry, ...]:
    """Where the fleet centre drives round k (0 = along the boundary): the field shrunk by
    (k + 1/2) working widths of the fleet and RING_MARGIN_M, so that the outer robot of the
    outer round is not exactly on its half-width limit; its rings (outline and holes) are the
    round's lines."""
    return tuple(_mainland(field, (k + 0.5) * width_m + RING_MARGIN_M) for k in range(rounds))
