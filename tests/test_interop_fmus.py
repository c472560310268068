"""KanayamaController and TrajectorySource: maths, slave classes, built FMUs, closed loop."""
import math

import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from numpy.testing import assert_allclose

from rover_models import kanayama
from rover_models.trajectories import PATH_CODES, Trajectory, reference_start
from rover_fmu_src.kanayama_controller import KanayamaController
from rover_fmu_src.trajectory_source import TrajectorySource
from slave_helpers import init_slave

B, V_MAX = 0.277, 0.27778


# -- layer 1: the maths ------------------------------------------------------------

def test_on_the_path_the_law_gives_the_reference_speeds():
    # circle of radius 2 at 0.2 m/s: p_d = 2 (cos wt, sin wt), w = 0.1
    w, r, t = 0.1, 2.0, 3.0
    x_d, y_d = r * math.cos(w * t), r * math.sin(w * t)
    xd, yd = -r * w * math.sin(w * t), r * w * math.cos(w * t)
    xdd, ydd = -r * w * w * math.cos(w * t), -r * w * w * math.sin(w * t)
    v_L, v_R, theta_r, e_x, e_y, e_th = kanayama.wheel_commands(
        x_d, y_d, math.atan2(yd, xd), x_d, y_d, xd, yd, xdd, ydd, 10.0, 64.0, 16.0, B, V_MAX)
    assert (e_x, e_y) == (0.0, 0.0) and abs(e_th) < 1e-15
    v, omega = 0.5 * (v_R + v_L), (v_R - v_L) / B
    assert_allclose((v, omega), (r * w, w), rtol=1e-14, err_msg="circle: v = r w, omega = w")


def test_error_posture_is_in_the_robot_frame():
    # robot at the origin facing +y; target 1 m ahead and 0.5 m to its right
    e_x, e_y, e_th = kanayama.error_posture(0.0, 0.0, math.pi / 2, 0.5, 1.0, math.pi / 2)
    assert_allclose((e_x, e_y, e_th), (1.0, -0.5, 0.0), atol=1e-15)


def test_gains_and_clamping():
    v, omega = kanayama.body_command(0.1, 0.02, 0.3, 0.2, 0.05, 10.0, 64.0, 16.0)
    assert_allclose(v, 0.2 * math.cos(0.3) + 1.0, rtol=1e-15)
    assert_allclose(omega, 0.05 + 0.2 * (64.0 * 0.02 + 16.0 * math.sin(0.3)), rtol=1e-15)
    v_L, v_R = kanayama.wheel_commands(0, 0, 0, 5.0, 0, 0.2, 0, 0, 0, 10.0, 64.0, 16.0, B, V_MAX)[:2]
    assert (v_L, v_R) == (V_MAX, V_MAX), "a 5 m along-track error saturates both wheels"


def test_default_gains_are_critically_damped():
    assert kanayama.K_THETA == 2.0 * math.sqrt(kanayama.K_Y)


def test_default_gains_give_the_critically_damped_cross_track_response():
    """Straight line at v_r, start e0 to the side: e_y(t) = e0 (1 + a t) exp(-a t), a = v_r sqrt(K_y)."""
    from rover_models.kinematics import arc_step

    v_r, e0, h = 0.2, 1e-4, 1e-4
    a = v_r * math.sqrt(kanayama.K_Y)
    x, y, theta = 0.0, -e0, 0.0
    for k in range(1, 20001):
        t = (k - 1) * h
        v_L, v_R = kanayama.wheel_commands(x, y, theta, v_r * t, 0.0, v_r, 0.0, 0.0, 0.0,
                                           kanayama.K_X, kanayama.K_Y, kanayama.K_THETA, B, V_MAX)[:2]
        x, y, theta = arc_step(x, y, theta, 0.5 * (v_L + v_R), (v_R - v_L) / B, h)
        if k % 5000 == 0:
            t = k * h
            assert_allclose(-y, e0 * (1 + a * t) * math.exp(-a * t), rtol=0, atol=2e-4 * e0,  # seen 3e-5 e0 (sample and hold, h = 0.1 ms)
                            err_msg=f"cross-track error at t = {t}")


def test_standstill_reference_has_no_heading():
    assert kanayama.reference_posture(0.0, 0.0, 1.0, 1.0) == (0.0, 0.0, 0.0)


# -- layer 2: the slave classes ----------------------------------------------------



