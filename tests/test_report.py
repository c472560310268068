"""The reproduction report: the committed copy matches what the code produces.

The full report (`rover-cosim report`) runs every case and takes about half a
minute; these tests re-derive parts of it: the Markdown from the committed
results.json, and table rows from fresh runs (in-process and through
`rover-cosim run`), plus one end-to-end `rover-cosim report --path I`.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rover_cosim import plots, report

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "docs" / "reproduction"
METRICS = ("max_abs_z1_m", "max_abs_z2_m", "max_error_m", "rms_error_m", "max_wheel_speed_m_s",
           "saturated_fraction", "samples")


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rover_cosim.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def committed():
    path = COMMITTED / report.RESULTS_NAME
    if not path.is_file():
        pytest.fail(f"{path} is missing: run `rover-cosim report` and commit docs/reproduction/")
    return json.loads(path.read_text())


def committed_row(results, path, key):
    rows = report.rows_for(results, path, key)
    assert len(rows) == 1, f"path {path} ({key}): {len(rows)} rows in the committed results.json"
    return rows[0]


def test_committed_markdown_is_rendered_from_committed_results(committed):
    text = (COMMITTED / report.REPORT_NAME).read_text()
    assert text == report.render_markdown(committed), \
        "docs/reproduction/REPRODUCTION.md differs from render_markdown(results.json): run `rover-cosim report`"


def test_committed_report_covers_every_case_and_figure(committed):
    assert committed["paths"] == ["I", "II", "III"]
    assert sorted((r["path"], r["configuration"]) for r in committed["cases"]) == \
        sorted((p, k) for p in ("I", "II", "III") for k in "abc")
    for p in ("I", "II", "III"):
        for key, extra in (("a", []), ("c", [f"reference-path-{p}.png"])):
            names = [Path(f).name for f in committed["figures"][f"{p}/{key}"]]
            assert names == [f"{s}.png" for s in plots.figure_stems(p)] + [f"overview-path-{p}.png"] + extra, (p, key)
        assert [Path(f).name for f in committed["figures"][f"{p}/b"]] == [f"overview-path-{p}.png"]
    for files in committed["figures"].values():
        for f in files:
            assert (COMMITTED / f).is_file(), f"{f} is listed in results.json but not committed"
            assert (COMMITTED / f).stat().st_size < 200_000, f"{f} is large"


@pytest.mark.parametrize("path, key", [("I", "a"), ("II", "c")])
def test_report_numbers_match_a_direct_rover_cosim_run(committed, plant_fmu, controller_fmu, tmp_path, path, key):
    """The command printed in the report, run as a user would, gives the report's numbers."""
    old = committed_row(committed, path, key)
    args = old["command"].split()[2:]  # drop "rover-cosim run"
    out = tmp_path / "r.csv"
    p = cli("run", *args, "--out", out, "--plant", plant_fmu, "--controller", controller_fmu)
    assert p.returncode == 0, p.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    for name in METRICS:
        assert_allclose(meta["metrics"][name], old[name], rtol=1e-6, atol=1e-13, err_msg=f"path {path} ({key}) {name}")
    assert meta["time_scale"] == old["time_scale"]
    # and the summary line the user reads carries the same numbers
    assert f"max |z1| {old['max_abs_z1_m']:.3e} m" in p.stdout, p.stdout


