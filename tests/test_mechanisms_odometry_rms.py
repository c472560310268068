"""What sets the RMS errors with encoder odometry (scenarios odometry, dynamic-odometry):
rover_cosim.mechanisms.odometry_rms against runs of the built FMUs and against the committed report.

* (Q1) the lead L = v (T_s - h)/2: with the counts made fine (100 times finer) every published controller's error
  on path I is the lead, with the motors as without, and the integral controller's retuned gains change nothing;
* (Q2) the sawtooth's ripple K v T_s^2 / sqrt(720), against the parabola it comes from;
* (Q4) the counts as an offset along the start's heading and a heading bias: with a run's own mean count
  fractions the model gives the run's RMS error after 20 s; with uniform fractions the same for every controller
  (the committed report's prediction);
* (Q5-Q7) the commands at the limit: the ramp's centre the driver's battery or v_max sets, the PID's lead over the
  fresher part of each hold its conditional integration integrates (the limit raised: Q1's lead again), Kanayama's
  lead shortened by the mean error that raises its centre.

One full lap of path I (the integral controller, whose fractions move its error most) and three 10 s runs with
fine counts run by default; the other laps are in tests/conftest.py's SLOW.
"""
import math

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms import held_pose
from rover_cosim.mechanisms import odometry_rms as orms
from rover_cosim.scenario import prepare, run_case
from rover_models import dynamics, odometry
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import (COMMITTED, GAINS, committed, retuned, rover5_config,  # noqa: F401 (fixtures)
                               rover5_run, section)

T_S, H = odometry.SAMPLE_PERIOD, 0.001
COUNT = dynamics.SPROCKET_RADIUS * odometry.count_angle()
B = dynamics.TRACK_WIDTH
SETTLE = benchmark.MONITOR.settle_time
#: The counts made fine: benchmark_report.FINE_COUNTS times finer than the Rover 5's.
FINE = {"counts_per_rev": benchmark_report.FINE_COUNTS * odometry.COUNTS_PER_REV}


def _scale(path="I"):
    return auto_time_scale(path, WHEEL_BASE, V_MAX)


def _run(fmu_dir, label, scenario, stop_time, sensor=None):
    """One run of ``label`` (a controller or its retuned variant) on path I in ``scenario``, as the benchmark runs
    it but for ``stop_time`` s and the sensor's ``sensor`` parameters; every step recorded: columns as arrays."""
    return rover5_run(fmu_dir, label, scenario, "I", stop_time, H, sensor)


def _rms(r, start):
    t = r["time"]
    window = t >= start - 1e-9
    return float(np.sqrt(np.mean(((r["x"] - r["x_d"]) ** 2 + (r["y"] - r["y_d"]) ** 2)[window])))


def _fractions(r):
    """The tracks' mean count fractions at the odometry's samples (t a multiple of T_s): (f_L, f_R)."""
    k = np.round(r["time"] / H).astype(int)
    samples = k % round(T_S / H) == 0
    dphi = odometry.count_angle()
    return tuple(float(np.mean(np.mod(r[c][samples], dphi) / dphi)) for c in ("phi_L", "phi_R"))


# -- the mechanism's formulas ------------------------------------------------------------------------------

def test_lead_and_ripple_formulas():
    """Q1 on path I is 1.05 mm; Q2 is the RMS of the parabola a sawtooth integrated through a gain K leaves."""
    v = Trajectory("I", _scale()).body_velocity(0.0)[0]
    assert orms.lead_error(v, T_S, H) == pytest.approx(v * 0.0045, rel=1e-12)
    assert orms.lead_error(v, T_S, H) == pytest.approx(1.0521e-3, rel=1e-4), "path I's lead"
    assert orms.lead_rms("I", _scale(), T_S, H, SETTLE, _scale()) == pytest.approx(orms.lead_error(v, T_S, H),
                                                                                    rel=1e-9), "a circle"
    # the true error over a hold: e' = -K (saw), saw = v (tau - T_s/2): integrate finely and take the RMS about the mean
    K = 81.5
    tau = (np.arange(200000) + 0.5) * T_S / 200000
    e = -K * np.cumsum(v * (tau - T_S / 2)) * (T_S / 200000)
    assert orms.sawtooth_ripple(K, v, T_S) == pytest.approx(float(np.std(e)), rel=1e-3), "Q2 against the parabola"
    assert orms.count_noise(COUNT) == pytest.approx(COUNT / math.sqrt(12.0))


