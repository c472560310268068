"""The paper's figure set: file names, axes, conventions, and the `rover-cosim plot` command."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rover_cosim import plots
from rover_cosim.results import write_csv


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rover_cosim.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def synthetic_run(path="II", n=400, error=1e-5, metadata=True):
    """A small run with known signals: robot = desired + error, theta_des wrapped, theta continuous."""
    t = np.linspace(0.0, 4.0, n)
    x_d, y_d = 2 * np.cos(t), 2 * np.sin(t)
    heading = t + math.pi / 2                       # continuous, passes pi: atan2 wraps it
    cols = {
        "time": t, "x_d": x_d, "y_d": y_d, "x": x_d + error * np.sin(3 * t), "y": y_d - error * np.cos(2 * t),
        "theta": heading, "theta_des": np.arctan2(np.sin(heading), np.cos(heading)),
        "v_L": 0.2 + 0.05 * np.sin(t), "v_R": 0.25 + 0.0 * t,
    }
    cols["z1"] = cols["x"] - x_d
    cols["z2"] = cols["y"] - y_d
    names = list(cols)
    meta = {"path": path, "guidance": "tracking", "time_scale": 55.739, "step": 0.001,
            "parameters": {"plant": {"v_max": 0.3}, "controller": {"law": 0}},
            "metrics": {"max_error_m": 1e-5, "rms_error_m": 7e-6, "max_wheel_speed_m_s": 0.25,
                        "v_max_m_s": 0.3, "saturated_fraction": 0.0}} if metadata else {}
    return plots.Run(names, np.column_stack([cols[c] for c in names]), meta)


@pytest.mark.parametrize("path, first", [("I", 4), ("II", 11), ("III", 18)])
def test_figure_names_follow_the_paper(path, first):
    stems = plots.figure_stems(path)
    assert stems == [f"fig{first + i:02d}-path-{path}-{key}" for i, key in
                     enumerate(["xy", "x", "z1", "y", "z2", "theta", "wheels"])], path
    assert plots.figure_stems(None) == ["xy", "x", "z1", "y", "z2", "theta", "wheels"]


def test_plot_run_writes_seven_figures_and_an_overview(tmp_path):
    files = plots.plot_run(synthetic_run("III"), tmp_path)
    assert [f.name for f in files] == [f"fig{n}-path-III-{k}.png" for n, k in
                                       zip(range(18, 25), ["xy", "x", "z1", "y", "z2", "theta", "wheels"])] \
        + ["overview-path-III.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f
        assert 3_000 < f.stat().st_size < 400_000, f"{f.name}: {f.stat().st_size} bytes"


@pytest.mark.parametrize("fmt, magic", [("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_vector_formats(tmp_path, fmt, magic):
    files = plots.plot_run(synthetic_run("I"), tmp_path, fmt=fmt, overview=False)
    assert len(files) == 7 and all(f.suffix == f".{fmt}" and f.read_bytes().startswith(magic) for f in files)


def test_same_figure_gives_identical_png_bytes(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    for name in ("a.png", "b.png"):
        fig, ax = plt.subplots(figsize=plots.SINGLE_SIZE)
        plots.draw_theta(ax, synthetic_run())
        plots._save(fig, tmp_path / name, "png", plots.DEFAULT_DPI)
        plt.close(fig)
        out.append((tmp_path / name).read_bytes())
    assert out[0] == out[1]


@pytest.mark.parametrize("error, top", [(4.0, 10.0), (1.17e-5, 1e-4), (6e-15, 1e-6)])
def test_error_axis_is_symlog_and_spans_the_error(error, top):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = synthetic_run(error=error)
    fig, ax = plt.subplots()
    plots.draw_z1(ax, run)
    assert ax.get_yscale() == "symlog"
    lo, hi = ax.get_ylim()
    assert_allclose((lo, hi), (-top, top), rtol=1e-12, err_msg=f"error {error}")
    peak = np.abs(run["z1"]).max()
    assert peak <= hi, f"error {error}: axis top {hi} below the peak {peak}"
    assert ax.get_legend() is not None and f"{plots._fmt_m(peak)}" in ax.get_legend().texts[0].get_text()
    assert "(m)" in ax.get_ylabel() and ax.get_xlabel() == "t (s)"
    plt.close(fig)


def test_every_single_figure_has_labels_with_units_and_legends(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = synthetic_run()
    for key, _ in plots.PANELS:
        fig, ax = plt.subplots()
        if key == "wheels":
            plots.draw_wheels(ax, run, v_max=0.3)
        else:
            plots.DRAW[key](ax, run)
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert "(m)" in label or "(s)" in label or "(rad)" in label or "(m/s)" in label, (key, label)
        assert ax.get_legend() is not None, key
        plt.close(fig)


def test_wheel_limits_drawn_at_plus_minus_v_max():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    plots.draw_wheels(ax, synthetic_run(), v_max=0.27778)
    levels = sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == ":")
    assert levels == [-0.27778, 0.27778]
    plt.close(fig)


def test_theta_des_is_unwrapped_next_to_theta():
    run = synthetic_run()
    des = plots._unwrapped_theta_des(run)
    assert np.abs(np.diff(run["theta_des"])).max() > 6.0      # the wrapped input jumps by 2 pi
    assert np.abs(np.diff(des)).max() < 0.1                    # the plotted one does not
    assert_allclose(des, run["theta"], atol=1e-12)             # and lands on the continuous heading


def test_path_from_sidecar_conflicts_and_fallbacks(tmp_path):
    with pytest.raises(plots.PlotError, match="--path I contradicts the sidecar, which says path II"):
        plots.plot_run(synthetic_run("II"), tmp_path, path="I")
    with pytest.raises(plots.PlotError, match="path 'IV' is unknown"):
        plots.plot_run(synthetic_run(metadata=False), tmp_path, path="IV")
    # no sidecar and no --path: the files carry no figure numbers (figure_stems(None))
    files = plots.plot_run(synthetic_run(metadata=False), tmp_path / "bare", figures=False)
    assert [f.name for f in files] == ["overview.png"]


def test_missing_columns_are_named():
    with pytest.raises(plots.PlotError, match="missing column.*theta_des"):
        plots.Run(["time", "x", "y"], np.zeros((3, 3)))


# -- the command line --------------------------------------------------------------------------------

def test_cli_plot_a_real_run(plant_fmu, controller_fmu, tmp_path):
    out = tmp_path / "r.csv"
    p = cli("run", "--path", "II", "--stop-time", "1", "--out", out, "--plant", plant_fmu, "--controller", controller_fmu)
    assert p.returncode == 0, p.stderr
    p = cli("plot", out, "--out", tmp_path / "figs")
    assert p.returncode == 0, p.stderr
    names = sorted(f.name for f in (tmp_path / "figs").iterdir())
    assert names == sorted([f"{s}.png" for s in plots.figure_stems("II")] + ["overview-path-II.png"])
    # without the sidecar: a note, and --path names the figures
    out.with_suffix(".json").unlink()
    p = cli("plot", out, "--out", tmp_path / "bare", "--path", "III", "--format", "svg")
    assert p.returncode == 0, p.stderr
    assert "no sidecar" not in p.stderr and (tmp_path / "bare" / "fig18-path-III-xy.svg").is_file()


def test_cli_plot_bad_input(tmp_path):
    bad_cols = tmp_path / "cols.csv"
    write_csv(bad_cols, ["time", "x"], np.zeros((3, 2)))
    side = tmp_path / "side.csv"
    run = synthetic_run("II")
    write_csv(side, run.columns, run.data)
    side.with_suffix(".json").write_text(json.dumps(run.metadata))
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("hello\nworld,1\n")
    cases = [
        (["plot", tmp_path / "nope.csv", "--out", tmp_path / "o"], "does not exist"),
        (["plot", empty, "--out", tmp_path / "o"], "is empty"),
        (["plot", garbage, "--out", tmp_path / "o"], "is not a rover-cosim results CSV"),
        (["plot", bad_cols, "--out", tmp_path / "o"], "missing column(s) x_d"),
        (["plot", side, "--out", tmp_path / "o", "--path", "I"], "--path I contradicts the sidecar"),
        (["plot", side, "--out", tmp_path / "o", "--format", "jpg"], "invalid choice: 'jpg'"),
        (["plot", side, "--out", tmp_path / "o", "--dpi", "5"], "5 is out of range: must be in 20..600"),
        (["plot", side], "--out"),
    ]
    for args, fragment in cases:
        p = cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert fragment in p.stderr, (args, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr, (args, p.stderr)
