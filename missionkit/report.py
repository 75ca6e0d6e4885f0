"""What a plan is worth telling: summary.json and the plan's GeoJSON (WGS84)."""
from __future__ import annotations

import numpy as np
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry
import shapely

from missionkit.compare import closest_approach, u_turn_durations_s
from missionkit.planner.coverage import Coverage, coverage
from missionkit.planner.timing import waiting_s
from missionkit.planner.plan import FleetPlan, plan_duration_s, true_azimuth
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def summary(plan: FleetPlan) -> dict:
    """The plan's key figures as a JSON-ready dict (summary.json)."""
    vr, dyn = plan.robot, plan.dynamics
    cov = plan_coverage(plan)
    layouts = [c.layout for c in plan.cells if c.layout is not None]
    depths = np.concatenate([lay.depths for lay in layouts]) if layouts else np.zeros(0)
    turns = sum(len(lay.turns) for lay in layouts)
    return {
        "field": plan.field.name,
        "source": plan.field.source,
        "crs": plan.field.crs,
        "area_ha": round(plan.field.area_ha, 4),
        "obstacles": plan.field.holes,
        "n_robots": plan.fleet.n,
        "maneuver": plan.fleet.plan.maneuver,
        "driving_direction_deg": round(plan.azimuth_deg, 3),
        "grid_direction_deg": round(plan.direction.grid_azimuth_deg, 3),
        "direction_continuous": plan.direction.continuous,
        "qualifying_rotations": plan.direction.qualifying_rotations,
        "passes": plan.pass_count,
        "pass_spacing_m": plan.fleet.n * plan.fleet.vehicle.working_width_m,
        "pattern": plan.layout.pattern if plan.layout is not None else "headland rounds only",
        "turns": {**plan.turn_counts, "total": turns},
        "cells": [cell_summary(plan, c) for c in plan.cells],
        "transits_m": [round(t, 2) for t in plan.transits_m],
        "headland_m": round(plan.headland_m, 3),
        "headland_min_m": _r(depths.min() if len(depths) else 0.0, 3),
        "headland_auto": plan.headland_auto,
        "headland_rounds": plan.headland_rounds,
        "headland_round_width_m": plan.fleet.n * plan.fleet.vehicle.working_width_m,
        "headland_order": "after the mainland: turns drive over the headland, the rounds work it last",
        "mainland_ha": round(plan.mainland.area / 1e4, 4),
        "coverage_field": round(cov.field, 5),
        "overlap_field": round(cov.overlap, 5),
        "worked_ha": round(cov.worked_m2 / 1e4, 4),
        "overlap_ha": round(cov.overlap_m2 / 1e4, 4),
        "worked_by_kind_ha": {k: round(v / 1e4, 4) for k, v in sorted(cov.by_kind_m2.items())},
        "time_by_kind_s": time_by_kind(plan.virtual),
        "min_separation_m": None if plan.fleet.n < 2 else round(cov.min_separation_m, 4),
        "min_separation_at": closest_approach(plan),
        "safety_m": plan.fleet.safety_m,
        "u_turn_s_median": _r(float(np.median(u_turn_durations_s(plan))) if u_turn_durations_s(plan) else None, 2),
        "waiting_s": {r.name: round(waiting_s(r), 2) for r in plan.robots},
        "duration_s": round(plan.virtual.duration_s, 2),
        "fleet_done_s": round(plan_duration_s(plan), 2),
        "cruise_speed_m_s": vr.cruise_speed_m_s,
        "turn_speed_m_s": _r(dyn.turn_speed_m_s),
        "sharpness": {
            "paper_eq20_at_vmax_1_m2": _r(dyn.sharpness_paper_1_m2, 6),
            "eq20_at_turn_speed_1_m2": _r(dyn.sharpness_eq20_at_turn_speed_1_m2, 6),
            "steer_rate_limit_1_m2": _r(dyn.sharpness_steer_rate_limit_1_m2, 6),
            "accel_limit_1_m2": _r(dyn.sharpness_accel_limit_1_m2 if np.isfinite(dyn.sharpness_accel_limit_1_m2) else None, 6),
            "used_1_m2": _r(dyn.sharpness_1_m2, 6),
        },
        "constraints": vr.as_dict(),
        "robots": [
            {
                "name": r.name,
                "sysid": r.sysid,
                "offset_m": o,
                "length_m": round(t.length_m, 3),
                "duration_s": round(t.duration_s, 3),
                "max_curvature_1_m": _r(c.max_curvature_1_m, 5),
                "max_speed_m_s": _r(c.max_speed_m_s),
                "min_speed_m_s": _r(c.min_speed_m_s),
                "peak_steer_rate_deg_s": _r(c.max_steer_rate_deg_s, 3),
                "max_accel_m_s2": _r(c.max_accel_m_s2),
            }
            for r, o, t, c in zip(plan.fleet.robots, plan.fleet.offsets_m, plan.robots, plan.checks)
        ],
        "samples": int(len(plan.virtual.x)),
        "warnings": list(plan.warnings),
    }


def cell_summary(plan: FleetPlan, cell) -> dict:
    """One cell: its area, driving direction, passes and headland rounds."""
    return {
        "area_ha": round(cell.polygon.area / 1e4, 4),
        "driving_direction_deg": round(true_azimuth(plan.field, cell.direction), 3),
        "direction_continuous": cell.direction.continuous,
        "passes": cell.layout.passes.count if cell.layout is not None else 0,
        "headland_rounds": cell.headland.rounds,
        "notes": list(cell.notes),
    }


