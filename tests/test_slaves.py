"""Layer 2: the FMU classes instantiated directly, without FMI."""
import math

import pytest
from numpy.testing import assert_allclose
from pythonfmu.enums import Fmi2Status

from rover_fmu_src.integral_controller import IntegralController
from rover_fmu_src.rover_plant import RoverPlant
from slave_helpers import init_slave




def _messages(slave):
    return [m.msg for m in slave.log_queue]


def test_plant_saturates_and_moves_on_an_arc():
    p = init_slave(RoverPlant(instance_name="plant"), x0=1.0, y0=-1.0, theta0=0.5)
    p.v_L_cmd, p.v_R_cmd = 1.0, -0.1          # left command beyond the limit
    assert (p.v_L, p.v_R) == (p.v_max, -0.1)
    assert p.do_step(0.0, 0.5)
    assert_allclose(p.theta, 0.5 + 0.5 * (-0.1 - p.v_max) / p.b, rtol=1e-15)
    assert_allclose(p.omega, (-0.1 - p.v_max) / p.b)


def test_plant_wheel_gains_scale_the_applied_speeds_after_the_limit():
    p = init_slave(RoverPlant(instance_name="plant"), k_L=0.9, k_R=1.1)
    p.v_L_cmd, p.v_R_cmd = 1.0, 0.1           # left beyond the limit
    assert (p.v_L, p.v_R) == (0.9 * p.v_max, 1.1 * 0.1)
    assert_allclose((p.v, p.omega), (0.5 * (0.9 * p.v_max + 0.11), (0.11 - 0.9 * p.v_max) / p.b), rtol=1e-15)
    assert p.do_step(0.0, 0.5)
    assert_allclose(p.theta, 0.5 * (0.11 - 0.9 * p.v_max) / p.b, rtol=1e-15, err_msg="the pose moves at the applied speeds")


def test_plant_default_wheel_gains_change_nothing():
    a = init_slave(RoverPlant(instance_name="plant"), x0=0.3, theta0=0.2)
    b = init_slave(RoverPlant(instance_name="plant"), x0=0.3, theta0=0.2, k_L=1.0, k_R=1.0)
    for k, (l, r) in enumerate([(0.1, 0.2), (0.5, -0.3), (-0.0, 0.27778)]):
        for p in (a, b):
            p.v_L_cmd, p.v_R_cmd = l, r
            assert p.do_step(k * 0.1, 0.1)
        assert (a.x, a.y, a.theta, a.v_L, a.v_R) == (b.x, b.y, b.theta, b.v_L, b.v_R)
    assert (a.k_L, a.k_R) == (1.0, 1.0)


def test_controller_outputs_are_its_integral_states():
    c = init_slave(IntegralController(instance_name="controller"), v_L0=0.1, v_R0=0.2)
    assert (c.v_L_cmd, c.v_R_cmd) == (0.1, 0.2)
    c.x_d, c.x = 1.0, 0.25
    assert c.z1 == -0.75
    u1, u2 = c.u1, c.u2
    assert c.do_step(0.0, 1e-3)
    assert_allclose((c.v_R_cmd, c.v_L_cmd), (0.2 + 1e-3 * u1, 0.1 + 1e-3 * u2), rtol=1e-14)


def test_initial_commands_are_clamped():
    c = init_slave(IntegralController(instance_name="controller"), v_L0=-5.0, v_R0=5.0)
    assert (c.v_L_cmd, c.v_R_cmd) == (-c.v_max, c.v_max)


@pytest.mark.parametrize("cls, name, value, allowed", [
    (IntegralController, "tau", -1.0, "> 0"),
    (IntegralController, "zeta", math.nan, ">= 0"),
    (IntegralController, "omega_n", 0.0, "> 0"),
    (IntegralController, "guidance", 2, "in 0..1"),
    (RoverPlant, "b", -0.2, "> 0"),
    (RoverPlant, "v_max", math.inf, "> 0"),
    (RoverPlant, "x0", math.nan, "a finite number"),
    (RoverPlant, "k_L", 0.0, "> 0"),
    (RoverPlant, "k_R", -1.0, "> 0"),
])
def test_bad_parameter_is_logged_and_every_step_refused(cls, name, value, allowed):
    # no exception: pythonfmu's exception path (fmi2Fatal) destabilises the host process
    slave = cls(instance_name="i")
    setattr(slave, name, value)
    slave.setup_experiment(0.0)
    slave.exit_initialization_mode()
    (msg,) = _messages(slave)
    assert msg.startswith(f"parameter {name} = {value!r} is out of range: must be")
    assert allowed in msg
    assert slave.log_queue[0].status == Fmi2Status.error
    assert slave.do_step(0.0, 0.001) is False
    assert _messages(slave)[-1] == f"not initialized: {msg}"


def test_non_finite_input_is_refused_with_port_and_time():
    c = init_slave(IntegralController(instance_name="controller"))
    assert c.do_step(0.0, 0.001)
    c.theta = math.nan
    assert c.do_step(0.001, 0.001) is False
    assert _messages(c) == ["input theta = nan is not finite at t = 0.001"]
    assert c.do_step(0.002, 0.001) is False  # stays failed


@pytest.mark.parametrize("t, h, fragment", [(0.0, 0.0, "step size must be > 0"),
                                            (0.0, -1e-3, "step size must be > 0"),
                                            (0.5, 1e-3, "does not continue")])
def test_bad_communication_step_is_refused(t, h, fragment):
    p = init_slave(RoverPlant(instance_name="plant"))
    assert p.do_step(t, h) is False
    assert fragment in _messages(p)[0]