def test_uniform_fractions_on_a_circle():
    """With uniform fractions Q4 on path I is |L t + (r dphi / 2) t_0|: its RMS over the window in closed form,
    sqrt(L^2 + mu^2 + 2 L mu mean cos psi), psi the heading turned from the start's."""
    traj = Trajectory("I", _scale())
    v, omega = traj.body_velocity(0.0)
    L, mu = orms.lead_error(v, T_S, H), COUNT / 2.0
    a, b = omega * SETTLE, omega * _scale()
    mean_cos = (math.sin(b) - math.sin(a)) / (b - a)
    closed = math.sqrt(L * L + mu * mu + 2 * L * mu * mean_cos)
    got = orms.count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale())
    assert got == pytest.approx(closed, rel=2e-3), "Q4 with uniform fractions on a circle"
    # a heading bias moves it: beta R_s (t - t_0) adds along and across the start's heading
    assert abs(orms.count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale(), 0.5, 0.583) / got - 1) > 0.1


# -- runs: the counts removed, the lead is left ----------------------------------------------------------------

FINE_SHORT = [("odometry", "IntegralController"), ("odometry", "KanayamaController"),
              ("dynamic-odometry", "KanayamaController")]


@pytest.mark.parametrize("scenario,label", FINE_SHORT)
def test_fine_counts_leave_the_lead(fmu_dir, scenario, label):
    """With counts 100 times finer the error on path I is the lead L = v (T_s - h)/2 within ODOMETRY_RMS_EXACT
    (10 s, the window 5..10 s: with fine counts the error is constant once the start has settled)."""
    r = _run(fmu_dir, label, scenario, 10.0, sensor=FINE)
    lead = orms.lead_error(Trajectory("I", _scale()).body_velocity(0.0)[0], T_S, H)
    got = _rms(r, 5.0)
    assert got == pytest.approx(lead, rel=benchmark_report.ODOMETRY_RMS_EXACT), (scenario, label, got, lead)


FINE_LAPS = [(s, c) for s in ("odometry", "dynamic-odometry")
             for c in ("IntegralController", "KanayamaController", "PIDController", "SlidingModeController",
                       "IntegralController" + benchmark.RETUNED, "PIDController" + benchmark.RETUNED)]


@pytest.fixture(scope="module")
def fine_laps(fmu_dir):
    return {}


@pytest.mark.parametrize("scenario,label", FINE_LAPS)
def test_fine_counts_full_lap(fmu_dir, fine_laps, scenario, label):
    """A lap of path I with counts 100 times finer: the RMS error after 20 s is the lead within ODOMETRY_RMS_EXACT for
    every published controller and the integral controller's retuned gains; so the motors' ratio (dynamic-odometry
    over odometry) and the retuned integral controller's over the published are 1 within it, where the Rover 5's
    counts make them 1.03 to 1.18 and 1.16.  PID (retuned), its commands clipped, has the lead too in odometry,
    and on the motors (ODOMETRY_RMS_FINE_OFF) stays below it by more than ODOMETRY_RMS_AGREE (slow: a lap each)."""
    r = _run(fmu_dir, label, scenario, _scale(), sensor=FINE)
    got = _rms(r, SETTLE)
    fine_laps[(scenario, label)] = got
    lead = orms.lead_rms("I", _scale(), T_S, H, SETTLE, _scale())
    if label in benchmark_report.ODOMETRY_RMS_FINE_OFF[scenario]:
        # its commands clipped on most steps: the lead is not Q1's, with fine counts too (the report says so)
        assert got < lead * (1.0 - benchmark_report.ODOMETRY_RMS_AGREE), (scenario, label, got, lead)
        return
    assert got == pytest.approx(lead, rel=benchmark_report.ODOMETRY_RMS_EXACT), (scenario, label, got, lead)
    if scenario == "dynamic-odometry" and ("odometry", label) in fine_laps:
        assert got / fine_laps[("odometry", label)] == pytest.approx(1.0, abs=benchmark_report.ODOMETRY_RMS_EXACT), \
            ("the motors' ratio with fine counts", label)
    base = label.replace(benchmark.RETUNED, "")
    if base != label and (scenario, base) in fine_laps:
        assert got / fine_laps[(scenario, base)] == pytest.approx(1.0, abs=benchmark_report.ODOMETRY_RMS_EXACT), \
            ("the retuned ratio with fine counts", scenario, label)


