"""The slip scenario's motors (rover_cosim.mechanisms.slip): chi reaches the loop only through the yaw inertia each track
carries (eq. SL1), so with that inertia put back a slip run's tracks are dynamic-odometry's; the models of
dynamic-odometry with chi; the committed paragraph against the committed numbers."""
import json

import numpy as np
import pytest

from mechanism_support import COMMITTED, metrics_of, rover5_config, section
from rover_cosim import benchmark
from rover_cosim.mechanisms import odometry_voltage as ov
from rover_cosim.mechanisms import slip as sl
from rover_cosim.monitors import MotorBenchmarkMonitor
from rover_cosim.rover5 import phase_margin, track_reversals
from rover_cosim.scenario import prepare, run_case
from rover_models import dynamics

CHI = 1.5
#: Path II to just past its first reversal (5.33 s) and R2's hold after it.
SHORT_S = 6.5
#: "To rounding": the same equations with c computed as (chi^2 J) r^2 / (chi b)^2 instead of J r^2 / b^2.
ROUNDING = 1e-9
PUBLISHED = ("IntegralController", "KanayamaController", "PIDController", "SlidingModeController")


@pytest.fixture(scope="module")
def committed():
    return json.loads((COMMITTED / benchmark.RESULTS_NAME).read_text())


def _run(fmu_dir, label, scenario, path, stop_time, sets=None, monitor=False):
    """A run of ``label`` in ``scenario`` as the benchmark sets it up, for ``stop_time`` s, with ``sets`` on top: its
    columns by name, and the benchmark's motor metrics when ``monitor``."""
    _, _, config = rover5_config(fmu_dir, label, scenario, path, stop_time, 1e-3)
    config.sets.update(sets or {})
    if monitor:
        m = benchmark.MONITOR
        config.monitor = MotorBenchmarkMonitor(m.settle_time, m.tube, m.bins, m.wide)
    result, metrics, meta = run_case(prepare(config))
    assert result.status == "complete", (label, scenario, sets, result.reason)
    for key, value in (sets or {}).items():
        assert meta["parameters"]["plant"][key.split(".", 1)[1]] == value, f"{label} {scenario}: {key} ran as set"
    columns = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    return columns, (metrics.as_dict() if monitor else None), meta["parameters"]["plant"]


def test_the_loop_is_closed_through_the_sprockets_and_slip_reaches_it_only_through_the_yaw_inertia(fmu_dir):
    """PID, path II, its first two reversals: the slip run with the chassis' J times chi^2 (the tracks' c of the plant
    without slip, eq. SL1) has dynamic-odometry's voltages, currents, track speeds, commands and odometry's pose to
    rounding while its robot is centimetres elsewhere; with the slip's own J the tracks differ (the cause put
    back, the effect returns: at least 10 mV, 1 mA)."""
    ref, _, plant = _run(fmu_dir, "PIDController", "dynamic-odometry", "II", SHORT_S)
    slip, _, slip_plant = _run(fmu_dir, "PIDController", "slip", "II", SHORT_S)
    assert slip_plant["chi"] == CHI and plant["chi"] == 1.0, "the scenarios' chi"
    J = dynamics.DEFAULTS["J"]
    restored, _, _ = _run(fmu_dir, "PIDController", "slip", "II", SHORT_S,
                          sets={"plant.J": sl.inertia_restored({**dynamics.DEFAULTS, "chi": CHI})["J"]})
    assert sl.inertia_restored({**dynamics.DEFAULTS, "chi": CHI})["J"] == pytest.approx(J * CHI ** 2, rel=1e-15)
    loop = ("u_L", "u_R", "i_L", "i_R", "v_L", "v_R", "v_L_cmd", "v_R_cmd", "x_meas", "y_meas", "theta_meas")
    for key in loop:
        off = float(np.max(np.abs(restored[key] - ref[key])))
        assert off < ROUNDING, f"PID path II, J chi^2: {key} is dynamic-odometry's to {off:.3g}, not to rounding"
    held = [float(np.sum((x["v_L"] == 0.0)[1:] & (x["v_L"] != 0.0)[:-1])) for x in (ref, restored)]
    assert held[0] >= 1 and held[0] == held[1], f"PID path II: the left track's holds, {held}"
    robot = float(np.max(np.hypot(restored["x"] - ref["x"], restored["y"] - ref["y"])))
    assert robot > 0.01, f"PID path II, J chi^2: the robot is {robot:.3g} m from dynamic-odometry's, not off the path"
    for key, least in (("u_L", 0.01), ("u_R", 0.01), ("i_L", 1e-3), ("i_R", 1e-3)):
        off = float(np.max(np.abs(slip[key] - ref[key])))
        assert off > least, f"PID path II, the slip's own J: {key} differs from dynamic-odometry's by only {off:.3g}"


