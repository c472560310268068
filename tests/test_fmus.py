"""Layer 3a: the built .fmu files, through fmpy."""
import sys
import zipfile

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from rover_cosim_build import build_fmus


@pytest.mark.parametrize("name", list(build_fmus.FMUS))
def test_fmpy_validate_reports_no_problems(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


def test_builds_are_byte_identical(fmu_dir, tmp_path):
    build_fmus.build(tmp_path)
    for name in build_fmus.FMUS:
        assert (tmp_path / f"{name}.fmu").read_bytes() == (fmu_dir / f"{name}.fmu").read_bytes(), name


def test_model_structure_declares_no_feedthrough_of_commands_and_pose(plant_fmu, controller_fmu):
    for path, outs in ((plant_fmu, ("x", "y", "theta")), (controller_fmu, ("v_L_cmd", "v_R_cmd"))):
        md = read_model_description(str(path))
        deps = {u.variable.name: u.dependencies for u in md.outputs}
        for name in outs:
            assert deps[name] == [], f"{path.name}: {name} should not depend directly on inputs"
        assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in md.modelVariables if v.causality == "output"}


def test_variables_have_units_and_descriptions(plant_fmu, controller_fmu):
    for path in (plant_fmu, controller_fmu):
        for v in read_model_description(str(path)).modelVariables:
            assert v.description, f"{path.name}: {v.name} has no description"
            if v.type == "Real" and v.name not in ("zeta", "k_L", "k_R"):   # dimensionless
                assert v.unit, f"{path.name}: {v.name} has no unit"


def test_plant_keeps_the_value_references_it_was_released_with(plant_fmu):
    # k_L, k_R came later: appended, so that systems and hosts that stored value references still work
    md = read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    released = ("b", "v_max", "x0", "y0", "theta0", "v_L_cmd", "v_R_cmd", "x", "y", "theta", "v_L", "v_R", "v", "omega")
    assert [vr[n] for n in released] == list(range(len(released)))
    assert (vr["k_L"], vr["k_R"]) == (14, 15)


def test_bundled_code_carries_the_build_hash(fmu_dir):
    for name, script in build_fmus.FMUS.items():
        with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
            module = z.read("resources/slavemodule.txt").decode()
            names = z.namelist()
        digest = build_fmus.build_hash(build_fmus._source_dir() / script)
        assert module == f"{script[:-3]}_{digest}"
        assert f"resources/rover_models_{digest}/kinematics.py" in names


def test_fmu_runs_its_own_bundled_maths_not_the_hosts(plant_fmu):
    """The master imports rover_models; the FMU must not pick that copy up."""
    import rover_models.kinematics  # noqa: F401  (the host's copy is loaded first)
    simulate_fmu(str(plant_fmu), stop_time=0.01, output_interval=0.001)
    digest = build_fmus.build_hash(build_fmus._source_dir() / "rover_plant.py")
    bundled = sys.modules[f"rover_models_{digest}.kinematics"]
    assert bundled is not sys.modules["rover_models.kinematics"]
    assert bundled.__file__ != sys.modules["rover_models.kinematics"].__file__
    assert f"rover_models_{digest}" in bundled.__file__


def test_plant_fmu_drives_a_circle_in_plain_fmpy(plant_fmu):
    # the README's "plain fmpy" usage: constant wheel commands give a circle of radius v/omega
    import numpy as np
    res = simulate_fmu(str(plant_fmu), stop_time=2.0, output_interval=0.01,
                       start_values={"v_L_cmd": 0.1, "v_R_cmd": 0.2}, output=["x", "y", "theta", "v", "omega"])
    v, omega = 0.15, 0.1 / 0.277
    t = res["time"]
    assert_allclose(res["x"], v / omega * np.sin(omega * t), atol=1e-12)
    assert_allclose(res["theta"], omega * t, atol=1e-12)


def test_controller_fmu_in_plain_fmpy(controller_fmu):
    # robot at rest at the origin, target ahead on the x axis: both wheels speed up together
    res = simulate_fmu(str(controller_fmu), stop_time=0.1, output_interval=0.001,
                       start_values={"x_d": 1.0, "xdot_d": 0.0}, output=["v_L_cmd", "v_R_cmd", "z1", "theta_des"])
    assert_allclose(res["z1"], -1.0)
    assert_allclose(res["theta_des"], 0.0, atol=1e-12)
    assert res["v_L_cmd"][-1] > 0.1 and abs(res["v_L_cmd"][-1] - res["v_R_cmd"][-1]) < 1e-12


def test_without_a_c_compiler_the_build_works_and_says_what_it_gave_up(tmp_path, plant_fmu):
    """No cc/gcc on PATH and no $CC: pythonfmu's binary alone, a note on stderr, still a valid FMU."""
    import os
    import subprocess

    empty = tmp_path / "no-compiler-here"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(empty)
    out = tmp_path / "fmus"
    p = subprocess.run([sys.executable, "-m", "rover_cosim_build.build_fmus", "--out", str(out), "RoverPlant"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stderr.strip() == build_fmus.NO_COMPILER_NOTE
    fmu = out / "RoverPlant.fmu"
    with zipfile.ZipFile(fmu) as plain, zipfile.ZipFile(plant_fmu) as loaded:
        assert f"binaries/linux64/{build_fmus.PYTHONFMU_BINARY}" not in plain.namelist()
        # the loader-less FMU's binary is pythonfmu's, the one that sits beside the loader
        assert plain.read("binaries/linux64/RoverPlant.so") == \
            loaded.read(f"binaries/linux64/{build_fmus.PYTHONFMU_BINARY}")
    assert validate_fmu(str(fmu)) == []
    check = subprocess.run([sys.executable, "-c", "import sys; from fmpy import simulate_fmu; "
                            "r = simulate_fmu(sys.argv[1], stop_time=1, output_interval=0.1, "
                            "start_values={'v_L_cmd': 0.1, 'v_R_cmd': 0.1}, output=['x']); print(r['x'][-1])",
                            str(fmu)], capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stderr
    assert abs(float(check.stdout) - 0.1) < 1e-12


def test_a_compiler_named_by_cc_that_does_not_exist_is_one_line(tmp_path):
    import os
    import subprocess

    env = dict(os.environ, CC="no-such-cc")
    p = subprocess.run([sys.executable, "-m", "rover_cosim.cli", "build", "--out", str(tmp_path)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 1
    assert p.stderr.strip().endswith("$CC is 'no-such-cc', which is not a command found on PATH; "
                                     "unset it or name a C compiler")
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
