"""Pose noise on the reflected paths II and III and without the sliding mode's surface integrals
(rover_cosim.mechanisms.noise_paths), and the path-I ratios of rover_cosim.mechanisms.noise_laws over seeds:
predictions and symmetries against the laws run as the master steps the FMUs (each loop checked against the
committed FMU run it reproduces), and the committed report's sentences against the committed numbers.

The noise scenario: sigma 2 mm in x and y, 0.01 rad in theta, a new sample every 1 ms step, seed 1.  The loops
below are plain Python over the FMUs' own modules (rover_models): the FMUs have no parameter that reflects their
noise or removes only the sliding surfaces' integrals; each loop reproduces a committed FMU run to 1e-9.
"""
import math

import numpy as np
import pytest

from rover_cosim import benchmark_report as br
from rover_cosim.mechanisms import noise_laws as nl
from rover_cosim.mechanisms import noise_paths as npth
from rover_models import control_law, kanayama, kinematics, pid, sensor, sliding_mode as sm
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale, reference_start

from mechanism_support import LAWS, metrics_of, section, committed   # noqa: F401 (fixtures)

SIGMAS = {"x": 0.002, "y": 0.002, "theta": 0.01}
H, SETTLE = 0.001, 20.0
#: Each channel's own samples: channel <- (the channel whose samples it sees, sign).
OWN_NOISE = {c: (c, 1.0) for c in SIGMAS}
SM_GAINS = (sm.LAMBDA_X, sm.K_X, sm.PHI_X, sm.K_Y, sm.LAMBDA_THETA, sm.K_THETA, sm.PHI_THETA)


def _section(scenario="noise"):
    return section(scenario)


def _lap(controller, path, seed=1, noise=OWN_NOISE, v_max=V_MAX, integrals=True, stop=None):
    """The noise scenario's lap of ``controller`` as the master steps the FMUs (Gauss-Seidel: the sensor's sample
    k + 1, the controller's step, the exact plant on the commands it output), in plain Python.  ``noise`` maps each
    channel to the channel of ``seed`` whose samples it sees and a sign; ``v_max`` is the controller's and the
    plant's limit; ``integrals=False`` runs the sliding mode with s = sigma; ``stop`` ends it early, s.  Returns (t, |p - p_d|, e_x, e_y) at
    every step, (e_x, e_y) the robot-frame error (``rover_models.kanayama.error_posture``)."""
    trajectory = Trajectory(path, auto_time_scale(path, WHEEL_BASE, V_MAX))
    start = reference_start(trajectory, WHEEL_BASE)
    x, y, theta = start["x0"], start["y0"], start["theta0"]
    z4, z5 = kinematics.saturate(start["v_R0"], v_max), kinematics.saturate(start["v_L0"], v_max)
    xi_x = xi_y = 0.0
    state = None
    keys = [(sensor.CHANNELS[noise[c][0]], noise[c][1], SIGMAS[c]) for c in ("x", "y", "theta")]
    steps = round((trajectory.period if stop is None else stop) / H)
    out = np.zeros((4, steps + 1))
    out[0] = np.arange(steps + 1) * H
    for k in range(steps):
        ref = trajectory.evaluate(k * H)
        seen = [sensor.measure(v, sign * sensor.offset(seed, channel, k + 1, 0.0, sigma))
                for v, (channel, sign, sigma) in zip((x, y, theta), keys)]
        if controller == "IntegralController":
            u1, u2, _, _ = control_law.controller_rates(z4, z5, *seen, *ref, control_law.GUIDANCE_TRACKING,
                                                        control_law.LAW_CORRECTED, 100.0, 0.7, 0.1, 0.01, 1.0,
                                                        WHEEL_BASE, v_max)
            z4, z5 = control_law.integrator_step(z4, z5, u1, u2, H, v_max)
            v_L, v_R = z5, z4
        elif controller == "KanayamaController":
            v_L, v_R = kanayama.wheel_commands(*seen, *ref, kanayama.K_X, kanayama.K_Y, kanayama.K_THETA,
                                               WHEEL_BASE, v_max)[:2]
        elif controller == "PIDController":
            v_L, v_R, xi_x, xi_y = pid.controller_step(*seen, *ref, xi_x, xi_y, H, pid.KP_X, pid.KI_X, pid.KP_Y,
                                                       pid.KI_Y, pid.KD_Y, WHEEL_BASE, v_max)
        elif integrals:
            v_L, v_R, state = sm.controller_step(*seen, *ref, state, H, *SM_GAINS, WHEEL_BASE, v_max)
        else:
            _, v_r, omega_r, e_x, e_y, e_theta, sigma_theta = sm.errors(*seen, *ref, sm.K_Y)
            v, omega = sm.body_command(e_x, e_y, e_theta, e_x, sigma_theta, v_r, omega_r, *SM_GAINS)
            v_L, v_R = (kinematics.saturate(u, v_max) for u in kinematics.wheel_speeds(v, omega, WHEEL_BASE))
        x, y, theta = kinematics.arc_step(x, y, theta, *kinematics.body_velocity(v_L, v_R, WHEEL_BASE), H)
        x_d, y_d, xdot_d, ydot_d = trajectory.evaluate((k + 1) * H)[:4]
        out[1:, k + 1] = (math.hypot(x - x_d, y - y_d),
                          *kanayama.error_posture(x, y, theta, x_d, y_d, math.atan2(ydot_d, xdot_d))[:2])
    return out


