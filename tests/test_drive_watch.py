"""The pure parts of driving: formation error, stop reasons, the log's summary, turn-rate steering."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from missionkit.drive.progress import locate, path_index
from missionkit.drive.record import COLUMNS, DriveLog, percentiles, read_csv, summarise
from missionkit.drive.steering import Steering, integrate, turn_rate
from missionkit.drive.telemetry import Telemetry
from missionkit.drive.watch import StopLimits, formation_errors, stop_reasons
from missionkit.planner.trajectory import Trajectory

GUIDED, HOLD = 15, 4


def line_of_robots(offsets, along=(0.0, 0.0, 0.0)):
    x = np.asarray(along, dtype=float)
    y = np.asarray(offsets, dtype=float)
    return x, y


def test_formation_error_is_the_worst_neighbour_distance_error_against_the_plan():
    px, py = line_of_robots([1.0, 0.0, -1.0])
    x, y = line_of_robots([1.0, 0.0, -1.3])          # r3 0.3 m too far out
    assert formation_errors(x, y, px, py) == pytest.approx([0.0, 0.3, 0.3])
    x, y = line_of_robots([1.0, 0.0, -1.0], along=(0.0, 0.4, 0.0))  # r2 0.4 m ahead: sqrt(1.16) - 1
    e = math.hypot(1.0, 0.4) - 1.0
    assert formation_errors(x, y, px, py) == pytest.approx([e, e, e])
    assert formation_errors(np.array([0.0]), np.array([0.0]), np.array([0.0]), np.array([0.0])) == [0.0]


def telemetry(mode=GUIDED, armed=True):
    return Telemetry(sysid=1, heard_at=0.0, heartbeat_at=0.0, mode=mode, armed=armed)


def reasons(limits=StopLimits(0.5, 0.5), tele=None, silent=(0.0, 0.0, 0.0), offsets=(1.0, 0.0, -1.0),
            formation=(0.0, 0.0, 0.0), texts=((), (), ())):
    x, y = line_of_robots(offsets)
    return [s.line() for s in stop_reasons(["r1", "r2", "r3"], tele or [telemetry()] * 3, list(silent), x, y,
                                           np.asarray(formation), [46.0] * 3, [3.0] * 3, GUIDED, limits, texts)]


def test_no_reason_to_stop_a_fleet_in_formation():
    assert reasons() == []


def test_each_stop_reason_names_the_robot_and_where():
    assert reasons(tele=[telemetry(), telemetry(mode=HOLD), telemetry()]) == [
        "r2: left GUIDED (now HOLD) at 46.0000000, 3.0000000"]
    assert reasons(tele=[telemetry(), telemetry(), telemetry(armed=False)]) == [
        "r3: disarmed at 46.0000000, 3.0000000"]
    assert reasons(silent=(0.0, 1.4, 0.0)) == ["r2: link silent for 1.4 s (limit 1 s) at 46.0000000, 3.0000000"]
    assert reasons(formation=(0.0, 0.6, 0.0)) == [
        "r2: formation error 0.60 m (limit 0.50 m) at 46.0000000, 3.0000000"]
    assert reasons(offsets=(1.0, 0.0, -0.4)) == ["r2 and r3: 0.40 m apart (limit 0.50 m) at 46.0000000, 3.0000000"]
    assert reasons(texts=((), (), ("Failsafe. Long event on",))) == [
        'r3: reports "Failsafe. Long event on" at 46.0000000, 3.0000000']
    assert reasons(texts=(("Reached waypoint #4",), (), ())) == []


def test_limits_that_are_off_never_stop():
    off = StopLimits(None, None)
    assert reasons(limits=off, formation=(5.0, 5.0, 5.0), offsets=(0.0, 0.0, 0.0)) == []
    with pytest.raises(ValueError):
        StopLimits(0.0, 0.5)


def test_summary_figures_follow_from_the_log_rows_and_survive_the_csv():
    log = DriveLog(["r1", "r2"])
    for k in range(11):
        for i in range(2):
            xte = 0.01 * k if i == 0 else -0.02 * k
            log.add(i, (100.0 + k * 0.1, k * 0.1, 46.0, 3.0, k * 0.2, float(i), k * 0.2, k * 0.1, xte,
                        "pass" if k < 6 else "turn", 2.0, 2.0, "GUIDED", abs(xte)))
    cols = {c: log.column(c) for c in COLUMNS}
    s = summarise(["r1", "r2"], [1, 2], [True, False], cols, 2.0, "stopped", "because")
    assert s["robots"][0]["cross_track_m"] == {"p50": 0.05, "p95": 0.095, "max": 0.1}
    assert s["robots"][1]["cross_track_m"]["max"] == 0.2
    assert s["cross_track_m"]["pass"]["max"] == 0.1 and s["cross_track_m"]["turn"]["max"] == 0.2
    assert s["min_separation_m"] == 1.0
    assert s["duration_s"] == 1.0 and s["planned_duration_s"] == 2.0
    assert [r["completed"] for r in s["robots"]] == [True, False]
    back = read_csv(log.csv_text(1))
    assert back["cross_track_m"] == pytest.approx(cols["cross_track_m"][:, 1], abs=1e-4)
    assert list(back["segment"]) == list(cols["segment"][:, 1])
    assert percentiles(np.array([np.nan, -3.0, 1.0])).max == 3.0


def straight(length=100.0, speed=2.0):
    x = np.linspace(0.0, length, 201)
    return Trajectory("r", x, np.zeros_like(x), np.zeros_like(x), np.zeros_like(x), np.full_like(x, speed),
                      x / speed, np.zeros(len(x), dtype=int))


def circle(radius=5.0, speed=2.0):
    a = np.linspace(0.0, math.pi, 400)
    x, y = radius * np.sin(a), radius * (1 - np.cos(a))
    s = radius * a
    return Trajectory("r", x, y, a, np.full_like(a, 1 / radius), np.full_like(a, speed), s / speed,
                      np.ones(len(a), dtype=int))


def test_on_a_straight_path_a_robot_on_it_is_not_turned_and_one_off_it_is_turned_back():
    idx = path_index(straight())
    on = locate(idx, 20.0, 0.0, None, 30.0)
    assert turn_rate(idx, on, 0.0, 2.0) == pytest.approx(0.0, abs=1e-9)
    left = locate(idx, 20.0, 0.5, None, 30.0)
    assert turn_rate(idx, left, 0.0, 2.0) < 0          # left of the path: turn right (clockwise)
    right = locate(idx, 20.0, -0.5, None, 30.0)
    assert turn_rate(idx, right, 0.0, 2.0) == pytest.approx(-turn_rate(idx, left, 0.0, 2.0))
    assert turn_rate(idx, on, math.radians(10), 2.0) < 0  # pointing left of the path: turn right


def test_on_a_circle_the_turn_rate_is_speed_times_curvature():
    idx = path_index(circle(radius=5.0))
    p = locate(idx, 5.0 * math.sin(0.5), 5.0 * (1 - math.cos(0.5)), None, 30.0)
    assert turn_rate(idx, p, 0.5, 2.0, Steering(lead_s=0.0)) == pytest.approx(2.0 / 5.0, rel=0.02)


@given(st.floats(0.05, 1.0), st.floats(0.3, 3.0))
def test_the_integral_is_bounded_and_held_at_rest(offset, speed):
    idx = path_index(straight())
    p = locate(idx, 10.0, offset, None, 30.0)
    assert integrate(0.0, p, 0.1, speed) == pytest.approx(0.1 * offset)
    total = 0.0
    for _ in range(200):
        total = integrate(total, p, 0.1, speed)
    assert total == pytest.approx(Steering().max_integral_m_s)
    assert integrate(0.1, p, 0.1, 0.1) == 0.1
    assert integrate(0.0, locate(idx, 10.0, -offset, None, 30.0), 0.1, speed) == pytest.approx(-0.1 * offset)
