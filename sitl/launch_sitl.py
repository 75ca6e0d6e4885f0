"""Start real ArduPilot Rover SITL instances, one per robot, and stop every one of them afterwards.

Usage:
  python -m sitl.launch_sitl -n 3 [--binary PATH] [--defaults F1,F2] [--speedup N] [--home LAT,LON,ALT,HDG]
  python -m sitl.launch_sitl --fleet FILE --field F3 [--params FILE]   (one per robot, home at its first waypoint)

The binary is `--binary`, else the ARDUROVER environment variable, else `ardurover` (or `sim_vehicle.py`) on
PATH; the defaults are `--defaults`, else ARDUROVER_DEFAULTS, else a `rover.parm` beside the binary. Each
instance gets its own working directory, its system id (MAV_SYSID, and SYSID_THISMAV for firmware before 4.7)
and listens on TCP 5760 + 10·instance. They run until Ctrl-C; every instance is stopped by its PID, also on
errors, SIGTERM and Ctrl-C.
"""
from __future__ import annotations

import argparse
import atexit
import ctypes
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

DEFAULT_HOME = (46.3368, 3.4304, 250.0, 0.0)
BASE_PORT = 5760
BINARIES = ("ardurover", "sim_vehicle.py")
EKF_POS_HORIZ_ABS = 16
GPS_FIX_3D = 3
INITIALISING = 16

Home = tuple[float, float, float, float]


class SitlError(RuntimeError):
    """SITL could not be found, started or made ready; the message says which instance and why."""


class SitlNotFound(SitlError):
    """No usable binary or defaults file: bad input, named in the message."""



@dataclass(frozen=True)
class SitlBinary:
    """A SITL launcher: `ardurover` itself or ArduPilot's `sim_vehicle.py`, and the defaults it is given."""

    kind: str
    path: Path
    defaults: tuple[Path, ...]


@dataclass
class SitlInstance:
    """One running SITL process."""

    index: int
    sysid: int
    port: int
    home: Home
    process: subprocess.Popen[bytes]
    workdir: Path

    @property
    def connection(self) -> str:
        return f"tcp:127.0.0.1:{self.port}"

    @property
    def log(self) -> Path:
        return self.workdir / "sitl.log"


class SitlFleet:
    """The running instances; `stop()` (or leaving the with-block, or the interpreter exiting) ends them."""

    def __init__(self, instances: list[SitlInstance], keep_workdirs: bool = False) -> None:
        self.instances = instances
        self.keep_workdirs = keep_workdirs
        atexit.register(self.stop)

    @property
    def connections(self) -> list[str]:
        return [i.connection for i in self.instances]

    def stop(self) -> None:
        """Terminate every instance by PID (kill after 5 s) and remove their working directories; a second
        Ctrl-C or SIGTERM meanwhile waits until that is done."""
        instances, self.instances = self.instances, []
        if not instances:
            return
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            self._stop(instances)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def _stop(self, instances: list[SitlInstance]) -> None:
        for inst in instances:
            if inst.process.poll() is None:
                inst.process.send_signal(signal.SIGCONT)  # a test may have stopped it to make it silent
                inst.process.terminate()
        for inst in instances:
            try:
                inst.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                inst.process.kill()
                inst.process.wait()
            if not self.keep_workdirs:
                shutil.rmtree(inst.workdir, ignore_errors=True)

    def __enter__(self) -> SitlFleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def find_binary(binary: str | os.PathLike[str] | None = None,
                defaults: str | Sequence[str | os.PathLike[str]] | None = None) -> SitlBinary:
    """The SITL binary (`binary`, else $ARDUROVER, else PATH) and its defaults files (`defaults`, else
    $ARDUROVER_DEFAULTS, else rover.parm beside the binary, else none)."""
    chosen = binary or os.environ.get("ARDUROVER") or None
    if chosen:
        path = Path(chosen).expanduser()
        source = "--binary" if binary else "ARDUROVER"
        if not path.is_file():
            raise SitlNotFound(f"{source} {path}: no such file")
        if not os.access(path, os.X_OK):
            raise SitlNotFound(f"{source} {path}: not executable")
    else:
        found = next((shutil.which(b) for b in BINARIES if shutil.which(b)), None)
        if found is None:
            raise SitlNotFound("no ArduPilot SITL: give --binary PATH, set ARDUROVER, or put ardurover on PATH")
        path = Path(found)
    kind = "sim_vehicle.py" if path.name == "sim_vehicle.py" else "ardurover"
    wanted = defaults if defaults is not None else os.environ.get("ARDUROVER_DEFAULTS") or None
    if isinstance(wanted, str):
        wanted = [p for p in wanted.split(",") if p]
    if wanted is None:
        beside = path.resolve().parent / "rover.parm"
        files = (beside,) if beside.is_file() else ()
    else:
        files = tuple(Path(p).expanduser() for p in wanted)
        for f in files:
            if not f.is_file():
                raise SitlNotFound(f"defaults file {f}: no such file")
    return SitlBinary(kind, path, files)


