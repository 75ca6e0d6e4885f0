"""Benchmark: upload + read-back of 1000-item missions to 1 and 8 mock ArduPilot Rovers on loopback
(each in its own process, `missionkit sitl`), and the same file loaded by MAVProxy (`wp load`).

Two vehicle models. First the mocks handle what they receive once per scheduler loop at 400 Hz,
as Rover's GCS::update_receive does (the vehicle paces the transfer, as SITL and real rovers do).
Then with `--loop-hz 0`, answering each message at once: the transfer is then bound by this
machine's CPU, and the bench prints the CPU-seconds each side spent and the floor they set (8 mocks
and the uploader share the cores, so 8 robots cannot take less than their CPU-seconds / cores).
Also timed: missionkit with `window=1` (one item at a time, as MAVProxy does), and optionally
(`--latency-ms`) a link latency each way.

Run: python bench/upload.py [--items 1000] [--runs 3] [--latency-ms 0]
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from missionkit.fleet import load_fleet
from missionkit.link.fleet import ARDUPILOT_WINDOW, upload_fleet
from missionkit.mission.formats import waypoints_text
from missionkit.mission.item import Mission, MissionItem

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mission(n: int) -> list[MissionItem]:
    """Home, then waypoints with a speed change every 10 items."""
    lat0, lon0 = 463368000, 34304000
    out = [MissionItem(0, 16, 0, x=lat0, y=lon0, current=1)]
    for i in range(1, n):
        if i % 10 == 1:
            out.append(MissionItem(i, 178, 2, param1=1.0, param2=1.5 + (i % 7) * 0.1, param3=-1.0))
        else:
            out.append(MissionItem(i, 16, 3, x=lat0 + 41 * i, y=lon0 + 29 * i))
    return out


class Mocks:
    """One `missionkit sitl` process per robot (as each real vehicle runs its own autopilot),
    serving n robots on free TCP ports."""

    def __init__(self, n: int, workdir: Path, latency_s: float = 0.0, loop_hz: float = 400.0):
        base = yaml.safe_load((ROOT / "missions/fleets/paper-n8.yaml").read_text())
        robots = [{"name": f"r{i}", "sysid": i, "connection": f"tcp:127.0.0.1:{free_port()}"} for i in range(1, n + 1)]
        self.procs = []
        for r in robots:
            one = workdir / f"mock-{n}-{r['name']}.yaml"
            one.write_text(yaml.safe_dump({**base, "robots": [r]}))
            extra = ["--loop-hz", str(loop_hz)] + (["--latency", str(latency_s)] if latency_s else [])
            self.procs.append(subprocess.Popen([sys.executable, "-m", "missionkit.cli", "sitl", "--fleet", str(one), *extra],
                                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True))
        for proc in self.procs:
            proc.stdout.readline()
        time.sleep(1.0)  # past the mocks' INITIALISING
        self.path = workdir / f"fleet-{n}.yaml"
        self.path.write_text(yaml.safe_dump({**base, "robots": robots}))
        self.fleet = load_fleet(self.path)

    def cpu_seconds(self) -> float:
        """User + system CPU time used so far by every mock process."""
        tick = os.sysconf("SC_CLK_TCK")
        total = 0.0
        for proc in self.procs:
            fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        return total

    def close(self) -> None:
        for proc in self.procs:
            proc.terminate()
        for proc in self.procs:
            proc.wait(timeout=10)


def time_missionkit(fleet, items: list[MissionItem], window: int = ARDUPILOT_WINDOW) -> tuple[float, float]:
    """Wall time of the whole job (heartbeat, upload, read-back) and of the upload phase alone
    (MISSION_COUNT to final ACK, the slowest robot's)."""
    marks: dict[tuple[str, str], float] = {}

    def progress(robot: str, phase: str, done: int, total: int) -> None:
        marks.setdefault((robot, phase), time.perf_counter())

    t = time.perf_counter()
    results = upload_fleet(fleet, {r.name: items for r in fleet.robots}, timeout=10, progress=progress, window=window)
    elapsed = time.perf_counter() - t
    bad = [r for r in results if r.result != "verified"]
    if bad:
        raise SystemExit(f"upload failed: {bad[0].error}")
    upload = max(marks[(r.name, "verify")] - marks[(r.name, "upload")] for r in fleet.robots)
    return elapsed, upload


def time_mavproxy(connection: str, path: Path, workdir: Path) -> tuple[float, float | None]:
    """Wall time from launching MAVProxy to its 'MISSION_ACK ... ACCEPTED', and MAVProxy's own
    figure for the upload ('Loaded N waypoints in T s': from `wp load` to the last item sent)."""
    exe = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
    t = time.perf_counter()
    proc = subprocess.Popen([exe, f"--master={connection}", "--target-system=1", "--non-interactive",
                             "--default-modules=wp", f"--cmd=wp load {path}"], cwd=workdir, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    own = None
    for line in proc.stdout:
        found = re.search(r"Loaded \d+ waypoints in ([\d.]+)s", line)
        if found:
            own = float(found.group(1))
        if "ACCEPTED" in line:
            break
    elapsed = time.perf_counter() - t
    proc.terminate()
    proc.communicate(timeout=20)
    return elapsed, own


def run_fleet(n: int, items: list[MissionItem], runs: int, work: Path, latency_s: float = 0.0,
              loop_hz: float = 400.0) -> dict:
    """Median wall, upload phase and CPU-seconds (mocks, uploader) of `runs` jobs to n mocks."""
    mocks = Mocks(n, work, latency_s, loop_hz)
    rows = []
    try:
        for _ in range(runs):
            mock0, own0 = mocks.cpu_seconds(), time.process_time()
            wall, upload = time_missionkit(mocks.fleet, items)
            rows.append((wall, upload, mocks.cpu_seconds() - mock0, time.process_time() - own0))
    finally:
        mocks.close()
    wall, upload, mock_cpu, own_cpu = (statistics.median(r[i] for r in rows) for i in range(4))
    return {"wall": wall, "upload": upload, "mock_cpu": mock_cpu, "own_cpu": own_cpu}


def time_missionkit_cli(fleet_path: Path, missions: Path) -> float:
    """Wall time from launching `missionkit upload --missions DIR` to its exit (upload and read-back)."""
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "missionkit.cli", "upload", "--missions", str(missions),
                           "--fleet", str(fleet_path), "--json"], capture_output=True, text=True)
    elapsed = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"missionkit upload failed: {proc.stdout}{proc.stderr}")
    return elapsed