def _settled_rms(lap):
    return math.sqrt(np.mean(lap[1][lap[0] >= SETTLE - 1e-9] ** 2))


REFLECTED = {c: npth.REFLECTED_NOISE[c] for c in SIGMAS}


# -- paths II and III ---------------------------------------------------------------------------------------------


def test_path_III_is_path_II_reflected_and_the_noise_is_symmetric(committed):
    trajectories = {p: Trajectory(p, auto_time_scale(p, WHEEL_BASE, V_MAX)) for p in ("I", "II", "III")}
    assert npth.reflection_deviation(trajectories["II"], trajectories["III"]) < 1e-12
    assert npth.reflection_deviation(trajectories["III"], trajectories["II"]) < 1e-12
    assert npth.reflection_deviation(trajectories["I"], trajectories["II"]) > 1.0
    assert npth.reflect_pose(1.0, 2.0, 0.25) == (2.0, 1.0, 0.5 * math.pi - 0.25)
    assert npth.reflection_symmetric_noise({"sigma_x": 0.002, "sigma_y": 0.002, "sigma_theta": 0.01})
    assert not npth.reflection_symmetric_noise({"sigma_x": 0.002, "sigma_y": 0.001})
    assert not npth.reflection_symmetric_noise({"sigma_x": 0.002, "sigma_y": 0.002, "bias_theta": 0.01})
    facts = committed["mechanisms"]["noise_paths"]
    assert facts["symmetric_noise"] and [q["paths"] for q in facts["reflected"]] == [["II", "III"]], facts


def test_a_lap_of_path_III_with_path_IIs_noise_reflected_is_path_IIs_lap(committed):
    """The integral controller on path III, seeing seed 1's y samples as x, its x samples as y and its theta samples
    negated, ends the lap with the committed path-II run's final error and settled RMS error (to 1e-9): the two
    paths differ in the noise's realisation alone."""
    lap = _lap("IntegralController", "III", noise=REFLECTED)
    m = metrics_of(committed, "noise", "IntegralController", "II")
    assert lap[1][-1] == pytest.approx(m["final_error_m"], rel=1e-9)
    assert _settled_rms(lap) == pytest.approx(m["settled_rms_error_m"], rel=1e-9)
    assert m["tube_time_s"] is not None and metrics_of(committed, "noise", "IntegralController", "III")[
        "tube_time_s"] is None, "the committed runs: path II ends in the tube, path III does not"


def test_over_seeds_each_reflected_path_ends_on_both_sides_of_the_tube(committed):
    """Seeds 1 and REFLECTION_SEEDS on paths II and III (seed 1 is the committed runs, to 1e-9): each path's lap ends
    inside the 1 cm tube for some seeds and outside it for others, and seed 1's differences between the paths (final
    and settled RMS errors) are within 2 sqrt(2) standard deviations of a run's from seed to seed."""
    runs = {}
    for seed in (1,) + br.REFLECTION_SEEDS:
        for path in ("II", "III"):
            lap = _lap("IntegralController", path, seed=seed)
            runs[path, seed] = (lap[1][-1], _settled_rms(lap))
    for path in ("II", "III"):
        m = metrics_of(committed, "noise", "IntegralController", path)
        assert runs[path, 1] == pytest.approx((m["final_error_m"], m["settled_rms_error_m"]), rel=1e-9), path
        finals = [runs[path, s][0] for s in (1,) + br.REFLECTION_SEEDS]
        assert min(finals) < 0.01 < max(finals), (path, finals)
    for j, what in enumerate(("final", "settled RMS")):
        spread = np.std([r[j] for r in runs.values()], ddof=1)
        assert abs(runs["II", 1][j] - runs["III", 1][j]) < 2 * math.sqrt(2) * spread, (what, runs)


