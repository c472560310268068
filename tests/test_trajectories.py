"""Layer 1: trajectories, their derivatives, time scaling and feasibility."""
import math

import pytest
from numpy.testing import assert_allclose

from rover_models import trajectories as tr

B, V_MAX = 0.277, 0.27778


@pytest.mark.parametrize("name", ["I", "II", "III"])
@pytest.mark.parametrize("s", [1.0, 53.7])
def test_derivatives_match_finite_differences(name, s):
    traj = tr.Trajectory(name, s)
    d = 1e-6 * s
    for t in [0.0, 0.13 * s, 0.77 * s, 1.4 * s]:
        p = traj.evaluate(t)
        lo, hi = traj.evaluate(t - d), traj.evaluate(t + d)
        for i in range(4):
            assert_allclose(p[i + 2], (hi[i] - lo[i]) / (2 * d), rtol=1e-6, atol=1e-9 / s,
                            err_msg=f"path {name}, t={t}, derivative of component {i}")


def test_paths_as_read():
    # eq. (22)-(24) with pi*i/2 read as pi/2
    t = 0.3
    assert_allclose(tr.Trajectory("I").evaluate(t)[:2], (2 * math.sin(2 * math.pi * t), 2 * math.sin(2 * math.pi * t + math.pi / 2)))
    assert_allclose(tr.Trajectory("II").evaluate(t)[:2], (2 * math.sin(math.pi * t + math.pi / 2), 2 * math.sin(2 * math.pi * t + math.pi / 4)))
    assert_allclose(tr.Trajectory("III").evaluate(t)[:2], (2 * math.sin(2 * math.pi * t + math.pi / 4), 2 * math.sin(math.pi * t + math.pi / 2)))


@pytest.mark.parametrize("name, period", [("I", 1.0), ("II", 2.0), ("III", 2.0)])
def test_periodic(name, period):
    traj = tr.Trajectory(name, 3.0)
    assert traj.period == 3.0 * period
    assert_allclose(traj.evaluate(0.4), traj.evaluate(0.4 + traj.period), atol=1e-12)


def test_path_I_needs_48x_the_rover_at_paper_speed():
    peak, _ = tr.peak_wheel_demand("I", B)
    # circle r = 2 m once a second: v = 4 pi, omega = 2 pi, outer wheel v + b omega / 2
    assert_allclose(peak, 4 * math.pi + B * math.pi, rtol=1e-12)
    assert 48 < peak / V_MAX < 49


@pytest.mark.parametrize("name, expected", [("I", 53.746), ("II", 55.739), ("III", 55.739)])
def test_auto_time_scale(name, expected):
    s = tr.auto_time_scale(name, B, V_MAX)
    assert s == expected
    traj = tr.Trajectory(name, s)
    # within 90 % of v_max over a dense grid of one period, and only just
    demand = max(traj.wheel_demand(traj.period * i / 20000, B) for i in range(20000))
    assert demand <= 0.9 * V_MAX
    assert demand > 0.9 * V_MAX * (1 - 1e-4)


def test_reference_start_is_on_path_with_path_wheel_speeds():
    traj = tr.Trajectory("II", 55.739)
    start = tr.reference_start(traj, B)
    x, y, xd, yd, _, _ = traj.evaluate(0.0)
    v, omega = traj.body_velocity(0.0)
    assert (start["x0"], start["y0"]) == (x, y)
    assert_allclose(start["theta0"], math.atan2(yd, xd))
    assert_allclose((start["v_L0"] + start["v_R0"]) / 2, v)
    assert_allclose((start["v_R0"] - start["v_L0"]) / B, omega)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_time_scale(bad):
    with pytest.raises(ValueError, match="time scale"):
        tr.Trajectory("I", bad)


def test_unknown_path():
    with pytest.raises(ValueError, match="path must be one of I, II, III"):
        tr.Trajectory("IV")
