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
        for name in METRICS + ("time_scale", "max_distance_to_reference_m", "reference_max_error_m", "robot_travel_m"):
            # round-off level agreement: the same code on the same inputs
            assert_allclose(row[name], old[name], rtol=1e-6, atol=1e-13,
                            err_msg=f"path {row['path']} ({row['configuration']}) {name}")
        assert (row["claim_holds"], row["command"]) == (old["claim_holds"], old["command"])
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
