"""The FMUs outside Python: a tiny C host (tests/c_host/fmi2_host.c), compiled with gcc.

pythonfmu's binary does not link libpython, so a C host must preload it:

    LD_PRELOAD=<LIBDIR>/<INSTSONAME> PYTHONPATH=<venv site-packages> fmi2_host ...

Skipped, saying why, when gcc or libpython's shared library is missing.
"""
import math
import os
import shutil
import subprocess
import sysconfig
from pathlib import Path

import pytest
from fmpy import extract, read_model_description

from rover_models.trajectories import Trajectory

SOURCE = Path(__file__).parent / "c_host" / "fmi2_host.c"


def libpython():
    """Path of the running interpreter's shared libpython, or None."""
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    if not libdir or not soname:
        return None
    path = Path(libdir) / soname
    return path if path.is_file() and ".so" in path.name else None


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    if libpython() is None:
        pytest.skip(f"this Python has no shared libpython (LIBDIR={sysconfig.get_config_var('LIBDIR')}, "
                    f"INSTSONAME={sysconfig.get_config_var('INSTSONAME')})")
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(SOURCE), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def run_host(host, fmu, tmp_path, step, n, sets, gets, preload=True):
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = Path(extract(str(fmu), str(tmp_path / fmu.stem)))
    binary = unzipped / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    if preload:
        env["LD_PRELOAD"] = str(libpython())
        env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]
    args = [str(host), str(binary), (unzipped / "resources").as_uri(), md.guid, repr(step), str(n),
            ",".join(f"{vr[k]}={v!r}" for k, v in sets.items()), ",".join(str(vr[k]) for k in gets)]
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=60)


def test_plant_runs_in_a_c_host_with_libpython_preloaded(host, plant_fmu, tmp_path):
    p = run_host(host, plant_fmu, tmp_path, 0.01, 200, {"v_L_cmd": 0.1, "v_R_cmd": 0.2}, ("x", "y", "theta"))
    assert p.returncode == 0, p.stderr
    x, y, theta = map(float, p.stdout.split())
    v, omega, t = 0.15, 0.1 / 0.277, 2.0   # a circle of radius v/omega
    assert math.isclose(x, v / omega * math.sin(omega * t), abs_tol=1e-12)
    assert math.isclose(y, v / omega * (1 - math.cos(omega * t)), abs_tol=1e-12)
    assert math.isclose(theta, omega * t, abs_tol=1e-12)


def test_trajectory_source_runs_in_a_c_host(host, fmu_dir, tmp_path):
    p = run_host(host, fmu_dir / "TrajectorySource.fmu", tmp_path, 0.001, 1500, {"time_scale": 2.0},
                 ("x_d", "y_d", "xdot_d", "yddot_d"))
    assert p.returncode == 0, p.stderr
    got = list(map(float, p.stdout.split()))
    ref = Trajectory("I", 2.0).evaluate(1499 * 0.001 + 0.001)
    expected = [ref[0], ref[1], ref[2], ref[5]]
    assert all(math.isclose(g, e, rel_tol=0, abs_tol=1e-13) for g, e in zip(got, expected)), (got, expected)


def test_without_libpython_the_binary_does_not_load(host, plant_fmu, tmp_path):
    p = run_host(host, plant_fmu, tmp_path, 0.01, 1, {}, ("x",), preload=False)
    if p.returncode == 0:
        pytest.skip("libpython is already in the host's process (a static or preloaded interpreter)")
    assert "undefined symbol" in p.stderr and "Py" in p.stderr, p.stderr
