"""The bound BENCHMARK.md's dynamic and dynamic-odometry paragraphs put on the errors where a track is held
(rover_cosim.benchmark_report.hold_bound): the displacement (R2 of rover_cosim.rover5) and the tracks' lag behind
their commands, the largest error the published laws leave on the motors without the friction, as the laws'
continuous error equations with T_m in them predict it (eq. M2 of rover_cosim.mechanisms.motors,
``motor_speedup``'s ``lag_only_max_m``).

* the lag against runs: the scenario dynamic on path II (a whole lap) without the friction (tau_s = tau_c = 0, so
  no track is ever held and only the lag is left), for the two laws with the largest lag;
* the committed bound is the displacement plus the committed lag, and the sentences quote it.

``python tests/test_hold_bound.py`` prints the predicted and measured figures.
"""
import dataclasses

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case

from mechanism_support import COMMITTED, committed   # noqa: F401 (fixtures)

#: The run's largest error without the friction is (M2)'s within this share.
LAG_AGREE = 0.10
#: The laws whose lag sets the bound (the largest two in the committed facts).
LAWS = ("IntegralController", "KanayamaController")


def _frictionless_max_error(fmu_dir, controller, path="II"):
    """The scenario dynamic, ``controller`` on ``path`` for a whole lap without the friction: (largest error over
    the lap from the metrics, the same from the 1 ms rows, whether a track was ever at rest)."""
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path=path, plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{controller}.fmu",
        output_interval=0.001, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    config = dataclasses.replace(config, sets={**config.sets, "plant.tau_s": 0.0, "plant.tau_c": 0.0})
    r, m, _ = run_case(prepare(config))
    e = np.hypot(np.asarray(r["x"]) - np.asarray(r["x_d"]), np.asarray(r["y"]) - np.asarray(r["y_d"]))
    held = bool(np.any(np.asarray(r["v_L"]) == 0.0) or np.any(np.asarray(r["v_R"]) == 0.0))
    return m.as_dict()["max_error_m"], float(e.max()), held


@pytest.mark.parametrize("controller", LAWS)
def test_without_the_friction_the_largest_error_on_path_ii_is_the_predicted_lag(fmu_dir, committed, controller):
    """Path II, scenario dynamic, no friction: no track is held, and the largest error over the lap is the
    committed (M2) prediction ``lag_only_max_m`` within LAG_AGREE (seen: Integral 3.98e-4 m against 4.10e-4 m,
    Kanayama 3.91e-4 m against 3.80e-4 m, 3 % each; a lap each, about 7 s of CPU)."""
    predicted = committed["mechanisms"]["motor_speedup"][controller]["II"]["lag_only_max_m"]
    measured, from_rows, held = _frictionless_max_error(fmu_dir, controller)
    assert not held, f"{controller}: without the friction no track is held"
    assert from_rows == pytest.approx(measured, rel=0.01), (controller, from_rows, measured)
    assert measured == pytest.approx(predicted, rel=LAG_AGREE), (controller, measured, predicted)


def test_the_committed_bound_is_the_displacement_and_the_lag(committed):
    """hold_bound: the largest displacement (R2) of the paths' reversals plus the largest committed lag of any law;
    the dynamic and dynamic-odometry sentences quote its multiple of the displacement and the lag."""
    b = benchmark_report.hold_bound(committed)
    shift = max(r["displacement_m"] for f in committed["rover5"]["paths"].values() for r in f["reversals"])
    lag = max(f["lag_only_max_m"] for by_path in committed["mechanisms"]["motor_speedup"].values()
              for f in by_path.values())
    assert b["displacement_m"] == shift and b["lag_m"] == lag, b
    assert b["bound_m"] == pytest.approx(shift + lag, rel=1e-12) and b["bound"] == pytest.approx(1 + lag / shift)
    # the lag is a small part of the bound (the holds make the error), not a margin that hides it
    assert lag < shift / 4, b
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    note = f"the lag is the largest error the laws leave without the friction, {lag:.2e} m"
    for scenario in ("dynamic", "dynamic-odometry"):
        section = text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]
        assert "the tracks' lag behind their commands allow" in section, scenario
        assert f"{b['bound']:.3g}×" in section and note in section, scenario
    # every true-pose run's largest error on paths II/III is within it (the dynamic sentence says so)
    h = benchmark_report.rover5_findings(committed, "dynamic")["holds"]
    assert h["within_displacement"] and h["most"]["metrics"]["max_error_m"] <= b["bound_m"], h["most"]


if __name__ == "__main__":
    import json
    import tempfile
    from pathlib import Path

    from rover_cosim_build import build_fmus

    out = Path(tempfile.mkdtemp())
    build_fmus.build(out)
    facts = json.loads((COMMITTED / "results.json").read_text())["mechanisms"]["motor_speedup"]
    for c in LAWS:
        print(c, "measured", _frictionless_max_error(out, c)[0], "predicted", facts[c]["II"]["lag_only_max_m"])
