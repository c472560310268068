"""The nominal scenario's mechanisms: the integral controller's sampling, and what each law's integral action does.

rover_cosim.mechanisms.integral_sampling models the integral controller's
settled error as its continuous loop plus -(h/2)(du/dz)u (its explicit step of
the wheel states, held over the step); rover_cosim.mechanisms.hold_delay's
hold_delay_parts holds each law's integrators at zero.  Each against the
committed numbers and against runs of the built FMUs made here, with one thing
changed (the step, the guidance gain, the PID's integral gains).
"""
import copy
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms.hold_delay import hold_delay_error, hold_delay_parts
from rover_cosim.mechanisms.integral_sampling import (integral_sampling_error, quasi_static_lag,
                                                      sampling_forcing)
from rover_cosim.mechanisms.laws import reference, reference_rates
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import control_law, pid
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import COMMITTED, committed   # noqa: F401 (fixtures)

REPO = Path(__file__).resolve().parents[1]
INTEGRAL = {"omega_n": 100.0, "zeta": 0.7, "tau": 0.1, "k_p": 1.0, "b": WHEEL_BASE}
PID = {"Kp_x": pid.KP_X, "Ki_x": pid.KI_X, "Kp_y": pid.KP_Y, "Ki_y": pid.KI_Y, "Kd_y": pid.KD_Y}


def _metrics(results, scenario, controller, path):
    (case,) = benchmark.cases_for(results, scenario, controller, path)
    return case["metrics"]


def _nominal_text(text=None):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text() if text is None else text
    return text.split("\n## nominal\n", 1)[1].split("\n## ", 1)[0]


def _run(fmu_dir, controller, path, **kw):
    config = RunConfig(path=path, plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{controller}.fmu",
                       monitor=benchmark.MONITOR, **kw)
    _, metrics, _ = run_case(prepare(apply_scenario("nominal", config)))
    return metrics.as_dict()


# -- the integral controller's sampling ------------------------------------------------------------------


def test_the_forcing_is_minus_half_h_du_dz_times_the_paths_wheel_accelerations():
    """The closed form of sampling_forcing against -(h/2) (du/dz) a, du/dz by central differences of the FMU's own
    controller_rates at points of path II (on the path, wheels at its speeds), a the path's wheel accelerations."""
    h, b = 0.001, WHEEL_BASE
    trajectory = Trajectory("II", auto_time_scale("II", b, V_MAX))
    for t in (3.0, 17.0, 40.0, 71.0):
        x_d, y_d, xd, yd, xdd, ydd = trajectory.evaluate(t)
        v_r, omega_r = reference(trajectory, t)
        dv, dw = reference_rates(trajectory, t)
        a = np.array([dv + 0.5 * b * dw, dv - 0.5 * b * dw])          # (v_R', v_L') of the path
        z = np.array([v_r + 0.5 * b * omega_r, v_r - 0.5 * b * omega_r])

        def u(zz):
            return np.array(control_law.controller_rates(
                zz[0], zz[1], x_d, y_d, math.atan2(yd, xd), x_d, y_d, xd, yd, xdd, ydd, control_law.GUIDANCE_TRACKING,
                control_law.LAW_CORRECTED, INTEGRAL["omega_n"], INTEGRAL["zeta"], INTEGRAL["tau"], 0.0,
                INTEGRAL["k_p"], b, V_MAX)[:2])

        eps = 1e-7
        jac_a = (u(z + eps * a) - u(z - eps * a)) / (2 * eps)
        forcing = -0.5 * h * jac_a                                      # on (z4', z5')
        delta_v, delta_d = sampling_forcing(INTEGRAL, h, dv, dw)
        assert 0.5 * (forcing[0] + forcing[1]) == pytest.approx(delta_v, rel=1e-5), t
        assert forcing[0] - forcing[1] == pytest.approx(delta_d, rel=1e-5), t
    # (1/tau + k_p) = 11 1/s on the speed, 2 zeta omega_n = 140 1/s on the difference
    assert sampling_forcing(INTEGRAL, 0.002, 1.0, 0.0) == pytest.approx((0.011, 0.0), rel=1e-12)
    assert sampling_forcing(INTEGRAL, 0.002, 0.0, 1.0)[1] == pytest.approx(0.002 * 70 * WHEEL_BASE, rel=1e-12)