def plan_coverage(plan: FleetPlan) -> Coverage:
    """Coverage figures of a plan (see planner.coverage)."""
    return coverage(plan.field.polygon, list(plan.robots), plan.fleet.vehicle.working_width_m)


def time_by_kind(traj: Trajectory) -> dict[str, float]:
    """Seconds spent in each kind of segment (the kind of the sample each interval starts at)."""
    dt = np.diff(traj.t)
    return {k: round(float(dt[traj.segment[:-1] == i].sum()), 2) for i, k in enumerate(SEGMENT_KINDS)
            if (traj.segment[:-1] == i).any()}


CSV_HEADER = "t_s,x_m,y_m,lat,lon,heading_deg,curvature_1_m,speed_m_s,segment,reverse"


def trajectory_csv(plan: FleetPlan, traj: Trajectory) -> str:
    """One trajectory as CSV: time, metric and WGS84 position, heading (degrees clockwise from grid
    north: where the robot faces), curvature (positive to the left), speed, segment kind and whether
    it drives backwards from the sample on (1) or forwards (0)."""
    lon, lat = plan.field.to_wgs84(traj.x, traj.y)
    heading = np.degrees(np.pi / 2 - traj.heading) % 360.0
    cols = [
        np.char.mod("%.3f", traj.t),
        np.char.mod("%.4f", traj.x),
        np.char.mod("%.4f", traj.y),
        np.char.mod("%.9f", lat),
        np.char.mod("%.9f", lon),
        np.char.mod("%.3f", heading),
        np.char.mod("%.6f", np.where(traj.curvature == 0, 0.0, traj.curvature)),
        np.char.mod("%.4f", traj.speed),
        np.asarray(SEGMENT_KINDS)[traj.segment],
        np.where(traj.backwards, "1", "0"),
    ]
    rows = cols[0]
    for c in cols[1:]:
        rows = np.char.add(np.char.add(rows, ","), c)
    return CSV_HEADER + "\n" + "\n".join(rows.tolist()) + "\n"


def lonlat_geometry(plan: FleetPlan, geom: BaseGeometry) -> BaseGeometry:
    """A metric geometry of the plan back in WGS84 (x = lon, y = lat)."""
    return shapely.transform(geom, lambda xy: np.column_stack(plan.field.to_wgs84(xy[:, 0], xy[:, 1])))


def _line(plan: FleetPlan, traj: Trajectory) -> list[list[float]]:
    lon, lat = plan.field.to_wgs84(traj.x, traj.y)
    return np.round(np.column_stack([lon, lat]), 9).tolist()


def plan_geojson(plan: FleetPlan) -> dict:
    """The field, the working area, the virtual path and each robot's path, in WGS84."""
    features = [
        {"type": "Feature", "properties": {"kind": "field", "name": plan.field.name}, "geometry": mapping(plan.field.lonlat)},
        {"type": "Feature", "properties": {"kind": "working_area"}, "geometry": mapping(lonlat_geometry(plan, plan.working_area))},
        {
            "type": "Feature",
            "properties": {"kind": "virtual", "name": "virtual"},
            "geometry": {"type": "LineString", "coordinates": _line(plan, plan.virtual)},
        },
    ]
    for r, o, t in zip(plan.fleet.robots, plan.fleet.offsets_m, plan.robots):
        features.append(
            {
                "type": "Feature",
                "properties": {"kind": "robot", "name": r.name, "sysid": r.sysid, "offset_m": o},
                "geometry": {"type": "LineString", "coordinates": _line(plan, t)},
            }
        )
    return {"type": "FeatureCollection", "features": features}


def human_summary(plan: FleetPlan, s: dict | None = None) -> str:
    """A few lines for the terminal (from `s`, the summary, when already computed)."""
    s = summary(plan) if s is None else s
    lines = [
        f"{s['field']}: {s['area_ha']:.2f} ha in {s['crs']}, {s['n_robots']} robots",
        f"driving direction {s['driving_direction_deg']:.1f}° from north"
        + ("" if s["direction_continuous"] else " (no continuous direction: best effort)"),
        f"{s['passes']} passes {s['pass_spacing_m']:g} m apart ({s['pattern']}), turns: "
        + ", ".join(f"{v} {k}" for k, v in s["turns"].items() if k != "total" and v),
        f"headland {s['headland_min_m']:.2f}-{s['headland_m']:.2f} m" + (" (auto)" if s["headland_auto"] else ""),
        f"headland: {s['headland_rounds']} round(s) of {s['headland_round_width_m']:g} m after the mainland",
        f"coverage: {100 * s['coverage_field']:.1f} % of the field, {100 * s['overlap_field']:.1f} % worked twice, "
        f"{s['duration_s'] / 60:.1f} min",
        f"U-turns: {s['maneuver']}" + (f", {s['u_turn_s_median']:.1f} s each (median)" if s["u_turn_s_median"] else "")
        + (f"; robots never closer than {s['min_separation_m']:.2f} m (safety {s['safety_m']:g} m)"
           if s["min_separation_m"] is not None else ""),
        f"virtual robot: steer ≤ {plan.robot.max_steer_deg:.2f}°, cruise {plan.robot.cruise_speed_m_s:.2f} m/s, "
        f"turns at {s['turn_speed_m_s']:.2f} m/s, clothoid g {s['sharpness']['used_1_m2']:.4f} 1/m² "
        f"(paper eq. 20: {s['sharpness']['paper_eq20_at_vmax_1_m2']:.4f})",
    ]
    lines += [f"warning: {w}" for w in s["warnings"]]
    return "\n".join(lines)
