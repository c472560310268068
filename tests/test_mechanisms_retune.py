"""The dynamic scenario's retuned errors and holds (rover_cosim.mechanisms.retune_holds): the holds as the loop makes
them, against runs.

* with the friction gone, the loop's plant equations (H1) are the tracks' speed loop T_m that (M2) of
  rover_cosim.mechanisms.motors uses: the two models give the same error (no FMU);
* the retuned sliding mode and PID over the first 10 s of path II (two reversals of the left track): the runs'
  holds, their lengths and the RMS error are the loop's (H1, H2); the loop frees the track well before R2's time
  at the path's rate; the sliding mode's extra holds come where its command passes back through zero;
* the committed report's sentences against the committed facts.

``python tests/test_mechanisms_retune.py`` prints the predicted figures for the window.
"""
import dataclasses
import math

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, rover5
from rover_cosim.mechanisms.motors import motor_error
from rover_cosim.mechanisms.retune_holds import hold_lap
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, GAINS, committed   # noqa: F401 (fixtures)

P = dynamics.DEFAULTS
PATH = benchmark_report.RETUNE_TEST_PATH
WINDOW = benchmark_report.RETUNE_TEST_WINDOW_S
SCALE = auto_time_scale(PATH, P["b"], P["v_max"])
H = 1e-3
#: A hold's start, and the length of a hold again after a release, in the run against the loop's, s: the command
#: that stops the track again barely passes zero (a few mm/s), so the runs' command, held for h, moves it by steps.
AGAIN_TOL_S = 0.012
#: The track's command when it is released, in the run (at the hold's last step, up to 1 ms early) against the loop's.
RELEASE_TOL = 0.1
RETUNED = {name: {**GAINS[name], **rover5.retuned_gains()["controllers"][name]["parameters"]}
           for name in ("SlidingModeController", "PIDController")}


def _holds_of(rows):
    """[(t_start s, side, duration s)]: the runs' holds as the benchmark counts them, a track's speed output exactly 0
    at consecutive steps (durations in steps times h)."""
    out = []
    t = np.asarray(rows["time"])[1:]
    for side in ("L", "R"):
        held = np.asarray(rows[f"v_{side}"])[1:] == 0.0
        k = 0
        while k < len(held):
            if held[k]:
                j = k
                while j < len(held) and held[j]:
                    j += 1
                out.append((float(t[k]), side, (j - k) * H))
                k = j
            else:
                k += 1
    return sorted(out)


def _run(fmu_dir, controller, gains):
    """The scenario dynamic over the first WINDOW s of PATH with ``gains``: (rows, RMS error over [0, WINDOW])."""
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path=PATH, plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{controller}.fmu", stop_time=WINDOW,
        output_interval=H, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    config = dataclasses.replace(config, sets={**config.sets, **{f"controller.{k}": v for k, v in gains.items()}})
    r, _, _ = run_case(prepare(config))
    e = np.hypot(np.asarray(r["x"]) - np.asarray(r["x_d"]), np.asarray(r["y"]) - np.asarray(r["y_d"]))
    return r, float(np.sqrt(np.mean(e ** 2)))


def _model(controller, gains, **kw):
    law = benchmark.MECHANISM_LAWS[controller][0]
    return hold_lap(PATH, SCALE, law, gains, {**P, **kw}, 0.0, H, WINDOW)


def _rms(out):
    # settle 0: every sample of the window, as _run measures
    return out["settled_rms_error_m"]


def test_without_the_friction_the_loop_is_the_speed_loop_of_m2():
    """tau_s = tau_c = 0: no hold lasts, and the plant's own equations (H1) in the loop give the RMS error over the
    window
    that (M2) gives with the tracks as their closed-loop transfer T_m, to 1e-3 (the same linear system, two
    realisations; seen: 1e-6); for the retuned sliding mode and PID."""
    frictionless = {**P, "tau_s": 0.0, "tau_c": 0.0}
    for name, gains in RETUNED.items():
        law = benchmark.MECHANISM_LAWS[name][0]
        out = hold_lap(PATH, SCALE, law, gains, frictionless, 0.0, H, WINDOW)
        # the track passes through zero at once: no hold lasts
        assert out["holds"] == 0 and all(h[2] == 0.0 for h in out["hold_list"]), (name, out["hold_list"])
        m2 = motor_error(PATH, SCALE, law, gains, P, 0.0, friction=False, stop_time=WINDOW)[0]
        assert out["settled_rms_error_m"] == pytest.approx(m2, rel=1e-3), (name, out["settled_rms_error_m"], m2)