def test_the_committed_integral_errors_are_its_sampling(committed):
    f = committed["mechanisms"]["integral_sampling"]
    for scenario in ("nominal", "h5"):
        for p in ("II", "III"):
            measured = _metrics(committed, scenario, "IntegralController", p)["settled_rms_error_m"]
            assert measured == pytest.approx(f[scenario][p]["predicted_m"], rel=0.002), (scenario, p)  # seen 0.015 %
        # path I, a circle at constant speed: no forcing, and the continuous law follows it exactly
        assert f[scenario]["I"]["predicted_m"] < benchmark.ROUND_OFF_M, scenario
        assert _metrics(committed, scenario, "IntegralController", "I")["settled_rms_error_m"] < benchmark.ROUND_OFF_M
    for p in ("II", "III"):
        n = f["nominal"][p]
        # the speed term is the cause: alone it gives the error within 0.1 %; without sampling 4.7 % of it is left
        assert n["speed_only_m"] == pytest.approx(n["predicted_m"], rel=1e-3), p
        assert n["continuous_m"] < 0.05 * n["predicted_m"], p
    text = _nominal_text()
    assert "For the integral controller it is how its FMU steps its wheel states" in text
    assert "predicts its settled RMS error within 0.015 % on paths II and III" in text
    assert "is not modelled here" not in text


def test_the_lag_adds_across_the_sampling_error_and_the_quasi_static_form_is_near():
    """The law's own lag (h -> 0) and the sampling's along-track error add as sqrt(a^2 + (c h)^2): the error at
    5 ms is that of 1 ms with its sampling part five times as large; and the quasi-static
    (h/2)(1 + tau k_p) v_r'/k_p is within 6 % of the solved error's RMS."""
    s = auto_time_scale("II", WHEEL_BASE, V_MAX)
    e1, e5 = (integral_sampling_error("II", s, INTEGRAL, h, 20.0) for h in (0.001, 0.005))
    a = integral_sampling_error("II", s, INTEGRAL, 0.0, 20.0)
    c = math.sqrt(e1 ** 2 - a ** 2) / 0.001
    assert e5 == pytest.approx(math.hypot(a, 0.005 * c), rel=2e-3)       # seen 0.03 %
    trajectory = Trajectory("II", s)
    times = np.arange(20000, round(trajectory.period * 1000) + 1) * 1e-3
    lag = [quasi_static_lag(INTEGRAL, 0.001, reference_rates(trajectory, t)[0]) for t in times[::50]]
    assert math.sqrt(np.mean(np.square(lag))) == pytest.approx(e1, rel=0.06)  # seen 4.2 % above


@pytest.mark.parametrize("sets", [{}, {"controller.k_p": 2.0}], ids=["default", "k_p=2"])
def test_the_sampling_predicts_a_run_at_another_step(fmu_dir, sets):
    """Path III at h = 2 ms, the paper's gains and with the guidance's k_p doubled (the lag divides by it):
    the built FMUs against integral_sampling_error."""
    h = 0.002
    measured = _run(fmu_dir, "IntegralController", "III", step=h, sets=sets)["settled_rms_error_m"]
    gains = {**INTEGRAL, **{k.split(".")[1]: v for k, v in sets.items()}}
    predicted = integral_sampling_error("III", auto_time_scale("III", WHEEL_BASE, V_MAX), gains, h, 20.0)
    assert measured == pytest.approx(predicted, rel=0.005), sets                 # seen 0.03 %
    if sets:
        default = integral_sampling_error("III", auto_time_scale("III", WHEEL_BASE, V_MAX), INTEGRAL, h, 20.0)
        # (1 + tau k_p)/k_p: 1.1 at k_p = 1, 0.6 at k_p = 2
        assert predicted / default == pytest.approx(0.6 / 1.1, rel=0.05)


# -- each law's integral action ----------------------------------------------------------------------------


