"""Layer 1: the control law's reference models and guidance, against analytic results."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from rover_models import control_law as cl

B = 0.277


@pytest.mark.parametrize("angle, expected", [
    (0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
    (2 * math.pi + 0.1, 0.1), (-2 * math.pi - 0.1, -0.1), (1000 * math.pi + 0.5, 0.5),
])
def test_wrap(angle, expected):
    assert_allclose(cl.wrap(angle), expected, atol=1e-9)
    assert -math.pi < cl.wrap(angle) <= math.pi


def _heading_step(zeta, omega_n, law=cl.LAW_CORRECTED, theta_des=0.1, t_end=0.2):
    """theta, z4, z5 under a theta_des step, v_des = 0, no limits: eq. (14)."""
    def rhs(t, s):
        theta, z4, z5 = s
        u1, u2 = cl.inner_loops(z4, z5, theta, theta_des, 0.0, 0.0, 0.0, omega_n, zeta, 0.1, B, law)
        return [(z4 - z5) / B, u1, u2]
    t = np.linspace(0.0, t_end, 20001)
    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-14, method="DOP853")
    return t, sol.y


@pytest.mark.parametrize("zeta, omega_n", [(0.7, 100.0), (0.3, 50.0), (0.5, 10.0)])
def test_steering_step_overshoot_and_peak_time(zeta, omega_n):
    t_end = 5 * math.pi / (omega_n * math.sqrt(1 - zeta ** 2))
    t, (theta, _, _) = _heading_step(zeta, omega_n, t_end=t_end)
    overshoot = theta.max() / 0.1 - 1.0
    peak = t[theta.argmax()]
    assert_allclose(overshoot, math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rtol=1e-4,
                    err_msg=f"zeta={zeta}, omega_n={omega_n}")
    assert_allclose(peak, math.pi / (omega_n * math.sqrt(1 - zeta ** 2)), rtol=1e-3)


def test_table1_overshoot_is_4_6_percent():
    t, (theta, _, _) = _heading_step(0.7, 100.0)
    assert_allclose(theta.max() / 0.1 - 1.0, 0.0460, atol=5e-5)


def test_speed_loop_reaches_63_percent_at_tau():
    tau = 0.1

    def rhs(t, s):
        z4, z5 = s
        u1, u2 = cl.inner_loops(z4, z5, 0.0, 0.0, 0.2, 0.0, 0.0, 100.0, 0.7, tau, B)
        return [u1, u2]
    sol = solve_ivp(rhs, (0.0, tau), [0.0, 0.0], rtol=1e-12, atol=1e-14)
    v = 0.5 * (sol.y[0, -1] + sol.y[1, -1])
    assert_allclose(v / 0.2, 1 - math.exp(-1), rtol=1e-8)


def test_printed_law_has_no_turn_damping():
    """As printed, zeta*omega_n acts on z4 + z5: with v = 0 the heading oscillates undamped."""
    t, (theta, _, _) = _heading_step(0.7, 100.0, law=cl.LAW_PRINTED, t_end=0.5)
    late = theta[t > 0.4]
    assert late.max() > 0.19 and late.min() < 0.01  # still swinging 0..2*theta_des
    t, (theta, _, _) = _heading_step(0.7, 100.0, law=cl.LAW_CORRECTED, t_end=0.5)
    assert_allclose(theta[t > 0.4], 0.1, atol=1e-6)


def test_paper_guidance_is_bearing_from_origin():
    theta_des, v, td, vd = cl.guidance_paper(-1.0, 1.0, 0.01)
    assert_allclose(theta_des, 3 * math.pi / 4)
    assert (v, td, vd) == (0.01, 0.0, 0.0)


def test_tracking_guidance_on_path_is_path_tangent():
    # on the path, moving along it: theta_des is the tangent, v_des the speed, rates from curvature
    r, w = 2.0, 0.1
    x, y = r, 0.0
    xd, yd = 0.0, r * w
    xdd, ydd = -r * w * w, 0.0
    theta_des, v_des, td, vd = cl.guidance_tracking(x, y, math.pi / 2, r * w, x, y, xd, yd, xdd, ydd, 1.0, 1.0)
    assert_allclose((theta_des, v_des, td, vd), (math.pi / 2, r * w, w, 0.0), atol=1e-15)


def test_tracking_guidance_caps_speed_and_its_rate():
    _, v_des, _, vd = cl.guidance_tracking(0, 0, 0, 0.1, 10.0, 0, 0, 0, 0, 0, 1.0, 0.27778)
    assert (v_des, vd) == (0.27778, 0.0)


def test_tracking_guidance_without_direction_holds_heading():
    assert cl.guidance_tracking(1, 1, 0.7, 0.0, 1, 1, 0, 0, 0, 0, 1.0, 0.3) == (0.7, 0.0, 0.0, 0.0)


def test_integrator_clamp():
    assert cl.integrator_step(0.27, -0.27, 100.0, -100.0, 0.001, 0.27778) == (0.27778, -0.27778)
