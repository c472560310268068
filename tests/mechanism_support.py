"""What the tests of rover_cosim.mechanisms share: the published gains, the built FMUs, the committed benchmark,
and the Rover 5 scenarios' runs."""
import functools
import json
from pathlib import Path

import pytest

from rover_cosim import benchmark, rover5
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import kanayama, pid, sliding_mode as sm

#: The committed benchmark (docs/benchmark/): its results.json is what the sentences were rendered from.
COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "benchmark"
#: The published gains of the laws rover_cosim.mechanisms models, as the FMUs' parameters, by controller.
GAINS = {
    "KanayamaController": {"K_x": kanayama.K_X, "K_y": kanayama.K_Y, "K_theta": kanayama.K_THETA},
    "PIDController": {"Kp_x": pid.KP_X, "Ki_x": pid.KI_X, "Kp_y": pid.KP_Y, "Ki_y": pid.KI_Y, "Kd_y": pid.KD_Y},
    "SlidingModeController": {"lambda_x": sm.LAMBDA_X, "k_x": sm.K_X, "phi_x": sm.PHI_X, "k_y": sm.K_Y,
                              "lambda_theta": sm.LAMBDA_THETA, "k_theta": sm.K_THETA, "phi_theta": sm.PHI_THETA},
}
#: controller -> (its law's name in rover_cosim.mechanisms, its published gains).
LAWS = {c: (benchmark.MECHANISM_LAWS[c][0], g) for c, g in GAINS.items()}


@pytest.fixture
def fmus(fmu_dir):
    """The built plant, pose sensor and controllers, by name."""
    return {name: fmu_dir / f"{name}.fmu" for name in ("RoverPlant", "PoseSensor") + benchmark.CONTROLLERS}


@pytest.fixture(scope="module")
def committed():
    """The committed docs/benchmark/results.json."""
    return json.loads((COMMITTED / benchmark.RESULTS_NAME).read_text())


def section(scenario):
    """The committed BENCHMARK.md's section of ``scenario`` (its text between its heading and the next)."""
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def metrics_of(results, scenario, controller, path):
    """The metrics of the one case of ``results`` (a results.json) for ``scenario``, ``controller`` and ``path``."""
    (case,) = benchmark.cases_for(results, scenario, controller, path)
    return case["metrics"]


@functools.lru_cache(maxsize=1)
def retuned_gains():
    """rover5.retuned_gains()'s parameters by controller (a root search: computed once)."""
    return {k: dict(v["parameters"]) for k, v in rover5.retuned_gains()["controllers"].items()}


def retuned(label):
    """(the controller of ``label``, the parameters its retuned variant sets; {} for the published gains)."""
    base = label.replace(benchmark.RETUNED, "")
    return base, ({} if base == label else dict(retuned_gains()[base]))


def rover5_config(fmu_dir, label, scenario, path, stop_time, step):
    """The run of ``label`` (a controller, or its retuned variant) in the Rover 5 ``scenario`` as the benchmark sets
    it up, but for ``stop_time`` s with every step of ``step`` recorded: (the controller, the parameters its variant
    sets, the RunConfig)."""
    base, params = retuned(label)
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlant", "RoverPlantDynamic", "PoseSensor", "OdometrySensor", base)}
    config = apply_scenario(scenario, RunConfig(path=path, plant=fmus["RoverPlant"], controller=fmus[base],
                                                  sensor_fmu=fmus["PoseSensor"], stop_time=stop_time, step=step,
                                                  output_interval=step,
                                                  sets={f"controller.{k}": v for k, v in params.items()}), fmus=fmus)
    return base, params, config


def rover5_run(fmu_dir, label, scenario, path, stop_time, step, sensor=None):
    """One run of :func:`rover5_config` with the sensor's parameters ``sensor`` changed, checked to have completed
    with them and the variant's gains: its columns by name, as arrays."""
    _, params, config = rover5_config(fmu_dir, label, scenario, path, stop_time, step)
    if sensor:
        config.sensor.update(sensor)
    result, _, meta = run_case(prepare(config))
    assert result.status == "complete", (label, scenario, sensor, result.reason)
    assert all(meta["parameters"]["sensor"][k] == v for k, v in (sensor or {}).items()), "the sensor ran as set"
    assert all(meta["parameters"]["controller"][k] == v for k, v in params.items()), "the retuned gains ran"
    return {c: result.data[:, i] for i, c in enumerate(result.columns)}