def test_kanayama_slave_samples_and_holds():
    c = init_slave(KanayamaController(instance_name="controller"), v_L0=0.1, v_R0=0.2)
    assert (c.v_L_cmd, c.v_R_cmd) == (0.1, 0.2), "before the first step: v_L0, v_R0"
    c.x_d, c.xdot_d = 0.005, 0.2          # target 5 mm ahead, moving along +x at 0.2 m/s
    assert (c.v_L_cmd, c.v_R_cmd) == (0.1, 0.2), "inputs do not reach the commands before a step"
    assert c.do_step(0.0, 1e-3)
    assert_allclose((c.v_L_cmd, c.v_R_cmd), (0.2 + 10.0 * 0.005,) * 2, rtol=1e-15)
    assert (c.e_x, c.e_y, c.z1) == (0.005, 0.0, -0.005)


def test_kanayama_slave_rejects_negative_gain():
    c = KanayamaController(instance_name="controller")
    c.K_y = -1.0
    c.setup_experiment(0.0)
    c.enter_initialization_mode()
    c.exit_initialization_mode()          # logs with status Error; never raises (see rover_fmi)
    assert "K_y = -1.0 is out of range: must be a finite number >= 0" in c.log_queue[0].msg
    assert c.do_step(0.0, 0.001) is False


@pytest.mark.parametrize("code", sorted(PATH_CODES))
def test_trajectory_slave_has_the_master_blocks_timing(code):
    s = init_slave(TrajectorySource(instance_name="trajectory"), path=code, time_scale=3.5)
    ref = Trajectory(PATH_CODES[code], 3.5)
    outs = ("x_d", "y_d", "xdot_d", "ydot_d", "xddot_d", "yddot_d")
    assert tuple(getattr(s, n) for n in outs) == ref.evaluate(0.0), "at t0 after initialization"
    for k in range(3):
        assert s.do_step(k * 0.25, 0.25)
        assert tuple(getattr(s, n) for n in outs) == ref.evaluate(k * 0.25 + 0.25), f"after step {k}"


def test_trajectory_slave_rejects_unknown_path():
    s = TrajectorySource(instance_name="trajectory")
    s.path = 4
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()          # logs with status Error; never raises (see rover_fmi)
    assert "path = 4 is out of range: must be an integer in 1..3" in s.log_queue[0].msg
    assert s.do_step(0.0, 0.001) is False


# -- layer 3: the built FMUs ---------------------------------------------------------

NEW_FMUS = ("KanayamaController", "TrajectorySource")
DIMENSIONLESS = {"time_scale"}


@pytest.mark.parametrize("name", NEW_FMUS)
def test_new_fmus_have_units_descriptions_and_a_default_experiment(fmu_dir, name):
    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    assert md.defaultExperiment is not None and md.defaultExperiment.stepSize == "0.001"
    for v in md.modelVariables:
        assert v.description, f"{name}: {v.name} has no description"
        if v.type == "Real" and v.name not in DIMENSIONLESS:
            assert v.unit, f"{name}: {v.name} has no unit"
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in md.modelVariables
                                                           if v.causality == "output"}


def test_kanayama_commands_have_no_direct_feedthrough(fmu_dir):
    md = read_model_description(str(fmu_dir / "KanayamaController.fmu"))
    deps = {u.variable.name: u.dependencies for u in md.outputs}
    assert deps["v_L_cmd"] == [] and deps["v_R_cmd"] == []
    assert {d.name for d in deps["z1"]} == {"x", "x_d"}


def test_kanayama_has_the_integral_controllers_ports(fmu_dir):
    def ports(name):
        md = read_model_description(str(fmu_dir / f"{name}.fmu"))
        return ({v.name for v in md.modelVariables if v.causality == "input"},
                {v.name for v in md.modelVariables if v.causality == "output"})
    k_in, k_out = ports("KanayamaController")
    i_in, i_out = ports("IntegralController")
    assert k_in == i_in
    assert {"v_L_cmd", "v_R_cmd", "theta_des", "z1", "z2"} <= k_out & i_out


def test_trajectory_fmu_in_plain_fmpy(fmu_dir):
    res = simulate_fmu(str(fmu_dir / "TrajectorySource.fmu"), stop_time=1.0, output_interval=0.01,
                       start_values={"path": 2, "time_scale": 2.0})
    ref = Trajectory("II", 2.0)
    expected = [ref.evaluate(t) for t in res["time"]]
    for j, name in enumerate(("x_d", "y_d", "xdot_d", "ydot_d", "xddot_d", "yddot_d")):
        assert_allclose(res[name], [e[j] for e in expected], rtol=0, atol=1e-14, err_msg=name)