def test_the_runs_holds_and_errors_are_the_loops(fmu_dir):
    """Over the first WINDOW s of PATH (the left track reverses twice): the retuned sliding mode's and PID's runs
    have the loop's holds, the same number (sliding mode 4: each reversal held twice; PID 2), each first hold of a
    reversal as long within RETUNE_HOLD_TOL_S (seen: 0.162 s against 0.1616 s, 0.233 s against 0.2326 s), and the
    RMS error over the window within AGREE (seen: within 2 %), and the command the track is released at within
    RELEASE_TOL, more than 3 times the path's own demand then; over each first hold the command moves the driver's
    voltage by the swing (H3) asks, within AGREE.  The loop frees the track in less than 2/3 of R2's
    time at the path's rate (0.49 s): R2 is not what sets the holds.  The sliding mode's second hold of a reversal
    comes where its left command has passed back through zero: the track was released moving the new way, and its
    command is back on the old side when it stops."""
    from rover_models.trajectories import make_trajectory

    stick = min(rover5.stick_time(P, a) for t, _, a in rover5.track_reversals(make_trajectory(PATH, SCALE), P["b"])
                if t < WINDOW)
    for name, gains in RETUNED.items():
        rows, rms = _run(fmu_dir, name, gains)
        seen = _holds_of(rows)
        model = _model(name, gains)
        predicted = [h for h in model["hold_list"] if h[2] > 0.0]
        assert len(seen) == model["holds"] == len(predicted), (name, seen, predicted)
        assert [h[1] for h in seen] == [h[1] for h in predicted], (name, seen, predicted)
        for (t_s, _, _), (t_p, *_) in zip(seen, predicted):
            # a hold starts at the step after the track stops (seen: within 2 ms; a hold again within 3 ms)
            assert t_s == pytest.approx(t_p, abs=AGAIN_TOL_S), (name, seen, predicted)
        firsts = [(s, p) for k, (s, p) in enumerate(zip(seen, predicted)) if k == 0 or s[0] - seen[k - 1][0] > 1.0]
        cmd = np.asarray(rows[f"v_{seen[0][1]}_cmd"])
        for s, p in firsts:
            assert s[2] == pytest.approx(p[2], abs=benchmark_report.RETUNE_HOLD_TOL_S), (name, "first hold", s, p)
            assert s[2] < 2.0 / 3.0 * stick, (name, "freed by the loop", s, stick)
            # the command the track is released at: the run's (at the hold's last step) is the loop's, and well
            # beyond the path's own demand then (seen: 4.8 and 10 times it)
            at = cmd[int(round((s[0] + s[2]) / H)) - 1]
            assert at == pytest.approx(p[3], rel=RELEASE_TOL), (name, "the command at the release", at, p)
            assert abs(at) > 3.0 * abs(p[4]), (name, "the loop's command against the path's", at, p[4])
            # (H3): over the hold the driver's voltage swings by du, from Coulomb friction one way to static
            # friction the other (seen: within 1.5 %)
            k0, k1 = int(round(s[0] / H)), int(round((s[0] + s[2]) / H))
            swing = P["K_p"] * (cmd[k1 - 1] - cmd[k0 - 1]) + P["K_i"] * float(np.sum(cmd[k0:k1])) * H
            du = P["R"] * (P["tau_c"] + P["tau_s"]) / (P["eta"] * P["N"] * P["k_m"])
            assert abs(swing) == pytest.approx(du, rel=benchmark_report.AGREE), (name, "(H3)", swing, du)
        assert rms == pytest.approx(_rms(model), rel=benchmark_report.AGREE), (name, rms, _rms(model))
        if name == "SlidingModeController":
            assert len(seen) == 2 * len(firsts), ("sliding mode: each reversal held twice", seen)
            for s, p in zip(seen[1::2], predicted[1::2]):
                assert s[2] == pytest.approx(p[2], abs=AGAIN_TOL_S), ("sliding mode, held again", s, p)
            t, cmd = np.asarray(rows["time"]), np.asarray(rows["v_L_cmd"])
            for (t1, _, d1), (t2, _, _) in zip(seen[::2], seen[1::2]):
                release = int(round((t1 + d1) / H))
                again = int(round(t2 / H))
                # released onto the new side of zero; stopped again with the command back on the old side
                assert np.sign(cmd[release]) == -np.sign(cmd[again - 1]) != 0, ("sliding mode", t1, t2)
                assert t[again] - t[release] < 0.5, ("the second hold follows the release", t1, t2)
        else:
            assert len(seen) == len(firsts), (name, "each reversal held once", seen)


