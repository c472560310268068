"""Each command's work as a Python function (the command line only parses options and prints what they return).

Each function gives the files its command writes, byte for byte, and raises the
project's errors (rover_cosim.errors) where the command prints one line; it prints
nothing itself.
"""
import csv
import json

import pytest

from rover_cosim.benchmark import make_benchmark
from rover_cosim.cli import main
from rover_cosim.errors import ConfigError, OutputPathError
from rover_cosim.export import export_case
from rover_cosim.run_command import run_config, run_ssp
from rover_cosim.scenario import RunConfig
from rover_cosim.sweep import sweep_grid

STOP = 0.2   # s: 200 steps of 1 ms
#: summary.csv columns that differ between two runs of the same case (wall clock).
WALL = ("wall_time_s",)


def _config(fmu_dir, **kw):
    return RunConfig(**{"path": "II", "stop_time": STOP, "plant": fmu_dir / "RoverPlant.fmu",
                        "controller": fmu_dir / "IntegralController.fmu", **kw})


def _cli_args(fmu_dir):
    return ["--path", "II", "--stop-time", str(STOP), "--plant", str(fmu_dir / "RoverPlant.fmu"),
            "--controller", str(fmu_dir / "IntegralController.fmu")]


def _rows(path, drop=()):
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(f)]


def test_run_config_writes_what_rover_cosim_run_writes_and_prints_nothing(fmu_dir, tmp_path, capsys):
    notes = []
    case, outcome = run_config(_config(fmu_dir, sets={"controller.tau": 0.2}), out=tmp_path / "api" / "r.csv",
                             log=notes.append)
    assert capsys.readouterr() == ("", ""), "run_config printed"
    assert outcome.failure is None and outcome.result.status == "complete", outcome.result.reason
    assert outcome.written == tmp_path / "api" / "r.csv"
    assert case.parameters["controller"]["tau"] == 0.2, case.parameters["controller"]
    assert main(["run", *_cli_args(fmu_dir), "--set", "controller.tau=0.2", "--out", str(tmp_path / "cli.csv")]) == 0
    capsys.readouterr()
    assert (tmp_path / "api" / "r.csv").read_bytes() == (tmp_path / "cli.csv").read_bytes(), "rows differ"
    api, cli = (json.loads((tmp_path / name).read_text()) for name in ("api/r.json", "cli.json"))
    assert api["metrics"] == cli["metrics"], (api["metrics"], cli["metrics"])


def test_run_config_raises_where_the_command_prints_one_line(fmu_dir, tmp_path, capsys):
    (tmp_path / "folder.csv").mkdir()
    with pytest.raises(OutputPathError, match=r"^--out .*folder\.csv: .* exists and is a folder"):
        run_config(_config(fmu_dir), out=tmp_path / "folder.csv")
    table = tmp_path / "path.csv"
    table.write_text("time,x_d,y_d\n0,0,0\n1,1,0\n2,2,0\n")
    with pytest.raises(OutputPathError, match="is the path table given by --path"):
        run_config(_config(fmu_dir, path=str(table)), out=table)
    assert capsys.readouterr() == ("", ""), "an error was printed as well as raised"


def test_export_case_and_run_ssp_are_the_export_and_the_run_of_the_command(fmu_dir, tmp_path, capsys):
    trajectory = fmu_dir / "TrajectorySource.fmu"
    path, case = export_case(_config(fmu_dir, algorithm="jacobi"), "ssp", tmp_path / "api.ssp",
                             trajectory_fmu=trajectory)
    assert path == tmp_path / "api.ssp" and case.stop_time == pytest.approx(STOP, abs=1e-12), (path, case.stop_time)
    assert main(["export", "--format", "ssp", "--out", str(tmp_path / "cli.ssp"), *_cli_args(fmu_dir),
                 "--trajectory", str(trajectory)]) == 0
    capsys.readouterr()
    assert (tmp_path / "api.ssp").read_bytes() == (tmp_path / "cli.ssp").read_bytes(), "SSP files differ"

    outcome = run_ssp(tmp_path / "api.ssp", out=tmp_path / "sys.csv", algorithm="jacobi")
    assert outcome.failure is None, outcome.result.reason
    assert json.loads((tmp_path / "sys.json").read_text())["system"] == str((tmp_path / "api.ssp").resolve())
    assert main(["run", "--system", str(tmp_path / "cli.ssp"), "--algorithm", "jacobi",
                 "--out", str(tmp_path / "cli-sys.csv")]) == 0
    capsys.readouterr()
    assert (tmp_path / "sys.csv").read_bytes() == (tmp_path / "cli-sys.csv").read_bytes(), "rows differ"


@pytest.mark.parametrize("change, message", [
    ({"algorithm": "gauss-seidel"}, "--algorithm gauss-seidel cannot be written"),
    ({"algorithm": "jacobi", "output_interval": 0.01}, "--output-interval cannot be written"),
], ids=["gauss-seidel", "output interval"])
def test_export_case_refuses_what_the_files_cannot_hold(fmu_dir, tmp_path, change, message):
    with pytest.raises(ConfigError, match=message):
        export_case(_config(fmu_dir, **change), "osp", tmp_path / "osp")
    assert not (tmp_path / "osp").exists(), change


def test_sweep_grid_writes_the_summary_of_rover_cosim_sweep(fmu_dir, tmp_path, capsys):
    grid = {"controller.tau": [0.1, 0.2]}
    outcome = sweep_grid(_config(fmu_dir), ["I", "II"], grid, tmp_path / "api", workers=1, plots=False)
    assert capsys.readouterr().out == "", "sweep_grid printed on stdout"
    assert len(outcome.summary.rows) == 4 and not outcome.summary.failed, outcome.summary.rows
    assert outcome.plots == [] and not (tmp_path / "api" / "errors.png").exists()
    assert main(["sweep", *_cli_args(fmu_dir)[2:], "--path", "I,II", "--grid", "controller.tau=0.1,0.2",
                 "--out", str(tmp_path / "cli"), "--workers", "1", "--no-plots"]) == 0
    capsys.readouterr()
    assert _rows(outcome.summary.path, WALL) == _rows(tmp_path / "cli" / "summary.csv", WALL), "summaries differ"


@pytest.mark.parametrize("kwargs, message", [
    ({"controllers": ["NoSuchController"]}, "--controller 'NoSuchController' is unknown"),
    ({"controllers": ["missing.fmu"]}, "--controller missing.fmu: no such FMU file"),
    ({"scenarios": ["no-such-scenario"]}, "no-such-scenario"),
    ({"same": True}, "--out and --cache are both"),
], ids=["unknown controller", "missing FMU", "unknown scenario", "one folder"])
def test_make_benchmark_refuses_bad_options_before_it_makes_a_folder(tmp_path, kwargs, message):
    out, cache = tmp_path / "out", tmp_path / ("out" if kwargs.pop("same", False) else "cache")
    with pytest.raises(ConfigError, match=message):
        make_benchmark(out, cache, **kwargs)
    assert not out.exists() and not cache.exists(), kwargs
