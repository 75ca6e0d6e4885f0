"""Start n real ArduPilot Rover SITL instances, sysids 1..n, listening on TCP base_port + 10*i.

Usage: python -m sitl.launch_sitl -n 3 [--base-port 5760] [--home LAT,LON,ALT,HDG] (needs ardurover
or sim_vehicle.py on PATH; the instances stop on exit).
"""
from __future__ import annotations

import argparse
import atexit
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

DEFAULT_HOME = (46.3368, 3.4304, 250.0, 0.0)
BINARIES = ("ardurover", "sim_vehicle.py")


class SitlNotFound(RuntimeError):
    """Neither ardurover nor sim_vehicle.py is on PATH."""


@dataclass
class SitlInstance:
    """One running SITL process."""

    index: int
    sysid: int
    port: int
    process: subprocess.Popen[bytes]
    workdir: Path

    @property
    def connection(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"


class SitlFleet:
    """The running instances; `stop()` (or leaving the with-block, or exiting) ends them."""

    def __init__(self, instances: list[SitlInstance]) -> None:
        self.instances = instances
        atexit.register(self.stop)

    @property
    def connections(self) -> list[str]:
        return [i.connection for i in self.instances]

    def stop(self) -> None:
        """Terminate every instance (kill after 5 s) and remove their working directories."""
        for inst in self.instances:
            if inst.process.poll() is None:
                inst.process.terminate()
        for inst in self.instances:
            try:
                inst.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                inst.process.kill()
                inst.process.wait()
            shutil.rmtree(inst.workdir, ignore_errors=True)
        self.instances = []

    def __enter__(self) -> SitlFleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def find_sitl() -> tuple[str, str]:
    """(name, path) of the first SITL launcher on PATH; SitlNotFound otherwise."""
    for name in BINARIES:
        path = shutil.which(name)
        if path:
            return name, path
    raise SitlNotFound("neither ardurover nor sim_vehicle.py is on PATH (install ArduPilot SITL or add it to PATH)")


def write_defaults(workdir: Path, sysid: int) -> Path:
    """A defaults file setting the system id under both names (MAV_SYSID from 4.7, SYSID_THISMAV before)."""
    path = workdir / "missionkit-sysid.parm"
    path.write_text(f"MAV_SYSID {sysid}\nSYSID_THISMAV {sysid}\n", encoding="ascii")
    return path


def sitl_command(name: str, path: str, index: int, defaults: Path, home: tuple[float, ...],
                 base_port: int) -> list[str]:
    """The command line for instance `index` (wiped storage, so the defaults file applies)."""
    location = ",".join(f"{v:g}" for v in home)
    if name == "ardurover":
        ports = ["--base-port", str(base_port)] if base_port != 5760 else []
        return [path, "--model", "rover", "--defaults", str(defaults), "--home", location, "-w", *ports,
                "-I", str(index)]
    extra = ["-A", f"--base-port {base_port}"] if base_port != 5760 else []
    return [path, "-v", "Rover", "-I", str(index), "--no-mavproxy", "--no-rebuild", "-w",
            "--add-param-file", str(defaults), "-l", location, *extra]


def wait_heartbeat(inst: SitlInstance, timeout_s: float) -> None:
    """Connect to the instance until it sends a HEARTBEAT from the expected sysid."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if inst.process.poll() is not None:
            raise RuntimeError(f"SITL instance {inst.index} exited with {inst.process.returncode}; "
                               f"see {inst.workdir / 'sitl.log'}")
        try:
            conn = mavutil.mavlink_connection(inst.connection, source_system=255, retries=0)
        except OSError:
            time.sleep(0.5)
            continue
        try:
            hb = conn.wait_heartbeat(timeout=5)
        finally:
            conn.close()
        if hb is None:
            continue
        if hb.get_srcSystem() != inst.sysid:
            raise RuntimeError(f"SITL instance {inst.index} answers as sysid {hb.get_srcSystem()}, not {inst.sysid}: "
                               "its defaults file was ignored")
        return
    raise RuntimeError(f"SITL instance {inst.index} sent no HEARTBEAT on port {inst.port} within {timeout_s:.0f} s")


def launch(n: int, base_port: int = 5760, home: tuple[float, ...] = DEFAULT_HOME,
           timeout_s: float = 120.0) -> SitlFleet:
    """Start n instances (sysid i+1 on base_port + 10*i) and wait until each answers a HEARTBEAT."""
    name, path = find_sitl()
    instances: list[SitlInstance] = []
    fleet = SitlFleet(instances)
    try:
        for index in range(n):
            workdir = Path(tempfile.mkdtemp(prefix=f"missionkit-sitl{index}-"))
            defaults = write_defaults(workdir, index + 1)
            log = open(workdir / "sitl.log", "wb")
            process = subprocess.Popen(sitl_command(name, path, index, defaults, home, base_port),
                                       cwd=workdir, stdout=log, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL)
            log.close()
            instances.append(SitlInstance(index, index + 1, base_port + 10 * index, process, workdir))
        for inst in instances:
            wait_heartbeat(inst, timeout_s)
    except BaseException:
        fleet.stop()
        raise
    return fleet


def main(argv: list[str] | None = None) -> int:
    """Command line: start, print the connection strings, run until Ctrl-C."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=1, help="number of instances")
    parser.add_argument("--base-port", type=int, default=5760)
    parser.add_argument("--home", default=",".join(f"{v:g}" for v in DEFAULT_HOME), help="LAT,LON,ALT,HDG")
    args = parser.parse_args(argv)
    try:
        home = tuple(float(v) for v in args.home.split(","))
        fleet = launch(args.n, args.base_port, home)
    except (SitlNotFound, RuntimeError, ValueError) as exc:
        print(f"launch_sitl: {exc}", file=sys.stderr)
        return 2
    with fleet:
        for inst in fleet.instances:
            print(f"sysid {inst.sysid}: {inst.connection}", flush=True)
        try:
            while all(i.process.poll() is None for i in fleet.instances):
                time.sleep(1)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