def test_holding_the_integrators_at_zero_is_the_law_without_its_integral_gains():
    """For the PID, integral=False is Ki_x = Ki_y = 0; the parts add up; hold_delay_error is the parts' rms."""
    s = auto_time_scale("II", WHEEL_BASE, V_MAX)
    held = hold_delay_parts("II", s, "pid", PID, 0.001, 20.0, integral=False)
    zero = hold_delay_parts("II", s, "pid", {**PID, "Ki_x": 0.0, "Ki_y": 0.0}, 0.001, 20.0)
    assert held == pytest.approx(zero, rel=1e-9)
    full = hold_delay_parts("II", s, "pid", PID, 0.001, 20.0)
    assert full["rms_m"] == hold_delay_error("II", s, "pid", PID, 0.001, 20.0)
    assert full["rms_m"] == pytest.approx(math.hypot(full["along_m"], full["cross_m"]), rel=1e-12)


def test_the_pid_without_integral_gains_is_the_model_without_integral_action(fmu_dir):
    """The built PID with Ki_x = Ki_y = 0 on path II against hold_delay_parts(integral=False): 1.16x its error."""
    measured = _run(fmu_dir, "PIDController", "II", sets={"controller.Ki_x": 0.0, "controller.Ki_y": 0.0})
    s = auto_time_scale("II", WHEEL_BASE, V_MAX)
    predicted = hold_delay_parts("II", s, "pid", PID, 0.001, 20.0, integral=False)["rms_m"]
    assert measured["settled_rms_error_m"] == pytest.approx(predicted, rel=0.005)      # seen 0.02 %
    assert predicted / hold_delay_error("II", s, "pid", PID, 0.001, 20.0) == pytest.approx(1.16, abs=0.01)


def test_the_committed_integral_action_sentence_states_the_model(committed):
    f = committed["mechanisms"]["hold_delay_integral"]
    k, p_, sm = (f[c]["II"] for c in ("KanayamaController", "PIDController", "SlidingModeController"))
    assert k["with"] == k["without"], "Kanayama: no integral action"
    # sliding mode: its integral surfaces take out 9.8x, along and across
    assert 9 < sm["without"]["rms_m"] / sm["with"]["rms_m"] < 11
    assert sm["without"]["along_m"] > 10 * sm["with"]["along_m"] and sm["without"]["cross_m"] > 5 * sm["with"]["cross_m"]
    # the PID: along the track 9x less with its integrators, across (most of its error) as much
    assert p_["without"]["along_m"] > 8 * p_["with"]["along_m"]
    assert p_["with"]["cross_m"] > 10 * p_["with"]["along_m"]
    assert p_["without"]["cross_m"] == pytest.approx(p_["with"]["cross_m"], rel=0.05)
    # the order without integral action is the order with it
    order = lambda key: sorted(f, key=lambda c: f[c]["II"][key]["rms_m"])
    assert order("with") == order("without") == ["SlidingModeController", "PIDController", "KanayamaController"]
    text = _nominal_text()
    assert ("Sliding mode's error grows 9.81× without it, to 4.53e-07 m (its integral surfaces on e_x and σ_θ, "
            "behind the boundary layer's gain k/φ)") in text
    assert "but leave the cross-track part, most of its error (1.15e-06 m with them, 1.18e-06 m without)" in text
    assert "Kanayama has none (2.22e-06 m either way)" in text
    assert "Without integral action the order is the same" in text
    assert "widens Sliding mode's lead over PID from 2.95× to 24.9×" in text
    assert "Sliding mode rejects that slowly varying disturbance best" not in text


def test_the_sentences_follow_the_numbers(committed):
    results = copy.deepcopy(committed)
    f = results["mechanisms"]["hold_delay_integral"]
    # were sliding mode without integral action worse than the PID, the order would not be "the same"
    f["SlidingModeController"]["II"]["without"]["rms_m"] = 2e-6
    for c in benchmark.cases_for(results, "nominal", "IntegralController"):
        c["metrics"]["settled_rms_error_m"] *= 1.2
    text = _nominal_text(benchmark.render_markdown(results))
    assert "Without integral action the order would be PID 1.33e-06 m, Sliding mode 2.00e-06 m and Kanayama" in text
    assert "Solving the law's continuous equations with both terms does not predict its settled RMS error" in text