def fleet_section(items: list[MissionItem], runs: int, work: Path, loop_hz: float) -> dict:
    """1 and 8 robots: print wall, upload phase, items/s, CPU-seconds and the cores' floor."""
    cores = os.cpu_count() or 1
    fig = {}
    for n in (1, 8):
        f = fig[n] = run_fleet(n, items, runs, work, loop_hz=loop_hz)
        floor = max(f["own_cpu"], (f["mock_cpu"] + f["own_cpu"]) / cores)
        print(f"missionkit  {n} robot(s) x {len(items)} items: {f['wall']:.2f} s in all (heartbeat, upload, "
              f"read-back), upload phase {f['upload']:.2f} s, {n * len(items) / f['wall']:.0f} items/s verified; "
              f"CPU {f['mock_cpu']:.2f} s in the mocks + {f['own_cpu']:.2f} s in missionkit, "
              f"floor on {cores} cores {floor:.2f} s")
    print(f"8 vs 1 robot: {fig[8]['wall'] / fig[1]['wall']:.2f}x (target <= 2x); one after another would take "
          f"{8 * fig[1]['wall']:.2f} s, {8 * fig[1]['wall'] / fig[8]['wall']:.1f}x longer")
    return fig


def mavproxy_section(items: list[MissionItem], runs: int, work: Path, loop_hz: float) -> None:
    """The same file loaded by MAVProxy and by missionkit (API and command) into one mock."""
    missions = work / f"missions-{loop_hz:g}"
    missions.mkdir()
    wp = missions / "r1.waypoints"
    wp.write_text(waypoints_text(Mission("r1", 1, 1, 1, tuple(items))))
    mocks = Mocks(1, work, loop_hz=loop_hz)
    try:
        connection = mocks.fleet.robots[0].connection
        mp = [time_mavproxy(connection, wp, work) for _ in range(runs)]
        mk = [time_missionkit(mocks.fleet, items) for _ in range(runs)]
        lock = [time_missionkit(mocks.fleet, items, window=1) for _ in range(runs)]
        cli = [time_missionkit_cli(mocks.path, missions) for _ in range(runs)]
    finally:
        mocks.close()
    wall = statistics.median(t for t, _ in mp)
    mk_upload, mk_all = statistics.median(u for _, u in mk), statistics.median(t for t, _ in mk)
    lock_upload = statistics.median(u for _, u in lock)
    print(f"MAVProxy wp load, {len(items)} items: {wall:.2f} s from launch to ACK")
    detected = [o for _, o in mp if o is not None]
    if detected:
        mp_upload = statistics.median(detected)
        print(f"missionkit upload phase (MISSION_COUNT to ACK) {mk_upload:.2f} s / MAVProxy's own upload time "
              f"{mp_upload:.2f} s = {mk_upload / mp_upload:.2f} (target <= 0.5)")
        print(f"  one item at a time (window=1), as MAVProxy does: {lock_upload:.2f} s / {mp_upload:.2f} s = "
              f"{lock_upload / mp_upload:.2f}")
        print(f"missionkit whole job (heartbeat, upload, read-back) {mk_all:.2f} s / MAVProxy's own upload time "
              f"{mp_upload:.2f} s = {mk_all / mp_upload:.2f}")
    print(f"missionkit whole job with read-back {mk_all:.2f} s / MAVProxy launch to ACK {wall:.2f} s = {mk_all / wall:.2f}")
    mk_cli = statistics.median(cli)
    print(f"as commands: `missionkit upload --missions` launch to exit (upload and read-back) {mk_cli:.2f} s / "
          f"MAVProxy launch to ACK (upload only) {wall:.2f} s = {mk_cli / wall:.2f} (target <= 0.5)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--items", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--latency-ms", type=float, default=0.0, help="also time a pass with this latency each way (0: skip)")
    args = ap.parse_args()
    items = mission(args.items)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        print("== mocks handling messages once per scheduler loop at 400 Hz, as ArduPilot Rover does ==")
        fleet_section(items, args.runs, work, 400.0)
        mavproxy_section(items, args.runs, work, 400.0)
        if args.latency_ms > 0:
            lat = {n: run_fleet(n, items, 1, work, args.latency_ms / 1000) for n in (1, 8)}
            print(f"with {args.latency_ms:g} ms added each way: 1 robot {lat[1]['wall']:.2f} s, 8 robots "
                  f"{lat[8]['wall']:.2f} s, 8 vs 1 robot: {lat[8]['wall'] / lat[1]['wall']:.2f}x")
        print("== mocks answering each message at once (--loop-hz 0): bound by this machine's CPU ==")
        fleet_section(items, args.runs, work, 0.0)
        mavproxy_section(items, args.runs, work, 0.0)


if __name__ == "__main__":
    os.environ.setdefault("MAVLINK20", "1")
    main()