# -- the sliding mode without its surfaces' integrals ---------------------------------------------------------------


def test_without_the_surfaces_integrals_the_clip_leaves_the_predicted_mean_error(committed):
    """Path I, seed 1.  The loop with the surfaces (s = sigma + lambda I) reproduces the committed FMU run; with s =
    sigma the settled RMS error is the prediction (noise_paths.without_surface_integrals) within
    SLIDING_FREE_AGREE, more than twice the law's own, and the errors' mean is the predicted mean error within
    SLIDING_FREE_AGREE; with the limit out of reach (v_max = RAISED_V_MAX) the error is the linear loop's within
    AGREE and no larger than the law's own with its integrals: the integrals are what keep the clip from costing it."""
    facts = committed["mechanisms"]["noise_paths"]["sliding_without_integrals"]
    assert facts["path"] == "I"
    own = metrics_of(committed, "noise", "SlidingModeController", "I")["settled_rms_error_m"]
    assert _settled_rms(_lap("SlidingModeController", "I")) == pytest.approx(own, rel=1e-9), "the FMU run"
    free = _lap("SlidingModeController", "I", integrals=False)
    rms = _settled_rms(free)
    assert rms == pytest.approx(facts["clipped"]["rms_m"], rel=br.SLIDING_FREE_AGREE)          # seen 5 %
    assert rms > 2.0 * own
    late = free[0] >= SETTLE - 1e-9
    mean = math.hypot(free[2][late].mean(), free[3][late].mean())
    assert mean == pytest.approx(facts["clipped"]["offset_rms_m"], rel=br.SLIDING_FREE_AGREE)  # seen 5 %
    unclipped = _settled_rms(_lap("SlidingModeController", "I", integrals=False, v_max=br.RAISED_V_MAX))
    assert unclipped == pytest.approx(facts["unclipped"]["rms_m"], rel=br.AGREE)              # seen 1 %
    assert unclipped < own


# -- the ratios of path I to path II over seeds ---------------------------------------------------------------------


def test_over_seeds_path_Is_error_over_path_IIs_is_the_predicted_ratio(committed):
    """Seeds 1 to NOISE_SEEDS (the page: "over NOISE_SEEDS seeds"): each law's settled RMS error over the seeds
    (root of the mean square) on path I and on path II, and their ratio, against the predictions (rover_cosim.mechanisms.noise_laws): within
    SEED_RATIO_AGREE for the laws in SEED_RATIO_AGREEING; for the others the measured ratio is larger than the
    predicted by SEED_RATIO_GAP, path II's error below its prediction (the model's gap)."""
    facts = committed["mechanisms"]["noise_laws"]
    found = {}
    for controller in br.NOISE_LAWS:
        rms = {}
        for path in ("I", "II"):
            runs = [_settled_rms(_lap(controller, path, seed=s)) for s in range(1, br.NOISE_SEEDS + 1)]
            m = metrics_of(committed, "noise", controller, path)
            assert runs[0] == pytest.approx(m["settled_rms_error_m"], rel=1e-9), (controller, path, "the FMU run")
            rms[path] = math.sqrt(np.mean(np.square(runs)))
        predicted = facts[controller]["I"]["rms_m"] / facts[controller]["II"]["rms_m"]
        found[controller] = (rms["I"] / rms["II"]) / predicted - 1.0
        if controller in br.SEED_RATIO_AGREEING:
            assert abs(found[controller]) < br.SEED_RATIO_AGREE, found
            assert rms["II"] == pytest.approx(facts[controller]["II"]["rms_m"], rel=br.SEED_RATIO_AGREE), controller
        else:
            low, high = br.SEED_RATIO_GAP
            assert low < found[controller] < high, found
            assert rms["II"] < facts[controller]["II"]["rms_m"], controller
        assert rms["I"] == pytest.approx(facts[controller]["I"]["rms_m"], rel=br.AGREE), controller
        if controller == "PIDController":
            # the cause: counted once per wheel, the increments dropped while both wheels are beyond the limit make
            # the model's path-II error (the page's before B1: 3.30e-4 m) at least 10 % above the seeds' (2.84e-4 m)
            law, gains = LAWS[controller]
            twice = nl.noise_prediction("II", auto_time_scale("II", WHEEL_BASE, V_MAX), law, gains, SIGMAS["x"],
                                        SIGMAS["theta"], H, WHEEL_BASE, V_MAX, SETTLE, both_once=False)
            assert twice["rms_m"] > 1.1 * rms["II"], (controller, twice["rms_m"], rms["II"])


# -- the committed report -------------------------------------------------------------------------------------------