def test_report_command_end_to_end(committed, plant_fmu, controller_fmu, tmp_path, monkeypatch):
    # the FMUs under test, not build/fmus/ (the CLI would build them there)
    monkeypatch.chdir(tmp_path)
    results = report.run_report(tmp_path / "rep", paths=("I",),
                                fmus={"plant": plant_fmu, "controller": controller_fmu})
    text = (tmp_path / "rep" / report.REPORT_NAME).read_text()
    assert text == report.render_markdown(json.loads((tmp_path / "rep" / report.RESULTS_NAME).read_text()))
    for key, extra in (("a", []), ("c", ["reference-path-I.png"])):
        assert sorted(f.name for f in (tmp_path / "rep" / report.CONFIG_BY_KEY[key].folder).iterdir()) == \
            sorted([f"{s}.png" for s in plots.figure_stems("I")] + ["overview-path-I.png"] + extra)
    assert [f.name for f in (tmp_path / "rep" / report.CONFIG_BY_KEY["b"].folder).iterdir()] == ["overview-path-I.png"]
    # the path I rows of the committed table, re-derived: the numbers ...
    for row in results["cases"]:
        old = committed_row(committed, row["path"], row["configuration"])
        for name in METRICS + ("time_scale", "max_distance_to_reference_m", "reference_max_error_m", "robot_travel_m",
                               "wheel_speed_spread_m_s"):
            # round-off level agreement: the same code on the same inputs
            assert_allclose(row[name], old[name], rtol=1e-6, atol=1e-13,
                            err_msg=f"path {row['path']} ({row['configuration']}) {name}")
        for name in ("claim_holds", "command", "row_stride", "heading_reversals", "gap_sign_changes_s",
                     "spin_fraction", "saturation_is_spinning", "error_axis_sides"):
            assert row.get(name) == old.get(name), f"path {row['path']} ({row['configuration']}) {name}"
    # ... and the table lines as printed
    committed_text = (COMMITTED / report.REPORT_NAME).read_text()
    rows = [line for line in text.splitlines() if line.startswith("| I | (")]
    assert len(rows) == 3
    for line in rows:
        assert line in committed_text, f"row not in the committed report: {line}"
    assert results["paper"]["I"] == committed["paper"]["I"]
    assert results["law"] == committed["law"]


@pytest.mark.parametrize("z, wheel, saturated, holds", [
    (1.2e-5, 0.25, 0.0, True),
    (3.1e-5, 0.25, 0.0, True),
    (3.2e-5, 0.25, 0.0, False),     # beyond "order 1e-5"
    (1e-6, 0.27778, 0.01, False),   # wheels at the limit
    (4.0, 0.27778, 0.986, False),
])
def test_claim_criterion(z, wheel, saturated, holds):
    row = {"max_abs_z1_m": z, "max_abs_z2_m": z / 2, "max_wheel_speed_m_s": wheel, "v_max_m_s": 0.27778,
           "saturated_fraction": saturated}
    assert report.claim_holds(row) is holds, row


def test_paper_facts():
    facts = report.paper_facts(0.277, 0.27778, samples=20000)
    assert_allclose(facts["I"]["max_path_speed_m_s"], 4 * math.pi, rtol=1e-9)     # 2 m circle once a second
    assert_allclose(facts["I"]["peak_wheel_demand_m_s"], 4 * math.pi + 0.277 / 2 * 2 * math.pi, rtol=1e-9)
    assert facts["I"]["auto_time_scale"] == 53.746 and facts["II"]["auto_time_scale"] == 55.739
    # tan^-1(y_d/x_d) jumps by pi at each zero crossing of x_d: twice a period on the circle
    assert facts["I"]["printed_atan_jumps_per_period"] == facts["I"]["x_d_zero_crossings_per_period"] == 2
    assert_allclose(facts["I"]["printed_atan_max_jump_rad"], math.pi, rtol=1e-3)


def test_printed_law_step_does_not_settle():
    facts = report.law_facts({"omega_n": 100.0, "zeta": 0.7, "tau": 0.1, "b": 0.277})
    assert_allclose(facts["corrected"]["overshoot"], facts["expected_overshoot"], rtol=1e-3)
    assert facts["corrected"]["late_max_rad"] - facts["corrected"]["late_min_rad"] < 1e-6
    assert facts["printed"]["late_max_rad"] - facts["printed"]["late_min_rad"] > 0.19


# -- the mechanisms the report states -----------------------------------------------------------------

