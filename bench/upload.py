"""Benchmark: upload + read-back of 1000-item missions to 1 and 8 mock ArduPilot Rovers on loopback
(each in its own process, `missionkit sitl`), and the same file loaded by MAVProxy (`wp load`).

Also prints the CPU-seconds each side spent, and the floor they set on this machine's cores: with
every process on loopback, 8 mocks and the uploader share the cores, so 8 robots cannot take less
than (their CPU-seconds) / cores. A second pass adds a link latency (`--latency-ms`, each way) so
the link, not the shared CPU, is the bottleneck, as on real radios.

Run: python bench/upload.py [--items 1000] [--runs 3] [--latency-ms 2]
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
from missionkit.link.fleet import upload_fleet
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


def time_missionkit(fleet, items: list[MissionItem]) -> tuple[float, float]:
    """Wall time of the whole job (heartbeat, upload, read-back) and of the upload phase alone
    (MISSION_COUNT to final ACK, the slowest robot's)."""
    marks: dict[tuple[str, str], float] = {}

    def progress(robot: str, phase: str, done: int, total: int) -> None:
        marks.setdefault((robot, phase), time.perf_counter())

    t = time.perf_counter()
    results = upload_fleet(fleet, {r.name: items for r in fleet.robots}, timeout=10, progress=progress)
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


def run_fleet(n: int, items: list[MissionItem], runs: int, work: Path, latency_s: float = 0.0) -> dict:
    """Median wall, upload phase and CPU-seconds (mocks, uploader) of `runs` jobs to n mocks."""
    mocks = Mocks(n, work, latency_s)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--items", type=int, default=1000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--latency-ms", type=float, default=2.0, help="added latency each way in the second pass (0: skip)")
    args = ap.parse_args()
    items = mission(args.items)
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        fig = {}
        for n in (1, 8):
            f = fig[n] = run_fleet(n, items, args.runs, work)
            floor = max(f["own_cpu"], (f["mock_cpu"] + f["own_cpu"]) / cores)
            print(f"missionkit  {n} robot(s) x {args.items} items: {f['wall']:.2f} s in all (heartbeat, upload, "
                  f"read-back), upload phase {f['upload']:.2f} s, {n * args.items / f['wall']:.0f} items/s verified; "
                  f"CPU {f['mock_cpu']:.2f} s in the mocks + {f['own_cpu']:.2f} s in missionkit, "
                  f"floor on {cores} cores {floor:.2f} s")
        print(f"8 vs 1 robot: {fig[8]['wall'] / fig[1]['wall']:.2f}x (target <= 2x); one after another would take "
              f"{8 * fig[1]['wall']:.2f} s, {8 * fig[1]['wall'] / fig[8]['wall']:.1f}x longer")
        if args.latency_ms > 0:
            lat = {n: run_fleet(n, items, 1, work, args.latency_ms / 1000) for n in (1, 8)}
            print(f"with {args.latency_ms:g} ms added each way: 1 robot {lat[1]['wall']:.2f} s, 8 robots "
                  f"{lat[8]['wall']:.2f} s, 8 vs 1 robot: {lat[8]['wall'] / lat[1]['wall']:.2f}x")
        (work / "missions").mkdir()
        wp = work / "missions" / "r1.waypoints"
        wp.write_text(waypoints_text(Mission("r1", 1, 1, 1, tuple(items))))
        mocks = Mocks(1, work)
        try:
            connection = mocks.fleet.robots[0].connection
            mp = [time_mavproxy(connection, wp, work) for _ in range(args.runs)]
            mk = [time_missionkit(mocks.fleet, items) for _ in range(args.runs)]
            cli = [time_missionkit_cli(mocks.path, wp.parent) for _ in range(args.runs)]
        finally:
            mocks.close()
        wall = statistics.median(t for t, _ in mp)
        mk_upload = statistics.median(u for _, u in mk)
        mk_all = statistics.median(t for t, _ in mk)
        print(f"MAVProxy wp load, {args.items} items: {wall:.2f} s from launch to ACK")
        detected = [o for _, o in mp if o is not None]
        if detected:
            mp_upload = statistics.median(detected)
            print(f"missionkit upload phase (MISSION_COUNT to ACK) {mk_upload:.2f} s / MAVProxy's own upload time "
                  f"{mp_upload:.2f} s = {mk_upload / mp_upload:.2f} (target <= 0.5)")
            print(f"missionkit whole job (heartbeat, upload, read-back) {mk_all:.2f} s / MAVProxy's own upload time "
                  f"{mp_upload:.2f} s = {mk_all / mp_upload:.2f}")
        print(f"missionkit whole job with read-back {mk_all:.2f} s / MAVProxy launch to ACK {wall:.2f} s = {mk_all / wall:.2f}")
        mk_cli = statistics.median(cli)
        print(f"as commands: `missionkit upload --missions` launch to exit (upload and read-back) {mk_cli:.2f} s / "
              f"MAVProxy launch to ACK (upload only) {wall:.2f} s = {mk_cli / wall:.2f} (target <= 0.5)")


if __name__ == "__main__":
    os.environ.setdefault("MAVLINK20", "1")
    main()
