"""Bench: `missionkit drive` on real ArduRover SITL (or the mocks): open loop beside supervised, same
missions, same run, and the faults (a robot's SITL killed, or switched to HOLD by hand) then --resume.

For each way of commanding (`auto`: the uploaded missions in AUTO, only watched, stop limits off;
`guided`: velocity targets on one fleet clock, default stop limits) a fresh fleet is started with every
robot at its mission's start, driven through `missionkit.link.drive.drive`, and judged by the truth
(SIMSTATE): formation error |neighbour distance − the plan's at the same fleet time|, closest approach,
cross-track on passes and in turns, duration against the plan, who completed.

Run: python bench/formation.py --field F5 --fleet paper-n3 [--binary PATH | env ARDUROVER] [--speedup 5]
     [--commands auto,guided] [--duration S] [--params FILE] [--fault kill|hold --fault-at S --fault-robot K]
     [--mock] [--save FILE]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missionkit.drive.progress import Progress, locate, path_index  # noqa: E402
from missionkit.drive.record import percentiles  # noqa: E402
from missionkit.field import load_field  # noqa: E402
from missionkit.fleet import Robot, load_fleet  # noqa: E402
from missionkit.link.drive import DriveOptions, DriveResult, drive  # noqa: E402
from missionkit.link.upload import load_params, mission_items, mocks_for  # noqa: E402
from missionkit.mission.start import mission_start  # noqa: E402
from missionkit.planner.plan import plan  # noqa: E402
from sitl import launch_sitl  # noqa: E402

MOCK_QUICK = dict(init_seconds=0.2, gps_fix_s=0.3, prearm_s=0.3, ekf_ready_s=0.4, home_delay_s=0.0)


@contextlib.contextmanager
def fleet_at_starts(p, a, homes=None):
    """The plan re-pointed at n fresh autopilots, each at its mission's start (or at `homes`)."""
    first = mission_items(p, 1, a.max_items)
    homes = homes or [mission_start(first[r.name]).home() for r in p.fleet.robots]
    if a.mock:
        fleet = p.fleet.with_robots([Robot(r.name, r.sysid, f"tcp:127.0.0.1:{5760 + 10 * (a.first_instance + k)}")
                                     for k, r in enumerate(p.fleet.robots)])
        with mocks_for(fleet, first, speedup=a.speedup, **MOCK_QUICK) as mocks:
            yield plan(p.field, fleet), mocks
        return
    with launch_sitl.launch(len(homes), binary=a.binary, homes=homes, first_instance=a.first_instance,
                            speedup=a.speedup, until="ready", timeout_s=600) as sitl:
        fleet = p.fleet.with_robots([Robot(r.name, i.sysid, i.connection) for r, i in zip(p.fleet.robots, sitl.instances)])
        yield plan(p.field, fleet), sitl


def truth_figures(p, out: DriveResult) -> dict:
    """Figures from the true positions (SIMSTATE) recorded at every control step."""
    if out.truth is None or out.log is None:
        return {}
    lat, lon = out.truth[:, :, 0], out.truth[:, :, 1]
    ok = np.all(np.isfinite(lat), axis=1)
    lat, lon = lat[ok], lon[ok]
    x, y = p.field.to_metric(lon, lat)
    x, y = np.asarray(x), np.asarray(y)
    clock = out.log.column("fleet_clock_s")[ok][:, 0]
    px = np.array([np.interp(clock, r.t, r.x) for r in p.robots]).T
    py = np.array([np.interp(clock, r.t, r.y) for r in p.robots]).T
    pair = np.abs(np.hypot(np.diff(x, axis=1), np.diff(y, axis=1)) - np.hypot(np.diff(px, axis=1), np.diff(py, axis=1)))
    n = x.shape[1]
    sep = min(float(np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]).min()) for i in range(n) for j in range(i + 1, n))
    xte = {"pass": [], "turn": [], "connection": []}
    start = out.log.column("progress_m")[ok][0] if ok.any() else np.zeros(len(p.robots))
    for i, traj in enumerate(p.robots):
        idx = path_index(traj)
        s0 = float(start[i])
        prev = Progress(s0, 0.0, 0.0, "pass", 0, s0)
        for xi, yi in zip(x[:, i], y[:, i]):
            prev = locate(idx, float(xi), float(yi), prev, 6.0)
            xte[prev.segment].append(prev.cross_track_m)
    settled = pair[np.argmax(pair.max(axis=1) < 0.5):] if (pair.max(axis=1) < 0.5).any() else pair
    return {"formation_error_m": percentiles(pair).as_dict(), "min_separation_m": round(sep, 3),
            "formation_error_once_formed_m": percentiles(settled).as_dict(),
            **{f"cross_track_{k}_m": percentiles(np.array(v)).as_dict() for k, v in xte.items() if v}}