def _run_case(plant_fmu, controller_fmu, path, key, **kw):
    from rover_cosim.scenario import RunConfig, prepare, run_case

    c = report.CONFIG_BY_KEY[key]
    case = prepare(RunConfig(path=path, guidance=c.guidance, time_scale=c.time_scale, sets=dict(c.sets),
                             plant=plant_fmu, controller=controller_fmu, **kw))
    result, metrics, _ = run_case(case)
    assert round(case.output_interval / case.config.step) == 1, f"path {path} ({key}): rows must be every step"
    return result, metrics


@pytest.mark.parametrize("path, expected", [
    # (time of the reversal = extremum of theta, how the gap wrap(theta_des - theta) changed sign)
    ("I", [(0.194, "0"), (0.920, "pi")]),
    ("II", [(0.919, "pi"), (1.413, "pi"), (1.857, "0")]),
    ("III", [(0.919, "pi"), (1.413, "pi"), (1.857, "0")]),
])
def test_printed_paper_reverses_where_the_heading_gap_changes_sign(plant_fmu, controller_fmu, path, expected):
    """(a): the turn reverses after each sign change of wrap(theta_des - theta), and only then."""
    from rover_models.control_law import wrap

    result, _ = _run_case(plant_fmu, controller_fmu, path, "a")
    t, theta, theta_des, omega = (result[c] for c in ("time", "theta", "theta_des", "omega"))
    events = report.heading_reversals(t, theta, theta_des, omega)
    assert [(round(e["time_s"], 3), e["through"]) for e in events] == expected, (path, events)
    changes = [t[j] for j, _ in report.gap_sign_changes(theta, theta_des)]
    assert sorted(e["gap_sign_change_s"] for e in events) == changes, f"path {path}: not one reversal per sign change"
    for e in events:
        k = int(round(e["time_s"] / 0.001))
        # theta has an extremum there
        assert (theta[k] - theta[k - 1]) * (theta[k + 1] - theta[k]) < 0, (path, e)
        # and the gap changed sign at most 5 ms before: through 0 (theta_des sweeps through theta) or through pi
        j = int(round(e["gap_sign_change_s"] / 0.001))
        before, after = wrap(theta_des[j - 1] - theta[j - 1]), wrap(theta_des[j] - theta[j])
        assert before * after < 0 and 0 <= e["lag_s"] <= 0.0055, (path, e, before, after)
        # in one 1 ms step the gap moves by up to (19.9 + 2.0) rad/s x 1 ms = 0.022 rad
        if e["through"] == "0":
            assert abs(before) < 0.03 and abs(after) < 0.03, (path, e, before, after)
        else:
            assert abs(before) > math.pi - 0.03 and abs(after) > math.pi - 0.03, (path, e, before, after)


def test_heading_reversals_reports_a_reversal_without_a_sign_change():
    t = [0.0, 0.001, 0.002, 0.003]
    theta = [0.0, 0.1, 0.2, 0.1]            # reverses at t = 0.002 ...
    theta_des = [1.0, 1.0, 1.0, 1.0]        # ... while the gap stays positive
    omega = [0.0, 100.0, 100.0, -100.0]
    assert report.heading_reversals(t, theta, theta_des, omega) == [
        {"time_s": 0.002, "gap_sign_change_s": None, "through": None, "lag_s": None}]


@pytest.mark.parametrize("path", ["I", "II"])
def test_printed_paper_spins_on_the_spot_when_saturated(plant_fmu, controller_fmu, path):
    """(a): after the start, every step with a wheel at its limit has both at opposite limits, and v = 0 exactly."""
    result, metrics = _run_case(plant_fmu, controller_fmu, path, "a")
    v_L, v_R, v = result["v_L"], result["v_R"], result["v"]
    limit = metrics.v_max * (1 - 1e-9)
    saturated = (abs(v_L) >= limit) | (abs(v_R) >= limit)
    later = saturated[1:]
    assert (v_L[1:][later] == -v_R[1:][later]).all() and (v[1:][later] == 0.0).all(), path
    assert report.saturation_is_spinning(v_L, v_R, metrics.v_max), path
    spin = report.spin_fraction(v_L, v_R, metrics.v_max)
    assert_allclose(spin, later.sum() / len(v_L), rtol=1e-15, err_msg=path)
    assert_allclose(spin, metrics.saturated_fraction, atol=1.5 / len(v_L), err_msg=path)   # the t0 sample aside
    assert spin > 0.98, path
    # a wheel pair that is saturated the same way (driving straight at v_max) is not spinning
    assert not report.saturation_is_spinning([0.0, 0.27778, 0.27778], [0.0, 0.27778, -0.27778], 0.27778)


