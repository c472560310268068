"""PoseSensor: the generator, the slave class, the built FMU, and the sensor in the loop."""
import math
import random
import struct

import numpy as np
import pytest
from fmpy import read_model_description
from numpy.testing import assert_allclose
from pythonfmu.enums import Fmi2Status
from scipy import stats

from rover_models import sensor
from rover_fmu_src.pose_sensor import PoseSensor
from slave_helpers import init_slave

N = 20000   # samples for the statistical checks


# -- layer 1: the generator ------------------------------------------------------------

def test_mix64_is_splitmix64():
    # SplitMix64 from state 0: the first outputs of Java's SplittableRandom / Vigna's splitmix64.c
    assert sensor.mix64(0) == 0xE220A8397B1DCDAF
    assert sensor.mix64(0x9E3779B97F4A7C15) == 0x6E789E6AA1B965F4


def test_uniforms_are_53_bit_multiples_in_the_unit_interval():
    us = [sensor.uniform(3, 1, k, j) for k in range(500) for j in range(4)]
    assert all(0.0 <= u < 1.0 for u in us)
    assert all((u * 2.0 ** 53).is_integer() for u in us)
    assert len(set(us)) == len(us)


def test_own_log_matches_the_c_librarys_to_a_few_ulps():
    rng = random.Random(12)
    qs = [rng.random() for _ in range(20000)] + [5e-324, 1e-300, 2.0 ** -1022, 0.5, 0.7071067811865476,
                                                 0.7071067811865475, 1.0 - 2.0 ** -53, 0.25]
    for q in qs:
        if q > 0.0:
            assert abs(sensor.log(q) - math.log(q)) <= 4 * math.ulp(math.log(q)), q


def test_same_key_same_bits_different_keys_different_samples():
    a = [sensor.normal(7, c, k) for c in range(3) for k in range(2000)]
    b = [sensor.normal(7, c, k) for c in range(3) for k in range(2000)]
    assert struct.pack(f"{len(a)}d", *a) == struct.pack(f"{len(b)}d", *b)
    other = [sensor.normal(8, c, k) for c in range(3) for k in range(2000)]
    assert sum(x == y for x, y in zip(a, other)) == 0, "another seed gives other samples"
    assert a[:2000] != a[2000:4000], "channels are distinct streams"


def test_samples_are_standard_normal():
    """Seed 0, 20000 samples per channel.  For N(0, 1) the mean has standard error 1/sqrt(N) =
    0.0071 and the standard deviation 1/sqrt(2N) = 0.0050; the bounds are 4 standard errors,
    and the Kolmogorov-Smirnov p-value must not be below 0.001."""
    for c in range(3):
        n = np.array([sensor.normal(0, c, k) for k in range(N)])
        assert abs(n.mean()) < 4 / math.sqrt(N), (c, n.mean())
        assert abs(n.std() - 1.0) < 4 / math.sqrt(2 * N), (c, n.std())
        assert stats.kstest(n, "norm").pvalue > 1e-3, c
    x = np.array([sensor.normal(0, 0, k) for k in range(N)])
    y = np.array([sensor.normal(0, 1, k) for k in range(N)])
    assert abs(np.corrcoef(x, y)[0, 1]) < 4 / math.sqrt(N), "channels uncorrelated"
    assert abs(np.corrcoef(x[1:], x[:-1])[0, 1]) < 4 / math.sqrt(N), "steps uncorrelated"


def test_zero_noise_and_bias_add_nothing_not_even_to_minus_zero():
    assert sensor.offset(1, 0, 5, 0.0, 0.0) == 0.0
    assert math.copysign(1.0, sensor.measure(-0.0, 0.0)) == -1.0
    assert sensor.measure(1.2345678901234567, 0.0) == 1.2345678901234567
    assert sensor.offset(1, 0, 5, 0.25, 0.0) == 0.25
    assert sensor.offset(1, 0, 5, 0.25, 0.5) == 0.25 + 0.5 * sensor.normal(1, 0, 5)


# -- layer 2: the slave class ------------------------------------------------------------

def _sensor(**params):
    return init_slave(PoseSensor(instance_name="sensor"), **params)


def test_defaults_pass_the_pose_through_bit_for_bit():
    s = _sensor()
    for k, pose in enumerate([(1.5, -0.25, 7.0), (-0.0, 0.0, -1e-300), (2.0 / 3.0, math.pi, -123.456)]):
        s.x, s.y, s.theta = pose
        got = (s.x_meas, s.y_meas, s.theta_meas)
        assert struct.pack("3d", *got) == struct.pack("3d", *pose), f"step {k}"
        assert s.do_step(k * 1e-3, 1e-3)


def test_noise_is_held_over_a_step_and_drawn_anew_at_each():
    s = _sensor(seed=42, sigma_x=0.01, sigma_y=0.02, sigma_theta=0.003, bias_y=0.5)
    s.x, s.y, s.theta = 1.0, 2.0, 0.1
    for k in range(5):
        first = (s.x_meas, s.y_meas, s.theta_meas)
        assert first == (s.x_meas, s.y_meas, s.theta_meas), "reading again gives the same sample"
        assert first == (1.0 + 0.01 * sensor.normal(42, 0, k), 2.0 + (0.5 + 0.02 * sensor.normal(42, 1, k)),
                         0.1 + 0.003 * sensor.normal(42, 2, k)), f"sample of step {k}"
        s.x = 1.5
        assert s.x_meas == 1.5 + 0.01 * sensor.normal(42, 0, k), "direct feed-through, same sample"
        s.x = 1.0
        assert s.do_step(k * 1e-3, 1e-3)
        assert s.x_meas != first[0], "a new sample after the step"


