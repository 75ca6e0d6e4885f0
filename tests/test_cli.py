"""The command line: outputs, JSON, and one clear line with exit status 2 for bad input."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from shapely.geometry import shape

from missionkit.cli import main
from missionkit.field import load_field
from missionkit.resources import missions_dir


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_fields_lists_the_six_fields(capsys):
    code, out, _ = run(capsys, "fields", "--json")
    rows = json.loads(out)
    assert code == 0
    assert [r["id"] for r in rows] == ["F1", "F2", "F3", "F4", "F5", "F6"]
    f3 = next(r for r in rows if r["id"] == "F3")
    assert f3["vertices"] == 34 and abs(f3["area_ha"] - 6.347) < 0.03
    code, out, _ = run(capsys, "fields")
    assert code == 0 and len(out.strip().splitlines()) == 7 and "F6" in out


def test_constraints_json_keys_and_values(capsys):
    code, out, _ = run(capsys, "constraints", "--fleet", "paper-n4", "--json")
    vr = json.loads(out)
    assert code == 0
    for key in ("n", "delta_m", "max_steer_deg", "max_speed_m_s", "curvature_max_1_m", "sharpness_1_m2", "min_turn_radius_m"):
        assert key in vr
    assert vr["n"] == 4 and vr["delta_m"] == 3.0 and vr["max_steer_deg"] == pytest.approx(18.0)
    assert 18.5 <= vr["max_steer_eq3_deg"] < 18.6


def test_constraints_table_prints_the_paper_rows(capsys):
    code, out, _ = run(capsys, "constraints", "--fleet", "paper-n8", "--table", "10")
    assert code == 0
    rows = [line.split() for line in out.splitlines()[2:]]
    assert rows[3] == ["4", "3", "18.5", "2.46"]
    assert rows[9] == ["10", "9", "10.3", "2.07"]
    assert len(rows) == 10


def test_plan_writes_summary_and_geojson(capsys, tmp_path):
    code, out, _ = run(capsys, "plan", "--field", "F3", "--fleet", "paper-n8", "--out", str(tmp_path))
    assert code == 0 and "F3" in out
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in ("field", "crs", "area_ha", "n_robots", "driving_direction_deg", "passes", "pass_spacing_m", "headland_m",
                "turns", "coverage_field", "overlap_field", "time_by_kind_s", "headland_rounds", "min_separation_m",
                "sharpness"):
        assert key in s
    assert set(s["turns"]) >= {"loop", "flat", "shifted"}
    assert sum(v for k, v in s["turns"].items() if k != "total") == s["turns"]["total"] == s["passes"] - 1
    assert s["min_separation_m"] == pytest.approx(1.0)
    assert s["coverage_field"] >= 0.98 and s["overlap_field"] <= 0.05
    assert s["time_by_kind_s"]["headland"] > 0 and sum(s["time_by_kind_s"].values()) == pytest.approx(s["duration_s"], abs=0.1)
    assert s["sharpness"]["used_1_m2"] < s["sharpness"]["paper_eq20_at_vmax_1_m2"]
    for robot in s["robots"]:
        assert robot["peak_steer_rate_deg_s"] <= 45 + 1e-6
        assert robot["max_speed_m_s"] <= 3.5 + 1e-9
        for key in ("length_m", "duration_s", "max_curvature_1_m", "max_speed_m_s"):
            assert robot[key] > 0
    assert s["crs"] == "EPSG:2154" and s["n_robots"] == 8 and s["pass_spacing_m"] == 8.0
    assert 0 <= s["driving_direction_deg"] < 180
    gj = json.loads((tmp_path / "plan.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in gj["features"]]
    assert kinds.count("robot") == 8 and "field" in kinds and "working_area" in kinds
    robots = [f for f in gj["features"] if f["properties"]["kind"] == "robot"]
    assert [f["properties"]["sysid"] for f in robots] == list(range(1, 9))
    field = load_field("F3").lonlat.buffer(1e-7)
    for f in robots:
        assert field.covers(shape(f["geometry"]))




def test_compare_prints_every_strategy_and_the_pick_of_auto(capsys):
    code, out, _ = run(capsys, "compare", "--field", "F6", "--fleet", "paper-n3")
    assert code == 0
    lines = out.splitlines()
    for m in ("formation", "realign-during", "realign-before", "independent"):
        row = next(line for line in lines if line.startswith(m + " "))
        assert len(row.split()) == 12, row
    assert "maneuver: auto picks" in out and "closest" in out
    code, out, _ = run(capsys, "compare", "--field", "F6", "--fleet", "paper-n3", "--json")
    data = json.loads(out)
    figs = {f["maneuver"]: f for f in data["strategies"]}
    assert data["auto"] == min(figs.values(), key=lambda f: f["total_s"])["maneuver"]
    assert all(f["min_separation_m"] >= data["safety_m"] - 0.01 for f in figs.values())
    assert all(f["min_separation_at"]["lat"] and f["headland_m"] > 0 for f in figs.values())


def test_plan_summary_says_how_close_the_robots_come_and_how_long_they_wait(capsys, tmp_path):
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text((missions_dir() / "fleets" / "paper-n3.yaml").read_text().replace(
        "maneuver: formation", "maneuver: independent"))
    code, out, _ = run(capsys, "plan", "--field", "F5", "--fleet", str(fleet), "--out", str(tmp_path / "out"))
    assert code == 0 and "U-turns: independent" in out
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["maneuver"] == "independent" and s["safety_m"] == 1.0
    assert s["min_separation_m"] >= 0.99 and s["min_separation_at"]["m"] == pytest.approx(s["min_separation_m"], abs=1e-3)
    assert max(s["waiting_s"].values()) > 0 and s["u_turn_s_median"] > 0


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["plan", "--field", "nope.geojson", "--fleet", "paper-n4", "--out", "OUT"], "nope.geojson"),
        (["plan", "--field", "F1", "--fleet", "missing.yaml", "--out", "OUT"], "missing.yaml"),
        (["plan", "--field", "F1", "--fleet", "BAD", "--out", "OUT"], "wheelbase_m"),
        (["plan", "--field", "F1", "--fleet", "paper-n4", "--out", "OUT", "--crs", "EPSG:4326"], "EPSG:4326"),
        (["plan", "--field", "F1", "--fleet", "paper-n4", "--out", "OUT", "--headland", "-3"], "--headland"),
        (["plan", "--field", "F1", "--fleet", "paper-n4", "--out", "OUT", "--headland", "500"], "headlands of 500.00 m"),
        (["constraints", "--fleet", "paper-n4", "--table", "0"], "--table"),
        (["upload", "--field", "F1", "--fleet", "paper-n4", "--window", "0"], "--window"),
        (["sitl", "--fleet", "paper-n4", "--loop-hz", "-400"], "--loop-hz"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, argv, needle):
    bad = tmp_path / "bad.yaml"
    bad.write_text((missions_dir() / "fleets" / "paper-n4.yaml").read_text().replace("wheelbase_m: 1.2", "wheelbase_m: -1.2"))
    argv = [str(bad) if a == "BAD" else str(tmp_path / "out") if a == "OUT" else a for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_console_script_reports_bad_field_without_traceback(tmp_path):
    bad = tmp_path / "field.geojson"
    bad.write_text('{"type": "Point", "coordinates": [3.4, 46.3]}')
    proc = subprocess.run(
        [sys.executable, "-m", "missionkit.cli", "plan", "--field", str(bad), "--fleet", "paper-n4", "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_plan_png_is_written(capsys, tmp_path):
    code, _, _ = run(capsys, "plan", "--field", "F5", "--fleet", "paper-n3", "--out", str(tmp_path))
    png = (tmp_path / "plan.png").read_bytes()
    assert code == 0 and png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_plan_writes_one_csv_per_robot(capsys, tmp_path):
    code, _, _ = run(capsys, "plan", "--field", "F5", "--fleet", "paper-n3", "--out", str(tmp_path))
    assert code == 0
    import numpy as np

    header = "t_s,x_m,y_m,lat,lon,heading_deg,curvature_1_m,speed_m_s,segment,reverse"
    tables = {}
    for name in ("virtual", "r1", "r2", "r3"):
        lines = (tmp_path / f"{name}.csv").read_text().splitlines()
        assert lines[0] == header
        rows = [line.split(",") for line in lines[1:]]
        assert {r[-2] for r in rows} == {"pass", "turn", "headland", "transit"}
        back = np.array([r[-1] == "1" for r in rows])
        assert back.any() and {r[-2] for r, b in zip(rows, back) if b} == {"transit"}  # fishtails back out idle
        tables[name] = np.array([[float(v) for v in r[:-2]] for r in rows])
    t = tables["virtual"][:, 0]
    assert np.all(np.diff(t) > 0)
    for name in ("r1", "r2", "r3"):
        assert np.array_equal(tables[name][:, 0], t)  # synchronised by time
    gap = np.hypot(*(tables["r1"][:, 1:3] - tables["r2"][:, 1:3]).T)
    assert np.allclose(gap, 1.0, atol=2e-4)
    field = load_field("F5").lonlat.buffer(1e-7)
    import shapely

    assert shapely.contains_xy(field, tables["r1"][:, 4], tables["r1"][:, 3]).all()


def test_a_closed_output_pipe_ends_quietly():
    """`missionkit … | head` must not print an error when head stops reading."""
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)
    try:
        proc = subprocess.run([sys.executable, "-m", "missionkit.cli", "constraints", "--fleet", "paper-n8",
                               "--table", "10"], stdout=w, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(w)
    assert proc.returncode == 1 and proc.stderr == ""
