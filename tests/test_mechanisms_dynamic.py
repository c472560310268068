"""The dynamic scenario's mechanisms (rover_cosim.mechanisms.motors): the holds as a disturbance, against runs.

* three laws, retuned, cut their error on the motors by what the laws' continuous error equations with the
  tracks' T_m and the holds (M1, M2) predict: checked at another alpha, on runs made here;
* the integral controller's error does not move with omega_n but with k_p (M3): runs at omega_n = 20 and 100,
  and with k_p doubled;
* without the friction only the tracks' lag is left: the worst path's RMS error after 20 s of the dynamic
  scenario falls by the predicted factor (runs of all three paths: under -m slow);
* the committed report's sentences against the committed facts;
* the sampled odometry's omega_n (45 deg with T_s/2 of delay in L(s)) from its own phase equation.

``python tests/test_mechanisms_dynamic.py`` prints the predicted and measured figures.
"""
import cmath
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, rover5
from rover_cosim.mechanisms.motors import motor_error
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics, kanayama, odometry
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, committed   # noqa: F401 (fixtures)

REPO = Path(__file__).resolve().parents[1]
P = dynamics.DEFAULTS
INTEGRAL = {"omega_n": 100.0, "zeta": 0.7, "tau": 0.1, "k_p": 1.0, "b": P["b"]}
KANAYAMA = {"K_x": kanayama.K_X, "K_y": kanayama.K_Y, "K_theta": kanayama.K_THETA}
#: The first 20 s of path II hold the left track twice (5.3 and 7.9 s): the runs and the equations over them.
WINDOW = 20.0


def _run(fmu_dir, controller, sets, path="II", stop=WINDOW):
    """The scenario dynamic (RoverPlantDynamic, true pose), ``controller`` with ``sets`` over it: the run's metrics,
    and its RMS error over [0, stop] from the rows (1 ms)."""
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path=path, plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{controller}.fmu", stop_time=stop,
        output_interval=0.001, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    config = dataclasses.replace(config, sets={**config.sets, **sets})
    r, m, _ = run_case(prepare(config))
    e = np.hypot(np.asarray(r["x"]) - np.asarray(r["x_d"]), np.asarray(r["y"]) - np.asarray(r["y_d"]))
    return m.as_dict(), float(np.sqrt(np.mean(e ** 2)))


def _model(law, gains, path="II", stop=WINDOW, **kw):
    """(M2)'s RMS error over [0, stop], as :func:`_run` measures it."""
    return motor_error(path, auto_time_scale(path, P["b"], P["v_max"]), law, gains, P, 0.0, stop_time=stop, **kw)[0]


def _scaled(gains, alpha):
    """Kanayama's gains with every pole times alpha (rover_cosim.rover5.retuned_gains' rule)."""
    return {"K_x": gains["K_x"] * alpha, "K_y": gains["K_y"] * alpha ** 2, "K_theta": gains["K_theta"] * alpha}


def test_the_holds_predict_what_faster_gains_do_at_another_alpha(fmu_dir):
    """Kanayama with every pole twice as fast (alpha = 2, not the retuned 4.07): over the first 20 s of path II the
    run's RMS error falls by the factor (M2) predicts, within MOTOR_SPEEDUP_AGREE (seen: 0.521 against 0.515); the
    error itself within 15 % (seen: 5.31e-4 m against 4.84e-4 m, 9 %)."""
    alpha = 2.0
    _, published = _run(fmu_dir, "KanayamaController", {})
    _, faster = _run(fmu_dir, "KanayamaController", {f"controller.{k}": v for k, v in _scaled(KANAYAMA, 2.0).items()})
    p_published, p_faster = _model("kanayama", KANAYAMA), _model("kanayama", _scaled(KANAYAMA, alpha))
    assert faster / published == pytest.approx(p_faster / p_published, rel=benchmark_report.MOTOR_SPEEDUP_AGREE), \
        ("Kanayama, alpha = 2", faster / published, p_faster / p_published)
    assert published == pytest.approx(p_published, rel=0.15), ("Kanayama: the error itself", published, p_published)