def test_same_seed_same_bytes_in_two_instances():
    def outputs(seed):
        s = _sensor(seed=seed, sigma_x=0.001, sigma_y=0.001, sigma_theta=0.01)
        rows = []
        for k in range(300):
            s.x, s.y, s.theta = 0.001 * k, -0.002 * k, 0.01 * k
            rows += [s.x_meas, s.y_meas, s.theta_meas]
            s.do_step(k * 1e-3, 1e-3)
        return struct.pack(f"{len(rows)}d", *rows)
    assert outputs(5) == outputs(5)
    assert outputs(5) != outputs(6)


def test_statistics_through_the_slave():
    s = _sensor(seed=1, sigma_theta=0.02, bias_theta=-0.01)
    samples = []
    for k in range(N):
        samples.append(s.theta_meas)
        s.do_step(k * 1e-3, 1e-3)
    n = np.array(samples)
    assert abs(n.mean() - (-0.01)) < 4 * 0.02 / math.sqrt(N)
    assert abs(n.std() - 0.02) < 4 * 0.02 / math.sqrt(2 * N)


@pytest.mark.parametrize("name, value, allowed", [
    ("sigma_x", -0.001, "a finite number >= 0.0"),
    ("bias_theta", math.nan, "a finite number"),
    ("seed", -1, "an integer in 0..2147483647"),
])
def test_bad_parameter_is_logged_with_status_error(name, value, allowed):
    s = PoseSensor(instance_name="sensor")
    setattr(s, name, value)
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    (msg,) = list(s.log_queue)
    assert msg.status == Fmi2Status.error
    assert msg.msg == f"parameter {name} = {value!r} is out of range: must be {allowed}"
    assert s.do_step(0.0, 1e-3) is False


# -- layer 3: the built FMU ------------------------------------------------------------

def test_fmu_declares_its_feedthrough_and_units(fmu_dir):
    md = read_model_description(str(fmu_dir / "PoseSensor.fmu"))
    v = {x.name: x for x in md.modelVariables}
    assert {n for n, x in v.items() if x.causality == "input"} == {"x", "y", "theta"}
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps == {"x_meas": ["x"], "y_meas": ["y"], "theta_meas": ["theta"]}
    assert v["seed"].type == "Integer" and v["seed"].causality == "parameter"
    for name in ("x", "x_meas", "sigma_x", "bias_y"):
        assert v[name].unit == "m", name
    assert v["theta_meas"].unit == v["sigma_theta"].unit == "rad"
    assert all(x.description for x in md.modelVariables)


# -- the sensor in the loop ---------------------------------------------------------------

def _loop(fmu_dir, sensor_parameters=None, controller="KanayamaController", stop=2.0):
    """Path II, plant -> (sensor ->) controller; returns the recorded result."""
    from rover_cosim.components import TrajectoryBlock
    from rover_cosim.diagram import FIGURE3_CONNECTIONS, Diagram, Instance
    from rover_cosim.master import Master
    from rover_models.trajectories import Trajectory, reference_start

    trajectory = Trajectory("II", 55.739)
    start = reference_start(trajectory, 0.277)
    instances = [
        Instance("trajectory", block=TrajectoryBlock("trajectory", trajectory)),
        Instance("controller", fmu=fmu_dir / f"{controller}.fmu",
                 parameters={"v_L0": start["v_L0"], "v_R0": start["v_R0"]}),
        Instance("plant", fmu=fmu_dir / "RoverPlant.fmu",
                 parameters={k: start[k] for k in ("x0", "y0", "theta0")}),
    ]
    connections, order = FIGURE3_CONNECTIONS, ("controller", "plant", "trajectory")
    if sensor_parameters is not None:
        instances.append(Instance("sensor", fmu=fmu_dir / "PoseSensor.fmu", parameters=sensor_parameters))
        pose = [(s, d) for s, d in FIGURE3_CONNECTIONS if s.startswith("plant.")]
        connections = tuple(c for c in FIGURE3_CONNECTIONS if c not in pose) + tuple(
            (s, f"sensor.{d.split('.')[1]}") for s, d in pose) + tuple(
            (f"sensor.{d.split('.')[1]}_meas", d) for s, d in pose)
        order = ("sensor",) + order
    return Master(Diagram(instances, connections, order)).run(stop, 0.001, output_interval=0.001)


def test_zero_noise_sensor_leaves_the_loop_bit_for_bit_the_same(fmu_dir):
    bare = _loop(fmu_dir)
    with_sensor = _loop(fmu_dir, {})
    for name in ("x", "y", "theta", "v_L_cmd", "v_R_cmd"):
        assert with_sensor[name].tobytes() == bare[name].tobytes(), name
    assert with_sensor["x_meas"].tobytes() == bare["x"].tobytes()


def test_noisy_sensor_in_the_loop_is_deterministic(fmu_dir):
    params = {"seed": 3, "sigma_x": 0.002, "sigma_y": 0.002, "sigma_theta": 0.01, "bias_x": 0.01}
    a = _loop(fmu_dir, params, controller="PIDController")
    b = _loop(fmu_dir, params, controller="PIDController")
    assert a.data.tobytes() == b.data.tobytes(), "same seed, same bytes"
    noise = a["x_meas"] - a["x"]
    assert abs(noise.mean() - 0.01) < 4 * 0.002 / math.sqrt(noise.size), "bias, and noise of the stated size"
    assert_allclose(noise.std(), 0.002, rtol=0.1)
    bare = _loop(fmu_dir, controller="PIDController")
    assert np.abs(a["x"] - bare["x"]).max() > 1e-4, "the controller saw the noisy pose"
