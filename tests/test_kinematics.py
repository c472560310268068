"""Layer 1: the kinematics against analytic cases."""
import math

import pytest
from numpy.testing import assert_allclose

from rover_models import kinematics as kin

B = kin.WHEEL_BASE


def test_straight_line():
    x, y, th = kin.arc_step(1.0, 2.0, math.pi / 6, 0.2, 0.0, 3.0)
    assert_allclose((x, y, th), (1.0 + 0.6 * math.cos(math.pi / 6), 2.0 + 0.6 * math.sin(math.pi / 6), math.pi / 6),
                    rtol=0, atol=1e-15)


def test_spin_in_place():
    v, omega = kin.body_velocity(-0.1, 0.1, B)
    assert v == 0.0
    x, y, th = kin.arc_step(0.5, -0.5, 0.3, v, omega, 2.0)
    assert (x, y) == (0.5, -0.5)
    assert_allclose(th, 0.3 + 2.0 * 0.2 / B, rtol=1e-15)


@pytest.mark.parametrize("v_L, v_R", [(0.1, 0.2), (0.27, -0.05), (0.2, 0.2000001)])
def test_circle_radius_v_over_omega(v_L, v_R):
    v, omega = kin.body_velocity(v_L, v_R, B)
    r = v / omega
    # start at the origin heading along x: the centre of the circle is (0, r)
    x, y, th = 0.0, 0.0, 0.0
    for k in range(1000):
        x, y, th = kin.arc_step(x, y, th, v, omega, 0.01)
        assert_allclose(math.hypot(x, y - r), abs(r), rtol=1e-9, err_msg=f"step {k}")
    # after t the heading has turned by omega t and the chord matches
    assert_allclose(th, omega * 10.0, rtol=1e-12)
    assert_allclose((x, y), (r * math.sin(omega * 10.0), 2 * r * math.sin(omega * 5.0) ** 2), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("h", [1e-3, 0.1, 2.0])
def test_exact_arc_against_fine_euler(h):
    v, omega = kin.body_velocity(0.12, 0.25, B)
    x, y, th = kin.arc_step(0.3, 0.4, 1.0, v, omega, h)
    n = 200_000
    dt = h / n
    ex, ey, eth = 0.3, 0.4, 1.0
    for _ in range(n):
        ex += dt * v * math.cos(eth)
        ey += dt * v * math.sin(eth)
        eth += dt * omega
    # forward Euler error is O(dt); the arc is exact
    assert_allclose((x, y, th), (ex, ey, eth), rtol=0, atol=5 * h * h / n + 1e-12)


def test_small_angle_series_matches_closed_form():
    # just below and above the series threshold the two branches agree
    for dtheta in (0.99e-4 * 2, 1.01e-4 * 2):
        a = kin.arc_step(0.0, 0.0, 0.0, 1.0, dtheta, 1.0)
        half = dtheta / 2
        exact = (math.sin(half) / half * math.cos(half), math.sin(half) / half * math.sin(half), dtheta)
        assert_allclose(a, exact, rtol=1e-15, atol=1e-18)


def test_saturation():
    assert kin.saturate(0.5, kin.V_MAX) == kin.V_MAX
    assert kin.saturate(-0.5, kin.V_MAX) == -kin.V_MAX
    assert kin.saturate(0.1, kin.V_MAX) == 0.1


def test_wheel_gain_scales_the_saturated_command():
    # the gain acts after the limit: a 5 % slow wheel reaches at most 0.95 v_max over the ground
    assert kin.applied_wheel_speed(0.5, kin.V_MAX, 0.95) == 0.95 * kin.V_MAX
    assert kin.applied_wheel_speed(-0.5, kin.V_MAX, 1.1) == -1.1 * kin.V_MAX
    assert kin.applied_wheel_speed(0.1, kin.V_MAX, 0.9) == 0.9 * 0.1
    for u in (0.123456789, -0.27778, 0.3, -0.0):   # k = 1: the saturated command itself, bit for bit
        got, expected = kin.applied_wheel_speed(u, kin.V_MAX), kin.saturate(u, kin.V_MAX)
        assert (got, math.copysign(1.0, got)) == (expected, math.copysign(1.0, expected)), u


def test_wheel_speeds_inverts_body_velocity():
    v_L, v_R = kin.wheel_speeds(*kin.body_velocity(0.13, -0.07, B), B)
    assert_allclose((v_L, v_R), (0.13, -0.07), rtol=1e-15)
