"""Scenario tight: the laws that clip each wheel, with the outer wheel at its limit (rover_cosim.mechanisms.tight_laws).

Runs of the built FMUs on path I with v_max = 0.24 m/s against the laws'
continuous commands with the wheels clipped (no FMU, no sample-and-hold); the
same with the speed terms removed (the cause of the lost turn); the sliding
mode's one reversal against its effort at two steps; and the committed
report's sentences against the committed numbers.
"""
import math

import numpy as np
import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms.tight import turn_limited_speed
from rover_cosim.mechanisms.tight_laws import clipped_lap, reversal_effort, wheel_clip_motion
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import COMMITTED, LAWS, committed, fmus   # noqa: F401 (fixtures)

TIGHT = 0.24
SCALE = auto_time_scale("I", WHEEL_BASE, V_MAX)


def _run(fmus, controller, **kw):
    config = apply_scenario("tight", RunConfig(path="I", plant=fmus["RoverPlant"], controller=fmus[controller],
                                               monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300), **kw))
    result, metrics, _ = run_case(prepare(config))
    return result, metrics.as_dict()


def _model(controller, dt=0.01, **gains):
    law, g = LAWS[controller]
    return clipped_lap("I", SCALE, law, {**g, **gains}, WHEEL_BASE, TIGHT, 20.0, dt=dt)


def _section(scenario):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_with_the_outer_wheel_clipped_the_inner_command_alone_sets_speed_and_turn():
    """(T1): v_a = (v_max + v_R)/2, omega_a = -(v_max - v_R)/b whatever the outer wheel asked for; keeping the path's
    turn leaves v_max - b|omega_r|/2, the integral controller's speed (rover_cosim.mechanisms.tight)."""
    v_r, omega_r = Trajectory("I", SCALE).body_velocity(0.0)
    for asked in (TIGHT, 0.3, 5.0):
        v_a, omega_a = wheel_clip_motion(asked, 0.2, WHEEL_BASE, TIGHT)
        assert (v_a, omega_a) == pytest.approx((0.22, -0.04 / WHEEL_BASE), rel=1e-12), asked
    v_a, omega_a = wheel_clip_motion(1.0, TIGHT - WHEEL_BASE * abs(omega_r), WHEEL_BASE, TIGHT)
    assert omega_a == pytest.approx(omega_r, rel=1e-12)
    assert v_a == pytest.approx(turn_limited_speed(TIGHT, WHEEL_BASE, omega_r), rel=1e-12)
    assert wheel_clip_motion(3.0, 2.0, WHEEL_BASE, TIGHT) == (TIGHT, 0.0), "both clipped: straight on"


@pytest.mark.parametrize("controller", sorted(LAWS))
def test_the_clipped_continuous_law_makes_the_runs_lap(fmus, controller):
    """Path I, v_max = 0.24 m/s: the law's continuous command with the wheels clipped (no hold, dt = 10 ms) against
    the FMU run: the share of the path's turning, the mean speed after 20 s and the RMS error after 20 s; the PID's
    integrators and the sliding mode's surfaces stay at 0 (sampled every second)."""
    result, m = _run(fmus, controller, output_interval=1.0)
    model = _model(controller)
    if controller == "PIDController":   # its anti-windup holds both integrators: each pushes the clipped wheel out
        assert not np.any(result["xi_x"]) and not np.any(result["xi_y"]), "the PID's integrators stay at 0"
    if controller == "SlidingModeController":   # re-initialised while a wheel is clipped: the switching terms off
        assert not np.any(np.array(result["s_x"])[1:]) and not np.any(np.array(result["s_theta"])[1:])
    turned = m["turned_rad"] / m["path_turned_rad"]
    assert model["turned_fraction"] == pytest.approx(turned, rel=0.005), controller     # seen 0.02 %
    assert model["settled_mean_speed_m_s"] == pytest.approx(m["settled_mean_speed_m_s"], rel=0.005), controller
    assert model["settled_rms_error_m"] == pytest.approx(m["settled_rms_error_m"], rel=0.01), controller  # seen 0.05 %
    assert turned < 0.8, f"{controller} loses the turn"


@pytest.mark.parametrize("controller, zeroed", [("KanayamaController", ("K_x",)),
                                                ("PIDController", ("Kp_x", "Ki_x"))])
