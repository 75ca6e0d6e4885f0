"""The real-SITL launcher: where it finds the binary and its defaults, what command it runs, one instance
per robot with its home at the robot's first waypoint, and every instance stopped by PID. Driven here by a
stand-in `ardurover` (a mock rover behind ardurover's command line); with MISSIONKIT_SITL=ardupilot, also by
the real one."""
from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from missionkit.field import load_field
from missionkit.fleet import load_fleet
from missionkit.link.upload import mission_items
from missionkit.mission.item import MissionItem
from missionkit.mission.start import mission_start
from missionkit.planner.plan import plan
from sitl import launch_sitl
from sitl.fixture import real_sitl_binary, wants_real_sitl

ROOT = Path(__file__).resolve().parents[1]
FIRST = 60  # instances 60.. (TCP 6360..): away from a SITL of the developer's own


def fake_ardurover(directory: Path, name: str = "ardurover") -> Path:
    """An executable that takes ardurover's options and serves a mock rover on TCP 5760 + 10·I with the
    MAV_SYSID of its defaults files and its --home."""
    path = directory / name
    path.write_text(textwrap.dedent(f"""\
        #!{sys.executable}
        import argparse, signal, sys, time
        sys.path.insert(0, {str(ROOT)!r})
        p = argparse.ArgumentParser()
        p.add_argument("--model"); p.add_argument("--speedup"); p.add_argument("-I", type=int)
        p.add_argument("-w", action="store_true"); p.add_argument("--defaults"); p.add_argument("--home")
        a = p.parse_args()
        import os
        if os.environ.get("FAKE_ARDUROVER_DIE") == str(a.I):
            sys.exit(3)
        sysid = 1
        for f in a.defaults.split(","):
            for line in open(f):
                parts = line.split()
                if parts and parts[0] == "MAV_SYSID":
                    sysid = int(float(parts[1]))
        lat, lon, alt, hdg = (float(v) for v in a.home.split(","))
        open("args.txt", "w").write(" ".join(sys.argv[1:]))
        from sitl.mock import MockRover
        m = MockRover(f"tcp:127.0.0.1:{{5760 + 10 * a.I}}", sysid=sysid, home=(lat, lon, alt), init_seconds=0.2).start()
        signal.signal(signal.SIGTERM, lambda *_: (time.sleep(0.3), sys.exit(0)))  # a moment to shut down
        while True:
            time.sleep(1)
        """))
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


@pytest.fixture
def no_sitl_env(monkeypatch, tmp_path):
    monkeypatch.delenv("ARDUROVER", raising=False)
    monkeypatch.delenv("ARDUROVER_DEFAULTS", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))


