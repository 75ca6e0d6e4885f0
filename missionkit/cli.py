"""missionkit's command line: a thin layer over the Python API (I/O and exit codes live here)."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Callable, Sequence

from missionkit.errors import InputError
from missionkit.files import write_atomic
from missionkit.fleet import load_fleet

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _trunc(value: float, decimals: int) -> str:
    scale = 10**decimals
    return f"{math.floor(value * scale + 1e-9) / scale:.{decimals}f}"


def cmd_fields(args: argparse.Namespace) -> int:
    from missionkit.field import builtin_field_ids, load_field

    rows = []
    for fid in builtin_field_ids():
        f = load_field(fid)
        rows.append({"id": fid, "area_ha": round(f.area_ha, 3), "vertices": f.vertices, "crs": f.crs, "holes": f.holes})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'id':<4} {'area (ha)':>9} {'vertices':>8}  crs")
    for r in rows:
        print(f"{r['id']:<4} {r['area_ha']:>9.2f} {r['vertices']:>8}  {r['crs']}")
    return 0


def cmd_constraints(args: argparse.Namespace) -> int:
    from missionkit.constraints import table_one, virtual_robot

    fleet = load_fleet(args.fleet)
    if args.table is not None:
        if args.table < 1:
            raise InputError(f"--table: needs a number of robots >= 1, got {args.table}")
        rows = table_one(fleet.vehicle, args.table)
        if args.json:
            print(json.dumps([r.__dict__ for r in rows], indent=2))
            return 0
        print("Table I: steering and speed limits of the virtual robot (truncated as in the paper)")
        print(f"{'n':>3} {'Δ (m)':>6} {'δFζmax (°)':>11} {'VRζmax (m/s)':>13}")
        for r in rows:
            print(f"{r.n:>3} {r.delta_m:>6g} {_trunc(r.max_steer_deg, 1):>11} {_trunc(r.max_speed_m_s, 2):>13}")
        return 0
    vr = virtual_robot(fleet)
    if args.json:
        print(json.dumps(vr.as_dict(), indent=2))
        return 0
    cap = "none" if vr.max_steer_cap_deg is None else f"{vr.max_steer_cap_deg:g}°"
    print(f"fleet {fleet.source}: n = {vr.n} robots, L = {vr.wheelbase_m:g} m, d = {vr.working_width_m:g} m")
    print(f"Δ (eq. 1)                      {vr.delta_m:.3f} m")
    print(f"δFζmax (eq. 3)                 {vr.max_steer_eq3_deg:.3f}°   fleet cap {cap} -> {vr.max_steer_deg:.3f}°")
    print(f"VRζmax (eq. 11)                {vr.max_speed_eq11_m_s:.3f} m/s at δFζmax, {vr.max_speed_m_s:.3f} m/s at {vr.max_steer_deg:.3f}°")
    print(f"eq. 14 (inner robot forward)   {'holds' if vr.eq14_holds else 'VIOLATED'}, VR1/VRζ = {vr.inner_speed_ratio:.3f}")
    print(f"c_obj (eq. 16)                 {vr.curvature_max_1_m:.4f} 1/m, turn radius {vr.min_turn_radius_m:.3f} m")
    print(f"g (eq. 20) at VRζmax           {vr.sharpness_1_m2:.4f} 1/m²")
    capped = " (capped at VRζmax)" if vr.cruise_speed_capped else ""
    print(f"g (eq. 20) at cruise {vr.cruise_speed_m_s:.2f} m/s{capped} {vr.sharpness_at_cruise_1_m2:.4f} 1/m²")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from missionkit.plot import plan_png
    from missionkit.report import human_summary, plan_geojson, summary, trajectory_csv

    result = _plan_from_args(args)
    out = Path(args.out)
    report = summary(result)
    files = {
        "summary.json": json.dumps(report, indent=2) + "\n",
        "plan.geojson": json.dumps(plan_geojson(result)) + "\n",
        "virtual.csv": trajectory_csv(result, result.virtual),
        **{f"{t.name}.csv": trajectory_csv(result, t) for t in result.robots},
        "plan.png": plan_png(result),
    }
    for name, data in files.items():
        write_atomic(out / name, data)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(human_summary(result, report))
        print(f"wrote {', '.join(files)} in {out}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from missionkit.compare import compare, shortest
    from missionkit.field import load_field

    fleet = load_fleet(args.fleet)
    field = load_field(args.field, crs=args.crs)
    figs, _ = compare(field, fleet)
    best = shortest(figs)
    if args.json:
        print(json.dumps({"field": field.name, "fleet": fleet.source, "n_robots": fleet.n, "safety_m": fleet.safety_m,
                          "auto": best, "strategies": [asdict(f) for f in figs]}, indent=2))
        return 0 if best else EXIT_BAD_INPUT
    print(f"{field.name}, {fleet.n} robots ({fleet.source}), safety distance {fleet.safety_m:g} m")
    print(f"{'strategy':<15} {'turns':>5} {'s/turn':>7} {'total s':>8} {'headland m':>10} {'median':>7} "
          f"{'covered':>8} {'twice':>6} {'headland m/ha':>13} {'min sep m':>9} {'wait s':>7} {'plan ms':>8}")
    for f in figs:
        if f.error:
            print(f"{f.maneuver:<15} not planned: {f.error}")
            continue
        print(f"{f.maneuver:<15} {f.turns:>5} {f.turn_s_median:>7.1f} {f.total_s:>8.0f} {f.headland_m:>10.2f} "
              f"{f.headland_median_m:>7.2f} {f.coverage_field:>8.1%} {f.overlap_field:>6.1%} "
              f"{f.headland_traffic_m_per_ha:>13.0f} {_sep(f.min_separation_m):>9} {f.waiting_s:>7.0f} {f.plan_ms:>8.0f}")
    for f in figs:
        if f.error is None and f.min_separation_at:
            w = f.min_separation_at
            print(f"{f.maneuver}: closest {w['m']:.3f} m, {' and '.join(w['robots'])} at {w['t_s']:.1f} s, "
                  f"{w['lat']:.7f}, {w['lon']:.7f}")
    if best is None:
        print(f"missionkit: error: {field.name}: no U-turn strategy plans this field", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"maneuver: auto picks {best} (the soonest done)")
    return 0


def _sep(m: float | None) -> str:
    return "-" if m is None else f"{m:.3f}"


FORMATS = ("waypoints", "plan", "geojson", "kml")


def _formats(text: str) -> list[str]:
    chosen = [f.strip() for f in text.split(",") if f.strip()]
    unknown = [f for f in chosen if f not in FORMATS]
    if unknown or not chosen:
        raise InputError(f"--format: unknown format {', '.join(unknown) or '(none)'}; choose from {', '.join(FORMATS)}")
    return chosen


def _plan_from_args(args: argparse.Namespace):
    from missionkit.field import load_field
    from missionkit.planner.plan import plan

    fleet = load_fleet(args.fleet)
    field = load_field(args.field, crs=args.crs)
    if args.headland is not None and not (args.headland >= 0 and math.isfinite(args.headland)):
        raise InputError(f"--headland: must be a depth in metres >= 0, got {args.headland}")
    return plan(field, fleet, headland_m=args.headland)


def cmd_export(args: argparse.Namespace) -> int:
    from missionkit.mission.export import export_files, stale_mission_files

    formats = _formats(args.format)
    if args.max_items is not None and args.max_items < 3:
        raise InputError(f"--max-items: must be at least 3, got {args.max_items}")
    result = _plan_from_args(args)
    files, lines = export_files(result, formats, args.max_items)
    out = Path(args.out)
    for name, data in files.items():
        write_atomic(out / name, data)
    listing = [f.name for f in out.iterdir() if f.is_file()]
    for name in stale_mission_files(listing, [r.name for r in result.fleet.robots], files):
        (out / name).unlink()
        lines.append(f"removed {name}: left by an older export")
    print("\n".join(lines))
    print(f"wrote {len(files)} files in {out}")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from missionkit.mission.formats import read_mission_file
    from missionkit.mission.summary import describe

    print(describe(read_mission_file(args.file), args.file))
    return 0


def cmd_upload(args: argparse.Namespace) -> int:
    from missionkit.link.report import print_results
    from missionkit.mission.clockless import auto_notice
    from missionkit.link.upload import (load_mission_dir, load_params, part_counts, parts_left, run_upload,
                                        select_robots, upload_missions)

    if args.timeout <= 0 or not math.isfinite(args.timeout):
        raise InputError(f"--timeout: must be a positive number of seconds, got {args.timeout}")
    if args.part < 1:
        raise InputError(f"--part: parts are numbered from 1, got {args.part}")
    if args.window is not None and args.window < 1:
        raise InputError(f"--window: at least 1 (one item at a time), got {args.window}")
    if args.retries < 0:
        raise InputError(f"--retries: a number of new attempts >= 0 (0: none), got {args.retries}")
    params = load_params(args.params) if args.params else {}
    robots = [n.strip() for n in args.robots.split(",") if n.strip()] if args.robots is not None else None
    if robots is not None and not robots:
        raise InputError("--robots: give robot names separated by commas, e.g. --robots r2,r5")
    options = dict(timeout=args.timeout, any_vehicle=args.any_vehicle, force=args.force, params=params,
                   sitl=args.sitl, progress=not args.json and sys.stdout.isatty(), retries=args.retries)
    if args.window is not None:
        options["window"] = args.window
    if args.missions is not None:
        if args.max_items is not None or args.crs or args.headland is not None:
            raise InputError("--missions: uploads exported files as they are; --max-items, --crs and --headland "
                             "apply only with --field")
        fleet = select_robots(load_fleet(args.fleet), robots)
        results = upload_missions(fleet, load_mission_dir(fleet, args.missions, args.part), **options)
        notice = None
    else:
        field_plan = _plan_from_args(args)
        results = run_upload(field_plan, part=args.part, max_items=args.max_items, robots=robots, **options)
        counts = part_counts(field_plan, args.max_items)
        notice = parts_left({r.name: counts[r.name] for r in select_robots(field_plan.fleet, robots).robots}, args.part)
    print_results(results, as_json=args.json)
    if not args.json and args.missions is None and (hazard := auto_notice(field_plan.fleet.plan.maneuver)):
        print(hazard)
    if notice and not args.json:
        print(notice)
    return 0 if all(r.result == "verified" for r in results) else EXIT_FAILED


def cmd_sitl(args: argparse.Namespace) -> int:
    from missionkit.link.upload import serve_mocks

    fleet = load_fleet(args.fleet)
    serve_mocks(fleet, loss=args.loss, duplicate=args.duplicate, reorder=args.reorder, latency=args.latency,
                seed=args.seed, request_int=args.request_int, capacity=args.capacity,
                loop_hz=args.loop_hz)
    return 0


def _limit(name: str):
    def parse(text: str) -> float:
        if text.strip().lower() == "off":
            return math.inf
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"a distance in metres > 0, or off; got {text!r}")
        return v
    parse.__name__ = name
    return parse


def _status_table(rows: list[dict]) -> None:
    """The live table, redrawn in place on the terminal."""
    head = f"{'robot':<8}{'part':>5}{'progress (m)':>20}{'speed':>7}{'xte (m)':>9}{'lag (s)':>9}{'form. (m)':>10}  mode"
    lines = [f"fleet clock {rows[0]['clock_s']:8.1f} s", head]
    for r in rows:
        lines.append(f"{r['robot']:<8}{r['part']:>5}{r['progress_m']:>10.1f} / {r['of_m']:<7.0f}{r['speed_m_s']:>7.2f}"
                     f"{r['cross_track_m']:>9.2f}{r['lag_s']:>9.2f}{r['formation_error_m']:>10.2f}  {r['mode']}")
    sys.stderr.write("\x1b[s" + "\n".join(f"\x1b[2K{line}" for line in lines) + "\x1b[u")
    sys.stderr.flush()


def cmd_drive(args: argparse.Namespace) -> int:
    from missionkit.link.drive import DriveOptions, DriveState, drive
    from missionkit.link.transfer import compare
    from missionkit.link.upload import load_mission_dir, load_params, mission_items, mocks_for

    for name in ("timeout", "rate"):
        v = getattr(args, name)
        if not (v > 0 and math.isfinite(v)):
            raise InputError(f"--{name}: must be a positive number, got {v}")
    if args.speedup is not None and not args.sitl:
        raise InputError("--speedup: applies to the mocks of --sitl only")
    if args.stop_after is not None and not args.stop_after > 0:
        raise InputError(f"--stop-after: a number of vehicle seconds > 0, got {args.stop_after}")
    params = load_params(args.params) if args.params else {}
    result_plan = _plan_from_args(args)
    if args.missions is not None:
        planned = mission_items(result_plan, 1, args.max_items)
        for name, items in load_mission_dir(result_plan.fleet, args.missions, 1).items():
            diff = compare(planned[name], items)
            if diff is not None:
                raise InputError(f"{args.missions}: {name}'s mission is not this plan's ({diff}); export it "
                                 "again, or drive without --missions")
    state_file = Path(args.state)
    resume = None
    if args.resume:
        if not state_file.is_file():
            raise InputError(f"{state_file}: no stopped drive to resume (give --state FILE)")
        resume = DriveState.from_json(state_file.read_text(), str(state_file))
    options = DriveOptions(command=args.command, steer=args.steer, rate_hz=args.rate, formation_limit_m=args.formation_limit,
                           separation_limit_m=args.separation_limit, force=args.force, timeout_s=args.timeout,
                           params=params, max_items=args.max_items, limit_s=args.stop_after)
    live = sys.stderr.isatty() and not args.json
    say = (lambda line: print(line, file=sys.stderr, flush=True))

    def go():
        return drive(result_plan, options, resume=resume, status=_status_table if live else None, say=say)

    if args.sitl:
        mock_options = {"speedup": args.speedup} if args.speedup else {}
        with mocks_for(result_plan.fleet, mission_items(result_plan, 1, args.max_items), **mock_options):
            outcome = go()
    else:
        outcome = go()
    if live:
        sys.stderr.write("\n" * (len(result_plan.fleet.robots) + 2))
    if args.log is not None:
        out = Path(args.log)
        if outcome.log is not None:
            from missionkit.plot import drive_png

            for i, name in enumerate(outcome.log.names):
                write_atomic(out / f"{name}.csv", outcome.log.csv_text(i))
            title = (f"{result_plan.field.name}: {len(outcome.log.names)} robots driven "
                     f"({outcome.summary.get('command')}), {outcome.result}")
            write_atomic(out / "drive.png", drive_png(result_plan, outcome.log.column("x_m"),
                                                      outcome.log.column("y_m"), title))
        write_atomic(out / "summary.json", json.dumps(outcome.summary, indent=2) + "\n")
    if outcome.state is not None:
        write_atomic(state_file, outcome.state.to_json())
    elif outcome.result == "completed" and state_file.is_file():
        state_file.unlink()
    if args.json:
        print(json.dumps(outcome.summary, indent=2))
    else:
        s = outcome.summary
        fe = s.get("formation_error_m", {})
        print(f"{outcome.result}" + (f": {outcome.reason}" if outcome.reason else ""))
        for r in s.get("robots", []):
            x = r.get("cross_track_m", {})
            print(f"  {r['name']} (sysid {r['sysid']}): {'completed' if r['completed'] else 'not completed'}"
                  + (f", cross-track p95 {x['p95']:.2f} m, max {x['max']:.2f} m" if x else ""))
        if fe:
            print(f"  formation error p95 {fe['p95']:.2f} m, max {fe['max']:.2f} m; closest approach "
                  f"{s['min_separation_m']} m; {s['duration_s']:.0f} s driven for {s['planned_duration_s']:.0f} s planned")
        if outcome.state is not None:
            print(f"  where each robot stopped is in {state_file}: missionkit drive ... --resume --state {state_file}")
    return 0 if outcome.result == "completed" else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="missionkit", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("fields", help="list the built-in fields with area and vertex count")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=cmd_fields)

    s = sub.add_parser("constraints", help="the virtual robot's limits (paper eq. 1-20, Table I)")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--table", type=int, metavar="N", help="print the paper's Table I for 1..N robots")
    s.set_defaults(func=cmd_constraints)

    s = sub.add_parser("plan", help="plan the fleet's coverage of a field")
    s.add_argument("--field", required=True, help="built-in field id (F1..F6) or a GeoJSON/KML file")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--crs", help="metric CRS to plan in, e.g. EPSG:32631 (default: Lambert-93 in France, else UTM)")
    s.add_argument("--headland", type=float, metavar="M", help="headland depth in metres (overrides the fleet file)")
    s.add_argument("--json", action="store_true", help="print summary.json to stdout")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("compare", help="plan every U-turn strategy and compare time, headland, traffic and separation")
    s.add_argument("--field", required=True, help="built-in field id (F1..F6) or a GeoJSON/KML file")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--crs", help="metric CRS to plan in")
    s.add_argument("--json", action="store_true", help="print the figures as JSON")
    s.set_defaults(func=cmd_compare)

    s = sub.add_parser("export", help="write each robot's mission for Mission Planner, QGroundControl, GIS and Google Earth")
    s.add_argument("--field", required=True, help="built-in field id (F1..F6) or a GeoJSON/KML file")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--format", default=",".join(FORMATS), help="comma-separated: waypoints,plan,geojson,kml (default: all)")
    s.add_argument("--max-items", type=int, metavar="N", help="mission items per upload (overrides plan.max_mission_items)")
    s.add_argument("--crs", help="metric CRS to plan in")
    s.add_argument("--headland", type=float, metavar="M", help="headland depth in metres")
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("upload", help="plan, build and upload every robot's mission, and prove each by reading it back")
    source = s.add_mutually_exclusive_group(required=True)
    source.add_argument("--field", help="built-in field id (F1..F6) or a GeoJSON/KML file: plan, then upload")
    source.add_argument("--missions", metavar="DIR", help="upload the missions `missionkit export` wrote to DIR "
                                                         "(<robot>.waypoints or .plan; <robot>-K with --part K)")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for each vehicle's HEARTBEAT (default 10)")
    s.add_argument("--part", type=int, default=1, help="which part of split missions to upload (default 1)")
    s.add_argument("--robots", metavar="NAMES", help="upload to these robots only, e.g. r2,r5 (a retry); "
                                                     "the plan is still made for the whole fleet")
    s.add_argument("--max-items", type=int, metavar="N", help="mission items per upload (overrides plan.max_mission_items)")
    s.add_argument("--params", metavar="FILE", help="ArduPilot .parm file to set on every robot before uploading")
    s.add_argument("--window", type=int, metavar="N", help="items (upload) and requests (read-back) in "
                   "flight to an ArduPilot vehicle (default 5; 1: one at a time; other autopilots always get 1)")
    s.add_argument("--retries", type=int, default=2, metavar="N", help="upload a robot again from the start, "
                   "up to N more times, when its transfer failed in a way a new attempt can mend (the vehicle "
                   "cancelled, stopped answering, rebooted, or the read-back differs); default 2, 0: never")
    s.add_argument("--any-vehicle", action="store_true", help="accept vehicles that are not ground rovers")
    s.add_argument("--force", action="store_true", help="upload even to a vehicle armed in AUTO")
    s.add_argument("--sitl", action="store_true", help="start a mock ArduPilot Rover on each robot's connection first")
    s.add_argument("--json", action="store_true", help="print the results as JSON")
    s.add_argument("--crs", help="metric CRS to plan in")
    s.add_argument("--headland", type=float, metavar="M", help="headland depth in metres")
    s.set_defaults(func=cmd_upload)

    s = sub.add_parser("sitl", help="run one mock ArduPilot Rover per robot of a fleet until interrupted")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--loss", type=float, default=0.0, help="probability of losing a message, each direction")
    s.add_argument("--duplicate", type=float, default=0.0, help="probability of duplicating a message")
    s.add_argument("--reorder", type=float, default=0.0, help="probability of delivering a message late")
    s.add_argument("--latency", type=float, default=0.0, help="added latency in seconds")
    s.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    s.add_argument("--request-int", action="store_true", help="request items with MISSION_REQUEST_INT, not the legacy MISSION_REQUEST")
    s.add_argument("--capacity", type=int, default=655, help="mission items the mock holds, home included "
                   "(default 655, ArduRover 4.7 SITL's)")
    s.add_argument("--loop-hz", type=float, default=50.0, help="scheduler loops a second that handle received "
                   "messages (default 50, ArduRover 4.7 SITL's SCHED_LOOP_RATE; 0: each message at once)")
    s.set_defaults(func=cmd_sitl)

    s = sub.add_parser("drive", help="drive the fleet: preflight, start together, keep the formation, stop safely")
    s.add_argument("--field", required=True, help="built-in field id (F1..F6) or a GeoJSON/KML file")
    s.add_argument("--fleet", required=True, help="fleet file (path, or a shipped name such as paper-n8)")
    s.add_argument("--missions", metavar="DIR", help="exported missions that must be this plan's (checked first)")
    s.add_argument("--params", metavar="FILE", help="ArduPilot .parm file set on every robot before driving")
    s.add_argument("--command", choices=("guided", "auto"), default="guided",
                   help="guided (default): velocity targets from the plan at one fleet clock, formation kept; "
                        "auto: the uploaded missions in AUTO, watched but not corrected (open loop); formation "
                        "turns only")
    s.add_argument("--steer", choices=("heading", "turn-rate"), default="heading",
                   help="guided: heading (default; Rover's heading controller, curvature fed forward) or "
                        "turn-rate (Rover's steering-rate controller); see README \"Driving the fleet\"")
    s.add_argument("--rate", type=float, default=10.0, help="control steps a vehicle second (default 10)")
    s.add_argument("--formation-limit", type=_limit("formation"), metavar="M|off",
                   help="stop every robot when a formation error passes M metres (default d/2; d for the maneuvers "
                        "independent and realign-before, whose robots turn on paths of their own)")
    s.add_argument("--separation-limit", type=_limit("separation"), metavar="M|off",
                   help="stop every robot when two come closer than M metres (default d/2)")
    s.add_argument("--stop-after", type=float, metavar="S", help="stop the fleet after S vehicle seconds")
    s.add_argument("--force", action="store_true", help="drive robots that are armed already")
    s.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for each vehicle's HEARTBEAT")
    s.add_argument("--max-items", type=int, metavar="N", help="mission items per upload (overrides plan.max_mission_items)")
    s.add_argument("--log", metavar="DIR", help="write one CSV per robot and summary.json to DIR")
    s.add_argument("--state", default="missionkit-drive.json", metavar="FILE",
                   help="where a stopped drive records where it stopped (default missionkit-drive.json)")
    s.add_argument("--resume", action="store_true", help="restart every robot together from where --state says")
    s.add_argument("--sitl", action="store_true", help="drive mock ArduPilot Rovers started on the robots' connections")
    s.add_argument("--speedup", type=float, help="with --sitl: the mocks' vehicle seconds per wall second")
    s.add_argument("--json", action="store_true", help="print the summary as JSON")
    s.add_argument("--crs", help="metric CRS to plan in")
    s.add_argument("--headland", type=float, metavar="M", help="headland depth in metres")
    s.set_defaults(func=cmd_drive)

    s = sub.add_parser("show", help="summarise a .waypoints or .plan mission file")
    s.add_argument("file", help="a Mission Planner .waypoints or QGroundControl .plan file")
    s.set_defaults(func=cmd_show)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; bad input is one line on stderr and exit status 2, never a traceback."""
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except InputError as e:
        print(f"missionkit: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        # the reader went away (`| head`): stop quietly, as other command-line tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILED
    except OSError as e:
        print(f"missionkit: error: {e.filename or ''}: {e.strerror or e}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