def _instantiate(fmu_dir, name, tmp_path):
    path = fmu_dir / f"{name}.fmu"
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / name)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


@pytest.mark.parametrize("name, params, expected", [
    ("RoverPlant", {"x0": 1.5, "y0": -0.5, "theta0": 0.25}, {"x": 1.5, "y": -0.5, "theta": 0.25}),
    ("KanayamaController", {"v_L0": 0.1, "v_R0": 0.2}, {"v_L_cmd": 0.1, "v_R_cmd": 0.2}),
    ("IntegralController", {"v_L0": 0.1, "v_R0": 9.0}, {"v_L_cmd": 0.1, "v_R_cmd": V_MAX}),
    ("TrajectorySource", {"time_scale": 2.0}, dict(zip(("x_d", "y_d", "xdot_d"), Trajectory("I", 2.0).evaluate(0.0)))),
])
def test_initial_outputs_are_readable_in_initialization_mode(fmu_dir, tmp_path, name, params, expected):
    """FMI 2.0 lets a master read the InitialUnknowns in initialization mode; they must be right there."""
    fmu, vr = _instantiate(fmu_dir, name, tmp_path)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr[k] for k in params], list(params.values()))
        got = fmu.getReal([vr[k] for k in expected])
        assert_allclose(got, list(expected.values()), rtol=0, atol=1e-15, err_msg=name)
        fmu.exitInitializationMode()
    finally:
        fmu.terminate()
        fmu.freeInstance()


# -- the swap-in: closed loop through the master ---------------------------------------

def test_kanayama_drops_in_and_tracks_path_I(fmu_dir, plant_fmu):
    from rover_cosim.scenario import RunConfig, prepare, run_case

    case = prepare(RunConfig(path="I", plant=plant_fmu, controller=fmu_dir / "KanayamaController.fmu"))
    assert case.overrides["controller"].keys() == {"v_L0", "v_R0"}, "guidance applies only where it exists"
    result, metrics, _ = run_case(case)
    assert result.end_time == pytest.approx(53.746)
    assert metrics.max_error < 1e-3, f"path I, Kanayama, reference start: max error {metrics.max_error}"
    assert metrics.max_wheel < V_MAX


def test_kanayama_recovers_from_an_offset_start(fmu_dir, plant_fmu):
    from rover_cosim.scenario import RunConfig, prepare, run_case

    start = reference_start(Trajectory("I", 53.746), B)
    case = prepare(RunConfig(path="I", start="rest", plant=plant_fmu, controller=fmu_dir / "KanayamaController.fmu",
                             sets={"plant.x0": start["x0"] + 0.05, "plant.y0": start["y0"] - 0.05,
                                   "plant.theta0": start["theta0"] + 0.3}))
    result, metrics, _ = run_case(case)
    final = math.hypot(result["x"][-1] - result["x_d"][-1], result["y"][-1] - result["y_d"][-1])
    assert metrics.max_error > 0.05, "the start really was off the path"
    assert final < 1e-3, f"path I, Kanayama, 7 cm / 0.3 rad off at rest: error after one lap {final}"


def test_comparison_table_rows_are_measured(fmu_dir):
    from rover_cosim import compare

    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlant", "IntegralController", "KanayamaController")}
    row = compare.measure("I", "offset", "KanayamaController", fmus)
    assert_allclose(row["max_error"], math.hypot(0.05, 0.05), rtol=1e-12, err_msg="offset start: error at t0")
    assert row["end_error"] < 1e-3 and 0.0 < row["rms_wheel_accel"] < 10.0
    text = compare.table([row], 0.001)
    assert "| I | offset | KanayamaController | 7.07e-02 |" in text
    assert "--set plant.x0=0.05 --set plant.y0=1.95" in text


def test_guidance_with_a_controller_without_it_is_noted(fmu_dir, plant_fmu, capsys):
    from rover_cosim.cli import main

    assert main(["run", "--guidance", "paper", "--stop-time", "0.01", "--plant", str(plant_fmu),
                 "--controller", str(fmu_dir / "KanayamaController.fmu")]) == 0
    assert "note: --guidance paper has no effect: KanayamaController.fmu has no parameter guidance" \
        in capsys.readouterr().err