def after_stop(q, fleet, a, seconds: float = 8.0) -> dict:
    """Where the robots still alive came to rest after the stop: truth (SIMSTATE) of each, for `seconds`
    of vehicle time; the closest approach between any two of them over that time."""
    if a.mock:
        return {}
    conns = {}
    for k, inst in enumerate(fleet.instances):
        if inst.process.poll() is None:
            c = mavutil.mavlink_connection(inst.connection, source_system=251)
            c.mav.command_long_send(inst.sysid, 1, 511, 0, 164, 50000, 0, 0, 0, 0, 0)
            conns[k] = c
    track: dict[int, list] = {k: [] for k in conns}
    end = time.monotonic() + seconds / a.speedup
    while time.monotonic() < end:
        for k, c in conns.items():
            while (m := c.recv_msg()) is not None:
                if m.get_type() == "SIMSTATE":
                    track[k].append((time.monotonic(), m.lat * 1e-7, m.lng * 1e-7))
        time.sleep(0.005)
    for c in conns.values():
        c.close()
    grid = np.linspace(max(t[0][0] for t in track.values() if t), min(t[-1][0] for t in track.values() if t), 200)
    xy = {}
    for k, t in track.items():
        arr = np.array(t)
        x, y = q.field.to_metric(arr[:, 2], arr[:, 1])
        xy[k] = (np.interp(grid, arr[:, 0], x), np.interp(grid, arr[:, 0], y))
    keys = sorted(xy)
    sep = min((float(np.hypot(xy[i][0] - xy[j][0], xy[i][1] - xy[j][1]).min())
               for n, i in enumerate(keys) for j in keys[n + 1:]), default=None)
    moved = {q.fleet.robots[k].name: round(float(np.hypot(xy[k][0][-1] - xy[k][0][0], xy[k][1][-1] - xy[k][1][0])), 3)
             for k in keys}
    return {"min_separation_m": None if sep is None else round(sep, 3), "moved_in_last_s_m": moved}


@contextlib.contextmanager
def restart(q, fleet, a, k: int, out: DriveResult):
    """Start robot k's SITL again where it was last seen (a killed instance keeps nothing)."""
    i = q.fleet.robots[k]
    lat, lon = out.truth[-1, k]
    hdg = 0.0
    if out.log is not None:
        xs, ys = out.log.column("x_m")[-5:, k], out.log.column("y_m")[-5:, k]
        hdg = math.degrees(math.atan2(xs[-1] - xs[0], ys[-1] - ys[0])) % 360
    inst = fleet.instances[k]
    with launch_sitl.launch(1, binary=a.binary, homes=[(float(lat), float(lon), 0.0, hdg)], sysids=[i.sysid],
                            instances=[a.first_instance + k], speedup=a.speedup, until="ready", timeout_s=600) as s:
        del inst
        yield s