def test_without_any_binary_the_launcher_says_so_in_one_line(no_sitl_env, capsys):
    assert launch_sitl.main(["-n", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--binary" in err and "ARDUROVER" in err and "ardurover" in err


def test_binary_from_option_then_environment_then_path(no_sitl_env, monkeypatch, tmp_path):
    for d in ("opt", "env", "path", "empty"):
        (tmp_path / d).mkdir()
    opt, env, on_path = (fake_ardurover(tmp_path / d) for d in ("opt", "env", "path"))
    monkeypatch.setenv("PATH", str(tmp_path / "path"))
    assert launch_sitl.find_binary().path == on_path
    monkeypatch.setenv("ARDUROVER", str(env))
    assert launch_sitl.find_binary().path == env
    assert launch_sitl.find_binary(opt).path == opt


def test_defaults_from_option_then_environment_then_beside_the_binary(no_sitl_env, monkeypatch, tmp_path):
    binary = fake_ardurover(tmp_path)
    assert launch_sitl.find_binary(binary).defaults == ()
    beside = tmp_path / "rover.parm"
    beside.write_text("WP_SPEED 5\n")
    assert launch_sitl.find_binary(binary).defaults == (beside,)
    a, b = tmp_path / "a.parm", tmp_path / "b.parm"
    a.write_text("X 1\n"), b.write_text("Y 1\n")
    monkeypatch.setenv("ARDUROVER_DEFAULTS", f"{a},{b}")
    assert launch_sitl.find_binary(binary).defaults == (a, b)
    assert launch_sitl.find_binary(binary, [b]).defaults == (b,)


@pytest.mark.parametrize("make, message", [
    (lambda d: d / "nothing", "no such file"),
    (lambda d: (d / "plain").write_text("x") and d / "plain", "not executable"),
])
def test_a_bad_binary_is_named(no_sitl_env, tmp_path, capsys, make, message):
    path = make(tmp_path)
    assert launch_sitl.main(["--binary", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(path) in err and message in err and "\n" not in err


def test_command_line_and_system_id_file(tmp_path):
    binary = launch_sitl.SitlBinary("ardurover", tmp_path / "ardurover", (tmp_path / "rover.parm",))
    ids = launch_sitl.write_id_params(tmp_path, 3)
    assert ids.read_text().splitlines() == ["MAV_SYSID 3", "SYSID_THISMAV 3"]
    cmd = launch_sitl.sitl_command(binary, 2, [*binary.defaults, ids], (46.3, 3.4, 250.0, 62.5), 5.0)
    assert cmd[0] == str(binary.path) and cmd[cmd.index("--model") + 1] == "rover"
    assert cmd[cmd.index("-I") + 1] == "2" and "-w" in cmd and cmd[cmd.index("--speedup") + 1] == "5"
    assert cmd[cmd.index("--defaults") + 1] == f"{tmp_path / 'rover.parm'},{ids}"
    assert cmd[cmd.index("--home") + 1] == "46.3,3.4,250,62.5"


def test_mission_start_is_the_first_waypoint_facing_the_next():
    home = MissionItem(0, 16, 0, x=463368000, y=34304000)
    speed = MissionItem(1, 178, 2, param2=2.0)
    north = [home, speed, MissionItem(2, 16, 3, x=463368000, y=34304000), MissionItem(3, 16, 3, x=463368000, y=34304000),
             MissionItem(4, 16, 3, x=463378000, y=34304000)]
    start = mission_start(north)
    assert (start.lat, start.lon) == (46.3368, 3.4304) and start.heading_deg == pytest.approx(0.0, abs=1e-6)
    east = north[:3] + [MissionItem(3, 16, 3, x=463368000, y=34314000)]
    assert mission_start(east).heading_deg == pytest.approx(90.0, abs=0.01)
    west = north[:3] + [MissionItem(3, 16, 3, x=463368000, y=34294000)]
    assert mission_start(west).heading_deg == pytest.approx(270.0, abs=0.01)
    with pytest.raises(ValueError, match="no waypoint"):
        mission_start([home, speed])


def test_fleet_layout_puts_each_instance_on_its_robots_port_and_first_waypoint():
    fleet = "paper-n3"
    indices, sysids, homes = launch_sitl.fleet_layout(fleet, "F5", None)
    assert indices == [0, 1, 2] and sysids == [1, 2, 3]
    missions = mission_items(plan(load_field("F5"), load_fleet(fleet)), 1, None)
    for home, robot in zip(homes, ("r1", "r2", "r3")):
        first = next(i for i in missions[robot] if i.is_nav)
        assert home[:2] == (first.lat, first.lon)
        assert home[3] == pytest.approx(mission_start(missions[robot]).heading_deg)
    assert len({h[:2] for h in homes}) == 3


def test_fleet_layout_refuses_a_connection_that_is_no_sitl_port(tmp_path):
    import yaml

    from missionkit.errors import InputError
    from sitl.fixture import fleet_dict

    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(fleet_dict(["tcp:127.0.0.1:5760", "udp:127.0.0.1:14550"])))
    with pytest.raises(InputError, match="r2.*not a SITL port"):
        launch_sitl.fleet_layout(str(path), None, None)


def test_launch_gives_each_instance_its_sysid_home_and_workdir_and_stops_them_by_pid(tmp_path):
    from sitl.fixture import read_param

    binary = fake_ardurover(tmp_path)
    homes = [(46.1, 3.1, 200.0, 10.0), (46.2, 3.2, 210.0, 20.0)]
    with launch_sitl.launch(binary=binary, defaults=[], homes=homes, sysids=[4, 7], first_instance=FIRST,
                            until="booted", timeout_s=20) as fleet:
        insts = list(fleet.instances)
        assert [i.sysid for i in insts] == [4, 7] and [i.port for i in insts] == [6360, 6370]
        assert len({i.workdir for i in insts}) == 2
        for inst, home in zip(insts, homes):
            args = (inst.workdir / "args.txt").read_text()
            assert f"--home {','.join(f'{v:g}' for v in home)}" in args and f"-I {inst.index}" in args
            assert read_param(inst.connection, inst.sysid, "MAV_SYSID") == inst.sysid
    assert all(i.process.poll() is not None for i in insts)
    assert not any(i.workdir.exists() for i in insts)


def test_an_instance_that_dies_at_start_stops_the_others(tmp_path, monkeypatch):
    binary = fake_ardurover(tmp_path)
    monkeypatch.setenv("FAKE_ARDUROVER_DIE", str(FIRST + 1))
    procs = []
    real_popen = subprocess.Popen

    def spy(*args, **kwargs):
        procs.append(real_popen(*args, **kwargs))
        return procs[-1]

    monkeypatch.setattr(launch_sitl.subprocess, "Popen", spy)
    with pytest.raises(launch_sitl.SitlError, match=f"instance {FIRST + 1} exited with status 3"):
        launch_sitl.launch(3, binary=binary, defaults=[], first_instance=FIRST, until="booted", timeout_s=20)
    assert len(procs) == 3 and all(p.poll() is not None for p in procs)


@pytest.mark.parametrize("signals", [1, 2])
def test_the_command_stops_every_instance_on_sigterm_and_removes_their_directories(tmp_path, signals):
    """One SIGTERM, or two in a row (as `pkill -f` sends to both `timeout` and the launcher)."""
    binary = fake_ardurover(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "sitl.launch_sitl", "-n", "2", "--binary", str(binary),
                             "--first-instance", str(FIRST + 5 + 2 * signals), "--no-wait-ready"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = [proc.stdout.readline() for _ in range(2)]
    assert [line.split(":")[0] for line in lines] == ["sysid 1", "sysid 2"], lines
    pids = [int(line.rsplit("pid ", 1)[1].rstrip(")\n")) for line in lines]
    workdirs = [Path(line.split("log ", 1)[1].split(",")[0]).parent for line in lines]
    assert all(d.is_dir() for d in workdirs)
    for _ in range(signals):
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.1)  # the second lands while the first one's clean-up waits for the instances
    proc.wait(timeout=15)
    assert not any(d.exists() for d in workdirs)
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(p) for p in pids)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().split()[2] if Path(f"/proc/{pid}/stat").exists() else "X"
    return state not in ("Z", "X")


@pytest.mark.skipif(not wants_real_sitl(), reason="real ArduPilot SITL only with MISSIONKIT_SITL=ardupilot")
def test_real_instances_are_ready_where_their_robots_start_and_stop():
    """Real ArduRover: ready means a 3-D fix and an EKF absolute position, at the home it was given."""
    from pymavlink import mavutil

    binary = real_sitl_binary()
    fleet = load_fleet("paper-n3")
    missions = mission_items(plan(load_field("F5"), fleet), 1, None)
    homes = [mission_start(missions[r.name]).home(250.0) for r in fleet.robots[:2]]
    with launch_sitl.launch(binary=binary.path, homes=homes, sysids=[3, 5], first_instance=FIRST,
                            speedup=5, timeout_s=180) as sitl:
        insts = list(sitl.instances)
        for inst, home in zip(insts, homes):
            conn = mavutil.mavlink_connection(inst.connection, source_system=250)
            try:
                pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
            finally:
                conn.close()
            assert pos is not None and pos.get_srcSystem() == inst.sysid
            assert abs(pos.lat / 1e7 - home[0]) < 1e-5 and abs(pos.lon / 1e7 - home[1]) < 1e-5
    assert all(i.process.poll() is not None for i in insts)
