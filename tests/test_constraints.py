"""The virtual robot's limits against the paper's Table I and equations 1-20."""
import math

import pytest

from missionkit.constraints import (
    clothoid_sharpness,
    eq14_holds,
    fleet_span,
    inner_speed_ratio,
    table_one,
    virtual_robot,
    virtual_robot_for,
    virtual_speed,
)
from missionkit.fleet import Vehicle, load_fleet
from missionkit.resources import missions_dir

PAPER_ROBOT = Vehicle(wheelbase_m=1.2, max_steer_deg=30, max_steer_rate_deg_s=45, max_speed_m_s=3.5, working_width_m=1.0)

# Table I of the paper: n, Δ (m), δFζmax (°, truncated to 0.1), VRζmax (m/s, truncated to 0.01)
TABLE_I = [
    (1, 0, 30.0, 3.50),
    (2, 1, 24.9, 2.93),
    (3, 2, 21.2, 2.64),
    (4, 3, 18.5, 2.46),
    (5, 4, 16.3, 2.34),
    (6, 5, 14.6, 2.26),
    (7, 6, 13.2, 2.20),
    (8, 7, 12.1, 2.15),
    (9, 8, 11.1, 2.11),
    (10, 9, 10.3, 2.07),
]


@pytest.mark.parametrize("n, delta, steer, speed", TABLE_I)
def test_table_one_row_within_truncation(n, delta, steer, speed):
    row = table_one(PAPER_ROBOT, 10)[n - 1]
    assert row.n == n
    assert row.delta_m == pytest.approx(delta)
    assert -1e-9 <= row.max_steer_deg - steer < 0.1 + 1e-9
    assert -1e-9 <= row.max_speed_m_s - speed < 0.01 + 1e-9


def test_span_is_sum_of_widths_eq1():
    assert fleet_span(1, 1.0) == 0
    assert fleet_span(4, 1.5) == pytest.approx(0.75 + 1.5 + 1.5 + 0.75)


def test_inner_robot_never_reverses_at_the_limit_eq14_eq15():
    for n in range(1, 30):
        vr = virtual_robot_for(PAPER_ROBOT, n)
        assert vr.eq14_holds
        assert vr.inner_speed_ratio >= 0
    assert not eq14_holds(3.0, 1.2, math.atan(2 * 1.2 / 3.0) + 0.01)
    assert inner_speed_ratio(3.0, 1.2, math.atan(2 * 1.2 / 3.0)) == pytest.approx(0, abs=1e-12)


def test_outer_robot_at_vmax_when_virtual_at_eq10_speed():
    delta, L, steer = 7.0, 1.2, math.radians(12)
    v = virtual_speed(delta, L, 3.5, steer)
    rho = L / math.tan(steer)
    assert v * (rho + delta / 2) / rho == pytest.approx(3.5)


def test_sharpness_eq20_paper_value():
    # n = 4: VRζmax = 2.466 m/s; g = tan(0.01·ω/V)/(0.01·L)
    vr = virtual_robot_for(PAPER_ROBOT, 4)
    omega = math.radians(45)
    assert vr.sharpness_1_m2 == pytest.approx(math.tan(0.01 * omega / vr.max_speed_eq11_m_s) / 0.012)
    assert vr.sharpness_1_m2 == pytest.approx(0.2654, abs=1e-3)
    # slower driving allows a sharper clothoid for the same steering rate
    assert clothoid_sharpness(1.2, omega, 1.0) > clothoid_sharpness(1.2, omega, 2.0)


def test_shipped_fleets_apply_the_paper_caps():
    for n, cap in ((3, 21), (4, 18), (8, 12)):
        fleet = load_fleet(missions_dir() / "fleets" / f"paper-n{n}.yaml")
        vr = virtual_robot(fleet)
        assert vr.n == n
        assert vr.max_steer_deg == pytest.approx(cap)
        assert vr.max_steer_eq3_deg > cap
        assert vr.curvature_max_1_m == pytest.approx(math.tan(math.radians(cap)) / 1.2)
        assert vr.min_turn_radius_m == pytest.approx(1.2 / math.tan(math.radians(cap)))
        assert vr.max_speed_m_s == pytest.approx(3.5 / (1 + (n - 1) / 2.4 * math.tan(math.radians(cap))))
        assert vr.cruise_speed_m_s == pytest.approx(2.0)
        assert not vr.cruise_speed_capped


def test_cruise_speed_capped_at_vmax():
    vr = virtual_robot_for(PAPER_ROBOT, 8, speed_m_s=3.0)
    assert vr.cruise_speed_capped
    assert vr.cruise_speed_m_s == pytest.approx(vr.max_speed_m_s)
    assert vr.sharpness_at_cruise_1_m2 == pytest.approx(vr.sharpness_1_m2)


def test_cap_looser_than_eq3_does_not_loosen():
    vr = virtual_robot_for(PAPER_ROBOT, 4, steer_cap_deg=25)
    assert vr.max_steer_deg == pytest.approx(vr.max_steer_eq3_deg)
