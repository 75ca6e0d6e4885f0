"""Each headland round's rings as closed continuous-curvature loops for the fleet centre."""
from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from missionkit.planner.clothoid import Piece, chain, sample_pieces
from missionkit.planner.path_planning.ring import CHECK_DS_M, RingInfeasible, ring_path
from missionkit.planner.clearance import sampled_where

MIN_RING_M = 1.0
SHRINK_TRIES = 4
REACH_TURNS = 3.0

Loop = tuple[tuple[float, float, float], tuple[Piece, ...]]


def _rings(region: BaseGeometry):
    for part in getattr(region, "geoms", [region]):
        if part.is_empty:
            continue
        part = orient(part, sign=1.0)
        for ring in [part.exterior, *part.interiors]:
            if ring.length >= MIN_RING_M:
                yield np.asarray(ring.coords)[:-1]


def within_reach(region: BaseGeometry, reach: float, clearance):
    """`clearance` plus how much deeper than `reach` inside `region` the fleet centre goes: a round
    may cut its corners but not short-cut across the field, which would leave the round unworked."""
    deep = region.buffer(-reach, join_style="mitre", mitre_limit=10.0)
    if deep.is_empty:
        return clearance
    shapely.prepare(deep)

    def violation(x: np.ndarray, y: np.ndarray, heading: np.ndarray) -> np.ndarray:
        out = clearance(x, y, heading)
        if len(x) >= 2 and not shapely.intersects(deep, shapely.linestrings(x, y)):
            return out
        inside = shapely.contains_xy(deep, x, y)
        if inside.any():
            out = out.copy()
            out[inside] = np.maximum(out[inside], shapely.distance(deep.boundary, shapely.points(x[inside], y[inside])))
        return out

    segments = getattr(clearance, "segments", None)
    if segments is not None:
        def deep_segments(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            hit = shapely.intersects(deep, shapely.linestrings(np.stack([a, b], axis=1)))
            return np.maximum(segments(a, b), sampled_where(violation, a, b, hit))

        violation.segments = deep_segments
    violation.extent = getattr(clearance, "extent", math.inf)
    return violation


def region_loops(region: BaseGeometry, clearance, kappa: float, sigma: float) -> tuple[list[Loop], int]:
    """The rings of one round's region (outline counter-clockwise, obstacles clockwise: the field on
    the left) as closed loops on which `clearance` finds every robot clear and the fleet centre stays
    within reach of the region's outline (see within_reach). A ring whose robots leave is shrunk (the
    region buffered in); one that only reaches too deep (it drops a narrow spike of the outline) has
    its reach grown instead, as shrinking would only take it deeper. Also: how many rings could not
    be driven at all."""
    extra, reach = 0.0, REACH_TURNS / kappa
    for _ in range(SHRINK_TRIES):
        shrunk = region.buffer(-extra, join_style="mitre", mitre_limit=10.0) if extra > 0 else region
        loops, skipped, outside, deep = [], 0, 0.0, 0.0
        for ring in _rings(shrunk):
            try:
                path = ring_path(ring, None, kappa, sigma, within_reach(region, reach + extra, clearance))
            except RingInfeasible:
                skipped += 1
                continue
            if path.max_violation_m > 0:
                smp = sample_pieces(list(path.pieces), chain(list(path.pieces), *path.start), CHECK_DS_M)
                out = float(clearance(smp["x"], smp["y"], smp["heading"]).max(initial=0.0))
                outside = max(outside, out)
                deep = max(deep, path.max_violation_m if out <= 0 else 0.0)
            loops.append((path.start, path.pieces))
        if outside <= 0.0 and deep <= 0.0:
            return loops, skipped
        if outside > 0.0:
            extra += outside + 0.05
        else:
            reach += deep + 0.05
    return [], len(list(_rings(region)))


def round_loops(regions: tuple[BaseGeometry, ...], clearance, kappa: float,
                sigma: float) -> tuple[list[list[Loop]], int]:
    """Per round, its rings as loops (see region_loops); and how many rings were left out."""
    rounds, skipped = [], 0
    for region in regions:
        loops, missing = region_loops(region, clearance, kappa, sigma)
        rounds.append(loops)
        skipped += missing
    return rounds, skipped
