"""The mock's GUIDED velocity-target response against figures measured on ArduRover 4.7 SITL.

Known answers from bench/guided_fidelity.py on real SITL (defaults: rover.parm, WP_SPEED 5, ATC_ACCEL_MAX 1,
ATC_STR_ANG_P 2, ATC_STR_ACC_MAX 120): speed 10-90 % rise 0.95 s (0 -> 1 m/s) and 1.1 s (1 -> 2.5 m/s);
a 30 deg heading step at 2.5 m/s reaches 63 % in 0.82 s without overshoot; the velocity direction turning
at 30 deg/s at 1.5 m/s gives a 2.87 m circle; after the last target the rover runs 3 s, then stops in
3.91 m and 2.55 s; HOLD from 2.48 m/s coasts 4.98 m and takes 6.45 s to drop below 0.1 m/s.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.navigation import Driver, Events
from sitl.rover_model import RoverModel, varied

HOME = (463368000, 34304000)
DT = 0.02
PARAMS = {"WP_SPEED": 5.0, "WP_RADIUS": 3.0}


class Run:
    """One mock rover (sysid 1, seed 0, as MockRover builds it) in GUIDED, fed targets at 10 Hz."""

    def __init__(self) -> None:
        self.drv = Driver(varied(RoverModel(), 0, 1), lambda n, d: PARAMS.get(n, d), HOME, 0.0, seed="0:1")
        self.guided = self.drv.start_guided()
        self.ev = Events()
        self.t = 0.0
        self.log: list[tuple[float, float, float, float, float]] = []

    def drive(self, seconds: float, speed: float | None = None, heading_deg: float = 0.0,
              rate_deg_s: float = 0.0) -> None:
        """`seconds` of targets (speed toward heading_deg, turning at rate_deg_s); speed None: none sent."""
        for k in range(round(seconds * 10)):
            if speed is not None:
                self.guided.set_heading_and_speed(math.radians(heading_deg + rate_deg_s * k / 10), speed, self.t)
            for _ in range(5):
                self.t += DT
                self.drv.step(DT, self.t, self.ev)
                s = self.drv.state
                self.log.append((self.t, s.north, s.east, s.yaw, s.speed))

    def since(self, t0: float) -> np.ndarray:
        a = np.array(self.log)
        return a[a[:, 0] >= t0 - 1e-9]


def first(t: np.ndarray, cond: np.ndarray) -> float:
    return float(t[np.nonzero(cond)[0][0]])


def rise_10_90(a: np.ndarray, v0: float, v1: float) -> float:
    t, v = a[:, 0], a[:, 4]
    return first(t, v >= v0 + 0.9 * (v1 - v0)) - first(t, v >= v0 + 0.1 * (v1 - v0))


def test_speed_steps_rise_as_on_sitl():
    r = Run()
    r.drive(10.0, 1.0)
    assert rise_10_90(r.since(0.0), 0.0, 1.0) == pytest.approx(0.95, rel=0.2)
    t0 = r.t
    r.drive(10.0, 2.5)
    assert rise_10_90(r.since(t0), 1.0, 2.5) == pytest.approx(1.1, rel=0.25)
    assert r.drv.state.speed == pytest.approx(2.5, rel=0.02)


def test_heading_step_at_2_5_m_s_has_the_sitl_time_constant_and_no_overshoot():
    r = Run()
    r.drive(6.0, 2.5)
    t0 = r.t
    r.drive(8.0, 2.5, 30.0)
    a = r.since(t0)
    step = np.degrees(np.unwrap(a[:, 3]) - a[0, 3])
    assert step[-1] == pytest.approx(30.0, abs=0.5)
    assert first(a[:, 0], step >= 0.632 * 30.0) - t0 == pytest.approx(0.82, rel=0.25)
    assert step.max() - 30.0 < 2.0


def test_constant_rate_sweep_drives_the_sitl_circle():
    r = Run()
    r.drive(4.0, 1.5)
    t0 = r.t
    r.drive(15.0, 1.5, 0.0, 30.0)
    a = r.since(t0 + 6.0)
    n, e = a[:, 1], a[:, 2]
    m = np.column_stack([2 * n, 2 * e, np.ones_like(n)])
    (cn, ce, c), *_ = np.linalg.lstsq(m, n * n + e * e, rcond=None)
    assert math.sqrt(c + cn * cn + ce * ce) == pytest.approx(2.87, rel=0.1)


def stop_after(a: np.ndarray) -> tuple[float, float]:
    """(distance, time) from the first sample until the speed drops below 0.1 m/s."""
    j = int(np.nonzero(a[:, 4] < 0.1)[0][0])
    return math.hypot(a[j, 1] - a[0, 1], a[j, 2] - a[0, 2]), float(a[j, 0] - a[0, 0])


def test_timeout_stop_comes_3_s_after_the_last_target_and_brakes_as_on_sitl():
    r = Run()
    r.drive(10.0, 2.5)
    last = r.t - 0.1
    r.drive(9.0)
    texts = [e for e in r.ev.items if e[0] == "text"]
    assert [e[2] for e in texts] == ["target not received last 3secs, stopping"]
    distance, seconds = stop_after(r.since(last + 3.0))
    assert distance == pytest.approx(3.91, rel=0.15)
    assert seconds == pytest.approx(2.55, rel=0.2)


def test_hold_coasts_to_a_stop_as_sitl_does():
    r = Run()
    r.drive(10.0, 2.5)
    r.drv.stop()
    t0 = r.t
    r.drive(9.0)
    distance, seconds = stop_after(r.since(t0))
    assert distance == pytest.approx(4.98, rel=0.1)
    assert seconds == pytest.approx(6.45, rel=0.1)


def test_negative_speed_with_a_turn_rate_reverses_and_turns_as_on_sitl():
    """bench/reverse.py on real SITL: vx -1 m/s with yaw rate 0 for 10 s drove 9.25 m straight back (late speed
    -0.98 m/s); then vx -1 with yaw rate +0.2 rad/s turned the heading +104.5 deg in 10 s (0.19 rad/s late)."""
    r = Run()
    start = r.drv.state
    for speed, rate, seconds in ((-1.0, 0.0, 10.0), (-1.0, 0.2, 10.0)):
        t0, yaw0 = r.t, r.drv.state.yaw
        for k in range(round(seconds * 10)):
            r.guided.set_turn_rate_and_speed(rate, speed, r.t)
            for _ in range(5):
                r.t += DT
                r.drv.step(DT, r.t, r.ev)
                s = r.drv.state
                r.log.append((r.t, s.north, s.east, s.yaw, s.speed))
        a = r.since(t0)
        late = a[a[:, 0] > t0 + seconds / 2]
        assert np.mean(late[:, 4]) == pytest.approx(-0.98, abs=0.05)
        turned = math.degrees(math.remainder(r.drv.state.yaw - yaw0, math.tau))
        if rate == 0.0:
            assert r.drv.state.north - start.north == pytest.approx(-9.25, rel=0.1)
            assert abs(turned) < 6.0  # SITL 0.0: the mock's slow yaw disturbance is not fed back at a fixed rate
        else:
            assert turned == pytest.approx(104.5, rel=0.15)  # mock 117: its yaw disturbance adds ~0.01 rad/s