def test_the_holds_length_alone_does_not_give_the_ratios(monkeypatch):
    """The contrast: (M1) with each hold as long as the loop makes it (not R2's), over the first WINDOW s of PATH, gives
    the retuned-over-published ratio further from the loop's (which is the runs', the test above) than R2's holds do,
    and off by more than a factor 1.5, for the PID and the sliding mode (seen over the window: the loop 0.0697 and
    0.301, M1 with R2's holds 0.0585 and 0.180, M1 with the loop's lengths 0.0342 and 0.129): what the loop adds is
    not the shorter hold but the release, the track starting from rest toward a command far from zero with its
    driver's integrator wound up by the hold, where (M1) puts it back on T_m(v_c) at once.
    About 10 s of CPU: under -m slow."""
    from rover_cosim.mechanisms import motors

    for name in ("PIDController", "SlidingModeController"):
        law = benchmark.MECHANISM_LAWS[name][0]
        published, retuned = GAINS[name], RETUNED[name]
        loop = {g: _model(name, gains) for g, gains in (("published", published), ("retuned", retuned))}
        ratio_loop = loop["retuned"]["settled_rms_error_m"] / loop["published"]["settled_rms_error_m"]
        m1 = {}
        for lengths in ("R2", "loop"):
            for g, gains in (("published", published), ("retuned", retuned)):
                if lengths == "loop":
                    firsts = [h[2] for h in loop[g]["hold_list"] if h[2] > 0.05]
                    monkeypatch.setattr(motors, "hold_pulses", lambda trajectory, p, firsts=firsts: [
                        (t, side, a, d) for (t, side, a), d in zip(rover5.track_reversals(trajectory, p["b"]), firsts)])
                m1[lengths, g] = motor_error(PATH, SCALE, law, gains, P, 0.0, stop_time=WINDOW)[0]
                monkeypatch.undo()
        ratio_r2 = m1["R2", "retuned"] / m1["R2", "published"]
        ratio_lengths = m1["loop", "retuned"] / m1["loop", "published"]
        assert abs(math.log(ratio_lengths / ratio_loop)) > max(math.log(1.5), abs(math.log(ratio_r2 / ratio_loop))), \
            (name, ratio_loop, ratio_r2, ratio_lengths)


def _text():
    return (COMMITTED / benchmark.REPORT_NAME).read_text()


def _section(text, heading):
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def short(row):
    return benchmark.short_name(row["controller"])


