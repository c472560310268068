"""What the tests of rover_cosim.mechanisms share: the published gains, the built FMUs, the committed benchmark."""
import json
from pathlib import Path

import pytest

from rover_cosim import benchmark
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
