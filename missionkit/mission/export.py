"""The files `missionkit export` writes, built in memory first so a failure writes nothing."""
from __future__ import annotations

import json
import re

from missionkit.mission.clockless import auto_notice
from missionkit.mission.densify import polyline_deviation
from missionkit.mission.formats import fleet_geojson, fleet_kml, plan_json, waypoints_text
from missionkit.mission.items import RobotMissions, build_missions
from missionkit.planner.plan import FleetPlan
from missionkit.report import lonlat_geometry, summary


def mission_summary(plan: FleetPlan, robots: list[RobotMissions]) -> list[dict]:
    """Per robot: waypoints against their lower bound, the deviation measured against the planned
    curve, speed items, and the parts with their item counts."""
    rows = []
    for rm, traj in zip(robots, plan.robots):
        wps = rm.waypoints
        dev = polyline_deviation(traj.xy(), wps.sample, wps.xy)
        rows.append({
            "robot": rm.robot,
            "sysid": rm.sysid,
            "waypoints": wps.count,
            "waypoint_lower_bound": wps.lower_bound,
            "waypoints_per_bound": round(wps.count / wps.lower_bound, 4),
            "max_deviation_m": round(float(max(dev.max(), wps.push_m.max())), 4),
            "speed_items": len(rm.changes),
            "parts": [{"file": m.stem, "items": len(m.items)} for m in rm.missions],
        })
    return rows


def export_files(plan: FleetPlan, formats: list[str], max_items: int | None = None) -> tuple[dict[str, str], list[str]]:
    """File name -> contents for every robot and part in the formats asked, plus summary.json;
    and a few lines to print."""
    robots = build_missions(plan, max_items)
    missions = [m for rm in robots for m in rm.missions]
    files: dict[str, str] = {}
    if "waypoints" in formats:
        files.update({f"{m.stem}.waypoints": waypoints_text(m) for m in missions})
    if "plan" in formats:
        files.update({f"{m.stem}.plan": json.dumps(plan_json(m), indent=2) + "\n" for m in missions})
    field_ll = plan.field.lonlat
    work_ll = lonlat_geometry(plan, plan.working_area)
    if "geojson" in formats:
        files["plan.geojson"] = json.dumps(fleet_geojson(field_ll, work_ll, missions)) + "\n"
    if "kml" in formats:
        files["plan.kml"] = fleet_kml(field_ll, work_ll, missions)
    rows = mission_summary(plan, robots)
    report = summary(plan)
    report["missions"] = rows
    files["summary.json"] = json.dumps(report, indent=2) + "\n"
    lines = [
        f"{r['robot']}: {r['waypoints']} waypoints (lower bound {r['waypoint_lower_bound']}), "
        f"{r['speed_items']} speed items, {len(r['parts'])} part(s): "
        + ", ".join(f"{p['file']} {p['items']} items" for p in r["parts"])
        for r in rows
    ]
    note = auto_notice(plan.fleet.plan.maneuver)
    return files, lines + ([note] if note else [])


def stale_mission_files(existing: list[str], robots: list[str], written: dict[str, str]) -> list[str]:
    """Mission files of these robots (`<robot>.ext` or `<robot>-<k>.ext`) in a directory listing
    that this export did not write: parts left by an older export, which would be uploaded by mistake."""
    pattern = re.compile(r"^(?P<robot>.+?)(?:-\d+)?\.(?:waypoints|plan)$")
    names = set(robots)
    stale = []
    for name in existing:
        found = pattern.match(name)
        if found and name not in written and (found.group("robot") in names or name.rsplit(".", 1)[0] in names):
            stale.append(name)
    return sorted(stale)