def test_the_committed_dynamic_paragraph_states_the_loops_ratios_and_holds(committed):
    """The dynamic paragraph: the loop's ratios beside the measured ones, agreement claimed only within AGREE; each
    controller's predicted holds and longest hold against the committed runs', claimed only when every count is equal
    and every longest hold within RETUNE_HOLD_TOL_S; the retuned sliding mode's holds beyond the reversals."""
    loop = benchmark_report.rover5_findings(committed, "dynamic")["loop_holds"]
    facts = committed["mechanisms"]["retune_holds"]
    text = _section(_text(), "dynamic")
    measured = {r["controller"]: r["ratio"] for r in
                benchmark_report.rover5_findings(committed, "dynamic")["retuned_ratios"]}
    assert {r["controller"] for r in loop["laws"]} == set(measured), loop["laws"]
    for row in loop["laws"]:
        base, label = row["controller"], row["controller"] + benchmark.RETUNED
        predicted = max(f["settled_rms_error_m"] for f in facts[label].values()) / max(
            f["settled_rms_error_m"] for f in facts[base].values())
        assert row["predicted"] == pytest.approx(predicted, rel=1e-12), base
        assert row["measured"] == measured[base], base
        assert row["agree"] == (abs(measured[base] / predicted - 1) <= benchmark_report.AGREE), base
        assert row["predicted_text"] in text and row["measured_text"] in text, base
    off = max(abs(benchmark.cases_for(committed, "dynamic", label, path)[0]["metrics"]["settled_rms_error_m"]
                  / f["settled_rms_error_m"] - 1) for label, by_path in facts.items() for path, f in by_path.items())
    assert loop["errors_off"] == pytest.approx(off, rel=1e-12) and off <= benchmark_report.AGREE, off
    assert f"settled RMS error itself on paths II and III within {100 * off:.1f} % of the table's" in text
    if loop["all_agree"]:
        assert "so it is the holds as the loop makes them that set the retuned errors. Not their length" in text
    else:
        assert "which it does not explain" in text
    for h in loop["holds"]:
        case = benchmark.cases_for(committed, "dynamic", h["controller"], h["path"])[0]
        assert h["measured_holds"] == case["motors"]["holds"], h
        assert h["measured_longest_s"] == case["motors"]["longest_hold_s"], h
        assert h["holds"] == facts[h["controller"]][h["path"]]["holds"], h
        assert h["agree"] == (h["holds"] == h["measured_holds"] and abs(
            h["longest_s"] - h["measured_longest_s"]) <= benchmark_report.RETUNE_HOLD_TOL_S), h
    assert len(loop["holds"]) == 8 * 2, "every controller on paths II and III"
    if loop["holds_agree"]:
        assert (f"The same loop gives each of the {loop['controllers']} controllers the holds a lap the runs count on "
                f"paths II and III") in text
        assert f"{loop['shortest']['longest_s']:.3f} s" in text and f"{loop['longest']['longest_s']:.3f} s" in text
    least, most = loop["release_least"], loop["release_most"]
    ratios = [abs(h[3] / h[4]) for by_path in facts.values() for path, f in by_path.items() for h in f["hold_list"]
              if h[2] > 0.0 and h[3] is not None and any(abs(h[0] - r["t_s"]) < benchmark_report.RELEASE_NEAR_S
                                                        for r in committed["rover5"]["paths"][path]["reversals"])]
    assert len(ratios) == 8 * 2 * 4, "each controller's first hold at each of the 4 reversals of paths II and III"
    assert least["ratio"] == min(ratios) and most["ratio"] == max(ratios) and min(ratios) > 1.0, ratios
    assert f"its command is {least['ratio']:.3g}× ({short(least)}) to {most['ratio']:.3g}× ({short(most)})" in text
    for a in loop["again"]:
        assert a["holds"] > a["reversals"] and a["measured"] == a["holds"], a
        assert a["holds"] == 2 * a["reversals"], ("each reversal held twice", a)
        assert (f"{a['holds']} holds a lap at {a['reversals']} reversals (the runs count {a['measured']}) are each "
                f"reversal held twice") in text, a
    assert "`tests/test_mechanisms_retune.py` checks the loop, and H3, against runs" in text


if __name__ == "__main__":
    for name, gains in RETUNED.items():
        out = _model(name, gains)
        print(name, f"over the first {WINDOW:g} s of path {PATH}: RMS {out['settled_rms_error_m']:.4g} m, holds",
              [(round(a, 4), s, round(d, 4), c, q) for a, s, d, c, q in out["hold_list"]])