def test_bearing_of_eq_25_turns_faster_than_the_robot_can():
    facts = report.paper_facts(0.277, 0.27778, samples=20000)
    turn = 2 * 0.27778 / 0.277                       # both wheels at opposite limits
    assert_allclose(facts["I"]["robot_max_turn_rate_rad_s"], turn, rtol=1e-12)
    # a circle centred on the origin: the bearing turns at 2 pi rad/s throughout
    assert_allclose(facts["I"]["max_bearing_rate_rad_s"], 2 * math.pi, rtol=1e-9)
    assert facts["I"]["bearing_faster_than_robot_fraction"] == 1.0
    for p in ("II", "III"):
        assert facts[p]["max_bearing_rate_rad_s"] > 9 * turn, p
        assert 0.7 < facts[p]["bearing_faster_than_robot_fraction"] < 0.85, p


def test_path_I_tracking_starts_at_an_equilibrium(plant_fmu, controller_fmu):
    """(c) on path I: wheel speeds constant and the error round-off, over 10 s of it."""
    result, metrics = _run_case(plant_fmu, controller_fmu, "I", "c", stop_time=10.0, output_interval=0.001)
    for w in ("v_L", "v_R", "v", "omega"):
        assert np.ptp(result[w]) < 1e-12, (w, np.ptp(result[w]))
    assert metrics.max_error < plots.ROUND_OFF_M, metrics.max_error


def test_committed_report_states_the_measured_mechanisms(committed):
    text = (COMMITTED / report.REPORT_NAME).read_text()
    assert "whenever the gap θ_des − θ passes π" not in text
    first = committed_row(committed, "I", "a")["heading_reversals"][0]
    assert (round(first["time_s"], 3), first["through"]) == (0.194, "0")
    assert "path I at t = 0.194 s (its first reversal, Fig. 9)" in text
    circle = committed_row(committed, "I", "c")
    assert circle["wheel_speed_spread_m_s"] < 1e-12 and circle["max_error_m"] < plots.ROUND_OFF_M
    # the error figures of one sign, as the report lists them: z2 on path I, z1 on II, z2 on III (mirror of II)
    sides = {p: committed_row(committed, p, "a")["error_axis_sides"] for p in ("I", "II", "III")}
    assert sides == {"I": {"z1": "both", "z2": "positive"}, "II": {"z1": "positive", "z2": "both"},
                     "III": {"z1": "both", "z2": "positive"}}, sides
    assert "an error of one sign (Figs. 8, 13 and 22 (a))" in text
    assert "an error below 1e-12 m (Figs. 6 and 8 (c))" in text
    for p in ("I", "II", "III"):
        a = committed_row(committed, p, "a")
        assert a["saturation_is_spinning"] and abs(a["spin_fraction"] - a["saturated_fraction"]) < 0.001, p
        assert a["row_stride"] == 1, p


def test_reversal_sentence_depends_on_the_pairing(committed):
    """If a reversal had no sign change of the gap before it, the report would not claim the mechanism."""
    import copy

    results = copy.deepcopy(committed)
    row = committed_row(results, "II", "a")
    row["gap_sign_changes_s"] = row["gap_sign_changes_s"][1:]
    row["heading_reversals"][0].update(gap_sign_change_s=None, through=None, lag_s=None)
    text = report.render_markdown(results)
    assert "do not pair one to one" in text and "and at no other time" not in text
    assert "and at no other time" in report.render_markdown(committed)