# -- runs: Q4 with the run's own fractions --------------------------------------------------------------------

FRACTION_RUNS = [(s, c) for s, cs in benchmark_report.ODOMETRY_RMS_FRACTIONS_CHECKED.items() for c in cs]


@pytest.mark.parametrize("scenario,label", FRACTION_RUNS)
def test_q4_with_the_runs_fractions(fmu_dir, committed, scenario, label):
    """A lap of path I as the benchmark runs it: Q4 with the run's own mean count fractions at the samples gives its
    RMS error after 20 s within ODOMETRY_RMS_FRACTIONS (the committed value is the run's)."""
    r = _run(fmu_dir, label, scenario, _scale())
    got = _rms(r, SETTLE)
    case = next(c for c in committed["cases"] if c["scenario"] == scenario and c["controller"] == label
                and c["path"] == "I")
    assert got == pytest.approx(case["metrics"]["settled_rms_error_m"], rel=1e-6), ("the benchmark's run", label)
    f_L, f_R = _fractions(r)
    predicted = orms.count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale(), f_L, f_R)
    assert got == pytest.approx(predicted, rel=benchmark_report.ODOMETRY_RMS_FRACTIONS), \
        (scenario, label, got, predicted, f_L, f_R)
    if (scenario, label) == ("odometry", "IntegralController"):
        # its fractions are far from uniform: the uniform prediction is off by more than the run's own
        uniform = orms.count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale())
        assert abs(got / uniform - 1) > 0.1 > abs(got / predicted - 1), (got, uniform, predicted, f_L, f_R)


@pytest.mark.parametrize("scenario", [s for s, cs in benchmark_report.ODOMETRY_RMS_FINE_OFF.items()
                                      if "PIDController" + benchmark.RETUNED not in cs])
def test_q4_misses_pid_retuned_where_fine_counts_give_the_lead(fmu_dir, committed, scenario):
    """PID (retuned), its commands clipped on most steps: where fine counts give it the lead, the Rover 5's counts move
    its error by more than Q4 with its own fractions gives (its RMS is below Q4's by more than
    ODOMETRY_RMS_FRACTIONS; slow: a lap)."""
    label = "PIDController" + benchmark.RETUNED
    r = _run(fmu_dir, label, scenario, _scale())
    got = _rms(r, SETTLE)
    f_L, f_R = _fractions(r)
    predicted = orms.count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale(), f_L, f_R)
    assert got < predicted * (1.0 - benchmark_report.ODOMETRY_RMS_FRACTIONS), (scenario, got, predicted, f_L, f_R)


# -- the committed report ---------------------------------------------------------------------------------------