def test_the_committed_noise_paragraph_states_the_reflection_and_the_integral_free_sliding_mode(committed):
    text = _section()
    ii, iii = (metrics_of(committed, "noise", "IntegralController", p) for p in ("II", "III"))
    assert "path III is path II reflected in the line y = x" in text
    assert "a lap of path III that sees path II's noise reflected" in text
    assert f"differ by {100 * (ii['settled_rms_error_m'] / iii['settled_rms_error_m'] - 1):.2g} %" in text
    assert f"the final errors by {iii['final_error_m'] / ii['final_error_m']:.3g}×" in text
    assert "That is a near tie" not in text
    free = committed["mechanisms"]["noise_paths"]["sliding_without_integrals"]
    own = committed["mechanisms"]["noise_laws"]["SlidingModeController"]["I"]["rms_m"]
    assert (f"a mean error of {free['clipped']['offset_rms_m']:.2e} m and a settled RMS error of "
            f"{free['clipped']['rms_m']:.2e} m on path I, {free['clipped']['rms_m'] / own:.3g}× its own") in text
    assert free["clipped"]["offset_rms_m"] > 2 * committed["mechanisms"]["noise_laws"]["SlidingModeController"]["I"][
        "noise_rms_m"]
    assert free["unclipped"]["offset_rms_m"] == 0.0
    assert "(tests/test_mechanisms_noise23.py)" in text


# -- the PID's increments dropped while both wheels are beyond the limit (B1) ----------------------------------------


def test_both_upper_mean_is_the_sampled_expectation():
    """E[X ; X > 0, U_L > c, U_R > c] (rover_cosim.mechanisms.noise_laws.both_upper_mean) against 1e6 samples of a
    seeded normal (X, U_L, U_R), within 3 sampling standard deviations; with given X the wheels exactly opposite
    (rho = -1 given X, the state's covariance 0) too."""
    rng = np.random.default_rng(18)
    for mu, sd, corr in [((0.3e-3, 0.255, 0.26), (2e-3, 0.025, 0.025), [[1, 0.8, 0.8], [0.8, 1, 0.3], [0.8, 0.3, 1]]),
                         ((0.0, 0.25, 0.25), (2e-3, 0.025, 0.025), [[1, 0.8, 0.8], [0.8, 1, 0.28], [0.8, 0.28, 1]]),
                         ((-0.5e-3, 0.26, 0.24), (2e-3, 0.02, 0.03), [[1, 0.5, -0.2], [0.5, 1, 0.1], [-0.2, 0.1, 1]])]:
        corr = np.array(corr, dtype=float)
        cov = corr * np.outer(sd, sd)
        x = rng.multivariate_normal(mu, cov, size=1_000_000)
        hit = x[:, 0] * ((x[:, 0] > 0) & (x[:, 1] > V_MAX) & (x[:, 2] > V_MAX))
        got = nl.both_upper_mean(mu[0], sd[0], np.array(mu[1:]), np.array(sd[1:]), V_MAX, corr)
        assert got == pytest.approx(hit.mean(), abs=3 * hit.std() / math.sqrt(len(hit))), (mu, corr.tolist())
        assert got > 0.0, (mu, corr.tolist())


def test_on_path_IIs_first_burst_the_pid_drops_increments_with_both_wheels_beyond_the_limit(monkeypatch):
    """Path II, seed 1, the first 30 s (its first burst at the limit, about 16 s to 28 s): of the xi_x increments the
    PID's conditional integration drops (rover_models.pid.clamped_increments: a step d > 0 while a wheel command is
    beyond v_max), at least 10 % by their sum were dropped with both wheels beyond it at once, which a sum over the
    wheels counts twice (B1); and the two wheels' commands are beyond it on similar shares of the steps (within 2x):
    the path is fast there, not tightly curved."""
    dropped = {"both": 0.0, "one": 0.0}
    beyond = np.zeros(2)
    original = pid.clamped_increments

    def counting(increments, gains, u_L, u_R, v_max):
        d = increments[0]
        beyond[:] += (u_L > v_max, u_R > v_max)
        if d > 0.0 and (u_L > v_max or u_R > v_max):
            dropped["both" if u_L > v_max and u_R > v_max else "one"] += d
        return original(increments, gains, u_L, u_R, v_max)

    monkeypatch.setattr(pid, "clamped_increments", counting)
    _lap("PIDController", "II", stop=30.0)
    share = dropped["both"] / (dropped["both"] + dropped["one"])
    assert share > 0.10, (dropped, share)
    assert 0.5 < beyond[0] / beyond[1] < 2.0, beyond.tolist()
