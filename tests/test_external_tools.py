"""The FMUs and the SSP export in the FMI tools users take them to: fmusim, fmuCheck, OMSimulator.

None of them is on a package index, so they are found on PATH or in the folder
$ROVER_COSIM_FMI_TOOLS; each test is skipped, saying so, where its tool is
missing.  The commands are the ones docs/INTERFACE.md gives, and they run with
an environment that holds nothing but a PATH: no LD_PRELOAD, no PYTHONPATH.
"""
import csv
import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from rover_cosim_build.build_fmus import FMUS

#: PATH for the tools: theirs, and the system's (whose python3 is another installation than
#: the FMUs' libpython, on purpose).
_TOOLS = os.environ.get("ROVER_COSIM_FMI_TOOLS", "")


def tool(name):
    found = shutil.which(name, path=os.pathsep.join(p for p in (_TOOLS, os.environ.get("PATH", "")) if p))
    if found is None:
        pytest.skip(f"{name} is not installed (looked on PATH and in $ROVER_COSIM_FMI_TOOLS={_TOOLS!r})")
    return found


def bare_env(exe):
    return {"PATH": os.pathsep.join([str(Path(exe).parent), "/usr/bin", "/bin"])}


def _rows(path, **kw):
    with open(path, newline="") as f:
        return list(csv.reader(f, **kw))


@pytest.mark.parametrize("name", list(FMUS))
def test_fmusim_runs_every_fmu(fmu_dir, tmp_path, name):
    exe = tool("fmusim")
    out = tmp_path / f"{name}.csv"
    p = subprocess.run([exe, "--interface-type", "cs", "--stop-time", "1", "--output-interval", "0.001",
                        "--output-file", str(out), str(fmu_dir / f"{name}.fmu")],
                       capture_output=True, text=True, env=bare_env(exe), timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = _rows(out)
    assert len(rows) == 1002 and float(rows[-1][0]) == pytest.approx(1.0)


def test_fmusim_trajectory_source_matches_the_python_trajectory(fmu_dir, tmp_path):
    from rover_models.trajectories import Trajectory

    exe = tool("fmusim")
    out = tmp_path / "t.csv"
    p = subprocess.run([exe, "--interface-type", "cs", "--stop-time", "1", "--output-interval", "0.001",
                        "--output-file", str(out), str(fmu_dir / "TrajectorySource.fmu")],
                       capture_output=True, text=True, env=bare_env(exe), timeout=120, cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    header, *rows = _rows(out)
    # the FMU's default: path I at time scale 1 (the paper as printed)
    expected = Trajectory("I", 1.0).evaluate(1.0)
    got = [float(rows[-1][header.index(n)]) for n in ("x_d", "y_d", "xdot_d", "ydot_d", "xddot_d", "yddot_d")]
    assert all(math.isclose(g, e, rel_tol=0, abs_tol=1e-9) for g, e in zip(got, expected)), (got, expected)


@pytest.mark.parametrize("name", list(FMUS))
def test_fmucheck_finds_no_warning_and_no_error(fmu_dir, tmp_path, name):
    exe = tool("fmuCheck.linux64")
    out = tmp_path / f"{name}.csv"
    p = subprocess.run([exe, "-k", "cs", "-h", "0.001", "-s", "1", "-n", "0", "-o", str(out),
                        str(fmu_dir / f"{name}.fmu")], capture_output=True, text=True, env=bare_env(exe),
                       timeout=120, cwd=tmp_path)
    log = p.stdout + p.stderr
    assert p.returncode == 0, log
    assert "\t0 Warning(s)" in log and "\t0 Error(s)" in log and "Fatal" not in log, log
    assert len(_rows(out)) == 1002


def test_omsimulator_runs_the_ssp_export_like_our_jacobi_master(fmu_dir, tmp_path):
    """OMSimulator 2.1.3 runs `rover-cosim export --format ssp` unchanged; x, y as our Jacobi run (1e-9 m)."""
    from rover_cosim.cli import main

    exe = tool("OMSimulator")
    fmus = ["--plant", str(fmu_dir / "RoverPlant.fmu"), "--controller", str(fmu_dir / "IntegralController.fmu")]
    ssp = tmp_path / "sys.ssp"
    assert main(["export", "--format", "ssp", "--out", str(ssp), "--path", "I", "--stop-time", "10", *fmus,
                 "--trajectory", str(fmu_dir / "TrajectorySource.fmu")]) == 0
    p = subprocess.run([exe, "--stopTime=10", "--resultFile=sys_res.csv", "sys.ssp"], capture_output=True,
                       text=True, env=bare_env(exe), timeout=300, cwd=tmp_path)
    log = p.stdout + p.stderr
    # OMSimulator exits 0 after some run-time errors: its log is read too
    assert p.returncode == 0 and "error:" not in log.lower(), log
    header, *rows = _rows(tmp_path / "sys_res.csv", skipinitialspace=True)
    last = rows[-1]
    assert float(last[0]) == 10.0
    oms = {n: float(last[header.index(f"rover_cosim_figure3.figure3.plant.{n}")]) for n in ("x", "y")}

    ours = tmp_path / "jacobi.csv"
    assert main(["run", "--path", "I", "--stop-time", "10", "--algorithm", "jacobi", *fmus, "--out", str(ours)]) == 0
    header, *rows = _rows(ours)
    for n in ("x", "y"):
        assert oms[n] == pytest.approx(float(rows[-1][header.index(n)]), abs=1e-9), n