def test_the_integral_controllers_error_moves_with_k_p_not_with_omega_n(fmu_dir):
    """(M3): over the first 20 s of path II the integral controller's RMS error is the same within 1 % at
    omega_n = 20 and 100 rad/s (seen: 0.4 %), and (M2) predicts that too; with k_p doubled it falls by the factor
    (M2) predicts, within 5 % (benchmark_report.AGREE; seen: 0.699 against 0.681), by far more than 1 %."""
    _, at_100 = _run(fmu_dir, "IntegralController", {})
    _, at_20 = _run(fmu_dir, "IntegralController", {"controller.omega_n": 20.0})
    _, k_p_2 = _run(fmu_dir, "IntegralController", {"controller.k_p": 2.0})
    assert at_20 == pytest.approx(at_100, rel=0.01), ("omega_n = 20 against 100", at_20, at_100)
    base = _model("integral", INTEGRAL)
    assert _model("integral", {**INTEGRAL, "omega_n": 20.0}) == pytest.approx(base, rel=0.01), "(M2): omega_n"
    predicted = _model("integral", {**INTEGRAL, "k_p": 2.0}) / base
    assert k_p_2 / at_100 == pytest.approx(predicted, rel=benchmark_report.AGREE), \
        ("k_p = 2", k_p_2 / at_100, predicted)
    assert k_p_2 / at_100 < 0.9, "k_p sets it"


def test_without_the_friction_the_worst_paths_error_is_the_predicted_lag_alone(fmu_dir, committed):
    """The sentence of "The Rover 5's motors against the steering loop": the integral controller's worst path's
    RMS error after 20 s in the scenario dynamic, without the friction (tau_s = tau_c = 0, so only the tracks' lag is
    left), is what (M2) predicts (``rover5.dynamic.lag_only.predicted_m``) within benchmark_report.AGREE (seen:
    2.25e-4 m against 2.31e-4 m), and so is its ratio to the committed error with the friction (seen: 0.488 against
    0.503): about half of it, not below a third.  Three whole laps: about 35 s of CPU, under -m slow."""
    worst = max(_run(fmu_dir, "IntegralController", {"plant.tau_s": 0.0, "plant.tau_c": 0.0}, path=p, stop=None)[0]
                ["settled_rms_error_m"] for p in ("I", "II", "III"))
    with_friction = max(c["metrics"]["settled_rms_error_m"] for c in benchmark.cases_for(
        committed, "dynamic", "IntegralController"))
    lag = benchmark_report.rover5_section_facts(committed)["dynamic"]["lag_only"]
    assert worst == pytest.approx(lag["predicted_m"], rel=lag["within"]), (worst, lag)
    assert worst / with_friction == pytest.approx(lag["ratio"], rel=lag["within"]), (worst, with_friction, lag)
    assert worst / with_friction > 1 / 3, "the friction is about half of it, not two thirds"


def _text():
    return (COMMITTED / benchmark.REPORT_NAME).read_text()


def _section(text, heading):
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def test_the_committed_dynamic_paragraph_states_the_predicted_and_measured_ratios(committed):
    """The dynamic paragraph: (M2)'s ratios beside the measured ones, the exponents, agreement claimed only within
    MOTOR_SPEEDUP_AGREE; the facts are the committed predictions (the worst path's, as measured)."""
    u = benchmark_report.rover5_findings(committed, "dynamic")["speedup"]
    facts = committed["mechanisms"]["motor_speedup"]
    text = _section(_text(), "dynamic")
    for row in u["laws"]:
        by_path = facts[row["controller"]]
        predicted = max(f["retuned_m"] for f in by_path.values()) / max(f["published_m"] for f in by_path.values())
        assert row["predicted"] == pytest.approx(predicted, rel=1e-12), row["controller"]
        ratio = [r["ratio"] for r in benchmark_report.rover5_findings(committed, "dynamic")["retuned_ratios"]
                 if r["controller"] == row["controller"]][0]
        assert row["measured"] == ratio and row["agree"] == (abs(ratio / predicted - 1) <= 0.2), row["controller"]
        assert f"{row['predicted_text']}" in text and f"{row['measured_text']}" in text, row["controller"]
        assert row["measured_text"] == f"{ratio:#.3g}×" and row["predicted_text"] == f"{predicted:#.3g}×"
        assert row["k_predicted"] == pytest.approx(-math.log(predicted) / math.log(row["alpha"]), rel=1e-12)
    assert "(M2) predict" in text and "`tests/test_mechanisms_dynamic.py` checks" in text
    if u["disagreeing"]:
        assert "does not explain" in text
    i = u["integral"]
    assert abs(i["predicted"] - 1) < 0.01 and abs(i["measured"] - 1) < 0.01, i
    assert f"k_p = {i['k_p']:g} 1/s" in text and f"predict {i['predicted']:#.3g}× for ω_n = 100 → " in text