def test_the_models_see_the_slip_only_through_the_yaw_inertia():
    """The yaw inertia per track is 1/chi^2 of it without slip; with J chi^2 it is that without slip, and so is the
    tracks' turning time constant and the integral controller's answer to the counts (eq. V5) and its phase margin
    with the hold; with the slip's own J they differ (V5: by more than 5 %)."""
    p = {**dynamics.DEFAULTS, "chi": CHI}
    bare = {**dynamics.DEFAULTS, "chi": 1.0}
    assert sl.yaw_inertia(p) / sl.yaw_inertia(bare) == pytest.approx(1.0 / CHI ** 2, rel=1e-12)
    back = sl.inertia_restored(p)
    assert sl.yaw_inertia(back) == pytest.approx(sl.yaw_inertia(bare), rel=1e-12)
    assert sl.turning_time_constant(back) == pytest.approx(sl.turning_time_constant(bare), rel=1e-12)
    assert sl.turning_time_constant(p) < 0.95 * sl.turning_time_constant(bare), "lighter turning tracks are faster"
    count_m = 0.03 * 2 * np.pi / (1000 / 3)
    noise = {k: ov.count_noise_voltage(q, 100.0, 0.7, 0.01, dynamics.TRACK_WIDTH, count_m, points=4000)[1]
             for k, q in (("slip", p), ("back", back), ("bare", bare))}
    assert noise["back"] == pytest.approx(noise["bare"], rel=1e-9), noise
    assert noise["slip"] < 0.95 * noise["bare"], f"V5 with chi: {noise}"
    margin = {k: phase_margin(q, 100.0, 0.7, True, 0.005)[1] for k, q in (("back", back), ("bare", bare))}
    assert margin["back"] == pytest.approx(margin["bare"], rel=1e-9), margin