def write_id_params(workdir: Path, sysid: int) -> Path:
    """A defaults file setting the system id under both names (MAV_SYSID from 4.7, SYSID_THISMAV before)."""
    path = workdir / "missionkit-sysid.parm"
    path.write_text(f"MAV_SYSID {sysid}\nSYSID_THISMAV {sysid}\n", encoding="ascii")
    return path


def sitl_command(binary: SitlBinary, index: int, defaults: Sequence[Path], home: Home, speedup: float) -> list[str]:
    """The command line for instance `index` (storage wiped, so the defaults apply)."""
    location = ",".join(f"{v:.9g}" for v in home)
    files = ",".join(str(p) for p in defaults)
    if binary.kind == "ardurover":
        return [str(binary.path), "--model", "rover", "--speedup", f"{speedup:g}", "-I", str(index), "-w",
                "--defaults", files, "--home", location]
    return [str(binary.path), "-v", "Rover", "-I", str(index), "--no-mavproxy", "--no-rebuild", "-w",
            "--speedup", f"{speedup:g}", "--add-param-file", files, "-l", location]


def _die_with_parent() -> None:
    """Ask Linux to end the child when the launcher dies, even by SIGKILL (no-op elsewhere)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


@dataclass
class _Readiness:
    heartbeat: bool = False
    initialising: bool = True
    fix: bool = False
    ekf: bool = False

    def ready(self, need_position: bool) -> bool:
        return self.heartbeat and not self.initialising and (not need_position or (self.fix and self.ekf))

    def missing(self) -> str:
        if not self.heartbeat:
            return "no HEARTBEAT"
        if self.initialising:
            return "still INITIALISING"
        parts = [] if self.fix else ["no 3-D GPS fix"]
        return ", ".join(parts + ([] if self.ekf else ["no EKF absolute position"]))


def await_port(inst: SitlInstance, deadline: float) -> None:
    """Wait until `inst` accepts a TCP connection on its SERIAL0 port."""
    while True:
        if inst.process.poll() is not None:
            raise SitlError(f"SITL instance {inst.index} exited with status {inst.process.returncode}; "
                            f"see {inst.log}")
        try:
            socket.create_connection(("127.0.0.1", inst.port), timeout=0.5).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise SitlError(f"SITL instance {inst.index} never listened on TCP {inst.port}; see {inst.log}")
            time.sleep(0.02)


def await_instance(inst: SitlInstance, deadline: float, need_position: bool) -> None:
    """Connect to `inst` until it answers as its sysid and (with need_position) has a 3-D fix and an EKF
    absolute horizontal position; SitlError naming the instance otherwise."""
    state = _Readiness()
    conn = None
    try:
        while time.monotonic() < deadline:
            if inst.process.poll() is not None:
                raise SitlError(f"SITL instance {inst.index} exited with status {inst.process.returncode}; "
                                f"see {inst.log}")
            if conn is None:
                try:
                    conn = mavutil.mavlink_connection(inst.connection, source_system=254, retries=0)
                except OSError:
                    time.sleep(0.2)
                    continue
            msg = conn.recv_match(type=["HEARTBEAT", "GPS_RAW_INT", "EKF_STATUS_REPORT"], blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_srcSystem() != inst.sysid:
                raise SitlError(f"SITL instance {inst.index} answers as sysid {msg.get_srcSystem()}, not "
                                f"{inst.sysid}: its system-id parameter was ignored")
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                state.heartbeat, state.initialising = True, msg.custom_mode == INITIALISING
            elif kind == "GPS_RAW_INT":
                state.fix = msg.fix_type >= GPS_FIX_3D
            else:
                state.ekf = bool(msg.flags & EKF_POS_HORIZ_ABS)
            if state.ready(need_position):
                return
    finally:
        if conn is not None:
            conn.close()
    what = "ready" if need_position else "out of INITIALISING"
    raise SitlError(f"SITL instance {inst.index} (port {inst.port}) not {what} in time: {state.missing()}; "
                    f"see {inst.log}")


def launch(n: int | None = None, *, binary: str | os.PathLike[str] | None = None,
           defaults: str | Sequence[str | os.PathLike[str]] | None = None, params: Sequence[Path] = (),
           homes: Sequence[Home] | None = None, sysids: Sequence[int] | None = None,
           instances: Sequence[int] | None = None, first_instance: int = 0, speedup: float = 1.0,
           wait_ready: bool = True, until: str | None = None, timeout_s: float = 120.0,
           keep_workdirs: bool = False) -> SitlFleet:
    """Start n instances (sysid i+1 on TCP 5760 + 10·(first_instance+i) unless `sysids`/`instances` say
    otherwise; home `homes[i]`, else DEFAULT_HOME) and wait `until` each is "listening" (its TCP port takes
    a connection; it is then still INITIALISING), "booted" (answers as its sysid, out of INITIALISING) or
    "ready" (also a 3-D fix and an EKF absolute position); `wait_ready` False means "booted"."""
    until = until or ("ready" if wait_ready else "booted")
    if until not in ("listening", "booted", "ready"):
        raise ValueError(f"until must be listening, booted or ready, got {until!r}")
    count = n if n is not None else len(homes or sysids or instances or ())
    if count < 1:
        raise ValueError(f"-n: at least one instance is needed, got {count}")
    if speedup <= 0:
        raise ValueError(f"--speedup must be > 0, got {speedup:g}")
    for name, seq in (("homes", homes), ("sysids", sysids), ("instances", instances)):
        if seq is not None and len(seq) != count:
            raise ValueError(f"{len(seq)} {name} for {count} instances")
    found = find_binary(binary, defaults)
    indices = list(instances) if instances is not None else [first_instance + i for i in range(count)]
    ids = list(sysids) if sysids is not None else [i + 1 for i in range(count)]
    places = list(homes) if homes is not None else [DEFAULT_HOME] * count
    running: list[SitlInstance] = []
    fleet = SitlFleet(running, keep_workdirs)
    try:
        for index, sysid, home in zip(indices, ids, places):
            workdir = Path(tempfile.mkdtemp(prefix=f"missionkit-sitl{index}-"))
            files = [*found.defaults, *params, write_id_params(workdir, sysid)]
            with open(workdir / "sitl.log", "wb") as log:
                process = subprocess.Popen(sitl_command(found, index, files, home, speedup), cwd=workdir,
                                           stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                           preexec_fn=_die_with_parent)
            running.append(SitlInstance(index, sysid, BASE_PORT + 10 * index, home, process, workdir))
        deadline = time.monotonic() + timeout_s
        for inst in running:
            if until == "listening":
                await_port(inst, deadline)
            else:
                await_instance(inst, deadline, until == "ready")
    except BaseException:
        fleet.stop()
        raise
    return fleet


def fleet_layout(fleet_file: str, field: str | None, missions_dir: str | None, alt_m: float = 0.0
                 ) -> tuple[list[int], list[int], list[Home]]:
    """(instances, sysids, homes) for one instance per robot of a fleet file: the instance from the robot's
    TCP port (5760 + 10·i on loopback), home at its mission's first waypoint facing its first leg (from the
    plan of `field`, or the exported files in `missions_dir`; DEFAULT_HOME when neither is given)."""
    from missionkit.errors import InputError
    from missionkit.fleet import load_fleet, parse_connection
    from missionkit.mission.start import mission_start

    fleet = load_fleet(fleet_file)
    indices = []
    for r in fleet.robots:
        scheme, host, port = parse_connection(r.connection)
        offset = (port or 0) - BASE_PORT
        if scheme != "tcp" or host not in ("127.0.0.1", "localhost") or offset < 0 or offset % 10:
            raise InputError(f"{fleet.source}: robot {r.name}'s connection {r.connection} is not a SITL port "
                             f"(tcp:127.0.0.1:{BASE_PORT} + 10·i)")
        indices.append(offset // 10)
    missions: dict[str, list] = {}
    if missions_dir is not None:
        from missionkit.link.upload import load_mission_dir
        missions = load_mission_dir(fleet, missions_dir)
    elif field is not None:
        from missionkit.field import load_field
        from missionkit.link.upload import mission_items
        from missionkit.planner.plan import plan
        missions = mission_items(plan(load_field(field), fleet), 1, None)
    homes = [mission_start(missions[r.name]).home(alt_m) if r.name in missions else DEFAULT_HOME
             for r in fleet.robots]
    return indices, [r.sysid for r in fleet.robots], homes


def _parse_home(text: str) -> Home:
    values = [float(v) for v in text.split(",")]
    if len(values) != 4:
        raise ValueError(f"--home takes LAT,LON,ALT,HEADING, got {text!r}")
    return (values[0], values[1], values[2], values[3])


def main(argv: list[str] | None = None) -> int:
    """Command line: start, print each instance's connection, run until Ctrl-C or SIGTERM, stop them all."""
    parser = argparse.ArgumentParser(prog="python -m sitl.launch_sitl", description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=None, help="number of instances (default 1, or one per robot)")
    parser.add_argument("--fleet", help="one instance per robot of this fleet file, on the ports it names")
    parser.add_argument("--field", help="with --fleet: home of each instance at its robot's first waypoint")
    parser.add_argument("--missions", help="with --fleet: the same, from exported mission files")
    parser.add_argument("--binary", help="ardurover or sim_vehicle.py (default: $ARDUROVER, then PATH)")
    parser.add_argument("--defaults", help="comma-separated defaults files (default: $ARDUROVER_DEFAULTS, "
                                           "then rover.parm beside the binary)")
    parser.add_argument("--params", action="append", default=[], help="another parameter file, applied last")
    parser.add_argument("--home", help="LAT,LON,ALT,HEADING for every instance")
    parser.add_argument("--first-instance", type=int, default=0, help="-I of the first instance (port 5760+10·I)")
    parser.add_argument("--speedup", type=float, default=1.0, help="simulation speed-up (shortens the wait)")
    parser.add_argument("--no-wait-ready", action="store_true", help="do not wait for GPS fix and EKF position")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for all instances")
    parser.add_argument("--keep-logs", action="store_true", help="keep each instance's working directory "
                        "(sitl.log, eeprom.bin, logs/) after stopping")
    args = parser.parse_args(argv)
    from missionkit.errors import InputError
    try:
        for p in args.params:
            if not Path(p).is_file():
                raise InputError(f"--params {p}: no such file")
        if args.fleet:
            indices, sysids, homes = fleet_layout(args.fleet, args.field, args.missions)
            if args.home:
                homes = [_parse_home(args.home)] * len(homes)
            kwargs = dict(instances=indices, sysids=sysids, homes=homes)
        else:
            n = args.n or 1
            kwargs = dict(n=n, first_instance=args.first_instance,
                          homes=[_parse_home(args.home) if args.home else DEFAULT_HOME] * n)
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
        fleet = launch(binary=args.binary, defaults=args.defaults, params=[Path(p) for p in args.params],
                       speedup=args.speedup, wait_ready=not args.no_wait_ready, timeout_s=args.timeout,
                       keep_workdirs=args.keep_logs, **kwargs)
    except (SitlError, InputError, ValueError) as exc:
        print(f"launch_sitl: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, (SitlNotFound, InputError, ValueError)) else 1
    except KeyboardInterrupt:
        return 1
    with fleet:
        for inst in fleet.instances:
            lat, lon, _, hdg = inst.home
            print(f"sysid {inst.sysid}: {inst.connection} (instance {inst.index}, home {lat:.7f},{lon:.7f} "
                  f"heading {hdg:.1f}, log {inst.log}, pid {inst.process.pid})", flush=True)
        try:
            while all(i.process.poll() is None for i in fleet.instances):
                time.sleep(0.5)
            gone = [i for i in fleet.instances if i.process.poll() is not None]
            for i in gone:
                print(f"launch_sitl: instance {i.index} exited with status {i.process.returncode}; "
                      "stopping the others", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            return 0


if __name__ == "__main__":
    sys.exit(main())