def test_the_committed_motors_section_states_the_friction_free_ratio(committed):
    """The motors section's sentence on the friction quotes the error (M2) predicts without it, its ratio to the
    measured error with it, and the tolerance the run test above asserts it with; no "below a third" any more."""
    d = benchmark_report.rover5_section_facts(committed)["dynamic"]
    text = _section(_text(), "The Rover 5's motors against the steering loop")
    assert "falls below a third" not in text
    assert d["lag_only"]["ratio"] == pytest.approx(d["lag_only"]["predicted_m"] / d["published_m"], rel=1e-12)
    assert (f"to be {d['lag_only']['predicted_m']:.2e} m, {d['lag_only']['ratio']:.3g}× the {d['published_m']:.2e} m "
            f"with it" in text and f"measures that error within {100 * benchmark_report.AGREE:.0f} %" in text), d


def test_the_sampled_odometrys_omega_n_keeps_45_degrees_with_half_a_sample_of_delay(committed):
    """The motors section's "27.8 rad/s": with the odometry's sample-and-hold as a delay T_s/2 in L(s), the phase
    margin at that omega_n, computed here from its own equation pi - pi/2 - atan(omega_c / (2 zeta omega_n)) +
    arg T_m(j omega_c) - omega_c T_s/2 at |L(j omega_c)| = 1, is 45 deg (to 1e-6 deg); just above it, less."""
    w_n = committed["rover5"]["rule"]["omega_star_with_odometry_rad_s"]
    delay = odometry.SAMPLE_PERIOD / 2
    assert w_n == pytest.approx(rover5.max_omega_n(P, 45.0, delay=delay), rel=1e-12)

    def margin(omega_n):
        lo, hi = 1.0, 1e4
        for _ in range(200):                      # |L| falls monotonically: bisection on |L| = 1
            mid = math.sqrt(lo * hi)
            s = 1j * mid
            L = omega_n ** 2 * rover5.motor_response(P, mid) * cmath.exp(-s * delay) / (s * (s + 1.4 * omega_n))
            lo, hi = (mid, hi) if abs(L) > 1 else (lo, mid)
        wc = lo
        return math.degrees(math.pi / 2 - math.atan2(wc, 1.4 * omega_n) + cmath.phase(rover5.motor_response(P, wc))
                            - wc * delay)

    assert margin(w_n) == pytest.approx(45.0, abs=1e-6)
    assert margin(1.01 * w_n) < 45.0 < margin(0.99 * w_n)
    assert w_n < committed["rover5"]["rule"]["omega_star_rad_s"]


#: The heading runs with the odometry: path I at twice the benchmark's time scale (the tracks far from v_max), an
#: initial heading error of 10 mrad (the hold's own lag of the heading, |omega_r| (T_s - h)/2 = 0.26 mrad, is
#: measured from the error's settled value), counts 1e6 a revolution (the Rover 5's, 2 mrad of heading a count,
#: would swamp it: this checks the hold's delay, not the counts).
HEADING_DELTA, HEADING_COUNTS = 0.01, 1e6
#: Absolute tolerance on the overshoot (fraction of the initial error); seen: at most 0.016 (T_s/2; the mean age of
#: the pose, (T_s - h)/2, predicts 23.4 % and 32.2 %, within 0.006).
HEADING_TOL = 0.02