def one(p, a, command: str, fault: str | None = None) -> dict:
    options = DriveOptions(command=command, params=load_params(a.params) if a.params else {}, steer=a.steer,
                           formation_limit_m=math.inf if command == "auto" else None,
                           separation_limit_m=math.inf if command == "auto" else None,
                           limit_s=a.duration, max_items=a.max_items, ready_timeout_s=600)
    t0 = time.monotonic()
    with fleet_at_starts(p, a) as (q, fleet):
        injected = {}

        def status(rows):
            if fault and not injected and rows[0]["clock_s"] >= a.fault_at:
                k = a.fault_robot
                injected.update(at=time.monotonic(), robot=q.fleet.robots[k].name)
                if fault == "kill":
                    os.kill(fleet.instances[k].process.pid, signal.SIGKILL)
                else:
                    conn = fleet.instances[k].connection if not a.mock else fleet[k].gcs_connection
                    port = int(conn.rsplit(":", 1)[1]) + (0 if a.mock else 2)
                    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250)
                    c.mav.command_long_send(q.fleet.robots[k].sysid, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)
                    time.sleep(0.05)
                    c.close()
            if not a.quiet and int(rows[0]["clock_s"]) % 60 == 0:
                print(f"  {command}: clock {rows[0]['clock_s']:.0f} s, "
                      + ", ".join(f"{r['robot']} xte {r['cross_track_m']:+.2f} form {r['formation_error_m']:.2f}"
                                  for r in rows), flush=True)

        out = drive(q, options, status=status, say=(None if a.quiet else lambda s: print("  " + s, flush=True)))
        if a.log and out.log is not None:
            d = Path(a.log) / command
            d.mkdir(parents=True, exist_ok=True)
            for i, name in enumerate(out.log.names):
                (d / f"{name}.csv").write_text(out.log.csv_text(i))
            if out.truth is not None:
                np.save(d / "truth.npy", out.truth)
        figures = {"command": command, "result": out.result, "reason": out.reason,
                   "completed": [r["completed"] for r in out.summary["robots"]],
                   "duration_s": out.summary.get("duration_s"), "planned_duration_s": out.summary.get("planned_duration_s"),
                   "start_spread_ms": out.summary.get("start_spread_ms"), "hold_ms": out.summary.get("hold_ms"),
                   "brake_ms": out.summary.get("brake_ms"),
                   "fleet_clock_s": out.summary.get("fleet_clock_s"),
                   "reported": {k: out.summary.get(k) for k in ("formation_error_m", "min_separation_m", "cross_track_m")},
                   "truth": truth_figures(q, out), "wall_s": round(time.monotonic() - t0, 1)}
        if fault:
            figures["fault"] = {"kind": fault, **injected}
            figures["after_stop"] = after_stop(q, fleet, a)
            if out.state is not None:
                with contextlib.ExitStack() as stack:
                    if fault == "kill":
                        stack.enter_context(restart(q, fleet, a, a.fault_robot, out))
                    again = drive(q, replace(options, limit_s=a.resume_for),
                                  resume=out.state, say=None if a.quiet else lambda s: print("  " + s, flush=True))
                if a.log and again.log is not None:
                    d = Path(a.log) / f"{command}-resume"
                    d.mkdir(parents=True, exist_ok=True)
                    for i, name in enumerate(again.log.names):
                        (d / f"{name}.csv").write_text(again.log.csv_text(i))
                figures["resume"] = {"result": again.result, "reason": again.reason,
                                     "duration_s": again.summary.get("duration_s"),
                                     "start_spread_ms": again.summary.get("start_spread_ms"),
                                     "truth": truth_figures(q, again)}
    return figures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--field", default="F5")
    ap.add_argument("--fleet", default="paper-n3")
    ap.add_argument("--binary", default=None)
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--commands", default="auto,guided")
    ap.add_argument("--duration", type=float, default=None, help="vehicle seconds at most per drive")
    ap.add_argument("--params", default=None)
    ap.add_argument("--max-items", type=int, default=None)
    ap.add_argument("--first-instance", type=int, default=60)
    ap.add_argument("--steer", choices=("turn-rate", "heading"), default="heading")
    ap.add_argument("--fault", choices=("kill", "hold"), default=None)
    ap.add_argument("--fault-at", type=float, default=120.0, help="fleet clock (s) at which to inject the fault")
    ap.add_argument("--fault-robot", type=int, default=1)
    ap.add_argument("--resume-for", type=float, default=None, help="vehicle seconds to drive after --resume")
    ap.add_argument("--mock", action="store_true", help="drive the mocks instead of real SITL")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--save", default=None)
    ap.add_argument("--log", default=None, help="directory for each run's CSV files and truth")
    a = ap.parse_args(argv)
    if not a.mock:
        a.binary = str(launch_sitl.find_binary(a.binary).path)
    p = plan(load_field(a.field), load_fleet(a.fleet))
    runs = []
    commands = [c.strip() for c in a.commands.split(",") if c.strip()]
    for command in commands:
        runs.append(one(p, a, command, a.fault if command == "guided" else None))
        print(json.dumps(runs[-1]), flush=True)
    report = {"field": a.field, "fleet": a.fleet, "speedup": a.speedup, "sitl": "mock" if a.mock else a.binary,
              "runs": runs}
    if a.save:
        Path(a.save).write_text(json.dumps(report, indent=1))
    print(f"\n{a.field} x {a.fleet} ({'mock' if a.mock else 'ArduRover SITL'}, speedup {a.speedup:g})")
    print(f"{'':34}" + "".join(f"{r['command']:>16}" for r in runs))
    rows = [("result", lambda r: r["result"]),
            ("formation error p95 (m, truth)", lambda r: r["truth"].get("formation_error_m", {}).get("p95")),
            ("formation error max (m, truth)", lambda r: r["truth"].get("formation_error_m", {}).get("max")),
            ("closest approach (m, truth)", lambda r: r["truth"].get("min_separation_m")),
            ("cross-track pass p95 (m)", lambda r: r["truth"].get("cross_track_pass_m", {}).get("p95")),
            ("cross-track turn p95 (m)", lambda r: r["truth"].get("cross_track_turn_m", {}).get("p95")),
            ("cross-track turn max (m)", lambda r: r["truth"].get("cross_track_turn_m", {}).get("max")),
            ("duration / planned", lambda r: round(r["duration_s"] / r["planned_duration_s"], 3)
             if r.get("duration_s") and r.get("planned_duration_s") else None),
            ("fleet clock behind (s)", lambda r: round(r["duration_s"] - r["fleet_clock_s"], 1)
             if r.get("duration_s") and r.get("fleet_clock_s") is not None else None),
            ("start spread (ms)", lambda r: r["start_spread_ms"][0] if r.get("start_spread_ms") else None),
            ("wall (s)", lambda r: r["wall_s"])]
    for label, get in rows:
        print(f"{label:34}" + "".join(f"{str(get(r)):>16}" for r in runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
