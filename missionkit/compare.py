"""The U-turn strategies side by side on one field and fleet (paper §II-D, Fig. 5, 6): what each costs
in time, in headland and in headland traffic (the paper's soil compaction concern), and how close the
robots come."""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

import numpy as np
import shapely

from missionkit.errors import InputError
from missionkit.field import Field
from missionkit.fleet import Fleet
from missionkit.planner.coverage import coverage
from missionkit.planner.plan import PLANNED_MANEUVERS, FleetPlan, plan, plan_duration_s
from missionkit.planner.timing import separation, waiting_s
from missionkit.planner.trajectory import SEGMENT_KINDS

TURN = SEGMENT_KINDS.index("turn")


@dataclass(frozen=True)
class StrategyFigures:
    """One strategy's plan in figures; `error` says why it did not plan (the other figures are then None)."""

    maneuver: str
    error: str | None = None
    turns: int | None = None
    turn_s_median: float | None = None
    total_s: float | None = None
    headland_m: float | None = None
    headland_median_m: float | None = None
    coverage_field: float | None = None
    overlap_field: float | None = None
    headland_traffic_m_per_ha: float | None = None
    min_separation_m: float | None = None
    min_separation_at: dict | None = None
    waiting_s: float | None = None
    plan_ms: float | None = None


def u_turn_durations_s(p: FleetPlan) -> list[float]:
    """How long each U-turn takes the fleet: from the pass ends until it sets off on the next pass."""
    turn = p.virtual.segment == TURN
    edges = np.diff(np.concatenate([[0], turn.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [float(p.virtual.t[b] - p.virtual.t[a]) for a, b in zip(starts, stops)]


def headland_traffic_m_per_ha(p: FleetPlan) -> float:
    """Robot-metres driven outside the mainland (turns, rounds, transits), per hectare of field."""
    mainland = p.mainland
    total = 0.0
    for r in p.robots:
        mx, my = (r.x[1:] + r.x[:-1]) / 2, (r.y[1:] + r.y[:-1]) / 2
        step = np.hypot(np.diff(r.x), np.diff(r.y))
        total += float(step[~shapely.contains_xy(mainland, mx, my)].sum())
    return total / p.field.area_ha


def closest_approach(p: FleetPlan) -> dict | None:
    """Where the two robots closest at one instant are: distance, plan time, which pair, lat/lon."""
    found = separation(p.robots)
    if found is None:
        return None
    lon, lat = p.field.to_wgs84(found.x, found.y)
    return {"m": round(found.min_m, 4), "t_s": round(found.t_s, 2), "robots": list(found.pair),
            "lat": round(float(lat), 7), "lon": round(float(lon), 7)}


def figures(p: FleetPlan, plan_s: float | None = None) -> StrategyFigures:
    """The comparison figures of one plan."""
    cov = coverage(p.field.polygon, list(p.robots), p.fleet.vehicle.working_width_m)
    durations = u_turn_durations_s(p)
    depths = np.concatenate([c.layout.depths for c in p.cells if c.layout is not None] or [np.zeros(0)])
    where = closest_approach(p)
    return StrategyFigures(
        maneuver=p.fleet.plan.maneuver,
        turns=len(durations),
        turn_s_median=statistics.median(durations) if durations else 0.0,
        total_s=plan_duration_s(p),
        headland_m=p.headland_m,
        headland_median_m=float(np.median(depths)) if len(depths) else 0.0,
        coverage_field=cov.field,
        overlap_field=cov.overlap,
        headland_traffic_m_per_ha=headland_traffic_m_per_ha(p),
        min_separation_m=where["m"] if where else None,
        min_separation_at=where,
        waiting_s=max(waiting_s(r) for r in p.robots),
        plan_ms=None if plan_s is None else plan_s * 1000,
    )


def compare(field: Field, fleet: Fleet, maneuvers: tuple[str, ...] = PLANNED_MANEUVERS
            ) -> tuple[tuple[StrategyFigures, ...], dict[str, FleetPlan]]:
    """Every strategy planned on the field: figures for each (or why it did not plan) and the plans."""
    out, plans = [], {}
    for m in maneuvers:
        t0 = time.perf_counter()
        try:
            p = plan(field, fleet.with_plan(maneuver=m))
        except InputError as e:
            out.append(StrategyFigures(maneuver=m, error=str(e)))
            continue
        plans[m] = p
        out.append(figures(p, time.perf_counter() - t0))
    return tuple(out), plans


def shortest(figs: tuple[StrategyFigures, ...]) -> str | None:
    """The strategy that works the field soonest, as `maneuver: auto` picks it."""
    planned = [f for f in figs if f.error is None]
    return min(planned, key=lambda f: f.total_s).maneuver if planned else None