def _odometry_heading_overshoot(fmu_dir, omega_n):
    """The integral controller on dynamic-odometry, position loop off (k_p = 0): how far the heading error
    overshoots its settled value, as a fraction of where it starts from it."""
    from rover_models.control_law import wrap

    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic-odometry", RunConfig(
        path="I", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / "IntegralController.fmu",
        offset=(0.0, HEADING_DELTA), stop_time=1.0, output_interval=0.001,
        time_scale=2 * auto_time_scale("I", P["b"], P["v_max"]),
        sets={"controller.k_p": 0.0, "controller.omega_n": omega_n}), fmus=fmus)
    config = dataclasses.replace(config, sets={**config.sets, "sensor.counts_per_rev": HEADING_COUNTS})
    r, _, _ = run_case(prepare(config))
    t = np.asarray(r["time"])
    e = np.array([wrap(a - b) for a, b in zip(r["theta"], r["theta_des"])])
    settled = e[t > 0.8].mean()
    return -(e.min() - settled) / (e[0] - settled)


def test_the_odometrys_hold_costs_the_overshoot_its_delay_predicts(fmu_dir, committed):
    """At the sampled odometry's omega_n (27.8 rad/s) an initial heading error overshoots by what the steering loop
    with T_m and the delay T_s/2 predicts (the committed 24.1 %; seen 23.1 %), within HEADING_TOL; at omega* the
    hold raises it from the motors' 23.9 % to the predicted 33.2 % (seen 31.7 %)."""
    rule, sampled = committed["rover5"]["rule"], committed["mechanisms"]["odometry_steering"]
    delay = rover5.sample_hold_delay(odometry.SAMPLE_PERIOD)
    # the plant's parameters as the cases carry them (to the last digit or so)
    assert sampled["omega_n_rad_s"] == pytest.approx(rule["omega_star_with_odometry_rad_s"], rel=1e-9)
    assert sampled["delay_s"] == delay
    for omega_n, predicted in ((sampled["omega_n_rad_s"], sampled["heading_overshoot"]),
                               (rule["omega_star_rad_s"], rover5.heading_overshoot(P, rule["omega_star_rad_s"],
                                                                                   delay=delay))):
        assert predicted == pytest.approx(rover5.heading_overshoot(P, omega_n, delay=delay), rel=1e-6)
        seen = _odometry_heading_overshoot(fmu_dir, omega_n)
        assert seen == pytest.approx(predicted, abs=HEADING_TOL), (f"omega_n = {omega_n:.4g}", seen, predicted)
    assert seen > rule["heading_overshoot"] + 3 * HEADING_TOL, ("at omega*, the hold's cost", seen)
    text = _section(_text(), "The Rover 5's motors against the steering loop")
    assert (f"in the loop as well it is {sampled['omega_n_rad_s']:.1f} rad/s, where, with the hold, the overshoot is "
            f"{100 * sampled['heading_overshoot']:.1f} %") in text


def test_the_pade_delay_has_the_delays_phase():
    """The delay in the steering loop's polynomials (rover5.characteristic_polynomial) is e^(-s d): the loop gain
    they give has the phase of L(j omega) e^(-j omega d) to 1e-6 rad up to omega d = 1, and omega_n -> 0 delay -> 0
    gives the undelayed overshoot."""
    d = rover5.sample_hold_delay(odometry.SAMPLE_PERIOD)
    num, den = rover5.characteristic_polynomial(P, 27.0, delay=d)
    for w in (1.0, 10.0, 30.0, 100.0):
        s = 1j * w
        L = np.polyval(np.polysub(den, num), s) / np.polyval(num, s)
        assert L == pytest.approx(rover5.steering_loop(P, w, 27.0, delay=d), rel=1e-6), w
    assert rover5.heading_overshoot(P, 100.0, delay=1e-9) == pytest.approx(rover5.heading_overshoot(P, 100.0),
                                                                           abs=1e-6)


if __name__ == "__main__":
    for alpha in (1.0, 2.0, 4.073647540326509):
        print(f"Kanayama alpha = {alpha:.3g}: (M2) RMS over the first {WINDOW:g} s of path II",
              _model("kanayama", _scaled(KANAYAMA, alpha)))
    for gains in (INTEGRAL, {**INTEGRAL, "omega_n": 20.0}, {**INTEGRAL, "k_p": 2.0}):
        print("integral", gains, _model("integral", gains))
