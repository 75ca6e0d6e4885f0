"""missionkit export and show: every format for every robot, loadable, and never half-written."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink import mavwp  # noqa: E402

from missionkit.cli import main  # noqa: E402
from missionkit.mission.formats import parse_plan, parse_waypoints  # noqa: E402


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def part(folder, robot: str, ext: str):
    """A robot's mission file, or its first part's when the mission is split to fit the vehicle."""
    whole = folder / f"{robot}.{ext}"
    return whole if whole.exists() else folder / f"{robot}-1.{ext}"


@pytest.fixture(scope="module")
def f3_export(tmp_path_factory):
    out = tmp_path_factory.mktemp("f3")
    assert main(["export", "--field", "F3", "--fleet", "paper-n8", "--out", str(out)]) == 0
    return out


def test_export_writes_all_formats_for_all_robots(f3_export):
    names = {p.name for p in f3_export.iterdir()}
    for i in range(1, 9):
        assert part(f3_export, f"r{i}", "waypoints").name in names and part(f3_export, f"r{i}", "plan").name in names
    assert {"plan.geojson", "plan.kml", "summary.json"} <= names
    s = json.loads((f3_export / "summary.json").read_text())
    assert len(s["missions"]) == 8
    for row in s["missions"]:
        assert row["waypoints"] <= 1.3 * row["waypoint_lower_bound"]
        assert row["max_deviation_m"] <= 0.1 + 1e-9
        assert all(part["items"] <= 655 for part in row["parts"])


def test_waypoints_load_in_pymavlink_and_agree_with_the_plan_file(f3_export):
    for i in (1, 8):
        path = part(f3_export, f"r{i}", "waypoints")
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) > 0
        ours = parse_waypoints(path.read_text(), str(path))
        assert loader.count() == len(ours)
        for k, item in enumerate(ours):
            w = loader.wp(k)
            assert (w.command, w.frame) == (item.command, item.frame if k else 0)
            assert abs(w.x - item.x / 1e7) < 1e-7 and abs(w.y - item.y / 1e7) < 1e-7
            assert w.param2 == pytest.approx(item.param2)
        plan_items = parse_plan(part(f3_export, f"r{i}", "plan").read_text(), "plan")
        assert [(a.command, a.x, a.y, a.param2) for a in plan_items[1:]] == [(b.command, b.x, b.y, b.param2) for b in ours[1:]]


def test_split_missions_are_named_by_part(capsys, tmp_path):
    code, out, _ = run(capsys, "export", "--field", "F1", "--fleet", "paper-n4", "--out", str(tmp_path),
                       "--max-items", "150", "--format", "waypoints")
    assert code == 0
    names = sorted(p.name for p in tmp_path.glob("r1*.waypoints"))
    assert names[0] == "r1-1.waypoints" and len(names) >= 4
    assert not (tmp_path / "r1.plan").exists() and not (tmp_path / "plan.kml").exists()
    for name in names:
        assert len(parse_waypoints((tmp_path / name).read_text(), name)) <= 150


def test_a_new_export_removes_parts_left_by_an_older_one(capsys, tmp_path):
    """Split first, then export whole: the old `<robot>-k` files would be uploaded by mistake."""
    args = ["export", "--field", "F2", "--fleet", "paper-n4", "--out", str(tmp_path), "--format", "waypoints,plan"]
    assert run(capsys, *args, "--max-items", "150")[0] == 0
    (tmp_path / "notes.plan").write_text("{}")       # not a robot's: left alone
    assert (tmp_path / "r1-2.waypoints").exists()
    code, out, _ = run(capsys, *args, "--max-items", "3000")
    assert code == 0 and "removed r1-2.waypoints: left by an older export" in out
    robots = {"r1", "r2", "r3", "r4"}
    assert {p.stem for p in tmp_path.glob("*.waypoints")} == robots
    assert {p.stem for p in tmp_path.glob("*.plan")} == robots | {"notes"}


@pytest.mark.parametrize("maneuver", ["formation", "realign-during", "realign-before", "independent"])
def test_export_says_when_its_missions_must_not_be_started_in_auto(capsys, tmp_path, maneuver):
    """Missions carry no clock: only formation's robots stay apart whatever their timing in AUTO."""
    text = (Path(__file__).resolve().parent.parent / "missions/fleets/paper-n3.yaml").read_text()
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(re.sub(r"maneuver: formation", f"maneuver: {maneuver}", text))
    code, out, _ = run(capsys, "export", "--field", "F5", "--fleet", str(fleet), "--out", str(tmp_path / "out"),
                       "--format", "waypoints")
    warned = [line for line in out.splitlines() if "not in AUTO" in line]
    assert code == 0 and len(warned) == (maneuver != "formation")
    assert all(f"maneuver {maneuver}" in line and "missionkit drive (guided)" in line for line in warned)