def test_committed_facts_and_sentences(committed):
    """The committed facts are the mechanism's for the benchmark's paths, and each scenario's paragraph states them
    and the measured worst paths, the agreement as benchmark_report._odometry_rms computes it."""
    facts = committed["mechanisms"]["odometry_rms"]
    for path, f in facts["paths"].items():
        traj = Trajectory(path, _scale(path))
        stop = committed["path_facts"][path]["period_s"]
        assert f["uniform_rms_m"] == pytest.approx(
            orms.count_error_rms(traj, None, T_S, H, COUNT, B, SETTLE, stop), rel=1e-9), path
    assert facts["paths"]["I"]["uniform_rms_m"] == pytest.approx(1.0385e-3, rel=1e-3), "path I: 1.04 mm"
    text = (COMMITTED / "BENCHMARK.md").read_text()
    for scenario in benchmark_report.ODOMETRY_RMS_SCENARIOS:
        o = benchmark_report.rover5_findings(committed, scenario)["odometry_rms"]
        section = text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]
        assert f"the worst path's {o['predicted_m']:.2e} m;" in section, scenario
        assert o["predicted_m"] == facts["paths"]["I"]["uniform_rms_m"], "path I is the worst predicted"
        for row in o["rows"]:
            measured = max(c["metrics"]["settled_rms_error_m"] for c in committed["cases"]
                           if c["scenario"] == scenario and c["controller"] == row["controller"])
            assert row["measured_m"] == measured
            assert row["agree"] == (abs(measured / o["predicted_m"] - 1) <= benchmark_report.ODOMETRY_RMS_AGREE)
        # every controller but PID (retuned), whose commands are clipped on most of path I's steps, agrees
        assert [r["controller"] for r in o["disagreeing"]] == ["PIDController" + benchmark.RETUNED], scenario
        assert "not for PID (retuned) (off by" in section, scenario
        assert f"the measured {o['ratios_least']:.3g}× to" in section, scenario


# -- the commands at the limit: eqs. (Q5)-(Q7) ---------------------------------------------------------------------

PID_RETUNED = "PIDController" + benchmark.RETUNED
KANAYAMA_RETUNED = "KanayamaController" + benchmark.RETUNED


def _gains(label):
    base, params = retuned(label)
    return {**GAINS[base], **params}


def _wheels_on_path_I(label):
    """[(ramp S m/s^2, need m/s)] of both wheels on path I (the held pose's ramp, held_pose_ramp)."""
    base = label.replace(benchmark.RETUNED, "")
    v, omega = Trajectory("I", _scale()).body_velocity(0.0)
    ramps = held_pose.held_pose_ramp(benchmark.MECHANISM_LAWS[base][0], _gains(label), v, omega, WHEEL_BASE)
    return list(zip(ramps, (v - 0.5 * WHEEL_BASE * omega, v + 0.5 * WHEEL_BASE * omega)))


def test_q5_is_the_held_pose_share_without_the_motors_and_balances_with_them():
    """Without the motors Q5 is held_pose's share (exactly, with and without the dither); on the motors the centre it
    gives balances E[min(c - n, H_e)] = 0 over a uniform band (a sample of 200000 levels: within 1e-3 of the band),
    the share beyond v_max is f_c there within 0.005, and the battery's headroom makes the share larger."""
    plant = dynamics.DEFAULTS
    for slope, need in _wheels_on_path_I(PID_RETUNED):
        assert orms.command_limit_share(slope, T_S, need, V_MAX) == pytest.approx(
            held_pose.held_pose_limit_share(slope, T_S, V_MAX - need), rel=1e-12), (slope, need)
        assert orms.command_limit_levels(slope, H, T_S, need, V_MAX) == held_pose.held_pose_limit_levels(
            slope, H, T_S, V_MAX - need), (slope, need)
        half, headroom = 0.5 * slope * T_S, orms.limit_headroom(need, V_MAX, plant)
        assert headroom < V_MAX - need, "the battery binds before v_max on path I"
        raised = orms.centre_raise(slope, T_S, need, V_MAX, plant)
        band = raised + half * (2.0 * (np.arange(200000) + 0.5) / 200000 - 1.0)
        assert abs(float(np.mean(np.minimum(band, headroom)))) < 1e-3 * half, (slope, need)
        share = orms.command_limit_share(slope, T_S, need, V_MAX, plant)
        assert float(np.mean(band > V_MAX - need)) == pytest.approx(share, abs=0.005), (slope, need)
        assert share > orms.command_limit_share(slope, T_S, need, V_MAX) + 0.04, (slope, need)


