"""What a plan is worth telling: summary.json and the plan's GeoJSON (WGS84)."""
from __future__ import annotations

import numpy as np
from shapely.geometry import mapping
from shapely.geometry.base import BaseGeometry
import shapely

from missionkit.planner.plan import FleetPlan
from missionkit.planner.trajectory import Trajectory


def summary(plan: FleetPlan) -> dict:
    """The plan's key figures as a JSON-ready dict (summary.json)."""
    vr = plan.robot
    return {
        "field": plan.field.name,
        "source": plan.field.source,
        "crs": plan.field.crs,
        "area_ha": round(plan.field.area_ha, 4),
        "obstacles": plan.field.holes,
        "n_robots": plan.fleet.n,
        "driving_direction_deg": round(plan.azimuth_deg, 3),
        "grid_direction_deg": round(plan.direction.grid_azimuth_deg, 3),
        "direction_continuous": plan.direction.continuous,
        "qualifying_rotations": plan.direction.qualifying_rotations,
        "passes": plan.passes.count,
        "pass_spacing_m": plan.passes.spacing_m,
        "headland_m": round(plan.headland_m, 3),
        "headland_auto": plan.headland_auto,
        "working_area_ha": round(plan.working_area.area / 1e4, 4),
        "cruise_speed_m_s": vr.cruise_speed_m_s,
        "constraints": vr.as_dict(),
        "robots": [
            {
                "name": r.name,
                "sysid": r.sysid,
                "offset_m": o,
                "length_m": round(t.length_m, 3),
                "duration_s": round(t.duration_s, 3),
            }
            for r, o, t in zip(plan.fleet.robots, plan.fleet.offsets_m, plan.robots)
        ],
        "warnings": list(plan.warnings),
    }


def _to_lonlat(plan: FleetPlan, geom: BaseGeometry) -> dict:
    return mapping(shapely.transform(geom, lambda xy: np.column_stack(plan.field.to_wgs84(xy[:, 0], xy[:, 1]))))


def _line(plan: FleetPlan, traj: Trajectory) -> list[list[float]]:
    lon, lat = plan.field.to_wgs84(traj.x, traj.y)
    return np.round(np.column_stack([lon, lat]), 9).tolist()


def plan_geojson(plan: FleetPlan) -> dict:
    """The field, the working area, the virtual path and each robot's path, in WGS84."""
    features = [
        {"type": "Feature", "properties": {"kind": "field", "name": plan.field.name}, "geometry": mapping(plan.field.lonlat)},
        {"type": "Feature", "properties": {"kind": "working_area"}, "geometry": _to_lonlat(plan, plan.working_area)},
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


def human_summary(plan: FleetPlan) -> str:
    """A few lines for the terminal."""
    s = summary(plan)
    lines = [
        f"{s['field']}: {s['area_ha']:.2f} ha in {s['crs']}, {s['n_robots']} robots",
        f"driving direction {s['driving_direction_deg']:.1f}° from north"
        + ("" if s["direction_continuous"] else " (no continuous direction: best effort)"),
        f"{s['passes']} passes {s['pass_spacing_m']:g} m apart, headland {s['headland_m']:.2f} m"
        + (" (auto)" if s["headland_auto"] else ""),
        f"virtual robot: steer ≤ {plan.robot.max_steer_deg:.2f}°, cruise {plan.robot.cruise_speed_m_s:.2f} m/s",
    ]
    lines += [f"warning: {w}" for w in s["warnings"]]
    return "\n".join(lines)