def test_failed_export_leaves_existing_files_whole(capsys, tmp_path, monkeypatch):
    (tmp_path / "r1.waypoints").write_text("OLD")
    real = os.replace
    calls = {"n": 0}

    def flaky(src, dst):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr("missionkit.files.os.replace", flaky)
    code, _, err = run(capsys, "export", "--field", "F5", "--fleet", "paper-n3", "--out", str(tmp_path), "--format", "waypoints")
    assert code == 1 and "No space left" in err and len(err.strip().splitlines()) == 1
    for p in tmp_path.iterdir():
        assert not p.name.endswith(".tmp")
        text = p.read_text()
        assert text == "OLD" or text.startswith("QGC WPL 110\n") and text.endswith("\n")


def test_show_summarises_a_mission(capsys, f3_export):
    code, out, _ = run(capsys, "show", str(part(f3_export, "r1", "waypoints")))
    assert code == 0
    assert "NAV_WAYPOINT" in out and "DO_CHANGE_SPEED" in out and "path:" in out and "speed:" in out
    code, out2, _ = run(capsys, "show", str(part(f3_export, "r1", "plan")))
    assert code == 0 and out2.splitlines()[1:] == out.splitlines()[1:]


def test_show_reports_malformed_lines(capsys, tmp_path):
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t46.3\t3.4\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\tabc\t3.4\t0\t1\n")
    code, _, err = run(capsys, "show", str(bad))
    assert code == 2 and "line 3" in err and str(bad) in err and len(err.strip().splitlines()) == 1


def test_export_rejects_unknown_format(capsys, tmp_path):
    code, _, err = run(capsys, "export", "--field", "F5", "--fleet", "paper-n3", "--out", str(tmp_path), "--format", "csv")
    assert code == 2 and "--format" in err


def test_mavproxy_loads_the_exported_file_into_an_autopilot(f3_export, tmp_path):
    """MAVProxy (`wp load`, PyPI mavproxy) reads our .waypoints and uploads it to the mock unchanged."""
    import shutil
    import subprocess
    import sys
    import time

    from sitl.mock import MockRover

    exe = shutil.which("mavproxy.py") or str(__import__("pathlib").Path(sys.executable).parent / "mavproxy.py")
    path = part(f3_export, "r2", "waypoints")
    expected = parse_waypoints(path.read_text(), str(path))
    # booted before MAVProxy connects, as a launched SITL is: MAVProxy does not retry a NO_SPACE
    mock = MockRover("tcp:127.0.0.1:0", sysid=1, init_seconds=0.2, boot_on_connect=False).start()
    proc = subprocess.Popen([exe, f"--master={mock.gcs_connection}", "--target-system=1", "--non-interactive",
                             "--default-modules=wp", f"--cmd=wp load {path}"], cwd=tmp_path,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (len(mock.mission_items) < len(expected) or mock.receiving):
            time.sleep(0.05)
        got = mock.mission_items
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0].decode(errors="replace")
        mock.stop()
    assert f"Loaded {len(expected)} waypoints" in out, out[-500:]
    assert len(got) == len(expected)
    for a, b in zip(got[1:], expected[1:]):
        assert (a.seq, a.command) == (b.seq, b.command)
        # MAVProxy goes through float degrees and truncates to 1e-7 (the notes' int() pitfall): one unit
        assert abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1
        assert abs(a.param2 - b.param2) < 1e-6


def test_stale_mission_files_know_robot_names_with_dashes():
    from missionkit.mission.export import stale_mission_files

    listing = ["row-1.waypoints", "row-1-2.waypoints", "row-10.plan", "row-1.plan", "other.waypoints", "summary.json"]
    written = {"row-1.waypoints": "", "row-1.plan": ""}
    assert stale_mission_files(listing, ["row-1", "row-10"], written) == ["row-1-2.waypoints", "row-10.plan"]