def test_q6_and_q7_reduce_to_q1_without_the_limits():
    """With nothing at the limit Q6 and Q7 are Q1's lead: a share of 0, Kanayama's published gains on path I (A < H);
    Q6 is the mean age of the hold's first (1 - f) T_s: e + v h i summed over those steps is zero at e = -L_c."""
    v, omega = Trajectory("I", _scale()).body_velocity(0.0)
    assert orms.clipped_lead(v, T_S, H, 0.0) == orms.lead_error(v, T_S, H)
    assert orms.limited_lead("kanayama", GAINS["KanayamaController"], v, omega, WHEEL_BASE, V_MAX, T_S, H,
                             dynamics.DEFAULTS) == pytest.approx(orms.lead_error(v, T_S, H), rel=1e-12)
    for kept in range(1, 11):
        lead = orms.clipped_lead(v, T_S, H, 1.0 - kept / 10)
        assert sum(-lead + v * H * i for i in range(kept)) == pytest.approx(0.0, abs=1e-15), kept
    with pytest.raises(ValueError, match="sliding_mode"):
        orms.limited_lead("sliding_mode", GAINS["SlidingModeController"], v, omega, WHEEL_BASE, V_MAX, T_S, H)


def _levels_lead(label, plant):
    """Q6 without the dither (fine counts: the hold's levels, command_limit_levels) on path I."""
    v = Trajectory("I", _scale()).body_velocity(0.0)[0]
    share = max(orms.command_limit_levels(s, H, T_S, n, V_MAX, plant) for s, n in _wheels_on_path_I(label)
                if s > 0 and n > 0)
    return orms.clipped_lead(v, T_S, H, share), share


def _pid_retuned_fine(fmu_dir, sets):
    """PID (retuned) on the motors with counts FINE_COUNTS times finer for 10 s on path I, the controller's parameters
    ``sets`` changed: (RMS error over 5..10 s, share of those steps with the outer (left) command at its limit)."""
    _, _, config = rover5_config(fmu_dir, PID_RETUNED, "dynamic-odometry", "I", 10.0, H)
    config.sensor.update(FINE)
    config.sets.update(sets)
    result, _, meta = run_case(prepare(config))
    assert result.status == "complete", (sets, result.reason)
    assert all(meta["parameters"]["controller"][k.split(".", 1)[1]] == v for k, v in sets.items()), sets
    r = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    window = r["time"] >= 5.0 - 1e-9
    limit = meta["parameters"]["controller"]["v_max"]
    at_limit = np.abs(r["v_L_cmd"][window]) >= limit - 1e-9
    return _rms(r, 5.0), float(np.mean(at_limit))


def test_pid_retuned_leads_by_the_fresher_part_of_the_hold_on_the_motors(fmu_dir):
    """The cause of PID (retuned)'s small error on the motors, with the counts made fine (10 s each): its outer command
    is beyond v_max on the last half of each hold (Q5 on the levels: the driver at the battery; measured within
    HELD_POSE_AGREE), and its error is Q6's lead, the mean age of the first half, within ODOMETRY_RMS_EXACT; with
    the controller's limit raised to twice v_max (the battery still limits the voltage) no command is clipped, its
    integrators step at every step, and its error is Q1's lead within ODOMETRY_RMS_EXACT: 2.25 times as large."""
    lead_c, share = _levels_lead(PID_RETUNED, dynamics.DEFAULTS)
    got, at_limit = _pid_retuned_fine(fmu_dir, {})
    assert at_limit == pytest.approx(share, abs=benchmark_report.HELD_POSE_AGREE), (at_limit, share)
    assert got == pytest.approx(lead_c, rel=benchmark_report.ODOMETRY_RMS_EXACT), ("Q6 on the motors", got, lead_c)
    raised, at_limit_raised = _pid_retuned_fine(fmu_dir, {"controller.v_max": 2 * V_MAX})
    lead = orms.lead_error(Trajectory("I", _scale()).body_velocity(0.0)[0], T_S, H)
    assert at_limit_raised == 0.0
    assert raised == pytest.approx(lead, rel=benchmark_report.ODOMETRY_RMS_EXACT), ("the limit raised", raised, lead)
    assert raised / got > 2.0, (raised, got)