def test_without_the_speed_terms_the_clipping_laws_keep_the_turn(fmus, controller, zeroed):
    """The cause: the along-track terms raise the inner wheel's command. Set to 0 (K_x; Kp_x, Ki_x), the run turns
    through more than 95 % of the path's turning (against 59.7 % and 74.4 % with them), as the model says within
    1 %, and runs at the turn-limited speed v_max - b|omega_r|/2 within 0.5 %, as the integral controller does."""
    _, m = _run(fmus, controller, output_interval=1.0, sets={f"controller.{k}": 0.0 for k in zeroed})
    turned = m["turned_rad"] / m["path_turned_rad"]
    model = _model(controller, **dict.fromkeys(zeroed, 0.0))
    assert turned > 0.95, (controller, turned)                                     # seen 97.5 %, 96.8 %
    assert model["turned_fraction"] == pytest.approx(turned, rel=0.01), controller
    v_r, omega_r = Trajectory("I", SCALE).body_velocity(0.0)
    assert m["settled_mean_speed_m_s"] == pytest.approx(turn_limited_speed(TIGHT, WHEEL_BASE, omega_r), rel=0.005)
    assert m["settled_rms_error_m"] < 0.2 * _model(controller)["settled_rms_error_m"], controller


@pytest.mark.parametrize("step", [0.001, 0.002])
def test_the_sliding_modes_effort_is_one_reversal_of_both_wheels(fmus, step):
    """Sliding mode on path I, v_max = 0.24 m/s, to 33 s: both commands clip at +v_max from the model's time on
    (within 20 ms), jump to -v_max in one step at the model's time (within 50 ms), and the effort is that jump,
    2 (2 v_max)^2 / h (230.4 m^2/s^3 at 2 ms against 460.8 at 1 ms: 1/h), within 0.01 %."""
    result, m = _run(fmus, "SlidingModeController", step=step, stop_time=33.0, output_interval=step)
    model = _model("SlidingModeController", dt=step)
    t = np.array(result["time"])
    v_l, v_r = np.array(result["v_L_cmd"]), np.array(result["v_R_cmd"])
    both = np.nonzero((v_l >= TIGHT) & (v_r >= TIGHT))[0]
    assert t[both[0]] == pytest.approx(model["both_clipped_s"], abs=0.02), "both wheels at +v_max"
    jumps = np.nonzero((np.diff(v_l) <= -2 * TIGHT) & (np.diff(v_r) <= -2 * TIGHT))[0]
    assert len(jumps) == 1 and t[jumps[0] + 1] == pytest.approx(model["reversal_s"], abs=0.05), t[jumps + 1]
    after = t > model["both_clipped_s"] + 0.1
    assert np.all(v_l[after] == v_r[after]), "straight on from then (forward, then backward)"
    assert m["effort_m2_s3"] == pytest.approx(reversal_effort(TIGHT, step), rel=1e-4), step


def test_the_committed_tight_sentences_state_the_clipped_model(committed):
    laws = committed["mechanisms"]["tight_laws"]
    assert list(laws) == ["I"] and sorted(laws["I"]) == sorted(LAWS)
    for controller, f in laws["I"].items():
        (case,) = benchmark.cases_for(committed, "tight", controller, "I")
        m = case["metrics"]
        assert f["model"]["turned_fraction"] == pytest.approx(m["turned_rad"] / m["path_turned_rad"], rel=0.005)
        assert f["model"]["settled_mean_speed_m_s"] == pytest.approx(m["settled_mean_speed_m_s"], rel=0.005)
        assert f["model"]["settled_rms_error_m"] == pytest.approx(m["settled_rms_error_m"], rel=0.01)
    for controller in ("KanayamaController", "PIDController"):
        assert laws["I"][controller]["without_speed_terms"]["model"]["turned_fraction"] > 0.95, controller
    (case,) = benchmark.cases_for(committed, "tight", "SlidingModeController", "I")
    assert case["metrics"]["effort_m2_s3"] == pytest.approx(reversal_effort(TIGHT, case["step"]), rel=1e-5)
    assert laws["I"]["SlidingModeController"]["reversal_effort_m2_s3"] == pytest.approx(2 * (2 * 0.24) ** 2 / 0.001)
    text = _section("tight")
    assert "Their continuous laws with the wheels clipped" in text and "make the same lap" in text
    assert "turns through 97.5 % (Kanayama) and 96.8 % (PID)" in text
    assert "That one step is its effort: 2(2 v_max)²/h = 460.8 m²/s³ at h = 1 ms" in text
    assert "falling behind, they ask for more speed, the clipped outer wheel cannot give it" not in text
    assert math.isclose(laws["I"]["SlidingModeController"]["model"]["turned_fraction"], 0.091, abs_tol=0.001)