def test_the_loop_from_the_start_with_the_inertia_put_back_gives_dynamic_odometrys_holds(fmu_dir, committed):
    """odometry_holds.start_holds with the slip's chi and J chi^2 (slip_holds) counts, on path II, the holds of the
    same loop without slip (the committed facts' from_start count, dynamic-odometry), for the PID; with the slip's
    own J it counts the committed slip facts' holds."""
    _, _, config = rover5_config(fmu_dir, "PIDController", "slip", "II", None, 1e-3)
    case = prepare(config)
    plant, sensor = case.parameters["plant"], case.parameters["sensor"]
    p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
    assert p["chi"] == CHI, "the slip case's chi"
    reversals = track_reversals(case.trajectory, plant["b"])
    args = (case.trajectory, reversals, "pid", case.parameters["controller"], sensor["T_s"], case.config.step,
            sensor["counts_per_rev"], sensor["r"], sensor["b"],
            tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0")), max(t for t, _, _ in reversals) + 0.8)
    back = sl.slip_holds(sl.inertia_restored(p), *args)
    expected = committed["mechanisms"]["odometry_holds"]["PIDController"]["II"]["from_start"]["holds"]
    assert back["holds"] == expected, f"PID path II, J chi^2: {back['holds']} holds, dynamic-odometry's loop {expected}"
    own = committed["mechanisms"]["slip"]["controllers"]["PIDController"]["holds"]["II"]
    assert own["holds"] != expected, "PID path II: the slip's own J changes the count (else this shows nothing)"


@pytest.mark.parametrize("controller,path", [(c, "II") for c in PUBLISHED] + [("IntegralController", "I")])
def test_a_lap_with_the_inertia_put_back_has_dynamic_odometrys_voltage_table(fmu_dir, committed, controller, path):
    """A whole lap (slow): the slip run with J chi^2 has the committed dynamic-odometry run's peak voltage, share at
    the battery, peak current, holds and longest hold (the holds exactly, the rest to rounding); the committed slip
    run, with the slip's own J, differs in at least one of them for the integral controller."""
    _, got, _ = _run(fmu_dir, controller, "slip", path, None,
                     sets={"plant.J": sl.inertia_restored({**dynamics.DEFAULTS, "chi": CHI})["J"]}, monitor=True)
    want = metrics_of(committed, "dynamic-odometry", controller, path)
    case = benchmark.cases_for(committed, "dynamic-odometry", controller, path)[0]["motors"]
    for key in ("max_voltage_V", "voltage_limited_fraction", "max_current_A", "longest_hold_s"):
        assert got[key] == pytest.approx(case[key], abs=ROUNDING), f"{controller} path {path}, J chi^2: {key}"
    assert got["holds"] == case["holds"], f"{controller} path {path}, J chi^2: holds {got['holds']} not {case['holds']}"
    assert got["settled_max_error_m"] > 100 * want["settled_max_error_m"], f"{controller} path {path}: the robot slips"
    if controller == "IntegralController":
        slip = benchmark.cases_for(committed, "slip", controller, path)[0]["motors"]
        assert any(abs(slip[k] - case[k]) > 1e-3 for k in ("voltage_limited_fraction", "max_current_A", "holds")), \
            f"{controller} path {path}: the slip's own J changes its table"


def test_the_committed_paragraph_states_the_committed_numbers(committed):
    """The slip section's paragraph against results.json: the inertia's share, the holds from the start with chi
    against the runs' (exact where it says so), the integral controller's V6 share and peak within the stated
    tolerances where it says so, the efforts within what it says."""
    text = section("slip")
    m = committed["mechanisms"]["slip"]
    share = m["plant"]["yaw_inertia_kg_m2"] / m["plant"]["no_slip_yaw_inertia_kg_m2"]
    assert share == pytest.approx(1.0 / CHI ** 2, rel=1e-12)
    assert f"{share:.3f} of its value without slip" in text, "the inertia's share"
    exact = 0
    for controller in PUBLISHED:
        pred = m["controllers"][controller]["holds"]["II"]
        got = benchmark.cases_for(committed, "slip", controller, "II")[0]["motors"]
        short = benchmark.short_name(controller)
        assert (f"{pred['holds']} and {pred['longest_s']:.3f} s ({short}; measured {got['holds']} and "
                f"{got['longest_hold_s']:.3f} s)") in text, f"{controller}: the holds sentence"
        exact += pred["holds"] == got["holds"] and abs(pred["longest_s"] - got["longest_hold_s"]) <= 0.002
    assert f"within 2 ms for {exact} of {len(PUBLISHED)}" in text or exact == len(PUBLISHED), "the holds' tally"
    for path in ("I", "II", "III"):
        pred = m["controllers"]["IntegralController"]["count_noise"][path]
        got = benchmark.cases_for(committed, "slip", "IntegralController", path)[0]["motors"]
        assert abs(pred["limited"] - (got["voltage_limited_fraction"] or 0.0)) <= 0.002, f"V6 share, path {path}"
        assert abs(pred["peak_V"] - got["max_voltage_V"]) <= 0.05, f"V6 peak, path {path}"
    assert "each within 0.2 percentage points and 0.05 V" in text
    sums = {}
    for c in benchmark.cases_for(committed, "slip"):
        ref = benchmark.cases_for(committed, "dynamic-odometry", c["controller"], c["path"])[0]
        s = sums.setdefault(c["controller"], [0.0, 0.0])
        s[0] += c["metrics"]["effort_m2_s3"]
        s[1] += ref["metrics"]["effort_m2_s3"]
    largest = max(abs(a / b - 1.0) for a, b in sums.values())
    assert f"each is dynamic-odometry's within {100 * largest:.1f} %" in text
    assert largest < 0.05, f"the efforts are dynamic-odometry's within {largest:.3g}"