LIMITED_RUNS = [(s, c) for s, cs in benchmark_report.ODOMETRY_RMS_FRACTIONS_LIMITED.items() for c in cs]


@pytest.mark.parametrize("scenario,label", LIMITED_RUNS)
def test_q4_with_the_runs_fractions_and_the_limited_lead(fmu_dir, committed, scenario, label):
    """A lap of path I as the benchmark runs it (slow): Q4 with the run's own mean fractions and the lead the commands'
    limits leave (Q5-Q7) gives its RMS error after 20 s within ODOMETRY_RMS_FRACTIONS, where Q4 with Q1's lead is
    off by more than that."""
    r = _run(fmu_dir, label, scenario, _scale())
    got = _rms(r, SETTLE)
    case = next(c for c in committed["cases"] if c["scenario"] == scenario and c["controller"] == label
                and c["path"] == "I")
    assert got == pytest.approx(case["metrics"]["settled_rms_error_m"], rel=1e-6), ("the benchmark's run", label)
    f_L, f_R = _fractions(r)
    base = label.replace(benchmark.RETUNED, "")
    law = benchmark.MECHANISM_LAWS[base][0]
    plant = dynamics.DEFAULTS if scenario == "dynamic-odometry" else None
    predicted = orms.limited_count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale(), law, _gains(label),
                                             WHEEL_BASE, V_MAX, plant, f_L, f_R)
    plain = orms.count_error_rms("I", _scale(), T_S, H, COUNT, B, SETTLE, _scale(), f_L, f_R)
    assert got == pytest.approx(predicted, rel=benchmark_report.ODOMETRY_RMS_FRACTIONS), \
        (scenario, label, got, predicted, f_L, f_R)
    assert abs(got / plain - 1) > benchmark_report.ODOMETRY_RMS_FRACTIONS, (scenario, label, got, plain)


def test_committed_limited_facts_and_sentences(committed):
    """The committed Q5-Q6 facts are the module's for PID (retuned) on path I (both scenarios), the predicted share
    beyond the limit on path I is the measured share at the limit within HELD_POSE_AGREE, the worst path's prediction
    agrees with the measured within ODOMETRY_RMS_AGREE, and each section says so with the numbers."""
    facts = committed["mechanisms"]["odometry_rms"]["limited"]
    for scenario in benchmark_report.ODOMETRY_RMS_SCENARIOS:
        plant = dynamics.DEFAULTS if scenario == "dynamic-odometry" else None
        lim = facts[scenario][PID_RETUNED]
        assert lim["paths"]["I"] == pytest.approx(orms.limited_count_error_rms(
            "I", _scale(), T_S, H, COUNT, B, SETTLE, _scale(), "pid", _gains(PID_RETUNED), WHEEL_BASE, V_MAX, plant),
            rel=1e-9), scenario
        o = benchmark_report.rover5_findings(committed, scenario)["odometry_rms"]
        (row,) = [r for r in o["rows"] if r["controller"] == PID_RETUNED]
        l = row["limited"]
        assert l["share"] == pytest.approx(l["measured_share"], abs=benchmark_report.HELD_POSE_AGREE), (scenario, l)
        assert l["agree"], (scenario, l)
        text = section(scenario)
        assert f"with Q4 that gives {l['predicted_m']:.2e} m on its worst path against the measured " \
               f"{l['measured_m']:.2e} m, within" in text, scenario
        assert "which rises because the driver's voltage reaches the battery" in text \
            if plant else "which rises because" not in text, scenario
    # the published Kanayama has nothing at the limit on the motors: Q7 is Q1 there
    for path, value in facts["dynamic-odometry"]["KanayamaController"]["paths"].items():
        assert value == pytest.approx(committed["mechanisms"]["odometry_rms"]["paths"][path]["uniform_rms_m"],
                                      rel=1e-9), path
